"""Progress bars redraw sparsely into a log file and as usual on a terminal."""

from __future__ import annotations

import io
import sys

from agents.progress import LOG_INTERVAL_S, progress_bar


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_log_file_gets_a_redraw_every_interval(monkeypatch) -> None:
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    monkeypatch.delenv("TQDM_MININTERVAL", raising=False)
    log = io.StringIO()
    with progress_bar(total=1000, file=log) as bar:
        assert bar.mininterval == LOG_INTERVAL_S
        for _ in range(1000):
            bar.update()
    written = log.getvalue()
    assert written.count("\r") <= 3 and "1000/1000" in written  # the start, the end when closed


def test_a_terminal_redraws_as_tqdm_does(monkeypatch) -> None:
    monkeypatch.setattr(sys, "stderr", _Terminal())
    with progress_bar(total=10, file=io.StringIO()) as bar:
        assert bar.mininterval == 0.1  # tqdm's default


def test_tqdm_mininterval_in_the_environment_is_left_to_tqdm(monkeypatch) -> None:
    """tqdm reads ``TQDM_MININTERVAL`` when it is imported; an explicit argument would override it."""
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    monkeypatch.setenv("TQDM_MININTERVAL", "5")
    with progress_bar(total=10, file=io.StringIO()) as bar:
        assert bar.mininterval != LOG_INTERVAL_S
