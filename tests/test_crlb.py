"""The Cramér–Rao bound on heading against its closed forms (docs/design.md, "The bound").

Closed forms are written here from the physics: a horizontal gyro reads Ω_h·cos(ψ + A) + b + n with
n white of density N; over a record of length T the Fisher information on A is
T·Ω_h²·Var_t[sin ψ]/N² per gyro once the bias is eliminated (Var_t over the samples), more with a
bias prior. Known-rotation bounds follow these to numerical precision, so their tolerances are tight;
the gyro-rotation figures are the ones measured when the bound was first written, checked to ±3 %.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios.crlb import heading_bound

OMEGA = 7.292115e-5
DEG = math.pi / 180.0
DEG_H = DEG / 3600.0
DEG_RT_H = DEG / 60.0


def omega_h(lat_deg):
    return OMEGA * math.cos(lat_deg * DEG)


def closed_form_two_gyros(N, lat_deg, T):
    """σ_A = N/(Ω_h√T): two orthogonal horizontal gyros, uniform rotation (or static, known bias)."""
    return N / (omega_h(lat_deg) * math.sqrt(T))


def tactical_carousel(**kw):
    base = dict(
        motion="carousel",
        latitude_deg=40.0,
        heading_deg=30.0,
        duration_s=600.0,
        yaw_rate_deg_s=6.0,  # 10 whole turns in 10 min
        grade="tactical",
        gyro_arw_deg_rt_h=0.01,
        accel_vrw_m_s_rt_h=0.0,
        accel_bias_sigma_mg=0.0,
    )
    base.update(kw)
    return ScenarioSpec(**base)


@pytest.fixture(scope="module")
def carousel():
    spec = tactical_carousel()
    _, truth = generate(spec, 1)
    return spec, truth


N_TAC = 0.01 * DEG_RT_H  # rad/√s


# ------------------------------------------------------------------------------------ known rotation


@pytest.mark.parametrize("prior", [True, False])
def test_known_rotation_uniform_carousel(carousel, prior):
    spec, truth = carousel
    T = truth.time[-1] - truth.time[0]
    two = closed_form_two_gyros(N_TAC, 40.0, T)
    # one horizontal gyro: mean of sin² over whole turns is 1/2 → √2 larger; over whole turns the
    # bias decouples from the heading, so the bias treatment does not matter
    b1 = heading_bound(truth, spec.sensor_model(), model="planar", rotation="known", gyro_bias_prior=prior).initial[0]
    b2 = heading_bound(truth, spec.sensor_model(), model="spatial", rotation="known", gyro_bias_prior=prior).initial[0]
    assert b1 == pytest.approx(math.sqrt(2.0) * two, rel=0.01)
    assert b2 == pytest.approx(two, rel=0.01)
    assert two / DEG == pytest.approx(0.122, abs=0.0005)  # the known-rotation figure, 0.122°


@pytest.mark.parametrize("positions", [2, 4])
def test_known_rotation_maytag_general_formula(positions):
    spec = tactical_carousel(motion="maytag", maytag_positions=positions, maytag_dwell_s=50.0, duration_s=400.0, heading_deg=-100.0)
    _, truth = generate(spec, 0)
    b = heading_bound(truth, spec.sensor_model(), model="spatial", rotation="known", gyro_bias_prior=False).initial[0]
    # two horizontal gyros, unknown biases, no prior: var = N²/(T·Ω_h²·(Var_t[sin ψ] + Var_t[cos ψ])),
    # Var_t over the samples after t_0 (those the bound integrates)
    psi = truth.yaw[1:]
    T = truth.time[-1] - truth.time[0]
    V = np.var(np.sin(psi)) + np.var(np.cos(psi))
    expect = N_TAC / (omega_h(40.0) * math.sqrt(T * V))
    # identical sums of the same samples: agreement to rounding (1e-6 relative)
    assert b == pytest.approx(expect, rel=1e-6)
    # and the rotation makes heading observable without a prior, unlike static
    assert np.isfinite(b) and V > 0.5


def test_known_rotation_static():
    lat, T = 40.0, 600.0
    spec = tactical_carousel(motion="static", duration_s=T)
    _, truth = generate(spec, 0)
    # known bias: N/(Ω_h√T)
    known = heading_bound(truth, spec.replace(gyro_bias_sigma_deg_h=0.0).sensor_model(), rotation="known").initial[0]
    assert known == pytest.approx(closed_form_two_gyros(N_TAC, lat, T), rel=0.01)
    # unknown bias, no prior: heading and bias cannot be told apart → inf, not an exception
    free = heading_bound(truth, spec.sensor_model(), rotation="known", gyro_bias_prior=False).initial[0]
    assert np.isinf(free)
    # prior σ_b on two gyros: var = (σ_b² + N²/T)/Ω_h² (the classical b/(Ω cos L) limit)
    for sb in (1.0, 0.05):
        b = heading_bound(truth, spec.replace(gyro_bias_sigma_deg_h=sb).sensor_model(), rotation="known").initial[0]
        expect = math.sqrt((sb * DEG_H) ** 2 + N_TAC**2 / T) / omega_h(lat)
        assert b == pytest.approx(expect, rel=1e-6)
    # a static gyro-rotation bound with no bias prior is unobservable too
    g = heading_bound(truth, spec.sensor_model(), gyro_bias_prior=False).initial[0]
    assert np.isinf(g)


# -------------------------------------------------------------------------------- rotation from gyros


@pytest.mark.parametrize(
    "change,prior,expect_deg",
    [
        (dict(gyro_bias_sigma_deg_h=0.0), True, 0.122),
        ({}, False, 0.244),
        (dict(gyro_bias_sigma_deg_h=3.0), True, 0.202),
        (dict(gyro_bias_sigma_deg_h=1.0), True, 0.144),
    ],
)
def test_gyro_rotation_carousel_figures(carousel, change, prior, expect_deg):
    spec, truth = carousel
    sensor = spec.replace(**change).sensor_model()
    b = heading_bound(truth, sensor, gyro_bias_prior=prior)
    assert b.initial[0] / DEG == pytest.approx(expect_deg, rel=0.03)
    known = heading_bound(truth, sensor, rotation="known", gyro_bias_prior=prior).initial[0]
    assert b.initial[0] >= known * (1 - 1e-9)
    if not prior:
        # unknown yaw-gyro bias: the initial heading is the phase of a sinusoid of unknown frequency,
        # whose bound is twice that of a known frequency
        assert b.initial[0] / known == pytest.approx(2.0, abs=0.05)


def test_gyro_rotation_bound_decreases_with_time(carousel):
    spec, truth = carousel
    sensor = spec.sensor_model()  # 1 °/h prior
    times = np.arange(60.0, 601.0, 60.0)
    b = heading_bound(truth, sensor, times)
    k = heading_bound(truth, sensor, times, rotation="known")
    assert np.all(np.isfinite(b.initial))
    assert np.all(np.diff(b.initial) < 0)
    assert np.all(b.initial >= k.initial * (1 - 1e-9))
    assert np.all(np.isfinite(b.current)) and np.all(b.current > 0)


@pytest.mark.parametrize("change,prior", [(dict(gyro_bias_sigma_deg_h=0.0), True), ({}, False), ({}, True)])
def test_southern_mirror(change, prior):
    north = tactical_carousel(latitude_deg=40.0, **change)
    south = tactical_carousel(latitude_deg=-40.0, **change)
    bn = heading_bound(generate(north, 1)[1], north.sensor_model(), gyro_bias_prior=prior).initial[0]
    bs = heading_bound(generate(south, 1)[1], south.sensor_model(), gyro_bias_prior=prior).initial[0]
    # heading information comes from Ω_h = Ω cos L (even in L); the vertical rate −Ω sin L only offsets
    # the yaw gyro. Same bound to numerical precision (1e-4 relative allows for the linear solve)
    assert bs == pytest.approx(bn, rel=1e-4)


def test_foundation_acceptance_rule():
    """Tactical carousel (the grade preset, its own accelerometers and bias prior): the bound over the
    closed form N/(Ω_h√T) lies in [0.95, 2.2]."""
    spec = ScenarioSpec(motion="carousel", latitude_deg=40.0, heading_deg=30.0, duration_s=600.0, grade="tactical")
    _, truth = generate(spec, 1)
    sensor = spec.sensor_model()
    N = sensor.gyro.noise_density[0]
    T = truth.time[-1] - truth.time[0]
    ratio = heading_bound(truth, sensor).initial[0] / (N / (omega_h(40.0) * math.sqrt(T)))
    assert 0.95 <= ratio <= 2.2, ratio
