"""The baking report's prose: what each figure shows, in numbers from the report's own tables.

Angles in degrees, times in seconds (minutes where the text says so).
"""

from __future__ import annotations

import numpy as np

from northbench.compare.report import fmt, pct

from .baking_index import CONVERGED, RECOVER, _end_errors, paired_ratio, recovery_time


def fmt_e(e) -> str:
    """An error as it is written in labels and text: 5, 2.5."""
    return f"{int(e)}" if float(e).is_integer() else f"{e:g}"


def _fail_text(ln, eb, ef, w, prior, errors) -> str:
    s = f"{ln['legend']}: "
    s += f"bakes measurably from ±{fmt(eb)}°" if np.isfinite(eb) else f"no measurable baking up to ±{fmt(max(errors))}°"
    s += f", fails from ±{fmt(ef)}°" if np.isfinite(ef) else f", at least {pct(CONVERGED)} of runs converge at every error where the prior alone does not explain the index"
    s += f"; worst ±{fmt(w['error_deg'])}°, index {_bi(w)}"
    if len(prior):
        s += "; at " + ", ".join(f"±{fmt(r['error_deg'])}° (index {_bi(r)}, a linear filter with the same prior {fmt(r['linear_prior_index'])})" for _, r in prior.iterrows()) + " the prior's own pull explains it"
    return s + "."


def _row(tab, line, e):
    g = tab[(tab["line"] == line) & np.isclose(tab["error_deg"], e)]
    return g.iloc[0] if len(g) else None


def _bi(r) -> str:
    return f"{fmt(r['baking_index'])} [{fmt(r['baking_lo'])}, {fmt(r['baking_hi'])}]" if r is not None else "n/a"


def _physics_text(tab, disease, s, T, crlb_end, over, errors):
    ref = disease[0]["reference"] if disease else None
    r_ref = s[(s["estimator"] == ref) & (s["t_s"] == T)]["rms_initial_deg"]
    r_ref = float(r_ref.iloc[0]) if len(r_ref) else np.nan
    t0 = float(s["t_s"].min())
    early = s[(s["estimator"] == ref) & (s["t_s"] == t0)]["rms_initial_deg"]
    early = float(early.iloc[0]) if len(early) else np.nan
    # the linear-Gaussian pull of an overconfident prior: a fraction I_p/(I_p + I_d) of the offset stays
    pulls = []
    for e in errors:
        sig = e / over
        ip, idd = 1.0 / sig**2, 1.0 / crlb_end**2
        pulls.append((e, e * ip / (ip + idd)))
    pull_txt = ", ".join(f"±{fmt(e)}° → {fmt(p)}°" for e, p in pulls[:3])
    return (
        "Why a single linearisation bakes. The heading is seen only through the Earth rate: the levelling measurement predicts how gravity turns in the body as the Earth carries the "
        "platform round, and that prediction is linearised about the current heading estimate. About a heading ψ̂ off the truth by δ, the linearised measurement model is the true one "
        "turned by δ: the filter reads a component of the Earth-rate signal as tilt and gyro bias instead of heading, by an amount that grows like 1 − cos δ and sin δ, and it stores the "
        "resulting information — the covariance and the cross-covariances with the biases — with those wrong Jacobians. At δ = 180° the heading gradient (sin δ) vanishes: the linearised model sees almost nothing to correct and only noise pushes the estimate off the saddle. Marginalising the past keeps only that Gaussian summary: later "
        "updates, linearised near the truth, cannot undo the bias it carries, they only outweigh it. The early estimate is poor for a reason the filter cannot escape: "
        f"started ±1° off with σ = 1°, the plain filter's RMS is {fmt(early)}° after {fmt(t0)} s (the Earth rate has said little yet), and {fmt(r_ref)}° after {fmt(T / 60)} min (CRLB {fmt(crlb_end)}°); "
        "started δ off with an honest σ = δ, its first updates swing the heading by tens of degrees and relinearise it wherever they land. An overconfident prior (σ = e/"
        f"{fmt(over)}) adds the second mechanism: the gain on heading is P·Hᵀ/(H·P·Hᵀ + R), too small while P believes the prior, so the filter keeps the wrong heading long enough for the "
        "bias and tilt states to absorb the innovation, and it is sure of itself (NEES far above 1) while wrong. Part of that is the prior itself, not the linearisation: a linear "
        f"filter with the same prior keeps a fraction I_p/(I_p + I_d) of the offset (I_p = 1/σ², I_d = 1/CRLB²), {pull_txt} at {fmt(T / 60)} min; beyond that, the excess is baking."
    )


def _time_text(s, disease, unaided, panels, T):
    parts = []
    for e in panels:
        seg = []
        for ln in disease:
            lab = ln["labels"].get(e)
            g = s[s["estimator"] == lab].set_index("t_s")
            if len(g):
                ref = s[s["estimator"] == ln["reference"]].set_index("t_s")
                rt = recovery_time(s, lab, ln["reference"])
                seg.append(f"{ln['legend']} {fmt(g['rms_initial_deg'].iloc[0])}° → {fmt(g['rms_initial_deg'].iloc[-1])}° (reference {fmt(ref['rms_initial_deg'].iloc[-1]) if len(ref) else 'n/a'}°; NEES {fmt(g['nees_initial_mean'].iloc[-1])}; " + (f"within {fmt(RECOVER)}× its reference from {fmt(rt)} s)" if np.isfinite(rt) else f"not within {fmt(RECOVER)}× its reference by {fmt(T / 60)} min)"))
        if seg:
            parts.append(f"±{fmt_e(e)}°: " + "; ".join(seg))
    sm = []
    for name in unaided:
        g = s[s["estimator"] == name]
        sm.append(f"{name} {fmt(g['rms_initial_deg'].iloc[0])}° → {fmt(g['rms_initial_deg'].iloc[-1])}° (NEES {fmt(g['nees_initial_mean'].iloc[-1])})")
    return "RMS and mean NEES of the initial heading from the first evaluation to the end. " + ". ".join(parts) + ". Unaided (no aid): " + "; ".join(sm) + "."


def _end_text(tab, disease, errors, T):
    parts = []
    for ln in disease:
        g = tab[tab["line"] == ln["prefix"]].sort_values("error_deg")
        if not len(g):
            continue
        parts.append(f"{ln['legend']}: RMS " + ", ".join(f"±{fmt(r['error_deg'])}° {fmt(r['rms_end_deg'])}°" for _, r in g.iterrows()) + f"; converged at the end from {pct(g['converged_end_frac'].max())} down to {pct(g['converged_end_frac'].min())}; worst single run {fmt(g['max_abs_err_end_deg'].max())}° off")
    return f"After {fmt(T / 60)} min. " + ". ".join(parts) + "."


def _remedy_text(tab, plain, remedies, unaided, s, big, T, df=None, smoother_why=""):
    out = []
    for e in big:
        seg = []
        rp = _row(tab, plain["prefix"], e) if plain else None
        if rp is not None:
            seg.append(f"the plain filter ends at {fmt(rp['rms_end_deg'])}° (index {_bi(rp)}, {pct(rp['converged_end_frac'])} converged)")
        for ln in remedies:
            r = _row(tab, ln["prefix"], e)
            if r is not None:
                seg.append(f"{ln['legend']} {fmt(r['rms_end_deg'])}° (index {_bi(r)}, {pct(r['converged_end_frac'])} converged, NEES {fmt(r['nees_end_mean'])})")
        for name in unaided:
            r = tab[(tab["group"] == "unaided") & (tab["line"] == name)]
            if len(r):
                seg.append(f"{name} {fmt(r.iloc[0]['rms_end_deg'])}° (index {_bi(r.iloc[0])})")
        out.append(f"From ±{fmt_e(e)}°: " + "; ".join(seg) + ".")
    if smoother_why:
        out.append(smoother_why)
    # each remedy against the plain filter on the same runs, at every error, and why (the spec's words)
    if plain is not None and df is not None:
        for ln in remedies:
            parts, diffs = [], []
            for e in sorted(set(ln["labels"]) & set(plain["labels"])):
                a = _end_errors(df, ln["labels"][e], T)
                b = _end_errors(df, plain["labels"][e], T)
                j = a.index.intersection(b.index)
                if len(j):
                    r, lo, hi = paired_ratio(a.loc[j], b.loc[j])
                    parts.append(f"±{fmt_e(e)}° {fmt(r)} [{fmt(lo)}, {fmt(hi)}]")
                    diffs.append(float(np.nanmax(np.abs(a.loc[j].to_numpy(float) - b.loc[j].to_numpy(float)))))
            if not parts:
                continue
            same = max(diffs) < 1e-3
            txt = f"{ln['legend']}: RMS over the plain filter's on the same runs " + ", ".join(parts)
            txt += f" — identical on every run (largest difference {fmt(max(diffs))}°)." if same else "."
            if ln.get("why"):
                txt += " " + ln["why"]
            out.append(txt)
    return " ".join(out)


def _noise_text(qt, q_at, small_e, T, crlb_end):
    a, b = qt.iloc[0], qt.iloc[-1]
    col = f"rms_from_{fmt_e(q_at)}deg"
    best = qt.loc[qt[col].idxmin()]
    helps = qt[qt["gain_hi"] < 1.0]
    hurts = qt[qt["gain_lo"] > 1.0]
    verdict = (
        "Inflating the noise buys a measurable gain from the bad start at " + ", ".join(f"×{fmt(r['process_noise_scale'])}" for _, r in helps.iterrows()) + ", "
        if len(helps)
        else f"No scale buys a measurable gain from ±{fmt_e(q_at)}° by {fmt(T / 60)} min (no interval of RMS(×q)/RMS(×1) lies below 1), "
    )
    verdict += ("and at " + ", ".join(f"×{fmt(r['process_noise_scale'])}" for _, r in hurts.iterrows()) + " it is measurably worse than doing nothing. ") if len(hurts) else "and none is measurably worse. "
    return (
        f"Cost: started ±{fmt_e(small_e)}° off with an honest σ (no baking), the steady-state RMS after {fmt(T / 60)} min goes from {fmt(a[f'rms_from_{fmt_e(small_e)}deg'])}° at ×{fmt(a['process_noise_scale'])} to {fmt(b[f'rms_from_{fmt_e(small_e)}deg'])}° at ×{fmt(b['process_noise_scale'])} "
        f"(×{fmt(b['cost_vs_q1'])} [{fmt(b['cost_lo'])}, {fmt(b['cost_hi'])}], paired; CRLB {fmt(crlb_end)}°)" + (
            ": more process noise tells the filter the attitude wanders, so it discounts the Earth-rate information it has gathered. "
            if b["cost_lo"] > 1.0
            else " — not a measurable cost at this scale and length. "
        )
        + "RMS(×q)/RMS(×1) from that start: " + ", ".join(f"×{fmt(r['process_noise_scale'])} {fmt(r['cost_vs_q1'])} [{fmt(r['cost_lo'])}, {fmt(r['cost_hi'])}]" for _, r in qt.iterrows() if r["process_noise_scale"] != 1) + ". "
        + (f"Started exactly at the truth the same sweep looks free or better ({fmt(a['rms_at_truth_deg'])}° → {fmt(b['rms_at_truth_deg'])}°, NEES {fmt(a['nees_at_truth'])} → {fmt(b['nees_at_truth'])}): the inflated noise decouples the cloned initial heading from the data, and a clone left at its prior keeps a prior whose mean is the truth — which is why the reference of the baking index is an honest ±{fmt_e(small_e)}° start, not the truth. " if np.isfinite(b["rms_at_truth_deg"]) else "")
        + f"Gain: started ±{fmt_e(q_at)}° off, the RMS is {fmt(a[col])}° at ×1 and lowest, {fmt(best[col])}°, at ×{fmt(best['process_noise_scale'])}; RMS(×q)/RMS(×1) on the same records: "
        + ", ".join(f"×{fmt(r['process_noise_scale'])} {fmt(r['gain_vs_q1'])} [{fmt(r['gain_lo'])}, {fmt(r['gain_hi'])}]" for _, r in qt.iterrows() if r["process_noise_scale"] != 1)
        + ". "
        + verdict
        + "The inflated filter forgets the bad early linearisation and the good information alike — the paper's \"crude\" remedy: what it might buy against baking it pays in steady-state accuracy."
    )
