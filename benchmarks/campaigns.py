"""Campaign throughput and memory: executors side by side on the same campaign, in one run.

    python benchmarks/campaigns.py [--runs 200] [--rounds 2]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def campaign(runs: int, estimator: str = "isam2", duration: float = 600.0) -> dict:
    """Half carousel, half random yaw, tactical grade, 100 Hz: the paper's 10-min records by default."""
    return {
        "campaign": {"name": f"bench{runs}", "runs": runs // 2, "seed": 5, "eval_times_s": [duration]},
        "scenario": {"duration_s": duration, "rate_hz": 100, "grade": "tactical"},
        "grid": {"motion": ["carousel", "random-yaw"]},
        "estimator": [{"name": estimator}],
    }


def throughput(runs: int, rounds: int = 2):
    """Best wall time (s) per executor over ``rounds`` rounds, the executors' order rotated each round:
    on a shared machine the load drifts by tens of percent over minutes."""
    from northbench.compare.campaign import Campaign
    from northbench.compare.runner import run_campaign

    order = ["serial", "processes", "dask"]
    out = {}
    for r in range(rounds):
        for ex in order[r % 3 :] + order[: r % 3]:
            with tempfile.TemporaryDirectory() as d:
                t0 = time.perf_counter()
                run_campaign(Campaign.from_mapping(campaign(runs)), executor=ex, jobs=2, results=d)
                out[ex] = min(out.get(ex, np.inf), time.perf_counter() - t0)
    return out


PEAK = """
import json, resource, sys, tempfile
sys.path.insert(0, {root!r})
from benchmarks.campaigns import campaign
from northbench.compare.campaign import Campaign
from northbench.compare.runner import run_campaign
with tempfile.TemporaryDirectory() as d:
    run_campaign(Campaign.from_mapping(campaign({runs}, "coarse", 20.0)), executor="serial", results=d)
print(json.dumps(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss))
"""


def peak_rss_kib(runs: int) -> int:
    r = subprocess.run([sys.executable, "-c", PEAK.format(root=str(ROOT), runs=runs)], capture_output=True, text=True, check=True)
    return int(r.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args(argv)
    t = throughput(a.runs, a.rounds)
    print(f"campaign of {a.runs} isam2 runs (10-min records at 100 Hz), best of {a.rounds} rounds: serial {t['serial']:.1f} s, 2 processes {t['processes']:.1f} s "
          f"({t['serial']/t['processes']:.2f}x), Dask LocalCluster of 2 {t['dask']:.1f} s ({t['serial']/t['dask']:.2f}x)")
    m100, m1000 = peak_rss_kib(100), peak_rss_kib(1000)
    print(f"peak RSS of a serial campaign: 100 runs {m100/1024:.0f} MiB, 1000 runs {m1000/1024:.0f} MiB (ratio {m1000/m100:.2f})")


if __name__ == "__main__":
    main()
