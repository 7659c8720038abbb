"""``compass-loop``: the classical strapdown gyrocompass, levelling and compass loops started from ``inertial-frame``.

Stage 1 is ``inertial-frame`` on the first ``coarse_s`` seconds (the attitude with no initial heading).
From there the strapdown nominal (C_nb, v^n) runs on a platform that does not translate, and fixed-gain
loops feed the computed velocity back into the attitude, as the torquing loops of a platform system
do (Ĉ ← Exp(−u·Δt)·Ĉ, navigation frame NED, φ: Ĉ = Exp(φ)·C_nb):

- **levelling, east channel** (third order): v̇_E = g·φ_N − k₁v_E, u_N = K₂·v_E + K₃·∫v_E, characteristic
  polynomial s³ + k₁s² + gK₂s + gK₃ = (s + ω_l)(s² + 2ζω_l s + ω_l²);
- **compass, north channel** (third order): v̇_N = −g·φ_E − k₁v_N, φ̇_E = Ω_N·φ_D − u_E, u_E = −K₂·v_N,
  u_D = K₄·v_N: s³ + k₁s² + gK₂s − gΩ_N K₄ = (s + ω_c)(s² + 2ζω_c s + ω_c²), so K₄ = −ω_c³/(gΩ_N).

ω = 2π / period. Their settled error on a static base is the loops' closed form, with ε, ∇ the gyro
and accelerometer biases in the navigation frame: the tilts φ_N = −∇_E/g, φ_E = ∇_N/g, and the heading
φ_D = −(ε_E + (K₂/K₄)·ε_D)/(Ω cos L) − tan L·φ_N (the ε_D term is the proportional compass loop's own). Defaults from the sensor model: the
levelling period is 2π/ω_l with ω_l = g·ARW/VRW, where the accelerometer's velocity random walk and the
gyro's angle random walk weigh the same in the tilt; the compass period is three levelling periods,
so that the levelling settles within each compass cycle.

1σ is the loops' own linear error, propagated exactly as they run: the φ-angle error model
(``zupt_kf.phi_error_model``) over each bin by Van Loan's method with the sensor's ARW, VRW and turn-on
bias priors, then the loops' feedback map, from stage 1's first-order covariance. The heading at t0 is
the settled attitude carried back by the gyros (its error: the loops' error less the gyros' own
open-loop error since stage 1, then stage 1's stretch as ``zupt_kf.carry_back``). The loops do not
estimate the biases, so the gyro bias is reported as its prior. Units: rad, rad/s, m/s, m/s², s.
"""

from __future__ import annotations

import numpy as np

from northbench.scenarios.earth import OMEGA_IE, earth_rate_ned, heading_from_matrix, heading_jacobian_body, normal_gravity
from northbench.scenarios.geometry import exp1, skew1
from northbench.scenarios.measurement import earth_turn

from . import params as P
from .base import Estimate, EstimateBuilder, Estimator, Problem, UnsupportedInput
from .inertial_frame import SensorNoise
from .inertial_frame import solve as inertial_frame_solve
from .preintegration import preintegrate
from .zupt_kf import _van_loan, carry_back, phi_error_model, propagate_nominal, stage1_answer, stage1_prior

PHI, DV, BG, BA, Z, PSI = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15), slice(15, 18)
N_STATE = 18
COMPASS_TO_LEVEL = 3.0  # default compass period, in levelling periods
MAX_STEP = 0.5  # k₁·bin_s above this: the once-per-bin feedback strays too far from the loop's design


class Gains:
    """The loops' gains from their periods (s) and damping, at latitude ``lat`` (rad), gravity ``g`` (m/s²).

    ``k1_level``, ``K2_level``, ``K3_level``: the east channel; ``k1_compass``, ``K2_compass``,
    ``K4``: the north channel (module docstring). Units: 1/s, rad/s per m/s, rad/s per m.
    """

    def __init__(self, level_period_s: float, compass_period_s: float, damping: float, lat: float, g: float):
        wl, wc, z = 2 * np.pi / level_period_s, 2 * np.pi / compass_period_s, damping
        self.omega_level, self.omega_compass = wl, wc
        self.k1_level, self.K2_level, self.K3_level = wl * (1 + 2 * z), wl**2 * (1 + 2 * z) / g, wl**3 / g
        self.k1_compass, self.K2_compass = wc * (1 + 2 * z), wc**2 * (1 + 2 * z) / g
        self.K4 = -(wc**3) / (g * OMEGA_IE * np.cos(lat))

    def feedback(self, v: np.ndarray, z: np.ndarray):
        """The loops' correction rate u (rad/s, NED) and velocity damping (m/s²) for velocity v and its integral z."""
        u = np.array([self.K2_level * v[1] + self.K3_level * z[1], -self.K2_compass * v[0], self.K4 * v[0]])
        damp = np.array([self.k1_compass * v[0], self.k1_level * v[1], 0.0])
        return u, damp

    def error_map(self, dt: float) -> np.ndarray:
        """The feedback step (``_Loop._step``) as a linear map of the error state [φ, δv, δb_g, δb_a, z, ψ]."""
        T = np.eye(N_STATE)
        L = np.zeros((3, 3))  # u = L·v + M·z
        L[0, 1], L[1, 0], L[2, 0] = self.K2_level, -self.K2_compass, self.K4
        M = np.zeros((3, 3))
        M[0, 1] = self.K3_level
        T[PHI, DV] = -L * dt
        T[PHI, Z] = -M * dt
        T[DV, DV] = np.diag([1 - self.k1_compass * dt, 1 - self.k1_level * dt, 1.0])
        T[Z, DV] = np.eye(3) * dt
        return T


def default_level_period(sensor, bin_s: float, damping: float) -> float:
    """2π/ω_l with ω_l = g·ARW/VRW (s), where the velocity random walk and the angle random walk weigh
    alike in the tilt; no shorter than the step allows (k₁·bin_s ≤ MAX_STEP)."""
    n = SensorNoise(sensor)
    period = 2 * np.pi * max(n.vrw, 1e-12) / (9.80665 * max(n.arw, 1e-15))
    return float(max(period, 2 * np.pi * (1 + 2 * damping) * bin_s / MAX_STEP))


class CompassLoop(Estimator):
    name = "compass-loop"
    version = "1.0"
    models = ("spatial",)
    summary = "the classical gyrocompass: third-order levelling and compass loops on the strapdown solution, started from inertial-frame"
    online = True
    family = "filter"
    param_constraints = {
        "bin_s": P.BIN_S,
        "coarse_s": P.Interval(1.0, 86400.0, unit="s"),
        "level_period_s": P.Interval(1.0, 1e6, none_ok=True, unit="s"),
        "compass_period_s": P.Interval(1.0, 1e6, none_ok=True, unit="s"),
        "damping": P.Interval(0.1, 5.0, unit=""),
    }

    def __init__(self, *, bin_s=1.0, coarse_s=60.0, level_period_s=None, compass_period_s=None, damping=0.7071):
        self.bin_s = bin_s  # the loops' step (s)
        self.coarse_s = coarse_s  # length of the inertial-frame stage (s)
        self.level_period_s = level_period_s  # None: 2π·VRW/(g·ARW) from the sensor model (default_level_period)
        self.compass_period_s = compass_period_s  # None: COMPASS_TO_LEVEL levelling periods
        self.damping = damping  # ζ of both loops' complex pole pair

    def _align(self, problem: Problem) -> Estimate:
        rec, lat, sensor = problem.record, problem.latitude, problem.sensor
        if len(rec.gyro_axes) < 3 or len(rec.accel_axes) < 3:
            raise UnsupportedInput("the compass loop needs a gyro and an accelerometer triad")
        level = self.level_period_s if self.level_period_s is not None else default_level_period(sensor, self.bin_s, self.damping)
        compass = self.compass_period_s if self.compass_period_s is not None else COMPASS_TO_LEVEL * level
        gains = Gains(level, compass, self.damping, lat, normal_gravity(lat))
        if max(gains.k1_level, gains.k1_compass) * self.bin_s > MAX_STEP:
            raise UnsupportedInput(
                f"compass-loop: a loop period of {min(level, compass):.3g} s is too short for bin_s = {self.bin_s:g} s "
                f"(needs k1·bin_s ≤ {MAX_STEP}); use a longer period or a smaller bin_s"
            )
        bins = preintegrate(rec, self.bin_s)
        run = _Loop(bins, lat, sensor, self.coarse_s, gains)
        out = EstimateBuilder(
            problem.eval_times,
            {"bin_s": self.bin_s, "coarse_s": self.coarse_s, "level_period_s": level, "compass_period_s": compass, "damping": self.damping},
        )
        for te in problem.eval_times:
            K = int(np.searchsorted(bins.node_time, te + 1e-9, side="right") - 1)
            out.add(*run.answer(K))
        return out.build()


class _Loop:
    """Both stages over one record's bins, advanced as far as asked (``answer(K)`` for node K)."""

    def __init__(self, bins, lat, sensor, coarse_s, gains: Gains):
        self.bins, self.lat, self.gains = bins, lat, gains
        self.omega = earth_rate_ned(lat)
        self.g = np.array([0.0, 0.0, normal_gravity(lat)])
        self.noise = n = SensorNoise(sensor)
        self.Kc = int(np.clip(np.searchsorted(bins.node_time, bins.node_time[0] + coarse_s - 1e-9), 2, bins.K))
        self.Qc = np.zeros((N_STATE, N_STATE))  # white gyro noise drives φ and ψ alike; accelerometer noise δv
        for a in (PHI, PSI):
            for b in (PHI, PSI):
                self.Qc[a, b] = n.arw**2 * np.eye(3)
        self.Qc[DV, DV] = n.vrw**2 * np.eye(3)
        self.k = None  # the node the loops stand at (None: not started)

    def _start(self):
        """Stage 1 on bins 0..Kc−1, and the loops' initial state and error covariance at node Kc."""
        n = self.noise
        sol = inertial_frame_solve(self.bins, self.lat, self.Kc)
        self.C = sol.C_end.copy()
        self.v, self.z = np.zeros(3), np.zeros(3)
        self.B = np.eye(3)  # C_b(node Kc)^b(node k) by the raw gyros: the open-loop carry-back
        self.P = np.zeros((N_STATE, N_STATE))
        stage1_prior(self.P, sol, n, PHI, BG, BA)
        self.k = self.Kc

    def _step(self, k: int):
        """Bin k: the nominal, then the loops' feedback from the velocity at node k+1; the error covariance with them."""
        b = self.bins
        self.C, self.v, Cbar, dt = propagate_nominal(b, k, self.C, self.v, np.zeros(3), np.zeros(3), self.omega, self.g)
        self.B = self.B @ b.dR[k] @ exp1(-b.J[k] @ b.bias_hat)  # the nominal's own increment (no bias estimate)
        u, damp = self.gains.feedback(self.v, self.z)
        self.C = exp1(-u * dt) @ self.C
        self.z = self.z + self.v * dt
        self.v = self.v - damp * dt
        self.v[2] = 0.0  # the vertical channel does not enter the loops
        F = np.zeros((N_STATE, N_STATE))
        phi_error_model(F, self.omega, self.g, Cbar, PHI, DV, BG, BA)
        F[PSI, PSI] = -skew1(self.omega)  # ψ: the gyros' open-loop error since node Kc
        F[PSI, BG] = Cbar
        Phi, Q = _van_loan(F, self.Qc, dt)
        T = self.gains.error_map(dt)
        T[5, 5] = 0.0  # the vertical velocity is reset
        self.P = T @ (Phi @ self.P @ Phi.T + Q) @ T.T

    def answer(self, K: int):
        """(heading, σ, initial heading, σ, gyro bias, σ) at node K."""
        b, n = self.bins, self.noise
        if K <= self.Kc:
            return stage1_answer(b, self.lat, K, n)
        if self.k is None:
            self._start()
        while self.k < K:
            self._step(self.k)
            self.k += 1
        P = self.P
        h = self.C @ heading_jacobian_body(self.C)
        s = float(np.sqrt(h @ P[PHI, PHI] @ h))
        # the attitude at node Kc from the settled one, carried back by the gyros: error D·(φ − ψ)
        tk = float(b.node_time[K] - b.node_time[self.Kc])
        D = earth_turn(self.omega, tk)[0]  # n(t_K) → n(t_Kc)
        C_clone = D @ self.C @ self.B.T
        A = np.zeros((3, N_STATE))
        A[:, PHI], A[:, PSI] = D, -D
        P_cc = A @ P @ A.T
        P_cb = A @ P[:, BG]
        C0, s0 = carry_back(b, self.Kc, self.omega, C_clone, np.zeros(3), P_cc, P_cb, P[BG, BG], n.arw)
        return float(heading_from_matrix(self.C)), s, float(heading_from_matrix(C0)), s0, np.zeros(3), n.gyro_bias
