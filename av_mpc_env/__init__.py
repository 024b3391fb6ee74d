"""av_mpc_env: highway-env scenarios with actuator lag for benchmarking MPC, RL and baselines.

    import gymnasium as gym
    import av_mpc_env  # registers the scenarios

    env = gym.make("av_mpc_env/cut-in-v0", config={"observation": {"type": "scene"}})

Every scenario ``S`` in :func:`scenario_names` is registered as ``av_mpc_env/S-v0`` (defaults
of its YAML, e.g. ``configs/scenarios/<S>.yaml``) and ``av_mpc_env/S-randomized-v0`` (a new
draw of the config's ``randomization`` ranges at every reset, from the env's seeded RNG).
:func:`register_scenario` adds a scenario from a YAML file or a mapping (README "Add a
scenario"). Entry points use the ``module:Class`` form so subprocess vector envs can import
them.
"""

from __future__ import annotations

from av_mpc_env.action_scale import ActionScale
from av_mpc_env.config import ConfigError
from av_mpc_env.env_config import ScenarioConfig
from av_mpc_env.metrics import METRIC_NAMES, TRACE_FIELDS
from av_mpc_env.registry import env_id, load_scenario_config, register_builtins, register_scenario, scenario_names
from av_mpc_env.resources import config_path
from av_mpc_env.scene import SceneView

register_builtins()
#: The built-in scenarios (``configs/scenarios/*.yaml``); :func:`scenario_names` adds the
#: ones registered since with :func:`register_scenario`.
SCENARIO_NAMES: tuple[str, ...] = scenario_names()

__all__ = [
    "METRIC_NAMES",
    "SCENARIO_NAMES",
    "TRACE_FIELDS",
    "ActionScale",
    "ConfigError",
    "ScenarioConfig",
    "SceneView",
    "config_path",
    "env_id",
    "load_scenario_config",
    "register_scenario",
    "scenario_names",
]
