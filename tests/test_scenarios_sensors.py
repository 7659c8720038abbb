"""Sensor errors of the scenario generator and their statistics (white noise, biases, Gauss–Markov,
rate random walk, scale factor), absent axes, determinism of the random streams, sensor grades and
spec validation.

References are built independently of the code under test (tests/scenario_refs.py). Statistical
tolerances are stated in standard errors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from northbench.scenarios import ScenarioSpec, SpecError, generate, sensor_model
from northbench.scenarios.sensors import GRADE_TABLE

from .scenario_refs import DEG_H, DEG_RT_H, c_nb, noise_free, omega_ie_n

# ------------------------------------------------------------------------------------ noise statistics


def allan_dev(x, m):
    """Non-overlapping Allan deviation of columns of x for clusters of m samples."""
    k = x.shape[0] // m
    means = x[: k * m].reshape(k, m, -1).mean(axis=1)
    return np.sqrt(0.5 * np.mean(np.diff(means, axis=0) ** 2, axis=0)), k


def test_allan_deviation_matches_arw():
    arw = 0.15  # °/√h
    spec = ScenarioSpec(duration_s=3600.0, heading_deg=30.0, gyro_arw_deg_rt_h=arw, gyro_bias_sigma_deg_h=0.0)
    rec, _ = generate(spec, 21)
    x = rec.gyro - rec.gyro.mean(axis=0)
    m = int(spec.rate_hz * 1.0)  # τ = 1 s
    adev, k = allan_dev(x, m)
    N = arw * DEG_RT_H
    ratio = adev / (N / math.sqrt(1.0))  # σ_A(τ) = N/√τ for white rate noise
    pooled = math.sqrt(np.mean(ratio**2))
    # relative standard error of a non-overlapping ADEV from k clusters ≈ 1/√(2(k−1)): 1.2 % per axis
    # for k = 3600, 0.7 % pooled over three axes, so 5 % is ≥ 4 standard errors per axis
    se = 1.0 / math.sqrt(2 * (k - 1))
    assert 0.05 > 4 * se
    assert np.all(np.abs(ratio - 1.0) < 0.05), ratio
    assert abs(pooled - 1.0) < 5 * se / math.sqrt(3)
    test_allan_deviation_matches_arw.measured = ratio


def test_per_sample_sigma_option():
    sigma = 3.0  # °/h per sample at the sample rate (the paper's figure)
    for rate in (100.0, 400.0):
        spec = ScenarioSpec(duration_s=100.0, rate_hz=rate, heading_deg=0.0, gyro_sigma_deg_h=sigma, gyro_bias_sigma_deg_h=0.0)
        rec, truth = generate(spec, 1)
        # N = σ_d·√dt
        np.testing.assert_allclose(truth.sensor.gyro.noise_density, sigma * DEG_H / math.sqrt(rate), rtol=1e-12)
        s = rec.gyro.std(axis=0, ddof=1)
        # standard error of a sample standard deviation of n normal samples ≈ σ/√(2n); 5 SE
        se = sigma * DEG_H / math.sqrt(2 * rec.n)
        assert np.all(np.abs(s - sigma * DEG_H) < 5 * se), s / (sigma * DEG_H)
    with pytest.raises(SpecError, match="not both"):
        ScenarioSpec(gyro_sigma_deg_h=3.0, gyro_arw_deg_rt_h=0.01)


def test_drawn_biases_are_normal_with_the_grade_sigma():
    sb = np.array([1.0, 2.0, 0.5])  # °/h
    spec = ScenarioSpec(duration_s=1.0, heading_deg=0.0, gyro_bias_sigma_deg_h=tuple(sb), accel_bias_sigma_mg=0.3)
    n_seeds = 200
    gb = np.array([generate(spec, s)[1].gyro_bias for s in range(n_seeds)]) / DEG_H
    ab = np.array([generate(spec, s)[1].accel_bias for s in range(n_seeds)]) / (1e-3 * 9.80665)
    for draws, sigma in ((gb, sb), (ab, np.full(3, 0.3))):
        chi2 = np.sum((draws / sigma) ** 2)
        dof = draws.size
        # Σ(b/σ)² ~ χ²(600) if b ~ N(0, σ²); two-sided 0.1 % test
        assert stats.chi2.ppf(0.0005, dof) < chi2 < stats.chi2.ppf(0.9995, dof), chi2 / dof
        # zero mean: each axis mean within 5 standard errors σ/√n
        assert np.all(np.abs(draws.mean(axis=0)) < 5 * sigma / math.sqrt(n_seeds))
    # a fixed bias overrides the draw, on every seed
    fixed = ScenarioSpec(duration_s=1.0, gyro_bias_deg_h=(1.0, -2.0, 3.0), gyro_bias_sigma_deg_h=5.0)
    for s in range(3):
        np.testing.assert_allclose(generate(fixed, s)[1].gyro_bias, np.array([1.0, -2.0, 3.0]) * DEG_H, rtol=1e-12)


def test_gauss_markov_correlation_time():
    tau, inst = 5.0, 10.0  # s, °/h
    spec = ScenarioSpec(
        duration_s=3600.0,
        rate_hz=10.0,
        heading_deg=0.0,
        gyro_bias_sigma_deg_h=0.0,
        gyro_arw_deg_rt_h=0.0,
        gyro_instability_deg_h=inst,
        gyro_correlation_time_s=tau,
    )
    rec, truth = generate(spec, 4)
    x = truth.gyro_bias_t  # constant part is zero
    # the bias in the truth is the bias in the data (noise off): gyro − C_bn ω_ie = bias_t
    expect = c_nb(0, 0, 0).T @ omega_ie_n(40.0)
    np.testing.assert_allclose(rec.gyro - expect, x, atol=1e-18)
    dt = 1.0 / spec.rate_hz
    # AR(1) coefficient by least squares, pooled over the three axes; τ = −dt / ln φ
    phi = np.sum(x[:-1] * x[1:]) / np.sum(x[:-1] ** 2)
    tau_hat = -dt / math.log(phi)
    # relative standard error of τ from a record of T ≫ τ is ≈ √(2τ/T): 3.0 % for T/τ = 720 per axis,
    # 1.7 % over three axes; 20 % is > 6 standard errors
    assert tau_hat == pytest.approx(tau, rel=0.2), tau_hat
    # stationary σ: var of x ≈ σ² with the same relative precision (15 % on σ is generous)
    assert np.sqrt(np.mean(x**2)) == pytest.approx(inst * DEG_H, rel=0.15)
    test_gauss_markov_correlation_time.measured = tau_hat


def test_rate_random_walk_variance_grows_linearly():
    K = 2.0  # °/h/√h
    Ks = K * DEG_H / 60.0  # rad/s/√s
    spec = ScenarioSpec(duration_s=100.0, rate_hz=10.0, heading_deg=0.0, gyro_bias_sigma_deg_h=0.0, gyro_arw_deg_rt_h=0.0, gyro_rrw_deg_h_rt_h=K)
    runs = np.array([generate(spec, s)[1].gyro_bias_t for s in range(200)])  # (seeds, n, 3)
    t = generate(spec, 0)[1].time
    dt = 1.0 / spec.rate_hz
    # increments are iid N(0, K²dt): variance from 200·1000·3 increments, relative SE √(2/n) ≈ 0.1 %
    inc = np.diff(runs, axis=1)
    assert np.var(inc) == pytest.approx(Ks**2 * dt, rel=0.01)
    # across realizations var b(t) = K²·(t + dt) (row 0 already holds one increment); 600
    # realizations: relative SE of a variance √(2/600) = 5.8 %; allow 4 SE
    for tt in (10.0, 25.0, 50.0, 100.0):
        k = int(round(tt / dt))
        v = np.mean(runs[:, k, :] ** 2)
        assert v == pytest.approx(Ks**2 * (t[k] + dt), rel=0.23), (tt, v / (Ks**2 * t[k]))
    # slope of var(t) through the origin, fitted over the record: linear growth
    v_t = np.mean(runs**2, axis=(0, 2))
    slope = np.sum(v_t * (t + dt)) / np.sum((t + dt) ** 2)
    assert slope == pytest.approx(Ks**2, rel=0.15)


def test_independent_gauss_markov_and_rate_random_walk_streams():
    """generator.py: 'Every random stream is its own child of the seed's SeedSequence, so adding one
    error term does not change the others' draws'. Adding a Gauss–Markov bias must then leave the
    rate-random-walk realization unchanged: bias_t(RRW+GM) − bias_t(GM) == bias_t(RRW)."""
    base = dict(duration_s=100.0, rate_hz=10.0, heading_deg=0.0, gyro_bias_sigma_deg_h=0.0, gyro_arw_deg_rt_h=0.0)
    gm = dict(gyro_instability_deg_h=1.0, gyro_correlation_time_s=50.0)
    _, rrw = generate(ScenarioSpec(**base, gyro_rrw_deg_h_rt_h=1.0), 3)
    _, both = generate(ScenarioSpec(**base, gyro_rrw_deg_h_rt_h=1.0, **gm), 3)
    _, only_gm = generate(ScenarioSpec(**base, **gm), 3)
    np.testing.assert_allclose(both.gyro_bias_t - only_gm.gyro_bias_t, rrw.gyro_bias_t, rtol=1e-9, atol=1e-18)


def test_scale_factor_applied():
    ppm = (1000.0, -2000.0, 500.0)
    kw = dict(motion="random-yaw", bandwidth=5.0, tilt_deg=5.0, duration_s=30.0, heading_deg=20.0)
    rec0, _ = generate(noise_free(**kw), 2)
    rec1, truth = generate(noise_free(gyro_scale_ppm=ppm, accel_scale_ppm=(-300.0, 0.0, 100.0), **kw), 2)
    s = np.array(ppm) * 1e-6
    np.testing.assert_allclose(truth.gyro_scale, s)
    np.testing.assert_allclose(rec1.gyro, rec0.gyro * (1 + s), rtol=1e-14, atol=1e-20)
    np.testing.assert_allclose(rec1.accel, rec0.accel * (1 + np.array([-300e-6, 0.0, 100e-6])), rtol=1e-14)


# ---------------------------------------------------------------------------------------- absent axes


def test_absent_axes_are_nan_and_flagged():
    rec, truth = generate(ScenarioSpec(gyro_axes="xz", accel_axes="xy", duration_s=2.0), 0)
    assert rec.gyro_axes == (True, False, True)
    assert rec.accel_axes == (True, True, False)
    assert np.all(np.isnan(rec.gyro[:, 1])) and np.all(np.isfinite(rec.gyro[:, [0, 2]]))
    assert np.all(np.isnan(rec.accel[:, 2])) and np.all(np.isfinite(rec.accel[:, :2]))
    assert truth.sensor.gyro.present == (True, False, True)


# ---------------------------------------------------------------------------------------- determinism


def _arrays(rec, truth):
    return [rec.time, rec.gyro, rec.accel, truth.roll, truth.pitch, truth.yaw, truth.gyro_bias_t, truth.accel_bias_t]


def test_determinism_and_independent_streams():
    spec = ScenarioSpec(motion="random-yaw", bandwidth=3.0, tilt_deg=2.0, duration_s=20.0, grade="stim300", vibration_m_s2=0.1)
    a = _arrays(*generate(spec, 42))
    b = _arrays(*generate(spec, 42))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    ss = np.random.SeedSequence(42)
    c = _arrays(*generate(spec, ss))
    d = _arrays(*generate(spec, ss))  # the SeedSequence is not consumed
    assert all(np.array_equal(x, y) for x, y in zip(c, d))
    assert all(np.array_equal(x, y) for x, y in zip(a, c))
    child = np.random.SeedSequence(7).spawn(3)[1]
    assert all(np.array_equal(x, y) for x, y in zip(_arrays(*generate(spec, child)), _arrays(*generate(spec, child))))
    e = _arrays(*generate(spec, 43))
    assert not np.array_equal(a[1], e[1]) and not np.array_equal(a[2], e[2]) and not np.array_equal(a[5], e[5])
    # a random heading is reproducible and seed-dependent
    h = [generate(ScenarioSpec(duration_s=1.0), s)[1].heading0 for s in (1, 1, 2)]
    assert h[0] == h[1] != h[2]
    # changing only the accelerometer errors leaves the gyro (and the motion) bit-identical
    rec0, tr0 = generate(spec, 42)
    for change in (dict(accel_vrw_m_s_rt_h=0.5), dict(accel_bias_sigma_mg=5.0), dict(accel_instability_mg=0.1), dict(vibration_m_s2=0.0)):
        rec1, tr1 = generate(spec.replace(**change), 42)
        assert np.array_equal(rec0.gyro, rec1.gyro), change
        assert np.array_equal(tr0.yaw, tr1.yaw)
        assert not np.array_equal(rec0.accel, rec1.accel)
    # and changing only the gyro noise leaves the accelerometer and the gyro bias unchanged
    rec2, tr2 = generate(spec.replace(gyro_arw_deg_rt_h=1.0), 42)
    assert np.array_equal(rec0.accel, rec2.accel) and np.array_equal(tr0.gyro_bias, tr2.gyro_bias)


# --------------------------------------------------------------------------------------------- grades


@pytest.mark.parametrize("grade", list(GRADE_TABLE) + ["nav-heading", "nav-tilt", "xy=industrial,z=navigation"])
def test_grades_build(grade):
    m = sensor_model(grade)
    rec, truth = generate(ScenarioSpec(grade=grade, duration_s=1.0), 0)
    assert np.all(np.isfinite(rec.gyro)) and np.all(np.isfinite(rec.accel))
    if grade in GRADE_TABLE:
        b, arw, ab, vrw = GRADE_TABLE[grade]
        np.testing.assert_allclose(m.gyro.bias_sigma, b * DEG_H)
        np.testing.assert_allclose(m.gyro.noise_density, arw * DEG_RT_H)
        np.testing.assert_allclose(m.accel.bias_sigma, ab * 1e-3 * 9.80665)
        np.testing.assert_allclose(m.accel.noise_density, vrw / 60.0)


def test_grade_mixes():
    mix = sensor_model("xy=industrial,z=navigation")
    named = sensor_model("nav-heading")
    nav, ind = GRADE_TABLE["navigation"], GRADE_TABLE["industrial"]
    for m in (mix, named):
        np.testing.assert_allclose(m.gyro.noise_density, np.array([ind[1], ind[1], nav[1]]) * DEG_RT_H)
        np.testing.assert_allclose(m.gyro.bias_sigma, np.array([ind[0], ind[0], nav[0]]) * DEG_H)
    for bad in ("bogus", "xy=industrial", "xy=industrial,z=bogus", ""):
        with pytest.raises(ValueError):
            sensor_model(bad)
    with pytest.raises(ValueError, match="grade"):
        ScenarioSpec(grade="bogus")


# ---------------------------------------------------------------------------------------- spec checks


@pytest.mark.parametrize(
    "data,path",
    [
        ({"lattitude_deg": 40}, "scenario.lattitude_deg"),
        ({"latitude_deg": "north"}, "scenario.latitude_deg"),
        ({"latitude_deg": 95}, "scenario.latitude_deg"),
        ({"duration_s": True}, "scenario.duration_s"),
        ({"duration_s": 0}, "scenario.duration_s"),
        ({"rate_hz": 0.5}, "scenario.rate_hz"),
        ({"motion": "spin"}, "scenario.motion"),
        ({"maytag_positions": 3}, "scenario.maytag_positions"),
        ({"gyro_axes": "xq"}, "scenario.gyro_axes"),
        ({"gyro_bias_sigma_deg_h": [1.0, 2.0]}, "scenario.gyro_bias_sigma_deg_h"),
        ({"gyro_arw_deg_rt_h": -0.1}, "scenario.gyro_arw_deg_rt_h"),
        ({"gyro_correlation_time_s": 0}, "scenario.gyro_correlation_time_s"),
        ({"heading_deg": float("nan")}, "scenario.heading_deg"),
        ({"grade": 3}, "scenario.grade"),
        ({"motion": "profile"}, "scenario.profile"),
    ],
)
def test_from_mapping_rejects(data, path):
    with pytest.raises(SpecError) as exc:
        ScenarioSpec.from_mapping(data)
    assert path in str(exc.value)
    # the caller's key path prefix is used
    with pytest.raises(SpecError) as exc:
        ScenarioSpec.from_mapping(data, where="campaign.scenarios[2]")
    assert "campaign.scenarios[2]." + path.split(".", 1)[1] in str(exc.value)


def test_from_mapping_accepts_and_round_trips():
    spec = ScenarioSpec.from_mapping({"motion": "maytag", "latitude_deg": -35, "maytag_positions": 4, "gyro_bias_deg_h": [1, 2, 3], "duration_s": 60})
    assert spec.latitude_deg == -35.0 and spec.maytag_positions == 4 and spec.gyro_bias_deg_h == (1.0, 2.0, 3.0)
    assert ScenarioSpec.from_mapping(spec.to_dict()) == spec
    with pytest.raises(SpecError, match="scenario"):
        ScenarioSpec.from_mapping([("motion", "static")])
