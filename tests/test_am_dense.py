"""The AM layers and the joint SCP on the condensed dense backend: the layers' state maps
(chains' prediction matrices + position cumulative sums) replace the per-solve LU, and the
dense optimum equals Clarabel's."""

from __future__ import annotations

import numpy as np
import pytest

from agents.am_mpc.config import ConfigError, load_am_config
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


def test_per_block_slacks_keep_a_far_violation_out_of_the_near_rows():
    """A leader stopped close ahead in the ego's lane and a fast ego: with the velocity fixed by
    the angular layer and no room to swerve (corridor = the lane), a violation late in the
    horizon is forced. One slack per family (per_family) then relaxes every step's row by the
    same amount, the first steps' included; per_block keeps the first block's slack at zero
    and gives each block its own slack; per_block on dense has N + 3 * blocks variables and
    reaches Clarabel's optimum."""
    actuator = {"model": "first_order", "tau_s": 0.5}
    cfg = {"horizon": 20, "actuator": actuator, "slack_blocks": 4, "iteration": {"backend": "clarabel"}}
    inst = following_instance(MotionModel(load_am_config(cfg)), gap_m=30.0, v0=15.0, leader_speed=0.0)
    inst = localize(type(inst)(**{**inst.__dict__, "y_min": inst.y0 - 0.2, "y_max": inst.y0 + 0.2}))
    slacks = {}
    for slack in ("per_family", "per_block"):
        model = MotionModel(load_am_config({**cfg, "slack_structure": slack}))
        layer = AngularLayer(model, 1)
        guess = model.rollout(inst, np.full(model.N, 15.0), np.zeros(model.N))  # no braking
        assert layer.solve(inst, guess, model.config.iteration.heading_trust_rad).ok
        sol = layer._solve()  # the same QP again, for its primal vector
        slacks[slack] = sol.z[layer.solver.data.columns(layer.s)]
    assert slacks["per_family"].shape == (1,) and slacks["per_family"][0] > 0.1  # every row relaxed by it
    assert slacks["per_block"].shape == (4,)
    assert np.all(slacks["per_block"][:2] <= 1e-6) and slacks["per_block"][-1] > 0.1
    dense_model = MotionModel(load_am_config({**cfg, "slack_structure": "per_block", "iteration": {"backend": "dense"}}))
    dense = AngularLayer(dense_model, 1)
    assert dense.solver.backends[0].condensed.n_variables == dense_model.N + 3 * 4
    guess = dense_model.rollout(inst, np.full(dense_model.N, 15.0), np.zeros(dense_model.N))
    a = dense.solve(inst, guess, dense_model.config.iteration.heading_trust_rad)
    b = AngularLayer(MotionModel(load_am_config({**cfg, "slack_structure": "per_block"})), 1).solve(
        inst, guess, dense_model.config.iteration.heading_trust_rad)
    assert a.ok and b.ok and a.objective == pytest.approx(b.objective, rel=1e-6, abs=1e-6)


def test_slack_blocks_beyond_the_horizon_is_a_config_error():
    with pytest.raises(ConfigError, match=r"slack_blocks: 30 blocks for a horizon of 20 steps; allowed 1..20"):
        load_am_config({"horizon": 20, "slack_structure": "per_block", "slack_blocks": 30})
    assert load_am_config({"horizon": 20, "slack_structure": "per_block", "slack_blocks": 3}).slack_block_lengths() == (7, 7, 6)


@pytest.mark.parametrize("layer_cls", [AngularLayer, VelocityLayer, JointLayer])
def test_the_costed_state_rows_give_the_same_condensed_qp_as_the_full_product(layer_cls):
    """H and f from the state rows with a cost (P constant, no state-input coupling) equal
    M'PM and M'(Pm + q) computed from the whole of P."""
    model = model_for("dense", {"model": "first_order", "tau_s": 0.5, "dead_time_s": 0.2}, "per_family")
    layer = layer_cls(model, 1)
    inst = localize(following_instance(model, gap_m=25.0, v0=15.0, leader_speed=10.0))
    assert layer.solve(inst, model.lane_following_plan(inst), *LAYER_ARGS[layer_cls]).ok
    qp = layer.solver
    condensed = qp.backends[0].condensed
    data = qp.data.at(qp.pack(layer._values))
    split = condensed.at(data)
    c, _, _ = condensed._split
    assert 0 < len(c) < len(condensed.s)  # some states carry no cost: fewer rows than states
    condensed._split = None  # the general path
    full = condensed.at(data)
    np.testing.assert_allclose(split.H, full.H, rtol=1e-12, atol=1e-12 * np.abs(full.H).max())
    np.testing.assert_allclose(split.f, full.f, rtol=1e-12, atol=1e-12 * np.abs(full.f).max())
