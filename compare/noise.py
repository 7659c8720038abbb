"""Allan-deviation noise identification of a static IMU log → a noise model with intervals.

Per gyro and accelerometer axis (FRD body frame, SI inside: rad/s, m/s²):

1. The per-axis mean is removed first. On a static unit it is the constant Earth-rate projection (gyro)
   or gravity projection (accelerometer) plus the constant bias; the Allan variance does not see a
   constant, so this only keeps the numbers well scaled. A slow tilt drift changes those projections:
   it is measured from the accelerometers and reported (it adds to the horizontal accelerometers' slow
   terms, and is named in the notes).
2. Overlapping Allan variance at octave-spaced τ = m/rate (``allantools.oadev``), and for each τ its
   equivalent degrees of freedom ν (``allantools.edf_greenhall``, overlapping estimator, with the
   power-law noise type read from the local slope of the fitted model).
3. A maximum-likelihood fit of the Allan-variance model, treating each estimate as
   σ̂²(τ) ~ σ²(τ)·χ²_ν/ν (independent across τ):

       σ²(τ) = N²/τ + (2 ln2/π)·B² + K²·τ/3   [+ 3Q²/τ² + R²τ²/2 when the data demand them]

   N: white noise (ARW / VRW, slope −½ in σ), B: bias instability (flat), K: rate / acceleration random
   walk (slope +½), Q: quantisation (slope −1), R: a rate ramp (slope +1, temperature or tilt drift).
   The alternative with a first-order Gauss–Markov bias (σ_GM, correlation time T) in place of the
   flicker floor is fitted over a grid of T; it is kept when it explains the curve better (deviance
   lower by more than 2). Nonnegative coefficients by NNLS inside iteratively reweighted least squares
   (Fisher scoring of the Gamma likelihood, weights ν/(2σ²(τ)²)). The quantisation and ramp terms
   enter only when they lower the deviance by more than 9 (a 3σ effect).
4. Intervals (95 %): each coefficient c (a variance) has the Fisher-information variance var(c); with
   the Satterthwaite degrees of freedom ν_c = 2c²/var(c), c·ν_c/χ²_{ν_c} gives the interval, and its
   square root the interval of the deviation (N, B, K). The correlation time's interval is the
   profile-likelihood region (deviance within 3.84 of its minimum); the other terms' intervals are the
   union over that region. A curve the model does not fit (deviance above its 95 % χ² point) widens
   every interval by √(deviance/dof), and the notes say so.
5. Identifiability: a term is reported only when it is detected at 2σ (ν_c ≥ 8); otherwise it is
   ``None`` with a note "not identifiable from this log" and its 95 % upper bound. A correlation time is
   reported only when its profile region is closed on both sides and the log spans at least five times
   its upper end.

Units at the edges (``summary``): gyro N °/√h, B °/h, K °/h/√h; accelerometer N m/s/√h, B µg, K m/s²/√h;
correlation times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from northbench.scenarios import noisefile as nf
from northbench.scenarios import units as u
from northbench.scenarios.record import ImuRecord

from .allan import FIRST_TAU_SAMPLES, LEVEL, MIN_OCTAVES, AllanCurve, AxisFit, Term, allan_curve, fit_axis  # noqa: F401 (re-exported)

STATIC_WINDOW_S = 1.0  # window for the static check, s
STATIC_GYRO_RAD_S = np.radians(0.2)  # a window mean further than this (and 8σ) from the median: moved
STATIC_ACCEL_M_S2 = 0.05  # m/s²: the same for the accelerometers (≈ 0.3° of tilt)
STEADY_RATE_RAD_S = np.radians(3.0)  # a median rate above this: turning steadily, not static
TILT_DRIFT_SIGMAS = 5.0  # a tilt change beyond this many σ of its noise is reported as drift



class NoiseInputError(ValueError):
    """The log cannot be analysed (moving, too short); the one-line message names the file and why."""


# ---------------------------------------------------------------------------------------------------
# the whole log


@dataclass
class NoiseAnalysis:
    """Noise fits of every present axis of a static log, and what was noticed on the way."""

    source: str
    duration_s: float
    rate_hz: float
    gyro: list[AxisFit | None]
    accel: list[AxisFit | None]
    tilt_drift_deg: float | None = None
    notes: list[str] = field(default_factory=list)


def _windows(x: np.ndarray, w: int) -> np.ndarray:
    k = x.shape[0] // w
    return x[: k * w].reshape(k, w, -1).mean(axis=1)


def check_static(record: ImuRecord, source: str = "log") -> None:
    """NoiseInputError when the log is not static: says what moved and when (s from the log start)."""
    rate = record.rate_hz
    w = max(int(round(STATIC_WINDOW_S * rate)), 10)
    if record.n < 3 * w:
        return  # too short for a check; the fit refuses it anyway
    t0 = record.time[0]
    tw = _windows(record.time[:, None], w)[:, 0] - t0
    from northbench.scenarios.sensors import white_noise_from_samples

    for name, x, axes, thr, unit, conv in (
        ("gyro", record.gyro, record.gyro_axes, STATIC_GYRO_RAD_S, "deg/s", np.degrees),
        ("accelerometer", record.accel, record.accel_axes, STATIC_ACCEL_M_S2, "m/s^2", lambda v: v),
    ):
        idx = [i for i in range(3) if axes[i]]
        if not idx:
            continue
        xw = _windows(x[:, idx], w)
        med = np.median(xw, axis=0)
        if name == "gyro":
            rate_med = float(np.linalg.norm(med))
            if rate_med > STEADY_RATE_RAD_S:
                raise NoiseInputError(
                    f"{source}: not static: the gyros read a steady {np.degrees(rate_med):.3g} deg/s (a turning platform); "
                    f"expected a static log (|rate| within a few deg/s of zero)"
                )
        sw = white_noise_from_samples(x[:, idx], record.dt) / math.sqrt(w * record.dt)
        lim = np.maximum(8.0 * sw, thr)
        dev = np.abs(xw - med)
        bad = dev > lim
        if bad.any():
            rows, cols = np.nonzero(bad)
            k0 = int(rows.min())
            k1 = int(rows.max())
            j = int(cols[np.argmax(dev[rows, cols] / lim[cols])])
            ax = "xyz"[idx[j]]
            peak = float(conv(dev[:, j].max()))
            raise NoiseInputError(
                f"{source}: not static: {name} {ax} moved by up to {peak:.3g} {unit} from its median between "
                f"t = {tw[k0] - STATIC_WINDOW_S / 2:.4g} s and {tw[k1] + STATIC_WINDOW_S / 2:.4g} s after the start; "
                f"expected a static log (window means within {float(conv(lim[j])):.3g} {unit})"
            )


def tilt_drift(record: ImuRecord) -> tuple[float, float] | None:
    """(change of the gravity direction between the first and last tenth of the log, deg; its 1σ noise, deg)."""
    if sum(record.accel_axes) < 3:
        return None
    k = max(record.n // 10, 2)
    a0, a1 = record.accel[:k].mean(axis=0), record.accel[-k:].mean(axis=0)
    c = np.clip(np.dot(a0, a1) / (np.linalg.norm(a0) * np.linalg.norm(a1)), -1.0, 1.0)
    ang = float(np.degrees(np.arccos(c)))
    from northbench.scenarios.sensors import white_noise_from_samples

    vrw = white_noise_from_samples(record.accel, record.dt)
    g = float(np.linalg.norm(a0))
    sig = float(np.degrees(np.sqrt(2.0 * np.mean(vrw[:2] ** 2) / (k * record.dt)) / g))
    return ang, sig


def analyse(record: ImuRecord, source: str = "log", sensors=("gyro", "accel")) -> NoiseAnalysis:
    """Check that the log is static, then fit every present axis of ``sensors`` (see the module docstring)."""
    rate = record.rate_hz
    dur = record.duration
    octaves = int(np.floor(np.log2(max(record.n / 2.0, 1.0)))) - (FIRST_TAU_SAMPLES.bit_length() - 1)
    if octaves < MIN_OCTAVES:
        raise NoiseInputError(
            f"{source}: too short for any noise fit: {record.n} samples ({dur:.3g} s at {rate:.4g} Hz) give {max(octaves, 0)} "
            f"usable octaves of averaging time; expected at least {MIN_OCTAVES} (>= {2 ** (MIN_OCTAVES + 2)} samples, "
            "and for bias instability and random walk a log of an hour or more)"
        )
    check_static(record, source)
    notes: list[str] = []
    td = tilt_drift(record)
    tilt = None
    if td is not None:
        tilt, sig = td
        if tilt > TILT_DRIFT_SIGMAS * sig and tilt > 1e-3:
            notes.append(
                f"the tilt drifted by {tilt:.3g} deg over the log ({tilt / dur * 3600:.3g} deg/h): the horizontal "
                "accelerometers see it as a slow change of the gravity projection, which inflates their bias "
                "instability / random walk (and the gyros' Earth-rate projection changes by a negligible amount)"
            )
    out = {}
    for name, x, axes in (("gyro", record.gyro, record.gyro_axes), ("accel", record.accel, record.accel_axes)):
        fits = []
        for i, ax in enumerate("xyz"):
            if not axes[i] or name not in sensors:
                fits.append(None)
                continue
            curve = allan_curve(x[:, i], rate)
            fits.append(fit_axis(curve, dur, name, ax))
        out[name] = fits
    return NoiseAnalysis(source, dur, rate, out["gyro"], out["accel"], tilt, notes)


# ---------------------------------------------------------------------------------------------------
# edge units and outputs

_RT_H = math.sqrt(u.HOUR)
# (white, instability, random walk): SI → edge unit factors, and unit names
EDGE = {
    "gyro": ((1 / u.DEG * _RT_H, "deg/rt-h"), (1 / u.DEG * u.HOUR, "deg/h"), (1 / u.DEG * u.HOUR * _RT_H, "deg/h/rt-h")),
    "accel": ((_RT_H, "m/s/rt-h"), (1 / nf.UG, "ug"), (_RT_H, "m/s^2/rt-h")),
}


def _edge(t: Term, f: float):
    v = None if t.value is None else t.value * f
    iv = None if t.interval is None else [t.interval[0] * f, t.interval[1] * f]
    up = None if t.upper is None else t.upper * f
    return v, iv, up


def summary(an: NoiseAnalysis, noise_file: str | None = None) -> dict:
    """JSON-ready summary in edge units (see ``EDGE``); None where a term is not identifiable."""
    doc = {"log": an.source, "duration_s": an.duration_s, "rate_hz": an.rate_hz, "interval_level": LEVEL}
    for name in ("gyro", "accel"):
        fits = getattr(an, name)
        (fw, uw), (fb, ub), (fk, uk) = EDGE[name]
        d = {"units": {"arw": uw, "bias_instability": ub, "rate_random_walk": uk, "correlation_time": "s"},
             "axes": [f.axis if f else None for f in fits]}
        for key, attr, f in (("arw", "white", fw), ("bias_instability", "instability", fb), ("rate_random_walk", "random_walk", fk),
                             ("correlation_time_s", "correlation_time", 1.0)):
            vals, ivs, ups = [], [], []
            for fit in fits:
                if fit is None:
                    vals.append(None)
                    ivs.append(None)
                    ups.append(None)
                    continue
                v, iv, up = _edge(getattr(fit, attr), f)
                vals.append(v)
                ivs.append(iv)
                ups.append(up)
            base = key[:-2] if key.endswith("_s") else key
            d[key] = vals
            d[f"{base}_interval{'_s' if key.endswith('_s') else ''}"] = ivs
            d[f"{base}_upper{'_s' if key.endswith('_s') else ''}"] = ups
        d["model"] = [f.model if f else None for f in fits]
        per = []
        for fit in fits:
            if fit is None:
                continue
            for n in fit.notes:
                per.append(f"{fit.axis}: {n}")
        absent = [ax for ax, f in zip("xyz", fits) if f is None]
        if absent:
            per.append(f"axes {''.join(absent)} absent from the log")
        d["notes"] = "; ".join(per) if per else "every term identified"
        doc[name] = d
    doc["tilt_drift_deg"] = an.tilt_drift_deg
    doc["notes"] = "; ".join(an.notes)
    doc["noise_file"] = noise_file
    return doc


def to_noise_model(an: NoiseAnalysis, name: str = "measured") -> nf.NoiseModel:
    """The noise file of an analysis: identified figures; a term not identified is written as 0 with a comment
    (white noise not identified: its 95 % upper bound); the turn-on bias is the default prior (a static log
    cannot measure it)."""
    tri = {}
    notes = {}
    for name_t in ("gyro", "accel"):
        fits = getattr(an, name_t)
        keys = list(nf.KEYS[name_t])
        (fw, _), (fb, _), (fk, _) = EDGE[name_t]
        kw, kb, kc, kk, kt, ks = keys
        vals = {k: [0.0, 0.0, 0.0] for k in keys}
        comments = {k: [] for k in keys}

        def put(key, term, factor, ax, i):
            """An identified term with its interval; otherwise 0, and the comment says why."""
            if term.value is not None:
                vals[key][i] = term.value * factor
                lo, hi = term.interval
                comments[key].append(f"{ax}: 95% interval {lo * factor:.3g}..{hi * factor:.3g}")
            else:
                comments[key].append(f"{ax}: not identifiable from this log (95% upper bound {(term.upper or 0) * factor:.3g}); 0 written")

        for i, fit in enumerate(fits):
            ax = "xyz"[i]
            if fit is None:
                vals[kw][i] = 1e-9
                continue
            w = fit.white
            if w.value is not None:
                vals[kw][i] = w.value * fw
            else:
                vals[kw][i] = (w.upper or 1e-9) * fw
                comments[kw].append(f"{ax}: not identifiable, its 95% upper bound")
            put(kb, fit.instability, fb, ax, i)
            ct = fit.correlation_time
            if ct.value is not None:
                vals[kc][i] = ct.value
                comments[kc].append(f"{ax}: 95% interval {ct.interval[0]:.3g}..{ct.interval[1]:.3g} s")
            else:
                # the bias instability still needs a correlation time: the τ of the Allan minimum (a common choice)
                tau_min = float(fit.curve.tau[np.argmin(fit.curve.avar)]) if fit.curve is not None else 3600.0
                vals[kc][i] = tau_min
                comments[kc].append(f"{ax}: not identifiable; the tau of the Allan minimum")
            put(kk, fit.random_walk, fk, ax, i)
        d = nf._DEFAULTS[name_t]
        vals[kt] = [d[kt]] * 3
        comments[kt].append("not measurable from one static log: the default prior; put the datasheet's turn-on bias here")
        vals[ks] = [0.0] * 3
        tri[name_t] = {k: tuple(v) for k, v in vals.items()}
        for k, cs in comments.items():
            if cs:
                notes[f"{name_t}.{k}"] = "; ".join(cs)
    axes = lambda fits: "".join(ax for ax, f in zip("xyz", fits) if f is not None)  # noqa: E731
    src = f"northbench noise {an.source} (Allan deviation over {an.duration_s:.6g} s at {an.rate_hz:.6g} Hz)"
    return nf.NoiseModel(tri["gyro"], tri["accel"], axes(an.gyro) or "xyz", axes(an.accel) or "xyz", name=name, source=src, notes=notes)


def _fmt(v, iv, up):
    if v is None:
        return f"not identifiable (< {up:.3g})" if up else "not identifiable"
    return f"{v:.4g} [{iv[0]:.3g}, {iv[1]:.3g}]"


def markdown(an: NoiseAnalysis, figure: str | None = None) -> str:
    """A Markdown summary: one table per sensor, 95 % intervals in brackets, then the notes."""
    doc = summary(an)
    lines = [f"# Noise of {an.source}", "", f"{an.duration_s:.6g} s at {an.rate_hz:.6g} Hz; overlapping Allan deviation, "
             f"fitted terms with {LEVEL:.0%} intervals.", ""]
    if figure:
        lines += [f"![Allan deviation]({figure})", ""]
    for name, title in (("gyro", "Gyros"), ("accel", "Accelerometers")):
        d = doc[name]
        un = d["units"]
        lines += [f"## {title}", "", f"| axis | white noise ({un['arw']}) | bias instability ({un['bias_instability']}) | "
                  f"random walk ({un['rate_random_walk']}) | correlation time (s) | model |", "|---|---|---|---|---|---|"]
        for i, ax in enumerate(d["axes"]):
            if ax is None:
                continue
            cells = [_fmt(d[k][i], d[k2][i], d[k3][i]) for k, k2, k3 in (
                ("arw", "arw_interval", "arw_upper"), ("bias_instability", "bias_instability_interval", "bias_instability_upper"),
                ("rate_random_walk", "rate_random_walk_interval", "rate_random_walk_upper"),
                ("correlation_time_s", "correlation_time_interval_s", "correlation_time_upper_s"))]
            lines.append(f"| {ax} | " + " | ".join(cells) + f" | {d['model'][i]} |")
        lines += ["", f"Notes: {d['notes']}.", ""]
    if doc["notes"]:
        lines += [f"Log: {doc['notes']}.", ""]
    return "\n".join(lines)


def text(an: NoiseAnalysis) -> str:
    """Plain-text table for the terminal."""
    return markdown(an).replace("| ", "").replace(" |", "  ").replace("|---|---|---|---|---|---|", "")


def plot(an: NoiseAnalysis, path) -> None:
    """Log-log Allan deviation per axis with χ² intervals, fitted terms and their slopes (PNG, atomic)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from northbench.scenarios.atomic import atomic_write_bytes

    fig, axs = plt.subplots(1, 2, figsize=(12, 4.8))
    colors = {"x": "C0", "y": "C1", "z": "C2"}
    slope_txt = {"Q": "-1", "N": "-1/2", "B": "0", "K": "+1/2", "R": "+1"}
    for ax_plot, name in zip(axs, ("gyro", "accel")):
        (fw, uw), (fb, ub), (fk, uk) = EDGE[name]
        # plot in deg/h (gyro) or µg (accel) against τ in s
        sc = u.HOUR / u.DEG if name == "gyro" else 1.0 / nf.UG
        unit = "deg/h" if name == "gyro" else "ug"
        for fit in getattr(an, name):
            if fit is None or fit.curve is None:
                continue
            c = fit.curve
            lo, hi = c.interval()
            col = colors[fit.axis]
            ad = np.sqrt(c.avar)
            ax_plot.errorbar(c.tau, ad * sc, yerr=[(ad - lo) * sc, (hi - ad) * sc], fmt="o", ms=3, color=col, capsize=2,
                             label=f"{fit.axis}: data, {LEVEL:.0%} interval")
            tt = np.geomspace(c.tau[0], c.tau[-1], 200)
            terms = fit.model_adev(tt)
            if terms:
                tot = np.sqrt(sum(v**2 for v in terms.values()))
                ax_plot.plot(tt, tot * sc, "-", color=col, lw=1.2)
                for k, v in terms.items():
                    ax_plot.plot(tt, v * sc, ":", color=col, lw=0.9)
                    j = len(tt) // 2 if k in ("B",) else (len(tt) // 8 if k in ("N", "Q") else 7 * len(tt) // 8)
                    lab = "GM" if (k == "B" and "GM" in fit.model) else k
                    ax_plot.annotate(f"{lab} ({slope_txt[k]})", (tt[j], v[j] * sc), fontsize=7, color=col)
        ax_plot.set_xscale("log")
        ax_plot.set_yscale("log")
        ax_plot.set_xlabel("averaging time tau (s)")
        ax_plot.set_ylabel(f"Allan deviation ({unit})")
        ax_plot.set_title(f"{'Gyros' if name == 'gyro' else 'Accelerometers'}: N slope -1/2, B flat, K slope +1/2")
        ax_plot.grid(True, which="both", alpha=0.3)
        ax_plot.legend(fontsize=7)
    fig.suptitle(f"{an.source}: {an.duration_s:.6g} s at {an.rate_hz:.6g} Hz")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
