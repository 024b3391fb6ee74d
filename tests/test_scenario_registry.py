"""Scenarios from YAML alone: register_scenario, YAML paths in experiments and on the CLI."""

from __future__ import annotations

import csv

import gymnasium as gym
import numpy as np
import pytest
import yaml

import av_mpc_env
import av_mpc_env.scenarios
from agents.evaluation.cli import main
from agents.evaluation.experiment import load_experiment
from agents.evaluation.runner import run_tasks, tasks_of
from av_mpc_env import ConfigError, register_scenario
from av_mpc_env.registry import scenario_entry

EXAMPLES = ("highway-merge", "double-cut-in")


def _short(name: str, **extra) -> dict:
    return {"scenario": name, "duration_s": 1.0, "road": {"lanes": 3}, "ego": {"lane": 2, "speed_mps": 15.0},
            "randomization": [{"key": "ego.speed_mps", "low": 10.0, "high": 20.0}], **extra}


def _drive(env: gym.Env, seed: int = 0) -> dict:
    env.reset(seed=seed)
    done = False
    while not done:
        _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        done = term or trunc
    return info


def test_register_mapping_gives_both_ids() -> None:
    name = register_scenario(_short("reg-mapping"))
    assert name == "reg-mapping" and name in av_mpc_env.scenario_names()
    env = gym.make("av_mpc_env/reg-mapping-v0")
    assert env.unwrapped.cfg.road.lanes == 3 and env.unwrapped.cfg.ego.lane == 2
    assert "episode_metrics" in _drive(env)
    rnd = gym.make("av_mpc_env/reg-mapping-randomized-v0")
    rnd.reset(seed=3)
    assert rnd.unwrapped.cfg.ego.speed_mps != 15.0


def test_register_file_name_from_stem_and_idempotent(tmp_path) -> None:
    data = _short("x")
    del data["scenario"]
    path = tmp_path / "reg-file.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    assert register_scenario(path) == "reg-file"
    assert register_scenario(str(path)) == "reg-file"  # same content: no error
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump({**data, "duration_s": 2.0}), encoding="utf-8")
    with pytest.raises(ConfigError, match="already registered"):
        register_scenario(other, "reg-file")


def test_a_name_whose_ids_are_taken_or_malformed_registers_nothing() -> None:
    """``cut-in-randomized`` was registered, but its id is cut-in's randomized one, which
    gym.make kept building; ``my merge`` failed in gymnasium after the name was taken, so a
    second call returned it with no id."""
    with pytest.raises(ConfigError, match=r"scenario name 'cut-in-randomized' needs the id "
                                          r"'av_mpc_env/cut-in-randomized-v0', which is already the randomized id of "
                                          r"scenario 'cut-in'"):
        register_scenario(_short("cut-in-randomized"))
    assert "cut-in-randomized" not in av_mpc_env.scenario_names()
    assert gym.spec("av_mpc_env/cut-in-randomized-v0").kwargs == {"scenario": "cut-in", "randomized": True}
    assert register_scenario(_short("reg-pair-randomized")) == "reg-pair-randomized"
    with pytest.raises(ConfigError, match=r"'reg-pair' needs the id 'av_mpc_env/reg-pair-randomized-v0', which is "
                                          r"already the id of scenario 'reg-pair-randomized'"):
        register_scenario(_short("reg-pair"))
    for _ in range(2):  # refused the second time too: nothing was left behind
        with pytest.raises(ConfigError, match=r"'my merge' gives the gymnasium id 'av_mpc_env/my merge-v0', which "
                                              "gymnasium cannot register"):
            register_scenario(_short("my merge"))
    assert "my merge" not in av_mpc_env.scenario_names() and "reg-pair" not in av_mpc_env.scenario_names()
    assert not [gid for gid in gym.registry if "my merge" in gid or gid.startswith("av_mpc_env/reg-pair-v0")]


def test_register_validates_now() -> None:
    with pytest.raises(ConfigError, match=r"ego\.speed_mps: -1\.0 is out of range"):
        register_scenario(_short("reg-bad", ego={"speed_mps": -1.0}))
    with pytest.raises(ConfigError, match="unknown key"):
        register_scenario(_short("reg-typo", duraton_s=3.0))
    assert "reg-bad" not in av_mpc_env.scenario_names()


@pytest.mark.parametrize("name", EXAMPLES)
def test_examples_run_from_yaml_alone(name) -> None:
    path = av_mpc_env.config_path("scenarios", "examples", f"{name}.yaml")
    assert register_scenario(str(path)) == name
    assert scenario_entry(name).entry_point.endswith("base:ScenarioEnv")  # no subclass
    env = gym.make(av_mpc_env.env_id(name, randomized=True), config={"duration_s": 1.0})
    assert _drive(env)["episode_metrics"]["collision"] == 0.0


def test_experiment_paths_relative_to_the_file_and_process_workers(tmp_path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "reg-exp.yaml").write_text(yaml.safe_dump(_short("reg-exp")), encoding="utf-8")
    exp_file = tmp_path / "exp.yaml"
    exp_file.write_text(yaml.safe_dump({"name": "t", "scenarios": ["sub/reg-exp.yaml", "cut-in"],
                                        "agents": ["idm"], "episodes": 1}), encoding="utf-8")
    exp = load_experiment(exp_file)
    assert exp.scenarios == ("reg-exp", "cut-in")
    assert exp.scenario_files == {"reg-exp": str((tmp_path / "sub" / "reg-exp.yaml").resolve())}
    tasks = [t for t in tasks_of(exp) if t.scenario == "reg-exp"]
    assert tasks[0].scenario_entry is not None  # spawned workers register it from the task
    results = list(run_tasks(tasks * 2, "process", 2))
    assert [r.row["scenario"] for r in results] == ["reg-exp", "reg-exp"]


def test_cli_scenario_path_and_unknown_name(tmp_path, capsys) -> None:
    path = tmp_path / "reg-cli.yaml"
    path.write_text(yaml.safe_dump(_short("reg-cli")), encoding="utf-8")
    out = tmp_path / "run"
    assert main(["evaluate", "--scenario", str(path), "--agent", "idm", "--episodes", "1", "--quiet",
                 "--no-figures", "--out", str(out)]) == 0
    with open(out / "episodes.csv", encoding="utf-8") as fh:
        assert [r["scenario"] for r in csv.DictReader(fh)] == ["reg-cli"]
    assert main(["evaluate", "--scenario", "my-merge", "--agent", "idm", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "unknown scenario 'my-merge'" in err and "path to a scenario YAML" in err
    assert not (tmp_path / "x").exists()



class _LongerEvent(av_mpc_env.scenarios.ScenarioEnv):
    """A subclass for custom behaviour (module-level so gymnasium can import it)."""


def test_builtins_are_their_yaml_alone_and_cls_is_checked() -> None:
    from av_mpc_env.registry import GENERIC_ENTRY_POINT

    assert {scenario_entry(s).entry_point for s in av_mpc_env.SCENARIO_NAMES} == {GENERIC_ENTRY_POINT}
    name = register_scenario(_short("reg-cls"), cls=_LongerEvent)
    assert type(gym.make(av_mpc_env.env_id(name)).unwrapped) is _LongerEvent
    with pytest.raises(ConfigError, match="expected a ScenarioEnv subclass"):
        register_scenario(_short("reg-cls-bad"), cls=dict)
