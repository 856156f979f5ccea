"""The z3 layer: the only module of pss_check that imports z3.

It owns solver construction (fixed seed, timeout), the satisfiability calls (``unknown``
becomes :data:`UNKNOWN`, a reported verdict, never an exception), and the z3 backend of the
expression AST (:class:`Z3Expr`, a visitor dispatched by node class name).

Reals are z3 reals (exact rationals): ``sqrt`` is encoded exactly with a fresh non-negative
root ``r`` constrained by ``r*r == arg`` (non-linear real arithmetic, decided by nlsat),
``abs/min/max`` and ``if`` become ``If`` terms, and ``/`` is z3's real division (x/0 is an
unconstrained value; the checker never divides by an input in the packaged specs).
``sin/cos`` have no exact encoding: they are treated as fresh values in [-1, 1], a sound
over-approximation that is reported when used.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import z3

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
from pss_spec.model import Spec

__all__ = [
    "SAT",
    "UNKNOWN",
    "UNSAT",
    "Solver",
    "Term",
    "Z3Expr",
    "conj",
    "disj",
    "enumerate_classes",
    "eq_value",
    "model_for",
    "neg",
    "strict_margin",
    "term_bool",
    "timeout_ms_default",
]

SAT = "sat"
UNSAT = "unsat"
UNKNOWN = "unknown"

#: Fixed seeds: every run of the checker asks z3 the same questions in the same way.
SEED = 0
timeout_ms_default = 10_000

Term = Any  # an opaque z3 expression; only this module looks inside


def conj(ts: Iterable[Term]) -> Term:
    ts = list(ts)
    return z3.And(*ts) if ts else z3.BoolVal(True)


def disj(ts: Iterable[Term]) -> Term:
    ts = list(ts)
    return z3.Or(*ts) if ts else z3.BoolVal(False)


def neg(t: Term) -> Term:
    return z3.Not(t)


def term_bool(v: bool) -> Term:
    return z3.BoolVal(bool(v))


def _num(v: float | int | bool | Fraction) -> Term:
    if isinstance(v, bool):
        return z3.BoolVal(v)
    if isinstance(v, int):
        return z3.IntVal(v)
    if isinstance(v, Fraction):
        return z3.RealVal(f"{v.numerator}/{v.denominator}")
    return z3.RealVal(Fraction(v).limit_denominator(10**12) if abs(v) < 1e12 else v)


def _real(t: Term) -> Term:
    return z3.ToReal(t) if z3.is_int(t) else t


class Solver:
    """A z3 solver with the checker's fixed seed and timeout."""

    def __init__(self, timeout_ms: int = timeout_ms_default) -> None:
        self._s = z3.Solver()
        self._s.set("random_seed", SEED)
        self._s.set("timeout", int(timeout_ms))
        z3.set_param("smt.random_seed", SEED)

    def add(self, *ts: Term) -> None:
        self._s.add(*ts)

    def push(self) -> None:
        self._s.push()

    def pop(self) -> None:
        self._s.pop()

    def check(self, *assumptions: Term) -> str:
        """``sat``, ``unsat`` or ``unknown`` (timeout, incomplete theory)."""
        r = self._s.check(*assumptions)
        if r == z3.sat:
            return SAT
        if r == z3.unsat:
            return UNSAT
        return UNKNOWN

    def model_values(self, symbols: Mapping[str, Term]) -> dict[str, float | int | bool]:
        """The last model's values for ``symbols`` (name -> z3 constant), as Python numbers;
        symbols the model leaves free get no entry."""
        m = self._s.model()
        out: dict[str, float | int | bool] = {}
        for name, sym in symbols.items():
            v = m.eval(sym, model_completion=False)
            if z3.eq(v, sym):
                continue
            out[name] = _py(v)
        return out

    def eval_bool(self, t: Term) -> bool:
        return z3.is_true(self._s.model().eval(t, model_completion=True))


def _py(v: Term) -> float | int | bool:
    if z3.is_true(v):
        return True
    if z3.is_false(v):
        return False
    if z3.is_int_value(v):
        return int(v.as_long())
    if z3.is_rational_value(v):
        return float(Fraction(v.numerator_as_long(), v.denominator_as_long()))
    if z3.is_algebraic_value(v):
        return float(v.approx(20).as_decimal(20).rstrip("?"))
    raise TypeError(f"cannot read z3 value {v}")  # pragma: no cover


@dataclass
class Z3Expr(ExprVisitor[Term]):
    """The z3 backend: translate a resolved expression over a spec's inputs to a z3 term.

    ``env`` maps names (inputs, and optionally vars/channels/anything else) to z3 terms;
    inputs missing from ``env`` get fresh symbols (``symbols``) constrained to their declared
    range (``side``: side conditions, also the sqrt roots). Parameters are constants; a
    derived signal is its expression. ``over_approx`` lists what was over-approximated.
    """

    spec: Spec
    env: dict[str, Term] = field(default_factory=dict)
    symbols: dict[str, Term] = field(default_factory=dict)
    side: list[Term] = field(default_factory=list)
    over_approx: list[str] = field(default_factory=list)
    _derived: dict[str, Term] = field(default_factory=dict)
    _fresh: int = 0

    def input_symbol(self, name: str) -> Term:
        if name in self.env:
            return self.env[name]
        if name not in self.symbols:
            inp = self.spec.input_by_name[name]
            base = inp.type.base
            if base == "bool":
                s = z3.Bool(name)
            elif base == "int":
                s = z3.Int(name)
            else:
                s = z3.Real(name)
            self.symbols[name] = s
            if inp.range is not None and base != "bool":
                lo, hi = inp.range
                self.side.append(s >= _num(lo))
                self.side.append(s <= _num(hi))
        return self.symbols[name]

    def free_symbol(self, sort: str, hint: str) -> Term:
        self._fresh += 1
        name = f"{hint}!{self._fresh}"
        return {"bool": z3.Bool, "int": z3.Int}.get(sort, z3.Real)(name)

    def visit_Const(self, e: Const) -> Term:
        if isinstance(e.value, str):
            return z3.IntVal(self.spec.modes.index(e.value))
        return _num(e.value)

    def visit_Name(self, e: Name) -> Term:
        k = e.kind
        if e.name in self.env and k not in ("param", "mode_const"):
            return self.env[e.name]
        if k == "param":
            return _num(self.spec.param_by_name[e.name].value)
        if k in ("input", "raw"):
            return self.input_symbol(e.name)
        if k == "derived":
            if e.name not in self._derived:
                self._derived[e.name] = self.visit(self.spec.derived_by_name[e.name].expr)
            return self._derived[e.name]
        if k == "guard":
            return self.visit(self.spec.guard_by_name[e.name].expr)
        if k == "mode_const":
            return z3.IntVal(self.spec.modes.index(e.name))
        sort = e.ty.base if e.ty is not None else "real"
        sym = self.free_symbol(sort if sort != "mode" else "int", f"{k}:{e.name}")
        self.env[e.name] = sym
        return sym

    def visit_Neg(self, e: Neg) -> Term:
        return -self.visit(e.operand)

    def visit_Not(self, e: Not) -> Term:
        return z3.Not(self.visit(e.operand))

    def visit_BinOp(self, e: BinOp) -> Term:
        a = self.visit(e.lhs)
        b = self.visit(e.rhs)
        if e.op == "+":
            return a + b
        if e.op == "-":
            return a - b
        if e.op == "*":
            return a * b
        return _real(a) / _real(b)

    def visit_Compare(self, e: Compare) -> Term:
        a = self.visit(e.lhs)
        b = self.visit(e.rhs)
        if z3.is_bool(a) != z3.is_bool(b):  # pragma: no cover - resolution forbids it
            raise TypeError("bool compared with a number")
        return {
            "<": lambda: a < b,
            "<=": lambda: a <= b,
            ">": lambda: a > b,
            ">=": lambda: a >= b,
            "==": lambda: a == b,
            "!=": lambda: a != b,
        }[e.op]()

    def visit_Logic(self, e: Logic) -> Term:
        a = self.visit(e.lhs)
        b = self.visit(e.rhs)
        if e.op == "and":
            return z3.And(a, b)
        if e.op == "or":
            return z3.Or(a, b)
        return z3.Implies(a, b)

    def visit_Call(self, e: Call) -> Term:
        args = [self.visit(a) for a in e.args]
        f = e.func
        if f == "abs":
            return z3.If(args[0] >= 0, args[0], -args[0])
        if f == "min":
            return z3.If(args[0] <= args[1], args[0], args[1])
        if f == "max":
            return z3.If(args[0] >= args[1], args[0], args[1])
        if f == "sqrt":
            r = self.free_symbol("real", "sqrt")
            self.side.append(r >= 0)
            self.side.append(r * r == _real(args[0]))
            self.side.append(_real(args[0]) >= 0)
            return r
        # sin / cos: a fresh value in [-1, 1] (sound over-approximation)
        r = self.free_symbol("real", f)
        self.side.append(r >= -1)
        self.side.append(r <= 1)
        self.over_approx.append(f"{f}() at line {e.line} over-approximated as a value in [-1, 1]")
        return r

    def visit_Cond(self, e: Cond) -> Term:
        return z3.If(self.visit(e.cond), self.visit(e.then), self.visit(e.other))

    def visit_Convert(self, e: Convert) -> Term:
        v = self.visit(e.operand)
        return _real(v) * _num(e.factor) if e.factor.denominator != 1 else v * _num(e.factor.numerator)

    # ---- helpers ---------------------------------------------------------------------
    def valuation_check(self, e: Expr, values: Mapping[str, Any]) -> str:
        """Is ``e`` true under the concrete ``values`` of its names? (``sat`` = true)."""
        s = Solver()
        s.add(*self.side)
        t = self.visit(e)
        for name, sym in list(self.symbols.items()) + list(self.env.items()):
            if name in values:
                s.add(sym == _num(values[name]))
        s.add(t)
        return s.check()


def enumerate_classes(features: Sequence[Term], side: Sequence[Term], symbols: Mapping[str, Term],
                      timeout_ms: int = timeout_ms_default, limit: int = 100_000
                      ) -> tuple[list[tuple[tuple[bool, ...], dict[str, float | int | bool]]], bool]:
    """All satisfiable valuations of the boolean ``features`` under the ``side`` conditions,
    each with one model (values of ``symbols``). Returns (classes, complete); ``complete`` is
    False when z3 answered ``unknown`` (the enumeration may then miss classes)."""
    s = Solver(timeout_ms)
    s.add(*side)
    out: list[tuple[tuple[bool, ...], dict[str, float | int | bool]]] = []
    while len(out) < limit:
        r = s.check()
        if r == UNSAT:
            return out, True
        if r == UNKNOWN:
            return out, False
        vals = tuple(s.eval_bool(f) for f in features)
        out.append((vals, s.model_values(symbols)))
        s.add(z3.Or(*[f != z3.BoolVal(v) for f, v in zip(features, vals, strict=True)])
              if features else z3.BoolVal(False))
    return out, False


def model_for(constraints: Sequence[Term], symbols: Mapping[str, Term],
              timeout_ms: int = timeout_ms_default) -> tuple[str, dict[str, float | int | bool]]:
    """One model of ``constraints``: (``sat``, values) or (``unsat``/``unknown``, {})."""
    s = Solver(timeout_ms)
    s.add(*constraints)
    r = s.check()
    return r, (s.model_values(symbols) if r == SAT else {})


def strict_margin(t: Term, eps: float) -> Term:
    """``t`` with every strict/non-strict comparison tightened by ``eps`` (for robust
    representatives whose float evaluation cannot land on a boundary)."""
    def go(x: Term) -> Term:
        if z3.is_and(x):
            return z3.And(*[go(c) for c in x.children()])
        if z3.is_or(x):
            return z3.Or(*[go(c) for c in x.children()])
        if z3.is_not(x):
            c = x.arg(0)
            if z3.is_app_of(c, z3.Z3_OP_LT):
                return go(c.arg(0) >= c.arg(1))
            if z3.is_app_of(c, z3.Z3_OP_LE):
                return go(c.arg(0) > c.arg(1))
            if z3.is_app_of(c, z3.Z3_OP_GT):
                return go(c.arg(0) <= c.arg(1))
            if z3.is_app_of(c, z3.Z3_OP_GE):
                return go(c.arg(0) < c.arg(1))
            return z3.Not(go(c))
        if z3.is_app_of(x, z3.Z3_OP_LT) or z3.is_app_of(x, z3.Z3_OP_LE):
            a, b = x.arg(0), x.arg(1)
            if z3.is_int(a) and z3.is_int(b):
                return x
            return _real(a) + _num(eps) <= _real(b)
        if z3.is_app_of(x, z3.Z3_OP_GT) or z3.is_app_of(x, z3.Z3_OP_GE):
            a, b = x.arg(0), x.arg(1)
            if z3.is_int(a) and z3.is_int(b):
                return x
            return _real(a) >= _real(b) + _num(eps)
        return x
    return go(t)


def eq_value(sym: Term, v: float | int | bool) -> Term:
    return sym == _num(v)
