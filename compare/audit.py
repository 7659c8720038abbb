"""The audit: recompute a random sample of a report's committed runs and compare them with what is committed.

The behaviour lock (compare.lock) covers every configuration once; the audit covers what a probe set
misses — other grid points, other seeds, other evaluation times. ``northbench report NAME --audit
FRACTION`` draws that fraction of each campaign's (grid point, seed) units (at least one), with a seed
that is printed (``--audit-seed`` or ``NORTHBENCH_AUDIT_SEED`` reproduces it; a fresh one otherwise),
recomputes every committed run of the drawn units and compares each committed column with the
recomputation within the lock's tolerance (compare.lock.TOLERANCE: a committed row made on another
machine passes; an altered or wrongly keyed one does not). Nothing is written.
"""

from __future__ import annotations

import math
import os
import secrets
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from . import committed as committed_files
from .lock import SIGMA_OF, within

SEED_ENV = "NORTHBENCH_AUDIT_SEED"
COMPARED = committed_files.VALUE_COLUMNS + committed_files.SCENARIO_VALUES + committed_files.DERIVED
EXACT = committed_files.FLAG_COLUMNS + ("bound_kind", "error", "estimator_version", "params")


@dataclass
class AuditResult:
    report: str
    seed: int
    fraction: float
    units: int = 0
    runs: int = 0
    planned: int = 0
    differences: list[str] = field(default_factory=list)
    wall_s: float = 0.0


def audit_seed(seed=None) -> int:
    if seed is not None:
        return int(seed)
    env = os.environ.get(SEED_ENV)
    return int(env) if env else secrets.randbelow(2**31)


def sample_units(units: list, fraction: float, rng: np.random.Generator) -> list:
    """``fraction`` of ``units`` (at least one), drawn without replacement, in campaign order."""
    if not units:
        return []
    k = min(len(units), max(1, math.ceil(fraction * len(units))))
    pick = np.sort(rng.choice(len(units), size=k, replace=False))
    return [units[i] for i in pick]


def differences(committed: pd.DataFrame, now: pd.DataFrame, campaign: str) -> list[str]:
    """Committed rows that ``now`` (both as compare.committed views) does not reproduce within tolerance."""
    a = committed.set_index(["key", "t_s"]).sort_index()
    b = now.set_index(["key", "t_s"]).sort_index()
    out = [f"{campaign} run {k} at t = {t:g} s: committed, not recomputed" for k, t in a.index.difference(b.index)[:3]]
    common = a.index.intersection(b.index)
    where = lambda i: f"{campaign}/{a.at[i, 'estimator']} point {a.at[i, 'point']} seed {a.at[i, 'seed_index']} t = {i[1]:g} s (run {i[0]})"  # noqa: E731
    for c in COMPARED:
        sig = SIGMA_OF.get(c)
        ok = within(c, a.loc[common, c].to_numpy(float), b.loc[common, c].to_numpy(float), a.loc[common, sig].to_numpy(float) if sig else None)
        x, y = a.loc[common, c].to_numpy(float), b.loc[common, c].to_numpy(float)
        for i in np.flatnonzero(~ok)[:3]:
            out.append(f"{where(common[i])} {c}: committed {x[i]!r}, recomputed {y[i]!r}")
    for c in EXACT:
        if c in a and c in b:
            x, y = a.loc[common, c], b.loc[common, c]
            bad = ~((x == y) | (x.isna() & y.isna())).to_numpy()
            for i in np.flatnonzero(bad)[:3]:
                out.append(f"{where(common[i])} {c}: committed {x.iloc[i]!r}, recomputed {y.iloc[i]!r}")
    return out


def audit(name: str, fraction: float, seed=None, executor: str = "processes", jobs=None, scheduler=None, runs_dir=None) -> AuditResult:
    """Recompute ``fraction`` of report ``name``'s committed units and compare (see the module)."""
    from .executors import iter_units
    from .report import committed_runs, default_out
    from .report_spec import ReportError, load_spec

    if not (isinstance(fraction, (int, float)) and 0 < fraction <= 1):
        raise ReportError(f"--audit: expected a fraction in (0, 1], got {fraction!r}")
    t0 = time.perf_counter()
    spec = load_spec(name)
    runs_dir = runs_dir if runs_dir is not None else committed_runs(spec, "full", default_out(spec, "full"))
    res = AuditResult(spec.name, audit_seed(seed), float(fraction))
    rng = np.random.default_rng(res.seed)
    for cid in spec.campaigns:
        camp = spec.campaign(cid, "full")
        runs, layer = committed_files.read(runs_dir, camp.name)
        if not len(runs):
            raise ReportError(f"{runs_dir}: no committed runs of campaign {camp.name} to audit (render the report first)")
        have = set(runs["key"])
        units = list(camp.units())
        res.planned += sum(len(u.tasks) for u in units)
        drawn = sample_units(units, fraction, rng)
        missing = [t.key for u in drawn for t in u.tasks if t.key not in have]
        res.differences += [f"{camp.name} run {k}: today's key is not committed (a declared version was bumped, or the configuration changed)" for k in missing[:3]]
        for u in drawn:
            u.tasks = [t for t in u.tasks if t.key in have]
        drawn = [u for u in drawn if u.tasks]
        rows = []
        for u, out in iter_units(iter(drawn), executor, jobs, scheduler):
            if isinstance(out, BaseException):
                res.differences.append(f"{camp.name} point {u.point_json} seed {u.seed_index}: recomputation failed ({type(out).__name__}: {out})")
                continue
            rows += [pd.DataFrame(cols) for _, cols, _ in out]
        res.units += len(drawn)
        res.runs += sum(len(u.tasks) for u in drawn)
        if rows:
            now = committed_files.view(pd.concat(rows, ignore_index=True))
            keys = set(now["key"])
            mine = committed_files.expand(runs[runs["key"].isin(keys)].reset_index(drop=True), layer)
            res.differences += differences(mine, now, camp.name)
    res.wall_s = time.perf_counter() - t0
    return res


def audit_command(args) -> int:
    res = audit(args.name, args.audit, seed=getattr(args, "audit_seed", None), executor=getattr(args, "executor", None) or "processes", jobs=getattr(args, "jobs", None), scheduler=getattr(args, "scheduler", None))
    head = f"audit {res.report}: seed {res.seed}, {res.runs} of {res.planned} committed runs ({res.units} units, fraction {res.fraction:g}) recomputed in {res.wall_s:.1f} s"
    if res.differences:
        print(f"{head}: {len(res.differences)} differ beyond the lock's tolerance")
        for d in res.differences[:20]:
            print(f"  {d}")
        print(f"northbench: error: audit of {res.report} failed (seed {res.seed}): {res.differences[0]}", flush=True)
        return 1
    print(f"{head}: every one within the lock's tolerance")
    return 0
