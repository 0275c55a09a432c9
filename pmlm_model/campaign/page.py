"""``pmlm campaign-report``: the stress campaigns, run and written to docs/campaigns.md.

Two steps, as for docs/reproduction.md (pmlm_model/verification/report.py): ``collect`` runs
everything the page shows (one run of each stress scenario with the guarantee of
eq 26-43 on its monolithic reference, each constrained/unconstrained pair on the
same drawn samples, and the runs where an assumption of the paper is broken on
purpose) and keeps every number in docs/campaigns.json plus the figures;
``render`` turns that JSON into the markdown, deterministically, so that the
committed page can be checked against the committed JSON without running anything.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any

from . import page_text

#: The constrained/unconstrained pairs: figure tag -> (with constraints, without).
PAIRS = {
    "sine_02mm": ("stress_sine_02mm_constrained", "stress_sine_02mm_unconstrained"),
    "step_02mm": ("stress_step_02mm_constrained", "stress_step_02mm_unconstrained"),
    "sine_1mm": ("stress_sine_1mm_constrained", "stress_sine_1mm_unconstrained"),
    "step_1mm": ("stress_step_1mm_constrained", "stress_step_1mm_unconstrained"),
}
#: The pairs closest to the bound, run with --samples (the others with --other-samples).
MAIN = page_text.MAIN
#: Where the assumptions are broken on purpose (one run each, the file's nominal sample).
SAMPLING = ("stress_sine_02mm_constrained", (1e-3, 1e-4, 1e-5))
GAMMAS = ("stress_sine_02mm_constrained", (0.01, 0.1, 0.6954, 3.0))

#: The guarantee's keys the page keeps (pmlm_model.verification.guarantee.guarantee_for_run).
_G_KEYS = ("x_range", "m_range", "zeta1", "zeta2", "zeta3", "R", "ratio", "d_min", "d_bar",
           "r", "d_r", "T", "d_bar_y", "d_r_y", "bounded")


def _commit(root: Path) -> dict[str, Any]:
    """The commit the code ran from and whether its sources differ from it."""
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], check=True,
                              capture_output=True, text=True, timeout=30).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--",
                                "pmlm_model", "fmu_src", "scenarios"], check=True,
                               capture_output=True, text=True, timeout=30).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "modified": None}
    return {"commit": head, "modified": bool(dirty)}


def _row_of(sc: Any, res: Any) -> dict[str, Any]:
    from .campaign_files import _json
    from .tasks import result_row

    row = result_row(sc, res)
    row.update(algorithm=res.algorithm, t_end=res.t_end, wall_s=round(res.wall_time_s, 2),
               final_window_start=(res.metrics.final_window_start if res.metrics is not None
                                   else float("nan")))
    row["error"] = row["error"][:300]
    return _json(row)


def _guarantee(sc: Any, res: Any) -> dict[str, Any]:
    from ..verification.guarantee import guarantee_for_run

    d = guarantee_for_run(sc, res)
    return {"guarantee": {k: d["guarantee"][k] for k in _G_KEYS},
            "whole_interval_bounded": d["whole_interval"]["bounded"],
            "measured": d["measured"], "assumptions": d["assumptions"],
            "a_priori": d["a_priori"] is not None, "algorithm": d["algorithm"],
            "kind": d["kind"]}


def _replay_worst(spec: Any, seed: int, fmus: dict[str, Path], work: Path, tag: str,
                  sides: list) -> list[dict[str, Any]]:
    """Each controller's worst sample replayed alone (``pmlm campaign --replay``) into
    its own folder beside the campaign's (``work/TAG-replay-NAME-I``): its row and the
    columns (but wall_s) where it differs from the campaign's row."""
    from .campaign_files import _json
    from .replay import replay

    out = []
    for sc, summ, rows in sides:
        w = summ["worst_margin"]
        if w is None:
            continue
        i = w["sample"]
        row, _ = replay(sc, spec, seed, i, fmus, work / f"{tag}-replay-{sc.name}-{i}",
                        plots=False)
        same = _json(rows[i])
        got = _json(row)
        diff = sorted(k for k in same if k != "wall_s" and same[k] != got.get(k))
        out.append({"scenario": sc.name, "sample": i, "margin": row["margin"],
                    "y_max": row["y_max"], "maxe": row["maxe"], "steps": row["steps"],
                    "differs_from_campaign_row": diff})
    return out


def _plant_integrator(sc: Any) -> dict[str, Any]:
    """The plant FMU's integrator settings in ``sc`` (its parameters, else the defaults)."""
    from ..core import RODAS3
    from ..cosim.scenario.fmu_types import PLANT
    from ..interfaces import variables

    given = sc.fmus[sc.instance_of(PLANT)].parameters
    value = {v.name: given.get(v.name, v.start) for v in variables(PLANT)
             if v.name in ("integrator", "tolerance", "h_int")}
    return {"integrator": "RODAS3" if value["integrator"] == RODAS3 else "RK4",
            "tolerance": value["tolerance"], "h_int": value["h_int"]}


def _split_by_fmax(sides: list, f_max: float) -> list[dict[str, Any]]:
    """Violations of each controller among the samples whose push peak is within F_max
    and among those beyond it."""
    from .stats import proportion

    out = []
    for sc, _, rows in sides:
        groups = {}
        for name, sel in (("within", lambda a: a <= f_max), ("beyond", lambda a: a > f_max)):
            rs = [r for r in rows if sel(r["disturbance.amplitude"])]
            k = sum(1 for r in rs if r["margin"] <= 0.0)
            groups[name] = proportion(k, len(rs)) if rs else None
        out.append({"scenario": sc.name, **groups})
    return out


def _spin(n: int) -> float:
    """Wall time of a plain Python loop of n iterations (the host's speed, no numpy)."""
    t = time.perf_counter()
    x = 0
    for i in range(n):
        x += i * i
    return time.perf_counter() - t


def host_throughput(n: int = 10_000_000) -> dict[str, Any]:
    """The same loop alone, then in two processes started together: how much two
    workers gain on this host at the moment."""
    from concurrent.futures import ProcessPoolExecutor

    alone = _spin(n)
    with ProcessPoolExecutor(2) as ex:
        both = list(ex.map(_spin, [n, n]))
    return {"iterations": n, "alone_s": round(alone, 2), "two_together_s":
            [round(b, 2) for b in both], "speedup_of_two": round(2 * alone / max(both), 2)}


def collect(docs: Path, work: Path, samples: dict[str, int], workers: int = 2,
            scheduler: str | None = None, fmus: dict[str, Path] | None = None,
            progress: bool = False,
            log: Any = print) -> dict[str, Any]:
    """Run everything the page shows on ``fmus`` (name -> path; default: the Python FMUs
    of the user cache); figures go to docs/figures/. Returns the data.
    The campaigns' folders ``work/TAG`` are claimed before anything runs (output_folder.py)."""
    from ..cosim.output.output_folder import OutputFolder

    folders: dict[str, OutputFolder] = {}
    try:
        for tag in PAIRS:
            if samples.get(tag, 0) >= 1:
                folders[tag] = OutputFolder(work / tag, "--work").claim()
        return _collect(docs, work, samples, workers, scheduler, fmus, progress, log,
                        folders)
    finally:
        for f in folders.values():
            f.release()


def _collect(docs: Path, work: Path, samples: dict[str, int], workers: int,
             scheduler: str | None, fmus: dict[str, Path] | None, progress: bool, log: Any,
             folders: dict[str, Any]) -> dict[str, Any]:
    from .. import __version__
    from ..core import ControllerParams, Trajectory
    from ..cosim.engine.results import versions
    from ..cosim.run.master import run_scenario
    from ..cosim.run.reference_run import run_reference
    from ..cosim.scenario.fmu_types import CONTROLLER, TRAJECTORY
    from ..cosim.scenario.scenario_file import load_scenario, resolve_scenario
    from ..fmus.builder import ensure_fmus
    from .spec import campaign_scenario, load_campaign, load_versus, versus_path
    from .versus import run_versus

    t0 = time.perf_counter()
    load0 = os.getloadavg()[0]
    host = host_throughput()
    log(f"host: {host}")
    fmus = fmus if fmus is not None else ensure_fmus()
    figs = docs / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    work.mkdir(parents=True, exist_ok=True)
    names = [n for pair in PAIRS.values() for n in pair]
    runs, guarantees = [], {}
    for name in names:
        sc = load_scenario(resolve_scenario(name))
        res = run_scenario(sc, fmus)
        peak = Trajectory(**sc.fmus[sc.instance_of(TRAJECTORY)].parameters).extremes()[1]
        runs.append({"scenario": name, **_row_of(sc, res),
                     "reference_gap": sc.checks.y_bounds[1] - peak})
        ref = run_reference(sc)
        guarantees[name] = {**_guarantee(sc, ref), "reference_wall_s": round(ref.wall_time_s, 2)}
        log(f"{name}: {runs[-1]['steps']} steps, {runs[-1]['wall_s']} s, margin "
            f"{runs[-1]['margin'] * 1e3:.4f} mm")
    comparisons = []
    for tag, (a, b) in PAIRS.items():
        n = samples.get(tag, 0)
        if n < 1:
            continue
        path = resolve_scenario(a)
        sc0, spec = load_campaign(path)
        sc = campaign_scenario(sc0, spec)
        vs = load_versus(sc, spec, versus_path(path, b))
        seed = spec.seed or 0
        data, sides = run_versus(sc, vs, spec, n, seed, fmus, folders[tag], workers,
                                 scheduler, progress, plots=True, replay_hint=a)
        ctrl = sc.instance_of(CONTROLLER)
        f_max = float(sc.fmus[ctrl].parameters.get("F_max", ControllerParams().F_max))
        if sides[0][2] and "disturbance.amplitude" in sides[0][2][0]:
            data["split_by_f_max"] = {"F_max": f_max, "groups": _split_by_fmax(sides, f_max)}
        data["tag"] = tag
        data["plant_integrator"] = _plant_integrator(sc)
        data["figures"] = {}
        for kind, src in (("margin", "versus_margin_hist.png"), ("scatter", "versus_scatter.png")):
            if (work / tag / src).is_file():
                dst = f"figures/campaign_{tag}_{kind}.png"
                shutil.copyfile(work / tag / src, docs / dst)
                data["figures"][kind] = dst
        data["workers"] = 0 if scheduler else workers
        data["replays"] = _replay_worst(spec, seed, fmus, work, tag, sides)
        comparisons.append(data)
        c = data["controllers"]
        log(f"{tag}: {n} samples: " + "; ".join(
            f"{x['scenario']} {x['bound']['violations']['k']} violated "
            f"(p <= {x['bound']['violations']['upper']:.3g})" for x in c)
            + f"; {data['wall_time_s']:.0f} s")
    name, steps = SAMPLING
    sc = load_scenario(resolve_scenario(name))
    sampling = []
    for h in steps:
        s = sc.with_overrides([], step=h, algorithm="gauss-seidel")
        sampling.append({"step": h, **_row_of(s, run_scenario(s, fmus))})
        log(f"{name} at a fixed step of {h:g} s: t_end {sampling[-1]['t_end']:.4g} s")
    name, gammas = GAMMAS
    sc = load_scenario(resolve_scenario(name))
    gamma_runs = []
    for g in gammas:
        s = sc.with_overrides([f"controller.gamma={g!r}"])
        res = run_scenario(s, fmus)
        gamma_runs.append({"gamma": g, **_row_of(s, res), **_guarantee(s, res)})
        log(f"{name} with gamma = {g:g}: margin {gamma_runs[-1]['margin'] * 1e3:.4f} mm")
    return {
        "version": __version__, "versions": versions(), **_commit(Path(__file__).parents[2]),
        "pairs": {k: list(v) for k, v in PAIRS.items()}, "runs": runs,
        "guarantees": guarantees, "comparisons": comparisons,
        "sampling": {"scenario": SAMPLING[0], "runs": sampling},
        "gamma": {"scenario": GAMMAS[0], "runs": gamma_runs},
        "total_wall_time_s": round(time.perf_counter() - t0, 1),
        "load_average": [round(load0, 2), round(os.getloadavg()[0], 2)],
        "cores": os.cpu_count(), "host": host,
    }


def render(data: dict[str, Any]) -> str:
    """The markdown of docs/campaigns.md from collect()'s data (deterministic)."""
    return page_text.render(data)


def write_page(docs: Path, work: Path, **kwargs: Any) -> Path:
    """collect() + render(): docs/campaigns.json, docs/campaigns.md, docs/figures/."""
    data = collect(docs, work, **kwargs)
    (docs / "campaigns.json").write_text(json.dumps(data, indent=1, allow_nan=False) + "\n",
                                         encoding="utf-8")
    return render_page(docs)


def render_page(docs: Path) -> Path:
    """docs/campaigns.md from the committed docs/campaigns.json (nothing runs)."""
    data = json.loads((docs / "campaigns.json").read_text(encoding="utf-8"))
    md = docs / "campaigns.md"
    md.write_text(render(data), encoding="utf-8")
    return md
