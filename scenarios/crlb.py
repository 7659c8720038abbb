"""The Cramér–Rao (Bayesian, posterior) lower bound on heading error for a scenario.

Computed from the truth, independently of any estimator: the Fisher information of the linearised
alignment problem at the true trajectory, plus the priors of the sensor model.

``model="spatial"`` (the real system): unknowns are the attitude error φ_k (inertial frame, 3) at bin
nodes, the gyro bias triad (constant, or per node with the transition of ``scenarios.bias_model`` when
the sensor model has bias instability or rate random walk, and then the turn-on bias c as a state of
its own where a Gauss–Markov part decays towards it) with its priors, and the accelerometer bias triad
with its prior. Per bin k the gyros give φ_{k+1} − φ_k + A_k·b_g = w_k with A_k = ∫R^I dt and
cov(w_k) = ∫R^I·diag(N²)·R^Iᵀ dt (the relative rotation known only through the gyros); the
accelerometers give the "up" direction in body axes with noise VRW/√Δ per axis (levelling). No term
carries absolute heading: heading is learned only from the Earth rate.

``model="planar"`` (the paper's §V): a level platform with one horizontal gyro (x) and one yaw gyro
(z); unknowns ψ_k at nodes and the biases b_x, b_z (per node when they vary, as in the spatial model).

``rotation="known"`` replaces the gyro-derived relative rotation by the exact one (a turntable): the
unknowns are one heading offset and the bias, which gives the closed forms of docs/design.md, "The bound"
(σ = √2·N/(Ω_h√T) for one horizontal gyro on a uniform carousel, N/(Ω_h√T) for two).

A bound larger than the standard deviation of a heading uniform on the circle (π/√3) — or a singular
information matrix — is reported as ``inf``: heading is not observable from the data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from .bias_model import BiasModel
from .earth import OMEGA_IE, earth_rate_ned, heading_jacobian_body, normal_gravity
from .geometry import UNIFORM_HEADING_SIGMA, node_at, node_indices, quat_from_euler_zyx, quat_from_rotvec, quat_mul, quat_to_matrix, skew
from .median import median
from .measurement import up_reference
from .record import Truth
from .sensors import SensorModel

# The bound's declared behaviour version: part of every results row's key. Bump it with any change that
# moves a bound (the behaviour lock, tests/test_behaviour_lock.py, names it).
VERSION = "1"

UNOBSERVABLE_SIGMA = UNIFORM_HEADING_SIGMA  # a bound above the σ of a heading uniform on the circle is no bound
# negligible priors (information, physical units) that keep a singular problem solvable; a direction
# held only by them comes out with σ far above UNOBSERVABLE_SIGMA and is reported as inf
WEAK_ANGLE_INFO = 1e-8  # σ = 10⁴ rad
WEAK_GYRO_BIAS_INFO = 1e-2  # σ = 10 rad/s
WEAK_ACCEL_BIAS_INFO = 1e-6  # σ = 1000 m/s²
KNOWN_INFO_SIGMA = 1e-12  # a prior σ of 0 ("known") is taken as this
MIN_STEP_VARIANCE = 1e-30  # (rad/s)²: floor of a varying axis's bias step variance (a step of 0 s)


@dataclass
class HeadingBound:
    """1σ lower bounds (rad) at evaluation times (s): on the initial heading and on the heading at that time."""

    times: np.ndarray
    initial: np.ndarray
    current: np.ndarray


def _inverse_or_inf(sigma2):
    sigma2 = np.asarray(sigma2, dtype=float)
    ok = np.isfinite(sigma2) & (sigma2 > 0)  # a non-positive variance is a numerically singular problem
    s = np.sqrt(np.where(ok, sigma2, np.inf))
    return np.where(s < UNOBSERVABLE_SIGMA, s, np.inf)


class _Info:
    """Sparse information matrix assembled from 3×3 (or 1×1) blocks, each tagged with the bin it needs."""

    def __init__(self, size_fn, weak):
        self.rows, self.cols, self.vals, self.tags = [], [], [], []
        self.size_fn = size_fn
        self.weak = weak  # (size,) diagonal of negligible priors, physical units

    def add(self, ri, ci, blocks, tag):
        """ri, ci: (m, d) index arrays; blocks: (m, d, e); tag: (m,) bin index needed (data up to that bin)."""
        ri, ci, blocks = np.asarray(ri), np.asarray(ci), np.asarray(blocks)
        m, d = ri.shape
        e = ci.shape[1]
        self.rows.append(np.repeat(ri[:, :, None], e, axis=2).ravel())
        self.cols.append(np.repeat(ci[:, None, :], d, axis=1).ravel())
        self.vals.append(blocks.ravel())
        self.tags.append(np.repeat(np.broadcast_to(tag, (m,)), d * e))

    def add_sym(self, ri, ci, blocks, tag):
        self.add(ri, ci, blocks, tag)
        self.add(ci, ri, np.swapaxes(blocks, -1, -2), tag)

    def variance(self, k_end: int, functionals):
        """Var of linear functionals (list of (index array, coefficient array)) given the data up to node k_end."""
        if not isinstance(self.rows, np.ndarray):
            self.rows, self.cols, self.vals, self.tags = (np.concatenate(x) for x in (self.rows, self.cols, self.vals, self.tags))
        rows, cols, vals, tags = self.rows, self.cols, self.vals, self.tags
        keep = tags <= k_end
        size = self.size_fn(k_end)
        keep &= (rows < size) & (cols < size)
        H = sp.csc_matrix((vals[keep], (rows[keep], cols[keep])), shape=(size, size))
        H = H + sp.diags(self.weak[:size])  # physically negligible priors: keep a singular problem finite
        d = H.diagonal()
        scale = 1.0 / np.sqrt(d)
        Hs = sp.diags(scale) @ H @ sp.diags(scale)
        E = np.zeros((size, len(functionals)))
        for j, (idx, coef) in enumerate(functionals):
            E[idx, j] = coef * scale[idx]
        try:
            X = splu(Hs.tocsc()).solve(E)
        except RuntimeError:
            return np.full(len(functionals), np.inf)
        return np.einsum("ij,ij->j", E, X)


def bound_model(truth: Truth) -> str | None:
    """The measurement model a truth's gyro axes allow: "spatial" (triad), "planar" (x and z), else None."""
    g = truth.sensor.gyro.present
    if all(g):
        return "spatial"
    if g[0] and g[2]:
        return "planar"
    return None


def heading_bound(
    truth: Truth,
    sensor: SensorModel | None = None,
    eval_times=None,
    *,
    model: str = "spatial",
    rotation: str = "gyro",
    bin_s: float = 1.0,
    gyro_bias_prior: bool = True,
    accel_bias_prior: bool = True,
) -> HeadingBound:
    """Lower bounds on the initial and current heading error (1σ, rad) at ``eval_times``.

    eval_times default to the last sample. ``gyro_bias_prior=False`` drops the turn-on prior
    (bias fully unknown). Bias prior σ = 0 means a known bias.
    """
    sensor = sensor if sensor is not None else truth.sensor
    t = truth.time
    n = t.size
    eval_times = np.atleast_1d(t[-1] if eval_times is None else eval_times).astype(float)
    rate = 1.0 / median(np.diff(t))
    if model not in ("spatial", "planar"):
        raise ValueError(f"model must be 'spatial' or 'planar', got {model!r}")
    if rotation == "known":
        return _bound_known_rotation(truth, sensor, eval_times, model, bin_s, gyro_bias_prior)
    if rotation != "gyro":
        raise ValueError(f"rotation must be 'gyro' or 'known', got {rotation!r}")
    nodes = node_indices(n, rate, bin_s)
    if model == "planar":
        return _bound_planar(truth, sensor, eval_times, nodes, gyro_bias_prior)
    return _bound_spatial(truth, sensor, eval_times, nodes, gyro_bias_prior, accel_bias_prior)


def _heading_bounds(info: _Info, node_time, eval_times, heading_at) -> HeadingBound:
    """Bounds on the heading at node 0 and at the node of each evaluation time; ``heading_at(k)`` is the
    heading's linear functional (indices, coefficients) at node k. No data (node 0): inf."""
    ke = node_at(node_time, eval_times)
    init, curr = np.full(ke.size, np.inf), np.full(ke.size, np.inf)
    for i, kk in enumerate(ke):
        if kk > 0:
            init[i], curr[i] = info.variance(int(kk), [heading_at(0), heading_at(int(kk))])
    return HeadingBound(np.asarray(eval_times), _inverse_or_inf(init), _inverse_or_inf(curr))


def _bias_prior_info(sigma, enabled):
    s = np.asarray(sigma, dtype=float)
    if not enabled:
        return np.zeros(3)
    return 1.0 / np.maximum(s, KNOWN_INFO_SIGMA) ** 2  # σ = 0: bias known


def _bias_chain(info, bm: BiasModel, gb, c_idx, Dt, tag, prior_info):
    """The bias model's information (``scenarios.bias_model``) over K steps of lengths Dt (K,): the
    transition b_{k+1} − φ·b_k − (1 − φ)·c = w, the turn-on prior (``prior_info``, on c where it is a
    state, else on b_0) and the stationary start b_0 − c ~ N(0, σ_g²). gb(k) gives the (m, d) indices
    of the per-node biases, c_idx the (d,) indices of c (None when c is no state)."""
    K, d = Dt.size, bm.turn_on_sigma.size
    k = np.arange(K)
    phi, one_minus, q = bm.transition(Dt)
    # an axis that does not vary holds one index for all nodes (gb): no transition, not a stiff tie
    Qi = np.where(bm.axis_varying, 1.0 / np.maximum(q, MIN_STEP_VARIANCE), 0.0)
    diag = lambda x: np.einsum("ki,ij->kij", x, np.eye(d))
    info.add(gb(k + 1), gb(k + 1), diag(Qi), tag)
    info.add(gb(k), gb(k), diag(phi**2 * Qi), tag)
    info.add_sym(gb(k + 1), gb(k), diag(-phi * Qi), tag)
    first = gb(np.array([0]))
    if c_idx is None:
        info.add(first, first, np.diag(prior_info)[None], 0)
        return
    cc = np.broadcast_to(c_idx, (K, d))
    info.add(cc, cc, diag(one_minus**2 * Qi), tag)
    info.add_sym(gb(k + 1), cc, diag(-one_minus * Qi), tag)
    info.add_sym(gb(k), cc, diag(phi * one_minus * Qi), tag)
    gm = bm.gm_sigma > 0
    s_info = np.where(gm, 1.0 / np.where(gm, bm.gm_sigma, 1.0) ** 2, 0.0)  # b_0 − c ~ N(0, σ_g²)
    c0 = c_idx[None]
    info.add(c0, c0, np.diag(np.where(gm, prior_info, 0.0) + s_info)[None], 0)
    info.add(first, first, np.diag(np.where(gm, s_info, prior_info))[None], 0)  # no decay: the prior is on b_0
    info.add_sym(first, c0, np.diag(-s_info)[None], 0)


def _bin_sums(x: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Per-bin sums of per-sample terms x (samples nodes[0]+1 .. nodes[-1], first axis) → (K, ...);
    bin k holds samples nodes[k]+1 .. nodes[k+1] (nodes strictly increasing)."""
    if nodes.size < 2:
        return np.zeros((0,) + x.shape[1:])
    return np.add.reduceat(x, nodes[:-1] - nodes[0], axis=0)


def _bound_spatial(truth, sensor, eval_times, nodes, gyro_prior, accel_prior):
    t, lat = truth.time, truth.latitude
    if not all(sensor.gyro.present):
        raise ValueError("the spatial bound needs all three gyro axes; use model='planar' for a single horizontal gyro")
    dt = np.diff(t, prepend=t[0] - (t[1] - t[0]))
    q_n = quat_from_euler_zyx(truth.roll, truth.pitch, truth.yaw)
    w_ie = earth_rate_ned(lat)
    q_i = quat_mul(quat_from_rotvec(np.outer(t - t[0], w_ie)), q_n)  # R^I = Exp(ω_ie (t − t0))·C_nb
    R = quat_to_matrix(q_i)
    K = nodes.size - 1
    N2 = np.asarray(sensor.gyro.noise_density) ** 2
    bm = BiasModel.from_triad(sensor.gyro)
    walk, with_c = bm.varying, bm.has_turn_on_state
    # variable layout: [accel bias (3), c (3) if a separate state, gyro bias (3) if constant] then per
    # node [φ_k (3), b_k (3) if varying]
    g0 = 6 if (with_c or not walk) else 3
    nb = 6 if walk else 3
    c_idx = np.arange(3, 6) if with_c else None

    def phi(k):
        return g0 + nb * np.asarray(k)[..., None] + np.arange(3)

    def gb(k):  # an axis that does not vary keeps node 0's bias at every node
        if walk:
            return np.where(bm.axis_varying, g0 + nb * np.asarray(k)[..., None] + 3 + np.arange(3), g0 + 3 + np.arange(3))
        return np.broadcast_to(np.arange(3, 6), np.shape(k) + (3,))

    size = g0 + nb * (K + 1)
    weak = np.full(size, WEAK_ANGLE_INFO)
    weak[:3] = WEAK_ACCEL_BIAS_INFO
    weak[gb(np.arange(K + 1)).ravel()] = WEAK_GYRO_BIAS_INFO
    if c_idx is not None:
        weak[c_idx] = WEAK_GYRO_BIAS_INFO
    info = _Info(lambda k_end: g0 + nb * (k_end + 1), weak)
    # gyro factors, bin k: samples nodes[k]+1 .. nodes[k+1]
    s_idx = np.arange(nodes[0] + 1, nodes[-1] + 1)
    Rmid = 0.5 * (R[s_idx - 1] + R[s_idx])
    A = _bin_sums(Rmid * dt[s_idx, None, None], nodes)  # ∫ R dt over each bin
    W = _bin_sums(((Rmid * N2) @ np.swapaxes(Rmid, 1, 2)) * dt[s_idx, None, None], nodes)  # ∫ R N² Rᵀ dt
    Wi = np.linalg.inv(W)
    k = np.arange(K)
    tag = k + 1  # needs the data of bin k, i.e. up to node k+1
    info.add(phi(k), phi(k), Wi, tag)
    info.add(phi(k + 1), phi(k + 1), Wi, tag)
    info.add_sym(phi(k), phi(k + 1), -Wi, tag)
    WiA = Wi @ A
    info.add_sym(phi(k), gb(k), -WiA, tag)
    info.add_sym(phi(k + 1), gb(k), WiA, tag)
    info.add(gb(k), gb(k), np.swapaxes(A, 1, 2) @ WiA, tag)
    pg = _bias_prior_info(sensor.gyro.bias_sigma, gyro_prior)
    if walk:
        _bias_chain(info, bm, gb, c_idx, t[nodes[1:]] - t[nodes[:-1]], tag, pg)
    else:
        info.add(gb(np.array([0])), gb(np.array([0])), np.diag(pg)[None], 0)
    pa = _bias_prior_info(sensor.accel.bias_sigma, accel_prior)
    info.add(np.arange(3)[None], np.arange(3)[None], np.diag(pa)[None], 0)
    # levelling, bin k attached to node k: z = R_kᵀ u_k + P⊥ M̄_k b_a / g + noise, u_k = "up" in the inertial frame
    g = normal_gravity(lat)
    u = up_reference(w_ie, 0.5 * (t[nodes[:-1]] + t[nodes[1:]]), t[0])
    Rk = R[nodes[:-1]]
    Hphi = np.einsum("kji,kjl->kil", Rk, skew(u))  # R_kᵀ [u]×
    zb = np.einsum("kji,kj->ki", Rk, u)
    # the bias is body-fixed at each sample: in node-k axes the bin sees mean(R_kᵀ R_s)·b_a
    Mbar = np.einsum("kji,kjl->kil", Rk, A) / (t[nodes[1:]] - t[nodes[:-1]])[:, None, None]
    P = (np.eye(3)[None] - np.einsum("ki,kj->kij", zb, zb)) @ Mbar
    Dt = t[nodes[1:]] - t[nodes[:-1]]
    vrw = np.asarray(sensor.accel.noise_density)
    present_a = np.asarray(sensor.accel.present)
    if present_a.sum() >= 2 and np.all(vrw[present_a] > 0):
        sig2 = (np.mean(vrw[present_a] ** 2) / Dt) / g**2  # per-axis variance of the direction
        Jb = P / g
        info.add(phi(k), phi(k), np.einsum("kji,kjl->kil", Hphi, Hphi) / sig2[:, None, None], tag)
        info.add_sym(phi(k), np.broadcast_to(np.arange(3), (K, 3)), np.einsum("kji,kjl->kil", Hphi, Jb) / sig2[:, None, None], tag)
        info.add(np.broadcast_to(np.arange(3), (K, 3)), np.broadcast_to(np.arange(3), (K, 3)), np.einsum("kji,kjl->kil", Jb, Jb) / sig2[:, None, None], tag)
    elif present_a.sum() >= 2:  # noiseless accelerometers: tilt known to 1 nrad
        info.add(phi(k), phi(k), np.einsum("kji,kjl->kil", Hphi, Hphi) * 1e18, tag)
    # heading functionals
    j_body = heading_jacobian_body(quat_to_matrix(q_n[nodes]))
    j = np.einsum("kij,kj->ki", R[nodes], j_body)
    return _heading_bounds(info, t[nodes], eval_times, lambda k: (phi(k), j[k]))


def _bound_planar(truth, sensor, eval_times, nodes, gyro_prior):
    t, lat = truth.time, truth.latitude
    if not (sensor.gyro.present[0] and sensor.gyro.present[2]):
        raise ValueError("the planar bound needs the x (horizontal) and z (yaw) gyros")
    dt = np.diff(t, prepend=t[0] - (t[1] - t[0]))
    Om_h = OMEGA_IE * np.cos(lat)
    K = nodes.size - 1
    Nx2, Nz2 = sensor.gyro.noise_density[0] ** 2, sensor.gyro.noise_density[2] ** 2
    seg = np.repeat(np.arange(K), np.diff(nodes))
    s_idx = np.arange(nodes[0] + 1, nodes[-1] + 1)
    psi_mid = np.angle(np.exp(1j * truth.yaw[s_idx - 1]) + np.exp(1j * truth.yaw[s_idx]))
    Dt = t[nodes[1:]] - t[nodes[:-1]]
    Sint = np.bincount(seg, weights=np.sin(psi_mid) * dt[s_idx], minlength=K)
    bm = BiasModel.from_triad(sensor.gyro, axes=[0, 2])
    walk, with_c = bm.varying, bm.has_turn_on_state
    # layout: constant biases [b_x, b_z, ψ_0 .. ψ_K]; varying [c_x, c_z if a state] then per node [ψ_k, b_x,k, b_z,k]
    g0 = 2 if (with_c or not walk) else 0
    nb = 3 if walk else 1
    size = g0 + nb * (K + 1)
    k = np.arange(K)
    tag = k + 1
    one = lambda x: np.asarray(x, dtype=float).reshape(-1, 1, 1)
    p = lambda kk: (g0 + nb * np.asarray(kk)).reshape(-1, 1)

    def gb(kk):  # (m, 2): [b_x, b_z] at nodes kk; an axis that does not vary keeps node 0's
        if walk:
            return np.where(bm.axis_varying, g0 + nb * np.asarray(kk)[..., None] + np.array([1, 2]), g0 + np.array([1, 2]))
        return np.broadcast_to(np.array([0, 1]), np.shape(kk) + (2,))

    weak = np.full(size, WEAK_ANGLE_INFO)
    weak[gb(np.arange(K + 1)).ravel()] = WEAK_GYRO_BIAS_INFO
    weak[:g0] = WEAK_GYRO_BIAS_INFO
    info = _Info(lambda k_end: g0 + nb * (k_end + 1), weak)
    bx, bz = gb(k)[:, :1], gb(k)[:, 1:]
    # yaw: ψ_{k+1} − ψ_k + Δ b_z = w, var Nz² Δ
    wy = 1.0 / (max(Nz2, 1e-24) * Dt)
    info.add(p(k), p(k), one(wy), tag)
    info.add(p(k + 1), p(k + 1), one(wy), tag)
    info.add_sym(p(k), p(k + 1), one(-wy), tag)
    info.add_sym(p(k), bz, one(-wy * Dt), tag)
    info.add_sym(p(k + 1), bz, one(wy * Dt), tag)
    info.add(bz, bz, one(wy * Dt**2), tag)
    # horizontal: Z_k = Ω_h ∫cos ψ + b_x Δ, ∂/∂ψ_k = −Ω_h ∫sin ψ, var Nx² Δ
    wx = 1.0 / (Nx2 * Dt)
    Jp = -Om_h * Sint
    info.add(p(k), p(k), one(wx * Jp**2), tag)
    info.add_sym(p(k), bx, one(wx * Jp * Dt), tag)
    info.add(bx, bx, one(wx * Dt**2), tag)
    pg = _bias_prior_info(sensor.gyro.bias_sigma, gyro_prior)[[0, 2]]
    if walk:
        _bias_chain(info, bm, gb, np.array([0, 1]) if with_c else None, Dt, tag, pg)
    else:
        info.add(gb(np.array([0])), gb(np.array([0])), np.diag(pg)[None], 0)
    return _heading_bounds(info, t[nodes], eval_times, lambda k: (p(k)[0], np.array([1.0])))


def _bound_known_rotation(truth, sensor, eval_times, model, bin_s, gyro_prior):
    """Turntable case: relative rotation exact, tilt exact; unknowns: heading offset A and a constant gyro
    bias with its turn-on prior (the closed forms of the design document). A bias instability or random
    walk of the sensor model is not in this bound: it is the bound of what a static estimator assumes."""
    t, lat = truth.time, truth.latitude
    dt = np.diff(t, prepend=t[0] - (t[1] - t[0]))
    w = earth_rate_ned(lat)
    C = quat_to_matrix(quat_from_euler_zyx(truth.roll, truth.pitch, truth.yaw))
    # d(C_bn ω)/dA for C_nb → Exp(A ẑ) C_nb: −C_bn (ẑ × ω)
    JA = -np.einsum("sji,j->si", C, np.cross([0.0, 0.0, 1.0], w))
    present = np.array(sensor.gyro.present)
    if model == "planar":
        present = np.array([True, False, False])  # the horizontal gyro senses the Earth rate; yaw from the table
    N2 = np.asarray(sensor.gyro.noise_density) ** 2
    wgt = np.where(present & (N2 > 0), 1.0 / np.where(N2 > 0, N2, 1.0), 0.0)  # information per second per axis
    pg = _bias_prior_info(sensor.gyro.bias_sigma, gyro_prior)
    te = np.asarray(eval_times, dtype=float)
    init = np.empty(te.size)
    # cumulative sums over samples give the 4×4 information [A, b] at each time
    cA = np.cumsum((JA**2 * wgt).sum(1) * dt)
    cAb = np.cumsum(JA * wgt * dt[:, None], axis=0)
    cb = np.cumsum(np.broadcast_to(wgt, (t.size, 3)) * dt[:, None], axis=0)
    known = np.asarray(sensor.gyro.bias_sigma) == 0 if gyro_prior else np.zeros(3, bool)
    idx = (present & ~known).nonzero()[0]  # bias axes to estimate (a known bias is no unknown)
    for i, tt in enumerate(te):
        s = int(np.clip(np.searchsorted(t, tt + 1e-9, side="right") - 1, 0, t.size - 1))
        H = np.zeros((1 + idx.size, 1 + idx.size))
        H[0, 0] = cA[s] - cA[0]
        H[0, 1:] = H[1:, 0] = (cAb[s] - cAb[0])[idx]
        H[1:, 1:] = np.diag((cb[s] - cb[0])[idx] + pg[idx])
        d = np.sqrt(np.abs(np.diag(H)))
        if np.any(d == 0):
            init[i] = np.inf
            continue
        Hs = H / np.outer(d, d)
        init[i] = np.linalg.inv(Hs)[0, 0] / d[0] ** 2 if np.linalg.cond(Hs) < 1e12 else np.inf
    s = _inverse_or_inf(init)
    return HeadingBound(te, s, s.copy())
