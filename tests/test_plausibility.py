"""scenarios.plausibility and estimators.deadline: each check on data built with a known flaw, and no
false alarm on what the simulator produces."""

from __future__ import annotations

import threading
import time
import warnings

import numpy as np
import pytest

from northbench.estimators.deadline import SAFETY_FACTOR, DeadlineExceeded, expected_seconds, run_deadline
from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios import plausibility as P
from northbench.scenarios.earth import OMEGA_IE, earth_rate_ned
from northbench.scenarios.logio import FRAMES, read_log, write_log
from northbench.scenarios.units import DEG, HOUR

ARW = DEG / np.sqrt(HOUR)  # 1 deg/rt-h in rad/rt-s


def errors(found):
    return [f.message for f in found if f.level == "error"]


def warns(found):
    return [f.message for f in found if f.level == "warning"]


# ------------------------------------------------------------------------------------ sample period


@pytest.mark.parametrize("unit,scale", [("ms", 1e3), ("us", 1e6), ("ns", 1e9)])
def test_time_in_sub_units_refused_with_the_unit_named(unit, scale):
    found = P.check_sampling(0.01 * scale, 300.0 * scale)  # a 300-s 100-Hz log, time × scale
    (msg,) = errors(found)
    assert f"--time-units {unit} (100 Hz, 300 s)" in msg and "slower than any IMU" in msg


def test_stated_seconds_turn_a_slow_rate_into_a_warning():
    assert errors(P.check_sampling(10.0, 36000.0))
    found = P.check_sampling(10.0, 36000.0, time_units="s")
    assert not errors(found) and "--time-units s" in warns(found)[0]


def test_one_hertz_is_warned_not_refused():
    found = P.check_sampling(1.0, 600.0)
    assert not errors(found)
    (msg,) = warns(found)
    assert "1 Hz" in msg and "unusually low" in msg
    assert "--time-units" not in msg  # the ms reading would leave a 0.6-s record: not suggested
    assert "--time-units ms (1000 Hz, 60 s)" in warns(P.check_sampling(1.0, 60000.0))[0]


@pytest.mark.parametrize("period", [1e-4, 1e-3, 0.01, 0.1])
def test_usual_rates_and_lengths_pass(period):
    assert P.check_sampling(period, 4 * 3600.0) == []


def test_days_need_a_flag():
    (msg,) = errors(P.check_sampling(0.01, 3 * 86400.0))
    assert "3 days" in msg and "--allow-long" in msg
    assert P.check_sampling(0.01, 3 * 86400.0, allow_long=True) == []
    assert P.check_sampling(0.01, 20 * 3600.0) == []  # hours are fine


def test_candidates_only_give_usual_rates():
    assert P.time_unit_candidates(0.01) == []  # a genuine 100-Hz period has no other reading
    assert [u for u, _ in P.time_unit_candidates(10.0)] == ["ms"]
    assert [u for u, _ in P.time_unit_candidates(1e4)] == ["us"]  # 100 Hz; ms (0.1 Hz) and ns (100 kHz) are no IMU rates
    assert all(P.USUAL_RATE_HZ[0] <= hz <= P.USUAL_RATE_HZ[1] for _, hz in P.time_unit_candidates(1e4))


# ------------------------------------------------------------------------------------ gyro noise


@pytest.mark.parametrize("rate_hz", [1.0, 100.0, 1000.0])
@pytest.mark.parametrize("arw_deg_rt_h", [0.01, 0.8])
def test_implied_arw_recovers_the_density(rate_hz, arw_deg_rt_h):
    rng = np.random.default_rng(4)
    n, N = 6000, arw_deg_rt_h * ARW
    gyro = earth_rate_ned(0.7) + rng.normal(0, N * np.sqrt(rate_hz), (n, 3))
    accel = np.array([0, 0, -9.8]) + rng.normal(0, 1e-3, (n, 3))
    est = P.implied_gyro_arw(gyro, (True,) * 3, 1 / rate_hz, accel, (True,) * 3)
    assert 0.6 * N < est < 1.2 * N  # the quietest window of the quietest axis: biased low, never high
    # the same samples read at a period 1000× too long (time in ms read as s) imply √1000× the noise
    assert P.implied_gyro_arw(gyro, (True,) * 3, 1000 / rate_hz) == pytest.approx(est * np.sqrt(1000), rel=1e-9)


def test_noise_warning_names_the_ms_reading():
    rng = np.random.default_rng(5)
    gyro = rng.normal(0, 0.8 * ARW * np.sqrt(1000), (60000, 3))  # consumer gyro at 1 kHz, time in ms
    (msg,) = warns(P.check_gyro_noise(gyro, (True,) * 3, 1.0, 60000.0))
    assert "at the stated 1 Hz" in msg and "--time-units ms (1000 Hz)" in msg
    assert P.check_gyro_noise(gyro, (True,) * 3, 1e-3, 60.0) == []


# ------------------------------------------------------------------------------------ frame


def _static_frd(n=3000, tilt_deg=20.0, vib=1.0, seed=0):
    """Specific force of a unit rocking by ±tilt_deg about x and y with vibration (m/s² RMS)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 100.0
    r, p = np.radians(tilt_deg) * np.sin(0.3 * t), np.radians(tilt_deg) * np.cos(0.2 * t)
    g = 9.8
    f = np.column_stack([g * np.sin(p), -g * np.sin(r) * np.cos(p), -g * np.cos(r) * np.cos(p)])
    return f + rng.normal(0, vib, f.shape)


def _to_frame(f_frd, frame):
    perm, signs = FRAMES[frame]
    return f_frd[:, list(perm)] * np.asarray(signs)  # the map is its own inverse


@pytest.mark.parametrize("written", ["FRD", "RFU", "FLU"])
@pytest.mark.parametrize("claimed", ["FRD", "RFU", "FLU"])
def test_frame_from_gravity(written, claimed):
    raw = _to_frame(_static_frd(), written)
    found = P.check_frame(raw, (True,) * 3, claimed, FRAMES)
    z_up = {"FRD": False, "RFU": True, "FLU": True}
    if z_up[written] == z_up[claimed]:
        assert found == []  # RFU and FLU differ by a 90° turn about z: gravity cannot tell them apart
    else:
        (f,) = found
        assert f.level == "error" and f"--frame {written}" in f.message


@pytest.mark.parametrize("axis", [0, 1])
def test_vertical_x_or_y_warned(axis):
    """No supported frame has a vertical x or y axis, but a unit on its side is a real mounting: a warning."""
    raw = _static_frd(tilt_deg=5.0)
    raw[:, [axis, 2]] = raw[:, [2, axis]]
    out = P.check_frame(raw, (True,) * 3, "FRD", FRAMES)
    assert not errors(out) and len(out) == 1 and out[0].level == "warning"
    assert f"accel_{'xy'[axis]}" in out[0].message and "reorder them so that z is vertical" in out[0].message


def test_a_stated_frame_contradicted_by_gravity_is_warned_not_refused():
    raw = -_static_frd()  # z up: an RFU/FLU log, or an FRD unit upside down
    assert errors(P.check_frame(raw, (True,) * 3, "FRD", FRAMES))
    out = P.check_frame(raw, (True,) * 3, "FRD", FRAMES, explicit=True)
    assert not errors(out) and "upside down" in out[0].message


def test_tumbling_or_partial_accel_not_judged():
    rng = np.random.default_rng(1)
    tumbling = rng.normal(size=(2000, 3))
    assert P.check_frame(tumbling, (True,) * 3, "FRD", FRAMES) == []
    assert P.check_frame(-_static_frd(), (True, False, True), "FRD", FRAMES) == []


# ------------------------------------------------------------------------------------ Earth rate


def test_earth_rate_floor():
    rng = np.random.default_rng(2)
    n, dt = 30000, 0.01
    t = np.arange(n) * dt
    bias = np.full(3, 1.0 * DEG / HOUR)  # tactical: 1 deg/h
    N = np.full(3, 0.01 * ARW)
    gyro = earth_rate_ned(0.7) + bias + rng.normal(0, N[0] / np.sqrt(dt), (n, 3))
    assert P.check_earth_rate(t, gyro, (True,) * 3, bias, N) == []
    # turning only adds to the magnitude: a carousel passes
    spin = gyro + np.array([0, 0, np.radians(6.0)])
    assert P.check_earth_rate(t, spin, (True,) * 3, bias, N) == []
    # increments read as rates: ω·dt, far below the Earth rate
    (msg,) = errors(P.check_earth_rate(t, gyro * dt, (True,) * 3, bias, N))
    assert "--increments" in msg and "below the Earth rate" in msg
    # a consumer bias can hide the Earth rate: no judgement
    assert P.check_earth_rate(t, gyro * dt, (True,) * 3, np.full(3, 3600 * DEG / HOUR), N) == []
    assert OMEGA_IE > 0


# ------------------------------------------------------------------------------------ simulator logs


SIM = [
    dict(motion="static", grade="navigation"),
    dict(motion="static", grade="consumer", tilt_deg=45),
    dict(motion="carousel", yaw_rate_deg_s=90, grade="tactical", tilt_deg=45),
    dict(motion="maytag", grade="industrial", tilt_deg=10),
    dict(motion="random-yaw", bandwidth=10, grade="nav-heading", tilt_deg=45),
    dict(motion="static", grade="fog", tilt_drift_deg_h=360, duration_s=1800),
]


@pytest.mark.parametrize("rate_hz", [1, 100, 2000])
@pytest.mark.parametrize("case", SIM, ids=lambda c: "-".join(str(v) for v in c.values()))
def test_no_false_alarm_on_simulated_logs(tmp_path, case, rate_hz):
    d = {"duration_s": 600 if rate_hz <= 100 else 30, "latitude_deg": 60, **case, "rate_hz": rate_hz}
    if rate_hz > 100:
        d["duration_s"] = 30
    rec, truth = generate(ScenarioSpec.from_mapping(d), 3)
    p = tmp_path / "sim.parquet"
    write_log(rec, p)
    seen = []
    read_log(p, on_warning=seen.append)
    if rate_hz < P.COARSE_RATE_HZ:
        assert len(seen) == 1 and "unusually low" in seen[0]
    else:
        assert seen == []
    s = truth.sensor.gyro
    assert P.check_earth_rate(rec.time, rec.gyro, rec.gyro_axes, s.bias_sigma, s.noise_density) == []


# ------------------------------------------------------------------------------------ deadline


def test_deadline_stops_a_run():
    t0 = time.process_time()  # the deadline counts CPU time, so does this (a loaded machine stretches wall time)
    with pytest.raises(DeadlineExceeded) as ei:
        with run_deadline(0.2, "spin on nothing"):
            while True:
                sum(range(1000))
    took = time.process_time() - t0
    assert 0.19 < took < 1.0
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith("spin on nothing: stopped after 0.2 s")


def test_deadline_swallowed_once_fires_again():
    """A raise that lands where it cannot propagate (a gc callback, a __del__) is lost; the timer
    repeats, so the run is still stopped. Here the block itself swallows the first one."""
    swallowed = 0
    t0 = time.process_time()
    with pytest.raises(DeadlineExceeded):
        with run_deadline(0.1, "spin"):
            while True:
                try:
                    while True:
                        sum(range(1000))
                except DeadlineExceeded:
                    swallowed += 1
                    if swallowed > 1:
                        raise
    assert swallowed == 2 and 0.19 < time.process_time() - t0 < 1.0


def test_deadline_quiet_when_met_and_restores_handler():
    import signal

    before = signal.getsignal(signal.SIGPROF)
    with run_deadline(5.0, "quick"):
        x = sum(range(100))
    assert x == 4950 and signal.getsignal(signal.SIGPROF) is before
    assert signal.getitimer(signal.ITIMER_PROF)[0] == 0.0


def test_deadline_counts_cpu_time_not_waiting():
    # a run that waits (for a core, for I/O) is not a run that costs too much
    with run_deadline(0.2, "sleeps"):
        time.sleep(0.5)


def test_deadline_off_the_main_thread_does_nothing():
    out = []

    def work():
        with run_deadline(0.05, "thread"):
            time.sleep(0.2)
        out.append("done")

    th = threading.Thread(target=work)
    th.start()
    th.join()
    assert out == ["done"]


def test_expected_seconds_grows_with_the_record():
    base = expected_seconds(60001, 600.0, 1.0)
    assert base >= SAFETY_FACTOR * 2.0
    assert expected_seconds(600001, 600.0, 1.0) > base  # more samples
    assert expected_seconds(60001, 600.0, 0.1) > base  # more bins
    assert expected_seconds(60001, 600.0, None) > base  # a filter: one step per sample
    # a time column in ms makes the same samples 1000× the bins, but a bin holds at least one sample
    assert expected_seconds(30001, 300000.0, 1.0) == expected_seconds(30001, 300000.0, 0.001)


def test_warnings_default_to_the_warnings_module(tmp_path):
    rec, _ = generate(ScenarioSpec.from_mapping({"motion": "static", "rate_hz": 1, "duration_s": 300}), 1)
    p = tmp_path / "slow.csv"
    write_log(rec, p)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        read_log(p)
    assert any("unusually low" in str(x.message) for x in w)
