"""Comparative reports: ``northbench report NAME [--quick]`` renders ``reports/NAME.toml`` into ``reports/NAME/``.

A report spec (TOML) names its renderer, its campaigns and the renderer's options::

    [report]
    kind = "summary"               # renderer compare/reports_lib/<kind>.py (default: the file's stem)
    title = "…"
    description = "…"              # optional, printed under the title
    changes = "…"                  # optional: what changed since the last rendering, in the header

    [options]                      # free-form settings of the renderer (figure choices, labels …)
    scenario_labels = { carousel = "tactical carousel 6 deg/s" }

    [[estimator]]                  # optional: the estimator list of every campaign that gives none
    name = "<registry name>"
    label = "smoother"

    [campaigns.carousel]           # one campaign per table: the compare.campaign schema as a sub-table
    campaign = { name = "summary-carousel", runs = 100, quick_runs = 3, seed = 1, eval_times_s = [60, 600] }
    scenario = { motion = "carousel", grade = "tactical" }
    grid = { }                     # optional
    [[campaigns.carousel.estimator]]   # optional (default: the report-level [[estimator]] list)
    name = "<an estimator that takes an aid>"
    label = "filter"
    initial_heading_error_deg = 5

    [campaigns.carousel.quick]     # overrides for --quick: tables merged key by key into the campaign's
    scenario = { duration_s = 180 }      # campaign / scenario / grid tables; "estimators" keeps only
    estimators = ["smoother", "filter"]  # these labels
    [campaigns.carousel.test]      # further overrides for the unit tests' "test" size (on top of quick)

Sizes: ``full`` (``runs`` per point), ``quick`` (``quick_runs`` per point and the ``quick`` overrides;
campaign names get a ``-quick`` suffix so the two never share a store directory) and ``test``
(quick plus the ``test`` overrides, suffix ``-test``; used by tests/test_report.py).

Rendering runs each campaign through compare.runner.run_campaign (which computes only the run keys
the results store lacks, so a second rendering with a warm store computes nothing), then hands the
rows to the renderer, which draws figures (matplotlib Agg, ``Figure`` objects), writes tables (CSV)
and text computed from the rows. Output in the output directory:

- ``index.md``: header (estimator versions, runs per point, machine, wall time), then per section the
  figures (PNG), the tables (CSV, also inline as Markdown) and the text below each figure;
- ``index.html``: the same, linking the PNG and CSV files beside it; with ``html_standalone``
  (``--html-standalone``) also ``index-standalone.html``, self-contained (PNGs embedded as ``data:``
  URIs), for a local reader (git ignores it);
- ``manifest.json``: the files written and the campaigns' run counts (files listed in a previous
  manifest and no longer produced are removed).

Everything is rendered into a staging directory beside the output directory (``.NAME.rendering-PID-*``)
and moved in, file by file with atomic renames and the manifest last, only once the whole report is
rendered: a render that fails or is interrupted leaves the previous report untouched (and the runs it
computed in the results store).

Python API: ``render(name, size="full", executor="processes", results=None, out=None, jobs=None,
scheduler=None) -> Rendered``. CLI: ``report_command(args)``.
"""

from __future__ import annotations

import importlib
import json
import os
import platform
import re
import shutil
import tempfile
import time
import warnings
from pathlib import Path

import pandas as pd

from .document import (  # noqa: F401 (re-exported: renderers import fmt and pct from here)
    RUNS_DIR,
    CampaignRun,
    Rendered,
    Report,
    compare_rows,
    fmt,
    html_document,
    markdown_document,
    pct,
)
from .report_spec import SIZES, ReportError, ReportSpec, load_spec, spec_path  # noqa: F401 (re-exported)
from . import committed as committed_files

STANDALONE_HTML = "index-standalone.html"


def _publish(stage: Path, out: Path, files: list[str]):
    """Move the rendered ``files`` from ``stage`` into ``out`` (each an atomic rename, the manifest last),
    then remove the files of the previous render that this one no longer has."""
    old = []
    man = out / "manifest.json"
    if man.is_file():
        try:
            old = list(json.loads(man.read_text()).get("files", []))
        except Exception:
            old = []
    for f in files + ["manifest.json"]:
        (out / f).parent.mkdir(parents=True, exist_ok=True)
        os.replace(stage / f, out / f)
    for f in set(old) - set(files) - {"manifest.json"}:
        p = out / f
        if (p.parent == out or (out / RUNS_DIR) in p.parents) and p.is_file():
            try:
                p.unlink()
            except OSError:
                pass


def _remove_stale_stages(out: Path):
    """Staging directories left by a render that was killed (its process is gone)."""
    for d in out.parent.glob(f".{out.name}.rendering-*"):
        m = re.match(rf"\.{re.escape(out.name)}\.rendering-(\d+)-", d.name)
        if not m or not d.is_dir():
            continue
        pid = int(m.group(1))
        try:
            os.kill(pid, 0)
            alive = pid != os.getpid()
        except ProcessLookupError:
            alive = False
        except PermissionError:
            alive = True
        if not alive:
            shutil.rmtree(d, ignore_errors=True)


def _dirname(spec: ReportSpec, size: str) -> str:
    return spec.name if size == "full" else f"{spec.name}-{size}"


def default_out(spec: ReportSpec, size: str) -> Path:
    """Where a report is rendered: ``./reports/NAME`` (or NAME-quick, NAME-test) of the current
    directory for a spec found by name (the user's or a built-in one); beside the spec for a spec
    given by its path."""
    from .specs import builtin_dir, user_dir

    if spec.path is None:
        return user_dir() / _dirname(spec, size)
    parent = spec.path.parent.resolve()
    b = builtin_dir()
    if parent == user_dir().resolve() or (b is not None and parent == b.resolve()):
        return user_dir() / _dirname(spec, size)
    return spec.path.parent / _dirname(spec, size)


def committed_runs(spec: ReportSpec, size: str, out: Path) -> Path:
    """The committed runs a render reads: ``out/runs`` if it has any, else those beside the spec
    (a built-in report rendered from another directory still computes nothing it has committed)."""
    mine = out / RUNS_DIR
    if mine.is_dir() or spec.path is None:
        return mine
    beside = spec.path.parent / _dirname(spec, size) / RUNS_DIR
    return beside if beside.is_dir() else mine


def render(name, size: str = "full", executor: str = "processes", results=None, out=None, jobs=None, scheduler=None, progress=None, recompute: bool = False, html_standalone: bool = False) -> Rendered:
    """Render report ``name`` (reports/NAME.toml or a path) at ``size`` into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    if size not in SIZES:
        raise ReportError(f"size: expected one of {', '.join(SIZES)}, got {size!r}")
    t0 = time.perf_counter()
    spec = load_spec(name)
    try:
        mod = importlib.import_module(f"northbench.compare.reports_lib.{spec.kind}")
    except ModuleNotFoundError:
        raise ReportError(f"{spec.source}: report.kind: no renderer {spec.kind!r} (compare/reports_lib/{spec.kind}.py)") from None
    out = Path(out) if out is not None else default_out(spec, size)
    if out.exists() and not out.is_dir():
        raise ReportError(f"--out {out}: exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    # everything is rendered into a staging directory beside ``out`` and moved in at the end: a render that
    # fails or is interrupted (hours into a campaign) leaves the previous report as it was
    _remove_stale_stages(out)
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.rendering-{os.getpid()}-", dir=out.parent))
    try:
        return _render_into(spec, mod, size, executor, results, out, stage, jobs, scheduler, progress, t0, recompute, html_standalone)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _render_into(spec, mod, size, executor, results, out: Path, stage: Path, jobs, scheduler, progress, t0: float, recompute: bool = False, html_standalone: bool = False) -> Rendered:
    from .store import DEFAULT_RESULTS

    rep = Report(spec, size, executor, results if results is not None else DEFAULT_RESULTS, jobs, scheduler, stage, progress, committed=committed_runs(spec, size, out), recompute=recompute)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Mean of empty slice.*")
        warnings.filterwarnings("ignore", message=".*invalid value encountered.*")
        warnings.filterwarnings("ignore", message=".*divide by zero.*")
        warnings.filterwarnings("ignore", category=RuntimeWarning)
        mod.render(rep)
    wall = time.perf_counter() - t0
    (stage / "index.md").write_text(markdown_document(rep, wall), encoding="utf-8")
    (stage / "index.html").write_text(html_document(rep, wall), encoding="utf-8")
    if html_standalone:
        (stage / STANDALONE_HTML).write_text(html_document(rep, wall, standalone=True), encoding="utf-8")
    if rep.differences:
        raise ReportError(f"--recompute: {len(rep.differences)} committed run(s) not reproduced, e.g. {rep.differences[0]}; the previous report is kept")
    runs = []
    for cid, (lean_runs, layer) in rep.lean.items():  # the runs, committed with the report: a re-render computes nothing
        if len(lean_runs):
            runs += [f"{RUNS_DIR}/{n}" for n in committed_files.write(stage / RUNS_DIR, rep.runs[cid].name, lean_runs, layer, rep.committed)]
    if rep.timings:
        t = pd.concat([x for x in rep.timings.values() if len(x)] or list(rep.timings.values())[:1], ignore_index=True)
        (stage / RUNS_DIR).mkdir(parents=True, exist_ok=True)
        (stage / RUNS_DIR / committed_files.TIMINGS_FILE).write_bytes(committed_files.timings_csv(t))
        runs.append(f"{RUNS_DIR}/{committed_files.TIMINGS_FILE}")
    files = rep.files + runs + ["index.md", "index.html"] + ([STANDALONE_HTML] if html_standalone else [])
    manifest = {
        "report": spec.name,
        "size": size,
        "files": files,
        "figures": [f for f in rep.files if f.endswith(".png")],
        "tables": [f for f in rep.files if f.endswith(".csv")],
        "campaigns": {r.cid: {"name": r.name, "runs_per_point": r.runs_per_point, "planned": r.planned, "computed": r.computed, "stored": r.stored} for r in rep.runs.values()},
        "wall_time_s": round(wall, 3),
        "machine": {"node": platform.node(), "cores": os.cpu_count()},
    }
    (stage / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    _publish(stage, out, files)
    return Rendered(out, files, list(rep.runs.values()), wall, out / "index.md", out / "index.html")


def report_command(args) -> int:
    """``northbench report NAME [--quick] [--executor E] [--scheduler A] [-j N] [--results DIR] [--out DIR]``."""
    size = "quick" if getattr(args, "quick", False) else "full"
    res = render(
        args.name,
        size=size,
        executor=getattr(args, "executor", None) or "processes",
        results=getattr(args, "results", None),
        out=getattr(args, "out", None),
        jobs=getattr(args, "jobs", None),
        scheduler=getattr(args, "scheduler", None),
        recompute=bool(getattr(args, "recompute", False)),
        html_standalone=bool(getattr(args, "html_standalone", False)),
    )
    if getattr(args, "recompute", False):
        print(f"--recompute: every committed run of {args.name} reproduced bit-for-bit (timing columns aside)")
    computed = sum(r.computed for r in res.campaigns)
    stored = sum(r.stored for r in res.campaigns)
    figs = sum(1 for f in res.files if f.endswith(".png"))
    tabs = sum(1 for f in res.files if f.endswith(".csv"))
    stale = sum(getattr(r, "stale", 0) for r in res.campaigns)
    print(f"{res.index} and {res.html.name}: {figs} figure(s), {tabs} table(s); {computed} run(s) computed ({stale} replacing rows of an earlier declared version), {stored} from the store; {res.wall_s:.1f} s")
    return 0


