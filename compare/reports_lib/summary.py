"""``summary``: one row per estimator on the standard scenarios — efficiency, NEES, run time, failures."""

from __future__ import annotations

import numpy as np
import pandas as pd

from northbench.compare.metrics import nees_summary
from northbench.compare.report import fmt

from .common import color_of, declarations, figure, last_time, minutes, ratio, stats


def render(R):
    opts = R.options
    order = list(opts.get("order", list(R.spec.campaigns)))
    labels = dict(opts.get("scenario_labels", {}))
    aid = opts.get("aiding_deg", 5)
    frames, S = {}, {}
    for cid in order:
        df = R.data(cid)
        frames[cid] = df
        S[cid] = stats(df, ["estimator"])
    ests = R.labels(order[0])
    decl = declarations(R.campaign(order[0]))
    aided = {e: (d["aid"].error_deg if d["aided"] else None) for e, d in decl.items()}
    smoothers = [e for e in ests if decl[e]["family"] == "smoother" and not aided.get(e)]
    statics = [e for e in ests if "static" in decl[e]["assumes"]]
    T_end = {cid: float(frames[cid]["t_s"].max()) for cid in order}
    aid_text = next((d["aid"].describe() for d in decl.values() if d["aided"]), "")

    R.notes.append(
        f"Aided estimators ({', '.join(e for e in ests if aided.get(e))}) get an initial heading {aid_text}: "
        "the aid is drawn from the distribution it declares. The others get no heading. Each run is judged against the bound of what "
        "it is given and what it assumes: the aided bound (the unaided bound with the aid's prior added) for the aided, the "
        "known-rotation bound for an estimator that assumes a static platform ("
        + (", ".join(statics) or "none")
        + "), the unaided bound otherwise. Efficiency = √(mean bound²) / RMS, with a 95% bootstrap interval over runs."
    )
    R.heading("Accuracy against the bound", 2)

    # --- figure 1: RMS over time ---------------------------------------------------------------------
    fig, ax = figure(1, len(order), w=4.6, h=3.8, sharey=True)
    for j, cid in enumerate(order):
        a = ax[0, j]
        s = S[cid]
        ref = s[~s["estimator"].isin(statics)]
        ymax = 4.0 * float(np.nanmax(np.r_[ref["rms_initial_hi"].to_numpy(float), ref["crlb_initial_deg"].to_numpy(float)])) if len(ref) else np.inf
        span = float(s["t_s"].max() - s["t_s"].min()) / 60.0 or 1.0
        for i, e in enumerate(ests):
            g = s[s["estimator"] == e].sort_values("t_s")
            if not len(g):
                continue
            c = color_of(e, i)
            if np.nanmin(g["rms_initial_deg"]) > ymax:  # off scale (coarse on a turning platform): say so instead
                a.text(0.02, 0.97 - 0.06 * i, f"{e}: {fmt(g['rms_initial_deg'].iloc[-1])}° (off scale)", transform=a.transAxes, fontsize=7, color=c, va="top")
                continue
            x = minutes(g["t_s"]) + (i - len(ests) / 2) * 0.008 * span
            y = g["rms_initial_deg"].to_numpy(float)
            err = np.vstack([y - g["rms_initial_lo"].to_numpy(float), g["rms_initial_hi"].to_numpy(float) - y])
            a.errorbar(x, y, yerr=np.where(np.isfinite(err), err, 0), fmt="o-", color=c, ms=3, lw=1.2, capsize=2, elinewidth=0.8, label=e + (" (aided)" if aided.get(e) else ""))
        b = s[s["estimator"] == ests[1 if len(ests) > 1 else 0]].sort_values("t_s")
        a.plot(minutes(b["t_s"]), b["crlb_initial_deg"], "k--", lw=2, label="CRLB (no heading prior)")
        fa = s[s["estimator"].isin([e for e in ests if aided.get(e)])]
        if len(fa):
            fb = fa.groupby("t_s")["crlb_aided_deg"].mean()
            a.plot(minutes(fb.index), fb.values, ":", color="0.35", lw=2, label=f"CRLB with the {fmt(aid)}° aid")
        a.set_yscale("log")
        a.set_title(labels.get(cid, cid), fontsize=10)
        a.set_xlabel("record length used (min)")
        a.grid(True, which="both", alpha=0.3)
    ax[0, 0].set_ylabel("RMS initial-heading error (deg)")
    ax[0, -1].legend(fontsize=7, loc="upper right")
    texts = []
    for cid in order:
        s = last_time(S[cid], ["estimator"])
        un = s[~s["estimator"].map(lambda e: bool(aided.get(e)))]
        best = un.loc[un["rms_initial_deg"].idxmin()] if len(un) else None
        fl = s[s["estimator"].map(lambda e: bool(aided.get(e)))]
        bestf = fl.loc[fl["rms_initial_deg"].idxmin()] if len(fl) else None
        t = f"*{labels.get(cid, cid)}*, after {fmt(T_end[cid] / 60)} min: the bound is {fmt(s['crlb_initial_deg'].mean())}°"
        if bestf is not None:
            t += f" ({fmt(bestf['crlb_aided_deg'])}° with the {fmt(aid)}° aid)"
        if best is not None:
            t += f"; the best unaided estimator is {best['estimator']} at {fmt(best['rms_initial_deg'])}° RMS (efficiency {fmt(best['efficiency_initial'])})"
        if bestf is not None:
            t += f", the best aided estimator {bestf['estimator']} at {fmt(bestf['rms_initial_deg'])}° (efficiency {fmt(bestf['efficiency_initial_unaided'])} against the unaided bound, {fmt(bestf['efficiency_initial'])} against the aided one)"
        for c in statics:
            co = s[s["estimator"] == c]
            if len(co):
                t += f"; {c} (assumes a static platform) {fmt(co['rms_initial_deg'].iloc[0])}° against its known-rotation bound {fmt(co['bound_initial_deg'].iloc[0])}°"
        texts.append(t + ".")
    R.figure(
        fig,
        "accuracy_vs_time",
        "Fig. 1 — RMS error of the initial heading against the record length, with the Cramér–Rao bound",
        " ".join(texts) + f" Error bars: 95% bootstrap interval of the RMS over {R.runs_per_point(order[0])} runs per point (points offset slightly in time for legibility).",
    )

    # --- figure 2: efficiency bars ------------------------------------------------------------------
    fig, ax = figure(1, 1, w=9.0, h=3.6)
    a = ax[0, 0]
    width = 0.8 / max(1, len(order))
    last = {cid: last_time(S[cid], ["estimator"]).set_index("estimator") for cid in order}
    x = np.arange(len(ests))
    for j, cid in enumerate(order):
        vals = np.array([last[cid]["efficiency_initial"].get(e, np.nan) for e in ests], float)
        lo = np.array([last[cid]["efficiency_initial_lo"].get(e, np.nan) for e in ests], float)
        hi = np.array([last[cid]["efficiency_initial_hi"].get(e, np.nan) for e in ests], float)
        err = np.vstack([vals - lo, hi - vals])
        a.bar(x + (j - (len(order) - 1) / 2) * width, np.nan_to_num(vals, nan=0.0), width * 0.9, yerr=np.nan_to_num(err, nan=0.0), capsize=2, error_kw={"elinewidth": 0.8}, label=labels.get(cid, cid), color=["#4c72b0", "#dd8452", "#55a868", "#c44e52"][j % 4])
        va = [last[cid]["efficiency_initial_unaided"].get(e, np.nan) if (aided.get(e) or e in statics) else np.nan for e in ests]
        a.scatter(x + (j - (len(order) - 1) / 2) * width, va, marker="_", s=200, color="k", zorder=3, label="against the unaided bound" if j == 0 else None)
    a.axhline(1.0, color="k", lw=1, ls="--")
    a.set_xticks(x, [e + ("\n(aided)" if aided.get(e) else "\n(static)" if e in statics else "") for e in ests])
    a.set_ylabel("efficiency = bound / RMS")
    a.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=4)
    a.grid(True, axis="y", alpha=0.3)
    ymax = np.nanmax([last[cid]["efficiency_initial"].max() for cid in order] + [1.2])
    a.set_ylim(0, min(max(1.3, ymax * 1.25), 5))
    eff_txt = []
    for e in ests:
        parts = [f"{fmt(last[cid]['efficiency_initial'].get(e, np.nan))} [{fmt(last[cid]['efficiency_initial_lo'].get(e, np.nan))}, {fmt(last[cid]['efficiency_initial_hi'].get(e, np.nan))}] ({cid})" for cid in order]
        eff_txt.append(f"{e}: " + ", ".join(parts))
    txt = (
        "Efficiency (the bound each run is judged against / RMS) after the full record, with its 95% bootstrap interval — "
        + "; ".join(eff_txt)
        + ". Black ticks: aided and static-assuming estimators against the unaided bound, which they may beat, since they are given or assume "
        "information the unaided bound does not hold. "
    )
    above = [f"{e} on {cid}" for cid in order for e in ests if last[cid]["efficiency_initial_lo"].get(e, 0) > 1.0]
    within = [f"{e} on {cid}" for cid in order for e in ests if last[cid]["efficiency_initial"].get(e, 0) > 1.0 and not last[cid]["efficiency_initial_lo"].get(e, 0) > 1.0]
    if within:
        txt += "Above 1 but with 1 inside the interval (run-to-run scatter of an RMS around the bound, not a better-than-bound estimator): " + ", ".join(within) + ". "
    if above:
        txt += "Above 1 with the whole interval above 1 — beyond sampling, the bound does not hold for what these runs were given: " + ", ".join(above) + ". "
    R.figure(fig, "efficiency", "Fig. 2 — Efficiency per estimator and scenario (1.0 = at the Cramér–Rao bound)", txt)

    # --- tables --------------------------------------------------------------------------------------
    rows = []
    for e in ests:
        r = {"estimator": e, "aided": bool(aided.get(e)), "aid_deg": aided.get(e) or np.nan}
        nees_vals, fails, walls, rtfs = [], [], [], []
        for cid in order:
            L = last[cid]
            r[f"efficiency_{cid}"] = L["efficiency_initial"].get(e, np.nan)
            r[f"efficiency_{cid}_lo"] = L["efficiency_initial_lo"].get(e, np.nan)
            r[f"efficiency_{cid}_hi"] = L["efficiency_initial_hi"].get(e, np.nan)
            r[f"bound_{cid}"] = L["bound_kind"].get(e, "")
            r[f"rms_{cid}_deg"] = L["rms_initial_deg"].get(e, np.nan)
            df = frames[cid]
            g = df[(df["estimator"] == e) & (df["t_s"] == df["t_s"].max())]
            nees_vals.append(g["nees_initial"].to_numpy(float))
            fails.append(g["failed"].to_numpy(bool))
            walls.append(g["wall_time_s"].to_numpy(float))
            rtfs.append(g["real_time_factor"].to_numpy(float))
        ns = nees_summary(np.concatenate(nees_vals))
        r.update(
            {
                "nees_initial_mean": ns["nees_mean"],
                "nees_band_lo": ns["nees_lo"],
                "nees_band_hi": ns["nees_hi"],
                "nees_consistent": ns["consistent"],
                "wall_s_per_run": float(np.nanmean(np.concatenate(walls))),
                "real_time_factor_median": float(np.nanmedian(np.concatenate(rtfs))),
                "gross_error_rate": float(np.mean(np.concatenate(fails))),
                "runs": int(sum(len(x) for x in fails)),
            }
        )
        rows.append(r)
    tab = pd.DataFrame(rows)
    best_rt = tab.loc[tab["wall_s_per_run"].idxmin()]
    cons = [r["estimator"] for r in rows if r["nees_consistent"]]
    incons = [f"{r['estimator']} ({fmt(r['nees_initial_mean'])})" for r in rows if not r["nees_consistent"] and np.isfinite(r["nees_initial_mean"])]
    t = (
        f"One row per estimator, at the end of the {fmt(max(T_end.values()) / 60)}-min records. efficiency_ID = √(mean bound²) / RMS of the initial heading "
        "against the bound named in bound_ID, with its 95% bootstrap interval (_lo, _hi); NEES of the initial heading pooled over the three scenarios with its "
        f"two-sided 95% χ² band; wall_s_per_run = estimator time per run (a batch smoother re-solves at each of the {len(R.campaign(order[0]).eval_times_s or [1])} "
        "evaluation times); real-time factor = record length / wall time (median); gross_error_rate = runs whose initial or final heading error "
        "exceeds 5 × its bound (or that raised). "
        f"Consistent (mean NEES inside the band): {', '.join(cons) or 'none'}"
        + (f"; outside: {', '.join(incons)}" if incons else "")
        + f". Fastest: {best_rt['estimator']} ({fmt(best_rt['wall_s_per_run'])} s per run)."
    )
    R.table(tab, "summary", "Table 1 — Summary per estimator", t)

    det = []
    for cid in order:
        L = last_time(S[cid], ["estimator"])
        L.insert(0, "scenario", cid)
        det.append(L)
    det = pd.concat(det, ignore_index=True)
    cols = [
        "scenario", "estimator", "t_s", "runs", "rms_initial_deg", "rms_initial_lo", "rms_initial_hi", "crlb_initial_deg", "bound_kind", "bound_initial_deg",
        "efficiency_initial", "efficiency_initial_lo", "efficiency_initial_hi", "rms_heading_deg", "bound_heading_deg", "efficiency_heading", "nees_initial_mean",
        "nees_initial_lo", "nees_initial_hi", "nees_mean", "converged_initial_frac", "failure_rate", "wall_time_s", "rtf_median",
    ]
    det = det.rename(columns={"failure_rate": "gross_error_rate"})
    cols = [("gross_error_rate" if c == "failure_rate" else c) for c in cols]
    R.table(det[cols], "detail", "Table 2 — Per scenario and estimator at the end of the record (initial and current heading)", "RMS with 95% bootstrap interval (lo, hi); bounds are √(mean bound²) over the runs of each run's own bound (crlb: unaided; bound: the one the run is judged against, of kind bound_kind); gross_error_rate: |err| > 5 × bound.")

    # --- what it says, against the paper and the design anchors --------------------------------------
    R.heading("Reading", 2)
    filters = [e for e in ests if aided.get(e)]
    items = []
    for cid in order:
        L = last[cid]
        if smoothers and filters:
            sm = min(L["rms_initial_deg"].get(e, np.inf) for e in smoothers)
            fl = min(L["rms_initial_deg"].get(e, np.inf) for e in filters)
            verdict = (
                "the aided filters are as accurate as the unaided smoothers (within 10%)"
                if abs(ratio(fl, sm) - 1) <= 0.1
                else ("the aided filters are more accurate — the 5° aid is information the smoothers do not get" if fl < sm else "the smoothers are more accurate")
            )
            items.append(f"{labels.get(cid, cid)}: best smoother {fmt(sm)}°, best aided filter {fmt(fl)}° (ratio {fmt(ratio(fl, sm))}): {verdict}.")
    if smoothers:
        rot = [cid for cid in order if cid != "static"]
        worst = max((last[cid]["rms_initial_deg"].get(e, np.nan) for cid in rot for e in smoothers), default=np.nan)
        items.append(
            f"Anchor: PSINS's Kalman alignment, given a heading 5° off, ends within 0.01°–0.33° on 10-min tactical rotating records; "
            f"the smoothers here, given **no** heading, reach at worst {fmt(worst)}° RMS on the rotating scenarios "
            + ("— inside that range." if worst <= 0.33 else "— outside that range.")
        )
    for c in statics:
        rot_fail = [f"{fmt(last[cid]['rms_initial_deg'].get(c))}° on {cid}" for cid in order if cid != "static"]
        L = last["static"] if "static" in last else None
        items.append(
            f"{c} assumes a static platform: {fmt(L['rms_initial_deg'].get(c)) if L is not None else 'n/a'}° on the static navigation-grade record against "
            f"its known-rotation bound {fmt(L['bound_initial_deg'].get(c)) if L is not None else 'n/a'}° (the unaided bound, which does not know that the platform "
            f"does not turn, is {fmt(L['crlb_initial_deg'].get(c)) if L is not None else 'n/a'}°); {', '.join(rot_fail)} once the platform turns (its declared expected failure)."
        )
    if smoothers and filters:
        losses = []
        for cid in order:
            L = last[cid]
            sm = min(L["rms_initial_deg"].get(e, np.inf) for e in smoothers)
            fl = min(L["rms_initial_deg"].get(e, np.inf) for e in filters)
            if ratio(fl, sm) > 1.1:
                losses.append(f"{cid} (filters {fmt(ratio(fl, sm))}x the smoothers' RMS)")
        items.append(
            "The paper (§II-F, §VI) expects filters to lose to smoothers through marginalisation (\"baking\"). "
            + (
                f"Here, aided by {fmt(aid)}°, the filters lose on: {', '.join(losses)}; elsewhere they match or beat the unaided smoothers."
                if losses
                else f"Here, aided by {fmt(aid)}°, the filters match or beat the unaided smoothers on every scenario: no baking shows with a {fmt(aid)}° aid."
            )
            + " Where the initial heading is not known see the `baking` report."
        )
    R.bullets(items)
