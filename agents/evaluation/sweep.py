"""Sweeps: a grid of cells over env-config and agent-config key paths, each cell a set of episodes.

An experiment's ``sweep:`` section maps key paths to lists of values; the cells are the
Cartesian product of the lists (first key varies slowest)::

    sweep:
      env.ego.actuator.tau_s: [0.1, 0.25, 0.5, 0.75, 1.0]   # a dotted path into the scenario config
      env.ego.actuator.dead_time_s: [0.0, 0.1, 0.2, 0.3]
      agent.actuator_tau_s: [0.25, 0.5]                     # into the config of *every* agent
      agent[am-mpc in lane].actuator.tau_s: [0.25, 0.5]     # into the agent labelled "am-mpc in lane" only
    scenario_sweeps:                                        # extra axes for one scenario only
      leader-braking: {env.vehicles.0.timeline.0.accel_mps2: [-6.0, -7.0, -8.0]}
    agents:
      - {agent: am-mpc, cells: {env.ego.actuator.tau_s: [0.1, 1.0]}}  # a slow agent on fewer cells

Every cell runs the experiment's seeds (the same seeds in every cell: paired comparisons),
for every agent and scenario. Each results row carries its cell's values in columns named
after the key (``sweep.env.ego.actuator.tau_s``); a row of a scenario without that axis
leaves the column empty.

Choices:

* Key paths use the scenario YAML's structure; list elements are indexed by integers
  (``env.vehicles.0.x_m``), and the whole list is copied from the scenario's config with that
  element changed (the env's overrides replace lists, they do not merge them).
* A value may itself be a list (``env.ego.actuator.accel_limits_mps2: [[-3, 2], [-6, 4]]``):
  it replaces the key's whole list, and its column text is the list as written (``[-3, 2]``).
* ``agent.<path>`` must be a valid key of every agent of the experiment (an error names the
  agent that rejects it); target one agent with ``agent[<label>].<path>``.
* In a randomized run, a swept env key that the scenario's ``randomization`` also draws is
  fixed at the swept value in that cell: its range is dropped, the other ranges are still
  drawn per seed (so e.g. an out-of-range leader deceleration is not overwritten).
* No two cells may run the same episodes under two labels, so a key's values must differ as
  values (``[1, 1.0]`` is refused: one number) and no two keys may set one config value (the
  same key in ``sweep:`` and ``scenario_sweeps.<scenario>:``, a path inside another such as
  ``env.ego.actuator`` and ``env.ego.actuator.tau_s``, or ``agent.<path>`` and
  ``agent[<label>].<path>``); either is refused at load, naming the keys and values.
* An agent's ``env:`` is merged after the cell's env, so it must not set a swept env key to
  another value than a cell the agent runs (nor, in a randomized run, draw one in its
  ``randomization``): its value would run there under the cell's label. That is refused when
  the experiment loads, naming the agent and the key (the agent asked for its value
  explicitly, so the cell does not silently win either); ``cells:`` keeps an agent to the
  cells of its value. One rule (:func:`conflicting_key`) for an agent's own env and an RL
  model's training env (:func:`~agents.evaluation.experiment.with_training_envs`).
* An agent's ``cells:`` restricts it to the cells whose value of each listed key is in its
  list (a subset of the key's sweep values; a scenario without that axis runs all its cells):
  a costly agent can run a coarser grid. Its missing cells are empty in the tables and
  heatmaps, and paired comparisons pair only the cells both agents ran.
* Every cell's resolved config goes through the validated loaders
  (:func:`~av_mpc_env.load_scenario_config`, :func:`~agents.base.make_agent`) before the
  first episode, so an unknown key, an empty list or an out-of-range value is one line
  naming the sweep key, e.g. ``sweep env.ego.actuator.tau_s = -1 (scenario cut-in): ...``.
  The checks of what an agent can drive (:func:`agents.evaluation.cli.check_agent_env`: its
  action mode, the observation type the runner sets) look at each cell it runs in
  (:func:`cell_envs`), so PD in a swept velocity cell, or a swept ``env.observation.type``,
  is refused before the results folder.
"""

from __future__ import annotations

import copy
import itertools
import numbers
import re
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from av_mpc_env.config import ConfigError, deep_merge

if TYPE_CHECKING:
    from agents.evaluation.experiment import AgentSpec, Experiment

COLUMN_PREFIX = "sweep."
_KEY_RE = re.compile(r"^(env|agent)(?:\[([^\]]+)\])?\.(.+)$")


@dataclass(frozen=True)
class SweepAxis:
    """One swept key: where it goes and the values it takes."""

    key: str  # as written in the YAML, e.g. "env.ego.actuator.tau_s"
    target: str  # "env" or "agent"
    agent_label: str | None  # agent[<label>]: only that agent; None: every agent
    path: str  # dotted path inside the scenario or agent config
    values: tuple[Any, ...]

    @property
    def column(self) -> str:
        return COLUMN_PREFIX + self.key


#: One cell: each axis with its value for this cell.
Cell = tuple[tuple[SweepAxis, Any], ...]


def parse_axes(sweep: dict[str, Any], where: str = "sweep") -> tuple[SweepAxis, ...]:
    """The axes of a ``sweep:`` mapping; a clear error for a malformed key or an empty list."""
    axes = []
    for key, values in sweep.items():
        m = _KEY_RE.match(key)
        if m is None:
            raise ConfigError(
                f"{where}.{key}: a sweep key is env.<path>, agent.<path> or agent[<label>].<path>, "
                "e.g. env.ego.actuator.tau_s"
            )
        target, label, path = m.groups()
        if target == "env" and label is not None:
            raise ConfigError(f"{where}.{key}: [<label>] selects an agent; env keys have none (use scenario_sweeps)")
        if not isinstance(values, (list, tuple)):
            raise ConfigError(f"{where}.{key}: expected a list of values, got {values!r}")
        if not values:
            raise ConfigError(f"{where}.{key}: empty list; give at least one value")
        _check_repeats(f"{where}.{key}", values)
        axes.append(SweepAxis(key, target, label, path, tuple(values)))
    return tuple(axes)


def value_key(value: Any) -> Any:
    """What makes two sweep values one cell, hashable: numbers by value (``1`` and ``1.0`` are
    the same lag, though their CSV text differs), lists and mappings element by element."""
    if isinstance(value, bool):
        return (bool, value)  # True == 1 in Python, not in a config
    if isinstance(value, numbers.Real):
        return float(value)
    if isinstance(value, (list, tuple)):
        return tuple(value_key(v) for v in value)
    if isinstance(value, dict):
        return tuple(sorted((str(k), value_key(v)) for k, v in value.items()))
    return repr(value)


def _check_repeats(where: str, values: list[Any] | tuple[Any, ...]) -> None:
    """Refuse two values of one key that are the same value: they would be two cells that run
    the same episodes under two labels."""
    seen: dict[Any, Any] = {}
    for v in values:
        key = value_key(v)
        if key in seen:
            raise ConfigError(f"{where}: {seen[key]!r} and {v!r} in {list(values)} are the same value (one cell "
                              "twice); give each value once")
        seen[key] = v


def axes_for(exp: Experiment, scenario: str) -> tuple[SweepAxis, ...]:
    """The experiment-wide axes, then the scenario's own (``scenario_sweeps``); refuses two
    axes that set the same config value (:func:`_check_overlaps`)."""
    extra = exp.scenario_sweeps.get(scenario, {})
    axes = parse_axes(exp.sweep) + parse_axes(extra, f"scenario_sweeps.{scenario}")
    _check_overlaps(axes, len(exp.sweep), scenario)
    return axes


def _check_overlaps(axes: tuple[SweepAxis, ...], n_common: int, scenario: str) -> None:
    """Refuse two axes of which one would overwrite the other in every cell: the same key in
    ``sweep:`` and ``scenario_sweeps.<scenario>:``, one path inside the other
    (``env.ego.actuator`` and ``env.ego.actuator.tau_s``), or ``agent.<path>`` and
    ``agent[<label>].<path>``. Their cells would run the same episodes under different labels.
    ``n_common``: how many of ``axes`` come from ``sweep:`` (the rest: the scenario's own)."""
    def where(i: int) -> str:
        return "sweep" if i < n_common else f"scenario_sweeps.{scenario}"

    for i, a in enumerate(axes):
        for j in range(i + 1, len(axes)):
            b = axes[j]
            if not _same_target(a, b):
                continue
            if a.key == b.key:
                raise ConfigError(
                    f"{where(j)}.{b.key}: also swept in sweep: ({list(a.values)}); the scenario's values "
                    f"{list(b.values)} would replace them in every cell. Sweep a key in one place: remove it from "
                    f"sweep: (and give each scenario its values under scenario_sweeps:) or from {where(j)}"
                )
            raise ConfigError(
                f"{where(j)}.{b.key}: sets what {where(i)}.{a.key} also sets, so one of them would be overwritten "
                f"in every cell (cells that run the same episodes under different labels); sweep it under one key "
                f"(an agent's own values: agent[<label>] keys, or its cells:)"
            )


def _same_target(a: SweepAxis, b: SweepAxis) -> bool:
    """Whether ``a`` and ``b`` set one config value (for some agent): the same target, one
    path equal to or inside the other, and (agent keys) a label in common."""
    if a.target != b.target:
        return False
    if a.target == "agent" and None not in (a.agent_label, b.agent_label) and a.agent_label != b.agent_label:
        return False
    return paths_overlap(a.path, b.path)


def paths_overlap(a: str, b: str) -> bool:
    """Whether setting one dotted config path sets (part of) the other: equal, or one inside
    the other (``ego.actuator`` and ``ego.actuator.tau_s``)."""
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def swept_key(cell: Cell, path: str) -> str | None:
    """The key of the cell's env axis that sets (part of) ``path`` (e.g. ``action.mode``), if any."""
    return next((axis.key for axis, _ in cell if axis.target == "env" and paths_overlap(axis.path, path)), None)


def cells(axes: tuple[SweepAxis, ...]) -> list[Cell]:
    """The grid, first axis slowest; one empty cell when there is no axis."""
    return [tuple(zip(axes, combo)) for combo in itertools.product(*(a.values for a in axes))]


def columns(exp: Experiment) -> tuple[str, ...]:
    """The sweep columns of the experiment's rows, in the order the keys are first written."""
    out: dict[str, None] = {}
    for scenario in exp.scenarios:
        for axis in axes_for(exp, scenario):
            out[axis.column] = None
    return tuple(out)


def cell_values(cell: Cell) -> tuple[tuple[str, Any], ...]:
    """``((column, value), ...)``: what an :class:`EpisodeTask` and its row carry."""
    return tuple((axis.column, value) for axis, value in cell)


def fmt_value(value: Any) -> str:
    """The CSV text of a value; floats round-trip exactly (the same episode gives the same text)."""
    import numpy as np  # noqa: PLC0415

    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, np.integer):
        return str(int(value))
    return str(value)


def cell_id(values: dict[str, str]) -> str:
    """A text id of a cell from its columns' *text* (as in the CSV); ``""`` without sweep."""
    return ";".join(f"{c[len(COLUMN_PREFIX):]}={v}" for c, v in sorted(values.items()) if v != "")


def row_cell_id(row: dict[str, str]) -> str:
    """The :func:`cell_id` of a CSV row (its ``sweep.*`` columns)."""
    return cell_id({k: v for k, v in row.items() if k.startswith(COLUMN_PREFIX) and v is not None})


def parse_value(text: str) -> Any:
    """A sweep column's value read back: a number if it is one, None if empty, else the text."""
    if text == "":
        return None
    try:
        return float(text)
    except ValueError:
        return text


def override_at(base: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    """An override mapping that sets ``path`` (dotted) to ``value`` when deep-merged on ``base``.

    Mappings are created as needed (unknown keys are left to the config loader to reject);
    a list on the way is copied whole from ``base`` with the indexed element changed.
    """
    head, _, rest = path.partition(".")
    node = base.get(head) if isinstance(base, dict) else None
    if not rest:  # the value itself, also a whole list (e.g. ego.actuator.accel_limits_mps2)
        return {head: value}
    if isinstance(node, (list, tuple)):
        items = copy.deepcopy(list(node))
        idx_text, _, tail = rest.partition(".")
        if not idx_text.isdigit() or not int(idx_text) < len(items):
            raise ConfigError(f"{head}.{idx_text}: index out of range; the list has {len(items)} element(s)")
        idx = int(idx_text)
        if tail:
            element = items[idx] if isinstance(items[idx], dict) else {}
            items[idx] = deep_merge(element, override_at(element, tail, value))
        else:
            items[idx] = value
        return {head: items}
    return {head: override_at(node if isinstance(node, dict) else {}, rest, value)}


def env_override(base: dict[str, Any], cell: Cell, randomized: bool) -> dict[str, Any]:
    """The env overrides of one cell, given the scenario's config ``base`` (file + experiment env)."""
    out: dict[str, Any] = {}
    fixed = set()
    for axis, value in cell:
        if axis.target != "env":
            continue
        try:
            out = deep_merge(out, override_at(deep_merge(base, out), axis.path, value))
        except ConfigError as exc:
            raise ConfigError(f"sweep {axis.key}: {exc}") from None
        fixed.add(axis.path)
    ranges = base.get("randomization") or []
    if randomized and any(r.get("key") in fixed for r in ranges):
        out["randomization"] = [r for r in ranges if r.get("key") not in fixed]
    return out


def cell_envs(exp: Experiment, scenario: str) -> list[tuple[Cell, dict[str, Any]]]:
    """Each cell of ``scenario`` with its env overrides: the experiment's
    (:meth:`~agents.evaluation.experiment.Experiment.env_config`), then the cell's
    (:func:`env_override`); one empty cell with the experiment's without a sweep. What the
    episodes of a cell run on (an agent's own ``env`` goes on top), and what the up-front
    checks of a run look at."""
    axes = axes_for(exp, scenario)
    env = exp.env_config(scenario)
    if not axes:
        return [((), env)]
    from av_mpc_env import load_scenario_config  # noqa: PLC0415
    from av_mpc_env.config import to_dict  # noqa: PLC0415

    base = to_dict(load_scenario_config(scenario, env))
    return [(cell, deep_merge(env, env_override(base, cell, exp.randomized))) for cell in cells(axes)]


def agent_override(agent: AgentSpec, base: dict[str, Any], cell: Cell) -> AgentSpec:
    """The agent with the cell's ``agent.`` values merged into its config (``base``: its default)."""
    config = agent.config
    for axis, value in cell:
        if axis.target != "agent" or (axis.agent_label is not None and axis.agent_label != agent.name):
            continue
        config = deep_merge(config, override_at(deep_merge(base, config), axis.path, value))
    return agent if config is agent.config else replace(agent, config=config)


def describe_cell(cell: Cell, scenario: str | None = None) -> str:
    where = f" (scenario {scenario})" if scenario else ""
    return ", ".join(f"{a.key} = {v!r}" for a, v in cell) + where


def check_agent_specs(exp: Experiment) -> None:
    """``agent[<label>]`` must name an agent of the experiment; an agent's ``cells:`` must
    name swept keys and values of the scenarios it runs on; its ``env:`` must not set a swept
    env key (:func:`_check_agent_env`)."""
    labels = {a.name for a in exp.agents}
    for scenario in exp.scenarios:
        for axis in axes_for(exp, scenario):
            if axis.agent_label is not None and axis.agent_label not in labels:
                raise ConfigError(
                    f"sweep {axis.key}: no agent labelled {axis.agent_label!r}; labels: {', '.join(sorted(labels))}"
                )
    for agent in exp.agents:
        _check_cells(exp, agent)
        _check_agent_env(exp, agent)
    _check_untargeted_agents(exp)


def _check_untargeted_agents(exp: Experiment) -> None:
    """Refuse an ``agent[<label>]`` axis whose cells another agent runs in more than one of: that
    agent's episodes do not change along the axis, so it would run the same episodes once per
    value and the report would pool the copies as independent samples (n doubled, intervals too
    narrow). Such an agent is kept to one value with ``cells:``."""
    for scenario in exp.scenarios:
        for axis in axes_for(exp, scenario):
            if axis.target != "agent" or axis.agent_label is None or len(axis.values) < 2:
                continue
            for agent in exp.agents:
                if agent.name == axis.agent_label or not agent.runs_on(scenario):
                    continue
                allowed = agent.cells.get(axis.key, axis.values)
                if len({value_key(v) for v in allowed}) > 1:
                    raise ConfigError(
                        f"sweep {axis.key}: agent {agent.name} does not change along it and would run the same "
                        f"episodes once per value ({len(allowed)} copies pooled as samples); keep it to one "
                        f"value: {{agent: {agent.agent}, label: {agent.name}, cells: {{{axis.key}: "
                        f"[{fmt_value(axis.values[0])}]}}}}"
                    )


def _check_agent_env(exp: Experiment, agent: AgentSpec) -> None:
    """Refuse an agent ``env:`` that would change a swept env key in a cell the agent runs.

    The agent's env is merged after the cell's (it is that agent's own setting, e.g. the
    velocity mode of the AM agents, or an RL model's training env once
    :func:`~agents.evaluation.experiment.with_training_envs` put it there), so a key of it
    that a sweep varies would run the agent's value in every cell while the rows carry the
    cell's. The agent asked for its value explicitly, so neither may silently win; an agent
    that runs only in the cells of its own value (``cells:``) is fine. In a randomized run the
    same holds for a ``randomization`` list in the agent's env that draws the swept key again
    (the cell had dropped that range).
    """
    if not agent.env:
        return
    own = dict(leaves(agent.env))
    ranges = own.get("randomization") if exp.randomized else None
    drawn = {r.get("key") for r in ranges if isinstance(r, dict)} if isinstance(ranges, list) else set()
    for scenario in (s for s in exp.scenarios if agent.runs_on(s)):
        for axis in (a for a in axes_for(exp, scenario) if a.target == "env"):
            key = conflicting_key(agent, axis, own)
            if key is None and axis.path not in drawn:
                continue
            how = f"sets {key} = {own[key]!r}" if key is not None else f"draws {axis.path} (randomization)"
            cells_fix = only_cells_of(axis, key, own[key]) if key is not None else None
            raise ConfigError(
                f"agents.{agent.name}.env: {how}, but sweep key {axis.key} runs it at {list(values_run(agent, axis))} "
                f"(scenario {scenario}); the agent's env would run its own value in those cells under the cell's "
                f"label. Remove it from the agent's env (the cells set it)"
                + (f", or run the agent only in the cells of its value ({cells_fix})" if cells_fix else "")
            )


def leaves(tree: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """(dotted path, value) of every non-mapping value of ``tree`` (a list is one value, as the
    env's overrides replace lists whole)."""
    out: list[tuple[str, Any]] = []
    for key, value in tree.items():
        path = f"{prefix}{key}"
        out += leaves(value, f"{path}.") if isinstance(value, dict) else [(path, value)]
    return out


def overlapping(path: str, keys: dict[str, Any]) -> list[str]:
    """The keys of ``keys`` that ``path`` sets or lies in (``vehicles`` and ``vehicles.0.x_m``)."""
    return [k for k in keys if paths_overlap(path, k)]


def values_run(agent: AgentSpec, axis: SweepAxis) -> tuple[Any, ...]:
    """The values of ``axis`` in the cells ``agent`` runs (its ``cells:`` list of the key, else all)."""
    return tuple(agent.cells.get(axis.key, axis.values))


def conflicting_key(agent: AgentSpec, axis: SweepAxis, env: dict[str, Any]) -> str | None:
    """The key of ``env`` (env overrides of ``agent`` as :func:`leaves`: dotted path -> value,
    merged after the cell's) whose value ``axis`` changes in a cell the agent runs; None if
    none. A key that the axis path lies in or inside conflicts whatever the values (one of the
    two replaces the other's mapping or list); the key itself only at another value."""
    values = {value_key(v) for v in values_run(agent, axis)}
    for key in overlapping(axis.path, env):
        if axis.path != key or values != {value_key(env[key])}:
            return key
    return None


def only_cells_of(axis: SweepAxis, key: str, value: Any) -> str | None:
    """The ``cells:`` entry that runs an agent only where ``axis`` agrees with its env's
    ``key = value`` (None: no cell does)."""
    if axis.path == key and value_key(value) in {value_key(v) for v in axis.values}:
        return f"cells: {{{axis.key}: [{value!r}]}}"
    return None


def _check_cells(exp: Experiment, agent: AgentSpec) -> None:
    swept: dict[str, dict[Any, Any]] = {}  # key -> {value_key: value}
    for scenario in (s for s in exp.scenarios if agent.runs_on(s)):
        for axis in axes_for(exp, scenario):
            swept.setdefault(axis.key, {}).update((value_key(v), v) for v in axis.values)
    for key, values in agent.cells.items():
        where = f"agents.{agent.name}.cells.{key}"
        if key not in swept:
            raise ConfigError(f"{where}: not a swept key of this agent's scenarios; swept: {', '.join(swept) or 'none'}")
        if not isinstance(values, (list, tuple)) or not values:
            raise ConfigError(f"{where}: a non-empty list of the sweep's values, got {values!r}")
        extra = [v for v in values if value_key(v) not in swept[key]]
        if extra:
            raise ConfigError(f"{where}: {extra} not among the sweep's values {list(swept[key].values())}")


def runs_in(agent: AgentSpec, cell: Cell) -> bool:
    """Whether ``agent`` runs in ``cell``: each of its ``cells:`` keys that the cell sweeps has a
    listed value."""
    values = {axis.key: value_key(value) for axis, value in cell}
    return all(values[key] in {value_key(v) for v in allowed} for key, allowed in agent.cells.items() if key in values)


def validate_tasks(tasks: list[Any]) -> None:
    """Validate every distinct env and agent config of a sweep's tasks with the config loaders.

    Raises a one-line :class:`ConfigError` naming the sweep cell and the loader's message.
    ``tasks`` are :class:`~agents.evaluation.runner.EpisodeTask`; tasks without a cell or an
    agent ``env`` override are left to the usual checks of the experiment.
    """
    import json  # noqa: PLC0415

    from agents.base import make_agent  # noqa: PLC0415
    from av_mpc_env import load_scenario_config  # noqa: PLC0415

    seen_env: set[str] = set()
    seen_agent: set[str] = set()
    for task in tasks:
        if not task.sweep and not task.agent.env:
            continue
        cell = ", ".join(f"{c[len(COLUMN_PREFIX):]} = {v!r}" for c, v in task.sweep)
        parts = ([f"sweep cell {cell}"] if cell else []) + ([f"env of agent {task.agent.name}"] if task.agent.env else [])
        where = ", ".join(parts)
        env_key = json.dumps([task.scenario, task.env_config, task.randomized], sort_keys=True, default=str)
        if env_key not in seen_env:
            seen_env.add(env_key)
            try:
                load_scenario_config(task.scenario, deep_merge(task.env_config, {"randomized": task.randomized}))
            except ConfigError as exc:
                raise ConfigError(f"{where} (scenario {task.scenario}): {exc}") from None
        agent_key = json.dumps([task.agent.agent, task.agent.config], sort_keys=True, default=str)
        if agent_key not in seen_agent and any(c.startswith(COLUMN_PREFIX + "agent") for c, _ in task.sweep):
            seen_agent.add(agent_key)
            try:
                make_agent(task.agent.agent, task.agent.config)
            except (ConfigError, ValueError, TypeError) as exc:
                raise ConfigError(f"{where} (agent {task.agent.name}): {exc}") from None


def episode_count(exp: Experiment, tasks: list[Any], done: int = 0) -> str:
    """The line the CLI prints before the run, e.g. ``240 episodes: 3 scenario(s) x 20 sweep
    cells x 2 agent(s) x 2 seed(s)``.

    The factors are those of ``tasks`` (:class:`~agents.evaluation.runner.EpisodeTask`, the
    episodes this command runs: a part of the experiment with ``--only-agent`` /
    ``--only-scenario``), so they multiply to what runs; where they multiply to more (an
    agent's ``scenarios:`` or ``cells:``, a scenario that runs one seed) the line says "at
    most" and why.
    """
    scenarios = list(dict.fromkeys(t.scenario for t in tasks))
    agents = {t.agent.name for t in tasks}
    n_cells = [exp.n_cells[s] for s in scenarios]
    cells_text = ""
    if exp.sweep or exp.scenario_sweeps:
        cells_text = (f"{n_cells[0]} sweep cells x " if len(set(n_cells)) == 1 else
                      f"{'/'.join(map(str, n_cells))} sweep cells (per scenario) x ")
    text = (f"{len(tasks)} episodes: {len(scenarios)} scenario(s) x {cells_text}{len(agents)} agent(s) "
            f"x {exp.episodes} seed(s)")
    if sum(n_cells) * len(agents) * exp.episodes > len(tasks):
        seeds: dict[tuple[str, str], set[int]] = {}
        for t in tasks:
            seeds.setdefault((t.scenario, t.cell), set()).add(t.seed)
        why = [*(["some agents run on fewer scenarios or cells"]
                 if any(a.scenarios or a.cells for a in exp.agents if a.name in agents) else []),
               *(["a scenario that does not depend on the seed runs once"]
                 if any(len(s) < exp.episodes for s in seeds.values()) else [])]
        text += " at most" + (f" ({'; '.join(why)})" if why else "")
    return text + (f"; {done} already done, {len(tasks) - done} to run" if done else "")
