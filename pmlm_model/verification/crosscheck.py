"""Export the FMUs in the FMI Cross-Check layout, with expected outputs from the core.

``export_crosscheck(dest)`` writes, for each FMU and for the closed-loop container FMU
of a fixed-step scenario (default ``quickstart``)::

    DEST/fmus/2.0/cs/<platform>/pmlm-model/<version>/<Model>/
        <Model>.fmu        the FMU
        <Model>_in.csv     input signals (FMUs with inputs only)
        <Model>_ref.csv    the expected outputs on the output grid
        <Model>_ref.opt    StartTime, StopTime, StepSize, RelTol
        README.md          what is exercised and how the expected outputs were computed

The expected outputs are never the FMU's own; they come from ``pmlm_model.core`` and
scipy, with the FMU's default parameters (= the core's defaults):

- PMLMPlant: eq (1)-(6) solved by Radau (rtol 1e-10), restarted at every grid point
  with the inputs held over the step, as a co-simulation FMU sees them. So the
  artefact checks the FMU's integration inside a step (by default error-controlled
  RODAS3 sub-steps, ``core.plant_step``) as well as its wiring.
- PMLMPlant, FMI 3.0 Model Exchange (``plant_me_case``): a staircase of inputs whose
  steps sit on duplicated time stamps of the ``_in.csv`` file, which fmpy's Model
  Exchange loop takes as input events (it stops its solver there and sets the new
  value); between them the inputs are constant, so the same Radau solve per grid step
  is exactly what the host's solver integrates.
- RobustBoundedController: ``core.control`` (eq 25) on the held inputs.
- Trajectory, Disturbance: ``core.Trajectory`` / ``core.PulseTrain``.
- The container: the monolithic continuous-time closed loop (``monolithic.simulate``,
  Radau rtol 1e-10). The container couples its components by a zero-order hold at
  the scenario's step, so its outputs differ from the continuous loop by the
  coupling error; the export replays that coupling on the core (the sampled loop,
  the plant stepped as the FMU steps it) and keeps only variables whose coupling
  error lies inside fmpy's band at every sample (see ``coupling_error``).

Hold semantics (FMI 2.0 co-simulation): an importer sets the inputs at t_k, calls
doStep(t_k, h) and reads the outputs at t_k+1 before setting the next inputs, so
the outputs at t_k+1 are computed with the inputs of t_k. The input files are
sampled on the communication grid, so linear interpolation between their rows
(the cross-check rule) gives exactly the held values.
"""

from __future__ import annotations

import math
import shutil
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

from .. import __version__, core
from ..analysis.sampled import LoopError, PlantNumerics, zoh_loop
from ..cosim.scenario.scenario_file import Scenario, load_scenario, resolve_scenario

__all__ = [
    "CONTAINER_VARIABLES",
    "CrossCheckError",
    "Case",
    "RefOptions",
    "TOOL_NAME",
    "container_case",
    "controller_case",
    "coupling_error",
    "disturbance_case",
    "export_crosscheck",
    "model_dir",
    "plant_case",
    "plant_me_case",
    "trajectory_case",
    "write_case",
]

TOOL_NAME = "pmlm-model"
FMI_VERSION = "2.0"
FMI_TYPE = "cs"
#: Tolerances of the scipy solves behind the expected outputs.
RTOL, ATOL = 1e-10, 1e-12
#: fmpy's band (validate_signal): 10 % of the expected signal's range, +-10 of 1000 band samples.
BAND_DY = 0.1
#: The default scenario of the container FMU (stable at its fixed step).
CONTAINER_SCENARIO = "quickstart"
#: Container outputs in its expected outputs (the others are discussed in its README).
CONTAINER_VARIABLES = (
    "plant.y", "plant.y_dot", "plant.y_ddot", "controller.x", "controller.rho",
    "controller.h_stable", "trajectory.y_ref",
)
#: Rows of an expected-outputs file: the cross-check tools flag more than 1000 samples.
MAX_ROWS = 1001
#: The plant's integrators, by its parameter ``integrator``.
_INTEGRATOR = {core.RK4: "RK4", core.RODAS3: "RODAS3"}


class CrossCheckError(RuntimeError):
    """A cross-check case cannot be exported (e.g. its coupling error leaves the band)."""


@dataclass(frozen=True)
class RefOptions:
    """The ``_ref.opt`` file: start, stop, communication step (s), the expected outputs' rtol."""

    start: float
    stop: float
    step: float
    rel_tol: float = RTOL

    def grid(self) -> np.ndarray:
        """The output grid start + k*step (k = 0..n), computed as fmpy computes it."""
        n = int(round((self.stop - self.start) / self.step))
        t = np.array([self.start + k * self.step for k in range(n + 1)])
        t[-1] = self.stop
        return t

    def text(self) -> str:
        return (f"StartTime, {self.start!r}\nStopTime, {self.stop!r}\n"
                f"StepSize, {self.step!r}\nRelTol, {self.rel_tol!r}\n")


@dataclass
class Case:
    """One cross-check model: its FMU, options, inputs, expected outputs and README text."""

    model: str
    fmu: Path
    opt: RefOptions
    inputs: dict[str, np.ndarray] | None  #: name -> samples on opt.grid() (no time)
    expected: dict[str, np.ndarray]  #: output name -> samples on opt.grid() (no time)
    readme: str
    fmi_version: str = FMI_VERSION
    fmi_type: str = FMI_TYPE  #: "cs" or "me" (FMI 3.0 Model Exchange)
    #: the ``_in.csv`` rows when they are not ``inputs`` on the grid: (time, name ->
    #: values), a time repeated where an input steps (an input event)
    input_rows: tuple[np.ndarray, dict[str, np.ndarray]] | None = None


def held(u: np.ndarray) -> np.ndarray:
    """The input value an output at t_k is computed with: u(t_k-1), and u(t_0) at t_0."""
    return np.concatenate([u[:1], u[:-1]])


def _cos_ramp(t: np.ndarray, a: float, b: float) -> np.ndarray:
    """0 before a, 1 after b, a half cosine in between (C1)."""
    s = np.clip((t - a) / (b - a), 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(math.pi * s))


def _pulse(t: np.ndarray, start: float, width: float, peak: float) -> np.ndarray:
    """A raised-cosine pulse of ``peak`` over [start, start + width)."""
    tau = t - start
    inside = (tau >= 0.0) & (tau < width)
    return np.where(inside, peak * 0.5 * (1.0 - np.cos(2.0 * math.pi * tau / width)), 0.0)


# -- the cases ----------------------------------------------------------------------


def _plant_solution(t: np.ndarray, v: np.ndarray, f_ext: np.ndarray,
                     p: core.PlantParams) -> tuple[list[float], list[float]]:
    """y, y_dot on the grid ``t``: eq (1)-(6) by Radau over each grid step [t_k, t_k+1]
    with the inputs v[k], f_ext[k] constant over it, from rest at y = 0."""
    from scipy.integrate import solve_ivp

    y, yd = 0.0, 0.0
    ys, yds = [y], [yd]
    for k in range(t.size - 1):
        vk, fk = float(v[k]), float(f_ext[k])

        def rhs(tt: float, z: np.ndarray, vk: float = vk, fk: float = fk) -> list[float]:
            return [z[1], core.acceleration(p, tt, float(z[0]), float(z[1]), vk, fk)]

        sol = solve_ivp(rhs, (float(t[k]), float(t[k + 1])), [y, yd], method="Radau",
                        rtol=RTOL, atol=ATOL)
        if sol.status != 0:
            raise CrossCheckError(f"PMLMPlant expected outputs: Radau failed at t = {t[k]}: "
                                  f"{sol.message}")
        y, yd = float(sol.y[0, -1]), float(sol.y[1, -1])
        ys.append(y)
        yds.append(yd)
    return ys, yds


def _plant_outputs(p: core.PlantParams, t: np.ndarray, ys: list[float], yds: list[float],
                   v: np.ndarray, f_ext: np.ndarray) -> dict[str, np.ndarray]:
    """The plant's expected outputs on the grid from its states (ys, yds); y_ddot with the
    inputs ``v``, ``F_ext`` given per grid point."""
    return {
        "y": np.array(ys),
        "y_dot": np.array(yds),
        "y_ddot": np.array([core.acceleration(p, float(ti), a, b, float(c), float(d))
                            for ti, a, b, c, d in zip(t, ys, yds, v, f_ext)]),
        "F_fric": np.array([core.friction_force(p, b) for b in yds]),
        "F_ripple": np.array([core.ripple_force(p, a) for a in ys]),
        "m_actual": np.array([core.mass(p, float(ti)) for ti in t]),
    }


def plant_case(fmu: Path) -> Case:
    """PMLMPlant: a voltage profile through zero velocity and a push, expected outputs by Radau."""
    opt = RefOptions(0.0, 1.0, 1e-3)
    t = opt.grid()
    # +90 V (above the breakaway voltage R*fs/kf = 44.8 V), reversal to -90 V through
    # zero velocity, back to 0 V (the carriage sticks), then a 12 N push (> fs = 8 N)
    # from rest that breaks it away and lets it stick again
    v = 90.0 * _cos_ramp(t, 0.0, 0.05) - 180.0 * _cos_ramp(t, 0.30, 0.45) \
        + 90.0 * _cos_ramp(t, 0.70, 0.80)
    f_ext = _pulse(t, 0.85, 0.10, 12.0)
    p = core.PlantParams()
    ys, yds = _plant_solution(t, v, f_ext, p)
    vh, fh = held(v), held(f_ext)
    ref = _plant_outputs(p, t, ys, yds, vh, fh)
    readme = (
        "Inputs: `v` rises to +90 V (above the breakaway voltage R*fs/kf = 44.8 V), "
        "reverses to -90 V between 0.30 and 0.45 s (the velocity passes through zero), "
        "returns to 0 V at 0.80 s (the carriage sticks); `F_ext` pushes with a 12 N "
        "raised-cosine pulse (0.85-0.95 s), more than the static friction, so the "
        "carriage breaks away from rest and sticks again.\n\n"
        "Expected outputs: eq (1)-(6) with the FMU's default parameters (Table 1), solved by "
        f"scipy Radau (rtol {RTOL:g}, atol {ATOL:g}), restarted at every grid point with "
        "the inputs held over the step. The FMU integrates each step with error-controlled "
        "RODAS3 sub-steps (parameters `integrator` = 1, `tolerance`, at most `h_int`), so "
        "the comparison checks its numerics, including the stiff regularised friction at "
        "zero velocity. `y_ddot` at t_k is eq (1) with the inputs of t_k-1 (held).\n"
    )
    return Case("PMLMPlant", fmu, opt, {"v": v, "F_ext": f_ext}, ref, readme)


#: The Model Exchange plant's staircase: (from time s, v V, F_ext N), each level held up
#: to the next row; the same motion as plant_case's profile (breakaway, reversal through
#: zero velocity, sticking, a push from rest), in steps.
PLANT_ME_STEPS = ((0.0, 45.0, 0.0), (0.05, 90.0, 0.0), (0.30, -45.0, 0.0), (0.40, -90.0, 0.0),
                  (0.70, 0.0, 0.0), (0.85, 0.0, 12.0), (0.95, 0.0, 0.0))


def plant_me_case(fmu: Path) -> Case:
    """PMLMPlant (FMI 3.0 Model Exchange): piecewise-constant inputs stepping at input
    events (a time stamp written twice in ``_in.csv``), expected outputs by Radau."""
    opt = RefOptions(0.0, 1.0, 1e-3)
    t = opt.grid()
    # the level of each grid step [t_k, t_k+1); the steps sit on grid points
    level = np.searchsorted([round(a / opt.step) for a, _, _ in PLANT_ME_STEPS],
                            np.arange(t.size), side="right") - 1
    v = np.array([PLANT_ME_STEPS[i][1] for i in level])
    f_ext = np.array([PLANT_ME_STEPS[i][2] for i in level])
    p = core.PlantParams()
    ys, yds = _plant_solution(t, v, f_ext, p)
    # y_ddot at t_k after the input event: the inputs of [t_k, t_k+1)
    ref = _plant_outputs(p, t, ys, yds, v, f_ext)
    # _in.csv: the grid, each grid point where a level starts written twice (the level
    # before, then the new one), so that linear interpolation keeps every level flat
    rows_t, rows_v, rows_f = [], [], []
    for k, tk in enumerate(t):
        if k > 0 and (v[k] != v[k - 1] or f_ext[k] != f_ext[k - 1]):
            rows_t.append(tk)
            rows_v.append(v[k - 1])
            rows_f.append(f_ext[k - 1])
        rows_t.append(tk)
        rows_v.append(v[k])
        rows_f.append(f_ext[k])
    steps = ", ".join(f"{a:g} s: {b:g} V" + (f" and {c:g} N" if c else "")
                      for a, b, c in PLANT_ME_STEPS)
    readme = (
        f"Inputs: a staircase, each level held until the next ({steps}): breakaway "
        "(above R*fs/kf = 44.8 V), reversal through zero velocity, sticking at 0 V, a 12 N "
        "push from rest (more than the static friction fs = 8 N). In `_in.csv` each step "
        "is a time stamp written twice (the level before, then the new one): an input "
        "event, at which fmpy's Model Exchange loop stops its solver and sets the new "
        "value. Between steps the inputs are constant, so it does not matter that fmpy "
        "sets inputs only at output points and events.\n\n"
        "Expected outputs: eq (1)-(6) with the FMU's default parameters (Table 1), solved by "
        f"scipy Radau (rtol {RTOL:g}, atol {ATOL:g}) over each output step with that "
        "step's level; the host's own solver (fmpy: CVode BDF at RelTol, absolute "
        "tolerances RelTol times the FMU's nominals 0.01 m and 1 m/s) integrates the "
        "same piecewise-smooth problem. `y_ddot` at t_k is eq (1) with the level that "
        "starts at t_k (the output after the event). fmpy records the outputs at an input "
        "event twice, before and after it: the first `y_ddot` there has the previous "
        "level, so its max |difference| is the jump of eq (1) at that event (up to "
        "kf 135 V / (R m(t)), about 17 m/s2); all other samples agree.\n"
    )
    return Case("PMLMPlant", fmu, opt, None, ref, readme,
                input_rows=(np.array(rows_t), {"v": np.array(rows_v),
                                               "F_ext": np.array(rows_f)}))


def controller_case(fmu: Path, hold: bool = True) -> Case:
    """RobustBoundedController: a measured position that comes within 0.7 mm of both bounds.

    ``hold`` False (Model Exchange): the outputs at t_k from the inputs at t_k."""
    opt = RefOptions(0.0, 1.0, 1e-3)
    t = opt.grid()
    cp = core.ControllerParams()
    w = 2.0 * math.pi
    a = cp.y_max - 7e-4  # 0.7 mm inside the upper bound; the lower one is symmetric
    y, y_dot = a * np.sin(w * t), a * w * np.cos(w * t)
    r, phase = 0.095, 0.1
    y_ref = r * np.sin(w * t - phase)
    y_ref_dot = r * w * np.cos(w * t - phase)
    y_ref_ddot = -r * w * w * np.sin(w * t - phase)
    inputs = {"y": y, "y_dot": y_dot, "y_ref": y_ref, "y_ref_dot": y_ref_dot,
              "y_ref_ddot": y_ref_ddot}
    held_in = [held(inputs[k]) if hold else inputs[k] for k in inputs]
    outs = [core.control(cp, *(float(c[i]) for c in held_in)) for i in range(t.size)]
    ref = {name: np.array([getattr(o, name) for o in outs])
           for name in ("v", "e", "x", "x_ref", "rho", "h_stable")}
    readme = (
        f"Inputs: the measured position y = {a:g} sin(2 pi t) m comes within 0.7 mm of both "
        f"bounds ({cp.y_min:g}, {cp.y_max:g}) m, where the transformation of eq (8) makes "
        "x and the voltage large; the trajectory input y_ref is 0.095 sin(2 pi t - 0.1) m with "
        "its derivatives.\n\n"
        "Expected outputs: `pmlm_model.core.control` (eq 25, with eq 8-12 and the rho of "
        "eq 22) with "
        "the FMU's default parameters, "
        + ("on the inputs held over each step: the outputs at t_k "
           "are computed from the inputs of t_k-1 (the controller has direct feedthrough and "
           "an importer reads the outputs after doStep, before it sets the next inputs).\n"
           if hold else "on the inputs at each grid point (Model Exchange: no hold).\n")
    )
    return Case("RobustBoundedController", fmu, opt, inputs, ref, readme)


def trajectory_case(fmu: Path) -> Case:
    """Trajectory: the default sine 0.1 sin(t/4) (eq 45) and its derivatives."""
    opt = RefOptions(0.0, 10.0, 1e-2)
    t = opt.grid()
    ref_traj = core.Trajectory()
    rows = [ref_traj.evaluate(float(ti)) for ti in t]
    ref = {name: np.array([r[i] for r in rows])
           for i, name in enumerate(("y_ref", "y_ref_dot", "y_ref_ddot"))}
    readme = ("No inputs. Expected outputs: `pmlm_model.core.Trajectory` with the FMU's default "
              "parameters (the sine 0.1 sin(t/4) of eq (45)) at each grid point.\n")
    return Case("Trajectory", fmu, opt, None, ref, readme)


def disturbance_case(fmu: Path) -> Case:
    """Disturbance: the default pulse train (the paper's push times, no force)."""
    opt = RefOptions(0.0, 20.0, 2e-2)
    t = opt.grid()
    train = core.PulseTrain()
    ref = {"F_ext": np.array([train.force(float(ti)) for ti in t])}
    readme = ("No inputs. Expected outputs: `pmlm_model.core.PulseTrain` with the FMU's default "
              "parameters: pulses at the paper's push times 7, 9, 11, 13 s with amplitude 0 "
              "(the paper gives no size; scenarios set it), so the output is 0 N.\n")
    return Case("Disturbance", fmu, opt, None, ref, readme)


def _container_parameter(fmu: Path, name: str) -> float:
    with zipfile.ZipFile(fmu) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    for sv in root.iter("ScalarVariable"):
        if sv.get("name") == name:
            return float(sv[0].get("start"))
    raise CrossCheckError(f"{fmu.name} has no parameter {name}")


def coupling_error(sc: Scenario, t: np.ndarray, continuous: dict[str, np.ndarray],
                   plant: PlantNumerics) -> dict[str, tuple[float, float]]:
    """Replay the container's coupling on the core; per variable (max |error|, outliers).

    The container steps all components by the scenario's step h, then transfers the
    connections in order, so the plant integrates over [t_k, t_k + h] with
    v_k = control(y(t_k), y_ref(t_k)) held (Gauss-Seidel, zero-order hold). The replay
    is the sampled loop on the core (``analysis.sampled.zoh_loop``), whose plant steps
    as the plant FMU does (``core.plant_step`` with the container's ``plant.integrator``,
    ``plant.h_int`` and ``plant.tolerance``). The result is compared with the continuous
    reference by fmpy's own validate_signal: the fraction of samples outside its band,
    and the largest deviation.
    """
    from fmpy.cross_check import validate_signal

    from ..cosim.run.reference_run import closed_loop

    loop = closed_loop(sc)
    p, dist = loop.plant, loop.disturbance
    h = sc.experiment.step
    per_out = int(round((t[1] - t[0]) / h))
    rec: dict[str, list[float]] = {k: [] for k in CONTAINER_VARIABLES}
    try:
        for k, (s, u) in enumerate(zoh_loop(loop, h, (t.size - 1) * per_out, float(t[0]),
                                            plant)):
            if k % per_out:
                continue
            rec["plant.y"].append(s.y)
            rec["plant.y_dot"].append(s.y_dot)
            rec["plant.y_ddot"].append(core.acceleration(p, s.t, s.y, s.y_dot, u.v,
                                                         dist.force(s.t)))
            rec["controller.x"].append(u.x)
            rec["controller.rho"].append(u.rho)
            rec["controller.h_stable"].append(u.h_stable)
            rec["trajectory.y_ref"].append(loop.trajectory.evaluate(s.t)[0])
    except LoopError as exc:
        raise CrossCheckError(
            f"scenario {sc.name}: the zero-order-hold loop at the fixed step {h:g} s fails "
            f"at t = {exc.t:.6g} s ({exc.reason}); choose a scenario that is stable at its step"
        ) from None
    out = {}
    for name in CONTAINER_VARIABLES:
        sampled = np.array(rec[name])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            _, _, _, outside = validate_signal(t, sampled, t, continuous[name],
                                               float(t[0]), float(t[-1]))
        out[name] = (float(np.max(np.abs(sampled - continuous[name]))),
                     float(np.mean(outside)))
    return out


def container_case(fmu: Path, sc: Scenario) -> Case:
    """The container FMU of ``sc``: the monolithic continuous closed loop's outputs
    expected."""
    from ..analysis import monolithic
    from ..cosim.run.reference_run import closed_loop
    from ..cosim.scenario.fmu_types import FMU_TYPES

    ex = sc.experiment
    step = ex.step
    while (ex.stop - ex.start) / step > MAX_ROWS - 1 + 1e-9:
        step *= 10.0
    opt = RefOptions(ex.start, ex.stop, step)
    t = opt.grid()
    mono = monolithic.simulate(closed_loop(sc), ex.stop, ex.start, step, "Radau", RTOL, ATOL)
    continuous: dict[str, np.ndarray] = {}
    for inst in sc.fmus.values():
        for var in FMU_TYPES[inst.type].outputs:
            continuous[f"{inst.name}.{var}"] = mono.series[var]
    missing = [n for n in CONTAINER_VARIABLES if n not in continuous]
    if missing:
        raise CrossCheckError(f"scenario {sc.name}: the container has no {', '.join(missing)}")
    plant = PlantNumerics(int(_container_parameter(fmu, "plant.integrator")),
                          _container_parameter(fmu, "plant.h_int"),
                          _container_parameter(fmu, "plant.tolerance"))
    errors = coupling_error(sc, t, continuous, plant)
    bad = {n: e for n, e in errors.items() if e[1] > 0.0}
    if bad:
        raise CrossCheckError(
            f"scenario {sc.name}: at the fixed step {ex.step:g} s the coupling error leaves "
            "fmpy's band for " + ", ".join(f"{n} ({100 * e[1]:.1f} % of the samples)"
                                           for n, e in bad.items()))
    ref = {n: continuous[n] for n in CONTAINER_VARIABLES}
    rows = "\n".join(
        f"| `{n}` | {errors[n][0]:.3g} | {BAND_DY * float(np.ptp(ref[n])):.3g} | "
        f"{errors[n][0] / (BAND_DY * float(np.ptp(ref[n])) or 1.0):.3g} |"
        for n in CONTAINER_VARIABLES)
    readme = (
        f"The closed loop of scenario `{sc.name}` ({sc.description}) as one fmpy container "
        f"FMU. No inputs; parameters `<instance>.<name>` with the scenario's values.\n\n"
        f"Coupling: every internal step of {ex.step:g} s (fixedInternalStepSize) steps all "
        "components and then transfers the connections in order, so the plant integrates "
        "with the controller's voltage held (Gauss-Seidel, zero-order hold). A doStep of "
        f"{step:g} s runs {int(round(step / ex.step))} internal steps.\n\n"
        "Expected outputs: the monolithic continuous-time closed loop "
        "(`pmlm_model.analysis.monolithic`, "
        f"scipy Radau rtol {RTOL:g}, atol {ATOL:g}), which has no hold. The container "
        "differs from it by the coupling error. The band fmpy's validate_result applies is "
        "10 % of each expected signal's range (plus 1 % of the run in time). The export "
        "replays the container's coupling on `pmlm_model.core` (same step; the plant "
        f"integrated as the plant FMU does, {_INTEGRATOR[plant.integrator]} with h_int = "
        f"{plant.h_int:g} s, tolerance {plant.tolerance:g}) and keeps a variable only if "
        "that replay stays inside the band at every sample:\n\n"
        "| variable | coupling error max | band half-width | ratio |\n|---|---|---|---|\n"
        f"{rows}\n\n"
        "Left out: `controller.e` (the hold delays y by about h/2, an error of "
        "h*y_ref_dot/2, larger than the whole range of the continuous tracking error), "
        "`controller.v` and `plant.F_fric` (when the carriage comes to rest the held "
        "voltage chatters against the regularised Coulomb friction, tens of volts above "
        "the band at a few samples).\n"
    )
    return Case(fmu.stem, fmu, opt, None, ref, readme)


# -- writing ------------------------------------------------------------------------


def model_dir(dest: str | Path, model: str, platform: str | None = None,
              version: str | None = None, fmi_version: str = FMI_VERSION,
              fmi_type: str = FMI_TYPE) -> Path:
    """``DEST/fmus/<fmi_version>/<fmi_type>/<platform>/pmlm-model/<version>/<model>``
    (platform: fmpy's name, linux64 for FMI 2.0, x86_64-linux for FMI 3.0)."""
    if platform is None:
        import fmpy

        platform = fmpy.platform_tuple if fmi_version == "3.0" else fmpy.platform
    return (Path(dest) / "fmus" / fmi_version / fmi_type / platform / TOOL_NAME
            / (version or __version__) / model)


def _write_csv(path: Path, t: np.ndarray, columns: dict[str, np.ndarray]) -> None:
    """A CSV by the cross-check rules: quoted names, time first, unquoted C literals."""
    names = ["time", *columns]
    lines = [",".join(f'"{n}"' for n in names)]
    data = [t, *columns.values()]
    for i in range(t.size):
        lines.append(",".join(repr(float(c[i])) for c in data))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _readme(case: Case) -> str:
    o = case.opt
    files = [f"`{case.model}.fmu`", f"`{case.model}_ref.csv`", f"`{case.model}_ref.opt`"]
    if case.inputs or case.input_rows:
        files.insert(1, f"`{case.model}_in.csv`")
    return (
        f"# {case.model}\n\n"
        f"FMI {case.fmi_version} "
        f"{'Model Exchange' if case.fmi_type == 'me' else 'co-simulation'} FMU exported by "
        f"{TOOL_NAME} {__version__} "
        "(robust bounded control of a permanent magnet linear motor, Zhen et al., IEEE "
        "Access 2022). Files: " + ", ".join(files) + ".\n\n"
        f"Run from {o.start:g} s to {o.stop:g} s with a communication step of {o.step:g} s"
        + (" and the inputs of the `_in.csv` file (sampled on that grid)" if case.inputs
           else " and the inputs of the `_in.csv` file" if case.input_rows
           else "") + "; compare the outputs named in `_ref.csv`.\n\n"
        + case.readme
        + "\nCheck: `pmlm verify <this folder>` (fmpy simulate_fmu at StepSize, then fmpy's "
        "`validate_result` against the expected outputs; it prints max |difference| per "
        "variable).\n"
    )


def write_case(case: Case, dest: str | Path) -> Path:
    """Write one case into its model directory under ``dest`` as it is (no marker, no
    lock: ``export_crosscheck`` replaces each model directory whole); returns it."""
    d = model_dir(dest, case.model, fmi_version=case.fmi_version, fmi_type=case.fmi_type)
    d.mkdir(parents=True, exist_ok=True)
    _write_files(case, d)
    return d


def _write_files(case: Case, d: Path) -> None:
    """The files of one case in folder ``d``."""
    fmu = d / f"{case.model}.fmu"
    if case.fmu.resolve() != fmu.resolve():
        shutil.copyfile(case.fmu, fmu)
    t = case.opt.grid()
    if case.inputs:
        _write_csv(d / f"{case.model}_in.csv", t, case.inputs)
    elif case.input_rows:
        _write_csv(d / f"{case.model}_in.csv", *case.input_rows)
    _write_csv(d / f"{case.model}_ref.csv", t, case.expected)
    (d / f"{case.model}_ref.opt").write_text(case.opt.text(), encoding="utf-8")
    (d / "README.md").write_text(_readme(case), encoding="utf-8")


_SINGLE = ("PMLMPlant", "RobustBoundedController", "Trajectory", "Disturbance")


def export_crosscheck(dest: str | Path, fmus: dict[str, Path] | None = None,
                      scenario: str | Path | Scenario = CONTAINER_SCENARIO,
                      force: bool = False, fmi3: bool = False,
                      tick: Callable[[str], None] | None = None) -> list[Path]:
    """Write the cross-check tree of the four FMUs and a container FMU into ``dest``.

    ``fmus``: name -> FMU path (default: ``build.ensure_fmus()``); ``scenario``: the
    closed loop of the container FMU (a name, a path or a Scenario; it must be stable
    at its fixed step, else CrossCheckError). Returns the model directories.

    Each model directory is a pmlm output folder (cosim/output/output_folder.py): claimed (locked,
    ForeignOutputError if it holds a file of someone else's, unless ``force``) before any
    work, and replaced whole only after every case was computed; so a failing export
    leaves an earlier one as it was.

    ``fmi3``: also the FMI 3.0 FMUs (pmlm_model.fmus.builder, fmi="3.0"), under ``fmus/3.0/cs/``
    and ``fmus/3.0/me/`` (all four each), with the same inputs and expected outputs (the
    Model Exchange controller's without the hold), except the Model Exchange plant's: fmpy's
    Model Exchange loop sets inputs only at output points and input events, not at each
    solver right-hand side, so that case steps its inputs at input events
    (``plant_me_case``).
    ``tick``: called with the model's name after each case is computed (a progress bar).
    """
    import contextlib
    import tempfile

    from ..cosim.output.output_folder import OutputFolder, file_name
    from ..fmus.builder import ensure_fmus
    from ..fmus.cache import private_tmpdir
    from ..interop.container import build_container

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(
        resolve_scenario(scenario))
    if fmus is None:
        fmus = ensure_fmus()
    name = f"{file_name(sc.name)}_closed_loop"
    models = [(Path(fmus[n]).stem, FMI_VERSION, FMI_TYPE) for n in _SINGLE]
    models.append((name, FMI_VERSION, FMI_TYPE))
    fmus3: dict[str, dict[str, Path]] = {}
    if fmi3:
        from ..fmus.builder import INTERFACE_TYPES

        fmus3 = {kind: ensure_fmus(fmi="3.0", interface=kind) for kind in INTERFACE_TYPES}
        models += [(n, "3.0", kind) for kind in INTERFACE_TYPES for n in _SINGLE]
    with contextlib.ExitStack() as stack:
        folders = [stack.enter_context(OutputFolder(model_dir(dest, m, fmi_version=v,
                                                              fmi_type=k), "DEST", force))
                   for m, v, k in models]
        work = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="pmlm-crosscheck-",
                                                                 dir=private_tmpdir())))
        # the user's scenario first: a loop unstable at its step fails in seconds
        done = tick if tick is not None else (lambda label: None)
        container = container_case(build_container(sc, fmus, work / f"{name}.fmu"), sc)
        done(name)
        cases = []
        for fmu_name, make in (("PMLMPlant", plant_case),
                               ("RobustBoundedController", controller_case),
                               ("Trajectory", trajectory_case), ("Disturbance", disturbance_case)):
            cases.append(make(Path(fmus[fmu_name])))
            done(fmu_name)
        cases.append(container)
        for kind, paths in fmus3.items():
            makers = {"PMLMPlant": plant_me_case if kind == "me" else plant_case,
                      "RobustBoundedController": partial(controller_case, hold=kind == "cs"),
                      "Trajectory": trajectory_case, "Disturbance": disturbance_case}
            for n in _SINGLE:  # the order of ``models``
                case = makers[n](paths[n])
                case.fmi_version, case.fmi_type = "3.0", kind
                cases.append(case)
                done(f"{n} (FMI 3.0 {kind})")
        for case, folder in zip(cases, folders):
            with folder.write() as tmp:
                _write_files(case, tmp)
        return [f.target for f in folders]
