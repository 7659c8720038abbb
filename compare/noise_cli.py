"""The ``northbench noise`` and ``northbench plan`` subcommands (argparse setup and handlers).

``add_parsers(subparsers)`` registers both; ``sensor_from_args`` is shared with ``align`` / ``simulate``
for ``--noise FILE``. Bad input raises ``CLIError`` (one line, exit 2 from ``compare.cli.main``).
"""

from __future__ import annotations

import json
from pathlib import Path


def _cli_error(msg: str):
    from .cli import CLIError

    return CLIError(msg)


def load_noise(path):
    """The NoiseModel of a noise file, or a one-line CLIError naming the file and key."""
    from northbench.scenarios import noisefile as nf

    try:
        return nf.load(path)
    except nf.NoiseFileError as e:
        raise _cli_error(str(e)) from None


def cmd_noise(a) -> int:
    from northbench.scenarios import noisefile as nf
    from northbench.scenarios.atomic import atomic_write_text
    from northbench.scenarios.logio import read_log

    from . import noise as nz

    record = read_log(a.log, frame=a.frame, increments=a.increments, gyro_units=a.gyro_units)
    try:
        an = nz.analyse(record, source=a.log)
    except nz.NoiseInputError as e:
        raise _cli_error(str(e)) from None
    out = Path(a.output) if a.output else None
    if out is not None and out.suffix.lower() != ".toml":
        raise _cli_error(f"{out}: expected a noise-file path ending in .toml")
    fig = Path(a.figure) if a.figure else (out.with_suffix(".png") if out else None)
    md = Path(a.summary) if a.summary else (out.with_suffix(".md") if out else None)
    model = nz.to_noise_model(an, name=a.name or (out.stem if out else "measured"))
    # everything computed before anything is written
    if out is not None:
        nf.write(out, model)
    if fig is not None:
        nz.plot(an, fig)
    if md is not None:
        rel = fig.name if fig is not None and fig.parent == md.parent else (str(fig) if fig else None)
        atomic_write_text(md, nz.markdown(an, rel))
    doc = nz.summary(an, noise_file=str(out) if out else None)
    if a.json:
        print(json.dumps(doc))
    else:
        print(nz.markdown(an, None).strip())
        wrote = [str(p) for p in (out, fig, md) if p is not None]
        if wrote:
            print("wrote " + ", ".join(wrote))
    return 0


def sensor_for_plan(a):
    from northbench.scenarios.sensors import sensor_model

    if bool(a.grade) == bool(a.noise):
        raise _cli_error("plan: give --grade NAME or --noise FILE (one of them)")
    if a.noise:
        return load_noise(a.noise).sensor_model()
    try:
        return sensor_model(a.grade)
    except ValueError as e:
        raise _cli_error(f"plan: --grade: {e}") from None


def cmd_plan(a) -> int:
    from . import plan as pl

    if abs(a.latitude) > 89.0:
        raise _cli_error(f"plan: --latitude {a.latitude:g}: within 1 deg of a pole the horizontal Earth rate vanishes")
    sensor = sensor_for_plan(a)
    motions = [m for m in (a.motion or ",".join(pl.DEFAULT_MOTIONS)).split(",") if m.strip()]
    for m in motions:
        try:
            pl.parse_motion(m, a.duration)
        except ValueError as e:
            raise _cli_error(f"plan: --motion: {e}") from None
    plans = pl.plan(sensor, a.latitude, motions, duration_s=a.duration, target_deg=a.target, heading_deg=a.heading,
                    bound_bin_s=a.bound_bin)
    if a.figure:
        pl.figure(plans, a.figure, a.target, f"{sensor.name} at {a.latitude:g} deg latitude")
    if a.json:
        print(json.dumps(pl.to_json(plans, a.latitude, a.target, sensor)))
    else:
        print(f"heading 1-sigma bound, {sensor.name} at {a.latitude:g} deg latitude ({sensor.source})")
        print(pl.table(plans, a.target))
        if a.figure:
            print(f"wrote {a.figure}")
    return 0


def add_parsers(sub) -> None:
    """Register ``noise`` and ``plan`` on an argparse subparsers object."""
    from .cli import _float_in

    n = sub.add_parser("noise", help="Allan deviation of a static log -> noise model (TOML), figure and summary")
    n.add_argument("log", help="static IMU log (.csv or .parquet), the same format as align")
    n.add_argument("-o", "--output", help="noise file to write (.toml); the figure and summary go beside it")
    n.add_argument("--figure", help="Allan-deviation PNG (default: beside -o)")
    n.add_argument("--summary", help="Markdown summary (default: beside -o)")
    n.add_argument("--name", help="name written into the noise file")
    n.add_argument("--frame", help="body frame of the log: FRD (default), RFU or FLU")
    n.add_argument("--increments", action="store_true", help="the log holds delta-angles (rad) and delta-velocities (m/s)")
    n.add_argument("--gyro-units", default="rad/s", choices=["rad/s", "deg/s"], help="units of the gyro columns")
    n.add_argument("--json", action="store_true", help="print one JSON object (gyro, accel, duration_s)")
    n.set_defaults(func=cmd_noise)

    p = sub.add_parser("plan", help="heading 1-sigma against alignment time from the bound, per motion")
    p.add_argument("--grade", help="sensor grade (northbench list grades) or a mix 'xy=G1,z=G2'")
    p.add_argument("--noise", help="noise file (TOML) instead of a grade")
    p.add_argument("--latitude", required=True, type=_float_in(-90, 90, "a latitude in degrees"), help="latitude, deg")
    p.add_argument("--motion", help="comma-separated: static, carousel[:DEG_S], maytag[:2|4], random-yaw[:BANDWIDTH]")
    p.add_argument("--duration", type=_float_in(10, 86400, "a duration in seconds"), default=600.0, help="longest alignment time, s (default 600)")
    p.add_argument("--target", type=_float_in(1e-6, 180, "a heading 1-sigma in degrees"), default=0.1, help="target heading 1-sigma, deg (default 0.1)")
    p.add_argument("--heading", type=_float_in(-360, 360, "a heading in degrees"), default=0.0, help="heading of the unit, deg (matters for mixed grades)")
    p.add_argument("--bound-bin", type=_float_in(0.1, 60, "a bin length in seconds"), help="the bound's bin, s (default duration/600, >= 1)")
    p.add_argument("--figure", help="PNG of the curves")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_plan)
