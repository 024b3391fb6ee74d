"""Per-decision-step CPU time of every benchmark agent on two checkouts (old against new).

Each agent x scenario x seed episode runs in a fresh subprocess per checkout (``PYTHONPATH``
and the working directory pointing at that checkout, one BLAS/torch thread), old and new
interleaved with alternating order (ABBA), so load drift on the shared machine hits both
alike. Each episode is the checkout's own ``agents.evaluation.runner.run_episode`` with the
``benchmark`` experiment's env config of that checkout; ``agent.act`` is timed with
``time.process_time`` (this process's CPU time, what an unloaded core would need) by one
wrapper installed the same way in both checkouts (older checkouts' runners time wall time
only, so their own step timing cannot be reused). Prints per agent and scenario the median
and p95 CPU ms per step old / new and their ratio, and per agent the ratio over all its steps.

    PYTHONPATH=. python benchmarks/step_time_regression.py --old /work/old-9a2a8e8 --new .
    PYTHONPATH=. python benchmarks/step_time_regression.py --old . --new . --agents am-mpc \\
        --scenarios cut-in --new-config '{"am-mpc": {"iteration": {"lane_change_start": false}}}'

Agents and scopes come from the new checkout's ``configs/experiments/benchmark.yaml`` (an
entry's ``scenarios``, else all of the experiment's); RL agents (``ppo``, ``sac``) load
training seed 0 from the new checkout's ``models/`` in both runs and run only where that model
exists. Seeds > 0 with the experiment's ``randomized: true`` draw the randomized variants.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from _options import integer, json_object  # a sibling module; imports no agents

DEFAULT_AGENTS = ("idm", "pd", "speed-shaping-mpc", "speed-shaping-mpc-constant-slack", "mpc-no-penalty",
                  "am-mpc", "am-mpc-no-actuator", "joint-mpc", "ppo", "sac")
RL_AGENTS = ("ppo", "sac")
#: agents whose episodes cost 10-20 CPU-s: run --slow-repeats times per seed, the others --repeats
SLOW_AGENTS = ("am-mpc", "am-mpc-no-actuator", "joint-mpc")
#: what a worker prints before its JSON result (its other output, e.g. warnings, is ignored)
RESULT_TAG = "STEP_TIME_RESULT "
#: the acceptance bound of issue 10: no agent's median step time grows by more than this
MAX_RATIO = 1.2


def scopes(checkout: Path) -> dict[str, list[str]]:
    """Agent -> its scenarios in ``checkout``'s benchmark experiment (entry order)."""
    exp = yaml.safe_load((checkout / "configs" / "experiments" / "benchmark.yaml").read_text())
    out: dict[str, list[str]] = {}
    for entry in exp["agents"]:
        spec = {"agent": entry} if isinstance(entry, str) else entry
        out[spec["agent"]] = list(spec.get("scenarios") or exp["scenarios"])
    return out


def worker(spec: dict[str, Any]) -> dict[str, Any]:
    """One episode in this process (``agents`` imported from ``PYTHONPATH``): per-step times."""
    # imported here, in the worker only: from the checkout on its PYTHONPATH (the parent never imports them)
    import agents
    from agents.evaluation import runner
    from agents.evaluation.experiment import AgentSpec, load_experiment

    cpu_s: list[float] = []
    wall_s: list[float] = []
    make = runner.make_agent
    profile = cProfile.Profile() if spec.get("profile") else None

    def make_timed(name: str, config: dict[str, Any] | None = None):
        agent = make(name, config)
        act = agent.act

        def timed_act(obs):
            if profile is not None:
                profile.enable()
            t0, c0 = time.perf_counter(), time.process_time()
            action = act(obs)
            cpu_s.append(time.process_time() - c0)
            if profile is not None:
                profile.disable()
            wall_s.append(time.perf_counter() - t0)
            return action

        setattr(agent, "act", timed_act)  # noqa: B010 - an instance attribute over the method: run_episode calls this one
        return agent

    runner.make_agent = make_timed  # run_episode looks make_agent up in its module at call time
    exp = load_experiment("benchmark")
    scenario = spec["scenario"]
    task = runner.EpisodeTask(scenario=scenario, seed=spec["seed"],
                              agent=AgentSpec(agent=spec["agent"], config=spec["config"]),
                              randomized=exp.randomized, env_config=exp.env_config(scenario),
                              scenario_entry=exp.scenario_entry(scenario))
    c0 = time.process_time()
    result = runner.run_episode(task)
    if profile is not None:
        profile.dump_stats(spec["profile"])
    return {"agents_file": agents.__file__, "cpu_s": cpu_s, "wall_s": wall_s,
            "episode_cpu_s": time.process_time() - c0, "row": result.row}


def run_one(checkout: Path, spec: dict[str, Any]) -> dict[str, Any]:
    """``worker(spec)`` in a subprocess on ``checkout`` (inherits this process's niceness)."""
    env = dict(os.environ, PYTHONPATH=str(checkout), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               MKL_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", json.dumps(spec)],
                          cwd=checkout, env=env, capture_output=True, text=True, check=False)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith(RESULT_TAG)]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"{checkout} {spec}: exit {proc.returncode}\n{proc.stderr[-3000:]}")
    out = json.loads(lines[-1][len(RESULT_TAG):])
    if not Path(out["agents_file"]).resolve().is_relative_to(checkout.resolve()):
        raise RuntimeError(f"{checkout}: imported agents from {out['agents_file']}, not from the checkout")
    return out


def summary(cpu_s: list[float]) -> tuple[float, float]:
    """(median, p95) of per-step CPU times [ms]."""
    ms = np.asarray(cpu_s) * 1e3
    return float(np.median(ms)), float(np.percentile(ms, 95))

Cell = tuple[str, str, int]  # (agent, scenario, seed), one episode per checkout


def plan_cells(args: argparse.Namespace, scope: dict[str, list[str]], models: Path) -> list[Cell]:
    """The episodes to run, each repeated ``--repeats`` (``--slow-repeats``) times."""
    cells: list[Cell] = []
    for agent in args.agents:
        for scenario in scope[agent]:
            if args.scenarios and scenario not in args.scenarios:
                continue
            if agent in RL_AGENTS and not (models / f"{agent}-{scenario}-seed0.zip").is_file():
                print(f"skip {agent} {scenario}: no {models}/{agent}-{scenario}-seed0.zip")
                continue
            repeats = args.slow_repeats if agent in SLOW_AGENTS else args.repeats
            cells += [(agent, scenario, seed) for seed in args.seeds for _ in range(repeats)]
    return cells


def run_cells(args: argparse.Namespace, cells: list[Cell], old: Path, new: Path,
              models: Path) -> tuple[dict[tuple[str, str, str], list[float]], list[dict[str, Any]]]:
    """Every cell on both checkouts, old/new order alternating: per (agent, scenario, side)
    the CPU seconds of every step, and one record per episode."""
    times: dict[tuple[str, str, str], list[float]] = {}
    episodes = []
    for i, (agent, scenario, seed) in enumerate(cells):
        sides = [("old", old, args.old_config), ("new", new, args.new_config)]
        for side, checkout, overrides in sides if i % 2 == 0 else sides[::-1]:
            config = dict(overrides.get(agent, {}))
            if agent in RL_AGENTS:
                config = {"model_dir": str(models), "seed": 0, **config}
            spec = {"agent": agent, "scenario": scenario, "seed": seed, "config": config}
            if args.profile:
                args.profile.mkdir(parents=True, exist_ok=True)
                spec["profile"] = str((args.profile / f"{side}-{agent}-{scenario}-{seed}-{i}.prof").resolve())
            out = run_one(checkout, spec)
            times.setdefault((agent, scenario, side), []).extend(out["cpu_s"])
            med, p95 = summary(out["cpu_s"])
            episodes.append({"side": side, "agent": agent, "scenario": scenario, "seed": seed,
                             "cpu_ms_median": med, "cpu_ms_p95": p95, "episode_cpu_s": out["episode_cpu_s"],
                             "row": out["row"]})
            print(f"  {side} {agent:33s} {scenario:15s} seed {seed}: {len(out['cpu_s'])} steps, "
                  f"CPU median {med:7.2f} ms, p95 {p95:7.2f} ms, episode {out['episode_cpu_s']:5.1f} s CPU "
                  f"(load {os.getloadavg()[0]:.1f})", flush=True)
    return times, episodes


def ratio_table(cells: list[Cell], times: dict[tuple[str, str, str], list[float]], wall_s: float) -> list[dict[str, Any]]:
    """Print and return per agent and scenario (and "all" of an agent's steps) the median and
    p95 CPU ms per step old / new and their ratios."""
    rows = []
    header = (f"{'agent':33s} {'scenario':15s} {'steps o/n':>9s} {'median old':>10s} {'new':>7s} {'ratio':>6s}"
              f" {'p95 old':>8s} {'new':>7s} {'ratio':>6s}")
    print(f"\nCPU ms per decision step (one run, {wall_s:.0f} s wall, "
          f"load {os.getloadavg()[0]:.1f}; ! = median ratio > {MAX_RATIO})\n{header}")
    for agent in dict.fromkeys(a for a, _s, _seed in cells):
        agent_scenarios = list(dict.fromkeys(s for a, s, _seed in cells if a == agent))
        for scenario in [*agent_scenarios, "all"]:
            pick = agent_scenarios if scenario == "all" else [scenario]
            o = [t for s in pick for t in times[(agent, s, "old")]]
            n = [t for s in pick for t in times[(agent, s, "new")]]
            (mo, po), (mn, pn) = summary(o), summary(n)
            row = {"agent": agent, "scenario": scenario, "steps_old": len(o), "steps_new": len(n),
                   "median_old_ms": mo, "median_new_ms": mn, "median_ratio": mn / mo,
                   "p95_old_ms": po, "p95_new_ms": pn, "p95_ratio": pn / po}
            rows.append(row)
            flag = " !" if mn / mo > MAX_RATIO else ""
            print(f"{agent:33s} {scenario:15s} {len(o):4d}/{len(n):<4d} {mo:10.3f} {mn:7.3f} {mn / mo:6.2f}"
                  f" {po:8.3f} {pn:7.3f} {pn / po:6.2f}{flag}")
    return rows


def build_parser() -> argparse.ArgumentParser:
    """The command line (counts checked while parsing; the agents and scenarios against the new
    checkout's benchmark experiment in :func:`parse_args`)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--old", type=Path, help="the reference checkout")
    parser.add_argument("--new", type=Path, default=Path("."), help="the checkout under test")
    parser.add_argument("--agents", nargs="+", default=list(DEFAULT_AGENTS),
                        help="agents of the new checkout's benchmark experiment")
    parser.add_argument("--scenarios", nargs="+", help="only these (default: each agent's benchmark scope)")
    parser.add_argument("--seeds", type=integer(0), nargs="+", default=[100], help="episode seeds (>= 0)")
    parser.add_argument("--repeats", type=integer(1), default=3,
                        help="episodes per seed and checkout, >= 1 (the same episode again: sub-ms steps need "
                             "several old/new alternations to average out load bursts)")
    parser.add_argument("--slow-repeats", type=integer(1), default=1,
                        help=f"--repeats for {', '.join(SLOW_AGENTS)} (>= 1)")
    parser.add_argument("--old-config", type=json_object, default={},
                        help='agent -> overrides for the old runs, e.g. \'{"am-mpc": {"iteration": {...}}}\'')
    parser.add_argument("--new-config", type=json_object, default={}, help="agent -> overrides for the new runs")
    parser.add_argument("--profile", type=Path,
                        help="write cProfile stats of the act calls to DIR/<side>-<agent>-<scenario>-<seed>-<episode>.prof "
                             "(profiled step times are inflated: not for the ratio table)")
    parser.add_argument("--out", type=Path, default=Path("/tmp/step_time_regression.json"))
    return parser


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The options; the checkouts, agents and scenarios checked before any episode (a name that
    is not in the new checkout's benchmark experiment would otherwise end in a KeyError, or, for
    a scenario, run nothing)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.worker:
        return args
    if args.old is None:
        parser.error("--old is required")
    for flag, checkout in (("--old", args.old), ("--new", args.new)):
        if not (checkout / "agents").is_dir():
            parser.error(f"argument {flag}: {checkout} is not a checkout of av-mpc (no agents/ folder)")
    if not (args.new / "configs" / "experiments" / "benchmark.yaml").is_file():
        parser.error(f"argument --new: {args.new} has no configs/experiments/benchmark.yaml")
    scope = scopes(args.new.resolve())
    unknown = [a for a in args.agents if a not in scope]
    if unknown:
        parser.error(f"argument --agents: {', '.join(map(repr, unknown))} not in the benchmark experiment of "
                     f"{args.new}; choose from {', '.join(scope)}")
    run = dict.fromkeys(s for a in args.agents for s in scope[a])
    unknown = [s for s in args.scenarios or () if s not in run]
    if unknown:
        parser.error(f"argument --scenarios: {', '.join(map(repr, unknown))} not in the scope of the agents run; "
                     f"choose from {', '.join(run)}")
    return args


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    if args.worker:
        print(RESULT_TAG + json.dumps(worker(json.loads(args.worker))))
        return
    old, new = args.old.resolve(), args.new.resolve()
    models = new / "models"
    cells = plan_cells(args, scopes(new), models)
    print(f"{len(cells)} episodes per checkout; old {old}, new {new}; load {os.getloadavg()[0]:.1f}")
    t_start = time.perf_counter()
    times, episodes = run_cells(args, cells, old, new, models)
    rows = ratio_table(cells, times, time.perf_counter() - t_start)
    args.out.write_text(json.dumps({"old": str(old), "new": str(new), "seeds": args.seeds,
                                    "old_config": args.old_config, "new_config": args.new_config,
                                    "rows": rows, "episodes": episodes}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
