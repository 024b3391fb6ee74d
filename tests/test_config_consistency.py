"""Configs that would be silently dropped, clipped or bent are refused or honoured.

Each test is a defect found by using the envs from outside code: a value the config accepted
but the simulation changed (a speed above highway-env's cap, a half-step dead time rounded to
even), ignored (jerk limits of a model without them, edits of the render size after the first
frame) or read as something else (a partial actuator section switching model).
"""

from __future__ import annotations

import collections

import gymnasium as gym
import numpy as np
import pytest

import av_mpc_env
from av_mpc_env import ConfigError
from av_mpc_env.config import nearest_steps
from av_mpc_env.env_config import RandomRange
from av_mpc_env.registry import load_scenario_config


def _make(scenario: str = "leader-braking", **config) -> gym.Env:
    return gym.make(f"av_mpc_env/{scenario}-v0", config=config)


@pytest.mark.parametrize(
    ("config", "key"),
    [
        ({"ego": {"speed_mps": 55.0}}, r"ego\.speed_mps"),
        ({"road": {"speed_limit_mps": 45.0}}, r"road\.speed_limit_mps"),
        ({"action": {"speed_range_mps": [0.0, 60.0]}}, r"action\.speed_range_mps: 60\.0"),
        ({"task": {"desired_speed_mps": 150.0}}, r"task\.desired_speed_mps"),
    ],
)
def test_no_speed_above_the_vehicles_cap(config: dict, key: str) -> None:
    """highway-env clips every speed at 40 m/s: 55 m/s used to become 40 in one step (a
    -750 m/s^2 "deceleration" in the metrics)."""
    with pytest.raises(ConfigError, match=key + r".* out of range; allowed range \[[01]\.0, 40\.0\]"):
        _make(**config)


def test_nearest_steps_rounds_halves_up_despite_float_quotients() -> None:
    assert 0.15 / 0.1 < 1.5 and round(0.15 / 0.1) == 1  # what round() did
    assert nearest_steps(0.15, 0.1) == 2 and nearest_steps(0.25, 0.1) == 3
    assert nearest_steps(0.03, 0.02) == 2 and nearest_steps(0.01, 0.02) == 1
    assert [nearest_steps(d, 0.02) for d in (0.0, 0.1, 0.2, 0.3)] == [0, 5, 10, 15]
    assert nearest_steps(30.0, 0.1) == 300


def test_dead_time_and_duration_use_the_same_rounding() -> None:
    env = _make(simulation_frequency=10, policy_frequency=10, ego={"actuator": {"dead_time_s": 0.15}}, duration_s=1.25)
    env.reset(seed=0)
    assert env.unwrapped.vehicle.actuator.n_dead == 2
    assert env.unwrapped.cfg.max_decisions == 13
    with pytest.raises(ConfigError, match=r"duration_s: 0\.04 s rounds to 0 decision periods of 0\.1 s"):
        _make(duration_s=0.04)


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"ego": {"actuator": {"model": "ideal", "dead_time_s": 0.2}}}, r"ego\.actuator\.dead_time_s: 0\.2 has no effect with model 'ideal'"),
        ({"ego": {"actuator": {"model": "ideal", "tau_s": 0.3}}}, r"ego\.actuator\.tau_s: 0\.3 has no effect with model 'ideal'"),
        ({"action": {"mode": "velocity"}, "ego": {"actuator": {"jerk_limits_mps3": [-1.0, 1.0]}}},
         r"ego\.actuator\.jerk_limits_mps3: \[-1\.0, 1\.0\] has no effect with model 'first_order' in velocity mode"),
        ({"traffic": {"count": 1, "actuator": {"dead_time_s": 0.2}}}, r"traffic\.actuator\.dead_time_s: 0\.2 has no effect with model 'ideal'"),
        ({"traffic": {"count": 1, "actuator": {"model": "velocity_tracking"}}}, r"traffic\.actuator\.model: 'velocity_tracking' is for the ego"),
        ({"vehicles": [{"lane": 0, "x_m": 35.0, "actuator": {"model": "velocity_tracking"}}], "randomization": []},
         r"vehicles\.0\.actuator\.model: 'velocity_tracking' is for the ego"),
    ],
)
def test_actuator_settings_a_model_ignores_are_refused(config: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        _make(**config)


def test_jerk_limits_that_apply_are_accepted_and_act() -> None:
    env = _make(ego={"actuator": {"jerk_limits_mps3": [-1.0, 1.0]}})
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.array([1.0, 0.0], np.float32))
    assert np.max(np.abs(np.diff(env.unwrapped.episode_trace()["accel_mps2"]))) / 0.02 <= 1.0 + 1e-9


def test_the_readmes_partial_section_example_holds() -> None:
    """The README's example of a partial section (``traffic.actuator: {tau_s: 0.3}`` "stays
    ideal") was itself refused: an ideal actuator has no lag."""
    import re
    from pathlib import Path

    import yaml

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    example = re.search(r"`traffic\.actuator: (\{[^`]*\})` stays `ideal`", readme)
    assert example, "README lost its partial-section example"
    cfg = load_scenario_config("leader-braking", {"traffic": {"count": 1, "actuator": yaml.safe_load(example.group(1))}})
    assert cfg.traffic.actuator.model == "ideal"
    with pytest.raises(ConfigError, match=r"traffic\.actuator\.tau_s: 0\.3 has no effect with model 'ideal'"):
        load_scenario_config("leader-braking", {"traffic": {"count": 1, "actuator": {"tau_s": 0.3}}})


def test_the_readmes_reward_formula_is_the_codes() -> None:
    """The README's formula left out the cap of the speed term, min(v / v_desired, 1)."""
    import re
    from pathlib import Path

    from av_mpc_env.env_config import RewardConfig

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    formula = re.search(r"The reward \(for RL[^)]*\) is\s+`([^`]*)`", readme)
    assert formula, "README lost its reward formula"
    w = RewardConfig()
    assert w.overrun == 1.0  # written without its weight
    assert formula.group(1) == (
        f"{w.speed:g} min(v/v_desired, 1) - {w.collision:g} crashed - {w.comfort:g} dist(a, comfort band) - "
        f"{w.jerk:g} dist(jerk, band) - overrun - {w.offroad:g} off_road - {w.lane:g} |lane - target lane|"
    )


def test_a_partial_actuator_section_keeps_the_sections_model() -> None:
    """``traffic.actuator: {tau_s: ...}`` used to switch traffic to first_order (the class's
    default) instead of keeping the section's ideal actuator."""
    cfg = load_scenario_config("leader-braking", {"traffic": {"count": 1, "actuator": {"accel_limits_mps2": [-5.0, 3.0]}}})
    assert cfg.traffic.actuator.model == "ideal" and cfg.traffic.actuator.accel_limits_mps2 == (-5.0, 3.0)
    lagged = load_scenario_config("leader-braking", {"traffic": {"count": 1, "actuator": {"model": "first_order", "tau_s": 0.3}}})
    assert lagged.traffic.actuator.model == "first_order" and lagged.traffic.actuator.tau_s == 0.3


@pytest.mark.parametrize("key", ["duration_s", "road.lanes", "road.length_m", "observation.vehicles_count"])
def test_keys_that_shape_the_spaces_cannot_be_randomized(key: str) -> None:
    with pytest.raises(ConfigError, match=rf"key '{key}' sets the observation or action space"):
        _make(randomization=[{"key": key, "low": 2, "high": 3}])


def test_integer_ranges_draw_every_integer_equally_often() -> None:
    r = RandomRange(key="ego.lane", low=0, high=2, integer=True)
    rng = np.random.default_rng(0)
    counts = collections.Counter(r.draw(rng) for _ in range(3000))
    assert sorted(counts) == [0, 1, 2] and min(counts.values()) > 900  # round(uniform) gave 750 / 1500 / 750
    assert r.ends == (0, 2) and RandomRange(key="ego.lane", low=0.5, high=2.5, integer=True).ends == (1, 2)
    with pytest.raises(ConfigError, match=r"no integer in \[0\.2, 0\.8\]"):
        _make(randomization=[{"key": "ego.lane", "low": 0.2, "high": 0.8, "integer": True}])


def test_float_draws_are_unchanged_by_the_integer_fix() -> None:
    r = RandomRange(key="ego.speed_mps", low=9.0, high=11.0)
    assert r.draw(np.random.default_rng(3)) == np.random.default_rng(3).uniform(9.0, 11.0)


def test_a_randomized_id_refuses_randomized_false() -> None:
    with pytest.raises(ConfigError, match=r"config\.randomized: False conflicts .* use av_mpc_env/cut-in-v0"):
        gym.make("av_mpc_env/cut-in-randomized-v0", config={"randomized": False})
    assert gym.make("av_mpc_env/cut-in-randomized-v0", config={"randomized": True}).unwrapped.cfg.randomized


def test_a_randomized_id_refuses_randomized_false_in_later_edits_too() -> None:
    """configure() and an edit of env.unwrapped.config accepted it: the -randomized-v0 env gave
    the nominal episode at every seed."""
    env = gym.make("av_mpc_env/cut-in-randomized-v0")
    with pytest.raises(ConfigError, match=r"config\.randomized: False conflicts .* use av_mpc_env/cut-in-v0"):
        env.unwrapped.configure({"randomized": False})
    env.unwrapped.config["randomized"] = False
    with pytest.raises(ConfigError, match=r"env\.unwrapped\.config: config\.randomized: False conflicts"):
        env.reset(seed=0)
    env.reset(seed=0)  # both edits were undone
    assert env.unwrapped.cfg.randomized and env.unwrapped.config["randomized"] is True
    plain = gym.make("av_mpc_env/cut-in-v0")  # the plain id has no variant to contradict
    plain.unwrapped.configure({"randomized": True})
    assert plain.unwrapped.base_cfg.randomized


def test_numpy_scalars_are_numbers() -> None:
    cfg = load_scenario_config("cut-in", {"road": {"lanes": np.int64(3)}, "ego": {"actuator": {"tau_s": np.float32(0.25)}}})
    assert type(cfg.road.lanes) is int and cfg.road.lanes == 3
    assert type(cfg.ego.actuator.tau_s) is float and cfg.ego.actuator.tau_s == 0.25
    with pytest.raises(ConfigError, match=r"road\.lanes: expected an integer, got np\.True_"):
        load_scenario_config("cut-in", {"road": {"lanes": np.True_}})


def test_a_stop_line_beyond_the_road_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"stop_line\.x_m: 5000\.0 is beyond the end of the road; allowed \[0, 800\.0\]"):
        _make("stop-line", stop_line={"x_m": 5000.0}, randomization=[])


def test_a_disabled_stop_line_is_an_all_zero_row_inside_the_space() -> None:
    """A disabled line's x_m is not checked against the road, and the scene observation
    reported it: x_m 5000 on a 1000 m road was outside the observation space."""
    from gymnasium.utils.env_checker import check_env

    env = _make(observation={"type": "scene"}, stop_line={"enabled": False, "x_m": 5000.0})
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs) and obs["stop_line"].tolist() == [0.0, 0.0, 0.0]
    check_env(env.unwrapped, skip_render_check=True)
    lined = gym.make("av_mpc_env/stop-line-v0", config={"observation": {"type": "scene"}})
    assert lined.reset(seed=0)[0]["stop_line"].tolist() == [1.0, 150.0, 1.0]  # an enabled line as before


def test_screen_width_and_a_render_edit_before_one_reset_both_apply() -> None:
    """The edited render entry replaced the whole render override, dropping screen_width."""
    env = gym.make(av_mpc_env.env_id("cut-in"))
    env.reset(seed=0)
    env.unwrapped.config["screen_width"] = 400  # highway-env's key
    env.unwrapped.config["render"]["scaling"] = 3.0  # nested, in our section
    env.reset(seed=0)
    render = env.unwrapped.cfg.render
    assert (render.screen_width, render.scaling) == (400, 3.0) and env.unwrapped.config["screen_width"] == 400
    env.unwrapped.config["screen_height"] = 300
    env.unwrapped.config["render"]["screen_height"] = 250  # one setting, two values: refused, undone
    with pytest.raises(ConfigError, match=r"\['screen_height'\] = 300 and \['render'\]\['screen_height'\] = 250"):
        env.reset(seed=0)
    env.unwrapped.config["screen_height"] = 300
    env.unwrapped.config["render"]["screen_height"] = 300  # the same value twice: one edit
    env.reset(seed=0)
    assert env.unwrapped.cfg.render.screen_height == 300


def test_render_size_edits_after_the_first_frame_take_effect_at_reset() -> None:
    env = gym.make(av_mpc_env.env_id("cut-in"), render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().shape == (200, 900, 3)
    env.unwrapped.config["screen_width"] = 500
    env.reset(seed=0)
    assert env.render().shape == (200, 500, 3)
    env.unwrapped.configure({"render": {"screen_height": 300}})
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (300, 500, 3) and frame.std() > 0  # a real frame, not a black one
    env.close()
