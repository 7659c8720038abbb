"""Accuracy of the smoothers' global heading search at short times and low noise, against the bound.

    python benchmarks/heading_search.py [--estimator lm] [--sigma 0.3] [--seeds 1000:1030] [--param k=v ...]

Tactical random-yaw records (bandwidth 5, 40°, 100 Hz, 10 min), per-sample gyro noise σ (°/h): RMS of the
initial-heading error at 30, 60, 120 and 600 s, the root-mean-square Cramér–Rao bound over the same
records, the RMS of the normalised error err/bound (≈ 1 for an efficient estimator; the two-sided 95%
range for n records is about 1 ± 1.96/√(2n)) and the count of errors above 10°. These are the records on
which lm 1.2's multi-start returned its starts unchanged (34.7° RMS at 30 s at σ = 0.6°/h).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from northbench.scenarios.geometry import wrap_angle

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

TIMES_S = np.array([30.0, 60.0, 120.0, 600.0])


def _value(v: str):
    for cast in (int, float):
        try:
            return cast(v)
        except ValueError:
            pass
    return v


def main(argv=None):
    from northbench.estimators import registry
    from northbench.scenarios import ScenarioSpec, generate
    from northbench.scenarios.crlb import heading_bound

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--estimator", default="lm")
    ap.add_argument("--sigma", type=float, default=0.3, help="gyro_sigma_deg_h")
    ap.add_argument("--seeds", default="1000:1030", help="first:stop")
    ap.add_argument("--param", nargs="*", default=[], help="hyper-parameters, name=value")
    a = ap.parse_args(argv)
    lo, hi = (int(x) for x in a.seeds.split(":"))
    params = {k: _value(v) for k, v in (p.split("=", 1) for p in a.param)}
    est = registry.make(a.estimator, **params)
    err, bound, wall = [], [], 0.0
    for seed in range(lo, hi):
        spec = ScenarioSpec(motion="random-yaw", bandwidth=5, latitude_deg=40, duration_s=600, rate_hz=100, grade="tactical", gyro_axes="xyz", gyro_sigma_deg_h=a.sigma)
        rec, truth = generate(spec, seed)
        t0 = time.perf_counter()
        e = est.align(rec, truth.latitude, truth.sensor, TIMES_S)
        wall += time.perf_counter() - t0
        err.append(np.degrees(wrap_angle(e.initial_heading - truth.heading0)))
        bound.append(np.degrees(heading_bound(truth, eval_times=TIMES_S).initial))
    err, bound = np.array(err), np.array(bound)
    n = len(err)
    rms = lambda x: np.sqrt(np.mean(x**2, axis=0))  # noqa: E731
    print(f"{est!r}, σ = {a.sigma:g}°/h, {n} records (seeds {lo}–{hi - 1}), {wall / n:.2f} s a record")
    print("t_s        " + " ".join(f"{t:>8.0f}" for t in TIMES_S))
    print("rms_deg    " + " ".join(f"{v:8.3f}" for v in rms(err)))
    print("bound_deg  " + " ".join(f"{v:8.3f}" for v in rms(bound)))
    print("rms_z      " + " ".join(f"{v:8.2f}" for v in rms(err / bound)) + f"   (95%: {1 - 1.96 / np.sqrt(2 * n):.2f}–{1 + 1.96 / np.sqrt(2 * n):.2f})")
    print("above_10deg" + " ".join(f"{v:8d}" for v in (np.abs(err) > 10).sum(axis=0)))


if __name__ == "__main__":
    main()
