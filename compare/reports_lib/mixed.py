"""``mixed``: per-axis gyro grades under tilt (the paper's §VI-A), and how much heading information each gyro axis gives.

Heading information per axis (Fig. 3) is computed from the truth, not from estimator runs: the
Bayesian Cramér–Rao bound of scenarios.crlb at the true trajectory, differentiated with respect to
each information source. Scaling the noise variances of gyro axis i (white noise N_i² and turn-on
bias prior σ_bi² together) by s changes the heading variance V; the elasticity
e_i = ∂ln V / ∂ln s_i (finite difference, s = 1 → 1.1) is the share of the heading variance owed to
that axis. V is homogeneous of degree 1 in all noise variances jointly (scale them all by s and V
scales by s), so by Euler's theorem the shares of gyro x, y, z and the accelerometers sum to 1; the
report prints the sum as a check. A share near 0 means the axis's quality does not matter for
heading there; near 1, it sets the heading accuracy.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

from northbench.compare.report import fmt

from .common import color_of, declarations, figure, minutes, ratio, stats

EPS = 0.1
AXIS_COLORS = {"x": "#1f77b4", "y": "#ff7f0e", "z": "#2ca02c", "accel": "#7f7f7f"}


def _scaled_sensor(sensor, axis: int | None, accel: bool = False, s: float = 1.0 + EPS):
    g, a = sensor.gyro, sensor.accel
    r = np.sqrt(s)
    if axis is not None:
        nd = list(g.noise_density)
        bs = list(g.bias_sigma)
        nd[axis] *= r
        bs[axis] *= r
        g = dataclasses.replace(g, noise_density=tuple(nd), bias_sigma=tuple(bs))
    if accel:
        a = dataclasses.replace(a, noise_density=tuple(x * r for x in a.noise_density), bias_sigma=tuple(x * r for x in a.bias_sigma))
    return dataclasses.replace(sensor, gyro=g, accel=a)


def information_shares(truth, eval_times) -> pd.DataFrame:
    """Elasticity of the initial- and current-heading bound variance to each source, at eval_times."""
    from northbench.scenarios.crlb import heading_bound

    base = heading_bound(truth, eval_times=eval_times)
    v0, v1 = base.initial**2, base.current**2
    rows = {"t_s": np.asarray(eval_times, float), "crlb_initial_deg": np.degrees(base.initial), "crlb_heading_deg": np.degrees(base.current)}
    for name, kw in (("x", dict(axis=0)), ("y", dict(axis=1)), ("z", dict(axis=2)), ("accel", dict(axis=None, accel=True))):
        b = heading_bound(truth, sensor=_scaled_sensor(truth.sensor, **kw), eval_times=eval_times)
        with np.errstate(divide="ignore", invalid="ignore"):
            rows[f"share_initial_{name}"] = np.log(b.initial**2 / v0) / np.log(1.0 + EPS)
            rows[f"share_heading_{name}"] = np.log(b.current**2 / v1) / np.log(1.0 + EPS)
    df = pd.DataFrame(rows)
    for h in ("initial", "heading"):
        df[f"share_{h}_sum"] = df[[f"share_{h}_{a}" for a in ("x", "y", "z", "accel")]].sum(axis=1)
    return df


def _info(R, grades, base_scenario):
    from northbench.scenarios import ScenarioSpec, generate

    o = R.options
    tilts = list(o.get("info_tilts_deg", [0, 10]))
    seeds = int(o.get("info_seeds", 2)) if R.size == "full" else 1
    dur = float(base_scenario.get("duration_s", 600))
    times = [t for t in o.get("info_eval_times_s", [60, 300, 600]) if t <= dur] or [dur]
    if times[-1] < dur:
        times.append(dur)
    parts = []
    for gr in grades:
        for tl in tilts:
            for sd in range(seeds):
                spec = ScenarioSpec.from_mapping({**base_scenario, "grade": gr, "tilt_deg": tl})
                _, tr = generate(spec, 500 + sd)
                d = information_shares(tr, times)
                parts.append(d.assign(grade=gr, tilt_deg=float(tl), seed=sd))
    df = pd.concat(parts, ignore_index=True)
    return df.groupby(["grade", "tilt_deg", "t_s"], as_index=False).mean(numeric_only=True).drop(columns=["seed"])


def render(R):
    o = R.options
    df = R.data("mixed")
    camp = R.campaign("mixed")
    grades = [g for g in o.get("grades", []) if g in set(df["grade"])] or sorted(df["grade"].unique())
    ests = R.labels("mixed")
    decl = declarations(camp)
    aided = {x: (d["aid"].error_deg if d["aided"] else None) for x, d in decl.items()}
    statics = {x for x, d in decl.items() if "static" in d["assumes"]}  # assume a static platform: no bias estimate
    s = stats(df, ["grade", "tilt_deg", "estimator"])
    T = float(s["t_s"].max())
    e = s[s["t_s"] == T].copy()
    runs = R.runs_per_point("mixed")
    R.notes.append(f"Aided ({', '.join(x for x in ests if aided.get(x))}): initial heading " + next((d["aid"].describe() for d in decl.values() if d["aided"]), "") + "; the others unaided.")

    R.heading("Heading accuracy and drift against tilt", 2)
    fig, ax = figure(1, len(grades), w=4.2, h=3.6, sharey=True)
    for j, gr in enumerate(grades):
        a = ax[0, j]
        g = e[e["grade"] == gr]
        for i, est in enumerate(ests):
            h = g[g["estimator"] == est].sort_values("tilt_deg")
            a.plot(h["tilt_deg"], h["rms_initial_deg"], "o-" if not aided.get(est) else "o--", color=color_of(est, i), label=est + (" (aided)" if aided.get(est) else ""))
        b = g.groupby("tilt_deg")["crlb_initial_deg"].mean()
        a.plot(b.index, b.values, "k:", lw=2, label="CRLB")
        a.set_yscale("log")
        a.set_title(gr, fontsize=10)
        a.set_xlabel("RMS tilt (deg)")
        a.grid(True, which="both", alpha=0.3)
    ax[0, 0].set_ylabel(f"RMS initial heading at {fmt(T / 60)} min (deg)")
    ax[0, -1].legend(fontsize=7)
    t0, t1 = float(e["tilt_deg"].min()), float(e["tilt_deg"].max())
    smoothers = [x for x in ests if decl[x]["family"] == "smoother" and not aided.get(x)]
    filters = [x for x in ests if aided.get(x)]
    lines = []
    growth = {}
    for gr in grades:
        g = e[e["grade"] == gr].set_index(["estimator", "tilt_deg"])
        crlb0 = e[(e["grade"] == gr) & (e["tilt_deg"] == t0)]["crlb_initial_deg"].mean()
        crlb1 = e[(e["grade"] == gr) & (e["tilt_deg"] == t1)]["crlb_initial_deg"].mean()
        ok = [x for x in ests if x not in statics and (x, t0) in g.index]
        if not ok:
            continue
        best = min(ok, key=lambda x: g.loc[(x, t0), "rms_initial_deg"])
        for fam, members in (("smoothers", smoothers), ("filters", filters)):
            vals = [ratio(g.loc[(x, t1), "rms_initial_deg"], g.loc[(x, t0), "rms_initial_deg"]) for x in members if (x, t0) in g.index and (x, t1) in g.index]
            if vals:
                growth[(gr, fam)] = float(np.nanmedian(vals))
        lines.append(
            f"{gr}: bound {fmt(crlb0)}° at {fmt(t0)}° tilt, {fmt(crlb1)}° at {fmt(t1)}°; best at {fmt(t0)}° {best} {fmt(g.loc[(best, t0), 'rms_initial_deg'])}°"
            + (f"; RMS ×{fmt(growth.get((gr, 'smoothers')))} (smoothers) and ×{fmt(growth.get((gr, 'filters')))} (filters) from {fmt(t0)}° to {fmt(t1)}° tilt" if (gr, "smoothers") in growth and (gr, "filters") in growth else "")
        )
    txt = f"RMS initial-heading error after {fmt(T / 60)} min against the RMS tilt, one panel per gyro mix ({runs} runs per point). " + "; ".join(lines) + ". "
    if "nav-heading" in grades and "nav-tilt" in grades:
        nh = e[(e["grade"] == "nav-heading") & (e["tilt_deg"] == t0)]["crlb_initial_deg"].mean()
        nt = e[(e["grade"] == "nav-tilt") & (e["tilt_deg"] == t0)]["crlb_initial_deg"].mean()
        better = "nav-tilt" if nt < nh else "nav-heading"
        txt += (
            f"Which gyro matters for heading: the bound with navigation-grade x/y gyros (nav-tilt) is {fmt(nt)}°, with a navigation-grade z gyro (nav-heading) {fmt(nh)}° — "
            f"{better} is better by ×{fmt(max(nh, nt) / min(nh, nt))}. "
            + ("Gyrocompassing reads north from the horizontal gyros; the z gyro only tracks the relative yaw. The paper's premise (§VI-A) — a better gyro \"for the heading estimate\" on the heading axis — puts the good gyro on the wrong axis. " if better == "nav-tilt" else "")
        )
    tol = 1.0 + 2.0 / np.sqrt(max(runs, 1))  # a ratio of two RMS over n runs scatters by about 1/sqrt(n)
    fg = [growth.get((gr, "filters"), np.nan) for gr in grades]
    sg = [growth.get((gr, "smoothers"), np.nan) for gr in grades]
    if np.isfinite(fg).any() and np.isfinite(sg).any():
        worse = [gr for gr, f_, s_ in zip(grades, fg, sg) if np.isfinite(f_) and np.isfinite(s_) and f_ > 1.0 and f_ > tol * s_]
        txt += (
            "The paper expects tilt to degrade a filter more than a smoother in a mixed IMU (projection of the poor axes onto heading, baked in by marginalisation): "
            + (
                f"the filters' RMS grows faster with tilt, beyond sampling error (×{fmt(tol)} for {runs} runs per point), for {', '.join(worse)}."
                if worse
                else f"the filters' growth with tilt is not faster than the smoothers' beyond sampling error (×{fmt(tol)} for {runs} runs per point) for any mix."
            )
        )
    eff = e[e["estimator"].map(lambda x: x not in statics)]
    hi_eff = eff[eff["efficiency_initial"] > tol]
    if len(hi_eff):
        txt += f" Efficiencies above ×{fmt(tol)} (RMS below the bound by more than the sampling scatter of {runs} runs): " + ", ".join(f"{r.estimator} on {r.grade} at {fmt(r.tilt_deg)}° ({fmt(r.efficiency_initial)})" for r in hi_eff.itertuples()) + " — more runs would tell whether the bound is loose there."
    R.figure(fig, "rms_vs_tilt", "Fig. 1 — Initial-heading RMS against tilt, per gyro mix and estimator, with the Cramér–Rao bound", txt)

    # --- Fig 2: current heading and drift --------------------------------------------------------
    fig, ax = figure(2, len(grades), w=4.2, h=3.2, sharex=True)
    for j, gr in enumerate(grades):
        g = e[e["grade"] == gr]
        for i, est in enumerate(ests):
            h = g[g["estimator"] == est].sort_values("tilt_deg")
            st = "o-" if not aided.get(est) else "o--"
            ax[0, j].plot(h["tilt_deg"], h["rms_heading_deg"], st, color=color_of(est, i), label=est)
            if est not in statics:
                ax[1, j].plot(h["tilt_deg"], h["rms_bias_z_deg_h"], st, color=color_of(est, i), label=est)
        b = g.groupby("tilt_deg")["crlb_heading_deg"].mean()
        ax[0, j].plot(b.index, b.values, "k:", lw=2, label="CRLB")
        ax[0, j].set_title(gr, fontsize=10)
        ax[0, j].set_yscale("log")
        ax[1, j].set_yscale("log")
        ax[1, j].set_xlabel("RMS tilt (deg)")
        for a in ax[:, j]:
            a.grid(True, which="both", alpha=0.3)
    ax[0, 0].set_ylabel(f"RMS heading at {fmt(T / 60)} min (deg)")
    ax[1, 0].set_ylabel("drift: RMS z-gyro bias error (°/h)")
    ax[0, -1].legend(fontsize=7)
    dl = []
    for gr in grades:
        g = e[(e["grade"] == gr) & e["estimator"].isin([x for x in ests if x not in statics])]
        if len(g):
            lo, hi = g["rms_bias_z_deg_h"].min(), g["rms_bias_z_deg_h"].max()
            dl.append(f"{gr} {fmt(lo)}–{fmt(hi)}°/h")
    R.figure(
        fig,
        "heading_and_drift_vs_tilt",
        "Fig. 2 — Current heading RMS and heading drift (z-gyro bias error) against tilt",
        "Top: RMS of the current heading at the end of the record (what a navigator would start from), with its bound; bottom: RMS error of the estimated z-gyro bias, "
        "the rate at which the heading drifts after alignment (estimators that assume a static platform do not estimate it). Drift across estimators and tilts: " + "; ".join(dl) + ".",
    )
    cols = ["grade", "tilt_deg", "estimator", "runs", "rms_initial_deg", "rms_initial_lo", "rms_initial_hi", "crlb_initial_deg", "efficiency_initial", "rms_heading_deg", "crlb_heading_deg", "efficiency_heading", "rms_bias_z_deg_h", "nees_initial_mean", "failure_rate", "wall_time_s"]
    R.table(e[cols].sort_values(["grade", "tilt_deg", "estimator"]), "mixed", f"Table 1 — per mix, tilt and estimator at {fmt(T / 60)} min", "", inline=False)

    # --- Fig 3: information per axis -------------------------------------------------------------
    R.heading("How much heading information each gyro axis gives", 2)
    info = _info(R, grades, camp.scenario)
    tilts = sorted(info["tilt_deg"].unique())
    fig, ax = figure(2, len(grades), w=4.2, h=3.2, sharex=True, sharey=True)
    for j, gr in enumerate(grades):
        g = info[info["grade"] == gr]
        for k, tl in enumerate(tilts):
            h = g[g["tilt_deg"] == tl].sort_values("t_s")
            ls = ["-", "--", ":", "-."][k % 4]
            for a_name in ("x", "y", "z", "accel"):
                lab = (f"gyro {a_name}" if a_name != "accel" else "accelerometers") + f", tilt {fmt(tl)}°"
                ax[0, j].plot(minutes(h["t_s"]), h[f"share_initial_{a_name}"], ls, color=AXIS_COLORS[a_name], label=lab)
                ax[1, j].plot(minutes(h["t_s"]), h[f"share_heading_{a_name}"], ls, color=AXIS_COLORS[a_name], label=lab)
        ax[0, j].set_title(gr, fontsize=10)
        ax[1, j].set_xlabel("time (min)")
        for a in ax[:, j]:
            a.grid(True, alpha=0.3)
            a.set_ylim(-0.05, 1.05)
    ax[0, 0].set_ylabel("share of initial-heading variance")
    ax[1, 0].set_ylabel("share of current-heading variance")
    ax[0, -1].legend(fontsize=6)
    end = info[info["t_s"] == info["t_s"].max()]
    itxt = []
    for gr in grades:
        h = end[(end["grade"] == gr)].sort_values("tilt_deg")
        for r in h.itertuples():
            itxt.append(
                f"{gr}, tilt {fmt(r.tilt_deg)}°: x {fmt(r.share_initial_x, 2)}, y {fmt(r.share_initial_y, 2)}, z {fmt(r.share_initial_z, 2)}, accelerometers {fmt(r.share_initial_accel, 2)} "
                f"(current heading: z {fmt(r.share_heading_z, 2)})"
            )
    chk = info[["share_initial_sum", "share_heading_sum"]].to_numpy(float)
    txt = (
        "Share of the heading variance bound owed to each sensor along the trajectory, computed from the Fisher information at the truth "
        "(scenarios.crlb): the elasticity ∂ln V/∂ln s of the bound's variance V when the noise variances (white noise and bias prior) of one gyro axis, "
        "or of the accelerometers, are scaled by s (finite difference s = 1 → 1.1). Solid and dashed: the two tilt levels. "
        f"Shares at {fmt(end['t_s'].max() / 60)} min, initial heading — " + "; ".join(itxt) + ". "
        f"Check: the shares sum to {fmt(np.nanmin(chk), 3)}–{fmt(np.nanmax(chk), 3)} (1 by Euler's theorem; the bound is homogeneous of degree 1 in the noise variances). "
    )
    if "nav-heading" in grades:
        r = end[(end["grade"] == "nav-heading")].sort_values("tilt_deg")
        if len(r):
            xy = float((r["share_initial_x"] + r["share_initial_y"]).iloc[0])
            xy1 = float((r["share_initial_x"] + r["share_initial_y"]).iloc[-1])
            txt += f"With nav-heading the industrial x/y gyros own {fmt(100 * xy, 2)}% of the initial-heading variance at {fmt(r['tilt_deg'].iloc[0])}° tilt and {fmt(100 * xy1, 2)}% at {fmt(r['tilt_deg'].iloc[-1])}°: the poor axes set the heading, as the §VI-A experience says"
            txt += (", and through their Earth-rate sensing rather than through projection under tilt (their share barely moves with tilt). " if abs(xy1 - xy) < 0.1 else ". ")
    zs = []
    for gr in grades:
        r = end[(end["grade"] == gr)].sort_values("tilt_deg")
        if len(r) >= 2:
            zs.append(f"{gr} {fmt(r['share_initial_z'].iloc[0], 2)} → {fmt(r['share_initial_z'].iloc[-1], 2)} (bound {fmt(r['crlb_initial_deg'].iloc[0])}° → {fmt(r['crlb_initial_deg'].iloc[-1])}°)")
    if zs:
        txt += f"The z gyro's share from {fmt(tilts[0])}° to {fmt(tilts[-1])}° tilt: " + "; ".join(zs) + ". "
        r = end[(end["grade"] == "nav-tilt")].sort_values("tilt_deg")
        if len(r) >= 2 and r["share_initial_z"].iloc[-1] - r["share_initial_z"].iloc[0] > 0.1:
            txt += "The tilted z axis picks up horizontal Earth rate, so the poor z gyro of nav-tilt starts to cost heading under tilt — the §VI-A projection effect, here in the bound itself, for any estimator."
    R.figure(fig, "information_per_axis", "Fig. 3 — Heading information per gyro axis along the trajectory (share of the Cramér–Rao variance)", txt)
    R.table(info, "information_per_axis", "Table 2 — information shares per mix, tilt and time (mean over seeds)", "", inline=False)
