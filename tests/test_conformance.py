"""The conformance kit: every built-in passes it, and plug-ins that misbehave are rejected by it."""

import sys

import numpy as np
import pytest

from northbench.estimators import registry
from northbench.estimators.base import EstimateBuilder, Estimator
from northbench.estimators.checks import check_estimator, parametrize_with_checks
from northbench.estimators.lm import LevenbergMarquardt
from northbench.scenarios.earth import OMEGA_IE, level_from_specific_force

BUILTINS = [registry.make(n) for n in registry.BUILTINS]


def test_every_builtin_is_registered():
    assert set(registry.BUILTINS) <= set(registry.names())


@parametrize_with_checks(BUILTINS)
def test_builtin_conforms(estimator, check):
    check(estimator)


# --- plug-ins that must pass ---------------------------------------------------------------------
class RenamedSmoother(LevenbergMarquardt):
    """A built-in under another name: nothing in the kit may depend on the name."""

    name = "my-smoother"


class NoInitCompass(Estimator):
    """A minimal plug-in with no __init__ (no hyper-parameters): static gyrocompass over all data."""

    name = "no-init-compass"
    version = "0.1"
    family = "analytic"
    assumes = ("static",)
    summary = "levelled mean gyro over the whole record"
    expected_failures = {"rotating": "the mean gyro vector is the Earth rate only on a static platform"}

    def _align(self, problem):
        rec, lat = problem.record, problem.latitude
        sb = np.asarray(problem.sensor.gyro.bias_sigma)
        N = np.asarray(problem.sensor.gyro.noise_density)
        out = EstimateBuilder(problem.eval_times)
        for t_end in problem.eval_times:
            sel = rec.time <= t_end
            w, f = rec.gyro[sel].mean(axis=0), rec.accel[sel].mean(axis=0)
            roll, pitch = level_from_specific_force(f)
            cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
            wx = cp * w[0] + sp * sr * w[1] + sp * cr * w[2]
            wy = cr * w[1] - sr * w[2]
            psi = np.arctan2(-wy, wx)
            T = sel.sum() * rec.dt
            sigma = np.sqrt(np.mean(sb[:2] ** 2) + np.mean(N[:2] ** 2) / T) / (OMEGA_IE * np.cos(lat))
            out.add(psi, sigma, psi, sigma, np.zeros(3), np.maximum(sb, 1e-12))
        return out.build()


@pytest.mark.parametrize("plugin", [RenamedSmoother(), NoInitCompass()], ids=["renamed-builtin", "no-init"])
def test_well_behaved_plugins_pass(plugin):
    out = check_estimator(plugin)
    assert all(v == "passed" or v.startswith("expected failure") for v in out.values()), out


# --- plug-ins that must be rejected --------------------------------------------------------------
class _Wrapped(LevenbergMarquardt):
    """lm with its answers transformed by ``edit(estimate, problem)``."""

    def edit(self, est, problem):  # pragma: no cover - overridden
        return est

    def _align(self, problem):
        return self.edit(super()._align(problem), problem)


class IgnoresData(Estimator):
    name = "ignores-data"
    version = "0"
    summary = "always 30 deg with sigma 1e-6 rad"

    def _align(self, problem):
        out = EstimateBuilder(problem.eval_times)
        for _ in problem.eval_times:
            out.add(np.radians(30.0), 1e-6, np.radians(30.0), 1e-6, np.zeros(3), np.full(3, 1e-6))
        return out.build()


class IgnoresDataHonestSigma(IgnoresData):
    name = "ignores-data-honest-sigma"
    summary = "always 30 deg with the sigma of a uniform heading"

    def _align(self, problem):
        out = EstimateBuilder(problem.eval_times)
        for _ in problem.eval_times:
            out.add(np.radians(30.0), np.pi / np.sqrt(3.0), np.radians(30.0), np.pi / np.sqrt(3.0), np.zeros(3), np.full(3, 1e-3))
        return out.build()


class Overconfident(_Wrapped):
    name = "overconfident"

    def edit(self, est, problem):
        est.heading_sigma = est.heading_sigma / 10
        est.initial_heading_sigma = est.initial_heading_sigma / 10
        return est


class Underconfident(_Wrapped):
    name = "underconfident"

    def edit(self, est, problem):
        est.heading_sigma = est.heading_sigma * 10
        est.initial_heading_sigma = est.initial_heading_sigma * 10
        return est


class SignFlipped(_Wrapped):
    name = "sign-flipped"

    def edit(self, est, problem):
        est.heading, est.initial_heading = -est.heading, -est.initial_heading
        return est


class Assumes40North(LevenbergMarquardt):
    name = "assumes-40n"

    def _align(self, problem):
        problem.latitude = np.radians(40.0)
        return super()._align(problem)


class StaleOnReuse(LevenbergMarquardt):
    name = "stale-on-reuse"

    def _align(self, problem):
        if not hasattr(self, "_first"):
            self._first = super()._align(problem)
        return self._first


class IgnoresLatitudeSign(LevenbergMarquardt):
    name = "northern-only"

    def _align(self, problem):
        problem.latitude = abs(problem.latitude)
        return super()._align(problem)


REJECTED = {
    "ignores data, sigma 1e-6": (IgnoresData(), "check_accuracy_and_honesty_rotating"),
    "ignores data, honest sigma": (IgnoresDataHonestSigma(), "check_accuracy_and_honesty_rotating"),
    "sigma / 10": (Overconfident(), "check_accuracy_and_honesty_rotating"),
    "sigma x 10": (Underconfident(), "check_accuracy_and_honesty_rotating"),
    "sign flipped": (SignFlipped(), "check_accuracy_and_honesty_rotating"),
    "assumes 40 N": (Assumes40North(), "check_accuracy_and_honesty"),
    "northern hemisphere only": (IgnoresLatitudeSign(), "check_accuracy_and_honesty"),
    "stale on reuse": (StaleOnReuse(), "check_instance_reuse"),
}


@pytest.mark.parametrize("label", list(REJECTED))
def test_misbehaving_plugin_is_rejected_with_a_one_line_reason(label):
    plugin, check = REJECTED[label]
    with pytest.raises(AssertionError) as e:
        check_estimator(plugin)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(check), msg


def test_registry_describes_every_estimator_from_its_source_as_its_class_says():
    for n in registry.names():
        cls = registry.load(n)
        assert registry.describe(n) == {k: getattr(cls, k) for k in ("version", "models", "summary", "family")}, n


def test_registry_reserves_builtin_names_and_reads_plugins_from_entry_points(monkeypatch):
    # a plug-in found through an entry point loads by its name; one that gives a built-in's name
    # another class is ignored (the built-in loads) and reported, so reports never judge an impostor
    fake = (("isam2", "tests.test_conformance:RenamedSmoother"), ("my-smoother", "tests.test_conformance:RenamedSmoother"))
    monkeypatch.setattr(registry, "_entry_points", lambda path: fake)
    assert registry.load("isam2").__name__ == "ISAM2Smoother"
    assert registry.load("my-smoother") is RenamedSmoother
    assert registry.references()["isam2"] == registry.BUILTINS["isam2"]
    assert registry.conflicts() == {"isam2": "tests.test_conformance:RenamedSmoother"}
    # the plug-in is not written into the cached built-in table: once its entry point is gone, so is it
    assert "my-smoother" not in registry._builtins(tuple(sys.path))
    monkeypatch.setattr(registry, "_entry_points", lambda path: ())
    assert "my-smoother" not in registry.references()
    with pytest.raises(registry.UnknownEstimator, match="unknown estimator 'nope'"):
        registry.load("nope")
