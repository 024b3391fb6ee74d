"""Progress bars for the long commands (``av-mpc evaluate``, ``av-mpc train``).

On a terminal a tqdm bar redraws as usual. Written to a file (``nohup ... > run.log``, a CI
log) every redraw is a new record: a 3200-episode run left a 700 KB log of bars. There the bar
redraws at most every ``LOG_INTERVAL_S`` seconds, unless ``TQDM_MININTERVAL`` says otherwise.
"""

from __future__ import annotations

import os
import sys
from typing import Any

from tqdm import tqdm

#: seconds between redraws when stderr is not a terminal
LOG_INTERVAL_S = 30.0


def progress_bar(**kwargs: Any) -> tqdm:
    """``tqdm(**kwargs)`` writing to stderr, redrawn at most every :data:`LOG_INTERVAL_S` when
    stderr is not a terminal (and ``TQDM_MININTERVAL`` is unset); the final state is always
    written when the bar closes."""
    if not sys.stderr.isatty() and "TQDM_MININTERVAL" not in os.environ:
        kwargs.setdefault("mininterval", LOG_INTERVAL_S)
    return tqdm(**kwargs)
