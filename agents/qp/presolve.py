"""Rows of a condensed QP that its simple bounds make redundant (an exact presolve).

In DAQP's form (:class:`agents.qp.condense.DenseQP`) every variable of the AM layers and the
joint SCP has simple bounds ``lb <= y <= ub`` (the slacks ``0 <= s``, unbounded above). Over
that box a general row ``bl_i <= a_i'y <= bu_i`` ranges over ``[min_box a_i'y, max_box a_i'y]``
(interval arithmetic: centre and radius of the finite columns, plus the sign of the entries
in the columns with an infinite bound). A row whose range lies inside its bounds cannot be
violated by any point the bounds allow, so dropping it changes neither the feasible set nor
the optimum, and DAQP never has to factor it in.

Measured on 1596 recorded AM layer QPs (53 variables, 250-300 general rows, ``per_family``
slacks): 42 % of the general rows are redundant (the stop-line rows when no stop line is
near, most road-edge and collision rows far from the plan); DAQP's one-shot solve went from
378 to 248 us (median) with the same objective value on every QP.
"""

from __future__ import annotations

import numpy as np

from agents.qp.condense import INF, DenseQP

#: A row is redundant only if its range over the box stays this far inside its bound
#: (relative to 1 + |bound|): round-off of the interval sums must not drop a row that binds.
MARGIN = 1e-9


class RowPresolve:
    """:meth:`needed` with what depends on the box only (the simple bounds, the same in every
    solve of a layer) computed once per box: the per-solve work is two mat-vecs and a few
    comparisons (~20 us at 53 x 300)."""

    def __init__(self) -> None:
        self._key: tuple[int, bytes, bytes] | None = None

    def _box(self, bu: np.ndarray, bl: np.ndarray, n: int) -> None:
        nb = len(bu)
        ub = np.full(n, np.inf)
        lb = np.full(n, -np.inf)
        ub[:nb] = np.where(bu >= INF, np.inf, bu)
        lb[:nb] = np.where(bl <= -INF, -np.inf, bl)
        finite = np.isfinite(ub) & np.isfinite(lb)
        ub_f, lb_f = np.where(finite, ub, 0.0), np.where(finite, lb, 0.0)
        self._centre, self._radius = 0.5 * (ub_f + lb_f), 0.5 * (ub_f - lb_f)
        others = np.flatnonzero(~finite)  # the slack columns: few
        hi, lo = ub[others], lb[others]
        self._others = others
        self._hi0, self._lo0 = np.where(np.isfinite(hi), hi, 0.0), np.where(np.isfinite(lo), lo, 0.0)
        self._finite_parts = bool(np.any(self._hi0) or np.any(self._lo0))
        self._cols_inf_hi, self._cols_inf_lo = np.flatnonzero(np.isinf(hi)), np.flatnonzero(np.isinf(lo))

    def needed(self, dense: DenseQP) -> np.ndarray:
        """Indices of the general rows of ``dense`` that some point of its box can violate."""
        A = dense.A
        n_rows, n = A.shape
        if n_rows == 0:
            return np.arange(0)
        nb = len(dense.bu) - n_rows
        key = (n, dense.bu[:nb].tobytes(), dense.bl[:nb].tobytes())
        if key != self._key:
            self._box(dense.bu[:nb], dense.bl[:nb], n)
            self._key = key
        mid = A @ self._centre
        spread = np.abs(A) @ self._radius
        top, bottom = mid + spread, mid - spread
        if len(self._others):
            a = A[:, self._others]
            if self._finite_parts:
                pos, neg = np.maximum(a, 0.0), np.minimum(a, 0.0)
                top += pos @ self._hi0 + neg @ self._lo0
                bottom += pos @ self._lo0 + neg @ self._hi0
            if len(self._cols_inf_hi):  # y_j unbounded above: a_ij > 0 lifts the top, < 0 the bottom
                a_hi = a[:, self._cols_inf_hi]
                top[a_hi.max(axis=1) > 0.0] = np.inf
                bottom[a_hi.min(axis=1) < 0.0] = -np.inf
            if len(self._cols_inf_lo):
                a_lo = a[:, self._cols_inf_lo]
                top[a_lo.min(axis=1) < 0.0] = np.inf
                bottom[a_lo.max(axis=1) > 0.0] = -np.inf
        gu, gl = dense.bu[nb:], dense.bl[nb:]
        upper_holds = (gu >= INF) | (top <= gu - MARGIN * (1.0 + np.abs(gu)))
        lower_holds = (gl <= -INF) | (bottom >= gl + MARGIN * (1.0 + np.abs(gl)))
        return np.flatnonzero(~(upper_holds & lower_holds))


def needed_rows(dense: DenseQP) -> np.ndarray:
    """Indices of the general rows of ``dense`` that some point of its box can violate (a
    one-off :class:`RowPresolve`)."""
    return RowPresolve().needed(dense)
