"""Python-source backend: a typed expression -> a plain-Python expression string.

Mirrors :mod:`pss_spec.interp` exactly (same float operations in the same order):
``Convert`` multiplies by the integer numerator or by ``float(factor)``; ``/`` is IEEE
division (``_div``) unless the divisor is a nonzero constant; ``sqrt`` of a negative is NaN;
``sin``/``cos`` take degrees; ``min``/``max``/``abs`` are Python's; logic short-circuits.
Names map to Python identifiers through :class:`~pss_codegen.emit.Names`; a guard becomes a
call of its generated function with the names it reads, or (``inline``) its own expression.
"""

from __future__ import annotations

from collections.abc import Callable

from pss_spec.expr import BinOp, Call, Compare, Cond, Const, Convert, Expr, ExprVisitor, Logic, Name, Neg, Not

from .emit import literal

__all__ = ["PREC_ATOM", "PyExpr"]

# Python precedence levels (higher binds tighter)
PREC_COND, PREC_OR, PREC_AND, PREC_NOT, PREC_CMP = 1, 2, 3, 4, 5
PREC_ADD, PREC_MUL, PREC_UNARY, PREC_ATOM = 6, 7, 8, 9

Code = tuple[str, int]


def paren(code: Code, need: int) -> str:
    s, p = code
    return s if p >= need else f"({s})"


class PyExpr(ExprVisitor[Code]):
    """Renders an expression as Python source; ``name`` maps a Name node to its source."""

    def __init__(self, name: Callable[[Name], str], inline: Callable[[str], Expr] | None = None) -> None:
        self.name = name
        self.inline = inline  # when given, a guard is inlined as its expression
        self.temps = 0

    def render(self, e: Expr) -> str:
        return self.visit(e)[0]

    def visit_Const(self, e: Const) -> Code:
        s = literal(e.value)
        return s, (PREC_UNARY if s.startswith("-") else PREC_ATOM)

    def visit_Name(self, e: Name) -> Code:
        if e.kind == "guard" and self.inline is not None:
            return self.visit(self.inline(e.name))
        return self.name(e), PREC_ATOM

    def visit_Neg(self, e: Neg) -> Code:
        return "-" + paren(self.visit(e.operand), PREC_UNARY), PREC_UNARY

    def visit_Not(self, e: Not) -> Code:
        return "not " + paren(self.visit(e.operand), PREC_NOT), PREC_NOT

    def visit_BinOp(self, e: BinOp) -> Code:
        prec = PREC_ADD if e.op in "+-" else PREC_MUL
        a = paren(self.visit(e.lhs), prec)
        if e.op == "/" and not _nonzero_const(e.rhs):
            return f"_div({self.visit(e.lhs)[0]}, {self.visit(e.rhs)[0]})", PREC_ATOM
        b = paren(self.visit(e.rhs), prec + 1)
        return f"{a} {e.op} {b}", prec

    def visit_Compare(self, e: Compare) -> Code:
        a = paren(self.visit(e.lhs), PREC_CMP + 1)
        b = paren(self.visit(e.rhs), PREC_CMP + 1)
        return f"{a} {e.op} {b}", PREC_CMP

    def visit_Logic(self, e: Logic) -> Code:
        # an ``and`` inside an ``or`` is parenthesised for the reader (ruff RUF021)
        if e.op == "implies":
            a = paren(self.visit(e.lhs), PREC_NOT)
            b = paren(self.visit(e.rhs), PREC_AND + 1)
            return f"not {a} or {b}", PREC_OR
        if e.op == "and":
            return f"{paren(self.visit(e.lhs), PREC_AND)} and {paren(self.visit(e.rhs), PREC_AND + 1)}", PREC_AND
        lhs = self.visit(e.lhs)
        a = paren(lhs, PREC_AND + 1) if lhs[1] != PREC_OR else lhs[0]
        b = paren(self.visit(e.rhs), PREC_AND + 1)
        return f"{a} or {b}", PREC_OR

    def visit_Call(self, e: Call) -> Code:
        args = [self.visit(a)[0] for a in e.args]
        if e.func == "sqrt":
            self.temps += 1
            t = f"_t{self.temps}"
            return f"(sqrt({t}) if ({t} := {args[0]}) >= 0 else nan)", PREC_ATOM
        if e.func in ("sin", "cos"):
            return f"{e.func}(radians({args[0]}))", PREC_ATOM
        return f"{e.func}({', '.join(args)})", PREC_ATOM

    def visit_Cond(self, e: Cond) -> Code:
        c = paren(self.visit(e.cond), PREC_COND + 1)
        a = paren(self.visit(e.then), PREC_COND + 1)
        b = paren(self.visit(e.other), PREC_COND + 1)
        return f"{a} if {c} else {b}", PREC_COND

    def visit_Convert(self, e: Convert) -> Code:
        f = e.factor
        k = repr(f.numerator) if f.denominator == 1 else repr(float(f))
        return f"{paren(self.visit(e.operand), PREC_MUL)} * {k}", PREC_MUL


def _nonzero_const(e: Expr) -> bool:
    return isinstance(e, Const) and not isinstance(e.value, (bool, str)) and e.value != 0 and e.value == e.value
