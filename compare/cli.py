"""The ``northbench`` command line: simulate, align (compare.cli_align), list, run, report.

Errors anywhere: one line on stderr, exit status 2, no traceback (``--debug`` shows it).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from . import allocator

EXIT_USAGE = 2
DEFAULT_GYRO_BIAS_PRIOR_DEG_H = 10.0
MAX_LATITUDE_DEG = 89.0  # align and simulate: nearer a pole the horizontal Earth rate is too small for a heading
_POLE = "within 1 deg of a pole the horizontal Earth rate (cos latitude) vanishes and heading is unobservable"
_SIM_FLAGS = {
    "motion": "--motion",
    "yaw_rate_deg_s": "--yaw-rate",
    "bandwidth": "--bandwidth",
    "tilt_deg": "--tilt",
    "grade": "--grade",
    "latitude_deg": "--latitude",
    "heading_deg": "--heading",
    "duration_s": "--duration",
    "rate_hz": "--rate-hz",
    "gyro_axes": "--gyro-axes",
}


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


class _Formatter(argparse.HelpFormatter):
    """argparse's help layout at the terminal's width, found without importing shutil (argparse imports
    it, and bz2 and lzma with it, for every parser it builds: ~5 ms of every command's start)."""

    def __init__(self, prog, indent_increment=2, max_help_position=24, width=None):
        super().__init__(prog, indent_increment, max_help_position, width if width is not None else _terminal_columns() - 2)


def _terminal_columns() -> int:
    """shutil.get_terminal_size().columns: $COLUMNS, else the terminal of stdout, else 80."""
    try:
        columns = int(os.environ.get("COLUMNS", "0"))
    except ValueError:
        columns = 0
    if columns <= 0:
        try:
            columns = os.get_terminal_size(sys.__stdout__.fileno()).columns
        except (AttributeError, ValueError, OSError):
            columns = 0
    return columns if columns > 0 else 80


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _Formatter)
        super().__init__(*args, **kwargs)

    def error(self, message):  # one line, exit 2 (argparse prints a multi-line usage otherwise)
        raise CLIError(f"{self.prog}: {message} (see '{self.prog} --help')")


def _float_in(lo, hi, what):
    def conv(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {s!r}") from None
        if not (np.isfinite(v) and lo <= v <= hi):
            raise argparse.ArgumentTypeError(f"expected {what} in [{lo:g}, {hi:g}], got {s}")
        return v

    return conv


# ---------------------------------------------------------------------------------------------------
def cmd_simulate(a) -> int:
    from northbench.scenarios import ScenarioSpec, generate
    from northbench.scenarios.logwrite import write_log
    from northbench.scenarios.spec import SpecError

    from .truthfile import truth_document, truth_path, write_truth

    data: dict = {}
    if a.spec:
        data.update(_read_toml(a.spec).get("scenario", None) or _read_toml(a.spec))
    flags = {
        "motion": a.motion,
        "yaw_rate_deg_s": a.yaw_rate,
        "bandwidth": a.bandwidth,
        "tilt_deg": a.tilt,
        "grade": a.grade,
        "latitude_deg": a.latitude,
        "heading_deg": a.heading,
        "duration_s": a.duration,
        "rate_hz": a.rate_hz,
        "gyro_axes": a.gyro_axes,
        "noise_file": getattr(a, "noise", None),
    }
    data.update({k: v for k, v in flags.items() if v is not None})
    where = a.spec or "simulate"
    given = {k for k, v in flags.items() if v is not None}
    try:
        spec = ScenarioSpec.from_mapping(data, where=where)
    except SpecError as e:  # name the flag the user typed, not the spec key it fills
        msg = str(e)
        for k in given:
            msg = msg.replace(f"{where}.{k}:", f"simulate: {_SIM_FLAGS[k]}:")
        raise CLIError(msg) from None
    if abs(spec.latitude_deg) > MAX_LATITUDE_DEG:
        src = "--latitude" if "latitude_deg" in given else f"{where}: latitude_deg"
        raise CLIError(
            f"simulate: {src} {spec.latitude_deg:g}: {_POLE}; expected |latitude| <= {MAX_LATITUDE_DEG:g} deg"
        )
    stream = a.output == "-"
    out = Path(a.output)
    if a.speed is not None and not a.realtime:
        raise CLIError("simulate: --speed needs --realtime (the pace of the rows written)")
    if not stream:
        if out.suffix.lower() not in (".csv", ".parquet", ".pq"):
            raise CLIError(f"{out}: expected an output path ending in .csv or .parquet, or - for CSV on stdout")
        if a.realtime and out.suffix.lower() != ".csv":
            raise CLIError(f"{out}: --realtime writes CSV as it goes; expected an output path ending in .csv, or -o - (stdout)")
        if not out.resolve().parent.is_dir():  # before minutes of simulation, not after
            raise CLIError(f"{out}: the directory {out.parent} does not exist; create it or choose another output path")
    truth_out = Path(a.truth) if a.truth else (None if stream else truth_path(out))
    if a.truth and not truth_out.resolve().parent.is_dir():
        raise CLIError(f"--truth {truth_out}: the directory {truth_out.parent} does not exist; create it or choose another path")
    if not (stream or a.realtime):
        record, truth = generate(spec, a.seed)
        doc = truth_document(truth, a.seed)  # everything computed before anything is written
        write_log(record, out, frame=a.frame, increments=a.increments)
        write_truth(out, doc, truth_out)
        if not a.quiet:
            print(f"wrote {out} ({record.n} samples, {record.duration:g} s at {spec.rate_hz:g} Hz) and {truth_out}; {_heading_note(doc)}")
        return 0
    return _simulate_stream(a, spec, out if not stream else None, truth_out)


def _heading_note(doc: dict) -> str:
    c0 = doc["crlb_heading_deg"]
    return f"heading {doc['heading0_deg']:.3f} deg, bound {('%.4f deg' % c0) if c0 is not None else 'unobservable'}"


SIM_BATCH_S = 0.02  # --realtime: rows are flushed at most this long (wall time) after they are due
SIM_MIN_SLEEP_S = 0.005  # ... and no more often than this (a batch per row would cost more than it writes)
SIM_BATCH_ROWS = 100_000  # rows formatted at once


def _simulate_stream(a, spec, out: Path | None, truth_out: Path | None) -> int:
    """``simulate -o -`` (CSV on stdout) and ``--realtime`` (rows paced to wall time, to stdout or
    appended to a file): write_log's CSV, header first, flushed as it goes. A reader that goes away
    (BrokenPipeError on stdout) ends it quietly, exit status 0."""
    import time

    from northbench.scenarios import generate
    from northbench.scenarios.logwrite import CSV_HEADER, csv_rows

    from .truthfile import truth_document, write_truth

    if out is None:
        raw = sys.stdout.buffer

        def emit(text: str) -> None:
            raw.write(text.encode("utf-8"))

        flush = raw.flush
    else:
        try:
            fh = open(out, "w", encoding="utf-8", newline="")  # noqa: SIM115 - closed below
        except OSError as e:
            raise CLIError(f"{out}: cannot write ({e.strerror or type(e).__name__}); expected a writable output path") from None
        emit, flush = fh.write, fh.flush
    try:
        if a.realtime:  # the header at once: a follower started now sees the stream begin
            emit(CSV_HEADER)
            flush()
        record, truth = generate(spec, a.seed)
        doc = truth_document(truth, a.seed)
        rows = csv_rows(record, frame=a.frame, increments=a.increments, path=out or "-")
        if truth_out is not None:
            write_truth(out, doc, truth_out)
        if not a.realtime:
            emit(CSV_HEADER)
            for i in range(0, record.n, SIM_BATCH_ROWS):
                emit(rows(i, min(record.n, i + SIM_BATCH_ROWS)))
            flush()
        else:
            speed = a.speed if a.speed is not None else 1.0
            t = record.time
            start, i = time.monotonic(), 0
            while i < record.n:
                due = t[0] + (time.monotonic() - start) * speed  # the sample time reached on the wall clock
                j = int(np.searchsorted(t, due, side="right"))
                if j > i:
                    j = min(j, i + SIM_BATCH_ROWS)
                    emit(rows(i, j))
                    flush()
                    i = j
                    continue
                time.sleep(min(SIM_BATCH_S, max(SIM_MIN_SLEEP_S, (t[i] - due) / speed)))
    except BrokenPipeError:  # the reader left (align --follow --until-sigma): not an error of ours
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())  # the interpreter's last flush must not fail again
            os.close(devnull)
        except (OSError, ValueError):
            pass
        return 0
    finally:
        if out is not None:
            fh.close()
    if not a.quiet:
        where = str(out) if out is not None else "stdout"
        also = f" and {truth_out}" if truth_out is not None else ""
        print(
            f"wrote {where} ({record.n} samples, {record.duration:g} s at {spec.rate_hz:g} Hz){also}; {_heading_note(doc)}",
            file=sys.stderr if out is None else sys.stdout,
        )
    return 0


def _read_toml(path) -> dict:
    import tomllib

    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise CLIError(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as e:
        raise CLIError(f"{path}: not valid TOML ({e})") from None


# ---------------------------------------------------------------------------------------------------
def cmd_align(a) -> int:
    if (a.log is None) == (a.follow is None):
        raise CLIError("align: give a log file, or --follow SOURCE for a live stream, not both" if a.log else "align: expected a log file, or --follow SOURCE ('-' for stdin)")
    if a.follow is not None:
        from .cli_follow import follow_command

        return follow_command(a)
    from .cli_align import align_command

    return align_command(a)


# ---------------------------------------------------------------------------------------------------
def cmd_list(a) -> int:
    what = a.what
    if what in ("estimators", "all"):
        from northbench.estimators import registry

        print("estimators:")
        rows = []
        for name in registry.names():
            try:
                d = registry.describe(name)  # from the source: listing imports no estimator
                rows.append((name, d["version"], "/".join(d["models"]), d["summary"]))
            except Exception as e:  # a broken plug-in must not break the listing
                rows.append((name, "?", "?", f"(cannot load: {e})"))
        w = max(len(r[0]) for r in rows)
        for r in rows:
            print(f"  {r[0]:<{w}}  {r[1]:<6} {r[2]:<15} {r[3]}")
        for name, ref in registry.conflicts().items():
            print(f"  (ignored: the plug-in entry point {name} = {ref!r} has a built-in's name)")
    if what in ("grades", "all"):
        from northbench.scenarios.sensors import GRADE_SOURCES, grade_names

        print("grades:")
        from northbench.scenarios.noisefile import from_sensor_model
        from northbench.scenarios.sensors import sensor_model

        def _fig(v):
            return "[" + ", ".join(f"{x:.4g}" for x in v) + "]" if len(set(v)) > 1 else f"{v[0]:.4g}"

        for g in grade_names():
            print(f"  {g:<12} {GRADE_SOURCES.get(g, '')}")
            nm = from_sensor_model(sensor_model(g))
            print("  " + " " * 12 + " noise file: " + ", ".join(f"gyro.{k} = {_fig(nm.gyro[k])}" for k in
                  ("arw_deg_rt_h", "bias_instability_deg_h", "rrw_deg_h_rt_h", "turn_on_bias_deg_h"))
                  + "; " + ", ".join(f"accel.{k} = {_fig(nm.accel[k])}" for k in ("vrw_m_s_rt_h", "turn_on_bias_ug")))
    if what in ("scenarios", "motions", "all"):
        from northbench.scenarios import MOTIONS

        print("scenario families (motions): " + ", ".join(MOTIONS))
    if what in ("campaigns", "reports", "all"):
        from .specs import all_specs

        specs = all_specs()
        for kind, cmd in (("report", "northbench report NAME"), ("campaign", "northbench run NAME")):
            if what in (kind + "s", "all"):
                found = [s for s in specs.values() if s.kind == kind]
                if not found:
                    print(f"{kind}s: none found")
                    continue
                print(f"{kind}s ({cmd}):")
                for s in found:
                    print(f"  {s.name:<12} {s.origin:<9} {_shown(s.path)}")
    return 0


def _shown(p: Path) -> str:
    """A path relative to the current directory when it is below it."""
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


def cmd_run(a) -> int:
    from .runner import run_command

    return run_command(a)


def cmd_store(a) -> int:
    from .store import DEFAULT_RESULTS, NAME_RE, ResultsStore

    root = Path(a.results or DEFAULT_RESULTS)
    if not root.is_dir():
        raise CLIError(f"--results {root}: no results store there")
    names = a.campaigns or sorted(d.name for d in root.iterdir() if d.is_dir() and NAME_RE.match(d.name))
    for n in names:
        if not NAME_RE.match(n) or not (root / n).is_dir():
            raise CLIError(f"{root / n}: no such campaign in the store")
    for n in names:
        runs, merged = ResultsStore(root, n).compact()
        print(f"{root / n}: {runs} run(s) in compacted.pq ({merged} file(s) merged)")
    return 0


def cmd_report(a) -> int:
    if a.audit is not None:
        from .audit import audit_command

        return audit_command(a)
    from .report import report_command

    return report_command(a)


# ---------------------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="northbench", description="Gyrocompassing comparison suite: filters against smoothers, judged by the Cramér–Rao bound.")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    from .version import suite_version

    p.add_argument("--version", action="version", version=f"northbench {suite_version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    s = sub.add_parser("simulate", help="simulate an IMU log and its truth (LOG.truth.json)")
    s.add_argument("-o", "--output", required=True, help="output log path (.csv or .parquet), or - for CSV on stdout (no truth file unless --truth)")
    s.add_argument("--truth", metavar="PATH", help="write the truth JSON to PATH (default: LOG.truth.json beside the log; none with -o -)")
    s.add_argument("--realtime", action="store_true", help="write the rows paced to wall-clock time (sample time / --speed), flushed as they go: a live source for align --follow")
    s.add_argument("--speed", type=_float_in(1e-3, 1e6, "a speed factor"), help="with --realtime: seconds of data written per second of wall time (default 1)")
    s.add_argument("--spec", help="scenario spec TOML (a [scenario] table or top-level keys); flags override it")
    s.add_argument("--motion", help="static, carousel, maytag, random-yaw, profile or sway")
    s.add_argument("--yaw-rate", type=float, help="carousel yaw rate, deg/s")
    s.add_argument("--bandwidth", type=float, help="random-yaw bandwidth parameter 0..10")
    s.add_argument("--tilt", type=float, help="random tilt RMS amplitude, deg")
    s.add_argument("--grade", help="sensor grade (northbench list grades) or a mix 'xy=G1,z=G2'")
    s.add_argument("--latitude", type=float, help="latitude, deg")
    s.add_argument("--heading", type=float, help="initial heading, deg clockwise from north (default: random)")
    s.add_argument("--duration", type=float, help="duration, s")
    s.add_argument("--rate-hz", type=float, help="sample rate, Hz")
    s.add_argument("--gyro-axes", help="present gyro axes, e.g. xyz or xz (the paper's single horizontal gyro)")
    s.add_argument("--noise", help="noise file (TOML, from northbench noise) for the sensor errors instead of the grade's")
    s.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    s.add_argument("--frame", default="FRD", help="body frame of the written log: FRD, RFU or FLU")
    s.add_argument("--increments", action="store_true", help="write delta-angle / delta-velocity increments")
    s.add_argument("-q", "--quiet", action="store_true")
    s.set_defaults(func=cmd_simulate)

    al = sub.add_parser("align", help="align (find heading) on an IMU log")
    al.add_argument("log", nargs="?", help="IMU log (.csv or .parquet): time, gyro_x..z (rad/s), accel_x..z (m/s^2)")
    al.add_argument("--latitude", required=True, type=_float_in(-90, 90, "a latitude in degrees"), help="latitude, deg")
    al.add_argument("--estimator", help="estimator name (northbench list estimators); default isam2")
    al.add_argument("--bin", type=_float_in(0.01, 60, "a bin length in seconds"), help="preintegral bin length, s")
    al.add_argument("--compensation", choices=["exact", "zeroth"], help="Earth-rate compensation")
    al.add_argument("--frame", help="body frame of the log: FRD (default), RFU or FLU; stating it accepts gravity the frame does not expect (a unit mounted upside down) with a warning")
    al.add_argument("--increments", action="store_true", help="the log holds delta-angles (rad) and delta-velocities (m/s)")
    al.add_argument("--gyro-units", default="rad/s", choices=["rad/s", "deg/s"], help="units of the gyro columns")
    al.add_argument("--time-units", choices=["s", "ms", "us", "ns"], help="units of the time column (default s; giving s explicitly accepts a rate below 0.5 Hz)")
    al.add_argument("--allow-long", action="store_true", help="accept a record longer than one day")
    al.add_argument("--grade", help="sensor grade for the noise model (default: noise measured from the log)")
    al.add_argument("--gyro-arw", type=_float_in(0, 1e3, "an angle random walk in deg/rt-h"), help="gyro ARW, deg/rt-h")
    al.add_argument("--gyro-bias-sigma", type=_float_in(0, 1e6, "a bias sigma in deg/h"), help=f"gyro turn-on bias prior 1-sigma, deg/h (default {DEFAULT_GYRO_BIAS_PRIOR_DEG_H:g})")
    al.add_argument("--noise", help="noise file (TOML, from northbench noise) for the noise model")
    al.add_argument("--json", action="store_true", help="print one JSON object")
    lv = al.add_argument_group("live (--follow)")
    lv.add_argument("--follow", metavar="SOURCE", help="align live on a CSV stream: '-' (stdin) or a file still being written (tailed)")
    lv.add_argument("--every", type=_float_in(0.01, 86400, "an interval in seconds"), default=10.0, help="seconds of data between status lines (default 10)")
    lv.add_argument("--until-sigma", type=_float_in(0, 180, "a heading 1-sigma in degrees"), metavar="DEG", help="stop and print the final JSON as soon as the heading 1-sigma reaches DEG")
    lv.add_argument("--json-lines", action="store_true", help="one JSON object per update (the keys of --json; time_s the data time)")
    lv.add_argument("--warmup", type=_float_in(1, 3600, "a warm-up length in seconds"), default=10.0, help="seconds of data checked as a whole before the first update (units, frame, noise; default 10)")
    lv.add_argument("--idle", type=_float_in(0.01, 86400, "a time in seconds"), help="with a followed file: stop after this many seconds without new data (default: follow until interrupted)")
    al.set_defaults(func=cmd_align)

    from .noise_cli import add_parsers

    add_parsers(sub)

    li = sub.add_parser("list", help="list estimators, grades, scenario families, campaigns and reports")
    li.add_argument("what", nargs="?", default="all", choices=["all", "estimators", "grades", "scenarios", "motions", "campaigns", "reports"])
    li.set_defaults(func=cmd_list)

    r = sub.add_parser("run", help="run a campaign (TOML) into the results store")
    r.add_argument("campaign", help="campaign TOML file or a name under reports/")
    r.add_argument("--executor", choices=["serial", "processes", "dask"], default="processes")
    r.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://host:8786)")
    r.add_argument("-j", "--jobs", type=int, help="number of local workers")
    r.add_argument("--results", help="results directory (default ./results)")
    r.add_argument("--quick", action="store_true", help="few runs per point")
    r.set_defaults(func=cmd_run)

    sp = sub.add_parser("store", help="maintain the results store (compact: one file per campaign)")
    sp.add_argument("action", choices=["compact"])
    sp.add_argument("campaigns", nargs="*", help="campaign names (default: every campaign in the store)")
    sp.add_argument("--results", help="results directory (default ./results)")
    sp.set_defaults(func=cmd_store)
    rp = sub.add_parser("report", help="render a report into reports/NAME/")
    rp.add_argument("name", help="report name (reports/NAME.toml)")
    rp.add_argument("--quick", action="store_true", help="few runs per point (<= 2 min)")
    rp.add_argument("--executor", choices=["serial", "processes", "dask"], default="processes")
    rp.add_argument("--scheduler", help="address of a running Dask scheduler")
    rp.add_argument("-j", "--jobs", type=int)
    rp.add_argument("--results", help="results directory (default ./results)")
    rp.add_argument("--out", help="output directory (default reports/NAME, or reports/NAME-quick with --quick)")
    rp.add_argument("--recompute", action="store_true", help="recompute the runs instead of reading the report's committed runs, and check them bit-for-bit against those")
    rp.add_argument("--audit", type=float, metavar="FRACTION", help="recompute this fraction of the committed runs (a random, printed sample of grid points and seeds) and fail, naming the rows, where any differs beyond the behaviour lock's tolerance; renders nothing")
    rp.add_argument("--audit-seed", type=int, metavar="N", help="the audit's sample seed (default: $NORTHBENCH_AUDIT_SEED, else a fresh one, printed)")
    rp.add_argument("--html-standalone", action="store_true", help="also write index-standalone.html, self-contained (figures embedded), for reading without the files beside it")
    rp.set_defaults(func=cmd_report)
    return p


# commands that write nothing but their output: run as the process's command (argv None), they end it as
# soon as that output is flushed, without tearing the interpreter down — freeing gtsam's, pyarrow's and
# numpy's objects at exit costs ~40 ms, a tenth of an align (benchmarks/RESULTS.md)
FAST_EXIT = frozenset({"align", "list"})


def _exit_now(code: int) -> None:
    """End the process with ``code`` once stdout and stderr are flushed (returns if they cannot be)."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (BrokenPipeError, OSError, ValueError):
        return
    os._exit(code)


def main(argv=None) -> int:
    as_command = argv is None
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in argv
    # a refused `align --json` still prints one JSON object (with "error"), so programs get an answer
    json_errors = "--json" in argv and "align" in argv
    allocator.tune()
    try:
        parser = build_parser()
        a, extra = parser.parse_known_args(argv)
        if extra and getattr(a, "command", None) == "store" and not any(x.startswith("-") for x in extra):
            a.campaigns = list(a.campaigns) + extra  # names after the options (`store compact --results DIR NAME`)
        elif extra:
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
        json_errors = bool(getattr(a, "json", False)) and getattr(a, "command", None) == "align"
        if not getattr(a, "func", None):
            parser.print_help()
            return EXIT_USAGE
        code = int(a.func(a) or 0)
        if as_command and a.command in FAST_EXIT:
            _exit_now(code)
        return code
    except KeyboardInterrupt:
        print("northbench: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `northbench run ... | head`: the reader left; not an error of ours
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    except SystemExit as e:  # --help
        return int(e.code or 0)
    except Exception as e:
        if debug:
            raise
        print(f"northbench: error: {_one_line(e)}", file=sys.stderr)
        if json_errors:
            print(json.dumps({"error": _one_line(e)}), flush=True)
        return EXIT_USAGE


def _one_line(e: BaseException) -> str:
    msg = str(e) or type(e).__name__
    if isinstance(e, (OSError,)) and getattr(e, "filename", None) and str(e.filename) not in msg:
        msg = f"{e.filename}: {msg}"
    known = ("LogError", "SpecError", "UnsupportedInput", "UnknownEstimator", "CLIError", "CampaignError", "ValueError", "FileNotFoundError")
    if type(e).__name__ not in known and not isinstance(e, (ValueError, OSError, KeyError)):
        msg = f"{type(e).__name__}: {msg}"
    return " ".join(msg.split())


if __name__ == "__main__":
    sys.exit(main())
