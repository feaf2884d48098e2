"""``.ci/run`` (the README's second command) never touches the user's environment, and what the
commands generate is git-ignored."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _commands(text: str) -> list[str]:
    return [ln.split("#", 1)[0] for ln in text.splitlines() if ln.split("#", 1)[0].strip()]


def test_ci_run_builds_and_removes_only_its_own_environments() -> None:
    code = "\n".join(_commands((ROOT / ".ci" / "run").read_text()))
    # every environment it makes, installs into, runs or deletes lives under .ci/
    assigned = dict(re.findall(r"^(\w+)=(\S+)$", code, flags=re.M))
    assert assigned["venv"] == ".ci/venv" and assigned["ray"] == ".ci/venv-ray"
    assert not re.search(r"(^|[\s\"'/])\.venv", code)  # the README's .venv is never named
    assert not re.search(r"\.venv-ray", code)
    for line in code.splitlines():
        if "rm -rf" in line:
            assert line.split("rm -rf", 1)[1].split() == ['"$venv"', '"$ray"']
    # the suite it runs is the README's test command
    assert '"$venv/bin/python" -m pytest -q' in code


def test_generated_folders_are_ignored() -> None:
    ignored = set(_commands((ROOT / ".gitignore").read_text()))
    ignored = {ln.strip() for ln in ignored}
    for path in (".venv/", ".venv-ray/", ".ci/venv/", ".ci/venv-ray/", "out/", "runs/*",
                 "__pycache__/", ".pytest_cache/", ".hypothesis/", "*.egg-info/"):
        assert path in ignored, path
    # cobot train's runs are ignored but for the benchmark table's (docs/rl_runs.json)
    assert "!runs/benchmark/" in ignored
