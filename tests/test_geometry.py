"""scenarios.geometry against its references: scipy's Rotation and gtsam's Rot3 (which share no code
with it), and the one wrap convention; and a guard that the formulas have no second copy in the tree."""

import ast
import math
from pathlib import Path

import gtsam
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from northbench.scenarios import geometry as G

ROOT = Path(__file__).resolve().parents[1]
RNG = np.random.default_rng(7)
# rotation vectors from tiny (series branch) through moderate to near π
W = np.concatenate([RNG.normal(size=(40, 3)) * s for s in (1e-9, 1e-6, 1e-3, 0.3, 1.0)] + [RNG.normal(size=(10, 3))])
W = np.concatenate([W, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, math.pi - 1e-9], [1e-5, 0.0, 0.0]])])


def test_so3_exp_and_log_match_scipy_batched_and_scalar():
    R = G.so3_exp(W)
    np.testing.assert_allclose(R, Rotation.from_rotvec(W).as_matrix(), atol=1e-14)
    for w in W[::7]:
        np.testing.assert_allclose(G.exp1(w), Rotation.from_rotvec(w).as_matrix(), atol=1e-14)
    ok = np.linalg.norm(W, axis=1) < math.pi - 1e-6
    np.testing.assert_allclose(G.so3_log(R[ok]), W[ok], atol=1e-12)
    assert G.so3_exp(W[:200].reshape(2, -1, 3)).shape == (2, 100, 3, 3)  # any batch shape


def test_quaternion_exp_matches_scipy_in_both_branches():
    small = RNG.normal(size=(100, 3)) * 0.01  # the series branch (all θ < 0.1)
    big = RNG.normal(size=(100, 3))
    for v in (small, big):
        q = G.quat_from_rotvec(v)
        np.testing.assert_allclose(G.quat_to_matrix(q), Rotation.from_rotvec(v).as_matrix(), atol=1e-15)
        np.testing.assert_allclose(np.moveaxis(G.quat_exp_components(v.T), 0, -1), q, atol=0)


def test_jacobians_match_gtsam_and_left_is_right_of_minus():
    for w in W[::5]:
        np.testing.assert_allclose(G.right_jacobian(w), gtsam.Rot3.ExpmapDerivative(w), atol=1e-12)
        np.testing.assert_allclose(G.right_jacobian_inv(w), gtsam.Rot3.LogmapDerivative(w), atol=1e-10)
        np.testing.assert_allclose(G.left_jacobian(w), G.right_jacobian(-w), atol=1e-14)
    np.testing.assert_allclose(G.right_jacobian(W[:30]) @ G.right_jacobian_inv(W[:30]), np.broadcast_to(np.eye(3), (30, 3, 3)), atol=1e-12)
    # the defining property, by finite differences: Exp(w + δ) = Exp(w)·Exp(J_r δ)
    w, d = np.array([0.3, -0.5, 0.9]), 1e-7 * np.array([1.0, -2.0, 0.5])
    lhs = G.so3_log(G.exp1(w).T @ G.exp1(w + d))
    np.testing.assert_allclose(lhs, G.right_jacobian(w) @ d, rtol=1e-6)


def test_apply_forms_equal_the_matrix_forms():
    a, v = RNG.normal(size=(20, 3)), RNG.normal(size=(20, 3)) * 1e-3
    np.testing.assert_allclose(G.jr_inv_apply(a, v), np.einsum("kij,kj->ki", G.right_jacobian_inv(a), v), atol=1e-15)
    u = np.array([0.0, 0.0, -1.0])
    np.testing.assert_allclose(G.rotate(a, u), G.so3_exp(a) @ u, atol=1e-15)
    np.testing.assert_allclose(G.cross(a, v), np.cross(a, v), atol=1e-18)
    np.testing.assert_allclose(G.skew(a) @ v[0], np.cross(a, v[0]), atol=1e-15)
    np.testing.assert_array_equal(G.skew1(a[0]), G.skew(a[0]))
    big = np.array([[0.0, 0.0, 4.0], [1.0, 2.0, 2.0]])
    np.testing.assert_allclose(G.so3_exp(G.wrap_rotvec(big)), G.so3_exp(big), atol=1e-14)
    assert np.all(np.linalg.norm(G.wrap_rotvec(big), axis=1) <= math.pi)


def test_one_wrap_convention_half_open():
    a = np.array([math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 0.1, -0.1, 7.0])
    w = G.wrap_angle(a)
    assert np.all((w > -math.pi) & (w <= math.pi))
    np.testing.assert_allclose(w[:4], math.pi)
    np.testing.assert_allclose(np.exp(1j * w), np.exp(1j * a), atol=1e-15)
    np.testing.assert_array_equal(G.wrap_deg([180.0, -180.0, 540.0, -190.0]), [180.0, 180.0, 180.0, 170.0])


def test_node_grid():
    nodes = G.node_indices(1001, 100.0, 1.0)
    np.testing.assert_array_equal(nodes, np.arange(0, 1001, 100))
    np.testing.assert_array_equal(G.node_indices(1050, 100.0, 1.0)[-2:], [1000, 1049])  # a short last bin
    t = nodes / 100.0
    np.testing.assert_array_equal(G.node_at(t, [0.0, 0.5, 1.0, 9.99, 100.0]), [0, 0, 1, 9, 10])
    np.testing.assert_array_equal(G.node_at(t, [0.0, 0.5], first=1), [1, 1])


# --- one formula in one place ---------------------------------------------------------------------
PHYSICS = [p for d in ("scenarios", "estimators", "compare") for p in sorted((ROOT / d).rglob("*.py"))]
# names that mean an SO(3) / angle formula; defined only in scenarios/geometry.py
GEOMETRY_NAMES = {"so3_exp", "so3_log", "exp1", "skew", "skew1", "right_jacobian", "right_jacobian_inv", "left_jacobian",
                  "wrap", "wrap_angle", "wrap_deg", "wrap_rotvec", "node_indices", "node_at", "eval_nodes", "quat_from_rotvec",
                  "_exp", "_exp_m", "_log_m", "_jr", "_jr_inv", "_exp_quat", "_node_layout", "_eval_nodes", "_wrap"}


def _defs(path):
    tree = ast.parse(path.read_text())
    return {n.name for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}


@pytest.mark.parametrize("path", PHYSICS, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_second_copy_of_a_geometry_formula(path):
    if path == ROOT / "scenarios" / "geometry.py":
        return
    again = sorted(_defs(path) & GEOMETRY_NAMES)
    assert not again, f"{path.relative_to(ROOT)} defines {again}: use scenarios.geometry"
    text = path.read_text()
    for idiom in ("np.angle(np.exp(1j * (", "np.pi / np.sqrt(3", "Rotation.from_rotvec("):
        assert idiom not in text, f"{path.relative_to(ROOT)} writes {idiom!r}: use scenarios.geometry (wrap_angle, UNIFORM_HEADING_SIGMA, so3_exp)"
