"""Vehicles in the loop: lag, no reversing, scripted lane changes, collisions."""

from __future__ import annotations

import itertools
import math

import gymnasium as gym
import numpy as np
import pytest

import av_mpc_env
from tests.helpers import run_policy


def _make(scenario: str = "leader-braking", **config) -> gym.Env:
    return gym.make(av_mpc_env.env_id(scenario), config=config)


@pytest.mark.parametrize("tau", [0.3, 0.5, 1.0])
def test_lag_is_in_the_loop(tau: float) -> None:
    """After a step command the ego's realised acceleration follows tau within 5 %."""
    env = _make(ego={"actuator": {"model": "first_order", "tau_s": tau}}, vehicles=[], randomization=[])
    env.reset(seed=0)
    ego = env.unwrapped.vehicle
    action = env.unwrapped.action_scale.to_action(-2.0, 0.0)
    steps = int(round(tau * 10))  # decision steps of 0.1 s
    for _ in range(steps):
        env.step(action)
    expected = -2.0 * (1 - math.exp(-steps * 0.1 / tau))
    assert ego.accel_mps2 == pytest.approx(expected, rel=0.05)


def test_no_vehicle_reverses_when_braking_to_a_stop() -> None:
    env = _make(vehicles=[{"lane": 1, "x_m": 30.0, "speed_mps": 5.0, "timeline": [{"t_s": 0.0, "accel_mps2": -6.0}]}],
                observation={"type": "scene"})
    brake = env.unwrapped.action_scale.to_action(-6.0, 0.0)
    info, observations = run_policy(env, lambda obs: brake)
    speeds = [o["ego"][3] for o in observations] + [o["vehicles"][0][4] for o in observations]
    assert min(speeds) == 0.0
    assert all(s >= 0.0 for s in speeds)
    assert info["episode_metrics"]["distance_m"] > 0.0
    xs = [o["ego"][0] for o in observations]
    assert all(b >= a for a, b in itertools.pairwise(xs))  # never moves backwards


def test_scripted_cut_in_completes_its_lane_change() -> None:
    env = gym.make("av_mpc_env/cut-in-v0", config={"observation": {"type": "scene"}})
    base = env.unwrapped
    hold = base.action_scale.to_action(0.0, 0.0)
    env.reset(seed=0)
    cut_in = base.road.vehicles[1]
    while base.time_s < 16.0:
        env.step(hold if base.time_s < 9 else base.action_scale.to_action(-6.0, 0.0))
    assert base.road.lane_of(cut_in.position[1]) == 0
    assert abs(cut_in.position[1]) < 0.2  # centred in the ego lane
    assert abs(cut_in.heading) < 0.02


def test_collision_is_detected_and_reported() -> None:
    env = _make()  # leader brakes to 8 m/s, the ego keeps full throttle
    go = env.unwrapped.action_scale.to_action(4.0, 0.0)
    info, _ = run_policy(env, lambda obs: go)
    assert info["crashed"] is True
    m = info["episode_metrics"]
    assert m["collision"] == 1.0
    assert m["min_front_gap_m"] <= 0.05
    assert env.unwrapped.decision_steps < env.unwrapped.cfg.max_decisions  # terminated early


def test_leaving_the_road_is_reported_and_ends_the_episode() -> None:
    env = gym.make("av_mpc_env/cut-in-v0")
    steer_right = env.unwrapped.action_scale.to_action(0.0, -0.2)  # towards y < 0: off the road
    info, _ = run_policy(env, lambda obs: steer_right)
    m = info["episode_metrics"]
    assert m["off_road"] == 1.0 and m["collision"] == 0.0
    assert env.unwrapped.decision_steps < env.unwrapped.cfg.max_decisions  # terminated early
    env = gym.make("av_mpc_env/cut-in-v0")
    hold = env.unwrapped.action_scale.to_action(0.0, 0.0)
    assert run_policy(env, lambda obs: hold)[0]["episode_metrics"]["off_road"] == 0.0


def test_ego_state_is_readable_on_the_vehicle_and_in_the_scene() -> None:
    env = _make(observation={"type": "scene"})
    env.reset(seed=0)
    obs, *_ = env.step(env.unwrapped.action_scale.to_action(1.0, 0.0))
    ego = env.unwrapped.vehicle
    view = av_mpc_env.SceneView(obs)
    assert view.ego("accel_mps2") == pytest.approx(ego.accel_mps2)
    assert view.ego("accel_command_mps2") == pytest.approx(ego.actuator.command) == pytest.approx(1.0)
    assert 0.0 < ego.actuator.accel_mps2 < 1.0  # lagging behind the command
    assert np.isfinite(view.ego("yaw_rate_radps"))


def test_background_traffic_is_lagged_idm_and_never_reverses() -> None:
    from av_mpc_env.vehicles import LaggedIDMVehicle

    env = _make(traffic={"count": 6, "x_range_m": [-80.0, 250.0], "actuator": {"model": "first_order", "tau_s": 0.4}},
                observation={"type": "scene"})
    env.reset(seed=1)
    traffic = [v for v in env.unwrapped.road.vehicles if isinstance(v, LaggedIDMVehicle)]
    assert len(traffic) == 6
    assert all(v.actuator.config.tau_s == 0.4 for v in traffic)
    hold = env.unwrapped.action_scale.to_action(0.0, 0.0)
    for _ in range(60):
        _obs, *_ , _info = env.step(hold)
        assert all(v.speed >= 0.0 for v in env.unwrapped.road.vehicles)
    assert any(abs(v.accel_mps2) > 0.0 for v in traffic)  # they are driving, not parked


def test_a_brake_held_at_standstill_delays_the_move_off_by_the_lag() -> None:
    """Pins the documented behaviour (no anti-windup, which would change published episodes):
    standing still, the actuator state keeps the brake command while the realised
    acceleration is 0, and +2 m/s^2 after -6 moves the car tau ln((2 + 6) / 2) later."""
    env = _make(vehicles=[], randomization=[], event_time_from=None, duration_s=20.0)
    env.reset(seed=0)
    base, ego = env.unwrapped, env.unwrapped.vehicle
    brake, go = base.action_scale.to_action(-6.0, 0.0), base.action_scale.to_action(2.0, 0.0)
    while ego.speed > 0.0:
        env.step(brake)
    for _ in range(10):  # 1 s standing with the brake on
        env.step(brake)
    assert ego.speed == 0.0 and ego.accel_mps2 == 0.0
    assert ego.actuator.accel_mps2 == pytest.approx(-6.0, abs=1e-3)  # the state kept the brake
    t0 = base.time_s
    while ego.speed == 0.0:
        env.step(go)
    trace = base.episode_trace()
    first_move_s = trace["t_s"][np.argmax((trace["t_s"] > t0) & (trace["speed_mps"] > 0.0))] - t0
    tau = ego.actuator.config.tau_s
    expected = tau * math.log((2.0 + 6.0) / 2.0)  # 0.69 s at tau 0.5 s
    assert expected - 1e-9 <= first_move_s < expected + 1.0 / base.cfg.simulation_frequency
