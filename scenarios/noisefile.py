"""The noise file: one documented TOML schema for an IMU's noise model, per axis, in edge units.

Schema 1 (every figure is a list of three numbers, axes x, y, z of the FRD body frame, so a unit
whose axes differ — a mixed grade — fits; the unit is part of each key's name)::

    schema = 1                          # required
    name = "my-imu"                     # optional, a label
    source = "northbench noise run.csv" # optional, where the figures came from

    [gyro]
    arw_deg_rt_h = [0.01, 0.01, 0.01]            # angle random walk N, °/√h            (required, > 0)
    bias_instability_deg_h = [0.0, 0.0, 0.0]     # bias instability B, °/h: the Allan
                                                 # floor reads √(2 ln2/π)·B ≈ 0.664·B  (required, ≥ 0)
    correlation_time_s = [3600, 3600, 3600]      # correlation time of the bias
                                                 # instability, s (required when any B > 0, > 0)
    rrw_deg_h_rt_h = [0.0, 0.0, 0.0]             # rate random walk K, °/h/√h           (optional, ≥ 0, default 0)
    turn_on_bias_deg_h = [1.0, 1.0, 1.0]         # turn-on bias 1σ (the run-to-run prior), °/h
                                                 # (optional, ≥ 0, default 10)
    scale_ppm = [0, 0, 0]                        # scale-factor error, ppm              (optional, default 0)
    axes = "xyz"                                 # axes present                          (optional, default "xyz")

    [accel]
    vrw_m_s_rt_h = [0.03, 0.03, 0.03]            # velocity random walk, m/s/√h         (required, > 0)
    bias_instability_ug = [0.0, 0.0, 0.0]        # bias instability, µg (1 µg = 9.80665e-6 m/s²)
    correlation_time_s = [3600, 3600, 3600]      # s
    rrw_m_s2_rt_h = [0.0, 0.0, 0.0]              # acceleration random walk, m/s²/√h
    turn_on_bias_ug = [300, 300, 300]            # turn-on bias 1σ, µg (optional, default 1000)
    scale_ppm = [0, 0, 0]
    axes = "xyz"

Mapping to :class:`scenarios.sensors.TriadErrors` (SI): the bias instability is modelled as a first-order
Gauss–Markov bias with the given correlation time and the stationary σ whose Allan-deviation peak
(``GM_PEAK``·σ, at τ ≈ 1.89·T) equals the flicker floor ``FLICKER_FLOOR``·B. So B is what one reads off
an Allan plot, and the same B means the same floor whichever process produced it. The reverse map
(:func:`from_sensor_model`) gives the B of a Gauss–Markov bias by the same rule.

Errors: :class:`NoiseFileError` (a ``ValueError``) with one line naming the file and the key path and
what was expected — unknown keys (a known quantity in other units is named as such), missing
required keys, negative, non-finite or implausible values, lists that are not three numbers.
Writing is atomic (``scenarios.logio.atomic_write_text``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from . import units as u
from .sensors import SensorModel, TriadErrors

SCHEMA = 1
FLICKER_FLOOR = math.sqrt(2.0 * math.log(2.0) / math.pi)  # Allan floor of flicker bias instability B, per unit B


def gm_avar_shape(x):
    """Allan variance of a first-order Gauss–Markov process of unit stationary σ at τ/T = x (dimensionless).

    σ²_A(τ) = σ²·(2/x)·[1 − (3 − 4e^{−x} + e^{−2x})/(2x)]; a series below x = 1e-2 avoids cancellation.
    """
    x = np.asarray(x, dtype=float)
    xs = np.maximum(x, 1e-300)
    big = (2.0 / xs) * (1.0 - (3.0 - 4.0 * np.exp(-xs) + np.exp(-2.0 * xs)) / (2.0 * xs))
    small = 2.0 * xs / 3.0 - xs**2 / 2.0 + 7.0 * xs**3 / 30.0
    return np.where(x < 1e-2, small, big)


def _gm_peak():
    x = np.logspace(-0.5, 1.0, 20001)
    g = gm_avar_shape(x)
    i = int(np.argmax(g))
    return float(np.sqrt(g[i])), float(x[i])


GM_PEAK, GM_PEAK_X = _gm_peak()  # peak Allan deviation of a unit-σ Gauss–Markov bias and its τ/T


def gm_sigma_from_instability(b):
    """Gauss–Markov stationary σ whose Allan peak equals the flicker floor of bias instability b (same unit)."""
    return np.asarray(b, dtype=float) * FLICKER_FLOOR / GM_PEAK


def instability_from_gm_sigma(s):
    """Bias instability B (Allan floor / 0.664) of a Gauss–Markov bias of stationary σ s (same unit)."""
    return np.asarray(s, dtype=float) * GM_PEAK / FLICKER_FLOOR


UG = 1e-6 * u.G0  # m/s² per µg
DEFAULT_GYRO_TURN_ON_DEG_H = 10.0
DEFAULT_ACCEL_TURN_ON_UG = 1000.0


class NoiseFileError(ValueError):
    """A noise file cannot be read or is invalid; the one-line message names the file and key."""


# key → (required, lower bound kind, upper plausibility limit, unit text, SI factor: SI = value · factor)
_RT_H = math.sqrt(u.HOUR)
_GYRO_KEYS = {
    "arw_deg_rt_h": ("required", "pos", 100.0, "deg/rt-h", u.DEG / _RT_H),
    "bias_instability_deg_h": ("required", "nonneg", 1e5, "deg/h", u.DEG / u.HOUR),
    "correlation_time_s": ("if-instability", "pos", 1e7, "s", 1.0),
    "rrw_deg_h_rt_h": ("optional", "nonneg", 1e5, "deg/h/rt-h", u.DEG / u.HOUR / _RT_H),
    "turn_on_bias_deg_h": ("optional", "nonneg", 1e6, "deg/h", u.DEG / u.HOUR),
    "scale_ppm": ("optional", "finite", 1e6, "ppm", 1e-6),
}
_ACCEL_KEYS = {
    "vrw_m_s_rt_h": ("required", "pos", 100.0, "m/s/rt-h", 1.0 / _RT_H),
    "bias_instability_ug": ("required", "nonneg", 1e6, "ug", UG),
    "correlation_time_s": ("if-instability", "pos", 1e7, "s", 1.0),
    "rrw_m_s2_rt_h": ("optional", "nonneg", 100.0, "m/s^2/rt-h", 1.0 / _RT_H),
    "turn_on_bias_ug": ("optional", "nonneg", 1e6, "ug", UG),
    "scale_ppm": ("optional", "finite", 1e6, "ppm", 1e-6),
}
KEYS = {"gyro": _GYRO_KEYS, "accel": _ACCEL_KEYS}
_DEFAULTS = {
    "gyro": {"rrw_deg_h_rt_h": 0.0, "turn_on_bias_deg_h": DEFAULT_GYRO_TURN_ON_DEG_H, "scale_ppm": 0.0, "correlation_time_s": 3600.0},
    "accel": {"rrw_m_s2_rt_h": 0.0, "turn_on_bias_ug": DEFAULT_ACCEL_TURN_ON_UG, "scale_ppm": 0.0, "correlation_time_s": 3600.0},
}
_STEMS = {  # a quantity written in other units: say so
    "gyro": {"arw": "arw_deg_rt_h", "bias_instability": "bias_instability_deg_h", "correlation_time": "correlation_time_s",
             "rrw": "rrw_deg_h_rt_h", "rate_random_walk": "rrw_deg_h_rt_h", "turn_on_bias": "turn_on_bias_deg_h",
             "bias_sigma": "turn_on_bias_deg_h", "scale": "scale_ppm"},
    "accel": {"vrw": "vrw_m_s_rt_h", "bias_instability": "bias_instability_ug", "correlation_time": "correlation_time_s",
              "rrw": "rrw_m_s2_rt_h", "random_walk": "rrw_m_s2_rt_h", "turn_on_bias": "turn_on_bias_ug",
              "bias_sigma": "turn_on_bias_ug", "scale": "scale_ppm"},
}
_TOP = ("schema", "name", "source", "gyro", "accel")


@dataclass(frozen=True)
class NoiseModel:
    """A validated noise file: per-axis figures in the file's edge units (see the module docstring)."""

    gyro: dict  # key → (3,) tuple of floats, every key of _GYRO_KEYS present (defaults filled in)
    accel: dict
    gyro_axes: str = "xyz"
    accel_axes: str = "xyz"
    name: str = "noise-file"
    source: str = ""
    path: str | None = None
    notes: dict = field(default_factory=dict)  # key path → comment written above the key

    def sensor_model(self) -> SensorModel:
        """The equivalent :class:`SensorModel` (SI units; Gauss–Markov bias as described above)."""
        return SensorModel(
            name=self.name,
            gyro=_triad(self.gyro, "gyro", self.gyro_axes),
            accel=_triad(self.accel, "accel", self.accel_axes),
            source=self.source or (f"noise file {self.path}" if self.path else "noise file"),
        )

    def to_toml(self) -> str:
        """The TOML text of this model (schema 1), with each key's unit and meaning as a comment."""
        lines = [
            "# northbench noise model (schema 1): per-axis figures [x, y, z], FRD body frame.",
            "# Units are in the key names; see scenarios/noisefile.py for the schema.",
            f"schema = {SCHEMA}",
            f"name = {_toml_str(self.name)}",
            f"source = {_toml_str(self.source)}",
        ]
        for tri, axes in (("gyro", self.gyro_axes), ("accel", self.accel_axes)):
            lines += ["", f"[{tri}]"]
            vals = getattr(self, tri)
            for k in KEYS[tri]:
                note = self.notes.get(f"{tri}.{k}")
                if note:
                    lines += [f"# {line}" for line in note.splitlines()]
                lines.append(f"{k} = [{', '.join(_num(v) for v in vals[k])}]")
            lines.append(f'axes = "{axes}"')
        return "\n".join(lines) + "\n"


def _num(v: float) -> str:
    return repr(float(f"{float(v):.12g}"))


def _toml_str(s: str) -> str:
    return '"' + str(s).replace("\\", "\\\\").replace('"', '\\"').replace("\n", " ") + '"'


def _triad(vals: dict, tri: str, axes: str) -> TriadErrors:
    keys = KEYS[tri]
    si = {k: np.asarray(vals[k], dtype=float) * keys[k][4] for k in keys}
    if tri == "gyro":
        noise, inst, rw, turn = si["arw_deg_rt_h"], si["bias_instability_deg_h"], si["rrw_deg_h_rt_h"], si["turn_on_bias_deg_h"]
    else:
        noise, inst, rw, turn = si["vrw_m_s_rt_h"], si["bias_instability_ug"], si["rrw_m_s2_rt_h"], si["turn_on_bias_ug"]
    return TriadErrors(
        bias_sigma=turn,
        noise_density=noise,
        instability=gm_sigma_from_instability(inst),
        correlation_time=si["correlation_time_s"],
        random_walk=rw,
        scale_factor=si["scale_ppm"],
        present=tuple(c in axes for c in "xyz"),
    )


def from_sensor_model(model: SensorModel, *, source: str | None = None) -> NoiseModel:
    """A sensor model written in this schema (a Gauss–Markov bias becomes B by the Allan-peak rule)."""

    def tri(e: TriadErrors, name: str) -> dict:
        keys = KEYS[name]
        f = {k: keys[k][4] for k in keys}
        inst = instability_from_gm_sigma(e.instability)
        if name == "gyro":
            raw = {"arw_deg_rt_h": e.noise_density, "bias_instability_deg_h": inst, "rrw_deg_h_rt_h": e.random_walk,
                   "turn_on_bias_deg_h": e.bias_sigma}
        else:
            raw = {"vrw_m_s_rt_h": e.noise_density, "bias_instability_ug": inst, "rrw_m_s2_rt_h": e.random_walk,
                   "turn_on_bias_ug": e.bias_sigma}
        raw["correlation_time_s"] = e.correlation_time
        raw["scale_ppm"] = e.scale_factor
        return {k: tuple(float(x) for x in np.asarray(raw[k], dtype=float) / f[k]) for k in keys}

    axes = lambda p: "".join(c for c, on in zip("xyz", p) if on)  # noqa: E731
    return NoiseModel(tri(model.gyro, "gyro"), tri(model.accel, "accel"), axes(model.gyro.present), axes(model.accel.present),
                      name=model.name, source=source if source is not None else (model.source or model.name))


# ---------------------------------------------------------------------------------------------------
# reading and validation


def _fail(where: str, msg: str) -> NoiseFileError:
    return NoiseFileError(" ".join(f"{where}: {msg}".split()))


def _three(where, key, v, kind, limit, unit) -> tuple[float, float, float]:
    what = {"pos": "> 0", "nonneg": ">= 0", "finite": "finite"}[kind]
    expect = f"three numbers [x, y, z] {what} in {unit}"
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        v = [v, v, v]
    if isinstance(v, str):
        raise _fail(where, f"{key} = {v!r}: a string; expected {expect} (the unit is in the key name, not the value)")
    if not isinstance(v, list) or len(v) != 3:
        raise _fail(where, f"{key}: got {v!r}; expected {expect}")
    out = []
    for i, x in enumerate(v):
        ax = "xyz"[i]
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise _fail(where, f"{key}[{ax}] = {x!r}: not a number; expected {expect}")
        x = float(x)
        if not math.isfinite(x):
            raise _fail(where, f"{key}[{ax}] = {x!r}: missing or not finite; expected {expect}")
        if kind == "pos" and not x > 0:
            raise _fail(where, f"{key}[{ax}] = {x!r}: expected a value > 0 {unit}")
        if kind == "nonneg" and x < 0:
            raise _fail(where, f"{key}[{ax}] = {x!r}: negative; expected a value >= 0 {unit}")
        if abs(x) > limit:
            raise _fail(where, f"{key}[{ax}] = {x!r}: implausibly large for {unit} (limit {limit:g}); wrong units?")
        out.append(x)
    return (out[0], out[1], out[2])


def _check_triad(where: str, tri: str, data) -> tuple[dict, str]:
    if not isinstance(data, dict):
        raise _fail(where, f"[{tri}]: expected a table, got {type(data).__name__}")
    keys = KEYS[tri]
    for k in data:
        if k == "axes":
            continue
        if k not in keys:
            stem = next((s for s in sorted(_STEMS[tri], key=len, reverse=True) if k == s or k.startswith(s + "_")), None)
            if stem is not None:
                right = _STEMS[tri][stem]
                raise _fail(where, f"{tri}.{k}: wrong units or unknown key; expected {tri}.{right} ({keys[right][3]})")
            raise _fail(where, f"{tri}.{k}: unknown key; known keys: {', '.join(list(keys) + ['axes'])}")
    axes = data.get("axes", "xyz")
    if not (isinstance(axes, str) and axes and set(axes) <= set("xyz") and len(set(axes)) == len(axes)):
        raise _fail(where, f"{tri}.axes = {axes!r}: expected the present axes, e.g. 'xyz' or 'xz'")
    vals = {}
    for k, (req, kind, limit, unit, _) in keys.items():
        if k in data:
            vals[k] = _three(where, f"{tri}.{k}", data[k], kind, limit, unit)
        elif req == "required":
            raise _fail(where, f"{tri}.{k}: missing; expected three numbers [x, y, z] in {unit}")
    inst_key = "bias_instability_deg_h" if tri == "gyro" else "bias_instability_ug"
    if "correlation_time_s" not in vals and any(x > 0 for x in vals[inst_key]):
        raise _fail(where, f"{tri}.correlation_time_s: missing; expected three correlation times > 0 s when {tri}.{inst_key} is not zero")
    for k, d in _DEFAULTS[tri].items():
        vals.setdefault(k, (d, d, d))
    return vals, "".join(c for c in "xyz" if c in axes)


def from_mapping(data, where: str = "noise file") -> NoiseModel:
    """Validate a parsed noise file (dict); NoiseFileError names the key path of anything wrong."""
    if not isinstance(data, dict):
        raise _fail(where, f"expected a table of noise-model keys, got {type(data).__name__}")
    for k in data:
        if k not in _TOP:
            raise _fail(where, f"{k}: unknown key; expected {', '.join(_TOP)}")
    if "schema" not in data:
        raise _fail(where, f"schema: missing; expected schema = {SCHEMA}")
    if data["schema"] != SCHEMA or isinstance(data["schema"], bool):
        raise _fail(where, f"schema = {data['schema']!r}: expected {SCHEMA}")
    for k in ("name", "source"):
        if k in data and not isinstance(data[k], str):
            raise _fail(where, f"{k}: expected a string")
    for tri in ("gyro", "accel"):
        if tri not in data:
            raise _fail(where, f"[{tri}]: missing table; expected the {tri} figures")
    g, ga = _check_triad(where, "gyro", data["gyro"])
    a, aa = _check_triad(where, "accel", data["accel"])
    return NoiseModel(g, a, ga, aa, name=data.get("name", "noise-file") or "noise-file", source=data.get("source", ""))


def load(path) -> NoiseModel:
    """Read and validate a noise file (TOML, schema 1)."""
    import tomllib  # only where a file is read: align and the CLI import this module for its names

    p = os.fspath(path)
    try:
        with open(p, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise _fail(p, "file not found; expected a noise file (TOML, schema 1)") from None
    except IsADirectoryError:
        raise _fail(p, "is a directory; expected a noise file (TOML, schema 1)") from None
    except tomllib.TOMLDecodeError as e:
        raise _fail(p, f"not valid TOML ({e}); expected a noise file (schema 1)") from None
    except UnicodeDecodeError:
        raise _fail(p, "not UTF-8 text; expected a noise file (TOML, schema 1)") from None
    m = from_mapping(data, where=p)
    return NoiseModel(m.gyro, m.accel, m.gyro_axes, m.accel_axes, name=m.name, source=m.source or f"noise file {p}", path=p)


def load_sensor_model(path) -> SensorModel:
    """The :class:`SensorModel` of a noise file."""
    return load(path).sensor_model()


def write(path, model: NoiseModel) -> None:
    """Write ``model`` to ``path`` atomically; the text reads back to the same figures."""
    import tomllib

    from .logio import atomic_write_text

    text = model.to_toml()
    from_mapping(tomllib.loads(text), where=os.fspath(path))  # never write what cannot be read back
    atomic_write_text(path, text)
