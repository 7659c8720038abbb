"""IMU log reading under corruption (scenarios.logio): any corrupted CSV or Parquet log gives either a
valid record (FRD, strictly increasing time, present axes finite, absent axes NaN) or a one-line
LogError naming the file — nothing else escapes read_log.
"""

from __future__ import annotations

import os
import tempfile

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from northbench.scenarios.logio import LogError, read_log, write_log
from northbench.scenarios.record import ImuRecord
from northbench.scenarios.units import DEG

from .logio_helpers import make_record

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
