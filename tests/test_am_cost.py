"""One objective: every layer's QP objective equals the numpy J (model.total_cost) up to a
constant, on random instances and random controls (issue 13, deliverable 2).

The QP objective is evaluated at the true-model rollout of the controls (states, positions)
with the slacks set to the plan's true violations (collision, road edge, stop line), on
instances with an obstacle, a narrow road and a stop line, so that J's slack terms are active
too. Within one instance the difference must not depend on the controls: a term written
differently in CVXPY and numpy (a weight, an index, a missing term) makes it vary. Both come
from one definition (``MotionModel.terms``, ``SLACK_TERMS``); this checks the translation.
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.am_mpc.config import load_am_config
from agents.am_mpc.joint import JointLayer
from agents.am_mpc.layers import AngularLayer, VelocityLayer, localize
from agents.am_mpc.model import (
    MotionModel,
    collision_violation,
    cost_targets,
    cost_terms,
    road_violation,
    stop_violation,
    total_cost,
)
from tests.am_instances import following_instance, free_road_instance


def qp_objective_at(layer, plan, slacks: dict | None = None) -> float:
    """The layer problem's objective with every variable set from ``plan`` (slacks from
    ``slacks`` by name, else 0)."""
    for p in layer.problem.parameters():
        p.value = layer._values[p.id].reshape(p.shape)
    for var in layer.problem.variables():
        name = var.name()
        if slacks is not None and name in slacks:
            var.value = slacks[name]
        else:
            var.value = getattr(plan, name) if hasattr(plan, name) else np.zeros(var.shape)
    return float(layer.problem.objective.value)


def true_slacks(plan, inst) -> dict:
    """Per-step slacks equal to the plan's true violations (the value J charges)."""
    return {"s": collision_violation(plan, inst), "s_road": road_violation(plan, inst),
            "s_stop": stop_violation(plan, inst)}


LAYER_ARGS = {AngularLayer: (0.1,), VelocityLayer: (), JointLayer: (0.1, 3.0)}


def random_instance(model, rng):
    """A leader ahead in the ego's lane, a narrow road and a stop line, random ego state."""
    inst = localize(following_instance(model, gap_m=rng.uniform(2, 8), leader_speed=rng.uniform(5, 15),
                                       v0=rng.uniform(5, 20), v_desired=rng.uniform(10, 25)))
    return type(inst)(**{**inst.__dict__, "y_min": -0.3, "y_max": 0.3, "a0": rng.uniform(-1, 1),
                         "theta_d0": rng.uniform(-0.05, 0.05), "x_stop": rng.uniform(20, 60),
                         "last_command": rng.uniform(5, 20),
                         "past_commands": rng.uniform(5, 20, model.delay_steps)})


@pytest.mark.parametrize("layer_cls", [AngularLayer, VelocityLayer, JointLayer])
@pytest.mark.parametrize("actuator", [{"model": "first_order", "tau_s": 0.5, "dead_time_s": 0.2}, {"model": "none"}])
def test_qp_objective_equals_numpy_cost_up_to_a_constant(layer_cls, actuator):
    # command_step on (default 0) so that every term of J is in the QP
    model = MotionModel(load_am_config({"actuator": actuator, "cost": {"command_step": 0.3}}))
    layer = layer_cls(model, 1)
    rng = np.random.default_rng(7)
    for _ in range(3):  # random instances
        inst = random_instance(model, rng)
        last = model.rollout(inst, rng.uniform(5, 20, model.N), rng.uniform(-0.2, 0.2, model.N))
        layer.solve(inst, last, *LAYER_ARGS[layer_cls])  # sets every parameter (the QP may be infeasible)
        offsets = []
        for _ in range(3):  # random controls of the layer's own block, the other block fixed
            v_c = last.v_c if layer_cls is AngularLayer else rng.uniform(5, 20, model.N)
            theta_dd = last.theta_dd if layer_cls is VelocityLayer else rng.uniform(-0.3, 0.3, model.N)
            plan = model.rollout(inst, v_c, theta_dd)
            terms = cost_terms(model, inst, plan)
            assert terms["slack"] > 0 and terms["road_slack"] > 0  # the slack terms are checked too
            offsets.append(qp_objective_at(layer, plan, true_slacks(plan, inst)) - total_cost(model, inst, plan))
        scale = max(1.0, abs(total_cost(model, inst, plan)))
        assert np.ptp(offsets) <= 1e-7 * scale, offsets


@pytest.mark.parametrize("slack", ["per_family", "per_block"])
@pytest.mark.parametrize("layer_cls", [AngularLayer, VelocityLayer, JointLayer])
def test_per_family_objective_equals_numpy_cost_without_violations(layer_cls, slack):
    """With one slack per family (weight N), or per family and block (weight = the block's
    length), the objective still equals J up to a constant where no constraint needs a slack."""
    model = MotionModel(load_am_config({"slack_structure": slack, "slack_blocks": 7}))
    layer = layer_cls(model, 1)
    rng = np.random.default_rng(3)
    inst = localize(free_road_instance(model, v0=rng.uniform(5, 20)))
    inst = type(inst)(**{**inst.__dict__, "y_min": -50.0, "y_max": 50.0, "a0": rng.uniform(-1, 1)})
    last = model.rollout(inst, rng.uniform(5, 20, model.N), rng.uniform(-0.2, 0.2, model.N))
    layer.solve(inst, last, *LAYER_ARGS[layer_cls])
    offsets = []
    for _ in range(3):
        v_c = last.v_c if layer_cls is AngularLayer else rng.uniform(5, 20, model.N)
        theta_dd = last.theta_dd if layer_cls is VelocityLayer else rng.uniform(-0.3, 0.3, model.N)
        plan = model.rollout(inst, v_c, theta_dd)
        offsets.append(qp_objective_at(layer, plan) - total_cost(model, inst, plan))
    assert np.ptp(offsets) <= 1e-7 * max(1.0, abs(total_cost(model, inst, plan))), offsets


def test_every_weight_reaches_the_numpy_cost():
    """Each CostConfig weight of J changes cost_terms (no weight is silently ignored)."""
    rng = np.random.default_rng(5)
    base = MotionModel(load_am_config({}))
    inst = random_instance(base, rng)
    v_c, theta_dd = rng.uniform(5, 20, base.N), rng.uniform(-0.2, 0.2, base.N)
    j0 = total_cost(base, inst, base.rollout(inst, v_c, theta_dd))
    weights = [f for f in base.config.cost.__dataclass_fields__ if f != "goal_accel_mps2"]
    for name in weights:
        model = MotionModel(load_am_config({"cost": {name: getattr(base.config.cost, name) + 1.0}}))
        assert total_cost(model, inst, model.rollout(inst, v_c, theta_dd)) > j0, name


@pytest.mark.parametrize("layer_cls", [AngularLayer, VelocityLayer, JointLayer])
@pytest.mark.parametrize("actuator", [{"model": "first_order", "tau_s": 0.5, "dead_time_s": 0.2}, {"model": "none"}])
def test_qp_dynamics_equal_the_numpy_rollout_at_the_linearization_point(layer_cls, actuator):
    """Every equality row of the layer (heading and actuator chains, positions) holds for the
    numpy rollout about which the layer is linearized: the two model definitions agree."""
    model = MotionModel(load_am_config({"actuator": actuator}))
    layer = layer_cls(model, 1)
    rng = np.random.default_rng(11)
    inst = localize(free_road_instance(model, v0=12.0))
    inst = type(inst)(**{**inst.__dict__, "theta_d0": 0.03, "past_commands": rng.uniform(5, 20, model.delay_steps)})
    last = model.rollout(inst, rng.uniform(5, 20, model.N), rng.uniform(-0.2, 0.2, model.N))
    layer.solve(inst, last, *LAYER_ARGS[layer_cls])
    qp_objective_at(layer, last)  # sets parameters and variables from ``last``
    equalities = [c for c in layer.problem.constraints if type(c).__name__ == "Equality"]
    assert len(equalities) >= 4
    for c in equalities:
        assert float(np.max(np.abs(c.residual))) <= 1e-9, c


def test_stacked_terms_equal_the_terms_one_by_one():
    """cost_terms evaluates J's terms as one stacked mat-vec: the same values as each term's own."""
    model = MotionModel(load_am_config({"cost": {"command_step": 0.3}}))
    rng = np.random.default_rng(9)
    inst = random_instance(model, rng)
    plan = model.rollout(inst, rng.uniform(5, 20, model.N), rng.uniform(-0.2, 0.2, model.N))
    targets = cost_targets(model, inst)
    one_by_one = [t.value(getattr(plan, t.signal), targets) for t in model.terms]
    np.testing.assert_allclose(model._stack.values(plan, targets), one_by_one, rtol=1e-12)
