"""Docstrings: every module of busplan and every public function, method, property and class has one.

Public: the name does not start with ``_``. Methods (properties included) count in public classes,
nested public classes too; dunder methods, property setters and deleters (the getter documents the
property) and functions or classes defined inside functions do not. Read from the source with
:mod:`ast`, so nothing is imported.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "busplan"

Definition = ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef


def _is_accessor(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    """A property's setter or deleter (``@name.setter``, ``@name.deleter``)."""
    return any(isinstance(d, ast.Attribute) and d.attr in ("setter", "deleter") for d in node.decorator_list)


def _undocumented(body: list[ast.stmt], prefix: str) -> list[tuple[int, str]]:
    """(line, qualified name) of the public definitions in ``body`` (a module's or a public class's)
    without a docstring, recursing into public classes only."""
    missing: list[tuple[int, str]] = []
    for node in body:
        if not isinstance(node, Definition) or node.name.startswith("_"):
            continue
        name = f"{prefix}{node.name}"
        if isinstance(node, ast.ClassDef):
            if ast.get_docstring(node) is None:
                missing.append((node.lineno, name))
            missing += _undocumented(node.body, f"{name}.")
        elif not _is_accessor(node) and ast.get_docstring(node) is None:
            missing.append((node.lineno, name))
    return missing


def test_every_module_and_public_definition_has_a_docstring() -> None:
    """Every .py file under src/busplan has a module docstring, and every public function, method,
    property and class in it (methods of public classes, nested ones included; no dunder methods, no
    definitions inside functions) has a docstring."""
    files = sorted(SRC.rglob("*.py"))
    assert files, f"no Python files under {SRC}"
    missing: list[str] = []
    for path in files:
        rel = path.relative_to(SRC.parents[1]).as_posix()
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        if ast.get_docstring(tree) is None:
            missing.append(f"{rel}:1 (module)")
        missing += [f"{rel}:{line} {name}" for line, name in _undocumented(tree.body, "")]
    assert not missing, f"{len(missing)} without a docstring:\n" + "\n".join(missing)
