"""The env of every scenario, on highway-env's ``AbstractEnv``: :class:`ScenarioEnv`.

A scenario is a YAML file (registered in :mod:`av_mpc_env.registry`); this class runs any of
them. It builds the episode and keeps the gymnasium step/reset contract; what is measured on
the road lives elsewhere and takes the road and the ego as input: geometry, gaps, perception
and the stop light in :class:`~av_mpc_env.road.ScenarioRoad`, observations in
:mod:`av_mpc_env.observations`, metrics in :mod:`av_mpc_env.metrics`, the reward in
:mod:`av_mpc_env.rewards`, drawing in :mod:`av_mpc_env.rendering`. The class:

* validates the config (:mod:`av_mpc_env.env_config`) and draws the randomized variant from
  the env's seeded RNG at every reset;
* builds the road (:class:`~av_mpc_env.road.ScenarioRoad`), the ego
  (:class:`~av_mpc_env.vehicles.LaggedVehicle`), the scripted vehicles and optional IDM/MOBIL
  background traffic;
* steps the simulation at ``simulation_frequency`` with decisions every
  ``simulation_frequency / policy_frequency`` frames, counting time in integer steps;
* feeds a :class:`~av_mpc_env.metrics.MetricsRecorder` every simulation step and puts
  ``info["episode_metrics"]`` (and ``info["episode_trace"]``) in the last step's info;
  :meth:`ScenarioEnv.episode_metrics` gives them however the episode ends (e.g. truncated
  by a gymnasium ``TimeLimit`` wrapper, whose step info does not have them);
* applies edits of ``env.unwrapped.config`` (highway-env's habit) at the next reset, validated
  like ``configure()``; a key this env does not use raises instead of being ignored;
* terminates on a collision or when the ego leaves the road, truncates at ``duration_s``;
* keeps highway-env's counters: ``steps`` (simulation steps since the reset, as highway-env's
  own ``_simulate`` counts them despite its "actions performed" comment; :attr:`ScenarioEnv.
  sim_steps` is the same clock, :attr:`ScenarioEnv.decision_steps` counts the actions) and
  ``time`` (seconds, :attr:`ScenarioEnv.time_s`), both 0 at reset and set after every step;
* has its own ``metadata`` dict with ``render_fps`` the rate at which its frames play in real
  time (:meth:`ScenarioEnv.update_metadata`), and a ``reset()`` that leaves ``action_space``'s
  random state as it was (highway-env's samples an action for its reset info).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.envs.common.observation import KinematicObservation

from av_mpc_env.action_scale import ActionScale
from av_mpc_env.actions import LongitudinalLateralAction
from av_mpc_env.actuators import SteeringActuator, make_actuator
from av_mpc_env.config import ConfigError, deep_merge, to_dict
from av_mpc_env.env_config import ROAD_END_MARGIN_M
from av_mpc_env.highway_config import config_edits, highway_config
from av_mpc_env.metrics import MetricsRecorder
from av_mpc_env.observations import BothObservation, KinematicsObservation, SceneObservation
from av_mpc_env.registry import load_scenario_config
from av_mpc_env.rendering import ScenarioViewer
from av_mpc_env.rewards import reward_terms, total_reward
from av_mpc_env.road import ScenarioRoad
from av_mpc_env.vehicles import LaggedIDMVehicle, LaggedVehicle, ScriptedVehicle

EGO_COLOR = (50, 200, 0)  # highway-env's ego green
SCRIPTED_COLOR = (230, 140, 0)  # scripted vehicles in orange; IDM traffic stays blue


class ScenarioEnv(AbstractEnv):
    """The env of every registered scenario (``scenario=`` names it; the gymnasium ids pass it).

    A subclass for custom behaviour may set :attr:`scenario_name` as its default scenario.
    """

    scenario_name: str = ""  # the class default; an instance may take scenario= instead
    viewer: ScenarioViewer | None  # None from AbstractEnv.__init__ until render()
    road: ScenarioRoad  # None from AbstractEnv.__init__ until the first reset builds it
    # the class default; every env gets its own copy (see __init__)
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}  # noqa: RUF012 - gymnasium.Env declares it so

    def __init__(
        self,
        config: dict[str, Any] | None = None,
        render_mode: str | None = None,
        randomized: bool | None = None,
        scenario: str | None = None,
    ) -> None:
        """:param config: overrides of the scenario YAML (nested mapping), validated.
        :param randomized: shorthand for ``config={"randomized": ...}`` (the ``-randomized`` ids).
        :param scenario: the registered scenario name (the gymnasium ids pass it); default:
            the class's :attr:`scenario_name`.
        """
        self.scenario_name = scenario or type(self).scenario_name
        if not self.scenario_name:
            raise ValueError("ScenarioEnv needs scenario=<registered name> (or a subclass with scenario_name)")
        if not isinstance(config, (dict, type(None))):
            raise ConfigError(f"config: expected a mapping of overrides (or None), got {type(config).__name__} {config!r}")
        self._overrides = dict(config or {})
        self._id_randomized = randomized
        if randomized is not None:
            self._check_variant(self._overrides)
            self._overrides["randomized"] = randomized
        self.base_cfg = load_scenario_config(self.scenario_name, self._overrides)
        self.cfg = self.base_cfg
        self.decision_steps = 0
        self.recorder: MetricsRecorder | None = None
        self._episode_over = False
        self._last_rewards: dict[str, float] = {}
        # highway-env's update_metadata writes render_fps into self.metadata, which would be the
        # class's dict: one env's policy_frequency would set the frame rate of every env
        self.metadata = copy.deepcopy(type(self).metadata)
        super().__init__(config=None, render_mode=render_mode)

    # ------------------------------------------------------------------ configuration
    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """highway-env's config dict, with our scenario's YAML defaults on top."""
        config = super().default_config()
        if cls.scenario_name:  # instances add their scenario's values in configure()
            config.update(to_dict(load_scenario_config(cls.scenario_name)))
        return config

    def _check_variant(self, overrides: dict[str, Any]) -> None:
        """Refuse ``randomized`` overrides that contradict the env id's variant (``randomized=``
        of the constructor, which the ``-randomized-v0`` ids pass): in the constructor and in
        every later edit (``configure``, ``env.unwrapped.config``), where the env would keep its
        id and give the nominal episode at every seed."""
        variant = getattr(self, "_id_randomized", None)  # set first thing in __init__; None: the plain id
        if variant is not None and overrides.get("randomized", variant) != variant:
            raise ConfigError(
                f"config.randomized: {overrides['randomized']!r} conflicts with the env id's variant "
                f"(randomized={variant}); use av_mpc_env/{self.scenario_name}"
                f"{'' if variant else '-randomized'}-v0 instead"
            )

    def configure(self, config: dict[str, Any] | None) -> None:
        """Merge ``config`` into the scenario config (validated); takes effect at reset."""
        if not isinstance(config, (dict, type(None))):
            raise ConfigError(f"config: expected a mapping of overrides (or None), got {type(config).__name__} {config!r}")
        if config:
            merged = deep_merge(self._overrides, config)
            self._check_variant(merged)
            render_before = getattr(getattr(self, "base_cfg", None), "render", None)
            self.base_cfg = load_scenario_config(self.scenario_name, merged)  # raises before any change
            self._overrides = merged
            viewer = getattr(self, "viewer", None)
            if viewer is not None and self.base_cfg.render != render_before:
                viewer.close()  # highway-env's viewer keeps its size and scaling: build a new one
                self.viewer = None
        self._sync_highway_config()
        super().configure(None)

    def __getstate__(self) -> dict[str, Any]:
        """Picklable after ``render()``: the viewer (pygame surfaces) is left out and rebuilt at
        the next render, as highway-env's ``__deepcopy__`` does for copies."""
        state = self.__dict__.copy()
        state["viewer"] = None
        state["_record_video_wrapper"] = None
        return state

    def _sync_highway_config(self) -> None:
        self.config.update(highway_config(self.base_cfg))
        self._synced_config = copy.deepcopy(self.config)

    def _apply_config_edits(self) -> None:
        """Turn edits of ``self.config`` since the last sync into validated overrides.

        A refused edit (unknown key, invalid value) raises and is undone as a whole, so the
        env stays usable with its previous config.
        """
        synced = self._synced_config
        try:
            overrides = config_edits(self.config, synced)
            if overrides:
                self.configure(overrides)
        except ConfigError as exc:
            self.config.clear()
            self.config.update(copy.deepcopy(synced))
            raise ConfigError(f"env.unwrapped.config: {exc} (the edit was undone)") from None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """highway-env's reset, after applying edits of ``env.unwrapped.config``, with the
        action space's random state as it was: highway-env samples an action for its reset
        info (the info's terms do not depend on it), which advanced a user's seeded
        ``env.action_space.seed(123)``, so the first sample after a reset was the seeded
        sequence's second (CartPole gives the first).

        :param options: ``None`` or ``{"config": {...}}``, highway-env's one reset option:
            overrides applied as :meth:`configure` applies them (they stay for later resets).
        :raises ConfigError: another option key, or options that are not a mapping.
        """
        _check_reset_options(options)  # before the reseed: a refused reset changes nothing
        self._apply_config_edits()
        space = getattr(self, "action_space", None)
        rng = getattr(space, "_np_random", None)  # None: never sampled or seeded, nothing to keep
        state = None if rng is None else copy.deepcopy(rng.bit_generator.state)
        obs, info = super().reset(seed=seed, options=options)
        if state is not None and self.action_space is space and rng is not None:  # the same space kept
            rng.bit_generator.state = state
        return obs, info

    def update_metadata(self, video_real_time_ratio: int = 1) -> None:
        """``render_fps``: the frame rate at which this env's frames play in real time, times
        ``video_real_time_ratio``. That is ``policy_frequency`` (one ``render()`` per step, as
        ``av-mpc evaluate --video`` and gymnasium's ``RecordVideo`` take them), or
        ``simulation_frequency`` once highway-env's ``set_record_video_wrapper`` captures the
        frames between decisions too. highway-env's default ratio, 2, played videos at twice
        real time."""
        frames_hz = self.cfg.simulation_frequency if self._record_video_wrapper else self.cfg.policy_frequency
        self.metadata["render_fps"] = video_real_time_ratio * frames_hz

    def episode_metrics(self) -> dict[str, float]:
        """The metrics of the episode so far (:data:`~av_mpc_env.METRIC_NAMES`): at its end the
        same dict as the last step's ``info["episode_metrics"]``, however the episode ended."""
        if self.recorder is None:
            raise RuntimeError("call reset() before episode_metrics()")
        return self.recorder.episode_metrics()

    def episode_trace(self) -> dict[str, np.ndarray]:
        """The per-simulation-step trace so far (:data:`~av_mpc_env.TRACE_FIELDS`, shape (n,) each)."""
        if self.recorder is None:
            raise RuntimeError("call reset() before episode_trace()")
        return self.recorder.trace()

    def define_spaces(self) -> None:
        self.action_type = LongitudinalLateralAction(self, self.cfg.action)
        obs_type = self.cfg.observation.type
        if obs_type == "scene":
            self.observation_type = SceneObservation(self, self.cfg)
        elif obs_type == "kinematics":
            self.observation_type = KinematicsObservation(self, self.cfg)
        elif obs_type == "both":
            self.observation_type = BothObservation(self, self.cfg)
        else:  # highway-env's own pandas observation, for speed comparisons
            self.observation_type = KinematicObservation(
                self, vehicles_count=self.cfg.observation.vehicles_count, see_behind=True
            )
        # highway-env rebuilds the spaces at every reset; an unchanged space keeps its object, so
        # that a user's env.action_space.seed(123) survives reset() as in other Gymnasium envs
        self.observation_space = _kept(getattr(self, "observation_space", None), self.observation_type.space())
        self.action_space = _kept(getattr(self, "action_space", None), self.action_type.space())

    @property
    def action_scale(self) -> ActionScale:
        """Normalized action <-> physical command of this env (also in reset ``info``)."""
        return self.action_type.scale

    # ------------------------------------------------------------------ episode set-up
    def _reset(self) -> None:
        self.cfg = self.base_cfg.drawn(self.np_random)
        self.update_metadata()  # of the drawn config
        self.decision_steps = 0
        self._episode_over = False
        self.road = ScenarioRoad(self.cfg.road, self.cfg.stop_line, self.cfg.simulation_frequency, self.np_random)
        self._create_ego()
        self._create_vehicles()
        self._create_traffic()
        self.recorder = MetricsRecorder(
            self.cfg.metrics,
            dt_s=1.0 / self.cfg.simulation_frequency,
            max_steps=self.cfg.max_decisions * self.cfg.frames_per_decision,
            event_time_s=self.cfg.event_start_s,
        )
        self.recorder.record_road(self.road, self.vehicle)

    def _create_ego(self) -> None:
        c = self.cfg
        dt = 1.0 / c.simulation_frequency
        lane_keeping = None if c.action.lateral else self.road.lane_index(c.target_lane)
        ego = LaggedVehicle(
            self.road,
            np.array([c.ego.x_m, self.road.lane_center_y_m(c.ego.lane)], dtype=np.float64),
            heading=0.0,
            speed=c.ego.speed_mps,
            actuator=make_actuator(c.ego.actuator, dt, c.action.mode),
            steering=SteeringActuator(c.ego.steering, dt) if c.action.lateral else None,
            lane_keeping=lane_keeping,
        )
        ego.color = EGO_COLOR
        self.road.vehicles.append(ego)
        self.vehicle = ego

    def _create_vehicles(self) -> None:
        """The scenario's scripted vehicles (config ``vehicles``)."""
        c = self.cfg
        dt = 1.0 / c.simulation_frequency
        for spec in c.vehicles:
            v = ScriptedVehicle(
                self.road,
                np.array([spec.x_m, self.road.lane_center_y_m(spec.lane)], dtype=np.float64),
                heading=0.0,
                speed=spec.speed_mps,
                lane_index=self.road.lane_index(spec.lane),
                timeline=spec.timeline,
                lane_changes=spec.lane_changes,
                actuator=make_actuator(spec.actuator, dt, "acceleration"),
                stop_at_x_m=spec.stop_at_x_m,
                stop_decel_mps2=spec.stop_decel_mps2,
            )
            v.color = SCRIPTED_COLOR
            self.road.vehicles.append(v)

    def _create_traffic(self) -> None:
        """Background IDM/MOBIL vehicles at random, non-overlapping positions."""
        t = self.cfg.traffic
        w = self.cfg.road.lane_width_m
        dt = 1.0 / self.cfg.simulation_frequency
        placed = 0
        for _ in range(50 * t.count):
            if placed == t.count:
                break
            lane = int(self.np_random.integers(self.cfg.road.lanes))
            x = float(self.np_random.uniform(*t.x_range_m))
            y = self.road.lane_center_y_m(lane)
            if any(abs(v.position[0] - x) < t.min_spacing_m and abs(v.position[1] - y) < w / 2
                   for v in self.road.vehicles):
                continue
            v = LaggedIDMVehicle(self.road, np.array([x, y]), 0.0, float(self.np_random.uniform(*t.speed_range_mps)))
            v.actuator = make_actuator(t.actuator, dt, "acceleration")
            v.actuator.reset(v.speed)
            self.road.vehicles.append(v)
            placed += 1
        if placed < t.count:  # the capacity check at load leaves room; a dense draw can still jam
            raise ConfigError(
                f"{self.cfg.scenario}: traffic.count: placed only {placed} of {t.count} vehicles in x_range_m "
                f"{list(t.x_range_m)} with min_spacing_m {t.min_spacing_m}; lower the count or widen the range"
            )

    # ------------------------------------------------------------------ stepping
    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self.recorder is None:
            raise RuntimeError("call reset() before step()")
        if self._episode_over:
            raise RuntimeError(
                "the episode is over (terminated or truncated); call reset() before step() "
                "(its metrics are in the last step's info['episode_metrics'])"
            )
        self.action_type.act(action)  # validates (NaN -> ValueError) and clips
        frames = self.cfg.frames_per_decision
        dt = 1.0 / self.cfg.simulation_frequency
        for frame in range(frames):
            crashed = self.vehicle.crashed
            self.road.act()
            self.road.step(dt)  # counts the step: road.sim_steps
            if not crashed:  # the samples end at the collision: after it highway-env stops the car (a = -v)
                self.recorder.record_road(self.road, self.vehicle)
            if frame < frames - 1:
                self._automatic_rendering()
        self.decision_steps += 1
        self.steps, self.time = self.sim_steps, self.time_s  # highway-env's attributes
        obs = self.observation_type.observe()
        reward = self._reward(action)
        terminated = self._is_terminated()
        truncated = self._is_truncated()
        info = self._info(obs, action)
        if terminated or truncated:
            self._episode_over = True
            info["episode_metrics"] = self.recorder.episode_metrics()
            if self.cfg.metrics.trace:
                info["episode_trace"] = self.recorder.trace()
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ clock
    @property
    def sim_steps(self) -> int:
        """Simulation steps since the reset (the road's clock; 0 before the first reset)."""
        return 0 if self.road is None else self.road.sim_steps

    @property
    def time_s(self) -> float:
        """Elapsed simulated time [s], from the integer step count (the road's clock)."""
        return 0.0 if self.road is None else self.road.time_s

    # ------------------------------------------------------------------ rewards, ends, info
    def _rewards(self, action: Any) -> dict[str, float]:
        """Reward terms of the last decision step (:func:`~av_mpc_env.rewards.reward_terms`)."""
        assert self.recorder is not None, "step() checks reset() was called"
        return reward_terms(self.road, self.vehicle, self.recorder, self.cfg)

    def _reward(self, action: Any) -> float:
        self._last_rewards = self._rewards(action)
        return total_reward(self._last_rewards, self.cfg.reward)

    def _is_terminated(self) -> bool:
        return bool(self.vehicle.crashed or self.road.off_road(self.vehicle))

    def _is_truncated(self) -> bool:
        end_of_road = self.vehicle.position[0] > self.cfg.road.length_m - ROAD_END_MARGIN_M
        return bool(self.decision_steps >= self.cfg.max_decisions or end_of_road)

    def _info(self, obs: Any, action: Any | None = None) -> dict[str, Any]:
        info = {
            "scenario": self.cfg.scenario,
            "time_s": self.time_s,
            "speed": float(self.vehicle.speed),
            "crashed": bool(self.vehicle.crashed),
            "dt_s": 1.0 / self.cfg.policy_frequency,
            "sim_dt_s": 1.0 / self.cfg.simulation_frequency,
            "action_scale": self.action_scale.to_info(),
            # step() computed the terms for the reward already; reset() has not
            "rewards": self._last_rewards if self.decision_steps else self._rewards(action),
        }
        if self.decision_steps == 0:  # reset: how to build a copy (e.g. to identify the actuator)
            info["env_id"] = self.spec.id if self.spec is not None else f"av_mpc_env/{self.scenario_name}-v0"
            info["env_config"] = self._copy_overrides()
        return info

    def _copy_overrides(self) -> dict[str, Any]:
        """The overrides that rebuild this episode's ego: the env's, plus the ego actuator of
        this episode's draw where the randomization changed it (an agent identifying the
        actuator on a copy must see the drawn lag, not the nominal one)."""
        overrides = copy.deepcopy(self._overrides)
        if self.cfg.ego.actuator != self.base_cfg.ego.actuator:
            overrides = deep_merge(overrides, {"ego": {"actuator": to_dict(self.cfg.ego.actuator)}})
        return overrides

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return super().render()
        if self.viewer is None:
            self.viewer = ScenarioViewer(self)
        return super().render()


#: The keys of ``reset(options=...)``: highway-env's ``AbstractEnv.reset`` reads ``"config"`` alone.
RESET_OPTIONS = ("config",)


def _check_reset_options(options: Any) -> None:
    """Refuse reset options this env would ignore: highway-env reads ``options["config"]``
    and skips any other key, so a typo (``{"configs": {...}}``) reset with the old config
    without a word, and a non-mapping raised a bare ``TypeError`` inside highway-env."""
    if options is None:
        return
    if not isinstance(options, Mapping):
        raise ConfigError(
            f"reset options: expected a mapping such as {{'config': {{...}}}} (or None), "
            f"got {type(options).__name__} {options!r}"
        )
    unknown = [key for key in options if key not in RESET_OPTIONS]
    if unknown:
        raise ConfigError(
            f"reset options: unknown key(s) {', '.join(map(repr, unknown))}; allowed: "
            f"{', '.join(map(repr, RESET_OPTIONS))} (overrides, applied as env.unwrapped.configure({{...}}) applies them)"
        )


def _kept(old: gym.Space | None, new: gym.Space) -> gym.Space:
    """``old`` if it describes the same data as ``new`` (same type, shape, dtype and bounds:
    its seeded random generator is kept), else ``new``."""
    return old if old is not None and type(old) is type(new) and old == new else new
