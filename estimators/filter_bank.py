"""The filters' shared inference: covariance hygiene, the initial-heading hyper-parameters, and the
Gaussian-sum bank over initial-heading hypotheses (``Bank``, ``run_bank``).

A wide initial-heading prior is a Gaussian sum: a single filter started with σ ≈ 104° linearises its
first updates at headings the noise throws tens of degrees off and bakes that in. The models the bank
runs are ``filter_spatial.SpatialModel`` and ``filter_planar.PlanarModel``.

Evaluation: node k_e = the last node at or before each evaluation time (at least node 1); the filter
has then used the gyro preintegrals and levelling of bins 0 .. k_e−1, the data of the smoothers'
graph up to node k_e.
"""

from __future__ import annotations

import numpy as np

from northbench.scenarios.geometry import UNIFORM_HEADING_SIGMA, wrap_angle
from northbench.scenarios.measurement import COMPENSATIONS


# --- covariance hygiene -------------------------------------------------------------------------------
def symmetrise(P):
    return 0.5 * (P + P.T)


def condition(P, floor=1e-18):
    """Symmetric positive-definite copy of P: symmetrise; if Cholesky fails, clip the eigenvalues of the
    correlation matrix at ``floor`` (relative); non-finite entries reset to a diagonal of finite ones."""
    P = 0.5 * (P + P.T)
    if not np.isfinite(P).all():
        d = np.where(np.isfinite(np.diag(P)) & (np.diag(P) > 0), np.diag(P), 1.0)
        return np.diag(d)
    try:
        np.linalg.cholesky(P)
        return P
    except np.linalg.LinAlgError:
        pass
    d = np.sqrt(np.maximum(np.abs(np.diag(P)), 1e-300))
    C = P / np.outer(d, d)
    w, V = np.linalg.eigh(C)
    C = (V * np.maximum(w, floor)) @ V.T
    P = C * np.outer(d, d)
    return 0.5 * (P + P.T)


def robust_sqrt(A):
    """Upper Cholesky factor (filterpy's convention: rows used), symmetric eigen square root if A is only semi-definite."""
    try:
        return np.linalg.cholesky(A).T
    except np.linalg.LinAlgError:
        A = 0.5 * (A + A.T)
        w, V = np.linalg.eigh(A)
        return (V * np.sqrt(np.maximum(w, 0.0))) @ V.T


# --- hyper-parameter resolution ------------------------------------------------------------------------
def resolve_initial_heading(initial_heading_deg, initial_heading_sigma_deg) -> tuple[float, float]:
    """(ψ0, σ0) in rad: None heading → 0; None σ → the σ of a heading uniform on the circle."""
    psi0 = 0.0 if initial_heading_deg is None else float(np.radians(float(initial_heading_deg)))
    if initial_heading_sigma_deg is None:
        s0 = UNIFORM_HEADING_SIGMA
    else:
        s0 = float(np.radians(float(initial_heading_sigma_deg)))
        if not np.isfinite(s0) or s0 <= 0:
            raise ValueError(f"initial_heading_sigma_deg must be > 0, got {initial_heading_sigma_deg!r}")
        s0 = min(s0, UNIFORM_HEADING_SIGMA)
    if not np.isfinite(psi0):
        raise ValueError(f"initial_heading_deg must be finite, got {initial_heading_deg!r}")
    return float(wrap_angle(psi0)), s0


def check_params(compensation, bin_s, process_noise_scale):
    if compensation not in COMPENSATIONS:
        raise ValueError(f"compensation must be one of {COMPENSATIONS}, got {compensation!r}")
    if not (np.isfinite(process_noise_scale) and process_noise_scale > 0):
        raise ValueError(f"process_noise_scale must be > 0, got {process_noise_scale!r}")
    if not (np.isfinite(bin_s) and bin_s > 0):
        raise ValueError(f"bin_s must be > 0, got {bin_s!r}")


def heading_hypotheses(psi0: float, sigma0: float, count: int):
    """Gaussian-sum prior over the initial heading: [(ψ_j, σ_c, log w_j)].

    One component (ψ0, σ0) when count ≤ 1 or σ0 ≤ the component σ; otherwise ``count`` components
    at ψ0 + 2πj/count with σ_c = π/count (half the spacing), weighted by the wrapped-normal prior of
    variance σ0² − σ_c² (equal weights for an unknown heading); negligible components dropped.
    """
    count = int(count)
    sc = np.pi / max(count, 1)
    if count <= 1 or sigma0 <= sc:
        return [(psi0, sigma0, 0.0)]
    psi = wrap_angle(psi0 + 2.0 * np.pi * np.arange(count) / count)
    if sigma0 >= UNIFORM_HEADING_SIGMA * (1.0 - 1e-9):
        logw = np.zeros(count)
    else:
        v = sigma0**2 - sc**2
        d = wrap_angle(psi - psi0)
        logw = np.logaddexp.reduce(np.stack([-0.5 * (d + 2 * np.pi * m) ** 2 / v for m in (-1, 0, 1)]), axis=0)
    logw = logw - logw.max()
    return [(float(p), float(sc), float(w)) for p, w in zip(psi, logw) if w > np.log(1e-6)]


def gaussian_loglik(y, S, SI=None):
    """log N(y; 0, S) of an innovation (1- or 2-dimensional; SI = S⁻¹ if known)."""
    y = np.atleast_1d(np.asarray(y, dtype=float)).ravel()
    S = np.atleast_2d(S)
    if y.size == 1:
        det = float(S[0, 0])
        q = float(y[0] * y[0] / det) if det > 0 else np.inf
    elif y.size == 2:
        det = float(S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0])
        SI = np.linalg.inv(S) if SI is None else SI
        q = float(y @ SI @ y)
    else:
        sign, logdet = np.linalg.slogdet(S)
        det = np.exp(logdet) if sign > 0 else 0.0
        q = float(y @ np.linalg.solve(S, y)) if det > 0 else np.inf
    if not (det > 0 and np.isfinite(q)):
        return -np.inf
    return float(-0.5 * (q + np.log(det) + y.size * np.log(2.0 * np.pi)))


def mixture_report(rows, logw):
    """Moment-matched mixture of per-component reports (heading, σ, initial heading, σ, bias, σ)."""
    w = np.exp(np.asarray(logw) - np.max(logw))
    w = w / w.sum()
    if len(rows) == 1:
        return rows[0]

    def circ(h, s):
        h, s = np.asarray(h), np.asarray(s)
        m = float(np.angle(np.sum(w * np.exp(1j * h))))
        v = float(np.sum(w * (s**2 + wrap_angle(h - m) ** 2)))
        return m, float(np.sqrt(v)) if np.isfinite(v) and v > 0 else float("inf")

    h, s = circ([r[0] for r in rows], [r[1] for r in rows])
    h0, s0 = circ([r[2] for r in rows], [r[3] for r in rows])
    b = np.array([r[4] for r in rows])
    bs = np.array([r[5] for r in rows])
    bm = w @ b
    with np.errstate(invalid="ignore"):
        bv = w @ (bs**2 + (b - bm) ** 2)
    return h, s, h0, s0, bm, np.sqrt(np.where(bv > 0, bv, np.inf))


PRUNE_WEIGHT = 1e-6  # relative weight below which a heading hypothesis is dropped
MERGE_EVERY = 5  # bins between merging tests


class Bank:
    """Gaussian-sum filter over initial-heading hypotheses (a bank of filters weighted by the likelihood of
    their innovations), collapsing to a single filter as soon as the data decide.

    A single filter started from an unknown heading (σ ≈ 104°) linearises its first updates at headings
    the noise throws tens of degrees off, and bakes that in.
    Components of σ = π/count (22.5° for 8) keep every linearisation within reach of the truth for the
    component nearest it; components whose innovations disagree lose weight and are pruned below
    PRUNE_WEIGHT, and components that converge to the same initial and current heading (within their
    1σ) merge (the heavier is kept, weights add). The report is the moment-matched mixture, so σ
    includes the spread between surviving hypotheses.

    new_step(model, ψ, σ) → a filter with ``step(k) → log-likelihood``, ``headings()``;
    component_report(filter, k) → (heading, σ, initial heading, σ, bias, bias σ).
    ``advance(k_end)`` runs the bins up to node k_end (a stream calls it as bins arrive, a batch run
    once per evaluation time); ``report()`` is the mixture at the last node run.
    """

    def __init__(self, model, hyps, new_step, component_report):
        self.model = model
        self.component_report = component_report
        self.comps = [[new_step(model, psi, sig), float(lw)] for psi, sig, lw in hyps]
        n = len(self.comps)
        self.info = {"heading_hypotheses": n, "hypotheses_left": n, "single_hypothesis_after_s": 0.0 if n == 1 else None}
        self.t0 = float(model.node_time(0))
        self.k = 0  # next bin to run
        if n == 1:
            self.comps[0][0].want_ll = False

    def advance(self, k_end: int) -> None:
        model = self.model
        for k in range(self.k, k_end):
            comps = self.comps
            for c in comps:
                ll = c[0].step(k)
                c[1] += ll if np.isfinite(ll) else -1e6
            if len(comps) > 1:
                mx = max(c[1] for c in comps)
                for c in comps:
                    c[1] -= mx
                comps = [c for c in comps if c[1] > np.log(PRUNE_WEIGHT)]
                if len(comps) > 1 and k % MERGE_EVERY == MERGE_EVERY - 1:
                    comps = _merge(comps)
                if len(comps) == 1:
                    self.info["single_hypothesis_after_s"] = model.node_time(k + 1) - self.t0
                    comps[0][0].want_ll = False
                self.comps = comps
        self.k = max(self.k, k_end)

    def report(self):
        """(heading, σ, initial heading, σ, bias, bias σ) of the mixture at node ``self.k``."""
        rows = [self.component_report(c[0], self.k) for c in self.comps]
        return mixture_report(rows, [c[1] for c in self.comps])

    def summary(self) -> dict:
        info = dict(self.info, hypotheses_left=len(self.comps))
        best = max(self.comps, key=lambda c: c[1])[0]
        # whitened residuals of the most likely filter: mean NIS per measurement dimension (1 when consistent)
        info["nis_per_dof"] = float(best.nis / best.nis_dof) if getattr(best, "nis_dof", 0) else None
        return info


def run_bank(model, hyps, new_step, component_report, eval_k, add) -> dict:
    """The ``Bank`` over all of ``model``'s bins, reporting (``add``) at the nodes ``eval_k``; returns its summary."""
    bank = Bank(model, hyps, new_step, component_report)
    for k in eval_k:
        bank.advance(int(k))
        add(*bank.report())
    bank.advance(model.K)
    return bank.summary()


def _merge(comps):
    heads = [c[0].headings() for c in comps]
    order = sorted(range(len(comps)), key=lambda i: -comps[i][1])
    keep: list[int] = []
    for i in order:
        h0i, s0i, hi, si = heads[i]
        for j in keep:
            h0j, s0j, hj, sj = heads[j]
            if abs(wrap_angle(h0i - h0j)) < max(s0i, s0j) and abs(wrap_angle(hi - hj)) < max(si, sj):
                comps[j][1] = float(np.logaddexp(comps[j][1], comps[i][1]))
                break
        else:
            keep.append(i)
    return [comps[i] for i in keep]
