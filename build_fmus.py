#!/usr/bin/env python3
"""Build the PMLM FMUs of one FMI version and interface into a folder.

``python build_fmus.py [NAMES...] [--dest DIR] [--fmi 2|3] [--interface cs|me] [--docs [FILE]]``

A thin wrapper of :func:`pmlm_model.fmus.builder.build_fmus` (default: FMI 2.0
co-simulation); ``--docs`` also regenerates the variable tables in docs/fmus.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pmlm_model.fmus import builder as build


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help=f"FMUs to build (default: all of {', '.join(build.FMU_NAMES)})")
    parser.add_argument("--dest", type=Path,
                        default=Path(__file__).resolve().parent / "build" / "fmus",
                        help="output folder (default: build/fmus/ of the checkout)")
    parser.add_argument("--fmi", choices=("2", "3"), default="2", help="FMI version (default 2)")
    parser.add_argument("--interface", choices=build.INTERFACE_TYPES, default="cs",
                        help="cs: co-simulation (default), me: Model Exchange")
    parser.add_argument("--docs", nargs="?", const=Path(__file__).parent / "docs" / "fmus.md",
                        type=Path, default=None, metavar="FILE",
                        help="regenerate the variable tables in FILE (default docs/fmus.md)")
    args = parser.parse_args(argv)
    try:
        paths = build.build_fmus(args.names or None, dest=args.dest, fmi=f"{args.fmi}.0",
                                 interface=args.interface)
    except (build.BuildError, ValueError) as exc:
        print(f"build_fmus: {exc}", file=sys.stderr)
        return 1
    for p in paths:
        print(p)
    if args.docs is not None:
        changed = build.update_docs(args.docs)
        print(f"{args.docs}: {'updated' if changed else 'up to date'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
