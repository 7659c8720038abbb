"""The planar least-squares problem: its normal equations, written from the Jacobian's structure, are
the Jacobian's own JᵀJ and Jᵀr; its Levenberg–Marquardt minimum is a stationary point of the cost."""

import numpy as np
import pytest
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
