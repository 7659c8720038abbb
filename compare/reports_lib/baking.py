"""``baking``: filters against smoothers as the initial heading uncertainty grows; inflated process noise."""

from __future__ import annotations

import numpy as np
import pandas as pd

from compare.report import fmt, pct

from .common import band, color_of, figure, minutes, nees_band, ratio, stats

COLS = ["estimator", "name", "aid_deg", "process_noise_scale", "t_s", "runs", "rms_initial_deg", "rms_initial_lo", "rms_initial_hi", "crlb_initial_deg", "crlb_aided_deg", "efficiency_initial", "efficiency_aided", "rms_heading_deg", "nees_initial_mean", "nees_initial_lo", "nees_initial_hi", "converged_initial_frac", "failure_rate", "wall_time_s"]


def _meta(R, cid):
    out = {}
    for e in R.campaign(cid).estimators:
        out[e.label] = {"name": e.name, "aid_deg": e.initial_heading_error_deg if e.initial_heading_error_deg is not None else np.nan, "process_noise_scale": float(e.params.get("process_noise_scale", np.nan)) if isinstance(e.params.get("process_noise_scale"), (int, float)) else np.nan}
    return out


def _stats(R, cid):
    df = R.data(cid)
    s = stats(df, ["estimator"])
    meta = _meta(R, cid)
    for k in ("name", "aid_deg", "process_noise_scale"):
        s[k] = s["estimator"].map(lambda e: meta[e][k])
    return s.sort_values(["estimator", "t_s"]).reset_index(drop=True)


def _first_time(g, col, thr):
    ok = g[g[col] >= thr]
    return float(ok["t_s"].iloc[0]) if len(ok) else float("nan")


def _curves(a, sm, f, smoothers, filters, col, smoother_label="{}"):
    """Plot ``col`` over time on axes ``a``: smoothers solid (squares), filters dashed (circles).
    → [(index, name, rows)] of the filters with data at this aid level."""
    for i, name in enumerate(smoothers):
        g = sm[sm["name"] == name]
        a.plot(minutes(g["t_s"]), g[col], "s-", ms=3, color=color_of(name, i), label=smoother_label.format(name))
    out = []
    for i, name in enumerate(filters):
        g = f[f["name"] == name]
        if len(g):
            a.plot(minutes(g["t_s"]), g[col], "o--", ms=3, color=color_of(name, i), label=name)
            out.append((i, name, g))
    return out


def render(R):
    o = R.options
    filters = list(o.get("filters", ["ekf", "ukf", "ekf-rts"]))
    smoothers = list(o.get("smoothers", ["lm", "isam2"]))
    s = _stats(R, "aiding")
    levels = [lv for lv in o.get("aiding_levels_deg", [1, 10, 45, 90, 180]) if np.isclose(s["aid_deg"], lv).any()]
    sm = s[s["name"].isin(smoothers)]
    T = float(s["t_s"].max())
    end = s[s["t_s"] == T].set_index("estimator")
    runs = R.runs_per_point("aiding")

    R.heading("Growing initial heading uncertainty", 2)
    # --- Fig 1: RMS over time -----------------------------------------------------------------------
    fig, ax = figure(1, len(levels), w=3.6, h=3.6, sharey=True)
    for j, lv in enumerate(levels):
        a = ax[0, j]
        f = s[np.isclose(s["aid_deg"], lv)]
        for i, name, g in _curves(a, sm, f, smoothers, filters, "rms_initial_deg", "{} (no aid)"):
            band(a, minutes(g["t_s"]), g["rms_initial_lo"], g["rms_initial_hi"], color_of(name, i), 0.1)
        b = sm.groupby("t_s")["crlb_initial_deg"].mean()
        a.plot(minutes(b.index), b.values, "k:", lw=2, label="CRLB, no aid")
        fb = f.groupby("t_s")["crlb_aided_deg"].mean()
        a.plot(minutes(fb.index), fb.values, ":", color="0.5", lw=2, label="CRLB with the aid")
        a.set_yscale("log")
        a.set_title(f"aid ±{fmt(lv)}° (σ = {fmt(lv)}°)", fontsize=10)
        a.set_xlabel("time (min, log scale)")
        a.set_xscale("log")
        a.grid(True, which="both", alpha=0.3)
    ax[0, 0].set_ylabel("RMS initial-heading error (deg)")
    ax[0, -1].legend(fontsize=7)
    best_sm = min((end["rms_initial_deg"].get(n, np.inf) for n in end.index if end.loc[n, "name"] in smoothers), default=np.nan)
    parts = []
    worst_ratio = (None, 0.0)
    for lv in levels:
        fl = end[np.isclose(end["aid_deg"], lv)]
        r = {n: ratio(fl[fl["name"] == n]["rms_initial_deg"].iloc[0], best_sm) for n in filters if (fl["name"] == n).any()}
        for n, v in r.items():
            if np.isfinite(v) and v > worst_ratio[1]:
                worst_ratio = (f"{n} at ±{fmt(lv)}°", v)
        parts.append(f"±{fmt(lv)}°: " + ", ".join(f"{n} {fmt(fl[fl['name'] == n]['rms_initial_deg'].iloc[0])}°" for n in filters if (fl["name"] == n).any()))
    early = s[s["t_s"] == s["t_s"].min()].set_index("estimator")
    t0 = float(s["t_s"].min())
    early_txt = []
    for lv in levels:
        fl = early[np.isclose(early["aid_deg"], lv)]
        if len(fl):
            early_txt.append(f"±{fmt(lv)}°: {fmt(fl['rms_initial_deg'].min())}–{fmt(fl['rms_initial_deg'].max())}°")
    sm_early = early[early["name"].isin(smoothers)]["rms_initial_deg"]
    txt = (
        f"RMS error of the initial heading over time, one panel per aiding level ({runs} runs per point). After {fmt(T / 60)} min the best smoother has "
        f"{fmt(best_sm)}° (bound {fmt(end['crlb_initial_deg'].mean())}°) and the filters: " + "; ".join(parts) + ". "
        f"At {fmt(t0)} s the filters have " + ", ".join(early_txt) + f" against the smoothers' {fmt(sm_early.min())}–{fmt(sm_early.max())}°: a tight aid helps early, before the Earth rate has said much. "
    )
    if worst_ratio[0] is not None:
        if worst_ratio[1] > 1.25:
            txt += f"Baking shows: the worst filter ({worst_ratio[0]}) ends at {fmt(worst_ratio[1])}× the smoothers' RMS."
        else:
            txt += (
                f"No baking shows at the end: the worst filter ({worst_ratio[0]}) ends at {fmt(worst_ratio[1])}× the smoothers' RMS with aids up to ±{fmt(max(levels))}° — these filters start a Gaussian-sum bank "
                "of heading hypotheses for a wide prior and linearise about each, the paper's argument concerns a filter with a single linearisation."
            )
    R.figure(fig, "rms_vs_time_by_aid", "Fig. 1 — RMS initial-heading error over time, filters (aided ±e) against smoothers (no aid)", txt)

    # --- Fig 2: NEES over time ----------------------------------------------------------------------
    fig, ax = figure(1, len(levels), w=3.6, h=3.4, sharey=True)
    lo, hi = nees_band(runs)
    incons = []
    for j, lv in enumerate(levels):
        a = ax[0, j]
        a.axhspan(lo, hi, color="0.85", label=f"95% χ² band ({runs} runs)")
        a.axhline(1.0, color="k", lw=0.8)
        f = s[np.isclose(s["aid_deg"], lv)]
        for _, name, g in _curves(a, sm, f, smoothers, filters, "nees_initial_mean"):
            out = g[(g["nees_initial_mean"] > g["nees_initial_hi"]) | (g["nees_initial_mean"] < g["nees_initial_lo"])]
            if len(out):
                incons.append(f"{name} ±{fmt(lv)}° at {len(out)} of {len(g)} times (max mean NEES {fmt(g['nees_initial_mean'].max())})")
        a.set_yscale("log")
        a.set_title(f"aid ±{fmt(lv)}°", fontsize=10)
        a.set_xlabel("time (min, log scale)")
        a.set_xscale("log")
        a.grid(True, which="both", alpha=0.3)
    ax[0, 0].set_ylabel("mean NEES of the initial heading")
    ax[0, -1].legend(fontsize=7)
    sm_out = [f"{n} (max mean NEES {fmt(sm[sm['name'] == n]['nees_initial_mean'].max())} at {fmt(sm[sm['name'] == n].loc[sm[sm['name'] == n]['nees_initial_mean'].idxmax(), 't_s'])} s, {fmt(sm[sm['name'] == n]['nees_initial_mean'].iloc[-1])} at the end)" for n in smoothers if ((sm["name"] == n) & ((sm["nees_initial_mean"] > sm["nees_initial_hi"]) | (sm["nees_initial_mean"] < sm["nees_initial_lo"]))).any()]
    txt = (
        "Mean NEES (err²/σ²) of the initial heading; a consistent estimator stays in the grey χ² band. "
        + (f"Outside the band: {'; '.join(incons)}. " if incons else "Every filter stays inside the band at every time. ")
        + (f"Smoothers outside: {', '.join(sm_out)} — a smoother's σ is honest only once the heading is observable; before that a few runs sit far from the truth with a σ that does not cover it." if sm_out else "The smoothers stay inside it too.")
    )
    R.figure(fig, "nees_vs_time_by_aid", "Fig. 2 — Consistency over time: mean NEES of the initial heading", txt)

    # --- Fig 3: fraction converged --------------------------------------------------------------------
    fig, ax = figure(1, len(levels), w=3.6, h=3.2, sharey=True)
    conv_txt = []
    for j, lv in enumerate(levels):
        a = ax[0, j]
        f = s[np.isclose(s["aid_deg"], lv)]
        for _, name, g in _curves(a, sm, f, smoothers, filters, "converged_initial_frac"):
            t90 = _first_time(g, "converged_initial_frac", 0.9)
            conv_txt.append(f"{name} ±{fmt(lv)}°: {pct(g['converged_initial_frac'].iloc[-1])} at the end" + (f", ≥90% from {fmt(t90)} s" if np.isfinite(t90) else ", never 90%"))
        a.set_ylim(-0.03, 1.03)
        a.set_title(f"aid ±{fmt(lv)}°", fontsize=10)
        a.set_xlabel("time (min, log scale)")
        a.set_xscale("log")
        a.grid(True, alpha=0.3)
    ax[0, 0].set_ylabel("fraction converged (|err| ≤ 3σ and ≤ 1°)")
    ax[0, -1].legend(fontsize=7)
    smc = [f"{n}: {pct(sm[sm['name'] == n]['converged_initial_frac'].iloc[-1])}" + (lambda t: f", ≥90% from {fmt(t)} s" if np.isfinite(t) else ", never 90%")(_first_time(sm[sm["name"] == n], "converged_initial_frac", 0.9)) for n in smoothers if (sm["name"] == n).any()]
    R.figure(fig, "converged_vs_time_by_aid", "Fig. 3 — Fraction of runs converged over time", "Converged: initial-heading error within 3σ and within 1°. Smoothers " + "; ".join(smc) + ". Filters: " + "; ".join(conv_txt) + ".")

    tab = s[COLS].copy()
    R.table(tab, "aiding", "Table 1 — filters by aiding level and smoothers, every evaluation time", "", inline=False)
    ends = tab[tab["t_s"] == T][["estimator", "aid_deg", "rms_initial_deg", "crlb_initial_deg", "crlb_aided_deg", "efficiency_initial", "nees_initial_mean", "converged_initial_frac", "failure_rate"]]
    R.table(ends, "aiding_end", f"Table 2 — at the end of the record ({fmt(T / 60)} min)", "")

    # --- process noise --------------------------------------------------------------------------------
    if "noise" not in R.spec.campaigns:
        return
    R.heading("The usual remedy: inflated process noise", 2)
    q = _stats(R, "noise")
    Tq = float(q["t_s"].max())
    qe = q[q["t_s"] == Tq]
    aidq = float(np.nanmax(q["aid_deg"]))
    fig, ax = figure(1, 3, w=4.2, h=3.6)
    a = ax[0, 0]
    for i, name in enumerate(filters):
        g = qe[qe["name"] == name].sort_values("process_noise_scale")
        if len(g):
            a.plot(g["process_noise_scale"], g["rms_initial_deg"], "o-", color=color_of(name, i), label=name)
            band(a, g["process_noise_scale"], g["rms_initial_lo"], g["rms_initial_hi"], color_of(name, i), 0.1)
    for i, name in enumerate(smoothers):
        v = end[end["name"] == name]["rms_initial_deg"]
        if len(v):
            a.axhline(float(v.iloc[0]), color=color_of(name, i), ls="-.", lw=1, label=f"{name} (no aid)")
    a.axhline(float(qe["crlb_initial_deg"].mean()), color="k", ls=":", lw=2, label="CRLB")
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel("process noise scale")
    a.set_ylabel(f"RMS initial heading at {fmt(Tq / 60)} min (deg)")
    a.set_title(f"aid ±{fmt(aidq)}°", fontsize=10)
    a.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=7)
    a = ax[0, 1]
    name0 = filters[0]
    scales = sorted(q["process_noise_scale"].dropna().unique())
    for i, sc in enumerate(scales):
        g = q[(q["name"] == name0) & np.isclose(q["process_noise_scale"], sc)]
        a.plot(minutes(g["t_s"]), g["rms_initial_deg"], "o-", ms=3, color=plt_color(i), label=f"{name0} q×{fmt(sc)}")
    b = q.groupby("t_s")["crlb_initial_deg"].mean()
    a.plot(minutes(b.index), b.values, "k:", lw=2, label="CRLB")
    a.set_yscale("log")
    a.set_xlabel("time (min)")
    a.set_title(f"{name0} over time", fontsize=10)
    a.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=7)
    a = ax[0, 2]
    lo, hi = nees_band(R.runs_per_point("noise"))
    a.axhspan(lo, hi, color="0.85", label="95% χ² band")
    for i, name in enumerate(filters):
        g = qe[qe["name"] == name].sort_values("process_noise_scale")
        if len(g):
            a.plot(g["process_noise_scale"], g["nees_initial_mean"], "o-", color=color_of(name, i), label=name)
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel("process noise scale")
    a.set_ylabel("mean NEES (initial heading)")
    a.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=7)
    parts = []
    for name in filters:
        g = qe[qe["name"] == name].sort_values("process_noise_scale")
        if len(g) >= 2:
            parts.append(
                f"{name}: {fmt(g['rms_initial_deg'].iloc[0])}° at ×{fmt(g['process_noise_scale'].iloc[0])} → {fmt(g['rms_initial_deg'].iloc[-1])}° at ×{fmt(g['process_noise_scale'].iloc[-1])} "
                f"(×{fmt(ratio(g['rms_initial_deg'].iloc[-1], g['rms_initial_deg'].iloc[0]))}; efficiency {fmt(g['efficiency_initial'].iloc[0])} → {fmt(g['efficiency_initial'].iloc[-1])}; NEES {fmt(g['nees_initial_mean'].iloc[0])} → {fmt(g['nees_initial_mean'].iloc[-1])})"
            )
    txt = (
        f"Filters aided ±{fmt(aidq)}° with the process noise multiplied by the scale ({R.runs_per_point('noise')} runs per point). Steady-state cost after {fmt(Tq / 60)} min: "
        + "; ".join(parts)
        + ". Inflated process noise lets the filter forget its early linearisation, but it also forgets the Earth-rate information it has gathered: the steady-state error grows with the scale, as the paper (§II-F) says of this \"crude\" remedy."
        if parts
        else ""
    )
    grows = [ratio(qe[qe["name"] == n].sort_values("process_noise_scale")["rms_initial_deg"].iloc[-1], qe[qe["name"] == n].sort_values("process_noise_scale")["rms_initial_deg"].iloc[0]) for n in filters if (qe["name"] == n).sum() >= 2]
    if grows and not all(g > 1.1 for g in grows):
        txt = txt.replace("the steady-state error grows with the scale, as the paper (§II-F) says of this \"crude\" remedy.", "yet in these runs the steady-state error does not grow for every filter (ratios " + ", ".join(fmt(g) for g in grows) + ").")
    R.figure(fig, "process_noise", "Fig. 4 — Inflated process noise: steady-state accuracy and consistency", txt)
    R.table(q[COLS], "process_noise", "Table 3 — process-noise sweep, every evaluation time", "", inline=False)


def plt_color(i):
    from .common import CYCLE

    return CYCLE[i % len(CYCLE)]
