"""One scenario, our master and three SSP importers, the same fixed step (``pmlm interop``).

- ours: ``pmlm_model.cosim.run.master`` in Jacobi mode (and Gauss-Seidel for reference),
  recording every communication point;
- libcosim: ``CosimExecution.from_ssp_file`` on the export for it, fixed step. Its
  fixed-step algorithm is Jacobi: every slave steps from t to t+h on the inputs
  of time t, then all connections are transferred. Initial values are exchanged
  during initialisation, as in our master;
- fmpy's SSP runner (``fmpy.ssp.simulation.simulate_ssp``): also Jacobi (all
  components step, then all connections are applied), but see ``FMPY_SSP_LIMITS``;
- ecos (``ecospy.EcosSimulation``) on the export for it: Jacobi, initial values
  exchanged, as libcosim.

Each importer gets the export ``pmlm export-ssp --for`` writes for it; where the scenario
sets what it cannot (``ssp.cannot_run``) it is not run, and the table says why.
Every series is on the grid t_k = start + k h, k = 1..n (the values after step k).
"""

from __future__ import annotations

import math
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..cosim.output.output_folder import file_name
from ..cosim.scenario.scenario_file import Scenario
from ..fmus.cache import private_tmpdir
from .ssp import ImporterError, cannot_run, export_ssp, unreadable

#: What fmpy 0.3's ``simulate_ssp`` does not do, and what the adapter here does instead.
FMPY_SSP_LIMITS = (
    "ignores the SSD's ParameterBindings: the caller must pass one ParameterSet with "
    "hierarchical names (the adapter reads each component's .ssv with fmpy.ssp.ssd "
    "and passes them qualified)",
    "wires an input connector that no connection drives to the source of the component's "
    "previous connected input (quickstart: controller.v -> plant.F_ext, which diverges); "
    "its export has no unconnected input connectors (pmlm export-ssp --for fmpy)",
    "passes an ssv:Enumeration's item name to int() (ValueError): its export writes the "
    "Enumeration's value as ssv:Integer (pmlm export-ssp --for fmpy)",
    "sets a Boolean parameter to value != 0.0, so the SSV literal \"false\" becomes true "
    "(the adapter passes Python booleans)",
    "cannot set String parameters ('Unsupported type: String'): scenarios with the "
    "Disturbance FMU (start_times) are not run",
    "starts every connector at 0.0 instead of exchanging initial outputs (exact only when "
    "the initial outputs are 0, as in quickstart)",
    "ignores DefaultExperiment (start/stop/step are arguments), labels each row with the "
    "step's start time although it holds the values after the step, accumulates time "
    "by repeated addition",
)


@dataclass
class Series:
    """y on the communication points t_k (k = 1..n) of one master, or why it did not run."""

    master: str
    t: np.ndarray | None = None
    y: np.ndarray | None = None
    wall_s: float = 0.0
    skipped: str = ""
    #: the importer cannot run the scenario as our master does, or its run failed
    #: (not merely absent)
    cannot: bool = False


def _grid(sc: Scenario) -> np.ndarray:
    ex = sc.experiment
    return ex.start + ex.step * np.arange(1, ex.n_steps + 1)


def _check_fixed(sc: Scenario) -> None:
    ex = sc.experiment
    n = (ex.stop - ex.start) / ex.step
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise ValueError(f"{sc.name}: stop - start must be a whole number of steps "
                         f"({ex.step:g} s) for a fixed-step cross-run")
    ns = ex.step * 1e9
    if abs(ns - round(ns)) > 1e-6:
        raise ValueError(f"{sc.name}: the step {ex.step:g} s must be a whole number of "
                         "nanoseconds (libcosim's time unit)")


def run_ours(sc: Scenario, fmu_paths: dict[str, Path], algorithm: str = "jacobi") -> Series:
    """Our master at every communication point."""
    from ..cosim.run.master import run_scenario

    ex = replace(sc.experiment, algorithm=algorithm, output_interval=sc.experiment.step)
    res = run_scenario(replace(sc, experiment=ex), fmu_paths, progress=False)
    if res.error is not None:
        return Series(f"ours ({algorithm})", skipped=f"failed: {res.error}")
    return Series(f"ours ({algorithm})", res.time[1:], res.columns[sc.checks.signal][1:],
                  res.wall_time_s)


def run_libcosim(sc: Scenario, ssp: Path) -> Series:
    """libcosim on the .ssp at the scenario's step (Jacobi)."""
    import time

    try:
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError:
        return Series("libcosim", skipped="libcosimpy is not installed (pip install libcosimpy)")
    if why := cannot_run(sc, "libcosim"):
        return Series("libcosim", skipped=why, cannot=True)
    if why := unreadable(ssp, "libcosim"):
        return Series("libcosim", skipped=why)
    log_output_level(CosimLogLevel.ERROR)
    ex = sc.experiment
    inst, var = sc.checks.signal.split(".", 1)
    wall = time.perf_counter()
    execution = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(ex.step * 1e9)))
    idx = execution.slave_index_from_instance_name(inst)
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(idx)}
    n = ex.n_steps
    obs = CosimObserver.create_time_series(buffer_size=n + 16)
    execution.add_observer(obs)
    obs.start_time_series(idx, refs[var], CosimVariableType.REAL)
    ok = execution.step(n)
    wall = time.perf_counter() - wall
    if not ok:
        return Series("libcosim", skipped="a step failed", cannot=True)
    # from step 1: libcosimpy trims samples by counting step numbers equal to 0, which
    # would drop one sample if step 0 were requested.
    tp, steps, y = obs.time_series_real_samples(idx, refs[var], 1, n)
    t = np.asarray(tp, dtype=float) * 1e-9  # from the SSD's startTime on
    del execution
    return Series("libcosim", t, np.asarray(y, dtype=float), wall)


def fmpy_parameter_set(ssp: Path):
    """The components' SSV sets as one fmpy ParameterSet with hierarchical names.

    Returns (ParameterSet, unsupported) where unsupported lists String parameters.
    """
    from fmpy.ssp.ssd import Parameter, ParameterSet, find_components, read_ssd

    ssd = read_ssd(str(ssp))
    out = ParameterSet(name=ssd.name)
    unsupported = []
    for comp in find_components(ssd.system):
        for binding in comp.parameterBindings:
            for pset in binding.parameterValues:
                for p in pset.parameters:
                    name = f"{comp.name}.{p.name}"
                    if p.type == "String":
                        unsupported.append(name)
                        continue
                    value: Any = p.value
                    if p.type == "Boolean":
                        value = p.value.strip().lower() in ("true", "1")
                    out.parameters.append(Parameter(name=name, type=p.type, value=value))
    return out, unsupported


def run_fmpy_ssp(sc: Scenario, ssp: Path) -> Series:
    """fmpy's SSP runner on the .ssp (Jacobi), where it supports the file."""
    import time

    from fmpy.ssp.simulation import simulate_ssp

    if why := cannot_run(sc, "fmpy"):
        return Series("fmpy.ssp", skipped=why, cannot=True)
    if why := unreadable(ssp, "fmpy"):
        return Series("fmpy.ssp", skipped=why)
    pset, _ = fmpy_parameter_set(ssp)
    ex = sc.experiment
    wall = time.perf_counter()
    # stop half a step early: fmpy accumulates time, so `while time < stop` could take
    # one extra step; the rows are then exactly the n steps.
    rows = simulate_ssp(str(ssp), start_time=ex.start, stop_time=ex.stop - 0.5 * ex.step,
                        step_size=ex.step, parameter_set=pset)
    wall = time.perf_counter() - wall
    y = np.asarray(rows[sc.checks.signal], dtype=float)
    return Series("fmpy.ssp", _grid(sc)[: y.size], y, wall)


def run_ecos(sc: Scenario, ssp: Path) -> Series:
    """ecos on the .ssp at the scenario's step (Jacobi), with the scenario's parameter set."""
    import time

    try:
        from ecospy import EcosLib, EcosSimulation
    except ImportError:
        return Series("ecos", skipped="ecospy is not installed (pip install ecospy)")
    except OSError as exc:  # its library needs libtbb.so.12
        return Series("ecos", skipped=f"ecospy cannot load its library ({exc}); "
                      "apt-get install libtbb12")
    if why := cannot_run(sc, "ecos"):
        return Series("ecos", skipped=why, cannot=True)
    if why := unreadable(ssp, "ecos"):
        return Series("ecos", skipped=why)
    EcosLib.set_log_level("err")
    ex = sc.experiment
    inst, var = sc.checks.signal.split(".", 1)
    y = []
    # ecos reads an unpacked folder as it is; an .ssp it unpacks into the system's
    # temporary folder and leaves there (ecospy 0.7.2)
    with tempfile.TemporaryDirectory(prefix="pmlm-ecos-", dir=private_tmpdir()) as folder:
        with zipfile.ZipFile(ssp) as zf:
            zf.extractall(folder)
        wall = time.perf_counter()
        try:  # ecospy raises Exception with ecos's last error message
            sim = EcosSimulation(step_size=ex.step, ssp_path=folder)
        except Exception as exc:
            return Series("ecos", skipped=f"failed to load: {exc}", cannot=True)
        try:
            # ecos applies the component-bound SSV sets only when init() names one
            if not sim.init(ex.start, parameter_set=sc.name):
                return Series("ecos", skipped=f"init failed: {EcosLib.get_last_error()}",
                              cannot=True)
            for _ in range(ex.n_steps):
                sim.step(1)
                y.append(sim.get_real(f"{inst}::{var}"))
            end = sim.get_time()  # it adds up its time step by step; y is after each step
            sim.terminate()
        except Exception as exc:
            return Series("ecos", skipped=f"failed at t = {sim.get_time():g} s: {exc}",
                          cannot=True)
        finally:
            sim.free()
        wall = time.perf_counter() - wall
    grid = _grid(sc)
    if abs(end - grid[-1]) > 0.5 * ex.step:
        return Series("ecos", skipped=f"ended at t = {end:g} s, not {grid[-1]:g} s", cannot=True)
    return Series("ecos", grid, np.asarray(y), wall)


def compare(a: Series, b: Series) -> tuple[float, int]:
    """(max |dy| over the common communication points, their number); nan if either is off."""
    if a.y is None or b.y is None:
        return math.nan, 0
    n = min(a.y.size, b.y.size)
    if n == 0:
        return math.nan, 0
    if not np.allclose(a.t[:n], b.t[:n], rtol=0, atol=1e-9):
        raise AssertionError(f"{a.master} and {b.master} are not on the same time grid")
    return float(np.max(np.abs(a.y[:n] - b.y[:n]))), n


Pair = tuple[str, str, float, int]

#: The SSP importers ``pmlm interop`` runs: name (a key of ssp.IMPORTERS) -> runner.
IMPORTER_RUNS: dict[str, Callable[[Scenario, Path], Series]] = {
    "libcosim": run_libcosim, "ecos": run_ecos, "fmpy": run_fmpy_ssp}
_LABELS = {"libcosim": "libcosim", "ecos": "ecos", "fmpy": "fmpy.ssp"}


def run_importer(sc: Scenario, fmu_paths: dict[str, Path], name: str, folder: Path) -> Series:
    """``sc`` exported for the importer ``name`` (``<scenario>-<name>.ssp`` in ``folder``)
    and run in it; not run, saying why, where the export refuses."""
    try:
        ssp = export_ssp(sc, fmu_paths, folder / f"{file_name(sc.name)}-{name}.ssp", importer=name)
    except ImporterError as exc:
        return Series(_LABELS[name], skipped=str(exc).removeprefix(f"{sc.name}: "),
                      cannot=True)
    return IMPORTER_RUNS[name](sc, ssp)


def interop(sc: Scenario, fmu_paths: dict[str, Path] | None = None,
            work: str | Path | None = None,
            tick: Callable[[str], None] | None = None,
            importers: tuple[str, ...] = tuple(IMPORTER_RUNS)) -> tuple[list[Series], list[Pair]]:
    """Run our master and every importer on ``sc``; returns the series and (a, b,
    max|dy|, points) pairs, ours (Jacobi) against each other. ``work``: keep the exports
    there (also ``<scenario>.ssp``, the SSP 1.0 export). ``tick``: called with the
    master's name after each run (a progress bar)."""
    if fmu_paths is None:
        from ..fmus.builder import ensure_fmus

        fmu_paths = ensure_fmus()
    _check_fixed(sc)
    with tempfile.TemporaryDirectory(prefix="pmlm-interop-", dir=private_tmpdir()) as tmp:
        folder = Path(work or tmp)
        if work is not None:
            export_ssp(sc, fmu_paths, folder / f"{file_name(sc.name)}.ssp")
        runs: list[tuple[str, Callable[[], Series]]] = [
            ("ours, jacobi", lambda: run_ours(sc, fmu_paths, "jacobi"))]
        runs += [(_LABELS[n], lambda n=n: run_importer(sc, fmu_paths, n, folder))
                 for n in importers]
        runs.append(("ours, gauss-seidel", lambda: run_ours(sc, fmu_paths, "gauss-seidel")))
        series = []
        for label, run in runs:
            series.append(run())
            if tick is not None:
                tick(label)
    ref = series[0]
    pairs = []
    for other in series[1:]:
        d, n = compare(ref, other)
        pairs.append((ref.master, other.master, d, n))
    return series, pairs


def format_table(sc: Scenario, series: list[Series], pairs) -> str:
    ex = sc.experiment
    lines = [f"{sc.name}: y = {sc.checks.signal}, step {ex.step:g} s, {ex.start:g}..{ex.stop:g} s "
             f"({ex.n_steps} communication points)"]
    for s in series:
        state = f"ran in {s.wall_s:.2f} s" if s.y is not None else f"not run: {s.skipped}"
        lines.append(f"  {s.master:22s} {state}")
    lines.append(f"  {'pair':46s} {'max |dy| m':>12s} {'points':>7s}")
    for a, b, d, n in pairs:
        val = f"{d:12.3e}" if math.isfinite(d) else f"{'-':>12s}"
        lines.append(f"  {a + ' vs ' + b:46s} {val} {n:7d}")
    return "\n".join(lines)
