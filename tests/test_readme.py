"""The README tells the truth: its plug-in example passes the conformance kit, its test command is CI's."""

import re
from pathlib import Path

import pytest

from northbench.estimators.checks import check_estimator

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def _python_blocks():
    return re.findall(r"```python\n(.*?)```", README, flags=re.S)


def test_readme_plugin_example_passes_the_kit():
    ns: dict = {}
    exec(compile(_python_blocks()[0], "README.md", "exec"), ns)
    est = ns["WindowedCompass"]()
    result = check_estimator(est)
    assert result["check_accuracy_and_honesty_rotating"].startswith("expected failure")
    assert all(v == "passed" for k, v in result.items() if k != "check_accuracy_and_honesty_rotating")


def test_readme_parametrize_snippet_runs():
    ns: dict = {}
    exec(compile(_python_blocks()[0], "README.md", "exec"), ns)
    exec(compile(_python_blocks()[1], "README.md", "exec"), ns)
    assert isinstance(ns["test_conformance"], object) and hasattr(ns["test_conformance"], "pytestmark")


def test_ci_runs_the_readme_test_command():
    blocks = re.findall(r"```\n(.*?)```", README, flags=re.S)
    test_cmd = next(b.strip() for b in blocks if "pytest" in b)
    ci = (ROOT / ".ci" / "run").read_text()
    assert test_cmd in ci, "the README's test command must be what .ci/run runs"


@pytest.mark.parametrize("section", ["## Two commands on a fresh machine", "## Align your own log", "## Live: align a running IMU", "## Writing an estimator plug-in"])
def test_readme_sections(section):
    assert section in README


def test_every_design_citation_in_the_code_names_a_section_that_exists():
    design = (ROOT / "docs" / "design.md").read_text()
    sections = {m.strip() for m in re.findall(r"^#+ (.+)$", design, flags=re.M)}
    cited = []
    for p in [*ROOT.glob("scenarios/*.py"), *ROOT.glob("estimators/*.py"), *ROOT.glob("compare/**/*.py"), *ROOT.glob("tests/*.py")]:
        text = p.read_text()
        assert "DESIGN" + ".md" not in text, f"{p.relative_to(ROOT)} cites a design brief that is not part of the project"
        cited += [(p.name, s) for s in re.findall(r'docs/design\.md, "([^"]+)"', text)]
    assert cited
    missing = [c for c in cited if c[1] not in sections]
    assert not missing, missing
