"""Re-solving a DPP CVXPY problem through a persistent Clarabel solver.

Why: every ``problem.solve()`` of a compiled DPP problem still pays CVXPY's per-solve
overhead (parameter application through the reduction chain, a fresh or updated solver,
solution inversion back to the variables): about 1-3 ms per solve, which adds up over the AM
iterations (2 QPs per iteration, several iterations per decision step at 10 Hz).

How: the problem is compiled ONCE with ``get_problem_data(CLARABEL)``; its data
``P, q, A, b`` are affine in the parameter values (that is what DPP guarantees), and CVXPY
hands us that affine map as the formatted parametric program ``data["param_prob"]``. Each
re-solve evaluates the map (``apply_parameters(keep_zeros=True)`` keeps the sparsity pattern
fixed), pushes the new numbers into one persistent ``clarabel.DefaultSolver`` with
``update(q=..., A=..., b=...)`` (no re-allocation, no symbolic re-factorization; needs
``presolve_enable = False``) and reads the variables out of the solution vector by their
column offsets. The result is identical to ``problem.solve(solver=cp.CLARABEL)``; the tests
compare the two paths.

Robustness: an updated solver keeps the equilibration of the first problem it was built for,
so a solve that fails after an update is retried once on a solver rebuilt from the current
data (counted in ``PersistentClarabel.retries``; see :meth:`PersistentClarabel.solve`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import clarabel
import cvxpy as cp
import numpy as np
import scipy.sparse as sp
from cvxpy.cvxcore.python.canonInterface import get_parameter_vector
from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import dims_to_solver_cones

#: Clarabel statuses whose solution we use ("AlmostSolved" is accepted: the tolerances of
#: the reduced-accuracy stop are still far below what a 0.1 s MPC step needs).
ACCEPTED = ("Solved", "AlmostSolved")


@dataclass
class SolveResult:
    """Outcome of one QP solve: ``ok`` and the variable values (by variable name).

    ``retried``: the first attempt failed and this is the result of the retry with a rebuilt
    solver (:meth:`PersistentClarabel.solve`). ``solver_time_s``: wall time inside Clarabel
    (set-up or data update, and solve; all attempts) [s], i.e. the QP solver's own work
    without the Python around it — what the AM-vs-joint benchmark compares per QP.
    """

    ok: bool
    status: str
    objective: float
    values: dict[str, np.ndarray]
    iterations: int
    retried: bool = False
    solver_time_s: float = 0.0


def clarabel_settings(max_iter: int) -> clarabel.DefaultSettings:
    """Settings allowing in-place data updates (presolve off, structural zeros kept)."""
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.presolve_enable = False
    s.input_sparse_dropzeros = False
    s.max_iter = max_iter
    # Iterative refinement of the KKT solves costs ~40 % of the time on these small QPs and
    # changed no solution beyond 1e-8 in our profiling; the tolerances stay at their defaults.
    s.iterative_refinement_enable = False
    return s


class PersistentClarabel:
    """Solve a fixed DPP problem repeatedly for new parameter values.

    The affine parameter -> data map is read once from CVXPY's formatted parametric program:
    with ``p`` the flattened parameter vector (constant 1 last), the nonzeros of the stacked
    ``[A | b]`` are ``R_A @ p`` in the fixed CSC pattern of ``reduced_A``, ``[q; d] = T_q @ p``
    and the nonzeros of ``P`` are ``R_P @ p``. Each solve is then three sparse mat-vecs and an
    in-place ``clarabel.DefaultSolver.update`` — no scipy matrix objects are created.

    :param problem: a DPP :class:`cvxpy.Problem` with a QP objective and affine constraints.
    :param variables: the variables to return, by name.
    """

    def __init__(self, problem: cp.Problem, variables: dict[str, cp.Variable], max_iter: int = 50) -> None:
        if not problem.is_dpp():
            raise ValueError("PersistentClarabel needs a DPP problem")
        self.problem = problem
        self.variables = variables
        data, _chain, _inv = problem.get_problem_data(cp.CLARABEL, enforce_dpp=True)
        pp = data["param_prob"]
        self._pp = pp
        self._cones = dims_to_solver_cones(data["dims"])
        self._settings = clarabel_settings(max_iter)
        self._columns = {name: (pp.var_id_to_col[var.id], var.size, var.shape) for name, var in variables.items()}
        n = pp.x.size
        self._n = n
        # A and b: nonzeros of the CSC [A | b] are R_A @ p, in the pattern (indices, indptr).
        pp.reduced_A.cache(False)
        indices, indptr, shape = pp.reduced_A.problem_data_index
        R_A = sp.csr_matrix(pp.reduced_A.reduced_mat)
        n_a = int(indptr[n])
        order = sp.csc_matrix((np.arange(n_a, dtype=float), indices[:n_a], indptr[: n + 1]), shape=(shape[0], n))
        order.sort_indices()  # Clarabel wants sorted row indices; keep the permutation
        perm = order.data.astype(np.int64)
        self._A_pattern = sp.csc_matrix((np.zeros(n_a), order.indices.copy(), order.indptr.copy()), shape=order.shape)
        self._R_Adata = sp.csr_matrix(-R_A[:n_a][perm])  # Clarabel: A' = -A (A x + s = b)
        self._R_b = sp.csr_matrix(R_A[n_a:])
        self._b_rows = np.asarray(indices[n_a:], dtype=np.int64)
        self._m = int(shape[0])
        self._T_q = sp.csr_matrix(pp.q)
        # P: constant in our layers (weights are numbers, not parameters); handled generally.
        pp.reduced_P.cache(False)
        p_idx, p_ptr, p_shape = pp.reduced_P.problem_data_index
        R_P = sp.csr_matrix(pp.reduced_P.reduced_mat)
        rows = np.repeat(np.arange(n), np.diff(p_ptr))  # column index of every nonzero
        upper = np.asarray(p_idx) <= rows  # Clarabel takes the upper triangle of P
        P_ord = sp.csc_matrix((np.arange(len(p_idx), dtype=float)[upper], np.asarray(p_idx)[upper], _indptr(rows[upper], n)), shape=(n, n))
        P_ord.sort_indices()
        self._P_pattern = sp.csc_matrix((np.zeros(P_ord.nnz), P_ord.indices.copy(), P_ord.indptr.copy()), shape=(n, n))
        self._R_P = sp.csr_matrix(R_P[P_ord.data.astype(np.int64)])
        self._solver: clarabel.DefaultSolver | None = None
        self._p_data: np.ndarray | None = None
        #: solves retried with a rebuilt solver after a failure, and how many of those succeeded
        self.retries = 0
        self.retry_successes = 0
        #: parameter values by parameter id, set by the caller (unvalidated, float arrays of
        #: the parameter's shape); a parameter missing here is read from its ``.value``.
        self.values: dict[int, np.ndarray] = {}

    def _param_vector(self) -> np.ndarray:
        pp = self._pp
        return get_parameter_vector(
            pp.total_param_size,
            pp.param_id_to_col,
            pp.param_id_to_size,
            lambda i: self.values[i] if i in self.values else np.asarray(pp.id_to_param[i].value),
        )

    def _data(self) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray]:
        """(P nonzeros, q, objective offset d, A nonzeros, b) for the current parameters."""
        p = self._param_vector()
        qd = self._T_q @ p
        b = np.zeros(self._m)
        b[self._b_rows] = self._R_b @ p
        return self._R_P @ p, np.asarray(qd[: self._n], float), float(qd[self._n]), self._R_Adata @ p, b

    def solve(self) -> SolveResult:
        """Solve for the parameters' current ``.value``s.

        Retry on failure: ``DefaultSolver.update`` keeps the data equilibration (scaling) the
        solver computed for the first problem it saw, so after a long run an instance can end
        in e.g. ``InsufficientProgress`` that a freshly built solver solves cleanly. When a
        solve through an *updated* solver is not accepted (status not in :data:`ACCEPTED`,
        a non-finite solution, or an exception), the solver is rebuilt from the current data
        (new equilibration) and the solve is retried once. ``retries`` counts these retries,
        ``retry_successes`` those that then succeeded; the returned ``iterations`` include
        both attempts and ``SolveResult.retried`` is set. A failure of a freshly built solver
        is not retried (it would see the same data and scaling).
        """
        P_data, q, d, A_data, b = self._data()
        fresh = self._solver is None
        result = self._attempt(P_data, q, d, A_data, b)
        if result.ok or fresh:
            return result
        self.retries += 1
        self._solver = None  # rebuild: new equilibration for the current data
        retry = self._attempt(P_data, q, d, A_data, b)
        retry.iterations += result.iterations
        retry.solver_time_s += result.solver_time_s
        retry.retried = True
        if retry.ok:
            self.retry_successes += 1
        return retry

    def _attempt(self, P_data, q, d, A_data, b) -> SolveResult:
        """One solve: build the solver if there is none, else update it in place."""
        t0 = time.perf_counter()
        try:
            if self._solver is None:
                P = self._P_pattern.copy()
                P.data = P_data
                A = self._A_pattern.copy()
                A.data = A_data
                self._solver = clarabel.DefaultSolver(P, q, A, b, self._cones, self._settings)
            elif self._p_data is not None and np.array_equal(P_data, self._p_data):
                self._solver.update(q=q, A=A_data, b=b)
            else:
                self._solver.update(P=P_data, q=q, A=A_data, b=b)
            self._p_data = P_data
            sol = self._solver.solve()
        except Exception as exc:  # a Clarabel panic or a changed pattern: rebuild next time
            self._solver = None
            return SolveResult(False, f"error: {exc}", np.inf, {}, 0, solver_time_s=time.perf_counter() - t0)
        solver_time_s = time.perf_counter() - t0
        status = str(sol.status)
        ok = status in ACCEPTED
        x = np.asarray(sol.x, dtype=float)
        values = {}
        if ok and np.all(np.isfinite(x)):
            for name, (col, size, shape) in self._columns.items():
                values[name] = x[col : col + size].reshape(shape, order="F")
        else:
            ok = False
        objective = float(sol.obj_val) + d if ok else np.inf
        return SolveResult(ok, status, objective, values, int(sol.iterations), solver_time_s=solver_time_s)


def _indptr(cols: np.ndarray, n: int) -> np.ndarray:
    """CSC column pointer for nonzeros listed column by column with column indices ``cols``."""
    return np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=n))])


class CvxpySolve:
    """The reference path: ``problem.solve(solver=CLARABEL)`` (slower; used in tests)."""

    def __init__(self, problem: cp.Problem, variables: dict[str, cp.Variable], max_iter: int = 50) -> None:
        self.problem = problem
        self.variables = variables
        self.max_iter = max_iter

    def solve(self) -> SolveResult:
        t0 = time.perf_counter()
        try:
            self.problem.solve(
                solver=cp.CLARABEL, warm_start=True, presolve_enable=False, max_iter=self.max_iter
            )
        except cp.SolverError as exc:
            return SolveResult(False, f"error: {exc}", np.inf, {}, 0)
        status = self.problem.status
        ok = status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
        values = {name: np.asarray(v.value, float) for name, v in self.variables.items()} if ok else {}
        iters = int(self.problem.solver_stats.num_iters or 0) if ok else 0
        # CVXPY path: the whole problem.solve (canonicalization included)
        return SolveResult(ok, status, float(self.problem.value) if ok else np.inf, values, iters,
                           solver_time_s=time.perf_counter() - t0)


def make_solver(kind: str, problem: cp.Problem, variables: dict[str, cp.Variable], max_iter: int):
    """``"fast"`` -> :class:`PersistentClarabel`, ``"cvxpy"`` -> :class:`CvxpySolve`."""
    if kind == "fast":
        return PersistentClarabel(problem, variables, max_iter)
    return CvxpySolve(problem, variables, max_iter)
