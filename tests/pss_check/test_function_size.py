"""No function in pss_check is longer than MAX_LINES lines (issue 11: "no function in pss_check over
~80 lines"). The length of a function is counted from its ``def`` line (decorators excluded) to its
last line, nested functions included in their enclosing one."""

from __future__ import annotations

import ast
from pathlib import Path

import pss_check

MAX_LINES = 80
ROOT = Path(pss_check.__file__).resolve().parent

#: Functions not yet split, "module.qualname" -> their length when this test was written. Each
#: entry is a debt: split the function and remove it here (the test fails on a stale entry, and on
#: an entry that grew, so the list only shrinks). Empty since explore._explore, compose.compositional,
#: compose.response_check and props.response_search were split (issue 11): keep it so.
ALLOWED: dict[str, int] = {}


def _functions(tree: ast.Module) -> list[tuple[str, int]]:
    """(qualname, length in lines) of every function and method of a module."""
    out: list[tuple[str, int]] = []

    def go(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = prefix + child.name
                assert child.end_lineno is not None
                out.append((name, child.end_lineno - child.lineno + 1))
                go(child, name + ".")
            elif isinstance(child, ast.ClassDef):
                go(child, prefix + child.name + ".")
            else:
                go(child, prefix)

    go(tree, "")
    return out


def function_lengths() -> dict[str, int]:
    """"module.qualname" -> length, for every module of pss_check (subpackages included)."""
    out: dict[str, int] = {}
    for path in sorted(ROOT.rglob("*.py")):
        module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for name, n in _functions(tree):
            out[f"{module}.{name}"] = n
    return out


def test_the_walker_measures_functions_methods_and_nested_ones() -> None:
    src = "def f():\n    def g():\n        return 1\n    return g\n\nclass C:\n    def m(self):\n        pass\n"
    assert _functions(ast.parse(src)) == [("f", 4), ("f.g", 2), ("C.m", 2)]


def test_no_function_over_the_limit() -> None:
    lengths = function_lengths()
    assert "check.run_check" in lengths  # the walk sees the package
    long = {name: n for name, n in lengths.items() if n > MAX_LINES and name not in ALLOWED}
    assert not long, (f"functions over {MAX_LINES} lines (split them around one concern each): "
                      + ", ".join(f"{k} ({v})" for k, v in sorted(long.items())))


def test_the_allow_list_only_shrinks() -> None:
    lengths = function_lengths()
    stale = sorted(name for name in ALLOWED if lengths.get(name, 0) <= MAX_LINES)
    assert not stale, f"split (or gone): remove from ALLOWED: {', '.join(stale)}"
    grown = sorted(f"{k} ({lengths[k]} > {v})" for k, v in ALLOWED.items() if lengths[k] > v)
    assert not grown, f"allowed functions grew: {', '.join(grown)}"
