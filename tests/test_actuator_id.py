"""Actuator identification (agents/actuator_id.py): recover the env's tau and dead time, both modes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from agents import make_agent
from agents.actuator_id import StepResponse, fit_first_order, identify_actuator, simulate_first_order


@pytest.mark.parametrize("tau, dead", [(0.3, 0.0), (0.8, 0.2)])
def test_fit_recovers_a_synthetic_response(tau, dead):
    dt, k = 0.1, 80
    command = np.r_[np.full(10, 15.0), np.full(35, 15.5), np.full(35, 15.0)][:k]
    truth = StepResponse(np.arange(k + 1) * dt, np.zeros(k + 1), command)
    v = simulate_first_order(StepResponse(truth.t, np.full(k + 1, 15.0), command), tau, dead)
    fit = fit_first_order(StepResponse(truth.t, v, command))
    assert fit.tau_s == pytest.approx(tau, rel=0.02)
    assert fit.dead_time_s == pytest.approx(dead, abs=0.02)


@pytest.mark.parametrize("tau", [0.2, 0.5, 1.0])
def test_identify_recovers_the_env_tau(tau):
    pytest.importorskip("av_mpc_env.scenarios.base")
    config = {"ego": {"actuator": {"model": "first_order", "tau_s": tau}}}
    fit = identify_actuator("av_mpc_env/lane-change-v0", config)
    assert fit.tau_s == pytest.approx(tau, rel=0.10)
    assert fit.dead_time_s < 0.05


def test_identify_recovers_a_dead_time():
    config = {"ego": {"actuator": {"model": "first_order", "tau_s": 0.4, "dead_time_s": 0.2}}}
    fit = identify_actuator("av_mpc_env/leader-braking-v0", config)
    assert fit.tau_s == pytest.approx(0.4, rel=0.10)
    assert fit.dead_time_s == pytest.approx(0.2, abs=0.03)


@pytest.mark.parametrize("tau, dead", [(0.25, 0.0), (0.75, 0.3)])
def test_identify_in_acceleration_mode_on_a_randomized_id(tau, dead):
    """The speed-shaping agents' case: acceleration commands, realised acceleration measured;
    the -randomized id must not re-add the scenario's vehicles or ranges."""
    config = {"ego": {"actuator": {"model": "first_order", "tau_s": tau, "dead_time_s": dead}}}
    fit = identify_actuator("av_mpc_env/cut-in-randomized-v0", config, mode="acceleration")
    assert fit.tau_s == pytest.approx(tau, rel=0.05)
    assert fit.dead_time_s == pytest.approx(dead, abs=0.02)


def test_the_am_module_path_still_works():
    from agents.am_mpc import sysid

    assert sysid.identify_actuator is identify_actuator


def test_an_agent_identifies_the_drawn_lag_of_a_randomized_actuator():
    """With the ego's lag among the randomized ranges, the copy env used to drop the draw and
    the agent identified the nominal 0.5 s (reporting actuator_identified = 1)."""
    env = gym.make("av_mpc_env/leader-braking-randomized-v0", config={
        "observation": {"type": "scene"}, "randomization": [{"key": "ego.actuator.tau_s", "low": 0.1, "high": 1.0}]})
    agent = make_agent("am-mpc")
    for seed in (0, 1):
        _obs, info = env.reset(seed=seed)
        agent.reset(env.observation_space, env.action_space, info)
        drawn = env.unwrapped.cfg.ego.actuator.tau_s
        assert abs(drawn - 0.5) > 0.05  # seeds 0 and 1 draw 0.67 and 0.56 s
        assert agent.stats().actuator_tau_s == pytest.approx(drawn, abs=0.01)
    env.close()
