"""The co-simulation master: FMI 2.0 co-simulation FMUs coupled through fmpy's FMU2Slave.

Structure (so that more algorithms can be added, e.g. issue 5's adaptive step with
rollback through ``System.get_state``/``set_state``):

- ``Slave``: one FMU instance with its value references and ctypes buffers resolved
  once, and the raw FMI functions (no per-call Python wrapper, no allocation).
- ``System``: the instances of a scenario, their connections, initialisation, the
  Gauss-Seidel order, FMU state save/restore, the logger that keeps what FMUs log.
- ``Recorder``: preallocated numpy recording with output decimation.
- ``ALGORITHMS``: name -> a callable ``(system, experiment, recorder, progress) -> steps``;
  a failing FMI call raises ``FMUCallError`` (the recorder keeps what was recorded).

FMI status handling: pythonfmu returns fmi2Discard from a doStep that failed (it
cannot return fmi2Error) and fmi2Fatal from a setter/getter that raised, so any
status >= fmi2Discard stops the run.
"""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from .results import RunError, RunResult, evaluate
from .scenario import Connection, Experiment, Scenario, ScenarioError

#: FMU objects of instances that returned fmi2Fatal; kept alive, never freed.
_LEAKED: list[Any] = []

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
_MAX_WARNINGS = 50


class FMUCallError(RuntimeError):
    """An FMI call returned discard/error/fatal; carries the RunError."""

    def __init__(self, error: RunError) -> None:
        self.error = error
        super().__init__(str(error))


class _Log:
    """Collects FMU log messages per instance (the logger callback of every FMU)."""

    def __init__(self) -> None:
        self.messages: dict[str, list[tuple[int, str]]] = {}
        self.warnings: list[str] = []
        self.n_warnings = 0

        def logger(env, instance, status, category, message) -> None:
            name = instance.decode("utf-8", "replace") if instance else "?"
            text = message.decode("utf-8", "replace") if message else ""
            self.messages.setdefault(name, []).append((int(status), text))
            if status == 1:
                self.n_warnings += 1
                if len(self.warnings) < _MAX_WARNINGS:
                    self.warnings.append(f"{name}: {text}")

        from fmpy import calloc, free

        self.callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(logger)
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(self.callbacks))
        except Exception:  # pragma: no cover - fmpy without its logging proxy
            pass

    def text(self, instance: str, min_status: int = 2) -> str:
        """The messages of ``instance`` with at least ``min_status`` (else its last message)."""
        msgs = self.messages.get(instance, [])
        sel = [m for s, m in msgs if s >= min_status] or [m for _, m in msgs[-1:]]
        return " | ".join(sel[-3:])


class Slave:
    """One FMU instance: raw FMI functions, value references and ctypes buffers."""

    def __init__(self, name: str, type_name: str, fmu_path: Path, unzip_dir: str,
                 log: _Log) -> None:
        self.name, self.type = name, type_name
        self.md = read_model_description(str(fmu_path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzip_dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.log = log
        f = self.fmu._functions
        self._do, self._get, self._set = f["fmi2DoStep"], f["fmi2GetReal"], f["fmi2SetReal"]
        self.c: Any = None
        self.t = 0.0
        #: True once a call returned fmi2Fatal: no further FMI call (FMI 2.0 sec. 2.1.3);
        #: freeing such a pythonfmu 0.7.0 instance crashes the process at exit.
        self.fatal = False
        self.outputs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self.inputs = [v.name for v in self.md.modelVariables if v.causality == "input"]
        # per-step buffers, set by System.prepare()
        self.in_vr: Any = None
        self.in_buf: Any = None
        self.n_in = 0
        self.links: list[tuple[int, Any, int]] = []
        self.out_vr: Any = None
        self.out_buf: Any = None
        self.n_out = 0
        self.out_index: dict[str, int] = {}

    def check(self, call: str, status: int) -> None:
        """Raise FMUCallError for a status >= fmi2Discard."""
        if status >= 2:
            self.fatal = self.fatal or status >= 4
            raise FMUCallError(RunError(self.name, call, self.t, STATUS[status],
                                        self.log.text(self.name)))

    def vr(self, name: str) -> int:
        return self.vars[name].valueReference

    def set_value(self, name: str, value: Any) -> None:
        """Set one variable of any type (parameters, start values)."""
        var = self.vars[name]
        vr = (ctypes.c_uint * 1)(var.valueReference)
        fn = self.fmu._functions
        if var.type == "Real":
            st = fn["fmi2SetReal"](self.c, vr, 1, (ctypes.c_double * 1)(float(value)))
        elif var.type in ("Integer", "Enumeration"):
            st = fn["fmi2SetInteger"](self.c, vr, 1, (ctypes.c_int * 1)(int(value)))
        elif var.type == "Boolean":
            st = fn["fmi2SetBoolean"](self.c, vr, 1, (ctypes.c_int * 1)(1 if value else 0))
        else:
            st = fn["fmi2SetString"](self.c, vr, 1, (ctypes.c_char_p * 1)(str(value).encode()))
        self.check(f"fmi2Set{var.type}({name})", st)

    def get_outputs(self) -> None:
        self.check("fmi2GetReal", self._get(self.c, self.out_vr, self.n_out, self.out_buf))

    def set_inputs(self) -> None:
        buf = self.in_buf
        for j, src, i in self.links:
            buf[j] = src[i]
        if self.n_in:
            self.check("fmi2SetReal", self._set(self.c, self.in_vr, self.n_in, buf))


@dataclass
class Recorder:
    """Preallocated recording of every Real output, every ``decimation``-th step."""

    columns: list[str]
    units: dict[str, str]
    capacity: int
    decimation: int
    data: np.ndarray = field(init=False)
    time: np.ndarray = field(init=False)
    n: int = 0
    sources: list[tuple[np.ndarray, int, int]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.data = np.full((self.capacity, len(self.columns)), np.nan)
        self.time = np.full(self.capacity, np.nan)

    def sample(self, t: float) -> None:
        """Copy the current outputs (numpy views of the ctypes buffers) into row n."""
        row = self.data[self.n]
        self.time[self.n] = t
        for view, a, b in self.sources:
            row[a:b] = view
        self.n += 1

    def series(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        n = self.n
        return self.time[:n].copy(), {c: self.data[:n, i].copy()
                                      for i, c in enumerate(self.columns)}


class System:
    """The FMU instances of a scenario, connected and initialised."""

    def __init__(self, sc: Scenario, fmu_paths: dict[str, Path]) -> None:
        self.sc = sc
        self.log = _Log()
        self.slaves: dict[str, Slave] = {}
        self._tmp = tempfile.mkdtemp(prefix="pmlm-cosim-")
        unzipped: dict[str, str] = {}
        try:
            for inst in sc.fmus.values():
                if inst.type not in fmu_paths:
                    raise ScenarioError(sc.source, f"fmus.{inst.name}.type",
                                        f"a built FMU ({', '.join(fmu_paths)})", inst.type)
                path = Path(fmu_paths[inst.type])
                if inst.type not in unzipped:
                    unzipped[inst.type] = extract(str(path), os.path.join(self._tmp, inst.type))
                self.slaves[inst.name] = Slave(inst.name, inst.type, path,
                                               unzipped[inst.type], self.log)
            self._validate()
        except BaseException:
            shutil.rmtree(self._tmp, ignore_errors=True)
            raise
        self.order = self.gauss_seidel_order()
        self.instantiated = False

    def _validate(self) -> None:
        """Scenario names against the built modelDescriptions (exit 2 on mismatch)."""
        sc = self.sc
        for inst in sc.fmus.values():
            s = self.slaves[inst.name]
            for p in inst.parameters:
                if p not in s.vars or s.vars[p].causality != "parameter":
                    raise ScenarioError(sc.source, f"fmus.{inst.name}.parameters.{p}",
                                        f"a parameter of the built {inst.type} FMU")
        for c in sc.connections:
            for inst, var, kind in ((c.src, c.src_var, "output"), (c.dst, c.dst_var, "input")):
                s = self.slaves[inst]
                if var not in s.vars or s.vars[var].causality != kind:
                    raise ScenarioError(sc.source, "connections",
                                        f"{inst}.{var} to be an {kind} of the built {s.type} FMU")

    def gauss_seidel_order(self) -> list[Slave]:
        """Order by the connections: a source before a destination whose connected
        outputs depend directly on that input (ModelStructure); scenario order otherwise."""
        used = {(c.src, c.src_var) for c in self.sc.connections}
        deps: dict[str, set[str]] = {n: set() for n in self.slaves}
        for n, s in self.slaves.items():
            feed = set()
            for u in s.md.outputs:
                if (n, u.variable.name) in used:
                    if u.dependencies is None:
                        feed.update(s.inputs)
                    else:
                        feed.update(d.name for d in u.dependencies)
            for c in self.sc.connections:
                if c.dst == n and c.dst_var in feed and c.src != n:
                    deps[n].add(c.src)
        order: list[str] = []
        names = list(self.slaves)
        while len(order) < len(names):
            ready = [n for n in names if n not in order and deps[n] <= set(order)]
            order.append(ready[0] if ready else next(n for n in names if n not in order))
        return [self.slaves[n] for n in order]

    def initialize(self, start: float, stop: float) -> None:
        """Instantiate, set parameters, initialise, and make the outputs consistent."""
        conns_by_dst: dict[str, list[Connection]] = {}
        for c in self.sc.connections:
            conns_by_dst.setdefault(c.dst, []).append(c)
        for s in self.slaves.values():
            s.t = start
            s.fmu.instantiate(callbacks=self.log.callbacks, loggingOn=True)
            s.c = s.fmu.component
            self.instantiated = True
            for p, v in self.sc.fmus[s.name].parameters.items():
                s.set_value(p, v)
            fn = s.fmu._functions
            s.check("fmi2SetupExperiment", fn["fmi2SetupExperiment"](s.c, 0, 0.0, start, 1, stop))
            s.check("fmi2EnterInitializationMode", fn["fmi2EnterInitializationMode"](s.c))
            s.check("fmi2ExitInitializationMode", fn["fmi2ExitInitializationMode"](s.c))
        for s in self.slaves.values():
            outs = [o for o in s.outputs if s.vars[o].type == "Real"]
            s.out_index = {o: i for i, o in enumerate(outs)}
            s.n_out = len(outs)
            s.out_vr = (ctypes.c_uint * s.n_out)(*(s.vr(o) for o in outs))
            s.out_buf = (ctypes.c_double * s.n_out)()
        for s in self.slaves.values():
            cs = conns_by_dst.get(s.name, [])
            s.n_in = len(cs)
            s.in_vr = (ctypes.c_uint * s.n_in)(*(s.vr(c.dst_var) for c in cs))
            s.in_buf = (ctypes.c_double * s.n_in)()
            s.links = [(j, self.slaves[c.src].out_buf, self.slaves[c.src].out_index[c.src_var])
                       for j, c in enumerate(cs)]
        for s in self.order:  # consistent outputs at start (feedthrough in GS order)
            s.set_inputs()
            s.get_outputs()

    def get_state(self) -> dict[str, Any]:
        """fmi2GetFMUstate of every instance (for rollback); free with free_state()."""
        out = {}
        for n, s in self.slaves.items():
            st = ctypes.c_void_p()
            s.check("fmi2GetFMUstate", s.fmu._functions["fmi2GetFMUstate"](s.c, ctypes.byref(st)))
            out[n] = st
        return out

    def set_state(self, states: dict[str, Any]) -> None:
        """fmi2SetFMUstate of every instance, then refresh the output buffers."""
        for n, s in self.slaves.items():
            s.check("fmi2SetFMUstate", s.fmu._functions["fmi2SetFMUstate"](s.c, states[n]))
        for s in self.slaves.values():
            s.get_outputs()

    def free_state(self, states: dict[str, Any]) -> None:
        for n, s in self.slaves.items():
            s.fmu._functions["fmi2FreeFMUstate"](s.c, ctypes.byref(states[n]))

    def close(self) -> None:
        """Terminate and free every instance (errors ignored), remove the unzipped FMUs.

        An instance that returned fmi2Fatal is left alone (not freed), as FMI 2.0 says.
        """
        for s in self.slaves.values():
            if s.c is not None and s.fatal:
                _LEAKED.append(s.fmu)
                s.c = None
            if s.c is not None:
                try:
                    s.fmu._functions["fmi2Terminate"](s.c)
                    s.fmu.freeInstance()
                except Exception:  # pragma: no cover - best effort on the way out
                    pass
                s.c = None
        shutil.rmtree(self._tmp, ignore_errors=True)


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


class FixedStep:
    """Fixed communication step, Gauss-Seidel or Jacobi. After a run: ``steps`` done,
    ``extremes`` (min, max) of the bound signal over every step."""

    def __init__(self, jacobi: bool) -> None:
        self.jacobi = jacobi
        self.steps = 0
        self.extremes = (math.inf, -math.inf)
        self.stats: dict[str, Any] = {}

    def __call__(self, system: System, ex: Experiment, rec: Recorder,
                 progress: Callable[[int], None] | None, bound: tuple[Any, int] | None) -> int:
        """Step from start to stop; returns the number of macro steps done."""
        jacobi = self.jacobi
        order = system.order
        n, h0, t0, stop, d = ex.n_steps, ex.step, ex.start, ex.stop, rec.decimation
        tick = max(1, n // 200)
        lo, hi = math.inf, -math.inf
        bbuf, bi = bound if bound else (None, 0)
        plan = [(s, s.links, s.in_buf, s.in_vr, s.n_in, s._set, s._do, s._get, s.c,
                 s.out_vr, s.n_out, s.out_buf) for s in order]
        k = 0
        try:
            for k in range(n):
                t = t0 + k * h0
                h = h0 if k < n - 1 else stop - t
                if jacobi:
                    for p in plan:
                        ib = p[2]
                        for j, src, i in p[1]:
                            ib[j] = src[i]
                    for s, _l, ib, ivr, nin, fset, fdo, _g, c, _v, _n, _b in plan:
                        s.t = t
                        if nin and (st := fset(c, ivr, nin, ib)) > 1:
                            s.check("fmi2SetReal", st)
                        if (st := fdo(c, t, h, 1)) > 1:
                            s.check("fmi2DoStep", st)
                    for p in plan:
                        s, fget, c, ovr, nout, ob = p[0], p[7], p[8], p[9], p[10], p[11]
                        s.t = t + h
                        if (st := fget(c, ovr, nout, ob)) > 1:
                            s.check("fmi2GetReal", st)
                else:
                    for s, links, ib, ivr, nin, fset, fdo, fget, c, ovr, nout, ob in plan:
                        s.t = t
                        if nin:
                            for j, src, i in links:
                                ib[j] = src[i]
                            if (st := fset(c, ivr, nin, ib)) > 1:
                                s.check("fmi2SetReal", st)
                        if (st := fdo(c, t, h, 1)) > 1:
                            s.check("fmi2DoStep", st)
                        s.t = t + h
                        if (st := fget(c, ovr, nout, ob)) > 1:
                            s.check("fmi2GetReal", st)
                if bbuf is not None:
                    yv = bbuf[bi]
                    if yv < lo:
                        lo = yv
                    if yv > hi:
                        hi = yv
                if (k + 1) % d == 0 or k == n - 1:
                    rec.sample(t + h)
                if progress is not None and k % tick == 0:
                    progress(k)
            k = n
        finally:
            self.steps = k
            self.extremes = (lo, hi)
            if progress is not None:
                progress(n)
        return n


def _adaptive() -> Any:
    from .adaptive import AdaptiveStep

    return AdaptiveStep()


def _implicit() -> Any:
    from .adaptive import ImplicitStep

    return ImplicitStep()


#: Algorithm name -> runner factory.
ALGORITHMS: dict[str, Callable[[], Any]] = {
    "gauss-seidel": lambda: FixedStep(jacobi=False),
    "jacobi": lambda: FixedStep(jacobi=True),
    "adaptive": _adaptive,
    "implicit": _implicit,
}


def _units(system: System) -> dict[str, str]:
    out = {}
    for s in system.slaves.values():
        for o in s.out_index:
            u = s.vars[o].declaredType.unit if s.vars[o].declaredType is not None else None
            out[f"{s.name}.{o}"] = s.vars[o].unit or u or "1"
    return out


def run_scenario(
    sc: Scenario,
    fmu_paths: dict[str, Path] | None = None,
    progress: bool = True,
) -> RunResult:
    """Run a scenario through the FMUs and evaluate its checks.

    Builds the FMUs if needed (``pmlm_model.build.ensure_fmus``). An FMU failure
    mid-run stops the run; the result keeps the series up to that point and the
    error (instance, call, time, logged text). Raises ScenarioError on a mismatch
    between the scenario and the built FMUs.
    """
    if fmu_paths is None:
        from ..build import ensure_fmus

        fmu_paths = ensure_fmus()
    ex = sc.experiment
    system = System(sc, fmu_paths)
    error: RunError | None = None
    wall = time.perf_counter()
    steps = 0
    rec: Recorder | None = None
    runner = ALGORITHMS[ex.algorithm]()
    try:
        system.initialize(ex.start, ex.stop)
        units = _units(system)
        cols = list(units)
        rec = Recorder(cols, units, ex.n_records, ex.decimation)
        a = 0
        for s in system.slaves.values():
            rec.sources.append((np.frombuffer(s.out_buf, dtype=np.float64), a, a + s.n_out))
            a += s.n_out
        rec.sample(ex.start)
        bound = None
        if sc.checks.signal:
            inst, var = sc.checks.signal.split(".", 1)
            s = system.slaves[inst]
            bound = (s.out_buf, s.out_index[var])
        bar = _progress(ex.n_steps, sc.name) if progress else None
        try:
            steps = runner(system, ex, rec, bar, bound)
        except FMUCallError as exc:
            error = exc.error
            steps = runner.steps
    except FMUCallError as exc:  # during initialisation
        error = exc.error
    finally:
        wall = time.perf_counter() - wall
        warnings = list(system.log.warnings)
        if system.log.n_warnings > len(warnings):
            warnings.append(f"... {system.log.n_warnings - len(warnings)} more warnings")
        system.close()
    if rec is None:
        t, cols_d, units = np.array([ex.start]), {}, {}
    else:
        t, cols_d = rec.series()
        units = rec.units
    extremes: tuple[float, float] | None = runner.extremes
    if extremes is not None and not math.isfinite(extremes[0]):
        extremes = None
    t_end = error.time if error is not None else ex.stop
    res = RunResult(
        scenario=sc, kind="cosimulation", time=t, columns=cols_d, units=units, steps=steps,
        wall_time_s=wall, algorithm=ex.algorithm, step=ex.step, t_end=t_end, error=error,
        warnings=warnings, extremes=extremes,
        extra={"gauss_seidel_order": [s.name for s in system.order],
               "output_interval": ex.step * ex.decimation, **runner.stats},
    )
    return evaluate(res)
