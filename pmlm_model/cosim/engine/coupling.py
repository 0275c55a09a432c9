"""One macro step of the coupling, on the ports of a plan (plan.py).

Every algorithm steps with ``gauss_seidel_step`` (Jacobi with ``jacobi_step``; the
second-order implicit coupling with ``ramp_step``, inputs interpolated over the step).
A step reads in one direction, as FMPy's ``simulateCS`` does: inputs copied from
the connected output buffers -> fmi2SetReal -> fmi2DoStep -> the time advances
-> fmi2GetReal of the outputs a step needs. The FMU states for rollback
(fmi2GetFMUstate / fmi2SetFMUstate) are saved and restored here too.

``may_roll_back``: True when an fmi2SetFMUstate to an earlier state may follow the
step (the variable-step algorithms' trial steps); the doStep then passes
noSetFMUStatePriorToCurrentPoint = fmi2False (FMI 2.0, section 4.2.2), fmi2True
otherwise, so an FMU may free its history only on a promise the master keeps.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from .plan import Plan, Port

#: FMU states of some ports: port name -> fmi2FMUstate.
States = dict[str, Any]


def gauss_seidel_step(ports: Sequence[Port], t: float, h: float, may_roll_back: bool) -> None:
    """Step ``ports`` (the plan's order, or a part of it) from t to t + h; each port
    sees the outputs its predecessors produced in this step (``ramp_step`` with no
    ramp: every input held)."""
    ramp_step(ports, t, h, _NO_RAMPS, may_roll_back)


#: ``ramp_step``'s starts when no port interpolates its inputs.
_NO_RAMPS: dict[str, list[float]] = {}


def ramp_step(ports: Sequence[Port], t: float, h: float, starts: dict[str, list[float]],
              may_roll_back: bool) -> None:
    """``gauss_seidel_step``, except that the ports named in ``starts`` (FMUs that
    interpolate their inputs) see each connected input vary linearly over the step:
    its value at t (``starts[name]``, one per link) with the rate that reaches its
    source's output at t + h (fmi2SetRealInputDerivatives, order 1)."""
    no_prior = 0 if may_roll_back else 1
    t_end = t + h
    for port in ports:
        links = port.links
        if links:
            buf = port.in_buf
            start = starts.get(port.name)
            if start is None:
                for j, src, i in links:
                    buf[j] = src[i]
            else:
                rates = port.rate_buf
                for (j, src, i), a in zip(links, start):
                    buf[j] = a
                    rates[j] = (src[i] - a) / h
            if (status := port.set_inputs()) > 1:
                port.instance.raise_on_error("fmi2SetReal", status, t)
            if start is not None and (status := port.set_rates()) > 1:
                port.instance.raise_on_error("fmi2SetRealInputDerivatives", status, t)
        if (status := port.do_step(t, h, no_prior)) > 1:
            port.instance.raise_on_error("fmi2DoStep", status, t)
        if (status := port.read_step()) > 1:
            port.instance.raise_on_error("fmi2GetReal", status, t_end)


def jacobi_step(ports: Sequence[Port], t: float, h: float, may_roll_back: bool) -> None:
    """Step ``ports`` from t to t + h; every port sees the outputs of the previous step."""
    no_prior = 0 if may_roll_back else 1
    for port in ports:
        buf = port.in_buf
        for j, src, i in port.links:
            buf[j] = src[i]
    for port in ports:
        if port.links and (status := port.set_inputs()) > 1:
            port.instance.raise_on_error("fmi2SetReal", status, t)
        if (status := port.do_step(t, h, no_prior)) > 1:
            port.instance.raise_on_error("fmi2DoStep", status, t)
    t_end = t + h
    for port in ports:
        if (status := port.read_step()) > 1:
            port.instance.raise_on_error("fmi2GetReal", status, t_end)


def settle(plan: Plan, t: float) -> None:
    """Consistent outputs at the start: inputs and outputs in Gauss-Seidel order
    (the feedthrough of each port sees its sources' initial outputs)."""
    for port in plan.order:
        buf = port.in_buf
        for j, src, i in port.links:
            buf[j] = src[i]
        if port.links and (status := port.set_inputs()) > 1:
            port.instance.raise_on_error("fmi2SetReal", status, t)
        if (status := port.read_all()) > 1:
            port.instance.raise_on_error("fmi2GetReal", status, t)


def read_all(plan: Plan, t: float) -> None:
    """Read every output of every port (a step reads only what it needs), to record."""
    for port in plan.ports:
        if port.n_step < port.n_out and (status := port.read_all()) > 1:
            port.instance.raise_on_error("fmi2GetReal", status, t)


def save(ports: Sequence[Port], t: float) -> States:
    """fmi2GetFMUstate of ``ports`` at time t; free them with ``free``."""
    return {port.name: port.instance.get_state(t) for port in ports}


def restore(ports: Sequence[Port], states: States, t: float, read: bool = True) -> None:
    """fmi2SetFMUstate of ``ports`` to their ``states`` of time t; then (``read``)
    read the outputs a step needs again."""
    for port in ports:
        port.instance.set_state(states[port.name], t)
    if read:
        for port in ports:
            if (status := port.read_step()) > 1:
                port.instance.raise_on_error("fmi2GetReal", status, t)


def free(ports: Sequence[Port], states: States) -> None:
    for port in ports:
        port.instance.free_state(states[port.name])
