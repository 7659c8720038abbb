"""Benchmarks, measured side by side in one process and reported as ratios (the machine is shared).

    python benchmarks/run.py [--quick] [--only NAME ...]

Prints one line per benchmark and a Markdown table for benchmarks/RESULTS.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from northbench.scenarios.geometry import wrap_angle

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def best_of(fn, repeat=5):
    """Minimum wall time of `repeat` calls (s): the least disturbed by other load."""
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return min(out)


def record_10min(motion="carousel", grade="tactical", **kw):
    from northbench.scenarios import ScenarioSpec, generate

    spec = ScenarioSpec(motion=motion, grade=grade, duration_s=600.0, rate_hz=100.0, heading_deg=30.0, **kw)
    return spec, generate(spec, 1)


def bench_preintegration(rows, quick):
    import gtsam

    from northbench.estimators.preintegration import preintegrate

    spec, (rec, tr) = record_10min(motion="random-yaw", tilt_deg=2.0)
    N = np.asarray(tr.sensor.gyro.noise_density)
    p = gtsam.PreintegratedRotationParams()
    p.setGyroscopeCovariance(np.diag(N**2))

    def ours():  # what gtsam computes: ΔR, bias Jacobian, covariance (and the Earth-rate matrix M), numpy kernel
        return preintegrate(rec, 1.0, gyro_noise_density=N, levelling=False, kernel="numpy")

    def ours_full():  # plus the levelling summaries every spatial estimator uses
        return preintegrate(rec, 1.0, gyro_noise_density=N, accel_noise_density=np.asarray(tr.sensor.accel.noise_density), kernel="numpy")

    def compiled():  # the same by the compiled per-sample pass: what the estimators call
        return preintegrate(rec, 1.0, gyro_noise_density=N, levelling=False)

    def compiled_full():
        return preintegrate(rec, 1.0, gyro_noise_density=N, accel_noise_density=np.asarray(tr.sensor.accel.noise_density))

    def theirs():
        out = []
        t, g = rec.time, rec.gyro
        for k in range(600):
            pim = gtsam.PreintegratedAhrsMeasurements(p, np.zeros(3))
            for s in range(k * 100 + 1, k * 100 + 101):
                pim.integrateMeasurement(g[s], t[s] - t[s - 1])
            out.append(pim)
        return out

    a = best_of(ours, 3 if quick else 9)
    b = best_of(theirs, 1 if quick else 3)
    c = best_of(ours_full, 3 if quick else 9)
    d = best_of(compiled, 3 if quick else 9)
    e = best_of(compiled_full, 3 if quick else 9)
    bins, pims = ours(), theirs()
    err = max(np.linalg.norm(gtsam.Rot3.Logmap(pims[k].deltaRij().between(gtsam.Rot3(bins.dR[k])))) for k in range(600))
    cov = max(np.linalg.norm(pims[k].preintMeasCov() - bins.cov[k]) / np.linalg.norm(pims[k].preintMeasCov()) for k in range(600))
    rows.append(("preintegration, 60,000 samples into 1-s bins: dR, bias Jacobian, covariance (numpy kernel vs gtsam fed sample by sample)", f"{a*1e3:.1f} ms vs {b*1e3:.1f} ms", f"{b/a:.1f}x faster", f"max dR difference {err:.1e} rad, covariance {cov:.0e} relative", ">= 30x"))
    rows.append(("same, with the levelling summaries (accelerometer) every spatial estimator uses", f"{c*1e3:.1f} ms vs {b*1e3:.1f} ms", f"{b/c:.1f}x faster", "", ""))
    cb = compiled()
    err_c = max(np.linalg.norm(gtsam.Rot3.Logmap(pims[k].deltaRij().between(gtsam.Rot3(cb.dR[k])))) for k in range(600))
    cov_c = max(np.linalg.norm(pims[k].preintMeasCov() - cb.cov[k]) / np.linalg.norm(pims[k].preintMeasCov()) for k in range(600))
    rows.append(("preintegration as above by the compiled kernel (estimators._preintegral_sums, Cython; what the estimators call)", f"{d*1e3:.1f} ms vs {b*1e3:.1f} ms", f"{b/d:.1f}x faster", f"max dR difference {err_c:.1e} rad, covariance {cov_c:.0e} relative", ">= 30x"))
    rows.append(("same, with the levelling summaries, compiled against numpy", f"{e*1e3:.1f} ms vs {c*1e3:.1f} ms", f"{c/e:.1f}x faster", "", ""))


def bench_chain(rows, quick):
    """The gyro chain's recursions (estimators.chain), compiled against the numpy path, at the sizes the
    paper's spatial runs use: the coarse heading profile (36 starts, 60 bins of 10 s) and one start over a
    10-min record in 1-s and 0.1-s bins."""
    from northbench.estimators.chain import linear_chains, prefix_products, zeroth_chains
    from northbench.scenarios.earth import earth_rate_ned
    from northbench.scenarios.geometry import so3_exp
    from northbench.scenarios.measurement import earth_turn

    rng = np.random.default_rng(2)
    omega = earth_rate_ned(np.radians(40.0))
    n_rep = 5 if quick else 20
    for m, n, dt in ((36, 60, 10.0), (1, 600, 1.0)):
        R0 = so3_exp(rng.normal(size=(m, 3)))
        theta = rng.normal(scale=0.3, size=(m, n, 3))
        dts = np.full(n, dt)
        P = np.swapaxes(earth_turn(omega, np.arange(n + 1) * dt), 1, 2)
        a = best_of(lambda: zeroth_chains(R0, theta, dts, omega), n_rep)
        b = best_of(lambda: zeroth_chains(R0, theta, dts, omega, P=P, kernel="numpy"), n_rep)
        d = np.abs(zeroth_chains(R0, theta, dts, omega) - zeroth_chains(R0, theta, dts, omega, P=P, kernel="numpy")).max()
        rows.append((f"zeroth-order gyro chain, {m} start(s) x {n} bins of {dt:g} s, compiled (estimators._chain_recursions) vs numpy sweeps", f"{a*1e3:.3f} ms vs {b*1e3:.2f} ms", f"{b/a:.0f}x faster", f"max difference {d:.0e}", ""))
    A = so3_exp(rng.normal(scale=0.01, size=(1, 6000, 3)))
    a, b = best_of(lambda: prefix_products(A), n_rep), best_of(lambda: prefix_products(A, "numpy"), n_rep)
    d = np.abs(prefix_products(A) - prefix_products(A, "numpy")).max()
    rows.append(("prefix products of the exact chain, 6,000 bins (0.1 s over 10 min), compiled vs numpy log-depth scan", f"{a*1e3:.3f} ms vs {b*1e3:.2f} ms", f"{b/a:.0f}x faster", f"max difference {d:.0e}", ""))
    T = so3_exp(rng.normal(scale=0.2, size=(36, 59, 3)))
    G = rng.normal(size=(36, 59, 3, 3))
    D0 = so3_exp(rng.normal(size=(36, 3)))
    a, b = best_of(lambda: linear_chains(T, G, D0), n_rep), best_of(lambda: linear_chains(T, G, D0, "numpy"), n_rep)
    d = max(np.abs(x - y).max() / max(1.0, np.abs(y).max()) for x, y in zip(linear_chains(T, G, D0), linear_chains(T, G, D0, "numpy")))
    rows.append(("linearised zeroth-order chain's sensitivities, 36 starts x 60 bins, compiled vs numpy", f"{a*1e3:.3f} ms vs {b*1e3:.2f} ms", f"{b/a:.0f}x faster", f"max relative difference {d:.0e}", ""))


def bench_generation(rows, quick):
    from northbench.scenarios import ScenarioSpec, generate

    spec = ScenarioSpec(
        motion="random-yaw", tilt_deg=2.0, grade="tactical", duration_s=600.0, rate_hz=100.0,
        gyro_instability_deg_h=0.1, gyro_rrw_deg_h_rt_h=0.01, gyro_scale_ppm=100.0, accel_instability_mg=0.01, accel_scale_ppm=100.0,
    )
    a = best_of(lambda: generate(spec, 1), 3 if quick else 7)
    rows.append(("scenario generation, 10 min at 100 Hz, 6 axes, all error terms", f"{a*1e3:.1f} ms", "", "", "<= 50 ms"))


def bench_estimators(rows, quick):
    from northbench.estimators import registry

    spec, (rec, tr) = record_10min()
    ev = np.linspace(30.0, 600.0, 20)
    times = {}
    for name, evals, target in (("isam2", ev, "<= 0.3 s"), ("lm", [600.0], "<= 0.2 s"), ("ekf", [600.0], "<= 0.1 s"), ("ukf", [600.0], "<= 0.3 s")):
        if name not in registry.names():
            continue
        est = registry.make(name)
        t = best_of(lambda: est.align(rec, tr.latitude, tr.sensor, evals), 1 if quick else 3)
        times[name] = t
        rows.append((f"{name}, 10 min at 1-s bins ({len(evals)} evaluation time{'s' if len(evals) > 1 else ''})", f"{t:.3f} s", f"real-time factor {600.0/t:.0f}", "", target))
    if "isam2" in times and "lm" in times:
        a = registry.make("isam2").align(rec, tr.latitude, tr.sensor)
        b = registry.make("lm").align(rec, tr.latitude, tr.sensor)
        d = abs(wrap_angle(a.initial_heading[-1] - b.initial_heading[-1])) / b.initial_heading_sigma[-1]
        rows.append(("isam2 against lm, same record", "", "", f"initial heading differs by {d:.3f} sigma", "<= 0.1 sigma"))


def bench_plan(rows, quick):
    from northbench.compare import plan as pl
    from northbench.scenarios import sensor_model

    s = sensor_model("tactical")
    pl.plan(s, 40.0, ("static",), duration_s=60.0)  # imports and caches warm
    t = best_of(lambda: pl.plan(s, 40.0, pl.DEFAULT_MOTIONS, duration_s=600.0), 1 if quick else 3)
    rows.append((f"northbench plan: the bound against time for the {len(pl.DEFAULT_MOTIONS)} default motions over 10 min", f"{t:.2f} s", "", "", "<= 2 s"))


def main(argv=None):
    from northbench.compare import allocator

    allocator.tune()  # as the CLI and every campaign worker do (compare/allocator.py)
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", nargs="*")
    a = ap.parse_args(argv)
    benches = {"preintegration": bench_preintegration, "chain": bench_chain, "generation": bench_generation, "estimators": bench_estimators, "plan": bench_plan}
    rows = []
    for name, fn in benches.items():
        if a.only and name not in a.only:
            continue
        fn(rows, a.quick)
        print(" | ".join(rows[-1]), flush=True)
    print()
    print(f"{time.strftime('%Y-%m-%d')}, {platform.node()}, {os.cpu_count()} cores, Python {platform.python_version()}; command: python benchmarks/run.py")
    print()
    print("| benchmark | measured | ratio | check | target |")
    print("|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")


if __name__ == "__main__":
    main()
