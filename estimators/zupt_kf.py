"""``zupt-kf``: the two-stage alignment of fielded systems, inertial-frame coarse then a zero-velocity Kalman filter.

Stage 1 is ``inertial-frame`` on the first ``coarse_s`` seconds. It gives the attitude with no initial
heading and with its first-order error. Stage 2, from there on, is the φ-angle error model of a
strapdown INS on a platform that does not translate on average, over preintegral bins of ``bin_s``.
The state is the attitude error φ (navigation frame, Ĉ = Exp(φ)·C_nb), the velocity error δv, the
gyro and accelerometer bias errors δb_g, δb_a, and a clone φ_c of φ at the start of stage 2:

    φ̇ = −ω_ie^n × φ + Ĉ·(δb_g + w_g)
    δv̇ = −f^n × φ − 2ω_ie^n × δv + Ĉ·(δb_a + w_a),   f^n = −g^n (a platform that does not translate)
    δḃ_g = δḃ_a = 0,  φ̇_c = 0

The measurement is the computed velocity itself: the true velocity is zero on average, and
``velocity_sigma`` is its 1σ (a sway's velocity). The filter is filterpy's KalmanFilter. The transition
and process noise come from Van Loan's method over each bin, with the bin's mean attitude and w_g, w_a
from the sensor model (ARW, VRW). The estimate is fed back into the nominal attitude, velocity, biases
and clone after each update. The initial covariance is stage 1's whole first-order attitude
covariance and the attitude's correlation with both biases (``inertial_frame.Solution``'s gains).

The heading at t0 is the clone, the refined attitude at the start of stage 2, carried back over stage 1
by the bias-corrected gyros. Its variance adds that stretch's angle random walk and the uncertainty of
the bias estimate along it. Units: rad, rad/s, m/s, m/s², s; frames NED and FRD.
"""

from __future__ import annotations

import numpy as np

from northbench.scenarios.earth import earth_rate_ned, heading_from_matrix, heading_jacobian_body, normal_gravity
from northbench.scenarios.geometry import exp1, skew1, so3_exp
from northbench.scenarios.measurement import earth_turn

from . import params as P
from .base import Estimate, EstimateBuilder, Estimator, Problem, UnsupportedInput
from .inertial_frame import SensorNoise
from .inertial_frame import solve as inertial_frame_solve
from .preintegration import preintegrate
from .rigid import prefix_products

VELOCITY_FLOOR = 0.1  # default velocity_sigma, in units of a bin's own velocity random walk VRW·√bin_s
PHI, DV, BG, BA, CL = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15)


class ZuptKF(Estimator):
    name = "zupt-kf"
    version = "1.0"
    models = ("spatial",)
    summary = "two-stage alignment: inertial-frame coarse, then a zero-velocity Kalman filter (filterpy) on the φ-angle error model with gyro and accel biases"
    online = True
    family = "filter"
    param_constraints = {
        "bin_s": P.BIN_S,
        "coarse_s": P.Interval(1.0, 86400.0, unit="s"),
        "velocity_sigma": P.Interval(0.0, 100.0, none_ok=True, open_lo=True, unit="m/s"),
    }

    def __init__(self, *, bin_s=1.0, coarse_s=60.0, velocity_sigma=None):
        self.bin_s = bin_s  # Kalman step (s)
        self.coarse_s = coarse_s  # length of the inertial-frame stage (s)
        self.velocity_sigma = velocity_sigma  # 1σ of the platform's velocity (m/s); None: VELOCITY_FLOOR·VRW·√bin_s

    def _align(self, problem: Problem) -> Estimate:
        rec, lat, sensor = problem.record, problem.latitude, problem.sensor
        if len(rec.gyro_axes) < 3 or len(rec.accel_axes) < 3:
            raise UnsupportedInput("the zero-velocity filter needs a gyro and an accelerometer triad")
        bins = preintegrate(rec, self.bin_s)
        run = _Run(bins, lat, sensor, self.coarse_s, self.velocity_sigma, self.bin_s)
        out = EstimateBuilder(problem.eval_times, {"bin_s": self.bin_s, "coarse_s": self.coarse_s})
        for te in problem.eval_times:
            K = int(np.searchsorted(bins.node_time, te + 1e-9, side="right") - 1)
            out.add(*run.answer(K))
        return out.build()


class _Run:
    """Both stages over one record's bins, advanced as far as asked (``answer(K)`` for node K)."""

    def __init__(self, bins, lat, sensor, coarse_s, velocity_sigma, bin_s):
        from filterpy.kalman import KalmanFilter

        self.bins, self.lat = bins, lat
        self.omega = earth_rate_ned(lat)
        self.g = np.array([0.0, 0.0, normal_gravity(lat)])
        self.noise = n = SensorNoise(sensor)
        self.Ng, self.Na, self.sbg, self.sba = n.arw, n.vrw, n.gyro_bias, n.accel_bias
        self.Kc = int(np.clip(np.searchsorted(bins.node_time, bins.node_time[0] + coarse_s - 1e-9), 2, bins.K))
        vs = velocity_sigma if velocity_sigma is not None else VELOCITY_FLOOR * self.Na * np.sqrt(bin_s)
        self.R = max(float(vs), 1e-9) ** 2 * np.eye(3)
        self.Qc = np.zeros((15, 15))  # white gyro and accelerometer noise, isotropic
        self.Qc[PHI, PHI] = self.Ng**2 * np.eye(3)
        self.Qc[DV, DV] = self.Na**2 * np.eye(3)
        self.kf = KalmanFilter(dim_x=15, dim_z=3)
        self.kf.H = np.zeros((3, 15))
        self.kf.H[:, DV] = np.eye(3)
        self.k = None  # the node the filter stands at (None: not started)

    def _start(self):
        """Stage 1 on bins 0..Kc−1, and the filter's initial state at node Kc."""
        b, Kc = self.bins, self.Kc
        # stage 1 without its accelerometer-bias estimate: the filter estimates the bias itself, from the
        # stage-1 attitude error's first-order dependence on it
        sol = inertial_frame_solve(b, self.lat, Kc)
        self.stage1 = sol
        self.C = sol.C_end.copy()  # nominal C_nb
        self.C_clone = sol.C_end.copy()
        self.v = np.zeros(3)
        self.bg = np.zeros(3)
        self.ba = np.zeros(3)
        P0 = np.zeros((15, 15))
        stage1_prior(P0, sol, self.noise, PHI, BG, BA)
        P0[DV, DV] = self.R
        P0[CL, :] = P0[PHI, :]
        P0[:, CL] = P0[:, PHI]
        P0[CL, CL] = P0[PHI, PHI]
        self.kf.x = np.zeros(15)
        self.kf.P = P0
        self.k = Kc

    def _step(self, k: int):
        """Propagate the nominal and the filter over bin k, update with the velocity at node k+1, feed back."""
        self.C, self.v, Cbar, dt = propagate_nominal(self.bins, k, self.C, self.v, self.bg, self.ba, self.omega, self.g)
        F = np.zeros((15, 15))
        phi_error_model(F, self.omega, self.g, Cbar, PHI, DV, BG, BA)
        self.kf.F, self.kf.Q = _van_loan(F, self.Qc, dt)
        self.kf.predict()
        self.kf.update(self.v, R=self.R)
        x = self.kf.x
        self.C = exp1(-x[PHI]) @ self.C
        self.C_clone = exp1(-x[CL]) @ self.C_clone
        self.v = self.v - x[DV]
        self.bg = self.bg + x[BG]
        self.ba = self.ba + x[BA]
        self.kf.x = np.zeros(15)

    def answer(self, K: int):
        """(heading, σ, initial heading, σ, gyro bias, σ) at node K."""
        if K <= self.Kc:
            return stage1_answer(self.bins, self.lat, K, self.noise)
        if self.k is None:
            self._start()
        while self.k < K:
            self._step(self.k)
            self.k += 1
        P = self.kf.P
        h = self.C @ heading_jacobian_body(self.C)
        s = float(np.sqrt(h @ P[PHI, PHI] @ h))
        C0, s0 = self._initial(P)
        return float(heading_from_matrix(self.C)), s, float(heading_from_matrix(C0)), s0, self.bg.copy(), np.sqrt(np.diag(P[BG, BG]))

    def _initial(self, P):
        """C_nb(t0) from the clone carried back over stage 1 by the bias-corrected gyros, and its heading σ."""
        return carry_back(self.bins, self.Kc, self.omega, self.C_clone, self.bg, P[CL, CL], P[CL, BG], P[BG, BG], self.Ng)


def stage1_prior(P, sol, noise, phi, bg, ba):
    """Fill P's blocks at the state slices given with the stage-1 attitude error at its last node and its
    dependence on the biases it came from, to first order (inertial_frame.Solution). The bias errors
    are the biases: their nominal is 0."""
    P[phi, phi] = sol.covariance(noise)[2:5, 2:5]
    P[bg, bg] = np.diag(noise.gyro_bias**2)
    P[ba, ba] = np.diag(noise.accel_bias**2)
    P[phi, bg] = sol.gyro_bias_gain[2:5] * noise.gyro_bias**2
    P[phi, ba] = sol.accel_bias_gain[2:5] * noise.accel_bias**2
    P[bg, phi] = P[phi, bg].T
    P[ba, phi] = P[phi, ba].T


def stage1_answer(bins, lat, K, noise):
    """(heading, σ, initial heading, σ, gyro bias, σ) at node K while still in stage 1 (inertial-frame)."""
    if K < 2:
        return 0.0, np.inf, 0.0, np.inf, np.zeros(3), noise.gyro_bias
    sol = inertial_frame_solve(bins, lat, K, noise)
    s0, sK = sol.sigmas(noise)
    return sol.heading_end, sK, sol.heading0, s0, np.zeros(3), noise.gyro_bias


def propagate_nominal(bins, k, C, v, bg, ba, omega, g):
    """The strapdown nominal over bin k on a platform that does not translate: (C_nb, v^n at node k+1,
    the bin's mean attitude, Δt), with gyro and accelerometer bias estimates bg, ba (body)."""
    dt = float(bins.dt[k])
    dR = bins.dR[k] @ exp1(bins.J[k] @ (bg - bins.bias_hat))
    Cbar = C @ (bins.M[k].T / dt)  # mean attitude over the bin
    # mean specific force over the bin in the navigation frame: the bin-start frame's mean (the
    # preintegrated up), less the navigation frame's own turn over half the bin
    f_n = C @ (bins.up[k] * bins.specific_force[k]) - Cbar @ ba  # the bias turns with the body
    f_n = f_n - 0.5 * dt * np.cross(omega, f_n)
    w2 = 2.0 * omega
    v = v + (f_n + g - np.cross(w2, v)) * dt
    C = earth_turn(omega, dt)[0].T @ C @ dR
    return C, v, Cbar, dt


def phi_error_model(F, omega, g, Cbar, phi, dv, bg, ba):
    """Fill F's blocks of the φ-angle error model (module docstring) at the state slices given."""
    F[phi, phi] = -skew1(omega)
    F[phi, bg] = Cbar
    F[dv, phi] = skew1(g)  # −f^n×φ with the model's own f^n = −g^n: the measured f^n's noise and
    # the platform's sway would couple a heading error into velocity that the data do not hold
    F[dv, dv] = -skew1(2.0 * omega)
    F[dv, ba] = Cbar


def carry_back(bins, Kc, omega, C_clone, bg, P_cc, P_cb, P_bb, arw):
    """C_nb(t0) from C_clone (C_nb at node Kc) carried back over bins 0..Kc−1 by the gyros corrected by
    bg, and its heading σ from the clone's covariance P_cc, its covariance with the gyro-bias error
    P_cb, that error's P_bb, and the stretch's angle random walk ``arw`` (rad/√s)."""
    dR = bins.dR[:Kc] @ so3_exp(bins.J[:Kc] @ (bg - bins.bias_hat))
    B = prefix_products(dR)  # C_b^{b0} at nodes 0..Kc
    tc = float(bins.node_time[Kc] - bins.node_time[0])
    D = earth_turn(omega, tc)[0]  # n(t_c) → n0
    C0 = D @ C_clone @ B[Kc].T
    # δφ0 = D·φ_c − C0·δθ_c, δθ_c = (Σ_l B_l Δt_l)·δb_g + the stage's angle random walk
    S = C0 @ np.einsum("kij,k->ij", B[:Kc], bins.dt[:Kc])
    A = np.hstack([D, -S])
    Pcb = np.block([[P_cc, P_cb], [P_cb.T, P_bb]])
    h = C0 @ heading_jacobian_body(C0)
    var = float(h @ (A @ Pcb @ A.T) @ h) + arw**2 * tc * float(h @ h)
    return C0, float(np.sqrt(var))


def _van_loan(F: np.ndarray, Qc: np.ndarray, dt: float):
    """(Φ, Q_d) of ẋ = F x + w, E[w wᵀ] = Qc δ(t), over dt (Van Loan, 1978)."""
    from scipy.linalg import expm

    n = F.shape[0]
    A = np.zeros((2 * n, 2 * n))
    A[:n, :n] = -F * dt
    A[:n, n:] = Qc * dt
    A[n:, n:] = F.T * dt
    E = expm(A)
    Phi = E[n:, n:].T
    return Phi, Phi @ E[:n, n:]
