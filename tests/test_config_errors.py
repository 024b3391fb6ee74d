"""Bad input gives a clear error naming the key and the allowed values."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import av_mpc_env
from av_mpc_env import ConfigError


def _make(**config) -> gym.Env:
    return gym.make("av_mpc_env/cut-in-v0", config=config)


def test_unknown_scenario_lists_the_available_ones() -> None:
    with pytest.raises(ConfigError, match="available: cut-in, lane-change, leader-braking"):
        av_mpc_env.env_id("cut_inn")
    with pytest.raises(gym.error.Error):
        gym.make("av_mpc_env/cut_inn-v0")


def test_unknown_key_names_it_and_the_allowed_keys() -> None:
    with pytest.raises(ConfigError, match=r"cut-in\.yaml\.ego: unknown key\(s\) 'sped_mps'; allowed keys: .*speed_mps"):
        _make(ego={"sped_mps": 3.0})


def test_wrong_type_names_the_key() -> None:
    with pytest.raises(ConfigError, match=r"ego\.speed_mps: expected a number, got 'fast'"):
        _make(ego={"speed_mps": "fast"})
    with pytest.raises(ConfigError, match=r"road\.lanes: expected an integer"):
        _make(road={"lanes": 2.5})


def test_out_of_range_names_the_range() -> None:
    with pytest.raises(ConfigError, match=r"ego\.actuator\.tau_s: -0\.5 is out of range; allowed range \[0\.0, 10\.0\]"):
        _make(ego={"actuator": {"tau_s": -0.5}})
    with pytest.raises(ConfigError, match=r"observation\.type: 'pixels' is not allowed; choose one of 'kinematics'"):
        _make(observation={"type": "pixels"})


@pytest.mark.parametrize("section", ["ego", "road", "stop_line", "traffic", "render"])
def test_a_section_of_none_is_refused(section) -> None:
    """from_dict read None as {}: ``ego: None`` replaced the scenario's ego (20 m/s in
    leader-braking) with the class defaults (11.11 m/s)."""
    with pytest.raises(ConfigError, match=rf"leader-braking\.yaml\.{section}: expected a mapping, got None; leave the "
                                          "key out to keep the section as it is"):
        gym.make("av_mpc_env/leader-braking-v0", config={section: None})
    env = gym.make("av_mpc_env/leader-braking-v0")
    with pytest.raises(ConfigError, match=rf"\.{section}: expected a mapping, got None"):
        env.unwrapped.configure({section: None})
    assert env.unwrapped.base_cfg.ego.speed_mps == 20.0
    assert av_mpc_env.load_scenario_config("leader-braking", {"task": {"target_lane": None}}).task.target_lane is None


def test_policy_frequency_must_divide_simulation_frequency() -> None:
    with pytest.raises(ConfigError, match=r"policy_frequency: 7 Hz does not divide simulation_frequency 50 Hz"):
        _make(policy_frequency=7)


def test_lane_that_does_not_exist() -> None:
    with pytest.raises(ConfigError, match=r"ego\.lane: lane 5 does not exist; allowed 0\.\.1"):
        _make(ego={"lane": 5})


def test_nan_action_raises_and_out_of_range_is_clipped() -> None:
    env = _make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0], dtype=np.float32))
    env.reset(seed=0)
    env.unwrapped.step(np.array([5.0, 0.0]))  # clipped to +1 -> a_max = 4 m/s^2
    assert env.unwrapped.vehicle.actuator.command == pytest.approx(4.0)
    env.unwrapped.step(np.array([-3.0, 0.0]))
    assert env.unwrapped.vehicle.actuator.command == pytest.approx(-6.0)


def test_wrong_action_shape() -> None:
    env = _make(action={"lateral": False})
    env.reset(seed=0)
    assert env.action_space.shape == (1,)
    with pytest.raises(ValueError, match=r"shape \(1,\)"):
        env.unwrapped.step(np.zeros(2))


def test_configure_through_unwrapped_takes_effect_at_reset() -> None:
    env = _make()
    env.unwrapped.configure({"ego": {"speed_mps": 5.0}})
    env.reset(seed=0)
    assert env.unwrapped.vehicle.speed == pytest.approx(5.0)
    with pytest.raises(ConfigError, match="unknown key"):
        env.unwrapped.configure({"bogus": 1})
    env.reset(seed=0)  # the rejected override left the config as it was
    assert env.unwrapped.vehicle.speed == pytest.approx(5.0)
