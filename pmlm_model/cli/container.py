"""``pmlm container SCENARIO -o FILE.fmu``: the closed loop as one FMU (interop/container.py)."""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

from ..cosim.errors import OptionError, ScenarioError
from .common import (
    EXIT_FAIL,
    EXIT_OK,
    FORCE_HELP,
    add_fmu_dir,
    bad_input,
    error,
    file_name,
    fmu_paths,
    writable_file,
)
from .common import load_one as _load_one

#: The generationTool (interop/container.py) that marks a container FMU as ours.
CONTAINER_TAG = "pmlm_model.interop.container"


def is_our_container(path: Path) -> bool:
    """``path`` is a container FMU that ``pmlm container`` wrote."""
    from ..fmus.builder import generated_by

    return generated_by(path, CONTAINER_TAG)


def _target(args: argparse.Namespace, name: str) -> Path:
    """The FMU file to write (ScenarioError: a folder, an unwritable place, a file that
    is not a container FMU of ours without --force)."""
    out = Path(args.output) if args.output else Path(f"{file_name(name)}_closed_loop.fmu")
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        if not args.force and not is_our_container(out):
            raise OptionError("-o", "a new file or a container FMU pmlm "
                                "wrote (it is never replaced otherwise; --force replaces "
                                "it)", f"{out}, which is not one")
    return writable_file(out, "-o")


def _cmd_container(args: argparse.Namespace) -> int:
    from ..interop.container import build_container

    try:
        sc = _load_one(args)
        out = _target(args, sc.name)
        fmus = fmu_paths(args, sc.experiment.fmus)
    except ScenarioError as exc:
        return bad_input(exc)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".fmu")
    os.close(fd)
    try:
        build_container(sc, fmus, tmp)
        if out.is_symlink():  # --force: replace the link itself, never its target
            out.unlink()
        os.replace(tmp, out)
    except OSError as exc:
        error(f"{out}: {exc.strerror or exc}")
        return EXIT_FAIL
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    n_par = sum(len(f.parameters) for f in sc.fmus.values())
    print(f"{out}: container FMU of {sc.name}: {len(sc.fmus)} components "
          f"({', '.join(sc.fmus)}), {len(sc.connections)} connections, {n_par} parameters "
          f"set from the scenario, fixed internal step {sc.experiment.step:g} s "
          f"(Gauss-Seidel in the connection order), stop {sc.experiment.stop:g} s")
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("container", help="the scenario's closed loop as one FMI 2.0 "
                                         "co-simulation FMU (fmpy's container FMU)")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("-o", "--output", default=None, metavar="FILE.fmu",
                   help="the FMU to write (default <scenario>_closed_loop.fmu)")
    p.add_argument("--step", type=float, default=None,
                   help="the container's internal step (s; default the scenario's)")
    p.add_argument("--stop", type=float, default=None,
                   help="the default experiment's stop time (s)")
    p.add_argument("--set", action="append", default=[], metavar="FMU.PARAM=VALUE",
                   help="a parameter's start value in the container (repeatable)")
    add_fmu_dir(p)
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    # the overrides a container has no use for (load_one reads them)
    p.set_defaults(func=_cmd_container, algorithm=None, max_steps=None)
