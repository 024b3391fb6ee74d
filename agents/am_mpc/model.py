"""Motion model, problem instance and the common objective of the AM-MPC.

Index conventions (N = horizon, dt = step [s]); arrays are float64:

* controls ``v_c`` (N,) commanded speed [m/s], ``theta_dd`` (N,) angular acceleration [rad/s^2];
* states at times ``i dt``, i = 0..N, shape (N+1,): ``x``, ``y`` [m], ``theta`` [rad],
  ``theta_d`` [rad/s], ``v`` (actual speed) [m/s]; index 0 is the measured state.

Heading chain [ours, docs/am_mpc.md] (linear in theta_dd)::

    theta_d[i+1] = theta_d[i] + theta_dd[i] dt
    theta[i+1]   = theta[i] + theta_d[i] dt + theta_dd[i] dt^2 / 2

Actuator, commanded -> actual speed [ours form of the paper's eqs. (2)/(3)]::

    v[i+1] = alpha v[i] + (1 - alpha) u[i],   u[i] = v_c[i - d]  (d = dead-time steps;
                                                 u[i] = the already issued command for i < d)

with ``alpha = exp(-dt / tau)`` (first_order) or ``alpha = 0`` (none: the command is realised
within one step, i.e. piecewise-constant acceleration, the paper's conventional model).

Positions (affine in v for fixed theta, non-linear in theta)::

    x[i+1] = x[i] + v[i] cos(theta[i]) dt,   y[i+1] = y[i] + v[i] sin(theta[i]) dt

Collision ellipse of obstacle j at step i, in the road frame::

    g_j(x, y) = ((x - x_j[i]) / A_j)^2 + ((y - y_j[i]) / B_j)^2 >= 1

Both AM layers and the joint baseline minimize the same objective :func:`total_cost`; the
final costs they reach are therefore directly comparable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from agents.am_mpc.config import AMConfig


@dataclass(frozen=True)
class Obstacles:
    """Predicted obstacles in fixed slots (absent slots have ``present = False``).

    :param x, y: predicted centres, shape (M, N+1) [m] (index 0 = now).
    :param a, b: ellipse semi-axes along x and y, shape (M,) [m].
    :param present: shape (M,) bool.
    """

    x: np.ndarray
    y: np.ndarray
    a: np.ndarray
    b: np.ndarray
    present: np.ndarray

    @property
    def count(self) -> int:
        return int(self.present.shape[0])

    @staticmethod
    def empty(max_count: int, horizon: int) -> Obstacles:
        return Obstacles(
            x=np.zeros((max_count, horizon + 1)),
            y=np.zeros((max_count, horizon + 1)),
            a=np.ones(max_count),
            b=np.ones(max_count),
            present=np.zeros(max_count, dtype=bool),
        )


@dataclass(frozen=True)
class Instance:
    """One MPC problem: measured state, task and obstacle predictions.

    :param x0, y0, theta0, theta_d0, v0: measured ego state (SI).
    :param a0: measured (realised) acceleration [m/s^2], for the first jerk term.
    :param past_commands: commands already issued but not yet acting (dead time), shape (d,).
    :param y_target: lane centre to track [m]; :param v_desired: cruise speed [m/s].
    :param y_min, y_max: admissible range of the ego centre (road edges minus half width) [m].
    :param x_stop: largest admissible x of the ego centre (a red stop line), inf if none [m].
    :param last_command: the speed command issued at the previous decision [m/s] (NaN: none),
        for the ``command_step`` cost.
    """

    x0: float
    y0: float
    theta0: float
    theta_d0: float
    v0: float
    a0: float
    y_target: float
    v_desired: float
    y_min: float
    y_max: float
    obstacles: Obstacles
    past_commands: np.ndarray = field(default_factory=lambda: np.zeros(0))
    x_stop: float = math.inf
    last_command: float = math.nan

    @property
    def previous_command(self) -> float:
        """The last issued speed command [m/s]; the measured speed if none was issued yet."""
        return self.last_command if math.isfinite(self.last_command) else self.v0


@dataclass(frozen=True)
class Plan:
    """Controls and the states they produce on the true (non-linear) model."""

    v_c: np.ndarray
    theta_dd: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    theta_d: np.ndarray
    v: np.ndarray


class MotionModel:
    """The vehicle model of one agent: step, horizon, actuator and bounds (from config)."""

    def __init__(self, config: AMConfig, tau_s: float | None = None, dead_time_s: float | None = None) -> None:
        self.config = config
        self.dt = config.dt_s
        self.N = config.horizon
        act = config.actuator
        self.actuator = "none" if act.model == "none" else "first_order"
        tau = act.tau_s if tau_s is None else tau_s
        dead = act.dead_time_s if dead_time_s is None else dead_time_s
        self.tau_s = tau
        self.alpha = 0.0 if self.actuator == "none" else math.exp(-self.dt / tau)
        self.delay_steps = 0 if self.actuator == "none" else int(round(dead / self.dt))
        self.limits = config.limits

    def with_actuator(self, tau_s: float, dead_time_s: float = 0.0) -> MotionModel:
        """A copy using an identified first-order actuator."""
        cfg = replace(self.config, actuator=replace(self.config.actuator, model="first_order"))
        return MotionModel(cfg, tau_s, dead_time_s)

    # ---------------------------------------------------------------- rollouts
    def applied_commands(self, v_c: np.ndarray, past: np.ndarray) -> np.ndarray:
        """u[i] acting at step i: the dead-time buffer first, then v_c; shape (N,)."""
        d = self.delay_steps
        if d == 0:
            return np.asarray(v_c, dtype=float)
        buf = np.resize(np.asarray(past, dtype=float), d) if len(past) else np.full(d, v_c[0])
        return np.concatenate([buf, v_c[: self.N - d]])

    def velocity(self, v0: float, v_c: np.ndarray, past: np.ndarray | None = None) -> np.ndarray:
        """Actual speed v (N+1,) from the commands through the actuator model."""
        u = self.applied_commands(v_c, np.zeros(0) if past is None else past)
        v = np.empty(self.N + 1)
        v[0] = v0
        for i in range(self.N):
            v[i + 1] = self.alpha * v[i] + (1.0 - self.alpha) * u[i]
        return v

    def heading(self, theta0: float, theta_d0: float, theta_dd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(theta, theta_d), each (N+1,), from the heading chain."""
        dt = self.dt
        theta_d = np.concatenate([[theta_d0], theta_d0 + np.cumsum(theta_dd) * dt])
        steps = theta_d[:-1] * dt + theta_dd * dt * dt / 2.0
        theta = np.concatenate([[theta0], theta0 + np.cumsum(steps)])
        return theta, theta_d

    def positions(self, x0: float, y0: float, v: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dt = self.dt
        x = np.concatenate([[x0], x0 + np.cumsum(v[:-1] * np.cos(theta[:-1]) * dt)])
        y = np.concatenate([[y0], y0 + np.cumsum(v[:-1] * np.sin(theta[:-1]) * dt)])
        return x, y

    def rollout(self, inst: Instance, v_c: np.ndarray, theta_dd: np.ndarray) -> Plan:
        """Simulate the true (non-linear) model from the instance's measured state."""
        v = self.velocity(inst.v0, v_c, inst.past_commands)
        theta, theta_d = self.heading(inst.theta0, inst.theta_d0, theta_dd)
        x, y = self.positions(inst.x0, inst.y0, v, theta)
        return Plan(np.asarray(v_c, float).copy(), np.asarray(theta_dd, float).copy(), x, y, theta, theta_d, v)

    # ------------------------------------------------------- initial guesses
    def lane_following_plan(self, inst: Instance) -> Plan:
        """The first call's initial guess [ours; the paper uses a high-level planner]: hold the
        current speed (clipped to the limits), steer the yaw rate back to zero, straight ahead."""
        v_hold = float(np.clip(inst.v0, 0.0, self.limits.v_max_mps))
        v_c = np.full(self.N, v_hold)
        theta_dd = np.zeros(self.N)
        # Bring the measured yaw rate to zero within the yaw-acceleration bound.
        rate = inst.theta_d0
        for i in range(self.N):
            step = float(np.clip(-rate / self.dt, -self.limits.yaw_accel_max_radps2, self.limits.yaw_accel_max_radps2))
            theta_dd[i] = step
            rate += step * self.dt
        return self.rollout(inst, v_c, theta_dd)

    def repaired(self, inst: Instance, plan: Plan) -> Plan:
        """The guess projected (step by step, forward) onto the bounds both layers impose.

        Why: a shifted plan re-simulated from a new measured state can violate the bounds
        (e.g. a yaw rate above kappa v after the speed profile changed); the angular layer's
        trust region is centred on the guess, so an infeasible centre makes its QP infeasible.
        Commands: u in [0, v_max] and a = (1 - alpha)(u - v) / dt in [a_min, a_max] (rows the
        commands can still reach); then yaw rate: |theta_d[i+1]| <= min(theta_d_max, kappa v[i+1])
        via theta_dd in its bounds. Feasible guesses are returned unchanged.
        """
        lim, dt, d = self.limits, self.dt, self.delay_steps
        u = self.applied_commands(plan.v_c, inst.past_commands).copy()
        v = np.empty(self.N + 1)
        v[0] = inst.v0
        gain = 1.0 - self.alpha
        for i in range(self.N):
            if i >= d:
                lo = v[i] + lim.a_min_mps2 * dt / gain
                hi = v[i] + lim.a_max_mps2 * dt / gain
                u[i] = min(max(u[i], lo, 0.0), hi, lim.v_max_mps)
            v[i + 1] = self.alpha * v[i] + gain * u[i]
        v_c = np.concatenate([u[d:], plan.v_c[self.N - d :]]) if d > 0 else u
        theta_dd = np.array(plan.theta_dd, dtype=float)
        rate = inst.theta_d0
        for i in range(self.N):
            cap = min(lim.yaw_rate_max_radps, lim.curvature_max_1pm * max(v[i + 1], 0.0))
            nxt = min(max(rate + theta_dd[i] * dt, -cap), cap)
            theta_dd[i] = min(max((nxt - rate) / dt, -lim.yaw_accel_max_radps2), lim.yaw_accel_max_radps2)
            rate += theta_dd[i] * dt
        return self.rollout(inst, v_c, theta_dd)

    def lane_change_plan(self, inst: Instance, base: Plan, dy_m: float) -> Plan:
        """A second initial guess [ours, ``iteration.lane_change_start``]: ``base``'s speed
        commands with a yaw doublet (theta_dd = +c, -c, +c over k, 2k, k steps, k = N / 6 rounded
        down, at most 8) whose c is scaled so that the centre ends ``dy_m`` to the side,
        |c| clipped to the yaw-acceleration bound, then :meth:`repaired` onto the bounds."""
        k = max(1, min(8, self.N // 6))
        shape = np.zeros(self.N)
        shape[:k], shape[k : 3 * k], shape[3 * k : 4 * k] = 1.0, -1.0, 1.0
        v = self.velocity(inst.v0, base.v_c, inst.past_commands)
        theta, _ = self.heading(0.0, 0.0, shape)
        _, y = self.positions(0.0, 0.0, v, theta)  # lateral offset of the unit doublet (c = 1)
        c = dy_m / y[-1] if abs(y[-1]) > 1e-9 else 0.0
        c = float(np.clip(c, -self.limits.yaw_accel_max_radps2, self.limits.yaw_accel_max_radps2))
        return self.repaired(inst, self.rollout(inst, base.v_c, c * shape))

    def shifted(self, plan: Plan, inst: Instance, steps: int = 1) -> Plan:
        """Warm start: the previous plan's controls shifted by ``steps`` (last one repeated),
        re-simulated from the new measured state."""
        k = max(0, min(steps, self.N - 1))
        v_c = np.concatenate([plan.v_c[k:], np.repeat(plan.v_c[-1], k)])
        theta_dd = np.concatenate([plan.theta_dd[k:], np.zeros(k)])
        return self.rollout(inst, v_c, theta_dd)


# --------------------------------------------------------------------- objective
def reference_x_final(model: MotionModel, inst: Instance) -> float:
    """x_f of the goal cost (8) [ours]: where a speed profile ramping from v0 to v_desired at
    ``cost.goal_accel_mps2`` would be after the horizon (keeps J_goal consistent with J_v)."""
    a = model.config.cost.goal_accel_mps2
    t = np.arange(model.N) * model.dt
    v_ref = np.where(
        inst.v_desired >= inst.v0,
        np.minimum(inst.v_desired, inst.v0 + a * t),
        np.maximum(inst.v_desired, inst.v0 - a * t),
    )
    return float(inst.x0 + np.sum(v_ref) * model.dt)


def ellipse_g(x: np.ndarray, y: np.ndarray, obs: Obstacles) -> np.ndarray:
    """g_j(x[i], y[i]) for i = 1..N, shape (M, N); absent slots give +inf."""
    gx = (x[None, 1:] - obs.x[:, 1:]) / obs.a[:, None]
    gy = (y[None, 1:] - obs.y[:, 1:]) / obs.b[:, None]
    g = gx * gx + gy * gy
    g[~obs.present] = np.inf
    return g


def collision_violation(plan: Plan, inst: Instance) -> np.ndarray:
    """max_j max(0, 1 - g_j) per step i = 1..N, shape (N,): the slack the true constraint needs."""
    if inst.obstacles.count == 0:
        return np.zeros(len(plan.x) - 1)
    g = ellipse_g(plan.x, plan.y, inst.obstacles)
    return np.maximum(0.0, 1.0 - g.min(axis=0))


def road_violation(plan: Plan, inst: Instance) -> np.ndarray:
    """Road-edge violation per step i = 1..N [m], shape (N,) (stop line: :func:`stop_violation`)."""
    y = plan.y[1:]
    return np.maximum(0.0, inst.y_min - y) + np.maximum(0.0, y - inst.y_max)


def stop_violation(plan: Plan, inst: Instance) -> np.ndarray:
    """Distance beyond the stop line per step i = 1..N [m], shape (N,)."""
    return np.maximum(0.0, plan.x[1:] - inst.x_stop)


def cost_terms(model: MotionModel, inst: Instance, plan: Plan) -> dict[str, float]:
    """Every term of the common objective J on the true model (see :class:`CostConfig`)."""
    w = model.config.cost
    dt = model.dt
    acc = np.diff(plan.v) / dt
    jerk = np.diff(np.concatenate([[inst.a0], acc])) / dt
    x_f = reference_x_final(model, inst)
    return {
        "lateral_y": w.lateral_y * float(np.sum((plan.y[1:] - inst.y_target) ** 2)),
        "heading": w.heading * float(np.sum(plan.theta[1:] ** 2)),
        "yaw_rate": w.yaw_rate * float(np.sum(plan.theta_d[1:] ** 2)),
        "yaw_accel": w.yaw_accel * float(np.sum(plan.theta_dd**2)),
        "speed": w.speed * float(np.sum((plan.v[1:] - inst.v_desired) ** 2)),
        "accel": w.accel * float(np.sum(acc**2)),
        "jerk": w.jerk * float(np.sum(jerk**2)),
        "command_rate": w.command_rate * float(np.sum((np.diff(plan.v_c) / dt) ** 2)),
        "command_step": w.command_step * float(((plan.v_c[0] - inst.previous_command) / dt) ** 2),
        "goal": (
            w.goal_x * (plan.x[-1] - x_f) ** 2
            + w.goal_y * (plan.y[-1] - inst.y_target) ** 2
            + w.goal_heading * plan.theta[-1] ** 2
        ),
        "slack": w.slack * float(np.sum(collision_violation(plan, inst))),
        "road_slack": w.road_slack * float(np.sum(road_violation(plan, inst) + stop_violation(plan, inst))),
    }


def total_cost(model: MotionModel, inst: Instance, plan: Plan) -> float:
    """J(v_c, theta_dd) on the true non-linear model, slack = the true constraint violation."""
    return float(sum(cost_terms(model, inst, plan).values()))
