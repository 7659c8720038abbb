"""Tests for the IMU log I/O (scenarios.logio, logformat, logparse, logwrite, atomic): exact round trips, frame / increment conversion, refusals, atomic writes."""

from __future__ import annotations

import os
import tempfile

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from northbench.scenarios import logio, logparse, logwrite
from northbench.scenarios.earth import OMEGA_IE, earth_rate_ned
from northbench.scenarios.logio import COLUMNS, LogError, atomic_write_bytes, atomic_write_text, read_log, write_log
from northbench.scenarios.record import ImuRecord
from northbench.scenarios.units import DEG


# ---------------------------------------------------------------------------------------------- helpers


def make_record(n=1000, rate_hz=100.0, seed=0, t0=3.25) -> ImuRecord:
    rng = np.random.default_rng(seed)
    time = t0 + np.arange(n) / rate_hz
    gyro = 1e-4 + rng.normal(0.0, 2e-5, (n, 3))
    gyro[:, 2] += 0.1
    accel = np.array([0.0, 0.0, -9.8]) + rng.normal(0.0, 0.01, (n, 3))
    return ImuRecord(time, gyro, accel)


def static_record(n=600, rate_hz=100.0, seed=1, latitude=0.8) -> ImuRecord:
    rng = np.random.default_rng(seed)
    time = np.arange(n) / rate_hz
    gyro = earth_rate_ned(latitude) + rng.normal(0.0, 1e-6, (n, 3))
    accel = np.array([0.0, 0.0, -9.81]) + rng.normal(0.0, 1e-3, (n, 3))
    return ImuRecord(time, gyro, accel)


def same_bits(a, b) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.array_equal(a.view(np.int64), b.view(np.int64)))


def frame_of(rec: ImuRecord) -> pd.DataFrame:
    d = {"time": rec.time}
    d.update({c: rec.gyro[:, i] for i, c in enumerate(logio.GYRO_COLUMNS)})
    d.update({c: rec.accel[:, i] for i, c in enumerate(logio.ACCEL_COLUMNS)})
    return pd.DataFrame(d)


def write_df(df: pd.DataFrame, path) -> None:
    df.to_csv(path, index=False, na_rep="")


def refused(path, *parts, **kw) -> str:
    """read_log(path) must raise LogError with a one-line message naming the file and ``parts``."""
    with pytest.raises(LogError) as ei:
        read_log(path, **kw)
    msg = str(ei.value)
    assert "\n" not in msg and "\r" not in msg, msg
    assert os.fspath(path) in msg, msg
    for p in parts:
        assert p in msg, f"{p!r} not in {msg!r}"
    return msg


@pytest.fixture(scope="module")
def rec() -> ImuRecord:
    return make_record()


@pytest.fixture
def good_df(rec) -> pd.DataFrame:
    return frame_of(rec)


# ------------------------------------------------------------------------------------------ round trips


@pytest.mark.parametrize("ext", ["csv", "parquet", "pq"])
def test_exact_round_trip(tmp_path, rec, ext):
    p = tmp_path / f"log.{ext}"
    write_log(rec, p)
    back = read_log(p)
    assert same_bits(back.time, rec.time)
    assert same_bits(back.gyro, rec.gyro)
    assert same_bits(back.accel, rec.accel)
    assert back.gyro_axes == (True, True, True) and back.accel_axes == (True, True, True)
    assert back.meta == {
        "source": os.fspath(p),
        "frame": "FRD",
        "increments": False,
        "format": "csv" if ext == "csv" else "parquet",
        "gyro_units": "rad/s",
    }


def test_csv_layout_and_genfromtxt(tmp_path, rec):
    p = tmp_path / "log.csv"
    write_log(rec, p)
    text = p.read_text()
    assert text.splitlines()[0] == ",".join(COLUMNS)
    assert "#" not in text
    arr = np.genfromtxt(p, delimiter=",", names=True)
    assert arr.dtype.names == COLUMNS and arr.shape == (rec.n,)
    assert same_bits(arr["gyro_z"], rec.gyro[:, 2])


@pytest.mark.parametrize("ext", ["csv", "parquet"])
@pytest.mark.parametrize("frame", ["RFU", "FLU", "rfu", "Flu"])
def test_frame_round_trip(tmp_path, rec, ext, frame):
    p = tmp_path / f"log.{ext}"
    write_log(rec, p, frame=frame)
    back = read_log(p, frame=frame)
    assert same_bits(back.gyro, rec.gyro) and same_bits(back.accel, rec.accel)
    assert back.meta["frame"] == frame.upper()


def test_rfu_conversion_by_hand(tmp_path, rec):
    p = tmp_path / "rfu.csv"
    write_log(rec, p, frame="RFU")
    raw = pd.read_csv(p)
    for s, sign in (("gyro", 1), ("accel", 1)):
        v = getattr(rec, s)
        assert same_bits(raw[f"{s}_x"], v[:, 1])  # RFU x (right) = FRD y
        assert same_bits(raw[f"{s}_y"], v[:, 0])  # RFU y (forward) = FRD x
        assert same_bits(raw[f"{s}_z"], -v[:, 2])  # RFU z (up) = −FRD z
    # a static RFU accelerometer reads +g on z; in FRD that is −g on z
    df = frame_of(rec)
    df[["accel_x", "accel_y", "accel_z"]] = [0.1, 0.2, 9.8]
    df[["gyro_x", "gyro_y", "gyro_z"]] = [1e-5, 2e-5, 3e-5]
    q = tmp_path / "rfu_hand.csv"
    write_df(df, q)
    back = read_log(q, frame="rfu")
    np.testing.assert_array_equal(back.accel[0], [0.2, 0.1, -9.8])
    np.testing.assert_array_equal(back.gyro[0], [2e-5, 1e-5, -3e-5])


def test_flu_conversion_by_hand(tmp_path, rec):
    df = frame_of(rec)
    df[["accel_x", "accel_y", "accel_z"]] = [0.1, 0.2, 9.8]
    df[["gyro_x", "gyro_y", "gyro_z"]] = [1e-5, 2e-5, 3e-5]
    p = tmp_path / "flu.csv"
    write_df(df, p)
    back = read_log(p, frame="FLU")
    np.testing.assert_array_equal(back.accel[-1], [0.1, -0.2, -9.8])
    np.testing.assert_array_equal(back.gyro[-1], [1e-5, -2e-5, -3e-5])


@pytest.mark.parametrize("ext", ["csv", "parquet"])
def test_increments_round_trip(tmp_path, ext):
    r = make_record(seed=3)
    # jittered sampling so dt_k differs per row
    r.time = r.time + np.random.default_rng(9).uniform(-1e-3, 1e-3, r.n)
    p = tmp_path / f"inc.{ext}"
    write_log(r, p, increments=True)
    raw = pd.read_csv(p) if ext == "csv" else pd.read_parquet(p)
    dt = np.diff(r.time)
    np.testing.assert_allclose(raw["gyro_z"].to_numpy()[1:], r.gyro[1:, 2] * dt, rtol=1e-15)
    np.testing.assert_allclose(raw["accel_z"].to_numpy()[0], r.accel[0, 2] * np.median(dt), rtol=1e-15)
    back = read_log(p, increments=True)
    np.testing.assert_allclose(back.gyro, r.gyro, rtol=1e-12, atol=0)
    np.testing.assert_allclose(back.accel, r.accel, rtol=1e-12, atol=0)
    assert back.meta["increments"] is True


@pytest.mark.parametrize("ext", ["csv", "parquet"])
def test_absent_axis_round_trip(tmp_path, rec, ext):
    r = ImuRecord(rec.time, rec.gyro.copy(), rec.accel, gyro_axes=(True, False, True))
    r.gyro[:, 1] = np.nan
    p = tmp_path / f"planar.{ext}"
    write_log(r, p)
    if ext == "csv":
        assert p.read_text().splitlines()[1].split(",")[2] == ""
    back = read_log(p)
    assert back.gyro_axes == (True, False, True) and back.accel_axes == (True, True, True)
    assert np.isnan(back.gyro[:, 1]).all()
    assert same_bits(back.gyro[:, [0, 2]], r.gyro[:, [0, 2]])
    # in RFU the FRD y gyro is the file's x column; the flag must follow it
    q = tmp_path / f"planar_rfu.{ext}"
    write_log(r, q, frame="RFU")
    raw = pd.read_csv(q) if ext == "csv" else pd.read_parquet(q)
    assert raw["gyro_x"].isna().all() and raw["gyro_y"].notna().all()
    assert read_log(q, frame="RFU").gyro_axes == (True, False, True)


def test_absent_axis_written_empty_even_if_data_present(tmp_path, rec):
    r = ImuRecord(rec.time, rec.gyro, rec.accel, accel_axes=(False, False, True))
    p = tmp_path / "a.csv"
    write_log(r, p)
    back = read_log(p)
    assert back.accel_axes == (False, False, True) and np.isnan(back.accel[:, :2]).all()


def test_no_accel_axis_skips_accel_check(tmp_path, good_df):
    good_df[["accel_x", "accel_y", "accel_z"]] = np.nan
    p = tmp_path / "gyro_only.csv"
    write_df(good_df, p)
    assert read_log(p).accel_axes == (False, False, False)


def test_extra_columns_ignored_and_names_stripped(tmp_path, good_df, rec):
    good_df.insert(0, "temperature", "warm")
    good_df["counter"] = np.arange(len(good_df))
    good_df = good_df.rename(columns={"gyro_x": " gyro_x "})
    p = tmp_path / "extra.csv"
    write_df(good_df, p)
    back = read_log(p)
    assert same_bits(back.gyro, rec.gyro)


def test_jitter_accepted(tmp_path, good_df):
    dt = 0.01
    good_df["time"] = np.arange(len(good_df)) * dt + np.random.default_rng(2).uniform(-0.2, 0.2, len(good_df)) * dt
    p = tmp_path / "jitter.csv"
    write_df(good_df, p)
    assert read_log(p).n == len(good_df)


def test_gyro_units_deg_s(tmp_path, good_df, rec):
    good_df[list(logio.GYRO_COLUMNS)] = rec.gyro / DEG
    p = tmp_path / "deg.csv"
    write_df(good_df, p)
    refused(p, "gyro_x", "looks like deg/s; convert to rad/s or pass --gyro-units deg/s")
    back = read_log(p, gyro_units="deg/s")
    np.testing.assert_allclose(back.gyro, rec.gyro, rtol=1e-14)
    assert back.meta["gyro_units"] == "deg/s"


def test_static_deg_s_refused_and_static_rad_s_accepted(tmp_path):
    r = static_record()
    p = tmp_path / "static.csv"
    write_log(r, p)
    back = read_log(p)
    assert same_bits(back.gyro, r.gyro)
    df = frame_of(r)
    df[list(logio.GYRO_COLUMNS)] = r.gyro / DEG
    q = tmp_path / "static_deg.csv"
    write_df(df, q)
    msg = refused(q, "nearly static", "looks like deg/s; convert to rad/s or pass --gyro-units deg/s")
    assert f"{OMEGA_IE / DEG:.4g}" in msg
    np.testing.assert_allclose(read_log(q, gyro_units="DEG/S").gyro, r.gyro, rtol=1e-14)


# ------------------------------------------------------------------------------------------ refusals


def test_file_not_found(tmp_path):
    refused(tmp_path / "nope.csv", "file not found")


def test_directory_refused(tmp_path):
    d = tmp_path / "dir.csv"
    d.mkdir()
    refused(d, "not a regular file")


def test_bad_extension(tmp_path, rec):
    p = tmp_path / "log.txt"
    p.write_text("x")
    refused(p, "'.txt'", ".csv, .parquet or .pq")
    with pytest.raises(LogError, match="log.txt"):
        write_log(rec, p)
    assert p.read_text() == "x"


def test_not_a_table(tmp_path):
    p = tmp_path / "junk.csv"
    p.write_bytes(b"this is not,a log\n\x00\x01\n")
    refused(p, "missing required column", "'this is not'")


@pytest.mark.parametrize(
    "content",
    [b"\xff\xfe\x00garbage\x81\x82\n\x90\x91,\x92\n", b'"unterminated,quote\n1,2\n', bytes(range(256)) * 4],
)
def test_binary_or_broken_csv(tmp_path, content):
    p = tmp_path / "bin.csv"
    p.write_bytes(content)
    refused(p)


@pytest.mark.parametrize("content", [b"", b"PAR1 not really", b"time,gyro_x\n1,2\n"])
def test_not_parquet(tmp_path, content):
    p = tmp_path / "bad.parquet"
    p.write_bytes(content)
    refused(p, "not a readable Parquet table")


def test_truncated_parquet(tmp_path, rec):
    p = tmp_path / "t.parquet"
    write_log(rec, p)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    refused(p, "Parquet")


@pytest.mark.parametrize("content", ["", "\n\n", ",".join(COLUMNS) + "\n"])
def test_no_samples(tmp_path, content):
    p = tmp_path / "empty.csv"
    p.write_text(content)
    refused(p, "no samples")


def test_header_only_parquet(tmp_path, rec):
    p = tmp_path / "empty.parquet"
    write_log(rec.head(rec.time[0] - 1.0), p)
    refused(p, "no samples")


def test_single_sample(tmp_path, good_df):
    p = tmp_path / "one.csv"
    write_df(good_df.iloc[:1], p)
    refused(p, "only 1 sample", "at least 2")


def test_missing_and_misnamed_columns(tmp_path, good_df):
    df = good_df.drop(columns=["gyro_z"]).rename(columns={"accel_x": "ax"})
    p = tmp_path / "cols.csv"
    write_df(df, p)
    msg = refused(p, "missing required column(s) 'gyro_z', 'accel_x'", "found columns", "'ax'")
    assert "expected time, gyro_x" in msg


def test_case_hint_and_separator_hint(tmp_path, good_df):
    p = tmp_path / "case.csv"
    write_df(good_df.rename(columns={"time": "Time"}), p)
    refused(p, "'time'", "case-sensitive", "'Time'")
    q = tmp_path / "semi.csv"
    good_df.to_csv(q, index=False, sep=";")
    refused(q, "comma-separated")


def test_duplicate_column(tmp_path, good_df):
    p = tmp_path / "dup.csv"
    text = ",".join(COLUMNS + ("gyro_x",)) + "\n"
    text += "".join(",".join(map(repr, row)) + f",{row[1]!r}\n" for row in good_df.to_numpy()[:20])
    p.write_text(text)
    refused(p, "'gyro_x'", "more than once")


def test_ragged_row(tmp_path, good_df):
    p = tmp_path / "ragged.csv"
    write_df(good_df.iloc[:10], p)
    lines = p.read_text().splitlines()
    lines[4] += ",1.0,2.0"
    p.write_text("\n".join(lines) + "\n")
    refused(p, "not a readable CSV table")


def _corrupt_cell(df, row, col, value):
    df = df.astype(object)
    df.iloc[row - 1, df.columns.get_loc(col)] = value
    return df


@pytest.mark.parametrize("col", ["time", "gyro_x", "accel_z"])
def test_non_numeric(tmp_path, good_df, col):
    p = tmp_path / "nonnum.csv"
    write_df(_corrupt_cell(good_df, 5, col, "abc"), p)
    refused(p, f"column {col!r} data row 5", "non-numeric", "'abc'", "expected a number")


def test_non_numeric_reports_time(tmp_path, good_df):
    p = tmp_path / "nonnum.csv"
    write_df(_corrupt_cell(good_df, 5, "gyro_y", "1.2.3"), p)
    refused(p, f"(t={float(good_df['time'][4])!r} s)")


@pytest.mark.parametrize("col", ["gyro_y", "accel_y"])
def test_partial_nan(tmp_path, good_df, col):
    df = good_df.copy()
    df.loc[[6, 40], col] = np.nan  # data rows 7 and 41
    p = tmp_path / "nan.csv"
    write_df(df, p)
    refused(p, f"column {col!r} data row 7", f"t={float(df['time'][6])!r}", "not entirely empty")
    q = tmp_path / "nan_text.csv"
    write_df(_corrupt_cell(good_df, 3, col, "NaN"), q)
    refused(q, f"column {col!r} data row 3")


def test_nan_in_time(tmp_path, good_df):
    df = good_df.copy()
    df.loc[9, "time"] = np.nan
    p = tmp_path / "tnan.csv"
    write_df(df, p)
    refused(p, "column 'time' data row 10", "empty")
    df["time"] = np.nan
    write_df(df, p)
    refused(p, "column 'time' is empty")


@pytest.mark.parametrize("col,value", [("gyro_z", "inf"), ("accel_x", "-inf"), ("time", "inf"), ("gyro_x", "1e999")])
def test_inf(tmp_path, good_df, col, value):
    p = tmp_path / "inf.csv"
    write_df(_corrupt_cell(good_df, 3, col, value), p)
    refused(p, f"column {col!r} data row 3", "inf", "finite")


def test_inf_parquet(tmp_path, good_df):
    good_df.loc[11, "accel_y"] = -np.inf
    p = tmp_path / "inf.parquet"
    good_df.to_parquet(p)
    refused(p, "column 'accel_y' data row 12")


def test_parquet_string_and_bool_columns(tmp_path, good_df, rec):
    df = good_df.copy()
    df["gyro_x"] = df["gyro_x"].map(repr)  # numbers stored as text are accepted
    p = tmp_path / "s.parquet"
    df.to_parquet(p)
    assert same_bits(read_log(p).gyro, rec.gyro)
    df["gyro_x"] = True
    df.to_parquet(p)
    refused(p, "column 'gyro_x' data row 1", "non-numeric")


def test_duplicate_time(tmp_path, good_df):
    df = good_df.copy()
    df.loc[9, "time"] = df.loc[8, "time"]  # data row 10 repeats row 9
    p = tmp_path / "dup.csv"
    write_df(df, p)
    t = repr(float(df.loc[8, "time"]))
    refused(p, "column 'time' data row 10", f"t={t} s after t={t} s at data row 9", "duplicated", "strictly increasing")


def test_time_backwards(tmp_path, good_df):
    df = good_df.copy()
    df.loc[[20, 21], "time"] = df.loc[[21, 20], "time"].to_numpy()
    p = tmp_path / "back.csv"
    write_df(df, p)
    refused(p, "data row 22", f"t={float(df.loc[21, 'time'])!r} s after t={float(df.loc[20, 'time'])!r} s", "backwards")


def test_gap(tmp_path, good_df):
    df = good_df.copy()
    df.loc[500:, "time"] += 2.0
    p = tmp_path / "gap.csv"
    write_df(df, p)
    refused(p, "column 'time' data row 501", f"t={float(df.loc[500, 'time'])!r} s", "gap of 2.01 s", "split the log or fill the gap")


def test_gap_just_under_limit_accepted(tmp_path, good_df):
    df = good_df.copy()
    df.loc[500:, "time"] += 0.035  # interval 0.045 s = 4.5 × median
    p = tmp_path / "nogap.csv"
    write_df(df, p)
    assert read_log(p).n == len(df)


def test_burst(tmp_path, good_df):
    df = good_df.copy()
    df.loc[300, "time"] = df.loc[299, "time"] + 0.002
    p = tmp_path / "burst.csv"
    write_df(df, p)
    refused(p, "column 'time' data row 301", "irregular sampling")


def test_accel_in_g(tmp_path, good_df):
    good_df[list(logio.ACCEL_COLUMNS)] /= 9.80665
    p = tmp_path / "g.csv"
    write_df(good_df, p)
    refused(p, "accel_x", "looks like units of g; multiply by 9.80665")


def test_accel_in_g_at_10_hz_mentions_both_readings(tmp_path):
    r = make_record(n=200, rate_hz=10.0)
    df = frame_of(r)
    df[list(logio.ACCEL_COLUMNS)] /= 9.80665  # |f| ≈ 1: units of g, or delta-velocities over 0.1 s
    p = tmp_path / "g10.csv"
    write_df(df, p)
    refused(p, "looks like units of g; multiply by 9.80665", "pass --increments")


@pytest.mark.parametrize("scale,shown", [(3.28084, "32.15"), (0.5, "4.9")])
def test_accel_far_from_g(tmp_path, good_df, scale, shown):
    good_df[list(logio.ACCEL_COLUMNS)] *= scale
    p = tmp_path / "ft.csv"
    write_df(good_df, p)
    refused(p, f"accelerometer magnitude {shown}", "far from g ≈ 9.8 m/s² (expected specific force in m/s²")


def test_all_gyro_absent(tmp_path, good_df):
    good_df[list(logio.GYRO_COLUMNS)] = np.nan
    p = tmp_path / "nogyro.csv"
    write_df(good_df, p)
    refused(p, "gyro_x, gyro_y, gyro_z", "all empty")


def test_bad_arguments(tmp_path, rec):
    p = tmp_path / "a.csv"
    write_log(rec, p)
    refused(p, "unknown body frame 'NED'", frame="NED")
    refused(p, "unknown gyro_units", gyro_units="rpm")
    with pytest.raises(LogError, match="unknown body frame"):
        write_log(rec, tmp_path / "b.csv", frame="ENU")
    assert not (tmp_path / "b.csv").exists()


def test_increments_mixup_hint(tmp_path, rec):
    # rates read as increments: dividing by dt makes them 100× too large
    p = tmp_path / "a.csv"
    write_log(rec, p)
    refused(p, "accelerometer magnitude", "far from g", "not increments: drop --increments", increments=True)
    # increments read as rates: 100× too small
    q = tmp_path / "b.csv"
    write_log(rec, q, increments=True)
    refused(q, "accelerometer magnitude 0.09", "pass --increments")  # g over 100 Hz


# ------------------------------------------------------------------------------------------ atomic writes


def _only(tmp_path, *names):
    assert sorted(os.listdir(tmp_path)) == sorted(names)


@pytest.mark.parametrize("ext,writer", [("csv", "_write_csv"), ("parquet", "_write_parquet")])
def test_failed_write_leaves_no_partial_file(tmp_path, rec, monkeypatch, ext, writer):
    p = tmp_path / f"log.{ext}"
    p.write_bytes(b"old content")

    def half_then_fail(df, f):
        f.write("time,gyro_x\n0.0," if "b" not in getattr(f, "mode", "") else b"PAR1\x00\x00")
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(logwrite, writer, half_then_fail)
    with pytest.raises(RuntimeError, match="disk on fire"):
        write_log(rec, p)
    assert p.read_bytes() == b"old content"
    _only(tmp_path, p.name)
    # and a fresh target is not created at all
    q = tmp_path / f"new.{ext}"
    with pytest.raises(RuntimeError):
        write_log(rec, q)
    _only(tmp_path, p.name)


def test_failed_replace_leaves_target(tmp_path, rec, monkeypatch):
    p = tmp_path / "log.csv"
    p.write_text("old")

    def boom(src, dst):
        raise OSError("replace failed")

    monkeypatch.setattr(logio.os, "replace", boom)
    with pytest.raises(OSError, match="replace failed"):
        write_log(rec, p)
    monkeypatch.undo()
    assert p.read_text() == "old"
    _only(tmp_path, "log.csv")


def test_write_replaces_existing_and_keeps_mode(tmp_path, rec):
    p = tmp_path / "log.csv"
    p.write_text("old")
    os.chmod(p, 0o640)
    write_log(rec, p)
    assert (os.stat(p).st_mode & 0o777) == 0o640
    assert read_log(p).n == rec.n
    _only(tmp_path, "log.csv")


def test_bad_record_refused(tmp_path, rec):
    bad = ImuRecord(rec.time[:-1], rec.gyro, rec.accel)
    with pytest.raises(LogError, match="record shapes"):
        write_log(bad, tmp_path / "x.csv")
    with pytest.raises(LogError, match="at least 2 samples"):
        write_log(rec.head(rec.time[0]), tmp_path / "x.csv", increments=True)
    _only(tmp_path)


def test_atomic_helpers(tmp_path):
    p = tmp_path / "side.json"
    atomic_write_text(p, '{"a": 1}\r\n')
    assert p.read_bytes() == b'{"a": 1}\r\n'
    atomic_write_bytes(p, b"\x00\x01")
    assert p.read_bytes() == b"\x00\x01"
    with pytest.raises(UnicodeEncodeError):
        atomic_write_text(p, "bad \udcff surrogate")
    assert p.read_bytes() == b"\x00\x01"
    with pytest.raises(TypeError):
        atomic_write_bytes(p, "not bytes")
    assert p.read_bytes() == b"\x00\x01"
    _only(tmp_path, "side.json")


# ------------------------------------------------------------------------------------------ property test

_BASE_CSV: bytes | None = None


def _base_csv() -> bytes:
    global _BASE_CSV
    if _BASE_CSV is None:
        with tempfile.TemporaryDirectory() as d:
            p = os.path.join(d, "base.csv")
            write_log(make_record(n=40, seed=5), p)
            with open(p, "rb") as f:
                _BASE_CSV = f.read()
    return _BASE_CSV


@st.composite
def corruption(draw):
    return draw(
        st.lists(
            st.one_of(
                st.tuples(st.just("drop_col"), st.integers(0, 6)),
                st.tuples(st.just("cell"), st.integers(0, 45), st.integers(0, 8),
                          st.sampled_from(["nan", "NaN", "inf", "-inf", "", "abc", "1e999", "1,5", "True", "\x00", '"'])),
                st.tuples(st.just("shuffle_times"), st.randoms(use_true_random=False)),
                st.tuples(st.just("swap_rows"), st.integers(0, 45), st.integers(0, 45)),
                st.tuples(st.just("truncate"), st.floats(0.0, 1.0)),
                st.tuples(st.just("insert_bytes"), st.floats(0.0, 1.0), st.binary(min_size=1, max_size=20)),
                st.tuples(st.just("replace_all"), st.binary(max_size=200)),
                st.tuples(st.just("scale_col"), st.integers(0, 6), st.sampled_from([1 / 9.80665, 1 / DEG, 0.0, -1.0, 1e300])),
            ),
            min_size=1,
            max_size=3,
        )
    )


def _apply(data: bytes, ops) -> bytes:
    for op in ops:
        kind = op[0]
        if kind in ("drop_col", "cell", "shuffle_times", "swap_rows", "scale_col"):
            lines = data.decode("utf-8", errors="replace").split("\n")
            rows = [ln.split(",") for ln in lines]
            if kind == "drop_col":
                rows = [r[: op[1]] + r[op[1] + 1:] for r in rows]
            elif kind == "cell":
                _, i, j, v = op
                if i < len(rows) and j < len(rows[i]):
                    rows[i][j] = v
            elif kind == "shuffle_times":
                times = [r[0] for r in rows[1:] if r]
                op[1].shuffle(times)
                for r, t in zip((r for r in rows[1:] if r), times):
                    r[0] = t
            elif kind == "swap_rows":
                _, i, j = op
                if i < len(rows) and j < len(rows):
                    rows[i], rows[j] = rows[j], rows[i]
            elif kind == "scale_col":
                _, j, s = op
                for r in rows[1:]:
                    try:
                        r[j] = repr(float(r[j]) * s)
                    except (ValueError, IndexError):
                        pass
            data = "\n".join(",".join(r) for r in rows).encode("utf-8")
        elif kind == "truncate":
            data = data[: int(op[1] * len(data))]
        elif kind == "insert_bytes":
            k = int(op[1] * len(data))
            data = data[:k] + op[2] + data[k:]
        elif kind == "replace_all":
            data = op[1]
    return data


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(ops=corruption(), ext=st.sampled_from(["csv", "csv", "csv", "parquet"]))
def test_corrupted_log_gives_record_or_log_error(tmp_path, ops, ext):
    if ext == "csv":
        data = _apply(_base_csv(), ops)
    else:  # byte-level corruption of a valid Parquet file
        buf = tmp_path / "base.parquet"
        if not buf.exists():
            write_log(make_record(n=40, seed=5), buf)
        data = _apply(buf.read_bytes(), [op for op in ops if op[0] in ("truncate", "insert_bytes", "replace_all")])
    p = tmp_path / f"corrupt.{ext}"
    p.write_bytes(data)
    try:
        r = read_log(p)
    except LogError as e:
        msg = str(e)
        assert "\n" not in msg and os.fspath(p) in msg
    else:
        assert isinstance(r, ImuRecord) and r.n >= 2
        assert np.all(np.diff(r.time) > 0)
        for v, axes in ((r.gyro, r.gyro_axes), (r.accel, r.accel_axes)):
            for i, present in enumerate(axes):
                assert np.isfinite(v[:, i]).all() if present else np.isnan(v[:, i]).all()


# ------------------------------------------------------------------------------ plausibility on reading


@pytest.mark.parametrize("unit,scale", [("ms", 1e3), ("us", 1e6), ("ns", 1e9)])
def test_time_units_scale_the_time_column(tmp_path, rec, good_df, unit, scale):
    good_df["time"] = good_df["time"] * scale
    p = tmp_path / f"t_{unit}.csv"
    write_df(good_df, p)
    refused(p, "column 'time'", f"--time-units {unit}")
    back = read_log(p, time_units=unit)
    np.testing.assert_allclose(back.time, rec.time, rtol=1e-12)
    assert back.meta["time_units"] == unit
    refused(p, "unknown time units", time_units="fortnights")


def test_large_file_refused_from_its_ends_without_parsing(tmp_path, monkeypatch):
    n = 120_000
    t = np.arange(n) * 10.0  # 100 Hz in ms
    df = pd.DataFrame({"time": t, **{c: np.full(n, v) for c, v in zip(COLUMNS[1:], (1e-5, 0, 0, 0, 0, -9.8123456789))}})
    p = tmp_path / "big.csv"
    df.to_csv(p, index=False, float_format="%.12e")
    q = tmp_path / "big.parquet"
    df.to_parquet(q, row_group_size=50_000)
    monkeypatch.setattr(logparse, "PRESCAN_MIN_BYTES", 1)

    def no_parse(*a, **k):
        raise AssertionError("the whole file was parsed")

    monkeypatch.setattr(logio, "_read_table", no_parse)
    for path in (p, q):
        refused(path, "--time-units ms (100 Hz, 1200 s)")


def test_frame_contradiction_refused_on_reading(tmp_path, rec):
    p = tmp_path / "rfu.csv"
    write_log(rec, p, frame="RFU")
    refused(p, "the data look like RFU or FLU")
    assert read_log(p, frame="RFU").meta["frame"] == "RFU"


def test_warning_callback(tmp_path):
    r = make_record(n=400, rate_hz=1.0)
    p = tmp_path / "slow.csv"
    write_log(r, p)
    seen = []
    read_log(p, on_warning=seen.append)
    assert len(seen) == 1 and seen[0].startswith(f"{p}: column 'time': sample rate 1 Hz")


def test_write_error_names_the_target_not_the_temporary_file(tmp_path, rec):
    target = tmp_path / "missing" / "x.csv"
    with pytest.raises(OSError) as ei:
        write_log(rec, target)
    msg = str(ei.value)
    assert msg.startswith(f"{target}: cannot write") and ".tmp" not in msg and "does not exist" in msg
    with pytest.raises(OSError) as ei:
        atomic_write_text(target, "x")
    assert ".tmp" not in str(ei.value)


def test_no_extension_message(tmp_path):
    p = tmp_path / "log"
    p.write_text("x")
    refused(p, "no file extension", ".csv, .parquet or .pq")
