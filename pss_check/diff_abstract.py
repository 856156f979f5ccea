"""The joint input abstraction of two specs, for :mod:`pss_check.diff`.

Each spec's tick is executed symbolically (:class:`pss_check.engine.abstract.SymTick`); its
*features* (the maximal input-only subterms, boolean combinations of its atomic predicates)
decide, with the discrete state, everything the tick does. The joint abstraction enumerates
the satisfiable valuations of the **union** of both feature sets, with one set of input
symbols: on every joint class both specs' features — hence both specs' guards, branch
decisions and selected output leaves, for any discrete state — are constant. The features of
both specs are written as expressions over inputs only (derived signals, guards and
parameters inlined, unit conversions as explicit products, so that equal texts are equal
expressions) and symbolically executed once more as the "properties" of a synthetic spec
``J`` whose inputs are the union of both specs' inputs: its atoms are then shared where the
two specs test the same thing. The classes are enumerated as
:func:`pss_check.engine.abstract.abstract` does (per group of features that read common inputs, z3
models, then a float representative checked against every feature), with the tighter sin/cos
encoding in the enumeration itself (:func:`_joint_classes`).

The per-spec engines (:class:`pss_check.engine.sigma.SigmaEngine`) then evaluate each spec's tick
on the *joint* classes, and :meth:`Joint.differ` decides whether two output expressions
that read the inputs (a channel passed through vs a constant, two different arithmetic
expressions, ...) differ somewhere in a class: first at the class's representative, else with
z3 (:mod:`pss_check.engine.solver`) on the class's region, with a float re-check of the witness.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pss_spec.expr import BOOL, BinOp, Compare, Const, Convert, Expr, Logic, Name, Not
from pss_spec.model import Input, Spec

from .engine import solver
from .engine.abstract import (
    Abstraction,
    InputClass,
    SymTick,
    _atoms_of,
    _default,
    _fix_types,
    _inputs_of,
    _RepSearch,
    _term_z3,
    eval_terms,
    term_text,
)
from .engine.sigma import SigmaEngine
from .engine.vec import VecEval
from .show import show

__all__ = ["Joint", "Side", "inline", "joint_abstraction"]


def inline(spec: Spec, e: Expr) -> Expr:
    """``e`` as an expression over inputs only: derived signals, guards and parameters
    inlined, constants printed exactly, unit conversions as explicit products (so that two
    structurally different expressions never print alike: the printed text is the atom key)."""
    if isinstance(e, Name):
        if e.kind == "derived":
            return inline(spec, spec.derived_by_name[e.name].expr)
        if e.kind == "guard":
            return inline(spec, spec.guard_by_name[e.name].expr)
        if e.kind == "param":
            v = spec.param_by_name[e.name].value
            return Const(v, text=repr(v), ty=e.ty)
        return e
    if isinstance(e, Const):
        return Const(e.value, text=repr(e.value), ty=e.ty) if not isinstance(e.value, str) else e
    if isinstance(e, Convert):
        f = e.factor
        fac: Any = f.numerator if f.denominator == 1 else float(f)
        return BinOp("*", inline(spec, e.operand), Const(fac, text=f"<{f}>", ty=e.ty), ty=e.ty)
    changes: dict[str, Any] = {}
    for fl in dataclasses.fields(e):
        v = getattr(e, fl.name)
        if isinstance(v, Expr):
            changes[fl.name] = inline(spec, v)
        elif isinstance(v, tuple) and v and all(isinstance(x, Expr) for x in v):
            changes[fl.name] = tuple(inline(spec, x) for x in v)
    return dataclasses.replace(e, **changes)


def term_expr(sym: SymTick, t: int, memo: dict[int, Expr]) -> Expr:
    """A pure (input-only) term of ``sym`` as an inlined boolean expression."""
    if t in memo:
        return memo[t]
    n = sym.terms.nodes[t]
    if n[0] == "c":
        r: Expr = Const(bool(n[1]), text=repr(bool(n[1])), ty=BOOL)
    elif n[0] == "a":
        r = inline(sym.spec, sym.atoms[n[1]])
    elif n[0] == "not":
        r = Not(term_expr(sym, n[1], memo), ty=BOOL)
    elif n[0] == "and":
        r = Logic("and", term_expr(sym, n[1], memo), term_expr(sym, n[2], memo), ty=BOOL)
    else:  # pragma: no cover - maximal_pure never returns a state-dependent term
        raise ValueError(f"term {t} is not input-only")
    memo[t] = r
    return r


@dataclass
class Side:
    """One spec of the pair: its symbolic tick and its engine over the joint classes."""

    spec: Spec
    sym: SymTick
    feats: list[int]
    ab: Abstraction
    eng: SigmaEngine
    #: channel -> the guarded leaves of the tick's output (guard term, leaf)
    cmd: dict[str, list[tuple[int, Any]]]


@dataclass
class Joint:
    """Both sides and the joint classes (``spec`` is the synthetic union spec ``J``)."""

    old: Side
    new: Side
    spec: Spec
    ab: Abstraction
    #: joint feature index -> component index (of ``ab.components``)
    feat_comp: list[int]
    timeout_ms: int
    notes: list[str] = field(default_factory=list)
    _cache: dict[Any, tuple[str, dict[str, Any] | None]] = field(default_factory=dict)
    _rep_vals: dict[str, np.ndarray] = field(default_factory=dict)
    queries: int = 0

    @property
    def classes(self) -> list[Any]:
        return self.ab.classes

    # ---- output comparison on one class ------------------------------------------------
    def rep_values(self, e: Expr) -> np.ndarray:
        """``e`` (inlined, input-only) at every class representative."""
        key = show(e)
        got = self._rep_vals.get(key)
        if got is None:
            ev = VecEval(self.spec, inputs=self.ab.input_arrays())
            got = np.broadcast_to(np.asarray(ev.visit(e)), (len(self.classes),)).copy()
            self._rep_vals[key] = got
        return got

    def differ(self, k: int, ea: Expr, eb: Expr) -> tuple[str, dict[str, Any] | None]:
        """Is there an input in class ``k`` on which ``ea`` and ``eb`` (inlined) differ?
        (``"eq"``, None) no (exact, real arithmetic); (``"diff"``, inputs) yes, with a concrete
        float witness in the class; (``"unknown"``, None) z3 could not decide or no float
        witness was found."""
        ta, tb = show(ea), show(eb)
        if ta == tb:
            return "eq", None
        va, vb = self.rep_values(ea)[k], self.rep_values(eb)[k]
        if va != vb:
            return "diff", dict(self.classes[k].inputs)
        names = _inputs_of(self.spec, ea) | _inputs_of(self.spec, eb)
        comps = {ci for ci, cn in enumerate(self.ab.components) if names & set(cn)}
        fis = [i for i, c in enumerate(self.feat_comp) if c in comps]
        cls = self.classes[k]
        key = (tuple((i, cls.features[i]) for i in fis), ta, tb)
        hit = self._cache.get(key)
        if hit is None:
            hit = self._cache[key] = self._solve(k, ea, eb, fis, names, comps)
        if hit[0] != "diff":
            return hit
        # the cached values of the inputs the query is about (the components are independent:
        # they satisfy every class with this valuation of those components), the rest from k
        return "diff", {**cls.inputs, **(hit[1] or {})}

    def _solve(self, k: int, ea: Expr, eb: Expr, fis: list[int], names: set[str],
               comps: set[int]) -> tuple[str, dict[str, Any] | None]:
        self.queries += 1
        cls = self.classes[k]
        tr = solver.Z3Expr(self.spec, ctx=solver.new_context())
        memo: dict[int, Any] = {}
        lits = []
        for i in fis:
            z = _term_z3(self.ab.sym, self.ab.features[i], tr, memo)
            lits.append(z if cls.features[i] else solver.neg(z))
        d = tr.visit(Compare("!=", ea, eb, ty=BOOL))
        free = names | {n for c in comps for n in self.ab.components[c]}
        for eps in (None, 1e-6, 1e-4, 1e-9):
            cons = [solver.strict_margin(z, eps) for z in lits] if eps is not None else lits
            r, model = solver.model_for([*tr.side, *solver.trig_ties(tr.trig), *cons, d], tr.symbols,
                                        self.timeout_ms)
            if r == solver.UNSAT and eps is None:
                return "eq", None
            if r != solver.SAT:
                if r == solver.UNKNOWN and eps is None:
                    return "unknown", None
                continue
            part = _fix_types(self.spec, {n: v for n, v in model.items() if n in free})
            if self._witness_ok(k, {**cls.inputs, **part}, fis, ea, eb):
                return "diff", part
        return "unknown", None

    def _witness_ok(self, k: int, wit: Mapping[str, Any], fis: Sequence[int], ea: Expr, eb: Expr) -> bool:
        arrays = {i.name: np.array([wit[i.name]]) for i in self.spec.inputs}
        if fis:
            got = eval_terms(self.ab.sym, [self.ab.features[i] for i in fis], arrays)[0]
            if any(bool(g) != self.classes[k].features[i] for g, i in zip(got, fis, strict=True)):
                return False
        ev = VecEval(self.spec, inputs=arrays)
        a = np.asarray(ev.visit(ea)).reshape(-1)[0]
        b = np.asarray(ev.visit(eb)).reshape(-1)[0]
        return bool(a != b)


def _union_inputs(a: Spec, b: Spec) -> tuple[tuple[Input, ...], list[str]]:
    """The inputs of both specs; a shared input keeps the intersection of the two ranges
    (the joint classes cover the inputs valid for both specs). Notes on what differs."""
    out: list[Input] = []
    notes: list[str] = []
    for i in a.inputs:
        j = b.input_by_name.get(i.name)
        if j is None:
            notes.append(f"input {i.name} is read by OLD only")
            out.append(i)
            continue
        if j.type.base != i.type.base or j.range != i.range:
            notes.append(f"input {i.name}: {i.type.base} {i.range} in OLD, {j.type.base} {j.range} in NEW")
            if i.range is not None and j.range is not None:
                out.append(dataclasses.replace(i, range=(max(i.range[0], j.range[0]), min(i.range[1], j.range[1]))))
                continue
            out.append(i if i.range is not None else j)
            continue
        out.append(i)
    for j in b.inputs:
        if j.name not in a.input_by_name:
            notes.append(f"input {j.name} is read by NEW only")
            out.append(j)
    return tuple(out), notes


def _side(spec: Spec, sym: SymTick, feats: list[int], jab: Abstraction) -> Side:
    ab = Abstraction(spec, sym, feats, [term_text(sym, f) for f in feats], jab.classes, jab.complete,
                     list(jab.over_approx), jab.components, list(jab.problems), list(jab.excluded),
                     list(jab.repaired))
    eng = SigmaEngine(ab, [], set())
    cmd = {c: list(sym.cmd[c]) for c in spec.commands}
    _extend_engine(eng, [t for v in cmd.values() for g, leaf in v
                         for t in ((g, int(leaf[1])) if leaf[0] == "b" else (g,))])
    return Side(spec, sym, feats, ab, eng, cmd)


def _extend_engine(eng: SigmaEngine, targets: list[int]) -> None:
    """Make ``eng.evaluate`` also compute ``targets`` (the output leaves' guards and values)."""
    terms = eng.terms
    need = set(eng.order)
    pure = set(eng.pure_ids)
    new_pure: list[int] = []
    stack = list(targets)
    while stack:
        t = stack.pop()
        if t in need or t in pure or t <= 1:
            continue
        if terms.pure[t]:
            pure.add(t)
            new_pure.append(t)
            continue
        need.add(t)
        n = terms.nodes[t]
        if n[0] in ("not", "and"):
            stack.extend(int(c) for c in n[1:])
    eng.order = sorted(need)
    if new_pure and eng.K:
        vals = eval_terms(eng.ab.sym, new_pure, eng.ab.input_arrays())
        for j, t in enumerate(new_pure):
            eng.pure_col[t] = vals[:, j]
    eng.pure_ids = sorted(pure)


@dataclass
class _CachedRepSearch(_RepSearch):
    """:class:`pss_check.engine.abstract._RepSearch` with the margin-tightened literals cached (the
    features of a whole spec are large DAGs, and :func:`pss_check.engine.solver.strict_margin` walks
    them as trees), and one more first step: the angle of the enumeration's own (sin, cos)."""

    _lits: dict[tuple[int, bool, float | None], Any] = field(default_factory=dict)

    def cons(self, vals: tuple[bool, ...], eps: float | None, only: set[int] | None = None) -> list[Any]:
        out = []
        for i, z, v in zip(self.fis, self.fz, vals, strict=True):
            e = eps if eps is not None and (only is None or i in only) else None
            key = (i, bool(v), e)
            lit = self._lits.get(key)
            if lit is None:
                lit = z if v else solver.neg(z)
                lit = self._lits[key] = solver.strict_margin(lit, e) if e is not None else lit
            out.append(lit)
        return out

    def first(self, vals: tuple[bool, ...], model: Mapping[str, Any], ties: list[Any]
              ) -> tuple[str, dict[str, Any], str]:
        want = dict(zip(self.fis, vals, strict=True))
        rep = self.rep_of(model)
        if self.ok(want, rep):
            return "ok", rep, "model"
        angles = self.model_angles(model) if self.tr.trig else None
        if angles:
            got = self.fixed_angles(vals, want, ties, solver.trig_args(self.tr.trig), angles, "model angle")
            if got is not None:
                return got
        return self.find(vals, model)


def _joint_classes(j: Spec, exprs: list[Expr], timeout_ms: int) -> Abstraction:
    """The classes of ``J`` (the satisfiable valuations of the features of ``exprs``), as
    :func:`pss_check.engine.abstract.abstract` enumerates them — per group of features that read
    common inputs, one representative each (:class:`pss_check.engine.abstract._RepSearch`) — but
    with the tighter sin/cos encoding (:func:`pss_check.engine.solver.trig_ties`, sound) already in
    the enumeration: the two specs' features couple the inputs non-linearly (a 3-D speed and a
    body-frame velocity), and the loose encoding finds many empty valuations that are costly
    to refute one by one."""
    sym = SymTick(j)
    sym.execute()
    sym.prop_ctx = True
    feats = sym.terms.maximal_pure([sym.prop_term(e) for e in exprs])
    feats.sort(key=lambda t: term_text(sym, t))
    reads = [set().union(*(_inputs_of(j, sym.atoms[a]) for a in _atoms_of(sym, f))) for f in feats]
    groups: list[tuple[set[str], list[int]]] = []
    for fi, names in enumerate(reads):
        hit = [g for g in groups if g[0] & names]
        merged = (set(names).union(*(g[0] for g in hit)), sorted([fi, *(i for g in hit for i in g[1])]))
        groups = [g for g in groups if not g[0] & names] + [merged]
    groups.sort(key=lambda g: min(g[0], default=""))
    complete, over, problems, excluded, repaired = True, [], [], [], []
    comp_rows: list[list[tuple[dict[int, bool], dict[str, Any]]]] = []
    for names, fis in groups:
        tr = solver.Z3Expr(j, ctx=solver.new_context())
        memo: dict[int, Any] = {}
        fz = [_term_z3(sym, feats[i], tr, memo) for i in fis]
        over += tr.over_approx
        ties = solver.trig_ties(tr.trig)
        found, ok = solver.enumerate_classes(fz, [*tr.side, *ties], {**tr.symbols, **solver.trig_symbols(tr.trig)},
                                             timeout_ms)
        complete &= ok
        search = _CachedRepSearch(j, sym, feats, fis, fz, tr, sorted(names), timeout_ms)
        rows = []
        for vals, model in found:
            status, rep, how = search.first(vals, model, ties)
            text = ", ".join(f"{term_text(sym, feats[i])}={v}" for i, v in zip(fis, vals, strict=True))
            if status == "empty":
                excluded.append(f"{text} ({how})")
            elif status != "ok":
                problems.append(f"no float representative for the class {text} ({how})")
            else:
                repaired += [how] if how != "model" else []
                rows.append((dict(zip(fis, vals, strict=True)), rep))
        comp_rows.append(rows)
    combos: list[tuple[dict[int, bool], dict[str, Any]]] = [({}, {})]
    for rows in comp_rows:
        combos = [({**fa, **fb}, {**ia, **ib}) for fa, ia in combos for fb, ib in rows]
    classes = [InputClass(k, tuple(fv.get(i, False) for i in range(len(feats))),
                          {i.name: iv.get(i.name, _default(j, i.name)) for i in j.inputs})
               for k, (fv, iv) in enumerate(combos)]
    return Abstraction(j, sym, feats, [term_text(sym, f) for f in feats], classes, complete, over,
                       [sorted(g[0]) for g in groups], problems, excluded, repaired)


def joint_abstraction(old: Spec, new: Spec, timeout_ms: int = solver.timeout_ms_default) -> Joint:
    """Execute both ticks symbolically, enumerate the joint classes, build both engines.
    Raises :class:`pss_check.engine.abstract.Unsupported` for what the exact abstraction cannot do."""
    syms: list[tuple[SymTick, list[int]]] = []
    exprs: list[Expr] = []
    for spec in (old, new):
        sym = SymTick(spec)
        sym.execute()
        feats = sym.terms.maximal_pure(sym.roots())
        memo: dict[int, Expr] = {}
        exprs += [term_expr(sym, f, memo) for f in feats]
        syms.append((sym, feats))
    inputs, notes = _union_inputs(old, new)
    j = dataclasses.replace(old, name=f"{old.name}+{new.name}", inputs=inputs, derived=(), variables=(),
                            commands=(), guards=(), outputs=(), rules=(), properties=())
    jab = _joint_classes(j, exprs, timeout_ms)
    feat_comp: list[int] = []
    for f in jab.features:
        names: set[str] = set()
        for a in _atoms_of(jab.sym, f):
            names |= _inputs_of(j, jab.sym.atoms[a])
        feat_comp.append(next((ci for ci, cn in enumerate(jab.components) if names & set(cn)), -1))
    a_side = _side(old, syms[0][0], syms[0][1], jab)
    b_side = _side(new, syms[1][0], syms[1][1], jab)
    return Joint(a_side, b_side, j, jab, feat_comp, timeout_ms, notes)
