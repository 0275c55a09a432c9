"""The package's layout, read from the source (AST): no import circle anywhere, the FMI
binding's private calls stay in the binding, a small package root, nothing imports
the CLI."""

from __future__ import annotations

import ast
import re
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "pmlm_model"
#: The one module that may call fmpy's raw functions and the binding's private ones.
BINDING = "pmlm_model.cosim.fmi.cs_instance"
PRIVATE_FMI = {"_do", "_set", "_get", "_functions"}


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _resolve(name: str, node: ast.ImportFrom) -> str:
    """The absolute module an ``ImportFrom`` reads from."""
    if node.level == 0:
        return node.module or ""
    base = name.split(".") if _is_package(name) else name.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(name: str) -> set[str]:
    """Every module of the package that ``name`` imports, anywhere in the file (module
    level, functions, ``TYPE_CHECKING`` blocks): ``from X import Y`` counts as X, and
    as X.Y when X.Y is a module."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"), str(MODULES[name]))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            mod = _resolve(name, node)
            found.add(mod)
            found.update(f"{mod}.{a.name}" for a in node.names)
    out = set()
    for mod in found:
        while mod and mod not in MODULES:  # an attribute: the module that defines it
            mod = mod.rpartition(".")[0]
        if mod and mod != name and mod.startswith("pmlm_model"):
            out.add(mod)
    return out


def _graph() -> dict[str, set[str]]:
    """Module -> modules it imports. Importing ``a.b`` runs ``a/__init__.py`` first, so a
    module also depends on the packages above what it imports."""
    graph = {}
    for name in MODULES:
        deps = set()
        for mod in _imports(name):
            deps.add(mod)
            parent = mod.rpartition(".")[0]
            while parent and not name.startswith(parent + ".") and parent != name:
                deps.add(parent)
                parent = parent.rpartition(".")[0]
        graph[name] = deps
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_graph_sees_every_kind_of_import() -> None:
    """The checker finds imports at module level, in functions and under TYPE_CHECKING,
    relative and absolute (else the tests below could not fail)."""
    g = _graph()
    cosim = "pmlm_model.cosim"
    assert f"{cosim}.scenario.scenario_file" in g[f"{cosim}.engine.plan"]  # module level
    assert "pmlm_model.interfaces" in g[f"{cosim}.engine.inputs"]  # in a function
    assert "pmlm_model.cosim.engine.results" in g["pmlm_model.cosim.output.plots"]  # TYPE_CHECKING
    assert "pmlm_model.cosim" in g["pmlm_model.cli.run"]  # the package above what it imports
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c"]]


def test_no_import_circle() -> None:
    assert _cycles(_graph()) == []


def test_fmi_private_calls_stay_in_the_binding() -> None:
    offenders = []
    for name, path in MODULES.items():
        if name == BINDING:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Attribute) and node.attr in PRIVATE_FMI:
                offenders.append(f"{name}:{node.lineno} .{node.attr}")
    assert offenders == []


def test_package_root_is_small() -> None:
    root = [p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"]
    assert len(root) <= 6, root


def _in_cli(name: str) -> bool:
    return name == "pmlm_model.cli" or name.startswith("pmlm_model.cli.")


def test_nothing_outside_the_cli_imports_it() -> None:
    bad = {n: sorted(filter(_in_cli, deps)) for n, deps in _graph().items() if not _in_cli(n)}
    assert {n: d for n, d in bad.items() if d} == {}


COSIM = PACKAGE / "cosim"


def _rooms() -> list[str]:
    """The rooms of pmlm_model/cosim in the order of its docstring (``    name/  ...``)."""
    import pmlm_model.cosim as cosim

    return re.findall(r"^    (\w+)/", cosim.__doc__ or "", re.M)


def _may_import(room: str) -> set[str]:
    """The rooms a room's __init__ docstring says it may import ("May import: a, b")."""
    doc = ast.get_docstring(ast.parse((COSIM / room / "__init__.py").read_text("utf-8"))) or ""
    line = re.search(r"^May import: (.*)$", doc, re.M)
    assert line, f"cosim/{room}/__init__.py says nothing of what it may import"
    words = re.sub(r"\(.*?\)", "", line[1]).replace(".", " ").replace(",", " ").split()
    return {w for w in words if w in _rooms()}


def _room_of(module: str) -> str | None:
    """The room of a cosim module (None: the package root, e.g. cosim.errors)."""
    parts = module.split(".")
    return parts[2] if len(parts) > 3 else None


def test_cosim_is_rooms_of_at_most_ten_modules() -> None:
    """Every folder under cosim holds at most 10 modules; the root holds only the
    package and errors.py; each room is in the package docstring."""
    for folder in [COSIM, *(p for p in COSIM.rglob("*") if p.is_dir() and p.name != "__pycache__")]:
        modules = [p for p in folder.glob("*.py") if p.name != "__init__.py"]
        assert len(modules) <= 10, (folder, len(modules))
    assert {p.name for p in COSIM.glob("*.py")} == {"__init__.py", "errors.py"}
    folders = {p.name for p in COSIM.iterdir() if (p / "__init__.py").exists()}
    assert folders == set(_rooms())


def test_each_room_lists_its_modules() -> None:
    """A room's __init__ names every module it holds (``    name.py  what it holds``)."""
    for room in _rooms():
        init = COSIM / room / "__init__.py"
        listed = set(re.findall(r"^    (\w+)\.py", init.read_text("utf-8"), re.M))
        held = {p.stem for p in init.parent.glob("*.py") if p.stem != "__init__"}
        assert listed == held, (room, listed ^ held)


def test_cosim_rooms_import_only_the_rooms_above_them() -> None:
    """A room's modules import only their own room, errors.py and the rooms its
    __init__ names, and those rooms come before it in cosim's docstring."""
    rooms = _rooms()
    assert rooms[:2] == ["scenario", "fmi"] and rooms[-1] == "output", rooms
    graph = _graph()
    bad = []
    for k, room in enumerate(rooms):
        allowed = _may_import(room)
        assert allowed <= set(rooms[:k]), (room, allowed - set(rooms[:k]))
        for name, deps in graph.items():
            if _room_of(name) != room or not name.startswith("pmlm_model.cosim."):
                continue
            for dep in deps:
                if not dep.startswith("pmlm_model.cosim."):
                    continue
                other = _room_of(dep)
                if other is not None and other != room and other not in allowed:
                    bad.append(f"{name} imports {dep}")
    assert bad == []


def test_the_room_check_catches_an_upward_import() -> None:
    """The room of a module, and a room that comes later is never allowed (else the test
    above could not fail)."""
    assert _room_of("pmlm_model.cosim.engine.plan") == "engine"
    assert _room_of("pmlm_model.cosim.errors") is None
    rooms = _rooms()
    assert "output" not in _may_import("engine")
    assert rooms.index("run") > rooms.index("algorithms") and "run" not in _may_import("algorithms")


def _classes() -> dict[str, tuple[str, list[str]]]:
    """Every class of the package: name -> (module, names of its bases)."""
    out = {}
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ClassDef):
                bases = [b.attr if isinstance(b, ast.Attribute) else getattr(b, "id", "")
                         for b in node.bases]
                out[node.name] = (name, bases)
    return out


def _exceptions(classes: dict[str, tuple[str, list[str]]]) -> set[str]:
    """The classes that are exceptions: a builtin exception or one of these among the bases."""
    import builtins

    found = {n for n, c in vars(builtins).items()
             if isinstance(c, type) and issubclass(c, BaseException)}
    while True:
        more = {n for n, (_, bases) in classes.items() if set(bases) & found} - found
        if not more:
            return found & set(classes)
        found |= more


def test_an_exception_ends_in_error_and_a_record_does_not() -> None:
    classes = _classes()
    exceptions = _exceptions(classes)
    assert "OptionError" in exceptions and "RunFailure" in classes  # the check sees them
    toy = {"A": ("m", ["ValueError"]), "B": ("m", ["A"]), "C": ("m", [])}
    assert _exceptions(toy) == {"A", "B"}
    wrong = sorted(f"{classes[n][0]}.{n}" for n in classes
                   if (n in exceptions) != n.endswith("Error"))
    assert wrong == []


def test_command_line_errors_are_option_errors() -> None:
    """``ScenarioError("command line", ...)`` is OptionError(...): the same message."""
    from pmlm_model.cosim.errors import OptionError, ScenarioError

    err = OptionError("--workers", "an integer >= 0", -1)
    assert isinstance(err, ScenarioError)
    assert str(err) == str(ScenarioError("command line", "--workers", "an integer >= 0", -1))
    found = []
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Call) and getattr(node.func, "id", "") == "ScenarioError"
                    and node.args and isinstance(node.args[0], ast.Constant)
                    and node.args[0].value == "command line"):
                found.append(f"{name}:{node.lineno}")
    assert found == []
