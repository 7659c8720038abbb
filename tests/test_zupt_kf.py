"""``zupt-kf`` (estimators.zupt_kf): inertial-frame coarse alignment, then a zero-velocity Kalman filter.

Held to closed forms and to the bound, not to its own earlier output: on a noise-free static record it
holds the true heading; on a static base the heading and the east gyro bias are one unobservable
combination, so with a horizontal bias it keeps the gyrocompass error −b_E/(Ω cos L) and claims no
better than the bias allows; over Monte Carlo batches (slow) its σ is its error (χ² bands) and at
10 min it is at the Cramér–Rao bound.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from northbench.estimators.checks import parametrize_with_checks
from northbench.estimators.inertial_frame import InertialFrame
from northbench.estimators.zupt_kf import ZuptKF
from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios.crlb import heading_bound
from northbench.scenarios.earth import OMEGA_IE, attitude_from_euler
from northbench.scenarios.geometry import wrap_angle
from northbench.scenarios.sensors import sensor_model

from .test_inertial_frame import _static_record


@parametrize_with_checks([InertialFrame(), ZuptKF()])
def test_conformance(estimator, check):
    check(estimator)


def test_noise_free_static_record_keeps_the_true_heading():
    lat, psi = np.radians(48.0), np.radians(-35.0)
    e = ZuptKF().align(_static_record(psi, lat), lat, sensor_model("tactical"), [30.0, 120.0, 600.0])
    assert np.all(np.abs(wrap_angle(e.heading - psi)) < 1e-6)
    assert np.all(np.abs(wrap_angle(e.initial_heading - psi)) < 1e-6)


def test_on_a_static_base_the_east_gyro_bias_stays_in_the_heading():
    lat, psi = np.radians(40.0), np.radians(20.0)
    C_nb = attitude_from_euler(0.0, 0.0, psi).as_matrix().reshape(3, 3)
    b_n = np.radians(np.array([0.0, 0.8, 0.0]) / 3600.0)  # an east bias, rad/s
    sensor = sensor_model("tactical")
    e = ZuptKF().align(_static_record(psi, lat, gyro_bias=C_nb.T @ b_n), lat, sensor, [600.0])
    Om_h = OMEGA_IE * np.cos(lat)
    expected = np.arctan2(-b_n[1], Om_h)
    assert abs(wrap_angle(e.initial_heading[-1] - psi - expected)) < 0.02 * abs(expected)
    # what the bias prior alone leaves: σ_b,E / (Ω cos L), the static bound's floor
    floor = np.sqrt(np.mean(np.asarray(sensor.gyro.bias_sigma[:2]) ** 2)) / Om_h
    assert e.initial_heading_sigma[-1] > 0.95 * floor


def _batch(motion, grade, n, duration=600.0):
    times = [120.0, duration]
    z0, z1, eff = [], [], []
    for seed in range(n):
        spec = ScenarioSpec(motion=motion, grade=grade, duration_s=duration, latitude_deg=40.0, **({"yaw_rate_deg_s": 6.0} if motion == "carousel" else {}))
        rec, truth = generate(spec, 100 + seed)
        e = ZuptKF().align(rec, truth.latitude, truth.sensor, times)
        b = heading_bound(truth, eval_times=times).initial
        z0.append(wrap_angle(e.initial_heading - truth.heading0) / e.initial_heading_sigma)
        z1.append(wrap_angle(e.heading[-1] - truth.heading_end) / e.heading_sigma[-1])
        eff.append(e.initial_heading_sigma / b)
    return np.array(z0), np.array(z1), np.array(eff)


@pytest.mark.slow
@pytest.mark.parametrize("motion, grade", [("static", "tactical"), ("static", "navigation"), ("carousel", "tactical")])
def test_monte_carlo_sigma_is_the_error_and_at_10_min_at_the_bound(motion, grade):
    n = 30
    z0, z1, ratio = _batch(motion, grade, n)
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], n) / n
    for which, q in (("initial heading", np.mean(z0[:, -1] ** 2)), ("heading", np.mean(z1**2))):
        assert lo < q < hi, (which, q, lo, hi)
    # σ at 10 min against the bound: within the filters' efficiency band
    assert 0.9 < float(np.mean(ratio[:, -1])) < 1.25, np.mean(ratio, axis=0)
