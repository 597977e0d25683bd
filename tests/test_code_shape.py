"""Size limits of the source: a module stays under 600 lines and a function under 80.

A function may be longer only if its docstring says why on a line that starts with
``Long because``; a module, likewise, in its docstring.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80
REASON = "Long because"
FILES = sorted(p for p in SRC.rglob("*.py"))


def _has_reason(node: ast.AST) -> bool:
    doc = ast.get_docstring(node) or ""  # type: ignore[arg-type]
    return any(line.strip().startswith(REASON) for line in doc.splitlines())


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(SRC)))
def test_module_and_function_sizes(path):
    tree = ast.parse(path.read_text(), str(path))
    problems = []
    lines = len(path.read_text().splitlines())
    if lines > MAX_MODULE_LINES and not _has_reason(tree):
        problems.append(f"module has {lines} lines (> {MAX_MODULE_LINES})")
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            length = node.end_lineno - node.lineno + 1
            if length > MAX_FUNCTION_LINES and not _has_reason(node):
                problems.append(f"{node.name} (line {node.lineno}) has {length} lines")
    assert not problems, f"{path.relative_to(SRC)}: " + "; ".join(problems)
