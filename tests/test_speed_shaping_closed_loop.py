"""Closed loop: the toy cut-in (no simulator) and the real ``av_mpc_env/cut-in-v0``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from agents import make_agent
from agents.speed_shaping.toy import ToyCutIn
from tests.helpers import run_agent


@pytest.mark.parametrize("name", ["speed-shaping-mpc", "speed-shaping-mpc-constant-slack", "mpc-no-penalty"])
def test_toy_cut_in_stops_safely(name):
    agent = make_agent(name)
    metrics, _ = ToyCutIn().run(agent)
    assert metrics["collision"] == 0.0 and metrics["stop_line_overrun_m"] == 0.0
    assert metrics["min_front_gap_m"] > 4.0
    assert metrics["max_abs_accel"] <= 1.96 + 0.05  # the hard limit holds through the lag
    assert agent.stats()["fallbacks"] == 0


def run_env(name: str, seed: int = 0, config: dict | None = None) -> tuple[dict, dict]:
    env = gym.make("av_mpc_env/cut-in-v0", config={"observation": {"type": "scene"}})
    agent = make_agent(name, config)
    info, _ = run_agent(env, agent, seed)
    env.close()
    return info["episode_metrics"], agent.stats()


def test_env_cut_in_multiple_slack_no_collision_no_overrun():
    metrics, stats = run_env("speed-shaping-mpc")
    assert not metrics["collision"]
    assert metrics["stop_line_overrun_m"] == 0.0
    assert metrics["min_front_gap_m"] > 4.0
    assert metrics["max_abs_accel"] <= 1.96 + 0.05
    assert stats["solver_failures"] == 0 and stats["fallbacks"] == 0


def test_env_cut_in_tightened_limit_shows_infeasibility():
    """The paper's remark: without penalty and a_min = -0.981 the problem becomes infeasible."""
    _, stats = run_env("mpc-no-penalty", config={"mpc": {"a_min_mps2": -0.981}})
    assert stats["solver_failures"] > 0 and stats["fallbacks"] == stats["solver_failures"]
