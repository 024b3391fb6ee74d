"""Joint baseline: v_c and theta_dd optimized together by sequential convex programming.

The paper compares its alternating minimization against "the joint formulation" that optimizes
both controls simultaneously; it gives no details, so this is [ours], built to be a fair
comparison: the same objective J (:func:`agents.am_mpc.model.total_cost`), the same
constraints and bounds, the same collision linearization and slack, the same stopping
tolerance epsilon and iteration cap. The full motion model is linearized about the last
iterate (v_hat, theta_hat)::

    x[i+1] = x[i] + dt (cos th_hat v[i] - v_hat sin th_hat (theta[i] - th_hat))
    y[i+1] = y[i] + dt (sin th_hat v[i] + v_hat cos th_hat (theta[i] - th_hat))

(the actuator and heading chains are linear and kept exact), with trust regions on both
blocks: |theta - theta_hat| <= theta_trust and |v_c - v_c_hat| <= v_trust. The curvature row
|theta_d[i]| <= kappa_max v[i] is linear in the joint variables and needs no linearization.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

from agents.am_mpc.layers import ByObstacleCount, LayerResult, _Layer, localize
from agents.am_mpc.model import (
    Instance,
    MotionModel,
    Plan,
    collision_violation,
    road_violation,
    stop_violation,
    total_cost,
)


class JointLayer(_Layer):
    """One SCP step over (v_c, theta_dd): a convex QP built once with Parameters (DPP)."""

    def __init__(self, model: MotionModel, slots: int | None = None) -> None:
        super().__init__(model, slots)
        N, lim, d = self.N, model.limits, model.delay_steps
        self.theta0 = cp.Parameter(name="theta0")
        self.theta_d0 = cp.Parameter(name="theta_d0")
        self.vs = cp.Parameter(N, name="v_sin_dt")  # dt v_hat sin th_hat
        self.vc_ = cp.Parameter(N, name="v_cos_dt")  # dt v_hat cos th_hat
        self.ox = cp.Parameter(N, name="offset_x")  # dt v_hat sin th_hat th_hat
        self.oy = cp.Parameter(N, name="offset_y")  # -dt v_hat cos th_hat th_hat
        self.theta_hat = cp.Parameter(N, name="theta_hat")
        self.v_c_hat = cp.Parameter(N, name="v_c_hat")
        self.theta_trust = cp.Parameter(nonneg=True, name="theta_trust")
        self.v_trust = cp.Parameter(nonneg=True, name="v_trust")
        velocity_chain = self._velocity_chain()
        self.theta_dd = cp.Variable(N, name="theta_dd")
        self.theta = cp.Variable(N + 1, name="theta")
        self.theta_d = cp.Variable(N + 1, name="theta_d")
        v, vc, x, y = self.v, self.v_c, self.x, self.y
        th, thd, tdd = self.theta, self.theta_d, self.theta_dd
        cons = self._shared_constraints() + velocity_chain + [
            *self._heading_chain(th, thd, tdd),
            self._position_rows(x, self.x0, [(1.0, self.cth, v), (-1.0, self.vs, th)], offset=self.ox),
            self._position_rows(y, self.y0, [(1.0, self.sth, v), (1.0, self.vc_, th)], offset=self.oy),
            thd[1:] <= lim.yaw_rate_max_radps,
            -(thd[1:]) <= lim.yaw_rate_max_radps,
            tdd <= lim.yaw_accel_max_radps2,
            # curvature |theta_d| <= kappa v: linear jointly (rows the commands can reach)
            -(tdd) <= lim.yaw_accel_max_radps2,
            thd[1 + d :] <= lim.curvature_max_1pm * v[1 + d :],
            -thd[1 + d :] <= lim.curvature_max_1pm * v[1 + d :],
            th[1:] - self.theta_hat <= self.theta_trust,
            -(th[1:] - self.theta_hat) <= self.theta_trust,
            vc - self.v_c_hat <= self.v_trust,
            -(vc - self.v_c_hat) <= self.v_trust,
        ]
        signals = {"theta": th, "theta_d": thd, "theta_dd": tdd, "v": v, "v_c": vc, "x": x, "y": y}
        self._build(self._objective(signals), cons, {"v_c": vc, "theta_dd": tdd}, [v, th, thd, x, y])

    def solve(self, inst: Instance, last: Plan, theta_trust: float, v_trust: float) -> LayerResult:
        dt = self.dt
        v, th = last.v[:-1], last.theta[:-1]
        c, s = np.cos(th), np.sin(th)
        self._set_shared(inst, last.x, last.y)
        self._set_velocity_chain(inst, last)
        self.set(self.theta0, inst.theta0)
        self.set(self.theta_d0, inst.theta_d0)
        self.set(self.vs, v * s * dt)
        self.set(self.vc_, v * c * dt)
        self.set(self.ox, v * s * th * dt)
        self.set(self.oy, -v * c * th * dt)
        self.set(self.theta_hat, last.theta[1:])
        self.set(self.v_c_hat, last.v_c)
        self.set(self.theta_trust, theta_trust)
        self.set(self.v_trust, v_trust)
        r = self._solve()
        return LayerResult.of(r, lambda: r.values["v_c"], lambda: r.values["theta_dd"])


@dataclass
class SolveInfo:
    """What one MPC solve did (AM or joint), for stats and the benchmark.

    :param iterations: outer iterations (AM: angular + velocity pair; joint: one SCP step).
    :param qp_solves: number of QPs solved; :param qp_iterations: total Clarabel iterations.
    :param cost: final J on the true model; :param costs: J after every layer / step.
    :param solver_retries: QPs re-solved on a rebuilt Clarabel solver after a failed attempt.
    :param qp_time_s: time inside the QP backends, summed over the QPs [s] (``solve_time_s``
        minus this is the Python around the QPs: parameter values, rollouts, costs).
    :param qp_native_time_s: the part of ``qp_time_s`` inside the solver libraries' own calls
        [s] (the rest: the backends' data handling, e.g. the dense backend's condensing).
    :param early_stop: a QP failed after at least one completed iteration and the solve
        returned the last completed iterate instead of failing (``ok`` stays true).
    """

    ok: bool
    status: str
    iterations: int = 0
    qp_solves: int = 0
    qp_iterations: int = 0
    cost: float = float("inf")
    costs: list[float] = field(default_factory=list)
    solve_time_s: float = 0.0
    qp_time_s: float = 0.0
    qp_native_time_s: float = 0.0
    solver_retries: int = 0
    early_stop: bool = False

    def count(self, r: LayerResult) -> None:
        """Add one QP solve (a layer or an SCP step) to the counters."""
        self.qp_solves += 1
        self.qp_iterations += r.qp_iterations
        self.qp_time_s += r.solver_time_s
        self.qp_native_time_s += r.native_time_s
        self.solver_retries += int(r.retried)

    def add_work(self, other: SolveInfo) -> None:
        """Add the work of ``other`` (another solve for the same decision, e.g. from a second
        start, whose plan was not kept) to these counters: iterations, QPs, their solver
        iterations, retries and times; ``ok``, ``status``, the costs and ``early_stop`` stay
        this solve's."""
        for name in ("iterations", "qp_solves", "qp_iterations", "solver_retries",
                     "solve_time_s", "qp_time_s", "qp_native_time_s"):
            setattr(self, name, getattr(self, name) + getattr(other, name))

    def fail(self, status: str) -> None:
        """A QP (layer or SCP step) failed: the solve fails if no iteration has completed yet;
        after at least one completed iteration it stops early and keeps that iterate (``ok``
        stays true, ``early_stop`` is set, the status names the failure)."""
        if self.iterations >= 1:
            self.early_stop, self.status = True, f"early stop after {self.iterations}: {status}"
        else:
            self.ok, self.status = False, status


def collision_free(inst: Instance, plan: Plan) -> bool:
    """No true-model collision, road-edge or stop-line violation anywhere on the plan."""
    return bool(
        collision_violation(plan, inst).max(initial=0.0) <= 1e-9
        and road_violation(plan, inst).max(initial=0.0) <= 1e-9
        and stop_violation(plan, inst).max(initial=0.0) <= 1e-9
    )


def converged(previous: float, current: float, epsilon: float) -> bool:
    """Relative cost change below epsilon (absolute below epsilon for |J| < 1)."""
    return abs(current - previous) <= epsilon * max(1.0, abs(previous))


class JointSCP:
    """Sequential convex programming on the joint QP to the same tolerance as AM.

    As in :class:`agents.am_mpc.mpc.AlternatingMinimization`, a QP failure after at least one
    completed step stops early with the last completed iterate (``SolveInfo.early_stop``); a
    failure of the first step fails the solve.
    """

    def __init__(self, model: MotionModel) -> None:
        self.model = model
        self.layer = ByObstacleCount(JointLayer.shared, model)

    def qp_backend_fallbacks(self) -> int:
        """Chain fallbacks of the joint QPs (lifetime, :meth:`ByObstacleCount.qp_backend_fallbacks`)."""
        return self.layer.qp_backend_fallbacks()

    def solve(self, inst: Instance, guess: Plan) -> tuple[Plan, SolveInfo]:
        """Plan from ``guess`` (controls are re-simulated from ``inst``); plan in inst's frame."""
        t0 = time.perf_counter()
        it = self.model.config.iteration
        local = localize(inst)
        plan = self.model.repaired(local, guess.v_c, guess.theta_dd)
        info = SolveInfo(ok=True, status="solved", costs=[total_cost(self.model, local, plan)])
        for _ in range(it.max_iterations):
            r = self.layer.solve(local, plan, it.heading_trust_rad, it.velocity_trust_mps)
            info.count(r)
            if not r.ok:
                info.fail(f"joint: {r.status}")  # ``plan`` is still the last completed step
                break
            assert r.v_c is not None and r.theta_dd is not None, "a solved layer has its controls"
            plan = self.model.rollout(local, r.v_c, r.theta_dd)
            info.iterations += 1
            info.costs.append(total_cost(self.model, local, plan))
            if converged(info.costs[-2], info.costs[-1], it.epsilon):
                break
            if it.stop_when_collision_free and collision_free(local, plan):
                break
        info.cost = info.costs[-1] if info.ok else float("inf")
        info.solve_time_s = time.perf_counter() - t0
        return self.model.rollout(inst, plan.v_c, plan.theta_dd), info
