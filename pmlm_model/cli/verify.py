"""``pmlm verify``: FMUs against their expected outputs by the FMI Cross-Check rules (fmpy)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..cosim.errors import ScenarioError
from .common import EXIT_FAIL, EXIT_OK, add_force, bad_input, own_file

#: The messages of verify() name this command's options.
OPTIONS = {"expected": "--expected", "inputs": "--in", "opt": "--opt"}


def _cmd_verify(args: argparse.Namespace) -> int:
    from ..cosim.engine.progress import Ticks
    from ..verification.verify import VerifyError, find_models, is_our_junit, render, verify

    if args.junit:
        try:
            args.junit = own_file(args.junit, "--junit", is_our_junit, "a JUnit report of "
                                  "pmlm verify", args.force)
        except ScenarioError as exc:
            return bad_input(exc)
    path = Path(args.path)
    total = len(find_models(path)) if path.is_dir() else 1
    try:
        with Ticks(total, "verify", "model", args.quiet) as tick:
            report = verify(args.path, expected=args.expected, inputs=args.inputs, opt=args.opt,
                            junit=args.junit, option_names=OPTIONS, tick=tick)
    except VerifyError as exc:
        return bad_input(exc)
    print(render(report), end="")
    return EXIT_OK if report.passed else EXIT_FAIL


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("verify",
                       help="simulate FMUs with fmpy and compare with their expected outputs "
                            "(fmpy validate_result); exit 1 if one leaves the band")
    p.add_argument("path", metavar="PATH",
                   help="an FMU, a cross-check model folder (<Model>/<Model>.fmu ...) or a "
                        "tree of them")
    p.add_argument("--expected", default=None, metavar="FILE",
                   help="expected outputs CSV (default <FMU>_ref.csv)")
    p.add_argument("--ref", dest="expected", help=argparse.SUPPRESS)  # the old name
    p.add_argument("--in", dest="inputs", default=None,
                   help="input CSV (default <FMU>_in.csv if it exists)")
    p.add_argument("--opt", default=None,
                   help="options file (default <FMU>_ref.opt; else the expected outputs' "
                        "time grid)")
    p.add_argument("--junit", default=None, metavar="FILE", help="write JUnit XML")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_force(p)
    p.set_defaults(func=_cmd_verify)
