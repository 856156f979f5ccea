"""Bounded responses on packed states: the graph x a monitor of the oldest pending obligation, shortest violations.

``trigger leads to expr within N``: the monitor value r is 0 (nothing pending) or 1..N (ticks
left for the oldest pending obligation), exactly as :func:`pss_check.props.response_search`
runs it on explore's graph: a tick with ``expr`` clears r; else a pending r counts down and
r = 1 is a violation; else a ``trigger`` sets r = N (N = 0: the trigger tick itself violates).
A product state is a packed state with r in the bits above the layout's. A class group
(:mod:`pss_check.engine.groups`) may hold classes with different (trigger, expr) values:
:class:`ComboGroups` keeps, per group, one class of each combination, and each is a monitor
move. The first BFS level with a violating move gives the shortest violations; their class
sequences from reset are returned, to be replayed (a saturated counter may make one spurious).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from pss_spec.expr import Expr

from .abstract import Abstraction
from .groups import GroupTable
from .keyset import KeySet
from .layout import Layout, layout_for
from .leaves import LeafPlan, plan_leaves
from .packed import TRANSITIONS_PER_BATCH, _initial
from .sigma import SigmaEngine
from .sigma_index import SigmaIndex
from .step import Stepper

__all__ = ["ComboGroups", "MonitorResult", "response_product"]


class ComboGroups(GroupTable):
    """Class groups and, per group, a class with each (trigger, expr) combination (2 * trigger + expr; -1: none)."""

    def __init__(self, eng: SigmaEngine, lay: Layout, plan: LeafPlan, trigger: int, expr: int) -> None:
        super().__init__(eng, lay, plan)
        self.trigger, self.expr = trigger, expr
        self.combo = np.zeros((0, 4), dtype=np.int64)
        #: group -> its only combination (-1: several): most groups have one (a mode decides both)
        self.single = np.zeros(0, dtype=np.int8)

    def _observe(self, memo: dict[int, np.ndarray], gk: np.ndarray) -> None:
        cb = 2 * np.asarray(memo[self.trigger], dtype=np.int64) + np.asarray(memo[self.expr], dtype=np.int64)
        cb = np.broadcast_to(cb, gk.shape)
        rows = []
        for i in range(len(gk)):
            u, inv = np.unique(gk[i], return_inverse=True)
            cc = np.full((len(u), 4), -1, dtype=np.int64)
            for k in range(4):
                idx = np.flatnonzero(cb[i] == k)[::-1]  # the smallest class of each group wins
                cc[inv.reshape(-1)[idx], k] = idx
            rows.append(cc)
        self.combo = np.concatenate([self.combo, *rows])
        present = self.combo >= 0
        one = present.sum(axis=1) == 1
        self.single = np.where(one, np.argmax(present, axis=1), -1).astype(np.int8)


@dataclass
class MonitorResult:
    verdict: str                    # holds | violated | truncated
    n_states: int                   # product states stored
    depth: int                      # BFS levels expanded
    #: violated: class sequences from reset whose last tick violates (shortest on the product)
    traces: list[list[int]] = field(default_factory=list)


@dataclass
class _Product:
    keys: list[np.ndarray]
    parent: list[np.ndarray]
    cls: list[np.ndarray]
    n: int = 1
    viols: list[tuple[int, int]] = field(default_factory=list)   # (product state, class of the bad tick)

    def trace(self, node: int, last: int) -> list[int]:
        parent, cls = np.concatenate(self.parent), np.concatenate(self.cls)
        out = [last]
        while parent[node] >= 0:
            out.append(int(cls[node]))
            node = int(parent[node])
        return out[::-1]


def response_product(ab: Abstraction, caps: dict[str, int], trigger: Expr, expr: Expr, within: int,
                     max_states: int | None = None, candidates: int = 1) -> MonitorResult:
    """Breadth-first search of the graph (``caps``: the counters' saturation, as found by
    :func:`pss_check.engine.explore_packed`) x the response monitor (see the module doc).
    ``max_states``: stop (``truncated``) after the level that brings the product above it."""
    spec = ab.spec
    eng = SigmaEngine(ab, [("trigger", trigger), ("expr", expr)], {"expr"})
    terms = dict(eng.props)
    lay = layout_for(ab, caps)
    plan = plan_leaves(spec, lay, eng.leaves)
    groups = ComboGroups(eng, lay, plan, terms["trigger"], terms["expr"])
    stepper = Stepper(spec, lay, plan, groups, SigmaIndex(eng, lay), set())
    seen = KeySet(lay.bits + max(1, within.bit_length()))
    init = _initial(lay, spec)
    seen.add(seen.mix(init))
    pr = _Product([init], [np.full(1, -1, dtype=np.int64)], [np.full(1, -1, dtype=np.int32)])
    frontier, first, depth = init, 0, 0
    while len(frontier):
        new = _level(stepper, groups, seen, lay, frontier, first, within, pr, candidates)
        depth += 1
        if pr.viols:
            return MonitorResult("violated", pr.n, depth, [pr.trace(n, c) for n, c in pr.viols])
        first += len(frontier)
        frontier = new
        if max_states is not None and pr.n > max_states and len(frontier):
            return MonitorResult("truncated", pr.n, depth)
    return MonitorResult("holds", pr.n, depth)


def _level(stepper: Stepper, groups: ComboGroups, seen: KeySet, lay: Layout, frontier: np.ndarray, first: int,
           within: int, pr: _Product, candidates: int) -> np.ndarray:
    """Expand one level of product states (``first``: the index of its first); returns the new ones."""
    low, sh = np.uint64((1 << lay.bits) - 1), np.uint64(lay.bits)
    ks = frontier & low
    r_all = (frontier >> sh).astype(np.int64)
    prep = stepper.prepare(ks)
    cum = np.cumsum(prep.count)
    per = max(1, TRANSITIONS_PER_BATCH // 4)  # up to four monitor moves per transition
    cuts = np.searchsorted(cum, np.arange(per, int(cum[-1]), per), side="left") if len(cum) else np.zeros(0)
    bounds = [0, *sorted({int(c) + 1 for c in cuts}), len(ks)]
    new: list[np.ndarray] = []
    for a, b in itertools.pairwise(bounds):
        if a >= b:
            continue
        succ = stepper.successors(ks[a:b], prep.part(a, b))
        bi, grp, _extra = succ.origin(np.arange(len(succ.keys)))
        src = first + a + bi.astype(np.int64)
        keys, par, cls = _moves(succ.keys, r_all[a + bi], grp, groups, src, within, sh, pr, candidates)
        if pr.viols or not len(keys):
            continue
        uh, pos = seen.distinct(keys)
        fresh = np.flatnonzero(seen.add(uh))
        uk, pos = seen.unmix(uh[fresh]), pos[fresh]
        pr.keys.append(uk)
        pr.parent.append(par[pos])
        pr.cls.append(cls[pos].astype(np.int32))
        pr.n += len(uk)
        new.append(uk)
    return np.concatenate(new) if new else np.zeros(0, dtype=np.uint64)


def _moves(succ: np.ndarray, r: np.ndarray, grp: np.ndarray, groups: ComboGroups, src: np.ndarray, within: int,
           sh: np.uint64, pr: _Product, candidates: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Monitor moves of successors (``r``: the source's monitor value, ``grp``: the class group):
    the product successors (keys, parent, class); violations go to ``pr``. A group with one
    (trigger, expr) combination moves once, in one pass; the others once per combination."""
    k1 = groups.single[grp].astype(np.int64)
    many = np.flatnonzero(k1 < 0)
    if not len(many):  # the usual case: no gathers
        parts = [_move(succ, r, k1, groups.combo[grp, k1], src, within, sh, pr, candidates)]
    else:
        one = np.flatnonzero(k1 >= 0)
        parts = [_move(succ[one], r[one], k1[one], groups.combo[grp[one], k1[one]], src[one], within, sh, pr,
                       candidates)]
    for k in range(4) if len(many) else ():
        cls = groups.combo[grp[many], k]
        at = many[cls >= 0]
        parts.append(_move(succ[at], r[at], np.full(len(at), k), cls[cls >= 0], src[at], within, sh, pr,
                           candidates))
    return (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]),
            np.concatenate([p[2] for p in parts]))


def _move(succ: np.ndarray, r: np.ndarray, k: np.ndarray, cls: np.ndarray, src: np.ndarray, within: int,
          sh: np.uint64, pr: _Product, candidates: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One monitor move per row: combination ``k`` (2 * trigger + expr) from monitor value ``r``."""
    tr, ex = (k >> 1).astype(bool), (k & 1).astype(bool)
    bad = ~ex & ((r == 1) | ((r == 0) & tr & (within == 0)))
    for i in np.flatnonzero(bad)[: max(0, candidates - len(pr.viols))].tolist():
        pr.viols.append((int(src[i]), int(cls[i])))
    nr = np.where(ex, 0, np.where(r > 0, r - 1, np.where(tr, within, 0))).astype(np.uint64)
    nr <<= sh
    if not bad.any():
        return succ | nr, src, cls
    ok = np.flatnonzero(~bad)
    return succ[ok] | nr[ok], src[ok], cls[ok]
