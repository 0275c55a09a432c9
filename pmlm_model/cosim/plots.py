"""PNG plots like the paper's figures: position with reference and bounds, error, voltage."""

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
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot(t, y * 1e3, label="y")
        if yr is not None:
            ax.plot(t, yr * 1e3, "--", label="y_ref")
        if ch.y_bounds is not None:
            for b in ch.y_bounds:
                ax.axhline(b * 1e3, color="r", lw=0.8, ls=":")
            ax.plot([], [], "r:", label="bounds")
        ax.set(xlabel="time (s)", ylabel="position (mm)", title=title)
        ax.legend(loc="best")
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        files["plot_position"] = out / "position.png"
        fig.savefig(files["plot_position"], dpi=100)
        plt.close(fig)
        if yr is not None:
            fig, ax = plt.subplots(figsize=(7, 3.0))
            ax.plot(t, (y - yr) * 1e3)
            ax.set(xlabel="time (s)", ylabel="tracking error y - y_ref (mm)", title=title)
            ax.grid(True, alpha=0.3)
            fig.tight_layout()
            files["plot_error"] = out / "error.png"
            fig.savefig(files["plot_error"], dpi=100)
            plt.close(fig)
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
