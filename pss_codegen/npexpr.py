"""numpy-source backend: a typed expression -> a numpy expression over whole lanes.

Every operand may be an array (one element per vehicle) or a Python scalar (parameters,
constants), so the rendering uses only operations defined on both: ``&``/``|`` on
comparisons, ``np.logical_not``, ``np.where`` for ``if``/``min``/``max`` (mirroring
Python's ``min(a, b) == (b if b < a else a)`` exactly, NaN included), ``np.true_divide``
for ``/`` (IEEE, never raising, run under ``np.errstate(all="ignore")``). Both sides of a
logic operator are evaluated: they have no side effects and cannot raise.
"""

from __future__ import annotations

from collections.abc import Callable

from pss_spec.expr import BinOp, Call, Compare, Cond, Const, Convert, Expr, ExprVisitor, Logic, Name, Neg, Not

from .emit import literal
from .pyexpr import _nonzero_const

__all__ = ["NpExpr"]

# precedence levels for the operators used here (Python's table)
PREC_CMP, PREC_OR, PREC_AND, PREC_ADD, PREC_MUL, PREC_UNARY, PREC_ATOM = 1, 2, 3, 4, 5, 6, 7

Code = tuple[str, int]


def paren(code: Code, need: int) -> str:
    s, p = code
    return s if p >= need else f"({s})"


class NpExpr(ExprVisitor[Code]):
    """Renders an expression as numpy source; ``name`` maps a Name node to its source."""

    def __init__(self, name: Callable[[Name], str], modes: tuple[str, ...] = ()) -> None:
        self.name = name
        self.modes = modes

    def render(self, e: Expr) -> str:
        return self.visit(e)[0]

    def visit_Const(self, e: Const) -> Code:
        if isinstance(e.value, str):  # a mode name: its index in MODES
            return repr(self.modes.index(e.value)), PREC_ATOM
        s = literal(e.value)
        if s in ("nan", "inf", "-inf"):
            s = s.replace("nan", "np.nan").replace("inf", "np.inf")
        return s, (PREC_UNARY if s.startswith("-") else PREC_ATOM)

    def visit_Name(self, e: Name) -> Code:
        return self.name(e), PREC_ATOM

    def visit_Neg(self, e: Neg) -> Code:
        return "-" + paren(self.visit(e.operand), PREC_UNARY), PREC_UNARY

    def visit_Not(self, e: Not) -> Code:
        return f"np.logical_not({self.render(e.operand)})", PREC_ATOM

    def visit_BinOp(self, e: BinOp) -> Code:
        if e.op == "/" and not _nonzero_const(e.rhs):
            return f"np.true_divide({self.render(e.lhs)}, {self.render(e.rhs)})", PREC_ATOM
        prec = PREC_ADD if e.op in "+-" else PREC_MUL
        a = paren(self.visit(e.lhs), prec)
        b = paren(self.visit(e.rhs), prec + 1)
        return f"{a} {e.op} {b}", prec

    def visit_Compare(self, e: Compare) -> Code:
        a = paren(self.visit(e.lhs), PREC_CMP + 1)
        b = paren(self.visit(e.rhs), PREC_CMP + 1)
        return f"{a} {e.op} {b}", PREC_CMP

    def visit_Logic(self, e: Logic) -> Code:
        if e.op == "implies":
            a = f"np.logical_not({self.render(e.lhs)})"
            return f"{a} | {paren(self.visit(e.rhs), PREC_OR + 1)}", PREC_OR
        prec, op = (PREC_AND, "&") if e.op == "and" else (PREC_OR, "|")
        a = paren(self.visit(e.lhs), prec)
        b = paren(self.visit(e.rhs), prec + 1)
        return f"{a} {op} {b}", prec

    def visit_Call(self, e: Call) -> Code:
        args = [self.render(a) for a in e.args]
        f = e.func
        if f == "abs":
            return f"np.abs({args[0]})", PREC_ATOM
        if f == "sqrt":  # IEEE sqrt: NaN for a negative, like the interpreter
            return f"np.sqrt({args[0]})", PREC_ATOM
        if f in ("sin", "cos"):
            return f"_{f}_deg({args[0]})", PREC_ATOM
        a, b = args
        op = "<" if f == "min" else ">"
        return f"np.where({b} {op} {a}, {b}, {a})", PREC_ATOM

    def visit_Cond(self, e: Cond) -> Code:
        return f"np.where({self.render(e.cond)}, {self.render(e.then)}, {self.render(e.other)})", PREC_ATOM

    def visit_Convert(self, e: Convert) -> Code:
        f = e.factor
        k = repr(f.numerator) if f.denominator == 1 else repr(float(f))
        return f"{paren(self.visit(e.operand), PREC_MUL)} * {k}", PREC_MUL
