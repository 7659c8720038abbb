"""Shared preintegration against gtsam and against direct integrals.

References: gtsam.PreintegratedAhrsMeasurements fed the same samples one by one (ΔR, covariance, and
through AHRSFactor the bias Jacobian); scipy Rotations for M = ∫ΔR(τ)ᵀdτ; the closed-form Earth-rate
integral of a level carousel; C_bn built by hand for the levelling direction.
"""

from __future__ import annotations

import math

import gtsam
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from northbench.estimators.preintegration import MAX_BIN_S, MIN_BIN_S, preintegrate
from northbench.scenarios.measurement import check_compensation, exact_earth_rotation, zeroth_order_earth_rotation
from northbench.scenarios import ScenarioSpec, generate
from .scenario_refs import DEG, OMEGA, c_nb, omega_ie_n, prefix_product  # the references shared with the scenario tests


def rot_angle(A, B):
    """Angle (rad) of Aᵀ·B."""
    return float(Rotation.from_matrix(A.T @ B).magnitude())


# anisotropic noise density so that the covariance test sees the rotation of each axis
NOISE = np.array([2e-5, 5e-5, 1e-5])  # rad/√s
BIAS_HAT = np.array([3e-5, -2e-5, 1e-5])  # rad/s


@pytest.fixture(scope="module")
def tilted_random_yaw():
    spec = ScenarioSpec(motion="random-yaw", bandwidth=5.0, tilt_deg=5.0, tilt_bandwidth_hz=0.2, duration_s=130.0, heading_deg=60.0, latitude_deg=-35.0)
    rec, truth = generate(spec, 9)
    return rec, truth


def gtsam_bins(rec, nodes, params, bias_hat):
    """One gtsam PIM per bin, fed samples nodes[k]+1 .. nodes[k+1] one by one."""
    t, w = rec.time, rec.gyro
    out = []
    for k in range(nodes.size - 1):
        pim = gtsam.PreintegratedAhrsMeasurements(params, bias_hat)
        for s in range(nodes[k] + 1, nodes[k + 1] + 1):
            pim.integrateMeasurement(w[s], t[s] - t[s - 1])
        out.append(pim)
    return out


def _params(coriolis=np.zeros(3)):
    p = gtsam.PreintegratedRotationParams()
    p.setGyroscopeCovariance(np.diag(NOISE**2))
    p.setOmegaCoriolis(coriolis)
    return p


@pytest.mark.parametrize("bin_s", [0.01, 1.0, 7.3, 60.0])
def test_matches_gtsam_pim(tilted_random_yaw, bin_s):
    rec, truth = tilted_random_yaw
    bins = preintegrate(rec, bin_s, gyro_noise_density=NOISE, bias_hat=BIAS_HAT)
    nodes = bins.node_index
    if bin_s == 7.3:
        assert np.diff(nodes)[-1] != np.diff(nodes)[0]  # uneven last bin
    p = _params(omega_ie_n(-35.0))
    pims = gtsam_bins(rec, nodes, p, BIAS_HAT)
    assert len(pims) == bins.K
    worst_R, worst_cov = 0.0, 0.0
    for k, pim in enumerate(pims):
        assert pim.deltaTij() == pytest.approx(bins.dt[k], abs=1e-12)
        worst_R = max(worst_R, rot_angle(pim.deltaRij().matrix(), bins.dR[k]))
        C = pim.preintMeasCov()
        worst_cov = max(worst_cov, np.linalg.norm(bins.cov[k] - C) / np.linalg.norm(C))
    # both are products of the same per-sample Exp in double precision: agreement to 1e-9 rad and
    # relative 1e-9 in the covariance (rounding of ≤ 6000 products is ~1e-13)
    assert worst_R <= 1e-9
    assert worst_cov <= 1e-9
    # the bias Jacobian through AHRSFactor: one factor from gtsam's PIM, one from ours (6-argument
    # constructor); with a bias away from b̂ the error depends on J·δb
    dbias = np.array([4e-4, -3e-4, 5e-4])  # ≈ 100 °/h: J·δb up to 0.03 rad on 60 s
    ks = sorted({0, bins.K // 2, bins.K - 1})
    att = truth.attitude()
    for k in ks:
        ours = gtsam.PreintegratedAhrsMeasurements(p, BIAS_HAT, float(bins.dt[k]), gtsam.Rot3(bins.dR[k]), bins.J[k], bins.cov[k])
        values = gtsam.Values()
        values.insert(0, gtsam.Rot3(att[nodes[k]].as_matrix()))
        values.insert(1, gtsam.Rot3(att[nodes[k + 1]].as_matrix()))
        errs = []
        for b in (BIAS_HAT, BIAS_HAT + dbias):
            values.update(2, b) if values.exists(2) else values.insert(2, b)
            e_g = gtsam.AHRSFactor(0, 1, 2, pims[k]).unwhitenedError(values)
            e_o = gtsam.AHRSFactor(0, 1, 2, ours).unwhitenedError(values)
            np.testing.assert_allclose(e_o, e_g, atol=1e-9)
            errs.append(e_g)
        # the bias term is actually exercised
        assert np.linalg.norm(errs[1] - errs[0]) > 0.5 * np.linalg.norm(dbias) * bins.dt[k]


def test_bias_jacobian_by_finite_difference(tilted_random_yaw):
    """ΔR(b̂ + δb) ≈ ΔR(b̂)·Exp(J·δb), independently of gtsam: the residual is O(|δb|²·Δt²)."""
    rec, _ = tilted_random_yaw
    db = np.array([2e-6, -1e-6, 3e-6])
    b0 = preintegrate(rec, 7.3, bias_hat=BIAS_HAT)
    b1 = preintegrate(rec, 7.3, bias_hat=BIAS_HAT + db)
    for k in range(b0.K):
        pred = b0.dR[k] @ Rotation.from_rotvec(b0.J[k] @ db).as_matrix()
        lin = np.linalg.norm(b0.J[k] @ db)
        assert rot_angle(pred, b1.dR[k]) <= 1e-3 * lin + 1e-14


@pytest.mark.parametrize("bin_s", [1.0, 7.3, 60.0])
def test_M_is_the_integral_of_dR_transposed(tilted_random_yaw, bin_s):
    rec, _ = tilted_random_yaw
    bins = preintegrate(rec, bin_s)
    t, w = rec.time, rec.gyro
    # Gauss–Legendre nodes on [0, 1]: ∫_0^dt Exp(−ω u) du exact to ~θ⁸ for θ = |ω|dt ≪ 1
    x, wt = np.polynomial.legendre.leggauss(4)
    x, wt = 0.5 * (x + 1.0), 0.5 * wt
    for k in range(bins.K):
        s = np.arange(bins.node_index[k] + 1, bins.node_index[k + 1] + 1)
        dt = t[s] - t[s - 1]
        steps = Rotation.from_rotvec(w[s] * dt[:, None])
        R_after = prefix_product(steps)  # ΔR at the end of each sample
        R_before = Rotation.concatenate([Rotation.identity(), R_after[:-1]]).as_matrix()
        # ΔR(τ) = R_before·Exp(ω u) inside a sample, so ΔR(τ)ᵀ = Exp(−ω u)·R_beforeᵀ
        inner = sum(wi * Rotation.from_rotvec(-w[s] * (xi * dt)[:, None]).as_matrix() for xi, wi in zip(x, wt))
        M_ref = np.einsum("s,sij,skj->ik", dt, inner, R_before)
        # the code integrates each sample by the trapezoid rule: error ≤ dt·θ²/12 per sample
        theta = np.linalg.norm(w[s], axis=1) * dt
        bound = 1.5 * np.sum(dt * theta**2 / 12.0) + 1e-13 * bins.dt[k]
        assert np.max(np.abs(bins.M[k] - M_ref)) <= bound
        assert bound < 1e-5 * bins.dt[k]
        np.testing.assert_allclose(bins.dR[k], R_after[-1].as_matrix(), atol=1e-12)


def test_earth_rate_compensation_on_fast_carousel():
    lat, rate_deg, psi0 = 40.0, 10.0, 25.0 * DEG
    spec = ScenarioSpec(
        motion="carousel", yaw_rate_deg_s=rate_deg, latitude_deg=lat, heading_deg=25.0, duration_s=130.0,
        gyro_arw_deg_rt_h=0.0, gyro_bias_sigma_deg_h=0.0, accel_vrw_m_s_rt_h=0.0, accel_bias_sigma_mg=0.0,
    )
    rec, truth = generate(spec, 0)
    r = rate_deg * DEG
    w = omega_ie_n(lat)
    Oh, Ov = OMEGA * math.cos(lat * DEG), OMEGA * math.sin(lat * DEG)
    worst_zeroth = []
    for bin_s in (0.1, 1.0, 10.0, 60.0):
        bins = preintegrate(rec, bin_s)
        t_i, t_j = bins.node_time[:-1], bins.node_time[1:]
        R_i = np.array([c_nb(0.0, 0.0, psi0 + r * ti) for ti in t_i])
        # truth: level carousel, R(τ)ᵀω = [Ω_h cos ψ, −Ω_h sin ψ, −Ω sin L], ψ = ψ0 + r·τ, in closed form
        pi, pj = psi0 + r * t_i, psi0 + r * t_j
        true = np.column_stack([Oh * (np.sin(pj) - np.sin(pi)) / r, Oh * (np.cos(pj) - np.cos(pi)) / r, -Ov * (t_j - t_i)])
        exact = exact_earth_rotation(R_i, bins.M, w)
        zeroth = zeroth_order_earth_rotation(R_i, bins.dt, w)
        scale = OMEGA * bins.dt[:, None]
        # exact: M·R_iᵀω with M from the gyro (inertial ΔR) is the nav-frame integral exactly, because
        # Exp(−ω_ie τ)·ω_ie = ω_ie; what remains is the trapezoid rule, θ²/12 ≈ 2.5e-7 per sample
        assert np.max(np.abs(exact - true) / scale) < 1e-6
        err_z = np.max(np.linalg.norm(zeroth - true, axis=1) / OMEGA)  # in seconds of Earth rate
        worst_zeroth.append(err_z)
        # zeroth order: heading frozen at the bin start; for a bin turning θ the horizontal part is off
        # by Ω_h·Δt·|1 − (e^{iθ} − 1)/(iθ)| (≈ Ω_h·Δt·θ/2 for small θ)
        theta = r * bins.dt
        expect = Oh * bins.dt * np.abs(1.0 - (np.exp(1j * theta) - 1.0) / (1j * theta))
        np.testing.assert_allclose(np.linalg.norm(zeroth - true, axis=1), expect, rtol=1e-5, atol=1e-6 * OMEGA * bin_s)
    assert np.all(np.diff(worst_zeroth) > 0)  # grows with bin length
    assert worst_zeroth[-1] > 0.5 * math.cos(lat * DEG) * 60.0  # 60 s bins: the whole horizontal term is wrong
    with pytest.raises(ValueError):
        check_compensation("first")


@pytest.mark.parametrize("bin_s", [1.0, 60.0])
def test_levelling_up_of_static_record(bin_s):
    roll, pitch, yaw, lat = 10.0, -5.0, 100.0, -35.0
    # gyro errors off: up is rotated to the bin start by the gyro's ΔR(τ), so a gyro bias b would tilt
    # it by b·Δt/2 (1.5e-4 rad for 1 °/h over 60 s); this test is about the accelerometer direction
    spec = ScenarioSpec(
        motion="static", roll_deg=roll, pitch_deg=pitch, heading_deg=yaw, latitude_deg=lat, duration_s=240.0,
        accel_bias_sigma_mg=0.0, gyro_bias_sigma_deg_h=0.0, gyro_arw_deg_rt_h=0.0,
    )
    rec, truth = generate(spec, 3)
    vrw = np.asarray(truth.sensor.accel.noise_density)
    bins = preintegrate(rec, bin_s, accel_noise_density=vrw)
    C_bn = c_nb(roll * DEG, pitch * DEG, yaw * DEG).T
    up_nav = C_bn @ np.array([0.0, 0.0, -1.0])  # "up" in body axes
    # up is averaged in the bin-start body frame through the gyro's (inertial) ΔR(τ), so over a bin it
    # sees the vertical turn with the Earth: its mean is C_bn·Exp(ω_ie^n·Δt/2)·(−ẑ) to first order,
    # an offset of Ω_h·Δt/2 (2.8e-5 rad at 1 s, 1.7e-3 rad at 60 s) from C_bn·(−ẑ)
    up_inertial = C_bn @ Rotation.from_rotvec(omega_ie_n(lat) * bin_s / 2.0).as_matrix() @ np.array([0.0, 0.0, -1.0])
    g = np.linalg.norm(rec.accel.mean(axis=0))
    sigma = np.mean(vrw) / (g * np.sqrt(bin_s))  # 1σ per axis of one bin's direction
    K = bins.K
    # mean over K bins within 5 standard errors σ/√K of the inertial mean
    d = bins.up.mean(axis=0) - up_inertial
    assert np.all(np.abs(d) < 5 * sigma / math.sqrt(K)), (d, sigma / math.sqrt(K))
    # each bin within 5σ of C_bn·(−ẑ), allowing the half-bin Earth rotation Ω·Δt/2
    dev = np.abs(bins.up - up_nav)
    assert np.all(dev < 5 * sigma + OMEGA * bin_s / 2.0)
    np.testing.assert_allclose(np.linalg.norm(bins.up, axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("lat", [0.0, -35.0])
@pytest.mark.parametrize("bin_s", [1.0, 60.0])
def test_up_sigma_of_static_record_is_the_noise(lat, bin_s):
    """A static record with white accelerometer noise only: up_sigma ("the larger of VRW/(g√Δt) and
    the scatter of the samples (vibration)") must be the noise-model value. The sample scatter over
    3·(m−1) degrees of freedom has relative SE 1/√(6(m−1)): 4 % for m = 100, 0.5 % for m = 6000."""
    spec = ScenarioSpec(motion="static", roll_deg=10.0, pitch_deg=-5.0, heading_deg=100.0, latitude_deg=lat, duration_s=240.0, accel_bias_sigma_mg=0.0)
    rec, truth = generate(spec, 3)
    vrw = np.asarray(truth.sensor.accel.noise_density)
    bins = preintegrate(rec, bin_s, accel_noise_density=vrw)
    model = np.sqrt(np.mean(vrw**2)) / (bins.specific_force * np.sqrt(bins.dt))  # VRW/(|f̄|·√Δt) per bin
    m = int(round(bin_s * spec.rate_hz))
    se = 1.0 / math.sqrt(6.0 * (m - 1))
    ratio = bins.up_sigma / model
    assert np.all(ratio >= 1.0 - 1e-9)  # never below the noise model
    assert np.all(ratio < 1.0 + 5 * se), ratio.max()  # and no more than sampling allows


@pytest.mark.parametrize("bin_s", [0.0, 0.005, MIN_BIN_S * 0.999, MAX_BIN_S * 1.001, 61.0, -1.0])
def test_bin_length_out_of_range_raises(tilted_random_yaw, bin_s):
    rec, _ = tilted_random_yaw
    with pytest.raises(ValueError, match="bin length"):
        preintegrate(rec, bin_s)


def test_bin_length_limits_accepted(tilted_random_yaw):
    rec, _ = tilted_random_yaw
    assert preintegrate(rec, MIN_BIN_S).K == rec.n - 1
    assert preintegrate(rec, MAX_BIN_S).K == 3  # 60 + 60 + 10 s


@pytest.mark.parametrize("duration,bin_s", [(0.5, 1.0), (30.0, 60.0), (59.5, 60.0)])
def test_record_shorter_than_a_bin_raises(duration, bin_s):
    """A record shorter than one bin cannot be summarised into a bin of that length (the code's own
    message: 'record of … s is shorter than one bin of … s')."""
    spec = ScenarioSpec(duration_s=max(duration, 1.0))
    rec, _ = generate(spec, 0)
    rec = rec.head(duration)
    with pytest.raises(ValueError, match="shorter than one bin"):
        preintegrate(rec, bin_s)


def test_single_sample_record_raises():
    rec, _ = generate(ScenarioSpec(duration_s=1.0), 0)
    with pytest.raises(ValueError):
        preintegrate(rec.head(0.0), 0.01)


@pytest.mark.parametrize("bin_s", [0.1, 1.0, 7.3])
def test_planar_summaries_alone_are_those_of_the_full_preintegration(tilted_random_yaw, bin_s):
    """``rotation=False`` (the planar model's call) computes the planar summaries alone, bit for bit those
    of the full call, and leaves the rotational and levelling terms out (None)."""
    rec, _ = tilted_random_yaw
    kw = {"gyro_noise_density": np.full(3, 1e-5), "yaw_rate_offset": 3e-5, "planar": True}
    full = preintegrate(rec, bin_s, **kw)
    alone = preintegrate(rec, bin_s, rotation=False, **kw)
    for f in ("node_time", "node_index", "dt", "t_mid", "dpsi", "Z", "C", "S", "bias_hat"):
        assert np.array_equal(getattr(alone, f), getattr(full, f)), f
    assert all(getattr(alone, f) is None for f in ("dR", "J", "cov", "M", "up", "dfdb", "up_sigma", "specific_force"))
    with pytest.raises(ValueError, match="planar=True"):
        preintegrate(rec, bin_s, rotation=False)
