"""What preintegration costs in each of the paper's lm configurations, by the compiled and the numpy kernel.

    python benchmarks/preintegration_share.py [--repeat 3] [--skip-fine-spatial]

One run per configuration of benchmarks/paper_runs.py (the paper's record, five evaluation times), with
``preintegration.preintegrate`` wrapped wherever the estimators imported it: each call is timed (the
compiled kernel, what the run uses), and the same call is then made again with ``kernel="numpy"`` and
timed too, outside the run's clock. Calls for the planar summaries alone (``rotation=False``) are the
same for both kernels and counted as they are. The last line multiplies by the runs of
reports/paper.toml: the estimator CPU-s the compiled kernel saves a render against the numpy one.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.paper_runs import CONFIGS, EVAL_TIMES, RECORD, SEED  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--skip-fine-spatial", action="store_true")
    a = p.parse_args(argv)

    import northbench.estimators as pkg
    from northbench.estimators import preintegration
    from northbench.estimators.registry import make
    from northbench.scenarios import ScenarioSpec, generate

    as_imported = preintegration.preintegrate  # the function the estimators imported (compiled kernel by default)
    calls: list[tuple[float, float | None]] = []  # (numpy kernel s, compiled s); planar alone: (s, None)

    def timed(record, bin_s, **kw):
        t0 = time.perf_counter()
        out = as_imported(record, bin_s, **kw)
        t_comp = time.perf_counter() - t0
        if not kw.get("rotation", True):
            calls.append((t_comp, None))  # planar summaries alone: one code for both kernels
            return out
        t0 = time.perf_counter()
        as_imported(record, bin_s, **kw, kernel="numpy")
        calls.append((time.perf_counter() - t0, t_comp))
        return out

    patched = []
    records = {}
    print(f"{'configuration':22s} {'run':>8s} {'numpy':>8s} {'compiled':>9s} {'saved':>7s}   calls")
    total_saved = 0.0
    for label, (axes, params, runs) in CONFIGS.items():
        if a.skip_fine_spatial and label == "spatial-0.1s-exact":
            continue
        if axes not in records:
            records[axes] = generate(ScenarioSpec(**RECORD, gyro_axes=axes), SEED)
        rec, tr = records[axes]
        best = None
        for _ in range(a.repeat):
            est = make("lm", **params)
            # every module that imported preintegrate, the lazily imported ones once they exist
            for name in list(sys.modules):
                mod = sys.modules[name]
                if name.startswith(pkg.__name__ + ".") and getattr(mod, "preintegrate", None) is as_imported and mod not in patched:
                    patched.append(mod)
            for mod in patched:
                mod.preintegrate = timed
            calls.clear()
            t0 = time.perf_counter()
            est.align(rec, tr.latitude, tr.sensor.prior() if hasattr(tr.sensor, "prior") else tr.sensor, EVAL_TIMES)
            wall = time.perf_counter() - t0
            for mod in patched:
                mod.preintegrate = as_imported
            comp = sum(c for _, c in calls if c is not None)
            npy_all = sum(n for n, _ in calls)
            npy_repl = sum(n for n, c in calls if c is not None)
            run_time = wall - npy_repl  # the numpy calls ran inside the wrapper, outside the run proper
            row = (run_time, npy_all, npy_repl - comp, len(calls))
            best = row if best is None or row[0] < best[0] else best
        run_time, npy_all, saved, n = best
        total_saved += saved * runs
        print(f"{label:22s} {run_time:7.3f}s {npy_all:7.3f}s {npy_all - saved:8.3f}s {saved / (run_time + saved):6.1%}   {n}")  # of the run by the numpy kernel
    print(f"the paper's estimator CPU-s the compiled kernel saves against the numpy one at 500 runs per point: {total_saved:.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
