"""What every ``pmlm`` command shares: exit codes, scenario arguments, FMU folders.

Exit codes, the same for every command: 0 every check passed; 1 a run started and
stopped early, or a check failed; 2 bad input, found before anything ran.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from ..cosim.algorithms.registry import ALGORITHM_NAMES, check_experiment, check_name
from ..cosim.errors import OptionError
from ..cosim.output.output_folder import (
    DEEPEST_FILE,
    TEMP_NAME_EXTRA,
    OutputFolder,
    file_name,
    length_problem,
)
from ..cosim.scenario.memory_budget import DEFAULT_MAX_MEMORY
from ..cosim.scenario.scenario_file import Scenario, load_scenario, resolve_scenario

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT = 0, 1, 2
#: The reader of the output left (a closed pipe): 128 + SIGPIPE, as a shell reports a
#: tool that SIGPIPE ended.
EXIT_PIPE = 141


class StdoutError(Exception):
    """Writing the command's output to stdout failed (a closed pipe, a full disk): the
    OSError is ``.error``. Not an OSError, so that no handler of a file's errors takes it
    for one of its own."""

    def __init__(self, error: OSError) -> None:
        super().__init__(str(error))
        self.error = error


class GuardedStdout:
    """sys.stdout while a command runs: the stream itself, except that an OSError from
    writing it is a StdoutError (main() tells the reader that left from a full disk)."""

    def __init__(self, stream: object) -> None:
        self.stream = stream

    def write(self, text: str) -> int:
        try:
            return self.stream.write(text)  # type: ignore[attr-defined]
        except OSError as exc:
            raise StdoutError(exc) from None

    def flush(self) -> None:
        try:
            self.stream.flush()  # type: ignore[attr-defined]
        except OSError as exc:
            raise StdoutError(exc) from None

    def write_bytes(self, data: bytes) -> None:
        """``data`` as it is (no encoding), through the stream's buffer if it has one."""
        buffer = getattr(self.stream, "buffer", None)
        if buffer is None:  # a text-only stream (a test's capture)
            self.write(data.decode("utf-8"))
            return
        self.flush()
        try:
            buffer.write(data)
            buffer.flush()
        except OSError as exc:
            raise StdoutError(exc) from None

    def __getattr__(self, name: str) -> object:
        return getattr(self.stream, name)


def shown(text: object) -> str:
    """``text`` for a terminal: control characters (from a file name or a scenario, say)
    escaped as Python writes them, never sent raw; line breaks kept."""
    return "".join(c if c.isprintable() or c == "\n" else repr(c)[1:-1] for c in str(text))


def to_stderr(line: str) -> None:
    """One line on stderr; nothing if stderr itself cannot be written (full, closed):
    there is no one to tell, and the command goes on to its exit code."""
    try:
        print(line, file=sys.stderr, flush=True)
    except (OSError, AttributeError):  # AttributeError: no stderr at all (None)
        pass


def error(message: object) -> None:
    """One line on stderr, as argparse prints its own errors."""
    to_stderr(f"pmlm: error: {shown(message)}")


def bad_input(exc: Exception) -> int:
    error(exc)
    return EXIT_BAD_INPUT


def warn(sc: Scenario) -> None:
    """The scenario's likely slips (Scenario.warnings), one line each on stderr."""
    for line in sc.warnings():
        to_stderr(shown(f"pmlm: warning: {sc.source}: {line}"))


def load_all(args: argparse.Namespace, overrides: bool = True) -> list[Scenario]:
    """Load and validate every scenario argument (ScenarioError propagates); warn of
    likely slips."""
    out = []
    for name in args.scenarios:
        sc = load_scenario(resolve_scenario(name))
        if overrides:
            sc = overridden(sc, args)
        check_experiment(sc.experiment, sc.source, sc.columns, len(sc.fmus))
        warn(sc)
        out.append(sc)
    return out


def overridden(sc: Scenario, args: argparse.Namespace) -> Scenario:
    """``sc`` with the command line's overrides (ScenarioError names the option)."""
    if args.algorithm is not None:
        check_name("command line", "--algorithm", args.algorithm)
    sc = sc.with_overrides(args.set, args.step, args.stop, args.algorithm, args.max_steps,
                           getattr(args, "max_memory", None), getattr(args, "fmus", None))
    given = (args.set, args.step, args.stop, args.algorithm, args.max_steps,
             getattr(args, "max_memory", None), getattr(args, "fmus", None))
    src = "command line" if any(v not in (None, []) for v in given) else sc.source
    check_experiment(sc.experiment, src, sc.columns, len(sc.fmus))
    return sc


def load_one(args: argparse.Namespace, overrides: bool = True) -> Scenario:
    args.scenarios = [args.scenario]
    return load_all(args, overrides)[0]


def out_dir(args: argparse.Namespace, name: str, n: int, suffix: str = "") -> Path:
    """``--out`` (``DIR/<scenario>`` for several scenarios), else ``results/<scenario>``."""
    if args.out:
        return Path(args.out) / file_name(name) if n > 1 else Path(args.out)
    return Path("results") / f"{file_name(name)}{suffix}"


#: What ``--force`` allows, in the help of every command that has it.
FORCE_HELP = ("replace an output folder (or file, or symlink) that is not pmlm output, as a "
              "whole; without it such a path is an error and nothing is changed")


def add_force(p: argparse.ArgumentParser) -> None:
    p.add_argument("--force", action="store_true", help=FORCE_HELP)


def claim_folders(stack: contextlib.ExitStack, targets: Sequence[tuple[str, Path]],
                  option: str, force: bool) -> list[OutputFolder]:
    """Lock and check the output folder of each (scenario source, folder) before anything
    runs: two scenarios that would write one folder are refused (ScenarioError), so are a
    folder another pmlm process is writing and one that is not pmlm output (output_folder.py).
    The locks are released when ``stack`` closes."""
    seen: dict[str, str] = {}
    for source, target in targets:
        key = os.path.normcase(str(Path(target).parent.resolve() / Path(target).name))
        if key in seen:
            raise OptionError("SCENARIO", "scenarios that write distinct "
                                "folders (nothing ran; run them one at a time, each with its "
                                "own --out)", f"{seen[key]} and {source} both write {target}")
        seen[key] = source
    folders = []
    for _, target in targets:
        folders.append(stack.enter_context(OutputFolder(target, option, force)))
    return folders


def writable_dir(path: str | Path, option: str) -> Path:
    """Create ``path`` if needed and prove a file can be written there (ScenarioError)."""
    p = Path(path)
    too_long = length_problem(p, extra_path=DEEPEST_FILE)
    if too_long is not None:
        raise OptionError(option, too_long)
    try:
        if p.exists() and not p.is_dir():
            raise OptionError(option, "a folder", f"{p} is a file")
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=p, prefix=".pmlm-write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OptionError(option, "a writable folder",
                            f"{p}: {exc.strerror or exc}") from None
    return p


def writable_file(path: str | Path, option: str) -> Path:
    """The parent folder of ``path`` is writable and ``path`` is not a folder."""
    p = Path(path)
    too_long = length_problem(p, TEMP_NAME_EXTRA)  # written beside as .<name>.XXXXXXXX
    if too_long is not None:
        raise OptionError(option, too_long)
    if p.is_dir():
        raise OptionError(option, "a file name", f"{p} is a folder")
    writable_dir(p.parent if str(p.parent) else Path("."), option)
    return p


def own_file(path: str | Path, option: str, ours: Callable[[Path], bool], what: str,
             force: bool) -> Path:
    """``path`` for a single output file: new, or an existing file that ``ours`` recognises
    as ``what`` written by pmlm, or anything but a folder with ``--force``. Anything else
    in the way is bad input and stays as it is."""
    p = writable_file(path, option)
    if force or not (p.exists() or p.is_symlink()):
        return p
    try:
        mine = not p.is_symlink() and p.is_file() and ours(p)
    except (OSError, ValueError):
        mine = False
    if not mine:
        raise OptionError(option, f"a new file or {what} written by pmlm",
                            f"{p} exists and is not {what} written by pmlm; it is left as "
                            "it is (--force replaces it)")
    return p


def fmu_paths(args: argparse.Namespace, kind: str | None = None) -> dict[str, Path]:
    """The FMUs of ``kind`` (default: ``--fmus``, else python) in ``--fmu-dir`` if given,
    else in the user cache, built where missing or stale (fmus.kinds.ensure_kind).
    OptionError naming the option for a folder that cannot hold them, a file there that is
    not ours or of the other kind, and no C compiler; a failing build in the cache
    propagates (BuildError: exit 1)."""
    from ..fmus.builder import BuildError
    from ..fmus.compiled import CompilerMissingError
    from ..fmus.kinds import DEFAULT_KIND, ensure_kind, kind_of

    kind = kind or getattr(args, "fmus", None) or DEFAULT_KIND
    folder = getattr(args, "fmu_dir", None)
    if folder:
        too_long = length_problem(folder, extra_path=DEEPEST_FILE)
        if too_long is not None:
            raise OptionError("--fmu-dir", too_long)
    try:
        if folder:
            Path(folder).mkdir(parents=True, exist_ok=True)
        paths = ensure_kind(kind, folder)
    except FileExistsError:
        raise OptionError("--fmu-dir", "a folder of buildable FMUs",
                          f"{folder}, which is not a folder") from None
    except CompilerMissingError as exc:
        raise OptionError(f"--fmus {kind}", f"a C compiler to build the compiled FMUs "
                          f"({exc})") from None
    except (BuildError, OSError) as exc:
        if not folder:
            raise
        raise OptionError("--fmu-dir", f"a folder of buildable {kind} FMUs",
                          str(exc)) from None
    if folder and getattr(args, "fmus", None) == "python" and kind_of(paths) != "python":
        # without --fmus, compiled FMUs found there are run as they are (ensure_fmus)
        raise OptionError("--fmu-dir", "the Python FMUs --fmus python asks for",
                          f"{folder}, which holds compiled FMUs (never rebuilt over)")
    return paths


def fmus_of(args: argparse.Namespace, scenarios: Sequence[Scenario]
            ) -> dict[str, dict[str, Path]]:
    """The FMUs of each kind the ``scenarios`` run (``experiment.fmus``, ``--fmus``
    applied), by kind (fmu_paths); one ``--fmu-dir`` holds one kind only."""
    kinds = sorted({sc.experiment.fmus for sc in scenarios})
    if getattr(args, "fmu_dir", None) and len(kinds) > 1:
        raise OptionError("--fmu-dir", "one kind of FMUs for every scenario (give --fmus)",
                          f"scenarios of the kinds {' and '.join(kinds)}")
    return {k: fmu_paths(args, k) for k in kinds}


def add_fmu_dir(p: argparse.ArgumentParser) -> None:
    """``--fmu-dir DIR`` and ``--fmus python|native`` (fmu_paths reads both)."""
    from ..fmus.kinds import FMU_KINDS

    p.add_argument("--fmu-dir", default=None,
                   help="where the FMUs are (those of --fmus built there if missing or stale)")
    p.add_argument("--fmus", choices=FMU_KINDS, default=None,
                   help="python: the models in Python (pythonfmu); native: compiled to C, no "
                        "Python inside (pmlm build --native); the same numbers (default: the "
                        "scenario's [experiment] fmus, else python)")


def add_overrides(p: argparse.ArgumentParser) -> None:
    p.add_argument("--step", type=float, default=None, help="communication step (s)")
    p.add_argument("--stop", type=float, default=None, help="stop time (s)")
    p.add_argument("--algorithm", default=None,
                   help=f"{', '.join(ALGORITHM_NAMES)} (default: the scenario's)")
    p.add_argument("--set", action="append", default=[], metavar="FMU.PARAM=VALUE",
                   help="override an FMU parameter (repeatable)")
    p.add_argument("--max-steps", type=int, default=None,
                   help="limit on the macro steps (default 10000000)")
    p.add_argument("--max-memory", type=float, default=None, metavar="GIB",
                   help="memory budget of the recording, a campaign's samples or a "
                        f"sweep's points (GiB, default {DEFAULT_MAX_MEMORY:g})")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
