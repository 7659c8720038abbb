"""Independent references for the scenario-generator tests (test_scenarios_motion, test_scenarios_sensors).

Built without the code under test: C_nb by hand from Euler angles (checked against
scipy.spatial.transform.Rotation), normal gravity from the Somigliana formula typed here, attitude
integration with scipy Rotations. Frames: NED navigation frame, FRD body; angles in rad unless named
_deg; rates in rad/s.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from northbench.scenarios import ScenarioSpec

OMEGA = 7.292115e-5  # WGS84 Earth rate, rad/s (docs/design.md, "Frames and units")
DEG = math.pi / 180.0
DEG_H = DEG / 3600.0  # 1 °/h in rad/s
DEG_RT_H = DEG / 60.0  # 1 °/√h in rad/√s


def omega_ie_n(lat_deg):
    L = lat_deg * DEG
    return OMEGA * np.array([math.cos(L), 0.0, -math.sin(L)])


def somigliana(lat_deg):
    """WGS84 normal gravity on the ellipsoid (m/s²), typed independently of scenarios.earth."""
    ge, k, e2 = 9.7803253359, 0.00193185265241, 6.69437999013e-3
    s2 = math.sin(lat_deg * DEG) ** 2
    return ge * (1.0 + k * s2) / math.sqrt(1.0 - e2 * s2)


def c_nb(roll, pitch, yaw):
    """Body (FRD) → NED, ZYX Euler angles in rad, built by hand: Rz(ψ)·Ry(θ)·Rx(φ)."""
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return Rz @ Ry @ Rx


def prefix_product(rots: Rotation) -> Rotation:
    """Inclusive prefix products r_0·r_1·…·r_k (Hillis–Steele scan, scipy Rotations)."""
    p = rots
    d = 1
    while d < len(p):
        p = Rotation.concatenate([p[:d], p[:-d] * p[d:]])
        d *= 2
    return p


def integrate_gyro(record, truth, earth=True) -> Rotation:
    """C_nb at every sample from the gyro, starting at the true attitude at t_0.

    R_n(t_k) = Exp(−ω_ie^n dt)·R_n(t_{k−1})·Exp(ω_k dt). With R_I(t_k) = Exp(ω_ie^n (t_k − t_0))·R_n(t_k)
    (an inertial frame frozen at t_0; Exp(ω_ie^n s) commutes with Exp(−ω_ie^n dt), same axis) this is
    R_I(t_k) = R_I(t_{k−1})·Exp(ω_k dt), a plain prefix product. Row k covers (t_{k−1}, t_k], so rows 1..n−1.
    """
    t = record.time
    dt = np.diff(t)
    steps = Rotation.from_rotvec(record.gyro[1:] * dt[:, None])
    R0 = Rotation.from_matrix(c_nb(truth.roll[0], truth.pitch[0], truth.yaw[0]))
    R_I = prefix_product(Rotation.concatenate([R0, steps]))
    if not earth:
        return R_I
    w = omega_ie_n(np.degrees(truth.latitude))
    return Rotation.from_rotvec(-np.outer(t - t[0], w)) * R_I


def truth_rotations(truth) -> Rotation:
    return Rotation.from_euler("ZYX", np.column_stack([truth.yaw, truth.pitch, truth.roll]))


def noise_free(**kw) -> ScenarioSpec:
    base = dict(
        gyro_arw_deg_rt_h=0.0,
        gyro_bias_sigma_deg_h=0.0,
        accel_vrw_m_s_rt_h=0.0,
        accel_bias_sigma_mg=0.0,
    )
    base.update(kw)
    return ScenarioSpec(**base)

