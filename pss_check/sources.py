"""The sources of evidence (:class:`pss_check.evidence.EvidenceSource`) the analyses decide with.

* :class:`GraphSource` — the budgeted breadth-first search (:mod:`pss_check.engine.explore`): what it
  reached is real (shortest); where it is complete (not truncated), what it did not reach never
  happens.
* :class:`CompositionalSource` — the product of the components' state-predicate valuations
  (:mod:`pss_check.compose`): a sound over-approximation (dead statements, modes never entered,
  invariants and unreachable properties on every product sigma), the component graphs (counters
  bounded or growing on a replayed pattern), the trap states of the component graphs (projected
  onto real explored states) and the calming class (return to the default state).
* :class:`ConeSource` — upstream-closed cones explored jointly (:mod:`pss_check.reach`) and the
  response cones of :func:`pss_check.compose.response_check`: witnesses replayed from reset,
  proofs from the exact projection.
* :class:`ExactSource` — the whole graph explored by the packed engine (:mod:`pss_check.engine.exact`),
  lazily, within its budget; what it decides is recorded (``ExactGraph.decided``) for the
  report's ``note[exact]``.

Each source computes its answer to a query once (:class:`CachedSource`); ``witness``, ``excludes``
and ``why_not`` read that one judgement.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import limits
from .compose import Compositional, response_check
from .engine.abstract import Abstraction
from .engine.exact import SOURCE, ExactGraph, decide_counter, decide_mode, decide_property, decide_stmt
from .engine.explore import Graph
from .evidence import (
    CounterQuery,
    Decision,
    EvidenceSource,
    ModeQuery,
    Note,
    Proof,
    PropertyQuery,
    Query,
    ReturnQuery,
    StmtQuery,
    Witness,
    decide,
)
from .props import Verdict, check_property
from .reach import (
    calming_class,
    component_traps,
    counter_cone,
    cycle_of,
    exact_ok,
    grows,
    mode_by_cone,
    shield_replay_counter,
    stmt_by_cone,
    trap_path_by_cone,
)

__all__ = ["COMPOSITIONAL", "CONE", "EXACT", "GRAPH", "CachedSource", "CompositionalSource", "ConeSource",
           "CounterBound", "CounterPattern", "ExactSource", "GraphSource", "Sources", "Traps", "sources_for"]

#: the sources' names (``Decision.decided_by``)
GRAPH = "exact search"
COMPOSITIONAL = "compositional"
CONE = "cone"
EXACT = SOURCE

_Judgement = tuple[Witness | None, Proof | None, Note | None]
_NONE: _Judgement = (None, None, None)


@dataclass(frozen=True)
class CounterPattern:
    """A counter's growth: ``prefix`` classes from reset, then ``cycle`` repeated; ``values`` the
    counter after each tick of the generated-Shield replay; ``source`` the graph it was found on
    (``exact``, ``component`` or ``cone``)."""

    source: str
    prefix: list[int]
    cycle: list[int]
    values: list[int]


@dataclass(frozen=True)
class CounterBound:
    """An upper bound of a counter, and why (``""``: the largest value its graph holds)."""

    bound: int
    reason: str = ""


@dataclass(frozen=True)
class Traps:
    """States from which the default state never returns: explored nodes of the budgeted search
    (``nodes``), or classes from reset reaching one (``trap_path``, found on a cone, with ``reason``)."""

    nodes: list[int] = field(default_factory=list)
    trap_path: list[int] = field(default_factory=list)
    reason: str = ""


class CachedSource:
    """A source that computes one judgement per query — ``(witness, proof, note)``, at most one of
    the first two — and answers ``witness``, ``excludes`` and ``why_not`` from it (the
    :class:`pss_check.evidence.EvidenceSource` protocol); subclasses implement :meth:`judge`."""

    name: str

    def __init__(self) -> None:
        self._memo: dict[Query, _Judgement] = {}

    def judge(self, query: Query) -> _Judgement:
        raise NotImplementedError(f"{type(self).__name__}.judge")

    def _get(self, query: Query) -> _Judgement:
        if query not in self._memo:
            self._memo[query] = self.judge(query)
        return self._memo[query]

    def witness(self, query: Query) -> Witness | None:
        return self._get(query)[0]

    def excludes(self, query: Query) -> Proof | None:
        return self._get(query)[1]

    def why_not(self, query: Query) -> Note | None:
        return self._get(query)[2]


def _verdict_judgement(v: Verdict | None) -> _Judgement:
    """A property Verdict as a judgement: refuted / reachable a witness, proved / unreachable a proof."""
    if v is None:
        return _NONE
    if v.verdict in ("refuted", "reachable"):
        return Witness(data=v), None, None
    if v.verdict in ("proved", "unreachable"):
        return None, Proof(v), None
    return None, None, Note(v.detail, v)


def _counter_on(ab: Abstraction, cg: Graph, v: str, j: int, src: str) -> _Judgement:
    """Counter ``v`` (column ``j``) on one graph: bounded where the graph is complete and never
    saturates it (or, for the exact graph, saturates it without an incrementing cycle), growing
    where an incrementing cycle replays; a truncated graph only witnesses."""
    spec = ab.spec
    om = cg.omega_nodes.get(v, np.zeros(0, dtype=np.int64))
    if cg.truncated:
        prefix, cyc = cycle_of(cg, v) if len(om) else ([], [])
        if cyc:
            vals = shield_replay_counter(spec, ab, v, prefix, cyc)
            if grows(vals, len(prefix), len(cyc)):
                return Witness(tuple(prefix + cyc), CounterPattern(src, prefix, cyc, vals)), None, None
        return _NONE
    if not len(om):
        return None, Proof(CounterBound(int(max(cg.decode(v, int(c)) for c in np.unique(cg.codes[:, j]))))), None
    prefix, cyc = cycle_of(cg, v)
    cap = cg.caps[v]
    if not cyc:
        if src == "exact":  # complete graph: every run increments it at the cap finitely often
            return None, Proof(CounterBound(cap, f"reaches the cap {cap}, no cycle of ticks increments it there")), None
        return None, None, Note(f"reaches its cap {cap} without an incrementing cycle")
    vals = shield_replay_counter(spec, ab, v, prefix, cyc)
    if grows(vals, len(prefix), len(cyc)):
        return Witness(tuple(prefix + cyc), CounterPattern(src, prefix, cyc, vals)), None, None
    return None, None, Note("the incrementing cycle of the over-approximation does not replay")


class GraphSource(CachedSource):
    """The budgeted exact search: witnesses always, exclusions only where it is complete. Its
    witness data: a mode's first tick count, a counter's :class:`CounterPattern`, a property's
    Verdict, the trap states (:class:`Traps`); a statement's witness is the search's own record."""

    name = GRAPH

    def __init__(self, g: Graph, ab: Abstraction) -> None:
        super().__init__()
        self.g, self.ab = g, ab

    def judge(self, query: Query) -> _Judgement:
        g = self.g
        if isinstance(query, ModeQuery):
            if g.modes_seen[query.mode]:
                e = np.nonzero(g.mode == query.mode)[0]
                e0 = int(e[np.argmin(g.depth[g.src[e]])]) if len(e) else -1
                return Witness(data=int(g.depth[g.src[e0]]) + 1 if e0 >= 0 else 0), None, None
            return (None, Proof(), None) if not g.truncated else _NONE
        if isinstance(query, StmtQuery):
            if g.stmt_node[query.sid] >= 0:
                return Witness(), None, None
            return (None, Proof(), None) if not g.truncated else _NONE
        if isinstance(query, CounterQuery):
            return _counter_on(self.ab, g, query.counter, g.var_names.index(query.counter), "exact")
        if isinstance(query, PropertyQuery):
            return _verdict_judgement(check_property(g, self.ab, query.prop))
        if isinstance(query, ReturnQuery) and not g.truncated:
            bad = np.nonzero(~exact_ok(g))[0]
            return (Witness(data=Traps(bad.tolist())), None, None) if len(bad) else (None, Proof(-1), None)
        return _NONE


class CompositionalSource(CachedSource):
    """The compositional over-approximation and its component graphs (see the module doc)."""

    name = COMPOSITIONAL

    def __init__(self, comp: Compositional, g: Graph, ab: Abstraction,
                 max_classes: int = limits.LIVENESS_MAX_CLASSES) -> None:
        super().__init__()
        self.comp, self.g, self.ab, self.max_classes = comp, g, ab, max_classes

    def judge(self, query: Query) -> _Judgement:
        comp = self.comp
        if isinstance(query, ModeQuery):
            never = len(comp.mode_possible) and not comp.mode_possible[query.mode]
            return (None, Proof(), None) if never else _NONE
        if isinstance(query, StmtQuery):
            dead = len(comp.stmt_possible) and not comp.stmt_possible[query.sid]
            return (None, Proof(), None) if dead else _NONE
        if isinstance(query, CounterQuery):
            if comp.ctx is None:
                return _NONE
            v = query.counter
            return _counter_on(self.ab, comp.ctx.graphs[comp.ctx.comp_of[v]], v, self.g.var_names.index(v),
                               "component")
        if isinstance(query, PropertyQuery):
            return self._property(query)
        if isinstance(query, ReturnQuery):
            return self._return()
        return _NONE

    def _property(self, query: PropertyQuery) -> _Judgement:
        comp, ab, p = self.comp, self.ab, query.prop
        if comp.result.get(p.id) == "holds" and not self.g.omega_unsound and ab.complete:
            return None, Proof(Verdict(
                p, "proved" if p.kind == "invariant" else "unreachable",
                detail=f"compositional proof: holds on all {comp.product_sigmas} products of the "
                f"components' state-predicate valuations x all {len(ab.classes)} input classes "
                f"(components {comp.components}, {comp.component_states} states)", tags=["compositional"])), None
        if p.kind == "response":
            return None, None, Note("compositional: " + "; ".join(comp.response_log.get(p.id, [])))
        return _NONE

    def _return(self) -> _Judgement:
        """Return to the default state: the calming class proves it where no component state is a
        trap; a component trap state onto which an explored state projects witnesses a trap."""
        comp, g = self.comp, self.g
        if comp.ctx is None or not len(comp.default_rows):
            return _NONE
        ctx = comp.ctx
        traps = component_traps(comp)
        if not any(t.any() for t in traps):
            c = calming_class(self.ab, comp, self.max_classes)
            if c >= 0:
                return None, Proof(c), None
        ok = exact_ok(g)
        real: list[int] = []
        for ci, tr in enumerate(traps):
            if not tr.any():
                continue
            cg = ctx.graphs[ci]
            cols = [g.var_names.index(v) for v in ctx.comps[ci]]
            bad_keys = {tuple(r) for r in cg.codes[tr][:, cols].tolist()}
            cand = np.nonzero(~ok)[0]
            real += [int(n) for n, r in zip(cand.tolist(), g.codes[cand][:, cols].tolist(), strict=True)
                     if tuple(r) in bad_keys]
        if real:
            return Witness(data=Traps(sorted(set(real)))), None, None
        return None, None, Note(
            f"{int(ok.sum())} of the {g.n_states} explored states reach {g.spec.default_state} in the explored "
            "graph; " + ("a component has trap states, but no explored state projects onto one"
                         if any(t.any() for t in traps) else
                         f"no component state is a trap, and no calming input class among the first "
                         f"{self.max_classes}"))


class ConeSource(CachedSource):
    """Cones of components explored exactly: statements and modes witnessed (replayed) or
    excluded on them, counters bounded on their upstream-closed cone, responses decided on a
    response cone, trap states reached for real. ``seconds``: the response cones' time."""

    name = CONE

    def __init__(self, comp: Compositional, g: Graph, ab: Abstraction, max_states: int) -> None:
        super().__init__()
        self.comp, self.g, self.ab, self.max_states = comp, g, ab, max_states
        self.seconds = 0.0

    def judge(self, query: Query) -> _Judgement:
        comp, ab = self.comp, self.ab
        if isinstance(query, PropertyQuery):
            return self._response(query)
        if comp.ctx is None:
            return _NONE
        if isinstance(query, ModeQuery):
            wit = mode_by_cone(ab, comp, query.mode)
            return (Witness(tuple(wit)), None, None) if wit else _NONE
        if isinstance(query, StmtQuery):
            st, cls = stmt_by_cone(ab, comp, query.sid)
            return {"live": (Witness(tuple(cls)), None, None), "dead": (None, Proof(), None)}.get(st, _NONE)
        if isinstance(query, CounterQuery):
            return self._counter(query.counter)
        if isinstance(query, ReturnQuery):
            got = trap_path_by_cone(ab, comp)
            return (Witness(tuple(got[0]), Traps(trap_path=got[0], reason=got[1])), None, None) if got else _NONE
        return _NONE

    def _response(self, query: PropertyQuery) -> _Judgement:
        p = query.prop
        if p.kind != "response" or not self.ab.complete or self.g.omega_unsound:
            return _NONE
        t = time.perf_counter()
        v = response_check(self.ab, self.comp, p, self.g.caps, max_states=self.max_states)
        self.seconds += time.perf_counter() - t
        return _verdict_judgement(v)

    def _counter(self, v: str) -> _Judgement:
        ctx = self.comp.ctx
        assert ctx is not None
        if len(ctx.graphs[ctx.comp_of[v]].keys) > limits.COUNTER_CONE_MAX_COMPONENT:
            return _NONE
        cone = counter_cone(self.ab, self.comp, v)
        if cone is None:
            return _NONE
        j = self.g.var_names.index(v)
        if not len(cone.omega_nodes.get(v, [])):
            return None, Proof(CounterBound(int(max(cone.decode(v, int(c)) for c in np.unique(cone.codes[:, j]))))), \
                None
        prefix, cyc = cycle_of(cone, v)
        vals = shield_replay_counter(self.ab.spec, self.ab, v, prefix, cyc) if cyc else []
        if cyc and grows(vals, len(prefix), len(cyc)):
            return Witness(tuple(prefix + cyc), CounterPattern("cone", prefix, cyc, vals)), None, None
        return _NONE


class ExactSource(CachedSource):
    """The whole exact graph (:class:`pss_check.engine.exact.ExactGraph`, explored on the first query);
    what it decides is appended to ``exact.decided`` (the query's label)."""

    name = EXACT

    def __init__(self, exact: ExactGraph) -> None:
        super().__init__()
        self.exact = exact

    def judge(self, query: Query) -> _Judgement:
        out = self._judge(query)
        if out[0] is not None or out[1] is not None:
            self.exact.decided.append(query.label)
        return out

    def _judge(self, query: Query) -> _Judgement:
        ex = self.exact
        if isinstance(query, ModeQuery):
            got = decide_mode(ex, query.mode)
        elif isinstance(query, StmtQuery):
            got = decide_stmt(ex, query.sid)
        elif isinstance(query, CounterQuery):
            b = decide_counter(ex, query.counter)
            return (None, Proof(CounterBound(b[0], b[1])), None) if b is not None else _NONE
        elif isinstance(query, PropertyQuery):
            out = _verdict_judgement(decide_property(ex, query.prop))
            return out if out != _NONE else (None, None, Note(f"{SOURCE}: {self.undecided()}"))
        else:
            return _NONE
        if got is None:
            return _NONE
        return (Witness(tuple(got[1])), None, None) if got[0] in ("entered", "live") else (None, Proof(), None)

    def undecided(self) -> str:
        ex = self.exact
        if ex.reason:
            return ex.reason
        if ex.unsound:
            return f"no proof: the saturation of {', '.join(ex.unsound)} is unsound"
        return "undecided (the response monitor's product ran past the budget, or the counterexample does not replay)"



@dataclass
class Sources:
    """The sources of one run of :func:`pss_check.check.run_check`, in the order the analyses ask them."""

    graph: GraphSource
    compositional: CompositionalSource | None = None
    cone: ConeSource | None = None
    exact: ExactSource | None = None

    def order(self, query: Query) -> list[EvidenceSource | None]:
        """The sources for ``query``, in the order :func:`pss_check.evidence.decide` asks them:
        the budgeted search, the compositional product, the cones, the whole exact graph; except

        * a property: the response cone first (a proof, or a replayed counterexample that is a
          shortest one, since the cone's shortest violation is a lower bound; it is cheaper than
          the search's graph x monitor product), then the search, the product, the exact graph;
        * a counter: the component graph (complete; only present when the search is truncated)
          before the truncated search, so that its bound, or its replayed pattern, speaks first.
        """
        if isinstance(query, PropertyQuery):
            return [self.cone, self.graph, self.compositional, self.exact]
        if isinstance(query, CounterQuery):
            return [self.compositional, self.graph, self.cone, self.exact]
        return [self.graph, self.compositional, self.cone, self.exact]

    def decide(self, query: Query) -> Decision:
        """:func:`pss_check.evidence.decide` on these sources, in :meth:`order`."""
        return decide(query, self.order(query))

    @property
    def cone_seconds(self) -> float:
        return self.cone.seconds if self.cone is not None else 0.0


def sources_for(g: Graph, ab: Abstraction, comp: Compositional | None, exact: ExactGraph | None,
                max_states: int) -> Sources:
    """The sources of a run: the search ``g``, the compositional product and its cones where it was
    built (``comp``), the whole exact graph where it may be explored (``exact``)."""
    return Sources(GraphSource(g, ab),
                   CompositionalSource(comp, g, ab) if comp is not None else None,
                   ConeSource(comp, g, ab, max_states) if comp is not None else None,
                   ExactSource(exact) if exact is not None else None)
