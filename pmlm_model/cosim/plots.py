"""PNG plots like the paper's figures: position with reference and bounds (with their values),
error (linear and |e| on a log scale with the ultimate error), voltage."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .results import RunResult


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _position(plt, result: RunResult, t, y, yr, title: str, path: Path) -> None:
    """position.png: y, y_ref and the bounds, each with its value (and the margin)."""
    ch, m = result.scenario.checks, result.metrics
    fig, ax = plt.subplots(figsize=(7, 3.8))
    ax.plot(t, y * 1e3, label="y")
    if yr is not None:
        ax.plot(t, yr * 1e3, "--", label="y_ref")
    if ch.y_bounds is not None:
        lo, hi = ch.y_bounds
        ax.axhline(hi * 1e3, color="r", lw=0.9, ls=":", label=f"y_max = {hi * 1e3:g} mm")
        ax.axhline(lo * 1e3, color="m", lw=0.9, ls=":", label=f"y_min = {lo * 1e3:g} mm")
        if m is not None and np.isfinite(m.bound_margin):
            title += (f"\nbounds kept, margin {m.bound_margin * 1e3:.3f} mm"
                      if m.bound_margin > 0
                      else f"\nbound crossed by {-m.bound_margin * 1e3:.3f} mm")
    ax.set(xlabel="time (s)", ylabel="position (mm)", title=title)
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _error(plt, result: RunResult, t, e, title: str, path: Path) -> None:
    """error.png: e = y - y_ref (mm) on a linear scale, and |e| on a log scale, where the
    ultimate error (max |e| over the final window, shaded) and its limit are visible."""
    ch, m = result.scenario.checks, result.metrics
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True,
                                 gridspec_kw={"height_ratios": [1, 1.3]})
    a1.plot(t, e * 1e3)
    a1.set(ylabel="y - y_ref (mm)", title=title)
    ae = np.abs(e) * 1e3
    positive = ae[np.isfinite(ae) & (ae > 0)]
    floor = max(float(positive.min()) if positive.size else 1e-9, 1e-9)
    a2.semilogy(t, np.maximum(ae, floor), lw=0.8, label="|y - y_ref|")
    if m is not None and np.isfinite(m.ultimate_error):
        a2.axvspan(m.final_window_start, t[-1], color="0.85", zorder=0)
        a2.axhline(m.ultimate_error * 1e3, color="g", lw=0.9, ls="--",
                   label=f"ultimate error {m.ultimate_error * 1e3:.3g} mm "
                         f"(t >= {m.final_window_start:.3g} s)")
    if ch.ultimate_error is not None:
        a2.axhline(ch.ultimate_error * 1e3, color="r", lw=0.9, ls=":",
                   label=f"limit {ch.ultimate_error * 1e3:.3g} mm")
    if result.scenario.paper_says and "0.02 mm" in result.scenario.paper_says:
        a2.axhline(0.02, color="k", lw=0.8, ls="-.", label="paper: 0.02 mm")
    a2.set(xlabel="time (s)", ylabel="|e| (mm, log)")
    a2.legend(loc="best", fontsize="small")
    for a in (a1, a2):
        a.grid(True, alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_run(result: RunResult, out: Path) -> dict[str, Path]:
    """position.png, error.png and voltage.png of one run; returns name -> path."""
    plt = _pyplot()
    ch = result.scenario.checks
    t = result.time
    y = result.columns.get(ch.signal)
    yr = result.columns.get(ch.trajectory)
    v = result.columns.get(ch.voltage) if ch.voltage else None
    files: dict[str, Path] = {}
    title = f"{result.scenario.name} ({result.kind})"
    if y is not None:
        files["plot_position"] = out / "position.png"
        _position(plt, result, t, y, yr, title, files["plot_position"])
        if yr is not None:
            files["plot_error"] = out / "error.png"
            _error(plt, result, t, y - yr, title, files["plot_error"])
    if v is not None:
        fig, ax = plt.subplots(figsize=(7, 3.0))
        ax.plot(t, v)
        if np.nanmax(np.abs(v)) > 1e3:
            ax.set_yscale("symlog", linthresh=100.0)
        ax.set(xlabel="time (s)", ylabel="voltage v (V)", title=title)
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        files["plot_voltage"] = out / "voltage.png"
        fig.savefig(files["plot_voltage"], dpi=100)
        plt.close(fig)
    return files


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
