"""Penalty slacks of a condensed QP fixed at zero first (an exact reduction, checked per solve).

The AM layers and the joint SCP soften their collision, road and stop-line rows with slacks
``s >= 0`` that have no quadratic cost and a linear one, ``w s`` (the exact-penalty form of
the slack terms, :data:`agents.am_mpc.model.SLACK_TERMS`). In DAQP's form
(:class:`agents.qp.condense.DenseQP`) such a slack is a column ``j`` with ``H[j, :] = 0``,
bounds ``[0, inf)`` and ``f_j > 0``. Its zero rows make ``H`` singular, and on most solves every
slack is zero at the optimum anyway (on 1218 recorded ``per_family`` layer QPs DAQP took 37
iterations on average for the full QP, 22 with the slacks fixed at 0).

So a solve first fixes those columns at 0 and solves the smaller QP (``H`` there is the inputs'
block). Its answer ``y`` is the full QP's optimum with ``s = 0`` exactly when the KKT
conditions of the full QP hold at ``(y, 0)``: feasibility and stationarity in ``y`` hold by
construction, and for each fixed slack the multiplier of its bound ``s_j >= 0`` must have the
sign of an active lower bound, i.e. the reduced cost ``f_j + sum_i lam_i A_ij >= 0`` (DAQP's
multipliers: ``H y + f + A' lam = 0``, ``lam_i > 0`` at an upper bound, ``< 0`` at a lower one).
If the smaller QP is infeasible (a slack must be positive) or a reduced cost is negative (a
slack would pay for itself), the full QP is solved as before.

It pays where the slacks are many: on 264 recorded AM instances (dense backend, every layer
QP of each MPC step, interleaved per instance with the full-QP-only solve) the mean step took
0.43x the time with ``per_step`` slacks (150 of 200 variables; 82-86 % of the QPs answered by
the smaller QP), 0.97x with ``per_block`` (15 of 65) and 1.06x with ``per_family`` (2 of 53:
DAQP 24 % faster on the smaller QP, less than building it and the 10 % of solves that then
need the full QP), hence :data:`MIN_SHARE`. The same final plans and the same costs against
Clarabel in all three.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from agents.qp.condense import INF, DenseQP

#: a fixed slack is accepted if its reduced cost is at least -REDUCED_COST_TOL * f_j
REDUCED_COST_TOL = 1e-9
#: fix the slacks only when they are at least this share of the variables: below it the
#: smaller QP saves less than building it and the solves that need the full QP cost
#: (measured: ``per_step`` 150 of 200 variables, step 0.43x; ``per_block`` 15 of 65, 0.97x;
#: ``per_family`` 2 of 53, 1.06x, i.e. slower)
MIN_SHARE = 0.1


@dataclass(frozen=True)
class FixedSlacks:
    """The QP without the penalty slacks ``columns`` (fixed at 0): ``reduced`` and how to map
    its solution back."""

    columns: np.ndarray  # the fixed columns of the full QP
    kept: np.ndarray  # the other columns, in order (the reduced QP's variables)
    reduced: DenseQP

    @classmethod
    def of(cls, dense: DenseQP) -> FixedSlacks | None:
        """The reduction of ``dense``, or None if it has too few penalty slacks
        (:func:`penalty_slacks`)."""
        cand = penalty_slacks(dense)
        if cand is None:
            return None
        n = len(dense.f)
        kept, flat = _indices(n, cand.tobytes())
        k = len(kept)
        reduced = DenseQP(
            dense.H.ravel().take(flat).reshape(k, k),
            dense.f.take(kept),
            dense.A.take(kept, axis=1),
            np.concatenate([dense.bu.take(kept), dense.bu[n:]]),
            np.concatenate([dense.bl.take(kept), dense.bl[n:]]),
            dense.m,
            dense.dropped_rhs,
        )
        return cls(cand, kept, reduced)

    def optimal(self, dense: DenseQP, lam_rows: np.ndarray) -> bool:
        """Whether the reduced solution with the slacks at 0 is optimal for ``dense``, given
        the reduced QP's multipliers of its general rows (``lam_rows``, one per row of
        ``dense.A``; 0 for a row the solve left out)."""
        reduced_cost = dense.f[self.columns] + dense.A[:, self.columns].T @ lam_rows
        return bool(np.all(reduced_cost >= -REDUCED_COST_TOL * dense.f[self.columns]))

    def expand(self, y_reduced: np.ndarray) -> np.ndarray:
        """The full QP's variables: the reduced solution, the fixed slacks at 0."""
        y = np.zeros(len(self.kept) + len(self.columns))
        y[self.kept] = y_reduced
        return y


def penalty_slacks(dense: DenseQP) -> np.ndarray | None:
    """The penalty-slack columns of ``dense`` (no quadratic cost, bounds [0, inf), a positive
    linear cost), or None if they are fewer than :data:`MIN_SHARE` of the variables, or all of
    them, or a variable has no simple bound (every AM layer and joint QP has them all)."""
    n = len(dense.f)
    if len(dense.bu) - dense.A.shape[0] != n:
        return None
    cand = np.flatnonzero((dense.bl[:n] == 0.0) & (dense.bu[:n] >= INF) & (dense.f > 0.0))
    if len(cand) == 0:
        return None
    cand = cand[~(dense.H[cand] != 0.0).any(axis=1)]
    if len(cand) < MIN_SHARE * n or len(cand) == n:
        return None
    return cand


@lru_cache(maxsize=64)
def _indices(n: int, fixed: bytes) -> tuple[np.ndarray, np.ndarray]:
    """(kept columns, their flat indices in an n x n matrix) for the fixed columns ``fixed``
    (int64 bytes): the same few sets every solve of a layer, so computed once each."""
    keep = np.ones(n, bool)
    keep[np.frombuffer(fixed, dtype=np.int64)] = False
    kept = np.flatnonzero(keep)
    return kept, (kept[:, None] * n + kept[None, :]).ravel()
