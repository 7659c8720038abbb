"""isam2's relinearisation threshold: time and agreement with lm's MAP, side by side in one run.

    python benchmarks/isam2_relinearisation.py [--seeds 8] [--thresholds 5e-3,1e-2,2e-2]

On tactical 10-min carousel and random-yaw records (seeds 100…), each threshold's isam2 run is timed
and its initial heading compared with lm's (|isam2 − lm| / lm's σ, mean and max); then one 1-h
carousel record, timed at each threshold, shows how the cost of an update grows with the record when
a tight threshold relinearises the whole graph at every small heading refinement.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from northbench.scenarios.geometry import wrap_angle

from northbench.estimators import registry
from northbench.scenarios import ScenarioSpec, generate


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--thresholds", default="5e-3,1e-2,2e-2")
    p.add_argument("--long-s", type=float, default=3600.0)
    a = p.parse_args(argv)
    thr = [float(x) for x in a.thresholds.split(",")]
    for motion in ("carousel", "random-yaw"):
        res = {t: [] for t in thr}
        for seed in range(a.seeds):
            spec = ScenarioSpec.from_mapping({"motion": motion, "grade": "tactical", "duration_s": 600.0, "latitude_deg": 40.0}, where="bench")
            rec, tr = generate(spec, 100 + seed)
            lm = registry.make("lm").align(rec, tr.latitude, tr.sensor)
            for t in thr:
                t0 = time.perf_counter()
                e = registry.make("isam2", relinearize_threshold=t).align(rec, tr.latitude, tr.sensor)
                dt = time.perf_counter() - t0
                d = abs(wrap_angle(e.initial_heading[-1] - lm.initial_heading[-1])) / lm.initial_heading_sigma[-1]
                res[t].append((d, dt))
        for t in thr:
            v = np.array(res[t])
            print(f"{motion:10s} 10 min, threshold {t:g} rad: |isam2 - lm|/sigma mean {v[:, 0].mean():.4f} max {v[:, 0].max():.4f}; "
                  f"isam2 {v[:, 1].mean():.3f} s per run ({a.seeds} runs)", flush=True)
    spec = ScenarioSpec.from_mapping({"motion": "carousel", "grade": "tactical", "duration_s": a.long_s, "latitude_deg": 40.0, "heading_deg": 30.0}, where="bench")
    rec, tr = generate(spec, 3)
    for t in thr:
        t0 = time.perf_counter()
        e = registry.make("isam2", relinearize_threshold=t).align(rec, tr.latitude, tr.sensor)
        print(f"carousel {a.long_s / 60:.0f} min, threshold {t:g} rad: {time.perf_counter() - t0:.2f} s; initial heading error "
              f"{np.degrees(wrap_angle(e.initial_heading[-1] - tr.heading0)):+.5f} deg, sigma {np.degrees(e.initial_heading_sigma[-1]):.5f} deg", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
