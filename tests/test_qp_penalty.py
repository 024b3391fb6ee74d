"""Penalty slacks fixed at zero first (agents.qp.penalty): exact, or the full QP is solved."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from agents.qp import ParametricQP
from agents.qp.condense import INF, DenseQP
from agents.qp.penalty import FixedSlacks

daqp = pytest.importorskip("daqp")


def one_row_qp(b: float, weight: float, y_lo: float = -10.0) -> DenseQP:
    """min (y1 - 3)^2 + (y2 - 3)^2 + weight s  s.t.  y1 + y2 - s <= b, y in [y_lo, 10], s >= 0."""
    H = np.diag([2.0, 2.0, 0.0])
    f = np.array([-6.0, -6.0, weight])
    A = np.array([[1.0, 1.0, -1.0]])
    bu = np.array([10.0, 10.0, INF, b])
    bl = np.array([y_lo, y_lo, 0.0, -INF])
    return DenseQP(H, f, A, bu, bl, np.zeros(3), np.zeros(0))


def daqp_solve(d: DenseQP):
    y, _, flag, info = daqp.solve(d.H, d.f, d.A, d.bu, d.bl, np.zeros(len(d.bu), dtype=np.int32))
    return np.asarray(y), flag, np.asarray(info["lam"])


@pytest.mark.parametrize(
    ("b", "weight", "optimal_with_s_zero"),
    [
        (10.0, 100.0, True),  # the row is inactive
        (2.0, 100.0, True),  # active, its multiplier (4) below the weight: s stays 0
        (2.0, 1.0, False),  # active, the slack pays for itself: s > 0 at the optimum
    ],
)
def test_the_reduced_cost_decides_whether_the_fixed_slack_is_optimal(b, weight, optimal_with_s_zero):
    dense = one_row_qp(b, weight)
    fixed = FixedSlacks.of(dense)
    assert fixed is not None and list(fixed.columns) == [2] and list(fixed.kept) == [0, 1]
    y_red, flag, lam = daqp_solve(fixed.reduced)
    assert flag == 1
    assert fixed.optimal(dense, lam[len(fixed.kept):]) is optimal_with_s_zero
    y_full, flag_full, _ = daqp_solve(dense)
    assert flag_full == 1
    cost = lambda y: 0.5 * y @ dense.H @ y + dense.f @ y  # noqa: E731
    y = fixed.expand(y_red)
    if optimal_with_s_zero:
        assert cost(y) == pytest.approx(cost(y_full), rel=1e-9, abs=1e-9)
    else:
        assert y_full[2] > 0.1 and cost(y_full) < cost(y) - 0.1


def test_no_reduction_without_bounded_variables_or_with_few_slacks():
    dense = one_row_qp(2.0, 100.0)
    unbounded = DenseQP(dense.H, dense.f, np.vstack([np.eye(3)[2:], dense.A]), dense.bu[2:], dense.bl[2:],
                        dense.m, dense.dropped_rhs)  # y1, y2 without simple bounds
    assert FixedSlacks.of(unbounded) is None
    H = np.zeros((12, 12))
    H[:11, :11] = np.eye(11)  # one slack among 12 variables: below MIN_SHARE
    many = DenseQP(H, np.r_[np.zeros(11), 1.0], np.zeros((0, 12)), np.r_[np.full(11, 1.0), INF],
                   np.r_[np.full(11, -1.0), 0.0], np.zeros(12), np.zeros(0))
    assert FixedSlacks.of(many) is None


def test_the_dense_backend_fixes_the_slacks_only_when_that_is_the_optimum():
    """A lag MPC with a per-step slack on its speed limit (weight 50 per step): with the limit
    inactive, or active at a multiplier below the weight, the answer comes from the QP with the
    slacks fixed at 0; with the reference far above the limit the slacks pay and the full QP
    answers. CVXPY + Clarabel's optimum in every case."""
    N = 12
    v0, v_ref, v_max, gain = (cp.Parameter(name="v0"), cp.Parameter(N, name="v_ref"), cp.Parameter(N, name="v_max"),
                              cp.Parameter(N, name="gain"))
    u, v, s = cp.Variable(N, name="u"), cp.Variable(N + 1, name="v"), cp.Variable(N, name="s")
    cons = [v[0] == v0, v[1:] == 0.7 * v[:-1] + cp.multiply(gain, u), u >= -3.0, u <= 2.0, v[1:] <= v_max + s,
            v[1:] >= 0.0, s >= 0]
    prob = cp.Problem(cp.Minimize(cp.sum_squares(v[1:] - v_ref) + 0.1 * cp.sum_squares(u) + 50 * cp.sum(s)), cons)
    qp = ParametricQP(prob, [v0, v_ref, v_max, gain], {"u": u, "v": v, "s": s}, ("dense",), states=[v])
    backend = qp.backends[0]
    for limit, ref, fixed in ((15.0, 5.0, True), (4.0, 8.0, True), (0.5, 40.0, False)):
        v0.value, v_ref.value, v_max.value, gain.value = 2.0, np.full(N, ref), np.full(N, limit), np.full(N, 0.3)
        before = backend.slacks_fixed
        backend._slacks_were_needed = False  # each case on its own: no history of the previous one
        sol = qp.solve()
        prob.solve(solver=cp.CLARABEL)
        assert sol.ok and sol.objective == pytest.approx(prob.value, rel=1e-6, abs=1e-6)
        assert np.allclose(sol.values["s"], s.value, atol=1e-4)
        assert (backend.slacks_fixed == before + 1) is fixed
        assert (s.value.max() > 0.1) is not fixed
