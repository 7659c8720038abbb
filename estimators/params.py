"""Hyper-parameter constraints an estimator declares (``Estimator.param_constraints``).

A campaign file, ``northbench align`` and the conformance kit check a hyper-parameter against the
constraint its estimator declares, never against a table kept by name elsewhere. A constraint is a
callable ``check(value) -> bool`` with a ``describe()`` for the one-line error ("expected …").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


def _num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


@dataclass(frozen=True)
class Interval:
    """A number in [lo, hi] (``integer``: an int; ``none_ok``: None allowed; ``open_lo``: (lo, hi])."""

    lo: float
    hi: float
    integer: bool = False
    none_ok: bool = False
    open_lo: bool = False
    unit: str = ""

    def __call__(self, v: Any) -> bool:
        if v is None:
            return self.none_ok
        if self.integer and not (isinstance(v, int) and not isinstance(v, bool)):
            return False
        if not (_num(v) and math.isfinite(v)):
            return False
        return (self.lo < v if self.open_lo else self.lo <= v) and v <= self.hi

    def describe(self) -> str:
        kind = "an integer" if self.integer else "a number"
        u = f" {self.unit}" if self.unit else ""
        s = f"{kind} in {'(' if self.open_lo else '['}{self.lo:g}, {self.hi:g}]{u}"
        return s + (", or absent" if self.none_ok else "")


@dataclass(frozen=True)
class OneOf:
    """One of the listed values."""

    values: tuple

    def __call__(self, v: Any) -> bool:
        return isinstance(v, (str, int, float, bool)) and v in self.values

    def describe(self) -> str:
        return " or ".join(repr(x) for x in self.values)


# constraints shared by the built-in estimators (each estimator declares which it uses)
BIN_S = Interval(0.01, 60.0, unit="s")
COARSE_BIN_S = Interval(0.01, 600.0, unit="s")
COMPENSATION = OneOf(("exact", "zeroth"))
MODEL = OneOf(("auto", "spatial", "planar"))
HEADING_GRID = Interval(4, 3600, integer=True)
MAX_ITERATIONS = Interval(1, 100000, integer=True)
INITIAL_HEADING_DEG = Interval(-360.0, 360.0, none_ok=True, unit="deg")
INITIAL_HEADING_SIGMA_DEG = Interval(0.0, 180.0, none_ok=True, open_lo=True, unit="deg")
AIDING = {"initial_heading_deg": INITIAL_HEADING_DEG, "initial_heading_sigma_deg": INITIAL_HEADING_SIGMA_DEG}
