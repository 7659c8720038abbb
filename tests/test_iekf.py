"""Tests of ``iekf``, the iterated error-state EKF: it is the ekf with one iteration, it relinearises its way
out of a start where the single-linearisation ekf bakes, and its σ is honest on an honest prior."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from northbench.estimators import registry
from northbench.estimators.checks import check_contract
from northbench.estimators.iekf import IEKF
from northbench.estimators.registry import make
from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios.crlb import heading_bound
from northbench.compare.metrics import chi2_band


def ang_err(a, b):
    return np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b))))


@functools.lru_cache(maxsize=None)
def _record(motion="carousel", duration_s=120.0, axes="xyz", seed=1):
    spec = ScenarioSpec(motion=motion, grade="tactical", latitude_deg=40.0, duration_s=duration_s, heading_deg=30.0, gyro_axes=axes)
    return generate(spec, seed=seed)


def test_registered_with_the_contract():
    cls = registry.load("iekf")
    assert cls is IEKF and cls.family == "filter" and cls.takes_aid and cls.online
    assert tuple(cls.models) == ("spatial", "planar")
    check_contract(IEKF())
    assert IEKF().get_params()["iterations"] >= 2
    assert IEKF.check_params({"iterations": 0}) and IEKF.check_params({"iterations": 2.5})
    assert IEKF.check_params({"iterations": 3, "heading_hypotheses": 1}) is None
    with pytest.raises(ValueError, match="iterations"):
        rec, tr = _record(duration_s=30.0)
        IEKF(iterations=0).align(rec, tr.latitude, tr.sensor)


@pytest.mark.parametrize("axes", ["xyz", "xz"])
@pytest.mark.parametrize("hyps", [1, 8])
def test_one_iteration_is_the_ekf(axes, hyps):
    rec, tr = _record(motion="random-yaw", axes=axes, seed=2)
    kw = dict(initial_heading_deg=float(np.degrees(tr.heading0)) + 40.0, initial_heading_sigma_deg=40.0, heading_hypotheses=hyps)
    t = [10.0, 60.0, 120.0]
    a = make("ekf", **kw).align(rec, tr.latitude, tr.sensor, t)
    b = make("iekf", iterations=1, **kw).align(rec, tr.latitude, tr.sensor, t)
    for k in ("heading", "heading_sigma", "initial_heading", "initial_heading_sigma", "gyro_bias", "gyro_bias_sigma"):
        assert np.allclose(getattr(a, k), getattr(b, k), rtol=0, atol=1e-9), k


def test_relinearising_converges_where_the_single_ekf_bakes():
    """Planar carousel started 120° off with an honest σ: the single ekf ends degrees off on every seed,
    the iterated one within a degree (its updates are relinearised about the corrected heading)."""
    for seed in (0, 1, 2):
        rec, tr = _record(duration_s=300.0, axes="xz", seed=seed)
        kw = dict(initial_heading_deg=float(np.degrees(tr.heading0)) + 120.0, initial_heading_sigma_deg=120.0, heading_hypotheses=1)
        e = make("ekf", **kw).align(rec, tr.latitude, tr.sensor)
        i = make("iekf", **kw).align(rec, tr.latitude, tr.sensor)
        bound = float(heading_bound(tr, model="planar").initial[-1])
        err_e = abs(float(ang_err(e.initial_heading[-1], tr.heading0)))
        err_i = abs(float(ang_err(i.initial_heading[-1], tr.heading0)))
        assert err_e > np.radians(2.0) and err_e > 10 * bound, (seed, np.degrees(err_e))
        assert err_i < np.radians(1.0), (seed, np.degrees(err_i))
        assert i.info["iterations_per_update"] > 1.0


def test_honest_prior_gives_consistent_nees():
    """30 spatial carousel records, aid truth + N(0, 5°²) declared σ 5°: mean NEES of the initial heading at
    the end inside the 99% χ² band, and the RMS within 30% of the bound."""
    n = 30
    nees, err, bnd = [], [], []
    rng = np.random.default_rng(7)
    for seed in range(n):
        rec, tr = _record(duration_s=180.0, seed=100 + seed)
        aid = float(np.degrees(tr.heading0) + 5.0 * rng.standard_normal())
        r = make("iekf", initial_heading_deg=aid, initial_heading_sigma_deg=5.0, heading_hypotheses=1).align(rec, tr.latitude, tr.sensor)
        e = float(ang_err(r.initial_heading[-1], tr.heading0))
        nees.append((e / r.initial_heading_sigma[-1]) ** 2)
        err.append(e)
        bnd.append(float(heading_bound(tr).initial[-1]))
    lo, hi = chi2_band(n, level=0.99)
    assert lo < np.mean(nees) < hi, np.mean(nees)
    assert np.sqrt(np.mean(np.square(err))) < 1.3 * np.sqrt(np.mean(np.square(bnd)))
