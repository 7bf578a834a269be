"""The shape of the code: no function of the core (src/fxval), the realtime side (realtime/) or the
reference side (reference/) is longer than 60 lines (issue 13). A function's length is its whole span,
decorators excluded, from its ``def`` to its last line, nested functions and classes included."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TREES = ("src/fxval", "realtime", "reference")
MAX_LINES = 60


def function_lengths(source: str, filename: str = "<source>") -> list[tuple[int, int, str]]:
    """(lines, first line, qualified name) of every function in ``source``, nested ones too."""
    found = []

    def visit(node, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                found.append((child.end_lineno - child.lineno + 1, child.lineno, prefix + child.name))
                visit(child, f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(source, filename), "")
    return found


def too_long(root: Path = ROOT, limit: int = MAX_LINES) -> list[str]:
    """'path:line name (N lines)' of each function longer than ``limit`` lines, longest first."""
    rows = []
    for tree in TREES:
        for path in sorted((root / tree).rglob("*.py")):
            rel = path.relative_to(root)
            for lines, line, name in function_lengths(path.read_text(encoding="utf-8"), str(rel)):
                if lines > limit:
                    rows.append((lines, f"{rel}:{line} {name} ({lines} lines)"))
    return [text for _, text in sorted(rows, reverse=True)]


def test_no_function_is_longer_than_60_lines():
    assert too_long() == []


def test_the_checker_measures_whole_functions_nested_ones_included():
    body = "\n".join(f"    x{i} = {i}" for i in range(59))
    nested = "\n".join(f"            x{i} = {i}" for i in range(59))
    source = f"def fits():\n{body}\n\n\ndef outer():\n    class Inner:\n        def method(self):\n{nested}\n"
    lengths = {name: lines for lines, _, name in function_lengths(source)}
    assert lengths == {"fits": 60, "outer": 62, "outer.Inner.method": 60}


def test_the_checker_fails_a_function_that_grows_past_60_lines(tmp_path):
    (tmp_path / "src" / "fxval").mkdir(parents=True)
    for tree in TREES[1:]:
        (tmp_path / tree).mkdir()
    body = "\n".join(f"    x{i} = {i}" for i in range(60))
    (tmp_path / "realtime" / "grown.py").write_text(f"@decorated\ndef grown():\n{body}\n")
    assert too_long(tmp_path) == ["realtime/grown.py:2 grown (61 lines)"]


@pytest.mark.parametrize("tree", TREES)
def test_every_tree_is_read(tree):
    assert any((ROOT / tree).rglob("*.py")), tree
