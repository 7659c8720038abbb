"""``ukf``: error-state unscented Kalman filter (filterpy ``UnscentedKalmanFilter`` with
``MerweScaledSigmaPoints``) over the preintegral bins, on the same models as ``ekf`` (``filter_spatial``, ``filter_planar``).

Parameterisation: the filter's state is the error around a nominal, reset to zero after each update
(the error is injected into the nominal, and P gets the left-Jacobian reset). Sigma points are errors;
the process map takes each one to a full state (nominal ⊕ error), propagates it through the nonlinear
preintegral (ΔR(b̂ + δb_g), the zeroth-order Earth-rate term where asked) and expresses the result
as an error around the propagated nominal; the measurement map applies each error to the nominal and
predicts the levelling (spatial) or horizontal-gyro (planar) measurement. Angle awareness (filterpy
issues #197, #175, #52): ``residual_x`` and ``state_add`` wrap the attitude blocks (rotation vectors
to |θ| ≤ π; planar headings to (−π, π]); ``x_mean_fn`` is the circular mean for planar headings and
a Karcher mean on SO(3) for the rotation blocks when the sigma spread is not small; ``residual_z``
wraps planar angle increments. The sigma-point spread is ``alpha``: at α√n·σ_ψ near π the points
would wrap onto each other (the default 0.1 keeps a 104° heading σ's points within ±36°; a wider
spread does not help an unknown heading, it wraps the points). An unknown or wide initial heading is a Gaussian sum of ``heading_hypotheses`` UKFs, as in
``ekf`` (``filter_bank.run_bank``).

filterpy evaluates fx, hx and the residuals one sigma point at a time; here the same algebra is
batched (a subclass that evaluates ``compute_process_sigmas`` and ``cross_variance`` in one call, a
sigma-point subclass that builds all points at once, a vectorised unscented transform passed as
``UT``, and hx served from one batched evaluation) — arithmetic identical, ~10× less Python.
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from .base import Estimate, Problem
from .ekf import HEADING_HYPOTHESES, _FilterBase
from .filter_bank import condition, gaussian_loglik, robust_sqrt, symmetrise
from .filter_planar import PlanarModel


class _Points(MerweScaledSigmaPoints):
    """Merwe's scaled sigma points, all 2n+1 built in one vectorised step (same formula)."""

    def sigma_points(self, x, P):
        n = self.n
        lambda_ = self.alpha**2 * (n + self.kappa) - n
        U = self.sqrt((lambda_ + n) * np.atleast_2d(P))
        x = np.asarray(x, dtype=float)
        return np.vstack([x[None, :], self.subtract(x[None, :], -U), self.subtract(x[None, :], U)])


class _BatchUKF(UnscentedKalmanFilter):
    """filterpy's UKF with the per-sigma-point loops evaluated as single batched calls."""

    def compute_process_sigmas(self, dt, fx=None, **fx_args):
        fx = self.fx if fx is None else fx
        sigmas = self.points_fn.sigma_points(self.x, self.P)
        self.sigmas_f = np.asarray(fx(sigmas, dt, **fx_args), dtype=float)

    def cross_variance(self, x, z, sigmas_f, sigmas_h):
        dx = self.residual_x(sigmas_f, x)
        dz = self.residual_z(sigmas_h, z)
        return (dx * self.Wc[:, None]).T @ dz


def _unscented_transform(sigmas, Wm, Wc, noise_cov=None, mean_fn=None, residual_fn=None):
    """filterpy's unscented_transform with the residual evaluated on all sigma points at once."""
    x = np.dot(Wm, sigmas) if mean_fn is None else mean_fn(sigmas, Wm)
    y = sigmas - x[None, :] if residual_fn is None else residual_fn(sigmas, x[None, :])
    P = (y * Wc[:, None]).T @ y
    if noise_cov is not None:
        P = P + noise_cov
    return x, P


class _Lookup:
    """hx for filterpy's per-point loop, served from one batched evaluation (falls back to a single-point call)."""

    def __init__(self, X, Z, single):
        self.X, self.Z, self.single, self.i = X, Z, single, 0

    def __call__(self, s):
        i = self.i
        self.i += 1
        if i < len(self.X) and s[0] == self.X[i, 0] and s[-1] == self.X[i, -1]:
            return self.Z[i]
        return self.single(np.asarray(s)[None, :])[0]


class UKFStep:
    """One error-state UKF (filterpy ``UnscentedKalmanFilter``) over a model's bins, a bin per ``step``."""

    def __init__(self, model, psi0, sigma0, alpha, beta, kappa):
        self.model = model
        n = model.n
        self.nom, P = model.initial(psi0, sigma0)
        self.points = points = _Points(n, alpha=alpha, beta=beta, kappa=kappa, sqrt_method=robust_sqrt, subtract=model.residual_x)
        self.dim_z = dim_z = 1 if isinstance(model, PlanarModel) else 2
        self.ukf = ukf = _BatchUKF(
            dim_x=n,
            dim_z=dim_z,
            dt=1.0,
            hx=lambda x: x[:dim_z],  # replaced per update
            fx=lambda x, dt: x,  # replaced per predict
            points=points,
            x_mean_fn=model.x_mean,
            residual_x=model.residual_x,
            residual_z=model.residual_z,
            state_add=model.state_add,
        )
        self.zero = np.zeros(n)
        self.want_ll = True
        self.nis, self.nis_dof = 0.0, 0
        ukf.x = self.zero.copy()
        ukf.P = P
        ukf.sigmas_f = points.sigma_points(ukf.x, ukf.P)

    def step(self, k: int) -> float:
        model, ukf, nom, zero = self.model, self.ukf, self.nom, self.zero
        z, _, _, Rm = model.measurement(nom, k)
        X = ukf.sigmas_f
        Z = model.measure_sigmas(nom, k, X)
        P_before, x_before = ukf.P.copy(), ukf.x.copy()
        try:
            ukf.update(z, R=Rm, UT=_unscented_transform, hx=_Lookup(X, Z, lambda s, k=k: model.measure_sigmas(nom, k, s)))
            ok = np.all(np.isfinite(ukf.x)) and np.all(np.isfinite(ukf.P))
        except (np.linalg.LinAlgError, ValueError):
            ok = False
        if ok:
            ll = gaussian_loglik(ukf.y, ukf.S, ukf.SI) if self.want_ll else 0.0
            y = np.atleast_1d(ukf.y)
            self.nis += float(y @ ukf.SI @ y)
            self.nis_dof += y.size
        else:
            ukf.x, ukf.P, ll = x_before, P_before, 0.0
        dx = np.asarray(ukf.x, dtype=float).copy()
        model.inject(nom, dx)
        G = model.reset_jacobian(dx)
        ukf.x = zero.copy()
        ukf.P = P_upd = condition(symmetrise(ukf.P) if G is None else G @ ukf.P @ G.T)
        nom_prev = nom.copy()
        _, Q = model.propagate(nom, k)
        ukf.Q = Q
        try:
            ukf.predict(UT=_unscented_transform, fx=lambda X, dt, a=nom_prev, b=nom, k=k: model.propagate_sigmas(a, b, k, X))
            ok = np.all(np.isfinite(ukf.x)) and np.all(np.isfinite(ukf.P))
        except (np.linalg.LinAlgError, ValueError):
            ok = False
        if not ok:  # fall back to the linearised prediction
            F, _ = model.propagate(nom_prev.copy(), k)
            ukf.x, ukf.P = zero.copy(), condition(F @ P_upd @ F.T + Q)
            ukf.sigmas_f = self.points.sigma_points(ukf.x, ukf.P)
        # (filterpy has drawn the next update's sigma points from the predicted x, P; robust_sqrt copes
        # with a P that rounding left semi-definite)
        return ll

    def _folded(self):
        """Nominal with the predicted mean folded in, and P."""
        x = self.ukf.x
        nom = self.model.inject(self.nom.copy(), x) if np.any(x) else self.nom
        return nom, condition(self.ukf.P)

    def report(self, k: int):
        nom, P = self._folded()
        return self.model.report(nom, P, k)

    def headings(self):
        return self.model.quick_headings(self.nom, self.ukf.P)


class UKF(_FilterBase):
    name = "ukf"
    online = True
    summary = "error-state UKF (filterpy, Merwe sigma points) on SO(3) over preintegral bins, angle-aware mean/residuals"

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
        alpha=0.1,
        beta=2.0,
        kappa=0.0,
    ):
        super().__init__(
            model=model,
            compensation=compensation,
            bin_s=bin_s,
            initial_heading_deg=initial_heading_deg,
            initial_heading_sigma_deg=initial_heading_sigma_deg,
            process_noise_scale=process_noise_scale,
            heading_hypotheses=heading_hypotheses,
        )
        self.alpha = alpha
        self.beta = beta
        self.kappa = kappa

    def _stepping(self):
        if not (np.isfinite(self.alpha) and 0 < self.alpha <= 1):
            raise ValueError(f"alpha must be in (0, 1], got {self.alpha!r}")
        a, b, c = float(self.alpha), float(self.beta), float(self.kappa)
        return (lambda mdl, psi, sig: UKFStep(mdl, psi, sig, a, b, c)), (lambda st, k: st.report(k))

    def _align(self, problem: Problem) -> Estimate:
        return self._run(problem, *self._stepping())
