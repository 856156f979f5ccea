"""Exact breadth-first search over packed states, with parents for shortest traces and counted (not stored) transitions.

The graph is :func:`pss_check.engine.explore.explore`'s: the same input classes, the same groups of
classes per sigma, the same counter saturation (ω, count-down successors at ω) and the same
adaptive caps (a non-monotone counter that reaches ω without a cycle of increments there is
re-explored with a doubled cap). A transition is a (state, class group) pair plus the ω
count-down successors, counted as explore counts its edges; ``n_transitions`` equals
``Graph.n_edges`` and the states, decoded, equal explore's nodes. Transitions are never stored:
per state only its packed key (:mod:`pss_check.engine.layout`), its parent and the class taken
from it (an input class representative, so a trace replays through the interpreter).

Per BFS level the frontier is cut into batches of about :data:`TRANSITIONS_PER_BATCH`
successors (:mod:`pss_check.engine.step`), each batch's successors are de-duplicated by one
sort and looked up in the visited set (:mod:`pss_check.engine.keyset`). Memory: about 19
bytes per state (key, parent, class, flag) plus the visited set's 8 bytes per slot (at most
60 % full), and the batches' working arrays; the whole graph of pss.yaml (18.3 M states) peaks
under 1 GB.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pss_spec.expr import Expr
from pss_spec.model import Spec

from .abstract import Abstraction, abstract
from .cycles import find_cycle
from .explore import monotone_counters, saturation_caps
from .groups import GroupTable
from .keyset import KeySet
from .layout import Layout, layout_for
from .leaves import plan_leaves
from .sigma import SigmaEngine
from .sigma_index import SigmaIndex
from .step import Stepper

__all__ = ["PackedResult", "explore_packed", "property_exprs"]

#: successors generated per batch (sets the working memory: ~40 bytes each)
TRANSITIONS_PER_BATCH = 1 << 20
#: largest saturation cap the adaptive doubling goes to (as explore's max_cap)
MAX_CAP = 1024


@dataclass
class PackedResult:
    """States in BFS order (level by level); see the module doc."""

    ab: Abstraction
    layout: Layout
    keys: np.ndarray          # state -> packed key
    parent: np.ndarray        # state -> parent state (-1: the initial state)
    parent_cls: np.ndarray    # state -> input class taken from the parent (-1)
    via_omega: np.ndarray     # state -> first reached through a count-down-from-ω successor
    level_start: np.ndarray   # the states at depth d are level_start[d]:level_start[d + 1]
    n_transitions: int
    truncated: bool
    caps: dict[str, int]
    n_sigmas: int = 0
    n_groups: int = 0
    seconds: float = 0.0
    rounds: int = 1           # explorations (the adaptive caps may re-explore)
    #: counter -> one cycle of increments at ω (packed keys; [] none), for the non-monotone counters at ω
    cycles: dict[str, list[tuple[int, int]]] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    _order: np.ndarray | None = None

    @property
    def n_states(self) -> int:
        return len(self.keys)

    @property
    def depth(self) -> int:
        """The deepest BFS level stored (the initial state is depth 0)."""
        return len(self.level_start) - 2

    def depth_of(self, node: int) -> int:
        return int(np.searchsorted(self.level_start, node, side="right")) - 1

    def state(self, node: int) -> dict[str, Any]:
        """Decoded values of one state (counters at ω read as their cap)."""
        return self.layout.state(int(self.keys[node]))

    def states(self, nodes: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Decoded values of many states (all by default), one array per variable."""
        return self.layout.values(self.keys if nodes is None else self.keys[nodes])

    def path(self, node: int) -> list[tuple[int, int]]:
        """(state, class taken from it) from the initial state to ``node`` (exclusive)."""
        out: list[tuple[int, int]] = []
        while self.parent[node] >= 0:
            p = int(self.parent[node])
            out.append((p, int(self.parent_cls[node])))
            node = p
        return out[::-1]

    def trace(self, node: int) -> list[dict[str, Any]]:
        """The shortest input sequence (class representatives) from reset to ``node``. It
        replays through the interpreter to ``node`` (counters read ``min(value, cap)``) unless
        a state on the way has ``via_omega``: a count-down from ω is an over-approximation."""
        return [dict(self.ab.classes[c].inputs) for _n, c in self.path(node)]

    def index_of(self, keys: np.ndarray) -> np.ndarray:
        """State index of packed keys (-1 where not reached)."""
        if self._order is None:
            self._order = np.argsort(self.keys)
        sk = self.keys[self._order]
        pos = np.minimum(np.searchsorted(sk, keys), len(sk) - 1)
        return np.where(sk[pos] == keys, self._order[pos], -1)


def property_exprs(spec: Spec) -> list[tuple[str, Expr]]:
    """(id, expr) of every property expression, triggers as ``id/trigger`` (pss-check's order)."""
    out: list[tuple[str, Expr]] = []
    for p in spec.properties:
        out.append((p.id, p.expr))
        if p.trigger is not None:
            out.append((p.id + "/trigger", p.trigger))
    return out


def explore_packed(source: Spec | Abstraction | Any, max_states: int | None = None, max_depth: int | None = None,
                   caps: dict[str, int] | None = None, adaptive: bool = True, max_cap: int = MAX_CAP,
                   verbose: bool = False) -> PackedResult:
    """Every state reachable from reset (see the module doc).

    ``source``: a Spec (abstracted with its properties, as pss-check does), an Abstraction, or
    a model with ``ab`` and ``caps`` (``export_promela.build_model``). ``max_states``: stop after
    the first level that brings the count above it (explore's rule); ``max_depth``: expand
    levels 0 .. max_depth - 1 only. Both leave ``truncated`` set and the caps as given."""
    t0 = time.perf_counter()
    ab, caps0 = _source(source)
    spec = ab.spec
    caps = dict(caps if caps is not None else caps0 if caps0 is not None
                else saturation_caps(spec, [e for _i, e in property_exprs(spec)]))
    mono = monotone_counters(spec)
    rounds = 0
    while True:
        rounds += 1
        lay = layout_for(ab, caps)
        record = {j for j, v in enumerate(lay.names) if v in caps and v not in mono} if adaptive else set()
        res, inc = _search(ab, lay, max_states, max_depth, record, verbose)
        grow = _grow(res, inc, mono, max_cap) if adaptive and not res.truncated else []
        if not grow:
            break
        for v in grow:
            caps[v] *= 2
        if verbose:
            print(f"re-exploring with caps {caps}", flush=True)
    res.rounds = rounds
    res.seconds = time.perf_counter() - t0
    return res


def _source(source: Any) -> tuple[Abstraction, dict[str, int] | None]:
    if isinstance(source, Abstraction):
        return source, None
    if isinstance(source, Spec):
        return abstract(source, [e for _i, e in property_exprs(source)]), None
    return source.ab, dict(source.caps)


def _grow(res: PackedResult, inc: dict[int, tuple[np.ndarray, np.ndarray]], mono: set[str],
          max_cap: int) -> list[str]:
    """Counters to re-explore with a doubled cap (explore's rule); fills ``res.cycles``."""
    lay = res.layout
    grow = []
    for v, cap in lay.caps.items():
        j = lay.names.index(v)
        if v in mono or not (lay.raw_field(res.keys, j) == cap).any():
            continue
        src, dst = inc.get(j, (np.zeros(0, dtype=np.uint64), np.zeros(0, dtype=np.uint64)))
        cyc = find_cycle(src, dst)
        res.cycles[v] = cyc
        if not cyc and cap * 2 <= max_cap:
            grow.append(v)
    return grow


def _initial(lay: Layout, spec: Spec) -> np.ndarray:
    codes = {}
    for j, var in enumerate(spec.variables):
        raw = np.array([var.init])
        c = int(lay.codes_of(j, raw)[0]) if lay.kinds[j] != "value" else 0  # a value domain starts with init
        if c < 0:
            raise OverflowError(f"initial value of {var.name} outside its codes")
        codes[var.name] = np.array([c])
    return lay.pack(codes)


@dataclass
class _Levels:
    """The growing per-state arrays of a search."""

    keys: list[np.ndarray]
    parent: list[np.ndarray]
    cls: list[np.ndarray]
    via: list[np.ndarray]
    starts: list[int]
    parent_dtype: type = np.int32   # int64 once the states pass 2^31
    n: int = 1
    n_transitions: int = 0


def _search(ab: Abstraction, lay: Layout, max_states: int | None, max_depth: int | None, record: set[int],
            verbose: bool) -> tuple[PackedResult, dict[int, tuple[np.ndarray, np.ndarray]]]:
    spec = ab.spec
    eng = SigmaEngine(ab, [], set())
    plan = plan_leaves(spec, lay, eng.leaves)
    groups = GroupTable(eng, lay, plan)
    stepper = Stepper(spec, lay, plan, groups, SigmaIndex(eng, lay), record)
    seen = KeySet(lay.bits)
    init = _initial(lay, spec)
    seen.add(seen.mix(init))
    lv = _Levels([init], [np.full(1, -1, dtype=np.int32)], [np.full(1, -1, dtype=np.int32)],
                 [np.zeros(1, dtype=bool)], [0, 1])
    inc: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
    tm = {"sigma": 0.0, "successors": 0.0, "dedup": 0.0}
    frontier, depth, truncated = init, 0, False
    while len(frontier):
        if max_depth is not None and depth >= max_depth:
            truncated = True
            break
        new = _expand(stepper, seen, lay, frontier, lv.starts[-2], lv, inc, tm)
        if not len(new):
            break
        depth += 1
        lv.starts.append(lv.n)
        frontier = new
        if verbose:
            print(f"depth {depth}: +{len(new)} states, {lv.n} total, {lv.n_transitions} transitions, "
                  f"{stepper.sigmas.n_sigmas} sigmas, {groups.n_groups} groups", flush=True)
        if lv.n >= 2**31 - 1:
            lv.parent_dtype = np.int64
        if max_states is not None and lv.n > max_states:
            truncated = True
            break
    del seen  # the visited set is not needed any more: free it before the arrays are joined
    res = PackedResult(ab, lay, np.concatenate(lv.keys), np.concatenate(lv.parent), np.concatenate(lv.cls),
                       np.concatenate(lv.via), np.asarray(lv.starts, dtype=np.int64), lv.n_transitions, truncated,
                       dict(lay.caps), stepper.sigmas.n_sigmas, groups.n_groups, timings=tm)
    edges = {j: (np.concatenate([a for a, _b in xs]), np.concatenate([b for _a, b in xs])) for j, xs in inc.items()}
    return res, edges


def _expand(stepper: Stepper, seen: KeySet, lay: Layout, frontier: np.ndarray, first: int, lv: _Levels,
            inc: dict[int, list[tuple[np.ndarray, np.ndarray]]], tm: dict[str, float]) -> np.ndarray:
    """Expand one level (``frontier``: its keys; state ``first`` is its first); returns the new states."""
    t = time.perf_counter()
    prep = stepper.prepare(frontier)
    count = prep.count
    tm["sigma"] += time.perf_counter() - t
    cum = np.cumsum(count)
    cuts = np.searchsorted(cum, np.arange(TRANSITIONS_PER_BATCH, int(cum[-1]), TRANSITIONS_PER_BATCH), side="left")
    bounds = [0, *sorted(set(int(c) + 1 for c in cuts)), len(frontier)]
    new: list[np.ndarray] = []
    cls_dtype = np.int16 if stepper.groups.eng.K < 2**15 else np.int32
    for a, b in itertools.pairwise(bounds):
        if a >= b:
            continue
        t = time.perf_counter()
        succ = stepper.successors(frontier[a:b], prep.part(a, b))
        tm["successors"] += time.perf_counter() - t
        t = time.perf_counter()
        lv.n_transitions += len(succ.keys)
        uh, pos = seen.distinct(succ.keys)
        fresh = np.flatnonzero(seen.add(uh))
        uh, pos = uh[fresh], pos[fresh]
        uk = seen.unmix(uh)
        tm["dedup"] += time.perf_counter() - t
        bi, grp, extra = succ.origin(pos)
        lv.keys.append(uk)
        lv.parent.append((first + a + bi).astype(lv.parent_dtype))
        lv.cls.append(stepper.groups.cls[grp].astype(cls_dtype))
        lv.via.append(extra)
        lv.n += len(uk)
        new.append(uk)
        for j, (s, d) in succ.inc_omega.items():
            inc.setdefault(j, []).append((s, d))
    return np.concatenate(new) if new else np.zeros(0, dtype=np.uint64)
