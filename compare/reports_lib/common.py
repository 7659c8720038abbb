"""Shared aggregation and plotting helpers of the report renderers."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from northbench.compare.metrics import chi2_band, rms, rms_bound, summarize

N_BOOT = 400  # bootstrap resamples for the confidence intervals in figures and tables

CYCLE = ["#7f7f7f", "#1f77b4", "#2ca02c", "#d62728", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22"]


def color_of(label: str, i: int = 0) -> str:
    """The colour of the i-th estimator configuration of a campaign (by position, never by name)."""
    return CYCLE[i % len(CYCLE)]


def declarations(campaign) -> dict[str, dict]:
    """label → what its estimator declares: family, assumes, takes_aid, and whether this campaign aids it."""
    from northbench.estimators import registry

    out = {}
    for e in campaign.estimators:
        cls = registry.load(e.name)
        out[e.label] = {"family": cls.family, "assumes": tuple(cls.assumes), "takes_aid": cls.takes_aid, "aided": e.aid is not None, "aid": e.aid}
    return out


def figure(nrows=1, ncols=1, w=5.0, h=3.6, sharex=False, sharey=False):
    fig = Figure(figsize=(w * ncols, h * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, sharex=sharex, sharey=sharey, squeeze=False)
    return fig, axes


def stats(df: pd.DataFrame, by, at: str = "all", n_boot: int = N_BOOT) -> pd.DataFrame:
    """compare.metrics.summarize per group and evaluation time, plus a few report columns.

    Added: crlb_aided_deg (mean of crlb_initial_heading_aided_deg), efficiency_aided, converged_frac,
    converged_initial_frac, rms_bias_z_deg_h (vertical gyro bias error: the heading drift rate left
    after alignment), rtf_median (median real-time factor).
    """
    by = list(by)
    s = summarize(df, by=by, at=at, n_boot=n_boot)
    if not len(s):
        return s
    extra = []
    for keys, g in df.groupby(by + ["t_s"], sort=True, dropna=False):
        keys = keys if isinstance(keys, tuple) else (keys,)
        ca = rms_bound(g["crlb_initial_heading_aided_deg"])
        extra.append(
            {
                **dict(zip(by + ["t_s"], keys)),
                "crlb_aided_deg": ca,
                "converged_frac": float(np.mean(g["converged"].astype(bool))),
                "converged_initial_frac": float(np.mean(g["converged_initial"].astype(bool))),
                "rms_bias_z_deg_h": rms(g["bias_err_deg_h_z"]),
                "rtf_median": float(np.nanmedian(g["real_time_factor"].to_numpy(float))) if np.isfinite(g["real_time_factor"].to_numpy(float)).any() else float("nan"),
            }
        )
    e = pd.DataFrame(extra)
    s = s.merge(e, on=by + ["t_s"], how="left")
    with np.errstate(divide="ignore", invalid="ignore"):
        s["efficiency_aided"] = np.where(s["rms_initial_deg"] > 0, s["crlb_aided_deg"] / s["rms_initial_deg"], np.nan)
    return s


def last_time(s: pd.DataFrame, by) -> pd.DataFrame:
    """Rows at each group's last evaluation time."""
    by = list(by)
    idx = s.groupby(by, dropna=False)["t_s"].transform("max") == s["t_s"]
    return s[idx].reset_index(drop=True)


def point_value(df: pd.DataFrame, key: str):
    return df["point"].map(lambda p: json.loads(p).get(key))


def band(ax, x, lo, hi, color, alpha=0.15):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    ok = np.isfinite(lo) & np.isfinite(hi)
    if ok.sum() >= 2:
        ax.fill_between(np.asarray(x, float)[ok], lo[ok], hi[ok], color=color, alpha=alpha, linewidth=0)


def nees_band(n: int):
    return chi2_band(max(int(n), 1))


def minutes(t):
    return np.asarray(t, float) / 60.0


def finite(x) -> bool:
    try:
        return bool(np.isfinite(float(x)))
    except (TypeError, ValueError):
        return False


def ratio(a, b) -> float:
    a, b = float(a), float(b)
    return a / b if (np.isfinite(a) and np.isfinite(b) and b != 0) else float("nan")


def loglog_slope(x, y) -> float:
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])
