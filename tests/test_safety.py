"""The shared safety layer (agents/safety.py): full-authority, lane-keeping emergency brake."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from agents import make_agent
from agents.am_mpc.config import load_am_config
from agents.am_mpc.joint import SolveInfo
from agents.am_mpc.model import MotionModel, Obstacles
from agents.am_mpc.mpc import RecedingHorizonMPC
from agents.safety import EmergencyBrake, SafetyConfig
from av_mpc_env.action_scale import ActionScale
from av_mpc_env.scene import SceneView
from tests.am_instances import free_road_instance
from tests.toy_scenes import make_scene, toy_info, toy_spaces


def _scale(mode: str, lateral: bool = True) -> ActionScale:
    rng = (-6.0, 4.0) if mode == "acceleration" else (0.0, 30.0)
    return ActionScale(mode, rng, 0.785, lateral)


@pytest.mark.parametrize("mode", ["acceleration", "velocity"])
def test_emergency_brake_is_the_action_space_minimum_and_keeps_the_lane(mode):
    brake = EmergencyBrake(SafetyConfig())
    # ego 1 m left of its lane centre (lane 0 at y = 0), driving straight: steer back right
    view = SceneView(make_scene({"x_m": 0.0, "y_m": 1.0, "speed_mps": 10.0, "lane": 0.0}))
    action = brake.action(view, _scale(mode))
    assert action.dtype == np.float32 and action[0] == -1.0
    assert action[1] < 0.0  # towards y = 0
    assert brake.count == 1
    brake.reset()
    assert brake.count == 0


def test_emergency_brake_on_a_nan_observation_steers_straight():
    view = SceneView(make_scene({"x_m": 0.0, "y_m": np.nan, "speed_mps": np.nan, "lane": np.nan}))
    action = EmergencyBrake(SafetyConfig()).action(view, _scale("acceleration"))
    assert action.tolist() == [-1.0, 0.0]


def test_am_shifted_plan_that_now_collides_is_not_used():
    model = MotionModel(load_am_config({"actuator": {"model": "first_order"}}))
    mpc = RecedingHorizonMPC(model)
    assert mpc.plan(free_road_instance(model, v0=10.0))[1] == "solved"
    # the angular layer becomes infeasible (measured yaw rate 1.4 rad/s above the 0.5 bound,
    # theta_dd removes 0.1 rad/s per step) and a stopped car sits 6 m ahead in the lane:
    # the shifted plan (about 10 m/s) would run into it
    obs = Obstacles.empty(model.config.obstacles.max_count, model.N)
    x, present = obs.x.copy(), obs.present.copy()
    x[0], present[0] = 6.0, True
    obs = replace(obs, x=x, a=np.full_like(obs.a, 4.0), b=np.full_like(obs.b, 1.5), present=present)
    inst = replace(free_road_instance(model, v0=10.0, v_desired=0.0), theta_d0=1.4, obstacles=obs)
    _plan, source = mpc.plan(inst)
    assert source == "fallback_braking"
    assert mpc.counts["fallbacks_shifted_plan"] == 0 and mpc.counts["fallbacks_braking"] == 1


@pytest.mark.parametrize("enabled", [True, False])
def test_am_agent_replaces_the_braking_fallback_by_the_emergency_brake(enabled):
    agent = make_agent("am-mpc-no-actuator", {"safety": {"emergency_brake": enabled}})
    agent.reset(*toy_spaces(lateral=True), toy_info(lateral=True))
    obs = make_scene({"x_m": 0.0, "y_m": 0.0, "speed_mps": 10.0, "lane": 0.0}, desired_speed_mps=10.0)
    agent.mpc.solver.solve = lambda inst, guess: (guess, SolveInfo(ok=False, status="forced failure"))
    action = agent.act(obs)
    stats = agent.stats()
    if enabled:
        assert action[0] == -1.0 and stats.emergency_brakes == 1 and stats.fallbacks == 0
        assert stats.solver_failures == 1
    else:  # the braking plan within the limits (-3 m/s^2 = a_min / 2)
        assert action[0] == pytest.approx(-0.5, abs=0.01) and stats.emergency_brakes == 0
        assert stats.fallbacks == 1
