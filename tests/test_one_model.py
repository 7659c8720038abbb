"""One measurement model and one bias model: each consumer (the bound, the smoothers' gtsam factors,
the filters, the rigid reduction) is checked against scenarios.measurement / scenarios.bias_model, and
the bias model against the covariance of the processes it models, written here from their definitions."""

import dataclasses

import gtsam
import numpy as np
import pytest

from northbench.estimators.filter_planar import PlanarModel
from northbench.estimators.filter_spatial import SpatialModel
from northbench.estimators.preintegration import preintegrate
from northbench.estimators.rigid import RigidProblem
from northbench.estimators.spatial_graph import A, B, C, R, Bk, SpatialFactors
from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios import crlb
from northbench.scenarios.bias_model import BiasModel
from northbench.scenarios.geometry import so3_exp
from northbench.scenarios.measurement import Levelling
from northbench.scenarios.sensors import TriadErrors

DEG_H = np.pi / 180.0 / 3600.0


def _triad(kind):
    base = dict(bias_sigma=(1.0 * DEG_H, 0.8 * DEG_H, 1.2 * DEG_H), noise_density=1e-6)
    if kind == "mixed":  # one axis constant beside varying ones
        return TriadErrors(**base, instability=(0.3 * DEG_H, 0.0, 0.2 * DEG_H), correlation_time=300.0, random_walk=(0.0, 0.0, 5e-9))
    if kind == "gauss-markov":
        return TriadErrors(**base, instability=(0.3 * DEG_H, 0.5 * DEG_H, 0.2 * DEG_H), correlation_time=(300.0, 120.0, 900.0))
    if kind == "random-walk":
        return TriadErrors(**base, random_walk=(1e-8, 2e-8, 5e-9))
    return TriadErrors(**base)


def _prior_covariance(triad, t):
    """Cov of (c, b_0 .. b_K) per axis from the processes' definitions: b(t) = c + g(t) + r(t), c the
    turn-on bias, g a stationary Gauss–Markov process (σ_g² e^{−|Δt|/τ}), r a random walk from 0 (K² min(t, t'))."""
    out = []
    for i in range(3):
        sc, sg, tau, K = triad.bias_sigma[i], triad.instability[i], triad.correlation_time[i], triad.random_walk[i]
        n = t.size
        S = np.empty((n + 1, n + 1))
        S[0, 0] = sc**2
        S[0, 1:] = S[1:, 0] = sc**2
        dt = np.abs(t[:, None] - t[None, :])
        S[1:, 1:] = sc**2 + sg**2 * np.exp(-dt / tau) + K**2 * np.minimum(t[:, None], t[None, :])
        out.append(S)
    return out


@pytest.mark.parametrize("kind", ["gauss-markov", "random-walk", "mixed"])
def test_the_bounds_bias_chain_is_the_information_of_the_bias_processes(kind):
    """crlb's per-node bias information (transition + priors) inverts to the processes' own covariance."""
    triad = _triad(kind)
    bm = BiasModel.from_triad(triad)
    t = np.concatenate([[0.0], np.cumsum(np.array([1.0, 1.0, 0.5, 2.0, 10.0, 1.0, 30.0, 1.0]))])
    K = t.size - 1
    with_c = bm.has_turn_on_state
    g0 = 3 if with_c else 0

    def gb(k):  # as crlb lays them out: an axis that does not vary keeps node 0's bias
        return np.where(bm.axis_varying, g0 + 3 * np.asarray(k)[..., None] + np.arange(3), g0 + np.arange(3))

    size = g0 + 3 * (K + 1)
    info = crlb._Info(lambda k_end: size, np.zeros(size))
    crlb._bias_chain(info, bm, gb, np.arange(3) if with_c else None, np.diff(t), np.arange(K) + 1, 1.0 / np.asarray(triad.bias_sigma) ** 2)
    rows, cols, vals = (np.concatenate(x) for x in (info.rows, info.cols, info.vals))
    H = np.zeros((size, size))
    np.add.at(H, (rows, cols), vals)
    for i, S in enumerate(_prior_covariance(triad, t)):
        if kind == "mixed" and i == 2:
            continue  # Gauss–Markov and random walk on one axis: the model's stated approximation
        if not bm.axis_varying[i]:  # one bias for every node, its turn-on prior alone
            assert H[gb(0)[i], gb(0)[i]] == pytest.approx(1.0 / triad.bias_sigma[i] ** 2)
            continue
        idx = ([i] if with_c else []) + list(gb(np.arange(K + 1))[:, i])
        Hi = H[np.ix_(idx, idx)]
        if not with_c:  # no turn-on state: the processes' covariance of b_0..b_K alone
            S = S[1:, 1:]
        np.testing.assert_allclose(np.linalg.inv(Hi), S, rtol=1e-9, atol=1e-30)


def test_bias_model_kinds_and_transition():
    assert BiasModel.from_triad(_triad("constant")).kind == "constant"
    assert BiasModel.from_triad(_triad("random-walk")).kind == "random-walk"
    bm = BiasModel.from_triad(_triad("gauss-markov"))
    assert bm.kind == "gauss-markov" and bm.varying and bm.has_turn_on_state
    phi, pull, q = bm.transition(np.array([1.0, 60.0]))
    np.testing.assert_allclose(phi[1], np.exp(-60.0 / np.array([300.0, 120.0, 900.0])))
    np.testing.assert_allclose(pull, 1.0 - phi)
    np.testing.assert_allclose(q[1], np.asarray(_triad("gauss-markov").instability) ** 2 * (1 - phi[1] ** 2))  # stationary: Var b stays σ_g²


@pytest.fixture(scope="module")
def gm_case():
    spec = ScenarioSpec.from_mapping(dict(motion="random-yaw", grade="tactical", duration_s=60.0, gyro_instability_deg_h=0.3, gyro_correlation_time_s=300.0), where="t")
    rec, tr = generate(spec, 3)
    s = tr.sensor.prior()
    bins = preintegrate(rec, 1.0, gyro_noise_density=s.gyro.noise_density, accel_noise_density=s.accel.noise_density)
    return rec, tr, s, bins


def test_the_graph_bias_factors_are_the_bias_model(gm_case):
    rec, tr, s, bins = gm_case
    F = SpatialFactors(bins, tr.latitude, s, "exact")
    bm = F.bias_model
    assert F.varying and F.with_c
    rng = np.random.default_rng(1)
    b = rng.normal(size=(4, 3)) * 1e-5
    c = rng.normal(size=3) * 1e-5
    v = gtsam.Values()
    for k in range(4):
        v.insert(Bk(k), b[k])
    v.insert(C, c)
    phi, pull, q = bm.transition(bins.dt[:3])
    for k, f in enumerate(F.bias_steps(0, 3)):
        r = (b[k + 1] - phi[k] * b[k] - pull[k] * c) / np.sqrt(q[k])
        assert f.error(v) == pytest.approx(0.5 * r @ r, rel=1e-9)
    gm = bm.gm_sigma > 0
    r = np.concatenate([c / bm.turn_on_sigma, (b[0] - c) / np.where(gm, bm.gm_sigma, 1.0)])
    assert F.bias_prior().error(v) == pytest.approx(0.5 * r @ r, rel=1e-9)


@pytest.mark.parametrize("comp", ["exact", "zeroth"])
def test_levelling_is_one_model_in_the_graph_the_filter_and_the_rigid_reduction(gm_case, comp):
    rec, tr, s, bins = gm_case
    s = dataclasses.replace(s, gyro=dataclasses.replace(s.gyro, instability=(0.0, 0.0, 0.0)))  # one shared bias key
    F = SpatialFactors(bins, tr.latitude, s, comp)
    L: Levelling = F.levelling.model
    rng = np.random.default_rng(2)
    Rs = so3_exp(rng.normal(size=(5, 3)) * 0.3)
    bg, ba = rng.normal(size=3) * 1e-5, rng.normal(size=3) * 1e-3
    p = np.einsum("kji,kj->ki", Rs, L.u[:5])
    e = (L.predict(p, ba, bg, slice(0, 5)) - L.z[:5]) / L.sigma[:5, None]
    v = gtsam.Values()
    for k in range(5):
        v.insert(R(k), gtsam.Rot3(Rs[k]))
    v.insert(A, ba)
    v.insert(B, bg)
    assert F.level(0, 5).error(v) == pytest.approx(0.5 * float(np.sum(e**2)), rel=1e-9)
    # the filter's levelling prediction at the same state (its attitude is the graph's: R = R_k)
    M = SpatialModel(bins, tr.latitude, s, comp, 0.0, 1.0)
    nom, _ = M.initial()
    for k in range(5):
        nom.R, nom.b = Rs[k], np.concatenate([bg, ba])
        z, h, H, Rm = M.measurement(nom, k)
        np.testing.assert_allclose(z - h, -(e[k] * L.sigma[k]), atol=1e-12)
        np.testing.assert_allclose(np.diag(Rm), L.sigma[k] ** 2)
    # the rigid reduction's whitened levelling residuals on its chain
    rp = RigidProblem(F, 5)
    r = rp._levelling(Rs[None], bg[None], ba[None])[0][0, :10]
    np.testing.assert_allclose(r, e.reshape(-1), rtol=1e-9, atol=1e-12)


def test_the_filters_bias_transition_is_the_bias_model(gm_case):
    rec, tr, s, bins = gm_case
    M = SpatialModel(bins, tr.latitude, s, "exact", 0.0, 1.0)
    bm = BiasModel.from_triad(s.gyro)
    assert M.n == 15 and M.with_c
    nom, P = M.initial()
    np.testing.assert_allclose(np.diag(P)[3:6] * M.sbg**2, bm.initial_variance())
    np.testing.assert_allclose(np.diag(P)[9:12] * M.sbg**2, bm.turn_on_sigma**2)
    nom.b[6:9] = c = np.array([1e-6, -2e-6, 3e-6])
    nom.b[0:3] = b0 = np.array([2e-6, 0.0, -1e-6])
    F, Q = M.propagate(nom, 0)
    phi, pull, q = bm.transition(bins.dt[0])
    np.testing.assert_allclose(np.diag(F[3:6, 3:6]), phi)
    np.testing.assert_allclose(np.diag(F[3:6, 9:12]), pull)
    np.testing.assert_allclose(np.diag(Q[3:6, 3:6]) * M.sbg**2, q)
    np.testing.assert_allclose(nom.b[0:3], phi * b0 + pull * c)  # the nominal decays as the mean does
    Mp = PlanarModel(preintegrate(rec, 1.0, gyro_noise_density=s.gyro.noise_density, planar=True), tr.latitude, s, "exact", 0.0, 1.0)
    Fp, Qp = Mp.propagate(Mp.initial()[0], 0)
    bmp = BiasModel.from_triad(s.gyro, axes=[0, 2])
    phi, pull, q = bmp.transition(bins.dt[0])
    np.testing.assert_allclose(Fp[[1, 2], [1, 2]], phi)
    np.testing.assert_allclose(Fp[[1, 2], [3, 4]], pull)
    np.testing.assert_allclose(Qp[[1, 2], [1, 2]] * np.array([Mp.sbx, Mp.sbz]) ** 2, q)


def test_a_varying_bias_gives_a_larger_bound_than_a_constant_one(gm_case):
    rec, tr, s, bins = gm_case
    b_gm = crlb.heading_bound(tr).initial[-1]
    const = dataclasses.replace(tr.sensor, gyro=dataclasses.replace(tr.sensor.gyro, instability=(0.0, 0.0, 0.0)))
    b_c = crlb.heading_bound(tr, sensor=const).initial[-1]
    assert b_gm > b_c


def test_an_axis_that_does_not_vary_beside_ones_that_do_is_solved_as_constant():
    """Instability on x and z only: the smoothers' tied y bias must not freeze LM (its σ then lands on
    the bound, as the filter's does), and the bound holds y constant exactly."""
    from northbench.estimators import registry

    spec = ScenarioSpec.from_mapping(dict(motion="random-yaw", grade="tactical", duration_s=120.0, gyro_instability_deg_h=[0.3, 0.0, 0.3], gyro_correlation_time_s=300.0), where="t")
    rec, tr = generate(spec, 3)
    t = rec.time[-1]
    bound = crlb.heading_bound(tr, eval_times=[t]).initial[-1]
    for name in ("lm", "isam2", "ekf"):
        e = registry.make(name).align(rec, tr.latitude, tr.sensor.prior(), [t])
        assert 0.95 < e.initial_heading_sigma[-1] / bound < 1.1, (name, np.degrees(e.initial_heading_sigma[-1]), np.degrees(bound))
