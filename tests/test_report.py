"""Reports: every report renders (test size) into a temporary directory with a temporary results store;
every figure and table exists and is non-empty; the HTML is self-contained; table numbers match the
store; a second rendering with a warm store computes nothing. (Spec errors, failed renders, quick size
and the committed runs: tests/test_report_committed.py.)"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from northbench.compare import committed, store
from northbench.compare.report import render


def load(results, campaign):
    """A campaign's rows in the store, as a renderer reads them (compare.committed.view: the committed
    precision, the derived columns derived)."""
    return committed.view(store.load(results, campaign))

ROOT = Path(__file__).resolve().parent.parent
REPORTS = ["summary", "paper", "baking", "mixed", "field"]
WARM = ["summary"]


def _store_state(results: Path) -> dict:
    return {str(p.relative_to(results)): p.stat().st_mtime_ns for p in results.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """Each report rendered at test size into its own tmp output, over one tmp results store; WARM
    reports rendered a second time once the store is warm (the warm store is the runner's, the same for
    every report, so one report shows it)."""
    base = tmp_path_factory.mktemp("reports")
    results = base / "results"
    out = {}
    for name in REPORTS:
        r1 = render(name, size="test", executor="serial", results=results, out=base / name)
        state = _store_state(results)
        out[name] = {"first": r1, "state_after_first": state}
    for name in REPORTS:
        out[name]["second"] = out[name]["first"]
    for name in WARM:  # second pass, after all reports: the store is warm
        before = _store_state(results)
        r2 = render(name, size="test", executor="serial", results=results, out=base / name)
        out[name]["second"] = r2
        out[name]["state_before_second"] = before
        out[name]["state_after_second"] = _store_state(results)
    out["_results"] = results
    return out


@pytest.mark.parametrize("name", REPORTS)
def test_every_figure_and_table_exists(rendered, name):
    r = rendered[name]["second"]
    man = json.loads((r.out / "manifest.json").read_text())
    assert man["figures"], "a report draws at least one figure"
    assert man["tables"], "a report writes at least one table"
    md = (r.out / "index.md").read_text()
    for f in man["files"]:
        p = r.out / f
        assert p.is_file() and p.stat().st_size > 0, f
    for f in man["figures"]:
        assert (r.out / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({f})" in md, f"index.md shows {f}"
    for f in man["tables"]:
        df = pd.read_csv(r.out / f)
        assert len(df) > 0 and len(df.columns) > 1, f
        assert f"({f})" in md


@pytest.mark.parametrize("name", REPORTS)
def test_header_states_versions_runs_machine_wall_time(rendered, name):
    md = (rendered[name]["second"].out / "index.md").read_text()
    head = md.split("\n## ")[0]
    assert "estimator versions:" in head and re.search(r"\b(lm|ekf|coarse) \d", head)
    assert "Runs per point:" in head and re.search(r"\*\*\d+\*\*", head)
    assert "cores" in head and "Wall time" in head


@pytest.mark.parametrize("name", REPORTS)
def test_html_links_its_figures_and_tables(rendered, name):
    r = rendered[name]["second"]
    h = r.html.read_text()
    srcs = re.findall(r"""\bsrc\s*=\s*["']([^"']*)""", h)
    man = json.loads((r.out / "manifest.json").read_text())
    assert sorted(srcs) == sorted(man["figures"])  # the committed HTML links the PNGs beside it
    hrefs = re.findall(r"""\bhref\s*=\s*["']([^"']*)""", h)
    assert hrefs and all(x in man["tables"] for x in hrefs), "links only to the report's own tables"
    assert "<link" not in h and "<script" not in h and "@import" not in h and "url(" not in h


@pytest.mark.parametrize("name", WARM)
def test_second_render_with_warm_store_computes_nothing(rendered, name):
    d = rendered[name]
    assert sum(c.computed for c in d["first"].campaigns) > 0
    assert all(c.computed == 0 for c in d["second"].campaigns)
    assert all(c.stored == c.planned for c in d["second"].campaigns)
    assert d["state_after_second"] == d["state_before_second"], "the store is untouched (same files, same mtimes)"
    man = json.loads((d["second"].out / "manifest.json").read_text())
    assert all(c["computed"] == 0 for c in man["campaigns"].values())


def test_summary_table_matches_the_store(rendered):
    r = rendered["summary"]["second"]
    results = rendered["_results"]
    det = pd.read_csv(r.out / "detail.csv")
    summ = pd.read_csv(r.out / "summary.csv")
    df = load(results, "summary-carousel-test")
    t = df["t_s"].max()
    g = df[(df["estimator"] == "lm") & (df["t_s"] == t)]
    rms = math.sqrt(float(np.mean(g["initial_heading_err_deg"] ** 2)))
    crlb = math.sqrt(float(np.mean(g["crlb_initial_heading_deg"] ** 2)))  # the RMS of the per-run bounds
    row = det[(det["scenario"] == "carousel") & (det["estimator"] == "lm")].iloc[0]
    assert row["rms_initial_deg"] == pytest.approx(rms, rel=1e-9)
    assert row["crlb_initial_deg"] == pytest.approx(crlb, rel=1e-9)
    srow = summ[summ["estimator"] == "lm"].iloc[0]
    assert srow["efficiency_carousel"] == pytest.approx(crlb / rms, rel=1e-9)
    # gross-error rate pooled over the three scenarios at their last evaluation time
    fails = []
    for cid in ("carousel", "random", "static"):
        d = load(results, f"summary-{cid}-test")
        fails.append(d[(d["estimator"] == "ekf") & (d["t_s"] == d["t_s"].max())]["failed"].to_numpy(bool))
    assert summ[summ["estimator"] == "ekf"].iloc[0]["gross_error_rate"] == pytest.approx(float(np.mean(np.concatenate(fails))))


def test_paper_table_matches_the_store(rendered):
    r = rendered["paper"]["second"]
    f6 = pd.read_csv(r.out / "fig6.csv")
    df = load(rendered["_results"], "paper-planar-test")
    g = df[(df["estimator"] == "planar-1s-exact") & np.isclose(df["gyro_sigma_deg_h"], 3.0) & (df["t_s"] == df["t_s"].max())]
    row = f6[(f6["estimator"] == "planar-1s-exact") & np.isclose(f6["gyro_sigma_deg_h"], 3.0)].iloc[0]
    assert row["rms_initial_deg"] == pytest.approx(math.sqrt(float(np.mean(g["initial_heading_err_deg"] ** 2))), rel=1e-9)
    assert row["bias_remaining_pct"] == pytest.approx(float(np.nanmean(g["bias_remaining_pct"])), rel=1e-9)


def test_paper_gross_error_table_matches_the_store(rendered):
    r = rendered["paper"]["second"]
    t = pd.read_csv(r.out / "gross_errors.csv")
    df = load(rendered["_results"], "paper-planar-test")
    for row in t[t["estimator"].str.startswith("planar-") & t["estimator"].isin(df["estimator"].unique())].itertuples():
        g = df[(df["estimator"] == row.estimator) & np.isclose(df["gyro_sigma_deg_h"], row.gyro_sigma_deg_h) & (df["t_s"] == row.t_s)]
        e = g["initial_heading_err_deg"].abs()
        assert row.runs == len(g)
        assert row.gross_errors == int((~(e <= np.maximum(10 * g["crlb_initial_heading_deg"], 1.0))).sum())


def test_paper_gross_errors_counts_false_minima_only():
    """10x the bound and 1 deg: a 50-deg error at a 0.1-deg bound and a lost run count, a 0.5-deg error
    (below 1 deg) and a 2-deg error at a 0.5-deg bound (4 bounds) do not."""
    from types import SimpleNamespace

    from northbench.compare.reports_lib.paper import _gross

    est = SimpleNamespace(label="spatial-1s-exact", params={"bin_s": 1.0, "compensation": "exact"})
    df = pd.DataFrame(
        {
            "estimator": ["spatial-1s-exact"] * 4, "gyro_sigma_deg_h": [3.0] * 4, "t_s": [600.0] * 4, "seed_index": [0, 1, 2, 3],
            "initial_heading_err_deg": [50.0, 0.5, -2.0, np.nan], "initial_heading_sigma_deg": [0.1, 0.1, 0.5, np.nan],
            "crlb_initial_heading_deg": [0.1, 0.01, 0.5, 0.1],
        }
    )
    R = SimpleNamespace(campaign=lambda cid: SimpleNamespace(estimators=[est], scenario={}), data=lambda cid: df)
    g = _gross(R, ["c"]).iloc[0]
    assert (g["runs"], g["gross_errors"], g["gross_rate"]) == (4, 2, 0.5)


def test_baking_and_mixed_tables_match_the_store(rendered):
    res = rendered["_results"]
    a = pd.read_csv(rendered["baking"]["second"].out / "aiding.csv")
    df = load(res, "baking-aiding-test")
    g = df[(df["estimator"] == "ekf e=180") & (df["t_s"] == 30.0)]
    row = a[(a["estimator"] == "ekf e=180") & (a["t_s"] == 30.0)].iloc[0]
    assert row["converged_initial_frac"] == pytest.approx(float(np.mean(g["converged_initial"])))
    assert row["nees_initial_mean"] == pytest.approx(float(np.nanmean(g["nees_initial"])), rel=1e-9, nan_ok=True)
    m = pd.read_csv(rendered["mixed"]["second"].out / "mixed.csv")
    df = load(res, "mixed-test")
    g = df[(df["estimator"] == "lm") & (df["grade"] == "nav-tilt") & (df["tilt_deg"] == 10.0) & (df["t_s"] == df["t_s"].max())]
    row = m[(m["estimator"] == "lm") & (m["grade"] == "nav-tilt") & (m["tilt_deg"] == 10.0)].iloc[0]
    assert row["rms_bias_z_deg_h"] == pytest.approx(math.sqrt(float(np.mean(g["bias_err_deg_h_z"] ** 2))), rel=1e-9)


def test_text_under_figures_carries_numbers_from_the_data(rendered):
    r = rendered["summary"]["second"]
    det = pd.read_csv(r.out / "detail.csv")
    md = (r.out / "index.md").read_text()
    from northbench.compare.report import fmt

    lm = det[(det["scenario"] == "static") & (det["estimator"] == "coarse")].iloc[0]
    assert f"coarse assumes a static platform: {fmt(lm['rms_initial_deg'])}° on the static navigation-grade record against its known-rotation bound {fmt(lm['bound_initial_deg'])}°" in md
    man = json.loads((rendered["mixed"]["second"].out / "manifest.json").read_text())
    assert "information_per_axis.png" in man["figures"]


def test_information_shares_sum_to_one():
    from northbench.compare.reports_lib.mixed import information_shares
    from northbench.scenarios import ScenarioSpec, generate

    _, tr = generate(ScenarioSpec.from_mapping({"motion": "carousel", "duration_s": 60, "grade": "nav-heading", "tilt_deg": 5}), 3)
    d = information_shares(tr, [30.0, 60.0])
    assert np.allclose(d["share_initial_sum"], 1.0, atol=0.03)
    assert (d[["share_initial_x", "share_initial_y"]].sum(axis=1) > 0.5).all(), "industrial x/y gyros dominate nav-heading's heading variance"




CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.mark.parametrize("name", REPORTS)
def test_html_renders_in_a_real_browser(rendered, name, tmp_path):
    """Headless Chromium loads index.html: every figure decodes, every inline table is a table."""
    import shutil
    import subprocess

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("chromium is not installed (Debian package 'chromium'): the browser check of the HTML did not run")
    r = rendered[name]["second"]
    man = json.loads((r.out / "manifest.json").read_text())
    probe = r.html.read_text().replace(
        "</body>",
        "<script>window.onload=function(){var i=[].slice.call(document.images);"
        "document.title='ok:'+i.filter(function(x){return x.complete&&x.naturalWidth>0;}).length+':'+document.getElementsByTagName('table').length;}</script></body>",
    )
    page = r.out / ".probe.html"  # beside the figures it links
    page.write_text(probe)
    dom = subprocess.run([exe, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=5000", "--dump-dom", page.as_uri()], capture_output=True, text=True, timeout=120).stdout
    m = re.search(r"<title>ok:(\d+):(\d+)</title>", dom)
    assert m, dom[:300]
    md = (r.out / "index.md").read_text()
    assert int(m.group(1)) == len(man["figures"])
    separators = re.findall(r"^\|[-:| ]+\|$", md, flags=re.M)  # one per Markdown table
    assert int(m.group(2)) == len(separators)


