"""The exact fallback (``pss_check.engine.exact`` on ``pss_check.engine``): on the whole graph it gives explore's
verdicts and shortest lengths, its counterexamples replay through the reference interpreter, it
withholds proofs where the saturation is unsound, and run_check uses it only for what the
budgeted fast path left unknown (issue 11 §2)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from pss_check import cli, limits
from pss_check.check import run_check
from pss_check.engine import exact
from pss_check.engine.abstract import Abstraction, abstract
from pss_check.engine.exact import ExactGraph, decide_mode, decide_property, decide_stmt, state_budget
from pss_check.engine.explore import Graph, explore
from pss_check.engine.monitor import response_product
from pss_check.engine.packed import property_exprs
from pss_check.props import Verdict, check_property
from pss_spec import DEFAULT_SPEC, load
from pss_spec.interp import Interpreter
from pss_spec.model import Property, Spec

from .test_packed import _HEAD, LEAVES, SPECS

#: LEAVES with responses whose trigger depends on the inputs within one class group (several
#: (trigger, expr) combinations per group), one of them within 0 ticks
RESPONSES = LEAVES.replace("name: leaves", "name: responses").replace('''properties:
  - id: cut''', '''properties:
  - id: fast_latches
    kind: response
    trigger: v >= 12 m/s
    expr: mode == z3
    within: 3 ticks
  - id: cut_now
    kind: response
    trigger: v >= 12 m/s
    expr: mode == z2
    within: 0 ticks
  - id: slow_then_cut
    kind: response
    trigger: mode == z3
    expr: mode == z2 or v < v_lim
    within: 2 ticks
    assume: valid_inputs  # the whole-graph monitor proves responses only under it
  - id: never_d4
    kind: reachable
    expr: d >= 4 tick
  - id: cut''')
#: a threshold the saturation bound does not see (c >= 10 with the cap at 7): explore reports
#: omega_unsound, and no proof may rest on the saturated graph
UNSOUND = _HEAD.replace("NAME", "unsound").replace('''    expr: mode == z2 implies throttle == 0
''', '''    expr: mode == z2 implies throttle == 0
  - id: no_latch
    kind: invariant
    expr: not latch
''') + '''variables:
  c: {type: counter, description: up and down}
  latch: {type: flag, description: l}
rules:
  - id: R1
    description: count up while fast, down otherwise
    when: u1
    do: [{set: {c: c + 1 tick}}]
    else:
      - if: c > 0
        then: [{set: {c: c - 1 tick}}]
  - id: R2
    description: late latch
    when: c - 3 * N > 0
    do: [{set: {latch: true}}, {apply: y3}]
'''


def _ab(spec: Spec) -> Abstraction:
    return abstract(spec, [e for _i, e in property_exprs(spec)])


@pytest.fixture(scope="module")
def graphs() -> dict[str, tuple[Spec, Abstraction, Graph, ExactGraph]]:
    out = {}
    for name, spec in [("tiny", load(SPECS["tiny"])), ("pss_paper", load(SPECS["pss_paper"])),
                       ("responses", load(RESPONSES)), ("unsound", load(UNSOUND))]:
        ab = _ab(spec)
        out[name] = (spec, ab, explore(ab, property_exprs(spec)), ExactGraph(ab))
    return out


def _interp_replay(spec: Spec, p: Property, v: Verdict) -> list[tuple[bool, bool]]:
    """(expr, trigger) after each tick of the verdict's trace, run from reset through the
    reference interpreter, which must reach the trace's states and outputs."""
    it = Interpreter(spec)
    out = []
    for t in v.trace:
        o = it.step(t.inputs)
        assert o == t.outputs and it.snapshot() == t.after
        out.append((bool(it.eval(p.expr)), bool(it.eval(p.trigger)) if p.trigger is not None else False))
    return out


def _violated_at_end(p: Property, vals: list[tuple[bool, bool]]) -> bool:
    ex = [e for e, _t in vals]
    if p.kind == "invariant":
        return all(ex[:-1]) and not ex[-1]
    if p.kind == "reachable":
        return ex[-1] and not any(ex[:-1])
    assert p.within is not None
    n = len(vals)
    bad = [i for i in range(n) if vals[i][1] and i + p.within < n and not any(ex[i:i + p.within + 1])]
    return bool(bad) and bad[0] + p.within == n - 1


@pytest.mark.parametrize("name", ["tiny", "pss_paper", "responses"])
def test_exact_verdicts_are_explores(graphs: dict[str, Any], name: str) -> None:
    """On a graph explore covers without a budget: the same verdict and the same shortest length
    for every property (invariants and reachables by the scan, responses by the product)."""
    spec, ab, g, ex = graphs[name]
    assert not g.truncated
    for p in spec.properties:
        ref, got = check_property(g, ab, p), decide_property(ex, p)
        if got is None and p.kind == "response" and not p.assumes_valid_inputs and ref.verdict == "proved":
            continue  # the whole-graph monitor has no fail-safe ticks: it proves only under the assumption
        assert got is not None, p.id
        assert (got.verdict, len(got.trace)) == (ref.verdict, len(ref.trace)), p.id
        assert "exact" in got.tags
    assert ex.res is not None and (ex.res.n_states, ex.res.n_transitions) == (g.n_states, g.n_edges)


@pytest.mark.parametrize("name", ["tiny", "pss_paper", "responses"])
def test_counterexamples_replay_through_the_interpreter(graphs: dict[str, Any], name: str) -> None:
    spec, _ab, _g, ex = graphs[name]
    replayed = 0
    for p in spec.properties:
        v = decide_property(ex, p)
        if v is None and p.kind == "response" and not p.assumes_valid_inputs:
            continue  # proved by the fast path; see test_exact_verdicts_are_explores
        assert v is not None
        if v.verdict in ("refuted", "reachable"):
            assert v.replayed and _violated_at_end(p, _interp_replay(spec, p, v)), p.id
            replayed += 1
    assert replayed >= 1


def test_responses_cover_both_monitor_paths(graphs: dict[str, Any]) -> None:
    """Groups with several (trigger, expr) combinations, and a response within 0 ticks."""
    spec, ab, _g, ex = graphs["responses"]
    ex.graph()
    got = {p.id: decide_property(ex, p) for p in spec.properties}
    assert {k: v.verdict for k, v in got.items() if v is not None} == {
        "fast_latches": "refuted", "cut_now": "refuted", "slow_then_cut": "proved", "never_d4": "reachable",
        "cut": "proved"}
    p = next(p for p in spec.properties if p.id == "fast_latches")
    assert p.trigger is not None and p.within is not None
    assert ex.res is not None
    m = response_product(ab, ex.res.caps, p.trigger, p.expr, p.within, max_states=3)
    assert m.verdict == "truncated" and m.n_states > 3


@pytest.mark.parametrize("name", ["pss_paper", "responses"])
def test_modes_and_statements_are_explores(graphs: dict[str, Any], name: str) -> None:
    spec, _ab, g, ex = graphs[name]
    for m in range(len(spec.states)):
        got = decide_mode(ex, m)
        assert got is not None and (got[0] == "entered") == bool(g.modes_seen[m])
        if got[0] == "entered":  # the shortest: explore's first edge of that mode
            e = g.mode == m
            assert len(got[1]) == int(g.depth[g.src[e]].min()) + 1
    for sid in range(len(g.stmts)):
        got = decide_stmt(ex, sid)
        assert got is not None and (got[0] == "live") == (g.stmt_node[sid] >= 0), sid


def test_no_proof_on_an_unsound_saturation(graphs: dict[str, Any]) -> None:
    spec, _ab, g, ex = graphs["unsound"]
    ex.graph()
    assert ex.unsound == g.omega_unsound == ["c"]
    # both hold on the saturated graph (c stays at ω = 7 < 10); no_latch is really violated after
    # 10 fast ticks: the graph proves nothing
    assert [decide_property(ex, p) for p in spec.properties] == [None, None]
    it = Interpreter(spec)
    for _tick in range(10):
        it.step({"v": 6.0, "throttle": 0.0})
    assert it.snapshot()["latch"]


def test_run_check_decides_what_the_budget_left_unknown() -> None:
    """tiny within 3 states: latch_reach is found on the whole exact graph (5 ticks), the report
    says which source decided; the other verdicts, and those of a run without a budget, agree."""
    spec = load(SPECS["tiny"])
    full = run_check(spec)
    r = run_check(spec, max_states=3)
    assert not r.unknown and not full.unknown
    assert [(v.verdict, len(v.trace)) for v in r.verdicts] == [(v.verdict, len(v.trace)) for v in full.verdicts]
    v = next(v for v in r.verdicts if v.prop.id == "latch_reach")
    assert "exact" in v.tags and "exact graph (packed engine)" in v.detail
    note = [f for f in r.findings if f.code == "exact"]
    assert len(note) == 1 and note[0].data == {"decided": ["property latch_reach"], "complete": True}
    assert r.stats["exact"]["states"] == 12 and "exact" in r.timings
    assert not any(f.code == "exact" for f in full.findings) and "exact" not in full.stats


def test_memory_guard_leaves_it_unknown(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(exact, "_available_bytes", lambda: 1000)
    assert state_budget() == 1000 * limits.EXACT_MEMORY_FRACTION // limits.EXACT_BYTES_PER_STATE
    r = run_check(load(SPECS["tiny"]), max_states=3)
    v = next(v for v in r.verdicts if v.prop.id == "latch_reach")
    assert r.unknown and v.verdict == "unknown" and "more than 11 states" in v.detail
    note = next(f for f in r.findings if f.code == "exact")
    assert "not used" in note.message and note.data["complete"] is False
    monkeypatch.setattr(exact, "_available_bytes", lambda: 10)
    assert state_budget() == 0
    assert "not enough memory" in run_check(load(SPECS["tiny"]), max_states=3).verdicts[1].detail


def test_the_budget_is_a_limit() -> None:
    assert state_budget(max_states=7) == 7 or state_budget(max_states=7) < 7
    assert state_budget(max_bytes=64 * limits.EXACT_BYTES_PER_STATE) <= 64
    ex = ExactGraph(_ab(load(SPECS["tiny"])), max_states=5)
    assert ex.graph() is None and "more than 5 states" in ex.reason


#: the issue's case: the boost released two ticks later (R5), the property still bounds it by
#: T_boost + 1 = 11; the fast path leaves boost_bounded unknown (its exact search reaches depth
#: 24, the violation needs 22 stall ticks and 12 boost ticks)
LONGER_BOOST = ("when: boot_step > T_boost or u3", "when: boot_step > T_boost + 2 tick or u3")


@pytest.mark.slow
def test_a_longer_boost_is_refuted_by_the_default_check(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = DEFAULT_SPEC.read_text()
    assert text.count(LONGER_BOOST[0]) == 1
    path = tmp_path / "pss_long_boost.yaml"
    path.write_text(text.replace(*LONGER_BOOST))
    assert cli.main([str(path), "--format", "json", "--no-baseline"]) == 1
    doc = json.loads(capsys.readouterr().out)
    props = {p["id"]: p for p in doc["properties"]}
    assert [k for k, p in props.items() if p["verdict"] == "unknown"] == []
    b = props["boost_bounded"]
    assert b["verdict"] == "refuted" and len(b["trace"]) == 33 and "exact" in b["tags"] and b["replayed"]
    note = next(f for f in doc["findings"] if f["code"] == "exact")
    assert note["data"] == {"decided": ["property boost_bounded"], "complete": True}
    spec = load(path)
    p = next(p for p in spec.properties if p.id == "boost_bounded")
    it = Interpreter(spec)
    held = []
    for t in b["trace"]:
        it.step(t["inputs"])
        assert it.snapshot() == t["state_after"]
        held.append(bool(it.eval(p.expr)))
    assert all(held[:-1]) and not held[-1] and it.snapshot()["boot_step"] == 12
