"""MotionModel.repaired: controls within the bounds come back unchanged (the vectorized check),
controls outside them are projected step by step onto the bounds."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from agents.am_mpc.config import load_am_config
from agents.am_mpc.model import MotionModel
from tests.am_instances import free_road_instance


@pytest.fixture(params=[{"model": "first_order", "tau_s": 0.5, "dead_time_s": 0.2}, {"model": "none"}])
def model(request) -> MotionModel:
    return MotionModel(load_am_config({"horizon": 30, "actuator": request.param}))


def instance(model: MotionModel, v0: float, v_desired: float):
    """A free road with the dead-time buffer filled (as the agent fills it)."""
    inst = free_road_instance(model, v0=v0, v_desired=v_desired)
    return replace(inst, past_commands=np.full(model.delay_steps, v0))


def within_bounds(model: MotionModel, inst, plan, tol: float = 1e-9) -> bool:
    """The bounds of the docstring, checked independently of the model's own check."""
    lim, dt, d = model.limits, model.dt, model.delay_steps
    u = model.applied_commands(plan.v_c, inst.past_commands)[d:]
    v = plan.v[d : model.N]
    gain = 1.0 - model.alpha
    ok_u = np.all(u >= np.maximum(v + lim.a_min_mps2 * dt / gain, 0.0) - tol)
    ok_u &= np.all(u <= np.minimum(v + lim.a_max_mps2 * dt / gain, lim.v_max_mps) + tol)
    cap = np.minimum(lim.yaw_rate_max_radps, lim.curvature_max_1pm * np.maximum(plan.v[1:], 0.0))
    return bool(ok_u and np.all(np.abs(plan.theta_d[1:]) <= cap + tol)
                and np.all(np.abs(plan.theta_dd) <= lim.yaw_accel_max_radps2 + tol))


def test_controls_within_the_bounds_come_back_unchanged(model):
    inst = instance(model, 15.0, 15.0)
    rng = np.random.default_rng(0)
    v_c = 15.0 + rng.uniform(-0.05, 0.05, model.N)
    theta_dd = rng.uniform(-0.01, 0.01, model.N)
    plan = model.repaired(inst, v_c, theta_dd)
    assert np.array_equal(plan.v_c, v_c) and np.array_equal(plan.theta_dd, theta_dd)
    ref = model.rollout(inst, v_c, theta_dd)
    assert np.array_equal(plan.x, ref.x) and np.array_equal(plan.theta_d, ref.theta_d)


@pytest.mark.parametrize("case", ["speed jump", "yaw rate above the curvature bound at low speed", "negative command"])
def test_controls_outside_the_bounds_are_projected_onto_them(model, case):
    inst = instance(model, 3.0 if "yaw" in case else 15.0, 15.0)
    v_c = np.full(model.N, inst.v0)
    theta_dd = np.zeros(model.N)
    if case == "speed jump":
        v_c[:] = inst.v0 + 20.0
    elif case == "negative command":
        v_c[5:] = -1.0
    else:
        theta_dd[:10] = model.limits.yaw_accel_max_radps2
    before = model.rollout(inst, v_c, theta_dd)
    assert not within_bounds(model, inst, before)
    plan = model.repaired(inst, v_c, theta_dd)
    assert within_bounds(model, inst, plan)


def test_the_check_and_the_projection_agree_on_random_controls(model, monkeypatch):
    """Where the vectorized check passes, the step-by-step projection changes nothing beyond
    round-off; where it fails, the projection changes the controls."""
    inst = instance(model, 12.0, 15.0)
    rng = np.random.default_rng(1)
    passed = failed = 0
    for k in range(40):
        scale = 0.01 if k % 2 else 1.0  # half of them small changes (within), half large
        v_c = 12.0 + rng.normal(0.0, 3.0 * scale, model.N)
        theta_dd = rng.normal(0.0, 1.0 * scale, model.N)
        fast = model._within_bounds(inst, model.rollout(inst, v_c, theta_dd))
        with monkeypatch.context() as patch:  # the projection alone
            patch.setattr(model, "_within_bounds", lambda *_: False)
            slow = model.repaired(inst, v_c, theta_dd)
        changed = not (np.allclose(slow.v_c, v_c, rtol=0, atol=1e-12) and np.allclose(slow.theta_dd, theta_dd, rtol=0, atol=1e-9))
        assert changed != fast
        passed, failed = passed + fast, failed + (not fast)
    assert passed and failed  # both branches were exercised
