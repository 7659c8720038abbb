"""``iekf``: iterated error-state extended Kalman filter — the ``ekf`` with each measurement update
relinearised about the updated estimate (Gauss–Newton iterations of the update).

Same models, noise, propagation, reset and Gaussian-sum bank as ``ekf`` (``filter_spatial``, ``filter_planar``,
``estimators.ekf``); only the update differs. At node k, with prior nominal x̂ (error 0, covariance P)
and measurement z = h(x) + v, v ~ N(0, R), iterate i = 0, 1, …, ``iterations`` − 1 from δ_0 = 0:

    x_i = x̂ ⊕ δ_i,   h_i = h(x_i),   H_i = ∂h/∂δ at x_i
    K_i = P H_iᵀ (H_i P H_iᵀ + R)⁻¹
    δ_{i+1} = K_i (z ⊖ (h_i − H_i δ_i))

(the Gauss–Newton step on ½‖z − h(x̂ ⊕ δ)‖²_R⁻¹ + ½‖δ‖²_P⁻¹; the Jacobian of x̂ ⊕ δ in δ is taken as the
identity, exact for the planar model's additive errors and first-order for the spatial model's left
SO(3) errors). Each step is a filterpy ``ExtendedKalmanFilter.update`` from the prior error 0 with the
linearisation h(δ) ≈ h_i + H_i (δ − δ_i), so the last one also gives the Joseph-form covariance with
the last Jacobian. Step control: an iterate is kept only if it lowers that cost (the EKF step δ_1
always is); on a rise the filter returns to the last iterate that lowered it. Iterations also stop
once the attitude (planar: heading) part of the step changes by less than ``STOP_RAD``. ``iterations = 1`` is the ``ekf`` exactly (the same calls in the same order).

What it relinearises is the current update only: the information of past updates is already folded
into P with the Jacobians of their time — iterating cannot revisit those (a smoother can).
"""

from __future__ import annotations

import numpy as np

from . import params as P
from .base import Estimate, Problem
from .ekf import HEADING_HYPOTHESES, EKFStep, _FilterBase
from .filter_bank import condition, gaussian_loglik, symmetrise

STOP_RAD = 1e-9  # stop iterating when the attitude/heading part of the update moves by less than this (rad)
DEFAULT_ITERATIONS = 5


def _inverse(P):
    try:
        return np.linalg.inv(P)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(P)


def _cost(r, R, d, Pinv) -> float:
    """Gauss–Newton cost of an update iterate: rᵀR⁻¹r + δᵀP⁻¹δ (r the measurement residual at x̂ ⊕ δ)."""
    r = np.atleast_1d(r)
    return float(r @ np.linalg.solve(R, r) + d @ Pinv @ d)


class IEKFStep(EKFStep):
    """One iterated error-state EKF over a model's bins (``EKFStep`` with a relinearised update)."""

    def __init__(self, model, psi0=None, sigma0=None, iterations: int = DEFAULT_ITERATIONS):
        super().__init__(model, psi0, sigma0)
        self.iterations = int(iterations)
        self.iterations_used = 0  # summed over updates (diagnostic)

    def step(self, k: int) -> float:
        if self.iterations <= 1:
            return super().step(k)
        model, kf, nom = self.model, self.kf, self.nom
        P_before = kf.P
        x0 = self.zero
        delta = self.zero
        z, h, H, Rm = model.measurement(nom, k)
        Pinv = _inverse(P_before)
        cost = None
        saved = None
        used = 0
        for i in range(self.iterations):
            kf.P = P_before
            kf.x = x0
            # linearisation about x_i = x̂ ⊕ δ_i, as a function of the error δ from the prior nominal
            kf.update(z, HJacobian=lambda x, H=H: H, Hx=lambda x, h=h, H=H, d=delta: h + H @ (x - d), R=Rm, residual=model.residual_z)
            used += 1
            new = kf.x
            if not np.isfinite(new.sum() + kf.P.sum()) or i + 1 == self.iterations:
                break
            if np.max(np.abs(new[:3] - delta[:3])) < STOP_RAD:
                break
            # relinearise about the new iterate; keep it only if it lowers the update's cost
            z_n, h_n, H_n, _ = model.measurement(model.inject(nom.copy(), new), k)
            c_new = _cost(model.residual_z(z_n, h_n), Rm, new, Pinv)
            if cost is None:
                cost = _cost(model.residual_z(z, h), Rm, delta, Pinv)
            if not c_new < cost:
                if saved is not None:  # back to the last iterate that lowered the cost
                    kf.x, kf.P, kf.y, kf.S, kf.SI, kf.K = saved
                break
            saved = (kf.x, kf.P, kf.y, kf.S, kf.SI, kf.K)
            delta, h, H, cost = new, h_n, H_n, c_new
        if saved is not None and not np.isfinite(kf.x.sum() + kf.P.sum()):
            kf.x, kf.P, kf.y, kf.S, kf.SI, kf.K = saved
        self.iterations_used += used
        return self._finish(k, P_before)

    def _finish(self, k: int, P_before) -> float:
        """EKFStep.step after the update: the same bookkeeping, injection, reset and prediction."""
        model, kf, nom = self.model, self.kf, self.nom
        dx = kf.x
        if np.isfinite(dx.sum() + kf.P.sum()):
            ll = gaussian_loglik(kf.y, kf.S, kf.SI) if self.want_ll else 0.0
            self.nis += float(kf.y @ kf.SI @ kf.y)
            self.nis_dof += kf.y.size
        else:
            dx = self.zero
            kf.P = P_before
            ll = 0.0
        P_upd = kf.P
        model.inject(nom, dx)
        G = model.reset_jacobian(dx)
        kf.x = self.zero
        if G is not None:
            kf.P = G @ P_upd @ G.T
        F, Q = model.propagate(nom, k)
        kf.F, kf.Q = F, Q
        kf.predict()
        kf.P = symmetrise(kf.P)
        if k % 16 == 15 or not kf.P.diagonal().min() > 0:
            kf.P = condition(kf.P)
        return ll


class IEKF(_FilterBase):
    name = "iekf"
    version = "1.1"
    online = True
    summary = "iterated error-state EKF (filterpy updates, Gauss–Newton relinearisation of each levelling update) on the ekf's models"
    param_constraints = {**_FilterBase.param_constraints, "iterations": P.Interval(1, 50, integer=True)}

    def __init__(
        self,
        *,
        model="auto",
        compensation="exact",
        bin_s=1.0,
        initial_heading_deg=None,
        initial_heading_sigma_deg=None,
        process_noise_scale=1.0,
        heading_hypotheses=HEADING_HYPOTHESES,
        iterations=DEFAULT_ITERATIONS,
    ):
        """iterations: at most this many Gauss–Newton steps per measurement update (1: the plain ekf)."""
        super().__init__(
            model=model,
            compensation=compensation,
            bin_s=bin_s,
            initial_heading_deg=initial_heading_deg,
            initial_heading_sigma_deg=initial_heading_sigma_deg,
            process_noise_scale=process_noise_scale,
            heading_hypotheses=heading_hypotheses,
        )
        self.iterations = iterations

    def _stepping(self, steps: list | None = None):
        n = self.iterations
        if not (isinstance(n, (int, np.integer)) and not isinstance(n, bool) and 1 <= n <= 50):
            raise ValueError(f"iterations must be an integer in [1, 50], got {n!r}")

        def new_step(mdl, psi, sig):
            st = IEKFStep(mdl, psi, sig, int(n))
            if steps is not None:
                steps.append(st)
            return st

        return new_step, (lambda st, k: st.report(k))

    def _align(self, problem: Problem) -> Estimate:
        steps = []
        est = self._run(problem, *self._stepping(steps))
        updates = sum(s.model.K for s in steps)
        est.info["iterations_per_update"] = float(sum(s.iterations_used for s in steps) / updates) if updates and self.iterations > 1 else 1.0
        return est
