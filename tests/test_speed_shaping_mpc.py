"""The speed-shaping MPC: constraints (8)-(13), slack variants, DPP, fast path, fallback, config."""

from __future__ import annotations

import math
from pathlib import Path

import cvxpy as cp
import numpy as np
import pytest
import yaml

from agents import make_agent
from agents.speed_shaping import reference as R
from agents.speed_shaping.actuation import lag_compensated_command, plan_accel_at, plan_state_at
from agents.speed_shaping.agent import make_multiple_slack, make_no_penalty
from agents.speed_shaping.config import MPCConfig, PDConfig, ReferenceConfig, SpeedShapingConfig
from agents.speed_shaping.mpc import SpeedShapingMPC
from agents.speed_shaping.pd import make_pd
from av_mpc_env.config import ConfigError, from_dict
from tests.helpers import count_extractions
from tests.toy_scenes import make_scene, toy_info, toy_spaces

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "agents"
TOL = 1e-5
_MPC: dict[tuple, SpeedShapingMPC] = {}


def mpc(slack: str = "multiple", **cfg) -> SpeedShapingMPC:
    """Cached MPC per (slack, config) so the module builds each problem once."""
    key = (slack, tuple(sorted(cfg.items())))
    if key not in _MPC:
        _MPC[key] = SpeedShapingMPC(MPCConfig(**cfg), slack)
    return _MPC[key]


def ramp_ref(m: SpeedShapingMPC, v0: float, a_t: float, v_lim: float = 30.0, d_bar: float = 1e4):
    """Reference with constant target acceleration ``a_t`` from ``v0``."""
    t = np.arange(m.N + 1) * m.dt_h
    v_t = v0 + a_t * t
    d_t = v0 * t + 0.5 * a_t * t * t
    x_ref = np.vstack([d_t, v_t, np.full_like(t, a_t)])
    return x_ref, np.full(m.N, d_bar), np.full(m.N, v_lim)


def cut_in_instance(v0: float = 11.11, a0: float = -0.981, gap_m: float = 15.0):
    """The paper's situation: a braking car cuts in ``gap_m`` ahead of the decelerating ego."""
    ego = {"x_m": 100.0, "speed_mps": v0, "accel_mps2": a0}
    lead = {"x_m": 100.0 + 5.0 + gap_m, "y_m": 0.0, "speed_mps": 10.0, "accel_mps2": -1.47}
    return make_scene(ego, [lead], stop_line_x_m=200.0)


def solve_scene(m: SpeedShapingMPC, obs):
    ref = R.build_reference(R.SceneView(obs), R.time_grid(m.cfg.horizon_s, m.N), ReferenceConfig(), -0.981)
    x0 = np.array([0.0, obs["ego"][3], obs["ego"][4]])
    return m.solve(x0, np.vstack([ref.d_t, ref.v_t, ref.a_t]), ref.d_bar[1:], ref.v_bar[1:]), ref


# ----------------------------------------------------------------------- constraints ---
def test_eq8_distance_limit_active_and_respected():
    m = mpc("multiple")
    sol, ref = solve_scene(m, cut_in_instance())
    assert sol.ok
    d = sol.x[0, 1:]
    assert np.all(d <= ref.d_bar[1:] + TOL)
    assert np.min(ref.d_bar[1:] - d) < 1e-3  # active somewhere: the gap closes to 5 m


def test_eq9_velocity_limits_active_and_respected():
    m = mpc("multiple")
    x_ref, d_bar, v_bar = ramp_ref(m, 10.0, 1.0, v_lim=11.0)  # target above the limit
    sol = m.solve(np.array([0.0, 10.0, 0.0]), x_ref, d_bar, v_bar)
    assert sol.ok and np.all(sol.x[1, 1:] <= 11.0 + TOL) and np.max(sol.x[1, 1:]) > 11.0 - 1e-3
    x_ref, d_bar, v_bar = ramp_ref(m, 1.0, -3.0)  # target reverses: v_min = 0 must hold
    sol = m.solve(np.array([0.0, 1.0, 0.0]), x_ref, d_bar, v_bar)
    assert sol.ok and np.all(sol.x[1, 1:] >= -TOL) and np.min(sol.x[1, 1:]) < 1e-3


def test_eq10_eq11_hard_acceleration_and_jerk_limits_active():
    m = mpc("none")
    c = m.cfg
    sol, _ = solve_scene(m, cut_in_instance(a0=0.0))  # needs more than the hard deceleration
    assert sol.ok and np.all(sol.x[2, 1:] >= c.a_min_mps2 - TOL)
    assert np.min(sol.x[2, 1:]) < c.a_min_mps2 + 1e-3
    assert np.all(sol.u >= c.u_min_mps3 - TOL) and np.min(sol.u) < c.u_min_mps3 + 1e-3
    x_ref, d_bar, v_bar = ramp_ref(m, 5.0, 3.0)  # target acceleration above a_max
    sol = m.solve(np.array([0.0, 5.0, 0.0]), x_ref, d_bar, v_bar)
    assert sol.ok and np.all(sol.x[2, 1:] <= c.a_max_mps2 + TOL) and np.max(sol.x[2, 1:]) > c.a_max_mps2 - 1e-3
    assert np.all(sol.u <= c.u_max_mps3 + TOL) and np.max(sol.u) > c.u_max_mps3 - 1e-3


@pytest.mark.parametrize("slack", ["multiple", "constant"])
def test_eq12_eq13_soft_constraints_with_slack(slack):
    m = mpc(slack)
    c = m.cfg
    sol, _ = solve_scene(m, cut_in_instance())
    assert sol.ok
    a, u = sol.x[2, 1:], sol.u
    assert np.all(sol.s_a >= -TOL) and np.all(sol.s_u >= -TOL)
    assert np.all(a >= c.a_s_min_mps2 - sol.s_a - TOL) and np.all(a <= c.a_s_max_mps2 + sol.s_a + TOL)
    assert np.all(u >= c.u_s_min_mps3 - sol.s_u - TOL) and np.all(u <= c.u_s_max_mps3 + sol.s_u + TOL)
    assert np.max(sol.s_a) > 0.1  # the comfort band is left (the distance limit forces it) ...
    assert np.min(a) < c.a_s_min_mps2 - 0.1
    assert np.min(a) >= c.a_min_mps2 - TOL  # ... but not the hard limit
    assert np.max(np.abs(a - np.clip(a, c.a_s_min_mps2 - sol.s_a, c.a_s_max_mps2 + sol.s_a))) < TOL


def test_constant_slack_is_one_variable_over_the_horizon():
    multiple, constant, none = mpc("multiple"), mpc("constant"), mpc("none")
    assert multiple.s_a.shape == (multiple.N,) and multiple.s_u.shape == (multiple.N,)
    assert constant.s_a.shape == (1,) and constant.s_u.shape == (1,)
    assert none.s_a is None and none.s_u is None and none.constraints["soft"] == []
    sol, _ = solve_scene(constant, cut_in_instance())
    # the shared slack makes the minimum acceleration flat over the horizon (paper Fig. 9)
    a = sol.x[2, 1:]
    at_bound = np.isclose(a, constant.cfg.a_s_min_mps2 - sol.s_a[0], atol=1e-4)
    assert at_bound.sum() >= 5


# --------------------------------------------------------------------- DPP / fast path ---
@pytest.mark.parametrize("slack", ["multiple", "constant", "none"])
@pytest.mark.parametrize("solver", ["clarabel", "piqp", "dense", "dense+clarabel"])
def test_fast_path_equals_cvxpy_optimum(slack, solver):
    for backend, module in (("piqp", "piqp"), ("dense", "daqp")):
        if backend in solver.split("+"):
            pytest.importorskip(module)
    m = mpc(slack, solver=solver)
    for obs in (cut_in_instance(), cut_in_instance(v0=8.0, a0=0.0, gap_m=30.0)):
        fast, _ = solve_scene(m, obs)
        ref = m.solve_cvxpy("clarabel")  # same parameter values, CVXPY's full path
        assert fast.ok and ref.ok
        assert fast.objective == pytest.approx(ref.objective, rel=1e-5, abs=1e-6)
        assert np.allclose(fast.u, ref.u, atol=2e-3)
        assert np.allclose(fast.x, ref.x, atol=2e-3)


def test_extracted_data_matches_cvxpy_problem_data():
    m = mpc("multiple")
    solve_scene(m, cut_in_instance())
    m.solve_cvxpy()  # puts the last fast solve's values on the Parameters
    data, _, _ = m.problem.get_problem_data(cp.CLARABEL)
    qp = m.qp.data
    at = qp.at(qp.pack())
    P, A = qp.matrices(at)
    assert np.allclose(at.q, data["c"]) and np.allclose(at.b, data["b"])
    assert abs(A - data["A"]).max() < 1e-12 and abs(P - data["P"]).max() < 1e-12


def test_dpp_problem_built_once_and_never_recanonicalized(monkeypatch):
    from cvxpy.reductions.dcp2cone.dcp2cone import Dcp2Cone

    agent = make_multiple_slack({"mpc": {"backend": "fast"}})
    cvx_agent = make_multiple_slack({"mpc": {"backend": "cvxpy"}})
    assert agent.mpc.problem.is_dpp()
    calls = {"canon": 0, "data": 0}
    orig_apply, orig_data = Dcp2Cone.apply, cp.Problem.get_problem_data

    def counting_apply(self, problem):
        calls["canon"] += 1
        return orig_apply(self, problem)

    def counting_data(self, *args, **kwargs):
        calls["data"] += 1
        return orig_data(self, *args, **kwargs)

    monkeypatch.setattr(Dcp2Cone, "apply", counting_apply)
    monkeypatch.setattr(cp.Problem, "get_problem_data", counting_data)
    problem = agent.mpc.problem
    for a in (agent, cvx_agent):
        a.reset(*toy_spaces(), toy_info())
    cvx_agent.act(cut_in_instance())  # first CVXPY solve canonicalizes once (DPP cache)
    calls["canon"] = calls["data"] = 0
    for k in range(5):
        obs = cut_in_instance(v0=11.0 - 0.5 * k)
        agent.act(obs)
        cvx_agent.act(obs)
    assert calls["canon"] == 0  # neither path re-canonicalizes
    assert calls["data"] == 5  # ... and the fast path never even asks CVXPY for data
    assert agent.mpc.problem is problem and agent.stats().solves == 5


def test_instances_of_one_config_share_the_formulation_not_the_solution(monkeypatch):
    """The runner builds an agent per episode: the second MPC of a config reuses the problem
    and its extracted QP map (no canonicalization, no extraction) but has its own solver and
    values, so solving one never changes what the other solves."""
    first = SpeedShapingMPC(MPCConfig(n_steps=12))
    extractions = count_extractions(monkeypatch)
    second = SpeedShapingMPC(MPCConfig(n_steps=12))
    assert extractions["n"] == 0
    assert second.problem is first.problem and second.qp.data is first.qp.data
    assert second.qp.backends[0] is not first.qp.backends[0]
    a, b = cut_in_instance(), cut_in_instance(v0=8.0, a0=0.0, gap_m=30.0)
    sol_a, _ = solve_scene(first, a)
    sol_b, _ = solve_scene(second, b)
    assert not np.allclose(sol_a.u, sol_b.u, atol=1e-3)
    ref_a = first.solve_cvxpy("clarabel")  # first's values, although second solved last
    assert np.allclose(ref_a.u, sol_a.u, atol=2e-3)
    third = SpeedShapingMPC(MPCConfig(n_steps=13))  # another config: its own problem
    assert extractions["n"] == 1 and third.problem is not first.problem


# ------------------------------------------------------------------------- fallback ---
def test_infeasible_instance_brakes_at_full_authority():
    agent = make_no_penalty({"mpc": {"a_min_mps2": -0.981}})  # the paper's tightened limit
    agent.reset(*toy_spaces(), toy_info())
    action = agent.act(cut_in_instance(gap_m=12.0))
    s = agent.stats()
    assert s.solves == 1 and s.solver_failures == 1 and s.emergency_brakes == 1
    assert s.fallbacks == 0  # the emergency brake is not counted as a fallback
    assert action.dtype == np.float32 and action.shape == (1,)
    assert action[0] == -1.0  # the action space's minimum (-6 m/s^2), no plan to reuse


def test_infeasible_instance_without_emergency_brake_keeps_the_paper_behaviour():
    agent = make_no_penalty({"mpc": {"a_min_mps2": -0.981}, "safety": {"emergency_brake": False}})
    agent.reset(*toy_spaces(), toy_info())
    action = agent.act(cut_in_instance(gap_m=12.0))
    s = agent.stats()
    assert s.solver_failures == 1 and s.fallbacks_braking == 1 and s.emergency_brakes == 0
    assert action[0] == pytest.approx(-0.981 / 6.0, rel=1e-5)  # a_min


def test_fallback_reuses_recent_safe_plan():
    agent = make_multiple_slack()
    agent.reset(*toy_spaces(), toy_info())
    agent.act(make_scene({"x_m": 0.0, "speed_mps": 11.11}, stop_line_x_m=150.0))  # a plan exists
    solve = agent.mpc.solve

    def broken_solve(x0, x_ref, d_bar, v_bar):  # a numerically broken instance (NaN limit)
        return solve(x0, x_ref, np.full_like(d_bar, np.nan), v_bar)

    agent.mpc.solve = broken_solve
    agent.act(make_scene({"x_m": 1.11, "speed_mps": 11.11}, stop_line_x_m=150.0))
    s = agent.stats()
    assert s.solver_failures == 1 and s.fallbacks_shifted_plan == 1  # old plan still safe
    # a car cuts in 8 m ahead: the old plan would run into it, so it is not reused
    lead = {"x_m": 2.22 + 5.0 + 8.0, "y_m": 0.0, "speed_mps": 8.0, "accel_mps2": -1.47}
    agent.act(make_scene({"x_m": 2.22, "speed_mps": 11.11}, [lead], stop_line_x_m=150.0))
    s = agent.stats()
    assert s.emergency_brakes == 1 and s.solver_failures == 2 and s.fallbacks == 1


# ------------------------------------------------------------------ actuator coupling ---
def test_lag_compensation_realises_the_planned_acceleration():
    a0, u0, dt, tau = -0.5, -1.2, 0.1, 0.5
    a_plan, jerk = plan_accel_at(a0, np.array([u0, 0.3]), 7.0 / 30.0, dt)
    assert a_plan == pytest.approx(a0 + u0 * dt) and jerk == u0
    cmd = lag_compensated_command(a0, a_plan, dt, tau)
    a = a0
    for _ in range(50):  # the env's exact first-order step, 50 substeps
        a += (1.0 - math.exp(-dt / 50 / tau)) * (cmd - a)
    assert a == pytest.approx(a_plan, abs=1e-12)
    assert cmd == pytest.approx(a_plan + tau * u0 - u0 * dt / 2.0, abs=2e-3)  # first-order form
    assert lag_compensated_command(a0, a_plan, dt, 0.0) == a_plan


def test_plan_state_matches_mpc_prediction():
    m = mpc("multiple")
    sol, _ = solve_scene(m, cut_in_instance())
    t = np.arange(m.N + 1) * m.dt_h
    assert np.allclose(plan_state_at(sol.x[:, 0], sol.u, m.dt_h, t), sol.x, atol=1e-6)


def test_steering_channel_keeps_lane():
    agent = make_multiple_slack()
    agent.reset(*toy_spaces(lateral=True), toy_info(lateral=True))
    obs = make_scene({"x_m": 0.0, "y_m": 0.5, "speed_mps": 10.0}, stop_line_x_m=150.0)
    action = agent.act(obs)
    assert action.shape == (2,) and action[1] < 0.0  # steer back towards y = 0
    assert agent.act({"scene": obs}).shape == (2,)  # a Dict holding "scene" works too


# ----------------------------------------------------------------------------- config ---
TABLE_1 = {
    "a_max_mps2": 1.471, "a_min_mps2": -1.96, "a_s_max_mps2": 0.981, "a_s_min_mps2": -0.981,
    "u_s_max_mps3": 0.909, "u_s_min_mps3": -1.25, "q_diag": (0.002, 0.05, 1.0), "r": 0.005,
    "q_a": 600.0, "q_u": 900.0, "horizon_s": 7.0, "n_steps": 30,
}  # fmt: skip


def test_table_1_values_are_the_defaults():
    c = MPCConfig()
    for key, value in TABLE_1.items():
        assert getattr(c, key) == value, key
    r = ReferenceConfig()
    assert (r.k_s, r.k_v, r.t_thw_s, r.t_ttc_s, r.ds_bar_m, r.a_r_mps2) == (0.4, 0.35, 3.3, 0.3, 5.0, -0.981)
    assert (PDConfig().k_p, PDConfig().k_d) == (4.0, 0.1)


@pytest.mark.parametrize(
    "file, cls",
    [
        ("speed-shaping-mpc.yaml", SpeedShapingConfig),
        ("speed-shaping-mpc-constant-slack.yaml", SpeedShapingConfig),
        ("mpc-no-penalty.yaml", SpeedShapingConfig),
        ("pd.yaml", PDConfig),
    ],
)
def test_yaml_files_equal_the_validated_defaults(file, cls):
    data = yaml.safe_load((CONFIGS / file).read_text())
    cfg, default = from_dict(cls, data, file), cls()
    assert cfg.reference.v_bar_stop_mps == pytest.approx(default.reference.v_bar_stop_mps, rel=1e-3)
    data["reference"]["v_bar_stop_mps"] = default.reference.v_bar_stop_mps
    assert from_dict(cls, data, file) == type(default)(**{**default.__dict__, "name": data["name"]})


def test_registry_names_build_the_variants():
    assert make_agent("speed-shaping-mpc").slack == "multiple"
    assert make_agent("speed-shaping-mpc-constant-slack").slack == "constant"
    assert make_agent("mpc-no-penalty").slack == "none"
    assert make_agent("pd").cfg.k_p == 4.0


@pytest.mark.parametrize(
    "config, key",
    [
        ({"mpc": {"q_a": -1.0}}, "mpc.q_a"),
        ({"mpc": {"solver": "osqp"}}, "mpc.solver"),
        ({"mpc": {"horizn_s": 7.0}}, "horizn_s"),
        ({"reference": {"k_s": "big"}}, "reference.k_s"),
        ({"actuator_tau_s": -0.5}, "actuator_tau_s"),
        ({"mpc": {"a_s_min_mps2": 0.0, "a_s_max_mps2": 0.0}}, "mpc.a_s_min_mps2"),
    ],
)
def test_bad_config_names_the_key(config, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        make_multiple_slack(config)


def test_bad_pd_config_names_the_key():
    with pytest.raises(ConfigError, match="k_d"):
        make_pd({"k_d": -1.0})


def test_pd_is_eq_17():
    pd = make_pd()
    pd.reset(*toy_spaces(), toy_info())
    u0 = pd.jerk(-1.0, -0.5)  # e = -0.5, no derivative kick
    assert u0 == pytest.approx(4.0 * -0.5)
    u1 = pd.jerk(-1.0, -0.7)  # e = -0.3
    assert u1 == pytest.approx(4.0 * -0.3 + 0.1 * (-0.3 + 0.5) / 0.1)
