"""ScenarioRoad: lane geometry, gaps, perception, stop light and clock; the event time from config."""

from __future__ import annotations

import math
import re

import gymnasium as gym
import numpy as np
import pytest
from highway_env.vehicle.kinematics import Vehicle

import av_mpc_env
from av_mpc_env import ConfigError
from av_mpc_env.env_config import RoadConfig, StopLineConfig
from av_mpc_env.road import ScenarioRoad

L = Vehicle.LENGTH  # 5 m


def _road(stop_line: StopLineConfig | None = None) -> ScenarioRoad:
    return ScenarioRoad(RoadConfig(lanes=3, lane_width_m=4.0), stop_line or StopLineConfig(), 50,
                        np.random.default_rng(0))


def _put(road: ScenarioRoad, x: float, y: float, speed: float = 10.0) -> Vehicle:
    v = Vehicle(road, np.array([x, y]), 0.0, speed)
    road.vehicles.append(v)
    return v


def test_lanes() -> None:
    road = _road()
    assert [road.lane_of(y) for y in (-3.0, 1.9, 2.1, 8.0, 20.0)] == [0, 0, 1, 2, 2]
    assert road.lane_center_y_m(2) == 8.0
    np.testing.assert_array_equal(road.lanes_table(), [[0.0, 4.0, 30.0], [4.0, 4.0, 30.0], [8.0, 4.0, 30.0]])
    assert road.network.get_closest_lane_index(np.array([0.0, 5.0])) == road.lane_index(1)
    ego = _put(road, 0.0, 0.0)
    assert not road.off_road(ego)
    ego.position[1] = -2.1
    assert road.off_road(ego)


def test_gaps_bumper_to_bumper_in_the_ego_lane() -> None:
    road = _road()
    ego = _put(road, 0.0, 0.0, speed=10.0)
    _put(road, 30.0, 0.0, speed=6.0)  # ahead, same lane
    _put(road, 12.0, 4.0)  # adjacent lane: not in the ego lane
    _put(road, -20.0, 2.5, speed=14.0)  # behind, its body reaches into the ego lane
    front, front_closing, rear, rear_closing = road.gaps(ego)
    assert (front, front_closing) == (30.0 - L, 4.0)
    assert (rear, rear_closing) == (20.0 - L, 4.0)
    assert math.isnan(_road().gaps(_put(_road(), 0.0, 0.0))[0])


def test_nearby_vehicles_nearest_first_within_range() -> None:
    road = _road()
    ego = _put(road, 0.0, 0.0)
    far, near, mid = _put(road, 100.0, 0.0), _put(road, -10.0, 4.0), _put(road, 40.0, 8.0)
    assert road.nearby_vehicles(ego, 150.0, 8) == [near, mid, far]
    assert road.nearby_vehicles(ego, 50.0, 8) == [near, mid]
    assert road.nearby_vehicles(ego, 150.0, 1) == [near]


def test_stop_light_follows_the_clock() -> None:
    road = _road(StopLineConfig(enabled=True, x_m=50.0, red=True, green_after_s=1.0))
    ego = _put(road, 50.0, 0.0, speed=0.0)
    assert road.light_red and road.red_stop_line_x_m == 50.0
    assert road.stop_line_overrun_m(ego) == L / 2
    for _ in range(50):
        road.step(0.02)
    assert road.sim_steps == 50 and road.time_s == 1.0
    assert not road.light_red and math.isnan(road.red_stop_line_x_m) and road.stop_line_overrun_m(ego) == 0.0


def test_event_time_from_config_follows_the_draw() -> None:
    env = gym.make(av_mpc_env.env_id("cut-in", randomized=True))
    for seed in (0, 1):
        env.reset(seed=seed)
        cfg = env.unwrapped.cfg
        assert env.unwrapped.recorder.event_time_s == cfg.vehicles[0].lane_changes[0].t_s != 11.0
    cfg = av_mpc_env.load_scenario_config("cut-in", {"vehicles": [], "randomization": [], "event_time_s": 3.0})
    assert cfg.event_start_s == 3.0  # no such vehicle: no event there, event_time_s
    assert av_mpc_env.load_scenario_config("stop-line").event_start_s == 25.0
    with pytest.raises(ConfigError, match=r"event_time_from: key 'vehicles.0.lane_chnges.0.t_s': 'lane_chnges' not"):
        av_mpc_env.load_scenario_config("cut-in", {"event_time_from": "vehicles.0.lane_chnges.0.t_s"})
    with pytest.raises(ConfigError, match="must name a time in seconds"):
        av_mpc_env.load_scenario_config("cut-in", {"event_time_from": "road"})


@pytest.mark.parametrize("key", ["vehicles.0.lane", "vehicles.0.x_m", "ego.actuator.tau_s"])
def test_event_time_from_must_name_a_time_of_the_episode(key) -> None:
    """A number was enough: ``vehicles.0.lane`` (lane 1) was read as an event at 1 s; also
    with no such vehicle (``vehicles: []``), where the key falls back to event_time_s."""
    with pytest.raises(ConfigError, match=rf"event_time_from: '{re.escape(key)}' is .*not a time of the episode; "
                                          "it must name a time in seconds, the field t_s"):
        av_mpc_env.load_scenario_config("cut-in", {"event_time_from": key})
    if key.startswith("vehicles"):
        with pytest.raises(ConfigError, match="not a time of the episode"):
            av_mpc_env.load_scenario_config("cut-in", {"event_time_from": key, "vehicles": [], "randomization": []})
    assert av_mpc_env.load_scenario_config("leader-braking").event_start_s == 5.0  # a segment's t_s
