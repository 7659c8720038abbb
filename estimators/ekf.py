"""``ekf``: error-state extended Kalman filter (filterpy ``ExtendedKalmanFilter``) over the preintegral bins,
and ``ekf-rts``: the same forward pass followed by filterpy's RTS smoother over the stored error-state
means, covariances and Jacobians (a smoother that linearises once).

Both use the smoothers' measurement model and sensor noise (``filter_spatial``, ``filter_planar``). Spatial: a
multiplicative filter on SO(3), error state [φ, δb_g, δb_a, (δc,) φ_0] (left/navigation-frame attitude
error, gyro and accelerometer bias, the turn-on gyro bias where the bias model has it, a stochastic clone
of the initial attitude error); per bin the
levelling update of the smoothers' levelling factor, then the gyro preintegral (F, Q per bin). Planar:
[ψ, b_x, b_z, ψ_0]. After each update the error is injected into the nominal and reset to zero (with
the left-Jacobian covariance reset); P is updated in Joseph form (filterpy), symmetrised, and repaired
to positive-definite if rounding ever breaks it. Biases are carried in units of their prior σ.

Initial heading: given (``initial_heading_deg``, ``initial_heading_sigma_deg``) one filter starts there;
unknown (None: 0° with the σ of a uniform heading, 103.9°) or any σ wider than 180°/``heading_hypotheses``,
a Gaussian sum of ``heading_hypotheses`` filters around the circle (0°, 45°, … for 8), weighted by their
innovation likelihoods, pruned and merged until one is left (``filter_bank.run_bank``; the moment-
matched mixture is reported meanwhile). ``heading_hypotheses=1`` is the plain single EKF from 0°.

Online: at each evaluation time the filter reports what it knew then; the initial heading is the
clone's, i.e. the fixed-point-smoothed heading at t0 with its 1σ. ``ekf-rts`` recomputes the initial
heading by an RTS pass over the prefix up to each evaluation time. For one linearisation the two are
the same estimator (the clone is a fixed-point smoother), to second-order reset terms on the spatial
model (tests/test_filters.py checks both); ekf-rts against lm/isam2 then isolates relinearisation,
not smoothing.
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter, rts_smoother

from northbench.scenarios.geometry import node_at

from . import params as P
from .base import Estimate, EstimateBuilder, Estimator, Problem
from .filter_bank import check_params, condition, gaussian_loglik, heading_hypotheses, resolve_initial_heading, run_bank, symmetrise
from .filter_planar import PlanarModel
from .filter_spatial import SpatialModel


HEADING_HYPOTHESES = 8  # Gaussian-sum components for a wide initial-heading prior (see filter_bank.run_bank)


def build_model(est, problem: Problem):
    check_params(est.compensation, est.bin_s, est.process_noise_scale)
    psi0, s0 = resolve_initial_heading(est.initial_heading_deg, est.initial_heading_sigma_deg)
    cls = PlanarModel if problem.model == "planar" else SpatialModel
    bins = cls.preintegrate(problem.record, problem.sensor, float(est.bin_s), problem.latitude)
    return cls(bins, problem.latitude, problem.sensor, est.compensation, psi0, s0, float(est.process_noise_scale))


class _Store:
    """What the RTS pass needs from the forward pass (core states, without the clone)."""

    def __init__(self, m: int, K: int):
        self.m = m
        self.dx = np.zeros((K + 1, m))  # update correction at node k (prior-nominal coordinates)
        self.P_upd = np.zeros((K + 1, m, m))  # covariance after the update at node k (before the reset)
        self.P_prior = np.zeros((K + 1, m, m))  # predicted covariance at node k
        self.F = np.zeros((K + 1, m, m))  # transition node k → k+1 including the reset Jacobian
        self.Q = np.zeros((K + 1, m, m))
        self.c = np.zeros((K + 1, m))  # offsets that make the error-state transitions linear (see rts_initial)
        self.nom0 = None  # prior nominal at node 0


class EKFStep:
    """One error-state EKF (filterpy ``ExtendedKalmanFilter``) over a model's bins, a bin per ``step``."""

    def __init__(self, model, psi0=None, sigma0=None, store: bool = False):
        self.model = model
        n, m = model.n, model.n_core
        self.nom, P = model.initial(psi0, sigma0)
        self.kf = kf = ExtendedKalmanFilter(dim_x=n, dim_z=1 if isinstance(model, PlanarModel) else 2)
        kf.x = np.zeros(n)
        kf.P = condition(P)
        self.zero = np.zeros(n)
        self.want_ll = True  # the bank sets it False when this is the only filter left
        self.nis, self.nis_dof = 0.0, 0  # normalised innovations squared (whitened residuals), summed
        self.store = _Store(m, model.K) if store else None
        if self.store is not None:
            self.store.nom0 = self.nom.copy()
            self.store.P_prior[0] = kf.P[:m, :m]

    def step(self, k: int) -> float:
        """Levelling (or horizontal-gyro) update at node k, then the preintegral of bin k; returns log p(innovation)."""
        model, kf, nom, m = self.model, self.kf, self.nom, self.model.n_core
        z, h, H, Rm = model.measurement(nom, k)
        P_before = kf.P  # filterpy assigns new arrays: the old P survives the update
        kf.update(z, HJacobian=lambda x, H=H: H, Hx=lambda x, h=h, H=H: h + H @ x, R=Rm, residual=model.residual_z)
        dx = kf.x
        if np.isfinite(dx.sum() + kf.P.sum()):
            ll = gaussian_loglik(kf.y, kf.S, kf.SI) if self.want_ll else 0.0
            self.nis += float(kf.y @ kf.SI @ kf.y)
            self.nis_dof += kf.y.size
        else:  # a numerically failed update: skip it
            dx = self.zero
            kf.P = P_before
            ll = 0.0
        P_upd = kf.P  # Joseph form: symmetric to rounding
        model.inject(nom, dx)
        G = model.reset_jacobian(dx)
        kf.x = self.zero  # (filterpy never writes x in place)
        if G is not None:
            kf.P = G @ P_upd @ G.T
        F, Q = model.propagate(nom, k)
        kf.F, kf.Q = F, Q
        kf.predict()
        kf.P = symmetrise(kf.P)
        if k % 16 == 15 or not kf.P.diagonal().min() > 0:
            kf.P = condition(kf.P)
        st = self.store
        if st is not None:
            FG = (F if G is None else F @ G)[:m, :m]
            st.dx[k] = dx[:m]
            st.P_upd[k] = P_upd[:m, :m]
            st.F[k] = FG
            st.Q[k] = Q[:m, :m]
            st.c[k + 1] = FG @ (st.c[k] + dx[:m])
            st.P_prior[k + 1] = kf.P[:m, :m]
        return ll

    def report(self, k: int):
        self.kf.P = condition(self.kf.P)
        return self.model.report(self.nom, self.kf.P, k)

    def headings(self):
        """(initial heading, σ, current heading, σ) for the bank's merging test (cheap, node-independent frame)."""
        return self.model.quick_headings(self.nom, self.kf.P)


def rts_initial(model, store: _Store, k_end: int):
    """Initial (node 0) heading and σ from filterpy's RTS smoother over nodes 0..k_end.

    In prior-nominal error coordinates e_k the forward pass reads e_{k+1} = F̃_k (e_k − δx_k) + w_k
    (δx_k the update correction, F̃_k = F_k·G_k with the reset Jacobian); the offsets c_{k+1} =
    F̃_k (c_k + δx_k) make y_k = e_k + c_k linear, y_{k+1} = F̃_k y_k + w_k, which is the form
    ``filterpy.kalman.rts_smoother`` takes (filtered means y_k = δx_k + c_k, the last one c_{k_end}).
    """
    s = store
    Xs = s.dx[: k_end + 1] + s.c[: k_end + 1]
    Xs[k_end] = s.c[k_end]
    Ps = s.P_upd[: k_end + 1].copy()
    Ps[k_end] = s.P_prior[k_end]
    Fs = s.F[: k_end + 1]
    Qs = s.Q[: k_end + 1]
    try:
        xs, Pss, _, _ = rts_smoother(Xs, Ps, Fs, Qs)
    except np.linalg.LinAlgError:
        return None
    e0 = xs[0] - s.c[0]
    P0 = condition(Pss[0])
    if not (np.all(np.isfinite(e0)) and np.all(np.isfinite(P0))):
        return None
    return model.initial_output(s.nom0, e0, P0)


class _FilterBase(Estimator):
    version = "1.2"
    models = ("spatial", "planar")
    family = "filter"
    takes_aid = True
    param_constraints = {
        "model": P.MODEL,
        "compensation": P.COMPENSATION,
        "bin_s": P.BIN_S,
        **P.AIDING,
        "process_noise_scale": P.Interval(0.0, 1e12, open_lo=True),
        "heading_hypotheses": P.Interval(1, 64, integer=True),
    }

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
    ):
        self.model = model
        self.compensation = compensation
        self.bin_s = bin_s
        self.initial_heading_deg = initial_heading_deg
        self.initial_heading_sigma_deg = initial_heading_sigma_deg
        self.process_noise_scale = process_noise_scale
        self.heading_hypotheses = heading_hypotheses

    def _info(self, problem):
        return {"compensation": self.compensation, "bin_s": self.bin_s, "model": problem.model}

    def _run(self, problem: Problem, new_step, component_report) -> Estimate:
        out = EstimateBuilder(problem.eval_times, self._info(problem))
        mdl = build_model(self, problem)
        hyps = heading_hypotheses_for(self, mdl)
        ek = node_at(mdl.bins.node_time, problem.eval_times, first=1)  # (a batch model holds every bin: k0 = 0)
        info = run_bank(mdl, hyps, new_step, component_report, ek, out.add)
        out.info.update(info)
        return out.build()

    def _stepping(self):
        """(new_step(model, ψ, σ) → a filter, component_report(filter, k)) of this filter."""
        raise NotImplementedError


def heading_hypotheses_for(est, mdl):
    n = est.heading_hypotheses
    if not (isinstance(n, (int, np.integer)) and 1 <= n <= 64):
        raise ValueError(f"heading_hypotheses must be an integer in [1, 64], got {n!r}")
    return heading_hypotheses(mdl.psi0, mdl.sigma0, int(n))


class EKF(_FilterBase):
    name = "ekf"
    online = True
    summary = "error-state EKF (filterpy) on SO(3) over preintegral bins: levelling with accel bias, gyro bias, cloned initial attitude"

    def _stepping(self):
        return (lambda mdl, psi, sig: EKFStep(mdl, psi, sig)), (lambda st, k: st.report(k))

    def _align(self, problem: Problem) -> Estimate:
        return self._run(problem, *self._stepping())


class EKFRTS(_FilterBase):
    name = "ekf-rts"
    online = False
    summary = "EKF forward pass then filterpy's RTS smoother over the stored error states: smoothing linearised once"

    def _align(self, problem: Problem) -> Estimate:
        def report(st, k):
            h, s, h0, s0, b, bs = st.report(k)
            r = rts_initial(st.model, st.store, k)
            if r is not None:
                h0, s0 = r
            return h, s, h0, s0, b, bs

        return self._run(problem, lambda mdl, psi, sig: EKFStep(mdl, psi, sig, store=True), report)
