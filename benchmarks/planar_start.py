"""What the rigid global start (estimators.planar_rigid, lm ≥ 1.5) saves the planar smoother.

    python benchmarks/planar_start.py [--runs 6] [--sigma 3]

On the paper's planar scenario (random yaw, bandwidth 5, gyros x and z, 10 min at 100 Hz, evaluation at
30, 60, 120, 300 and 600 s), each configuration of reports/paper.toml's planar curves is solved twice on
the same records: as ``lm`` did it before 1.5 (four headings round the circle, two at 0.1-s bins, plus
the warm start from the previous evaluation time, the lowest cost kept) and as it does now, from the
rigid reduction's global minimum plus the same warm start. Prints the time of each, their ratio, and the largest difference of the initial
heading and of the cost at the minimum (equal minima: a difference of rounding).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from northbench.estimators.base import Problem
from northbench.estimators.planar import PlanarProblem
from northbench.estimators.planar_rigid import rigid_start
from northbench.scenarios import ScenarioSpec, generate

TIMES = [30.0, 60.0, 120.0, 300.0, 600.0]
CONFIGS = {
    "planar-1s-zeroth": (1.0, "zeroth", 4),
    "planar-1s-exact": (1.0, "exact", 4),
    "planar-10s-zeroth": (10.0, "zeroth", 4),
    "planar-10s-exact": (10.0, "exact", 4),
    "planar-0.1s-zeroth": (0.1, "zeroth", 2),
    "planar-0.1s-exact": (0.1, "exact", 2),
}


def solve(pp: PlanarProblem, starts: int | None, times=TIMES, report=None):
    """[(ψ_0, cost)] per evaluation time: ``starts`` cold starts, or the rigid start when None, plus the
    warm start (``PlanarProblem.solve_batch``'s loop); ``report(x, K)`` is called with each solution."""
    b = pp.bins
    prev, out = None, []
    for te in times:
        K = min(int(max(np.searchsorted(b.node_time, te + 1e-9, side="right") - 1, 1)), b.K)
        cands = [rigid_start(pp, K)] if starts is None else [pp.initial(p, K) for p in np.linspace(-np.pi, np.pi, starts, endpoint=False)]
        if prev is not None:
            px, pK = prev
            xw = pp.initial(0.0, K, px[pK + 1], px[pK + 2])
            xw[: pK + 1] = px[: pK + 1]
            xw[pK + 1 : K + 1] = px[pK] + (xw[pK + 1 : K + 1] - xw[pK])
            cands.append(xw)
        best, cost = min((pp.solve(x0, K) for x0 in cands), key=lambda r: r[1])
        prev = (best, K)
        out.append((best[0], cost))
        if report is not None:
            report(best, K)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=6)
    p.add_argument("--sigma", type=float, default=3.0, help="per-sample gyro sigma, deg/h")
    a = p.parse_args(argv)
    spec = ScenarioSpec(motion="random-yaw", bandwidth=5, latitude_deg=40, duration_s=600, rate_hz=100, grade="tactical", gyro_axes="xz", gyro_sigma_deg_h=a.sigma)
    recs = [generate(spec, 100 + i) for i in range(a.runs)]
    print(f"{'configuration':<20}{'multi-start s':>14}{'rigid s':>10}{'ratio':>8}{'max |Δψ0| rad':>16}{'max Δcost':>12}")
    for label, (bin_s, comp, starts) in CONFIGS.items():
        t_ms = t_rg = 0.0
        dpsi = dcost = 0.0
        for rec, tr in recs:
            prob = Problem(rec, tr.latitude, tr.sensor.prior(), np.array(TIMES), "planar")
            pp = PlanarProblem(prob, comp, bin_s)
            t0 = time.perf_counter()
            ms = solve(pp, starts)
            t1 = time.perf_counter()
            rg = solve(pp, None)
            t2 = time.perf_counter()
            t_ms += t1 - t0
            t_rg += t2 - t1
            for (h1, c1), (h2, c2) in zip(ms, rg):
                dpsi = max(dpsi, abs(float(np.angle(np.exp(1j * (h1 - h2))))))
                dcost = max(dcost, c2 - c1)
        print(f"{label:<20}{t_ms / a.runs:>14.3f}{t_rg / a.runs:>10.3f}{t_rg / t_ms:>8.2f}{dpsi:>16.2e}{dcost:>12.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
