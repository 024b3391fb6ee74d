"""The MPC of the speed-shaping paper (Sec. 3), as a CVXPY DPP problem built once (notes: docs/speed_shaping_mpc.md).

Model (eq. 2): triple integrator ``x = [d, v, a]`` with jerk input ``u``, zero-order hold with
the horizon step ``dt_h = horizon_s / n_steps`` (Table 1: 7 s / 30).

Decision variables: ``u[0..N-1]``, ``x[0..N]`` (tied by (2) and ``x[0] = x0``), slacks
``s_u[0..N-1]`` and ``s_a[1..N]`` (stored as ``s_a[0..N-1]`` for steps 1..N):

* ``multiple``: one slack per step (the proposed method);
* ``constant``: one slack shared by the whole horizon (eq. 18-19); its cost is (16) with every
  ``s[k]`` equal, i.e. ``N/2 Q_a s_a^2`` (the paper: "as with (16)");
* ``none``: "MPC without penalty", hard constraints (8)-(11) only.

State constraints are imposed on ``k = 1..N`` (``x[0]`` is the measurement and may already be
outside a band); jerk constraints on ``k = 0..N-1``.

Parameters (``cp.Parameter``, so the problem is DPP and canonicalized once): ``x0`` (3,),
``x_ref`` (3, N+1) = ``[d_t; v_t; a_t]``, ``d_bar`` (N,), ``v_bar`` (N,). They enter only the
linear cost term and the right-hand sides, so ``P`` and ``A`` of the QP are constant: the
``fast`` backend (:class:`agents.qp.ParametricQP`) updates a persistent solver with new ``q``,
``b`` only, and its condensed ``dense`` backend computes the state elimination (states ``x``
in terms of the jerk ``u`` and the slacks) once. ``cfg.solver`` names the backend or a chain
(``dense+clarabel``: Clarabel solves when the dense QP fails). The ``cvxpy`` backend calls
``problem.solve`` (DPP-cached) for checking.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from agents.qp import ParametricQP, parse_chain
from agents.qp.shared import FormulationCache
from agents.speed_shaping.config import SLACK_VARIANTS, MPCConfig


def triple_integrator(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold matrices of eq. (2): ``x[k+1] = Ad x[k] + Bd u[k]``, (3,3) and (3,)."""
    Ad = np.array([[1.0, dt, dt * dt / 2.0], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    Bd = np.array([dt**3 / 6.0, dt * dt / 2.0, dt])
    return Ad, Bd


@dataclass
class MPCSolution:
    """One solve. Arrays are None when ``ok`` is False.

    :param u: optimal jerk (N,) [m/s^3]. :param x: predicted states (3, N+1).
    :param s_a: acceleration slack (N,) or (1,). :param s_u: jerk slack (N,) or (1,).
    """

    ok: bool
    status: str
    u: np.ndarray | None
    x: np.ndarray | None
    s_a: np.ndarray | None
    s_u: np.ndarray | None
    objective: float
    solve_time_s: float


#: the formulation of each ``(MPCConfig, slack)`` built in this process (a few in any run)
_FORMULATIONS = FormulationCache(cap=16)
#: the attributes :meth:`SpeedShapingMPC._build` sets, shared by instances of one config
_SHARED_ATTRIBUTES = ("x0", "x_ref", "d_bar", "v_bar", "params", "u", "x", "s_a", "s_u", "constraints", "problem")


class SpeedShapingMPC:
    """The QP of Sec. 3.3 for one slack variant; build once, call :meth:`solve` every step."""

    def __init__(self, cfg: MPCConfig, slack: str = "multiple") -> None:
        if slack not in SLACK_VARIANTS:
            raise ValueError(f"slack must be one of {SLACK_VARIANTS}, got {slack!r}")
        self.cfg, self.slack = cfg, slack
        self.N, self.dt_h = cfg.n_steps, cfg.dt_h
        self.Ad, self.Bd = triple_integrator(self.dt_h)
        # The runner builds one agent per episode; the problem and its extracted QP map
        # (~1 s) are shared by the instances of one config (agents.qp.shared). This instance
        # writes its values into the shared Parameters only right before its own
        # ``problem.solve`` (:meth:`solve_cvxpy`); backends and warm starts are its own.
        shared = _FORMULATIONS.get((cfg, slack))
        if shared is None:
            self._build()
        else:
            self.__dict__.update(shared[0])
        self.backend_name = cfg.backend
        self._values: tuple[np.ndarray, ...] | None = None  # this instance's last parameter values
        self.qp: ParametricQP | None = None
        if cfg.backend == "fast":
            outputs = {"u": self.u, "x": self.x}
            if self.s_a is not None and self.s_u is not None:
                outputs.update(s_a=self.s_a, s_u=self.s_u)
            data = None if shared is None else shared[1]
            self.qp = ParametricQP(self.problem, self.params, outputs, parse_chain(cfg.solver), states=[self.x], data=data)
        if shared is None:
            attributes = {n: getattr(self, n) for n in _SHARED_ATTRIBUTES}
            _FORMULATIONS.put((cfg, slack), attributes, None if self.qp is None else self.qp.data)

    # -- formulation -----------------------------------------------------------------------
    def _build(self) -> None:
        c, N = self.cfg, self.N
        self.x0 = cp.Parameter(3, name="x0")
        self.x_ref = cp.Parameter((3, N + 1), name="x_ref")  # [d_t; v_t; a_t], eq. (15)
        self.d_bar = cp.Parameter(N, name="d_bar")  # steps 1..N
        self.v_bar = cp.Parameter(N, name="v_bar")
        self.params = [self.x0, self.x_ref, self.d_bar, self.v_bar]
        self.u = cp.Variable(N, name="u")  # jerk
        self.x = cp.Variable((3, N + 1), name="x")
        d, v, a = self.x[0, 1:], self.x[1, 1:], self.x[2, 1:]
        model = [  # eq. (2)
            self.x[:, 0] == self.x0,
            self.x[:, 1:] == self.Ad @ self.x[:, :-1] + self.Bd.reshape(3, 1) @ cp.reshape(self.u, (1, N), order="F"),
        ]
        hard = [
            d <= self.d_bar,  # eq. (8)
            v >= c.v_min_mps, v <= self.v_bar,  # eq. (9)
            a >= c.a_min_mps2, a <= c.a_max_mps2,  # eq. (10)
            self.u >= c.u_min_mps3, self.u <= c.u_max_mps3,  # eq. (11)
        ]  # fmt: skip
        e = self.x - self.x_ref  # eq. (14)
        q_d, q_v, q_a = c.q_diag
        tracking = q_d * cp.sum_squares(e[0]) + q_v * cp.sum_squares(e[1]) + q_a * cp.sum_squares(e[2])
        cost = 0.5 * tracking + 0.5 * c.r * cp.sum_squares(self.u)  # eq. (16), first two terms
        soft: list[cp.Constraint] = []
        self.s_a = self.s_u = None
        if self.slack != "none":
            n_s = N if self.slack == "multiple" else 1
            weight = 1.0 if self.slack == "multiple" else float(N)  # sum over k of equal slacks
            self.s_a = cp.Variable(n_s, name="s_a", nonneg=False)
            self.s_u = cp.Variable(n_s, name="s_u", nonneg=False)
            soft = [
                a >= c.a_s_min_mps2 - self.s_a, a <= c.a_s_max_mps2 + self.s_a,  # eq. (12)/(18)
                self.u >= c.u_s_min_mps3 - self.s_u, self.u <= c.u_s_max_mps3 + self.s_u,  # eq. (13)/(19)
                self.s_a >= 0, self.s_u >= 0,
            ]  # fmt: skip
            cost = cost + 0.5 * weight * (c.q_a * cp.sum_squares(self.s_a) + c.q_u * cp.sum_squares(self.s_u))
        self.constraints = {"model": model, "hard": hard, "soft": soft}
        self.problem = cp.Problem(cp.Minimize(cost), model + hard + soft)
        assert self.problem.is_dpp(), "the MPC must be DPP (parameters affine, built once)"

    # -- solving ---------------------------------------------------------------------------
    def set_parameters(self, x0: np.ndarray, x_ref: np.ndarray, d_bar: np.ndarray, v_bar: np.ndarray) -> None:
        """``x0`` (3,), ``x_ref`` (3, N+1), ``d_bar`` and ``v_bar`` (N,) for steps 1..N."""
        self._values = tuple(np.asarray(v, float) for v in (x0, x_ref, d_bar, v_bar))
        self.x0.value = np.asarray(x0, float)
        self.x_ref.value = np.asarray(x_ref, float)
        self.d_bar.value = np.asarray(d_bar, float)
        self.v_bar.value = np.asarray(v_bar, float)

    def solve(self, x0: np.ndarray, x_ref: np.ndarray, d_bar: np.ndarray, v_bar: np.ndarray) -> MPCSolution:
        """Solve with the configured backend; never raises on solver failure (``ok=False``).

        Non-finite inputs (a broken observation) are a failed solve too, not an exception.
        The fast path hands the values to the QP directly (CVXPY's ``Parameter.value``
        setter validates every assignment: ~0.2 ms per parameter); :meth:`solve_cvxpy` sets
        them first when called after it.
        """
        args = tuple(np.asarray(v, float) for v in (x0, x_ref, d_bar, v_bar))
        if not all(np.all(np.isfinite(v)) for v in args):
            return MPCSolution(False, "non-finite parameters", None, None, None, None, np.inf, 0.0)
        if self.qp is not None:
            self._values = args
            return self._solve_fast(self.qp.pack(dict(zip(self.params, args))))
        self.set_parameters(*args)
        return self.solve_cvxpy()

    def _solve_fast(self, p: np.ndarray) -> MPCSolution:
        assert self.qp is not None
        res = self.qp.solve(p)  # never raises: a failed backend is a failed (or fallen-back) solve
        if not res.ok:
            return MPCSolution(False, res.status, None, None, None, None, np.inf, res.time_s)
        v = res.values
        return MPCSolution(True, res.status, v["u"], v["x"], v.get("s_a"), v.get("s_u"), res.objective, res.time_s)

    def solve_cvxpy(self, solver: str | None = None) -> MPCSolution:
        """``problem.solve`` on the current parameter values (DPP cache: no re-canonicalization)."""
        if self._values is not None:  # this instance's values (the Parameters are shared, see __init__)
            self.set_parameters(*self._values)
        name = {"piqp": cp.PIQP}.get(solver or self.cfg.solver, cp.CLARABEL)  # dense: no CVXPY path
        t0 = time.perf_counter()
        try:
            self.problem.solve(solver=name)
        except cp.error.SolverError as exc:
            return MPCSolution(False, f"error: {exc}", None, None, None, None, np.inf, time.perf_counter() - t0)
        dt = time.perf_counter() - t0
        if self.problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            return MPCSolution(False, str(self.problem.status), None, None, None, None, np.inf, dt)
        s_a = None if self.s_a is None else np.asarray(self.s_a.value)
        s_u = None if self.s_u is None else np.asarray(self.s_u.value)
        return MPCSolution(
            True, str(self.problem.status), np.asarray(self.u.value), np.asarray(self.x.value), s_a, s_u,
            float(self.problem.value), dt,
        )  # fmt: skip
