"""``av-mpc``: evaluate agents on scenarios, train RL baselines, rebuild reports.

    av-mpc evaluate                        # default: the paper's cut-in, its 4 controllers and its infeasible case
    av-mpc evaluate --scenario lane-change --agent am-mpc --agent am-mpc-no-actuator --episodes 50
    av-mpc train --algo ppo --scenario cut-in --steps 200000
    av-mpc report results/<run>
"""

from __future__ import annotations

import argparse
import errno
import json
import os
import shlex
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from agents.base import agent_config_class, available_agents, load_agent_config, make_agent
from agents.evaluation import sweep
from agents.evaluation.experiment import (
    DEFAULT_EXPERIMENT,
    Experiment,
    import_plugins,
    known_experiments,
    load_experiment,
    select_agents,
    select_scenarios,
    with_overrides,
    with_training_envs,
)
from agents.evaluation.interrupts import EXIT_INTERRUPTED, interrupt_name, stop_on_signals
from av_mpc_env import SCENARIO_NAMES
from av_mpc_env.config import ConfigError, deep_merge, to_dict, with_defaults
from av_mpc_env.resources import yaml_stems

if TYPE_CHECKING:  # imported when a command runs (the CLI starts without numpy and the runner)
    from agents.evaluation.results import ResultsDir
    from agents.evaluation.runner import EpisodeTask

EPILOG_EVALUATE = f"""
experiments: {', '.join(known_experiments())} (in configs/experiments/)
scenarios:   {', '.join(SCENARIO_NAMES)}, or a scenario YAML file (PATH.yaml; shipped
             examples: {', '.join(f'examples/{s}.yaml' for s in yaml_stems('scenarios', 'examples'))})
agents:      {', '.join(available_agents())}, or rl:PATH (a saved stable-baselines3 model),
             or your own: --plugin myagents.py --agent brake (myagents.py calls register_agent)

Writes DIR/episodes.csv (one row per episode: scenario, agent, seed, every metric,
compute time per step, solver failures, fallbacks, emergency brakes), DIR/traces/, DIR/summary.json,
DIR/report.md, DIR/figures/ (and DIR/videos/ with --video). Rows are written as episodes finish: an interrupted run
keeps them, and "av-mpc evaluate --out DIR --resume" (same arguments) completes it.

RL agents over training seeds: an experiment entry {{agent: ppo, training_seeds: [0, 1, 2]}}
runs ppo-seed0, ppo-seed1, ppo-seed2 (models ppo-<scenario>-seed<k>.zip); report.md and
summary.json add their mean with a 95 % t interval across the training seeds (n = 3).
A run in parts: --only-agent A (--only-scenario S) runs A's episodes (on S) into DIR; the
rest later with the same arguments, their own --only-agent/--only-scenario and --resume.
"""


def package_version() -> str:
    """The installed distribution's version (``pyproject.toml`` in a source checkout)."""
    from importlib import metadata  # noqa: PLC0415

    try:
        return metadata.version("av-mpc")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def _without_markup(text: str) -> str:
    """Help text without reStructuredText markup (``code`` -> code)."""
    return text.replace("``", "")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="av-mpc", description=_without_markup(__doc__), formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"av-mpc {package_version()}")
    sub = parser.add_subparsers(dest="command", metavar="{evaluate,train,report}")

    ev = sub.add_parser("evaluate", help="run agents x scenarios x seeds and report episode metrics",
                        description="Run every agent on every scenario for every seed and report the episode metrics.",
                        epilog=EPILOG_EVALUATE, formatter_class=argparse.RawDescriptionHelpFormatter)
    ev.add_argument("--experiment", default=DEFAULT_EXPERIMENT,
                    help=f"experiment name in configs/experiments/ or a YAML path (default: {DEFAULT_EXPERIMENT})")
    ev.add_argument("--scenario", action="append", metavar="S", help="replace the experiment's scenarios (repeatable)")
    ev.add_argument("--agent", action="append", metavar="A", help="replace the experiment's agents (repeatable)")
    ev.add_argument("--episodes", type=int, metavar="N", help="number of seeds per scenario and agent")
    ev.add_argument("--seed", type=int, metavar="K", help="first seed (seeds K .. K+N-1)")
    ev.add_argument("--only-agent", action="append", metavar="A",
                    help="run only this agent of the experiment (a label, or an RL entry's training-seed group "
                         "such as ppo; repeatable), with its settings from the experiment file. DIR still holds "
                         "the whole experiment: run the other agents later with the same --out and --resume "
                         "(the report says INCOMPLETE until all have run)")
    ev.add_argument("--only-scenario", action="append", metavar="S",
                    help="run only this scenario of the experiment (repeatable); a part of the run as with "
                         "--only-agent (the two combine)")
    ev.add_argument("--plugin", action="append", metavar="MODULE",
                    help="import this module or .py file first: it registers your own agents (register_agent, "
                         "see README, Your own agent on the command line) for --agent and the experiment file "
                         "(repeatable; the run's experiment.yaml keeps it, so --resume and av-mpc report find it)")
    ev.add_argument("--reference", metavar="A",
                    help="agent (label) the paired differences in the report are taken against "
                         "(default: the reference in the experiment file, else its first agent)")
    variant = ev.add_mutually_exclusive_group()
    variant.add_argument("--randomized", dest="randomized", action="store_true", default=None,
                         help="use the scenarios' randomized variants")
    variant.add_argument("--default-variant", dest="randomized", action="store_false",
                         help="use the scenarios' default (non-randomized) configs")
    ev.add_argument("--workers", type=int, default=None, metavar="W",
                    help="parallel workers (default 1; with --executor ray: the cap on episodes in flight, "
                         "default as many as the cluster's CPUs allow)")
    ev.add_argument("--executor", choices=("sequential", "process", "ray"), default=None,
                    help="sequential (default with 1 worker), process (default with more), or ray")
    ray_group = ev.add_argument_group("Ray executor (see README, Running on a Ray cluster)")
    ray_group.add_argument("--ray-address", metavar="ADDR",
                           help="connect to this Ray cluster (host:port, auto or ray://host:port; default: "
                                "$RAY_ADDRESS, else a private local Ray); implies --executor ray")
    ray_group.add_argument("--ray-num-cpus", type=float, default=1.0, metavar="C",
                           help="CPUs reserved per episode task (default 1)")
    ray_group.add_argument("--ray-max-retries", type=int, default=3, metavar="R",
                           help="re-runs of an episode whose worker or node died (default 3)")
    ev.add_argument("--out", type=Path, metavar="DIR", help="results directory (default results/<experiment>-<time>)")
    ev.add_argument("--resume", action="store_true", help="complete an interrupted run in --out DIR")
    ev.add_argument("--all-traces", action="store_true", help="keep per-step traces of every episode, not only plotted seeds")
    ev.add_argument("--no-figures", action="store_true",
                    help="do not draw the figures (report.md links those already in DIR/figures/, e.g. of a "
                         "resumed run, as they were drawn: av-mpc report DIR redraws them)")
    ev.add_argument("--video", action="store_true",
                    help="write an MP4 (GIF without imageio-ffmpeg) of each plotted seed per agent to DIR/videos/ "
                         '(needs pip install "av-mpc[video]")')
    ev.add_argument("--quiet", action="store_true", help="no progress bar or table")

    tr = sub.add_parser("train", help="train a stable-baselines3 agent (PPO or SAC) on a scenario",
                        description="Train PPO or SAC on a scenario's kinematics observation and save the model.")
    tr.add_argument("--algo", required=True, choices=("ppo", "sac"),
                    help="the algorithm, with its defaults from configs/agents/<algo>.yaml")
    tr.add_argument("--scenario", required=True, metavar="S",
                    help=f"{', '.join(SCENARIO_NAMES)}, or a scenario YAML file")
    tr.add_argument("--steps", type=int, help="environment steps (default: the budget in configs/agents/<algo>.yaml)")
    tr.add_argument("--seed", type=int, default=0, metavar="K",
                    help="training seed (SB3 and the env resets; the same seed gives the same policy); "
                         "the model is <algo or --config>-<scenario>-seed<K>.zip (default 0)")
    tr.add_argument("--out", type=Path, default=Path("models"), help="directory for the model (default models/)")
    tr.add_argument("--default-variant", action="store_true", help="train on the default scenario, not the randomized one")
    tr.add_argument("--config", metavar="AGENT", help="an RL agent config over <algo>.yaml, e.g. ppo-dr "
                    "(domain randomization over lag and dead time; models ppo-dr-<scenario>-seed<k>.zip)")
    tr.add_argument("--overrides", metavar="JSON", type=_json_mapping,
                    help="overrides of the agent config on top of --config, e.g. "
                         "'{\"train\": {\"target_entropy\": -4}}' (keys of configs/agents/<algo>.yaml; "
                         "stored in the model's .json sidecar)")

    rp = sub.add_parser("report", help="rebuild tables and figures of a results directory",
                        description="Rebuild summary.json, report.md and figures/ from DIR/episodes.csv and DIR/traces/.")
    rp.add_argument("dir", type=Path, help="a results directory of av-mpc evaluate (it needs episodes.csv)")
    rp.add_argument("--no-figures", action="store_true",
                    help="rebuild summary.json and report.md only: no figure is (re)drawn, and report.md links "
                         "the figures already in DIR/figures/ as they were drawn (run without it to redraw "
                         "them after the episodes changed)")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.argv = argv
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return {"evaluate": cmd_evaluate, "train": cmd_train, "report": cmd_report}[args.command](args)
    except BrokenPipeError:  # `av-mpc report DIR | head`: the reader has what it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit
        return 0
    except (ConfigError, ValueError, OSError, RuntimeError) as exc:
        print(f"av-mpc {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _one_line(exc: BaseException) -> str:
    """The error message; an OSError as 'what failed: why' (e.g. a non-writable --out)."""
    if isinstance(exc, OSError) and exc.strerror and exc.filename is not None:
        return f"cannot write or read {exc.filename}: {exc.strerror}"
    return str(exc)


def resume_command(argv: list[str], out: Path) -> str:
    """The command that completes this run: the same arguments with ``--out DIR --resume``."""
    kept: list[str] = []
    skip = False
    for tok in argv:
        if skip:
            skip = False
        elif tok == "--out":
            skip = True
        elif not tok.startswith("--out=") and tok != "--resume":
            kept.append(tok)
    return shlex.join(["av-mpc", *kept, "--out", str(out), "--resume"])


def resolve_experiment(args: argparse.Namespace) -> Experiment:
    """The experiment the flags ask for, its RL agents on their training envs."""
    plugins = getattr(args, "plugin", None)
    import_plugins(plugins or (), "--plugin")  # before the experiment: its agents may be theirs
    exp = load_experiment(args.experiment)
    exp = with_overrides(exp, args.scenario, args.agent, args.episodes, args.seed, args.randomized,
                         getattr(args, "reference", None), plugins=plugins)
    return with_training_envs(exp)


def resolved_configs(exp: Experiment, run: tuple[str, ...] | None = None,
                     scenarios: tuple[str, ...] | None = None) -> dict[str, dict[str, Any]]:
    """Every scenario and agent config of the run, validated now rather than mid-run; the RL
    models of the agents in ``run`` (labels; default all) on ``scenarios`` (default all) must
    exist, else FileNotFoundError with the commands that make every missing one."""
    from av_mpc_env import load_scenario_config  # noqa: PLC0415

    configs: dict[str, dict[str, Any]] = {}
    for s in exp.scenarios:
        cfg = load_scenario_config(s, deep_merge(exp.env_config(s), {"randomized": exp.randomized}))
        configs[f"scenario-{s}"] = to_dict(cfg)
    missing: list[str] = []  # train commands of the RL models the run needs and does not have
    for a in exp.agents:
        agent = make_agent(a.agent, a.config)  # unknown agent, bad config or missing rl:PATH fail here
        check_agent_env(exp, a, agent, configs)
        model_path = getattr(agent, "model_path", None)  # ppo / sac: one model per scenario
        train_command = getattr(agent, "train_command", None)
        if callable(model_path) and callable(train_command) and (run is None or a.name in run):
            for s in exp.scenarios:
                if a.runs_on(s) and (scenarios is None or s in scenarios):
                    try:
                        model_path(s)
                    except FileNotFoundError:
                        missing.append(train_command(s))
        base = {"path": a.agent[3:]} if a.agent.startswith("rl:") else load_agent_config(a.agent)
        merged = deep_merge(base, a.config)
        cls = agent_config_class(a.agent)  # saved whole: a default of the class is part of what ran
        configs[f"agent-{a.name}"] = merged if cls is None else with_defaults(cls, merged)
    if missing:
        commands = list(dict.fromkeys(missing))
        raise FileNotFoundError(
            f"{len(commands)} trained RL model(s) of this run are missing (no episode was run); make them with:\n  "
            + " && \\\n  ".join(commands) + "\nthen run the same `av-mpc evaluate` command again"
        )
    return configs


def check_agent_env(exp: Experiment, spec: Any, agent: Any, scenario_configs: dict[str, dict[str, Any]]) -> None:
    """Refuse, before any episode, an env the agent cannot drive or a setting the runner would
    override: an action mode the agent does not command (``action_modes``: the speed-shaping
    agents and PD plan accelerations), an ``observation.type`` other than the agent's own
    (the runner always gives an agent the observation it reads) and ``metrics.trace`` (the
    runner sets it per episode: the plotted seeds or ``--all-traces``). Every sweep cell the agent
    runs in is checked (a swept ``env.action.mode`` or ``env.observation.type``), not only
    the scenario's base config.

    :param scenario_configs: the run's resolved scenario configs (``scenario-<s>``, plain
        data): an agent without its own ``env`` drives these; one with it gets its config
        loaded (and validated) here, also when ``--only-agent`` leaves it out of this part.
    """
    from av_mpc_env import load_scenario_config  # noqa: PLC0415

    modes = getattr(agent, "action_modes", ("acceleration", "velocity"))
    own_obs = getattr(agent, "observation", "scene")
    for s in exp.scenarios:
        if not spec.runs_on(s):
            continue
        if spec.env:
            load_scenario_config(s, deep_merge(deep_merge(exp.env_config(s), spec.env), {"randomized": exp.randomized}))
        for cell, cell_env in sweep.cell_envs(exp, s):
            if not sweep.runs_in(spec, cell):
                continue
            env = deep_merge(cell_env, spec.env)  # what the runner's tasks carry (runner.tasks_of)
            where = f"agent {spec.name} on {s}" + (f", sweep cell {sweep.describe_cell(cell)}" if cell else "")
            mode = _setting(env, "action", "mode") or scenario_configs[f"scenario-{s}"]["action"]["mode"]
            if mode not in modes:
                key = sweep.swept_key(cell, "action.mode")
                fix = (f"give {spec.name} only the cells it can drive (cells: {{{key}: [...]}}) or sweep the mode "
                       "without it" if key else "drop the env's action.mode, or run it with another agent")
                raise ConfigError(f"{where}: action.mode {mode!r}, but {spec.agent} commands {' or '.join(modes)}; {fix}")
            obs = _setting(env, "observation", "type")
            if obs is not None and obs != own_obs:
                key = sweep.swept_key(cell, "observation.type")
                fix = f"do not sweep {key}" if key else "drop observation.type"
                raise ConfigError(
                    f"{where}: env observation.type {obs!r} would be replaced by the agent's own "
                    f"({own_obs!r}: the runner gives every agent the observation it reads); {fix}"
                )
            if _setting(env, "metrics", "trace") is not None:
                key = sweep.swept_key(cell, "metrics.trace")
                raise ConfigError(
                    f"{where}: env metrics.trace would be replaced (the runner keeps the traces of the "
                    f"plotted seeds, trace_seeds:, or of every episode with --all-traces); "
                    f"{f'do not sweep {key}' if key else 'drop metrics.trace'}"
                )


def _setting(env: dict[str, Any], section: str, key: str) -> Any:
    """``env[section][key]`` of env overrides, None where they do not set it."""
    node = env.get(section)
    return node.get(key) if isinstance(node, dict) else None


def with_videos(tasks: list[Any], exp: Experiment, out: Path) -> list[Any]:
    """The tasks of the plotted seeds with a video path (RuntimeError if imageio is missing)."""
    from dataclasses import replace  # noqa: PLC0415

    from agents.evaluation.video import video_format, video_path  # noqa: PLC0415

    fmt = video_format()
    if fmt == "gif":
        print("note: imageio-ffmpeg is not installed; writing GIF videos instead of MP4", file=sys.stderr)
    plotted = set(exp.trace_seeds or (exp.seed,))
    root = Path(out).resolve()  # absolute: Ray workers run in their own working directory
    return [replace(t, video_path=str(video_path(root, t.scenario, t.agent.name, t.seed, t.cell, fmt)))
            if t.seed in plotted else t for t in tasks]


def cmd_evaluate(args: argparse.Namespace) -> int:
    from tqdm import tqdm  # noqa: PLC0415

    from agents.evaluation.report import comparison_table, write_report  # noqa: PLC0415
    from agents.evaluation.results import ResultsDir  # noqa: PLC0415
    from agents.evaluation.runner import check_agents, run_tasks, tasks_of  # noqa: PLC0415
    from agents.progress import progress_bar  # noqa: PLC0415

    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers: {args.workers} is out of range; allowed: 1 or more")
    if args.resume and args.out is None:
        raise ValueError("--resume needs --out DIR (the run to complete)")
    exp = resolve_experiment(args)
    if not exp.agents:
        raise ConfigError(f"experiment {exp.name!r} has no agents; add --agent A")
    executor, workers, ray_options = _executor_of(args)
    out = args.out or Path("results") / f"{exp.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    check_out_dir(out, "the results folder")
    run, run_scenarios = select_agents(exp, args.only_agent), select_scenarios(exp, args.only_scenario)
    all_tasks = tasks_of(exp, all_traces=args.all_traces)  # the folder's rows: the whole experiment
    tasks = [t for t in all_tasks if t.agent.name in run and t.scenario in run_scenarios]
    if not tasks:
        raise ConfigError(
            f"no episode to run: only {', '.join(run)} on {', '.join(run_scenarios)}, and those agents do not run "
            "on those scenarios (their scenarios: lists)" if all_tasks else
            f"experiment {exp.name!r} has no episode: no scenario, or no agent runs on its scenarios "
            "(check scenarios: and each agent's scenarios:)"
        )
    if args.video:
        tasks = with_videos(tasks, exp, out)
    sweep.validate_tasks(tasks)  # every sweep cell's config, before any file or episode
    configs = resolved_configs(exp, run, run_scenarios)  # missing RL models: all their train commands
    check_agents(tasks)  # the RL models load and fit their envs
    res = ResultsDir(out, sweep.columns(exp))
    new_run = not (res.path / "experiment.yaml").exists()
    errors = 0

    def on_error(task, exc) -> None:
        nonlocal errors
        errors += 1
        res.record_error(task, exc)
        tqdm.write(f"episode {task.key} failed: {type(exc).__name__}: {exc} (see {res.path / 'errors.jsonl'})")

    # Set-up, episodes and report under one signal handler: a stop in any of them says what is
    # saved and which command finishes the run (a stop in the report is no lost episode).
    stage = "set-up"
    try:
        with stop_on_signals():
            res.start(to_dict(exp), configs, resume=args.resume)
            if args.resume and new_run and not args.quiet:
                print(f"note: {out} holds no run yet; --resume starts a new one there", file=sys.stderr)
            if exp.episodes > 1 and not args.quiet:
                for s in exp.scenarios:
                    if len(exp.seeds_for(s)) == 1:
                        print(f"note: {s} does not depend on the seed (default variant, no background traffic): "
                              f"it runs once (n = 1), not {exp.episodes} times; --randomized draws a new episode per seed",
                              file=sys.stderr)
            done = res.done_keys()
            todo = [t for t in tasks if t.key not in done]
            if not args.quiet:
                print(sweep.episode_count(exp, tasks, len(tasks) - len(todo)))
                if len(tasks) < len(all_tasks):
                    print(f"only {', '.join(run)} on {', '.join(run_scenarios)}: {len(tasks)} of the experiment's "
                          f"{len(all_tasks)} episodes")
            stage = "episodes"
            with progress_bar(total=len(tasks), initial=len(tasks) - len(todo), unit="ep", disable=args.quiet,
                              desc=f"{exp.name} [{executor} x{workers or 'cluster'}]") as bar:
                for result in run_tasks(todo, executor, workers, on_error, ray_options):
                    res.append(result)
                    bar.set_postfix_str(f"{result.task.scenario}/{result.task.agent.name}/seed{result.task.seed}",
                                        refresh=False)
                    bar.update()
            stage = "finalize"
            res.finalize([t.key for t in all_tasks])  # keeps the rows of agents run in other parts
            stage = "report"  # episodes.csv is final: `av-mpc report DIR` alone finishes the run
            summary = write_report(res.path, figures=not args.no_figures)
    except KeyboardInterrupt as exc:
        print(f"\n{interrupt_name(exc)}: stopped{_stopped_in(stage, res.path)}; {_saved(res, tasks)}"
              f"{', the rest were cancelled' if stage == 'episodes' else ''}.\n"
              f"{_to_finish(stage, args.argv, res.path)}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:
        if stage == "set-up":  # nothing of the run to keep yet (or --out is no place for it)
            raise
        print(f"av-mpc evaluate: error: {_one_line(exc)}; {_saved(res, tasks)}; free space (or fix the cause), "
              f"then {_to_finish(stage, args.argv, res.path)}", file=sys.stderr)
        return 2
    if not args.quiet:
        print(comparison_table(summary))
        files = ["episodes.csv", "summary.json", "report.md", *([] if args.no_figures else ["figures/"]),
                 *(["videos/"] if args.video else [])]
        print(f"\nresults in {res.path}/ ({', '.join(files)})")
    return 1 if errors else 0


def _stopped_in(stage: str, out: Path) -> str:
    """Where a stopped ``av-mpc evaluate`` was, for its message ('' among the episodes)."""
    if stage == "set-up":
        return f" while setting up {out}"
    return " while writing the report" if stage in ("finalize", "report") else ""


def _saved(res: ResultsDir, tasks: list[EpisodeTask]) -> str:
    """How many of the run's episodes are saved, from the file (a row may be in before its count)."""
    try:
        kept = len(res.done_keys() & {t.key for t in tasks})
    except (ValueError, OSError):  # a file start() would have refused: the message is about the stop
        return f"the saved episodes are in {res.episodes_csv}"
    if not kept:
        return f"no episode of {len(tasks)} had finished"
    return f"{'all' if kept == len(tasks) else f'{kept} of'} {len(tasks)} episodes are saved in {res.episodes_csv}"


def _to_finish(stage: str, argv: list[str], out: Path) -> str:
    """The command that finishes a run stopped in ``stage``: the resume (which runs what is left,
    then puts episodes.csv in task order and reports), or once that is done the report alone."""
    if stage == "report":
        return f"write summary.json, report.md and figures/ with: av-mpc report {shlex.quote(str(out))}"
    return f"complete the run with: {resume_command(argv, out)}"


def _executor_of(args: argparse.Namespace):
    """(executor, workers, RayOptions or None) of the evaluate flags; fails before any work."""
    if args.ray_address is not None and args.executor not in (None, "ray"):
        raise ValueError(f"--ray-address needs --executor ray, not {args.executor}")
    executor = args.executor or ("ray" if args.ray_address else "process" if (args.workers or 1) > 1 else "sequential")
    if executor != "ray":
        return executor, args.workers or 1, None
    from agents.evaluation.ray_executor import RayOptions  # noqa: PLC0415

    options = RayOptions(address=args.ray_address, num_cpus=args.ray_num_cpus, max_retries=args.ray_max_retries)
    local = options.cluster_address() is None  # a private Ray has --workers CPUs (default 1)
    return executor, (args.workers or 1) if local else args.workers, options


def _json_mapping(text: str) -> dict[str, Any]:
    """An argparse type: a JSON object (a mapping of config overrides)."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not JSON ({exc.msg} at character {exc.pos}): {text!r}") from exc
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object such as '{{\"train\": {{...}}}}', got {text!r}")
    return value


def cmd_train(args: argparse.Namespace) -> int:
    try:
        from agents.baselines.rl import train  # noqa: PLC0415
    except ImportError as exc:
        raise RuntimeError(f'training needs the rl extra: pip install -e ".[rl]" ({exc})') from exc
    from av_mpc_env.registry import resolve_scenario  # noqa: PLC0415

    name = resolve_scenario(args.scenario)[0]  # a YAML file is registered under its name
    check_out_dir(args.out, "the folder of the model")  # before training, not after
    path = train(args.algo, name, args.steps, args.seed, args.out, config=args.overrides,
                 randomized=not args.default_variant, progress=True, agent_config=args.config)
    print(f"saved {path}; evaluate it with: av-mpc evaluate --scenario {args.scenario} --agent rl:{path}")
    return 0


def check_out_dir(path: Path, what: str) -> None:
    """Refuse, before any work, an ``--out`` directory that is a file or lies inside one:
    making it would fail with a bare "File exists" / "Not a directory" (after training, for
    ``train``), which does not say that ``--out`` names a directory."""
    for p in (path, *path.parents):
        if p.exists():  # the nearest existing path is what the command would create DIR in
            if not p.is_dir():
                where = "is a file" if p == path else f"is inside {p}, which is a file"
                raise NotADirectoryError(
                    f"--out {path} {where}, but --out must be a directory ({what}); choose another "
                    "--out: an existing directory, or a path that does not exist yet (it is created)"
                )
            return


def cmd_report(args: argparse.Namespace) -> int:
    from agents.evaluation.report import comparison_table, progress_line, write_report  # noqa: PLC0415

    try:
        summary = write_report(args.dir, figures=not args.no_figures)
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        print(f"av-mpc report: error: {_one_line(exc)}; the episodes are untouched: free space, then run "
              f"av-mpc report {shlex.quote(str(args.dir))} again", file=sys.stderr)
        return 2
    print(progress_line(args.dir) + "\n")
    print(comparison_table(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
