"""The declared-static estimators (static-kf, static-map): the closed form of a static platform, a
hand-built batch least-squares reference, the known-rotation bound, and what a declared sway costs."""

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from northbench.estimators.base import UnsupportedInput
from northbench.estimators.checks import parametrize_with_checks
from northbench.estimators.preintegration import preintegrate
from northbench.estimators.static_kf import StaticKF
from northbench.estimators.static_map import StaticMAP
from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios.crlb import heading_bound
from northbench.scenarios.earth import OMEGA_IE, normal_gravity
from northbench.scenarios.geometry import UNIFORM_HEADING_SIGMA, wrap_angle
from northbench.scenarios.record import ImuRecord


@parametrize_with_checks([StaticKF(), StaticMAP()])
def test_conformance(estimator, check):
    check(estimator)


def _static(seed, grade="navigation", duration_s=60.0, **kw):
    return generate(ScenarioSpec(motion="static", grade=grade, duration_s=duration_s, rate_hz=100, latitude_deg=40, **kw), seed)


def test_strictly_static_sigma_is_the_closed_form():
    """A static platform with a constant bias: the heading is learned only from the levelled east gyro,
    σ² = (σ_b² + N²/T)/Ω_h² + (σ_a·tan L/g)² (the east bias against the Earth rate, and the tilt an
    accelerometer bias leaves, read through the vertical Earth rate)."""
    for grade, T in (("navigation", 60.0), ("tactical", 600.0)):
        rec, tr = _static(1, grade, T)
        s = tr.sensor.prior()
        sb, N = float(s.gyro.bias_sigma[0]), float(s.gyro.noise_density[0])
        sa, L = float(s.accel.bias_sigma[0]), tr.latitude
        closed = np.sqrt((sb**2 + N**2 / T) / (OMEGA_IE * np.cos(L)) ** 2 + (sa * np.tan(L) / normal_gravity(L)) ** 2)
        for est in (StaticMAP(), StaticKF()):
            e = est.align(rec, L, s, [T])
            assert e.initial_heading_sigma[0] == pytest.approx(closed, rel=2e-3), (grade, est.name)
            assert e.heading_sigma[0] == pytest.approx(closed, rel=2e-3)


def test_sigma_reaches_the_known_rotation_bound():
    """The bound of a platform known not to turn (scenarios.crlb, independent code) is what a static
    declaration buys on a navigation-grade minute: 15 % below the unaided bound. The tilt the
    accelerometer bias leaves, which that bound takes as exact, is the only difference."""
    rec, tr = _static(2)
    s = tr.sensor.prior()
    known = heading_bound(tr, model="spatial", eval_times=[60.0], rotation="known").initial[0]
    unaided = heading_bound(tr, model="spatial", eval_times=[60.0]).initial[0]
    tilt = float(s.accel.bias_sigma[0]) * np.tan(tr.latitude) / normal_gravity(tr.latitude)
    sigma = StaticMAP().align(rec, tr.latitude, s, [60.0]).initial_heading_sigma[0]
    assert known < 0.9 * unaided
    assert sigma == pytest.approx(np.hypot(known, tilt), rel=2e-3)


def _reference(rec, latitude, sensor, bin_s=1.0):
    """The MAP of the declared-static model built by hand: C (a scipy Rotation), a constant gyro bias
    and an accelerometer bias, every bin's gyro rotation vector and "up" stacked, whitened and solved
    by scipy's least_squares; σ of the heading from (JᵀJ)⁻¹. The estimators' prior on heading (the σ of a
    heading uniform on the circle, about the levelled mean gyro of the first 10 s) is in too: it moves σ
    by about 1e-3 on a tactical record. Shares only the preintegration."""
    N = np.asarray(sensor.gyro.noise_density, dtype=float)
    bins = preintegrate(rec, bin_s, gyro_noise_density=N, accel_noise_density=np.asarray(sensor.accel.noise_density, dtype=float))
    phi = Rotation.from_matrix(bins.dR).as_rotvec()
    w = np.array([np.cos(latitude), 0.0, -np.sin(latitude)]) * OMEGA_IE
    g = normal_gravity(latitude)
    sb, sa = np.asarray(sensor.gyro.bias_sigma, dtype=float), np.asarray(sensor.accel.bias_sigma, dtype=float)
    Wg = np.linalg.cholesky(np.linalg.inv(bins.cov))  # whitening: r·Wg
    f0 = bins.up[: int(round(10.0 / bin_s))].mean(axis=0)
    roll, pitch = np.arctan2(-f0[1], -f0[2]), np.arctan2(f0[0], np.hypot(f0[1], f0[2]))

    n0 = int(round(10.0 / bin_s))
    C_lev = Rotation.from_euler("ZYX", [0.0, pitch, roll]).as_matrix()
    wl = C_lev @ (phi[:n0].sum(axis=0) / bins.dt[:n0].sum())
    psi_start = np.arctan2(-wl[1], wl[0])

    def attitude(p):
        return Rotation.from_euler("ZYX", [p[0], p[1], p[2]])  # heading, pitch, roll: C_nb

    def residuals(p):
        C = attitude(p).as_matrix()
        b, ba = p[3:6], p[6:9]
        rg = phi - bins.dt[:, None] * (C.T @ w + b)
        f = C.T @ np.array([0.0, 0.0, -g]) + ba
        ru = (bins.up - f / np.linalg.norm(f)) / bins.up_sigma[:, None]
        prior = [float(wrap_angle(p[0] - psi_start)) / UNIFORM_HEADING_SIGMA]
        return np.concatenate([np.einsum("ki,kij->kj", rg, Wg).ravel(), ru.ravel(), b / sb, ba / sa, prior])

    best = None
    for psi in np.linspace(-np.pi, np.pi, 8, endpoint=False):
        r = least_squares(residuals, np.r_[psi, pitch, roll, np.zeros(6)], method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
        best = r if best is None or r.cost < best.cost else best
    cov = np.linalg.inv(best.jac.T @ best.jac)
    return float(wrap_angle(best.x[0])), float(np.sqrt(cov[0, 0]))


@pytest.mark.parametrize("grade, T, seed", [("navigation", 60.0, 3), ("tactical", 300.0, 4), ("consumer", 120.0, 5)])
def test_map_is_the_hand_built_least_squares(grade, T, seed):
    rec, tr = _static(seed, grade, T)
    s = tr.sensor.prior()
    psi, sigma = _reference(rec, tr.latitude, s)
    e = StaticMAP().align(rec, tr.latitude, s, [T])
    if sigma > UNIFORM_HEADING_SIGMA:
        assert e.initial_heading_sigma[0] > 0.5 * UNIFORM_HEADING_SIGMA
        return
    assert abs(float(wrap_angle(e.initial_heading[0] - psi))) < 1e-3 * sigma
    assert e.initial_heading_sigma[0] == pytest.approx(sigma, rel=1e-3)


def test_filter_is_the_map_to_second_order():
    """One Kalman pass at the first nominal against Gauss–Newton to convergence: the same σ, and
    headings a small fraction of it apart (the nominal's own error squared)."""
    rec, tr = _static(6, "tactical", 600.0)
    times = [60.0, 300.0, 600.0]
    a = StaticKF().align(rec, tr.latitude, tr.sensor.prior(), times)
    b = StaticMAP().align(rec, tr.latitude, tr.sensor.prior(), times)
    np.testing.assert_allclose(a.initial_heading_sigma, b.initial_heading_sigma, rtol=2e-3)
    assert np.all(np.abs(wrap_angle(a.initial_heading - b.initial_heading)) < 0.05 * b.initial_heading_sigma)


def test_varying_bias_is_carried():
    """A bias instability makes an old bias estimate stale: σ with it exceeds σ without, and stays at or
    below the unaided bound with the same bias model (which does not know the platform is static)."""
    kw = dict(gyro_instability_deg_h=0.02, gyro_correlation_time_s=100.0)
    rec, tr = _static(7, "navigation", 600.0, **kw)
    rec0, tr0 = _static(7, "navigation", 600.0)
    e = StaticMAP().align(rec, tr.latitude, tr.sensor.prior(), [600.0])
    e0 = StaticMAP().align(rec0, tr0.latitude, tr0.sensor.prior(), [600.0])
    unaided = heading_bound(tr, model="spatial", eval_times=[600.0]).initial[0]
    assert e.initial_heading_sigma[0] > 1.05 * e0.initial_heading_sigma[0]
    assert e.initial_heading_sigma[0] <= unaided * 1.002


def test_declaring_sway_costs_and_a_turn_is_unknown():
    rec, tr = _static(8, "navigation", 120.0)
    s = tr.sensor.prior()
    strict = StaticMAP().align(rec, tr.latitude, s, [120.0]).initial_heading_sigma[0]
    swaying = StaticMAP(sway_deg=0.01, bin_s=10.0).align(rec, tr.latitude, s, [120.0]).initial_heading_sigma[0]
    assert swaying > strict
    turned, ttr = generate(ScenarioSpec(motion="carousel", grade="navigation", duration_s=120, rate_hz=100, latitude_deg=40), 8)
    for est in (StaticMAP(), StaticKF()):
        e = est.align(turned, ttr.latitude, ttr.sensor.prior(), [120.0])
        assert e.initial_heading_sigma[0] == pytest.approx(UNIFORM_HEADING_SIGMA)


def test_a_declared_sway_covers_a_moored_ship():
    """The sway motion (roll ±5°, pitch ±2°, yaw ±1°) declared as its RMS, 3.5°: the error within 4σ.
    The first 10 s's mean gyro is mostly sway, so the filter's first nominal may be anywhere round the
    circle: it must re-linearise its way to the answer the MAP gets."""
    rec, tr = generate(ScenarioSpec(motion="sway", grade="tactical", duration_s=300, rate_hz=100, latitude_deg=40), 9)
    a = StaticMAP(sway_deg=3.5, bin_s=10.0).align(rec, tr.latitude, tr.sensor.prior(), [300.0])
    b = StaticKF(sway_deg=3.5, bin_s=10.0).align(rec, tr.latitude, tr.sensor.prior(), [300.0])
    for e in (a, b):
        assert np.isfinite(e.initial_heading_sigma[0]) and e.initial_heading_sigma[0] < np.radians(20.0)
        assert abs(float(wrap_angle(e.initial_heading[0] - tr.heading0))) < 4.0 * e.initial_heading_sigma[0]
    assert abs(float(wrap_angle(a.initial_heading[0] - b.initial_heading[0]))) < 0.05 * a.initial_heading_sigma[0]


def test_needs_both_triads():
    rec, tr = _static(10, "navigation", 30.0)
    cut = ImuRecord(rec.time, rec.gyro, rec.accel, rec.gyro_axes, (True, True, False), dict(rec.meta))
    for est in (StaticMAP(), StaticKF()):
        with pytest.raises(UnsupportedInput, match="triad"):
            est.align(cut, tr.latitude, tr.sensor.prior())


def test_streamed_filter_is_the_batch_run():
    """static-kf fed in irregular chunks answers, at each moment, as the batch run on the same prefix
    (before the first 10 s too, where the nominal comes from the data so far)."""
    from northbench.estimators.streaming import make_follower

    rec, tr = _static(11, "navigation", 90.0)
    s = tr.sensor.prior()

    def part(a, b):
        return ImuRecord(rec.time[a:b], rec.gyro[a:b], rec.accel[a:b], rec.gyro_axes, rec.accel_axes, dict(rec.meta))

    rng = np.random.default_rng(3)
    i = 150
    f = make_follower(StaticKF(), tr.latitude, s, part(0, i))
    compared = 0
    while i < rec.n:
        j = min(rec.n, i + int(rng.integers(50, 900)))
        f.push(part(i, j))
        snap = f.snapshot()
        k = int(np.searchsorted(rec.time, snap.time + 1e-9))
        b = StaticKF().align(part(0, k), tr.latitude, s)
        assert abs(float(wrap_angle(snap.initial_heading - b.initial_heading[-1]))) <= 1e-9 * b.initial_heading_sigma[-1] + 1e-12
        assert snap.initial_heading_sigma == pytest.approx(b.initial_heading_sigma[-1], rel=1e-9)
        compared += 1
        i = j
    assert compared > 10
