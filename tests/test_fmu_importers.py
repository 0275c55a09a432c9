"""The FMUs under other importers and hosts: an altered pmlm_model in the host, libcosim,
fmusim (when built)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from fmu_util import LIBCOSIM_PLANT

from pmlm_model import core

REPO = Path(__file__).resolve().parent.parent


def _run(script: str, *args, env_path: list[str] | None = None) -> dict:
    cmd = [sys.executable, "-c", textwrap.dedent(script), *map(str, args)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=REPO)
    assert out.returncode == 0, out.stderr[-3000:]
    (line,) = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
    return json.loads(line[len("RESULT "):])


def test_fmu_ignores_a_different_pmlm_model_in_the_host(fmus, tmp_path):
    """A host that imported an altered pmlm_model first still gets the FMU's own code."""
    fake = tmp_path / "fake"
    shutil.copytree(REPO / "pmlm_model", fake / "pmlm_model",
                    ignore=shutil.ignore_patterns("__pycache__", "cosim"))
    plant = fake / "pmlm_model" / "core" / "plant.py"
    plant.write_text(plant.read_text() + textwrap.dedent('''
        def acceleration(p, t, y, y_dot, v, F_ext):
            return 1234.5
    '''))
    ctrl = fake / "pmlm_model" / "core" / "controller.py"
    ctrl.write_text(ctrl.read_text().replace("    v = tau\n", "    v = tau + 1000.0\n"))
    script = '''
        import json, sys
        sys.path.insert(0, sys.argv[1])
        import pmlm_model.core as host_core          # the altered copy
        assert host_core.acceleration(None, 0, 0, 0, 0, 0) == 1234.5
        sys.path.insert(0, "tests")
        from fmu_util import Slave
        p = Slave(sys.argv[2]).init()
        p.set("v", 10.0)
        a = p.get("y_ddot")
        p.step(1e-3)
        c = Slave(sys.argv[3]).init()
        c.set("y", 0.05)
        v = c.get("v")
        mods = sorted(m for m in sys.modules if m.startswith("_pmlm_core_") and "." not in m)
        p.close(); c.close()
        print("RESULT " + json.dumps({"a": a, "v": v, "mods": mods}))
    '''
    got = _run(script, fake, fmus["PMLMPlant"], fmus["RobustBoundedController"])
    p = core.PlantParams()
    assert got["a"] == core.acceleration(p, 0.0, 0.0, 0.0, 10.0, 0.0)
    assert got["v"] == core.control(core.ControllerParams(), 0.05, 0.0, 0.0, 0.0, 0.0).v
    assert len(got["mods"]) == 1  # both FMUs share one private, stamped core


@pytest.mark.parametrize("kind", ["python", "native"])
def test_libcosim_runs_the_plant_like_fmpy(request, fmus, kind):
    """libcosim on the plant FMU (the Python one, or its compiled twin) against fmpy on the
    Python one: within 1e-12 (the compiled twin: bit for bit)."""
    pytest.importorskip("libcosimpy")
    n, dt = 50, 1e-3
    fmu = fmus["PMLMPlant"] if kind == "python" else request.getfixturevalue(
        "native_fmus")["PMLMPlant"]
    got = _run(LIBCOSIM_PLANT, fmu, n, dt, 0.01)
    script = '''
        import json, sys
        sys.path.insert(0, "tests")
        from fmu_util import Slave
        s = Slave(sys.argv[1], params={"y0": 0.01}).init()
        s.set("v", 10.0)
        for i in range(int(sys.argv[2])):
            s.t = i * float(sys.argv[3])
            s.step(float(sys.argv[3]))
        out = {k: s.get(k) for k in ("y", "y_dot", "m_actual")}
        s.close()
        print("RESULT " + json.dumps(out))
    '''
    ref = _run(script, fmus["PMLMPlant"], n, dt)
    assert got["y"] != 0.01  # it moved
    for k in ref:
        assert abs(got[k] - ref[k]) <= 1e-12, (k, got[k], ref[k])
    if kind == "native":
        assert got == ref


# -- fmusim (modelica/Reference-FMUs), a C importer that is not ours ---------------------

#: per FMU: the start values given to both importers
FMUSIM_START = {
    "PMLMPlant": {"v": 10.0},
    "RobustBoundedController": {"y": 0.001},
    "Trajectory": {},
    "Disturbance": {"start_times": "0.01,0.025", "width": 0.008, "amplitude": 50.0},
}


def fmusim() -> str:
    """The fmusim executable: $PMLM_FMUSIM, or fmusim on PATH (skip if neither)."""
    exe = os.environ.get("PMLM_FMUSIM") or shutil.which("fmusim")
    if not exe or not os.access(exe, os.X_OK):
        pytest.skip("fmusim (the C importer of modelica/Reference-FMUs) is not built here: "
                    "set PMLM_FMUSIM to its path to run this test")
    return exe


@pytest.fixture(scope="module")
def me_fmus(tmp_path_factory) -> dict[str, Path]:
    """The four FMI 2.0 Model Exchange FMUs."""
    from pmlm_model.fmus.builder import build_fmus

    dest = tmp_path_factory.mktemp("me2")
    return {p.stem: p for p in build_fmus(dest=dest, interface="me")}


@pytest.mark.skipif(sys.platform != "linux", reason="the linux64 binary only")
@pytest.mark.parametrize("fixture,interface", [("fmus", "cs"), ("me_fmus", "me"),
                                               ("native_fmus", "cs"), ("native_me_fmus", "me")])
@pytest.mark.parametrize("name", list(FMUSIM_START))
def test_fmusim_runs_each_fmu_with_no_environment_like_fmpy(request, tmp_path, name,
                                                            fixture, interface):
    """fmusim (``--interface-type cs`` / ``me``), started with an empty environment (no
    LD_PRELOAD, no PATH, no Python variable), from a folder with a space and a non-ASCII
    character: every output equals fmpy's (co-simulation and the algebraic Model Exchange
    FMUs: |d| <= 1e-12 times the output's scale, fmusim prints 16 digits; the Model
    Exchange plant, two CVode runs: 1e-6)."""
    import numpy as np
    from fmpy import simulate_fmu

    exe = fmusim()
    fmus = request.getfixturevalue(fixture)
    odd = tmp_path / "x y" / "jürgen"
    odd.mkdir(parents=True)
    fmu = odd / f"{name}.fmu"
    shutil.copyfile(fmus[name], fmu)
    start = FMUSIM_START[name]
    args = [exe, "--interface-type", interface, "--stop-time", "0.04", "--output-interval",
            "0.001", *(["--solver", "cvode", "--tolerance", "1e-10"] if interface == "me"
                       else [])]
    for k, v in start.items():
        args += ["--start-value", k, str(v)]
    out = odd / "result ü.csv"
    p = subprocess.run([*args, "--output-file", str(out), str(fmu)], capture_output=True,
                       text=True, timeout=120, env={}, cwd=odd)
    assert p.returncode == 0, (p.returncode, p.stdout[-1000:], p.stderr[-2000:])
    got = np.genfromtxt(out, delimiter=",", names=True, deletechars="")
    ref = simulate_fmu(str(fmus[name]), stop_time=0.04, step_size=0.001,
                       output_interval=0.001, start_values=start,
                       **({"relative_tolerance": 1e-10} if interface == "me" else {}))
    names = [n for n in ref.dtype.names if n != "time"]
    assert names and set(names) <= set(got.dtype.names)
    # (Model Exchange: both record a time event's instant twice, before and after it)
    assert len(got) == len(ref) and len(np.unique(ref["time"])) == 41
    assert np.allclose(got["time"], ref["time"], rtol=0, atol=1e-12)
    nonzero = False
    rel = 1e-6 if (interface, name) == ("me", "PMLMPlant") else 1e-12
    for n in names:
        scale = max(1.0, float(np.abs(ref[n]).max()))
        d = float(np.abs(got[n] - ref[n]).max())
        assert d <= rel * scale, (name, n, d)
        nonzero |= bool(np.abs(ref[n]).max() > 0)
    assert nonzero


def test_build_without_execution_tool_flag(fmus, tmp_path):
    """``pmlm build --no-execution-tool``: needsExecutionTool="false", its own GUID, the
    documentation says so, and the FMU runs as the default build does."""
    import zipfile

    from fmpy import read_model_description, simulate_fmu

    dest = tmp_path / "noexec"
    p = subprocess.run([sys.executable, "-m", "pmlm_model.cli", "build", "--no-execution-tool",
                        "--dest", str(dest), "Trajectory"], capture_output=True, text=True,
                       timeout=300, cwd=REPO)
    assert p.returncode == 0, p.stderr
    fmu = dest / "Trajectory.fmu"
    md, ref_md = read_model_description(str(fmu)), read_model_description(str(fmus["Trajectory"]))
    assert md.coSimulation.needsExecutionTool is False
    assert ref_md.coSimulation.needsExecutionTool is True
    assert md.guid != ref_md.guid
    with zipfile.ZipFile(fmu) as zf:
        deps = zf.read("documentation/externalDependencies.txt").decode()
    assert 'needsExecutionTool="false"' in deps and "still needs a Python" in deps
    got = simulate_fmu(str(fmu), stop_time=0.05, step_size=1e-3)
    ref = simulate_fmu(str(fmus["Trajectory"]), stop_time=0.05, step_size=1e-3)
    assert got.tolist() == ref.tolist()


_MANY_INSTANCES = """
import os, sys
from pathlib import Path
sys.path.insert(0, sys.argv[1])
import soak
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

stock = soak.with_wrapper(Path(sys.argv[2]), soak.wrapper_binary("pythonfmu"), Path(sys.argv[3]))
d = extract(str(stock))
md = read_model_description(d)
module = (Path(d) / "resources" / "slavemodule.txt").read_text().strip()
for _ in range(60):
    f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="Trajectory", instanceName="t")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    f.doStep(0.0, 1e-3)
    f.freeInstance()
print("Trajectory" in vars(sys.modules[module]), flush=True)
os._exit(0)  # pythonfmu 0.7.0's binary may abort the process in its exit handlers
"""


@pytest.mark.skipif(sys.platform != "linux", reason="pythonfmu's linux64 binary")
def test_pythonfmus_own_binary_keeps_the_slave_module_alive(fmus, tmp_path):
    """pythonfmu 0.7.0's binary (the one of win64 FMUs) releases the slave module's
    namespace once per instance it creates: 60 instances in one process, and the module
    still holds the slave class (without the builder's pins its namespace was freed at
    the first instance, and the process crashed later)."""
    p = subprocess.run([sys.executable, "-c", _MANY_INSTANCES,
                        str(Path(__file__).resolve().parent.parent / "benchmarks"),
                        str(fmus["Trajectory"]), str(tmp_path)],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.split() == ["True"]
