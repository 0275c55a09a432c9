"""The names README.md, docs/*.md and pmlm_model/fmus/native/README.md give exist, so that
a rename cannot leave the docs behind: every path in the repository (on disk), every dotted
module or attribute (in the module's source), every section named by title or anchor (a
heading of its page), every ``pmlm`` command and every ``--option`` written after one (in
the ``pmlm`` parser itself); ``pmlm --help`` groups the commands as README.md does."""

from __future__ import annotations

import argparse
import ast
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from pmlm_model.cli import GROUPS, make_parser

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
         ROOT / "pmlm_model" / "fmus" / "native" / "README.md"]

#: a path inside the repository's folders, or one of its top-level files named in the docs
#: (``<fmu>``, ``...`` and ``*`` stand for any name)
PATH = re.compile(r"(?<![\w/.-])(?:(?:pmlm_model|fmu_src|tests|benchmarks|scenarios|docs|\.ci)/"
                  r"[\w./*<>-]*|build_fmus\.py|constraints\.txt)")
#: a dotted module name, possibly ending in an attribute (pmlm_model.fmus.builder.build_fmus)
DOTTED = re.compile(r"(?<![\w/.-])pmlm_model(?:\.\w+)+")
#: the command (and what follows it on the line) in code: ``pmlm run X --out D``
COMMAND = re.compile(r"(?:^|[\s/`(])pmlm((?: +(?:[\w.<>\[\]|=,:+*/~-]+|\.\.\.))+)")
OPTION = re.compile(r"(?<![\w-])--[a-z][\w-]*")


def _code(text: str) -> Iterator[tuple[int, str]]:
    """(line number, code) of every inline code span and code-block line; a code-block
    line that starts with ``[`` or ``--`` continues the command of the line before."""
    fenced = False
    held: tuple[int, str] | None = None  # a code-block line, until it cannot continue
    for number, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        stripped = line.strip()
        if (fenced or line.startswith("    ")) and stripped:
            if held is not None and stripped.startswith(("[", "--")):
                held = (held[0], f"{held[1]} {stripped}")
                continue
            if held is not None:
                yield held
            held = (number, stripped)
            continue
        if held is not None:
            yield held
            held = None
        for span in re.findall(r"`([^`]+)`", line):
            yield number, span
    if held is not None:
        yield held


def _sub(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The parser's subcommands (aliases too), each with its parser."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _commands() -> dict[str, argparse.ArgumentParser]:
    return _sub(make_parser())


def _options(parser: argparse.ArgumentParser) -> set[str]:
    return {o for a in parser._actions for o in a.option_strings}


def _shown(page: Path) -> str:
    return str(page.relative_to(ROOT) if page.is_relative_to(ROOT) else page)


def _where(page: Path, number: int) -> str:
    return f"{_shown(page)}:{number}"


def _path_exists(name: str) -> bool:
    pattern = re.sub(r"<[^>]*>|\.\.\.", "*", name).rstrip(".,:;")
    if "*" in pattern:
        return any(ROOT.glob(pattern.rstrip("/")))
    return (ROOT / pattern).exists()


def _defined(body: list[ast.stmt]) -> dict[str, list[ast.stmt]]:
    """The names a module or class body defines, each with its own body (a class's)."""
    names: dict[str, list[ast.stmt]] = {}
    for node in body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            names[node.name] = []
        elif isinstance(node, ast.ClassDef):
            names[node.name] = node.body
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names.update((t.id, []) for t in targets if isinstance(t, ast.Name))
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update(((a.asname or a.name).split(".")[0], []) for a in node.names)
    return names


def _dotted_exists(name: str) -> bool:
    """A module, or a name its source defines (read, not imported: no optional
    dependency needed): the longest prefix that is a module or package on disk, then
    its top-level names and a class's members."""
    parts = name.split(".")
    for cut in range(len(parts), 0, -1):
        base = ROOT.joinpath(*parts[:cut])
        source = base / "__init__.py" if base.is_dir() else base.with_suffix(".py")
        if source.is_file():
            break
    else:
        return False
    body = ast.parse(source.read_text(encoding="utf-8")).body
    for attr in parts[cut:]:
        names = _defined(body)
        if attr not in names:
            return False
        body = names[attr]
    return True


def _stale_paths() -> list[str]:
    stale = []
    for page in PAGES:
        for number, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            stale += [f"{_where(page, number)}: {m} does not exist" for m in PATH.findall(line)
                      if not _path_exists(m)]
            stale += [f"{_where(page, number)}: {m} is not defined"
                      for m in DOTTED.findall(line) if not _dotted_exists(m)]
    return stale


def _headings(page: Path) -> list[str]:
    return [re.sub(r"^#+\s*", "", line).replace("`", "").strip()
            for line in page.read_text(encoding="utf-8").splitlines()
            if re.match(r"#+ ", line)]


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    return re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")


def _stale_sections() -> list[str]:
    """A section named by its title (``docs/design.md, "Scenario schema"``, the start of
    a heading) or by its anchor (``docs/design.md#scenario-schema``) is one of the page's
    headings."""
    stale = []
    for page in PAGES:
        text = " ".join(page.read_text(encoding="utf-8").split())
        for match in re.finditer(r"(\w+\.md)(#[\w-]+)?\)?`?,? \"([^\"]+)\"|(\w+\.md)(#[\w-]+)",
                                 text):
            name = match.group(1) or match.group(4)
            target = next((p for p in PAGES if p.name == name), None)
            if target is None:
                continue  # not a page of ours (an FMU's README.md)
            heads = _headings(target)
            title, anchor = match.group(3), match.group(2) or match.group(5)
            if title and not any(h.lower().startswith(title.replace("`", "").lower())
                                 for h in heads):
                stale.append(f"{_shown(page)}: {name} has no section \"{title}\"")
            if anchor and anchor[1:] not in {_slug(h) for h in heads}:
                stale.append(f"{_shown(page)}: {name} has no anchor {anchor}")
    return stale


def _stale_commands() -> list[str]:
    commands = _commands()
    top = _options(make_parser())
    stale = []
    for page in PAGES:
        for number, code in _code(page.read_text(encoding="utf-8")):
            for match in COMMAND.finditer(code):
                words = match.group(1).split()
                while words and words[0] in top:
                    words.pop(0)
                if not words or not re.fullmatch(r"[a-z][\w-]*", words[0]):
                    continue  # `pmlm --debug ...`, `pmlm ...`
                name, *rest = words
                parser = commands.get(name)
                if parser is None:
                    stale.append(f"{_where(page, number)}: pmlm {name}: no such command")
                    continue
                sub = _sub(parser)
                if sub and rest and rest[0] in sub:
                    parser = sub[rest.pop(0)]
                known = _options(parser) | top
                stale += [f"{_where(page, number)}: pmlm {name} has no option {option}"
                          for option in OPTION.findall(" ".join(rest)) if option not in known]
    return stale


def _script_options() -> set[str]:
    """The options of this repository's own scripts (benchmarks, builders, the pytest
    plugin), as their argparse or pytest calls declare them."""
    scripts = [*ROOT.glob("benchmarks/*.py"), ROOT / "build_fmus.py",
               *ROOT.glob("pmlm_model/fmus/**/*.py"), ROOT / "pmlm_model" / "pytest_plugin.py"]
    return {o for path in scripts for o in re.findall(
        r"(?:add_argument|addoption)\(\s*\"(--[\w-]+)\"", path.read_text(encoding="utf-8"))}


def _stale_bare_options() -> list[str]:
    """An option in a code span of its own (``--force``) is an option of some ``pmlm``
    command, of one of this repository's scripts, or of another program a code line of
    the same page runs with it."""
    commands = _commands()
    known = _options(make_parser()) | _script_options()
    for parser in commands.values():
        known |= _options(parser)
        for sub in _sub(parser).values():
            known |= _options(sub)
    stale = []
    for page in PAGES:
        code = list(_code(page.read_text(encoding="utf-8")))
        foreign = {o for _, line in code if re.match(r"[^-\s]", line) and
                   not COMMAND.search(line) for o in OPTION.findall(line)}
        stale += [f"{_where(page, number)}: no pmlm command has the option {option}"
                  for number, span in code if span.startswith("--")
                  for option in OPTION.findall(span) if option not in known | foreign]
    return stale


def test_module_paths_exist() -> None:
    stale = _stale_paths()
    assert not stale, "names in the docs that the code no longer has:\n" + "\n".join(stale)


def test_sections_exist() -> None:
    stale = _stale_sections()
    assert not stale, "sections the docs name that their page does not have:\n" + "\n".join(stale)


def test_commands_and_options_exist() -> None:
    stale = _stale_commands() + _stale_bare_options()
    assert not stale, "commands or options the pmlm parser does not have:\n" + "\n".join(stale)


def test_help_groups_the_commands_as_the_readme() -> None:
    """``pmlm --help`` lists every command once, under the groups README.md has a section
    for, each section naming the same commands; it says FMI 2.0 and 3.0."""
    proc = subprocess.run([sys.executable, "-m", "pmlm_model.cli", "--help"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "FMI 2.0 and 3.0" in " ".join(proc.stdout.split())
    grouped = [name for _, names in GROUPS for name in names]
    assert sorted(grouped) == sorted(set(grouped)) == sorted(
        name for name, parser in _commands().items() if parser.prog == f"pmlm {name}")
    sections = re.split(r"^## ", (ROOT / "README.md").read_text(encoding="utf-8"),
                        flags=re.MULTILINE)
    for title, names in GROUPS:
        assert f"\n{title}:\n" in proc.stdout
        for name in names:
            assert re.search(rf"^  {re.escape(name)}\b", proc.stdout, re.MULTILINE), name
        heading = title.split(" (")[0].lower()
        section = next((s for s in sections if s.lower().startswith(heading)), None)
        assert section is not None, f"README.md has no section '## {heading}'"
        named = {m.split()[0] for _, code in _code(section)
                 for m in COMMAND.findall(code) if code.startswith("pmlm ")}
        assert named == set(names), (heading, named ^ set(names))


@pytest.mark.parametrize(("text", "expected"), [
    ("see `pmlm_model/cosim/no_such_module.py`", "pmlm_model/cosim/no_such_module.py"),
    ("see pmlm_model.cosim.no_such_module", "pmlm_model.cosim.no_such_module"),
    ("see pmlm_model.fmus.builder.no_such_function", "pmlm_model.fmus.builder.no_such_function"),
    ("    pmlm run X --no-such-option", "pmlm run has no option --no-such-option"),
    ("`pmlm no-such-command`", "pmlm no-such-command: no such command"),
    ("with `--no-such-option`", "no pmlm command has the option --no-such-option"),
    ('see page.md, "No such section"', 'page.md has no section "No such section"'),
    ("see [it](page.md#no-such-anchor)", "page.md has no anchor #no-such-anchor"),
])
def test_a_stale_name_is_found(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, text: str,
                               expected: str) -> None:
    """The checks find what they look for (a page naming what does not exist)."""
    page = tmp_path / "page.md"
    page.write_text(f"# A page\n\n{text}\n", encoding="utf-8")
    monkeypatch.setitem(globals(), "PAGES", [page])
    found = "\n".join(_stale_paths() + _stale_commands() + _stale_bare_options()
                      + _stale_sections())
    assert expected in found
