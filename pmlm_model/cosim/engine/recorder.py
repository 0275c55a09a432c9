"""Preallocated recording of the FMU outputs during a co-simulation."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Recorder:
    """Every Real output, one row per point of the output grid (plan.OutputGrid)."""

    columns: list[str]
    units: dict[str, str]
    capacity: int
    data: np.ndarray = field(init=False)
    time: np.ndarray = field(init=False)
    n: int = 0
    #: (numpy view of a port's output buffer, first column, end column, the buffer
    #: positions of those columns as an index array: numpy converts a list every time)
    sources: list[tuple[np.ndarray, int, int, np.ndarray]] = field(default_factory=list)
    #: called with t before a sample copies the sources (an input file's values: inputs.py)
    before: Callable[[float], None] | None = None

    def __post_init__(self) -> None:
        self.data = np.full((self.capacity, len(self.columns)), np.nan)
        self.time = np.full(self.capacity, np.nan)

    def sample(self, t: float) -> None:
        """Copy the current outputs into row n."""
        if self.before is not None:
            self.before(t)
        row = self.data[self.n]
        self.time[self.n] = t
        for view, a, b, index in self.sources:
            row[a:b] = view[index]
        self.n += 1

    def series(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        n = self.n
        return self.time[:n].copy(), {c: self.data[:n, i].copy()
                                      for i, c in enumerate(self.columns)}
