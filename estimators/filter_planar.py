"""The filters' planar model (the paper's §V): nominal [ψ, b_x, b_z, (c_x, c_z,) ψ_0] with ψ_0 the clone of
the initial heading, additive (wrapped) error. Predict ψ⁺ = ψ + Δψ_k + Ω sin L·Δt − b_z·Δt; update with
Z_k = ∫ω_x and the zeroth-order (Ω_h cos ψ·Δt + b_x·Δt) or exact (Ω_h(cos ψ·C_k − sin ψ·S_k) + b_x·Δt)
prediction. The biases follow ``scenarios.bias_model`` (the turn-on biases c_x, c_z are states where a
Gauss–Markov part decays towards them).

Biases are carried in units of their prior σ (see ``filter_spatial``).
"""

from __future__ import annotations

import numpy as np

from northbench.scenarios.bias_model import BiasModel
from northbench.scenarios.earth import OMEGA_IE
from northbench.scenarios.geometry import wrap_angle
from northbench.scenarios.measurement import planar_earth_rate

from .filter_spatial import MIN_ANGLE_NOISE, MIN_GYRO_BIAS_SIGMA
from .preintegration import Bins, preintegrate


class PlanarNominal:
    __slots__ = ("x",)

    def __init__(self, x):
        self.x = x

    def copy(self) -> PlanarNominal:
        return PlanarNominal(self.x.copy())


class PlanarModel:
    """Nominal x = [ψ, b_x/σ_bx, b_z/σ_bz, (c_x/σ_bx, c_z/σ_bz,) ψ_0] (ψ, ψ_0 in rad, wrapped); additive
    error state, ψ errors wrapped."""

    def __init__(self, bins: Bins, latitude: float, sensor, compensation: str, psi0: float, sigma0: float, process_noise_scale: float = 1.0):
        s = sensor
        self.compensation = compensation
        self.Om_h = OMEGA_IE * np.cos(latitude)
        self.Om_v = OMEGA_IE * np.sin(latitude)
        N = np.asarray(s.gyro.noise_density, dtype=float)
        self.Nx, self.Nz = max(N[0], 1e-15), max(N[2], 1e-15)
        self.bias_model = bm = BiasModel.from_triad(s.gyro, axes=[0, 2])
        self.with_c = bm.has_turn_on_state
        self.n = 6 if self.with_c else 4
        self.n_core = self.n - 1  # without the clone
        self.i0 = self.n - 1  # the clone ψ_0
        sb = np.maximum(np.sqrt(bm.initial_variance()), MIN_GYRO_BIAS_SIGMA)
        self.sbx, self.sbz = sb[0], sb[1]
        self.psi0, self.sigma0 = psi0, sigma0
        self.q = float(process_noise_scale)
        self.I = np.eye(self.n)
        self.set_bins(bins, 0)

    @staticmethod
    def preintegrate(record, sensor, bin_s: float, latitude: float) -> Bins:
        """The planar bins this model runs on, from ``record`` (Δψ relative to north: Ω·sin L added)."""
        N = np.asarray(sensor.gyro.noise_density, dtype=float)
        return preintegrate(record, bin_s, gyro_noise_density=N, yaw_rate_offset=OMEGA_IE * np.sin(latitude), planar=True, rotation=False)

    def set_bins(self, b: Bins, k0: int):
        """Run on ``b``, whose node 0 is node ``k0`` of the record (see SpatialModel.set_bins)."""
        self.bins = b
        self.k0 = int(k0)
        self.K = self.k0 + b.K
        self.u = b.dpsi + self.Om_v * b.dt  # heading change with the Earth's vertical rate, before b_z
        self.Rm = self.Nx**2 * b.dt
        self.bias_phi, self.bias_pull, qb = self.bias_model.transition(b.dt)
        self.Qbias = qb / np.array([self.sbx, self.sbz]) ** 2

    def node_time(self, k: int) -> float:
        return float(self.bins.node_time[k - self.k0])

    def initial(self, psi0=None, sigma0=None):
        psi0 = self.psi0 if psi0 is None else psi0
        sigma0 = self.sigma0 if sigma0 is None else sigma0
        x = np.zeros(self.n)
        x[0] = x[self.i0] = psi0
        nom = PlanarNominal(x)
        s2 = sigma0**2
        P = np.zeros((self.n, self.n))
        P[0, 0] = P[0, self.i0] = P[self.i0, 0] = P[self.i0, self.i0] = s2
        bm = self.bias_model
        scale2 = np.array([self.sbx, self.sbz]) ** 2
        P[[1, 2], [1, 2]] = bm.initial_variance() / scale2
        if self.with_c:  # c and b = c + d share the turn-on variance (where d decays towards c; see filter_spatial)
            C = bm.turn_on_sigma**2 / scale2
            P[[3, 4], [3, 4]] = C
            P[[1, 2], [3, 4]] = P[[3, 4], [1, 2]] = C * (bm.gm_sigma > 0)
        return nom, P

    def _f(self, x, k):
        x = np.array(x, dtype=float, copy=True)
        i = k - self.k0
        x[..., 0] = wrap_angle(x[..., 0] + self.u[i] - x[..., 2] * self.sbz * self.bins.dt[i])
        if self.with_c:  # the biases decay towards the turn-on biases
            x[..., 1:3] = self.bias_phi[i] * x[..., 1:3] + self.bias_pull[i] * x[..., 3:5]
        return x

    def _h(self, x, k):
        b, i = self.bins, k - self.k0
        pred = planar_earth_rate(x[..., 0], b.C[i], b.S[i], b.dt[i], self.Om_h, self.compensation)[0]
        return (pred + x[..., 1] * self.sbx * b.dt[i])[..., None]

    def propagate(self, nom: PlanarNominal, k: int):
        nom.x = self._f(nom.x, k)
        dt = self.bins.dt[k - self.k0]
        i = k - self.k0
        F = self.I.copy()
        F[0, 2] = -dt * self.sbz
        if self.with_c:
            F[[1, 2], [1, 2]] = self.bias_phi[i]
            F[[1, 2], [3, 4]] = self.bias_pull[i]
        Q = np.zeros((self.n, self.n))
        Q[0, 0] = self.Nz**2 * dt + MIN_ANGLE_NOISE
        Q[[1, 2], [1, 2]] = self.Qbias[i]
        return F, Q * self.q

    def measurement(self, nom: PlanarNominal, k: int):
        b = self.bins
        x = nom.x
        i = k - self.k0
        dp = planar_earth_rate(x[0], b.C[i], b.S[i], b.dt[i], self.Om_h, self.compensation)[1]
        H = np.zeros((1, self.n))
        H[0, 0], H[0, 1] = dp, b.dt[k - self.k0] * self.sbx
        return np.array([b.Z[k - self.k0]]), self._h(x, k), H, np.array([[self.Rm[k - self.k0]]])

    def inject(self, nom: PlanarNominal, dx):
        nom.x = self.state_add(nom.x, dx)
        return nom

    def reset_jacobian(self, dx):
        return None  # additive error: the reset is the identity

    def report(self, nom: PlanarNominal, P: np.ndarray, k=None):
        x = nom.x
        v = np.diag(P)
        sd = lambda a: float(np.sqrt(a)) if a > 0 else float("inf")
        bias = np.array([x[1] * self.sbx, 0.0, x[2] * self.sbz])
        bs = np.array([sd(v[1]) * self.sbx, np.inf, sd(v[2]) * self.sbz])
        return float(wrap_angle(x[0])), sd(v[0]), float(wrap_angle(x[self.i0])), sd(v[self.i0]), bias, bs

    def quick_headings(self, nom: PlanarNominal, P: np.ndarray):
        sd = lambda a: float(np.sqrt(a)) if a > 0 else float("inf")
        c = self.i0
        return float(nom.x[c]), sd(P[c, c]), float(nom.x[0]), sd(P[0, 0])

    def initial_output(self, nom0: PlanarNominal, e0: np.ndarray, P0: np.ndarray):
        """(initial heading, σ) from the prior nominal at node 0 and a smoothed error (core states)."""
        v = P0[0, 0]
        return float(wrap_angle(nom0.x[0] + e0[0])), (float(np.sqrt(v)) if v > 0 else float("inf"))

    # batched sigma-point maps (errors around the nominal)
    def propagate_sigmas(self, nom_prev, nom_next, k, X):
        full = self.state_add(nom_prev.x[None, :], np.atleast_2d(X))
        return self.residual_x(self._f(full, k), nom_next.x[None, :])

    def measure_sigmas(self, nom, k, X):
        return self._h(self.state_add(nom.x[None, :], np.atleast_2d(X)), k)

    # angle-aware vector operations (batched or single)
    def residual_x(self, a, b):
        d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
        d[..., 0] = wrap_angle(d[..., 0])
        d[..., self.i0] = wrap_angle(d[..., self.i0])
        return d

    def state_add(self, x, dx):
        s = np.asarray(x, dtype=float) + np.asarray(dx, dtype=float)
        s[..., 0] = wrap_angle(s[..., 0])
        s[..., self.i0] = wrap_angle(s[..., self.i0])
        return s

    def x_mean(self, sigmas, Wm):
        x = np.dot(Wm, sigmas)
        for i in (0, self.i0):
            x[i] = np.arctan2(Wm @ np.sin(sigmas[:, i]), Wm @ np.cos(sigmas[:, i]))
        return x

    @staticmethod
    def residual_z(a, b):
        return wrap_angle(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))
