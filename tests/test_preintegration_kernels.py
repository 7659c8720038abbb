"""The two preintegration kernels: the compiled pass (the default) against the numpy path, gtsam and
finite differences.

What each comparison can hold it to: ΔR, the covariance and the levelling direction are the same
sums in another order (rounding: 1e-12); the bias Jacobian and M (one sum, ∫ΔR) are exact per sample
here and second-order in the numpy path (their gap is O(θ³) per sample, 1e-9 of J), so a quadrature of
∫ΔR decides for M; the levelling sensitivity dfdb is a
quadrature per sample here and per chunk of ≈ √m samples there, so the finite difference of the mean
specific force decides between them.
"""

from __future__ import annotations

import importlib.util
from functools import partial
from pathlib import Path

import gtsam
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from northbench.compare import fingerprint
from northbench.estimators.preintegration import preintegrate
from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios.record import ImuRecord

from .scenario_refs import prefix_product
from .test_preintegration import BIAS_HAT, NOISE, _params, gtsam_bins, rot_angle

VRW = np.array([1e-3, 2e-3, 1.5e-3])  # m/s/√s
preintegrate_compiled = partial(preintegrate, kernel="compiled")
preintegrate_numpy = partial(preintegrate, kernel="numpy")


@pytest.fixture(scope="module")
def tilted_random_yaw():
    spec = ScenarioSpec(motion="random-yaw", bandwidth=5.0, tilt_deg=5.0, tilt_bandwidth_hz=0.2, duration_s=130.0, heading_deg=60.0, latitude_deg=-35.0)
    return generate(spec, 9)


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("bin_s", [0.01, 0.1, 1.0, 7.3, 60.0])
@pytest.mark.parametrize("noise", [NOISE, np.full(3, 3e-5)], ids=["anisotropic", "isotropic"])
def test_the_same_sums_as_the_numpy_path(tilted_random_yaw, bin_s, noise):
    rec, _ = tilted_random_yaw
    kw = dict(gyro_noise_density=noise, accel_noise_density=VRW, bias_hat=BIAS_HAT)
    a, b = preintegrate_numpy(rec, bin_s, **kw), preintegrate_compiled(rec, bin_s, **kw)
    for name in ("node_time", "node_index", "dt", "t_mid"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name))
    # the same products and sums, associated differently: rounding of ≤ 6,000 terms
    for name in ("dR", "cov", "up", "up_sigma", "specific_force"):
        assert _rel(getattr(b, name), getattr(a, name)) <= 1e-12, name
    # J and M: exact J_r here, its second-order expansion there (gap O(θ³) per sample)
    assert _rel(b.J, a.J) <= 1e-8 and _rel(b.M, a.M) <= 1e-8
    assert b.gyro_axes == a.gyro_axes and np.array_equal(b.bias_hat, a.bias_hat)


@pytest.mark.parametrize("bin_s", [0.01, 1.0, 7.3, 60.0])
def test_matches_gtsam_pim(tilted_random_yaw, bin_s):
    """ΔR and the covariance against gtsam's PIM fed sample by sample; the bias Jacobian through
    AHRSFactor's error at a bias away from b̂ (where J·δb matters), tighter than the numpy path's."""
    rec, truth = tilted_random_yaw
    bins = preintegrate_compiled(rec, bin_s, gyro_noise_density=NOISE, bias_hat=BIAS_HAT, levelling=False)
    nodes = bins.node_index
    p = _params()
    pims = gtsam_bins(rec, nodes, p, BIAS_HAT)
    worst_R = max(rot_angle(pim.deltaRij().matrix(), bins.dR[k]) for k, pim in enumerate(pims))
    worst_cov = max(np.linalg.norm(bins.cov[k] - pim.preintMeasCov()) / np.linalg.norm(pim.preintMeasCov()) for k, pim in enumerate(pims))
    assert worst_R <= 1e-9 and worst_cov <= 1e-9
    dbias = np.array([4e-4, -3e-4, 5e-4])
    att = truth.attitude()
    for k in sorted({0, bins.K // 2, bins.K - 1}):
        ours = gtsam.PreintegratedAhrsMeasurements(p, BIAS_HAT, float(bins.dt[k]), gtsam.Rot3(bins.dR[k]), bins.J[k], bins.cov[k])
        values = gtsam.Values()
        values.insert(0, gtsam.Rot3(att[nodes[k]].as_matrix()))
        values.insert(1, gtsam.Rot3(att[nodes[k + 1]].as_matrix()))
        values.insert(2, BIAS_HAT + dbias)
        e_g = gtsam.AHRSFactor(0, 1, 2, pims[k]).unwhitenedError(values)
        e_o = gtsam.AHRSFactor(0, 1, 2, ours).unwhitenedError(values)
        np.testing.assert_allclose(e_o, e_g, atol=1e-12)


def _assert_exact_earth_rate_matrix(rec, bins, ks=(0, 1, -1)):
    """M = ∫ΔR(τ)ᵀ dτ of bins ks against Gauss–Legendre quadrature (5 nodes, exact to ~θ¹⁰) of
    ΔR_{j−1}·Exp(s·θ_j) over each sample, ω constant over the sample; the trapezoid rule over the samples,
    which M used to be, is ~θ²/12 off and must fail the same bound."""
    x, w = np.polynomial.legendre.leggauss(5)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    axes = np.asarray(rec.gyro_axes)
    for k in ks:
        k = k % bins.K
        i0, i1 = int(bins.node_index[k]), int(bins.node_index[k + 1])
        dt = np.diff(rec.time[i0 : i1 + 1])
        th = np.where(axes, rec.gyro[i0 + 1 : i1 + 1] - bins.bias_hat, 0.0) * dt[:, None]
        rots = Rotation.from_rotvec(th)
        steps = rots.as_matrix()
        prev = np.concatenate([np.eye(3)[None], prefix_product(rots).as_matrix()[:-1]])  # ΔR_{j−1}
        inner = sum(wg * Rotation.from_rotvec(xg * th).as_matrix() for xg, wg in zip(x, w))
        ref = np.einsum("jab,jbc,j->ac", prev, inner, dt)
        trapezoid = np.einsum("jab,j->ab", prev + prev @ steps, 0.5 * dt)
        assert _rel(bins.M[k].T, ref) <= 1e-12, k
        assert _rel(trapezoid, ref) > 1e-10, k


def test_the_earth_rate_matrix_is_the_exact_integral(tilted_random_yaw):
    rec, _ = tilted_random_yaw
    _assert_exact_earth_rate_matrix(rec, preintegrate_compiled(rec, 1.0, bias_hat=BIAS_HAT, levelling=False))
    _assert_exact_earth_rate_matrix(rec, preintegrate_compiled(rec, 10.0, bias_hat=BIAS_HAT, levelling=False))


def test_bias_jacobian_by_finite_difference(tilted_random_yaw):
    rec, _ = tilted_random_yaw
    db = np.array([2e-6, -1e-6, 3e-6])
    b0 = preintegrate_compiled(rec, 7.3, bias_hat=BIAS_HAT, levelling=False)
    b1 = preintegrate_compiled(rec, 7.3, bias_hat=BIAS_HAT + db, levelling=False)
    for k in range(b0.K):
        pred = b0.dR[k] @ Rotation.from_rotvec(b0.J[k] @ db).as_matrix()
        lin = np.linalg.norm(b0.J[k] @ db)
        assert rot_angle(pred, b1.dR[k]) <= 1e-3 * lin + 1e-14


@pytest.mark.parametrize("bin_s", [1.0, 10.0])
def test_levelling_sensitivity_by_finite_difference(tilted_random_yaw, bin_s):
    """dfdb = ∂(mean specific force in the bin-start frame)/∂b: the central difference of the pass's own
    mean force decides. The per-sample quadrature is within 1e-4 of it; the numpy path's per-chunk one
    is further (its ~1e-3 is the chunk quadrature of the noisy f, not a bias of the model)."""
    rec, _ = tilted_random_yaw
    h = 1e-6

    def mean_force(fn, b):
        bins = fn(rec, bin_s, bias_hat=b)
        return bins.up * bins.specific_force[:, None]

    for fn, tol in ((preintegrate_compiled, 1e-4), (preintegrate_numpy, 3e-3)):
        fd = np.stack([(mean_force(fn, BIAS_HAT + h * e) - mean_force(fn, BIAS_HAT - h * e)) / (2 * h) for e in np.eye(3)], axis=-1)
        assert _rel(fn(rec, bin_s, bias_hat=BIAS_HAT).dfdb, fd) <= tol, fn.keywords["kernel"]


def test_missing_axes_and_an_uneven_clock(tilted_random_yaw):
    """A gyro axis and an accelerometer axis absent (NaN columns), a jittered clock with a repeated
    time stamp: the two paths still agree, and no NaN reaches a summary."""
    rec, _ = tilted_random_yaw
    rng = np.random.default_rng(3)
    t = rec.time + rng.uniform(-2e-4, 2e-4, rec.time.size)
    t[0] = rec.time[0]
    t[501] = t[500]  # a repeated stamp: a sample of zero length
    gyro, accel = rec.gyro.copy(), rec.accel.copy()
    gyro[:, 1] = np.nan
    accel[:, 2] = np.nan
    odd = ImuRecord(time=t, gyro=gyro, accel=accel, gyro_axes=(True, False, True), accel_axes=(True, True, False))
    kw = dict(gyro_noise_density=NOISE, accel_noise_density=VRW, bias_hat=BIAS_HAT)
    a, b = preintegrate_numpy(odd, 1.0, **kw), preintegrate_compiled(odd, 1.0, **kw)
    for name in ("dR", "M", "cov", "up", "up_sigma", "specific_force", "J"):
        assert np.isfinite(getattr(b, name)).all(), name
        assert _rel(getattr(b, name), getattr(a, name)) <= (1e-8 if name in ("J", "M") else 1e-12), name


def test_the_estimators_use_the_compiled_pass(tilted_random_yaw):
    rec, _ = tilted_random_yaw
    kw = dict(gyro_noise_density=NOISE, accel_noise_density=VRW, bias_hat=BIAS_HAT)
    a, b = preintegrate(rec, 1.0, **kw), preintegrate_compiled(rec, 1.0, **kw)
    for name in ("dR", "J", "cov", "M", "dfdb", "up"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    with pytest.raises(ValueError, match="kernel 'fortran' is not one of compiled, numpy"):
        preintegrate(rec, 1.0, kernel="fortran")


def test_the_kernel_is_fingerprinted_by_its_source():
    """A compiled module has no Python source: its code fingerprint is the hash of its .pyx, so a row
    made through it re-keys when the kernel's code changes (and not when a comment does)."""
    parsed = fingerprint._parsed("estimators._preintegral_sums")
    assert parsed is not None and parsed[1] == ()
    origin = Path(importlib.util.find_spec("northbench.estimators._preintegral_sums").origin)
    src = origin.with_name("_preintegral_sums.pyx").read_bytes()
    assert parsed[0] == fingerprint.pyx_digest(src)
    assert fingerprint.pyx_digest(src + b"\n# a comment\n") == parsed[0]
    assert fingerprint.pyx_digest(src.replace(b"0.25 * (Rp[a]", b"0.5 * (Rp[a]")) != parsed[0]
    assert "estimators._preintegral_sums" in fingerprint.closure(("estimators.preintegration",))


def test_fast_rotation_takes_the_closed_form_and_stays_exact(tilted_random_yaw):
    """Rates of several rad/s (θ up to ~0.3 rad a sample, past the series' 0.1 rad): ΔR and the
    covariance still equal the numpy path's and gtsam's, and the bias Jacobian gtsam's through
    AHRSFactor (the numpy path's second-order J_r is off by O(θ³) there, the compiled pass is not)."""
    rec, truth = tilted_random_yaw
    fast = ImuRecord(time=rec.time, gyro=rec.gyro * 60.0, accel=rec.accel)
    assert float(np.max(np.linalg.norm(fast.gyro, axis=1)) * np.max(np.diff(fast.time))) > 0.1
    kw = dict(gyro_noise_density=NOISE, bias_hat=BIAS_HAT, levelling=False)
    a, b = preintegrate_numpy(fast, 1.0, **kw), preintegrate_compiled(fast, 1.0, **kw)
    for name in ("dR", "cov"):
        assert _rel(getattr(b, name), getattr(a, name)) <= 1e-12, name
    _assert_exact_earth_rate_matrix(fast, b)
    p = _params()
    pims = gtsam_bins(fast, b.node_index, p, BIAS_HAT)
    assert max(rot_angle(pim.deltaRij().matrix(), b.dR[k]) for k, pim in enumerate(pims)) <= 1e-9
    values = gtsam.Values()
    values.insert(0, gtsam.Rot3())
    values.insert(1, gtsam.Rot3.Expmap(np.array([0.3, -0.2, 0.1])))
    values.insert(2, BIAS_HAT + np.array([4e-3, -3e-3, 5e-3]))
    for k in (0, b.K // 2, b.K - 1):
        ours = gtsam.PreintegratedAhrsMeasurements(p, BIAS_HAT, float(b.dt[k]), gtsam.Rot3(b.dR[k]), b.J[k], b.cov[k])
        e_g = gtsam.AHRSFactor(0, 1, 2, pims[k]).unwhitenedError(values)
        e_o = gtsam.AHRSFactor(0, 1, 2, ours).unwhitenedError(values)
        np.testing.assert_allclose(e_o, e_g, atol=1e-11)
