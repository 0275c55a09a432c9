"""The FMUs load in any host without setup (linux64).

Every FMU, extracted under a folder whose name has a space, a non-ASCII character and
a '#', runs

- in the project's C host (pmlm_model/interop/c/pmlm_host.c) with an empty environment
  (no LD_PRELOAD, no PATH, no Python variable) and each form of fmuResourceLocation;
- in fmpy (which passes ``Path.as_uri()``: file:/// and percent-encoded UTF-8) and in
  libcosim (its own extraction folder under such a TMPDIR),

with the same numbers as fmpy from an ordinary folder. The binary finds its Python in
each documented way, and says what it tried when there is none. The shipped binary needs
no glibc symbol version above 2.17 and no C++ runtime, and a rebuild gives the same bytes.
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(REPO / "benchmarks"))

from fmu_util import LIBCOSIM_PLANT  # noqa: E402
from test_interop_c_host import compile_host  # noqa: E402

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="the linux64 binary only")

FORMS = ("uri", "short", "localhost", "raw", "path")
STEPS, H = 40, 1e-3
#: per FMU: the driven real input (or None), its amplitude, the printed real output
DRIVE = {
    "PMLMPlant": ("v", 10.0, "y"),
    "RobustBoundedController": ("y", 0.001, "v"),
    "Trajectory": (None, 0.0, "y_ref"),
    "Disturbance": (None, 0.0, "F_ext"),
}
FREQ = 5.0
#: parameters set in initialization mode (so that the Disturbance's output moves)
PARAMS = {"Disturbance": {"start_times": "0.01,0.025", "width": 0.008, "amplitude": 50.0}}
ODD = "x y/jürgen #1"  # a space, a non-ASCII character, a '#'


@pytest.fixture(scope="module")
def odd(fmus, tmp_path_factory) -> dict:
    """The four FMUs extracted under an odd folder; the C host; the model descriptions."""
    from fmpy import read_model_description

    base = tmp_path_factory.mktemp("anyhost")
    exe = compile_host(base)
    dirs, mds = {}, {}
    for name, fmu in fmus.items():
        d = base / ODD / name
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(d)
        dirs[name] = d
        mds[name] = read_model_description(str(fmu))
    return {"exe": exe, "dirs": dirs, "mds": mds, "base": base}


def _vr(md, name: str) -> int:
    return next(v.valueReference for v in md.modelVariables if v.name == name)


def host_cmd(odd: dict, name: str, form: str, logging: bool = False) -> list[str]:
    md = odd["mds"][name]
    inp, amp, out = DRIVE[name]
    sets = []
    for k, val in PARAMS.get(name, {}).items():
        sets += ["-S" if isinstance(val, str) else "-r", f"{_vr(md, k)}={val!s}"]
    return [str(odd["exe"]), *(["-l"] if logging else []), *sets, str(odd["dirs"][name]), name,
            md.guid, form, str(STEPS), repr(H), str(_vr(md, inp)) if inp else "-",
            str(_vr(md, out)), repr(amp), repr(FREQ)]


def run_host(cmd: list[str], env: dict | None = None) -> list[tuple[float, float, float]]:
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120,
                       env={} if env is None else env)
    assert p.returncode == 0, (p.returncode, p.stderr[-2000:])
    return [tuple(map(float, ln.split())) for ln in p.stdout.splitlines()]


def fmpy_rows(fmu: Path, name: str, inputs: list[float]) -> list[tuple[float, float, float]]:
    """The same run through fmpy (FMU2Slave), from fmpy's own extraction folder, with the
    input values the C host applied (its sin is C arithmetic: checked to rounding)."""
    from fmu_util import Slave

    inp, amp, out = DRIVE[name]
    s = Slave(fmu, name=name, params=PARAMS.get(name)).init()
    try:
        rows = [(0.0, 0.0, s.get(out))]
        for k in range(STEPS):
            t = k * H
            v = inputs[k]
            assert v == pytest.approx(amp * math.sin(2.0 * math.pi * FREQ * t) if inp else 0.0,
                                      rel=1e-12, abs=1e-12)
            if inp:
                s.set(inp, v)
            s.t = t
            s.step(H)
            rows.append((t + H, v, s.get(out)))
        return rows
    finally:
        s.close()


def assert_same(got, ref, name):
    assert len(got) == len(ref) == STEPS + 1
    scale = max(1.0, max(abs(r[2]) for r in ref))
    dy = max(abs(g[2] - r[2]) for g, r in zip(got, ref))
    assert dy <= 1e-12 * scale, (name, dy)
    assert [g[1] for g in got] == [r[1] for r in ref]


@pytest.mark.parametrize("name", list(DRIVE))
def test_c_host_runs_each_fmu_with_each_uri_form_and_no_environment(odd, fmus, name):
    first = run_host(host_cmd(odd, name, FORMS[0]))
    ref = fmpy_rows(fmus[name], name, [r[1] for r in first[1:]])
    assert len({r[2] for r in ref}) > 1  # the output moves
    for form in FORMS:
        assert_same(run_host(host_cmd(odd, name, form)), ref, f"{name} {form}")


def test_bad_resource_locations_are_refused_with_a_message(odd):
    """A remote host, a relative URI and a broken escape: fmi2Instantiate fails and says why."""
    lib = ctypes.CDLL(str(odd["dirs"]["Trajectory"] / "binaries/linux64/Trajectory.so"))
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

    seen = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, st, cat, msg: seen.append((st, msg)))
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    res = (odd["dirs"]["Trajectory"] / "resources").as_uri()
    guid = odd["mds"]["Trajectory"].guid.encode()
    cases = {
        "file://elsewhere/tmp/resources": b"remote host",
        "file:resources": b"relative",
        res + "%G0": b"invalid %-escape",
        res.replace("file:///", "file:///%00"): b"invalid %-escape",
    }
    for uri, why in cases.items():
        seen.clear()
        c = lib.fmi2Instantiate(b"t", 1, guid, uri.encode(), ctypes.byref(cb), 0, 0)
        assert c is None, uri
        # the message is a printf format (FMI 2.0): each '%' of the text comes doubled
        assert seen and seen[-1][0] == 3 and why.replace(b"%", b"%%") in seen[-1][1], seen


def test_an_instance_name_that_is_not_utf8_is_accepted(odd):
    """Instance names are bytes: a Latin-1 name (not valid UTF-8) still instantiates."""
    lib = ctypes.CDLL(str(odd["dirs"]["Trajectory"] / "binaries/linux64/Trajectory.so"))
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

    seen = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, st, cat, msg: seen.append(inst))
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    res = (odd["dirs"]["Trajectory"] / "resources").as_uri().encode()
    c = lib.fmi2Instantiate(b"caf\xe9", 1, odd["mds"]["Trajectory"].guid.encode(), res,
                            ctypes.byref(cb), 0, 1)
    assert c is not None, seen
    assert seen and set(seen) == {b"caf\xe9"}  # the logger gets the name as it was given
    lib.fmi2FreeInstance(ctypes.c_void_p(c))


def test_fmpy_runs_each_fmu_from_an_odd_folder(odd, fmus):
    """fmpy passes file:///... with %20 and %C3%BC: pythonfmu 0.7.0's wrapper fails there."""
    from fmpy import simulate_fmu

    for name, d in odd["dirs"].items():
        res = simulate_fmu(str(d), stop_time=0.01, step_size=1e-3, output_interval=1e-3)
        ref = simulate_fmu(str(fmus[name]), stop_time=0.01, step_size=1e-3,
                           output_interval=1e-3)
        assert res.dtype.names == ref.dtype.names and len(res) == len(ref) == 11
        for col in res.dtype.names:
            assert (res[col] == ref[col]).all(), (name, col)


def test_libcosim_runs_the_plant_from_an_odd_folder(odd, fmus):
    """libcosim extracts the FMU under TMPDIR: a TMPDIR with a space and a non-ASCII
    character (pythonfmu 0.7.0's wrapper: SIGSEGV in that case)."""
    pytest.importorskip("libcosimpy")
    tmp = odd["base"] / ODD / "tmp dir ü"
    tmp.mkdir(parents=True, exist_ok=True)
    fmu = odd["base"] / ODD / "PMLMPlant.fmu"
    shutil.copyfile(fmus["PMLMPlant"], fmu)
    n = 20
    p = subprocess.run([sys.executable, "-c", textwrap.dedent(LIBCOSIM_PLANT), str(fmu),
                        str(n), repr(H), "0.0"], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "TMPDIR": str(tmp)})
    assert p.returncode == 0, p.stderr[-2000:]
    (line,) = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
    y = json.loads(line[7:])["y"]
    from fmu_util import Slave

    s = Slave(fmus["PMLMPlant"]).init()
    s.set("v", 10.0)
    for k in range(n):
        s.t = k * H
        s.step(H)
    ref = s.get("y")
    s.close()
    assert y != 0.0 and abs(y - ref) <= 1e-12, (y, ref)


# -- how the binary finds Python ---------------------------------------------------------


def _python_used(odd: dict, env: dict, hint: bool = True, prefix: tuple = ()) -> str:
    """Run the plant in the C host with loggingOn; the "Python: ..." line it logs."""
    hint_file = odd["dirs"]["PMLMPlant"] / "resources" / "pmlm_python.txt"
    saved = hint_file.read_bytes()
    if not hint:
        hint_file.unlink()
    try:
        p = subprocess.run([*prefix, *host_cmd(odd, "PMLMPlant", "uri", logging=True)],
                           capture_output=True, text=True, timeout=120, env=env)
    finally:
        hint_file.write_bytes(saved)
    if p.returncode != 0:
        return "FAILED " + p.stderr
    (line,) = [ln for ln in p.stderr.splitlines() if "Python: " in ln]
    return line.split("Python: ", 1)[1]


def test_the_binary_finds_python_in_the_documented_ways(odd):
    from pmlm_model.fmus.native import libpython

    lib = libpython()
    if lib is None:
        pytest.skip("this Python has no shared libpython (Py_ENABLE_SHARED=0)")
    built = _python_used(odd, {})
    assert built == f"{lib}, from the interpreter the FMU was built with", built
    assert _python_used(odd, {"PMLM_LIBPYTHON": str(lib)}) == f"{lib}, from PMLM_LIBPYTHON"
    got = _python_used(odd, {"PMLM_PYTHON": sys.executable})
    assert got == f"{lib}, from PMLM_PYTHON {sys.executable}", got
    # no hint (an FMU built elsewhere): python3 from PATH (the default path when unset)
    got = _python_used(odd, {"PATH": str(Path(sys.executable).parent)}, hint=False)
    assert got.endswith(f", from PATH: {Path(sys.executable).parent / 'python3'}"), got
    assert "FAILED" not in _python_used(odd, {}, hint=False)


def test_without_any_python_instantiate_fails_and_says_what_to_set(odd):
    """No interpreter anywhere (each libpython on the loader's path hidden in a private
    mount namespace): fmi2Instantiate logs what it tried, in order, and what to set."""
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to hide the system's libpython")
    hide = [str(p) for d in ("/usr/lib/x86_64-linux-gnu", "/usr/lib", "/usr/local/lib",
                             "/lib/x86_64-linux-gnu")
            for p in sorted(Path(d).glob("libpython3*.so*")) if p.is_file()]
    empty = odd["base"] / "empty"
    empty.write_bytes(b"")
    mounts = " && ".join(f"mount --bind '{empty}' '{h}'" for h in hide) or "true"
    prefix = ("unshare", "-m", "sh", "-c", f"{mounts} && exec env -i PATH=/nonexistent "
              '"$0" "$@"')
    probe = subprocess.run([*prefix, "/bin/true"], capture_output=True, text=True, timeout=30)
    if probe.returncode != 0:
        pytest.skip(f"cannot make a private mount namespace here: {probe.stderr.strip()}")
    hint_file = odd["dirs"]["PMLMPlant"] / "resources" / "pmlm_python.txt"
    saved = hint_file.read_bytes()
    hint_file.write_text("executable=/nonexistent/python3\nlibpython=/nonexistent/"
                         "libpython3.11.so.1.0\nhome=/nonexistent\n")
    try:
        p = subprocess.run([*prefix, *host_cmd(odd, "PMLMPlant", "uri")], capture_output=True,
                           text=True, timeout=120)
    finally:
        hint_file.write_bytes(saved)
    assert p.returncode == 5, p.stderr
    tried = [
        "no Python in this process",
        "PMLM_LIBPYTHON: not set",
        "PMLM_PYTHON: not set",
        "/nonexistent/libpython3.11.so.1.0 (the FMU was built with it): not on this machine",
        "python3: not on PATH",
        "python: not on PATH",
        "libpython3.1x.so.1.0 on the loader's search path: none",
    ]
    at = [p.stderr.find(t) for t in tried]
    assert -1 not in at and at == sorted(at), p.stderr
    assert "status 3 logStatusError: no Python 3.10+" in p.stderr
    assert "Set PMLM_PYTHON to a Python 3.10+ interpreter" in p.stderr


_OLD_LIBPYTHON = r"""
#include <stdlib.h>
const char *Py_GetVersion(void) { return VERSION; }
/* a real libpython has these too: the binary must not call them for an old one */
int Py_IsInitialized(void) { abort(); }
void Py_InitializeEx(int i) { (void)i; abort(); }
"""


@pytest.mark.parametrize("version", ["2.7.18 (default, Apr 20 2020) [GCC 9.3.0]",
                                     "3.6.15 (default, Dec 21 2026) [GCC 12.2.0]"])
def test_an_old_libpython_is_refused_with_a_message(odd, version, tmp_path):
    """PMLM_LIBPYTHON naming a Python 2.7 library (it crashed the process: its symbols made
    global) or 3.6 (a SyntaxError in the adapter): its Py_GetVersion is read before
    anything else of it is used, and instantiation fails saying which library and that 3.10
    or newer is needed. The stand-in library aborts if anything else of it is called."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (cc) available")
    src = tmp_path / "old.c"
    src.write_text(_OLD_LIBPYTHON.replace("VERSION", json.dumps(version)))
    lib = tmp_path / f"libpython{version[:3]}.so.1.0"
    subprocess.run([cc, "-shared", "-fPIC", "-o", str(lib), str(src)], check=True, timeout=60)
    p = subprocess.run(host_cmd(odd, "PMLMPlant", "uri"), capture_output=True, text=True,
                       timeout=120, env={"PMLM_LIBPYTHON": str(lib)})
    assert p.returncode == 5, (p.returncode, p.stderr)
    line = next(ln for ln in p.stderr.splitlines() if "logStatusError" in ln)
    assert (f"refused: {lib} (PMLM_LIBPYTHON): Python {version[:3]}; 3.10 or newer is "
            "needed. Set PMLM_LIBPYTHON or PMLM_PYTHON to a Python 3.10 or newer") in line, line


def test_an_old_interpreter_named_by_pmlm_python_is_refused(odd, tmp_path):
    """PMLM_PYTHON naming an interpreter older than 3.10 (a stand-in that answers as
    python_info.py does on Python 3.6): refused, saying so, not passed over."""
    exe = tmp_path / "python3.6"
    exe.write_text("#!/bin/sh\necho version=3.6\n")
    exe.chmod(0o755)
    p = subprocess.run(host_cmd(odd, "PMLMPlant", "uri"), capture_output=True, text=True,
                       timeout=120, env={"PMLM_PYTHON": str(exe)})
    assert p.returncode == 5, (p.returncode, p.stderr)
    assert f"refused: {exe}: Python 3.6; 3.10 or newer is needed." in p.stderr, p.stderr


_LOGGER_SLAVE = """
from pythonfmu import Fmi2Causality, Fmi2Slave, Real
from pythonfmu.enums import Fmi2Status


class Talker(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y = 0.0
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, t, h):
        self.log("an ordinary message")
        self.log("a warning", Fmi2Status.warning)
        self.log("an error message", Fmi2Status.error)
        if t >= 0.1:
            raise RuntimeError("no step from t = 0.1")
        self.y += h
        return True
"""


def test_errors_reach_the_logger_whatever_logging_on_says(tmp_path):
    """loggingOn = fmi2False: the slave's fmi2Error messages and a Python exception's
    text are logged, the other messages are not; loggingOn = fmi2True: all are."""
    import soak
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from pythonfmu import FmuBuilder, __version__

    from pmlm_model.fmus.native import wrapper_binaries

    (tmp_path / "talker.py").write_text(_LOGGER_SLAVE)
    built = FmuBuilder.build_FMU(tmp_path / "talker.py", dest=tmp_path / "built")
    (binary,) = [f for f, plat, _ in wrapper_binaries(__version__) if plat == "linux64"]
    (tmp_path / "ours").mkdir()
    fmu = soak.with_wrapper(Path(built), binary, tmp_path / "ours")
    md = read_model_description(str(fmu))
    where = extract(str(fmu))

    def messages(logging_on: bool) -> list[tuple[int, str]]:
        seen = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(
            lambda env, inst, st, cat, msg: seen.append((st, msg.decode())))
        s = FMU2Slave(guid=md.guid, unzipDirectory=where, instanceName="t",
                      modelIdentifier=md.coSimulation.modelIdentifier)
        s.instantiate(loggingOn=logging_on, callbacks=cb)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.doStep(0.0, 0.1)
        with pytest.raises(FMICallException) as exc:
            s.doStep(0.1, 0.1)
        assert exc.value.status == 3
        s.terminate()
        s.freeInstance()
        return [(st, m) for st, m in seen if not m.startswith("Python: ")]

    off = messages(False)
    assert off == [(3, "an error message"), (3, "an error message"),
                   (3, "Python exception in [doStep] PyObject_CallMethod: "
                       "RuntimeError('no step from t = 0.1')")], off
    on = messages(True)
    assert on[:3] == [(0, "an ordinary message"), (1, "a warning"), (3, "an error message")]
    assert len(on) == 7 and on[-1] == off[-1], on


# -- the shipped binary ------------------------------------------------------------------


def test_shipped_binary_needs_glibc_2_17_and_no_cpp_runtime(fmus):
    from pmlm_model.fmus.native import build_wrapper as bw

    if shutil.which("readelf") is None or shutil.which("objdump") is None:
        pytest.skip("binutils (readelf, objdump) not installed")
    shipped = bw.HERE / "binaries" / bw.TARGETS["linux64"]["file"]
    facts = bw.check_linux64(shipped)
    assert facts["needed"] and set(facts["needed"]) <= bw.ALLOWED_NEEDED
    assert bw._version_key(facts["glibc_max"]) <= (2, 17)
    assert facts["other_versions"] == [] and facts["undefined_python"] == []
    assert facts["exported_fmi2"] == 44  # 34 co-simulation and common, 10 Model Exchange
    table = subprocess.run(["objdump", "-T", str(shipped)], capture_output=True, text=True,
                           check=True).stdout
    assert "GLIBCXX" not in table and "libstdc++" not in str(facts["needed"])
    for name, fmu in fmus.items():
        with zipfile.ZipFile(fmu) as zf:
            assert zf.read(f"binaries/linux64/{name}.so") == shipped.read_bytes()


def test_rebuild_is_byte_identical():
    pytest.importorskip("ziglang", reason="zig (pip install ziglang) builds the binary")
    from pmlm_model.fmus.native import build_wrapper as bw

    p = subprocess.run([sys.executable, "-m", "pmlm_model.fmus.native.build_wrapper",
                        "--check"], capture_output=True, text=True, timeout=600, cwd=REPO)
    assert p.returncode == 0 and "identical" in p.stdout, p.stdout + p.stderr
    info = json.loads(bw.MANIFEST.read_text())
    assert info["binaries"]["linux64/pmlm_fmi2.so"]["source_sha256"] == bw.source_digest("fmi2")
    assert info["fmi3"]["binaries"]["x86_64-linux/pmlm_fmi3.so"]["source_sha256"] == \
        bw.source_digest("fmi3")
    # the digest covers the shared host and the embedded Python, not only the entry points
    assert {"pmlm_host.c", "pmlm_host.h", "pmlm_entries.h", "adapter.py", "python_info.py"} <= {
        Path(f).name for f in info["sources"]}
