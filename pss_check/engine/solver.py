"""The z3 layer: the only module of pss_check that imports z3.

It owns solver construction (fixed seed, timeout), the satisfiability calls (``unknown``
becomes :data:`UNKNOWN`, a reported verdict, never an exception), and the z3 backend of the
expression AST (:class:`Z3Expr`, a visitor dispatched by node class name).

Reals are z3 reals (exact rationals): ``sqrt`` is encoded exactly with a fresh non-negative
root ``r`` constrained by ``r*r == arg`` (non-linear real arithmetic, decided by nlsat),
``abs/min/max`` and ``if`` become ``If`` terms, and ``/`` is z3's real division (x/0 is an
unconstrained value; the checker never divides by an input in the packaged specs).
``sin/cos`` have no exact encoding: they are treated as fresh values in [-1, 1], a sound
over-approximation that is reported when used. Every such value is recorded in
:attr:`Z3Expr.trig` (function, argument, symbol) so that a caller can tighten it
(:func:`trig_ties`: one value per function and argument, ``sin^2 + cos^2 == 1``) or fix the
argument to an angle (:func:`trig_fix`: the sin/cos symbols become the float values the
evaluators compute, and the constraints over the other inputs become polynomial/linear).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np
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

from .. import limits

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
    "new_context",
    "strict_margin",
    "term_bool",
    "timeout_ms_default",
    "trig_args",
    "trig_fix",
    "trig_symbols",
    "trig_ties",
    "trig_values",
]

SAT = "sat"
UNSAT = "unsat"
UNKNOWN = "unknown"

#: Fixed seeds: every run of the checker asks z3 the same questions in the same way.
SEED = 0
timeout_ms_default = limits.TIMEOUT_MS

Term = Any  # an opaque z3 expression; only this module looks inside


def new_context() -> Any:
    """A fresh z3 context. z3's search depends on the ids of the terms it is given, which
    depend on every term built before in the same context: building one question in a fresh
    context makes its answer (model) the same in every run, not just in a fresh process."""
    return z3.Context()


def conj(ts: Iterable[Term], ctx: Any = None) -> Term:
    ts = list(ts)
    return z3.And(*ts) if ts else z3.BoolVal(True, ctx)


def disj(ts: Iterable[Term], ctx: Any = None) -> Term:
    ts = list(ts)
    return z3.Or(*ts) if ts else z3.BoolVal(False, ctx)


def neg(t: Term) -> Term:
    return z3.Not(t)


def term_bool(v: bool, ctx: Any = None) -> Term:
    return z3.BoolVal(bool(v), ctx)


def _num(v: float | int | bool | Fraction, ctx: Any = None) -> Term:
    if isinstance(v, bool):
        return z3.BoolVal(v, ctx)
    if isinstance(v, int):
        return z3.IntVal(v, ctx)
    if isinstance(v, Fraction):
        return z3.RealVal(f"{v.numerator}/{v.denominator}", ctx)
    return z3.RealVal(Fraction(v).limit_denominator(10**12) if abs(v) < 1e12 else v, ctx)


def _real(t: Term) -> Term:
    return z3.ToReal(t) if z3.is_int(t) else t


class Solver:
    """A z3 solver with the checker's fixed seed and timeout."""

    def __init__(self, timeout_ms: int = timeout_ms_default, seed: int = SEED, ctx: Any = None) -> None:
        self._s = z3.Solver(ctx=ctx)
        self._s.set("random_seed", int(seed))
        self._s.set("timeout", int(timeout_ms))
        z3.set_param("smt.random_seed", int(seed))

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


def _ctx_of(ts: Sequence[Term]) -> Any:
    return ts[0].ctx if ts else None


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
    #: the z3 context of every term built (None: z3's main context; see new_context)
    ctx: Any = None
    #: every over-approximated sin/cos: (function, argument term in degrees, its symbol)
    trig: list[tuple[str, Term, Term]] = field(default_factory=list)

    def input_symbol(self, name: str) -> Term:
        if name in self.env:
            return self.env[name]
        if name not in self.symbols:
            inp = self.spec.input_by_name[name]
            base = inp.type.base
            if base == "bool":
                s = z3.Bool(name, self.ctx)
            elif base == "int":
                s = z3.Int(name, self.ctx)
            else:
                s = z3.Real(name, self.ctx)
            self.symbols[name] = s
            if inp.range is not None and base != "bool":
                lo, hi = inp.range
                self.side.append(s >= _num(lo, self.ctx))
                self.side.append(s <= _num(hi, self.ctx))
        return self.symbols[name]

    def free_symbol(self, sort: str, hint: str) -> Term:
        self._fresh += 1
        name = f"{hint}!{self._fresh}"
        return {"bool": z3.Bool, "int": z3.Int}.get(sort, z3.Real)(name, self.ctx)

    def visit_Const(self, e: Const) -> Term:
        if isinstance(e.value, str):
            return z3.IntVal(self.spec.modes.index(e.value), self.ctx)
        return _num(e.value, self.ctx)

    def visit_Name(self, e: Name) -> Term:
        k = e.kind
        if e.name in self.env and k not in ("param", "mode_const"):
            return self.env[e.name]
        if k == "param":
            return _num(self.spec.param_by_name[e.name].value, self.ctx)
        if k in ("input", "raw"):
            return self.input_symbol(e.name)
        if k == "derived":
            if e.name not in self._derived:
                self._derived[e.name] = self.visit(self.spec.derived_by_name[e.name].expr)
            return self._derived[e.name]
        if k == "guard":
            return self.visit(self.spec.guard_by_name[e.name].expr)
        if k == "mode_const":
            return z3.IntVal(self.spec.modes.index(e.name), self.ctx)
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
        self.trig.append((f, _real(args[0]), r))
        self.over_approx.append(f"{f}() at line {e.line} over-approximated as a value in [-1, 1]")
        return r

    def visit_Cond(self, e: Cond) -> Term:
        return z3.If(self.visit(e.cond), self.visit(e.then), self.visit(e.other))

    def visit_Convert(self, e: Convert) -> Term:
        v = self.visit(e.operand)
        return (_real(v) * _num(e.factor, self.ctx) if e.factor.denominator != 1
                else v * _num(e.factor.numerator, self.ctx))

    # ---- helpers ---------------------------------------------------------------------
    def valuation_check(self, e: Expr, values: Mapping[str, Any]) -> str:
        """Is ``e`` true under the concrete ``values`` of its names? (``sat`` = true)."""
        s = Solver(ctx=self.ctx)
        s.add(*self.side)
        t = self.visit(e)
        for name, sym in list(self.symbols.items()) + list(self.env.items()):
            if name in values:
                s.add(sym == _num(values[name], self.ctx))
        s.add(t)
        return s.check()


def enumerate_classes(features: Sequence[Term], side: Sequence[Term], symbols: Mapping[str, Term],
                      timeout_ms: int = timeout_ms_default, limit: int = limits.ENUMERATE_MAX_CLASSES
                      ) -> tuple[list[tuple[tuple[bool, ...], dict[str, float | int | bool]]], bool]:
    """All satisfiable valuations of the boolean ``features`` under the ``side`` conditions,
    each with one model (values of ``symbols``). Returns (classes, complete); ``complete`` is
    False when z3 answered ``unknown`` (the enumeration may then miss classes)."""
    s = Solver(timeout_ms, ctx=_ctx_of([*side, *features]))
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
        s.add(z3.Or(*[f != z3.BoolVal(v, f.ctx) for f, v in zip(features, vals, strict=True)])
              if features else z3.BoolVal(False, s._s.ctx))
    return out, False


def model_for(constraints: Sequence[Term], symbols: Mapping[str, Term],
              timeout_ms: int = timeout_ms_default, seed: int = SEED
              ) -> tuple[str, dict[str, float | int | bool]]:
    """One model of ``constraints``: (``sat``, values) or (``unsat``/``unknown``, {}).
    ``seed``: z3's random seed (fixed; a different one is a deterministic restart)."""
    s = Solver(timeout_ms, seed, _ctx_of(constraints))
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
            return _real(a) + _num(eps, x.ctx) <= _real(b)
        if z3.is_app_of(x, z3.Z3_OP_GT) or z3.is_app_of(x, z3.Z3_OP_GE):
            a, b = x.arg(0), x.arg(1)
            if z3.is_int(a) and z3.is_int(b):
                return x
            return _real(a) >= _real(b) + _num(eps, x.ctx)
        return x
    return go(t)


def eq_value(sym: Term, v: float | int | bool) -> Term:
    return sym == _num(v, sym.ctx)


# ---- sin/cos: tightening and case splits on the angle ---------------------------------
Trig = Sequence[tuple[str, Term, Term]]


def trig_args(trig: Trig) -> list[str]:
    """The distinct arguments of the recorded sin/cos values (keys, in first-use order)."""
    out: dict[str, None] = {}
    for _f, arg, _s in trig:
        out[arg.sexpr()] = None
    return list(out)


def trig_ties(trig: Trig) -> list[Term]:
    """A tighter (still sound) over-approximation of the recorded sin/cos values: the same
    function of the same argument is one value, and ``sin^2 + cos^2 == 1`` per argument.
    It is exact when the argument ranges over a full turn and is read nowhere else."""
    groups: dict[str, dict[str, list[Term]]] = {}
    for f, arg, sym in trig:
        groups.setdefault(arg.sexpr(), {}).setdefault(f, []).append(sym)
    out: list[Term] = []
    for fs in groups.values():
        for syms in fs.values():
            out += [x == syms[0] for x in syms[1:]]
        if "sin" in fs and "cos" in fs:
            s0, c0 = fs["sin"][0], fs["cos"][0]
            out.append(s0 * s0 + c0 * c0 == 1)
    return out


def _float_trig(f: str, deg: float) -> float:
    # the value the numpy evaluator (vec.VecEval) computes for a float argument
    x = np.radians(np.array([deg], dtype=float))
    return float((np.sin(x) if f == "sin" else np.cos(x))[0])


def trig_fix(trig: Trig, key: str, deg: float) -> list[Term]:
    """Constraints fixing the argument ``key`` (see :func:`trig_args`) to ``deg`` degrees:
    ``arg == deg`` and every sin/cos of it equal to the float value of sin/cos(``deg``).
    With every argument fixed, the trig values are constants (no over-approximation left)."""
    out: list[Term] = []
    arg_done = False
    for f, arg, sym in trig:
        if arg.sexpr() != key:
            continue
        if not arg_done:
            out.append(arg == _num(float(deg), arg.ctx))
            arg_done = True
        out.append(sym == _num(_float_trig(f, float(deg)), sym.ctx))
    return out


def trig_values(trig: Trig, model: Mapping[str, float | int | bool]) -> dict[str, dict[str, float]]:
    """Per argument key, the (sin, cos) values of a model of :func:`model_for` called with
    the symbols ``{f"trig!{i}": sym}`` of ``trig`` (entries the model leaves free are skipped)."""
    out: dict[str, dict[str, float]] = {}
    for i, (f, arg, _sym) in enumerate(trig):
        v = model.get(f"trig!{i}")
        if v is not None:
            out.setdefault(arg.sexpr(), {}).setdefault(f, float(v))
    return out


def trig_symbols(trig: Trig) -> dict[str, Term]:
    """The recorded sin/cos symbols under the names :func:`trig_values` reads."""
    return {f"trig!{i}": sym for i, (_f, _a, sym) in enumerate(trig)}


# ---- parameter breakpoints (pss_check.robustness) ----------------------------------------
#: the comparison kinds a parameter literal may have, as z3 declaration kinds
_CMP_KINDS = {z3.Z3_OP_LT: "<", z3.Z3_OP_LE: "<=", z3.Z3_OP_GT: ">", z3.Z3_OP_GE: ">=",
              z3.Z3_OP_EQ: "==", z3.Z3_OP_DISTINCT: "!="}


@dataclass
class ParamLiteral:
    """A comparison that mentions the analysed parameter ``p``, normalised to ``a*p + f op 0``.

    ``symbol`` is the fresh boolean that stands for it in the translated terms and
    ``definition`` the comparison itself (``symbol == definition`` ties them). ``coef`` is
    ``a`` (exact, non-zero). ``input_free``: ``f`` is a constant, so the literal is a half-line
    (or a point) in ``p`` whose end is ``root`` = -f/a."""

    text: str
    symbol: Term
    definition: Term
    op: str
    coef: Fraction
    input_free: bool
    root: Fraction | None = None

    def up(self, value: bool) -> bool | None:
        """With truth ``value``, is the literal's set of ``p`` (for fixed inputs) upward closed
        (True), downward closed (False), or neither (None: an equality)?"""
        if self.op in ("==", "!="):
            return None
        grows = self.op in (">", ">=")  # true for large a*p
        return grows == (self.coef > 0) if value else grows != (self.coef > 0)


class ParamNotLinear(Exception):
    """A comparison is not affine in the analysed parameter (the z3 check behind the syntactic one)."""


def _fraction(v: Term) -> Fraction | None:
    v = z3.simplify(v)
    if z3.is_int_value(v):
        return Fraction(v.as_long())
    if z3.is_rational_value(v):
        return Fraction(v.numerator_as_long(), v.denominator_as_long())
    return None


def _consts(t: Term) -> set[str]:
    out: set[str] = set()
    seen: set[int] = set()
    stack = [t]
    while stack:
        x = stack.pop()
        if x.get_id() in seen:
            continue
        seen.add(x.get_id())
        if z3.is_const(x) and x.decl().kind() == z3.Z3_OP_UNINTERPRETED:
            out.add(x.decl().name())
        stack.extend(x.children())
    return out


@dataclass
class ParamZ3Expr(Z3Expr):
    """The z3 backend with the parameter ``param`` as an exact real symbol (:attr:`theta`),
    and every comparison that mentions it replaced by a :class:`ParamLiteral`'s boolean, so
    that a translated term is a function of the inputs and the literals only."""

    param: str = ""
    theta: Term = None
    literals: list[ParamLiteral] = field(default_factory=list)
    _lit_key: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.theta = z3.Real(f"param!{self.param}", self.ctx)

    def visit_Name(self, e: Name) -> Term:
        if e.kind == "param" and e.name == self.param:
            return self.theta
        return super().visit_Name(e)

    def visit_Compare(self, e: Compare) -> Term:
        t = super().visit_Compare(e)
        name = self.theta.decl().name()
        if name not in _consts(t):
            return t
        key = t.sexpr()
        if key in self._lit_key:
            return self.literals[self._lit_key[key]].symbol
        d = _real(t.arg(0)) - _real(t.arg(1))
        zero, one, two = (_num(Fraction(k), self.ctx) for k in (0, 1, 2))
        at = [z3.substitute(d, (self.theta, v)) for v in (zero, one, two)]
        coef = _fraction(at[1] - at[0])
        if coef is None or _fraction(at[2] - 2 * at[1] + at[0]) != 0:
            raise ParamNotLinear(f"'{key}' is not affine in {self.param}")
        if coef == 0:
            return t
        rest = _consts(at[0])
        free = not rest
        root = None
        if free:
            f0 = _fraction(at[0])
            if f0 is None:  # pragma: no cover - a constant always simplifies to a numeral
                raise ParamNotLinear(f"'{key}': no exact root")
            root = -f0 / coef
        sym = z3.Bool(f"lit!{len(self.literals)}", self.ctx)
        self._lit_key[key] = len(self.literals)
        self.literals.append(ParamLiteral(key, sym, t, _CMP_KINDS[t.decl().kind()], coef, free, root))
        return sym

    def tie(self, lit: ParamLiteral) -> Term:
        """``lit``'s boolean equals its comparison."""
        return lit.symbol == lit.definition


def param_value(theta: Term, op: str, v: Fraction) -> Term:
    """``theta OP v`` with ``v`` exact."""
    c = _num(v, theta.ctx)
    return {"<": theta < c, "<=": theta <= c, ">": theta > c, ">=": theta >= c, "==": theta == c}[op]


def is_sat(constraints: Sequence[Term], timeout_ms: int = timeout_ms_default) -> str:
    """``sat``, ``unsat`` or ``unknown`` for the conjunction of ``constraints``."""
    s = Solver(timeout_ms, ctx=_ctx_of(constraints))
    s.add(*constraints)
    return s.check()


def literal_at(lit: ParamLiteral, theta: Term, v: Fraction) -> bool:
    """The truth of an input-free literal at ``theta == v`` (exact)."""
    r = z3.simplify(z3.substitute(lit.definition, (theta, _num(v, theta.ctx))))
    if not (z3.is_true(r) or z3.is_false(r)):  # pragma: no cover - input-free literals are ground
        raise ParamNotLinear(f"'{lit.text}' does not evaluate at a value")
    return bool(z3.is_true(r))


@dataclass(frozen=True)
class ParamExtreme:
    """The infimum (``maximize`` False) or supremum of ``theta`` over a satisfiable set, exact:
    ``status`` ``ok`` with ``value``, whether the set contains it (``attained``) and how the
    value was found (``how``: ``range end``, ``optimize``, ``bisection``), else ``unknown``
    (with ``why``). ``queries``: the z3 calls it took."""

    status: str
    value: Fraction | None = None
    attained: bool = False
    how: str = ""
    why: str = ""
    queries: int = 0


def simplest_between(a: Fraction, b: Fraction) -> Fraction:
    """The rational with the smallest denominator in [a, b] (continued fractions)."""
    if a > b:
        a, b = b, a
    fl = a.numerator // a.denominator
    if Fraction(fl) == a or fl + 1 <= b:
        return Fraction(fl) if Fraction(fl) == a else Fraction(fl + 1)
    # a, b lie strictly between fl and fl + 1: recurse on the reciprocals of the fractional parts
    return fl + 1 / simplest_between(1 / (b - fl), 1 / (a - fl))


class _Queries:
    """One solver holding ``constraints``; each question is a push/pop (counted); the model of
    the last ``sat`` answer asked with ``keep=True`` is kept (:attr:`model`)."""

    def __init__(self, constraints: Sequence[Term], timeout_ms: int) -> None:
        self.s = Solver(timeout_ms, ctx=_ctx_of(constraints))
        self.s.add(*constraints)
        self.n = 0
        self.model: Any = None

    def ask(self, *extra: Term, keep: bool = False) -> str:
        self.n += 1
        self.s.push()
        self.s.add(*extra)
        r = self.s.check()
        if r == SAT and keep:
            self.model = self.s._s.model()
        self.s.pop()
        return r


def _optimum(constraints: Sequence[Term], theta: Term, maximize: bool, timeout_ms: int) -> tuple[Fraction | None, Any]:
    o = z3.Optimize(ctx=theta.ctx)
    o.set("timeout", int(timeout_ms))
    o.add(*constraints)
    h = o.maximize(theta) if maximize else o.minimize(theta)
    if o.check() != z3.sat:
        return None, None  # z3's optimiser answers unknown on non-linear constraints (sqrt)
    inf_c, val, _eps = (h.upper_values() if maximize else h.lower_values())
    value, inf_k = _fraction(val), _fraction(inf_c)
    return (value, o.model()) if inf_k == 0 else (None, None)


def param_extreme(constraints: Sequence[Term], theta: Term, maximize: bool, end: Fraction,
                  keep: Sequence[Term] = (), ties: Sequence[Term] = (), timeout_ms: int = timeout_ms_default,
                  bisect_bits: int = 48) -> ParamExtreme:
    """The supremum (``maximize``) or infimum of ``theta`` subject to ``constraints`` (which
    include the range ``end`` on that side as a bound, and are satisfiable).

    Candidate: ``end`` when feasible itself (one query); else z3's Optimize (linear
    arithmetic); where it has no (proved) answer (non-linear: sqrt), bisection with
    satisfiability queries, trying the simplest rational of the bracket each time it has stayed
    the same for 8 halvings, down to 2**-``bisect_bits`` of the distance to ``end``. Proof of
    the candidate ``c`` (every answer ``ok`` is proved, none is trusted, :func:`_prove_extreme`):
    attained: ``theta == c`` is feasible and nothing beyond ``c`` is; not attained: nothing at
    or beyond ``c`` is feasible, and feasible values come arbitrarily close to ``c``
    (:func:`_accumulates`, a quantified query over ``theta`` and the symbols of ``keep``, closed
    under the constraints ``ties`` they share, the others fixed to a model found near ``c``)."""
    q = _Queries(constraints, timeout_ms)
    at_or_beyond = ">=" if maximize else "<="
    if q.ask(param_value(theta, "==", end)) == SAT:
        return ParamExtreme("ok", end, True, "range end", queries=q.n)
    cand, model = _optimum(constraints, theta, maximize, timeout_ms)
    q.n += 1
    if cand is not None:
        res = _prove_extreme(q, constraints, theta, cand, maximize, keep, ties, model, timeout_ms, "optimize")
        if res.status == "ok":
            return res
    if q.ask(keep=True) != SAT:
        return ParamExtreme(UNKNOWN, why="the class is not satisfiable (z3 unknown)", queries=q.n)
    seen = _fraction(q.model.eval(theta, model_completion=True))
    good, bad = (seen if seen is not None else end), end  # feasible side, infeasible side
    width = abs(end - good) / 2**bisect_bits
    tried: set[Fraction] = set()
    last: Fraction | None = None
    steps = 0
    res = ParamExtreme(UNKNOWN, why="bisection: no candidate", queries=q.n)
    while abs(bad - good) > width:
        mid = (good + bad) / 2
        r = q.ask(param_value(theta, at_or_beyond, mid), keep=True)
        if r == UNKNOWN:
            return ParamExtreme(UNKNOWN, why="z3 unknown while bisecting the extreme", queries=q.n)
        if r == SAT:
            good = mid
        else:
            bad = mid
        steps += 1
        c = simplest_between(good, bad)
        if steps % 8 == 0:  # try the simplest rational of the bracket once it has been stable for 8 halvings
            if c == last and c not in tried:
                tried.add(c)
                res = _prove_extreme(q, constraints, theta, c, maximize, keep, ties, q.model, timeout_ms, "bisection")
                if res.status == "ok":
                    return res
            last = c
    c = simplest_between(good, bad)
    if c in tried:
        return res
    return _prove_extreme(q, constraints, theta, c, maximize, keep, ties, q.model, timeout_ms, "bisection")


def _prove_extreme(q: _Queries, constraints: Sequence[Term], theta: Term, cand: Fraction, maximize: bool,
                   keep: Sequence[Term], ties: Sequence[Term], model: Any, timeout_ms: int, how: str) -> ParamExtreme:
    """Prove that ``cand`` is the supremum (``maximize``) or infimum (see :func:`param_extreme`)."""
    beyond, at_or_beyond = (">", ">=") if maximize else ("<", "<=")
    if q.ask(param_value(theta, "==", cand)) == SAT:
        if q.ask(param_value(theta, beyond, cand)) == UNSAT:
            return ParamExtreme("ok", cand, True, how, queries=q.n)
        return ParamExtreme(UNKNOWN, why=f"{how}: {cand} is not the extreme (values beyond it are feasible)",
                            queries=q.n)
    if q.ask(param_value(theta, at_or_beyond, cand)) != UNSAT:
        return ParamExtreme(UNKNOWN, why=f"{how}: {cand} is not an upper/lower bound of the feasible values",
                            queries=q.n)
    q.n += 1
    acc = _accumulates(constraints, theta, cand, maximize, keep, ties, model, timeout_ms)
    if acc != UNSAT:
        return ParamExtreme(UNKNOWN, why=f"{how}: not proved that the feasible values approach {cand} ({acc})",
                            queries=q.n)
    return ParamExtreme("ok", cand, False, how, queries=q.n)


def _accumulates(constraints: Sequence[Term], theta: Term, c: Fraction, maximize: bool, keep: Sequence[Term],
                 ties: Sequence[Term], model: Any, timeout_ms: int) -> str:
    """``unsat`` proves that feasible values of ``theta`` come arbitrarily close to ``c`` from
    below (``maximize``) or above: no ``delta > 0`` makes the constraints fail for every
    ``theta`` within ``delta`` of ``c`` (on that side) and every value of the symbols of
    ``keep`` (closed under the ``ties`` they share), the other symbols fixed to their
    values in ``model`` (fixing them only strengthens what is proved)."""
    ctx = theta.ctx
    body = z3.And(*constraints) if constraints else z3.BoolVal(True, ctx)
    consts = _const_terms(body)
    kept = _closure(keep, ties, theta.get_id())  # e.g. a sqrt root ties its radicand's inputs
    fixed = [(t, model.eval(t, model_completion=True)) for k, t in sorted(consts.items())
             if k != theta.get_id() and k not in kept] if model is not None else []
    if model is None:
        kept = set(consts) - {theta.get_id()}
    body = z3.simplify(z3.substitute(body, *fixed)) if fixed else body
    delta = z3.Real("delta!acc", ctx)
    cv = _num(c, ctx)
    near = z3.And(theta > cv - delta, theta < cv) if maximize else z3.And(theta < cv + delta, theta > cv)
    xs = [theta, *(consts[k] for k in sorted(kept) if k in consts)]
    s = Solver(timeout_ms, ctx=ctx)
    s.add(delta > 0, z3.ForAll(xs, z3.Implies(near, z3.Not(body))))
    return s.check()


def param_convex(constraints: Sequence[Term], theta: Term, a: Fraction, b: Fraction, keep: Sequence[Term] = (),
                 ties: Sequence[Term] = (), timeout_ms: int = timeout_ms_default) -> str:
    """``unsat`` proves that every ``theta`` strictly between ``a`` and ``b`` is feasible (the
    feasible set of ``theta`` has no gap there): no ``theta`` in (a, b) makes the constraints
    fail for every value of the other symbols (a quantified query). Where z3 has no answer, the
    same with the symbols outside ``keep`` (closed under ``ties``) fixed to a model at the
    midpoint (which only strengthens what is proved). ``sat``: there is a gap (the midpoint is
    infeasible, or the exact query says so); ``unknown`` otherwise."""
    ctx = theta.ctx
    mid = (a + b) / 2
    q = _Queries(constraints, timeout_ms)
    r = q.ask(param_value(theta, "==", mid), keep=True)
    if r != SAT:
        return SAT if r == UNSAT else UNKNOWN
    body = z3.And(*constraints) if constraints else z3.BoolVal(True, ctx)
    consts = _const_terms(body)
    tid = theta.get_id()

    def gap(body: Term, xs: list[Term]) -> str:
        s = Solver(timeout_ms, ctx=ctx)
        s.add(theta > _num(a, ctx), theta < _num(b, ctx))
        s.add(z3.ForAll(xs, z3.Not(body)) if xs else z3.Not(body))
        return s.check()

    exact = gap(body, [t for k, t in sorted(consts.items()) if k != tid])
    if exact != UNKNOWN:
        return exact
    kept = _closure(keep, ties, tid)
    fixed = [(t, q.model.eval(t, model_completion=True)) for k, t in sorted(consts.items())
             if k != tid and k not in kept]
    r = gap(z3.simplify(z3.substitute(body, *fixed)) if fixed else body,
            [consts[k] for k in sorted(kept) if k in consts])
    return UNSAT if r == UNSAT else UNKNOWN


def _closure(keep: Sequence[Term], ties: Sequence[Term], tid: int) -> set[int]:
    """The ids of the symbols of ``keep``, closed under the ``ties`` that share one (not ``tid``)."""
    kept = set(_const_terms(z3.And(*keep))) - {tid} if keep else set()
    grown = True
    while grown:
        grown = False
        for t in ties:
            ids = set(_const_terms(t)) - {tid}
            if ids & kept and not ids <= kept:
                kept |= ids
                grown = True
    return kept


def _const_terms(t: Term) -> dict[int, Term]:
    out: dict[int, Term] = {}
    seen: set[int] = set()
    stack = [t]
    while stack:
        x = stack.pop()
        if x.get_id() in seen:
            continue
        seen.add(x.get_id())
        if z3.is_const(x) and x.decl().kind() == z3.Z3_OP_UNINTERPRETED:
            out[x.get_id()] = x
        stack.extend(x.children())
    return out


__all__ += ["ParamExtreme", "ParamLiteral", "ParamNotLinear", "ParamZ3Expr", "is_sat", "literal_at",
            "param_convex", "param_extreme", "param_value", "simplest_between"]
