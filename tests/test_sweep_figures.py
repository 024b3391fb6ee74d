"""Sweep tables and figures of `av-mpc report`: per-cell summary, heatmaps, degradation curves."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest
import yaml

from agents.evaluation.cli import main
from agents.evaluation.results import ResultsDir
from agents.evaluation.sweep_figures import _curves, _modelled_tau, cell_stats, summarize_cells, write_sweep_outputs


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
    assert _modelled_tau(res, "cut-in", "mpc", {"sweep.agent.actuator_tau_s": 0.0}) == 0.6  # 0: no lag model
    # two swept keys of one lag: the older actuator_tau_s wins, as in the agent (the figure took the first column)
    both = {"sweep.agent.actuator.tau_s": 0.9, "sweep.agent.actuator_tau_s": 0.7}
    assert _modelled_tau(res, "cut-in", "mpc", both) == 0.7
    assert _modelled_tau(res, "cut-in", "mpc", dict(reversed(both.items()))) == 0.7
    assert _modelled_tau(res, "cut-in", "am", {"sweep.agent.actuator.model": "none"}) == 0.6
    (tmp_path / "config" / "agent-ss0.yaml").write_text("actuator_tau_s: 0\nactuator: {model: first_order, tau_s: 0.5}\n")
    (tmp_path / "config" / "agent-ss-none.yaml").write_text("actuator_tau_s: 0.4\nactuator: {model: none}\n")
    assert _modelled_tau(res, "cut-in", "ss0", {}) == 0.6  # actuator_tau_s 0 is no lag (the figure said 0.5)
    assert _modelled_tau(res, "cut-in", "ss-none", {}) == 0.6  # model none: no lag, whatever actuator_tau_s
    # the same rule as the agent's own config (SpeedShapingConfig.actuator_model)
    from agents.evaluation.sweep_figures import _lag_model_s
    from agents.speed_shaping.config import SpeedShapingConfig
    from av_mpc_env.config import deep_merge, from_dict

    for cfg in ({"actuator_tau_s": 0.0}, {"actuator_tau_s": 0.4, "actuator": {"model": "none"}}, {"actuator_tau_s": 0.7},
                {"actuator": {"tau_s": 0.9}}, {"actuator": {"model": "identified", "tau_s": 0.3}}, {}):
        model = from_dict(SpeedShapingConfig, cfg, "x").actuator_model
        saved = deep_merge({"actuator": {"model": "first_order", "tau_s": 0.5}}, cfg)  # the shipped defaults
        assert _lag_model_s(saved) == (None if model.model == "none" else model.tau_s), cfg


def _rows(taus: list[tuple[float, float]]) -> list[dict]:
    """Synthetic rows of pd, one per (true tau, swept modelled tau) cell."""
    return [{"scenario": "cut-in", "agent": "pd", "sweep.env.ego.actuator.tau_s": true, "sweep.agent.actuator_tau_s": model,
             "collision": 0, "hard_accel_violations": 0, "accel_dev_rms": true + model, "rms_jerk": 1.0,
             "min_front_gap_m": 5.0} for true, model in taus]


@pytest.mark.parametrize("model", [(0.5, 1.0), (0.0, 0.5)])
def test_degradation_with_the_modelled_tau_swept(tmp_path: Path, capsys, model: tuple[float, float]) -> None:
    """Equal ratios (0.5/0.5, 1.0/1.0) made sorted() compare the cells' dicts (TypeError); a
    modelled tau of 0 divided by zero. Each modelled value is now its own curve, 0 against the
    scenario's nominal tau."""
    (tmp_path / "config").mkdir()
    (tmp_path / "config" / "scenario-cut-in.yaml").write_text("ego: {actuator: {tau_s: 0.5}}\n")
    res = ResultsDir(tmp_path)
    rows = _rows([(true, m) for true in (0.5, 1.0) for m in model])
    _, files = write_sweep_outputs(res, rows)
    assert [f.name for f in files if f.name.startswith("degradation")] == ["degradation_cut-in.png"]
    assert "warning" not in capsys.readouterr().err
    curves = _curves(res, "cut-in", summarize_cells(rows))
    zero = "pd, modelled tau 0 s (no lag model: vs the nominal)"
    assert list(curves) == ([zero, "pd, modelled tau 0.5 s"] if model[0] == 0 else
                            ["pd, modelled tau 0.5 s", "pd, modelled tau 1 s"])
    assert [x for x, _ in curves["pd, modelled tau 0.5 s"]] == [1.0, 2.0]
    if model[0] == 0:
        assert [x for x, _ in curves[zero]] == [1.0, 2.0]  # against the nominal 0.5 s


def test_a_figure_that_fails_is_a_warning_not_a_lost_report(sweep_run: Path, tmp_path: Path, capsys,
                                                             monkeypatch) -> None:
    """report.md, summary.json and the other figures are written; the failed figure is named,
    not linked, and its older file removed (--no-figures would link it)."""
    import agents.evaluation.sweep_figures as sweep_figures

    copy = tmp_path / "run"
    shutil.copytree(sweep_run, copy)
    (copy / "report.md").unlink()

    def broken(*args, **kwargs):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(sweep_figures, "_degradation_figure", broken)
    assert main(["report", str(copy)]) == 0
    err = capsys.readouterr().err
    assert ("warning: figures/degradation_leader-braking_env.ego.actuator.dead_time_s_0.png not drawn "
            "(ZeroDivisionError: float division by zero)") in err
    report = (copy / "report.md").read_text(encoding="utf-8")
    assert "](figures/degradation_" not in report and "figures/sweep_leader-braking_idm.png" in report
    assert not list((copy / "figures").glob("degradation_*.png"))


def test_readme_names_the_sweep_figures_as_they_are_drawn(sweep_run: Path) -> None:
    """README gave degradation_<scenario>_<other key>=<value>.png; the files are named
    _<key>_<value> with the value in its shortest form (0.0 -> 0)."""
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    template = "degradation_<scenario>_<key>_<value>.png"
    assert f"`figures/{template}`" in readme and "0.0 is `_0`" in readme
    names = {p.name for p in (sweep_run / "figures").glob("degradation_*.png")}
    key = "env.ego.actuator.dead_time_s"
    assert names == {template.replace("<scenario>", "leader-braking").replace("<key>", key).replace("<value>", v)
                     for v in ("0", "0.2")}
