"""Fast observations built with numpy from the simulator state (no pandas).

* :class:`SceneObservation` - the physical ``scene`` Dict for MPC agents
  (layout in :mod:`av_mpc_env.scene`).
* :class:`KinematicsObservation` - a flat, normalized float32 vector for RL agents:
  ``EGO_FEATURES`` followed by ``vehicles_count`` blocks of ``VEHICLE_FEATURES`` (nearest
  first, vehicles behind included, absent slots zero), every entry clipped to [-1, 1].
* :class:`BothObservation` - ``Dict(kinematics=..., scene=...)``, so one evaluation run can
  serve agents that need either.

Each observation is a function of the road (:class:`~av_mpc_env.road.ScenarioRoad`: lanes,
vehicles, stop line, clock), the ego and the scenario config (:func:`scene_observation`,
:func:`kinematics_observation`); the :class:`~highway_env.envs.common.observation.ObservationType`
classes only hand the env's current road and ego to them, as highway-env's ``observe()`` takes
no argument.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.envs.common.observation import ObservationType

from av_mpc_env.env_config import ScenarioConfig
from av_mpc_env.road import ScenarioRoad
from av_mpc_env.scene import EGO_FIELDS, VEHICLE_FIELDS
from av_mpc_env.vehicles import LaggedVehicle

#: Ego block of the kinematics vector (scales in :meth:`KinematicsObservation.observe`).
EGO_FEATURES: tuple[str, ...] = (
    "speed",  # / 40 m/s
    "accel",  # / 6 m/s^2
    "lane_offset",  # (y - centre of closest lane) / lane width
    "heading",  # / (pi / 2)
    "stop_line_distance",  # (stop line - front bumper) / perception range, 1 if none or green
    "light_red",
    "target_lane_offset",  # (target lane - current lane) / lanes
)
VEHICLE_FEATURES: tuple[str, ...] = ("presence", "dx", "dy", "dvx", "dvy", "heading")
SPEED_SCALE_MPS = 40.0
ACCEL_SCALE_MPS2 = 6.0


class SceneObservation(ObservationType):
    """Physical state Dict; see :mod:`av_mpc_env.scene` for keys and fields.

    :param env: the env whose ``road`` and ``vehicle`` (the ego) are observed.
    :param cfg: the episode's scenario config (spaces and perception settings).
    """

    def __init__(self, env: AbstractEnv, cfg: ScenarioConfig, **kwargs: object) -> None:
        super().__init__(env)
        self.cfg = cfg

    def space(self) -> spaces.Dict:
        """Finite physical bounds per field (a crash's deceleration fits in +-100 m/s^2)."""
        cfg = self.cfg
        V, L = cfg.observation.vehicles_count, cfg.road.lanes
        x = (-2000.0, cfg.road.length_m + 2000.0)
        y = (-50.0, L * cfg.road.lane_width_m + 50.0)
        heading, size, lane = (-np.pi, np.pi), (0.0, 50.0), (0.0, L - 1.0)
        speed, accel = (0.0, 100.0), (-100.0, 100.0)
        ego = {"x_m": x, "y_m": y, "heading_rad": heading, "speed_mps": speed, "accel_mps2": accel,
               "steering_rad": (-np.pi / 2, np.pi / 2), "yaw_rate_radps": (-20.0, 20.0),
               "accel_command_mps2": accel, "lane": lane, "length_m": size, "width_m": size}
        veh = {"presence": (0.0, 1.0), "x_m": x, "y_m": y, "heading_rad": heading, "speed_mps": speed,
               "accel_mps2": accel, "lane": lane, "length_m": size, "width_m": size}
        veh_lo, veh_hi = _bounds(VEHICLE_FIELDS, veh)
        return spaces.Dict(
            {
                "ego": _box(*_bounds(EGO_FIELDS, ego)),
                "vehicles": _box(np.tile(veh_lo, (V, 1)), np.tile(veh_hi, (V, 1))),
                "lanes": _box(np.tile([-50.0, 0.0, 0.0], (L, 1)), np.tile([y[1], 20.0, 100.0], (L, 1))),
                "stop_line": _box(np.array([0.0, x[0], 0.0]), np.array([1.0, x[1], 1.0])),
                "task": _box(np.array([0.0, -1.0, 0.0]), np.array([L - 1.0, L - 1.0, 100.0])),
                "time": _box(np.zeros(1), np.array([cfg.duration_s + 10.0])),
            }
        )

    def observe(self) -> dict[str, np.ndarray]:
        return scene_observation(self.env.road, self.env.vehicle, self.cfg)


def scene_observation(road: ScenarioRoad, ego: LaggedVehicle, cfg: ScenarioConfig) -> dict[str, np.ndarray]:
    """The ``scene`` Dict (:mod:`av_mpc_env.scene`) of ``ego`` on ``road`` now.

    Without a stop line (``stop_line.enabled: false``) its row is all zero, as an absent
    vehicle's is: a disabled line's ``x_m`` is not checked against the road (a config without
    a line keeps the default 200 m, also on a shorter road), so reporting it could leave the
    observation space (``x_m: 5000`` on a 1000 m road), and it describes nothing on the road.
    """
    ego_row = np.array(
        [
            ego.position[0],
            ego.position[1],
            _wrap(ego.heading),
            ego.speed,
            ego.accel_mps2,
            ego.steering_rad,
            ego.yaw_rate_radps,
            ego.actuator.command,
            road.lane_of(ego.position[1]),
            ego.LENGTH,
            ego.WIDTH,
        ],
        dtype=np.float64,
    )
    obs_cfg = cfg.observation
    vehicles = np.zeros((obs_cfg.vehicles_count, len(VEHICLE_FIELDS)))
    for row, v in zip(vehicles, road.nearby_vehicles(ego, obs_cfg.perception_range_m, obs_cfg.vehicles_count)):
        row[:] = (1.0, v.position[0], v.position[1], _wrap(v.heading), v.speed,
                  getattr(v, "accel_mps2", 0.0), road.lane_of(v.position[1]), v.LENGTH, v.WIDTH)
    stop_line = road.stop_line
    stop_row = (1.0, stop_line.x_m, float(road.light_red)) if stop_line.enabled else (0.0, 0.0, 0.0)
    return {
        "ego": ego_row,
        "vehicles": vehicles,
        "lanes": road.lanes_table(),
        "stop_line": np.array(stop_row, dtype=np.float64),
        "task": np.array(task_row(cfg), dtype=np.float64),
        "time": np.array([road.time_s], dtype=np.float64),
    }


def task_row(cfg: ScenarioConfig) -> tuple[float, float, float]:
    """The ``task`` row (:data:`~av_mpc_env.scene.TASK_FIELDS`): target lane, return lane
    (-1 if none), desired speed [m/s]."""
    t = cfg.task
    return (float(cfg.target_lane), -1.0 if t.return_lane is None else float(t.return_lane), cfg.desired_speed_mps)


def _bounds(fields: tuple[str, ...], table: dict[str, tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    return np.array([table[f][0] for f in fields]), np.array([table[f][1] for f in fields])


def _box(low: np.ndarray, high: np.ndarray) -> spaces.Box:
    return spaces.Box(np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64), dtype=np.float64)


def _wrap(angle_rad: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle_rad + np.pi) % (2 * np.pi) - np.pi


class KinematicsObservation(ObservationType):
    """Normalized flat vector of the ego and its nearest vehicles (front and behind).

    :param env: the env whose ``road`` and ``vehicle`` (the ego) are observed.
    :param cfg: the episode's scenario config (sizes, scales and perception settings).
    """

    def __init__(self, env: AbstractEnv, cfg: ScenarioConfig, **kwargs: object) -> None:
        super().__init__(env)
        self.cfg = cfg

    def space(self) -> spaces.Box:
        n = len(EGO_FEATURES) + self.cfg.observation.vehicles_count * len(VEHICLE_FEATURES)
        return spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)

    def observe(self) -> np.ndarray:
        return kinematics_observation(self.env.road, self.env.vehicle, self.cfg)


def kinematics_observation(road: ScenarioRoad, ego: LaggedVehicle, cfg: ScenarioConfig) -> np.ndarray:
    """The kinematics vector (``EGO_FEATURES`` + ``vehicles_count`` x ``VEHICLE_FEATURES``,
    float32 in [-1, 1]) of ``ego`` on ``road`` now."""
    width = cfg.road.lane_width_m
    rng = cfg.observation.perception_range_m
    lane = road.lane_of(ego.position[1])
    if road.stop_line.enabled and road.light_red:
        stop = (road.stop_line.x_m - ego.position[0] - ego.LENGTH / 2) / rng
    else:
        stop = 1.0
    ego_block = [
        ego.speed / SPEED_SCALE_MPS,
        ego.accel_mps2 / ACCEL_SCALE_MPS2,
        (ego.position[1] - lane * width) / width,
        ego.heading / (np.pi / 2),
        stop,
        float(road.light_red),
        (cfg.target_lane - lane) / cfg.road.lanes,
    ]
    V = cfg.observation.vehicles_count
    others = np.zeros((V, len(VEHICLE_FEATURES)))
    ev = ego.velocity
    y_scale = cfg.road.lanes * width
    for row, v in zip(others, road.nearby_vehicles(ego, rng, V)):
        vel = v.velocity
        row[:] = (
            1.0,
            (v.position[0] - ego.position[0]) / rng,
            (v.position[1] - ego.position[1]) / y_scale,
            (vel[0] - ev[0]) / SPEED_SCALE_MPS,
            (vel[1] - ev[1]) / SPEED_SCALE_MPS,
            v.heading / (np.pi / 2),
        )
    obs = np.concatenate([np.asarray(ego_block), others.ravel()])
    return np.clip(obs, -1.0, 1.0).astype(np.float32)


class BothObservation(ObservationType):
    """``Dict(kinematics=..., scene=...)``."""

    def __init__(self, env: AbstractEnv, cfg: ScenarioConfig, **kwargs: object) -> None:
        super().__init__(env)
        self.kinematics = KinematicsObservation(env, cfg)
        self.scene = SceneObservation(env, cfg)

    def space(self) -> spaces.Dict:
        return spaces.Dict({"kinematics": self.kinematics.space(), "scene": self.scene.space()})

    def observe(self) -> dict[str, object]:
        return {"kinematics": self.kinematics.observe(), "scene": self.scene.observe()}
