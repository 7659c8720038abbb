"""Factors of the spatial measurement model for gtsam (shared by ``lm`` and ``isam2``).

Variables: one Rot3 per bin node (key r_k), a constant gyro bias triad (key b_0, Vector3, rad/s) and a
constant accelerometer bias triad (key a_0, Vector3, m/s²). Factors: the turn-on priors of both
biases; per bin an AHRSFactor (gyro preintegral with its bias Jacobian and covariance); per bin a
levelling factor: the mean specific force in the bin-start body frame against g·R_kᵀ·"up" + b_a, in
the two directions across gravity. Nothing carries absolute heading.

The accelerometer bias must be a variable: a body-fixed bias tilts the measured vertical, while the
gyros, as the body turns about the true vertical, say where that vertical really is. Without b_a the
two disagree and the compromise costs heading (measured: 0.3 mg on a random-yaw record, heading RMS
5× the bound). The levelling factor is a gtsam CustomFactor (stock AttitudeFactor has no bias).

Two Earth-rate compensations:

- ``exact``: attitudes relative to the navigation frame frozen at t0 (an inertial frame over the
  record). The gyro then measures the rotation directly, so the AHRSFactor needs no Earth-rate term
  (omegaCoriolis = 0) and loses nothing however long the bin; the Earth rate moves into the levelling
  reference, "up" at time t being Exp(ω_ie^n·t)·(−ẑ) (PSINS's aligni0 idea). C_nb(t) = Exp(−ω_ie^n t)·R(t).
- ``zeroth``: attitudes C_nb in the local navigation frame; the Earth rate is subtracted from the
  preintegral's rotation vector, Exp(Log ΔR(b) − Δt·R_iᵀ·ω_ie^n) — the paper's eq. 14 and gtsam ≤ 4.2's
  AHRSFactor — whose error grows with bin length and rotation during the bin (the paper's
  "integration limit": for a bin turning θ about the vertical the Earth-rate vector is off by ≈ θ/2).
  Measured here: gtsam 4.3's AHRSFactor applies omegaCoriolis multiplicatively, Exp(−Δt·R_iᵀω)·ΔR,
  which is exact for a stationary navigation frame, so the zeroth-order form is a CustomFactor
  (``ZerothGyro``) with analytic Jacobians.
"""

from __future__ import annotations

import gtsam
import numpy as np
from scipy.spatial.transform import Rotation

from northbench.scenarios.earth import earth_rate_ned, level_from_specific_force
from northbench.scenarios.rotations import across, quat_from_euler_zyx, quat_to_matrix, skew
from northbench.scenarios.sensors import SensorModel

from .preintegration import Bins

COMPENSATIONS = ("exact", "zeroth")


def R(k: int) -> int:
    return gtsam.symbol("r", int(k))


B = gtsam.symbol("b", 0)
A = gtsam.symbol("a", 0)


def _so3_series(w: np.ndarray):
    """|w|², |w| (1 where small), the small-angle mask and [w]×, [w]×² for (n, 3)."""
    t2 = np.einsum("ki,ki->k", w, w)
    t = np.sqrt(t2)
    small = t < 1e-4
    ts = np.where(small, 1.0, t)
    W = skew(w)
    return t2, ts, small, W, W @ W


def _jr(w: np.ndarray) -> np.ndarray:
    """Right Jacobian Jr(w) (gtsam's ExpmapDerivative) for (n, 3)."""
    t2, ts, small, W, W2 = _so3_series(w)
    a = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(ts)) / ts**2)
    b = np.where(small, 1.0 / 6.0 - t2 / 120.0, (ts - np.sin(ts)) / ts**3)
    return np.eye(3) - a[:, None, None] * W + b[:, None, None] * W2


def _jr_inv(w: np.ndarray) -> np.ndarray:
    """Inverse right Jacobian Jr⁻¹(w) (gtsam's LogmapDerivative) for (n, 3)."""
    t2, ts, small, W, W2 = _so3_series(w)
    c = np.where(small, 1.0 / 12.0 + t2 / 720.0, 1.0 / ts**2 - (1.0 + np.cos(ts)) / (2.0 * ts * np.sin(ts)))
    return np.eye(3) + 0.5 * W + c[:, None, None] * W2


def _exp_m(w: np.ndarray) -> np.ndarray:
    """Exp of rotation vectors (n, 3) → (n, 3, 3), Rodrigues with series near zero."""
    t2 = np.einsum("ki,ki->k", w, w)
    t = np.sqrt(t2)
    small = t < 1e-4
    ts = np.where(small, 1.0, t)
    a = np.where(small, 1.0 - t2 / 6.0, np.sin(ts) / ts)
    b = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(ts)) / ts**2)
    W = skew(w)
    return np.eye(3) + a[:, None, None] * W + b[:, None, None] * (W @ W)


def _log_m(M: np.ndarray) -> np.ndarray:
    """Log of rotation matrices (n, 3, 3) → (n, 3): θ = atan2(|v|, (tr − 1)/2) from the skew part v,
    accurate at small angles; scipy for the rare angle near π."""
    v = 0.5 * np.stack([M[:, 2, 1] - M[:, 1, 2], M[:, 0, 2] - M[:, 2, 0], M[:, 1, 0] - M[:, 0, 1]], axis=1)
    s = np.linalg.norm(v, axis=1)
    c = 0.5 * (M[:, 0, 0] + M[:, 1, 1] + M[:, 2, 2] - 1.0)
    th = np.arctan2(s, c)
    small = s < 1e-8
    k = np.where(small, 1.0 + th**2 / 6.0, th / np.where(small, 1.0, s))
    out = v * k[:, None]
    far = th > 3.0
    if np.any(far):
        out[far] = Rotation.from_matrix(M[far]).as_rotvec()
    return out


class ZerothGyro:
    """The zeroth-order (additive) gyro factor, the paper's eq. 14, per bin k:

    e_k = Log( Exp(φ_k)⁻¹ · R_kᵀR_{k+1} ),  φ_k = Log(ΔR_k·Exp(J_k δb)) − Δt_k·R_kᵀ·ω_ie^n,

    with covariance ``bins.cov``. ``factor(k0, k1)`` is one gtsam CustomFactor for bins k0..k1−1 (keys
    r_k0..r_k1, b_0) with analytic Jacobians, all its bins computed at once (see ``Levelling``).
    """

    def __init__(self, bins: Bins, omega_n: np.ndarray):
        self.bins = bins
        self.omega = np.asarray(omega_n, dtype=float)

    def factor(self, k0: int, k1: int) -> gtsam.CustomFactor:
        b = self.bins
        n = k1 - k0
        keys = [R(k) for k in range(k0, k1 + 1)]
        dR, J, dt, b_hat, omega = b.dR[k0:k1], b.J[k0:k1], b.dt[k0:k1], b.bias_hat, self.omega
        cov = np.zeros((3 * n, 3 * n))
        for i in range(n):
            cov[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] = b.cov[k0 + i]

        # θ(b) = Log(ΔR·Exp(J δb)) and Jr⁻¹(θ) depend on the bias alone: an optimiser evaluates the error
        # and then linearises at the same values, so the last bias's are kept
        last = {}

        def theta_of(bias):
            key = bias.tobytes()
            if last.get("key") != key:
                theta = _log_m(dR @ _exp_m(J @ (bias - b_hat)))
                last.clear()
                last.update(key=key, theta=theta)
            return last

        rows = np.arange(n)

        def error(this, values, H):
            Rs = np.array([values.atRot3(key).matrix() for key in keys])
            Ri, Rj = Rs[:-1], Rs[1:]
            th = theta_of(values.atVector(B))
            theta = th["theta"]
            a = np.einsum("kji,j->ki", Ri, omega) * dt[:, None]
            phi = theta - a
            X = np.swapaxes(Ri, 1, 2) @ Rj
            E = np.swapaxes(_exp_m(phi), 1, 2) @ X
            e = _log_m(E)
            if H is not None:
                if "Jri_theta" not in th:
                    th["Jri_theta"] = _jr_inv(theta)
                Jr_phi = _jr(phi)
                Jri_e = _jr_inv(e)
                EtJ = np.swapaxes(E, 1, 2) @ Jr_phi
                Hi = Jri_e @ (-np.swapaxes(X, 1, 2) + EtJ @ skew(a))
                Hb = -Jri_e @ EtJ @ th["Jri_theta"] @ J
                # block m of the error rows 3i..3i+2: Hi[i] at m = i, Jri_e[i] at m = i + 1
                Hall = np.zeros((n + 1, n, 3, 3))
                Hall[rows, rows] = Hi
                Hall[rows + 1, rows] = Jri_e
                Hall = Hall.reshape(n + 1, 3 * n, 3)
                for m in range(n + 1):
                    H[m] = Hall[m]
                H[n + 1] = Hb.reshape(3 * n, 3)
            return e.reshape(-1)

        return gtsam.CustomFactor(gtsam.noiseModel.Gaussian.Covariance(cov), keys + [B], error)


LEVEL_BLOCK = 10  # bins per levelling factor: one Python call linearises this many bins


class Levelling:
    """Levelling with accelerometer bias, per bin k: P_k·(|f_k|·R_kᵀ·up_k + M̄_k·b_a − f_k(b_g)) = noise
    (m/s², 2 components across f_k, 1σ = up_sigma·|f|).

    The bias is fixed in the body at each sample, so rotated to the bin start and averaged it is
    M̄·b_a with M̄ = mean ΔR(τ) over the bin (Mᵀ/Δt) — not b_a: on a platform turning at a varying rate
    that difference alone costs several times the bound. f(b_g) = f_meas + dfdb·(b_g − b̂): the mean
    specific force rotated to the bin start depends on the gyro bias through the partial rotations.

    ``factor(k0, k1)`` is one gtsam CustomFactor for bins k0..k1−1 (keys r_k0..r_k1−1, a_0, b_0), its
    error and Jacobians computed for all its bins at once: a CustomFactor costs ~0.1 ms per call in
    the Python boundary alone, so one per bin would dominate every linearisation.
    """

    def __init__(self, bins: Bins, up_ref: np.ndarray):
        f = bins.up * bins.specific_force[:, None]
        self.P = across(f)  # (K, 2, 3)
        self.g = bins.specific_force
        self.u = np.asarray(up_ref, dtype=float)
        self.Pf = np.einsum("kij,kj->ki", self.P, f)
        self.PM = self.P @ np.swapaxes(bins.M, 1, 2) / bins.dt[:, None, None]
        self.PG = self.P @ bins.dfdb
        self.sigma = bins.up_sigma * bins.specific_force
        self.b_hat = bins.bias_hat

    def factor(self, k0: int, k1: int) -> gtsam.CustomFactor:
        n = k1 - k0
        keys = [R(k) for k in range(k0, k1)]
        P, g, u, Pf = self.P[k0:k1], self.g[k0:k1], self.u[k0:k1], self.Pf[k0:k1]
        PM, PG = self.PM[k0:k1], self.PG[k0:k1]
        PMs, PGs = PM.reshape(2 * n, 3), -PG.reshape(2 * n, 3)
        b_hat = self.b_hat
        rows = np.arange(n)

        def error(this, values, H):
            Rs = np.array([values.atRot3(key).matrix() for key in keys])
            p = np.einsum("kji,kj->ki", Rs, u)  # R_kᵀ·up_k
            ba = values.atVector(A)
            db = values.atVector(B) - b_hat
            e = g[:, None] * np.einsum("kij,kj->ki", P, p) - Pf + PM @ ba - PG @ db
            if H is not None:
                Hall = np.zeros((n, n, 2, 3))
                Hall[rows, rows] = g[:, None, None] * (P @ skew(p))  # bin i's rows 2i, 2i+1 of key i
                Hall = Hall.reshape(n, 2 * n, 3)
                for i in range(n):
                    H[i] = Hall[i]
                H[n] = PMs
                H[n + 1] = PGs
            return e.reshape(-1)

        model = gtsam.noiseModel.Diagonal.Sigmas(np.repeat(self.sigma[k0:k1], 2))
        return gtsam.CustomFactor(model, keys + [A, B], error)


def _exp(w: np.ndarray) -> np.ndarray:
    return gtsam.Rot3.Expmap(np.asarray(w, dtype=float)).matrix()


class SpatialFactors:
    """Builds the factors of the spatial model over preintegrated ``bins``."""

    def __init__(self, bins: Bins, latitude: float, sensor: SensorModel, compensation: str = "exact"):
        if compensation not in COMPENSATIONS:
            raise ValueError(f"compensation must be one of {COMPENSATIONS}, got {compensation!r}")
        self.bins = bins
        self.compensation = compensation
        self.omega = earth_rate_ned(latitude)
        self.t0 = float(bins.node_time[0])
        p = gtsam.PreintegratedRotationParams()
        p.setGyroscopeCovariance(np.diag(np.asarray(sensor.gyro.noise_density, dtype=float) ** 2))
        p.setOmegaCoriolis(np.zeros(3))  # exact: inertial frame; zeroth: the additive term in its own factor
        self.params = p
        sb = np.maximum(np.asarray(sensor.gyro.bias_sigma, dtype=float), 1e-12)
        self.bias_sigma = sb
        self._pims = [
            gtsam.PreintegratedAhrsMeasurements(p, bins.bias_hat, float(bins.dt[k]), gtsam.Rot3(bins.dR[k]), bins.J[k], bins.cov[k])
            for k in range(bins.K)
        ]
        # "up" averaged over bin k in node-k body axes: exact, the inertial-frame up at mid-bin; in the
        # navigation frame, up turned by the Earth over half a bin, Exp(ω_ie^n Δt/2)·(−ẑ)
        if compensation == "exact":
            up_ref = -Rotation.from_rotvec(np.outer(bins.t_mid - self.t0, self.omega)).as_matrix()[:, :, 2]
        else:
            up_ref = -Rotation.from_rotvec(np.outer(bins.t_mid - bins.node_time[:-1], self.omega)).as_matrix()[:, :, 2]
        self.accel_bias_sigma = np.maximum(np.asarray(sensor.accel.bias_sigma, dtype=float), 1e-9)
        self.levelling = Levelling(bins, up_ref)
        self.zeroth = ZerothGyro(bins, self.omega)

    # --- factors ---------------------------------------------------------------------------------
    def bias_prior(self):
        return gtsam.PriorFactorVector(B, self.bins.bias_hat * 0.0, gtsam.noiseModel.Diagonal.Sigmas(self.bias_sigma))

    def accel_bias_prior(self):
        return gtsam.PriorFactorVector(A, np.zeros(3), gtsam.noiseModel.Diagonal.Sigmas(self.accel_bias_sigma))

    def gyro(self, k0: int, k1: int | None = None):
        """The gyro factors of bins k0..k1−1 (of bin k0 alone by default): a list of stock AHRSFactors
        (exact), or one blocked zeroth-order factor."""
        k1 = k0 + 1 if k1 is None else k1
        if self.compensation == "zeroth":
            return [self.zeroth.factor(k0, k1)]
        return [gtsam.AHRSFactor(R(k), R(k + 1), B, self._pims[k]) for k in range(k0, k1)]

    def level(self, k0: int, k1: int | None = None):
        """The levelling factor of bins k0..k1−1 (of bin k0 alone by default)."""
        return self.levelling.factor(k0, k0 + 1 if k1 is None else k1)

    def graph(self, k_end: int) -> gtsam.NonlinearFactorGraph:
        """All factors using nodes 0..k_end."""
        g = gtsam.NonlinearFactorGraph()
        g.add(self.bias_prior())
        g.add(self.accel_bias_prior())
        for k0 in range(0, k_end, LEVEL_BLOCK):
            k1 = min(k0 + LEVEL_BLOCK, k_end)
            for f in self.gyro(k0, k1):
                g.add(f)
            g.add(self.level(k0, k1))
        return g

    # --- frames and values -----------------------------------------------------------------------
    def frame_to_nav(self, k: int) -> np.ndarray:
        """Matrix taking a graph attitude at node k to C_nb."""
        if self.compensation == "exact":
            return _exp(self.omega * (self.bins.node_time[k] - self.t0)).T
        return np.eye(3)

    def nav_attitude(self, k: int, rot: gtsam.Rot3) -> np.ndarray:
        return self.frame_to_nav(k) @ rot.matrix()

    def from_nav(self, k: int, C_nb: np.ndarray) -> gtsam.Rot3:
        return gtsam.Rot3(self.frame_to_nav(k).T @ C_nb)

    def step(self, k: int, Rk: np.ndarray, bias: np.ndarray) -> np.ndarray:
        """Graph attitude at node k+1 from node k by the bias-corrected preintegral."""
        b = self.bins
        dR = b.dR[k] @ _exp(b.J[k] @ (np.asarray(bias) - b.bias_hat))
        if self.compensation == "exact":
            return Rk @ dR
        # where the zeroth-order factor is zero: R_{k+1} = R_k·Exp(Log ΔR − Δt·R_kᵀ·ω_ie^n)
        return Rk @ _exp(_log_m(dR[None])[0] - b.dt[k] * (np.asarray(Rk).T @ self.omega))

    def initial_values(self, C0: np.ndarray, bias: np.ndarray, k_end: int, accel_bias=None) -> gtsam.Values:
        """Values for nodes 0..k_end propagated from C0 (C_nb at node 0) with gyro bias ``bias`` (rad/s);
        accelerometer bias ``accel_bias`` (m/s², zero if not given)."""
        v = gtsam.Values()
        Rk = self.from_nav(0, C0).matrix()
        for k in range(k_end + 1):
            v.insert(R(k), gtsam.Rot3(Rk))
            if k < k_end:
                Rk = self.step(k, Rk, bias)
        v.insert(B, np.asarray(bias, dtype=float))
        v.insert(A, np.zeros(3) if accel_bias is None else np.asarray(accel_bias, dtype=float))
        return v

    def level_attitude(self, heading: float, k: int = 0) -> np.ndarray:
        """C_nb at node k from the levelling of bin k and a given heading."""
        roll, pitch = level_from_specific_force(self.bins.up[min(k, self.bins.K - 1)])
        return quat_to_matrix(quat_from_euler_zyx(roll, pitch, heading))
