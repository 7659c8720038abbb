"""IMU log refusals (scenarios.logio, logparse, plausibility): what read_log refuses, each with a
one-line LogError naming the file, the column, the data row and the time; the plausibility checks on
reading (time units, units of g or deg/s, a frame contradiction, the cheap look at a large file's ends).

Records are FRD, s, rad/s and m/s² (tests/logio_helpers.py); the fixtures ``rec`` and ``good_df`` are
in tests/conftest.py.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from northbench.scenarios import logio, logparse
from northbench.scenarios.logio import COLUMNS, LogError, read_log, write_log

from .logio_helpers import frame_of, make_record, refused, same_bits, write_df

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


def test_no_extension_message(tmp_path):
    p = tmp_path / "log"
    p.write_text("x")
    refused(p, "no file extension", ".csv, .parquet or .pq")
