"""One parametric-QP layer for the MPCs: a DPP CVXPY problem, its affine parameter-to-data
map extracted once (:mod:`agents.qp.data`), and backends behind one interface
(:mod:`agents.qp.backends`: Clarabel, the reference; PIQP; a condensed dense QP solved by
DAQP, :mod:`agents.qp.condense` and :mod:`agents.qp.parametric`, with :mod:`agents.qp.presolve`
dropping redundant rows and :mod:`agents.qp.penalty` fixing penalty slacks at 0 first), tried in a
chain with retry (:mod:`agents.qp.problem`)."""

from agents.qp.backends import BACKENDS, CHAINS, parse_chain
from agents.qp.data import AffineQPData, QPData
from agents.qp.problem import CvxpyQP, ParametricQP, QPSolution

__all__ = [
    "BACKENDS",
    "CHAINS",
    "AffineQPData", "CvxpyQP",
    "ParametricQP",
    "QPData",
    "QPSolution",
    "parse_chain",
]
