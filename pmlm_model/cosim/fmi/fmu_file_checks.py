"""Checks of an FMU file before it is loaded, so that a corrupt or incomplete FMU is
refused with a message instead of a crash inside the FMU's binary.

What is checked: the zip (every member's CRC), modelDescription.xml (parses, FMI
2.0, co-simulation, a GUID), the binary for this platform (present, of this
platform's executable format), and for a pythonfmu FMU the slave module named in
resources/slavemodule.txt (present, compiles, and every module it and its sibling
modules import is in resources/ or importable by this interpreter). pythonfmu's
fmi2Instantiate dereferences a null pointer when the slave module does not import,
so these checks are what stands between a broken FMU and a segmentation fault.
"""

from __future__ import annotations

import ast
import importlib.util
import sys
import zipfile
import zlib
from pathlib import Path

from fmpy import platform, sharedLibraryExtension

from ..errors import FmuFileError

#: Files already checked: (path, size, mtime) -> None; a run of several scenarios, a
#: campaign worker or a test session checks each FMU once.
_CHECKED: dict[tuple[str, int, int], None] = {}

_MAGIC = {".so": b"\x7fELF", ".dll": b"MZ", ".dylib": (b"\xcf\xfa\xed\xfe", b"\xca\xfe\xba\xbe")}


def _imports(source: str, name: str) -> set[str]:
    """Top-level names of the absolute imports of a module."""
    out = set()
    for node in ast.walk(ast.parse(source, name)):
        if isinstance(node, ast.Import):
            out.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out


def _check_python_resources(path: Path, zf: zipfile.ZipFile, names: set[str]) -> None:
    module = zf.read("resources/slavemodule.txt").decode("utf-8", "replace").strip()
    file = module if module.endswith(".py") else f"{module}.py"
    if f"resources/{file}" not in names:
        raise FmuFileError(path, f"resources/slavemodule.txt names {module!r}, which is not "
                                 "in resources/")
    local = {n[len("resources/"):].split("/")[0].removesuffix(".py")
             for n in names if n.startswith("resources/") and len(n) > len("resources/")}
    for member in sorted(n for n in names if n.startswith("resources/") and n.endswith(".py")):
        try:
            source = zf.read(member).decode("utf-8")
            imported = _imports(source, member)
        except (SyntaxError, UnicodeDecodeError, ValueError) as exc:
            raise FmuFileError(path, f"{member} does not compile: {exc}") from None
        for top in sorted(imported - local):
            if top not in sys.builtin_module_names and importlib.util.find_spec(top) is None:
                raise FmuFileError(path, f"{member} imports {top!r}, which is neither in "
                                         "resources/ nor installed")


def check_fmu_file(path: str | Path) -> None:
    """Raise FmuFileError naming the file and the problem if ``path`` cannot be loaded."""
    path = Path(path)
    if not path.is_file():
        raise FmuFileError(path, "no such file")
    stat = path.stat()
    key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
    if key in _CHECKED:
        return
    _check(path)
    _CHECKED[key] = None


def _check(path: Path) -> None:
    try:
        with zipfile.ZipFile(path) as zf:
            bad = zf.testzip()
            if bad is not None:
                raise FmuFileError(path, f"member {bad} is corrupt (CRC mismatch)")
            names = set(zf.namelist())
            if "modelDescription.xml" not in names:
                raise FmuFileError(path, "no modelDescription.xml")
            from fmpy import read_model_description

            try:
                md = read_model_description(str(path), validate=False)
            except Exception as exc:  # noqa: BLE001 - any parse failure is a bad file
                raise FmuFileError(path, f"modelDescription.xml is invalid: {exc}") from None
            if md.fmiVersion != "2.0" or md.coSimulation is None:
                raise FmuFileError(path, f"FMI {md.fmiVersion} without co-simulation")
            if not md.guid:
                raise FmuFileError(path, "modelDescription.xml has no guid")
            binary = (f"binaries/{platform}/{md.coSimulation.modelIdentifier}"
                      f"{sharedLibraryExtension}")
            if binary not in names:
                raise FmuFileError(path, f"no binary for this platform ({binary})")
            magic = _MAGIC.get(sharedLibraryExtension, b"")
            head = zf.read(binary)[:4]
            if magic and not head.startswith(magic if isinstance(magic, bytes) else tuple(magic)):
                raise FmuFileError(path, f"{binary} is not a {platform} shared library")
            if "resources/slavemodule.txt" in names:
                _check_python_resources(path, zf, names)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, zlib.error) as exc:
        raise FmuFileError(path, f"not a readable zip archive: {exc}") from None
