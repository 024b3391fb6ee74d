"""highway-env habits: edits of env.unwrapped.config apply at reset; metrics however an episode ends."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import TimeLimit

import av_mpc_env
from av_mpc_env import ConfigError

ZERO = np.zeros(2, dtype=np.float32)


def _steps(env: gym.Env) -> tuple[int, dict]:
    env.reset(seed=0)
    n = 0
    while True:
        _, _, term, trunc, info = env.step(ZERO)
        n += 1
        if term or trunc:
            return n, info


def test_config_edit_takes_effect_at_next_reset() -> None:
    env = gym.make(av_mpc_env.env_id("cut-in"))
    env.unwrapped.config["duration_s"] = 3.0
    assert _steps(env)[0] == 30  # 3 s at 10 Hz
    env.unwrapped.config["ego"]["speed_mps"] = 5.0  # nested, in place
    env.reset(seed=0)
    assert env.unwrapped.vehicle.speed == pytest.approx(5.0)
    env.unwrapped.config["scaling"] = 3.0  # highway-env's name of render.scaling
    env.reset(seed=0)
    assert env.unwrapped.cfg.render.scaling == 3.0
    env.unwrapped.config["real_time_rendering"] = True  # read live by highway-env's viewer
    env.reset(seed=0)


@pytest.mark.parametrize("key", ["show_trajectories", "manual_control"])
def test_highway_env_keys_that_nothing_reads_are_refused(key: str) -> None:
    """highway-env 1.12 reads ``show_trajectories`` nowhere and ``manual_control`` only in its
    own step loop (this env has its own, and its keyboard handler ignores this action type):
    both edits were accepted as "read live by the viewer" and did nothing."""
    env = gym.make(av_mpc_env.env_id("cut-in"))
    env.unwrapped.config[key] = True
    with pytest.raises(ConfigError, match=rf"\['{key}'\] is not a setting of this env \(it would be ignored\)"):
        env.reset(seed=0)
    assert env.unwrapped.config[key] is False  # undone
    env.reset(seed=0)


def test_unknown_or_invalid_edit_raises_and_is_undone() -> None:
    env = gym.make(av_mpc_env.env_id("cut-in"))
    env.unwrapped.config["duration"] = 3.0  # highway-env's key; here it is duration_s
    with pytest.raises(ConfigError, match=r"'duration'.*not a setting.*configure"):
        env.reset(seed=0)
    assert "duration" not in env.unwrapped.config
    env.unwrapped.config["duration_s"] = -1.0
    with pytest.raises(ConfigError, match=r"duration_s: -1\.0 is out of range"):
        env.reset(seed=0)
    assert env.unwrapped.config["duration_s"] == 30.0
    env.reset(seed=0)  # still usable


def test_episode_metrics_under_time_limit_truncation() -> None:
    wrapped = TimeLimit(gym.make(av_mpc_env.env_id("cut-in")).unwrapped, max_episode_steps=5)
    n, info = _steps(wrapped)
    assert n == 5 and "episode_metrics" not in info  # the wrapper truncated, not the env
    reference = gym.make(av_mpc_env.env_id("cut-in"), config={"duration_s": 0.5})
    _, ref_info = _steps(reference)
    assert wrapped.unwrapped.episode_metrics() == ref_info["episode_metrics"]
    assert len(wrapped.unwrapped.episode_trace()["t_s"]) == 5 * 5 + 1  # 50 Hz frames + initial state
