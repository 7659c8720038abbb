"""Identity by declared behaviour, held honest by the behaviour lock.

A row's key is its configuration and the declared versions (compare.identity), so editing code re-keys
nothing; the lock (behaviour.lock.json, compare.lock) fails, naming the layer or estimator to bump,
when outputs move and the declaration did not."""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from northbench.compare import lock
from northbench.compare.runner import RunStats, run_campaign
from northbench.estimators import registry

ROOT = Path(__file__).resolve().parent.parent


def test_the_lock_holds():
    """Every probe recomputed: bit for bit on the machine that wrote the lock, within its tolerance elsewhere."""
    findings, exact = lock.check()
    assert not findings, "\n".join(f.line() for f in findings[:10])


def test_the_probe_set_covers_every_configuration_of_the_committed_reports():
    from northbench.compare.report_spec import load_spec

    probed = {p.estimator for p in lock.probes()}
    for name in lock.REPORTS:
        spec = load_spec(name)
        for cid in spec.campaigns:
            assert {e.name for e in spec.campaign(cid, "full").estimators} <= probed
    assert set(lock.read_lock()["probes"]) == {p.name for p in lock.probes()}


def _first_probe(name, campaign="carousel"):
    return next(p for p in lock.probes(only=[name]) if p.report == "summary" and p.campaign == campaign)


def test_an_output_moved_without_a_version_bump_fails_naming_the_estimator(monkeypatch):
    cls = registry.load("coarse")
    real = cls._align
    probe = _first_probe("coarse", "static")  # a navigation-grade static base: σ ≈ 0.05°
    before = lock.compute([probe])

    def moved_by(rad):  # a change of code that moves the heading by ``rad``
        return lambda self, p: dataclasses.replace(est := real(self, p), heading=est.heading + rad, initial_heading=est.initial_heading + rad)

    # beyond the tolerance (1e-3 rad): the check fails on any machine, naming the estimator to bump
    monkeypatch.setattr(cls, "_align", moved_by(1e-3))
    findings, _ = lock.check(probe_list=[probe])
    assert [f.layer for f in findings] == ["estimator"] and f"{probe.name}: heading_est_deg moved" in findings[0].line()
    assert "estimator 'coarse'" in findings[0].line() and "bump" in findings[0].line()
    # a move of 1e-8 rad (2 milli-arcsec): caught bit for bit (the lock's own machine), let through as
    # rounding across machines (within 1e-3 of σ)
    monkeypatch.setattr(cls, "_align", moved_by(1e-8))
    after = lock.compute([probe])
    assert [f.layer for f in lock.compare(before, after, exact=True)] == ["estimator"]
    assert lock.compare(before, after, exact=False) == []


def test_a_source_change_that_moves_nothing_passes_and_a_version_bump_is_named(monkeypatch):
    p = _first_probe("lm")
    assert lock.check(probe_list=[p])[0] == []
    monkeypatch.setattr(registry.load("lm"), "version", "99.0")
    findings, _ = lock.check(probe_list=[p])
    assert [f.layer for f in findings] == ["stale"] and "rewrite the lock" in findings[0].line()


def test_a_generator_change_is_blamed_on_the_generator_not_the_estimators():
    locked = lock.read_lock()["probes"]
    name = next(iter(locked))
    now = {name: {**locked[name], "outputs": dict(locked[name]["outputs"])}}
    now[name]["outputs"]["record.gyro_sum"] = [float.hex(float.fromhex(x) * (1 + 1e-6)) for x in locked[name]["outputs"]["record.gyro_sum"]]
    now[name]["outputs"]["heading_est_deg"] = [float.hex(float.fromhex(x) + 1.0) for x in locked[name]["outputs"]["heading_est_deg"]]
    (f,) = lock.compare(locked, now, exact=True)
    assert f.layer == "generator" and "scenarios.generator.VERSION" in f.line()


def test_tolerance_mode_passes_rounding_and_fails_a_real_move():
    sigma = np.array([0.1, 0.1])
    assert lock.within("heading_err_deg", [0.05, 0.2], [0.05 + 1e-7, 0.2 - 2e-5], sigma).all()  # another CPU's rounding
    assert not lock.within("heading_err_deg", [0.05], [0.05 + 1e-3], sigma[:1]).any()  # 1 % of σ
    assert lock.within("heading_est_deg", [359.99999], [-0.00001 + 360.0 - 360.0], [1.0]).all()  # wrapped
    assert lock.within("crlb_heading_deg", [1.0, np.inf, np.nan], [1.0 + 7.8e-7, np.inf, np.nan]).all()
    assert not lock.within("crlb_heading_deg", [1.0], [1.0 + 1e-4]).any()


TINY = {
    "campaign": {"name": "bump", "runs": 2, "eval_times_s": [20]},
    "scenario": {"motion": "static", "duration_s": 20, "rate_hz": 50, "grade": "navigation"},
    "estimator": [{"name": "coarse"}, {"name": "static-kf"}],
}


def test_bumping_an_estimators_version_recomputes_exactly_its_rows(tmp_path, monkeypatch):
    first = RunStats()
    run_campaign(TINY, results=tmp_path, stats=first)
    assert first.computed == 4
    monkeypatch.setattr(registry.load("coarse"), "version", registry.load("coarse").version + ".1")
    second = RunStats()
    df = run_campaign(TINY, results=tmp_path, stats=second)
    assert (second.computed, second.stored) == (2, 2)
    assert set(df.loc[df["estimator"] == "coarse", "estimator_version"]) == {registry.load("coarse").version}


def _copy_tree(dst: Path) -> Path:
    """The project's packages and specs, as they are, in ``dst`` (a second checkout to edit)."""
    for d in ("northbench", "scenarios", "estimators", "compare"):
        shutil.copytree(ROOT / d, dst / d, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "reports", dst / "reports", ignore=shutil.ignore_patterns("*-quick", ".*"))
    return dst


def test_a_no_op_refactor_of_shared_code_recomputes_nothing_and_leaves_the_tables(tmp_path):
    tree = _copy_tree(tmp_path / "tree")
    for f, helper in (("scenarios/geometry.py", "def unit_vector(v):\n    return v / np.linalg.norm(v)\n"), ("estimators/base.py", "def describe(est):\n    return f'{est.name} {est.version}'\n")):
        p = tree / f
        p.write_text(p.read_text() + "\n\n" + helper)
    env = {**os.environ, "PYTHONPATH": str(tree)}
    probe = subprocess.run([sys.executable, "-c", "import northbench.scenarios.geometry as g; print(g.__file__, hasattr(g, 'unit_vector'))"], env=env, capture_output=True, text=True, cwd=tmp_path)
    assert probe.stdout.split() == [str(tree / "scenarios" / "geometry.py"), "True"], probe.stderr
    out = tmp_path / "summary"
    r = subprocess.run([sys.executable, "-m", "northbench", "report", "summary", "--out", str(out), "--results", str(tmp_path / "results"), "-j", "1"], env=env, capture_output=True, text=True, cwd=tree, timeout=600)
    assert r.returncode == 0, r.stderr
    assert " 0 run(s) computed" in r.stdout
    for csv in sorted((ROOT / "reports" / "summary").glob("*.csv")):
        assert (out / csv.name).read_bytes() == csv.read_bytes(), csv.name
