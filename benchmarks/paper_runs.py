"""Cost of one run of each of the paper report's estimator configurations, and of the whole report.

    python benchmarks/paper_runs.py [--against DIR [--against-python PY]] [--repeat 3] [--skip-fine-spatial]

One 10-min, 100-Hz random-yaw record (the paper's scenario, σ = 3°/h) per model; each configuration of
reports/paper.toml aligned at its five evaluation times, best of ``--repeat``, in a process set up as a
campaign worker is (one BLAS thread, the allocator thresholds of compare/allocator.py). With ``--against DIR``
(another checkout, e.g. a worktree of an earlier commit) each configuration is timed in that tree too,
alternately in fresh interpreters, and the ratio printed. The last line multiplies by the runs of
reports/paper.toml (500 runs per point on every curve) for the estimator CPU time of a render from an
empty store (generation, bounds and row writing come on top: benchmarks/paper_overhead.py).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# label → (gyro axes, lm hyper-parameters, runs in reports/paper.toml)
CONFIGS = {
    "planar-1s-zeroth": ("xz", {"model": "planar", "bin_s": 1.0, "compensation": "zeroth"}, 3000),
    "planar-1s-exact": ("xz", {"model": "planar", "bin_s": 1.0, "compensation": "exact"}, 3000),
    "planar-10s-zeroth": ("xz", {"model": "planar", "bin_s": 10.0, "compensation": "zeroth"}, 3000),
    "planar-10s-exact": ("xz", {"model": "planar", "bin_s": 10.0, "compensation": "exact"}, 3000),
    "planar-0.1s-zeroth": ("xz", {"model": "planar", "bin_s": 0.1, "compensation": "zeroth"}, 3000),
    "planar-0.1s-exact": ("xz", {"model": "planar", "bin_s": 0.1, "compensation": "exact"}, 500),
    "spatial-1s-exact": ("xyz", {"bin_s": 1.0, "compensation": "exact"}, 3000),
    "spatial-10s-exact": ("xyz", {"bin_s": 10.0, "compensation": "exact"}, 3000),
    "spatial-1s-zeroth": ("xyz", {"bin_s": 1.0, "compensation": "zeroth"}, 3000),
    "spatial-10s-zeroth": ("xyz", {"bin_s": 10.0, "compensation": "zeroth"}, 3000),
    "spatial-0.1s-exact": ("xyz", {"bin_s": 0.1, "compensation": "exact"}, 500),
}

# the paper's scenario (σ = 3°/h) as one 10-min record per gyro-axes set, its seed and evaluation times
RECORD = {"motion": "random-yaw", "bandwidth": 5, "latitude_deg": 40, "duration_s": 600, "rate_hz": 100, "grade": "tactical", "gyro_sigma_deg_h": 3}
SEED = 11
EVAL_TIMES = [30.0, 60.0, 120.0, 300.0, 600.0]

INNER = r"""
import json, sys, time
axes, params, repeat, namespaced = sys.argv[1], json.loads(sys.argv[2]), int(sys.argv[3]), sys.argv[4] == "1"
record, seed, eval_times = json.loads(sys.argv[5]), int(sys.argv[6]), json.loads(sys.argv[7])
try:  # as a campaign worker does (compare/allocator.py), where the tree has it
    from northbench.compare import allocator
    allocator.tune()
except ImportError:
    pass
if namespaced:
    from northbench.scenarios import ScenarioSpec, generate
    from northbench.estimators.registry import make
else:  # a tree before 0.2.0
    from scenarios import ScenarioSpec, generate
    from estimators.registry import make
spec = ScenarioSpec(**record, gyro_axes=axes)
rec, tr = generate(spec, seed)
best = float("inf")
for _ in range(repeat):
    est = make("lm", **params)
    t0 = time.perf_counter()
    est.align(rec, tr.latitude, tr.sensor.prior() if hasattr(tr.sensor, "prior") else tr.sensor, eval_times)
    best = min(best, time.perf_counter() - t0)
print(best)
"""


def _time(tree: Path, axes: str, params: dict, repeat: int, python: str = sys.executable) -> float:
    from northbench.compare.executors import THREAD_ENV

    env = {**os.environ, **THREAD_ENV, "PYTHONPATH": str(tree)}  # a campaign worker's one BLAS thread
    namespaced = "1" if (tree / "northbench" / "__init__.py").is_file() else "0"
    r = subprocess.run([python, "-c", INNER, axes, json.dumps(params), str(repeat), namespaced, json.dumps(RECORD), str(SEED), json.dumps(EVAL_TIMES)], cwd=tree, env=env, capture_output=True, text=True, check=True)
    return float(r.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--against", type=Path)
    p.add_argument("--against-python", default=sys.executable, help="the interpreter of the other tree's environment (its own installed entry points)")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--skip-fine-spatial", action="store_true", help="leave out spatial-0.1s-exact (~20 s a run)")
    a = p.parse_args(argv)
    trees = [("this tree", ROOT)] + ([("against", a.against.resolve())] if a.against else [])
    print(f"{'configuration':<20}" + "".join(f"{n:>12}" for n, _ in trees) + ("     ratio" if a.against else ""))
    total = {n: 0.0 for n, _ in trees}
    for label, (axes, params, runs) in CONFIGS.items():
        if a.skip_fine_spatial and label == "spatial-0.1s-exact":
            continue
        t = {}
        for name, tree in trees:  # alternately, per configuration
            t[name] = _time(tree, axes, params, a.repeat, a.against_python if name == "against" else sys.executable)
            total[name] += t[name] * runs
        row = f"{label:<20}" + "".join(f"{t[n]:>10.3f} s" for n, _ in trees)
        if a.against:
            row += f"   {t['this tree'] / t['against']:>6.2f}x"
        print(row, flush=True)
    for name, _ in trees:
        print(f"{name}: the paper as specified (500 runs per point) ≈ {total[name]:.0f} CPU-s of estimator time")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
