"""The coupling plan: what a run of a scenario steps, compiled once before the loop.

Per instance (``Port``): the connected inputs (value references, a ctypes buffer,
and for each input the output buffer and position it is copied from), the Real
outputs (value references and a ctypes buffer; the first ``n_step`` of them are
the ones a step reads: connected outputs, the bound signal, ``h_stable``) and the
FMI calls of a step bound to those buffers. Then the Gauss-Seidel order, the
output grid, and the outputs the variable-step algorithms read (the coupled
states, the feedthrough unknowns, ``h_stable``).

The flow of a run: Scenario (scenario_file.py, data) -> System (system.py: the FMU
instances, loaded and initialised) -> ``compile_plan`` (here) -> an algorithm
(fixed_step.py, adaptive.py, implicit.py; each steps with coupling.py) -> Recorder.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..fmi.cs_instance import CSInstance
from ..scenario.scenario_file import DEFAULT_OUTPUT_INTERVAL, Experiment, Scenario
from .system import System

#: (buffer, index): where one output value lives during a run.
Signal = tuple[Any, int]


@dataclass(eq=False, slots=True)
class Port:
    """One FMU instance as a step sees it."""

    instance: CSInstance
    name: str
    #: (input position, source output buffer, position there), one per connected input
    links: tuple[tuple[int, Any, int], ...]
    in_vr: Any  #: value references of the connected inputs (ctypes array)
    in_buf: Any
    out_vr: Any  #: value references of the Real outputs, the step's first (ctypes array)
    out_buf: Any
    n_out: int
    n_step: int  #: outputs a step reads: the first n_step of out_buf
    out_index: dict[str, int]  #: Real output -> position in out_buf
    column_index: list[int]  #: positions in out_buf of the Real outputs in column order
    set_inputs: Callable[[], int]  #: fmi2SetReal of in_buf (status)
    do_step: Callable[[float, float, int], int]  #: fmi2DoStep(t, h, noSetFMUStatePrior...)
    read_step: Callable[[], int]  #: fmi2GetReal of the first n_step outputs
    read_all: Callable[[], int]  #: fmi2GetReal of every Real output
    #: rates of the connected inputs (ctypes array; None if the FMU cannot interpolate)
    rate_buf: Any = None
    #: fmi2SetRealInputDerivatives (order 1) of rate_buf for the connected inputs (status)
    set_rates: Callable[[], int] | None = None


@dataclass(frozen=True)
class OutputGrid:
    """Where the recorder samples: every ``decimation``-th fixed step, or (variable
    steps) every ``interval`` seconds from the start, the stop time included."""

    interval: float  #: seconds between recorded samples (the last one may be shorter)
    decimation: int  #: fixed steps per sample (1 for variable steps)
    points: int  #: grid points after the start (variable steps: the stop time the last)
    variable_step: bool

    @property
    def n_records(self) -> int:
        """Rows the recorder needs (the start, the points, and slack)."""
        return self.points + 3


def output_grid(ex: Experiment, variable_step: bool) -> OutputGrid:
    """The output grid of an experiment under a fixed- or variable-step algorithm."""
    if variable_step:
        interval = ex.output_interval or DEFAULT_OUTPUT_INTERVAL
        n = math.ceil((ex.stop - ex.start) / interval - 1e-9)
        return OutputGrid(interval, 1, n, True)
    return OutputGrid(ex.step * ex.decimation, ex.decimation, ex.n_steps // ex.decimation,
                      False)


@dataclass(eq=False)
class Plan:
    """Everything a run steps and records, resolved once."""

    experiment: Experiment
    ports: list[Port]  #: in scenario order (the recorder's column order)
    order: list[Port]  #: Gauss-Seidel order
    grid: OutputGrid
    bound: Signal | None  #: the bound signal ([checks] signal), read after every step
    state_outputs: list[Signal]  #: connected outputs that depend on no input (plant y)
    feedthrough: list[Signal]  #: connected outputs that depend on inputs (controller v)
    h_stable: list[Signal]  #: the h_stable outputs a step reads (if the algorithm uses them)

    def port(self, name: str) -> Port:
        return next(p for p in self.ports if p.name == name)

    def signal(self, name: str) -> Signal:
        """(buffer, index) of an output ``instance.variable``."""
        inst, var = name.split(".", 1)
        p = self.port(inst)
        return p.out_buf, p.out_index[var]

    def units(self) -> dict[str, str]:
        """``instance.output`` -> unit, in the recorder's column order (each instance's
        Real outputs in modelDescription order)."""
        return {f"{p.name}.{o}": p.instance.unit(o) for p in self.ports for o in p.instance.outputs}


def gauss_seidel_order(sc: Scenario, instances: dict[str, CSInstance]) -> list[str]:
    """Instance names ordered by the connections: a source before a destination whose
    connected outputs depend directly on that input (ModelStructure); scenario order
    otherwise (and to break a loop)."""
    used = {(c.src, c.src_var) for c in sc.connections}
    deps: dict[str, set[str]] = {n: set() for n in instances}
    for n, s in instances.items():
        feed = set()
        for u in s.md.outputs:
            if (n, u.variable.name) in used:
                if u.dependencies is None:
                    feed.update(s.inputs)
                else:
                    feed.update(d.name for d in u.dependencies)
        for c in sc.connections:
            if c.dst == n and c.dst_var in feed and c.src != n:
                deps[n].add(c.src)
    order: list[str] = []
    names = list(instances)
    while len(order) < len(names):
        ready = [n for n in names if n not in order and deps[n] <= set(order)]
        order.append(ready[0] if ready else next(n for n in names if n not in order))
    return order


def _coupled_outputs(sc: Scenario, instances: dict[str, CSInstance],
                     ports: dict[str, Port], feedthrough: bool) -> list[Signal]:
    """Connected outputs that depend on inputs (``feedthrough``) or on none (states)."""
    used = {(c.src, c.src_var) for c in sc.connections}
    out = []
    for name, s in instances.items():
        p = ports[name]
        for u in s.md.outputs:
            var = u.variable.name
            if (name, var) in used and var in p.out_index and \
                    (u.dependencies != [] if feedthrough else u.dependencies == []):
                out.append((p.out_buf, p.out_index[var]))
    return out


def compile_plan(sc: Scenario, system: System, variable_step: bool,
                 uses_h_stable: bool) -> Plan:
    """The plan of an initialised system under an algorithm with these traits (read
    from the registry, registry.py, by the caller)."""
    instances = system.instances
    step_outputs = {(c.src, c.src_var) for c in sc.connections}
    if sc.checks.signal:
        step_outputs.add(tuple(sc.checks.signal.split(".", 1)))
    if uses_h_stable:
        step_outputs |= {(n, "h_stable") for n, s in instances.items() if "h_stable" in s.outputs}
    ports: dict[str, Port] = {}
    for name, s in instances.items():  # outputs first: the links point into their buffers
        first = [o for o in s.outputs if (name, o) in step_outputs]
        order = first + [o for o in s.outputs if (name, o) not in step_outputs]
        out_index = {o: i for i, o in enumerate(order)}
        n_out, n_step = len(order), len(first)
        out_vr = (ctypes.c_uint * n_out)(*(s.vr(o) for o in order))
        out_buf = (ctypes.c_double * n_out)()
        ports[name] = Port(
            instance=s, name=name, links=(), in_vr=None, in_buf=None, out_vr=out_vr,
            out_buf=out_buf, n_out=n_out,
            n_step=n_step, out_index=out_index,
            column_index=[out_index[o] for o in s.outputs],
            set_inputs=_nothing, do_step=s.do_step,
            read_step=s.bind("fmi2GetReal", out_vr, n_step, out_buf) if n_step else _nothing,
            read_all=s.bind("fmi2GetReal", out_vr, n_out, out_buf),
        )
    for name, p in ports.items():
        conns = [c for c in sc.connections if c.dst == name]
        n_in = len(conns)
        p.in_vr = (ctypes.c_uint * n_in)(*(p.instance.vr(c.dst_var) for c in conns))
        p.in_buf = (ctypes.c_double * n_in)()
        p.links = tuple((j, ports[c.src].out_buf, ports[c.src].out_index[c.src_var])
                        for j, c in enumerate(conns))
        if n_in:
            p.set_inputs = p.instance.bind("fmi2SetReal", p.in_vr, n_in, p.in_buf)
            if p.instance.can_interpolate:
                p.rate_buf = (ctypes.c_double * n_in)()
                p.set_rates = p.instance.bind("fmi2SetRealInputDerivatives", p.in_vr, n_in,
                                           (ctypes.c_int * n_in)(*[1] * n_in), p.rate_buf)
    ex = sc.experiment
    plan = Plan(
        experiment=ex,
        ports=list(ports.values()),
        order=[ports[n] for n in gauss_seidel_order(sc, instances)],
        grid=output_grid(ex, variable_step),
        bound=None,
        state_outputs=_coupled_outputs(sc, instances, ports, feedthrough=False),
        feedthrough=_coupled_outputs(sc, instances, ports, feedthrough=True),
        h_stable=[(p.out_buf, p.out_index["h_stable"]) for p in ports.values()
                  if uses_h_stable and "h_stable" in p.out_index],
    )
    if sc.checks.signal:
        plan.bound = plan.signal(sc.checks.signal)
    return plan


def _nothing() -> int:
    return 0
