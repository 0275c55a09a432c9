"""One sample of a campaign, alone: ``pmlm campaign SCENARIO --replay INDEX``.

Sample INDEX is drawn as the campaign draws it (same seed, sample by sample, so it
does not depend on the number of samples), run in this process through the same
``run_scenario`` call and turned into a row by the same ``result_row`` as a
campaign task. Its full results are written as ``pmlm run`` writes them
(timeseries.csv, summary.json, junit.xml, plots), plus ``sample.json``: the row.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..cosim.output.output_folder import OutputFolder
from ..cosim.scenario.scenario_file import Scenario
from .campaign_files import _json
from .spec import CampaignSpec, deviations, draw_sample, flatten, to_sets
from .tasks import result_row


def replay(sc: Scenario, spec: CampaignSpec, seed: int, index: int, fmus: dict[str, Path],
           out: Path | OutputFolder, plots: bool = True) -> tuple[dict[str, Any], Any]:
    """Run sample ``index`` of ``sc`` (already windowed by ``campaign_scenario``);
    write its results into ``out`` (a folder of pmlm's own, replaced whole: output_folder.py);
    (the campaign row, the RunResult)."""
    from ..cosim.output.run_files import write_outputs
    from ..cosim.run.master import run_scenario

    if not isinstance(out, OutputFolder):
        with OutputFolder(out) as folder:
            return replay(sc, spec, seed, index, fmus, folder, plots)
    folder = out.claim()  # before the run: a foreign or busy folder is refused at once

    sample = draw_sample(sc, spec, seed, index)
    s = sc.with_overrides(to_sets(sample))
    res = run_scenario(s, {k: Path(p) for k, p in fmus.items()}, progress=False)
    row = {"sample": index, **flatten(sample), **deviations(sample, sc, spec),
           **result_row(s, res, spec.settle)}
    with folder.write() as tmp:
        write_outputs(res, tmp, plots=plots, marker=True)
        (tmp / "sample.json").write_text(json.dumps(_json(row), indent=2) + "\n",
                                         encoding="utf-8")
    return row, res


def _mm(row: dict[str, Any], key: str, digits: int = 4) -> str:
    v = row.get(key)
    return "n/a" if not isinstance(v, float) or v != v else f"{v * 1e3:.{digits}f} mm"


def row_window(sc: Scenario, spec: CampaignSpec) -> tuple[float, float, float]:
    """(start, stop, start of the final window) of a windowed campaign scenario's rows."""
    from .spec import ultimate_window_start

    ex = sc.experiment
    return ex.start, ex.stop, ultimate_window_start(sc, spec.settle)


def row_line(row: dict[str, Any], window: tuple[float, float, float] | None = None) -> str:
    """One line with a row's numbers: the same for a campaign's worst sample and a replay.
    ``window`` (start, stop, start of the final window, s) says what time they cover."""
    h = row.get("h_stable_min")
    h_text = "n/a" if not isinstance(h, float) or h != h else f"{h:.3g} s"
    over = f" over {window[0]:g}-{window[1]:g} s" if window else ""
    ult = f" (t >= {window[2]:g} s)" if window else ""
    text = (f"sample {row['sample']}: margin {_mm(row, 'margin')}, y in "
            f"[{_mm(row, 'y_min')}, {_mm(row, 'y_max')}]{over}, MAXE {_mm(row, 'maxe')}, "
            f"RMSE {_mm(row, 'rmse')}, ultimate error {_mm(row, 'ultimate_error')}{ult}, "
            f"h_stable min {h_text}, {row['steps']} steps, "
            f"{'passed' if row['passed'] else 'FAILED'}")
    return text + (f" ({row['error'][:200]})" if row.get("error") else "")
