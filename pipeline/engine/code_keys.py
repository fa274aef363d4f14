"""The code part of a stage's key: the hash of the syntax tree (docstrings and type-checking imports left
out) of every project module a stage imports, directly or not."""

from __future__ import annotations

import ast
import hashlib
from functools import lru_cache
from pathlib import Path

from pipeline.engine.declarations import PROJECT_ROOT

PROJECT_PACKAGES = ("pipeline", "stages")


def _module_file(name: str) -> Path | None:
    """The source file of a project module name, or None when the name is not a project module."""
    if name.split(".")[0] not in PROJECT_PACKAGES:
        return None
    base = PROJECT_ROOT.joinpath(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def _source(name: str, path: Path) -> tuple[frozenset[str], str]:
    """(project modules the module's source imports, sha256 of its code), memoised per file version."""
    stat = path.stat()
    return _parsed(name, path, stat.st_mtime_ns, stat.st_size)


def _without_docstrings(tree: ast.Module) -> ast.Module:
    """The tree with every module, class and function docstring removed (in place)."""
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            first = node.body[0] if node.body else None
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                if isinstance(first.value.value, str):
                    node.body = node.body[1:] or [ast.Pass()]
    return tree


def _without_type_checking(tree: ast.Module) -> ast.Module:
    """The tree without its top-level `if TYPE_CHECKING:` blocks (in place): an import for annotations
    only (a stage's Context) runs nothing, so it neither enters the closure nor the hash."""
    tree.body = [
        node
        for node in tree.body
        if not (
            isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"
        )
    ]
    return tree


@lru_cache(maxsize=None)
def _parsed(name: str, path: Path, mtime_ns: int, size: int) -> tuple[frozenset[str], str]:
    """_source: the imports at any depth of the code (static, via ast), and the hash of the syntax tree
    without docstrings or line numbers, so that editing a comment, a docstring or the layout reruns
    nothing while any change to what the code does reruns its stages."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = _without_type_checking(ast.parse(path.read_text(), str(path)))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{parent}.{base}" if base else parent
            found.add(base)
            found |= {f"{base}.{a.name}" for a in node.names}  # `from pipeline import dataset` names a module
    out = set()
    for mod in found:
        parts = mod.split(".")
        out |= {".".join(parts[:i]) for i in range(1, len(parts) + 1) if _module_file(".".join(parts[:i]))}
    code = hashlib.sha256(ast.dump(_without_docstrings(tree)).encode()).hexdigest()
    return frozenset(out), code


def code_closure(name: str) -> dict[str, str]:
    """Code hash (see _parsed) of `name` and of every project module it imports, directly or not, keyed
    by the file's path relative to the project root."""
    seen, stack, files = set(), [name], {}
    while stack:
        mod = stack.pop()
        if mod in seen:
            continue
        seen.add(mod)
        path = _module_file(mod)
        imports, files[str(path.relative_to(PROJECT_ROOT))] = _source(mod, path)
        stack.extend(imports - seen)
    return dict(sorted(files.items()))
