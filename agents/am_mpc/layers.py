"""The two layers of Algorithm 1 (Babu et al., ACC 2019) as parametrized CVXPY problems.

Both layers are convex QPs built ONCE with ``cp.Parameter``s (DPP: ``is_dpp()`` is true) and
re-solved for new parameter values through :class:`agents.qp.ParametricQP` (backend
``iteration.backend``: Clarabel, the reference, PIQP, or the condensed dense QP with the states
eliminated; ``iteration.solver: cvxpy`` calls ``problem.solve`` instead, for checks). The
agents' layers share the problem and its QP map across agents of one model in a process
(:meth:`_Layer.shared`); each agent has its own solver.
Coordinates are local: the instance is shifted so that the ego starts at x = 0 (keeps the
numbers of the collision rows well scaled; see :func:`localize`).

* :class:`AngularLayer` — Algorithm 1 line 6: optimize theta_dd with v_c (hence the actual
  speed v) fixed. The positions are linearized in theta about the last iterate theta_hat,
  the collision constraints are linearized about the last iterate's positions (with slack
  s_theta), and a trust region |theta - theta_hat| <= theta_trust bounds the step.
* :class:`VelocityLayer` — Algorithm 1 line 12: optimize v_c with theta_dd (hence theta)
  fixed. Positions are then affine in v, so nothing is linearized except the concave part of
  the DC constraint g_j >= 1 (convex-concave procedure): g_j is replaced by its first-order
  expansion at the last iterate, a global under-estimator of the convex g_j, so a point that
  satisfies the linearized constraint satisfies the true one (conservative). No trust region.

Collision rows (both layers): for obstacle slot j and step i = 1..N, with
``p_hat = (x_hat[i], y_hat[i])`` the last iterate and ``grad = dg_j/dp(p_hat)``::

    g_j(p_hat) + grad . (p - p_hat) >= 1 - s[i]     <=>     gx x[i] + gy y[i] + s[i] >= rhs

Absent slots get ``gx = gy = 0, rhs = -1`` — a row that always holds — so the problem
structure never changes with the number of obstacles. [ours] With ``obstacles.compact_rows``
(default) :class:`ByObstacleCount` keeps one persistent layer per number of present
obstacles (built on first use), each with only as many slots as needed: the same optimum
without ~50 always-true rows per absent slot in the KKT system. The slack s[i] >= 0 is
shared by all obstacles at step i (the paper's s_theta(t_i) / s_v(t_i)) and penalized with weight w (L1).
Road edges (the paper's imaginary obstacles) are linear rows on y with their own slack
[ours: soft with a large weight, so a warm start slightly across an edge cannot make the QP
infeasible]. A red stop line [ours; not in the paper] is one more imaginary obstacle, the row
x[i] <= x_stop + s_stop[i]; without one x_stop is set far away (:data:`FAR_M`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, Generic, TypeVar

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from agents.am_mpc.model import SLACK_TERMS, Instance, LinearChain, MotionModel, Obstacles, Plan, cost_targets
from agents.qp import CvxpyQP, ParametricQP, QPSolution, parse_chain
from agents.qp.data import AffineQPData
from agents.qp.parametric import StateMap
from agents.qp.shared import FormulationCache

#: Stand-in for "no stop line" (a row that never binds, finite so the QP data stay finite) [m].
FAR_M = 1.0e4

#: The formulation of each layer built in this process, by :func:`formulation_key`: the
#: instance attributes that make up the CVXPY problem (Parameters, Variables, constraints, the
#: dynamics records of the state map) and its extracted QP map (:class:`AffineQPData`): up to
#: ~6 MB each at N = 50; the cap keeps two models' worth (2 layers x 6 obstacle counts each).
_FORMULATIONS = FormulationCache(cap=24)
#: Instance attributes that are not part of a shared formulation (each instance its own).
_OWN_ATTRIBUTES = frozenset({"model", "solver", "_values"})

_L = TypeVar("_L", bound="_Layer")


def formulation_key(cls: type, model: MotionModel, slots: int) -> tuple[Any, ...]:
    """What fixes a layer's QP structure and constant coefficients: the layer class, its
    obstacle slots, the agent config (horizon, step, limits, weights, slack structure, solver
    settings; compared by ``repr``: every field, floats exactly) and the actuator the model
    uses (``tau_s`` and the dead time can come from identification rather than the config)."""
    return (cls, slots, repr(model.config), model.actuator, float(model.tau_s), model.delay_steps)


def localize(inst: Instance) -> Instance:
    """The same instance in a frame where the ego starts at x = 0 (obstacles shifted too)."""
    if inst.x0 == 0.0:
        return inst
    obs = replace(inst.obstacles, x=inst.obstacles.x - inst.x0)
    return replace(inst, x0=0.0, obstacles=obs, x_stop=inst.x_stop - inst.x0)


def collision_rows(obs: Obstacles, x_hat: np.ndarray, y_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linearized ellipse rows (gx, gy, rhs), each (M, N), about ``(x_hat, y_hat)`` (N+1,).

    ``g(p) >= g(p_hat) + grad(p_hat) . (p - p_hat)`` for the convex g, hence the row is a
    conservative inner approximation of ``g >= 1``.

    [ours] A guess point *inside* an ellipse and on the far side of the obstacle from where
    the ego is now (e.g. a warm start that drives through a leader predicted to stop) would
    linearize the row to push the ego *through* the obstacle. There the row is taken about
    the point mirrored in x through the obstacle centre (same g, same y): it keeps the ego
    on its current side, braking behind a stopping leader instead of accelerating into it.
    A lateral escape (through y) is unaffected.
    """
    dx = x_hat[None, 1:] - obs.x[:, 1:]
    dy = y_hat[None, 1:] - obs.y[:, 1:]
    a2 = (obs.a**2)[:, None]
    b2 = (obs.b**2)[:, None]
    g = dx * dx / a2 + dy * dy / b2
    side_now = np.sign(x_hat[0] - obs.x[:, :1])  # (M, 1): +1 ego ahead of the obstacle now
    flip = (g < 1.0) & (side_now != 0.0) & (np.sign(dx) != side_now)
    x_lin = np.where(flip, obs.x[:, 1:] - dx, x_hat[None, 1:])
    dx = np.where(flip, -dx, dx)
    gx = 2.0 * dx / a2
    gy = 2.0 * dy / b2
    rhs = 1.0 - g + gx * x_lin + gy * y_hat[None, 1:]
    absent = ~obs.present
    gx[absent], gy[absent], rhs[absent] = 0.0, 0.0, -1.0
    return gx, gy, rhs


def fit_slots(rows: tuple[np.ndarray, np.ndarray, np.ndarray], present: np.ndarray, slots: int):
    """The rows (gx, gy, rhs) of the present obstacles first, padded with always-true rows
    (0, 0, -1) to ``slots`` rows; each output is (slots, N)."""
    keep = np.flatnonzero(present)
    if len(keep) > slots:
        raise ValueError(f"{len(keep)} present obstacles but the layer has {slots} slots")
    pad = slots - len(keep)
    if pad == 0:  # the usual case with compact rows (one layer per obstacle count)
        return tuple(rows_i[keep] for rows_i in rows)
    return tuple(np.concatenate([rows_i[keep], np.full((pad, rows_i.shape[1]), fill)])
                 for rows_i, fill in zip(rows, (0.0, 0.0, -1.0)))


@dataclass(frozen=True)
class _ChainUse:
    """A :class:`LinearChain` in a layer: its state Variables, initial-state Parameters and
    input Variable (after ``delay`` issued commands, the Parameter ``past``)."""

    chain: LinearChain
    states: tuple[cp.Variable, ...]
    initial: tuple[cp.Parameter, ...]
    input: cp.Variable
    past: cp.Parameter | None = None
    delay: int = 0


@dataclass(frozen=True)
class _Integrator:
    """Position rows ``pos[i+1] = pos[i] + offset[i] + sum_k sign_k c_k[i] state_k[i]``."""

    pos: cp.Variable
    pos0: cp.Parameter
    couplings: tuple[tuple[float, cp.Parameter, cp.Variable], ...]
    offset: cp.Parameter | None = None


#: The layer Parameter of each target of :func:`agents.am_mpc.model.cost_targets`.
_TARGET_PARAMETERS = {
    "y_target": "y_target",
    "v_desired": "v_desired",
    "a0": "a0",
    "previous_command": "last_command",
    "x_f": "x_f",
}


class QuadraticCost:
    """A separable QP objective sum_k z_k' Q_k z_k + (parameter-affine linear terms).

    Why not ``cp.sum_squares(expr)``: CVXPY canonicalizes each such term with an auxiliary
    variable and an equality row per entry (+50 % KKT size here); ``quad_form`` on a plain
    variable goes straight into P. Squares of parameter-only terms are constants and are
    dropped, so the QP objective equals J up to a constant (we never use its absolute value).
    """

    def __init__(self) -> None:
        self._quad: dict[int, tuple[cp.Variable, np.ndarray]] = {}
        self._linear: list[cp.Expression] = []

    def form(self, var: cp.Variable, Q: np.ndarray) -> None:
        """Add var' Q var (Q constant, symmetric PSD)."""
        if var.id in self._quad:
            self._quad[var.id] = (var, self._quad[var.id][1] + Q)
        else:
            self._quad[var.id] = (var, np.array(Q, dtype=float))

    def linear(self, expr: cp.Expression) -> None:
        self._linear.append(expr)

    def expression(self) -> cp.Expression:
        terms = [cp.quad_form(v, sp.csc_matrix(Q), assume_PSD=True) for v, Q in self._quad.values()]
        return cp.sum(cp.hstack(terms + [cp.reshape(e, (1,), order="F") if e.ndim == 0 else e for e in self._linear]))


@dataclass
class LayerResult:
    """A layer's solution: the new controls, its QP objective and solver info.

    ``retried``: the QP was re-solved on a rebuilt Clarabel solver after a failed first
    attempt (:class:`agents.qp.backends.ClarabelBackend`). ``solver_time_s``: time spent
    inside the QP backends [s] (:attr:`agents.qp.QPSolution.solver_time_s`); ``native_time_s``:
    the part of it inside the solver libraries' calls [s].
    """

    ok: bool
    status: str
    objective: float
    v_c: np.ndarray | None
    theta_dd: np.ndarray | None
    qp_iterations: int
    retried: bool = False
    solver_time_s: float = 0.0
    native_time_s: float = 0.0

    @classmethod
    def of(cls, r: QPSolution, v_c: Callable[[], np.ndarray], theta_dd: Callable[[], np.ndarray]) -> LayerResult:
        """The layer result of QP solve ``r``; the controls are read (``v_c()``,
        ``theta_dd()``) only if the solve succeeded."""
        if not r.ok:
            return cls(False, r.status, np.inf, None, None, r.iterations, r.retried, r.solver_time_s, r.native_time_s)
        return cls(True, r.status, r.objective, v_c(), theta_dd(), r.iterations, r.retried, r.solver_time_s,
                   r.native_time_s)


class _Layer:
    """Parameters and rows shared by the layers (obstacles, road, goal, targets)."""

    #: measured heading and yaw rate, created by the layers that use :meth:`_heading_chain`
    theta0: cp.Parameter
    theta_d0: cp.Parameter

    def __init__(self, model: MotionModel, slots: int | None = None) -> None:
        self.model = model
        cfg = model.config
        self.N, self.dt = model.N, model.dt
        #: obstacle slots (rows per step) of this QP; default ``obstacles.max_count``
        self.M = cfg.obstacles.max_count if slots is None else slots
        self.w = cfg.cost
        N, M = self.N, max(self.M, 1)
        self.gx = cp.Parameter((M, N), name="gx")
        self.gy = cp.Parameter((M, N), name="gy")
        self.rhs = cp.Parameter((M, N), name="rhs")
        self.y_target = cp.Parameter(name="y_target")
        self.y_min = cp.Parameter(name="y_min")
        self.y_max = cp.Parameter(name="y_max")
        self.x_f = cp.Parameter(name="x_f")
        self.x_stop = cp.Parameter(name="x_stop")
        self.x0 = cp.Parameter(name="x0")
        self.y0 = cp.Parameter(name="y0")
        self.x = cp.Variable(N + 1, name="x")
        self.y = cp.Variable(N + 1, name="y")
        # collision slack s_theta / s_v, road and stop-line slacks: per step (the paper's
        # s(t_i)), one per family over the horizon (``per_family``) or per block of steps
        # (``per_block``); each slack stands for the equal per-step slacks of its steps
        self._slack_lengths = cfg.slack_block_lengths()  # steps per slack, in step order
        n_s = len(self._slack_lengths)
        self.s = cp.Variable(n_s, name="s")
        self.s_road = cp.Variable(n_s, name="s_road")
        self.s_stop = cp.Variable(n_s, name="s_stop")
        # the dynamics as defined (for the dense backend's state map, :meth:`_state_map`)
        self._chains: list[_ChainUse] = []
        self._integrators: list[_Integrator] = []

    @classmethod
    def shared(cls: type[_L], model: MotionModel, slots: int | None = None) -> _L:
        """``cls(model, slots)``, with the formulation shared by every instance of the same
        :func:`formulation_key` in this process.

        Why: the runner builds one agent per episode, and building a layer (CVXPY
        canonicalization and the extraction of its parameter map, one CVXPY evaluation per
        parameter entry) cost 2-3.5 s CPU of a 7-20 s episode. The problem, its Parameters and
        Variables are immutable structure here: the fast path hands each solve its own
        parameter values (:meth:`set`) and never writes ``.value``. Each instance keeps its own
        model, solver backends (a new persistent Clarabel: its first problem's equilibration
        and every warm start are the instance's own) and parameter values, so an episode is
        the same whichever instances were built before it. ``iteration.solver: cvxpy`` is
        never shared: ``problem.solve`` writes the Parameters and keeps solver state in the
        problem.
        """
        n_slots = model.config.obstacles.max_count if slots is None else slots
        if model.config.iteration.solver == "cvxpy":
            return cls(model, slots)
        key = formulation_key(cls, model, n_slots)
        entry = _FORMULATIONS.get(key)
        if entry is None:
            layer = cls(model, slots)
            data = layer.solver.data if isinstance(layer.solver, ParametricQP) else None
            _FORMULATIONS.put(key, {k: v for k, v in vars(layer).items() if k not in _OWN_ATTRIBUTES}, data)
            return layer
        layer = cls.__new__(cls)
        vars(layer).update(entry[0])
        layer.model = model
        layer._make_solver(entry[1])
        return layer

    def solve(self, inst: Instance, *args: Any, **kwargs: Any) -> LayerResult:
        """Solve this layer's QP for ``inst`` (each layer takes its own further arguments)."""
        raise NotImplementedError

    def _per_step(self, slack: cp.Variable) -> cp.Expression:
        """The slack of steps 1..N (N,): the variable itself, or each block's entry repeated
        over its steps."""
        if slack.size == self.N:
            return slack
        if slack.size == 1:  # per_family, canonicalized as before per_block existed (same QP data)
            return cp.hstack([slack] * self.N)
        return cp.hstack([slack[b] for b, n in enumerate(self._slack_lengths) for _ in range(n)])

    def _shared_constraints(self) -> list:
        x1, y1 = self.x[1:], self.y[1:]
        rows = cp.multiply(self.gx, cp.vstack([x1] * self.gx.shape[0])) + cp.multiply(
            self.gy, cp.vstack([y1] * self.gy.shape[0])
        )
        s, s_road, s_stop = self._per_step(self.s), self._per_step(self.s_road), self._per_step(self.s_stop)
        return [
            self.x[0] == self.x0,
            self.y[0] == self.y0,
            rows + cp.vstack([s] * self.gx.shape[0]) >= self.rhs,
            self.s >= 0,
            self.s_road >= 0,
            y1 >= self.y_min - s_road,
            y1 <= self.y_max + s_road,
            self.s_stop >= 0,
            x1 <= self.x_stop + s_stop,
        ]

    def _heading_chain(self, th: cp.Variable, thd: cp.Variable, tdd: cp.Variable) -> list:
        """The heading chain of :meth:`agents.am_mpc.model.MotionModel.heading` (exact, linear
        in theta_dd) from the measured theta0, theta_d0: the angular layer and the joint SCP."""
        self._chains.append(_ChainUse(self.model.heading_chain, (th, thd), (self.theta0, self.theta_d0), tdd))
        return self.model.heading_chain.rows([th, thd], tdd, [self.theta0, self.theta_d0])

    def _velocity_chain(self) -> list:
        """The speed block of the velocity layer and the joint SCP: Parameters v0, a0,
        v_desired, cth / sth (dt cos / sin of the heading iterate), the issued commands still in
        the dead time; Variables v_c (N,), v (N+1,); returns the actuator chain and the bounds
        0 <= v_c <= v_max, a_min <= a <= a_max (rows the commands can still reach, i >= d)."""
        N, dt, lim = self.N, self.dt, self.model.limits
        d = self.model.delay_steps
        self.v0 = cp.Parameter(name="v0")
        self.a0 = cp.Parameter(name="a0")
        self.last_command = cp.Parameter(name="last_command")
        self.v_desired = cp.Parameter(name="v_desired")
        self.cth = cp.Parameter(N, name="cos_theta_dt")  # dt cos th_hat
        self.sth = cp.Parameter(N, name="sin_theta_dt")  # dt sin th_hat
        self.past = cp.Parameter(d, name="past_commands") if d > 0 else None
        self.v_c = cp.Variable(N, name="v_c")
        self.v = cp.Variable(N + 1, name="v")
        v, vc = self.v, self.v_c
        u = cp.hstack([self.past, vc[: N - d]]) if d > 0 else vc
        acc = (v[1:] - v[:-1]) / dt
        self._chains.append(_ChainUse(self.model.actuator_chain, (v,), (self.v0,), vc, self.past, d))
        return [
            *self.model.actuator_chain.rows([v], u, [self.v0]),
            vc >= 0,
            vc <= lim.v_max_mps,
            acc[d:] >= lim.a_min_mps2,
            acc[d:] <= lim.a_max_mps2,
        ]

    def _set_velocity_chain(self, inst: Instance, last: Plan) -> None:
        """Values of the :meth:`_velocity_chain` Parameters for ``inst`` about ``last``."""
        th = last.theta[:-1]
        self.set(self.v0, inst.v0)
        self.set(self.cth, np.cos(th) * self.dt)
        self.set(self.sth, np.sin(th) * self.dt)
        if self.past is not None:
            d = self.model.delay_steps
            self.set(self.past, self.model.applied_commands(last.v_c, inst.past_commands)[:d])

    def _position_rows(
        self,
        pos: cp.Variable,
        pos0: cp.Parameter,
        couplings: Sequence[tuple[float, cp.Parameter, cp.Variable]],
        offset: cp.Parameter | None = None,
    ) -> cp.Constraint:
        """``pos[i+1] = pos[i] + offset[i] + sum_k sign_k c_k[i] state_k[i]`` (the linearized or
        exact position rows; ``pos[0] == pos0`` is a shared row), recorded for the state map."""
        self._integrators.append(_Integrator(pos, pos0, tuple(couplings), offset))
        rhs = pos[:-1] if offset is None else pos[:-1] + offset
        for sign, coef, state in couplings:
            term = cp.multiply(coef, state[:-1])
            rhs = rhs + term if sign > 0 else rhs - term
        return pos[1:] == rhs

    def _state_map(self, qp: AffineQPData, eliminate: np.ndarray, r: np.ndarray) -> StateMap:
        """The states as an affine function of the inputs and slacks, for the dense backend
        (:mod:`agents.qp.parametric`): the chains' prediction matrices (:class:`LinearChain`),
        then the position rows as cumulative sums; O(N n_y) per solve, no LU."""
        row = {int(c): k for k, c in enumerate(eliminate)}
        col = {int(c): k for k, c in enumerate(r)}
        sl = qp.slices()
        N, n_s, n_y = self.N, len(eliminate), len(r)

        def rows(var: cp.Variable) -> slice:  # a state's rows in z_s (each state is contiguous)
            cols = qp.columns(var)
            return slice(row.get(int(cols[0]), 0), row.get(int(cols[-1]), -1) + 1)

        def inputs(var: cp.Variable, count: int) -> slice:
            cols = qp.columns(var)[:count]
            return slice(col.get(int(cols[0]), 0), col.get(int(cols[-1]), -1) + 1) if count else slice(0, 0)

        chains = [(c, [rows(v) for v in c.states], [sl[q.id] for q in c.initial], inputs(c.input, N - c.delay),
                   None if c.past is None else sl[c.past.id]) for c in self._chains]
        ints = [(rows(i.pos), sl[i.pos0.id], None if i.offset is None else sl[i.offset.id],
                 [(sign, sl[coef.id], rows(state)) for sign, coef, state in i.couplings]) for i in self._integrators]

        def state_map(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            m, M = np.zeros(n_s), np.zeros((n_s, n_y))
            for use, state_rows, initial, cols, past in chains:
                u = np.zeros(N)
                if past is not None:
                    u[: use.delay] = p[past]
                free = use.chain.rollout([p[i][0] for i in initial], u)
                for k, rs in enumerate(state_rows):
                    m[rs] = free[k]
                    M[rs, cols] = use.chain.forced[k][:, use.delay :]
            for rs, pos0, offset, couplings in ints:
                inc_m = np.zeros(N) if offset is None else p[offset].copy()
                inc_M = None
                for sign, coef, state in couplings:
                    c = sign * p[coef]
                    inc_m += c * m[state][:-1]
                    term = c[:, None] * M[state][:-1]
                    inc_M = term if inc_M is None else inc_M + term
                m[rs.start] = p[pos0][0]
                np.cumsum(inc_m, out=m[rs.start + 1 : rs.stop])
                m[rs.start + 1 : rs.stop] += p[pos0][0]
                if inc_M is not None:  # (the position rows' M stay 0 without a coupling)
                    np.cumsum(inc_M, axis=0, out=M[rs.start + 1 : rs.stop])
            return m, M

        return state_map

    def _objective(self, variables: Mapping[str, cp.Variable]) -> cp.Expression:
        """This QP's part of J: every term of :attr:`MotionModel.terms` on a signal among
        ``variables`` (by name), with the target Parameters of the same names (the constants
        dropped), and the slack penalties (:data:`agents.am_mpc.model.SLACK_TERMS`)."""
        cost = QuadraticCost()
        for term in self.model.terms:
            var = variables.get(term.signal)
            if var is None:  # a signal the other layer optimizes: a constant here
                continue
            cost.form(var, term.hessian())
            if term.target is not None:
                cost.linear(getattr(self, _TARGET_PARAMETERS[term.target]) * (term.gradient() @ var))
        # a slack of a block stands for its steps' equal per-step slacks: weight = the block's
        # length (N for per_family, as the speed-shaping constant slack; 1 per step)
        for slack in SLACK_TERMS:
            weight = getattr(self.w, slack.weight) * np.asarray(self._slack_lengths, dtype=float)
            cost.linear(sum(weight @ getattr(self, name) for name in slack.slacks))
        return cost.expression()

    def _set_shared(self, inst: Instance, x_hat: np.ndarray, y_hat: np.ndarray) -> None:
        # present obstacles first; absent slots (and M = 0: one dummy slot) always hold
        rows = collision_rows(inst.obstacles, x_hat, y_hat)
        gx, gy, rhs = fit_slots(rows, inst.obstacles.present, max(self.M, 1))
        self.set(self.gx, gx)
        self.set(self.gy, gy)
        self.set(self.rhs, rhs)
        for target, value in cost_targets(self.model, inst).items():  # the tracking terms' targets
            param = getattr(self, _TARGET_PARAMETERS[target], None)
            if param is not None:  # the velocity layer's targets are not the angular layer's
                self.set(param, value)
        self.set(self.y_min, inst.y_min)
        self.set(self.y_max, inst.y_max)
        self.set(self.x0, inst.x0)
        self.set(self.y0, inst.y0)
        self.set(self.x_stop, float(min(inst.x_stop - inst.x0, FAR_M)))

    def set(self, param: cp.Parameter, value) -> None:
        """Give ``param`` a value for the next :meth:`_solve` (kept by parameter id and handed
        to the solver: CVXPY's ``.value`` setter validates every assignment, ~2 ms per QP)."""
        self._values[param.id] = np.asarray(value, dtype=float)

    def _solve(self) -> QPSolution:
        return self.solver.solve(self._values)

    def _build(
        self, objective: cp.Expression, constraints: list, outputs: dict[str, cp.Variable], states: list[cp.Variable]
    ) -> None:
        """The problem and its solver. ``states``: the variables the dynamics determine (the
        dense backend eliminates them; inputs and slacks remain)."""
        self.problem = cp.Problem(cp.Minimize(objective), constraints)
        assert self.problem.is_dpp(), f"{type(self).__name__} must be DPP"
        self._outputs, self._states = outputs, states
        self._make_solver(None)

    def _make_solver(self, data: AffineQPData | None) -> None:
        """This instance's solver of :attr:`problem` and its (empty) parameter values;
        ``data``: the problem's QP map if already extracted (:meth:`shared`)."""
        cfg = self.model.config.iteration
        self._values: dict[int, np.ndarray] = {}
        params = self.problem.parameters()
        if cfg.solver == "cvxpy":
            self.solver: ParametricQP | CvxpyQP = CvxpyQP(
                self.problem, params, self._outputs, warm_start=True, presolve_enable=False,
                max_iter=cfg.max_solver_iterations,
            )
        else:
            settings = {"clarabel": clarabel_settings(cfg.max_solver_iterations)}
            self.solver = ParametricQP(
                self.problem, params, self._outputs, parse_chain(cfg.backend), self._states, settings,
                state_map=self._state_map, data=data,
            )


def clarabel_settings(max_iter: int) -> dict:
    """Clarabel settings of the layers: ``max_iter``; iterative refinement of the KKT solves
    off (it cost ~40 % of the time on these small QPs and changed no solution beyond 1e-8 in
    our profiling); the tolerances stay at their defaults."""
    return {"max_iter": max_iter, "iterative_refinement_enable": False}


# |e| <= b is written as the two rows e <= b, -e <= b: CVXPY's abs() would add an auxiliary
# variable and a third row per entry.


LayerT = TypeVar("LayerT", bound=_Layer)


class ByObstacleCount(Generic[LayerT]):
    """One persistent layer per number of present obstacles (``obstacles.compact_rows``).

    ``solve(inst, ...)`` dispatches to the layer with ``max(1, present)`` slots, built on first
    use by ``build`` (e.g. :meth:`_Layer.shared`: the formulation of a model and slot count is
    built once per process, each agent's solver is its own), and forwards the call. With
    ``compact_rows: false`` there is one layer with ``max_count`` slots, as before.
    ``last`` is the layer used by the latest solve (tests and benchmarks inspect its solver).
    """

    def __init__(self, build: Callable[[MotionModel, int], LayerT], model: MotionModel) -> None:
        oc = model.config.obstacles
        self.model = model
        self.compact = oc.compact_rows
        self.max_slots = oc.max_count
        self._build = build
        self.variants: dict[int, LayerT] = {}
        self.last: LayerT = self.layer_for(0)

    def layer_for(self, present: int) -> LayerT:
        slots = max(1, present) if self.compact else self.max_slots
        if slots not in self.variants:
            self.variants[slots] = self._build(self.model, slots)
        return self.variants[slots]

    def solve(self, inst: Instance, *args, **kwargs) -> LayerResult:
        self.last = self.layer_for(int(np.count_nonzero(inst.obstacles.present)))
        return self.last.solve(inst, *args, **kwargs)

    def qp_backend_fallbacks(self) -> int:
        """QP solves that a later backend of the chain took over (e.g. Clarabel after a failed
        dense solve), over every layer built so far: lifetime counts of their solvers
        (``iteration.solver: cvxpy`` has no chain: 0)."""
        return sum(getattr(getattr(layer.solver, "stats", None), "fallbacks", 0) for layer in self.variants.values())

    @property
    def solver(self):
        """The persistent solver of the layer used last."""
        return self.last.solver

    @property
    def problem(self) -> cp.Problem:
        return self.last.problem


class AngularLayer(_Layer):
    """Algorithm 1 line 6: min over theta_dd of J_theta + w_theta sum s_theta.

    Decision variables: theta_dd (N,), theta, theta_d, x, y (N+1,), s_theta, s_road (N,).
    With v = v_hat fixed, the positions are linearized about theta_hat::

        x[i+1] = x[i] + v_hat[i] dt (cos th_hat[i] - sin th_hat[i] (theta[i] - th_hat[i]))
        y[i+1] = y[i] + v_hat[i] dt (sin th_hat[i] + cos th_hat[i] (theta[i] - th_hat[i]))

    Constraints: heading chain; |theta_d| <= theta_d_max; |theta_dd| <= theta_dd_max;
    curvature |theta_d[i]| <= kappa_max v_hat[i] [paper writes v_c_hat; ours uses the predicted
    *actual* speed, which is what the path curvature depends on — identical for actuator none
    up to the one-step shift of the model]; collision rows with slack; road edges; trust
    region |theta[i] - th_hat[i]| <= theta_trust, i = 1..N.
    """

    def __init__(self, model: MotionModel, slots: int | None = None) -> None:
        super().__init__(model, slots)
        N, lim = self.N, model.limits
        self.theta0 = cp.Parameter(name="theta0")
        self.theta_d0 = cp.Parameter(name="theta_d0")
        self.cx = cp.Parameter(N, name="cx")  # v_hat dt (cos th_hat + sin th_hat th_hat)
        self.sx = cp.Parameter(N, name="sx")  # v_hat dt sin th_hat
        self.cy = cp.Parameter(N, name="cy")  # v_hat dt (sin th_hat - cos th_hat th_hat)
        self.sy = cp.Parameter(N, name="sy")  # v_hat dt cos th_hat
        self.curv = cp.Parameter(N, nonneg=True, name="curv")  # min(theta_d_max, kappa v_hat[1:])
        self.theta_hat = cp.Parameter(N, name="theta_hat")  # th_hat[1:]
        self.trust = cp.Parameter(nonneg=True, name="theta_trust")
        self.theta_dd = cp.Variable(N, name="theta_dd")
        self.theta = cp.Variable(N + 1, name="theta")
        self.theta_d = cp.Variable(N + 1, name="theta_d")
        th, thd, tdd, x, y = self.theta, self.theta_d, self.theta_dd, self.x, self.y
        cons = [
            *self._shared_constraints(),
            *self._heading_chain(th, thd, tdd),
            self._position_rows(x, self.x0, [(-1.0, self.sx, th)], offset=self.cx),
            self._position_rows(y, self.y0, [(1.0, self.sy, th)], offset=self.cy),
            tdd <= lim.yaw_accel_max_radps2,
            -(tdd) <= lim.yaw_accel_max_radps2,
            thd[1:] <= self.curv,  # min(theta_d_max, kappa v_hat): one row pair, not two
            -(thd[1:]) <= self.curv,
            th[1:] - self.theta_hat <= self.trust,
            -(th[1:] - self.theta_hat) <= self.trust,
        ]
        objective = self._objective({"theta": th, "theta_d": thd, "theta_dd": tdd, "x": x, "y": y})
        self._build(objective, cons, {"theta_dd": tdd, "theta": th, "x": x, "y": y}, [th, thd, x, y])

    def solve(self, inst: Instance, last: Plan, trust_rad: float) -> LayerResult:
        """One angular step about the last iterate ``last`` (its v is held fixed)."""
        dt = self.dt
        v, th = last.v[:-1], last.theta[:-1]
        c, s = np.cos(th), np.sin(th)
        self._set_shared(inst, last.x, last.y)
        self.set(self.theta0, inst.theta0)
        self.set(self.theta_d0, inst.theta_d0)
        self.set(self.cx, v * dt * (c + s * th))
        self.set(self.sx, v * dt * s)
        self.set(self.cy, v * dt * (s - c * th))
        self.set(self.sy, v * dt * c)
        lim = self.model.limits
        self.set(self.curv, np.minimum(lim.yaw_rate_max_radps, lim.curvature_max_1pm * np.maximum(last.v[1:], 0.0)))
        self.set(self.theta_hat, last.theta[1:])
        self.set(self.trust, trust_rad)
        r = self._solve()
        return LayerResult.of(r, last.v_c.copy, lambda: r.values["theta_dd"])


class VelocityLayer(_Layer):
    """Algorithm 1 line 12: min over v_c of J_v + w_v sum s_v (CCP step, no trust region).

    Decision variables: v_c (N,), v, x, y (N+1,), s_v, s_road (N,). With theta = theta_hat
    fixed the model is exact and affine in the speeds::

        v[i+1] = alpha v[i] + (1 - alpha) u[i],  u = [issued commands (dead time), v_c]
        x[i+1] = x[i] + v[i] cos(th_hat[i]) dt,  y[i+1] = y[i] + v[i] sin(th_hat[i]) dt

    Constraints: 0 <= v_c <= v_max (hence 0 <= v <= v_max: v is a convex combination of v0
    and the commands), a_min dt <= v[i+1] - v[i] <= a_max dt (rows the commands can still
    influence, i >= d), CCP-linearized collision rows with slack, road edges, stop line.
    As in the paper, the curvature row lives in the angular layer only [we tried the mirrored
    row kappa v >= |theta_d_hat| here: it deadlocks the alternation at low speed, where the
    fixed yaw rate forbids stopping]. The next angular layer stays feasible because the speed
    can drop by at most |a_min| dt per step, so its bound kappa v shrinks by at most
    kappa |a_min| dt = 0.09 rad/s per step, less than the theta_dd_max dt = 0.1 rad/s the yaw
    rate can follow (with the default limits).
    Objective: every term of J that depends on v (speed tracking, acceleration, jerk,
    command rate, and — through the positions — lateral tracking and the goal cost (8)).
    """

    def __init__(self, model: MotionModel, slots: int | None = None) -> None:
        super().__init__(model, slots)
        cons = self._shared_constraints() + self._velocity_chain()
        v, vc, x, y = self.v, self.v_c, self.x, self.y
        cons += [
            self._position_rows(x, self.x0, [(1.0, self.cth, v)]),
            self._position_rows(y, self.y0, [(1.0, self.sth, v)]),
        ]
        objective = self._objective({"v": v, "v_c": vc, "x": x, "y": y})
        self._build(objective, cons, {"v_c": vc, "v": v, "x": x, "y": y}, [v, x, y])

    def solve(self, inst: Instance, last: Plan) -> LayerResult:
        """One CCP step: collision rows linearized at the last iterate's positions."""
        self._set_shared(inst, last.x, last.y)
        self._set_velocity_chain(inst, last)
        r = self._solve()
        return LayerResult.of(r, lambda: r.values["v_c"], last.theta_dd.copy)
