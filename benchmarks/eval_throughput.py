"""Evaluation throughput: episodes/s of the default experiment's controllers with 1 and 2
workers (process pool), measured in the same run.

    python benchmarks/eval_throughput.py [--episodes 6] [--experiment paper-cut-in]

Uses the experiment's agents on its scenarios with ``--episodes`` seeds of the randomized
variant (so that there is enough work to share), no traces, no figures. Wall time includes
the process pool start-up (spawn + imports), as a user would see it.

The same run also measures the machine's own ceiling: a pure-Python CPU loop run twice in one
process vs once in each of two processes. On a shared or hyper-threaded machine that ceiling
is below 2x, and no executor can beat it.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import time

from agents.evaluation.experiment import load_experiment, with_overrides
from agents.evaluation.runner import run_tasks, tasks_of


def episodes_per_second(tasks, workers: int) -> float:
    t0 = time.perf_counter()
    n = sum(1 for _ in run_tasks(tasks, "process" if workers > 1 else "sequential", workers))
    return n / (time.perf_counter() - t0)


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
        t0 = time.perf_counter()
        pool.map(_burn, [n, n])
        parallel = time.perf_counter() - t0
    return sequential / parallel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--experiment", default="paper-cut-in")
    parser.add_argument("--episodes", type=int, default=6, help="seeds per agent")
    args = parser.parse_args()
    exp = with_overrides(load_experiment(args.experiment), episodes=args.episodes, randomized=True)
    tasks = tasks_of(exp, trace_seeds=())
    print(f"{len(tasks)} episodes ({len(exp.agents)} agents x {args.episodes} seeds of {', '.join(exp.scenarios)})")
    one = episodes_per_second(tasks, 1)
    two = episodes_per_second(tasks, 2)
    print(f"1 worker : {one:.2f} episodes/s")
    print(f"2 workers: {two:.2f} episodes/s")
    print(f"speed-up : {two / one:.2f}x (target >= 1.7x on 2 cores)")
    print(f"machine ceiling (pure CPU loop, 2 processes vs 1): {cpu_ceiling():.2f}x")


if __name__ == "__main__":
    main()
