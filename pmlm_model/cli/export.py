"""``pmlm export-controller DIR``: the controller's C twin as firmware sources
(docs/firmware.md)."""

from __future__ import annotations

import argparse

from .common import EXIT_OK, add_force


def _cmd_export_controller(args: argparse.Namespace) -> int:
    from .. import __version__
    from ..core.c.firmware import controller_sources
    from ..cosim.output.output_folder import OutputFolder

    with OutputFolder(args.dir, "DIR", args.force) as folder, folder.write() as tmp:
        for name, text in controller_sources(f"pmlm export-controller {__version__}").items():
            (tmp / name).write_text(text, encoding="utf-8")
    print(f"wrote {folder.target}: pmlm_controller.h, pmlm_controller.c, main.c")
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export-controller",
                       help="write the controller eq (25) as C sources for a drive "
                            "(pmlm_controller.h/.c and an example main.c)")
    p.add_argument("dir", metavar="DIR", help="the folder to write (made, or replaced if "
                                              "pmlm wrote it)")
    add_force(p)
    p.set_defaults(func=_cmd_export_controller)
