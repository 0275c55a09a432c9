"""Campaign outputs: the samples table, campaign.json and the plots."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..cosim.scenario.scenario_file import Scenario
from .spec import CampaignSpec, ultimate_window_start
from .stats import bound_summary, histogram
from .stats import quantiles as margin_quantiles

QUANTILES = (0.0, 0.05, 0.5, 0.95, 1.0)


def _json(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json(v) for v in x]
    return x


def write_table(path: Path, rows: list[dict[str, Any]]) -> None:
    """A CSV with a header row; floats as repr (round-trip exact)."""
    import csv

    keys = list(rows[0]) if rows else []
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        for r in rows:
            w.writerow([repr(v) if isinstance(v, float) else v for v in (r[k] for k in keys)])


def _quantiles(values: np.ndarray) -> dict[str, float | None]:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return {f"q{int(q * 100)}": None for q in QUANTILES}
    return {f"q{int(q * 100)}": float(np.quantile(v, q)) for q in QUANTILES}


def rank_correlations(rows: list[dict[str, Any]], params: list[str],
                      metric: str = "maxe") -> dict[str, float | None]:
    """Spearman rank correlation of ``metric`` with every parameter (completed samples)."""
    from scipy.stats import spearmanr

    ok = [r for r in rows if r["completed"] and math.isfinite(r[metric])]
    out: dict[str, float | None] = {}
    for p in params:
        x = np.array([r[p] for r in ok], dtype=float)
        y = np.array([r[metric] for r in ok], dtype=float)
        if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
            out[p] = None
            continue
        rho = float(spearmanr(x, y).statistic)
        out[p] = rho if math.isfinite(rho) else None
    return out


def most_influential(corr: dict[str, float | None]) -> str | None:
    """The parameter of the largest |Spearman| (None if none could be computed)."""
    ranked = [p for p, c in corr.items() if c is not None]
    return max(ranked, key=lambda p: abs(corr[p])) if ranked else None


def campaign_summary(sc: Scenario, spec: CampaignSpec, rows: list[dict[str, Any]],
                     params: list[str], seed: int, workers: int, scheduler: str | None,
                     wall: float) -> dict[str, Any]:
    """The content of campaign.json: over ``rows``, the finished samples (``samples`` is
    their number n; a row's ``sample`` column is its index in the campaign's draw)."""
    margins = np.array([r["margin"] for r in rows], dtype=float)
    ids = [r.get("sample", i) for i, r in enumerate(rows)]
    violations = [ids[i] for i, r in enumerate(rows)
                  if math.isfinite(r["margin"]) and r["margin"] <= 0]
    failed = [i for i, r in enumerate(rows) if not r["completed"]]
    worst = None
    if np.any(np.isfinite(margins)):
        i = int(np.nanargmin(margins))
        worst = {"margin": float(margins[i]), "sample": ids[i],
                 "parameters": {p: rows[i][p] for p in params}, "error": rows[i]["error"]}
    corr = rank_correlations(rows, params)
    top = most_influential(corr)
    corr_m = rank_correlations(rows, params, "margin")
    ex = sc.experiment
    h = np.array([r["h_stable_min"] for r in rows], dtype=float)
    return _json({
        "scenario": sc.name, "source": sc.source, "seed": seed, "samples": len(rows),
        "workers": 0 if scheduler else workers, "scheduler": scheduler,
        "window": {"start": ex.start, "stop": ex.stop, "step": ex.step,
                   "algorithm": ex.algorithm, "initial_state": spec.initial_state,
                   "final_window_start": ultimate_window_start(sc, spec.settle)},
        "y_bounds": list(sc.checks.y_bounds) if sc.checks.y_bounds else None,
        "vary": [{"key": v.key, "kind": v.kind, "lo": v.lo, "hi": v.hi} for v in spec.vary],
        "passed": sum(bool(r["passed"]) for r in rows),
        "violations": len(violations), "violating_samples": violations,
        "failed": len(failed),
        "failures": [{"sample": ids[i], "error": rows[i]["error"]} for i in failed],
        "worst_margin": worst,
        "quantiles": {k: _quantiles(np.array([r[k] for r in rows], dtype=float))
                      for k in ("y_max", "y_min", "margin", "maxe", "rmse", "ultimate_error",
                                "h_stable_min", "steps")},
        "samples_step_above_h_stable": int(np.sum(np.isfinite(h) & (h < ex.step)))
        if ex.algorithm in ("gauss-seidel", "jacobi") else None,
        "rank_correlation_maxe": corr, "most_influential": top,
        "bound": bound_summary(rows),
        "margin_mm": {"quantiles": margin_quantiles(margins * 1e3),
                      "histogram": histogram(margins * 1e3)},
        "rank_correlation_margin": corr_m, "most_influential_margin": most_influential(corr_m),
        "wall_time_s": wall,
        "sample_wall_s_mean": float(np.mean([r["wall_s"] for r in rows])) if rows else None,
    })


def _pyplot():
    from ..cosim.output.plots import _pyplot as pyplot

    return pyplot()


def plot_campaign(rows: list[dict[str, Any]], summary: dict[str, Any], out: Path) -> list[Path]:
    """margin_hist.png and maxe_scatter.png."""
    plt = _pyplot()
    files = []
    m = np.array([r["margin"] for r in rows], dtype=float) * 1e3
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.hist(m[np.isfinite(m)], bins=30, color="tab:blue")
    ax.axvline(0.0, color="tab:red", lw=1.5, label="bound")
    ax.set_xlabel("margin to the nearest bound [mm] (< 0: violated)")
    ax.set_ylabel("samples")
    v = summary["bound"].get("violations") or {"upper": math.nan}
    ax.set_title(f"{summary['scenario']}: {summary['violations']} violations "
                 f"(95 % upper bound on p: {v['upper']:.3g}), {summary['failed']} failed "
                 f"of {summary['samples']}", fontsize=8)
    ax.legend()
    fig.tight_layout()
    files.append(out / "margin_hist.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    top = summary["most_influential"]
    if top is not None:
        fig, ax = plt.subplots(figsize=(6, 4))
        for label, sel, color in (
            ("inside", lambda r: r["completed"] and not r["margin"] <= 0, "tab:blue"),
            ("bound violated", lambda r: r["margin"] <= 0, "tab:red"),
            ("failed", lambda r: not r["completed"] and not r["margin"] <= 0, "black"),
        ):
            pts = [(r[top], r["maxe"] * 1e3) for r in rows if sel(r)]
            if pts:
                x, y = zip(*pts)
                ax.scatter(x, y, s=12, color=color, label=label)
        ax.set_xlabel(top)
        ax.set_ylabel("MAXE [mm]")
        rho = summary["rank_correlation_maxe"][top]
        ax.set_title(f"MAXE vs the most influential parameter (Spearman {rho:+.2f})",
                     fontsize=9)
        ax.legend()
        fig.tight_layout()
        files.append(out / "maxe_scatter.png")
        fig.savefig(files[-1], dpi=110)
        plt.close(fig)
    return files


def plot_sweep(rows: list[dict[str, Any]], keys: list[str], sc_name: str, out: Path,
               window: tuple[float, float] | None = None) -> Path:
    """sweep.png: ultimate error against the first swept parameter, a line per other point;
    ``window``: the final window (s) the ultimate error covers, named on the axis."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    first, rest = keys[0], keys[1:]
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in rest), []).append(r)
    for g, rs in groups.items():
        rs = sorted(rs, key=lambda r: r[first])
        label = ", ".join(f"{k}={v:g}" for k, v in zip(rest, g)) or None
        ax.plot([r[first] for r in rs], [r["ultimate_error"] * 1e3 for r in rs], "o-",
                label=label)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(first)
    span = f", t = {window[0]:g}-{window[1]:g} s" if window else ""
    ax.set_ylabel(f"ultimate error, max |e|{span} [mm]")
    ax.set_title(sc_name, fontsize=9)
    if rest:
        ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    path = out / "sweep.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
