"""The compiled FMUs (pmlm_model.fmus.compiled, ``pmlm build --native``): no Python inside.

Each is built, passes fmpy validate, needs only libc and libm, and answers the same FMI
calls as its Python twin FMU with the same numbers bit for bit, the same statuses and the
same logged reasons (the refusals of fmu_src/model.py and fmu_src/fmi2.py). Skipped without a C
compiler.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from pmlm_model.fmus import compiled
from pmlm_model.fmus.builder import build_fmus
from pmlm_model.interfaces import INTERFACES, OUTPUT

pytestmark = [
    pytest.mark.skipif(sys.platform != "linux", reason="the linux64 binaries only"),
    pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler"),
]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, tuple[Path, Path]]:
    """Model -> (native FMU, Python FMU)."""
    root = tmp_path_factory.mktemp("compiled")
    native = compiled.build_native_fmus(dest=root / "native")
    python = build_fmus(list(compiled.NATIVE_MODELS), dest=root / "python")
    return {p.stem: (p, q) for p, q in zip(native, python)}


class Driver:
    """One FMU instance in fmpy; every call records (call, status, values) and the log."""

    def __init__(self, path: Path, tmp: Path):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        from fmu_util import fmi2_callbacks

        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log: list[tuple[int, str]] = []
        self.calls: list[tuple] = []
        unzip = extract(str(path), unzipdir=str(tmp))
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzip,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName="twin")

        cb = self._cb = fmi2_callbacks(lambda status, _, text: self.log.append((status, text)))
        self.fmu.instantiate(callbacks=cb)

    def call(self, name: str, *args):
        from fmpy.fmi1 import FMICallException

        try:
            out = getattr(self.fmu, name)(*args)
            status = 0
        except FMICallException as exc:
            out, status = None, exc.status
        if isinstance(out, list):
            out = [float(x).hex() if isinstance(x, float) else x for x in out]
        self.calls.append((name, status, out))
        return out

    def close(self):
        self.fmu.freeInstance()


def _pair(fmus, model, tmp_path):
    native, python = fmus[model]
    return Driver(native, tmp_path / "n"), Driver(python, tmp_path / "p")


def _same(a: Driver, b: Driver) -> None:
    assert a.calls == b.calls
    assert a.log == b.log


def test_validate_and_layout(fmus):
    from fmpy.validation import validate_fmu

    for model, (native, python) in fmus.items():
        assert validate_fmu(str(native)) == []
        with zipfile.ZipFile(native) as zf:
            names = set(zf.namelist())
            md = zf.read("modelDescription.xml").decode()
            so = zf.read(f"binaries/linux64/{model}.so")
        assert 'needsExecutionTool="false"' in md
        assert f'<File name="{compiled.model_file(model)}"' in md
        assert {"sources/config.h", "sources/fmi2Functions.c", "sources/trajectory.c"} <= names
        assert not any(n.startswith("resources/") for n in names)  # no Python inside
        win64 = {compiled.WIN64.binary(model)} if compiled.compiler(compiled.WIN64) else set()
        assert {n for n in names if n.startswith("binaries/")} == {
            compiled.LINUX64.binary(model), *win64}
        with zipfile.ZipFile(python) as zf:
            assert _guid(zf.read("modelDescription.xml").decode()) != _guid(md)
        lib = native.parent / f"{model}.so"
        lib.write_bytes(so)
        if shutil.which("readelf"):
            dyn = subprocess.run(["readelf", "-d", str(lib)], capture_output=True, text=True)
            needed = {line.split("[")[1].rstrip("]") for line in dyn.stdout.splitlines()
                      if "(NEEDED)" in line}
            assert needed <= {"libc.so.6", "libm.so.6"}, needed
        if shutil.which("objdump") and compiled.compiler()[-1] == compiled.ZIG_TARGET:
            dyn = subprocess.run(["objdump", "-T", str(lib)], capture_output=True, text=True)
            versions = {tuple(map(int, v.split("."))) for v in
                        re.findall(r"GLIBC_([0-9.]+)", dyn.stdout)}
            assert versions and max(versions) <= (2, 17), versions


def _guid(md: str) -> str:
    return md.split(' guid="', 1)[1].split('"', 1)[0]


def test_config_header_from_the_table():
    text = compiled.config_header("Disturbance", "{g}")
    table = INTERFACES["Disturbance"].VARIABLES
    for i, v in enumerate(table):
        assert f"VR_{v.name} = {i}," in text
    assert f"#define N_OUTPUTS {sum(v.causality == OUTPUT for v in table)}" in text
    assert '"7,9,11,13"' in text  # the string start value
    assert "0x1.999999999999ap-3" in text  # width 0.2 exactly


def _run_common(a: Driver, b: Driver, steps, outputs, sets=()):
    for d in (a, b):
        for kind, name, value in sets:
            d.call(f"set{kind}", [d.vr[name]], [value])
        d.call("setupExperiment", None, 0.0)
        d.call("enterInitializationMode")
        d.call("exitInitializationMode")
        t = 0.0
        for h in steps:
            d.call("getReal", [d.vr[n] for n in outputs])
            d.call("doStep", t, h)
            t += h
        d.call("getReal", [d.vr[n] for n in outputs])


@pytest.mark.parametrize("kind", [0, 1, 2])
def test_trajectory_bit_for_bit(fmus, tmp_path, kind):
    a, b = _pair(fmus, "Trajectory", tmp_path)
    sets = [("Integer", "kind", kind), ("Real", "t0", 0.013), ("Real", "rise_time", 0.05),
            ("Real", "omega", 3.7)]
    _run_common(a, b, [1e-3] * 90 + [0.1, 0.7], ("y_ref", "y_ref_dot", "y_ref_ddot"), sets)
    _same(a, b)
    assert len(a.calls) > 180


def test_disturbance_bit_for_bit(fmus, tmp_path):
    a, b = _pair(fmus, "Disturbance", tmp_path)
    sets = [("String", "start_times", "0.05 0.01, 0.2"), ("Real", "amplitude", 2.5),
            ("Boolean", "alternate", True), ("Real", "width", 0.03)]
    _run_common(a, b, [1e-3] * 300, ("F_ext",), sets)
    _same(a, b)
    values = [c[2][0] for c in a.calls if c[0] == "getReal"]
    assert len({v for v in values}) > 20  # the pulses were seen


def test_controller_bit_for_bit(fmus, tmp_path):
    a, b = _pair(fmus, "RobustBoundedController", tmp_path)
    outs = ("v", "e", "x", "x_ref", "rho", "h_stable")
    ins = ("y", "y_dot", "y_ref", "y_ref_dot", "y_ref_ddot")
    for d in (a, b):
        d.call("setDebugLogging", True, ["logStatusWarning"])
        d.call("setupExperiment", None, 0.0)
        d.call("enterInitializationMode")
        d.call("exitInitializationMode")
        t, h = 0.0, 1e-4
        for k in range(200):
            y = 0.09 * math.sin(0.05 * k)
            d.call("setReal", [d.vr[n] for n in ins],
                   [y, 0.01 * math.cos(0.05 * k), 0.1 * math.sin(0.04 * k), 0.002, -0.001])
            d.call("getReal", [d.vr[n] for n in outs])
            d.call("setRealInputDerivatives", [d.vr["y"]], [1], [0.5])
            d.call("getRealOutputDerivatives", [d.vr["v"], d.vr["rho"]], [1, 1])
            d.call("doStep", t, h if k % 50 else 0.5)  # 0.5 s: above h_stable, a warning
            t += h if k % 50 else 0.5
        # y outside the bound: a discarded step; then a bad gain, a fixed parameter
        d.call("setReal", [d.vr["y"]], [5.0])
        d.call("getReal", [d.vr["v"]])
        d.call("doStep", t, h)
        d.call("setReal", [d.vr["Kp"]], [2.0])
        d.call("doStep", t, h)
        d.call("getRealOutputDerivatives", [d.vr["y"]], [1])
        d.call("getRealOutputDerivatives", [d.vr["v"]], [2])
    _same(a, b)
    statuses = [c[1] for c in a.calls]
    assert 2 in statuses and 3 in statuses  # a discard and an error were compared
    assert any(s == 1 for s, _ in a.log)  # the h_stable warning


def test_refusals_same_messages(fmus, tmp_path):
    a, b = _pair(fmus, "Disturbance", tmp_path)
    for d in (a, b):
        d.call("doStep", 0.0, 1e-3)  # before initialisation
        d.call("setReal", [d.vr["width"]], [-1.0])  # below its min
        d.call("setReal", [d.vr["width"]], [math.inf])
        d.call("setInteger", [d.vr["shape"]], [7])  # above its max
        d.call("setReal", [99], [1.0])  # no such variable
        d.call("setReal", [d.vr["shape"]], [1.0])  # an Integer
        d.call("setReal", [d.vr["F_ext"]], [1.0])  # an output
        d.call("getInteger", [d.vr["width"]])
        d.call("setString", [d.vr["start_times"]], ["1, x"])
        d.call("setupExperiment", None, 0.0)
        d.call("enterInitializationMode")
        d.call("exitInitializationMode")
        d.call("doStep", 0.0, 1e-3)  # the refused calls first, then the bad value
        d.call("doStep", 0.0, 1e-3)
        d.call("doStep", 0.5, 1e-3)  # not the current time
        d.call("doStep", 0.0, -1.0)
        d.call("setReal", [d.vr["amplitude"]], [1.0])  # fixed now
        d.call("doStep", 0.0, 1e-3)
        d.call("getReal", [d.vr["F_ext"]])
        d.call("terminate")
        d.call("doStep", 0.0, 1e-3)
        d.call("reset")  # the start values again, nothing refused
        d.call("getString", [d.vr["start_times"]])
        d.call("getReal", [d.vr["width"]])
        d.call("setReal", [d.vr["amplitude"]], [4.0])
        d.call("setupExperiment", None, 7.0)
        d.call("enterInitializationMode")
        d.call("exitInitializationMode")
        d.call("doStep", 7.0, 0.05)
        d.call("getReal", [d.vr["F_ext"]])
    _same(a, b)
    assert len(a.log) >= 12
    # after reset: amplitude 4 N, half way through the raised-cosine pulse from 7 s
    assert float.fromhex(a.calls[-1][2][0]) == pytest.approx(2.0, rel=1e-9)


def test_fmu_state_roll_back_and_serialize(fmus, tmp_path):
    a, b = _pair(fmus, "Trajectory", tmp_path)
    outs = ("y_ref", "y_ref_dot")
    for d in (a, b):
        d.call("setInteger", [d.vr["kind"]], [1])
        d.call("setupExperiment", None, 0.0)
        d.call("enterInitializationMode")
        d.call("exitInitializationMode")
        d.call("doStep", 0.0, 0.25)
        s = d.fmu.getFMUstate()
        blob = d.fmu.serializeFMUstate(s)
        d.call("doStep", 0.25, 0.5)
        d.call("getReal", [d.vr[n] for n in outs])
        d.fmu.setFMUstate(s)
        d.call("getReal", [d.vr[n] for n in outs])
        d.call("doStep", 0.25, 0.125)
        d.call("getReal", [d.vr[n] for n in outs])
        s2 = d.fmu.deSerializeFMUstate(blob)
        d.fmu.setFMUstate(s2)
        d.call("getReal", [d.vr[n] for n in outs])
        d.fmu.freeFMUstate(s)
        d.fmu.freeFMUstate(s2)
    _same(a, b)


@pytest.mark.parametrize("integrator", [1, 0])
def test_plant_bit_for_bit(fmus, tmp_path, integrator):
    """RODAS3 (h_next carried between doSteps and in the FMU state) and RK4, held and
    ramped inputs, output derivatives, a rollback through a serialized state, a refused
    input."""
    a, b = _pair(fmus, "PMLMPlant", tmp_path)
    outs = ("y", "y_dot", "y_ddot", "F_fric", "F_ripple", "m_actual")
    for d in (a, b):
        d.call("setInteger", [d.vr["integrator"]], [integrator])
        d.call("setReal", [d.vr["h_int"]], [2e-4])
        d.call("setReal", [d.vr["dm_amp"]], [0.3])
        d.call("setupExperiment", None, 0.0)
        d.call("enterInitializationMode")
        d.call("exitInitializationMode")
        t, h = 0.0, 1e-3
        for k in range(120):
            d.call("setReal", [d.vr["v"], d.vr["F_ext"]], [2.0 * math.sin(0.1 * k), 0.5])
            if k % 3 == 0:
                d.call("setRealInputDerivatives", [d.vr["v"], d.vr["F_ext"]], [1, 1],
                       [40.0, -3.0])
            d.call("getReal", [d.vr["y"], d.vr["y_dot"]])
            d.call("getRealOutputDerivatives", [d.vr["y"], d.vr["y_dot"]], [1, 1])
            d.call("getRealOutputDerivatives", [d.vr["y_ddot"], d.vr["m_actual"]], [1, 1])
            if k == 60:
                s = d.fmu.getFMUstate()
            d.call("doStep", t, h)
            t += h
            d.call("getReal", [d.vr[n] for n in outs])
            d.call("getReal", [d.vr["v"], d.vr["F_ext"]])  # the ramps' ends
        d.fmu.setFMUstate(s)
        blob = d.fmu.serializeFMUstate(s)
        d.fmu.freeFMUstate(s)
        s = d.fmu.deSerializeFMUstate(blob)
        d.fmu.setFMUstate(s)
        d.fmu.freeFMUstate(s)
        t = 0.060
        for _ in range(10):
            d.call("doStep", t, 2.5e-3)
            t += 2.5e-3
            d.call("getReal", [d.vr[n] for n in outs])
        d.call("setReal", [d.vr["v"]], [math.nan])  # refused: the next doStep fails
        d.call("doStep", t, 1e-3)
        d.call("setReal", [d.vr["v"]], [1.0])
        d.call("doStep", t, 1e-3)
        d.call("getReal", [d.vr[n] for n in outs])
    _same(a, b)
    assert len({c[2][0] for c in a.calls if c[0] == "getReal" and len(c[2]) == 6}) > 100
    assert 3 in [c[1] for c in a.calls]  # the refusal was compared


REPO = Path(__file__).resolve().parent.parent


def _run(*args, env=None):
    return subprocess.run([sys.executable, "-m", "pmlm_model.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=REPO, timeout=300,
                          env=None if env is None else {**os.environ, **env})


def test_cli_build_native_without_a_compiler(tmp_path):
    run = _run("build", "--native", "--dest", tmp_path, env={"CC": "/nonexistent/cc"})
    assert run.returncode == 1
    assert "no C compiler found: CC='/nonexistent/cc' is not a command" in run.stderr
    assert "Traceback" not in run.stderr
    assert not list(tmp_path.iterdir())


def test_cli_build_native(tmp_path):
    run = _run("build", "--native", "Trajectory", "--dest", tmp_path)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == str(tmp_path / "Trajectory.fmu")
    assert compiled.is_native(tmp_path / "Trajectory.fmu")
    run = _run("build", "--native", "--no-execution-tool", "--dest", tmp_path)
    assert run.returncode == 2
    assert "--no-execution-tool" in run.stderr and "Traceback" not in run.stderr
    run = _run("build", "--native", "Plant", "--dest", tmp_path)
    assert run.returncode == 2 and "NAMES" in run.stderr and "Traceback" not in run.stderr
    (tmp_path / "Disturbance.fmu").write_text("not mine")
    run = _run("build", "--native", "Disturbance", "--dest", tmp_path)
    assert run.returncode == 2 and "Traceback" not in run.stderr, run.stderr
    assert (tmp_path / "Disturbance.fmu").read_text() == "not mine"


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")
def test_cli_build_native_without_zig_is_linux64_only(tmp_path):
    """With CC=gcc and no ziglang package the FMU carries binaries/linux64 only, passes
    fmpy validate, and pmlm build --native says which binary it lacks and why."""
    from fmpy.validation import validate_fmu

    hide_zig = ("import runpy, sys; sys.modules['ziglang'] = None; sys.argv[0] = 'pmlm'; "
                "runpy.run_module('pmlm_model.cli', run_name='__main__')")
    run = subprocess.run([sys.executable, "-c", hide_zig, "build", "--native", "Trajectory",
                          "--dest", str(tmp_path)], capture_output=True, text=True, cwd=REPO,
                         timeout=300, env={**os.environ, "CC": "gcc"})
    assert run.returncode == 0, run.stderr
    assert run.stderr.strip() == (
        "pmlm: note: no binaries/win64 in these FMUs: that binary is built with zig cc "
        "-target x86_64-windows-gnu (pip install ziglang)")
    fmu = tmp_path / "Trajectory.fmu"
    with zipfile.ZipFile(fmu) as zf:
        assert [n for n in zf.namelist() if n.startswith("binaries/")] == [
            "binaries/linux64/Trajectory.so"]
    assert validate_fmu(str(fmu)) == []


def test_quickstart_through_the_master_byte_identical(fmus, tmp_path):
    """pmlm run --fmu-dir on the compiled FMUs: the Python FMUs' timeseries.csv, byte for
    byte, and the compiled FMUs are used as they are (not rebuilt as Python FMUs)."""
    native_dir = next(iter(fmus.values()))[0].parent
    python_dir = next(iter(fmus.values()))[1].parent
    out = {}
    for kind, folder in (("native", native_dir), ("python", python_dir)):
        run = _run("run", "scenarios/quickstart.toml", "--fmu-dir", folder, "--no-plots",
                   "--out", tmp_path / kind)
        assert run.returncode == 0, run.stderr
        assert "rebuilding" not in run.stderr
        out[kind] = (tmp_path / kind / "timeseries.csv").read_bytes()
    assert out["native"] == out["python"]
    for n in fmus:
        assert compiled.is_native(native_dir / f"{n}.fmu")


def _host_cmd(exe: Path, fmu: Path, unzip: Path, model: str = "PMLMPlant") -> list[str]:
    """The C host's command for ``model``: its driven input, first moving output, options
    and input sine of test_win64_fmus.RUNS, 400 steps of 0.5 ms."""
    from fmpy import read_model_description

    sys.path.insert(0, str(REPO / "tests"))
    from test_win64_fmus import RUNS

    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(unzip)
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    vr["-"] = "-"
    var_in, outs, options, amp, freq = RUNS[model]
    opts = [o if o.startswith("-") else f"{vr[o.split('=')[0]]}={o.split('=', 1)[1]}"
            for o in options]
    return [str(exe), *opts, str(unzip), model, md.guid, "path", "400", "0.0005",
            str(vr[var_in]), str(vr[outs[0]]), amp, freq]


@pytest.mark.parametrize("model", list(compiled.NATIVE_MODELS))
def test_plain_c_host_with_no_python_reachable(fmus, tmp_path, model):
    """The project's C host (pmlm_model/interop/c/pmlm_host.c) runs each compiled FMU under
    ``env -i`` (with every libpython hidden in a private mount namespace where root and
    unshare allow it) and prints what it prints on the Python FMU, digit for digit."""
    sys.path.insert(0, str(REPO / "tests"))
    from test_interop_c_host import compile_host

    exe = compile_host(tmp_path)
    native, python = fmus[model]
    cmd = _host_cmd(exe, native, tmp_path / "native", model)
    prefix = ["env", "-i", "PATH=/nonexistent"]
    if os.geteuid() == 0 and shutil.which("unshare"):
        hide = [str(p) for d in ("/usr/lib/x86_64-linux-gnu", "/usr/lib", "/usr/local/lib",
                                 "/lib/x86_64-linux-gnu")
                for p in sorted(Path(d).glob("libpython3*.so*")) if p.is_file()]
        hide.append(str(Path(sys.base_prefix) / "lib"))  # this interpreter's own folder
        empty_file, empty_dir = tmp_path / "empty", tmp_path / "empty.d"
        empty_file.write_bytes(b"")
        empty_dir.mkdir()
        mounts = " && ".join(
            f"mount --bind '{empty_dir if Path(h).is_dir() else empty_file}' '{h}'"
            for h in hide)
        probe = subprocess.run(["unshare", "-m", "sh", "-c", mounts or "true"],
                               capture_output=True, timeout=30)
        if probe.returncode == 0:
            prefix = ["unshare", "-m", "sh", "-c",
                      f"{mounts or 'true'} && exec env -i PATH=/nonexistent \"$0\" \"$@\""]
    out = subprocess.run([*prefix, *cmd], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    ref = subprocess.run(_host_cmd(exe, python, tmp_path / "python", model),
                         capture_output=True, text=True, timeout=120)
    assert ref.returncode == 0, ref.stderr[-2000:]
    assert len(out.stdout.splitlines()) == 401
    assert out.stdout == ref.stdout
    assert len({ln.split()[2] for ln in out.stdout.splitlines()}) > 20  # the output moved
    if prefix[0] == "unshare":  # there the Python FMU finds no interpreter
        hidden = subprocess.run([*prefix, *_host_cmd(exe, python, tmp_path / "python", model)],
                                capture_output=True, text=True, timeout=120)
        assert hidden.returncode == 5, hidden.stderr[-2000:]


@pytest.mark.skipif(shutil.which("cmake") is None, reason="fmpy compiles sources with cmake")
def test_compile_from_sources_gives_the_same_numbers(fmus, tmp_path):
    """fmpy's compile-from-source (fmpy.build.build_platform_binary: cmake and the
    machine's compiler over <SourceFiles>) gives a plant that prints the shipped binary's
    numbers in the C host, digit for digit."""
    from fmpy.build import build_platform_binary

    sys.path.insert(0, str(REPO / "tests"))
    from test_interop_c_host import compile_host

    exe = compile_host(tmp_path)
    native = fmus["PMLMPlant"][0]
    shipped = _host_cmd(exe, native, tmp_path / "shipped")
    rebuilt_dir = tmp_path / "rebuilt"
    cmd = _host_cmd(exe, native, rebuilt_dir)
    shutil.rmtree(rebuilt_dir / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(rebuilt_dir, build_dir=tmp_path / "build")
    assert (rebuilt_dir / "binaries" / "linux64" / "PMLMPlant.so").is_file()
    a = subprocess.run(shipped, capture_output=True, text=True, timeout=120)
    b = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert a.returncode == 0 and b.returncode == 0, b.stderr[-2000:]
    assert a.stdout == b.stdout and len(a.stdout.splitlines()) == 401


def test_rebuild_gives_the_same_bytes(fmus, tmp_path):
    """No build path, date, build id or debug information in an FMU: built again
    elsewhere, the same bytes."""
    again = compiled.build_native_fmus(["Trajectory"], dest=tmp_path / "elsewhere")[0]
    assert again.read_bytes() == fmus["Trajectory"][0].read_bytes()
