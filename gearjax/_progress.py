"""Progress on stderr for the computations that take long (sweeps, grids, stability maps):
tqdm's bar, with the rate and the time left, shown on a terminal only by default (the callers
decide, ``sys.stderr.isatty()``), so that piped ``--json`` output stays clean."""

from __future__ import annotations

import sys

from tqdm import tqdm


class Progress:
    """``total`` ``what`` (speeds, runs, points) to go; ``advance(n)`` as they finish. A
    context manager, closing the bar at the end (or on an error); nothing when disabled."""

    def __init__(self, total: int, enabled: bool, what: str = "speeds"):
        self._bar = tqdm(total=total, unit=f" {what}", disable=not enabled, file=sys.stderr,
                         dynamic_ncols=True, leave=True)

    def advance(self, n: int = 1):
        self._bar.update(n)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._bar.close()
