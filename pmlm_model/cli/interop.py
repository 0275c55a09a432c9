"""``pmlm export-ssp`` and ``pmlm interop``: the scenario in other tools."""

from __future__ import annotations

import argparse
import math
import sys

from ..cosim.errors import ScenarioError
from .common import (
    EXIT_FAIL,
    EXIT_OK,
    add_fmu_dir,
    add_force,
    add_overrides,
    bad_input,
    file_name,
    fmu_paths,
    load_one,
    own_file,
    shown,
    writable_dir,
)


def _cmd_export_ssp(args: argparse.Namespace) -> int:
    from ..interop.ssp import cannot_run, export_ssp, is_our_ssp, standard_export_note

    try:
        sc = load_one(args)
        if why := cannot_run(sc, args.importer):
            return bad_input(ValueError(f"{sc.source}: --for {args.importer}: {why}"))
        args.output = own_file(args.output or f"{file_name(sc.name)}.ssp", "--output", is_our_ssp,
                               "an SSP archive", args.force)
        fmus = fmu_paths(args, sc.experiment.fmus)
    except ScenarioError as exc:
        return bad_input(exc)
    path = export_ssp(sc, fmus, args.output, unconnected_inputs=not args.connected_inputs_only,
                      importer=args.importer)
    n = sum(len(f.parameters) for f in sc.fmus.values())
    print(f"{path}: {len(sc.fmus)} components, {len(sc.connections)} connections, "
          f"{n} parameters, start {sc.experiment.start:g} s, stop {sc.experiment.stop:g} s, "
          f"step {sc.experiment.step:g} s; valid against fmpy's SSP 1.0 schemas")
    if args.importer == "ssp" and (note := standard_export_note(sc)):
        print(shown(f"note: {note}"))
    return EXIT_OK


def _importers(text: str) -> tuple[str, ...]:
    from ..interop.crossrun import IMPORTER_RUNS

    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in IMPORTER_RUNS]
    if bad or not names:
        raise argparse.ArgumentTypeError(
            f"expected a comma-separated list of {', '.join(IMPORTER_RUNS)}, got {text!r}")
    return names


def _cmd_interop(args: argparse.Namespace) -> int:
    """The table; exit 1 if a same-coupling (Jacobi) pair differs by more than --tol or an
    importer cannot run the scenario as our master does."""
    from ..interop.crossrun import format_table, interop

    try:
        sc = load_one(args)
        if args.keep:
            writable_dir(args.keep, "--keep")
        from ..cosim.engine.progress import Ticks

        with Ticks(2 + len(args.importers), f"{sc.name}: masters", "run", args.quiet) as tick:
            series, pairs = interop(sc, fmu_paths(args, sc.experiment.fmus), args.keep, tick,
                                    args.importers)
    except (ScenarioError, ValueError) as exc:
        return bad_input(exc)
    print(format_table(sc, series, pairs))
    jacobi = [d for a, b, d, _ in pairs if "gauss-seidel" not in a + b and math.isfinite(d)]
    cannot = [s.master for s in series if s.cannot]
    if cannot:
        print(shown(f"pmlm: error: {sc.name}: {', '.join(cannot)} cannot run it as our master "
                    "does (see 'not run' above)"), file=sys.stderr)
    return EXIT_FAIL if cannot or any(d > args.tol for d in jacobi) else EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    from ..interop.ssp import IMPORTERS

    p = sub.add_parser("export-ssp", help="write the scenario as an SSP 1.0 archive")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("-o", "--output", default=None,
                   help="archive (default <scenario>.ssp in the current folder)")
    p.add_argument("--for", dest="importer", default="ssp", choices=list(IMPORTERS),
                   help="write what that importer reads (default: SSP 1.0 as the standard "
                   "says); refused, exit 2, if the scenario sets what it cannot")
    p.add_argument("--connected-inputs-only", action="store_true",
                   help="no connectors for undriven inputs (implied by --for fmpy)")
    add_fmu_dir(p)
    add_overrides(p)
    add_force(p)
    p.set_defaults(func=_cmd_export_ssp)

    p = sub.add_parser("interop",
                       help="our master vs libcosim, fmpy.ssp and ecos: max |dy| per pair")
    p.add_argument("scenario", metavar="SCENARIO")
    runs = tuple(n for n in IMPORTERS if n != "ssp")
    p.add_argument("--importers", type=_importers, default=runs, metavar="LIST",
                   help=f"which SSP importers to run (default {','.join(runs)})")
    p.add_argument("--tol", type=float, default=1e-9,
                   help="exit 1 if a same-coupling (Jacobi) pair differs by more (m)")
    p.add_argument("--keep", default=None, metavar="DIR", help="keep the exported .ssp files")
    add_fmu_dir(p)
    add_overrides(p)
    p.set_defaults(func=_cmd_interop)
