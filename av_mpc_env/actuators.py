"""Actuator models: how a command becomes the acceleration (or steering) a vehicle realises.

Pure numpy, independent of highway-env, stepped at the simulation period ``dt_s``.

Longitudinal actuators map ``(command, speed) -> realised acceleration [m/s^2]``:

* :class:`IdealActuator` - the command is realised at once (highway-env's behaviour). In
  velocity mode the speed command is reached in one simulation step, within the saturation.
* :class:`FirstOrderActuator` - the realised quantity (acceleration, or the speed in velocity
  mode) follows the command with time constant ``tau_s`` after an optional dead time, with
  jerk and acceleration saturation. Discretized exactly for a command held over one step:
  ``y[k+1] = y[k] + (1 - exp(-dt / tau)) (u[k - n_dead] - y[k])``, so a step command reaches
  63.2 % at ``t = tau`` (+ dead time).
* :class:`VelocityTrackingActuator` - the command is a speed; a low-level P speed loop
  ``a_des = clip(gain (v_cmd - v), a_min, a_max)`` feeds a first-order acceleration lag
  (``tau_s``) with jerk saturation: a non-linear, time-dependent speed response.

:class:`SteeringActuator` lags the steering angle (first order, ``tau_s``) with a rate limit.

At standstill the actuator state keeps following the command although the car does not move
(the vehicle stops the speed at zero, :func:`~av_mpc_env.vehicles.integrate_bicycle`): a brake
command held while standing leaves ``accel_mps2`` at the brake value (``a_brake``, e.g. -6
m/s^2) while the realised acceleration the vehicle reports (``ego.accel_mps2``, the
observations) is 0. A positive command ``a_cmd`` then first has to lift the state through
zero: with :class:`FirstOrderActuator` in acceleration mode the car starts to move
``t = dead_time_s + tau_s ln((a_cmd - a_brake) / a_cmd)`` after the command (0.69 s for -6 ->
+2 m/s^2 at ``tau_s`` 0.5 s), like a brake that is released before the drive engages. The
observations hold the realised acceleration and the command, not this state
(``ego.actuator.accel_mps2``). There is no anti-windup: clamping the state at 0 while standing
changes the published episodes that stop and move off (``stop-line``, and ``cut-in`` /
``leader-braking`` at small lags; README "Actuators").
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from av_mpc_env.config import ConfigError, nearest_steps, spec


@dataclass(frozen=True)
class ActuatorConfig:
    """Longitudinal actuator parameters (a config section, e.g. ``ego.actuator``)."""

    model: str = spec("first_order", choices=("ideal", "first_order", "velocity_tracking"))
    tau_s: float = spec(0.5, lo=0.0, hi=10.0, doc="time constant of the lag [s]")
    dead_time_s: float = spec(
        0.0, lo=0.0, hi=2.0, doc="pure delay before the lag [s], in whole simulation steps (the nearest, halves up)"
    )
    accel_limits_mps2: tuple[float, float] = spec(
        (-6.0, 4.0), lo=-20.0, hi=20.0, doc="realised acceleration saturation [m/s^2]"
    )
    jerk_limits_mps3: tuple[float, float] = spec(
        (-50.0, 50.0), lo=-1000.0, hi=1000.0, doc="realised jerk saturation [m/s^3]"
    )
    speed_loop_gain_1ps: float = spec(
        1.0, lo=0.0, lo_open=True, hi=50.0, doc="velocity_tracking P gain [1/s]"
    )

    def validate(self, where: str) -> None:
        lo, hi = self.accel_limits_mps2
        if not lo < 0.0 < hi:
            raise ConfigError(
                f"{where}.accel_limits_mps2: need low < 0 < high, got {list(self.accel_limits_mps2)}"
            )
        jlo, jhi = self.jerk_limits_mps3
        if not jlo < 0.0 < jhi:
            raise ConfigError(
                f"{where}.jerk_limits_mps3: need low < 0 < high, got {list(self.jerk_limits_mps3)}"
            )
        if self.model != "ideal" and self.tau_s <= 0.0:
            raise ConfigError(
                f"{where}.tau_s: {self.tau_s} is out of range for model {self.model!r}; "
                "allowed range (0, 10] (use model: ideal for no lag)"
            )

    def check_used(self, where: str, mode: str) -> None:
        """Refuse a setting this model ignores for commands in ``mode``, so that nothing is
        silently dropped: ``ideal`` has no lag, dead time or jerk limit, and ``first_order`` in
        velocity mode lags the speed, where a jerk limit would add an order to the response."""
        default = _DEFAULT_ACTUATOR
        if self.model == "ideal":
            for key, ignored in (("tau_s", self.tau_s != default.tau_s), ("dead_time_s", self.dead_time_s > 0.0)):
                if ignored:
                    raise ConfigError(
                        f"{where}.{key}: {getattr(self, key)} has no effect with model 'ideal' (no lag); "
                        f"use model: first_order, or leave {key} out"
                    )
        jerk_ignored = self.model == "ideal" or (self.model == "first_order" and mode == "velocity")
        if jerk_ignored and tuple(self.jerk_limits_mps3) != default.jerk_limits_mps3:
            raise ConfigError(
                f"{where}.jerk_limits_mps3: {list(self.jerk_limits_mps3)} has no effect with model "
                f"{self.model!r} in {mode} mode; jerk limits apply to first_order in acceleration mode "
                "and to velocity_tracking (or leave the default)"
            )


_DEFAULT_ACTUATOR = ActuatorConfig()


@dataclass(frozen=True)
class SteeringConfig:
    """Steering actuator parameters (``ego.steering``)."""

    tau_s: float = spec(0.1, lo=0.0, hi=5.0, doc="steering lag time constant [s], 0 = none")
    rate_limit_radps: float = spec(1.0, lo=0.0, lo_open=True, hi=100.0, doc="max |d delta/dt| [rad/s]")


class _Delay:
    """A FIFO of ``n`` simulation steps (pure dead time); ``n = 0`` passes through."""

    def __init__(self, n_steps: int, initial: float) -> None:
        self.buffer: deque[float] = deque([initial] * n_steps)

    def push(self, value: float) -> float:
        if not self.buffer:
            return value
        self.buffer.append(value)
        return self.buffer.popleft()


class LongitudinalActuator:
    """Base class: ``step(command, speed_mps) -> realised acceleration [m/s^2]``.

    :param config: actuator parameters.
    :param dt_s: simulation period [s].
    :param mode: ``"acceleration"`` (command in m/s^2) or ``"velocity"`` (command in m/s).
    """

    def __init__(self, config: ActuatorConfig, dt_s: float, mode: str) -> None:
        if mode not in ("acceleration", "velocity"):
            raise ConfigError(f"action.mode: {mode!r} is not allowed; choose 'acceleration' or 'velocity'")
        self.config = config
        self.dt_s = dt_s
        self.mode = mode
        self.accel_mps2 = 0.0  # realised acceleration, the actuator state
        self.command = 0.0  # last command received

    def reset(self, speed_mps: float, accel_mps2: float = 0.0) -> None:
        """Start at rest relative to the current motion (command = current state)."""
        self.accel_mps2 = accel_mps2
        self.command = speed_mps if self.mode == "velocity" else accel_mps2

    def step(self, command: float, speed_mps: float) -> float:
        raise NotImplementedError

    def _saturate(self, accel_des: float) -> float:
        """Apply jerk then acceleration saturation to a desired next acceleration."""
        c = self.config
        jlo, jhi = c.jerk_limits_mps3
        da = min(max(accel_des - self.accel_mps2, jlo * self.dt_s), jhi * self.dt_s)
        lo, hi = c.accel_limits_mps2
        self.accel_mps2 = min(max(self.accel_mps2 + da, lo), hi)
        return self.accel_mps2


class IdealActuator(LongitudinalActuator):
    """The command is realised immediately (within the acceleration saturation)."""

    def step(self, command: float, speed_mps: float) -> float:
        self.command = command
        accel = command if self.mode == "acceleration" else (command - speed_mps) / self.dt_s
        lo, hi = self.config.accel_limits_mps2
        self.accel_mps2 = min(max(accel, lo), hi)
        return self.accel_mps2


class FirstOrderActuator(LongitudinalActuator):
    """First-order lag on the acceleration (or on the speed in velocity mode), with dead time."""

    def __init__(self, config: ActuatorConfig, dt_s: float, mode: str) -> None:
        super().__init__(config, dt_s, mode)
        self.gain = 1.0 - math.exp(-dt_s / config.tau_s)  # exact ZOH step of the lag
        self.n_dead = nearest_steps(config.dead_time_s, dt_s)
        self._delay = _Delay(self.n_dead, 0.0)

    def reset(self, speed_mps: float, accel_mps2: float = 0.0) -> None:
        super().reset(speed_mps, accel_mps2)
        self._delay = _Delay(self.n_dead, self.command)

    def step(self, command: float, speed_mps: float) -> float:
        self.command = command
        u = self._delay.push(command)
        if self.mode == "acceleration":
            accel_des = self.accel_mps2 + self.gain * (u - self.accel_mps2)
            return self._saturate(accel_des)
        # Velocity mode: the lag acts on the speed, v[k+1] = v[k] + gain (u - v[k]); only the
        # acceleration saturation applies (a jerk limit would add an order to the response).
        lo, hi = self.config.accel_limits_mps2
        self.accel_mps2 = min(max(self.gain * (u - speed_mps) / self.dt_s, lo), hi)
        return self.accel_mps2


class VelocityTrackingActuator(LongitudinalActuator):
    """Speed command through a P speed loop with saturation and a lagged acceleration."""

    def __init__(self, config: ActuatorConfig, dt_s: float, mode: str) -> None:
        if mode != "velocity":
            raise ConfigError(
                "ego.actuator.model: 'velocity_tracking' needs action.mode 'velocity', got "
                f"{mode!r}; use 'first_order' or 'ideal' for acceleration commands"
            )
        super().__init__(config, dt_s, mode)
        self.gain = 1.0 - math.exp(-dt_s / config.tau_s)
        self._delay = _Delay(nearest_steps(config.dead_time_s, dt_s), 0.0)

    def reset(self, speed_mps: float, accel_mps2: float = 0.0) -> None:
        super().reset(speed_mps, accel_mps2)
        self._delay = _Delay(len(self._delay.buffer), self.command)

    def step(self, command: float, speed_mps: float) -> float:
        self.command = command
        u = self._delay.push(command)
        lo, hi = self.config.accel_limits_mps2
        accel_cmd = min(max(self.config.speed_loop_gain_1ps * (u - speed_mps), lo), hi)
        return self._saturate(self.accel_mps2 + self.gain * (accel_cmd - self.accel_mps2))


def make_actuator(config: ActuatorConfig, dt_s: float, mode: str = "acceleration") -> LongitudinalActuator:
    """The longitudinal actuator named by ``config.model``."""
    classes = {
        "ideal": IdealActuator,
        "first_order": FirstOrderActuator,
        "velocity_tracking": VelocityTrackingActuator,
    }
    return classes[config.model](config, dt_s, mode)


class SteeringActuator:
    """First-order steering lag with a rate limit: ``step(command_rad) -> angle [rad]``."""

    def __init__(self, config: SteeringConfig, dt_s: float) -> None:
        self.config = config
        self.dt_s = dt_s
        self.gain = 1.0 if config.tau_s == 0.0 else 1.0 - math.exp(-dt_s / config.tau_s)
        self.angle_rad = 0.0

    def reset(self, angle_rad: float = 0.0) -> None:
        self.angle_rad = angle_rad

    def step(self, command_rad: float) -> float:
        max_step = self.config.rate_limit_radps * self.dt_s
        d = self.gain * (command_rad - self.angle_rad)
        self.angle_rad += min(max(d, -max_step), max_step)
        return self.angle_rad
