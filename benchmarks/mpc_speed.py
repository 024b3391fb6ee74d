"""Time per solve of the speed-shaping MPC: fast path vs Clarabel direct vs CVXPY.

Instances: the observations of one closed-loop episode of ``av_mpc_env/cut-in-v0`` driven by
the multiple-slack agent (falls back to the toy cut-in of :mod:`agents.speed_shaping.toy` if
the environment cannot be made). Every method solves the *same* QPs, for N = 30, 50, 100 with
the 7 s horizon. Methods:

  agent step      ``agent.act(obs)``: reference + fast solve + command (what an episode pays)
  fast/<solver>   ``SpeedShapingMPC.solve`` on the fast path (q, b update of a persistent solver)
  clarabel new    ``clarabel.DefaultSolver(P, q, A, b, cones).solve()`` on precomputed data
  clarabel upd    persistent Clarabel, ``update(q, b)`` + ``solve()`` on precomputed q, b
  cvxpy DPP       ``problem.solve(solver=CLARABEL)`` with new parameter values (DPP cache)
  cvxpy rebuild   build the CVXPY problem and solve it, every instance

Ratios are to ``clarabel new`` measured in the same run. Usage::

    python benchmarks/mpc_speed.py [--steps 30 50 100] [--instances 300] [--rebuild 15]
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace
from typing import Callable

import cvxpy as cp
import numpy as np

from agents.speed_shaping.agent import make_multiple_slack
from agents.speed_shaping.config import MPCConfig, ReferenceConfig
from agents.speed_shaping.mpc import SpeedShapingMPC
from agents.speed_shaping.reference import build_reference, time_grid
from agents.speed_shaping.toy import ToyCutIn, toy_info, toy_spaces
from av_mpc_env.scene import SceneView


def record_instances() -> tuple[list, str]:
    """Observations of one closed-loop cut-in episode (env if available, else the toy)."""
    agent = make_multiple_slack()
    try:
        import gymnasium as gym

        import av_mpc_env  # noqa: F401

        env = gym.make("av_mpc_env/cut-in-v0", config={"observation": {"type": "scene"}})
        obs, info = env.reset(seed=0)
        agent.reset(env.observation_space, env.action_space, info)
        seen, done = [], False
        while not done:
            seen.append({k: v.copy() for k, v in obs.items()})
            obs, _, term, trunc, info = env.step(agent.act(obs))
            done = term or trunc
        return seen, "av_mpc_env/cut-in-v0 (seed 0)"
    except Exception as exc:  # the env is optional for this benchmark
        print(f"env unavailable ({exc}); using the toy cut-in")
        _, seen = ToyCutIn().run(agent, record_obs=True)
        return seen, "toy cut-in"


def qp_args(mpc: SpeedShapingMPC, obs) -> tuple:
    """MPC parameters for one observation, exactly as the agent computes them."""
    agent_cfg = ReferenceConfig()
    ref = build_reference(SceneView(obs), time_grid(mpc.cfg.horizon_s, mpc.N), agent_cfg, mpc.cfg.a_s_min_mps2)
    v0, a0 = max(float(obs["ego"][3]), 0.0), float(obs["ego"][4])
    x0 = np.array([0.0, v0, max(a0, -v0 / mpc.dt_h)])
    return x0, np.vstack([ref.d_t, ref.v_t, ref.a_t]), ref.d_bar[1:], ref.v_bar[1:]


def timed(fn: Callable[[int], object], n: int, repeat: int = 1) -> list[float]:
    """Per-call wall times [ms] of ``fn(i)`` for i < n (best of ``repeat`` per call)."""
    out = []
    for i in range(n):
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn(i)
            best = min(best, time.perf_counter() - t0)
        out.append(1e3 * best)
    return out


def bench_n(n_steps: int, instances: list, n_rebuild: int) -> list[tuple[str, list[float], float]]:
    """All methods for one N; returns (name, times [ms], max |u - u_cvxpy|)."""
    import clarabel

    cfg = replace(MPCConfig(), n_steps=n_steps)
    mpc = SpeedShapingMPC(cfg, "multiple")
    args = [qp_args(mpc, o) for o in instances]
    n = len(args)
    # CVXPY reference optima (and the precomputed Clarabel data for the direct solves)
    u_ref, qb = [], []
    for a in args:
        mpc.set_parameters(*a)
        u_ref.append(mpc.solve_cvxpy("clarabel").u)
        qb.append(mpc.fast.q_b(mpc.fast.stack()))
    rows = []

    def err(us: list) -> float:
        return max(float(np.max(np.abs(u - r))) if u is not None else np.inf for u, r in zip(us, u_ref))

    f = mpc.fast
    settings = mpc.qp.settings
    cones = [clarabel.ZeroConeT(f.n_eq), clarabel.NonnegativeConeT(f.n_ineq)]
    sols: list = [None] * n

    def clarabel_new(i: int) -> None:
        s = clarabel.DefaultSolver(f.P_triu, qb[i][0], f.A, qb[i][1], cones, settings).solve()
        sols[i] = f.value(np.asarray(s.x), mpc.u)

    rows.append(("clarabel new", timed(clarabel_new, n), err(sols)))
    persistent = clarabel.DefaultSolver(f.P_triu, qb[0][0], f.A, qb[0][1], cones, settings)

    def clarabel_upd(i: int) -> None:
        persistent.update(q=qb[i][0], b=qb[i][1])
        sols[i] = f.value(np.asarray(persistent.solve().x), mpc.u)

    rows.append(("clarabel upd", timed(clarabel_upd, n), err(sols)))
    for solver in ("clarabel", "piqp", "daqp"):
        m = mpc if solver == "clarabel" else SpeedShapingMPC(replace(cfg, solver=solver), "multiple")

        def fast(i: int, m: SpeedShapingMPC = m) -> None:
            sols[i] = m.solve(*args[i]).u

        rows.append((f"fast/{solver}", timed(fast, n), err(sols)))
    agent = make_multiple_slack({"mpc": {"n_steps": n_steps}})
    agent.reset(*toy_spaces(), toy_info())
    rows.append(("agent step", timed(lambda i: agent.act(instances[i]), n), np.nan))
    cvx = SpeedShapingMPC(replace(cfg, backend="cvxpy"), "multiple")

    def cvxpy_dpp(i: int) -> None:
        cvx.set_parameters(*args[i])
        sols[i] = cvx.solve_cvxpy("clarabel").u

    rows.append(("cvxpy DPP", timed(cvxpy_dpp, n), err(sols)))
    idx = np.linspace(0, n - 1, n_rebuild).astype(int)

    def rebuild(j: int) -> None:
        m = SpeedShapingMPC(replace(cfg, backend="cvxpy"), "multiple")
        m.set_parameters(*args[idx[j]])
        m.problem.solve(solver=cp.CLARABEL)

    rows.append(("cvxpy rebuild", timed(rebuild, n_rebuild), np.nan))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, nargs="+", default=[30, 50, 100])
    ap.add_argument("--instances", type=int, default=300)
    ap.add_argument("--rebuild", type=int, default=15, help="instances for the rebuild-every-step method")
    opts = ap.parse_args()
    instances, source = record_instances()
    instances = instances[: opts.instances]
    print(f"instances: {len(instances)} from {source}; horizon 7 s; times in ms per solve")
    for n_steps in opts.steps:
        rows = bench_n(n_steps, instances, opts.rebuild)
        base = statistics.median(rows[0][1])
        print(f"\nN = {n_steps} (dt_h = {7.0 / n_steps:.3f} s)")
        print(f"{'method':<15}{'median':>9}{'p95':>9}{'max':>9}{'x clarabel new':>16}{'max|du|':>11}")
        for name, times, e in rows:
            med, p95 = statistics.median(times), float(np.percentile(times, 95))
            print(f"{name:<15}{med:>9.3f}{p95:>9.3f}{max(times):>9.2f}{med / base:>16.2f}{e:>11.1e}")


if __name__ == "__main__":
    main()
