"""Evaluation throughput: episodes/s of the default experiment's controllers with 1 and 2
workers (process pool), measured in the same run.

    python benchmarks/eval_throughput.py [--episodes 10] [--experiment paper-cut-in]

Uses the experiment's agents on its scenarios with ``--episodes`` seeds of the randomized
variant (so that there is enough work to share), no traces, no figures. Wall time includes
the process pool start-up (spawn + imports), as a user would see it.

What limits the speed-up besides the runner, measured in the same run:

* **contention**: the mean wall time of one episode while two run at once, over its time
  alone. On a VM whose two vCPUs share caches, memory bandwidth or host cores, an episode
  runs slower next to another one; ``2 / contention`` is then the best any executor can do
  with this workload (the *workload ceiling*), and ``speed-up / workload ceiling`` is the
  runner's own efficiency (start-up, scheduling, result transfer, load imbalance).
* **machine ceiling**: a pure-Python CPU loop run twice in one process vs once in each of two
  (already started) processes — the same ratio for a workload with no memory traffic.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import time

from _options import config_range, config_value, experiment_ref  # a sibling module

from agents.evaluation.experiment import Experiment, load_experiment, with_overrides
from agents.evaluation.runner import EpisodeTask, run_tasks, tasks_of


def timed_run(tasks: list[EpisodeTask], workers: int) -> tuple[float, float]:
    """(episodes/s, summed per-episode wall time [s]) with ``workers`` workers."""
    t0 = time.perf_counter()
    results = list(run_tasks(tasks, "process" if workers > 1 else "sequential", workers))
    wall = time.perf_counter() - t0
    return len(results) / wall, sum(r.wall_time_s for r in results)


def _burn(n: int) -> float:
    t0 = time.perf_counter()
    s = 0
    for i in range(n):
        s += i * i
    return time.perf_counter() - t0


def cpu_ceiling(n: int = 20_000_000) -> float:
    """Speed-up of two processes over one on a pure CPU loop (the hardware's ceiling)."""
    t0 = time.perf_counter()
    _burn(n)
    _burn(n)
    sequential = time.perf_counter() - t0
    with mp.get_context("spawn").Pool(2) as pool:
        pool.map(_burn, [1, 1])  # wait for both workers to start (spawn + imports), untimed
        t0 = time.perf_counter()
        pool.map(_burn, [n, n])
        parallel = time.perf_counter() - t0
    return sequential / parallel


def build_parser() -> argparse.ArgumentParser:
    """The command line (the experiment and the count checked while parsing)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--experiment", type=experiment_ref, default="paper-cut-in",
                        help="a shipped experiment name or a YAML file")
    parser.add_argument("--episodes", type=config_value(Experiment, "episodes", "experiment episodes"), default=10,
                        help=f"seeds per agent, in {config_range(Experiment, 'episodes')}")
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    exp = with_overrides(load_experiment(args.experiment), episodes=args.episodes, randomized=True)
    tasks = tasks_of(exp, trace_seeds=())
    print(f"{len(tasks)} episodes ({len(exp.agents)} agents x {args.episodes} seeds of {', '.join(exp.scenarios)})")
    one, busy_one = timed_run(tasks, 1)
    two, busy_two = timed_run(tasks, 2)
    speed_up = two / one
    contention = busy_two / busy_one
    workload_ceiling = 2.0 / contention
    print(f"1 worker : {one:.2f} episodes/s")
    print(f"2 workers: {two:.2f} episodes/s")
    print(f"speed-up : {speed_up:.2f}x (target >= 1.7x on 2 cores)")
    print(f"contention: an episode takes {contention:.2f}x as long while two run at once")
    print(f"workload ceiling (2 / contention): {workload_ceiling:.2f}x; runner efficiency {speed_up / workload_ceiling:.0%}")
    print(f"machine ceiling (pure CPU loop, 2 processes vs 1): {cpu_ceiling():.2f}x")


if __name__ == "__main__":
    main()
