"""``field``: every estimator, none given an initial heading, on the motions of the field — per motion, the
initial and the final heading against the bound over time, NEES, gross errors, and which family wins.

The renderer knows estimators by their declared family (smoother, filter, analytic) and by the three
labels the spec's options name: ``pipeline`` (the two-stage pipeline), ``gaussian_sum`` (the filters
that run a bank round the circle) and ``smoothers``. A difference between two RMS values is called a
win only where their 95% bootstrap intervals do not overlap.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from northbench.compare.metrics import nees_summary, rms, rms_bound
from northbench.compare.report import fmt, pct

from .common import color_of, declarations, figure, minutes, ratio, stats

NEAR = 1.1  # within this RMS ratio of each other: "level", whatever the intervals say


def _best(L: pd.DataFrame, names) -> pd.Series | None:
    g = L[L["estimator"].isin(list(names))]
    g = g[np.isfinite(g["rms_initial_deg"].to_numpy(float))]
    return g.loc[g["rms_initial_deg"].idxmin()] if len(g) else None


def _outside_band(g: pd.DataFrame) -> pd.DataFrame:
    """The rows whose mean NEES of the initial heading lies outside its χ² band."""
    return g[(g["nees_initial_mean"] < g["nees_initial_lo"]) | (g["nees_initial_mean"] > g["nees_initial_hi"])]


def _versus(a: pd.Series, b: pd.Series) -> str:
    """'a beats b' / 'level' / 'b beats a', with the ratio, by the RMS of the initial heading and its interval."""
    r = ratio(a["rms_initial_deg"], b["rms_initial_deg"])
    apart = a["rms_initial_hi"] < b["rms_initial_lo"] or b["rms_initial_hi"] < a["rms_initial_lo"]
    if not np.isfinite(r):
        return "not comparable"
    if abs(np.log(r)) <= np.log(NEAR) or not apart:
        return f"level ({a['estimator']} {fmt(r)}× {b['estimator']}'s RMS{'' if apart else ', intervals overlap'})"
    return f"{a['estimator'] if r < 1 else b['estimator']} wins by {fmt(max(r, 1 / r))}×"


def render(R):
    o = R.options
    order = list(o.get("order", list(R.spec.campaigns)))
    names = dict(o.get("scenario_labels", {}))
    pipeline = o.get("pipeline")
    gsum = list(o.get("gaussian_sum", []))
    smoothers = list(o.get("smoothers", []))
    classical = list(o.get("classical", []))
    ests = R.labels(order[0])
    decl = declarations(R.campaign(order[0]))
    statics = [e for e in ests if "static" in decl[e]["assumes"]]
    aided = [e for e in ests if decl[e]["aided"]]
    frames = {cid: R.data(cid) for cid in order}
    S = {cid: stats(frames[cid], ["estimator"]) for cid in order}
    runs = R.runs_per_point(order[0])
    times = sorted({float(t) for cid in order for t in S[cid]["t_s"]})
    T = max(times)

    R.notes.append(
        "No estimator is given an initial heading"
        + (f" (except {', '.join(aided)})" if aided else "")
        + ": the Kalman filters run their Gaussian-sum bank round the circle, the smoothers their global heading search, and the field methods "
        "start from the inertial-frame alignment. Each run is judged against the unaided Cramér–Rao bound, or, for an estimator that assumes a static "
        "platform (" + (", ".join(statics) or "none") + "), against the known-rotation bound. Intervals: 95% bootstrap over "
        f"{runs} runs per point; a gross error is an initial or final heading more than 5 bounds off (or a run that raised)."
    )

    # --- one figure per motion ----------------------------------------------------------------------
    R.heading("Per motion: the initial and the final heading over time", 2)
    for k, cid in enumerate(order):
        s = S[cid]
        fig, ax = figure(1, 2, w=5.2, h=4.0, sharey=False)
        ref = s[~s["estimator"].isin(statics)]
        for j, (col, bcol, title) in enumerate((("initial", "bound_initial_deg", "initial heading (at t0)"), ("heading", "bound_heading_deg", "final heading (at the evaluation time)"))):
            a = ax[0, j]
            b = ref[bcol].to_numpy(float)
            ymax = 30.0 * float(np.nanmax(np.r_[b[np.isfinite(b)], 1e-3]))  # 30 bounds: beyond, the estimator is named, not drawn
            off = []
            for i, e in enumerate(ests):
                g = s[s["estimator"] == e].sort_values("t_s")
                if not len(g):
                    continue
                c = color_of(e, i)
                y = g[f"rms_{col}_deg"].to_numpy(float)
                if not np.isfinite(y).any() or np.nanmin(y) > ymax:
                    off.append(f"{e} {fmt(y[-1])}°")
                    continue
                x = minutes(g["t_s"]) * (1 + 0.012 * (i - len(ests) / 2))
                err = np.vstack([y - g[f"rms_{col}_lo"].to_numpy(float), g[f"rms_{col}_hi"].to_numpy(float) - y])
                a.errorbar(x, y, yerr=np.where(np.isfinite(err), err, 0), fmt="o-", color=c, ms=3, lw=1.1, capsize=2, elinewidth=0.7, label=e)
            bb = ref.groupby("t_s")[bcol].mean()
            a.plot(minutes(bb.index), bb.values, "k--", lw=2, label="Cramér–Rao bound")
            kb = s[s["estimator"].isin(statics)].groupby("t_s")[bcol].mean()
            if len(kb):
                a.plot(minutes(kb.index), kb.values, "k:", lw=1.5, label="bound, platform known not to turn")
            if off:
                a.text(0.02, 0.02, "off scale: " + ", ".join(off), transform=a.transAxes, fontsize=7, va="bottom")
            a.set_xscale("log")
            a.set_yscale("log")
            a.set_xticks([minutes(t) for t in times], [fmt(minutes(t)) for t in times])
            a.set_xlabel("record length used (min)")
            a.set_ylabel(f"RMS error of the {title.split(' (')[0]} (deg)")
            a.set_title(f"{names.get(cid, cid)}: {title}", fontsize=9)
            a.grid(True, which="both", alpha=0.3)
        ax[0, 1].legend(fontsize=7, loc="upper right", ncol=2)
        R.figure(fig, f"motion_{cid}", f"Fig. {k + 1} — {names.get(cid, cid)}", _motion_text(s, ests, statics, times, names.get(cid, cid)))

    # --- tables -------------------------------------------------------------------------------------
    rows = []
    for cid in order:
        s = S[cid].copy()
        s.insert(0, "motion", cid)
        rows.append(s)
    det = pd.concat(rows, ignore_index=True)
    cols = [
        "motion", "estimator", "t_s", "runs", "rms_initial_deg", "rms_initial_lo", "rms_initial_hi", "bound_initial_deg", "bound_kind", "efficiency_initial",
        "rms_heading_deg", "rms_heading_lo", "rms_heading_hi", "bound_heading_deg", "efficiency_heading", "nees_initial_mean", "nees_initial_lo", "nees_initial_hi",
        "nees_mean", "nees_lo", "nees_hi", "failure_rate", "wall_time_s",
    ]
    det = det[cols].rename(columns={"failure_rate": "gross_error_rate"})
    R.table(
        det,
        "detail",
        "Table 2 — Every motion, estimator and evaluation time",
        "RMS of the initial and of the final heading with their 95% bootstrap intervals; the bounds are √(mean bound²) over the runs; NEES means with "
        "their two-sided χ² band (lo, hi); gross_error_rate: |err| > 5 bounds or raised; wall_time_s: estimator time up to that evaluation.",
        inline=False,
    )
    end = det[det["t_s"] == T]
    grid = pd.DataFrame({"estimator": ests})
    for cid in order:
        L = end[end["motion"] == cid].set_index("estimator")
        grid[cid] = [
            f"{fmt(L['rms_initial_deg'].get(e, np.nan))} ({fmt(L['efficiency_initial'].get(e, np.nan))})" + (f" {pct(L['gross_error_rate'].get(e))} gross" if L["gross_error_rate"].get(e, 0) > 0 else "")
            for e in ests
        ]
    bound_row = {"estimator": "bound"}
    for cid in order:
        L = end[(end["motion"] == cid) & ~end["estimator"].isin(statics)]
        bound_row[cid] = fmt(rms_bound(L["bound_initial_deg"]))
    grid = pd.concat([grid, pd.DataFrame([bound_row])], ignore_index=True)
    R.table(
        grid,
        "at_end",
        f"Table 1 — RMS error of the initial heading after {fmt(T / 60)} min, degrees (efficiency = bound / RMS), per motion",
        f"{runs} runs per cell; the last row is the unaided bound. Gross errors are given where there are any.",
    )
    nrows = []
    for e in ests:
        g = pd.concat([frames[cid][(frames[cid]["estimator"] == e) & (frames[cid]["t_s"] == T)] for cid in order])
        ns = nees_summary(g["nees_initial"])
        nrows.append({"estimator": e, "family": decl[e]["family"], "nees_initial_mean": ns["nees_mean"], "nees_lo": ns["nees_lo"], "nees_hi": ns["nees_hi"], "consistent": ns["consistent"], "gross_error_rate": float(np.mean(g["failed"].astype(bool))), "wall_s_per_run": float(np.nanmean(g["wall_time_s"].to_numpy(float)))})
    R.table(pd.DataFrame(nrows), "consistency", f"Table 3 — NEES of the initial heading after {fmt(T / 60)} min pooled over the motions, gross errors and cost", "NEES inside its two-sided 95% χ² band: σ is the error.")

    # --- reading ------------------------------------------------------------------------------------
    R.heading("Reading", 2)
    items = []
    fam_of = {e: decl[e]["family"] for e in ests}
    for cid in order:
        L = end[end["motion"] == cid]
        judged = L[~L["estimator"].isin(statics)]
        L = judged if len(judged) else L
        best = _best(L, ests)
        if best is None:
            continue
        fam_best = {}
        for fam in sorted(set(fam_of.values())):
            b = _best(L, [e for e in ests if fam_of[e] == fam])
            if b is not None:
                fam_best[fam] = b
        t = f"**{names.get(cid, cid)}**: the bound is {fmt(best['bound_initial_deg'])}°; best {best['estimator']} ({fam_of[best['estimator']]}) at {fmt(best['rms_initial_deg'])}° [{fmt(best['rms_initial_lo'])}, {fmt(best['rms_initial_hi'])}]"
        t += "; best per family: " + ", ".join(f"{f} {b['estimator']} {fmt(b['rms_initial_deg'])}°" for f, b in fam_best.items())
        p = _best(L, [pipeline]) if pipeline else None
        g = _best(L, gsum)
        sm = _best(L, smoothers)
        if p is not None and g is not None:
            t += f". Two-stage pipeline against the Gaussian-sum filters: {_versus(p, g)}"
        if p is not None and sm is not None:
            t += f"; against the smoothers: {_versus(p, sm)}"
        c = _best(L, classical)
        if p is not None and c is not None:
            t += f"; against the classical coarse methods ({', '.join(classical)}): {_versus(p, c)}"
        full = end[end["motion"] == cid]
        bad = _outside_band(full).set_index("estimator")["nees_initial_mean"]
        out = [f"{e} {fmt(bad[e])}" for e in ests if e in bad.index]  # in the spec's order
        band_txt = f"[{fmt(full['nees_initial_lo'].iloc[0])}, {fmt(full['nees_initial_hi'].iloc[0])}]"
        t += f". NEES of the initial heading outside its 95% band {band_txt}: " + (", ".join(out) if out else "none")
        early = S[cid][(S[cid]["t_s"] == times[0]) & S[cid]["estimator"].isin([x for x in (pipeline, *gsum, *smoothers) if x])]
        if len(early):
            e0 = early.loc[early["rms_initial_deg"].idxmin()]
            t += f". After {fmt(times[0] / 60)} min the lead is {e0['estimator']}'s ({fmt(e0['rms_initial_deg'])}° against the bound {fmt(e0['bound_initial_deg'])}°)"
        items.append(t + ".")
    items.insert(0, _overall(end, order, names, pipeline, gsum, smoothers, classical))
    for c in statics:
        parts = []
        for cid in order:
            g = frames[cid][(frames[cid]["estimator"] == c) & (frames[cid]["t_s"] == T)]
            L = end[end["motion"] == cid]
            unaided = L[~L["estimator"].isin(statics)]
            best = _best(unaided, ests)
            known = rms_bound(g["bound_initial_deg"])
            part = f"{names.get(cid, cid)}: {fmt(rms(g['initial_heading_err_deg']))}° RMS, median σ {fmt(float(np.median(g['initial_heading_sigma_deg'])))}°, against the known-rotation bound {fmt(known)}°"
            if best is not None:
                part += f" (the unaided bound {fmt(best['bound_initial_deg'])}°, the best unaided estimator {best['estimator']} {fmt(best['rms_initial_deg'])}°)"
            parts.append(part)
        items.append(
            f"{c} is told the platform does not turn, and is judged against the bound of a platform known not to turn — {'; '.join(parts)}. "
            "The ratio of the two bounds is what the declaration can buy; where its σ is that of a uniform heading (≈ 104°) it saw a turn and says it cannot align."
        )
    R.bullets(items)


def _overall(end, order, names, pipeline, gsum, smoothers, classical) -> str:
    """One sentence per group over every motion: the range of its efficiency and where its NEES leaves the band."""

    def eff_range(group):
        g = end[end["estimator"].isin(group)]
        if not len(g):
            return None
        e = g["efficiency_initial"].to_numpy(float)
        return f"efficiency {fmt(np.nanmin(e))}–{fmt(np.nanmax(e))}"

    def nees_out(group):
        g = end[end["estimator"].isin(group)]
        bad = _outside_band(g)
        if not len(bad):
            return "NEES inside its band on every motion"
        return "NEES outside its band on " + ", ".join(sorted({names.get(m, m) for m in bad["motion"]})) + f" ({fmt(bad['nees_initial_mean'].min())}–{fmt(bad['nees_initial_mean'].max())})"

    parts = []
    for label, group in (("the two-stage pipeline", [pipeline] if pipeline else []), ("the smoothers", smoothers), ("the Gaussian-sum filters", gsum), ("the classical coarse methods", classical)):
        r = eff_range(group)
        if r:
            parts.append(f"{label} ({', '.join(group)}): {r}, {nees_out(group)}")
    return f"**Over the {len(order)} motions** after {fmt(float(end['t_s'].max()) / 60)} min: " + "; ".join(parts) + "."


def _motion_text(s, ests, statics, times, name) -> str:
    T = max(times)
    L = s[s["t_s"] == T].set_index("estimator")
    parts = []
    for e in ests:
        if e not in L.index:
            continue
        r = L.loc[e]
        parts.append(
            f"{e} {fmt(r['rms_initial_deg'])}° [{fmt(r['rms_initial_lo'])}, {fmt(r['rms_initial_hi'])}] (efficiency {fmt(r['efficiency_initial'])}, NEES {fmt(r['nees_initial_mean'])}"
            + (f", {pct(r['failure_rate'])} gross" if r["failure_rate"] > 0 else "")
            + ")"
        )
    b = L[~L.index.isin(statics)]["bound_initial_deg"]
    return (
        f"{name}, after {fmt(T / 60)} min, RMS of the initial heading [95% interval]: " + "; ".join(parts)
        + f". The bound is {fmt(rms_bound(b))}°. Left: the initial heading; right: the heading at the evaluation time, whose bound "
        "is the attitude's own at that time. Points are offset slightly in time for legibility."
    )
