"""``inertial-frame``: coarse alignment in the inertial frame (i0 / optimisation-based alignment).

On a platform that does not translate on average, the specific force is gravity's reaction, and in the
inertial frame (the navigation frame n0 frozen at t0) that vector turns about the Earth's axis at the
Earth rate. The gyros carry the body frame b0 frozen at t0 along (C_b^{b0}(t) = the product of the
preintegrals), so the specific force can be integrated in b0 as well:

    V^{b0}(t) = ∫₀ᵗ C_b^{b0} f^b dτ          V^{n0}(t) = ∫₀ᵗ C_n^{n0}(τ)·(−g^n) dτ = g ∫₀ᵗ up^{n0}(τ) dτ

and V^{n0}(t) = C_{b0}^{n0}·V^{b0}(t) at every t. C_{b0}^{n0} is C_nb(t0); it is the rotation that best
maps the one set of vectors onto the other (Wahba's problem, scipy's ``Rotation.align_vectors``), over
every bin up to the evaluation time with weights Δt_k / t_k (the direction of V(t) is known to ~1/√t).
The accelerometer bias is estimated with it (Gauss–Newton from the Wahba solution, under its turn-on
prior): a bias that turns with the body adds to V^{b0} what the Earth's turn adds on a turning base.
Neither an initial heading nor a static platform is needed: the gyros follow any rotation, and the
integrals average a sway's accelerations (a bounded velocity) against gravity's growing one.

Its error is that of a coarse method: the gyro bias is not estimated. 1σ is the first-order error of
this very solution (docs/design.md, "Inertial-frame alignment"): the least squares linearised,
δx = (δφ, δ∇) = A⁻¹ Σ w_k J_kᵀ C·δb_k (A its normal matrix, J_k its Jacobian), and the errors δb_k of
the body-side integrals propagated from

- the gyro bias (turn-on σ per axis) and angle random walk, through the attitude C_b^{b0} they corrupt;
- the accelerometer's velocity random walk, through V^{b0}, and its bias, through the prior's pull on
  the estimated bias.

On a static level platform the gyro-bias term is the classical gyrocompass error b_E / (Ω cos L).
Units: rad, rad/s, m/s², s; frames NED and FRD.
"""

from __future__ import annotations

import numpy as np

from northbench.scenarios.earth import earth_rate_ned, heading_from_matrix, heading_jacobian_body
from northbench.scenarios.geometry import exp1, skew
from northbench.scenarios.measurement import earth_turn, up_reference

from . import params as P
from .base import Estimate, EstimateBuilder, Estimator, Problem, UnsupportedInput
from .preintegration import preintegrate
from .rigid import prefix_products


class InertialFrame(Estimator):
    name = "inertial-frame"
    version = "1.0"
    models = ("spatial",)
    summary = "coarse alignment in the inertial frame (i0): gravity's turn about the Earth's axis, gyro-tracked body, Wahba's problem"
    online = True
    family = "analytic"
    param_constraints = {"bin_s": P.BIN_S}

    def __init__(self, *, bin_s=1.0):
        self.bin_s = bin_s  # preintegral bin (s): the time step of the integrals V(t)

    def _align(self, problem: Problem) -> Estimate:
        rec, lat, sensor = problem.record, problem.latitude, problem.sensor
        if len(rec.gyro_axes) < 3 or len(rec.accel_axes) < 3:
            raise UnsupportedInput("the inertial-frame alignment needs a gyro and an accelerometer triad")
        bins = preintegrate(rec, self.bin_s)
        noise = SensorNoise(sensor)
        out = EstimateBuilder(problem.eval_times, {"bin_s": self.bin_s})
        sb = np.asarray(sensor.gyro.bias_sigma, dtype=float)
        for te in problem.eval_times:
            K = int(np.searchsorted(bins.node_time, te + 1e-9, side="right") - 1)
            if K < 2:
                out.add(0.0, np.inf, 0.0, np.inf, np.zeros(3), sb)
                continue
            sol = solve(bins, lat, K, noise)
            s0, sK = sol.sigmas(noise)
            out.add(sol.heading_end, sK, sol.heading0, s0, np.zeros(3), sb)
        return out.build()


class SensorNoise:
    """The sensor model's terms the field methods' error models need: gyro and accelerometer turn-on bias σ
    per axis (rad/s, m/s²), and the angle and velocity random walk as one isotropic density (rad/√s,
    m/s/√s)."""

    def __init__(self, sensor):
        self.gyro_bias = np.asarray(sensor.gyro.bias_sigma, dtype=float)
        self.arw = float(np.sqrt(np.mean(np.asarray(sensor.gyro.noise_density, dtype=float) ** 2)))
        self.accel_bias = np.asarray(sensor.accel.bias_sigma, dtype=float)
        self.vrw = float(np.sqrt(np.mean(np.asarray(sensor.accel.noise_density, dtype=float) ** 2)))


class Solution:
    """The inertial-frame solution on bins 0..K−1 and the linear maps of its errors.

    ``C``: C_{b0}^{n0} = C_nb(t0); ``C_end``: C_nb at node K; ``heading0``, ``heading_end``: their
    headings (rad). The errors are given for rows: 0 the heading at t0, 1 the heading at node K, 2–4 the
    attitude error φ at node K (navigation frame, C_nb = Exp(φ)·truth). ``gyro_bias_gain`` (5, 3):
    ∂row/∂(constant body gyro bias); ``accel_bias_gain`` likewise for an accelerometer bias;
    ``arw_vectors`` (5, K, 3), ``vrw_vectors``: per bin, the row's response to that bin's angle
    (velocity) random walk per unit density, so that its covariance is Σ_k v_k·v_kᵀ·density².
    """

    def __init__(self, C, C_end, gyro_bias_gain, accel_bias_gain, arw_vectors, vrw_vectors):
        self.C, self.C_end = C, C_end
        self.heading0, self.heading_end = float(heading_from_matrix(C)), float(heading_from_matrix(C_end))
        self.gyro_bias_gain, self.accel_bias_gain = gyro_bias_gain, accel_bias_gain
        self.arw_vectors, self.vrw_vectors = arw_vectors, vrw_vectors

    def covariance(self, noise: SensorNoise) -> np.ndarray:
        """(5, 5) covariance of the rows under the sensor model."""
        Sg, Sa = self.gyro_bias_gain, self.accel_bias_gain
        return (
            Sg @ np.diag(noise.gyro_bias**2) @ Sg.T
            + Sa @ np.diag(noise.accel_bias**2) @ Sa.T
            + noise.arw**2 * np.einsum("rkc,skc->rs", self.arw_vectors, self.arw_vectors)
            + noise.vrw**2 * np.einsum("rkc,skc->rs", self.vrw_vectors, self.vrw_vectors)
        )

    def sigmas(self, noise: SensorNoise) -> tuple[float, float]:
        """1σ of the heading at t0 and at node K."""
        d = np.sqrt(np.diag(self.covariance(noise))[:2])
        return float(d[0]), float(d[1])


def solve(bins, latitude: float, K: int, noise: SensorNoise | None = None, iterations: int = 4) -> Solution:
    """The inertial-frame alignment on the first K bins of ``bins`` (preintegrated, bias_hat 0).

    With ``noise`` the accelerometer bias ∇ (body, constant) is estimated with C: the body-side
    integrals then are b_k − Q_k·∇/g, Q_k = Σ_{j≤k} C_{b_j}^{b0} Δt_j (a bias that turns with the body
    is what swamps the Earth's signal on a turning base), by Gauss–Newton from the Wahba solution, with
    ∇'s prior weighted as the velocity random walk weights the integrals. Without, ∇ = 0.
    """
    from scipy.spatial.transform import Rotation

    omega = earth_rate_ned(latitude)
    dt = bins.dt[:K]
    t_end = bins.node_time[1 : K + 1] - bins.node_time[0]  # time of each integral's end, since t0
    Bn = prefix_products(bins.dR[:K])  # C_b^{b0} at nodes 0..K
    B = Bn[:K]
    f_b = bins.up[:K] * bins.specific_force[:K, None]  # mean specific force of each bin, bin-start frame
    F = np.einsum("kij,kj->ki", B, f_b) * dt[:, None]  # its b0-frame increment
    up_n0 = up_reference(omega, bins.t_mid[:K], bins.node_time[0])  # up in n0, mid-bin
    g = float(np.mean(bins.specific_force[:K]))  # |f|: the scale of both integrals (cancels in the rotation)
    a = np.cumsum(up_n0 * dt[:, None], axis=0)  # V^{n0}/g
    b = np.cumsum(F, axis=0) / g  # V^{b0}/g
    w = dt / np.maximum(t_end, dt)
    rot, _ = Rotation.align_vectors(a, b, weights=w)
    C = rot.as_matrix()
    Q = np.cumsum(B * dt[:, None, None], axis=0) / g  # ∂b_k/∂∇ (s²/m · m/s² → s)
    if noise is None:
        lam = np.full(3, np.inf)
    else:  # the weights are Δt/t ≈ (Δt·VRW²/g²) / var(b_k): the prior in the same units
        lam = float(np.mean(dt)) * max(noise.vrw, 1e-9) ** 2 / g**2 / np.maximum(noise.accel_bias, 1e-9) ** 2
    est = np.isfinite(lam)
    nabla = np.zeros(3)
    # r_k = a_k − C·(b_k − Q_k∇) + [C b̃_k ×]δφ: Gauss–Newton in (δφ, ∇ on the estimated axes)
    for _ in range(iterations if est.any() else 0):
        bt = b - Q @ nabla
        cb = bt @ C.T
        J = np.concatenate([skew(cb), np.einsum("ij,kjl->kil", C, Q)[:, :, est]], axis=2)  # (K, 3, 3+m)
        e = a - cb
        Lam = np.diag(np.concatenate([np.zeros(3), lam[est]]))
        A = np.einsum("k,kri,krj->ij", w, J, J) + Lam
        x = -np.linalg.solve(A, np.einsum("k,kri,kr->i", w, J, e) + Lam @ np.concatenate([np.zeros(3), nabla[est]]))
        C = exp1(x[:3]) @ C
        nabla[est] += x[3:]
    # the error propagation linearises at the noise-free reference vectors a_k (Shuster's covariance of
    # Wahba's problem): at C·b̃_k the noise itself would add curvature along the weak heading direction
    J = np.concatenate([skew(a), np.einsum("ij,kjl->kil", C, Q)[:, :, est]], axis=2)
    A = np.einsum("k,kri,krj->ij", w, J, J) + np.diag(np.concatenate([np.zeros(3), lam[est]]))

    C0 = C
    D = earth_turn(omega, bins.node_time[K] - bins.node_time[0])[0].T  # n0 → n(t_K)
    CK = D @ C @ Bn[K]  # C_nb at node K
    # heading sensitivity to a rotation ξ of C in n0: at t0 ψ(Exp(ξ)C), at t_K ψ(D·Exp(ξ)·C·B_K)
    h0 = C0 @ heading_jacobian_body(C0)
    hK = D.T @ CK @ heading_jacobian_body(CK)
    gains = []
    rows = [(h0, False), (hK, True)] + [(D.T @ e, True) for e in np.eye(3)]  # heading t0, t_K; φ at t_K
    for h, direct in rows:
        # δx = A⁻¹ Σ_k w_k J_kᵀ C δb_k for an error δb_k of the body-side integrals: δψ = Σ_k g_k·δb_k
        u = np.linalg.solve(A, np.concatenate([h, np.zeros(int(est.sum()))]))
        gk = w[:, None] * np.einsum("ji,kjr,r->ki", C, J, u)  # (K, 3): g_k = w_k Cᵀ J_k u, in b0
        G = np.cumsum(gk[::-1], axis=0)[::-1]  # Σ_{k ≥ j} g_k
        # accelerometer noise: δb_k = Σ_{j≤k} B_j ε_j Δt_j / g (B_j turns the isotropic ε_j: left out)
        vrw = G * (np.sqrt(dt) / g)[:, None]
        # accelerometer bias: unestimated axes corrupt the integrals (δb_k = Q_k ∇); estimated ones
        # err only by the prior's pull, δx = −A⁻¹Λ[0; ∇]
        accel = np.einsum("kji,kj->i", Q, gk)
        accel[est] = -lam[est] * u[3:]
        # gyro: bin l's error ε_l (body) turns every later node by B_l ε_l, δb_k = −Σ_{j≤k} F_j/g × δθ_j
        GxF = np.cross(G, F / g)
        H = np.zeros_like(GxF)
        H[:-1] = np.cumsum(GxF[::-1], axis=0)[::-1][1:]  # Σ_{j > l} G_j × F_j/g
        if direct:  # the heading at t_K also turns with the attitude error of node K itself
            H = H - C.T @ h
        arw = H * np.sqrt(dt)[:, None]
        gyro = -np.einsum("k,kji,kj->i", dt, B, H)
        gains.append((gyro, accel, arw, vrw))
    gyro, accel, arw, vrw = (np.array(x) for x in zip(*gains))
    return Solution(C, CK, gyro, accel, arw, vrw)
