"""The behaviour lock: the outputs of a probe set, committed, that hold the declared versions honest.

A results row is keyed by declared behaviour (compare.identity), not by its code. The lock is what makes
that safe: ``behaviour.lock.json`` holds, for one run of every distinct configuration the committed
reports run (each estimator configuration — name, version, hyper-parameters, aid — on each kind of
scenario: the scenario's motion, grade, model, noise file and other non-numeric keys; seed 0, the first
grid point of its kind), every deterministic column of its rows and a summary of its record. Checking it
recomputes the probes and compares:

- bit for bit on the machine that wrote it (the same processor, libraries and BLAS kernel);
- elsewhere within ``TOLERANCE`` (another processor or BLAS rounds differently: headings move there by
  ~1e-7°, σ by a relative ~1e-6, the bound by ~1e-10; the tolerance leaves a hundredfold margin).

A probe whose declared versions equal the lock's and whose outputs moved fails the check, naming the
layer to bump: the generator (its record or truth moved), the bound, the estimator (its estimates, σ or
bias moved) or the row builder (a derived column moved while its inputs did not). A probe whose
declared version changed is reported as out of date (rewrite the lock: ``python -m
northbench.compare.lock --write``). A change of code that moves nothing needs nothing.

Command line: ``python -m northbench.compare.lock [--write] [--only ESTIMATOR ...]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .identity import declared_versions, libraries
from .keys import canonical_json

LOCK_FILE = Path(__file__).resolve().parent.parent / "behaviour.lock.json"
REPORTS = ("summary", "paper", "baking", "mixed", "field")
# the identity columns are the probe's configuration, not its behaviour; the rest of a row is locked
IDENTITY = (
    "campaign", "point", "estimator", "seed_index", "t_s", "key", "run_id", "estimator_name", "estimator_version", "estimator_family",
    "params", "code", "initial_heading_error_deg", "aid_distribution", "aid_sigma_deg", "aid_draw_sigma_deg", "scenario", "seed",
    "wall_time_s", "real_time_factor",
)  # fmt: skip
GENERATOR_COLUMNS = ("heading_true_deg", "initial_heading_true_deg")
BOUND_COLUMNS = ("crlb_heading_deg", "crlb_initial_heading_deg", "crlb_initial_heading_known_rotation_deg")
ESTIMATOR_COLUMNS = (
    "heading_est_deg", "initial_heading_est_deg", "heading_sigma_deg", "initial_heading_sigma_deg",
    "bias_err_deg_h_x", "bias_err_deg_h_y", "bias_err_deg_h_z", "bias_sigma_deg_h_x", "bias_sigma_deg_h_y", "bias_sigma_deg_h_z",
    "bias_remaining_pct", "error",
)  # fmt: skip
# Across machines, (relative, absolute) tolerance by column class: headings and their errors relative to
# the run's own σ (absolute in degrees where it has none), σ and bounds relative, biases in °/h, NEES,
# the record's sums and the truth. Measured between a machine and another (another processor and
# library versions, the committed rows against this lock): headings 2e-5° (4e-6 of σ), σ 2.8e-5
# relative, bounds 7.8e-7 relative, biases 3.5e-7 relative; the tolerances leave at least a 25-fold margin.
TOLERANCE = {
    "angle": (1e-3, 1e-6),
    "sigma": (1e-3, 0.0),
    "bound": (2e-5, 0.0),
    "bias": (1e-4, 1e-5),
    "ratio": (1e-2, 1e-3),
    "record": (1e-9, 1e-9),
}
SIGMA_OF = {"heading_est_deg": "heading_sigma_deg", "heading_err_deg": "heading_sigma_deg", "initial_heading_est_deg": "initial_heading_sigma_deg", "initial_heading_err_deg": "initial_heading_sigma_deg"}


def tolerance_class(column: str) -> str:
    if column.startswith("record.") or column in GENERATOR_COLUMNS:
        return "record"
    if column.startswith(("crlb_", "bound_", "known_rotation_")):
        return "bound"
    if "sigma" in column:
        return "sigma"
    if column.startswith("bias_err") or column == "bias_remaining_pct":
        return "bias"
    if column.startswith("nees"):
        return "ratio"
    return "angle"


def within(column: str, a, b, sigma=None) -> np.ndarray:
    """Elementwise: are ``a`` and ``b`` (a column's values on two machines) the same within the
    tolerance of the column's class? Headings by their wrapped difference, against ``sigma``."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    rtol, atol = TOLERANCE[tolerance_class(column)]
    with np.errstate(invalid="ignore"):
        d = np.abs((x - y + 180.0) % 360.0 - 180.0) if column.endswith("_est_deg") else np.abs(x - y)
        scale = np.maximum(np.abs(x), np.abs(y))
        if column in SIGMA_OF and sigma is not None:
            s = np.asarray(sigma, dtype=float)
            scale = np.where(np.isfinite(s), s, scale)
        close = d <= atol + rtol * scale
    return close | (np.isnan(x) & np.isnan(y)) | (np.isinf(x) & (x == y))


def layer_of(column: str) -> str:
    if column.startswith("record.") or column in GENERATOR_COLUMNS:
        return "generator"
    if column in BOUND_COLUMNS:
        return "bound"
    if column in ESTIMATOR_COLUMNS:
        return "estimator"
    return "rows"


def machine() -> dict:
    """What decides the last bits: the processor, the libraries and the BLAS kernel."""
    import os

    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        cpu = platform.processor()
    return {"machine": platform.machine(), "cpu": cpu, "libraries": json.loads(libraries()), "blas_coretype": os.environ.get("OPENBLAS_CORETYPE", "")}


# --- the probe set ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Probe:
    report: str
    campaign: str  # the campaign id within the report
    point_index: int
    estimator_index: int
    name: str  # "report/campaign/point/label"
    estimator: str  # registry name


def _kind_of_scenario(spec: dict) -> str:
    """A scenario's kind: its non-numeric keys (motion, grade, model, noise file, …) as written."""
    return canonical_json({k: v for k, v in spec.items() if not (isinstance(v, (int, float)) and not isinstance(v, bool))})


def probes(reports=REPORTS, only=None) -> list[Probe]:
    """One probe per distinct (estimator configuration, kind of scenario) of the committed reports."""
    from .report_spec import load_spec

    seen, out = set(), []
    for rep in reports:
        spec = load_spec(rep)
        for cid in spec.campaigns:
            camp = spec.campaign(cid, "full")
            for pi, (pt, sc) in enumerate(camp.points):
                kind = _kind_of_scenario(sc.to_dict())
                for j, est in enumerate(camp.estimators):
                    if only and est.name not in only:
                        continue
                    sig = (canonical_json({k: v for k, v in est.identity().items() if k != "label"}), kind)
                    if sig in seen:
                        continue
                    seen.add(sig)
                    out.append(Probe(rep, cid, pi, j, f"{rep}/{cid}/{pi}/{est.label}", est.name))
    return out


def _hexes(x) -> list:
    return [float(v).hex() if isinstance(v, (float, np.floating)) else v for v in x]


def _record_summary(unit) -> dict:
    from northbench.scenarios import ScenarioSpec, generate

    from .keys import run_seed

    rec, _ = generate(ScenarioSpec.from_mapping(unit.spec, where="scenario"), run_seed(unit.root_seed, unit.spec, unit.seed_index))
    out = {}
    for name in ("gyro", "accel"):
        a = np.asarray(getattr(rec, name), dtype=float)
        out[f"record.{name}_sum"] = a.sum(axis=0).tolist()
        out[f"record.{name}_sumsq"] = (a * a).sum(axis=0).tolist()
        out[f"record.{name}_first"] = a[0].tolist()
        out[f"record.{name}_last"] = a[-1].tolist()
    return out


def compute(probe_list) -> dict:
    """The lock's entries of ``probe_list``: per probe, its declared versions and outputs (floats as hex)."""
    from .execute import execute_unit
    from .report_spec import load_spec

    groups: dict = {}
    for p in probe_list:
        groups.setdefault((p.report, p.campaign, p.point_index), []).append(p)
    out = {}
    for (rep, cid, pi), ps in groups.items():
        camp = load_spec(rep).campaign(cid, "full")
        unit = next(u for u in camp.units() if u.point_index == pi)  # seed 0 of the point
        unit.tasks = [unit.tasks[p.estimator_index] for p in ps]
        rows = execute_unit(unit)
        summary = _record_summary(unit)
        for p, task, (_, cols, _) in zip(ps, unit.tasks, rows):
            grid = set(unit.point)
            outputs = {c: _hexes(np.asarray(v).tolist() if isinstance(v, np.ndarray) else list(v)) for c, v in cols.items() if c not in IDENTITY and c not in grid}
            outputs.update({c: _hexes(v) for c, v in summary.items()})
            out[p.name] = {"estimator": p.estimator, "versions": {**declared_versions(), "estimator": task.estimator.version}, "outputs": outputs}
    return out


# --- comparing -----------------------------------------------------------------------------------
def _value(v):
    if isinstance(v, str):
        try:
            return float.fromhex(v)
        except ValueError:
            return v
    return v


def _same(column: str, ref: list, vals: list, outputs: dict, exact: bool) -> np.ndarray:
    """Elementwise sameness of a locked column and its recomputation (exact, or within tolerance)."""
    if exact or not all(isinstance(_value(v), float) for v in list(ref) + list(vals)):
        return np.array([a == b for a, b in zip(ref, vals)], dtype=bool)
    sig = outputs.get(SIGMA_OF.get(column, ""))
    sigma = [_value(v) for v in sig] if sig is not None and len(sig) == len(ref) else None
    return within(column, [_value(v) for v in ref], [_value(v) for v in vals], sigma)


@dataclass
class Finding:
    probe: str
    estimator: str
    layer: str  # generator, bound, estimator, rows — or "stale" (a declared version changed)
    column: str
    locked: object
    now: object

    def line(self) -> str:
        if self.layer == "stale":
            return f"{self.probe}: declared {self.column} changed ({self.locked} -> {self.now}); rewrite the lock (python -m northbench.compare.lock --write)"
        what = f"estimator {self.estimator!r}" if self.layer == "estimator" else {"generator": "the generator (scenarios.generator.VERSION)", "bound": "the bound (scenarios.crlb.VERSION)", "rows": "the row builder (compare.execute.VERSION)"}[self.layer]
        return f"{self.probe}: {self.column} moved ({_value(self.locked)!r} -> {_value(self.now)!r}) with no version bump: bump the version of {what}"


def compare(locked: dict, now: dict, exact: bool) -> list[Finding]:
    """What moved between the lock's entries and ``now``'s (the probes both have)."""
    out = []
    for name, entry in now.items():
        old = locked.get(name)
        if old is None:
            out.append(Finding(name, entry["estimator"], "stale", "probe", "absent", "present"))
            continue
        if old["versions"] != entry["versions"]:
            diff = [k for k in entry["versions"] if old["versions"].get(k) != entry["versions"][k]]
            out.append(Finding(name, entry["estimator"], "stale", f"version of {', '.join(diff)}", {k: old["versions"].get(k) for k in diff}, {k: entry["versions"][k] for k in diff}))
            continue
        moved = []
        for col, vals in entry["outputs"].items():
            ref = old["outputs"].get(col)
            if ref is None or len(ref) != len(vals):
                moved.append((col, ref, vals))
                continue
            same = _same(col, ref, vals, old["outputs"], exact)
            if not same.all():
                i = int(np.flatnonzero(~same)[0])
                moved.append((col, ref[i], vals[i]))
        if moved:
            layers = {layer_of(c) for c, _, _ in moved}
            for layer in ("generator", "bound", "estimator", "rows"):  # blame the lowest layer that moved
                if layer in layers:
                    col, a, b = next(m for m in moved if layer_of(m[0]) == layer)
                    out.append(Finding(name, entry["estimator"], layer, col, a, b))
                    break
    return out


def read_lock(path=LOCK_FILE) -> dict:
    return json.loads(Path(path).read_text())


def check(path=LOCK_FILE, only=None, probe_list=None) -> tuple[list[Finding], bool]:
    """(findings, exact): recompute the lock's probes (those of estimators ``only``) and compare."""
    lock = read_lock(path)
    exact = lock.get("machine") == machine()
    now = compute(probe_list if probe_list is not None else probes(only=only))
    return compare(lock["probes"], now, exact), exact


def write(path=LOCK_FILE) -> int:
    from northbench.scenarios.atomic import atomic_write_bytes

    entries = compute(probes())
    one = lambda v: json.dumps(v, sort_keys=True, separators=(",", ":"))  # noqa: E731
    lines = [f"{json.dumps(k)}: {one(v)}" for k, v in sorted(entries.items())]  # a probe a line: a diff names it
    text = f'{{"machine": {one(machine())},\n"tolerance": {one(TOLERANCE)},\n"probes": {{\n' + ",\n".join(lines) + "\n}}\n"
    atomic_write_bytes(Path(path), text.encode())
    return len(entries)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m northbench.compare.lock", description="check (or rewrite) the behaviour lock")
    ap.add_argument("--write", action="store_true", help="recompute every probe and rewrite behaviour.lock.json")
    ap.add_argument("--only", nargs="*", help="check only the probes of these estimators")
    a = ap.parse_args(argv)
    if a.write:
        print(f"{LOCK_FILE.name}: {write()} probes written")
        return 0
    findings, exact = check(only=a.only)
    for f in findings:
        print(f.line())
    mode = "bit for bit (the machine that wrote it)" if exact else "within its tolerance (another machine)"
    print(f"{LOCK_FILE.name}: {'held' if not findings else f'{len(findings)} probe(s) moved'}, compared {mode}")
    return 1 if findings else 0


if __name__ == "__main__":
    sys.exit(main())
