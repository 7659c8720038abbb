"""The scenario generator: ``generate(spec, seed) -> (ImuRecord, Truth)``.

Physics (docs/design.md, "Frames and units"): stationary IMU at a fixed place, NED navigation frame, FRD body frame. Row k of
the record is the mean over (t_{k−1}, t_k] (record.py): the gyro row is the rotation vector of the exact
inertial increment C_nb(t_{k−1})ᵀ·Exp(ω_ie^n·dt)·C_nb(t_k), divided by dt (so ω_ib = ω_nb + C_bn ω_ie,
with no coning error); the accelerometer row is the mean specific force C_bn·(−g^n) by the trapezoid
rule, plus, for an IMU away from the centre of rotation, the lever arm's (scenarios.lever_arm). Sensor errors per axis: (1 + scale)·truth + constant bias + Gauss–Markov bias + rate random walk +
white noise of per-sample σ = density/√dt. Every random stream is its own child of the seed's
``SeedSequence``, so adding one error term does not change the others' draws.
"""

from __future__ import annotations

import numpy as np

from . import lever_arm, motion
from .earth import earth_rate_ned, gravity_ned
from .geometry import quat_from_euler_zyx, quat_from_rotvec, quat_mul_components, wrap_angle
from .record import ImuRecord, Truth
from .sensors import SensorModel, TriadErrors
from .spec import ScenarioSpec

# The generator's declared behaviour version: part of every results row's key. Bump it with any change
# that moves a record or its truth (the behaviour lock, tests/test_behaviour_lock.py, names it).
VERSION = "1"

# child streams of a run's SeedSequence
_HEADING, _MOTION, _GYRO_BIAS, _GYRO_NOISE, _GYRO_DRIFT, _ACCEL_BIAS, _ACCEL_NOISE, _ACCEL_DRIFT, _VIBRATION, _GYRO_RRW, _ACCEL_RRW = range(11)


def seed_sequence(seed) -> np.random.SeedSequence:
    """A SeedSequence from an int, a sequence of ints or a SeedSequence (not mutated)."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    return np.random.SeedSequence(seed)


def _child(ss: np.random.SeedSequence, i: int) -> np.random.Generator:
    # derive without mutating ss (SeedSequence.spawn counts children and would change on a second call)
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (i,))))


def attitude_profile(spec: ScenarioSpec, t: np.ndarray, rng: np.random.Generator, heading0: float):
    """(roll, pitch, yaw) in rad at times t (s from the record start) for the spec's motion."""
    n = t.size
    roll = np.full(n, np.radians(spec.roll_deg))
    pitch = np.full(n, np.radians(spec.pitch_deg))
    if spec.motion == "static":
        yaw = np.zeros(n)
    elif spec.motion == "carousel":
        yaw = np.radians(spec.yaw_rate_deg_s) * t
    elif spec.motion == "maytag":
        yaw = motion.maytag_yaw(t, spec.maytag_positions, spec.maytag_dwell_s, np.radians(spec.maytag_turn_rate_deg_s))
    elif spec.motion == "random-yaw":
        yaw = motion.random_yaw(t, rng, spec.bandwidth, spec.duration_s)
    elif spec.motion == "sway":
        amp, period = spec.sway()
        r, p, yaw = motion.sway(t, rng, amp, period)
        roll, pitch = roll + r, pitch + p
    elif spec.motion == "profile":
        table = motion.load_profile(spec.profile)
        r, p, y = motion.profile_attitude(t, table)
        roll, pitch, yaw = roll + r, pitch + p, y - y[np.searchsorted(t, 0.0)]
    else:  # pragma: no cover - validated by the spec
        raise ValueError(spec.motion)
    if spec.tilt_deg > 0:
        rms = np.radians(spec.tilt_deg)
        roll = roll + motion.random_tilt(t, rng, rms, spec.tilt_bandwidth_hz, spec.duration_s)
        pitch = pitch + motion.random_tilt(t, rng, rms, spec.tilt_bandwidth_hz, spec.duration_s)
    if spec.tilt_drift_deg_h:
        pitch = pitch + np.radians(spec.tilt_drift_deg_h) / 3600.0 * t
    return roll, pitch, heading0 + yaw


def _apply_errors(true: np.ndarray, e: TriadErrors, dt: float, rng_bias, rng_noise, rng_drift, rng_walk):
    """Measured = (1+s)·true + bias + GM + RRW + white. Returns (measured, constant bias, total bias over time)."""
    n = true.shape[0]
    b0 = np.asarray(e.bias) if e.bias is not None else rng_bias.standard_normal(3) * np.asarray(e.bias_sigma)
    white = rng_noise.standard_normal((n, 3)) * (np.asarray(e.noise_density) / np.sqrt(dt))
    drift = np.zeros((n, 3))
    inst = np.asarray(e.instability)
    if np.any(inst > 0):
        from scipy.signal import lfilter  # imported on use: scipy.signal costs most of a second to import

        tau = np.asarray(e.correlation_time)
        phi = np.exp(-dt / tau)
        w = rng_drift.standard_normal((n, 3))
        x0 = rng_drift.standard_normal(3) * inst  # stationary start
        for i in np.flatnonzero(inst > 0):
            q = inst[i] * np.sqrt(1.0 - phi[i] ** 2)
            drift[:, i], _ = lfilter([q], [1.0, -phi[i]], w[:, i], zi=[phi[i] * x0[i]])
    K = np.asarray(e.random_walk)
    if np.any(K > 0):
        drift += np.cumsum(rng_walk.standard_normal((n, 3)) * (K * np.sqrt(dt)), axis=0)
    bias_t = b0 + drift
    measured = true * (1.0 + np.asarray(e.scale_factor)) + bias_t + white
    measured[:, ~np.asarray(e.present)] = np.nan
    return measured, b0, bias_t


def _rates_and_up(q: np.ndarray, q_earth: np.ndarray, dt: float, up_n: np.ndarray):
    """ω_ib^b over each interval, the rotation vector of q*_{k−1} ⊗ q_earth ⊗ q_k divided by dt (n, 3),
    and C_bn·up_n at each attitude (n+1, 3), from scalar-last q (n+1, 4): component arrays, no stacking."""
    x, y, z, w = np.ascontiguousarray(q.T)
    a = quat_mul_components((-x[:-1], -y[:-1], -z[:-1], w[:-1]), tuple(float(c) for c in q_earth))  # q*_{k−1} ⊗ q_earth
    dx, dy, dz, dw = quat_mul_components(a, (x[1:], y[1:], z[1:], w[1:]))
    sgn = np.where(dw < 0, -1.0, 1.0)  # shortest rotation
    s = np.sqrt(dx * dx + dy * dy + dz * dz)
    aw_ = np.abs(dw)
    small = s < 1e-8
    k = np.where(small, 2.0 / np.where(aw_ == 0, 1.0, aw_), 2.0 * np.arctan2(s, aw_) / np.where(small, 1.0, s)) * (sgn / dt)
    omega = np.empty((dx.size, 3))
    omega[:, 0], omega[:, 1], omega[:, 2] = dx * k, dy * k, dz * k
    # C_qᵀ·v = v + w·t − u×t with t = 2·(v × u)
    vx, vy, vz = (float(c) for c in up_n)
    tx, ty, tz = 2.0 * (vy * z - vz * y), 2.0 * (vz * x - vx * z), 2.0 * (vx * y - vy * x)
    up = np.empty((x.size, 3))
    up[:, 0] = vx + w * tx - (y * tz - z * ty)
    up[:, 1] = vy + w * ty - (z * tx - x * tz)
    up[:, 2] = vz + w * tz - (x * ty - y * tx)
    return omega, up


def generate(spec: ScenarioSpec, seed=0) -> tuple[ImuRecord, Truth]:
    """Simulate one run of ``spec``. Same spec and seed → bit-identical arrays."""
    ss = seed_sequence(seed)
    rate = float(spec.rate_hz)
    dt = 1.0 / rate
    n = int(round(spec.duration_s * rate)) + 1
    t_ext = np.arange(-1, n) * dt  # t_{−1} .. t_{n−1}: row k covers (t_{k−1}, t_k]
    lat = spec.latitude
    heading0 = np.radians(spec.heading_deg) if spec.heading_deg is not None else _child(ss, _HEADING).uniform(-np.pi, np.pi)
    lever = spec.lever_arm()
    if lever is None:
        roll, pitch, yaw = attitude_profile(spec, t_ext, _child(ss, _MOTION), heading0)
        q = quat_from_euler_zyx(roll, pitch, yaw)  # C_nb at t_{−1} .. t_{n−1}
    else:  # one sample more on each side, for the lever arm's central differences
        roll, pitch, yaw = attitude_profile(spec, np.arange(-2, n + 1) * dt, _child(ss, _MOTION), heading0)
        q_wide = quat_from_euler_zyx(roll, pitch, yaw)  # t_{−2} .. t_n
        roll, pitch, yaw, q = roll[1:-1], pitch[1:-1], yaw[1:-1], q_wide[1:-1]
    q_earth = quat_from_rotvec(earth_rate_ned(lat) * dt)
    omega, up_body = _rates_and_up(q, q_earth, dt, -gravity_ned(lat))

    f = 0.5 * (up_body[:-1] + up_body[1:])
    if lever is not None:
        f = f + lever_arm.specific_force(q_wide, lever, dt, earth_rate_ned(lat))
    sensor: SensorModel = spec.sensor_model()
    gyro, gb0, gbt = _apply_errors(omega, sensor.gyro, dt, _child(ss, _GYRO_BIAS), _child(ss, _GYRO_NOISE), _child(ss, _GYRO_DRIFT), _child(ss, _GYRO_RRW))
    if spec.vibration_m_s2 > 0:
        f = f + _child(ss, _VIBRATION).standard_normal(f.shape) * spec.vibration_m_s2
    accel, ab0, abt = _apply_errors(f, sensor.accel, dt, _child(ss, _ACCEL_BIAS), _child(ss, _ACCEL_NOISE), _child(ss, _ACCEL_DRIFT), _child(ss, _ACCEL_RRW))
    t = t_ext[1:]
    record = ImuRecord(
        time=t,
        gyro=gyro,
        accel=accel,
        gyro_axes=sensor.gyro.present,
        accel_axes=sensor.accel.present,
        meta={"source": "northbench.scenarios", "rate_hz": rate},
    )
    truth = Truth(
        time=t,
        roll=roll[1:],
        pitch=pitch[1:],
        yaw=wrap_angle(yaw[1:]),
        latitude=lat,
        gyro_bias=gb0,
        accel_bias=ab0,
        gyro_bias_t=gbt,
        accel_bias_t=abt,
        gyro_scale=np.asarray(sensor.gyro.scale_factor),
        accel_scale=np.asarray(sensor.accel.scale_factor),
        sensor=sensor,
        spec=spec.to_dict(),
    )
    return record, truth
