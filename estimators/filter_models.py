"""Shared math of the filters (``ekf``, ``ukf``, ``ekf-rts``): the smoothers' measurement models and sensor
noise (``spatial_graph``, ``planar``, ``preintegration``) written as recursive error-state models, so
that filter against smoother differs in the inference only.

Spatial model (error-state, multiplicative on SO(3)). Nominal: attitude R (3×3), biases b = [b_g, b_a]
and a clone R_0 of the initial attitude. Error state (12):

    δx = [φ (3), δb_g (3), δb_a (3), φ_0 (3)]      R_true = Exp(φ)·R   (left, navigation-frame tangent)

The left (navigation-frame) error is chosen because in the ``exact`` compensation (attitudes relative
to the navigation frame frozen at t0, an inertial frame) it does not move under propagation,
φ⁺ = φ + R⁺·J·δb_g + R⁺·η (F_φφ = I), and its third component is the heading error itself for a level
platform (a heading prior is diag(σ_tilt², σ_tilt², σ_ψ²) in these axes). The heading Jacobian in
these coordinates is j_body(C_nb)·Rᵀ (the body-tangent ``heading_jacobian_body`` of gtsam's
convention, with the body covariance Rᵀ·P_φ·R). φ_0 is a stochastic clone of the error at node 0
(constant, correlated through P): the initial heading and its 1σ are those of a fixed-point smoother.

Per bin k: at node k the levelling update of the smoothers' levelling factor,
P·(|f|·Rᵀ·up_k + M̄_k·b_a − f(b_g)) with σ = up_sigma·|f| — M̄ = Mᵀ/Δt the mean rotation of the bin
(a body-fixed accelerometer bias averaged in bin-start axes), f(b_g) = f + dfdb·(b_g − b̂) (the partial
rotations depend on the gyro bias); then the gyro preintegral moves node k to node k+1: ``exact``
R⁺ = R·ΔR(b̂), up_k = Exp(ω_ie^n·(t_mid − t0))·(−ẑ); ``zeroth`` R⁺ = R·Exp(Log ΔR(b̂) − Δt·Rᵀω_ie^n)
(the paper's eq. 14), attitudes in the local navigation frame, up_k turned by the Earth over half a
bin. Process noise: the preintegral covariance (``bins.cov``) and the bias random walk
(``bias_walk_psd``), times ``process_noise_scale``.

Planar model (the paper's §V): nominal [ψ, b_x, b_z, ψ_0] with ψ_0 the clone of the initial heading,
additive (wrapped) error. Predict ψ⁺ = ψ + Δψ_k + Ω sin L·Δt − b_z·Δt; update with Z_k = ∫ω_x and the
zeroth-order (Ω_h cos ψ·Δt + b_x·Δt) or exact (Ω_h(cos ψ·C_k − sin ψ·S_k) + b_x·Δt) prediction.

Scaling: biases are carried in units of their prior σ (gyro 1°/h is 4.8e-6 rad/s), so that every
state is O(1) against its prior and the positive-definiteness repair (``condition``) acts on a
correlation-like matrix; the models return F, Q, H in those scaled units.

A wide initial-heading prior is a Gaussian sum (``run_bank``): a single filter started with σ ≈ 104°
linearises its first updates at headings the noise throws tens of degrees off and bakes that in.

Evaluation: node k_e = the last node at or before each evaluation time (at least node 1); the filter
has then used the gyro preintegrals and levelling of bins 0 .. k_e−1, the data of the smoothers'
graph up to node k_e.
"""

from __future__ import annotations

import math

import numpy as np

from northbench.scenarios.earth import OMEGA_IE, earth_rate_ned, heading_from_matrix, heading_jacobian_body, level_from_specific_force
from northbench.scenarios.rotations import across, quat_from_euler_zyx, quat_to_matrix, skew

from .preintegration import Bins, preintegrate

COMPENSATIONS = ("exact", "zeroth")
UNKNOWN_HEADING_SIGMA = np.pi / np.sqrt(3.0)  # σ of a heading uniform on the circle (103.9°)
TILT_PRIOR_SIGMA = 0.1  # rad: a weak prior on the initial tilt (the first levelling fixes it)
MIN_GYRO_BIAS_SIGMA = 1e-12  # rad/s, as the smoothers floor a "known" bias
MIN_ACCEL_BIAS_SIGMA = 1e-9  # m/s²
MIN_ANGLE_NOISE = 1e-20  # rad² per bin: keeps P definite with noiseless gyros
KARCHER_SPREAD = 0.2  # rad


# --- SO(3) helpers (single and batched) -------------------------------------------------------------
def so3_exp(w):
    """Exp of rotation vectors (..., 3) → (..., 3, 3), Rodrigues with series near zero."""
    w = np.asarray(w, dtype=float)
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    xx, yy, zz = x * x, y * y, z * z
    th2 = xx + yy + zz
    small = th2 < 1e-10
    th = np.sqrt(np.where(small, 1.0, th2))
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(th) / th)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / (th * th))
    xy, xz, yz = b * x * y, b * x * z, b * y * z
    ax, ay, az = a * x, a * y, a * z
    R = np.empty(w.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1.0 - b * (yy + zz)
    R[..., 0, 1] = xy - az
    R[..., 0, 2] = xz + ay
    R[..., 1, 0] = xy + az
    R[..., 1, 1] = 1.0 - b * (xx + zz)
    R[..., 1, 2] = yz - ax
    R[..., 2, 0] = xz - ay
    R[..., 2, 1] = yz + ax
    R[..., 2, 2] = 1.0 - b * (xx + yy)
    return R


def so3_log(R):
    """Log of rotation matrices (..., 3, 3) → rotation vectors (..., 3), principal (|θ| ≤ π), stable near π."""
    R = np.asarray(R, dtype=float)
    tr = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) * 0.5, -1.0, 1.0)
    v = 0.5 * np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    s = np.linalg.norm(v, axis=-1)
    th = np.arctan2(s, tr)
    small = s < 1e-7
    k = np.where(small, 1.0 + th**2 / 6.0, th / np.where(small, 1.0, s))
    out = v * k[..., None]
    near_pi = small & (tr < 0.0)
    if np.any(near_pi):  # θ ≈ π: axis from the symmetric part
        Rp = R[near_pi]
        B = 0.5 * (Rp + np.swapaxes(Rp, -1, -2)) - tr[near_pi][:, None, None] * np.eye(3)  # (1 − cos θ)·n nᵀ
        i = np.argmax(np.diagonal(B, axis1=-2, axis2=-1), axis=-1)
        n = B[np.arange(i.size), :, i]
        n = n / np.linalg.norm(n, axis=-1, keepdims=True)
        vp = v[near_pi]
        sign = np.where(np.einsum("...i,...i->...", n, vp) < 0, -1.0, 1.0)
        out[near_pi] = n * (sign * th[near_pi])[..., None]
    return out


def exp1(w):
    """Exp of one rotation vector (fast path for the per-bin loop)."""
    x, y, z = float(w[0]), float(w[1]), float(w[2])
    th2 = x * x + y * y + z * z
    if th2 < 1e-10:
        a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    return np.array(
        [
            [1.0 - b * (yy + zz), b * xy - a * z, b * xz + a * y],
            [b * xy + a * z, 1.0 - b * (xx + zz), b * yz - a * x],
            [b * xz - a * y, b * yz + a * x, 1.0 - b * (xx + yy)],
        ]
    )


def skew1(v):
    """[v]× of one 3-vector (a fast scalar form for the per-bin loops)."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def left_jacobian(w):
    """Left Jacobian of Exp at a rotation vector: Exp(w + δ) ≈ Exp(J_l(w)·δ)·Exp(w)."""
    W = skew1(w)
    th2 = float(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    if th2 < 1e-10:
        return np.eye(3) + 0.5 * W + W @ W / 6.0
    th = math.sqrt(th2)
    return np.eye(3) + (1.0 - math.cos(th)) / th2 * W + (th - math.sin(th)) / (th2 * th) * (W @ W)


def cross(a, b):
    """Row-wise cross products of (m, 3) arrays (either may be one (3,) vector)."""
    out = np.empty(a.shape if a.ndim >= b.ndim else b.shape)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def rotate(w, u):
    """Exp(w_i)·u for rotation vectors w (m, 3) and one vector u (3,) (vector Rodrigues)."""
    th2 = (w * w).sum(-1)
    small = th2 < 1e-10
    th = np.sqrt(np.where(small, 1.0, th2))
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(th) / th)[:, None]
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / (th * th))[:, None]
    wu = cross(w, u)
    return u + a * wu + b * cross(w, wu)


def jr_inv_apply(a, v):
    """J_r⁻¹(a_i)·v_i row-wise: Log(Exp(a)·Exp(v)) ≈ a + J_r⁻¹(a)·v for small v."""
    th2 = (a * a).sum(-1)
    small = th2 < 1e-6
    th = np.sqrt(np.where(small, 1.0, th2))
    c = np.where(small, 1.0 / 12.0 + th2 / 720.0, 1.0 / (th * th) - (1.0 + np.cos(th)) / (2.0 * th * np.sin(th)))[:, None]
    av = cross(a, v)
    return v + 0.5 * av + c * cross(a, av)


def wrap_rotvec(v):
    """Rotation vectors (..., 3) mapped to the principal ball |θ| ≤ π (same rotation)."""
    v = np.asarray(v, dtype=float)
    th2 = (v * v).sum(-1)
    if th2.max(initial=0.0) <= np.pi**2:
        return v
    th = np.sqrt(th2)[..., None]
    thw = np.mod(th + np.pi, 2.0 * np.pi) - np.pi
    return np.where(th > np.pi, v * (thw / np.where(th > 0, th, 1.0)), v)


def _wrap_blocks(d):
    """Wrap the rotation-vector blocks 0:3 and 9:12 of (batched) spatial error states, in place."""
    if abs(d[..., 0:3]).max() < 1.8 and abs(d[..., 9:12]).max() < 1.8:  # every |θ| < √3·1.8 < π
        return d
    d[..., 0:3] = wrap_rotvec(d[..., 0:3])
    d[..., 9:12] = wrap_rotvec(d[..., 9:12])
    return d


def wrap(a):
    return np.mod(np.asarray(a, dtype=float) + np.pi, 2.0 * np.pi) - np.pi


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
        s0 = UNKNOWN_HEADING_SIGMA
    else:
        s0 = float(np.radians(float(initial_heading_sigma_deg)))
        if not np.isfinite(s0) or s0 <= 0:
            raise ValueError(f"initial_heading_sigma_deg must be > 0, got {initial_heading_sigma_deg!r}")
        s0 = min(s0, UNKNOWN_HEADING_SIGMA)
    if not np.isfinite(psi0):
        raise ValueError(f"initial_heading_deg must be finite, got {initial_heading_deg!r}")
    return float(wrap(psi0)), s0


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
    psi = wrap(psi0 + 2.0 * np.pi * np.arange(count) / count)
    if sigma0 >= UNKNOWN_HEADING_SIGMA * (1.0 - 1e-9):
        logw = np.zeros(count)
    else:
        v = sigma0**2 - sc**2
        d = wrap(psi - psi0)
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
        v = float(np.sum(w * (s**2 + wrap(h - m) ** 2)))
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
            if abs(wrap(h0i - h0j)) < max(s0i, s0j) and abs(wrap(hi - hj)) < max(si, sj):
                comps[j][1] = float(np.logaddexp(comps[j][1], comps[i][1]))
                break
        else:
            keep.append(i)
    return [comps[i] for i in keep]


def eval_nodes(node_time: np.ndarray, eval_times: np.ndarray) -> np.ndarray:
    """Node index reported at each evaluation time: the last node at or before it, at least 1."""
    k = np.searchsorted(node_time, np.asarray(eval_times, dtype=float) + 1e-9, side="right") - 1
    return np.clip(k, 1, node_time.size - 1).astype(int)


# --- the spatial error-state model ---------------------------------------------------------------------
class Nominal:
    """Nominal state of the spatial model (mutable): attitude R, biases b = [b_g, b_a] (physical units), clone R0."""

    __slots__ = ("R", "b", "R0")

    def __init__(self, R, b, R0):
        self.R, self.b, self.R0 = R, b, R0

    @property
    def bg(self):
        return self.b[0:3]

    @property
    def ba(self):
        return self.b[3:6]

    def copy(self) -> "Nominal":
        return Nominal(self.R.copy(), self.b.copy(), self.R0.copy())


class SpatialModel:
    n = 12
    n_core = 9  # without the clone
    PHI, BG, BA, PHI0 = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)

    def __init__(self, bins: Bins, latitude: float, sensor, compensation: str, psi0: float, sigma0: float, process_noise_scale: float = 1.0):
        s = sensor
        self.compensation = compensation
        self.omega = earth_rate_ned(latitude)
        self.t0 = float(bins.node_time[0])
        self.psi0, self.sigma0 = psi0, sigma0
        self.q = float(process_noise_scale)
        self.sbg = np.maximum(np.asarray(s.gyro.bias_sigma, dtype=float), MIN_GYRO_BIAS_SIGMA)
        self.sba = np.maximum(np.asarray(s.accel.bias_sigma, dtype=float), MIN_ACCEL_BIAS_SIGMA)
        self.d = np.concatenate([np.ones(3), self.sbg, self.sba, np.ones(3)])  # physical = d · scaled
        self.db = self.d[3:9]
        self.walk = np.asarray(s.gyro.bias_walk_psd(), dtype=float)
        self.I = np.eye(self.n)
        self.level0 = level_from_specific_force(bins.up[0])  # roll, pitch of the first bin
        self.set_bins(bins, 0)

    @staticmethod
    def preintegrate(record, sensor, bin_s: float, latitude: float) -> Bins:
        """The bins this model runs on, from ``record``."""
        N = np.asarray(sensor.gyro.noise_density, dtype=float)
        vrw = np.asarray(sensor.accel.noise_density, dtype=float)
        return preintegrate(record, bin_s, gyro_noise_density=N, accel_noise_density=vrw)

    def set_bins(self, b: Bins, k0: int):
        """Run on ``b``, whose node 0 is node ``k0`` of the record (a stream passes the bins it has not
        stepped yet; indices k stay those of the record)."""
        self.bins: Bins = b
        self.k0 = int(k0)
        self.K = self.k0 + b.K
        # levelling measurements (all bins at once)
        g = b.specific_force
        self.f = b.up * g[:, None]
        self.g = g
        self.Pk = across(np.where(g[:, None] > 0, self.f, np.array([0.0, 0.0, -1.0])))
        self.z = np.einsum("kij,kj->ki", self.Pk, self.f)
        sig = np.maximum(b.up_sigma * g, 1e-12)
        self.Rm = sig**2
        # "up" averaged over bin k in node-k axes (as the smoothers): exact, the inertial-frame up at mid-bin;
        # zeroth (navigation frame), up turned by the Earth over half a bin
        t_ref = self.t0 if self.compensation == "exact" else b.node_time[:-1]
        self.up_ref = -so3_exp(np.outer(b.t_mid - t_ref, self.omega))[:, :, 2]
        # fixed pieces of F, H
        self.F_zeroth = so3_exp(-self.omega * b.dt[:, None]) if self.compensation == "zeroth" else None
        # a body-fixed accelerometer bias, averaged in the bin-start frame like the specific force:
        # (1/Δt)∫ΔR(τ)dτ·b_a = Mᵀ/Δt·b_a (not b_a: the body turns during the bin)
        self.A = np.swapaxes(b.M, 1, 2) / b.dt[:, None, None]
        self.PA = self.Pk @ self.A
        self.H_ba = self.PA * self.sba[None, None, :]  # scaled
        # the mean specific force in the bin-start frame depends on the gyro bias through the partial
        # rotations: f(b_g) = f + dfdb·(b_g − b̂) (as the smoothers' levelling factor)
        self.PG = self.Pk @ b.dfdb
        self.H_bg = -self.PG * self.sbg[None, None, :]
        self.gU = g[:, None, None] * skew(self.up_ref)  # g·[up]×
        self.PB = np.concatenate([-self.PG, self.PA], axis=2)  # levelling against the biases [b_g, b_a]
        self.HB = np.concatenate([self.H_bg, self.H_ba], axis=2)  # … in scaled units
        self.b_ref = np.concatenate([b.bias_hat, np.zeros(3)])
        self.Rm2 = self.Rm[:, None, None] * np.eye(2)
        self.JS = b.J * self.sbg[None, None, :]  # ∂ΔR/∂(scaled bias)
        self.covq = (b.cov + MIN_ANGLE_NOISE * np.eye(3)) * self.q  # attitude noise (ΔR tangent), inflated
        self.Qwalk = (np.diag(self.walk / self.sbg**2)[None] * (b.dt * self.q)[:, None, None]) if np.any(self.walk > 0) else None

    def node_time(self, k: int) -> float:
        return float(self.bins.node_time[k - self.k0])

    # -- initial state
    def initial(self, psi0=None, sigma0=None):
        psi0 = self.psi0 if psi0 is None else psi0
        sigma0 = self.sigma0 if sigma0 is None else sigma0
        roll, pitch = self.level0
        C0 = quat_to_matrix(quat_from_euler_zyx(roll, pitch, psi0))
        nom = Nominal(C0.copy(), np.zeros(6), C0.copy())
        P = np.zeros((self.n, self.n))
        P0 = np.diag([TILT_PRIOR_SIGMA**2, TILT_PRIOR_SIGMA**2, sigma0**2])  # nav axes: heading about down
        P[self.PHI, self.PHI] = P0
        P[self.PHI0, self.PHI0] = P0
        P[self.PHI, self.PHI0] = P0
        P[self.PHI0, self.PHI] = P0
        P[self.BG, self.BG] = np.eye(3)
        P[self.BA, self.BA] = np.eye(3)
        return nom, P

    # -- propagation over bin k (updates the nominal in place); F, Q in scaled units
    def delta_R(self, k, bg):
        b = self.bins
        return b.dR[k - self.k0] @ exp1(b.J[k - self.k0] @ (bg - b.bias_hat))

    def propagate_nominal(self, nom: Nominal, k: int):
        dR = self.delta_R(k, nom.bg)
        if self.compensation == "exact":
            nom.R = nom.R @ dR
        else:
            c = so3_log(dR) - self.bins.dt[k - self.k0] * (nom.R.T @ self.omega)
            nom.R = nom.R @ exp1(c)
        return nom

    def propagate(self, nom: Nominal, k: int):
        self.propagate_nominal(nom, k)
        Rp = nom.R
        F = self.I.copy()
        if self.F_zeroth is not None:
            F[0:3, 0:3] = self.F_zeroth[k - self.k0]
        F[0:3, 3:6] = Rp @ self.JS[k - self.k0]
        Q = np.zeros((self.n, self.n))
        Q[0:3, 0:3] = Rp @ self.covq[k - self.k0] @ Rp.T
        if self.Qwalk is not None:
            Q[3:6, 3:6] = self.Qwalk[k - self.k0]
        return F, Q

    # -- levelling measurement at node k
    def measurement(self, nom: Nominal, k: int):
        PRt = self.Pk[k - self.k0] @ nom.R.T
        h = self.g[k - self.k0] * (PRt @ self.up_ref[k - self.k0]) + self.PB[k - self.k0] @ (nom.b - self.b_ref)
        H = np.empty((2, self.n))
        H[:, 0:3] = PRt @ self.gU[k - self.k0]
        H[:, 3:9] = self.HB[k - self.k0]
        H[:, 9:12] = 0.0
        return self.z[k - self.k0], h, H, self.Rm2[k - self.k0]

    # -- error injection (scaled δx) and covariance reset Jacobian
    def inject(self, nom: Nominal, dx: np.ndarray):
        nom.R = exp1(dx[0:3]) @ nom.R
        nom.b = nom.b + dx[3:9] * self.db
        nom.R0 = exp1(dx[9:12]) @ nom.R0
        return nom

    def reset_jacobian(self, dx):
        """Covariance reset after injecting dx (J_l of the attitude corrections); None when it is the identity
        to within 5e-5 relative (corrections below 1e-4 rad: P needs no such precision)."""
        if abs(dx[0:3]).max() < 1e-4 and abs(dx[9:12]).max() < 1e-4:
            return None
        G = self.I.copy()
        G[0:3, 0:3] = left_jacobian(dx[0:3])
        G[9:12, 9:12] = left_jacobian(dx[9:12])
        return G

    # -- frames and output
    def to_nav(self, k: int, R: np.ndarray) -> np.ndarray:
        """C_nb at node k from a filter attitude."""
        if self.compensation == "exact":
            return exp1(-self.omega * (self.bins.node_time[k - self.k0] - self.t0)) @ R
        return R

    def heading_sigma(self, C_nb, R, Pphi):
        j = heading_jacobian_body(C_nb) @ R.T  # nav-tangent (left) heading Jacobian
        var = float(j @ Pphi @ j)
        return float(heading_from_matrix(C_nb)), (np.sqrt(var) if var > 0 else float("inf"))

    def report(self, nom: Nominal, P: np.ndarray, k: int):
        """(heading, σ, initial heading, σ, gyro bias, σ) at node k."""
        h, s = self.heading_sigma(self.to_nav(k, nom.R), nom.R, P[0:3, 0:3])
        h0, s0 = self.heading_sigma(nom.R0, nom.R0, P[9:12, 9:12])
        vb = np.diag(P)[3:6] * self.sbg**2
        return h, s, h0, s0, nom.bg.copy(), np.sqrt(np.where(vb > 0, vb, np.inf))

    def quick_headings(self, nom: Nominal, P: np.ndarray):
        """(initial heading, σ, current heading in the filter frame, σ): cheap, for comparing filters at one node."""
        h0, s0 = self.heading_sigma(nom.R0, nom.R0, P[9:12, 9:12])
        h, s = self.heading_sigma(nom.R, nom.R, P[0:3, 0:3])
        return h0, s0, h, s

    def initial_output(self, nom0: Nominal, e0: np.ndarray, P0: np.ndarray):
        """(initial heading, σ) from the prior nominal at node 0 and a smoothed error (core states)."""
        R0 = so3_exp(e0[0:3]) @ nom0.R
        return self.heading_sigma(R0, R0, P0[0:3, 0:3])

    # -- batched sigma-point maps (UKF); X are scaled error states (m, 12) around ``nom`` / ``nom_next``
    def propagate_sigmas(self, nom_prev: Nominal, nom_next: Nominal, k: int, X: np.ndarray) -> np.ndarray:
        """Errors after bin k of sigma points X (errors at node k around nom_prev), relative to nom_next.

        Each point is the full state Exp(φ_i)·R̂, b̂_g + δb_i propagated by the nonlinear preintegral.
        ``exact``: R_i⁺·R̂⁺ᵀ = Exp(φ_i)·Exp(v_i) with v_i = R̂·ΔR·Log(Exp(J b_i)·Exp(−J b̂)) (BCH to second
        order: J b is at most ~1e-2 rad) and φ_i⁺ = Log(Exp(φ_i)·Exp(v_i)) = φ_i + J_r⁻¹(φ_i)·v_i + O(|v|²),
        closed forms without a matrix Log; ``zeroth``: the full matrix computation.
        """
        b = self.bins
        X = np.atleast_2d(X)
        bg = nom_prev.bg + X[:, 3:6] * self.sbg
        out = X.copy()
        if self.compensation == "exact":
            Jb_i = (bg - b.bias_hat) @ b.J[k - self.k0].T
            Jb = b.J[k - self.k0] @ (nom_prev.bg - b.bias_hat)
            w = (Jb_i - Jb) - 0.5 * cross(Jb_i, Jb)
            v = w @ (nom_prev.R @ b.dR[k - self.k0]).T
            out[:, 0:3] = X[:, 0:3] + jr_inv_apply(X[:, 0:3], v)
            return out
        Ri = so3_exp(X[:, 0:3]) @ nom_prev.R  # (m, 3, 3)
        dR = b.dR[k - self.k0] @ so3_exp((bg - b.bias_hat) @ b.J[k - self.k0].T)
        c = so3_log(dR) - b.dt[k - self.k0] * np.einsum("mji,j->mi", Ri, self.omega)
        Rn = Ri @ so3_exp(c)
        out[:, 0:3] = so3_log(Rn @ nom_next.R.T)
        return out

    def measure_sigmas(self, nom: Nominal, k: int, X: np.ndarray) -> np.ndarray:
        """Levelling predicted for each sigma point: P·(g·(Exp(φ_i)R̂)ᵀu + M̄·b_a,i − dfdb·(b_g,i − b̂))."""
        X = np.atleast_2d(X)
        p = rotate(-X[:, 0:3], self.up_ref[k - self.k0]) @ nom.R  # rows: R̂ᵀ·Exp(−φ_i)·u
        ba = nom.ba + X[:, 6:9] * self.sba
        bg = nom.bg - self.bins.bias_hat + X[:, 3:6] * self.sbg
        return self.g[k - self.k0] * p @ self.Pk[k - self.k0].T + ba @ self.PA[k - self.k0].T - bg @ self.PG[k - self.k0].T

    # -- manifold-aware vector operations on (batched) scaled error states
    @staticmethod
    def residual_x(a, b):
        """a ⊖ b for scaled error states: the difference, rotation blocks wrapped to |θ| ≤ π."""
        d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
        return _wrap_blocks(d)

    @staticmethod
    def state_add(x, dx):
        return _wrap_blocks(np.asarray(x, dtype=float) + np.asarray(dx, dtype=float))

    @staticmethod
    def x_mean(sigmas, Wm):
        """Weighted mean; the rotation blocks as a Karcher mean on SO(3) when the points spread beyond
        KARCHER_SPREAD (below it the mean in the nominal's tangent chart, of nearly symmetric points,
        agrees with the Karcher mean to third order in the spread)."""
        x = np.dot(Wm, sigmas)
        for sl in (slice(0, 3), slice(9, 12)):
            if np.abs(sigmas[:, sl] - x[sl]).max() < KARCHER_SPREAD:
                continue
            m = x[sl]
            for _ in range(3):
                d = so3_log(so3_exp(sigmas[:, sl]) @ exp1(-m))
                m = so3_log(exp1(Wm @ d) @ exp1(m))
            x[sl] = m
        return x

    @staticmethod
    def residual_z(a, b):
        return np.asarray(a, dtype=float) - np.asarray(b, dtype=float)


# --- the planar model ------------------------------------------------------------------------------------
class PlanarNominal:
    __slots__ = ("x",)

    def __init__(self, x):
        self.x = x

    def copy(self) -> "PlanarNominal":
        return PlanarNominal(self.x.copy())


class PlanarModel:
    """Nominal x = [ψ, b_x/σ_bx, b_z/σ_bz, ψ_0] (ψ, ψ_0 in rad, wrapped); additive error state, ψ errors wrapped."""

    n = 4
    n_core = 3  # without the clone

    def __init__(self, bins: Bins, latitude: float, sensor, compensation: str, psi0: float, sigma0: float, process_noise_scale: float = 1.0):
        s = sensor
        self.compensation = compensation
        self.Om_h = OMEGA_IE * np.cos(latitude)
        self.Om_v = OMEGA_IE * np.sin(latitude)
        N = np.asarray(s.gyro.noise_density, dtype=float)
        self.Nx, self.Nz = max(N[0], 1e-15), max(N[2], 1e-15)
        sb = np.maximum(np.asarray(s.gyro.bias_sigma, dtype=float), MIN_GYRO_BIAS_SIGMA)
        self.sbx, self.sbz = sb[0], sb[2]
        self.walk = np.asarray(s.gyro.bias_walk_psd(), dtype=float)[[0, 2]]
        self.psi0, self.sigma0 = psi0, sigma0
        self.q = float(process_noise_scale)
        self.I = np.eye(4)
        self.set_bins(bins, 0)

    @staticmethod
    def preintegrate(record, sensor, bin_s: float, latitude: float) -> Bins:
        """The planar bins this model runs on, from ``record`` (Δψ relative to north: Ω·sin L added)."""
        N = np.asarray(sensor.gyro.noise_density, dtype=float)
        return preintegrate(record, bin_s, gyro_noise_density=N, yaw_rate_offset=OMEGA_IE * np.sin(latitude), planar=True)

    def set_bins(self, b: Bins, k0: int):
        """Run on ``b``, whose node 0 is node ``k0`` of the record (see SpatialModel.set_bins)."""
        self.bins = b
        self.k0 = int(k0)
        self.K = self.k0 + b.K
        self.u = b.dpsi + self.Om_v * b.dt  # heading change with the Earth's vertical rate, before b_z
        self.Rm = self.Nx**2 * b.dt

    def node_time(self, k: int) -> float:
        return float(self.bins.node_time[k - self.k0])

    def initial(self, psi0=None, sigma0=None):
        psi0 = self.psi0 if psi0 is None else psi0
        sigma0 = self.sigma0 if sigma0 is None else sigma0
        nom = PlanarNominal(np.array([psi0, 0.0, 0.0, psi0]))
        s2 = sigma0**2
        P = np.array([[s2, 0, 0, s2], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [s2, 0, 0, s2]])
        return nom, P

    def _f(self, x, k):
        x = np.array(x, dtype=float, copy=True)
        x[..., 0] = wrap(x[..., 0] + self.u[k - self.k0] - x[..., 2] * self.sbz * self.bins.dt[k - self.k0])
        return x

    def _h(self, x, k):
        b = self.bins
        psi, bx = x[..., 0], x[..., 1] * self.sbx
        c, s = np.cos(psi), np.sin(psi)
        if self.compensation == "exact":
            pred = self.Om_h * (c * b.C[k - self.k0] - s * b.S[k - self.k0])
        else:
            pred = self.Om_h * c * b.dt[k - self.k0]
        return (pred + bx * b.dt[k - self.k0])[..., None]

    def propagate(self, nom: PlanarNominal, k: int):
        nom.x = self._f(nom.x, k)
        dt = self.bins.dt[k - self.k0]
        F = self.I.copy()
        F[0, 2] = -dt * self.sbz
        Q = np.zeros((4, 4))
        Q[0, 0] = self.Nz**2 * dt + MIN_ANGLE_NOISE
        Q[1, 1] = self.walk[0] * dt / self.sbx**2
        Q[2, 2] = self.walk[1] * dt / self.sbz**2
        return F, Q * self.q

    def measurement(self, nom: PlanarNominal, k: int):
        b = self.bins
        x = nom.x
        c, s = np.cos(x[0]), np.sin(x[0])
        if self.compensation == "exact":
            dp = self.Om_h * (-s * b.C[k - self.k0] - c * b.S[k - self.k0])
        else:
            dp = -self.Om_h * s * b.dt[k - self.k0]
        H = np.array([[dp, b.dt[k - self.k0] * self.sbx, 0.0, 0.0]])
        return np.array([b.Z[k - self.k0]]), self._h(x, k), H, np.array([[self.Rm[k - self.k0]]])

    def inject(self, nom: PlanarNominal, dx):
        nom.x = self.state_add(nom.x, dx)
        return nom

    def reset_jacobian(self, dx):
        return None  # additive error: the reset is the identity

    def report(self, nom: PlanarNominal, P: np.ndarray, k=None):
        x = nom.x
        v = np.diag(P)
        sd = lambda a: float(np.sqrt(a)) if a > 0 else float("inf")  # noqa: E731
        bias = np.array([x[1] * self.sbx, 0.0, x[2] * self.sbz])
        bs = np.array([sd(v[1]) * self.sbx, np.inf, sd(v[2]) * self.sbz])
        return float(wrap(x[0])), sd(v[0]), float(wrap(x[3])), sd(v[3]), bias, bs

    def quick_headings(self, nom: PlanarNominal, P: np.ndarray):
        sd = lambda a: float(np.sqrt(a)) if a > 0 else float("inf")  # noqa: E731
        return float(nom.x[3]), sd(P[3, 3]), float(nom.x[0]), sd(P[0, 0])

    def initial_output(self, nom0: PlanarNominal, e0: np.ndarray, P0: np.ndarray):
        """(initial heading, σ) from the prior nominal at node 0 and a smoothed error (core states)."""
        v = P0[0, 0]
        return float(wrap(nom0.x[0] + e0[0])), (float(np.sqrt(v)) if v > 0 else float("inf"))

    # batched sigma-point maps (errors around the nominal)
    def propagate_sigmas(self, nom_prev, nom_next, k, X):
        full = self.state_add(nom_prev.x[None, :], np.atleast_2d(X))
        return self.residual_x(self._f(full, k), nom_next.x[None, :])

    def measure_sigmas(self, nom, k, X):
        return self._h(self.state_add(nom.x[None, :], np.atleast_2d(X)), k)

    # angle-aware vector operations (batched or single)
    @staticmethod
    def residual_x(a, b):
        d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
        d[..., 0] = wrap(d[..., 0])
        d[..., 3] = wrap(d[..., 3])
        return d

    @staticmethod
    def state_add(x, dx):
        s = np.asarray(x, dtype=float) + np.asarray(dx, dtype=float)
        s[..., 0] = wrap(s[..., 0])
        s[..., 3] = wrap(s[..., 3])
        return s

    @staticmethod
    def x_mean(sigmas, Wm):
        x = np.dot(Wm, sigmas)
        for i in (0, 3):
            x[i] = np.arctan2(Wm @ np.sin(sigmas[:, i]), Wm @ np.cos(sigmas[:, i]))
        return x

    @staticmethod
    def residual_z(a, b):
        return wrap(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))
