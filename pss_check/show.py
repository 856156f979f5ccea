"""A canonical, readable printer of resolved expressions (used in findings and as atom keys)."""

from __future__ import annotations

from pss_spec.expr import (
    BinOp,
    Call,
    Compare,
    Cond,
    Const,
    Convert,
    Expr,
    ExprVisitor,
    Logic,
    Name,
    Neg,
    Not,
)

__all__ = ["Show", "show"]


class Show(ExprVisitor[str]):
    def visit_Const(self, e: Const) -> str:
        if isinstance(e.value, bool):
            return "true" if e.value else "false"
        return str(e.value) if not e.text else e.text

    def visit_Name(self, e: Name) -> str:
        if e.kind == "pre":
            return f"pre({e.name})"
        if e.kind == "raw":
            return f"input({e.name})"
        return e.name

    def visit_Neg(self, e: Neg) -> str:
        return f"-{self.visit(e.operand)}"

    def visit_Not(self, e: Not) -> str:
        return f"not {self.visit(e.operand)}"

    def visit_BinOp(self, e: BinOp) -> str:
        return f"({self.visit(e.lhs)} {e.op} {self.visit(e.rhs)})"

    def visit_Compare(self, e: Compare) -> str:
        return f"{self.visit(e.lhs)} {e.op} {self.visit(e.rhs)}"

    def visit_Logic(self, e: Logic) -> str:
        return f"({self.visit(e.lhs)} {e.op} {self.visit(e.rhs)})"

    def visit_Call(self, e: Call) -> str:
        return f"{e.func}({', '.join(self.visit(a) for a in e.args)})"

    def visit_Cond(self, e: Cond) -> str:
        return f"(if {self.visit(e.cond)} then {self.visit(e.then)} else {self.visit(e.other)})"

    def visit_Convert(self, e: Convert) -> str:
        return self.visit(e.operand)


_SHOW = Show()


def show(e: Expr) -> str:
    return _SHOW.visit(e)
