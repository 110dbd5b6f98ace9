"""What a long computation is doing, on stderr: tqdm's bar for sweeps, grids, stability maps,
fits and optimisation (the rate and the time left), and one status line for a command until
its result is ready. Shown on a terminal only by default (the callers decide,
``sys.stderr.isatty()``), so that piped ``--json`` output stays clean."""

from __future__ import annotations

import contextlib
import sys

from tqdm import tqdm

COMPILING = "compiling"
"""The bar's label until the first of its items is done: a first run of a shape compiles
(seconds to a minute; a later run loads it from the compilation cache)."""


class Progress:
    """``total`` ``what`` (speeds, runs, points, steps) to go; ``advance(n, **values)`` as they
    finish, the values (an objective, a loss) shown beside the bar. A context manager, closing
    the bar at the end (or on an error); nothing when disabled."""

    def __init__(self, total: int, enabled: bool, what: str = "speeds"):
        self._bar = tqdm(total=total, unit=f" {what}", disable=not enabled, file=sys.stderr,
                         dynamic_ncols=True, leave=True, desc=COMPILING)
        self._started = False

    def advance(self, n: int = 1, **values):
        if not self._started:
            self._started = True
            self._bar.set_description_str("", refresh=False)
        if values:
            self._bar.set_postfix(values, refresh=False)
        self._bar.update(n)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._bar.close()


@contextlib.contextmanager
def status(command: str, enabled: bool):
    """One line ``gearjax COMMAND: compiling and solving…`` on stderr while the command works,
    erased when it is done (a progress bar, where the command has one, writes over it)."""
    if enabled:
        sys.stderr.write(f"gearjax {command}: {COMPILING} and solving…")
        sys.stderr.flush()
    try:
        yield
    finally:
        if enabled:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()
