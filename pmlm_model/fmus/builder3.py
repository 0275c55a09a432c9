"""Build the FMI 3.0 variants of the PMLM FMUs (pythonfmu3): Model Exchange and co-simulation.

``build_fmus3(kind, names, dest)`` writes one FMI 3.0 FMU per model, ``kind`` "me"
(Model Exchange: the plant's continuous states y, y_dot for the host's solver; the
controller, trajectory and disturbance state-free, their outputs algebraic in the
inputs and time) or "cs" (co-simulation, as the FMI 2.0 FMUs).

Same interface tables, same core, same packaging as the FMI 2.0 build
(pmlm_model.fmus.builder, whose pieces this module uses unchanged: the stamped
private copies of the core and the interface tables, the reproducible zip, the
derived token): each FMU carries

- ``resources/_pmlm_core_<stamp>/`` and ``resources/_pmlm_interfaces_<stamp>/``,
- pythonfmu3's runtime as ``resources/_pythonfmu3_<stamp>/``,
- the FMI 3.0 slave plumbing (fmu_src/fmi3_support.py) as ``resources/_pmlm_fmu3_<stamp>.py``,
- its slave module (fmu_src/fmi3_<kind>_<model>.py) as
  ``resources/_pmlm_<kind>_<model>_<stamp>.py``,
- ``binaries/x86_64-linux/<model>.so``: this project's plain-C FMI 3.0 front end
  (pmlm_model/fmus/native/src/pmlm_fmi3.c: finds its Python, fmi3Error with the
  instance usable after a Python exception, startTime reaches the slave, nothing runs
  at process exit); ``binaries/x86_64-windows/<model>.dll``: pythonfmu3's prebuilt DLL,
- ``resources/pmlm_python.txt``: the interpreter that built the FMU (for the native binary).

The modelDescription.xml is written here from the interface table (value reference =
row of the table; units, descriptions, min/max, enumeration types, ModelStructure
with the table's dependencies and, for Model Exchange, the slave's states), not by
pythonfmu3 (whose XML carries a date and a random token). Every FMU must pass
``fmpy.validation.validate_fmu`` with zero problems or the build fails.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import re
import sys
import tempfile
from collections.abc import Iterable
from pathlib import Path
from xml.etree import ElementTree as ET

from ..interfaces import BASE_UNITS, INPUT, INTERFACES, OUTPUT, PARAMETER, REAL, UNIT_DEFINITIONS
from ..interfaces.text import real_text
from . import builder as _b
from . import cache

__all__ = ["FMI3_KINDS", "build_fmus3", "default_dest3", "ensure_fmus3", "source_stamp3"]

#: kind -> model -> slave source in fmu_src/
FMI3_SOURCES: dict[str, dict[str, str]] = {
    "me": {
        "PMLMPlant": "fmi3_me_plant.py",
        "RobustBoundedController": "fmi3_me_controller.py",
        "Trajectory": "fmi3_me_trajectory.py",
        "Disturbance": "fmi3_me_disturbance.py",
    },
    # each co-simulation slave subclasses its Model Exchange slave (bundled with it)
    "cs": {
        "PMLMPlant": "fmi3_cs_plant.py",
        "RobustBoundedController": "fmi3_cs_controller.py",
        "Trajectory": "fmi3_cs_trajectory.py",
        "Disturbance": "fmi3_cs_disturbance.py",
    },
}
FMI3_KINDS = tuple(FMI3_SOURCES)
_SUPPORT3 = "fmi3_support.py"
BUILD_FORMAT3 = "pmlm-fmu3-build 1"
#: The part of pythonfmu3 a slave needs at run time (its builder is not bundled).
_PYTHONFMU3_RUNTIME = (
    "_version.py", "cosimulation.py", "default_experiment.py", "enums.py", "fmi3slave.py",
    "logmsg.py", "modelexchange.py", "unit.py", "variable_types.py", "variables.py",
)
#: FMI 3.0 platform folder -> library suffix of pythonfmu3's prebuilt binaries
_PLATFORMS = {"x86_64-linux": ".so", "x86_64-windows": ".dll"}
_KIND_ELEMENT = {"me": "ModelExchange", "cs": "CoSimulation"}
_LOG_CATEGORIES = (
    ("logStatusWarning", "Log messages with fmi3Warning status."),
    ("logStatusError", "Log messages with fmi3Error status."),
    ("logStatusFatal", "Log messages with fmi3Fatal status."),
    ("logAll", "Log all messages."),
)


def _pythonfmu3_dir() -> Path:
    import pythonfmu3

    return Path(pythonfmu3.__file__).resolve().parent


def _pythonfmu3_version() -> str:
    return (_pythonfmu3_dir() / "_version.py").read_text().split('"')[1]


def _binaries3() -> list[tuple[Path, str, str]]:
    """(file, FMI 3.0 platform folder, suffix) of the FMUs' binaries: pythonfmu3's prebuilt
    ones, x86_64-linux replaced by pmlm_model.fmus.native's pmlm_fmi3.so when it is shipped
    for this pythonfmu3 version (see pmlm_model/fmus/native/README.md)."""
    from .native import wrapper_binaries3

    root = _pythonfmu3_dir() / "resources" / "binaries"
    ours = {(plat, suffix): entry for entry in wrapper_binaries3(_pythonfmu3_version())
            for _, plat, suffix in (entry,)}
    out = []
    for plat, suffix in _PLATFORMS.items():
        if (plat, suffix) in ours:
            out.append(ours[(plat, suffix)])
            continue
        found = sorted((root / plat).glob(f"*{suffix}"))
        if len(found) != 1:
            raise _b.BuildError(f"expected one pythonfmu3 binary in {root / plat}, found "
                                f"{[f.name for f in found]}")
        out.append((found[0], plat, suffix))
    return out


def _input_files3() -> list[tuple[str, Path]]:
    """Every file whose content goes into an FMI 3.0 FMU (label, path), in a fixed order."""
    src = _b._fmu_src_dir()
    files = [(f"core/{p.name}", p) for p in sorted(_b._CORE_DIR.glob("*.py"))]
    files += [(f"interfaces/{p.name}", p) for p in sorted(_b._INTERFACES_DIR.glob("*.py"))]
    slaves = sorted({_SUPPORT3, *(f for k in FMI3_SOURCES.values() for f in k.values())})
    files += [(f"fmu_src/{n}", src / n) for n in slaves]
    pfmu = _pythonfmu3_dir()
    files += [(f"pythonfmu3/{n}", pfmu / n) for n in _PYTHONFMU3_RUNTIME]
    files += [(f"binaries/{plat}/{f.name}", f) for f, plat, _ in _binaries3()]
    files.append(("fmus/builder3.py", Path(__file__).resolve()))
    return files


def source_stamp3() -> str:
    """SHA-256 (hex) of every FMI 3.0 build input."""
    h = hashlib.sha256(BUILD_FORMAT3.encode())
    for label, path in _input_files3():
        data = path.read_bytes()
        h.update(f"\0{label}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()


def default_dest3(kind: str) -> Path:
    """The per-user cache folder of the current FMI 3.0 sources of one kind."""
    from .cache import cache_dir

    return cache_dir(source_stamp3()) / "fmi3" / kind


def token(digest: str, kind: str, name: str) -> str:
    """The instantiationToken: derived from the sources, the kind and the model."""
    return _b._guid(digest, f"fmi3:{kind}:{name}")


# -- bundling --------------------------------------------------------------------


def _module3(kind: str, name: str, stamp: str) -> str:
    return f"_pmlm_{kind}_{_b._snake(name)}_{stamp}"


def _rewrite3(text: str, stamp: str, origin: str) -> str:
    me = {Path(f).stem: _module3("me", n, stamp) for n, f in FMI3_SOURCES["me"].items()}
    text = re.sub(r"^(\s*)from (fmi3_me_\w+) import",
                  lambda m: f"{m.group(1)}from {me.get(m.group(2), m.group(2))} import", text,
                  flags=re.M)
    text = re.sub(r"^(\s*)from pythonfmu3\.", rf"\1from _pythonfmu3_{stamp}.", text, flags=re.M)
    text = re.sub(r"^(\s*)from fmi3_support import", rf"\1from _pmlm_fmu3_{stamp} import",
                  text, flags=re.M)
    bad = re.search(r"^\s*(from|import)\s+(pythonfmu3|fmi3_\w+)\b", text, re.M)
    if bad:
        raise _b.BuildError(f"{origin}: unsupported import {bad.group(0).strip()!r}")
    return _b._rewrite(text, stamp, origin)


def _resources3(stamp: str, kind: str, name: str) -> tuple[dict[str, bytes], str]:
    """The resources/ files of one FMI 3.0 FMU (relative path -> bytes) and its module."""
    files: dict[str, bytes] = {}
    for p in sorted(_b._CORE_DIR.glob("*.py")):
        files[f"_pmlm_core_{stamp}/{p.name}"] = p.read_bytes()
    for p in sorted(_b._INTERFACES_DIR.glob("*.py")):
        text = _b._rewrite_interface(p.read_text(encoding="utf-8"), stamp, str(p))
        files[f"_pmlm_interfaces_{stamp}/{p.name}"] = text.encode("utf-8")
    files[f"_pythonfmu3_{stamp}/__init__.py"] = (
        f'"""Private copy of the pythonfmu3 {_pythonfmu3_version()} runtime (bundled by '
        'pmlm_model.fmus.builder3)."""\n').encode()
    for n in _PYTHONFMU3_RUNTIME:
        files[f"_pythonfmu3_{stamp}/{n}"] = (_pythonfmu3_dir() / n).read_bytes()
    src = _b._fmu_src_dir()
    support = _rewrite3((src / _SUPPORT3).read_text(encoding="utf-8"), stamp, _SUPPORT3)
    support, n = re.subn(r'^BUILD_STAMP = "unbundled"$', f'BUILD_STAMP = "{stamp}"', support,
                         flags=re.M)
    if n != 1:
        raise _b.BuildError(f'{_SUPPORT3} must define BUILD_STAMP = "unbundled"')
    files[f"_pmlm_fmu3_{stamp}.py"] = support.encode("utf-8")
    kinds = ("me", kind) if kind != "me" else ("me",)  # a cs slave subclasses the me one
    for k in kinds:
        source = FMI3_SOURCES[k][name]
        slave = _rewrite3((src / source).read_text(encoding="utf-8"), stamp, source)
        if not re.search(rf"^class {name}\([^)]*\bFmi3SlaveBase\b[^)]*\):", slave, re.M):
            raise _b.BuildError(f"{source} must define 'class {name}(..., Fmi3SlaveBase, ...):'")
        files[f"{_module3(k, name, stamp)}.py"] = slave.encode("utf-8")
    module = _module3(kind, name, stamp)
    files["slavemodule.txt"] = module.encode()
    from .native import HINT_FILE, python_hint

    files[HINT_FILE] = python_hint()  # where the native binary may find a Python
    return files, module


def _slave_class_info(files: dict[str, bytes], module: str, name: str, stamp: str) -> dict:
    """Import the bundled slave (as the FMU will), instantiate it once, read its states."""
    prefixes = (f"_pmlm_core_{stamp}", f"_pmlm_interfaces_{stamp}", f"_pythonfmu3_{stamp}",
                f"_pmlm_fmu3_{stamp}", module, _module3("me", name, stamp))
    with tempfile.TemporaryDirectory(prefix="pmlm_fmu3_", dir=cache.private_tmpdir()) as tmp:
        for rel, data in files.items():
            p = Path(tmp, rel)
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(data)
        before = set(sys.modules)
        sys.path.insert(0, tmp)
        try:
            importlib.invalidate_caches()
            cls = getattr(importlib.import_module(module), name)
            inst = cls(instance_name="pmlm_build", resources=tmp)
            info = {"states": tuple(cls.STATES), "state_depends": dict(cls.STATE_DEPENDS),
                    "table": inst.VARIABLES}
        finally:
            sys.path.remove(tmp)
            for key in [k for k in sys.modules if k.startswith(prefixes) and k not in before]:
                del sys.modules[key]
            importlib.invalidate_caches()
    return info


# -- modelDescription.xml ----------------------------------------------------------


def _xml_type(v) -> str:
    if v.enumeration is not None:
        return "Enumeration"
    return {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}[
        v.type]


def _start_text(v) -> str:
    if v.type == REAL:
        return real_text(float(v.start))
    if v.type == "Boolean":
        return "true" if v.start else "false"
    return str(int(v.start)) if v.type == "Integer" else str(v.start)


def model_description3(kind: str, name: str, tok: str, info: dict) -> bytes:
    """The FMI 3.0 modelDescription.xml of one FMU, from its interface table."""
    iface = INTERFACES[name]
    table = iface.VARIABLES
    if info["table"] != table:
        raise _b.BuildError(f"{name}: the slave's variables are not the interface table")
    vr = {v.name: i for i, v in enumerate(table)}
    states = info["states"] if kind == "me" else ()  # co-simulation: no states declared
    derivative_of = {der: state for state, der in states}
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": name, "description": iface.DESCRIPTION,
        "instantiationToken": tok,
        "generationTool": f"PythonFMU3 {_pythonfmu3_version()} + {_b.GENERATION_TOOL_TAG}3",
        "author": "pmlm_model", "license": "MIT", "variableNamingConvention": "flat"})
    attrs = {"modelIdentifier": name, "needsExecutionTool": "true",
             "canGetAndSetFMUState": "true", "canSerializeFMUState": "true"}
    if kind == "me":
        attrs["needsCompletedIntegratorStep"] = "false"
    else:
        attrs["canHandleVariableCommunicationStepSize"] = "true"
    ET.SubElement(root, _KIND_ELEMENT[kind], attrs)
    used = sorted({"s", *(v.unit for v in table if v.unit is not None)})
    if used:
        units = ET.SubElement(root, "UnitDefinitions")
        for u in used:
            if u not in UNIT_DEFINITIONS:
                raise _b.BuildError(f"{name}: unit {u!r} is not in interfaces.UNIT_DEFINITIONS")
            unit = ET.SubElement(units, "Unit", {"name": u})
            ET.SubElement(unit, "BaseUnit", {k: str(UNIT_DEFINITIONS[u][k]) for k in BASE_UNITS
                                            if k in UNIT_DEFINITIONS[u]})
    enums = sorted({v.enumeration for v in table if v.enumeration is not None})
    if enums:
        types = ET.SubElement(root, "TypeDefinitions")
        for type_name, items in enums:
            et = ET.SubElement(types, "EnumerationType", {"name": type_name})
            for value, (item, text) in enumerate(items):
                ET.SubElement(et, "Item", {"name": item, "value": str(value),
                                           "description": text})
    cats = ET.SubElement(root, "LogCategories")
    for cat, text in _LOG_CATEGORIES:
        ET.SubElement(cats, "Category", {"name": cat, "description": text})
    start, stop, step = iface.DEFAULT_EXPERIMENT
    ET.SubElement(root, "DefaultExperiment", {"startTime": real_text(start),
                                              "stopTime": real_text(stop),
                                              "stepSize": real_text(step)})
    mv = ET.SubElement(root, "ModelVariables")
    for i, v in enumerate(table):
        a = {"name": v.name, "valueReference": str(i), "description": v.description}
        if v.causality == PARAMETER:
            a.update(causality="parameter", variability="fixed")
        elif v.causality == INPUT:
            a.update(causality="input",
                     variability="continuous" if v.type == REAL else "discrete")
        else:
            a.update(causality="output",
                     variability="continuous" if v.type == REAL else "discrete")
        if v.enumeration is not None:
            a["declaredType"] = v.enumeration[0]
        if v.unit is not None:
            a["unit"] = v.unit
        if v.min is not None:
            a["min"] = real_text(v.min) if v.type == REAL else str(int(v.min))
        if v.max is not None:
            a["max"] = real_text(v.max) if v.type == REAL else str(int(v.max))
        if v.causality == OUTPUT and v.name in derivative_of:
            a["derivative"] = str(vr[derivative_of[v.name]])
        if v.causality != OUTPUT and v.type != "String":
            a["start"] = _start_text(v)
        el = ET.SubElement(mv, _xml_type(v), a)
        if v.causality != OUTPUT and v.type == "String":
            ET.SubElement(el, "Start", {"value": str(v.start)})
    ET.SubElement(mv, "Float64", {"name": "time", "valueReference": str(len(table)),
                                  "causality": "independent", "variability": "continuous",
                                  "unit": "s", "description": "Simulation time"})
    ms = ET.SubElement(root, "ModelStructure")
    state_names = [s for s, _ in states]
    outputs = [v for v in table if v.causality == OUTPUT]

    def deps(v) -> str:
        on = set(v.depends)
        on.update(info["state_depends"].get(v.name, state_names))
        return " ".join(str(vr[n]) for n in sorted(on, key=vr.get))

    for v in outputs:
        ET.SubElement(ms, "Output", {"valueReference": str(vr[v.name]), "dependencies": deps(v)})
    for _, der in states:
        ET.SubElement(ms, "ContinuousStateDerivative",
                      {"valueReference": str(vr[der]), "dependencies": deps(table[vr[der]])})
    for v in outputs:  # every output (and so every state and derivative) is calculated
        ET.SubElement(ms, "InitialUnknown", {"valueReference": str(vr[v.name])})
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _build_one3(kind: str, name: str, digest: str, dest: Path) -> Path:
    stamp = digest[:12]
    resources, module = _resources3(stamp, kind, name)
    info = _slave_class_info(resources, module, name, stamp)
    files = {f"resources/{k}": v for k, v in resources.items()}
    files["modelDescription.xml"] = model_description3(kind, name, token(digest, kind, name),
                                                       info)
    for f, plat, suffix in _binaries3():
        files[f"binaries/{plat}/{name}{suffix}"] = f.read_bytes()
    data = _b._zip_bytes(files)

    from fmpy.validation import validate_fmu

    path = dest / f"{name}.fmu"
    tmp = dest / f".{name}.fmu.{os.getpid()}.tmp"
    tmp.unlink(missing_ok=True)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
                 | getattr(os, "O_BINARY", 0), 0o644)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        problems = validate_fmu(str(tmp))
        if problems:
            raise _b.BuildError(f"{name}.fmu (FMI 3.0 {kind}) fails fmpy validation:\n  "
                                + "\n  ".join(problems))
        cache.record(path, data)  # its SHA-256 if in the cache, before it is in place
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _check3(kind: str, names: Iterable[str] | None) -> list[str]:
    if kind not in FMI3_SOURCES:
        raise ValueError(f"unknown FMI 3.0 kind {kind!r}; known: {', '.join(FMI3_KINDS)}")
    known = FMI3_SOURCES[kind]
    if not names:
        return list(known)
    bad = [n for n in names if n not in known]
    if bad:
        raise ValueError(f"unknown FMU {bad[0]!r}; known: {', '.join(known)}")
    return list(names)


def build_fmus3(kind: str, names: list[str] | None = None,
                dest: str | Path | None = None) -> list[Path]:
    """Build the named FMI 3.0 FMUs of ``kind`` ("me" or "cs"; default: all four) into
    ``dest`` (default: the user cache). Same sources, byte-identical files."""
    names = _check3(kind, names)
    if dest is not None:
        for n in names:
            _b._refuse_foreign(Path(dest) / f"{n}.fmu")
        dest = Path(dest)
    else:
        dest = default_dest3(kind)
    cache.trusted_dir(dest)  # the cache: made private, refused if others could write there
    dest.mkdir(parents=True, exist_ok=True)
    digest = source_stamp3()
    return [_build_one3(kind, n, digest, dest) for n in names]


_TOKEN_RE = re.compile(rb'\sinstantiationToken="([^"]*)"')


def ensure_fmus3(kind: str, dest: str | Path | None = None) -> dict[str, Path]:
    """All FMI 3.0 FMUs of ``kind`` in ``dest`` (default: the cache), building missing or
    stale ones (stale: another instantiationToken than the current sources give)."""
    import zipfile

    names = _check3(kind, None)
    digest = source_stamp3()
    dest = cache.trusted_dir(Path(dest) if dest is not None else default_dest3(kind))
    out, stale = {}, []
    for n in names:
        path = out[n] = dest / f"{n}.fmu"
        try:
            with zipfile.ZipFile(path) as zf:
                m = _TOKEN_RE.search(zf.read("modelDescription.xml")[:3000])
        except (OSError, KeyError, zipfile.BadZipFile):
            m = None
        if m is None or m.group(1).decode() != token(digest, kind, n) or cache.verified(path):
            stale.append(n)
    if stale:
        build_fmus3(kind, stale, dest)
    return out
