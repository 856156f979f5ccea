"""Typed AST -> expression text (for summaries, messages and generated comments)."""

from __future__ import annotations

from .expr import BinOp, Call, Compare, Cond, Const, Convert, Expr, ExprVisitor, Logic, Name, Neg, Not

__all__ = ["show"]

_PREC = {"implies": 1, "or": 2, "and": 3, "not": 4, "cmp": 5, "+": 6, "-": 6, "*": 7, "/": 7, "neg": 8, "atom": 9}


class _Printer(ExprVisitor[tuple[str, int]]):
    def wrap(self, e: Expr, prec: int) -> str:
        text, p = self.visit(e)
        return f"({text})" if p < prec else text

    def visit_Const(self, e: Const) -> tuple[str, int]:
        if isinstance(e.value, bool):
            return ("true" if e.value else "false"), _PREC["atom"]
        text = e.text or repr(e.value)
        if e.ty is not None and e.ty.numeric and not e.ty.unit.dimensionless:
            return f"{text} {e.ty.unit}", _PREC["atom"]
        return str(text), _PREC["atom"]

    def visit_Name(self, e: Name) -> tuple[str, int]:
        if e.kind == "pre":
            return f"pre({e.name})", _PREC["atom"]
        if e.kind == "raw":
            return f"input({e.name})", _PREC["atom"]
        return e.name, _PREC["atom"]

    def visit_Neg(self, e: Neg) -> tuple[str, int]:
        return "-" + self.wrap(e.operand, _PREC["neg"]), _PREC["neg"]

    def visit_Not(self, e: Not) -> tuple[str, int]:
        return "not " + self.wrap(e.operand, _PREC["not"]), _PREC["not"]

    def visit_BinOp(self, e: BinOp) -> tuple[str, int]:
        p = _PREC[e.op]
        return f"{self.wrap(e.lhs, p)} {e.op} {self.wrap(e.rhs, p + 1)}", p

    def visit_Compare(self, e: Compare) -> tuple[str, int]:
        p = _PREC["cmp"]
        return f"{self.wrap(e.lhs, p + 1)} {e.op} {self.wrap(e.rhs, p + 1)}", p

    def visit_Logic(self, e: Logic) -> tuple[str, int]:
        p = _PREC[e.op]
        if e.op == "implies":
            return f"{self.wrap(e.lhs, p + 1)} implies {self.wrap(e.rhs, p)}", p
        return f"{self.wrap(e.lhs, p)} {e.op} {self.wrap(e.rhs, p + 1)}", p

    def visit_Call(self, e: Call) -> tuple[str, int]:
        return f"{e.func}({', '.join(self.visit(a)[0] for a in e.args)})", _PREC["atom"]

    def visit_Cond(self, e: Cond) -> tuple[str, int]:
        return f"if {self.visit(e.cond)[0]} then {self.visit(e.then)[0]} else {self.visit(e.other)[0]}", 0

    def visit_Convert(self, e: Convert) -> tuple[str, int]:
        f = e.factor
        factor = str(f.numerator) if f.denominator == 1 else f"({f.numerator}/{f.denominator})"
        return f"{self.wrap(e.operand, _PREC['*'])} * {factor}", _PREC["*"]


def show(e: Expr) -> str:
    """Readable text of an expression; unit conversions appear as exact factors."""
    return _Printer().visit(e)[0]
