"""Carrying committed runs across a code change that provably does not move them.

``northbench store migrate --from REV [REPORT ...]``

A row's content key holds the fingerprints of the code that made it (compare.fingerprint), so any edit
of a scenario module, even one that adds a motion no existing row uses, gives every row a new key, and a
re-render would recompute every run. A migration gives a committed row made by the code of revision
REV the key of this tree's code when, and only when, it shows that this tree makes the same row:

1. **What changed.** The changed modules D (those whose fingerprint differs between REV's files and
   this tree's, added and removed ones included) are all scenario modules: no estimator module, no
   compare module, not the ``scenarios`` package itself, and none in any estimator's import closure
   (so every estimator's fingerprint, and every module of the row builder, is the same code).
2. **Where it is reached.** Of the modules that make rows (the closures of the scenario generator, the
   bound, the row builder and every estimator, in both trees), none outside D imports a module in D,
   except ``compare.execute``, which may import only ``ScenarioSpec`` and ``generate`` from it. The row
   builder calls them once per (scenario, seed): ``ScenarioSpec.from_mapping(spec)`` then
   ``generate(spec, run_seed(root, spec, i))``; everything else it and the estimators see comes from
   the record and the truth returned.
3. **What it returns.** For every (scenario, seed) of a row to carry, both trees' ``from_mapping`` and
   ``generate`` are run and their record and truth hashed: every array by dtype, shape and bytes, every
   float by its exact hex form, every field by name (an error by its type and message). The digests
   must be equal.
4. **Who made the row.** The row's stored code identity is the one REV's tree computes for its
   estimator, and its run identity (``run_id``) is a task of the report's campaign in this tree.

Under 1–4 the row builder and the estimator are the same code given the same inputs, so the row is the
one this tree would compute; it gets this tree's key and code, and keeps REV's code identity in the
``migrated_from`` column (JSON with the revision), so a carried row is told from a computed one.
``northbench report NAME --recompute`` checks any of them bit for bit. A row that fails a condition is
left as it is: the next render computes its run anew (and writes the committed file without it).
"""

from __future__ import annotations

import ast
import functools
import hashlib
import json
import os
import subprocess
import sys
import tarfile
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

PROJECT = ("scenarios", "estimators", "compare")
ALLOWED_NAMES = {"compare.execute": frozenset({"ScenarioSpec", "generate"})}

# run in each tree (the tree's own northbench first on the path): the scenario side of the row builder,
# hashed. Self-contained, so an older tree needs nothing of this module.
SCENARIO_SIDE = r"""
import dataclasses, hashlib, json, os, sys
import numpy as np
import northbench
tree = os.path.realpath(sys.argv[3])
assert os.path.realpath(northbench.__file__).startswith(tree + os.sep), (northbench.__file__, tree)
from northbench.scenarios import ScenarioSpec, generate
from northbench.compare.keys import run_seed

def feed(h, x):
    if isinstance(x, np.ndarray):
        h.update(b"A" + str(x.dtype).encode() + repr(x.shape).encode())
        h.update(np.ascontiguousarray(x).tobytes())
    elif isinstance(x, (bool, np.bool_)) or x is None:
        h.update(b"B" + repr(None if x is None else bool(x)).encode())
    elif isinstance(x, (int, np.integer)):
        h.update(b"I" + str(int(x)).encode())
    elif isinstance(x, (float, np.floating)):
        h.update(b"F" + float(x).hex().encode())
    elif isinstance(x, str):
        h.update(b"S" + str(len(x)).encode() + b":" + x.encode())
    elif isinstance(x, dict):
        h.update(b"M" + str(len(x)).encode())
        for k in sorted(x, key=repr):
            feed(h, k)
            feed(h, x[k])
    elif isinstance(x, (list, tuple)):
        h.update(b"L" + str(len(x)).encode())
        for v in x:
            feed(h, v)
    elif dataclasses.is_dataclass(x) and not isinstance(x, type):
        h.update(b"D" + type(x).__module__.encode() + b"." + type(x).__qualname__.encode())
        feed(h, dict(vars(x)))
    else:
        raise TypeError(f"cannot hash a {type(x).__name__}")

def digest(spec_dict, root, index):
    h = hashlib.sha256()
    try:
        spec = ScenarioSpec.from_mapping(spec_dict, where="scenario")
        record, truth = generate(spec, run_seed(root, spec_dict, index))
    except Exception as e:
        feed(h, ("error", type(e).__name__, str(e)))
        return h.hexdigest()
    feed(h, (record, truth))
    return h.hexdigest()

units = json.load(open(sys.argv[1]))
json.dump([digest(s, r, i) for s, r, i in units], open(sys.argv[2], "w"))
"""

# run in each tree: the code identity and the import closure of each estimator, and of the generator,
# the bound and the row builder
IDENTITY = r"""
import json, os, sys, inspect
import northbench
tree = os.path.realpath(sys.argv[2])
assert os.path.realpath(northbench.__file__).startswith(tree + os.sep), (northbench.__file__, tree)
from northbench.compare import fingerprint as f
from northbench.estimators import registry
out = {"identity": {}, "closures": {"scenarios": f.closure(f.SCENARIO_ROOTS), "rows": f.closure(f.ROW_ROOTS)}}
for name in json.loads(sys.argv[1]):
    cls = registry.load(name)
    mod = f.logical(inspect.getmodule(cls).__name__)
    out["identity"][name] = f.code_identity(cls)
    out["closures"]["estimator " + name] = f.closure((mod,), tuple(dict.fromkeys((mod.split(".")[0], "estimators", "scenarios"))))
print(json.dumps(out))
"""


class MigrationError(ValueError):
    """The migration cannot be made (one line: what is missing or changed)."""


@dataclass
class Plan:
    """What a migration found: the changed modules, and per committed file the rows kept, carried, dropped."""

    rev: str
    changed: list[str]
    refused: str = ""  # why no row can be carried ("" when conditions 1 and 2 hold)
    files: dict = field(default_factory=dict)  # campaign name → {"current", "carried", "dropped"} run counts


def module_digests(tree: Path) -> dict[str, str]:
    """{module name without the namespace: fingerprint} of every project module's source in ``tree``."""
    out = {}
    for pkg in PROJECT:
        for p in sorted((tree / pkg).rglob("*.py")):
            rel = p.relative_to(tree).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            src = p.read_bytes()
            out[".".join(parts)] = _source_digest(hashlib.sha256(src).hexdigest(), src)
    return out


@functools.lru_cache(maxsize=4096)
def _source_digest(sha: str, src: bytes) -> str:
    """A module's fingerprint from its source, parsed once per distinct text (``sha`` its hash)."""
    from .fingerprint import source_digest

    return source_digest(src)


def changed_modules(old: dict, new: dict) -> list[str]:
    return sorted(m for m in set(old) | set(new) if old.get(m) != new.get(m))


def _imports(tree: Path, mod: str) -> list[tuple[str, list[str]]]:
    """(module, names) of each import statement of ``mod``'s source in ``tree`` (names of the suite without
    the namespace; relative imports resolved)."""
    from .fingerprint import import_from_module, logical

    p = tree / Path(*mod.split("."))
    path = p / "__init__.py" if p.is_dir() else p.with_suffix(".py")
    if not path.is_file():
        return []
    pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_bytes(), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(logical(a.name), []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            out.append((logical(import_from_module(node, pkg)), [a.name for a in node.names]))
    return out


def _lazy_exports(tree: Path, pkg: str) -> dict[str, str]:
    """A package's names loaded on first use (its ``_EXPORTS`` table: name → submodule)."""
    path = tree / Path(*pkg.split(".")) / "__init__.py"
    if not path.is_file():
        return {}
    for node in ast.parse(path.read_bytes()).body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "_EXPORTS" for t in node.targets):
            try:
                return {k: f"{pkg}.{v}" for k, v in ast.literal_eval(node.value).items()}
            except ValueError:
                return {}
    return {}


def boundary_violations(tree: Path, changed: set[str], row_making: set[str]) -> list[str]:
    """Imports of a changed module by an unchanged row-making module that condition 2 does not allow."""
    out = []
    for mod in sorted(row_making - changed):
        allowed = ALLOWED_NAMES.get(mod, frozenset())
        for m, names in _imports(tree, mod):
            pkgs = [m] if not names else [f"{m}.{n}" if m != "northbench" else n for n in names]
            for pk in pkgs:  # a package imported as a module object reaches its lazy exports by attribute
                if pk in PROJECT and any(v in changed for v in _lazy_exports(tree, pk).values()):
                    out.append(f"{mod} imports the package {pk}, whose names include changed modules")
            if m in changed:
                bad = [n for n in names if n not in allowed] if names else ["*module*"]
                out += [f"{mod} imports {m}.{n}" for n in bad]
                continue
            exports = _lazy_exports(tree, m) if m in PROJECT else {}
            for n in names:
                target = f"{m}.{n}" if f"{m}.{n}" in changed else exports.get(n)
                if target in changed and n not in allowed:
                    out.append(f"{mod} imports {n} from {target}")
    return out


def check_change(old_tree: Path, new_tree: Path, old_info: dict, new_info: dict) -> tuple[list[str], str]:
    """(changed row-making modules, reason no row can be carried: "" when conditions 1 and 2 hold)."""
    changed = changed_modules(module_digests(old_tree), module_digests(new_tree))
    row_making = set()
    for info in (old_info, new_info):
        for mods in info["closures"].values():
            row_making |= set(mods)
    d = set(changed) & row_making  # a module no row-making code imports (the CLI, the store) changes nothing
    changed = sorted(d)
    if not d:
        return changed, ""
    not_scen = [m for m in changed if m.split(".")[0] != "scenarios" or m == "scenarios"]
    if not_scen:
        return changed, f"changed modules outside the scenario modules: {', '.join(not_scen)}"
    est_mods = set()
    for info in (old_info, new_info):
        for k, mods in info["closures"].items():
            if k.startswith("estimator "):
                est_mods |= set(mods)
    in_est = sorted(d & est_mods)
    if in_est:
        return changed, f"changed modules imported by an estimator: {', '.join(in_est)}"
    # an unchanged module has the same import statements in both trees (they are part of its fingerprint)
    bad = boundary_violations(new_tree, d, row_making)
    if bad:
        return changed, "a changed module is reached other than through ScenarioSpec and generate: " + "; ".join(sorted(set(bad))[:4])
    return changed, ""


def _run(python: str, tree: Path, code: str, *args: str) -> str:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    r = subprocess.run([python, "-c", code, *args], cwd=tree, env=env, capture_output=True, text=True)
    if r.returncode:
        last = (r.stderr.strip().splitlines() or ["(no message)"])[-1]
        raise MigrationError(f"{tree}: {last}")
    return r.stdout


def tree_info(tree: Path, names, python: str = sys.executable) -> dict:
    return json.loads(_run(python, tree, IDENTITY, json.dumps(sorted(names)), str(tree)).strip().splitlines()[-1])


def scenario_digests(tree: Path, units: list, jobs: int = 2, python: str = sys.executable) -> list[str]:
    """Digest of the scenario side of each (spec dict, root seed, index) in ``tree``, over ``jobs`` processes."""
    if not units:
        return []
    jobs = max(1, min(jobs, len(units)))
    chunks = [units[i::jobs] for i in range(jobs)]
    with tempfile.TemporaryDirectory(prefix="northbench-migrate-") as tmp:
        procs = []
        for j, ch in enumerate(chunks):
            inp, outp = Path(tmp) / f"in{j}.json", Path(tmp) / f"out{j}.json"
            inp.write_text(json.dumps(ch))
            env = {**os.environ, "PYTHONPATH": str(tree)}
            procs.append((subprocess.Popen([python, "-c", SCENARIO_SIDE, str(inp), str(outp), str(tree)], cwd=tree, env=env, stderr=subprocess.PIPE, text=True), outp))
        parts = []
        for p, outp in procs:
            _, err = p.communicate()
            if p.returncode:
                raise MigrationError(f"{tree}: {(err.strip().splitlines() or ['(no message)'])[-1]}")
            parts.append(json.loads(outp.read_text()))
    out = [""] * len(units)
    for j, part in enumerate(parts):
        out[j::jobs] = part
    return out


def export_tree(repo: Path, rev: str, dest: Path) -> str:
    """Write revision ``rev`` of the git repository ``repo`` into ``dest``; return its full commit hash."""
    r = subprocess.run(["git", "-C", str(repo), "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}"], capture_output=True, text=True)
    if r.returncode:
        raise MigrationError(f"--from {rev}: not a commit of {repo}")
    commit = r.stdout.strip()
    with tempfile.TemporaryFile() as buf:
        # the code only (the package folders and the project file), not the committed runs
        subprocess.run(["git", "-C", str(repo), "archive", "--format=tar", commit, *PROJECT, "northbench", "pyproject.toml"], stdout=buf, check=True)
        buf.seek(0)
        with tarfile.open(fileobj=buf) as tar:
            # the "data" filter where this Python has it (3.11.4 on); the archive is git's own of this repository
            tar.extractall(dest, **({"filter": "data"} if hasattr(tarfile, "data_filter") else {}))
    return commit


def migrate_report(name: str, old_tree: Path, new_tree: Path, rev: str, jobs: int = 2, dry_run: bool = False, python: str = sys.executable, progress=print) -> Plan:
    """Carry report ``name``'s committed runs from revision ``rev`` (its files in ``old_tree``) to the code
    of ``new_tree`` (the tree this process imports). Rewrites each committed file atomically."""
    import pandas as pd

    from .keys import canonical_json
    from .report import committed_runs, default_out, load_spec
    from .store import MIGRATED_FROM, read_committed, write_compacted

    spec = load_spec(name)
    runs_dir = committed_runs(spec, "full", default_out(spec, "full"))
    camps = [spec.campaign(cid, "full") for cid in spec.campaigns]
    frames = {c.name: read_committed(runs_dir / f"{c.name}.parquet") for c in camps}
    names = set()
    for df in frames.values():
        names |= set(df["estimator_name"].unique()) if len(df) else set()
    old_info, new_info = tree_info(old_tree, names, python), tree_info(new_tree, names, python)
    changed, refused = check_change(old_tree, new_tree, old_info, new_info)
    plan = Plan(rev, changed, refused)
    todo = []  # (campaign, key, task, unit as JSON) of rows to carry once their scenario side is verified
    for camp in camps:
        df = frames[camp.name]
        if not len(df):
            continue
        tasks = {}
        for u in camp.units():
            for t in u.tasks:
                tasks[t.run_id] = (t, (u.spec, u.root_seed, u.seed_index))
        first = df.drop_duplicates("key")
        present = set(first["key"])
        stats = {"current": 0, "carried": 0, "dropped": 0}
        for key, run_id, name_, code in zip(first["key"], first["run_id"], first["estimator_name"], first["code"]):
            t = tasks.get(run_id)
            if t is not None and t[0].key == key:
                stats["current"] += 1
            elif t is not None and t[0].key in present:  # its current row is in the file already
                stats["dropped"] += 1
            elif t is not None and not refused and _made_by(json.loads(code), t[0].code, old_info["identity"].get(name_), new_info["identity"].get(name_)):
                todo.append((camp.name, key, t[0], json.dumps(t[1], sort_keys=True)))
            else:
                stats["dropped"] += 1
        plan.files[camp.name] = stats
    units = sorted({u for *_, u in todo})
    verified = set()
    if units:
        progress(f"{name}: verifying the scenario side of {len(units)} (scenario, seed) pair(s) in both trees")
        ulist = [json.loads(u) for u in units]
        a = scenario_digests(old_tree, ulist, jobs, python)
        b = scenario_digests(new_tree, ulist, jobs, python)
        verified = {u for u, x, y in zip(units, a, b) if x == y}
    carry: dict[str, dict] = {}
    for cname, key, task, u in todo:
        if u in verified:
            carry.setdefault(cname, {})[key] = task
            plan.files[cname]["carried"] += 1
        else:
            plan.files[cname]["dropped"] += 1
    if dry_run:
        return plan
    for cname, m in carry.items():
        df = frames[cname]
        # a row not carried stays as it is (a render serves only current keys; if the code returns, so does it)
        carried = df["key"].isin(m)
        moved = df[carried].copy()
        moved[MIGRATED_FROM] = [json.dumps({"rev": rev, "code": json.loads(c)}, sort_keys=True) for c in moved["code"]]
        moved["code"] = [canonical_json(m[k].code) for k in moved["key"]]  # as the row builder writes it
        moved["key"] = [m[k].key for k in moved["key"]]
        out = pd.concat([df[~carried], moved], ignore_index=True)
        out[MIGRATED_FROM] = out[MIGRATED_FROM].fillna("").astype(str)
        write_compacted(out, runs_dir / f"{cname}.parquet")
    return plan


def _made_by(stored: dict, today: dict, rev_identity: dict | None, tree_identity: dict | None) -> bool:
    """Condition 4 and the unchanged estimator: the stored row's code is REV's, the task's is this tree's,
    and the estimator's own fingerprint is the same in both."""
    return stored == rev_identity and today == tree_identity and today["estimator"] == stored["estimator"]


def _has_committed_runs(spec) -> bool:
    from .report import committed_runs, default_out

    return committed_runs(spec, "full", default_out(spec, "full")).is_dir()


def migrate_command(a) -> int:
    """``northbench store migrate --from REV [REPORT ...]``: carry committed runs to this tree's code."""
    from .report import ReportError, load_spec
    from .specs import all_specs

    new_tree = Path(__file__).resolve().parent.parent
    if not (new_tree / "pyproject.toml").is_file() or not (new_tree / "scenarios" / "generator.py").is_file():
        raise MigrationError(f"{new_tree}: not a source checkout (store migrate reads the repository's history)")
    reports = a.campaigns or [n for n, s in all_specs().items() if s.kind == "report" and _has_committed_runs(load_spec(n))]
    plan = None
    with tempfile.TemporaryDirectory(prefix="northbench-rev-") as tmp:
        commit = export_tree(new_tree, a.rev, Path(tmp))
        for name in reports:
            try:
                plan = migrate_report(name, Path(tmp), new_tree, commit, jobs=a.jobs or 2, dry_run=a.dry_run)
            except ReportError as e:
                raise MigrationError(str(e)) from None
            if plan.refused:
                print(f"{name}: no run carried: {plan.refused}")
            for cname, st in plan.files.items():
                print(f"{name}: {cname}: {st['current']} run(s) current, {st['carried']} carried from {commit[:10]}, {st['dropped']} left to recompute" + (" (dry run: nothing written)" if a.dry_run else ""))
        if plan is not None and plan.changed:
            print(f"row-making modules changed since {commit[:10]}: {', '.join(plan.changed)}")
        elif plan is not None:
            print(f"no row-making module changed since {commit[:10]}")
    return 0
