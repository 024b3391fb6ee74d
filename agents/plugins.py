"""Plugins: a module or ``.py`` file of the user's that registers agents on import.

The ``av-mpc`` command runs the agents it knows; a plugin makes it know the user's own::

    # myagents.py
    from agents.base import register_agent
    register_agent("brake", "myagents:make_brake")   # make_brake as in the README, Adding an agent

    av-mpc evaluate --plugin myagents.py --agent brake --agent idm --scenario cut-in

An experiment file can list them too (``plugins: [myagents.py]``, relative to the file's
folder). The run's ``experiment.yaml`` keeps them, a ``.py`` file as its absolute path, so that
``--resume`` and ``av-mpc report DIR`` import them again. A file's folder is put on the Python
path (its module is imported by its file name, which is what the registration's
``"myagents:make_brake"`` names); process-pool workers inherit that path, Ray workers on other
machines need the module in their ``runtime_env``.
"""

from __future__ import annotations

import importlib
import os
import sys
import traceback
from pathlib import Path

from av_mpc_env.config import ConfigError


def import_plugin(ref: str, where: str, base_dir: Path | None = None) -> str:
    """Import the plugin ``ref`` (a module name, or a ``.py`` file relative to ``base_dir`` or
    the working directory) and return it as the run saves it: a module name as given, a file
    as its absolute path. Importing one twice is a no-op. ConfigError (naming ``where``) if it
    cannot be found or fails while it is imported."""
    if not isinstance(ref, str) or not ref.strip():
        raise ConfigError(f"{where}: {ref!r} is no plugin; give a module name (myagents) or a .py file (myagents.py)")
    if ref.endswith(".py"):
        path = _plugin_file(ref, where, base_dir)
        module, saved = path.stem, str(path)
        _check_not_shadowed(module, path, where)
        if str(path.parent) not in sys.path:
            sys.path.insert(0, str(path.parent))
    else:
        module, saved = ref, ref
        if not all(part.isidentifier() for part in ref.split(".")):
            raise ConfigError(f"{where}: {ref!r} is neither a module name nor a .py file")
        if os.getcwd() not in sys.path:  # as `python -m` does; the av-mpc script's path lacks it
            sys.path.append(os.getcwd())
    _import(module, ref, where)
    return saved


def _plugin_file(ref: str, where: str, base_dir: Path | None) -> Path:
    candidates = [base_dir / ref] if base_dir is not None and not Path(ref).is_absolute() else []
    candidates.append(Path(ref))
    for path in candidates:
        if path.is_file():
            if not path.stem.isidentifier():
                raise ConfigError(f"{where}: {ref}: the file name must be a Python module name "
                                  f"(letters, digits, _), got {path.stem!r}; rename the file")
            return path.resolve()
    raise ConfigError(f"{where}: plugin file not found: {' or '.join(str(p) for p in dict.fromkeys(candidates))}")


def _check_not_shadowed(module: str, path: Path, where: str) -> None:
    """A file named like a module already imported from elsewhere (agents.py, numpy.py) would
    not be imported at all: its registrations would silently be missing."""
    loaded = sys.modules.get(module)
    origin = getattr(loaded, "__file__", None)
    if loaded is not None and (origin is None or Path(origin).resolve() != path):
        raise ConfigError(f"{where}: {path}: a module named {module!r} is already imported "
                          f"(from {origin or 'a built-in'}); rename the file")


def _import(module: str, ref: str, where: str) -> None:
    try:
        importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name != module.split(".")[0] and exc.name != module:
            raise _failed(ref, where, exc) from exc  # the plugin imports something missing
        raise ConfigError(f"{where}: no module named {module!r} on the Python path (or in {os.getcwd()}); "
                          "give the module's .py file, or install it") from None
    except Exception as exc:
        raise _failed(ref, where, exc) from exc


def _failed(ref: str, where: str, exc: BaseException) -> ConfigError:
    frames = traceback.extract_tb(exc.__traceback__)
    at = f" at {frames[-1].filename}:{frames[-1].lineno}" if frames else ""
    return ConfigError(f"{where}: plugin {ref!r} failed while it was imported: {type(exc).__name__}: {exc}{at}")
