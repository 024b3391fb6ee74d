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
0`` disables the compensation (``a_cmd = a_plan(dt)``). A dead time is not compensated.
"""

from __future__ import annotations

import math
import time

import numpy as np

from agents.lateral import lane_keeping_steering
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


def to_env_action(view: SceneView, scale: ActionScale, accel_cmd: float, lane_keeping: bool) -> np.ndarray:
    """Normalized float32 action; with a steering channel, hold the current lane centre."""
    steering = 0.0
    if scale.lateral and lane_keeping:
        lane = min(max(int(round(view.ego("lane"))), 0), view.n_lanes - 1)
        steering = lane_keeping_steering(
            view.ego("y_m"),
            view.ego("heading_rad"),
            view.ego("speed_mps"),
            float(view.lane("center_y_m")[lane]),
            view.ego("length_m"),
            scale.max_steering_rad,
        )
    return scale.to_action(accel_cmd, steering)


class StepTimer:
    """Wall-clock time of each ``act`` call [ms]: mean, p95, max for ``stats()``."""

    def __init__(self) -> None:
        self.samples_ms: list[float] = []
        self._t0 = 0.0

    def start(self) -> None:
        self._t0 = time.perf_counter()

    def stop(self) -> None:
        self.samples_ms.append(1e3 * (time.perf_counter() - self._t0))

    def stats(self) -> dict[str, float]:
        if not self.samples_ms:
            return {"step_time_ms_mean": 0.0, "step_time_ms_p95": 0.0, "step_time_ms_max": 0.0}
        s = np.asarray(self.samples_ms)
        return {
            "step_time_ms_mean": float(s.mean()),
            "step_time_ms_p95": float(np.percentile(s, 95)),
            "step_time_ms_max": float(s.max()),
        }
