"""The estimator plug-in contract.

An estimator is a class with explicit keyword hyper-parameters (scikit-learn style), a ``name``, a
``version``, the measurement ``models`` it supports ("spatial", "planar"; docs/design.md, "The two measurement models") and a one-line
``summary``. ``align(record, latitude, sensor, eval_times)`` returns an ``Estimate`` holding, at each
evaluation time: current heading and 1σ, initial heading (first sample) and 1σ, gyro bias and 1σ,
and the wall time spent so far. An online estimator reports what it knew at that time; a batch
estimator solves on the data up to that time. An estimator never sees the truth.

To write one, subclass ``Estimator`` and implement ``_align(problem) -> Estimate`` (use
``EstimateBuilder``). The base class validates the input, resolves the measurement model, times the
call and checks the output.
"""

from __future__ import annotations

import inspect
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from northbench.scenarios.earth import heading_jacobian_body, heading_from_matrix
from northbench.scenarios.record import ImuRecord
from northbench.scenarios.sensors import SensorModel
from northbench.scenarios.geometry import wrap_angle

MODELS = ("spatial", "planar")
# what an estimator is, for the reports' reading: "smoother" (relinearises over the whole record),
# "filter" (recursive, marginalises the past), "analytic" (closed form on window means)
FAMILIES = ("smoother", "filter", "analytic")
# information an estimator may assume beyond the data and the noise model; each has its own bound
# ("static": the platform does not turn — judged against the known-rotation bound)
ASSUMPTIONS = ("static",)
POLE_MARGIN_DEG = 1.0  # within this of a pole the horizontal Earth rate vanishes: heading unobservable


class UnsupportedInput(ValueError):
    """The estimator cannot work on this input (model, axes, latitude, length); the message says why."""


@dataclass
class Problem:
    """What an estimator is given. Angles in rad, times in s on the record clock."""

    record: ImuRecord
    latitude: float
    sensor: SensorModel
    eval_times: np.ndarray
    model: str  # resolved measurement model: "spatial" or "planar"


@dataclass
class Estimate:
    """Estimator output at each evaluation time (rad, rad/s, s)."""

    times: np.ndarray
    heading: np.ndarray
    heading_sigma: np.ndarray
    initial_heading: np.ndarray
    initial_heading_sigma: np.ndarray
    gyro_bias: np.ndarray  # (m, 3)
    gyro_bias_sigma: np.ndarray  # (m, 3)
    wall_time: np.ndarray  # (m,) seconds spent up to this evaluation
    info: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(np.size(self.times))

    def last(self) -> dict[str, Any]:
        """The final evaluation as a dict of floats."""
        return {
            "time": float(self.times[-1]),
            "heading": float(self.heading[-1]),
            "heading_sigma": float(self.heading_sigma[-1]),
            "initial_heading": float(self.initial_heading[-1]),
            "initial_heading_sigma": float(self.initial_heading_sigma[-1]),
            "gyro_bias": [float(x) for x in self.gyro_bias[-1]],
            "gyro_bias_sigma": [float(x) for x in self.gyro_bias_sigma[-1]],
        }


class EstimateBuilder:
    """Collects one row per evaluation time; ``build()`` returns the Estimate."""

    def __init__(self, eval_times, info: dict | None = None):
        self.eval_times = np.asarray(eval_times, dtype=float)
        self.rows: list[tuple] = []
        self.info = dict(info or {})
        self._t0 = time.perf_counter()

    def add(self, heading, heading_sigma, initial_heading, initial_heading_sigma, gyro_bias, gyro_bias_sigma):
        self.rows.append(
            (
                float(heading),
                float(heading_sigma),
                float(initial_heading),
                float(initial_heading_sigma),
                np.asarray(gyro_bias, dtype=float).reshape(3),
                np.asarray(gyro_bias_sigma, dtype=float).reshape(3),
                time.perf_counter() - self._t0,
            )
        )

    def build(self) -> Estimate:
        if len(self.rows) != self.eval_times.size:
            raise RuntimeError(f"estimator produced {len(self.rows)} rows for {self.eval_times.size} evaluation times")
        cols = list(zip(*self.rows)) if self.rows else [[]] * 7
        return Estimate(
            times=self.eval_times.copy(),
            heading=np.asarray(cols[0], dtype=float),
            heading_sigma=np.asarray(cols[1], dtype=float),
            initial_heading=np.asarray(cols[2], dtype=float),
            initial_heading_sigma=np.asarray(cols[3], dtype=float),
            gyro_bias=np.asarray(cols[4], dtype=float).reshape(-1, 3),
            gyro_bias_sigma=np.asarray(cols[5], dtype=float).reshape(-1, 3),
            wall_time=np.asarray(cols[6], dtype=float),
            info=self.info,
        )


def heading_with_sigma(C_nb: np.ndarray, cov_body: np.ndarray) -> tuple[float, float]:
    """Heading (rad) of C_nb and its 1σ from a 3×3 covariance of the body-frame tangent (gtsam Rot3)."""
    j = heading_jacobian_body(C_nb)
    if not np.all(np.isfinite(cov_body)):
        return float(heading_from_matrix(C_nb)), float("inf")
    var = float(j @ cov_body @ j)
    return float(heading_from_matrix(C_nb)), float(np.sqrt(var)) if var > 0 else float("inf")


def resolve_model(record: ImuRecord, model: str) -> str:
    """'auto' → 'planar' when the y gyro is absent (one horizontal gyro), else 'spatial'."""
    if model == "auto":
        gx, gy, gz = record.gyro_axes
        return "planar" if (gx and gz and not gy) else "spatial"
    if model not in MODELS:
        raise UnsupportedInput(f"model must be 'auto', 'spatial' or 'planar', got {model!r}")
    return model


class Estimator:
    """Base class of all estimators (built-in and plug-in)."""

    name: ClassVar[str] = ""
    version: ClassVar[str] = "0"
    models: ClassVar[tuple[str, ...]] = ("spatial",)
    summary: ClassVar[str] = ""
    online: ClassVar[bool] = False
    family: ClassVar[str] = "smoother"
    # accepts an initial heading (hyper-parameters initial_heading_deg, initial_heading_sigma_deg)
    takes_aid: ClassVar[bool] = False
    assumes: ClassVar[tuple[str, ...]] = ()
    # hyper-parameter name → constraint (estimators.params): checked by campaigns and the kit
    param_constraints: ClassVar[dict[str, Any]] = {}
    # scenario tags this estimator is known to fail on, with the reason (the conformance kit and the
    # scenario matrix treat these as declared expected failures): "rotating", "single-gyro", …
    expected_failures: ClassVar[dict[str, str]] = {}

    # --- scikit-learn style parameters -------------------------------------------------------
    @classmethod
    def _param_names(cls) -> list[str]:
        if cls.__init__ is object.__init__:  # no __init__: no hyper-parameters
            return []
        sig = inspect.signature(cls.__init__)
        return [p.name for p in sig.parameters.values() if p.name != "self" and p.kind == p.KEYWORD_ONLY]

    @classmethod
    def check_params(cls, params: dict) -> str | None:
        """The first declared constraint ``params`` violate, as "NAME: expected …, got …"; None if all hold."""
        for k, v in params.items():
            c = cls.param_constraints.get(k)
            if c is not None and not c(v):
                return f"{k}: expected {c.describe()}, got {v!r}"
        return None

    def get_params(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self._param_names()}

    def set_params(self, **params) -> "Estimator":
        names = self._param_names()
        for k, v in params.items():
            if k not in names:
                raise ValueError(f"{self.name}: unknown hyper-parameter {k!r} (known: {', '.join(names)})")
            setattr(self, k, v)
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    # --- the contract --------------------------------------------------------------------------
    def align(self, record: ImuRecord, latitude: float, sensor: SensorModel, eval_times=None) -> Estimate:
        """Estimate heading on ``record`` at ``latitude`` (rad) with ``sensor`` as the noise model.

        eval_times: times (s, record clock) at which to report; default the last sample.
        """
        if record.n < 2:
            raise UnsupportedInput("the record has fewer than 2 samples")
        model = check_input(self, record, latitude)
        t = record.time
        times = np.atleast_1d(np.asarray(t[-1] if eval_times is None else eval_times, dtype=float))
        if times.size == 0 or np.any(np.diff(times) < 0) or times[0] <= t[0] or times[-1] > t[-1] + 1e-9:
            raise UnsupportedInput(f"evaluation times must increase within ({t[0]:.6g}, {t[-1]:.6g}] s")
        # truth firewall: an estimator sees the noise model's priors, never a realised bias or scale error
        problem = Problem(record=record, latitude=float(latitude), sensor=sensor.prior(), eval_times=times, model=model)
        est = self._align(problem)
        return self._checked(est, times)

    def _align(self, problem: Problem) -> Estimate:  # pragma: no cover - abstract
        raise NotImplementedError

    def _checked(self, est: Estimate, times: np.ndarray) -> Estimate:
        m = times.size
        for name in ("heading", "heading_sigma", "initial_heading", "initial_heading_sigma", "wall_time"):
            if np.shape(getattr(est, name)) != (m,):
                raise RuntimeError(f"{self.name}: Estimate.{name} has shape {np.shape(getattr(est, name))}, expected ({m},)")
        for name in ("gyro_bias", "gyro_bias_sigma"):
            if np.shape(getattr(est, name)) != (m, 3):
                raise RuntimeError(f"{self.name}: Estimate.{name} has shape {np.shape(getattr(est, name))}, expected ({m}, 3)")
        est.heading = wrap_angle(est.heading)
        est.initial_heading = wrap_angle(est.initial_heading)
        est.info.setdefault("estimator", self.name)
        est.info.setdefault("version", self.version)
        est.info.setdefault("params", self.get_params())
        return est


def check_input(estimator: "Estimator", record: ImuRecord, latitude: float) -> str:
    """What ``Estimator.align`` checks of a record (or a stream's opening window) and a latitude (rad),
    for every estimator: one-line UnsupportedInput on failure; returns the resolved model."""
    if not np.isfinite(latitude) or abs(latitude) > np.pi / 2:
        raise UnsupportedInput(f"latitude {np.degrees(latitude):.6g} deg outside [-90, 90]")
    if abs(latitude) > np.radians(90.0 - POLE_MARGIN_DEG):
        raise UnsupportedInput(
            f"latitude {np.degrees(latitude):.6g} deg is within {POLE_MARGIN_DEG:g} deg of a pole: the horizontal Earth rate vanishes and heading is unobservable"
        )
    model = resolve_model(record, getattr(estimator, "model", "auto"))
    if model not in estimator.models:
        raise UnsupportedInput(f"estimator {estimator.name!r} supports the {'/'.join(estimator.models)} model(s), not {model!r}")
    axes = record.gyro_axes
    if model == "spatial" and not all(axes):
        raise UnsupportedInput(f"the spatial model needs three gyro axes; this record has {_axes_str(axes)} (try model='planar')")
    if model == "planar" and not (axes[0] and axes[2]):
        raise UnsupportedInput(f"the planar model needs the x (horizontal) and z (yaw) gyros; this record has {_axes_str(axes)}")
    return model


def _axes_str(axes) -> str:
    s = "".join(c for c, a in zip("xyz", axes) if a)
    return f"gyro axes '{s}'" if s else "no gyro axes"
