"""Dead-time compensation of the speed-shaping MPC (agents/speed_shaping/actuation.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from agents import make_agent
from agents.speed_shaping.actuation import DeadTimePredictor, LagModel, resolve_lag
from agents.speed_shaping.config import SpeedShapingConfig
from av_mpc_env.actuators import ActuatorConfig, make_actuator
from av_mpc_env.config import from_dict

SIM_DT, DT = 0.02, 0.1


@pytest.mark.parametrize("tau, dead", [(0.5, 0.2), (0.25, 0.3), (1.0, 0.1)])
def test_prediction_matches_the_env_actuator(tau, dead):
    """Predicted (d, v, a) at t + dead time equals the env's actuator driven by the same commands."""
    act = make_actuator(ActuatorConfig(model="first_order", tau_s=tau, dead_time_s=dead), SIM_DT, "acceleration")
    act.reset(speed_mps=10.0)
    predictor = DeadTimePredictor(LagModel(tau, dead), DT)
    rng = np.random.default_rng(0)
    d = 0.0
    v = 10.0
    for _ in range(12):  # issue commands; the env integrates them per simulation step
        cmd = float(rng.uniform(-2.0, 1.5))
        predictor.push(cmd)
        for _ in range(round(DT / SIM_DT)):
            a = act.step(cmd, v)
            d, v = d + v * SIM_DT, v + a * SIM_DT
    d_pred, v_pred, a_pred = predictor.predict(v, act.accel_mps2)
    # continue the env with a new command: it acts only after the dead time
    d0 = d
    for _ in range(round(dead / SIM_DT)):
        a = act.step(9.9, v)  # a command that must not act yet
        d, v = d + v * SIM_DT, v + a * SIM_DT
    assert a_pred == pytest.approx(act.accel_mps2, abs=1e-9)
    # the env integrates speed and distance by forward Euler at 50 Hz; the prediction exactly
    assert v_pred == pytest.approx(v, abs=0.02)
    assert d_pred == pytest.approx(d - d0, abs=0.01)


def test_no_dead_time_predicts_the_measurement():
    assert DeadTimePredictor(LagModel(0.5, 0.0), DT).predict(3.0, -1.0) == (0.0, 3.0, -1.0)


def test_model_config_and_the_older_key():
    cfg = from_dict(SpeedShapingConfig, {"actuator": {"tau_s": 0.4, "dead_time_s": 0.2}}, "x")
    assert resolve_lag(cfg.actuator_model, cfg.sysid, {}) == LagModel(0.4, 0.2)
    old = from_dict(SpeedShapingConfig, {"actuator_tau_s": 0.0}, "x")
    assert resolve_lag(old.actuator_model, old.sysid, {}) == LagModel(0.0, 0.0)
    off = from_dict(SpeedShapingConfig, {"actuator": {"dead_time_s": 0.2, "compensate_dead_time": False}}, "x")
    assert resolve_lag(off.actuator_model, off.sysid, {}).dead_time_s == 0.0
    # identified without an env to copy: the configured values
    ident = from_dict(SpeedShapingConfig, {"actuator": {"model": "identified"}}, "x")
    assert resolve_lag(ident.actuator_model, ident.sysid, {}) == LagModel(0.5, 0.0, identified=False)


def _rms_jerk(agent_config: dict, dead_time_s: float) -> tuple[float, dict]:
    env = gym.make("av_mpc_env/cut-in-v0", config={"observation": {"type": "scene"},
                                                    "ego": {"actuator": {"dead_time_s": dead_time_s}}})
    agent = make_agent("speed-shaping-mpc", agent_config)
    obs, info = env.reset(seed=0)
    agent.reset(env.observation_space, env.action_space, info)
    while True:
        obs, _, terminated, truncated, info = env.step(agent.act(obs))
        if terminated or truncated:
            env.close()
            return info["episode_metrics"]["rms_jerk"], agent.stats()


def test_identified_dead_time_compensation_smooths_the_cut_in():
    """Dead time 0.2 s: the identified agent finds it; with the prediction its jerk stays near
    the no-delay value (0.25 m/s^3 on this seed), without it the jerk about doubles."""
    compensated, stats = _rms_jerk({"actuator": {"model": "identified"}}, 0.2)
    uncompensated, _ = _rms_jerk({"actuator": {"model": "identified", "compensate_dead_time": False}}, 0.2)
    assert stats.actuator_identified
    assert stats.actuator_dead_time_s == pytest.approx(0.2, abs=0.02)
    assert stats.actuator_tau_s == pytest.approx(0.5, rel=0.05)
    assert compensated < 0.7 * uncompensated
