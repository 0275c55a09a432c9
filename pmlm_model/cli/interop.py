"""``pmlm export-ssp`` and ``pmlm interop``: the scenario in other tools."""

from __future__ import annotations

import argparse
import math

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
    writable_dir,
)


def _cmd_export_ssp(args: argparse.Namespace) -> int:
    from ..interop.ssp import export_ssp, is_our_ssp

    try:
        sc = load_one(args)
        args.output = own_file(args.output or f"{file_name(sc.name)}.ssp", "--output", is_our_ssp,
                               "an SSP archive", args.force)
        fmus = fmu_paths(args)
    except ScenarioError as exc:
        return bad_input(exc)
    path = export_ssp(sc, fmus, args.output, unconnected_inputs=not args.connected_inputs_only)
    n = sum(len(f.parameters) for f in sc.fmus.values())
    print(f"{path}: {len(sc.fmus)} components, {len(sc.connections)} connections, "
          f"{n} parameters, start {sc.experiment.start:g} s, stop {sc.experiment.stop:g} s, "
          f"step {sc.experiment.step:g} s; valid against fmpy's SSP 1.0 schemas")
    return EXIT_OK


def _cmd_interop(args: argparse.Namespace) -> int:
    """The table; exit 1 if a same-coupling (Jacobi) pair differs by more than --tol."""
    from ..interop.crossrun import format_table, interop

    try:
        sc = load_one(args)
        if args.keep:
            writable_dir(args.keep, "--keep")
        from ..cosim.progress import Ticks

        with Ticks(4, f"{sc.name}: masters", "run", args.quiet) as tick:
            series, pairs = interop(sc, fmu_paths(args), args.keep, tick)
    except (ScenarioError, ValueError) as exc:
        return bad_input(exc)
    print(format_table(sc, series, pairs))
    jacobi = [d for a, b, d, _ in pairs if "gauss-seidel" not in a + b and math.isfinite(d)]
    return EXIT_FAIL if any(d > args.tol for d in jacobi) else EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export-ssp", help="write the scenario as an SSP 1.0 archive")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("-o", "--output", default=None,
                   help="archive (default <scenario>.ssp in the current folder)")
    p.add_argument("--connected-inputs-only", action="store_true",
                   help="no connectors for undriven inputs (for fmpy.ssp)")
    add_fmu_dir(p)
    add_overrides(p)
    add_force(p)
    p.set_defaults(func=_cmd_export_ssp)

    p = sub.add_parser("interop", help="our master vs libcosim vs fmpy.ssp: max |dy| per pair")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("--tol", type=float, default=1e-9,
                   help="exit 1 if a same-coupling (Jacobi) pair differs by more (m)")
    p.add_argument("--keep", default=None, metavar="DIR", help="keep the exported .ssp files")
    add_fmu_dir(p)
    add_overrides(p)
    p.set_defaults(func=_cmd_interop)
