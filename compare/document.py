"""The document a renderer builds (headings, text, figures, tables) and its Markdown and HTML forms.

``Report`` is what a renderer gets: the spec, the campaigns' rows (computed or read), and the blocks it
appends. ``markdown`` and ``html`` write the document with the header every report carries (machine,
wall time, runs computed and read, versions, runs per point, what changed); the HTML is the Markdown
rendered by Python-Markdown, linking the figures and tables beside it (or self-contained on request).
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import math
import os
import platform
import re
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .report_spec import ReportError, ReportSpec
from . import committed as committed_files
from .store import NOT_REPRODUCED
from .version import suite_version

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
    stale: int = 0  # computed runs that replaced rows of an earlier declared version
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
        self.committed = committed  # the published report's runs/ directory (compare.committed)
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
        self._data: dict[str, pd.DataFrame] = {}  # what the renderer reads (compare.committed.view)
        self.lean: dict[str, tuple[pd.DataFrame, pd.DataFrame]] = {}  # the committed form of each campaign's rows
        self.timings: dict[str, pd.DataFrame] = {}  # each campaign's committed timings
        self._committed_timings: pd.DataFrame | None = None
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
        served = None if self.recompute else self.committed
        df = run_campaign(camp, executor=self.executor, results=self.results, jobs=self.jobs, scheduler=self.scheduler, quick=self.quick, progress=self.progress, stats=st, committed=served)
        if st.lost:
            raise ReportError(f"campaign {camp.name}: {st.lost} run(s) could not be computed ({'; '.join(st.lost_messages[:2])}); render again to retry")
        runs, layer = committed_files.lean(df) if len(df) else committed_files.read(None, camp.name)
        if self.recompute and self.committed is not None:
            self.differences += compare_rows(committed_files.expand(*committed_files.read(self.committed, camp.name)), committed_files.expand(runs, layer), camp.name)
        if self._committed_timings is None:  # the committed timings file, read once per render
            self._committed_timings = committed_files.read_timings(self.committed)
        old = self._committed_timings
        old = old[old["campaign"] == camp.name] if len(old) else old
        by_label = df.groupby("estimator")["key"].agg(set) if len(df) else {}
        kept = {(camp.name, lab) for lab, keys in dict(by_label).items() if keys <= st.committed_keys}
        timings = committed_files.merged_timings(old, committed_files.timings_of(df), kept)
        self.lean[cid] = (runs, layer)
        self.timings[cid] = timings
        view = committed_files.expand(runs, layer, timings) if len(df) else df
        self.runs[cid] = CampaignRun(cid, camp.name, len(camp.points), len(camp.estimators), camp.n_runs(self.quick), st.planned, st.computed, st.stored, time.perf_counter() - t0, st.lost, committed_files.estimator_seconds(timings), st.recomputed_stale, st.committed)
        self._data[cid] = view
        return view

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
        fig.savefig(path, dpi=int(self.options.get("dpi", 100)))  # the figures lay themselves out (constrained): one draw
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
        f"- Wall time {wall_s:.1f} s: {computed} run(s) computed now ({rep.executor} executor; {stale} of them replace stored rows of an earlier declared version), {stored} read from the results store (`{_relative(rep.results)}`) or the report's committed runs (`runs/`, {sum(r.committed for r in rep.runs.values())} of them).",
        f"- Estimator time summed over all {sum(r.planned for r in rep.runs.values())} runs in the store: {sum(r.estimator_s for r in rep.runs.values()):.0f} s "
        f"(what a render from an empty store costs in estimator time alone, before dividing by the workers; scenario generation and bounds come on top).",
        f"- northbench {suite_version()}; estimator versions: {_versions(rep._data.values())}.",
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


def markdown_document(rep: Report, wall_s: float) -> str:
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


def html_document(rep: Report, wall_s: float, standalone: bool = False) -> str:
    """index.md rendered by Python-Markdown (tables extension). The figures and CSV tables are linked
    beside it (what is committed: no figure stored twice); ``standalone``: self-contained instead, the
    figures embedded as data URIs and the links to the CSV files shown as their names."""
    import markdown

    md = markdown_document(rep, wall_s)
    if standalone:

        def embed(m):
            data = base64.b64encode((rep.out / m.group(2)).read_bytes()).decode("ascii")
            return f"![{m.group(1)}](data:image/png;base64,{data})"

        md = _IMG.sub(embed, md)
        md = _LINK.sub(lambda m: m.group(1) if not m.group(2).startswith("data:") else m.group(0), md)
    body = markdown.markdown(md, extensions=["tables"], output_format="html")
    title = html.escape(rep.spec.title)
    return f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{title}</title><style>{_CSS}</style></head><body>\n{body}\n</body></html>\n'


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


def compare_rows(committed: pd.DataFrame, now: pd.DataFrame, campaign: str) -> list[str]:
    """Committed rows that ``now`` does not reproduce exactly (timing and provenance columns aside): "campaign key column"."""
    if not len(committed):
        return []
    a = committed.set_index(["key", "t_s"]).sort_index()
    b = now.set_index(["key", "t_s"]).sort_index()
    out = []
    missing = a.index.difference(b.index)
    out += [f"{campaign} {k} (not recomputed)" for k, _ in missing[:3]]
    common = a.index.intersection(b.index)
    for c in a.columns:
        if c in NOT_REPRODUCED or c not in b.columns:
            continue
        x, y = a.loc[common, c], b.loc[common, c]
        same = (x == y) | (x.isna() & y.isna())
        if not bool(same.all()):
            k = same[~same].index[0][0]
            out.append(f"{campaign} {k} {c}")
    return out


