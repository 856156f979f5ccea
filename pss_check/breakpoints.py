"""Exact breakpoints of a real parameter that enters the spec linearly (``pss-check robustness``).

A tick depends on the inputs only through the values of its *features* (boolean functions of
atomic comparisons over inputs and parameters, :mod:`pss_check.engine.abstract`). When a real
parameter ``p`` occurs only *affinely* in comparisons that read no discrete state (checked on
the typed AST by :class:`ParamUse`), a symbolic tick with ``p`` kept symbolic (an input-like
leaf, :class:`ParamTick`) has the same features for every value of ``p``: the transition
system at ``p = v`` is the one of the features, restricted to the feature valuations that
some input realises at ``v``. Every verdict is therefore a function of that set ``V(v)``.

``V(v)`` is computed exactly with z3 (:class:`pss_check.engine.solver.ParamZ3Expr`: ``p`` a real
symbol, each comparison that mentions it a literal ``a*p + f(x) op 0``). Per input component,
the classes (feature valuation, literal valuation) feasible for *some* ``p`` in the declared
range are enumerated; for one class, the input-free literals are half-lines with exact roots,
and the input-dependent ones all bound ``p`` from the same side (else: not handled), so the set
of ``p`` the class admits is an interval whose one inner end is z3 Optimize's infimum or
supremum (re-checked with plain queries, :func:`pss_check.engine.solver.param_extreme`). The roots
and the ends are the candidate breakpoints: between two consecutive ones ``V`` is constant.
:func:`breakpoints` returns the range cut into maximal pieces of constant ``V``.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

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
    walk,
)
from pss_spec.model import Apply, Assign, If, Spec, Stmt

from .engine import solver
from .engine.abstract import SymTick, Unsupported, Value, feature_groups
from .show import show

__all__ = ["Breakpoints", "NotExact", "ParamTick", "ParamUse", "Piece", "breakpoints", "exact_value",
           "linear_problems"]


class NotExact(Exception):
    """The parameter's breakpoints cannot be computed exactly (the message says why)."""


def exact_value(x: float | int | Fraction) -> Fraction:
    """The rational the checker's z3 layer reads for the float ``x`` (solver's number rule)."""
    return x if isinstance(x, Fraction) else Fraction(x).limit_denominator(10**12)


# ---- the syntactic test: does the parameter enter only affinely, away from the state? ----------
@dataclass(frozen=True)
class Use:
    """What an expression does with the parameter: mentions it, is affine in it (with a constant
    coefficient), reads something that varies (inputs, commands, state), reads the discrete state."""

    theta: bool = False
    affine: bool = True
    varying: bool = False
    state: bool = False


CONST = Use()


def _join(*us: Use, affine: bool | None = None) -> Use:
    return Use(any(u.theta for u in us), all(u.affine for u in us) if affine is None else affine,
               any(u.varying for u in us), any(u.state for u in us))


@dataclass
class ParamUse(ExprVisitor[Use]):
    """The syntactic linearity test, a visitor over the typed AST: :attr:`problems` collects
    each place where the parameter ``name`` enters other than affinely in a comparison that
    reads no discrete state (innermost place only)."""

    spec: Spec
    name: str
    problems: list[str] = field(default_factory=list)
    _named: dict[str, Use] = field(default_factory=dict)

    def _bad(self, e: Expr, why: str) -> None:
        self.problems.append(f"line {e.line}: '{show(e)}': {why}")

    def visit_Const(self, e: Const) -> Use:
        return CONST

    def visit_Name(self, e: Name) -> Use:
        k = e.kind
        if k == "param":
            return Use(theta=True) if e.name == self.name else CONST
        if k in ("input", "raw", "channel", "out"):
            return Use(varying=True)
        if k in ("derived", "guard"):
            key = f"{k}:{e.name}"
            if key not in self._named:
                src = (self.spec.derived_by_name[e.name].expr if k == "derived"
                       else self.spec.guard_by_name[e.name].expr)
                self._named[key] = self.visit(src)
            return self._named[key]
        if k == "mode_const":
            return CONST
        return Use(varying=True, state=True)  # var, pre, mode

    def visit_Neg(self, e: Neg) -> Use:
        return self.visit(e.operand)

    def visit_Not(self, e: Not) -> Use:
        return self.visit(e.operand)

    def visit_Convert(self, e: Convert) -> Use:
        return self.visit(e.operand)

    def visit_BinOp(self, e: BinOp) -> Use:
        a, b = self.visit(e.lhs), self.visit(e.rhs)
        u = _join(a, b)
        if not (a.affine and b.affine) or e.op in ("+", "-"):
            return u
        if e.op == "*" and a.theta and b.theta:
            self._bad(e, "the parameter is multiplied by itself")
        elif e.op == "*" and ((a.theta and b.varying) or (b.theta and a.varying)):
            self._bad(e, "the parameter is multiplied by a value that varies (an input, a command or the state)")
        elif e.op == "/" and b.theta:
            self._bad(e, "division by the parameter")
        elif e.op == "/" and a.theta and b.varying:
            self._bad(e, "the parameter is divided by a value that varies")
        else:
            return u
        return _join(a, b, affine=False)

    def visit_Compare(self, e: Compare) -> Use:
        a, b = self.visit(e.lhs), self.visit(e.rhs)
        u = _join(a, b)
        if not u.theta or not u.affine:
            return Use(u.theta, True, u.varying, u.state) if u.affine else u
        if u.state:
            self._bad(e, "the parameter is compared with the discrete state (a counter, flag or mode)")
            return _join(u, affine=False)
        if e.op in ("==", "!=") and u.varying:
            self._bad(e, "an equality between the parameter and a value that varies")
            return _join(u, affine=False)
        return u

    def visit_Logic(self, e: Logic) -> Use:
        return _join(self.visit(e.lhs), self.visit(e.rhs))

    def visit_Call(self, e: Call) -> Use:
        us = [self.visit(a) for a in e.args]
        u = _join(*us)
        if u.theta and u.affine:
            self._bad(e, f"the parameter occurs inside {e.func}()")
            return _join(u, affine=False)
        return u

    def visit_Cond(self, e: Cond) -> Use:
        c, a, b = self.visit(e.cond), self.visit(e.then), self.visit(e.other)
        u = _join(c, a, b)
        if (a.theta or b.theta) and a.affine and b.affine:
            self._bad(e, "the parameter is a value chosen by 'if'")
            return _join(u, affine=False)
        return u

    # ---- statements: conditions are expressions; values assigned to the state may not use it
    def stmt(self, s: Stmt) -> None:
        if isinstance(s, Assign):
            self.assign(s)
        elif isinstance(s, If):
            for c, body in s.branches:
                self.visit(c)
                for x in body:
                    self.stmt(x)
            for x in s.orelse:
                self.stmt(x)
        elif isinstance(s, Apply):
            for a in self.spec.output_by_name[s.output].assigns:
                self.assign(a)

    def assign(self, s: Assign) -> None:
        u = self.visit(s.expr)
        if not u.theta or not u.affine:
            return
        if s.target_kind == "var":
            self.problems.append(f"line {s.loc.line}: the variable {s.target} is assigned a value computed from "
                                 "the parameter (the discrete state would depend on it)")
        elif u.state:
            self.problems.append(f"line {s.loc.line}: the command {s.target} is assigned a value mixing the "
                                 "parameter and the discrete state")


def linear_problems(spec: Spec, name: str) -> list[str]:
    """Why the exact method does not apply to the parameter ``name`` ([] when it does): every
    rule, output and property is visited (the fail-safe command is not: the checker does not
    explore fail-safe ticks)."""
    v = ParamUse(spec, name)
    for r in spec.rules:
        for s in r.body:
            v.stmt(s)
    for o in spec.outputs:
        for a in o.assigns:
            v.assign(a)
    for p in spec.properties:
        v.visit(p.expr)
        if p.trigger is not None:
            v.visit(p.trigger)
    return list(dict.fromkeys(v.problems))


# ---- the symbolic tick with the parameter kept symbolic ----------------------------------------
@dataclass
class ParamTick(SymTick):
    """:class:`pss_check.engine.abstract.SymTick` with the parameter ``param`` an input-like leaf (not
    folded into a constant), so that the features are the same for every value of it."""

    param: str = ""

    def visit_Name(self, e: Name) -> Value:
        if e.kind == "param" and e.name == self.param:
            return [(1, ("i", e))]
        return super().visit_Name(e)


def _inputs_of(spec: Spec, e: Expr) -> set[str]:
    out: set[str] = set()
    for n in walk(e):
        if isinstance(n, Name):
            if n.kind in ("input", "raw"):
                out.add(n.name)
            elif n.kind == "derived":
                out |= _inputs_of(spec, spec.derived_by_name[n.name].expr)
            elif n.kind == "guard":
                out |= _inputs_of(spec, spec.guard_by_name[n.name].expr)
    return out


def _to_z3(sym: SymTick, t: int, tr: solver.ParamZ3Expr, memo: dict[int, Any]) -> Any:
    if t not in memo:
        n = sym.terms.nodes[t]
        if n[0] == "c":
            memo[t] = solver.term_bool(n[1], tr.ctx)
        elif n[0] == "a":
            memo[t] = tr.visit(sym.atoms[n[1]])
        elif n[0] == "not":
            memo[t] = solver.neg(_to_z3(sym, n[1], tr, memo))
        else:
            memo[t] = solver.conj([_to_z3(sym, n[1], tr, memo), _to_z3(sym, n[2], tr, memo)], tr.ctx)
    return memo[t]


# ---- the pieces of constant V ------------------------------------------------------------
@dataclass(frozen=True)
class _Class:
    """One class (feature valuation ``sigma`` of a component, literal valuation ``tau``) and the
    interval of parameter values it admits (before its input-free literals): from ``lo`` to
    ``hi``, each end included or not."""

    comp: int
    sigma: tuple[bool, ...]
    tau: tuple[bool, ...]
    lo: Fraction
    lo_closed: bool
    hi: Fraction
    hi_closed: bool


@dataclass(frozen=True)
class Piece:
    """A maximal sub-range of constant ``V``: from ``lo`` to ``hi``, each end included or not."""

    lo: Fraction
    lo_closed: bool
    hi: Fraction
    hi_closed: bool
    signature: tuple[frozenset[tuple[bool, ...]], ...]

    def contains(self, q: Fraction) -> bool:
        return ((self.lo < q or (q == self.lo and self.lo_closed))
                and (q < self.hi or (q == self.hi and self.hi_closed)))

    def text(self) -> str:
        return f"{'[' if self.lo_closed else '('}{self.lo}, {self.hi}{']' if self.hi_closed else ')'}"


@dataclass
class Breakpoints:
    """The exact result for one parameter: candidate ``points`` strictly inside the range, the
    range cut into ``pieces`` of constant ``V`` (in order), what it took."""

    param: str
    points: list[Fraction]
    pieces: list[Piece]
    literals: list[str]
    classes: int
    seconds: float
    queries: int = 0
    #: how many class extremes were found each way (range end, optimize, bisection)
    extremes: dict[str, int] = field(default_factory=dict)


def breakpoints(spec: Spec, name: str, timeout_ms: int = solver.timeout_ms_default) -> Breakpoints:
    """The pieces of the declared range of the real parameter ``name`` on which the set of
    feasible feature valuations is constant. Raises :class:`NotExact` (with the reason) when the
    parameter is not linear (:func:`linear_problems`) or a z3 step gives no exact answer."""
    t0 = time.perf_counter()
    p = spec.param_by_name[name]
    if p.range is None or p.type.base != "real":
        raise NotExact("not a real parameter with a declared range")
    problems = linear_problems(spec, name)
    if problems:
        raise NotExact(problems[0] + (f" (+{len(problems) - 1} more)" if len(problems) > 1 else ""))
    lo, hi = exact_value(p.range[0]), exact_value(p.range[1])
    sym = ParamTick(spec, param=name)
    try:
        sym.execute()
        roots = sym.roots()
        sym.prop_ctx = True
        for pr in spec.properties:
            roots += [sym.prop_term(e) for e in ((pr.expr, pr.trigger) if pr.trigger is not None else (pr.expr,))]
    except Unsupported as exc:
        raise NotExact(f"the symbolic tick with {name} symbolic: {exc}") from None
    feats = sym.terms.maximal_pure(roots)
    comps, _ = feature_groups(spec, sym, feats, _inputs_of)  # guard names count as their inputs here
    classes: list[_Class] = []
    stats: dict[str, int] = {}
    literal_text: list[str] = []
    roots_found: set[Fraction] = set()
    lits_of: dict[int, tuple[solver.ParamZ3Expr, list[solver.ParamLiteral]]] = {}
    for ci, fis in enumerate(comps):
        tr = solver.ParamZ3Expr(spec, ctx=solver.new_context(), param=name)
        memo: dict[int, Any] = {}
        try:
            fz = [_to_z3(sym, feats[i], tr, memo) for i in fis]
        except solver.ParamNotLinear as exc:
            raise NotExact(str(exc)) from None
        if not tr.literals:
            continue  # this component's classes do not depend on the parameter
        lits = list(tr.literals)
        lits_of[ci] = (tr, lits)
        literal_text += [show_literal(lt) for lt in lits]
        roots_found |= {lt.root for lt in lits if lt.root is not None}
        classes += _classes(ci, tr, fz, lits, lo, hi, timeout_ms, stats)
    ends = {c.lo for c in classes} | {c.hi for c in classes} | roots_found
    points = sorted(e for e in ends if lo < e < hi)
    pieces = _pieces(lo, hi, points, classes, lits_of, len(comps))
    return Breakpoints(name, points, pieces, literal_text, len(classes), time.perf_counter() - t0,
                       stats.pop("queries", 0), stats)


def show_literal(lt: solver.ParamLiteral) -> str:
    return lt.text if lt.root is None else f"{lt.text} (root {lt.root})"


def _classes(ci: int, tr: solver.ParamZ3Expr, fz: list[Any], lits: list[solver.ParamLiteral], lo: Fraction,
             hi: Fraction, timeout_ms: int, stats: dict[str, int]) -> list[_Class]:
    theta = tr.theta
    bounds = [solver.param_value(theta, ">=", lo), solver.param_value(theta, "<=", hi)]
    found, complete = solver.enumerate_classes([*fz, *(lt.symbol for lt in lits)],
                                               [*tr.side, *(tr.tie(lt) for lt in lits), *bounds], {}, timeout_ms)
    if not complete:
        raise NotExact("z3 could not enumerate the classes with the parameter free (unknown or too many)")
    out: list[_Class] = []
    nf = len(fz)
    keep = [lt.definition for lt in lits if not lt.input_free]
    for vals, _model in found:
        sigma, tau = vals[:nf], vals[nf:]
        dirs = {lt.up(v) for lt, v in zip(lits, tau, strict=True) if not lt.input_free}
        if None in dirs:  # pragma: no cover - the syntactic test rejects these first
            raise NotExact("an equality between the parameter and an input")
        cons = [*tr.side, *(tr.tie(lt) for lt in lits if not lt.input_free),
                *(solver.eq_value(f, v) for f, v in zip(fz, sigma, strict=True)),
                *(solver.eq_value(lt.symbol, v) for lt, v in zip(lits, tau, strict=True)), *bounds]
        a, a_closed, b, b_closed = lo, True, hi, True
        for up in (True, False):  # True: the infimum, needed only when some literal bounds p from below
            if up not in dirs:
                continue  # only upper bounds on p: the set reaches the low end (a down-set), and vice versa
            ext = solver.param_extreme(cons, theta, maximize=not up, end=lo if up else hi, keep=keep, ties=tr.side,
                                       timeout_ms=timeout_ms)
            stats["queries"] = stats.get("queries", 0) + ext.queries
            stats[ext.how] = stats.get(ext.how, 0) + 1
            if ext.status != "ok" or ext.value is None:
                raise NotExact(ext.why)
            if up:
                a, a_closed = ext.value, ext.attained
            else:
                b, b_closed = ext.value, ext.attained
        if len(dirs) > 1 and a < b:  # bounded from both sides: is every value in between admitted?
            r = solver.param_convex(cons, theta, a, b, keep, tr.side, timeout_ms)
            if r != "unsat":
                why = "has a gap" if r == "sat" else "could not be proved free of gaps"
                raise NotExact(f"the set of values of the parameter an input class admits {why} in ({a}, {b}) "
                               f"({'; '.join(lt.text for lt in lits if not lt.input_free)})")
        out.append(_Class(ci, sigma, tau, a, a_closed, b, b_closed))
    return out


def _admits(c: _Class, q: Fraction, lits: list[solver.ParamLiteral], theta: Any) -> bool:
    if not ((c.lo < q or (q == c.lo and c.lo_closed)) and (q < c.hi or (q == c.hi and c.hi_closed))):
        return False
    return all(solver.literal_at(lt, theta, q) == v for lt, v in zip(lits, c.tau, strict=True) if lt.input_free)


def _pieces(lo: Fraction, hi: Fraction, points: list[Fraction], classes: Iterable[_Class],
            lits_of: dict[int, tuple[solver.ParamZ3Expr, list[solver.ParamLiteral]]], n_comps: int) -> list[Piece]:
    cls = list(classes)
    ends = [lo, *points, hi] if hi > lo else [lo]
    elementary: list[tuple[Fraction, bool, Fraction, bool, Fraction]] = []
    for i, a in enumerate(ends):
        elementary.append((a, True, a, True, a))
        if i + 1 < len(ends):
            b = ends[i + 1]
            elementary.append((a, False, b, False, (a + b) / 2))
    out: list[Piece] = []
    for a, ac, b, bc, q in elementary:
        sig = tuple(frozenset(c.sigma for c in cls if c.comp == ci and _admits(c, q, lits_of[ci][1],
                                                                                lits_of[ci][0].theta))
                    for ci in range(n_comps) if ci in lits_of)
        if out and out[-1].signature == sig:
            last = out[-1]
            out[-1] = Piece(last.lo, last.lo_closed, b, bc, sig)
        else:
            out.append(Piece(a, ac, b, bc, sig))
    return out
