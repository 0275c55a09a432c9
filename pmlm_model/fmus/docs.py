"""The ``documentation/`` folder of every FMU: what it needs, and its variables.

FMI 2.0.3 (section 2.3, "needsExecutionTool") asks an FMU that needs a tool to run
to say so in ``documentation/externalDependencies.{txt|html}``; a pythonfmu FMU needs
a Python 3 interpreter in the host process. ``documentation/index.html`` is the
FMU's own page: its description, equations and variable table, generated from its
interface table (pmlm_model.interfaces), as docs/fmus.md's tables are.

Both files are deterministic (no dates, no paths of the build machine), so the FMU
stays byte-reproducible; this module is one of the build's hashed inputs.
"""

from __future__ import annotations

import html

from ..interfaces import INTERFACES
from ..interfaces.text import bound_text, equations, start_text

__all__ = ["TESTED_PYTHONS", "documentation", "external_dependencies", "index_html"]

#: The oldest CPython the FMUs' Python code supports (the package's requires-python).
MIN_PYTHON = "3.10"
#: CPython minor versions the FMUs were run with (tests/test_fmu_cache.py runs the C
#: host with each one it finds).
TESTED_PYTHONS = ("3.10", "3.11", "3.12", "3.13")


def external_dependencies(name: str) -> str:
    """documentation/externalDependencies.txt of FMU ``name``."""
    from pythonfmu import __version__ as pythonfmu_version

    tested = ", ".join(TESTED_PYTHONS[:-1]) + f" and {TESTED_PYTHONS[-1]}"
    title = f'{name}: external dependencies (FMI 2.0.3, needsExecutionTool="true")'
    return f"""\
{title}
{"=" * len(title)}

This FMU runs Python code. It was made with pythonfmu {pythonfmu_version}, whose
binaries (binaries/linux64, binaries/win64) contain no Python interpreter: they
call the Python C API of the process that loads the FMU.

What it needs
-------------
- A CPython 3 interpreter in the host process, version {MIN_PYTHON} or newer.
  Tested on Linux x86_64 with CPython {tested}: a C host (dlopen, libpython
  preloaded) gives bit-identical results with each; fmpy and libcosim hosts on 3.11.
  The win64 binary is pythonfmu's prebuilt one; it was not run on Windows here.
- Nothing beyond the Python standard library. The model code, the equations and
  pythonfmu's runtime are inside resources/, under private module names; the FMU
  installs nothing and does not use the host's installed packages.

Loading it
----------
- Python hosts (fmpy, libcosimpy, ...): nothing to do; the FMU uses the host's
  interpreter.
- Non-Python hosts on Linux: preload the shared libpython of a CPython 3.X:

      LD_PRELOAD=/path/to/libpython3.X.so.1.0 <host> ...

  The library (libpython3.X.so.1.0) is in the folder printed by

      python3 -c "import sysconfig; print(sysconfig.get_config_var('LIBDIR'))"

  (a Python built without --enable-shared has none). Without the preload the
  binary fails to load with "undefined symbol: _Py_NoneStruct" or similar.
- Non-Python hosts on Windows: the DLL imports python3.dll (which forwards to
  python3X.dll): put the folder of a CPython 3 installation, which holds
  python3.dll and python3X.dll, on PATH before starting the host.
- If the embedded interpreter cannot find its standard library, set PYTHONHOME
  to the prefix of that Python.
"""


def _td(text: str) -> str:
    return f"<td>{html.escape(text)}</td>"


def index_html(name: str, guid: str) -> str:
    """documentation/index.html of FMU ``name``: description, equations, variables."""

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
<p>FMI 2.0 co-simulation FMU, GUID <code>{html.escape(guid)}</code>. It runs Python code and
needs a Python 3 interpreter in the host: see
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


def documentation(name: str, guid: str) -> dict[str, bytes]:
    """The FMU's documentation/ members: archive name -> bytes."""
    return {
        "documentation/externalDependencies.txt": external_dependencies(name).encode("utf-8"),
        "documentation/index.html": index_html(name, guid).encode("utf-8"),
    }
