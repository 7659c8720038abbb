"""Scenario generator, Earth and IMU models, IMU log I/O and the Cramér–Rao bound."""

from .generator import generate, seed_sequence
from .record import ImuRecord, Truth
from .sensors import SensorModel, TriadErrors, grade_names, sensor_model
from .spec import MOTIONS, ScenarioSpec, SpecError

__all__ = [
    "generate",
    "seed_sequence",
    "ImuRecord",
    "Truth",
    "SensorModel",
    "TriadErrors",
    "grade_names",
    "sensor_model",
    "ScenarioSpec",
    "SpecError",
    "MOTIONS",
]
