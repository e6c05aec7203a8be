"""The workbench modules a portable FMU carries: found by their imports, copied under a new package name.

:func:`bundle_modules` finds the workbench modules some root modules need
(themselves, what they import, transitively, and their packages), reading
their import statements; :func:`write_bundle` copies them into a folder as a
package of another name, their imports rewritten, so that the copy inside an
FMU runs apart from an installed workbench.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

from workbench.errors import FMUError

__all__ = ["bundle_modules", "write_bundle", "rewrite_imports"]

_PACKAGE_DIR = Path(__file__).resolve().parents[1]  # .../workbench


def _module_file(name: str) -> Path | None:
    parts = name.split(".")
    if parts[0] != "workbench":
        return None
    base = _PACKAGE_DIR.joinpath(*parts[1:])
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    f = base.with_suffix(".py")
    return f if f.is_file() else None


def _imports(path: Path, module: str) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    pkg = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            found.add(mod)
            found.update(f"{mod}.{a.name}" for a in node.names)
    return {m for m in found if m.split(".")[0] == "workbench" and _module_file(m) is not None}


def bundle_modules(*root_modules: str) -> dict[str, Path]:
    """The workbench modules ``root_modules`` need: themselves, what they import (transitively), their packages.

    Returns
    -------
    dict
        Module name -> source file.
    """
    todo, out = list(root_modules), {}
    root_module = ", ".join(root_modules)
    while todo:
        m = todo.pop()
        if m in out:
            continue
        f = _module_file(m)
        if f is None:
            raise FMUError(f"{root_module}: import {m}: a module of the workbench package")
        out[m] = f
        parts = m.split(".")
        todo.extend(".".join(parts[:k]) for k in range(1, len(parts)))
        todo.extend(_imports(f, m))
    return dict(sorted(out.items()))


_IMPORT_WORD = re.compile(r"(?<![\w.])workbench(?=\.|\s|$|,)")


def _rewrite(source: str, new_name: str) -> str:
    tree = ast.parse(source)
    lines = source.splitlines(keepends=True)
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)) and not getattr(node, "level", 0):
            for ln in range(node.lineno - 1, node.end_lineno or node.lineno):
                lines[ln] = _IMPORT_WORD.sub(new_name, lines[ln])
    return "".join(lines)


def rewrite_imports(source: str, new_name: str) -> str:
    """``source`` with its absolute imports of the workbench renamed to the package ``new_name``."""
    return _rewrite(source, new_name)


def write_bundle(modules: dict[str, Path], dest: Path, new_name: str) -> None:
    """Copy ``modules`` (from :func:`bundle_modules`) into ``dest/new_name``, their imports of the workbench renamed."""
    for name, f in modules.items():
        rel = Path(*name.split(".")[1:])
        target = dest / new_name / (rel / "__init__.py" if f.name == "__init__.py" else rel.with_suffix(".py"))
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(_rewrite(f.read_text(), new_name))
