"""``pmlm list`` and ``pmlm scenario show``: the scenarios a bare name reaches.

A name is looked up in ./scenarios of the current directory first, then among the
scenarios bundled with the package (pmlm_model.cosim.scenario.scenario_file.resolve_scenario).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..bundled import scenarios_dir
from ..cosim.algorithms.registry import check_experiment
from ..cosim.errors import ScenarioError
from ..cosim.scenario.bounded_read import read_text
from ..cosim.scenario.scenario_file import (
    available_scenarios,
    find_scenarios,
    load_scenario,
    resolve_scenario,
)
from .common import EXIT_OK, GuardedStdout, bad_input


def _cmd_list(args: argparse.Namespace) -> int:
    if args.dir is not None:
        folder = Path(args.dir)
        if not folder.is_dir():
            return bad_input(ScenarioError(str(folder), "--dir", "a folder of scenario files "
                                           "(*.toml)", "no such folder"))
        files = find_scenarios(folder)
    else:
        files = available_scenarios()
    width = max((len(f.stem) for f in files), default=10)
    local, bundled = Path("scenarios").resolve(), scenarios_dir()
    mark = args.dir is None and (bundled is None or bundled.resolve() != local)
    for f in files:
        # a file of ./scenarios outside the checkout: say so (it shadows a bundled name)
        where = f"  ({Path('scenarios') / f.name})" if mark and f.parent.resolve() == local else ""
        try:
            sc = load_scenario(f)
            check_experiment(sc.experiment, sc.source, sc.columns, len(sc.fmus))
            note = "  [known issue]" if sc.known_issue else ""
            first = sc.description.splitlines()[0] if sc.description else ""
            print(f"{f.stem:{width}s}  {first}{note}{where}")
        except ScenarioError as exc:
            print(f"{f.stem:{width}s}  INVALID: {exc}{where}")
    return EXIT_OK


def _cmd_show(args: argparse.Namespace) -> int:
    try:
        path = resolve_scenario(args.scenario)
        text = read_text(path, str(path))  # bounded, regular files only: never blocks
    except ScenarioError as exc:
        return bad_input(exc)
    # the file's own UTF-8 bytes, whatever the terminal's encoding (as cat does)
    out = sys.stdout if isinstance(sys.stdout, GuardedStdout) else GuardedStdout(sys.stdout)
    out.write_bytes(text.encode("utf-8"))
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("list", help="list the scenarios (./scenarios, then the bundled ones)")
    p.add_argument("--dir", default=None,
                   help="list this folder instead (default: ./scenarios and the bundled "
                        "scenarios)")
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser("scenario", help="show a scenario file (to copy and edit)")
    verbs = p.add_subparsers(dest="verb", required=True)
    show = verbs.add_parser("show", help="print a scenario file: pmlm scenario show quickstart "
                                         "> my.toml")
    show.add_argument("scenario", metavar="SCENARIO", help="scenario name or file")
    show.set_defaults(func=_cmd_show)
