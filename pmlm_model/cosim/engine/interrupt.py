"""A request to stop a running co-simulation cleanly (SIGINT, SIGTERM).

The CLI's signal handler sets ``REQUESTED``; the algorithms check it once per
macro step and stop as if an FMU had failed there, so the results up to that
point are kept and written. Nothing is interrupted inside an FMU call.
"""

from __future__ import annotations

import threading

from ..errors import FMUCallError, RunFailure

REQUESTED = threading.Event()


def stop_here(t: float) -> FMUCallError:
    """The error that ends a run at ``t`` because a stop was requested."""
    return FMUCallError(RunFailure("master", "run", t, "interrupted",
                                 "stopped by a signal (SIGINT/SIGTERM); results up to here "
                                 "are kept"))
