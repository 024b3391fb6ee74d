"""The parametric-QP layer (agents.qp): data map, backends, chain, against CVXPY + Clarabel."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from agents.qp import ParametricQP, parse_chain
from agents.qp.data import AffineQPData


def needs(chain: str) -> None:
    """Skip when a backend's optional solver (extra ``solvers``) is not installed."""
    for backend, module in (("piqp", "piqp"), ("dense", "daqp")):
        if backend in parse_chain(chain):
            pytest.importorskip(module)


def lag_mpc(N: int = 12, parametric_A: bool = False):
    """A small MPC: first-order lag speed model, input bounds, speed limit with a per-step
    slack; parameters in the cost, the right-hand sides and (optionally) the dynamics."""
    v0 = cp.Parameter(name="v0")
    v_ref = cp.Parameter(N, name="v_ref")
    v_max = cp.Parameter(N, name="v_max")
    gain = cp.Parameter(N, name="gain") if parametric_A else None
    u = cp.Variable(N, name="u")
    v = cp.Variable(N + 1, name="v")
    s = cp.Variable(N, name="s")
    drive = cp.multiply(gain, u) if gain is not None else 0.3 * u
    cons = [
        v[0] == v0,
        v[1:] == 0.7 * v[:-1] + drive,
        u >= -3.0,
        u <= 2.0,
        v[1:] <= v_max + s,
        v[1:] >= 0.0,
        s >= 0,
    ]
    cost = cp.sum_squares(v[1:] - v_ref) + 0.1 * cp.sum_squares(u) + 0.5 * cp.sum_squares(cp.diff(u)) + 50 * cp.sum(s)
    prob = cp.Problem(cp.Minimize(cost), cons)
    params = [v0, v_ref, v_max] + ([gain] if gain is not None else [])
    return prob, params, {"u": u, "v": v, "s": s}


def set_random(params, rng, N: int) -> None:
    params[0].value = rng.uniform(0.0, 20.0)
    params[1].value = rng.uniform(0.0, 25.0, N)
    params[2].value = rng.uniform(5.0, 15.0, N)
    if len(params) > 3:
        params[3].value = rng.uniform(0.2, 0.4, N)


@pytest.mark.parametrize("parametric_A", [False, True])
def test_data_map_matches_cvxpy_problem_data(parametric_A):
    prob, params, _ = lag_mpc(parametric_A=parametric_A)
    qp = AffineQPData(prob, params)
    assert qp.A_constant is not parametric_A and qp.P_constant
    rng = np.random.default_rng(1)
    for _ in range(3):
        set_random(params, rng, 12)
        data = qp.at(qp.pack())
        ref, _, _ = prob.get_problem_data(cp.CLARABEL)
        P, A = qp.matrices(data)
        assert np.allclose(data.q, ref["c"]) and np.allclose(data.b, ref["b"])
        assert abs(A - ref["A"]).max() < 1e-12 and abs(P - ref["P"]).max() < 1e-12


@pytest.mark.parametrize("chain", ["clarabel", "piqp", "dense", "dense+clarabel"])
@pytest.mark.parametrize("parametric_A", [False, True])
@pytest.mark.parametrize("with_states", [True, False])
def test_backends_reach_the_cvxpy_optimum(chain, parametric_A, with_states):
    needs(chain)
    prob, params, out = lag_mpc(parametric_A=parametric_A)
    qp = ParametricQP(prob, params, out, parse_chain(chain), states=[out["v"]] if with_states else ())
    rng = np.random.default_rng(2)
    for _ in range(4):
        set_random(params, rng, 12)
        sol = qp.solve()
        prob.solve(solver=cp.CLARABEL)
        assert sol.ok and sol.backend == parse_chain(chain)[0]
        assert sol.objective == pytest.approx(prob.value, rel=1e-6, abs=1e-6)
        assert np.allclose(sol.values["u"], out["u"].value, atol=1e-4)
        assert np.allclose(sol.values["v"], out["v"].value, atol=1e-4)
        # the solver library's own calls are a part of the backend's time
        assert 0.0 < sol.native_time_s <= sol.solver_time_s <= sol.time_s
    assert qp.stats.solves == 4 and qp.stats.failures == 0 and qp.stats.fallbacks == 0


def test_clarabel_backend_updates_match_a_raw_solver_bit_for_bit():
    """The backend hands Clarabel its updates as Python lists (faster to convert than arrays):
    the same float64 values, so every solve equals a raw persistent solver updated with the
    arrays, bit for bit (parameter-dependent A, so A is updated too)."""
    import clarabel

    prob, params, out = lag_mpc(parametric_A=True)
    qp = ParametricQP(prob, params, out, ("clarabel",), settings={"clarabel": {"max_iter": 50}})
    backend = qp.backends[0]
    rng = np.random.default_rng(5)
    raw = None
    for _ in range(4):
        set_random(params, rng, 12)
        data = qp.data.at(qp.pack())
        res = backend.solve(data)
        if raw is None:
            P, A = qp.data.P_pattern.copy(), qp.data.A_pattern.copy()
            P.data, A.data = np.array(data.P_data, float), np.array(data.A_data, float)
            raw = clarabel.DefaultSolver(P, data.q, A, data.b, backend.cones, backend.settings)
        else:
            raw.update(q=data.q, A=data.A_data, b=data.b)
        ref = raw.solve()
        assert res.ok and res.iterations == ref.iterations
        assert np.array_equal(res.z, np.asarray(ref.x, float))


def test_dense_backend_eliminates_the_states():
    needs("dense")
    prob, params, out = lag_mpc(N=10)
    qp = ParametricQP(prob, params, out, ("dense",), states=[out["v"]])
    dense = qp.backends[0].condensed
    assert dense.state_elimination
    assert dense.n_variables == 20  # u and s remain: N + N
    nullspace = ParametricQP(prob, params, out, ("dense",)).backends[0].condensed
    assert not nullspace.state_elimination


def test_chain_falls_back_to_clarabel_and_counts_it():
    needs("dense")
    prob, params, out = lag_mpc()
    # one DAQP iteration cannot reach this optimum: the dense attempt fails, Clarabel solves
    qp = ParametricQP(
        prob,
        params,
        out,
        ("dense", "clarabel"),
        states=[out["v"]],
        settings={"dense": {"iter_limit": 1}},
    )
    set_random(params, np.random.default_rng(3), 12)
    sol = qp.solve()
    prob.solve(solver=cp.CLARABEL)
    assert sol.ok and sol.backend == "clarabel" and sol.fallbacks == 1
    assert sol.objective == pytest.approx(prob.value, rel=1e-6)
    assert qp.stats.fallbacks == 1 and qp.stats.backends["dense"].failures == 1
    assert qp.stats.backends["clarabel"].attempts == 1 and qp.stats.failures == 0


@pytest.mark.parametrize("chain", ["clarabel", "dense+clarabel"])
def test_non_finite_parameters_are_a_failed_solve_not_an_exception(chain):
    needs(chain)
    prob, params, out = lag_mpc()
    qp = ParametricQP(prob, params, out, parse_chain(chain), states=[out["v"]])
    set_random(params, np.random.default_rng(4), 12)
    bad = qp.solve({params[0]: np.nan})
    assert not bad.ok and bad.status == "non-finite parameters"
    assert qp.stats.failures == 1
    assert qp.solve().ok  # the next finite instance solves


@pytest.mark.parametrize("chain", ["clarabel", "piqp", "dense", "dense+clarabel"])
def test_infeasible_hard_constraints_fail_on_every_backend(chain: str):
    needs(chain)  # per chain: without the solvers extra (piqp) the others still run
    N = 6
    x0 = cp.Parameter(name="x0")
    x = cp.Variable(N + 1)
    u = cp.Variable(N)
    prob = cp.Problem(
        cp.Minimize(cp.sum_squares(u) + cp.sum_squares(x)),
        [x[0] == x0, x[1:] == x[:-1] + 0.1 * u, cp.abs(u) <= 1.0, x[1:] <= 0.0],
    )
    qp = ParametricQP(prob, [x0], {"u": u}, parse_chain(chain), states=[x])
    sol = qp.solve({x0: 5.0})  # x can fall by at most 0.1 per step: x[1:] <= 0 infeasible
    assert not sol.ok and sol.values == {} and qp.stats.failures == 1


def test_bad_inputs_are_clear_errors():
    prob, params, out = lag_mpc()
    with pytest.raises(ValueError, match="not in `params`"):
        AffineQPData(prob, params[:2])
    with pytest.raises(ValueError, match="unknown QP backend"):
        ParametricQP(prob, params, out, ("gurobi",))
    with pytest.raises(ValueError, match="unknown QP backend"):
        parse_chain("dense+")
    p = cp.Parameter(pos=True)
    y = cp.Variable()
    with pytest.raises(ValueError, match="DPP"):
        AffineQPData(cp.Problem(cp.Minimize(p * p * y * y), [y >= 1]), [p])


def test_a_missing_solver_package_is_an_import_error_that_says_how_to_install_it() -> None:
    from agents.qp.backends import _import_solver

    with pytest.raises(ImportError, match=r"needs the Python package 'no_such_qp_solver'.*pip install it.*clarabel"):
        _import_solver("no_such_qp_solver", "pip install it")
    assert _import_solver("daqp", "pip install daqp").__name__ == "daqp"  # a core dependency


@pytest.mark.parametrize("speed_limit", [True, False])
def test_parametric_condensing_orders_bounded_variables_first(speed_limit):
    """DAQP wants the simply bounded variables first: with an unbounded input before a bounded
    one (parameter-dependent dynamics, so the structure is parametric), the condensed order is
    not the identity, and the dense optimum is still CVXPY's; with and without general rows
    (without the speed limit only simple bounds are left)."""
    needs("dense")
    N = 8
    v0, gain = cp.Parameter(name="v0"), cp.Parameter(N, name="gain")
    free = cp.Variable(N, name="free")  # unbounded: no simple bound after condensing
    u = cp.Variable(N, name="u")
    v = cp.Variable(N + 1, name="v")
    # free first in the expressions: CVXPY orders the columns by first appearance
    cons = [v[0] == v0, v[1:] == 0.1 * free + 0.7 * v[:-1] + cp.multiply(gain, u), u >= -3.0, u <= 2.0]
    if speed_limit:
        cons.append(v[1:] <= 8.0)  # below the target speed: active rows
    prob = cp.Problem(cp.Minimize(cp.sum_squares(free) + cp.sum_squares(v[1:] - 10.0) + 0.1 * cp.sum_squares(u)), cons)
    qp = ParametricQP(prob, [v0, gain], {"u": u, "free": free}, ("dense",), states=[v])
    condensed = qp.backends[0].condensed
    assert not np.array_equal(condensed.order, np.arange(len(condensed.order)))
    rng = np.random.default_rng(7)
    for _ in range(3):
        v0.value, gain.value = rng.uniform(0.0, 20.0), rng.uniform(0.2, 0.4, N)
        sol = qp.solve()
        prob.solve(solver=cp.CLARABEL)
        assert sol.ok and sol.backend == "dense"
        assert sol.objective == pytest.approx(prob.value, rel=1e-6, abs=1e-6)
        assert np.allclose(sol.values["u"], u.value, atol=1e-4) and np.allclose(sol.values["free"], free.value, atol=1e-4)


def test_parametric_condensing_computes_only_the_rows_it_needs():
    """A solve computes the condensed coefficients of each general row's primary row only: a
    partner that is its exact negative (``-e <= b`` of CVXPY's ``e <= b``) reuses its row and
    2-norm, a partner scaled by another factor is computed. With each kind active at the
    optimum, the dense solution is CVXPY's."""
    needs("dense")
    N = 8
    v0, gain = cp.Parameter(name="v0"), cp.Parameter(N, name="gain")
    v_lo, v_ref = cp.Parameter(name="v_lo"), cp.Parameter(name="v_ref")
    u = cp.Variable(N, name="u")
    v = cp.Variable(N + 1, name="v")
    cons = [
        v[0] == v0,
        v[1:] == 0.95 * v[:-1] + cp.multiply(gain, u),
        u >= -3.0,
        u <= 2.0,
        v[2:] - v[1:-1] <= 0.4,  # an exact pair: |v[k+1] - v[k]| <= 0.4
        -(v[2:] - v[1:-1]) <= 0.4,
        v[1:] <= 9.5,  # and a pair scaled by 2: v_lo <= v <= 9.5
        -2.0 * v[1:] <= -2.0 * v_lo,
    ]
    prob = cp.Problem(cp.Minimize(cp.sum_squares(v[1:] - v_ref) + 0.1 * cp.sum_squares(cp.diff(u))), cons)
    qp = ParametricQP(prob, [v0, gain, v_lo, v_ref], {"u": u, "v": v}, ("dense",), states=[v])
    condensed = qp.backends[0].condensed
    computed, general = condensed.G_s_rows.M.shape[0], condensed.n_out - condensed.n_bounds
    assert computed == general + N  # one row per general row, and the scaled pair's partners
    rng = np.random.default_rng(3)
    for ref in (14.0, 5.0):  # the upper bound and the rate rows bind, then the scaled lower bound
        v0.value, gain.value, v_lo.value, v_ref.value = 9.0, rng.uniform(0.3, 0.4, N), 8.0, ref
        sol = qp.solve()
        prob.solve(solver=cp.CLARABEL)
        assert sol.ok and sol.backend == "dense"
        assert sol.objective == pytest.approx(prob.value, rel=1e-6, abs=1e-6)
        assert np.allclose(sol.values["v"], v.value, atol=1e-4)
        bound = v.value[1:].max() - 9.5 if ref > 9.5 else v.value[1:].min() - 8.0
        assert abs(bound) < 1e-4  # the bound of that kind of pair is active
