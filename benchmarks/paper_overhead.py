"""Where a paper run's time goes besides the estimator: generation, bounds, registry, rows, store write.

    python benchmarks/paper_overhead.py [--units 4] [--report paper]

For each campaign of the report (full size), the first ``--units`` units (seed indices 0.., first grid
point) are executed in this process as a campaign worker executes them (``compare.execute.execute_unit``)
and their rows written to a temporary results store as the campaign's parent process writes them
(``ResultsStore.write``). Each phase is timed by wrapping the function that does it:

- ``generate``: the scenario's record and truth (``scenarios.generate``);
- ``bounds``: ``scenarios.crlb.bound_model`` and ``heading_bound``;
- ``registry``: ``estimators.registry.load`` (a name to its class; the entry points are read once per process);
- ``estimator``: ``Estimator.align``;
- ``rows``: the rest of ``execute_unit`` (metrics, row building, the aid draws);
- ``write``: the store write of each run (Parquet, zstd, fsync, rename).

One warm-up unit per campaign is executed first and not counted (imports, first calls). Printed per
campaign: ms per run for each phase, and the share that is not estimator time; the last lines scale by
the report's runs for the CPU-s of a render from an empty store.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

PHASES = ("generate", "bounds", "registry", "estimator", "rows", "write")


def _wrap(owner, name: str, acc: dict, phase: str, depth: list):
    """Replace owner.name by a timer that adds its time to acc[phase] (outermost call only)."""
    fn = getattr(owner, name)

    def timed(*a, **k):
        if depth[0]:
            return fn(*a, **k)
        depth[0] += 1
        t0 = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            acc[phase] += time.perf_counter() - t0
            depth[0] -= 1

    setattr(owner, name, timed)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--units", type=int, default=4)
    p.add_argument("--report", default="paper")
    a = p.parse_args(argv)

    import northbench.scenarios as scen
    from northbench.compare.execute import execute_unit
    from northbench.compare.report_spec import load_spec
    from northbench.compare.store import ResultsStore
    from northbench.estimators import registry
    from northbench.estimators.base import Estimator
    from northbench.scenarios import crlb

    acc: dict = defaultdict(float)
    depth = {ph: [0] for ph in PHASES}
    _wrap(scen, "generate", acc, "generate", depth["generate"])
    _wrap(crlb, "bound_model", acc, "bounds", depth["bounds"])
    _wrap(crlb, "heading_bound", acc, "bounds", depth["bounds"])
    _wrap(registry, "load", acc, "registry", depth["registry"])
    _wrap(Estimator, "align", acc, "estimator", depth["estimator"])

    spec = load_spec(a.report)
    total = defaultdict(float)
    print(f"{'campaign':<28}{'runs':>7}" + "".join(f"{ph:>11}" for ph in PHASES) + "   not estimator")
    with tempfile.TemporaryDirectory() as tmp:
        for cid in spec.campaigns:
            camp = spec.campaign(cid, "full")
            store = ResultsStore(tmp, camp.name)
            units = camp.units()
            warm = next(units)
            for key, cols, grid in execute_unit(warm):
                store.write(key, cols, grid)
            acc.clear()
            runs = 0
            unit_s = 0.0
            for _, u in zip(range(a.units), units):
                t0 = time.perf_counter()
                res = execute_unit(u)
                unit_s += time.perf_counter() - t0
                t0 = time.perf_counter()
                for key, cols, grid in res:
                    store.write(key, cols, grid)
                acc["write"] += time.perf_counter() - t0
                runs += len(u.tasks)
            acc["rows"] = unit_s - acc["generate"] - acc["bounds"] - acc["registry"] - acc["estimator"]
            per_run = {ph: acc[ph] / runs for ph in PHASES}
            other = sum(v for ph, v in per_run.items() if ph != "estimator")
            planned = len(camp.keys())
            print(f"{camp.name:<28}{planned:>7}" + "".join(f"{1e3 * per_run[ph]:>8.1f} ms" for ph in PHASES) + f"   {other / (other + per_run['estimator']):>6.1%}", flush=True)
            for ph in PHASES:
                total[ph] += per_run[ph] * planned
    est = total["estimator"]
    other = sum(v for ph, v in total.items() if ph != "estimator")
    print(f"the report from an empty store: estimator {est:.0f} CPU-s, the rest {other:.0f} CPU-s ("
          + ", ".join(f"{ph} {total[ph]:.0f}" for ph in PHASES if ph != "estimator") + ")")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
