"""Time per solve of the speed-shaping MPC on every QP backend (agents.qp), in one run.

Instances: the observations of one closed-loop episode of ``av_mpc_env/cut-in-v0`` driven by
the multiple-slack agent. Every method solves the *same* QPs, for N = 30, 50, 100 with
the 7 s horizon. Methods:

  fast/<chain>    ``SpeedShapingMPC.solve`` on the fast path (:class:`agents.qp.ParametricQP`:
                  parameter map + backend): clarabel (the reference), piqp, dense (condensed
                  QP, DAQP, warm start), dense+clarabel (the chain: Clarabel on a dense failure)
  agent step      ``agent.act(obs)`` with the default config: reference + solve + command
  clarabel new    ``clarabel.DefaultSolver(P, q, A, b, cones).solve()`` on precomputed data
  cvxpy DPP       ``problem.solve(solver=CLARABEL)`` with new parameter values (DPP cache)
  cvxpy rebuild   build the CVXPY problem and solve it, every instance

Methods run interleaved per instance, so machine load affects all of them alike. Ratios are to
``fast/clarabel`` (the Clarabel step) measured in the same run. Same-optimum check against
CVXPY's ``problem.solve`` (Clarabel): ``max|du|`` [m/s^3], ``max rel dJ`` (|dJ| / max(|J|, 1)),
and ``same``: the share of instances with |du| <= 1e-4 max(|u_ref|, 1) or rel dJ <= 1e-6. A
failed solve is ``inf`` in both max columns and not the same optimum.
Usage::

    python benchmarks/mpc_speed.py [--steps 30 50 100] [--instances 300] [--rebuild 15]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from dataclasses import replace

import cvxpy as cp
import gymnasium as gym
import numpy as np
from _options import config_range, config_value, integer  # a sibling module

import av_mpc_env  # noqa: F401  (registers the scenarios)
from agents.speed_shaping.agent import make_multiple_slack
from agents.speed_shaping.config import MPCConfig, ReferenceConfig
from agents.speed_shaping.mpc import SpeedShapingMPC
from agents.speed_shaping.reference import build_reference, time_grid
from av_mpc_env.scene import SceneView

#: The fast-path chains compared (agents.qp.CHAINS).
CHAINS = ("clarabel", "piqp", "dense", "dense+clarabel")


def record_instances() -> tuple[list, tuple]:
    """Observations of one closed-loop ``av_mpc_env/cut-in-v0`` episode (seed 0), and the
    (observation space, action space, reset info) an agent is reset with."""
    agent = make_multiple_slack()
    env = gym.make("av_mpc_env/cut-in-v0", config={"observation": {"type": "scene"}})
    obs, info = env.reset(seed=0)
    reset_args = (env.observation_space, env.action_space, info)
    agent.reset(*reset_args)
    seen, done = [], False
    while not done:
        seen.append({k: v.copy() for k, v in obs.items()})
        obs, _, term, trunc, _ = env.step(agent.act(obs))
        done = term or trunc
    env.close()
    return seen, reset_args


def qp_args(mpc: SpeedShapingMPC, obs) -> tuple:
    """MPC parameters for one observation, exactly as the agent computes them."""
    agent_cfg = ReferenceConfig()
    c = mpc.cfg
    ref = build_reference(
        SceneView(obs),
        time_grid(c.horizon_s, mpc.N),
        agent_cfg,
        c.a_s_min_mps2,
        c.u_s_min_mps3,
    )
    v0, a0 = max(float(obs["ego"][3]), 0.0), float(obs["ego"][4])
    x0 = np.array([0.0, v0, max(a0, -v0 / mpc.dt_h)])
    return x0, np.vstack([ref.d_t, ref.v_t, ref.a_t]), ref.d_bar[1:], ref.v_bar[1:]


def solution_error(u: np.ndarray, objective: float, ref_u: np.ndarray, ref_j: float) -> tuple[float, float, bool]:
    """(max |u - u_ref|, |J - J_ref| / max(|J_ref|, 1), same optimum) of one solve against the
    CVXPY optimum. A failed solve (a NaN plan, J = inf) is inf on both: ``max(e, nan)`` keeps
    ``e``, so a NaN would leave the ``max|du|`` column as if the failure had not happened."""
    e_u = float(np.max(np.abs(u - ref_u))) if np.all(np.isfinite(u)) else np.inf
    e_j = abs(objective - ref_j) / max(abs(ref_j), 1.0) if np.isfinite(objective) else np.inf
    return e_u, e_j, bool(e_u <= 1e-4 * max(float(np.max(np.abs(ref_u))), 1.0) or e_j <= 1e-6)


def bench_n(n_steps: int, instances: list, reset_args: tuple, n_rebuild: int) -> list[tuple[str, list[float], float, float, float]]:
    """All methods for one N, interleaved per instance (machine load hits all alike).

    :returns: rows (name, times [ms], max |u - u_cvxpy| [m/s^3], max relative objective
        error, share of instances with the same optimum).
    """
    import clarabel

    cfg = replace(MPCConfig(), n_steps=n_steps)
    fast = {c: SpeedShapingMPC(replace(cfg, solver=c), "multiple") for c in CHAINS}
    cvx = SpeedShapingMPC(replace(cfg, backend="cvxpy"), "multiple")
    args = [qp_args(cvx, o) for o in instances]
    ref_u: list[np.ndarray] = []
    ref_j: list[float] = []
    datas = []
    qp = fast["clarabel"].qp
    assert qp is not None
    for a in args:  # CVXPY optima (checking only) and the precomputed data of the direct solves
        cvx.set_parameters(*a)
        sol = cvx.solve_cvxpy("clarabel")
        if sol.u is None:  # no reference, no check: say so rather than compare against nothing
            raise RuntimeError(f"the CVXPY reference failed on instance {len(ref_u)} ({sol.status})")
        ref_u.append(sol.u)
        ref_j.append(sol.objective)
        datas.append(qp.data.at(qp.pack({p: q.value for p, q in zip(qp.data.params, cvx.params)})))
    cones = [
        clarabel.ZeroConeT(qp.data.n_eq),
        clarabel.NonnegativeConeT(qp.data.n_ineq),
    ]
    settings = qp.backends[0].settings
    u_var = fast["clarabel"].u
    agent = make_multiple_slack({"mpc": {"n_steps": n_steps}})
    agent.reset(*reset_args)

    def clarabel_new(i: int):
        d = datas[i]
        P, A = qp.data.P_pattern.copy(), qp.data.A_pattern.copy()
        P.data, A.data = d.P_data.copy(), d.A_data.copy()
        z = np.asarray(clarabel.DefaultSolver(P, d.q, A, d.b, cones, settings).solve().x)
        return qp.data.value(z, u_var), qp.data.objective(z, d)

    def fast_solve(m: SpeedShapingMPC) -> Callable[[int], tuple]:
        def run(i: int):
            sol = m.solve(*args[i])
            return (sol.u, sol.objective) if sol.ok else (np.full(m.N, np.nan), np.inf)

        return run

    def cvxpy_dpp(i: int):
        cvx.set_parameters(*args[i])
        sol = cvx.solve_cvxpy("clarabel")
        return sol.u, sol.objective

    methods: dict[str, Callable[[int], tuple | None]] = {f"fast/{c}": fast_solve(fast[c]) for c in CHAINS}
    def agent_step(i: int) -> None:
        agent.act(instances[i])  # timed only (no optimum to check)

    methods["agent step"] = agent_step
    methods["clarabel new"] = clarabel_new
    methods["cvxpy DPP"] = cvxpy_dpp
    times: dict[str, list[float]] = {k: [] for k in methods}
    du = {k: 0.0 for k in methods}
    dj = {k: 0.0 for k in methods}
    same = {k: 0 for k in methods}
    for i in range(len(args)):
        for name, fn in methods.items():
            t0 = time.perf_counter()
            out = fn(i)
            times[name].append(1e3 * (time.perf_counter() - t0))
            if out is not None:
                e_u, e_j, is_same = solution_error(out[0], out[1], ref_u[i], ref_j[i])
                du[name], dj[name] = max(du[name], e_u), max(dj[name], e_j)
                same[name] += int(is_same)
    n = len(args)
    rows = []
    for k in methods:
        checked = k != "agent step"
        rows.append(
            (
                k,
                times[k],
                du[k] if checked else np.nan,
                dj[k] if checked else np.nan,
                same[k] / n if checked else np.nan,
            )
        )
    rebuild_t = []
    for j in np.linspace(0, len(args) - 1, n_rebuild).astype(int):
        t0 = time.perf_counter()
        m = SpeedShapingMPC(replace(cfg, backend="cvxpy"), "multiple")
        m.set_parameters(*args[j])
        m.problem.solve(solver=cp.CLARABEL)
        rebuild_t.append(1e3 * (time.perf_counter() - t0))
    rows.append(("cvxpy rebuild", rebuild_t, np.nan, np.nan, np.nan))
    return rows


def build_parser() -> argparse.ArgumentParser:
    """The command line (horizons and counts checked while parsing, before the recording)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=config_value(MPCConfig, "n_steps", "mpc.n_steps"), nargs="+", default=[30, 50, 100],
                    help=f"horizon steps N, each in {config_range(MPCConfig, 'n_steps')}")
    ap.add_argument("--instances", type=integer(1), default=300,
                    help="at most this many instances of the recorded episode (>= 1)")
    ap.add_argument(
        "--rebuild",
        type=integer(1),
        default=15,
        help="instances for the rebuild-every-step method (>= 1)",
    )
    return ap


def main(argv: list[str] | None = None) -> None:
    opts = build_parser().parse_args(argv)
    instances, reset_args = record_instances()
    instances = instances[: opts.instances]
    print(f"instances: {len(instances)} from av_mpc_env/cut-in-v0 (seed 0); horizon 7 s; times in ms per solve")
    for n_steps in opts.steps:
        rows = bench_n(n_steps, instances, reset_args, opts.rebuild)
        base = statistics.median(rows[0][1])  # fast/clarabel: the Clarabel step
        print(f"\nN = {n_steps} (dt_h = {7.0 / n_steps:.3f} s)")
        print(
            f"{'method':<20}{'median':>9}{'p95':>9}{'max':>9}{'x fast/clarabel':>17}"
            f"{'max|du|':>10}{'max rel dJ':>12}{'same':>7}"
        )
        for name, times, e, ej, ok in rows:
            med, p95 = statistics.median(times), float(np.percentile(times, 95))
            print(
                f"{name:<20}{med:>9.3f}{p95:>9.3f}{max(times):>9.2f}{med / base:>17.3f}{e:>10.1e}{ej:>12.1e}{ok:>7.0%}"
            )


if __name__ == "__main__":
    main()
