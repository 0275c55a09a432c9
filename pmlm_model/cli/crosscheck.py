"""``pmlm crosscheck``: the FMUs in the FMI Cross-Check layout, with their expected
outputs."""

from __future__ import annotations

import argparse

from ..cosim.errors import ScenarioError
from ..cosim.output.output_folder import OutputWriteError
from .common import (
    EXIT_FAIL,
    EXIT_OK,
    add_fmu_dir,
    add_force,
    bad_input,
    error,
    fmu_paths,
    own_file,
)


def _cmd_export(args: argparse.Namespace) -> int:
    from ..cosim.engine.progress import Ticks
    from ..verification.crosscheck import CrossCheckError, export_crosscheck
    from ..verification.verify import is_our_junit

    try:
        if args.verify and args.junit:
            args.junit = own_file(args.junit, "--junit", is_our_junit, "a JUnit report of "
                                  "pmlm verify", args.force)
        n_cases = 5 + (7 if args.fmi3 else 0)
        with Ticks(n_cases, "crosscheck: expected outputs", "model", args.quiet) as tick:
            dirs = export_crosscheck(args.dest, fmu_paths(args), args.scenario,
                                     force=args.force, fmi3=args.fmi3, tick=tick)
    except (ScenarioError, CrossCheckError) as exc:
        return bad_input(exc)
    except OutputWriteError as exc:
        error(exc)
        return EXIT_FAIL
    for d in dirs:
        print(d)
    if not args.verify:
        return EXIT_OK
    from ..verification.verify import render, verify

    with Ticks(len(dirs), "crosscheck: verify", "model", args.quiet) as tick:
        report = verify(args.dest, junit=args.junit, tick=tick)
    print(render(report), end="")
    return EXIT_OK if report.passed else EXIT_FAIL


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("crosscheck", aliases=["export-crosscheck"],
                       help="write the FMUs, inputs and expected outputs in the FMI Cross-Check "
                            "layout (DEST/fmus/2.0/cs/<platform>/pmlm-model/<version>/)")
    p.add_argument("dest", metavar="DEST", help="root of the cross-check tree")
    p.add_argument("--scenario", default="quickstart",
                   help="closed loop of the container FMU (stable at its fixed step; "
                        "default quickstart)")
    p.add_argument("--verify", action="store_true",
                   help="then run every exported FMU with fmpy against its expected outputs")
    p.add_argument("--junit", default=None, metavar="FILE",
                   help="with --verify: write JUnit XML")
    p.add_argument("--fmi3", action="store_true",
                   help="also the FMI 3.0 co-simulation and Model Exchange FMUs "
                        "(DEST/fmus/3.0/cs|me/x86_64-linux/...; needs pythonfmu3)")
    add_fmu_dir(p)
    add_force(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_export)
