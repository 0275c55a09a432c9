"""``pmlm build``: the FMUs from fmu_src/."""

from __future__ import annotations

import argparse

from ..cosim.errors import ScenarioError
from .common import EXIT_FAIL, EXIT_OK, bad_input, error, writable_dir


def _cmd_build(args: argparse.Namespace) -> int:
    from ..fmus.builder import FMU_NAMES, BuildError, ForeignFmuError, build_fmus

    try:
        unknown = [n for n in args.names if n not in FMU_NAMES]
        if unknown:
            raise ScenarioError("command line", "NAMES", f"FMU names ({', '.join(FMU_NAMES)})",
                                " ".join(unknown))
        if args.dest:
            writable_dir(args.dest, "--dest")
    except ScenarioError as exc:
        return bad_input(exc)
    if args.native:
        return _build_native(args)
    if args.fmi == "3":
        return _build3(args)
    try:
        paths = build_fmus(args.names or None, dest=args.dest,
                           needs_execution_tool=not args.no_execution_tool)
    except ForeignFmuError as exc:  # bad input: a user's file in the way, nothing built
        return bad_input(exc)
    except BuildError as exc:
        error(exc)
        return EXIT_FAIL
    for p in paths:
        print(p)
    return EXIT_OK


def _build_native(args: argparse.Namespace) -> int:
    """The compiled FMI 2.0 co-simulation FMUs (no Python inside; pmlm_model.fmus.compiled)."""
    from ..fmus.builder import BuildError, ForeignFmuError
    from ..fmus.compiled import build_native_fmus

    for flag, given in (("--fmi 3", args.fmi == "3"),
                        ("--no-execution-tool", args.no_execution_tool)):
        if given:
            return bad_input(ScenarioError("command line", flag,
                                           f"no {flag} with --native (the compiled FMUs are "
                                           'FMI 2.0 with needsExecutionTool="false")'))
    try:
        paths = build_native_fmus(args.names or None, dest=args.dest)
    except ForeignFmuError as exc:
        return bad_input(exc)
    except BuildError as exc:  # also no C compiler
        error(exc)
        return EXIT_FAIL
    for p in paths:
        print(p)
    return EXIT_OK


def _build3(args: argparse.Namespace) -> int:
    """FMI 3.0: the Model Exchange and co-simulation variants, in <dest>/me and <dest>/cs."""
    from pathlib import Path

    from ..fmus.builder import BuildError, ForeignFmuError

    try:
        from ..fmus.builder3 import FMI3_KINDS, build_fmus3
    except ImportError as exc:  # pythonfmu3 missing
        error(f"FMI 3.0 needs pythonfmu3 (pip install 'pmlm-model[fmi3]'): {exc}")
        return EXIT_FAIL
    if args.no_execution_tool:
        return bad_input(ScenarioError("command line", "--no-execution-tool",
                                       "no --no-execution-tool with --fmi 3"))
    paths = []
    try:
        for kind in FMI3_KINDS:
            dest = Path(args.dest) / kind if args.dest else None
            paths += build_fmus3(kind, args.names or None, dest=dest)
    except ForeignFmuError as exc:
        return bad_input(exc)
    except BuildError as exc:
        error(exc)
        return EXIT_FAIL
    for p in paths:
        print(p)
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("build", help="build the FMUs (default: into the per-user cache)")
    p.add_argument("names", nargs="*", help="FMU names (default: all)")
    p.add_argument("--dest", default=None,
                   help="output folder (default: the per-user cache, "
                        "~/.cache/pmlm-model/fmus/<digest>/ on Linux)")
    p.add_argument("--no-execution-tool", action="store_true",
                   help='write needsExecutionTool="false" (for importers that refuse the '
                        "flag, e.g. PyFMI); the FMUs still need a Python 3.10+ on the "
                        "machine (docs/fmus.md); default folder: the cache's "
                        "no-execution-tool/")
    p.add_argument("--native", action="store_true",
                   help="compiled FMI 2.0 co-simulation FMUs that need no Python (built with "
                        "$CC or cc; sources/ inside); default folder: the cache's native/; "
                        "run them with pmlm run --fmu-dir DEST")
    p.add_argument("--fmi", choices=("2", "3"), default="2",
                   help="FMI version: 2 (default: the co-simulation FMUs) or 3 (the FMI 3.0 "
                        "Model Exchange and co-simulation variants, into DEST/me and DEST/cs; "
                        "needs pythonfmu3)")
    p.set_defaults(func=_cmd_build)
