"""Cost of a whole-or-absent result folder: ``write_result`` (temporary folder, fsync of
every file, marker, exchange, lock) against ``write_outputs`` writing the same files in
place, on one quickstart run (no plots). Alternating, medians of ``--repeat`` each.

    python benchmarks/outputs.py [--repeat 15] [--stop 1.0]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path


def main() -> None:
    from pmlm_model.cosim.output.output_folder import OutputFolder
    from pmlm_model.cosim.output.run_files import write_outputs, write_result
    from pmlm_model.cosim.run.checked_run import run_checked
    from pmlm_model.cosim.scenario.scenario_file import load_scenario, resolve_scenario
    from pmlm_model.fmus.builder import ensure_fmus

    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--stop", type=float, default=1.0)
    a = ap.parse_args()
    sc = load_scenario(resolve_scenario("quickstart")).with_overrides([], None, a.stop)
    res = run_checked(sc, ensure_fmus(), progress=False)
    plain, whole = [], []
    with tempfile.TemporaryDirectory() as d:
        for i in range(a.repeat):
            t = time.perf_counter()
            write_outputs(res, Path(d) / f"plain{i}", plots=False)
            plain.append(time.perf_counter() - t)
            t = time.perf_counter()
            with OutputFolder(Path(d) / "whole") as folder:
                write_result(res, folder, plots=False)
            whole.append(time.perf_counter() - t)
    p, w = statistics.median(plain), statistics.median(whole)
    print(f"{res.time.size} samples: write_outputs {p * 1e3:.1f} ms, write_result "
          f"{w * 1e3:.1f} ms (ratio {w / p:.2f}), medians of {a.repeat}")


if __name__ == "__main__":
    main()
