"""RL agents over training seeds: the experiment expansion, the across-seed statistic, runs in parts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.stats import t as student_t

from agents.evaluation.cli import main, resolved_configs
from agents.evaluation.experiment import Experiment, load_experiment, select_agents, select_scenarios
from agents.evaluation.report import training_seed_summary
from agents.evaluation.runner import tasks_of
from av_mpc_env.config import ConfigError, from_dict, to_dict


def _exp(*agents: object, **extra: object) -> Experiment:
    return from_dict(Experiment, {"scenarios": ["cut-in", "leader-braking"], "randomized": True, "episodes": 2,
                                  "agents": list(agents), **extra}, where="x.yaml")


def test_training_seeds_expand_into_one_agent_per_seed():
    exp = _exp({"agent": "idm"}, {"agent": "sac", "label": "sac-long", "training_seeds": [2, 0],
                                  "scenarios": ["cut-in"], "config": {"device": "cpu"}})
    assert [a.name for a in exp.agents] == ["idm", "sac-long-seed2", "sac-long-seed0"]
    seeded = exp.agents[1:]
    assert [a.config for a in seeded] == [{"device": "cpu", "seed": 2}, {"device": "cpu", "seed": 0}]
    assert {a.group for a in seeded} == {"sac-long"} and all(a.scenarios == ("cut-in",) for a in seeded)
    assert exp.groups == {"sac-long": ("sac-long-seed2", "sac-long-seed0")}
    assert from_dict(Experiment, to_dict(exp)) == exp  # the saved experiment.yaml reads back the same
    tasks = tasks_of(exp)  # 2 seeds: idm on both scenarios, each sac seed on cut-in only
    assert len(tasks) == 2 * 2 + 2 * 2 and {t.agent.config["seed"] for t in tasks if t.agent.group} == {0, 2}
    dr = _exp({"agent": "ppo-dr", "training_seeds": [0, 1]})  # `seed` comes from ppo.yaml, not ppo-dr.yaml
    assert [a.name for a in dr.agents] == ["ppo-dr-seed0", "ppo-dr-seed1"]
    assert [a.config for a in dr.agents] == [{"seed": 0}, {"seed": 1}]


def test_shipped_rl_experiments_run_three_training_seeds_on_held_out_seeds():
    for name in ("rl-vs-mpc", "benchmark"):
        exp = load_experiment(name)
        assert exp.seed >= 100, name  # seeds 0-49 are the tuning seeds
        for algo in ("ppo", "sac"):
            assert exp.groups[algo] == tuple(f"{algo}-seed{k}" for k in range(3)), name


@pytest.mark.parametrize(("entry", "message"), [
    ({"agent": "idm", "training_seeds": [0]}, "'idm' has no training seed to choose"),
    ({"agent": "rl:models/x.zip", "training_seeds": [0]}, "has no training seed to choose"),
    ({"agent": "ppo", "training_seeds": [1, 1]}, "seeds must be unique"),
    ({"agent": "ppo", "training_seeds": [-1]}, "out of range"),
    ({"agent": "ppo", "training_seeds": [0], "config": {"seed": 3}}, "conflicts with training_seeds"),
    ({"agent": "ppo", "training_seeds": [0], "group": "g"}, "not both"),
])
def test_bad_training_seeds_name_the_key(entry, message):
    with pytest.raises(ConfigError, match=message) as info:
        _exp(entry)
    assert "x.yaml.agents[0].training_seeds" in str(info.value)


def test_a_group_must_not_be_an_agent_label():
    with pytest.raises(ConfigError, match="group 'ppo' is also an agent label"):
        _exp({"agent": "ppo", "training_seeds": [0, 1]}, {"agent": "pd", "label": "ppo"})


def test_across_seed_mean_and_t_interval_over_per_seed_means():
    rows = []
    rates = {"a0": [0, 0, 0, 0], "a1": [1, 0, 0, 0], "a2": [1, 1, 0, 0]}  # collision rates 0, .25, .5
    for k, (agent, crashes) in enumerate(rates.items()):
        rows += [{"scenario": "s", "agent": agent, "seed": e, "collision": float(c), "rms_jerk": k + 0.1 * e}
                 for e, c in enumerate(crashes)]
    rows += [{"scenario": "s2", "agent": "a0", "seed": 0, "collision": 0.0, "rms_jerk": 1.0}]
    out = training_seed_summary(rows, {"g": ["a0", "a1", "a2"]}, ("collision", "rms_jerk", "absent"))
    g = out["s"]["g"]
    assert g["n"] == 3 and g["agents"] == ["a0", "a1", "a2"] and "absent" not in g
    jerk = np.array([0.15, 1.15, 2.15])  # each training seed's mean over its 4 episodes
    assert g["rms_jerk"]["per_seed"] == pytest.approx(jerk)
    half = student_t.ppf(0.975, 2) * jerk.std(ddof=1) / np.sqrt(3)  # t(0.975, 2) = 4.303
    assert g["rms_jerk"]["mean"] == pytest.approx(1.15) and g["rms_jerk"]["ci95"] == pytest.approx(half)
    assert g["rms_jerk"]["ci95_low"] == pytest.approx(1.15 - half)
    c = g["collision"]
    assert c["per_seed"] == pytest.approx([0.0, 0.25, 0.5]) and c["ci95_low"] == 0.0  # clipped at 0
    assert c["ci95_high"] == pytest.approx(0.25 + student_t.ppf(0.975, 2) * 0.25 / np.sqrt(3))
    single = out["s2"]["g"]  # one training seed ran there: no interval
    assert single["n"] == 1 and single["rms_jerk"]["ci95"] is None


def test_the_across_seed_collision_interval_is_never_narrower_than_the_pooled_episodes_give():
    """Three training seeds without a collision in 100 episodes each: the t interval across
    them is [0, 0] (no variance), a certainty 300 episodes do not give; the reported interval
    contains the Wilson interval of the 300 episodes pooled. Where the seeds differ the t
    interval is the wider one and stays."""
    from agents.evaluation.report import wilson

    def group(crashes_per_seed: list[int]) -> dict:
        rows = [{"scenario": "s", "agent": f"a{k}", "seed": e, "collision": float(e < c)}
                for k, c in enumerate(crashes_per_seed) for e in range(100)]
        return training_seed_summary(rows, {"g": ["a0", "a1", "a2"]}, ("collision",))["s"]["g"]["collision"]

    none = group([0, 0, 0])
    assert none["mean"] == 0.0 and none["ci95_low"] == 0.0
    assert none["ci95_high"] == pytest.approx(wilson(0, 300)[1]) and none["ci95_high"] > 0.01  # 0.0126
    spread = group([0, 34, 0])  # PPO on cut-in: the seeds decide, t interval [0, 0.60]
    assert spread["ci95_high"] == pytest.approx(34 / 300 + student_t.ppf(0.975, 2) * np.std([0, 0.34, 0], ddof=1) / np.sqrt(3))


def test_missing_models_of_every_training_seed_are_named(tmp_path: Path):
    models = tmp_path / "none"
    exp = _exp({"agent": "ppo", "training_seeds": [0, 1], "config": {"model_dir": str(models)}})
    with pytest.raises(FileNotFoundError, match=r"4 trained RL model\(s\)") as info:
        resolved_configs(exp)
    for k in (0, 1):
        for s in ("cut-in", "leader-braking"):
            assert f"av-mpc train --algo ppo --scenario {s} --seed {k} --out {models}" in str(info.value)
    resolved_configs(exp, run=())  # no RL agent in this part of the run: no model needed


def test_a_run_in_parts_fills_one_folder_and_reports_across_seeds(tmp_path: Path, capsys):
    """--only-agent runs part of the experiment into its folder; a hand-set group is pooled."""
    exp_file = tmp_path / "parts.yaml"
    models = tmp_path / "no-models"
    exp_file.write_text(yaml.safe_dump({
        "name": "parts", "scenarios": ["leader-braking"], "randomized": True, "episodes": 2, "seed": 100,
        "agents": [{"agent": "idm", "label": "idm-a", "group": "pool"},
                   {"agent": "idm-follower", "label": "idm-b", "group": "pool"},
                   {"agent": "sac", "training_seeds": [0], "config": {"model_dir": str(models)}}],
    }))
    out = tmp_path / "run"
    base = ["evaluate", "--experiment", str(exp_file), "--out", str(out), "--no-figures", "--quiet"]
    assert main([*base, "--only-agent", "pool"]) == 0  # the sac model is not needed for this part
    report = (out / "report.md").read_text()
    assert "INCOMPLETE: 4 of 6 episodes done" in report and "## Across training seeds" in report
    assert "n = 2: t = 12.71)" in report  # the t quantile of the seeds that ran, not of those declared
    summary = json.loads((out / "summary.json").read_text())
    pool = summary["training_seeds"]["leader-braking"]["pool"]
    assert pool["n"] == 2 and pool["agents"] == ["idm-a", "idm-b"]
    assert main([*base, "--only-agent", "sac", "--resume"]) == 2
    assert "av-mpc train --algo sac --scenario leader-braking --seed 0" in capsys.readouterr().err
    with pytest.raises(ConfigError, match=r"'nope' is not an agent of experiment 'parts'.*groups: pool, sac"):
        select_agents(load_experiment(exp_file), ["nope"])
    assert main([*base, "--only-agent", "idm-a", "--resume"]) == 0  # done already: rows kept, nothing rerun
    assert len((out / "episodes.csv").read_text().splitlines()) == 1 + 4
    with pytest.raises(ConfigError, match="'cut-in' is not a scenario of experiment 'parts'"):
        select_scenarios(load_experiment(exp_file), ["cut-in"])
    assert select_scenarios(load_experiment(exp_file), None) == ("leader-braking",)


def test_only_scenario_runs_that_scenario_of_the_experiment(tmp_path: Path):
    exp_file = tmp_path / "two.yaml"
    exp_file.write_text(yaml.safe_dump({"name": "two", "scenarios": ["leader-braking", "stop-line"], "agents": ["idm"]}))
    out = tmp_path / "run"
    assert main(["evaluate", "--experiment", str(exp_file), "--out", str(out), "--no-figures", "--quiet",
                 "--only-scenario", "stop-line"]) == 0
    rows = (out / "episodes.csv").read_text().splitlines()[1:]
    assert len(rows) == 1 and rows[0].startswith("stop-line,idm,")
    assert "INCOMPLETE: 1 of 2 episodes done" in (out / "report.md").read_text()
