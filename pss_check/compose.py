"""Compositional over-approximation: proofs when the exact product is too large to enumerate.

The discrete state splits into components: the strongly connected components of the
*state dependency* graph (v depends on u when a guard or value selected for v's update reads a
predicate or expression over u). Components are explored in topological order, each alone:
its upstream variables are **free** — every tick, each state is stepped with one representative
upstream state per distinct upstream predicate valuation (from the upstream component's own
exploration), and unrelated variables stay at reset. Every reachable state of the product
projects onto reachable states of every component, so the product of the components'
state-predicate valuations contains the valuation (sigma) of every reachable product state.
Deciding an invariant on all those product sigmas x all input classes (the term DAG, as in
:mod:`pss_check.engine.sigma`) is therefore a sound proof; a product sigma that violates it may be
spurious, so a violation found here is never reported as a refutation (those come, shortest,
from the exact BFS). Likewise a ``reachable`` query false on every product sigma is unreachable.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from typing import Any

import networkx as nx
import numpy as np

from pss_spec.expr import Expr, Name, walk
from pss_spec.model import Spec

from . import limits
from .engine.abstract import Abstraction
from .engine.explore import Graph, _explore
from .engine.sigma import SigmaEngine, failsafe_ids
from .props import Verdict, response_search

__all__ = ["CompositionContext", "Compositional", "compositional", "response_check"]


@dataclass(frozen=True)
class CompositionContext:
    """What :func:`compositional` found, for the cones and component graphs built on it: the
    components (topological order) and how they read each other, and each component's exploration."""

    comps: list[list[str]]               # the components' variables, in topological order
    comp_of: dict[str, int]              # variable -> its component
    dg: nx.DiGraph                       # u -> v: v's update depends on u
    reps: list[list[dict[str, Any]]]     # component -> representative states (its variables)
    init: dict[str, Any]                 # variable -> its reset value
    eng: SigmaEngine                     # the term DAG of every property's predicates
    var_names: list[str]                 # the state variables, in the engine's order
    pred_vars: list[set[str]]            # state predicate -> the variables it reads
    graphs: list[Graph]                  # component -> its exploration (its upstream components free)
    row_of: list[np.ndarray]             # component -> component state -> its row (predicate valuation)
    pred_comp: list[int]                 # state predicate -> the component it reads (-1: none)
    ancestors: list[list[int]]           # component -> its upstream components
    caps: dict[str, int]                 # the counters' saturation caps of the exploration
    #: cones explored on it (:func:`pss_check.reach.closed_cone`, :func:`pss_check.reach.free_cone`)
    cones: dict[tuple[Any, ...], Graph | None] = field(default_factory=dict)


@dataclass
class Compositional:
    components: list[list[str]]
    component_states: list[int]
    product_sigmas: int
    #: property id -> "holds" (invariant true / reachable false on every product sigma) or "open"
    result: dict[str, str] = field(default_factory=dict)
    reason: str = ""
    #: response id -> what the cone explorations of :func:`response_check` did (for the report)
    response_log: dict[str, list[str]] = field(default_factory=dict)
    #: the decomposition and the components' explorations, reused by :func:`response_check`,
    #: :mod:`pss_check.reach` and :mod:`pss_check.sources` (None where the decomposition failed)
    ctx: CompositionContext | None = field(default=None, repr=False)
    #: statement id -> its pc holds for some product sigma x class (False: dead, soundly)
    stmt_possible: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    #: mode index -> some product sigma x class reports it (False: never entered, soundly)
    mode_possible: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    #: component -> row -> some product sigma with that row has a class whose mode is the default
    default_rows: list[np.ndarray] = field(default_factory=list)


def _names(key: Expr, var_names: set[str]) -> set[str]:
    """The state variables a state expression (or state-predicate key) reads."""
    return {n.name for n in walk(key) if isinstance(n, Name) and n.kind == "var"} & var_names

@dataclass
class _Decomposition:
    """The components of the state and what reads what (see the module doc)."""
    eng: SigmaEngine
    vars_: list[str]
    pred_vars: list[set[str]]   # state predicate -> the variables it reads
    dg: nx.DiGraph              # u -> v: v's update depends on u
    comps: list[list[str]]      # the strongly connected components, in topological order
    comp_of: dict[str, int]
    value_deps: set[str]        # upstream variables whose values a downstream update reads
    init: dict[str, Any]


@dataclass
class _Part:
    """One component's exploration, its upstream components free."""
    graph: Graph
    rows: np.ndarray             # the distinct projections of its states on its predicates (and values)
    row_of: np.ndarray           # component state -> row index
    reps: list[dict[str, Any]]   # representative states (its variables), one per row or per state
    ancestors: list[int]         # its upstream components


def _dependencies(eng: SigmaEngine, pred_vars: list[set[str]]) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """v -> the variables the guards and values selected for v's update read, and v -> those
    that its value leaves read."""
    vset = set(eng.var_names)
    pred_of = dict(zip(eng.pred_ids, range(len(eng.pred_ids)), strict=True))
    nodes = eng.terms.nodes
    deps: dict[str, set[str]] = {v: set() for v in eng.var_names}
    value_reads: dict[str, set[str]] = {v: set() for v in eng.var_names}  # leaves reading values
    for v in eng.var_names:
        stack: list[int] = []
        for g, leaf in eng.leaves[v]:
            stack.append(g)
            if leaf[0] == "b":
                stack.append(int(leaf[1]))
            elif leaf[0] == "s":
                deps[v] |= _names(leaf[1], vset)
                value_reads[v] |= _names(leaf[1], vset)
        seen: set[int] = set()
        while stack:
            t = stack.pop()
            if t in seen or t <= 1:
                continue
            seen.add(t)
            n = nodes[t]
            if n[0] == "s":
                deps[v] |= pred_vars[pred_of[t]]
            elif n[0] in ("not", "and"):
                stack.extend(int(c) for c in n[1:])
    return deps, value_reads


def _decompose(ab: Abstraction, eng: SigmaEngine) -> _Decomposition:
    vars_ = eng.var_names
    pred_vars = [_names(k, set(vars_)) for k in eng.pred_keys]
    deps, value_reads = _dependencies(eng, pred_vars)
    dg: nx.DiGraph = nx.DiGraph()
    dg.add_nodes_from(vars_)
    dg.add_edges_from((u, v) for v in vars_ for u in deps[v] if u != v)
    cond = nx.condensation(dg)
    comps = [sorted(cond.nodes[c]["members"], key=vars_.index) for c in nx.topological_sort(cond)]
    comp_of = {v: i for i, c in enumerate(comps) for v in c}
    value_deps = {u for v in vars_ for u in value_reads[v] if comp_of[u] != comp_of[v]}
    return _Decomposition(eng, vars_, pred_vars, dg, comps, comp_of, value_deps,
                          {v.name: v.init for v in ab.spec.variables})


def _free_values(others: list[str], alts: list[tuple[dict[str, Any], ...]],
                 init: dict[str, Any]) -> dict[str, list[Any]]:
    """The ``free=`` argument of :func:`pss_check.engine.explore._explore`: per variable outside the
    explored part, its value in each alternative (a combination of upstream representatives;
    a variable none of them sets stays at reset)."""
    free: dict[str, list[Any]] = {v: [] for v in others}
    for combo in alts:
        merged = {k: val for part in combo for k, val in part.items()}
        for v in others:
            free[v].append(merged.get(v, init[v]))
    return free


def _explore_part(ab: Abstraction, props: list[tuple[str, Any]], d: _Decomposition, pred_comp: list[int],
                  parts: list[_Part], caps: dict[str, int], max_states: int) -> _Part:
    """Explore the next component (index ``len(parts)``), its upstream components free."""
    ci = len(parts)
    comp = d.comps[ci]
    spec, eng, vars_ = ab.spec, d.eng, d.vars_
    anc: set[int] = set()
    for v in comp:
        anc |= {d.comp_of[u] for u in nx.ancestors(d.dg, v)}
    anc.discard(ci)
    others = [v for v in vars_ if v not in comp]
    alts = list(itertools.product(*[parts[a].reps for a in sorted(anc)])) or [()]
    free = _free_values(others, alts, d.init)
    cg = _explore(ab, props, max_states, caps, limits.CHUNK_ROWS, False, free=free if others else None)
    cols = [j for j, c in enumerate(pred_comp) if c == ci]
    st = {v: np.array([cg.decode(v, int(c)) for c in cg.codes[:, j]]) for j, v in enumerate(vars_)}
    bits = eng.sigma_bits(st, cg.n_states)[:, cols]
    vcols = [vars_.index(v) for v in comp if spec.variable_by_name[v].kind == "value"]
    key = np.concatenate([bits.astype(np.int64), cg.codes[:, vcols]], axis=1)
    _u, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    first = first[order]
    rep_at = np.arange(cg.n_states) if set(comp) & d.value_deps else first
    return _Part(cg, bits[first], rank[inv.reshape(-1)], [{v: st[v][i].item() for v in comp} for i in rep_at],
                 sorted(anc))


@dataclass
class _Scan:
    """What some product sigma x class can do (:func:`_scan_product`)."""
    violable: dict[str, bool]     # plain property -> false somewhere
    sat: dict[str, bool]          # plain property -> true somewhere
    stmt_possible: np.ndarray
    mode_possible: np.ndarray
    default_rows: list[np.ndarray]


def _scan_product(spec: Spec, d: _Decomposition, pred_comp: list[int], rows: list[np.ndarray],
                  plain: list[str]) -> _Scan:
    """Evaluate every product of the components' rows on every class (and the fail-safe tick)."""
    eng = d.eng
    sizes = [len(r) for r in rows]
    total = int(np.prod(sizes)) if sizes else 1
    # constant predicates (no variables): from the reset state
    b0 = eng.sigma_bits({v: np.array([d.init[v]]) for v in d.vars_}, 1)[0]
    term = dict(eng.props)
    out = _Scan({pid: False for pid in plain}, {pid: False for pid in plain}, np.zeros(len(eng.pcs), dtype=bool),
                np.zeros(len(spec.modes), dtype=bool), [np.zeros(s, dtype=bool) for s in sizes])
    idx = np.array(list(itertools.product(*[range(s) for s in sizes])), dtype=np.int64).reshape(total, len(sizes))
    chunk = max(1, limits.PRODUCT_CHUNK_CELLS // max(eng.K, 1))
    z_def = spec.modes.index(spec.default_state)
    col_of = [[j for j, c in enumerate(pred_comp) if c == ci] for ci in range(len(d.comps))]
    for c0 in range(0, total, chunk):
        ii = idx[c0:c0 + chunk]
        bits = np.tile(b0, (len(ii), 1))
        for ci, cols in enumerate(col_of):
            if cols:
                bits[:, cols] = rows[ci][ii[:, ci]]
        memo = eng.evaluate(bits)
        for sid, pc in enumerate(eng.pcs):
            if not out.stmt_possible[sid]:
                out.stmt_possible[sid] = bool(memo[pc].any())
        mode = eng.mode_of(memo, len(ii))
        out.mode_possible[np.unique(mode)] = True
        has_def = (mode == z_def).any(axis=1)
        for ci in range(len(d.comps)):
            out.default_rows[ci][ii[has_def, ci]] = True
        fsv = eng.evaluate_failsafe(bits) if eng.fs_props else {}
        for pid in plain:
            tv: np.ndarray = memo[term[pid]]
            out.violable[pid] |= bool((~tv).any())
            out.sat[pid] |= bool(tv.any())
            if pid in fsv:  # the fail-safe tick from a state with this sigma (state held)
                out.violable[pid] |= bool((~fsv[pid]).any())
                out.sat[pid] |= bool(fsv[pid].any())
    return out


def compositional(ab: Abstraction, props: list[tuple[str, Any]], caps: dict[str, int],
                  max_states: int = limits.COMPONENT_MAX_STATES,
                  max_product: int = limits.COMPOSITIONAL_MAX_PRODUCT) -> Compositional:
    """Explore the components one by one and decide the plain properties, the dead statements
    and the modes never entered on the product of their state-predicate valuations."""
    spec = ab.spec
    resp = {pid[: -len("/trigger")] for pid, _e in props if pid.endswith("/trigger")}
    d = _decompose(ab, SigmaEngine(ab, props, resp, failsafe_ids(spec, props)))
    out = Compositional(d.comps, [], 0)
    pred_comp: list[int] = []  # predicates must each lie in one component
    for pv in d.pred_vars:
        cs = {d.comp_of[v] for v in pv}
        if len(cs) > 1:
            out.reason = "a state predicate reads variables of two components"
            return out
        pred_comp.append(cs.pop() if cs else -1)
    parts: list[_Part] = []
    for comp_vars in d.comps:
        part = _explore_part(ab, props, d, pred_comp, parts, caps, max_states)
        if part.graph.truncated:
            out.reason = f"component {comp_vars} has more than {max_states} states"
            return out
        out.component_states.append(part.graph.n_states)
        parts.append(part)
    out.ctx = CompositionContext(d.comps, d.comp_of, d.dg, [p.reps for p in parts], d.init, d.eng, d.vars_,
                                 d.pred_vars, [p.graph for p in parts], [p.row_of for p in parts], pred_comp,
                                 [p.ancestors for p in parts], dict(caps))
    sizes = [len(p.rows) for p in parts]
    out.product_sigmas = total = int(np.prod(sizes)) if sizes else 1
    if total > max_product:
        out.reason = f"{total} product sigmas (more than {max_product})"
        return out
    plain = [pid for pid, _t in d.eng.props if pid not in resp and not pid.endswith("/trigger")]
    scan = _scan_product(spec, d, pred_comp, [p.rows for p in parts], plain)
    out.stmt_possible, out.mode_possible, out.default_rows = scan.stmt_possible, scan.mode_possible, scan.default_rows
    kinds = {p.id: p.kind for p in spec.properties}
    for pid in plain:
        k = kinds.get(pid, "invariant")
        if k == "invariant":
            out.result[pid] = "open" if scan.violable[pid] else "holds"
        elif k == "reachable":
            out.result[pid] = "open" if scan.sat[pid] else "holds"
    return out


def _term_vars(eng: SigmaEngine, t: int, vset: set[str]) -> set[str]:
    nodes = eng.terms.nodes
    stack, seen, out = [t], set(), set()
    while stack:
        x = stack.pop()
        if x in seen or x <= 1:
            continue
        seen.add(x)
        n = nodes[x]
        if n[0] == "s":
            out |= _names(n[1], vset)
        elif n[0] in ("not", "and"):
            stack.extend(int(c) for c in n[1:])
    return out


class _Cones:
    """The cones of :func:`response_check` for one response, explored one after the other."""

    def __init__(self, ab: Abstraction, comp: Compositional, p: Any, caps: dict[str, int], max_states: int,
                 max_alts: int, min_len: int) -> None:
        ctx = comp.ctx
        assert ctx is not None
        self.ab, self.p, self.caps = ab, p, caps
        self.max_states, self.max_alts, self.min_len = max_states, max_alts, min_len
        self.comps: list[list[str]] = ctx.comps
        self.comp_of: dict[str, int] = ctx.comp_of
        self.dg: nx.DiGraph = ctx.dg
        self.reps: list[list[dict[str, Any]]] = ctx.reps
        self.init: dict[str, Any] = ctx.init
        eng: SigmaEngine = ctx.eng
        self.vars_: list[str] = ctx.var_names
        vset = set(self.vars_)
        term = dict(eng.props)
        read = _term_vars(eng, term[p.id], vset) | _term_vars(eng, term[p.id + "/trigger"], vset)
        self.cand = sorted({self.comp_of[v] for v in read})
        self.log = comp.response_log.setdefault(p.id, [])
        self.own = [(p.id, p.expr), (p.id + "/trigger", p.trigger)]
        self.oeng = SigmaEngine(ab, self.own, {p.id}, failsafe_ids(ab.spec, self.own))
        self.opred = [_names(k, vset) for k in self.oeng.pred_keys]
        self.oreps: dict[int, list[dict[str, Any]]] = {}

    def ancestors(self, cs: list[int]) -> set[int]:
        out: set[int] = set()
        for c in cs:
            for v in self.comps[c]:
                out |= {self.comp_of[u] for u in nx.ancestors(self.dg, v)}
        return out - set(cs)

    def own_reps(self, c: int) -> list[dict[str, Any]]:
        """reps of component c, one per valuation of *this property's tick* predicates over c
        (the full decomposition's reps distinguish every property's predicates)."""
        comp, reps = self.comps[c], self.reps[c]
        cols = [j for j, pv in enumerate(self.opred) if pv and pv <= set(comp)]
        vals = [v for v in comp if self.ab.spec.variable_by_name[v].kind == "value"]
        if not reps:
            return []
        st = {v: np.array([r.get(v, self.init[v]) for r in reps]) if v in comp
              else np.array([self.init[v]] * len(reps)) for v in self.vars_}
        bits = self.oeng.sigma_bits(st, len(reps))[:, cols]
        key = np.concatenate([bits.astype(float), np.stack([st[v] for v in vals], axis=1).astype(float)], axis=1) \
            if vals else bits.astype(float)
        _u, first = np.unique(key, axis=0, return_index=True)
        return [reps[i] for i in sorted(first.tolist())]

    def tries(self) -> list[list[int]]:
        """The first cone: the components read that have an upstream component (sources, whose
        behaviour depends on the inputs only, start free); then growing suffixes."""
        cand = self.cand
        sources = [c for c in cand if not self.ancestors([c])]
        j0 = [c for c in cand if c not in sources] or cand[-1:]
        return [j0] + [cand[-k:] for k in range(len(j0) + 1, len(cand) + 1) if set(cand[-k:]) > set(j0)]

    def run(self, joint: list[int]) -> Verdict | str:
        """Explore one cone: a verdict, or "next" (try a larger cone) or "stop" (undecided)."""
        comps, log, p = self.comps, self.log, self.p
        if len(joint) == len(comps):
            log.append("cone = the whole state: left to the exact search")
            return "stop"
        jv = {v for c in joint for v in comps[c]}
        free_c = sorted((self.ancestors(joint) | set(self.cand)) - set(joint))
        for c in free_c:
            if c not in self.oreps:
                self.oreps[c] = self.own_reps(c)
        n_alt = int(np.prod([len(self.oreps[c]) for c in free_c])) if free_c else 1
        if n_alt > self.max_alts:
            log.append(f"cone {[comps[c] for c in joint]}: {n_alt} free alternatives (> {self.max_alts})")
            return "next"
        alts = list(itertools.product(*[self.oreps[c] for c in free_c])) or [()]
        others = [v for v in self.vars_ if v not in jv]
        free = _free_values(others, alts, self.init)
        t0 = time.perf_counter()
        cg = _explore(self.ab, self.own, self.max_states, self.caps, limits.CHUNK_ROWS, False,
                      free=free if others else None)
        desc = f"cone {[comps[c] for c in joint]} ({cg.n_states} states, {n_alt} free alternatives)"
        t1 = time.perf_counter()
        if cg.truncated:
            log.append(desc + ": truncated")
            return "stop"
        if cg.omega_unsound:
            log.append(desc + ": saturation unsound")
            return "next"
        rv = response_search(cg, self.ab, p, min_len=self.min_len)
        log.append(f"{desc}: explored in {t1 - t0:.2f} s, searched in {time.perf_counter() - t1:.2f} s")
        if rv.verdict == "proved":
            log.append(desc + ": no violation -> proved")
            return Verdict(p, "proved", detail=f"compositional proof: no violation on the {desc} "
                           f"x the response monitor (within {p.within} ticks)", tags=["compositional", *rv.tags])
        if rv.verdict == "refuted" and rv.replayed:
            log.append(desc + f": shortest violation {len(rv.trace)} ticks, replays -> refuted")
            return Verdict(p, "refuted", rv.trace, f"shortest counterexample: {len(rv.trace)} ticks (the shortest "
                           f"violation on the over-approximating {desc} is a lower bound, and its inputs "
                           "replayed from reset violate the property)", ["cone-shortest", *rv.tags], True)
        log.append(desc + ": violation does not replay (over-approximation)")
        return "next"


def response_check(ab: Abstraction, comp: Compositional, p: Any, caps: dict[str, int],
                   max_states: int = limits.CONE_MAX_STATES, max_alts: int = limits.FREE_MAX_ALTS,
                   min_len: int = 0) -> Verdict | None:
    """Bounded response without the exact product: explore a *cone* jointly and exactly — the
    last k of the components that the trigger / expr read (topological order, k = 1, 2, ...)
    — with every other component they read, and every upstream component, **free** (each tick
    any representative of its own over-approximating exploration: every predicate valuation it
    can reach). That graph over-approximates the projection of the real system, so:

    * no violation on it x the response monitor: **proved** (tag ``compositional``);
    * its shortest violation (BFS on graph x monitor) is a lower bound on the real shortest
      one; if its input classes, replayed through the interpreter from reset, violate the
      property, that is a real counterexample and a shortest one (tag ``cone-shortest``);
    * else the cone grows; ``None`` (undecided) when it is the whole state or too large.

    The first cone leaves out the *source* components (no upstream component: they depend on
    the inputs only), since free they cost precision only through their own timing.

    ``min_len``: the exact search found no violation of up to this many ticks, so a shorter
    violation on the cone is spurious and is not replayed.
    """
    if comp.ctx is None:
        return None
    cones = _Cones(ab, comp, p, caps, max_states, max_alts, min_len)
    for joint in cones.tries():
        r = cones.run(joint)
        if isinstance(r, Verdict):
            return r
        if r == "stop":
            return None
    return None
