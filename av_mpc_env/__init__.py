"""av_mpc_env: highway-env scenarios with actuator lag for benchmarking MPC, RL and baselines.

    import gymnasium as gym
    import av_mpc_env  # registers the scenarios

    env = gym.make("av_mpc_env/cut-in-v0", config={"observation": {"type": "scene"}})

Every scenario ``S`` in :data:`SCENARIO_NAMES` is registered as ``av_mpc_env/S-v0`` (defaults
of ``configs/scenarios/S.yaml``) and ``av_mpc_env/S-randomized-v0`` (a new draw of the
config's ``randomization`` ranges at every reset, from the env's seeded RNG). Entry points use
the ``module:Class`` form so subprocess vector envs can import them.
"""

from __future__ import annotations

import gymnasium as gym

from av_mpc_env.action_scale import ActionScale
from av_mpc_env.config import ConfigError
from av_mpc_env.env_config import ScenarioConfig, load_scenario_config
from av_mpc_env.metrics import METRIC_NAMES, TRACE_FIELDS
from av_mpc_env.scene import SceneView

SCENARIO_NAMES: tuple[str, ...] = (
    "cut-in",
    "stop-line",
    "leader-braking",
    "lane-change",
    "rear-approach",
    "overtaking",
)
_CLASSES = {
    "cut-in": "cut_in:CutInEnv",
    "stop-line": "stop_line:StopLineEnv",
    "leader-braking": "leader_braking:LeaderBrakingEnv",
    "lane-change": "lane_change:LaneChangeEnv",
    "rear-approach": "rear_approach:RearApproachEnv",
    "overtaking": "overtaking:OvertakingEnv",
}


def env_id(scenario: str, randomized: bool = False) -> str:
    """The gymnasium id of a scenario, e.g. ``env_id("cut-in") == "av_mpc_env/cut-in-v0"``."""
    if scenario not in _CLASSES:
        raise ConfigError(f"unknown scenario {scenario!r}; available: {', '.join(SCENARIO_NAMES)}")
    return f"av_mpc_env/{scenario}{'-randomized' if randomized else ''}-v0"


def _register() -> None:
    for name, target in _CLASSES.items():
        module, cls = target.split(":")
        entry = f"av_mpc_env.scenarios.{module}:{cls}"
        for randomized in (False, True):
            eid = env_id(name, randomized)
            if eid in gym.registry:
                continue
            kwargs = {"randomized": True} if randomized else {}
            gym.register(id=eid, entry_point=entry, kwargs=kwargs)


_register()

__all__ = [
    "ActionScale",
    "ConfigError",
    "METRIC_NAMES",
    "SCENARIO_NAMES",
    "SceneView",
    "ScenarioConfig",
    "TRACE_FIELDS",
    "env_id",
    "load_scenario_config",
]
