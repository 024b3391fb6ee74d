"""Training throughput of the RL baselines: env steps per second for a few SAC / PPO settings.

Each setting trains ``--steps`` env steps after ``learning_starts`` = 100 through
:func:`agents.baselines.rl.train` (the same path as ``av-mpc train``) and reads the measured
rate from the model's sidecar. Prints one line per setting with the wall time 2e5 steps
would take at that rate.

    python benchmarks/rl_speed.py                      # the default SAC grid, 3000 steps each
    python benchmarks/rl_speed.py --algo sac --steps 6000 --setting 4,4,1 --setting 8,4,2

A setting is ``train_freq,gradient_steps,n_envs``. Rates depend on the machine's load: run it
on an otherwise idle machine, or compare settings within one run.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from _options import config_range, config_value, integer  # a sibling module

import av_mpc_env
from agents.baselines.rl import SACTrainConfig, sidecar_path, train

DEFAULT_GRID = ("1,1,1", "4,4,1", "4,2,1", "8,4,1", "2,1,4", "4,1,4", "8,2,4")
#: the fields of a ``--setting``, in order (SAC config keys; PPO uses n_envs only)
SETTING_KEYS = ("train_freq", "gradient_steps", "n_envs")


def run(algo: str, scenario: str, steps: int, setting: str) -> dict:
    train_freq, gradient_steps, n_envs = (int(x) for x in setting.split(","))
    overrides = {"train": {"train_freq": train_freq, "gradient_steps": gradient_steps, "n_envs": n_envs,
                           "learning_starts": 100}}
    if algo == "ppo":  # PPO has no train_freq / gradient_steps
        overrides = {"train": {"n_envs": n_envs}}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        path = train(algo, scenario, 100 + steps, seed=0, out_dir=Path(tmp), config=overrides)
        wall = time.perf_counter() - t0
        meta = json.loads(sidecar_path(path).read_text())
    rate = meta["train_steps_per_s"]
    return {"setting": setting, "steps": 100 + steps, "wall_s": round(wall, 1), "steps_per_s": rate,
            "minutes_for_2e5": round(2e5 / rate / 60.0, 1)}


def setting(text: str) -> str:
    """An argparse type: ``train_freq,gradient_steps,n_envs``, each in its SAC config range."""
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"{text!r}: expected train_freq,gradient_steps,n_envs, e.g. 4,4,1")
    for key, part in zip(SETTING_KEYS, parts):
        config_value(SACTrainConfig, key, f"{text!r}: train.{key}")(part)
    return text


def build_parser() -> argparse.ArgumentParser:
    """The command line (the scenario, the count and the settings checked while parsing)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="sac", choices=("sac", "ppo"))
    names = av_mpc_env.scenario_names()
    parser.add_argument("--scenario", default="cut-in", choices=names, metavar="NAME",
                        help=f"the scenario trained on ({', '.join(names)})")
    parser.add_argument("--steps", type=integer(1), default=3000, help="env steps after learning_starts (100), >= 1")
    ranges = ", ".join(f"{k} in {config_range(SACTrainConfig, k)}" for k in SETTING_KEYS)
    parser.add_argument("--setting", type=setting, action="append",
                        help=f"train_freq,gradient_steps,n_envs (repeatable; {ranges})")
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    print(f"load average before: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    for setting in args.setting or DEFAULT_GRID:
        print(json.dumps(run(args.algo, args.scenario, args.steps, setting)), flush=True)


if __name__ == "__main__":
    main()
