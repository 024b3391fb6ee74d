"""Algorithm 1 (alternating minimization) and the receding-horizon MPC around it.

:class:`AlternatingMinimization` — Babu et al., Algorithm 1:

1. start from an initial guess (v_c_hat, theta_dd_hat) and its trajectory (InitialTraj: the
   true model rolled out from the measured state);
2. angular layer (line 6): theta_dd with v fixed, linearized, trust region on theta;
3. velocity layer (line 12): v_c with theta_dd fixed, CCP step, no trust region;
4. repeat until the change of both layer costs is below epsilon, or the iteration cap; with
   ``iteration.stop_when_collision_free`` also as soon as the plan is collision free on the
   true model (the paper's "... and the collision avoidance constraints are not satisfied"
   loop condition; off by default: it stops before the costs converge).

[ours] "Layer cost" = the common objective J (:func:`agents.am_mpc.model.total_cost`) on the
true model after that layer, with the true collision violation in place of the slack; changes
are relative (:func:`agents.am_mpc.joint.converged`). Two readings of "both layer costs
change by less than epsilon" (``iteration.convergence``):

* ``step`` (default): the change a layer's own step makes to J — from the iterate it starts
  at to the one it returns, the same test the joint SCP applies to its steps. Converged when
  the latest angular step and the latest velocity step both changed J by less than epsilon,
  i.e. the plan is a fixed point of both layers. Checked after every layer, so when an
  angular step changes nothing after a velocity step that changed nothing, the solve stops
  without re-running the velocity layer (its input would be the same plan).
* ``lagged``: each layer's J against the same layer's J one iteration earlier (the initial
  guess's cost in the first iteration). At a fixed point this needs one more full iteration
  to confirm (two QPs) than ``step``; kept to reproduce earlier measurements.

The final plan is the last velocity-layer iterate: the velocity layer uses the exact model, so
its positions satisfy the (conservative) CCP rows exactly where the slack is zero. [ours]
After each velocity layer the yaw-rate profile is projected onto the curvature bound of the
new speeds (:meth:`MotionModel.repaired`, a no-op when it holds); without it a speed drop can
leave the next angular layer's trust-region centre outside its feasible set.

:class:`RecedingHorizonMPC` — warm starts and fallbacks (the paper: "initialized with the
output of a high-level planner; subsequent iterations warm-start from the previous solution"):

* first call: :meth:`MotionModel.lane_following_plan` [ours, in place of the planner];
* later calls: the previous plan shifted by the elapsed decision steps;
* on solver failure or a non-finite plan [ours, the documented fallback order]:
  (1) the previous plan shifted, if one exists, is not older than the horizon and, re-simulated
  from the measured state, is still free of collisions with the current predictions and of
  stop-line violations (:func:`shifted_usable`), then
  (2) braking within limits (which the agent replaces by the shared emergency brake,
  :mod:`agents.safety`, unless ``safety.emergency_brake`` is off): v_c ramps down at the
  comfortable a_min / 2 (first-order model: the command leads the speed), theta_dd steering
  the yaw rate to zero. Both are counted.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from agents.am_mpc.joint import JointSCP, SolveInfo, collision_free, converged
from agents.am_mpc.layers import AngularLayer, ByObstacleCount, VelocityLayer, localize
from agents.am_mpc.model import (
    Instance,
    MotionModel,
    Plan,
    collision_violation,
    stop_violation,
    total_cost,
)


class AlternatingMinimization:
    """Algorithm 1 on two persistent layers (each built once per obstacle count)."""

    def __init__(self, model: MotionModel) -> None:
        self.model = model
        self.angular = ByObstacleCount(AngularLayer.shared, model)
        self.velocity = ByObstacleCount(VelocityLayer.shared, model)

    def qp_backend_fallbacks(self) -> int:
        """Chain fallbacks of both layers' QPs (lifetime, :meth:`ByObstacleCount.qp_backend_fallbacks`)."""
        return self.angular.qp_backend_fallbacks() + self.velocity.qp_backend_fallbacks()

    def solve(self, inst: Instance, guess: Plan) -> tuple[Plan, SolveInfo]:
        """Plan from ``guess`` (its controls, re-simulated from ``inst``); plan in inst's frame."""
        t0 = time.perf_counter()
        m, it = self.model, self.model.config.iteration
        local = localize(inst)
        plan = m.repaired(local, guess.v_c, guess.theta_dd)
        j0 = total_cost(m, local, plan)
        info = SolveInfo(ok=True, status="solved", costs=[j0])
        j_theta_prev = j_v_prev = j0
        velocity_step_small = False  # the latest velocity step changed J by < epsilon
        for _ in range(it.max_iterations):
            accepted = plan  # the last accepted iterate (a velocity-layer plan after iteration 1)
            ra = self.angular.solve(local, plan, it.heading_trust_rad)
            info.count(ra)
            if not ra.ok:
                info.fail(f"angular: {ra.status}")
                break
            assert ra.theta_dd is not None, "a solved layer has its controls"
            plan = m.rollout(local, plan.v_c, ra.theta_dd)
            j_theta = total_cost(m, local, plan)
            angular_step_small = converged(j_v_prev, j_theta, it.epsilon)
            if it.convergence == "step" and velocity_step_small and angular_step_small:
                plan = accepted  # a fixed point of both layers: keep the velocity iterate
                break
            rv = self.velocity.solve(local, plan)
            info.count(rv)
            if not rv.ok:
                info.fail(f"velocity: {rv.status}")
                plan = accepted  # not the half-done angular iterate
                break
            assert rv.v_c is not None, "a solved layer has its controls"
            # Project the yaw rate onto |theta_d| <= kappa v of the *new* speeds (a no-op when
            # they already hold): the next angular layer's trust region is centred on this plan.
            plan = m.repaired(local, rv.v_c, plan.theta_dd)
            j_v = total_cost(m, local, plan)
            info.iterations += 1
            info.costs += [j_theta, j_v]
            velocity_step_small = converged(j_theta, j_v, it.epsilon)
            if it.convergence == "step":
                done = angular_step_small and velocity_step_small
            else:
                done = converged(j_theta_prev, j_theta, it.epsilon) and converged(j_v_prev, j_v, it.epsilon)
            done = done or (it.stop_when_collision_free and collision_free(local, plan))
            j_theta_prev, j_v_prev = j_theta, j_v
            if done:
                break
        info.cost = info.costs[-1] if info.ok else float("inf")
        info.solve_time_s = time.perf_counter() - t0
        return m.rollout(inst, plan.v_c, plan.theta_dd), info


def make_solver(model: MotionModel) -> AlternatingMinimization | JointSCP:
    """The solver named by ``config.method`` (``am`` or ``joint``)."""
    return JointSCP(model) if model.config.method == "joint" else AlternatingMinimization(model)


class RecedingHorizonMPC:
    """One solver, warm starts, fallbacks and counters."""

    def __init__(self, model: MotionModel) -> None:
        self.model = model
        self.solver = make_solver(model)
        self.previous: Plan | None = None
        self.previous_age = 0  # decision steps since ``previous`` was planned
        self.counts = self._zero_counts()
        self._qp_fallbacks0 = 0
        self.last_info: SolveInfo | None = None
        self.last_guess: Plan | None = None

    @staticmethod
    def _zero_counts() -> dict[str, int]:
        """Counters named as in :class:`agents.base.AgentStats` (``iterations``: the sum)."""
        return {"solves": 0, "iterations": 0, "solver_failures": 0, "fallbacks_shifted_plan": 0,
                "fallbacks_braking": 0, "solver_retries": 0, "early_stops_on_failure": 0,
                "lane_change_starts": 0, "lane_change_taken": 0}

    def reset(self) -> None:
        """A new episode: no previous plan, counters at 0."""
        self.previous, self.previous_age = None, 0
        self.counts = self._zero_counts()
        self._qp_fallbacks0 = self._qp_fallbacks()

    def qp_backend_fallbacks(self) -> int:
        """QP solves since :meth:`reset` that a later backend of the QP chain took over (e.g.
        Clarabel after a failed dense solve), over every layer of the solver."""
        return self._qp_fallbacks() - self._qp_fallbacks0

    def _qp_fallbacks(self) -> int:
        """The chain fallbacks of every layer built so far (lifetime counts of their solvers)."""
        return self.solver.qp_backend_fallbacks()

    def initial_guess(self, inst: Instance, steps: int) -> Plan:
        if self.previous is None:
            return self.model.lane_following_plan(inst)
        return self.model.shifted(self.previous, inst, steps)

    def plan(
        self, inst: Instance, steps_since_last: int = 1, accept: Callable[[Plan], bool] | None = None
    ) -> tuple[Plan, str]:
        """A plan for ``inst``; returns (plan, source) with source in
        ``"solved" | "fallback_shifted" | "fallback_braking"``; never raises for solver trouble.

        :param accept: a further check of a solved plan (e.g. it stays on the road); a plan
            it rejects counts as a solver failure and the fallbacks take over.
        """
        self.counts["solves"] += 1
        self.previous_age += steps_since_last
        try:
            guess = self.initial_guess(inst, self.previous_age)
            self.last_guess = guess  # kept so that benchmarks can record (instance, guess)
            plan, info = self.solver.solve(inst, guess)
            ok = info.ok and _finite(plan) and (accept is None or bool(accept(plan)))
            if ok:
                plan, info = self.lane_change_alternative(inst, guess, plan, info, accept)
        except Exception as exc:  # noqa: BLE001 - e.g. NaN in the data: a failure, not a crash
            info = SolveInfo(ok=False, status=f"error: {exc}")
            plan, ok = None, False
        self.last_info = info
        self.counts["iterations"] += info.iterations
        self.counts["solver_retries"] += info.solver_retries
        self.counts["early_stops_on_failure"] += int(ok and info.early_stop)
        if ok:
            assert plan is not None, "ok: the solver returned a plan"
            self.previous, self.previous_age = plan, 0
            return plan, "solved"
        self.counts["solver_failures"] += 1
        if self.previous is not None and self.previous_age < self.model.N:
            shifted = self.model.shifted(self.previous, inst, self.previous_age)
            if shifted_usable(shifted, inst):
                self.counts["fallbacks_shifted_plan"] += 1
                return shifted, "fallback_shifted"
        self.counts["fallbacks_braking"] += 1
        return braking_plan(self.model, inst), "fallback_braking"


    def lane_change_alternative(
        self, inst: Instance, guess: Plan, plan: Plan, info: SolveInfo, accept: Callable[[Plan], bool] | None
    ) -> tuple[Plan, SolveInfo]:
        """``iteration.lane_change_start`` [ours]: the plan solved from ``guess``, or the one
        solved from a lane-change guess (:meth:`MotionModel.lane_change_plan`, each side one
        ``lane_change_offset_m`` over that stays inside the corridor [y_min, y_max]) if that
        has the lower J and passes ``accept``.

        Tried only while the ego is within a quarter offset of its target lane and the first
        plan's peak |planned acceleration| exceeds ``lane_change_trigger_mps2`` (braking behind a
        braking leader, running away from a car closing from behind): the alternation is a
        local method, and about an in-lane iterate the linearized collision rows have no lateral
        gradient (dy = 0), so it brakes or accelerates where moving over a lane is cheaper in J
        (and smoother: through a speed lag the realised jerk grows with the realised
        acceleration). The work of the other solves (iterations, QPs, retries, times) is added
        to the returned info (:meth:`SolveInfo.add_work`).
        """
        it, m = self.model.config.iteration, self.model
        if not it.lane_change_start or abs(inst.y0 - inst.y_target) > it.lane_change_offset_m / 4.0:
            return plan, info
        if np.max(np.abs(np.diff(plan.v))) / m.dt <= it.lane_change_trigger_mps2:
            return plan, info
        best, best_info, extra = plan, info, []
        for dy in (it.lane_change_offset_m, -it.lane_change_offset_m):
            if not inst.y_min <= inst.y0 + dy <= inst.y_max:
                continue
            self.counts["lane_change_starts"] += 1
            try:
                alt, alt_info = self.solver.solve(inst, m.lane_change_plan(localize(inst), guess, dy))
            except Exception:  # noqa: BLE001 - the first plan stands
                continue
            extra.append(alt_info)
            if alt_info.ok and _finite(alt) and alt_info.cost < best_info.cost and (accept is None or bool(accept(alt))):
                best, best_info = alt, alt_info
        for other in [info, *extra]:
            if other is not best_info:
                best_info.add_work(other)
        if best is not plan:
            self.counts["lane_change_taken"] += 1
        return best, best_info


def braking_plan(model: MotionModel, inst: Instance) -> Plan:
    """Fallback (2): brake at a_min / 2 [ours: firm but within limits] to a stop, yaw rate to 0."""
    dt, lim = model.dt, model.limits
    decel = 0.5 * lim.a_min_mps2
    v0 = float(np.clip(inst.v0, 0.0, lim.v_max_mps))
    v_c = np.maximum(0.0, v0 + decel * dt * np.arange(1, model.N + 1))
    theta_dd = np.zeros(model.N)
    rate = inst.theta_d0
    for i in range(model.N):
        theta_dd[i] = float(np.clip(-rate / dt, -lim.yaw_accel_max_radps2, lim.yaw_accel_max_radps2))
        rate += theta_dd[i] * dt
    return model.rollout(inst, v_c, theta_dd)


def shifted_usable(plan: Plan, inst: Instance, tol: float = 1e-6) -> bool:
    """A shifted plan is usable as a fallback if it is finite and, on the true model from the
    measured state, collides with no predicted obstacle and crosses no red stop line (road
    edges are not checked: a few cm over an edge are no reason to brake at full authority)."""
    return _finite(plan) and bool(
        collision_violation(plan, inst).max(initial=0.0) <= tol and stop_violation(plan, inst).max(initial=0.0) <= tol
    )


def _finite(plan: Plan) -> bool:
    return bool(np.all(np.isfinite(plan.v_c)) and np.all(np.isfinite(plan.theta_dd)))


__all__ = ["AlternatingMinimization", "RecedingHorizonMPC", "braking_plan", "localize", "make_solver", "shifted_usable"]
