"""The declared-static measurement model: a platform that does not turn, beyond a stated sway.

The user declares that the body keeps one attitude C = C_nb, up to a sway δ_k at each bin node:
C_nb(t_k) = C·Exp(δ_k), δ_k i.i.d. N(0, σ_s²·I) per axis (``sway_sigma``, rad; 0 = strictly static).
Per bin k of Δt_k (``preintegration.Bins``; body frame FRD, navigation frame NED):

- gyro:  φ_k = Log ΔR_k = Δt_k·(Cᵀ·ω_ie^n + b_k) + δ_{k+1} − δ_k + n_k,   cov n_k = ``bins.cov[k]`` (ARW);
- accel: u_k, the "up" of the bin's mean specific force in the bin-start body frame,
         = Exp(−δ_k)·Cᵀ·u^n + P⊥·b_a/g + m_k,   u^n = (0, 0, −1),   1σ ``bins.up_sigma[k]`` in the two
         directions across gravity;

b_k the gyro bias of ``scenarios.bias_model`` (its transition from node to node, the turn-on state c
where a Gauss–Markov part decays towards it) and b_a a constant accelerometer bias, each with the
sensor model's prior. With σ_s = 0 this is the known-rotation problem of the bound
(``scenarios.crlb``, ``rotation="known"``): the gyros measure the Earth rate and the bias directly, the
relative rotation being known to be the identity. Neglected: terms of second order in δ (a sway's
coning, δ×Ω), which is what limits the sway that may be declared.

Given C the model is linear in (b, c, b_a, δ); C = Exp(θ)·Ĉ, θ in the navigation frame, is linearised
about a nominal Ĉ. The Kalman filter over the bins (filterpy) carries x = [θ, b_k, (c), b_a, (δ_0, δ_k,
δ_{k+1})]: one update per bin (five rows: φ_k and u_k), then the bias transition and the sway shift
δ_k ← δ_{k+1}, δ_{k+1} ~ N(0, σ_s²). δ_0 is kept: the heading at t0 is that of C·Exp(δ_0). The prior on
θ carries no heading (σ of a heading uniform on the circle) and a loose tilt.
"""

from __future__ import annotations

import numpy as np

from northbench.scenarios.bias_model import BiasModel
from northbench.scenarios.earth import OMEGA_IE, earth_rate_ned, normal_gravity
from northbench.scenarios.geometry import UNIFORM_HEADING_SIGMA, exp1, quat_from_euler_zyx, quat_to_matrix, skew1, so3_log
from northbench.scenarios.measurement import static_attitude

from .base import UnsupportedInput, heading_with_sigma
from .preintegration import Bins, preintegrate

UP_N = np.array([0.0, 0.0, -1.0])
TILT_PRIOR_SIGMA = 0.1  # rad: the loose prior of the nominal's tilt error (the levelling pins it far tighter)
START_S = 10.0  # s of data that give the first nominal attitude (levelled mean gyro, as ``coarse``)
MOTION_LIMIT_RAD = np.radians(0.5)  # the integrated gyro may not wander further from its mean-rate line...
MOTION_NOISE_SIGMAS = 6.0  # ... nor more than this many σ of its noise and the declared sway
RELINEARISE_RAD = 0.01  # the filter re-runs its pass at its own estimate once that is this far from its nominal...
RELINEARISE_GROWTH = 0.25  # ... and the data have grown by this fraction since the last re-run


class StaticModel:
    """The declared-static model over ``bins`` (which must carry the levelling summaries)."""

    def __init__(self, bins: Bins, latitude: float, sensor, sway_sigma: float = 0.0):
        self.node_time = np.array(bins.node_time[:1], dtype=float)
        self.dt, self.phi, self.cov = np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3, 3))
        self.up, self.up_sigma = np.zeros((0, 3)), np.zeros(0)
        self.append(bins)
        self.omega = earth_rate_ned(latitude)
        self.g = normal_gravity(latitude)
        self.sway = float(sway_sigma)
        self.bias = BiasModel.from_triad(sensor.gyro)
        self.with_c = self.bias.has_turn_on_state
        self.accel_bias_sigma = np.asarray(sensor.accel.bias_sigma, dtype=float)
        self.arw = np.asarray(sensor.gyro.noise_density, dtype=float)
        # state layout
        i = 6
        self.TH, self.BG = slice(0, 3), slice(3, 6)
        self.C = slice(i, i + 3) if self.with_c else None
        i += 3 if self.with_c else 0
        self.BA = slice(i, i + 3)
        i += 3
        if self.sway > 0:
            self.D0, self.DK, self.DN = slice(i, i + 3), slice(i + 3, i + 6), slice(i + 6, i + 9)
            i += 9
        else:
            self.D0 = self.DK = self.DN = None
        self.n = i
        self._transitions = {}

    def append(self, bins: Bins) -> None:
        """Take in the bins that follow (a stream's; their node 0 is the last node held)."""
        if bins.up is None:
            raise ValueError("the declared-static model needs the accelerometer summaries (preintegrate with levelling)")
        self.node_time = np.concatenate([self.node_time, bins.node_time[1:]])
        self.dt = np.concatenate([self.dt, bins.dt])
        self.phi = np.concatenate([self.phi, so3_log(bins.dR)])  # (K, 3) rad, the gyros' rotation vector per bin
        self.cov = np.concatenate([self.cov, bins.cov])
        self.up = np.concatenate([self.up, bins.up])
        self.up_sigma = np.concatenate([self.up_sigma, bins.up_sigma])

    @property
    def K(self) -> int:
        return int(self.dt.size)

    # --- the first nominal attitude -------------------------------------------------------------
    def start_attitude(self, K: int) -> np.ndarray:
        """C_nb from bins 0..K−1: roll and pitch from the mean "up", heading from the levelled mean gyro."""
        K = max(1, min(K, self.K))
        return quat_to_matrix(quat_from_euler_zyx(*static_attitude(
            np.mean(self.up[:K], axis=0), self.phi[:K].sum(axis=0) / self.dt[:K].sum())))

    def start_bins(self, first_eval_node: int) -> int:
        """How many bins give the first nominal: ``START_S`` of data, never beyond the first answer."""
        k = int(np.searchsorted(self.node_time, self.node_time[0] + START_S - 1e-9))
        return int(max(1, min(k, first_eval_node, self.K)))

    # --- the filter ------------------------------------------------------------------------------
    def prior(self, theta_mean=None) -> tuple[np.ndarray, np.ndarray]:
        """(x0, P0): θ about the nominal (``theta_mean`` its prior mean there), the bias model's priors,
        the accelerometer bias prior, and δ_0 = δ_k (node 0), δ_{k+1} independent."""
        x0, P0 = np.zeros(self.n), np.zeros((self.n, self.n))
        if theta_mean is not None:
            x0[self.TH] = theta_mean
        P0[self.TH, self.TH] = np.diag([TILT_PRIOR_SIGMA**2, TILT_PRIOR_SIGMA**2, UNIFORM_HEADING_SIGMA**2])
        bm = self.bias
        P0[self.BG, self.BG] = np.diag(bm.initial_variance())
        if self.with_c:
            P0[self.C, self.C] = P0[self.BG, self.C] = P0[self.C, self.BG] = np.diag(bm.turn_on_sigma**2)
        P0[self.BA, self.BA] = np.diag(self.accel_bias_sigma**2)
        if self.sway > 0:
            s2 = self.sway**2 * np.eye(3)
            for a in (self.D0, self.DK):
                for c in (self.D0, self.DK):
                    P0[a, c] = s2
            P0[self.DN, self.DN] = s2
        return x0, P0

    def transition(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(F, Q) from a node to the next, Δt later: the bias transition and the sway shift."""
        if dt in self._transitions:
            return self._transitions[dt]
        F, Q = np.eye(self.n), np.zeros((self.n, self.n))
        phi, one_minus, q = self.bias.transition(dt)
        F[self.BG, self.BG] = np.diag(phi)
        if self.with_c:
            F[self.BG, self.C] = np.diag(one_minus)
        Q[self.BG, self.BG] = np.diag(q)
        if self.sway > 0:
            F[self.DK, :] = 0.0
            F[self.DK, self.DN] = np.eye(3)
            F[self.DN, :] = 0.0
            Q[self.DN, self.DN] = self.sway**2 * np.eye(3)
        self._transitions[dt] = F, Q
        return F, Q

    def jacobian(self, C_hat: np.ndarray):
        """H(Δt) of a bin of length Δt linearised at the nominal ``C_hat`` (5 × n, cached per Δt), and the
        basis E (3, 2) across the nominal's "up"."""
        u_hat = C_hat.T @ UP_N
        E = _across(u_hat)  # (3, 2)
        base = np.zeros((5, self.n))
        base[3:5, self.TH] = E.T @ C_hat.T @ skew1(UP_N)
        base[3:5, self.BA] = E.T / self.g
        if self.sway > 0:
            base[0:3, self.DN] = np.eye(3)
            base[0:3, self.DK] = -np.eye(3)
            base[3:5, self.DK] = E.T @ skew1(u_hat)
        A = C_hat.T @ skew1(self.omega)
        cache = {}

        def H(dt: float) -> np.ndarray:
            if dt not in cache:
                h = base.copy()
                h[0:3, self.TH] = dt * A
                h[0:3, self.BG] = dt * np.eye(3)
                cache[dt] = h
            return cache[dt]

        return H, E

    def measurements(self, C_hat: np.ndarray, E: np.ndarray, k0: int, k1: int):
        """Bins k0..k1−1's measurements z_k ≈ H(Δt_k)·x linearised at the nominal ``C_hat``: (z (n, 5),
        R (n, 5, 5)). Rows 0–2: the gyro rotation vector less the nominal's Earth rate (rad); rows 3–4:
        "up" across gravity (E from ``jacobian``)."""
        sl = slice(k0, k1)
        z = np.concatenate([self.phi[sl] - self.dt[sl, None] * (C_hat.T @ self.omega), self.up[sl] @ E], axis=1)
        R = np.zeros((z.shape[0], 5, 5))
        R[:, 0:3, 0:3] = self.cov[sl]
        R[:, 3, 3] = R[:, 4, 4] = self.up_sigma[sl] ** 2
        return z, R

    # --- answers ---------------------------------------------------------------------------------
    def answer(self, C_hat: np.ndarray, x: np.ndarray, P: np.ndarray, motion: bool):
        """(heading, σ, initial heading, σ, gyro bias, σ) at the filter's node: C = Exp(θ)·Ĉ, at t0
        C·Exp(δ_0), now C·Exp(δ_k); a declaration the data contradict (``motion``) answers "unknown"."""
        C = exp1(x[self.TH]) @ C_hat
        sb = np.sqrt(np.maximum(np.diag(P)[self.BG], 0.0))
        if motion:
            u = UNIFORM_HEADING_SIGMA
            return 0.0, u, 0.0, u, np.zeros(3), sb
        out = []
        for D in (self.DK, self.D0):
            A = np.zeros((3, self.n))
            A[:, self.TH] = C.T  # body-frame tangent of Exp(θ)·Ĉ
            Cd = C
            if D is not None:
                A[:, D] = np.eye(3)
                Cd = C @ exp1(x[D])
            out.append(heading_with_sigma(Cd, A @ P @ A.T))
        (psi, s), (psi0, s0) = out
        return psi, s, psi0, s0, x[self.BG], sb

    def moved(self, K: int) -> bool:
        """True when bins 0..K−1 contradict the declaration: the integrated gyro wanders from its
        mean-rate line by more than ``MOTION_LIMIT_RAD`` or ``MOTION_NOISE_SIGMAS`` × its noise and sway,
        or its mean rate exceeds the Earth rate by that many σ of the bias, noise and sway."""
        if K < 2:
            return False
        cum = np.cumsum(self.phi[:K], axis=0)
        t = np.cumsum(self.dt[:K])
        T = float(t[-1])
        wander = float(np.max(np.linalg.norm(cum - np.outer(t / T, cum[-1]), axis=1)))
        noise = float(np.max(self.arw)) * np.sqrt(T) + np.sqrt(2.0) * self.sway
        # a steady turn keeps to the line: its mean rate is above what the Earth, bias and noise allow
        rate_limit = OMEGA_IE + MOTION_NOISE_SIGMAS * (float(np.linalg.norm(self.bias.turn_on_sigma)) + noise / T)
        return wander > max(MOTION_LIMIT_RAD, MOTION_NOISE_SIGMAS * noise) or float(np.linalg.norm(cum[-1])) / T > rate_limit


def static_bins(record, bin_s: float, sensor) -> Bins:
    """The record's bins with the sensor model's noise densities (the gyro covariance, the levelling σ)."""
    return preintegrate(record, bin_s, gyro_noise_density=np.asarray(sensor.gyro.noise_density, dtype=float), accel_noise_density=np.asarray(sensor.accel.noise_density, dtype=float))


def check_triads(record) -> None:
    if not (all(record.gyro_axes) and all(record.accel_axes)):
        raise UnsupportedInput("the declared-static model needs a gyro and an accelerometer triad")


def _across(u: np.ndarray) -> np.ndarray:
    """(3, 2): an orthonormal basis of the plane across the unit vector u."""
    a = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(u, a)
    e1 /= np.linalg.norm(e1)
    return np.column_stack([e1, np.cross(u, e1)])


def theta_between(C_from: np.ndarray, C_to: np.ndarray) -> np.ndarray:
    """θ with C_to = Exp(θ)·C_from (navigation frame, rad)."""
    return so3_log(C_to @ C_from.T)


class StaticFilter:
    """The Kalman filter (filterpy) of the declared-static model linearised at a nominal ``C_hat``,
    advanced bin by bin as far as asked. The model being linear given the attitude, a pass over the data
    is the exact solution of the problem linearised there, with its covariance. ``theta_mean``: the
    prior mean of θ at the nominal."""

    def __init__(self, model: StaticModel, C_hat: np.ndarray, theta_mean=None):
        from filterpy.kalman import KalmanFilter

        self.model, self.C_hat = model, np.array(C_hat, dtype=float)
        self.H, self.E = model.jacobian(self.C_hat)
        self.kf = KalmanFilter(dim_x=model.n, dim_z=5)
        self.kf.x, self.kf.P = model.prior(theta_mean)
        self.k = 0  # the node the filter stands at: bins 0..k−1 are in

    def advance(self, K: int) -> None:
        m, kf = self.model, self.kf
        if K <= self.k:
            return
        z, R = m.measurements(self.C_hat, self.E, self.k, K)
        for i, dt in enumerate(m.dt[self.k : K]):
            kf.update(z[i], R=R[i], H=self.H(float(dt)))
            kf.F, kf.Q = m.transition(float(dt))
            kf.predict()
        self.k = K

    def answer(self, motion: bool):
        return self.model.answer(self.C_hat, self.kf.x, self.kf.P, motion)


class OnlineFilter:
    """``static-kf``'s filter: a ``StaticFilter`` pass that, after any bin node where its estimate has
    moved ``RELINEARISE_RAD`` from its nominal (and the data have grown by ``RELINEARISE_GROWTH`` since
    the last re-run, so that the re-runs cost O(K) in all), re-runs the pass over the bins so far
    linearised at that estimate, the prior held where the first nominal put it. A nominal from the first
    seconds of a swaying base can be anywhere round the circle; one pass linearised there would stay
    wrong. The re-runs depend only on the data up to each node, so a stream answers as the batch run
    on the same prefix does."""

    def __init__(self, model: StaticModel, C_start: np.ndarray):
        self.model, self.C_start = model, np.array(C_start, dtype=float)
        self.f = StaticFilter(model, self.C_start)
        self.k_rerun = 0
        self.reruns = 0

    def advance(self, K: int) -> None:
        while self.f.k < K:
            self.f.advance(self.f.k + 1)
            k = self.f.k
            step = self.f.kf.x[self.model.TH]
            if float(np.linalg.norm(step)) > RELINEARISE_RAD and k - self.k_rerun >= RELINEARISE_GROWTH * self.k_rerun:
                C = exp1(step) @ self.f.C_hat
                self.f = StaticFilter(self.model, C, theta_mean=theta_between(C, self.C_start))
                self.f.advance(k)
                self.k_rerun, self.reruns = k, self.reruns + 1

    def answer(self, motion: bool):
        return self.f.answer(motion)
