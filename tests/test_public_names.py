"""Public names only across sub-packages: no module of ``pipeline`` imports a private (``_name``) object
from another sub-package; what another concern needs is part of that concern's public interface."""

from __future__ import annotations

import ast
from pathlib import Path

import pipeline

ROOT = Path(pipeline.__file__).resolve().parent


def _subpackage(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_no_private_import_across_subpackages():
    found = []
    for f in sorted(ROOT.rglob("*.py")):
        rel = f.relative_to(ROOT.parent).with_suffix("")
        me = ".".join(rel.parts)
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.ImportFrom) or node.module is None:
                continue
            if node.level:   # relative: resolve against this module's package
                package = (me if f.name == "__init__.py" else me.rsplit(".", 1)[0]).split(".")
                target = ".".join(package[:len(package) - node.level + 1] + [node.module])
            else:
                target = node.module
            if not target.startswith("pipeline.") or _subpackage(target) == _subpackage(me):
                continue
            private = [a.name for a in node.names if a.name.startswith("_")]
            if private:
                found.append(f"{rel}.py:{node.lineno}: from {target} import {', '.join(private)}")
    assert not found, "\n".join(found)
