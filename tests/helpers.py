"""Shared helpers of the test-suite: run an episode with a policy callable."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import av_mpc_env  # noqa: F401  (registers the scenarios)


def run_policy(
    env: gym.Env, policy: Callable[[Any], np.ndarray], seed: int = 0, max_steps: int = 10_000
) -> tuple[dict[str, Any], list[Any]]:
    """Run one episode; returns (final info, observations)."""
    obs, info = env.reset(seed=seed)
    observations = [obs]
    for _ in range(max_steps):
        obs, _, terminated, truncated, info = env.step(policy(obs))
        observations.append(obs)
        if terminated or truncated:
            return info, observations
    raise AssertionError("episode did not end")


def cc_policy(env: gym.Env, decel_mps2: float = -0.981) -> Callable[[Any], np.ndarray]:
    """The speed-shaping paper's CC alone, ignoring other vehicles: cruise, then brake at
    ``decel_mps2`` so as to stop the front bumper at the stop line (an ideal-actuator plan)."""
    base = env.unwrapped

    def policy(obs: Any) -> np.ndarray:
        ego = base.vehicle
        remaining = base.cfg.stop_line.x_m - (ego.position[0] + ego.LENGTH / 2)
        accel = 0.0
        if remaining <= ego.speed**2 / (2 * abs(decel_mps2)) + 0.5 * ego.speed * 0.5:
            accel = -ego.speed**2 / (2 * max(remaining, 0.1)) if ego.speed > 0.05 else -0.5
        return base.action_scale.to_action(accel, 0.0)

    return policy


def run_agent(env: gym.Env, agent: Any, seed: int = 0) -> tuple[dict[str, Any], list[Any]]:
    """Run one episode of an Agent (reset with the env's spaces and reset info).

    Checks every action is float32 and in the action space; returns (final info, observations).
    """
    obs, info = env.reset(seed=seed)
    agent.reset(env.observation_space, env.action_space, info)
    observations = [obs]
    while True:
        action = agent.act(obs)
        assert action.dtype == np.float32 and env.action_space.contains(action), action
        obs, _, terminated, truncated, info = env.step(action)
        observations.append(obs)
        if terminated or truncated:
            return info, observations


def count_extractions(monkeypatch: Any) -> dict[str, int]:
    """Count the QP-map extractions (:meth:`AffineQPData._extract`) from here on: ``{"n": k}``."""
    from agents.qp.data import AffineQPData

    extractions = {"n": 0}
    orig_extract = AffineQPData._extract

    def counting_extract(self: AffineQPData) -> None:
        extractions["n"] += 1
        orig_extract(self)

    monkeypatch.setattr(AffineQPData, "_extract", counting_extract)
    return extractions
