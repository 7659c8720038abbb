"""lm's full-graph solves in one paper run: size, iterations and time of each, and the costliest calls.

    python benchmarks/lm_solves.py [--config spatial-0.1s-exact] [--top 15]

The record, seed and evaluation times of benchmarks/paper_runs.py; one lm run of the configuration
(a spatial one: the planar model has no full-graph gtsam solve), under cProfile. Printed: for each
evaluation time, the graph's factors, the Levenberg–Marquardt iterations (``levenberg.optimize``'s
count) and the solve's time; then the calls with the largest own time. Profiled times are inflated,
more for Python than for gtsam's C++.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from benchmarks.paper_runs import CONFIGS, EVAL_TIMES, RECORD, SEED  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="spatial-0.1s-exact", choices=[c for c in CONFIGS if c.startswith("spatial")])
    p.add_argument("--top", type=int, default=15)
    a = p.parse_args(argv)

    import northbench.estimators.lm as lm_module
    from northbench.estimators.registry import make
    from northbench.scenarios import ScenarioSpec, generate

    axes, params, _ = CONFIGS[a.config]
    rec, truth = generate(ScenarioSpec(**RECORD, gyro_axes=axes), SEED)
    solves = []
    optimize = lm_module.optimize

    def counted(graph, *args, **kwargs):
        t0 = time.perf_counter()
        out = optimize(graph, *args, **kwargs)
        solves.append((graph.size(), out[1], time.perf_counter() - t0))
        return out

    lm_module.optimize = counted
    est = make("lm", **params)
    prof = cProfile.Profile()
    prof.enable()
    est.align(rec, truth.latitude, truth.sensor.prior(), EVAL_TIMES)
    prof.disable()
    print(f"{a.config}: one run at t = {', '.join(f'{t:g}' for t in EVAL_TIMES)} s (profiled)")
    print(f"{'t (s)':>8}{'factors':>9}{'iterations':>12}{'solve (s)':>11}")
    for t, (n, it, s) in zip(EVAL_TIMES, solves):
        print(f"{t:>8g}{n:>9}{it:>12}{s:>11.3f}")
    pstats.Stats(prof).sort_stats("tottime").print_stats(a.top)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
