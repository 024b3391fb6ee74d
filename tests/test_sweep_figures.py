"""Sweep tables and figures of `av-mpc report`: per-cell summary, heatmaps, degradation curves."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest
import yaml

from agents.evaluation.cli import main
from agents.evaluation.results import ResultsDir
from agents.evaluation.sweep_figures import _modelled_tau, cell_stats


@pytest.fixture(scope="module")
def sweep_run(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("sweepfig")
    exp = {"name": "sw", "scenarios": ["leader-braking"], "randomized": True, "agents": ["idm"], "episodes": 2,
           "sweep": {"env.ego.actuator.tau_s": [0.25, 1.0], "env.ego.actuator.dead_time_s": [0.0, 0.2]}}
    (tmp / "sw.yaml").write_text(yaml.safe_dump(exp), encoding="utf-8")
    out = tmp / "run"
    assert main(["evaluate", "--experiment", str(tmp / "sw.yaml"), "--out", str(out), "--quiet"]) == 0
    return out


def test_cell_summary_matches_the_rows(sweep_run: Path) -> None:
    with open(sweep_run / "sweep_summary.csv", newline="") as fh:
        cells = list(csv.DictReader(fh))
    assert len(cells) == 4 and {c["n"] for c in cells} == {"2"}
    rows = [r for r in ResultsDir(sweep_run).read_rows()
            if r["sweep.env.ego.actuator.tau_s"] == 1.0 and r["sweep.env.ego.actuator.dead_time_s"] == 0.2]
    cell = next(c for c in cells if c["sweep.env.ego.actuator.tau_s"] == "1.0"
                and c["sweep.env.ego.actuator.dead_time_s"] == "0.2")
    assert float(cell["rms_jerk"]) == pytest.approx(cell_stats(rows)["rms_jerk"])
    assert "## Sweep cells" in (sweep_run / "report.md").read_text(encoding="utf-8")


def test_heatmap_and_degradation_figures_are_written(sweep_run: Path) -> None:
    figures = sweep_run / "figures"
    assert (figures / "sweep_leader-braking_idm.png").stat().st_size > 10_000
    degradation = sorted(p.name for p in figures.glob("degradation_*.png"))
    assert degradation == sorted(["degradation_leader-braking_env.ego.actuator.dead_time_s_0.png",
                                  "degradation_leader-braking_env.ego.actuator.dead_time_s_0.2.png"])


def test_time_series_figure_per_sweep_cell(sweep_run: Path) -> None:
    """A sweep run draws the plotted seed's time series in every cell (it drew none: the
    figures looked for the traces outside the cells' folders)."""
    names = sorted(p.name for p in (sweep_run / "figures").glob("leader-braking_*seed*.png"))
    assert len(names) == 4 and all("tau_s" in n and n.endswith("_seed0.png") for n in names)
    report = (sweep_run / "report.md").read_text(encoding="utf-8")
    assert all(f"figures/{n}" in report for n in names)


def test_report_without_figures_keeps_linking_the_drawn_ones(sweep_run: Path, tmp_path: Path) -> None:
    """--no-figures redraws nothing and report.md keeps the links of the heatmaps and
    degradation curves still in figures/; a deleted one is not linked."""
    copy = tmp_path / "run"
    shutil.copytree(sweep_run, copy)
    drawn = {p.name: p.stat().st_mtime_ns for p in (copy / "figures").iterdir()}
    assert "sweep_leader-braking_idm.png" in drawn and len(drawn) == 3 + 4  # + a time series per cell
    assert main(["report", str(copy), "--no-figures"]) == 0
    assert (copy / "report.md").read_text(encoding="utf-8") == (sweep_run / "report.md").read_text(encoding="utf-8")
    assert {p.name: p.stat().st_mtime_ns for p in (copy / "figures").iterdir()} == drawn  # none redrawn
    (copy / "figures" / "sweep_leader-braking_idm.png").unlink()
    assert main(["report", str(copy), "--no-figures"]) == 0
    report = (copy / "report.md").read_text(encoding="utf-8")
    assert "figures/sweep_leader-braking_idm.png" not in report and report.count("](figures/degradation_") == 2


def test_modelled_tau_from_the_agent_config_or_the_scenario(tmp_path: Path) -> None:
    res = ResultsDir(tmp_path)
    (tmp_path / "config").mkdir()
    (tmp_path / "config" / "agent-mpc.yaml").write_text("actuator_tau_s: 0.4\n")
    (tmp_path / "config" / "agent-am.yaml").write_text("actuator: {model: first_order, tau_s: 0.8}\n")
    (tmp_path / "config" / "agent-am-none.yaml").write_text("actuator: {model: none, tau_s: 0.8}\n")
    (tmp_path / "config" / "scenario-cut-in.yaml").write_text("ego: {actuator: {tau_s: 0.6}}\n")
    assert _modelled_tau(res, "cut-in", "mpc", {}) == 0.4
    assert _modelled_tau(res, "cut-in", "am", {}) == 0.8
    assert _modelled_tau(res, "cut-in", "am-none", {}) == 0.6  # no lag model: the nominal lag
    assert _modelled_tau(res, "cut-in", "mpc", {"sweep.agent.actuator_tau_s": 1.0}) == 1.0
    assert _modelled_tau(res, "cut-in", "mpc", {"sweep.agent[other].actuator_tau_s": 1.0}) == 0.4
