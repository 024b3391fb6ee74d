"""Speed-profile-shaping MPC agents (Mizushima, Okawa, Nonaka, IFAC 2019).

Every decision: read the ``scene`` observation -> CC + ACC + combination
(:mod:`~agents.speed_shaping.reference`) -> MPC (:mod:`~agents.speed_shaping.mpc`, built once
at construction) -> planned acceleration at the next decision, lag-compensated for the ego's
actuator (:mod:`~agents.speed_shaping.actuation`) -> normalized action (with lane-keeping
steering when the action has a steering channel).

MPC initial state ``x0 = [0, v, a]``: the relative running distance 0, the measured speed and
the measured *realised* acceleration (``scene`` ego ``accel_mps2``).

**Fallback** when the QP is infeasible or the solver fails (never an exception in an episode;
counted in :meth:`stats`), in this order:

1. the *shifted previous plan*: if the last successful plan is at most
   ``fallback_max_age_steps`` decisions old, still covers the next decision, and its predicted
   distance and speed still respect the *current* limits ``d_bar``, ``v_bar`` (a plan made
   before a cut-in would not), follow it;
2. otherwise the shared *emergency brake* (:mod:`agents.safety`): the action space's minimum
   (full braking authority, e.g. -6 m/s^2), lane kept, counted as ``emergency_brakes``; with
   ``safety.emergency_brake: false``, *maximum braking within the hard limit*: command ``a_min``
   (counted as a fallback, ``fallbacks_braking``).

Variants (registry names): ``speed-shaping-mpc`` (multiple slack), ``speed-shaping-mpc-constant-
slack`` (one slack per horizon), ``mpc-no-penalty`` (hard constraints only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from agents.base import AgentStats, action_scale_for, require_acceleration_mode
from agents.safety import EmergencyBrake
from agents.speed_shaping.actuation import (
    DeadTimePredictor,
    LagModel,
    lag_compensated_command,
    plan_accel_at,
    plan_state_at,
    resolve_lag,
    to_env_action,
)
from agents.speed_shaping.config import SpeedShapingConfig
from agents.speed_shaping.mpc import MPCSolution, SpeedShapingMPC
from agents.speed_shaping.reference import Reference, build_reference, time_grid
from av_mpc_env.action_scale import ActionScale
from av_mpc_env.config import from_dict
from av_mpc_env.scene import SceneView, require_scene_space

#: Tolerance when checking an old plan against the current limits [m] and [m/s].
PLAN_TOL = 0.05


@dataclass(frozen=True)
class JerkPlan:
    """A successful MPC plan: initial state (3,), jerk (N,), decision index, ego x [m] then."""

    x0: np.ndarray
    u: np.ndarray
    step: int
    x_abs_m: float


class SpeedShapingAgent:
    """One speed-shaping MPC agent; ``slack`` is ``multiple``, ``constant`` or ``none``."""

    observation = "scene"
    action_modes = ("acceleration",)  # it plans accelerations (checked before a run and at reset)

    def __init__(self, cfg: SpeedShapingConfig, slack: str) -> None:
        self.cfg, self.slack, self.name = cfg, slack, cfg.name
        self.mpc = SpeedShapingMPC(cfg.mpc, slack)  # canonicalized once, here
        self.t_grid = time_grid(cfg.mpc.horizon_s, cfg.mpc.n_steps)
        self.scale: ActionScale | None = None
        self.dt = 0.1
        self.last_reference: Reference | None = None
        self.last_solution: MPCSolution | None = None
        m = cfg.actuator_model
        self.lag = LagModel(m.tau_s if m.model != "none" else 0.0, m.dead_time_s if m.compensate_dead_time else 0.0)
        self.predictor = DeadTimePredictor(self.lag, self.dt)
        self.emergency = EmergencyBrake(cfg.safety)
        self._reset_counters()

    def _reset_counters(self) -> None:
        self._step = 0
        self._plan: JerkPlan | None = None
        self.n_solves = self.n_failures = self.n_shifted = self.n_braking = 0
        self._qp_fallbacks0 = self._qp_fallbacks()
        self.emergency.reset()

    def _qp_fallbacks(self) -> int:
        """Solves of the MPC's QP that a later backend of its chain took over (lifetime)."""
        return self.mpc.qp.stats.fallbacks if self.mpc.qp is not None else 0

    def reset(self, observation_space: gym.Space, action_space: gym.Space, info: dict) -> None:
        """Read the action scale and decision period from the reset ``info``; clear the stats."""
        require_scene_space(observation_space, self.name)
        self.scale = action_scale_for(action_space, info)
        require_acceleration_mode(self.scale, self.name)
        self.dt = float(info.get("dt_s", 0.1))
        self.lag = resolve_lag(self.cfg.actuator_model, self.cfg.sysid, info)  # identification, if asked
        self.predictor = DeadTimePredictor(self.lag, self.dt)
        self._reset_counters()

    def act(self, obs: Any) -> np.ndarray:
        """One decision; returns a float32 action in ``Box(-1, 1, shape)``."""
        assert self.scale is not None, "call reset() first"
        view = SceneView(obs)
        accel_cmd = self._decide(view)
        if accel_cmd is None:
            action = self.emergency.action(view, self.scale)
        else:
            action = to_env_action(view, self.scale, accel_cmd, self.cfg.lane_keeping)
        self.predictor.push(self.scale.to_physical(action)[0])  # what the actuator receives
        self._step += 1
        return action

    def _decide(self, view: SceneView) -> float | None:
        """Acceleration command [m/s^2] for this decision; None: emergency brake."""
        c = self.cfg.mpc
        ref = build_reference(view, self.t_grid, self.cfg.reference, c.a_s_min_mps2, c.u_s_min_mps3)
        # the state when this decision's command starts acting (the dead time later)
        d0, v0, a0 = self.predictor.predict(max(view.ego("speed_mps"), 0.0), view.ego("accel_mps2"))
        # A car that stops within the first horizon step is then held at v = 0: the model's
        # initial deceleration is at most what reaches v = 0 at t = dt_h (else (9) is
        # infeasible for the triple integrator right before every stop).
        x0 = np.array([d0, v0, max(a0, -v0 / c.dt_h)])
        x_ref = np.vstack([ref.d_t, ref.v_t, ref.a_t])
        sol = self.mpc.solve(x0, x_ref, self._distance_limit(ref, x0), ref.v_bar[1:])
        self.n_solves += 1
        self.last_reference, self.last_solution = ref, sol
        if sol.ok and sol.u is not None:
            self._plan = JerkPlan(x0, sol.u.copy(), self._step, view.ego("x_m"))
            a_plan, _ = plan_accel_at(x0[2], sol.u, c.dt_h, self.dt)
            return lag_compensated_command(a0, a_plan, self.dt, self.lag.tau_s)
        self.n_failures += 1
        return self._fallback(view, ref, a0)

    def _distance_limit(self, ref: Reference, x0: np.ndarray) -> np.ndarray:
        """``d_bar[1..N]`` for (8), admitting the unavoidable creep at standstill.

        Stopping behind a limit the target also rests at, the car reaches it at a few mm/s
        with a lagged acceleration; on the 0.23 s grid the model cannot stop within those
        millimetres and (8) would be infeasible at rest. Below ``standstill_speed_mps`` the
        limit is at least the stopping distance with the hard limits (time to ramp the
        acceleration to ``a_min`` at ``u_min`` plus one horizon step, then ``v^2 / 2|a_min|``):
        under 0.4 m at 0.5 m/s, 0 at rest. At speed (8) is never relaxed.
        """
        d_bar = ref.d_bar[1:]
        v0, a0 = float(x0[1]), float(x0[2])
        if v0 > self.cfg.standstill_speed_mps:
            return d_bar
        c = self.cfg.mpc
        t_ramp = (max(a0, 0.0) - c.a_min_mps2) / -c.u_min_mps3 + c.dt_h
        return np.maximum(d_bar, v0 * t_ramp + v0 * v0 / (-2.0 * c.a_min_mps2))

    def _fallback(self, view: SceneView, ref: Reference, a0: float) -> float | None:
        """Shifted previous plan if it is recent and still safe, else None (emergency brake) or
        ``a_min`` with the emergency brake off (see module doc)."""
        plan = self._plan
        if plan is not None and self._plan_usable(plan, view, ref):
            age_t = (self._step - plan.step) * self.dt
            a_plan, _ = plan_accel_at(plan.x0[2], plan.u, self.cfg.mpc.dt_h, age_t + self.dt)
            self.n_shifted += 1
            return lag_compensated_command(a0, a_plan, self.dt, self.lag.tau_s)
        if self.emergency.enabled:
            return None
        self.n_braking += 1
        return self.cfg.mpc.a_min_mps2

    def _plan_usable(self, plan: JerkPlan, view: SceneView, ref: Reference) -> bool:
        """Recent, still covering the next decision, and within the current limits."""
        age = self._step - plan.step
        age_t = age * self.dt
        if age > self.cfg.fallback_max_age_steps or age_t + self.dt > self.cfg.mpc.horizon_s:
            return False
        k = np.nonzero(age_t + self.t_grid[1:] <= self.cfg.mpc.horizon_s + 1e-9)[0] + 1
        states = plan_state_at(plan.x0, plan.u, self.cfg.mpc.dt_h, age_t + self.t_grid[k])
        d_now = states[0] - (view.ego("x_m") - plan.x_abs_m)
        return bool(np.all(d_now <= ref.d_bar[k] + PLAN_TOL) and np.all(states[1] <= ref.v_bar[k] + PLAN_TOL))

    def stats(self) -> AgentStats:
        """Solver and fallback counters since the last reset (braking at ``a_min``:
        ``fallbacks_braking``)."""
        return AgentStats(
            solves=self.n_solves,
            solver_failures=self.n_failures,
            fallbacks_shifted_plan=self.n_shifted,
            fallbacks_braking=self.n_braking,
            emergency_brakes=self.emergency.count,
            qp_backend_fallbacks=self._qp_fallbacks() - self._qp_fallbacks0,
            actuator_tau_s=float(self.lag.tau_s),
            actuator_dead_time_s=float(self.lag.dead_time_s),
            actuator_identified=bool(self.lag.identified),
        )


def _make_speed_shaping(config: dict[str, Any] | None, slack: str, where: str) -> SpeedShapingAgent:
    return SpeedShapingAgent(from_dict(SpeedShapingConfig, dict(config or {}), where), slack)


def make_multiple_slack(config: dict[str, Any] | None = None) -> SpeedShapingAgent:
    """The proposed method: one slack per horizon step (``speed-shaping-mpc``)."""
    return _make_speed_shaping(config, "multiple", "speed-shaping-mpc config")


def make_constant_slack(config: dict[str, Any] | None = None) -> SpeedShapingAgent:
    """Eq. (18)-(19): one slack shared by the horizon (``speed-shaping-mpc-constant-slack``)."""
    return _make_speed_shaping(config, "constant", "speed-shaping-mpc-constant-slack config")


def make_no_penalty(config: dict[str, Any] | None = None) -> SpeedShapingAgent:
    """MPC without penalty: hard constraints (8)-(11) only (``mpc-no-penalty``)."""
    return _make_speed_shaping(config, "none", "mpc-no-penalty config")


__all__ = ["SpeedShapingAgent", "make_constant_slack", "make_multiple_slack", "make_no_penalty"]
