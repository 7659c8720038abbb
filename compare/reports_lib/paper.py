"""``paper``: the founding paper's §V (Figs. 4–7) on the suite's generator, with the Cramér–Rao bound.

Fig. 4 comes from scenarios.generate directly (sample trajectories and their Earth-rate signal, and
the bound against the bandwidth parameter: deterministic, from the truth, no estimator run). Figs.
5–7 come from the campaigns' rows in the results store.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from northbench.compare.report import fmt

from .common import band, figure, finite, loglog_slope, minutes, ratio, stats

BIN_COLORS = {0.1: "#2ca02c", 1.0: "#1f77b4", 10.0: "#d62728"}
COMP_STYLE = {"exact": "-", "zeroth": "--"}
SIGMA_COLORS = ["#1f77b4", "#ff7f0e", "#d62728", "#2ca02c"]


def _configs(R, cids):
    """label → (model, bin_s, compensation, cid)."""
    out = {}
    for cid in cids:
        for e in R.campaign(cid).estimators:
            p = e.params
            model = "planar" if p.get("model") == "planar" else "spatial"
            out[e.label] = (model, float(p.get("bin_s", 1.0)), str(p.get("compensation", "exact")), cid)
    return out


def _campaign_rows(R, cids):
    """Each non-empty campaign's rows, with the gyro σ as a column also where the spec fixes it."""
    for cid in cids:
        df = R.data(cid)
        if not len(df):
            continue
        if "gyro_sigma_deg_h" not in df.columns:
            df = df.assign(gyro_sigma_deg_h=float(R.campaign(cid).scenario.get("gyro_sigma_deg_h", np.nan)))
        yield df


def _table(R, cids):
    """All campaigns' statistics per estimator × σ × t, with model, bin and compensation columns."""
    cfg = _configs(R, cids)
    parts = []
    for df in _campaign_rows(R, cids):
        s = stats(df, ["estimator", "gyro_sigma_deg_h"])
        parts.append(s)
    s = pd.concat(parts, ignore_index=True)
    s["gyro_sigma_deg_h"] = s["gyro_sigma_deg_h"].astype(float)
    s["model"] = s["estimator"].map(lambda e: cfg[e][0])
    s["bin_s"] = s["estimator"].map(lambda e: cfg[e][1])
    s["compensation"] = s["estimator"].map(lambda e: cfg[e][2])
    return s


def _sel(s, **kw):
    m = np.ones(len(s), bool)
    for k, v in kw.items():
        if isinstance(v, float):
            m &= np.isclose(s[k].astype(float), v)
        else:
            m &= (s[k] == v).to_numpy()
    return s[m].sort_values("t_s")


def _at_end(s):
    return s[s["t_s"] == s.groupby(["estimator", "gyro_sigma_deg_h"])["t_s"].transform("max")]


# ---------------------------------------------------------------------------------------------------
def _fig4(R):
    from northbench.scenarios import ScenarioSpec, generate
    from northbench.scenarios.crlb import heading_bound
    from northbench.scenarios.earth import OMEGA_IE

    o = R.options
    dur = float(o.get("fig4_duration_s", 600))
    if R.size == "quick":
        dur = min(dur, 180.0)
    elif R.size == "test":
        dur = min(dur, 60.0)
    sig = float(o.get("fig4_sigma_deg_h", 3))
    base = dict(motion="random-yaw", latitude_deg=40, duration_s=dur, rate_hz=100, grade="tactical", gyro_axes="xz", gyro_sigma_deg_h=sig)
    bws = list(o.get("fig4_bandwidths", [1, 8]))
    seed = int(o.get("fig4_seed", 4))
    fig, ax = figure(3, 1, w=9.0, h=2.6)
    lines = []
    Om_h = OMEGA_IE * np.cos(np.radians(40.0))
    for i, bw in enumerate(bws):
        rec, tr = generate(ScenarioSpec.from_mapping({**base, "bandwidth": bw}), seed)
        t = minutes(tr.time)
        psi = np.unwrap(tr.yaw)
        ax[0, 0].plot(t, np.degrees(psi), color=SIGMA_COLORS[i], label=f"bandwidth {fmt(bw)}")
        er = np.degrees(Om_h * np.cos(tr.yaw)) * 3600.0  # deg/h
        ax[1, 0].plot(t, er, color=SIGMA_COLORS[i], lw=1)
        rate = np.degrees(np.gradient(psi, tr.time))
        known = heading_bound(tr, model="planar", rotation="known")
        gyro = heading_bound(tr, model="planar")
        var_sin = float(np.var(np.sin(tr.yaw)))
        lines.append(
            f"bandwidth {fmt(bw)}: RMS yaw rate {fmt(np.sqrt(np.mean(rate**2)))}°/s, total turn {fmt(np.degrees(np.ptp(psi)))}°, "
            f"Var_t[sin ψ] = {fmt(var_sin)}; bound after {fmt(dur / 60)} min {fmt(np.degrees(known.initial[-1]))}° with the rotation known (turntable), "
            f"{fmt(np.degrees(gyro.initial[-1]))}° with it known only through the yaw gyro"
        )
    ax[0, 0].set_ylabel("heading (deg, unwrapped)")
    ax[0, 0].legend(fontsize=8)
    ax[1, 0].set_ylabel("Earth rate on x gyro (°/h)")
    ax[1, 0].set_xlabel("time (min)")
    # bound against bandwidth (median over seeds)
    scan = list(o.get("fig4_scan_bandwidths", [0, 1, 2, 5, 10]))
    nseed = int(o.get("fig4_scan_seeds", 6)) if R.size == "full" else 2
    med_k, med_g = [], []
    for bw in scan:
        k, g = [], []
        for sd in range(nseed):
            _, tr = generate(ScenarioSpec.from_mapping({**base, "bandwidth": bw}), 1000 + sd)
            k.append(np.degrees(heading_bound(tr, model="planar", rotation="known").initial[-1]))
            g.append(np.degrees(heading_bound(tr, model="planar").initial[-1]))
        med_k.append(float(np.median(k)))
        med_g.append(float(np.median(g)))
    a = ax[2, 0]
    a.semilogy(scan, med_g, "o-", color="k", label="bound, rotation from the yaw gyro")
    a.semilogy(scan, med_k, "s--", color="0.5", label="bound, rotation known (turntable)")
    a.set_xlabel("bandwidth parameter")
    a.set_ylabel(f"CRLB after {fmt(dur / 60)} min (deg)")
    a.legend(fontsize=8)
    a.grid(True, which="both", alpha=0.3)
    i_best = int(np.nanargmin(med_g))
    txt = (
        f"Top: two random-yaw trajectories (seed {seed}); middle: the Earth-rate signal Ω cos L·cos ψ(t) that the horizontal gyro sees "
        f"(±{fmt(np.degrees(Om_h) * 3600)}°/h at 40°). " + "; ".join(lines) + ". "
        f"Bottom: the bound (median over {nseed} seeds, σ = {fmt(sig)}°/h) against the bandwidth parameter: {fmt(med_g[0])}° at {fmt(scan[0])}, "
        f"lowest {fmt(med_g[i_best])}° at {fmt(scan[i_best])}, {fmt(med_g[-1])}° at {fmt(scan[-1])}. "
    )
    hi = [g for bw, g in zip(scan, med_g) if bw >= 2]
    if hi and np.isfinite(med_g[0]):
        flat = max(hi) / min(hi)
        txt += (
            f"The paper asks whether higher bandwidth helps: from bandwidth 2 up the bound varies only ×{fmt(flat)} "
            f"(set by Var_t[sin ψ], which tends to 1/2 once the heading sweeps the circle), while the near-static end is ×{fmt(ratio(med_g[0], min(hi)))} worse "
            "(bias and heading cannot be told apart without modulation)."
        )
    R.figure(fig, "fig4_trajectories", "Fig. 4 — Sample low- and high-bandwidth heading trajectories and the modulated Earth-rate signal", txt)


def _curve_label(model, b, comp):
    return f"{fmt(b)} s bins, {comp}"


def _fig5(R, s, models):
    sig = float(R.options.get("reference_sigma_deg_h", 3))
    fig, ax = figure(2, len(models), w=5.2, h=3.4, sharex=True)
    texts = []
    rows = []
    for j, model in enumerate(models):
        m = _sel(s, model=model, gyro_sigma_deg_h=sig)
        for (b, comp), g in sorted(m.groupby(["bin_s", "compensation"])):
            g = g.sort_values("t_s")
            c = BIN_COLORS.get(float(b), "k")
            ax[0, j].plot(minutes(g["t_s"]), g["rms_initial_deg"], COMP_STYLE[comp], marker="o", ms=3, color=c, label=_curve_label(model, b, comp) + f" ({int(g['runs'].min())} runs)")
            band(ax[0, j], minutes(g["t_s"]), g["rms_initial_lo"], g["rms_initial_hi"], c, 0.1)
            ax[1, j].plot(minutes(g["t_s"]), g["bias_remaining_pct"], COMP_STYLE[comp], marker="o", ms=3, color=c)
            rows.append(g.assign(figure="fig5"))
        ex = m[m["compensation"] == "exact"]
        if len(ex):
            bb = ex.groupby("t_s")["crlb_initial_deg"].mean()
            ax[0, j].plot(minutes(bb.index), bb.values, "k:", lw=2, label="CRLB")
        ax[0, j].set_yscale("log")
        ax[0, j].set_title(f"{model} model, σ = {fmt(sig)}°/h", fontsize=10)
        ax[0, j].grid(True, which="both", alpha=0.3)
        ax[1, j].set_yscale("log")
        ax[1, j].grid(True, which="both", alpha=0.3)
        ax[1, j].set_xlabel("gyrocompassing time (min)")
        end = m[m["t_s"] == m["t_s"].max()]
        if len(end):
            parts = [f"{fmt(r.bin_s)} s {r.compensation} {fmt(r.rms_initial_deg)}°" for r in end.sort_values(["compensation", "bin_s"]).itertuples()]
            crlb = end["crlb_initial_deg"].mean()
            texts.append(f"{model} after {fmt(end['t_s'].max() / 60)} min: " + ", ".join(parts) + f" (bound {fmt(crlb)}°)")
    ax[0, 0].set_ylabel("RMS heading alignment error (deg)")
    ax[1, 0].set_ylabel("gyro bias remaining (%)")
    for a in ax[0, :]:
        a.legend(fontsize=7)
    txt = (
        "Top: RMS of the initial-heading error against the data used; solid: exact compensation, dashed: zeroth order (eq. 14); shaded: 95% bootstrap interval. "
        "Bottom: the paper's % of horizontal gyro bias remaining (mean over runs). " + "; ".join(texts) + ". "
    )
    pl = _sel(s, model="planar", gyro_sigma_deg_h=sig)
    pl = pl[pl["t_s"] == pl["t_s"].max()] if len(pl) else pl
    z = pl[pl["compensation"] == "zeroth"].set_index("bin_s")["rms_initial_deg"]
    e = pl[pl["compensation"] == "exact"].set_index("bin_s")["rms_initial_deg"]
    if len(z) >= 2:
        txt += (
            f"As in the paper, with zeroth-order compensation the error grows with the bin: {', '.join(f'{fmt(v)}° at {fmt(k)} s' for k, v in z.sort_index().items())}. "
        )
    if len(e) >= 2:
        spread = e.max() / e.min()
        ee = ", ".join(f"{fmt(v)}° at {fmt(k)} s" for k, v in e.sort_index().items())
        if spread < 2:
            txt += f"Unlike the paper's Fig. 5, exact compensation makes the bin size nearly irrelevant ({ee}; spread ×{fmt(spread)}): the bin-size penalty is the zeroth-order integration, not the preintegral summary itself."
        else:
            txt += f"With exact compensation the bins still differ ({ee}; spread ×{fmt(spread)})."
    R.figure(fig, "fig5_rms_vs_time", f"Fig. 5 — RMS heading alignment over 10 min for bins of 0.1, 1 and 10 s (σ = {fmt(sig)}°/h), and % bias remaining", txt)
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


def _fig6(R, s, models):
    end = _at_end(s)
    fig, ax = figure(2, len(models), w=5.2, h=3.6, sharex=True)
    out_rows, limits = [], []
    for j, model in enumerate(models):
        m = end[end["model"] == model]
        for (b, comp), g in sorted(m.groupby(["bin_s", "compensation"])):
            g = g.sort_values("gyro_sigma_deg_h")
            c = BIN_COLORS.get(float(b), "k")
            ax[0, j].plot(g["gyro_sigma_deg_h"], g["rms_initial_deg"], COMP_STYLE[comp], marker="o", ms=4, color=c, label=_curve_label(model, b, comp))
            band(ax[0, j], g["gyro_sigma_deg_h"], g["rms_initial_lo"], g["rms_initial_hi"], c, 0.1)
            ax[1, j].plot(g["gyro_sigma_deg_h"], g["bias_remaining_pct"], COMP_STYLE[comp], marker="o", ms=4, color=c)
            out_rows.append(g)
        ex = m[m["compensation"] == "exact"]
        if len(ex):
            bb = ex.groupby("gyro_sigma_deg_h")["crlb_initial_deg"].mean()
            ax[0, j].plot(bb.index, bb.values, "k:", lw=2, label="CRLB")
            xs = np.asarray(bb.index, float)
            # label the two limits where the data put them
            k = len(xs) // 2
            ax[0, j].annotate("noise limit (the bound)", (xs[k], bb.values[k]), xytext=(xs[k] * 0.5, bb.values[k] * 6), fontsize=8, arrowprops=dict(arrowstyle="->", lw=0.8))
        zz = m[m["compensation"] == "zeroth"]
        for b, g in zz.groupby("bin_s"):
            g = g.sort_values("gyro_sigma_deg_h")
            low = g.iloc[0]
            exb = ex[np.isclose(ex["bin_s"], b)].sort_values("gyro_sigma_deg_h")
            at = ex[np.isclose(ex["gyro_sigma_deg_h"], low["gyro_sigma_deg_h"])]
            same = at[np.isclose(at["bin_s"], b)]
            ref = same if len(same) else at  # no exact run at this bin and noise: the best exact bin at the same noise
            if len(ref):
                k = ref["rms_initial_deg"].idxmin()
                exact_low, exact_bin = float(ref.loc[k, "rms_initial_deg"]), float(ref.loc[k, "bin_s"])
            else:
                exact_low, exact_bin = np.nan, np.nan
            crlb_low = float(at["crlb_initial_deg"].mean()) if len(at) else float(low["crlb_initial_deg"])
            if ratio(low["rms_initial_deg"], crlb_low) > 2:
                ax[0, j].annotate(f"integration limit, {fmt(b)} s", (low["gyro_sigma_deg_h"], low["rms_initial_deg"]), xytext=(4, 4), textcoords="offset points", fontsize=7, color=BIN_COLORS.get(float(b), "k"))
            limits.append(
                {
                    "model": model,
                    "bin_s": float(b),
                    "sigma_deg_h": float(low["gyro_sigma_deg_h"]),
                    "rms_zeroth_deg": float(low["rms_initial_deg"]),
                    "rms_exact_deg": float(exact_low),
                    "exact_bin_s": exact_bin,
                    "crlb_deg": float(crlb_low),
                    "zeroth_over_exact": ratio(low["rms_initial_deg"], exact_low),
                    "zeroth_over_crlb": ratio(low["rms_initial_deg"], crlb_low),
                    "zeroth_slope_lowest3": loglog_slope(g["gyro_sigma_deg_h"].iloc[:3], g["rms_initial_deg"].iloc[:3]),
                    "exact_slope": loglog_slope(exb["gyro_sigma_deg_h"], exb["rms_initial_deg"]) if len(exb) else np.nan,
                    "runs": int(low["runs"]),
                }
            )
        for a in ax[:, j]:
            a.set_xscale("log")
            a.set_yscale("log")
            a.grid(True, which="both", alpha=0.3)
        ax[0, j].set_title(f"{model} model, after {fmt(m['t_s'].max() / 60)} min" if len(m) else model, fontsize=10)
        ax[1, j].set_xlabel("gyro noise σ per sample (°/h at 100 Hz)")
    ax[0, 0].set_ylabel("RMS misalignment (deg)")
    ax[1, 0].set_ylabel("gyro bias remaining (%)")
    for a in ax[0, :]:
        a.legend(fontsize=7)
    lim = pd.DataFrame(limits)
    txt = "Top: RMS of the initial heading at the end of the record against the gyro noise, three bin sizes, zeroth-order (dashed) and exact (solid) compensation; bottom: % bias remaining. "
    for model in models:
        ex = end[(end["model"] == model) & (end["compensation"] == "exact")]
        if len(ex):
            slope = loglog_slope(ex["gyro_sigma_deg_h"], ex["rms_initial_deg"])
            bslope = loglog_slope(ex["gyro_sigma_deg_h"], ex["crlb_initial_deg"])
            eff = (ex["crlb_initial_deg"] / ex["rms_initial_deg"]).median()
            txt += (
                f"{model}: exact compensation follows the noise limit — the bound — with median efficiency {fmt(eff)} over all bins and noise levels "
                f"(log-log slope of the RMS {fmt(slope)}, of the bound {fmt(bslope)}; a slope below 1 is the bound levelling where levelling and bias priors, not the gyro noise, limit). "
            )
        l = lim[lim["model"] == model] if len(lim) else lim
        if len(l):
            txt += (
                "Zeroth order levels off at the integration limit at low noise: "
                + ", ".join(f"{fmt(r.rms_zeroth_deg)}° at {fmt(r.bin_s)} s (slope {fmt(r.zeroth_slope_lowest3)}, {fmt(r.zeroth_over_exact)}× the exact result" + ("" if r.exact_bin_s == r.bin_s else f" of the {fmt(r.exact_bin_s)}-s bins") + f", {fmt(r.zeroth_over_crlb)}× the bound)" for r in l.itertuples())
                + f" at σ = {fmt(l['sigma_deg_h'].min())}°/h. "
            )
    if len(lim):
        big = lim.loc[lim["bin_s"].idxmax()]
        reach = ratio(big["rms_exact_deg"], big["crlb_deg"])
        txt += (
            "The paper reads the level gradient as an integration limit bounding alignment for a given bin size. "
            + (
                f"Here it shows for the zeroth-order term ({fmt(big['rms_zeroth_deg'])}° at {fmt(big['bin_s'])} s, {big['model']}), "
                if big["zeroth_over_crlb"] > 2
                else "Here the zeroth-order term stays within 2× of the bound at the lowest noise: no clear integration limit in these runs. "
            )
            + (
                f"but it is not a limit of preintegration: with the exact Earth-rate term the {fmt(big['bin_s'])}-s bins reach {fmt(big['rms_exact_deg'])}°, {fmt(reach)}× the bound."
                if finite(reach) and reach <= 2
                else f"and the exact term leaves {fmt(big['rms_exact_deg'])}° at {fmt(big['bin_s'])} s ({fmt(reach)}× the bound)."
            )
        )
    R.figure(fig, "fig6_rms_vs_noise", "Fig. 6 — RMS after 10 min against gyro noise: the noise limit and the integration limit", txt)
    return (pd.concat(out_rows, ignore_index=True) if out_rows else pd.DataFrame()), lim


def _fig7(R, s, models):
    sigmas = [float(x) for x in R.options.get("fig7_sigmas_deg_h", [0.3, 3, 30])]
    b = float(R.options.get("fig7_bin_s", 1.0))
    fig, ax = figure(2, len(models), w=5.2, h=3.4, sharex=True)
    rows, texts, trend = [], [], []
    for j, model in enumerate(models):
        for i, sg in enumerate(sigmas):
            c = SIGMA_COLORS[i % len(SIGMA_COLORS)]
            for comp in ("exact", "zeroth"):
                g = _sel(s, model=model, gyro_sigma_deg_h=sg, bin_s=b, compensation=comp)
                if not len(g):
                    continue
                ax[0, j].plot(minutes(g["t_s"]), g["rms_initial_deg"], COMP_STYLE[comp], marker="o", ms=3, color=c, label=f"σ = {fmt(sg)}°/h, {comp}")
                ax[1, j].plot(minutes(g["t_s"]), g["bias_remaining_pct"], COMP_STYLE[comp], marker="o", ms=3, color=c)
                if comp == "exact":
                    ax[0, j].plot(minutes(g["t_s"]), g["crlb_initial_deg"], ":", color=c, lw=1.5)
                    band(ax[0, j], minutes(g["t_s"]), g["rms_initial_lo"], g["rms_initial_hi"], c, 0.1)
                    trend.append(bool(g["rms_initial_deg"].iloc[-1] < g["rms_initial_deg"].iloc[0]))
                    texts.append(f"{model}, σ = {fmt(sg)}°/h: {fmt(g['rms_initial_deg'].iloc[0])}° at {fmt(g['t_s'].iloc[0] / 60)} min → {fmt(g['rms_initial_deg'].iloc[-1])}° at {fmt(g['t_s'].iloc[-1] / 60)} min (bound {fmt(g['crlb_initial_deg'].iloc[-1])}°)")
                rows.append(g)
        ax[0, j].set_yscale("log")
        ax[1, j].set_yscale("log")
        ax[0, j].set_title(f"{model} model, {fmt(b)} s bins", fontsize=10)
        ax[1, j].set_xlabel("gyrocompassing time (min)")
        for a in ax[:, j]:
            a.grid(True, which="both", alpha=0.3)
    ax[0, 0].set_ylabel("RMS misalignment (deg)")
    ax[1, 0].set_ylabel("gyro bias remaining (%)")
    ax[0, -1].legend(fontsize=7)
    txt = (
        "Top: RMS initial-heading error over time for three gyro noise levels (dotted: the bound of each); solid exact, dashed zeroth-order compensation; "
        "bottom: % bias remaining. With exact compensation: " + "; ".join(texts) + ". "
    )
    if trend:
        txt += f"The paper's reading — more gyrocompassing time, a more accurate solution — holds in {sum(trend)} of {len(trend)} curves (last value below the first)."
    R.figure(fig, "fig7_rms_vs_time_noise", f"Fig. 7 — RMS misalignment over time for three gyro noise levels ({fmt(b)} s bins)", txt)
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


GROSS_FACTOR = 10.0  # a gross error: |initial-heading error| above this many bounds and above GROSS_MIN_DEG
GROSS_MIN_DEG = 1.0


def _gross(R, cids):
    """Runs whose initial-heading error is far outside the bound (a false minimum, not noise), per
    curve and evaluation time: how many, the worst error and the σ the estimator reported for it."""
    cfg = _configs(R, cids)
    rows = []
    for df in _campaign_rows(R, cids):
        err = df["initial_heading_err_deg"].abs()
        gross = ~(err <= np.maximum(GROSS_FACTOR * df["crlb_initial_heading_deg"], GROSS_MIN_DEG))  # NaN counts as gross
        for (e, sg, t), g in df.assign(_gross=gross, _abs=err).groupby(["estimator", "gyro_sigma_deg_h", "t_s"]):
            n = int(g["_gross"].sum())
            w = g.loc[g["_abs"].fillna(np.inf).idxmax()]
            rows.append(
                {
                    "model": cfg[e][0], "estimator": e, "bin_s": cfg[e][1], "compensation": cfg[e][2],
                    "gyro_sigma_deg_h": float(sg), "t_s": float(t), "runs": len(g), "gross_errors": n,
                    "gross_rate": n / len(g), "worst_err_deg": float(w["initial_heading_err_deg"]),
                    "worst_sigma_deg": float(w["initial_heading_sigma_deg"]), "worst_seed_index": int(w["seed_index"]),
                    "crlb_initial_deg": float(g["crlb_initial_heading_deg"].mean()),
                }
            )
    return pd.DataFrame(rows)


def _gross_section(R, cids):
    g = _gross(R, cids)
    if not len(g):
        return
    ex = g[g["compensation"] == "exact"]  # zeroth order sits at its integration limit by construction
    end = ex[ex["t_s"] == ex.groupby("estimator")["t_s"].transform("max")]
    bad_end = end[end["gross_errors"] > 0]
    first = ex[ex["t_s"] == ex.groupby("estimator")["t_s"].transform("min")]
    txt = (
        f"A gross error is an initial-heading error above {fmt(GROSS_FACTOR)}× the bound and above {fmt(GROSS_MIN_DEG)}°: "
        "a false minimum, not noise; every RMS above includes them. The text counts exact compensation only "
        "(the table has all curves; zeroth order sits at its integration limit by construction). "
    )
    if len(bad_end):
        txt += "At the end of the record: " + "; ".join(
            f"{r.estimator}, σ = {fmt(r.gyro_sigma_deg_h)}°/h: {r.gross_errors} of {r.runs} (worst {fmt(r.worst_err_deg)}° "
            f"with a reported σ of {fmt(r.worst_sigma_deg)}°, run {r.worst_seed_index})"
            for r in bad_end.itertuples()
        ) + f"; none in the other {len(end) - len(bad_end)} curves. "
    else:
        txt += f"None at the end of the record in any of the {len(end)} curves. "
    worst_first = first.sort_values("gross_rate", ascending=False).head(3)
    worst_first = worst_first[worst_first["gross_errors"] > 0]
    if len(worst_first):
        txt += f"Most at the first evaluation ({fmt(first['t_s'].min())} s): " + "; ".join(
            f"{r.estimator}, σ = {fmt(r.gyro_sigma_deg_h)}°/h: {r.gross_errors} of {r.runs}" for r in worst_first.itertuples()
        ) + "."
    R.heading("Gross errors", 2)
    R.table(g, "gross_errors", "Table 8 — gross errors per curve and evaluation time", txt, inline=False)


# ---------------------------------------------------------------------------------------------------
COLS = ["model", "estimator", "bin_s", "compensation", "gyro_sigma_deg_h", "t_s", "runs", "rms_initial_deg", "rms_initial_lo", "rms_initial_hi", "crlb_initial_deg", "efficiency_initial", "rms_heading_deg", "crlb_heading_deg", "bias_remaining_pct", "failure_rate", "wall_time_s"]


def render(R):
    cids = list(R.spec.campaigns)
    below = {R.campaign(c).name: R.runs_per_point(c) for c in cids if R.runs_per_point(c) < 500}
    if below:
        R.notes.append(
            "Runs per point below the paper's 500 where the spec says so: "
            + ", ".join(f"{name} {n}" for name, n in below.items())
            + "; the 95% bootstrap intervals of every RMS show what that costs."
        )
    R.heading("Fig. 4 — trajectories and the bandwidth parameter", 2)
    _fig4(R)
    s = _table(R, cids)
    models = [m for m in ("planar", "spatial") if (s["model"] == m).any()]
    R.heading("Fig. 5 — bin size over time", 2)
    f5 = _fig5(R, s, models)
    if len(f5):
        R.table(f5[COLS], "fig5", "Table 5 — data of Fig. 5", inline=False)
    R.heading("Fig. 6 — noise limit and integration limit", 2)
    f6, lim = _fig6(R, s, models)
    if len(f6):
        R.table(f6[COLS], "fig6", "Table 6 — data of Fig. 6 (end of record)", inline=False)
    if len(lim):
        R.table(
            lim,
            "integration_limit",
            "Table 6b — the integration limit: zeroth-order against exact compensation at the lowest noise",
            "rms_zeroth_deg is the integration limit of each bin size (the floor of the dashed curves); zeroth_over_crlb > 1 says how far above the bound it sits; the slopes are log-log gradients against σ (1 = noise-limited, 0 = level).",
        )
    R.heading("Fig. 7 — noise level over time", 2)
    f7 = _fig7(R, s, models)
    if len(f7):
        R.table(f7[COLS], "fig7", "Table 7 — data of Fig. 7", inline=False)
    _gross_section(R, cids)
