"""Parameter checks at load: each FMU instance as the core validates it, and the
combinations across instances the core cannot run.

Every check is the core's own (``core.ParameterError``, ``MassError``, ``BoundError``):
what an FMU would refuse at initialisation, or a run would stop on at its first step
or later, is bad input found before anything runs (exit 2, the key named):

- an instance's parameters: ``PlantParams``, ``ControllerParams`` (y_min < y_max),
  ``Trajectory``, ``PulseTrain``, the plant's numerics (``core.check_numerics``);
- the plant's mass m(t) = m + dm_amp sin(dm_freq t) > 0 over the run (``check_mass``);
- each trajectory evaluable over the run (``Trajectory.extremes_between``), each
  controller's first output (``core.control`` at the initial state) finite;
- a constrained controller (eq 8-12 need y strictly inside (y_min, y_max)): the
  plant's y0 that feeds its ``y`` and the trajectory that feeds its ``y_ref``, over
  the run, strictly inside its bounds (``to_x``).

Controller bounds that differ from ``[checks] y_bounds`` are legal (a check may be
stricter than the barrier) but likely a slip: ``bound_warnings`` says so, one line.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import fields
from typing import Any

from ..errors import ScenarioError
from .fmu_types import CONTROLLER, PLANT, TRAJECTORY


class CombinationError(ScenarioError):
    """Values that are each valid but that the core cannot run together (bad input for a
    scenario; for one sample of a campaign or one grid point of a sweep, a failed row)."""


#: (instance, parameter names involved) -> (source, key) to name in the error: the first
#: of the names set on the command line (source COMMAND_LINE), else in the file.
Where = Callable[[str, tuple[str, ...]], tuple[str, str]]
#: The source of command-line overrides in errors.
COMMAND_LINE = "command line"


def start_value(type_name: str, pname: str) -> Any:
    """The FMU's default (start value) of a parameter."""
    from ...interfaces import variables

    return next(v.start for v in variables(type_name) if v.name == pname)


def value(inst: Any, pname: str) -> Any:
    """A parameter of an instance: its scenario value, else the FMU's default."""
    return inst.parameters.get(pname, start_value(inst.type, pname))


def model_parameters(inst: Any) -> Any:
    """The core's parameter object of an instance (PlantParams, ControllerParams,
    Trajectory or PulseTrain); the plant FMU's numerics and initial state (h_int,
    integrator, tolerance, y0, y_dot0) are not part of it. Raises the core's
    PMLMError for values the core rejects."""
    from ...core import ControllerParams, PlantParams, PulseTrain, Trajectory
    from ...core.disturbance import parse_times

    p = dict(inst.parameters)
    if inst.type == PLANT:
        model = {f.name for f in fields(PlantParams) if f.init}
        return PlantParams(**{k: v for k, v in p.items() if k in model})
    if inst.type == CONTROLLER:
        return ControllerParams(**p)
    if inst.type == TRAJECTORY:
        return Trajectory(**p)
    if "start_times" in p:
        p["start_times"] = parse_times(p["start_times"])
    return PulseTrain(**p)


def check_instance(src: str, key: str, inst: Any) -> None:
    """The instance's parameters as the core validates them (the FMU would refuse them at
    initialisation): a bad value or combination is bad input, found before anything runs."""
    from ...core import PMLMError, check_numerics

    try:
        if inst.type == PLANT:
            check_numerics(value(inst, "h_int"), value(inst, "integrator"),
                           value(inst, "tolerance"))
        model_parameters(inst)
    except PMLMError as exc:
        field = getattr(exc, "field", None)
        raise ScenarioError(src, f"{key}.{field}" if field else key,
                            f"valid {inst.type} parameters ({exc})") from None


def _feeds(connections: Iterable[Any], fmus: dict[str, Any], src_type: str, src_var: str,
           dst: str, dst_var: str) -> list[str]:
    """The instances of ``src_type`` whose ``src_var`` drives ``dst.dst_var``."""
    return [c.src for c in connections if c.dst == dst and c.dst_var == dst_var
            and c.src_var == src_var and fmus[c.src].type == src_type]


def _culprit(where: Where, *candidates: tuple[str, tuple[str, ...]]) -> tuple[str, str]:
    """The key to name among (instance, names) candidates: the first set on the command
    line (the change that made the combination bad), else the first candidate's."""
    keys = [where(inst, names) for inst, names in candidates]
    return next((k for k in keys if k[0] == COMMAND_LINE), keys[0])


def check_combinations(fmus: dict[str, Any], connections: Iterable[Any], start: float,
                       stop: float, where: Where) -> None:
    """Refuse what the core cannot run over [start, stop] (CombinationError, the key named
    by ``where``): a trajectory it cannot evaluate, a plant mass that reaches 0, a
    controller output that is not finite at the start, a constrained controller fed a y0
    or a trajectory outside its open interval (y_min, y_max)."""
    from ...core import BoundError, MassError, check_mass, to_x

    connections = tuple(connections)
    ranges: dict[str, tuple[float, float]] = {}
    for name, inst in fmus.items():
        if inst.type == TRAJECTORY:
            try:  # what the FMU evaluates at every step (sin of inf, a rise time of 1e-320)
                ranges[name] = model_parameters(inst).extremes_between(start, stop)
            except (ArithmeticError, ValueError) as exc:
                src, key = where(name, ("omega", "rise_time", "t0", "amplitude", "offset"))
                raise CombinationError(src, key, f"a trajectory the core can evaluate over "
                                       f"the run [{start!r}, {stop!r}] s ({exc})") from None
    for name, inst in fmus.items():
        if inst.type == PLANT:
            try:
                check_mass(model_parameters(inst), start, stop)
            except MassError as exc:
                src, key = where(name, ("dm_amp", "m", "dm_freq"))
                raise CombinationError(src, key, "a plant mass m(t) > 0 over the run "
                                       f"[{start!r}, {stop!r}] s ({exc})") from None
        if inst.type == CONTROLLER:
            _check_first_output(name, inst, fmus, connections, start, where)
        if inst.type != CONTROLLER or not value(inst, "constrained"):
            continue
        cp = model_parameters(inst)
        lo, hi = cp.y_min, cp.y_max
        interval = f"inside the open interval (y_min, y_max) = ({lo!r}, {hi!r}) m of {name}"
        for plant in _feeds(connections, fmus, PLANT, "y", name, "y"):
            y0 = float(value(fmus[plant], "y0"))
            try:
                to_x(y0, lo, hi, f"{plant}.y0")
            except BoundError:
                src, key = _culprit(where, (plant, ("y0",)), (name, ("y_min", "y_max")))
                raise CombinationError(src, key, f"an initial position {interval} (the "
                                       "constrained law, eq 8, is undefined outside it)",
                                       y0) from None
        for traj in _feeds(connections, fmus, TRAJECTORY, "y_ref", name, "y_ref"):
            t_lo, t_hi = ranges[traj]
            if not (lo < t_lo and t_hi < hi):
                src, key = _culprit(where, (traj, ("amplitude", "offset", "kind", "omega",
                                                   "t0", "rise_time")),
                                    (name, ("y_min", "y_max")))
                raise CombinationError(src, key, f"a trajectory {interval} over the run "
                                       f"[{start!r}, {stop!r}] s (eq 9 is undefined outside "
                                       "it)", f"values from {t_lo!r} to {t_hi!r} m") from None


def _check_first_output(name: str, inst: Any, fmus: dict[str, Any], connections: tuple,
                        start: float, where: Where) -> None:
    """The controller's output at ``start`` in the standard loop (plant y0, y_dot0 and the
    trajectory's value there), computed as the FMU will: finite, else CombinationError
    (a bound interval whose width overflows, gains that make v infinite)."""
    from ...core import BoundError, control

    plants = _feeds(connections, fmus, PLANT, "y", name, "y")
    trajs = _feeds(connections, fmus, TRAJECTORY, "y_ref", name, "y_ref")
    if len(plants) != 1 or len(trajs) != 1:
        return
    plant = fmus[plants[0]]
    ref = model_parameters(fmus[trajs[0]]).evaluate(start)
    try:
        out = control(model_parameters(inst), float(value(plant, "y0")),
                      float(value(plant, "y_dot0")), *ref)
    except BoundError:
        return  # named with its key by the bound checks
    except (ArithmeticError, ValueError) as exc:
        out, why = None, str(exc)
    else:
        why = ", ".join(f"{k} = {v!r}" for k, v in out._asdict().items()
                        if not math.isfinite(v))
    if out is None or why:
        src, key = where(name, ("y_min", "y_max", "Kp", "Kv", "S", "gamma", "m_n", "R_n",
                                "kf_n"))
        raise CombinationError(src, key, f"parameters whose control output the core can "
                               f"compute at t = {start!r} s (eq 25 gives {why})") from None


def bound_warnings(fmus: dict[str, Any], connections: Iterable[Any],
                   y_bounds: tuple[float, float] | None, signal: str) -> list[str]:
    """One line per constrained controller whose (y_min, y_max) differ from
    ``checks.y_bounds`` on the signal it is fed (legal, likely a slip)."""
    if y_bounds is None or not signal:
        return []
    plant, _, var = signal.partition(".")
    out = []
    for name, inst in fmus.items():
        if inst.type != CONTROLLER or not value(inst, "constrained"):
            continue
        if plant not in _feeds(connections, fmus, PLANT, var, name, "y"):
            continue
        cp = model_parameters(inst)
        if (cp.y_min, cp.y_max) != tuple(y_bounds):
            out.append(f"the bounds of {name} (y_min, y_max) = ({cp.y_min!r}, {cp.y_max!r}) m "
                       f"differ from checks.y_bounds = [{y_bounds[0]!r}, {y_bounds[1]!r}] m")
    return out
