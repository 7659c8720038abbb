"""The gyro chain's two kernels (``estimators.chain``): the compiled recursions against the numpy path
and against the recursions written out one bin at a time (``scenarios.geometry.exp1``)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from northbench.compare import fingerprint
from northbench.estimators.chain import linear_chains, prefix_products, zeroth_chains
from northbench.scenarios.earth import earth_rate_ned
from northbench.scenarios.measurement import earth_turn
from northbench.scenarios.geometry import exp1, so3_exp

OMEGA = earth_rate_ned(np.radians(40.0))


def _rotations(rng, shape, scale=0.5):
    return so3_exp(rng.normal(scale=scale, size=shape + (3,)))


def test_prefix_products_of_both_kernels_equal_the_sequential_product():
    rng = np.random.default_rng(3)
    A = _rotations(rng, (2, 4, 37))
    Qc, Qn = prefix_products(A), prefix_products(A, "numpy")
    assert Qc.shape == Qn.shape == (2, 4, 38, 3, 3)
    ref = np.broadcast_to(np.eye(3), (2, 4, 3, 3)).copy()
    for k in range(38):
        np.testing.assert_allclose(Qc[:, :, k], ref, rtol=0, atol=1e-13)
        np.testing.assert_allclose(Qn[:, :, k], ref, rtol=0, atol=1e-13)
        if k < 37:
            ref = ref @ A[:, :, k]
    # one chain without a batch axis, and one of no factors
    np.testing.assert_array_equal(prefix_products(A[0, 0]), Qc[0, 0])
    assert np.array_equal(prefix_products(np.zeros((5, 0, 3, 3))), np.broadcast_to(np.eye(3), (5, 1, 3, 3)))


@pytest.mark.parametrize("dt", [1.0, 10.0, 100.0])
def test_zeroth_chains_of_both_kernels_equal_the_recursion_bin_by_bin(dt):
    """R_{k+1} = R_k·Exp(θ_k − Δt·R_kᵀ·ω): the compiled loop to rounding, the numpy sweeps to their
    stopping tolerance; 100-s bins make the Earth term (7e-3 rad a bin) large."""
    rng = np.random.default_rng(5)
    m, n = 4, 120
    R0 = _rotations(rng, (m,), scale=2.0)
    theta = rng.normal(scale=0.3, size=(m, n, 3))
    theta[0] *= 1e-6  # a nearly still platform: Exp's series branch
    dts = np.full(n, dt)
    P = np.swapaxes(earth_turn(OMEGA, np.concatenate([[0.0], np.cumsum(dts)])), 1, 2)
    Rc = zeroth_chains(R0, theta, dts, OMEGA)
    Rn = zeroth_chains(R0, theta, dts, OMEGA, P=P, kernel="numpy")
    Rn_cold = zeroth_chains(R0, theta, dts, OMEGA, kernel="numpy")  # without the turning start
    for i in range(m):
        Rk = R0[i]
        for k in range(n + 1):
            np.testing.assert_allclose(Rc[i, k], Rk, rtol=0, atol=1e-13)
            np.testing.assert_allclose(Rn[i, k], Rk, rtol=0, atol=1e-12)
            np.testing.assert_allclose(Rn_cold[i, k], Rk, rtol=0, atol=1e-12)
            if k < n:
                Rk = Rk @ exp1(theta[i, k] - dt * Rk.T @ OMEGA)
    # the Earth term matters: the chain without it is far off
    assert np.max(np.abs(Rc[:, -1] - (R0[:, None] @ prefix_products(so3_exp(theta)))[:, -1])) > 1e-3


def test_linear_chains_of_both_kernels_equal_the_recursion_bin_by_bin():
    rng = np.random.default_rng(8)
    m, n = 3, 80
    T = _rotations(rng, (m, n), scale=0.2) + 1e-3 * rng.normal(size=(m, n, 3, 3))
    G = rng.normal(size=(m, n, 3, 3))
    D0 = _rotations(rng, (m,), scale=1.0)
    Dc, Ec = linear_chains(T, G, D0)
    Dn, En = linear_chains(T, G, D0, "numpy")
    for i in range(m):
        D, E = D0[i], np.zeros((3, 3))
        for k in range(n + 1):
            np.testing.assert_allclose(Dc[i, k], D, rtol=0, atol=1e-12)
            np.testing.assert_allclose(Ec[i, k], E, rtol=0, atol=1e-12 * max(1.0, np.abs(E).max()))
            np.testing.assert_allclose(Dn[i, k], D, rtol=0, atol=1e-11)
            np.testing.assert_allclose(En[i, k], E, rtol=0, atol=1e-10 * max(1.0, np.abs(E).max()))
            if k < n:
                D, E = T[i, k] @ D, T[i, k] @ E + G[i, k]
    D, E = linear_chains(T[:, :0], G[:, :0], D0)  # one node: no bins
    assert np.array_equal(D[:, 0], D0) and not E.any()


def test_an_unknown_kernel_is_refused():
    with pytest.raises(ValueError, match="kernel 'fortran' is not one of compiled, numpy"):
        prefix_products(np.zeros((1, 3, 3)), "fortran")


def test_the_chain_kernel_is_fingerprinted_by_its_source():
    parsed = fingerprint._parsed("estimators._chain_recursions")
    assert parsed is not None and parsed[1] == ()
    origin = Path(importlib.util.find_spec("northbench.estimators._chain_recursions").origin)
    assert parsed[0] == fingerprint.pyx_digest(origin.with_name("_chain_recursions.pyx").read_bytes())
    assert "estimators._chain_recursions" in fingerprint.closure(("estimators.lm",))
