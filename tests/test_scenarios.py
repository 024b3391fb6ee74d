"""Every scenario: gymnasium API contract, determinism, rendering, solvability."""

from __future__ import annotations

import dataclasses
import functools
import os
import pickle
import subprocess
import sys
import types
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import agents
import av_mpc_env
from av_mpc_env.config import load_yaml, to_dict
from av_mpc_env.env_config import ScenarioConfig
from tests.helpers import cc_policy, run_agent

SCENARIOS = av_mpc_env.SCENARIO_NAMES


@pytest.mark.parametrize("obs_type", ["kinematics", "scene", "both"])
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_env_checker_passes(scenario: str, obs_type: str) -> None:
    env = gym.make(av_mpc_env.env_id(scenario), config={"observation": {"type": obs_type}})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test
        check_env(env.unwrapped, skip_render_check=True)


def _run_follower(scenario: str, seed: int = 0, randomized: bool = False, **config):
    env = gym.make(av_mpc_env.env_id(scenario, randomized), config={"observation": {"type": "both"}, **config})
    agent = agents.make_agent("idm-follower")
    return run_agent(env, agent, seed)


@pytest.mark.parametrize("randomized", [False, True])
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_same_seed_same_episode(scenario: str, randomized: bool) -> None:
    info_a, obs_a = _run_follower(scenario, seed=3, randomized=randomized)
    info_b, obs_b = _run_follower(scenario, seed=3, randomized=randomized)
    assert info_a["episode_metrics"] == info_b["episode_metrics"]
    assert len(obs_a) == len(obs_b)
    for a, b in zip(obs_a, obs_b):
        np.testing.assert_array_equal(a["kinematics"], b["kinematics"])
        for key in a["scene"]:
            np.testing.assert_array_equal(a["scene"][key], b["scene"][key])


def _seeded_samples(env: gym.Env) -> list[np.ndarray]:
    env.action_space.seed(123)
    env.observation_space.seed(123)
    env.reset(seed=0)
    env.reset(seed=1)
    return [env.action_space.sample() for _ in range(3)] + [
        gym.spaces.flatten(env.observation_space, env.observation_space.sample())
    ]


def test_seeded_spaces_survive_reset_and_a_changed_space_is_new() -> None:
    """``env.action_space.seed(123)`` before ``reset()`` gives the same samples in two envs (the
    spaces were rebuilt, unseeded, at every reset); a reset that changes a space replaces it."""
    first, second = (_seeded_samples(gym.make(av_mpc_env.env_id("cut-in"))) for _ in range(2))
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)
    env = gym.make(av_mpc_env.env_id("cut-in"))
    env.reset(seed=0)
    space = env.observation_space
    env.reset(seed=0)
    assert env.observation_space is space
    env.reset(seed=0, options={"config": {"observation": {"vehicles_count": 3}}})
    assert env.observation_space != space


def test_reset_leaves_a_seeded_action_space_as_it_was() -> None:
    """highway-env's reset drew one ``action_space.sample()`` for its info: after
    ``action_space.seed(123)`` the first sample was the seeded sequence's second."""
    env = gym.make(av_mpc_env.env_id("cut-in"))
    reference = gym.spaces.Box(-1.0, 1.0, env.action_space.shape, np.float32)
    env.action_space.seed(123)
    reference.seed(123)
    env.reset(seed=0)
    env.reset(seed=1)
    for _ in range(2):
        np.testing.assert_array_equal(env.action_space.sample(), reference.sample())


def test_render_fps_is_each_envs_policy_frequency() -> None:
    """One frame per step plays in real time at ``policy_frequency`` (the rate of the runner's
    videos, ``1 / info["dt_s"]``); highway-env wrote twice that into the class's dict, which
    every env shared."""
    a = gym.make(av_mpc_env.env_id("cut-in"), render_mode="rgb_array")
    _, info = a.reset(seed=0)
    assert a.unwrapped.metadata["render_fps"] == 10 == 1.0 / info["dt_s"]
    b = gym.make(av_mpc_env.env_id("cut-in"), render_mode="rgb_array", config={"policy_frequency": 25})
    b.reset(seed=0)
    assert b.unwrapped.metadata["render_fps"] == 25
    assert a.unwrapped.metadata["render_fps"] == 10 and type(a.unwrapped).metadata["render_fps"] == 10
    recorder = types.SimpleNamespace()  # highway-env's hook: the recorder also takes the frames between decisions
    a.unwrapped.set_record_video_wrapper(recorder)
    assert a.unwrapped.metadata["render_fps"] == recorder.frames_per_sec == 50


def test_rgb_frames_are_drawn_with_the_sdl_dummy_driver() -> None:
    """``SDL_VIDEODRIVER=dummy`` (the usual headless setting) made highway-env's viewer draw
    nothing: every rgb_array frame was black. In a fresh process: pygame picks its video driver
    once per process."""
    code = (
        "import gymnasium as gym, numpy as np, av_mpc_env\n"
        "env = gym.make('av_mpc_env/cut-in-v0', render_mode='rgb_array')\n"
        "env.reset(seed=0)\n"
        "frame = env.render()\n"
        "print(round(float(frame.std()), 3), int(np.all(frame == (50, 200, 0), axis=-1).sum()))\n"
    )
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "PYTHONPATH": os.pathsep.join(sys.path)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120, check=True)
    std, ego_pixels = out.stdout.split()
    assert float(std) > 5.0 and int(ego_pixels) > 20, out.stdout  # a drawn frame with the green ego


def test_env_pickles_after_render_and_continues_the_same_episode() -> None:
    """pickle failed after render() ('cannot pickle WorldSurface'); the copy steps as the original."""
    env = gym.make(av_mpc_env.env_id("cut-in"), render_mode="rgb_array").unwrapped
    env.reset(seed=0)
    env.render()
    copy = pickle.loads(pickle.dumps(env))
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    for _ in range(3):
        obs, copy_obs = env.step(action)[0], copy.step(action)[0]
        np.testing.assert_array_equal(gym.spaces.flatten(env.observation_space, obs),
                                      gym.spaces.flatten(copy.observation_space, copy_obs))
    assert copy.render().shape == env.render().shape


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_randomized_variant_draws_from_the_seed(scenario: str) -> None:
    env = gym.make(av_mpc_env.env_id(scenario, randomized=True))
    draws = []
    for seed in (0, 1):
        env.reset(seed=seed)
        draws.append(av_mpc_env.config.to_dict(env.unwrapped.cfg))
    assert draws[0] != draws[1]
    env.reset(seed=0)
    assert av_mpc_env.config.to_dict(env.unwrapped.cfg) == draws[0]


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_idm_follower_solves_the_default_scenario(scenario: str) -> None:
    info, _ = _run_follower(scenario)
    m = info["episode_metrics"]
    assert m["collision"] == 0.0
    assert m["stop_line_overrun_m"] == 0.0
    assert not info["crashed"]
    assert m["distance_m"] > 50.0
    assert set(m) == set(av_mpc_env.METRIC_NAMES)
    assert all(np.isfinite(v) for v in m.values())


def test_lane_change_and_overtaking_tasks_are_performed() -> None:
    _, obs = _run_follower("lane-change")
    assert av_mpc_env.SceneView(obs[-1]).ego("lane") == 2
    _, obs = _run_follower("overtaking")
    lanes = [av_mpc_env.SceneView(o).ego("lane") for o in obs]
    assert 1 in lanes and lanes[-1] == 0  # went out to lane 1 and came back
    view = av_mpc_env.SceneView(obs[-1])
    slow_leader_x = 60.0 + 12.0 * 25.0  # its scripted constant-speed position at the end
    assert view.ego("x_m") > slow_leader_x + 20.0  # passed it


def test_cut_in_needs_more_than_comfort_and_less_than_hard_braking() -> None:
    """From the moment the cut-in vehicle overlaps the ego lane (ego on its CC plan), stopping
    5 m behind it needs a constant deceleration in (0.981, 1.96) m/s^2: default and draws."""
    for seed, randomized in [(0, False)] + [(s, True) for s in range(8)]:
        env = gym.make(av_mpc_env.env_id("cut-in", randomized))
        base = env.unwrapped
        obs, _ = env.reset(seed=seed)
        policy = cc_policy(env)
        while np.isnan(base.road.gaps(base.vehicle)[0]):
            obs, *_ = env.step(policy(obs))
        ego, cut_in = base.vehicle, base.cfg.vehicles[0]
        room = (cut_in.stop_at_x_m - 5.0 - 5.0) - (ego.position[0] + ego.LENGTH / 2)
        needed = ego.speed**2 / (2 * room)
        assert 0.981 * 1.2 < needed < 1.96 * 0.8, (seed, randomized, needed)
        assert base.time_s > 10.0  # the ego is already on its CC deceleration


def test_cut_in_default_is_the_papers_setting() -> None:
    cfg = av_mpc_env.load_scenario_config("cut-in")
    assert cfg.ego.speed_mps == pytest.approx(40 / 3.6, abs=0.01)
    assert cfg.stop_line.enabled and cfg.stop_line.red
    assert cfg.vehicles[0].stop_decel_mps2 == pytest.approx(-1.47)
    assert cfg.metrics.hard_accel_mps2 == (-1.96, 1.471)
    assert cfg.metrics.comfort_accel_mps2 == (-0.981, 0.981)
    assert cfg.metrics.comfort_jerk_mps3 == (-1.25, 0.909)
    assert cfg.simulation_frequency == 50 and cfg.policy_frequency == 10


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_rgb_frames_show_road_vehicles_and_stop_line(scenario: str) -> None:
    env = gym.make(av_mpc_env.env_id(scenario), render_mode="rgb_array", config={"observation": {"type": "scene"}})
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.std() > 5.0  # not blank
    ego_green = np.all(frame == (50, 200, 0), axis=-1).sum()
    assert ego_green > 20  # the ego is drawn
    scripted = np.all(frame == (230, 140, 0), axis=-1).sum()
    assert scripted > 0 or scenario == "stop-line"
    base = env.unwrapped
    if base.cfg.stop_line.enabled:
        # drive to within sight of the line, then look for its red marking
        env.unwrapped.vehicle.position[0] = base.cfg.stop_line.x_m - 60.0
        frame = env.render()
        assert np.all(frame == (220, 30, 30), axis=-1).sum() > 20


def test_subprocess_vector_env_with_module_id() -> None:
    """Spawned workers start without our registrations: ``"av_mpc_env:<id>"`` imports the
    package there (a forked worker would inherit them, and Python 3.12 warns about forking the
    multi-threaded test process)."""
    make = functools.partial(gym.make, "av_mpc_env:av_mpc_env/cut-in-v0")
    envs = gym.vector.AsyncVectorEnv([make, make], context="spawn")
    obs, _ = envs.reset(seed=0)
    assert obs.shape[0] == 2
    obs, *_ = envs.step(np.zeros((2, 2), dtype=np.float32))
    envs.close()
    env = gym.make("av_mpc_env:av_mpc_env/stop-line-randomized-v0")
    assert env.unwrapped.base_cfg.randomized


def test_a_custom_scenario_in_spawned_vector_env_workers_through_its_module(tmp_path, monkeypatch) -> None:
    """A scenario of ``register_scenario`` is registered in the process that called it only: a
    spawned (or forkserver) worker knows it when the id names a module that registers it on
    import, as the README says (``"myscenarios:av_mpc_env/<name>-v0"``)."""
    (tmp_path / "myscenarios_t.py").write_text(
        "import av_mpc_env\n"
        "av_mpc_env.register_scenario({'road': {'lanes': 3}, 'ego': {'lane': 2}}, name='three-lanes-t')\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))  # spawned workers start with the parent's sys.path
    make = functools.partial(gym.make, "myscenarios_t:av_mpc_env/three-lanes-t-v0")
    envs = gym.vector.AsyncVectorEnv([make], context="spawn")
    try:
        obs, _ = envs.reset(seed=0)
        assert obs.shape[0] == 1
        assert envs.get_attr("scenario_name") == ("three-lanes-t",)
    finally:
        envs.close()


#: ScenarioConfig keys whose defaults (av_mpc_env/env_config.py, the one place of defaults)
#: are benchmark settings rather than part of a scenario: a scenario YAML does not restate them.
BENCHMARK_SETTINGS = ("simulation_frequency", "policy_frequency", "action", "observation", "metrics", "reward",
                      "render")


def _restated_defaults(cls: type, data: dict, prefix: str = "") -> list[str]:
    """Dotted keys of ``data`` whose value equals the dataclass default (recursing into sections)."""
    found = []
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue
        default = f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
        value = data[f.name]
        if isinstance(value, dict) and dataclasses.is_dataclass(default):
            found += _restated_defaults(type(default), value, f"{prefix}{f.name}.")
        elif default is not dataclasses.MISSING and to_dict(default) == value:
            found.append(f"{prefix}{f.name}")
    return found


@pytest.mark.parametrize("path", sorted(str(p) for p in Path(str(av_mpc_env.config_path("scenarios"))).rglob("*.yaml")))
def test_scenario_yaml_does_not_restate_benchmark_defaults(path) -> None:
    data = load_yaml(path)
    restated = [k for k in _restated_defaults(ScenarioConfig, data) if k.split(".")[0] in BENCHMARK_SETTINGS]
    assert not restated, f"{path}: {restated} repeat the defaults of av_mpc_env/env_config.py; drop them"
    assert _restated_defaults(ScenarioConfig, {"metrics": {"comfort_accel_mps2": [-0.981, 0.981]}}) == [
        "metrics.comfort_accel_mps2"]  # the check sees a restated default
