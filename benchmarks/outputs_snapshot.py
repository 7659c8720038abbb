"""Every built-in estimator's outputs on a fixed set of records: the safety net of a refactor.

    python benchmarks/outputs_snapshot.py record BEFORE.json        # on the code before the change
    python benchmarks/outputs_snapshot.py compare BEFORE.json [--tol 1e-9]   # after it

Records: tactical carousel and random yaw, navigation-grade static (spatial), and a single-horizontal-
gyro carousel (planar), each evaluated at four times; every estimator with both compensations where it
has them. ``compare`` prints the largest difference per estimator (rad, and rad/s for the bias) and
exits 1 if any exceeds ``--tol``. To record the code of another commit, run ``record`` from a worktree
of it (``PYTHONPATH=WORKTREE python benchmarks/outputs_snapshot.py record …``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

import numpy as np

from northbench.scenarios.geometry import wrap_angle

CASES = [
    {"motion": "carousel", "grade": "tactical", "duration_s": 180.0, "latitude_deg": 45.0, "heading_deg": 30.0},
    {"motion": "random-yaw", "grade": "tactical", "duration_s": 180.0, "latitude_deg": -30.0, "heading_deg": -120.0},
    {"motion": "static", "grade": "navigation", "duration_s": 120.0, "latitude_deg": 60.0, "heading_deg": 100.0},
    {"motion": "carousel", "grade": "tactical", "duration_s": 180.0, "latitude_deg": 45.0, "heading_deg": 170.0, "gyro_axes": "xz"},
]


def outputs() -> dict:
    from northbench.estimators import registry
    from northbench.scenarios import ScenarioSpec, generate
    from northbench.scenarios.sensors import sensor_model

    out = {}
    for ci, c in enumerate(CASES):
        rec, _ = generate(ScenarioSpec.from_mapping(c, where="snapshot"), 3 + ci)
        s = sensor_model(c["grade"])
        s = dataclasses.replace(s, gyro=dataclasses.replace(s.gyro, present=rec.gyro_axes))
        times = np.array([30.0, 60.0, 90.0, c["duration_s"]]) + rec.time[0]
        for name in registry.names():
            est0 = registry.make(name)
            comps = ("exact", "zeroth") if "compensation" in est0.get_params() else (None,)
            for comp in comps:
                est = registry.make(name, **({} if comp is None else {"compensation": comp}))
                key = f"{ci}/{name}/{comp}"
                try:
                    e = est.align(rec, np.radians(c["latitude_deg"]), s, times)
                except Exception as err:  # a refusal is an output too
                    out[key] = f"{type(err).__name__}: {err}"
                    continue
                out[key] = np.column_stack([e.heading, e.heading_sigma, e.initial_heading, e.initial_heading_sigma, e.gyro_bias, e.gyro_bias_sigma]).tolist()
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("action", choices=["record", "compare"])
    p.add_argument("file")
    p.add_argument("--tol", type=float, default=1e-9)
    a = p.parse_args(argv)
    now = outputs()
    if a.action == "record":
        with open(a.file, "w") as f:
            json.dump(now, f)
        print(f"recorded {len(now)} outputs into {a.file}")
        return 0
    with open(a.file) as f:
        before = json.load(f)
    worst: dict[str, float] = {}
    bad = []
    for key in sorted(set(before) | set(now)):
        name = key.split("/")[1]
        x, y = before.get(key), now.get(key)
        if isinstance(x, str) or isinstance(y, str) or x is None or y is None:
            if x != y:
                bad.append(f"{key}: {x if isinstance(x, str) else 'output'} -> {y if isinstance(y, str) else 'output'}")
            continue
        x, y = np.array(x), np.array(y)
        with np.errstate(invalid="ignore"):  # inf − inf where both σ are infinite
            d = np.abs(x - y)
        d[:, [0, 2]] = np.abs(wrap_angle(x[:, [0, 2]] - y[:, [0, 2]]))  # headings on the circle
        d[np.isinf(x) & np.isinf(y) & (x == y)] = 0.0
        worst[name] = max(worst.get(name, 0.0), float(np.nanmax(d)))
    for name, d in sorted(worst.items()):
        print(f"{name:10s} largest difference {d:.3g}")
    for b in bad:
        print(b)
    over = [n for n, d in worst.items() if d > a.tol]
    if over or bad:
        print(f"differ beyond {a.tol:g}: {', '.join(over) or '-'}; changed refusals: {len(bad)}")
        return 1
    print(f"all {len(now)} outputs within {a.tol:g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
