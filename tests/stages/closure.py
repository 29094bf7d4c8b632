"""The import closure of a module inside the repository, by reading the source (AST): every project file that
running it can import (function-level imports included, parent packages' __init__.py too)."""
from __future__ import annotations

import ast
from pathlib import Path

PACKAGES = ("pipeline", "analysis")


def module_file(root: Path, name: str) -> Path | None:
    """The file of a dotted module name inside `root` (a module or a package's __init__.py), if any."""
    base = root.joinpath(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def _imported(path: Path) -> set[str]:
    """Dotted names that a file imports (for `from a import b` both `a` and `a.b`, which may be a module)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return {n for n in names if n.split(".")[0] in PACKAGES}


def closure(root: Path, module: str) -> set[Path]:
    """Every repository file that `python -m module` may import, relative to `root`."""
    todo, seen = [module], set()
    files: set[Path] = set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        parts = name.split(".")
        for k in range(1, len(parts) + 1):  # importing a.b.c runs a/__init__.py and a/b/__init__.py first
            path = module_file(root, ".".join(parts[:k]))
            if path is not None and path not in files:
                files.add(path)
                todo.extend(_imported(path))
    return {p.relative_to(root) for p in files}
