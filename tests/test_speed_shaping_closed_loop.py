"""Closed loop: the toy cut-in (no simulator) and the real ``av_mpc_env/cut-in-v0``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from agents import make_agent
from tests.helpers import run_agent
from tests.toy_scenes import ToyCutIn


@pytest.mark.parametrize("name", ["speed-shaping-mpc", "speed-shaping-mpc-constant-slack", "mpc-no-penalty"])
def test_toy_cut_in_stops_safely(name):
    agent = make_agent(name)
    metrics, _ = ToyCutIn().run(agent)
    assert metrics["collision"] == 0.0 and metrics["stop_line_overrun_m"] == 0.0
    assert metrics["min_front_gap_m"] > 4.0
    assert metrics["max_abs_accel"] <= 1.96 + 0.05  # the hard limit holds through the lag
    assert agent.stats().fallbacks == 0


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
    assert stats.solver_failures == 0 and stats.fallbacks == 0


def test_env_cut_in_tightened_limit_shows_infeasibility():
    """The paper's remark: without penalty and a_min = -0.981 the problem becomes infeasible."""
    _, stats = run_env("mpc-no-penalty", config={"mpc": {"a_min_mps2": -0.981}, "safety": {"emergency_brake": False}})
    assert stats.solver_failures > 0 and stats.fallbacks == stats.solver_failures


def _plan_tracking_error(tau_compensated_s: float) -> float:
    """RMS over the cut-in episode of (realised acceleration one decision later) minus (the
    planned acceleration at that time), with the env's tau = 0.5 s lag in the loop."""
    from agents.speed_shaping.actuation import plan_accel_at

    env = gym.make("av_mpc_env/cut-in-v0", config={"observation": {"type": "scene"}})
    agent = make_agent("speed-shaping-mpc", {"actuator_tau_s": tau_compensated_s})
    obs, info = env.reset(seed=0)
    agent.reset(env.observation_space, env.action_space, info)
    errors = []
    dt, dt_h = info["dt_s"], agent.cfg.mpc.dt_h
    while True:
        action = agent.act(obs)
        sol = agent.last_solution
        planned = plan_accel_at(float(sol.x[2, 0]), sol.u, dt_h, dt)[0] if sol.ok else None
        obs, _, terminated, truncated, info = env.step(action)
        if planned is not None and obs["ego"][3] > 0.5:  # moving: the plan is not clipped by the stop
            errors.append(obs["ego"][4] - planned)
        if terminated or truncated:
            return float(np.sqrt(np.mean(np.square(errors))))


def test_realised_acceleration_tracks_the_plan_through_the_lag():
    """The experiment of the actuator coupling: with the lag compensated, the env's realised
    acceleration one decision later equals the plan's; without it, it lags behind."""
    compensated = _plan_tracking_error(0.5)
    uncompensated = _plan_tracking_error(0.0)
    assert compensated < 1e-3  # m/s^2, RMS over the episode (exact inversion of the lag)
    assert uncompensated > 3 * compensated
