"""The streaming contract (estimators.streaming): samples pushed in chunks answer as the batch ``align``
on the same prefix — to 1e-9 rad for the filters (the same steps in the same order), within 0.01σ for
isam2 (the same graph; the order of relinearisations and global checks depends on when answers are
asked for). Batch-only estimators are refused with their reason. The bins of a stream are the bins of
the record; the growing spatial graph is the spatial graph of the concatenated bins.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from northbench.estimators import registry
from northbench.estimators.base import UnsupportedInput
from northbench.estimators.growing_graph import GrowingFactors
from northbench.estimators.preintegration import preintegrate
from northbench.estimators.spatial_graph import SpatialFactors
from northbench.estimators.streaming import BinStream, make_follower, streamable
from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios.record import ImuRecord
from northbench.scenarios.sensors import sensor_model

FILTER_TOL_RAD = 1e-9
ISAM2_TOL_SIGMA = 0.01


def _slice(rec: ImuRecord, a: int, b: int) -> ImuRecord:
    return ImuRecord(rec.time[a:b], rec.gyro[a:b], rec.accel[a:b], rec.gyro_axes, rec.accel_axes, dict(rec.meta))


@functools.lru_cache(maxsize=None)
def _case(motion: str, axes: str = "xyz", seed: int = 5, duration: float = 240.0, grade: str = "tactical"):
    spec = ScenarioSpec.from_mapping(
        {"motion": motion, "grade": grade, "duration_s": duration, "latitude_deg": 45.0, "heading_deg": 130.0, "gyro_axes": axes}, where="t"
    )
    rec, _ = generate(spec, seed)
    s = sensor_model(grade)
    s = dataclasses.replace(s, gyro=dataclasses.replace(s.gyro, present=rec.gyro_axes))
    return rec, s, np.radians(45.0)


def _stream_and_compare(name: str, rec, sensor, lat, params=None, seed=0, n_checks=5):
    """Push ``rec`` in irregular chunks; at random moments compare the snapshot with a batch run on the
    prefix up to the snapshot's node. Returns the differences (rad) and the batch σ0 (rad) per check."""
    params = params or {}
    rng = np.random.default_rng(seed)
    f = make_follower(registry.make(name, **params), lat, sensor, _slice(rec, 0, 1200))
    i, out = 1200, []
    check_at = set(np.sort(rng.choice(np.arange(rec.n // 3000, rec.n // 1500), n_checks, replace=False)))
    step = 0
    while i < rec.n:
        j = min(rec.n, i + int(rng.integers(1, 3000)))
        f.push(_slice(rec, i, j))
        i, step = j, step + 1
        if step in check_at or i == rec.n:
            snap = f.snapshot()
            k = int(np.searchsorted(rec.time, snap.time + 1e-9))
            b = registry.make(name, **params).align(_slice(rec, 0, k), lat, sensor)
            d = np.array([
                abs(np.angle(np.exp(1j * (snap.heading - b.heading[-1])))),
                abs(np.angle(np.exp(1j * (snap.initial_heading - b.initial_heading[-1])))),
                abs(snap.heading_sigma - b.heading_sigma[-1]),
                abs(snap.initial_heading_sigma - b.initial_heading_sigma[-1]),
                float(np.max(np.abs(snap.gyro_bias - b.gyro_bias[-1]))),
            ])
            out.append((snap.time, d, float(b.initial_heading_sigma[-1]), float(b.heading_sigma[-1])))
    assert len(out) >= 2
    return out


@pytest.mark.parametrize(
    "name,motion,axes,comp",
    [
        ("ekf", "carousel", "xyz", "exact"),
        ("ekf", "random-yaw", "xyz", "zeroth"),
        ("ekf", "carousel", "xz", "exact"),
        ("ukf", "carousel", "xyz", "exact"),
        ("ukf", "carousel", "xz", "zeroth"),
        ("iekf", "random-yaw", "xyz", "exact"),
    ],
)
def test_a_streamed_filter_answers_as_the_batch_filter_on_the_same_prefix(name, motion, axes, comp):
    rec, s, lat = _case(motion, axes)
    for t, d, _, _ in _stream_and_compare(name, rec, s, lat, {"compensation": comp}):
        assert np.all(d[:4] <= FILTER_TOL_RAD), (t, d)
        assert d[4] <= 1e-12, (t, d)  # rad/s


@pytest.mark.parametrize("motion,comp", [("carousel", "exact"), ("random-yaw", "exact"), ("carousel", "zeroth")])
def test_streamed_isam2_answers_within_a_hundredth_of_sigma_of_batch_isam2_on_the_same_prefix(motion, comp):
    rec, s, lat = _case(motion)
    for t, d, s0, s1 in _stream_and_compare("isam2", rec, s, lat, {"compensation": comp}, seed=1):
        assert d[1] <= ISAM2_TOL_SIGMA * s0, (t, d, s0)
        assert d[0] <= ISAM2_TOL_SIGMA * s1, (t, d, s1)
        assert d[3] <= ISAM2_TOL_SIGMA * s0 and d[2] <= ISAM2_TOL_SIGMA * s1, (t, d)


def test_static_isam2_streamed_from_an_unknown_heading_settles_as_the_batch_run():
    rec, s, lat = _case("static", grade="navigation", duration=180.0)
    for t, d, s0, _ in _stream_and_compare("isam2", rec, s, lat, seed=2, n_checks=3):
        assert d[1] <= ISAM2_TOL_SIGMA * s0, (t, d, s0)


@pytest.mark.parametrize("name", ["lm", "coarse", "ekf-rts"])
def test_batch_only_estimators_are_refused_with_their_reason(name):
    est = registry.make(name)
    why = streamable(est)
    assert why and name in why and "\n" not in why
    rec, s, lat = _case("carousel")
    with pytest.raises(UnsupportedInput, match="batch estimator|offers no follower"):
        make_follower(est, lat, s, _slice(rec, 0, 1200))


def test_the_stream_checks_the_model_as_align_does():
    rec, s, lat = _case("carousel", "xz")
    with pytest.raises(UnsupportedInput, match="planar"):
        make_follower(registry.make("isam2"), lat, s, _slice(rec, 0, 1200))
    with pytest.raises(UnsupportedInput, match="pole"):
        make_follower(registry.make("ekf"), np.radians(89.5), s, _slice(rec, 0, 1200))


def test_the_bins_of_a_stream_are_the_bins_of_the_record():
    rec, s, _ = _case("random-yaw")
    whole = preintegrate(rec, 1.0, gyro_noise_density=s.gyro.noise_density, accel_noise_density=s.accel.noise_density)
    bs = BinStream(_slice(rec, 0, 250), 1.0)
    got = []
    rng = np.random.default_rng(3)
    i = 250
    while i < rec.n:
        j = min(rec.n, i + int(rng.integers(1, 700)))
        bs.push(_slice(rec, i, j))
        i = j
        b = bs.take(lambda r: preintegrate(r, 1.0, gyro_noise_density=s.gyro.noise_density, accel_noise_density=s.accel.noise_density))
        if b is not None:
            got.append(b)
    assert sum(b.K for b in got) == whole.K
    assert bs.n_held == 1  # only the last node's sample is held once every bin is out
    for name in ("dt", "dR", "J", "cov", "M", "up", "dfdb", "up_sigma", "t_mid", "specific_force"):
        cat = np.concatenate([getattr(b, name) for b in got])
        np.testing.assert_allclose(cat, getattr(whole, name), rtol=1e-12, atol=1e-15, err_msg=name)
    nt = np.concatenate([got[0].node_time] + [b.node_time[1:] for b in got[1:]])
    np.testing.assert_array_equal(nt, whole.node_time)


@pytest.mark.parametrize("comp", ["exact", "zeroth"])
def test_the_growing_graph_is_the_graph_of_the_concatenated_bins(comp):
    import gtsam

    rec, s, lat = _case("carousel")
    kw = dict(gyro_noise_density=s.gyro.noise_density, accel_noise_density=s.accel.noise_density)
    whole = SpatialFactors(preintegrate(rec, 1.0, **kw), lat, s, comp)
    cuts = [0, 3001, 3901, 12001, rec.n]  # one past a node sample (nodes every 100 samples), and the end
    G = GrowingFactors(preintegrate(_slice(rec, cuts[0], cuts[1]), 1.0, **kw), lat, s, comp)
    for a, b in zip(cuts[1:-1], cuts[2:]):
        G.extend(preintegrate(_slice(rec, a - 1, b), 1.0, **kw))  # a segment starts at the last node's sample
    assert G.bins.K == whole.bins.K
    for name in ("P", "g", "u", "z", "PM", "PG", "sigma"):
        np.testing.assert_allclose(getattr(G.levelling.model, name), getattr(whole.levelling.model, name), rtol=1e-12, atol=1e-14, err_msg=name)
    np.testing.assert_array_equal(G.bins.node_index, whole.bins.node_index)
    k_end = whole.bins.K
    v = whole.initial_values(whole.level_attitude(0.7), np.full(3, 1e-6), k_end)
    e_whole = whole.graph(k_end).error(v)
    e_grow = G.graph(k_end).error(v)
    assert isinstance(v, gtsam.Values)
    assert abs(e_grow - e_whole) <= 1e-9 * max(1.0, e_whole)


def test_the_kit_judges_a_follower_against_the_batch_run_and_catches_one_that_drifts():
    from northbench.estimators.checks import all_checks, check_streaming
    from northbench.estimators.ekf import EKF
    from northbench.estimators.followers import FilterFollower

    assert check_streaming in all_checks(registry.make("ekf"))
    assert check_streaming not in all_checks(registry.make("lm"))
    check_streaming(registry.make("ekf"))

    class Drifting(FilterFollower):
        def _snapshot(self):
            snap = super()._snapshot()
            if snap is not None:
                snap.initial_heading += 0.02 * snap.initial_heading_sigma  # 2 % of σ: more than the kit allows
            return snap

    class DriftingEKF(EKF):
        name = "drifting-ekf"

        def follower(self, latitude, sensor, first):
            return Drifting(self, latitude, sensor, first)

    with pytest.raises(AssertionError, match="initial heading .* differs from the batch run"):
        check_streaming(DriftingEKF())


def test_a_long_isam2_stream_that_marginalises_and_drops_old_bins_still_answers_as_the_batch_run():
    rec, s, lat = _case("carousel", duration=1500.0)
    f = make_follower(registry.make("isam2", stream_window_s=300.0), lat, s, _slice(rec, 0, 1000))
    i = 1000
    while i < rec.n:
        j = min(rec.n, i + 1500)
        f.push(_slice(rec, i, j))
        i = j
        if (i // 1500) % 20 == 0:
            f.snapshot()
    snap = f.snapshot()
    assert f.run.F._buf.base["dt"] > 900  # the bins before the window really were dropped
    assert f.run.isam.smoother.smootherLag() == 300.0
    b = registry.make("isam2").align(rec, lat, s)
    assert abs(snap.initial_heading - b.initial_heading[-1]) <= ISAM2_TOL_SIGMA * b.initial_heading_sigma[-1]
    assert abs(np.angle(np.exp(1j * (snap.heading - b.heading[-1])))) <= ISAM2_TOL_SIGMA * b.heading_sigma[-1]
    assert abs(snap.initial_heading_sigma / b.initial_heading_sigma[-1] - 1.0) <= ISAM2_TOL_SIGMA


def test_a_window_reads_record_nodes_and_refuses_dropped_ones():
    from northbench.estimators.growing_graph import Window

    w = Window(np.arange(10.0, 20.0), 10)  # rows of nodes 10..19
    assert w[12] == 12.0 and w[-1] == 19.0 and list(w[15:17]) == [15.0, 16.0] and w.size == 20
    with pytest.raises(IndexError, match="dropped"):
        w[9]


@pytest.mark.parametrize("name,tol_sigma", [("ekf", None), ("ukf", None), ("isam2", ISAM2_TOL_SIGMA)])
def test_a_finished_stream_takes_in_its_short_last_bin_as_the_batch_run_does(name, tol_sigma):
    rec, s, lat = _case("carousel")
    end = 240 * 100 - 37  # the record ends 0.37 s into a 0.7-s bin
    rec = _slice(rec, 0, end)
    f = make_follower(registry.make(name, bin_s=0.7), lat, s, _slice(rec, 0, 1000))
    for i in range(1000, rec.n, 777):
        f.push(_slice(rec, i, min(rec.n, i + 777)))
    f.finish()
    snap = f.snapshot()
    b = registry.make(name, bin_s=0.7).align(rec, lat, s)
    assert snap.time == pytest.approx(rec.time[-1], abs=1e-12)
    d0 = abs(np.angle(np.exp(1j * (snap.initial_heading - b.initial_heading[-1]))))
    d1 = abs(np.angle(np.exp(1j * (snap.heading - b.heading[-1]))))
    if tol_sigma is None:
        assert d0 <= FILTER_TOL_RAD and d1 <= FILTER_TOL_RAD, (d0, d1)
    else:
        assert d0 <= tol_sigma * b.initial_heading_sigma[-1] and d1 <= tol_sigma * b.heading_sigma[-1], (d0, d1)
