"""Estimator registry: built-ins and plug-ins found through the entry-point group ``northbench.estimators``.

Entries are string references ("module:Class"), loaded lazily: only the selected estimator is imported
(gymnasium-style). The built-in table below makes the suite work from a source checkout too; an
installed entry point of the same name wins.
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points

from .base import Estimator

GROUP = "northbench.estimators"

BUILTINS: dict[str, str] = {
    "coarse": "estimators.coarse:Coarse",
    "lm": "estimators.lm:LevenbergMarquardt",
    "isam2": "estimators.isam2:ISAM2Smoother",
    "ekf": "estimators.ekf:EKF",
    "ukf": "estimators.ukf:UKF",
    "ekf-rts": "estimators.ekf:EKFRTS",
    "iekf": "estimators.iekf:IEKF",
}

DEFAULT = "isam2"  # the best smoother: online, and efficient at the bound


class UnknownEstimator(KeyError):
    def __str__(self) -> str:
        return str(self.args[0])


def references() -> dict[str, str]:
    """name → 'module:Class' for every known estimator (nothing imported)."""
    refs = {k: v for k, v in BUILTINS.items() if _module_exists(v)}
    for ep in entry_points(group=GROUP):
        refs[ep.name] = ep.value
    return dict(sorted(refs.items()))


def _module_exists(ref: str) -> bool:
    mod = ref.split(":")[0]
    try:
        return importlib.util.find_spec(mod) is not None
    except (ImportError, ValueError):
        return False


def names() -> list[str]:
    return list(references())


def load(name: str) -> type[Estimator]:
    """The estimator class registered under ``name`` (imports only that one)."""
    refs = references()
    if name not in refs:
        raise UnknownEstimator(f"unknown estimator {name!r}: expected one of {', '.join(refs)}")
    mod, _, attr = refs[name].partition(":")
    cls = getattr(importlib.import_module(mod), attr)
    if not (isinstance(cls, type) and issubclass(cls, Estimator)):
        raise UnknownEstimator(f"{refs[name]} is not an Estimator subclass")
    return cls


def make(name: str, **params) -> Estimator:
    """An instance of estimator ``name`` with hyper-parameters ``params``."""
    cls = load(name)
    try:
        return cls(**params)
    except TypeError as e:
        raise ValueError(f"estimator {name!r}: bad hyper-parameters {params}: {e}") from None
