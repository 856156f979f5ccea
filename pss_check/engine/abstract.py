"""The input abstraction: which input classes the discrete state (and every property) can tell apart.

Inputs influence a tick only through *atomic predicates*: comparisons whose operands depend on
inputs (and parameters) only, and boolean inputs. A symbolic execution of one tick
(:class:`SymTick`) — the discrete state left symbolic, the working command tracked as a
guarded list of the values it may hold, comparisons distributed over those values — turns
every condition, every assigned value, the mode and every property into a boolean term over
*atoms* and *state predicates*. The maximal atom-only subterms are the tick's **features**: for
every discrete state, the tick's successor state, mode, statement coverage and the truth of
every property are functions of the state and the feature values. Two inputs with the same
feature values are therefore indistinguishable, and one representative per satisfiable
feature valuation (a *class*, found with z3 under the inputs' physical ranges) is an exact
abstraction.

Not supported (reported as :class:`Unsupported`, which the checker turns into ``unknown``
verdicts): a comparison mixing an input and the discrete state, and a state variable that is
assigned a value computed from a continuous input (its domain would not be finite).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Mapping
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
from pss_spec.model import Apply, Assign, If, Spec, Stmt, StmtVisitor, Variable

from .. import limits
from ..show import show
from . import solver
from .vec import VecEval, number_statements

__all__ = ["Abstraction", "InputClass", "SymTick", "Unsupported", "abstract", "class_inputs", "failsafe_inputs",
           "failsafe_truths"]

FALSE, TRUE = 0, 1


class Unsupported(Exception):
    """The spec uses a construct the exact abstraction cannot handle (see module doc)."""


class Terms:
    """Hash-consed boolean terms: ids into a node table; 0 = false, 1 = true."""

    def __init__(self) -> None:
        self.nodes: list[tuple[Any, ...]] = [("c", False), ("c", True)]
        self.index: dict[tuple[Any, ...], int] = {}
        self.pure: list[bool] = [True, True]

    def _mk(self, node: tuple[Any, ...], pure: bool) -> int:
        i = self.index.get(node)
        if i is None:
            i = len(self.nodes)
            self.nodes.append(node)
            self.index[node] = i
            self.pure.append(pure)
        return i

    def atom(self, k: int) -> int:
        return self._mk(("a", k), True)

    def state(self, key: Expr) -> int:
        """A state predicate: a boolean expression over the discrete state (see :func:`state_var`)."""
        return self._mk(("s", key), False)

    def not_(self, a: int) -> int:
        if a <= 1:
            return 1 - a
        n = self.nodes[a]
        if n[0] == "not":
            return int(n[1])
        return self._mk(("not", a), self.pure[a])

    def and_(self, a: int, b: int) -> int:
        if a == FALSE or b == FALSE:
            return FALSE
        if a == TRUE:
            return b
        if b == TRUE or a == b:
            return a
        if self.not_(a) == b:
            return FALSE
        if not (self.pure[a] and self.pure[b]):
            parts = self._conjuncts(a) + self._conjuncts(b)
            pure = sorted({p for p in parts if self.pure[p]})
            if len(pure) >= 2:
                rest = sorted({p for p in parts if not self.pure[p]})
                acc = pure[0]
                for p in pure[1:]:
                    acc = self._and2(acc, p)
                for p in rest:
                    acc = self._and2(acc, p)
                return acc
        return self._and2(a, b)

    def _and2(self, a: int, b: int) -> int:
        if a == FALSE or b == FALSE:
            return FALSE
        if a == TRUE:
            return b
        if b == TRUE or a == b:
            return a
        na, nb = self.nodes[a], self.nodes[b]
        if (na[0] == "not" and na[1] == b) or (nb[0] == "not" and nb[1] == a):
            return FALSE
        a, b = min(a, b), max(a, b)
        return self._mk(("and", a, b), self.pure[a] and self.pure[b])

    def _conjuncts(self, t: int) -> list[int]:
        n = self.nodes[t]
        if n[0] == "and" and not self.pure[t]:
            return self._conjuncts(int(n[1])) + self._conjuncts(int(n[2]))
        return [t]

    def or_(self, a: int, b: int) -> int:
        return self.not_(self.and_(self.not_(a), self.not_(b)))

    def maximal_pure(self, roots: Iterable[int]) -> list[int]:
        """The maximal non-constant atom-only subterms of ``roots`` (each once, in order)."""
        out: dict[int, None] = {}
        seen: set[int] = set()
        stack = list(roots)
        while stack:
            t = stack.pop()
            if t in seen or t <= 1:
                continue
            seen.add(t)
            if self.pure[t]:
                out[t if self.nodes[t][0] != "not" else int(self.nodes[t][1])] = None
                continue
            n = self.nodes[t]
            if n[0] in ("not", "and"):
                stack.extend(int(c) for c in n[1:])
        return list(out)


# A symbolic value: a guarded list of (guard term, leaf). Leaves:
#   ("k", python value)   a constant          ("s", Expr)  a state expression
#   ("i", Expr)           an input expression ("b", term)  a boolean term
# State expressions (and state-predicate keys) are typed trees over state_var Names and
# state_const Consts, built here with every position 0: equal trees from different rules are
# equal (and hash equal), so hash-consing makes them one leaf / one predicate.
Leaf = tuple[str, Any]
Value = list[tuple[int, Leaf]]


def state_var(v: Variable) -> Name:
    """The pre-tick value of a discrete variable, as a state-expression leaf."""
    return Name(v.name, kind="var", ty=v.type)


def state_const(value: Any, like: Expr) -> Const:
    """A constant operand of a state expression, typed like the spec operand it stands for.

    ``text`` is the constant's ``repr``: 1, 1.0 and True compare equal in Python (so the
    dataclasses would too) but are different constants of a state expression.
    """
    return Const(value, text=repr(value), ty=like.ty)


@dataclass
class SymTick(ExprVisitor[Value], StmtVisitor[int]):
    """Symbolic execution of one tick (see the module docstring): the expression visitor,
    and the statement visitor whose context is the path condition (a term)."""

    spec: Spec
    terms: Terms = field(default_factory=Terms)
    atoms: list[Expr] = field(default_factory=list)
    atom_index: dict[str, int] = field(default_factory=dict)
    state: dict[str, Value] = field(default_factory=dict)
    cmd: dict[str, Value] = field(default_factory=dict)
    pre: dict[str, Value] = field(default_factory=dict)
    mode: Value = field(default_factory=list)
    pcs: list[int] = field(default_factory=list)
    prop_ctx: bool = False

    # ---- value helpers ---------------------------------------------------------------
    def merge(self, v: Value) -> Value:
        acc: dict[Any, int] = {}
        leaves: dict[Any, Leaf] = {}
        for g, leaf in v:
            if g == FALSE:
                continue
            key = (leaf[0], leaf[1] if leaf[0] != "k" else (type(leaf[1]).__name__, leaf[1]))
            acc[key] = self.terms.or_(acc.get(key, FALSE), g)
            leaves[key] = leaf
        return [(g, leaves[k]) for k, g in acc.items()]

    def atom(self, e: Expr) -> int:
        key = show(e)
        k = self.atom_index.get(key)
        if k is None:
            k = len(self.atoms)
            self.atoms.append(e)
            self.atom_index[key] = k
        return self.terms.atom(k)

    def leaf_bool(self, leaf: Leaf) -> int:
        t, x = leaf
        if t == "k":
            return TRUE if x else FALSE
        if t == "b":
            return int(x)
        if t == "i":
            return self.atom(x)
        return self.terms.state(x)

    def to_bool(self, v: Value) -> int:
        r = FALSE
        for g, leaf in v:
            r = self.terms.or_(r, self.terms.and_(g, self.leaf_bool(leaf)))
        return r

    def leaf_expr(self, leaf: Leaf, like: Expr) -> Expr:
        t, x = leaf
        if t == "i":
            return x  # type: ignore[no-any-return]
        if t == "k":
            return Const(x, ty=like.ty)
        raise Unsupported("a boolean term inside arithmetic")  # pragma: no cover

    def state_expr(self, leaf: Leaf, like: Expr) -> Expr:
        """A state-expression operand: a state leaf's tree, or a constant typed like ``like``."""
        return leaf[1] if leaf[0] == "s" else state_const(leaf[1], like)  # type: ignore[no-any-return]

    def combine(self, a: Value, b: Value, node: Expr, sides: tuple[Expr, Expr], op: Any,
                build: Callable[[Expr, Expr], Expr]) -> Value:
        out: Value = []
        for ga, la in a:
            for gb, lb in b:
                g = self.terms.and_(ga, gb)
                if g == FALSE:
                    continue
                out.append((g, self.leaf2(la, lb, node, sides, op, build)))
        return self.merge(out)

    def leaf2(self, la: Leaf, lb: Leaf, node: Expr, sides: tuple[Expr, Expr], op: Any,
              build: Callable[[Expr, Expr], Expr]) -> Leaf:
        """Apply a binary operator (``op`` on constants, else ``build`` a node) to two leaves;
        ``sides`` are the spec operands (they type the constants of a state expression)."""
        kinds = {la[0], lb[0]}
        if kinds <= {"k"}:
            return ("k", op(la[1], lb[1]))
        if "b" in kinds:
            raise Unsupported(f"line {node.line}: boolean value used in arithmetic")
        if "s" in kinds and "i" in kinds:
            raise Unsupported(f"line {node.line}: '{show(node)}' mixes an input and the discrete state")
        if "s" in kinds:
            return ("s", build(self.state_expr(la, sides[0]), self.state_expr(lb, sides[1])))
        return ("i", build(self.leaf_expr(la, node), self.leaf_expr(lb, node)))

    def unary(self, a: Value, node: Expr, op: Any, build: Callable[[Expr], Expr]) -> Value:
        out: Value = []
        for g, leaf in a:
            if leaf[0] == "k":
                out.append((g, ("k", op(leaf[1]))))
            elif leaf[0] in ("s", "i"):
                out.append((g, (leaf[0], build(leaf[1]))))
            else:
                raise Unsupported(f"line {node.line}: boolean value used in arithmetic")
        return self.merge(out)

    def boolv(self, t: int) -> Value:
        return [(TRUE, ("b", t))]

    # ---- visitor -------------------------------------------------------------------
    def visit_Const(self, e: Const) -> Value:
        return [(TRUE, ("k", e.value))]

    def visit_Name(self, e: Name) -> Value:
        k = e.kind
        if k == "param":
            return [(TRUE, ("k", self.spec.param_by_name[e.name].value))]
        if k in ("input", "raw", "derived"):
            if e.ty == BOOL:
                return self.boolv(self.atom(e))
            return [(TRUE, ("i", e))]
        if k == "channel":
            return self.cmd[e.name]
        if k == "var":
            return self.state[e.name]
        if k == "pre":
            return self.pre[e.name]
        if k == "out":
            return self.cmd[e.name]
        if k == "guard":
            return self.visit(self.spec.guard_by_name[e.name].expr)
        if k == "mode":
            return self.mode
        if k == "mode_const":
            return [(TRUE, ("k", e.name))]
        raise Unsupported(f"name kind {k}")  # pragma: no cover

    def visit_Neg(self, e: Neg) -> Value:
        return self.unary(self.visit(e.operand), e, lambda x: -x, lambda x: Neg(x, ty=e.ty))

    def visit_Not(self, e: Not) -> Value:
        return self.boolv(self.terms.not_(self.to_bool(self.visit(e.operand))))

    def visit_BinOp(self, e: BinOp) -> Value:
        from pss_spec.interp import safe_div
        ops = {"+": lambda a, b: a + b, "-": lambda a, b: a - b, "*": lambda a, b: a * b, "/": safe_div}
        return self.combine(self.visit(e.lhs), self.visit(e.rhs), e, (e.lhs, e.rhs), ops[e.op],
                            lambda x, y: BinOp(e.op, x, y, ty=e.ty))

    def visit_Compare(self, e: Compare) -> Value:
        a, b = self.visit(e.lhs), self.visit(e.rhs)
        if e.lhs.ty is not None and e.lhs.ty.base == "bool":
            x, y = self.to_bool(a), self.to_bool(b)
            t = self.terms
            eq = t.or_(t.and_(x, y), t.and_(t.not_(x), t.not_(y)))
            return self.boolv(eq if e.op == "==" else t.not_(eq))
        cmp = {"<": lambda p, q: p < q, "<=": lambda p, q: p <= q, ">": lambda p, q: p > q,
               ">=": lambda p, q: p >= q, "==": lambda p, q: p == q, "!=": lambda p, q: p != q}[e.op]
        out = FALSE
        for ga, la in a:
            for gb, lb in b:
                g = self.terms.and_(ga, gb)
                if g == FALSE:
                    continue
                leaf = self.leaf2(la, lb, e, (e.lhs, e.rhs), cmp, lambda x, y: Compare(e.op, x, y, ty=BOOL))
                out = self.terms.or_(out, self.terms.and_(g, self.leaf_bool(leaf)))
        return self.boolv(out)

    def visit_Logic(self, e: Logic) -> Value:
        a = self.to_bool(self.visit(e.lhs))
        b = self.to_bool(self.visit(e.rhs))
        t = self.terms
        if e.op == "and":
            return self.boolv(t.and_(a, b))
        if e.op == "or":
            return self.boolv(t.or_(a, b))
        return self.boolv(t.or_(t.not_(a), b))

    def visit_Call(self, e: Call) -> Value:
        import math
        vals = [self.visit(a) for a in e.args]
        pyf = {"abs": abs, "min": min, "max": max,
               "sqrt": lambda v: math.sqrt(v) if v >= 0 else math.nan,
               "sin": lambda v: math.sin(math.radians(v)), "cos": lambda v: math.cos(math.radians(v))}[e.func]
        if len(vals) == 1:
            return self.unary(vals[0], e, pyf, lambda x: Call(e.func, (x,), ty=e.ty))
        return self.combine(vals[0], vals[1], e, (e.args[0], e.args[1]), pyf,
                            lambda x, y: Call(e.func, (x, y), ty=e.ty))

    def visit_Cond(self, e: Cond) -> Value:
        c = self.to_bool(self.visit(e.cond))
        t = self.terms
        out = [(t.and_(g, c), leaf) for g, leaf in self.visit(e.then)]
        out += [(t.and_(g, t.not_(c)), leaf) for g, leaf in self.visit(e.other)]
        return self.merge(out)

    def visit_Convert(self, e: Convert) -> Value:
        f = e.factor
        fac: Any = f.numerator if f.denominator == 1 else float(f)
        return self.unary(self.visit(e.operand), e, lambda v: v * fac, lambda x: Convert(x, f, ty=e.ty))

    # ---- statements ----------------------------------------------------------------
    def assign(self, store: dict[str, Value], name: str, new: Value, pc: int) -> None:
        t = self.terms
        out = [(t.and_(pc, g), leaf) for g, leaf in new]
        out += [(t.and_(t.not_(pc), g), leaf) for g, leaf in store[name]]
        store[name] = self.merge(out)

    # the statement visitor: ``pc`` is the path condition under which the statement runs
    def visit_stmt(self, s: Stmt, pc: int) -> None:
        self.pcs.append(pc)
        super().visit_stmt(s, pc)

    def visit_Assign(self, s: Assign, pc: int) -> None:
        v = self.visit(s.expr)
        self.assign(self.state if s.target_kind == "var" else self.cmd, s.target, v, pc)

    def visit_Apply(self, s: Apply, pc: int) -> None:
        t = self.terms
        o = self.spec.output_by_name[s.output]
        for a in o.assigns:
            self.assign(self.cmd, a.target, self.visit(a.expr), pc)
        self.mode = self.merge([(t.and_(pc, TRUE), ("k", o.state))]
                               + [(t.and_(t.not_(pc), g), leaf) for g, leaf in self.mode])

    def visit_If(self, s: If, pc: int) -> None:
        t = self.terms
        remaining = pc
        for c, br in s.branches:
            cv = self.to_bool(self.visit(c))
            self.visit_body(br, t.and_(remaining, cv))
            remaining = t.and_(remaining, t.not_(cv))
        self.visit_body(s.orelse, remaining)

    def execute(self) -> None:
        spec = self.spec
        for v in spec.variables:
            leaf: Leaf = ("b", self.terms.state(state_var(v))) if v.type == BOOL else ("s", state_var(v))
            self.state[v.name] = [(TRUE, leaf)]
        self.pre = dict(self.state)
        for c in spec.commands:
            inp = spec.input_by_name[c]
            name = Name(c, kind="input", ty=inp.type)
            self.cmd[c] = self.boolv(self.atom(name)) if inp.type == BOOL else [(TRUE, ("i", name))]
        self.mode = [(TRUE, ("k", spec.default_state))]
        for r in spec.rules:
            self.visit_body(r.body, TRUE)
        for v in spec.variables:
            for _g, leaf in self.state[v.name]:
                if leaf[0] == "i":
                    raise Unsupported(f"variable {v.name} is assigned a value computed from inputs "
                                      f"({show(leaf[1])}); its domain is not finite")

    def roots(self) -> list[int]:
        """Every term the tick's behaviour depends on."""
        out = list(self.pcs)
        for store in (self.state, self.cmd):
            for v in store.values():
                for g, leaf in v:
                    out.append(g)
                    if leaf[0] == "b":
                        out.append(int(leaf[1]))
        out += [g for g, _l in self.mode]
        return out

    def prop_term(self, e: Expr) -> int:
        return self.to_bool(self.visit(e))

    def failsafe_prop_term(self, e: Expr) -> int:
        """A property's term on a **fail-safe tick** (an input NaN, infinite or outside its range):
        the state is held (variables and ``pre(v)`` are the pre-tick state), the outputs are the
        fail-safe command, the mode is the fail-safe mode. Its input atoms are left free: the
        tick's inputs are invalid, so nothing constrains them (see :func:`failsafe_truths`).
        Call after :meth:`execute`."""
        saved = (self.state, self.cmd, self.mode, self.prop_ctx)
        try:
            self.state = dict(self.pre)
            cmd = dict(self.cmd)
            for a in self.spec.failsafe.assigns:
                cmd[a.target] = self.visit(a.expr)
            self.cmd = cmd
            self.mode = [(TRUE, ("k", self.spec.failsafe.mode))]
            self.prop_ctx = True
            return self.prop_term(e)
        finally:
            self.state, self.cmd, self.mode, self.prop_ctx = saved

    def value_domain(self, var: str, init: Any) -> list[Any]:
        """The constants a value variable can hold (init first)."""
        dom = [init]
        for _g, leaf in self.state[var]:
            if leaf[0] == "k" and leaf[1] not in dom:
                dom.append(leaf[1])
        return dom


@dataclass(frozen=True)
class InputClass:
    """One satisfiable valuation of the features, with a representative input (in units)."""

    index: int
    features: tuple[bool, ...]
    inputs: dict[str, float | int | bool]


@dataclass
class Abstraction:
    spec: Spec
    sym: SymTick
    features: list[int]
    feature_text: list[str]
    classes: list[InputClass]
    complete: bool
    over_approx: list[str]
    components: list[list[str]]
    #: classes z3 found (under the over-approximation) but with no float representative:
    #: they may be real, so the checker reports ``unknown`` (one line each, with the reason)
    problems: list[str]
    #: component feature valuations found under the [-1, 1] sin/cos over-approximation and
    #: proved empty under the tighter encoding (solver.trig_ties): spurious, not classes
    excluded: list[str] = field(default_factory=list)
    #: how each class whose first z3 model failed the float re-check got its representative
    repaired: list[str] = field(default_factory=list)

    def input_arrays(self) -> dict[str, np.ndarray]:
        return {i.name: np.array([c.inputs[i.name] for c in self.classes],
                                 dtype=bool if i.type == BOOL else (np.int64 if i.type.base == "int" else float))
                for i in self.spec.inputs}


def _inputs_of(spec: Spec, e: Expr) -> set[str]:
    out: set[str] = set()
    for n in walk(e):
        if isinstance(n, Name):
            if n.kind in ("input", "raw"):
                out.add(n.name)
            elif n.kind == "derived":
                out |= _inputs_of(spec, spec.derived_by_name[n.name].expr)
    return out


def term_text(sym: SymTick, t: int) -> str:
    n = sym.terms.nodes[t]
    if n[0] == "c":
        return "true" if n[1] else "false"
    if n[0] == "a":
        return show(sym.atoms[n[1]])
    if n[0] == "s":
        return show(n[1])
    if n[0] == "not":
        return f"not ({term_text(sym, n[1])})"
    return f"({term_text(sym, n[1])} and {term_text(sym, n[2])})"


def _term_z3(sym: SymTick, t: int, tr: solver.Z3Expr, memo: dict[int, Any]) -> Any:
    if t in memo:
        return memo[t]
    n = sym.terms.nodes[t]
    if n[0] == "c":
        r = solver.term_bool(n[1], tr.ctx)
    elif n[0] == "a":
        r = tr.visit(sym.atoms[n[1]])
    elif n[0] == "not":
        r = solver.neg(_term_z3(sym, n[1], tr, memo))
    else:
        r = solver.conj([_term_z3(sym, n[1], tr, memo), _term_z3(sym, n[2], tr, memo)], tr.ctx)
    memo[t] = r
    return r


def eval_terms(sym: SymTick, ts: list[int], inputs: Mapping[str, np.ndarray]) -> np.ndarray:
    """Feature values (rows x len(ts)) of concrete inputs, with the reference semantics."""
    ev = VecEval(sym.spec, inputs=inputs)
    n = len(next(iter(inputs.values())))
    memo: dict[int, np.ndarray] = {}

    def go(t: int) -> np.ndarray:
        if t in memo:
            return memo[t]
        node = sym.terms.nodes[t]
        if node[0] == "c":
            r = np.full(n, bool(node[1]))
        elif node[0] == "a":
            r = np.broadcast_to(np.asarray(ev.visit(sym.atoms[node[1]]), dtype=bool), (n,))
        elif node[0] == "not":
            r = ~go(node[1])
        else:
            r = go(node[1]) & go(node[2])
        memo[t] = r
        return r

    return np.stack([go(t) for t in ts], axis=1) if ts else np.zeros((n, 0), dtype=bool)


def _default(spec: Spec, name: str) -> float | int | bool:
    inp = spec.input_by_name[name]
    if inp.type == BOOL:
        return False
    lo, hi = inp.range if inp.range is not None else (0.0, 0.0)
    v = min(max(0, lo), hi)
    return int(v) if inp.type.base == "int" else float(v)



def feature_groups(spec: Spec, sym: SymTick, feats: list[int],
                   inputs_of: Callable[[Spec, Expr], set[str]] | None = None
                   ) -> tuple[list[list[int]], list[set[str]]]:
    """Feature indices grouped by the inputs they read (union-find), groups in the order of their
    root input's name; and the input names each feature reads (``inputs_of`` of its atoms, by
    default :func:`_inputs_of`)."""
    inputs_of = inputs_of or _inputs_of
    parent: dict[str, str] = {}

    def find(a: str) -> str:
        while parent.setdefault(a, a) != a:
            a = parent[a]
        return a

    f_inputs: list[set[str]] = []
    for f in feats:
        names: set[str] = set()
        for t in _atoms_of(sym, f):
            names |= inputs_of(spec, sym.atoms[t])
        f_inputs.append(names)
        ns = sorted(names)
        for a in ns[1:]:
            parent[find(a)] = find(ns[0])
    groups: dict[str, list[int]] = {}
    for fi, names in enumerate(f_inputs):
        groups.setdefault(find(min(names)) if names else "", []).append(fi)
    return [groups[k] for k in sorted(groups)], f_inputs

def abstract(spec: Spec, props: Iterable[Expr] = (), timeout_ms: int = solver.timeout_ms_default) -> Abstraction:
    """Symbolically execute the tick, extract the features and enumerate the input classes."""
    sym = SymTick(spec)
    sym.execute()
    roots = sym.roots()
    sym.prop_ctx = True
    for e in props:
        roots.append(sym.prop_term(e))
    feats = sym.terms.maximal_pure(roots)
    feats.sort(key=lambda t: term_text(sym, t))
    # group features by the inputs they read (classes of independent groups multiply)
    groups, f_inputs = feature_groups(spec, sym, feats)
    comp_classes: list[list[tuple[dict[int, bool], dict[str, Any]]]] = []
    complete = True
    over: list[str] = []
    problems: list[str] = []
    excluded: list[str] = []
    repaired: list[str] = []
    components: list[list[str]] = []
    for fis in groups:
        tr = solver.Z3Expr(spec, ctx=solver.new_context())  # fresh: same models in every run
        memo: dict[int, Any] = {}
        fz = [_term_z3(sym, feats[i], tr, memo) for i in fis]
        over += tr.over_approx
        found, ok = solver.enumerate_classes(fz, tr.side, tr.symbols, timeout_ms)
        complete &= ok
        cnames = sorted({n for i in fis for n in f_inputs[i]})
        components.append(cnames)
        rows: list[tuple[dict[int, bool], dict[str, Any]]] = []
        search = _RepSearch(spec, sym, feats, fis, fz, tr, cnames, timeout_ms)
        for vals, model in found:
            want = dict(zip(fis, vals, strict=True))
            status, rep, how = search.find(vals, model)
            text = ", ".join(f"{term_text(sym, feats[i])}={v}" for i, v in want.items())
            if status == "empty":
                excluded.append(f"{text} ({how})")
                continue
            if status != "ok":
                problems.append(f"no float representative for the class {text} ({how})")
                continue
            if how != "model":
                repaired.append(how)
            rows.append((want, rep))
        comp_classes.append(rows)
    classes: list[InputClass] = []
    combos: list[tuple[dict[int, bool], dict[str, Any]]] = [({}, {})]
    for rows in comp_classes:
        combos = [({**fa, **fb}, {**ia, **ib}) for fa, ia in combos for fb, ib in rows]
    for k, (fv, iv) in enumerate(combos):
        full = {i.name: iv.get(i.name, _default(spec, i.name)) for i in spec.inputs}
        classes.append(InputClass(k, tuple(fv.get(i, False) for i in range(len(feats))), full))
    return Abstraction(spec, sym, feats, [term_text(sym, f) for f in feats], classes, complete, over,
                       components, problems, excluded, repaired)


#: Angles (degrees) tried for a sin/cos argument, in order, before asking nlsat for one.
ANGLE_GRID: tuple[float, ...] = (0.0, 90.0, 180.0, -90.0, 45.0, 135.0, -45.0, -135.0,
                                 30.0, 60.0, 120.0, 150.0, -30.0, -60.0, -120.0, -150.0)
#: Margins (strict_margin's eps) tried when re-solving a class for a robust representative.
MARGINS: tuple[float, ...] = (1e-6, 1e-4, 1e-9)
#: Fixed z3 seeds of the bounded restarts (the first is solver.SEED).
SEEDS: tuple[int, ...] = (0, 1, 2, 3)
#: At most this many angle combinations when several sin/cos arguments occur.
MAX_ANGLE_COMBOS = limits.MAX_ANGLE_COMBOS


@dataclass
class _RepSearch:
    """Find a float representative for one feature valuation of one input component.

    Order (every step deterministic, each stops at the first candidate whose float feature
    values equal the valuation): the enumeration's model; re-solves with a margin on every
    feature / on the mismatched ones; if sin/cos occur, the tighter encoding
    (:func:`solver.trig_ties`) with each trig argument fixed to a grid angle (the trig values
    become the float constants the evaluator computes, the rest is linear or nlsat-exact),
    then the tighter encoding alone: ``unsat`` proves the valuation empty (status ``empty``);
    ``sat`` gives (sin, cos) on the unit circle, whose angle (atan2, +-360) is fixed next;
    finally restarts with other seeds and margins. Otherwise ``unrealised`` (with a reason).
    """

    spec: Spec
    sym: SymTick
    feats: list[int]
    fis: list[int]
    fz: list[Any]
    tr: solver.Z3Expr
    cnames: list[str]
    timeout_ms: int

    def rep_of(self, model: Mapping[str, Any]) -> dict[str, Any]:
        return _fix_types(self.spec, {n: model.get(n, _default(self.spec, n)) for n in self.cnames})

    def ok(self, want: dict[int, bool], rep: dict[str, Any]) -> bool:
        return _matches(self.sym, self.feats, want, rep, self.spec)

    def cons(self, vals: tuple[bool, ...], eps: float | None, only: set[int] | None = None) -> list[Any]:
        out = []
        for i, z, v in zip(self.fis, self.fz, vals, strict=True):
            lit = z if v else solver.neg(z)
            out.append(solver.strict_margin(lit, eps) if eps is not None and (only is None or i in only) else lit)
        return out

    def solve(self, cons: list[Any], seed: int = solver.SEED) -> tuple[str, dict[str, Any]]:
        syms = {**self.tr.symbols, **solver.trig_symbols(self.tr.trig)}
        return solver.model_for(list(self.tr.side) + cons, syms, self.timeout_ms, seed)

    def find(self, vals: tuple[bool, ...], model: Mapping[str, Any]) -> tuple[str, dict[str, Any], str]:
        """(``ok``, representative, how) | (``empty``, {}, why) | (``unrealised``, {}, why)."""
        want = dict(zip(self.fis, vals, strict=True))
        rep = self.rep_of(model)
        if self.ok(want, rep):
            return "ok", rep, "model"
        bad = _mismatched(self.sym, self.feats, want, rep, self.spec)
        for eps, only in ((1e-6, None), (1e-6, bad)):
            r, m = self.solve(self.cons(vals, eps, only))
            if r == solver.SAT and self.ok(want, self.rep_of(m)):
                return "ok", self.rep_of(m), f"margin {eps:g}"
        trig = self.tr.trig
        ties = solver.trig_ties(trig) if trig else []
        keys = solver.trig_args(trig)
        if trig:
            found = self.fixed_angles(vals, want, ties, keys, self.grid(len(keys)), "grid")
            if found is not None:
                return found
            r, m = self.solve(ties + self.cons(vals, None))
            if r == solver.UNSAT:
                return "empty", {}, "unsat with sin^2 + cos^2 = 1"
            if r == solver.SAT:
                rep = self.rep_of(m)
                if self.ok(want, rep):
                    return "ok", rep, "sin^2 + cos^2 = 1"
                angles = self.model_angles(m)
                if angles is not None:
                    found = self.fixed_angles(vals, want, ties, keys, angles, "nlsat angle")
                    if found is not None:
                        return found
        last = "z3 found the class, but no candidate passed the float re-check"
        for seed in SEEDS[1:]:
            for eps in MARGINS:
                r, m = self.solve(ties + self.cons(vals, eps), seed)
                if r == solver.UNKNOWN:
                    last = "z3 answered unknown"
                if r != solver.SAT:
                    continue
                rep = self.rep_of(m)
                if self.ok(want, rep):
                    return "ok", rep, f"restart seed {seed}, margin {eps:g}"
                angles = self.model_angles(m) if trig else None
                if angles is not None:
                    found = self.fixed_angles(vals, want, ties, keys, angles, f"seed {seed} angle")
                    if found is not None:
                        return found
        return "unrealised", {}, last

    def grid(self, k: int) -> list[tuple[float, ...]]:
        if k == 0:
            return []
        per = ANGLE_GRID
        while len(per) ** k > MAX_ANGLE_COMBOS and len(per) > 1:
            per = per[: max(1, len(per) // 2)]
        return list(itertools.islice(itertools.product(per, repeat=k), MAX_ANGLE_COMBOS))

    def model_angles(self, m: Mapping[str, Any]) -> list[tuple[float, ...]] | None:
        """The angle(s) of a model's (sin, cos) values, each also +-360 (argument ranges)."""
        tv = solver.trig_values(self.tr.trig, m)
        per: list[list[float]] = []
        for key in solver.trig_args(self.tr.trig):
            sc = tv.get(key, {})
            a = math.degrees(math.atan2(sc.get("sin", 0.0), sc.get("cos", 1.0)))
            per.append([a, a + 360.0, a - 360.0])
        return list(itertools.islice(itertools.product(*per), MAX_ANGLE_COMBOS)) if per else None

    def fixed_angles(self, vals: tuple[bool, ...], want: dict[int, bool], ties: list[Any], keys: list[str],
                     combos: list[tuple[float, ...]], label: str) -> tuple[str, dict[str, Any], str] | None:
        for eps in MARGINS:
            for angles in combos:
                fix = [c for k, a in zip(keys, angles, strict=True) for c in solver.trig_fix(self.tr.trig, k, a)]
                # no ties: the fixed float sin/cos need not satisfy s^2 + c^2 = 1 in rationals
                r, m = self.solve(fix + self.cons(vals, eps))
                if r == solver.SAT:
                    rep = self.rep_of(m)
                    if self.ok(want, rep):
                        return "ok", rep, f"{label} {', '.join(f'{a:g}' for a in angles)} deg, margin {eps:g}"
        return None


def _atoms_of(sym: SymTick, t: int) -> set[int]:
    out: set[int] = set()
    stack = [t]
    while stack:
        x = stack.pop()
        n = sym.terms.nodes[x]
        if n[0] == "a":
            out.add(int(n[1]))
        elif n[0] in ("not", "and"):
            stack.extend(int(c) for c in n[1:])
    return out


def _fix_types(spec: Spec, rep: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for n, v in rep.items():
        ty = spec.input_by_name[n].type
        out[n] = bool(v) if ty == BOOL else (int(v) if ty.base == "int" else float(v))
    return out


def _matches(sym: SymTick, feats: list[int], want: dict[int, bool], rep: dict[str, Any], spec: Spec) -> bool:
    full = {i.name: np.array([rep.get(i.name, _default(spec, i.name))]) for i in spec.inputs}
    idx = list(want)
    got = eval_terms(sym, [feats[i] for i in idx], full)[0]
    return all(bool(g) == want[i] for g, i in zip(got, idx, strict=True))


def _mismatched(sym: SymTick, feats: list[int], want: dict[int, bool], rep: dict[str, Any],
                spec: Spec) -> set[int]:
    full = {i.name: np.array([rep.get(i.name, _default(spec, i.name))]) for i in spec.inputs}
    idx = list(want)
    got = eval_terms(sym, [feats[i] for i in idx], full)[0]
    return {i for g, i in zip(got, idx, strict=True) if bool(g) != want[i]}


def failsafe_inputs(spec: Spec) -> dict[str, float | int | bool]:
    """The representative of the fail-safe class: every input at its default, the first numeric
    input just outside its range (by its range's width, at least 1), so the tick is a fail-safe
    tick in every runtime."""
    out = {i.name: _default(spec, i.name) for i in spec.inputs}
    for i in spec.inputs:
        if i.type != BOOL and i.range is not None:
            lo, hi = i.range
            bad = hi + max(1.0, hi - lo)
            out[i.name] = int(bad) if i.type.base == "int" else float(bad)
            break
    return out


def class_inputs(ab: Abstraction, c: int) -> dict[str, float | int | bool]:
    """The inputs of class ``c``; ``c == len(ab.classes)`` is the fail-safe class."""
    return dict(ab.classes[c].inputs) if c < len(ab.classes) else failsafe_inputs(ab.spec)


def failsafe_truths(spec: Spec, e: Expr, state: Mapping[str, Any]) -> set[bool]:
    """The values property ``e`` can take on a fail-safe tick from ``state`` (held): one per
    valuation of the input atoms it reads there (its inputs are invalid, so each atom is free).
    ``{True}``: holds whatever the inputs were; ``{False}``: fails whatever they were."""
    sym = SymTick(spec)
    sym.execute()
    t = sym.failsafe_prop_term(e)
    from .sigma import state_eval
    env = {k: np.array([v]) for k, v in state.items()}
    atoms = sorted(_atoms_of(sym, t))
    if len(atoms) > limits.MAX_FAILSAFE_ATOMS:
        raise Unsupported(f"'{show(e)}' reads {len(atoms)} input atoms on a fail-safe tick "
                          f"(more than {limits.MAX_FAILSAFE_ATOMS})")
    preds = {x: bool(np.asarray(state_eval(spec, n[1], env)).reshape(-1)[0])
             for x, n in enumerate(sym.terms.nodes) if n[0] == "s"}
    return {_eval_term(sym, t, {**preds, **{-1 - a: v for a, v in zip(atoms, vals, strict=True)}})
            for vals in itertools.product((False, True), repeat=len(atoms))}


def _eval_term(sym: SymTick, t: int, env: dict[int, bool]) -> bool:
    """A term's value: state predicates by node id, atom k at key -1 - k."""
    memo: dict[int, bool] = {}

    def go(x: int) -> bool:
        if x not in memo:
            n = sym.terms.nodes[x]
            if n[0] == "c":
                memo[x] = bool(n[1])
            elif n[0] == "a":
                memo[x] = env[-1 - int(n[1])]
            elif n[0] == "s":
                memo[x] = env[x]
            elif n[0] == "not":
                memo[x] = not go(int(n[1]))
            else:
                memo[x] = go(int(n[1])) and go(int(n[2]))
        return memo[x]

    return go(t)


def statements(spec: Spec) -> list[tuple[Stmt, str]]:
    return number_statements(spec)
