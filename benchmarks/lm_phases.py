"""Where one lm run of each of the paper's spatial configurations spends its time, by phase.

    python benchmarks/lm_phases.py [--configs spatial-1s-zeroth,spatial-1s-exact] [--repeat 2]

One 10-min, 100-Hz random-yaw record (the paper's scenario, σ = 3°/h, the record of
benchmarks/paper_runs.py) per configuration, aligned at the paper's five evaluation times. The run is
timed plainly (best of ``--repeat``) and once under cProfile, whose cumulative times give each phase's
share of the profiled run (cProfile inflates Python-heavy phases somewhat more than the C++ ones):

- the global heading search: the coarse profile over the heading grid (``RigidProblem.search``);
- the other rigid solves (``RigidProblem.solve_many``): the refinements of the search's minimum and
  the warm starts;
- the full graph's Levenberg–Marquardt (``levenberg.optimize``);
- the Python factors' callbacks (the levelling factor, and at zeroth order the additive gyro factor)
  wherever gtsam calls them: in the LM and in the marginals' linearisation;
- the initial values on the gyro chain (``SpatialFactors.initial_values``);
- the marginal covariances, the preintegration, building the factors and graphs.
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

# phase → (module file name, function name) whose cumulative time it is
PHASES = {
    "heading search (coarse profile)": ("rigid.py", "search"),
    "rigid solves": ("rigid.py", "solve_many"),
    "full-graph LM": ("levenberg.py", "optimize"),
    "Python factor callbacks": ("spatial_graph.py", "error"),
    "initial values": ("spatial_graph.py", "initial_values"),
    "marginal covariances": ("marginals.py", "marginal_covariances"),
    "preintegration": ("preintegration.py", "preintegrate"),
    "factors and graphs": ("spatial_graph.py", "graph"),
}


def _cumulative(stats: pstats.Stats, file: str, func: str) -> float:
    """Cumulative time of every function ``func`` defined in a file named ``file`` (not counting a
    recursive call twice: cProfile's own cumulative column)."""
    return sum(v[3] for (f, _, name), v in stats.stats.items() if name == func and Path(f).name == file)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--configs", default=",".join(k for k in CONFIGS if k.startswith("spatial")))
    p.add_argument("--repeat", type=int, default=2)
    a = p.parse_args(argv)

    from northbench.estimators.registry import make
    from northbench.scenarios import ScenarioSpec, generate

    records = {}
    for label in a.configs.split(","):
        axes, params, _runs = CONFIGS[label]
        if axes not in records:
            records[axes] = generate(ScenarioSpec(**RECORD, gyro_axes=axes), SEED)
        rec, tr = records[axes]
        sensor = tr.sensor.prior()
        plain = float("inf")
        for _ in range(a.repeat):
            t0 = time.perf_counter()
            make("lm", **params).align(rec, tr.latitude, sensor, EVAL_TIMES)
            plain = min(plain, time.perf_counter() - t0)
        prof = cProfile.Profile()
        est = make("lm", **params)
        t0 = time.perf_counter()
        prof.runcall(est.align, rec, tr.latitude, sensor, EVAL_TIMES)
        profiled = time.perf_counter() - t0
        stats = pstats.Stats(prof)
        shares = {k: _cumulative(stats, f, fn) / profiled for k, (f, fn) in PHASES.items()}
        shares["rigid solves"] -= shares["heading search (coarse profile)"]  # the search's own solves counted once
        print(f"{label}: {plain:.3f} s a run ({profiled:.3f} s profiled)")
        for k, v in shares.items():
            print(f"  {k:<34} {100 * v:5.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
