"""Factors of the spatial measurement model for gtsam (shared by ``lm`` and ``isam2``).

Variables: one Rot3 per bin node (key r_k); the gyro bias triad (Vector3, rad/s) as the sensor model's
bias model has it (``scenarios.bias_model``): constant (key b_0), or one per node (keys b_k) joined by
the bias transition, with the turn-on bias as a state of its own (key c_0) where a Gauss–Markov part
decays towards it; a constant accelerometer bias triad (key a_0, Vector3, m/s²). Factors: the priors
of both biases; per bin an AHRSFactor (gyro preintegral with its bias Jacobian and covariance, at the
bias of the bin's start node); per bin a levelling factor (``scenarios.measurement.Levelling``): the
mean specific force in the bin-start body frame against g·R_kᵀ·"up" + b_a, in the two directions
across gravity; per bin, when the bias varies, its transition as a linear factor. Nothing carries
absolute heading.

The accelerometer bias must be a variable: a body-fixed bias tilts the measured vertical, while the
gyros, as the body turns about the true vertical, say where that vertical really is. Without b_a the
two disagree and the compromise costs heading (several times the bound at a tactical accelerometer's
bias). The levelling factor is a gtsam CustomFactor (stock AttitudeFactor has no bias).

Two Earth-rate compensations:

- ``exact``: attitudes relative to the navigation frame frozen at t0 (an inertial frame over the
  record). The gyro then measures the rotation directly, so the AHRSFactor needs no Earth-rate term
  (omegaCoriolis = 0) and loses nothing however long the bin; the Earth rate moves into the levelling
  reference, "up" at time t being Exp(ω_ie^n·t)·(−ẑ) (PSINS's aligni0 idea). C_nb(t) = Exp(−ω_ie^n t)·R(t).
- ``zeroth``: attitudes C_nb in the local navigation frame; the Earth rate is subtracted from the
  preintegral's rotation vector, Exp(Log ΔR(b) − Δt·R_iᵀ·ω_ie^n) — the paper's eq. 14 and gtsam ≤ 4.2's
  AHRSFactor — whose error grows with bin length and rotation during the bin (the paper's
  "integration limit": for a bin turning θ about the vertical the Earth-rate vector is off by ≈ θ/2).
  gtsam 4.3's AHRSFactor applies omegaCoriolis multiplicatively, Exp(−Δt·R_iᵀω)·ΔR,
  which is exact for a stationary navigation frame, so the zeroth-order form is a CustomFactor
  (``ZerothGyro``) with analytic Jacobians.
"""

from __future__ import annotations

import gtsam
import numpy as np

from northbench.scenarios.bias_model import BiasModel
from northbench.scenarios.earth import earth_rate_ned, level_from_specific_force
from northbench.scenarios.geometry import exp1, quat_from_euler_zyx, quat_to_matrix, right_jacobian, right_jacobian_inv, skew, so3_exp, so3_log
from northbench.scenarios.measurement import Levelling as LevellingModel
from northbench.scenarios.measurement import bin_up_reference, check_compensation, earth_turn, zeroth_order_earth_rotation
from northbench.scenarios.sensors import SensorModel

from .chain import prefix_products, zeroth_chains
from .preintegration import Bins

MIN_BIAS_SIGMA = 1e-12  # rad/s: a "known" gyro bias (σ 0) is taken as this
MIN_ACCEL_BIAS_SIGMA = 1e-9  # m/s²
MIN_STEP_SIGMA = 1e-15  # rad/s: floor of a varying axis's bias-step 1σ (a step of 0 s)
FREE_SIGMA = 1.0  # rad/s: the prior of a turn-on state that no decay reaches (it enters no other factor)


def R(k: int) -> int:
    return gtsam.symbol("r", int(k))


_ROT_KEYS: list[int] = []


def rot_keys(k0: int, k1: int) -> list[int]:
    """[R(k0), …, R(k1 − 1)], from one list of keys made once (a gtsam.symbol call costs ~1 µs)."""
    if len(_ROT_KEYS) < k1:
        _ROT_KEYS.extend(R(k) for k in range(len(_ROT_KEYS), k1))
    return _ROT_KEYS[k0:k1]


def Bk(k: int) -> int:
    """Key of the gyro bias at node k (a constant bias is b_0)."""
    return gtsam.symbol("b", int(k))


B = Bk(0)
A = gtsam.symbol("a", 0)
C = gtsam.symbol("c", 0)


def _bias_block(H, n: int, rows: int, blocks: np.ndarray, per_bin: bool, at: int):
    """Write the bias Jacobians of n bins (blocks (n, rows, 3)) into H from index ``at``: one key per bin
    (``per_bin``, bin i's rows only) or one shared key (all rows)."""
    if not per_bin:
        H[at] = blocks.reshape(rows * n, 3)
        return
    for i in range(n):
        Hb = np.zeros((rows * n, 3))
        Hb[rows * i : rows * i + rows] = blocks[i]
        H[at + i] = Hb


class ZerothGyro:
    """The zeroth-order (additive) gyro factor, the paper's eq. 14, per bin k:

    e_k = Log( Exp(φ_k)⁻¹ · R_kᵀR_{k+1} ),  φ_k = Log(ΔR_k·Exp(J_k δb_k)) − Δt_k·R_kᵀ·ω_ie^n,

    with covariance ``bins.cov``. ``factor(k0, k1, bias_keys)`` is one gtsam CustomFactor for bins
    k0..k1−1 (keys r_k0..r_k1 and the bias keys: one shared, or one per bin) with analytic Jacobians,
    all its bins computed at once (see ``Levelling``); at Values a ``Pass`` is armed for, every
    block's terms come from one evaluation of all bins.
    """

    batch = None  # the Pass whose Values the factors may take their terms from (``SpatialFactors.arm``)

    def __init__(self, bins: Bins, omega_n: np.ndarray):
        self.bins = bins
        self.omega = np.asarray(omega_n, dtype=float)

    def terms(self, ks: slice, Rs: np.ndarray, bias: np.ndarray, jacobian: bool, theta_cache=None):
        """Errors (n, 3) of bins ks from node attitudes Rs (n+1, 3, 3) and gyro biases (n, 3), and if
        asked the Jacobian blocks (on R_k, on R_{k+1}, on the bias), each (n, 3, 3). ``theta_cache``:
        a dict that keeps θ(b) and Jr⁻¹(θ) of the last biases (an optimiser evaluates the error and then
        linearises at the same values)."""
        b = self.bins
        dR, J, dt = b.dR[ks], b.J[ks], b.dt[ks]
        th = {} if theta_cache is None else theta_cache
        key = bias.tobytes()
        if th.get("key") != key:
            th.clear()
            th.update(key=key, theta=so3_log(dR @ so3_exp(np.einsum("kij,kj->ki", J, bias - b.bias_hat))))
        theta = th["theta"]
        Ri, Rj = Rs[:-1], Rs[1:]
        a = zeroth_order_earth_rotation(Ri, dt, self.omega)
        phi = theta - a
        X = np.swapaxes(Ri, 1, 2) @ Rj
        E = np.swapaxes(so3_exp(phi), 1, 2) @ X
        e = so3_log(E)
        if not jacobian:
            return e, None
        if "Jri_theta" not in th:
            th["Jri_theta"] = right_jacobian_inv(theta)
        Jri_e = right_jacobian_inv(e)
        EtJ = np.swapaxes(E, 1, 2) @ right_jacobian(phi)
        Hi = Jri_e @ (-np.swapaxes(X, 1, 2) + EtJ @ skew(a))
        Hb = -Jri_e @ EtJ @ th["Jri_theta"] @ J
        return e, (Hi, Jri_e, Hb)

    def factor(self, k0: int, k1: int, bias_keys) -> gtsam.CustomFactor:
        b = self.bins
        n = k1 - k0
        keys = rot_keys(k0, k1 + 1)
        per_bin = len(bias_keys) > 1
        ks = slice(k0, k1)
        cov = np.zeros((3 * n, 3 * n))
        for i in range(n):
            cov[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] = b.cov[k0 + i]
        last = {}
        rows = np.arange(n)

        def error(this, values, H):
            batch = self.batch
            if batch is not None and batch.covers(values, k1):
                e, J = batch.zeroth(H is not None)
                e, J = e[ks], None if J is None else tuple(j[ks] for j in J)
            else:
                Rs = np.array([values.atRot3(key).matrix() for key in keys])
                bias = np.broadcast_to(np.array([values.atVector(key) for key in bias_keys]), (n, 3))
                e, J = self.terms(ks, Rs, np.ascontiguousarray(bias), H is not None, last)
            if H is not None:
                Hi, Hj, Hb = J
                # block m of the error rows 3i..3i+2: Hi[i] at m = i, Hj[i] at m = i + 1
                Hall = np.zeros((n + 1, n, 3, 3))
                Hall[rows, rows] = Hi
                Hall[rows + 1, rows] = Hj
                Hall = Hall.reshape(n + 1, 3 * n, 3)
                for m in range(n + 1):
                    H[m] = Hall[m]
                _bias_block(H, n, 3, Hb, per_bin, n + 1)
            return e.reshape(-1)

        return gtsam.CustomFactor(gtsam.noiseModel.Gaussian.Covariance(cov), keys + list(bias_keys), error)


LEVEL_BLOCK = 10  # bins per levelling factor: one Python call linearises this many bins


class Levelling:
    """The levelling factors of ``scenarios.measurement.Levelling``: per bin k,
    P_k·(g_k·R_kᵀ·up_k + M̄_k·b_a − dfdb_k·(b_g,k − b̂)) − P_k·f_k = noise (m/s², 2 components across f_k).

    ``factor(k0, k1, bias_keys)`` is one gtsam CustomFactor for bins k0..k1−1 (keys r_k0..r_k1−1, a_0 and
    the gyro bias keys: one shared, or one per bin), its error and Jacobians computed for all its bins
    at once: a CustomFactor costs ~0.1 ms per call in the Python boundary alone, so one per bin would
    dominate every linearisation. At Values a ``Pass`` is armed for, every block's terms come from one
    evaluation of all bins.
    """

    batch = None  # the Pass whose Values the factors may take their terms from (``SpatialFactors.arm``)

    def __init__(self, bins: Bins, up_ref: np.ndarray):
        self.model = LevellingModel.from_bins(bins, up_ref)

    def terms(self, ks: slice, Rs: np.ndarray, accel_bias: np.ndarray, gyro_bias: np.ndarray, jacobian: bool):
        """Errors (n, 2) of bins ks from their start attitudes Rs (n, 3, 3), the accelerometer bias (3,)
        and the gyro bias (3,) or one per bin (n, 3); if asked, the attitude Jacobians (n, 2, 3)."""
        m = self.model
        p = np.einsum("kji,kj->ki", Rs, m.u[ks])  # R_kᵀ·up_k
        e = m.predict(p, accel_bias, gyro_bias, ks) - m.z[ks]
        return e, (m.attitude_jacobian(p, ks) if jacobian else None)

    def factor(self, k0: int, k1: int, bias_keys) -> gtsam.CustomFactor:
        n = k1 - k0
        m = self.model
        keys = rot_keys(k0, k1)
        per_bin = len(bias_keys) > 1
        ks = slice(k0, k1)
        PMs, PGneg = m.PM[ks].reshape(2 * n, 3), -m.PG[ks]
        rows = np.arange(n)

        def error(this, values, H):
            batch = self.batch
            if batch is not None and batch.covers(values, k1):
                e, Ha = batch.levelling(H is not None)
                e, Ha = e[ks], None if Ha is None else Ha[ks]
            else:
                Rs = np.array([values.atRot3(key).matrix() for key in keys])
                bg = np.array([values.atVector(key) for key in bias_keys])
                e, Ha = self.terms(ks, Rs, values.atVector(A), bg if per_bin else bg[0], H is not None)
            if H is not None:
                Hall = np.zeros((n, n, 2, 3))
                Hall[rows, rows] = Ha  # bin i's rows 2i, 2i+1 of key i
                Hall = Hall.reshape(n, 2 * n, 3)
                for i in range(n):
                    H[i] = Hall[i]
                H[n] = PMs
                _bias_block(H, n, 2, PGneg, per_bin, n + 1)
            return e.reshape(-1)

        model = gtsam.noiseModel.Diagonal.Sigmas(np.repeat(np.asarray(m.sigma[ks]), 2))
        return gtsam.CustomFactor(model, keys + [A] + list(bias_keys), error)


class Pass:
    """The Python factors' terms at one Values for all bins 0..k_end−1, each computed once.

    ``SpatialFactors.arm(values, k_end)`` makes one for a Values an optimiser is about to evaluate; each
    block factor called with that very object (not a copy: ``values is``) slices its bins' terms from
    here instead of computing them itself. The Values must not change while it is armed.
    """

    def __init__(self, F: SpatialFactors, values: gtsam.Values, k_end: int):
        self.F, self.values, self.k_end = F, values, int(k_end)
        self._Rs = self._bias = None
        self._lev = self._zero = None
        self._theta = {}

    def covers(self, values, k1: int) -> bool:
        return values is self.values and k1 <= self.k_end

    def _read(self):
        if self._Rs is None:
            v, F = self.values, self.F
            at = v.atRot3
            self._Rs = np.array([at(key).matrix() for key in rot_keys(0, self.k_end + 1)])
            bg = np.array([v.atVector(key) for key in F.bias_keys(0, self.k_end)])
            self._bias = np.ascontiguousarray(np.broadcast_to(bg, (self.k_end, 3)))
        return self._Rs, self._bias

    def levelling(self, jacobian: bool):
        if self._lev is None or (jacobian and self._lev[1] is None):
            Rs, bias = self._read()
            per_bin = self.F.varying
            self._lev = self.F.levelling.terms(slice(0, self.k_end), Rs[:-1], self.values.atVector(A), bias if per_bin else bias[0], jacobian)
        return self._lev

    def zeroth(self, jacobian: bool):
        if self._zero is None or (jacobian and self._zero[1] is None):
            Rs, bias = self._read()
            self._zero = self.F.zeroth.terms(slice(0, self.k_end), Rs, bias, jacobian, self._theta)
        return self._zero


class SpatialFactors:
    """Builds the factors of the spatial model over preintegrated ``bins``."""

    def __init__(self, bins: Bins, latitude: float, sensor: SensorModel, compensation: str = "exact"):
        self.bins = bins
        self.compensation = check_compensation(compensation)
        self.omega = earth_rate_ned(latitude)
        self.t0 = float(bins.node_time[0])
        p = gtsam.PreintegratedRotationParams()
        p.setGyroscopeCovariance(np.diag(np.asarray(sensor.gyro.noise_density, dtype=float) ** 2))
        p.setOmegaCoriolis(np.zeros(3))  # exact: inertial frame; zeroth: the additive term in its own factor
        self.params = p
        self.bias_model = bm = BiasModel.from_triad(sensor.gyro)
        self.varying, self.with_c = bm.varying, bm.has_turn_on_state
        self.bias_sigma = np.maximum(bm.turn_on_sigma, MIN_BIAS_SIGMA)
        self._pims = [
            gtsam.PreintegratedAhrsMeasurements(p, bins.bias_hat, float(bins.dt[k]), gtsam.Rot3(bins.dR[k]), bins.J[k], bins.cov[k])
            for k in range(bins.K)
        ]
        self.accel_bias_sigma = np.maximum(np.asarray(sensor.accel.bias_sigma, dtype=float), MIN_ACCEL_BIAS_SIGMA)
        self.levelling = Levelling(bins, bin_up_reference(self.omega, bins.t_mid, bins.node_time, compensation))
        self.zeroth = ZerothGyro(bins, self.omega)
        self._graph_factors: dict = {}  # graph()'s factors: the priors, and each block (k0, k1) of bins

    # --- keys ------------------------------------------------------------------------------------
    def bias_key(self, k: int) -> int:
        """The gyro bias key in force at node k."""
        return Bk(k) if self.varying else B

    def bias_keys(self, k0: int, k1: int) -> list[int]:
        """Bias keys of bins k0..k1−1: one per bin when the bias varies, else the one constant bias."""
        return [Bk(k) for k in range(k0, k1)] if self.varying else [B]

    # --- factors ---------------------------------------------------------------------------------
    def bias_prior(self):
        """The gyro bias prior: the turn-on prior on b_0, or with a turn-on state c the joint prior of
        (b_0, c) (``scenarios.bias_model``: c ~ N(0, σ_c²), b_0 − c ~ N(0, σ_g²) on Gauss–Markov axes)."""
        if not self.with_c:
            return gtsam.PriorFactorVector(B, np.zeros(3), gtsam.noiseModel.Diagonal.Sigmas(self.bias_sigma))
        gm = self.bias_model.gm_sigma > 0
        # rows: [c (GM axes) | b_0 (other axes)], then [b_0 − c (GM axes) | c (other axes, free)]
        Ab = np.vstack([np.diag(np.where(gm, 0.0, 1.0)), np.diag(np.where(gm, 1.0, 0.0))])
        Ac = np.vstack([np.diag(np.where(gm, 1.0, 0.0)), np.diag(np.where(gm, -1.0, 1.0))])
        sig = np.concatenate([self.bias_sigma, np.where(gm, np.maximum(self.bias_model.gm_sigma, MIN_BIAS_SIGMA), FREE_SIGMA)])
        jf = gtsam.JacobianFactor(B, Ab, C, Ac, np.zeros(6), gtsam.noiseModel.Diagonal.Sigmas(sig))
        return _linear(jf, (B, C))

    def bias_steps(self, k0: int, k1: int) -> list:
        """The bias transitions of bins k0..k1−1 (b_k → b_{k+1}), linear factors; none for a constant bias."""
        if not self.varying:
            return []
        dt = self.bins.dt[k0:k1]
        phi, one_minus, _ = self.bias_model.transition(dt)
        # an axis that does not vary (beside ones that do) is tied node to node (the bias model's
        # TIE_RATIO × its turn-on σ, floored as the prior's)
        sig = self.bias_model.step_sigma(dt, MIN_STEP_SIGMA, MIN_BIAS_SIGMA)
        out = []
        for i, k in enumerate(range(k0, k1)):
            noise = gtsam.noiseModel.Diagonal.Sigmas(sig[i])
            if self.with_c:
                jf = gtsam.JacobianFactor(Bk(k + 1), np.eye(3), Bk(k), -np.diag(phi[i]), C, -np.diag(one_minus[i]), np.zeros(3), noise)
                out.append(_linear(jf, (Bk(k + 1), Bk(k), C)))
            else:
                out.append(gtsam.BetweenFactorVector(Bk(k), Bk(k + 1), np.zeros(3), noise))
        return out

    def accel_bias_prior(self):
        return gtsam.PriorFactorVector(A, np.zeros(3), gtsam.noiseModel.Diagonal.Sigmas(self.accel_bias_sigma))

    def gyro(self, k0: int, k1: int | None = None):
        """The gyro factors of bins k0..k1−1 (of bin k0 alone by default): a list of stock AHRSFactors
        (exact), or one blocked zeroth-order factor; with the bias transitions when the bias varies."""
        k1 = k0 + 1 if k1 is None else k1
        if self.compensation == "zeroth":
            return [self.zeroth.factor(k0, k1, self.bias_keys(k0, k1))] + self.bias_steps(k0, k1)
        keys = rot_keys(k0, k1 + 1)
        return [gtsam.AHRSFactor(keys[i], keys[i + 1], self.bias_key(k), self._pims[k]) for i, k in enumerate(range(k0, k1))] + self.bias_steps(k0, k1)

    def level(self, k0: int, k1: int | None = None):
        """The levelling factor of bins k0..k1−1 (of bin k0 alone by default)."""
        k1 = k0 + 1 if k1 is None else k1
        return self.levelling.factor(k0, k1, self.bias_keys(k0, k1))

    def graph(self, k_end: int) -> gtsam.NonlinearFactorGraph:
        """All factors using nodes 0..k_end. The factors of each block of bins are made once and shared
        by every graph that holds the block (a batch smoother's graphs at successive evaluation times)."""
        cache = self._graph_factors
        if "priors" not in cache:
            cache["priors"] = [self.bias_prior(), self.accel_bias_prior()]
        g = gtsam.NonlinearFactorGraph()
        for f in cache["priors"]:
            g.add(f)
        for k0 in range(0, k_end, LEVEL_BLOCK):
            k1 = min(k0 + LEVEL_BLOCK, k_end)
            block = cache.get((k0, k1))
            if block is None:
                block = cache[(k0, k1)] = self.gyro(k0, k1) + [self.level(k0, k1)]
            for f in block:
                g.add(f)
        return g

    # --- frames and values -----------------------------------------------------------------------
    def frame_to_nav(self, k: int) -> np.ndarray:
        """Matrix taking a graph attitude at node k to C_nb."""
        if self.compensation == "exact":
            return earth_turn(self.omega, self.bins.node_time[k] - self.t0)[0].T
        return np.eye(3)

    def nav_attitude(self, k: int, rot: gtsam.Rot3) -> np.ndarray:
        return self.frame_to_nav(k) @ rot.matrix()

    def from_nav(self, k: int, C_nb: np.ndarray) -> gtsam.Rot3:
        return gtsam.Rot3(self.frame_to_nav(k).T @ C_nb)

    def step(self, k: int, Rk: np.ndarray, bias: np.ndarray) -> np.ndarray:
        """Graph attitude at node k+1 from node k by the bias-corrected preintegral."""
        b = self.bins
        dR = b.dR[k] @ exp1(b.J[k] @ (np.asarray(bias) - b.bias_hat))
        if self.compensation == "exact":
            return Rk @ dR
        # where the zeroth-order factor is zero: R_{k+1} = R_k·Exp(Log ΔR − Δt·R_kᵀ·ω_ie^n)
        return Rk @ exp1(so3_log(dR) - zeroth_order_earth_rotation(np.asarray(Rk), b.dt[k], self.omega))

    def insert_bias(self, values: gtsam.Values, k: int, bias) -> None:
        """Insert the gyro bias value of node k when the bias varies (node 0's is inserted by ``initial_values``)."""
        if self.varying:
            values.insert(Bk(k), np.asarray(bias, dtype=float))

    def chains(self, C0s: np.ndarray, biases: np.ndarray, n: int) -> np.ndarray:
        """Graph attitudes of nodes 0..n on the gyro chain (``chain``: every gyro factor zero) from C_nb
        at node 0, C0s (m, 3, 3), and a gyro bias per chain, biases (m, 3) (rad/s) → (m, n+1, 3, 3). At
        node 0 both graph frames are the navigation frame."""
        b = self.bins
        C0s, biases = np.asarray(C0s, dtype=float), np.asarray(biases, dtype=float)
        A = b.dR[:n] @ so3_exp(np.einsum("kij,mj->mki", b.J[:n], biases - b.bias_hat))  # (m, n, 3, 3)
        if self.compensation == "exact":
            return C0s[:, None] @ prefix_products(A)
        return zeroth_chains(C0s, so3_log(A), b.dt[:n], self.omega)

    def initial_values(self, C0: np.ndarray, bias: np.ndarray, k_end: int, accel_bias=None) -> gtsam.Values:
        """Values for nodes 0..k_end on the gyro chain from C0 (C_nb at node 0) with gyro bias ``bias``
        (rad/s) at every node; accelerometer bias ``accel_bias`` (m/s², zero if not given)."""
        v = gtsam.Values()
        bias = np.asarray(bias, dtype=float)
        Rs = self.chains(np.asarray(C0, dtype=float)[None], bias[None], k_end)[0]
        for key, Rk in zip(rot_keys(0, k_end + 1), Rs):
            v.insert(key, gtsam.Rot3(Rk))
        v.insert(B, bias)
        for k in range(1, k_end + 1):
            self.insert_bias(v, k, bias)
        if self.with_c:
            v.insert(C, bias)
        v.insert(A, np.zeros(3) if accel_bias is None else np.asarray(accel_bias, dtype=float))
        return v

    def arm(self, values: gtsam.Values, k_end: int) -> None:
        """Let the Python factors of bins 0..k_end−1 evaluate ``values`` (this object, unchanged until the
        next ``arm``) once for all their blocks (``Pass``)."""
        batch = self.levelling.batch
        if batch is None or batch.values is not values or batch.k_end != k_end:
            batch = Pass(self, values, k_end)
        self.levelling.batch = self.zeroth.batch = batch

    def level_attitude(self, heading: float, k: int = 0) -> np.ndarray:
        """C_nb at node k from the levelling of bin k and a given heading."""
        roll, pitch = level_from_specific_force(self.bins.up[min(k, self.bins.K - 1)])
        return quat_to_matrix(quat_from_euler_zyx(roll, pitch, heading))


def _linear(jf: gtsam.JacobianFactor, keys) -> gtsam.LinearContainerFactor:
    """A linear factor on Vector3 keys as a nonlinear one: exact, its linearisation point zero."""
    lin = gtsam.Values()
    for key in keys:
        lin.insert(key, np.zeros(3))
    return gtsam.LinearContainerFactor(jf, lin)
