"""The package's layering, checked on every import statement (lazy ones inside functions included).

Layers, bottom to top: private helpers (``fastobstacle._*``, ``errors``, ``images``, ``parallel``) → ``geometry`` → the domains
(``depth``; ``obstacles`` and ``detection`` above it; ``io``) → ``viz`` and ``sim`` → ``eval`` and ``runtime``
→ ``train`` → ``cli``. A module may import its own subpackage and anything its subpackage is allowed below.
A new arrow that breaks the order fails here, naming the file, the line and the import.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "python" / "fastobstacle"

BASE = "_base"   # fastobstacle._core, _lazy, _validate, _onnx, _drawing, _report, errors, images, parallel
DOMAINS = {"geometry", "depth", "obstacles", "detection", "io"}

#: What each part of the package may import (besides itself).
ALLOWED: dict[str, set[str]] = {
    BASE: set(),
    "geometry": {BASE},
    "depth": {BASE, "geometry"},
    "obstacles": {BASE, "geometry", "depth"},
    "detection": {BASE, "geometry", "depth"},
    "io": {BASE, "geometry"},
    "viz": {BASE} | DOMAINS,
    "sim": {BASE} | DOMAINS,
    "eval": {BASE, "viz", "sim"} | DOMAINS,
    "runtime": {BASE, "viz", "sim"} | DOMAINS,
    "train": {BASE, "viz", "sim", "eval"} | DOMAINS,
    "cli": {BASE, "viz", "sim", "eval", "runtime", "train"} | DOMAINS,
}


def part_of(module: str) -> str | None:
    """The layer a dotted module name belongs to; None for the package root (it re-exports lazily)."""
    parts = module.split(".")
    if parts[0] != "fastobstacle":
        return None
    if len(parts) == 1:
        return None
    head = parts[1]
    if head.startswith("_") or head in ("errors", "images", "parallel"):
        return None if head == "__main__" else BASE
    return head


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path) -> list[tuple[int, str]]:
    """Every fastobstacle module imported by ``path`` (absolute or relative), with its line."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    me = module_name(path).split(".")
    package = me if path.name == "__init__.py" else me[:-1]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "fastobstacle"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "fastobstacle":
                continue
            if target == "fastobstacle":   # `from fastobstacle import sim, geometry, …`: the submodules
                found += [(node.lineno, f"fastobstacle.{a.name}") for a in node.names]
            else:
                found.append((node.lineno, target))
    return found


def violations() -> list[str]:
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        me = part_of(module_name(path))
        if me is None:
            continue
        for line, target in imports_of(path):
            them = part_of(target)
            if them is None:
                if target == "fastobstacle" and me != BASE:
                    bad.append(f"{path.relative_to(PACKAGE.parent)}:{line}: imports the package root")
                continue
            if them != me and them not in ALLOWED[me]:
                bad.append(f"{path.relative_to(PACKAGE.parent)}:{line}: {me} must not import {target} ({them})")
    return bad


def test_every_import_follows_the_layers():
    bad = violations()
    assert not bad, "layering broken:\n" + "\n".join(bad)


def test_every_subpackage_has_a_layer():
    for d in PACKAGE.iterdir():
        if d.is_dir() and (d / "__init__.py").exists():
            assert d.name in ALLOWED, f"{d.name}/ has no place in ALLOWED; add it with the layers it may import"


@pytest.mark.parametrize("source, expected", [
    ("from fastobstacle.viz import panels\n", "must not import fastobstacle.viz"),
    ("from ..eval import flights\n", "must not import fastobstacle.eval"),
    ("import fastobstacle.runtime.pipeline\n", "must not import fastobstacle.runtime"),
    ("def f():\n    from fastobstacle.cli import main\n", "must not import fastobstacle.cli"),
])
def test_the_check_catches_a_reverse_arrow(tmp_path, monkeypatch, source, expected):
    # A throw-away copy of one domain module with a reverse import added: the checker must name it.
    fake = tmp_path / "fastobstacle"
    (fake / "obstacles").mkdir(parents=True)
    (fake / "__init__.py").write_text("")
    (fake / "obstacles" / "__init__.py").write_text("")
    (fake / "obstacles" / "bad.py").write_text(source)
    monkeypatch.setattr(__import__(__name__), "PACKAGE", fake)
    found = violations()
    assert len(found) == 1 and expected in found[0] and "obstacles/bad.py" in found[0], found
