"""Run a campaign into the results store: serially, on local processes, or on a Dask cluster.

The unit of work is one (grid point, seed): the scenario is generated once, its Cramér–Rao bound
computed once, and every estimator of the campaign whose run key is not yet in the store runs on
that same data (compare.execute). Estimators get the sensor model's priors as their noise model and
never the truth.

Executors (``executor=``): ``serial``, ``processes`` (default) or ``dask`` (compare.executors).

Only a bounded number of units is in flight, and each result is written to its own Parquet file as
soon as it arrives (compare.store), so memory does not grow with the number of runs, and the same
campaign gives bit-identical rows on every executor (timing columns aside). Ctrl-C stops cleanly:
what is written stays, the rest is computed by the next run. A tqdm progress bar is shown when
stderr is a terminal; a summary table (per grid point × estimator, last evaluation time) is printed
at the end.

Python API: ``run_campaign(campaign, executor="serial", results=None, jobs=None, scheduler=None,
quick=False) -> DataFrame`` (the campaign's rows, from the store). CLI: ``run_command(args)``.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path


from .campaign import Campaign, CampaignError, Unit, canonical_json, content_hash, load_campaign, run_seed  # noqa: F401 (CampaignError re-exported)
from .execute import _err, execute_unit  # noqa: F401 (execute_unit re-exported)
from .executors import EXECUTORS, iter_units
from .metrics import summarize
from . import committed as committed_files
from .store import DEFAULT_RESULTS, ResultsStore, StoreWarning

# ---------------------------------------------------------------------------------------------------
def _progress(total: int, enabled):
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled or total == 0:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="run", file=sys.stderr, dynamic_ncols=True, leave=False)


class RunStats:
    def __init__(self):
        self.planned = 0
        self.stored = 0
        self.committed = 0  # of the stored: served from a report's committed runs
        self.committed_keys: set = set()  # their keys
        self.computed = 0
        self.recomputed_stale = 0  # computed runs that replace a stored row of an earlier declared version
        self.lost = 0
        self.lost_messages: list[str] = []
        self.elapsed_s = 0.0
        self.interrupted = False


def run_campaign(
    campaign,
    executor: str = "serial",
    results=None,
    jobs: int | None = None,
    scheduler: str | None = None,
    quick: bool = False,
    progress: bool | None = None,
    stats: RunStats | None = None,
    committed=None,
):
    """Run ``campaign`` (a Campaign, a mapping, a TOML path or a bare name) into the results store.

    Computes only the runs whose key has no valid file under ``results/<campaign>/`` (default
    ./results) nor a row among the ``committed`` runs (a report's ``runs/`` directory, compare.committed),
    and returns this campaign's rows (all its keys, computed now or before) as a DataFrame in the
    compare.store schema (rows served from the committed runs in their committed columns).
    """
    camp: Campaign = load_campaign(campaign)
    if executor not in EXECUTORS:
        raise ValueError(f"executor: expected one of {', '.join(EXECUTORS)}, got {executor!r}")
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ValueError(f"--jobs: expected a positive number of workers, got {jobs!r}")
    if scheduler and executor != "dask":
        raise ValueError("--scheduler: a Dask scheduler address needs --executor dask")
    st = stats if stats is not None else RunStats()
    t0 = time.perf_counter()
    store = ResultsStore(results if results is not None else DEFAULT_RESULTS, camp.name)
    if store.root.exists() and not store.root.is_dir():
        raise ValueError(f"--results {store.root}: exists and is not a directory")
    if store.dir.exists() and not store.dir.is_dir():
        raise ValueError(f"{store.dir}: exists and is not a directory")
    all_keys = camp.keys(quick)
    st.planned = len(all_keys)
    done = store.scan(set(all_keys), retire=True)
    stale_ids = store.retired_run_ids(set(camp.run_ids(quick)), all_keys)
    kept = None
    stale_slots: set = set()  # (point, estimator, seed) of committed runs under another key: their recomputation replaces them
    if committed is not None:
        runs, layer = committed_files.read(committed, camp.name)
        wanted = runs["key"].isin(set(all_keys)).to_numpy(bool) if len(runs) else []
        stale_slots = set(zip(*(runs.loc[~wanted, c] for c in ("point", "estimator", "seed_index")))) if len(runs) else set()
        runs = runs[wanted].reset_index(drop=True) if len(runs) else runs
        kept = committed_files.expand(runs, layer) if len(runs) else None
    from_commit = set(kept["key"]) - done if kept is not None else set()
    done |= from_commit
    st.stored = len(done)
    st.committed = len(from_commit)
    st.committed_keys = from_commit
    todo = st.planned - st.stored

    def units():
        for u in camp.units(quick):
            missing = [t for t in u.tasks if t.key not in done]
            if missing:
                u.tasks = missing
                yield u

    bar = _progress(todo, progress)
    stream = iter(()) if todo == 0 else iter_units(units(), executor, jobs, scheduler)  # nothing to compute: no pool, no cluster
    try:
        for u, res in stream:
            if isinstance(res, BaseException):
                st.lost += len(u.tasks)
                st.lost_messages.append(f"point {u.point_json} seed {u.seed_index}: {_err(res)}")
            else:
                for key, cols, grid_keys in res:
                    store.write(key, cols, grid_keys)
                    st.computed += 1
                    st.recomputed_stale += cols["run_id"][0] in stale_ids or (cols["point"][0], cols["estimator"][0], cols["seed_index"][0]) in stale_slots
            if bar is not None:
                bar.update(len(u.tasks))
    except KeyboardInterrupt:
        st.interrupted = True
        raise
    finally:
        close = getattr(stream, "close", None)
        if close is not None:
            close()
        if bar is not None:
            bar.close()
        st.elapsed_s = time.perf_counter() - t0
    local = store.load([k for k in all_keys if k not in from_commit])
    if not from_commit:
        return local
    import pandas as pd

    served = kept[kept["key"].isin(from_commit)]
    # an empty local frame has no grid columns: concatenating it would turn integer grid values into floats
    both = pd.concat([served, local], ignore_index=True) if len(local) else served
    return both.sort_values(["campaign", "point", "estimator", "seed_index", "t_s"], kind="stable").reset_index(drop=True)


# ---------------------------------------------------------------------------------------------------
SUMMARY_COLUMNS = [
    ("point", "point"),
    ("estimator", "estimator"),
    ("t_s", "t (s)"),
    ("runs", "runs"),
    ("rms_initial_deg", "RMS init (deg)"),
    ("crlb_initial_deg", "CRLB (deg)"),
    ("efficiency_initial", "efficiency"),
    ("nees_initial_mean", "NEES init"),
    ("failure_rate", "fail"),
    ("wall_time_s", "wall (s)"),
]


def summary_table(df, order=None) -> str:
    """The end-of-run table: per grid point × estimator at the last evaluation time."""
    import json

    if df is None or len(df) == 0:
        return "(no results)"
    s = summarize(df, by=("point", "estimator"), at="last", n_boot=0)  # the table shows no intervals
    if order:
        rank = {lab: i for i, lab in enumerate(order)}
        s = s.assign(_r=s["estimator"].map(lambda x: rank.get(x, len(rank)))).sort_values(["point", "_r"], kind="stable").drop(columns="_r")

    def pt(p):
        try:
            d = json.loads(p)
        except Exception:
            return str(p)
        return ", ".join(f"{k}={v}" for k, v in d.items()) or "-"

    s = s.assign(point=s["point"].map(pt))
    t = s[[c for c, _ in SUMMARY_COLUMNS]].rename(columns=dict(SUMMARY_COLUMNS))
    t["fail"] = (100 * t["fail"]).map(lambda x: f"{x:.0f}%")
    try:
        from tabulate import tabulate

        return tabulate(t, headers="keys", tablefmt="simple", showindex=False, floatfmt=".4g")
    except ImportError:  # pragma: no cover
        return t.to_string(index=False)


def run_command(args) -> int:
    """``northbench run CAMPAIGN [--executor E] [--scheduler A] [-j N] [--results DIR] [--quick]``."""
    camp = load_campaign(args.campaign)
    results = getattr(args, "results", None) or DEFAULT_RESULTS
    executor = getattr(args, "executor", None) or "processes"
    quick = bool(getattr(args, "quick", False))
    st = RunStats()

    def show(message, category, filename, lineno, file=None, line=None):
        print(f"northbench: warning: {message}", file=sys.stderr)

    with warnings.catch_warnings():
        warnings.simplefilter("always", StoreWarning)
        warnings.showwarning = show
        try:
            df = run_campaign(camp, executor=executor, results=results, jobs=getattr(args, "jobs", None), scheduler=getattr(args, "scheduler", None), quick=quick, stats=st)
        except KeyboardInterrupt:
            print(
                f"northbench: interrupted: {st.stored + st.computed} of {st.planned} runs are in {Path(results) / camp.name}; run again to finish",
                file=sys.stderr,
            )
            return 130
    n = camp.n_runs(quick)
    print(
        f"{camp.name}: {st.planned} runs ({len(camp.points)} point(s) x {n} seed(s) x {len(camp.estimators)} estimator(s)); "
        f"{st.computed} computed, {st.stored} already stored ({st.recomputed_stale} of the computed replace rows of an earlier declared version); {executor} executor, {st.elapsed_s:.1f} s; results in {Path(results) / camp.name}"
    )
    print(summary_table(df, order=[e.label for e in camp.estimators]))
    if st.lost:
        for m in st.lost_messages[:5]:
            print(f"northbench: warning: unit lost: {m}", file=sys.stderr)
        print(f"northbench: error: {st.lost} run(s) could not be computed (see the warnings above); run again to retry", file=sys.stderr)
        return 1
    return 0
