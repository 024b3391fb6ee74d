"""The continuous action type shared by every agent (see :mod:`av_mpc_env.action_scale`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.envs.common.action import ActionType

from av_mpc_env.action_scale import ActionScale
from av_mpc_env.env_config import ActionConfig
from av_mpc_env.vehicles import LaggedVehicle


class LongitudinalLateralAction(ActionType):
    """``Box(-1, 1, (2,))`` [longitudinal, steering], or ``(1,)`` when ``action.lateral`` is off.

    The normalized action is clipped to [-1, 1], scaled to physical commands and stored on the
    ego, whose actuators realise them during the following simulation steps.

    :param env: the env whose ``vehicle`` (the ego) receives the commands.
    :param a: the scenario's action settings.
    """

    def __init__(self, env: AbstractEnv, a: ActionConfig, **kwargs: object) -> None:
        super().__init__(env)
        lon_range = a.accel_range_mps2 if a.mode == "acceleration" else a.speed_range_mps
        self.scale = ActionScale(
            mode=a.mode,
            longitudinal_range=(float(lon_range[0]), float(lon_range[1])),
            max_steering_rad=a.max_steering_rad,
            lateral=a.lateral,
        )
        self.last_action = np.zeros(self.scale.shape, dtype=np.float32)

    def space(self) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, shape=self.scale.shape, dtype=np.float32)

    @property
    def vehicle_class(self) -> Callable:
        return LaggedVehicle

    def act(self, action: np.ndarray) -> None:
        """Raises ``ValueError`` for NaN/inf or a wrong shape; clips out-of-range values."""
        longitudinal, steering = self.scale.to_physical(action)
        self.last_action = np.asarray(action, dtype=np.float32)
        self.controlled_vehicle.act({"longitudinal": longitudinal, "steering": steering})
