"""am-mpc compute time per decision step in closed loop (and the episode metrics).

Runs the agents on the av_mpc_env scenarios (``scene`` observation, velocity mode, the ego's
first-order actuator with tau = ``--tau``) and reports per agent and scenario the time of
``agent.act`` per decision step (median, p95, max over all steps), the MPC iterations, the
fallbacks and the main episode metrics. With ``--agents am-mpc am-mpc-no-actuator`` it is the
paper's experiment (identified actuator model vs none, against the same lagged vehicle).

    python benchmarks/am_speed.py                              # am-mpc, 4 scenarios
    python benchmarks/am_speed.py --agents am-mpc am-mpc-no-actuator joint-mpc --seeds 0 1 2
    python benchmarks/am_speed.py --solver cvxpy               # CVXPY's own solve path

Real-time target: median <= 50 ms and p95 <= 100 ms per decision step at N = 50.
Seed 0 is the nominal scenario; seeds > 0 draw the ``-randomized`` variant.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from _options import config_range, config_value, integer, json_object  # a sibling module

import av_mpc_env
from agents import make_agent
from agents.evaluation.runner import StepTimes
from av_mpc_env.actuators import ActuatorConfig

SCENARIOS = ("lane-change", "overtaking", "leader-braking", "cut-in")
#: the agents this script can time: it sets their ``sysid`` and ``iteration.solver``
AGENTS = ("am-mpc", "am-mpc-no-actuator", "joint-mpc")
METRICS = ("collision", "min_front_gap_m", "min_rear_gap_m", "speed_overshoot_pct", "accel_sign_changes",
           "rms_jerk", "rms_accel", "stop_line_overrun_m")


def run_timed_episode(agent, scenario: str, seed: int, env_config: dict) -> tuple[dict, StepTimes, dict]:
    """One episode; returns (episode metrics, the times of every ``act``, the agent's stats)."""
    env_id = f"av_mpc_env/{scenario}{'-randomized' if seed else ''}-v0"
    env = gym.make(env_id, config=env_config)
    obs, info = env.reset(seed=seed)
    agent.reset(env.observation_space, env.action_space, info)
    times = StepTimes()
    done = False
    while not done:
        obs, _r, terminated, truncated, info = env.step(times.act(agent, obs))
        done = terminated or truncated
    env.close()
    return info["episode_metrics"], times, agent.stats().as_dict()


def build_parser() -> argparse.ArgumentParser:
    """The command line (names, seeds and tau checked while parsing, before the episodes)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", nargs="+", default=["am-mpc"], choices=AGENTS, metavar="AGENT",
                        help=f"AM agents (the ones with the identification and iteration settings set here: "
                             f"{', '.join(AGENTS)})")
    names = av_mpc_env.scenario_names()
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=names, metavar="NAME",
                        help=f"scenario names ({', '.join(names)})")
    parser.add_argument("--seeds", type=integer(0), nargs="+", default=[0],
                        help="0 = nominal, > 0 = a randomized draw")
    parser.add_argument("--tau", type=config_value(ActuatorConfig, "tau_s", "env ego.actuator.tau_s"), default=0.5,
                        help=f"the env's actuator time constant [s], in {config_range(ActuatorConfig, 'tau_s')}")
    parser.add_argument("--solver", choices=("fast", "cvxpy"), default="fast")
    parser.add_argument("--agent-config", type=json_object, default={},
                        help='JSON overrides for every agent, e.g. \'{"task": {"corridor": "task_lanes"}}\'')
    parser.add_argument("--out", type=Path, default=Path("/tmp/am_speed.json"))
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    env_config = {
        "observation": {"type": "scene"},
        "action": {"mode": "velocity"},
        "ego": {"actuator": {"model": "first_order", "tau_s": args.tau}},
    }
    report: dict = {"tau_s": args.tau, "solver": args.solver, "agent_config": args.agent_config, "rows": []}
    for name in args.agents:
        all_ms: list[float] = []
        all_cpu: list[float] = []
        for scenario in args.scenarios:
            env_id = f"av_mpc_env/{scenario}-v0"
            # identification on a copy of the env (same id and config), once per agent/scenario
            overrides = dict(args.agent_config)
            overrides["sysid"] = {"env_id": env_id, "env_config": env_config}
            overrides["iteration"] = {**overrides.get("iteration", {}), "solver": args.solver}
            agent = make_agent(name, overrides)
            for seed in args.seeds:
                t0 = time.perf_counter()
                metrics, times, stats = run_timed_episode(agent, scenario, seed, env_config)
                ms = np.asarray(times.wall_s) * 1e3
                cpu = np.asarray(times.cpu_s) * 1e3
                all_ms += ms.tolist()
                all_cpu += cpu.tolist()
                row = {"agent": name, "scenario": scenario, "seed": seed, "steps": len(ms),
                       "ms_median": float(np.median(ms)), "ms_p95": float(np.percentile(ms, 95)),
                       "ms_max": float(ms.max()), "cpu_ms_median": float(np.median(cpu)),
                       "cpu_ms_p95": float(np.percentile(cpu, 95)), "iterations_mean": stats["iterations_mean"],
                       "fallbacks": stats["fallbacks"], "tau_identified_s": stats["actuator_tau_s"],
                       "wall_s": time.perf_counter() - t0}
                row.update({k: float(metrics[k]) for k in METRICS if k in metrics})
                report["rows"].append(row)
                print(f"{name:20s} {scenario:15s} seed {seed}: step {row['ms_median']:5.1f} / {row['ms_p95']:5.1f} / "
                      f"{row['ms_max']:5.1f} ms (median/p95/max; CPU {row['cpu_ms_median']:4.1f} / {row['cpu_ms_p95']:5.1f}), it {row['iterations_mean']:.2f}, "
                      f"fallbacks {row['fallbacks']:.0f}, tau {row['tau_identified_s']:.3f} | "
                      f"coll {row['collision']:.0f} front {row['min_front_gap_m']:.1f} m rear {row['min_rear_gap_m']:.1f} m "
                      f"overshoot {row['speed_overshoot_pct']:.1f} % sign-changes {row['accel_sign_changes']:.0f} "
                      f"rms jerk {row['rms_jerk']:.2f}")
        a, c = np.asarray(all_ms), np.asarray(all_cpu)
        summary = {"median_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95)),
                   "max_ms": float(a.max()), "cpu_median_ms": float(np.median(c)),
                   "cpu_p95_ms": float(np.percentile(c, 95)), "steps": int(a.size),
                   "load_avg_1min": os.getloadavg()[0]}
        report[name] = summary
        print(f"== {name}: {summary['steps']} decision steps, median {summary['median_ms']:.1f} ms, "
              f"p95 {summary['p95_ms']:.1f} ms, max {summary['max_ms']:.1f} ms; CPU median "
              f"{summary['cpu_median_ms']:.1f} ms, p95 {summary['cpu_p95_ms']:.1f} ms; load {summary['load_avg_1min']:.1f} "
              f"(target median <= 50, p95 <= 100)")
    args.out.write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
