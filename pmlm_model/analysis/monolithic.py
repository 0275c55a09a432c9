"""Monolithic continuous-time reference: the closed loop as one ODE, solved by scipy.

Plant, controller, trajectory and disturbance are the core's functions, composed
into one right-hand side; nothing is held between samples, so this is the
continuous-time system whose claims the paper makes. It tells numerical
(co-simulation) error from model error.

With the constrained controller the state is integrated in the transformed
coordinates (x, xd) of eq (8)/(11): the same ODE, but a trial step of the
solver can never leave (y_min, y_max), where the law is undefined.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..core import (
    ControllerParams,
    PlantParams,
    PulseTrain,
    Trajectory,
    accel_to_x,
    acceleration,
    check_mass,
    control,
    friction_force,
    mass,
    ripple_force,
    to_x,
    to_y,
    vel_to_x,
    vel_to_y,
)
from ..interfaces import output_units
from .metrics import Metrics, compute_metrics


@dataclass(frozen=True)
class ClosedLoop:
    """Everything that defines one closed-loop run (the four FMUs' blocks)."""

    plant: PlantParams = field(default_factory=PlantParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    trajectory: Trajectory = field(default_factory=Trajectory)
    disturbance: PulseTrain = field(default_factory=PulseTrain)
    y0: float = 0.0
    y_dot0: float = 0.0


@dataclass
class MonolithicResult:
    """Time series (numpy arrays, one value per output time) and run statistics."""

    t: np.ndarray
    series: dict[str, np.ndarray]
    metrics: Metrics
    nfev: int
    wall_time_s: float
    method: str

    def __getitem__(self, name: str) -> np.ndarray:
        return self.t if name == "time" else self.series[name]


#: Units of the recorded series (same names as the FMU outputs, from their interface tables).
UNITS = output_units()


def _rhs(loop: ClosedLoop):
    p, cp, ref, dist = loop.plant, loop.controller, loop.trajectory, loop.disturbance
    lo, hi = cp.y_min, cp.y_max

    def plant_y(t: float, y: float, yd: float) -> float:
        u = control(cp, y, yd, *ref.evaluate(t))
        return acceleration(p, t, y, yd, u.v, dist.force(t))

    if not cp.constrained:
        def rhs(t: float, z: np.ndarray) -> list[float]:
            y, yd = float(z[0]), float(z[1])
            return [yd, plant_y(t, y, yd)]
        return rhs

    def rhs_x(t: float, z: np.ndarray) -> list[float]:
        x, xd = float(z[0]), float(z[1])
        y, yd = to_y(x, lo, hi), vel_to_y(x, xd, lo, hi)
        return [xd, accel_to_x(x, xd, yd, plant_y(t, y, yd), lo, hi)]
    return rhs_x


def simulate(
    loop: ClosedLoop,
    t_stop: float,
    t_start: float = 0.0,
    dt_out: float = 1e-3,
    method: str = "Radau",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_step: float = math.inf,
    progress: Callable[[float], None] | None = None,
) -> MonolithicResult:
    """Solve the closed loop on [t_start, t_stop] and sample it every ``dt_out``.

    ``method`` is any solve_ivp method; the stiff ones (Radau, BDF, LSODA) are
    the ones that work near the bound. The run is split at the trajectory's and
    the disturbance's breakpoints. Each segment's mass is checked over the whole
    segment before it is solved (``core.check_mass``, as the plant FMU checks a
    doStep), so a mass m(t) <= 0 raises MassError whatever the solver would have
    done near it. Raises the core's errors (MassError, BoundError) unchanged, and
    RuntimeError if the solver fails. ``progress``: called with the time of every
    right-hand side evaluation (a progress bar; it changes nothing of the solution).
    """
    from scipy.integrate import solve_ivp  # here: importing this module needs no scipy

    if not t_stop > t_start:
        raise ValueError(f"t_stop = {t_stop!r} must be > t_start = {t_start!r}")
    if not dt_out > 0.0:
        raise ValueError(f"dt_out = {dt_out!r} must be > 0")
    cp = loop.controller
    lo, hi = cp.y_min, cp.y_max
    n = int(round((t_stop - t_start) / dt_out))
    t_out = t_start + dt_out * np.arange(n + 1)
    t_out[-1] = t_stop
    if cp.constrained:
        x0 = to_x(loop.y0, lo, hi, "y0")
        z = np.array([x0, vel_to_x(x0, loop.y_dot0, lo, hi)])
    else:
        z = np.array([loop.y0, loop.y_dot0])
    cuts = sorted(
        {b for b in (*loop.trajectory.breakpoints(), *loop.disturbance.breakpoints())
         if t_start < b < t_stop}
    )
    edges = [t_start, *cuts, t_stop]
    rhs = _rhs(loop)
    if progress is not None:
        rhs = _reporting(rhs, progress)
    states = np.empty((t_out.size, 2))
    nfev = 0
    wall = time.perf_counter()
    for a, b in zip(edges[:-1], edges[1:]):
        check_mass(loop.plant, a, b)  # decided by the model, not by where the solver stalls
        last = b == t_stop
        mask = (t_out >= a) & ((t_out <= b) if last else (t_out < b))
        t_seg = t_out[mask]
        with_end = t_seg.size == 0 or t_seg[-1] < b
        t_eval = np.append(t_seg, b) if with_end else t_seg
        sol = solve_ivp(
            rhs, (a, b), z, method=method, t_eval=t_eval, rtol=rtol, atol=atol,
            max_step=max_step,
        )
        if sol.status != 0:
            raise RuntimeError(f"{method} failed on [{a}, {b}] s: {sol.message}")
        nfev += sol.nfev
        states[mask] = sol.y[:, : t_seg.size].T
        z = sol.y[:, -1]
    wall = time.perf_counter() - wall
    if cp.constrained:
        xs, xds = states[:, 0], states[:, 1]
        ys = np.array([to_y(float(x), lo, hi) for x in xs])
        yds = np.array([vel_to_y(float(x), float(xd), lo, hi) for x, xd in zip(xs, xds)])
    else:
        ys, yds = states[:, 0].copy(), states[:, 1].copy()
    series = _record(loop, t_out, ys, yds)
    m = compute_metrics(t_out, ys, series["y_ref"], series["v"], lo, hi)
    return MonolithicResult(t_out, series, m, nfev, wall, method)


def _reporting(rhs: Callable[[float, np.ndarray], list[float]],
               progress: Callable[[float], None]) -> Callable[[float, np.ndarray], list[float]]:
    def reporting(t: float, z: np.ndarray) -> list[float]:
        progress(t)
        return rhs(t, z)

    return reporting


def _record(
    loop: ClosedLoop, t: np.ndarray, y: np.ndarray, yd: np.ndarray
) -> dict[str, np.ndarray]:
    """Every recorded signal at the output times, from the core functions."""
    p, cp = loop.plant, loop.controller
    names = ("y_ddot", "y_ref", "y_ref_dot", "y_ref_ddot", "v", "e", "x", "x_ref",
             "rho", "h_stable", "F_ext", "F_fric", "F_ripple", "m_actual")
    out = {k: np.empty(t.size) for k in names}
    for i, (ti, yi, ydi) in enumerate(zip(t.tolist(), y.tolist(), yd.tolist())):
        r = loop.trajectory.evaluate(ti)
        u = control(cp, yi, ydi, *r)
        f = loop.disturbance.force(ti)
        row = (acceleration(p, ti, yi, ydi, u.v, f), *r, u.v, u.e, u.x, u.x_ref,
               u.rho, u.h_stable, f, friction_force(p, ydi), ripple_force(p, yi), mass(p, ti))
        for k, val in zip(names, row):
            out[k][i] = val
    return {"y": y, "y_dot": yd, **out}
