"""The Python API: run_experiment returns the CLI's rows as a pandas DataFrame."""

from __future__ import annotations

import csv

import pytest
import yaml

from agents.evaluation.api import run_experiment
from agents.evaluation.cli import main
from av_mpc_env.config import ConfigError


def test_run_experiment_matches_the_cli(tmp_path) -> None:
    df = run_experiment(scenarios=["examples/double-cut-in.yaml"], agents=["idm"], episodes=2, randomized=True,
                        traces=True)
    assert list(df["seed"]) == [0, 1] and set(df["scenario"]) == {"double-cut-in"}
    assert len(df.attrs["traces"][("double-cut-in", "idm", 1, "")]["t_s"]) > 1
    out = tmp_path / "run"
    assert main(["evaluate", "--scenario", "examples/double-cut-in.yaml", "--agent", "idm", "--episodes", "2",
                 "--randomized", "--quiet", "--no-figures", "--out", str(out)]) == 0
    with open(out / "episodes.csv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    for row, (_, rec) in zip(rows, df.iterrows()):
        assert float(row["min_front_gap_m"]) == rec["min_front_gap_m"]
        assert float(row["rms_jerk"]) == rec["rms_jerk"]


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"scenarios": ["stop-line"], "agents": []}, "agents: an empty list would run no agents"),
    ({"scenarios": [], "agents": ["idm"]}, "scenarios: an empty list would run no scenarios"),
    ({"agents": ["idm"], "episodes": 0}, "episodes: 0 is out of range; allowed range [1, 100000]"),
    ({"agents": ["idm"], "seed": -1}, "seed: -1 is out of range"),
    ({"agents": ["idm"], "randomized": "yes"}, "randomized: expected true or false, got 'yes'"),
    ({"agents": ["idm", "idm"]}, "agents: labels must be unique"),
    ({"scenarios": ["cut-in", "cut-in"], "agents": ["idm"]}, "scenarios: scenario names must be unique"),
])
def test_run_experiment_refuses_bad_arguments_naming_them(kwargs, message) -> None:
    """An empty list ran the experiment's own agents or scenarios without a word; errors named
    the CLI flags (--episodes) that a Python caller did not use."""
    with pytest.raises(ConfigError) as exc:
        run_experiment(**kwargs)
    assert str(exc.value).startswith(message), exc.value


def test_run_experiment_refuses_an_env_an_agent_cannot_drive_before_any_episode(tmp_path) -> None:
    """PD commands accelerations: a velocity-mode run is refused up front, as by the CLI (the
    API ran the episode, which failed at the agent's reset with another message)."""
    exp = {"name": "pd-velocity", "scenarios": ["cut-in"], "agents": ["pd"], "episodes": 1,
           "env": {"action": {"mode": "velocity"}}}
    path = tmp_path / "pd-velocity.yaml"
    path.write_text(yaml.safe_dump(exp), encoding="utf-8")
    with pytest.raises(ConfigError, match=r"agent pd on cut-in: action.mode 'velocity', but pd commands acceleration"):
        run_experiment(path)


def test_an_agent_registered_at_run_time_runs_in_process_workers() -> None:
    """Spawned workers know the built-in agents only: an agent registered by the script or
    notebook failed in every episode with "unknown agent" (sequential runs worked)."""
    from agents.base import _REGISTRY, register_agent

    register_agent("idm-runtime", "agents.baselines.follower:make_follower", "idm.yaml")  # idm's
    try:
        kwargs = {"scenarios": ["stop-line"], "agents": ["idm-runtime"], "episodes": 2, "randomized": True}
        serial = run_experiment(**kwargs)
        pooled = run_experiment(**kwargs, executor="process", workers=2)
        assert list(pooled["seed"]) == [0, 1] and list(pooled["rms_jerk"]) == list(serial["rms_jerk"])
    finally:
        _REGISTRY.pop("idm-runtime")


def test_an_agent_from_an_interactive_main_is_refused_for_workers(monkeypatch) -> None:
    """A factory in a notebook's __main__ cannot be imported by a worker: one clear error, up front."""
    import sys
    import types

    from agents.base import _REGISTRY, register_agent
    from agents.baselines.follower import make_follower

    notebook = types.ModuleType("__main__")  # no __file__: an interactive session
    setattr(notebook, "make_agent", make_follower)  # noqa: B010 - a notebook's function
    monkeypatch.setitem(sys.modules, "__main__", notebook)
    register_agent("nb-agent", "__main__:make_agent", "idm.yaml")
    try:
        with pytest.raises(ValueError, match=r"agent 'nb-agent' is registered with '__main__:make_agent' \(in __main__ of "
                                             r"an interactive session\), which process workers cannot import"):
            run_experiment(scenarios=["stop-line"], agents=["nb-agent"], episodes=2, randomized=True,
                           executor="process", workers=2)
    finally:
        _REGISTRY.pop("nb-agent")
