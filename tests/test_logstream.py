"""A live IMU log (scenarios.logstream.LogStream) and its demo producer (simulate -o - / --realtime).

The warm-up window is read_log on the same lines; the warm-up and the chunks together are read_log of
the whole text, bit for bit, fed through a real pipe in irregular pieces and as a growing file; a bad
line mid-stream is a one-line LogError naming its input line, raised after the samples before it.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from northbench.scenarios.earth import earth_rate_ned
from northbench.scenarios.logio import LogError, read_log, write_log
from northbench.scenarios.logstream import LogStream
from northbench.scenarios.record import ImuRecord
from northbench.scenarios.units import DEG

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RATE = 128.0  # a binary time grid: every interval is exactly 1/128 s, so the median period of any window is the same


def static_record(n=3840, rate_hz=RATE, seed=1, t0=3.25, gyro_axes=(True, True, True)) -> ImuRecord:
    rng = np.random.default_rng(seed)
    time_ = t0 + np.arange(n) / rate_hz
    gyro = earth_rate_ned(0.8) + rng.normal(0.0, 1e-5, (n, 3))
    accel = np.array([0.0, 0.0, -9.81]) + rng.normal(0.0, 1e-3, (n, 3))
    return ImuRecord(time_, gyro, accel, gyro_axes=gyro_axes)


def same_bits(a, b) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.array_equal(a.view(np.int64), b.view(np.int64)))


def same_record(a: ImuRecord, b: ImuRecord) -> bool:
    return (
        same_bits(a.time, b.time) and same_bits(a.gyro, b.gyro) and same_bits(a.accel, b.accel)
        and a.gyro_axes == b.gyro_axes and a.accel_axes == b.accel_axes
    )


def joined(parts) -> ImuRecord:
    return ImuRecord(
        np.concatenate([p.time for p in parts]), np.concatenate([p.gyro for p in parts]),
        np.concatenate([p.accel for p in parts]), parts[0].gyro_axes, parts[0].accel_axes,
    )


def feed_stdin(monkeypatch, data: bytes, seed=0, max_piece=3000, pause=0.0) -> threading.Thread:
    """``data`` through a real pipe on a writer thread, in pieces of random length (lines split
    anywhere); the read end is ``sys.stdin``."""
    r, w = os.pipe()

    def writer():
        rng = np.random.default_rng(seed)
        pos = 0
        try:
            with os.fdopen(w, "wb", buffering=0) as f:
                while pos < len(data):
                    k = int(rng.integers(1, max_piece))
                    f.write(data[pos : pos + k])
                    pos += k
                    if pause:
                        time.sleep(pause)
        except (BrokenPipeError, OSError):
            pass

    th = threading.Thread(target=writer, daemon=True)
    th.start()
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BufferedReader(io.FileIO(r, "r"))))
    return th


def grow_file(path, data: bytes, seed=0, max_piece=4000, pause=0.002) -> threading.Thread:
    """``data`` appended to ``path`` in random pieces, flushed one by one, by a writer thread."""
    path.write_bytes(b"")

    def writer():
        rng = np.random.default_rng(seed)
        pos = 0
        with open(path, "ab", buffering=0) as f:
            while pos < len(data):
                k = int(rng.integers(1, max_piece))
                f.write(data[pos : pos + k])
                pos += k
                time.sleep(pause)

    th = threading.Thread(target=writer, daemon=True)
    th.start()
    return th


def read_all(stream: LogStream, max_rows=100_000):
    first = stream.first()
    return first, list(stream.chunks(max_rows))


def log_bytes(tmp_path, rec, name="log.csv", **kw) -> tuple:
    p = tmp_path / name
    write_log(rec, p, **kw)
    return p, p.read_bytes()


# ------------------------------------------------------------------------------------ the warm-up window


@pytest.mark.parametrize(
    "case",
    [
        {"frame": "FRD"},
        {"frame": "RFU"},
        {"frame": "FLU"},
        {"frame": "RFU", "increments": True},
        {"gyro_units": "deg/s"},
        {"gyro_units": "deg/s", "increments": True, "frame": "FLU"},
    ],
    ids=lambda c: "-".join(f"{k}={v}" for k, v in c.items()),
)
def test_warmup_window_is_read_log_on_the_same_lines(tmp_path, monkeypatch, case):
    rec = static_record(n=2000)
    frame, increments = case.get("frame", "FRD"), case.get("increments", False)
    units = case.get("gyro_units", "rad/s")
    if units == "deg/s":  # a log whose gyro columns are in deg/s
        rec = ImuRecord(rec.time, rec.gyro / DEG, rec.accel)
    _, data = log_bytes(tmp_path, rec, frame=frame, increments=increments)
    feed_stdin(monkeypatch, data, seed=3)
    kw = {"frame": frame, "increments": increments, "gyro_units": units}
    s = LogStream("-", warmup_s=4.0, **kw)
    w = s.first()
    assert s.first() is w and w.meta["source"] == "stdin" and w.meta["format"] == "csv"
    lines = data.split(b"\n")
    assert w.n == int(4.0 * RATE) + 1  # up to the first row 4 s after the first
    p = tmp_path / "head.csv"
    p.write_bytes(b"\n".join(lines[: w.n + 1]) + b"\n")
    ref = read_log(p, **kw)
    assert same_record(w, ref)
    assert s.period == ref.dt == w.dt
    assert s.line_of(0) == 2 and s.line_of(w.n - 1) == w.n + 1


def test_warmup_warnings_and_errors_are_read_logs(tmp_path, monkeypatch):
    slow = static_record(n=40, rate_hz=4.0, t0=0.0)  # 4 Hz: warned as unusually low for an IMU
    p, data = log_bytes(tmp_path, slow)
    got, want = [], []
    read_log(p, on_warning=want.append)
    feed_stdin(monkeypatch, data)
    LogStream("-", warmup_s=30.0, on_warning=got.append).first()  # the input ends first: all 40 rows
    assert want and got == [m.replace(str(p), "stdin") for m in want]

    in_g = static_record(n=600)
    in_g = ImuRecord(in_g.time, in_g.gyro, in_g.accel / 9.80665)
    p, data = log_bytes(tmp_path, in_g, name="g.csv")
    with pytest.raises(LogError) as ref:
        read_log(p)
    feed_stdin(monkeypatch, data)
    s = LogStream("-", warmup_s=30.0)
    with pytest.raises(LogError) as got_e:
        s.first()
    assert str(got_e.value) == str(ref.value).replace(str(p), "stdin")
    assert "looks like units of g" in str(got_e.value)
    with pytest.raises(LogError):  # and again: the stream is dead
        s.first()


def test_warmup_refusals_name_the_source(tmp_path, monkeypatch):
    feed_stdin(monkeypatch, b"")
    with pytest.raises(LogError, match=r"^stdin: empty file"):
        LogStream("-").first()
    feed_stdin(monkeypatch, b"t,gx\n1,2\n")
    with pytest.raises(LogError, match=r"^stdin: missing required column"):
        LogStream("-").first()
    with pytest.raises(LogError, match=r"^x\.parquet: --follow reads CSV text; "):
        LogStream("x.parquet")
    feed_stdin(monkeypatch, b"PAR1\x00\x01binary")
    with pytest.raises(LogError, match=r"^stdin: --follow reads CSV text; "):
        LogStream("-").first()
    with pytest.raises(LogError, match=r"file not found"):
        LogStream(str(tmp_path / "nope.csv"), idle_s=0.05, poll_s=0.01).first()
    with pytest.raises(LogError, match=r"unknown body frame"):
        LogStream("-", frame="NED")
    with pytest.raises(RuntimeError):
        next(LogStream("-").chunks())


# ------------------------------------------------------------------------------------------- the chunks


@pytest.mark.parametrize(
    "case",
    [{}, {"increments": True, "frame": "RFU", "max_rows": 97}, {"increments": True, "gyro_units": "deg/s", "max_rows": 1}, {"absent": True},
     {"time_units": "ms", "increments": True}],
    ids=["plain", "increments-RFU-97-rows", "increments-deg-s-1-row", "absent-axis", "time-in-ms"],
)
def test_chunks_through_a_pipe_are_read_log_of_the_whole_text(tmp_path, monkeypatch, case):
    rec = static_record(n=3000 if case.get("max_rows") != 1 else 1700, gyro_axes=(True, False, True) if case.get("absent") else (True,) * 3)
    frame, increments = case.get("frame", "FRD"), case.get("increments", False)
    units = case.get("gyro_units", "rad/s")
    if units == "deg/s":
        rec = ImuRecord(rec.time, rec.gyro / DEG, rec.accel)
    if case.get("time_units") == "ms":  # a time column in ms (still a binary grid: 1000/128 ms)
        rec = ImuRecord(rec.time * 1000.0, rec.gyro * 1e-3 if increments else rec.gyro, rec.accel * 1e-3 if increments else rec.accel)
    p, data = log_bytes(tmp_path, rec, frame=frame, increments=increments)
    feed_stdin(monkeypatch, data, seed=7, max_piece=2500, pause=0.001)  # arrives in pieces, lines split anywhere
    kw = {"frame": frame, "increments": increments, "gyro_units": units, "time_units": case.get("time_units")}
    s = LogStream("-", **kw)
    first, chunks = read_all(s, case.get("max_rows", 100_000))
    assert first.duration >= 10.0 and first.time[-1] - first.time[-2] < 0.01  # the warm-up: 10 s, in s
    assert len(chunks) > 1 and all(c.n <= case.get("max_rows", 100_000) for c in chunks)
    assert all(c.gyro_axes == first.gyro_axes and c.accel_axes == first.accel_axes for c in chunks)
    whole = read_log(p, **kw)
    assert same_record(joined([first, *chunks]), whole)
    assert s.samples == whole.n and s.line_of(whole.n - 1) == whole.n + 1
    assert chunks[0].meta["first_line"] == first.n + 2


def test_chunks_of_a_growing_file_are_read_log_of_the_whole_file(tmp_path):
    rec = static_record(n=3840)
    _, data = log_bytes(tmp_path, rec, increments=True)
    p = tmp_path / "live.csv"
    th = grow_file(p, data, seed=11)
    s = LogStream(str(p), increments=True, idle_s=0.3, poll_s=0.005)
    first, chunks = read_all(s)
    th.join()
    s.close()
    assert len(chunks) > 3  # it arrived in pieces
    assert same_record(joined([first, *chunks]), read_log(p, increments=True))


def test_blank_lines_and_crlf_keep_line_numbers(tmp_path, monkeypatch):
    rec = static_record(n=2000)
    _, data = log_bytes(tmp_path, rec)
    lines = data.decode().split("\n")[:-1]
    text = lines[0] + "\r\n" + "\r\n".join(lines[1:1200]) + "\r\n\r\n  \n" + "\n".join(lines[1200:1500]) + "\n\n" + "\n".join(lines[1500:]) + "\n"
    p = tmp_path / "blank.csv"
    p.write_text(text, newline="")
    feed_stdin(monkeypatch, text.encode(), max_piece=700)
    s = LogStream("-", warmup_s=2.0)
    first, chunks = read_all(s, max_rows=333)
    assert same_record(joined([first, *chunks]), read_log(p))
    physical = text.split("\n")
    for k in (0, 1198, 1199, 1200, 1498, 1499, 1500, rec.n - 1):  # data row k is sample k
        ln = s.line_of(k)
        assert physical[ln - 1].strip().split(",")[0] == lines[k + 1].split(",")[0], k


# ------------------------------------------------------------------------------------ mid-stream faults

BAD_LINE = 2001  # after the warm-up (10 s at 128 Hz: lines 2..1282), inside a chunk of 500 lines


def _faulty(data: bytes, fault: str) -> bytes:
    lines = data.decode().split("\n")[:-1]
    k = BAD_LINE - 1  # index of the bad line
    f = lines[k].split(",")
    prev_t = float(lines[k - 1].split(",")[0])
    period = 1.0 / RATE
    if fault == "too-few-fields":
        lines[k] = ",".join(f[:-1])
    elif fault == "too-many-fields":
        lines[k] = ",".join([*f, "1"])
    elif fault == "non-numeric":
        f[1] = "abc"
        lines[k] = ",".join(f)
    elif fault == "nan":
        f[2] = ""
        lines[k] = ",".join(f)
    elif fault == "inf":
        f[6] = "-inf"
        lines[k] = ",".join(f)
    elif fault == "backwards":
        f[0] = repr(prev_t - 0.5 * period)
        lines[k] = ",".join(f)
    elif fault == "duplicated":
        f[0] = repr(prev_t)
        lines[k] = ",".join(f)
    elif fault == "burst":
        f[0] = repr(prev_t + 0.1 * period)
        lines[k] = ",".join(f)
    elif fault == "gap":
        del lines[k : k + 10]  # the line now at BAD_LINE is 11 periods after the one before
    return ("\n".join(lines) + "\n").encode()


FAULTS = {
    "too-few-fields": "6 fields, the header has 7; expected 7",
    "too-many-fields": "8 fields, the header has 7; expected 7",
    "non-numeric": "column 'gyro_x': non-numeric value 'abc'; expected a number",
    "nan": "column 'gyro_y'",
    "inf": "column 'accel_z'",
    "backwards": "(time goes backwards); expected strictly increasing time",
    "duplicated": "(duplicated time); expected strictly increasing time",
    "burst": "irregular sampling (burst)",
    "gap": "gap of ",
}


@pytest.mark.parametrize("fault", list(FAULTS))
def test_a_bad_line_is_named_after_the_samples_before_it(tmp_path, monkeypatch, fault):
    rec = static_record(n=2600)
    _, data = log_bytes(tmp_path, rec)
    bad = _faulty(data, fault)
    feed_stdin(monkeypatch, bad, seed=5)
    s = LogStream("-")
    first = s.first()
    got, it = [], s.chunks(max_rows=500)
    with pytest.raises(LogError) as ei:
        while True:  # the chunk that ends just before the bad line comes first, the error on the next call
            got.append(next(it))
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith(f"stdin line {BAD_LINE}: "), msg
    assert FAULTS[fault] in msg and "; expected " in msg, msg
    assert s.samples == BAD_LINE - 2 and s.line_of(s.samples - 1) == BAD_LINE - 1
    assert got[-1].n < 500  # cut at the bad line
    p = tmp_path / "prefix.csv"
    p.write_bytes(b"\n".join(bad.split(b"\n")[: BAD_LINE - 1]) + b"\n")
    assert same_record(joined([first, *got]), read_log(p))
    with pytest.raises(LogError):  # the stream stays failed
        next(s.chunks())


def test_a_value_in_an_absent_axis_and_a_bad_file_line(tmp_path):
    rec = static_record(n=2600, gyro_axes=(True, False, True))
    _, data = log_bytes(tmp_path, rec)
    lines = data.decode().split("\n")
    f = lines[BAD_LINE - 1].split(",")
    f[2] = "0.5"
    lines[BAD_LINE - 1] = ",".join(f)
    p = tmp_path / "absent.csv"
    p.write_text("\n".join(lines))
    s = LogStream(str(p), idle_s=0.05, poll_s=0.01)
    s.first()
    with pytest.raises(LogError) as ei:
        for _ in s.chunks(max_rows=300):
            pass
    msg = str(ei.value)
    assert msg.startswith(f"{p} line {BAD_LINE}: column 'gyro_y'") and "absent" in msg and "; expected an empty field" in msg
    assert s.samples == BAD_LINE - 2


# -------------------------------------------------------------------------------------- the producer


def nb(*args, cwd=None, **kw):
    env = dict(os.environ, PYTHONPATH=ROOT, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "northbench", *args], capture_output=True, cwd=cwd, env=env, timeout=60, check=False, **kw)


def nb_popen(*args, **kw):
    env = dict(os.environ, PYTHONPATH=ROOT, MPLBACKEND="Agg")
    return subprocess.Popen([sys.executable, "-m", "northbench", *args], env=env, **kw)


SIM = ("simulate", "--motion", "carousel", "--grade", "tactical", "--latitude", "45", "--duration", "40", "--rate-hz", "50", "--seed", "4")


def simulated(tmp_path, **kw):
    """The log and truth document simulate writes for SIM, made in-process."""
    from northbench.compare.truthfile import truth_document
    from northbench.scenarios import ScenarioSpec, generate

    spec = ScenarioSpec.from_mapping({"motion": "carousel", "grade": "tactical", "latitude_deg": 45.0, "duration_s": 40.0, "rate_hz": 50.0}, where="simulate")
    record, truth = generate(spec, 4)
    p = tmp_path / "ref.csv"
    write_log(record, p, **kw)
    return p.read_bytes(), truth_document(truth, 4)


def test_simulate_to_stdout_writes_what_write_log_writes(tmp_path):
    ref, doc = simulated(tmp_path, frame="RFU")
    d = tmp_path / "out"
    d.mkdir()
    r = nb(*SIM, "--frame", "RFU", "-o", "-", "--truth", str(tmp_path / "t.json"), cwd=d)
    assert r.returncode == 0, r.stderr
    assert r.stdout == ref
    assert os.listdir(d) == []  # no truth file beside a log that is not a file
    assert json.loads((tmp_path / "t.json").read_text()) == json.loads(json.dumps(doc))
    assert b"wrote stdout" in r.stderr


def test_simulate_realtime_paces_the_rows(tmp_path):
    ref, _ = simulated(tmp_path)
    speed = 50.0
    proc = nb_popen(*SIM, "-q", "-o", "-", "--realtime", "--speed", str(speed), stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path)
    out = proc.stdout
    head = out.readline()
    row0 = out.readline()  # written when the pacing starts
    t0 = time.monotonic()
    rest = out.read()
    elapsed = time.monotonic() - t0
    assert proc.wait(timeout=10) == 0, proc.stderr.read()
    assert head + row0 + rest == ref
    assert elapsed >= 40.0 / speed - 0.05, elapsed
    assert os.listdir(tmp_path) == ["ref.csv"]


def test_simulate_realtime_file_is_followed(tmp_path):
    p = tmp_path / "live.csv"
    proc = nb_popen(*SIM, "-q", "-o", str(p), "--realtime", "--speed", "50", stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        s = LogStream(str(p), warmup_s=5.0, idle_s=5.0, poll_s=0.01)
        parts = [s.first()]
        for c in s.chunks():
            parts.append(c)
            if s.samples == 40 * 50 + 1:
                break
        assert proc.wait(timeout=10) == 0, proc.stderr.read()
    finally:
        proc.kill()
    assert len(parts) > 3
    assert same_record(joined(parts), read_log(p))
    assert (tmp_path / "live.truth.json").exists()


def test_simulate_ends_quietly_when_the_reader_leaves():
    proc = nb_popen(*SIM[:-6], "--duration", "600", "-o", "-", "--realtime", stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.readline()
    proc.stdout.readline()
    proc.stdout.close()
    assert proc.wait(timeout=10) == 0
    assert proc.stderr.read() == b""


def test_simulate_stream_flags_refused():
    r = nb("simulate", "--duration", "5", "-o", "-", "--speed", "2")
    assert r.returncode == 2 and b"--speed needs --realtime" in r.stderr
    r = nb("simulate", "--duration", "5", "-o", "x.parquet", "--realtime")
    assert r.returncode == 2 and b"--realtime writes CSV" in r.stderr
