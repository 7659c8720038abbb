"""Sensor error models and grade presets.

A ``TriadErrors`` describes one triad (gyro or accelerometer), per axis, in SI units:
turn-on bias σ (drawn per run) or a fixed bias, white noise density (ARW rad/√s, VRW m/s/√s; the
per-sample σ at rate f is density·√f), first-order Gauss–Markov bias instability (stationary σ and
correlation time), rate random walk, scale-factor error (fraction), and which axes exist.

Grade presets are typical datasheet figures; verify against the datasheet of your unit before
quoting a result. Sources are named in ``GRADE_SOURCES``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import units as u


def _triple(x) -> tuple[float, float, float]:
    a = np.broadcast_to(np.asarray(x, dtype=float), (3,))
    return (float(a[0]), float(a[1]), float(a[2]))


@dataclass(frozen=True)
class TriadErrors:
    """Errors of one sensor triad, per axis (x, y, z), SI units."""

    bias_sigma: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bias: tuple[float, float, float] | None = None  # fixed bias: overrides the per-run draw
    noise_density: tuple[float, float, float] = (0.0, 0.0, 0.0)
    instability: tuple[float, float, float] = (0.0, 0.0, 0.0)  # Gauss–Markov stationary σ
    correlation_time: tuple[float, float, float] = (3600.0, 3600.0, 3600.0)  # s
    random_walk: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rate random walk, unit/s·/√s
    scale_factor: tuple[float, float, float] = (0.0, 0.0, 0.0)  # fraction
    present: tuple[bool, bool, bool] = (True, True, True)

    def __post_init__(self):
        for name in ("bias_sigma", "noise_density", "instability", "correlation_time", "random_walk", "scale_factor"):
            object.__setattr__(self, name, _triple(getattr(self, name)))
        if self.bias is not None:
            object.__setattr__(self, "bias", _triple(self.bias))
        object.__setattr__(self, "present", tuple(bool(p) for p in np.broadcast_to(self.present, (3,))))

    def prior(self) -> "TriadErrors":
        """The same triad as a noise model of priors only: no fixed (realised) bias, no scale error."""
        return replace(self, bias=None, scale_factor=(0.0, 0.0, 0.0))

    def with_axes(self, present) -> "TriadErrors":
        return replace(self, present=tuple(bool(p) for p in present))


@dataclass(frozen=True)
class SensorModel:
    """Gyro and accelerometer triads of one IMU."""

    name: str
    gyro: TriadErrors
    accel: TriadErrors
    source: str = ""

    def prior(self) -> "SensorModel":
        """What an estimator may know: the grade's densities and bias σ, never a realised error value.

        A spec that fixes a bias (or a scale error) and one that draws it from the same σ give the same
        prior model.
        """
        return replace(self, gyro=self.gyro.prior(), accel=self.accel.prior())

    def to_dict(self) -> dict:
        """JSON-ready description in edge units (°/h, °/√h, mg, m/s/√h)."""
        g, a = self.gyro, self.accel
        return {
            "name": self.name,
            "source": self.source,
            "gyro_bias_sigma_deg_h": u.rad_s_to_deg_h(g.bias_sigma).tolist(),
            "gyro_arw_deg_rt_h": u.rad_rt_s_to_deg_rt_h(g.noise_density).tolist(),
            "gyro_instability_deg_h": u.rad_s_to_deg_h(g.instability).tolist(),
            "gyro_correlation_time_s": list(g.correlation_time),
            "gyro_rrw_deg_h_rt_h": (np.asarray(g.random_walk) / u.deg_h_rt_h_to_rad_s_rt_s(1.0)).tolist(),
            "gyro_scale_ppm": (np.asarray(g.scale_factor) * 1e6).tolist(),
            "gyro_present": list(g.present),
            "accel_bias_sigma_mg": u.m_s2_to_mg(a.bias_sigma).tolist(),
            "accel_vrw_m_s_rt_h": (np.asarray(a.noise_density) * np.sqrt(u.HOUR)).tolist(),
            "accel_present": list(a.present),
        }


def _gyro(bias_deg_h, arw_deg_rt_h, instability_deg_h=0.0, tau_s=3600.0):
    return TriadErrors(
        bias_sigma=u.deg_h_to_rad_s(bias_deg_h),
        noise_density=u.deg_rt_h_to_rad_rt_s(arw_deg_rt_h),
        instability=u.deg_h_to_rad_s(instability_deg_h),
        correlation_time=tau_s,
    )


def _accel(bias_mg, vrw_m_s_rt_h):
    return TriadErrors(bias_sigma=u.mg_to_m_s2(bias_mg), noise_density=u.m_s_rt_h_to_m_s2_rt_s(vrw_m_s_rt_h))


# name: (gyro bias σ °/h, ARW °/√h, accel bias σ mg, VRW m/s/√h)
GRADE_TABLE: dict[str, tuple[float, float, float, float]] = {
    "navigation": (0.0035, 0.002, 0.025, 0.003),
    "fog": (0.05, 0.012, 0.05, 0.07),
    "tactical": (1.0, 0.01, 0.3, 0.03),
    "stim300": (0.5, 0.15, 0.05, 0.07),
    "industrial": (1.5, 0.08, 0.1, 0.025),
    "consumer": (3600.0, 0.8, 20.0, 0.1),
}

GRADE_SOURCES: dict[str, str] = {
    "navigation": "Honeywell HG9900 class (ring-laser): bias 0.0035 deg/h, ARW 0.002 deg/rt-h, accel 25 ug",
    "fog": "KVH 1750 class (fibre-optic): bias 0.05 deg/h, ARW 0.012 deg/rt-h, accel 0.05 mg",
    "tactical": "the suite's standard tactical gyro: HG1700-class turn-on bias 1 deg/h with FOG-class ARW "
    "0.01 deg/rt-h (the issue scenarios); accel 0.3 mg",
    "stim300": "Sensonor STIM300 (MEMS tactical): bias 0.5 deg/h, ARW 0.15 deg/rt-h, accel 0.05 mg",
    "industrial": "Epson M-G370 / ADIS16490 class (industrial MEMS): bias 0.8-1.8 deg/h, ARW 0.06-0.09 deg/rt-h",
    "consumer": "Bosch BMI088 class (consumer MEMS): offset ~1 deg/s (3600 deg/h), ARW ~0.8 deg/rt-h, accel 20 mg",
}

MIXES: dict[str, dict[str, str]] = {
    # the paper's §VI-A separation-of-concerns study
    "nav-heading": {"x": "industrial", "y": "industrial", "z": "navigation"},
    "nav-tilt": {"x": "navigation", "y": "navigation", "z": "industrial"},
}
GRADE_SOURCES["nav-heading"] = "navigation-grade z (heading) gyro with industrial MEMS x/y gyros and accelerometers"
GRADE_SOURCES["nav-tilt"] = "navigation-grade x/y gyros with an industrial MEMS z (heading) gyro and accelerometers"


def _preset(name: str) -> SensorModel:
    b, n, ab, vrw = GRADE_TABLE[name]
    return SensorModel(name=name, gyro=_gyro(b, n), accel=_accel(ab, vrw), source=GRADE_SOURCES[name])


def grade_names() -> list[str]:
    return list(GRADE_TABLE) + list(MIXES)


def parse_axis_mix(text: str) -> dict[str, str]:
    """'xy=industrial,z=navigation' → {'x': 'industrial', 'y': 'industrial', 'z': 'navigation'}."""
    out: dict[str, str] = {}
    for part in text.split(","):
        axes, _, g = part.partition("=")
        axes, g = axes.strip().lower(), g.strip().lower()
        if not g or not axes or set(axes) - set("xyz") or g not in GRADE_TABLE:
            raise ValueError(f"grade mix {text!r}: expected parts like 'xy=industrial,z=navigation' with grades {list(GRADE_TABLE)}")
        for a in axes:
            out[a] = g
    if set(out) != set("xyz"):
        raise ValueError(f"grade mix {text!r} must give a grade to each of x, y and z")
    return out


def sensor_model(grade: str) -> SensorModel:
    """A grade preset by name, a named mix ('nav-heading', 'nav-tilt') or a per-axis mix 'xy=G1,z=G2'.

    In a mix the gyro of each axis comes from its grade; the accelerometers come from the worst
    (highest-noise) grade in the mix.
    """
    key = grade.strip().lower()
    if key in GRADE_TABLE:
        return _preset(key)
    if key in MIXES:
        axes = MIXES[key]
    elif "=" in key:
        axes = parse_axis_mix(key)
    else:
        raise ValueError(f"unknown grade {grade!r}: expected one of {grade_names()} or a mix like 'xy=industrial,z=navigation'")
    parts = [_preset(axes[a]) for a in "xyz"]
    pick = lambda attr: tuple(getattr(p.gyro, attr)[i] for i, p in enumerate(parts))  # noqa: E731
    gyro = TriadErrors(
        bias_sigma=pick("bias_sigma"),
        noise_density=pick("noise_density"),
        instability=pick("instability"),
        correlation_time=pick("correlation_time"),
    )
    worst = max(parts, key=lambda p: p.accel.noise_density[0]).accel
    src = ", ".join(f"{a}: {axes[a]}" for a in "xyz")
    return SensorModel(name=key if key in MIXES else f"mix({src})", gyro=gyro, accel=worst, source=GRADE_SOURCES.get(key, src))


def white_noise_from_samples(x: np.ndarray, dt: float) -> np.ndarray:
    """Noise density per column (unit·√s) from first differences, robust to slow motion and outliers.

    For white noise of per-sample σ, consecutive differences have σ√2; σ = 1.4826·MAD(Δx)/√2 and the
    density is σ·√dt.
    """
    d = np.diff(np.asarray(x, dtype=float), axis=0)
    mad = np.nanmedian(np.abs(d - np.nanmedian(d, axis=0)), axis=0)
    return 1.4826 * mad / np.sqrt(2.0) * np.sqrt(dt)


def sensor_model_from_record(record, gyro_bias_sigma: float, accel_bias_sigma: float, name: str = "from-data") -> SensorModel:
    """A noise model measured from the record itself (ARW and VRW from sample scatter), with the given bias priors."""
    dt = record.dt
    N = np.nan_to_num(white_noise_from_samples(record.gyro, dt), nan=0.0)
    V = np.nan_to_num(white_noise_from_samples(record.accel, dt), nan=0.0)
    gyro = TriadErrors(bias_sigma=gyro_bias_sigma, noise_density=np.maximum(N, 1e-12), present=record.gyro_axes)
    accel = TriadErrors(bias_sigma=accel_bias_sigma, noise_density=np.maximum(V, 1e-12), present=record.accel_axes)
    return SensorModel(name=name, gyro=gyro, accel=accel, source="white noise measured from the log's sample-to-sample scatter")
