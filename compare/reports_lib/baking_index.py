"""The baking report's arithmetic: the baking index with its paired bootstrap interval, the index the
prior alone would give a linear filter, the table of both per line and error, and the recovery time.

Baking index of a line at error e: RMS of the initial-heading error at the end of the record over the
RMS of the line's reference run (the same filter started at the truth), with a 95% paired bootstrap
interval: runs are resampled by seed, so both RMS come from the same records. Angles in degrees.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

N_BOOT = 2000
BOOT_SEED = 20240607
BAKES = 1.25  # a line "bakes measurably" at an error once its index's interval lies above this
RECOVER = 2.0  # "still wrong" while the RMS is above this multiple of the reference's at the same time
CONVERGED = 0.9  # a line "fails" at an error once fewer than this fraction of runs converged by the end


def paired_ratio(a, b, n_boot=N_BOOT, seed=BOOT_SEED):
    """RMS(a)/RMS(b) over paired runs (NaN pairs dropped) and its 95% percentile-bootstrap interval."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    if a.size == 0 or not np.any(b):
        return np.nan, np.nan, np.nan
    r = float(np.sqrt(np.mean(a**2) / np.mean(b**2)))
    if a.size < 2:
        return r, np.nan, np.nan
    idx = np.random.default_rng(seed).integers(0, a.size, size=(n_boot, a.size))
    with np.errstate(divide="ignore", invalid="ignore"):
        rs = np.sqrt(np.mean(a[idx] ** 2, axis=1) / np.mean(b[idx] ** 2, axis=1))
    lo, hi = np.percentile(rs[np.isfinite(rs)], [2.5, 97.5])
    return r, float(lo), float(hi)


def _end_errors(df, label, T):
    g = df[(df["estimator"] == label) & (df["t_s"] == T)]
    return g.set_index("seed_index")["initial_heading_err_deg"]


def linear_prior_index(e_deg, sigma_deg, crlb_deg, ref_rms_deg):
    """Baking index a linear filter would show from the prior alone: started e off with a declared σ, it keeps
    the offset fraction I_p/(I_p + I_d) (I_p = 1/σ², I_d = 1/CRLB²) on top of its reference error."""
    ip, idd = 1.0 / sigma_deg**2, 1.0 / crlb_deg**2
    pull = e_deg * ip / (ip + idd)
    return float(np.sqrt(pull**2 + ref_rms_deg**2) / ref_rms_deg), float(pull)


def baking_table(df, lines, unaided, unaided_ref, T, families=None):
    """One row per (line, error) and per unaided estimator (``unaided``; ``families``: label → family, for the legend): the end RMS, the reference's, the baking index and its interval,
    and the index the prior alone would give a linear filter (``linear_prior_index``)."""
    rows = []
    refs = {}
    for ln in lines:
        ref = ln["reference"]
        if ref not in refs and ref is not None:
            refs[ref] = _end_errors(df, ref, T)
        for e, lab in ln["labels"].items():
            a = _end_errors(df, lab, T)
            b = refs.get(ref)
            if b is None or not len(a):
                continue
            j = a.index.intersection(b.index)
            r, lo, hi = paired_ratio(a.loc[j], b.loc[j])
            g = df[(df["estimator"] == lab) & (df["t_s"] == T)]
            rr = float(np.sqrt(np.mean(b.loc[j] ** 2)))
            sig = float(g["aid_sigma_deg"].iloc[0]) if "aid_sigma_deg" in g and len(g) else float(e)
            crlb = float(np.sqrt(np.mean(g["crlb_initial_heading_deg"] ** 2))) if len(g) else np.nan
            lin, pull = linear_prior_index(float(e), sig, crlb, rr)
            rows.append({"line": ln["prefix"], "legend": ln["legend"], "group": ln["group"], "error_deg": float(e), "estimator": lab, "reference": ref, "runs": int(len(j)), "declared_sigma_deg": sig, "rms_end_deg": float(np.sqrt(np.mean(a.loc[j] ** 2))), "rms_reference_deg": rr, "baking_index": r, "baking_lo": lo, "baking_hi": hi, "linear_prior_index": lin, "linear_prior_pull_deg": pull, "converged_end_frac": float(np.mean(g["converged_initial"].astype(bool))), "max_abs_err_end_deg": float(np.nanmax(np.abs(a.to_numpy(float)))), "nees_end_mean": float(np.nanmean(g["nees_initial"]))})
    if unaided_ref is not None:
        b = _end_errors(df, unaided_ref, T)
        for name in unaided:
            a = _end_errors(df, name, T)
            j = a.index.intersection(b.index)
            if not len(j):
                continue
            r, lo, hi = paired_ratio(a.loc[j], b.loc[j])
            g = df[(df["estimator"] == name) & (df["t_s"] == T)]
            rows.append({"line": name, "legend": f"{name} ({(families or {}).get(name, 'smoother')}, no aid)", "group": "unaided", "error_deg": np.nan, "estimator": name, "reference": unaided_ref, "runs": int(len(j)), "declared_sigma_deg": np.nan, "linear_prior_index": 1.0, "linear_prior_pull_deg": 0.0, "rms_end_deg": float(np.sqrt(np.mean(a.loc[j] ** 2))), "rms_reference_deg": float(np.sqrt(np.mean(b.loc[j] ** 2))), "baking_index": r, "baking_lo": lo, "baking_hi": hi, "converged_end_frac": float(np.mean(g["converged_initial"].astype(bool))), "max_abs_err_end_deg": float(np.nanmax(np.abs(a.to_numpy(float)))), "nees_end_mean": float(np.nanmean(g["nees_initial"]))})
    return pd.DataFrame(rows)


def recovery_time(s, lab, ref):
    """First evaluation time from which the RMS stays within RECOVER × the reference's RMS (NaN: never)."""
    a = s[s["estimator"] == lab].set_index("t_s")["rms_initial_deg"]
    b = s[s["estimator"] == ref].set_index("t_s")["rms_initial_deg"]
    t = a.index.intersection(b.index)
    ok = (a.loc[t] <= RECOVER * b.loc[t]).to_numpy()
    if not ok.size or not ok[-1]:
        return float("nan")
    i = ok.size - 1
    while i > 0 and ok[i - 1]:
        i -= 1
    return float(t[i])
