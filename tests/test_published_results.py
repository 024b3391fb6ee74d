"""The results folders behind the README's tables (docs/results/) stay readable and resumable
with the current code: a report rebuilds them, every saved config is the one the current code
resolves (else ``--resume`` refuses the folder), and their episodes are the ones the current
code drives."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest

from agents.evaluation.cli import main, resolved_configs
from agents.evaluation.experiment import load_experiment
from agents.evaluation.results import ResultsDir, _row_key
from agents.evaluation.runner import run_episode, tasks_of
from agents.evaluation.sweep import fmt_value

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = sorted(p for p in (ROOT / "docs" / "results").iterdir() if (p / "experiment.yaml").exists())


def test_the_published_folders_are_there() -> None:
    assert {p.name for p in FOLDERS} >= {"am-actuator", "benchmark", "lag-robustness", "ood-scenarios"}


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda p: p.name)
def test_saved_configs_are_what_the_current_code_resolves(folder: Path) -> None:
    pytest.importorskip("stable_baselines3")  # the RL agents' configs need their factory
    exp = load_experiment(folder.name)
    res = ResultsDir(folder)
    for name, cfg in resolved_configs(exp).items():  # the check --resume makes (ValueError naming the key)
        res._check_saved_config(name, cfg)


def test_report_rebuilds_a_published_folder(tmp_path: Path) -> None:
    """report.md byte for byte; summary.json to 1e-12 relative (its unrounded statistics differ
    in the last digit between numpy / scipy releases: seen on Python 3.10 with numpy 2.2)."""
    published = ROOT / "docs" / "results" / "am-actuator"
    copy = tmp_path / "am-actuator"
    shutil.copytree(published, copy)
    assert main(["report", str(copy), "--no-figures"]) == 0
    assert (copy / "report.md").read_bytes() == (published / "report.md").read_bytes()
    _assert_close(json.loads((copy / "summary.json").read_text()), json.loads((published / "summary.json").read_text()))


def _assert_close(new: object, old: object, path: str = "summary") -> None:
    """``new == old`` with floats compared to 1e-12 relative (NaN equal to NaN)."""
    if isinstance(old, dict):
        assert isinstance(new, dict) and new.keys() == old.keys(), path
        for k in old:
            _assert_close(new[k], old[k], f"{path}.{k}")
    elif isinstance(old, list):
        assert isinstance(new, list) and len(new) == len(old), path
        for i, (a, b) in enumerate(zip(new, old)):
            _assert_close(a, b, f"{path}[{i}]")
    elif isinstance(old, float) and isinstance(new, float):
        assert math.isclose(new, old, rel_tol=1e-12) or (math.isnan(new) and math.isnan(old)), (path, new, old)
    else:
        assert new == old, (path, new, old)


#: agents whose closed loop is smooth in round-off (a last-bit difference of BLAS between CPUs
#: stays a last-bit difference in the row): the AM agents' episodes are chaotic in round-off
#: (README, QP backends) and the RL policies run torch kernels that differ between CPUs, so a
#: sample of theirs was checked by hand instead (docs/results/README.md).
_PORTABLE = ("idm", "pd", "mpc-no-penalty", "speed-shaping-mpc", "speed-shaping-mpc-constant-slack")
#: the timings (counters newer than a folder are absent from its rows, so not compared)
_NOT_COMPARED = ("step_time_ms_mean", "step_time_ms_p95", "step_time_ms_max")


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda p: p.name)
def test_published_episodes_are_what_the_current_code_drives(folder: Path) -> None:
    """One episode per portable agent of each folder (the middle one of its tasks) is rerun and
    must give the published row: numbers to 1e-9 relative (here they agree to the last digit; a
    change of behaviour moves them far more: a 1e-6 relative change of IDM's acceleration moved
    its row by ~1e-7), the rest exactly. If a change means to alter episodes, rerun the folder
    (docs/results/README.md has each command) and the README tables built on it."""
    exp = load_experiment(folder / "experiment.yaml")
    published = {_row_key(r): r for r in ResultsDir(folder)._read_raw()}
    by_agent: dict[str, list] = {}
    for task in tasks_of(exp):
        if task.agent.agent in _PORTABLE:
            by_agent.setdefault(task.agent.name, []).append(task)
    if not by_agent:
        pytest.skip(f"{folder.name} has only AM or RL agents (rerun by hand: docs/results/README.md)")
    for tasks in by_agent.values():
        task = tasks[len(tasks) // 2]
        row = run_episode(task).row
        old = published[task.key]
        changed = {c: (fmt_value(row[c]), old[c]) for c in old if c in row and c not in _NOT_COMPARED
                   and not _same_value(row[c], old[c])}
        assert not changed, f"{folder.name} {task.key}: (now, published) {changed}"


def _same_value(new: object, published: str) -> bool:
    """A row value against its CSV text: numbers to 1e-9 relative, anything else as text."""
    if isinstance(new, (int, float)) and not isinstance(new, bool):
        try:
            return math.isclose(float(new), float(published), rel_tol=1e-9, abs_tol=1e-12)
        except ValueError:
            return False
    return fmt_value(new) == published
