"""The results folders behind the README's tables (docs/results/) stay readable and resumable
with the current code: a report rebuilds them byte for byte, and every saved config is the one
the current code resolves (else ``--resume`` refuses the folder)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from agents.evaluation.cli import main, resolved_configs
from agents.evaluation.experiment import load_experiment
from agents.evaluation.results import ResultsDir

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


def test_report_rebuilds_a_published_folder_byte_for_byte(tmp_path: Path) -> None:
    copy = tmp_path / "am-actuator"
    shutil.copytree(ROOT / "docs" / "results" / "am-actuator", copy)
    assert main(["report", str(copy), "--no-figures"]) == 0
    for name in ("report.md", "summary.json"):
        assert (copy / name).read_bytes() == (ROOT / "docs" / "results" / "am-actuator" / name).read_bytes(), name
