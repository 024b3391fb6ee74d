"""Layout of the ``scene`` observation and a named, read-only view on it.

The ``scene`` observation is a :class:`gymnasium.spaces.Dict` of float64 arrays holding
*physical* (SI, unnormalized) values in the road frame: x along the road [m], y across it [m]
(lane ``i`` is centred at ``y = i * lane_width``), heading [rad] from the +x axis.

Keys and shapes (``V`` = ``observation.vehicles_count``, ``L`` = number of lanes):

========== ============ ================================================================
key        shape        fields (in this order)
========== ============ ================================================================
ego        (len(EGO),)  :data:`EGO_FIELDS`
vehicles   (V, len(VEH)) :data:`VEHICLE_FIELDS`, one row per other vehicle within the
                        perception range, nearest first; absent rows are all zero
lanes      (L, 3)       :data:`LANE_FIELDS`, lane 0 first
stop_line  (3,)         :data:`STOP_LINE_FIELDS`; all zero without a stop line
task       (3,)         :data:`TASK_FIELDS`
time       (1,)         elapsed time [s]: simulation steps / ``simulation_frequency``
                        (= decision steps / ``policy_frequency`` at every observation)
========== ============ ================================================================

Perception is perfect but honest: everything here is observable now; no future scripted event
(a planned cut-in, a braking time) is ever exposed.

Use :class:`SceneView` to read fields by name instead of by index::

    view = SceneView(obs)
    view.ego("speed_mps"); view.vehicles("x_m")  # -> array of shape (V,)
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

EGO_FIELDS: tuple[str, ...] = (
    "x_m",  # centre position along the road
    "y_m",  # centre position across the road
    "heading_rad",
    "speed_mps",
    "accel_mps2",  # realised longitudinal acceleration (actuator output)
    "steering_rad",  # realised front-wheel steering angle (actuator output)
    "yaw_rate_radps",
    "accel_command_mps2",  # last longitudinal command received, converted to m/s^2 (or
    # the speed command in m/s in velocity mode)
    "lane",  # index of the closest lane
    "length_m",
    "width_m",
)
VEHICLE_FIELDS: tuple[str, ...] = (
    "presence",  # 1 for a real vehicle, 0 for padding
    "x_m",
    "y_m",
    "heading_rad",
    "speed_mps",
    "accel_mps2",  # realised acceleration over the last simulation step
    "lane",
    "length_m",
    "width_m",
)
LANE_FIELDS: tuple[str, ...] = ("center_y_m", "width_m", "speed_limit_mps")
STOP_LINE_FIELDS: tuple[str, ...] = (
    "present",  # 1 if the scenario has a stop line (else the row is all zero)
    "x_m",  # position of the line along the road (front bumper must stay behind it)
    "red",  # 1 while the light is red
)
TASK_FIELDS: tuple[str, ...] = (
    "target_lane",  # lane the ego should drive in now (its own lane when none is asked)
    "return_lane",  # lane to come back to after an overtake, -1 if none
    "desired_speed_mps",  # cruise speed the ego should hold when unconstrained
)

EGO = {name: i for i, name in enumerate(EGO_FIELDS)}
VEH = {name: i for i, name in enumerate(VEHICLE_FIELDS)}
LANE = {name: i for i, name in enumerate(LANE_FIELDS)}
STOP = {name: i for i, name in enumerate(STOP_LINE_FIELDS)}
TASK = {name: i for i, name in enumerate(TASK_FIELDS)}


class SceneView:
    """Named access to one ``scene`` observation (no copies are made).

    :param obs: a ``scene`` observation, or a Dict observation that holds one under ``"scene"``.
    """

    def __init__(self, obs: Mapping[str, np.ndarray]) -> None:
        if "scene" in obs:
            obs = obs["scene"]  # type: ignore[assignment]
        self.obs = obs

    def ego(self, field: str) -> float:
        """One ego field, e.g. ``view.ego("speed_mps")``."""
        return float(self.obs["ego"][EGO[field]])

    def vehicles(self, field: str, present_only: bool = True) -> np.ndarray:
        """One field of all other vehicles, shape (V,) or (n_present,)."""
        rows = self.obs["vehicles"]
        if present_only:
            rows = rows[rows[:, VEH["presence"]] > 0.5]
        return rows[:, VEH[field]]

    def lane(self, field: str) -> np.ndarray:
        """One field of every lane, shape (L,)."""
        return self.obs["lanes"][:, LANE[field]]

    def stop_line(self, field: str) -> float:
        return float(self.obs["stop_line"][STOP[field]])

    def task(self, field: str) -> float:
        return float(self.obs["task"][TASK[field]])

    @property
    def time_s(self) -> float:
        return float(self.obs["time"][0])

    @property
    def n_lanes(self) -> int:
        return int(self.obs["lanes"].shape[0])


#: The keys of a ``scene`` observation (see the table above).
SCENE_KEYS = ("ego", "vehicles", "lanes", "stop_line", "task", "time")


def require_scene_space(space: object, reader: str) -> None:
    """Raise a ``ValueError`` that says what to do unless ``space`` holds a ``scene`` observation
    (the ``scene`` Dict, or the ``both`` Dict with one under ``"scene"``).

    Why: an agent that reads the scene would otherwise fail only at its first ``act``, with an
    index error deep inside (the default observation is ``kinematics``, a Box).

    :param reader: who needs it, for the message (e.g. the agent's name).
    """
    keys = getattr(space, "spaces", None)
    if isinstance(keys, Mapping) and "scene" in keys:
        keys = getattr(keys["scene"], "spaces", None)
    if isinstance(keys, Mapping) and all(k in keys for k in SCENE_KEYS):
        return
    raise ValueError(
        f"{reader} reads the 'scene' observation, but the env's observation space is {space}; make the env "
        "with gym.make(env_id, config={'observation': {'type': 'scene'}}) (or 'both')"
    )
