"""``compass-loop`` (estimators.compass_loop): the classical levelling and compass loops.

Held to closed forms, not to its own earlier output: on a noise-free static record it holds the true
heading; with constant biases it settles where the loops' continuous-time equations, built here by hand
from the textbook loop structure, have their equilibrium — the gyrocompass error −ε_E/(Ω cos L) plus the
proportional compass loop's own, gain-dependent, vertical-bias term; over Monte Carlo batches (slow) its
σ is its error (χ² bands).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from northbench.estimators.checks import parametrize_with_checks
from northbench.estimators.compass_loop import CompassLoop, default_level_period
from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios.earth import OMEGA_IE, attitude_from_euler, gravity_ned
from northbench.scenarios.geometry import wrap_angle
from northbench.scenarios.sensors import sensor_model

from .test_inertial_frame import _static_record


@parametrize_with_checks([CompassLoop()])
def test_conformance(estimator, check):
    check(estimator)


def test_noise_free_static_record_keeps_the_true_heading():
    lat, psi = np.radians(48.0), np.radians(-35.0)
    e = CompassLoop().align(_static_record(psi, lat), lat, sensor_model("tactical"), [30.0, 120.0, 600.0])
    assert np.all(np.abs(wrap_angle(e.heading - psi)) < 1e-6)
    assert np.all(np.abs(wrap_angle(e.initial_heading - psi)) < 1e-6)


def _settled_heading_error(lat, eps_n, nabla_n, level_period, compass_period, zeta):
    """The equilibrium of the loops' continuous-time error equations (NED, body level and static).

    States φ_N, φ_E, φ_D, v_N, v_E, ∫v_E; φ̇ = −ω×φ + ε − u, v̇ = −f×φ + ∇ − 2ω×v − k₁v, with the
    loops u_N = K₂v_E + K₃∫v_E, u_E = −K₂'v_N, u_D = K₄v_N placed at (s + ω)(s² + 2ζωs + ω²).
    """
    g = float(np.linalg.norm(gravity_ned(lat)))
    Om = OMEGA_IE * np.array([np.cos(lat), 0.0, -np.sin(lat)])
    wl, wc = 2 * np.pi / level_period, 2 * np.pi / compass_period
    k1l, K2l, K3l = wl * (1 + 2 * zeta), wl**2 * (1 + 2 * zeta) / g, wl**3 / g
    k1c, K2c = wc * (1 + 2 * zeta), wc**2 * (1 + 2 * zeta) / g
    K4 = -(wc**3) / (g * Om[0])
    W = np.array([[0, -Om[2], Om[1]], [Om[2], 0, -Om[0]], [-Om[1], Om[0], 0]])  # ω×
    A = np.zeros((6, 6))
    A[0:3, 0:3] = -W
    A[0, 4], A[0, 5] = -K2l, -K3l  # −u_N
    A[1, 3] = K2c  # −u_E
    A[2, 3] = -K4  # −u_D
    A[3, 1], A[4, 0] = -g, g  # −f×φ, f = (0, 0, −g)
    A[3:5, 3:5] = -2 * W[:2, :2] - np.diag([k1c, k1l])
    A[5, 4] = 1.0
    b = np.concatenate([eps_n, nabla_n[:2], [0.0]])
    return float(np.linalg.solve(A, -b)[2])


@pytest.mark.parametrize("compass_period", [300.0, 900.0])
def test_constant_biases_settle_at_the_loops_closed_form(compass_period):
    lat, psi = np.radians(40.0), np.radians(20.0)
    C_nb = attitude_from_euler(0.0, 0.0, psi).as_matrix().reshape(3, 3)
    # small enough for the linear equations (the heading error ~0.1°), with a large vertical bias
    eps_n = np.radians(np.array([0.01, 0.02, -0.3]) / 3600.0)  # rad/s, NED
    nabla_n = np.array([2e-3, -1e-3, 0.0])  # m/s²
    level = 100.0
    # 40 min at 10 Hz in 2-s steps: the slowest pole (ζω_c at 900 s) has decayed to 1e-5 by the end
    rec = _static_record(psi, lat, gyro_bias=C_nb.T @ eps_n, accel_bias=C_nb.T @ nabla_n, duration=2400.0, rate=10.0)
    est = CompassLoop(bin_s=2.0, level_period_s=level, compass_period_s=compass_period)
    e = est.align(rec, lat, sensor_model("tactical"), [2400.0])
    expected = _settled_heading_error(lat, eps_n, nabla_n, level, compass_period, est.damping)
    # the vertical bias's term is the loop's own: it changes with the compass period
    gyrocompass = -eps_n[1] / (OMEGA_IE * np.cos(lat))
    assert abs(expected - gyrocompass) > 0.1 * abs(gyrocompass)
    assert abs(wrap_angle(e.heading[-1] - psi) - expected) < 1e-2 * abs(expected)


def test_a_large_east_bias_settles_where_the_computed_north_sees_no_east_rate():
    # beyond the linear equations: the loop nulls the east rate the computed frame sees, so the heading
    # error is atan(−ε_E / (Ω cos L)) exactly, whatever the gains
    lat, psi = np.radians(40.0), np.radians(20.0)
    C_nb = attitude_from_euler(0.0, 0.0, psi).as_matrix().reshape(3, 3)
    eps_n = np.radians(np.array([0.0, 3.0, 0.0]) / 3600.0)
    rec = _static_record(psi, lat, gyro_bias=C_nb.T @ eps_n, duration=2400.0, rate=10.0)
    e = CompassLoop(bin_s=2.0).align(rec, lat, sensor_model("tactical"), [2400.0])
    expected = np.arctan(-eps_n[1] / (OMEGA_IE * np.cos(lat)))
    assert abs(wrap_angle(e.heading[-1] - psi) - expected) < 1e-4 * abs(expected)


def test_the_default_levelling_period_weighs_the_two_random_walks_alike():
    for grade in ("tactical", "navigation"):
        s = sensor_model(grade)
        arw = float(np.sqrt(np.mean(np.asarray(s.gyro.noise_density) ** 2)))
        vrw = float(np.sqrt(np.mean(np.asarray(s.accel.noise_density) ** 2)))
        assert default_level_period(s, 1.0, 0.7071) == pytest.approx(2 * np.pi * vrw / (9.80665 * arw))
    # and no shorter than its step allows
    consumer = sensor_model("consumer")
    assert default_level_period(consumer, 1.0, 0.7071) == pytest.approx(2 * np.pi * (1 + 2 * 0.7071) / 0.5)


def test_a_loop_too_fast_for_its_step_is_refused_in_one_line():
    lat = np.radians(40.0)
    with pytest.raises(ValueError, match="too short for bin_s"):
        CompassLoop(level_period_s=5.0).align(_static_record(0.3, lat, duration=60.0), lat, sensor_model("tactical"), [60.0])


@pytest.mark.slow
@pytest.mark.parametrize("motion, grade", [("static", "tactical"), ("static", "navigation"), ("carousel", "tactical")])
def test_monte_carlo_sigma_is_the_error(motion, grade):
    n, times = 30, [120.0, 600.0]
    z0, z1 = [], []
    for seed in range(n):
        spec = ScenarioSpec(motion=motion, grade=grade, duration_s=600.0, latitude_deg=40.0, **({"yaw_rate_deg_s": 6.0} if motion == "carousel" else {}))
        rec, truth = generate(spec, 200 + seed)
        e = CompassLoop().align(rec, truth.latitude, truth.sensor, times)
        z0.append(wrap_angle(e.initial_heading[-1] - truth.heading0) / e.initial_heading_sigma[-1])
        z1.append(wrap_angle(e.heading[-1] - truth.heading_end) / e.heading_sigma[-1])
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], n) / n
    for which, z in (("initial heading", np.array(z0)), ("heading", np.array(z1))):
        assert lo < float(np.mean(z**2)) < hi, (which, float(np.mean(z**2)), lo, hi)
