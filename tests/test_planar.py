"""The planar least-squares problem: its normal equations, written from the Jacobian's structure, are
the Jacobian's own JᵀJ and Jᵀr; its Levenberg–Marquardt minimum is a stationary point of the cost."""

import numpy as np
import pytest
import scipy.sparse as sp
from northbench.estimators.base import Problem
from northbench.estimators.planar import PlanarProblem
from northbench.scenarios import ScenarioSpec, generate


@pytest.fixture(scope="module")
def record():
    spec = ScenarioSpec(motion="random-yaw", bandwidth=5, latitude_deg=40, duration_s=120, rate_hz=100, grade="tactical", gyro_sigma_deg_h=3, gyro_axes="xz")
    return generate(spec, 7)


@pytest.mark.parametrize("compensation", ["exact", "zeroth"])
@pytest.mark.parametrize("bin_s", [0.1, 1.0, 10.0])
def test_normal_equations_equal_the_jacobians_products(record, compensation, bin_s):
    rec, truth = record
    pp = PlanarProblem(Problem(rec, truth.latitude, truth.sensor.prior(), np.array([120.0]), "planar"), compensation, bin_s)
    K = pp.bins.K
    rng = np.random.default_rng(3)
    x = pp.initial(rng.uniform(-np.pi, np.pi), K, 2e-6, -3e-6)
    x[: K + 1] += 1e-3 * rng.standard_normal(K + 1)  # off the chain, so every residual is non-zero
    r = pp.residuals(x, K)
    H, g, *_ = pp.normal_equations(x, r, K)
    J = pp.jacobian(x, K)
    H_ref, g_ref = (J.T @ J).toarray(), J.T @ r
    scale = np.abs(H_ref).max()
    # rounding of sums of ~1e10-sized products: a few ulps of the largest entry
    assert np.abs(H.toarray() - H_ref).max() <= 1e-13 * scale
    assert np.abs(g - g_ref).max() <= 1e-13 * np.abs(g_ref).max()


def test_the_minimum_is_stationary(record):
    rec, truth = record
    pp = PlanarProblem(Problem(rec, truth.latitude, truth.sensor.prior(), np.array([120.0]), "planar"), "exact", 1.0)
    K = pp.bins.K
    x, _ = min((pp.solve(pp.initial(p, K), K) for p in np.linspace(-np.pi, np.pi, 4, endpoint=False)), key=lambda r: r[1])
    r = pp.residuals(x, K)
    _, g, *_ = pp.normal_equations(x, r, K)
    J = pp.jacobian(x, K)
    # the gradient of ½‖r‖² at the minimum, against its size at the start of the chain
    g0 = J.T @ pp.residuals(pp.initial(x[0] + 0.3, K, x[K + 1], x[K + 2]), K)
    assert np.linalg.norm(g) <= 1e-6 * np.linalg.norm(g0)
    assert abs(np.angle(np.exp(1j * (x[0] - truth.heading0)))) < 5 * pp.covariance_terms(x, K)[0]


@pytest.mark.parametrize("compensation", ["exact", "zeroth"])
def test_rigid_profile_is_the_full_cost_on_the_rigid_chain(record, compensation):
    """The closed-form profile equals the full problem's cost at x = rigid chain from ψ_0 with the best
    b_x, minus the yaw terms (zero on the chain) — checked against ``residuals`` at a few headings; the
    best b_x is a stationary point of that cost."""
    from northbench.estimators.planar_rigid import rigid_profile

    rec, truth = record
    pp = PlanarProblem(Problem(rec, truth.latitude, truth.sensor.prior(), np.array([120.0]), "planar"), compensation, 1.0)
    K = pp.bins.K
    hs = np.array([-2.5, -0.3, 0.9, 2.8])
    cost, bx = rigid_profile(pp, K, hs)
    for h, c, b in zip(hs, cost, bx):
        r = pp.residuals(pp.initial(h, K, b, 0.0), K)
        full = 0.5 * float(r[K:] @ r[K:])  # horizontal residuals and both bias priors (b_z = 0: its prior term is 0)
        assert float(r[:K] @ r[:K]) < 1e-12  # on the chain the yaw residuals vanish (to rounding of the cumulative sum)
        assert c == pytest.approx(full, rel=1e-9)
        e = 1e-3 * pp.sbx
        cp = 0.5 * float(np.sum(pp.residuals(pp.initial(h, K, b + e, 0.0), K)[K:] ** 2))
        cm = 0.5 * float(np.sum(pp.residuals(pp.initial(h, K, b - e, 0.0), K)[K:] ** 2))
        assert cp >= full and cm >= full


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_rigid_start_reaches_the_multi_start_minimum(seed):
    """From the rigid reduction's global minimum one Levenberg–Marquardt solve finds the minimum that four
    starts round the circle find (the same heading to 1e-6 σ-units of rounding, the same cost)."""
    from northbench.estimators.planar_rigid import rigid_start

    spec = ScenarioSpec(motion="random-yaw", bandwidth=5, latitude_deg=40, duration_s=120, rate_hz=50, grade="tactical", gyro_sigma_deg_h=3, gyro_axes="xz")
    rec, truth = generate(spec, seed)
    for comp in ("exact", "zeroth"):
        pp = PlanarProblem(Problem(rec, truth.latitude, truth.sensor.prior(), np.array([120.0]), "planar"), comp, 1.0)
        K = pp.bins.K
        ref, c_ref = min((pp.solve(pp.initial(p, K), K) for p in np.linspace(-np.pi, np.pi, 4, endpoint=False)), key=lambda r: r[1])
        x, c = pp.solve(rigid_start(pp, K), K)
        assert c == pytest.approx(c_ref, rel=1e-9, abs=1e-9)
        assert abs(np.angle(np.exp(1j * (x[0] - ref[0])))) < 1e-6


@pytest.mark.parametrize("bin_s", [0.1, 1.0, 10.0])
def test_bordered_solve_is_backward_stable_on_the_damped_normal_equations(record, bin_s):
    """Each Levenberg–Marquardt step solves H·dx = −g by ``solve_bordered`` (tridiagonal block, then the
    biases' Schur complement): its residual is at rounding level of ‖H‖‖dx‖, as a backward-stable solve's,
    on the problem's own H (gyro-chain weights ~1e10 against bias terms ~1), damped and undamped; and it
    is the solution splu gives to the digits the conditioning allows."""
    from scipy.sparse.linalg import splu

    from northbench.estimators.planar import solve_bordered

    rec, truth = record
    pp = PlanarProblem(Problem(rec, truth.latitude, truth.sensor.prior(), np.array([120.0]), "planar"), "exact", bin_s)
    K = pp.bins.K
    rng = np.random.default_rng(11)
    x = pp.initial(rng.uniform(-np.pi, np.pi), K, 2e-6, -3e-6)
    x[: K + 1] += 1e-3 * rng.standard_normal(K + 1)
    r = pp.residuals(x, K)
    H, g, *_ = pp.normal_equations(x, r, K)
    diag, off, hx, hz, hxx, hzz, g2 = pp.normal_terms(x, r, K)
    assert np.array_equal(g, g2)
    for lam in (0.0, 1e-6, 1e-2):
        D = lam * np.concatenate([diag, [hxx, hzz]])
        dx = solve_bordered(diag + D[: K + 1], off, hx, hz, hxx + D[K + 1], hzz + D[K + 2], -g)
        Hd = (H + sp.diags(D)).tocsc()
        res = np.abs(Hd @ dx + g).max()
        assert res <= 1e-12 * abs(Hd).max() * np.abs(dx).max()
        ref = splu(Hd).solve(-g)  # undamped 0.1-s bins: condition ~1e10, so agreement to ~κ·ε = 1e-6
        assert np.abs(dx - ref).max() <= 1e-6 * np.abs(ref).max()


def test_the_warm_start_continues_the_last_solution(record, monkeypatch):
    """``solve_batch`` starts each evaluation time from the rigid minimum and from the last solution
    continued; the continuation must start near the minimum (a chain restarted at the wrong heading
    costs ~1e12 here) and reach the same minimum as the rigid start."""
    rec, truth = record
    starts = []
    solve = PlanarProblem.solve

    def recorded(self, x0, K, max_iterations=100):
        x, c = solve(self, x0, K, max_iterations)
        r = self.residuals(np.asarray(x0, dtype=float), K)
        starts.append((K, 0.5 * float(r @ r), c))
        return x, c

    monkeypatch.setattr(PlanarProblem, "solve", recorded)
    for compensation in ("exact", "zeroth"):
        starts.clear()
        pp = PlanarProblem(Problem(rec, truth.latitude, truth.sensor.prior(), np.array([30.0, 60.0, 120.0]), "planar"), compensation, 1.0)
        pp.solve_batch()
        warm = starts[2::2]  # the first time has the rigid start alone; later ones: rigid, then warm
        rigid = starts[1::2]
        assert len(warm) == 2
        for (K, c0, c), (_, _, c_rigid) in zip(warm, rigid):
            assert c0 < 10.0 * c  # started near its minimum
            assert c == pytest.approx(c_rigid, rel=1e-9)
