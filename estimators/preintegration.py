"""Shared preintegration: gyro and accelerometer samples summarised into bins of Δt (0.01 s to 60 s).

Per bin k (nodes at sample indices n_k; bin k holds samples n_k+1 .. n_{k+1}, see scenarios.record):

- ``dR``   ΔR = Π Exp((ω_s − b̂)·dt_s), the body rotation over the bin relative to inertial space;
- ``J``    ∂ΔR/∂b as gtsam's delRdelBiasOmega: ΔR(b̂+δb) ≈ ΔR·Exp(J·δb), J = −ΔRᵀ Σ_s R_s Jr(θ_s) dt_s;
- ``cov``  covariance of ΔR's tangent from the gyro noise density N: ΔRᵀ (Σ_s R_s diag(N²) R_sᵀ dt_s) ΔR;
- ``M``    the exact Earth-rate matrix M = ∫ΔR(τ)ᵀ dτ: the Earth rate sensed over the bin is M·R_iᵀ·ω_ie^n
           (zeroth order, the paper's eq. 14 and gtsam's AHRSFactor: Δt·R_iᵀ·ω_ie^n). With ω constant
           over each sample, ∫ΔR dτ = Σ_s R_{s−1} J_l(θ_s) dt_s = Σ_s R_s Jr(θ_s) dt_s: the sum in J, so
           M = −(ΔR·J)ᵀ;
- ``up``   the accelerometer "up" direction in the bin-start body frame (specific force rotated to the
           bin start by the partial ΔR(τ), averaged, normalised), its sensitivity ``dfdb`` to the gyro
           bias (the partial rotations depend on it: ≈ b·Δt/2, which matters on long bins), and its 1σ
           ``up_sigma`` (rad): the larger of the noise-model value VRW/(g√Δt) and the sample scatter
           (from first differences, so vibration counts and the Earth's turn does not);
- planar summaries (with ``planar=True``) for a single horizontal gyro (x) and a yaw gyro (z): ``dpsi`` = ∫ω_z, ``Z`` = ∫ω_x,
  ``C`` = ∫cos Δψ(τ)dτ and ``S`` = ∫sin Δψ(τ)dτ with Δψ the yaw turned since the bin start.

Two kernels compute the rotation and levelling summaries (``kernel=``):

- ``"compiled"`` (the default, what every estimator uses): one loop over the samples of every bin in
  compiled code (``estimators._preintegral_sums``, Cython), with each sample's exact J_r in the bias
  Jacobian and M, and ∫ΔR taken per sample in ``dfdb``;
- ``"numpy"`` (vectorised, no Python loop per sample; the tests' reference): exact prefix products of
  per-sample quaternions in chunks of ≈ √m samples (a loop over the position in the chunk, vectorised
  over all chunks), then over the chunks of a bin, sums taken in each chunk's start frame and rotated
  once per chunk; J_r expanded to second order (in J and M) and ``dfdb`` by the midpoint rule over the
  chunks.

Both match gtsam.PreintegratedAhrsMeasurements fed the same samples (ΔR and covariance to 1e-9); ΔR,
the covariance and ``up`` agree with each other to rounding, J and M to the numpy path's O(θ³) per
sample (tests/test_preintegration_kernels.py).
The planar summaries are one vectorised cumulative sum, the same for both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from northbench.scenarios.record import ImuRecord
from northbench.scenarios.geometry import node_indices, quat_exp_components, quat_mul_components, skew

from .kernels import _preintegral_sums  # through kernels.load: refused unless built from its .pyx

bin_sums = _preintegral_sums.bin_sums

MIN_BIN_S = 0.01
MAX_BIN_S = 60.0
KERNELS = ("compiled", "numpy")


@dataclass
class Bins:
    """Preintegrated bins. Times in s (record clock); rotations as (K, 3, 3) arrays."""

    node_time: np.ndarray  # (K+1,)
    node_index: np.ndarray  # (K+1,) sample index of each node
    dt: np.ndarray  # (K,)
    dR: np.ndarray  # (K, 3, 3)
    J: np.ndarray  # (K, 3, 3)
    cov: np.ndarray  # (K, 3, 3)
    M: np.ndarray  # (K, 3, 3)
    up: np.ndarray  # (K, 3) unit "up" in the bin-start body frame
    dfdb: np.ndarray  # (K, 3, 3) ∂(mean specific force in the bin-start frame)/∂(gyro bias), m/s² per rad/s
    up_sigma: np.ndarray  # (K,) rad
    t_mid: np.ndarray  # (K,)
    dpsi: np.ndarray | None  # (K,) ∫ω_z dt (planar=True only)
    Z: np.ndarray | None  # (K,) ∫ω_x dt
    C: np.ndarray | None  # (K,) ∫cos Δψ dτ
    S: np.ndarray | None  # (K,) ∫sin Δψ dτ
    bias_hat: np.ndarray  # (3,)
    gyro_axes: tuple
    specific_force: np.ndarray  # (K,) mean |f| over the bin, m/s²

    @property
    def K(self) -> int:
        return int(self.dt.size)


# monomials of a unit quaternion q = (x, y, z, w): v = [ww, xx, yy, zz, wx, wy, wz, xy, xz, yz], and the
# constant tensor with C(q)_il = Σ_c ROT[i, l, c]·v_c (homogeneous form, exact for unit q)
ROT = np.zeros((3, 3, 10))
ROT[0, 0, :4], ROT[1, 1, :4], ROT[2, 2, :4] = (1, 1, -1, -1), (1, -1, 1, -1), (1, -1, -1, 1)
for (i, l), terms in {
    (0, 1): ((7, 2), (6, -2)), (0, 2): ((8, 2), (5, 2)), (1, 0): ((7, 2), (6, 2)),
    (1, 2): ((9, 2), (4, -2)), (2, 0): ((8, 2), (5, -2)), (2, 1): ((9, 2), (4, 2)),
}.items():
    for c, s in terms:
        ROT[i, l, c] = s


_PAIRS = ((3, 3), (0, 0), (1, 1), (2, 2), (3, 0), (3, 1), (3, 2), (0, 1), (0, 2), (1, 2))


def _monomials(q) -> np.ndarray:
    """[ww, xx, yy, zz, wx, wy, wz, xy, xz, yz] of component-first quaternions (4, ...) → (10, ...)."""
    v = np.empty((10,) + q.shape[1:])
    for i, (a, b) in enumerate(_PAIRS):
        np.multiply(q[a], q[b], out=v[i])
    return v


def _matrices(q) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of component-first quaternions (4, ...)."""
    return np.moveaxis(np.tensordot(ROT, _monomials(q), axes=(2, 0)), (0, 1), (-2, -1))


def _cross(a, b, out=None):
    out = np.empty(np.broadcast_shapes(a.shape, b.shape)) if out is None else out
    np.multiply(a[1], b[2], out=out[0])
    out[0] -= a[2] * b[1]
    np.multiply(a[2], b[0], out=out[1])
    out[1] -= a[0] * b[2]
    np.multiply(a[0], b[1], out=out[2])
    out[2] -= a[1] * b[0]
    return out


def _rotate(q, v):
    """C(q)·v for component-first q (4, ...) and v (3, ...): v + 2w(u×v) + 2u×(u×v)."""
    u = q[:3]
    t = _cross(u, v)
    t *= 2.0
    out = _cross(u, t)
    out += v
    out += q[3] * t
    return out


def _wsum(x, w):
    """Σ_j x[:, j]·w[j] over the in-chunk position j: x (r, c, K, nc), w (c, K, nc) → (r, K, nc)."""
    acc = x[:, 0] * w[0]
    for j in range(1, w.shape[0]):
        acc += x[:, j] * w[j]
    return acc


def _grid(x: np.ndarray, K: int, m: int, c: int, nc: int) -> np.ndarray:
    """Samples 1..n−1 of x (n, r) on the chunked bin grid (r, c, K, nc); bin k holds samples
    k·m+1 .. k·m+m (the last bin fewer), zero-padded."""
    r = x.shape[1]
    g = np.zeros((K, c * nc, r))
    if c * nc == m:
        g.reshape(K * m, r)[: x.shape[0] - 1] = x[1:]
    else:
        full = np.zeros((K * m, r))
        full[: x.shape[0] - 1] = x[1:]
        g[:, :m] = full.reshape(K, m, r)
    return np.ascontiguousarray(g.reshape(K, nc, c, r).transpose(3, 2, 0, 1))


def _levelling(record, th, L, RC, Mc, dtL, validL, counts, Dt, accel_noise_density, K, m, c, nc):
    """Mean specific force of each bin in its bin-start frame: unit ``up``, its gyro-bias sensitivity
    ``dfdb`` (m/s² per rad/s), ``up_sigma`` (rad) and |f̄| (m/s²). f is rotated to the bin start at
    mid-sample, ΔR_j·Exp(−θ_j/2)·f_j."""
    a_axes = np.asarray(record.accel_axes)
    f = _grid(record.accel if a_axes.all() else np.where(a_axes, record.accel, 0.0), K, m, c, nc)
    half = _cross(th, f)
    half *= 0.5
    plus = f + half
    f -= half  # f − θ×f/2
    f0 = _rotate(L, f)
    Fc = np.einsum("knij,jkn->kni", RC, _wsum(f0, dtL))  # (K, nc, 3) ∫ f0 dt per chunk
    mean_f = Fc.sum(axis=1) / Dt[:, None]
    # ∂ mean_f / ∂ b_g: ΔR(τ; b̂+δb) f ≈ ΔR f − ΔR [f]× J(τ) δb with ΔR(τ) J(τ) ≈ −(∫_0^τ ΔR ds), so
    # G = (1/Δt) ∫ [f0(τ)]× (∫_0^τ ΔR ds) dτ, by the midpoint rule over the chunks
    Mpart = np.cumsum(Mc, axis=1) - 0.5 * Mc
    G = (skew(Fc) @ Mpart).sum(axis=1) / Dt[:, None, None]
    # per-axis σ of one sample from first differences of f0 (insensitive to the turn of gravity in the
    # bin-start frame with the Earth and the platform, which is no noise): ΔR_{j−1}ᵀ(f0_j − f0_{j−1}) ≈
    # (f_j + θ_j×f_j/2) − (f_{j−1} − θ_{j−1}×f_{j−1}/2), rotation-invariant
    minus = f
    d_in = plus[:, 1:] - minus[:, :-1]
    d_in *= validL[1:] & validL[:-1]
    ss = np.einsum("ajkn,ajkn->k", d_in, d_in)
    if nc > 1:
        d_bd = (plus[:, 0, :, 1:] - minus[:, c - 1, :, :-1]) * (validL[0, :, 1:] & validL[c - 1, :, :-1])
        ss = ss + np.einsum("akn,akn->k", d_bd, d_bd)
    up, up_sigma, g_mag = _up(mean_f, ss, counts, Dt, accel_noise_density, a_axes)
    return up, G, up_sigma, g_mag


def _up(mean_f, ss, counts, Dt, accel_noise_density, a_axes):
    """(up, up_sigma, |f̄|) of each bin from its mean specific force (K, 3) in m/s² and the sum of squared
    first differences ``ss`` of its samples: the per-axis σ of one sample is √(ss / (2·3·(m − 1))), and
    up_sigma (rad) the larger of VRW/(|f̄|·√Δt) and that σ/(|f̄|·√m)."""
    g_mag = np.linalg.norm(mean_f, axis=1)
    unit = np.where(g_mag > 0, g_mag, 1.0)
    scatter = np.sqrt(ss / np.maximum(2 * 3 * (counts - 1), 1))
    vrw2 = np.mean(np.asarray(accel_noise_density, dtype=float)[a_axes] ** 2) if a_axes.any() else 0.0
    return mean_f / unit[:, None], np.sqrt(np.maximum(vrw2 / Dt, scatter**2 / counts)) / unit, g_mag


def _chunks(counts: np.ndarray) -> tuple[int, int]:
    """(c, nc): chunks of c ≈ √m samples, nc of them to a bin of m = max(counts) samples."""
    m = int(counts.max())
    c = max(1, int(np.ceil(np.sqrt(m))))
    return c, -(-m // c)


def _rotation_numpy(record, t, nodes, counts, Dt, N2, b_hat, axes, accel_noise_density, levelling):
    """(ΔR, J, cov, M, up, dfdb, up_sigma, |f̄|) by the chunked numpy prefix products.

    Layout: each bin's samples form ``nc`` chunks of ``c`` ≈ √m samples; arrays are component-first
    (·, c, K, nc) so that the exact prefix product inside the chunks is a loop over c, vectorised over
    all chunks, and the chunk starts a loop over nc, vectorised over bins. Sums over a bin are taken
    in the chunk-start frame and rotated once per chunk.
    """
    K = nodes.size - 1
    m = int(counts.max())
    c, nc = _chunks(counts)
    dt_s = np.diff(t, prepend=t[0])[:, None]
    dtL = _grid(dt_s, K, m, c, nc)[0]  # (c, K, nc); padding = identity rotation, zero weight
    validL = dtL > 0
    gyro = record.gyro if axes.all() else np.where(axes, record.gyro, 0.0)
    th = _grid(gyro - np.where(axes, b_hat, 0.0), K, m, c, nc)
    th *= dtL  # (3, c, K, nc) rotation vector of each sample
    q = quat_exp_components(th)
    L = np.empty_like(q)  # prefix products inside each chunk
    L[:, 0] = q[:, 0]
    for i in range(1, c):
        quat_mul_components(L[:, i - 1], q[:, i], out=L[:, i])
    T = L[:, c - 1]  # (4, K, nc) chunk totals
    Cs = np.zeros_like(T)  # chunk starts: exclusive prefix over the chunks of a bin
    Cs[3, :, 0] = 1.0
    for i in range(1, nc):
        quat_mul_components(Cs[:, :, i - 1], T[:, :, i - 1], out=Cs[:, :, i])
    dR = _matrices(quat_mul_components(Cs[:, :, nc - 1], T[:, :, nc - 1]))  # (K, 3, 3)
    RC = _matrices(Cs)  # (K, nc, 3, 3)
    eye = np.eye(3)

    # Σ ΔR_mid dt (trapezoid per sample, ΔR_mid = (ΔR_{j−1} + ΔR_j)/2): chunk-local weights on ΔR_j
    om = 0.5 * dtL
    om[:-1] += 0.5 * dtL[1:]
    VL = _monomials(L)  # (10, c, K, nc)
    Mloc = np.einsum("ilv,vkn->knil", ROT, _wsum(VL, om)) + 0.5 * dtL[0][..., None, None] * eye
    Mc = RC @ Mloc  # (K, nc, 3, 3) per chunk, bin-start frame
    Mt = Mc.sum(axis=1)  # Σ ΔR_mid dt
    # JS = Σ_j ΔR_j Jr(θ_j) dt_j = ∫ΔR dτ = Mᵀ (ω constant over each sample; the bias Jacobian is −ΔRᵀ JS),
    # ΔR_j Jr(θ_j) = ΔR_mid,j − ΔR_{j−1}[θ_j]×²/12 + O(θ³); the small second-order term is rotated by the
    # chunk's middle rotation
    thd = th * dtL
    W = np.empty((K, nc, 3, 3))
    for a in range(3):
        for b in range(a, 3):
            W[..., a, b] = W[..., b, a] = _wsum(th[a : a + 1], thd[b])[0]
    x2 = W[..., 0, 0] + W[..., 1, 1] + W[..., 2, 2]
    W -= x2[..., None, None] * eye
    RCm = _matrices(quat_mul_components(Cs, L[:, (c - 1) // 2]))
    JS = Mt - (RCm @ W).sum(axis=1) / 12.0

    # covariance: ΔRᵀ (Σ_j ΔR_j diag(N²) ΔR_jᵀ dt_j) ΔR
    if np.all(N2 == N2[0]):
        S_Q = N2[0] * Dt[:, None, None] * eye  # rotation-invariant
    else:
        RL = np.tensordot(ROT, VL, axes=(2, 0))  # (3, 3, c, K, nc)
        RL *= np.sqrt(N2)[None, :, None, None, None] * np.sqrt(dtL)
        X = RL.transpose(3, 4, 0, 1, 2).reshape(K, nc, 3, 3 * c)
        S_Q = (RC @ (X @ np.swapaxes(X, 2, 3)) @ np.swapaxes(RC, 2, 3)).sum(axis=1)
    cov = np.swapaxes(dR, 1, 2) @ S_Q @ dR
    up = dfdb = up_sigma = g_mag = None
    if levelling:
        up, dfdb, up_sigma, g_mag = _levelling(record, th, L, RC, Mc, dtL, validL, counts, Dt, accel_noise_density, K, m, c, nc)
    return dR, -np.swapaxes(dR, 1, 2) @ JS, cov, np.swapaxes(JS, 1, 2), up, dfdb, up_sigma, g_mag


def _rotation_compiled(record, t, nodes, counts, Dt, N2, b_hat, axes, accel_noise_density, levelling):
    """(ΔR, J, cov, M, up, dfdb, up_sigma, |f̄|) by one compiled pass over the samples
    (``_preintegral_sums.bin_sums``: per bin ΔR, Σ ΔR_j Jr(θ_j) dt_j = ∫ΔR = Mᵀ, Σ ΔR_j diag(N²) ΔR_jᵀ dt_j,
    ∫f0, ∫[f0]×(∫ΔR) and the first-difference scatter of f0)."""
    K = nodes.size - 1
    a_axes = np.asarray(record.accel_axes, dtype=bool)
    anisotropic = not np.all(N2 == N2[0])
    dR, JS, SQ, G = (np.zeros((K, 3, 3)) for _ in range(4))
    F = np.zeros((K, 3))
    ss = np.zeros(K)
    accel = np.ascontiguousarray(record.accel, dtype=float) if levelling else np.zeros((1, 3))
    bin_sums(
        np.ascontiguousarray(record.gyro, dtype=float), np.ascontiguousarray(t, dtype=float),
        nodes.astype(np.int64), axes.view(np.uint8), np.where(axes, b_hat, 0.0), N2,
        accel, a_axes.view(np.uint8), anisotropic, levelling, dR, JS, SQ, F, G, ss,
    )
    dRT = np.swapaxes(dR, 1, 2)
    # isotropic noise: ΔRᵀ·(N²·Δt·I)·ΔR is N²·Δt·I itself
    cov = dRT @ SQ @ dR if anisotropic else N2[0] * Dt[:, None, None] * np.eye(3)
    up = dfdb = up_sigma = g_mag = None
    if levelling:
        up, up_sigma, g_mag = _up(F / Dt[:, None], ss, counts, Dt, accel_noise_density, a_axes)
        dfdb = G / Dt[:, None, None]
    return dR, -dRT @ JS, cov, np.swapaxes(JS, 1, 2), up, dfdb, up_sigma, g_mag


def _planar(record, t, nodes, counts, b_hat, axes, yaw_rate_offset, Dt):
    """(Δψ, Z, C, S) of each bin: ∫ω_z, ∫ω_x, ∫cos Δψ(τ)dτ, ∫sin Δψ(τ)dτ (rad, rad, s, s)."""
    c, nc = _chunks(counts)
    j = np.arange(c * nc)  # the numpy kernel's padded grid (padding has zero weight)
    valid = j[None, :] < counts[:, None]
    dt_s = np.diff(t, prepend=t[0])
    idx = np.where(valid, nodes[:-1, None] + 1 + j[None, :], 0)
    dts = np.where(valid, dt_s[idx], 0.0)
    wz = (np.where(axes[2], record.gyro[:, 2], 0.0) - b_hat[2] * axes[2])[idx] + yaw_rate_offset
    wz = np.where(valid, wz, 0.0)
    wx = np.where(valid, (np.where(axes[0], record.gyro[:, 0], 0.0) - b_hat[0] * axes[0])[idx], 0.0)
    psi_mid = np.cumsum(wz * dts, axis=1) - 0.5 * wz * dts
    C = (np.cos(psi_mid) * dts).sum(1)
    S = (np.sin(psi_mid) * dts).sum(1)
    dpsi = (wz * dts).sum(1) - yaw_rate_offset * Dt
    Z = (wx * dts).sum(1)
    return dpsi, Z, C, S


def preintegrate(
    record: ImuRecord,
    bin_s: float,
    *,
    gyro_noise_density=(0.0, 0.0, 0.0),
    accel_noise_density=(0.0, 0.0, 0.0),
    bias_hat=(0.0, 0.0, 0.0),
    yaw_rate_offset: float = 0.0,
    planar: bool = False,
    levelling: bool = True,
    rotation: bool = True,
    kernel: str = "compiled",
) -> Bins:
    """Summarise ``record`` into bins of ``bin_s`` seconds.

    gyro_noise_density: ARW per axis (rad/√s) for ``cov``; accel_noise_density: VRW (m/s/√s) for
    ``up_sigma``; bias_hat: gyro bias (rad/s) removed before integrating (the factors correct the
    rest to first order through J). ``levelling=False`` skips the accelerometer (up, dfdb,
    up_sigma and specific_force are then None); ``planar`` also computes the planar summaries (else None), with
    yaw_rate_offset (rad/s) added to ω_z for the planar Δψ(τ) (Ω·sin L makes it the heading change
    relative to north). ``rotation=False`` (with ``planar``) computes the planar summaries alone: dR, J,
    cov, M and the levelling terms are then None (the planar model uses none of them). ``kernel``:
    "compiled" or "numpy" for the rotation and levelling summaries (module docstring).
    """
    if not (MIN_BIN_S <= bin_s <= MAX_BIN_S):
        raise ValueError(f"bin length {bin_s} s outside [{MIN_BIN_S}, {MAX_BIN_S}] s")
    if kernel not in KERNELS:
        raise ValueError(f"preintegrate: kernel {kernel!r} is not one of {', '.join(KERNELS)}")
    t = record.time
    n = t.size
    if n < 2 or n - 1 < max(1, int(round(bin_s * record.rate_hz))):
        raise ValueError(f"record of {record.duration:.3g} s is shorter than one bin of {bin_s} s")
    if not rotation and not planar:
        raise ValueError("preintegrate: rotation=False computes the planar summaries alone; it needs planar=True")
    nodes = node_indices(n, record.rate_hz, bin_s)
    counts = np.diff(nodes)
    Dt = t[nodes[1:]] - t[nodes[:-1]]
    b_hat = np.asarray(bias_hat, dtype=float)
    axes = np.asarray(record.gyro_axes, dtype=bool)
    dR = J = cov = M = up = dfdb = up_sigma = g_mag = None
    if rotation:
        N2 = np.where(axes, np.asarray(gyro_noise_density, dtype=float) ** 2, 0.0)
        summaries = _rotation_compiled if kernel == "compiled" else _rotation_numpy
        dR, J, cov, M, up, dfdb, up_sigma, g_mag = summaries(record, t, nodes, counts, Dt, N2, b_hat, axes, accel_noise_density, levelling)
    dpsi = Z = C = S = None
    if planar:
        dpsi, Z, C, S = _planar(record, t, nodes, counts, b_hat, axes, yaw_rate_offset, Dt)
    return Bins(
        node_time=t[nodes],
        node_index=nodes,
        dt=Dt,
        dR=dR,
        J=J,
        cov=cov,
        M=M,
        up=up,
        dfdb=dfdb,
        up_sigma=up_sigma,
        t_mid=0.5 * (t[nodes[:-1]] + t[nodes[1:]]),
        dpsi=dpsi,
        Z=Z,
        C=C,
        S=S,
        bias_hat=b_hat,
        gyro_axes=tuple(bool(a) for a in axes),
        specific_force=g_mag,
    )


def zeroth_order_heading_error(record: ImuRecord, bin_s: float, latitude: float) -> tuple[float, float]:
    """Closed-form heading error of zeroth-order compensation: (error, RMS yaw rate), rad and rad/s.

    Over a bin of length Δ the body turns by r·Δ about the vertical (r: the yaw rate, the gyro
    vector's component along "up" less the Earth rate's, Ω·sin φ). The horizontal Earth rate seen in
    body axes turns with it, and its mean over the bin points r·Δ/2 from where it pointed at the bin
    start; the zeroth-order term (eq. 14) uses the bin-start direction, so a platform turning at a
    steady r reads as a heading offset of r·Δ/2. Returned: the RMS over bins of r_k·Δ/2 — exact for
    a steady turn, an upper estimate where the turn rate changes sign (the offsets then partly
    cancel) — and the RMS yaw rate. "Up" is the direction of the mean specific force of the bin.
    """
    from northbench.scenarios.earth import OMEGA_IE

    g = np.nan_to_num(record.gyro)
    f = np.nan_to_num(record.accel)
    nodes = node_indices(record.n, 1.0 / record.dt, bin_s)
    starts = nodes[:-1]
    if starts.size == 0:
        return 0.0, 0.0
    gs = np.add.reduceat(g, starts, axis=0)
    fs = np.add.reduceat(f, starts, axis=0)
    up = fs / np.maximum(np.linalg.norm(fs, axis=1, keepdims=True), 1e-12)
    counts = np.diff(np.append(starts, record.n))[:, None]
    r = np.sum(gs / counts * up, axis=1) - OMEGA_IE * np.sin(latitude)
    dt_bin = np.diff(record.time[nodes])
    err = r * dt_bin / 2.0
    return float(np.sqrt(np.mean(err * err))), float(np.sqrt(np.mean(r * r)))
