"""Run an experiment from Python (a notebook) and get the episodes as a pandas DataFrame.

    from agents.evaluation.api import run_experiment
    df = run_experiment(scenarios=["cut-in"], agents=["idm", "am-mpc"], episodes=5, randomized=True)
    df.groupby("agent")[["collision", "min_front_gap_m", "rms_jerk"]].mean()

The same tasks, seeds and rows as ``av-mpc evaluate`` (:func:`~agents.evaluation.runner.run_episode`),
without a results directory.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from agents.evaluation.experiment import (
    DEFAULT_EXPERIMENT,
    ArgumentNames,
    Experiment,
    load_experiment,
    with_overrides,
    with_training_envs,
)
from agents.evaluation.runner import COLUMNS, check_agents, run_tasks, tasks_of
from agents.evaluation.sweep import validate_tasks

#: Errors about the replacements name these arguments, not the CLI flags that set the same keys.
ARGUMENTS = ArgumentNames(scenarios="scenarios", agents="agents", episodes="episodes", seed="seed",
                          randomized="randomized", reference="reference")


def run_experiment(
    experiment: str | Path | Experiment = DEFAULT_EXPERIMENT,
    *,
    scenarios: list[str] | None = None,
    agents: list[str] | None = None,
    episodes: int | None = None,
    seed: int | None = None,
    randomized: bool | None = None,
    executor: str = "sequential",
    workers: int = 1,
    traces: bool = False,
) -> Any:
    """Run ``experiment`` (a shipped name, a YAML path or an :class:`Experiment`) and return a
    ``pandas.DataFrame``, one row per episode in task order (the ``episodes.csv`` columns).

    The keyword arguments replace the experiment's values as the CLI flags do (``scenarios``
    take names or YAML paths; None keeps the experiment's, an empty list is refused). RL agents run on the env their models were trained on
    (:func:`~agents.evaluation.experiment.with_training_envs`), as with the CLI. ``traces=True`` keeps every episode's per-step trace in
    ``df.attrs["traces"][(scenario, agent, seed, cell)]`` (``cell`` is ``""`` without a sweep; dicts of numpy arrays, :data:`~av_mpc_env.TRACE_FIELDS`).
    An episode that raises, raises here.
    """
    import pandas as pd  # noqa: PLC0415 (a highway-env dependency; only needed here)

    for name, value in (("scenarios", scenarios), ("agents", agents)):
        if isinstance(value, str) or not (value is None or all(isinstance(v, str) for v in value)):
            raise TypeError(f"{name}: expected a list of names, got {value!r} (e.g. {name}=[{value!r}])")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: {workers!r} is out of range; allowed: an integer >= 1")
    exp = experiment if isinstance(experiment, Experiment) else load_experiment(experiment)
    exp = with_training_envs(with_overrides(exp, scenarios, agents, episodes, seed, randomized, names=ARGUMENTS))
    # the CLI's up-front checks: every config, what each agent can drive, the missing models
    from agents.evaluation.cli import resolved_configs  # noqa: PLC0415 - imported when a run starts

    resolved_configs(exp)
    tasks = tasks_of(exp, all_traces=traces)
    validate_tasks(tasks)  # a bad sweep cell is a ConfigError before any episode
    check_agents(tasks)  # so is an RL model that does not load or does not fit its env
    order = {t.key: i for i, t in enumerate(tasks)}
    results = sorted(run_tasks(tasks, executor, workers), key=lambda r: order[r.task.key])
    rows = [r.row for r in results]
    columns = [c for c in COLUMNS if c in rows[0]] + [c for c in rows[0] if c not in COLUMNS] if rows else list(COLUMNS)
    df = pd.DataFrame(rows, columns=columns)
    if traces:
        df.attrs["traces"] = {r.task.key: r.trace for r in results}
    return df
