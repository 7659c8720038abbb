"""Reports beyond one rendering: spec and command-line errors, a failed or killed render leaving the
previous report, and the committed runs: a fresh clone re-renders every committed report from them
alone, and ``--recompute`` reproduces them bit for bit. (tests/test_report.py renders every report.)"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from northbench.compare.cli import main
from northbench.compare.report import ReportError, load_spec, render

ROOT = Path(__file__).resolve().parent.parent
REPORTS = ["summary", "paper", "baking", "mixed", "field"]

TINY = """
[report]
kind = "summary"
title = "tiny"
[options]
order = ["carousel", "random", "static"]
[[estimator]]
name = "coarse"
[[estimator]]
name = "ekf"
initial_heading_error_deg = 5
[campaigns.carousel]
campaign = { name = "tiny-carousel", runs = 2, quick_runs = 1, eval_times_s = [10, 20] }
scenario = { motion = "carousel", duration_s = 20, rate_hz = 50 }
[campaigns.random]
campaign = { name = "tiny-random", runs = 2, quick_runs = 1, eval_times_s = [10, 20] }
scenario = { motion = "random-yaw", duration_s = 20, rate_hz = 50 }
[campaigns.static]
campaign = { name = "tiny-static", runs = 2, quick_runs = 1, eval_times_s = [10, 20] }
scenario = { motion = "static", duration_s = 20, rate_hz = 50, grade = "navigation" }
"""


def test_spec_errors_name_the_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[report]\nkind = "summary"\nfoo = 1\n[campaigns.a]\ncampaign = { runs = 1 }\n[[campaigns.a.estimator]]\nname = "coarse"\n')
    with pytest.raises(ReportError, match=r"report\.foo"):
        load_spec(bad)
    bad.write_text('[report]\nkind = "summary"\n[campaigns.a]\ncampaign = { runs = 1 }\nscenario = { duration_s = -1 }\n[[campaigns.a.estimator]]\nname = "coarse"\n')
    with pytest.raises(ReportError, match="duration_s"):
        load_spec(bad)
    bad.write_text('[report]\nkind = "summary"\n[campaigns.a]\ncampaign = { runs = 1 }\n[[campaigns.a.estimator]]\nname = "coarse"\n[campaigns.a.quick]\nestimators = ["nope"]\n')
    with pytest.raises(ReportError, match="nope"):
        load_spec(bad)


def test_cli_unknown_report_is_one_line(capsys):
    assert main(["report", "no-such-report"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no-such-report" in err


def test_cli_report_quick_from_a_spec_path(tmp_path, capsys):
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY)
    out = tmp_path / "out"
    args = ["report", str(spec), "--quick", "--executor", "serial", "--results", str(tmp_path / "res"), "--out", str(out)]
    assert main(args) == 0
    assert "2 figure(s)" in capsys.readouterr().out
    assert (out / "index.html").is_file() and (out / "accuracy_vs_time.png").stat().st_size > 0
    assert {p.name for p in (tmp_path / "res").iterdir()} == {"tiny-carousel-quick", "tiny-random-quick", "tiny-static-quick"}
    assert main(args) == 0
    assert "0 run(s) computed" in capsys.readouterr().out


def test_failed_render_leaves_the_previous_report(tmp_path, monkeypatch):
    """A render that fails after its campaigns (or is interrupted) must not have removed the last good report;
    a later good render replaces it and drops files the new one no longer has."""
    import northbench.compare.reports_lib.summary as summary

    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY)
    out, res = tmp_path / "out", tmp_path / "res"
    first = render(str(spec), size="quick", executor="serial", results=res, out=out)
    before = {f: (out / f).read_bytes() for f in first.files + ["manifest.json"]}
    (out / "stale.png").write_bytes(b"x")
    man = json.loads((out / "manifest.json").read_text())
    man["files"].append("stale.png")
    (out / "manifest.json").write_text(json.dumps(man))
    before["manifest.json"] = (out / "manifest.json").read_bytes()

    real = summary.render

    def broken(R):
        real(R)
        raise RuntimeError("renderer failed at the end")

    monkeypatch.setattr(summary, "render", broken)
    with pytest.raises(RuntimeError):
        render(str(spec), size="quick", executor="serial", results=res, out=out)
    assert {f: (out / f).read_bytes() for f in before} == before
    assert not list(tmp_path.glob(".out.rendering-*"))  # the staging directory is gone

    monkeypatch.setattr(summary, "render", real)
    again = render(str(spec), size="quick", executor="serial", results=res, out=out)
    assert not (out / "stale.png").exists()
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()) == sorted(again.files + ["manifest.json"])


def test_html_standalone_embeds_the_figures(tmp_path):
    import re

    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY)
    r = render(str(spec), size="quick", executor="serial", results=tmp_path / "res", out=tmp_path / "out", html_standalone=True)
    man = json.loads((r.out / "manifest.json").read_text())
    h = (r.out / "index-standalone.html").read_text()
    srcs = re.findall(r"""\bsrc\s*=\s*["']([^"']*)""", h)
    assert len(srcs) == len(man["figures"]) > 0 and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert not re.search(r"""\bhref\s*=""", h), "no links out of the standalone file"
    assert "data:" not in r.html.read_text()  # the committed one links them


def test_stale_staging_directory_of_a_killed_render_is_removed(tmp_path):
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY)
    dead = tmp_path / ".out.rendering-999999999-abc"  # no such process
    dead.mkdir()
    (dead / "index.md").write_text("half")
    render(str(spec), size="quick", executor="serial", results=tmp_path / "res", out=tmp_path / "out")
    assert not dead.exists()


@pytest.mark.slow
@pytest.mark.parametrize("name", REPORTS)
def test_quick_render(tmp_path, name):
    """The --quick size of each report, with the default process executor (≤ 2 min each on an idle 2-core machine)."""
    r = render(name, size="quick", executor="processes", results=tmp_path / "results", out=tmp_path / "out")
    man = json.loads((r.out / "manifest.json").read_text())
    assert man["figures"] and all((r.out / f).stat().st_size > 0 for f in man["files"])
    assert r.wall_s < 600
    r2 = render(name, size="quick", executor="processes", results=tmp_path / "results", out=tmp_path / "out")
    assert all(c.computed == 0 for c in r2.campaigns)


def test_list_tells_reports_from_campaigns_and_report_names_the_right_command():
    import subprocess
    import sys

    nb = [sys.executable, "-m", "northbench"]
    root = Path(__file__).resolve().parent.parent
    reps = subprocess.run(nb + ["list", "reports"], cwd=root, capture_output=True, text=True).stdout
    camps = subprocess.run(nb + ["list", "campaigns"], cwd=root, capture_output=True, text=True).stdout
    assert "summary" in reps and "smoke" not in reps and "smoke" in camps and "summary" not in camps
    r = subprocess.run(nb + ["report", "smoke"], cwd=root, capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip().endswith("run it with 'northbench run smoke'") and "\n" not in r.stderr.strip()


def test_committed_runs_make_a_fresh_render_compute_nothing_and_recompute_reproduces_them(tmp_path, monkeypatch):
    import pyarrow.parquet as pq

    from northbench.compare import committed
    from northbench.compare.report import ReportError, render

    spec = tmp_path / "tiny.toml"  # the mechanism, on a spec small enough to be recomputed twice
    spec.write_text(TINY)
    out = tmp_path / "tiny-out"
    first = render(str(spec), executor="serial", results=tmp_path / "a", out=out)
    assert sum(c.computed for c in first.campaigns) > 0
    runs = sorted((out / "runs").rglob("*.parquet"))
    # one scenario layer and one file per estimator configuration, per campaign
    assert sorted(str(p.relative_to(out / "runs")) for p in runs) == sorted(
        f"tiny-{c}/{f}" for c in ("carousel", "random", "static") for f in ("scenario.parquet", "estimators/coarse.parquet", "estimators/ekf.parquet")
    )
    for p in runs:  # no timing column in a committed file; the timings have their own
        assert not {"wall_time_s", "real_time_factor"} & set(pq.read_schema(p).names)
    assert (out / "runs" / "timings.csv").is_file()
    blobs = {p: p.read_bytes() for p in runs + [out / "runs" / "timings.csv"]}
    detail = (out / "detail.csv").read_text()
    # a fresh clone: no results store at all, only the committed runs
    second = render(str(spec), executor="serial", results=tmp_path / "empty", out=out)
    assert all(c.computed == 0 and c.committed == c.planned for c in second.campaigns)
    assert (out / "detail.csv").read_text() == detail  # the same rows, timings included: the same tables
    assert {p: p.read_bytes() for p in blobs} == blobs  # and the committed files byte for byte
    # --recompute: computed again from nothing, checked against the committed rows
    third = render(str(spec), executor="serial", results=tmp_path / "c", out=out, recompute=True)
    assert all(c.computed == c.planned for c in third.campaigns)
    assert {p: p.read_bytes() for p in runs} == {p: blobs[p] for p in runs}  # recomputed to the same bytes
    # a bumped estimator version: exactly its runs are recomputed, counted as replacing the committed
    # ones, and only its files change
    import northbench.estimators.registry as registry

    monkeypatch.setattr(registry.load("coarse"), "version", registry.load("coarse").version + ".1")
    bumped = render(str(spec), executor="serial", results=tmp_path / "e", out=out)
    assert all(c.computed == c.stale == c.planned // 2 for c in bumped.campaigns)
    changed = sorted(str(p.relative_to(out / "runs")) for p in blobs if p.read_bytes() != blobs[p])
    assert changed == ["timings.csv"] + [f"tiny-{c}/estimators/coarse.parquet" for c in ("carousel", "random", "static")]
    # a committed row that the code does not reproduce is reported and the report is kept
    f = out / "runs" / "tiny-carousel" / "estimators" / "coarse.parquet"
    df = pq.read_table(f).to_pandas()
    df.loc[0, "heading_err_deg"] += 1e-3
    f.write_bytes(committed._parquet(df))
    with pytest.raises(ReportError, match="not reproduced"):
        render(str(spec), executor="serial", results=tmp_path / "d", out=out, recompute=True)


def _committed_reports():
    return sorted({p.parent.parent.name for p in (ROOT / "reports").glob("*/runs/timings.csv") if not p.parent.parent.name.endswith(("-quick", "-test"))})


@pytest.mark.parametrize("name", _committed_reports())
def test_a_committed_report_re_renders_from_its_committed_runs_alone(name):
    """Every run a committed report needs is in its runs/ with the key today's declarations give it: a
    fresh clone re-renders it without computing (after a version bump, re-render it)."""
    from northbench.compare import committed

    spec = load_spec(name)
    for cid in spec.campaigns:
        camp = spec.campaign(cid, "full")
        have = committed.committed_keys(ROOT / "reports" / name / "runs", camp.name)
        missing = set(camp.keys()) - have
        assert not missing, f"reports/{name}: {len(missing)} of {len(camp.keys())} runs of {camp.name} are not among its committed runs (a declared version was bumped, or a new configuration): run 'northbench report {name}'"
