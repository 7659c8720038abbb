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
  (``AdditiveCoriolisFactor``) with analytic Jacobians.
"""

from __future__ import annotations

import gtsam
import numpy as np

from scenarios.earth import earth_rate_ned, level_from_specific_force
from scenarios.rotations import quat_from_euler_zyx, quat_to_matrix, skew
from scenarios.sensors import SensorModel

from .preintegration import Bins

COMPENSATIONS = ("exact", "zeroth")


def R(k: int) -> int:
    return gtsam.symbol("r", int(k))


B = gtsam.symbol("b", 0)
A = gtsam.symbol("a", 0)


def _across(f: np.ndarray) -> np.ndarray:
    """2×3 orthonormal basis of the plane perpendicular to f."""
    n = f / np.linalg.norm(f)
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, a)
    e1 /= np.linalg.norm(e1)
    return np.vstack([e1, np.cross(n, e1)])


def _jr(w):
    return gtsam.Rot3.ExpmapDerivative(np.asarray(w, dtype=float))


def _jr_inv(w):
    return gtsam.Rot3.LogmapDerivative(np.asarray(w, dtype=float))


def _additive_error(dR: gtsam.Rot3, J: np.ndarray, dt: float, b_hat: np.ndarray, omega_n: np.ndarray):
    """Error of the zeroth-order (additive) gyro factor, the paper's eq. 14 (``AdditiveCoriolisFactor``):

    e = Log( Exp(φ)⁻¹ · R_iᵀR_j ),  φ = Log(ΔR·Exp(J δb)) − Δt·R_iᵀ·ω_ie^n.
    """

    def error(this, values, H):
        ki, kj, kb = this.keys()
        Ri, Rj = values.atRot3(ki), values.atRot3(kj)
        db = values.atVector(kb) - b_hat
        dRb = dR.compose(gtsam.Rot3.Expmap(J @ db))
        theta = gtsam.Rot3.Logmap(dRb)
        Rim = Ri.matrix()
        a = Rim.T @ omega_n * dt
        phi = theta - a
        X = Ri.between(Rj)
        E = gtsam.Rot3.Expmap(phi).between(X)
        e = gtsam.Rot3.Logmap(E)
        if H is not None:
            Jri = _jr_inv(e)
            EtJ = E.matrix().T @ _jr(phi)
            H[0] = Jri @ (-X.matrix().T + EtJ @ skew(a))
            H[1] = Jri
            H[2] = -Jri @ EtJ @ _jr_inv(theta) @ J
        return e

    return error


def level_factor(key_r, key_a, key_b, f_meas, mean_rot, dfdb, b_hat, up_ref, sigma: float):
    """Levelling with accelerometer bias: P·(|f|·R_kᵀ·up + M̄·b_a − f(b_g)) = noise (m/s², 2 components).

    The bias is fixed in the body at each sample, so rotated to the bin start and averaged it is
    M̄·b_a with M̄ = mean ΔR(τ) over the bin (Mᵀ/Δt) — not b_a: on a platform turning at a varying rate
    that difference alone costs several times the bound. f(b_g) = f_meas + dfdb·(b_g − b̂): the mean
    specific force rotated to the bin start depends on the gyro bias through the partial rotations.
    """
    P = _across(f_meas)
    g = float(np.linalg.norm(f_meas))
    u = np.asarray(up_ref, dtype=float)
    PM = P @ mean_rot
    PG = P @ dfdb

    def error(this, values, H):
        p = values.atRot3(key_r).matrix().T @ u
        ba = values.atVector(key_a)
        db = values.atVector(key_b) - b_hat
        if H is not None:
            H[0] = g * (P @ skew(p))
            H[1] = PM
            H[2] = -PG
        return P @ (g * p - f_meas) + PM @ ba - PG @ db

    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(2, sigma), [key_r, key_a, key_b], error)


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
            up_ref = -np.array([_exp(self.omega * (tm - self.t0))[:, 2] for tm in bins.t_mid])
        else:
            up_ref = -np.array([_exp(self.omega * (tm - t0))[:, 2] for tm, t0 in zip(bins.t_mid, bins.node_time[:-1])])
        self.accel_bias_sigma = np.maximum(np.asarray(sensor.accel.bias_sigma, dtype=float), 1e-9)
        f = bins.up * bins.specific_force[:, None]
        self._level = [
            level_factor(R(k), A, B, f[k], bins.M[k].T / bins.dt[k], bins.dfdb[k], bins.bias_hat, up_ref[k], float(bins.up_sigma[k] * bins.specific_force[k]))
            for k in range(bins.K)
        ]

    # --- factors ---------------------------------------------------------------------------------
    def bias_prior(self):
        return gtsam.PriorFactorVector(B, self.bins.bias_hat * 0.0, gtsam.noiseModel.Diagonal.Sigmas(self.bias_sigma))

    def accel_bias_prior(self):
        return gtsam.PriorFactorVector(A, np.zeros(3), gtsam.noiseModel.Diagonal.Sigmas(self.accel_bias_sigma))

    def gyro(self, k: int):
        if self.compensation == "zeroth":
            b = self.bins
            return gtsam.CustomFactor(
                gtsam.noiseModel.Gaussian.Covariance(b.cov[k]),
                [R(k), R(k + 1), B],
                _additive_error(gtsam.Rot3(b.dR[k]), b.J[k], float(b.dt[k]), b.bias_hat, self.omega),
            )
        return gtsam.AHRSFactor(R(k), R(k + 1), B, self._pims[k])

    def level(self, k: int):
        return self._level[k]

    def graph(self, k_end: int) -> gtsam.NonlinearFactorGraph:
        """All factors using nodes 0..k_end."""
        g = gtsam.NonlinearFactorGraph()
        g.add(self.bias_prior())
        g.add(self.accel_bias_prior())
        for k in range(k_end):
            g.add(self.gyro(k))
            g.add(self.level(k))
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
        return _exp(-self.omega * b.dt[k]) @ Rk @ dR

    def initial_values(self, C0: np.ndarray, bias: np.ndarray, k_end: int, values: gtsam.Values | None = None, k_start: int = 0, Rstart=None):
        """Values for nodes k_start..k_end propagated from C0 (C_nb at node 0) or from Rstart at k_start."""
        v = values if values is not None else gtsam.Values()
        Rk = self.from_nav(0, C0).matrix() if Rstart is None else np.asarray(Rstart)
        for k in range(k_start, k_end + 1):
            if not v.exists(R(k)):
                v.insert(R(k), gtsam.Rot3(Rk))
            if k < k_end:
                Rk = self.step(k, Rk, bias)
        if not v.exists(B):
            v.insert(B, np.asarray(bias, dtype=float))
        if not v.exists(A):
            v.insert(A, np.zeros(3))
        return v

    def level_attitude(self, heading: float, k: int = 0) -> np.ndarray:
        """C_nb at node k from the levelling of bin k and a given heading."""
        roll, pitch = level_from_specific_force(self.bins.up[min(k, self.bins.K - 1)])
        return quat_to_matrix(quat_from_euler_zyx(roll, pitch, heading))
