"""``coarse``: analytic static alignment (the paper's eq. 1 generalised).

Over an averaging window the mean specific force gives roll and pitch; the mean gyro vector,
levelled, gives the horizontal Earth rate, and heading is atan2(−ω_E', ω_N') of its levelled
components. Needs two horizontal gyros (spatial only) and a static platform: motion breaks it
(declared expected failure "rotating"). 1σ from the noise model: the bias prior and the ARW over
the window, σ_ψ² = (σ_b² + N²/T) / Ω_h², plus the levelling term from the accelerometer bias.
The gyro bias cannot be separated from the Earth rate: it is reported as 0 with its prior σ.
When the window shows motion (the integrated gyro wanders from its mean-rate line by more than
0.5° or 6·N·√T, or the mean rate exceeds the Earth rate by more than the bias and noise allow), the
answer is reported as unknown: heading 0 with the σ of a uniform heading.
"""

from __future__ import annotations

import numpy as np

from northbench.scenarios.earth import OMEGA_IE, normal_gravity
from northbench.scenarios.geometry import UNIFORM_HEADING_SIGMA
from northbench.scenarios.measurement import static_attitude

from . import params as P
from .base import Estimate, EstimateBuilder, Estimator, Problem


MOTION_LIMIT_RAD = np.radians(0.5)


class Coarse(Estimator):
    name = "coarse"
    version = "1.1"
    models = ("spatial",)
    summary = "analytic static alignment: levelling from mean specific force, heading from the levelled mean gyro (eq. 1)"
    online = True
    family = "analytic"
    assumes = ("static",)  # the mean gyro vector is the Earth rate only if the platform does not turn
    param_constraints = {"window_s": P.Interval(0.0, 86400.0, none_ok=True, open_lo=True, unit="s")}
    expected_failures = {"rotating": "assumes a static platform: any turn during the window corrupts the mean gyro vector"}

    def __init__(self, *, window_s=None):
        self.window_s = window_s  # averaging window (s) ending at each evaluation time; None: all data so far

    def _align(self, problem: Problem) -> Estimate:
        rec, lat, sensor = problem.record, problem.latitude, problem.sensor
        t = rec.time
        dt = np.diff(t, prepend=t[0])
        dt[0] = 0.0  # row 0 covers the interval before t0
        cg = np.cumsum(rec.gyro * dt[:, None], axis=0)
        ca = np.cumsum(rec.accel * dt[:, None], axis=0)
        Om_h = OMEGA_IE * np.cos(lat)
        N = np.asarray(sensor.gyro.noise_density, dtype=float)
        sb = np.asarray(sensor.gyro.bias_sigma, dtype=float)
        sa = np.asarray(sensor.accel.bias_sigma, dtype=float)
        g = normal_gravity(lat)
        out = EstimateBuilder(problem.eval_times, {"window_s": self.window_s})
        for te in problem.eval_times:
            k = int(np.searchsorted(t, te + 1e-9, side="right") - 1)
            j = 0 if self.window_s is None else int(np.searchsorted(t, t[k] - self.window_s, side="left"))
            T = t[k] - t[j]
            if T <= 0:
                out.add(0.0, np.inf, 0.0, np.inf, np.zeros(3), sb)
                continue
            w = (cg[k] - cg[j]) / T
            # the static assumption: the attitude may not wander from the mean-rate line by more than
            # the noise would make it; a turn makes the mean gyro vector meaningless
            wander = cg[j : k + 1] - cg[j] - np.outer(t[j : k + 1] - t[j], w)
            turned = float(np.max(np.linalg.norm(wander, axis=1)))
            # ... and a steady turn shows as a mean rate well above what the Earth and the bias allow
            spinning = np.linalg.norm(w) > OMEGA_IE + 5.0 * float(np.linalg.norm(sb)) + 5.0 * float(np.max(N)) / np.sqrt(T)
            if spinning or turned > max(MOTION_LIMIT_RAD, 6.0 * float(np.max(N)) * np.sqrt(T)):
                out.info["motion_detected_rad"] = turned
                u = UNIFORM_HEADING_SIGMA  # a heading uniform on the circle: what a turned window knows
                out.add(0.0, u, 0.0, u, np.zeros(3), sb)
                continue
            psi = static_attitude((ca[k] - ca[j]) / T, w)[2]
            var = (np.mean(sb[:2] ** 2) + np.mean(N[:2] ** 2) / T) / Om_h**2 + (np.mean(sa[:2]) / g * np.tan(lat)) ** 2
            s = float(np.sqrt(var))
            out.add(psi, s, psi, s, np.zeros(3), sb)
        return out.build()
