"""Earth model and frames: WGS84 rate, normal gravity, NED navigation frame, FRD body frame.

Attitude is C_nb (body → NED), built from ZYX Euler angles (yaw ψ about down, pitch θ, roll φ);
heading is ψ, clockwise from north seen from above.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # scipy.spatial is imported on use: a quarter of a second at start-up otherwise
    from scipy.spatial.transform import Rotation

OMEGA_IE = 7.292115e-5  # WGS84 Earth rotation rate, rad/s
WGS84_A = 6378137.0
WGS84_E2 = 6.69437999014e-3
GAMMA_E = 9.7803253359  # normal gravity at the equator, m/s^2
SOMIGLIANA_K = 0.00193185265241


def earth_rate_ned(latitude):
    """ω_ie^n in NED (rad/s) at geodetic latitude (rad): Ω[cos L, 0, −sin L]."""
    return OMEGA_IE * np.array([np.cos(latitude), 0.0, -np.sin(latitude)])


def normal_gravity(latitude):
    """Somigliana normal gravity magnitude at the ellipsoid (m/s^2)."""
    s2 = np.sin(latitude) ** 2
    return GAMMA_E * (1.0 + SOMIGLIANA_K * s2) / np.sqrt(1.0 - WGS84_E2 * s2)


def gravity_ned(latitude):
    """Gravity vector g^n (points down)."""
    return np.array([0.0, 0.0, normal_gravity(latitude)])


def attitude_from_euler(roll, pitch, yaw) -> Rotation:
    """C_nb as a scipy Rotation (vectorised) from roll, pitch, yaw in radians."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("ZYX", np.column_stack(np.broadcast_arrays(yaw, pitch, roll)))


def euler_from_attitude(rot: Rotation):
    """(roll, pitch, yaw) in radians from C_nb; yaw wrapped to (−π, π]."""
    ypr = rot.as_euler("ZYX")
    if ypr.ndim == 1:
        return ypr[2], ypr[1], ypr[0]
    return ypr[:, 2], ypr[:, 1], ypr[:, 0]


def heading_from_matrix(C_nb):
    """Heading (rad) from C_nb matrices (..., 3, 3): atan2(C[1,0], C[0,0])."""
    C = np.asarray(C_nb)
    return np.arctan2(C[..., 1, 0], C[..., 0, 0])


def heading_jacobian_body(C_nb):
    """Row vector(s) d ψ / d δ for a body-frame rotation perturbation C_nb·Exp(δ).

    The ZYX Euler rate relation: ψ̇ = (sin φ ω_y + cos φ ω_z) / cos θ.
    """
    C = np.asarray(C_nb)
    roll = np.arctan2(C[..., 2, 1], C[..., 2, 2])
    pitch = -np.arcsin(np.clip(C[..., 2, 0], -1.0, 1.0))
    cp = np.cos(pitch)
    return np.stack([np.zeros_like(roll), np.sin(roll) / cp, np.cos(roll) / cp], axis=-1)


def level_from_specific_force(f):
    """(roll, pitch) in radians from a mean FRD specific force (a static accelerometer reads ≈ [0, 0, −g])."""
    f = np.asarray(f, dtype=float)
    roll = np.arctan2(-f[..., 1], -f[..., 2])
    pitch = np.arctan2(f[..., 0], np.hypot(f[..., 1], f[..., 2]))
    return roll, pitch
