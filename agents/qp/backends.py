"""QP backends behind one interface: ``solve(data: QPData) -> BackendResult``.

* :class:`ClarabelBackend` (the reference): one persistent ``clarabel.DefaultSolver``, per
  solve ``update(P=, q=, A=, b=)`` on the fixed patterns (``presolve_enable = False``, explicit
  zeros kept), then ``solve()``. A failed solve after an update is retried once on a freshly
  built solver (an updated solver keeps the first problem's equilibration).
* :class:`PiqpBackend`: persistent ``piqp.SparseSolver`` (``update`` of the changing data).
* :class:`DenseBackend`: the QP *condensed*: the equality rows are eliminated (the states, if
  named, else a null-space basis), the remaining variables (inputs and slacks) go to DAQP, a
  dense active-set solver: with constant matrices its workspace persists so every solve starts
  from the previous active set (warm start); with matrices that change per solve each solve is
  a one-shot cold solve without the redundant rows. See :mod:`agents.qp.condense` and
  :mod:`agents.qp.presolve`.

Every backend returns ``z`` in the variable order of the conic program (:mod:`agents.qp.data`),
its own time (data handling, condensing, checks, and the solver) [s], and the part of it inside
the solver library's own calls (``native_time_s``: compiled code, set-up/update + solve) [s].
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from agents.qp.condense import INF, Condensed
from agents.qp.data import AffineQPData, QPData
from agents.qp.parametric import ParametricCondensed, StateMapFactory
from agents.qp.penalty import FixedSlacks, penalty_slacks
from agents.qp.presolve import RowPresolve

#: Backend names accepted by :func:`make_backend`.
BACKENDS = ("clarabel", "piqp", "dense")

#: The solver settings of the MPC configs: a backend, or a chain ``first+fallback`` (the
#: fallback solves when the first backend fails; Clarabel is the reference).
CHAINS = ("clarabel", "piqp", "dense", "dense+clarabel", "piqp+clarabel")


def parse_chain(name: str) -> tuple[str, ...]:
    """``"dense+clarabel"`` -> ``("dense", "clarabel")`` (each part a :data:`BACKENDS` name)."""
    parts = tuple(name.split("+"))
    bad = [b for b in parts if b not in BACKENDS]
    if bad or not name:
        raise ValueError(f"unknown QP backend(s) {bad or [name]} in {name!r}; choose from {BACKENDS}")
    return parts


@dataclass
class BackendResult:
    """One backend solve: primal ``z`` (n,) or None, status, iterations, the backend's time [s]
    and the part of it inside the solver library's calls (``native_time_s``) [s]."""

    z: np.ndarray | None
    ok: bool
    status: str
    iterations: int
    solver_time_s: float
    retried: bool = False
    native_time_s: float = 0.0


def _import_solver(module: str, install: str) -> Any:
    """Import a backend's solver module, or raise an ImportError that says how to install it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ImportError(
            f"the {module!r} QP backend needs the Python package {module!r}, which is not installed: {install} "
            "(or choose another backend in the agent config, e.g. clarabel)"
        ) from exc


def _floats(values: np.ndarray) -> list[float]:
    """``values`` as a list of Python floats (exact: float64 -> float)."""
    return np.asarray(values, dtype=float).tolist()


class ClarabelBackend:
    """Persistent Clarabel (the reference). ``settings``: attribute overrides, e.g. max_iter."""

    name = "clarabel"

    def __init__(self, qp: AffineQPData, settings: dict | None = None) -> None:
        import clarabel  # noqa: PLC0415 - each solver loads only with its backend

        self._clarabel = clarabel
        self.qp = qp
        self.settings = clarabel.DefaultSettings()
        self.settings.verbose = False
        self.settings.presolve_enable = False  # data updates need the rows kept
        self.settings.input_sparse_dropzeros = False  # and the explicit zeros of the patterns
        for key, val in (settings or {}).items():
            setattr(self.settings, key, val)
        self.cones = [clarabel.ZeroConeT(qp.n_eq), clarabel.NonnegativeConeT(qp.n_ineq)]
        self._ok = {clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved}
        self._solver: Any = None  # a clarabel.DefaultSolver (untyped), built on the first solve
        self._P_data: np.ndarray | None = None
        #: solves retried on a rebuilt solver, and how many of those then succeeded
        self.retries = self.retry_successes = 0

    def _build(self, data: QPData) -> float:
        """A new solver for ``data``; returns the time inside Clarabel's constructor [s] (the
        pattern copies before it are ours, not the library's)."""
        P = self.qp.P_pattern.copy()
        P.data = np.array(data.P_data, float)
        A = self.qp.A_pattern.copy()
        A.data = np.array(data.A_data, float)
        t_lib = time.perf_counter()
        self._solver = self._clarabel.DefaultSolver(P, data.q, A, data.b, self.cones, self.settings)
        native = time.perf_counter() - t_lib
        self._P_data = data.P_data
        return native

    def _attempt(self, data: QPData) -> BackendResult:
        t0 = time.perf_counter()
        native = 0.0
        try:
            if self._solver is None:
                native += self._build(data)
            else:
                # as lists: the binding converts a list about twice as fast as an ndarray
                # (a layer QP's update 0.55 -> 0.27 ms CPU); the same float64 values
                kw = {"q": _floats(data.q), "b": _floats(data.b)}
                if not self.qp.A_constant:
                    kw["A"] = _floats(data.A_data)
                if self._P_data is not data.P_data and (
                    self._P_data is None or not np.array_equal(self._P_data, data.P_data)
                ):
                    kw["P"] = _floats(data.P_data)
                    self._P_data = data.P_data
                t_lib = time.perf_counter()
                self._solver.update(**kw)
                native += time.perf_counter() - t_lib
            t_lib = time.perf_counter()
            sol = self._solver.solve()
            native += time.perf_counter() - t_lib
        except Exception as exc:  # noqa: BLE001 - a Clarabel panic: rebuild next time, never raise
            self._solver = None
            return BackendResult(None, False, f"error: {exc}", 0, time.perf_counter() - t0, native_time_s=native)
        z = np.asarray(sol.x, float)
        ok = sol.status in self._ok and bool(np.all(np.isfinite(z)))
        return BackendResult(
            z if ok else None,
            ok,
            str(sol.status),
            int(sol.iterations),
            time.perf_counter() - t0,
            native_time_s=native,
        )

    def solve(self, data: QPData) -> BackendResult:
        fresh = self._solver is None
        res = self._attempt(data)
        if res.ok or fresh:
            return res
        self.retries += 1
        self._solver = None  # new equilibration for the current data
        retry = self._attempt(data)
        retry.iterations += res.iterations
        retry.solver_time_s += res.solver_time_s
        retry.native_time_s += res.native_time_s
        retry.retried = True
        self.retry_successes += int(retry.ok)
        return retry


class PiqpBackend:
    """Persistent ``piqp.SparseSolver``: ``A_eq z = b_eq``, ``G z <= h``."""

    name = "piqp"

    def __init__(self, qp: AffineQPData) -> None:
        self._piqp = _import_solver("piqp", 'pip install "av-mpc[solvers]"')
        self.qp = qp
        self._solver: Any = None  # a piqp.SparseSolver (untyped), built on the first solve

    def _split(self, data: QPData):
        P, A = self.qp.matrices(data)
        A = A.tocsr()
        ne = self.qp.n_eq
        return sp.triu(P, format="csc"), sp.csc_matrix(A[:ne]), sp.csc_matrix(A[ne:])

    def solve(self, data: QPData) -> BackendResult:
        t0 = time.perf_counter()
        ne = self.qp.n_eq
        t_lib = t0
        try:
            if self._solver is None or not (self.qp.A_constant and self.qp.P_constant):
                P, A_eq, G = self._split(data)
                t_lib = time.perf_counter()
                if self._solver is None:
                    self._solver = self._piqp.SparseSolver()
                    self._solver.settings.verbose = False
                    self._solver.setup(P, data.q, A_eq, data.b[:ne], G, None, data.b[ne:])
                else:
                    self._solver.update(P=P, c=data.q, A=A_eq, b=data.b[:ne], G=G, h_u=data.b[ne:])
            else:
                self._solver.update(c=data.q, b=data.b[:ne], h_u=data.b[ne:])
            status = self._solver.solve()
            native = time.perf_counter() - t_lib  # set-up / update and solve
        except Exception as exc:  # noqa: BLE001 - a solver error is a failed solve
            self._solver = None
            return BackendResult(None, False, f"error: {exc}", 0, time.perf_counter() - t0)
        ok = status == self._piqp.PIQP_SOLVED
        z = np.array(self._solver.result.x) if ok else None
        iters = int(self._solver.result.info.iter)
        return BackendResult(z, ok, str(status), iters, time.perf_counter() - t0, native_time_s=native)


def one_blas_thread() -> None:
    """Limit BLAS to one thread in this process (``threadpoolctl``, a dependency).

    Why: condensing a QP with parameter-dependent matrices costs a few dense products of
    size ~100 x 250 per solve; OpenBLAS runs these multithreaded, which on a shared 2-core
    machine made them 5-30x slower than one thread (measured: the joint SCP step 858 ms vs
    91 ms). One thread is also what the evaluation's one-episode-per-process workers want.
    """
    from threadpoolctl import threadpool_limits  # noqa: PLC0415 - only the dense backend needs it

    threadpool_limits(1, user_api="blas")


#: Our defaults for DAQP (see :attr:`DenseBackend.settings`).
DAQP_SETTINGS = {"primal_tol": 1e-9}


class DenseBackend:
    """The condensed QP (:class:`agents.qp.condense.Condensed`) solved by DAQP: a persistent
    workspace warm-started from the previous active set while H and the rows are constant (the
    speed-shaping MPC); when they change per solve (the AM layers and the joint SCP) a one-shot
    solve from an empty active set, without the rows the variables' bounds make redundant
    (:mod:`agents.qp.presolve`), and where the penalty slacks are many (``per_step``,
    ``per_block``) first with them fixed at 0 (:mod:`agents.qp.penalty`, exact: checked per
    solve). Measured on the AM layer QPs of `am-mpc` with ``per_family`` slacks (singular H in
    the slack columns), each against a fresh Clarabel solve of the same data:
    along a stop-line episode (seed 0, 400 steps) cold start took half the DAQP iterations
    (26196 for 2641 QPs against 51269 for 2678 warm) with as few answers above Clarabel's
    optimum by more than 1e-6 relative (3, at most 3e-5, against 5, at most 2e-5); along a
    sequence with larger changes between consecutive QPs (the same episode advanced two env
    steps per decision) warm-started DAQP reported optimal up to 3e-4 above the optimum on 23
    of 808 QPs, cold on 3 (at most 2e-6).

    A solution is accepted only if DAQP reports optimal (exit flag 1; its primal tolerance
    holds for the condensed rows, which are the QP's inequality rows) and the rows the
    condensing dropped (no variable left) hold within ``feas_tol``; with a parametric
    structure the recovered ``z`` is checked against the whole QP. Otherwise the solve fails and a
    :class:`agents.qp.problem.ParametricQP` chain moves on to its next backend.

    :param eliminate: column indices of ``z`` to eliminate through the equality rows (the
        states), or None for a null-space basis.
    :param state_map: for matrices that change per solve, an optional factory of the states
        as a function of the inputs (:mod:`agents.qp.parametric`), used in place of a sparse LU.
    """

    name = "dense"

    def __init__(
        self,
        qp: AffineQPData,
        eliminate: np.ndarray | None = None,
        feas_tol: float = 1e-5,
        settings: dict | None = None,
        state_map: StateMapFactory | None = None,
    ) -> None:
        self._daqp = _import_solver("daqp", 'pip install daqp')
        self.qp = qp
        self.condensed: Condensed | ParametricCondensed = Condensed(qp, eliminate)
        if not self.condensed.constant:
            one_blas_thread()
        if not self.condensed.constant and eliminate is not None:
            try:  # matrices that change per solve: the structure is still classified once
                self.condensed = ParametricCondensed(qp, eliminate, state_map=state_map)
            except (ValueError, RuntimeError):  # singular state block: recompute all per solve
                pass
        self.feas_tol = feas_tol
        #: DAQP settings, applied at set-up. primal_tol 1e-9 (DAQP's default 1e-6): with 1e-6
        #: the speed-shaping optimum at N = 100 differed from Clarabel's by up to 4e-6 in
        #: relative cost on 8 of 306 recorded instances, with 1e-9 on none, at the same speed.
        self.settings = {**DAQP_SETTINGS, **(settings or {})}
        self._model: Any = None  # a daqp.Model (untyped), built by _setup
        self._presolve = RowPresolve()  # the rows a solve can leave out (parametric structure)
        self._presolve_fixed = RowPresolve()  # ... of the QP with its penalty slacks fixed at 0
        #: parametric QPs: try the QP with its penalty slacks fixed at 0 first (agents.qp.penalty)
        self.fix_slacks = True
        self.slacks_fixed = 0  # solves answered with the penalty slacks fixed at 0
        self._slacks_were_needed = False  # the last full solve had a penalty slack above 0

    def _setup(self, dense) -> None:
        """A new DAQP workspace for the structure of ``dense`` (bounds free: the first
        :meth:`solve` sets them, so an infeasible first instance cannot spoil the set-up)."""
        self._model = self._daqp.Model()
        self._model.settings = {**self._model.settings, **self.settings}
        n_b = len(dense.bu)
        flag, _ = self._model.setup(dense.H, dense.f, dense.A, np.full(n_b, INF), np.full(n_b, -INF))
        if flag < 0:
            self._model = None
            raise RuntimeError(f"daqp setup exit flag {flag}")
        self._cold = np.zeros(n_b, dtype=np.int32)

    def solve(self, data: QPData) -> BackendResult:
        t0 = time.perf_counter()
        c = self.condensed
        iters = 0
        native = 0.0
        try:
            dense = c.at(data)
            if c.constant:  # warm start: the active set of the last solve is kept
                t_lib = time.perf_counter()
                if self._model is None:
                    self._setup(dense)
                assert self._model is not None
                flag = self._model.update(f=dense.f, bupper=dense.bu, blower=dense.bl)
                if flag < 0:
                    raise RuntimeError(f"daqp update exit flag {flag} (bounds cross: infeasible)")
                y, _, flag, info = self._model.solve()
                native = time.perf_counter() - t_lib  # (set-up,) update and solve
            else:  # new H and rows: a fresh solve from an empty active set (class docstring)
                y, flag, info, native = self._solve_cold(dense)
            iters = int(info.get("iterations", 0))
            if flag != 1:
                raise RuntimeError(f"daqp exit flag {flag}")
        except Exception as exc:  # noqa: BLE001 - a solver error is a failed solve
            self._reset()
            return BackendResult(None, False, f"error: {exc}", iters, time.perf_counter() - t0, native_time_s=native)
        z = c.recover(np.asarray(y, float), dense)
        if not np.all(np.isfinite(z)):
            viol = np.inf
        elif c.constant:  # exact condensing: only the rows without a variable are unchecked
            viol = max(0.0, -float(np.min(dense.dropped_rhs, initial=0.0)))
        else:
            viol = self.qp.violation(z, data)
        dt = time.perf_counter() - t0
        if not viol <= self.feas_tol:
            self._reset()
            return BackendResult(None, False, f"daqp solution violates the QP by {viol:.1e}", iters, dt,
                                 native_time_s=native)
        return BackendResult(z, True, "optimal", iters, dt, native_time_s=native)

    def _solve_cold(self, dense) -> tuple[Any, int, dict, float]:
        """DAQP's one-shot solve of ``dense`` without the rows its bounds make redundant
        (:class:`agents.qp.presolve.RowPresolve`), first with its penalty slacks fixed at 0
        (:mod:`agents.qp.penalty`: the full QP only when that answer is not its optimum);
        returns (y, exit flag, info, seconds inside DAQP). With H and the rows new every
        solve a persistent workspace saves nothing (its update re-factors; measured no faster
        than the one-shot call), and the number of rows kept changes per solve."""
        iterations, native = 0, 0.0
        fixed = FixedSlacks.of(dense) if self.fix_slacks and not self._slacks_were_needed else None
        if fixed is not None:
            y, flag, info, keep, native = self._one_shot(fixed.reduced, self._presolve_fixed)
            iterations = int(info.get("iterations", 0))
            if flag == 1:
                lam_rows = np.zeros(dense.A.shape[0])
                lam_rows[keep] = np.asarray(info["lam"])[len(fixed.kept):]
                if fixed.optimal(dense, lam_rows):
                    self.slacks_fixed += 1
                    return fixed.expand(np.asarray(y, float)), flag, info, native
        y, flag, info, _, t_full = self._one_shot(dense, self._presolve)
        info = {**info, "iterations": int(info.get("iterations", 0)) + iterations}
        # Slacks that were needed tend to be needed in the next solve too (the same conflict):
        # then the full QP comes first, until an answer has every penalty slack at 0 again.
        # Only the order of the attempts depends on it, never the answer.
        slacks = fixed.columns if fixed is not None else penalty_slacks(dense) if self.fix_slacks else None
        self._slacks_were_needed = bool(flag == 1 and slacks is not None and np.any(np.asarray(y)[slacks] > 1e-12))
        return y, flag, info, native + t_full

    def _one_shot(self, dense, presolve: RowPresolve) -> tuple[Any, int, dict, np.ndarray, float]:
        """DAQP's one-shot solve of ``dense`` without the rows ``presolve`` finds redundant;
        returns (y, exit flag, info, the indices of the general rows it kept, seconds in DAQP)."""
        keep = presolve.needed(dense)
        nb = len(dense.bu) - dense.A.shape[0]
        A = np.ascontiguousarray(dense.A[keep])
        bu = np.concatenate([dense.bu[:nb], dense.bu[nb:][keep]])
        bl = np.concatenate([dense.bl[:nb], dense.bl[nb:][keep]])
        t_lib = time.perf_counter()
        y, _, flag, info = self._daqp.solve(dense.H, dense.f, A, bu, bl, np.zeros(len(bu), dtype=np.int32),
                                            **self.settings)
        return y, flag, info, keep, time.perf_counter() - t_lib

    def _reset(self) -> None:
        """After a failure the next solve starts from an empty active set (no stale warm start)."""
        if self._model is not None:
            try:
                self._model.update(sense=self._cold)
            except Exception:  # noqa: BLE001 - then rebuild the workspace
                self._model = None


def make_backend(
    name: str,
    qp: AffineQPData,
    eliminate: np.ndarray | None = None,
    settings: dict | None = None,
    state_map: StateMapFactory | None = None,
):
    """A backend by name (:data:`BACKENDS`); ``settings``: per backend name, overrides of its
    solver settings (e.g. ``{"clarabel": {"max_iter": 50}, "dense": {"iter_limit": 500}}``)."""
    own = (settings or {}).get(name)
    if name == "clarabel":
        return ClarabelBackend(qp, own)
    if name == "piqp":
        return PiqpBackend(qp)
    if name == "dense":
        return DenseBackend(qp, eliminate, settings=own, state_map=state_map)
    raise ValueError(f"unknown QP backend {name!r}; choose one of {BACKENDS}")
