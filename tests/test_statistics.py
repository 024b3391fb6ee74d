"""Honest statistics: t intervals, paired differences, deterministic scenarios run once, run names."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents.evaluation.cli import main
from agents.evaluation.experiment import load_experiment, with_overrides
from agents.evaluation.report import (
    SUMMARY_METRICS,
    comparison_table,
    describe,
    paired_differences,
    paired_table,
    summarize,
    t_half_width,
    wilson,
)
from agents.evaluation.runner import tasks_of
from av_mpc_env.config import ConfigError


def test_t_interval_is_wider_than_the_normal_one_at_small_n():
    x = np.array([0.0, 1.0])
    # t(0.975, 1) = 12.706; s = 0.7071, sqrt(n) = 1.414
    assert t_half_width(x) == pytest.approx(12.706 * 0.70711 / 1.41421, rel=1e-3)
    big = np.arange(1000.0)
    assert t_half_width(big) == pytest.approx(1.962 * big.std(ddof=1) / np.sqrt(1000), rel=1e-3)
    assert describe([3.0])["ci95"] == 0.0 and describe([3.0])["n"] == 1


def test_paired_differences_use_only_common_seeds():
    rows = [{"scenario": "s", "agent": "ref", "seed": k, "rms_jerk": float(k)} for k in range(4)]
    rows += [{"scenario": "s", "agent": "b", "seed": k, "rms_jerk": k + 1.0 + 0.1 * (-1) ** k} for k in range(3)]
    d = paired_differences(rows, "ref", ("rms_jerk", "not_a_column"))["s"]["b"]
    assert set(d) == {"rms_jerk"}
    r = d["rms_jerk"]
    assert r["n"] == 3 and r["mean"] == pytest.approx((1.1 + 0.9 + 1.1) / 3)
    assert r["ci95_low"] < r["mean"] < r["ci95_high"]
    assert r["ci95"] == pytest.approx(t_half_width(np.array([1.1, 0.9, 1.1])))


def test_paired_collision_difference_has_an_interval_when_every_pair_agrees():
    """No collision of either agent in 20 seeds is no proof of a difference of exactly 0 (the
    t interval of 20 zero differences was [+0, +0]); the collision flag's paired difference is
    Newcombe's interval of two paired rates, from their Wilson intervals."""
    rows = [{"scenario": "s", "agent": a, "seed": k, "collision": c}
            for k in range(20) for a, c in (("ref", 0.0), ("same", 0.0), ("always", 1.0))]
    d = paired_differences(rows, "ref", ("collision",))["s"]
    upper = wilson(0, 20)[1]  # 0.161
    assert d["same"]["collision"] == pytest.approx({"n": 20, "mean": 0.0, "ci95": None,
                                                    "ci95_low": -upper, "ci95_high": upper})
    assert d["always"]["collision"] == pytest.approx({"n": 20, "mean": 1.0, "ci95": None,  # both rates' errors
                                                      "ci95_low": 1.0 - np.hypot(upper, upper), "ci95_high": 1.0})
    assert "| s | same | 20 | +0 [-0.161, +0.161] |" in paired_table({"s": d}, "ref")
    # Fagerland, Lydersen & Laake (2014), Stat. Med. 33:2850, Table VI: the pairs (1, 1, 7, 12)
    # (both, agent only, reference only, neither) give -0.286 (-0.507 to -0.026)
    counts = ((1.0, 1.0), 1), ((1.0, 0.0), 1), ((0.0, 1.0), 7), ((0.0, 0.0), 12)
    flags = [pair for pair, k in counts for _ in range(k)]
    rows = [{"scenario": "s", "agent": a, "seed": k, "collision": pair[i]}
            for k, pair in enumerate(flags) for i, a in enumerate(("b", "ref"))]
    c = paired_differences(rows, "ref", ("collision",))["s"]["b"]["collision"]
    assert (c["mean"], c["ci95_low"], c["ci95_high"]) == pytest.approx((-0.2857, -0.507, -0.026), abs=1e-3)


def test_a_table_cell_at_n_1_gives_its_value_once():
    """One episode has no interval and its p5 is its value: ``5.45 (n = 1)``, not ``5.45 (n = 1) (5.45)``."""
    rows = [{"scenario": "s", "agent": "one", "seed": 0, **dict.fromkeys(SUMMARY_METRICS, 0.0), "min_front_gap_m": 5.45}]
    rows += [{"scenario": "s", "agent": "two", "seed": k, **dict.fromkeys(SUMMARY_METRICS, 0.0), "min_front_gap_m": g}
             for k, g in enumerate((4.0, 6.0))]
    one, two = comparison_table(summarize(rows)).splitlines()[2:]
    assert "| 5.45 (n = 1) | 0.0000 (n = 1) |" in one and "(n = 1) (" not in one
    assert f"| 5.00 ± {t_half_width(np.array([4.0, 6.0])):.2f} (4.10) |" in two


def test_deterministic_scenario_runs_once_randomized_runs_every_seed():
    exp = with_overrides(load_experiment("paper-cut-in"), episodes=3)
    tasks = tasks_of(exp)
    assert len(tasks) == len(exp.agents) and {t.seed for t in tasks} == {0}
    randomized = with_overrides(exp, randomized=True)
    assert {t.seed for t in tasks_of(randomized)} == {0, 1, 2}
    # background traffic at random positions makes the seed matter again
    traffic = replace(with_overrides(load_experiment("paper-cut-in"), episodes=2), env={"traffic": {"count": 2}})
    assert traffic.seeds_for("cut-in") == range(0, 2)


def test_overridden_run_is_named_after_what_runs():
    base = load_experiment("paper-cut-in")
    exp = with_overrides(base, scenarios=["stop-line"], agents=["speed-shaping-mpc", "idm"])
    assert exp.name == "stop-line_speed-shaping-mpc+idm"
    assert "speed-shaping-mpc, idm on stop-line" in exp.description and "paper-cut-in" in exp.description
    assert "last column" not in exp.description
    assert with_overrides(base, episodes=5).name == "paper-cut-in"  # same experiment, more seeds
    with pytest.raises(ConfigError, match="reference"):
        with_overrides(base, reference="no-such-agent")


def test_cli_counts_a_repeated_deterministic_episode_once(tmp_path: Path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    args = ["evaluate", "--scenario", "leader-braking", "--agent", "idm", "--agent", "idm-follower",
            "--episodes", "3", "--no-figures"]
    assert main(args) == 0
    assert "runs once (n = 1)" in capsys.readouterr().err
    (out,) = (tmp_path / "results").iterdir()
    assert out.name.startswith("leader-braking_idm+idm-follower-")  # default folder: what ran
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 2
    assert summary["groups"]["leader-braking"]["idm"]["collision_rate"]["n"] == 1
    assert summary["reference"] == "idm"
    assert summary["paired"]["leader-braking"]["idm-follower"]["rms_jerk"]["n"] == 1
    report = (out / "report.md").read_text()
    assert report.startswith("# leader-braking_idm+idm-follower")
    assert "run once: n = 1" in report and "## Paired differences to idm" in report
    assert yaml.safe_load((out / "experiment.yaml").read_text())["name"] == "leader-braking_idm+idm-follower"


def test_missing_rl_models_stop_the_run_before_any_episode_with_one_command(tmp_path: Path, capsys):
    exp = tmp_path / "needs-models.yaml"
    models = tmp_path / "empty-models"
    exp.write_text(yaml.safe_dump({
        "name": "needs-models", "scenarios": ["cut-in", "leader-braking"], "randomized": True, "episodes": 1,
        "agents": ["idm", {"agent": "sac", "config": {"model_dir": str(models)}}],
    }))
    out = tmp_path / "run"
    assert main(["evaluate", "--experiment", str(exp), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "2 trained RL model(s) of this run are missing (no episode was run)" in err
    assert (f"av-mpc train --algo sac --scenario cut-in --seed 0 --out {models} && \\\n  "
            f"av-mpc train --algo sac --scenario leader-braking --seed 0 --out {models}") in err
    assert not (out / "episodes.csv").exists()


def test_every_shipped_experiment_resolves_or_names_the_models_to_train():
    from agents.evaluation.cli import resolved_configs
    from agents.evaluation.experiment import known_experiments

    for name in known_experiments():
        exp = load_experiment(name)
        try:
            resolved_configs(exp)
        except FileNotFoundError as exc:  # RL models not in the checkout: the command to make them
            assert "av-mpc train --algo" in str(exc), name
