"""Where one lm run of each of the paper's spatial configurations spends its time, by phase, and what
the paper report's spatial curves cost at their floor.

    python benchmarks/lm_phases.py [--configs spatial-1s-zeroth,spatial-1s-exact] [--seeds 11,21,22] [--repeat 2]

One 10-min, 100-Hz random-yaw record (the paper's scenario, σ = 3°/h, the record of
benchmarks/paper_runs.py) per seed and gyro-axes set, aligned at the paper's five evaluation times by
each configuration, in a process set up as a campaign worker is (one BLAS thread, the allocator
thresholds of compare/allocator.py). The run is timed plainly (best of ``--repeat``) and once under cProfile, whose
cumulative times give each phase's share of the profiled run (cProfile inflates Python-heavy phases
somewhat more than the C++ ones); shares and times are means over the seeds:

- the global heading search: the coarse profile over the heading grid (``RigidProblem.search``);
- the other rigid solves (``RigidProblem.solve_many``): the refinements of the search's minimum and
  the warm starts;
- the full graph's Levenberg–Marquardt (``levenberg.optimize``);
- the Python factors' callbacks (the levelling factor, and at zeroth order the additive gyro factor)
  wherever gtsam calls them: in the LM and in the marginals' linearisation;
- the initial values on the gyro chain (``SpatialFactors.initial_values``);
- the marginal covariances, the preintegration, building the factors and graphs;
- across all phases: the time inside gtsam's own compiled calls (linearising, eliminating, evaluating
  the stock factors, reading and writing Values), the self time of every gtsam built-in.

The last table multiplies each configuration's plain time by its runs in reports/paper.toml, and
gives the floor of the spatial curves: gtsam's own calls (their profiled seconds: cProfile barely
inflates compiled time) plus the Python factors' callbacks (their share of the plain run; the two
factors gtsam has no stock form of), everything else in the run taken as free.
"""

from __future__ import annotations

import argparse
import cProfile
import os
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
GTSAM = "gtsam's own calls (all phases)"
GTSAM_IN_CALLBACKS = "  of which inside the callbacks"
CALLBACK_FUNCS = {"error", "_read", "levelling", "zeroth", "terms"}  # spatial_graph.py: the callbacks and what they call


def _cumulative(stats: pstats.Stats, file: str, func: str) -> float:
    """Cumulative time of every function ``func`` defined in a file named ``file`` (not counting a
    recursive call twice: cProfile's own cumulative column)."""
    return sum(v[3] for (f, _, name), v in stats.stats.items() if name == func and Path(f).name == file)


def _gtsam_self(stats: pstats.Stats) -> tuple[float, float]:
    """(self time of every gtsam built-in, the part of it called from the Python factors' callbacks:
    from their functions in spatial_graph.py or from a list comprehension those functions run)."""
    frames = {k for k in stats.stats if Path(k[0]).name == "spatial_graph.py" and k[2] in CALLBACK_FUNCS}
    frames |= {k for k, v in stats.stats.items() if Path(k[0]).name == "spatial_graph.py" and k[2] == "<listcomp>" and frames & set(v[4])}
    own = inside = 0.0
    for (f, _, name), (_cc, _nc, tt, _ct, callers) in stats.stats.items():
        if "gtsam" not in name and "gtsam" not in f:
            continue
        own += tt
        inside += sum(c[2] for caller, c in callers.items() if caller in frames)
    return own, inside


def _as_a_worker() -> None:
    """Re-run this process as a campaign worker runs (one BLAS thread: the variables must be set before
    numpy loads), with the worker's allocator thresholds."""
    from northbench.compare.executors import THREAD_ENV

    if any(os.environ.get(k) != v for k, v in THREAD_ENV.items()):
        os.execve(sys.executable, [sys.executable, *sys.argv], {**os.environ, **THREAD_ENV})
    from northbench.compare import allocator

    allocator.tune()


def main(argv=None) -> int:
    _as_a_worker()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--configs", default=",".join(k for k in CONFIGS if k.startswith("spatial")))
    p.add_argument("--seeds", default=str(SEED), help="comma-separated scenario seeds: one record each, results averaged")
    p.add_argument("--repeat", type=int, default=2)
    a = p.parse_args(argv)

    from northbench.estimators.registry import make
    from northbench.scenarios import ScenarioSpec, generate

    seeds = [int(s) for s in a.seeds.split(",")]
    records = {}
    totals = {"all": 0.0, "floor": 0.0}
    rows = []
    for label in a.configs.split(","):
        axes, params, runs = CONFIGS[label]
        plain_sum = profiled_sum = 0.0
        shares = dict.fromkeys([*PHASES, GTSAM, GTSAM_IN_CALLBACKS], 0.0)
        for seed in seeds:
            if (axes, seed) not in records:
                records[axes, seed] = generate(ScenarioSpec(**RECORD, gyro_axes=axes), seed)
            rec, tr = records[axes, seed]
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
            one = {k: _cumulative(stats, f, fn) / profiled for k, (f, fn) in PHASES.items()}
            one["rigid solves"] -= one["heading search (coarse profile)"]  # the search's own solves counted once
            own, inside = _gtsam_self(stats)
            one[GTSAM], one[GTSAM_IN_CALLBACKS] = own / profiled, inside / profiled
            for k, v in one.items():
                shares[k] += v / len(seeds)
            plain_sum += plain
            profiled_sum += profiled
        plain, profiled = plain_sum / len(seeds), profiled_sum / len(seeds)
        print(f"{label}: {plain:.3f} s a run ({profiled:.3f} s profiled), mean of {len(seeds)} record(s)")
        for k, v in shares.items():
            print(f"  {k:<34} {100 * v:5.1f} %")
        # gtsam's compiled time is what cProfile leaves nearly as it is; the callbacks' Python is
        # inflated by it, so their share is taken of the plain run
        floor = min(1.0, (shares[GTSAM] - shares[GTSAM_IN_CALLBACKS]) * profiled / plain + shares["Python factor callbacks"])
        rows.append((label, plain, runs, floor))
        totals["all"] += plain * runs
        totals["floor"] += floor * plain * runs
    print(f"\n{'configuration':<20}{'s a run':>9}{'runs':>7}{'CPU-s':>8}{'floor share':>13}{'floor CPU-s':>13}")
    for label, plain, runs, floor in rows:
        print(f"{label:<20}{plain:>9.3f}{runs:>7}{plain * runs:>8.0f}{100 * floor:>12.0f}%{floor * plain * runs:>13.0f}")
    print(f"{'these configurations':<36}{totals['all']:>8.0f}{'':>13}{totals['floor']:>13.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
