"""How much the bound stops being a bound on a swaying base whose accelerations nobody models.

    python benchmarks/sway_lever_arm.py [--runs 20] [--grade navigation] [--lever 10]

A moored ship's rotation (roll ±5° at 10 s, pitch ±2° at 8 s, yaw ±1° at 12 s, random phases per run)
is simulated through the generator's ``profile`` motion. The same records are then aligned twice:
as generated (the sensor at the centre of rotation), and with the specific force of a sensor
``--lever`` metres above that centre added to the accelerometers: f = ω̇×r + ω×(ω×r) in the body frame
(FRD, r = (0, 0, −lever)), the mean of each sample interval taken as the velocity increment
C·(ω×r) over it. The generator does not simulate this yet (the ``sway`` motion of the field methods'
issue). Every estimator is judged against the Cramér–Rao bound of the sensor model, which does not
know the disturbance either. Printed per estimator and lever arm: RMS of the initial heading after
10 min over the bound, and the mean NEES (1 ± its 99.9 % χ² band when σ is the error).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

AMPLITUDES_DEG = (5.0, 2.0, 1.0)  # roll, pitch, yaw
PERIODS_S = (10.0, 8.0, 12.0)


def sway_profile(duration_s: float, rng: np.random.Generator, rate_hz: float = 20.0):
    """(t, roll, pitch, yaw) in s and degrees: sinusoids with random phases."""
    t = np.arange(0.0, duration_s + 2.0, 1.0 / rate_hz)
    phases = rng.uniform(0.0, 2 * np.pi, 3)
    ang = [a * np.sin(2 * np.pi * t / p + ph) for a, p, ph in zip(AMPLITUDES_DEG, PERIODS_S, phases)]
    return t, *ang


def lever_arm_specific_force(truth, lever_b: np.ndarray) -> np.ndarray:
    """Mean specific force (m/s², body FRD) over each sample interval of a sensor at ``lever_b`` (m) from the
    centre of rotation, which does not move: Δ(C·(ω×r))/Δt rotated into the interval's mid-body frame."""
    from northbench.scenarios.earth import attitude_from_euler

    t = truth.time
    C = attitude_from_euler(truth.roll, truth.pitch, truth.yaw).as_matrix().reshape(-1, 3, 3)  # C_nb per sample
    p = C @ lever_b  # sensor position in n relative to the centre
    v = np.gradient(p, t, axis=0, edge_order=2)  # velocity at the samples
    f = np.zeros_like(p)
    dv = np.diff(v, axis=0) / np.diff(t)[:, None]  # mean acceleration over (t_{k-1}, t_k]
    Cm = 0.5 * (C[1:] + C[:-1])  # mid-interval attitude (first order: the sway turns < 0.1° per sample)
    f[1:] = np.einsum("kji,kj->ki", Cm, dv)
    f[0] = f[1]
    return f


def _make(make, spec: str):
    name, _, kv = spec.partition(":")
    params = {k: (int(v) if v.isdigit() else float(v)) for k, v in (p.split("=") for p in kv.split(";") if p)}
    return make(name, **params)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--grade", default="navigation")
    ap.add_argument("--lever", type=float, default=10.0, help="height of the sensor above the centre of rotation (m)")
    ap.add_argument("--estimators", default="isam2,ekf,zupt-kf,compass-loop,inertial-frame",
                    help="comma-separated names, each optionally NAME:PARAM=VALUE (e.g. zupt-kf:velocity_sigma=0.45)")
    a = ap.parse_args(argv)

    from scipy import stats

    from northbench.estimators.registry import make
    from northbench.scenarios import ScenarioSpec, generate
    from northbench.scenarios.crlb import heading_bound
    from northbench.scenarios.geometry import wrap_angle
    from northbench.scenarios.record import ImuRecord

    names = a.estimators.split(",")
    T = 600.0
    lever_b = np.array([0.0, 0.0, -a.lever])
    res = {(n, L): ([], []) for n in names for L in (0.0, a.lever)}
    with tempfile.TemporaryDirectory() as tmp:
        for run in range(a.runs):
            rng = np.random.default_rng(1000 + run)
            path = Path(tmp) / f"sway{run}.csv"
            t, r, p, y = sway_profile(T, rng)
            np.savetxt(path, np.column_stack([t, r, p, y]), delimiter=",", header="time,roll,pitch,yaw", comments="")
            spec = ScenarioSpec(motion="profile", profile=str(path), grade=a.grade, latitude_deg=40.0, duration_s=T)
            rec, truth = generate(spec, run)
            bound = float(heading_bound(truth, eval_times=[T]).initial[-1])
            f_lever = lever_arm_specific_force(truth, lever_b)
            for L, accel in ((0.0, rec.accel), (a.lever, rec.accel + f_lever)):
                r2 = ImuRecord(rec.time, rec.gyro, accel, rec.gyro_axes, rec.accel_axes, dict(rec.meta))
                for n in names:
                    e = _make(make, n).align(r2, truth.latitude, truth.sensor.prior(), [T])
                    err = float(wrap_angle(e.initial_heading[-1] - truth.heading0))
                    res[(n, L)][0].append(err / bound)
                    res[(n, L)][1].append((err / e.initial_heading_sigma[-1]) ** 2)
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], a.runs) / a.runs
    print(f"{a.runs} runs, {a.grade} grade, 10 min; sway roll/pitch/yaw ±{AMPLITUDES_DEG} deg at {PERIODS_S} s; NEES band [{lo:.2f}, {hi:.2f}]")
    print(f"{'estimator':16s} {'lever 0 m: RMS/bound':>22s} {'NEES':>7s} {'lever ' + format(a.lever, 'g') + ' m: RMS/bound':>24s} {'NEES':>9s}")
    for n in names:
        row = []
        for L in (0.0, a.lever):
            z, q = (np.array(x) for x in res[(n, L)])
            row += [float(np.sqrt(np.mean(z**2))), float(np.mean(q))]
        print(f"{n:16s} {row[0]:22.3g} {row[1]:7.3g} {row[2]:24.3g} {row[3]:9.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
