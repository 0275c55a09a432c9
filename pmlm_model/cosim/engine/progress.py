"""Progress of a long command: a tqdm bar on an interactive terminal, nothing otherwise.

Nothing is shown when stderr is not a terminal (a pipe, a file, a test) or the ``CI``
environment variable is set, or with ``--quiet``; the co-simulation's own step bar
(master.py) follows the same rule.
"""

from __future__ import annotations

import os
import sys
from typing import Any


def shown(quiet: bool = False) -> bool:
    """True when a bar would be shown: stderr a terminal, no ``CI``, not ``quiet``."""
    return not quiet and not os.environ.get("CI") and sys.stderr.isatty()


class Ticks:
    """``total`` units of work, one ``tick(label)`` each; a no-op unless ``shown``."""

    def __init__(self, total: int, desc: str, unit: str, quiet: bool = False) -> None:
        self._bar: Any = None
        if shown(quiet):
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=desc, unit=unit, mininterval=0.5, leave=False)

    def __call__(self, label: str = "") -> None:
        """One unit done; ``label`` names it (shown beside the bar)."""
        if self._bar is not None:
            if label:
                self._bar.set_postfix_str(label, refresh=False)
            self._bar.update(1)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Ticks:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class TimeBar:
    """A bar over simulated time [start, stop] (s), fed the time of each evaluation of a
    solver (``__call__(t)``; redrawn every ``EVERY`` calls); a no-op unless ``shown``."""

    EVERY = 200

    def __init__(self, start: float, stop: float, desc: str, quiet: bool = False) -> None:
        self._bar: Any = None
        self._start, self._calls, self._done = start, 0, 0.0
        if shown(quiet):
            from tqdm import tqdm

            self._bar = tqdm(total=round(stop - start, 9), desc=desc, unit="s", leave=False,
                             mininterval=0.5, bar_format="{l_bar}{bar}| {n:.3g}/{total:g} s "
                                                         "[{elapsed}<{remaining}]")

    @property
    def active(self) -> bool:
        """True when the bar is shown (else feeding it is wasted work)."""
        return self._bar is not None

    def __call__(self, t: float) -> None:
        if self._bar is None:
            return
        self._calls += 1
        if self._calls % self.EVERY == 0 and t - self._start > self._done:
            self._bar.update(t - self._start - self._done)
            self._done = t - self._start

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> TimeBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["Ticks", "TimeBar", "shown"]
