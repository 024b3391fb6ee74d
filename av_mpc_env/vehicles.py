"""Vehicles whose commands pass through actuator models, on highway-env's ``Vehicle``.

* :class:`LaggedVehicle` - the ego (and any vehicle given an actuator): the acceleration or
  speed command goes through a :mod:`~av_mpc_env.actuators` model and the steering command
  through a steering lag before highway-env's kinematic bicycle integrates them. Braking never
  reverses the car: the speed stops at zero, while the actuator state keeps following the
  command (a held brake delays the move-off, :mod:`~av_mpc_env.actuators`). Optionally it keeps a lane itself
  (``lane_keeping``), which the longitudinal-only action mode uses.
* :class:`ScriptedVehicle` - follows an acceleration timeline and changes lane at scripted
  times. It has no MOBIL logic, so nothing can revoke its lane change.
* :class:`LaggedIDMVehicle` - background traffic: highway-env's IDM/MOBIL, optionally lagged,
  also never reversing.

Time is kept as an integer count of simulation steps (``t = steps * dt``), never as a float sum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from highway_env.road.road import LaneIndex, Road
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle

from av_mpc_env.actuators import (
    ActuatorConfig,
    LongitudinalActuator,
    SteeringActuator,
    SteeringConfig,
    make_actuator,
)
from av_mpc_env.config import spec

#: highway-env's speed cap (``Vehicle.MAX_SPEED``) [m/s]: :func:`integrate_bicycle` clips every
#: vehicle's speed there, so no speed in a config may ask for more (a faster start would be
#: clipped in the first step and read as a 750 m/s^2 deceleration in the metrics).
MAX_SPEED_MPS = float(Vehicle.MAX_SPEED)


def integrate_bicycle(vehicle: Vehicle, accel_mps2: float, steering_rad: float, dt_s: float) -> float:
    """One explicit-Euler step of highway-env's kinematic bicycle, without reversing.

    Same equations as ``highway_env.vehicle.kinematics.Vehicle.step`` (slip angle
    ``beta = atan(tan(delta) / 2)``), scalar math instead of small numpy arrays. If the
    acceleration would take the speed below zero, the car stops exactly at zero.

    :return: the realised acceleration over the step [m/s^2].
    """
    beta = math.atan(0.5 * math.tan(steering_rad))
    speed = vehicle.speed
    vehicle.position[0] += speed * math.cos(vehicle.heading + beta) * dt_s
    vehicle.position[1] += speed * math.sin(vehicle.heading + beta) * dt_s
    if vehicle.impact is not None:  # highway-env's collision response
        vehicle.position += vehicle.impact
        vehicle.crashed = True
        vehicle.impact = None
    vehicle.heading += speed * math.sin(beta) / (vehicle.LENGTH / 2) * dt_s
    new_speed = min(max(speed + accel_mps2 * dt_s, 0.0), vehicle.MAX_SPEED)
    vehicle.speed = new_speed
    vehicle.on_state_update()
    return (new_speed - speed) / dt_s


class LaggedVehicle(Vehicle):
    """A highway-env vehicle driven through actuator models.

    :param actuator: longitudinal actuator (command -> realised acceleration). The default, for
        highway-env utilities that rebuild vehicles from (road, position, heading, speed), is
        ideal at 50 Hz; the scenarios always pass one built for their simulation period.
    :param steering: steering actuator, or ``None`` for ideal steering.
    :param lane_keeping: if set, the vehicle steers itself to this lane's centre each
        simulation step (highway-env's lateral controller) and ignores steering commands.
    """

    def __init__(
        self,
        road: Road,
        position: np.ndarray,
        heading: float = 0.0,
        speed: float = 0.0,
        actuator: LongitudinalActuator | None = None,
        steering: SteeringActuator | None = None,
        lane_keeping: LaneIndex | None = None,
    ) -> None:
        super().__init__(road, position, heading, speed)
        dt = 1.0 / 50.0
        self.actuator = actuator or make_actuator(ActuatorConfig(model="ideal"), dt)
        self.steering_actuator = steering
        self.lane_keeping = lane_keeping
        self.actuator.reset(speed)
        self.accel_mps2 = 0.0  # realised acceleration over the last step
        self.steering_rad = 0.0  # realised steering angle
        self.longitudinal_command = self.actuator.command
        self.steering_command = 0.0
        self.sim_steps = 0

    @property
    def yaw_rate_radps(self) -> float:
        beta = math.atan(0.5 * math.tan(self.steering_rad))
        return self.speed * math.sin(beta) / (self.LENGTH / 2)

    def act(self, action: dict | None = None) -> None:
        """Store commands: ``{"longitudinal": a [m/s^2] or v [m/s], "steering": delta [rad]}``."""
        if action:
            self.longitudinal_command = float(action.get("longitudinal", self.longitudinal_command))
            self.steering_command = float(action.get("steering", self.steering_command))

    def step(self, dt: float) -> None:
        """One simulation step of ``dt`` [s]: actuators, then the bicycle.

        At standstill a negative realised acceleration is cut to 0 by the bicycle
        (``self.accel_mps2``), not in the actuator: its state (``self.actuator.accel_mps2``)
        keeps following a brake command, and a later positive command moves the car only once
        that state is above 0 (the move-off delay in :mod:`~av_mpc_env.actuators`). Kept so:
        an anti-windup changes published episodes.
        """
        accel = self.actuator.step(self._longitudinal_command_now(), self.speed)
        steer_cmd = self._steering_command_now()
        if self.steering_actuator is not None:
            self.steering_rad = self.steering_actuator.step(steer_cmd)
        else:
            self.steering_rad = steer_cmd
        if self.crashed:  # as highway-env: a crashed car brakes (a = -v) and stops steering
            accel, self.steering_rad = -1.0 * self.speed, 0.0
        self.accel_mps2 = integrate_bicycle(self, accel, self.steering_rad, dt)
        self.sim_steps += 1

    def _longitudinal_command_now(self) -> float:
        return self.longitudinal_command

    def _steering_command_now(self) -> float:
        if self.lane_keeping is None:
            return self.steering_command
        return self._steer_to_lane(self.lane_keeping)

    def _steer_to_lane(self, lane_index: LaneIndex) -> float:
        # highway-env's cascaded lateral controller, applied to this vehicle.
        return ControlledVehicle.steering_control(self, lane_index)

    # attributes ControlledVehicle.steering_control reads
    KP_LATERAL = ControlledVehicle.KP_LATERAL
    KP_HEADING = ControlledVehicle.KP_HEADING
    TAU_PURSUIT = ControlledVehicle.TAU_PURSUIT
    MAX_STEERING_ANGLE = ControlledVehicle.MAX_STEERING_ANGLE


@dataclass(frozen=True)
class AccelSegment:
    """From ``t_s`` on, command ``accel_mps2`` until the speed reaches ``until_speed_mps``."""

    t_s: float = spec(0.0, lo=0.0)
    accel_mps2: float = spec(0.0, lo=-20.0, hi=20.0)
    until_speed_mps: float | None = spec(None, lo=0.0, hi=MAX_SPEED_MPS)


@dataclass(frozen=True)
class LaneChange:
    """At ``t_s``, steer to lane ``to_lane`` (cannot be revoked)."""

    t_s: float = spec(0.0, lo=0.0)
    to_lane: int = spec(0, lo=0)


class ScriptedVehicle(LaggedVehicle):
    """Follows an acceleration timeline and scripted lane changes, non-reactively.

    Between segments the acceleration is held; a segment with ``until_speed_mps`` ends
    (acceleration 0) once that speed is reached. Lane keeping is always on: the lateral target
    is the initial lane until the first scripted lane change.
    """

    def __init__(
        self,
        road: Road,
        position: np.ndarray,
        heading: float,
        speed: float,
        lane_index: LaneIndex,
        timeline: tuple[AccelSegment, ...] = (),
        lane_changes: tuple[LaneChange, ...] = (),
        actuator: LongitudinalActuator | None = None,
        stop_at_x_m: float | None = None,
        stop_decel_mps2: float = -1.47,
    ) -> None:
        super().__init__(road, position, heading, speed, actuator=actuator, lane_keeping=lane_index)
        self.timeline = tuple(sorted(timeline, key=lambda s: s.t_s))
        self.lane_changes = tuple(sorted(lane_changes, key=lambda c: c.t_s))
        self.stop_at_x_m = stop_at_x_m
        self.stop_decel_mps2 = stop_decel_mps2
        self._stopping = False
        self._segment_done = False
        self._segment: AccelSegment | None = None

    def _time_s(self) -> float:
        return self.sim_steps * self.actuator.dt_s

    def _longitudinal_command_now(self) -> float:
        stop = self._stop_command()
        return self._timeline_command() if stop is None else stop

    def _stop_command(self) -> float | None:
        """Brake at ``stop_decel_mps2`` to stop the front bumper at ``stop_at_x_m``.

        Braking starts when the remaining distance equals the stopping distance at that
        deceleration; from then on the deceleration is ``v^2 / (2 remaining)`` (about
        ``stop_decel_mps2``), which removes the discretization error of the start.
        """
        if self.stop_at_x_m is None:
            return None
        remaining = self.stop_at_x_m - (self.position[0] + self.LENGTH / 2)
        v = self.speed
        if not self._stopping and remaining > v * v / (2.0 * abs(self.stop_decel_mps2)):
            return None
        self._stopping = True
        if v <= 1e-3:
            return 0.0
        return -min(v * v / (2.0 * max(remaining, 0.05)), 3.0 * abs(self.stop_decel_mps2))

    def _timeline_command(self) -> float:
        t = self._time_s()
        active = [s for s in self.timeline if s.t_s <= t + 1e-9]
        seg = active[-1] if active else None
        if seg is not self._segment:
            self._segment, self._segment_done = seg, False
        if seg is None or self._segment_done:
            return 0.0
        if seg.until_speed_mps is not None:
            reached = self.speed <= seg.until_speed_mps if seg.accel_mps2 < 0 else self.speed >= seg.until_speed_mps
            if reached:
                self._segment_done = True
                return 0.0
        return seg.accel_mps2

    def _steering_command_now(self) -> float:
        t = self._time_s()
        for change in self.lane_changes:
            if change.t_s <= t + 1e-9:
                _from, _to, _ = self.lane_keeping  # type: ignore[misc]
                self.lane_keeping = (_from, _to, change.to_lane)
        return self._steer_to_lane(self.lane_keeping)


class LaggedIDMVehicle(IDMVehicle):
    """highway-env's IDM/MOBIL vehicle with an optional actuator lag; never reverses."""

    actuator: LongitudinalActuator | None = None
    accel_mps2: float = 0.0

    def step(self, dt: float) -> None:
        self.timer += dt
        self.clip_actions()
        accel = self.action["acceleration"]
        if self.actuator is not None:
            accel = self.actuator.step(accel, self.speed)
        self.accel_mps2 = integrate_bicycle(self, accel, self.action["steering"], dt)


__all__ = [
    "AccelSegment",
    "LaggedIDMVehicle",
    "LaggedVehicle",
    "LaneChange",
    "ScriptedVehicle",
    "SteeringConfig",
    "integrate_bicycle",
]
