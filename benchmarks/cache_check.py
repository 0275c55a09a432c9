#!/usr/bin/env python3
"""Cost of ``ensure_fmus()`` finding the four cached FMUs up to date.

    python benchmarks/cache_check.py [--repeats 20]

Uses the cache of ``$PMLM_CACHE_DIR`` (built first if needed). ``first``: the first
check in a process (the per-process memos of pmlm_model.fmus.cache cleared: the folder
checks, each FMU's SHA-256 against its record, the GUID; the CRC pass only for a file
without a matching record); ``again``: a later check in the same process (the memos
hold). Milliseconds of wall time, the minimum over ``--repeats``.
"""

from __future__ import annotations

import argparse
import time

from pmlm_model.fmus import cache
from pmlm_model.fmus.builder import ensure_fmus


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    ensure_fmus()
    first, again = [], []
    for _ in range(args.repeats):
        cache._SOUND.clear()
        cache._VERIFIED.clear()
        t = time.perf_counter()
        ensure_fmus()
        first.append(time.perf_counter() - t)
        t = time.perf_counter()
        ensure_fmus()
        again.append(time.perf_counter() - t)
    print(f"first {min(first) * 1e3:.2f} ms, again {min(again) * 1e3:.2f} ms "
          f"(min of {args.repeats})")


if __name__ == "__main__":
    main()
