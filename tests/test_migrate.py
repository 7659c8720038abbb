"""``northbench store migrate``: a committed row is carried to new code only where the new code provably
makes the same row — the changed modules are scenario modules that no estimator imports, reached by the
row builder only through ScenarioSpec and generate, and both trees' records and truths hash equal."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from northbench.compare import migrate
from northbench.compare.keys import run_seed

from .test_report_committed import TINY

ROOT = Path(__file__).resolve().parent.parent


def _copy_tree(dest: Path) -> Path:
    for d in ("scenarios", "estimators", "compare", "northbench"):
        shutil.copytree(ROOT / d, dest / d, ignore=shutil.ignore_patterns("__pycache__"))
    return dest


def _edit(tree: Path, rel: str, old: str, new: str) -> None:
    p = tree / rel
    s = p.read_text()
    assert old in s
    p.write_text(s.replace(old, new, 1))


@pytest.fixture(scope="module")
def info():
    return migrate.tree_info(ROOT, ["coarse", "lm", "zupt-kf"])


@pytest.mark.parametrize(
    "rel, old, new, refusal",
    [
        ("scenarios/generator.py", "def seed_sequence(", "def unused_motion(t):\n    return t\n\n\ndef seed_sequence(", ""),
        ("scenarios/motion.py", "def maytag_yaw(", "def unused_motion(t):\n    return t\n\n\ndef maytag_yaw(", "scenarios.generator imports motion from scenarios.motion"),
        ("compare/metrics.py", "import numpy as np", "import numpy as np\nUNUSED = 1", "outside the scenario modules: compare.metrics"),
        ("scenarios/earth.py", "import numpy as np", "import numpy as np\nUNUSED = 1", "imported by an estimator: scenarios.earth"),
        ("scenarios/crlb.py", "import numpy as np", "import numpy as np\nUNUSED = 1", "compare.execute imports scenarios.crlb.bound_model"),
        ("compare/cli.py", "import argparse", "import argparse\nUNUSED = 1", None),  # not a row-making module: nothing changed
    ],
    ids=["generator", "motion-alone", "row-builder", "estimator-import", "the-bound", "cli"],
)
def test_what_a_migration_accepts(tmp_path, info, rel, old, new, refusal):
    old_tree = _copy_tree(tmp_path)
    _edit(old_tree, rel, old, new)
    changed, refused = migrate.check_change(old_tree, ROOT, info, info)
    if refusal is None:
        assert changed == [] and refused == ""
    else:
        assert rel.removesuffix(".py").replace("/", ".") in changed
        assert (refused == "") if refusal == "" else (refusal in refused), refused


def test_a_package_imported_whole_is_refused(tmp_path, info):
    """``from northbench import scenarios; scenarios.generate(...)`` reaches a changed module by attribute."""
    old_tree = _copy_tree(tmp_path / "old")
    _edit(old_tree, "scenarios/generator.py", "import numpy as np", "import numpy as np\nUNUSED = 1")
    new_tree = _copy_tree(tmp_path / "new")
    _edit(new_tree, "compare/metrics.py", "import numpy as np", "import numpy as np\nfrom northbench import scenarios")
    _edit(old_tree, "compare/metrics.py", "import numpy as np", "import numpy as np\nfrom northbench import scenarios")
    _, refused = migrate.check_change(old_tree, new_tree, info, info)
    assert "compare.metrics imports the package scenarios" in refused


def test_digests_see_a_changed_record_and_only_that(tmp_path):
    """A constant of the random-yaw motion changed: its records hash apart, a static record does not."""
    other = _copy_tree(tmp_path)
    _edit(other, "scenarios/motion.py", "np.radians(0.02 + 2.0 * bandwidth)", "np.radians(0.02 + 2.0000001 * bandwidth)")
    units = [
        [{"motion": "random-yaw", "duration_s": 5.0, "rate_hz": 50.0}, 1, 0],
        [{"motion": "static", "duration_s": 5.0, "rate_hz": 50.0}, 1, 0],
        [{"motion": "static", "duration_s": -5.0}, 1, 0],  # the spec's own error is hashed too
    ]
    a = migrate.scenario_digests(ROOT, units, jobs=1)
    b = migrate.scenario_digests(other, units, jobs=1)
    assert a[0] != b[0] and a[1] == b[1] and a[2] == b[2]
    assert len(set(a)) == 3
    assert migrate.scenario_digests(ROOT, units, jobs=2) == a  # the split over processes keeps the order


def test_the_scenario_side_is_what_the_row_builder_calls(monkeypatch):
    """The migration hashes ScenarioSpec.from_mapping(spec) and generate(spec, run_seed(root, spec, i)):
    exactly the row builder's one call of each, so equal hashes mean equal inputs to everything after."""
    import northbench.scenarios as scen
    from northbench.compare.campaign import Campaign
    from northbench.compare.execute import execute_unit

    camp = Campaign.from_mapping({"campaign": {"name": "m", "runs": 1, "seed": 4, "eval_times_s": [5]}, "scenario": {"motion": "carousel", "duration_s": 5, "rate_hz": 50}, "estimator": [{"name": "coarse"}]})
    unit = next(camp.units())
    calls = []
    real_generate, real_from = scen.generate, scen.ScenarioSpec.from_mapping

    def generate(spec, seed):
        calls.append(("generate", spec, seed))
        return real_generate(spec, seed)

    def from_mapping(data, where="scenario"):
        calls.append(("from_mapping", dict(data), where))
        return real_from(data, where)

    monkeypatch.setattr(scen, "generate", generate)
    monkeypatch.setattr(scen.ScenarioSpec, "from_mapping", staticmethod(from_mapping))
    execute_unit(unit)
    assert [c[0] for c in calls] == ["from_mapping", "generate"]
    assert calls[0][1] == unit.spec and calls[0][2] == "scenario"
    want = run_seed(unit.root_seed, unit.spec, unit.seed_index)
    got = calls[1][2]
    assert (got.entropy, tuple(got.spawn_key)) == (want.entropy, tuple(want.spawn_key))
    assert calls[1][1] == real_from(unit.spec, "scenario")
    src = migrate.SCENARIO_SIDE
    assert 'ScenarioSpec.from_mapping(spec_dict, where="scenario")' in src and "generate(spec, run_seed(root, spec_dict, index))" in src




@pytest.mark.slow
@pytest.mark.parametrize("moves_random", [False, True], ids=["no-record-moves", "random-yaw-records-move"])
def test_a_rendered_report_is_carried_and_re_renders_computing_nothing(tmp_path, moves_random):
    """Render a report with a tree whose generator differs from this one, carry its committed runs here,
    and re-render: the rows whose records are the same are served, the others recomputed, and
    ``--recompute`` reproduces every carried row bit for bit."""
    import os
    import subprocess
    import sys

    import pandas as pd

    from northbench.compare.report import render

    old = _copy_tree(tmp_path / "old")
    if moves_random:
        _edit(old, "scenarios/generator.py", "yaw = motion.random_yaw(t, rng, spec.bandwidth, spec.duration_s)", "yaw = motion.random_yaw(t, rng, spec.bandwidth, spec.duration_s) * 1.0000001")
    else:
        _edit(old, "scenarios/generator.py", "def seed_sequence(", "def unused(t):\n    return t\n\n\ndef seed_sequence(")
    spec = tmp_path / "rep" / "mig.toml"
    spec.parent.mkdir()
    spec.write_text(TINY)
    code = "import sys; from northbench.compare.cli import main; sys.exit(main(sys.argv[1:]))"
    subprocess.run([sys.executable, "-c", code, "report", str(spec), "--results", str(tmp_path / "res-old"), "-j", "1"], cwd=old, env={**os.environ, "PYTHONPATH": str(old)}, check=True, capture_output=True)
    plan = migrate.migrate_report(str(spec), old, ROOT, "rev-under-test", jobs=1, progress=lambda *_: None)
    assert plan.changed == ["scenarios.generator"] and plan.refused == ""
    moved = {"tiny-random"} if moves_random else set()
    for name, st in plan.files.items():
        assert st == ({"current": 0, "carried": 0, "dropped": 4} if name in moved else {"current": 0, "carried": 4, "dropped": 0}), (name, st)
    carried = pd.read_parquet(tmp_path / "rep" / "mig" / "runs" / "tiny-static.parquet")
    assert carried["migrated_from"].str.contains("rev-under-test").all()
    kept = pd.read_parquet(tmp_path / "rep" / "mig" / "runs" / "tiny-random.parquet")
    assert kept["key"].nunique() == 4  # rows not carried stay in the file (not served; the render recomputes them)
    r = render(spec, results=tmp_path / "res-new", jobs=1)
    assert sum(c.computed for c in r.campaigns) == (4 if moves_random else 0)
    render(spec, results=tmp_path / "res-check", jobs=1, recompute=True)  # raises if a carried row is not reproduced


def test_cli_takes_report_names_before_or_after_the_options_and_refuses_in_one_line(capsys):
    from northbench.compare.cli import main

    for argv in (["store", "migrate", "--from", "HEAD", "--dry-run", "no-such-report"], ["store", "migrate", "no-such-report", "--from", "HEAD"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "no-such-report: no such report" in err, err
    assert main(["store", "migrate", "summary"]) == 2
    assert "expected --from REV" in capsys.readouterr().err
    assert main(["store", "migrate", "--from", "not-a-revision-xyz", "summary"]) == 2
    assert "--from not-a-revision-xyz: not a commit" in capsys.readouterr().err
