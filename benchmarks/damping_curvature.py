"""The smallest curvature of the spatial graph's Hessian relative to its diagonal: what Marquardt's damping
λ·diag(H) must stay far below for a step to be Gauss–Newton's.

    python benchmarks/damping_curvature.py [--grade tactical] [--sigma 3]

The paper's record (10 min, 100 Hz, random yaw, 40° latitude; benchmarks/paper_runs.py) preintegrated at
0.1-, 1- and 10-s bins; the spatial graph (``spatial_graph``, exact compensation) up to 30 s and 600 s,
linearised at the gyro chain from the true initial attitude; H = JᵀJ of its whitened Jacobian and
D = diag(H). Printed: μ, the smallest eigenvalue of D^-½·H·D^-½ (inverse iteration on its sparse LU),
and the largest entry of D. A damping λ·D weighs on the direction of μ (the heading, a rotation common to
every node) by λ/μ against its own curvature, so a first λ of 1e-10 damps it wherever μ ≲ 1e-9.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from benchmarks.paper_runs import RECORD, SEED  # noqa: E402


def smallest_scaled_eigenvalue(linear) -> tuple[float, float]:
    from scipy.sparse.linalg import splu

    from northbench.estimators.marginals import scaled_information

    Hs, d = scaled_information(linear)  # D^-½·H·D^-½, as marginal_covariances builds it
    n = Hs.shape[0]
    lu = splu(Hs)
    x = np.random.default_rng(0).standard_normal(n)
    for _ in range(200):
        y = lu.solve(x)
        norm = float(np.linalg.norm(y))
        x = y / norm
    return 1.0 / norm, float(d.max() ** 2)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--grade", default="tactical")
    p.add_argument("--sigma", type=float, default=3.0, help="gyro noise σ per sample (°/h)")
    a = p.parse_args(argv)

    from northbench.estimators.heading_search import spatial_noise
    from northbench.estimators.preintegration import preintegrate
    from northbench.estimators.spatial_graph import SpatialFactors
    from northbench.scenarios import ScenarioSpec, generate
    from northbench.scenarios.earth import attitude_from_euler

    rec, truth = generate(ScenarioSpec(**dict(RECORD, grade=a.grade, gyro_sigma_deg_h=a.sigma), gyro_axes="xyz"), SEED)
    sensor = truth.sensor.prior()
    N, vrw = spatial_noise(sensor)
    C0 = attitude_from_euler(truth.roll[0], truth.pitch[0], truth.yaw[0]).as_matrix()[0]
    print(f"{a.grade}, σ = {a.sigma:g}°/h: μ = smallest eigenvalue of D^-½·H·D^-½, D = diag(H)")
    print(f"{'bin (s)':>8}{'t (s)':>7}{'bins':>7}{'μ':>11}{'max D':>11}")
    for bin_s in (0.1, 1.0, 10.0):
        bins = preintegrate(rec, bin_s, gyro_noise_density=N, accel_noise_density=vrw)
        F = SpatialFactors(bins, truth.latitude, sensor, "exact")
        for te in (30.0, 600.0):
            k = int(round(te / bin_s))
            g, v = F.graph(k), F.initial_values(C0, np.zeros(3), k)
            F.arm(v, k)
            mu, dmax = smallest_scaled_eigenvalue(g.linearize(v))
            print(f"{bin_s:>8g}{te:>7g}{k:>7}{mu:>11.2e}{dmax:>11.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
