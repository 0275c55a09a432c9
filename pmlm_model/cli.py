"""The ``pmlm`` command line. Exit codes: 0 passed, 1 a check failed, 2 bad input."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def _cmd_reference(args: argparse.Namespace) -> int:
    from .monolithic import simulate
    from .paper import PAPER_SAYS, sim_case

    names = args.cases or list(PAPER_SAYS)
    header = f"{'case':34s} {'y_max mm':>9s} {'y_min mm':>9s} {'MAXE mm':>8s} {'RMSE mm':>8s} " \
             f"{'over mm':>8s} {'t_s s':>7s} {'out s':>6s} {'|v| V':>9s} {'wall s':>6s}"
    print(header)
    for name in names:
        try:
            loop, t_stop = sim_case(name)
        except KeyError as exc:
            print(f"pmlm reference: {exc.args[0]}", file=sys.stderr)
            return 2
        r = simulate(loop, t_stop, method=args.method, rtol=args.rtol, atol=args.atol)
        m = r.metrics
        print(f"{name:34s} {m.y_max*1e3:9.3f} {m.y_min*1e3:9.3f} {m.maxe*1e3:8.3f} "
              f"{m.rmse*1e3:8.3f} {m.overshoot*1e3:8.3f} {m.settling_time:7.3f} "
              f"{m.time_outside_bounds:6.3f} {m.v_peak:9.1f} {r.wall_time_s:6.2f}")
    return 0


def _cmd_build(args: argparse.Namespace) -> int:
    from .build import build_fmus

    paths = build_fmus(args.names or None, dest=args.dest)
    for p in paths:
        print(p)
    return 0


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pmlm", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("reference", help="run the monolithic continuous-time reference")
    p.add_argument("cases", nargs="*", help="paper case names (default: the four simulation cases)")
    p.add_argument("--method", default="Radau", help="solve_ivp method (default Radau)")
    p.add_argument("--rtol", type=float, default=1e-8)
    p.add_argument("--atol", type=float, default=1e-10)
    p.set_defaults(func=_cmd_reference)

    p = sub.add_parser("build", help="build the FMUs into build/fmus/")
    p.add_argument("names", nargs="*", help="FMU names (default: all)")
    p.add_argument("--dest", default=None, help="output folder (default build/fmus)")
    p.set_defaults(func=_cmd_build)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
