"""Argument types shared by the benchmark scripts (a module, not a script: the scripts import it
as a sibling, ``python benchmarks/<script>.py`` puts benchmarks/ on the import path).

Each type refuses a bad value while the options are parsed, before anything is recorded,
solved or run: a benchmark that divides by ``--steps`` or loops over ``--episodes`` seeds would
otherwise run for minutes and end in a traceback, or measure nothing. argparse prints the
message as ``<script>: error: argument --flag: <message>``; every message names the value and
what is allowed.

The package (``av_mpc_env``, ``agents``) is imported inside the types that need it, not by
this module: ``step_time_regression.py``'s parent process must not import ``agents`` (its
workers import the one of the checkout they time).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import typing
from collections.abc import Callable
from typing import Any


def integer(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer in ``[lo, hi]`` (``hi`` None: no upper bound)."""
    allowed = f"an integer >= {lo}" if hi is None else f"an integer in [{lo}, {hi}]"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer; allowed: {allowed}") from None
        if value < lo or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"{value} is out of range; allowed: {allowed}")
        return value

    parse.__name__ = "integer"  # argparse's fallback message names the type by it
    return parse


def real(lo: float, lo_open: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite number ``> lo`` (``lo_open``) or ``>= lo``."""
    allowed = f"a finite number {'>' if lo_open else '>='} {lo:g}"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number; allowed: {allowed}") from None
        if not math.isfinite(value) or value < lo or (lo_open and value == lo):
            raise argparse.ArgumentTypeError(f"{value:g} is out of range; allowed: {allowed}")
        return value

    parse.__name__ = "real"
    return parse


def config_value(cls: type, key: str, where: str | None = None) -> Callable[[str], Any]:
    """An argparse type: a value of the config field ``key`` of ``cls``, in that field's range
    (one definition of the range: the option sets, or stands for, that config key).

    :param where: the key as the message names it, e.g. ``am-mpc iteration.max_iterations``
        (default ``config key <key>``).
    """
    from av_mpc_env.config import ConfigError, check_field

    kind = typing.get_type_hints(cls)[key]
    if kind not in (int, float):
        raise TypeError(f"{cls.__name__}.{key} is a {kind}, not an int or float field")
    where = where or f"config key {key}"

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{where}: {text!r} is not {'an integer' if kind is int else 'a number'}; "
                                             f"allowed range {config_range(cls, key)}") from None
        try:
            return check_field(cls, key, value, where)
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = kind.__name__
    return parse


def config_range(cls: type, key: str) -> str:
    """The allowed range of the config field ``key`` of ``cls`` as the config's errors write it,
    e.g. ``[1, 100]`` (for help texts; :func:`config_value` checks it)."""
    meta = next(f for f in dataclasses.fields(cls) if f.name == key).metadata
    lo, hi = meta.get("lo"), meta.get("hi")
    return f"{'(' if meta.get('lo_open') else '['}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"


def json_object(text: str) -> dict[str, Any]:
    """An argparse type: a JSON object (a mapping of config overrides). The CLI's
    ``_json_mapping`` says the same; it is not imported here because ``step_time_regression``'s
    parent process, which uses this type, must import no checkout's package."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not JSON ({exc.msg} at character {exc.pos}): {text!r}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object such as '{{\"key\": value}}', got {text!r}")
    return value


def scenario_ref(text: str) -> str:
    """An argparse type: a registered scenario name or a scenario YAML file (what an experiment
    takes; a file is registered now), returned as given."""
    from av_mpc_env.config import ConfigError
    from av_mpc_env.registry import resolve_scenario

    try:
        resolve_scenario(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def experiment_ref(text: str) -> str:
    """An argparse type: a shipped experiment name or an experiment YAML file (loaded and
    validated now), returned as given."""
    from agents.evaluation.experiment import load_experiment
    from av_mpc_env.config import ConfigError

    try:
        load_experiment(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text

