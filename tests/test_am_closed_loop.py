"""am-mpc drives the AM paper's scenarios to the end: no collision, never off the road."""

from __future__ import annotations

import gymnasium as gym
import pytest

import av_mpc_env  # noqa: F401  (registers the scenarios)
from agents import make_agent
from tests.helpers import run_agent

VELOCITY_MODE = {"action": {"mode": "velocity"}, "ego": {"actuator": {"model": "first_order", "tau_s": 0.5}}}


@pytest.mark.parametrize("mode", ["acceleration", "velocity"])
@pytest.mark.parametrize("scenario", ["lane-change", "rear-approach", "leader-braking", "overtaking"])
def test_am_mpc_completes_the_default_scenario(scenario: str, mode: str) -> None:
    config = {"observation": {"type": "scene"}, **(VELOCITY_MODE if mode == "velocity" else {})}
    env = gym.make(f"av_mpc_env/{scenario}-v0", config=config)
    agent = make_agent("am-mpc", {"actuator": {"model": "first_order", "tau_s": 0.5}})
    info, _ = run_agent(env, agent, seed=0)
    m = info["episode_metrics"]
    assert m["collision"] == 0.0 and m["off_road"] == 0.0
    assert env.unwrapped.decision_steps == env.unwrapped.cfg.max_decisions  # ran to the end
    assert agent.stats().fallbacks == 0
