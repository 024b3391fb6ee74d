"""One objective: every layer's QP objective equals the numpy J (model.total_cost) up to a
constant, on random instances and random controls (issue 13, deliverable 2).

The QP objective is evaluated at the true-model rollout of the controls (states, positions)
with zero slacks, on instances without obstacles and with the plan inside the road, so that
J's slack terms are zero too. Within one instance the difference must not depend on the
controls: a term written differently in CVXPY and numpy (a weight, an index, a missing term)
makes it vary.
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.am_mpc.config import load_am_config
from agents.am_mpc.joint import JointLayer
from agents.am_mpc.layers import AngularLayer, VelocityLayer, localize
from agents.am_mpc.model import MotionModel, total_cost
from tests.am_instances import free_road_instance


def qp_objective_at(layer, plan) -> float:
    """The layer problem's objective with every variable set from ``plan`` (slacks 0)."""
    for p in layer.problem.parameters():
        p.value = layer._values[p.id].reshape(p.shape)
    for var in layer.problem.variables():
        name = var.name()
        var.value = getattr(plan, name) if hasattr(plan, name) else np.zeros(var.shape)
    return float(layer.problem.objective.value)


@pytest.mark.parametrize("layer_cls", [AngularLayer, VelocityLayer, JointLayer])
@pytest.mark.parametrize("actuator", [{"model": "first_order", "tau_s": 0.5, "dead_time_s": 0.2}, {"model": "none"}])
def test_qp_objective_equals_numpy_cost_up_to_a_constant(layer_cls, actuator):
    model = MotionModel(load_am_config({"actuator": actuator}))
    layer = layer_cls(model, 1)
    rng = np.random.default_rng(7)
    for _ in range(3):  # random instances
        inst = localize(free_road_instance(model, v0=rng.uniform(5, 20), v_desired=rng.uniform(10, 25)))
        inst = type(inst)(**{**inst.__dict__, "y_min": -50.0, "y_max": 50.0, "a0": rng.uniform(-1, 1),
                             "theta_d0": rng.uniform(-0.05, 0.05), "past_commands": rng.uniform(5, 20, model.delay_steps)})
        last = model.rollout(inst, rng.uniform(5, 20, model.N), rng.uniform(-0.2, 0.2, model.N))
        args = {AngularLayer: (0.1,), VelocityLayer: (), JointLayer: (0.1, 3.0)}[layer_cls]
        layer.solve(inst, last, *args)  # sets every parameter for this instance (the QP may be infeasible)
        offsets = []
        for _ in range(3):  # random controls of the layer's own block, the other block fixed
            v_c = last.v_c if layer_cls is AngularLayer else rng.uniform(5, 20, model.N)
            theta_dd = last.theta_dd if layer_cls is VelocityLayer else rng.uniform(-0.3, 0.3, model.N)
            plan = model.rollout(inst, v_c, theta_dd)
            offsets.append(qp_objective_at(layer, plan) - total_cost(model, inst, plan))
        scale = max(1.0, abs(total_cost(model, inst, plan)))
        assert np.ptp(offsets) <= 1e-7 * scale, offsets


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
    layer.solve(inst, last, *{AngularLayer: (0.1,), VelocityLayer: (), JointLayer: (0.1, 3.0)}[layer_cls])
    qp_objective_at(layer, last)  # sets parameters and variables from ``last``
    equalities = [c for c in layer.problem.constraints if type(c).__name__ == "Equality"]
    assert len(equalities) >= 4
    for c in equalities:
        assert float(np.max(np.abs(c.residual))) <= 1e-9, c
