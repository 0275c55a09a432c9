"""``pmlm guarantee``: the paper's bounds (eq 26-43) for a scenario beside a run's error.

The first line is the verdict (docs/design.md, "The verdict"): HOLDS (exit 0), VACUOUS or
ASSUMPTION FAILS (exit 1); bad input exits 2.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..cosim.errors import ScenarioError
from ..cosim.output.output_folder import replace_file
from .common import (
    EXIT_FAIL,
    EXIT_OK,
    add_fmu_dir,
    add_force,
    add_overrides,
    bad_input,
    error,
    file_name,
    fmu_paths,
    load_one,
    own_file,
)


def _is_guarantee_json(path: Path) -> bool:
    """A file ``pmlm guarantee --json`` wrote: its verdict, table and scenario keys."""
    if path.stat().st_size > 10_000_000:
        return False
    data = json.loads(path.read_text(encoding="utf-8"))
    return isinstance(data, dict) and {"verdict", "guarantee", "scenario"} <= data.keys()


def _cmd_guarantee(args: argparse.Namespace) -> int:
    from ..cosim.run.master import run_scenario
    from ..cosim.run.reference_run import run_reference
    from ..verification.guarantee import check_applicable, guarantee_report

    try:
        sc = load_one(args)
        check_applicable(sc)
        out = own_file(Path(args.json) if args.json else
                       Path("results") / f"{file_name(sc.name)}-guarantee.json", "--json",
                       _is_guarantee_json, "a guarantee report", args.force)
        if args.cosimulation:
            result = run_scenario(sc, fmu_paths(args, sc.experiment.fmus),
                                  progress=not args.quiet)
        else:
            result = run_reference(sc, progress=not args.quiet)
    except ScenarioError as exc:
        return bad_input(exc)
    table, data = guarantee_report(sc, result)
    if args.cosimulation:  # which FMUs the measured error ran on
        data["fmus"] = result.extra["fmus"]
    print(table, end="" if table.endswith("\n") else "\n")
    try:
        replace_file(out, (json.dumps(data, indent=2, allow_nan=False) + "\n").encode())
    except OSError as exc:
        error(f"{out}: {exc.strerror or exc}")
        return EXIT_FAIL
    print(f"-> {out}")
    return EXIT_OK if data["verdict"]["holds"] else EXIT_FAIL


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("guarantee", help="the paper's uniform (ultimate) bound, eq (26)-(43), "
                                         "beside the measured tracking error: holds, "
                                         "vacuous or an assumption fails (exit 0/1/1)")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("--json", default=None, metavar="FILE",
                   help="write the numbers here (default results/<scenario>-guarantee.json)")
    p.add_argument("--cosimulation", action="store_true",
                   help="measure on the co-simulation (default: the monolithic reference)")
    add_fmu_dir(p)
    add_overrides(p)
    add_force(p)
    p.set_defaults(func=_cmd_guarantee)
