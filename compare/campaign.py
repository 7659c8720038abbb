"""Campaigns: a scenario family × a parameter grid × estimators (with hyper-parameters) × seeds.

Written as TOML (``Campaign.from_toml``, or ``load_campaign("smoke")`` for reports/smoke.toml) or
built in Python (``Campaign.from_mapping(dict)``, the same schema as a dict)::

    [campaign]
    name = "smoke"                 # default: the file's stem; letters, digits, '.', '_', '-'
    description = "…"              # optional, free text
    runs = 2                       # seeds per grid point (>= 1)
    quick_runs = 2                 # runs per point with --quick (default min(runs, 3))
    seed = 1                       # root seed (integer >= 0)
    eval_times_s = [30, 60, 120]   # evaluation times (s); or eval_every_s = 30 (every 30 s and the end);
                                   # default: the end of the record. Times beyond a point's duration are
                                   # dropped for that point.
    converged_threshold_deg = 1.0  # a run converged when |err| <= 3 sigma and <= this (default 1)
    bound_bin_s = 1.0              # node spacing of the Cramér–Rao bound computation (default 1)

    [scenario]                     # base scenario: any scenarios.ScenarioSpec key
    duration_s = 120
    grade = "tactical"

    [grid]                         # cartesian product over scenario keys (in the order written)
    motion = ["carousel", "static"]

    [[estimator]]                  # estimator[0], estimator[1], … (0-based in error messages)
    name = "<registry name>"       # northbench list estimators
    label = "smoother-1s"          # optional, unique: tells two configurations of one estimator apart
    params = { bin_s = 1.0 }       # hyper-parameters (the class's keyword-only __init__ arguments)

    [[estimator]]
    name = "<an estimator that takes_aid>"
    initial_heading_error_deg = 5  # aiding (compare.aiding): initial_heading_deg = truth + offset, the
                                   # offset drawn from the run's own aiding stream (the same draw for
                                   # every estimator of a run: paired)
    aid_distribution = "normal"    # normal: N(0, e²) (default); uniform: U(−e, e); fixed: ±e
    aid_sigma_deg = 1              # optional: the σ declared to the estimator (default: the draw's
                                   # own σ — e, e/√3, e); smaller than the draw's σ is overconfident

Validation: an unknown table or key, a wrong type or an out-of-range value raises ``CampaignError``
(one line naming the file and key path, e.g. ``smoke.toml: estimator[1].params.bin_s: expected a
number in [0.01, 60], got 'x'``). Scenario keys are checked by ``ScenarioSpec.from_mapping``; each
``[[estimator]]`` entry by compare.campaign_estimators: its name by the registry, hyper-parameter
names by the class's ``_param_names()``, their values against the constraints the class declares
(``Estimator.param_constraints``) and their types against the class defaults; finally each estimator
is constructed once, so its own checks run before any work starts. Nothing here knows an estimator by
name.

Seeds. Run ``i`` of a grid point uses ``SeedSequence(seed, spawn_key=(h, i))``, where ``h`` is a 64-bit
hash of the canonical JSON of the point's full scenario spec. The data of a run therefore depend only
on (root seed, scenario, i): adding estimators, adding or reordering grid values, or running another
campaign over the same scenario does not change them, and distinct grid points get independent draws.
The data (record, truth, bound) of a (point, seed) are generated once and shared by all estimators.

Content key. Every run has an identity (``run_id``): the first 24 hex digits of SHA-256 over the
canonical JSON of the scenario spec dict, the point's grid values, the seed identity, the estimator
(label, name, version, resolved hyper-parameters, aid), the evaluation times and the metric settings.
Its key hashes the identity together with the declared behaviour versions of the generator, the bound
and the row builder (compare.identity; the estimator's own version is in the identity). Everything in
a results row except the timing and provenance columns is a function of its key, so the results store
recomputes only keys that have no file, and a row made by another declared behaviour is never served.
Editing code re-keys nothing; the behaviour lock (compare.lock) holds the declarations honest.
"""

from __future__ import annotations

import itertools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from northbench.scenarios import ScenarioSpec, SpecError

from .campaign_estimators import (  # CampaignError and EstimatorConfig are re-exported
    CampaignError,
    EstimatorConfig,
    _estimator_config,
    _fmt,
    _int,
    _num,
)
from .identity import declared_versions
from .keys import KEY_HEX, canonical_json, content_hash, run_seed, scenario_hash64  # noqa: F401 (re-exported)

SEED_SCHEME = "content-hash-v1"
DEFAULT_QUICK_RUNS = 3
MAX_RUNS = 1_000_000

_CAMPAIGN_KEYS = {"name", "description", "runs", "quick_runs", "seed", "eval_times_s", "eval_every_s", "converged_threshold_deg", "bound_bin_s"}
_TOP_KEYS = ("campaign", "scenario", "grid", "estimator")


@dataclass(frozen=True)
class Task:
    """One estimator run on a unit's data."""

    key: str  # content key: run identity + the declared versions of the layers beneath the estimator
    estimator: EstimatorConfig
    run_id: str = ""  # the run's identity without any declared version (a stale row and its recomputation share it)
    code: dict = field(default_factory=dict)  # provenance: the source fingerprints of the code (not keyed)


@dataclass
class Unit:
    """One (grid point, seed): the data are generated once and every task runs on them."""

    campaign: str
    point_index: int
    point: dict  # grid values of this point
    spec: dict  # full ScenarioSpec.to_dict()
    seed_index: int
    root_seed: int
    eval_times: list[float]
    threshold_deg: float
    bound_bin_s: float
    tasks: list[Task] = field(default_factory=list)

    @property
    def point_json(self) -> str:
        return canonical_json(self.point)

    @property
    def seed_identity(self) -> dict:
        return {"scheme": SEED_SCHEME, "root": self.root_seed, "spawn_key": [scenario_hash64(self.spec), self.seed_index]}

    @property
    def id(self) -> str:
        return content_hash({"spec": self.spec, "seed": self.seed_identity, "point": self.point}, 16)


@dataclass
class Campaign:
    name: str
    runs: int
    quick_runs: int
    seed: int
    scenario: dict  # base scenario keys as written
    grid: dict  # key → list of values (normalised)
    estimators: list[EstimatorConfig]
    eval_times_s: list[float] | None = None
    eval_every_s: float | None = None
    threshold_deg: float = 1.0
    bound_bin_s: float = 1.0
    description: str = ""
    source: str = "campaign"
    points: list[tuple[dict, ScenarioSpec]] = field(default_factory=list)
    # the tasks ``units`` made, by (point index, seed index, estimator index): a run's keys are two
    # content hashes of its whole identity, and a campaign is planned (keys, run ids) and then run
    _tasks: dict = field(default_factory=dict, repr=False, compare=False)

    # --- construction --------------------------------------------------------------------------
    @classmethod
    def from_toml(cls, path) -> "Campaign":
        p = Path(path)
        where = p.name
        try:
            with open(p, "rb") as f:
                data = tomllib.load(f)
        except FileNotFoundError:
            raise CampaignError(f"{p}: campaign file not found") from None
        except IsADirectoryError:
            raise CampaignError(f"{p}: is a directory, expected a campaign TOML file") from None
        except tomllib.TOMLDecodeError as e:
            raise CampaignError(f"{where}: not valid TOML ({e})") from None
        except UnicodeDecodeError:
            raise CampaignError(f"{where}: not valid TOML (not UTF-8 text)") from None
        return cls.from_mapping(data, where=where, default_name=p.stem)

    @classmethod
    def from_mapping(cls, data: dict, where: str = "campaign", default_name: str | None = None) -> "Campaign":
        if not isinstance(data, dict):
            raise CampaignError(f"{where}: expected a table, got {type(data).__name__}")
        if "report" in data and "campaigns" in data:
            name = default_name or "NAME"
            raise CampaignError(f"{where}: a report spec, not a campaign: render it with 'northbench report {name}'")
        for k in data:
            if k not in _TOP_KEYS:
                raise CampaignError(f"{where}: {k}: unknown table (known: {', '.join(_TOP_KEYS)})")
        c = data.get("campaign", {})
        if not isinstance(c, dict):
            raise CampaignError(f"{where}: campaign: expected a table, got {type(c).__name__}")
        for k in c:
            if k not in _CAMPAIGN_KEYS:
                raise CampaignError(f"{where}: campaign.{k}: unknown key (known: {', '.join(sorted(_CAMPAIGN_KEYS))})")

        def bad(path, what, v):
            return CampaignError(f"{where}: {path}: expected {what}, got {_fmt(v)}")

        name = c.get("name", default_name or "campaign")
        from .store import NAME_RE

        if not isinstance(name, str) or not NAME_RE.match(name):
            raise bad("campaign.name", "a name of letters, digits, '.', '_' or '-'", name)
        desc = c.get("description", "")
        if not isinstance(desc, str):
            raise bad("campaign.description", "a string", desc)
        runs = c.get("runs", 1)
        if not (_int(runs) and 1 <= runs <= MAX_RUNS):
            raise bad("campaign.runs", f"an integer in [1, {MAX_RUNS}]", runs)
        quick = c.get("quick_runs", min(runs, DEFAULT_QUICK_RUNS))
        if not (_int(quick) and 1 <= quick <= runs):
            raise bad("campaign.quick_runs", f"an integer in [1, runs = {runs}]", quick)
        seed = c.get("seed", 0)
        if not (_int(seed) and 0 <= seed < 2**63):
            raise bad("campaign.seed", "an integer >= 0", seed)
        if "eval_times_s" in c and "eval_every_s" in c:
            raise CampaignError(f"{where}: campaign: give eval_times_s or eval_every_s, not both")
        times = c.get("eval_times_s")
        if times is not None:
            if not (isinstance(times, list) and times and all(_num(t) and math.isfinite(t) and t > 0 for t in times)):
                raise bad("campaign.eval_times_s", "a non-empty list of times > 0 s", times)
            if any(b <= a for a, b in zip(times, times[1:])):
                raise bad("campaign.eval_times_s", "strictly increasing times", times)
            times = [float(t) for t in times]
        every = c.get("eval_every_s")
        if every is not None:
            if not (_num(every) and math.isfinite(every) and every > 0):
                raise bad("campaign.eval_every_s", "a number > 0 s", every)
            every = float(every)
        thr = c.get("converged_threshold_deg", 1.0)
        if not (_num(thr) and 0 < thr <= 180):
            raise bad("campaign.converged_threshold_deg", "a number in (0, 180]", thr)
        bbin = c.get("bound_bin_s", 1.0)
        if not (_num(bbin) and 0.01 <= bbin <= 60):
            raise bad("campaign.bound_bin_s", "a number in [0.01, 60]", bbin)

        # scenario and grid
        base = data.get("scenario", {})
        if not isinstance(base, dict):
            raise CampaignError(f"{where}: scenario: expected a table of scenario keys, got {type(base).__name__}")
        try:
            ScenarioSpec.from_mapping(base, where=f"{where}: scenario")
        except SpecError as e:
            raise CampaignError(str(e)) from None
        grid = data.get("grid", {})
        if not isinstance(grid, dict):
            raise CampaignError(f"{where}: grid: expected a table of scenario keys with lists of values, got {type(grid).__name__}")
        known = set(ScenarioSpec.__dataclass_fields__)
        ngrid: dict[str, list] = {}
        for k, values in grid.items():
            if k not in known:
                raise CampaignError(f"{where}: grid.{k}: unknown scenario key (known: {', '.join(sorted(known))})")
            if not isinstance(values, list) or not values:
                raise bad(f"grid.{k}", "a non-empty list of values", values)
            for j, v in enumerate(values):
                try:
                    ScenarioSpec.from_mapping({**base, k: v}, where=f"{where}: grid")
                except SpecError as e:
                    raise CampaignError(str(e).replace(f"grid.{k}:", f"grid.{k}[{j}]:", 1)) from None
            canon = [canonical_json(v) for v in values]
            if len(set(canon)) != len(canon):
                raise bad(f"grid.{k}", "distinct values", values)
            ngrid[k] = list(values)
        points = []
        keys = list(ngrid)
        for combo in itertools.product(*(ngrid[k] for k in keys)):
            pt = dict(zip(keys, combo))
            try:
                spec = ScenarioSpec.from_mapping({**base, **pt}, where=f"{where}: grid point {canonical_json(pt)}")
            except SpecError as e:
                raise CampaignError(str(e)) from None
            points.append((pt, spec))
        specs = [canonical_json(s.to_dict()) for _, s in points]
        if len(set(specs)) != len(specs):
            raise CampaignError(f"{where}: grid: two grid points give the same scenario")

        # estimators
        ests = data.get("estimator")
        if ests is None:
            raise CampaignError(f"{where}: estimator: no [[estimator]] tables (a campaign needs at least one estimator)")
        if isinstance(ests, dict):
            ests = [ests]
        if not isinstance(ests, list) or not ests:
            raise CampaignError(f"{where}: estimator: expected [[estimator]] tables, got {_fmt(ests)}")
        configs = [_estimator_config(e, f"estimator[{i}]", where) for i, e in enumerate(ests)]
        labels = [e.label for e in configs]
        for i, lab in enumerate(labels):
            if lab in labels[:i]:
                raise CampaignError(f"{where}: estimator[{i}].label: {lab!r} is already used by estimator[{labels.index(lab)}] (give each configuration a distinct label)")

        camp = cls(
            name=name,
            runs=runs,
            quick_runs=quick,
            seed=seed,
            scenario=dict(base),
            grid=ngrid,
            estimators=configs,
            eval_times_s=times,
            eval_every_s=every,
            threshold_deg=float(thr),
            bound_bin_s=float(bbin),
            description=desc,
            source=where,
            points=points,
        )
        for pi, (pt, spec) in enumerate(points):  # every point must have an evaluation time
            camp.eval_times(spec, pi)
        return camp

    # --- derived -------------------------------------------------------------------------------
    def eval_times(self, spec: ScenarioSpec, point_index: int = 0) -> list[float]:
        n = int(round(spec.duration_s * spec.rate_hz))
        t_end = n / spec.rate_hz  # time of the last sample
        if self.eval_times_s is not None:
            ts = [t for t in self.eval_times_s if t <= t_end + 1e-9]
            if not ts:
                raise CampaignError(f"{self.source}: campaign.eval_times_s: no evaluation time within grid point {point_index}'s record of {t_end:g} s")
            return [min(t, t_end) for t in ts]
        if self.eval_every_s is not None:
            k = int(math.floor(t_end / self.eval_every_s + 1e-9))
            ts = [round(i * self.eval_every_s, 9) for i in range(1, k + 1)]
            ts = [t for t in ts if t <= t_end + 1e-9]
            if not ts or abs(ts[-1] - t_end) > 1e-9:
                ts.append(t_end)
            return [min(t, t_end) for t in ts]
        return [t_end]

    def n_runs(self, quick: bool = False) -> int:
        return self.quick_runs if quick else self.runs

    def units(self, quick: bool = False):
        """Every (point, seed) Unit with all its estimator tasks (a generator, in campaign order)."""
        runs = self.n_runs(quick)
        for pi, (pt, spec) in enumerate(self.points):
            sd = spec.to_dict()
            times = self.eval_times(spec, pi)
            for i in range(runs):
                u = Unit(
                    campaign=self.name,
                    point_index=pi,
                    point=pt,
                    spec=sd,
                    seed_index=i,
                    root_seed=self.seed,
                    eval_times=times,
                    threshold_deg=self.threshold_deg,
                    bound_bin_s=self.bound_bin_s,
                )
                u.tasks = [self._task_of(u, j, e) for j, e in enumerate(self.estimators)]
                yield u

    def _task_of(self, unit: Unit, j: int, est: EstimatorConfig) -> Task:
        at = (unit.point_index, unit.seed_index, j)
        t = self._tasks.get(at)
        if t is None or t.estimator is not est:
            t = self._tasks[at] = self.task(unit, est)
        return t

    def task(self, unit: Unit, est: EstimatorConfig) -> Task:
        identity = {
            "scenario": unit.spec,
            "point": unit.point,
            "seed": unit.seed_identity,
            "estimator": est.identity(),
            "eval_times_s": unit.eval_times,
            "metrics": {"converged_threshold_deg": self.threshold_deg, "bound_bin_s": self.bound_bin_s},
        }
        nf = unit.spec.get("noise_file")
        if nf:  # the noise model is the file's content, not its name
            identity["noise_file_sha256"] = _file_sha256(nf)
        run_id = content_hash({**identity, "estimator": {k: v for k, v in identity["estimator"].items() if k != "version"}})
        return Task(key=content_hash({**identity, "declared": declared_versions()}), estimator=est, run_id=run_id, code=est.code)

    def run_key(self, unit: Unit, est: EstimatorConfig) -> str:
        return self.task(unit, est).key

    def keys(self, quick: bool = False) -> list[str]:
        return [t.key for u in self.units(quick) for t in u.tasks]

    def run_ids(self, quick: bool = False) -> list[str]:
        return [t.run_id for u in self.units(quick) for t in u.tasks]


def _file_sha256(path) -> str:
    import hashlib

    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return "unreadable"


def resolve_path(campaign) -> Path:
    """A campaign argument → its TOML file: an existing path, or a bare name → reports/NAME.toml."""
    p = Path(campaign)
    if p.is_file():
        return p
    s = str(campaign)
    if "/" not in s and "\\" not in s and not p.suffix:
        from .specs import find, looked_in

        found = find(s)
        if found is not None:
            return found.path
        raise CampaignError(f"{s}: no such campaign (looked for {looked_in(s)}; `northbench list campaigns` lists them)")
    if p.is_dir():
        raise CampaignError(f"{p}: is a directory, expected a campaign TOML file")
    raise CampaignError(f"{p}: campaign file not found")


def load_campaign(campaign) -> Campaign:
    """A Campaign from a Campaign, a mapping, a TOML path or a bare name (reports/NAME.toml)."""
    if isinstance(campaign, Campaign):
        return campaign
    if isinstance(campaign, dict):
        return Campaign.from_mapping(campaign)
    return Campaign.from_toml(resolve_path(campaign))
