"""Closed-loop check of a fast QP backend against Clarabel (issue 13): the same agent, scenarios
and seeds, once with Clarabel (the reference) and once with the candidate chain, paired by seed.

Passes when, per scenario, the collision flags are equal on every seed and the mean of every key
metric is within ``--tol`` (default 2 %) of the Clarabel mean (relative to max(|mean|, floor):
a metric near 0, e.g. the stop-line overrun, is compared in absolute terms). It also prints the
largest per-episode difference: one closed loop amplifies round-off (a different summation order
of the same QP data changes single-episode metrics by up to ~1 %), so single episodes are not
expected to match exactly. Where the episodes diverge (the AM alternation turns 1e-6 differences
into other manoeuvres) the mean difference is a sampling question, so each metric also gets the
paired difference with its 95 % t interval (both relative to the same scale), the number of
episodes that agree to 1e-4, and the seeds the interval would need to be narrower than ``--tol``
(``(t sd / tol)^2`` at this run's per-seed spread).

    python benchmarks/backend_closed_loop.py                      # speed-shaping, 50 seeds x 3
    python benchmarks/backend_closed_loop.py --agent am-mpc --experiment am-actuator \\
        --scenario lane-change leader-braking --episodes 10 --config '{"slack_structure": "per_family"}'

With ``--results DIR`` the episodes are written to the results folder DIR as they finish (the
``av-mpc evaluate`` machinery), and a rerun with the same arguments resumes it: for runs of an
hour or more.

Exit status: 0 on PASS, 1 on FAIL (so a script or CI job sees the verdict), 2 on a bad
argument (refused before any episode runs).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml
from _options import (  # a sibling module
    config_range,
    config_value,
    experiment_ref,
    integer,
    json_object,
    real,
    scenario_ref,
)

from agents import make_agent
from agents.evaluation.api import run_experiment
from agents.evaluation.experiment import AgentSpec, Experiment, load_experiment, with_overrides
from agents.evaluation.report import t_half_width, t_quantile
from agents.qp import CHAINS
from av_mpc_env.config import ConfigError, deep_merge, to_dict

#: Where each agent family names its QP backend (config key path).
BACKEND_KEYS = {
    "speed-shaping-mpc": ("mpc", "solver"),
    "speed-shaping-mpc-constant-slack": ("mpc", "solver"),
    "mpc-no-penalty": ("mpc", "solver"),
    "am-mpc": ("iteration", "backend"),
    "am-mpc-no-actuator": ("iteration", "backend"),
    "joint-mpc": ("iteration", "backend"),
}

#: Compared metrics and the floor of their relative difference (their units).
KEY_METRICS = {
    "min_front_gap_m": 1.0,
    "min_ttc_s": 1.0,
    "rms_accel": 0.1,
    "max_abs_accel": 0.1,
    "rms_jerk": 0.1,
    "max_abs_jerk": 0.1,
    "speed_overshoot_pct": 1.0,
    "stop_line_overrun_m": 0.1,
    "mean_speed_mps": 1.0,
    "distance_m": 1.0,
    "return": 1.0,
    "solver_failures": 1.0,
}


#: Exit status of a check that failed (0: passed; argparse exits 2 on a bad argument).
EXIT_FAIL = 1


def backend_config(agent: str, backend: str) -> dict:
    if agent not in BACKEND_KEYS:
        raise SystemExit(f"unknown agent {agent!r}; choose from {sorted(BACKEND_KEYS)}")
    section, key = BACKEND_KEYS[agent]
    return {section: {key: backend}}


def compare(df, reference: str, candidate: str, tol: float) -> tuple[bool, list[str]]:
    """Per scenario: equal collisions, key-metric means within ``tol``; returns (ok, lines).

    :param tol: > 0; two backends are not expected to give equal means (round-off, see the
        module doc), and the seeds an interval of half-width ``tol`` needs grow as 1 / tol^2.
    """
    if not (tol > 0 and math.isfinite(tol)):
        raise ValueError(f"tol: {tol!r} is out of range; allowed: a finite number > 0")
    lines, ok = [], True
    for scenario in sorted(set(df["scenario"])):
        ref = df[(df["scenario"] == scenario) & (df["agent"] == reference)].set_index("seed").sort_index()
        cand = df[(df["scenario"] == scenario) & (df["agent"] == candidate)].set_index("seed").sort_index()
        same_collisions = bool((ref["collision"].to_numpy() == cand["collision"].to_numpy()).all())
        ok &= same_collisions
        lines.append(f"\n{scenario}: {len(ref)} seeds, collisions {int(ref['collision'].sum())} (Clarabel) vs "
                     f"{int(cand['collision'].sum())} ({candidate}), equal on every seed: {same_collisions}")
        if "qp_backend_fallbacks" in cand:  # a chain such as dense+clarabel: how often its fallback solved
            lines.append(f"  QPs the chain's fallback backend solved ({candidate}): "
                         f"{int(cand['qp_backend_fallbacks'].sum())} over {int(cand['decision_steps'].sum())} decisions")
        lines.append(f"  {'metric':22s}{'Clarabel':>12s}{candidate:>14s}{'mean diff':>11s}{'max ep diff':>13s}"
                     f"{'paired diff [95% CI]':>26s}{'eps equal':>11s}{'seeds for tol':>15s}")
        for metric, floor in KEY_METRICS.items():
            if metric not in ref:
                continue
            a, b = ref[metric].to_numpy(float), cand[metric].to_numpy(float)
            finite = np.isfinite(a) & np.isfinite(b)
            if not finite.any():
                continue
            a, b = a[finite], b[finite]
            mean_diff = abs(b.mean() - a.mean()) / max(abs(a.mean()), floor)
            ep_diff = float(np.max(np.abs(b - a) / np.maximum(np.abs(a), floor)))
            within = bool(mean_diff <= tol)
            ok &= within
            lines.append(f"  {metric:22s}{a.mean():12.4g}{b.mean():14.4g}{100 * mean_diff:10.2f}%{100 * ep_diff:12.2f}%"
                         f"{_paired(a, b, max(abs(a.mean()), floor), tol)}{'' if within else '  <- over'}")
    return ok, lines


def _paired(a: np.ndarray, b: np.ndarray, scale: float, tol: float) -> str:
    """The paired difference b - a relative to ``scale`` with its 95 % t interval, the episodes
    equal to 1e-4 relative, and the seeds an interval of half-width ``tol`` would need."""
    d = (b - a) / scale
    half = t_half_width(d)
    equal = int(np.sum(np.abs(b - a) <= 1e-4 * np.maximum(np.abs(a), 1e-12)))
    need = "-" if half == 0 or a.size < 2 else f"{max(2, math.ceil((t_quantile(a.size) * d.std(ddof=1) / tol) ** 2))}"
    ci = f"{100 * d.mean():+.2f}% [{100 * (d.mean() - half):+.2f}, {100 * (d.mean() + half):+.2f}]"
    return f"{ci:>26s}{equal:>6d}/{a.size:<4d}{need:>15s}"


def run_in_folder(exp: Experiment, out: Path, workers: int):
    """Run ``exp`` into the results folder ``out`` (rows appended as episodes finish; an existing
    folder is resumed) and return its episodes as a DataFrame."""
    import pandas as pd

    from agents.evaluation import cli

    spec = out.parent / f"{out.name}.experiment.yaml"  # the CLI takes an experiment file
    spec.parent.mkdir(parents=True, exist_ok=True)
    spec.write_text(yaml.safe_dump(to_dict(exp), sort_keys=False), encoding="utf-8")
    argv = ["evaluate", "--experiment", str(spec), "--out", str(out), "--workers", str(workers), "--no-figures"]
    rc = cli.main(argv + (["--resume"] if (out / "episodes.csv").exists() else []))
    if rc != 0:
        raise SystemExit(f"the run into {out} stopped (exit {rc}); rerun the same command to resume it")
    return pd.read_csv(out / "episodes.csv")


def candidate_chain(text: str) -> str:
    """An argparse type: a backend chain of the agents' configs other than the reference."""
    choices = [c for c in CHAINS if c != "clarabel"]
    if text == "clarabel":
        raise argparse.ArgumentTypeError(
            "'clarabel' is the reference: the candidate must be another backend chain, one of " + ", ".join(choices))
    if text not in choices:
        raise argparse.ArgumentTypeError(f"unknown backend chain {text!r}; choose from {', '.join(choices)}")
    return text


def build_parser() -> argparse.ArgumentParser:
    """The command line; names, counts and the tolerance are checked while parsing, before the
    episodes (a run is an hour or more)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agent", default="speed-shaping-mpc", choices=sorted(BACKEND_KEYS), metavar="AGENT",
                        help=f"agent whose backend is swapped ({', '.join(sorted(BACKEND_KEYS))})")
    parser.add_argument("--experiment", type=experiment_ref, default="benchmark",
                        help="experiment giving the env config (a shipped name or a YAML file)")
    parser.add_argument("--scenario", type=scenario_ref, nargs="+", default=["cut-in", "stop-line", "leader-braking"],
                        help="scenario names or YAML files")
    parser.add_argument("--episodes", type=config_value(Experiment, "episodes", "experiment episodes"), default=50,
                        help=f"seeds per scenario, in {config_range(Experiment, 'episodes')}")
    parser.add_argument("--seed", type=config_value(Experiment, "seed", "experiment seed"), default=0,
                        help="first seed (>= 0)")
    parser.add_argument("--candidate", type=candidate_chain, default="dense+clarabel",
                        help="backend chain checked against clarabel (any chain of the configs but clarabel: "
                             f"{', '.join(c for c in CHAINS if c != 'clarabel')})")
    parser.add_argument("--tol", type=real(0.0, lo_open=True), default=0.02,
                        help="relative tolerance of the metric means, > 0 (0 would ask two backends for equal "
                             "means, which round-off in closed loop does not give)")
    parser.add_argument("--config", type=json_object, default={},
                        help="agent config overrides for both runs (JSON), e.g. the AM slack structure")
    parser.add_argument("--workers", type=integer(1), default=1, help="worker processes (>= 1)")
    parser.add_argument("--out", type=Path, default=None, help="write the episodes of both as CSV")
    parser.add_argument("--results", type=Path, default=None,
                        help="run into this results folder, incrementally; the same command again resumes it")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run both, print the comparison; the exit status: 0 on PASS, :data:`EXIT_FAIL` on FAIL."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:  # what the run would refuse after its set-up, refused as an argument error (exit 2) now
        exp = with_overrides(load_experiment(args.experiment), scenarios=args.scenario, episodes=args.episodes,
                             seed=args.seed, randomized=True)
    except ConfigError as exc:  # e.g. a scenario given twice; the message names the flag
        parser.error(str(exc))
    agents = tuple(AgentSpec(agent=args.agent, label=label,
                             config=deep_merge(args.config, backend_config(args.agent, backend)))
                   for label, backend in (("clarabel", "clarabel"), (args.candidate, args.candidate)))
    for spec in agents:  # a bad --config key: the run's set-up would raise it as a traceback
        try:
            make_agent(spec.agent, spec.config)
        except ConfigError as exc:
            parser.error(f"argument --config: {exc}")
    exp = replace(exp, name=f"backend-closed-loop-{args.agent}", agents=agents, reference="clarabel",
                  description=f"{args.agent} on Clarabel and on {args.candidate}, paired by seed "
                              f"(benchmarks/backend_closed_loop.py)")
    t0 = time.perf_counter()
    if args.results is not None:
        df = run_in_folder(exp, args.results, args.workers)
    else:
        df = run_experiment(exp, executor="process" if args.workers > 1 else "sequential", workers=args.workers)
    wall = time.perf_counter() - t0
    ok, lines = compare(df, "clarabel", args.candidate, args.tol)
    print(f"{args.agent} {json.dumps(args.config) if args.config else ''}: Clarabel vs {args.candidate}, "
          f"{args.episodes} seeds per scenario from {args.seed} (randomized), {len(df)} episodes in {wall:.0f} s")
    print("\n".join(lines))
    steps = {lab: df[df["agent"] == lab]["step_time_ms_mean"].mean() for lab in ("clarabel", args.candidate)}
    print(f"\nmean step time: Clarabel {steps['clarabel']:.2f} ms, {args.candidate} {steps[args.candidate]:.2f} ms "
          f"(ratio {steps[args.candidate] / steps['clarabel']:.2f}, same run)")
    print(f"\nPASS: collisions equal and key-metric means within {100 * args.tol:g} %" if ok else "\nFAIL")
    if args.out is not None:
        df.to_csv(args.out, index=False)
        print(f"wrote {args.out}")
    print(json.dumps({"ok": bool(ok), "episodes": len(df), "wall_s": round(wall, 1)}))
    return 0 if ok else EXIT_FAIL


if __name__ == "__main__":
    raise SystemExit(main())
