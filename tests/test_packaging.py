"""Installable like a package: one import namespace that a user's own folders cannot shadow, the names
before 0.2.0 served for one release, and a wheel (with its compiled kernel) that works from an empty
directory."""

import os
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

import northbench

ROOT = Path(__file__).resolve().parent.parent
POISON = "raise ImportError('this is the user\\'s own {name}/, not northbench\\'s')\n"


def _py(code: str, cwd: Path, **kw):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True, timeout=120, **kw)


def _user_folders(d: Path) -> None:
    """A working directory with folders of the user's own called scenarios/, estimators/, compare/."""
    for name in ("scenarios", "estimators", "compare"):
        (d / name).mkdir()
        (d / name / "__init__.py").write_text(POISON.format(name=name))


def test_a_users_own_folders_do_not_change_what_northbench_imports(tmp_path):
    _user_folders(tmp_path)
    r = _py(
        "import northbench.scenarios as s, northbench.estimators.registry as r, northbench.compare.cli as c; "
        "print(s.__file__); print(len(r.names())); print(c.__file__)",
        tmp_path,
    )
    assert r.returncode == 0, r.stderr
    files = r.stdout.split()
    assert not files[0].startswith(str(tmp_path)) and not files[2].startswith(str(tmp_path))
    assert int(files[1]) >= 7
    # the command itself, run from there (python -m puts the working directory first on sys.path)
    for args in (["--version"], ["list", "estimators"]):
        p = subprocess.run([sys.executable, "-m", "northbench", *args], cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, p.stderr
    assert p.stdout.count("\n") >= 7 and "isam2" in p.stdout


def test_a_users_own_module_called_scenarios_stays_theirs_after_northbench_is_imported(tmp_path):
    (tmp_path / "scenarios.py").write_text("MINE = True\n")
    r = _py("import northbench.estimators.lm, scenarios; print(scenarios.MINE)", tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "True" and "FutureWarning" not in r.stderr


def test_a_plugin_written_against_the_old_names_loads_with_one_warning_line(tmp_path):
    (tmp_path / "oldplugin.py").write_text(
        "from estimators.base import Estimator\nfrom estimators.lm import LevenbergMarquardt\nfrom scenarios.earth import OMEGA_IE\n\n\n"
        "class Renamed(LevenbergMarquardt):\n    name = 'renamed'\n"
    )
    code = (
        "import warnings; warnings.simplefilter('always')\n"
        "import northbench.estimators.base as nb\n"
        "import oldplugin\n"
        "assert issubclass(oldplugin.Renamed, nb.Estimator)\n"
        "assert oldplugin.Estimator is nb.Estimator\n"
        "import sys; assert sys.modules['estimators.lm'] is sys.modules['northbench.estimators.lm']\n"
        "print('ok')\n"
    )
    r = _py(code, tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "ok"
    warned = [line for line in r.stderr.splitlines() if "FutureWarning" in line]
    assert len(warned) == 2, r.stderr  # one per old top-level name used (estimators, scenarios)
    assert "'estimators' is imported as 'northbench.estimators' since 0.2.0" in r.stderr


def test_one_version_everywhere():
    from northbench.compare.version import suite_version

    assert suite_version() == northbench.__version__
    r = subprocess.run([sys.executable, "-m", "northbench", "--version"], capture_output=True, text=True, timeout=60)
    assert r.stdout.strip() == f"northbench {northbench.__version__}"
    from importlib.metadata import version

    assert version("northbench") == northbench.__version__  # the installed metadata reads the same source


@pytest.mark.slow
def test_the_wheel_installs_into_a_fresh_venv_and_the_main_job_runs_from_an_empty_directory(tmp_path):
    dist = tmp_path / "dist"
    b = subprocess.run([sys.executable, "-m", "build", "--outdir", str(dist), str(ROOT)], capture_output=True, text=True, timeout=900)
    assert b.returncode == 0, b.stderr[-2000:]
    wheel = next(dist.glob("northbench-*.whl"))
    sdist = next(dist.glob("northbench-*.tar.gz"))
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
    assert "northbench/specs/summary.toml" in names and "northbench/compare/cli.py" in names
    assert not any(n.split("/")[0] in ("scenarios", "estimators", "compare") for n in names)  # nothing generic at the top
    assert not any("/runs/" in n or n.endswith(".png") for n in names)  # specs, not rendered reports
    # the compiled kernels, and their sources beside them (their code fingerprint is taken from the source)
    for kernel in ("_preintegral_sums", "_chain_recursions"):
        assert f"northbench/estimators/{kernel}.pyx" in names
        assert any(n.startswith(f"northbench/estimators/{kernel}.") and n.endswith(".so") for n in names)
    with tarfile.open(sdist) as t:
        members = t.getnames()
    assert any(m.endswith("/reports/summary.toml") for m in members) and any(m.endswith("/LICENSE") for m in members)
    assert any(m.endswith("/estimators/_preintegral_sums.pyx") for m in members) and any(m.endswith("/setup.py") for m in members)
    assert any(m.endswith("/estimators/_chain_recursions.pyx") for m in members)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    pip = subprocess.run([str(venv / "bin" / "pip"), "install", "-q", str(wheel)], capture_output=True, text=True, timeout=1800)
    assert pip.returncode == 0, pip.stderr[-2000:]
    empty = tmp_path / "empty"
    empty.mkdir()
    _user_folders(empty)  # and folders of the user's own that share the old names
    nb = str(venv / "bin" / "northbench")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    v = subprocess.run([nb, "--version"], cwd=empty, env=env, capture_output=True, text=True, timeout=120)
    assert v.returncode == 0 and v.stdout.strip() == f"northbench {northbench.__version__}", v.stderr
    fp = subprocess.run(
        [str(venv / "bin" / "python"), "-c", "from northbench.compare.fingerprint import _parsed; print(_parsed('estimators._preintegral_sums') is not None)"],
        cwd=empty, env=env, capture_output=True, text=True, timeout=120,
    )
    assert fp.returncode == 0 and fp.stdout.strip() == "True", fp.stderr[-2000:]
    ls = subprocess.run([nb, "list", "reports"], cwd=empty, env=env, capture_output=True, text=True, timeout=120)
    assert ls.returncode == 0, ls.stderr
    assert "summary" in ls.stdout and "built-in" in ls.stdout and "paper" in ls.stdout
    rep = subprocess.run([nb, "report", "summary", "--quick", "--results", str(tmp_path / "results")], cwd=empty, env=env, capture_output=True, text=True, timeout=900)
    assert rep.returncode == 0, rep.stderr[-2000:]
    index = empty / "reports" / "summary-quick" / "index.md"
    assert index.is_file()
    assert f"northbench {northbench.__version__}" in index.read_text(encoding="utf-8")


def test_a_users_own_specs_are_found_first_and_list_says_whose(tmp_path):
    (tmp_path / "reports").mkdir()
    (tmp_path / "reports" / "summary.toml").write_text((ROOT / "reports" / "summary.toml").read_text(encoding="utf-8").replace('title = "', 'title = "Mine: ', 1), encoding="utf-8")
    (tmp_path / "reports" / "mine.toml").write_text((ROOT / "reports" / "smoke.toml").read_text(encoding="utf-8"), encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "-m", "northbench", "list", "all"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    rows = {line.split()[0]: line.split()[1] for line in r.stdout.splitlines() if line.startswith("  ") and len(line.split()) == 3 and line.split()[1] in ("yours", "built-in")}
    assert rows["summary"] == "yours" and rows["mine"] == "yours"  # the user's summary hides the built-in one
    assert rows["paper"] == "built-in" and rows["smoke"] == "built-in"
    reports = r.stdout.split("reports (")[1].split("campaigns (")[0]
    campaigns = r.stdout.split("campaigns (")[1]
    assert "mine" in campaigns and "mine" not in reports and "paper" in reports and "paper" not in campaigns
    from northbench.compare import specs

    cwd = os.getcwd()
    try:
        os.chdir(tmp_path)
        assert specs.find("summary").path == tmp_path / "reports" / "summary.toml"
        assert specs.find("paper").origin == "built-in"
        assert specs.find("nosuch") is None
    finally:
        os.chdir(cwd)
