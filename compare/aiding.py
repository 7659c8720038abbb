"""Aiding: the initial heading a campaign hands to an estimator that takes one (``takes_aid``).

An aid is truth + offset. The offset's distribution is written in the campaign and the aid is drawn
from it, so the prior the estimator is told and the prior it is given can be compared:

- ``normal`` (default): offset ~ N(0, e²); σ of the draw e.
- ``uniform``: offset ~ U(−e, e); σ of the draw e/√3.
- ``fixed``: offset = ±e (random sign); σ of the draw e. The error axis of a baking study.

The declared σ (``initial_heading_sigma_deg`` handed to the estimator) is the draw's σ unless the
campaign sets ``aid_sigma_deg``: smaller than the draw's σ is an overconfident prior. The aided bound
is the bound for the aid actually given: the unaided bound combined with a Gaussian prior of the
draw's variance, (1/crlb² + 1/σ_draw²)^−½ — exact for the normal draw, the bound of a Gaussian prior
of the same variance for the others. All offsets of one run come from one stream of the run's own
(paired: every estimator of a run gets the same draw).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

AID_TAG = 0x41494445  # "AIDE": entropy word of the aiding stream (separate from the generator's streams)
DISTRIBUTIONS = ("normal", "uniform", "fixed")


@dataclass(frozen=True)
class Aid:
    """An aiding prescription: offset scale ``error_deg`` (e), its distribution, the σ declared."""

    error_deg: float
    distribution: str = "normal"
    declared_sigma_deg: float | None = None  # None: the draw's own σ (an honest prior)

    @property
    def draw_sigma_deg(self) -> float:
        """σ of the offsets actually drawn (deg)."""
        return self.error_deg / math.sqrt(3.0) if self.distribution == "uniform" else self.error_deg

    @property
    def sigma_deg(self) -> float:
        """σ handed to the estimator (deg)."""
        return self.draw_sigma_deg if self.declared_sigma_deg is None else self.declared_sigma_deg

    @property
    def honest(self) -> bool:
        return self.declared_sigma_deg is None or math.isclose(self.declared_sigma_deg, self.draw_sigma_deg)

    def offset_deg(self, draws: tuple[float, float]) -> float:
        """The offset (deg) for a run's draws (z ~ N(0, 1), u ~ U(−1, 1))."""
        z, u = draws
        if self.distribution == "normal":
            return self.error_deg * z
        if self.distribution == "uniform":
            return self.error_deg * u
        return self.error_deg * (1.0 if u >= 0 else -1.0)

    def identity(self) -> dict:
        return {"error_deg": self.error_deg, "distribution": self.distribution, "sigma_deg": self.sigma_deg}

    def describe(self) -> str:
        d = {"normal": f"N(0, {self.error_deg:g}°²)", "uniform": f"U(−{self.error_deg:g}°, {self.error_deg:g}°)", "fixed": f"±{self.error_deg:g}°"}
        s = f"truth + {d[self.distribution]}, declared σ {self.sigma_deg:.3g}°"
        return s if self.honest else s + f" (overconfident: the draw's σ is {self.draw_sigma_deg:.3g}°)"


def aid_draws(root: int, scenario_hash: int, index: int) -> tuple[float, float]:
    """(z ~ N(0, 1), u ~ U(−1, 1)) of run ``index`` of a scenario, from the aiding stream."""
    ss = np.random.SeedSequence([root, AID_TAG], spawn_key=(scenario_hash, index))
    g = np.random.Generator(np.random.PCG64(ss))
    u = float(g.uniform(-1.0, 1.0))  # first draw: the uniform of earlier versions stays the same
    return float(g.standard_normal()), u


def aided_bound(crlb_deg, draw_sigma_deg: float):
    """The initial-heading bound with a Gaussian prior of σ ``draw_sigma_deg`` added (deg)."""
    c = np.asarray(crlb_deg, dtype=float)
    with np.errstate(divide="ignore"):
        return 1.0 / np.sqrt(1.0 / c**2 + 1.0 / draw_sigma_deg**2)

