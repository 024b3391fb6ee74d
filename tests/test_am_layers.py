"""AM-MPC layers on constructed instances (no simulator)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from agents.am_mpc.config import load_am_config
from agents.am_mpc.joint import JointLayer, JointSCP
from agents.am_mpc.layers import AngularLayer, VelocityLayer, localize
from agents.am_mpc.model import MotionModel, collision_violation, ellipse_g, total_cost
from agents.am_mpc.mpc import AlternatingMinimization
from tests.am_instances import following_instance, free_road_instance, lane_change_instance
from tests.helpers import count_extractions


@pytest.fixture(scope="module")
def model() -> MotionModel:
    return MotionModel(load_am_config({"actuator": {"model": "first_order", "tau_s": 0.5}}))


@pytest.fixture(scope="module")
def layers(model):
    return AngularLayer(model), VelocityLayer(model)


def test_layers_are_dpp(model, layers):
    for layer in (*layers, JointLayer(model)):
        assert layer.problem.is_dpp()
        assert layer.problem.is_dcp()


def test_layers_of_one_model_share_the_formulation_not_the_solver(monkeypatch):
    """The runner builds an agent per episode: a second layer of the same model structure
    reuses the CVXPY problem and its QP map (no extraction) but has its own model, solver and
    values, and solves exactly as a layer built from scratch, whatever the first one solved.
    Another actuator or slot count, or the cvxpy path, gets its own problem."""
    cfg = {"actuator": {"model": "first_order", "tau_s": 0.4321}}  # a model no other test shares
    m1, m2 = MotionModel(load_am_config(cfg)), MotionModel(load_am_config(cfg))
    first = AngularLayer.shared(m1, 1)
    extractions = count_extractions(monkeypatch)
    second = AngularLayer.shared(m2, 1)
    assert extractions["n"] == 0
    assert second.problem is first.problem and second.solver.data is first.solver.data
    assert second.model is m2 and second.solver.backends[0] is not first.solver.backends[0]
    fresh = AngularLayer(m2, 1)  # from scratch: its own problem and extraction
    assert extractions["n"] == 1 and fresh.problem is not first.problem
    a, b = following_instance(m1), lane_change_instance(m1)
    for inst in (b, a):  # the first layer solves other instances in between
        first.solve(localize(a), m1.lane_following_plan(localize(a)), 0.1)
        local = localize(inst)
        guess = m2.lane_following_plan(local)
        r_shared, r_fresh = second.solve(local, guess, 0.1), fresh.solve(local, guess, 0.1)
        assert r_shared.ok and np.array_equal(r_shared.theta_dd, r_fresh.theta_dd)
        assert r_shared.objective == r_fresh.objective and r_shared.qp_iterations == r_fresh.qp_iterations
    # the solvers' layers are shared the same way
    am1, am2 = AlternatingMinimization(m1), AlternatingMinimization(m2)
    assert am2.velocity.last.problem is am1.velocity.last.problem
    assert am2.velocity.last.solver is not am1.velocity.last.solver
    assert JointSCP(m2).layer.last.problem is JointSCP(m1).layer.last.problem
    n = extractions["n"]
    other_tau = MotionModel(load_am_config({"actuator": {"model": "first_order", "tau_s": 0.4322}}))
    assert AngularLayer.shared(other_tau, 1).problem is not first.problem
    assert AngularLayer.shared(m2, 2).problem is not first.problem
    assert extractions["n"] == n + 2
    slow = MotionModel(load_am_config({**cfg, "iteration": {"solver": "cvxpy"}}))
    assert AngularLayer.shared(slow, 1).problem is not AngularLayer.shared(slow, 1).problem


def test_fast_path_matches_cvxpy(model):
    slow = MotionModel(load_am_config({"actuator": {"model": "first_order"}, "iteration": {"solver": "cvxpy"}}))
    inst = lane_change_instance(model)
    guess = model.lane_following_plan(inst)
    for fast_layer, slow_layer in ((AngularLayer(model), AngularLayer(slow)), (VelocityLayer(model), VelocityLayer(slow))):
        args = (inst, guess, 0.1) if isinstance(fast_layer, AngularLayer) else (inst, guess)
        a, b = fast_layer.solve(*args), slow_layer.solve(*args)
        assert a.ok and b.ok
        np.testing.assert_allclose(a.v_c, b.v_c, atol=1e-4)
        np.testing.assert_allclose(a.theta_dd, b.theta_dd, atol=1e-4)


def test_velocity_layer_decreases_the_true_cost(model, layers):
    """Exact model + conservative CCP rows: J never increases (block-coordinate step)."""
    _, vel = layers
    for inst, must_improve in ((following_instance(model), True), (lane_change_instance(model), False)):
        plan = model.lane_following_plan(inst)
        costs = [total_cost(model, inst, plan)]
        for _ in range(3):
            r = vel.solve(inst, plan)
            assert r.ok
            plan = model.rollout(inst, r.v_c, plan.theta_dd)
            costs.append(total_cost(model, inst, plan))
        assert all(b <= a + 1e-6 * max(1.0, abs(a)) for a, b in itertools.pairwise(costs)), costs
        assert costs[-1] < costs[0] or not must_improve


def test_angular_layer_decreases_its_cost(model, layers):
    ang, _ = layers
    inst = lane_change_instance(model, rear_gap_m=80.0)
    plan = model.lane_following_plan(inst)
    costs = [total_cost(model, inst, plan)]
    for _ in range(4):
        r = ang.solve(inst, plan, 0.05)
        assert r.ok
        plan = model.rollout(inst, plan.v_c, r.theta_dd)
        costs.append(total_cost(model, inst, plan))
    assert all(b < a for a, b in itertools.pairwise(costs)), costs


def test_trust_region_bounds_the_heading_change(model, layers):
    ang, _ = layers
    inst = lane_change_instance(model, rear_gap_m=80.0)
    plan = model.lane_following_plan(inst)
    for trust in (0.01, 0.03):
        r = ang.solve(inst, plan, trust)
        assert r.ok
        new = model.rollout(inst, plan.v_c, r.theta_dd)
        change = np.abs(new.theta - plan.theta)
        assert change.max() <= trust + 1e-6
        assert change.max() >= 0.9 * trust  # the bound is active: the lane change wants more


def test_velocity_layer_has_no_trust_region(model, layers):
    """Structurally (no trust parameter) and in effect: one step moves v_c by > 10 m/s."""
    _, vel = layers
    names = {p.name() for p in vel.problem.parameters()}
    assert not any("trust" in n for n in names), names
    inst = free_road_instance(model, v0=10.0, v_desired=25.0)
    plan = model.lane_following_plan(inst)
    r = vel.solve(inst, plan)
    assert r.ok
    assert np.max(np.abs(r.v_c - plan.v_c)) > 10.0
    assert abs(model.velocity(inst.v0, r.v_c)[-1] - 25.0) < 1.0


def test_ccp_iterates_stay_feasible_for_the_true_ellipse(model, layers):
    """The linearized ellipse under-estimates the convex g: a feasible start stays feasible."""
    _, vel = layers
    inst = following_instance(model, gap_m=30.0, leader_speed=12.0, v_desired=25.0)
    plan = model.lane_following_plan(inst)
    plan = model.rollout(inst, np.full(model.N, 12.0), plan.theta_dd)  # a safe start
    assert collision_violation(plan, inst).max() == 0.0
    for _ in range(4):
        r = vel.solve(inst, plan)
        assert r.ok
        plan = model.rollout(inst, r.v_c, plan.theta_dd)
        g = ellipse_g(plan.x, plan.y, inst.obstacles)
        assert g.min() >= 1.0 - 1e-6
    assert g.min() < 1.05  # the constraint is active, so the test is not vacuous


def test_am_converges_and_respects_the_ellipse(model):
    am = AlternatingMinimization(model)
    for gap, reach in ((40.0, False), (80.0, True)):  # 40 m: the rear car blocks the lane
        inst = lane_change_instance(model, rear_gap_m=gap)
        plan, info = am.solve(inst, model.lane_following_plan(inst))
        assert info.ok and 1 <= info.iterations <= model.config.iteration.max_iterations
        assert info.cost < info.costs[0]
        assert collision_violation(plan, inst).max() < 1e-6
        assert (abs(plan.y[-1] - inst.y_target) < 0.5) == reach


@pytest.mark.parametrize("rear_gap_m", [40.0, 80.0])
def test_step_convergence_stops_at_the_fixed_point_without_a_confirming_iteration(rear_gap_m):
    """``convergence: step`` ends as soon as the latest angular and velocity steps both change
    J by < epsilon; ``lagged`` needs one more iteration to see it. Same plan cost (within eps)."""
    base = {"actuator": {"model": "first_order", "tau_s": 0.5}}
    solved = {}
    for rule in ("step", "lagged"):
        m = MotionModel(load_am_config({**base, "iteration": {"convergence": rule}}))
        inst = lane_change_instance(m, rear_gap_m=rear_gap_m)
        solved[rule] = AlternatingMinimization(m).solve(inst, m.lane_following_plan(inst))[1]
    step, lagged = solved["step"], solved["lagged"]
    assert step.ok and lagged.ok
    assert lagged.iterations < m.config.iteration.max_iterations  # lagged converged too
    assert step.qp_solves < lagged.qp_solves
    eps = m.config.iteration.epsilon
    assert abs(step.cost - lagged.cost) <= eps * abs(lagged.cost)
    # stopped at a fixed point: the last velocity step changed J by < eps (the angular step
    # after it, when the solve ends there, is not recorded: its plan is not kept)
    c = step.costs
    assert abs(c[-1] - c[-2]) <= eps * abs(c[-2])


def test_joint_scp_solves_the_same_problem(model):
    joint = JointSCP(model)
    inst = following_instance(model)
    plan, info = joint.solve(inst, model.lane_following_plan(inst))
    assert info.ok and info.cost < info.costs[0]
    assert collision_violation(plan, inst).max() < 1e-3


def test_localize_keeps_the_cost(model):
    inst = lane_change_instance(model)
    from dataclasses import replace

    shifted = replace(inst, x0=500.0, obstacles=replace(inst.obstacles, x=inst.obstacles.x + 500.0))
    plan = model.lane_following_plan(shifted)
    local = localize(shifted)
    assert local.x0 == 0.0
    assert total_cost(model, shifted, plan) == pytest.approx(
        total_cost(model, local, model.rollout(local, plan.v_c, plan.theta_dd)), rel=1e-9
    )


def test_dead_time_uses_the_issued_commands():
    """With a 0.2 s dead time the first two steps follow the already issued commands."""
    from dataclasses import replace

    model = MotionModel(load_am_config({"actuator": {"model": "first_order", "tau_s": 0.5, "dead_time_s": 0.2}}))
    assert model.delay_steps == 2
    inst = replace(free_road_instance(model, v0=15.0, v_desired=25.0), past_commands=np.array([15.0, 14.0]))
    am = AlternatingMinimization(model)
    plan, info = am.solve(inst, model.lane_following_plan(inst))
    assert info.ok
    alpha = model.alpha
    v1 = alpha * 15.0 + (1 - alpha) * 15.0
    v2 = alpha * v1 + (1 - alpha) * 14.0
    np.testing.assert_allclose(plan.v[1:3], [v1, v2], atol=1e-9)
    assert plan.v[-1] > 20.0  # and the free commands then accelerate towards 25 m/s


@pytest.mark.parametrize("layer_cls", [AngularLayer, VelocityLayer, JointLayer])
def test_compact_rows_give_the_same_optimum_with_fewer_rows(model, layer_cls):
    """``obstacles.compact_rows``: one QP per obstacle count, without absent slots' rows."""
    from agents.am_mpc.layers import ByObstacleCount

    full_model = MotionModel(load_am_config({"actuator": {"model": "first_order", "tau_s": 0.5},
                                             "obstacles": {"compact_rows": False}}))
    inst = localize(lane_change_instance(model, rear_gap_m=40.0))
    present = int(np.count_nonzero(inst.obstacles.present))
    assert 1 <= present < model.config.obstacles.max_count
    guess = model.lane_following_plan(inst)
    args = {AngularLayer: (0.1,), VelocityLayer: (), JointLayer: (0.1, 3.0)}[layer_cls]
    compact, full = ByObstacleCount(layer_cls, model), ByObstacleCount(layer_cls, full_model)
    a, b = compact.solve(inst, guess, *args), full.solve(inst, guess, *args)
    assert a.ok and b.ok
    assert compact.last.M == present and full.last.M == model.config.obstacles.max_count
    assert compact.solver.data.n_ineq < full.solver.data.n_ineq  # fewer constraint rows
    np.testing.assert_allclose(a.objective, b.objective, rtol=1e-6, atol=1e-6)
    for name in ("v_c", "theta_dd"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-4)


@pytest.mark.parametrize("method", ["am", "joint"])
def test_solve_info_counts_every_qp_and_its_solver_time(model, method):
    """qp_solves counts each layer / SCP QP, and qp_time_s (inside the QP backend) is part of
    the solve's wall time, qp_native_time_s (inside Clarabel's own calls) part of that: the
    AM-vs-joint benchmark's per-QP comparison relies on all three."""
    solver = AlternatingMinimization(model) if method == "am" else JointSCP(model)
    inst = lane_change_instance(model, rear_gap_m=40.0)
    solver.solve(inst, model.lane_following_plan(inst))  # first solve: Clarabel set-up
    _plan, info = solver.solve(inst, model.lane_following_plan(inst))
    assert info.ok
    per_iteration = 2 if method == "am" else 1
    assert per_iteration * info.iterations <= info.qp_solves <= per_iteration * info.iterations + 1
    assert info.qp_iterations >= info.qp_solves  # Clarabel takes >= 1 iteration per QP
    assert 0.0 < info.qp_native_time_s < info.qp_time_s < info.solve_time_s


def test_collision_row_keeps_the_ego_on_its_side_of_a_stopping_leader():
    """A guess inside the ellipse beyond the obstacle (a warm start driving through a leader
    predicted to stop) is linearized about its mirror image: the row pushes the ego back."""
    from agents.am_mpc.layers import collision_rows
    from agents.am_mpc.model import Obstacles

    N = 3
    obs = Obstacles(x=np.full((1, N + 1), 20.0), y=np.zeros((1, N + 1)), a=np.array([5.0]),
                    b=np.array([2.0]), present=np.array([True]))
    x_hat = np.array([0.0, 10.0, 21.0, 30.0])  # step 2 inside, beyond the centre; step 3 outside
    y_hat = np.zeros(N + 1)
    gx, gy, rhs = collision_rows(obs, x_hat, y_hat)
    row = lambda i, x: gx[0, i - 1] * x + gy[0, i - 1] * 0.0 >= rhs[0, i - 1]  # noqa: E731
    assert gx[0, 1] < 0.0  # step 2: pushed back, not through
    assert row(2, 6.0) and not row(2, 21.0) and not row(2, 26.0)  # conservative: x <= 7
    assert gx[0, 2] > 0.0 and row(3, 30.0)  # step 3 is outside the ellipse: the usual row
    # an obstacle the ego is already ahead of, guess inside behind it: pushed forward
    gx2, _, _ = collision_rows(obs, np.array([30.0, 25.0, 19.0, 25.0]), y_hat)
    assert gx2[0, 1] > 0.0


def test_command_step_cost_pulls_the_first_command_to_the_last_one():
    """cost.command_step: ((v_c[0] - last issued command) / dt)^2 in the QP and in J alike."""
    from dataclasses import replace

    base = MotionModel(load_am_config({"actuator": {"model": "first_order", "tau_s": 0.5}}))
    stepped = MotionModel(load_am_config({"actuator": {"model": "first_order", "tau_s": 0.5},
                                          "cost": {"command_step": 5.0}}))
    slow = MotionModel(load_am_config({"actuator": {"model": "first_order", "tau_s": 0.5},
                                       "cost": {"command_step": 5.0}, "iteration": {"solver": "cvxpy"}}))
    inst = following_instance(stepped)
    inst = replace(inst, last_command=inst.v0 + 1.0)
    plan = stepped.lane_following_plan(inst)
    free, held, ref = VelocityLayer(base).solve(inst, plan), VelocityLayer(stepped).solve(inst, plan), VelocityLayer(slow).solve(inst, plan)
    assert free.ok and held.ok and ref.ok
    np.testing.assert_allclose(held.v_c, ref.v_c, atol=1e-4)  # fast path = CVXPY (DPP parameter)
    assert abs(held.v_c[0] - inst.last_command) < abs(free.v_c[0] - inst.last_command)
    j_before = total_cost(stepped, inst, plan)
    j_after = total_cost(stepped, inst, stepped.rollout(inst, held.v_c, plan.theta_dd))
    assert j_after <= j_before + 1e-6 * abs(j_before)
    # no command issued yet: measured speed instead
    assert replace(inst, last_command=float("nan")).previous_command == inst.v0


@pytest.mark.parametrize(("dead_time_s", "steps"), [(0.15, 2), (0.25, 3), (0.05, 1), (0.3, 3), (0.0, 0)])
def test_dead_time_steps_round_halves_up_as_the_environment(dead_time_s: float, steps: int) -> None:
    """The model's dead time in decision steps is the environment's rule (nearest, halves
    up): Python's round gave 0.15 s at 0.1 s steps 1 step (0.15 / 0.1 = 1.4999...) and 0.25 s 2."""
    cfg = load_am_config({"actuator": {"model": "first_order", "tau_s": 0.5, "dead_time_s": dead_time_s}})
    assert MotionModel(cfg).delay_steps == steps
