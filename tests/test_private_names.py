"""No module uses a private name (``_x``) of another module: neither ``from m import _x``,
nor ``m._x`` on an imported module, nor ``obj._x`` of a name the module does not define
itself (``self._x`` and ``cls._x`` are the object's own). Parsed with ``ast``, no imports.

``KNOWN`` would list allowed exceptions; it is empty (the last seven uses were made
public names), and no new one may come.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("gcs", "sitl_sim")
KNOWN: set[tuple[str, str]] = set()
STDLIB_API = {("os", "_exit"), ("sys", "_getframe")}
"""Underscored names that are the standard library's public API."""


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _own_names(tree: ast.Module) -> set[str]:
    """Names this module defines: functions, classes, assigned attributes and names."""
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            out.add(node.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            out.add(node.attr)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            out.add(node.target.id)
    return out


def private_uses(path: Path) -> list[tuple[int, str]]:
    """(line, name) of every private name of another module this file uses."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    modules = {
        (a.asname or a.name).split(".")[0]
        for node in ast.walk(tree)
        if isinstance(node, ast.Import)
        for a in node.names
    }
    modules |= {
        a.asname or a.name
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom)
        for a in node.names
        if a.name[:1].islower() and not _private(a.name)
    }
    own = _own_names(tree)
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0:
            out += [(node.lineno, a.name) for a in node.names if _private(a.name)]
        elif isinstance(node, ast.Attribute) and _private(node.attr):
            base = node.value
            if isinstance(base, ast.Name) and base.id in ("self", "cls"):
                continue
            if isinstance(base, ast.Name) and (base.id, node.attr) in STDLIB_API:
                continue
            of_module = isinstance(base, ast.Name) and base.id in modules
            if of_module or node.attr not in own:
                out.append((node.lineno, node.attr))
    return out


def test_no_module_uses_a_private_name_of_another() -> None:
    found = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            found += [
                f"{rel}:{line}: {name}"
                for line, name in private_uses(path)
                if (rel, name) not in KNOWN
            ]
    assert not found, "private names of other modules used:\n" + "\n".join(found)


def test_the_check_sees_each_kind_of_use(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text(
        "from gcs.core.fleet import _x\n"
        "import gcs.link.commands as commands\n"
        "commands._y\n"
        "def f(core):\n"
        "    return core._link()\n"
        "class C:\n"
        "    def _own(self):\n"
        "        return self._z, other()._own\n",
        encoding="utf-8",
    )
    assert private_uses(bad) == [(1, "_x"), (3, "_y"), (5, "_link")]
