"""The spatial measurement model, defined once: the Earth-rate terms and the levelling.

Used by the smoothers' gtsam factors (``estimators.spatial_graph``), the filters
(``estimators.filter_spatial``), the rigid reduction (``estimators.rigid``) and the bound
(``scenarios.crlb``); the tests cross-check each against it. Frames: navigation frame NED, body FRD;
rates rad/s, times s, specific force m/s².

Earth rate. Two compensations of the gyro preintegral ΔR of a bin of length Δt starting at attitude R:

- ``exact``: attitudes relative to the navigation frame frozen at t0 (an inertial frame over the
  record): the gyro measures the rotation directly and the Earth rate moves into the levelling
  reference, "up" at time t being Exp(ω_ie^n·(t − t0))·(−ẑ); C_nb(t) = Exp(−ω_ie^n·(t − t0))·R(t).
  The Earth rotation sensed over the bin in bin-start body axes is M·Rᵀ·ω_ie^n (M = ∫ΔR(τ)ᵀdτ).
- ``zeroth``: attitudes in the local navigation frame; the sensed Earth rotation is taken as
  Δt·Rᵀ·ω_ie^n (the paper's eq. 14), "up" turned by the Earth over half a bin.

Levelling, per bin k: the mean specific force f_k in bin-start body axes, in the two directions across
it (P_k, 2×3), against the prediction g_k·P_k·R_kᵀ·u_k + P_k·M̄_k·b_a − P_k·dfdb_k·(b_g − b̂), 1σ =
up_sigma_k·g_k per direction. M̄ = Mᵀ/Δt: a body-fixed accelerometer bias averaged in bin-start axes;
dfdb: the mean specific force depends on the gyro bias through the partial rotations.

Static attitude (``static_attitude``): roll and pitch from a static body's mean specific force, heading
from its levelled mean gyro rate (the paper's eq. 1), used by ``coarse`` and by the declared-static
model's first nominal (``estimators.static_model``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .earth import level_from_specific_force
from .geometry import across, quat_from_euler_zyx, quat_to_matrix, skew, so3_exp

COMPENSATIONS = ("exact", "zeroth")


def check_compensation(compensation: str) -> str:
    if compensation not in COMPENSATIONS:
        raise ValueError(f"compensation must be one of {COMPENSATIONS}, got {compensation!r}")
    return compensation


def earth_turn(omega_n: np.ndarray, t) -> np.ndarray:
    """Exp(ω_ie^n·t) for times t (K,) (s) → (K, 3, 3): the navigation frame's turn in the inertial frame."""
    return so3_exp(np.outer(np.atleast_1d(np.asarray(t, dtype=float)), omega_n))


def up_reference(omega_n: np.ndarray, t_mid: np.ndarray, t_ref) -> np.ndarray:
    """"Up" averaged over each bin, (K, 3): −Exp(ω_ie^n·(t_mid − t_ref))·ẑ; t_ref = t0 (``exact``, the
    inertial-frame up at mid-bin) or each bin's start (``zeroth``: up turned over half a bin)."""
    return -earth_turn(omega_n, np.asarray(t_mid, dtype=float) - t_ref)[:, :, 2]


def bin_up_reference(omega_n: np.ndarray, t_mid: np.ndarray, node_time: np.ndarray, compensation: str) -> np.ndarray:
    """``up_reference`` of each bin for a compensation (node_time: the K+1 node times)."""
    t_ref = node_time[0] if check_compensation(compensation) == "exact" else node_time[:-1]
    return up_reference(omega_n, t_mid, t_ref)


def zeroth_order_earth_rotation(R: np.ndarray, dt, omega_n: np.ndarray) -> np.ndarray:
    """Δt·Rᵀ·ω_ie^n: the zeroth-order Earth rotation over a bin in bin-start body axes, for R (..., 3, 3)
    and Δt (...,) → (..., 3)."""
    return np.einsum("...ji,j->...i", R, omega_n) * np.asarray(dt, dtype=float)[..., None]


def exact_earth_rotation(R: np.ndarray, M: np.ndarray, omega_n: np.ndarray) -> np.ndarray:
    """M·Rᵀ·ω_ie^n: the Earth rotation sensed over a bin exactly (first order in ω), (..., 3)."""
    return np.einsum("...ij,...j->...i", M, np.einsum("...ji,j->...i", R, omega_n))


def static_attitude(f: np.ndarray, w: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, heading) in rad of a static body from its mean specific force or "up" direction
    ``f`` and its mean gyro rate ``w`` (body frame, rad/s): roll and pitch from ``f``, heading
    atan2(−ω_E, ω_N) of the levelled rate (the paper's eq. 1)."""
    roll, pitch = level_from_specific_force(f)
    C_lev = quat_to_matrix(quat_from_euler_zyx(roll, pitch, 0.0))  # body → level (heading 0)
    wl = C_lev @ w
    return roll, pitch, float(np.arctan2(-wl[1], wl[0]))


def planar_earth_rate(psi, C, S, dt, omega_h: float, compensation: str):
    """The planar model's horizontal-gyro prediction (the paper's §V) over bins starting at heading ψ:
    ∫Ω_h·cos ψ(τ)dτ, exact Ω_h·(cos ψ·C − sin ψ·S) (C = ∫cos Δψ, S = ∫sin Δψ over the bin) or zeroth
    order Ω_h·cos ψ·Δt (eq. 14), and its derivative in ψ. Arrays broadcast; rad, s, rad/s."""
    c, s = np.cos(psi), np.sin(psi)
    if compensation == "exact":
        return omega_h * (c * C - s * S), omega_h * (-s * C - c * S)
    return omega_h * c * dt, -omega_h * s * dt


@dataclass
class Levelling:
    """The levelling measurement of K bins (see the module docstring); arrays per bin."""

    P: np.ndarray  # (K, 2, 3) directions across the mean specific force
    g: np.ndarray  # (K,) |f|, m/s²
    u: np.ndarray  # (K, 3) up reference
    z: np.ndarray  # (K, 2) measured: P·f
    PM: np.ndarray  # (K, 2, 3) P·M̄, M̄ = Mᵀ/Δt (accelerometer bias)
    PG: np.ndarray  # (K, 2, 3) P·dfdb (gyro bias through the partial rotations)
    sigma: np.ndarray  # (K,) 1σ per direction, m/s²
    b_hat: np.ndarray  # (3,) gyro bias the bins were preintegrated with

    @classmethod
    def from_bins(cls, bins, up_ref: np.ndarray) -> Levelling:
        """From preintegrated bins (``up``, ``specific_force``, ``M``, ``dt``, ``dfdb``, ``up_sigma``, ``bias_hat``)."""
        g = np.asarray(bins.specific_force, dtype=float)
        f = bins.up * g[:, None]
        P = across(np.where(g[:, None] > 0, f, np.array([0.0, 0.0, -1.0])))
        return cls(
            P=P,
            g=g,
            u=np.asarray(up_ref, dtype=float),
            z=np.einsum("kij,kj->ki", P, f),
            PM=P @ np.swapaxes(bins.M, 1, 2) / bins.dt[:, None, None],
            PG=P @ bins.dfdb,
            sigma=np.maximum(bins.up_sigma * g, 1e-12),
            b_hat=np.asarray(bins.bias_hat, dtype=float),
        )

    def predict(self, Rt_u: np.ndarray, accel_bias, gyro_bias, k=slice(None)) -> np.ndarray:
        """Predicted P·f of bins k, (K, 2), for R_kᵀ·u_k (K, 3), the accelerometer bias (3,) (m/s²) and the
        gyro bias (3,), or one per bin (K, 3) (rad/s)."""
        db = np.asarray(gyro_bias, dtype=float) - self.b_hat
        G = np.einsum("kij,kj->ki", self.PG[k], db) if db.ndim == 2 else self.PG[k] @ db
        return self.g[k][:, None] * np.einsum("kij,kj->ki", self.P[k], Rt_u) + self.PM[k] @ accel_bias - G

    def attitude_jacobian(self, Rt_u: np.ndarray, k=slice(None)) -> np.ndarray:
        """∂(predicted)/∂θ of a right (body) perturbation R → R·Exp(θ): g·P·[Rᵀu]×, (K, 2, 3)."""
        return self.g[k][:, None, None] * (self.P[k] @ skew(Rt_u))
