"""Name resolution, typing and unit checking: untyped AST -> typed AST.

Rules:
* ``+ - < <= > >= == != min max`` and the branches of ``if`` need operands of the same
  dimension; a right operand in another unit of that dimension is converted exactly into the
  left operand's unit (a :class:`Convert` node, folded into literals).
* ``* /`` multiply and divide units. ``sqrt`` halves them. ``sin``/``cos`` take an angle.
* A bare number is dimensionless, except the literal ``0``, which fits any unit.
* bool and numbers never mix; ``mode`` values compare only with ``==``/``!=``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from fractions import Fraction
from math import isqrt

from .errors import Diagnostic, SpecTypeError, suggest
from .expr import (
    BOOL,
    BUILTINS,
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
    Type,
)
from .limits import MAX_INT, MAX_REAL
from .units import DIMENSIONLESS, Unit, UnitLimitError, UnitParseError, check_unit, parse_unit

__all__ = ["FoldLimitError", "Scope", "Symbol", "convert", "resolve_expr"]


class FoldLimitError(ValueError):
    """A literal whose exact conversion into another unit leaves the float64 range (or, for
    an integer, the range +-MAX_INT)."""


@dataclass(frozen=True)
class Symbol:
    kind: str
    type: Type


@dataclass(frozen=True)
class Scope:
    """The names visible to one expression, and the property-only functions allowed."""

    file: str
    symbols: Mapping[str, Symbol]
    # property scope: pre(var) and input(name)
    pre: Mapping[str, Symbol] | None = None
    raw: Mapping[str, Symbol] | None = None
    what: str = "expression"


class _Fail(Exception):
    def __init__(self, node: Expr, code: str, msg: str, hint: str = "") -> None:
        self.node, self.code, self.msg, self.hint = node, code, msg, hint


def _is_bare_zero(e: Expr) -> bool:
    return (
        isinstance(e, Const)
        and e.ty is not None
        and e.ty.numeric
        and e.value == 0
        and e.unit == ""
        and e.ty.unit.dimensionless
    )


def _exact(c: Const) -> Fraction:
    if isinstance(c.value, (bool, str)):
        raise TypeError
    return Fraction(c.text) if c.text else Fraction(c.value)


def convert(e: Expr, src: Unit, dst: Unit) -> Expr:
    """Express ``e`` (in ``src``) in ``dst``; literal constants are folded exactly."""
    factor = src.factor_to(dst)
    assert e.ty is not None
    ty = Type("real" if factor.denominator != 1 or e.ty.base == "real" else e.ty.base, dst)
    if factor == 1:
        return replace(e, ty=Type(e.ty.base, dst))
    if isinstance(e, Const):
        exact = _exact(e) * factor
        value: float | int
        if exact.denominator == 1 and ty.base == "int":
            if abs(exact) > MAX_INT:
                raise FoldLimitError(f"{e.text or e.value} {src} is {exact} {dst}, beyond 2^53 (limit)")
            value = int(exact)
        else:
            if abs(exact) > MAX_REAL:
                raise FoldLimitError(f"{e.text or e.value} {src} in {dst} is beyond the float64 range (limit)")
            value = float(exact)
        return Const(value, str(exact), line=e.line, col=e.col, ty=ty)
    return Convert(e, factor, line=e.line, col=e.col, ty=ty)


class _Resolver(ExprVisitor[Expr]):
    def __init__(self, scope: Scope) -> None:
        self.scope = scope

    # ---- leaves ---------------------------------------------------------------------
    def visit_Const(self, e: Const) -> Expr:
        if isinstance(e.value, bool):
            return replace(e, ty=BOOL)
        unit = DIMENSIONLESS
        if e.unit:
            try:
                unit = parse_unit(e.unit)
            except UnitParseError as exc:
                raise _Fail(e, "limit" if isinstance(exc, UnitLimitError) else "unit", str(exc)) from None
        if isinstance(e.value, int) and not isinstance(e.value, bool):
            return Const(e.value, e.text, e.unit, line=e.line, col=e.col, ty=Type("int", unit))
        if unit.dims[3] != 0:
            raise _Fail(e, "unit", f"a tick count must be a whole number, not {e.text}")
        return replace(e, ty=Type("real", unit))

    def visit_Name(self, e: Name) -> Expr:
        sym = self.scope.symbols.get(e.name)
        if sym is None:
            hint = suggest(e.name, self.scope.symbols)
            if e.name.startswith("__"):
                hint = "dunder names are never evaluated; expressions may use only the spec's own names"
            raise _Fail(e, "unknown-name", f"unknown name '{e.name}' in {self.scope.what}", hint)
        return Name(e.name, sym.kind, line=e.line, col=e.col, ty=sym.type)

    def visit_Convert(self, e: Convert) -> Expr:  # pragma: no cover - parser never emits it
        return e

    # ---- operators ------------------------------------------------------------------
    def numeric(self, e: Expr, ctx: str) -> Expr:
        r = self.visit(e)
        assert r.ty is not None
        if not r.ty.numeric:
            raise _Fail(e, "type", f"{ctx} needs a number, but this is {r.ty}")
        return r

    def boolean(self, e: Expr, ctx: str) -> Expr:
        r = self.visit(e)
        assert r.ty is not None
        if r.ty.base != "bool":
            raise _Fail(
                e,
                "type",
                f"{ctx} needs a bool, but this is {r.ty}",
                "compare it explicitly, e.g. 'x > 0'" if r.ty.numeric else "",
            )
        return r

    def unify(self, node: Expr, a: Expr, b: Expr, ctx: str) -> tuple[Expr, Expr]:
        """Bring b into a's unit (or the other way round for a bare 0)."""
        assert a.ty is not None and b.ty is not None
        if _is_bare_zero(b):
            return a, replace(b, ty=Type(b.ty.base, a.ty.unit))
        if _is_bare_zero(a):
            return replace(a, ty=Type(a.ty.base, b.ty.unit)), b
        ua, ub = a.ty.unit, b.ty.unit
        if not ua.same_dimension(ub):
            hint = ""
            if {ua.dims[1], ub.dims[1]} == {0, 1} and {ua.dims[3], ub.dims[3]} == {0, 1}:
                hint = "seconds and ticks differ by the tick period; state durations in ticks"
            elif ua.dimensionless or ub.dimensionless:
                other = ub if ua.dimensionless else ua
                hint = f"give the number its unit, e.g. '1 {other.text}'"
            raise _Fail(node, "unit", f"{ctx} {ua.describe()} [{ua}] with {ub.describe()} [{ub}]", hint)
        if ua != ub:
            b = _convert(b, ub, ua)
        return a, b

    def visit_Neg(self, e: Neg) -> Expr:
        o = self.numeric(e.operand, "'-'")
        assert o.ty is not None
        return replace(e, operand=o, ty=o.ty)

    def visit_Not(self, e: Not) -> Expr:
        o = self.boolean(e.operand, "'not'")
        return replace(e, operand=o, ty=BOOL)

    def visit_BinOp(self, e: BinOp) -> Expr:
        a = self.numeric(e.lhs, f"'{e.op}'")
        b = self.numeric(e.rhs, f"'{e.op}'")
        assert a.ty is not None and b.ty is not None
        if e.op in "+-":
            a, b = self.unify(e, a, b, "adds" if e.op == "+" else "subtracts")
            assert a.ty is not None and b.ty is not None
            base = "int" if a.ty.base == b.ty.base == "int" else "real"
            return replace(e, lhs=a, rhs=b, ty=Type(base, a.ty.unit))  # type: ignore[arg-type]
        assert a.ty is not None and b.ty is not None
        if e.op == "*":
            base = "int" if a.ty.base == b.ty.base == "int" else "real"
            return replace(e, lhs=a, rhs=b, ty=Type(base, _unit(e, a.ty.unit * b.ty.unit)))  # type: ignore[arg-type]
        return replace(e, lhs=a, rhs=b, ty=Type("real", _unit(e, a.ty.unit / b.ty.unit)))

    def visit_Compare(self, e: Compare) -> Expr:
        a = self.visit(e.lhs)
        b = self.visit(e.rhs)
        assert a.ty is not None and b.ty is not None
        if a.ty.numeric and b.ty.numeric:
            a, b = self.unify(e, a, b, "compares")
            return replace(e, lhs=a, rhs=b, ty=BOOL)
        assert a.ty is not None and b.ty is not None
        if a.ty.base == b.ty.base and a.ty.base in ("bool", "mode"):
            if e.op not in ("==", "!="):
                raise _Fail(e, "type", f"'{e.op}' is not defined on {a.ty.base} values")
            return replace(e, lhs=a, rhs=b, ty=BOOL)
        raise _Fail(
            e,
            "type",
            f"compares {a.ty} with {b.ty}",
            "a bool is not a number: use it directly, or 'not x'" if "bool" in (a.ty.base, b.ty.base) else "",
        )

    def visit_Logic(self, e: Logic) -> Expr:
        a = self.boolean(e.lhs, f"'{e.op}'")
        b = self.boolean(e.rhs, f"'{e.op}'")
        return replace(e, lhs=a, rhs=b, ty=BOOL)

    def visit_Cond(self, e: Cond) -> Expr:
        c = self.boolean(e.cond, "'if'")
        a = self.visit(e.then)
        b = self.visit(e.other)
        assert a.ty is not None and b.ty is not None
        if a.ty.numeric and b.ty.numeric:
            a, b = self.unify(e, a, b, "'if' branches mix")
            assert a.ty is not None and b.ty is not None
            base = "int" if a.ty.base == b.ty.base == "int" else "real"
            return replace(e, cond=c, then=a, other=b, ty=Type(base, a.ty.unit))  # type: ignore[arg-type]
        assert a.ty is not None and b.ty is not None
        if a.ty.base != b.ty.base:
            raise _Fail(e, "type", f"'if' branches have different types: {a.ty} and {b.ty}")
        return replace(e, cond=c, then=a, other=b, ty=a.ty)

    def visit_Call(self, e: Call) -> Expr:
        if e.func in ("pre", "input"):
            return self.property_fn(e)
        if e.func not in BUILTINS:
            raise _Fail(
                e,
                "unknown-function",
                f"unknown function '{e.func}'",
                suggest(e.func, [*BUILTINS, *(["pre", "input"] if self.scope.pre is not None else [])]),
            )
        want = BUILTINS[e.func]
        if len(e.args) != want:
            raise _Fail(e, "arity", f"'{e.func}' takes {want} argument{'s' if want > 1 else ''}, got {len(e.args)}")
        args = [self.numeric(a, f"'{e.func}'") for a in e.args]
        t0 = args[0].ty
        assert t0 is not None
        if e.func == "abs":
            return replace(e, args=tuple(args), ty=t0)
        if e.func in ("min", "max"):
            a, b = self.unify(e, args[0], args[1], f"'{e.func}' mixes")
            assert a.ty is not None and b.ty is not None
            base = "int" if a.ty.base == b.ty.base == "int" else "real"
            return replace(e, args=(a, b), ty=Type(base, a.ty.unit))  # type: ignore[arg-type]
        if e.func == "sqrt":
            u = t0.unit
            if any(d % 2 for d in u.dims):
                raise _Fail(e, "unit", f"sqrt of {u.describe()} [{u}] has no unit")
            arg = args[0]
            scale = u.scale
            if not (_is_square(scale.numerator) and _is_square(scale.denominator)):
                base_unit = Unit(u.dims, Fraction(1), u.text)
                arg = Convert(arg, scale, line=arg.line, col=arg.col, ty=Type("real", base_unit))
                scale = Fraction(1)
            d0, d1, d2, d3 = (d // 2 for d in u.dims)
            half = Unit(
                (d0, d1, d2, d3),
                Fraction(isqrt(scale.numerator), isqrt(scale.denominator)),
                f"sqrt({u.text})",
            )
            return replace(e, args=(arg,), ty=Type("real", half))
        # sin / cos
        if t0.unit.dims != (0, 0, 1, 0):
            raise _Fail(e, "unit", f"'{e.func}' takes an angle, but this is {t0.unit.describe()} [{t0.unit}]")
        arg = args[0]
        if t0.unit.scale != 1:
            arg = _convert(arg, t0.unit, parse_unit("deg"))
        return replace(e, args=(arg,), ty=Type("real", DIMENSIONLESS))

    def property_fn(self, e: Call) -> Expr:
        table = self.scope.pre if e.func == "pre" else self.scope.raw
        if table is None:
            raise _Fail(e, "unknown-function", f"'{e.func}(...)' is only available in properties")
        if len(e.args) != 1 or not isinstance(e.args[0], Name):
            raise _Fail(e, "arity", f"'{e.func}' takes one name")
        name = e.args[0].name
        sym = table.get(name)
        if sym is None:
            raise _Fail(e.args[0], "unknown-name", f"'{e.func}' of unknown name '{name}'", suggest(name, table))
        return Name(name, sym.kind, line=e.line, col=e.col, ty=sym.type)


def _unit(node: Expr, u: Unit) -> Unit:
    """A unit computed by ``*`` or ``/``, within the limits of :func:`check_unit`."""
    try:
        return check_unit(u)
    except UnitLimitError as exc:
        raise _Fail(node, "limit", str(exc)) from None


def _convert(e: Expr, src: Unit, dst: Unit) -> Expr:
    try:
        return convert(e, src, dst)
    except FoldLimitError as exc:
        raise _Fail(e, "limit", str(exc)) from None


def _is_square(n: int) -> bool:
    return isqrt(n) ** 2 == n


def resolve_expr(e: Expr, scope: Scope, diags: list[Diagnostic]) -> Expr | None:
    """Resolve one expression; on error append a diagnostic and return None."""
    try:
        return _Resolver(scope).visit(e)
    except _Fail as f:
        diags.append(Diagnostic(scope.file, f.node.line, f.node.col, f.code, f.msg, hint=f.hint))
        return None
    except RecursionError:  # pragma: no cover - the parser bounds depth well below this
        diags.append(Diagnostic(scope.file, e.line, e.col, "limit", "expression too deep"))
        return None


def raise_if(diags: list[Diagnostic], source: str | None) -> None:
    if diags:
        raise SpecTypeError(diags, source)
