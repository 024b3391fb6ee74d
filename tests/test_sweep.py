"""Sweeps in experiments: cells, row columns, paired seeds, resume, executors, bad sweeps."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import pytest
import yaml

from agents.evaluation.cli import main
from agents.evaluation.experiment import load_experiment
from agents.evaluation.runner import TIMING_COLUMNS, run_episode, tasks_of
from agents.evaluation.sweep import override_at
from av_mpc_env.config import ConfigError

TAU = "sweep.env.ego.actuator.tau_s"
DECEL = "sweep.env.vehicles.0.timeline.0.accel_mps2"


def _write(tmp_path: Path, sweep: dict, **extra) -> Path:
    exp = {"name": "sw", "scenarios": ["leader-braking"], "randomized": True,
           "agents": ["idm", {"agent": "idm-follower", "label": "follower"}], "episodes": 2, "sweep": sweep, **extra}
    path = tmp_path / "sw.yaml"
    path.write_text(yaml.safe_dump(exp), encoding="utf-8")
    return path


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "episodes.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _deterministic(rows: list[dict[str, str]]) -> list[tuple]:
    return [tuple(v for k, v in r.items() if k not in TIMING_COLUMNS) for r in rows]


def test_override_at_copies_a_list_with_one_element_changed() -> None:
    base = {"vehicles": [{"x_m": 1.0, "timeline": [{"t_s": 5.0, "accel_mps2": -6.0}]}, {"x_m": 2.0}]}
    out = override_at(base, "vehicles.0.timeline.0.accel_mps2", -8.0)
    assert out == {"vehicles": [{"x_m": 1.0, "timeline": [{"t_s": 5.0, "accel_mps2": -8.0}]}, {"x_m": 2.0}]}
    assert base["vehicles"][0]["timeline"][0]["accel_mps2"] == -6.0  # base untouched
    assert override_at({}, "ego.actuator.tau_s", 0.3) == {"ego": {"actuator": {"tau_s": 0.3}}}


def test_cells_pair_seeds_and_fix_a_randomized_key(tmp_path: Path) -> None:
    headway = "agent[follower].time_headway_s"
    agents = [{"agent": "idm", "cells": {headway: [1.0]}}, {"agent": "idm-follower", "label": "follower"}]
    exp = load_experiment(_write(tmp_path, {"env.ego.actuator.tau_s": [0.25, 1.0],
                                            "env.vehicles.0.timeline.0.accel_mps2": [-3.0],
                                            headway: [1.0, 2.0]}, agents=agents))
    tasks = tasks_of(exp)
    assert len(tasks) == 2 * (2 + 1) * 2  # tau x (follower's 2 headway cells + idm's 1) x 2 seeds
    assert {t.seed for t in tasks} == {0, 1}
    assert len({t.key for t in tasks}) == len(tasks)
    first = tasks[0]
    assert first.env_config["ego"]["actuator"]["tau_s"] == 0.25
    # the swept leader deceleration is no longer drawn; the other ranges still are
    keys = [r["key"] for r in first.env_config["randomization"]]
    assert "vehicles.0.timeline.0.accel_mps2" not in keys and "vehicles.0.x_m" in keys
    # agent[label] changes only that agent; the idm tasks keep their config
    assert {t.agent.config.get("time_headway_s") for t in tasks if t.agent.name == "follower"} == {1.0, 2.0}
    assert all(t.agent.config == {} for t in tasks if t.agent.name == "idm")


def test_swept_value_reaches_the_episode(tmp_path: Path) -> None:
    exp = load_experiment(_write(tmp_path, {"env.vehicles.0.timeline.0.accel_mps2": [-2.0, -6.0]}))
    by_decel = {t.sweep[0][1]: run_episode(t).row for t in tasks_of(exp) if t.seed == 0 and t.agent.name == "idm"}
    assert by_decel[-2.0]["max_abs_accel"] < by_decel[-6.0]["max_abs_accel"]  # a gentler leader, gentler braking
    assert by_decel[-2.0][DECEL] == -2.0


def test_rows_carry_the_cell_and_match_across_executors_and_resume(tmp_path: Path, capsys) -> None:
    path = _write(tmp_path, {"env.ego.actuator.tau_s": [0.25, 1.0]})
    seq, proc = tmp_path / "seq", tmp_path / "proc"
    assert main(["evaluate", "--experiment", str(path), "--out", str(seq), "--no-figures"]) == 0
    assert "8 episodes: 1 scenario(s) x 2 sweep cells x 2 agent(s) x 2 seed(s)" in capsys.readouterr().out
    rows = _rows(seq)
    assert list(rows[0])[4] == TAU
    assert [(r["agent"], r[TAU], r["seed"]) for r in rows[:4]] == [
        ("idm", "0.25", "0"), ("idm", "0.25", "1"), ("follower", "0.25", "0"), ("follower", "0.25", "1")]
    assert rows[0]["rms_jerk"] != rows[4]["rms_jerk"]  # same seed, other tau: another episode
    assert main(["evaluate", "--experiment", str(path), "--out", str(proc), "--workers", "2", "--quiet",
                 "--no-figures"]) == 0
    assert _deterministic(_rows(proc)) == _deterministic(rows)
    # resume: drop the last cell's rows, complete the run, get the same file
    with open(seq / "episodes.csv", newline="") as fh:
        lines = fh.readlines()
    (seq / "episodes.csv").write_text("".join(lines[:5]), encoding="utf-8")
    assert main(["evaluate", "--experiment", str(path), "--out", str(seq), "--resume", "--no-figures"]) == 0
    assert "4 already done, 4 to run" in capsys.readouterr().out
    assert _deterministic(_rows(seq)) == _deterministic(rows)


@pytest.mark.parametrize(
    ("sweep", "message"),
    [
        ({"env.ego.actuator.tau_x": [0.5]}, "unknown key(s) 'tau_x'"),
        ({"env.ego.actuator.tau_s": []}, "sweep.env.ego.actuator.tau_s: empty list"),
        ({"env.ego.actuator.tau_s": [0.5, -1.0]}, "env.ego.actuator.tau_s = -1.0 (scenario leader-braking)"),
        ({"agent.nope_s": [1.0]}, "(agent idm): idm / idm-follower config: unknown key(s) 'nope_s'"),
        ({"agent[nobody].x": [1]}, "no agent labelled 'nobody'"),
        ({"env.vehicles.4.x_m": [1.0]}, "vehicles.4: index out of range"),
        ({"tau_s": [0.5]}, "a sweep key is env.<path>, agent.<path> or agent[<label>].<path>"),
        # two cells of one episode: equal as numbers (repr differs), or one key overwriting another
        ({"env.ego.actuator.tau_s": [1, 0.5, 1.0]}, "sweep.env.ego.actuator.tau_s: 1 and 1.0 in [1, 0.5, 1.0] are "
                                                    "the same value (one cell twice); give each value once"),
        ({"env.ego.actuator": [{"tau_s": 0.5}], "env.ego.actuator.tau_s": [0.25, 1.0]},
         "sweep.env.ego.actuator.tau_s: sets what sweep.env.ego.actuator also sets"),
        ({"agent.time_headway_s": [1.0, 2.0], "agent[follower].time_headway_s": [1.5]},
         "sweep.agent[follower].time_headway_s: sets what sweep.agent.time_headway_s also sets"),
    ],
)
def test_bad_sweep_is_one_line_before_any_episode(tmp_path: Path, capsys, sweep: dict, message: str) -> None:
    out = tmp_path / "run"
    assert main(["evaluate", "--experiment", str(_write(tmp_path, sweep)), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not out.exists()


def test_a_key_in_sweep_and_in_scenario_sweeps_is_refused(tmp_path: Path, capsys) -> None:
    """Both built cells, and every cell ran the scenario_sweeps value under the sweep's labels."""
    path = _write(tmp_path, {"env.ego.actuator.tau_s": [0.25, 1.0]},
                  scenario_sweeps={"leader-braking": {"env.ego.actuator.tau_s": [0.5]}})
    with pytest.raises(ConfigError, match=r"scenario_sweeps\.leader-braking\.env\.ego\.actuator\.tau_s: also swept in "
                                          r"sweep: \(\[0\.25, 1\.0\]\).*remove it from sweep:"):
        load_experiment(path)
    out = tmp_path / "run"
    assert main(["evaluate", "--experiment", str(path), "--out", str(out), "--quiet"]) == 2
    assert "\n" not in capsys.readouterr().err.strip() and not out.exists()
    other = _write(tmp_path, {"env.ego.actuator.tau_s": [0.25, 1.0]},  # another key per scenario is fine
                   scenario_sweeps={"leader-braking": {"env.ego.actuator.dead_time_s": [0.0, 0.1]}})
    assert len(tasks_of(load_experiment(other))) == 2 * 2 * 2 * 2


def test_agent_env_overrides_only_that_agents_episodes(tmp_path: Path, capsys) -> None:
    path = _write(tmp_path, {"env.ego.actuator.tau_s": [0.25]},
                  agents=["idm", {"agent": "idm", "label": "idm-v", "env": {"action": {"mode": "velocity"}}}])
    tasks = tasks_of(load_experiment(path))
    modes = {t.agent.name: t.env_config.get("action", {}).get("mode") for t in tasks}
    assert modes == {"idm": None, "idm-v": "velocity"}
    assert all(t.env_config["ego"]["actuator"]["tau_s"] == 0.25 for t in tasks)
    bad = _write(tmp_path, {}, agents=[{"agent": "idm", "env": {"action": {"mode": "warp"}}}])
    assert main(["evaluate", "--experiment", str(bad), "--out", str(tmp_path / "bad"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "env of agent idm" in err and "'warp' is not allowed" in err and "\n" not in err


@pytest.mark.parametrize(("name", "n_tasks"), [("lag-robustness", 6280), ("lag-robustness-acceptance", 640), ("ood-scenarios", 3480)])
def test_shipped_sweep_experiments_expand_and_validate(name: str, n_tasks: int) -> None:
    from agents.evaluation.sweep import validate_tasks

    tasks = tasks_of(load_experiment(name))
    assert len(tasks) == n_tasks
    validate_tasks(tasks)  # every cell's env config (and the AM agents' velocity mode) is valid
    assert all(t.sweep for t in tasks)


def test_python_api_rejects_a_bad_sweep_before_any_episode(tmp_path: Path) -> None:
    from agents.evaluation.api import run_experiment
    from av_mpc_env.config import ConfigError

    with pytest.raises(ConfigError, match=r"tau_s = -1.0 \(scenario leader-braking\)"):
        run_experiment(_write(tmp_path, {"env.ego.actuator.tau_s": [0.25, -1.0]}))


def test_agent_cells_restrict_an_agent_to_its_cells(tmp_path: Path, capsys) -> None:
    agents = ["idm", {"agent": "idm-follower", "label": "follower", "cells": {"env.ego.actuator.tau_s": [1.0]}}]
    path = _write(tmp_path, {"env.ego.actuator.tau_s": [0.25, 1.0]}, agents=agents)
    tasks = tasks_of(load_experiment(path))
    cells = {(t.agent.name, t.sweep[0][1]) for t in tasks}
    assert cells == {("idm", 0.25), ("idm", 1.0), ("follower", 1.0)}
    assert len(tasks) == 3 * 2
    for bad, message in [({"env.ego.actuator.tau_s": [0.5]}, "agents.follower.cells.env.ego.actuator.tau_s: [0.5] not among"),
                         ({"env.ego.actuator.dead_time_s": [0.0]}, "not a swept key of this agent's scenarios"),
                         ({"env.ego.actuator.tau_s": []}, "a non-empty list")]:
        agents[1]["cells"] = bad  # type: ignore[index]
        path = _write(tmp_path, {"env.ego.actuator.tau_s": [0.25, 1.0]}, agents=agents)
        assert main(["evaluate", "--experiment", str(path), "--out", str(tmp_path / "bad"), "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err
    assert not (tmp_path / "bad").exists()


def test_paired_differences_pair_the_same_seed_in_the_same_cell() -> None:
    from agents.evaluation.report import paired_differences

    def row(agent: str, tau: float, jerk: float) -> dict:
        return {"scenario": "cut-in", "agent": agent, "seed": 0, TAU: tau, "rms_jerk": jerk}

    rows = [row("ref", 0.25, 1.0), row("ref", 1.0, 5.0), row("other", 0.25, 2.0), row("other", 1.0, 9.0)]
    d = paired_differences(rows, "ref", metrics=("rms_jerk",))["cut-in"]["other"]["rms_jerk"]
    assert d["n"] == 2 and d["mean"] == pytest.approx((1.0 + 4.0) / 2)


@pytest.mark.parametrize(("env", "cells", "message"), [
    ({"ego": {"actuator": {"tau_s": 0.3}}}, {},
     r"sets ego\.actuator\.tau_s = 0\.3, but sweep key env\.ego\.actuator\.tau_s runs it at \[0\.25, 1\.0\] "
     r"\(scenario leader-braking\).*Remove it from the agent's env \(the cells set it\)$"),
    ({"ego": {"actuator": {"tau_s": 1.0}}}, {},  # one of the swept values: cells: can keep the agent to it
     r"sets ego\.actuator\.tau_s = 1\.0, .*or run the agent only in the cells of its value "
     r"\(cells: \{env\.ego\.actuator\.tau_s: \[1\.0\]\}\)$"),
    ({"ego": {"actuator": {"tau_s": 1.0}}}, {"env.ego.actuator.tau_s": [0.25, 1.0]}, r"sets ego\.actuator\.tau_s = 1\.0"),
    ({"vehicles": [{"x_m": 30.0}]}, {},  # a list replaces vehicles.0.x_m whatever its values
     r"sets vehicles = \[\{'x_m': 30\.0\}\], but sweep key env\.vehicles\.0\.x_m runs it at \[25\.0\]"),
    ({"randomization": [{"key": "ego.actuator.tau_s", "low": 0.2, "high": 0.4}]}, {},
     r"draws ego\.actuator\.tau_s \(randomization\), but sweep key env\.ego\.actuator\.tau_s runs it at"),
])
def test_agent_env_setting_a_swept_key_is_refused(tmp_path: Path, capsys, env: dict, cells: dict, message: str) -> None:
    """The agent's env is merged after the cell's: its value ran in every cell while the rows
    said 0.25 / 1.0 (or, with the leader's x swept, the agent's vehicles list replaced it)."""
    sweep = {"env.ego.actuator.tau_s": [0.25, 1.0], "env.vehicles.0.x_m": [25.0]}
    path = _write(tmp_path, sweep, agents=["idm", {"agent": "idm", "label": "idm-own", "env": env, "cells": cells}])
    with pytest.raises(ConfigError, match=r"^agents\.idm-own\.env: " + message):
        load_experiment(path)
    out = tmp_path / "run"
    assert main(["evaluate", "--experiment", str(path), "--out", str(out), "--quiet"]) == 2
    assert "\n" not in capsys.readouterr().err.strip() and not out.exists()


def test_agent_env_at_the_value_of_the_cells_it_runs_is_accepted(tmp_path: Path) -> None:
    """The rule of an RL agent's training env (with_training_envs): no cell it runs changes it."""
    agents = ["idm", {"agent": "idm", "label": "idm-own", "env": {"ego": {"actuator": {"tau_s": 1.0}}},
                      "cells": {"env.ego.actuator.tau_s": [1.0]}}]
    tasks = tasks_of(load_experiment(_write(tmp_path, {"env.ego.actuator.tau_s": [0.25, 1.0]}, agents=agents)))
    assert {(t.agent.name, t.sweep[0][1]) for t in tasks} == {("idm", 0.25), ("idm", 1.0), ("idm-own", 1.0)}


def test_a_list_valued_key_is_swept(tmp_path: Path, capsys) -> None:
    """Sweeping accel-limit pairs failed with "TypeError: unhashable type: 'list'" at load
    (and override_at took the list for one to index into)."""
    limits = "sweep.env.ego.actuator.accel_limits_mps2"
    agents = ["idm", {"agent": "idm-follower", "label": "follower",
                      "cells": {"env.ego.actuator.accel_limits_mps2": [[-6.0, 4.0]]}}]
    path = _write(tmp_path, {"env.ego.actuator.accel_limits_mps2": [[-3, 2], [-6.0, 4.0]]}, agents=agents, episodes=1)
    tasks = tasks_of(load_experiment(path))
    assert [(t.agent.name, t.env_config["ego"]["actuator"]["accel_limits_mps2"]) for t in tasks] == [
        ("idm", [-3, 2]), ("idm", [-6.0, 4.0]), ("follower", [-6.0, 4.0])]
    out = tmp_path / "run"
    assert main(["evaluate", "--experiment", str(path), "--out", str(out), "--quiet", "--no-figures"]) == 0
    rows = _rows(out)
    assert [r[limits] for r in rows] == ["[-3, 2]", "[-6.0, 4.0]", "[-6.0, 4.0]"]
    assert rows[0]["max_abs_accel"] != rows[1]["max_abs_accel"]  # the limits reached the episodes
    assert main(["evaluate", "--experiment", str(path), "--out", str(out), "--resume", "--no-figures"]) == 0
    assert "3 already done, 0 to run" in capsys.readouterr().out  # the cells' text reads back as the same cells
    agents[1]["cells"] = {"env.ego.actuator.accel_limits_mps2": [[-6.0, 5.0]]}  # type: ignore[index]
    with pytest.raises(ConfigError, match=r"\[\[-6\.0, 5\.0\]\] not among the sweep's values \[\[-3, 2\], \[-6\.0, 4\.0\]\]"):
        load_experiment(_write(tmp_path, {"env.ego.actuator.accel_limits_mps2": [[-3, 2], [-6.0, 4.0]]}, agents=agents))


@pytest.mark.parametrize(("agent", "sweep", "message"), [
    ("pd", {"env.action.mode": ["acceleration", "velocity"]},
     r"agent pd on leader-braking, sweep cell env\.action\.mode = 'velocity': action\.mode 'velocity', but pd commands "
     r"acceleration; give pd only the cells it can drive \(cells: \{env\.action\.mode: \[\.\.\.\]\}\)"),
    ("idm", {"env.ego.actuator.tau_s": [0.5], "env.observation.type": ["kinematics"]},
     r"agent idm on leader-braking, sweep cell env\.ego\.actuator\.tau_s = 0\.5, env\.observation\.type = 'kinematics': "
     r"env observation\.type 'kinematics' would be replaced by the agent's own \('scene'.*do not sweep "
     r"env\.observation\.type$"),
])
def test_sweep_cells_get_the_agent_env_checks_before_the_folder(tmp_path: Path, capsys, agent: str, sweep: dict,
                                                                 message: str) -> None:
    """Only the scenario's base config was checked: pd ran the velocity cell (every episode
    failed), and idm drove on its own observation in a cell labelled kinematics."""
    out = tmp_path / "run"
    path = _write(tmp_path, sweep, agents=[agent], episodes=1)
    assert main(["evaluate", "--experiment", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert re.search(message, err) and "\n" not in err, err
    assert not out.exists()


def test_an_agent_kept_out_of_the_cells_it_cannot_drive_runs(tmp_path: Path) -> None:
    """The per-cell check honours an agent's cells: (the fix its message suggests)."""
    from agents.evaluation.cli import resolved_configs

    agents = ["idm", {"agent": "pd", "cells": {"env.action.mode": ["acceleration"]}}]
    exp = load_experiment(_write(tmp_path, {"env.action.mode": ["acceleration", "velocity"]}, agents=agents, episodes=1))
    resolved_configs(exp)  # runs check_agent_env for every agent: accepted
    assert {(t.agent.name, t.env_config["action"]["mode"]) for t in tasks_of(exp)} == {
        ("idm", "acceleration"), ("idm", "velocity"), ("pd", "acceleration")}


def test_the_episode_count_line_has_the_factors_of_what_runs(tmp_path: Path, capsys) -> None:
    """A part of the run (--only-agent / --only-scenario) printed its own total with the whole
    experiment's factors ("40 episodes: 2 scenario(s) x 20 sweep cells x 4 agent(s) x 1 seed(s)")."""
    from agents.evaluation.sweep import episode_count

    path = _write(tmp_path, {"env.ego.actuator.tau_s": [0.25, 1.0]}, scenarios=["leader-braking", "cut-in"], episodes=1)
    out = tmp_path / "run"
    assert main(["evaluate", "--experiment", str(path), "--out", str(out), "--only-agent", "idm",
                 "--only-scenario", "leader-braking", "--no-figures"]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == "2 episodes: 1 scenario(s) x 2 sweep cells x 1 agent(s) x 1 seed(s)"
    assert printed[1] == "only idm on leader-braking: 2 of the experiment's 8 episodes"
    # where the factors multiply to more, "at most" says why
    once = load_experiment(_write(tmp_path, {"env.ego.actuator.tau_s": [0.25, 1.0]}, scenarios=["cut-in"],
                                  randomized=False, agents=["idm"], episodes=3))
    assert episode_count(once, tasks_of(once)) == ("2 episodes: 1 scenario(s) x 2 sweep cells x 1 agent(s) x 3 seed(s) "
                                                   "at most (a scenario that does not depend on the seed runs once)")
    fewer = load_experiment(_write(tmp_path, {"env.ego.actuator.tau_s": [0.25, 1.0]}, episodes=1, agents=[
        "idm", {"agent": "idm", "label": "slow", "cells": {"env.ego.actuator.tau_s": [1.0]}}]))
    assert episode_count(fewer, tasks_of(fewer), 1) == (
        "3 episodes: 1 scenario(s) x 2 sweep cells x 2 agent(s) x 1 seed(s) at most (some agents run on fewer "
        "scenarios or cells); 1 already done, 2 to run")


def test_an_agent_an_agent_axis_does_not_change_is_kept_to_one_value(tmp_path: Path) -> None:
    """idm ran the same episodes once per value of agent[follower].time_headway_s, and the report
    pooled the copies (n = 4 from 2 distinct episodes, intervals too narrow)."""
    with pytest.raises(ConfigError, match=r"sweep agent\[follower\]\.time_headway_s: agent idm does not change along "
                                          r"it and would run the same episodes once per value \(2 copies pooled as "
                                          r"samples\); keep it to one value: \{agent: idm, label: idm, cells: "
                                          r"\{agent\[follower\]\.time_headway_s: \[1\.0\]\}\}"):
        load_experiment(_write(tmp_path, {"agent[follower].time_headway_s": [1.0, 2.0]}))
