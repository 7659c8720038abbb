"""The bias model, defined once and shared by every estimator family and the bound.

A triad's bias (per axis, rad/s for gyros) is b(t) = c + d(t):

- c, the turn-on bias: constant over a record, prior N(0, σ_c²) (``bias_sigma``);
- d(t), the time-varying part, from the sensor model: a first-order Gauss–Markov process of stationary
  σ_g and correlation time τ (``instability``, ``correlation_time``) plus a rate random walk of PSD K²
  (``random_walk``); zero when both are absent (a constant bias).

Over a step of Δt between bin nodes the bias obeys the linear-Gaussian transition

    b_{k+1} = φ·b_k + (1 − φ)·c + w_k,    φ = exp(−Δt/τ) on Gauss–Markov axes (1 elsewhere),
    Var w_k = σ_g²·(1 − φ²) + K²·Δt,

with b_0 − c ~ N(0, σ_g²) (the Gauss–Markov part starts stationary). This is exact for a pure
Gauss–Markov or a pure random-walk axis; with both on one axis the random-walk part is carried with
the Gauss–Markov decay (its variance growth over Δt is kept, its memory shortened to τ): state it.
Where no axis has a Gauss–Markov part the turn-on bias c is not a separate state: b_0 ~ N(0, σ_c²)
and b_{k+1} = b_k + w_k.

``kind`` names the model: "constant", "random-walk" or "gauss-markov".

Where some axes vary and others do not, an estimator that carries a bias state per node ties each
axis that does not vary from node to node with a step 1σ of ``TIE_RATIO`` × its turn-on σ
(``BiasModel.step_sigma``); the bound holds such an axis exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("constant", "random-walk", "gauss-markov")
TIE_RATIO = 1e-3  # step 1σ of a bias axis that does not vary, per its turn-on σ (see step_sigma)


@dataclass(frozen=True)
class BiasModel:
    """Per-axis (3,) bias model of one triad (SI units: rad/s for gyros, m/s² for accelerometers)."""

    turn_on_sigma: np.ndarray  # σ_c
    gm_sigma: np.ndarray  # σ_g, stationary Gauss–Markov σ
    correlation_time: np.ndarray  # τ, s
    rrw: np.ndarray  # K, rate random walk (unit/s per √s)

    @classmethod
    def from_triad(cls, triad, axes=None) -> BiasModel:
        """The bias model of a ``sensors.TriadErrors`` (axes: optional index list to keep, e.g. [0, 2])."""
        sel = slice(None) if axes is None else list(axes)
        arr = lambda x: np.asarray(x, dtype=float)[sel]
        tau = arr(triad.correlation_time)
        gm = arr(triad.instability)
        return cls(arr(triad.bias_sigma), np.where(tau > 0, gm, 0.0), np.where(tau > 0, tau, np.inf), arr(triad.random_walk))

    @property
    def kind(self) -> str:
        if np.any(self.gm_sigma > 0):
            return "gauss-markov"
        if np.any(self.rrw > 0):
            return "random-walk"
        return "constant"

    @property
    def varying(self) -> bool:
        """True when the bias changes over a record (a per-node bias state is needed)."""
        return self.kind != "constant"

    @property
    def axis_varying(self) -> np.ndarray:
        """(3,) bool: the axes whose bias changes over a record (the others hold b_k = b_0 exactly)."""
        return (self.gm_sigma > 0) | (self.rrw > 0)

    @property
    def has_turn_on_state(self) -> bool:
        """True when c is a state of its own (some axis decays towards it: Gauss–Markov)."""
        return self.kind == "gauss-markov"

    def decay(self, dt) -> np.ndarray:
        """φ = exp(−Δt/τ) per step (..., 3) for step lengths Δt (...,) s (1 on axes without Gauss–Markov)."""
        dt = np.asarray(dt, dtype=float)[..., None]
        return np.where(self.gm_sigma > 0, np.exp(-dt / self.correlation_time), 1.0)

    def step_variance(self, dt) -> np.ndarray:
        """Var w per step (..., 3): σ_g²·(1 − φ²) + K²·Δt."""
        phi = self.decay(dt)
        return self.gm_sigma**2 * (1.0 - phi**2) + self.rrw**2 * np.asarray(dt, dtype=float)[..., None]

    def step_sigma(self, dt, min_sigma: float = 0.0, min_turn_on_sigma: float = 0.0) -> np.ndarray:
        """1σ per step (..., 3) of a per-node bias state: √Var w on the axes that vary (at least
        ``min_sigma``); an axis that does not vary (beside ones that do) is tied node to node with
        ``TIE_RATIO`` × its turn-on σ (that σ at least ``min_turn_on_sigma``): stiff enough that it
        does not wander (the bound, which holds it exactly, does not move at this tie), not so stiff
        that Levenberg–Marquardt's damping λ·diag(H) freezes the common mode of the tied biases."""
        tie = TIE_RATIO * np.maximum(self.turn_on_sigma, min_turn_on_sigma)
        return np.where(self.axis_varying, np.maximum(np.sqrt(self.step_variance(dt)), min_sigma), tie)

    def initial_variance(self) -> np.ndarray:
        """Var b_0 = σ_c² + σ_g² (3,)."""
        return self.turn_on_sigma**2 + self.gm_sigma**2

    def transition(self, dt):
        """(F_bb, F_bc, Q) of b_{k+1} = F_bb·b_k + F_bc·c + w for one step Δt: diagonals (3,) each."""
        phi = self.decay(dt)
        return phi, 1.0 - phi, self.step_variance(dt)
