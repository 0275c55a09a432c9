"""The FMI 2.0 and FMI 3.0 binaries refuse alike (one host, pmlm_model/fmus/native/src).

For each standard, through the C API (ctypes) of a built FMU: a resource location that is
not local, not absolute or badly escaped; an interface type the slave does not serve; a
function of the other interface type. Each is refused with a logged error that names
what is wrong, and the texts are the same but for the standard's own words.
"""

from __future__ import annotations

import ctypes
import sys
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="the linux binaries only")

LOG3 = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)


class Api:
    """One standard's instantiate / free / a co-simulation and a Model Exchange call."""

    def __init__(self, fmi: str, fmu: Path, where: Path):
        from fmpy import read_model_description

        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(where)
        self.fmi, self.where = fmi, where
        self.md = read_model_description(str(fmu))
        plat = "linux64" if fmi == "2" else "x86_64-linux"
        self.lib = ctypes.CDLL(str(where / "binaries" / plat / f"{fmu.stem}.so"))
        self.seen: list[tuple[int, str]] = []
        if fmi == "2":
            from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

            self.cb = fmi2CallbackFunctions()
            self.cb.logger = fmi2CallbackLoggerTYPE(
                lambda env, inst, st, cat, msg: self.seen.append((st, msg.decode())))
            self.lib.fmi2Instantiate.restype = ctypes.c_void_p
        else:
            self.cb = LOG3(lambda env, st, cat, msg: self.seen.append((st, msg.decode())))
            for f in ("fmi3InstantiateCoSimulation", "fmi3InstantiateModelExchange"):
                getattr(self.lib, f).restype = ctypes.c_void_p

    def resources(self) -> str:
        return (self.where / "resources").as_uri() if self.fmi == "2" else \
            str(self.where / "resources")

    def instantiate(self, kind: str, location: str | None = None):
        loc = (location or self.resources()).encode()
        guid = self.md.guid.encode()
        if self.fmi == "2":
            c = self.lib.fmi2Instantiate(b"t", 0 if kind == "me" else 1, guid, loc,
                                         ctypes.byref(self.cb), 0, 0)
        elif kind == "me":
            c = self.lib.fmi3InstantiateModelExchange(b"t", guid, loc, 0, 0, None, self.cb)
        else:
            c = self.lib.fmi3InstantiateCoSimulation(b"t", guid, loc, 0, 0, 0, 0, None,
                                                     ctypes.c_size_t(0), None, self.cb, None)
        return None if c is None else ctypes.c_void_p(c)

    def free(self, c) -> None:
        getattr(self.lib, f"fmi{self.fmi}FreeInstance")(c)

    def me_call(self, c) -> int:
        return getattr(self.lib, f"fmi{self.fmi}SetTime")(c, ctypes.c_double(0.0))

    def last_error(self) -> str:
        errors = [m for st, m in self.seen if st == 3]
        assert errors, self.seen
        return errors[-1]


@pytest.fixture(scope="module")
def apis(fmus, tmp_path_factory) -> dict[str, Api]:
    """The Trajectory FMU of each standard (co-simulation only, FMI 2.0 CS and FMI 3.0 CS)."""
    pytest.importorskip("pythonfmu3")
    from pmlm_model.fmus.builder import build_fmus

    d = tmp_path_factory.mktemp("refusals")
    fmu3 = {k: build_fmus(["Trajectory"], dest=d / k, fmi="3.0", interface=k)[0]
            for k in ("cs", "me")}
    return {"2": Api("2", fmus["Trajectory"], d / "x2"), "3": Api("3", fmu3["cs"], d / "x3"),
            "3me": Api("3", fmu3["me"], d / "x3me")}


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_bad_resource_locations(apis, fmi):
    api = apis[fmi]
    noun = "fmuResourceLocation" if fmi == "2" else "resourcePath"
    good = (api.where / "resources").as_uri()
    for loc, why in (("file://elsewhere/tmp/resources", "names a remote host"),
                     ("file:resources", "is a relative file: URI"),
                     ("resources", "is neither a file: URI nor an absolute path"),
                     (good + "%G0", "has an invalid %-escape")):
        assert api.instantiate("cs", loc) is None, loc
        text = api.last_error()
        if fmi == "2":
            text = text.replace("%%", "%")  # FMI 2.0's logger takes a printf format
        assert text.startswith(f"{noun} {why}") and loc in text, text


@pytest.mark.parametrize("key, kind, why", [
    ("2", "me", "Trajectory serves CoSimulation, not ModelExchange (its FMI_INTERFACES)"),
    ("3me", "cs", "Trajectory is not a CoSimulation slave (no CoSimulation in its bases)")])
def test_an_interface_type_the_slave_does_not_serve(apis, key, kind, why):
    """FMI 2.0: the class's FMI_INTERFACES; FMI 3.0: pythonfmu3's interface mixins. (The
    FMI 3.0 co-simulation classes derive from the Model Exchange ones, so their FMUs also
    accept fmi3InstantiateModelExchange although the modelDescription has no such
    element.)"""
    api = apis[key]
    assert api.instantiate(kind) is None
    text = api.last_error()
    assert text.startswith("Python exception in [ctor] findClass / [initialize] "
                           "PyObject_Call: TypeError(") and why in text, text
    assert "this FMU does not support that interface type" in text, text


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_a_model_exchange_call_on_a_co_simulation_instance(apis, fmi):
    api = apis[fmi]
    c = api.instantiate("cs")
    assert c is not None, api.seen
    try:
        assert api.me_call(c) == 3
        assert api.last_error() == f"fmi{fmi}SetTime: not a function of a co-simulation instance"
    finally:
        api.free(c)


def test_fmi2_status_queries_it_cannot_answer_are_discard(apis):
    """FMI 2.0: fmi2GetIntegerStatus and the other kinds have no value here: fmi2Discard,
    with the message logged at that status."""
    api = apis["2"]
    c = api.instantiate("cs")
    assert c is not None, api.seen
    try:
        value = ctypes.c_int(7)
        assert api.lib.fmi2GetIntegerStatus(c, 0, ctypes.byref(value)) == 2
        assert api.seen[-1] == (2, "FMI function not supported by this FMU: "
                                   "fmi2GetIntegerStatus") and value.value == 7
    finally:
        api.free(c)
