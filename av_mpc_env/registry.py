"""The one scenario registry: name -> YAML mapping (+ optional env class) -> gymnasium ids.

A scenario is its YAML alone, run by :class:`~av_mpc_env.scenarios.base.ScenarioEnv`; every
built-in scenario is (the ``*.yaml`` files of the shipped ``configs/scenarios/``,
:mod:`av_mpc_env.resources`). A subclass is needed only for custom Python behaviour and is
given with ``cls=``. Every registered scenario ``S`` gets the gymnasium ids
``av_mpc_env/S-v0`` and ``av_mpc_env/S-randomized-v0``; :func:`load_scenario_config` gives
its validated config.

    import av_mpc_env
    name = av_mpc_env.register_scenario("my-merge.yaml")           # name from the file
    av_mpc_env.register_scenario({"road": {"lanes": 3}, ...}, "three-lanes")
    gym.make("av_mpc_env/my-merge-randomized-v0")

A registered entry is picklable, so process and Ray workers re-register a scenario the parent
registered from a file or a mapping (:func:`ensure_registered`).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import parse_env_id
from highway_env.envs.common.abstract import AbstractEnv

from av_mpc_env.config import ConfigError, deep_merge, from_dict, load_yaml
from av_mpc_env.env_config import ScenarioConfig
from av_mpc_env.resources import config_path, yaml_stems

NAMESPACE = "av_mpc_env"
#: The env class of every scenario registered without ``cls=`` (all the built-in ones).
GENERIC_ENTRY_POINT = "av_mpc_env.scenarios.base:ScenarioEnv"
_YAML_SUFFIXES = (".yaml", ".yml")


@dataclass(frozen=True)
class ScenarioEntry:
    """One registered scenario.

    :param data: the scenario's YAML mapping (``scenario:`` set to ``name``).
    :param source: where it came from (a file path, or ``"<mapping>"``), for error messages.
    :param entry_point: the env class as ``"module:Class"``.
    :param builtin: shipped with av-mpc (workers always have it).
    """

    name: str
    data: dict[str, Any] = field(repr=False)
    source: str
    entry_point: str = GENERIC_ENTRY_POINT
    builtin: bool = False


_SCENARIOS: dict[str, ScenarioEntry] = {}


def env_id(scenario: str, randomized: bool = False) -> str:
    """The gymnasium id of a registered scenario, e.g. ``env_id("cut-in") == "av_mpc_env/cut-in-v0"``."""
    scenario_entry(scenario)
    return f"{NAMESPACE}/{scenario}{'-randomized' if randomized else ''}-v0"


def scenario_names() -> tuple[str, ...]:
    """Every registered scenario, built-ins first."""
    return tuple(_SCENARIOS)


def scenario_entry(name: str) -> ScenarioEntry:
    """The entry of ``name``; a :class:`ConfigError` listing the registered names if unknown."""
    try:
        return _SCENARIOS[name]
    except KeyError:
        raise ConfigError(
            f"unknown scenario {name!r}; available: {', '.join(_SCENARIOS)}, or a path to a scenario "
            "YAML file (see README 'Add a scenario')"
        ) from None


def register_scenario(
    path_or_mapping: str | Path | Mapping[str, Any],
    name: str | None = None,
    cls: str | type | None = None,
) -> str:
    """Register a scenario from a YAML file or a mapping; returns its name.

    :param path_or_mapping: a scenario YAML file, or its content as a mapping. Missing keys
        take the :class:`~av_mpc_env.env_config.ScenarioConfig` defaults; the whole config is
        validated now, so a typo fails here with its key path.
    :param name: the scenario name (ids ``av_mpc_env/<name>-v0`` and ``-randomized-v0``);
        default: the YAML's ``scenario:`` key, else the file name without ``.yaml``.
    :param cls: a :class:`~av_mpc_env.scenarios.base.ScenarioEnv` subclass (or its
        ``"module:Class"``) for custom behaviour; default: the base class.
    :raises ConfigError: invalid YAML or config, or ``name`` already registered with other content.
    """
    if isinstance(path_or_mapping, Mapping):
        data, source = copy.deepcopy(dict(path_or_mapping)), "<mapping>"
        default_name = data.get("scenario")
    else:
        path = Path(path_or_mapping).expanduser().resolve()
        data, source = load_yaml(path), str(path)
        default_name = data.get("scenario") or _stem(path)
    name = name or default_name
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{source}: give the scenario a name (argument name= or a 'scenario:' key)")
    entry_point = _entry_point(cls)
    entry = ScenarioEntry(name, {**data, "scenario": name}, source, entry_point)
    ensure_registered(entry)
    return name


def ensure_registered(entry: ScenarioEntry) -> None:
    """Register ``entry`` unless the same entry is registered already (idempotent).

    Atomic: every check comes first (the config, that gymnasium accepts both ids, that no
    other scenario owns them), so a refused entry leaves neither a name nor an id behind.

    :raises ConfigError: invalid config; ``entry.name`` taken by other content; a name whose
        ids gymnasium refuses (e.g. with a space) or that are another scenario's (the name
        ``cut-in-randomized``: its id ``av_mpc_env/cut-in-randomized-v0`` is cut-in's
        randomized one).
    """
    old = _SCENARIOS.get(entry.name)
    if old is not None:
        if (old.data, old.entry_point) != (entry.data, entry.entry_point):
            raise ConfigError(
                f"scenario {entry.name!r} is already registered from {old.source}; give "
                f"{entry.source} another name (its 'scenario:' key, or register_scenario(..., name=...))"
            )
        return
    from_dict(ScenarioConfig, entry.data, where=Path(entry.source).name)  # fail at registration
    new_ids = {gid: kwargs for gid, kwargs in _gym_ids(entry) if not _is_own_id(gid, kwargs, entry)}
    _SCENARIOS[entry.name] = entry
    try:
        for gid, kwargs in new_ids.items():
            gym.register(id=gid, entry_point=entry.entry_point, kwargs=kwargs)
    except Exception:  # not expected after the checks; undo so that a retry is not half-registered
        del _SCENARIOS[entry.name]
        for gid in new_ids:
            gym.registry.pop(gid, None)
        raise


def _gym_ids(entry: ScenarioEntry) -> list[tuple[str, dict[str, Any]]]:
    """``(id, kwargs)`` of the two gymnasium ids of ``entry``, checked to be valid ids that
    gymnasium reads back as this scenario's name, version 0."""
    ids = []
    for randomized in (False, True):
        name = f"{entry.name}{'-randomized' if randomized else ''}"
        gid = f"{NAMESPACE}/{name}-v0"
        try:
            parsed = parse_env_id(gid)
        except gym.error.Error:
            parsed = None
        if parsed != (NAMESPACE, name, 0):
            raise ConfigError(
                f"{entry.source}: scenario name {entry.name!r} gives the gymnasium id {gid!r}, which gymnasium "
                "cannot register; use letters, digits, '_', '-' and '.' (e.g. 'my-merge')"
            )
        kwargs: dict[str, Any] = {"scenario": entry.name}
        if randomized:
            kwargs["randomized"] = True
        ids.append((gid, kwargs))
    return ids


def _is_own_id(gid: str, kwargs: dict[str, Any], entry: ScenarioEntry) -> bool:
    """``gid`` is registered already as this entry's id (e.g. after a module reload: keep
    gymnasium's entry); False if it is free. Another scenario's id raises."""
    spec = gym.registry.get(gid)
    if spec is None:
        return False
    if spec.kwargs == kwargs and spec.entry_point == entry.entry_point:
        return True
    owner = spec.kwargs.get("scenario", spec.entry_point)
    variant = " randomized" if spec.kwargs.get("randomized") else ""
    raise ConfigError(
        f"{entry.source}: scenario name {entry.name!r} needs the id {gid!r}, which is already the{variant} id of "
        f"scenario {owner!r}; give it another name (its 'scenario:' key, or register_scenario(..., name=...))"
    )


def resolve_scenario(ref: str, base_dir: str | Path | None = None) -> tuple[str, str | None]:
    """``(name, file)``: the registered name of ``ref`` and, if ``ref`` is a YAML file, its
    absolute path (registered now; ``file`` is None for a name).

    ``ref`` is a registered name, or a path ending in ``.yaml``/``.yml``, looked up relative to
    ``base_dir`` (e.g. the experiment file's folder), then the working directory, then the
    shipped ``configs/scenarios/`` (``examples/highway-merge.yaml`` works from anywhere).
    """
    if ref in _SCENARIOS:
        return ref, None
    if not str(ref).endswith(_YAML_SUFFIXES):
        scenario_entry(ref)  # raises: unknown name
    candidates = [Path(base_dir) / ref] if base_dir is not None else []
    candidates += [Path(ref), Path(str(config_path("scenarios", *Path(ref).parts)))]
    for path in candidates:
        if path.is_file():
            path = path.resolve()
            return register_scenario(path), str(path)
    looked = dict.fromkeys(str(p.resolve()) for p in candidates)  # an absolute ref is one place, not three
    raise ConfigError(f"scenario file not found: {ref} (looked in {', '.join(looked)})")


def _stem(path: Path) -> str:
    return path.name.rsplit(".", 1)[0]


def _entry_point(cls: str | type | None) -> str:
    if cls is None:
        return GENERIC_ENTRY_POINT
    if isinstance(cls, str):
        if ":" not in cls:
            raise ConfigError(f"cls: expected 'module:Class', got {cls!r}")
        return cls
    # The registry sits below the env in the import layers, so the check is structural: a
    # highway-env env with the ScenarioEnv constructor's scenario name.
    if not (isinstance(cls, type) and issubclass(cls, AbstractEnv) and hasattr(cls, "scenario_name")):
        raise ConfigError(f"cls: expected a ScenarioEnv subclass, got {cls!r}")
    return f"{cls.__module__}:{cls.__qualname__}"


def register_builtins() -> None:
    """Register every ``configs/scenarios/*.yaml`` (the shipped scenarios), in name order."""
    for stem in yaml_stems("scenarios"):
        if stem in _SCENARIOS:
            continue
        src = config_path("scenarios", f"{stem}.yaml")
        entry = ScenarioEntry(stem, {**load_yaml(src), "scenario": stem}, str(src), builtin=True)
        ensure_registered(entry)


def load_scenario_config(name: str, overrides: dict[str, Any] | None = None) -> ScenarioConfig:
    """The validated config of scenario ``name``: its registered YAML merged with ``overrides``.

    ``name`` is a registered scenario or a path to a scenario YAML file (registered on first
    use, :func:`resolve_scenario`).
    """
    entry = scenario_entry(resolve_scenario(name)[0])
    if not isinstance(overrides, (dict, type(None))):
        raise ConfigError(f"config: expected a mapping of overrides, got {type(overrides).__name__} {overrides!r}")
    merged = deep_merge(entry.data, overrides or {})
    if merged.get("scenario", entry.name) != entry.name:
        raise ConfigError(
            f"{Path(entry.source).name}.scenario: {merged['scenario']!r} does not match the scenario "
            f"{entry.name!r} it configures; drop the key or make it {entry.name!r}"
        )
    merged["scenario"] = entry.name
    return from_dict(ScenarioConfig, merged, where=Path(entry.source).name)
