"""The FMUs' native wrapper ends cleanly: no use after free at process exit, no crash.

pythonfmu 0.7.0's wrapper released its interpreter keep-alive twice at exit (once by
the C++ static destructor, then again by the library destructor from _dl_fini), so a
plain script that ran an FMU and ended was sometimes killed by SIGABRT. The FMUs use
the plain-C binary of pmlm_model/fmus/native/ instead. These tests run real user processes
(fmpy.simulate_fmu scripts, ``pmlm run``, the container FMU) and look at how they end.
"""

from __future__ import annotations

import shutil
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "benchmarks"))

import soak  # noqa: E402

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="the linux64 wrapper only")


@pytest.fixture(scope="module")
def native_fmus(fmus, tmp_path_factory) -> dict[str, Path]:
    """The project's FMUs with the native wrapper in them, and the quickstart container.

    Once build.py ships the native wrapper, with_wrapper() is a plain copy.
    """
    binary = soak.wrapper_binary("native")
    work = tmp_path_factory.mktemp("native_fmus")
    paths = {n: soak.with_wrapper(p, binary, work) for n, p in fmus.items()}
    for name, p in paths.items():
        with zipfile.ZipFile(p) as zf:
            assert zf.read(f"binaries/linux64/{name}.so") == binary.read_bytes()
    from pmlm_model.cosim.scenario.scenario_file import load_scenario
    from pmlm_model.interop.container import build_container

    sc = load_scenario(REPO / "scenarios" / "quickstart.toml").with_overrides(stop=soak.STOP)
    paths["container"] = build_container(sc, paths, work / "quickstart_closed_loop.fmu")
    return paths


def test_patched_plant_has_no_invalid_access_at_run_or_exit(native_fmus, tmp_path):
    """valgrind over a simulate_fmu script of the plant: nothing invalid in the FMU binary."""
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind is not installed (apt-get install valgrind)")
    verdict, errors = soak.run_valgrind("simulate:PMLMPlant", native_fmus, tmp_path, 0)
    assert verdict == "ok"
    assert errors == [], errors
    # valgrind followed the process to its end (the exit handlers are where the bug was)
    log = (tmp_path / "valgrind_000.xml").read_text()
    assert log.count("<state>FINISHED</state>") == 1


def test_valgrind_check_sees_the_unpatched_use_after_free(tmp_path):
    """The parser counts an invalid read inside the FMU binary, from a recorded log."""
    (tmp_path / "log.xml").write_text(_UNPATCHED_LOG)
    (err,) = soak.valgrind_errors(tmp_path / "log.xml")
    assert err["kind"] == "InvalidRead" and err["at"][0] == "finalizePythonInterpreter"
    assert err["freed_by"][1] == "__run_exit_handlers"


def test_short_soak_has_no_abnormal_exit(native_fmus, tmp_path):
    """20 processes, every kind: each ends with status 0 and no heap message."""
    counts = soak.soak(native_fmus, tmp_path, n=20, jobs=2)
    assert sum(sum(c.values()) for c in counts.values()) == 20
    bad = {k: dict(c) for k, c in counts.items() if set(c) != {"ok"}}
    assert bad == {}


_RAISER = """
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class Raiser(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, t, h):
        if self.u < 0:
            raise ValueError(f"u = {self.u} < 0")
        self.y += self.u * h
        return True
"""

_DRIVE = """
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi1 import FMICallException

fmu = sys.argv[1]
md = read_model_description(fmu)
vr = {v.name: v.valueReference for v in md.modelVariables}
s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu),
              modelIdentifier=md.coSimulation.modelIdentifier)
s.instantiate(loggingOn=True)
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
s.exitInitializationMode()
s.setReal([vr["u"]], [1.0])
s.doStep(0.0, 0.1)
state = s.getFMUstate()
s.setReal([vr["u"]], [-1.0])
try:
    s.doStep(0.1, 0.1)
except FMICallException as e:
    print("status", e.status)
s.setFMUstate(state)  # FMI 2.0 recovery after fmi2Error
s.setReal([vr["u"]], [2.0])
s.doStep(0.1, 0.1)
print("y", s.getReal([vr["y"]])[0])
s.freeFMUstate(state)
s.terminate()
s.freeInstance()
"""


def test_python_exception_returns_error_and_the_instance_recovers(tmp_path):
    """A slave that raises: fmi2Error with the exception text (pythonfmu 0.7.0's own
    wrapper: fmi2Fatal, "unknown error", and an instance released twice); the state
    is restored, the instance steps again, is freed, and the process ends cleanly."""
    import subprocess

    from pythonfmu import FmuBuilder

    (tmp_path / "raiser.py").write_text(_RAISER)
    built = FmuBuilder.build_FMU(tmp_path / "raiser.py", dest=tmp_path / "built")
    out = tmp_path / "native"
    out.mkdir()
    fmu = soak.with_wrapper(Path(built), soak.wrapper_binary("native"), out)
    p = subprocess.run([sys.executable, "-c", _DRIVE, str(fmu)], capture_output=True,
                       text=True, timeout=120, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith(("status ", "y "))]
    assert lines == ["status 3", f"y {0.1 + 2.0 * 0.1!r}"], p.stdout
    assert "Python exception in [doStep] PyObject_CallMethod: ValueError('u = -1.0 < 0')" \
        in p.stdout + p.stderr


#: The error valgrind reports for pythonfmu 0.7.0's wrapper at the exit of a
#: simulate_fmu script (trimmed to the elements the parser reads).
_UNPATCHED_LOG = """<?xml version="1.0"?>
<valgrindoutput>
<error>
  <unique>0x33</unique>
  <kind>InvalidRead</kind>
  <what>Invalid read of size 4</what>
  <stack>
    <frame><fn>finalizePythonInterpreter</fn>
      <obj>/tmp/tmpx/binaries/linux64/PMLMPlant.so</obj></frame>
    <frame><fn>_dl_call_fini</fn><obj>/usr/lib/x86_64-linux-gnu/ld-linux-x86-64.so.2</obj></frame>
    <frame><fn>_dl_fini</fn><obj>/usr/lib/x86_64-linux-gnu/ld-linux-x86-64.so.2</obj></frame>
    <frame><fn>__run_exit_handlers</fn><obj>/usr/lib/x86_64-linux-gnu/libc.so.6</obj></frame>
  </stack>
  <auxwhat>Address 0xde86db8 is 8 bytes inside a block of size 128 free'd</auxwhat>
  <stack>
    <frame><fn>operator delete(void*, unsigned long)</fn>
      <obj>/usr/libexec/valgrind/vgpreload_memcheck-amd64-linux.so</obj></frame>
    <frame><fn>__run_exit_handlers</fn><obj>/usr/lib/x86_64-linux-gnu/libc.so.6</obj></frame>
    <frame><fn>exit</fn><obj>/usr/lib/x86_64-linux-gnu/libc.so.6</obj></frame>
  </stack>
</error>
<error>
  <kind>InvalidRead</kind>
  <what>Invalid read of size 8</what>
  <stack>
    <frame><fn>strncmp</fn><obj>/usr/lib/x86_64-linux-gnu/ld-linux-x86-64.so.2</obj></frame>
    <frame><fn>is_dst</fn><obj>/usr/lib/x86_64-linux-gnu/ld-linux-x86-64.so.2</obj></frame>
  </stack>
</error>
</valgrindoutput>
"""
