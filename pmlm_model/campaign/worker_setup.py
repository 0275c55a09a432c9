"""Preload of the local cluster's worker processes: Ctrl-C is the client's to handle.

Ctrl-C sends SIGINT to the whole process group, the worker processes of a local
cluster included. The client stops the campaign cleanly (its finished samples are
written); a worker that died of the same signal meanwhile would only print a
traceback. So the workers ignore SIGINT and end when the client closes the cluster.
"""

from __future__ import annotations

import signal
import threading


def dask_setup(worker: object) -> None:
    """Called by dask.distributed in each worker process as it starts."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
