"""Tests of the filters: ``ekf``, ``ukf`` and ``ekf-rts``.

Fast tests: contract, robustness (180° initial error, consumer-grade gyros: no exception, no NaN,
positive σ), planar model, determinism, agreement of the cloned initial heading with the RTS pass.
Monte Carlo tests (``slow``, 50 runs each, random true heading): initial-heading RMS against the
Cramér–Rao bound and NEES on tactical carousel and random-yaw records, given an initial heading within
5° and from an unknown heading, and static navigation-grade gyrocompassing from an unknown heading
against the analytic static error.

The Monte Carlo figures (RMS/CRLB, NEES) can be printed with

    python tests/test_filters.py [runs] [estimator,...]
"""

from __future__ import annotations

import functools
import re
import sys
import time

import numpy as np
import pytest

from northbench.estimators import registry
from northbench.estimators.checks import check_contract
from northbench.estimators.registry import make
from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios.crlb import heading_bound
from northbench.scenarios.earth import OMEGA_IE

FILTERS = ("ekf", "ukf", "ekf-rts")
ROOT_SEED = 20240611


def ang_err(a, b):
    return np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b))))


def _run_seeds(n):
    return np.random.SeedSequence(ROOT_SEED).spawn(n)


def monte_carlo(spec: ScenarioSpec, names, runs: int, known_within_deg: float | None = 5.0, eval_times=None, params=None):
    """Per run: the errors and 1σ of each estimator's initial (and final) heading, and the bound.

    known_within_deg: the filters get initial_heading = truth + U(−d, d) with σ = d; None: unknown heading.
    params: further hyper-parameters for the filters (e.g. {"heading_hypotheses": 1}).
    Returns {name: dict of arrays}, plus "bound" (initial-heading CRLB per run) and "wall".
    """
    res = {n: {"err0": [], "sig0": [], "err": [], "sig": [], "wall": []} for n in names}
    bounds = []
    for ss in _run_seeds(runs):
        rec, truth = generate(spec, seed=ss)
        t_end = float(rec.time[-1]) if eval_times is None else eval_times
        b = heading_bound(truth, model="planar" if spec.gyro_axes == "xz" else "spatial", eval_times=[t_end])
        bounds.append(float(b.initial[-1]))
        rng = np.random.default_rng(ss.generate_state(2))
        kw = dict(params or {})
        if known_within_deg is not None:
            kw["initial_heading_deg"] = float(np.degrees(truth.heading0) + rng.uniform(-known_within_deg, known_within_deg))
            kw["initial_heading_sigma_deg"] = float(known_within_deg)
        for n in names:
            t = time.perf_counter()
            e = make(n, **(kw if n in FILTERS else {})).align(rec, truth.latitude, truth.sensor, eval_times=[t_end])
            r = res[n]
            r["wall"].append(time.perf_counter() - t)
            r["err0"].append(float(ang_err(e.initial_heading[-1], truth.heading0)))
            r["sig0"].append(float(e.initial_heading_sigma[-1]))
            r["err"].append(float(ang_err(e.heading[-1], truth.heading_at([t_end])[0])))
            r["sig"].append(float(e.heading_sigma[-1]))
    out = {n: {k: np.asarray(v) for k, v in r.items()} for n, r in res.items()}
    out["bound"] = np.asarray(bounds)
    return out


def summary(mc, name):
    r = mc[name]
    rms0 = float(np.sqrt(np.mean(r["err0"] ** 2)))
    return {
        "rms0_deg": np.degrees(rms0),
        "crlb_deg": np.degrees(np.mean(mc["bound"])),
        "ratio": rms0 / float(np.mean(mc["bound"])),
        "nees0": float(np.mean((r["err0"] / r["sig0"]) ** 2)),
        "nees": float(np.mean((r["err"] / r["sig"]) ** 2)),
        "max_err0_deg": float(np.degrees(np.max(np.abs(r["err0"])))),
        "wall_s": float(np.median(r["wall"])),
    }


def static_sigma(spec: ScenarioSpec) -> float:
    """The analytic static gyrocompass error σ = √(σ_b² + N²/T)/Ω_h (docs/design.md, "The bound"), from the sensor model."""
    s = spec.sensor_model()
    sb = float(np.mean(np.asarray(s.gyro.bias_sigma)[:2] ** 2))
    N2 = float(np.mean(np.asarray(s.gyro.noise_density)[:2] ** 2))
    return float(np.sqrt(sb + N2 / spec.duration_s) / (OMEGA_IE * np.cos(spec.latitude)))


SCENARIOS = {
    "carousel": ScenarioSpec(motion="carousel", yaw_rate_deg_s=6.0, grade="tactical", latitude_deg=40.0, duration_s=600.0),
    "random-yaw": ScenarioSpec(motion="random-yaw", bandwidth=5.0, grade="tactical", latitude_deg=40.0, duration_s=600.0),
    "static-nav": ScenarioSpec(motion="static", grade="navigation", latitude_deg=40.0, duration_s=600.0),
}


# --- fast tests ------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def _record(motion="carousel", grade="tactical", duration_s=300.0, heading_deg=30.0, axes="xyz", seed=1):
    spec = ScenarioSpec(motion=motion, grade=grade, latitude_deg=40.0, duration_s=duration_s, heading_deg=heading_deg, gyro_axes=axes)
    return generate(spec, seed=seed)


def _assert_valid(e, m):
    assert len(e) == m
    for name in ("heading", "initial_heading"):
        v = getattr(e, name)
        assert np.all(np.isfinite(v)) and np.all((v > -np.pi) & (v <= np.pi)), (name, v)
    for name in ("heading_sigma", "initial_heading_sigma", "gyro_bias_sigma"):
        v = getattr(e, name)
        assert not np.any(np.isnan(v)) and np.all(v > 0), (name, v)
    assert np.all(np.isfinite(e.gyro_bias))
    assert np.all(np.diff(e.wall_time) >= 0)


@pytest.mark.parametrize("name", FILTERS)
def test_registered_with_the_contract(name):
    cls = registry.load(name)
    assert cls.name == name and re.fullmatch(r"\d+\.\d+", cls.version)
    assert tuple(cls.models) == ("spatial", "planar")
    assert cls.online is (name != "ekf-rts")
    assert cls.summary and "\n" not in cls.summary
    check_contract(cls())
    p = cls().get_params()
    for k, v in {
        "model": "auto",
        "compensation": "exact",
        "bin_s": 1.0,
        "initial_heading_deg": None,
        "initial_heading_sigma_deg": None,
        "process_noise_scale": 1.0,
    }.items():
        assert p[k] == v, (k, p[k])


@pytest.mark.parametrize("axes", ["xyz", "xz"])
@pytest.mark.parametrize("name", FILTERS)
@pytest.mark.parametrize("sigma", [5.0, None])
def test_180_degree_initial_error_stays_finite(name, axes, sigma):
    rec, tr = _record(duration_s=120.0, heading_deg=179.0, axes=axes)
    e = make(name, initial_heading_deg=-1.0, initial_heading_sigma_deg=sigma).align(rec, tr.latitude, tr.sensor, [5.0, 60.0, 120.0])
    _assert_valid(e, 3)


@pytest.mark.parametrize("motion", ["static", "carousel", "random-yaw"])
@pytest.mark.parametrize("name", FILTERS)
def test_consumer_grade_stays_finite(name, motion):
    rec, tr = _record(motion=motion, grade="consumer", duration_s=120.0)
    for kw in ({}, {"initial_heading_deg": 0.0, "initial_heading_sigma_deg": 5.0}, {"compensation": "zeroth", "bin_s": 5.0}):
        _assert_valid(make(name, **kw).align(rec, tr.latitude, tr.sensor, [1.0, 60.0, 120.0]), 3)


@pytest.mark.parametrize("name", FILTERS)
def test_planar_model_converges(name):
    rec, tr = _record(axes="xz", seed=3)
    assert rec.gyro_axes == (True, False, True)
    bound = heading_bound(tr, model="planar").initial[-1]
    e = make(name, initial_heading_deg=float(np.degrees(tr.heading0)) + 3.0, initial_heading_sigma_deg=5.0).align(rec, tr.latitude, tr.sensor)
    assert e.info["model"] == "planar"
    _assert_valid(e, 1)
    assert abs(ang_err(e.initial_heading[-1], tr.heading0)) < 5.0 * bound
    assert np.isinf(e.gyro_bias_sigma[-1, 1])  # no y gyro
    # the planar model can also be forced on a three-gyro record (it then ignores the y gyro)
    rec3, tr3 = _record(seed=3)
    e3 = make(name, model="planar", initial_heading_deg=float(np.degrees(tr3.heading0)), initial_heading_sigma_deg=5.0).align(rec3, tr3.latitude, tr3.sensor)
    assert e3.info["model"] == "planar"


@pytest.mark.parametrize("name", FILTERS)
def test_spatial_converges_from_an_aided_heading(name):
    rec, tr = _record(seed=4)
    bound = heading_bound(tr, eval_times=[100.0, 300.0])
    e = make(name, initial_heading_deg=float(np.degrees(tr.heading0)) - 3.0, initial_heading_sigma_deg=5.0).align(rec, tr.latitude, tr.sensor, [100.0, 300.0])
    assert np.all(np.abs(ang_err(e.initial_heading, tr.heading0)) < 4.0 * bound.initial)
    assert np.all(np.abs(ang_err(e.heading, tr.heading_at(e.times))) < 4.0 * bound.current)
    # the reported σ is the bound's (same model, same noise: the filter is efficient here)
    assert np.all(np.abs(e.initial_heading_sigma / bound.initial - 1.0) < 0.15)
    # whitened levelling residuals: normalised innovations squared per dimension near 1
    assert 0.7 < e.info["nis_per_dof"] < 1.3, e.info


@pytest.mark.parametrize("name", FILTERS)
def test_deterministic(name):
    rec, tr = _record(motion="random-yaw", duration_s=120.0, seed=5)
    a = make(name).align(rec, tr.latitude, tr.sensor, [60.0, 120.0])
    b = make(name).align(rec, tr.latitude, tr.sensor, [60.0, 120.0])
    for k in ("heading", "heading_sigma", "initial_heading", "initial_heading_sigma", "gyro_bias", "gyro_bias_sigma"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k


def test_rts_initial_heading_no_worse_than_the_filter():
    """ekf-rts smooths the initial heading over each prefix; the EKF's stochastic clone is a fixed-point
    smoother of the same linearisation, so the two agree to rounding (and RTS is never worse)."""
    e_ekf, e_rts = [], []
    for motion, seed in (("carousel", 6), ("random-yaw", 7), ("static", 8), ("carousel", 9)):
        rec, tr = _record(motion=motion, seed=seed)
        kw = {"initial_heading_deg": float(np.degrees(tr.heading0)) + 4.0, "initial_heading_sigma_deg": 5.0}
        a = make("ekf", **kw).align(rec, tr.latitude, tr.sensor, [100.0, 300.0])
        b = make("ekf-rts", **kw).align(rec, tr.latitude, tr.sensor, [100.0, 300.0])
        e_ekf.append(np.abs(ang_err(a.initial_heading, tr.heading0)))
        e_rts.append(np.abs(ang_err(b.initial_heading, tr.heading0)))
        assert np.all(np.abs(ang_err(a.initial_heading, b.initial_heading)) < 1e-7)
        assert np.allclose(a.initial_heading_sigma, b.initial_heading_sigma, rtol=1e-5)
        assert np.array_equal(a.heading, b.heading)  # at the last node smoothing changes nothing
    assert np.mean(e_rts) <= np.mean(e_ekf) + 1e-8


def test_heading_hypotheses():
    rec, tr = _record(duration_s=120.0, seed=10)
    unknown = make("ekf").align(rec, tr.latitude, tr.sensor)
    assert unknown.info["heading_hypotheses"] == 8
    aided = make("ekf", initial_heading_deg=30.0, initial_heading_sigma_deg=5.0).align(rec, tr.latitude, tr.sensor)
    assert aided.info["heading_hypotheses"] == 1
    single = make("ekf", heading_hypotheses=1).align(rec, tr.latitude, tr.sensor)
    assert single.info["heading_hypotheses"] == 1
    with pytest.raises(ValueError):
        make("ekf", heading_hypotheses=0).align(rec, tr.latitude, tr.sensor)


def test_prior_helpers():
    from northbench.estimators.filter_bank import heading_hypotheses, mixture_report, resolve_initial_heading
    from northbench.scenarios.geometry import UNIFORM_HEADING_SIGMA as UNKNOWN_HEADING_SIGMA

    assert resolve_initial_heading(None, None) == (0.0, UNKNOWN_HEADING_SIGMA)
    assert np.isclose(np.degrees(UNKNOWN_HEADING_SIGMA), 103.923, atol=1e-3)
    psi, s = resolve_initial_heading(190.0, 5.0)
    assert np.isclose(psi, np.radians(-170.0)) and np.isclose(s, np.radians(5.0))
    with pytest.raises(ValueError):
        resolve_initial_heading(0.0, 0.0)
    hyps = heading_hypotheses(0.0, UNKNOWN_HEADING_SIGMA, 8)
    assert len(hyps) == 8 and all(w == 0.0 for *_, w in hyps)
    narrow = heading_hypotheses(0.3, np.radians(40.0), 8)  # a wide Gaussian prior: weighted components
    assert 1 < len(narrow) <= 8 and max(narrow, key=lambda h: h[2])[0] == pytest.approx(0.3)
    # the mixture's σ includes the spread of the components
    rows = [(0.1, 0.01, 0.1, 0.01, np.zeros(3), np.ones(3)), (-0.1, 0.01, -0.1, 0.01, np.zeros(3), np.ones(3))]
    h, s, h0, s0, b, bs = mixture_report(rows, [0.0, 0.0])
    assert abs(h) < 1e-12 and np.isclose(s, np.hypot(0.1, 0.01))


def test_eval_times_and_options():
    rec, tr = _record(duration_s=120.0, seed=11)
    times = np.arange(5.0, 121.0, 5.0)
    for name in FILTERS:
        e = make(name, initial_heading_deg=30.0, initial_heading_sigma_deg=10.0).align(rec, tr.latitude, tr.sensor, times)
        _assert_valid(e, times.size)
        assert np.all(np.diff(e.initial_heading_sigma) <= 1e-12)  # information only grows
    base = make("ekf", initial_heading_deg=30.0, initial_heading_sigma_deg=5.0).align(rec, tr.latitude, tr.sensor)
    baked = make("ekf", initial_heading_deg=30.0, initial_heading_sigma_deg=5.0, process_noise_scale=10.0).align(rec, tr.latitude, tr.sensor)
    assert baked.heading_sigma[-1] > base.heading_sigma[-1]
    z = make("ukf", compensation="zeroth", initial_heading_deg=30.0, initial_heading_sigma_deg=5.0).align(rec, tr.latitude, tr.sensor)
    _assert_valid(z, 1)
    for bad in ({"compensation": "first"}, {"process_noise_scale": 0.0}, {"bin_s": -1.0}):
        with pytest.raises(ValueError):
            make("ekf", **bad).align(rec, tr.latitude, tr.sensor)
    with pytest.raises(ValueError):
        make("ukf", alpha=2.0).align(rec, tr.latitude, tr.sensor)


# --- Monte Carlo (slow) ---------------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def _mc(key: str, aided: bool = True, runs: int = 50):
    known = 5.0 if aided and key != "static-nav" else None
    return monte_carlo(SCENARIOS[key], FILTERS, runs, known)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ekf", "ukf", "ekf-rts"])
@pytest.mark.parametrize("key", ["carousel", "random-yaw"])
def test_aided_heading_reaches_the_bound(key, name):
    """Tactical, 10 min, 50 runs of random true heading, given the heading within 5°: RMS ≤ 2 × mean CRLB,
    and an honest σ (initial-heading NEES near 1)."""
    s = summary(_mc(key), name)
    assert s["ratio"] <= 2.0, s
    assert 0.5 <= s["nees0"] <= 2.0, s


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ekf", "ukf", "ekf-rts"])
@pytest.mark.parametrize("key", ["carousel", "random-yaw"])
def test_unknown_heading_reaches_the_bound(key, name):
    """The same records from an unknown initial heading (the default): the Gaussian sum of heading
    hypotheses keeps the filters at the bound (a single filter from 0°, heading_hypotheses=1, measured 2.2× and 10.5×, NEES 4.9 and 110)."""
    s = summary(_mc(key, aided=False), name)
    assert s["ratio"] <= 2.0, s
    assert 0.5 <= s["nees0"] <= 2.0, s


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ekf", "ukf", "ekf-rts"])
def test_static_navigation_grade_gyrocompass_from_unknown_heading(name):
    spec = SCENARIOS["static-nav"]
    s = summary(_mc("static-nav"), name)
    assert np.radians(s["rms0_deg"]) <= 2.0 * static_sigma(spec), (s, np.degrees(static_sigma(spec)))
    assert 0.5 <= s["nees0"] <= 2.0, s


if __name__ == "__main__":  # pragma: no cover - a report, not a test
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 50
    names = sys.argv[2].split(",") if len(sys.argv) > 2 else list(FILTERS)
    which = sys.argv[3].split(",") if len(sys.argv) > 3 else list(SCENARIOS)
    for key in which:
        spec = SCENARIOS[key]
        for known in ([None] if key == "static-nav" else [5.0, None]):
            mc = monte_carlo(spec, names, runs, known)
            ref = static_sigma(spec) if key == "static-nav" else None
            for n in names:
                s = summary(mc, n)
                start = "unknown" if known is None or n not in FILTERS else f"±{known:g}°"
                extra = f"  static σ {np.degrees(ref):.4f}° → RMS/σ {np.radians(s['rms0_deg']) / ref:.3f}" if ref else ""
                print(
                    f"{key:11s} {n:8s} {start:8s} runs {runs}: initial-heading RMS {s['rms0_deg']:.4f}° CRLB {s['crlb_deg']:.4f}° "
                    f"ratio {s['ratio']:.3f}  NEES(initial) {s['nees0']:.2f} NEES(final) {s['nees']:.2f} "
                    f"max|err| {s['max_err0_deg']:.3f}°  median wall {s['wall_s']:.3f} s{extra}",
                    flush=True,
                )
