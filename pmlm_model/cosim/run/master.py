"""The co-simulation master: a scenario run through FMI 2.0 co-simulation FMUs.

The flow is one direction: ``Scenario`` (scenario_file.py, data) -> ``System`` (the FMU
instances, loaded and initialised: system.py; the FMI binding is cs_instance.py) -> a
``Plan`` compiled once (plan.py: ports, buffers, links, Gauss-Seidel order, output
grid), for the algorithm the registry names (registry.py) -> the algorithm
(fixed_step.py, adaptive.py, implicit.py; each macro step is coupling.py's) filling a
``Recorder`` -> ``RunResult`` with its checks evaluated (results.py). A failing
FMI call raises ``FMUCallError``; the run stops there and keeps what was recorded
up to that point.

``run_scenario`` is the co-simulation alone; ``pmlm_model.cosim.run.checked_run.run_checked``
adds the monolithic reference when a check needs it.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ...fmus.kinds import kind_of
from ..algorithms.model_exchange import run_model_exchange
from ..algorithms.registry import Algorithm, check_experiment
from ..engine.coupling import settle
from ..engine.inputs import Feeder, InputFile
from ..engine.plan import Plan, compile_plan, gauss_seidel_order, output_grid
from ..engine.recorder import Recorder
from ..engine.results import RunResult, evaluate
from ..engine.system import System
from ..errors import FMUCallError, RunFailure
from ..fmi.fmu_log import FmuLog
from ..scenario.scenario_file import Scenario

#: Why the controller's h_stable warning is harmless under a coupling stable above it.
H_STABLE_EXPECTED = ("the implicit coupling is stable at steps above h_stable; the warning "
                     "applies to a zero-order-hold coupling only")


def _progress(total: int, name: str) -> Callable[[int], None] | None:
    """A tqdm bar on an interactive terminal (not with CI set); None otherwise."""
    if os.environ.get("CI") or not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    bar = tqdm(total=total, desc=name, unit="step", leave=False, mininterval=0.5)

    def update(k: int) -> None:
        bar.update(k - bar.n)
        if k >= total:
            bar.close()

    return update


def log_summary(log: FmuLog, algorithm: Algorithm) -> list[dict]:
    """The aggregated FMU messages of a run, each marked expected or not."""
    out = []
    for entry in log.summary():
        if algorithm.stable_above_h_stable and entry.worst_ratio is not None:
            entry.expected = H_STABLE_EXPECTED
        out.append(entry.as_dict())
    if log.other:
        out.append({"instance": "*", "status": "warning", "count": log.other,
                    "last_message": f"{log.other} more messages of other kinds",
                    "expected": False})
    return out


def _recorder(plan: Plan, feeder: Feeder | None = None) -> Recorder:
    """Every Real output of the plan; then the inputs ``feeder`` drives from a file."""
    units = plan.units()
    if feeder is not None:
        units.update(feeder.units)
    rec = Recorder(list(units), units, plan.grid.n_records)
    a = 0
    for p in plan.ports:
        rec.sources.append((np.frombuffer(p.out_buf, dtype=np.float64), a, a + p.n_out,
                            np.asarray(p.column_index, dtype=np.intp)))
        a += p.n_out
    if feeder is not None:
        n = len(feeder.names)
        rec.sources.append((feeder.record_buf, a, a + n, np.arange(n, dtype=np.intp)))
        rec.before = feeder.record
    return rec


def run_scenario(
    sc: Scenario,
    fmu_paths: dict[str, Path] | None = None,
    progress: bool = True,
    inputs: InputFile | None = None,
) -> RunResult:
    """Run a scenario through the FMUs and evaluate its checks (without the reference).

    Builds the FMUs of the scenario's kind if needed (``experiment.fmus``:
    ``pmlm_model.fmus.kinds.ensure_kind``); the kind that ran (of ``fmu_paths`` if given)
    is ``extra["fmus"]`` (summary.json). An FMU failure
    mid-run stops the run; the result keeps the series up to that point and the
    error (instance, call, time, logged text). Raises ScenarioError on a mismatch
    between the scenario and the built FMUs. ``inputs``: FMU inputs driven from a file
    (inputs.py), set before every doStep and recorded with the outputs.
    """
    ex = sc.experiment
    algorithm = check_experiment(ex, sc.source, sc.columns, len(sc.fmus))
    if algorithm.model_exchange:
        return run_model_exchange(sc, fmu_paths, progress)
    if fmu_paths is None:
        from ...fmus.kinds import ensure_kind

        fmu_paths = ensure_kind(ex.fmus)
    runner = algorithm.make()
    system = System(sc, fmu_paths)
    error: RunFailure | None = None
    rec: Recorder | None = None
    plan: Plan | None = None
    steps = 0
    wall = time.perf_counter()
    try:
        system.initialize(ex.start, ex.stop)
        plan = compile_plan(sc, system, algorithm.variable_step, algorithm.uses_h_stable)
        feeder = None
        if inputs is not None:
            feeder = Feeder(inputs, plan)
            feeder.apply(ex.start)
        settle(plan, ex.start)
        rec = _recorder(plan, feeder)
        rec.sample(ex.start)
        bar = _progress(ex.n_steps, sc.name) if progress else None
        try:
            steps = runner(plan, rec, bar)
        except FMUCallError as exc:
            error = exc.error
            steps = runner.steps
    except FMUCallError as exc:  # during initialisation
        error = exc.error
    finally:
        wall = time.perf_counter() - wall
        messages = log_summary(system.log, algorithm)
        system.close()
    if plan is None:  # initialisation failed
        order = gauss_seidel_order(sc, system.instances)
        grid = output_grid(ex, algorithm.variable_step)
    else:
        order, grid = [p.name for p in plan.order], plan.grid
    if rec is None:
        t, columns, units = np.array([ex.start]), {}, {}
    else:
        (t, columns), units = rec.series(), rec.units
    extremes: tuple[float, float] | None = runner.extremes
    if extremes is not None and not math.isfinite(extremes[0]):
        extremes = None
    res = RunResult(
        scenario=sc, kind="cosimulation", time=t, columns=columns, units=units, steps=steps,
        wall_time_s=wall, algorithm=ex.algorithm, step=ex.step,
        t_end=error.time if error is not None else ex.stop, error=error,
        warnings=messages, extremes=extremes,
        extra={"gauss_seidel_order": order, "output_interval": grid.interval,
               "fmus": kind_of(fmu_paths), **runner.stats},
    )
    if inputs is not None:
        res.extra["input"] = inputs.coverage(ex.start, ex.stop)
    return evaluate(res)
