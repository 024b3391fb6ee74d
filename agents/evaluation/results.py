"""A self-contained results directory, written incrementally.

Layout of ``DIR``::

    experiment.yaml          the resolved experiment (what --resume checks against)
    config/                  resolved scenario and agent configs, one YAML each
    episodes.csv             one row per finished episode (appended and flushed as each ends)
    traces/<scenario>/<agent>/seed<k>.csv   per-simulation-step traces (TRACE_FIELDS); agent
                             labels are made file-name safe (rl:models/a.zip -> rl_models_a.zip)
    errors.jsonl             episodes that raised, with the traceback
    summary.json, report.md, figures/       written by agents.evaluation.report

Rows are appended in completion order while the run goes on (an interrupted run keeps
them); when the run completes, ``episodes.csv`` is rewritten in task order, so the file
does not depend on the executor or the number of workers.

Damage (a killed process, a full disk, a hand edit) is survivable: every rewrite goes to a
temporary file that replaces the old one (``os.replace``, atomic on POSIX), appends write the
header into an empty file, an episode's trace is written before its row (a row implies its
trace), a failed write names its file, and :meth:`ResultsDir.repair` (run before every run or
resume) drops a torn last row, a bad or partial header and malformed rows, keeps every complete
row and says what it dropped. Resuming checks the saved experiment *and* every saved scenario and
agent config against the current ones, so a changed YAML cannot mix two configs in one file (a
config no row uses yet, e.g. of an agent left for a later part of a run in parts
``--only-agent``, or one a stopped set-up did not write, takes its current value); a key a
saved file does not have counts as its default (a folder of an older version). A folder with
results but no experiment.yaml is refused: whose they are is unknown.

An ``episodes.csv`` of an older version, without some of the counters added since
(:data:`ADDED_COLUMNS`), is read and extended with its own columns: its report is rebuilt
without those counters, and a resumed run does not record them (it says so on stderr), so
one file never has rows with and rows without a column.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import os
import re
import sys
import traceback
import warnings
from collections.abc import Collection, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from agents.base import agent_config_class
from agents.evaluation import sweep
from agents.evaluation.experiment import Experiment, safe_name
from agents.evaluation.runner import COLUMNS, KEY_COLUMNS, EpisodeResult, EpisodeTask
from av_mpc_env.config import ConfigError, load_yaml, with_defaults
from av_mpc_env.env_config import ScenarioConfig
from av_mpc_env.metrics import TRACE_FIELDS

_INT_COLUMNS = {"seed", "randomized", "decision_steps"}
#: Per-episode counters added to ``episodes.csv`` after results were first published (in this
#: order, at the end): an older file without some of them is still read and resumed.
ADDED_COLUMNS: tuple[str, ...] = (
    "emergency_brakes", "solver_retries", "qp_backend_fallbacks", "lane_change_starts", "lane_change_taken",
)


_fmt = sweep.fmt_value  # floats round-trip exactly: the same episode gives the same text


def _row_key(raw: dict[str, str]) -> tuple[str, str, int, str]:
    """The :attr:`EpisodeTask.key` of a CSV row."""
    return (raw["scenario"], raw["agent"], int(raw["seed"]), sweep.row_cell_id(raw))


class ResultsDir:
    """Reading and writing one run directory."""

    def __init__(self, path: str | Path, sweep_columns: tuple[str, ...] = ()) -> None:
        """:param sweep_columns: the run's ``sweep.*`` columns (after the key columns)."""
        self.path = Path(path)
        self.episodes_csv = self.path / "episodes.csv"
        n = len(KEY_COLUMNS)
        self.columns = COLUMNS[:n] + tuple(sweep_columns) + COLUMNS[n:]
        self._sweep_columns = tuple(sweep_columns)
        #: without explicit sweep columns (``av-mpc report``), a file's own sweep.* columns are read
        self._adopt_sweep_columns = not sweep_columns
        #: the :data:`ADDED_COLUMNS` an older file lacks (its rows are read and written without them)
        self.missing_columns: tuple[str, ...] = ()

    # ------------------------------------------------------------------ set-up
    def start(self, experiment: dict[str, Any], configs: dict[str, dict[str, Any]], resume: bool) -> list[str]:
        """Create the directory, or check that a resumed run is the same experiment with the
        same resolved configs; then :meth:`repair` episodes.csv. Returns the repair notes.

        experiment.yaml is written first: it is what makes the folder a run. A set-up stopped
        after it (a Ctrl-C, a full disk) leaves configs missing that no row uses yet; a resume
        writes them. A folder with results but no experiment.yaml is refused (:meth:`_unknown_run`).
        """
        exp_file = self.path / "experiment.yaml"
        if exp_file.exists():
            if not resume:
                raise FileExistsError(
                    f"{self.path} already holds a run; pass --resume to complete it, or choose another --out"
                )
            previous = self.experiment()  # a damaged file is called damaged, not "a different experiment"
            differences = _differences(Experiment, previous, _plain(experiment))
            if differences:
                raise ValueError(
                    f"{self.path} holds a different experiment; cannot --resume it with these arguments "
                    f"({differences}; compare {exp_file} with the command line)"
                )
            rows = self._read_raw()
            used = {f"agent-{r['agent']}" for r in rows} | {f"scenario-{r['scenario']}" for r in rows}
            for name, cfg in configs.items():
                if name in used:  # a config no row uses yet (a run in parts, a stopped set-up): nothing to mix
                    self._check_saved_config(name, cfg)
            if self.missing_columns:
                print(f"{self.episodes_csv}: written by an older version without the columns "
                      f"{', '.join(self.missing_columns)}; the resumed episodes do not record them either",
                      file=sys.stderr)
        else:
            self._unknown_run()
        self.path.mkdir(parents=True, exist_ok=True)
        write_atomic(exp_file, yaml.safe_dump(experiment, sort_keys=False))
        for name, cfg in configs.items():
            target = self.config_path(name)
            target.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(target, yaml.safe_dump(cfg, sort_keys=False))
        return self.repair()

    def _unknown_run(self) -> None:
        """Refuse a folder without experiment.yaml that holds results (it was deleted or lost):
        whose experiment they are is unknown, so a run there would rewrite their configs and drop
        or mislabel their rows."""
        found = [name for name in _RUN_FILES if (self.path / name).exists()]
        if found:
            raise ValueError(
                f"{self.path} has {', '.join(found)} but no experiment.yaml, so the experiment of those results "
                f"is unknown and they can be neither resumed nor replaced; restore {self.path / 'experiment.yaml'} "
                "(e.g. from a copy) and resume, or choose another --out"
            )

    def config_path(self, name: str) -> Path:
        return self.path / "config" / f"{safe_name(name)}.yaml"

    def saved_config(self, name: str) -> dict[str, Any]:
        """The resolved config ``name`` (``scenario-<s>``, ``agent-<label>``) saved with the run;
        ``{}`` if it was not saved."""
        path = self.config_path(name)
        return _read_mapping(path) if path.exists() else {}

    def _check_saved_config(self, name: str, cfg: dict[str, Any]) -> None:
        """Refuse a resume whose resolved scenario or agent config differs from the saved one
        (a key one of them leaves out counts as its default: :func:`_differences`)."""
        target = self.config_path(name)
        fix = "restore the configs of that run, or start a new run with another --out"
        if not target.exists():
            raise ValueError(f"cannot --resume {self.path}: it has no saved {target.relative_to(self.path)}; {fix}")
        differences = _differences(self._config_class(name), _read_mapping(target), _plain(cfg))
        if differences:
            raise ValueError(
                f"cannot --resume {self.path}: the resolved config {name} differs from the saved "
                f"{target.relative_to(self.path)} ({differences}); resuming would mix two "
                f"configs in one episodes.csv; {fix}"
            )

    def _config_class(self, name: str) -> type | None:
        """The config dataclass of the saved config ``name``: ScenarioConfig for
        ``scenario-<s>``; for ``agent-<label>`` the registered agent's (by the saved experiment's
        entry of that label), None if it has none."""
        if name.startswith("scenario-"):
            return ScenarioConfig
        label = name[len("agent-"):]
        for entry in self.experiment().get("agents") or ():
            if isinstance(entry, dict) and (entry.get("label") or entry.get("agent")) == label:
                return agent_config_class(str(entry.get("agent")))
        return None

    def done_keys(self) -> set[tuple[str, str, int, str]]:
        return {_row_key(r) for r in self._read_raw()}

    # ------------------------------------------------------------------ writing
    def append(self, result: EpisodeResult) -> None:
        """Write the episode's trace (if kept), then append its row (and flush); a missing or
        empty file gets the header first.

        The row comes last, so a row implies its trace: an interrupt or a full disk in between
        leaves a trace without a row, which a resume runs again (and rewrites), never a row
        whose trace is lost for good (the episode counts as done).
        """
        if result.trace is not None:
            self.write_trace(result.task, result.trace)
        with _naming(self.episodes_csv), open(self.episodes_csv, "a", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            if fh.tell() == 0:
                writer.writerow(self.columns)
            writer.writerow([_fmt(result.row.get(c, "")) for c in self.columns])
            fh.flush()

    def write_trace(self, task: EpisodeTask, trace: dict[str, np.ndarray]) -> None:
        path = self.trace_path(task.scenario, task.agent.name, task.seed, task.cell)
        path.parent.mkdir(parents=True, exist_ok=True)
        data = np.column_stack([trace[f] for f in TRACE_FIELDS])
        text = io.StringIO()
        np.savetxt(text, data, delimiter=",", header=",".join(TRACE_FIELDS), comments="", fmt="%.10g")
        write_atomic(path, text.getvalue())

    def record_error(self, task: EpisodeTask, exc: BaseException) -> None:
        path = self.path / "errors.jsonl"
        with _naming(path), open(path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps({
                "scenario": task.scenario, "agent": task.agent.name, "seed": task.seed, "cell": task.cell,
                "error": f"{type(exc).__name__}: {exc}",
                "traceback": "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)),
            }) + "\n")

    def finalize(self, order: Iterable[tuple[str, str, int, str]]) -> None:
        """Rewrite episodes.csv in task order (deterministic whatever the executor), through a
        temporary file: a crash leaves the old file or the new one, never half of either."""
        rows = {_row_key(r): r for r in self._read_raw()}
        self._write_rows([rows[key] for key in order if key in rows])

    def _write_rows(self, rows: list[dict[str, str]]) -> None:
        text = io.StringIO()
        writer = csv.writer(text)
        writer.writerow(self.columns)
        for row in rows:
            writer.writerow([row[c] for c in self.columns])
        write_atomic(self.episodes_csv, text.getvalue())

    def repair(self) -> list[str]:
        """Make episodes.csv a header plus complete rows; returns what was dropped or fixed
        (also printed to stderr). Keeps every complete row; a no-op on a sound file."""
        if not self.episodes_csv.exists():
            return []
        rows, notes = self._parse()
        if notes:
            self._write_rows(rows)
            for note in notes:
                print(f"{self.episodes_csv}: {note}", file=sys.stderr)
            print(f"{self.episodes_csv}: kept {len(rows)} complete rows", file=sys.stderr)
        return notes

    # ------------------------------------------------------------------ reading
    def _read_raw(self) -> list[dict[str, str]]:
        """The complete rows of episodes.csv, whatever damage the file has (see :meth:`repair`)."""
        return self._parse()[0]

    def _parse(self) -> tuple[list[dict[str, str]], list[str]]:
        """(complete rows, notes on what was dropped) of episodes.csv, read tolerantly."""
        if not self.episodes_csv.exists():
            return [], []
        text = self.episodes_csv.read_bytes().decode("utf-8", errors="replace")
        if not text.strip():
            return [], ["the file was empty; wrote the header"]
        notes: list[str] = []
        lines = text.splitlines(keepends=True)
        if not lines[-1].endswith(("\n", "\r")):
            notes.append(f"dropped a torn last row (line {len(lines)}: {_clip(lines[-1])!r})")
            lines = lines[:-1]
        rows: list[dict[str, str]] = []
        seen: set = set()
        for number, line in enumerate(lines, start=1):
            if number == 1 and self._is_header(line):
                continue
            row = self._row_of(line) if number > 1 else self._first_row(line, notes)
            if row is None:
                if number > 1 or line.strip():
                    notes.append(f"dropped a malformed row (line {number}: {_clip(line)!r})")
                continue
            key = _row_key(row)
            if key in seen:
                notes.append(f"dropped a duplicate row (line {number}: {key})")
                continue
            seen.add(key)
            rows.append(row)
        return rows, notes

    def _is_header(self, line: str) -> bool:
        """Whether ``line`` is a header this run reads and extends: its own, a sweep run's own
        columns when reading one, or either of an older version without some :data:`ADDED_COLUMNS`
        (then the file's columns are adopted)."""
        fields = tuple(next(csv.reader([line.rstrip("\r\n")]), []))
        if fields == self.columns:
            return True
        n = len(KEY_COLUMNS)
        middle = tuple(itertools.takewhile(lambda c: c.startswith(sweep.COLUMN_PREFIX), fields[n:]))
        tail = fields[n + len(middle):]
        missing = tuple(c for c in COLUMNS[n:] if c not in tail)
        if (fields[:n] != COLUMNS[:n] or (middle != self._sweep_columns and not self._adopt_sweep_columns)
                or tail != tuple(c for c in COLUMNS[n:] if c in tail) or not set(missing) <= set(ADDED_COLUMNS)):
            return False
        self.columns, self.missing_columns = fields, missing
        return True

    def _header_line(self) -> str:
        text = io.StringIO()
        csv.writer(text).writerow(self.columns)
        return text.getvalue()

    def _first_row(self, line: str, notes: list[str]) -> dict[str, str] | None:
        """Line 1 is not the header: a partial header, maybe with the first row glued to it
        (rows appended after a torn header write), or a row whose header is missing."""
        header = self._header_line().rstrip("\r\n")
        fields = next(csv.reader([line.rstrip("\r\n")]), [])
        if len(fields) > 1 and all(_is_name(f) for f in fields):
            raise ValueError(
                f"{self.episodes_csv} has the columns {','.join(fields)!r}, not the ones this run writes "
                f"({header!r}); it was written by another version or sweep; complete it with that version, "
                "or start a new run with another --out"
            )
        common = 0
        while common < min(len(line), len(header)) and line[common] == header[common]:
            common += 1
        for cut in range(common, -1, -1):  # the longest header prefix whose remainder is a row
            row = self._row_of(line[cut:])
            if row is not None:
                what = "a missing header" if cut == 0 else f"a partial header {line[:cut]!r}"
                notes.append(f"repaired {what} (line 1); kept the row after it")
                return row
        notes.append(f"dropped a bad header (line 1: {_clip(line)!r})")
        return None

    def _row_of(self, line: str) -> dict[str, str] | None:
        """The row of one CSV line if it is complete and well-formed, else None."""
        fields = next(csv.reader([line.rstrip("\r\n")]), [])
        if len(fields) != len(self.columns):
            return None
        row = dict(zip(self.columns, fields))
        try:
            _parse_row(row)
        except ValueError:
            return None
        return row if row["scenario"] and row["agent"] else None

    def damage(self) -> list[str]:
        """What :meth:`repair` would drop or fix in episodes.csv (empty for a sound file)."""
        return self._parse()[1]

    def read_rows(self, keys: Collection[tuple[str, str, int, str]] | None = None) -> list[dict[str, Any]]:
        """Rows with numbers parsed (keys as strings, seeds as ints, metrics as floats); with
        ``keys`` (:attr:`EpisodeTask.key`), only the rows of those episodes."""
        return [_parse_row(raw) for raw in self._read_raw() if keys is None or _row_key(raw) in keys]

    def rows_by_key(self) -> dict[tuple[str, str, int, str], dict[str, Any]]:
        """The rows with numbers parsed (:meth:`read_rows`) by :attr:`EpisodeTask.key`."""
        return {_row_key(raw): _parse_row(raw) for raw in self._read_raw()}

    def final_errors(self) -> list[dict[str, Any]]:
        """The errors.jsonl entries of episodes that have no row (a failure that a resume
        completed is not an error any more); one per episode, the last recorded."""
        path = self.path / "errors.jsonl"
        if not path.exists():
            return []
        done = {_row_key(r) for r in self._read_raw()}
        errors: dict[tuple, dict[str, Any]] = {}
        for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
            try:
                entry = json.loads(line)
                key = (entry["scenario"], entry["agent"], int(entry["seed"]), entry.get("cell", ""))
            except (ValueError, KeyError, TypeError):
                continue  # a torn line (the process was killed while writing it)
            if key not in done:
                errors[key] = entry
        return list(errors.values())

    def trace_path(self, scenario: str, agent: str, seed: int, cell: str = "") -> Path:
        """``traces/<scenario>/<agent>/[<cell>/]seed<k>.csv`` (a sweep cell has its own folder)."""
        folder = self.path / "traces" / scenario / safe_name(agent)
        return (folder / safe_name(cell) if cell else folder) / f"seed{seed}.csv"

    def read_trace(self, scenario: str, agent: str, seed: int, cell: str = "") -> dict[str, np.ndarray] | None:
        """The trace of one episode; None if it was not kept or is damaged (a warning names
        the file: a torn or empty trace must not stop a report)."""
        path = self.trace_path(scenario, agent, seed, cell)
        if not path.exists():
            return None
        try:
            with warnings.catch_warnings():  # an empty file: numpy warns, then the shape check says it
                warnings.simplefilter("ignore", UserWarning)
                data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
            if data.shape[0] == 0 or data.shape[1] != len(TRACE_FIELDS):
                raise ValueError(f"expected rows of {len(TRACE_FIELDS)} values ({','.join(TRACE_FIELDS)}), "
                                 f"got an array of shape {data.shape}")
        except (ValueError, IndexError, OSError) as exc:
            print(f"warning: skipping the damaged trace {path}: {_clip(str(exc), 160)}", file=sys.stderr)
            return None
        return {f: data[:, i] for i, f in enumerate(TRACE_FIELDS)}

    def experiment(self) -> dict[str, Any]:
        path = self.path / "experiment.yaml"
        if not path.exists():
            raise FileNotFoundError(f"{self.path} is not a results directory (no experiment.yaml)")
        data = _read_mapping(path)
        if not data:
            raise ConfigError(f"{path}: empty (no experiment); {_DAMAGED}")
        for key in ("seed", "episodes"):
            if isinstance(data.get(key), bool) or not isinstance(data.get(key), int):
                raise ConfigError(f"{path}: {key!r} must be an integer, got {data.get(key)!r}; {_DAMAGED}")
        return data


#: What to do about a damaged file of a results directory (the run wrote it; nothing rebuilds it).
_DAMAGED = "the file is damaged: restore it from a copy, or run the experiment again into another --out"
#: The files of a run besides experiment.yaml: a folder with any of them holds results.
_RUN_FILES = ("episodes.csv", "config", "traces", "errors.jsonl")


def _read_mapping(path: Path) -> dict[str, Any]:
    """A YAML mapping the run saved; a one-line ConfigError naming the file (and the line of a
    YAML error) if it is damaged."""
    try:
        return load_yaml(path)
    except ConfigError as exc:
        raise ConfigError(f"{exc}; {_DAMAGED}") from None


def _parse_row(raw: dict[str, str]) -> dict[str, Any]:
    """One CSV row with its numbers parsed; ValueError if a number is not one."""
    row: dict[str, Any] = {}
    for k, v in raw.items():
        if k in ("scenario", "agent"):
            row[k] = v
        elif k.startswith(sweep.COLUMN_PREFIX):
            row[k] = sweep.parse_value(v)
        elif k in _INT_COLUMNS:
            row[k] = int(v)
        else:
            row[k] = float(v)
    return row


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same directory and
    ``os.replace``: readers (and a crash, a full disk) see the old content or the new, never a
    mix. An OSError names ``path`` (see :func:`_naming`)."""
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with _naming(path):
            with open(tmp, "w", encoding="utf-8", newline="") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


@contextmanager
def _naming(path: Path) -> Iterator[None]:
    """Re-raise an OSError of writing ``path`` as one naming ``path``: a full disk fails in
    write or flush with a bare ``[Errno 28] No space left on device``, and the temporary file
    of :func:`write_atomic` is no name a user knows."""
    try:
        yield
    except OSError as exc:
        if exc.errno is None or exc.filename == str(path):
            raise
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc


def _plain(data: Any) -> Any:
    """``data`` as it reads back from YAML (tuples become lists), to compare with a saved file."""
    return yaml.safe_load(yaml.safe_dump(data, sort_keys=False))


def _differences(cls: type | None, saved: Any, now: Any) -> str:
    """'' if the saved config (a file of the folder) and the current one are the same, else
    their first differing keys (:func:`_first_differences`).

    With the config's dataclass ``cls``, a key that one of them leaves out counts as that
    key's default (:func:`~av_mpc_env.config.with_defaults`): a folder written before a field
    was added has no such key, and the field at its default is the same config; a key at
    another value is a difference.
    """
    if cls is not None:
        filled_saved, filled_now = with_defaults(cls, saved), with_defaults(cls, now)
    else:
        filled_saved, filled_now = saved, now
    return "" if filled_saved == filled_now else _first_differences(filled_saved, filled_now, raw_old=saved)


_ABSENT = object()  # a key the saved file does not have


def _first_differences(old: Any, new: Any, limit: int = 3, raw_old: Any = None) -> str:
    """The first ``limit`` key paths where ``old`` and ``new`` differ, as 'path: old -> new'.

    :param raw_old: ``old`` as the file has it, when ``old`` has defaults filled in: a value
        the file does not have is shown as its default, "saved nothing (default ...)".
    """
    out: list[str] = []

    def walk(a: Any, b: Any, path: str, raw: Any) -> None:
        if len(out) >= limit or a == b:
            return
        if isinstance(a, dict) and isinstance(b, dict):
            for k in list(a) + [k for k in b if k not in a]:
                walk(a.get(k, "<missing>"), b.get(k, "<missing>"), f"{path}.{k}" if path else str(k),
                     raw.get(k, _ABSENT) if isinstance(raw, dict) else _ABSENT)
        elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
            for i, (x, y) in enumerate(zip(a, b)):
                walk(x, y, f"{path}.{i}", raw[i] if isinstance(raw, list) and i < len(raw) else _ABSENT)
        else:
            was = f"nothing (default {_clip(repr(a), 60)})" if raw is _ABSENT and a != "<missing>" else _clip(repr(a), 60)
            out.append(f"{path or '(top)'}: saved {was}, now {_clip(repr(b), 60)}")

    walk(old, new, "", old if raw_old is None else raw_old)
    return "; ".join(out)


def _is_name(field: str) -> bool:
    """A column name (a header field), not a value of a row."""
    return bool(re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.\[\]-]*", field)) and field.lower() not in ("nan", "inf", "infinity")


def _clip(text: str, n: int = 80) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."
