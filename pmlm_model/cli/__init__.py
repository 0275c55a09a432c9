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
import textwrap
from collections.abc import Sequence

from . import (
    build,
    campaign,
    container,
    crosscheck,
    export,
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
    StdoutError,
    bad_input,
    error,
    shown,
    to_stderr,
)

#: The command modules (each registers its commands).
COMMANDS = (run, scenarios, build, verify, crosscheck, report, guarantee, interop, container,
            campaign, export)

#: ``pmlm --help``'s commands, grouped by what a user does (README.md has the same groups).
GROUPS = (
    ("run and check", ("list", "scenario", "run", "check", "reference", "compare",
                       "guarantee", "stability")),
    ("build and export FMUs", ("build", "export-ssp", "container", "interop",
                               "export-controller")),
    ("verify in CI", ("verify", "crosscheck")),
    ("campaigns and sweeps", ("campaign", "sweep")),
    ("project maintenance (rewrite this repository's docs)", ("report", "campaign-report")),
)


def _grouped(sub: argparse._SubParsersAction) -> str:
    """The epilog of ``pmlm --help``: each group's commands with their one-line help."""
    shown = {a.dest: (a.metavar or a.dest, a.help or "") for a in sub._choices_actions}
    lines = []
    for title, names in GROUPS:
        lines.append(f"{title}:")
        for name in names:
            label, text = shown[name]
            wrapped = textwrap.wrap(text, 79 - 22, break_on_hyphens=False)
            if len(label) > 18:
                lines.append(f"  {label}")
            else:
                lines.append(f"  {label:<18}  {wrapped.pop(0) if wrapped else ''}")
            lines += [" " * 22 + more for more in wrapped]
        lines.append("")
    return "\n".join([*lines, "pmlm COMMAND --help: the options of a command."])


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pmlm", usage="pmlm [-h] [--debug] COMMAND ...",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Robust bounded control of a permanent magnet linear motor (Zhen et al.,\n"
                    "IEEE Access 2022) as FMI 2.0 and 3.0 FMUs, co-simulation and Model\n"
                    "Exchange, with a co-simulation master and a monolithic reference.\n\n"
                    "Exit codes: 0 passed, 1 a run stopped or a check failed, 2 bad input,\n"
                    "141 the reader of the output left (a closed pipe).")
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an unexpected error")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", prog="pmlm",
                                help=argparse.SUPPRESS)
    for module in COMMANDS:
        module.register(sub)
    parser.epilog = _grouped(sub)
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
    from ..cosim.engine.interrupt import REQUESTED

    if REQUESTED.is_set():
        if not _EXIT_AT_ONCE:
            raise KeyboardInterrupt
        try:
            sys.stdout.flush()
            to_stderr("pmlm: error: interrupted")
        finally:
            os._exit(130)
    REQUESTED.set()
    to_stderr(f"pmlm: {signal.Signals(signum).name}: stopping after the current step "
              "(again to stop now)")


def _empty_value(parser: argparse.ArgumentParser,
                 args: argparse.Namespace) -> tuple[str, str] | None:
    """The first option or argument of the command given as an empty (or blank) string:
    (its name as the user typed it, the value); ``--out ''`` would otherwise mean the
    default folder."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            chosen = action.choices.get(getattr(args, action.dest, None) or "")
            found = None if chosen is None else _empty_value(chosen, args)
            if found is not None:
                return found
            continue
        value = getattr(args, action.dest, None)
        values = value if isinstance(value, list) else [value]
        blank = next((v for v in values if isinstance(v, str) and not v.strip()), None)
        if blank is not None:
            return (action.option_strings[-1] if action.option_strings else
                    action.metavar or action.dest), blank
    return None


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
    with contextlib.suppress(OSError, AttributeError, ValueError):
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    with contextlib.suppress(OSError, StdoutError):
        sys.stdout.flush()


def _stdout_error(exc: OSError) -> int:
    """The command's output cannot be written. A closed pipe (the reader left): nothing
    more, 141 as a shell reports a tool that SIGPIPE ended; else (a full disk) one line
    on stderr naming the output, exit 1."""
    where = ""
    if not isinstance(getattr(sys.stdout, "stream", None), _ClosedStdout):
        with contextlib.suppress(OSError):
            where = f" ({os.readlink('/proc/self/fd/1')})"
    _silence_stdout()
    if isinstance(exc, BrokenPipeError):
        return EXIT_PIPE
    error(f"cannot write the output to stdout{where}: {exc.strerror or exc}")
    return EXIT_FAIL


def _too_long(exc: OSError) -> int:
    """A path the user gave (or one made from it) longer than the system allows."""
    from ..cosim.output.output_folder import shorten, system_limits

    path = exc.filename or ""
    name_max, path_max = system_limits(path or ".")
    shown_path = (f"{shorten(shown(path))} ({len(os.fsencode(path))} bytes)" if path
                  else "a path given")
    error(f"{shown_path}: {exc.strerror}: the system allows {name_max} bytes per name and "
          f"{path_max - 1} per path")
    return EXIT_BAD_INPUT


def main(argv: Sequence[str] | None = None, *, exiting: bool = False) -> int:
    """Run one command; never a traceback for input a user gave (``--debug`` shows one
    for an unexpected error). ``exiting``: the process exits with the returned code, so
    SIGINT/SIGTERM are ignored from the end of the command on (a late second signal can
    then neither kill it nor change the code) instead of handed back to the caller."""
    from ..cosim.engine.interrupt import REQUESTED
    from ..cosim.errors import OptionError, ScenarioError

    parser = make_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or argparse's own usage error (exit 2)
        return int(exc.code or 0) if not isinstance(exc.code, str) else EXIT_BAD_INPUT
    empty = _empty_value(parser, args)
    if empty is not None:
        return bad_input(OptionError(empty[0], "a value, not an empty "
                                       "string", empty[1]))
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
    except StdoutError as exc:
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
    from ..cosim.fmi.unpacked import UnpackError
    from ..fmus.builder import BuildError
    from ..fmus.cache import CacheWriteError, UntrustedFolderError

    if isinstance(exc, UntrustedFolderError):  # a folder others could write: not used
        return bad_input(exc)
    if isinstance(exc, (BuildError, CacheWriteError, UnpackError)):  # said where they arise
        error(exc)
        return EXIT_FAIL
    error(f"unexpected {type(exc).__name__}: {exc} (pmlm --debug ... shows the traceback)")
    return EXIT_FAIL


class _ClosedStdout:
    """sys.stdout when the process started with its stdout closed (``pmlm list >&-``):
    writing fails as writing to a closed descriptor does (EBADF), so the command ends
    with one line and exit 1, as for a full stdout."""

    def write(self, text: str) -> int:
        raise OSError(errno.EBADF, os.strerror(errno.EBADF))

    def flush(self) -> None:
        return None


def _standard_streams() -> None:
    """Descriptors 0-2 that the process started without are opened on the null device
    (as git does), so that no file pmlm opens (a lock, a result) becomes its stdout or
    stderr, nor that of a process it starts; a missing stdout then fails on its first
    write (_ClosedStdout), a missing stderr takes the messages to the null device. Text
    the terminal's encoding cannot show (non-ASCII under PYTHONIOENCODING=ascii) is
    written escaped (``\\u0394``), as Python writes stderr."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            null = os.open(os.devnull, os.O_RDWR)
            if null != fd:
                os.dup2(null, fd)
                os.close(null)
            if fd == 1:
                sys.stdout = _ClosedStdout()  # type: ignore[assignment]
            elif fd == 2:
                sys.stderr = open(fd, "w", errors="backslashreplace",  # noqa: SIM115
                                  closefd=False)
    reconfigure = getattr(sys.stdout, "reconfigure", None)
    if reconfigure is not None:
        reconfigure(errors="backslashreplace")


def console() -> None:
    """The ``pmlm`` command (console script and ``python -m pmlm_model.cli``)."""
    _standard_streams()
    sys.exit(main(exiting=True))


__all__ = ["EXIT_BAD_INPUT", "EXIT_FAIL", "EXIT_OK", "EXIT_PIPE", "console", "main",
           "make_parser"]
