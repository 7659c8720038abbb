"""Metrics of one run, and aggregates over runs. Pure functions (numpy / scipy / pandas in, values out).

Per run and evaluation time (``run_metrics``):

- ``heading_err_deg``, ``initial_heading_err_deg``: estimate − truth, wrapped to (−180°, 180°]. The
  current heading is compared with the true heading at the evaluation time, the initial heading
  with the true heading at the first sample.
- ``bias_err_deg_h_{x,y,z}``: estimated − true gyro bias (°/h) at the evaluation time, per body axis
  (NaN for an absent gyro axis). The truth is the total slowly-varying bias at that time (constant
  turn-on bias + Gauss–Markov + rate random walk).
- ``bias_remaining_pct``: the paper's Fig. 5 lower panel, "percentage of gyro bias remaining after the
  inertial inference correction": 100·‖b̂_h − b_h‖ / ‖b_h‖ over the *horizontal* gyro axes that are
  present (body x and y — horizontal when level; just x for the planar x–z pair, the paper's single
  horizontal gyro). The horizontal bias is what masquerades as heading error (δψ ≈ b_E/Ω_h), the
  vertical one does not. 100 % means nothing was corrected (e.g. an estimator that reports b̂ = 0),
  0 % a perfect bias estimate. NaN when the true horizontal bias is exactly zero.
- ``nees``, ``nees_initial``: normalised estimation error squared err²/σ² (1 degree of freedom) of the
  current and initial heading. NaN when the estimator's σ is not finite and positive (it declares the
  heading unobservable: there is no consistency to test).
- ``converged`` (current heading), ``converged_initial``: |err| ≤ 3σ *and* |err| ≤ ``threshold_deg``
  (default 1°), with err and σ finite.
- ``failed`` (set by compare.execute with ``judged_failure``): a gross error — the run raised, the
  estimate is not finite, or the initial or current heading error exceeds ``FAIL_K`` × the bound the
  run is judged against. One thing, named "gross error" in the tables; ``converged`` is separate.
- ``wall_time_s`` (cumulative estimator time up to the evaluation) and ``real_time_factor`` =
  record time / wall time (how many times faster than real time).

Aggregates over runs: ``rms``, ``median_abs``, ``p95_abs`` each with a percentile-bootstrap
confidence interval (``bootstrap_ci``, deterministic: a fixed seed), ``nees_summary`` (mean NEES and
its two-sided χ² band: for n consistent 1-dof NEES values Σ ~ χ²(n), so the mean lies in
[χ²_{α/2}(n)/n, χ²_{1−α/2}(n)/n]), ``failure_rate`` and ``efficiency`` = √(mean bound²) / RMS (the
bound that matches an RMS over runs whose per-run bounds differ; 1.0 is the physical limit) with a
bootstrap interval that resamples (error, bound) pairs. Each run is judged against its own bound
(``bound_initial_deg``: its aid and its assumptions, compare.execute). ``summarize`` applies them to a
results table (compare.store schema) per grid point × estimator.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from northbench.scenarios.geometry import wrap_angle, wrap_deg

from .aiding import aided_bound

DEFAULT_THRESHOLD_DEG = 1.0
FAIL_K = 5.0  # a gross error: |err| beyond 5 bounds (probability 6e-7 for an efficient Gaussian estimator)
RAD_S_TO_DEG_H = 180.0 / math.pi * 3600.0
DEFAULT_N_BOOT = 1000
DEFAULT_BOOT_SEED = 20240601
DEFAULT_LEVEL = 0.95


# ---------------------------------------------------------------------------------------------------
# per run
def heading_error_deg(estimate_rad, truth_rad):
    """Estimate − truth in degrees, wrapped to (−180°, 180°] (the difference is wrapped in radians first)."""
    d = np.asarray(estimate_rad, dtype=float) - np.asarray(truth_rad, dtype=float)
    return wrap_deg(np.degrees(wrap_angle(d)))


def judged_bounds_deg(crlb0, crlb1, known0, known1, static, draw_sigma):
    """(unaided bound with the aid, judged initial bound, judged current bound), deg, elementwise: a run
    that assumes a static platform (``static``) is judged by the known-rotation bounds, one handed an
    aid (``draw_sigma`` finite: the σ of the aid's draw) by the initial bound with that prior added."""
    static = np.asarray(static, dtype=bool)
    draw = np.asarray(draw_sigma, dtype=float)
    base0 = np.where(static, known0, crlb0)
    aided = np.isfinite(draw)
    d = np.where(aided, draw, 1.0)
    return np.where(aided, aided_bound(crlb0, d), crlb0), np.where(aided, aided_bound(base0, d), base0), np.where(static, known1, crlb1)


def nees(err_deg, sigma_deg):
    """err²/σ² (both in the same unit); NaN where σ is not finite and positive or err is not finite."""
    e = np.asarray(err_deg, dtype=float)
    s = np.asarray(sigma_deg, dtype=float)
    ok = np.isfinite(e) & np.isfinite(s) & (s > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(ok, (e / np.where(ok, s, 1.0)) ** 2, np.nan)
    return out


def converged(err_deg, sigma_deg, threshold_deg: float = DEFAULT_THRESHOLD_DEG):
    """|err| ≤ 3σ and |err| ≤ threshold, with err and σ finite (elementwise bool)."""
    e = np.asarray(err_deg, dtype=float)
    s = np.asarray(sigma_deg, dtype=float)
    ok = np.isfinite(e) & np.isfinite(s)
    with np.errstate(invalid="ignore"):
        return ok & (np.abs(e) <= 3.0 * s) & (np.abs(e) <= threshold_deg)


def bias_remaining_pct(bias_est, bias_true, axes=(True, True, True)):
    """100·‖b̂_h − b_h‖/‖b_h‖ over the present horizontal axes (x, y) of (m, 3) arrays; NaN if ‖b_h‖ = 0."""
    be = np.atleast_2d(np.asarray(bias_est, dtype=float))
    bt = np.atleast_2d(np.asarray(bias_true, dtype=float))
    h = [i for i in (0, 1) if axes[i]]
    if not h:
        return np.full(be.shape[0], np.nan)
    num = np.sqrt(np.sum((be[:, h] - bt[:, h]) ** 2, axis=1))
    den = np.sqrt(np.sum(bt[:, h] ** 2, axis=1))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, 100.0 * num / np.where(den > 0, den, 1.0), np.nan)


def run_metrics(
    times,
    heading,
    heading_sigma,
    initial_heading,
    initial_heading_sigma,
    gyro_bias,
    wall_time,
    *,
    true_heading,
    true_initial_heading,
    true_gyro_bias,
    gyro_axes=(True, True, True),
    threshold_deg: float = DEFAULT_THRESHOLD_DEG,
) -> dict[str, np.ndarray]:
    """Per-evaluation-time metrics of one run (arrays of length m). Inputs in rad, rad/s, s.

    ``true_heading``: true heading at each evaluation time (m,); ``true_initial_heading``: scalar;
    ``true_gyro_bias``: (m, 3) true total gyro bias at each evaluation time.
    """
    t = np.asarray(times, dtype=float)
    m = t.size
    err = heading_error_deg(heading, true_heading)
    err0 = heading_error_deg(initial_heading, np.full(m, float(true_initial_heading)))
    sig = np.degrees(np.asarray(heading_sigma, dtype=float))
    sig0 = np.degrees(np.asarray(initial_heading_sigma, dtype=float))
    be = np.asarray(gyro_bias, dtype=float).reshape(m, 3)
    bt = np.asarray(true_gyro_bias, dtype=float).reshape(m, 3)
    berr = (be - bt) * RAD_S_TO_DEG_H
    berr[:, [not a for a in gyro_axes]] = np.nan
    wall = np.asarray(wall_time, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        rtf = np.where(wall > 0, t / np.where(wall > 0, wall, 1.0), np.inf)
    conv = converged(err, sig, threshold_deg)
    conv0 = converged(err0, sig0, threshold_deg)
    finite = np.isfinite(err) & np.isfinite(err0)
    return {
        "heading_err_deg": err,
        "initial_heading_err_deg": err0,
        "heading_sigma_deg": sig,
        "initial_heading_sigma_deg": sig0,
        "nees": nees(err, sig),
        "nees_initial": nees(err0, sig0),
        "bias_err_deg_h_x": berr[:, 0],
        "bias_err_deg_h_y": berr[:, 1],
        "bias_err_deg_h_z": berr[:, 2],
        "bias_remaining_pct": bias_remaining_pct(be, bt, gyro_axes),
        "converged": conv,
        "converged_initial": conv0,
        "failed": ~(conv & finite),
        "wall_time_s": wall,
        "real_time_factor": rtf,
    }


# ---------------------------------------------------------------------------------------------------
# aggregates over runs
def _finite(x) -> np.ndarray:
    x = np.asarray(x, dtype=float).ravel()
    return x[np.isfinite(x)]


def rms(x) -> float:
    """Root mean square of the finite values (NaN if none)."""
    v = _finite(x)
    return float(np.sqrt(np.mean(v * v))) if v.size else float("nan")


def median_abs(x) -> float:
    v = _finite(x)
    return float(np.median(np.abs(v))) if v.size else float("nan")


def p95_abs(x) -> float:
    """95th percentile of |x| (linear interpolation) over the finite values."""
    v = _finite(x)
    return float(np.percentile(np.abs(v), 95.0)) if v.size else float("nan")


def bootstrap_ci(
    x,
    stat: Callable[[np.ndarray], float],
    *,
    n_boot: int = DEFAULT_N_BOOT,
    level: float = DEFAULT_LEVEL,
    seed: int = DEFAULT_BOOT_SEED,
) -> tuple[float, float]:
    """Percentile-bootstrap confidence interval of ``stat`` over the finite values of ``x``.

    Deterministic: the resampling generator is seeded with ``seed``. (NaN, NaN) for fewer than 2
    values or ``n_boot`` = 0.
    """
    v = _finite(x)
    if v.size < 2 or n_boot < 1:
        return float("nan"), float("nan")
    rng = np.random.Generator(np.random.PCG64(seed))
    idx = rng.integers(0, v.size, size=(n_boot, v.size))
    vec = _VECTORISED.get(stat)
    stats = vec(v[idx]) if vec is not None else np.array([stat(v[i]) for i in idx])
    a = (1.0 - level) / 2.0
    lo, hi = np.percentile(stats, [100 * a, 100 * (1 - a)])
    return float(lo), float(hi)


# the same statistics over the rows of a (n_boot, n) matrix of resamples (all values finite)
_VECTORISED = {
    rms: lambda a: np.sqrt(np.mean(a * a, axis=1)),
    median_abs: lambda a: np.median(np.abs(a), axis=1),
    p95_abs: lambda a: np.percentile(np.abs(a), 95.0, axis=1),
}


def with_ci(x, stat, **kw) -> tuple[float, float, float]:
    """(statistic, ci_low, ci_high)."""
    lo, hi = bootstrap_ci(x, stat, **kw)
    return stat(x), lo, hi


def chi2_band(n: int, level: float = DEFAULT_LEVEL, dof: int = 1) -> tuple[float, float]:
    """Two-sided band of the mean of n consistent NEES values of ``dof`` degrees of freedom."""
    from scipy.stats import chi2

    if n < 1:
        return float("nan"), float("nan")
    a = (1.0 - level) / 2.0
    k = n * dof
    return float(chi2.ppf(a, k) / n), float(chi2.ppf(1 - a, k) / n)


def nees_summary(values, level: float = DEFAULT_LEVEL) -> dict[str, float]:
    """Mean NEES over the finite values, its χ² band, and whether the mean lies inside it."""
    v = _finite(values)
    lo, hi = chi2_band(v.size, level)
    mean = float(np.mean(v)) if v.size else float("nan")
    return {"nees_mean": mean, "nees_lo": lo, "nees_hi": hi, "n": int(v.size), "consistent": bool(v.size and lo <= mean <= hi)}


def failure_rate(failed) -> float:
    f = np.asarray(failed, dtype=bool).ravel()
    return float(np.mean(f)) if f.size else float("nan")


def judged_failure(err0_deg, bound0_deg, err_deg, bound_deg, k: float = FAIL_K):
    """Gross error per evaluation time: an error not finite, or beyond k × its bound (initial or current)."""
    e0, b0 = np.asarray(err0_deg, dtype=float), np.asarray(bound0_deg, dtype=float)
    e1, b1 = np.asarray(err_deg, dtype=float), np.asarray(bound_deg, dtype=float)
    with np.errstate(invalid="ignore"):
        out = ~(np.isfinite(e0) & np.isfinite(e1))
        out |= np.abs(e0) > k * b0  # False where the bound is NaN or inf: no bound, no gross error
        out |= np.abs(e1) > k * b1
    return out


def rms_bound(bounds) -> float:
    """√(mean bound²) over runs: the bound an RMS over those runs is compared with; inf if any run's
    bound is inf (unobservable), NaN if none."""
    b = np.asarray(bounds, dtype=float).ravel()
    b = b[~np.isnan(b)]
    if not b.size:
        return float("nan")
    return float(np.sqrt(np.mean(b * b)))


def efficiency(bound_rms: float, rms_err: float) -> float:
    """√(mean bound²) / RMS (1.0 is the limit); NaN when either is not finite or the RMS is 0."""
    if not (np.isfinite(bound_rms) and np.isfinite(rms_err)) or rms_err <= 0:
        return float("nan")
    return float(bound_rms / rms_err)


def efficiency_ci(err, bounds, *, n_boot: int = DEFAULT_N_BOOT, level: float = DEFAULT_LEVEL, seed: int = DEFAULT_BOOT_SEED) -> tuple[float, float]:
    """Percentile-bootstrap interval of the efficiency, resampling runs as (error, bound) pairs."""
    e = np.asarray(err, dtype=float).ravel()
    b = np.asarray(bounds, dtype=float).ravel()
    ok = np.isfinite(e) & np.isfinite(b)
    e, b = e[ok], b[ok]
    if e.size < 2 or n_boot < 1:
        return float("nan"), float("nan")
    rng = np.random.Generator(np.random.PCG64(seed))
    idx = rng.integers(0, e.size, size=(n_boot, e.size))
    with np.errstate(divide="ignore", invalid="ignore"):
        eff = np.sqrt(np.mean(b[idx] ** 2, axis=1)) / np.sqrt(np.mean(e[idx] ** 2, axis=1))
    a = (1.0 - level) / 2.0
    lo, hi = np.percentile(eff[np.isfinite(eff)], [100 * a, 100 * (1 - a)]) if np.isfinite(eff).any() else (np.nan, np.nan)
    return float(lo), float(hi)


# ---------------------------------------------------------------------------------------------------
# tables
def aggregate(group, *, n_boot: int = DEFAULT_N_BOOT, level: float = DEFAULT_LEVEL, seed: int = DEFAULT_BOOT_SEED) -> dict:
    """Aggregates of one group of rows (one evaluation time of one point × estimator): a flat dict."""
    kw = dict(n_boot=n_boot, level=level, seed=seed)
    e0 = group["initial_heading_err_deg"].to_numpy(float)
    e1 = group["heading_err_deg"].to_numpy(float)
    out: dict = {"runs": int(len(group))}
    for name, x in (("initial", e0), ("heading", e1)):
        r, rlo, rhi = with_ci(x, rms, **kw)
        out[f"rms_{name}_deg"], out[f"rms_{name}_lo"], out[f"rms_{name}_hi"] = r, rlo, rhi
        m, mlo, mhi = with_ci(x, median_abs, **kw)
        out[f"median_{name}_deg"], out[f"median_{name}_lo"], out[f"median_{name}_hi"] = m, mlo, mhi
        p, plo, phi = with_ci(x, p95_abs, **kw)
        out[f"p95_{name}_deg"], out[f"p95_{name}_lo"], out[f"p95_{name}_hi"] = p, plo, phi
    out["crlb_initial_deg"] = rms_bound(group["crlb_initial_heading_deg"])
    out["crlb_heading_deg"] = rms_bound(group["crlb_heading_deg"])
    j0 = group["bound_initial_deg"] if "bound_initial_deg" in group else group["crlb_initial_heading_deg"]
    j1 = group["bound_heading_deg"] if "bound_heading_deg" in group else group["crlb_heading_deg"]
    out["bound_initial_deg"] = rms_bound(j0)
    out["bound_heading_deg"] = rms_bound(j1)
    kinds = sorted(set(group["bound_kind"])) if "bound_kind" in group else ["unaided"]
    out["bound_kind"] = "/".join(k for k in kinds if k) or "unaided"
    out["efficiency_initial"] = efficiency(out["bound_initial_deg"], out["rms_initial_deg"])
    out["efficiency_initial_lo"], out["efficiency_initial_hi"] = efficiency_ci(e0, j0, **kw)
    out["efficiency_heading"] = efficiency(out["bound_heading_deg"], out["rms_heading_deg"])
    out["efficiency_heading_lo"], out["efficiency_heading_hi"] = efficiency_ci(e1, j1, **kw)
    out["efficiency_initial_unaided"] = efficiency(out["crlb_initial_deg"], out["rms_initial_deg"])
    for col, name in (("nees", "nees"), ("nees_initial", "nees_initial")):
        s = nees_summary(group[col], level)
        out[f"{name}_mean"], out[f"{name}_lo"], out[f"{name}_hi"] = s["nees_mean"], s["nees_lo"], s["nees_hi"]
    out["failure_rate"] = failure_rate(group["failed"])
    out["bias_remaining_pct"] = float(np.nanmean(group["bias_remaining_pct"])) if np.isfinite(group["bias_remaining_pct"].to_numpy(float)).any() else float("nan")
    w = _finite(group["wall_time_s"])
    out["wall_time_s"] = float(np.mean(w)) if w.size else float("nan")
    return out


def summarize(df, by=("point", "estimator"), at: str = "last", **kw):
    """Aggregates per group (default grid point × estimator) of a results table (compare.store schema).

    at="last": only each group's last evaluation time; at="all": one row per evaluation time too.
    """
    import pandas as pd

    by = list(by)
    if df is None or len(df) == 0:
        return pd.DataFrame(columns=by + ["t_s", "runs"])
    rows = []
    for keys, g in df.groupby(by, sort=True, dropna=False):
        keys = keys if isinstance(keys, tuple) else (keys,)
        times = sorted(g["t_s"].unique())
        if at == "last":
            times = times[-1:]
        for t in times:
            gt = g[g["t_s"] == t]
            rows.append({**dict(zip(by, keys)), "t_s": float(t), **aggregate(gt, **kw)})
    return pd.DataFrame(rows)
