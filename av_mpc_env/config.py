"""Typed, validated configuration: frozen dataclasses built from YAML mappings.

Every config section is a frozen dataclass whose fields carry their allowed range in
:func:`spec`. :func:`from_dict` builds one from a plain mapping and raises
:class:`ConfigError` naming the key path, the bad value and what is allowed, for

* an unknown key (listing the known keys),
* a wrong type (``speed_mps: "fast"``, a section given as ``null``),
* a value out of range (``tau_s: -0.1``) or not among the allowed choices,
* a float that is NaN or infinite (every float field must be finite unless its
  :func:`spec` says ``finite=False``),
* a ``(low, high)`` pair with ``low >= high`` where :func:`spec` says ``ordered=True``.

Supported field types: ``bool``, ``int``, ``float``, ``str``, ``tuple[float, ...]``,
``X | None``, nested config dataclasses, ``tuple[Dataclass, ...]`` and ``dict[str, X]``
(``dict[str, Any]`` holds free-form overrides that another config validates later).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import types
import typing
from pathlib import Path
from typing import Any, TypeVar, Union

import yaml

if typing.TYPE_CHECKING:
    from importlib.resources.abc import Traversable

    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")  # a config dataclass


class ConfigError(ValueError):
    """An invalid configuration value; the message names the key and what is allowed."""


def spec(
    default: Any = dataclasses.MISSING,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    choices: tuple[Any, ...] | None = None,
    ordered: bool = False,
    finite: bool = True,
    doc: str = "",
) -> Any:
    """A dataclass field with an allowed range ``[lo, hi]`` (``(lo, hi]`` if ``lo_open``).

    :param ordered: the value is a ``(low, high)`` pair that needs ``low < high``.
    :param finite: floats must be finite (the default); False admits ``inf``/``-inf``.
    """
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "choices": choices, "ordered": ordered, "finite": finite,
            "doc": doc}
    if isinstance(default, (list, dict)):
        raise TypeError("use tuples for sequence defaults (configs are immutable)")
    return dataclasses.field(default=default, metadata=meta)


def nearest_steps(duration_s: float, step_s: float) -> int:
    """The whole number of steps of ``step_s`` nearest to ``duration_s``, halves rounded up.

    Why not ``round``: it rounds halves to even and sees float quotients, so 0.15 s in steps of
    0.1 s (0.15 / 0.1 = 1.4999...) became 1 step and 0.25 s 2 steps; the 1e-9 tolerance makes
    every half go up (0.15 s -> 2, 0.25 s -> 3, 0.03 s in 0.02 s steps -> 2).
    """
    return int(math.floor(duration_s / step_s + 0.5 + 1e-9))


def from_dict(cls: type[T], data: Any, where: str = "config") -> T:
    """Build the config dataclass ``cls`` from ``data``, validating every key.

    :param where: the key path or file name used in error messages.
    """
    if isinstance(data, cls):
        return data
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__} {data!r}")
    hints, fields = _schema(cls)
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {', '.join(map(repr, unknown))}; "
            f"allowed keys: {', '.join(sorted(fields))}"
        )
    kwargs = {}
    for name, f in fields.items():
        path = f"{where}.{name}"
        if name in data:
            kwargs[name] = _convert(hints[name], _over_section_default(f, data[name]), path)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{path}: required key is missing")
        else:
            continue
        _check_range(f, kwargs[name], path)
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if callable(validate):
        validate(where)
    return obj


def check_field(cls: type, name: str, value: Any, path: str) -> Any:
    """``value`` for the field ``name`` of the config class ``cls``, converted and range-checked
    as :func:`from_dict` does; errors name ``path`` (e.g. the command-line flag or the Python
    argument that gave the value, where ``from_dict`` would say ``<where>.<name>``)."""
    hints, fields = _schema(cls)
    if name not in fields:
        raise KeyError(f"{cls.__name__} has no config field {name!r}")
    out = _convert(hints[name], _over_section_default(fields[name], value), path)
    _check_range(fields[name], out, path)
    return out


def _over_section_default(f: dataclasses.Field, value: Any) -> Any:
    """A partial mapping for a section whose default differs from its class's defaults (e.g.
    a scripted vehicle's ``actuator``, ``ideal``) fills in from the section's default, not the
    class's: ``traffic.actuator: {accel_limits_mps2: [-4, 3]}`` stays ``ideal``, and
    ``{tau_s: 0.3}`` is refused (``ideal`` has no lag) instead of switching the model to
    ``first_order``."""
    if isinstance(value, dict):
        default = _own_section_default(f)
        if default is not None:
            return deep_merge(default, value)
    return value


@functools.cache
def _own_section_default(f: dataclasses.Field) -> dict[str, Any] | None:
    """The plain data of a section field's default where it is not its class's own default
    (None otherwise, or for a field that is not a section): computed once per field, since
    configs are built at every randomized reset."""
    if f.default_factory is dataclasses.MISSING:
        return None
    default = f.default_factory()
    if not dataclasses.is_dataclass(default) or isinstance(default, type) or default == type(default)():
        return None
    return to_dict(default)


@functools.cache
def _schema(cls: type) -> tuple[dict[str, Any], dict[str, dataclasses.Field]]:
    """The resolved type hints and init fields of a config class, computed once per class:
    ``typing.get_type_hints`` evaluates every string annotation each call and made config
    loading (about 0.1 s per scenario config) the largest cost of planning a sweep."""
    return typing.get_type_hints(cls), {f.name: f for f in dataclasses.fields(cls) if f.init}


def to_dict(obj: Any) -> Any:
    """Config dataclass -> plain data (tuples become lists), e.g. to write resolved YAML."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj


def with_defaults(cls: type, data: Any) -> Any:
    """``data``, the plain data of a ``cls`` config (e.g. a saved YAML file), with the default
    of every field it leaves out, in its sections, lists of sections and mappings of sections
    too: what :func:`from_dict` reads it as (a partial section filled in from the section's own
    default, as there), without validating anything (a value of another shape stays as it is).

    Two configs that differ only in keys one of them leaves at their default are equal after
    it: a file written before a field was added (a results folder of an older version) and
    the current config with that field at its default.
    """
    if not isinstance(data, dict):
        return data
    hints, fields = _schema(cls)
    out = dict(data)
    for name, f in fields.items():
        if name in out:
            out[name] = _value_with_defaults(hints[name], _over_section_default(f, out[name]))
        elif f.default is not dataclasses.MISSING:
            out[name] = to_dict(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            out[name] = to_dict(f.default_factory())
    return out


def _value_with_defaults(tp: Any, value: Any) -> Any:
    """One field's plain ``value`` with the defaults of the config sections in it (:func:`with_defaults`)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        return value if value is None else _value_with_defaults(inner[0], value)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return with_defaults(tp, value)
    if origin is dict and isinstance(value, dict):
        return {k: _value_with_defaults(args[1], v) for k, v in value.items()}
    if origin is tuple and isinstance(value, list):
        if len(args) == 2 and args[1] is Ellipsis:
            return [_value_with_defaults(args[0], v) for v in value]
        if len(args) == len(value):
            return [_value_with_defaults(a, v) for a, v in zip(args, value)]
    return value


def load_yaml(path: str | Path | Traversable) -> dict[str, Any]:
    """Read a YAML mapping (a path or a package-data Traversable); a ConfigError naming the
    file if it is missing, not UTF-8 text, not YAML or not a mapping."""
    if isinstance(path, str):
        path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: invalid YAML: {_yaml_problem(exc)}") from exc
    except UnicodeDecodeError as exc:  # the bare codec message names no file
        raise ConfigError(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start})") from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at top level, got {type(data).__name__}")
    return data


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """A YAML error on one line: what is wrong and where (line and column of the problem)."""
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    what = " ".join(str(getattr(exc, "problem", None) or exc).split())
    return f"{what} (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else what


def deep_merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Recursive dict merge; ``override`` wins; lists/tuples are replaced, not merged."""
    out = dict(base)
    for key, value in (override or {}).items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def _convert(tp: Any, value: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _convert(inner[0], value, path)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):  # a class, not an instance
        if value is None:  # from_dict reads a whole config of None as {}; a section of None is refused:
            # merged over a scenario it replaced the scenario's section with the class defaults
            raise ConfigError(
                f"{path}: expected a mapping, got None; leave the key out to keep the section as it is "
                "(the scenario's, or the defaults)"
            )
        return from_dict(tp, value, path)
    if origin is dict:
        if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
            raise ConfigError(f"{path}: expected a mapping with string keys, got {value!r}")
        return {k: _convert(args[1], v, f"{path}.{k}") for k, v in value.items()}
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {type(value).__name__} {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{path}: expected a list of {len(args)} values, got {list(value)!r}")
        return tuple(_convert(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if tp is int:  # numpy integers too (numbers.Integral, a slower check: plain ints first), kept as plain ints
        if type(value) is not int and (isinstance(value, bool) or not isinstance(value, numbers.Integral)):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return int(value)
    if tp is float:  # numpy floats and integers too (numbers.Real, a slower check: plain numbers first)
        if type(value) not in (float, int) and (isinstance(value, bool) or not isinstance(value, numbers.Real)):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        value = float(value)
        if math.isnan(value):
            raise ConfigError(f"{path}: expected a number, got NaN")
        return value  # infinity is refused by _check_range unless the field allows it
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    if tp is Any:
        return value
    raise TypeError(f"{path}: unsupported config field type {tp!r}")


def _check_range(f: dataclasses.Field, value: Any, path: str) -> None:
    meta = f.metadata
    if value is None:
        return
    values = value if isinstance(value, tuple) else (value,)
    if meta.get("finite", True):
        for v in values:
            if isinstance(v, float) and not math.isfinite(v):
                raise ConfigError(f"{path}: {v!r} is not allowed; the value must be a finite number")
    if not meta:
        return
    if meta.get("ordered") and len(values) == 2 and not values[0] < values[1]:
        raise ConfigError(f"{path}: need low < high, got {list(values)}")
    if meta.get("choices") is not None and value not in meta["choices"]:
        raise ConfigError(
            f"{path}: {value!r} is not allowed; choose one of {', '.join(map(repr, meta['choices']))}"
        )
    lo, hi = meta.get("lo"), meta.get("hi")
    for v in values:
        if not isinstance(v, (int, float)):
            continue
        bad_lo = lo is not None and (v <= lo if meta.get("lo_open") else v < lo)
        bad_hi = hi is not None and v > hi
        if bad_lo or bad_hi:
            left = "(" if meta.get("lo_open") else "["
            allowed = f"{left}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
            raise ConfigError(f"{path}: {v!r} is out of range; allowed range {allowed}")
