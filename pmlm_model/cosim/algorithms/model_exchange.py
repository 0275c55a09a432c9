"""The model-exchange algorithm: a scenario through Model Exchange FMUs (FMI 3.0 by
default, FMI 2.0 with ``experiment.model_exchange_fmi = "2.0"``).

No communication step: every FMU's continuous states (the plant's y, y_dot) are
integrated together by one stiff solver (scipy's Radau), and at every right-hand side
the connections are evaluated in dependency order (plan.gauss_seidel_order: the
trajectory, then the controller whose v depends on y and y_ref, then the plant's
derivatives), so the controller's output is never held. What remains is the solver's
error alone: the run gives the monolithic reference's answer (reference_run.py) through
the FMUs, a second route from the FMUs to the equations.

Time events (the trajectory's breakpoints, the disturbance's pulse edges, signalled
by the FMUs as nextEventTime) end a solver segment: the FMUs get an event update
there and the solver restarts. The outputs are recorded on the output grid (the
experiment's output_interval) from the solver's dense output, each sample evaluated
through the FMUs at that state. The scenario's coupling tolerances do not apply
(no coupling error): the solver runs at ``RTOL`` and ``ATOL`` x each state's nominal
value, with at most the experiment's max_step.
"""

from __future__ import annotations

import ctypes
import math
import time
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from ...fmus.kinds import ensure_kind, kind_of
from ..engine.plan import gauss_seidel_order, output_grid
from ..engine.results import RunResult, evaluate
from ..engine.system import check_names
from ..errors import FMUCallError, RunFailure, ScenarioError
from ..fmi.fmu_log import FmuLog
from ..fmi.me_instance import ME_INSTANCES, MEInstance
from ..fmi.unpacked import unpacked
from ..scenario.scenario_file import Scenario

#: Relative tolerance of the solver (the monolithic reference's rtol is 1e-8).
RTOL = 1e-10
#: Absolute tolerance per unit of a state's nominal value (plant: 0.01 m, 1 m/s).
ATOL = 1e-12
METHOD = "Radau"


def model_exchange_fmus(fmu_paths: dict[str, Path] | None, fmi: str = "3.0",
                        kind: str = "python") -> dict[str, Path]:
    """The Model Exchange FMUs to run: ``fmu_paths`` if they are ones (of either FMI
    version), else the current build of FMI version ``fmi`` and of ``kind`` (python,
    native) in the user cache (pmlm_model.fmus.kinds.ensure_kind, built if needed)."""
    if fmu_paths:
        try:
            mds = [read_model_description(str(p)) for p in fmu_paths.values()]
        except Exception:  # noqa: BLE001 - not readable: the cache's FMUs are used
            mds = []
        if mds and all(md.fmiVersion in ME_INSTANCES and md.modelExchange is not None
                       for md in mds):
            return dict(fmu_paths)
    return ensure_kind(kind, fmi=fmi, interface="me")


class _Port:
    """One instance as the right-hand side sees it: connected inputs and read outputs."""

    def __init__(self, inst: MEInstance, read: list[str]) -> None:
        self.inst = inst
        self.name = inst.name
        self.read = read
        self.read_vr = (ctypes.c_uint32 * len(read))(*(inst.vr(o) for o in read))
        self.read_buf = (ctypes.c_double * len(read))()
        self.links: list[tuple[int, _Port, int]] = []
        self.in_vr = None
        self.in_buf = None
        self.x_buf = (ctypes.c_double * max(1, inst.n_states))()
        self.dx_buf = (ctypes.c_double * max(1, inst.n_states))()


class ModelExchangeRun:
    """The instances of a scenario, initialised, and the coupled right-hand side."""

    def __init__(self, sc: Scenario, fmu_paths: dict[str, Path]) -> None:
        self.sc = sc
        self.log = FmuLog()
        self.instances: dict[str, MEInstance] = {}
        self.nfev = 0
        for inst in sc.fmus.values():
            if inst.type not in fmu_paths:
                raise ScenarioError(sc.source, f"fmus.{inst.name}.type",
                                    f"a built FMU ({', '.join(fmu_paths)})", inst.type)
            path = Path(fmu_paths[inst.type])
            # (fmu_file_checks.py checks FMI 2.0 co-simulation files only)
            binding = ME_INSTANCES.get(read_model_description(str(path)).fmiVersion,
                                       ME_INSTANCES["3.0"])
            self.instances[inst.name] = binding(inst.name, inst.type, path, unpacked(path),
                                                self.log)
        check_names(self.sc, self.instances)

    def initialize(self, start: float, stop: float) -> None:
        """Instantiate and initialise every instance; compile the right-hand side."""
        sc = self.sc
        for s in self.instances.values():
            s.instantiate()
            for p, v in sc.fmus[s.name].parameters.items():
                s.set_value(p, v, start)
            s.initialize(start, stop)
        used = {(c.src, c.src_var) for c in sc.connections}
        ports = {n: _Port(s, [o for o in s.outputs if (n, o) in used])
                 for n, s in self.instances.items()}
        for name, p in ports.items():
            conns = [c for c in sc.connections if c.dst == name]
            p.in_vr = (ctypes.c_uint32 * len(conns))(*(p.inst.vr(c.dst_var) for c in conns))
            p.in_buf = (ctypes.c_double * len(conns))()
            p.links = [(j, ports[c.src], ports[c.src].read.index(c.src_var))
                       for j, c in enumerate(conns)]
        self.ports = ports
        self.order = [ports[n] for n in gauss_seidel_order(sc, self.instances)]
        rank = {p.name: k for k, p in enumerate(self.order)}
        self.late = [p for p in self.order
                     if any(rank[src.name] >= rank[p.name] for _, src, _ in p.links)]
        self.stateful = [p for p in ports.values() if p.inst.n_states]
        self.slices = []
        a = 0
        for p in self.stateful:
            self.slices.append((p, a, a + p.inst.n_states))
            a += p.inst.n_states
        self.n_states = a
        x0 = []
        nominals = []
        for p in self.stateful:
            x0 += p.inst.get_states(start)
            nominals += [float(v) for v in p.inst.nominals(start)]
        self.x0 = np.array(x0)
        self.nominals = np.array(nominals)

    def _evaluate(self, t: float, x) -> bool:
        """Time and states into the FMUs, the connections in dependency order; False if a
        connected value is not finite (a trial point the controller cannot evaluate)."""
        for p in self.ports.values():
            p.inst.set_time(t)
        for p, a, b in self.slices:
            buf = p.x_buf
            for i in range(b - a):
                buf[i] = x[a + i]
            p.inst.set_states(buf, t)
        for p in self.order:
            if p.links and not self._set_inputs(p, t):
                return False
            if p.read:
                p.inst.get_float64(p.read_vr, p.read_buf, len(p.read), t)
        # inputs whose sources come later in the order (the plant's v: its derivatives and
        # y_ddot depend on it, its connected outputs y, y_dot do not)
        for p in self.late:
            if not self._set_inputs(p, t):
                return False
        return True

    @staticmethod
    def _set_inputs(p: _Port, t: float) -> bool:
        buf = p.in_buf
        for j, src, i in p.links:
            val = src.read_buf[i]
            if not math.isfinite(val):
                return False
            buf[j] = val
        p.inst.set_float64(p.in_vr, buf, len(p.links), t)
        return True

    def rhs(self, t: float, x) -> np.ndarray:
        self.nfev += 1
        dx = np.empty(self.n_states)
        if not self._evaluate(t, x):
            dx[:] = math.nan
            return dx
        for p, a, b in self.slices:
            p.inst.derivatives(p.dx_buf, t)
            dx[a:b] = p.dx_buf[: b - a]
        return dx

    def outputs_at(self, t: float, x) -> dict[str, np.ndarray]:
        """Every Float64 output of every instance at (t, x), in scenario order."""
        self._evaluate(t, x)
        out = {}
        for p in self.ports.values():
            s = p.inst
            n = len(s.outputs)
            vr = (ctypes.c_uint32 * n)(*(s.vr(o) for o in s.outputs))
            buf = (ctypes.c_double * n)()
            s.get_float64(vr, buf, n, t)
            for o, v in zip(s.outputs, buf):
                out[f"{p.name}.{o}"] = v
        return out

    def next_event(self) -> float:
        times = [s.next_event for s in self.instances.values() if s.next_event is not None]
        return min(times) if times else math.inf

    def event(self, t: float, x) -> None:
        self._evaluate(t, x)
        for s in self.instances.values():
            s.event(t)

    def close(self) -> None:
        for s in self.instances.values():
            s.close()


def run_model_exchange(sc: Scenario, fmu_paths: dict[str, Path] | None = None,
                       progress: bool = True) -> RunResult:
    """Run ``sc`` through the Model Exchange FMUs under one stiff solver; checks evaluated
    (as master.run_scenario). An FMU failure stops the run and keeps what was recorded."""
    from scipy.integrate import solve_ivp  # here: a co-simulation run needs no scipy

    ex = sc.experiment
    paths = model_exchange_fmus(fmu_paths, ex.model_exchange_fmi, ex.fmus)
    grid = output_grid(ex, True)
    t_out = ex.start + grid.interval * np.arange(grid.points + 1)
    t_out[-1] = ex.stop
    run = ModelExchangeRun(sc, paths)
    error: RunFailure | None = None
    rows: list[dict[str, float]] = []
    times: list[float] = []
    lo, hi = math.inf, -math.inf
    steps = 0
    wall = time.perf_counter()
    try:
        run.initialize(ex.start, ex.stop)
        atol = ATOL * run.nominals
        t, x = ex.start, run.x0
        k = 0
        while k < len(t_out):
            if t_out[k] <= t:  # the start, or a grid point on an event
                rows.append(run.outputs_at(float(t_out[k]), x))
                times.append(float(t_out[k]))
                k += 1
                continue
            t_event = run.next_event()
            end = min(t_event, ex.stop)
            t_eval = t_out[(t_out > t) & (t_out <= end)]
            sol = solve_ivp(run.rhs, (t, end), x, method=METHOD, rtol=RTOL, atol=atol,
                            max_step=ex.max_step, dense_output=True)
            if sol.status != 0:
                logged = " | ".join(filter(None, (run.log.text(n) for n in run.instances)))
                raise FMUCallError(RunFailure("model-exchange", f"solve_ivp({METHOD})", t,
                                            "error", f"{sol.message} (FMUs: {logged})"))
            steps += sol.t.size - 1  # accepted solver steps
            for ti in t_eval.tolist():
                xi = sol.y[:, -1] if ti == end else sol.sol(ti)
                rows.append(run.outputs_at(ti, xi))
                times.append(ti)
            k += t_eval.size
            t, x = end, sol.y[:, -1]
            if end >= ex.stop:
                break
            run.event(t, x)
    except FMUCallError as exc:
        error = exc.error
    finally:
        wall = time.perf_counter() - wall
        messages = [e.as_dict() for e in run.log.summary()]
        run.close()
    columns: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    for name, s in run.instances.items():
        for o in s.outputs:
            key = f"{name}.{o}"
            columns[key] = np.array([r[key] for r in rows])
            units[key] = s.unit(o)
    signal = sc.checks.signal
    if signal in columns and columns[signal].size:
        lo, hi = float(np.min(columns[signal])), float(np.max(columns[signal]))
    res = RunResult(
        scenario=sc, kind="cosimulation", time=np.array(times), columns=columns, units=units,
        steps=steps, wall_time_s=wall, algorithm=ex.algorithm, step=None,
        t_end=error.time if error is not None else ex.stop, error=error, warnings=messages,
        extremes=(lo, hi) if math.isfinite(lo) else None,
        extra={"gauss_seidel_order": [p.name for p in getattr(run, "order", [])],
               "output_interval": grid.interval, "solver": METHOD, "rtol": RTOL,
               "atol_per_nominal": ATOL, "nfev": run.nfev,
               "fmus": kind_of(paths), "fmu_files": {n: str(p) for n, p in paths.items()}},
    )
    return evaluate(res)
