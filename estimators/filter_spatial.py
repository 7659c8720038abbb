"""The filters' spatial model: the smoothers' measurement model (``spatial_graph``, ``preintegration``,
``scenarios.measurement``) written as a recursive error-state model, so that filter against smoother
differs in the inference only.

Spatial model (error-state, multiplicative on SO(3)). Nominal: attitude R (3×3), biases b = [b_g, b_a]
(with the turn-on gyro bias c when the bias model has it as a state of its own) and a clone R_0 of the
initial attitude. Error state (12, or 15 with c):

    δx = [φ (3), δb_g (3), δb_a (3), (δc (3),) φ_0 (3)]      R_true = Exp(φ)·R   (left, navigation-frame tangent)

The left (navigation-frame) error is chosen because in the ``exact`` compensation (attitudes relative
to the navigation frame frozen at t0, an inertial frame) it does not move under propagation,
φ⁺ = φ + R⁺·J·δb_g + R⁺·η (F_φφ = I), and its third component is the heading error itself for a level
platform (a heading prior is diag(σ_tilt², σ_tilt², σ_ψ²) in these axes). The heading Jacobian in
these coordinates is j_body(C_nb)·Rᵀ (the body-tangent ``heading_jacobian_body`` of gtsam's
convention, with the body covariance Rᵀ·P_φ·R). φ_0 is a stochastic clone of the error at node 0
(constant, correlated through P): the initial heading and its 1σ are those of a fixed-point smoother.

Per bin k: at node k the levelling update of the smoothers' levelling factor,
P·(|f|·Rᵀ·up_k + M̄_k·b_a − f(b_g)) with σ = up_sigma·|f| — M̄ = Mᵀ/Δt the mean rotation of the bin
(a body-fixed accelerometer bias averaged in bin-start axes), f(b_g) = f + dfdb·(b_g − b̂) (the partial
rotations depend on the gyro bias); then the gyro preintegral moves node k to node k+1: ``exact``
R⁺ = R·ΔR(b̂), up_k = Exp(ω_ie^n·(t_mid − t0))·(−ẑ); ``zeroth`` R⁺ = R·Exp(Log ΔR(b̂) − Δt·Rᵀω_ie^n)
(the paper's eq. 14), attitudes in the local navigation frame, up_k turned by the Earth over half a
bin; the gyro bias by the transition of ``scenarios.bias_model`` (b_g⁺ = φ·b_g + (1 − φ)·c + w; constant
when the sensor model has no bias instability or random walk). Process noise: the preintegral
covariance (``bins.cov``) and the bias steps, times ``process_noise_scale``.
"""

from __future__ import annotations

import numpy as np

from northbench.scenarios.bias_model import BiasModel
from northbench.scenarios.earth import earth_rate_ned, heading_from_matrix, heading_jacobian_body, level_from_specific_force
from northbench.scenarios.geometry import cross, exp1, jr_inv_apply, left_jacobian, quat_from_euler_zyx, quat_to_matrix, rotate, skew, so3_exp, so3_log, wrap_rotvec
from northbench.scenarios.measurement import Levelling, earth_turn, up_reference, zeroth_order_earth_rotation

from .preintegration import Bins, preintegrate

TILT_PRIOR_SIGMA = 0.1  # rad: a weak prior on the initial tilt (the first levelling fixes it)
MIN_GYRO_BIAS_SIGMA = 1e-12  # rad/s, as the smoothers floor a "known" bias
MIN_ACCEL_BIAS_SIGMA = 1e-9  # m/s²
MIN_ANGLE_NOISE = 1e-20  # rad² per bin: keeps P definite with noiseless gyros
KARCHER_SPREAD = 0.2  # rad


def _wrap_blocks(d, clone: slice):
    """Wrap the rotation-vector blocks φ (0:3) and the clone's of (batched) spatial error states, in place."""
    if abs(d[..., 0:3]).max() < 1.8 and abs(d[..., clone]).max() < 1.8:  # every |θ| < √3·1.8 < π
        return d
    d[..., 0:3] = wrap_rotvec(d[..., 0:3])
    d[..., clone] = wrap_rotvec(d[..., clone])
    return d


class Nominal:
    """Nominal state of the spatial model (mutable): attitude R, biases b = [b_g, b_a(, c)] (physical units), clone R0."""

    __slots__ = ("R", "R0", "b")

    def __init__(self, R, b, R0):
        self.R, self.b, self.R0 = R, b, R0

    @property
    def bg(self):
        return self.b[0:3]

    @property
    def ba(self):
        return self.b[3:6]

    def copy(self) -> Nominal:
        return Nominal(self.R.copy(), self.b.copy(), self.R0.copy())


class SpatialModel:
    PHI, BG, BA = slice(0, 3), slice(3, 6), slice(6, 9)

    def __init__(self, bins: Bins, latitude: float, sensor, compensation: str, psi0: float, sigma0: float, process_noise_scale: float = 1.0):
        s = sensor
        self.compensation = compensation
        self.omega = earth_rate_ned(latitude)
        self.t0 = float(bins.node_time[0])
        self.psi0, self.sigma0 = psi0, sigma0
        self.q = float(process_noise_scale)
        self.bias_model = bm = BiasModel.from_triad(s.gyro)
        self.with_c = bm.has_turn_on_state
        self.nb = 9 if self.with_c else 6  # bias states: [b_g, b_a(, c)]
        self.n = 3 + self.nb + 3
        self.n_core = self.n - 3  # without the clone
        self.PHI0 = slice(self.n - 3, self.n)
        self.sbg = np.maximum(np.sqrt(bm.initial_variance()), MIN_GYRO_BIAS_SIGMA)  # the gyro bias scale
        self.sba = np.maximum(np.asarray(s.accel.bias_sigma, dtype=float), MIN_ACCEL_BIAS_SIGMA)
        self.db = np.concatenate([self.sbg, self.sba] + ([self.sbg] if self.with_c else []))  # physical = db · scaled
        self.I = np.eye(self.n)
        self.level0 = level_from_specific_force(bins.up[0])  # roll, pitch of the first bin
        self.set_bins(bins, 0)

    @staticmethod
    def preintegrate(record, sensor, bin_s: float, latitude: float) -> Bins:
        """The bins this model runs on, from ``record``."""
        N = np.asarray(sensor.gyro.noise_density, dtype=float)
        vrw = np.asarray(sensor.accel.noise_density, dtype=float)
        return preintegrate(record, bin_s, gyro_noise_density=N, accel_noise_density=vrw)

    def set_bins(self, b: Bins, k0: int):
        """Run on ``b``, whose node 0 is node ``k0`` of the record (a stream passes the bins it has not
        stepped yet; indices k stay those of the record)."""
        self.bins: Bins = b
        self.k0 = int(k0)
        self.K = self.k0 + b.K
        # levelling measurements (all bins at once; "up" as the smoothers: ``scenarios.measurement``)
        self.up_ref = up_reference(self.omega, b.t_mid, self.t0 if self.compensation == "exact" else b.node_time[:-1])
        L = Levelling.from_bins(b, self.up_ref)
        self.g, self.Pk, self.z, self.PA, self.PG = L.g, L.P, L.z, L.PM, L.PG
        self.Rm = L.sigma**2
        # fixed pieces of F, H
        self.F_zeroth = np.swapaxes(earth_turn(self.omega, b.dt), 1, 2) if self.compensation == "zeroth" else None
        self.H_ba = self.PA * self.sba[None, None, :]  # scaled
        self.H_bg = -self.PG * self.sbg[None, None, :]
        self.gU = self.g[:, None, None] * skew(self.up_ref)  # g·[up]×
        self.PB = np.concatenate([-self.PG, self.PA], axis=2)  # levelling against the biases [b_g, b_a]
        self.HB = np.concatenate([self.H_bg, self.H_ba], axis=2)  # … in scaled units
        self.b_ref = np.concatenate([b.bias_hat, np.zeros(3)])
        self.Rm2 = self.Rm[:, None, None] * np.eye(2)
        self.JS = b.J * self.sbg[None, None, :]  # ∂ΔR/∂(scaled bias)
        self.covq = (b.cov + MIN_ANGLE_NOISE * np.eye(3)) * self.q  # attitude noise (ΔR tangent), inflated
        # the gyro bias transition per bin (``scenarios.bias_model``), scaled units
        self.bias_phi, self.bias_pull, qb = self.bias_model.transition(b.dt)
        self.Qbias = qb / self.sbg**2 * self.q if self.bias_model.varying else None

    def node_time(self, k: int) -> float:
        return float(self.bins.node_time[k - self.k0])

    # -- initial state
    def initial(self, psi0=None, sigma0=None):
        psi0 = self.psi0 if psi0 is None else psi0
        sigma0 = self.sigma0 if sigma0 is None else sigma0
        roll, pitch = self.level0
        C0 = quat_to_matrix(quat_from_euler_zyx(roll, pitch, psi0))
        nom = Nominal(C0.copy(), np.zeros(self.nb), C0.copy())
        P = np.zeros((self.n, self.n))
        P0 = np.diag([TILT_PRIOR_SIGMA**2, TILT_PRIOR_SIGMA**2, sigma0**2])  # nav axes: heading about down
        P[self.PHI, self.PHI] = P0
        P[self.PHI0, self.PHI0] = P0
        P[self.PHI, self.PHI0] = P0
        P[self.PHI0, self.PHI] = P0
        bm = self.bias_model
        P[self.BG, self.BG] = np.diag(bm.initial_variance() / self.sbg**2)
        P[self.BA, self.BA] = np.eye(3)
        if self.with_c:  # c and b_g = c + d share the turn-on variance (on axes where d decays towards c;
            # elsewhere c enters nothing and is left uncorrelated, which keeps P definite)
            gm = bm.gm_sigma > 0
            C = np.diag(bm.turn_on_sigma**2 / self.sbg**2)
            P[9:12, 9:12] = C
            P[self.BG, 9:12] = P[9:12, self.BG] = C * gm[:, None]
        return nom, P

    # -- propagation over bin k (updates the nominal in place); F, Q in scaled units
    def delta_R(self, k, bg):
        b = self.bins
        return b.dR[k - self.k0] @ exp1(b.J[k - self.k0] @ (bg - b.bias_hat))

    def propagate_nominal(self, nom: Nominal, k: int):
        dR = self.delta_R(k, nom.bg)
        if self.compensation == "exact":
            nom.R = nom.R @ dR
        else:
            c = so3_log(dR) - zeroth_order_earth_rotation(nom.R, self.bins.dt[k - self.k0], self.omega)
            nom.R = nom.R @ exp1(c)
        if self.with_c:  # the bias decays towards the turn-on bias
            i = k - self.k0
            nom.b[0:3] = self.bias_phi[i] * nom.b[0:3] + self.bias_pull[i] * nom.b[6:9]
        return nom

    def propagate(self, nom: Nominal, k: int):
        self.propagate_nominal(nom, k)
        Rp = nom.R
        F = self.I.copy()
        if self.F_zeroth is not None:
            F[0:3, 0:3] = self.F_zeroth[k - self.k0]
        F[0:3, 3:6] = Rp @ self.JS[k - self.k0]
        Q = np.zeros((self.n, self.n))
        Q[0:3, 0:3] = Rp @ self.covq[k - self.k0] @ Rp.T
        if self.Qbias is not None:
            i = k - self.k0
            Q[3:6, 3:6] = np.diag(self.Qbias[i])
            if self.with_c:
                F[3:6, 3:6] = np.diag(self.bias_phi[i])
                F[3:6, 9:12] = np.diag(self.bias_pull[i])
        return F, Q

    # -- levelling measurement at node k
    def measurement(self, nom: Nominal, k: int):
        PRt = self.Pk[k - self.k0] @ nom.R.T
        h = self.g[k - self.k0] * (PRt @ self.up_ref[k - self.k0]) + self.PB[k - self.k0] @ (nom.b[0:6] - self.b_ref)
        H = np.zeros((2, self.n))
        H[:, 0:3] = PRt @ self.gU[k - self.k0]
        H[:, 3:9] = self.HB[k - self.k0]
        return self.z[k - self.k0], h, H, self.Rm2[k - self.k0]

    # -- error injection (scaled δx) and covariance reset Jacobian
    def inject(self, nom: Nominal, dx: np.ndarray):
        nom.R = exp1(dx[0:3]) @ nom.R
        nom.b = nom.b + dx[3 : 3 + self.nb] * self.db
        nom.R0 = exp1(dx[self.PHI0]) @ nom.R0
        return nom

    def reset_jacobian(self, dx):
        """Covariance reset after injecting dx (J_l of the attitude corrections); None when it is the identity
        to within 5e-5 relative (corrections below 1e-4 rad: P needs no such precision)."""
        c = self.PHI0
        if abs(dx[0:3]).max() < 1e-4 and abs(dx[c]).max() < 1e-4:
            return None
        G = self.I.copy()
        G[0:3, 0:3] = left_jacobian(dx[0:3])
        G[c, c] = left_jacobian(dx[c])
        return G

    # -- frames and output
    def to_nav(self, k: int, R: np.ndarray) -> np.ndarray:
        """C_nb at node k from a filter attitude."""
        if self.compensation == "exact":
            return earth_turn(self.omega, self.bins.node_time[k - self.k0] - self.t0)[0].T @ R
        return R

    def heading_sigma(self, C_nb, R, Pphi):
        j = heading_jacobian_body(C_nb) @ R.T  # nav-tangent (left) heading Jacobian
        var = float(j @ Pphi @ j)
        return float(heading_from_matrix(C_nb)), (np.sqrt(var) if var > 0 else float("inf"))

    def report(self, nom: Nominal, P: np.ndarray, k: int):
        """(heading, σ, initial heading, σ, gyro bias, σ) at node k."""
        h, s = self.heading_sigma(self.to_nav(k, nom.R), nom.R, P[0:3, 0:3])
        h0, s0 = self.heading_sigma(nom.R0, nom.R0, P[self.PHI0, self.PHI0])
        vb = np.diag(P)[3:6] * self.sbg**2
        return h, s, h0, s0, nom.bg.copy(), np.sqrt(np.where(vb > 0, vb, np.inf))

    def quick_headings(self, nom: Nominal, P: np.ndarray):
        """(initial heading, σ, current heading in the filter frame, σ): cheap, for comparing filters at one node."""
        h0, s0 = self.heading_sigma(nom.R0, nom.R0, P[self.PHI0, self.PHI0])
        h, s = self.heading_sigma(nom.R, nom.R, P[0:3, 0:3])
        return h0, s0, h, s

    def initial_output(self, nom0: Nominal, e0: np.ndarray, P0: np.ndarray):
        """(initial heading, σ) from the prior nominal at node 0 and a smoothed error (core states)."""
        R0 = so3_exp(e0[0:3]) @ nom0.R
        return self.heading_sigma(R0, R0, P0[0:3, 0:3])

    # -- batched sigma-point maps (UKF); X are scaled error states (m, 12) around ``nom`` / ``nom_next``
    def propagate_sigmas(self, nom_prev: Nominal, nom_next: Nominal, k: int, X: np.ndarray) -> np.ndarray:
        """Errors after bin k of sigma points X (errors at node k around nom_prev), relative to nom_next.

        Each point is the full state Exp(φ_i)·R̂, b̂_g + δb_i propagated by the nonlinear preintegral.
        ``exact``: R_i⁺·R̂⁺ᵀ = Exp(φ_i)·Exp(v_i) with v_i = R̂·ΔR·Log(Exp(J b_i)·Exp(−J b̂)) (BCH to second
        order: J b is at most ~1e-2 rad) and φ_i⁺ = Log(Exp(φ_i)·Exp(v_i)) = φ_i + J_r⁻¹(φ_i)·v_i + O(|v|²),
        closed forms without a matrix Log; ``zeroth``: the full matrix computation.
        """
        b = self.bins
        X = np.atleast_2d(X)
        bg = nom_prev.bg + X[:, 3:6] * self.sbg
        out = X.copy()
        if self.with_c:  # b_g⁺ = φ·b_g + (1 − φ)·c, in errors about the propagated nominal
            i = k - self.k0
            out[:, 3:6] = self.bias_phi[i] * X[:, 3:6] + self.bias_pull[i] * X[:, 9:12]
        if self.compensation == "exact":
            Jb_i = (bg - b.bias_hat) @ b.J[k - self.k0].T
            Jb = b.J[k - self.k0] @ (nom_prev.bg - b.bias_hat)
            w = (Jb_i - Jb) - 0.5 * cross(Jb_i, Jb)
            v = w @ (nom_prev.R @ b.dR[k - self.k0]).T
            out[:, 0:3] = X[:, 0:3] + jr_inv_apply(X[:, 0:3], v)
            return out
        Ri = so3_exp(X[:, 0:3]) @ nom_prev.R  # (m, 3, 3)
        dR = b.dR[k - self.k0] @ so3_exp((bg - b.bias_hat) @ b.J[k - self.k0].T)
        c = so3_log(dR) - zeroth_order_earth_rotation(Ri, b.dt[k - self.k0], self.omega)
        Rn = Ri @ so3_exp(c)
        out[:, 0:3] = so3_log(Rn @ nom_next.R.T)
        return out

    def measure_sigmas(self, nom: Nominal, k: int, X: np.ndarray) -> np.ndarray:
        """Levelling predicted for each sigma point: P·(g·(Exp(φ_i)R̂)ᵀu + M̄·b_a,i − dfdb·(b_g,i − b̂))."""
        X = np.atleast_2d(X)
        p = rotate(-X[:, 0:3], self.up_ref[k - self.k0]) @ nom.R  # rows: R̂ᵀ·Exp(−φ_i)·u
        ba = nom.ba + X[:, 6:9] * self.sba
        bg = nom.bg - self.bins.bias_hat + X[:, 3:6] * self.sbg
        return self.g[k - self.k0] * p @ self.Pk[k - self.k0].T + ba @ self.PA[k - self.k0].T - bg @ self.PG[k - self.k0].T

    # -- manifold-aware vector operations on (batched) scaled error states
    def residual_x(self, a, b):
        """a ⊖ b for scaled error states: the difference, rotation blocks wrapped to |θ| ≤ π."""
        d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
        return _wrap_blocks(d, self.PHI0)

    def state_add(self, x, dx):
        return _wrap_blocks(np.asarray(x, dtype=float) + np.asarray(dx, dtype=float), self.PHI0)

    def x_mean(self, sigmas, Wm):
        """Weighted mean; the rotation blocks as a Karcher mean on SO(3) when the points spread beyond
        KARCHER_SPREAD (below it the mean in the nominal's tangent chart, of nearly symmetric points,
        agrees with the Karcher mean to third order in the spread)."""
        x = np.dot(Wm, sigmas)
        for sl in (slice(0, 3), self.PHI0):
            if np.abs(sigmas[:, sl] - x[sl]).max() < KARCHER_SPREAD:
                continue
            m = x[sl]
            for _ in range(3):
                d = so3_log(so3_exp(sigmas[:, sl]) @ exp1(-m))
                m = so3_log(exp1(Wm @ d) @ exp1(m))
            x[sl] = m
        return x

    @staticmethod
    def residual_z(a, b):
        return np.asarray(a, dtype=float) - np.asarray(b, dtype=float)


