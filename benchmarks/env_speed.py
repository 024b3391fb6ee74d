"""Env steps per second of every scenario (50 Hz simulation, 10 Hz decisions).

Each scenario runs with our numpy observations (``kinematics``, ``scene``) and, on the same
road and vehicles, with highway-env's stock pandas Kinematics observation
(``stock_kinematics``). The columns are measured in the same run, interleaved, best of
``--repeats``; the ratio column is what to compare across machines.

    python benchmarks/env_speed.py [--steps 2000] [--repeats 3]

The policy is the built-in ``idm-follower`` (its compute time is excluded from the clock), so
episodes look like real ones; an episode that ends is reset (reset time is included).
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
from _options import integer  # a sibling module

import agents
import av_mpc_env


def steps_per_second(scenario: str, obs_type: str, steps: int, seed: int = 0) -> float:
    env = gym.make(av_mpc_env.env_id(scenario), config={"observation": {"type": obs_type}})
    scene_env = gym.make(av_mpc_env.env_id(scenario), config={"observation": {"type": "scene"}})
    agent = agents.make_agent("idm-follower")
    # Precompute the follower's actions on the scene twin so the timed loop is env-only.
    obs, info = scene_env.reset(seed=seed)
    agent.reset(scene_env.observation_space, scene_env.action_space, info)
    actions = []
    for _ in range(steps):
        a = agent.act(obs)
        actions.append(a)
        obs, _, term, trunc, info = scene_env.step(a)
        if term or trunc:
            obs, info = scene_env.reset(seed=seed)
            agent.reset(scene_env.observation_space, scene_env.action_space, info)
    env.reset(seed=seed)
    base = env.unwrapped  # no wrapper overhead: measure the env itself
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = base.step(a)
        if term or trunc:
            base.reset(seed=seed)
    return steps / (time.perf_counter() - t0)


def build_parser() -> argparse.ArgumentParser:
    """The command line (counts and scenario names checked while parsing)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=integer(1), default=2000, help="env steps per measurement (>= 1)")
    parser.add_argument("--repeats", type=integer(1), default=3, help="best of this many measurements (>= 1)")
    names = av_mpc_env.scenario_names()
    parser.add_argument("--scenario", action="append", choices=names, metavar="NAME",
                        help=f"restrict to these scenarios (repeatable; {', '.join(names)})")
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    kinds = ("kinematics", "scene", "stock_kinematics")
    print(f"env steps/s, 50 Hz sim / 10 Hz decisions, {args.steps} steps, best of {args.repeats}")
    print(f"{'scenario':<16}{'kinematics':>12}{'scene':>10}{'stock':>10}{'kin/stock':>11}")
    for scenario in args.scenario or av_mpc_env.SCENARIO_NAMES:
        best = {k: 0.0 for k in kinds}
        for _ in range(args.repeats):
            for k in kinds:
                best[k] = max(best[k], steps_per_second(scenario, k, args.steps))
        ratio = best["kinematics"] / best["stock_kinematics"]
        print(f"{scenario:<16}{best['kinematics']:>12.0f}{best['scene']:>10.0f}"
              f"{best['stock_kinematics']:>10.0f}{ratio:>10.1f}x")


if __name__ == "__main__":
    main()
