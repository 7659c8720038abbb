"""The global start of the smoothers (estimators.rigid, estimators.heading_search.CoarseSearch, shared by lm and isam2).

At low noise a full-graph Levenberg–Marquardt cannot find heading from an arbitrary start: the gyro factors'
Hessian (~1e11) dwarfs heading's (~1) and gtsam's default λ·I damping (λ ≤ 1e5) cannot shorten a step, so
it returns its start. The rigid reduction (gyro integration taken as exact: C_nb(t0) and the biases free)
is searched globally instead and the full graph is started at its minimum. These tests pin what that
reduction must be: the same cost as the gtsam graph, derivatives equal to finite differences, a global
heading within a few bound σ of the truth, and a start from which the full MAP is a few iterations away.
"""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from northbench.estimators.heading_search import (
    CoarseSearch,
    global_start,
    lm_params,
    spatial_noise,
)
from northbench.estimators.preintegration import preintegrate
from northbench.estimators.rigid import RigidProblem, _gauss_newton_steps
from northbench.estimators.spatial_graph import A, B, R, SpatialFactors
from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios.crlb import heading_bound
from northbench.scenarios.earth import heading_from_matrix
from northbench.scenarios.geometry import node_at, so3_exp


@pytest.fixture(scope="module")
def low_noise():
    spec = ScenarioSpec(motion="random-yaw", bandwidth=5, latitude_deg=40, duration_s=120, rate_hz=100, grade="tactical", gyro_axes="xyz", gyro_sigma_deg_h=0.3, heading_deg=0.0)
    rec, truth = generate(spec, 1)
    N, vrw = spatial_noise(truth.sensor)
    bins = preintegrate(rec, 1.0, gyro_noise_density=N, accel_noise_density=vrw)
    return rec, truth, bins


def _wrap(x):
    return np.angle(np.exp(1j * x))


def test_the_rigid_zeroth_chain_equals_the_per_bin_step(low_noise):
    rec, truth, bins = low_noise
    F = SpatialFactors(bins, truth.latitude, truth.sensor, "zeroth")
    rp = RigidProblem(F, bins.K)
    C0, b = F.level_attitude(1.0), np.array([1e-5, -2e-5, 3e-5])
    Rk, ref = C0, []
    for k in range(bins.K):  # F.step is the per-bin zeroth-order step that zeroes the factor
        ref.append(Rk)
        Rk = F.step(k, Rk, b)
    np.testing.assert_allclose(rp.chain_zeroth(C0, b), np.array(ref), atol=1e-12)


def test_batched_chains_equal_each_chain_alone(low_noise):
    """Chains of several starts swept together must each come out bit for bit as they would alone
    (each chain stops at its own convergence)."""
    rec, truth, bins = low_noise
    F = SpatialFactors(bins, truth.latitude, truth.sensor, "zeroth")
    rng = np.random.default_rng(5)
    R0s = np.array([so3_exp(rng.normal(scale=0.3, size=(1, 3)))[0] @ so3_exp(np.array([[0.0, 0.0, psi]]))[0] for psi in (0.0, 2.0, -2.5)])
    biases = rng.normal(scale=1e-5, size=(3, 3))
    batch = F.chains(R0s, biases, bins.K)
    for i in range(3):
        assert np.array_equal(batch[i], F.chains(R0s[i : i + 1], biases[i : i + 1], bins.K)[0])


@pytest.mark.parametrize("compensation", ["exact", "zeroth"])
def test_solve_many_is_each_start_solved_alone(low_noise, compensation):
    """The heading profile solves its grid as one batch: each start must take its own steps, halvings and
    stop, and end where it would alone (the same arithmetic per start, so to rounding)."""
    rec, truth, bins = low_noise
    F = SpatialFactors(bins, truth.latitude, truth.sensor, compensation)
    rp = RigidProblem(F, int(node_at(bins.node_time, 60.0)))
    grid = np.linspace(-np.pi, np.pi, 7, endpoint=False)
    R0s = np.array([F.level_attitude(p) for p in grid])
    zero = np.zeros((grid.size, 3))
    Rb, bb, ab, cb = rp.solve_many(R0s, zero, zero, heading_free=False, iterations=5)
    for i in range(grid.size):
        R1, b1, a1, c1 = rp.solve(R0s[i], heading_free=False, iterations=5)
        np.testing.assert_allclose(Rb[i], R1, rtol=0, atol=1e-12)
        np.testing.assert_allclose(bb[i], b1, rtol=1e-9, atol=1e-15)
        assert cb[i] == pytest.approx(c1, rel=1e-10)


def test_gauss_newton_steps_promise_the_linear_models_decrease():
    """The promised decrease is ½(|r|² − |H·x + r|²) of the step returned, and the step is the least-squares
    one: full-rank stacks (QR), a rank-deficient one and one with fewer rows than columns (SVD)."""
    rng = np.random.default_rng(11)
    H = rng.normal(size=(4, 30, 9)) * np.logspace(-3, 5, 9)  # columns scaled as the rigid problem's are
    H[3, :, 8] = H[3, :, 7]  # rank-deficient
    r = rng.normal(size=(4, 30))
    for Hm, rm in ((H, r), (H[:, :7], r[:, :7])):
        x, gain = _gauss_newton_steps(Hm, rm)
        for i in range(Hm.shape[0]):
            after = Hm[i] @ x[i] + rm[i]
            assert gain[i] == pytest.approx(0.5 * (rm[i] @ rm[i] - after @ after), rel=1e-9)
            ref = np.linalg.lstsq(Hm[i], -rm[i], rcond=None)[0]
            assert 0.5 * np.sum((Hm[i] @ ref + rm[i]) ** 2) == pytest.approx(0.5 * (after @ after), rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("compensation", ["exact", "zeroth"])
def test_a_start_at_its_minimum_stops_without_trying_a_step(low_noise, compensation, monkeypatch):
    """Solved again from its own minimum, a start's step promises less than the tolerance: it stops after
    the one evaluation of its start, instead of halving a step whose cost differs by rounding alone."""
    rec, truth, bins = low_noise
    F = SpatialFactors(bins, truth.latitude, truth.sensor, compensation)
    rp = RigidProblem(F, int(node_at(bins.node_time, 60.0)))
    R0, b, a, c = rp.solve(F.level_attitude(0.4))
    calls = []
    real = RigidProblem.residuals_many
    monkeypatch.setattr(RigidProblem, "residuals_many", lambda self, *x, **k: calls.append(1) or real(self, *x, **k))
    R1, b1, a1, c1 = rp.solve(R0, b, a)
    assert len(calls) == 1 and c1 == c and np.array_equal(R1, R0)


@pytest.mark.parametrize("compensation", ["exact", "zeroth"])
def test_one_bin_is_solved_although_it_has_fewer_residuals_than_unknowns(low_noise, compensation):
    """An evaluation time within the first coarse bin leaves one bin: 2 levelling residuals and 6 prior
    ones for 9 unknowns. Each Gauss–Newton step is then the minimum-norm least-squares step, and the
    solve must end at a cost no higher than its start, from heading held or free."""
    rec, truth, bins = low_noise
    F = SpatialFactors(bins, truth.latitude, truth.sensor, compensation)
    rp = RigidProblem(F, 1)
    C0 = F.level_attitude(0.4)
    start = rp.cost(C0, np.zeros(3), np.zeros(3))
    for free in (False, True):
        R0, b, a, c = rp.solve(C0, heading_free=free)
        assert np.all(np.isfinite(R0)) and c <= start
    R0s, bs, as_, costs = rp.solve_many(np.array([C0, F.level_attitude(2.0)]), np.zeros((2, 3)), np.zeros((2, 3)), heading_free=False)
    assert np.all(np.isfinite(costs))


def test_zeroth_factor_keeps_no_stale_bias_term(low_noise):
    """ZerothGyro keeps Log(ΔR·Exp(J δb)) of the last bias it saw: after the bias changes, the error and
    Jacobians must equal those of a factor that has never been evaluated."""
    rec, truth, bins = low_noise
    F = SpatialFactors(bins, truth.latitude, truth.sensor, "zeroth")
    used = F.zeroth.factor(0, 10, F.bias_keys(0, 10))
    for b in (np.zeros(3), np.array([3e-5, -2e-5, 1e-5]), np.zeros(3)):
        v = F.initial_values(F.level_attitude(0.4), np.array([1e-5, 0.0, -1e-5]), 10)
        v.update(B, b)
        fresh = F.zeroth.factor(0, 10, F.bias_keys(0, 10))
        assert used.error(v) == fresh.error(v)
        lu, lf = used.linearize(v), fresh.linearize(v)
        assert np.array_equal(lu.jacobian()[0], lf.jacobian()[0]) and np.array_equal(lu.jacobian()[1], lf.jacobian()[1])


@pytest.mark.parametrize("compensation", ["exact", "zeroth"])
def test_rigid_cost_is_the_graph_error_on_the_chain(low_noise, compensation):
    """On the propagated chain every gyro factor is zero, so ½Σr² must equal gtsam's graph.error."""
    rec, truth, bins = low_noise
    F = SpatialFactors(bins, truth.latitude, truth.sensor, compensation)
    k = int(node_at(bins.node_time, 60.0))
    rp = RigidProblem(F, k)
    C0 = F.level_attitude(0.3)
    b, a = np.array([2e-6, -1e-6, 3e-6]), np.array([1e-3, -2e-3, 5e-4])
    g = F.graph(k)
    assert rp.cost(C0, b, a) == pytest.approx(g.error(F.initial_values(C0, b, k, accel_bias=a)), rel=1e-9)


@pytest.mark.parametrize("compensation", ["exact", "zeroth"])
def test_rigid_jacobian_matches_central_differences(low_noise, compensation):
    rec, truth, bins = low_noise
    F = SpatialFactors(bins, truth.latitude, truth.sensor, compensation)
    rp = RigidProblem(F, int(node_at(bins.node_time, 60.0)))
    C0, b, a = F.level_attitude(0.3), np.array([2e-6, -1e-6, 3e-6]), np.array([1e-3, -2e-3, 5e-4])
    r, H = rp.residuals(C0, b, a)
    steps = [1e-6] * 3 + [1e-8] * 3 + [1e-5] * 3
    for i, h in enumerate(steps):
        d = np.zeros(9)
        d[i] = h

        def at(s):
            return rp.residuals(so3_exp(s * d[None, 0:3])[0] @ C0, b + s * d[3:6], a + s * d[6:9], jacobian=False)

        fd = (at(1.0) - at(-1.0)) / (2 * h)
        # both analytic: central differences carry an O(h²) error, the zeroth chain's sweeps 1e-13
        assert np.linalg.norm(H[:, i] - fd) <= 1e-6 * np.linalg.norm(fd) + 1e-9, i


def test_search_finds_heading_from_the_whole_circle_at_low_noise(low_noise):
    """The global minimum is within 3 bound σ of the truth at 30, 60 and 120 s (the full-graph LM from
    a start at the truth itself made 0 iterations at these noise levels)."""
    rec, truth, _ = low_noise
    search = CoarseSearch(rec, truth.latitude, truth.sensor, 10.0, 36)
    times = np.array([30.0, 60.0, 120.0 - 1e-6])
    bound = heading_bound(truth, eval_times=times, bin_s=10.0).initial
    for te, sb in zip(times, bound):
        st = search.best(te)
        err = abs(_wrap(heading_from_matrix(st.C0) - truth.heading0))
        assert err < 3.0 * sb + np.radians(0.05), (te, np.degrees(err), np.degrees(sb))


def test_full_graph_converges_in_few_iterations_from_the_global_start(low_noise):
    """From the global start the full 1-s graph is a few LM iterations from its minimum, and that minimum
    is the one reached from the true attitude and biases (the MAP, not a local stop): no higher cost, the
    same heading to a tenth of the bound σ (from the truth LM needs hundreds of iterations along the flat
    heading direction and stops a few hundredths of a degree short)."""
    rec, truth, bins = low_noise
    F = SpatialFactors(bins, truth.latitude, truth.sensor, "exact")
    search = CoarseSearch(rec, truth.latitude, truth.sensor)
    k = int(node_at(bins.node_time, 60.0))
    g = F.graph(k)
    C0, b, a, _ = global_start(search, RigidProblem(F, k), bins.node_time[k])
    v0 = F.initial_values(C0, b, k, accel_bias=a)
    opt = gtsam.LevenbergMarquardtOptimizer(g, v0, lm_params(200))
    res = opt.optimize()
    assert 0 < opt.iterations() <= 10
    C_true = truth.attitude()[0].as_matrix()
    vt = F.initial_values(C_true, truth.gyro_bias, k, accel_bias=truth.accel_bias)
    ref = gtsam.LevenbergMarquardtOptimizer(g, vt, lm_params(5000)).optimize()
    assert g.error(res) <= g.error(ref) * (1 + 1e-6)
    h = heading_from_matrix(F.nav_attitude(0, res.atRot3(R(0))))
    h_ref = heading_from_matrix(F.nav_attitude(0, ref.atRot3(R(0))))
    sb = heading_bound(truth, eval_times=[bins.node_time[k]]).initial[0]
    assert abs(_wrap(h - h_ref)) < 0.1 * sb
    assert res.exists(A) and res.exists(B)
