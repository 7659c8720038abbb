"""Results-store load per run: one file per run against the compacted campaign, side by side.

    python benchmarks/store_load.py [--results results] [--campaign mixed] [--report mixed]

Copies the campaign's directory to a temporary folder, times ``ResultsStore.load`` of the campaign's
keys from the run files, compacts the copy (``ResultsStore.compact``) and times the load again.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from northbench.compare.report import load_spec
from northbench.compare.store import ResultsStore


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--results", type=Path, default=Path("results"))
    p.add_argument("--report", default="mixed")
    p.add_argument("--campaign", default="mixed", help="the campaign id within the report spec")
    a = p.parse_args(argv)
    camp = load_spec(a.report).campaign(a.campaign, "full")
    keys = camp.keys()
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copytree(a.results / camp.name, Path(tmp) / camp.name)
        s = ResultsStore(tmp, camp.name)
        t = time.perf_counter()
        files = s.load(keys)
        t_files = time.perf_counter() - t
        s.compact()
        t = time.perf_counter()
        comp = s.load(keys)
        t_comp = time.perf_counter() - t
    n = len(keys)
    print(f"{camp.name}: {n} runs; one file per run {1e3 * t_files / n:.3f} ms/run, compacted {1e3 * t_comp / n:.4f} ms/run ({t_files / t_comp:.0f}x); rows equal: {len(files) == len(comp)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
