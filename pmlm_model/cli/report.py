"""``pmlm report`` (docs/reproduction.md) and ``pmlm stability``."""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import EXIT_OK


def _cmd_report(args: argparse.Namespace) -> int:
    from ..cosim.engine.progress import shown
    from ..verification.report import write_report

    md = write_report(Path(args.docs), Path(args.work),
                      compare_algorithms=not args.no_comparison, stability=not args.no_stability,
                      progress=shown(args.quiet))
    print(f"wrote {md}")
    return EXIT_OK


def _cmd_stability(args: argparse.Namespace) -> int:
    from ..analysis import stability
    from ..cosim.engine.progress import Ticks

    with Ticks(stability.study_cases(stability.GAPS), "stability", "case", args.quiet) as tick:
        text = stability.study_markdown(stability.GAPS, tick)
    print(text, end="")
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="run the paper scenarios, write docs/reproduction.md")
    p.add_argument("--docs", default="docs", help="folder of the report (default docs/)")
    p.add_argument("--work", default="results/report", help="where the runs' files go")
    p.add_argument("--no-comparison", action="store_true",
                   help="skip the explicit-vs-implicit comparison (saves ~10 minutes)")
    p.add_argument("--no-stability", action="store_true", help="skip the stability study")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("stability", help="largest stable fixed step near the bound "
                                         "(docs/design.md, sampled-data stability)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_stability)
