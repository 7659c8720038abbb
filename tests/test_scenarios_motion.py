"""Physics of the scenario generator: static readings, motions (carousel, maytag, random yaw, a user
attitude profile) against the gyro.

References are built independently of the code under test (tests/scenario_refs.py: C_nb by hand from
Euler angles, checked here against scipy.spatial.transform.Rotation; normal gravity from the
Somigliana formula; attitude integration with scipy Rotations). Statistical tolerances are stated in
standard errors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from northbench.scenarios import ScenarioSpec, generate

from .scenario_refs import DEG, DEG_H, OMEGA, c_nb, integrate_gyro, noise_free, omega_ie_n, somigliana, truth_rotations

# ------------------------------------------------------------------------------------ hand references


def test_hand_built_dcm_matches_scipy():
    rng = np.random.default_rng(0)
    for _ in range(20):
        r, p, y = rng.uniform(-1.4, 1.4), rng.uniform(-1.4, 1.4), rng.uniform(-math.pi, math.pi)
        ref = Rotation.from_euler("ZYX", [y, p, r]).as_matrix()
        np.testing.assert_allclose(c_nb(r, p, y), ref, atol=1e-14)


def test_normal_gravity_reference_values():
    from northbench.scenarios.earth import normal_gravity

    # WGS84 normal gravity at equator and pole (NIMA TR8350.2 table 3.4)
    assert somigliana(0.0) == pytest.approx(9.7803253359, abs=1e-10)
    assert somigliana(90.0) == pytest.approx(9.8321849378, abs=1e-9)
    for lat in (-60.0, -35.0, 0.0, 40.0, 89.0):
        assert normal_gravity(lat * DEG) == pytest.approx(somigliana(lat), abs=1e-9)


# ------------------------------------------------------------------------------------- static record

STATIC_CASES = [
    # (latitude °, heading °, roll °, pitch °)
    (40.0, 0.0, 0.0, 0.0),
    (40.0, 179.9, 0.0, 0.0),
    (-35.0, -179.9, 0.0, 0.0),
    (-60.0, 180.0, 0.0, 0.0),
    (-60.0, -90.0, 0.0, 0.0),
    (0.0, 45.0, 0.0, 0.0),
    (40.0, 120.0, 10.0, -5.0),
    (-35.0, -150.0, -20.0, 30.0),
]


@pytest.mark.parametrize("lat,heading,roll,pitch", STATIC_CASES)
def test_static_means(lat, heading, roll, pitch):
    bias = np.array([0.5, -0.3, 0.2])  # °/h
    abias = np.array([0.1, -0.2, 0.3])  # mg
    spec = ScenarioSpec(
        motion="static",
        latitude_deg=lat,
        heading_deg=heading,
        roll_deg=roll,
        pitch_deg=pitch,
        duration_s=60.0,
        grade="navigation",
        gyro_bias_deg_h=tuple(bias),
        accel_bias_mg=tuple(abias),
    )
    rec, truth = generate(spec, 7)
    C_bn = c_nb(roll * DEG, pitch * DEG, heading * DEG).T
    n = rec.n
    dt = 1.0 / spec.rate_hz
    # gyro: C_bn ω_ie^n + constant bias; standard error of the mean of n samples of σ_d = N/√dt is
    # σ_d/√n = N/√(n·dt); allow 5 standard errors
    N = np.asarray(truth.sensor.gyro.noise_density)
    se_g = N / np.sqrt(n * dt)
    expect_g = C_bn @ omega_ie_n(lat) + bias * DEG_H
    err_g = rec.gyro.mean(axis=0) - expect_g
    assert np.all(np.abs(err_g) < 5 * se_g), (err_g, se_g)
    # the check is sharp: 5 SE is under 1 % of the Earth rate
    assert np.all(5 * se_g < 0.01 * OMEGA)
    np.testing.assert_allclose(truth.gyro_bias, bias * DEG_H, rtol=1e-12)
    # accelerometer: C_bn·(−g^n) + bias, g the normal gravity at the latitude
    g = somigliana(lat)
    V = np.asarray(truth.sensor.accel.noise_density)
    se_a = V / np.sqrt(n * dt)
    expect_a = C_bn @ np.array([0.0, 0.0, -g]) + abias * 1e-3 * 9.80665
    err_a = rec.accel.mean(axis=0) - expect_a
    assert np.all(np.abs(err_a) < 5 * se_a), (err_a, se_a)
    if roll == 0.0 and pitch == 0.0:
        # level: ≈ −g·ẑ_body
        np.testing.assert_allclose(rec.accel.mean(axis=0) - abias * 1e-3 * 9.80665, [0, 0, -g], atol=5 * se_a.max())
    # the truth records the commanded attitude
    np.testing.assert_allclose(truth.roll, roll * DEG, atol=1e-15)
    np.testing.assert_allclose(truth.pitch, pitch * DEG, atol=1e-15)
    assert np.all(np.abs(np.angle(np.exp(1j * (truth.yaw - heading * DEG)))) < 1e-12)


def test_heading_wrap_at_180():
    for h in (180.0, -180.0, 540.0):
        _, truth = generate(noise_free(heading_deg=h, duration_s=1.0), 0)
        assert np.all(truth.yaw == math.pi)  # (−π, π]: −180° is reported as +180°


# ------------------------------------------------------------------------------------------ carousel


@pytest.mark.parametrize("rate,lat,heading", [(6.0, 40.0, 170.0), (-15.0, -60.0, -179.0)])
def test_carousel_follows_commanded_angle(rate, lat, heading):
    T = 120.0
    spec = noise_free(motion="carousel", yaw_rate_deg_s=rate, latitude_deg=lat, heading_deg=heading, duration_s=T)
    rec, truth = generate(spec, 3)
    dt = np.diff(rec.time)
    # level platform: ω_z = ψ̇ + (C_bn ω_ie)_z = ψ̇ − Ω sin L, so ∫(ω_z + Ω sin L) = ψ(T) − ψ(0) = rate·T.
    # Second-order terms of the exact increment are ~Ω_h·ψ̇·dt² per sample and average out; 1e-6 rad of
    # a 12–31 rad turn is far below anything an estimator would see.
    turned = np.sum((rec.gyro[1:, 2] + OMEGA * math.sin(lat * DEG)) * dt)
    assert turned == pytest.approx(rate * DEG * T, abs=1e-6)
    # truth yaw follows the command, wrapped into (−π, π]
    expect = heading * DEG + rate * DEG * rec.time
    assert np.max(np.abs(np.angle(np.exp(1j * (truth.yaw - expect))))) < 1e-9
    assert np.all(truth.yaw > -math.pi) and np.all(truth.yaw <= math.pi)
    assert np.any(np.abs(np.diff(truth.yaw)) > math.pi)  # it does cross ±180°
    # full rotation integrated from the noise-free gyro reproduces the truth attitude
    err = (truth_rotations(truth).inv() * integrate_gyro(rec, truth)).magnitude()
    assert err.max() < 1e-6


# --------------------------------------------------------------------- maytag and random yaw vs gyro

MOTION_CASES = [
    dict(motion="maytag", maytag_positions=2, maytag_dwell_s=20.0),
    dict(motion="maytag", maytag_positions=4, maytag_dwell_s=20.0, latitude_deg=-35.0),
    dict(motion="random-yaw", bandwidth=0.0),
    dict(motion="random-yaw", bandwidth=5.0, latitude_deg=-60.0),
    dict(motion="random-yaw", bandwidth=10.0, tilt_deg=3.0, tilt_bandwidth_hz=0.2),
    dict(motion="carousel", yaw_rate_deg_s=20.0, roll_deg=5.0, pitch_deg=-8.0, tilt_drift_deg_h=30.0),
    dict(motion="sway"),
    dict(motion="sway", sway_amplitude_deg=(10.0, 4.0, 3.0), sway_period_s=(6.0, 7.0, 15.0), lever_arm_m=(1.0, -2.0, -8.0), tilt_deg=1.0),
]


@pytest.mark.parametrize("kw", MOTION_CASES, ids=lambda kw: "-".join(f"{v}" for v in kw.values()))
def test_truth_attitude_consistent_with_gyro(kw):
    spec = noise_free(duration_s=200.0, heading_deg=-175.0, **kw)
    rec, truth = generate(spec, 11)
    R_true = truth_rotations(truth)
    err = (R_true.inv() * integrate_gyro(rec, truth)).magnitude()
    assert err.max() < 1e-6, err.max()
    # the check resolves the Earth rate: leaving it out is off by ~Ω·T ≈ 0.015 rad
    err_no_earth = (R_true.inv() * integrate_gyro(rec, truth, earth=False)).magnitude()
    assert err_no_earth[-1] > 1e-3


def test_maytag_positions():
    # dwell 30 s, peak turn rate 30 °/s: a turn of Δ takes π·Δ/(2·rate) s (1 − cos profile)
    for positions, step, expect in ((2, 180.0, [0, 180, 0, 180, 0]), (4, 90.0, [0, 90, 180, 270, 0])):
        spec = noise_free(motion="maytag", maytag_positions=positions, maytag_dwell_s=30.0, heading_deg=10.0, duration_s=200.0)
        _, truth = generate(spec, 0)
        rel = np.degrees(np.angle(np.exp(1j * (truth.yaw - 10.0 * DEG)))) % 360.0
        still = np.r_[True, np.abs(np.diff(truth.yaw)) < 1e-12]
        # positions of the successive dwells (runs of still samples longer than 1 s)
        edges = np.flatnonzero(np.diff(np.r_[0, still.astype(int), 0]))
        runs = [(a, b) for a, b in zip(edges[::2], edges[1::2]) if b - a > spec.rate_hz]
        seq = [rel[(a + b) // 2] for a, b in runs]
        assert len(seq) >= 5
        np.testing.assert_allclose(np.array(seq[:5]) % 360.0, np.array(expect) % 360.0, atol=1e-6)
        t_turn = math.pi * step / (2.0 * 30.0)
        assert (runs[1][0] - runs[0][1]) / spec.rate_hz == pytest.approx(t_turn, abs=2.0 / spec.rate_hz)
        # the peak turn rate is the commanded 30 °/s
        rate = np.degrees(np.abs(np.diff(np.unwrap(truth.yaw)))) * spec.rate_hz
        assert rate.max() == pytest.approx(30.0, rel=1e-3)


def test_random_yaw_rate_grows_with_bandwidth():
    rms = {}
    for B in (0.0, 5.0, 10.0):
        spec = noise_free(motion="random-yaw", bandwidth=B, duration_s=600.0, rate_hz=10.0, heading_deg=0.0)
        _, truth = generate(spec, 5)
        rate = np.diff(np.unwrap(truth.yaw)) * spec.rate_hz
        rms[B] = np.degrees(np.sqrt(np.mean(rate**2)))
        # nominal RMS 0.02 + 2·B °/s (motion.py); 24 random-phase components make it random: ±40 %
        assert rms[B] == pytest.approx(0.02 + 2.0 * B, rel=0.4)
    assert rms[0.0] < rms[5.0] < rms[10.0]
    # bandwidth 0: nearly stationary (a few degrees at most over 10 min)
    _, truth = generate(noise_free(motion="random-yaw", bandwidth=0.0, duration_s=600.0, rate_hz=10.0, heading_deg=0.0), 5)
    assert rms[0.0] < 0.05 and np.max(np.abs(truth.yaw)) < 10 * DEG


# ------------------------------------------------------------------------------------------- profile


def test_user_attitude_profile_is_followed(tmp_path):
    tk = np.arange(0.0, 20.01, 0.5)
    roll = 2.0 * np.sin(0.3 * tk)
    pitch = 1.5 * np.cos(0.2 * tk) - 1.5
    yaw_unwrapped = 170.0 + 4.0 * tk + 3.0 * np.sin(0.5 * tk)  # crosses 180°
    yaw = (yaw_unwrapped + 180.0) % 360.0 - 180.0  # written wrapped, as a logger would
    path = tmp_path / "profile.csv"
    with open(path, "w") as f:
        f.write("time,roll,pitch,yaw\n")
        for row in zip(tk, roll, pitch, yaw):
            f.write(",".join(f"{v:.12g}" for v in row) + "\n")
    spec = noise_free(motion="profile", profile=str(path), duration_s=20.0, heading_deg=170.0, rate_hz=100.0)
    rec, truth = generate(spec, 0)
    k = np.searchsorted(truth.time, tk - 1e-9)
    # an interpolating spline passes through the knots; CSV values carry 12 significant digits
    np.testing.assert_allclose(np.degrees(truth.roll[k]), roll, atol=1e-8)
    np.testing.assert_allclose(np.degrees(truth.pitch[k]), pitch, atol=1e-8)
    dyaw = np.angle(np.exp(1j * (truth.yaw[k] - yaw * DEG)))
    assert np.max(np.abs(dyaw)) < 1e-9
    # between knots it stays close to the smooth curve (cubic spline error ~ h⁴·f⁗: ≪ 0.01°)
    ti = truth.time
    assert np.max(np.abs(np.degrees(truth.roll) - 2.0 * np.sin(0.3 * ti))) < 0.01
    # and the gyro agrees with the truth attitude
    err = (truth_rotations(truth).inv() * integrate_gyro(rec, truth)).magnitude()
    assert err.max() < 1e-6


# ------------------------------------------------------------------------------ sway and lever arm


def _sine_fit(t, y, period):
    """(a, b, max residual) of y ≈ a·sin(wt) + b·cos(wt) + c, least squares."""
    w = 2 * math.pi / period
    A = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    return coef[0], coef[1], coef[2], np.abs(A @ coef - y).max()


def test_sway_angles_are_sines_of_the_declared_amplitudes_and_periods():
    amp, per = (5.0, 2.0, 1.0), (10.0, 8.0, 12.0)
    spec = noise_free(motion="sway", heading_deg=40.0, roll_deg=1.0, duration_s=120.0, rate_hz=50.0)
    _, truth = generate(spec, 3)
    assert truth.yaw[0] == pytest.approx(40.0 * DEG, abs=1e-9)  # the initial heading is the declared one
    for ang, a, T, mean in ((truth.roll, amp[0], per[0], 1.0), (truth.pitch, amp[1], per[1], 0.0), (np.unwrap(truth.yaw), amp[2], per[2], None)):
        sa, sb, c, resid = _sine_fit(truth.time, ang, T)
        assert resid < 1e-9
        assert math.hypot(sa, sb) == pytest.approx(a * DEG, rel=1e-9)
        if mean is not None:
            assert c == pytest.approx(mean * DEG, abs=1e-12)
    # the phases are random per run, the amplitudes are not
    _, other = generate(spec, 4)
    assert np.abs(other.roll - truth.roll).max() > 1e-3


def test_sway_keys_only_with_sway_and_absent_from_other_content_keys():
    from northbench.scenarios import SpecError

    with pytest.raises(SpecError, match="sway_period_s: applies to motion 'sway' only"):
        ScenarioSpec.from_mapping({"motion": "static", "sway_period_s": [5, 5, 5]})
    with pytest.raises(SpecError, match="lever_arm_m: expected the IMU's position"):
        ScenarioSpec.from_mapping({"motion": "carousel", "lever_arm_m": [0, 0]})
    d = ScenarioSpec(motion="carousel").to_dict()
    assert not {"sway_amplitude_deg", "sway_period_s", "lever_arm_m"} & set(d)
    assert ScenarioSpec.from_mapping({"motion": "sway", "lever_arm_m": [0, 1, -2]}).to_dict()["lever_arm_m"] == [0.0, 1.0, -2.0]


def test_lever_arm_specific_force_matches_the_closed_form_of_a_pure_roll():
    """IMU h above the roll axis of a pure roll φ(t) = A·sin(wt + φ0): in body axes the accelerometers
    feel ω̇×r + ω×(ω×r) = (0, h·φ̈, h·φ̇²) with r = (0, 0, −h), plus the Coriolis 2·Ω_b×(ω×r) and the
    centripetal Ω_b×(Ω_b×r) of the Earth's rate; a record row is the trapezoid mean of its two ends."""
    h, A, T, lat = 5.0, 5.0, 10.0, 40.0
    kw = dict(motion="sway", sway_amplitude_deg=(A, 0.0, 0.0), sway_period_s=(T, 8.0, 12.0), heading_deg=30.0, latitude_deg=lat, duration_s=60.0, rate_hz=100.0, accel_scale_ppm=0.0, gyro_scale_ppm=0.0, accel_instability_mg=0.0)
    rec, truth = generate(noise_free(lever_arm_m=(0.0, 0.0, -h), **kw), 7)
    rec0, _ = generate(noise_free(lever_arm_m=(0.0, 0.0, 0.0), **kw), 7)
    w = 2 * math.pi / T
    sa, sb, _, resid = _sine_fit(truth.time, truth.roll, T)
    assert resid < 1e-12

    def closed(t):
        phi = sa * np.sin(w * t) + sb * np.cos(w * t)
        dphi = w * (sa * np.cos(w * t) - sb * np.sin(w * t))
        out = np.zeros((t.size, 3))
        r = np.array([0.0, 0.0, -h])
        for k in range(t.size):
            C = c_nb(phi[k], 0.0, 30.0 * DEG)
            Om = C.T @ omega_ie_n(lat)
            wr = np.cross([dphi[k], 0.0, 0.0], r)
            out[k] = [0.0, -h * w * w * phi[k], h * dphi[k] ** 2]
            out[k] += 2 * np.cross(Om, wr) + np.cross(Om, np.cross(Om, r))
        return out

    t = truth.time[::97]
    dt = 1.0 / 100.0
    want = 0.5 * (closed(t - dt) + closed(t))
    got = (rec.accel - rec0.accel)[::97]
    assert np.abs(want).max() > 0.1  # the lever's acceleration is there to be checked
    np.testing.assert_allclose(got, want, rtol=0, atol=2e-6)  # central differences: (w·dt)²/12 ≈ 3e-6 relative
