"""Conformance kit: reusable checks every estimator (built-in or plug-in) must pass.

Modelled on scikit-learn's ``check_estimator`` / ``parametrize_with_checks``. In a plug-in's tests::

    from estimators.checks import parametrize_with_checks

    @parametrize_with_checks([MyEstimator()])
    def test_conformance(estimator, check):
        check(estimator)

Checks: the contract (attributes, keyword hyper-parameters, get/set_params), output shapes and ranges
(heading in (−π, π], σ > 0, no NaN), determinism, convergence within ``K_CRLB`` × the Cramér–Rao
bound on an easy rotating scenario, no NaN or exception from a 180° initial heading error, a clear
``UnsupportedInput`` on input it cannot handle, and honesty of declared expected failures
(``Estimator.expected_failures``: a declared failure must really fail, and then the convergence
check is an expected failure, not an error).

Estimators that take an initial heading (hyper-parameters ``initial_heading_deg`` and
``initial_heading_sigma_deg``, as the filters do) are given the truth ± 3° with σ = 5° in the
convergence check, as an aided alignment would be; all others get nothing.
"""

from __future__ import annotations

import functools

import numpy as np

from scenarios import ScenarioSpec, generate
from scenarios.crlb import heading_bound

from .base import MODELS, Estimate, Estimator, UnsupportedInput

K_CRLB = 5.0  # one run of an efficient estimator exceeds 5σ with probability 6e-7
AIDED_ERROR_DEG = 3.0
AIDED_SIGMA_DEG = 5.0


class ExpectedFailure(Exception):
    """Raised by a check when the estimator fails a case it declared in ``expected_failures``."""


@functools.lru_cache(maxsize=16)
def _scenario(motion: str, seed: int, heading_deg: float | None = 30.0, duration_s: float = 300.0, axes: str = "xyz", grade: str = "tactical"):
    spec = ScenarioSpec(motion=motion, grade=grade, latitude_deg=40.0, heading_deg=heading_deg, duration_s=duration_s, gyro_axes=axes)
    return generate(spec, seed)


def _record_for(estimator: Estimator, **kw):
    axes = "xyz" if "spatial" in estimator.models else "xz"
    return _scenario(axes=axes, **kw)


def _fresh(estimator: Estimator, **params) -> Estimator:
    p = estimator.get_params()
    p.update({k: v for k, v in params.items() if k in p})
    return type(estimator)(**p)


def _aided(estimator: Estimator, truth_heading_rad: float, error_deg: float) -> Estimator:
    names = estimator.get_params()
    if "initial_heading_deg" in names:
        return _fresh(
            estimator,
            initial_heading_deg=float(np.degrees(truth_heading_rad) + error_deg),
            initial_heading_sigma_deg=AIDED_SIGMA_DEG if abs(error_deg) <= 3 * AIDED_SIGMA_DEG else 180.0 / np.sqrt(3.0),
        )
    return _fresh(estimator)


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


# --- the checks ----------------------------------------------------------------------------------
def check_contract(estimator: Estimator):
    cls = type(estimator)
    assert isinstance(cls.name, str) and cls.name, "an estimator needs a non-empty class attribute `name`"
    assert isinstance(cls.version, str) and cls.version, "an estimator needs a `version` string"
    assert cls.models and set(cls.models) <= set(MODELS), f"`models` must be a non-empty subset of {MODELS}"
    assert isinstance(cls.summary, str) and cls.summary and "\n" not in cls.summary, "`summary` must be one line"
    import inspect

    for p in list(inspect.signature(cls.__init__).parameters.values())[1:]:
        assert p.kind == p.KEYWORD_ONLY, f"hyper-parameter {p.name!r} must be keyword-only (def __init__(self, *, ...))"
        assert p.default is not p.empty, f"hyper-parameter {p.name!r} needs a default"
    params = estimator.get_params()
    clone = cls(**params)
    assert clone.get_params() == params, "get_params() must return exactly the constructor's arguments"
    for tag in cls.expected_failures:
        assert tag in SCENARIO_TAGS, f"expected_failures tag {tag!r} unknown (known: {sorted(SCENARIO_TAGS)})"


def check_output_shapes_and_ranges(estimator: Estimator):
    rec, tr = _record_for(estimator, motion="carousel", seed=11, duration_s=120.0)
    times = [30.0, 60.0, 120.0]
    est = _fresh(estimator).align(rec, tr.latitude, tr.sensor, times)
    _assert_valid(est, len(times), estimator.name)
    assert np.allclose(est.times, times), "Estimate.times must be the evaluation times"


def check_determinism(estimator: Estimator):
    rec, tr = _record_for(estimator, motion="carousel", seed=12, duration_s=120.0)
    a = _fresh(estimator).align(rec, tr.latitude, tr.sensor, [60.0, 120.0])
    b = _fresh(estimator).align(rec, tr.latitude, tr.sensor, [60.0, 120.0])
    for name in ("heading", "heading_sigma", "initial_heading", "initial_heading_sigma", "gyro_bias", "gyro_bias_sigma"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), f"{estimator.name}: {name} differs between two identical runs"


def check_convergence_rotating(estimator: Estimator):
    rec, tr = _record_for(estimator, motion="carousel", seed=13, duration_s=300.0)
    model = "spatial" if all(rec.gyro_axes) else "planar"
    bound = heading_bound(tr, model=model).initial[-1]
    est = _aided(estimator, tr.heading0, AIDED_ERROR_DEG).align(rec, tr.latitude, tr.sensor)
    err = abs(np.angle(np.exp(1j * (est.initial_heading[-1] - tr.heading0))))
    ok = err <= K_CRLB * bound
    if "rotating" in estimator.expected_failures:
        if ok:
            raise AssertionError(f"{estimator.name} declares 'rotating' as an expected failure but converged ({np.degrees(err):.3f} deg)")
        raise ExpectedFailure(estimator.expected_failures["rotating"])
    assert ok, f"{estimator.name}: initial heading error {np.degrees(err):.3f} deg > {K_CRLB} x CRLB {np.degrees(bound):.3f} deg on a tactical carousel"


def check_large_initial_error(estimator: Estimator):
    rec, tr = _record_for(estimator, motion="carousel", seed=14, duration_s=120.0, heading_deg=179.0)
    est = _aided(estimator, tr.heading0, 180.0).align(rec, tr.latitude, tr.sensor, [60.0, 120.0])
    _assert_valid(est, 2, f"{estimator.name} (180 deg initial error)")


def check_unsupported_input(estimator: Estimator):
    rec, tr = _scenario(motion="carousel", seed=15, duration_s=60.0, axes="xz" if "spatial" in estimator.models else "y")
    if "planar" in estimator.models and "spatial" not in estimator.models:
        pass  # a record without x and z gyros
    try:
        _fresh(estimator).align(rec, tr.latitude, tr.sensor)
    except UnsupportedInput as e:
        assert str(e) and "\n" not in str(e), "UnsupportedInput needs a one-line message"
    else:
        if "planar" in estimator.models and rec.gyro_axes[0] and rec.gyro_axes[2]:
            pass  # a planar-capable estimator handles a single horizontal gyro
        else:
            raise AssertionError(f"{estimator.name} accepted a record with gyro axes {rec.gyro_axes} it cannot use")
    try:
        _fresh(estimator).align(rec, np.radians(89.5), tr.sensor)
    except UnsupportedInput:
        pass
    else:
        raise AssertionError(f"{estimator.name} accepted latitude 89.5 deg (heading unobservable near a pole)")


SCENARIO_TAGS = {"rotating", "single-gyro", "static"}

ALL_CHECKS = [
    check_contract,
    check_output_shapes_and_ranges,
    check_determinism,
    check_convergence_rotating,
    check_large_initial_error,
    check_unsupported_input,
]


def all_checks(estimator: Estimator):
    """The checks applicable to ``estimator``."""
    return list(ALL_CHECKS)


def check_estimator(estimator: Estimator) -> dict[str, str]:
    """Run every check; raise on the first failure. Returns {check: "passed" | "expected failure: …"}."""
    out = {}
    for check in all_checks(estimator):
        try:
            check(estimator)
            out[check.__name__] = "passed"
        except ExpectedFailure as e:
            out[check.__name__] = f"expected failure: {e}"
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
