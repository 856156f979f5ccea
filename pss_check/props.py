"""Properties on the explored graph: proofs, and shortest counterexamples as tick tables.

* ``invariant``: every edge (tick) of the reachable graph satisfies ``expr``; else the edge
  with the shallowest source is the shortest counterexample (BFS order).
* ``reachable``: some edge satisfies ``expr`` (shortest witness), else unreachable.
* ``response``: a product of the graph with a monitor holding the oldest pending
  obligation's remaining ticks (a trigger at tick t needs ``expr`` at some tick t..t+N),
  explored breadth-first, so the counterexample found is a shortest one.

**Fail-safe ticks** (an input NaN, infinite or outside its range: the fail-safe command, the
state held) are part of every input sequence, unless the property has ``assume: valid_inputs``.
The fail-safe class is class ``len(ab.classes)``: a self-loop from every state, whose property
values are those of :func:`pss_check.engine.abstract.failsafe_truths` (its input atoms free). On such
a tick an invariant must hold for every value of them, a reachable property / response trigger
holds if it can, a response's ``expr`` only if it must (:func:`eval_on_tick`, :func:`may_hold_on_tick`).

Every counterexample is replayed through the reference interpreter (or the generated Shield
when it exists) and re-evaluated; one that does not reproduce (possible only through a
saturated counter, see :mod:`pss_check.engine.explore`) becomes ``unknown``.
A truncated exploration (``--max-states``) can still refute; its proofs become ``unknown``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pss_spec.interp import Interpreter
from pss_spec.model import Property, Spec

from . import limits
from .engine.abstract import Abstraction, class_inputs, failsafe_truths
from .engine.explore import Graph, monotone_counters
from .engine.vec import VecEval

__all__ = ["Tick", "Verdict", "check_property", "eval_on_tick", "may_hold_on_tick", "replay", "response_search",
           "response_violated"]


@dataclass
class Tick:
    inputs: dict[str, Any]
    before: dict[str, Any]
    after: dict[str, Any]
    outputs: dict[str, Any]


@dataclass
class Verdict:
    prop: Property
    verdict: str  # proved | refuted | reachable | unreachable | unknown
    trace: list[Tick] = field(default_factory=list)
    detail: str = ""
    tags: list[str] = field(default_factory=list)
    replayed: bool = False

    @property
    def failed_expectation(self) -> bool:
        exp = _norm_expect(self.prop)
        return bool(exp) and self.verdict != "unknown" and self.verdict != exp

    @property
    def is_error(self) -> bool:
        if self.verdict == "unknown":
            return False
        exp = _norm_expect(self.prop)
        if exp:
            return self.verdict != exp
        return self.verdict in ("refuted", "unreachable")


def _norm_expect(p: Property) -> str:
    e = p.expect
    if p.kind == "reachable":
        return {"proved": "reachable", "refuted": "unreachable"}.get(e, e)
    return {"reachable": "refuted", "unreachable": "proved"}.get(e, e)


def replay(spec: Spec, inputs: list[dict[str, Any]]) -> list[Tick]:
    """Run ``inputs`` from reset through the reference interpreter."""
    it = Interpreter(spec)
    out: list[Tick] = []
    for inp in inputs:
        before = it.snapshot()
        o = it.step(inp)
        out.append(Tick(dict(inp), before, it.snapshot(), o))
    return out


def eval_on_tick(spec: Spec, e: Any, t: Tick) -> bool:
    """``e`` on a replayed tick; on a fail-safe tick: whether it holds whatever its (invalid)
    inputs were."""
    if t.outputs.get("failsafe"):
        return failsafe_truths(spec, e, t.before) == {True}
    arr = {k: np.array([v]) for k, v in t.inputs.items()}
    ev = VecEval(spec, inputs=arr)
    ev.state = {k: np.array([v]) for k, v in t.after.items()}
    ev.pre = {k: np.array([v]) for k, v in t.before.items()}
    ev.out = {c: np.array([t.outputs[c]]) for c in spec.commands}
    ev.mode = np.array([spec.modes.index(t.outputs["mode"])], dtype=np.int8)
    return bool(np.asarray(ev.visit(e)).reshape(-1)[0])


def may_hold_on_tick(spec: Spec, e: Any, t: Tick) -> bool:
    """``e`` on a replayed tick; on a fail-safe tick: whether it holds for some value of its inputs."""
    if t.outputs.get("failsafe"):
        return True in failsafe_truths(spec, e, t.before)
    return eval_on_tick(spec, e, t)


def _trace_inputs(g: Graph, ab: Abstraction, steps: list[tuple[int, int]]) -> list[dict[str, Any]]:
    return [class_inputs(ab, c) for _n, c in steps]


def _tags(g: Graph, nodes: list[int]) -> list[str]:
    tags = []
    exact = monotone_counters(g.spec)
    for v, om in g.omega_nodes.items():
        if v not in exact and len(om) and np.isin(np.asarray(nodes), om).any():
            tags.append(f"saturated:{v}>={g.caps[v]}")
    return tags


def _global_tags(g: Graph) -> list[str]:
    exact = monotone_counters(g.spec)
    return [f"saturated:{v}>={g.caps[v]}" for v, om in g.omega_nodes.items() if len(om) and v not in exact]


def check_property(g: Graph, ab: Abstraction, p: Property) -> Verdict:
    if p.kind in ("invariant", "reachable"):
        first = g.prop_first[p.id + ("/false" if p.kind == "invariant" else "/true")]
        hit = np.nonzero(first >= 0)[0]
        if not len(hit):
            if g.truncated or not ab.complete:
                return Verdict(p, "unknown", detail="exploration truncated (--max-states) or input classes "
                               "incomplete: no violation found in the explored part"
                               if p.kind == "invariant" else "not reached in the explored part",
                               tags=_global_tags(g))
            return Verdict(p, "proved" if p.kind == "invariant" else "unreachable",
                           detail=f"exhaustive over {g.n_states} states and {g.n_edges} transitions "
                           f"({g.n_sigmas} distinct state-predicate valuations)",
                           tags=_global_tags(g))
        # sigma ids are in BFS order and each sigma's representative is its shallowest state
        reps = g.sig_rep[hit]
        k = int(np.argmin(g.depth[reps]))
        node = int(reps[k])
        steps = [*g.path(node), (node, int(first[hit[k]]))]
        return _confirm(g, ab, p, steps, "refuted" if p.kind == "invariant" else "reachable")
    return response_search(g, ab, p)


def _confirm(g: Graph, ab: Abstraction, p: Property, steps: list[tuple[int, int]], verdict: str) -> Verdict:
    spec = g.spec
    trace = replay(spec, _trace_inputs(g, ab, steps))
    last = trace[-1]
    ok = True
    if p.kind == "invariant":
        ok = not eval_on_tick(spec, p.expr, last)
    elif p.kind == "reachable":
        ok = may_hold_on_tick(spec, p.expr, last)
    else:
        ok = response_violated(spec, p, trace)
    tags = _tags(g, [n for n, _c in steps])
    if not ok:
        return Verdict(p, "unknown", trace, "the abstract counterexample does not replay (saturated counter)",
                       tags)
    return Verdict(p, verdict, trace, f"shortest counterexample: {len(trace)} ticks" if verdict == "refuted"
                   else f"shortest witness: {len(trace)} ticks", tags, replayed=True)


def response_violated(spec: Spec, p: Property, trace: list[Tick]) -> bool:
    """Whether the ticks of ``trace`` (from reset) violate the response ``p``. Fail-safe ticks
    count (a trigger that may hold there triggers; ``expr`` must hold whatever the inputs); with
    ``assume: valid_inputs`` they are skipped (they hold the state, so the other ticks form a run
    of valid inputs, which is what the assumption claims)."""
    pend: int | None = None
    for t in trace:
        if t.outputs.get("failsafe") and p.assumes_valid_inputs:
            continue
        ex = eval_on_tick(spec, p.expr, t)
        tr = may_hold_on_tick(spec, p.trigger, t)
        if ex:
            pend = None
        elif pend is not None:
            if pend == 1:
                return True
            pend -= 1
        elif tr:
            if p.within == 0:
                return True
            pend = p.within
    return False


class _MonitorProduct:
    """The product of a graph with the response monitor of ``p`` (see :func:`response_search`):
    product node ``state * (N + 1) + r``, explored breadth-first from (reset, 0) with parent
    pointers. Edge ``-1 - node`` is the fail-safe self-loop of a node (class ``K``)."""

    def __init__(self, g: Graph, ab: Abstraction, p: Property) -> None:
        self.g = g
        self.combo = g.combo_cls[p.id]  # group x 4
        self.fs = g.fs_combo.get(p.id)  # node x 4, absent: no fail-safe ticks (assume: valid_inputs)
        self.K = len(ab.classes)
        self.N = p.within
        self.M = M = self.N + 1
        n = g.n_states
        self.ok_e = g.dst >= 0
        self.order = np.argsort(g.src, kind="stable")
        self.starts = np.searchsorted(g.src[self.order], np.arange(n + 1))
        self.seen = np.full(n * M, -1, dtype=np.int64)  # parent product node
        self.pedge = np.full(n * M, -1, dtype=np.int64)
        self.pcls = np.full(n * M, -1, dtype=np.int64)
        self.seen[0] = 0

    def _moves(self, frontier: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The moves from the frontier: (frontier row, edge, monitor value, class per combination
        (rows x 4, -1: none))."""
        g, M = self.g, self.M
        s = frontier // M
        r = frontier % M
        cnt = self.starts[s + 1] - self.starts[s]
        rep = np.repeat(np.arange(len(frontier)), cnt)
        off = np.arange(len(rep)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        eidx = self.order[np.repeat(self.starts[s], cnt) + off]
        rr = r[rep]
        cc = self.combo[g.grp[eidx]]  # rows x 4
        if self.fs is not None:  # the fail-safe self-loop of every frontier node: edge -1 - node
            rep = np.concatenate([rep, np.arange(len(frontier))])
            eidx = np.concatenate([eidx, -1 - s])
            rr = np.concatenate([rr, r])
            cc = np.concatenate([cc, np.where(self.fs[s], self.K, -1)])
        return rep, eidx, rr, cc

    def level(self, frontier: np.ndarray, viols: list[tuple[int, int, int]], candidates: int) -> np.ndarray | None:
        """One BFS level: the new frontier, or None when it is empty or a violating move was
        found (appended to ``viols`` as (edge, class, from product node), up to ``candidates``)."""
        g, N, M = self.g, self.N, self.M
        rep, eidx, rr, cc = self._moves(frontier)
        nxt_l, src_l, e_l, c_l = [], [], [], []
        for k in range(4):
            tr, ex = k >> 1, k & 1
            has = cc[:, k] >= 0
            if not has.any():
                continue
            bad = has & (not ex) & ((rr == 1) | ((rr == 0) & bool(tr) & (N == 0)))
            if bad.any():
                for i in np.nonzero(bad)[0][: max(0, candidates - len(viols))].tolist():
                    viols.append((int(eidx[i]), int(cc[i, k]), int(frontier[rep[i]])))
                continue
            nr = np.zeros(len(rr), dtype=np.int64) if ex else np.where(rr > 0, rr - 1, N if tr else 0)
            is_fs = eidx < 0
            keep = has & (is_fs | self.ok_e[np.maximum(eidx, 0)])
            dst = np.where(is_fs, -1 - eidx, g.dst[np.maximum(eidx, 0)])
            nxt_l.append(dst[keep].astype(np.int64) * M + nr[keep])
            src_l.append(frontier[rep[keep]])
            e_l.append(eidx[keep])
            c_l.append(cc[keep, k])
        if viols or not nxt_l:
            return None
        nxt = np.concatenate(nxt_l)
        u, fi = np.unique(nxt, return_index=True)
        new = self.seen[u] < 0
        self.seen[u[new]] = np.concatenate(src_l)[fi[new]]
        self.pedge[u[new]] = np.concatenate(e_l)[fi[new]]
        self.pcls[u[new]] = np.concatenate(c_l)[fi[new]]
        return u[new]

    def _src_of(self, e: int) -> int:
        return -1 - e if e < 0 else int(self.g.src[e])

    def steps(self, e0: int, c0: int, node: int) -> list[tuple[int, int]]:
        """(node, class) from reset along the parent pointers to ``node``, then the move (e0, c0)."""
        steps: list[tuple[int, int]] = [(self._src_of(e0), c0)]
        while node != 0:
            e = int(self.pedge[node])
            steps.append((self._src_of(e), int(self.pcls[node])))
            node = int(self.seen[node])
        steps.reverse()
        return steps


def response_search(g: Graph, ab: Abstraction, p: Property, candidates: int = limits.RESPONSE_CANDIDATES,
                    min_len: int = 0) -> Verdict:
    """BFS over graph x monitor. Monitor value r: 0 = nothing pending, 1..N = ticks left for the
    oldest pending obligation. An edge (a class group) may carry several (trigger, expr)
    combinations (its classes differ only in property features): each is a monitor move.
    At the first BFS level with a violation, up to ``candidates`` violating moves are replayed
    from reset through the interpreter; the first that reproduces is returned (on the exact
    graph the first one does, unless a saturated counter is involved; on an over-approximating
    graph from :mod:`pss_check.compose`, some may not). A violation of at most ``min_len`` ticks
    is known to be spurious (the exact search excluded it) and is not replayed."""
    mon = _MonitorProduct(g, ab, p)
    frontier: np.ndarray | None = np.array([0], dtype=np.int64)
    viols: list[tuple[int, int, int]] = []  # (edge, class, from product node)
    level = 0
    while frontier is not None and len(frontier) and not viols:
        level += 1
        frontier = mon.level(frontier, viols, candidates)
    if not viols:
        if g.truncated or not ab.complete:
            return Verdict(p, "unknown", detail="exploration truncated: no violation in the explored part",
                           tags=_global_tags(g))
        return Verdict(p, "proved", detail=f"exhaustive over the graph x monitor (within {p.within} ticks)",
                       tags=_global_tags(g))
    if level <= min_len:
        return Verdict(p, "unknown", detail=f"a violation of {level} ticks on an over-approximation, excluded by "
                       "the exact search", tags=_global_tags(g))
    last: Verdict | None = None
    for e0, c0, node in viols:
        last = _confirm(g, ab, p, mon.steps(e0, c0, node), "refuted")
        if last.replayed:
            return last
    assert last is not None
    return last
