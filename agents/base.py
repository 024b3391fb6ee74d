"""The Agent protocol and the agent registry.

An agent is a policy usable outside this project: it knows the env only through its spaces,
its observations and the reset ``info`` (e.g. ``info["action_scale"]``, ``info["dt_s"]``).

    agent = make_agent("speed-shaping-mpc")
    agent.reset(env.observation_space, env.action_space, info)
    action = agent.act(obs)
    agent.stats()   # AgentStats: solver and fallback counters of the episode

Agents declare which observation they need in ``observation`` (``"scene"`` for MPC agents,
``"kinematics"`` for RL agents); the evaluation gives each agent that observation.

:meth:`Agent.stats` returns an :class:`AgentStats`: one vocabulary of counters for every agent
(an agent leaves at 0 what it does not have, e.g. an RL policy never solves). Step timing is not
an agent's business: the evaluation runner times ``act`` (:class:`agents.evaluation.runner.StepTimes`).
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from av_mpc_env.config import ConfigError, deep_merge, load_yaml
from av_mpc_env.resources import config_path


@dataclass(frozen=True)
class AgentStats:
    """What an agent did in the episode since its last ``reset`` (counts of decisions).

    A *fallback* is a decision that follows a plan within the agent's own limits although the
    solver gave none (a recent shifted plan, or braking within the limits); an *emergency
    brake* (:mod:`agents.safety`) is one that brakes with full authority because no plan is
    left; the two are disjoint. Timing is not here: the runner measures ``act``.
    """

    #: decisions that ran the planner (one MPC solve each, retries included)
    solves: int = 0
    #: solves without a usable solution (infeasible, solver error, rejected plan)
    solver_failures: int = 0
    #: QPs re-solved on a rebuilt solver after a failed attempt (AM agents)
    solver_retries: int = 0
    #: fallback decisions that followed the shifted previous plan
    fallbacks_shifted_plan: int = 0
    #: fallback decisions that braked within the agent's own limits (no usable plan, the
    #: emergency brake off or not applicable)
    fallbacks_braking: int = 0
    #: decisions braking at full authority without a plan (:mod:`agents.safety`)
    emergency_brakes: int = 0
    #: QP solves that a later backend of the QP chain took over (:mod:`agents.qp.backends`)
    qp_backend_fallbacks: int = 0
    #: solves that stopped iterating early (collision free) although the last QP failed (AM)
    early_stops_on_failure: int = 0
    #: solves from a lane-change initial guess tried beside the plan (AM/joint,
    #: ``iteration.lane_change_start``; one per side within the corridor)
    lane_change_starts: int = 0
    #: decisions whose plan came from a lane-change initial guess (it had the lower cost)
    lane_change_taken: int = 0
    #: outer iterations (alternating-minimization or SCP) per decision, mean over decisions,
    #: summed over every start of a decision (e.g. the lane-change starts) [-]
    iterations_mean: float = 0.0
    #: QPs solved per decision, mean [-]
    qp_solves_mean: float = 0.0
    #: the actuator time constant the agent plans with [s] (0: no actuator model)
    actuator_tau_s: float = 0.0
    #: the actuator dead time the agent plans with [s]
    actuator_dead_time_s: float = 0.0
    #: whether tau and the dead time were identified on a copy of the env at reset
    actuator_identified: bool = False

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, bool) and value < 0:
                raise ValueError(f"AgentStats.{f.name} must be >= 0, got {value!r}")

    @property
    def fallbacks(self) -> int:
        """All fallback decisions: shifted plan + braking within the limits."""
        return self.fallbacks_shifted_plan + self.fallbacks_braking

    def as_dict(self) -> dict[str, float]:
        """Every field and ``fallbacks`` as floats (for tables and JSON)."""
        out = {k: float(v) for k, v in dataclasses.asdict(self).items()}
        out["fallbacks"] = float(self.fallbacks)
        return out


@runtime_checkable
class Agent(Protocol):
    """What every agent implements."""

    name: str
    observation: str  # "scene" or "kinematics"

    def reset(self, observation_space: gym.Space, action_space: gym.Space, info: dict) -> None: ...

    def act(self, obs: Any) -> np.ndarray: ...

    def stats(self) -> AgentStats: ...


@dataclass(frozen=True)
class AgentEntry:
    """A registered agent: a factory ``f(config: dict) -> Agent`` and its default config file."""

    factory: str  # "module:callable", imported lazily (cvxpy/torch load only when used)
    config_file: str | None  # file name under configs/agents/, or None
    #: "module:Class" of the config dataclass the factory builds from the merged config alone,
    #: so that its field defaults are what a key the config leaves out means (None: unknown, or
    #: another file fills in under the config, e.g. ppo.yaml under ppo-dr.yaml)
    config_class: str | None = None


_REGISTRY: dict[str, AgentEntry] = {}


def register_agent(name: str, factory: str, config_file: str | None = None, config_class: str | None = None) -> None:
    """Register an agent under ``name``; ``factory`` (and ``config_class``, see
    :class:`AgentEntry`) is ``"module:callable"``."""
    _REGISTRY[name] = AgentEntry(factory, config_file, config_class)


def agent_entry(name: str) -> AgentEntry | None:
    """The registration of ``name`` (None for ``rl:PATH`` or an unknown name): what a worker
    process needs to know an agent registered at run time (:func:`ensure_agent_registered`)."""
    return _REGISTRY.get(name)


def ensure_agent_registered(name: str, entry: AgentEntry) -> None:
    """Register ``name`` as ``entry`` unless it is known: a fresh worker process knows the
    built-in agents only, not those a script or notebook registered before the run."""
    if name not in _REGISTRY:
        _REGISTRY[name] = entry


def available_agents() -> list[str]:
    return sorted(_REGISTRY)


def load_agent_config(name: str) -> dict[str, Any]:
    """The default config of a registered agent (its YAML file), as a dict."""
    entry = _entry(name)
    if entry.config_file is None:
        return {}
    return load_yaml(config_path("agents", entry.config_file))


def agent_config_class(name: str) -> type | None:
    """The config dataclass of the registered agent ``name`` (:attr:`AgentEntry.config_class`);
    None for ``rl:PATH``, an unknown agent or one registered without it."""
    entry = _REGISTRY.get(name)
    if entry is None or entry.config_class is None:
        return None
    module_name, attr = entry.config_class.split(":")
    cls: type = getattr(importlib.import_module(module_name), attr)
    return cls


def make_agent(name: str, config: dict[str, Any] | None = None) -> Agent:
    """Create a registered agent; ``config`` overrides keys of its default config file.

    ``"rl:PATH"`` loads a saved stable-baselines3 model (see :mod:`agents.baselines.rl`).
    """
    if not isinstance(config, (dict, type(None))):
        raise ConfigError(f"{name} config: expected a mapping of overrides (or None), got "
                          f"{type(config).__name__} {config!r}")
    if name.startswith("rl:"):
        from agents.baselines.rl import load_rl_agent  # noqa: PLC0415 (needs SB3 only to load)

        try:  # the path is resolved (PATH or PATH.zip) and a missing file reported before SB3 is needed
            return load_rl_agent(name[3:], config or {})
        except ImportError as exc:
            raise RuntimeError(f'{name} needs the rl extra: pip install -e ".[rl]" ({exc})') from exc
    entry = _entry(name)
    merged = deep_merge(load_agent_config(name), config or {})
    module_name, attr = entry.factory.split(":")
    factory: Callable[..., Agent] = getattr(importlib.import_module(module_name), attr)
    agent = factory(merged)
    agent.name = name  # one factory can serve several registered names (idm, idm-follower)
    return agent


def action_scale_for(action_space: gym.Space, info: dict[str, Any]):
    """The :class:`~av_mpc_env.ActionScale` of a reset ``info``, checked against the space."""
    from av_mpc_env.action_scale import ActionScale  # noqa: PLC0415

    scale = ActionScale.from_info(info)
    if action_space.shape is None or tuple(action_space.shape) != scale.shape:
        raise ValueError(f"action space {action_space} does not match the action scale {scale}")
    return scale


def require_acceleration_mode(scale, reader: str) -> None:
    """Raise a ``ValueError`` that says what to do unless the env takes acceleration commands.

    Why: an agent that plans accelerations (the speed-shaping paper's input) would otherwise
    hand its m/s^2 to a speed channel, which reads e.g. 0 m/s^2 as "stop", with no error.

    :param reader: who needs it, for the message (e.g. the agent's name).
    """
    if scale.mode != "acceleration":
        raise ValueError(
            f"{reader} commands accelerations, but the env's action.mode is {scale.mode!r}; make the env "
            "with config={'action': {'mode': 'acceleration'}} (the default), or use an agent that "
            "commands speeds (idm, am-mpc, joint-mpc)"
        )


def _entry(name: str) -> AgentEntry:
    if name not in _REGISTRY:
        raise ConfigError(
            f"unknown agent {name!r}; available agents: {', '.join(available_agents())}, "
            "or rl:PATH for a saved stable-baselines3 model (your own agent: a module that calls "
            "register_agent, given with av-mpc evaluate --plugin FILE.py)"
        )
    return _REGISTRY[name]
