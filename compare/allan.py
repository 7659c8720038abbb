"""Allan variance of one axis and the maximum-likelihood fit of its noise terms, with intervals.

The method (model, likelihood, intervals, identifiability) is described in compare.noise, which
applies it per gyro and accelerometer axis of a static log. SI units: the rate signal in rad/s or m/s²,
τ in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy import stats
from scipy.optimize import nnls

from northbench.scenarios import noisefile as nf

LEVEL = 0.95  # interval confidence level
MIN_OCTAVES = 4  # fewer usable octaves: too short for any fit
DETECT_EDF = 8.0  # a term is identified when its effective dof ≥ this (≈ 2σ detection)
NUISANCE_DEVIANCE = 9.0  # a quantisation or ramp term enters when it lowers the deviance by more than this
FLOOR_DEVIANCE = 4.0  # the flicker floor enters when it lowers the deviance by more than this (≈ 2σ)
GM_DEVIANCE = 2.0  # a Gauss–Markov bump replaces the flicker floor when better by more than this (by 6 over no floor)
AMBIGUOUS_DEVIANCE = 10.0  # floor readings closer than this: the intervals span both (flicker and Gauss–Markov)
GM_GRID = 30  # correlation times tried, geometric from 2 τ_min to τ_max
GM_SPAN = 5.0  # a correlation time is identified only when the log spans this many times its upper end
FIRST_TAU_SAMPLES = 2  # fit from τ = 2 samples: an anti-alias filter colours the first octave

_COLS = ("Q", "N", "B", "K", "R")


# ---------------------------------------------------------------------------------------------------
# Allan variance


@dataclass
class AllanCurve:
    """Overlapping Allan variance of one axis: τ (s), σ̂² (unit²), averaging factor m, phase points n."""

    tau: np.ndarray
    avar: np.ndarray
    m: np.ndarray
    n: int
    edf: np.ndarray | None = None  # set by the fit (depends on the noise type)

    def interval(self, level: float = LEVEL) -> tuple[np.ndarray, np.ndarray]:
        """χ² interval of the Allan deviation at each τ (needs ``edf``)."""
        nu = self.edf
        lo = np.sqrt(self.avar * nu / stats.chi2.ppf(0.5 + level / 2, nu))
        hi = np.sqrt(self.avar * nu / stats.chi2.ppf(0.5 - level / 2, nu))
        return lo, hi


def allan_curve(y: np.ndarray, rate_hz: float) -> AllanCurve:
    """Overlapping Allan variance at octave τ of rate samples y (any unit; mean removed first)."""
    import allantools

    y = np.asarray(y, dtype=float)
    y = y - y.mean()
    taus, adev, _, _ = allantools.oadev(y, rate=rate_hz, data_type="freq", taus="octave")
    m = np.round(np.asarray(taus) * rate_hz).astype(int)
    ok = np.isfinite(adev) & (adev > 0)
    return AllanCurve(np.asarray(taus, dtype=float)[ok], np.asarray(adev, dtype=float)[ok] ** 2, m[ok], y.size + 1)


@lru_cache(maxsize=4096)
def _edf(alpha: int, m: int, n: int) -> float:
    import allantools

    return float(allantools.edf_greenhall(alpha=alpha, d=2, m=m, N=n, overlapping=True))


def _edf_for(mu: np.ndarray, m: np.ndarray, n: int) -> np.ndarray:
    """edf per τ from the local slope μ of σ²(τ) ∝ τ^μ: power-law α = −μ − 1 (rounded, within [−2, 1])."""
    alpha = np.clip(np.round(-mu - 1.0), -2, 1).astype(int)  # α = 2 (white phase): α = 1 stands in
    return np.array([max(_edf(int(a), int(mm), int(n)), 0.5) for a, mm in zip(alpha, m)])


# ---------------------------------------------------------------------------------------------------
# model fit


def _columns(tau: np.ndarray, T: float | None) -> dict[str, np.ndarray]:
    c = {
        "Q": 3.0 / tau**2,
        "N": 1.0 / tau,
        "B": np.full_like(tau, nf.FLICKER_FLOOR**2),
        "K": tau / 3.0,
        "R": tau**2 / 2.0,
    }
    if T is not None:
        c["B"] = nf.gm_avar_shape(tau / T)  # coefficient: σ_GM²
    return c


@dataclass
class _Fit:
    names: tuple
    coef: np.ndarray  # variances, per name
    cov: np.ndarray
    deviance: float
    mu: np.ndarray  # model σ² at each τ
    edf: np.ndarray
    T: float | None
    A: np.ndarray | None = None  # design matrix (τ × names)

    def sandwich(self, R: np.ndarray) -> np.ndarray:
        """Coefficient covariance allowing for the correlation R of the Allan estimates across τ.

        Conditional on the terms present: the coefficients above zero get the covariance of the model
        made of them; a coefficient at zero gets the variance it has with every term free (for its
        upper bound).
        """
        active = self.coef > 0
        full = self._sandwich(R, np.ones_like(active))
        out = full.copy()
        if active.any() and not active.all():
            sub = self._sandwich(R, active)
            ix = np.flatnonzero(active)
            out[np.ix_(ix, ix)] = sub
            out[np.ix_(ix, np.flatnonzero(~active))] = 0.0
            out[np.ix_(np.flatnonzero(~active), ix)] = 0.0
        return out

    def _sandwich(self, R, cols):
        A = self.A[:, cols]
        w = self.edf / (2.0 * self.mu**2)
        F = (A * w[:, None]).T @ A
        G = A * (np.sqrt(self.edf / 2.0) / self.mu)[:, None]
        M = G.T @ R @ G
        d = np.sqrt(np.maximum(np.diag(F), 1e-300))
        Fi = np.linalg.pinv(F / np.outer(d, d), rcond=1e-12) / np.outer(d, d)
        return Fi @ M @ Fi


def _irls(curve: AllanCurve, names: tuple, T: float | None, iters: int = 8) -> _Fit:
    tau, y = curve.tau, curve.avar
    cols = _columns(tau, T)
    A = np.column_stack([cols[k] for k in names])
    # slope of each column (d ln c / d ln τ), for the noise type per τ
    if T is not None:
        x = tau / T
        h = 1e-4
        gm_slope = (np.log(nf.gm_avar_shape(x * (1 + h))) - np.log(nf.gm_avar_shape(x * (1 - h)))) / (np.log1p(h) - np.log1p(-h))
    slopes = []
    for k in names:
        if k == "B":
            slopes.append(gm_slope if T is not None else np.zeros_like(tau))
        else:
            slopes.append(np.full_like(tau, {"Q": -2.0, "N": -1.0, "K": 1.0, "R": 2.0}[k]))
    S = np.column_stack(slopes)
    best = None
    for mu0 in _starts(tau, y):
        fit = _scoring(curve, A, S, mu0, iters)
        if best is None or fit[2] < best[2]:
            best = fit
    p, mu_model, dev, edf = best
    W = edf / (2.0 * mu_model**2)
    F = (A * W[:, None]).T @ A
    d = np.sqrt(np.maximum(np.diag(F), 1e-300))
    try:
        cov = np.linalg.pinv(F / np.outer(d, d), rcond=1e-12) / np.outer(d, d)
    except np.linalg.LinAlgError:
        cov = np.full_like(F, np.inf)
    return _Fit(tuple(names), p, cov, dev, mu_model, edf, T, A)


def _starts(tau, y):
    """Starting σ² for the scoring: the data themselves, and a smooth curve (a quadratic in log-log), so
    that one low estimate at a long τ (few degrees of freedom) cannot trap the iteration."""
    yield y
    if tau.size >= 4:
        lt, ly = np.log(tau), np.log(y)
        c = np.polyfit(lt, ly, 2)
        yield np.exp(np.polyval(c, lt))


def _scoring(curve, A, S, mu_model, iters):
    """Fisher scoring of the Gamma likelihood with nonnegative coefficients from starting σ² mu_model."""
    y = curve.avar
    tau = curve.tau
    local = np.gradient(np.log(mu_model), np.log(tau)) if tau.size > 1 else np.zeros_like(tau)
    edf = _edf_for(local, curve.m, curve.n)
    scale = np.maximum(A.max(axis=0), 1e-300)
    An = A / scale
    p = np.zeros(A.shape[1])
    for _ in range(iters):
        w = np.sqrt(edf / 2.0) / np.maximum(mu_model, 1e-300)
        pn, _ = nnls(An * w[:, None], y * w)
        p = pn / scale
        mu_new = A @ p
        if not np.all(mu_new > 0):
            mu_new = np.maximum(mu_new, 1e-3 * y)
        slope = (A * S) @ p / mu_new
        edf = _edf_for(slope, curve.m, curve.n)
        done = np.allclose(mu_new, mu_model, rtol=1e-6)
        mu_model = mu_new
        if done:
            break
    r = y / mu_model
    dev = float(np.sum(edf * (r - 1.0 - np.log(r))))
    return p, mu_model, dev, edf


def _best(curve: AllanCurve) -> _Fit:
    """N + K, with the flicker floor B, the quantisation Q and the ramp R admitted by evidence."""
    fit = _irls(curve, ("N", "K"), None)
    for extra, gain in (("B", FLOOR_DEVIANCE), ("Q", NUISANCE_DEVIANCE), ("R", NUISANCE_DEVIANCE)):
        names = tuple(n for n in _COLS if n in fit.names or n == extra)
        trial = _irls(curve, names, None)
        if fit.deviance - trial.deviance > gain:
            fit = trial
    return fit


# correlation between the Allan-variance estimates at different τ (they share data)
CORR_OCTAVES = 64  # pairs further apart than this many octaves are taken as uncorrelated
_CORR_MIN_M = 8  # pairs are evaluated at a rate decimated so that the shorter τ spans >= this many samples
_CORR_GRID = 1 << 12  # frequency points in (0, 1/2] cycles/sample


def _h2(f, m):
    """|H_m(f)|² of the Allan second difference of m-sample means (f in cycles/sample)."""
    s = np.sin(np.pi * f)
    return 4.0 * np.sin(np.pi * f * m) ** 4 / (s * s)


def _term_psd(name: str, f, dt: float, T: float | None):
    """Two-sided discrete PSD shape of a term at sample period dt (unnormalised)."""
    s2 = np.sin(np.pi * f) ** 2
    if name == "N":
        return np.ones_like(f)
    if name == "K":
        return 1.0 / s2
    if name == "Q":
        return s2
    if name == "B" and T is not None:
        phi = math.exp(-dt / T)
        return (1.0 - phi * phi) / (1.0 - 2.0 * phi * np.cos(2.0 * np.pi * f) + phi * phi)
    if name == "B":
        return 1.0 / np.sqrt(s2)  # flicker: 1/f
    return np.zeros_like(f)  # R: a ramp, no noise


def avar_correlation(tau: np.ndarray, dt: float, names, coef, T: float | None) -> np.ndarray:
    """Correlation matrix of the overlapping Allan-variance estimates at τ (octaves) for a fitted model.

    Long-record approximation: cov(σ̂²_i, σ̂²_j) ∝ ∫ |H_i|²|H_j|² S² df, with S the model's rate PSD.
    Each pair is evaluated at a sample period decimated so that the shorter τ spans ≥ 8 samples (the
    continuum limit), on a frequency grid that resolves the longer τ.
    """
    n = tau.size
    R = np.eye(n)
    f = (np.arange(_CORR_GRID) + 0.5) / (2.0 * _CORR_GRID)
    for i in range(n):
        for j in range(i + 1, min(n, i + 1 + CORR_OCTAVES)):
            d = max(dt, tau[i] / _CORR_MIN_M)
            mi, mj = max(int(round(tau[i] / d)), 1), max(int(round(tau[j] / d)), 1)
            hi, hj = _h2(f, mi), _h2(f, mj)
            S = np.zeros_like(f)
            cols_i = _columns(np.array([tau[i]]), T)
            for k, c in zip(names, coef):
                if c <= 0 or k == "R":
                    continue
                shape = _term_psd(k, f, d, T)
                norm = np.mean(hi * shape) / (2.0 * mi * mi)  # the shape's Allan variance at τ_i
                S += shape * (c * cols_i[k][0] / norm)
            num = np.mean(hi * hj * S * S)
            den = math.sqrt(np.mean(hi * hi * S * S) * np.mean(hj * hj * S * S))
            R[i, j] = R[j, i] = num / den if den > 0 else 0.0
    return R


@dataclass
class Term:
    """One fitted term: value and 95 % interval in SI deviation units, or None with the reason."""

    value: float | None
    interval: tuple[float, float] | None
    upper: float | None = None  # 95 % upper bound when not identified
    note: str = ""


@dataclass
class AxisFit:
    """The noise fit of one axis (SI units)."""

    sensor: str  # 'gyro' or 'accel'
    axis: str  # 'x', 'y', 'z'
    curve: AllanCurve | None
    white: Term
    instability: Term  # B (Allan-floor definition)
    random_walk: Term
    correlation_time: Term
    quantisation: Term | None = None
    ramp: Term | None = None
    model: str = ""  # the terms fitted, e.g. 'N+B+K' (B: flicker floor) or 'N+GM+K' (Gauss–Markov bump)
    notes: list[str] = field(default_factory=list)
    fit: _Fit | None = None

    def model_adev(self, tau) -> dict[str, np.ndarray]:
        """Each fitted term's Allan deviation at τ (s), for the plot."""
        if self.fit is None:
            return {}
        cols = _columns(np.asarray(tau, dtype=float), self.fit.T)
        return {k: np.sqrt(cols[k] * c) for k, c in zip(self.fit.names, self.fit.coef) if c > 0}


def _var_interval(c: float, var: float, level: float = LEVEL) -> tuple[float, float, float]:
    """(lo, hi, ν) of a variance-like coefficient c ≥ 0 with sampling variance var (Satterthwaite)."""
    if not (np.isfinite(var) and var > 0):
        return (c, c, np.inf) if c > 0 else (0.0, 0.0, 0.0)
    nu = 2.0 * c * c / var
    if c <= 0 or nu < 0.5:  # at the bound, or hardly determined: a one-sided normal bound
        return 0.0, float(c + stats.norm.ppf(0.5 + level / 2) * math.sqrt(var)), float(nu)
    lo = c * nu / stats.chi2.ppf(0.5 + level / 2, nu)
    hi = c * nu / stats.chi2.ppf(0.5 - level / 2, nu)
    return float(lo), float(hi), float(nu)


def rate_hz(curve: AllanCurve) -> float:
    """Sample rate (Hz) of the record behind a curve."""
    return float(curve.m[0] / curve.tau[0])


def _refine_T(c: AllanCurve, names, Ts, dev, i) -> _Fit:
    """The Gauss–Markov fit at the minimum of a parabola through the deviance at grid points i−1, i, i+1 (log T)."""
    if 0 < i < len(Ts) - 1:
        x = np.log(Ts[i - 1 : i + 2])
        a, b, _ = np.polyfit(x, dev[i - 1 : i + 2], 2)
        if a > 0:
            T = float(np.exp(np.clip(-b / (2 * a), x[0], x[2])))
            f = _irls(c, names, T)
            if f.deviance <= dev[i]:
                return f
    return _irls(c, names, float(Ts[i]))


def _with_log_T(fit: _Fit, tau: np.ndarray) -> _Fit:
    """The fit with one more design column, ∂σ²/∂ln T, so that the sandwich covariance includes the
    correlation time (linearised) and its uncertainty reaches the other terms."""
    jb = fit.names.index("B")
    h = 1e-4
    x = tau / fit.T
    dg = (nf.gm_avar_shape(x / (1 + h)) - nf.gm_avar_shape(x / (1 - h))) / (np.log1p(h) - np.log1p(-h))
    col = fit.coef[jb] * dg
    A = np.column_stack([fit.A, col])
    coef = np.append(fit.coef, 1.0)  # marks the column as active
    return _Fit(fit.names + ("lnT",), coef, fit.cov, fit.deviance, fit.mu, fit.edf, fit.T, A)


def _terms(c: AllanCurve, fit: _Fit, use_gm: bool, duration_s: float, notes: list, R: np.ndarray | None = None) -> dict:
    """Values and intervals of N, B, K, T (and Q, R when present) of one fit, SI deviation units."""
    # the estimates at neighbouring τ share data: their correlation (from the fitted model) enters every interval
    if R is None:
        R = avar_correlation(c.tau, 1.0 / rate_hz(c), fit.names, fit.coef, fit.T)
    cov = _with_log_T(fit, c.tau).sandwich(R) if use_gm else fit.sandwich(R)
    dof = max(c.tau.size - len(fit.names) - (1 if use_gm else 0), 1)
    inflate = 1.0
    if fit.deviance > stats.chi2.ppf(0.95, dof):
        inflate = fit.deviance / dof
        notes.append(
            f"the noise model does not fit this Allan curve well (deviance {fit.deviance:.3g} on {dof} dof): "
            f"intervals widened by {math.sqrt(inflate):.2g}x; the log may hold effects the model lacks (temperature, vibration)"
        )
    z = stats.norm.ppf(0.5 + LEVEL / 2)
    sq = math.sqrt

    def term(name: str, to_dev, label: str, slope_text: str) -> Term:
        if name not in fit.names:
            return Term(None, None, None, f"{label}: not identifiable from this log (no evidence for a region of slope {slope_text})")
        j = fit.names.index(name)
        val = float(fit.coef[j])
        lo, hi, nu = _var_interval(val, float(cov[j, j]) * inflate)
        if val > 0 and nu >= DETECT_EDF:
            return Term(to_dev(val), (to_dev(lo), to_dev(hi)))
        return Term(None, None, to_dev(hi), f"{label}: not identifiable from this log (no significant region of slope {slope_text} "
                    f"in tau = {c.tau[0]:.3g}..{c.tau[-1]:.3g} s)")

    out = {"N": term("N", sq, "white noise", "-1/2"), "K": term("K", sq, "random walk", "+1/2")}
    if use_gm:
        out["B"] = term("B", lambda v: float(nf.instability_from_gm_sigma(sq(v))), "bias instability", "0 (a Gauss-Markov bump)")
    else:
        out["B"] = term("B", sq, "bias instability", "0")
    out["T"] = Term(None, None, None, "correlation time: not identifiable from this log (no resolved Gauss-Markov bump; "
                    "a flat part, if any, is taken as flicker noise)")
    if use_gm:
        sd = math.sqrt(max(float(cov[-1, -1]), 0.0) * inflate)
        t_lo, t_hi = fit.T * math.exp(-z * sd), fit.T * math.exp(z * sd)
        if out["B"].value is not None and t_hi * GM_SPAN <= duration_s and t_hi / t_lo <= 10.0:
            out["T"] = Term(float(fit.T), (t_lo, t_hi))
        else:
            why = (f"a Gauss-Markov bias needs a log several ({GM_SPAN:g}) correlation times long" if t_hi * GM_SPAN > duration_s
                   else "the bump is too weak to locate")
            out["T"] = Term(None, None, None, f"correlation time: not identifiable from this log ({why}; 95% range {t_lo:.3g}..{t_hi:.3g} s)")
    out["Q"] = term("Q", sq, "quantisation", "-1") if "Q" in fit.names else None
    out["R"] = term("R", sq, "rate ramp", "+1") if "R" in fit.names else None
    return out


def _span(a: Term, b: Term) -> Term:
    """a's value with an interval spanning a's and b's."""
    if a.value is None:
        return a
    if b.value is not None:
        return Term(a.value, (min(a.interval[0], b.interval[0]), max(a.interval[1], b.interval[1])))
    if b.upper is not None:
        return Term(a.value, (min(a.interval[0], 0.0), max(a.interval[1], b.upper)))
    return a


def fit_axis(curve: AllanCurve, duration_s: float, sensor: str = "gyro", axis: str = "x") -> AxisFit:
    """Fit the noise model to one axis's Allan curve; see the module docstring for the method."""
    keep = curve.m >= FIRST_TAU_SAMPLES
    c = AllanCurve(curve.tau[keep], curve.avar[keep], curve.m[keep], curve.n)
    notes: list[str] = []
    fl = _best(c)
    # Gauss–Markov alternative over a grid of correlation times inside the τ range (same nuisance terms)
    names = tuple(n for n in _COLS if n in fl.names or n == "B")
    Ts = np.geomspace(2.0 * c.tau[0], c.tau[-1], GM_GRID)
    gm = [_irls(c, names, T) for T in Ts]
    dev = np.array([f.deviance for f in gm])
    i = int(np.argmin(dev))
    # a bump whose peak (τ ≈ 1.89 T) is not at least an octave inside the curve is a random walk, not a bump
    resolved = Ts[i] * nf.GM_PEAK_X <= c.tau[-1] / 2.0 and gm[i].coef[gm[i].names.index("B")] > 0
    gain = GM_DEVIANCE if "B" in fl.names else GM_DEVIANCE + FLOOR_DEVIANCE
    use_gm = resolved and dev[i] + gain < fl.deviance
    fit = _refine_T(c, names, Ts, dev, i) if use_gm else fl
    if use_gm and not fit.coef[fit.names.index("B")] > 0:
        fit, use_gm = fl, False
    c.edf = fit.edf
    terms = _terms(c, fit, use_gm, duration_s, notes)
    if use_gm:
        # the linearised correlation time understates a skewed likelihood: the intervals also span the fits
        # at every grid T inside the profile region (deviance within 3.84 of the minimum, scaled by the
        # ratio of the correlated to the independent variance of the bump's coefficient)
        R = avar_correlation(c.tau, 1.0 / rate_hz(c), fit.names, fit.coef, fit.T)
        jb = fit.names.index("B")
        widen = max(float(fit.sandwich(R)[jb, jb] / fit.cov[jb, jb]), 1.0) if fit.cov[jb, jb] > 0 else 1.0
        for j in np.flatnonzero(dev <= fit.deviance + stats.chi2.ppf(LEVEL, 1) * widen):
            if not gm[j].coef[gm[j].names.index("B")] > 0:
                continue
            alt = _terms(c, gm[j], False, duration_s, [], R)
            for k in ("N", "K"):
                terms[k] = _span(terms[k], alt[k])
            cj = float(gm[j].sandwich(R)[jb, jb])
            lo, hi, _ = _var_interval(float(gm[j].coef[jb]), cj)
            b = terms["B"]
            if b.value is not None:
                conv = lambda v: float(nf.instability_from_gm_sigma(math.sqrt(v)))  # noqa: E731
                terms["B"] = Term(b.value, (min(b.interval[0], conv(lo)), max(b.interval[1], conv(hi))))
    # the other reading of the floor, when the data can hardly tell them apart: the intervals span both
    other = None
    if use_gm and abs(fl.deviance - fit.deviance) <= AMBIGUOUS_DEVIANCE:
        other = fl
    elif not use_gm and resolved and "B" in fl.names and abs(dev[i] - fl.deviance) <= AMBIGUOUS_DEVIANCE:
        other = _refine_T(c, names, Ts, dev, i)
    if other is not None:
        alt = _terms(c, other, other.T is not None, duration_s, [])
        for k in ("N", "B", "K"):
            terms[k] = _span(terms[k], alt[k])
        notes.append("the flat part fits a flicker floor and a Gauss-Markov bump about equally well "
                     f"(deviances {fl.deviance:.3g} and {dev[i]:.3g}): the intervals span both readings")
        if use_gm:
            terms["T"] = Term(None, None, None, "correlation time: not identifiable from this log (a flicker floor fits about as well)")
    if "B" not in fit.names:  # no floor in the model: its 95 % upper bound from the fit with one
        with_b = _terms(c, _irls(c, names, None), False, duration_s, [])["B"]
        terms["B"] = Term(None, None, with_b.upper if with_b.value is None else with_b.interval[1], terms["B"].note)
    white, rw, inst, corr, quant, ramp = (terms[k] for k in ("N", "K", "B", "T", "Q", "R"))
    if ramp is not None and ramp.value is not None:
        notes.append("a rate ramp (slope +1: temperature or tilt drift) is present; it is fitted separately from the random walk")
    for t in (white, inst, rw, corr):
        if t.note:
            notes.append(t.note)
    label = "+".join(("GM" if (k == "B" and use_gm) else k) for k, v in zip(fit.names, fit.coef) if v > 0)
    return AxisFit(sensor, axis, c, white, inst, rw, corr, quant, ramp, label, notes, fit)
