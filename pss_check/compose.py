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
:mod:`pss_check.sigma`) is therefore a sound proof; a product sigma that violates it may be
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

from . import limits
from .abstract import Abstraction
from .explore import _explore
from .props import Verdict, response_search
from .sigma import SigmaEngine, failsafe_ids

__all__ = ["Compositional", "compositional", "response_check"]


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
    #: internal: the decomposition, reused by :func:`response_check` and :mod:`pss_check.reach`
    ctx: dict[str, Any] = field(default_factory=dict, repr=False)
    #: statement id -> its pc holds for some product sigma x class (False: dead, soundly)
    stmt_possible: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    #: mode index -> some product sigma x class reports it (False: never entered, soundly)
    mode_possible: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    #: component -> row -> some product sigma with that row has a class whose mode is the default
    default_rows: list[np.ndarray] = field(default_factory=list)


def _names(key: Expr, var_names: set[str]) -> set[str]:
    """The state variables a state expression (or state-predicate key) reads."""
    return {n.name for n in walk(key) if isinstance(n, Name) and n.kind == "var"} & var_names


def compositional(ab: Abstraction, props: list[tuple[str, Any]], caps: dict[str, int],
                  max_states: int = limits.COMPONENT_MAX_STATES,
                  max_product: int = limits.COMPOSITIONAL_MAX_PRODUCT) -> Compositional:
    spec = ab.spec
    resp = {pid[: -len("/trigger")] for pid, _e in props if pid.endswith("/trigger")}
    eng = SigmaEngine(ab, props, resp, failsafe_ids(spec, props))
    vars_ = eng.var_names
    vset = set(vars_)
    pred_vars = [_names(k, vset) for k in eng.pred_keys]
    pred_of = dict(zip(eng.pred_ids, range(len(eng.pred_ids)), strict=True))
    nodes = eng.terms.nodes
    deps: dict[str, set[str]] = {v: set() for v in vars_}
    value_reads: dict[str, set[str]] = {v: set() for v in vars_}  # leaves reading values
    for v in vars_:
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
    dg: nx.DiGraph = nx.DiGraph()
    dg.add_nodes_from(vars_)
    dg.add_edges_from((u, v) for v in vars_ for u in deps[v] if u != v)
    cond = nx.condensation(dg)
    comps = [sorted(cond.nodes[c]["members"], key=vars_.index) for c in nx.topological_sort(cond)]
    comp_of = {v: i for i, c in enumerate(comps) for v in c}
    # upstream variables whose values (not only predicates) a downstream update reads
    value_deps = {u for v in vars_ for u in value_reads[v] if comp_of[u] != comp_of[v]}
    out = Compositional(comps, [], 0)
    # predicates must each lie in one component
    pred_comp: list[int] = []
    for pv in pred_vars:
        cs = {comp_of[v] for v in pv}
        if len(cs) > 1:
            out.reason = "a state predicate reads variables of two components"
            return out
        pred_comp.append(cs.pop() if cs else -1)
    init = {v.name: v.init for v in spec.variables}
    reps: list[list[dict[str, Any]]] = []   # component -> representative states (its variables)
    rows: list[np.ndarray] = []             # component -> distinct projected predicate rows
    graphs: list[Any] = []                  # component -> its exploration (a Graph)
    row_of: list[np.ndarray] = []           # component -> component state -> row index
    anc_l: list[list[int]] = []             # component -> its upstream components
    for ci, comp in enumerate(comps):
        anc: set[int] = set()
        for v in comp:
            anc |= {comp_of[u] for u in nx.ancestors(dg, v)}
        anc.discard(ci)
        anc_l.append(sorted(anc))
        free: dict[str, list[Any]] = {}
        others = [v for v in vars_ if v not in comp]
        alts = list(itertools.product(*[reps[a] for a in sorted(anc)])) or [()]
        for v in others:
            free[v] = []
        for combo in alts:
            merged = {k: val for part in combo for k, val in part.items()}
            for v in others:
                free[v].append(merged.get(v, init[v]))
        cg = _explore(ab, props, max_states, caps, limits.CHUNK_ROWS, False, free=free if others else None)
        if cg.truncated:
            out.reason = f"component {comp} has more than {max_states} states"
            return out
        out.component_states.append(cg.n_states)
        cols = [j for j, c in enumerate(pred_comp) if c == ci]
        st = {v: np.array([cg.decode(v, int(c)) for c in cg.codes[:, j]]) for j, v in enumerate(vars_)}
        bits = eng.sigma_bits(st, cg.n_states)[:, cols]
        vcols = [vars_.index(v) for v in comp if spec.variable_by_name[v].kind == "value"]
        key = np.concatenate([bits.astype(np.int64), cg.codes[:, vcols]], axis=1)
        _u, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
        order = np.argsort(first)
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        row_of.append(rank[inv.reshape(-1)])
        first = first[order]
        rows.append(bits[first])
        graphs.append(cg)
        rep_at = np.arange(cg.n_states) if set(comp) & value_deps else first
        reps.append([{v: st[v][i].item() for v in comp} for i in rep_at])
    out.ctx = {"comps": comps, "comp_of": comp_of, "dg": dg, "reps": reps, "init": init, "eng": eng,
               "vars": vars_, "pred_vars": pred_vars, "graphs": graphs, "row_of": row_of,
               "pred_comp": pred_comp, "ancestors": anc_l, "caps": dict(caps)}
    sizes = [len(r) for r in rows]
    total = int(np.prod(sizes)) if sizes else 1
    out.product_sigmas = total
    if total > max_product:
        out.reason = f"{total} product sigmas (more than {max_product})"
        return out
    # constant predicates (no variables): from the reset state
    st0 = {v: np.array([init[v]]) for v in vars_}
    b0 = eng.sigma_bits(st0, 1)[0]
    plain = [pid for pid, _t in eng.props if pid not in resp and not pid.endswith("/trigger")]
    term = dict(eng.props)
    violable = {pid: False for pid in plain}
    sat = {pid: False for pid in plain}
    idx = np.array(list(itertools.product(*[range(s) for s in sizes])), dtype=np.int64).reshape(total, len(sizes))
    chunk = max(1, limits.PRODUCT_CHUNK_CELLS // max(eng.K, 1))
    stmt_possible = np.zeros(len(eng.pcs), dtype=bool)
    mode_possible = np.zeros(len(spec.modes), dtype=bool)
    z_def = spec.modes.index(spec.default_state)
    default_rows = [np.zeros(s, dtype=bool) for s in sizes]
    for c0 in range(0, total, chunk):
        ii = idx[c0:c0 + chunk]
        bits = np.tile(b0, (len(ii), 1))
        for ci in range(len(comps)):
            cols = [j for j, c in enumerate(pred_comp) if c == ci]
            if cols:
                bits[:, cols] = rows[ci][ii[:, ci]]
        memo = eng.evaluate(bits)
        for sid, pc in enumerate(eng.pcs):
            if not stmt_possible[sid]:
                stmt_possible[sid] = bool(memo[pc].any())
        mode = eng.mode_of(memo, len(ii))
        mode_possible[np.unique(mode)] = True
        has_def = (mode == z_def).any(axis=1)
        for ci in range(len(comps)):
            default_rows[ci][ii[has_def, ci]] = True
        fsv = eng.evaluate_failsafe(bits) if eng.fs_props else {}
        for pid in plain:
            tv: np.ndarray = memo[term[pid]]
            violable[pid] |= bool((~tv).any())
            sat[pid] |= bool(tv.any())
            if pid in fsv:  # the fail-safe tick from a state with this sigma (state held)
                violable[pid] |= bool((~fsv[pid]).any())
                sat[pid] |= bool(fsv[pid].any())
    out.stmt_possible, out.mode_possible, out.default_rows = stmt_possible, mode_possible, default_rows
    kinds = {p.id: p.kind for p in spec.properties}
    for pid in plain:
        k = kinds.get(pid, "invariant")
        if k == "invariant":
            out.result[pid] = "open" if violable[pid] else "holds"
        elif k == "reachable":
            out.result[pid] = "open" if sat[pid] else "holds"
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
    ctx = comp.ctx
    if not ctx:
        return None
    comps: list[list[str]] = ctx["comps"]
    comp_of: dict[str, int] = ctx["comp_of"]
    dg: nx.DiGraph = ctx["dg"]
    reps: list[list[dict[str, Any]]] = ctx["reps"]
    init: dict[str, Any] = ctx["init"]
    eng: SigmaEngine = ctx["eng"]
    vars_: list[str] = ctx["vars"]
    vset = set(vars_)
    term = dict(eng.props)
    read = _term_vars(eng, term[p.id], vset) | _term_vars(eng, term[p.id + "/trigger"], vset)
    cand = sorted({comp_of[v] for v in read})
    log = comp.response_log.setdefault(p.id, [])
    own = [(p.id, p.expr), (p.id + "/trigger", p.trigger)]
    oeng = SigmaEngine(ab, own, {p.id}, failsafe_ids(ab.spec, own))
    opred = [_names(k, vset) for k in oeng.pred_keys]

    def ancestors(cs: list[int]) -> set[int]:
        out: set[int] = set()
        for c in cs:
            for v in comps[c]:
                out |= {comp_of[u] for u in nx.ancestors(dg, v)}
        return out - set(cs)

    def own_reps(c: int) -> list[dict[str, Any]]:
        """reps of component c, one per valuation of *this property's tick* predicates over c
        (the full decomposition's reps distinguish every property's predicates)."""
        cols = [j for j, pv in enumerate(opred) if pv and pv <= set(comps[c])]
        vals = [v for v in comps[c] if spec.variable_by_name[v].kind == "value"]
        if not reps[c]:
            return []
        st = {v: np.array([r.get(v, init[v]) for r in reps[c]]) if v in comps[c]
              else np.array([init[v]] * len(reps[c])) for v in vars_}
        bits = oeng.sigma_bits(st, len(reps[c]))[:, cols]
        key = np.concatenate([bits.astype(float), np.stack([st[v] for v in vals], axis=1).astype(float)], axis=1) \
            if vals else bits.astype(float)
        _u, first = np.unique(key, axis=0, return_index=True)
        return [reps[c][i] for i in sorted(first.tolist())]

    spec = ab.spec
    # the first cone: the components read that have an upstream component (sources, whose
    # behaviour depends on the inputs only, start free); then growing suffixes
    sources = [c for c in cand if not ancestors([c])]
    j0 = [c for c in cand if c not in sources] or cand[-1:]
    tries = [j0] + [cand[-k:] for k in range(len(j0) + 1, len(cand) + 1) if set(cand[-k:]) > set(j0)]
    oreps: dict[int, list[dict[str, Any]]] = {}
    for joint in tries:
        if len(joint) == len(comps):
            log.append("cone = the whole state: left to the exact search")
            return None
        jv = {v for c in joint for v in comps[c]}
        free_c = sorted((ancestors(joint) | set(cand)) - set(joint))
        for c in free_c:
            if c not in oreps:
                oreps[c] = own_reps(c)
        n_alt = int(np.prod([len(oreps[c]) for c in free_c])) if free_c else 1
        if n_alt > max_alts:
            log.append(f"cone {[comps[c] for c in joint]}: {n_alt} free alternatives (> {max_alts})")
            continue
        alts = list(itertools.product(*[oreps[c] for c in free_c])) or [()]
        others = [v for v in vars_ if v not in jv]
        free: dict[str, list[Any]] = {v: [] for v in others}
        for combo in alts:
            merged = {kk: val for part in combo for kk, val in part.items()}
            for v in others:
                free[v].append(merged.get(v, init[v]))
        t0 = time.perf_counter()
        cg = _explore(ab, own, max_states, caps, limits.CHUNK_ROWS, False, free=free if others else None)
        desc = f"cone {[comps[c] for c in joint]} ({cg.n_states} states, {n_alt} free alternatives)"
        t1 = time.perf_counter()
        if cg.truncated:
            log.append(desc + ": truncated")
            return None
        if cg.omega_unsound:
            log.append(desc + ": saturation unsound")
            continue
        rv = response_search(cg, ab, p, min_len=min_len)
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
    return None
