"""Results files survive damage: torn rows, empty files, bad headers, changed configs, killed
workers, damaged traces, a non-writable --out (issue 11, cases 4-7 and 13); a lost
experiment.yaml, a stop or a full disk between a trace and its row, a full disk in the report,
and folders of an older version."""

from __future__ import annotations

import builtins
import csv
import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import pytest
import yaml

import agents.evaluation.results as results_module
from agents.evaluation import runner
from agents.evaluation.cli import main
from agents.evaluation.experiment import AgentSpec
from agents.evaluation.interrupts import Interrupted
from agents.evaluation.results import ResultsDir, write_atomic
from agents.evaluation.runner import COLUMNS, TIMING_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
RUN = ["--scenario", "leader-braking", "--agent", "idm", "--episodes", "4", "--randomized", "--quiet"]


def _args(out: Path, *extra: str) -> list[str]:
    return ["evaluate", *RUN, "--no-figures", "--out", str(out), *extra]


def _rows(out: Path) -> list[list[str]]:
    with open(out / "episodes.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == COLUMNS
    keep = [i for i, c in enumerate(COLUMNS) if c not in TIMING_COLUMNS]
    return [[r[i] for i in keep] for r in rows[1:]]


@pytest.fixture(scope="module")
def complete(tmp_path_factory) -> Path:
    """One complete run: the reference every repaired run must reproduce."""
    out = tmp_path_factory.mktemp("complete") / "run"
    assert main(_args(out)) == 0
    return out


def _damaged_copy(complete: Path, tmp_path: Path, keep_rows: int, damage) -> Path:
    """A copy of ``complete`` whose episodes.csv has ``keep_rows`` rows, then ``damage(text)``."""
    out = tmp_path / "run"
    shutil.copytree(complete, out)
    lines = (complete / "episodes.csv").read_text(encoding="utf-8").splitlines(keepends=True)
    (out / "episodes.csv").write_text(damage("".join(lines[: 1 + keep_rows])), encoding="utf-8")
    return out


@pytest.mark.parametrize(("name", "keep", "damage", "dropped"), [
    ("torn last row", 2, lambda t: t + "leader-braking,idm,2,1,0.0,12.3", "dropped a torn last row"),
    ("empty file", 0, lambda t: "", "the file was empty"),
    ("partial header", 0, lambda t: t[:17], "dropped a torn last row"),
    ("partial header, rows glued to it", 3, lambda t: t[:17] + t[t.index("\n") + 1:], "repaired a partial header"),
    ("missing header", 2, lambda t: t[t.index("\n") + 1:], "repaired a missing header"),
    ("malformed middle row", 3, lambda t: t.replace(",idm,1,", ",idm,one,"), "dropped a malformed row"),
])
def test_resume_repairs_a_damaged_file(complete: Path, tmp_path: Path, capsys, name, keep, damage, dropped) -> None:
    """Case 5: resume keeps every complete row, says what it dropped, completes the run
    (identical to an uninterrupted one) and leaves a sound file that report reads."""
    out = _damaged_copy(complete, tmp_path, keep, damage)
    capsys.readouterr()
    assert main(_args(out, "--resume")) == 0, name
    err = capsys.readouterr().err
    assert dropped in err, err
    assert _rows(out) == _rows(complete)
    assert main(["report", str(out), "--no-figures"]) == 0


def test_repair_keeps_complete_rows_and_says_what_it_dropped(complete: Path, tmp_path: Path) -> None:
    out = _damaged_copy(complete, tmp_path, 3, lambda t: t + "leader-braking,idm,3,1,0.0,1")
    res = ResultsDir(out)
    notes = res.repair()
    assert len(notes) == 1 and "line 5" in notes[0]
    assert len(res.read_rows()) == 3
    assert res.repair() == []  # the file is sound now


def test_finalize_writes_through_a_temporary_file(complete: Path, tmp_path: Path, monkeypatch) -> None:
    """Case 5: a failure while the file is rewritten leaves the old file whole (not truncated)."""
    out = _damaged_copy(complete, tmp_path, 4, lambda t: t)
    before = (out / "episodes.csv").read_bytes()

    def fail(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    res = ResultsDir(out)
    with pytest.raises(OSError):
        res.finalize([(r["scenario"], r["agent"], int(r["seed"]), "") for r in res.read_rows()])
    assert (out / "episodes.csv").read_bytes() == before
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []  # no temporary left


def test_write_atomic_replaces_whole(tmp_path: Path) -> None:
    target = tmp_path / "f.txt"
    write_atomic(target, "old")
    write_atomic(target, "new content")
    assert target.read_text() == "new content"


def test_other_columns_are_refused_not_dropped(complete: Path, tmp_path: Path, capsys) -> None:
    out = _damaged_copy(complete, tmp_path, 2, lambda t: t.replace("decision_steps", "steps", 1))
    assert main(_args(out, "--resume")) == 2
    assert "not the ones this run writes" in capsys.readouterr().err
    assert len((out / "episodes.csv").read_text().splitlines()) == 3  # untouched


def _without_columns(text: str, names: tuple[str, ...]) -> str:
    """``text`` (an episodes.csv) as an older version wrote it: without the columns ``names``."""
    rows = list(csv.reader(text.splitlines()))
    keep = [i for i, c in enumerate(rows[0]) if c not in names]
    return "".join(",".join(r[i] for i in keep) + "\r\n" for r in rows)


def test_an_older_file_without_added_counters_is_reported_and_resumed(complete: Path, tmp_path: Path, capsys) -> None:
    """A file of a version before the newest counters: report rebuilds it, resume completes
    it with its own columns (no row with a column another lacks) and says so."""
    added = ("qp_backend_fallbacks", "lane_change_starts", "lane_change_taken")
    old = _damaged_copy(complete, tmp_path, 4, lambda t: _without_columns(t, added))
    assert main(["report", str(old), "--no-figures"]) == 0
    summary = json.loads((old / "summary.json").read_text())["groups"]["leader-braking"]["idm"]
    assert "fallbacks" in summary and "lane_change_starts" not in summary
    (old / "summary.json").unlink()
    lines = (old / "episodes.csv").read_text(encoding="utf-8").splitlines(keepends=True)
    (old / "episodes.csv").write_text("".join(lines[:3]), encoding="utf-8")  # two of four episodes left
    capsys.readouterr()
    assert main(_args(old, "--resume")) == 0
    assert "written by an older version without the columns qp_backend_fallbacks" in capsys.readouterr().err
    with open(old / "episodes.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == tuple(c for c in COLUMNS if c not in added) and len(rows) == 5
    assert {len(r) for r in rows} == {len(rows[0])}
    expected = list(csv.reader(_without_columns((complete / "episodes.csv").read_text(encoding="utf-8"), added).splitlines()))
    timing = [i for i, c in enumerate(rows[0]) if c in TIMING_COLUMNS]
    strip = lambda rs: [[v for i, v in enumerate(r) if i not in timing] for r in rs]  # noqa: E731
    assert strip(rows) == strip(expected)  # the resumed episodes equal the complete run's


def test_resume_refuses_a_changed_scenario_config(tmp_path: Path) -> None:
    """Case 4: a scenario YAML changed between the run and its resume (duration 12 s -> 30 s)."""
    text = (ROOT / "configs/scenarios/leader-braking.yaml").read_text(encoding="utf-8")
    yaml_file = tmp_path / "braking.yaml"
    yaml_file.write_text(text.replace("scenario: leader-braking", "scenario: resume-braking")
                         .replace("duration_s: 20.0", "duration_s: 12.0"), encoding="utf-8")
    args = ["evaluate", "--scenario", str(yaml_file), "--agent", "idm", "--episodes", "2", "--quiet",
            "--no-figures", "--out", str(tmp_path / "run")]
    assert main(args) == 0
    yaml_file.write_text(yaml_file.read_text().replace("duration_s: 12.0", "duration_s: 30.0"), encoding="utf-8")
    # a new process, as a user's resume would be (this one has the old file registered)
    proc = subprocess.run([sys.executable, "-m", "agents.evaluation.cli", *args, "--resume"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, check=False)
    err = proc.stderr
    assert proc.returncode == 2, err
    assert "duration_s: saved 12.0, now 30.0" in err and "scenario-resume-braking" in err


def test_report_of_a_run_whose_scenario_file_moved_counts_from_the_saved_config(tmp_path: Path, capsys) -> None:
    """A copied folder whose custom scenario YAML is not where the run read it: the saved
    config/scenario-<s>.yaml stands in, so the report still says INCOMPLETE; without that
    either, it says that completeness was not checked and why."""
    text = (ROOT / "configs/scenarios/leader-braking.yaml").read_text(encoding="utf-8")
    yaml_file = tmp_path / "moved.yaml"
    yaml_file.write_text(text.replace("scenario: leader-braking", "scenario: moved-braking")
                         .replace("duration_s: 20.0", "duration_s: 4.0"), encoding="utf-8")
    out = tmp_path / "run"
    assert main(["evaluate", "--scenario", str(yaml_file), "--agent", "idm", "--agent", "pd", "--only-agent", "idm",
                 "--episodes", "2", "--randomized", "--quiet", "--no-figures", "--out", str(out)]) == 0
    yaml_file.unlink()
    # a new process, as on another machine (this one has the scenario registered from the file)
    proc = subprocess.run([sys.executable, "-m", "agents.evaluation.cli", "report", str(out), "--no-figures"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("INCOMPLETE: 2 of 4 episodes done"), proc.stdout
    assert "**INCOMPLETE: 2 of 4 episodes done" in (out / "report.md").read_text(encoding="utf-8")
    (out / "config" / "scenario-moved-braking.yaml").unlink()
    capsys.readouterr()
    assert main(["report", str(out), "--no-figures"]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("2 episodes done; completeness not checked: the run's experiment cannot be rebuilt"), line
    assert f"config file not found: {yaml_file}" in line


def test_resume_refuses_a_changed_agent_config(complete: Path, tmp_path: Path, capsys) -> None:
    """Case 4, the agent side: the saved agent config is not the current one."""
    out = _damaged_copy(complete, tmp_path, 2, lambda t: t)
    saved = out / "config" / "agent-idm.yaml"
    saved.write_text(saved.read_text() + "extra_key: 1\n", encoding="utf-8")
    assert main(_args(out, "--resume")) == 2
    assert "the resolved config agent-idm differs" in capsys.readouterr().err


def test_report_counts_errors_from_the_final_rows(complete: Path, tmp_path: Path) -> None:
    """Case 6: episodes that failed once and were completed by a resume are not errors."""
    out = _damaged_copy(complete, tmp_path, 4, lambda t: t)
    entries = [{"scenario": "leader-braking", "agent": "idm", "seed": s, "error": "BrokenProcessPool: x"}
               for s in (1, 2)]
    entries.append({"scenario": "leader-braking", "agent": "idm", "seed": 9, "error": "ValueError: y"})
    (out / "errors.jsonl").write_text("\n".join(map(json.dumps, entries)) + '\n{"scenario": "le', encoding="utf-8")
    assert main(["report", str(out), "--no-figures"]) == 0
    assert "4 episodes, 1 errors" in (out / "report.md").read_text()
    assert json.loads((out / "summary.json").read_text())["errors"] == 1


def test_report_counts_only_the_experiments_episodes(complete: Path, tmp_path: Path, capsys) -> None:
    """Hand-added rows of a foreign seed and agent are not counted nor tabled, the line says how
    many there are, and the resume it names drops them (it matches rows by the same key)."""
    out = _damaged_copy(complete, tmp_path, 4, lambda t: t)
    last = (out / "episodes.csv").read_text(encoding="utf-8").splitlines()[-1]
    extra = [last.replace("leader-braking,idm,3,", "leader-braking,idm,99,", 1),
             last.replace("leader-braking,idm,3,", "leader-braking,ghost,3,", 1)]
    assert all(e != last for e in extra)
    with open(out / "episodes.csv", "a", encoding="utf-8") as fh:
        fh.write("\n".join(extra) + "\n")
    capsys.readouterr()
    assert main(["report", str(out), "--no-figures"]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("4 of 4 episodes done; episodes.csv has 2 row(s) that are no episode of this experiment"), line
    assert "first: leader-braking, ghost, seed 3" in line and f"--out {out} --resume drops them" in line
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 4 and list(summary["groups"]["leader-braking"]) == ["idm"]
    assert summary["groups"]["leader-braking"]["idm"]["collision_rate"]["n"] == 4
    assert "4 episodes, 0 errors" in (out / "report.md").read_text(encoding="utf-8")
    assert main(_args(out, "--resume")) == 0
    assert _rows(out) == _rows(complete)
    assert main(["report", str(out), "--no-figures"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "4 of 4 episodes done"


def test_killed_worker_then_resume_reports_no_errors(tmp_path: Path) -> None:
    """Case 6 as a user meets it: kill -9 one process-pool worker, resume, report 0 errors."""
    exp = tmp_path / "exp.yaml"
    exp.write_text("name: kill-worker\nscenarios: [leader-braking]\nrandomized: true\nagents: [idm]\nepisodes: 12\n"
                   "scenario_overrides: {leader-braking: {duration_s: 4.0}}\n", encoding="utf-8")
    out = tmp_path / "run"
    args = ["evaluate", "--experiment", str(exp), "--out", str(out), "--quiet", "--no-figures"]
    proc = subprocess.Popen([sys.executable, "-m", "agents.evaluation.cli", *args, "--workers", "2"], cwd=ROOT,
                            start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 120
        while not ((out / "episodes.csv").exists() and len((out / "episodes.csv").read_text().splitlines()) > 2):
            assert proc.poll() is None and time.monotonic() < end, proc.communicate()
            time.sleep(0.1)
        workers = subprocess.run(["pgrep", "-P", str(proc.pid), "-f", "spawn_main"], capture_output=True, check=False,
                                 text=True).stdout.split()
        assert workers
        os.kill(int(workers[0]), signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode in (0, 1), err  # 1: some episodes failed with the worker
    assert main([*args, "--resume"]) == 0
    assert len(ResultsDir(out).read_rows()) == 12
    assert "12 episodes, 0 errors" in (out / "report.md").read_text()


def test_a_worker_dying_between_two_results_leaves_the_run_going(monkeypatch) -> None:
    """CI once exited 2 ("the process pool is not usable anymore"): the killed worker broke the
    pool after a result had come and before the next submit, which raised. That episode did not
    run: it runs in the next pool; the dead worker's episodes are reported as failed."""
    pools: list = []
    new_pool = runner._new_pool

    def breaking_pool(workers: int):
        pool = new_pool(workers)
        if not pools:  # the first pool: on its third submit, its worker has just died
            submit, count = pool.submit, [0]

            def submit_after_a_death(*args, **kwargs):
                count[0] += 1
                if count[0] == 3:
                    os.kill(next(iter(pool._processes)), signal.SIGKILL)
                    end = time.monotonic() + 60
                    while not pool._broken and time.monotonic() < end:
                        time.sleep(0.01)
                return submit(*args, **kwargs)

            pool.submit = submit_after_a_death
        pools.append(pool)
        return pool

    monkeypatch.setattr(runner, "_new_pool", breaking_pool)
    tasks = [runner.EpisodeTask("leader-braking", seed, AgentSpec("idm"), randomized=True,
                                env_config={"duration_s": 2.0}) for seed in range(6)]
    failed: list = []
    done = list(runner.run_tasks(tasks, "process", 2, lambda task, exc: failed.append((task.seed, exc))))
    assert len(pools) == 2
    assert failed and all(isinstance(exc, BrokenProcessPool) for _, exc in failed)
    assert sorted([r.task.seed for r in done] + [seed for seed, _ in failed]) == list(range(6))


@pytest.mark.parametrize(("name", "content"), [
    ("torn", "t_s,x_m\n0.0,1.0,2.0\n0.1,1."),
    ("empty", ""),
    ("header only", "t_s,x_m,speed_mps\n"),
])
def test_report_tolerates_a_damaged_trace(complete: Path, tmp_path: Path, capsys, name, content) -> None:
    """Case 13: a torn or empty trace is skipped with a warning naming the file."""
    out = _damaged_copy(complete, tmp_path, 4, lambda t: t)
    trace = out / "traces" / "leader-braking" / "idm" / "seed0.csv"
    trace.write_text(content, encoding="utf-8")
    capsys.readouterr()
    assert main(["report", str(out)]) == 0, name
    assert f"skipping the damaged trace {trace}" in capsys.readouterr().err


@pytest.mark.parametrize("inside", [False, True], ids=["a file", "inside a file"])
def test_out_that_is_a_file_says_it_must_be_a_directory(tmp_path: Path, capsys, inside: bool) -> None:
    """Not a bare "File exists": one line saying --out must be a directory, the file untouched."""
    existing = tmp_path / "notes.txt"
    existing.write_text("mine\n", encoding="utf-8")
    target = existing / "run" if inside else existing
    assert main(["evaluate", *RUN, "--episodes", "1", "--no-figures", "--out", str(target)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "File exists" not in err and "Not a directory" not in err, err
    assert err.startswith(f"av-mpc evaluate: error: --out {target} is ") and "must be a directory" in err, err
    assert existing.read_text(encoding="utf-8") == "mine\n"


def test_non_writable_out_is_a_one_line_error(tmp_path: Path, capsys) -> None:
    """Case 7: no traceback, one line naming the directory."""
    if os.geteuid() == 0:
        target = Path("/proc/av-mpc-results")  # not writable even by root
    else:
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        target = locked / "run"
    assert main(["evaluate", *RUN, "--episodes", "1", "--no-figures", "--out", str(target)]) == 2
    err = capsys.readouterr().err.strip()
    assert (len(err.splitlines()) == 1 and err.startswith("av-mpc evaluate: error: cannot write") and "/proc" in err) or "locked" in err


def _files(out: Path) -> dict[str, bytes]:
    """Every file under ``out`` by its relative path, with its bytes."""
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("resume", [True, False], ids=["--resume", "a new run"])
def test_a_folder_whose_experiment_yaml_is_lost_is_refused_and_left_alone(complete: Path, tmp_path: Path, capsys,
                                                                          resume: bool) -> None:
    """Rows and config/ without experiment.yaml: a run with other arguments (the default variant)
    dropped three of the four rows, kept one randomized row under the default variant and
    rewrote config/. Now one line says what is missing and what to do; nothing changes."""
    out = _damaged_copy(complete, tmp_path, 4, lambda t: t)
    (out / "experiment.yaml").unlink()
    before = _files(out)
    default_variant = [a for a in _args(out) if a != "--randomized"]
    capsys.readouterr()
    assert main([*default_variant, *(["--resume"] if resume else [])]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "but no experiment.yaml" in err, err
    assert f"restore {out / 'experiment.yaml'}" in err and "choose another --out" in err, err
    assert _files(out) == before


def _failing_write(monkeypatch, target: Path, failure: BaseException) -> None:
    """The first write of ``target`` (through write_atomic's temporary file) writes half of its
    text, then raises ``failure``: a full disk (ENOSPC) or a Ctrl-C in the middle of it."""
    real_open = builtins.open
    armed = [True]

    def fake_open(file, mode="r", *args, **kwargs):
        fh = real_open(file, mode, *args, **kwargs)
        path = Path(file)
        if armed[0] and "w" in mode and path.parent == target.parent and path.name.startswith(f".{target.name}.tmp"):
            armed[0] = False
            write = fh.write

            def torn_write(text: str) -> int:
                write(text[: len(text) // 2])
                fh.flush()
                raise failure

            fh.write = torn_write
        return fh

    monkeypatch.setattr(results_module, "open", fake_open, raising=False)  # results.py's writes only


TWO_AGENTS = ["--scenario", "leader-braking", "--agent", "idm", "--agent", "pd", "--episodes", "2", "--randomized",
              "--quiet", "--no-figures"]


@pytest.fixture(scope="module")
def complete_two(tmp_path_factory) -> Path:
    """An uninterrupted run of idm and pd (seed 0 plotted: both keep its trace)."""
    out = tmp_path_factory.mktemp("complete_two") / "run"
    assert main(["evaluate", *TWO_AGENTS, "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize(("failure", "code", "says"), [
    (Interrupted("SIGINT"), 130, "SIGINT: stopped; 2 of 4 episodes are saved"),
    (OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)), 2, "No space left on device; 2 of 4 episodes are saved"),
], ids=["Ctrl-C", "disk full"])
def test_a_row_implies_its_trace(complete_two: Path, tmp_path: Path, monkeypatch, capsys, failure, code, says) -> None:
    """A stop or a full disk while pd's seed-0 trace is written: the row was appended before the
    trace, so it stayed without it, --resume counted the episode done and the trace (and pd's
    curve in the figure) was lost for good. Now the row is written last: the episode runs again
    and the resumed folder is the uninterrupted run's (rows and traces)."""
    out = tmp_path / "run"
    args = ["evaluate", *TWO_AGENTS, "--out", str(out)]
    _failing_write(monkeypatch, out / "traces" / "leader-braking" / "pd" / "seed0.csv", failure)
    capsys.readouterr()
    assert main(args) == code
    err = capsys.readouterr().err
    assert says in err and f"--out {out} --resume" in err, err
    if code == 2:  # the file that could not be written is named (a full disk names none)
        assert f"cannot write or read {out / 'traces' / 'leader-braking' / 'pd' / 'seed0.csv'}" in err, err
    monkeypatch.undo()
    assert main([*args, "--resume"]) == 0
    assert _two_rows(out) == _two_rows(complete_two)
    traces = {k: v for k, v in _files(out).items() if k.startswith("traces")}
    assert traces == {k: v for k, v in _files(complete_two).items() if k.startswith("traces")}
    assert len(traces) == 2


def _two_rows(out: Path) -> list[dict[str, str]]:
    with open(out / "episodes.csv", newline="", encoding="utf-8") as fh:
        return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in csv.DictReader(fh)]


def test_a_full_disk_in_the_report_leaves_the_old_summary_and_says_what_to_do(complete: Path, tmp_path: Path,
                                                                              monkeypatch, capsys) -> None:
    """summary.json was written in place: a full disk left it torn (invalid JSON) and the error,
    "[Errno 28] No space left on device", named no file. Now the old file stays whole, the
    message names the file and says that the episodes are saved and `av-mpc report` finishes."""
    out = _damaged_copy(complete, tmp_path, 4, lambda t: t)
    before = (out / "summary.json").read_bytes()
    real_write_text = Path.write_text

    def torn_write_text(self: Path, data: str, *args, **kwargs) -> int:  # an in-place write on a full disk
        if self.name == "summary.json":
            real_write_text(self, data[: len(data) // 2], *args, **kwargs)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write_text(self, data, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", torn_write_text)
    _failing_write(monkeypatch, out / "summary.json", OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)))
    capsys.readouterr()
    assert main(_args(out, "--resume")) == 2  # no episode left: finalize, then the report
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert f"cannot write or read {out / 'summary.json'}: No space left on device" in err, err
    assert "all 4 episodes are saved" in err and f"av-mpc report {out}" in err, err
    assert (out / "summary.json").read_bytes() == before
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # no temporary file left
    _failing_write(monkeypatch, out / "report.md", OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)))
    assert main(["report", str(out), "--no-figures"]) == 2  # the report alone: the same, with its own advice
    err = capsys.readouterr().err
    assert err == (f"av-mpc report: error: cannot write or read {out / 'report.md'}: No space left on device; the "
                   f"episodes are untouched: free space, then run av-mpc report {out} again\n"), err
    monkeypatch.undo()
    assert main(["report", str(out), "--no-figures"]) == 0
    assert json.loads((out / "summary.json").read_text(encoding="utf-8"))["episodes"] == 4


def _edit_yaml(path: Path, edit) -> None:
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    edit(data)
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")


def _as_an_older_version_wrote_it(out: Path) -> None:
    """Drop from the saved files the keys added after a run was made, each at its default."""
    def experiment(data: dict) -> None:
        del data["reference"]
        for entry in data["agents"]:
            for key in ("cells", "training_seeds", "group"):
                del entry[key]

    def scenario(data: dict) -> None:
        del data["render"]  # a whole section
        del data["vehicles"][0]["lane_changes"]  # in an item of a list of sections
        del data["vehicles"][0]["actuator"]["model"]  # 'ideal': the section's own default, not ActuatorConfig's

    _edit_yaml(out / "experiment.yaml", experiment)
    _edit_yaml(out / "config" / "scenario-leader-braking.yaml", scenario)
    _edit_yaml(out / "config" / "agent-idm.yaml", lambda d: d.pop("delta"))  # 4.0, FollowerConfig's default


def test_a_folder_of_an_older_version_resumes(complete: Path, tmp_path: Path) -> None:
    """experiment.yaml and configs without the fields added since: a missing key counted as a
    difference ("agents.0.cells: saved '<missing>', now {}"), so no older folder could be resumed.
    Now a key missing at its default is the same config; the resume completes the run."""
    out = _damaged_copy(complete, tmp_path, 2, lambda t: t)
    _as_an_older_version_wrote_it(out)
    assert main(_args(out, "--resume")) == 0
    assert _rows(out) == _rows(complete)


@pytest.mark.parametrize(("name", "edit", "differs"), [
    ("experiment.yaml", lambda d: d["agents"][0].update(group="g"), "agents.0.group: saved 'g', now None"),
    ("config/scenario-leader-braking.yaml", lambda d: d.pop("event_time_from"),
     "event_time_from: saved nothing (default None), now 'vehicles.0.timeline.0.t_s'"),
    ("config/agent-idm.yaml", lambda d: d.pop("accel_max_mps2"), "accel_max_mps2: saved nothing (default 2.0), now 3.0"),
])
def test_an_older_folder_that_differs_is_still_refused_naming_the_key(complete: Path, tmp_path: Path, capsys,
                                                                      name: str, edit, differs: str) -> None:
    """A key missing from the saved file whose current value is not its default is a real
    difference: the older run's episodes were not made with it."""
    out = _damaged_copy(complete, tmp_path, 2, lambda t: t)
    _as_an_older_version_wrote_it(out)
    _edit_yaml(out / name, edit)
    capsys.readouterr()
    assert main(_args(out, "--resume")) == 2
    assert differs in capsys.readouterr().err


def test_an_agent_config_is_saved_whole_with_its_class_defaults(tmp_path) -> None:
    """An agent registered without a YAML file was saved as ``{}``: a later change of its class's
    defaults was not seen by --resume, which mixed rows of both configs in one file."""
    from agents.base import _REGISTRY, register_agent
    from agents.evaluation.cli import main

    register_agent("idm-bare", "agents.baselines.follower:make_follower", None, "agents.baselines.follower:FollowerConfig")
    try:
        out = tmp_path / "run"
        assert main(["evaluate", "--scenario", "stop-line", "--agent", "idm-bare", "--quiet", "--no-figures",
                     "--out", str(out)]) == 0
        saved = yaml.safe_load((out / "config" / "agent-idm-bare.yaml").read_text(encoding="utf-8"))
        assert saved["time_headway_s"] == 1.5 and saved["delta"] == 4.0  # the defaults it ran with
    finally:
        _REGISTRY.pop("idm-bare")
