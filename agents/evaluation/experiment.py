"""Experiment definitions: which agents, on which scenarios, over which seeds.

An experiment is a YAML file in ``configs/experiments/`` (see ``paper-cut-in.yaml``)::

    name: paper-cut-in
    scenarios: [cut-in]          # registered names, or scenario YAML files (relative to this file)
    randomized: false            # true: the scenarios' randomized variants
    agents:                      # a registered name, or a mapping with a label and overrides
      - pd
      - {agent: mpc-no-penalty, label: mpc-no-penalty-tight, config: {mpc: {a_min_mps2: -0.981}}}
      - {agent: ppo, scenarios: [cut-in]}   # only where a model was trained
      - {agent: sac, training_seeds: [0, 1, 2]}   # one agent per training seed: sac-seed0, ...
      - {agent: am-mpc, env: {action: {mode: velocity}}}   # env overrides for this agent only
      - {agent: joint-mpc, cells: {env.ego.actuator.tau_s: [0.5]}}   # only these sweep cells
    episodes: 1                  # seeds seed .. seed + episodes - 1, the same for every agent
    seed: 0
    reference: pd                # paired differences against this agent (default: the first)
    plugins: [myagents.py]       # modules or .py files imported first: they register agents (agents.plugins)
    env: {}                      # overrides of every scenario's config
    scenario_overrides: {}       # per scenario: {cut-in: {...}}
    sweep:                       # optional grid of cells (agents.evaluation.sweep)
      env.ego.actuator.tau_s: [0.25, 0.5, 1.0]
      agent.actuator_tau_s: [0.5]
    scenario_sweeps: {}          # per scenario: extra axes {leader-braking: {env.vehicles.0.x_m: [20.0]}}

**Training seeds.** An RL agent's result depends on the seed it was trained with as much as on
the evaluation seeds, so one model is one sample. ``training_seeds: [0, 1, 2]`` on a registered
RL agent (one whose config has ``seed``: ``ppo``, ``sac``, ``ppo-dr``, ``sac-sde``) expands the entry into
one agent per training seed, labelled ``<label>-seed<k>`` with ``config: {seed: k}`` (the
model ``<algo>-<scenario>-seed<k>.zip``) and ``group: <label>``; the report shows each of
them and, per group, the mean over the training seeds with a t interval across them
(:func:`agents.evaluation.report.training_seed_summary`). ``group`` can also be set by hand,
e.g. to pool ``rl:PATH`` models of one algorithm.

**RL agents run on their training env.** An RL model was trained on an env config (the
overrides in its sidecar, e.g. ``action.mode: velocity``); the evaluation applies them as the
entry's ``env`` (:func:`with_training_envs`) and refuses an experiment that sets one of them
to another value.

The command line can replace scenarios, agents, episodes and seed (``av-mpc evaluate --help``);
a run whose scenarios or agents were replaced is renamed after what it runs
(:func:`with_overrides`).

**Deterministic scenarios run once.** A scenario whose episode does not depend on the seed
(default variant, no background traffic: :func:`seed_matters`) gives the same episode for
every seed; repeating it would count one episode as N independent samples. Such a scenario
runs only the first seed (n = 1), whatever ``episodes`` says (:meth:`Experiment.seeds_for`).
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from av_mpc_env.config import ConfigError, check_field, deep_merge, from_dict, load_yaml, spec
from av_mpc_env.registry import ScenarioEntry, register_scenario, resolve_scenario, scenario_entry, scenario_names
from av_mpc_env.resources import config_path, yaml_stems

DEFAULT_EXPERIMENT = "paper-cut-in"


@dataclass(frozen=True)
class AgentSpec:
    """One agent column of an experiment: a registered agent (or ``rl:PATH``) with overrides."""

    agent: str
    label: str | None = None  # the name in tables and figures; default: the agent name
    config: dict[str, Any] = field(default_factory=dict)
    scenarios: tuple[str, ...] = ()  # run only on these scenarios (e.g. an RL model's); () = all
    #: env overrides for this agent's episodes only, merged last, e.g. ``{action: {mode: velocity}}``
    #: for an agent that commands speeds (validated with every scenario's config before the run)
    env: dict[str, Any] = field(default_factory=dict)
    #: run only in the sweep cells whose value of each of these sweep keys is in its list, e.g.
    #: ``{env.ego.actuator.tau_s: [0.1, 0.5, 1.0]}`` for a slow agent on a coarser grid; a
    #: scenario that does not sweep the key runs every cell (:func:`agents.evaluation.sweep.runs_in`)
    cells: dict[str, Any] = field(default_factory=dict)
    #: training seeds of an RL agent: the entry becomes one agent per seed (see the module doc)
    training_seeds: tuple[int, ...] = spec((), lo=0)
    #: the label of the entry this agent was expanded from (or a hand-set pooling group): the
    #: report's across-training-seed table pools the agents of a group
    group: str | None = None

    def validate(self, where: str) -> None:
        if not self.training_seeds:
            return
        where = f"{where}.training_seeds"
        if len(set(self.training_seeds)) != len(self.training_seeds):
            raise ConfigError(f"{where}: seeds must be unique, got {list(self.training_seeds)}")
        if self.group is not None:
            raise ConfigError(f"{where}: give training_seeds or group, not both (expanded agents get "
                              f"group {self.name!r})")
        if "seed" in self.config:
            raise ConfigError(f"{where}: config.seed {self.config['seed']!r} conflicts with training_seeds; "
                              "remove one")
        from agents.base import make_agent  # noqa: PLC0415 (agents import this module)

        # the agent's resolved config, not its YAML: ppo-dr.yaml inherits `seed` from ppo.yaml
        if self.agent.startswith("rl:") or not hasattr(getattr(make_agent(self.agent), "config", None), "seed"):
            raise ConfigError(f"{where}: {self.agent!r} has no training seed to choose; training_seeds needs a "
                              "registered RL agent whose config has `seed` (ppo, sac, ppo-dr, sac-sde)")

    def expanded(self) -> tuple[AgentSpec, ...]:
        """One agent per training seed (``<label>-seed<k>``, ``config.seed = k``, ``group =
        <label>``); the agent itself without ``training_seeds``."""
        if not self.training_seeds:
            return (self,)
        return tuple(replace(self, label=f"{self.name}-seed{k}", config={**self.config, "seed": k},
                             training_seeds=(), group=self.name) for k in self.training_seeds)

    def runs_on(self, scenario: str) -> bool:
        return not self.scenarios or scenario in self.scenarios

    @property
    def name(self) -> str:
        return self.label or self.agent


@dataclass(frozen=True)
class Experiment:
    name: str = "custom"
    description: str = ""
    #: registered scenario names (a YAML path given in the file or on the command line becomes
    #: its scenario's name here, and its absolute path goes to ``scenario_files``)
    scenarios: tuple[str, ...] = ("cut-in",)
    randomized: bool = False
    agents: tuple[AgentSpec, ...] = ()
    episodes: int = spec(1, lo=1, hi=100000)
    seed: int = spec(0, lo=0)
    env: dict[str, Any] = field(default_factory=dict)
    scenario_overrides: dict[str, Any] = field(default_factory=dict)
    trace_seeds: tuple[int, ...] = spec((), doc="seeds whose traces are plotted; default: the first")
    sweep: dict[str, Any] = field(default_factory=dict)  # key path -> values (agents.evaluation.sweep)
    scenario_sweeps: dict[str, Any] = field(default_factory=dict)  # scenario -> {key path: values}
    scenario_files: dict[str, str] = field(default_factory=dict)  # scenario name -> its YAML file
    reference: str | None = spec(None, doc="agent label of the paired comparisons; default: the first agent")
    #: modules or ``.py`` files that register agents on import (:mod:`agents.plugins`); a file as
    #: its absolute path once loaded, so that a resumed run or a report imports it again
    plugins: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        # an entry with training_seeds is stored as its per-seed agents (idempotent), so
        # tasks, configs, labels and the saved experiment.yaml all see plain agents
        agents = tuple(e for a in self.agents for e in a.expanded())
        if agents != self.agents:
            object.__setattr__(self, "agents", agents)

    @property
    def groups(self) -> dict[str, tuple[str, ...]]:
        """{group: labels of its agents} (training seeds of one RL agent, in agent order)."""
        out: dict[str, tuple[str, ...]] = {}
        for a in self.agents:
            if a.group is not None:
                out[a.group] = (*out.get(a.group, ()), a.name)
        return out

    def validate(self, where: str) -> None:
        # first (their agents and scenarios are named below); saved as imported (a file absolute)
        object.__setattr__(self, "plugins", import_plugins(self.plugins, f"{where}.plugins"))
        for name, path in self.scenario_files.items():
            try:  # e.g. a resumed run in a new process: register the files again
                register_scenario(path, name)
            except ConfigError as exc:
                raise ConfigError(f"{where}.scenario_files.{name}: {exc}") from None
        _check_scenarios(self.scenarios, f"{where}.scenarios")
        labels = [a.name for a in self.agents]
        _check_labels(labels, f"{where}.agents")
        clash = sorted(set(self.groups) & set(labels))
        if clash:
            raise ConfigError(f"{where}.agents: group {clash[0]!r} is also an agent label; rename one")
        known = scenario_names()
        for s in self.scenario_overrides:
            if s not in known:
                raise ConfigError(f"{where}.scenario_overrides: unknown scenario {s!r}; available: {', '.join(known)}")
        for a in self.agents:
            for s in a.scenarios:
                if s not in known:
                    raise ConfigError(
                        f"{where}.agents.{a.name}.scenarios: unknown scenario {s!r}; available: {', '.join(known)}"
                    )
        if self.agents:
            _check_reference(self.reference, labels, f"{where}.reference")
        from agents.evaluation import sweep  # noqa: PLC0415

        for s in self.scenario_sweeps:
            if s not in scenario_names():  # a scenario not run (--scenario) is ignored
                raise ConfigError(f"{where}.scenario_sweeps: unknown scenario {s!r}; available: {', '.join(scenario_names())}")
        for s in self.scenarios:
            sweep.axes_for(self, s)  # malformed keys, empty lists
        sweep.check_agent_specs(self)

    @property
    def n_cells(self) -> dict[str, int]:
        """Sweep cells per scenario (1 without a sweep)."""
        from agents.evaluation import sweep  # noqa: PLC0415

        return {s: len(sweep.cells(sweep.axes_for(self, s))) for s in self.scenarios}

    def scenario_entry(self, name: str) -> ScenarioEntry | None:
        """What a worker process needs to register ``name``; None for a built-in scenario."""
        entry = scenario_entry(name)
        return None if entry.builtin else entry

    @property
    def seeds(self) -> range:
        return range(self.seed, self.seed + self.episodes)

    def seeds_for(self, scenario: str, env: dict[str, Any] | None = None) -> range:
        """The seeds run on ``scenario`` (with the env overrides ``env``, default
        :meth:`env_config`; e.g. a sweep cell's): all of :attr:`seeds`, or only the first where
        the episode does not depend on the seed (:func:`seed_matters`)."""
        from av_mpc_env import load_scenario_config  # noqa: PLC0415
        from av_mpc_env.config import deep_merge  # noqa: PLC0415

        overrides = deep_merge(self.env_config(scenario) if env is None else env, {"randomized": self.randomized})
        try:
            cfg = load_scenario_config(scenario, overrides)
        except ConfigError:  # reported with its context (e.g. the sweep cell) by the caller's validation
            return self.seeds
        return self.seeds if seed_matters(cfg) else range(self.seed, self.seed + 1)

    def env_config(self, scenario: str) -> dict[str, Any]:
        """The env overrides for one scenario (experiment-wide, then per scenario)."""
        from av_mpc_env.config import deep_merge  # noqa: PLC0415

        return deep_merge(self.env, self.scenario_overrides.get(scenario, {}))


def _check_scenarios(scenarios: tuple[str, ...], where: str) -> None:
    """Registered scenario names, each once (a results row is keyed by its scenario)."""
    for s in scenarios:
        try:
            scenario_entry(s)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    if len(set(scenarios)) != len(scenarios):
        raise ConfigError(f"{where}: scenario names must be unique, got {list(scenarios)}")


def _check_labels(labels: list[str], where: str) -> None:
    """Agent labels, each once and each its own file name: a label names its results rows,
    config/agent-<label>.yaml and traces/<scenario>/<label>/."""
    if len(set(labels)) != len(labels):
        raise ConfigError(f"{where}: labels must be unique, got {labels}")
    files: dict[str, str] = {}
    for label in labels:
        if safe_name(label).strip(".") == "":
            raise ConfigError(f"{where}: label {label!r} cannot name a folder (traces/<scenario>/<label>/); "
                              "use letters or digits")
        other = files.setdefault(safe_name(label), label)
        if other != label:
            raise ConfigError(
                f"{where}: labels {other!r} and {label!r} map to the same file name "
                f"{safe_name(label)!r} (characters other than A-Z a-z 0-9 . _ - become _); rename one"
            )


def _check_reference(reference: str | None, labels: list[str], where: str) -> None:
    """The reference of the paired comparisons is an agent of the run (None: the first)."""
    if reference is not None and reference not in labels:
        raise ConfigError(f"{where}: {reference!r} is not an agent of the run; agents: {', '.join(labels)}")


def seed_matters(cfg: Any) -> bool:
    """Whether an episode of the scenario config depends on the reset seed: a randomized draw
    (randomized with at least one range) or background traffic at random positions. Agents
    and the simulator are deterministic otherwise."""
    return bool((cfg.randomized and cfg.randomization) or cfg.traffic.count > 0)


def _normalize_agents(data: dict[str, Any]) -> dict[str, Any]:
    agents = data.get("agents", ())
    if isinstance(agents, (list, tuple)):
        data = dict(data, agents=[{"agent": a} if isinstance(a, str) else a for a in agents])
    return data


def load_experiment(name_or_path: str | Path) -> Experiment:
    """Load a shipped ``configs/experiments/<name>.yaml`` or a YAML path; validates every key.

    Scenario paths in the file are relative to the file's folder (or the working directory).
    """
    path: Any = Path(name_or_path)
    if not path.suffix:
        path = config_path("experiments", f"{name_or_path}.yaml")
    if not path.is_file():
        raise ConfigError(f"experiment file not found: {path}; known experiments: {', '.join(known_experiments())}")
    data = _normalize_agents(load_yaml(path))
    if isinstance(data.get("plugins"), (list, tuple)):  # first: the agents below may be theirs
        data = dict(data, plugins=import_plugins(data["plugins"], f"{path.name}.plugins",
                                                 Path(str(path)).resolve().parent))
    if isinstance(data.get("scenarios"), (list, tuple)):
        names, files = _scenario_refs(data["scenarios"], Path(str(path)).resolve().parent, f"{path.name}.scenarios")
        data = dict(data, scenarios=names, scenario_files={**data.get("scenario_files", {}), **files})
    return from_dict(Experiment, data, where=path.name)


def import_plugins(refs: Any, where: str, base_dir: Path | None = None) -> tuple[str, ...]:
    """Import every plugin of ``refs`` (:func:`agents.plugins.import_plugin`); how the run saves
    them. ``where``: the key path (``exp.yaml.plugins``, each named with its index) or a flag."""
    from agents.plugins import import_plugin  # noqa: PLC0415 (agents import this module)

    if isinstance(refs, str):
        raise ConfigError(f"{where}: expected a list of modules or .py files, got {refs!r}; write [{refs}]")
    return tuple(dict.fromkeys(import_plugin(ref, where if where.startswith("--") else f"{where}.{i}", base_dir)
                               for i, ref in enumerate(refs)))


def known_experiments() -> list[str]:
    """The shipped experiments (``configs/experiments/*.yaml``)."""
    return yaml_stems("experiments")


def _scenario_refs(refs: list[Any], base_dir: Path | None, where: str) -> tuple[list[Any], dict[str, str]]:
    """Scenario names and ``{name: absolute path}`` of the YAML files among ``refs``."""
    names, files = [], {}
    for ref in refs:
        if not isinstance(ref, str):
            names.append(ref)  # from_dict reports the type error
            continue
        try:
            name, path = resolve_scenario(ref, base_dir)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        names.append(name)
        if path is not None:
            files[name] = path
    return names, files


@dataclass(frozen=True)
class ArgumentNames:
    """What :func:`with_overrides` calls each replacement in its error messages: the flags of
    ``av-mpc evaluate`` by default, a caller's own argument names otherwise (the Python API's
    ``episodes=0`` is not the flag ``--episodes``)."""

    scenarios: str = "--scenario"
    agents: str = "--agent"
    episodes: str = "--episodes"
    seed: str = "--seed"
    randomized: str = "--randomized"
    reference: str = "--reference"


def with_overrides(
    exp: Experiment,
    scenarios: list[str] | None = None,
    agents: list[str] | None = None,
    episodes: int | None = None,
    seed: int | None = None,
    randomized: bool | None = None,
    reference: str | None = None,
    names: ArgumentNames = ArgumentNames(),
    plugins: list[str] | None = None,
) -> Experiment:
    """The experiment with command-line replacements (validated again).

    Replacing the scenarios or the agents makes it another experiment: its name becomes
    ``<scenarios>_<agents>`` (the default results folder is named after it) and its
    description says what runs and which experiment it came from, since the original text
    describes columns that may no longer be there. A ``reference`` not among the new agents
    falls back to the first agent. None keeps the experiment's value; an empty list is
    refused (it would run nothing, or silently the experiment's own list).

    :param names: what the replacements are called in error messages (default: the CLI flags).
    :param plugins: modules or ``.py`` files to import and add to the experiment's ``plugins``.
    """
    for key, values in (("scenarios", scenarios), ("agents", agents)):
        if values is not None and not values:
            raise ConfigError(f"{getattr(names, key)}: an empty list would run no {key}; give at least one, "
                              f"or leave it out for the experiment's own")
    data: dict[str, Any] = {}
    if scenarios:
        refs, files = _scenario_refs(list(scenarios), None, names.scenarios)
        _check_scenarios(tuple(refs), names.scenarios)
        data["scenarios"] = tuple(refs)
        data["scenario_files"] = {**exp.scenario_files, **files}
    if agents:
        data["agents"] = tuple(AgentSpec(agent=a) for a in agents)
        _check_labels([a.name for a in data["agents"]], names.agents)
    for key, value in (("episodes", episodes), ("seed", seed), ("randomized", randomized), ("reference", reference)):
        if value is not None:  # the ranges and types of the experiment YAML's keys, named as the caller's
            data[key] = check_field(Experiment, key, value, getattr(names, key))
    if reference is not None:
        _check_reference(reference, [a.name for a in data.get("agents", exp.agents)], names.reference)
    elif agents and exp.reference not in agents:
        data["reference"] = None
    if plugins:
        data["plugins"] = tuple(dict.fromkeys((*exp.plugins, *import_plugins(plugins, "--plugin"))))
    if scenarios or agents:  # another experiment: named and described after what runs
        preview = replace(exp, **data)
        data["name"], data["description"] = _run_name(preview), _run_description(preview, exp.name)
    fields = {f.name: getattr(exp, f.name) for f in dataclasses.fields(exp)}
    return from_dict(Experiment, {**fields, **data}, where="experiment")


def with_training_envs(exp: Experiment) -> Experiment:
    """The experiment with each RL agent's training env in its entry's ``env``.

    Why: a model acts on the spaces, and the meaning of the actions, of the env it was trained
    on; one trained with ``action.mode: velocity`` run on the default env (acceleration, the
    same ``Box``) is another controller, without an error. So an RL agent's episodes run on the
    env overrides of its training (:func:`agents.baselines.rl.training_env`: ``rl:PATH``'s
    sidecar, the config's ``env`` for ``ppo``, ``sac``, ...), applied as an entry's ``env`` is
    and saved with it in experiment.yaml. A key of them that the experiment sets to another
    value (its ``env``, ``scenario_overrides``, the entry's ``env``, a sweep axis in the cells
    the agent runs) is refused, naming both: the run would not be the model's env, or not the
    experiment's. Agents without a training env are left as they are.
    """
    from agents.baselines.rl import training_env  # noqa: PLC0415 (agents import this module)

    agents = []
    for entry in exp.agents:
        trained, source = training_env(entry.agent, entry.config)
        if trained:
            _check_training_env(exp, entry, trained, source)
            entry = replace(entry, env=deep_merge(entry.env, trained))
        agents.append(entry)
    return exp if tuple(agents) == exp.agents else replace(exp, agents=tuple(agents))


def _check_training_env(exp: Experiment, entry: AgentSpec, trained: dict[str, Any], source: str) -> None:
    """ConfigError if the experiment sets a key of the agent's training env ``trained`` (read
    from ``source``) to another value, on a scenario the agent runs on."""
    from agents.evaluation import sweep  # noqa: PLC0415

    model = dict(sweep.leaves(trained))
    for s in (s for s in exp.scenarios if entry.runs_on(s)):
        given = (("the experiment's env", exp.env), (f"scenario_overrides.{s}", exp.scenario_overrides.get(s, {})),
                 (f"the env of agent {entry.name}", entry.env))
        for where, overrides in given:
            for path, value in sweep.leaves(overrides):
                for key in sweep.overlapping(path, model):
                    if path != key or value != model[key]:
                        raise _training_env_conflict(entry, s, key, model[key], source, f"{where} sets {path} = {value!r}",
                                                     f"remove {path} from {where}")
        for axis in (a for a in sweep.axes_for(exp, s) if a.target == "env"):
            conflict = sweep.conflicting_key(entry, axis, model)  # the rule of an agent's own env: one definition
            if conflict is not None:
                cells_fix = sweep.only_cells_of(axis, conflict, model[conflict])
                raise _training_env_conflict(
                    entry, s, conflict, model[conflict], source, f"the sweep runs {axis.key} at {list(sweep.values_run(entry, axis))}",
                    f"run the agent only in the cells of its value ({cells_fix})" if cells_fix
                    else "leave the agent out of this sweep",
                )


def _training_env_conflict(entry: AgentSpec, scenario: str, key: str, value: Any, source: str, given: str,
                           fix: str) -> ConfigError:
    return ConfigError(
        f"agent {entry.name} on {scenario}: its model was trained with {key} = {value!r} ({source}), but {given}; "
        f"an RL agent runs on the env it was trained on: {fix}, or evaluate a model trained on the env you want"
    )


def select_agents(exp: Experiment, names: list[str] | None) -> tuple[str, ...]:
    """The labels of the agents ``names`` picks (``--only-agent``): agent labels, or groups
    (``ppo`` = every training seed of the ppo entry); all agents when ``names`` is empty.
    ConfigError naming the unknown name and the choices."""
    labels = tuple(a.name for a in exp.agents)
    if not names:
        return labels
    groups = exp.groups
    chosen: list[str] = []
    for name in names:
        if name not in labels and name not in groups:
            raise ConfigError(f"--only-agent: {name!r} is not an agent of experiment {exp.name!r}; agents: "
                              f"{', '.join(labels)}" + (f"; groups: {', '.join(groups)}" if groups else ""))
        chosen += groups.get(name, (name,))
    return tuple(a for a in labels if a in chosen)


def select_scenarios(exp: Experiment, names: list[str] | None) -> tuple[str, ...]:
    """The scenarios ``names`` picks (``--only-scenario``), in experiment order; all when empty."""
    for name in names or ():
        if name not in exp.scenarios:
            raise ConfigError(f"--only-scenario: {name!r} is not a scenario of experiment {exp.name!r}; "
                              f"scenarios: {', '.join(exp.scenarios)}")
    return tuple(s for s in exp.scenarios if not names or s in names)


def _run_name(exp: Experiment) -> str:
    """``cut-in_speed-shaping-mpc``, ``cut-in+stop-line_pd+idm``; more than 3 agents: ``..._5-agents``."""
    names = [a.name for a in exp.agents]
    agents = "+".join(names) if len(names) <= 3 else f"{len(names)}-agents"
    return re.sub(r"[^A-Za-z0-9.+_-]+", "_", f"{'+'.join(exp.scenarios)}_{agents}")


def _run_description(exp: Experiment, source: str) -> str:
    variant = "randomized variants" if exp.randomized else "default configs"
    return (f"{', '.join(a.name for a in exp.agents)} on {', '.join(exp.scenarios)} ({variant}); "
            f"scenarios or agents chosen on the command line, other settings from experiment {source!r}.")


def safe_name(name: str) -> str:
    """A file-name-safe form of an agent label (``rl:models/ppo.zip`` -> ``rl_models_ppo.zip``)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name)
