"""Scenario generator, Earth and IMU models, IMU log I/O and the Cramér–Rao bound.

The names below are loaded on first use (PEP 562), so importing one submodule (``scenarios.earth``)
does not import the generator and its scipy dependencies.
"""

import importlib

_EXPORTS = {
    "generate": "generator",
    "seed_sequence": "generator",
    "ImuRecord": "record",
    "Truth": "record",
    "SensorModel": "sensors",
    "TriadErrors": "sensors",
    "grade_names": "sensors",
    "sensor_model": "sensors",
    "ScenarioSpec": "spec",
    "SpecError": "spec",
    "MOTIONS": "spec",
}

__all__ = list(_EXPORTS)


def __getattr__(name):
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'scenarios' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + __all__)
