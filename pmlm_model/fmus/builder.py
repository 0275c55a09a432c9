"""Build the PMLM FMUs from ``fmu_src/`` reproducibly, and document their variables.

The FMI standard and the interface type are data: ``build_fmus(names, dest, fmi="2.0"
| "3.0", interface="cs" | "me")`` writes one FMU per model, ``ensure_fmus(dest, fmi=...,
interface=...)`` rebuilds only what is missing or out of date (it compares the GUID /
instantiationToken stored in each FMU, derived from the content of every input, the
standard, the interface and the model, so an up-to-date check costs one hash of the
sources and one small zip read). The defaults, FMI 2.0 co-simulation, are the FMUs the
master runs.

Packaging: the FMU's binary (pythonfmu's, pythonfmu3's or pmlm_model.fmus.native's)
puts ``resources/`` first on sys.path and imports the slave module that
``resources/slavemodule.txt`` names. So each FMU carries

- the pure core as ``resources/_pmlm_core_<stamp>/`` (a copy of pmlm_model/core),
- the interface tables as ``resources/_pmlm_interfaces_<stamp>/`` (a copy of
  pmlm_model/interfaces, its ``from ..core import`` pointed at the private core),
- the FMI library's runtime as ``resources/_pythonfmu_<stamp>/`` (FMI 2.0) or
  ``resources/_pythonfmu3_<stamp>/`` (FMI 3.0),
- fmu_src/model.py, the model's file (plant.py, ...) and the standard's adapter
  (fmi2.py or fmi3.py) as ``resources/_pmlm_fmu_<file>_<stamp>.py``,
- its slave module ``resources/_pmlm_<name>_<interface>_<stamp>.py``, two lines written
  here: the model over the adapter (``slave_base``) and the class named as the FMU,

where ``<stamp>`` is a hash of all the build inputs of that standard: the FMUs of one
build share identical private modules, FMUs from different sources never do, and no FMU
ever imports the host's ``pmlm_model``, ``pythonfmu`` or ``pythonfmu3``.

The FMU is assembled here (not by ``pythonfmu build``) so that it is
byte-reproducible: a deterministic GUID, no generation date, sorted zip
members with fixed timestamps. The FMI 2.0 modelDescription.xml comes from pythonfmu's
``Fmi2Slave.to_xml()`` and is then completed from the interface table
(pmlm_model.interfaces: units, descriptions, min/max, ModelStructure
dependencies, InitialUnknowns, DefaultExperiment, FMU-state capabilities; Model
Exchange: the states' derivatives); the FMI 3.0 one is written from the table
(``fmi3_model_description``). Every FMU must pass ``fmpy.validation.validate_fmu`` with
zero problems or the build fails. The variable tables of docs/fmus.md are generated
from the same tables.
"""

from __future__ import annotations

import hashlib
import importlib
import io
import os
import re
import sys
import tempfile
import uuid
import zipfile
from collections.abc import Iterable
from pathlib import Path
from typing import NamedTuple
from xml.etree import ElementTree as ET

from ..interfaces import BASE_UNITS, INPUT, INTERFACES, OUTPUT, PARAMETER, REAL, UNIT_DEFINITIONS
from ..interfaces.text import bound_text, equations, real_text, start_text
from . import cache

__all__ = [
    "FMI_VERSIONS",
    "FMU_NAMES",
    "INTERFACE_TYPES",
    "BuildError",
    "build_fmus",
    "default_dest",
    "docs_markdown",
    "ensure_fmus",
    "is_compiled",
    "source_stamp",
    "update_docs",
    "variable_table_markdown",
]

#: Each FMU: its model's file in fmu_src/ and the model class there.
MODELS = {
    "PMLMPlant": ("plant.py", "Plant"),
    "RobustBoundedController": ("controller.py", "Controller"),
    "Trajectory": ("trajectory.py", "Trajectory"),
    "Disturbance": ("disturbance.py", "Disturbance"),
}
FMU_NAMES = tuple(MODELS)
if FMU_NAMES != tuple(INTERFACES):  # pragma: no cover - a packaging mistake
    raise ImportError(f"builder.MODELS {FMU_NAMES} != interfaces {tuple(INTERFACES)}")
#: What every model imports (fmu_src/model.py).
_MODEL_BASE = "model.py"
#: The FMI interface types: "cs" co-simulation, "me" Model Exchange.
INTERFACE_TYPES = ("cs", "me")
_INTERFACE_ELEMENT = {"cs": "CoSimulation", "me": "ModelExchange"}


class _Standard(NamedTuple):
    """What differs between the FMI standards in a build (everything else is shared)."""

    adapter: str  #: the adapter in fmu_src/
    base: str  #: the name of the adapter class a slave module's class derives from
    runtime: str  #: the FMI library's package (bundled privately)
    runtime_files: tuple[str, ...]  #: the part of it a slave needs at run time
    build_format: str  #: bump when the packaging changes in a way the hashed files do not show
    token_attr: str  #: the modelDescription attribute of the GUID / instantiationToken


STANDARDS = {
    "2.0": _Standard("fmi2.py", "Fmi2Slave", "pythonfmu",
                     ("_version.py", "default_experiment.py", "enums.py", "fmi2slave.py",
                      "logmsg.py", "variables.py"),
                     "pmlm-fmu-build 2", "guid"),
    "3.0": _Standard("fmi3.py", "Fmi3SlaveBase", "pythonfmu3",
                     ("_version.py", "cosimulation.py", "default_experiment.py", "enums.py",
                      "fmi3slave.py", "logmsg.py", "modelexchange.py", "unit.py",
                      "variable_types.py", "variables.py"),
                     "pmlm-fmu3-build 2", "instantiationToken"),
}
FMI_VERSIONS = tuple(STANDARDS)
#: FMI 3.0 platform folder -> library suffix of pythonfmu3's prebuilt binaries
_FMI3_PLATFORMS = {"x86_64-linux": ".so", "x86_64-windows": ".dll"}
_LOG_CATEGORIES3 = (
    ("logStatusWarning", "Log messages with fmi3Warning status."),
    ("logStatusError", "Log messages with fmi3Error status."),
    ("logStatusFatal", "Log messages with fmi3Fatal status."),
    ("logAll", "Log all messages."),
)

_PACKAGE_DIR = Path(__file__).resolve().parents[1]  # pmlm_model/
_REPO_ROOT = _PACKAGE_DIR.parent
_CORE_DIR = _PACKAGE_DIR / "core"
_INTERFACES_DIR = _PACKAGE_DIR / "interfaces"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_DOC_BEGIN = "<!-- BEGIN GENERATED VARIABLE TABLES (pmlm_model.fmus.builder.update_docs) -->"
_DOC_END = "<!-- END GENERATED VARIABLE TABLES -->"


class BuildError(RuntimeError):
    """An FMU could not be built or failed validation."""


class ForeignFmuError(BuildError):
    """A file in the way of an FMU to build is not one this builder wrote: never replaced."""


#: The generationTool of every FMU this builder writes (how a file is recognised as ours).
GENERATION_TOOL_TAG = "pmlm_model.fmus.builder"
_TOOL_RE = re.compile(rb'\sgenerationTool="([^"]*)"')


def generated_by(path: Path, tag: str = GENERATION_TOOL_TAG) -> bool:
    """``path`` is a regular file, a zip whose modelDescription.xml's generationTool names
    ``tag`` (this builder by default)."""
    if path.is_symlink() or not path.is_file():
        return False
    try:
        with zipfile.ZipFile(path) as zf:
            head = zf.read("modelDescription.xml")[:4000]
    except (OSError, KeyError, EOFError, zipfile.BadZipFile, ValueError):
        return False
    m = _TOOL_RE.search(head)
    return bool(m) and tag.encode() in m.group(1)


#: The member only a compiled FMU (pmlm_model.fmus.compiled) carries.
_COMPILED_MARK = "sources/cosimulation.c"


def is_compiled(path: Path) -> bool:
    """``path`` is a compiled FMU of this builder (``pmlm build --native``: it carries
    sources/cosimulation.c and no Python)."""
    try:
        with zipfile.ZipFile(path) as zf:
            return _COMPILED_MARK in zf.namelist() and generated_by(path)
    except (OSError, zipfile.BadZipFile):
        return False


def _refuse_foreign(path: Path) -> None:
    """ForeignFmuError if ``path`` exists and is not an FMU this builder wrote."""
    if (path.exists() or path.is_symlink()) and not generated_by(path):
        raise ForeignFmuError(
            f"{path} is not an FMU built by pmlm-model (no generationTool "
            f"{GENERATION_TOOL_TAG!r} in a readable modelDescription.xml, or a symlink); it is "
            "never rebuilt over: move it away or choose another folder")


def _check_variant(fmi: str, interface: str) -> _Standard:
    """The standard's build data; ValueError naming what is expected for another one."""
    if fmi not in STANDARDS:
        raise ValueError(f"unknown FMI version {fmi!r}; known: {', '.join(FMI_VERSIONS)}")
    if interface not in INTERFACE_TYPES:
        raise ValueError(f"unknown FMI interface {interface!r}; known: "
                         f"{', '.join(INTERFACE_TYPES)}")
    return STANDARDS[fmi]


# -- inputs and stamps -----------------------------------------------------------


def _fmu_src_dir() -> Path:
    """fmu_src/: bundled in the package (a wheel) or next to it (a checkout)."""
    from ..bundled import fmu_src_dir

    src = fmu_src_dir()
    if src is None or not (src / _MODEL_BASE).is_file():
        raise BuildError(f"the FMU sources (fmu_src/{_MODEL_BASE}) are not in {_PACKAGE_DIR} "
                         f"(_fmu_src/) nor in the checkout {_REPO_ROOT} (fmu_src/)")
    return src


def _variant_folder(fmi: str, interface: str) -> str:
    """The subfolder of a cache folder that holds one variant ("" for FMI 2.0 cs)."""
    return "" if (fmi, interface) == ("2.0", "cs") else f"fmi{fmi[0]}/{interface}"


def default_dest(fmi: str = "2.0", interface: str = "cs") -> Path:
    """The per-user cache folder of the current sources of one variant
    (pmlm_model.fmus.cache; FMI 2.0 co-simulation at its top, the others in
    ``fmi<major>/<interface>/``)."""
    from .cache import cache_dir

    _check_variant(fmi, interface)
    return cache_dir(source_stamp(fmi)) / _variant_folder(fmi, interface)


def _runtime_dir(fmi: str) -> Path:
    """The installed FMI library of the standard (pythonfmu or pythonfmu3)."""
    package = STANDARDS[fmi].runtime
    try:
        mod = importlib.import_module(package)
    except ImportError as exc:
        raise BuildError(f"FMI {fmi} FMUs need {package} (pip install "
                         f"'pmlm-model[fmi3]'): {exc}") from None
    return Path(mod.__file__).resolve().parent


def _runtime_version(fmi: str) -> str:
    return (_runtime_dir(fmi) / "_version.py").read_text(encoding="utf-8").split('"')[1]


def _binaries(fmi: str = "2.0") -> list[tuple[Path, str, str]]:
    """(file, platform folder, suffix) of the FMUs' binaries: the FMI library's prebuilt
    ones, each replaced by the binary of pmlm_model.fmus.native where there is one for
    this library version (linux: finds Python by itself, any resource URI, glibc
    2.17, errors always logged; see pmlm_model/fmus/native/README.md)."""
    from .native import wrapper_binaries

    root = _runtime_dir(fmi) / "resources" / "binaries"
    ours = {(plat, suffix): entry
            for entry in wrapper_binaries(_runtime_version(fmi), fmi)
            for _, plat, suffix in (entry,)}
    if fmi == "2.0":
        found = [(f, f.parent.relative_to(root).as_posix(), f.suffix)
                 for f in sorted(root.rglob("*"))
                 if f.is_file() and f.suffix in (".so", ".dll", ".dylib")]
        if not found:
            raise BuildError(f"no pythonfmu binaries found under {root}")
        return [ours.get((plat, suffix), (f, plat, suffix)) for f, plat, suffix in found]
    out = []
    for plat, suffix in _FMI3_PLATFORMS.items():
        if (plat, suffix) in ours:
            out.append(ours[(plat, suffix)])
            continue
        found3 = sorted((root / plat).glob(f"*{suffix}"))
        if len(found3) != 1:
            raise BuildError(f"expected one pythonfmu3 binary in {root / plat}, found "
                             f"{[f.name for f in found3]}")
        out.append((found3[0], plat, suffix))
    return out


def _fmu_binaries(fmi: str, interface: str) -> list[tuple[Path, str, str]]:
    """The binaries an FMU of one variant carries: ``_binaries``, but for FMI 2.0 Model
    Exchange only pmlm_model.fmus.native's (pythonfmu's own binaries are co-simulation
    only)."""
    found = _binaries(fmi)
    if (fmi, interface) != ("2.0", "me"):
        return found
    from .native import wrapper_binaries

    ours = {plat for _, plat, _ in wrapper_binaries(_runtime_version(fmi), fmi)}
    return [b for b in found if b[1] in ours]


def _fmu_src_files(fmi: str) -> list[str]:
    """The fmu_src/ files an FMU of the standard carries (model.py, the models, the
    adapter)."""
    return sorted({_MODEL_BASE, STANDARDS[fmi].adapter, *(f for f, _ in MODELS.values())})


def _input_files(fmi: str = "2.0") -> list[tuple[str, Path]]:
    """Every file whose content goes into an FMU of the standard (label, path), in a
    fixed order."""
    std = STANDARDS[fmi]
    src = _fmu_src_dir()
    files = [(f"core/{p.name}", p) for p in sorted(_CORE_DIR.glob("*.py"))]
    files += [(f"interfaces/{p.name}", p) for p in sorted(_INTERFACES_DIR.glob("*.py"))]
    files += [(f"fmu_src/{n}", src / n) for n in _fmu_src_files(fmi)]
    runtime = _runtime_dir(fmi)
    files += [(f"{std.runtime}/{n}", runtime / n) for n in std.runtime_files]
    files += [(f"binaries/{plat}/{f.name}", f) for f, plat, _ in _binaries(fmi)]
    here = Path(__file__).resolve().parent
    files.append(("fmus/builder.py", here / "builder.py"))
    files.append(("fmus/docs.py", here / "docs.py"))
    return files


def source_stamp(fmi: str = "2.0") -> str:
    """SHA-256 (hex) of every build input of the standard's FMUs (both interfaces); its
    first 12 digits name the private modules (hashed once per process while no input
    file changes: same size, modification time and inode)."""
    _check_variant(fmi, "cs")
    files = _input_files(fmi)
    key = [fmi]
    for label, path in files:
        st = path.stat()
        key.append((label, str(path), st.st_size, st.st_mtime_ns, st.st_ino))
    key_t = tuple(key)
    digest = _STAMPS.get(key_t)
    if digest is None:
        h = hashlib.sha256(STANDARDS[fmi].build_format.encode())
        for label, path in files:
            data = path.read_bytes()
            h.update(f"\0{label}\0{len(data)}\0".encode())
            h.update(data)
        digest = _STAMPS[key_t] = h.hexdigest()
    return digest


#: source_stamp's digests by the standard and the inputs' (label, path, size, mtime, inode).
_STAMPS: dict[tuple, str] = {}


def _guid(digest: str, name: str) -> str:
    h = hashlib.sha256(f"{digest}:{name}".encode()).hexdigest()
    return "{" + str(uuid.UUID(hex=h[:32])) + "}"


def fmu_guid(digest: str, name: str, fmi: str = "2.0", interface: str = "cs") -> str:
    """The GUID (FMI 2.0) or instantiationToken (FMI 3.0) of one FMU of these sources."""
    if (fmi, interface) == ("2.0", "cs"):
        return _guid(digest, name)
    return _guid(digest, f"fmi{fmi[0]}:{interface}:{name}")


def _snake(name: str) -> str:
    return re.sub(r"(?<=[a-z])(?=[A-Z])", "_", name).lower()


# -- bundling ----------------------------------------------------------------------

#: The fmu_src/ modules a bundled file may import by their plain names.
_FMU_MODULES = ("model", "fmi2", "fmi3", *(Path(f).stem for f, _ in MODELS.values()))
_FORBIDDEN_IMPORT = re.compile(
    rf"^\s*(from|import)\s+(pmlm_model|pythonfmu3?|{'|'.join(_FMU_MODULES)})\b", re.M)
_PARENT_IMPORT = re.compile(r"^\s*from\s+\.\.", re.M)


def _fmu_module(stem: str, stamp: str) -> str:
    """The private name of fmu_src/<stem>.py in an FMU."""
    return f"_pmlm_fmu_{stem}_{stamp}"


def _slave_module_name(name: str, interface: str, stamp: str) -> str:
    return f"_pmlm_{_snake(name)}_{interface}_{stamp}"


def _rewrite(text: str, stamp: str, origin: str) -> str:
    """Point the imports of an fmu_src/ file at the private, stamped copies."""
    text = re.sub(
        r"^(\s*)from pmlm_model import core\s*$",
        rf"\1import _pmlm_core_{stamp} as core",
        text,
        flags=re.M,
    )
    text = re.sub(r"^(\s*)from pmlm_model\.interfaces(\.\w+)? import",
                  rf"\1from _pmlm_interfaces_{stamp}\2 import", text, flags=re.M)
    text = re.sub(r"^(\s*)from (pythonfmu3?)\.", rf"\1from _\2_{stamp}.", text, flags=re.M)
    text = re.sub(rf"^(\s*)from ({'|'.join(_FMU_MODULES)}) import",
                  lambda m: f"{m.group(1)}from {_fmu_module(m.group(2), stamp)} import", text,
                  flags=re.M)
    bad = _FORBIDDEN_IMPORT.search(text)
    if bad:
        raise BuildError(f"{origin}: unsupported import {bad.group(0).strip()!r}; use "
                         "'from pmlm_model import core', 'from pmlm_model.interfaces... import', "
                         "'from pythonfmu.<module> import ...' (pythonfmu3 likewise) or 'from "
                         "<fmu_src module> import ...'")
    return text


def _rewrite_interface(text: str, stamp: str, origin: str) -> str:
    """Point an interface module's ``from ..core import`` at the private core."""
    text = re.sub(r"^(\s*)from \.\.core(\.\w+)? import", rf"\1from _pmlm_core_{stamp}\2 import",
                  text, flags=re.M)
    bad = _FORBIDDEN_IMPORT.search(text) or _PARENT_IMPORT.search(text)
    if bad:
        raise BuildError(f"{origin}: unsupported import {bad.group(0).strip()!r}; the interfaces "
                         "use relative imports and 'from ..core import ...' only")
    return text


def slave_module_text(name: str, fmi: str, interface: str, stamp: str) -> str:
    """The slave module of one FMU: its model over the standard's adapter, nothing else
    (the ``class <name>(<adapter class>):`` line is what pythonfmu's binary looks for)."""
    std = STANDARDS[fmi]
    model_file, model_class = MODELS[name]
    adapter = _fmu_module(Path(std.adapter).stem, stamp)
    return (f'"""{name}, FMI {fmi} {_INTERFACE_ELEMENT[interface]}: the model of fmu_src/'
            f'{model_file} over fmu_src/{std.adapter} (written by {GENERATION_TOOL_TAG})."""\n'
            f"\nfrom {adapter} import slave_base\n"
            f"from {_fmu_module(Path(model_file).stem, stamp)} import {model_class}\n"
            f'\n{std.base} = slave_base({model_class}, "{interface}")\n'
            f"\n\nclass {name}({std.base}):\n    pass\n" + (_PINS if fmi == "2.0" else ""))


#: pythonfmu 0.7.0's own binary (win64) releases the slave module's namespace once per
#: instance it creates, a reference it does not own (a module whose functions refer to
#: their globals survives as many instances as it has functions): the slave module
#: holds references enough for a process's life.
_PINS = ("\n\n#: pythonfmu 0.7.0's binary releases this namespace once per instance it "
         "creates\n_PINS = [globals()] * 100_000\n")


def _resources(stamp: str, name: str, fmi: str = "2.0",
               interface: str = "cs") -> tuple[dict[str, bytes], str]:
    """The resources/ files of one FMU (relative path -> bytes) and its slave module name."""
    std = STANDARDS[fmi]
    files: dict[str, bytes] = {}
    for p in sorted(_CORE_DIR.glob("*.py")):
        text = p.read_text(encoding="utf-8")
        if _FORBIDDEN_IMPORT.search(text):
            raise BuildError(f"{p}: the core must use relative imports only")
        files[f"_pmlm_core_{stamp}/{p.name}"] = text.encode("utf-8")
    for p in sorted(_INTERFACES_DIR.glob("*.py")):
        text = _rewrite_interface(p.read_text(encoding="utf-8"), stamp, str(p))
        files[f"_pmlm_interfaces_{stamp}/{p.name}"] = text.encode("utf-8")
    runtime = _runtime_dir(fmi)
    files[f"_{std.runtime}_{stamp}/__init__.py"] = (
        f'"""Private copy of the {std.runtime} {_runtime_version(fmi)} runtime (bundled by '
        'pmlm_model.fmus.builder)."""\n'
    ).encode()
    for n in std.runtime_files:
        files[f"_{std.runtime}_{stamp}/{n}"] = (runtime / n).read_bytes()
    src = _fmu_src_dir()
    for n in (_MODEL_BASE, std.adapter, MODELS[name][0]):
        text = _rewrite((src / n).read_text(encoding="utf-8"), stamp, n)
        if n == std.adapter:
            text, count = re.subn(r'^BUILD_STAMP = "unbundled"$', f'BUILD_STAMP = "{stamp}"',
                                  text, flags=re.M)
            if count != 1:
                raise BuildError(f'{n} must define BUILD_STAMP = "unbundled" (set by the build)')
        files[f"{_fmu_module(Path(n).stem, stamp)}.py"] = text.encode("utf-8")
    module = _slave_module_name(name, interface, stamp)
    files[f"{module}.py"] = slave_module_text(name, fmi, interface, stamp).encode("utf-8")
    files["slavemodule.txt"] = module.encode()
    from .native import HINT_FILE, python_hint

    files[HINT_FILE] = python_hint()  # where the native binary may find a Python
    return files, module


def _slave_info(files: dict[str, bytes], module: str, name: str, stamp: str, fmi: str):
    """Import the bundled slave (as the FMU will), instantiate it once: its class and
    the instance (pythonfmu's modelDescription for FMI 2.0 comes from it)."""
    runtime = STANDARDS[fmi].runtime
    prefixes = (f"_pmlm_core_{stamp}", f"_pmlm_interfaces_{stamp}", f"_{runtime}_{stamp}",
                *(_fmu_module(Path(n).stem, stamp) for n in _fmu_src_files(fmi)), module)
    with tempfile.TemporaryDirectory(prefix="pmlm_fmu_", dir=cache.private_tmpdir()) as tmp:
        try:
            for rel, data in files.items():
                p = Path(tmp, rel)
                p.parent.mkdir(parents=True, exist_ok=True)
                p.write_bytes(data)
        except OSError as exc:
            raise BuildError(f"cannot write the build's temporary files in {tmp}: "
                             f"{exc.strerror or exc} (free space there, or set TMPDIR to "
                             "a writable folder with room)") from exc
        before = set(sys.modules)
        sys.path.insert(0, tmp)
        try:
            importlib.invalidate_caches()
            mod = importlib.import_module(module)
            cls = getattr(mod, name)
            inst = cls(instance_name="pmlm_build", resources=tmp)
            root = inst.to_xml() if fmi == "2.0" else None
            info = {"states": tuple(cls.STATES), "state_depends": dict(cls.STATE_DEPENDS),
                    "nominals": tuple(cls.NOMINALS),
                    "table": inst.VARIABLES, "xml": root}
        finally:
            sys.path.remove(tmp)
            # drop what this build imported (never modules a loaded FMU is using)
            for key in [k for k in sys.modules if k.startswith(prefixes) and k not in before]:
                del sys.modules[key]
            importlib.invalidate_caches()
    return info


_fmt = real_text


def _complete_xml(root: ET.Element, table, name: str, guid: str, interface: str = "cs",
                  states: tuple = (), state_depends: dict | None = None) -> bytes:
    """Add units, descriptions, bounds, ModelStructure and the FMI options to pythonfmu's
    FMI 2.0 modelDescription; serialise."""
    root.set("guid", guid)
    root.attrib.pop("generationDateAndTime", None)
    root.set("generationTool", f"PythonFMU {_runtime_version('2.0')} + {GENERATION_TOOL_TAG}")
    element = root.find("CoSimulation")
    if interface == "cs":
        element.set("modelIdentifier", name)
        element.set("canGetAndSetFMUstate", "true")
        element.set("canSerializeFMUstate", "true")
        element.set("canHandleVariableCommunicationStepSize", "true")
        for key, value in getattr(INTERFACES[name], "CAPABILITIES", {}).items():
            element.set(key, ("true" if value else "false") if isinstance(value, bool)
                        else str(value))
    else:  # Model Exchange: no communication step, no input or output derivatives
        root.set("numberOfEventIndicators", "0")
        me = ET.Element("ModelExchange", {
            "modelIdentifier": name, "needsExecutionTool": element.get("needsExecutionTool"),
            "completedIntegratorStepNotNeeded": "true",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "true",
            "canSerializeFMUstate": "true"})
        root.insert(list(root).index(element), me)
        root.remove(element)
        element = me

    meta = {v.name: v for v in table}
    variables = root.find("ModelVariables")
    svs = list(variables)
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}
    if set(index) != set(meta):
        raise BuildError(f"{name}: registered variables differ from VARIABLES")
    derivative_of = {der: state for state, der in states}
    used_units = set()
    enums: dict[str, tuple[tuple[str, str], ...]] = {}
    for sv in svs:
        v = meta[sv.get("name")]
        if not v.description:
            raise BuildError(f"{name}.{v.name}: every variable needs a description")
        sv.set("description", v.description)
        typed = sv[0]
        attrs = dict(typed.attrib)
        typed.attrib.clear()
        if v.unit is not None:
            if v.unit not in UNIT_DEFINITIONS:
                raise BuildError(f"{name}.{v.name}: unit {v.unit!r} is not in "
                                 "interfaces.UNIT_DEFINITIONS")
            typed.set("unit", v.unit)
            used_units.add(v.unit)
        if v.min is not None:
            typed.set("min", _fmt(v.min) if typed.tag == "Real" else str(int(v.min)))
        if v.max is not None:
            typed.set("max", _fmt(v.max) if typed.tag == "Real" else str(int(v.max)))
        for k, val in attrs.items():
            typed.set(k, val)
        if v.name in derivative_of:
            typed.set("derivative", str(index[derivative_of[v.name]]))
        if v.enumeration is not None:
            enums[v.enumeration[0]] = v.enumeration[1]
            typed.tag = "Enumeration"
            typed.set("declaredType", v.enumeration[0])

    if used_units:
        units = ET.Element("UnitDefinitions")
        for u in sorted(used_units):
            unit = ET.SubElement(units, "Unit", {"name": u})
            ET.SubElement(unit, "BaseUnit",
                          {k: str(UNIT_DEFINITIONS[u][k]) for k in BASE_UNITS
                           if k in UNIT_DEFINITIONS[u]})
        root.insert(list(root).index(element) + 1, units)

    if enums:
        # pythonfmu 0.7.0 has no Enumeration variable class: the slave registers an Integer
        # (fmi2Get/SetInteger serve both), and the XML declares the Enumeration type here
        types = ET.Element("TypeDefinitions")
        for type_name, items in sorted(enums.items()):
            simple = ET.SubElement(types, "SimpleType", {"name": type_name})
            enum = ET.SubElement(simple, "Enumeration")
            for value, (item, text) in enumerate(items):
                ET.SubElement(enum, "Item", {"name": item, "value": str(value),
                                             "description": text})
        after = root.find("UnitDefinitions")
        anchor = after if after is not None else element
        root.insert(list(root).index(anchor) + 1, types)

    params = [v.name for v in table if v.causality == PARAMETER]
    state_names = [s for s, _ in states]
    depends_on_states = state_depends or {}

    def dependencies(v) -> list[int]:
        on = set(v.depends)
        if states:  # Model Exchange: the states an output or derivative depends on
            on.update(depends_on_states.get(v.name, state_names))
        return sorted(index[d] for d in on)

    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    outputs = [v for v in table if v.causality == OUTPUT]
    if outputs:
        out_node = ET.SubElement(structure, "Outputs")
        for v in sorted(outputs, key=lambda v: index[v.name]):
            ET.SubElement(out_node, "Unknown", {
                "index": str(index[v.name]),
                "dependencies": " ".join(map(str, dependencies(v))),
            })
        if states:
            der_node = ET.SubElement(structure, "Derivatives")
            for _, der in states:
                ET.SubElement(der_node, "Unknown", {
                    "index": str(index[der]),
                    "dependencies": " ".join(map(str, dependencies(meta[der]))),
                })
        init_node = ET.SubElement(structure, "InitialUnknowns")
        for v in sorted(outputs, key=lambda v: index[v.name]):
            init = params if v.init_depends is None else v.init_depends
            ideps = sorted({index[d] for d in (*init, *v.depends)})
            ET.SubElement(init_node, "Unknown", {
                "index": str(index[v.name]),
                "dependencies": " ".join(map(str, ideps)),
            })
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _fmi3_type(v) -> str:
    if v.enumeration is not None:
        return "Enumeration"
    return {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}[
        v.type]


def _fmi3_start_text(v) -> str:
    if v.type == REAL:
        return real_text(float(v.start))
    if v.type == "Boolean":
        return "true" if v.start else "false"
    return str(int(v.start)) if v.type == "Integer" else str(v.start)


def fmi3_model_description(interface: str, name: str, tok: str, info: dict) -> bytes:
    """The FMI 3.0 modelDescription.xml of one FMU, from its interface table."""
    iface = INTERFACES[name]
    table = iface.VARIABLES
    if info["table"] != table:
        raise BuildError(f"{name}: the slave's variables are not the interface table")
    vr = {v.name: i for i, v in enumerate(table)}
    states = info["states"] if interface == "me" else ()  # co-simulation: no states declared
    derivative_of = {der: state for state, der in states}
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": name, "description": iface.DESCRIPTION,
        "instantiationToken": tok,
        "generationTool": f"PythonFMU3 {_runtime_version('3.0')} + {GENERATION_TOOL_TAG}3",
        "author": "pmlm_model", "license": "MIT", "variableNamingConvention": "flat"})
    attrs = {"modelIdentifier": name, "needsExecutionTool": "true",
             "canGetAndSetFMUState": "true", "canSerializeFMUState": "true"}
    if interface == "me":
        attrs["needsCompletedIntegratorStep"] = "false"
    else:
        attrs["canHandleVariableCommunicationStepSize"] = "true"
    ET.SubElement(root, _INTERFACE_ELEMENT[interface], attrs)
    used = sorted({"s", *(v.unit for v in table if v.unit is not None)})
    units = ET.SubElement(root, "UnitDefinitions")
    for u in used:
        if u not in UNIT_DEFINITIONS:
            raise BuildError(f"{name}: unit {u!r} is not in interfaces.UNIT_DEFINITIONS")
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
    for cat, text in _LOG_CATEGORIES3:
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
        else:
            a.update(causality="input" if v.causality == INPUT else "output",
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
            a["start"] = _fmi3_start_text(v)
        el = ET.SubElement(mv, _fmi3_type(v), a)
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


def _zip_bytes(files: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for arcname in sorted(files):
            info = zipfile.ZipInfo(arcname, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3
            info.external_attr = 0o644 << 16
            zf.writestr(info, files[arcname], compresslevel=9)
    return buf.getvalue()


#: what the GUID of a needsExecutionTool="false" build derives from besides the digest
_NO_EXECUTION_TOOL = ":needsExecutionTool=false"


def _build_one(name: str, digest: str, dest: Path, needs_execution_tool: bool = True,
               fmi: str = "2.0", interface: str = "cs") -> Path:
    stamp = digest[:12]
    resources, module = _resources(stamp, name, fmi, interface)
    info = _slave_info(resources, module, name, stamp, fmi)
    files = {f"resources/{k}": v for k, v in resources.items()}
    guid = fmu_guid(digest if needs_execution_tool else digest + _NO_EXECUTION_TOOL, name,
                    fmi, interface)
    if fmi == "2.0":
        root = info["xml"]
        if not needs_execution_tool:  # pmlm build --no-execution-tool (docs/fmus.md)
            root.find("CoSimulation").set("needsExecutionTool", "false")
        states = info["states"] if interface == "me" else ()
        files["modelDescription.xml"] = _complete_xml(root, info["table"], name, guid,
                                                      interface, states,
                                                      info["state_depends"])
        from .docs import documentation

        kind = "co-simulation" if interface == "cs" else "Model Exchange"
        files.update(documentation(name, guid, needs_execution_tool, f"FMI 2.0 {kind}",
                                   win64=interface == "cs"))
    else:
        files["modelDescription.xml"] = fmi3_model_description(interface, name, guid, info)
    for f, plat, suffix in _fmu_binaries(fmi, interface):
        files[f"binaries/{plat}/{name}{suffix}"] = f.read_bytes()
    data = _zip_bytes(files)

    from fmpy.validation import validate_fmu

    path = dest / f"{name}.fmu"
    tmp = dest / f".{name}.fmu.{os.getpid()}.tmp"
    tmp.unlink(missing_ok=True)  # a leftover of a killed build (a symlink: only the link)
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL
                     | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0), 0o644)
    except OSError as exc:
        raise _write_error(path, exc) from exc
    try:
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
        except OSError as exc:
            raise _write_error(path, exc) from exc
        problems = validate_fmu(str(tmp))
        if problems:
            raise BuildError(f"{name}.fmu (FMI {fmi} {interface}) fails fmpy validation:\n  "
                             + "\n  ".join(problems))
        cache.record(path, data)  # its SHA-256 if in the cache, before it is in place
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _write_error(path: Path, exc: OSError) -> BuildError:
    """A BuildError that names the FMU file that could not be written and why."""
    return BuildError(f"cannot write {path}: {exc.strerror or exc} (free space there, or "
                      "build elsewhere: PMLM_CACHE_DIR or --fmu-dir)")


def _check_names(names: Iterable[str] | None) -> list[str]:
    if not names:
        return list(FMU_NAMES)
    out = []
    for n in names:
        if n not in MODELS:
            raise ValueError(f"unknown FMU {n!r}; known: {', '.join(FMU_NAMES)}")
        out.append(n)
    return out


def build_fmus(names: list[str] | None = None, dest: str | Path | None = None,
               needs_execution_tool: bool = True, fmi: str = "2.0",
               interface: str = "cs") -> list[Path]:
    """Build the named FMUs (default: all four) of FMI version ``fmi`` ("2.0" or "3.0")
    and ``interface`` ("cs" co-simulation or "me" Model Exchange) into ``dest``
    (default: the user cache, ``default_dest(fmi, interface)``).

    Returns the FMU paths. Raises BuildError if an FMU fails fmpy validation, and
    ForeignFmuError (before building anything) if a file in a given ``dest`` that an
    FMU would replace is not one this builder wrote. The same sources always give
    byte-identical files.
    ``needs_execution_tool=False`` (FMI 2.0) writes needsExecutionTool="false" (for
    importers that refuse the flag; the FMU still needs a Python, see
    externalDependencies.txt), with its own GUID; its default ``dest`` is the cache's
    ``no-execution-tool`` subfolder.
    """
    _check_variant(fmi, interface)
    if not needs_execution_tool and (fmi, interface) != ("2.0", "cs"):
        raise ValueError("needs_execution_tool=False is for the FMI 2.0 co-simulation FMUs")
    names = _check_names(names)
    if dest is not None:  # a folder of the user's (the cache holds only ours)
        for n in names:
            _refuse_foreign(Path(dest) / f"{n}.fmu")
        dest = Path(dest)
    else:
        dest = default_dest(fmi, interface)
        if not needs_execution_tool:
            dest = dest / "no-execution-tool"
    cache.trusted_dir(dest)  # the cache: made private, refused if others could write there
    dest.mkdir(parents=True, exist_ok=True)
    digest = source_stamp(fmi)
    return [_build_one(n, digest, dest, needs_execution_tool, fmi, interface) for n in names]


_TOKEN_RE = re.compile(rb'\sinstantiationToken="([^"]*)"')


def _problem(path: Path, guid: str, fmi: str) -> str | None:
    """Why ``path`` is not the FMU with this GUID / instantiationToken (None: it is)."""
    if fmi == "2.0":
        return cache.problem(path, guid)
    try:
        with zipfile.ZipFile(path) as zf:
            m = _TOKEN_RE.search(zf.read("modelDescription.xml")[:3000])
    except FileNotFoundError:
        return "missing"
    except (OSError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        return f"corrupt ({exc})"
    got = m.group(1).decode(errors="replace") if m else None
    if got != guid:
        return f"stale (instantiationToken {got}, expected {guid} for the current sources)"
    return cache.verified(path)  # in the cache: this user's file with its recorded SHA-256


_VERSION_RE = re.compile(rb'\sfmiVersion="([^"]*)"')


def _refuse_other_variant(path: Path, fmi: str, interface: str) -> None:
    """ForeignFmuError if ``path`` is one of our FMUs of another FMI version or interface
    (never rebuilt over: it is not stale, it is another FMU)."""
    try:
        with zipfile.ZipFile(path) as zf:
            head = zf.read("modelDescription.xml")[:4000]
    except (OSError, KeyError, EOFError, zipfile.BadZipFile, ValueError):
        return
    m = _VERSION_RE.search(head)
    has = {i for i in INTERFACE_TYPES if f"<{_INTERFACE_ELEMENT[i]}".encode() in head}
    version = m.group(1).decode(errors="replace") if m else None
    if version != fmi or interface not in has:
        kinds = " and ".join(_INTERFACE_ELEMENT[i] for i in sorted(has)) or "no interface"
        raise ForeignFmuError(
            f"{path} is an FMI {version} {kinds} FMU, not the FMI {fmi} "
            f"{_INTERFACE_ELEMENT[interface]} one asked for; it is never rebuilt over: "
            "choose another folder")


def ensure_fmus(dest: str | Path | None = None, fmi: str = "2.0",
                interface: str = "cs") -> dict[str, Path]:
    """All four FMUs of one variant in ``dest`` (default: the user cache), building
    missing or stale ones.

    Up to date means a readable zip (FMI 2.0: every CRC checked) whose GUID (FMI 3.0:
    instantiationToken) equals the one derived from the current sources, so this costs
    one hash of the inputs and one pass over each FMU when nothing changed. An existing
    file that is stale (an FMU of this builder from other sources) is rebuilt with one
    line on stderr (pmlm_model.fmus.cache.problem); so is a corrupt one in the cache. In
    a folder given by the user, a file that is not an FMU this builder wrote (another
    tool's FMU, a corrupt file, a symlink to an out-of-date FMU) or one of another FMI
    version or interface is never replaced: ForeignFmuError, before anything is built.
    A compiled FMI 2.0 co-simulation FMU there (``pmlm build --native``,
    pmlm_model.fmus.compiled) is used as it is (``pmlm build --native --dest`` rebuilds it).
    """
    from .cache import cache_dir

    _check_variant(fmi, interface)
    digest = source_stamp(fmi)
    user_folder = dest is not None
    dest = cache.trusted_dir(Path(dest) if dest is not None
                             else cache_dir(digest) / _variant_folder(fmi, interface))
    out = {}
    stale = []
    for n in FMU_NAMES:
        path = dest / f"{n}.fmu"
        out[n] = path
        why = _problem(path, fmu_guid(digest, n, fmi, interface), fmi)
        if why is not None and user_folder:
            if (fmi, interface) == ("2.0", "cs") and is_compiled(path):
                continue  # a compiled FMU (pmlm build --native): used as it is
            _refuse_foreign(path)
            _refuse_other_variant(path, fmi, interface)
        if why is not None:
            if why != "missing":
                print(f"pmlm: rebuilding {path}: {why}", file=sys.stderr)
            stale.append(n)
    if stale:
        try:
            dest.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise BuildError(f"cannot create the FMU folder {dest}: {exc.strerror or exc} "
                             "(build elsewhere: PMLM_CACHE_DIR or --fmu-dir)") from exc
        for n in stale:
            _build_one(n, digest, dest, True, fmi, interface)
    return out


# -- documentation -----------------------------------------------------------------


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _type_text(v) -> str:
    """The FMI type of a variable; an Enumeration with its items (value = name)."""
    if v.enumeration is None:
        return v.type
    items = ", ".join(f"{i} {n}" for i, (n, _) in enumerate(v.enumeration[1]))
    return f"Enumeration {v.enumeration[0]} ({items})"


def variable_table_markdown(model: str) -> str:
    """A Markdown table of one FMU's variables, from its interface table."""
    rows = [
        "| name | causality | type | unit | start | min | max | description |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for v in INTERFACES[model].VARIABLES:
        rows.append("| " + " | ".join(_cell(c) for c in (
            f"`{v.name}`", v.causality, _type_text(v), v.unit or "", start_text(v),
            bound_text(v, v.min), bound_text(v, v.max), v.description,
        )) + " |")
    return "\n".join(rows) + "\n"


def docs_markdown(fmus: dict[str, Path] | None = None) -> str:
    """The generated part of docs/fmus.md: equations and variable table of each FMU.

    Generated from pmlm_model.interfaces (``fmus`` is accepted and ignored).
    """
    parts = []
    for n, m in INTERFACES.items():
        eq = equations(m)
        parts.append(f"### {n}\n\n{m.DESCRIPTION}\n\n" + (f"{eq}\n\n" if eq else "")
                     + variable_table_markdown(n))
    return "\n".join(parts)


def update_docs(doc_path: str | Path, fmus: dict[str, Path] | None = None) -> bool:
    """Rewrite the generated section of ``doc_path``; True if the file changed."""
    doc_path = Path(doc_path)
    text = doc_path.read_text(encoding="utf-8")
    start, end = text.index(_DOC_BEGIN) + len(_DOC_BEGIN), text.index(_DOC_END)
    new = text[:start] + "\n\n" + docs_markdown() + "\n" + text[end:]
    if new != text:
        doc_path.write_text(new, encoding="utf-8")
    return new != text


def generated_docs_section(doc_path: str | Path) -> str:
    """The generated section as it stands in ``doc_path`` (for the drift test)."""
    text = Path(doc_path).read_text(encoding="utf-8")
    start, end = text.index(_DOC_BEGIN) + len(_DOC_BEGIN), text.index(_DOC_END)
    return text[start:end].strip("\n") + "\n"
