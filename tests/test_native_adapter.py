"""The Python half of the native binaries (pmlm_model/fmus/native/adapter.py,
python_info.py), unit-tested as plain Python; and that the binaries embed exactly them.

The adapter picks the slave class, refuses an interface type the class does not serve,
converts values to and from the byte layouts the C side reads, filters the log queue, and
maps Model Exchange calls onto pythonfmu3's method names.
"""

from __future__ import annotations

import array
import subprocess
import sys
import types
from pathlib import Path

import pytest

from pmlm_model.fmus.native import adapter
from pmlm_model.fmus.native import build_wrapper as bw

_MODULE = """
class Fmi2Slave:
    def __init__(self, **kwargs):
        self.kwargs = kwargs
        self.log_queue = []

class Fmi3SlaveBase:
    __init__ = Fmi2Slave.__init__

class ModelExchange:
    pass

class Imported(Fmi2Slave):  # deeper, but defined elsewhere in real modules: see below
    pass
Imported.__module__ = "elsewhere"

class Deeper(Imported):
    pass
Deeper.__module__ = "elsewhere"

class Own(Fmi2Slave):
    FMI_INTERFACES = ("CoSimulation", "ModelExchange")
    x = [1.0, 2.0]
    t = None

    def set_time(self, t):
        self.t = t

    def get_integer(self, vrs):
        return [v * 10 for v in vrs]

    def get_boolean(self, vrs):
        return [v % 2 == 1 for v in vrs]

    def set_integer(self, vrs, values):
        self.ints = (vrs, values)

    def set_boolean(self, vrs, values):
        self.bools = (vrs, values)

    def get_string(self, vrs):
        return ["caf\\xe9"] * len(vrs)

    def set_string(self, vrs, values):
        self.strings = (vrs, values)

    def get_number_of_continuous_states(self):
        return 2

    def get_number_of_event_indicators(self):
        return 1

    def get_nominals_of_continuous_states(self, n):
        return [1] * n

    def get_event_indicators(self):
        return [0.5]

    def update_discrete_states(self):
        return (0, 0, 0, 1, 1, 2.5)

    def enter_event_mode(self):
        self.events = getattr(self, "events", 0) + 1

    def completed_integrator_step(self):
        return (True, False)

class Me3(Fmi3SlaveBase, ModelExchange):
    pass
"""


@pytest.fixture
def resources(tmp_path: Path, request) -> str:
    name = f"fake_slave_{request.node.name}"
    (tmp_path / f"{name}.py").write_text(_MODULE)
    (tmp_path / "slavemodule.txt").write_text(name + "\n")
    yield str(tmp_path)
    sys.modules.pop(name, None)
    if str(tmp_path) in sys.path:
        sys.path.remove(str(tmp_path))


def test_the_slave_class_is_one_of_the_module_then_the_deepest(resources):
    cls = adapter.slave_class(resources, ("Fmi2Slave",))
    assert cls.__name__ == "Own"  # not Deeper: that one is only imported into the module
    (Path(resources) / "empty.py").write_text("x = 1\n")
    (Path(resources) / "slavemodule.txt").write_text("empty\n")
    with pytest.raises(ImportError, match="defines no Fmi2Slave subclass"):
        adapter.slave_class(resources, ("Fmi2Slave",))
    sys.modules.pop("empty", None)


def test_fmi2_interface_types_follow_fmi_interfaces(resources, monkeypatch):
    me = adapter.Fmi2Instance("i", resources, 0, 0)
    assert me.slave.kwargs == dict(instance_name="i", resources=resources, logger=0,
                                   visible=False)
    cls = me.cls
    monkeypatch.delattr(cls, "FMI_INTERFACES")  # absent: co-simulation only
    adapter.Fmi2Instance("i", resources, 1, 1)
    with pytest.raises(TypeError, match="serves CoSimulation, not ModelExchange"):
        adapter.Fmi2Instance("i", resources, 0, 0)
    monkeypatch.setattr(cls, "FMI_INTERFACES", ("ModelExchange",), raising=False)
    with pytest.raises(TypeError, match="serves ModelExchange, not CoSimulation"):
        adapter.Fmi2Instance("i", resources, 0, 1)


def test_fmi3_interface_types_follow_the_bases(resources):
    inst = adapter.Fmi3Instance("i", resources, 1, 0)
    assert type(inst.slave).__name__ == "Me3"
    with pytest.raises(TypeError, match="is not a CoSimulation slave"):
        adapter.Fmi3Instance("i", resources, 1, 1)


def test_values_as_the_c_side_reads_them(resources):
    inst = adapter.Fmi2Instance("i", resources, 0, 1)
    vr = array.array("I", [1, 2]).tobytes()
    assert array.array("i", inst.get_integer(vr)).tolist() == [10, 20]
    assert array.array("i", inst.get_boolean(vr)).tolist() == [1, 0]  # fmi2Boolean: int
    inst.set_integer(vr, array.array("i", [-3, 4]).tobytes())
    assert inst.slave.ints == ([1, 2], [-3, 4])
    inst.set_boolean(vr, array.array("i", [0, 7]).tobytes())
    assert inst.slave.bools == ([1, 2], [False, True])
    assert inst.get_string(vr) == ("café".encode(),) * 2
    inst.set_string(vr, (b"a", b"\xff"))  # any bytes round-trip (surrogateescape)
    assert inst.slave.strings == ([1, 2], ["a", "\udcff"])


def test_model_exchange_calls(resources):
    inst = adapter.Fmi2Instance("i", resources, 0, 0)
    assert inst.n_states() == 2 and inst.n_indicators() == 1
    assert array.array("d", inst.nominals(2)).tolist() == [1.0, 1.0]
    assert array.array("d", inst.indicators()).tolist() == [0.5]
    assert inst.update() == (False, False, False, True, True, 2.5)
    inst.event_mode()
    inst.event_mode()
    assert inst.slave.events == 2
    inst.continuous_time_mode()  # the slave has no such method: nothing to do
    assert inst.completed_step() == (True, False)
    # an object with pythonfmu3's attribute names (two of them in its other spelling)
    inst.slave.update_discrete_states = lambda: types.SimpleNamespace(
        discreteStateNeedsUpdate=True, terminateSimulation=False,
        nominalContinuousStatesChanged=True, valuesOfContinuousStatesChanged=False,
        nextEventTimeDefined=False, nextEventTime=9.0)
    assert inst.update() == (True, False, True, False, False, 0.0)
    inst.slave.completed_integrator_step = lambda: None
    assert inst.completed_step() == (False, False)


def test_the_log_queue_is_filtered_and_drained(resources):
    inst = adapter.Fmi2Instance("i", resources, 0, 1)
    msg = types.SimpleNamespace
    q = inst.slave.log_queue
    q += [msg(status=0, category="logAll", msg="ordinary"), msg(status=3, category=None,
                                                                 msg="an error")]
    assert inst.drain() == ((3, b"", b"an error"),) and q == []  # errors whatever logging
    inst.set_logging(1, (b"logAll",))
    q += [msg(status=0, category="logAll", msg="ordinary"), msg(status=1, category="x",
                                                                 msg="other")]
    assert inst.drain() == ((0, b"logAll", b"ordinary"),)
    inst.set_logging(1, ())
    q += [msg(status=1, category="x", msg="other")]
    assert inst.drain() == ((1, b"x", b"other"),)


def test_python_info_says_the_version_and_where_the_library_is():
    out = subprocess.run([sys.executable, "-I", "-c", (bw.HERE / "python_info.py").read_text()],
                         capture_output=True, text=True, check=True).stdout.splitlines()
    assert out[0] == f"version={sys.version_info[0]}.{sys.version_info[1]}"
    assert out[-1] == f"home={sys.base_prefix}"
    assert all(ln.startswith("lib=") for ln in out[1:-1])


def test_the_binaries_embed_the_python_files_as_they_are():
    """The generated header holds each file's bytes; the adapter's digest names its module,
    and both are in the shipped binaries (a stale binary fails here)."""
    header = bw.adapter_header()
    for f, name in bw.EMBEDDED:
        start = header.index(f"static const char {name}[] = {{") + len(name) + 24
        body = header[start:header.index("};", start)]
        data = bytes(int(x) for x in body.replace("\n", " ").split(",") if x.strip())
        assert data == f.read_bytes() + b"\0"
    digest = bw._sha256(bw.EMBEDDED[0][0])[:16]
    for rel in ("linux64/pmlm_fmi2.so", "x86_64-linux/pmlm_fmi3.so"):
        blob = (bw.HERE / "binaries" / rel).read_bytes()
        assert b"_pmlm_fmu_adapter_" + digest.encode() in blob, rel
        assert (bw.HERE / "adapter.py").read_bytes() in blob, rel
