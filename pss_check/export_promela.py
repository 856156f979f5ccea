"""Export a spec's tick to Promela (SPIN) with pss-check's input abstraction.

The exported model is the finite graph that :func:`pss_check.engine.explore.explore` builds:

* **Inputs.** Each tick chooses one of the abstraction's input classes
  (:func:`pss_check.engine.abstract.abstract`). Inputs reach the rules only through *atomic
  predicates* (comparisons over inputs and parameters, boolean inputs); the exporter gives
  each atomic predicate a boolean whose value per class is its value on the class's
  representative input (evaluated with the reference float semantics, exactly the input that
  pss-check steps with). No real arithmetic is exported.
* **Reals.** A real-valued state variable (``value``, e.g. the recovery steer) is an index
  into its finite value set; a real command channel of the working command is an index into
  the finite table of values the rules can write to it (index 0 is the nominal input).
  Comparisons over them are expanded over those finite cases at export time.
* **Counters** saturate with the caps of :func:`pss_check.engine.explore.saturation_caps`: the
  value ``cap`` means "cap or more". A tick from ``cap`` is computed with ``cap``; a counter
  that can count down from ``cap`` is also stepped from ``cap + 1`` (a shadow run) and, when
  the two disagree, every value up to ``cap`` is a successor — exactly pss-check's rule.
* **Rules** are straight-line code produced by one expression visitor per backend over the
  typed AST (:class:`PromelaExpr`; the UPPAAL backend subclasses the same case logic).

Model shape (Promela)::

    active proctype shield() {
      do
      :: atomic { if :: cls0 = M_0 :: ... :: cls0 = M_K-1 fi;  /* the class, as atom bit masks */
                  d_step { decode atoms; shadow runs; tick; asserts; saturate; cls0 = 0 };
                  [omega follow-up choice] }
      od }

Only the discrete state is stored: every auxiliary used within the ``d_step`` is ``hidden``,
and the two auxiliaries read across steps of the atomic sequence (the class masks ``cls<i>`` and the follow-up
flags) are reset to 0 before the sequence ends. SPIN's *states stored* therefore equals the
number of reachable discrete states, and *transitions* (= stored + matched) equals
pss-check's transitions + 1 (SPIN counts the initial state as stored). Compile with
``spin -o2 -a`` so SPIN does not drop a state variable that is written but never read.

Properties: invariants are ``assert``s at the end of the tick (``-DNO_INVARIANTS`` removes
them); ``reachable`` properties become ``assert(!expr)`` under ``-DREACH_<id>`` (a violation
is a witness); ``response`` properties get a monitor byte under ``-DRESPONSE_<id>`` (it adds
state, so it is off by default).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pss_spec.expr import (
    BOOL,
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
from pss_spec.interp import safe_div
from pss_spec.model import Apply, Assign, If, Spec, Stmt, StmtVisitor
from pss_spec.quoting import c_comment

from .engine.abstract import Abstraction, abstract
from .engine.explore import saturation_caps
from .engine.vec import VecEval
from .export_common import (
    ExportError,
    PropertyTerm,
    atom_key,
    atom_order,
    c_ident,
    channel_legend,
    class_inputs,
    follow_condition,
    main_run,
    mode_legend,
    num,
    prepared_model,
    property_terms,
    provenance,
    same_name,
    shadow_runs,
    state_decls,
    store_state,
    writer_factory,
)
from .show import show

__all__ = [
    "ExportError",
    "PromelaExpr",
    "TickModel",
    "build_model",
    "export_promela",
    "property_exprs",
]


# A numeric value during export is a list of mutually exclusive cases (guard, leaf):
#   ("k", python value)  a constant (mode constants are their index)
#   ("i", Expr)          an input-only expression (compared -> an atomic predicate)
#   ("p", str)           an integer expression over the discrete state, in the backend's syntax
Leaf = tuple[str, Any]
Cases = list[tuple[str, Leaf]]

TRUE, FALSE = "1", "0"


def property_exprs(spec: Spec) -> list[tuple[str, Expr]]:
    """(id, expr) of every property expression, triggers as ``id/trigger`` (pss-check's order)."""
    out: list[tuple[str, Expr]] = []
    for p in spec.properties:
        out.append((p.id, p.expr))
        if p.trigger is not None:
            out.append((p.id + "/trigger", p.trigger))
    return out


@dataclass
class TickModel:
    """Everything both backends need: abstraction, domains, caps, atoms and channel tables."""

    spec: Spec
    ab: Abstraction
    caps: dict[str, int]
    domains: dict[str, list[Any]]  # value variables: their finite value sets (init first)
    atoms: dict[str, Expr] = field(default_factory=dict)  # show(expr) -> atomic predicate
    atom_names: dict[str, str] = field(default_factory=dict)
    tables: dict[str, list[Leaf]] = field(default_factory=dict)  # numeric channel -> leaves
    failsafe_classes: list[int] = field(default_factory=list)
    _ev: VecEval | None = None

    @property
    def n_classes(self) -> int:
        return len(self.ab.classes)

    def atom(self, e: Expr) -> str:
        key = show(e)
        if key not in self.atoms:
            self.atoms[key] = e
            self.atom_names[key] = f"a{len(self.atom_names)}"
        return self.atom_names[key]

    def atom_values(self) -> dict[str, np.ndarray]:
        """name -> value of the atomic predicate on each class representative."""
        if self._ev is None:
            self._ev = VecEval(self.spec, inputs=self.ab.input_arrays())
        k = self.n_classes
        out = {}
        for key, e in self.atoms.items():
            v = np.broadcast_to(np.asarray(self._ev.visit(e), dtype=bool), (k,))
            out[self.atom_names[key]] = v.copy()
        return out

    def leaf_index(self, channel: str, leaf: Leaf) -> int:
        tbl = self.tables[channel]
        for j, x in enumerate(tbl):
            if _leaf_eq(x, leaf):
                return j
        tbl.append(leaf)
        return len(tbl) - 1

    def countdown_counters(self) -> list[str]:
        """Saturated counters with an assignment other than a constant or ``c + k`` (k >= 0):
        only these can come down from ``cap`` differently from ``cap + 1``."""
        out = []
        for v in self.spec.variables:
            if v.name not in self.caps:
                continue
            for a in _assigns(self.spec):
                if a.target == v.name and not _monotone(self.spec, a.expr, v.name):
                    out.append(v.name)
                    break
        return out


def _leaf_eq(a: Leaf, b: Leaf) -> bool:
    if a[0] != b[0]:
        return False
    if a[0] == "k":
        return type(a[1]) is type(b[1]) and a[1] == b[1]
    if a[0] == "i":
        return show(a[1]) == show(b[1])
    return bool(a[1] == b[1])


def _assigns(spec: Spec) -> list[Assign]:
    out: list[Assign] = []

    def go(body: tuple[Stmt, ...]) -> None:
        for s in body:
            if isinstance(s, Assign):
                out.append(s)
            elif isinstance(s, If):
                for _c, br in s.branches:
                    go(br)
                go(s.orelse)

    for r in spec.rules:
        go(r.body)
    return out


def _monotone(spec: Spec, e: Expr, var: str) -> bool:
    """``e`` is constant, or ``var + k`` with a non-negative constant k."""
    names = [n for n in walk(e) if isinstance(n, Name)]
    if all(n.kind == "param" for n in names):
        return True
    if isinstance(e, BinOp) and e.op == "+" and isinstance(e.lhs, Name) and e.lhs.name == var \
            and e.lhs.kind == "var":
        rest = [n for n in walk(e.rhs) if isinstance(n, Name)]
        if all(n.kind == "param" for n in rest):
            val = VecEval(spec).visit(e.rhs)
            return bool(float(val) >= 0)
    return False


def build_model(spec: Spec, ab: Abstraction | None = None, caps: dict[str, int] | None = None) -> TickModel:
    """The abstraction (with every property, as pss-check computes it) and the saturation caps.

    ``caps``: the caps to export; pass ``Graph.caps`` of an exploration to get its exact graph
    (pss-check's exploration may raise the initial bounds of :func:`saturation_caps`)."""
    props = property_exprs(spec)
    if ab is None:
        ab = abstract(spec, [e for _i, e in props])
    if caps is None:
        caps = saturation_caps(spec, [e for _i, e in props])
    caps = dict(caps)
    domains = {v.name: ab.sym.value_domain(v.name, v.init) for v in spec.variables if v.kind == "value"}
    m = TickModel(spec, ab, caps, domains)
    for c in spec.commands:
        if spec.input_by_name[c].type != BOOL:
            m.tables[c] = [("i", Name(c, kind="input", ty=spec.input_by_name[c].type))]
    # classes whose representative makes a derived signal non-finite: fail-safe, state held
    if spec.derived:
        ev = VecEval(spec, inputs=ab.input_arrays())
        fs = np.zeros(len(ab.classes), dtype=bool)
        for d in spec.derived:
            v = np.broadcast_to(np.asarray(ev.visit(d.expr)), (len(ab.classes),))
            if v.dtype.kind == "f":
                fs |= ~np.isfinite(v)
        m.failsafe_classes = [int(i) for i in np.nonzero(fs)[0]]
    return m


# ---- boolean string helpers (shared syntax: && || !) ---------------------------------------
def band(a: str, b: str) -> str:
    if a == FALSE or b == FALSE:
        return FALSE
    if a == TRUE:
        return b
    if b == TRUE:
        return a
    return f"({a} && {b})"


def bor(a: str, b: str) -> str:
    if a == TRUE or b == TRUE:
        return TRUE
    if a == FALSE:
        return b
    if b == FALSE:
        return a
    return f"({a} || {b})"


def bnot(a: str) -> str:
    if a == TRUE:
        return FALSE
    if a == FALSE:
        return TRUE
    return f"!{a}" if a.startswith("(") or a.isidentifier() else f"!({a})"


_CMP: dict[str, Callable[[Any, Any], bool]] = {
    "<": lambda p, q: p < q, "<=": lambda p, q: p <= q, ">": lambda p, q: p > q,
    ">=": lambda p, q: p >= q, "==": lambda p, q: p == q, "!=": lambda p, q: p != q}


def _int_const(x: Any, node: Expr) -> str:
    if isinstance(x, bool):
        return "1" if x else "0"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, float) and x.is_integer():
        return str(int(x))
    raise ExportError(f"line {node.line}: the non-integer constant {x!r} meets the discrete state "
                      f"in '{show(node)}'; only integer arithmetic is exported")


class CaseVisitor(ExprVisitor[Any]):
    """Backend-independent case expansion of the typed AST.

    Boolean nodes return a boolean expression (a string in the backend's syntax); numeric
    and mode nodes return :data:`Cases`. ``var``/``pre``/``channel`` names map to backend
    variables through ``var_name``, ``pre_name`` and ``chan_name``; subclasses give the
    syntax of conditional expressions (:meth:`ite`)."""

    def __init__(self, model: TickModel, var_name: Callable[[str], str],
                 pre_name: Callable[[str], str], chan_name: Callable[[str], str],
                 mode_name: str = "mode") -> None:
        self.m = model
        self.spec = model.spec
        self.var_name = var_name
        self.pre_name = pre_name
        self.chan_name = chan_name
        self.mode_name = mode_name

    # ---- syntax hooks -------------------------------------------------------------
    def ite(self, c: str, a: str, b: str) -> str:  # pragma: no cover - overridden
        raise NotImplementedError

    def band(self, a: str, b: str) -> str:
        """``a and b`` (C-like ``&&`` unless a backend has no such operator)."""
        return band(a, b)

    def bor(self, a: str, b: str) -> str:
        """``a or b``."""
        return bor(a, b)

    def bnot(self, a: str) -> str:
        """``not a``."""
        return bnot(a)

    def compare(self, a: str, op: str, b: str) -> str:
        """The boolean value of ``a op b`` (``op``: ``== != < <= > >=``)."""
        return f"({a} {op} {b})"

    # ---- helpers ------------------------------------------------------------------
    def bool_of(self, e: Expr) -> str:
        r = self.visit(e)
        if not isinstance(r, str):
            raise ExportError(f"line {e.line}: '{show(e)}' is not boolean")
        return r

    def cases_of(self, e: Expr) -> Cases:
        r = self.visit(e)
        if isinstance(r, str):
            raise ExportError(f"line {e.line}: boolean '{show(e)}' used as a number")
        return list(r)

    def merge(self, cs: Cases) -> Cases:
        out: list[tuple[str, Leaf]] = []
        for g, leaf in cs:
            if g == FALSE:
                continue
            for j, (g2, l2) in enumerate(out):
                if _leaf_eq(l2, leaf):
                    out[j] = (self.bor(g2, g), l2)
                    break
            else:
                out.append((g, leaf))
        return out

    def int_expr(self, cs: Cases, node: Expr) -> str:
        """An integer expression for cases whose leaves are constants or state expressions."""
        parts: list[tuple[str, str]] = []
        for g, leaf in cs:
            if leaf[0] == "i":
                raise ExportError(f"line {node.line}: '{show(node)}' gives the discrete state a value "
                                  "computed from inputs; its domain is not finite")
            parts.append((g, _int_const(leaf[1], node) if leaf[0] == "k" else str(leaf[1])))
        if not parts:
            raise ExportError(f"line {node.line}: no value for '{show(node)}'")  # pragma: no cover
        acc = parts[-1][1]
        for g, x in reversed(parts[:-1]):
            acc = self.ite(g, x, acc)
        return acc

    def _leaf_expr(self, leaf: Leaf, like: Expr) -> Expr:
        if leaf[0] == "i":
            return leaf[1]  # type: ignore[no-any-return]
        return Const(leaf[1], ty=like.ty)

    def _p(self, leaf: Leaf, node: Expr) -> str:
        return _int_const(leaf[1], node) if leaf[0] == "k" else str(leaf[1])

    def lift1(self, cs: Cases, node: Expr, k_op: Callable[[Any], Any],
              i_build: Callable[[Expr], Expr], p_build: Callable[[str], str] | None) -> Cases:
        out: Cases = []
        for g, leaf in cs:
            if leaf[0] == "k":
                out.append((g, ("k", k_op(leaf[1]))))
            elif leaf[0] == "i":
                out.append((g, ("i", i_build(leaf[1]))))
            else:
                if p_build is None:
                    raise ExportError(f"line {node.line}: '{show(node)}' applied to the discrete state "
                                      "cannot be exported (no real arithmetic in the finite model)")
                out.append((g, ("p", p_build(str(leaf[1])))))
        return self.merge(out)

    def lift2(self, a: Cases, b: Cases, node: Expr, k_op: Callable[[Any, Any], Any],
              i_build: Callable[[Expr, Expr], Expr], p_build: Callable[[str, str], str] | None) -> Cases:
        out: Cases = []
        for ga, la in a:
            for gb, lb in b:
                g = self.band(ga, gb)
                if g == FALSE:
                    continue
                kinds = {la[0], lb[0]}
                if kinds == {"k"}:
                    out.append((g, ("k", k_op(la[1], lb[1]))))
                elif "p" in kinds and "i" in kinds:
                    raise ExportError(f"line {node.line}: '{show(node)}' mixes an input and the discrete state")
                elif "p" in kinds:
                    if p_build is None:
                        raise ExportError(f"line {node.line}: '{show(node)}' on the discrete state cannot be "
                                          "exported (integer semantics would differ)")
                    out.append((g, ("p", p_build(self._p(la, node), self._p(lb, node)))))
                else:
                    out.append((g, ("i", i_build(self._leaf_expr(la, node), self._leaf_expr(lb, node)))))
        return self.merge(out)

    # ---- visitor ------------------------------------------------------------------
    def visit_Const(self, e: Const) -> Any:
        if isinstance(e.value, bool):
            return TRUE if e.value else FALSE
        if isinstance(e.value, str):
            return [(TRUE, ("k", self.spec.modes.index(e.value)))]
        return [(TRUE, ("k", e.value))]

    def visit_Name(self, e: Name) -> Any:
        k = e.kind
        spec = self.spec
        if k == "param":
            val = spec.param_by_name[e.name].value
            if isinstance(val, bool):
                return TRUE if val else FALSE
            return [(TRUE, ("k", val))]
        if k in ("input", "raw", "derived"):
            if e.ty == BOOL:
                return self.m.atom(Name(e.name, kind=k, ty=BOOL))
            return [(TRUE, ("i", e))]
        if k in ("var", "pre"):
            var = spec.variable_by_name[e.name]
            n = self.var_name(e.name) if k == "var" else self.pre_name(e.name)
            if var.type == BOOL:
                return n
            if var.kind == "value":
                dom = self.m.domains[e.name]
                if len(dom) == 1:
                    return [(TRUE, ("k", dom[0]))]
                return [(self.compare(n, "==", str(j)), ("k", x)) for j, x in enumerate(dom)]
            return [(TRUE, ("p", n))]
        if k in ("channel", "out"):
            n = self.chan_name(e.name)
            if spec.input_by_name[e.name].type == BOOL:
                return n
            tbl = self.m.tables[e.name]
            if len(tbl) == 1:
                return [(TRUE, tbl[0])]
            return [(self.compare(n, "==", str(j)), leaf) for j, leaf in enumerate(tbl)]
        if k == "guard":
            return self.visit(spec.guard_by_name[e.name].expr)
        if k == "mode":
            return [(TRUE, ("p", self.mode_name))]
        if k == "mode_const":
            return [(TRUE, ("k", spec.modes.index(e.name)))]
        raise ExportError(f"line {e.line}: name kind {k!r} of '{e.name}' cannot be exported")

    def visit_Neg(self, e: Neg) -> Any:
        return self.lift1(self.cases_of(e.operand), e, lambda x: -x, lambda i: Neg(i, ty=e.ty),
                          lambda p: f"(-{p})")

    def visit_Not(self, e: Not) -> Any:
        return self.bnot(self.bool_of(e.operand))

    def visit_BinOp(self, e: BinOp) -> Any:
        ops: dict[str, Callable[[Any, Any], Any]] = {
            "+": lambda a, b: a + b, "-": lambda a, b: a - b, "*": lambda a, b: a * b, "/": safe_div}
        p_build = None if e.op == "/" else (lambda a, b: f"({a} {e.op} {b})")
        return self.lift2(self.cases_of(e.lhs), self.cases_of(e.rhs), e, ops[e.op],
                          lambda a, b: BinOp(e.op, a, b, ty=e.ty), p_build)

    def visit_Compare(self, e: Compare) -> Any:
        if e.lhs.ty is not None and e.lhs.ty.base == "bool":
            x, y = self.bool_of(e.lhs), self.bool_of(e.rhs)
            return self.compare(x, e.op, y)
        a, b = self.cases_of(e.lhs), self.cases_of(e.rhs)
        out = FALSE
        for ga, la in a:
            for gb, lb in b:
                g = self.band(ga, gb)
                if g == FALSE:
                    continue
                kinds = {la[0], lb[0]}
                if kinds == {"k"}:
                    r = TRUE if _CMP[e.op](la[1], lb[1]) else FALSE
                elif "p" in kinds and "i" in kinds:
                    raise ExportError(f"line {e.line}: '{show(e)}' mixes an input and the discrete state")
                elif "p" in kinds:
                    r = self.compare(self._p(la, e), e.op, self._p(lb, e))
                else:
                    r = self.m.atom(Compare(e.op, self._leaf_expr(la, e), self._leaf_expr(lb, e), ty=BOOL))
                out = self.bor(out, self.band(g, r))
        return out

    def visit_Logic(self, e: Logic) -> Any:
        a, b = self.bool_of(e.lhs), self.bool_of(e.rhs)
        if e.op == "and":
            return self.band(a, b)
        if e.op == "or":
            return self.bor(a, b)
        return self.bor(self.bnot(a), b)

    def visit_Call(self, e: Call) -> Any:
        f = e.func
        if len(e.args) == 1:
            pyf: dict[str, Callable[[Any], Any]] = {
                "abs": abs, "sqrt": lambda v: math.sqrt(v) if v >= 0 else math.nan,
                "sin": lambda v: math.sin(math.radians(v)), "cos": lambda v: math.cos(math.radians(v))}
            p1 = (lambda p: self.ite(f"({p} < 0)", f"(-{p})", p)) if f == "abs" else None
            return self.lift1(self.cases_of(e.args[0]), e, pyf[f], lambda i: Call(f, (i,), ty=e.ty), p1)
        op = "<" if f == "min" else ">"
        return self.lift2(self.cases_of(e.args[0]), self.cases_of(e.args[1]), e,
                          min if f == "min" else max, lambda a, b: Call(f, (a, b), ty=e.ty),
                          lambda a, b: self.ite(f"({b} {op} {a})", b, a))

    def visit_Cond(self, e: Cond) -> Any:
        c = self.bool_of(e.cond)
        if e.ty == BOOL:
            return self.bor(self.band(c, self.bool_of(e.then)), self.band(self.bnot(c), self.bool_of(e.other)))
        out = [(self.band(c, g), leaf) for g, leaf in self.cases_of(e.then)]
        out += [(self.band(self.bnot(c), g), leaf) for g, leaf in self.cases_of(e.other)]
        return self.merge(out)

    def visit_Convert(self, e: Convert) -> Any:
        fr = e.factor
        fac: Any = fr.numerator if fr.denominator == 1 else float(fr)
        p_build = (lambda p: p if fac == 1 else f"({p} * {fac})") if fr.denominator == 1 else None
        return self.lift1(self.cases_of(e.operand), e, lambda v: v * fac, lambda i: Convert(i, fr, ty=e.ty),
                          p_build)


class PromelaExpr(CaseVisitor):
    """The Promela backend of the expression AST."""

    def ite(self, c: str, a: str, b: str) -> str:
        return f"({c} -> {a} : {b})"


# ---- statements ----------------------------------------------------------------------------
class StmtWriter(StmtVisitor[None]):
    """Straight-line statements of one tick, backend syntax given by the subclass."""

    indent = "  "

    def __init__(self, vis: CaseVisitor) -> None:
        self.vis = vis
        self.m = vis.m
        self.lines: list[str] = []
        self.depth = 0

    # syntax hooks
    def assign(self, target: str, value: str, boolean: bool = False) -> None:  # pragma: no cover
        raise NotImplementedError

    def if_open(self, c: str) -> list[str]:  # pragma: no cover - overridden
        """The lines that open a branch taken where ``c`` holds."""
        raise NotImplementedError

    #: the line between a branch and the rest of the chain, the line that ends the chain, and the
    #: statement of a branch that would be empty (None: an empty branch is allowed)
    if_else = ""
    if_end = ""
    if_empty: str | None = None

    def if_chain(self, branches: list[tuple[str, Callable[[], None]]], orelse: Callable[[], None]) -> None:
        """The first branch whose condition holds, else ``orelse``: constant conditions are
        decided here, the others nest as if/else in the backend's syntax."""
        if not branches:
            orelse()
            return
        (c, run), rest = branches[0], branches[1:]
        if c == TRUE:
            run()
            return
        if c == FALSE:
            self.if_chain(rest, orelse)
            return
        for line in self.if_open(c):
            self.out(line)
        self._branch(run)
        self.out(self.if_else)
        self._branch(lambda: self.if_chain(rest, orelse))
        self.out(self.if_end)

    def _branch(self, run: Callable[[], None]) -> None:
        self.depth += 1
        n0 = len(self.lines)
        run()
        if self.if_empty is not None and len(self.lines) == n0:
            self.out(self.if_empty)
        self.depth -= 1

    def out(self, s: str) -> None:
        self.lines.append(self.indent * self.depth + s)

    def select(self, target: str, cs: list[tuple[str, int]]) -> None:
        """Assign the index of the true case (cases are mutually exclusive and exhaustive)."""
        if len(cs) == 1:
            self.assign(target, str(cs[0][1]))
            return
        self.assign(target, self.vis.int_expr([(g, ("k", j)) for g, j in cs], Const(0)))

    # the statement visitor (no context: the writer's depth is its indentation)
    def visit_Assign(self, a: Assign, ctx: None) -> None:
        spec = self.vis.spec
        vis = self.vis
        if a.target_kind == "var":
            var = spec.variable_by_name[a.target]
            tgt = vis.var_name(a.target)
            if var.type == BOOL:
                self.assign(tgt, vis.bool_of(a.expr), True)
            elif var.kind == "value":
                dom = self.m.domains[a.target]
                cs: list[tuple[str, int]] = []
                for g, leaf in vis.cases_of(a.expr):
                    if leaf[0] != "k":
                        raise ExportError(f"{a.loc}: value variable {a.target} assigned a non-constant "
                                          f"'{show(a.expr)}'")
                    idx = next((j for j, x in enumerate(dom) if x == leaf[1]), None)
                    if idx is None:
                        raise ExportError(f"{a.loc}: {leaf[1]!r} is outside the domain {dom} of {a.target}")
                    cs.append((g, idx))
                self.select(tgt, _merge_idx(cs, self.vis))
            else:
                self.assign(tgt, vis.int_expr(vis.cases_of(a.expr), a.expr))
        else:
            self.chan_assign(a.target, a.expr, a)

    def chan_assign(self, ch: str, e: Expr, a: Assign) -> None:
        vis = self.vis
        tgt = vis.chan_name(ch)
        if vis.spec.input_by_name[ch].type == BOOL:
            self.assign(tgt, vis.bool_of(e), True)
            return
        cs = [(g, self.m.leaf_index(ch, leaf)) for g, leaf in vis.cases_of(e)]
        self.select(tgt, _merge_idx(cs, self.vis))

    def visit_Apply(self, s: Apply, ctx: None) -> None:
        spec = self.vis.spec
        o = spec.output_by_name[s.output]
        for a in o.assigns:
            self.chan_assign(a.target, a.expr, a)
        self.assign(self.vis.mode_name, str(spec.modes.index(o.state)))

    def visit_If(self, s: If, ctx: None) -> None:
        # conditions are rendered in order: each one sees the state its branch sees
        branches: list[tuple[str, Callable[[], None]]] = [
            (self.vis.bool_of(c), _runner(self, br)) for c, br in s.branches]
        self.if_chain(branches, _runner(self, s.orelse))

    def tick(self) -> None:
        """The rules of one tick: channels start at the nominal inputs, mode at the default."""
        spec = self.vis.spec
        for c in spec.commands:
            if spec.input_by_name[c].type == BOOL:
                self.assign(self.vis.chan_name(c), self.m.atom(Name(c, kind="input", ty=BOOL)), True)
            else:
                self.assign(self.vis.chan_name(c), "0")
        self.assign(self.vis.mode_name, str(spec.modes.index(spec.default_state)))
        for r in spec.rules:
            self.visit_body(r.body, None)


def _runner(w: StmtWriter, body: tuple[Stmt, ...]) -> Callable[[], None]:
    return lambda: w.visit_body(body, None)


def _merge_idx(cs: list[tuple[str, int]], vis: CaseVisitor) -> list[tuple[str, int]]:
    out: dict[int, str] = {}
    for g, j in cs:
        if g != FALSE:
            out[j] = vis.bor(out.get(j, FALSE), g)
    return [(g, j) for j, g in out.items()]


class PromelaStmts(StmtWriter):
    if_else, if_end, if_empty = ":: else ->", "fi;", "skip;"

    def assign(self, target: str, value: str, boolean: bool = False) -> None:
        self.out(f"{target} = {value};")

    def if_open(self, c: str) -> list[str]:
        return ["if", f":: {c} ->"]


# ---- the model -----------------------------------------------------------------------------
def _ptype(lo: int, hi: int) -> str:
    if lo >= 0 and hi <= 255:
        return "byte"
    if lo >= -32768 and hi <= 32767:
        return "short"
    return "int"


@dataclass
class _ClassBits:
    """The input class as bit masks of its atomic predicates (one ``int`` per 31 of them, a last
    bit ``fsafe`` for an invalid representative), decoded inside the ``d_step`` (SPIN limits the
    length of a ``d_step`` and of an inline)."""

    m: TickModel
    values: dict[str, np.ndarray]
    bitnames: list[str]

    @property
    def masks(self) -> list[str]:
        return [f"cls{i}" for i in range(max(1, -(-len(self.bitnames) // 31)))]

    def of(self, k: int) -> list[int]:
        """The masks of class ``k``."""
        out = [0] * len(self.masks)
        for j, a in enumerate(self.bitnames):
            bit = (k in self.m.failsafe_classes) if a == "fsafe" else bool(self.values[a][k])
            if bit:
                out[j // 31] |= 1 << (j % 31)
        return out

    def decode(self) -> list[str]:
        masks = self.masks
        return [f"    {a} = ({masks[j // 31]} >> {j % 31}) & 1;" for j, a in enumerate(self.bitnames)]


def export_promela(spec: Spec, model: TickModel | None = None) -> str:
    """The Promela model of ``spec`` (deterministic text; see the module docstring)."""
    m = prepared_model(spec, model)
    down = m.countdown_counters()
    writer = writer_factory(m, PromelaStmts, PromelaExpr, same_name, c_ident)

    # 1. shadow runs (from cap + 1), 2. the main run, 3. properties — rendered first so that
    # the atoms and channel tables are complete before the declarations are written.
    shadow = shadow_runs(m, down, writer, same_name, 2, lambda x, cap: f"if :: v_{x} == {cap} ->",
                         (":: else -> skip", "fi;"))
    main = main_run(m, writer, same_name, 2)
    terms = property_terms(spec, main.vis)
    values = m.atom_values()
    anames = atom_order(values)
    bits = _ClassBits(m, values, list(anames) + (["fsafe"] if m.failsafe_classes else []))
    tick = [*shadow, *main.lines, *_follow_flags(m, down), *_property_lines(terms),
            *store_state(spec, m.caps, same_name, "    ", lambda x, cap: f"(w_{x} > {cap} -> {cap} : w_{x})")]
    return "\n".join([*_header(spec, m, anames), *_declarations(m, down, anames, bits, terms),
                      *_proctype(m, down, bits, tick)]) + "\n"


def _follow_flags(m: TickModel, down: list[str]) -> list[str]:
    return [f"    hf_{c} = ({follow_condition(c, m.caps[c])});" for c in down]


def _property_lines(terms: list[PropertyTerm]) -> list[str]:
    """Invariants as asserts, reachable properties as ``assert(!expr)`` (a violation is a witness),
    responses as a monitor ``pend_<id>`` of the oldest pending obligation (each under its macro)."""
    out: list[str] = []
    for t in terms:
        p, e, pid = t.prop, t.expr, c_ident(t.prop.id)
        if t.kind == "invariant":
            out += ["#ifndef NO_INVARIANTS", f"    assert({e}); /* invariant {p.id} */", "#endif"]
        elif t.kind == "reachable":
            out += [f"#ifdef REACH_{pid}", f"    assert(!{e}); /* reachable {p.id}: a violation is a witness */",
                    "#endif"]
        else:
            assert p.trigger is not None
            trig, n = t.trigger, p.within
            out += [
                f"#ifdef RESPONSE_{pid}",
                f"    /* response {p.id}: {show(p.trigger)} => within {n} ticks {show(p.expr)} */",
                f"    if :: pend_{pid} > 0 && {e} -> pend_{pid} = 0",
                f"    :: pend_{pid} > 0 && !{e} -> assert(pend_{pid} > 1); pend_{pid} = pend_{pid} - 1",
                "    :: else -> skip fi;",
                f"    if :: pend_{pid} == 0 && {trig} && !{e} -> assert({n} > 0); pend_{pid} = {n}",
                "    :: else -> skip fi;", "#endif"]
    return out


def _header(spec: Spec, m: TickModel, anames: list[str]) -> list[str]:
    return [
        "/* " + c_comment(provenance(spec, "Promela")),
        " * generated by pss_check.export_promela with pss-check's input abstraction. Do not edit.",
        f" * {m.n_classes} input classes over {len(anames)} atomic predicates; "
        f"{len(spec.variables)} state variables.",
        " * Verify: spin -o2 -a FILE && gcc -O2 -DSAFETY -DNOREDUCE -o pan pan.c && ./pan -m10000000",
        " * States stored = reachable discrete states; transitions = pss-check's transitions + 1. */",
        "",
    ]


def _declarations(m: TickModel, down: list[str], anames: list[str], bits: _ClassBits,
                  terms: list[PropertyTerm]) -> list[str]:
    """Globals: the hidden atoms, the stored state and monitors, what is read across the steps of
    the atomic tick, the hidden auxiliaries of the tick, and the classes' representatives."""
    spec = m.spec
    L = ["/* atomic predicates (hidden: decoded from the class inside the tick) */"]
    L += [f"hidden byte {a}; /* {atom_key(m, a)} */" for a in anames]
    L += ["", "/* discrete state (stored) */"]
    for d in state_decls(m):
        ty = "bit" if d.kind == "flag" else ("int" if d.hi is None else _ptype(d.lo, d.hi))
        L.append(f"{ty} v_{d.var.name} = {d.init}; /* {d.legend(num)} */")
    for t in terms:
        if t.kind == "response":
            pid = c_ident(t.prop.id)
            L += ["#ifdef RESPONSE_" + pid,
                  f"byte pend_{pid} = 0; /* monitor: ticks left for the oldest pending obligation */", "#endif"]
    L += ["", "/* read across steps of the atomic tick, reset to 0 before it ends */"]
    L += [f"int {c0} = 0; /* the input class: bit j = atomic predicate j */" for c0 in bits.masks]
    L += [f"bit hf_{c} = 0; /* {c} came down from its cap: every value up to it follows */" for c in down]
    L += ["", "/* auxiliaries of the tick (hidden: not in the state vector) */"]
    for c in spec.commands:
        if spec.input_by_name[c].type == BOOL:
            L.append(f"hidden byte ch_{c_ident(c)}; /* working command {c} */")
        else:
            L.append(f"hidden byte ch_{c_ident(c)}; /* working command {c}: index into "
                     f"[{channel_legend(m, c, num)}] */")
    L.append("hidden byte mode; /* " + mode_legend(spec) + " */")
    L += [f"hidden int w_{v.name};" for v in spec.variables]
    if down:
        L += [f"hidden int s_{v.name};" for v in spec.variables]
        L += [f"hidden int p2_{c};" for c in down]
    if m.failsafe_classes:
        L.append("hidden byte fsafe; /* the class's representative is invalid: fail-safe, state held */")
    L += ["", "/* input classes: representative inputs */"]
    L += [f"/* class {cl.index}: " + class_inputs(cl) + " */" for cl in m.ab.classes]
    L.append("")
    return L


def _proctype(m: TickModel, down: list[str], bits: _ClassBits, tick: list[str]) -> list[str]:
    """The process: choose a class, run the tick in a ``d_step``, then the saturation follow-up."""
    masks = bits.masks
    L = ["active proctype shield() {", "  do", "  :: atomic {", "    if"]
    for k in range(m.n_classes):
        L.append("    :: " + "; ".join(f"{c0} = {v}" for c0, v in zip(masks, bits.of(k), strict=True))
                 + f" /* class {k} */")
    L += ["    fi;", "    d_step {", *bits.decode()]
    if m.failsafe_classes:
        L.append("    if :: fsafe -> skip :: else ->")
    L += tick
    if m.failsafe_classes:
        L.append("    fi;")
    L += ["    " + "; ".join(f"{c0} = 0" for c0 in masks), "    };"]
    if down:
        L += ["    /* saturation: from 'cap or more' a count-down reaches every value up to cap */", "    if",
              "    :: true"]
        L += [f"    :: hf_{c} && v_{c} < {val} -> v_{c} = {val}" for c in down for val in range(1, m.caps[c] + 1)]
        L += ["    fi;", "    " + "; ".join(f"hf_{c} = 0" for c in down)]
    L += ["  }", "  od", "}"]
    return L
