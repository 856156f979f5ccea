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

from collections.abc import Iterable, Mapping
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
from pss_spec.model import Apply, Assign, If, Spec, Stmt

from . import solver
from .show import show
from .vec import VecEval, number_statements

__all__ = ["Abstraction", "InputClass", "SymTick", "Unsupported", "abstract"]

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

    def state(self, key: str) -> int:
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
#   ("k", python value)   a constant          ("s", key)  a state expression (opaque)
#   ("i", Expr)           an input expression ("b", term) a boolean term
Leaf = tuple[str, Any]
Value = list[tuple[int, Leaf]]


@dataclass
class SymTick(ExprVisitor[Value]):
    """Symbolic execution of one tick (see the module docstring)."""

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
        return self.terms.state(str(x))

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

    def combine(self, a: Value, b: Value, node: Expr, op: Any, build: Any) -> Value:
        out: Value = []
        for ga, la in a:
            for gb, lb in b:
                g = self.terms.and_(ga, gb)
                if g == FALSE:
                    continue
                out.append((g, self.leaf2(la, lb, node, op, build)))
        return self.merge(out)

    def leaf2(self, la: Leaf, lb: Leaf, node: Expr, op: Any, build: Any) -> Leaf:
        kinds = {la[0], lb[0]}
        if kinds <= {"k"}:
            return ("k", op(la[1], lb[1]))
        if "b" in kinds:
            raise Unsupported(f"line {node.line}: boolean value used in arithmetic")
        if "s" in kinds and "i" in kinds:
            raise Unsupported(f"line {node.line}: '{show(node)}' mixes an input and the discrete state")
        if "s" in kinds:
            sa = la[1] if la[0] == "s" else repr(la[1])
            sb = lb[1] if lb[0] == "s" else repr(lb[1])
            return ("s", build(sa, sb, None, None))
        return ("i", build(None, None, self.leaf_expr(la, node), self.leaf_expr(lb, node)))

    def unary(self, a: Value, node: Expr, op: Any, build: Any) -> Value:
        out: Value = []
        for g, leaf in a:
            if leaf[0] == "k":
                out.append((g, ("k", op(leaf[1]))))
            elif leaf[0] == "s":
                out.append((g, ("s", build(leaf[1], None))))
            elif leaf[0] == "i":
                out.append((g, ("i", build(None, leaf[1]))))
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
        return self.unary(self.visit(e.operand), e, lambda x: -x,
                          lambda s, i: f"(-{s})" if s is not None else Neg(i, ty=e.ty))

    def visit_Not(self, e: Not) -> Value:
        return self.boolv(self.terms.not_(self.to_bool(self.visit(e.operand))))

    def visit_BinOp(self, e: BinOp) -> Value:
        from pss_spec.interp import safe_div
        ops = {"+": lambda a, b: a + b, "-": lambda a, b: a - b, "*": lambda a, b: a * b, "/": safe_div}
        return self.combine(self.visit(e.lhs), self.visit(e.rhs), e, ops[e.op],
                            lambda sa, sb, ia, ib: f"({sa}{e.op}{sb})" if sa is not None
                            else BinOp(e.op, ia, ib, ty=e.ty))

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
                leaf = self.leaf2(la, lb, e, cmp, lambda sa, sb, ia, ib: f"({sa}{e.op}{sb})" if sa is not None
                                  else Compare(e.op, ia, ib, ty=BOOL))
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
            return self.unary(vals[0], e, pyf, lambda s, i: f"{e.func}({s})" if s is not None
                              else Call(e.func, (i,), ty=e.ty))
        return self.combine(vals[0], vals[1], e, pyf, lambda sa, sb, ia, ib: f"{e.func}({sa},{sb})"
                            if sa is not None else Call(e.func, (ia, ib), ty=e.ty))

    def visit_Cond(self, e: Cond) -> Value:
        c = self.to_bool(self.visit(e.cond))
        t = self.terms
        out = [(t.and_(g, c), leaf) for g, leaf in self.visit(e.then)]
        out += [(t.and_(g, t.not_(c)), leaf) for g, leaf in self.visit(e.other)]
        return self.merge(out)

    def visit_Convert(self, e: Convert) -> Value:
        f = e.factor
        fac: Any = f.numerator if f.denominator == 1 else float(f)
        return self.unary(self.visit(e.operand), e, lambda v: v * fac,
                          lambda s, i: f"({s}*{fac})" if s is not None else Convert(i, f, ty=e.ty))

    # ---- statements ----------------------------------------------------------------
    def assign(self, store: dict[str, Value], name: str, new: Value, pc: int) -> None:
        t = self.terms
        out = [(t.and_(pc, g), leaf) for g, leaf in new]
        out += [(t.and_(t.not_(pc), g), leaf) for g, leaf in store[name]]
        store[name] = self.merge(out)

    def run(self, body: tuple[Stmt, ...], pc: int) -> None:
        t = self.terms
        for s in body:
            self.pcs.append(pc)
            if isinstance(s, Assign):
                v = self.visit(s.expr)
                self.assign(self.state if s.target_kind == "var" else self.cmd, s.target, v, pc)
            elif isinstance(s, Apply):
                o = self.spec.output_by_name[s.output]
                for a in o.assigns:
                    self.assign(self.cmd, a.target, self.visit(a.expr), pc)
                self.mode = self.merge([(t.and_(pc, TRUE), ("k", o.state))]
                                       + [(t.and_(t.not_(pc), g), leaf) for g, leaf in self.mode])
            elif isinstance(s, If):
                remaining = pc
                for c, br in s.branches:
                    cv = self.to_bool(self.visit(c))
                    self.run(br, t.and_(remaining, cv))
                    remaining = t.and_(remaining, t.not_(cv))
                self.run(s.orelse, remaining)

    def execute(self) -> None:
        spec = self.spec
        for v in spec.variables:
            leaf: Leaf = ("b", self.terms.state(v.name)) if v.type == BOOL else ("s", v.name)
            self.state[v.name] = [(TRUE, leaf)]
        self.pre = dict(self.state)
        for c in spec.commands:
            inp = spec.input_by_name[c]
            name = Name(c, kind="input", ty=inp.type)
            self.cmd[c] = self.boolv(self.atom(name)) if inp.type == BOOL else [(TRUE, ("i", name))]
        self.mode = [(TRUE, ("k", spec.default_state))]
        for r in spec.rules:
            self.run(r.body, TRUE)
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
    problems: list[str]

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
        return str(n[1])
    if n[0] == "not":
        return f"not ({term_text(sym, n[1])})"
    return f"({term_text(sym, n[1])} and {term_text(sym, n[2])})"


def _term_z3(sym: SymTick, t: int, tr: solver.Z3Expr, memo: dict[int, Any]) -> Any:
    if t in memo:
        return memo[t]
    n = sym.terms.nodes[t]
    if n[0] == "c":
        r = solver.term_bool(n[1])
    elif n[0] == "a":
        r = tr.visit(sym.atoms[n[1]])
    elif n[0] == "not":
        r = solver.neg(_term_z3(sym, n[1], tr, memo))
    else:
        r = solver.conj([_term_z3(sym, n[1], tr, memo), _term_z3(sym, n[2], tr, memo)])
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
    parent: dict[str, str] = {}

    def find(a: str) -> str:
        while parent.setdefault(a, a) != a:
            a = parent[a]
        return a

    f_inputs: list[set[str]] = []
    for f in feats:
        names: set[str] = set()
        for t in _atoms_of(sym, f):
            names |= _inputs_of(spec, sym.atoms[t])
        f_inputs.append(names)
        ns = sorted(names)
        for a in ns[1:]:
            parent[find(a)] = find(ns[0])
    groups: dict[str, list[int]] = {}
    for fi, names in enumerate(f_inputs):
        root = find(min(names)) if names else ""
        groups.setdefault(root, []).append(fi)
    comp_classes: list[list[tuple[dict[int, bool], dict[str, Any]]]] = []
    complete = True
    over: list[str] = []
    problems: list[str] = []
    components: list[list[str]] = []
    for root in sorted(groups):
        fis = groups[root]
        tr = solver.Z3Expr(spec)
        memo: dict[int, Any] = {}
        fz = [_term_z3(sym, feats[i], tr, memo) for i in fis]
        over += tr.over_approx
        found, ok = solver.enumerate_classes(fz, tr.side, tr.symbols, timeout_ms)
        complete &= ok
        cnames = sorted({n for i in fis for n in f_inputs[i]})
        components.append(cnames)
        rows: list[tuple[dict[int, bool], dict[str, Any]]] = []
        for vals, model in found:
            rep = {n: model.get(n, _default(spec, n)) for n in cnames}
            rep = _fix_types(spec, rep)
            want = dict(zip(fis, vals, strict=True))
            if not _matches(sym, feats, want, rep, spec):
                cons = list(tr.side) + [solver.strict_margin(z if v else solver.neg(z), 1e-6)
                                        for z, v in zip(fz, vals, strict=True)]
                r, model2 = solver.model_for(cons, tr.symbols, timeout_ms)
                rep2 = _fix_types(spec, {n: model2.get(n, _default(spec, n)) for n in cnames})
                if not (r == solver.SAT and _matches(sym, feats, want, rep2, spec)):
                    # tighten only the features the float evaluation got wrong
                    bad = _mismatched(sym, feats, want, rep, spec)
                    cons = list(tr.side) + [
                        solver.strict_margin(z if v else solver.neg(z), 1e-6) if i in bad
                        else (z if v else solver.neg(z)) for i, z, v in zip(fis, fz, vals, strict=True)]
                    r, model2 = solver.model_for(cons, tr.symbols, timeout_ms)
                    rep2 = _fix_types(spec, {n: model2.get(n, _default(spec, n)) for n in cnames})
                if r == solver.SAT and _matches(sym, feats, want, rep2, spec):
                    rep = rep2
                else:
                    problems.append("no float representative for the class "
                                    + ", ".join(f"{term_text(sym, feats[i])}={v}" for i, v in want.items()))
                    continue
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
                       components, problems)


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


def statements(spec: Spec) -> list[tuple[Stmt, str]]:
    return number_statements(spec)
