"""IMU log I/O round trips (scenarios.logio, logformat, logwrite, atomic): write_log then read_log gives
the record back bit for bit (CSV and Parquet), frame (RFU, FLU) and increment conversion, absent
axes, extra columns, gyro units; atomic writes that leave no partial file.

Records are FRD, s, rad/s and m/s² (tests/logio_helpers.py); the fixtures ``rec`` and ``good_df`` are
in tests/conftest.py.
"""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest

from northbench.scenarios import logio, logwrite
from northbench.scenarios.earth import OMEGA_IE
from northbench.scenarios.logio import COLUMNS, LogError, atomic_write_bytes, atomic_write_text, read_log, write_log
from northbench.scenarios.record import ImuRecord
from northbench.scenarios.units import DEG

from .logio_helpers import frame_of, make_record, refused, same_bits, static_record, write_df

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

def test_write_error_names_the_target_not_the_temporary_file(tmp_path, rec):
    target = tmp_path / "missing" / "x.csv"
    with pytest.raises(OSError) as ei:
        write_log(rec, target)
    msg = str(ei.value)
    assert msg.startswith(f"{target}: cannot write") and ".tmp" not in msg and "does not exist" in msg
    with pytest.raises(OSError) as ei:
        atomic_write_text(target, "x")
    assert ".tmp" not in str(ei.value)


# ------------------------------------------------------------------------- numpy's path and pandas'

_HEAD = "time,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z"
PLAIN_TEXTS = {
    "shortest reprs": _HEAD + "\n" + "\n".join(f"{0.01 * k!r},{1e-5 * k!r},{-3.1e-7 * k!r},0.1,{-1e-3 * k!r},2e-3,-9.80665" for k in range(1, 60)) + "\n",
    "exponents and signs": _HEAD + "\n0,+1E-05,-2.5e+00,3.,.5,-0.0,1e-320\n0.01,1.000000000000000111,2,3,4,5,6\n0.02,7,8,9,10,11,12\n",
    "empty axis column": _HEAD + "\n0,1,,3,4,5,6\n0.01,1,,3,4,5,6\n0.02,1,,3,4,5,6\n",
    "NaN spellings": _HEAD + "\n0,1,NaN,3,4,5,6\n0.01,1,nan,3,4,5,6\n0.02,1,NA,3,4,5,6\n",
    "CRLF, blank lines, spaces": _HEAD.replace(",", " , ") + "\r\n0, 1 ,2,3,4,5,6\r\n\r\n0.01,1,2,3,4,5,6\r\n   \n0.02,1,2,3,4,5,6",
    "CRLF and an empty line": _HEAD + "\r\n0,1,2,3,4,5,6\r\n\r\n0.01, 1 ,2,3,4,5,6\r\n0.02,1,2,3,4,5,6",
    "extra column": _HEAD + ",temperature\n0,1,2,3,4,5,6,20.5\n0.01,1,2,3,4,5,6,20.5\n",
    "underscore": _HEAD + "\n0,1_0,2,3,4,5,6\n0.01,1,2,3,4,5,6\n",
    # 17 significant digits over 600 decades: where a correctly rounded conversion has its hard cases
    "hard digits": _HEAD + "\n" + "\n".join(
        ",".join(f"{v:.17g}" for v in np.random.default_rng(k).standard_normal(7) * 10.0 ** np.random.default_rng(k + 99).integers(-300, 300, 7))
        for k in range(200)
    ) + "\n",
}
NUMBERS_ONLY = {"shortest reprs", "exponents and signs", "CRLF and an empty line", "extra column", "hard digits"}


@pytest.mark.parametrize("name", sorted(PLAIN_TEXTS))
def test_numpys_path_reads_what_pandas_reads(tmp_path, monkeypatch, name):
    """A plain CSV is read with numpy (scenarios.logfields) and pandas is not needed: every column the
    same bits as pandas' parse of the same file, or, where numpy's path declines (text in a number's
    place), pandas' own reading."""
    from northbench.scenarios import logparse

    path = tmp_path / "log.csv"
    path.write_bytes(PLAIN_TEXTS[name].encode())
    names, get, n = logparse._read_table(str(path), "csv")
    with monkeypatch.context() as m:
        m.setattr(logparse, "_plain_csv", lambda path, data: None)
        names_pd, get_pd, n_pd = logparse._read_table(str(path), "csv")
    assert names == names_pd and n == n_pd
    for c in COLUMNS:
        a, bad_a = logparse._to_float(get(c))
        b, bad_b = logparse._to_float(get_pd(c))
        assert bad_a == bad_b
        if a is not None:
            assert same_bits(a, b), c
    declined = logparse._plain_csv(str(path), None) is None
    assert declined == (name == "underscore")  # pandas refuses 1_0; numpy's path leaves it to pandas
    # numbers in every field: numpy's C reader (the rest: numpy's field reader), the same bits either way
    raw = PLAIN_TEXTS[name].encode()
    body = raw[raw.index(b"\n") + 1 :]
    fast = logparse._numbers_only(body if body.endswith(b"\n") else body + b"\n", len(names))
    assert (fast is not None) == (name in NUMBERS_ONLY), name
    if fast is not None:
        for j, c in enumerate(names):
            if c in COLUMNS:
                assert same_bits(fast[:, j], logparse._to_float(get_pd(c))[0]), c


def test_reading_a_plain_csv_imports_no_pandas(tmp_path, rec):
    """``read_log`` of a plain CSV (what ``northbench align LOG`` does first) does not import pandas:
    ~0.5 s of a whole command's start-up."""
    import subprocess
    import sys

    path = tmp_path / "log.csv"
    write_log(rec, path)
    code = f"import sys; from northbench.scenarios.logio import read_log; read_log({str(path)!r}); print('pandas' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "False"
