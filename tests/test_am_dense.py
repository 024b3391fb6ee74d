"""The AM layers and the joint SCP on the condensed dense backend: the layers' state maps
(chains' prediction matrices + position cumulative sums) replace the per-solve LU, and the
dense optimum equals Clarabel's."""

from __future__ import annotations

import numpy as np
import pytest

from agents.am_mpc.config import load_am_config
from agents.am_mpc.joint import JointLayer
from agents.am_mpc.layers import AngularLayer, VelocityLayer, localize
from agents.am_mpc.model import MotionModel
from tests.am_instances import following_instance

pytest.importorskip("daqp")

LAYER_ARGS = {AngularLayer: (0.1,), VelocityLayer: (), JointLayer: (0.1, 3.0)}


def model_for(backend: str, actuator: dict, slack: str) -> MotionModel:
    return MotionModel(load_am_config({"horizon": 20, "actuator": actuator, "slack_structure": slack,
                                       "iteration": {"backend": backend}}))


@pytest.mark.parametrize("layer_cls", [AngularLayer, VelocityLayer, JointLayer])
@pytest.mark.parametrize(("actuator", "slack"), [({"model": "first_order", "tau_s": 0.5, "dead_time_s": 0.2}, "per_family"),
                                                 ({"model": "none"}, "per_step")])
def test_dense_layer_uses_its_state_map_and_reaches_clarabels_optimum(layer_cls, actuator, slack):
    dense_model, ref_model = model_for("dense", actuator, slack), model_for("clarabel", actuator, slack)
    dense, ref = layer_cls(dense_model, 1), layer_cls(ref_model, 1)
    assert dense.solver.backends[0].condensed.state_map is not None  # accepted by the LU check
    rng = np.random.default_rng(4)
    inst = localize(following_instance(dense_model, gap_m=25.0, v0=15.0, leader_speed=10.0))
    inst = type(inst)(**{**inst.__dict__, "past_commands": rng.uniform(10, 15, dense_model.delay_steps)})
    guess = dense_model.lane_following_plan(inst)
    a, b = dense.solve(inst, guess, *LAYER_ARGS[layer_cls]), ref.solve(inst, guess, *LAYER_ARGS[layer_cls])
    assert a.ok and b.ok and dense.solver.stats.backends["dense"].failures == 0
    assert a.objective == pytest.approx(b.objective, rel=1e-6, abs=1e-6)
    np.testing.assert_allclose(a.v_c, b.v_c, atol=1e-4)
    np.testing.assert_allclose(a.theta_dd, b.theta_dd, atol=1e-4)


def test_a_state_map_that_disagrees_with_the_rows_is_dropped(monkeypatch):
    """A wrong map is caught by the check against the LU at set-up: a warning, the LU is used,
    the optimum is unchanged."""
    real = VelocityLayer._state_map

    def wrong(self, qp, eliminate, r):
        state_map = real(self, qp, eliminate, r)
        return lambda p: (lambda m, M: (m, 1.01 * M))(*state_map(p))

    monkeypatch.setattr(VelocityLayer, "_state_map", wrong)
    model = model_for("dense", {"model": "first_order", "tau_s": 0.5}, "per_family")
    with pytest.warns(UserWarning, match="state map disagrees"):
        layer = VelocityLayer(model, 1)
    assert layer.solver.backends[0].condensed.state_map is None
    monkeypatch.undo()
    ref = VelocityLayer(model_for("clarabel", {"model": "first_order", "tau_s": 0.5}, "per_family"), 1)
    inst = localize(following_instance(model, gap_m=25.0, v0=15.0, leader_speed=10.0))
    guess = model.lane_following_plan(inst)
    a, b = layer.solve(inst, guess), ref.solve(inst, guess)
    assert a.ok and b.ok
    np.testing.assert_allclose(a.v_c, b.v_c, atol=1e-4)


@pytest.mark.parametrize("layer_cls", [AngularLayer, VelocityLayer])
def test_dense_layer_qps_start_from_an_empty_active_set(layer_cls):
    """H and the rows change every solve here; a DAQP workspace warm-started after such an
    update took twice the iterations and could stop above Clarabel's optimum (see
    :class:`agents.qp.backends.DenseBackend`): so every solve starts cold, and the same instance
    again takes the same DAQP iterations each time after the first (warm, the repeats would
    take about none: the first solve's active set is already optimal)."""
    model = model_for("dense", {"model": "first_order", "tau_s": 0.5}, "per_family")
    layer = layer_cls(model, 1)
    inst = localize(following_instance(model, gap_m=12.0, v0=15.0, leader_speed=8.0))
    guess = model.lane_following_plan(inst)
    first, second, third = (layer.solve(inst, guess, *LAYER_ARGS[layer_cls]) for _ in range(3))
    assert first.ok and second.ok and third.ok and layer.solver.stats.backends["dense"].failures == 0
    assert second.qp_iterations > 1
    assert third.qp_iterations == second.qp_iterations
    np.testing.assert_allclose(third.v_c, first.v_c, atol=1e-9)
