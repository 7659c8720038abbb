"""``inertial-frame`` (estimators.inertial_frame): the i0 coarse alignment.

Held to what it does not share code with: on a static level platform its response to a gyro bias is the
classical gyrocompass error b_E / (Ω cos L) (the closed form of the levelled Earth rate); with noise its
Monte Carlo error is its own first-order σ (a χ² band on the mean squared normalised error); on a
carousel, where ``coarse`` declares itself failed, it aligns from no initial heading, and the turning
averages the horizontal gyro bias away.
"""

from __future__ import annotations


import numpy as np
import pytest
from scipy import stats

from northbench.estimators.inertial_frame import InertialFrame, SensorNoise, solve
from northbench.estimators.preintegration import preintegrate
from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios.earth import OMEGA_IE, attitude_from_euler, earth_rate_ned, gravity_ned
from northbench.scenarios.geometry import so3_log, wrap_angle
from northbench.scenarios.record import ImuRecord
from northbench.scenarios.sensors import sensor_model


def _static_record(heading, latitude, gyro_bias=np.zeros(3), accel_bias=np.zeros(3), duration=600.0, rate=100.0):
    """A noise-free level static record in closed form: the body turns with the Earth."""
    t = np.arange(int(duration * rate) + 1) / rate
    C_nb = attitude_from_euler(0.0, 0.0, heading).as_matrix().reshape(3, 3)
    gyro = np.tile(C_nb.T @ earth_rate_ned(latitude) + gyro_bias, (t.size, 1))
    accel = np.tile(C_nb.T @ -gravity_ned(latitude) + accel_bias, (t.size, 1))
    return ImuRecord(t, gyro, accel)


@pytest.mark.parametrize("heading_deg", [0.0, 37.0, -120.0])
def test_a_horizontal_gyro_bias_gives_the_classical_gyrocompass_error(heading_deg):
    lat = np.radians(40.0)
    psi = np.radians(heading_deg)
    C_nb = attitude_from_euler(0.0, 0.0, psi).as_matrix().reshape(3, 3)
    b = C_nb.T @ np.radians(np.array([0.4, -0.7, 0.0]) / 3600.0)  # rad/s, north and east in the body
    sol = solve(preintegrate(_static_record(psi, lat, gyro_bias=b), 1.0), lat, 600)
    b_n = C_nb @ b
    Om_h = OMEGA_IE * np.cos(lat)
    expected = np.arctan2(-b_n[1], Om_h + b_n[0])  # the levelled gyro's heading, atan2(−ω_E, ω_N)
    assert abs(wrap_angle(sol.heading0 - psi - expected)) < 1e-3 * abs(expected)
    # the first-order gains at the truth: a horizontal gyro bias −(east row of C_nb) / (Ω cos L); an
    # accelerometer bias tilts the level, and the vertical Earth rate leaks in: (east row of C_nb)·tan L / g
    at_truth = solve(preintegrate(_static_record(psi, lat), 1.0), lat, 600)
    assert np.allclose(at_truth.gyro_bias_gain[0][:2], -C_nb[1][:2] / Om_h, rtol=2e-3, atol=1e-3 / Om_h)
    # (along the east axis; the fit over time also answers a north bias by ~2 % of that, which its own
    # finite differences confirm: test_the_first_order_gains_are_the_solutions_own_response)
    g = np.linalg.norm(gravity_ned(lat))
    east = C_nb[1] @ at_truth.accel_bias_gain[0]  # ∂ψ/∂(an east accelerometer bias)
    north = C_nb[0] @ at_truth.accel_bias_gain[0]
    assert abs(abs(east) - np.tan(lat) / g) < 2e-3 * np.tan(lat) / g
    assert abs(north) < 0.03 * abs(east)


@pytest.mark.parametrize("estimate_accel_bias", [False, True])
def test_the_first_order_gains_are_the_solutions_own_response(estimate_accel_bias):
    """Every bias axis, gyro and accelerometer (the vertical gyro bias turns the tracked body frame, an
    error coarse's mean gyro does not have): the gains against finite differences of the solution,
    with the accelerometer bias left out of the model and estimated (then it errs by its prior's pull)."""
    lat, psi = np.radians(55.0), np.radians(-70.0)
    noise = SensorNoise(sensor_model("tactical")) if estimate_accel_bias else None
    ref = solve(preintegrate(_static_record(psi, lat), 1.0), lat, 600, noise)
    for kind, step, gain in (("gyro", 1e-7, ref.gyro_bias_gain), ("accel", 1e-3, ref.accel_bias_gain)):
        for i in range(3):
            d = np.zeros(3)
            d[i] = step
            rec = _static_record(psi, lat, **({"gyro_bias": d} if kind == "gyro" else {"accel_bias": d}))
            sol = solve(preintegrate(rec, 1.0), lat, 600, noise)
            fd = wrap_angle(np.array([sol.heading0 - ref.heading0, sol.heading_end - ref.heading_end])) / step
            assert np.allclose(fd, gain[:2, i], rtol=2e-2, atol=2e-2 * np.abs(gain[:2]).max()), (kind, i, fd, gain[:2, i])
            # and the whole attitude error at the end, C_end = Exp(φ)·C_end,ref
            phi = so3_log(sol.C_end @ ref.C_end.T) / step
            assert np.allclose(phi, gain[2:, i], rtol=2e-2, atol=2e-2 * np.abs(gain[2:]).max()), (kind, i, phi, gain[2:, i])


def test_noise_free_static_record_gives_the_true_heading():
    lat = np.radians(-33.0)
    sol = solve(preintegrate(_static_record(np.radians(150.0), lat), 1.0), lat, 600)
    assert abs(wrap_angle(sol.heading0 - np.radians(150.0))) < 1e-9
    assert abs(wrap_angle(sol.heading_end - np.radians(150.0))) < 1e-9


def _monte_carlo(motion, runs, grade="tactical", duration=300.0, **kw):
    z = []
    sig = []
    for seed in range(runs):
        spec = ScenarioSpec(motion=motion, grade=grade, duration_s=duration, latitude_deg=40.0, rate_hz=100.0, **kw)
        rec, truth = generate(spec, seed)
        e = InertialFrame().align(rec, truth.latitude, truth.sensor, [duration])
        z.append(wrap_angle(e.initial_heading[-1] - truth.heading0))
        sig.append(e.initial_heading_sigma[-1])
    return np.array(z), np.array(sig)


@pytest.mark.parametrize(
    "motion, grade, kw",
    [
        ("static", "tactical", {}),  # the turn-on bias dominates: ~5°
        ("static", "navigation", {}),  # bias, angle and velocity random walk of the same order
        ("carousel", "tactical", {"yaw_rate_deg_s": 6.0}),  # horizontal bias averaged by the turning
    ],
)
def test_error_is_its_own_first_order_sigma(motion, grade, kw):
    """Mean of (error/σ)² over n runs against its χ² band (99.9 %, n degrees of freedom)."""
    n = 40
    z, s = _monte_carlo(motion, n, grade=grade, **kw)
    q = float(np.mean((z / s) ** 2))
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], n) / n
    assert lo < q < hi, (q, lo, hi, np.degrees(np.sqrt(np.mean(z**2))), np.degrees(np.sqrt(np.mean(s**2))))
