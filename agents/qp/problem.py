"""A parametric QP built once from a DPP CVXPY problem, solved by a chain of backends.

The formulation stays in CVXPY (and reads like the papers); :class:`ParametricQP` extracts its
affine parameter-to-data map once (:class:`agents.qp.data.AffineQPData`) and solves it for new
parameter values with the first backend of ``chain`` that succeeds, e.g. ``("dense",
"clarabel")``: the condensed dense QP, and Clarabel (the reference) when that fails. Every
attempt and fallback is counted in :attr:`ParametricQP.stats`.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np

from agents.qp.backends import BACKENDS, BackendResult, make_backend
from agents.qp.data import AffineQPData
from agents.qp.parametric import StateMapFactory


@dataclass
class QPSolution:
    """One solve. ``values``: the requested variables by name (empty when not ``ok``).

    ``objective``: the CVXPY objective at the solution (``inf`` on failure). ``backend``: the
    backend whose solution this is; ``fallbacks``: backends of the chain that failed first.
    ``solver_time_s``: time inside the backends (all attempts) [s]; ``native_time_s``: the part
    of it inside the solver libraries' own calls (:class:`agents.qp.backends.BackendResult`) [s];
    ``time_s``: the whole solve including the parameter map [s].
    """

    ok: bool
    status: str
    objective: float
    values: dict[str, np.ndarray]
    backend: str
    fallbacks: int
    iterations: int
    solver_time_s: float
    time_s: float
    retried: bool = False
    z: np.ndarray | None = None
    native_time_s: float = 0.0


@dataclass
class BackendStats:
    """Counts of one backend in a chain."""

    attempts: int = 0
    failures: int = 0
    time_s: float = 0.0


@dataclass
class ChainStats:
    """Counts of a :class:`ParametricQP`: solves, failures (every backend failed), fallbacks
    (a later backend solved after an earlier one failed), per backend."""

    solves: int = 0
    failures: int = 0
    fallbacks: int = 0
    backends: dict[str, BackendStats] = field(default_factory=dict)


class ParametricQP:
    """``problem`` (DPP) as a persistent parametric QP.

    :param problem: the CVXPY problem, built once.
    :param params: its parameters, in the order of the vector ``p`` (see :meth:`solve`).
    :param outputs: the variables to return, by name.
    :param chain: backend names (:data:`agents.qp.backends.BACKENDS`), tried in order.
    :param states: variables the dense backend eliminates through the equality rows (the
        states of the dynamics; CVXPY's auxiliary variables are eliminated with them); empty,
        or not exactly as many columns as equality rows: a null-space basis.
    :param settings: solver setting overrides per backend name, e.g.
        ``{"clarabel": {"max_iter": 50}}`` (:func:`agents.qp.backends.make_backend`).
    :param state_map: the dense backend's optional shortcut for the elimination when the
        matrices change per solve (:mod:`agents.qp.parametric`); checked once, never trusted.
    :param data: the affine map of this same ``problem`` and ``params``, extracted earlier
        (it is immutable; the backends and their warm starts are always new).
    """

    def __init__(
        self,
        problem: cp.Problem,
        params: Sequence[cp.Parameter],
        outputs: Mapping[str, cp.Variable],
        chain: Sequence[str] = ("clarabel",),
        states: Sequence[cp.Variable] = (),
        settings: dict | None = None,
        state_map: StateMapFactory | None = None,
        data: AffineQPData | None = None,
    ) -> None:
        if not chain:
            raise ValueError("the backend chain is empty")
        for name in chain:
            if name not in BACKENDS:
                raise ValueError(f"unknown QP backend {name!r}; choose from {BACKENDS}")
        self.problem = problem
        self.data = AffineQPData(problem, params) if data is None else data
        self.outputs = dict(outputs)
        eliminate = None
        if states:  # the states and CVXPY's auxiliary variables (defined by equality rows)
            aux = self.data.auxiliary_columns(problem.variables())
            eliminate = np.concatenate([self.data.columns(v) for v in states] + [aux])
        self.chain = tuple(chain)
        self.backends = [make_backend(name, self.data, eliminate, settings, state_map) for name in self.chain]
        self.stats = ChainStats(backends={name: BackendStats() for name in self.chain})

    def pack(self, values: Mapping[Any, object] | None = None) -> np.ndarray:
        """The parameter vector from ``values`` (keyed by parameter or parameter id; missing
        parameters: their ``.value``)."""
        return self.data.pack(values)

    def solve(self, p: np.ndarray | Mapping[Any, object] | None = None) -> QPSolution:
        """Solve for parameter vector ``p`` (or a parameter (or id) -> value mapping, or None: the
        parameters' ``.value``). Never raises on a solver failure (``ok`` False)."""
        t0 = time.perf_counter()
        p_vec = p if isinstance(p, np.ndarray) else self.pack(p)
        self.stats.solves += 1
        if not np.all(np.isfinite(p_vec)):
            self.stats.failures += 1
            return QPSolution(
                False,
                "non-finite parameters",
                np.inf,
                {},
                "",
                0,
                0,
                0.0,
                time.perf_counter() - t0,
            )
        data = self.data.at(p_vec)
        solver_time, native_time, iters, res = (
            0.0,
            0.0,
            0,
            BackendResult(None, False, "not solved", 0, 0.0),
        )
        for k, (name, backend) in enumerate(zip(self.chain, self.backends)):
            res = backend.solve(data)
            st = self.stats.backends[name]
            st.attempts += 1
            st.time_s += res.solver_time_s
            solver_time += res.solver_time_s
            native_time += res.native_time_s
            iters += res.iterations
            if res.ok and res.z is not None:
                self.stats.fallbacks += int(k > 0)
                z = res.z
                values = {n: self.data.value(z, v) for n, v in self.outputs.items()}
                obj = self.data.objective(z, data)
                return QPSolution(
                    True,
                    res.status,
                    obj,
                    values,
                    name,
                    k,
                    iters,
                    solver_time,
                    time.perf_counter() - t0,
                    res.retried,
                    z,
                    native_time,
                )
            st.failures += 1
        self.stats.failures += 1
        return QPSolution(
            False,
            res.status,
            np.inf,
            {},
            self.chain[-1],
            len(self.chain),
            iters,
            solver_time,
            time.perf_counter() - t0,
            native_time_s=native_time,
        )


class CvxpyQP:
    """The reference path with :class:`ParametricQP`'s interface: set the parameters'
    ``.value`` and call ``problem.solve(solver=CLARABEL)`` (DPP cache; slower, for checks).

    :param settings: keyword arguments of ``problem.solve`` (Clarabel settings).
    """

    def __init__(
        self, problem: cp.Problem, params: Sequence[cp.Parameter], outputs: Mapping[str, cp.Variable], **settings
    ) -> None:
        self.problem = problem
        self.params = list(params)
        self.outputs = dict(outputs)
        self.settings = settings
        self.stats = ChainStats(backends={"cvxpy": BackendStats()})

    def solve(self, values: Mapping | None = None) -> QPSolution:
        t0 = time.perf_counter()
        self.stats.solves += 1
        for p in self.params:
            v = _lookup(values or {}, p)
            if v is not None:
                p.value = v
        try:
            self.problem.solve(solver=cp.CLARABEL, **self.settings)
            ok = self.problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
            status = str(self.problem.status)
        except cp.SolverError as exc:
            ok, status = False, f"error: {exc}"
        dt = time.perf_counter() - t0
        if not ok:
            self.stats.failures += 1
            return QPSolution(False, status, np.inf, {}, "cvxpy", 0, 0, dt, dt)
        values_out = {n: np.asarray(v.value, float) for n, v in self.outputs.items()}
        iters = int(self.problem.solver_stats.num_iters or 0)
        return QPSolution(True, status, float(self.problem.value), values_out, "cvxpy", 0, iters, dt, dt)


def _lookup(values: Mapping, p: cp.Parameter):
    """``values[p]`` by parameter id or by the parameter itself; None if absent."""
    if p.id in values:
        return values[p.id]
    return values[p] if p in values else None
