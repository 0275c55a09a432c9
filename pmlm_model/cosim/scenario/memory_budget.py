"""Bounded work: the memory a run, a campaign or a sweep will hold, refused before it starts.

A run records every output of every instance at each point of its output grid; the
values are held more than once on the way to timeseries.csv (the recorder's array,
the series copied out of it, the table the CSV writer stacks and its rows as Python
floats): ``RUN_BYTES_PER_VALUE`` per recorded value. A campaign or a sweep keeps one
row per sample or grid point (``ROW_BYTES``) for its statistics and tables. Each is
checked against a budget in GiB (``[experiment] max_memory``, or ``--max-memory``):
the error names the estimate, the limit and the option that raises it (exit 2).
"""

from __future__ import annotations

import math

from ..errors import ScenarioError

#: The default budget (GiB) of a run, a campaign or a sweep.
DEFAULT_MAX_MEMORY = 4.0
#: Bytes held per recorded value until timeseries.csv is written (8 in the recorder,
#: 8 in the series, 8 in the stacked table, 32 as a Python float in a row list; measured
#: 60: quickstart, 2e5 samples x 16 columns, max RSS 93 -> 281 MB), with a margin.
RUN_BYTES_PER_VALUE = 64
#: Bytes per FMU instance (its Python slave, buffers and plan; measured ~130 kB: 300
#: plant instances, max RSS 93 -> 134 MB), with a margin.
INSTANCE_BYTES = 256 * 1024
#: Bytes held per campaign sample or sweep point (its row as a dict, the CSV line and
#: the statistics' columns; a row has a few dozen fields).
ROW_BYTES = 8192
#: How to raise the budget, in every message.
RAISE = "raise it with --max-memory GIB or [experiment] max_memory"

_GIB = float(1 << 30)


def _refuse(src: str, key: str, what: str, need: float, limit: float) -> None:
    if not need <= limit * _GIB:
        shown = f"{need / _GIB:.3g} GiB" if math.isfinite(need) else "unbounded memory"
        raise ScenarioError(src, key, f"{what} within the memory budget of {limit:g} GiB "
                            f"({RAISE})", shown)


def check_run(src: str, key: str, samples: float, columns: int, limit: float,
              instances: int = 0) -> None:
    """A run of ``instances`` FMU instances recording ``samples`` rows of ``columns``
    values (time included); named ``fmus`` when the instances take the most."""
    recording = samples * columns * RUN_BYTES_PER_VALUE
    fmus = instances * INSTANCE_BYTES
    what = f"a recording ({samples:.3g} samples x {columns} columns)"
    if instances:
        what = f"{instances} FMU instances and {what}"
    _refuse(src, "fmus" if fmus > recording else key, what, recording + fmus, limit)


def check_rows(src: str, key: str, rows: float, what: str, limit: float) -> None:
    """A campaign of ``rows`` samples or a sweep of ``rows`` grid points."""
    _refuse(src, key, f"{rows:.3g} {what}", rows * ROW_BYTES, limit)
