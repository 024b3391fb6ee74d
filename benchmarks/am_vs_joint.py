"""AM vs joint on the same recorded MPC problem instances (the paper's computation-time claim).

1. Record: run ``am-mpc`` closed loop (velocity mode, first-order actuator tau = 0.5 s) on
   several scenarios and keep every ``--stride``-th decision step's problem: the instance
   (measured state, task, obstacle predictions) and the warm-start guess (the previous plan
   shifted), i.e. exactly what the MPC solved at that step.
2. Solve every recorded problem with AM (Algorithm 1) and with the joint SCP, both from the same
   guess, with the same model, objective, constraints, tolerance and solver path (persistent
   Clarabel); ``--init cold`` also solves from the lane-following initial guess instead.
3. Report median / p95 solve time per MPC step, iterations, QP solves, final cost J (true
   model) and the per-instance cost ratio AM / joint; and the time inside Clarabel alone
   (per step and per QP), which bounds what AM's structure can gain: even with no Python
   around the QPs AM is 2x faster only if it needs fewer than ``0.5 x joint solver time /
   AM time per QP`` QPs per step, and it needs at least 2 (one per layer).

4. Every QP backend (``--backends``: clarabel, the reference, piqp, dense) and slack structure
   (``--slacks``: per_step, the paper's; per_family, one slack per constraint family) side by
   side in one run, interleaved per instance: AM and joint median time per MPC step, the
   speed-up, the cost gap, and the same-optimum check against Clarabel with the same slack
   structure (final J within 1e-6 relative, or max |du| <= 1e-4 over v_c and theta_dd): the
   share of the instances Clarabel solved, a failure of the backend counting as another
   optimum; instances Clarabel failed on have no reference and are left out (the table says
   how many).
   "lib": the time inside the solver library's own calls (Clarabel's, PIQP's or DAQP's
   update and solve, compiled code) per MPC step, median: the step with the condensing and
   every line of Python around the QPs compiled away would cost at least this.

    python benchmarks/am_vs_joint.py                # ~2-4 min on 2 cores
    python benchmarks/am_vs_joint.py --stride 1 --out /tmp/am_vs_joint.json
    python benchmarks/am_vs_joint.py --init warm --velocity-trust 1 3 10   # joint's v_c trust region
    python benchmarks/am_vs_joint.py --init warm --backends clarabel dense --slacks per_step per_family
    python benchmarks/am_vs_joint.py --init warm --backends dense --slacks per_family --am-max-iterations 1
    python benchmarks/am_vs_joint.py --init warm --backends clarabel --slacks per_step \
        --am-iteration '{"max_iterations": 25, "epsilon": 1e-4, "heading_trust_rad": 0.4}'
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from _options import config_range, config_value, integer, json_object  # a sibling module

import av_mpc_env  # noqa: F401  (registers the scenarios)
from agents import make_agent
from agents.am_mpc.config import AMConfig, IterationConfig, load_am_config
from agents.am_mpc.joint import JointSCP, SolveInfo
from agents.am_mpc.model import Instance, MotionModel, Plan
from agents.am_mpc.mpc import AlternatingMinimization
from agents.qp import CHAINS
from av_mpc_env.config import ConfigError

SCENARIOS = ("lane-change", "leader-braking", "overtaking", "cut-in", "rear-approach")
ENV_CONFIG = {
    "observation": {"type": "scene"},
    "action": {"mode": "velocity"},
    "ego": {"actuator": {"model": "first_order", "tau_s": 0.5}},
}
AGENT_CONFIG: dict[str, Any] = {"actuator": {"model": "first_order", "tau_s": 0.5}}
SLACKS = ("per_step", "per_family", "per_block")


def record(scenarios: tuple[str, ...], stride: int, seeds: tuple[int, ...]) -> list[dict]:
    """Closed-loop am-mpc runs; every ``stride``-th (instance, guess) with its scenario."""
    problems = []
    agent: Any = make_agent("am-mpc", AGENT_CONFIG)  # an AMAgent: its last_instance and mpc are read
    for scenario in scenarios:
        for seed in seeds:
            env_id = f"av_mpc_env/{scenario}{'-randomized' if seed else ''}-v0"
            env = gym.make(env_id, config=ENV_CONFIG)
            obs, info = env.reset(seed=seed)
            agent.reset(env.observation_space, env.action_space, info)
            done, k = False, 0
            while not done:
                action = agent.act(obs)
                inst = agent.last_instance
                if k % stride == 0 and inst is not None and agent.mpc.last_guess is not None:
                    problems.append({"scenario": scenario, "seed": seed, "step": k, "instance": inst,
                                     "guess": agent.mpc.last_guess})
                obs, _r, terminated, truncated, info = env.step(action)
                done = terminated or truncated
                k += 1
            env.close()
    return problems


def solve_all(problems: list[dict], init: str, stop_when_collision_free: bool = False,
              velocity_trust_mps: float | None = None, backend: str = "clarabel",
              slack: str = "per_step") -> list[dict]:
    """Solve each problem with AM and joint (interleaved, so machine noise hits both)."""
    return solve_combos(problems, init, {"": (backend, slack)}, stop_when_collision_free, velocity_trust_mps)[""]


class TwoStartAM:
    """AM solved twice, from the given guess and from the lane-following plan, the plan with
    the lower J kept and both solves' counters summed: a change of terms for the cost criterion
    (a fixed point of both layers from a swerving guess is left by a start in lane; see the
    README), at the price of a second AM solve. With ``--init cold`` both starts coincide."""

    def __init__(self, am: AlternatingMinimization) -> None:
        self.am = am

    def solve(self, inst: Instance, guess: Plan) -> tuple[Plan, SolveInfo]:
        plan, info = self.am.solve(inst, guess)
        other, other_info = self.am.solve(inst, self.am.model.lane_following_plan(inst))
        best, best_info, rest = (other, other_info, info) if other_info.cost < info.cost else (plan, info, other_info)
        best_info.add_work(rest)
        return best, best_info


def solve_combos(problems: list[dict], init: str, combos: dict[str, tuple[str, str]],
                 stop_when_collision_free: bool = False, velocity_trust_mps: float | None = None,
                 am_max_iterations: int | None = None, slack_blocks: int | None = None,
                 am_iteration: dict | None = None, am_second_start: bool = False) -> dict[str, list[dict]]:
    """AM and joint for every (backend, slack structure) combo, interleaved per instance.

    :param am_max_iterations: AM's iteration cap (``iteration.max_iterations``; None: the
        agent config's); the joint SCP keeps the config's.
    :param am_iteration: other overrides of AM's ``iteration`` settings (e.g. ``epsilon``,
        ``heading_trust_rad``); the joint SCP keeps the config's.
    :param am_second_start: AM as :class:`TwoStartAM`.
    :param slack_blocks: the blocks of ``per_block`` (None: the agent config's).
    """
    iteration: dict = {"stop_when_collision_free": stop_when_collision_free}
    if velocity_trust_mps is not None:  # the joint SCP's trust region on v_c (AM has none)
        iteration["velocity_trust_mps"] = velocity_trust_mps
    solvers: dict[str, tuple[MotionModel, AlternatingMinimization | TwoStartAM, JointSCP]] = {}
    for label, (backend, slack) in combos.items():
        config = dict(AGENT_CONFIG, iteration=dict(iteration, backend=backend), slack_structure=slack)
        if slack_blocks is not None:
            config["slack_blocks"] = slack_blocks
        model = MotionModel(load_am_config(config))
        am_model = model
        am_overrides = dict(am_iteration or {})
        if am_max_iterations is not None:
            am_overrides["max_iterations"] = am_max_iterations
        if am_overrides:
            am_model = MotionModel(load_am_config(dict(config, iteration={**config["iteration"], **am_overrides})))
        plain = AlternatingMinimization(am_model)
        solvers[label] = (model, TwoStartAM(plain) if am_second_start else plain, JointSCP(model))
    # First solves include the set-up (a layer per number of present obstacles, CVXPY's
    # canonicalization: seconds): one untimed solve per obstacle count in the recording.
    by_count = {int(np.count_nonzero(p["instance"].obstacles.present)): p for p in problems}
    for _model, am, joint in solvers.values():
        for warm in by_count.values():
            am.solve(warm["instance"], warm["guess"])
            joint.solve(warm["instance"], warm["guess"])
    rows: dict[str, list[dict]] = {label: [] for label in combos}
    for p in problems:
        inst = p["instance"]
        for label, (model, am, joint) in solvers.items():
            guess = p["guess"] if init == "warm" else model.lane_following_plan(inst)
            row = {"scenario": p["scenario"], "seed": p["seed"], "step": p["step"]}
            for name, solver in (("am", am), ("joint", joint)):
                t0, c0 = time.perf_counter(), time.process_time()
                plan, info = solver.solve(inst, guess)
                row[f"{name}_ms"] = (time.perf_counter() - t0) * 1e3
                row[f"{name}_cpu_ms"] = (time.process_time() - c0) * 1e3  # robust to a loaded machine
                row[f"{name}_qp_ms"] = info.qp_time_s * 1e3  # inside the QP backends only
                row[f"{name}_native_ms"] = info.qp_native_time_s * 1e3  # inside the solver libraries' calls
                row[f"{name}_ok"] = info.ok
                row[f"{name}_iterations"] = info.iterations
                row[f"{name}_qp_solves"] = info.qp_solves
                row[f"{name}_cost"] = info.cost
                row[f"{name}_u"] = np.concatenate([plan.v_c, plan.theta_dd])
            rows[label].append(row)
    return rows


def same_optimum(rows: list[dict], reference: list[dict]) -> dict[str, float]:
    """Share of instances where AM (joint) reaches the reference's optimum: final J within
    1e-6 relative (floor 1), or max |du| <= 1e-4 over (v_c, theta_dd).

    The share is over the instances the reference solved: where the reference failed there is
    no optimum to compare with (left out; NaN if it failed on all). A failure of ``rows`` on
    an instance the reference solved counts as a different optimum (skipping it would report
    a backend that fails on 9 of 10 instances as agreeing on 100 %).
    """
    out = {}
    for name in ("am", "joint"):
        same = []
        for r, ref in zip(rows, reference):
            if not ref[f"{name}_ok"]:
                continue
            if not r[f"{name}_ok"]:
                same.append(False)
                continue
            dj = abs(r[f"{name}_cost"] - ref[f"{name}_cost"]) / max(abs(ref[f"{name}_cost"]), 1.0)
            du = float(np.max(np.abs(r[f"{name}_u"] - ref[f"{name}_u"])))
            same.append(dj <= 1e-6 or du <= 1e-4)
        out[name] = float(np.mean(same)) if same else float("nan")
    return out


def summarize(rows: list[dict]) -> dict:
    ok = [r for r in rows if r["am_ok"] and r["joint_ok"]]
    out: dict[str, Any] = {"instances": len(rows), "both_solved": len(ok)}
    for name in ("am", "joint"):
        ms = np.array([r[f"{name}_ms"] for r in ok])
        cpu = np.array([r[f"{name}_cpu_ms"] for r in ok])
        out[name] = {
            "cpu_ms_median": float(np.median(cpu)),
            "cpu_ms_p95": float(np.percentile(cpu, 95)),
            "solve_ms_median": float(np.median(ms)),
            "solve_ms_p95": float(np.percentile(ms, 95)),
            "solve_ms_mean": float(ms.mean()),
            "qp_ms_median": float(np.median([r[f"{name}_qp_ms"] for r in ok])),
            "qp_ms_mean": float(np.mean([r[f"{name}_qp_ms"] for r in ok])),
            # inside the solver library's own (compiled) calls only: what the step would cost
            # with the condensing and all Python around the QPs compiled away
            "native_ms_median": float(np.median([r[f"{name}_native_ms"] for r in ok])),
            "native_ms_mean": float(np.mean([r[f"{name}_native_ms"] for r in ok])),
            # mean time of one QP: total solver time / total QPs
            "ms_per_qp": float(sum(r[f"{name}_qp_ms"] for r in ok) / sum(r[f"{name}_qp_solves"] for r in ok)),
            "iterations_mean": float(np.mean([r[f"{name}_iterations"] for r in ok])),
            "qp_solves_mean": float(np.mean([r[f"{name}_qp_solves"] for r in ok])),
            "cost_median": float(np.median([r[f"{name}_cost"] for r in ok])),
            "failures": int(sum(not r[f"{name}_ok"] for r in rows)),
        }
    am_c = np.array([r["am_cost"] for r in ok])
    jt_c = np.array([r["joint_cost"] for r in ok])
    # relative cost gap with an absolute floor (J near 0 in steady cruise)
    gap = (am_c - jt_c) / np.maximum(np.abs(jt_c), 1.0)
    out["cost_gap_am_vs_joint"] = {
        "median_pct": float(np.median(gap) * 100),
        "p95_pct": float(np.percentile(gap, 95) * 100),
        "mean_pct": float(np.mean(gap) * 100),
        "total_cost_ratio": float(am_c.sum() / jt_c.sum()),
        "share_within_1pct_or_better": float(np.mean(gap <= 0.01)),
        "share_am_better": float(np.mean(gap < -1e-6)),
    }
    out["speedup_median"] = out["joint"]["solve_ms_median"] / out["am"]["solve_ms_median"]
    out["speedup_p95"] = out["joint"]["solve_ms_p95"] / out["am"]["solve_ms_p95"]
    out["speedup_per_instance_median"] = float(np.median([r["joint_ms"] / r["am_ms"] for r in ok]))
    out["speedup_cpu_median"] = out["joint"]["cpu_ms_median"] / out["am"]["cpu_ms_median"]
    # The QP solver's share alone (no Python around the QPs): what AM's structure can change.
    am, jt = out["am"], out["joint"]
    out["speedup_qp_only_mean"] = jt["qp_ms_mean"] / am["qp_ms_mean"]
    out["speedup_native_mean"] = jt["native_ms_mean"] / am["native_ms_mean"]
    out["speedup_native_median"] = jt["native_ms_median"] / am["native_ms_median"]
    out["layer_vs_joint_qp_time"] = am["ms_per_qp"] / jt["ms_per_qp"]
    # QPs per step AM could afford, at its measured time per QP, to spend half the joint's
    # solver time; AM needs at least 2 (one per layer), the joint at least 1.
    out["am_qp_budget_for_2x"] = 0.5 * jt["qp_ms_mean"] / am["ms_per_qp"]
    out["load_avg_1min"] = os.getloadavg()[0]
    by: dict[str, dict[str, float]] = {}
    for s in sorted({r["scenario"] for r in ok}):
        sub = [r for r in ok if r["scenario"] == s]
        g = np.array([(r["am_cost"] - r["joint_cost"]) / max(abs(r["joint_cost"]), 1.0) for r in sub])
        by[s] = {
            "n": len(sub),
            "am_ms_median": float(np.median([r["am_ms"] for r in sub])),
            "joint_ms_median": float(np.median([r["joint_ms"] for r in sub])),
            "cost_gap_median_pct": float(np.median(g) * 100),
            "share_within_1pct_or_better": float(np.mean(g <= 0.01)),
        }
    out["by_scenario"] = by
    return out


def print_summary(key: str, s: dict) -> None:
    """The detailed report of one (init, backend, slack) combination."""
    print(f"\n== init: {key} ({s['both_solved']}/{s['instances']} solved by both)")
    print(f"{'':8s}{'median ms':>10s}{'p95 ms':>9s}{'CPU med':>9s}{'CPU p95':>9s}{'iters':>7s}{'QPs':>6s}{'fail':>6s}")
    for name in ("am", "joint"):
        r = s[name]
        print(f"{name:8s}{r['solve_ms_median']:10.1f}{r['solve_ms_p95']:9.1f}{r['cpu_ms_median']:9.1f}"
              f"{r['cpu_ms_p95']:9.1f}{r['iterations_mean']:7.2f}{r['qp_solves_mean']:6.2f}{r['failures']:6d}")
    print(f"inside the QP backend only: AM {s['am']['qp_ms_mean']:.1f} ms/step ({s['am']['ms_per_qp']:.2f} ms per layer QP), "
          f"joint {s['joint']['qp_ms_mean']:.1f} ms/step ({s['joint']['ms_per_qp']:.2f} ms per QP): "
          f"joint/AM {s['speedup_qp_only_mean']:.2f}x; a layer QP costs {s['layer_vs_joint_qp_time']:.2f} of a joint QP")
    print(f"inside the solver library's calls only: AM median {s['am']['native_ms_median']:.2f} ms/step "
          f"(mean {s['am']['native_ms_mean']:.2f}), joint median {s['joint']['native_ms_median']:.2f} "
          f"(mean {s['joint']['native_ms_mean']:.2f}): joint/AM {s['speedup_native_median']:.2f}x median, "
          f"{s['speedup_native_mean']:.2f}x mean")
    print(f"  for 2x on solver time alone AM could afford {s['am_qp_budget_for_2x']:.2f} QPs per step "
          f"(it needs >= 2, one per layer; it used {s['am']['qp_solves_mean']:.2f})")
    g = s["cost_gap_am_vs_joint"]
    print(f"speed-up joint/AM: median {s['speedup_median']:.2f}x, p95 {s['speedup_p95']:.2f}x, "
          f"per-instance median {s['speedup_per_instance_median']:.2f}x, CPU median {s['speedup_cpu_median']:.2f}x "
          f"(load {s['load_avg_1min']:.1f})")
    print(f"cost gap AM vs joint: median {g['median_pct']:+.2f} %, p95 {g['p95_pct']:+.2f} %, "
          f"within 1 % or better: {100 * g['share_within_1pct_or_better']:.0f} %, "
          f"AM better: {100 * g['share_am_better']:.0f} %, total-cost ratio {g['total_cost_ratio']:.4f}")
    for sc, b in s["by_scenario"].items():
        print(f"  {sc:15s} n={b['n']:3d}  AM {b['am_ms_median']:5.1f} ms  joint {b['joint_ms_median']:5.1f} ms  "
              f"gap {b['cost_gap_median_pct']:+.2f} %  within 1 %: {100 * b['share_within_1pct_or_better']:.0f} %")


def print_table(report: dict, init: str, trust: float | None, combos: dict) -> None:
    """Every backend and slack structure side by side (same run, same instances)."""
    base = init if trust is None else f"{init}, joint velocity trust {trust:g} m/s"
    print(f"\n== side by side, init {base}: median ms per MPC step; same = same optimum as Clarabel "
          f"(share of the instances Clarabel solved; a failure counts as not the same)")
    print(f"{'backend / slack':<28s}{'AM ms':>8s}{'joint ms':>9s}{'joint/AM':>9s}{'AM QP ms':>9s}{'jt QP ms':>9s}"
          f"{'AM QPs':>7s}{'jt QPs':>7s}{'<=1 %':>7s}{'AM same':>8s}{'jt same':>8s}{'AM lib ms':>10s}{'lib jt/AM':>10s}")
    for label in combos:
        s = report[f"{base}, {label}"]
        same = s["same_optimum_as_clarabel"]
        print(f"{label:<28s}{s['am']['solve_ms_median']:8.1f}{s['joint']['solve_ms_median']:9.1f}"
              f"{s['speedup_median']:9.2f}{s['am']['ms_per_qp']:9.2f}{s['joint']['ms_per_qp']:9.2f}"
              f"{s['am']['qp_solves_mean']:7.2f}{s['joint']['qp_solves_mean']:7.2f}"
              f"{100 * s['cost_gap_am_vs_joint']['share_within_1pct_or_better']:6.0f}%"
              f"{100 * same['am']:7.0f}%{100 * same['joint']:7.0f}%"
              f"{s['am']['native_ms_median']:10.2f}{s['speedup_native_median']:10.2f}")
    for slack in dict.fromkeys(sl for _b, sl in combos.values()):
        ref = report[f"{base}, clarabel / {slack}"]
        if ref["am"]["failures"] or ref["joint"]["failures"]:  # no reference optimum there
            print(f"  Clarabel / {slack} failed on {ref['am']['failures']} (AM) and {ref['joint']['failures']} (joint) "
                  f"of {ref['instances']} instances: left out of that slack structure's same columns")


def build_parser() -> argparse.ArgumentParser:
    """The command line; every count, name and range is checked while parsing (before the
    minutes of recording and solving)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--stride", type=integer(1), default=3, help="record every k-th decision step (k >= 1)")
    parser.add_argument("--seeds", type=integer(0), nargs="+", default=[0], help="0 = nominal, >0 = randomized draw")
    parser.add_argument("--init", choices=("warm", "cold", "both"), default="both")
    parser.add_argument("--problems", type=Path, default=None, help="reuse a recorded pickle")
    parser.add_argument("--save-problems", type=Path, default=None)
    parser.add_argument("--stop-when-collision-free", action="store_true",
                        help="both solvers also stop once collision free (the paper's loop clause)")
    parser.add_argument("--velocity-trust", type=config_value(IterationConfig, "velocity_trust_mps",
                                                              "am-mpc iteration.velocity_trust_mps"),
                        nargs="+", default=[None],
                        help="joint SCP trust region(s) on v_c [m/s], in "
                             f"{config_range(IterationConfig, 'velocity_trust_mps')} (default: the agent config's 3.0)")
    parser.add_argument("--backends", nargs="+", default=["clarabel", "piqp", "dense"], choices=CHAINS, metavar="CHAIN",
                        help=f"QP backends to compare ({', '.join(CHAINS)}); clarabel is the reference")
    parser.add_argument("--slacks", nargs="+", default=["per_step", "per_family"], choices=SLACKS, metavar="SLACK",
                        help=f"slack structures to compare ({', '.join(SLACKS)})")
    parser.add_argument("--am-max-iterations", type=config_value(IterationConfig, "max_iterations",
                                                                 "am-mpc iteration.max_iterations"), default=None,
                        help=f"cap AM's iterations, in {config_range(IterationConfig, 'max_iterations')} (one angular "
                             "+ one velocity QP each; the joint keeps its cap): what fewer QPs per step buy and cost")
    parser.add_argument("--am-iteration", type=json_object, default=None, metavar="JSON",
                        help="overrides of AM's iteration settings, e.g. '{\"epsilon\": 1e-4, \"heading_trust_rad\": 0.4}' "
                             "(the joint keeps the agent config's)")
    parser.add_argument("--am-second-start", action="store_true",
                        help="AM also from the lane-following plan, the lower J kept (both solves timed): what the "
                             "cost criterion would take")
    parser.add_argument("--slack-blocks", type=config_value(AMConfig, "slack_blocks", "am-mpc slack_blocks"), default=None,
                        help=f"blocks of the per_block slack structure, in {config_range(AMConfig, 'slack_blocks')} "
                             "and at most the horizon (default: the agent config's 5)")
    parser.add_argument("--out", type=Path, default=Path("/tmp/am_vs_joint.json"))
    return parser


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The options, with AM's config built once now: an unknown or out-of-range key of
    ``--am-iteration``, or ``--slack-blocks`` beyond the horizon, is an argument error here
    rather than a traceback after the recording."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.problems is not None and not args.problems.is_file():
        parser.error(f"argument --problems: no such file: {args.problems}")
    try:
        load_am_config(dict(AGENT_CONFIG, iteration=args.am_iteration or {}))
    except ConfigError as exc:
        parser.error(f"argument --am-iteration: {exc}")
    if args.slack_blocks is not None:
        try:
            load_am_config(dict(AGENT_CONFIG, slack_structure="per_block", slack_blocks=args.slack_blocks))
        except ConfigError as exc:
            parser.error(f"argument --slack-blocks: {exc}")
    return args


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    if args.problems is not None:
        problems = pickle.loads(args.problems.read_bytes())
    else:
        t0 = time.perf_counter()
        problems = record(SCENARIOS, args.stride, tuple(args.seeds))
        print(f"recorded {len(problems)} problem instances in {time.perf_counter() - t0:.0f} s")
    if args.save_problems is not None:
        args.save_problems.write_bytes(pickle.dumps(problems))
    report = {"problems": len(problems), "stride": args.stride, "seeds": args.seeds, "slack_blocks": args.slack_blocks,
              "stop_when_collision_free": args.stop_when_collision_free, "am_max_iterations": args.am_max_iterations,
              "am_iteration": args.am_iteration, "am_second_start": args.am_second_start}
    inits = ("warm", "cold") if args.init == "both" else (args.init,)
    backends = ["clarabel"] + [b for b in args.backends if b != "clarabel"]  # the reference first
    combos = {f"{b} / {sl}": (b, sl) for sl in args.slacks for b in backends}
    for init, trust in ((i, t) for t in args.velocity_trust for i in inits):
        all_rows = solve_combos(problems, init, combos, args.stop_when_collision_free, trust, args.am_max_iterations,
                                args.slack_blocks, args.am_iteration, args.am_second_start)
        for label, rows in all_rows.items():
            key = init if trust is None else f"{init}, joint velocity trust {trust:g} m/s"
            key = key if len(combos) == 1 else f"{key}, {label}"
            report[key] = summarize(rows)
            ref = all_rows[f"clarabel / {combos[label][1]}"]
            report[key]["same_optimum_as_clarabel"] = same_optimum(rows, ref)
            print_summary(key, report[key])
        if len(combos) > 1:
            print_table(report, init, trust, combos)
    args.out.write_text(json.dumps(report, indent=2))
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
