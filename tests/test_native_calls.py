"""The native binary forwards fmi2SetRealInputDerivatives / fmi2GetRealOutputDerivatives.

The contract with the slave class (pmlm_model/fmus/native/README.md): the binary calls
``set_real_input_derivatives(vrs, orders, values)`` and
``get_real_output_derivatives(vrs, orders) -> values`` with plain lists of int, int and
float; a Python exception is fmi2Error with its text logged and the instance stays
usable; a slave class without the method is fmi2Error "not supported by this FMU".
Driven through fmpy's FMU2Slave in a child process (the slave module is imported into
the process that loads the FMU).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "benchmarks"))

import soak  # noqa: E402

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="the linux64 binary only")

_DERIV = """
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class Deriv(Fmi2Slave):
    \"\"\"y = 2 u; the k-th derivative of y reported is 2 x the k-th derivative of u set.\"\"\"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.du = {}

    def set_real_input_derivatives(self, vrs, orders, values):
        if not (type(vrs) is list and type(orders) is list and type(values) is list
                and all(type(x) is int for x in vrs + orders)
                and all(type(x) is float for x in values)):
            raise TypeError(f"not lists of int, int, float: {vrs!r}, {orders!r}, {values!r}")
        if min(orders) < 1:
            raise ValueError(f"derivative orders {orders} must be >= 1")
        for vr, k, v in zip(vrs, orders, values):
            self.du[k] = v

    def get_real_output_derivatives(self, vrs, orders):
        if 9 in orders:
            return [0.0] * (len(vrs) + 1)
        if 8 in orders:
            return ["not a number"] * len(vrs)
        return [2.0 * self.du.get(k, 0.0) for k in orders]

    def do_step(self, t, h):
        self.u += h * self.du.get(1, 0.0)
        self.y = 2.0 * self.u
        return True
"""

_PLAIN = """
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class Plain(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, t, h):
        self.y = self.u
        return True
"""

_DRIVE = """
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi1 import FMICallException


def open_fmu(path):
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                  modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate(loggingOn=False)  # fmi2Error messages are logged regardless
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    return s, vr["u"], vr["y"]


def attempt(label, fn):
    try:
        print(label, "ok", fn(), flush=True)
    except FMICallException as e:
        print(label, "status", e.status, flush=True)


s, u, y = open_fmu(sys.argv[1])
attempt("set", lambda: s.setRealInputDerivatives([u, u], [1, 2], [0.25, -3.0]))
attempt("get", lambda: s.getRealOutputDerivatives([y, y, y], [2, 1, 3]))
attempt("set0", lambda: s.setRealInputDerivatives([u], [0], [1.0]))
attempt("count", lambda: s.getRealOutputDerivatives([y], [9]))
attempt("type", lambda: s.getRealOutputDerivatives([y], [8]))
s.doStep(0.0, 0.5)  # still usable after the errors, and the derivative took effect
attempt("y", lambda: s.getReal([y]))
s.terminate()
s.freeInstance()

p, u, y = open_fmu(sys.argv[2])
attempt("plain set", lambda: p.setRealInputDerivatives([u], [1], [1.0]))
attempt("plain get", lambda: p.getRealOutputDerivatives([y], [1]))
p.doStep(0.0, 0.5)
attempt("plain y", lambda: p.getReal([y]))
p.terminate()
p.freeInstance()
"""


def _native_fmu(tmp_path: Path, name: str, source: str) -> Path:
    from pythonfmu import FmuBuilder

    src = tmp_path / f"{name.lower()}.py"
    src.write_text(source)
    built = FmuBuilder.build_FMU(src, dest=tmp_path / "built")
    out = tmp_path / "native"
    out.mkdir(exist_ok=True)
    return soak.with_wrapper(Path(built), soak.wrapper_binary("native"), out)


def test_input_and_output_derivatives_reach_the_slave(tmp_path):
    deriv = _native_fmu(tmp_path, "Deriv", _DERIV)
    plain = _native_fmu(tmp_path, "Plain", _PLAIN)
    p = subprocess.run([sys.executable, "-c", _DRIVE, str(deriv), str(plain)],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    results = [ln for ln in p.stdout.splitlines() if ln.split(" ")[0] in
               ("set", "get", "set0", "count", "type", "y", "plain")]
    assert results == [
        "set ok None",
        "get ok [-6.0, 0.5, 0.0]",  # orders 2, 1, 3: 2 x (-3.0), 2 x 0.25, never set
        "set0 status 3",
        "count status 3",
        "type status 3",
        "y ok [0.25]",  # u = 0 + 0.5 s x 0.25 /s, y = 2 u
        "plain set status 3",
        "plain get status 3",
        "plain y ok [0.0]",
    ], p.stdout
    log = p.stdout + p.stderr
    assert ("Python exception in [setRealInputDerivatives] PyObject_CallMethod: "
            "ValueError('derivative orders [0] must be >= 1')") in log
    assert "the slave returned a different number of values than value references" in log
    assert ("Python exception in [getRealOutputDerivatives] PyObject_CallMethod: "
            "TypeError('must be real number, not str')") in log
    for fn, method in (("fmi2SetRealInputDerivatives", "set_real_input_derivatives"),
                       ("fmi2GetRealOutputDerivatives", "get_real_output_derivatives")):
        assert (f"FMI function not supported by this FMU: {fn} (its slave class has no "
                f"method {method})") in log


_SAME_NUMBERS = """
import os, sys, zipfile
from pathlib import Path
import numpy as np
sys.path.insert(0, sys.argv[1])
import soak
from pmlm_model.cosim.run.master import run_scenario
from pmlm_model.cosim.scenario.scenario_file import load_scenario
from pmlm_model.fmus.builder import ensure_fmus

fmus = ensure_fmus(sys.argv[2])
stock_bin = soak.wrapper_binary("pythonfmu")
out = Path(sys.argv[3])
stock = {n: soak.with_wrapper(p, stock_bin, out) for n, p in fmus.items()}
for n, p in stock.items():
    with zipfile.ZipFile(p) as zf:
        assert zf.read(f"binaries/linux64/{n}.so") == stock_bin.read_bytes()
from fmpy import extract
from pmlm_model.cosim.fmi.cs_instance import CSInstance
from pmlm_model.cosim.fmi.fmu_log import FmuLog
log = FmuLog()
print("reuse_states", *(CSInstance("p", "PMLMPlant", f["PMLMPlant"], extract(str(f["PMLMPlant"])),
                              log).reuse_states for f in (fmus, stock)), flush=True)
for name, stop in (("quickstart", 0.2), ("paper_exp_step_constrained", 0.1)):
    sc = load_scenario(Path(sys.argv[4]) / f"{name}.toml").with_overrides(stop=stop)
    a, b = run_scenario(sc, fmus, progress=False), run_scenario(sc, stock, progress=False)
    assert a.error is None and b.error is None, (a.error, b.error)
    same = (a.steps == b.steps and a.columns.keys() == b.columns.keys()
            and all(np.array_equal(a.columns[k], b.columns[k]) for k in a.columns))
    print(name, a.algorithm, a.steps, "same" if same else "DIFFERENT", flush=True)
os._exit(0)  # pythonfmu 0.7.0's binary may abort the process in its exit handlers
"""


def test_the_fmus_give_the_same_numbers_with_pythonfmus_own_binary(fmus, tmp_path):
    """win64 FMUs run on pythonfmu's prebuilt wrapper, which calls the same slave methods
    (get_real, set_real, do_step, the FMU state) its own way: a fixed-step and an
    implicit (rollback) run give the same series as with the native binary. The master
    updates kept FMU states in place with the native binary only: pythonfmu 0.7.0's
    fmi2GetFMUstate overwrites a state passed in, leaking it."""
    dest = next(iter(fmus.values())).parent
    p = subprocess.run([sys.executable, "-c", _SAME_NUMBERS, str(REPO / "benchmarks"),
                        str(dest), str(tmp_path), str(REPO / "scenarios")],
                       capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    reuse, *lines = [ln.split() for ln in p.stdout.splitlines()]
    assert reuse == ["reuse_states", "True", "False"], p.stdout
    assert [(ln[0], ln[1], ln[3]) for ln in lines] == [
        ("quickstart", "gauss-seidel", "same"),
        ("paper_exp_step_constrained", "implicit", "same")], p.stdout
    assert all(int(ln[2]) > 0 for ln in lines)
