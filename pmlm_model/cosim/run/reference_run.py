"""A scenario mapped onto the monolithic continuous-time reference (``pmlm reference``).

FMU parameter names are the core's field names, so the mapping is by name; the
plant's y0/y_dot0 go to ClosedLoop, its numerics (h_int, integrator,
tolerance) have no meaning here, and the
disturbance's start times string becomes a tuple.
"""

from __future__ import annotations

import time

import numpy as np

from ...analysis.monolithic import ClosedLoop, simulate
from ...core import PMLMError, PulseTrain
from ..engine.progress import TimeBar
from ..engine.results import RunResult, evaluate
from ..errors import RunFailure
from ..scenario.fmu_types import CONTROLLER, DISTURBANCE, FMU_TYPES, PLANT, TRAJECTORY, UNITS
from ..scenario.scenario_file import Scenario, ScenarioError, model_parameters, standard_connections


def closed_loop(sc: Scenario) -> ClosedLoop:
    """The ClosedLoop of a scenario; it must be the standard loop of one FMU per type."""
    names = {t: sc.instance_of(t) for t in (PLANT, CONTROLLER, TRAJECTORY, DISTURBANCE)}
    for t in (PLANT, CONTROLLER, TRAJECTORY):
        if names[t] is None:
            raise ScenarioError(sc.source, "fmus", f"exactly one {t} for the monolithic reference")
    if len(sc.fmus) != sum(n is not None for n in names.values()) or \
            set(sc.connections) != set(standard_connections(sc.fmus)):
        raise ScenarioError(sc.source, "connections",
                            "the standard closed loop for the monolithic reference")
    plant = sc.fmus[names[PLANT]]
    try:
        return ClosedLoop(
            plant=model_parameters(plant),
            controller=model_parameters(sc.fmus[names[CONTROLLER]]),
            trajectory=model_parameters(sc.fmus[names[TRAJECTORY]]),
            disturbance=(model_parameters(sc.fmus[names[DISTURBANCE]])
                         if names[DISTURBANCE] is not None else PulseTrain()),
            y0=float(plant.parameters.get("y0", 0.0)),
            y_dot0=float(plant.parameters.get("y_dot0", 0.0)),
        )
    except PMLMError as exc:
        raise ScenarioError(sc.source, "fmus", f"valid parameters ({exc})") from None


def max_abs_dy(cos: RunResult, ref: RunResult, signal: str) -> tuple[float, float]:
    """max |y_cosim - y_reference| of ``signal`` over the co-simulation's samples, and when.

    The reference is interpolated linearly onto the co-simulation's times; nan if
    either run recorded nothing of the signal.
    """
    n = cos.time.size
    if n == 0 or signal not in cos.columns or signal not in ref.columns or ref.time.size == 0:
        return float("nan"), float("nan")
    t = cos.time
    dy = np.abs(cos.columns[signal] - np.interp(t, ref.time, ref.columns[signal]))
    if not np.isfinite(dy).any():
        return float("nan"), float("nan")
    i = int(np.nanargmax(dy))
    return float(dy[i]), float(t[i])


def attach_reference_dy(cos: RunResult, ref: RunResult) -> RunResult:
    """Put max |dy| against ``ref`` into ``cos`` (summary.json) and re-evaluate its checks."""
    dy, at = max_abs_dy(cos, ref, cos.scenario.checks.signal)
    cos.extra["reference_max_abs_dy"] = dy
    cos.extra["reference_max_abs_dy_time"] = at
    return evaluate(cos)


def run_reference(sc: Scenario, progress: bool = False) -> RunResult:
    """Solve the scenario's closed loop with scipy; columns named like the master's.
    ``progress``: a bar over the simulated time on a terminal (cosim/engine/progress.py)."""
    loop = closed_loop(sc)
    ex, opt = sc.experiment, sc.reference
    dt_out = opt.dt_out or ex.step * ex.decimation
    wall = time.perf_counter()
    cols: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    error = None
    t = np.empty(0)
    nfev = 0
    try:
        with TimeBar(ex.start, ex.stop, f"{sc.name} reference", quiet=not progress) as bar:
            r = simulate(loop, ex.stop, ex.start, dt_out, opt.method, opt.rtol, opt.atol,
                         progress=bar if bar.active else None)
        t, nfev = r.t, r.nfev
        for inst in sc.fmus.values():
            for var in FMU_TYPES[inst.type].outputs:
                key = f"{inst.name}.{var}"
                cols[key] = r.series[var]
                units[key] = UNITS.get(var, "1")
    except (PMLMError, RuntimeError) as exc:
        error = RunFailure("reference", f"solve_ivp({opt.method})", ex.start, "error", str(exc))
    wall = time.perf_counter() - wall
    res = RunResult(
        scenario=sc, kind="reference", time=t, columns=cols, units=units, steps=nfev,
        wall_time_s=wall, algorithm=opt.method, step=None,
        t_end=float(t[-1]) if t.size else ex.start, error=error,
        extra={"reference": {"method": opt.method, "rtol": opt.rtol, "atol": opt.atol,
                             "nfev": nfev, "dt_out": dt_out},
               # the reference compared with itself (the max_dy check of a scenario)
               "reference_max_abs_dy": 0.0 if error is None else float("nan"),
               "reference_max_abs_dy_time": ex.start},
    )
    return evaluate(res)
