"""Kill what is left of a private local Ray once its driver is gone (``kill -9`` included).

    python ray_guard.py DRIVER_PID      # stdin: a pipe from the driver

Ray starts its GCS server and raylet with ``PR_SET_PDEATHSIG``, so they die with the driver,
and the workers die with the raylet; but the agents the raylet starts (dashboard agent,
runtime-env agent) notice the raylet's death and then hang trying to report it to the dead
GCS server, alive under PID 1 for good (Ray 2.61, Linux). This guard, started by
:func:`agents.evaluation.ray_executor.connect` right before the local ``ray.init``, records
every descendant of the driver started after the guard (PID and start time, from ``/proc``)
every ``POLL_S``; when its stdin reaches end-of-file - the driver's end of the pipe closed,
whatever ended the driver, or the driver closed it because ``ray.init`` failed - it sends
SIGTERM, then SIGKILL after ``GRACE_S``, to the recorded processes still alive (same start
time, so a reused PID is never hit) and exits. The driver's processes older than the guard are
not Ray's and left alone (a driver whose ``ray.init`` failed goes on with them). ``stop`` on
stdin (the driver shut Ray down itself) ends it without killing anything. It ignores SIGINT:
a terminal's Ctrl-C is the driver's to handle. A process started less than ``POLL_S`` before
the driver died may be missed. Self-contained (standard library only), Linux only (``/proc``).
"""

from __future__ import annotations

import os
import select
import signal
import sys
import time
from pathlib import Path

#: How often the driver's process tree is recorded and its pipe checked [s].
POLL_S = 0.25
#: Time between SIGTERM and SIGKILL of the leftovers [s].
GRACE_S = 1.0


def _stat(pid: int) -> tuple[int, int] | None:
    """(parent PID, start time in clock ticks) of a live, non-zombie ``pid``; None if gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    if fields[0] in ("Z", "X"):
        return None
    return int(fields[1]), int(fields[19])


def descendants(root: int) -> dict[int, int]:
    """Every live process below ``root``: PID -> start time."""
    children: dict[int, list[tuple[int, int]]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            st = _stat(int(entry.name))
            if st is not None:
                children.setdefault(st[0], []).append((int(entry.name), st[1]))
    found: dict[int, int] = {}
    todo = [root]
    while todo:
        for pid, start in children.get(todo.pop(), []):
            found[pid] = start
            todo.append(pid)
    return found


def kill_leftovers(known: dict[int, int]) -> None:
    """SIGTERM, then SIGKILL, every recorded process that still runs (same start time)."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        alive = [pid for pid, start in known.items() if (_stat(pid) or (0, -1))[1] == start]
        for pid in alive:
            try:
                os.kill(pid, sig)
            except OSError:
                pass
        if not alive:
            return
        time.sleep(GRACE_S)


def watch(driver: int) -> None:
    """Record the driver's descendants until its pipe closes (kill them) or says ``stop``."""
    known: dict[int, int] = {}
    me = os.getpid()
    since = (_stat(me) or (0, 0))[1]  # clock ticks: what the driver started before the guard is not Ray's
    while True:
        ready, _, _ = select.select([sys.stdin], [], [], POLL_S)
        if ready:
            data = os.read(sys.stdin.fileno(), 64)
            if not data:
                break
            if b"stop" in data:
                return
        known.update({pid: start for pid, start in descendants(driver).items() if start >= since})
        known.pop(me, None)
    kill_leftovers(known)


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    watch(int(sys.argv[1]))
