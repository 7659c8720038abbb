"""``estimators.levenberg.optimize`` is gtsam's Levenberg–Marquardt, its loop in Python.

Held to gtsam's own ``LevenbergMarquardtOptimizer`` on the same graphs, with the same params: the spatial
graph (stock AHRSFactors, the Python levelling factor, bias priors) from the rigid start and from a
start far from the minimum, where steps are rejected and λ rises. The same λ path gives the same iterates,
so the two agree to rounding, not to a convergence tolerance. With a smaller first λ (the heading, a
common rotation of every node, is damped by λ·diag H until λ falls below ~1e-10) the minimum is the
same to a small fraction of the heading's σ, in fewer iterations.
"""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from northbench.estimators import levenberg
from northbench.estimators.heading_search import CoarseSearch, global_start, lm_params, spatial_noise
from northbench.estimators.marginals import marginal_covariances
from northbench.estimators.preintegration import preintegrate
from northbench.estimators.rigid import RigidProblem
from northbench.estimators.spatial_graph import A, B, R, SpatialFactors
from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios.earth import heading_from_matrix
from northbench.scenarios.geometry import so3_exp, wrap_angle


def _gtsam_default_lambda(max_iterations: int) -> gtsam.LevenbergMarquardtParams:
    p = lm_params(max_iterations)
    p.setlambdaInitial(gtsam.LevenbergMarquardtParams().getlambdaInitial())
    return p


@pytest.fixture(scope="module")
def graph():
    spec = ScenarioSpec(motion="random-yaw", bandwidth=5, latitude_deg=40, duration_s=120, rate_hz=100, grade="tactical", gyro_axes="xyz", gyro_sigma_deg_h=3.0, heading_deg=25.0)
    rec, truth = generate(spec, 2)
    N, vrw = spatial_noise(truth.sensor)
    bins = preintegrate(rec, 1.0, gyro_noise_density=N, accel_noise_density=vrw)
    F = SpatialFactors(bins, truth.latitude, truth.sensor, "exact")
    k = bins.K
    C0, b, a, _ = global_start(CoarseSearch(rec, truth.latitude, truth.sensor), RigidProblem(F, k), bins.node_time[k])
    return F, F.graph(k), k, C0, b, a


def _max_rotation_difference(x: gtsam.Values, y: gtsam.Values, k: int) -> float:
    return max(float(np.abs(gtsam.Rot3.Logmap(x.atRot3(R(i)).between(y.atRot3(R(i))))).max()) for i in range(k + 1))


def _arming(F, k, armed: bool):
    """``optimize``'s prepare hook as lm passes it (each Values evaluated once for all factor blocks), or none."""
    return (lambda v: F.arm(v, k)) if armed else None


def _both(g, v0, params, prepare=None):
    opt = gtsam.LevenbergMarquardtOptimizer(g, v0, params)
    ref = opt.optimize()
    x, iterations = levenberg.optimize(g, v0, params, prepare)
    return x, iterations, ref, opt.iterations()


@pytest.mark.parametrize("armed", [False, True])
def test_equals_gtsams_optimiser_from_the_rigid_start(graph, armed):
    F, g, k, C0, b, a = graph
    v0 = F.initial_values(C0, b, k, accel_bias=a)
    x, it, ref, it_ref = _both(g, v0, _gtsam_default_lambda(100), _arming(F, k, armed))
    assert it == it_ref > 1
    assert _max_rotation_difference(x, ref, k) < 1e-12
    assert np.abs(x.atVector(B) - ref.atVector(B)).max() < 1e-15  # rad/s; the bias is ~1e-6
    assert np.abs(x.atVector(A) - ref.atVector(A)).max() < 1e-12  # m/s²
    assert g.error(x) == pytest.approx(g.error(ref), rel=1e-12)


@pytest.mark.parametrize("armed", [False, True])
def test_equals_gtsams_optimiser_where_steps_are_rejected(graph, armed):
    """Started 2.4 rad from the rigid minimum with a gyro bias 1e-4 rad/s off, gtsam rejects steps and
    raises λ on the way (its last λ is above λ₀·10⁻ⁱᵗᵉʳᵃᵗⁱᵒⁿˢ): the same path, the same stop."""
    F, g, k, C0, b, a = graph
    v0 = F.initial_values(so3_exp(np.array([1.0, -0.8, 2.0])) @ C0, b + 1e-4, k, accel_bias=a)
    params = _gtsam_default_lambda(30)
    opt = gtsam.LevenbergMarquardtOptimizer(g, v0, params)
    ref = opt.optimize()
    assert opt.lambda_() > 2.0 * params.getlambdaInitial() * 10.0 ** -opt.iterations()  # a step was rejected
    x, it = levenberg.optimize(g, v0, params, _arming(F, k, armed))
    assert it == opt.iterations()
    assert g.error(x) == pytest.approx(g.error(ref), rel=1e-10)
    assert _max_rotation_difference(x, ref, k) < 1e-9
    assert g.error(x) < 1e-6 * g.error(v0)


def test_a_small_first_lambda_reaches_the_same_minimum_in_fewer_iterations(graph):
    F, g, k, C0, b, a = graph
    v0 = F.initial_values(C0, b, k, accel_bias=a)
    small = lm_params(100)
    small.setlambdaInitial(1e-10)
    x, it = levenberg.optimize(g, v0, small)
    ref, it_ref = levenberg.optimize(g, v0, _gtsam_default_lambda(100))
    assert it < it_ref
    sigma = np.sqrt(marginal_covariances(g, ref, [R(0)])[R(0)][2, 2])  # ~ the heading σ, rad
    h = heading_from_matrix(F.nav_attitude(0, x.atRot3(R(0))))
    h_ref = heading_from_matrix(F.nav_attitude(0, ref.atRot3(R(0))))
    assert abs(wrap_angle(h - h_ref)) < 1e-4 * sigma
    assert g.error(x) == pytest.approx(g.error(ref), rel=1e-9)


def test_gauss_newton_first_reaches_the_same_minimum_in_fewer_iterations(graph):
    """From the rigid start, undamped steps (``gauss_newton_first``) reach the minimum that gtsam's
    optimiser reaches with its default first λ, in fewer iterations than a first λ of 1e-10 takes
    (whose damping still weighs on the heading, the direction of least curvature against diag H)."""
    F, g, k, C0, b, a = graph
    v0 = F.initial_values(C0, b, k, accel_bias=a)
    damped = lm_params(100)
    damped.setlambdaInitial(1e-10)
    x, it = levenberg.optimize(g, v0, damped, gauss_newton_first=True)
    _, it_damped = levenberg.optimize(g, v0, damped)
    ref = gtsam.LevenbergMarquardtOptimizer(g, v0, _gtsam_default_lambda(100)).optimize()
    assert it < it_damped
    sigma = np.sqrt(marginal_covariances(g, ref, [R(0)])[R(0)][2, 2])
    h = heading_from_matrix(F.nav_attitude(0, x.atRot3(R(0))))
    h_ref = heading_from_matrix(F.nav_attitude(0, ref.atRot3(R(0))))
    assert abs(wrap_angle(h - h_ref)) < 1e-4 * sigma
    assert g.error(x) == pytest.approx(g.error(ref), rel=1e-9)


def test_the_kept_linearisation_gives_the_solutions_covariances(graph):
    """``keep_linear``: the last linearisation is at the solution or one converged step before it, so
    the marginal covariances from it are those of the solution to 1e-6 of themselves (a converged step
    is a small fraction of 1σ; at the rigid start, a whole step away, they differ by ~5e-6)."""
    F, g, k, C0, b, a = graph
    v0 = F.initial_values(C0, b, k, accel_bias=a)
    params = lm_params(100)
    params.setlambdaInitial(1e-10)
    x, _, linear = levenberg.optimize(g, v0, params, gauss_newton_first=True, keep_linear=True)
    keys = [R(0), R(k), B]
    kept = marginal_covariances(g, x, keys, linear=linear)
    fresh = marginal_covariances(g, x, keys)
    for key in keys:
        assert np.abs(kept[key] - fresh[key]).max() <= 1e-6 * np.abs(fresh[key]).max()


def test_gauss_newton_first_falls_back_to_damping_far_from_the_minimum(graph):
    """2.4 rad from the rigid minimum a Gauss–Newton step raises the cost; the damped schedule then takes
    over and reaches the minimum gtsam's optimiser reaches from there."""
    F, g, k, C0, b, a = graph
    v0 = F.initial_values(so3_exp(np.array([1.0, -0.8, 2.0])) @ C0, b + 1e-4, k, accel_bias=a)
    params = _gtsam_default_lambda(30)
    ref = gtsam.LevenbergMarquardtOptimizer(g, v0, params).optimize()
    x, _ = levenberg.optimize(g, v0, params, gauss_newton_first=True)
    assert g.error(x) == pytest.approx(g.error(ref), rel=1e-9)
    assert _max_rotation_difference(x, ref, k) < 1e-6


@pytest.fixture(scope="module", params=["constant", "gauss-markov"])
def blocks(request):
    """A 60-s record preintegrated at 1-s bins: a constant gyro bias (one bias key) or a Gauss–Markov one
    (a bias key per node and a turn-on state)."""
    extra = {} if request.param == "constant" else {"gyro_instability_deg_h": 0.3, "gyro_correlation_time_s": 300.0}
    spec = ScenarioSpec.from_mapping(dict(motion="random-yaw", grade="tactical", duration_s=60.0, **extra), where="t")
    rec, truth = generate(spec, 3)
    s = truth.sensor.prior()
    bins = preintegrate(rec, 1.0, gyro_noise_density=s.gyro.noise_density, accel_noise_density=s.accel.noise_density)
    return bins, truth.latitude, s


@pytest.mark.parametrize("compensation", ["exact", "zeroth"])
def test_an_armed_pass_is_every_block_evaluated_alone(blocks, compensation):
    """``SpatialFactors.arm``: the Python factors' blocks slice one evaluation of all bins. Their errors and
    Jacobians must be those each block computes alone (the same formulas on the same numbers; only the
    array layout differs, so to rounding), and only the very Values armed may be served from it."""
    bins, lat, s = blocks
    F = SpatialFactors(bins, lat, s, compensation)
    k = bins.K
    g = F.graph(k)
    rng = np.random.default_rng(7)
    v = F.initial_values(F.level_attitude(0.7), np.array([2e-6, -1e-6, 3e-6]), k, accel_bias=np.array([1e-3, -2e-3, 5e-4]))
    for i in range(k + 1):  # off the chain, so that every gyro factor has an error of its own
        v.update(R(i), gtsam.Rot3(v.atRot3(R(i)).matrix() @ so3_exp(rng.normal(scale=1e-3, size=(1, 3)))[0]))
    A_ref, b_ref = g.linearize(v).jacobian()
    e_ref = g.error(v)
    F.arm(v, k)
    assert F.levelling.batch is not None and F.levelling.batch.covers(v, k)
    A_arm, b_arm = g.linearize(v).jacobian()
    np.testing.assert_allclose(A_arm, A_ref, rtol=1e-12, atol=1e-12 * np.abs(A_ref).max())
    np.testing.assert_allclose(b_arm, b_ref, rtol=1e-12, atol=1e-12 * np.abs(b_ref).max())
    assert g.error(v) == pytest.approx(e_ref, rel=1e-12)
    other = gtsam.Values(v)  # equal numbers, another object: evaluated block by block
    assert not F.levelling.batch.covers(other, k)
    other.update(A, np.array([5e-3, 0.0, 0.0]))
    assert g.error(other) != pytest.approx(e_ref, rel=1e-6)
