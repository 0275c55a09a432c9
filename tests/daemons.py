"""Daemons a test starts (``dask scheduler``, ``dask worker``) never outlive the test run.

``start`` runs each in its own process group (its own session) and

- sets PR_SET_PDEATHSIG = SIGKILL on it (Linux ``prctl``, kept across ``exec``), so
  the kernel kills it when the test process dies in any way, SIGKILL included;
- registers its group with a watchdog process that kills every registered group
  when its pipe from the test process closes (at the test process's end, however
  it ends): that covers the daemon's own children (a nanny's worker process).

``stop`` ends a group (TERM, then KILL) and unregisters it.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
from typing import Any

PR_SET_PDEATHSIG = 1

#: The watchdog: reads "+PGID"/"-PGID" lines; at EOF kills the groups still registered.
WATCHDOG = """
import os, signal, sys
groups = set()
for line in sys.stdin:
    g = int(line)
    (groups.add if g > 0 else groups.discard)(abs(g))
for g in groups:
    try:
        os.killpg(g, signal.SIGKILL)
    except OSError:
        pass
"""

_WATCHDOG: list[subprocess.Popen] = []


#: prctl(2), looked up here: between fork and exec (preexec_fn) nothing is loaded
_PRCTL = ctypes.CDLL(None, use_errno=True).prctl if sys.platform.startswith("linux") else None


def _die_with_parent() -> None:
    """preexec_fn: the kernel sends SIGKILL to this process when its parent dies."""
    assert _PRCTL is not None
    if _PRCTL(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG)")


def _tell(line: str) -> None:
    if not _WATCHDOG or _WATCHDOG[0].poll() is not None:
        _WATCHDOG[:] = [subprocess.Popen([sys.executable, "-c", WATCHDOG],
                                         stdin=subprocess.PIPE, text=True,
                                         start_new_session=True)]
    stdin = _WATCHDOG[0].stdin
    assert stdin is not None
    stdin.write(line + "\n")
    stdin.flush()


def start(cmd: list[str], **kwargs: Any) -> subprocess.Popen:
    """``subprocess.Popen(cmd, **kwargs)`` in a new session, tied to this process's life."""
    if not sys.platform.startswith("linux"):
        raise RuntimeError("daemons.start needs Linux (prctl)")
    proc = subprocess.Popen(cmd, start_new_session=True, preexec_fn=_die_with_parent,
                            **kwargs)
    _tell(f"+{proc.pid}")
    return proc


def stop(proc: subprocess.Popen) -> None:
    """End the process group ``proc`` leads: TERM, then KILL after 10 s."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            kill(proc)
    kill(proc)  # what the leader left behind in its group
    _tell(f"-{proc.pid}")


def kill(proc: subprocess.Popen) -> None:
    """SIGKILL the whole process group ``proc`` leads (a crash, as a test wants one)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        pass
