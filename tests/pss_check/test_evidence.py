"""The evidence protocol (pss_check.evidence) and its sources (pss_check.sources): the fusion rule
on fake sources (every branch, who decided, laziness), and the real sources on two small specs,
with the budgeted search complete and stopped after 3 states: each source's answers agree with the
whole exact graph's, the fused verdicts do not depend on the budget, and some answers come only
from the compositional product."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from pss_check import limits
from pss_check.compose import compositional
from pss_check.engine.abstract import abstract
from pss_check.engine.exact import ExactGraph
from pss_check.engine.explore import explore
from pss_check.evidence import (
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
from pss_check.sources import (
    COMPOSITIONAL,
    CONE,
    EXACT,
    GRAPH,
    CachedSource,
    CounterBound,
    CounterPattern,
    ExactSource,
    GraphSource,
    Sources,
    sources_for,
)
from pss_spec import load

from .test_reach import DEAD, TINY

Q = ModeQuery(0, "z1")


@dataclass
class Fake:
    name: str
    w: Witness | None = None
    p: Proof | None = None
    n: Note | None = None
    calls: list[str] = field(default_factory=list)

    def witness(self, query: Query) -> Witness | None:
        self.calls.append("witness")
        return self.w

    def excludes(self, query: Query) -> Proof | None:
        self.calls.append("excludes")
        return self.p

    def why_not(self, query: Query) -> Note | None:
        self.calls.append("why_not")
        return self.n


def test_fake_and_real_sources_are_sources(dead_spec: Any) -> None:
    assert isinstance(Fake("a"), EvidenceSource)
    _g, _ab, src = _sources(dead_spec, 3)
    for s in (src.graph, src.compositional, src.cone, src.exact):
        assert isinstance(s, EvidenceSource) and isinstance(s, CachedSource)


def test_first_witness_decides_and_later_sources_are_not_asked() -> None:
    a = Fake("a", n=Note("budget"))
    b = Fake("b", w=Witness((1, 2), "trace"), p=Proof("also a proof"))
    c = Fake("c", p=Proof())
    d = decide(Q, [a, None, b, c])
    assert (d.outcome, d.decided_by, d.known) == ("witnessed", "b", True)
    assert d.witness == Witness((1, 2), "trace") and d.proof is None
    assert d.notes == (("a", Note("budget")),)
    assert b.calls == ["witness"]  # its witness decided: not asked for a proof
    assert c.calls == []           # lazy: after the deciding source nothing is asked


def test_an_exclusion_decides_when_no_earlier_source_witnesses() -> None:
    a = Fake("a")
    b = Fake("b", p=Proof(CounterBound(3)))
    c = Fake("c", w=Witness((0,)))
    d = decide(Q, [a, b, c])
    assert (d.outcome, d.decided_by) == ("excluded", "b")
    assert d.proof == Proof(CounterBound(3)) and d.witness is None
    assert d.notes == ()  # a said nothing
    assert a.calls == ["witness", "excludes", "why_not"] and b.calls == ["witness", "excludes"] and c.calls == []


def test_order_decides_who_speaks() -> None:
    first_proves = decide(Q, [Fake("p", p=Proof()), Fake("w", w=Witness())])
    first_witnesses = decide(Q, [Fake("w", w=Witness()), Fake("p", p=Proof())])
    assert (first_proves.outcome, first_proves.decided_by) == ("excluded", "p")
    assert (first_witnesses.outcome, first_witnesses.decided_by) == ("witnessed", "w")


def test_unknown_keeps_every_note_in_order() -> None:
    d = decide(Q, [Fake("a", n=Note("one", 1)), Fake("b"), Fake("c", n=Note("three"))])
    assert (d.outcome, d.decided_by, d.known, d.witness, d.proof) == ("unknown", None, False, None, None)
    assert [s for s, _n in d.notes] == ["a", "c"]
    assert d.note_of("a") == Note("one", 1) and d.note_of("b") is None
    assert d.why("default") == "one" and decide(Q, [Fake("b")]).why("default") == "default"
    assert decide(Q, []) == Decision(Q, "unknown")


def test_queries_are_values() -> None:
    spec = load(TINY)
    p = spec.properties[0]
    assert PropertyQuery(p) == PropertyQuery(p) and hash(PropertyQuery(p)) == hash(PropertyQuery(p))
    assert PropertyQuery(p).label == f"property {p.id}" and PropertyQuery(p).pid == p.id
    assert StmtQuery(3, "R2/branch0").label == "R2/branch0" and CounterQuery("c").label == "counter c"
    assert {ModeQuery(1, "z2"), ModeQuery(1, "z2")} == {ModeQuery(1, "z2")}


# ---- the real sources ------------------------------------------------------------------------------
def _sources(spec: Any, max_states: int) -> tuple[Any, Any, Sources]:
    """What run_check builds: the abstraction, the budgeted search, the compositional product where
    it is truncated, and the whole exact graph (always, to compare with)."""
    props = [e for p in spec.properties for e in ((p.expr, p.trigger) if p.trigger is not None else (p.expr,))]
    ab = abstract(spec, props, limits.TIMEOUT_MS)
    eprops: list[tuple[str, Any]] = []
    for p in spec.properties:
        eprops.append((p.id, p.expr))
        if p.trigger is not None:
            eprops.append((p.id + "/trigger", p.trigger))
    g = explore(ab, eprops, max_states=max_states)
    comp = compositional(ab, eprops, g.caps) if g.truncated else None
    return g, ab, sources_for(g, ab, comp, ExactGraph(ab), max_states)


def _queries(g: Any) -> list[Query]:
    spec = g.spec
    return ([StmtQuery(sid, label) for sid, (_s, label) in enumerate(g.stmts)]
            + [ModeQuery(i, m) for i, m in enumerate(spec.modes)]
            + [CounterQuery(v.name) for v in spec.variables if v.kind == "counter"]
            + [PropertyQuery(p) for p in spec.properties] + [ReturnQuery()])


def _answer(src: EvidenceSource, q: Query) -> str:
    return "witnessed" if src.witness(q) is not None else "excluded" if src.excludes(q) is not None else "unknown"


@pytest.fixture(scope="module")
def dead_spec(tmp_path_factory: pytest.TempPathFactory) -> Any:
    p: Path = tmp_path_factory.mktemp("evidence") / "dead.yaml"
    p.write_text(DEAD)
    return load(p)


@pytest.fixture(scope="module", params=["dead", "tiny"])
def runs(request: pytest.FixtureRequest, dead_spec: Any) -> dict[int, tuple[Any, Any, Sources]]:
    spec = dead_spec if request.param == "dead" else load(TINY)
    return {m: _sources(spec, m) for m in (3, limits.RUN_CHECK_MAX_STATES)}


def test_complete_search_agrees_with_the_whole_exact_graph(runs: dict[int, tuple[Any, Any, Sources]]) -> None:
    g, _ab, src = runs[limits.RUN_CHECK_MAX_STATES]
    assert not g.truncated and src.compositional is None and src.cone is None
    assert src.exact is not None
    for q in _queries(g):
        if isinstance(q, (CounterQuery, ReturnQuery)):
            continue  # the exact source does not answer these
        got = _answer(src.graph, q)
        assert got != "unknown", q  # a complete search decides everything it is asked
        assert got == _answer(src.exact, q), q
    assert src.exact.exact.decided  # it recorded what it decided, by the queries' labels
    assert all(isinstance(x, str) for x in src.exact.exact.decided)


def test_fused_verdicts_do_not_depend_on_the_budget(runs: dict[int, tuple[Any, Any, Sources]]) -> None:
    g3, _ab, small = runs[3]
    gc, _ab2, full = runs[limits.RUN_CHECK_MAX_STATES]
    assert g3.truncated and small.compositional is not None and small.cone is not None
    truncated_src = Sources(small.graph, small.compositional, small.cone, None)  # no exact fallback
    deciders = set()
    for q3, qc in zip(_queries(g3), _queries(gc), strict=True):
        d3, dc = truncated_src.decide(q3), full.decide(qc)
        assert dc.known and dc.decided_by == GRAPH, qc
        if d3.known:
            assert d3.outcome == dc.outcome, q3
            deciders.add(d3.decided_by)
        if d3.decided_by in (CONE, COMPOSITIONAL) and isinstance(q3, (StmtQuery, ModeQuery, ReturnQuery)):
            # asked after the search: only where the search did not decide
            assert small.graph.witness(q3) is None and small.graph.excludes(q3) is None, q3
    assert COMPOSITIONAL in deciders and CONE in deciders


def test_only_the_compositional_product_excludes(dead_spec: Any) -> None:
    """The dead spec with 3 states: R2's decrement branch and mode z3 are excluded by the
    compositional product alone (the search is truncated, the cones do not prove them dead first),
    and the return to z1 from every state is proved by the calming class, which no other source
    can prove (the exact graph does not answer it, the cones only witness traps)."""
    g, _ab, src = _sources(dead_spec, 3)
    sid = next(i for i, (_s, label) in enumerate(g.stmts) if label == "R2/else/branch0")
    for q in (StmtQuery(sid, "R2/else/branch0"), ModeQuery(dead_spec.modes.index("z3"), "z3"), ReturnQuery()):
        assert src.graph.witness(q) is None and src.graph.excludes(q) is None
        d = src.decide(q)
        assert (d.outcome, d.decided_by) == ("excluded", COMPOSITIONAL), q
    assert src.cone is not None and src.cone.excludes(ReturnQuery()) is None
    assert src.exact is not None and _answer(src.exact, ReturnQuery()) == "unknown"
    calm = src.decide(ReturnQuery()).proof
    assert calm is not None and isinstance(calm.data, int) and calm.data >= 0


def test_a_deeper_statement_is_witnessed_on_a_cone_and_replays(dead_spec: Any) -> None:
    """R3 first runs on tick N + 1 = 4: deeper than 3 states, found on a cone, replayed from reset."""
    from pss_check.reach import run_classes
    g, ab, src = _sources(dead_spec, 3)
    sid = next(i for i, (_s, label) in enumerate(g.stmts) if label == "R3/branch0")
    d = src.decide(StmtQuery(sid, "R3/branch0"))
    assert (d.outcome, d.decided_by) == ("witnessed", CONE)
    assert d.witness is not None and len(d.witness.classes) == 4
    res = run_classes(ab, list(d.witness.classes))
    assert bool(res.ran[0, sid])


def test_counter_pattern_and_property_verdicts_on_tiny() -> None:
    g, _ab, src = _sources(load(TINY), 3)
    d = src.decide(CounterQuery("c"))
    assert (d.outcome, d.decided_by) == ("witnessed", COMPOSITIONAL)  # the component graph speaks first
    assert d.witness is not None
    pat = d.witness.data
    assert isinstance(pat, CounterPattern) and pat.source == "component" and pat.values[-1] == 200
    assert d.witness.classes == tuple(pat.prefix + pat.cycle)
    verdicts = {p.id: src.decide(PropertyQuery(p)) for p in g.spec.properties}
    assert verdicts["cut"].decided_by == COMPOSITIONAL and verdicts["cut"].proof is not None
    assert verdicts["cut"].proof.data.verdict == "proved"
    back = verdicts["back"]
    assert back.decided_by == CONE and back.witness is not None and back.witness.data.replayed
    lr = verdicts["latch_reach"]
    assert lr.decided_by == EXACT and lr.witness is not None and lr.witness.data.verdict == "reachable"
    assert src.exact is not None and src.exact.exact.decided == ["property latch_reach"]
    # the search's own note is the base of an unknown verdict's detail
    assert lr.note_of(GRAPH) is not None and lr.note_of(GRAPH).data.verdict == "unknown"


def test_exact_source_abstains_without_a_graph() -> None:
    spec = load(TINY)
    props = [e for p in spec.properties for e in ((p.expr, p.trigger) if p.trigger is not None else (p.expr,))]
    ab = abstract(spec, props, limits.TIMEOUT_MS)
    ex = ExactSource(ExactGraph(ab, max_states=1))  # the whole graph does not fit: decides nothing
    p = spec.properties[0]
    assert ex.witness(PropertyQuery(p)) is None and ex.excludes(PropertyQuery(p)) is None
    n = ex.why_not(PropertyQuery(p))
    assert n is not None and n.text.startswith(f"{EXACT}: the whole graph has more than")
    assert ex.witness(ModeQuery(0, "z1")) is None and ex.why_not(ModeQuery(0, "z1")) is None
    assert ex.exact.decided == []


def test_graph_source_counter_bound_on_dead(dead_spec: Any) -> None:
    _g, _ab, src = _sources(dead_spec, limits.RUN_CHECK_MAX_STATES)
    assert isinstance(src.graph, GraphSource)
    d = src.decide(CounterQuery("k"))
    assert (d.outcome, d.decided_by) == ("excluded", GRAPH)
    assert d.proof is not None and d.proof.data == CounterBound(3)


def test_registry_matches_the_only_choices() -> None:
    """Every analysis of the registry is a choice of --only and the other way round, once each; each
    module of pss_check.analyses (but the base) registers exactly one."""
    import pkgutil

    from pss_check import analyses
    names = [a.name for a in analyses.REGISTRY]
    assert sorted(names) == sorted(analyses.ANALYSES) and len(set(names)) == len(names)
    modules = {m.name for m in pkgutil.iter_modules(analyses.__path__)} - {"base"}
    registered = {a.run.__module__.rsplit(".", 1)[1] for a in analyses.REGISTRY}
    assert registered == modules


def test_run_check_with_only_one_analysis_times_them_all(dead_spec: Any) -> None:
    """--only dead: only its findings (and the driver's), every analysis timed (the JSON keys)."""
    from pss_check import analyses
    from pss_check.check import run_check
    r = run_check(dead_spec, only=("dead",))
    assert {f.code for f in r.findings} == {"dead-code"}
    assert {a.name for a in analyses.REGISTRY} <= set(r.timings)
    assert r.verdicts == []
