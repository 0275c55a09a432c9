"""The compiled FMUs of every variant (FMI 2.0 / 3.0, co-simulation / Model Exchange;
pmlm_model.fmus.compiled.build_native_fmus) against the Python FMUs of the same variant,
at the FMI call level: the same statuses, the same numbers bit for bit, the same logged
reasons. tests/test_compiled_fmus.py covers FMI 2.0 co-simulation in more depth (input and
output derivatives, the C host, fmpy's compile from sources). Skipped without a C
compiler; one build per variant per session.
"""

from __future__ import annotations

import ctypes
import json
import math
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from pmlm_model.fmus import compiled
from pmlm_model.fmus.builder import build_fmus

pytestmark = [
    pytest.mark.skipif(sys.platform != "linux", reason="the linux64 binaries only"),
    pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler"),
]

VARIANTS = [("2.0", "me"), ("3.0", "cs"), ("3.0", "me")]
#: What the Python FMUs' binary logs after a failed call besides the reason (no reason of
#: its own; a compiled FMU has no Python to report on).
_HOST_NOTES = ("the reason is the error message logged before this one",
               "Python exception in ")


@pytest.fixture(scope="session")
def variant_fmus(tmp_path_factory):
    """(fmi, interface) -> model -> (compiled FMU, Python FMU), built on first use."""
    built: dict[tuple[str, str], dict[str, tuple[Path, Path]]] = {}

    def get(fmi: str, interface: str) -> dict[str, tuple[Path, Path]]:
        if (fmi, interface) not in built:
            root = tmp_path_factory.mktemp(f"fmi{fmi[0]}{interface}")
            native = compiled.build_native_fmus(dest=root / "native", fmi=fmi,
                                                interface=interface)
            python = build_fmus(list(compiled.NATIVE_MODELS), dest=root / "python", fmi=fmi,
                                interface=interface)
            built[(fmi, interface)] = {p.stem: (p, q) for p, q in zip(native, python)}
        return built[(fmi, interface)]

    return get


class Driver:
    """One FMU instance in fmpy, any variant; every call records (call, status, values)
    and the log. Calls are named by what they do (set, get, step, ...), whatever the
    standard names them."""

    def __init__(self, path: Path, tmp: Path, fmi: str, interface: str):
        from fmpy import extract, read_model_description

        self.fmi, self.me = fmi, interface == "me"
        self.md = read_model_description(str(path))
        self.var = {v.name: v for v in self.md.modelVariables}
        self.log: list[tuple[int, str]] = []
        self.calls: list[tuple] = []
        unzip = extract(str(path), unzipdir=str(tmp))
        kind = self.md.modelExchange if self.me else self.md.coSimulation
        args = dict(guid=self.md.guid, unzipDirectory=unzip,
                    modelIdentifier=kind.modelIdentifier, instanceName="twin")
        if fmi == "2.0":
            from fmpy.fmi2 import FMU2Model, FMU2Slave
            from fmu_util import fmi2_callbacks

            self.fmu = (FMU2Model if self.me else FMU2Slave)(**args)
            cb = self._cb = fmi2_callbacks(lambda status, _, text: self._log(status, text))
            self.fmu.instantiate(callbacks=cb)
        else:
            from fmpy.fmi3 import FMU3Model, FMU3Slave

            self.fmu = (FMU3Model if self.me else FMU3Slave)(**args)
            self.fmu.instantiate(logMessage=lambda env, status, category, message:
                                 self._log(status, message.decode()))

    def _log(self, status, text: str) -> None:
        if not any(note in text for note in _HOST_NOTES):
            self.log.append((int(status), text))

    def call(self, name: str, *args):
        from fmpy.fmi1 import FMICallException

        try:
            out = getattr(self.fmu, name)(*args)
            status = 0
        except FMICallException as exc:
            out, status = None, exc.status
        if isinstance(out, (list, tuple)):
            out = [float(x).hex() if isinstance(x, float) else x for x in out]
        self.calls.append((name, status, out))
        return out

    # -- by what they do ------------------------------------------------------------

    def _kind(self, name: str) -> str:
        v = self.var[name]
        if self.fmi == "2.0":
            return {"Enumeration": "Integer"}.get(v.type, v.type)
        return {"Enumeration": "Int64"}.get(v.type, v.type)

    def set(self, name: str, value, kind: str | None = None, vr: int | None = None):
        kind = kind or self._kind(name)
        self.call(f"set{kind}", [self.var[name].valueReference if vr is None else vr],
                  [value])

    def get(self, *names: str):
        kind = "Real" if self.fmi == "2.0" else "Float64"
        return self.call(f"get{kind}", [self.var[n].valueReference for n in names])

    def start(self, t0: float = 0.0):
        if self.fmi == "2.0":
            self.call("setupExperiment", None, t0)
            self.call("enterInitializationMode")
        else:
            self.call("enterInitializationMode", None, t0)
        self.call("exitInitializationMode")

    def step(self, t: float, h: float):
        return self.call("doStep", t, h)

    def states(self, n: int):
        x = (ctypes.c_double * max(n, 1))()
        self.call("getContinuousStates", x, n)
        self.calls.append(("states", 0, [v.hex() for v in x[:n]]))
        return list(x[:n])

    def set_states(self, values):
        x = (ctypes.c_double * max(len(values), 1))(*values)
        self.call("setContinuousStates", x, len(values))

    def derivatives(self, n: int):
        dx = (ctypes.c_double * max(n, 1))()
        name = "getDerivatives" if self.fmi == "2.0" else "getContinuousStateDerivatives"
        self.call(name, dx, n)
        self.calls.append(("derivatives", 0, [v.hex() for v in dx[:n]]))
        return list(dx[:n])

    def event_update(self):
        if self.fmi == "2.0":
            self.call("enterEventMode")
            out = self.call("newDiscreteStates")
            self.call("enterContinuousTimeMode")
        else:
            self.call("enterEventMode")
            out = self.call("updateDiscreteStates")
            self.call("enterContinuousTimeMode")
        return out

    def close(self):
        self.fmu.freeInstance()


def _pair(variant_fmus, fmi, interface, model, tmp_path):
    native, python = variant_fmus(fmi, interface)[model]
    return (Driver(native, tmp_path / "n", fmi, interface),
            Driver(python, tmp_path / "p", fmi, interface))


def _same(a: Driver, b: Driver) -> None:
    assert a.calls == b.calls
    assert a.log == b.log
    a.close()
    b.close()


@pytest.mark.parametrize(("fmi", "interface"), VARIANTS)
def test_validate_and_layout(variant_fmus, fmi, interface):
    from fmpy.validation import validate_fmu

    platform = compiled.LINUX64.fmi2 if fmi == "2.0" else compiled.LINUX64.fmi3
    for model, (native, python) in variant_fmus(fmi, interface).items():
        assert validate_fmu(str(native)) == []
        with zipfile.ZipFile(native) as zf:
            names = set(zf.namelist())
            md = zf.read("modelDescription.xml").decode()
        element = "ModelExchange" if interface == "me" else "CoSimulation"
        assert f"<{element} " in md and 'needsExecutionTool="false"' in md
        assert f"binaries/{platform}/{model}.so" in names
        entries = "fmi2Functions.c" if fmi == "2.0" else "fmi3Functions.c"
        assert {"sources/cosimulation.c", f"sources/{entries}", "sources/config.h"} <= names
        if fmi == "3.0":
            assert "<SourceFiles>" not in md
            build = zf_text(native, "sources/buildDescription.xml")
            assert f'<SourceFile name="{compiled.model_file(model)}"' in build
            assert 'modelIdentifier="' + model + '"' in build
        else:
            assert f'<File name="{compiled.model_file(model)}"' in md
        assert not any(n.startswith("resources/") for n in names)
        token = "guid" if fmi == "2.0" else "instantiationToken"
        assert _attr(md, token) == compiled.native_guid(model, fmi, interface)
        assert _attr(md, token) != _attr(zf_text(python, "modelDescription.xml"), token)
        assert compiled.is_native(native)


def zf_text(path: Path, member: str) -> str:
    with zipfile.ZipFile(path) as zf:
        return zf.read(member).decode()


def _attr(md: str, name: str) -> str:
    return md.split(f' {name}="', 1)[1].split('"', 1)[0]


def _refusals(d: Driver) -> None:
    """Refused values and calls before and after initialisation (Disturbance)."""
    d.set("width", -1.0)  # below its min
    d.set("width", math.inf)
    d.set("shape", 7)  # above its max
    d.set("width", 1.0, vr=99)  # no such variable
    d.set("shape", 1.0, kind="Real" if d.fmi == "2.0" else "Float64")  # not a Real
    d.set("F_ext", 1.0)  # an output
    d.call("getInteger" if d.fmi == "2.0" else "getInt32", [d.var["width"].valueReference])
    d.set("start_times", "1, x")
    d.start()
    d.set("start_times", "0.05 0.01, 0.2")
    d.set("width", 0.03)
    d.set("amplitude", 2.0)  # fixed now, or not (a failed initialisation)
    d.start()
    d.set("shape", 1)
    d.start()
    d.set("amplitude", 3.0)  # fixed now
    d.get("F_ext")


@pytest.mark.parametrize(("fmi", "interface"), VARIANTS)
def test_refusals_same_messages(variant_fmus, tmp_path, fmi, interface):
    a, b = _pair(variant_fmus, fmi, interface, "Disturbance", tmp_path)
    for d in (a, b):
        _refusals(d)
        if interface == "cs":
            d.step(0.0, 1e-3)
            d.step(0.5, 1e-3)  # not the current time
            d.step(0.0, -1.0)
            d.call("terminate")
            d.step(1e-3, 1e-3)
        else:
            d.call("setTime", math.nan)
            d.set_states([1.0])  # no states
            d.call("setTime", 0.06)
            d.get("F_ext")
        d.call("reset")
        d.get("width")
    _same(a, b)
    assert len(a.log) >= 10


def _cs_run(d: Driver, outputs, steps, t0=0.0):
    t = t0
    for h in steps:
        d.get(*outputs)
        d.step(t, h)
        t += h
    d.get(*outputs)
    return t


def _me_run(d: Driver, outputs, times, n_states=0):
    """A host's Model Exchange loop: time, states, derivatives, outputs, time events."""
    d.event_update()
    for t in times:
        d.call("setTime", t)
        if n_states:
            x = d.states(n_states)
            dx = d.derivatives(n_states)
            d.set_states([xi + 1e-4 * dxi for xi, dxi in zip(x, dx)])
        d.get(*outputs)
        d.call("completedIntegratorStep")
        d.event_update()


@pytest.mark.parametrize(("fmi", "interface"), VARIANTS)
@pytest.mark.parametrize("kind", [0, 2])
def test_trajectory_bit_for_bit(variant_fmus, tmp_path, fmi, interface, kind):
    a, b = _pair(variant_fmus, fmi, interface, "Trajectory", tmp_path)
    outs = ("y_ref", "y_ref_dot", "y_ref_ddot")
    for d in (a, b):
        d.set("kind", kind)
        d.set("t0", 0.013)
        d.set("rise_time", 0.05)
        d.start()
        if interface == "cs":
            _cs_run(d, outs, [1e-3] * 80 + [0.1])
        else:
            _me_run(d, outs, [k * 1e-3 for k in range(80)])
    _same(a, b)
    if interface == "me":  # the time events were compared
        events = [c[2] for c in a.calls if c[0] in ("newDiscreteStates", "updateDiscreteStates")]
        assert len({str(e) for e in events}) >= 2


@pytest.mark.parametrize(("fmi", "interface"), VARIANTS)
def test_disturbance_bit_for_bit(variant_fmus, tmp_path, fmi, interface):
    a, b = _pair(variant_fmus, fmi, interface, "Disturbance", tmp_path)
    for d in (a, b):
        d.set("start_times", "0.05 0.01, 0.2")
        d.set("amplitude", 2.5)
        d.set("alternate", True)
        d.set("width", 0.03)
        d.start()
        if interface == "cs":
            _cs_run(d, ("F_ext",), [1e-3] * 250)
        else:
            _me_run(d, ("F_ext",), [k * 1e-3 for k in range(250)])
    _same(a, b)
    assert len({c[2][0] for c in a.calls if c[0].startswith("get") and c[2]}) > 20


@pytest.mark.parametrize(("fmi", "interface"), VARIANTS)
def test_controller_bit_for_bit(variant_fmus, tmp_path, fmi, interface):
    """The control law, the h_stable warning (co-simulation), y outside the bound (the
    outputs cannot be computed: held or NaN, a discarded step), FMU state."""
    a, b = _pair(variant_fmus, fmi, interface, "RobustBoundedController", tmp_path)
    outs = ("v", "e", "x", "x_ref", "rho", "h_stable")
    ins = ("y", "y_dot", "y_ref", "y_ref_dot", "y_ref_ddot")
    for d in (a, b):
        d.call("setDebugLogging", True, ["logStatusWarning"])
        d.start()
        t, h = 0.0, 1e-4
        for k in range(150):
            for name, value in zip(ins, (0.09 * math.sin(0.05 * k), 0.01 * math.cos(0.05 * k),
                                         0.1 * math.sin(0.04 * k), 0.002, -0.001)):
                d.set(name, value)
            d.get(*outs)
            if interface == "cs":
                d.step(t, h if k % 50 else 0.5)  # 0.5 s: above h_stable, a warning
                t += h if k % 50 else 0.5
            else:
                t += h
                d.call("setTime", t)
        state = d.fmu.getFMUState() if fmi == "3.0" else d.fmu.getFMUstate()
        d.set("y", 5.0)  # outside the bound
        d.get("v", "rho")
        d.get("v")
        if interface == "cs":
            d.step(t, h)
        (d.fmu.setFMUState if fmi == "3.0" else d.fmu.setFMUstate)(state)
        d.get(*outs)
        d.set("Kp", 2.0)  # fixed
    _same(a, b)
    assert any(s == 3 for s, _ in a.log)
    if interface == "cs":
        assert any(s == 1 for s, _ in a.log)  # the h_stable warning
        assert 2 in [c[1] for c in a.calls]  # the discarded step


@pytest.mark.parametrize(("fmi", "interface"), VARIANTS)
@pytest.mark.parametrize("integrator", [1, 0])
def test_plant_bit_for_bit(variant_fmus, tmp_path, fmi, interface, integrator):
    """Co-simulation: RODAS3 or RK4 steps, a rollback through a serialized FMU state, a
    refused input. Model Exchange: the states and their derivatives along a host's explicit
    Euler steps, refused times and states, the state in an FMU state."""
    a, b = _pair(variant_fmus, fmi, interface, "PMLMPlant", tmp_path)
    outs = ("y", "y_dot", "y_ddot", "F_fric", "F_ripple", "m_actual")
    get_state = "getFMUState" if fmi == "3.0" else "getFMUstate"
    set_state = "setFMUState" if fmi == "3.0" else "setFMUstate"
    serialize = "serializeFMUState" if fmi == "3.0" else "serializeFMUstate"
    deserialize = "deserializeFMUState" if fmi == "3.0" else "deSerializeFMUstate"
    free_state = "freeFMUState" if fmi == "3.0" else "freeFMUstate"
    for d in (a, b):
        d.set("integrator", integrator)
        d.set("h_int", 2e-4)
        d.set("dm_amp", 0.3)
        if interface == "me":
            d.states(2)  # y0, y_dot0 before initialisation
            d.call("getNominalsOfContinuousStates", (ctypes.c_double * 2)(), 2)
        d.start()
        t, h = 0.0, 1e-3
        for k in range(100):
            d.set("v", 2.0 * math.sin(0.1 * k))
            d.set("F_ext", 0.5)
            if interface == "cs":
                d.get("y", "y_dot")
                if k == 50:
                    s = getattr(d.fmu, get_state)()
                d.step(t, h)
            else:
                d.call("setTime", t)
                x = d.states(2)
                dx = d.derivatives(2)
                if k == 50:
                    s = getattr(d.fmu, get_state)()
                d.set_states([xi + h * dxi for xi, dxi in zip(x, dx)])
                d.call("completedIntegratorStep")
            t += h
            d.get(*outs)
        getattr(d.fmu, set_state)(s)
        blob = getattr(d.fmu, serialize)(s)
        getattr(d.fmu, free_state)(s)
        s = getattr(d.fmu, deserialize)(blob)
        getattr(d.fmu, set_state)(s)
        getattr(d.fmu, free_state)(s)
        d.get(*outs)
        t = 0.050
        if interface == "cs":
            for _ in range(8):
                d.step(t, 2.5e-3)
                t += 2.5e-3
                d.get(*outs)
            d.set("v", math.nan)  # refused: the next doStep fails
            d.step(t, 1e-3)
        else:
            d.states(2)
            d.call("setTime", math.inf)  # refused
            d.set_states([0.0, math.nan])  # refused
            d.set_states([0.0])  # refused
            d.states(2)
            d.call("setTime", 3.0)
            d.set("v", math.nan)  # refused
            d.derivatives(2)
        d.get(*outs)
    _same(a, b)
    assert len({c[2][0] for c in a.calls if c[0].startswith("get") and c[2]
                and len(c[2]) == 6}) > 80
    assert any(s == 3 for s, _ in a.log)  # a refusal was compared


REPO = Path(__file__).resolve().parent.parent


def _run(*args):
    return subprocess.run([sys.executable, "-m", "pmlm_model.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=REPO, timeout=600)


@pytest.mark.parametrize("fmi", ["3.0", "2.0"])
def test_master_model_exchange_byte_identical(variant_fmus, tmp_path, fmi):
    """``pmlm run paper_sim_sine_constrained --algorithm model-exchange`` (FMI 3.0 with
    --fmu-dir, and with ``[experiment] model_exchange_fmi = "2.0"`` and --fmus native) on
    the compiled Model Exchange FMUs gives the Python Model Exchange FMUs' (the cache's)
    timeseries.csv, byte for byte."""
    scenario = REPO / "scenarios" / "paper_sim_sine_constrained.toml"
    if fmi == "2.0":
        text = scenario.read_text(encoding="utf-8")
        assert text.count("[experiment]\n") == 1
        scenario = tmp_path / "sine_me2.toml"
        scenario.write_text(text.replace("[experiment]\n",
                                         '[experiment]\nmodel_exchange_fmi = "2.0"\n'),
                            encoding="utf-8")
    native_dir = next(iter(variant_fmus(fmi, "me").values()))[0].parent
    native = ("--fmu-dir", native_dir) if fmi == "3.0" else ("--fmus", "native")
    out = {}
    for kind, extra in (("native", native), ("python", ())):
        run = _run("run", scenario, "--algorithm", "model-exchange", *extra, "--no-plots",
                   "--out", tmp_path / kind)
        assert run.returncode == 0, run.stderr
        summary = json.loads((tmp_path / kind / "summary.json").read_text())
        assert summary["fmus"] == kind
        used = summary["fmu_files"]
        assert all(compiled.is_native(Path(p)) == (kind == "native") for p in used.values())
        out[kind] = (tmp_path / kind / "timeseries.csv").read_bytes()
    assert out["native"] == out["python"]
    assert out["native"].count(b"\n") > 2000


def test_cli_build_native_variant(tmp_path):
    run = _run("build", "--native", "--fmi", "3", "--interface", "me", "Trajectory",
               "--dest", tmp_path)
    assert run.returncode == 0, run.stderr
    path = tmp_path / "Trajectory.fmu"
    assert run.stdout.strip() == str(path)
    md = zf_text(path, "modelDescription.xml")
    assert 'fmiVersion="3.0"' in md and "<ModelExchange " in md
    assert compiled.is_native(path)
    run = _run("build", "--native", "--interface", "xy", "--dest", tmp_path)
    assert run.returncode == 2 and "--interface" in run.stderr
    assert "Traceback" not in run.stderr


def test_native_dest_per_variant():
    folders = {compiled.native_dest(fmi, itf) for fmi, itf in compiled.VARIANTS}
    assert len(folders) == 4
    assert compiled.native_dest().name == "native"
    with pytest.raises(ValueError, match="unknown FMI interface 'x'"):
        compiled.build_native_fmus(["Trajectory"], fmi="3.0", interface="x")


@pytest.mark.skipif(shutil.which("cmake") is None, reason="fmpy compiles sources with cmake")
def test_fmi3_compile_from_build_description(variant_fmus, tmp_path):
    """fmpy's compile-from-source of an FMI 3.0 FMU (sources/buildDescription.xml, cmake
    and the machine's compiler) gives a plant with the shipped binary's numbers."""
    from fmpy.build import build_platform_binary

    shipped = variant_fmus("3.0", "cs")["PMLMPlant"][0]
    unzip = tmp_path / "rebuilt"
    with zipfile.ZipFile(shipped) as zf:
        zf.extractall(unzip)
    shutil.rmtree(unzip / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(unzip, build_dir=tmp_path / "build")
    assert (unzip / "binaries" / "x86_64-linux" / "PMLMPlant.so").is_file()
    rebuilt = tmp_path / "PMLMPlant.fmu"
    with zipfile.ZipFile(rebuilt, "w") as zf:
        for p in sorted(unzip.rglob("*")):
            if p.is_file():
                zf.write(p, p.relative_to(unzip).as_posix())
    a, b = Driver(shipped, tmp_path / "a", "3.0", "cs"), Driver(rebuilt, tmp_path / "b",
                                                                "3.0", "cs")
    for d in (a, b):
        d.set("dm_amp", 0.3)
        d.start()
        t = 0.0
        for k in range(200):
            d.set("v", 2.0 * math.sin(0.1 * k))
            d.get("y", "y_dot", "y_ddot", "m_actual")
            d.step(t, 1e-3)
            t += 1e-3
    _same(a, b)


@pytest.mark.parametrize(("fmi", "interface"), VARIANTS)
def test_instantiation_refusals(variant_fmus, tmp_path, fmi, interface):
    """A token (GUID) that is not the FMU's, or (FMI 2.0) the other interface type: no
    instance, the reason logged."""
    from fmpy import extract, read_model_description

    native = variant_fmus(fmi, interface)["Trajectory"][0]
    md = read_model_description(str(native))
    unzip = extract(str(native), unzipdir=str(tmp_path / "u"))
    log: list[str] = []
    if fmi == "3.0":
        from fmpy.fmi3 import FMU3Model, FMU3Slave

        fmu = (FMU3Model if interface == "me" else FMU3Slave)(
            guid="{not-this-one}", unzipDirectory=unzip, modelIdentifier="Trajectory",
            instanceName="x")
        with pytest.raises(Exception, match="Failed to instantiate"):
            fmu.instantiate(logMessage=lambda env, s, cat, msg: log.append(msg.decode()))
        assert log == ["Trajectory: fmi3Instantiate refused: the instantiationToken is not "
                       f"this FMU's ({md.guid})"]
    else:
        from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

        statuses: list[int] = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(
            lambda env, name, s, cat, msg: statuses.append((s, cat.decode())))
        args = dict(unzipDirectory=unzip, modelIdentifier="Trajectory", instanceName="x")
        for kind, guid in ((FMU2Slave, md.guid), (FMU2Model, "{not-this-one}")):
            with pytest.raises(Exception, match="Failed to instantiate"):
                kind(guid=guid, **args).instantiate(callbacks=cb)  # co-simulation, a GUID
        assert statuses == [(3, "logStatusError")] * 2
        fmu = FMU2Model(guid=md.guid, **args)
        fmu.instantiate(callbacks=cb)  # this one
        fmu.freeInstance()
