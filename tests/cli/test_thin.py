"""The command line is thin (issue 14): every command function is at most 40 lines (from its ``def``
to the last line of its body, parameters and docstring included), and the CLI imports no layer but
``workbench.app`` and ``workbench.core`` (besides itself and the package's ``__version__``)."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path
from typing import Any

import pytest

import workbench.cli
from workbench.cli import app

CLI = Path(workbench.cli.__file__).resolve().parent
MAX_LINES = 40
ALLOWED = ("workbench.app", "workbench.core", "workbench.cli")


def _modules() -> list[pytest.ParameterSet]:
    return [pytest.param(path, id=path.name) for path in sorted(CLI.glob("*.py"))]


def _is_command(node: ast.expr) -> bool:
    """``app.command`` or ``app.command(...)`` (any command group's ``command``)."""
    if isinstance(node, ast.Call):
        node = node.func
    return isinstance(node, ast.Attribute) and node.attr == "command"


def command_functions(tree: ast.Module) -> list[ast.FunctionDef]:
    """Functions decorated with ``@<group>.command(...)`` or registered as ``<group>.command(...)(f)``."""
    functions = {n.name: n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    names = {f.name for f in functions.values() if any(_is_command(d) for d in f.decorator_list)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Call) and _is_command(node.func):
            names.update(a.id for a in node.args if isinstance(a, ast.Name))
    return [functions[n] for n in sorted(names) if n in functions]


def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def test_the_ast_finds_every_command_the_cli_registers() -> None:
    def callbacks(cmd: Any) -> set[tuple[str, str]]:
        subs = getattr(cmd, "commands", None)
        if subs is not None:
            return set().union(*(callbacks(s) for s in subs.values()))
        func = inspect.unwrap(cmd.func)
        return {(Path(inspect.getfile(func)).name, func.__name__)}

    registered = callbacks(app)
    found = {(p.name, f.name) for p in CLI.glob("*.py") for f in command_functions(_tree(p))}
    assert len(registered) > 25
    assert registered == found


@pytest.mark.parametrize("path", _modules())
def test_every_command_function_is_at_most_40_lines(path: Path) -> None:
    lengths = {f.name: f.end_lineno - f.lineno + 1 for f in command_functions(_tree(path))
               if f.end_lineno is not None}
    long = {name: n for name, n in lengths.items() if n > MAX_LINES}
    assert not long, f"{path.name}: commands over {MAX_LINES} lines: {long}"


def _imported(tree: ast.Module) -> list[tuple[int, str]]:
    """(line, module) of every import, inside functions and ``TYPE_CHECKING`` blocks too; ``from
    workbench import x`` counts as ``workbench.x`` unless ``x`` is the version."""
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                out.append((node.lineno, "workbench.cli (relative)"))
            elif node.module == "workbench":
                out += [(node.lineno, "workbench" if a.name == "__version__" else f"workbench.{a.name}")
                        for a in node.names]
            elif node.module is not None:
                out.append((node.lineno, node.module))
    return out


@pytest.mark.parametrize("path", _modules())
def test_the_cli_imports_only_app_and_core(path: Path) -> None:
    bad = [(line, mod) for line, mod in _imported(_tree(path))
           if mod.startswith("workbench.") and not any(mod == a or mod.startswith(a + ".") for a in ALLOWED)]
    assert not bad, f"{path.name} imports layers the CLI must not: {bad}"
