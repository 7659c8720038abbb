"""Conformance kit: reusable checks that judge an estimator's behaviour, not only its shape.

Modelled on scikit-learn's ``check_estimator`` / ``parametrize_with_checks``. In a plug-in's tests::

    from northbench.estimators.checks import parametrize_with_checks

    @parametrize_with_checks([MyEstimator()])
    def test_conformance(estimator, check):
        check(estimator)

``check_estimator(est)`` runs them all and raises ``AssertionError`` naming the failed check.

The checks:

- ``check_contract``: class attributes (name, version, models, summary, family, takes_aid, assumes,
  param_constraints), keyword-only hyper-parameters with defaults (an estimator without ``__init__``
  has none), ``get_params``/``set_params`` round trip, declared tags known.
- ``check_output_shapes_and_ranges``: one row per evaluation time, heading in (−π, π], σ > 0, no NaN.
- ``check_early_evaluation``: a valid answer 3 s into a record as well (inside the first bin of a
  coarse search, before a static window fills): a σ may say the heading is unknown, an error may not.
- ``check_determinism``: two fresh instances, the same answers.
- ``check_instance_reuse``: one instance aligned on several different records answers as fresh
  instances do (no state leaks from one call into the next).
- ``check_accuracy_and_honesty_rotating`` / ``_static``: a batch of records with random true headings
  over the whole circle at latitudes in both hemispheres (``LATITUDES``), tactical 6°/s carousel and
  navigation-grade static. Each run's initial-heading error must lie within ``K_ERR`` × its bound;
  the normalised errors (err/σ)² of the batch, initial and current heading, must have a mean inside
  the two-sided χ² band at ``NEES_LEVEL`` (over- and under-confidence both fail); the reported σ must
  not claim more than the bound allows (mean σ/bound ≥ ``MIN_SIGMA_OVER_BOUND``). The bound is the one
  of what the estimator is given and assumes: the aided bound for an estimator that takes an aid,
  the known-rotation bound for one that assumes a static platform.
- ``check_heading_equivariance``: the same motion and noise started Δ further round gives an answer
  Δ further round, within ``K_ERR`` bounds.
- ``check_large_initial_error``: a 180° wrong aid gives valid output (no NaN, no exception).
- ``check_unsupported_input``: a clear one-line ``UnsupportedInput`` on gyro axes it cannot use and
  near a pole.
- ``check_streaming`` (an estimator with a follower, estimators.streaming): a record pushed in
  irregular chunks answers, at several moments, as a batch run on the same prefix — heading and initial
  heading within ``STREAM_TOL_SIGMA`` of the batch σ, σ within that fraction of itself — at a data time
  on a bin node inside what was pushed.

An estimator that takes an aid (``takes_aid``) is given truth + N(0, ``AIDED_SIGMA_DEG``²) with that σ
declared, as an aided alignment would be; all others get nothing. Declared expected failures
(``Estimator.expected_failures``: "rotating", "static", "single-gyro") must really fail; the check
then reports an expected failure, not an error. The records are drawn from fixed seeds, so a verdict is
reproducible; the tolerances are set so that an efficient, honest estimator fails a check with
probability below 1e-3.
"""

from __future__ import annotations

import functools
import inspect

import numpy as np

from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios.crlb import heading_bound
from northbench.scenarios.geometry import wrap_angle

from .base import ASSUMPTIONS, FAMILIES, MODELS, Estimate, Estimator, UnsupportedInput

K_ERR = 5.0  # one run of an efficient estimator exceeds 5 bounds with probability 6e-7
NEES_LEVEL = 0.999  # two-sided band of the batch's mean NEES
MIN_SIGMA_OVER_BOUND = 0.7  # a reported σ well below the bound claims information the data do not hold
AIDED_SIGMA_DEG = 5.0
LATITUDES = (-35.0, 10.0, 60.0)
HEADINGS_PER_LATITUDE = 2
KIT_SEED = 20261215
SCENARIO_TAGS = {"rotating", "single-gyro", "static"}
STREAM_TOL_SIGMA = 0.01  # a streamed answer against the batch answer on the same prefix, in batch σ


class ExpectedFailure(Exception):
    """Raised by a check when the estimator fails a case it declared in ``expected_failures``."""


# --- data ----------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=64)
def _scenario(motion: str, seed: int, heading_deg: float | None = 30.0, duration_s: float = 300.0, axes: str = "xyz", grade: str = "tactical", latitude_deg: float = 40.0):
    spec = ScenarioSpec(motion=motion, grade=grade, latitude_deg=latitude_deg, heading_deg=heading_deg, duration_s=duration_s, gyro_axes=axes)
    return generate(spec, seed)


@functools.lru_cache(maxsize=128)
def _bound(motion, seed, heading_deg, duration_s, axes, grade, latitude_deg, rotation):
    _, tr = _scenario(motion, seed, heading_deg, duration_s, axes, grade, latitude_deg)
    model = "spatial" if axes == "xyz" else "planar"
    b = heading_bound(tr, model=model, rotation=rotation)
    return float(b.initial[-1]), float(b.current[-1])


def _axes(estimator) -> str:
    return "xyz" if "spatial" in estimator.models else "xz"


def _batch(kind: str) -> list[dict]:
    """The kit's records of one kind: random true headings at each of LATITUDES (fixed seeds)."""
    rng = np.random.Generator(np.random.PCG64(KIT_SEED + (0 if kind == "rotating" else 1)))
    out = []
    for i, lat in enumerate(LATITUDES):
        for j in range(HEADINGS_PER_LATITUDE):
            h = float(np.round(rng.uniform(-180.0, 180.0), 3))
            if kind == "rotating":
                out.append(dict(motion="carousel", seed=100 + 10 * i + j, heading_deg=h, duration_s=300.0, grade="tactical", latitude_deg=lat))
            else:
                out.append(dict(motion="static", seed=200 + 10 * i + j, heading_deg=h, duration_s=120.0, grade="navigation", latitude_deg=lat))
    return out


def _fresh(estimator: Estimator, **params) -> Estimator:
    p = estimator.get_params()
    p.update({k: v for k, v in params.items() if k in p})
    return type(estimator)(**p)


def _aid_offset_deg(case: dict) -> float:
    """A reproducible N(0, AIDED_SIGMA_DEG²) offset for a case (the same whichever check draws it)."""
    ss = np.random.SeedSequence([KIT_SEED, case["seed"], int(abs(case.get("heading_deg") or 0) * 1000)])
    return float(np.random.Generator(np.random.PCG64(ss)).standard_normal() * AIDED_SIGMA_DEG)


def _instance_for(estimator: Estimator, truth, case: dict) -> Estimator:
    """A fresh instance, aided with truth + N(0, σ²) and σ declared when it takes an aid."""
    if not estimator.takes_aid:
        return _fresh(estimator)
    return _fresh(estimator, initial_heading_deg=float(np.degrees(truth.heading0) + _aid_offset_deg(case)), initial_heading_sigma_deg=AIDED_SIGMA_DEG)


def _judged_bounds(estimator: Estimator, case: dict) -> tuple[float, float]:
    """(initial, current) bound (rad) of what the estimator is given and assumes."""
    rotation = "known" if "static" in estimator.assumes else "gyro"
    b0, b1 = _bound(case["motion"], case["seed"], case["heading_deg"], case["duration_s"], _axes(estimator), case["grade"], case["latitude_deg"], rotation)
    if estimator.takes_aid:
        s = np.radians(AIDED_SIGMA_DEG)
        b0 = float(1.0 / np.sqrt(1.0 / b0**2 + 1.0 / s**2))
    return b0, b1


def _run(estimator: Estimator, case: dict, times=None, instance=None):
    rec, tr = _scenario(case["motion"], case["seed"], case["heading_deg"], case["duration_s"], _axes(estimator), case["grade"], case["latitude_deg"])
    est = (instance or _instance_for(estimator, tr, case)).align(rec, tr.latitude, tr.sensor, times)
    return est, tr


def _where(case: dict) -> str:
    return f"{case['motion']} {case['grade']} at {case['latitude_deg']:g} deg latitude, true heading {case['heading_deg']:g} deg"


def _assert_valid(est: Estimate, m: int, who: str):
    assert isinstance(est, Estimate), f"{who}: align() must return an Estimate"
    assert len(est) == m, f"{who}: {len(est)} rows for {m} evaluation times"
    for name in ("heading", "initial_heading"):
        v = getattr(est, name)
        assert np.all(np.isfinite(v)), f"{who}: {name} has non-finite values {v}"
        assert np.all((v > -np.pi) & (v <= np.pi)), f"{who}: {name} outside (-pi, pi]: {v}"
    for name in ("heading_sigma", "initial_heading_sigma"):
        v = getattr(est, name)
        assert not np.any(np.isnan(v)), f"{who}: {name} is NaN"
        assert np.all(v > 0), f"{who}: {name} must be positive (inf when unknown), got {v}"
    assert np.all(np.isfinite(est.gyro_bias)), f"{who}: gyro_bias non-finite"
    assert not np.any(np.isnan(est.gyro_bias_sigma)) and np.all(est.gyro_bias_sigma > 0), f"{who}: gyro_bias_sigma must be > 0"
    assert np.all(np.diff(est.wall_time) >= 0) and np.all(est.wall_time >= 0), f"{who}: wall_time must be non-negative and non-decreasing"


def _answers(est: Estimate) -> np.ndarray:
    return np.concatenate([est.heading, est.heading_sigma, est.initial_heading, est.initial_heading_sigma, est.gyro_bias.ravel(), est.gyro_bias_sigma.ravel()])


def nees_band(n: int, level: float = NEES_LEVEL) -> tuple[float, float]:
    """Two-sided band of the mean of n consistent 1-dof NEES values."""
    from scipy.stats import chi2

    a = (1.0 - level) / 2.0
    return float(chi2.ppf(a, n) / n), float(chi2.ppf(1 - a, n) / n)


# --- the checks ----------------------------------------------------------------------------------
def check_contract(estimator: Estimator):
    cls = type(estimator)
    assert isinstance(cls.name, str) and cls.name, "an estimator needs a non-empty class attribute `name`"
    assert isinstance(cls.version, str) and cls.version, "an estimator needs a `version` string"
    assert cls.models and set(cls.models) <= set(MODELS), f"`models` must be a non-empty subset of {MODELS}"
    assert isinstance(cls.summary, str) and cls.summary and "\n" not in cls.summary, "`summary` must be one line"
    assert cls.family in FAMILIES, f"`family` must be one of {FAMILIES}, got {cls.family!r}"
    assert isinstance(cls.takes_aid, bool), "`takes_aid` must be True or False"
    assert set(cls.assumes) <= set(ASSUMPTIONS), f"`assumes` must be a subset of {ASSUMPTIONS}, got {cls.assumes!r}"
    if cls.__init__ is not object.__init__:
        for p in list(inspect.signature(cls.__init__).parameters.values())[1:]:
            assert p.kind == p.KEYWORD_ONLY, f"hyper-parameter {p.name!r} must be keyword-only (def __init__(self, *, ...))"
            assert p.default is not p.empty, f"hyper-parameter {p.name!r} needs a default"
    params = estimator.get_params()
    if cls.takes_aid:
        missing = [p for p in ("initial_heading_deg", "initial_heading_sigma_deg") if p not in params]
        assert not missing, f"`takes_aid` is True but there is no hyper-parameter {' or '.join(missing)}"
    unknown = set(cls.param_constraints) - set(params)
    assert not unknown, f"param_constraints name no hyper-parameter: {sorted(unknown)}"
    bad = cls.check_params(params)
    assert bad is None, f"the current hyper-parameters violate the declared constraints: {bad}"
    clone = cls(**params)
    assert clone.get_params() == params, "get_params() must return exactly the constructor's arguments"
    for tag in cls.expected_failures:
        assert tag in SCENARIO_TAGS, f"expected_failures tag {tag!r} unknown (known: {sorted(SCENARIO_TAGS)})"


SHORT_CAROUSEL = dict(motion="carousel", seed=11, heading_deg=30.0, duration_s=120.0, grade="tactical", latitude_deg=40.0)  # the 2-min record of the output checks


def check_output_shapes_and_ranges(estimator: Estimator):
    times = [30.0, 60.0, 120.0]
    est, _ = _run(estimator, SHORT_CAROUSEL, times)
    _assert_valid(est, len(times), estimator.name)
    assert np.allclose(est.times, times), "Estimate.times must be the evaluation times"


def check_early_evaluation(estimator: Estimator):
    times = [3.0, 120.0]
    est, _ = _run(estimator, SHORT_CAROUSEL, times)
    _assert_valid(est, len(times), f"{estimator.name} at 3 s")


def check_determinism(estimator: Estimator):
    case = dict(motion="carousel", seed=12, heading_deg=-70.0, duration_s=120.0, grade="tactical", latitude_deg=40.0)
    a, _ = _run(estimator, case, [60.0, 120.0])
    b, _ = _run(estimator, case, [60.0, 120.0])
    for name in ("heading", "heading_sigma", "initial_heading", "initial_heading_sigma", "gyro_bias", "gyro_bias_sigma"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), f"{estimator.name}: {name} differs between two identical runs"


def check_instance_reuse(estimator: Estimator):
    cases = [
        dict(motion="carousel", seed=21, heading_deg=120.0, duration_s=120.0, grade="tactical", latitude_deg=-35.0),
        dict(motion="carousel", seed=22, heading_deg=-45.0, duration_s=120.0, grade="tactical", latitude_deg=60.0),
    ]
    one = _fresh(estimator)
    for case in cases + cases[:1]:
        rec, tr = _scenario(case["motion"], case["seed"], case["heading_deg"], case["duration_s"], _axes(estimator), case["grade"], case["latitude_deg"])
        if estimator.takes_aid:
            one.set_params(initial_heading_deg=float(np.degrees(tr.heading0) + _aid_offset_deg(case)), initial_heading_sigma_deg=AIDED_SIGMA_DEG)
        reused = one.align(rec, tr.latitude, tr.sensor, [60.0, 120.0])
        fresh, _ = _run(estimator, case, [60.0, 120.0])
        assert np.allclose(_answers(reused), _answers(fresh), rtol=1e-9, atol=1e-12, equal_nan=True), (
            f"{estimator.name}: one instance reused on a second record ({_where(case)}) answers differently from a fresh instance"
        )


def _accuracy_and_honesty(estimator: Estimator, kind: str):
    tag = "rotating" if kind == "rotating" else "static"
    cases = _batch(kind)
    z0, z1, s_over_b, worst = [], [], [], None
    for case in cases:
        est, tr = _run(estimator, case)
        b0, b1 = _judged_bounds(estimator, case)
        e0 = float(wrap_angle(est.initial_heading[-1] - tr.heading0))
        e1 = float(wrap_angle(est.heading[-1] - tr.heading_end))
        if abs(e0) > K_ERR * b0:
            worst = worst or (case, e0, b0)
        z0.append((e0 / est.initial_heading_sigma[-1]) ** 2)
        z1.append((e1 / est.heading_sigma[-1]) ** 2)
        s_over_b.append(est.initial_heading_sigma[-1] / b0)
    if tag in estimator.expected_failures:
        if worst is None:
            raise AssertionError(f"{estimator.name} declares {tag!r} as an expected failure but was within {K_ERR:g} bounds on every {kind} record")
        raise ExpectedFailure(estimator.expected_failures[tag])
    if worst is not None:
        case, e0, b0 = worst
        raise AssertionError(f"{estimator.name}: initial heading error {np.degrees(e0):.3f} deg > {K_ERR:g} x bound {np.degrees(b0):.3f} deg ({_where(case)})")
    lo, hi = nees_band(len(cases))
    for which, z in (("initial heading", z0), ("heading", z1)):
        m = float(np.mean(z))
        assert lo <= m <= hi, (
            f"{estimator.name}: mean NEES of the {which} {m:.3g} over {len(z)} {kind} records is outside its {NEES_LEVEL:.1%} band [{lo:.3g}, {hi:.3g}]"
            f" ({'overconfident: sigma too small' if m > hi else 'underconfident: sigma too large'})"
        )
    r = float(np.mean(s_over_b))
    assert r >= MIN_SIGMA_OVER_BOUND, f"{estimator.name}: reported sigma is {r:.3g} x the bound on {kind} records (< {MIN_SIGMA_OVER_BOUND:g}): it claims information the data do not hold"


def check_accuracy_and_honesty_rotating(estimator: Estimator):
    _accuracy_and_honesty(estimator, "rotating")


def check_accuracy_and_honesty_static(estimator: Estimator):
    _accuracy_and_honesty(estimator, "static")


def check_heading_equivariance(estimator: Estimator):
    kind = "static" if "rotating" in estimator.expected_failures else "rotating"
    base = _batch(kind)[2]  # 10 deg latitude
    delta = 137.0
    turned = dict(base, heading_deg=float(base["heading_deg"] + delta))
    a, _ = _run(estimator, base)
    b, _ = _run(estimator, turned)
    ba = _judged_bounds(estimator, base)[0]
    bb = _judged_bounds(estimator, turned)[0]
    d = float(wrap_angle(b.initial_heading[-1] - a.initial_heading[-1] - np.radians(delta)))
    tol = K_ERR * float(np.hypot(ba, bb))
    assert abs(d) <= tol, (
        f"{estimator.name}: the same {kind} record started {delta:g} deg further round answers {np.degrees(d):+.3f} deg off the turned answer"
        f" (tolerance {np.degrees(tol):.3f} deg)"
    )


def check_large_initial_error(estimator: Estimator):
    rec, tr = _scenario("carousel", 14, 179.0, 120.0, _axes(estimator))
    inst = _fresh(estimator)
    if estimator.takes_aid:
        inst = _fresh(estimator, initial_heading_deg=float(np.degrees(tr.heading0) + 180.0), initial_heading_sigma_deg=180.0 / np.sqrt(3.0))
    est = inst.align(rec, tr.latitude, tr.sensor, [60.0, 120.0])
    _assert_valid(est, 2, f"{estimator.name} (180 deg initial error)")


def check_unsupported_input(estimator: Estimator):
    rec, tr = _scenario("carousel", 15, 30.0, 60.0, "xz" if "spatial" in estimator.models else "y")
    try:
        _fresh(estimator).align(rec, tr.latitude, tr.sensor)
    except UnsupportedInput as e:
        assert str(e) and "\n" not in str(e), "UnsupportedInput needs a one-line message"
    else:
        if not ("planar" in estimator.models and rec.gyro_axes[0] and rec.gyro_axes[2]):
            raise AssertionError(f"{estimator.name} accepted a record with gyro axes {rec.gyro_axes} it cannot use")
    try:
        _fresh(estimator).align(rec, np.radians(89.5), tr.sensor)
    except UnsupportedInput:
        pass
    else:
        raise AssertionError(f"{estimator.name} accepted latitude 89.5 deg (heading unobservable near a pole)")


def check_streaming(estimator: Estimator):
    from northbench.scenarios.record import ImuRecord

    from .streaming import make_follower

    case = {"motion": "carousel", "seed": 16, "heading_deg": -100.0, "duration_s": 180.0, "grade": "tactical", "latitude_deg": 40.0}
    rec, tr = _scenario(case["motion"], case["seed"], case["heading_deg"], case["duration_s"], _axes(estimator), case["grade"], case["latitude_deg"])

    def part(a, b):
        return ImuRecord(rec.time[a:b], rec.gyro[a:b], rec.accel[a:b], rec.gyro_axes, rec.accel_axes, dict(rec.meta))

    who = f"{estimator.name} streamed"
    rng = np.random.Generator(np.random.PCG64(KIT_SEED + 2))
    i = rec.n // 12
    f = make_follower(_instance_for(estimator, tr, case), tr.latitude, tr.sensor, part(0, i))
    checks = {rec.n // 3, rec.n // 2, rec.n}
    compared = 0
    while i < rec.n:
        j = min(rec.n, i + int(rng.integers(1, rec.n // 20)))
        f.push(part(i, j))
        if any(i < c <= j for c in checks):
            snap = f.snapshot()
            assert snap is not None, f"{who}: no answer after {rec.time[j - 1] - rec.time[0]:.1f} s of data"
            assert rec.time[0] < snap.time <= rec.time[j - 1] + 1e-9, f"{who}: answer at t={snap.time} outside the data pushed"
            bin_s = f.estimator.get_params().get("bin_s") if hasattr(f, "estimator") else None
            if isinstance(bin_s, (int, float)):  # the answer is at the last complete bin node, not an older one
                assert rec.time[j - 1] - snap.time < bin_s + 1e-9, f"{who}: answer at t={snap.time:.6g} s lags the data pushed (to {rec.time[j - 1]:.6g} s) by more than a bin"
            k = int(np.searchsorted(rec.time, snap.time + 1e-9))
            b = _instance_for(estimator, tr, case).align(part(0, k), tr.latitude, tr.sensor)
            for what, x, y, s in (("heading", snap.heading, b.heading[-1], b.heading_sigma[-1]),
                                  ("initial heading", snap.initial_heading, b.initial_heading[-1], b.initial_heading_sigma[-1])):
                d = abs(float(wrap_angle(x - y)))
                assert d <= STREAM_TOL_SIGMA * s, f"{who}: {what} at t={snap.time:.6g} s differs from the batch run on the same prefix by {np.degrees(d):.3g} deg ({d / s:.3g} sigma)"
            for what, x, y in (("heading_sigma", snap.heading_sigma, b.heading_sigma[-1]), ("initial_heading_sigma", snap.initial_heading_sigma, b.initial_heading_sigma[-1])):
                assert abs(x - y) <= STREAM_TOL_SIGMA * y, f"{who}: {what} {x:.6g} against {y:.6g} rad in the batch run on the same prefix"
            compared += 1
        i = j
    assert compared == len(checks), f"{who}: compared {compared} of {len(checks)} moments"


ALL_CHECKS = [
    check_contract,
    check_output_shapes_and_ranges,
    check_early_evaluation,
    check_determinism,
    check_instance_reuse,
    check_accuracy_and_honesty_rotating,
    check_accuracy_and_honesty_static,
    check_heading_equivariance,
    check_large_initial_error,
    check_unsupported_input,
]


def all_checks(estimator: Estimator):
    """The checks applicable to ``estimator`` (``check_streaming`` to those with a follower)."""
    from .streaming import streamable

    return list(ALL_CHECKS) + ([check_streaming] if streamable(estimator) is None else [])


def check_estimator(estimator: Estimator) -> dict[str, str]:
    """Run every check; raise AssertionError naming the first that fails.

    Returns {check: "passed" | "expected failure: …"}.
    """
    out = {}
    for check in all_checks(estimator):
        try:
            check(estimator)
            out[check.__name__] = "passed"
        except ExpectedFailure as e:
            out[check.__name__] = f"expected failure: {e}"
        except AssertionError as e:
            raise AssertionError(f"{check.__name__}: {e}") from None
    return out


def parametrize_with_checks(estimators):
    """pytest decorator: one test per (estimator, check), ids 'name-check_name'; declared failures xfail."""
    import pytest

    params, ids = [], []
    for est in estimators:
        for check in all_checks(est):
            params.append((est, _xfail_wrapper(check)))
            ids.append(f"{est.name}-{check.__name__}")
    return pytest.mark.parametrize("estimator, check", params, ids=ids)


def _xfail_wrapper(check):
    @functools.wraps(check)
    def run(estimator):
        import pytest

        try:
            check(estimator)
        except ExpectedFailure as e:
            pytest.xfail(str(e))

    return run
