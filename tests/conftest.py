"""Fixtures shared by several test modules: the IMU log I/O tests' record and its table."""

from __future__ import annotations

import pandas as pd
import pytest

from northbench.scenarios.record import ImuRecord

from .logio_helpers import frame_of, make_record


@pytest.fixture(scope="module")
def rec() -> ImuRecord:
    return make_record()


@pytest.fixture
def good_df(rec) -> pd.DataFrame:
    return frame_of(rec)
