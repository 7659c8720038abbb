"""``baking``: single-linearisation filters started off the true heading (the disease), the remedies on the same
records, the unaided estimators, and a baking index per estimator and error.

The renderer knows no estimator by name. It reads from the spec's options a list of ``lines`` (label
prefix, legend, group "disease"/"remedy", the label of the line's reference run, optional
``overconfident``, ``color``, ``style``); the campaign labels are "<prefix> e=<error>". The unaided
estimators are the other labels that are given no aid (the smoothers and the two-stage pipeline: the
same at every error), drawn with their family.

The baking index and its paired bootstrap interval are computed in ``baking_index``; the figures'
prose is written in ``baking_text``. This module draws the figures and tables.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from northbench.compare.report import fmt, pct

from .baking_index import BAKES, CONVERGED, RECOVER, _end_errors, baking_table, paired_ratio, recovery_time
from .baking_text import _end_text, _fail_text, _noise_text, _physics_text, _remedy_text, _time_text, fmt_e
from .common import CYCLE, band, figure, minutes, nees_band, stats

COLS = ["estimator", "t_s", "runs", "rms_initial_deg", "rms_initial_lo", "rms_initial_hi", "crlb_initial_deg", "bound_initial_deg", "efficiency_initial_unaided", "nees_initial_mean", "nees_initial_lo", "nees_initial_hi", "converged_initial_frac", "median_initial_deg", "p95_initial_deg", "wall_time_s"]


def _lines(R, labels):
    out = []
    for i, ln in enumerate(R.options.get("lines", [])):
        d = {"prefix": ln["prefix"], "why": ln.get("why", ""), "legend": ln.get("legend", ln["prefix"]), "group": ln.get("group", "disease"), "reference": ln.get("reference"), "overconfident": bool(ln.get("overconfident", False)), "color": ln.get("color", CYCLE[i % len(CYCLE)]), "style": ln.get("style", "--" if ln.get("overconfident") else "-")}
        d["labels"] = {e: f"{ln['prefix']} e={fmt_e(e)}" for e in R.options.get("errors_deg", [])}
        d["labels"] = {e: lab for e, lab in d["labels"].items() if lab in labels}
        if d["labels"]:
            out.append(d)
    return out


def _time_axis(a, t_s):
    """Log time axis in minutes with plain tick labels over the evaluation times ``t_s`` (s)."""
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator

    a.set_xscale("log")
    m = minutes(sorted(set(float(t) for t in t_s)))
    a.xaxis.set_major_locator(FixedLocator(m))
    a.xaxis.set_minor_locator(NullLocator())
    a.xaxis.set_minor_formatter(NullFormatter())
    a.set_xticks(m, [fmt(x, 2) for x in m], fontsize=7)


def _handles(ax):
    """Legend handles and labels of all axes, each label once (first occurrence)."""
    seen = {}
    for a in ax.ravel():
        for h, lab in zip(*a.get_legend_handles_labels()):
            seen.setdefault(lab, h)
    return list(seen.values()), list(seen)


def _smc(R, i) -> str:
    c = R.options.get("smoother_colors", ["#2ca02c", "#17becf"])
    return c[i % len(c)]



def _first_of(g, mask):
    hit = g[mask.to_numpy(bool)]
    return float(hit["error_deg"].iloc[0]) if len(hit) else float("nan")


def render(R):
    o = R.options
    df = R.data("aiding")
    labels = R.labels("aiding")
    lines = _lines(R, labels)
    fam = df.groupby("estimator")["estimator_family"].first()
    aid = df.groupby("estimator")["aid_distribution"].first()
    in_lines = {lab for ln in lines for lab in ln["labels"].values()} | {ln["reference"] for ln in lines}
    unaided = [lab for lab in labels if lab not in in_lines and (pd.isna(aid.get(lab)) or aid.get(lab) in ("", "none"))]
    disease = [ln for ln in lines if ln["group"] == "disease"]
    remedies = [ln for ln in lines if ln["group"] == "remedy"]
    s = stats(df, ["estimator"]).sort_values(["estimator", "t_s"]).reset_index(drop=True)
    T = float(df["t_s"].max())
    runs = R.runs_per_point("aiding")
    errors = sorted({float(e) for ln in lines for e in ln["labels"]})
    ref0 = lines[0]["reference"] if lines else None
    over = float(o.get("overconfidence", 5))
    tab = baking_table(df, lines, unaided, ref0 if ref0 in labels else None, T, fam.to_dict())
    crlb_end = float(s[s["t_s"] == T]["crlb_initial_deg"].mean())
    R.notes.append(
        "What changed: the report now runs filters with a single linearisation (heading_hypotheses = 1) across initial-heading errors ±e, e = "
        + ", ".join(f"{fmt_e(e)}°" for e in errors)
        + f", with honest (σ = e) and overconfident (σ = e/{fmt(over)}) priors, the remedies on the same records (inflated process noise, the Gaussian-sum bank, an iterated EKF, an RTS pass over one linearisation) and a baking index; "
        "the aid is drawn from the distribution it declares (±e with a random sign, declared σ e; the earlier report declared σ = e for a U(−e, e) draw, whose σ is e/√3)."
    )

    # --- Fig 1: the baking index at a glance --------------------------------------------------------
    R.heading("The baking index at a glance", 2)
    fig, ax = figure(1, 2, w=5.6, h=4.6, sharey=True)
    plain = disease[0] if disease else None
    for k, (group, title) in enumerate((("disease", "the disease: one linearisation"), ("remedy", "the remedies (and the plain EKF, faint)"))):
        a = ax[0, k]
        show = [ln for ln in lines if ln["group"] == group]
        if group == "remedy" and plain is not None:
            show = [dict(plain, faint=True)] + show
        for ln in show:
            g = tab[tab["line"] == ln["prefix"]].sort_values("error_deg")
            if len(g):
                al = 0.35 if ln.get("faint") else 1.0
                a.plot(g["error_deg"], g["baking_index"], marker="o", ms=4, ls=ln["style"], color=ln["color"], alpha=al, label=None if ln.get("faint") else ln["legend"])
                if not ln.get("faint"):
                    band(a, g["error_deg"], g["baking_lo"], g["baking_hi"], ln["color"], 0.12)
        for i, name in enumerate(unaided):
            r = tab[(tab["group"] == "unaided") & (tab["line"] == name)]
            if len(r):
                a.axhline(r.iloc[0]["baking_index"], color=_smc(R, i), ls="-.", lw=1.2, label=f"{name} ({fam.get(name)}, no aid)" if k == 1 else None)
        a.axhline(1.0, color="k", lw=0.8)
        a.set_xlabel("initial heading error e (deg; the filter starts ±e off the truth)")
        a.set_yscale("log")
        a.set_xticks(errors)
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7, loc="upper left")
        a.set_title(title, fontsize=10)
    ax[0, 0].set_ylabel("baking index: RMS at the end / RMS from an honest ±1° start")
    fig.suptitle(f"{fmt(T / 60)} min, {runs} runs per point, 95% paired bootstrap bands", fontsize=10)
    fails = []
    for ln in disease:
        g = tab[tab["line"] == ln["prefix"]].sort_values("error_deg")
        if not len(g):
            continue
        own = g["linear_prior_index"] < BAKES  # errors where the prior alone would not show as baking
        e_bake = _first_of(g, (g["baking_lo"] > BAKES * g["linear_prior_index"]) & own)
        e_fail = _first_of(g, (g["converged_end_frac"] < CONVERGED) & own)
        prior = g[~own]
        worst = g.sort_values("baking_index").iloc[-1]
        fails.append((ln, e_bake, e_fail, worst, prior))
    txt = (
        f"Baking index: the RMS error of the initial heading after {fmt(T / 60)} min divided by the RMS of the same filter started close to the truth ({o.get('reference_note', 'the reference run')}), "
        f"on the same {runs} records (a paired bootstrap gives the band). 1 means the start left no trace; the unaided estimators (no aid) are drawn against the plain EKF's reference. "
        f"A line bakes measurably where the lower end of its interval exceeds {fmt(BAKES)}× what a linear filter would keep from the same prior (I_p/(I_p + I_d) of the offset: 1 for an honest prior, "
        f"more for an overconfident one); it fails where fewer than {pct(CONVERGED)} of runs end within 3σ and 1° of the truth. "
        + " ".join(_fail_text(ln, eb, ef, w, pr, errors) for ln, eb, ef, w, pr in fails)
    )
    R.figure(fig, "baking_index", "Fig. 1 — Baking index against the initial heading error, one line per estimator", txt)
    grid = tab[tab["group"] != "unaided"].copy()
    grid["cell"] = [f"{fmt(r['baking_index'])} [{fmt(r['baking_lo'])}, {fmt(r['baking_hi'])}]" for _, r in grid.iterrows()]
    order = [ln["prefix"] for ln in lines]
    piv = grid.pivot_table(index="line", columns="error_deg", values="cell", aggfunc="first").reindex([x for x in order if x in set(grid["line"])])
    piv.columns = [f"±{fmt_e(c)}°" for c in piv.columns]
    piv.insert(0, "estimator", [next(ln["legend"] for ln in lines if ln["prefix"] == x) for x in piv.index])
    sm = tab[tab["group"] == "unaided"]
    for _, r in sm.iterrows():
        piv.loc[r["line"]] = [r["legend"]] + [f"{fmt(r['baking_index'])} [{fmt(r['baking_lo'])}, {fmt(r['baking_hi'])}]"] * (piv.shape[1] - 1)
    R.table(piv.reset_index(drop=True), "baking_index_grid", f"Table 1 — baking index [95% paired bootstrap interval] per estimator and error at {fmt(T / 60)} min ({runs} runs per point; the unaided estimators take no aid, so one value)", "", inline=True)
    R.table(tab, "baking_index", "Table 2 — the same, with the RMS, its reference, the fraction converged, NEES and the index a linear filter would show from the prior alone", "", inline=False)

    # --- the disease ----------------------------------------------------------------------------------
    R.heading("The disease: one linearisation", 2)
    R.para(_physics_text(tab, disease, s, T, crlb_end, over, errors))
    panels = [e for e in o.get("time_panels_deg", [1, 30, 90, 180]) if e in errors] or errors[:4]
    fig, ax = figure(2, len(panels), w=3.6, h=3.3, sharey="row")
    nlo, nhi = nees_band(runs)
    for j, e in enumerate(panels):
        for row, col in ((0, "rms_initial_deg"), (1, "nees_initial_mean")):
            a = ax[row, j]
            if row == 1:
                a.axhspan(nlo, nhi, color="0.85")
                a.axhline(1.0, color="k", lw=0.8)
            for ln in disease:
                lab = ln["labels"].get(e)
                g = s[s["estimator"] == lab]
                if len(g):
                    a.plot(minutes(g["t_s"]), g[col], marker="o", ms=3, ls=ln["style"], color=ln["color"], label=ln["legend"])
                    if row == 0:
                        band(a, minutes(g["t_s"]), g["rms_initial_lo"], g["rms_initial_hi"], ln["color"], 0.1)
            for ref in sorted({ln["reference"] for ln in disease}):
                g = s[s["estimator"] == ref]
                if len(g):
                    a.plot(minutes(g["t_s"]), g[col], ":", color="0.35", lw=1.2, label="started at the truth" if ref == disease[0]["reference"] else None)
            for i, name in enumerate(unaided):
                g = s[s["estimator"] == name]
                a.plot(minutes(g["t_s"]), g[col], "s-", ms=2, lw=0.9, color=_smc(R, i), label=f"{name} (no aid)")
            if row == 0:
                b = s.groupby("t_s")["crlb_initial_deg"].mean()
                a.plot(minutes(b.index), b.values, "k:", lw=2, label="CRLB (no aid)")
                a.set_title(f"start ±{fmt_e(e)}°", fontsize=10)
            a.set_yscale("log")
            _time_axis(a, s["t_s"])
            a.grid(True, which="both", alpha=0.3)
            if row == 1:
                a.set_xlabel("time (min, log scale)")
    ax[0, 0].set_ylabel("RMS initial-heading error (deg)")
    ax[1, 0].set_ylabel("mean NEES (initial heading)")
    h, lab = _handles(ax)
    fig.legend(h, lab, fontsize=7, loc="outside lower center", ncol=4)
    txt = _time_text(s, disease, unaided, panels, T) + (" " + o["disease_why"] if o.get("disease_why") else "")
    R.figure(fig, "disease_vs_time", "Fig. 2 — Single-linearisation filters over time: RMS (top) and mean NEES (bottom), honest (solid) and overconfident (dashed) priors", txt)

    fig, ax = figure(1, 3, w=4.0, h=3.6)
    end = s[s["t_s"] == T].set_index("estimator")
    for k, (col, ylab) in enumerate((("rms_initial_deg", f"RMS initial heading at {fmt(T / 60)} min (deg)"), ("nees_initial_mean", "mean NEES at the end"), ("converged_initial_frac", "fraction converged at the end"))):
        a = ax[0, k]
        for ln in disease:
            es = sorted(ln["labels"])
            labs = [ln["labels"][e] for e in es]
            ok = [lab in end.index for lab in labs]
            x = [e for e, q in zip(es, ok) if q]
            if not x:
                continue
            y = [end.loc[lab, col] for lab, q in zip(labs, ok) if q]
            a.plot(x, y, marker="o", ms=3, ls=ln["style"], color=ln["color"], label=ln["legend"] if k == 0 else None)
        for i, name in enumerate(unaided):
            if name in end.index:
                a.axhline(end.loc[name, col], color=_smc(R, i), ls="-.", lw=1, label=f"{name} (no aid)" if k == 0 else None)
        if col == "rms_initial_deg":
            a.axhline(crlb_end, color="k", ls=":", lw=2, label="CRLB" if k == 0 else None)
            a.set_yscale("log")
        if col == "nees_initial_mean":
            a.axhspan(nlo, nhi, color="0.85")
            a.set_yscale("log")
        if col == "converged_initial_frac":
            a.set_ylim(-0.03, 1.03)
        a.set_xlabel("initial heading error e (deg)")
        a.set_ylabel(ylab)
        a.set_xticks(errors)
        a.tick_params(axis="x", labelsize=7)
        a.grid(True, which="both", alpha=0.3)
    fig.legend(fontsize=7, loc="outside lower center", ncol=4)
    R.figure(fig, "end_vs_error", "Fig. 3 — At the end of the record against the error: RMS, NEES and the fraction converged of the single-linearisation filters", _end_text(tab, disease, errors, T))
    rec = []
    for ln in lines:
        for e, lab in sorted(ln["labels"].items()):
            rec.append({"estimator": lab, "error_deg": e, "reference": ln["reference"], "within_2x_reference_from_s": recovery_time(s, lab, ln["reference"])})
    rec = pd.DataFrame(rec)
    R.table(rec, "recovery", f"Table 3 — how long each filter stays wrong: the first evaluation time from which its RMS stays within {fmt(RECOVER)}× its reference's (NaN: not by {fmt(T / 60)} min)", "", inline=False)

    # --- the remedies ---------------------------------------------------------------------------------
    R.heading("The remedies, on the same records", 2)
    big = [e for e in o.get("remedy_panels_deg", [90, 180]) if e in errors] or errors[-2:]
    plain = disease[0] if disease else None
    fig, ax = figure(1, len(big), w=5.2, h=3.8, sharey=True)
    for j, e in enumerate(big):
        a = ax[0, j]
        for ln in ([plain] if plain else []) + remedies:
            lab = ln["labels"].get(e)
            g = s[s["estimator"] == lab]
            if len(g):
                a.plot(minutes(g["t_s"]), g["rms_initial_deg"], marker="o", ms=3, ls=ln["style"], color=ln["color"], label=ln["legend"])
                band(a, minutes(g["t_s"]), g["rms_initial_lo"], g["rms_initial_hi"], ln["color"], 0.08)
        for i, name in enumerate(unaided):
            g = s[s["estimator"] == name]
            a.plot(minutes(g["t_s"]), g["rms_initial_deg"], "s-", ms=2, color=_smc(R, i), label=f"{name} (no aid)")
        b = s.groupby("t_s")["crlb_initial_deg"].mean()
        a.plot(minutes(b.index), b.values, "k:", lw=2, label="CRLB")
        a.set_title(f"start ±{fmt_e(e)}°, σ = {fmt_e(e)}°", fontsize=10)
        _time_axis(a, s["t_s"])
        a.set_yscale("log")
        a.set_xlabel("time (min, log scale)")
        a.grid(True, which="both", alpha=0.3)
    ax[0, 0].set_ylabel("RMS initial-heading error (deg)")
    h, lab = _handles(ax)
    fig.legend(h, lab, fontsize=7, loc="outside lower center", ncol=3)
    R.figure(fig, "remedies_vs_time", "Fig. 4 — The remedies over time at the errors where the plain filter bakes", _remedy_text(tab, plain, remedies, unaided, s, big, T, df, o.get("smoother_why", "")))

    # --- process noise: gain and cost -------------------------------------------------------------------
    qline = o.get("process_noise_line")
    q_at = o.get("process_noise_at_deg")
    scales = [float(q) for q in o.get("process_noise_scales", [])]
    small_e = min(errors) if errors else 1.0
    qrows = []
    for q in scales:
        pre = qline if q == 1 else f"{qline} q{fmt_e(q)}"
        lab, small, truth = f"{pre} e={fmt_e(q_at)}", f"{pre} e={fmt_e(small_e)}", f"{pre} ref"
        lab1, small1 = f"{qline} e={fmt_e(q_at)}", f"{qline} e={fmt_e(small_e)}"
        if not all(x in labels for x in (lab, small, lab1, small1)):
            continue
        A, S, A1, S1 = (_end_errors(df, x, T) for x in (lab, small, lab1, small1))
        j = A.index.intersection(S.index).intersection(A1.index).intersection(S1.index)
        c, clo, chi = paired_ratio(S.loc[j], S1.loc[j])
        g, glo, ghi = paired_ratio(A.loc[j], A1.loc[j])
        r, lo, hi = paired_ratio(A.loc[j], S.loc[j])
        qrows.append(
            {
                "process_noise_scale": q,
                f"rms_from_{fmt_e(small_e)}deg": end.loc[small, "rms_initial_deg"],
                "cost_vs_q1": c,
                "cost_lo": clo,
                "cost_hi": chi,
                f"rms_from_{fmt_e(q_at)}deg": end.loc[lab, "rms_initial_deg"],
                "rms_from_lo": end.loc[lab, "rms_initial_lo"],
                "rms_from_hi": end.loc[lab, "rms_initial_hi"],
                "gain_vs_q1": g,
                "gain_lo": glo,
                "gain_hi": ghi,
                "baking_index": r,
                "baking_lo": lo,
                "baking_hi": hi,
                "rms_at_truth_deg": end.loc[truth, "rms_initial_deg"] if truth in end.index else np.nan,
                f"nees_from_{fmt_e(small_e)}deg": end.loc[small, "nees_initial_mean"],
                f"nees_from_{fmt_e(q_at)}deg": end.loc[lab, "nees_initial_mean"],
                "nees_at_truth": end.loc[truth, "nees_initial_mean"] if truth in end.index else np.nan,
                "recovery_s": recovery_time(s, lab, small),
            }
        )
    if qrows:
        qt = pd.DataFrame(qrows)
        fig, ax = figure(1, 2, w=4.6, h=3.6)
        a = ax[0, 0]
        a.plot(qt["process_noise_scale"], qt[f"rms_from_{fmt_e(small_e)}deg"], "o-", color="0.3", label=f"started ±{fmt_e(small_e)}° off, σ = {fmt_e(small_e)}° (the cost)")
        a.plot(qt["process_noise_scale"], qt["rms_at_truth_deg"], "x:", color="0.6", label="started at the truth, σ = 1° (prior mean = truth)")
        a.plot(qt["process_noise_scale"], qt[f"rms_from_{fmt_e(q_at)}deg"], "o--", color=plain["color"] if plain else "C1", label=f"started ±{fmt_e(q_at)}° off (the gain)")
        band(a, qt["process_noise_scale"], qt["rms_from_lo"], qt["rms_from_hi"], plain["color"] if plain else "C1", 0.12)
        for i, name in enumerate(unaided):
            if name in end.index:
                a.axhline(end.loc[name, "rms_initial_deg"], color=_smc(R, i), ls="-.", lw=1, label=f"{name} (no aid)")
        a.axhline(crlb_end, color="k", ls=":", lw=2, label="CRLB")
        a.set_xscale("log")
        a.set_yscale("log")
        a.set_xlabel("process noise scale")
        a.set_ylabel(f"RMS initial heading at {fmt(T / 60)} min (deg)")
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
        a = ax[0, 1]
        a.axhspan(nlo, nhi, color="0.85", label=f"95% χ² band ({runs} runs)")
        a.plot(qt["process_noise_scale"], qt[f"nees_from_{fmt_e(small_e)}deg"], "o-", color="0.3", label=f"started ±{fmt_e(small_e)}° off")
        a.plot(qt["process_noise_scale"], qt["nees_at_truth"], "x:", color="0.6", label="started at the truth")
        a.plot(qt["process_noise_scale"], qt[f"nees_from_{fmt_e(q_at)}deg"], "o--", color=plain["color"] if plain else "C1", label=f"started ±{fmt_e(q_at)}° off")
        a.set_xscale("log")
        a.set_yscale("log")
        a.set_xlabel("process noise scale")
        a.set_ylabel("mean NEES at the end")
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
        R.figure(fig, "process_noise", f"Fig. 5 — Inflated process noise on the single-linearisation EKF: what it buys from ±{fmt_e(q_at)}° and what it costs from ±{fmt_e(small_e)}°", _noise_text(qt, q_at, small_e, T, crlb_end))
        R.table(qt, "process_noise", "Table 4 — process-noise sweep of the single-linearisation EKF at the end of the record", "", inline=True)

    R.table(s[[c for c in COLS if c in s.columns]], "aiding", "Table 5 — every configuration at every evaluation time", "", inline=False)
