"""Plan an alignment: heading 1σ against alignment time from the Bayesian Cramér–Rao bound, per motion.

For each motion a noise-free synthetic truth is generated (``scenarios.generate``; the bound needs only
the true trajectory and the sensor model, not the noisy samples) and ``scenarios.crlb.heading_bound``
gives the bound on the initial heading and on the heading at each time. Times in s, σ in degrees.

What the bound assumes (stated under the figure, see ``ASSUMPTIONS``) follows ``scenarios.crlb``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios.crlb import heading_bound
from northbench.scenarios.sensors import SensorModel

DEFAULT_MOTIONS = ("static", "carousel", "maytag", "maytag:4", "random-yaw", "random-yaw:2")
PLAN_RATE_HZ = 10.0  # sample rate of the synthetic truths (the bound integrates the trajectory per sample)
POINTS = 40  # evaluation times per curve

ASSUMPTIONS = (
    "The curves are the Bayesian Cramér–Rao bound: the smallest 1-sigma heading error any unbiased use of "
    "these data could reach, given the sensor model. It conditions on the true trajectory (the motion is "
    "known exactly as planned, the platform does not translate or vibrate), a fixed place and latitude, "
    "the gyro triad's white noise and its bias model (a constant turn-on bias with its prior, plus, where "
    "the model has them, a first-order Gauss-Markov bias instability and a rate random walk), and the accelerometers' white noise and bias prior for levelling. Heading is "
    "learned only from the Earth rate. Scale-factor errors, misalignment, temperature and vibration are not "
    "in it, and an estimator reaches it only once its errors are small (no gross errors), so plan with margin. "
    "Random yaw uses one realisation of the random motion (seed 0)."
)


@dataclass
class MotionPlan:
    """Bound curves of one motion: times (s), σ of the initial and of the current heading (deg)."""

    name: str
    time_s: np.ndarray
    initial_sigma_deg: np.ndarray
    sigma_deg: np.ndarray
    time_to_target_s: float | None


def parse_motion(text: str, duration_s: float) -> dict:
    """'carousel[:deg/s]', 'maytag[:positions]', 'random-yaw[:bandwidth]', 'static' → ScenarioSpec keys."""
    name, _, arg = text.strip().lower().partition(":")
    try:
        if name == "static":
            if arg:
                raise ValueError
            return {"motion": "static"}
        if name == "carousel":
            return {"motion": "carousel", "yaw_rate_deg_s": float(arg) if arg else 6.0}
        if name == "maytag":
            pos = int(arg) if arg else 2
            if pos not in (2, 4):
                raise ValueError
            dwell = min(60.0, duration_s / (2 * pos))
            return {"motion": "maytag", "maytag_positions": pos, "maytag_dwell_s": dwell}
        if name == "random-yaw":
            return {"motion": "random-yaw", "bandwidth": float(arg) if arg else 5.0}
    except ValueError:
        pass
    raise ValueError(
        f"motion {text!r}: expected static, carousel[:DEG_S], maytag[:2|4] or random-yaw[:BANDWIDTH 0..10]"
    )


def _crossing(t, s, target):
    """First time the decreasing curve s(t) reaches target (log-linear interpolation), or None."""
    ok = np.isfinite(s) & (s <= target)
    if not ok.any():
        return None
    k = int(np.argmax(ok))
    if k == 0 or not np.isfinite(s[k - 1]):
        return float(t[k])
    a, b = math.log(s[k - 1]), math.log(s[k])
    f = (a - math.log(target)) / (a - b) if a != b else 1.0
    return float(t[k - 1] + f * (t[k] - t[k - 1]))


def plan(
    sensor: SensorModel,
    latitude_deg: float,
    motions=DEFAULT_MOTIONS,
    *,
    duration_s: float = 600.0,
    target_deg: float = 0.1,
    heading_deg: float = 0.0,
    bound_bin_s: float | None = None,
    points: int = POINTS,
) -> list[MotionPlan]:
    """Bound curves for each motion with ``sensor`` at ``latitude_deg`` over ``duration_s`` (s).

    bound_bin_s: the bound's preintegration bin (s); default duration/600, at least 1 s (a coarser bin
    loosens the bound of the rotating motions at short times).
    The sensor's axis presence decides the bound's model (spatial with a gyro triad, planar with x and z).
    """
    if bound_bin_s is None:
        bound_bin_s = max(1.0, duration_s / 600.0)
    t_eval = np.geomspace(max(2.0 * bound_bin_s, duration_s / 100.0), duration_s, points)
    model = "spatial" if all(sensor.gyro.present) else "planar"
    out = []
    for m in motions:
        keys = parse_motion(m, duration_s)
        spec = ScenarioSpec.from_mapping(
            {**keys, "latitude_deg": float(latitude_deg), "heading_deg": float(heading_deg), "duration_s": float(duration_s),
             "rate_hz": PLAN_RATE_HZ, "grade": "navigation"},
            where=f"plan: motion {m!r}",
        )
        _, truth = generate(spec, 0)
        sens = dataclasses.replace(sensor)
        b = heading_bound(truth, sens, t_eval, model=model, bin_s=bound_bin_s)
        s0, s1 = np.degrees(b.initial), np.degrees(b.current)
        out.append(MotionPlan(m, t_eval.copy(), s0, s1, _crossing(t_eval, s1, target_deg)))
    return out


def to_json(plans: list[MotionPlan], latitude_deg: float, target_deg: float, sensor: SensorModel) -> dict:
    """The documented JSON: latitude_deg and per motion time_s, initial_sigma_deg, sigma_deg, time_to_target_s."""

    def fin(a):
        return [float(x) if np.isfinite(x) else None for x in a]

    first = fastest(plans)
    return {
        "latitude_deg": float(latitude_deg),
        "target_deg": float(target_deg),
        "sensor": sensor.name,
        "sensor_source": sensor.source,
        "motions": {
            p.name: {"time_s": fin(p.time_s), "initial_sigma_deg": fin(p.initial_sigma_deg), "sigma_deg": fin(p.sigma_deg),
                     "time_to_target_s": p.time_to_target_s}
            for p in plans
        },
        "fastest": first.name if first else None,
        "assumptions": ASSUMPTIONS,
    }


def fastest(plans: list[MotionPlan]) -> MotionPlan | None:
    reach = [p for p in plans if p.time_to_target_s is not None]
    return min(reach, key=lambda p: p.time_to_target_s) if reach else None


def table(plans: list[MotionPlan], target_deg: float, at=(60.0, 120.0, 300.0, 600.0)) -> str:
    """Plain-text table: σ of the final heading at a few times, and the time to reach the target."""
    at = [a for a in at if a <= plans[0].time_s[-1] + 1e-9] or [float(plans[0].time_s[-1])]
    w = max(len(p.name) for p in plans)
    head = f"{'motion':<{w}}  " + "  ".join(f"{f'σ@{a:g}s':>9}" for a in at) + f"  {'t(σ≤' + format(target_deg, 'g') + '°)':>12}"
    lines = [head]
    for p in plans:
        vals = np.interp(at, p.time_s, np.where(np.isfinite(p.sigma_deg), p.sigma_deg, np.nan))
        cells = "  ".join(f"{v:9.4g}" if np.isfinite(v) else f"{'unobs.':>9}" for v in vals)
        tt = f"{p.time_to_target_s:10.4g} s" if p.time_to_target_s is not None else f"{'not reached':>12}"
        lines.append(f"{p.name:<{w}}  {cells}  {tt}")
    f = fastest(plans)
    lines.append(f"first to {target_deg:g} deg: {f.name} ({f.time_to_target_s:.4g} s)" if f else f"no motion reaches {target_deg:g} deg")
    return "\n".join(lines)


def figure(plans: list[MotionPlan], path, target_deg: float, title: str) -> None:
    """Log-log σ(t) per motion (solid: current heading, dashed: initial), target line, assumptions below (PNG, atomic)."""
    import io
    import textwrap

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from northbench.scenarios.atomic import atomic_write_bytes

    fig, ax = plt.subplots(figsize=(9, 6.6))
    for k, p in enumerate(plans):
        col = f"C{k % 10}"
        ax.plot(p.time_s, p.sigma_deg, "-", color=col, label=f"{p.name}" + (f" ({p.time_to_target_s:.0f} s)" if p.time_to_target_s else ""))
        ax.plot(p.time_s, p.initial_sigma_deg, "--", color=col, lw=0.8)
    ax.axhline(target_deg, color="k", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("alignment time (s)")
    ax.set_ylabel("heading 1-sigma bound (deg)")
    ax.set_title(title + "\nsolid: heading at that time; dashed: initial heading; dotted: target")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.text(0.02, 0.01, "\n".join(textwrap.wrap(ASSUMPTIONS, 150)), fontsize=6.5, va="bottom")
    fig.subplots_adjust(bottom=0.24)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
