"""``pmlm build``: the FMUs from fmu_src/ (default FMI 2.0 co-simulation)."""

from __future__ import annotations

import argparse

from ..cosim.errors import OptionError, ScenarioError
from .common import EXIT_FAIL, EXIT_OK, bad_input, error, to_stderr, writable_dir

#: --fmi's values -> the builder's FMI versions
_FMI = {"2": "2.0", "3": "3.0"}


def _cmd_build(args: argparse.Namespace) -> int:
    from ..fmus.builder import FMU_NAMES, BuildError, ForeignFmuError, build_fmus

    fmi = _FMI[args.fmi]
    try:
        unknown = [n for n in args.names if n not in FMU_NAMES]
        if unknown:
            raise OptionError("NAMES", f"FMU names ({', '.join(FMU_NAMES)})",
                                " ".join(unknown))
        if args.no_execution_tool and args.native:
            raise OptionError("--no-execution-tool", "--native without it (the compiled "
                              'FMUs have needsExecutionTool="false")', "--no-execution-tool")
        if args.no_execution_tool and (fmi, args.interface) != ("2.0", "cs"):
            raise OptionError("--no-execution-tool",
                                "--no-execution-tool with --fmi 2 --interface cs only",
                                f"--fmi {args.fmi} --interface {args.interface}")
        if args.dest:
            writable_dir(args.dest, "--dest")
    except ScenarioError as exc:
        return bad_input(exc)
    if args.native:
        return _build_native(args)
    try:
        paths = build_fmus(args.names or None, dest=args.dest,
                           needs_execution_tool=not args.no_execution_tool, fmi=fmi,
                           interface=args.interface)
    except ForeignFmuError as exc:  # bad input: a user's file in the way, nothing built
        return bad_input(exc)
    except BuildError as exc:
        error(exc)
        return EXIT_FAIL
    for p in paths:
        print(p)
    return EXIT_OK


def _build_native(args: argparse.Namespace) -> int:
    """The compiled FMUs of --fmi and --interface (no Python inside;
    pmlm_model.fmus.compiled)."""
    from ..fmus.builder import BuildError, ForeignFmuError
    from ..fmus.compiled import build_native_fmus, missing_platforms

    try:
        paths = build_native_fmus(args.names or None, dest=args.dest, fmi=_FMI[args.fmi],
                                  interface=args.interface)
    except ForeignFmuError as exc:
        return bad_input(exc)
    except BuildError as exc:  # also no C compiler
        error(exc)
        return EXIT_FAIL
    for p in paths:
        print(p)
    for platform in missing_platforms():
        to_stderr(f"pmlm: note: no binaries/{platform.fmi2} in these FMUs: that binary is "
                  f"built with zig cc -target {platform.zig_target} (pip install ziglang)")
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("build", help="build the FMUs (default: into the per-user cache)")
    p.add_argument("names", nargs="*", help="FMU names (default: all)")
    p.add_argument("--dest", default=None,
                   help="output folder (default: the per-user cache, "
                        "~/.cache/pmlm-model/fmus/<digest>/ on Linux, the variants other "
                        "than FMI 2.0 co-simulation in its fmi<2|3>/<cs|me>/)")
    p.add_argument("--no-execution-tool", action="store_true",
                   help='write needsExecutionTool="false" (for importers that refuse the '
                        "flag, e.g. PyFMI); the FMUs still need a Python 3.10+ on the "
                        "machine (docs/fmus.md); default folder: the cache's "
                        "no-execution-tool/ (FMI 2.0 co-simulation only)")
    p.add_argument("--fmi", choices=tuple(_FMI), default="2",
                   help="FMI version: 2 (default) or 3 (needs pythonfmu3)")
    p.add_argument("--interface", choices=("cs", "me"), default="cs",
                   help="cs: co-simulation (default; the FMU integrates itself), me: Model "
                        "Exchange (the importing tool's solver integrates the plant; "
                        "OpenModelica, Dymola, Simulink)")
    p.add_argument("--native", action="store_true",
                   help="compiled FMUs that need no Python (linux64 built with $CC, zig or "
                        "cc, win64 with zig; sources/ inside), of --fmi and --interface; "
                        "default folder: the cache's native/ (the variants other than FMI 2.0 "
                        "co-simulation in its fmi<2|3>/<cs|me>/); run them with pmlm run "
                        "--fmus native")
    p.set_defaults(func=_cmd_build)
