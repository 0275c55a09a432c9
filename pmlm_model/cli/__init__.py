"""The ``pmlm`` command line: a thin layer over the library (no library module imports it).

Each command lives in a module of this package with a ``register(subparsers)``
function. Exit codes (cli/common.py): 0 passed, 1 a run stopped or a check failed,
2 bad input; 141 (128 + SIGPIPE, as a shell reports a tool that SIGPIPE ended) when the
reader of its output left (``pmlm list | head -1``), with nothing more printed.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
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
from .common import (
    EXIT_BAD_INPUT,
    EXIT_FAIL,
    EXIT_OK,
    EXIT_PIPE,
    GuardedStdout,
    StdoutFailed,
    bad_input,
    error,
    shown,
)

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


def _cwd_problem() -> str | None:
    """What is wrong with the current directory (removed, unreadable), or None: every
    command reads ./scenarios and writes relative paths."""
    try:
        os.getcwd()
        return None
    except OSError as exc:
        where = ""
        with contextlib.suppress(OSError):
            where = os.readlink("/proc/self/cwd").removesuffix(" (deleted)")
        where = where or os.environ.get("PWD", "")
        what = ("no longer exists" if exc.errno == errno.ENOENT
                else f"cannot be read ({exc.strerror})")
        return (f"the current directory {where + ' ' if where else ''}{what}; change to an "
                "existing folder and run again")


def _silence_stdout() -> None:
    """Send what is left of stdout to the null device, so that the interpreter's own
    flush at exit does not fail again (and print a traceback)."""
    with contextlib.suppress(OSError):
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    with contextlib.suppress(OSError):
        sys.stdout.flush()


def _stdout_error(exc: OSError) -> int:
    """The command's output cannot be written. A closed pipe (the reader left): nothing
    more, 141 as a shell reports a tool that SIGPIPE ended; else (a full disk) one line
    on stderr naming the output, exit 1."""
    where = ""
    with contextlib.suppress(OSError):
        where = f" ({os.readlink('/proc/self/fd/1')})"
    _silence_stdout()
    if isinstance(exc, BrokenPipeError):
        return EXIT_PIPE
    error(f"cannot write the output to stdout{where}: {exc.strerror or exc}")
    return EXIT_FAIL


def _too_long(exc: OSError) -> int:
    """A path the user gave (or one made from it) longer than the system allows."""
    from ..cosim.folder import shorten, system_limits

    path = exc.filename or ""
    name_max, path_max = system_limits(path or ".")
    shown_path = f"{shorten(shown(path))} ({len(os.fsencode(path))} bytes)" if path else \
        "a path given"
    error(f"{shown_path}: {exc.strerror}: the system allows {name_max} bytes per name and "
          f"{path_max - 1} per path")
    return EXIT_BAD_INPUT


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
    cwd = _cwd_problem()
    if cwd is not None:
        error(cwd)
        return EXIT_BAD_INPUT
    global _EXIT_AT_ONCE
    _EXIT_AT_ONCE = exiting
    REQUESTED.clear()
    handlers = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            handlers[sig] = signal.signal(sig, _on_signal)
    except ValueError:  # not the main thread: leave the signals alone
        handlers = {}
    stdout = sys.stdout
    sys.stdout = GuardedStdout(stdout)  # type: ignore[assignment]
    try:
        code = int(args.func(args))
        sys.stdout.flush()  # a full or closed stdout fails here, not at the exit
        return code
    except ScenarioError as exc:
        return bad_input(exc)
    except KeyboardInterrupt:
        error("interrupted")
        return 130
    except StdoutFailed as exc:
        return _stdout_error(exc.error)
    except OSError as exc:
        if exc.errno == errno.ENAMETOOLONG:
            return _too_long(exc)
        return _unexpected(exc, args.debug)
    except Exception as exc:  # noqa: BLE001 - the last line of defence
        return _unexpected(exc, args.debug)
    finally:
        sys.stdout = stdout
        for sig, old in handlers.items():
            signal.signal(sig, signal.SIG_IGN if exiting else old)


def _unexpected(exc: Exception, debug: bool) -> int:
    """One line for an error pmlm did not expect (exit 1); ``--debug``: the traceback."""
    if debug:
        raise exc
    from ..cosim.unpacked import UnpackError
    from ..fmus.builder import BuildError

    if isinstance(exc, (BuildError, UnpackError)):  # said clearly where they arise
        error(exc)
        return EXIT_FAIL
    error(f"unexpected {type(exc).__name__}: {exc} (pmlm --debug ... shows the traceback)")
    return EXIT_FAIL


def console() -> None:
    """The ``pmlm`` command (console script and ``python -m pmlm_model.cli``). Text the
    terminal's encoding cannot show (a scenario's non-ASCII description under
    PYTHONIOENCODING=ascii) is written escaped (``\\u0394``), as Python writes stderr."""
    reconfigure = getattr(sys.stdout, "reconfigure", None)
    if reconfigure is not None:
        reconfigure(errors="backslashreplace")
    sys.exit(main(exiting=True))


__all__ = ["EXIT_BAD_INPUT", "EXIT_FAIL", "EXIT_OK", "EXIT_PIPE", "console", "main",
           "make_parser"]
