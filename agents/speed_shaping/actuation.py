"""From a planned jerk profile to the env's action: timing, actuator-lag compensation, steering.

**Horizon step vs decision period.** The MPC plans piecewise-constant jerk on the horizon grid
(``dt_h = 7/30`` s), the agent decides every ``dt`` (``info["dt_s"]``, 0.1 s by default). We
keep the paper's uniform grid and use the plan in continuous time: with constant jerk ``u[0]``
on the first interval, the planned acceleration at the next decision is exactly
``a_plan(dt) = a0 + u[0] dt`` (no approximation when ``dt <= dt_h``; :func:`plan_accel_at`
handles any ``t`` by walking the intervals). Only this first ``dt`` of the plan is applied;
the MPC re-plans from the new measurement. The alternative (a first interval of length ``dt``)
would change eq. (2) for one step and make the horizon length depend on the env; the
interpolation keeps the QP identical to the paper's and independent of the env's rate.

**Actuator coupling.** The ego's actuator is a first-order lag ``a' = (a_cmd - a) / tau``,
simulated with the command held over each step. To make the *realised* acceleration reach
the planned ``a_plan(dt)`` after one decision period from the measured ``a0``, invert the lag
exactly over ``dt`` (:func:`lag_compensated_command`):

    a_cmd = a0 + (a_plan(dt) - a0) / (1 - exp(-dt / tau))
          ~ a_plan(dt) + tau * u[0] - u[0] dt / 2            (first order in dt / tau)

i.e. the familiar ``a_plan + tau * jerk`` lead term, made exact for the held command. ``tau =
0`` disables the compensation (``a_cmd = a_plan(dt)``).

**Dead time** [ours; the paper has none]. With a pure delay ``T_d`` before the lag, the
command issued now acts only from ``t + T_d``; the commands issued over ``[t - T_d, t)`` act
until then. :class:`DeadTimePredictor` keeps those commands and predicts, exactly for the
first-order lag with held commands, the state ``[d, v, a]`` at ``t + T_d`` from the measured
speed and acceleration (as :mod:`agents.am_mpc.model` does with its delay buffer). The MPC
then plans from that predicted state (``d`` relative to the current position, so the
distance limits keep their meaning; a moving leader's limits, computed from now, are then
conservative by ``T_d``), and the lag inversion starts from the predicted acceleration.
Commands issued before the episode are taken as 0 (the env's delay line starts empty).

**Identification.** ``actuator.model: identified`` fits ``tau`` and ``T_d`` at reset on a copy
of the env in acceleration mode (:func:`agents.actuator_id.identify_from_info`);
:func:`resolve_lag` returns the :class:`LagModel` the agent then uses.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.lateral import lane_keeping_action
from av_mpc_env.action_scale import ActionScale
from av_mpc_env.scene import SceneView


def plan_accel_at(a0: float, u: np.ndarray, dt_h: float, t: float) -> tuple[float, float]:
    """Planned acceleration [m/s^2] and jerk [m/s^3] at time ``t`` [s] after the plan start.

    :param a0: the plan's initial acceleration. :param u: piecewise-constant jerk (N,).
    Beyond the horizon the final acceleration is held (jerk 0).
    """
    n_full = int(min(math.floor(t / dt_h + 1e-12), len(u)))
    a = a0 + dt_h * float(np.sum(u[:n_full]))
    if n_full >= len(u):
        return a, 0.0
    return a + u[n_full] * (t - n_full * dt_h), float(u[n_full])


def plan_state_at(x0: np.ndarray, u: np.ndarray, dt_h: float, t: np.ndarray) -> np.ndarray:
    """Planned ``[d, v, a]`` at times ``t`` (M,) [s], exact for piecewise-constant jerk, (3, M)."""
    out = np.empty((3, len(t)))
    for j, tj in enumerate(t):
        d, v, a = (float(x) for x in x0)
        remaining = float(tj)
        for uk in u:
            h = min(dt_h, remaining)
            if h <= 0.0:
                break
            d, v, a = d + v * h + a * h * h / 2 + uk * h**3 / 6, v + a * h + uk * h * h / 2, a + uk * h
            remaining -= h
        if remaining > 0.0:  # past the horizon: hold the final acceleration
            d, v = d + v * remaining + a * remaining**2 / 2, v + a * remaining
        out[:, j] = (d, v, a)
    return out


def lag_compensated_command(a0: float, a_target: float, dt: float, tau: float) -> float:
    """Command [m/s^2] held over ``dt`` that brings a first-order lag from ``a0`` to ``a_target``."""
    if tau <= 0.0:
        return a_target
    return a0 + (a_target - a0) / (1.0 - math.exp(-dt / tau))


@dataclass(frozen=True)
class LagModel:
    """The actuator the agent compensates: lag ``tau_s`` [s] (0: none) after ``dead_time_s`` [s]."""

    tau_s: float
    dead_time_s: float
    identified: bool = False


def resolve_lag(model_cfg: Any, sysid_cfg: Any, info: dict[str, Any]) -> LagModel:
    """The lag model of a speed-shaping agent for the env of a reset ``info``.

    :param model_cfg: :class:`~agents.speed_shaping.config.ActuatorModelConfig` (as resolved by
        ``SpeedShapingConfig.actuator_model``). :param sysid_cfg: its ``SysIdConfig``.
    ``identified`` falls back to the configured values when the info names no env; a dead
    time is used only with ``compensate_dead_time``.
    """
    from agents.actuator_id import identify_from_info  # noqa: PLC0415

    if model_cfg.model == "none":
        return LagModel(0.0, 0.0)
    tau, dead, identified = model_cfg.tau_s, model_cfg.dead_time_s, False
    if model_cfg.model == "identified":
        fit = identify_from_info(info, sysid_cfg, "acceleration")
        if fit is not None:
            tau, dead, identified = fit.tau_s, fit.dead_time_s, True
    return LagModel(tau, dead if model_cfg.compensate_dead_time else 0.0, identified)


class DeadTimePredictor:
    """The ego's state at the end of the dead time, from the commands issued (see module doc).

    :param lag: the modelled actuator. :param dt: decision period [s] (each command is held
    over one decision).
    """

    def __init__(self, lag: LagModel, dt: float) -> None:
        self.lag, self.dt = lag, dt
        self.n_pending = math.ceil(lag.dead_time_s / dt - 1e-9) if lag.dead_time_s > 0.0 else 0
        self.issued: deque[float] = deque([0.0] * self.n_pending, maxlen=max(self.n_pending, 1))

    def push(self, command_mps2: float) -> None:
        """Record the acceleration command sent this decision (after saturation)."""
        if self.n_pending:
            self.issued.append(float(command_mps2))

    def predict(self, v0: float, a0: float) -> tuple[float, float, float]:
        """``(d, v, a)`` at ``t + dead_time`` [m, m/s, m/s^2] from ``v0``, ``a0`` measured now."""
        d, v, a = 0.0, v0, a0
        if not self.n_pending:
            return d, v, a
        dead, tau = self.lag.dead_time_s, self.lag.tau_s
        s = 0.0
        for j in range(self.n_pending, 0, -1):  # j-th most recent command acts on [dead - j dt, dead - (j-1) dt)
            end = dead - (j - 1) * self.dt
            h = end - max(s, dead - j * self.dt)
            if h <= 0.0:
                continue
            w = self.issued[-j]
            if tau > 0.0:
                e = math.exp(-h / tau)
                d += v * h + w * h * h / 2 + (a - w) * tau * (h - tau * (1.0 - e))
                v += w * h + (a - w) * tau * (1.0 - e)
                a = w + (a - w) * e
            else:
                d, v, a = d + v * h + w * h * h / 2, v + w * h, w
            s = end
        return d, max(v, 0.0), a


def to_env_action(view: SceneView, scale: ActionScale, accel_cmd: float, lane_keeping: bool) -> np.ndarray:
    """Normalized float32 action; with a steering channel, hold the current lane centre."""
    return lane_keeping_action(view, scale, accel_cmd, lane_keeping)

