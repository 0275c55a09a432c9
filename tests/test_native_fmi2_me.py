"""FMI 2.0 Model Exchange through the native FMI 2.0 binary (pmlm_model/fmus/native).

A hand-made FMU: a pythonfmu ``Fmi2Slave`` subclass with ``FMI_INTERFACES =
("ModelExchange",)``, one state (dx/dt = -x, x(0) = 1), a time event at t = 0.5 that
doubles x, and an event indicator x - 0.3 (a state event where x falls through 0.3, at
t = ln(2 / 0.3)); ``enter_event_mode`` counts the events. fmpy's ``simulate_fmu``
(CVode) runs it as Model Exchange; the numbers are checked against the closed form.
fmi2Instantiate refuses an interface type the slave class does not serve, and a Model
Exchange function on a co-simulation instance (and the reverse) is fmi2Error.
"""

from __future__ import annotations

import ctypes
import math
import sys
import zipfile
from pathlib import Path

import pytest

from pmlm_model.fmus.native import build_wrapper as bw

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="the linux64 binary only")

BINARY = bw.HERE / "binaries" / bw.TARGETS["linux64"]["file"]
T_EVENT = 0.5
T_STATE_EVENT = math.log(2.0 / 0.3)

_SLAVE = """
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class Decay(Fmi2Slave):
    FMI_INTERFACES = ("ModelExchange",)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x, self.time, self.n_events, self.doubled = 1.0, 0.0, 0.0, False
        self.register_variable(Real("x", causality=Fmi2Causality.output))
        self.register_variable(Real("der_x", getter=lambda: -self.x))
        self.register_variable(Real("n_events", causality=Fmi2Causality.output))

    def do_step(self, t, h):  # abstract in Fmi2Slave; never called for Model Exchange
        raise NotImplementedError

    def set_time(self, t):
        self.time = t

    def get_number_of_continuous_states(self):
        return 1

    def get_continuous_states(self):
        return [self.x]

    def set_continuous_states(self, values):
        (self.x,) = values

    def get_continuous_state_derivatives(self):
        return [-self.x]

    def get_nominals_of_continuous_states(self, n):
        return [1.0] * n

    def get_number_of_event_indicators(self):
        return 1

    def get_event_indicators(self):
        return [self.x - 0.3]

    def enter_event_mode(self):
        self.n_events += 1

    def update_discrete_states(self):
        changed = False
        if not self.doubled and self.time >= 0.5 - 1e-12:
            self.x, self.doubled, changed = 2.0 * self.x, True, True
        return (False, False, False, changed, not self.doubled, 0.5)
"""

_MD = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Decay" guid="{decay-0001}"
                     numberOfEventIndicators="1" variableNamingConvention="flat">
  <ModelExchange modelIdentifier="Decay"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="output" variability="continuous"
                    initial="exact"><Real start="1.0"/></ScalarVariable>
    <ScalarVariable name="der(x)" valueReference="1" causality="local"
                    variability="continuous"><Real derivative="1"/></ScalarVariable>
    <ScalarVariable name="n_events" valueReference="2" causality="output"
                    variability="discrete" initial="exact"><Real start="0.0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="1"/><Unknown index="3"/></Outputs>
    <Derivatives><Unknown index="2"/></Derivatives>
    <InitialUnknowns><Unknown index="2"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


@pytest.fixture(scope="module")
def decay(tmp_path_factory) -> Path:
    """Decay.fmu: the modelDescription above, the slave module, the native binary."""
    pytest.importorskip("pythonfmu")
    fmu = tmp_path_factory.mktemp("me2") / "Decay.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", _MD)
        zf.writestr("resources/decay_slave.py", _SLAVE)
        zf.writestr("resources/slavemodule.txt", "decay_slave\n")
        zf.write(BINARY, "binaries/linux64/Decay.so")
    return fmu


def closed_form(t: float) -> float:
    return math.exp(-t) * (2.0 if t >= T_EVENT else 1.0)


def test_fmpy_runs_it_as_model_exchange_with_cvode(decay):
    from fmpy import simulate_fmu

    r = simulate_fmu(str(decay), fmi_type="ModelExchange", solver="CVode", stop_time=2.5,
                     output_interval=0.01, relative_tolerance=1e-8)
    t, x = r["time"], r["x"]
    assert t[0] == 0.0 and t[-1] == pytest.approx(2.5)
    err = max(abs(xi - closed_form(ti)) for ti, xi in zip(t, x)
              if abs(ti - T_EVENT) > 1e-9)  # at the event both values are recorded
    assert err < 1e-6, err
    assert x[-1] == pytest.approx(2.0 * math.exp(-2.5), rel=1e-6)
    assert x.max() == pytest.approx(2.0 * math.exp(-T_EVENT), rel=1e-6)  # after the doubling
    # enter_event_mode at the time event and at the state event (x through 0.3)
    assert r["n_events"][-1] == 2.0
    first = next(ti for ti, n in zip(t, r["n_events"]) if n == 2.0)  # recorded at the event
    assert first == pytest.approx(T_STATE_EVENT, abs=1e-5)


def _instantiate(lib, kind: int, resources: str, guid: bytes, seen: list):
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, st, cat, msg: seen.append((st, msg)))
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    c = lib.fmi2Instantiate(b"t", kind, guid, resources.encode(), ctypes.byref(cb), 0, 0)
    return c, cb


def test_an_interface_type_the_class_does_not_serve_is_refused(decay, fmus, tmp_path):
    """Decay serves Model Exchange only, the PMLM FMUs (no FMI_INTERFACES) co-simulation
    only: fmi2Instantiate returns NULL and logs why."""
    from fmpy import read_model_description

    cases = [(decay, 1, b"serves ModelExchange, not CoSimulation"),
             (fmus["Trajectory"], 0, b"serves CoSimulation, not ModelExchange")]
    for fmu, kind, why in cases:
        where = tmp_path / fmu.stem
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(where)
        md = read_model_description(str(fmu))
        lib = ctypes.CDLL(str(where / "binaries/linux64" / f"{fmu.stem}.so"))
        seen: list = []
        c, _cb = _instantiate(lib, kind, (where / "resources").as_uri(), md.guid.encode(), seen)
        assert c is None, fmu
        assert seen and seen[-1][0] == 3 and why in seen[-1][1], seen


def test_a_function_of_the_other_interface_is_an_error(decay, tmp_path):
    from fmpy import read_model_description

    where = tmp_path / "decay"
    with zipfile.ZipFile(decay) as zf:
        zf.extractall(where)
    lib = ctypes.CDLL(str(where / "binaries/linux64/Decay.so"))
    seen: list = []
    guid = read_model_description(str(decay)).guid.encode()
    c, _cb = _instantiate(lib, 0, (where / "resources").as_uri(), guid, seen)
    assert c is not None, seen
    comp = ctypes.c_void_p(c)
    x = (ctypes.c_double * 1)()
    assert lib.fmi2GetContinuousStates(comp, x, ctypes.c_size_t(1)) == 0 and x[0] == 1.0
    assert lib.fmi2DoStep(comp, ctypes.c_double(0.0), ctypes.c_double(0.1), 1) == 3
    assert seen[-1][1] == b"fmi2DoStep: not a function of a Model Exchange instance", seen
    assert lib.fmi2GetDerivatives(comp, x, ctypes.c_size_t(1)) == 0 and x[0] == -1.0
    lib.fmi2FreeInstance(comp)
