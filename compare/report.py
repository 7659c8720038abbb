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
- ``index.html``: the same, self-contained (PNGs embedded as base64 ``data:`` URIs, no external src);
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

import base64
import copy
import datetime as _dt
import html
import importlib
import io
import json
import math
import os
import platform
import re
import shutil
import sys
import tempfile
import time
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .store import read_committed, write_compacted

SIZES = ("full", "quick", "test")
_SPEC_TOP = ("report", "options", "estimator", "campaigns")
_REPORT_KEYS = ("kind", "title", "description", "changes")
_CAMPAIGN_TABLES = ("campaign", "scenario", "grid", "estimator")
_OVERRIDE_KEYS = ("campaign", "scenario", "grid", "estimators")
ROOT = Path(__file__).resolve().parent.parent


class ReportError(ValueError):
    """An invalid report spec or request; one line naming the file and key."""


# ---------------------------------------------------------------------------------------------------
# spec
@dataclass
class ReportSpec:
    name: str
    kind: str
    title: str
    description: str
    changes: str
    options: dict
    campaigns: dict  # id → campaign mapping (full size)
    overrides: dict  # id → {"quick": {...}, "test": {...}}
    source: str
    path: Path | None = None

    def campaign_mapping(self, cid: str, size: str = "full") -> dict:
        if cid not in self.campaigns:
            raise ReportError(f"{self.source}: campaigns.{cid}: no such campaign (known: {', '.join(self.campaigns)})")
        m = copy.deepcopy(self.campaigns[cid])
        layers = {"full": [], "quick": ["quick"], "test": ["quick", "test"]}[size]
        for layer in layers:
            ov = self.overrides.get(cid, {}).get(layer)
            if not ov:
                continue
            for t in ("campaign", "scenario", "grid"):
                if t in ov:
                    m.setdefault(t, {}).update(copy.deepcopy(ov[t]))
            if "estimators" in ov:
                keep = list(ov["estimators"])
                labels = [e.get("label", e.get("name")) for e in m["estimator"]]
                unknown = [k for k in keep if k not in labels]
                if unknown:
                    raise ReportError(f"{self.source}: campaigns.{cid}.{layer}.estimators: unknown label(s) {unknown} (known: {labels})")
                m["estimator"] = [e for e, lab in zip(m["estimator"], labels) if lab in keep]
        if size != "full":
            c = m.setdefault("campaign", {})
            c["name"] = f"{c.get('name', f'{self.name}-{cid}')}-{size}"
        return m

    def campaign(self, cid: str, size: str = "full"):
        from .campaign import Campaign, CampaignError

        try:
            return Campaign.from_mapping(self.campaign_mapping(cid, size), where=f"{self.source}: campaigns.{cid}", default_name=f"{self.name}-{cid}")
        except CampaignError as e:
            raise ReportError(str(e)) from None


def spec_path(name) -> Path:
    p = Path(name)
    if p.suffix == ".toml" or "/" in str(name):
        if not p.is_file():
            raise ReportError(f"{p}: report spec not found")
        return p
    for c in (Path.cwd() / "reports" / f"{name}.toml", ROOT / "reports" / f"{name}.toml"):
        if c.is_file():
            return c
    raise ReportError(f"{name}: no such report (looked for reports/{name}.toml)")


def spec_kinds(root) -> dict[str, str]:
    """name → "report" or "campaign" for the specs ``root/*.toml`` (a report has a [report] table)."""
    out = {}
    for p in sorted(Path(root).glob("*.toml")):
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            continue
        out[p.stem] = "report" if "report" in data else "campaign" if "campaign" in data or "estimator" in data else "unknown"
    return out


def load_spec(name) -> ReportSpec:
    p = spec_path(name)
    where = p.name
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise ReportError(f"{where}: not valid TOML ({e})") from None
    if "report" not in data and "campaign" in data:
        raise ReportError(f"{where}: a campaign, not a report: run it with 'northbench run {p.stem}'")
    for k in data:
        if k not in _SPEC_TOP:
            raise ReportError(f"{where}: {k}: unknown table (known: {', '.join(_SPEC_TOP)})")
    rep = data.get("report", {})
    for k in rep:
        if k not in _REPORT_KEYS:
            raise ReportError(f"{where}: report.{k}: unknown key (known: {', '.join(_REPORT_KEYS)})")
    kind = rep.get("kind", p.stem)
    if not isinstance(kind, str) or not re.match(r"^[a-z][a-z0-9_]*$", kind):
        raise ReportError(f"{where}: report.kind: expected a renderer name, got {kind!r}")
    shared = data.get("estimator")
    camps = data.get("campaigns")
    if not isinstance(camps, dict) or not camps:
        raise ReportError(f"{where}: campaigns: expected at least one [campaigns.ID] table")
    campaigns, overrides = {}, {}
    for cid, c in camps.items():
        if not isinstance(c, dict):
            raise ReportError(f"{where}: campaigns.{cid}: expected a table")
        for k in c:
            if k not in _CAMPAIGN_TABLES + ("quick", "test"):
                raise ReportError(f"{where}: campaigns.{cid}.{k}: unknown key (known: {', '.join(_CAMPAIGN_TABLES + ('quick', 'test'))})")
        m = {k: copy.deepcopy(c[k]) for k in _CAMPAIGN_TABLES if k in c}
        if "estimator" not in m:
            if not shared:
                raise ReportError(f"{where}: campaigns.{cid}: no [[estimator]] tables (and no report-level [[estimator]] list)")
            m["estimator"] = copy.deepcopy(shared)
        m.setdefault("campaign", {}).setdefault("name", f"{p.stem}-{cid}")
        campaigns[cid] = m
        ov = {}
        for layer in ("quick", "test"):
            if layer in c:
                if not isinstance(c[layer], dict):
                    raise ReportError(f"{where}: campaigns.{cid}.{layer}: expected a table")
                for k in c[layer]:
                    if k not in _OVERRIDE_KEYS:
                        raise ReportError(f"{where}: campaigns.{cid}.{layer}.{k}: unknown key (known: {', '.join(_OVERRIDE_KEYS)})")
                ov[layer] = c[layer]
        overrides[cid] = ov
    spec = ReportSpec(
        name=p.stem,
        kind=kind,
        title=str(rep.get("title", p.stem)),
        description=str(rep.get("description", "")),
        changes=str(rep.get("changes", "")),
        options=dict(data.get("options", {})),
        campaigns=campaigns,
        overrides=overrides,
        source=where,
        path=p.resolve(),
    )
    for cid in campaigns:  # validate every size now: no work starts on a bad spec
        for size in SIZES:
            spec.campaign(cid, size)
    return spec


# ---------------------------------------------------------------------------------------------------
# the document
@dataclass
class Block:
    kind: str  # "h", "p", "figure", "table", "list"
    data: dict


@dataclass
class CampaignRun:
    cid: str
    name: str
    points: int
    estimators: int
    runs_per_point: int
    planned: int
    computed: int
    stored: int
    elapsed_s: float
    lost: int
    estimator_s: float = 0.0  # estimator wall time summed over the campaign's stored runs
    stale: int = 0  # computed runs that replaced rows made by other code
    committed: int = 0  # of the stored runs: served from the report's committed runs


@dataclass
class Rendered:
    out: Path
    files: list
    campaigns: list
    wall_s: float
    index: Path
    html: Path


class Report:
    """What a renderer gets: the spec, the campaigns' rows, and the document being built."""

    def __init__(self, spec: ReportSpec, size: str, executor: str, results, jobs, scheduler, out: Path, progress=None, committed: Path | None = None, recompute: bool = False):
        self.spec = spec
        self.committed = committed  # the published report's runs/ directory (compacted runs, one file per campaign)
        self.recompute = recompute
        self.differences: list[str] = []  # with recompute: committed rows that the recomputation does not reproduce
        self.size = size
        self.quick = size != "full"
        self.options = spec.options
        self.executor = executor
        self.results = Path(results)
        self.jobs = jobs
        self.scheduler = scheduler
        self.out = out
        self.progress = progress
        self.blocks: list[Block] = []
        self.files: list[str] = []
        self.runs: dict[str, CampaignRun] = {}
        self._data: dict[str, pd.DataFrame] = {}
        self._camps: dict = {}
        self.notes: list[str] = []  # header notes added by the renderer

    # --- data -------------------------------------------------------------------------------------
    def campaign(self, cid: str):
        if cid not in self._camps:
            self._camps[cid] = self.spec.campaign(cid, self.size)
        return self._camps[cid]

    def data(self, cid: str) -> pd.DataFrame:
        """The campaign's rows from the store (missing runs computed first; none with a warm store)."""
        if cid in self._data:
            return self._data[cid]
        from .runner import RunStats, run_campaign

        camp = self.campaign(cid)
        st = RunStats()
        t0 = time.perf_counter()
        cfile = self.committed / f"{camp.name}.parquet" if self.committed is not None else None
        served = None if self.recompute else cfile
        df = run_campaign(camp, executor=self.executor, results=self.results, jobs=self.jobs, scheduler=self.scheduler, quick=self.quick, progress=self.progress, stats=st, committed=served)
        if self.recompute and cfile is not None:
            self.differences += compare_rows(read_committed(cfile), df, camp.name)
        if st.lost:
            raise ReportError(f"campaign {camp.name}: {st.lost} run(s) could not be computed ({'; '.join(st.lost_messages[:2])}); render again to retry")
        est_s = float(np.nansum(df.groupby("key")["wall_time_s"].max().to_numpy(float))) if len(df) else 0.0
        self.runs[cid] = CampaignRun(cid, camp.name, len(camp.points), len(camp.estimators), camp.n_runs(self.quick), st.planned, st.computed, st.stored, time.perf_counter() - t0, st.lost, est_s, st.recomputed_stale, st.committed)
        self._data[cid] = df
        return df

    def labels(self, cid: str) -> list[str]:
        return [e.label for e in self.campaign(cid).estimators]

    def runs_per_point(self, cid: str) -> int:
        return self.campaign(cid).n_runs(self.quick)

    # --- document ---------------------------------------------------------------------------------
    def heading(self, text: str, level: int = 2):
        self.blocks.append(Block("h", {"text": text, "level": level}))

    def para(self, text: str):
        self.blocks.append(Block("p", {"text": text}))

    def bullets(self, items):
        self.blocks.append(Block("list", {"items": list(items)}))

    def figure(self, fig, slug: str, title: str, text: str = ""):
        """Save a matplotlib Figure as ``slug.png`` with its title and the text below it."""
        name = f"{slug}.png"
        path = self.out / name
        fig.savefig(path, dpi=int(self.options.get("dpi", 100)), bbox_inches="tight")
        self.files.append(name)
        self.blocks.append(Block("figure", {"file": name, "title": title, "text": text}))

    def table(self, df: pd.DataFrame, slug: str, title: str, text: str = "", floatfmt: str = ".4g", inline: bool = True):
        """Write ``slug.csv`` (full precision) and show it (rounded) in the document."""
        name = f"{slug}.csv"
        df.to_csv(self.out / name, index=False)
        self.files.append(name)
        self.blocks.append(Block("table", {"file": name, "title": title, "text": text, "df": df, "floatfmt": floatfmt, "inline": inline}))


# ---------------------------------------------------------------------------------------------------
# rendering
def _machine() -> str:
    return f"{platform.node() or 'unknown host'} ({os.cpu_count() or '?'} cores, {platform.system()} {platform.machine()}, Python {platform.python_version()})"


def _versions(frames) -> str:
    seen = {}
    for df in frames:
        if df is None or not len(df) or "estimator_name" not in df:
            continue
        for (n, v), _ in df.groupby(["estimator_name", "estimator_version"]):
            seen.setdefault(n, set()).add(str(v))
    return ", ".join(f"{n} {'/'.join(sorted(v))}" for n, v in sorted(seen.items())) or "none"


RUNS_DIR = "runs"
TIMING = ("wall_time_s", "real_time_factor")


def compare_rows(committed: pd.DataFrame, now: pd.DataFrame, campaign: str) -> list[str]:
    """Committed rows that ``now`` does not reproduce exactly (timing columns aside): "campaign key column"."""
    if not len(committed):
        return []
    a = committed.set_index(["key", "t_s"]).sort_index()
    b = now.set_index(["key", "t_s"]).sort_index()
    out = []
    missing = a.index.difference(b.index)
    out += [f"{campaign} {k} (not recomputed)" for k, _ in missing[:3]]
    common = a.index.intersection(b.index)
    for c in a.columns:
        if c in TIMING or c not in b.columns:
            continue
        x, y = a.loc[common, c], b.loc[common, c]
        same = (x == y) | (x.isna() & y.isna())
        if not bool(same.all()):
            k = same[~same].index[0][0]
            out.append(f"{campaign} {k} {c}")
    return out


def _relative(path) -> str:
    """A path as the reader can find it: relative to the working directory when under it."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


def _header(rep: Report, wall_s: float) -> list[str]:
    spec = rep.spec
    cmd = f"northbench report {spec.name}" + (" --quick" if rep.size == "quick" else "") + (" (test size)" if rep.size == "test" else "")
    computed = sum(r.computed for r in rep.runs.values())
    stored = sum(r.stored for r in rep.runs.values())
    lines = [f"# {spec.title}" + (" (quick)" if rep.size == "quick" else "") + (" (test size)" if rep.size == "test" else ""), ""]
    if spec.description:
        lines += [spec.description, ""]
    if spec.changes:
        lines += [f"**What changed:** {spec.changes}", ""]
    stale = sum(r.stale for r in rep.runs.values())
    lines += [
        f"- Rendered by `{cmd}` on {_machine()}, {_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}.",
        f"- Wall time {wall_s:.1f} s: {computed} run(s) computed now ({rep.executor} executor; {stale} of them replace stored rows made by other code), {stored} read from the results store (`{_relative(rep.results)}`) or the report's committed runs (`runs/`, {sum(r.committed for r in rep.runs.values())} of them).",
        f"- Estimator time summed over all {sum(r.planned for r in rep.runs.values())} runs in the store: {sum(r.estimator_s for r in rep.runs.values()):.0f} s "
        f"(what a render from an empty store costs in estimator time alone, before dividing by the workers; scenario generation and bounds come on top).",
        f"- Estimator versions: {_versions(rep._data.values())}.",
        "- Runs per point: " + "; ".join(f"{r.name}: **{r.runs_per_point}** ({r.points} point(s) x {r.estimators} estimator config(s) = {r.planned} runs)" for r in rep.runs.values()) + ".",
    ]
    for n in rep.notes:
        lines.append(f"- {n}")
    lines.append("")
    return lines


def _md_table(df: pd.DataFrame, floatfmt: str) -> str:
    try:
        return df.to_markdown(index=False, floatfmt=floatfmt)
    except ImportError:  # pragma: no cover - tabulate is a dependency
        return "```\n" + df.to_string(index=False) + "\n```"


def _markdown(rep: Report, wall_s: float) -> str:
    out = _header(rep, wall_s)
    for b in rep.blocks:
        d = b.data
        if b.kind == "h":
            out += ["#" * d["level"] + " " + d["text"], ""]
        elif b.kind == "p":
            out += [d["text"], ""]
        elif b.kind == "list":
            out += [f"- {x}" for x in d["items"]] + [""]
        elif b.kind == "figure":
            out += [f"**{d['title']}**", "", f"![{d['title']}]({d['file']})", ""]
            if d["text"]:
                out += [d["text"], ""]
        elif b.kind == "table":
            out += [f"**{d['title']}** ([{d['file']}]({d['file']}))", ""]
            if d["inline"]:
                out += [_md_table(d["df"], d["floatfmt"]), ""]
            if d["text"]:
                out += [d["text"], ""]
    return "\n".join(out).rstrip() + "\n"


_LINK = re.compile(r"\[([^\]]+)\]\(([^)\s]+)\)")
_IMG = re.compile(r"!\[([^\]]*)\]\(([^)\s]+\.png)\)")
_CSS = (
    "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;line-height:1.45;color:#222}"
    "img{max-width:100%}table{border-collapse:collapse;font-size:0.85em;margin:0.5em 0}"
    "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}th{background:#f3f3f3}code{background:#f3f3f3;padding:0 3px}"
)


def _html(rep: Report, wall_s: float) -> str:
    """index.md rendered by Python-Markdown (tables extension), self-contained: the figures embedded as
    data URIs, links to the CSV files shown as their names (the HTML references nothing outside itself)."""
    import markdown

    md = _markdown(rep, wall_s)

    def embed(m):
        data = base64.b64encode((rep.out / m.group(2)).read_bytes()).decode("ascii")
        return f"![{m.group(1)}](data:image/png;base64,{data})"

    md = _IMG.sub(embed, md)
    md = _LINK.sub(lambda m: m.group(1) if not m.group(2).startswith("data:") else m.group(0), md)
    body = markdown.markdown(md, extensions=["tables"], output_format="html")
    title = html.escape(rep.spec.title)
    return f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{title}</title><style>{_CSS}</style></head><body>\n{body}\n</body></html>\n'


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
        if p.parent in (out, out / RUNS_DIR) and p.is_file():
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


def default_out(spec: ReportSpec, size: str) -> Path:
    """reports/NAME (or NAME-quick, NAME-test) beside the spec file."""
    base = spec.path.parent if spec.path is not None else Path.cwd() / "reports"
    return base / (spec.name if size == "full" else f"{spec.name}-{size}")


def render(name, size: str = "full", executor: str = "processes", results=None, out=None, jobs=None, scheduler=None, progress=None, recompute: bool = False) -> Rendered:
    """Render report ``name`` (reports/NAME.toml or a path) at ``size`` into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    if size not in SIZES:
        raise ReportError(f"size: expected one of {', '.join(SIZES)}, got {size!r}")
    t0 = time.perf_counter()
    spec = load_spec(name)
    try:
        mod = importlib.import_module(f"compare.reports_lib.{spec.kind}")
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
        return _render_into(spec, mod, size, executor, results, out, stage, jobs, scheduler, progress, t0, recompute)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _render_into(spec, mod, size, executor, results, out: Path, stage: Path, jobs, scheduler, progress, t0: float, recompute: bool = False) -> Rendered:
    from .store import DEFAULT_RESULTS

    rep = Report(spec, size, executor, results if results is not None else DEFAULT_RESULTS, jobs, scheduler, stage, progress, committed=out / RUNS_DIR, recompute=recompute)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Mean of empty slice.*")
        warnings.filterwarnings("ignore", message=".*invalid value encountered.*")
        warnings.filterwarnings("ignore", message=".*divide by zero.*")
        warnings.filterwarnings("ignore", category=RuntimeWarning)
        mod.render(rep)
    wall = time.perf_counter() - t0
    (stage / "index.md").write_text(_markdown(rep, wall), encoding="utf-8")
    (stage / "index.html").write_text(_html(rep, wall), encoding="utf-8")
    if rep.differences:
        raise ReportError(f"--recompute: {len(rep.differences)} committed run(s) not reproduced, e.g. {rep.differences[0]}; the previous report is kept")
    runs = []
    for cid, df in rep._data.items():  # the runs, committed with the report: a re-render computes nothing
        name = f"{RUNS_DIR}/{rep.runs[cid].name}.parquet"
        write_compacted(df, stage / name)
        runs.append(name)
    files = rep.files + runs + ["index.md", "index.html"]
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
    )
    if getattr(args, "recompute", False):
        print(f"--recompute: every committed run of {args.name} reproduced bit-for-bit (timing columns aside)")
    computed = sum(r.computed for r in res.campaigns)
    stored = sum(r.stored for r in res.campaigns)
    figs = sum(1 for f in res.files if f.endswith(".png"))
    tabs = sum(1 for f in res.files if f.endswith(".csv"))
    stale = sum(getattr(r, "stale", 0) for r in res.campaigns)
    print(f"{res.index} and {res.html.name}: {figs} figure(s), {tabs} table(s); {computed} run(s) computed ({stale} replacing rows made by other code), {stored} from the store; {res.wall_s:.1f} s")
    return 0


# ---------------------------------------------------------------------------------------------------
# helpers for renderers
def fmt(x, digits: int = 3) -> str:
    """A number for the text: 3 significant digits, 'n/a' when not finite."""
    try:
        x = float(x)
    except (TypeError, ValueError):
        return str(x)
    if not math.isfinite(x):
        return "∞" if x == math.inf else "n/a"
    if x == 0:
        return "0"
    if abs(x) >= 1000:
        return f"{x:.0f}"
    return f"{x:.{digits}g}"


def pct(x) -> str:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return str(x)
    return f"{100 * x:.0f}%" if math.isfinite(x) else "n/a"
