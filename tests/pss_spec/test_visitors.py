"""The statement visitor (pss_spec.model.StmtVisitor): every backend implements every statement
form, dispatch is by the node's class, and an unknown node or a missing method is a clear error
(the expression visitors' completeness test is tests/pss_codegen/test_visitors.py)."""

from __future__ import annotations

import importlib
import typing

import pytest

from pss_spec.model import STMT_TYPES, Apply, Assign, If, Loc, Stmt, StmtVisitor
from tests.subclasses import project_subclasses

#: the statement-executing backends ported to the visitor (module, class); every other
#: subclass found in the packages is checked too
BACKENDS = [
    ("pss_spec.interp", "Executor"),
    ("pss_check.engine.vec", "_VecExec"),
    ("pss_check.engine.abstract", "SymTick"),
    ("pss_codegen.scalar", "_Scalar"),
    ("pss_codegen.batch", "_Batch"),
    ("pss_check.export_promela", "StmtWriter"),
]


def _all_subclasses() -> list[type]:
    return project_subclasses(StmtVisitor)


def _backends() -> list[type]:
    named = [getattr(importlib.import_module(m), c) for m, c in BACKENDS]
    return named + [c for c in _all_subclasses() if c not in named]


def test_stmt_types_are_the_stmt_union() -> None:
    assert typing.get_args(Stmt) == STMT_TYPES


@pytest.mark.parametrize("backend", _backends(), ids=lambda c: f"{c.__module__}.{c.__qualname__}")
@pytest.mark.parametrize("node", STMT_TYPES, ids=lambda t: t.__name__)
def test_backend_handles_statement_form(backend: type, node: type) -> None:
    assert issubclass(backend, StmtVisitor)
    assert callable(getattr(backend, f"visit_{node.__name__}", None)), f"{backend.__name__} lacks visit_{node.__name__}"


def test_every_named_backend_is_a_statement_visitor() -> None:
    found = _all_subclasses()
    for m, c in BACKENDS:
        assert getattr(importlib.import_module(m), c) in found


LOC = Loc("<test>", 1, 1)


class _Trace(StmtVisitor[str]):
    """Records the visits, with the context (the nesting path)."""

    def __init__(self) -> None:
        self.seen: list[str] = []

    def visit_Assign(self, s: Assign, ctx: str) -> None:
        self.seen.append(f"{ctx}:set {s.target}")

    def visit_Apply(self, s: Apply, ctx: str) -> None:
        self.seen.append(f"{ctx}:apply {s.output}")

    def visit_If(self, s: If, ctx: str) -> None:
        self.seen.append(f"{ctx}:if")
        for k, (_c, body) in enumerate(s.branches):
            self.visit_body(body, f"{ctx}/b{k}")
        self.visit_body(s.orelse, f"{ctx}/else")


def test_dispatch_by_class_in_order_with_the_context() -> None:
    from pss_spec.expr import Const

    a = Assign("c", "var", Const(1), LOC)
    body: tuple[Stmt, ...] = (a, If(((Const(True), (Apply("y1", LOC),)),), (a,), LOC), Apply("y2", LOC))
    t = _Trace()
    t.visit_body(body, "r")
    assert t.seen == ["r:set c", "r:if", "r/b0:apply y1", "r/else:set c", "r:apply y2"]


def test_an_unknown_node_is_a_clear_error() -> None:
    class Loop:
        pass

    with pytest.raises(NotImplementedError, match=r"_Trace: Loop is not a statement form \(Assign, Apply, If\)"):
        _Trace().visit_stmt(Loop(), "r")  # type: ignore[arg-type]


def test_a_missing_method_is_a_clear_error() -> None:
    class NoIf(StmtVisitor[None]):
        def visit_Assign(self, s: Assign, ctx: None) -> None:
            pass

    with pytest.raises(NotImplementedError, match="NoIf has no visit_If"):
        NoIf().visit_stmt(If((), (), LOC), None)
