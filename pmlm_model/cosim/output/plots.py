"""PNG plots like the paper's figures: position with reference and bounds (with their values),
error (linear and |e| on a log scale with the ultimate error and, where it is informative,
the guarantee's bound), voltage, and the outputs a scenario's ``[plots] signals`` lists.

A twin run (``pmlm run A --versus B``, or A's ``[plots] versus``) is overlaid in each of A's
figures, each curve's legend naming its scenario. ``figures`` makes the matplotlib Figures;
``plot_run`` saves them and returns what summary.json records about them (files, legend
labels, the twin, whether the guarantee's bound is drawn and why not).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..engine.results import RunResult

#: Colours of the run and of its twin.
COLORS = ("tab:blue", "tab:orange")
#: position.png zooms on the bound when y comes within this share of y_max - y_min of it.
ZOOM_SHARE = 0.05


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _col(result: RunResult, key: str) -> np.ndarray | None:
    return result.columns.get(key) if key else None


def _margin_text(result: RunResult) -> str:
    m = result.metrics
    if m is None or result.scenario.checks.y_bounds is None or not np.isfinite(m.bound_margin):
        return ""
    return (f"bounds kept, margin {m.bound_margin * 1e3:.3f} mm" if m.bound_margin > 0
            else f"bound crossed by {-m.bound_margin * 1e3:.3f} mm")


def _title(result: RunResult) -> str:
    return f"{result.scenario.name} ({result.kind})"


def _runs(result: RunResult, twin: RunResult | None) -> list[tuple[RunResult, str]]:
    return [(result, COLORS[0])] + ([(twin, COLORS[1])] if twin is not None else [])


def _nearest_bound(result: RunResult) -> tuple[int, float] | None:
    """(sample index, bound) where y comes closest to (or farthest past) a bound, if that
    is within ZOOM_SHARE of the range (else None: no zoom)."""
    ch = result.scenario.checks
    y = _col(result, ch.signal)
    if ch.y_bounds is None or y is None or not np.any(np.isfinite(y)):
        return None
    lo, hi = ch.y_bounds
    up, down = hi - y, y - lo
    dist = np.where(np.isfinite(y), np.minimum(up, down), np.inf)
    i = int(np.argmin(dist))
    if not dist[i] <= ZOOM_SHARE * (hi - lo):
        return None
    return i, (hi if up[i] <= down[i] else lo)


def _zoom(ax, result: RunResult, twin: RunResult | None) -> None:
    """The lower panel of position.png: y (both runs), y_ref and the bound around the time
    y comes closest to it, where the margin (a fraction of a mm) is visible."""
    ch = result.scenario.checks
    i, side = _nearest_bound(result)
    t = result.time
    t_i, span = float(t[i]), 0.04 * float(t[-1] - t[0])
    values = [side, float(result.columns[ch.signal][i])]
    for run, color in _runs(result, twin):
        y = _col(run, run.scenario.checks.signal)
        if y is None:
            continue
        sel = (run.time >= t_i - span) & (run.time <= t_i + span) & np.isfinite(y)
        ax.plot(run.time[sel], y[sel] * 1e3, color=color)
        if sel.any() and run is twin:
            values.append(float(y[sel].max() if side > 0 else y[sel].min()))
    yr = _col(result, ch.trajectory)
    if yr is not None:
        sel = (t >= t_i - span) & (t <= t_i + span)
        ax.plot(t[sel], yr[sel] * 1e3, "k--", lw=0.8)
    ax.axhline(side * 1e3, color="r" if side > 0 else "m", lw=0.9, ls=":")
    lo_v, hi_v = min(values) * 1e3, max(values) * 1e3
    pad = 0.6 * (hi_v - lo_v) + 1e-3
    ax.set_ylim(lo_v - pad, hi_v + pad)
    ax.set_xlim(max(t_i - span, float(t[0])), min(t_i + span, float(t[-1])))
    gap = abs(side - values[1]) * 1e3
    ax.set_title(f"near the bound {side * 1e3:g} mm: y closest at t = {t_i:.4g} s "
                 f"({gap:.3f} mm)", fontsize="small")
    ax.set(xlabel="time (s)", ylabel="position (mm)")
    ax.grid(True, alpha=0.3)


def position_figure(result: RunResult, twin: RunResult | None = None) -> Figure | None:
    """position.png: y (of both runs), y_ref and the bounds, each with its value (and the
    margin), and below, a zoom where y comes closest to a bound; None without a bounded
    signal."""
    ch = result.scenario.checks
    if _col(result, ch.signal) is None:
        return None
    plt = _pyplot()
    near = _nearest_bound(result)
    if near is None:
        fig, ax = plt.subplots(figsize=(7, 3.8 if twin is None else 4.2))
    else:
        fig, (ax, az) = plt.subplots(2, 1, figsize=(7, 5.8 if twin is None else 6.2),
                                     gridspec_kw={"height_ratios": [2, 1]})
        _zoom(az, result, twin)
    for run, color in _runs(result, twin):
        y = _col(run, run.scenario.checks.signal)
        if y is None:
            continue
        label = "y"
        if twin is not None:
            margin = _margin_text(run)
            label = f"y: {run.scenario.name}" + (f" ({margin})" if margin else "")
        ax.plot(run.time, y * 1e3, color=color, label=label)
    yr = _col(result, ch.trajectory)
    if yr is not None:
        if twin is None:
            ax.plot(result.time, yr * 1e3, "--", color=COLORS[1], label="y_ref")
        else:
            ax.plot(result.time, yr * 1e3, "k--", lw=0.9, label="y_ref")
    title = _title(result)
    if ch.y_bounds is not None:
        lo, hi = ch.y_bounds
        ax.axhline(hi * 1e3, color="r", lw=0.9, ls=":", label=f"y_max = {hi * 1e3:g} mm")
        ax.axhline(lo * 1e3, color="m", lw=0.9, ls=":", label=f"y_min = {lo * 1e3:g} mm")
        margin = _margin_text(result)
        if margin:
            title += f"\n{margin}"
    ax.set(xlabel="" if near is not None else "time (s)", ylabel="position (mm)", title=title)
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def _errors(run: RunResult) -> np.ndarray | None:
    ch = run.scenario.checks
    y, yr = _col(run, ch.signal), _col(run, ch.trajectory)
    return None if y is None or yr is None else y - yr


def error_figure(result: RunResult, twin: RunResult | None = None,
                 bound: dict[str, Any] | None = None) -> Figure | None:
    """error.png: e = y - y_ref (mm) on a linear scale, and |e| on a log scale, where the
    ultimate error (max |e| over the final window, shaded), its limit and, if ``bound``
    says it is drawn, the guarantee's ultimate bound in y are visible; None without an
    error signal. ``bound``: verification.guarantee.plot_bound's dict."""
    e = _errors(result)
    if e is None:
        return None
    plt = _pyplot()
    ch, m = result.scenario.checks, result.metrics
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5 if twin is None else 5.6), sharex=True,
                                 gridspec_kw={"height_ratios": [1, 1.3]})
    smallest = []  # |e| is drawn from the smallest positive value of either run on
    for run, _ in _runs(result, twin):
        er = _errors(run)
        ae = np.abs(er) * 1e3 if er is not None else np.array([])
        positive = ae[np.isfinite(ae) & (ae > 0)]
        if positive.size:
            smallest.append(float(positive.min()))
    floor = max(min(smallest, default=1e-9), 1e-9)
    for run, color in _runs(result, twin):
        er = _errors(run)
        if er is None:
            continue
        name = f": {run.scenario.name}" if twin is not None else ""
        a1.plot(run.time, er * 1e3, color=color, label=f"y - y_ref{name}")
        label = f"|y - y_ref|{name}"
        rm = run.metrics
        if run is twin and rm is not None and np.isfinite(rm.ultimate_error):
            label += (f" (ultimate {rm.ultimate_error * 1e3:.3g} mm, "
                      f"t >= {rm.final_window_start:.3g} s)")
        a2.semilogy(run.time, np.maximum(np.abs(er) * 1e3, floor), color=color, lw=0.8,
                    label=label)
    a1.set(ylabel="y - y_ref (mm)", title=_title(result))
    if twin is not None:
        a1.legend(loc="best", fontsize="small")
    t = result.time
    if m is not None and np.isfinite(m.ultimate_error):
        a2.axvspan(m.final_window_start, t[-1], color="0.85", zorder=0)
        name = f"{result.scenario.name}: " if twin is not None else ""
        a2.axhline(m.ultimate_error * 1e3, color="g", lw=0.9, ls="--",
                   label=f"{name}ultimate error {m.ultimate_error * 1e3:.3g} mm "
                         f"(t >= {m.final_window_start:.3g} s)")
    if ch.ultimate_error is not None:
        a2.axhline(ch.ultimate_error * 1e3, color="r", lw=0.9, ls=":",
                   label=f"limit {ch.ultimate_error * 1e3:.3g} mm")
    if result.scenario.paper_says and "0.02 mm" in result.scenario.paper_says:
        a2.axhline(0.02, color="k", lw=0.8, ls="-.", label="paper: 0.02 mm")
    if bound is not None and bound.get("drawn"):
        a2.plot(bound["time"], np.asarray(bound["bound_y"]) * 1e3, color="tab:purple",
                lw=1.0, ls=(0, (5, 2)), label=bound["label"])
    a2.set(xlabel="time (s)", ylabel="|e| (mm, log)")
    a2.legend(loc="best", fontsize="x-small" if twin is not None else "small")
    for a in (a1, a2):
        a.grid(True, alpha=0.3, which="both")
    fig.tight_layout()
    return fig


def voltage_figure(result: RunResult, twin: RunResult | None = None) -> Figure | None:
    """voltage.png: the control voltage v of both runs; None without a voltage signal."""
    if _col(result, result.scenario.checks.voltage) is None:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.0))
    peak = 0.0
    for run, color in _runs(result, twin):
        v = _col(run, run.scenario.checks.voltage)
        if v is None:
            continue
        ax.plot(run.time, v, color=color, lw=0.9 if twin is not None else None,
                label=f"v: {run.scenario.name}")
        peak = max(peak, float(np.nanmax(np.abs(v))))
    if peak > 1e3:
        ax.set_yscale("symlog", linthresh=100.0)
    ax.set(xlabel="time (s)", ylabel="voltage v (V)", title=_title(result))
    if twin is not None:
        ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def signals_figure(result: RunResult, twin: RunResult | None = None) -> Figure | None:
    """signals.png: each output of ``[plots] signals`` in its own panel (with its unit),
    the twin's where it records the same output; None if it lists none."""
    names = [s for s in result.scenario.plots.signals if s in result.columns]
    if not names:
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 1.2 + 1.8 * len(names)),
                             sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        for run, color in _runs(result, twin):
            if name in run.columns:
                ax.plot(run.time, run.columns[name], color=color, lw=0.9,
                        label=f"{name}: {run.scenario.name}" if twin is not None else name)
        ax.set_ylabel(f"{name} ({result.units.get(name, '1')})", fontsize="small")
        ax.legend(loc="best", fontsize="x-small")
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_title(_title(result))
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def figures(result: RunResult, twin: RunResult | None = None,
            bound: dict[str, Any] | None = None) -> dict[str, Figure]:
    """The Figures of ``result.scenario.plots.figures`` that the run has signals for,
    by figure name (position, error, voltage, signals)."""
    make = {"position": lambda: position_figure(result, twin),
            "error": lambda: error_figure(result, twin, bound),
            "voltage": lambda: voltage_figure(result, twin),
            "signals": lambda: signals_figure(result, twin)}
    out = {}
    for name in result.scenario.plots.figures:
        fig = make[name]()
        if fig is not None:
            out[name] = fig
    return out


def legend_labels(fig: Figure) -> list[str]:
    """Every legend entry of a Figure, panel by panel."""
    return [t.get_text() for ax in fig.axes if ax.get_legend() is not None
            for t in ax.get_legend().get_texts()]


def plot_run(result: RunResult, out: Path, twin: RunResult | None = None,
             bound: dict[str, Any] | None = None) -> tuple[dict[str, Path], dict[str, Any]]:
    """Save the run's figures into ``out`` (``<figure>.png``); (name -> path, as
    summary.json's "files" names them: plot_position...; summary.json's "plots": per
    figure its file and legend labels, the twin, the guarantee's bound drawn or why not)."""
    plt = _pyplot()
    files: dict[str, Path] = {}
    info: dict[str, Any] = {"figures": {}, "versus": None if twin is None else {
        "scenario": twin.scenario.name, "source": twin.scenario.source,
        "kind": twin.kind, "completed": twin.completed}}
    for name, fig in figures(result, twin, bound).items():
        path = out / f"{name}.png"
        info["figures"][name] = {"file": path.name, "legend": legend_labels(fig)}
        try:
            fig.savefig(path, dpi=100)
        finally:
            plt.close(fig)
        files[f"plot_{name}"] = path
    if bound is not None:
        info["guarantee_bound"] = {k: v for k, v in bound.items()
                                   if k not in ("time", "bound_y")}
    return files, info


def plot_compare(
    t: np.ndarray, y_cosim: np.ndarray, y_ref: np.ndarray, name: str, out: Path
) -> Path:
    """compare.png: co-simulated and reference y, and their difference."""
    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    a1.plot(t, y_ref * 1e3, label="monolithic reference")
    a1.plot(t, y_cosim * 1e3, "--", label="co-simulation")
    a1.set(ylabel="y (mm)", title=f"{name}: co-simulation vs reference")
    a1.legend(loc="best")
    a2.plot(t, (y_cosim - y_ref) * 1e3)
    a2.set(xlabel="time (s)", ylabel="dy (mm)")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    path = out / "compare.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
