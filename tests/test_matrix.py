"""Monte Carlo rows of the scenario matrix (tests/matrix.py). Slow: run with `pytest -m slow`."""

import numpy as np
import pytest

from northbench.estimators import registry
from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios.crlb import heading_bound
from northbench.scenarios.earth import OMEGA_IE
from scipy.stats import chi2

from .matrix import ROWS

SEED_ROOT = 20261212


LEVEL = 0.999


def _runs(spec: ScenarioSpec, name: str, params: dict, runs: int):
    """(errors, bounds, sigmas) of the initial heading at the last sample (rad)."""
    errs, bounds, sigmas = [], [], []
    rotation = "known" if "static" in registry.load(name).assumes else "gyro"
    for i in range(runs):
        rec, tr = generate(spec, np.random.SeedSequence(SEED_ROOT, spawn_key=(i,)))
        model = "spatial" if all(rec.gyro_axes) else "planar"
        est = registry.make(name, **params).align(rec, tr.latitude, tr.sensor)
        errs.append(np.angle(np.exp(1j * (est.initial_heading[-1] - tr.heading0))))
        bounds.append(heading_bound(tr, model=model, rotation=rotation).initial[-1])
        sigmas.append(est.initial_heading_sigma[-1])
        assert np.all(np.isfinite(est.initial_heading)) and np.all(est.initial_heading_sigma > 0)
    return np.asarray(errs), np.asarray(bounds), np.asarray(sigmas)


def _two_sided(rid, rms, bound, limit, errs, sigmas):
    n = errs.size
    lower = float(np.sqrt(chi2.ppf((1 - LEVEL) / 2, n) / n))
    ratio = rms / bound
    assert lower <= ratio <= limit, f"{rid}: RMS {np.degrees(rms):.4f} deg = {ratio:.3f} x bound (expected in [{lower:.3f}, {limit}])"
    nees = float(np.mean((errs / sigmas) ** 2))
    lo, hi = chi2.ppf((1 - LEVEL) / 2, n) / n, chi2.ppf(1 - (1 - LEVEL) / 2, n) / n
    assert lo <= nees <= hi, f"{rid}: mean NEES {nees:.3f} over {n} runs outside its {LEVEL:.1%} band [{lo:.3f}, {hi:.3f}]"


def _static_error(spec: ScenarioSpec) -> float:
    s = spec.sensor_model().gyro
    sb2 = np.mean(np.asarray(s.bias_sigma[:2]) ** 2)
    N2 = np.mean(np.asarray(s.noise_density[:2]) ** 2)
    return float(np.sqrt(sb2 + N2 / spec.duration_s) / (OMEGA_IE * np.cos(spec.latitude)))


@pytest.mark.slow
@pytest.mark.parametrize("row", ROWS, ids=[r[0] for r in ROWS])
def test_matrix_row(row):
    rid, scenario, name, params, runs, metric, limit = row
    spec = ScenarioSpec.from_mapping(scenario)
    if metric == "xfail":
        cls = registry.load(name)
        assert limit in cls.expected_failures, f"{name} must declare the expected failure {limit!r}"
        errs, bounds, _ = _runs(spec, name, params, runs)
        rms = np.sqrt(np.mean(errs**2))
        assert rms > 5 * np.sqrt(np.mean(bounds**2)), f"{rid}: declared failure did not fail (RMS {np.degrees(rms):.3f} deg)"
        pytest.xfail(cls.expected_failures[limit])
    errs, bounds, sigmas = _runs(spec, name, params, runs)
    rms = float(np.sqrt(np.mean(errs**2)))
    bound = float(np.sqrt(np.mean(bounds**2)))
    if metric == "rms/crlb":
        _two_sided(rid, rms, bound, limit, errs, sigmas)
    elif metric == "rms/crlb>=":
        ratio = rms / bound
        assert ratio >= limit, f"{rid}: RMS {np.degrees(rms):.4f} deg = {ratio:.3f} x CRLB, expected a visible loss >= {limit}"
    elif metric == "rms/static":
        static = _static_error(spec)
        assert abs(static / bound - 1) < 0.02, f"{rid}: the analytic static error {np.degrees(static):.4f} deg differs from the known-rotation bound {np.degrees(bound):.4f} deg"
        _two_sided(rid, rms, static, limit, errs, sigmas)
    else:  # pragma: no cover
        raise AssertionError(f"unknown metric {metric}")
