"""Condensing a QP whose matrices depend on the parameters (e.g. the AM layers' linearized
dynamics and collision rows), with the row classification done once.

:class:`agents.qp.condense.Condensed` computes everything once when ``P`` and ``A`` are
constant. Here ``A(p)`` (and ``P(p)``) change every solve, so the elimination
``z_s = m_s(p) + M_s(p) y`` (a sparse LU of the state block ``E_s(p)``), ``H = M'PM``, ``f``
and the condensed rows ``G M`` are recomputed per solve (dense products of size
n_states x n_y), but the *structure* is fixed by the sparsity pattern: which rows become
simple bounds, which row pairs become one two-sided row, which rows are empty. It is read
once from two random parameter vectors (a row is a bound only if its one coefficient is the
same at both, a pair only if the rows are negatives of each other at both), so the per-solve
work is arithmetic on index arrays.

A caller that knows its dynamics can pass a **state map** (``state_map``: a factory
``(qp, eliminate, r) -> map``, ``map(p) -> (m_s, M_s)``) that gives ``z_s = m_s + M_s y``
directly, e.g. from the prediction matrices of its chains and cumulative sums of its position
rows (:mod:`agents.am_mpc.layers`), in place of the sparse LU of ``E_s(p)`` per solve. It is
checked once against the LU at two random parameter vectors and dropped (with a warning) if
it disagrees, so a wrong map costs speed, never a wrong solution; the recovered ``z`` is
checked against the whole QP after every solve in any case (:class:`agents.qp.backends.DenseBackend`).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg

from agents.qp.condense import INF, DenseQP
from agents.qp.data import AffineQPData, QPData


class _Block:
    """A fixed-pattern submatrix ``A[rows][:, cols]`` of the QP's ``A``, refilled per solve
    from the nonzero vector ``A_data`` (no scipy slicing per solve).

    :meth:`at` refills one held matrix in place and :meth:`dense` one held array: building a
    scipy matrix costs ~15 us of checks, 4 per solve (profiled); the results are valid until
    the next call (the condensing uses them within one solve).
    """

    def __init__(self, qp: AffineQPData, rows: np.ndarray, cols: np.ndarray) -> None:
        pos = qp.A_pattern.copy()
        pos.data = np.arange(1, pos.nnz + 1, dtype=float)  # positions, never zero
        sub = sp.csc_matrix(sp.csr_matrix(pos)[rows][:, cols])
        sub.sort_indices()
        self._take = sub.data.astype(np.int64) - 1
        self.M = sub
        coo = sub.tocoo()
        self._flat = np.ravel_multi_index((coo.row, coo.col), sub.shape)  # same order as sub.data
        self._dense = np.zeros(sub.shape)

    def at(self, A_data: np.ndarray) -> sp.csc_matrix:
        self.M.data[:] = A_data[self._take]
        return self.M

    def dense(self, A_data: np.ndarray) -> np.ndarray:
        self._dense.flat[self._flat] = A_data[self._take]
        return self._dense


#: ``map(p) -> (m_s, M_s)``: the eliminated columns (in ``eliminate``'s order) as an affine
#: function ``z_s = m_s + M_s y`` of the kept columns ``y`` (in ``r``'s order, increasing).
StateMap = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
#: ``factory(qp, eliminate, r) -> StateMap``, called once per QP.
StateMapFactory = Callable[[AffineQPData, np.ndarray, np.ndarray], StateMap]


class ParametricCondensed:
    """State elimination and DAQP rows for a QP with parameter-dependent ``A`` / ``P``.

    :param eliminate: the state columns (one per equality row).
    :param state_map: optional factory of a :data:`StateMap` (see the module docstring).
    :raises ValueError: if the state block is singular at a random parameter vector (then
        :class:`agents.qp.condense.Condensed` recomputes everything per solve instead).
    """

    _P_const: tuple[sp.csr_matrix, sp.csr_matrix, np.ndarray]  # set by _P_blocks when P is constant
    _split: tuple[np.ndarray, sp.csr_matrix, np.ndarray] | None  # set by _P_split when P is constant

    constant = False
    state_elimination = True

    def __init__(
        self, qp: AffineQPData, eliminate: np.ndarray, seed: int = 0, state_map: StateMapFactory | None = None
    ) -> None:
        n, ne = qp.n, qp.n_eq
        if len(eliminate) != ne:
            raise ValueError(f"{len(eliminate)} state columns for {ne} equality rows")
        self.qp = qp
        self.s = np.asarray(eliminate, dtype=np.int64)
        self.r = np.setdiff1d(np.arange(n), self.s)
        self.n_variables = len(self.r)
        rows_eq, rows_in = np.arange(ne), np.arange(ne, ne + qp.n_ineq)
        self.E_s, self.E_r = _Block(qp, rows_eq, self.s), _Block(qp, rows_eq, self.r)
        self.G_s, self.G_r = _Block(qp, rows_in, self.s), _Block(qp, rows_in, self.r)
        rng = np.random.default_rng(seed)
        self.state_map: StateMap | None = None
        points = [qp.at(rng.standard_normal(qp.n_params)) for _ in range(2)]
        samples = [self._condense(data)[2] for data in points]
        if state_map is not None:
            self.state_map = self._checked(state_map(qp, self.s, self.r), points)
        self._classify(*samples)

    def _checked(self, state_map: StateMap, points: list[QPData]) -> StateMap | None:
        """``state_map`` if it equals the LU elimination at ``points`` (rel. 1e-9), else None."""
        for data in points:
            m_lu, M_lu = self._eliminate(data, lu_only=True)
            m_s, M_s = state_map(data.p)
            scale = max(1.0, float(np.max(np.abs(M_lu), initial=0.0)), float(np.max(np.abs(m_lu), initial=0.0)))
            if M_s.shape != M_lu.shape or not (
                np.allclose(M_s, M_lu, rtol=0.0, atol=1e-9 * scale) and np.allclose(m_s, m_lu, rtol=0.0, atol=1e-9 * scale)
            ):
                warnings.warn("the state map disagrees with the QP's equality rows; using the LU", stacklevel=3)
                return None
        return state_map

    # -- per solve: the elimination -------------------------------------------------------
    def _eliminate(self, data: QPData, lu_only: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(m_s, M_s) at ``data``: ``z_s = m_s + M_s y``, by the state map if there is one (and
        not ``lu_only``), else by the LU of the state block."""
        ne = self.qp.n_eq
        A = data.A_data
        if self.state_map is not None and not lu_only:
            return self.state_map(data.p)
        lu = scipy.sparse.linalg.splu(self.E_s.at(A))
        return lu.solve(data.b[:ne]), -lu.solve(self.E_r.dense(A))

    def _condense(self, data: QPData):
        """(m_s, M_s, G M, g) at ``data`` with every inequality row: rows ``G M y <= g`` (for
        the structure, once; a solve computes only the rows :meth:`_rows_per_solve` names)."""
        m_s, M_s = self._eliminate(data)
        A = data.A_data
        G_s = self.G_s.at(A)
        GM = np.asarray(G_s @ M_s) + self.G_r.dense(A)
        return m_s, M_s, GM, data.b[self.qp.n_eq :] - G_s @ m_s

    # -- once: the structure --------------------------------------------------------------
    def _classify(self, GM_a: np.ndarray, GM_b: np.ndarray) -> None:
        """Bounds, pairs and empty rows from the condensed rows at two random parameters."""
        _n_rows, n_y = GM_a.shape
        tol = 1e-12
        nz = (np.abs(GM_a) > tol * np.max(np.abs(GM_a), axis=1, keepdims=True).clip(1e-300)) | (
            np.abs(GM_b) > tol * np.max(np.abs(GM_b), axis=1, keepdims=True).clip(1e-300)
        )
        count = nz.sum(axis=1)
        self.dropped = np.flatnonzero(count == 0)
        upper: dict[int, int] = {}
        lower: dict[int, int] = {}
        general: list[int] = []
        for i in np.flatnonzero(count == 1):
            j = int(np.flatnonzero(nz[i])[0])
            if GM_a[i, j] != GM_b[i, j]:  # a parameter-dependent coefficient: keep as a row
                general.append(int(i))
                continue
            side = upper if GM_a[i, j] > 0 else lower
            if j in side:
                general.append(int(i))
            else:
                side[j] = int(i)
        general += [int(i) for i in np.flatnonzero(count > 1)]
        bounded = sorted(set(upper) | set(lower))
        rest = [j for j in range(n_y) if j not in set(bounded)]
        self.order = np.array(bounded + rest, dtype=np.int64)
        # every AM layer and joint QP has all its variables bounded, so the order is the
        # identity and the per-solve permutations would only copy (skipped, same values)
        self._identity = bool(np.array_equal(self.order, np.arange(n_y)))
        self.n_bounds = nb = len(bounded)
        # bounds: output k <- row, coefficient (constant)
        self._bu = [(k, upper[j], 1.0 / GM_a[upper[j], j]) for k, j in enumerate(bounded) if j in upper]
        self._bl = [(k, lower[j], 1.0 / GM_a[lower[j], j]) for k, j in enumerate(bounded) if j in lower]
        pairs = _pairs(GM_a, GM_b, general)
        self.n_out = nb + len(pairs)
        # general rows: primary row (defines a), its sign; the upper / lower source rows
        self._prim = np.array([iu if iu is not None else il for iu, il in pairs], dtype=np.int64)
        self._prim_sign = np.array([1.0 if iu is not None else -1.0 for iu, _ in pairs])
        self._gu_out = np.array([nb + k for k, (iu, _) in enumerate(pairs) if iu is not None], dtype=np.int64)
        self._gu_row = np.array([iu for iu, _ in pairs if iu is not None], dtype=np.int64)
        self._gl_out = np.array([nb + k for k, (_, il) in enumerate(pairs) if il is not None], dtype=np.int64)
        self._gl_row = np.array([il for _, il in pairs if il is not None], dtype=np.int64)
        self._bu_out = np.array([k for k, _, _ in self._bu], dtype=np.int64)
        self._bu_row = np.array([i for _, i, _ in self._bu], dtype=np.int64)
        self._bu_scale = np.array([c for _, _, c in self._bu])
        self._bl_out = np.array([k for k, _, _ in self._bl], dtype=np.int64)
        self._bl_row = np.array([i for _, i, _ in self._bl], dtype=np.int64)
        self._bl_scale = np.array([c for _, _, c in self._bl])
        self._rows_per_solve(pairs)

    def _rows_per_solve(self, pairs: list[tuple[int | None, int | None]]) -> None:
        """The inequality rows whose condensed coefficients a solve computes: the primary row
        of each general row and the partner rows that are not its exact negative. The bound
        rows need only their right-hand side, and a partner that is the primary's negative
        for every parameter (CVXPY's ``e <= b``, ``-e <= b``; checked exactly on the
        parameter map) has its row and 2-norm: 300 of the angular layer's 503 rows, 250 of
        the velocity layer's 403."""
        exact = _exact_negatives(self.qp, [(iu, il) for iu, il in pairs if iu is not None and il is not None])
        extra: list[int] = []
        scale_of: dict[int, int] = {}  # inequality row -> its 2-norm's index among the computed rows
        for k, (iu, il) in enumerate(pairs):
            prim, partner = (iu, il) if iu is not None else (il, None)
            assert prim is not None, "every pair has a row"
            scale_of[prim] = k
            if partner is not None:
                if (prim, partner) in exact:
                    scale_of[partner] = k
                else:
                    scale_of[partner] = len(pairs) + len(extra)
                    extra.append(partner)
        rows = np.concatenate([self._prim, np.array(extra, dtype=np.int64)])
        self.G_s_rows = _Block(self.qp, self.qp.n_eq + rows, self.s)
        self.G_r_rows = _Block(self.qp, self.qp.n_eq + rows, self.r)
        self._gu_scale = np.array([scale_of[int(i)] for i in self._gu_row], dtype=np.int64)
        self._gl_scale = np.array([scale_of[int(i)] for i in self._gl_row], dtype=np.int64)

    def at(self, data: QPData) -> DenseQP:
        """The condensed QP for ``data`` in DAQP's form (bounded variables first)."""
        m_s, M_s = self._eliminate(data)
        s, n, ne = self.s, self.qp.n, self.qp.n_eq
        A = data.A_data
        m = np.zeros(n)
        m[s] = m_s
        H, f = self._objective(data, m, m_s, M_s)
        g = data.b[ne:] - self.G_s.at(A) @ m_s  # every row's right-hand side (bounds, dropped rows)
        GM = np.asarray(self.G_s_rows.at(A) @ M_s) + self.G_r_rows.dense(A)  # _rows_per_solve
        # rows scaled to unit 2-norm (DAQP's rows are normalized): the row sums of squares by
        # einsum cost 11 us on 503 x 53 against 38 us for the largest |entry| (profiled)
        scale = np.sqrt(np.einsum("ij,ij->i", GM, GM))
        scale[scale == 0.0] = 1.0
        n_prim = len(self._prim)
        rows = GM[:n_prim] if self._identity else GM[:n_prim][:, self.order]
        A_out = (self._prim_sign / scale[:n_prim])[:, None] * rows
        bu = np.full(self.n_out, INF)
        bl = np.full(self.n_out, -INF)
        bu[self._bu_out] = g[self._bu_row] * self._bu_scale
        bl[self._bl_out] = g[self._bl_row] * self._bl_scale
        bu[self._gu_out] = g[self._gu_row] / scale[self._gu_scale]
        bl[self._gl_out] = -g[self._gl_row] / scale[self._gl_scale]
        self._M_s = M_s
        if not self._identity:
            H, f = H[np.ix_(self.order, self.order)], f[self.order]
        return DenseQP(np.ascontiguousarray(H), f, np.ascontiguousarray(A_out), bu, bl, m, g[self.dropped])

    def _objective(self, data: QPData, m: np.ndarray, m_s: np.ndarray, M_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``H = M'PM`` and ``f = M'(Pm + q)`` with ``M = [M_s; I]`` (rows s, r).

        With a constant ``P`` that couples no state to an input (``P[s, r] = 0``: every AM layer
        and joint QP) only the states with a cost enter: ``H = M_c' P_cc M_c + P_rr`` on the
        rows ``c`` of ``M_s`` where ``P`` has entries (151 of 204 in the angular layer, 102 of
        153 in the velocity layer), ``f = M_c' P_cc m_c + M_s' q_s + q_r``.
        """
        s, r = self.s, self.r
        split = self._P_split(data)
        if split is not None:
            c, P_cc, P_rr = split
            M_c = M_s[c]
            H = M_c.T @ (P_cc @ M_c) + P_rr
            f = M_c.T @ (P_cc @ m_s[c]) + M_s.T @ data.q[s] + data.q[r]
        else:
            P, P_s, P_r = self._P_blocks(data)
            PM = np.asarray(P_s @ M_s) + P_r  # (n, n_y)
            H = M_s.T @ PM[s] + PM[r]
            v = P @ m + data.q
            f = M_s.T @ v[s] + v[r]
        return 0.5 * (H + H.T), f

    def _P_split(self, data: QPData) -> tuple[np.ndarray, sp.csr_matrix, np.ndarray] | None:
        """(c, P_cc, P_rr) of :meth:`_objective` when ``P`` is constant and ``P[s, r] = 0``
        (computed once), else None."""
        if not self.qp.P_constant:
            return None
        if not hasattr(self, "_split"):
            P = self._P_blocks(data)[0]
            P_ss = sp.csr_matrix(P[self.s][:, self.s])
            P_ss.eliminate_zeros()  # the pattern keeps CVXPY's explicit zeros; P is constant
            split = None
            if sp.csr_matrix(P[self.s][:, self.r]).count_nonzero() == 0:
                c = np.flatnonzero(np.diff(P_ss.indptr) > 0)
                split = (c, sp.csr_matrix(P_ss[c][:, c]), P[self.r][:, self.r].toarray())
            self._split = split
        return self._split

    def _P_blocks(self, data: QPData) -> tuple[sp.csr_matrix, sp.csr_matrix, np.ndarray]:
        """``P``, its state columns ``P[:, s]`` (sparse) and input columns ``P[:, r]`` (dense);
        computed once when ``P`` is constant."""
        if self.qp.P_constant and hasattr(self, "_P_const"):
            return self._P_const
        P = sp.csr_matrix(self.qp.matrices(data)[0])
        blocks = (P, sp.csr_matrix(P[:, self.s]), P[:, self.r].toarray())
        if self.qp.P_constant:
            self._P_const = blocks
        return blocks

    def recover(self, y_perm: np.ndarray, dense: DenseQP) -> np.ndarray:
        """``z``: ``z_r = y``, ``z_s = m_s + M_s y``."""
        if self._identity:
            y = y_perm
        else:
            y = np.empty_like(y_perm)
            y[self.order] = y_perm
        z = dense.m.copy()
        z[self.r] = y
        z[self.s] += self._M_s @ y
        return z


def _pairs(GM_a: np.ndarray, GM_b: np.ndarray, rows: list[int]) -> list[tuple[int | None, int | None]]:
    """(upper, lower) row pairs that are negatives of each other up to a positive factor at
    both sample parameters; unpaired rows stay one-sided."""
    groups: dict[bytes, dict[str, list[int]]] = {}
    for i in rows:
        keys, sign = [], None
        for GM in (GM_a, GM_b):
            a = GM[i] / max(float(np.max(np.abs(GM[i]))), 1e-300)
            nzi = np.flatnonzero(np.abs(a) > 1e-12)
            first = a[nzi[0]] if len(nzi) else 1.0
            sign = sign or ("u" if first > 0 else "l")
            keys.append((np.round(a * np.sign(first), 9) + 0.0).tobytes())
        groups.setdefault(b"|".join(keys), {"u": [], "l": []})[sign].append(i)  # type: ignore[index]
    out: list[tuple[int | None, int | None]] = []
    for g in groups.values():
        ups, los = g["u"], g["l"]
        for k in range(max(len(ups), len(los))):
            out.append((ups[k] if k < len(ups) else None, los[k] if k < len(los) else None))
    return out


def _exact_negatives(qp: AffineQPData, pairs: list[tuple[int, int]]) -> set[tuple[int, int]]:
    """The (upper, lower) inequality-row pairs whose rows of ``A`` are negatives of each other
    for every parameter vector: the same columns, and the constant part and the parameter
    map of every entry negated (exact comparisons on the affine map, no sampling)."""
    if not pairs:
        return set()
    pos = qp.A_pattern.copy()
    pos.data = np.arange(1, pos.nnz + 1, dtype=float)  # positions + 1: never an explicit zero
    by_row = sp.csr_matrix(pos)
    by_row.sort_indices()
    GA = sp.csr_matrix(qp.GA)

    def entries(i: int) -> tuple[np.ndarray, np.ndarray]:
        k = qp.n_eq + i
        lo, hi = by_row.indptr[k], by_row.indptr[k + 1]
        return by_row.indices[lo:hi], by_row.data[lo:hi].astype(np.int64) - 1

    out = set()
    for iu, il in pairs:
        (cu, pu), (cl, pl) = entries(iu), entries(il)
        if np.array_equal(cu, cl) and np.array_equal(qp.A0[pl], -qp.A0[pu]) and (GA[pl] + GA[pu]).count_nonzero() == 0:
            out.add((iu, il))
    return out
