"""The agent contract of ``agents/base.py``: AgentStats, registry errors, unique names."""

from __future__ import annotations

import ast
import collections
from pathlib import Path

import gymnasium as gym
import pytest

from agents import AgentStats, available_agents, make_agent
from agents.base import agent_config_class, load_agent_config
from agents.evaluation.runner import StepTimes
from av_mpc_env.config import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def test_fallbacks_are_shifted_plan_plus_braking() -> None:
    s = AgentStats(solver_failures=3, fallbacks_shifted_plan=1, fallbacks_braking=1, emergency_brakes=1)
    assert s.fallbacks == 2
    d = s.as_dict()
    assert d["fallbacks"] == 2.0 and d["emergency_brakes"] == 1.0 and d["actuator_identified"] == 0.0


def test_negative_counter_is_rejected() -> None:
    with pytest.raises(ValueError, match="fallbacks_braking must be >= 0"):
        AgentStats(fallbacks_braking=-1)


def test_unknown_agent_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="unknown agent 'nope'; available agents:"):
        load_agent_config("nope")
    with pytest.raises(ConfigError, match="unknown agent 'nope'"):
        make_agent("nope")


def test_a_registered_config_class_is_the_one_the_factory_builds() -> None:
    """A resume fills the keys a saved agent config leaves out from this class's defaults (a
    folder of an older version), so it must be the class the factory reads the merged config
    into; ppo-dr and sac-sde have none (ppo.yaml / sac.yaml fill in under their YAML)."""
    without = set()
    for name in available_agents():
        cls = agent_config_class(name)
        if cls is None:
            without.add(name)
            continue
        agent = make_agent(name)
        assert type(getattr(agent, "config", None) or agent.cfg) is cls, name
    assert without == {"ppo-dr", "sac-sde"}
    assert agent_config_class("rl:models/x.zip") is None


def test_rule_agent_reports_zero_counters_and_the_runner_times_act() -> None:
    env = gym.make("av_mpc_env/cut-in-v0", config={"observation": {"type": "scene"}})
    obs, info = env.reset(seed=0)
    agent = make_agent("idm-follower")
    agent.reset(env.observation_space, env.action_space, info)
    times = StepTimes()
    for _ in range(3):
        obs, *_ = env.step(times.act(agent, obs))
    env.close()
    assert agent.stats() == AgentStats()
    cols = times.columns()
    assert len(times.wall_s) == len(times.cpu_s) == 3
    assert 0.0 < cols["step_time_ms_mean"] <= cols["step_time_ms_max"]


def _module_level_names(package: str) -> dict[str, set[str]]:
    """Public class and function names defined at module level -> the modules defining them."""
    defs: dict[str, set[str]] = collections.defaultdict(set)
    for path in sorted((ROOT / package).rglob("*.py")):
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            if isinstance(node, (ast.ClassDef, ast.FunctionDef)) and not node.name.startswith("_"):
                defs[node.name].add(str(path.relative_to(ROOT)))
    return defs


def test_agents_names_are_unique_and_do_not_shadow_env_names() -> None:
    """One name, one meaning: no public class/function name is defined in two modules of
    ``agents/``, nor in ``agents/`` and ``av_mpc_env/`` (e.g. two ``ActuatorConfig``)."""
    agents, env = _module_level_names("agents"), _module_level_names("av_mpc_env")
    twice = {n: sorted(m) for n, m in agents.items() if len(m) > 1}
    clash = {n: sorted(agents[n] | env[n]) for n in agents.keys() & env.keys()}
    assert not twice and not clash, (twice, clash)


@pytest.mark.parametrize("obs_type", ["kinematics", "stock_kinematics"])
def test_scene_agents_refuse_another_observation_at_reset_saying_what_to_do(obs_type: str) -> None:
    env = gym.make("av_mpc_env/cut-in-v0", config={"observation": {"type": obs_type}})
    _obs, info = env.reset(seed=0)
    scene_agents = [make_agent(n) for n in ["idm", "pd", "speed-shaping-mpc", "mpc-no-penalty", "am-mpc", "joint-mpc"]]
    assert all(a.observation == "scene" for a in scene_agents)
    for agent in scene_agents:
        with pytest.raises(ValueError, match=r"reads the 'scene' observation.*config=\{'observation': \{'type': 'scene'\}\}"):
            agent.reset(env.observation_space, env.action_space, info)
    env.close()


def test_acceleration_agents_refuse_velocity_commands_and_speed_agents_take_them() -> None:
    """The speed-shaping agents and PD plan accelerations: on a speed channel their 0 m/s^2
    would read as "stop" (measured before this check: the ego slowed from 11.1 to 0.6 m/s in
    3 s on stop-line). They refuse at reset; the agents that command speeds accept."""
    env = gym.make("av_mpc_env/stop-line-v0", config={"observation": {"type": "scene"}, "action": {"mode": "velocity"}})
    _obs, info = env.reset(seed=0)
    for name in ["pd", "speed-shaping-mpc", "speed-shaping-mpc-constant-slack", "mpc-no-penalty"]:
        with pytest.raises(ValueError, match=r"commands accelerations, but the env's action.mode is 'velocity'"):
            make_agent(name).reset(env.observation_space, env.action_space, info)
    for name in ["idm", "am-mpc"]:
        make_agent(name).reset(env.observation_space, env.action_space, info)
    env.close()
