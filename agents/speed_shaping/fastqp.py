"""Solve a DPP-parametrized CVXPY QP without CVXPY's per-solve overhead.

CVXPY canonicalizes a DPP problem once into a conic program whose data depend *affinely* on
the parameters. For a QP written so that the parameters enter only linear terms and
right-hand sides (as the speed-shaping MPC is), ``P`` and ``A`` are constant and

    q(p) = q0 + Gq p,      b(p) = b0 + Gb p,        p = stacked parameter values.

:class:`AffineQPData` extracts ``P, A, q0, Gq, b0, Gb`` once, by evaluating CVXPY's own
parametrized program (``ParamConicProg.apply_parameters``) at ``p = 0`` and at the unit
vectors (exact, because the map is affine) and checks that ``P`` and ``A`` really do not
change. The backends then keep one persistent solver and, per solve, only form ``q`` and
``b`` with two sparse mat-vecs and call ``update``/``solve``:

* :class:`ClarabelQP`: ``clarabel.DefaultSolver`` + ``update(q=..., b=...)`` (default).
* :class:`PiqpQP`: ``piqp.SparseSolver`` + ``update(c=..., b=..., h_u=...)``.
* :class:`DaqpQP`: daqp (dense active set) on the problem condensed by eliminating the
  equality constraints (nullspace method), also affine in ``p``.

Conic form (Clarabel's): minimize ``1/2 z'Pz + q'z`` s.t. ``A z + s = b``, ``s`` in
``{0}^n_eq x R+^n_ineq`` (equalities first, as CVXPY orders them).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Sequence

import cvxpy as cp
import numpy as np
import scipy.linalg
import scipy.sparse as sp


@dataclass
class QPResult:
    """Primal solution ``z`` (n,) of the conic program, status, solve time [s]."""

    z: np.ndarray | None
    ok: bool
    status: str
    solve_time_s: float


class AffineQPData:
    """The conic QP of a DPP problem as an affine function of its parameters.

    :param problem: a DPP problem whose objective is QP-representable.
    :param params: the parameters, in the order of the stacked vector ``p`` (each flattened
        in C order, as ``np.concatenate([p.value.ravel() for p in params])``).
    """

    def __init__(self, problem: cp.Problem, params: Sequence[cp.Parameter]) -> None:
        if not problem.is_dpp():
            raise ValueError("problem must be DPP to extract an affine parameter map")
        self.params = list(params)
        self.sizes = [int(p.size) for p in self.params]
        self.n_params = int(sum(self.sizes))
        data, _, _ = problem.get_problem_data(cp.CLARABEL)
        self._prog = data["param_prob"]
        dims = data["dims"]
        if dims.soc or dims.exp or dims.psd or getattr(dims, "p3d", None):
            raise ValueError("only QPs (zero and nonnegative cones) are supported")
        self.n_eq, self.n_ineq = int(dims.zero), int(dims.nonneg)
        self.var_cols = {vid: col for vid, col in self._prog.var_id_to_col.items()}
        self._extract()

    # -- extraction (once) --------------------------------------------------------------
    def _evaluate(self, p: np.ndarray) -> tuple[sp.csc_matrix, np.ndarray, sp.csc_matrix, np.ndarray]:
        """Clarabel-form data at parameter vector ``p`` (mirrors ``ConicSolver.apply``)."""
        values, offset = {}, 0
        for param, size in zip(self.params, self.sizes):
            values[param.id] = p[offset : offset + size].reshape(param.shape)
            offset += size
        P, q, _, A, b = self._prog.apply_parameters(values, keep_zeros=True, quad_obj=True)
        return sp.csc_matrix(P), np.asarray(q, float).ravel(), sp.csc_matrix(-A), np.asarray(b, float).ravel()

    def _extract(self) -> None:
        P0, q0, A0, b0 = self._evaluate(np.zeros(self.n_params))
        gq, gb = [], []
        for i in range(self.n_params):
            e = np.zeros(self.n_params)
            e[i] = 1.0
            P, q, A, b = self._evaluate(e)
            if abs(P - P0).sum() > 0.0 or abs(A - A0).sum() > 0.0:
                raise ValueError("P or A depends on the parameters; write them into q and b only")
            gq.append(q - q0)
            gb.append(b - b0)
        self.P = sp.csc_matrix(P0)  # full symmetric
        self.P_triu = sp.triu(P0, format="csc")
        self.A = A0
        self.q0, self.b0 = q0, b0
        self.Gq = sp.csr_matrix(np.column_stack(gq)) if gq else sp.csr_matrix((len(q0), 0))
        self.Gb = sp.csr_matrix(np.column_stack(gb)) if gb else sp.csr_matrix((len(b0), 0))
        self.n = len(q0)

    # -- per solve ------------------------------------------------------------------------
    def stack(self) -> np.ndarray:
        """The current parameter values as the vector ``p`` (n_params,)."""
        return np.concatenate([np.asarray(p.value, float).ravel() for p in self.params])

    def q_b(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``q(p), b(p)``: two sparse mat-vecs."""
        return self.q0 + self.Gq @ p, self.b0 + self.Gb @ p

    def value(self, z: np.ndarray, var: cp.Variable) -> np.ndarray:
        """The part of ``z`` that is ``var`` (CVXPY stacks variables column-major)."""
        col = self.var_cols[var.id]
        return z[col : col + var.size].reshape(var.shape, order="F")

    def objective(self, z: np.ndarray, p: np.ndarray) -> float:
        """``1/2 z'Pz + q(p)'z`` (CVXPY's constant offset excluded)."""
        q, _ = self.q_b(p)
        return float(0.5 * z @ (self.P @ z) + q @ z)


class ClarabelQP:
    """Persistent ``clarabel.DefaultSolver``; per solve ``update(q, b)`` then ``solve()``.

    Data updates need ``presolve_enable = False`` (presolve may remove rows) and no dropped
    structural zeros; both are set here and checked with ``is_data_update_allowed``.
    """

    def __init__(self, data: AffineQPData, settings: dict | None = None) -> None:
        import clarabel

        self._clarabel = clarabel
        self.data = data
        self.settings = clarabel.DefaultSettings()
        self.settings.verbose = False
        self.settings.presolve_enable = False
        self.settings.input_sparse_dropzeros = False
        for key, val in (settings or {}).items():
            setattr(self.settings, key, val)
        self.cones = [clarabel.ZeroConeT(data.n_eq), clarabel.NonnegativeConeT(data.n_ineq)]
        q, b = data.q_b(np.zeros(data.n_params))
        self.solver = clarabel.DefaultSolver(data.P_triu, q, data.A, b, self.cones, self.settings)
        if not self.solver.is_data_update_allowed():
            raise RuntimeError("Clarabel refuses data updates with these settings")
        self._ok = {clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved}

    def solve(self, p: np.ndarray) -> QPResult:
        t0 = time.perf_counter()
        q, b = self.data.q_b(p)
        self.solver.update(q=q, b=b)
        sol = self.solver.solve()
        ok = sol.status in self._ok
        z = np.asarray(sol.x) if ok else None
        return QPResult(z, ok, str(sol.status), time.perf_counter() - t0)


class PiqpQP:
    """Persistent ``piqp.SparseSolver``: equalities ``A_eq z = b_eq``, inequalities ``G z <= h``."""

    def __init__(self, data: AffineQPData) -> None:
        import piqp

        self._piqp = piqp
        self.data = data
        ne = data.n_eq
        A = data.A.tocsr()
        self.A_eq, self.G = sp.csc_matrix(A[:ne]), sp.csc_matrix(A[ne:])
        self.solver = piqp.SparseSolver()
        self.solver.settings.verbose = False
        q, b = data.q_b(np.zeros(data.n_params))
        self.solver.setup(data.P_triu, q, self.A_eq, b[:ne], self.G, None, b[ne:])

    def solve(self, p: np.ndarray) -> QPResult:
        t0 = time.perf_counter()
        q, b = self.data.q_b(p)
        ne = self.data.n_eq
        self.solver.update(c=q, b=b[:ne], h_u=b[ne:])
        status = self.solver.solve()
        ok = status == self._piqp.PIQP_SOLVED
        z = np.array(self.solver.result.x) if ok else None
        return QPResult(z, ok, str(status), time.perf_counter() - t0)


class DaqpQP:
    """daqp on the condensed problem: ``z = z_p(p) + Z y``, ``Z`` a basis of null(A_eq).

    ``z_p(p) = A_eq^+ b_eq(p)`` is affine in ``p``, so the condensed cost vector and
    inequality bounds are affine in ``p`` too and precomputed here as dense maps. The
    condensed Hessian ``Z'PZ`` is positive definite when every free direction is weighted
    (true for the MPC: R > 0 on jerk, Q_a, Q_u > 0 on slacks).
    """

    def __init__(self, data: AffineQPData) -> None:
        import daqp

        self._daqp = daqp
        self.data = data
        ne = data.n_eq
        A = data.A.toarray()
        A_eq, G = A[:ne], A[ne:]
        Z = scipy.linalg.null_space(A_eq)
        pinv = np.linalg.pinv(A_eq)
        P = data.P.toarray()
        Gb = data.Gb.toarray()
        Gq = data.Gq.toarray()
        self.zp0, self.Zp = pinv @ data.b0[:ne], pinv @ Gb[:ne]
        self.H = np.ascontiguousarray(Z.T @ P @ Z)
        self.f0 = Z.T @ (P @ self.zp0 + data.q0)
        self.F = Z.T @ (P @ self.Zp + Gq)
        self.GZ = np.ascontiguousarray(G @ Z)
        self.h0 = data.b0[ne:] - G @ self.zp0
        self.Hm = Gb[ne:] - G @ self.Zp
        self.Z = Z
        self.blower = np.full(len(self.h0), -1e30)

    def solve(self, p: np.ndarray) -> QPResult:
        t0 = time.perf_counter()
        f = self.f0 + self.F @ p
        h = self.h0 + self.Hm @ p
        y, _, exitflag, _ = self._daqp.solve(self.H, f, self.GZ, h, self.blower)
        ok = exitflag >= 1
        z = self.zp0 + self.Zp @ p + self.Z @ np.asarray(y) if ok else None
        return QPResult(z, ok, f"daqp exitflag {exitflag}", time.perf_counter() - t0)


def make_backend(data: AffineQPData, solver: str) -> ClarabelQP | PiqpQP | DaqpQP:
    """A persistent solver by name: ``clarabel`` (default), ``piqp`` or ``daqp``."""
    if solver == "clarabel":
        return ClarabelQP(data)
    if solver == "piqp":
        return PiqpQP(data)
    if solver == "daqp":
        return DaqpQP(data)
    raise ValueError(f"unknown solver {solver!r}; choose clarabel, piqp or daqp")
