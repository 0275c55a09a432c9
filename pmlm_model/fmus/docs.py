"""The ``documentation/`` folder of every FMU: what it needs, and its variables.

FMI 2.0.3 (section 2.3, "needsExecutionTool") asks an FMU that needs a tool to run
to say so in ``documentation/externalDependencies.{txt|html}``; these FMUs need a
CPython 3.10+ with a shared library, which the linux64 binary finds by itself.
``documentation/index.html`` is the FMU's own page: its description, equations and
variable table, generated from its interface table (pmlm_model.interfaces), as
docs/fmus.md's tables are.

Both files are deterministic (no dates, no paths of the build machine), so the FMU
stays byte-reproducible; this module is one of the build's hashed inputs. (The build
machine's interpreter path is in resources/pmlm_python.txt, see fmus.native.)
"""

from __future__ import annotations

import html

from ..interfaces import INTERFACES
from ..interfaces.text import bound_text, equations, start_text

__all__ = ["TESTED_PYTHONS", "WIN64_DLLS", "documentation", "external_dependencies",
           "index_html"]

#: The oldest CPython the FMUs' Python code supports (the package's requires-python).
MIN_PYTHON = "3.10"
#: CPython minor versions the FMUs were run with (tests/test_fmu_cache.py runs the C
#: host with each one it finds, named by PMLM_LIBPYTHON).
TESTED_PYTHONS = ("3.10", "3.11", "3.12", "3.13")


#: What pythonfmu 0.7.0's win64 DLL imports (objdump -p), besides Windows' own DLLs.
WIN64_DLLS = ("python3.dll", "MSVCP140.dll", "VCRUNTIME140.dll", "VCRUNTIME140_1.dll")


def external_dependencies(name: str, needs_execution_tool: bool = True,
                          win64: bool = True) -> str:
    """documentation/externalDependencies.txt of FMU ``name`` (``win64``: it carries
    pythonfmu's win64 DLL; the Model Exchange FMUs do not, that DLL is co-simulation
    only)."""
    from pythonfmu import __version__ as pythonfmu_version

    tested = ", ".join(TESTED_PYTHONS[:-1]) + f" and {TESTED_PYTHONS[-1]}"
    flag = "true" if needs_execution_tool else "false"
    title = f'{name}: external dependencies (FMI 2.0.3, needsExecutionTool="{flag}")'
    note = "" if needs_execution_tool else """
This copy was built with needsExecutionTool="false" (pmlm build --no-execution-tool)
for importers that refuse the flag. It still needs a Python interpreter, as below.
"""
    win64_needs = f"""
- win64 (binaries/win64/{name}.dll): pythonfmu {pythonfmu_version}'s prebuilt DLL, not run on
  Windows here. It imports {", ".join(WIN64_DLLS)} and the
  Universal CRT (api-ms-win-crt-*.dll, part of Windows 10 and later). CPython's
  installer puts python3.dll, python3X.dll and VCRUNTIME140(_1).dll in its folder;
  MSVCP140.dll comes with the Microsoft Visual C++ 2015-2022 Redistributable (x64).""" \
        if win64 else "\n- No win64 binary: pythonfmu's DLL serves co-simulation only."
    win64_loading = """

Loading it on Windows
---------------------
Python hosts: nothing to do. Other hosts: the DLL imports python3.dll (which
forwards to python3X.dll): put the folder of a CPython 3 installation, which holds
python3.dll and python3X.dll, on PATH before starting the host; if the embedded
interpreter cannot find its standard library, set PYTHONHOME to that folder.""" \
        if win64 else ""
    found = ("find one when the FMU is\ninstantiated (linux64) or take the one of the host "
             "process (win64)." if win64 else
             "find one when the FMU is\ninstantiated (linux64).")
    return f"""\
{title}
{"=" * len(title)}
{note}
This FMU runs Python code (a pythonfmu {pythonfmu_version} Fmi2Slave, in resources/).
Its binaries contain no Python interpreter: they {found}

What it needs
-------------
- A CPython 3 interpreter, version {MIN_PYTHON} or newer, built with a shared library
  (libpython3.X.so.1.0 on Linux, python3.dll on Windows; the python.org, Debian,
  Ubuntu, Fedora and pyenv builds have one). Nothing beyond the Python standard
  library: the model code, the equations and pythonfmu's runtime are inside
  resources/, under private module names; the FMU installs nothing and does not use
  the host's installed packages.
  Tested on Linux x86_64 with CPython {tested} (bit-identical results); fmpy,
  libcosim, fmusim and a C host on 3.11.
- linux64 (binaries/linux64/{name}.so): glibc 2.17 or newer (RHEL/CentOS 7, Ubuntu
  14.04 and later); needs only libc.so.6 and libdl.so.2, no C++ runtime.{win64_needs}

Loading it on Linux
-------------------
Nothing to set in most cases. The binary uses the first Python it finds of:
  1. an interpreter already in the process (fmpy, libcosimpy, any Python host);
  2. PMLM_LIBPYTHON=/path/to/libpython3.X.so.1.0, or PMLM_PYTHON=/path/to/python3
     (an interpreter, asked for its shared library; a virtual environment's works);
  3. the interpreter that built the FMU (resources/pmlm_python.txt), if present;
  4. python3, then python, on PATH (the system's default path if PATH is unset);
  5. libpython3.14 ... libpython3.10.so.1.0 on the dynamic loader's search path.
If none is found, fmi2Instantiate fails and logs what it tried and what to set.
A Python started by the FMU uses that interpreter's own prefix (PYTHONHOME, if set,
wins) and no signal handlers, and stays until the process ends.
The old way still works as a fallback: preloading a libpython,

    LD_PRELOAD=/path/to/libpython3.X.so.1.0 <host> ...

makes it "an interpreter already in the process".{win64_loading}

Messages
--------
Messages of status fmi2Error and fmi2Fatal reach the importer's logger whatever
loggingOn says (linux64); the others only with logging on. They are printf formats
as FMI 2.0 says: a '%' in the text is written '%%'.
"""


def _td(text: str) -> str:
    return f"<td>{html.escape(text)}</td>"


def index_html(name: str, guid: str, kind: str = "FMI 2.0 co-simulation") -> str:
    """documentation/index.html of FMU ``name`` (a ``kind`` FMU): description, equations,
    variables."""

    module = INTERFACES[name]
    start, stop, step = module.DEFAULT_EXPERIMENT
    rows = []
    for vr, v in enumerate(module.VARIABLES):
        rows.append("<tr>" + "".join((
            f"<td>{vr}</td>", f"<td><code>{html.escape(v.name)}</code></td>",
            _td(v.causality), _td(v.type if v.enumeration is None else "Enumeration"),
            _td(v.unit or ""), _td(start_text(v)),
            _td(bound_text(v, v.min)), _td(bound_text(v, v.max)), _td(v.description),
        )) + "</tr>")
    eq = equations(module)
    eq_html = f"<h2>Equations</h2>\n<pre>{html.escape(eq)}</pre>\n" if eq else ""
    table = "\n".join(rows)
    return f"""\
<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{html.escape(name)}</title>
<style>
body {{ font-family: sans-serif; max-width: 60em; margin: 2em auto; }}
table {{ border-collapse: collapse; }}
td, th {{ border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: left; }}
</style>
</head>
<body>
<h1>{html.escape(name)}</h1>
<p>{html.escape(module.DESCRIPTION)}</p>
<p>{html.escape(kind)} FMU, GUID <code>{html.escape(guid)}</code>. It runs Python code and
needs a CPython 3.10+ on the machine (on Linux the FMU finds it by itself): see
<a href="externalDependencies.txt">externalDependencies.txt</a>.
Default experiment: start {start:g} s, stop {stop:g} s, step {step:g} s.</p>
{eq_html}<h2>Variables</h2>
<p>In value-reference order; start values as in modelDescription.xml.</p>
<table>
<tr><th>value reference</th><th>name</th><th>causality</th><th>type</th><th>unit</th>\
<th>start</th><th>min</th><th>max</th><th>description</th></tr>
{table}
</table>
</body>
</html>
"""


def documentation(name: str, guid: str, needs_execution_tool: bool = True,
                  kind: str = "FMI 2.0 co-simulation", win64: bool = True) -> dict[str, bytes]:
    """The documentation/ members of FMU ``name`` (a ``kind`` FMU; ``win64``: with
    pythonfmu's win64 DLL): archive name -> bytes."""
    deps = external_dependencies(name, needs_execution_tool, win64)
    return {
        "documentation/externalDependencies.txt": deps.encode("utf-8"),
        "documentation/index.html": index_html(name, guid, kind).encode("utf-8"),
    }
