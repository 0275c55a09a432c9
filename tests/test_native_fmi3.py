"""The FMI 3.0 FMUs' own binary (pmlm_model/fmus/native/src/pmlm_fmi3.c), through real importers.

pythonfmu3 0.3.4's prebuilt binary turns a Python exception into fmi3Fatal and releases
the instance's Python objects (then again at fmi3FreeInstance), reads freed memory at
process exit, drops fmi3EnterInitializationMode's startTime and leaves 41 Python symbols
undefined. The FMUs' x86_64-linux binary is ours instead; these tests drive built FMUs
with fmpy (FMU3Slave, FMU3Model), in child processes (under valgrind when it is
installed) and, when it is built, the Modelica Reference-FMUs' fmusim.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

pytest.importorskip("pythonfmu3")

from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi3 import FMU3Model, FMU3Slave  # noqa: E402

from pmlm_model import core  # noqa: E402
from pmlm_model.fmus.builder import build_fmus  # noqa: E402
from pmlm_model.fmus.native import build_wrapper as bw  # noqa: E402

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="the x86_64-linux binary only")

REPO = Path(__file__).resolve().parent.parent
SHIPPED = bw.HERE / "binaries" / bw.TARGETS3["x86_64-linux"]["file"]
ODD = "x y/jürgen #1"  # a space, a non-ASCII character, a '#'


@pytest.fixture(scope="module")
def fmi3(tmp_path_factory) -> dict[str, dict[str, Path]]:
    dest = tmp_path_factory.mktemp("native3")
    return {k: {p.stem: p for p in build_fmus(dest=dest / k, fmi="3.0", interface=k)}
            for k in ("me", "cs")}


def _open(fmu: Path, kind: str, where: Path | None = None, logging: bool = False):
    """fmpy's FMU3Model / FMU3Slave of ``fmu`` (extracted to ``where`` if given), instantiated
    with a logger; (instance, value references, messages as (status, category, text))."""
    if where is None:
        d = extract(str(fmu))
    else:
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(where)
        d = str(where)
    md = read_model_description(d)
    cls, mi = (FMU3Model, md.modelExchange) if kind == "me" else (FMU3Slave, md.coSimulation)
    inst = cls(guid=md.guid, unzipDirectory=d, modelIdentifier=mi.modelIdentifier,
               instanceName="t")
    messages: list[tuple[int, str, str]] = []
    inst.instantiate(loggingOn=logging, logMessage=lambda env, status, cat, msg: messages.append(
        (status, cat.decode(), msg.decode())))
    return inst, {v.name: v.valueReference for v in md.modelVariables}, messages


def _derivatives(fmu) -> list[float]:
    from ctypes import c_double

    dx = (c_double * 2)()
    fmu.getContinuousStateDerivatives(dx, 2)
    return list(dx)


# -- (1) a Python exception: fmi3Error with its text, the instance recovers -------------------


def test_me_exception_is_error_with_its_text_and_the_instance_recovers(fmi3):
    """m(t) <= 0 in the plant's derivatives raises in the slave: fmi3Error (pythonfmu3's
    binary: fmi3Fatal and a released instance) with the slave's reason and the exception
    logged; after fmi3SetFMUState and after fmi3Reset the instance computes again."""
    fmu, vr, msgs = _open(fmi3["me"]["PMLMPlant"], "me")
    p = core.PlantParams(dm_freq=1.0)  # m(t) = 1.4 + 5 sin(t): <= 0 from t = 3.42 s
    fmu.setFloat64([vr["dm_freq"]], [1.0])
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    fmu.enterContinuousTimeMode()
    state = fmu.getFMUState()
    fmu.setTime(4.0)
    with pytest.raises(FMICallException) as exc:
        _derivatives(fmu)
    assert exc.value.status == 3  # fmi3Error
    (error,) = [m for s, _, m in msgs if s == 3]  # the reason, one line (no echo after it)
    assert "mass m(t) = " in error and "is not positive at t = 4.0 s" in error
    fmu.setFMUState(state)  # FMI 3.0 recovery after fmi3Error
    fmu.setTime(0.5)
    expect = [0.0, core.acceleration(p, 0.5, 0.0, 0.0, 0.0, 0.0)]
    assert _derivatives(fmu) == pytest.approx(expect, rel=1e-12, abs=1e-15)
    fmu.reset()
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    fmu.setTime(4.0)  # dm_freq is back at its start value 0.01: m(4) > 0
    assert math.isfinite(_derivatives(fmu)[1])
    fmu.freeFMUState(state)
    fmu.terminate()
    fmu.freeInstance()


_RAISER = """
from pythonfmu3 import Fmi3Causality, Fmi3Slave, Float64


class Raiser(Fmi3Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent))
        self.register_variable(Float64("u", causality=Fmi3Causality.input))
        self.register_variable(Float64("y", causality=Fmi3Causality.output))

    def do_step(self, t, h):
        if self.u < 0:
            raise ValueError(f"u = {self.u} < 0")
        self.y += self.u * h
        return True
"""


def test_cs_exception_in_a_plain_pythonfmu3_slave(tmp_path):
    """A pythonfmu3 Fmi3Slave (getter/setter variables, do_step returning True) built by
    pythonfmu3, its binary replaced by ours: a raising doStep is fmi3Error with the text,
    the state set back, the instance steps again."""
    from pythonfmu3 import FmuBuilder

    # a module name of its own: the builder imports it, and it stays in sys.modules
    (tmp_path / "raiser_fmi3.py").write_text(_RAISER)
    try:
        built = Path(FmuBuilder.build_FMU(tmp_path / "raiser_fmi3.py", dest=tmp_path / "built"))
    finally:
        sys.modules.pop("raiser_fmi3", None)
    fmu = tmp_path / "Raiser.fmu"
    with zipfile.ZipFile(built) as src, zipfile.ZipFile(fmu, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "binaries/x86_64-linux/Raiser.so":
                data = SHIPPED.read_bytes()
            dst.writestr(item, data)
    s, vr, msgs = _open(fmu, "cs")
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    s.setFloat64([vr["u"]], [1.0])
    s.doStep(0.0, 0.1)
    state = s.getFMUState()
    s.setFloat64([vr["u"]], [-1.0])
    with pytest.raises(FMICallException) as exc:
        s.doStep(0.1, 0.1)
    assert exc.value.status == 3
    assert (3, "logStatusError", "Python exception in [doStep] PyObject_CallMethod: "
            "ValueError('u = -1.0 < 0')") in msgs
    s.setFMUState(state)
    s.setFloat64([vr["u"]], [2.0])
    s.doStep(0.1, 0.1)
    assert s.getFloat64([vr["y"]]) == [0.1 + 2.0 * 0.1]
    s.freeFMUState(state)
    s.terminate()
    s.freeInstance()


def test_unsupported_functions_are_errors_with_a_message(fmi3):
    s, vr, msgs = _open(fmi3["cs"]["PMLMPlant"], "cs")
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    with pytest.raises(FMICallException) as exc:
        s.getFloat32([vr["v"]])
    assert exc.value.status == 3
    with pytest.raises(FMICallException):
        s.getDirectionalDerivative([vr["y"]], [vr["v"]], [1.0])
    with pytest.raises(FMICallException):
        s.enterConfigurationMode()
    texts = [m for st, _, m in msgs if st == 3]
    assert texts[0] == "FMI function not supported by this FMU: fmi3GetFloat32 (the FMU has " \
                       "no such variable)"
    assert texts[1] == "FMI function not supported by this FMU: fmi3GetDirectionalDerivative"
    assert texts[2].startswith("FMI function not supported by this FMU: "
                               "fmi3EnterConfigurationMode")
    s.setFloat64([vr["v"]], [10.0])
    s.doStep(0.0, 0.01)  # still usable
    assert s.getFloat64([vr["y_dot"]])[0] > 0.0
    s.terminate()
    s.freeInstance()


# -- (2) process exit: three instances, then exit; valgrind --------------------------------

_THRICE = """
import sys
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave

fmu = sys.argv[1]
md = read_model_description(fmu)
vr = {v.name: v.valueReference for v in md.modelVariables}
where = extract(fmu)
for i in range(3):
    s = FMU3Slave(guid=md.guid, unzipDirectory=where,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"p{i}")
    s.instantiate()
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    s.setFloat64([vr["v"]], [10.0])
    for k in range(5):
        s.doStep(k * 1e-3, 1e-3)
    print("y_dot", i, s.getFloat64([vr["y_dot"]])[0] > 0)
    s.terminate()
    s.freeInstance()
print("done")
"""


def _thrice(fmu: Path, tmp_path: Path, prefix: tuple[str, ...] = (), env=None):
    return subprocess.run([*prefix, sys.executable, "-c", _THRICE, str(fmu)],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path,
                          env=env)


_EXPECTED = [f"y_dot {i} True" for i in range(3)] + ["done"]


def test_three_instances_then_exit_status_0(fmi3, tmp_path):
    p = _thrice(fmi3["cs"]["PMLMPlant"], tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.split("\n")[:-1] == _EXPECTED


def fmu_invalid_accesses(xml_file: Path) -> list[dict]:
    """Invalid reads/writes/frees of a valgrind XML log with an FMI 3.0 FMU binary in a stack."""
    found = []
    for err in ET.parse(xml_file).getroot().iter("error"):
        if not (err.findtext("kind") or "").startswith(("Invalid", "Mismatched")):
            continue
        stacks = [[(fr.findtext("fn") or "?", fr.findtext("obj") or "")
                   for fr in st.iter("frame")] for st in err.findall("stack")]
        if any("/binaries/x86_64-linux/" in obj for st in stacks for _, obj in st):
            found.append({"kind": err.findtext("kind"), "what": err.findtext("what"),
                          "at": [fn for fn, _ in stacks[0][:4]]})
    return found


def test_valgrind_sees_no_invalid_access_from_the_fmu_at_run_or_exit(fmi3, tmp_path):
    """PYTHONMALLOC=malloc valgrind python of the script above: no invalid access with the
    FMU's library in its stack (pythonfmu3's binary: an 8-byte read in freed memory in
    its library destructor at exit)."""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("valgrind is not installed (apt-get install valgrind)")
    xml = tmp_path / "valgrind.xml"
    prefix = (valgrind, "--xml=yes", f"--xml-file={xml}", "--num-callers=40",
              "--leak-check=no", "--undef-value-errors=no", "--child-silent-after-fork=yes")
    p = _thrice(fmi3["cs"]["PMLMPlant"], tmp_path, prefix,
                env={**os.environ, "PYTHONMALLOC": "malloc"})
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.split("\n")[:-1] == _EXPECTED
    assert xml.read_text().count("<state>FINISHED</state>") == 1  # followed to the end
    assert fmu_invalid_accesses(xml) == []


def test_valgrind_parser_sees_an_access_from_the_fmu(tmp_path):
    (tmp_path / "log.xml").write_text(_RECORDED)
    (err,) = fmu_invalid_accesses(tmp_path / "log.xml")
    assert err["kind"] == "InvalidRead" and err["at"][0] == "finalizePythonInterpreter"


#: pythonfmu3 0.3.4's binary at the exit of the script above (trimmed)
_RECORDED = """<?xml version="1.0"?>
<valgrindoutput>
<error>
  <kind>InvalidRead</kind>
  <what>Invalid read of size 8</what>
  <stack>
    <frame><fn>finalizePythonInterpreter</fn>
      <obj>/tmp/tmpx/binaries/x86_64-linux/PMLMPlant.so</obj></frame>
    <frame><fn>_dl_fini</fn><obj>/usr/lib/x86_64-linux-gnu/ld-linux-x86-64.so.2</obj></frame>
  </stack>
</error>
<error>
  <kind>InvalidRead</kind>
  <what>Invalid read of size 8</what>
  <stack><frame><fn>strncmp</fn><obj>/usr/lib/ld-linux-x86-64.so.2</obj></frame></stack>
</error>
</valgrindoutput>
"""


# -- (3) the binary ------------------------------------------------------------------------


def test_shipped_binary_needs_no_python_symbol_and_glibc_2_17(fmi3):
    if shutil.which("readelf") is None or shutil.which("objdump") is None:
        pytest.skip("binutils (readelf, objdump) not installed")
    facts = bw.check_linux64(SHIPPED, "fmi3")
    assert facts["exported_fmi3"] == 75 and facts["undefined_python"] == []
    assert set(facts["needed"]) == {"libc.so.6", "libdl.so.2"}
    assert bw._version_key(facts["glibc_max"]) <= (2, 17) and facts["other_versions"] == []
    for fmus in fmi3.values():
        for name, fmu in fmus.items():
            with zipfile.ZipFile(fmu) as zf:
                assert zf.read(f"binaries/x86_64-linux/{name}.so") == SHIPPED.read_bytes()
                assert zf.read("resources/pmlm_python.txt")


def test_rebuild_of_both_binaries_is_byte_identical():
    pytest.importorskip("ziglang", reason="zig (pip install ziglang) builds the binary")
    p = subprocess.run([sys.executable, "-m", "pmlm_model.fmus.native.build_wrapper",
                        "--check"], capture_output=True, text=True, timeout=600, cwd=REPO)
    assert p.returncode == 0, p.stdout + p.stderr
    assert p.stdout.count("identical") == 2 and "DIFFERENT" not in p.stdout
    assert "x86_64-linux/pmlm_fmi3.so" in p.stdout and "linux64/pmlm_fmi2.so" in p.stdout


# -- (4) startTime ------------------------------------------------------------------------


def test_start_time_reaches_the_slaves(fmi3):
    """fmi3EnterInitializationMode(startTime=1.5): the co-simulation plant accepts its first
    doStep at 1.5 (and refuses one at 0), the Model Exchange outputs are those at 1.5
    before any fmi3SetTime, and at fmi3SetTime's time after."""
    s, vr, msgs = _open(fmi3["cs"]["PMLMPlant"], "cs")
    s.enterInitializationMode(startTime=1.5)
    s.exitInitializationMode()
    with pytest.raises(FMICallException):
        s.doStep(0.0, 0.01)
    assert any("is not the FMU's current time 1.5 s" in m for _, _, m in msgs)
    assert s.doStep(1.5, 0.01)[3] == pytest.approx(1.51, abs=1e-12)
    assert s.getFloat64([vr["time"]]) == [1.51]
    s.terminate()
    s.freeInstance()

    p = core.PlantParams(dm_freq=1.0)
    m, vr, _ = _open(fmi3["me"]["PMLMPlant"], "me")
    m.setFloat64([vr["dm_freq"]], [1.0])
    m.enterInitializationMode(startTime=1.5)
    m.exitInitializationMode()
    assert m.getFloat64([vr["m_actual"], vr["time"]]) == [core.mass(p, 1.5), 1.5]
    m.enterContinuousTimeMode()
    m.setTime(2.0)
    assert m.getFloat64([vr["m_actual"]]) == [core.mass(p, 2.0)]
    m.terminate()
    m.freeInstance()

    t, vr, _ = _open(fmi3["me"]["Trajectory"], "me")
    t.enterInitializationMode(startTime=1.5)
    t.exitInitializationMode()
    ref = core.Trajectory()
    names = ["y_ref", "y_ref_dot", "y_ref_ddot"]
    assert t.getFloat64([vr[n] for n in names]) == pytest.approx(
        list(ref.evaluate(1.5))[:3], rel=1e-12, abs=1e-15)
    t.terminate()
    t.freeInstance()


# -- (5) an extraction folder with a space and a non-ASCII character -------------------------


@pytest.mark.parametrize("kind", ["cs", "me"])
def test_resources_under_a_non_ascii_folder_with_spaces(fmi3, tmp_path, kind):
    """fmpy passes the resources' path as UTF-8 bytes; pythonfmu3's binary kept them, but
    only took ``file://`` and ``%20`` off URIs. The same numbers as from a plain folder."""
    odd = tmp_path / ODD
    odd.mkdir(parents=True)
    fmu = fmi3[kind]["PMLMPlant"]
    where = odd / "unzipped ü"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(where)
    kw = dict(stop_time=0.05, output_interval=1e-3, start_values={"v": 10.0},
              output=["y", "y_dot"], fmi_type="CoSimulation" if kind == "cs" else
              "ModelExchange")
    if kind == "cs":
        kw["step_size"] = 1e-3
    got = simulate_fmu(str(where), **kw)
    ref = simulate_fmu(str(fmu), **kw)
    assert len(got) == len(ref) == 51
    assert got["y_dot"][-1] > 0.0
    for n in ("y", "y_dot"):
        assert max(abs(a - b) for a, b in zip(got[n], ref[n])) <= 1e-12 * max(
            1.0, max(abs(x) for x in ref[n]))


# -- (6) a C host: fmusim of the Modelica Reference-FMUs, empty environment ------------------


def test_fmusim_runs_the_cs_plant_with_no_environment(fmi3, tmp_path):
    """fmusim (FMI 3.0, a host without Python), started with an empty environment from a
    folder with a space and a non-ASCII character: the plant's outputs equal fmpy's."""
    import numpy as np

    exe = os.environ.get("PMLM_FMUSIM") or shutil.which("fmusim")
    if not exe or not os.access(exe, os.X_OK):
        pytest.skip("fmusim (the C importer of modelica/Reference-FMUs) is not built here: "
                    "set PMLM_FMUSIM to its path to run this test")
    odd = tmp_path / "x y" / "jürgen"
    odd.mkdir(parents=True)
    fmu = odd / "PMLMPlant.fmu"
    shutil.copyfile(fmi3["cs"]["PMLMPlant"], fmu)
    out = odd / "result ü.csv"
    p = subprocess.run([exe, "--interface-type", "cs", "--stop-time", "0.04",
                        "--output-interval", "0.001", "--start-value", "v", "10",
                        "--output-file", str(out), str(fmu)], capture_output=True, text=True,
                       timeout=120, env={}, cwd=odd)
    assert p.returncode == 0, (p.returncode, p.stdout[-1000:], p.stderr[-2000:])
    got = np.genfromtxt(out, delimiter=",", names=True, deletechars="")
    ref = simulate_fmu(str(fmi3["cs"]["PMLMPlant"]), stop_time=0.04, step_size=0.001,
                       output_interval=0.001, start_values={"v": 10.0})
    assert len(got) == len(ref) == 41
    for n in ("y", "y_dot"):
        scale = max(1.0, float(np.abs(ref[n]).max()))
        assert float(np.abs(got[n] - ref[n]).max()) <= 1e-12 * scale, n


_C_HOST = r"""
#include <dlfcn.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

typedef void *Inst;
typedef void (*Log)(void *, int, const char *, const char *);
typedef Inst (*Instantiate)(const char *, const char *, const char *, bool, bool, bool, bool,
                            const uint32_t *, size_t, void *, Log, void *);
typedef int (*Enter)(Inst, bool, double, double, bool, double);
typedef int (*Plain)(Inst);
typedef int (*Set)(Inst, const uint32_t *, size_t, const double *, size_t);
typedef int (*Get)(Inst, const uint32_t *, size_t, double *, size_t);
typedef int (*Step)(Inst, double, double, bool, bool *, bool *, bool *, double *);
typedef void (*Free)(Inst);

static void log_message(void *env, int status, const char *category, const char *message) {
    (void)env;
    fprintf(stderr, "[%d %s] %s\n", status, category, message);
}

int main(int argc, char **argv) {
    if (argc != 5) return 2;  /* library resources/ vr_v vr_y */
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 3; }
    Inst s = ((Instantiate)dlsym(lib, "fmi3InstantiateCoSimulation"))(
        "c", "", argv[2], false, false, false, false, NULL, 0, NULL, log_message, NULL);
    if (!s) return 4;
    uint32_t v = (uint32_t)atoi(argv[3]), y = (uint32_t)atoi(argv[4]);
    double ten = 10.0, out = 0.0, last = 0.0;
    bool a, b, c;
    if (((Enter)dlsym(lib, "fmi3EnterInitializationMode"))(s, false, 0, 0.0, false, 0)) return 5;
    if (((Plain)dlsym(lib, "fmi3ExitInitializationMode"))(s)) return 6;
    ((Set)dlsym(lib, "fmi3SetFloat64"))(s, &v, 1, &ten, 1);
    for (int k = 0; k < 10; ++k)
        if (((Step)dlsym(lib, "fmi3DoStep"))(s, k * 1e-3, 1e-3, true, &a, &b, &c, &last))
            return 7;
    ((Get)dlsym(lib, "fmi3GetFloat64"))(s, &y, 1, &out, 1);
    printf("%.17g %.17g\n", last, out);
    ((Plain)dlsym(lib, "fmi3Terminate"))(s);
    ((Free)dlsym(lib, "fmi3FreeInstance"))(s);
    return 0;
}
"""


def test_a_c_host_with_an_empty_environment(fmi3, tmp_path):
    """A plain C host (no Python in the process, no LD_PRELOAD, no PATH, no variable):
    dlopen succeeds (pythonfmu3's binary: undefined symbol), the binary finds the
    interpreter that built the FMU (resources/pmlm_python.txt) and the plant steps as in
    fmpy."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (cc) available")
    src = tmp_path / "host3.c"
    src.write_text(_C_HOST)
    exe = tmp_path / "host3"
    subprocess.run([cc, "-std=c99", "-Wall", "-Werror", str(src), "-ldl", "-o", str(exe)],
                   check=True, timeout=120)
    where = tmp_path / ODD / "PMLMPlant"
    with zipfile.ZipFile(fmi3["cs"]["PMLMPlant"]) as zf:
        zf.extractall(where)
    md = read_model_description(str(where))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    p = subprocess.run([str(exe), str(where / "binaries" / "x86_64-linux" / "PMLMPlant.so"),
                        str(where / "resources") + "/", str(vr["v"]), str(vr["y"])],
                       capture_output=True, text=True, timeout=120, env={}, cwd=tmp_path)
    assert p.returncode == 0, (p.returncode, p.stdout, p.stderr[-2000:])
    last, y = (float(x) for x in p.stdout.split())
    ref = simulate_fmu(str(fmi3["cs"]["PMLMPlant"]), stop_time=0.01, step_size=1e-3,
                       output_interval=1e-3, start_values={"v": 10.0}, output=["y"])
    assert last == pytest.approx(0.01, abs=1e-15)
    assert y == pytest.approx(float(ref["y"][-1]), rel=1e-12, abs=1e-18) and y > 0.0

