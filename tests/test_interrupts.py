"""Stopping a run: Ctrl-C / SIGTERM keep the finished rows and stop at once; no orphan workers.

Issue 11, cases 1-3. Each test starts ``av-mpc evaluate`` in its own session (process group),
signals the whole group as a terminal's Ctrl-C would, and checks the exit time, the rows kept
and that no process of the group survives. Timeouts are generous for a loaded machine; the
asserted exit time after the signal is the acceptance criterion (5 s). A stop while the results
folder is set up or the report is written (in-process, the stop raised where it lands) says
what is saved and which command finishes the run.
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import agents.evaluation.report
import agents.evaluation.results
from agents.evaluation.cli import main
from agents.evaluation.experiment import AgentSpec
from agents.evaluation.interrupts import Interrupted, interrupted_by
from agents.evaluation.runner import COLUMNS, TIMING_COLUMNS, EpisodeTask, _handle

ROOT = Path(__file__).resolve().parents[1]
#: Short idm episodes (4 s of leader-braking): many rows per second, a run long enough to stop.
EXPERIMENT = """\
name: interrupt-test
scenarios: [leader-braking]
randomized: true
agents: [idm]
episodes: 40
scenario_overrides: {leader-braking: {duration_s: 4.0}}
"""


def _args(tmp_path: Path, out: Path, *extra: str) -> list[str]:
    exp = tmp_path / "exp.yaml"
    exp.write_text(EXPERIMENT, encoding="utf-8")
    return ["evaluate", "--experiment", str(exp), "--out", str(out), "--quiet", "--no-figures", *extra]


def _start(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "agents.evaluation.cli", *args], cwd=ROOT,
                            start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _rows(out: Path) -> list[dict[str, str]]:
    path = out / "episodes.csv"
    if not path.exists():
        return []
    with open(path, newline="", encoding="utf-8") as fh:
        return [r for r in csv.DictReader(fh) if None not in r.values()]


def _wait_rows(proc: subprocess.Popen, out: Path, n: int, timeout_s: float = 120.0) -> None:
    end = time.monotonic() + timeout_s
    while len(_rows(out)) < n:
        assert proc.poll() is None, f"the run ended before {n} rows: {proc.communicate()}"
        assert time.monotonic() < end, f"fewer than {n} rows after {timeout_s} s"
        time.sleep(0.1)


def _group_alive(pgid: int) -> list[str]:
    """Live (not zombie) processes of the process group ``pgid``."""
    ps = subprocess.run(["ps", "-eo", "pgid=,stat=,args="], capture_output=True, text=True, check=True).stdout
    return [line for line in ps.splitlines()
            if line.split()[0] == str(pgid) and not line.split()[1].startswith("Z")]


def _wait_group_gone(pgid: int, timeout_s: float) -> list[str]:
    end = time.monotonic() + timeout_s
    while (alive := _group_alive(pgid)) and time.monotonic() < end:
        time.sleep(0.2)
    return alive


def _signal_and_time(proc: subprocess.Popen, sig: int) -> tuple[float, str]:
    os.killpg(proc.pid, sig)
    t0 = time.monotonic()
    _, err = _exit_of(proc)
    return time.monotonic() - t0, err


def _exit_of(proc: subprocess.Popen) -> tuple[str, str]:
    """stdout and stderr of the signalled ``proc`` once it ended (its group killed after 60 s)."""
    try:
        return proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise AssertionError("the run was still alive 60 s after the signal") from None


def _stop_run(tmp_path: Path, out: Path, sig: int, workers: str) -> None:
    """Start a run, signal its group after 3 rows; the checks of cases 1-2."""
    proc = _start(_args(tmp_path, out, "--workers", workers))
    _wait_rows(proc, out, 3)
    took, err = _signal_and_time(proc, sig)
    assert took < 5.0, f"exit {took:.1f} s after {signal.Signals(sig).name}"
    assert proc.returncode == 130, err
    kept = _rows(out)
    assert 3 <= len(kept) < 40
    assert f"{len(kept)} of 40 episodes are saved" in err
    assert f"--out {out} --resume" in err
    assert not _wait_group_gone(proc.pid, 10.0)


@pytest.mark.parametrize(("sig", "workers"), [(signal.SIGTERM, "2"), (signal.SIGINT, "1")])
def test_one_signal_stops_the_run_keeping_rows(tmp_path: Path, sig: int, workers: str) -> None:
    """Cases 1-2: the first SIGTERM (process pool) or Ctrl-C (sequential) stops within 5 s,
    keeps the rows and says how to resume."""
    _stop_run(tmp_path, tmp_path / "run", sig, workers)


#: ``av-mpc evaluate`` whose SIGTERM is handled at the worst place: just after the main thread
#: took the lock of a future still to finish (``threading.Condition.__enter__`` returns: the lock
#: is taken, the ``with`` not yet entered), the first time after 3 rows. Prints "signal" then.
LOCK_TAKEN = textwrap.dedent("""
    import signal, sys
    from concurrent.futures import Future
    import agents.evaluation.results as results
    from agents.evaluation.cli import main

    rows, fired = [], []
    append = results.ResultsDir.append

    def counting_append(self, result):
        append(self, result)
        rows.append(result.task.key)

    def lock_taken(frame, event, arg):
        cond = frame.f_locals.get("self")
        if event == "return" and not fired and any(
                isinstance(f, Future) and f._condition is cond and f._state in ("PENDING", "RUNNING")
                for f in frame.f_back.f_locals.values()):
            fired.append(frame.f_back.f_code.co_name)
            sys.settrace(None)
            print("signal", flush=True)
            signal.raise_signal(signal.SIGTERM)  # its handler runs here, with the lock taken
        return lock_taken

    def tracer(frame, event, arg):
        caller = frame.f_back
        if (len(rows) >= 3 and not fired and frame.f_code.co_name == "__enter__" and caller is not None
                and frame.f_code.co_filename.endswith("threading.py") and "concurrent" in caller.f_code.co_filename):
            return lock_taken
        return None

    results.ResultsDir.append = counting_append
    sys.settrace(tracer)  # the main thread's
    sys.exit(main(sys.argv[1:]))
""")


def test_a_signal_just_after_the_main_thread_took_a_lock_of_the_pool_still_stops_the_run(tmp_path: Path) -> None:
    """The SIGTERM of a --workers 2 run hung once (under load): the signal handler raised just
    after the main thread had taken the lock of a future in ``concurrent.futures.wait``; the lock
    stayed taken, the pool's manager thread blocked on it when it failed the killed workers'
    episodes, and the exit, which joins that thread, never came. Here the signal lands exactly
    there; the run stops as from anywhere else."""
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-c", LOCK_TAKEN, *_args(tmp_path, out, "--workers", "2")], cwd=ROOT,
                            start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "signal", proc.communicate()
    _, err = _exit_of(proc)
    assert proc.returncode == 130, err
    kept = _rows(out)
    assert 3 <= len(kept) < 40
    assert f"SIGTERM: stopped; {len(kept)} of 40 episodes are saved" in err, err
    assert not _wait_group_gone(proc.pid, 10.0)


#: A worker killed while it sent a result: a result over 16 KiB (an episode with its trace) is
#: sent as a header, then the rest; here the header alone is in the pipe, as the worker left it.
HALF_A_RESULT = textwrap.dedent("""
    import multiprocessing, os, struct, time
    from concurrent.futures import ProcessPoolExecutor
    from agents.evaluation.runner import _stop_pool

    pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
    pool.submit(os.getpid).result()  # a worker and the pool's manager thread run
    manager = pool._executor_manager_thread
    os.write(pool._result_queue._writer.fileno(), struct.pack("!i", 20000))  # 20000 bytes follow: never
    time.sleep(0.5)  # the manager thread reads the header, then waits for the rest
    _stop_pool(pool)
    manager.join(20)
    print("still reading" if manager.is_alive() else "ended", flush=True)
""")


def test_a_worker_killed_while_it_sent_a_result_does_not_hold_up_the_exit() -> None:
    """The pool's manager thread read the rest of the result for ever, and the exit of the
    run, which joins that thread, never came; now it ends once the workers are killed."""
    proc = subprocess.Popen([sys.executable, "-c", HALF_A_RESULT], cwd=ROOT, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ended"
        _, err = _exit_of(proc)
        assert proc.returncode == 0, err
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()


def test_resume_after_sigint_gives_the_uninterrupted_rows(tmp_path: Path) -> None:
    """Cases 1-2 and acceptance: Ctrl-C of a process-pool run stops it within 5 s; --resume
    then gives rows identical to an uninterrupted run."""
    out = tmp_path / "run"
    _stop_run(tmp_path, out, signal.SIGINT, "2")
    assert main(_args(tmp_path, out, "--resume")) == 0
    assert main(_args(tmp_path, tmp_path / "full")) == 0
    resumed, full = _rows(out), _rows(tmp_path / "full")
    assert len(full) == 40
    deterministic = [c for c in COLUMNS if c not in TIMING_COLUMNS]
    assert [[r[c] for c in deterministic] for r in resumed] == [[r[c] for c in deterministic] for r in full]


def test_a_stop_while_the_folder_is_set_up_can_be_resumed(tmp_path: Path, monkeypatch, capsys) -> None:
    """A Ctrl-C after experiment.yaml was written, before config/: it printed only "interrupted",
    and the folder could be neither resumed ("it has no saved config/scenario-...") nor run
    again ("already holds a run"). Now the message gives the resume command, which writes the
    configs no row uses yet and completes the run as an uninterrupted one."""
    out = tmp_path / "run"
    write_atomic = agents.evaluation.results.write_atomic

    def stopped_at_the_configs(path: Path, text: str) -> None:
        if path.parent.name == "config":
            raise Interrupted("SIGINT")
        write_atomic(path, text)

    monkeypatch.setattr(agents.evaluation.results, "write_atomic", stopped_at_the_configs)
    capsys.readouterr()
    assert main(_args(tmp_path, out, "--episodes", "3")) == 130
    err = capsys.readouterr().err
    assert f"SIGINT: stopped while setting up {out}; no episode of 3 had finished" in err, err
    assert f"--out {out} --resume" in err, err
    assert (out / "experiment.yaml").exists() and not any((out / "config").iterdir())
    monkeypatch.undo()
    assert main(_args(tmp_path, out, "--episodes", "3", "--resume")) == 0
    assert main(_args(tmp_path, tmp_path / "full", "--episodes", "3")) == 0
    deterministic = [c for c in COLUMNS if c not in TIMING_COLUMNS]
    assert [[r[c] for c in deterministic] for r in _rows(out)] == [[r[c] for c in deterministic]
                                                                   for r in _rows(tmp_path / "full")]
    assert sorted(p.name for p in (out / "config").iterdir()) == ["agent-idm.yaml", "scenario-leader-braking.yaml"]


@pytest.mark.parametrize(("stage", "sig"), [("finalize", "SIGINT"), ("report", "SIGINT"), ("report", "SIGTERM")])
def test_a_stop_while_the_report_is_written_says_that_every_episode_is_saved(tmp_path: Path, monkeypatch, capsys,
                                                                              stage: str, sig: str) -> None:
    """After the last episode (episodes.csv put in task order, then summary, report, figures):
    a SIGTERM there ended the run silently (exit 143, no report), a Ctrl-C printed only
    "interrupted". Now: every episode is saved, and the command that finishes the run (the
    resume before episodes.csv is final, the report after); exit 130 as for any stop."""
    out = tmp_path / "run"
    if stage == "finalize":
        target, name = agents.evaluation.results.ResultsDir, "finalize"
    else:
        target, name = agents.evaluation.report, "write_report"

    def stopped(*args, **kwargs) -> None:
        if sig == "SIGINT":  # a real Ctrl-C of this process (SIGTERM outside the handler would end pytest)
            signal.raise_signal(signal.SIGINT)
            time.sleep(5)  # the handler raises here
        raise Interrupted(sig)

    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    monkeypatch.setattr(target, name, stopped)
    capsys.readouterr()
    try:
        assert main(_args(tmp_path, out, "--episodes", "3")) == 130
    finally:
        for s, handler in handlers.items():  # a stop leaves the handler that exits at once
            signal.signal(s, handler)
    err = capsys.readouterr().err
    assert f"{sig}: stopped while writing the report; all 3 episodes are saved in {out / 'episodes.csv'}" in err, err
    finish = f"av-mpc report {out}" if stage == "report" else f"--out {out} --resume"
    assert finish in err, err
    monkeypatch.undo()
    assert main(["report", str(out), "--no-figures"] if stage == "report" else
                _args(tmp_path, out, "--episodes", "3", "--resume")) == 0
    assert (out / "report.md").exists() and len(_rows(out)) == 3


def test_a_ctrl_c_while_the_workers_start_prints_no_worker_traceback(tmp_path: Path) -> None:
    """A Ctrl-C reaches the whole group, also a worker still importing (seconds after it is
    spawned, before its initializer ignores SIGINT): it died with a KeyboardInterrupt
    traceback in the terminal. Workers now start with SIGINT blocked (``sigint_blocked``)."""
    out = tmp_path / "run"
    proc = _start(_args(tmp_path, out, "--workers", "2"))
    end = time.monotonic() + 120
    while not subprocess.run(["pgrep", "-P", str(proc.pid), "-f", "spawn_main"], capture_output=True,
                             check=False).stdout.split():
        assert proc.poll() is None and time.monotonic() < end, proc.communicate()
        time.sleep(0.02)
    time.sleep(0.3)  # the worker is importing now (its initializer runs after ~1-2 s)
    took, err = _signal_and_time(proc, signal.SIGINT)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert took < 5.0
    assert not _wait_group_gone(proc.pid, 10.0)


def test_kill_9_of_the_main_process_leaves_no_worker(tmp_path: Path) -> None:
    """Case 3: workers (and the resource tracker) end within 10 s of kill -9 of their parent."""
    out = tmp_path / "run"
    proc = _start(_args(tmp_path, out, "--workers", "2"))
    _wait_rows(proc, out, 2)
    assert len(_group_alive(proc.pid)) >= 3  # main, two workers (and the resource tracker)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    assert not _wait_group_gone(proc.pid, 10.0)


SLOW_CLEANUP = textwrap.dedent("""
    import sys, time
    from agents.evaluation.interrupts import Interrupted, stop_on_signals
    try:
        with stop_on_signals():
            print("ready", flush=True)
            time.sleep(60)
    except Interrupted:
        print("first", flush=True)
        time.sleep(60)  # a clean-up that hangs: only the second signal ends it
    sys.exit(0)
""")


REWRAPPED = textwrap.dedent("""
    import os, signal
    from agents.evaluation.interrupts import Interrupted, interrupt_name, stop_on_signals
    try:
        with stop_on_signals():
            try:
                os.kill(os.getpid(), signal.SIGTERM)
            except Interrupted:
                raise KeyboardInterrupt from None  # what Ray does to it during ray.wait
    except KeyboardInterrupt as exc:
        print(type(exc).__name__, interrupt_name(exc))
""")


def test_a_sigterm_rewrapped_as_a_plain_keyboard_interrupt_is_still_named_sigterm() -> None:
    """Under Ray a SIGTERM was reported as 'SIGINT: stopped' (the Interrupted had become a
    plain KeyboardInterrupt, which carries no signal name)."""
    out = subprocess.run([sys.executable, "-c", REWRAPPED], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.split() == ["KeyboardInterrupt", "SIGTERM"], out.stderr


def test_second_signal_exits_at_once(tmp_path: Path) -> None:
    """Case 1: a second Ctrl-C during a slow clean-up ends the process immediately (130)."""
    proc = subprocess.Popen([sys.executable, "-c", SLOW_CLEANUP], cwd=ROOT, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.stdout.readline().strip() == "first"
    took, err = _signal_and_time(proc, signal.SIGINT)
    assert took < 5.0
    assert proc.returncode == 130
    assert "second interrupt" in err


def test_workers_die_with_their_parent(tmp_path: Path) -> None:
    """The parent watcher alone (no signal reaches the worker): the orphan exits within seconds."""
    script = textwrap.dedent("""
        import os, sys, time
        pid = os.fork()
        if pid == 0:  # the worker: watches its parent, then idles
            from agents.evaluation.interrupts import worker_init
            worker_init(os.getppid())
            print(os.getpid(), flush=True)
            time.sleep(60)
            os._exit(3)
        time.sleep(60)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, start_new_session=True,
                            stdout=subprocess.PIPE, text=True)
    worker = int(proc.stdout.readline())
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    end = time.monotonic() + 10.0
    while time.monotonic() < end:
        try:
            os.kill(worker, 0)
        except ProcessLookupError:
            return
        if not _group_alive(proc.pid):
            return  # only a zombie left (gone, awaiting its reaper)
        time.sleep(0.1)
    raise AssertionError(f"worker {worker} outlived its parent by 10 s")


# ---------------------------------------------------------------------------- interrupt or episode error
class _Cancelled(Exception):
    """Stands for an executor's "task cancelled" exception (Ray's TaskCancelledError)."""


class _Wrapped(Exception):
    """Stands for an executor's wrapper of a worker's exception (Ray's RayTaskError: ``.cause``)."""

    def __init__(self, cause: BaseException) -> None:
        super().__init__(f"worker failed: {cause!r}")
        self.cause = cause


def _raised_from(exc: BaseException, cause: BaseException) -> BaseException:
    try:
        raise exc from cause
    except BaseException as err:  # noqa: BLE001 - the exception itself is the result
        return err


def _raised_while_handling(exc: BaseException, handled: BaseException) -> BaseException:
    try:
        try:
            raise handled
        except BaseException:  # noqa: BLE001 - handled becomes the __context__ of exc
            raise exc  # noqa: B904 - the implicit chaining is the point
    except BaseException as err:  # noqa: BLE001 - the exception itself is the result
        return err


def _cycle() -> BaseException:
    a, b = ValueError("a"), ValueError("b")
    a.__context__, b.__context__ = b, a
    return a


@pytest.mark.parametrize(
    "make, interrupted",
    [
        (lambda: KeyboardInterrupt(), True),
        (lambda: Interrupted("SIGTERM"), True),
        (lambda: _raised_from(RuntimeError("solver stopped"), KeyboardInterrupt()), True),
        (lambda: _raised_while_handling(OSError("env.close failed"), KeyboardInterrupt()), True),
        (lambda: _Wrapped(KeyboardInterrupt()), True),
        (lambda: _Cancelled(), True),  # with the executor's interrupt types, below
        (lambda: _Wrapped(_Cancelled()), True),
        (lambda: ValueError("bad config"), False),
        (lambda: _raised_from(RuntimeError("solver failed"), ZeroDivisionError()), False),
        (lambda: _raised_while_handling(OSError("disk full"), ValueError()), False),
        (lambda: _Wrapped(ValueError("episode bug")), False),
        (_cycle, False),
    ],
)
def test_a_failure_is_an_interrupt_only_with_an_interrupt_in_its_chain(make, interrupted: bool) -> None:
    assert interrupted_by(make(), (_Cancelled,)) is interrupted


def test_without_the_executors_types_a_cancellation_is_an_episode_error() -> None:
    assert not interrupted_by(_Cancelled())
    assert interrupted_by(_Wrapped(KeyboardInterrupt()))


TASK = EpisodeTask("leader-braking", 0, AgentSpec("idm"))


def test_an_interrupted_episode_interrupts_the_run_and_is_no_episode_error() -> None:
    """Every executor reports failures through _handle: a worker's interrupt that the driver sees
    before its own Ctrl-C stops the run (Interrupted, exit 130) and records nothing."""
    recorded: list[BaseException] = []

    def on_error(task: EpisodeTask, exc: BaseException) -> None:
        recorded.append(exc)

    cancelled = _Wrapped(_Cancelled())
    with pytest.raises(Interrupted) as raised:
        _handle(TASK, cancelled, on_error, (_Cancelled,))
    assert raised.value.__cause__ is cancelled  # the worker's failure stays visible in the traceback
    with pytest.raises(Interrupted):
        _handle(TASK, _raised_from(RuntimeError("stopped"), KeyboardInterrupt()), on_error)
    assert recorded == []


def test_an_episode_error_is_still_recorded_and_the_run_goes_on() -> None:
    recorded: list[tuple[EpisodeTask, BaseException]] = []
    error = _Wrapped(ValueError("episode bug"))
    _handle(TASK, error, lambda task, exc: recorded.append((task, exc)), (_Cancelled,))
    assert recorded == [(TASK, error)]
    with pytest.raises(_Wrapped):  # no on_error: re-raised as it is
        _handle(TASK, error, None, (_Cancelled,))
