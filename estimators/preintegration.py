"""Shared preintegration: gyro and accelerometer samples summarised into bins of Δt (0.01 s to 60 s).

Per bin k (nodes at sample indices n_k; bin k holds samples n_k+1 .. n_{k+1}, see scenarios.record):

- ``dR``   ΔR = Π Exp((ω_s − b̂)·dt_s), the body rotation over the bin relative to inertial space;
- ``J``    ∂ΔR/∂b as gtsam's delRdelBiasOmega: ΔR(b̂+δb) ≈ ΔR·Exp(J·δb), J = −ΔRᵀ Σ_s R_s Jr(θ_s) dt_s;
- ``cov``  covariance of ΔR's tangent from the gyro noise density N: ΔRᵀ (Σ_s R_s diag(N²) R_sᵀ dt_s) ΔR;
- ``M``    the exact Earth-rate matrix M = ∫ΔR(τ)ᵀ dτ: the Earth rate sensed over the bin is M·R_iᵀ·ω_ie^n
           (zeroth order, the paper's eq. 14 and gtsam's AHRSFactor: Δt·R_iᵀ·ω_ie^n);
- ``up``   the accelerometer "up" direction in the bin-start body frame (specific force rotated to the
           bin start by the partial ΔR(τ), averaged, normalised), its sensitivity ``dfdb`` to the gyro
           bias (the partial rotations depend on it: ≈ b·Δt/2, which matters on long bins), and its 1σ
           ``up_sigma`` (rad): the larger of the noise-model value VRW/(g√Δt) and the sample scatter
           (from first differences, so vibration counts and the Earth's turn does not);
- planar summaries for a single horizontal gyro (x) and a yaw gyro (z): ``dpsi`` = ∫ω_z, ``Z`` = ∫ω_x,
  ``C`` = ∫cos Δψ(τ)dτ and ``S`` = ∫sin Δψ(τ)dτ with Δψ the yaw turned since the bin start.

Vectorised numpy: a parallel prefix product (Hillis–Steele scan) of per-sample quaternions inside
the bins; no Python loop per sample. Matches gtsam.PreintegratedAhrsMeasurements fed the same samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenarios.record import ImuRecord
from scenarios.rotations import quat_from_rotvec, quat_mul, quat_to_matrix, skew

MIN_BIN_S = 0.01
MAX_BIN_S = 60.0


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
    dpsi: np.ndarray  # (K,) ∫ω_z dt
    Z: np.ndarray  # (K,) ∫ω_x dt
    C: np.ndarray  # (K,) ∫cos Δψ dτ
    S: np.ndarray  # (K,) ∫sin Δψ dτ
    bias_hat: np.ndarray  # (3,)
    gyro_axes: tuple
    specific_force: np.ndarray  # (K,) mean |f| over the bin, m/s²

    @property
    def K(self) -> int:
        return int(self.dt.size)


def node_indices(n: int, rate_hz: float, bin_s: float) -> np.ndarray:
    """Sample indices of the bin nodes: every round(bin_s·rate) samples, plus the last sample."""
    m = max(1, int(round(bin_s * rate_hz)))
    nodes = np.arange(0, n, m)
    if nodes[-1] != n - 1:
        nodes = np.append(nodes, n - 1)
    return nodes


def _sum_products(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Σ_j A[:, j] @ B[:, j] for (K, m, 3, 3) stacks, as one batched matrix product."""
    K, m = A.shape[:2]
    return A.transpose(0, 2, 1, 3).reshape(K, 3, 3 * m) @ B.reshape(K, 3 * m, 3)


def right_jacobian(theta: np.ndarray) -> np.ndarray:
    """Right Jacobian of SO(3) Exp at rotation vectors theta (..., 3)."""
    th2 = np.einsum("...i,...i->...", theta, theta)
    th = np.sqrt(th2)
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    b = np.where(small, 1.0 / 6.0 - th2 / 120.0, (ths - np.sin(ths)) / ths**3)
    W = skew(theta)
    return np.eye(3) - a[..., None, None] * W + b[..., None, None] * (W @ W)


def _prefix_products(q: np.ndarray) -> np.ndarray:
    """Inclusive prefix products along axis 1 of (K, m, 4): P_j = q_1 ⊗ … ⊗ q_j.

    A loop over the position inside the bin, vectorised across bins, when bins are short
    (m ≤ K); otherwise a Hillis–Steele scan (log₂ m vectorised levels).
    """
    K, m = q.shape[:2]
    if m <= max(K, 16):
        P = np.empty_like(q)
        P[:, 0] = q[:, 0]
        for j in range(1, m):
            P[:, j] = quat_mul(P[:, j - 1], q[:, j])
        return P
    P = q.copy()
    d = 1
    while d < m:
        P[:, d:] = quat_mul(P[:, :-d], P[:, d:])
        d *= 2
    return P


def preintegrate(
    record: ImuRecord,
    bin_s: float,
    *,
    gyro_noise_density=(0.0, 0.0, 0.0),
    accel_noise_density=(0.0, 0.0, 0.0),
    bias_hat=(0.0, 0.0, 0.0),
    yaw_rate_offset: float = 0.0,
) -> Bins:
    """Summarise ``record`` into bins of ``bin_s`` seconds.

    gyro_noise_density: ARW per axis (rad/√s) for ``cov``; accel_noise_density: VRW (m/s/√s) for
    ``up_sigma``; bias_hat: gyro bias (rad/s) removed before integrating (the factors correct the
    rest to first order through J); yaw_rate_offset (rad/s) is added to ω_z for the planar Δψ(τ)
    (Ω·sin L makes it the heading change relative to north).
    """
    if not (MIN_BIN_S <= bin_s <= MAX_BIN_S):
        raise ValueError(f"bin length {bin_s} s outside [{MIN_BIN_S}, {MAX_BIN_S}] s")
    t = record.time
    n = t.size
    if n < 2 or n - 1 < max(1, int(round(bin_s * record.rate_hz))):
        raise ValueError(f"record of {record.duration:.3g} s is shorter than one bin of {bin_s} s")
    nodes = node_indices(n, record.rate_hz, bin_s)
    K = nodes.size - 1
    counts = np.diff(nodes)
    m = int(counts.max())
    # (K, m) sample index grid, padded with -1 (identity rotation, zero weight)
    j = np.arange(m)
    idx = nodes[:-1, None] + 1 + j[None, :]
    valid = j[None, :] < counts[:, None]
    idx = np.where(valid, idx, 0)
    dts = np.where(valid, np.diff(t, prepend=t[0])[idx], 0.0)
    b_hat = np.asarray(bias_hat, dtype=float)
    axes = np.asarray(record.gyro_axes)
    w = np.where(axes, record.gyro, 0.0)[idx] - np.where(axes, b_hat, 0.0)
    theta = w * dts[..., None]
    P = _prefix_products(quat_from_rotvec(theta))
    R = quat_to_matrix(P)  # (K, m, 3, 3) ΔR from the bin start to the end of sample j
    R_end = R[np.arange(K), counts - 1]
    R_prev = np.concatenate([np.broadcast_to(np.eye(3), (K, 1, 3, 3)), R[:, :-1]], axis=1)
    R_mid = 0.5 * (R_prev + R)
    dtw = dts[..., None, None]
    Rdt = R_mid * dtw
    M = Rdt.sum(axis=1).swapaxes(1, 2)
    # Jacobian wrt bias (gtsam's delRdelBiasOmega): −ΔRᵀ Σ_j R_j Jr(θ_j) dt_j, and R_j Jr(θ_j) = R_{j−1} Jl(θ_j)
    # = R_mid,j − R_{j−1}[θ_j]×²/12 + O(θ³): the midpoint sum Mᵀ plus that second-order term
    Wt = skew(theta)
    corr = _sum_products(R_prev * dtw, Wt @ Wt) / 12.0
    J = -np.swapaxes(R_end, 1, 2) @ (np.swapaxes(M, 1, 2) - corr)
    N2 = np.where(axes, np.asarray(gyro_noise_density, dtype=float) ** 2, 0.0)
    Aq = (R * np.sqrt(N2)[None, None, None, :] * np.sqrt(dts)[..., None, None]).transpose(0, 2, 1, 3).reshape(K, 3, 3 * m)
    S_Q = Aq @ np.swapaxes(Aq, 1, 2)  # Σ_j R_j diag(N²) R_jᵀ dt_j
    cov = np.swapaxes(R_end, 1, 2) @ S_Q @ R_end
    Dt = t[nodes[1:]] - t[nodes[:-1]]
    # accelerometer: specific force in the bin-start frame
    a_axes = np.asarray(record.accel_axes)
    f = np.where(a_axes, record.accel, 0.0)[idx]
    f0 = (R_mid @ f[..., None])[..., 0]
    mean_f = (f0 * dts[..., None]).sum(1) / Dt[:, None]
    # ∂ mean_f / ∂ b_g: ΔR(τ; b̂+δb) f ≈ ΔR f − ΔR [f]× J(τ) δb with ΔR(τ) J(τ) ≈ −(∫_0^τ ΔR ds), so
    # G = (1/Δt) Σ_j [f0_j]× (∫_0^{τ_j} ΔR ds) dt_j
    Mpart = np.cumsum(Rdt, axis=1) - 0.5 * Rdt  # ∫ up to the middle of sample j
    G = _sum_products(skew(f0) * dtw, Mpart) / Dt[:, None, None]
    g_mag = np.linalg.norm(mean_f, axis=1)
    up = mean_f / np.where(g_mag > 0, g_mag, 1.0)[:, None]
    # per-axis σ of one sample from first differences (insensitive to the slow turn of gravity in the
    # bin-start frame with the Earth, which is no noise)
    dpair = (f0[:, 1:] - f0[:, :-1]) * (valid[:, 1:] & valid[:, :-1])[..., None]
    scatter = np.sqrt((dpair**2).sum(axis=(1, 2)) / np.maximum(2 * 3 * (counts - 1), 1))
    vrw2 = np.mean(np.asarray(accel_noise_density, dtype=float)[a_axes] ** 2) if a_axes.any() else 0.0
    sigma_f = np.sqrt(np.maximum(vrw2 / Dt, scatter**2 / counts))
    up_sigma = sigma_f / np.where(g_mag > 0, g_mag, 1.0)
    # planar summaries
    wz = (np.where(axes[2], record.gyro[:, 2], 0.0) - b_hat[2] * axes[2])[idx] + yaw_rate_offset
    wz = np.where(valid, wz, 0.0)
    wx = np.where(valid, (np.where(axes[0], record.gyro[:, 0], 0.0) - b_hat[0] * axes[0])[idx], 0.0)
    dpsi_cum = np.cumsum(wz * dts, axis=1)
    psi_mid = dpsi_cum - 0.5 * wz * dts
    C = (np.cos(psi_mid) * dts).sum(1)
    S = (np.sin(psi_mid) * dts).sum(1)
    return Bins(
        node_time=t[nodes],
        node_index=nodes,
        dt=Dt,
        dR=R_end,
        J=J,
        cov=cov,
        M=M,
        up=up,
        dfdb=G,
        up_sigma=up_sigma,
        t_mid=0.5 * (t[nodes[:-1]] + t[nodes[1:]]),
        dpsi=(wz * dts).sum(1) - yaw_rate_offset * Dt,
        Z=(wx * dts).sum(1),
        C=C,
        S=S,
        bias_hat=b_hat,
        gyro_axes=tuple(bool(a) for a in axes),
        specific_force=g_mag,
    )


def earth_rate_compensation(bins: Bins, R_i: np.ndarray, omega_ie_n: np.ndarray, form: str) -> np.ndarray:
    """The Earth-rate rotation sensed over each bin, in bin-start body axes (K, 3).

    form "zeroth": Δt·R_iᵀ·ω (the paper's eq. 14, gtsam AHRSFactor); "exact": M·R_iᵀ·ω.
    R_i: (K, 3, 3) attitude C_nb at each bin start.
    """
    w_b = np.einsum("kji,j->ki", R_i, omega_ie_n)
    if form == "zeroth":
        return bins.dt[:, None] * w_b
    if form == "exact":
        return np.einsum("kij,kj->ki", bins.M, w_b)
    raise ValueError(f"compensation must be 'zeroth' or 'exact', got {form!r}")
