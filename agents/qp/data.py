"""The conic QP of a DPP CVXPY problem as an affine function of its parameters.

CVXPY canonicalizes a DPP problem once into a conic program whose data depend *affinely* on
the stacked parameter vector ``p``::

    minimize 1/2 z'P(p)z + q(p)'z + d(p)   s.t.   A(p) z + s = b(p),  s in {0}^n_eq x R+^n_ineq

(Clarabel's form; equalities first, as CVXPY orders them). :class:`AffineQPData` reads that map
once through CVXPY's public API: ``problem.get_problem_data(CLARABEL)`` gives the parametric
program ``data["param_prob"]``, whose ``apply_parameters(..., keep_zeros=True, quad_obj=True)``
is evaluated at ``p = 0`` and at every unit vector (exact, because the map is affine). The
nonzeros of ``P`` (upper triangle) and ``A`` live in one fixed CSC pattern each, so per solve
the data are a few sparse mat-vecs::

    P.data = P0 + GP p,   q = q0 + Gq p,   d = d0 + gd p,   A.data = A0 + GA p,   b = b0 + Gb p

``P_constant`` / ``A_constant`` say whether a backend may precompute anything from them.
Nothing here writes into CVXPY objects.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.sparse as sp


@dataclass
class QPData:
    """The QP at one parameter vector; ``P_data``/``A_data`` are the nonzeros in the fixed
    patterns :attr:`AffineQPData.P_pattern` / :attr:`AffineQPData.A_pattern`."""

    p: np.ndarray
    P_data: np.ndarray
    q: np.ndarray
    d: float
    A_data: np.ndarray
    b: np.ndarray


class _PatternMap:
    """The nonzeros of the matrices CVXPY returns for one problem, in one fixed CSC pattern.

    ``apply_parameters(keep_zeros=True)`` returns every evaluation in the same pattern (explicit
    zeros kept), so :meth:`values` is a gather; a differing pattern is mapped entry by entry.
    ``upper``: keep the upper triangle only (Clarabel's P); ``sign``: scale (Clarabel's -A).
    """

    def __init__(self, M: sp.csc_matrix, upper: bool = False, sign: float = 1.0) -> None:
        self._ref_indptr, self._ref_indices = M.indptr.copy(), M.indices.copy()
        self.shape = M.shape
        self.sign = sign
        cols = np.repeat(np.arange(M.shape[1]), np.diff(M.indptr))
        keep = M.indices <= cols if upper else np.ones(M.nnz, bool)
        keys = cols[keep].astype(np.int64) * M.shape[0] + M.indices[keep]
        order = np.argsort(keys, kind="stable")
        self._gather = np.flatnonzero(keep)[order]  # raw data positions in pattern order
        self._keys = keys[order]
        if len(np.unique(self._keys)) != len(self._keys):
            raise ValueError("duplicate entries in CVXPY's matrix")
        rows = self._keys % M.shape[0]
        cols_k = self._keys // M.shape[0]
        self.pattern = sp.csc_matrix((np.zeros(len(rows)), (rows, cols_k)), shape=M.shape)
        self.pattern.sort_indices()
        if self.pattern.nnz != len(self._keys):
            raise ValueError("pattern construction lost entries")
        self._upper = upper

    def values(self, M: sp.csc_matrix) -> np.ndarray:
        """Nonzeros of ``M`` in the pattern's order (raises if ``M`` leaves the pattern)."""
        if np.array_equal(M.indptr, self._ref_indptr) and np.array_equal(M.indices, self._ref_indices):
            return self.sign * M.data[self._gather]
        C = sp.coo_matrix(M)
        if self._upper:
            keep = C.row <= C.col
            C = sp.coo_matrix((C.data[keep], (C.row[keep], C.col[keep])), shape=C.shape)
        out = np.zeros(len(self._keys))
        keys = C.col.astype(np.int64) * self.shape[0] + C.row
        pos = np.minimum(np.searchsorted(self._keys, keys), max(len(self._keys) - 1, 0))
        bad = (len(self._keys) == 0) | (self._keys[pos] != keys) if len(self._keys) else np.ones(len(keys), bool)
        if np.any(bad & (C.data != 0.0)):
            raise ValueError("the sparsity pattern changed with the parameters (keep_zeros failed)")
        np.add.at(out, pos[~bad], C.data[~bad])
        return self.sign * out


class AffineQPData:
    """Extract the affine parameter-to-data map of ``problem`` once.

    :param problem: a DPP problem with a QP objective and affine constraints.
    :param params: the parameters in the order of ``p`` (each flattened in C order, see
        :meth:`pack`); every parameter of ``problem`` must be listed.
    """

    def __init__(self, problem: cp.Problem, params: Sequence[cp.Parameter]) -> None:
        if not problem.is_dpp():
            raise ValueError("problem must be DPP to extract an affine parameter map")
        self.params = list(params)
        missing = {p.id for p in problem.parameters()} - {p.id for p in self.params}
        if missing:
            names = [p.name() for p in problem.parameters() if p.id in missing]
            raise ValueError(f"parameters {names} of the problem are not in `params`")
        self.sizes = [int(p.size) for p in self.params]
        self.n_params = int(sum(self.sizes))
        data, _, _ = problem.get_problem_data(cp.CLARABEL)
        self._prog = data["param_prob"]
        dims = data["dims"]
        if dims.soc or dims.exp or dims.psd or getattr(dims, "p3d", None) or getattr(dims, "pnd", None):
            raise ValueError("only QPs (zero and nonnegative cones) are supported")
        self.n_eq, self.n_ineq = int(dims.zero), int(dims.nonneg)
        self.var_cols = dict(self._prog.var_id_to_col)
        self._extract()

    # -- extraction (once) ------------------------------------------------------------------
    def _evaluate(self, p: np.ndarray):
        """CVXPY's data at ``p``: P (full symmetric, CSC), q, d, A (CVXPY's sign), b."""
        values, offset = {}, 0
        for param, size in zip(self.params, self.sizes):
            values[param.id] = p[offset : offset + size].reshape(param.shape)
            offset += size
        P, q, d, A, b = self._prog.apply_parameters(values, keep_zeros=True, quad_obj=True)
        return (
            sp.csc_matrix(P),
            np.asarray(q, float).ravel(),
            float(d),
            sp.csc_matrix(A),
            np.asarray(b, float).ravel(),
        )

    def _extract(self) -> None:
        P0, q0, d0, A0, b0 = self._evaluate(np.zeros(self.n_params))
        # Clarabel's form: the upper triangle of P, and A' = -A (A z + s = b, s in K)
        self._P_map, self._A_map = (
            _PatternMap(P0, upper=True),
            _PatternMap(A0, sign=-1.0),
        )
        self.P_pattern, self.A_pattern = self._P_map.pattern, self._A_map.pattern
        self.P0, self.A0 = self._P_map.values(P0), self._A_map.values(A0)
        self.q0, self.d0, self.b0 = q0, d0, b0
        gP, gq, gd, gA, gb = [], [], [], [], []
        for i in range(self.n_params):
            e = np.zeros(self.n_params)
            e[i] = 1.0
            P, q, d, A, b = self._evaluate(e)
            gP.append(self._P_map.values(P) - self.P0)
            gA.append(self._A_map.values(A) - self.A0)
            gq.append(q - q0)
            gd.append(d - d0)
            gb.append(b - b0)
        n = len(q0)
        self.n = n

        def columns(g: list, rows: int) -> sp.csr_matrix:
            M = sp.csr_matrix(np.column_stack(g)) if g else sp.csr_matrix((rows, 0))
            M.eliminate_zeros()
            return M

        self.GP, self.GA = columns(gP, len(self.P0)), columns(gA, len(self.A0))
        self.Gq, self.Gb = columns(gq, n), columns(gb, len(b0))
        self.gd = np.asarray(gd, float)
        #: True when P (resp. A) does not depend on the parameters
        self.P_constant = self.GP.nnz == 0
        self.A_constant = self.GA.nnz == 0
        P_c, A_c = self.matrices(self.at(np.zeros(self.n_params)))
        self._P_const = P_c if self.P_constant else None
        self._A_const = A_c if self.A_constant else None
        self._A_buffer = self.A_pattern.copy()  # A at the latest checked data (:meth:`violation`)

    # -- per solve ------------------------------------------------------------------------
    def pack(self, values: Mapping | None = None) -> np.ndarray:
        """The parameter vector ``p`` (n_params,) from ``values`` (keyed by parameter or by
        parameter id; a parameter missing there is read from its ``.value``)."""
        values = values or {}
        out = np.empty(self.n_params)
        start = 0
        for p, size in zip(self.params, self.sizes):
            v = values[p.id] if p.id in values else (values[p] if p in values else p.value)
            if v is None:
                raise ValueError(f"parameter {p.name()} has no value")
            a = np.asarray(v, float)
            if a.size != size:
                raise ValueError(f"parameter {p.name()}: {a.size} values for shape {p.shape}")
            out[start : start + size] = a.ravel()  # written in place: no list and concatenate
            start += size
        return out

    def slices(self) -> dict[int, slice]:
        """Where each parameter (by id) lies in ``p`` (flattened in C order, see :meth:`pack`)."""
        bounds = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)
        return {param.id: slice(int(a), int(b)) for param, a, b in zip(self.params, bounds[:-1], bounds[1:])}

    def at(self, p: np.ndarray) -> QPData:
        """The QP data at parameter vector ``p``."""
        P_data = self.P0 if self.P_constant else self.P0 + self.GP @ p
        A_data = self.A0 if self.A_constant else self.A0 + self.GA @ p
        return QPData(
            p,
            P_data,
            self.q0 + self.Gq @ p,
            self.d0 + float(self.gd @ p),
            A_data,
            self.b0 + self.Gb @ p,
        )

    def matrices(self, data: QPData) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """``P`` (full symmetric) and ``A`` as scipy matrices at ``data``."""
        Pu = self.P_pattern.copy()
        Pu.data = np.array(data.P_data, float)
        A = self.A_pattern.copy()
        A.data = np.array(data.A_data, float)
        P = Pu + sp.triu(Pu, k=1).T
        return sp.csc_matrix(P), A

    def auxiliary_columns(self, variables: Sequence[cp.Variable]) -> np.ndarray:
        """Columns of ``z`` that belong to none of ``variables`` (CVXPY's auxiliaries, e.g.
        the ``t = x - x_ref`` it introduces for a ``sum_squares``)."""
        own = np.zeros(self.n, bool)
        for v in variables:
            own[self.columns(v)] = True
        return np.flatnonzero(~own)

    def columns(self, var: cp.Variable) -> np.ndarray:
        """Indices of ``var``'s entries in ``z`` (CVXPY stacks each variable column-major)."""
        col = self.var_cols[var.id]
        return np.arange(col, col + var.size)

    def value(self, z: np.ndarray, var: cp.Variable) -> np.ndarray:
        """The part of ``z`` that is ``var``, in ``var``'s shape."""
        col = self.var_cols[var.id]
        return z[col : col + var.size].reshape(var.shape, order="F")

    def objective(self, z: np.ndarray, data: QPData) -> float:
        """``1/2 z'Pz + q'z + d``: the CVXPY objective value at ``z``."""
        P = self._P_const if self._P_const is not None else self.matrices(data)[0]
        return float(0.5 * z @ (P @ z) + data.q @ z + data.d)

    def violation(self, z: np.ndarray, data: QPData) -> float:
        """Largest constraint violation of ``z``: max(|A_eq z - b_eq|, (A_in z - b_in)+)."""
        if self._A_const is not None:
            A = self._A_const
        else:  # refilled in place: building a scipy matrix per check cost ~1/4 of a dense solve
            A = self._A_buffer
            A.data[:] = data.A_data
        r = A @ z - data.b
        ne = self.n_eq
        eq = float(np.max(np.abs(r[:ne]))) if ne else 0.0
        ineq = float(np.max(r[ne:])) if len(r) > ne else 0.0
        return max(eq, ineq, 0.0)
