"""Two controllers on the same drawn samples: ``pmlm campaign A --versus B``.

The samples are drawn once, from A's ``[campaign]`` table and A's nominal values,
and the same absolute values are set on both scenarios (typically the same file
with ``controller.constrained`` flipped). Each scenario's campaign is written as
``pmlm campaign`` writes it (``out/<name>/``); the comparison goes to
``out/versus.csv`` (one row per sample, both controllers' results side by side),
``out/versus.json`` (violations with their one-sided 95 % Clopper-Pearson bounds,
margin quantiles and histograms on common bins, the worst sample of each and how
to replay it, the parameter the margin depends on most) and two plots.

``pmlm run A --versus B`` (or A's ``[plots] versus``) pairs two single runs the same way:
``twin_scenario`` finds B as a campaign's versus is found, and A's figures overlay B's run.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..cosim.errors import OptionError
from ..cosim.output.output_folder import OutputFolder, file_name
from ..cosim.scenario.scenario_file import Scenario
from .campaign_files import _json, _pyplot, most_influential, write_table
from .runs import CAMPAIGN_FILES, output_folder, run_drawn, write_json
from .spec import CampaignSpec, draw_samples, scenario_differences, versus_path
from .stats import common_edges, histogram

#: The result columns versus.csv shows for each controller.
SIDE_KEYS = ("passed", "completed", "margin", "y_max", "y_min", "maxe", "rmse", "ultimate_error",
             "h_stable_min", "steps", "error")


def twin_scenario(primary: Scenario, name: str) -> Scenario:
    """The scenario ``name`` that ``pmlm run`` runs beside ``primary`` and overlays in its
    figures: a path or a name, looked up next to the primary's file first
    (``spec.versus_path``, as a campaign's versus). ScenarioError if it is the primary."""
    from ..cosim.scenario.scenario_file import load_scenario

    path = versus_path(primary.source, name)
    if Path(path).resolve() == Path(primary.source).resolve():
        raise OptionError("--versus",
                            f"another scenario than {primary.name} (the one it runs beside)",
                            name)
    return load_scenario(path)


#: The files of the comparison in a versus folder (each side's: runs.CAMPAIGN_FILES).
VERSUS_FILES = ("versus.csv", "versus.json", "versus_margin_hist.png", "versus_scatter.png")


def run_versus(a: Scenario, b: Scenario, spec: CampaignSpec, samples: int, seed: int,
               fmus: dict[str, Path], out: Path | OutputFolder, workers: int = 2,
               scheduler: str | None = None, progress: bool = False, plots: bool = True,
               replay_hint: str = "") -> tuple[dict[str, Any], list[tuple]]:
    """Run A and B on the same ``samples`` draws; (versus.json's content, and for each
    scenario (scenario, campaign.json's content, its rows)). ``out`` is a pmlm output
    folder written in place (``OutputFolder.live``, as run_campaign)."""
    if file_name(a.name) == file_name(b.name):  # one folder for both: B would overwrite A
        raise OptionError("--versus", "a scenario whose name differs from "
                            f"{a.name!r} (each writes OUT/<name>/; nothing ran)", b.name)
    folder, own = output_folder(out)
    try:
        files = [*VERSUS_FILES, *(f"{file_name(sc.name)}/{f}" for sc in (a, b)
                                  for f in CAMPAIGN_FILES)]
        target = folder.live(files)
        return _run_versus(a, b, spec, samples, seed, fmus, target, workers, scheduler,
                           progress, plots, replay_hint)
    finally:
        if own:
            folder.release()


def _run_versus(a: Scenario, b: Scenario, spec: CampaignSpec, samples: int, seed: int,
                fmus: dict[str, Path], out: Path, workers: int, scheduler: str | None,
                progress: bool, plots: bool, replay_hint: str
                ) -> tuple[dict[str, Any], list[tuple]]:
    drawn = draw_samples(a, spec, samples, seed)
    wall = time.perf_counter()
    sides = []
    for sc in (a, b):
        summ, rows = run_drawn(sc, spec, drawn, seed, fmus, out / file_name(sc.name), workers,
                               scheduler, progress, plots)
        sides.append((sc, summ, rows))
        if summ["interrupted"]:  # stopped by a signal: each side's folder has its rows
            return {"interrupted": True, "samples": samples,
                    "finished": {s.name: sm["samples"] for s, sm, _ in sides}}, sides
    wall = time.perf_counter() - wall
    data = versus_summary(sides, spec, seed, wall, replay_hint)
    write_table(out / "versus.csv", versus_rows(sides))
    write_json(out / "versus.json", data)
    if plots:
        plot_versus(sides, data, out)
    return data, sides


def _params(rows: list[dict[str, Any]]) -> list[str]:
    from .tasks import RESULT_KEYS

    return [k for k in rows[0] if k not in RESULT_KEYS and k != "sample"] if rows else []


def versus_rows(sides: list[tuple[Scenario, dict, list[dict]]]) -> list[dict[str, Any]]:
    """versus.csv: the sample's parameters, then each controller's results (``NAME:KEY``)."""
    (_, _, ra), (_, _, rb) = sides
    params = _params(ra)
    out = []
    for x, y in zip(ra, rb, strict=True):
        row = {"sample": x["sample"], **{p: x[p] for p in params}}
        for (sc, _, _), r in zip(sides, (x, y)):
            row.update({f"{sc.name}:{k}": r[k] for k in SIDE_KEYS})
        out.append(row)
    return out


def _side(sc: Scenario, summ: dict[str, Any], rows: list[dict[str, Any]], edges: np.ndarray,
          hint: str) -> dict[str, Any]:
    worst = summ["worst_margin"]
    w = None
    if worst is not None:
        i = worst["sample"]
        w = {**{k: rows[i][k] for k in SIDE_KEYS}, "sample": i,
             "parameters": worst["parameters"],
             "replay": f"pmlm campaign {hint or sc.source} --replay {i}"}
    m = np.array([r["margin"] for r in rows], dtype=float) * 1e3
    return {
        "scenario": sc.name, "source": sc.source, "bound": summ["bound"],
        "failed": summ["failed"], "passed": summ["passed"],
        "margin_mm": {"quantiles": summ["margin_mm"]["quantiles"],
                      "histogram": summ["margin_mm"]["histogram"],
                      "histogram_common": histogram(m, edges=edges)},
        "quantiles": summ["quantiles"], "worst": w,
        "rank_correlation_margin": summ["rank_correlation_margin"],
        "most_influential_margin": summ["most_influential_margin"],
        "wall_time_s": summ["wall_time_s"], "sample_wall_s_mean": summ["sample_wall_s_mean"],
        "steps_mean": float(np.mean([r["steps"] for r in rows])) if rows else None,
    }


def versus_summary(sides: list[tuple[Scenario, dict, list[dict]]], spec: CampaignSpec,
                   seed: int, wall: float, hint: str = "") -> dict[str, Any]:
    """versus.json: both controllers on the same draws."""
    (a, sa, ra), (b, sb, rb) = sides
    edges = common_edges(*[np.array([r["margin"] for r in rs], dtype=float) * 1e3
                           for _, _, rs in sides])
    params = _params(ra)
    # the parameter the margins depend on most, over both controllers
    corr = {p: max((abs(c) for c in (s["rank_correlation_margin"].get(p) for s in (sa, sb))
                    if c is not None), default=None) for p in params}
    top = most_influential(corr)
    both = [i for i, (x, y) in enumerate(zip(ra, rb))
            if x["margin"] <= 0 and y["margin"] <= 0]
    only_b = [i for i, (x, y) in enumerate(zip(ra, rb))
              if not x["margin"] <= 0 and y["margin"] <= 0]
    only_a = [i for i, (x, y) in enumerate(zip(ra, rb))
              if x["margin"] <= 0 and not y["margin"] <= 0]
    ex = a.experiment
    return _json({
        "a": a.name, "b": b.name, "seed": seed, "samples": len(ra),
        "differences": scenario_differences(a, b),
        "y_bounds": list(a.checks.y_bounds) if a.checks.y_bounds else None,
        "window": {"start": ex.start, "stop": ex.stop, "algorithm": ex.algorithm,
                   "step": ex.step, "initial_state": spec.initial_state},
        "vary": [{"key": v.key, "kind": v.kind, "lo": v.lo, "hi": v.hi} for v in spec.vary],
        "controllers": [_side(sc, s, rs, edges, hint if sc is a else "")
                        for sc, s, rs in sides],
        "violated_by_both": both, "violated_by_a_only": only_a, "violated_by_b_only": only_b,
        "most_influential_margin": top, "rank_correlation_margin_max_abs": corr,
        # the scatter's x axis: the most influential parameter, else (too few samples for
        # a rank correlation) the first one drawn
        "scatter_parameter": top or (params[0] if params else None),
        "wall_time_s": wall,
    })


def _finite(rows: list[dict[str, Any]], key: str) -> np.ndarray:
    return np.array([r[key] for r in rows], dtype=float)


def plot_versus(sides: list[tuple[Scenario, dict, list[dict]]], data: dict[str, Any],
                out: Path) -> list[Path]:
    """versus_margin_hist.png (overlaid, plus each on its own bins) and
    versus_scatter.png (margin against the most influential parameter)."""
    plt = _pyplot()
    colors = ("tab:blue", "tab:orange")
    files = []
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    edges = data["controllers"][0]["margin_mm"]["histogram_common"]["edges"]
    for (sc, _, rows), side, color, ax in zip(sides, data["controllers"], colors, axes[1:]):
        m = _finite(rows, "margin") * 1e3
        v = side["bound"].get("violations") or {}
        label = (f"{sc.name}: {v.get('k', 0)}/{v.get('n', 0)} violated, "
                 f"p <= {v.get('upper', math.nan):.3g} (95 %)")
        if edges:
            axes[0].hist(m[np.isfinite(m)], bins=edges, color=color, alpha=0.6, label=label)
        ax.hist(m[np.isfinite(m)], bins=30, color=color)
        ax.set_title(sc.name, fontsize=8)
        ax.set_xlabel("margin [mm]")
        if np.any(np.isfinite(m)) and np.nanmin(m) <= 0:
            ax.axvline(0.0, color="tab:red", lw=1.2)
    axes[0].axvline(0.0, color="tab:red", lw=1.5, label="bound")
    axes[0].set_xlabel("margin to the nearest bound [mm] (< 0: violated)")
    axes[0].set_ylabel("samples")
    axes[0].set_title(f"same {data['samples']} samples, seed {data['seed']}", fontsize=9)
    axes[0].legend(fontsize=6, loc="upper left")
    fig.tight_layout()
    files.append(out / "versus_margin_hist.png")
    fig.savefig(files[-1], dpi=100)
    plt.close(fig)
    top = data["scatter_parameter"]
    if top is not None:
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        for (sc, _, rows), color in zip(sides, colors):
            ok = [r for r in rows if r["completed"]]
            bad = [r for r in rows if not r["completed"]]
            ax.scatter([r[top] for r in ok], [r["margin"] * 1e3 for r in ok], s=10,
                       color=color, label=sc.name)
            if bad:
                ax.scatter([r[top] for r in bad], [r["margin"] * 1e3 for r in bad], s=18,
                           marker="x", color=color, label=f"{sc.name}: stopped early")
        ax.axhline(0.0, color="tab:red", lw=1.2, label="bound")
        ax.set_xlabel(top)
        ax.set_ylabel("margin to the nearest bound [mm]")
        what = "the most influential parameter" if top == data["most_influential_margin"] \
            else "a drawn parameter"
        ax.set_title(f"margin against {what} ({top})", fontsize=9)
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        files.append(out / "versus_scatter.png")
        fig.savefig(files[-1], dpi=100)
        plt.close(fig)
    return files
