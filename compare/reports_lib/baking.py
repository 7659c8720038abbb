"""``baking``: single-linearisation filters started off the true heading (the disease), the remedies on the same
records, the smoothers, and a baking index per estimator and error.

The renderer knows no estimator by name. It reads from the spec's options a list of ``lines`` (label
prefix, legend, group "disease"/"remedy", the label of the line's reference run, optional
``overconfident``, ``color``, ``style``); the campaign labels are "<prefix> e=<error>". Smoothers are
the rows whose ``estimator_family`` is "smoother" (no aid: the same at every error).

Baking index of a line at error e: RMS of the initial-heading error at the end of the record over the
RMS of the line's reference run (the same filter started at the truth), with a 95% paired bootstrap
interval: runs are resampled by seed, so both RMS come from the same records.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from northbench.compare.report import fmt, pct

from .common import CYCLE, band, figure, minutes, nees_band, stats

COLS = ["estimator", "t_s", "runs", "rms_initial_deg", "rms_initial_lo", "rms_initial_hi", "crlb_initial_deg", "bound_initial_deg", "efficiency_initial_unaided", "nees_initial_mean", "nees_initial_lo", "nees_initial_hi", "converged_initial_frac", "median_initial_deg", "p95_initial_deg", "wall_time_s"]
N_BOOT = 2000
BOOT_SEED = 20240607
BAKES = 1.25  # a line "bakes measurably" at an error once its index's interval lies above this
RECOVER = 2.0  # "still wrong" while the RMS is above this multiple of the reference's at the same time
CONVERGED = 0.9  # a line "fails" at an error once fewer than this fraction of runs converged by the end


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


def fmt_e(e) -> str:
    return f"{int(e)}" if float(e).is_integer() else f"{e:g}"


def paired_ratio(a, b, n_boot=N_BOOT, seed=BOOT_SEED):
    """RMS(a)/RMS(b) over paired runs (NaN pairs dropped) and its 95% percentile-bootstrap interval."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    if a.size == 0 or not np.any(b):
        return np.nan, np.nan, np.nan
    r = float(np.sqrt(np.mean(a**2) / np.mean(b**2)))
    if a.size < 2:
        return r, np.nan, np.nan
    idx = np.random.default_rng(seed).integers(0, a.size, size=(n_boot, a.size))
    with np.errstate(divide="ignore", invalid="ignore"):
        rs = np.sqrt(np.mean(a[idx] ** 2, axis=1) / np.mean(b[idx] ** 2, axis=1))
    lo, hi = np.percentile(rs[np.isfinite(rs)], [2.5, 97.5])
    return r, float(lo), float(hi)


def _end_errors(df, label, T):
    g = df[(df["estimator"] == label) & (df["t_s"] == T)]
    return g.set_index("seed_index")["initial_heading_err_deg"]


def linear_prior_index(e_deg, sigma_deg, crlb_deg, ref_rms_deg):
    """Baking index a linear filter would show from the prior alone: started e off with a declared σ, it keeps
    the offset fraction I_p/(I_p + I_d) (I_p = 1/σ², I_d = 1/CRLB²) on top of its reference error."""
    ip, idd = 1.0 / sigma_deg**2, 1.0 / crlb_deg**2
    pull = e_deg * ip / (ip + idd)
    return float(np.sqrt(pull**2 + ref_rms_deg**2) / ref_rms_deg), float(pull)


def baking_table(df, lines, smoothers, smoother_ref, T):
    """One row per (line, error) and per smoother: the end RMS, the reference's, the baking index and its interval,
    and the index the prior alone would give a linear filter (``linear_prior_index``)."""
    rows = []
    refs = {}
    for ln in lines:
        ref = ln["reference"]
        if ref not in refs and ref is not None:
            refs[ref] = _end_errors(df, ref, T)
        for e, lab in ln["labels"].items():
            a = _end_errors(df, lab, T)
            b = refs.get(ref)
            if b is None or not len(a):
                continue
            j = a.index.intersection(b.index)
            r, lo, hi = paired_ratio(a.loc[j], b.loc[j])
            g = df[(df["estimator"] == lab) & (df["t_s"] == T)]
            rr = float(np.sqrt(np.mean(b.loc[j] ** 2)))
            sig = float(g["aid_sigma_deg"].iloc[0]) if "aid_sigma_deg" in g and len(g) else float(e)
            crlb = float(np.sqrt(np.mean(g["crlb_initial_heading_deg"] ** 2))) if len(g) else np.nan
            lin, pull = linear_prior_index(float(e), sig, crlb, rr)
            rows.append({"line": ln["prefix"], "legend": ln["legend"], "group": ln["group"], "error_deg": float(e), "estimator": lab, "reference": ref, "runs": int(len(j)), "declared_sigma_deg": sig, "rms_end_deg": float(np.sqrt(np.mean(a.loc[j] ** 2))), "rms_reference_deg": rr, "baking_index": r, "baking_lo": lo, "baking_hi": hi, "linear_prior_index": lin, "linear_prior_pull_deg": pull, "converged_end_frac": float(np.mean(g["converged_initial"].astype(bool))), "max_abs_err_end_deg": float(np.nanmax(np.abs(a.to_numpy(float)))), "nees_end_mean": float(np.nanmean(g["nees_initial"]))})
    if smoother_ref is not None:
        b = _end_errors(df, smoother_ref, T)
        for name in smoothers:
            a = _end_errors(df, name, T)
            j = a.index.intersection(b.index)
            if not len(j):
                continue
            r, lo, hi = paired_ratio(a.loc[j], b.loc[j])
            g = df[(df["estimator"] == name) & (df["t_s"] == T)]
            rows.append({"line": name, "legend": f"{name} (smoother, no aid)", "group": "smoother", "error_deg": np.nan, "estimator": name, "reference": smoother_ref, "runs": int(len(j)), "declared_sigma_deg": np.nan, "linear_prior_index": 1.0, "linear_prior_pull_deg": 0.0, "rms_end_deg": float(np.sqrt(np.mean(a.loc[j] ** 2))), "rms_reference_deg": float(np.sqrt(np.mean(b.loc[j] ** 2))), "baking_index": r, "baking_lo": lo, "baking_hi": hi, "converged_end_frac": float(np.mean(g["converged_initial"].astype(bool))), "max_abs_err_end_deg": float(np.nanmax(np.abs(a.to_numpy(float)))), "nees_end_mean": float(np.nanmean(g["nees_initial"]))})
    return pd.DataFrame(rows)


def recovery_time(s, lab, ref):
    """First evaluation time from which the RMS stays within RECOVER × the reference's RMS (NaN: never)."""
    a = s[s["estimator"] == lab].set_index("t_s")["rms_initial_deg"]
    b = s[s["estimator"] == ref].set_index("t_s")["rms_initial_deg"]
    t = a.index.intersection(b.index)
    ok = (a.loc[t] <= RECOVER * b.loc[t]).to_numpy()
    if not ok.size or not ok[-1]:
        return float("nan")
    i = ok.size - 1
    while i > 0 and ok[i - 1]:
        i -= 1
    return float(t[i])


def _first_of(g, mask):
    hit = g[mask.to_numpy(bool)]
    return float(hit["error_deg"].iloc[0]) if len(hit) else float("nan")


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


def render(R):
    o = R.options
    df = R.data("aiding")
    labels = R.labels("aiding")
    lines = _lines(R, labels)
    fam = df.groupby("estimator")["estimator_family"].first()
    smoothers = [lab for lab in labels if fam.get(lab) == "smoother"]
    disease = [ln for ln in lines if ln["group"] == "disease"]
    remedies = [ln for ln in lines if ln["group"] == "remedy"]
    s = stats(df, ["estimator"]).sort_values(["estimator", "t_s"]).reset_index(drop=True)
    T = float(df["t_s"].max())
    runs = R.runs_per_point("aiding")
    errors = sorted({float(e) for ln in lines for e in ln["labels"]})
    ref0 = lines[0]["reference"] if lines else None
    over = float(o.get("overconfidence", 5))
    tab = baking_table(df, lines, smoothers, ref0 if ref0 in labels else None, T)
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
        for i, name in enumerate(smoothers):
            r = tab[(tab["group"] == "smoother") & (tab["line"] == name)]
            if len(r):
                a.axhline(r.iloc[0]["baking_index"], color=_smc(R, i), ls="-.", lw=1.2, label=f"{name} (smoother, no aid)" if k == 1 else None)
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
        f"on the same {runs} records (a paired bootstrap gives the band). 1 means the start left no trace; the smoothers (no aid) are drawn against the plain EKF's reference. "
        f"A line bakes measurably where the lower end of its interval exceeds {fmt(BAKES)}× what a linear filter would keep from the same prior (I_p/(I_p + I_d) of the offset: 1 for an honest prior, "
        f"more for an overconfident one); it fails where fewer than {pct(CONVERGED)} of runs end within 3σ and 1° of the truth. "
        + " ".join(_fail_text(ln, eb, ef, w, pr, errors) for ln, eb, ef, w, pr in fails)
    )
    R.figure(fig, "baking_index", "Fig. 1 — Baking index against the initial heading error, one line per estimator", txt)
    grid = tab[tab["group"] != "smoother"].copy()
    grid["cell"] = [f"{fmt(r['baking_index'])} [{fmt(r['baking_lo'])}, {fmt(r['baking_hi'])}]" for _, r in grid.iterrows()]
    order = [ln["prefix"] for ln in lines]
    piv = grid.pivot_table(index="line", columns="error_deg", values="cell", aggfunc="first").reindex([x for x in order if x in set(grid["line"])])
    piv.columns = [f"±{fmt_e(c)}°" for c in piv.columns]
    piv.insert(0, "estimator", [next(ln["legend"] for ln in lines if ln["prefix"] == x) for x in piv.index])
    sm = tab[tab["group"] == "smoother"]
    for _, r in sm.iterrows():
        piv.loc[r["line"]] = [r["legend"]] + [f"{fmt(r['baking_index'])} [{fmt(r['baking_lo'])}, {fmt(r['baking_hi'])}]"] * (piv.shape[1] - 1)
    R.table(piv.reset_index(drop=True), "baking_index_grid", f"Table 1 — baking index [95% paired bootstrap interval] per estimator and error at {fmt(T / 60)} min ({runs} runs per point; the smoothers take no aid, so one value)", "", inline=True)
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
            for i, name in enumerate(smoothers):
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
    txt = _time_text(s, disease, smoothers, panels, T) + (" " + o["disease_why"] if o.get("disease_why") else "")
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
        for i, name in enumerate(smoothers):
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
        for i, name in enumerate(smoothers):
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
    R.figure(fig, "remedies_vs_time", "Fig. 4 — The remedies over time at the errors where the plain filter bakes", _remedy_text(tab, plain, remedies, smoothers, s, big, T, df, o.get("smoother_why", "")))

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
        for i, name in enumerate(smoothers):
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


# --- text ------------------------------------------------------------------------------------------------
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


def _time_text(s, disease, smoothers, panels, T):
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
    for name in smoothers:
        g = s[s["estimator"] == name]
        sm.append(f"{name} {fmt(g['rms_initial_deg'].iloc[0])}° → {fmt(g['rms_initial_deg'].iloc[-1])}° (NEES {fmt(g['nees_initial_mean'].iloc[-1])})")
    return "RMS and mean NEES of the initial heading from the first evaluation to the end. " + ". ".join(parts) + ". Smoothers (no aid): " + "; ".join(sm) + "."


def _end_text(tab, disease, errors, T):
    parts = []
    for ln in disease:
        g = tab[tab["line"] == ln["prefix"]].sort_values("error_deg")
        if not len(g):
            continue
        parts.append(f"{ln['legend']}: RMS " + ", ".join(f"±{fmt(r['error_deg'])}° {fmt(r['rms_end_deg'])}°" for _, r in g.iterrows()) + f"; converged at the end from {pct(g['converged_end_frac'].max())} down to {pct(g['converged_end_frac'].min())}; worst single run {fmt(g['max_abs_err_end_deg'].max())}° off")
    return f"After {fmt(T / 60)} min. " + ". ".join(parts) + "."


def _remedy_text(tab, plain, remedies, smoothers, s, big, T, df=None, smoother_why=""):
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
        for name in smoothers:
            r = tab[(tab["group"] == "smoother") & (tab["line"] == name)]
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
