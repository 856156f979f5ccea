"""Every backend visitor implements every AST node type: the code generators' by name, and every
other ExprVisitor subclass of pss_spec, pss_codegen and pss_check, found by walking the packages
(the statement visitors' completeness test is tests/pss_spec/test_visitors.py)."""

from __future__ import annotations

import pytest

from pss_codegen.npexpr import NpExpr
from pss_codegen.pyexpr import PyExpr
from pss_spec.expr import NODE_TYPES, ExprVisitor
from tests.subclasses import project_subclasses


def _expr_visitors() -> list[type]:
    return project_subclasses(ExprVisitor)


@pytest.mark.parametrize("backend", [PyExpr, NpExpr])
@pytest.mark.parametrize("node", NODE_TYPES, ids=lambda t: t.__name__)
def test_backend_handles_node_type(backend: type, node: type) -> None:
    assert callable(getattr(backend, f"visit_{node.__name__}", None)), f"{backend.__name__} lacks visit_{node.__name__}"


@pytest.mark.parametrize("visitor", _expr_visitors(), ids=lambda c: f"{c.__module__}.{c.__qualname__}")
def test_every_expression_visitor_handles_every_node_type(visitor: type) -> None:
    missing = [t.__name__ for t in NODE_TYPES if not callable(getattr(visitor, f"visit_{t.__name__}", None))]
    assert missing == [], f"{visitor.__qualname__} lacks visit_{', visit_'.join(missing)}"


def test_the_known_expression_visitors_are_found() -> None:
    names = {f"{c.__module__}.{c.__qualname__}" for c in _expr_visitors()}
    assert {"pss_spec.interp._Eval", "pss_spec.printer._Printer", "pss_spec.resolve._Resolver",
            "pss_check.engine.vec.VecEval", "pss_check.engine.abstract.SymTick", "pss_check.engine.solver.Z3Expr",
            "pss_codegen.pyexpr.PyExpr", "pss_codegen.npexpr.NpExpr"} <= names
