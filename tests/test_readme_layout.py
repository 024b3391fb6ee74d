"""The README's layout matches the tree; docstrings cite files that are in the repository."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Top-level directories that are not the project's (caches, virtualenvs, build output).
NOT_PROJECT = {".git", ".venv", ".venv-ci", "build", "results", ".hypothesis", ".pytest_cache", ".ruff_cache",
               ".mypy_cache"}


def layout_section(readme: str) -> str:
    """The text of README's "### Layout" sub-section."""
    match = re.search(r"^### Layout\n(.*?)(?=^#{2,3} )", readme + "\n## end", flags=re.S | re.M)
    assert match, "README.md has no '### Layout' section"
    return match.group(1)


def listed_paths(section: str) -> set[str]:
    """Backticked repository paths of ``section`` (``av_mpc_env/road.py``, ``configs/agents/``)."""
    quoted = re.findall(r"`([^`\s]+)`", section)
    return {q.rstrip("/") for q in quoted if "/" in q or q.endswith((".py", ".md"))}


def project_dirs() -> set[str]:
    """Top-level directories and package directories of the tracked tree."""
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    dirs = {Path(f).parts[0] for f in tracked if len(Path(f).parts) > 1}
    packages = {str(Path(f).parent) for f in tracked if f.endswith("__init__.py")}
    return (dirs | packages) - NOT_PROJECT


def test_listed_paths_exist() -> None:
    paths = listed_paths(layout_section((ROOT / "README.md").read_text(encoding="utf-8")))
    assert len(paths) > 20, paths
    missing = sorted(p for p in paths if not (ROOT / p).exists())
    assert not missing, f"README '### Layout' lists paths that do not exist: {missing}"


def test_every_package_and_top_level_directory_is_listed() -> None:
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    paths = listed_paths(layout_section((ROOT / "README.md").read_text(encoding="utf-8")))
    unlisted = sorted(d for d in project_dirs() if d not in paths)
    assert not unlisted, f"README '### Layout' does not list: {unlisted}"


def test_layout_parser_sees_a_missing_path() -> None:
    section = layout_section("### Layout\n`av_mpc_env/road.py`, `agents/nope.py` and `configs/`\n### Next\n`x/y`")
    assert listed_paths(section) == {"av_mpc_env/road.py", "agents/nope.py", "configs"}


@pytest.mark.parametrize("package", ["av_mpc_env", "agents"])
def test_docstrings_cite_files_in_the_repository(package) -> None:
    """``docs/...`` and ``configs/...`` paths named in the package's code exist (and none in ``spec/`` or
    ``shared/``, which are not part of the project)."""
    cited = set()
    for path in (ROOT / package).rglob("*.py"):
        cited |= {(m, path.name) for m in re.findall(r"\b((?:docs|configs|spec|shared)/[\w./-]+\.(?:md|yaml|py))", path.read_text())}
    missing = sorted((m, f) for m, f in cited if not (ROOT / m).exists() and "<" not in m)
    assert not missing, f"cited but not in the repository: {missing}"
