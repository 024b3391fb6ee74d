"""End-to-end time of the ``benchmark`` experiment with every MPC on Clarabel against the
fastest *verified* QP backends (issue 13), and what bounds the ratio.

Backend sets (the agents not named keep their config, so their episodes are the same in
every set):

* ``clarabel``: the shipped configs (every MPC on Clarabel).
* ``verified``: the speed-shaping family on ``dense+clarabel``, verified in closed loop
  (``benchmarks/backend_closed_loop.py``); the AM family stays on Clarabel, the fastest backend
  verified for it.
* ``am-dense`` (a change of terms, not verified): ``verified`` plus the AM family on
  ``dense+clarabel`` with ``slack_structure: per_family`` (the AM-vs-joint benchmark's fastest).
* ``am-dense-per-block`` (a change of terms, not verified): the same with ``per_block`` slacks
  (no per_family rear-approach collisions; the slack structure to use on the dense backend).

Two modes:

``--mode sample`` (default): ``--episodes`` seeds per (scenario, agent) cell of the experiment,
one process, after one untimed episode per agent config (the construction a worker pays once
per run: imports, the QP build and its parameter map); then each task runs once per set that
changes its agent, the sets interleaved per task (rotating which runs first) so that machine
load hits every set alike. An agent whose config
is the same in two sets runs once and its time counts for both (same code, same config, same
episode). The end-to-end time of the full run is extrapolated as the summed episode wall time
(agent and env construction included) times ``--target-seeds / --episodes``, divided by the
workers: the runner's efficiency with 2 workers (86-93 %, ``eval_throughput.py``) scales every
set alike, so the ratio of two sets does not depend on it.

``--mode full``: the experiment itself at ``--target-seeds`` seeds and ``--workers`` workers
once per set, one after the other, wall clock as a user sees it (the sample run extrapolates
about 75 min per set at 30 seeds on the 2-vCPU machine: run it on an idle one).

    PYTHONPATH=. python benchmarks/benchmark_backends.py --episodes 3
    PYTHONPATH=. python benchmarks/benchmark_backends.py --mode full --target-seeds 30 --workers 2

Amdahl's bound, printed in sample mode: with the AM family on Clarabel in both sets, no backend
of the other agents can make the run faster than ``T_clarabel / T_AM``.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from dataclasses import replace

from _options import (  # a sibling module
    config_range,
    config_value,
    experiment_ref,
    integer,
    scenario_ref,
)
from backend_closed_loop import backend_config

from agents.evaluation.experiment import AgentSpec, Experiment, load_experiment, select_agents, with_overrides
from agents.evaluation.runner import run_episode, run_tasks, tasks_of
from av_mpc_env.config import ConfigError, deep_merge

SPEED_SHAPING = ("speed-shaping-mpc", "speed-shaping-mpc-constant-slack", "mpc-no-penalty")
AM_FAMILY = ("am-mpc", "am-mpc-no-actuator", "joint-mpc")


#: per set: agent name -> config override
SETS: dict[str, dict[str, dict]] = {
    "clarabel": {},
    "verified": {a: backend_config(a, "dense+clarabel") for a in SPEED_SHAPING},
    "am-dense": {
        **{a: backend_config(a, "dense+clarabel") for a in SPEED_SHAPING},
        **{a: deep_merge(backend_config(a, "dense+clarabel"), {"slack_structure": "per_family"}) for a in AM_FAMILY},
    },
    "am-dense-per-block": {
        **{a: backend_config(a, "dense+clarabel") for a in SPEED_SHAPING},
        **{a: deep_merge(backend_config(a, "dense+clarabel"), {"slack_structure": "per_block"}) for a in AM_FAMILY},
    },
}


def with_set(exp: Experiment, overrides: dict[str, dict]) -> Experiment:
    """``exp`` with each agent's config merged with its override in the set (labels unchanged)."""
    agents = tuple(replace(a, config=deep_merge(a.config, overrides[a.agent])) if a.agent in overrides else a
                   for a in exp.agents)
    return replace(exp, agents=agents)


def _override_key(spec: AgentSpec, overrides: dict[str, dict]) -> str:
    return json.dumps(overrides.get(spec.agent, {}), sort_keys=True)


def sample(exp: Experiment, sets: list[str]) -> dict[str, dict[str, list[float]]]:
    """Per set, per agent label: the episode wall times [s] (shared where the config is)."""
    per_set = {name: tasks_of(with_set(exp, SETS[name]), trace_seeds=()) for name in sets}
    times: dict[str, dict[str, list[float]]] = {name: defaultdict(list) for name in sets}
    n = len(per_set[sets[0]])
    warm: set[tuple[str, str]] = set()  # untimed first episode per agent config: a worker pays it once per run
    for name in sets:
        for task in per_set[name]:
            if (task.agent.name, key := _override_key(task.agent, SETS[name])) not in warm:
                warm.add((task.agent.name, key))
                run_episode(task)
    print(f"  warm-up: {len(warm)} agent configs", flush=True)
    t0 = time.perf_counter()
    for i in range(n):
        done: dict[str, float] = {}  # override key -> wall time of this task
        order = sets[i % len(sets):] + sets[:i % len(sets)]
        for name in order:
            task = per_set[name][i]
            key = _override_key(task.agent, SETS[name])
            if key not in done:
                done[key] = run_episode(task).wall_time_s
            times[name][task.agent.name].append(done[key])
        if (i + 1) % 10 == 0 or i + 1 == n:
            print(f"  {i + 1}/{n} tasks, {time.perf_counter() - t0:.0f} s", flush=True)
    return times


def report_sample(times: dict[str, dict[str, list[float]]], episodes: int, target: int, workers: int) -> None:
    sets = list(times)
    scale = target / episodes / workers
    agents = list(times[sets[0]])
    print(f"\nmean episode wall time [s] per agent ({episodes} seeds per cell; share of the clarabel total)")
    total = {s: sum(sum(v) for v in times[s].values()) for s in sets}
    print(f"  {'agent':34s}{'episodes':>9s}" + "".join(f"{s:>11s}" for s in sets) + f"{'share':>8s}")
    for a in agents:
        ts = [sum(times[s][a]) / len(times[s][a]) for s in sets]
        share = sum(times[sets[0]][a]) / total[sets[0]]
        print(f"  {a:34s}{len(times[sets[0]][a]):9d}" + "".join(f"{t:11.2f}" for t in ts) + f"{share:8.1%}")
    print(f"\nend to end at {target} seeds per cell, {workers} workers (extrapolated, runner efficiency 1):")
    for s in sets:
        print(f"  {s:10s} {total[s] * scale / 60:7.1f} min   clarabel / {s}: {total[sets[0]] / total[s]:.2f}x")
    am = sum(sum(times[sets[0]][a]) for a in agents if a in AM_FAMILY)
    if am > 0:
        print(f"\nAM family share of the clarabel run: {am / total[sets[0]]:.1%}; with the AM family on Clarabel the "
              f"ratio is at most T / T_AM = {total[sets[0]] / am:.2f}x whatever the other agents' backends")
    print(json.dumps({"episodes": episodes, "target_seeds": target,
                      "total_s": {s: round(total[s], 1) for s in sets},
                      "ratio": {s: round(total[sets[0]] / total[s], 3) for s in sets},
                      "am_share": round(am / total[sets[0]], 3)}))


def full(exp: Experiment, sets: list[str], workers: int) -> None:
    walls = {}
    for name in sets:
        tasks = tasks_of(with_set(exp, SETS[name]), trace_seeds=())
        t0 = time.perf_counter()
        for k, _ in enumerate(run_tasks(tasks, "process" if workers > 1 else "sequential", workers), 1):
            if k % 100 == 0:
                print(f"  {name}: {k}/{len(tasks)} episodes, {time.perf_counter() - t0:.0f} s", flush=True)
        walls[name] = time.perf_counter() - t0
        print(f"{name}: {len(tasks)} episodes in {walls[name] / 60:.1f} min", flush=True)
    for name in sets:
        print(f"  clarabel / {name}: {walls[sets[0]] / walls[name]:.2f}x")
    print(json.dumps({"wall_s": {s: round(w, 1) for s, w in walls.items()}}))


def build_parser() -> argparse.ArgumentParser:
    """The command line (names and counts checked while parsing, before the warm-up episodes)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--experiment", type=experiment_ref, default="benchmark",
                        help="a shipped experiment name or a YAML file")
    parser.add_argument("--mode", choices=("sample", "full"), default="sample")
    parser.add_argument("--episodes", type=config_value(Experiment, "episodes", "experiment episodes"), default=3,
                        help=f"sample mode: seeds per cell, in {config_range(Experiment, 'episodes')}")
    parser.add_argument("--target-seeds", type=config_value(Experiment, "episodes", "experiment episodes"), default=30,
                        help=f"seeds per cell of the full run, in {config_range(Experiment, 'episodes')}")
    parser.add_argument("--workers", type=integer(1), default=2, help="workers of the full run (>= 1)")
    parser.add_argument("--seed", type=config_value(Experiment, "seed", "experiment seed"), default=100,
                        help="first seed (>= 0)")
    parser.add_argument("--sets", nargs="+", choices=list(SETS), default=list(SETS),
                        help="backend sets, the first is the reference")
    parser.add_argument("--scenario", type=scenario_ref, nargs="+", default=None,
                        help="only these scenarios (names or YAML files; a quick look)")
    parser.add_argument("--only-agent", nargs="+", default=None,
                        help="only these agents or groups (ppo = every training seed), a quick look")
    parser.add_argument("--out", default=None, help="sample mode: write the episode wall times here (JSON)")
    return parser


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    episodes = args.episodes if args.mode == "sample" else args.target_seeds
    try:  # a scenario given twice, an --only-agent not in the experiment: refused before any episode
        exp = with_overrides(load_experiment(args.experiment), episodes=episodes, seed=args.seed,
                             scenarios=args.scenario)
        if args.only_agent:
            keep = select_agents(exp, args.only_agent)
            exp = replace(exp, agents=tuple(a for a in exp.agents if a.name in keep))
    except ConfigError as exc:  # the messages name the flag
        parser.error(str(exc))
    if args.mode == "sample":
        times = sample(exp, args.sets)
        if args.out:
            with open(args.out, "w") as f:
                json.dump(times, f, indent=1)
        report_sample(times, args.episodes, args.target_seeds, args.workers)
    else:
        full(exp, args.sets, args.workers)


if __name__ == "__main__":
    main()
