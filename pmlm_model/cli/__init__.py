"""The ``pmlm`` command line: a thin layer over the library (no library module imports it).

Each command lives in a module of this package with a ``register(subparsers)``
function. Exit codes (cli/common.py): 0 passed, 1 a run stopped or a check failed,
2 bad input.
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence

from . import (
    build,
    campaign,
    container,
    crosscheck,
    guarantee,
    interop,
    report,
    run,
    scenarios,
    verify,
)
from .common import EXIT_BAD_INPUT, EXIT_FAIL, EXIT_OK, bad_input, error

#: The command modules, in the order ``pmlm --help`` lists them.
COMMANDS = (run, scenarios, build, verify, crosscheck, report, guarantee, interop, container,
            campaign)


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pmlm",
        description="Robust bounded control of a permanent magnet linear motor (Zhen et al., "
                    "IEEE Access 2022) as FMI 2.0 co-simulation. Exit codes: 0 passed, 1 a run "
                    "stopped or a check failed, 2 bad input.")
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an unexpected error")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in COMMANDS:
        module.register(sub)
    return parser


#: the process ends with the command (the ``pmlm`` console script): a second signal
#: then exits at once instead of raising KeyboardInterrupt into whatever code runs
_EXIT_AT_ONCE = False


def _on_signal(signum: int, frame: object) -> None:
    """First SIGINT/SIGTERM: ask the running co-simulation to stop cleanly (its results
    are written); a second one: stop now. In the ``pmlm`` process "now" is ``os._exit``
    with 130: a KeyboardInterrupt could land inside an FMU's Python code or a ctypes
    callback, which swallow or print it. What is on disk stays whole: results are
    renamed into place whole, campaign rows are single appends."""
    from ..cosim.interrupt import REQUESTED

    if REQUESTED.is_set():
        if not _EXIT_AT_ONCE:
            raise KeyboardInterrupt
        import os

        try:
            sys.stdout.flush()
            print("pmlm: error: interrupted", file=sys.stderr, flush=True)
        finally:
            os._exit(130)
    REQUESTED.set()
    print(f"pmlm: {signal.Signals(signum).name}: stopping after the current step "
          "(again to stop now)", file=sys.stderr, flush=True)


def main(argv: Sequence[str] | None = None, *, exiting: bool = False) -> int:
    """Run one command; never a traceback for input a user gave (``--debug`` shows one
    for an unexpected error). ``exiting``: the process exits with the returned code, so
    SIGINT/SIGTERM are ignored from the end of the command on (a late second signal can
    then neither kill it nor change the code) instead of handed back to the caller."""
    from ..cosim.errors import ScenarioError
    from ..cosim.interrupt import REQUESTED

    try:
        args = make_parser().parse_args(argv)
    except SystemExit as exc:  # --help, or argparse's own usage error (exit 2)
        return int(exc.code or 0) if not isinstance(exc.code, str) else EXIT_BAD_INPUT
    global _EXIT_AT_ONCE
    _EXIT_AT_ONCE = exiting
    REQUESTED.clear()
    handlers = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            handlers[sig] = signal.signal(sig, _on_signal)
    except ValueError:  # not the main thread: leave the signals alone
        handlers = {}
    try:
        return int(args.func(args))
    except ScenarioError as exc:
        return bad_input(exc)
    except KeyboardInterrupt:
        error("interrupted")
        return 130
    except BrokenPipeError:  # `pmlm list | head`: the reader left; say nothing more
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_FAIL
    except Exception as exc:  # noqa: BLE001 - the last line of defence
        if args.debug:
            raise
        from ..cosim.unpacked import UnpackError
        from ..fmus.builder import BuildError
        from ..fmus.cache import CacheWriteError, UntrustedFolderError

        if isinstance(exc, UntrustedFolderError):  # a folder others could write: not used
            return bad_input(exc)
        if isinstance(exc, (BuildError, CacheWriteError, UnpackError)):  # said where they arise
            error(exc)
            return EXIT_FAIL
        error(f"unexpected {type(exc).__name__}: {exc} (pmlm --debug ... shows the traceback)")
        return EXIT_FAIL
    finally:
        for sig, old in handlers.items():
            signal.signal(sig, signal.SIG_IGN if exiting else old)


def console() -> None:
    """The ``pmlm`` command (console script and ``python -m pmlm_model.cli``)."""
    sys.exit(main(exiting=True))


__all__ = ["EXIT_BAD_INPUT", "EXIT_FAIL", "EXIT_OK", "console", "main", "make_parser"]
