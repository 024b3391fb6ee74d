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

One definition of each: the heading chain and the actuator are :class:`LinearChain` s (the numpy
rollout uses their prediction matrices, the CVXPY layers their rows, :meth:`LinearChain.rows`);
the quadratic part of J is a list of :class:`QuadraticTerm` s (:func:`quadratic_terms`, built
once per model) that :func:`cost_terms` evaluates in numpy and the layers turn into their QP
objective (:meth:`QuadraticTerm.hessian`, :meth:`QuadraticTerm.gradient`); the slack penalties
are :data:`SLACK_TERMS` (numpy: the true violation; the layers: their slack variables).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import cvxpy as cp
import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

from agents.am_mpc.config import AMConfig
from av_mpc_env.config import nearest_steps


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


class LinearChain:
    """A linear chain ``s[i+1] = A s[i] + B u[i]``, i = 0..N-1 (n states, one input): the one
    definition of the heading chain and of the actuator, used by the numpy rollout
    (:meth:`rollout`, through the prediction matrices) and by the CVXPY layers (:meth:`rows`).

    :param A: (n, n); :param B: (n,); :param N: horizon [steps].
    """

    def __init__(self, A: ArrayLike, B: ArrayLike, N: int) -> None:
        self.A = np.atleast_2d(np.asarray(A, dtype=float))
        self.B = np.asarray(B, dtype=float).ravel()
        self.N = N
        n = len(self.B)
        # prediction matrices: state k at step i = free[k, i] @ s0 + forced[k, i] @ u
        free = np.zeros((N + 1, n, n))
        forced = np.zeros((N + 1, n, N))
        free[0] = np.eye(n)
        for i in range(N):
            free[i + 1] = self.A @ free[i]
            forced[i + 1] = self.A @ forced[i]
            forced[i + 1, :, i] += self.B
        self.free = free.transpose(1, 0, 2).copy()  # (n, N+1, n)
        self.forced = forced.transpose(1, 0, 2).copy()  # (n, N+1, N)

    def rollout(self, s0: Sequence[float], u: np.ndarray) -> np.ndarray:
        """The states (n, N+1) from the initial state ``s0`` (n,) and the inputs ``u`` (N,)."""
        return self.free @ np.asarray(s0, dtype=float) + self.forced @ np.asarray(u, dtype=float)

    def rows(self, states: Sequence[cp.Variable], u: cp.Expression, s0: Sequence[cp.Expression]) -> list:
        """CVXPY rows: ``states[k][0] == s0[k]`` and the chain; each state a Variable (N+1,)."""
        cons = [x[0] == x0 for x, x0 in zip(states, s0)]
        for k, x in enumerate(states):
            rhs = self.B[k] * u
            for j, other in enumerate(states):
                if self.A[k, j] != 0.0:
                    rhs = rhs + self.A[k, j] * other[:-1]
            cons.append(x[1:] == rhs)
        return cons


def heading_chain(dt: float, N: int) -> LinearChain:
    """(theta, theta_d) driven by theta_dd: the heading chain of the module docstring."""
    return LinearChain([[1.0, dt], [0.0, 1.0]], [dt * dt / 2.0, dt], N)


def actuator_chain(alpha: float, N: int) -> LinearChain:
    """v driven by the acting command u: ``v[i+1] = alpha v[i] + (1 - alpha) u[i]``."""
    return LinearChain([[alpha]], [1.0 - alpha], N)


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
        self.delay_steps = 0 if self.actuator == "none" else nearest_steps(dead, self.dt)
        self.limits = config.limits
        self.heading_chain = heading_chain(self.dt, self.N)
        self.actuator_chain = actuator_chain(self.alpha, self.N)
        #: the quadratic terms of J (:func:`quadratic_terms`), built once
        self.terms = quadratic_terms(config)
        self._stack = TermStack(self.terms)
        self._ramp_memo: tuple[tuple[float, float], float] | None = None

    def with_actuator(self, tau_s: float, dead_time_s: float = 0.0) -> MotionModel:
        """A copy using an identified first-order actuator."""
        cfg = replace(self.config, actuator=replace(self.config.actuator, model="first_order"))
        return MotionModel(cfg, tau_s, dead_time_s)

    def ramp_distance(self, v0: float, v_desired: float) -> float:
        """Distance [m] over the horizon of a speed ramping from ``v0`` to ``v_desired`` at
        ``cost.goal_accel_mps2`` (:func:`reference_x_final`). The last value is kept: J is
        evaluated several times per MPC step on the same instance (profiled: 23 us a call)."""
        key, memo = (float(v0), float(v_desired)), self._ramp_memo  # one read: safe across threads
        if memo is not None and memo[0] == key:
            return memo[1]
        a = self.config.cost.goal_accel_mps2
        t = np.arange(self.N) * self.dt
        v_ref = np.where(v_desired >= v0, np.minimum(v_desired, v0 + a * t), np.maximum(v_desired, v0 - a * t))
        distance = float(np.sum(v_ref) * self.dt)
        self._ramp_memo = (key, distance)
        return distance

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
        return self.actuator_chain.rollout([v0], u)[0]

    def heading(self, theta0: float, theta_d0: float, theta_dd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(theta, theta_d), each (N+1,), from the heading chain."""
        theta, theta_d = self.heading_chain.rollout([theta0, theta_d0], theta_dd)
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

    def repaired(self, inst: Instance, v_c: np.ndarray, theta_dd: np.ndarray) -> Plan:
        """The controls projected (step by step, forward) onto the bounds both layers impose,
        rolled out from ``inst``.

        Why: a shifted plan re-simulated from a new measured state can violate the bounds
        (e.g. a yaw rate above kappa v after the speed profile changed); the angular layer's
        trust region is centred on the guess, so an infeasible centre makes its QP infeasible.
        Commands: u in [0, v_max] and a = (1 - alpha)(u - v) / dt in [a_min, a_max] (rows the
        commands can still reach); then yaw rate: |theta_d[i+1]| <= min(theta_d_max, kappa v[i+1])
        via theta_dd in its bounds. Controls within all of them are returned unchanged: that is
        checked first on their rollout, vectorized (:meth:`_within_bounds`), and the step-by-step
        projection runs only when it fails (it cost ~0.15 ms per call at N = 50, profiled, and
        most calls are no-ops).
        """
        plan = self.rollout(inst, v_c, theta_dd)
        if self._within_bounds(inst, plan):
            return plan
        lim, dt, d = self.limits, self.dt, self.delay_steps
        # the recursions on Python floats: numpy scalar arithmetic costs ~5x more per step
        # (profiled), the floating-point operations are the same
        u = self.applied_commands(plan.v_c, inst.past_commands).tolist()
        v = [float(inst.v0)]
        alpha, gain = self.alpha, 1.0 - self.alpha
        for i in range(self.N):
            if i >= d:
                lo = v[i] + lim.a_min_mps2 * dt / gain
                hi = v[i] + lim.a_max_mps2 * dt / gain
                u[i] = min(max(u[i], lo, 0.0), hi, lim.v_max_mps)
            v.append(alpha * v[i] + gain * u[i])
        u_arr = np.array(u)
        v_c = np.concatenate([u_arr[d:], plan.v_c[self.N - d :]]) if d > 0 else u_arr
        theta_dd_out = plan.theta_dd.tolist()
        rate = float(inst.theta_d0)
        for i in range(self.N):
            cap = min(lim.yaw_rate_max_radps, lim.curvature_max_1pm * max(v[i + 1], 0.0))
            nxt = min(max(rate + theta_dd_out[i] * dt, -cap), cap)
            theta_dd_out[i] = min(max((nxt - rate) / dt, -lim.yaw_accel_max_radps2), lim.yaw_accel_max_radps2)
            rate += theta_dd_out[i] * dt
        return self.rollout(inst, v_c, np.array(theta_dd_out))

    def _within_bounds(self, inst: Instance, plan: Plan) -> bool:
        """True if :meth:`repaired`'s projection would leave ``plan``'s controls as they are:
        every acting command in [max(0, v + a_min dt / (1 - alpha)), min(v_max, v + a_max dt /
        (1 - alpha))], every yaw acceleration within its bound and every yaw rate after a step
        within min(theta_d_max, kappa max(v, 0)) (``plan``: the rollout from ``inst``)."""
        lim, dt, d = self.limits, self.dt, self.delay_steps
        gain = 1.0 - self.alpha
        u = self.applied_commands(plan.v_c, inst.past_commands)[d:]
        v = plan.v[d : self.N]
        lo = np.maximum(v + lim.a_min_mps2 * dt / gain, 0.0)
        hi = np.minimum(v + lim.a_max_mps2 * dt / gain, lim.v_max_mps)
        if not (np.all(u >= lo) and np.all(u <= hi)):
            return False
        cap = np.minimum(lim.yaw_rate_max_radps, lim.curvature_max_1pm * np.maximum(plan.v[1:], 0.0))
        return bool(np.all(np.abs(plan.theta_d[1:]) <= cap) and np.all(np.abs(plan.theta_dd) <= lim.yaw_accel_max_radps2))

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
        return self.repaired(inst, base.v_c, c * shape)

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
    return float(inst.x0 + model.ramp_distance(inst.v0, inst.v_desired))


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


def difference_matrix(n: int) -> np.ndarray:
    """(n-1, n) first difference: (D z)[i] = z[i+1] - z[i]."""
    return np.diff(np.eye(n), axis=0)


@dataclass(frozen=True, eq=False)
class QuadraticTerm:
    """One quadratic term of J: ``sum_k weights[k] (L @ z - coef * t)[k]^2``.

    :param name: the key of :func:`cost_terms` it adds to (several terms may share one).
    :param signal: the trajectory ``z``: a :class:`Plan` field and the layers' Variable of the
        same name (``x, y, theta, theta_d, theta_dd, v, v_c``).
    :param L: (rows, len(z)) constant; :param weights: (rows,) (config weight included).
    :param target: None, or the scalar ``t`` of :func:`cost_targets` it tracks; :param coef:
        (rows,) the target's coefficient per row.
    """

    name: str
    signal: str
    L: np.ndarray
    weights: np.ndarray
    target: str | None = None
    coef: np.ndarray | None = None

    def residual(self, z: np.ndarray, targets: Mapping[str, float]) -> np.ndarray:
        r = self.L @ z
        if self.target is not None:
            assert self.coef is not None, "a tracking term has its target coefficients"
            r = r - self.coef * targets[self.target]
        return r

    def value(self, z: np.ndarray, targets: Mapping[str, float]) -> float:
        """The term at trajectory ``z`` (numpy)."""
        r = self.residual(z, targets)
        return float(np.sum(self.weights * r * r))

    def hessian(self) -> np.ndarray:
        """``Q`` of the QP objective ``z'Qz + t g'z + const``: ``L' diag(weights) L``."""
        return self.L.T @ (self.weights[:, None] * self.L)

    def gradient(self) -> np.ndarray:
        """``g`` (len(z),) of the QP objective (multiplies the target t): ``-2 L' (w coef)``."""
        if self.target is None:
            return np.zeros(self.L.shape[1])
        assert self.coef is not None, "a tracking term has its target coefficients"
        return -2.0 * self.L.T @ (self.weights * self.coef)


def quadratic_terms(config: AMConfig) -> tuple[QuadraticTerm, ...]:
    """The quadratic terms of J (weights :class:`CostConfig`) on a horizon of N steps of dt.

    States are indexed 0..N (index 0 is measured and costs nothing), controls 0..N-1.
    Terms with weight 0 are left out (they change no optimum and cost QP work).
    """
    w, N, dt = config.cost, config.horizon, config.dt_s
    steps = np.eye(N + 1)[1:]  # rows i = 1..N of a state
    last = np.eye(N + 1)[N:]  # row N (the goal cost (8))
    ones = np.ones(N)
    acc = difference_matrix(N + 1) / dt  # (N, N+1): a[i] = (v[i+1] - v[i]) / dt
    # jerk[i] = (a[i] - a[i-1]) / dt with a[-1] = a0 (the measured acceleration)
    jerk = np.vstack([acc[:1] / dt, difference_matrix(N) @ acc / dt])
    first = np.zeros(N)
    first[0] = 1.0
    terms = [
        QuadraticTerm("lateral_y", "y", steps, w.lateral_y * ones, "y_target", ones),
        QuadraticTerm("heading", "theta", steps, w.heading * ones),
        QuadraticTerm("yaw_rate", "theta_d", steps, w.yaw_rate * ones),
        QuadraticTerm("yaw_accel", "theta_dd", np.eye(N), w.yaw_accel * ones),
        QuadraticTerm("speed", "v", steps, w.speed * ones, "v_desired", ones),
        QuadraticTerm("accel", "v", acc, w.accel * ones),
        QuadraticTerm("jerk", "v", jerk, w.jerk * ones, "a0", first / dt),
        QuadraticTerm("command_rate", "v_c", difference_matrix(N) / dt, w.command_rate * np.ones(N - 1)),
        QuadraticTerm("command_step", "v_c", first[None, :] / dt, np.array([w.command_step]), "previous_command",
                      np.array([1.0 / dt])),
        QuadraticTerm("goal", "x", last, np.array([w.goal_x]), "x_f", np.ones(1)),
        QuadraticTerm("goal", "y", last, np.array([w.goal_y]), "y_target", np.ones(1)),
        QuadraticTerm("goal", "theta", last, np.array([w.goal_heading])),
    ]
    return tuple(t for t in terms if np.any(t.weights != 0.0))


class TermStack:
    """All :class:`QuadraticTerm` s as one matrix on the stacked signals, to evaluate them with
    one mat-vec (J is evaluated after every layer; 12 small mat-vecs cost ~3x as much). The
    matrix is sparse (CSR): at N = 50 it is 402 x 355 with 600 nonzeros, and the dense
    mat-vec cost 39 us against ~7 us (profiled)."""

    def __init__(self, terms: Sequence[QuadraticTerm]) -> None:
        self.signals = sorted({t.signal for t in terms})
        self.targets = sorted({t.target for t in terms if t.target is not None})
        sizes = {t.signal: t.L.shape[1] for t in terms}
        start = dict(zip(self.signals, np.cumsum([0] + [sizes[s] for s in self.signals])))
        n = int(sum(sizes.values()))
        blocks, coef, target, owner = [], [], [], []
        for k, t in enumerate(terms):
            block = np.zeros((t.L.shape[0], n))
            block[:, start[t.signal] : start[t.signal] + sizes[t.signal]] = t.L
            blocks.append(block)
            coef.append(np.zeros(t.L.shape[0]) if t.coef is None else t.coef)
            target.append(np.full(t.L.shape[0], -1 if t.target is None else self.targets.index(t.target)))
            owner.append(np.full(t.L.shape[0], k))
        self.L = sp.csr_matrix(np.vstack(blocks) if blocks else np.zeros((0, n)))
        self.weights = np.concatenate([t.weights for t in terms]) if terms else np.zeros(0)
        self.coef = np.concatenate(coef) if coef else np.zeros(0)
        self._target = np.concatenate(target) if target else np.zeros(0, int)
        self._owner = np.concatenate(owner) if owner else np.zeros(0, int)
        self.count = len(terms)

    def values(self, plan: Plan, targets: Mapping[str, float]) -> np.ndarray:
        """Every term's value (len(terms),) at ``plan``."""
        z = np.concatenate([getattr(plan, s) for s in self.signals])
        t = np.append([targets[name] for name in self.targets], 0.0)[self._target]  # -1: no target (coef 0)
        r = self.L @ z - self.coef * t
        return np.bincount(self._owner, weights=self.weights * r * r, minlength=self.count)


def cost_targets(model: MotionModel, inst: Instance) -> dict[str, float]:
    """The scalars the tracking terms of J follow (the layers' Parameters of the same names)."""
    return {
        "y_target": inst.y_target,
        "v_desired": inst.v_desired,
        "a0": inst.a0,
        "previous_command": inst.previous_command,
        "x_f": reference_x_final(model, inst),
    }


def _road_and_stop_violation(plan: Plan, inst: Instance) -> np.ndarray:
    return road_violation(plan, inst) + stop_violation(plan, inst)


@dataclass(frozen=True)
class SlackTerm:
    """An L1 penalty of J: ``weight * sum_i violation[i]``.

    numpy (:func:`cost_terms`): ``violation`` = the true violation of the plan (N,); the layers:
    the sum of their slack variables named by ``slacks`` (``s``, ``s_road``, ``s_stop``).
    """

    name: str
    weight: str  # the CostConfig field
    violation: Callable[[Plan, Instance], np.ndarray]
    slacks: tuple[str, ...]


#: The slack penalties of J: collisions, and road edges with the stop line.
SLACK_TERMS = (
    SlackTerm("slack", "slack", collision_violation, ("s",)),
    SlackTerm("road_slack", "road_slack", _road_and_stop_violation, ("s_road", "s_stop")),
)


def cost_terms(model: MotionModel, inst: Instance, plan: Plan) -> dict[str, float]:
    """Every term of the common objective J on the true model (see :class:`CostConfig`): the
    :attr:`MotionModel.terms` and :data:`SLACK_TERMS`, summed by name."""
    targets = cost_targets(model, inst)
    out = dict.fromkeys([t.name for t in model.terms] + [t.name for t in SLACK_TERMS], 0.0)
    for term, value in zip(model.terms, model._stack.values(plan, targets)):  # = term.value(...)
        out[term.name] += float(value)
    w = model.config.cost
    for slack in SLACK_TERMS:
        out[slack.name] += getattr(w, slack.weight) * float(np.sum(slack.violation(plan, inst)))
    return out


def total_cost(model: MotionModel, inst: Instance, plan: Plan) -> float:
    """J(v_c, theta_dd) on the true non-linear model, slack = the true constraint violation."""
    return float(sum(cost_terms(model, inst, plan).values()))
