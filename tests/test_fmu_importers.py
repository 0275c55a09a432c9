"""The FMUs under other importers and hosts: an altered pmlm_model in the host, libcosim."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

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


LIBCOSIM = '''
    import json, sys
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    path, n, dt = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    ex = CosimExecution.from_step_size(step_size=int(round(dt * 1e9)))
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=path, instance_name="plant"))
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
    assert ex.real_initial_value(idx, refs["v"], 10.0)
    assert ex.real_initial_value(idx, refs["y0"], 0.01)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    assert ex.step(n)
    names = ["y", "y_dot", "m_actual"]
    vals = obs.last_real_values(idx, [refs[k] for k in names])
    print("RESULT " + json.dumps(dict(zip(names, vals))))
'''


def test_libcosim_runs_the_plant_like_fmpy(fmus):
    pytest.importorskip("libcosimpy")
    n, dt = 50, 1e-3
    got = _run(LIBCOSIM, fmus["PMLMPlant"], n, dt)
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
