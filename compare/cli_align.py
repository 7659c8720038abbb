"""``northbench align``: the heading of an IMU log, with its 1σ and the noise model it assumed.

The log is read and checked by scenarios.logio; the noise model comes from ``--noise``, ``--grade`` or
the log itself (white noise measured, default bias priors). Refusals are one-line ``CLIError``s
(compare.cli prints them, exit status 2).
"""

from __future__ import annotations

import json
import sys

import numpy as np

from .cli import _POLE, DEFAULT_GYRO_BIAS_PRIOR_DEG_H, MAX_LATITUDE_DEG, CLIError

# the command line calls a heading whose 1σ is beyond this "not observable from these data": a user's
# threshold, below the estimators' own (scenarios.geometry.UNOBSERVABLE_ABOVE_DEG, where a σ is
# reported as that of a uniform heading)
UNOBSERVABLE_DEG = 30.0

DEFAULT_ACCEL_BIAS_PRIOR_MG = 1.0


def _align_sensor(a, record):
    from northbench.scenarios import units as u
    from northbench.scenarios.sensors import SensorModel, TriadErrors, sensor_model, sensor_model_from_record

    if getattr(a, "noise", None):
        if a.grade:
            raise CLIError("align: give --grade or --noise, not both")
        from .noise_cli import load_noise

        m = load_noise(a.noise).sensor_model()
        import dataclasses

        gyro = m.gyro if a.gyro_bias_sigma is None else dataclasses.replace(m.gyro, bias_sigma=u.deg_h_to_rad_s(a.gyro_bias_sigma))
        if a.gyro_arw is not None:
            gyro = dataclasses.replace(gyro, noise_density=u.deg_rt_h_to_rad_rt_s(a.gyro_arw))
        return SensorModel(m.name, dataclasses.replace(gyro, present=record.gyro_axes),
                           dataclasses.replace(m.accel, present=record.accel_axes), m.source)

    if a.grade and (a.gyro_arw is not None or a.gyro_bias_sigma is not None):
        raise CLIError("align: give --grade or --gyro-arw/--gyro-bias-sigma, not both")
    if a.grade:
        try:
            base = sensor_model(a.grade)
        except ValueError as e:
            raise CLIError(f"align: --grade: {e}") from None
        import dataclasses

        return SensorModel(
            base.name,
            dataclasses.replace(base.gyro, present=record.gyro_axes),
            dataclasses.replace(base.accel, present=record.accel_axes),
            base.source,
        )
    bias = a.gyro_bias_sigma if a.gyro_bias_sigma is not None else DEFAULT_GYRO_BIAS_PRIOR_DEG_H
    m = sensor_model_from_record(record, u.deg_h_to_rad_s(bias), u.mg_to_m_s2(DEFAULT_ACCEL_BIAS_PRIOR_MG))
    if a.gyro_arw is not None:
        m = SensorModel(m.name, TriadErrors(**{**m.gyro.__dict__, "noise_density": u.deg_rt_h_to_rad_rt_s(a.gyro_arw)}), m.accel, m.source)
    return m


def align_estimator(a):
    """(name, estimator) from align's options: --latitude checked, --estimator, --bin, --compensation."""
    from northbench.estimators import registry

    if abs(a.latitude) > MAX_LATITUDE_DEG:
        raise CLIError(f"align: --latitude {a.latitude:g}: {_POLE}; expected |latitude| <= {MAX_LATITUDE_DEG:g} deg")
    params = {}
    if a.bin is not None:
        params["bin_s"] = a.bin
    if a.compensation is not None:
        params["compensation"] = a.compensation
    name = a.estimator or registry.DEFAULT
    est = registry.make(name, **params)
    if "bin_s" in est.get_params() and a.bin is not None and not (0.01 <= a.bin <= 60):
        raise CLIError(f"align: --bin {a.bin:g}: expected a bin length in [0.01, 60] s")
    return name, est


def align_command(a) -> int:
    from northbench.estimators.base import UnsupportedInput
    from northbench.estimators.deadline import DeadlineExceeded, expected_seconds, run_deadline
    from northbench.scenarios import plausibility
    from northbench.scenarios.logio import read_log

    name, est = align_estimator(a)
    record = read_log(
        a.log, frame=a.frame, increments=a.increments, gyro_units=a.gyro_units,
        time_units=a.time_units, allow_long=a.allow_long, on_warning=_warn,
    )
    bin_s = est.get_params().get("bin_s", 0.0) or 0.0
    if record.duration < max(bin_s, 2 * record.dt):
        raise CLIError(f"{a.log}: the log spans {record.duration:.3g} s, shorter than one bin of {bin_s:g} s")
    sensor = _align_sensor(a, record)
    if a.grade or a.gyro_bias_sigma is not None:  # a stated bias bound: the gyros must show the Earth rate
        for f in plausibility.check_earth_rate(record.time, record.gyro, record.gyro_axes, sensor.gyro.bias_sigma, sensor.gyro.noise_density):
            raise CLIError(f"{a.log}: {f.message}")
    budget = expected_seconds(record.n, record.duration, bin_s)
    try:
        with run_deadline(budget, f"{a.log}: {name} on {record.n} samples over {record.duration:.6g} s"):
            e = est.align(record, np.radians(a.latitude), sensor)
    except UnsupportedInput as err:
        raise CLIError(f"{a.log}: {name}: {err}") from None
    except DeadlineExceeded as err:
        raise CLIError(str(err)) from None
    model_err = _zeroth_order_term(a, est, record, bin_s, float(np.degrees(e.last()["initial_heading_sigma"])))
    res = result_document(a, name, est, e.last(), sensor, model_err, "motion_detected_rad" in e.info)
    if a.json:
        print(json.dumps(res))
    else:
        print_text(a.log, res)
    return 0


def result_document(a, name: str, est, last: dict, sensor, model_err: float, static_refused: bool = False,
                    measured_on: str = "the log") -> dict:
    """The answer of ``align`` as a JSON-able dict (degrees, deg/h); ``last`` as ``Estimate.last()``.

    model_err (deg): a known model error, added to the σ root-sum-square; static_refused: a static-only
    estimator saw the platform turn; measured_on: what a measured noise model was measured on."""
    from northbench.estimators import registry
    from northbench.scenarios import units as u

    deg = np.degrees
    sig0, sig = deg(last["initial_heading_sigma"]), deg(last["heading_sigma"])
    if model_err:  # a known model error: in the sigma, root-sum-square
        sig0, sig = float(np.hypot(sig0, model_err)), float(np.hypot(sig, model_err))
    observable = bool(np.isfinite(sig0) and sig0 <= UNOBSERVABLE_DEG)
    if observable:
        msg = "heading determined from the Earth rate"
    elif static_refused:  # a static-only estimator on a turning log: rotating more will not help
        msg = (
            f"heading is not observable by {name} (1-sigma {sig0:.3g} deg > {UNOBSERVABLE_DEG:g} deg): it assumes a "
            f"static platform and this log turns; use an estimator that models the rotation (--estimator {registry.DEFAULT})"
        )
    else:
        msg = (
            f"heading is not observable from these data (1-sigma {sig0:.3g} deg > {UNOBSERVABLE_DEG:g} deg): "
            "the gyros cannot separate the Earth rate from their bias; a longer record, rotation (carousel/maytag) "
            "or a better gyro would help"
        )
    return {
        "estimator": name,
        "heading_deg": float(deg(last["heading"])),
        "heading_sigma_deg": _finite_or_none(sig),
        "initial_heading_deg": float(deg(last["initial_heading"])),
        "initial_heading_sigma_deg": _finite_or_none(sig0),
        "gyro_bias_deg_h": [float(x) for x in u.rad_s_to_deg_h(last["gyro_bias"])],
        "gyro_bias_sigma_deg_h": [_finite_or_none(x) for x in u.rad_s_to_deg_h(last["gyro_bias_sigma"])],
        "time_s": last["time"],
        "latitude_deg": a.latitude,
        "observable": observable,
        "message": msg,
        "params": {k: v for k, v in est.get_params().items()},
        "sensor": sensor.name,
        "noise_model": _noise_model_doc(a, sensor, measured_on),
        "model_error_deg": model_err,
    }


def print_text(source: str, res: dict) -> None:
    """The answer of ``align`` for a person."""
    b = ", ".join(f"{x:.4g}" for x in res["gyro_bias_deg_h"])
    bs = ", ".join("n/a" if x is None else f"{x:.3g}" for x in res["gyro_bias_sigma_deg_h"])
    sig = res["heading_sigma_deg"] if res["heading_sigma_deg"] is not None else float("inf")
    sig0 = res["initial_heading_sigma_deg"] if res["initial_heading_sigma_deg"] is not None else float("inf")
    print(f"{source}: {res['estimator']}, t = {res['time_s']:.6g} s")
    print(f"  heading          {res['heading_deg']:9.4f} deg  (1-sigma {sig:.4g} deg)")
    print(f"  initial heading  {res['initial_heading_deg']:9.4f} deg  (1-sigma {sig0:.4g} deg)")
    print(f"  gyro bias        [{b}] deg/h  (1-sigma [{bs}])")
    print(f"  {res['message']}", flush=True)


def _zeroth_order_term(a, est, record, bin_s: float, sigma_deg: float) -> float:
    """The zeroth-order integration term (deg, closed form) of a zeroth-order run; refused where it dominates."""
    if est.get_params().get("compensation") != "zeroth" or not bin_s:
        return 0.0
    from northbench.estimators.preintegration import zeroth_order_heading_error

    err, rate = (float(np.degrees(x)) for x in zeroth_order_heading_error(record, bin_s, np.radians(a.latitude)))
    if np.isfinite(sigma_deg) and err > sigma_deg:
        b_max = 2.0 * sigma_deg / rate if rate > 0 else float("inf")
        raise CLIError(
            f"{a.log}: --compensation zeroth with {bin_s:g}-s bins on a platform turning at {rate:.3g} deg/s (RMS over the bins): "
            f"the zeroth-order Earth-rate term shifts the heading by about {err:.3g} deg (turn rate x bin / 2), more than the "
            f"{sigma_deg:.3g} deg 1-sigma of the data; use --compensation exact, or bins of at most {b_max:.3g} s"
        )
    return err


def _warn(msg: str) -> None:
    print(f"northbench: warning: {' '.join(str(msg).split())}", file=sys.stderr, flush=True)


def _noise_model_doc(a, sensor, measured_on: str = "the log") -> dict:
    """Which noise model align used and where it came from (edge units, scenarios/noisefile.py schema);
    ``measured_on``: the data the white noise was measured on when neither --noise nor --grade is given."""
    from northbench.scenarios.noisefile import from_sensor_model

    if getattr(a, "noise", None):
        origin = f"noise file {a.noise}"
    elif a.grade:
        origin = f"grade {a.grade}"
    else:
        origin = f"white noise measured from {measured_on}; default bias priors"
    if a.gyro_arw is not None or a.gyro_bias_sigma is not None:
        origin += " with --gyro-arw/--gyro-bias-sigma overrides"
    nm = from_sensor_model(sensor)
    return {"name": sensor.name, "from": origin, "source": sensor.source,
            "gyro": {k: list(v) for k, v in nm.gyro.items()}, "accel": {k: list(v) for k, v in nm.accel.items()}}


def _finite_or_none(x):
    x = float(x)
    return x if np.isfinite(x) else None
