"""Can a declared-static smoother be the smoothers' graph with its attitudes tied together?

    python benchmarks/static_ties.py

A design measurement for the declared-static mode (no estimator uses it). On one static record per
grade (navigation 60 s, tactical 600 s; 40° latitude, 100 Hz), the smoothers' spatial graph
(``spatial_graph``, exact compensation, 1-s bins) is solved with ``levenberg.optimize`` from the global
heading search's start, with and without ties C_kᵀ·C_{k+1} = I between neighbouring nodes of 1σ
m × the gyros' angle noise over one bin, and the initial heading's σ is read from gtsam's marginals.
Printed beside the unaided and the known-rotation Cramér–Rao bounds: as m falls the σ should fall to
the known-rotation bound and stay there.
"""

from __future__ import annotations

import gtsam
import numpy as np

from northbench.estimators.base import heading_with_sigma
from northbench.estimators.heading_search import CoarseSearch, global_start, lm_params, spatial_noise
from northbench.estimators.levenberg import optimize
from northbench.estimators.marginals import marginal_covariances
from northbench.estimators.preintegration import preintegrate
from northbench.estimators.rigid import RigidProblem
from northbench.estimators.spatial_graph import LEVEL_BLOCK, R, SpatialFactors
from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios.crlb import heading_bound
from northbench.scenarios.geometry import right_jacobian_inv, so3_log

MULTIPLES = (None, 1.0, 0.1, 0.01, 0.001)


def ties(F: SpatialFactors, k_end: int, sigma: float) -> list:
    """CustomFactors e_k = Log(C_kᵀ·C_{k+1}) = Log(R_kᵀ·N_kᵀN_{k+1}·R_{k+1}), blocks of LEVEL_BLOCK bins."""
    N = [F.frame_to_nav(k) for k in range(k_end + 1)]
    out = []
    for k0 in range(0, k_end, LEVEL_BLOCK):
        k1 = min(k0 + LEVEL_BLOCK, k_end)
        n = k1 - k0
        keys = [R(k) for k in range(k0, k1 + 1)]
        W = np.array([N[k].T @ N[k + 1] for k in range(k0, k1)])

        def error(this, values, H, keys=keys, W=W, n=n):
            Rs = np.array([values.atRot3(k).matrix() for k in keys])
            E = np.swapaxes(Rs[:-1], 1, 2) @ W @ Rs[1:]
            e = so3_log(E)
            if H is not None:
                Jri = right_jacobian_inv(e)
                rows = np.arange(n)
                Hall = np.zeros((n + 1, n, 3, 3))
                Hall[rows, rows] = -Jri @ np.swapaxes(E, 1, 2)
                Hall[rows + 1, rows] = Jri
                Hall = Hall.reshape(n + 1, 3 * n, 3)
                for m in range(n + 1):
                    H[m] = Hall[m]
            return e.reshape(-1)

        out.append(gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(3 * n, sigma), keys, error))
    return out


def initial_sigma(rec, truth, multiple) -> float:
    sensor = truth.sensor.prior()
    N, vrw = spatial_noise(sensor)
    bins = preintegrate(rec, 1.0, gyro_noise_density=N, accel_noise_density=vrw)
    F = SpatialFactors(bins, truth.latitude, sensor, "exact")
    k = bins.K
    C0, b, a, _ = global_start(CoarseSearch(rec, truth.latitude, sensor, 10.0, 36), RigidProblem(F, k), bins.node_time[k])
    g = F.graph(k)
    if multiple is not None:
        angle_noise = float(np.max(np.sqrt(np.diagonal(bins.cov[: bins.K], axis1=1, axis2=2))))
        for f in ties(F, k, multiple * angle_noise):
            g.add(f)
    p = lm_params(100)
    p.setlambdaInitial(1e-10)
    best, _ = optimize(g, F.initial_values(C0, b, k, accel_bias=a), p)
    cov = marginal_covariances(g, best, [R(0)])[R(0)]
    return heading_with_sigma(F.nav_attitude(0, best.atRot3(R(0))), cov)[1]


def main() -> int:
    for grade, dur in (("navigation", 60.0), ("tactical", 600.0)):
        rec, truth = generate(ScenarioSpec(motion="static", grade=grade, duration_s=dur, rate_hz=100, latitude_deg=40), 3)
        unaided = heading_bound(truth, model="spatial", eval_times=[dur]).initial[0]
        known = heading_bound(truth, model="spatial", eval_times=[dur], rotation="known").initial[0]
        print(f"{grade} {dur:g} s: bounds unaided {np.degrees(unaided):.5g}°, known rotation {np.degrees(known):.5g}°")
        for m in MULTIPLES:
            label = "no ties" if m is None else f"ties, m = {m:g}"
            print(f"  {label:<16} σ {np.degrees(initial_sigma(rec, truth, m)):.5g}°")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
