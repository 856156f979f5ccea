"""The packed engine (``pss_check.engine``) explores explore's graph: the same states (decoded), at
the same depths, the same transition count and caps; its shortest traces replay through the
reference interpreter to the state they claim."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pss_check.engine import PackedResult, explore_packed, sigma_index
from pss_check.engine.explore import Graph, explore, monotone_counters
from pss_check.engine.keyset import KeySet, first_of_each
from pss_check.export_promela import TickModel, build_model, property_exprs
from pss_spec import load
from pss_spec.interp import Interpreter

ROOT = Path(__file__).resolve().parents[3]
SPECS = {"tiny": ROOT / "tests" / "pss_check" / "specs" / "tiny.yaml",
         **{n: ROOT / "pss_spec" / "specs" / f"{n}.yaml" for n in ("pss", "pss_fixed", "pss_paper")}}

_HEAD = '''pss: 1
name: NAME
version: "0.1"
description: packed-engine test spec
tick: 0.1 s
parameters:
  v_lim: {value: 5.0, unit: m/s, range: [0, 10], description: lim}
  N: {value: 3, unit: ticks, range: [0, 10], description: n}
inputs:
  v: {type: real, unit: m/s, range: [0, 20], description: v}
  throttle: {type: real, range: [0, 1], description: t}
commands: [throttle]
states:
  z1: {title: a, description: a}
  z2: {title: b, description: b}
  z3: {title: c, description: c}
default_state: z1
guards:
  u1: {expr: v >= v_lim, description: fast}
  u2: {expr: v >= 3 * v_lim, description: very fast}
outputs:
  y2: {state: z2, set: {throttle: 0}, description: cut}
  y3: {state: z3, set: {throttle: 0.5}, description: latch}
failsafe:
  description: fs
  set: {throttle: 0}
properties:
  - id: cut
    kind: invariant
    expr: mode == z2 implies throttle == 0
'''
#: every leaf kind: c counts up and down (dec at ω adds a successor), d steps by two (a table
#: leaf), e copies c (a leaf reading another variable, uncapped), s a value variable
LEAVES = _HEAD.replace("NAME", "leaves") + '''variables:
  c: {type: counter, description: up and down}
  d: {type: counter, description: two ticks a step}
  e: {type: counter, description: a copy of c}
  latch: {type: flag, description: l}
  s: {type: value, init: 0, description: a chosen value}
rules:
  - id: R1
    description: count up while fast, down otherwise
    when: u1
    do: [{set: {c: c + 1 tick}}]
    else:
      - if: c > 0
        then: [{set: {c: c - 1 tick}}]
  - id: R2
    description: steps of two
    when: u2
    do: [{set: {d: d + 2 tick}}]
    else: [{set: {d: 0}}]
  - id: R3
    description: copy
    when: c > N
    do: [{set: {e: c, latch: true, s: if v > 12 m/s then 1.5 else -1.5}}, {apply: y3}]
    else: [{set: {latch: false}}]
  - id: R4
    description: cut
    when: u1 and latch
    do: [{apply: y2}]
'''
#: a non-monotone counter that reaches ω without a cycle of increments there (it grows every
#: other tick): the adaptive caps double it
GROW = _HEAD.replace("NAME", "grow") + '''variables:
  c: {type: counter, description: grows every other tick}
  latch: {type: flag, description: l}
rules:
  - id: R1
    description: count on alternate fast ticks
    when: u1 and not latch
    do: [{set: {c: c + 1 tick, latch: true}}, {apply: y3}]
    else: [{set: {latch: false}}]
  - id: R2
    description: count down when very fast
    when: u2
    do:
      - if: c > 0
        then: [{set: {c: c - 1 tick}}, {apply: y2}]
'''
#: an unguarded count-down: from 0 it has no successor code (explore's to_codes rejects it too)
UNDER = _HEAD.replace("NAME", "under") + '''variables:
  c: {type: counter, description: counts down unguarded}
rules:
  - id: R1
    description: down when fast
    when: u1
    do: [{set: {c: c - 1 tick}}, {apply: y2}]
'''


@pytest.fixture(scope="module")
def models() -> dict[str, TickModel]:
    out = {n: build_model(load(p)) for n, p in SPECS.items()}
    out["leaves"] = build_model(load(LEAVES))
    out["grow"] = build_model(load(GROW))
    return out


def _decoded(g: Graph) -> set[tuple[tuple[Any, ...], int]]:
    return {(tuple(g.state(i).values()), int(g.depth[i])) for i in range(g.n_states)}


def _decoded_packed(r: PackedResult) -> set[tuple[tuple[Any, ...], int]]:
    st = r.states()
    depth = np.repeat(np.arange(len(r.level_start) - 1), np.diff(r.level_start))
    return set(zip(zip(*[st[v].tolist() for v in r.layout.names], strict=True), depth.tolist(), strict=True))


def _both(m: TickModel, **kw: Any) -> tuple[Graph, PackedResult]:
    g = explore(m.ab, property_exprs(m.spec), **kw)
    r = explore_packed(m.ab, **kw)
    assert (r.n_states, r.n_transitions, r.truncated, r.caps) == (g.n_states, g.n_edges, g.truncated, g.caps)
    assert r.depth == int(g.depth.max())
    assert _decoded_packed(r) == _decoded(g)
    return g, r


@pytest.mark.parametrize(("name", "limit"), [("tiny", 5_000_000), ("pss_paper", 5_000_000), ("leaves", 5_000_000),
                                             ("pss_fixed", 20_000), ("pss", 20_000)])
def test_same_graph_as_explore(models: dict[str, TickModel], name: str, limit: int) -> None:
    g, r = _both(models[name], max_states=limit)
    assert r.truncated == (name in ("pss_fixed", "pss"))
    mono = monotone_counters(models[name].spec)
    # explore looks for cycles of increments at ω for every counter at ω; the packed engine only
    # where they decide (the non-monotone counters)
    assert {v: bool(c) for v, c in r.cycles.items()} == {v: bool(c) for v, c in g.cycles.items() if v not in mono}


def test_count_down_from_omega_adds_successors_like_explore(models: dict[str, TickModel]) -> None:
    _g, r = _both(models["leaves"])
    assert r.caps["c"] == 7 and r.via_omega.any()        # c - 1 at ω: c may also stay at ω
    assert r.cycles["c"]                                  # c keeps increasing at ω while u1 holds


def test_adaptive_caps_double_like_explore(models: dict[str, TickModel]) -> None:
    g, r = _both(models["grow"], max_cap=64)
    assert r.caps == {"c": 64} and r.rounds == 5 and r.cycles == {"c": []} and g.cycles["c"] == []


def _replayed(r: PackedResult, node: int) -> dict[str, Any]:
    it = Interpreter(r.ab.spec)
    for inp in r.trace(node):
        it.step(inp)
    return {v: (min(x, r.caps[v]) if v in r.caps else x) for v, x in it.snapshot().items()}


def _exact_path(r: PackedResult, node: int) -> bool:
    """No state on the way to ``node`` was reached through a count-down-from-ω successor."""
    return not any(r.via_omega[n] for n, _c in r.path(node)) and not r.via_omega[node]


@pytest.mark.parametrize("name", ["pss", "leaves"])
def test_traces_replay_to_the_claimed_state(models: dict[str, TickModel], name: str) -> None:
    r = explore_packed(models[name].ab, max_states=20_000)
    rng = np.random.default_rng(0)
    nodes = {0, r.n_states - 1, *rng.integers(0, r.n_states, 40).tolist()}
    checked = 0
    for node in sorted(nodes):
        if not _exact_path(r, node):
            continue
        assert len(r.trace(node)) == r.depth_of(node)
        assert _replayed(r, node) == r.state(node), node
        checked += 1
    assert checked >= len(nodes) // 2


def test_depth_limit_and_lookups(models: dict[str, TickModel]) -> None:
    m = models["pss"]
    g = explore(m.ab, property_exprs(m.spec), max_states=20_000)
    r = explore_packed(m.spec, max_depth=6)
    assert r.truncated and r.depth == 6
    assert r.n_states == int((g.depth <= 6).sum())
    assert r.n_transitions == int((g.depth[g.src] < 6).sum())
    sizes = np.bincount(g.depth[g.depth <= 6])
    assert np.diff(r.level_start).tolist() == sizes.tolist()
    idx = r.index_of(r.keys[::7])
    assert idx.tolist() == list(range(0, r.n_states, 7))
    assert r.index_of(np.array([r.keys.max() + np.uint64(1)], dtype=np.uint64)).tolist() == [-1]
    node = r.n_states - 1
    assert r.path(node)[-1][0] == r.parent[node] and r.depth_of(node) == 6


def test_a_model_or_a_spec_gives_the_same_graph(models: dict[str, TickModel]) -> None:
    a, b = explore_packed(models["tiny"]), explore_packed(load(SPECS["tiny"]))
    assert (a.n_states, a.n_transitions, a.keys.tolist()) == (b.n_states, b.n_transitions, b.keys.tolist())


def test_count_down_below_zero_is_an_error() -> None:
    with pytest.raises(OverflowError, match="below 0"):
        explore_packed(load(UNDER))


def test_sigmas_without_tables(models: dict[str, TickModel], monkeypatch: pytest.MonkeyPatch) -> None:
    m = models["leaves"]
    ref = explore_packed(m.ab)
    monkeypatch.setattr(sigma_index, "DENSE_LIMIT", 0)
    r = explore_packed(m.ab)
    assert (r.n_states, r.n_transitions) == (ref.n_states, ref.n_transitions)
    assert set(r.keys.tolist()) == set(ref.keys.tolist())


def test_keyset_grows_wraps_and_inverts() -> None:
    rng = np.random.default_rng(1)
    ks = KeySet(20, log2_slots=4)
    keys = np.unique(rng.integers(0, 2**20, 5000, dtype=np.uint64))
    for part in np.array_split(keys, 7):
        assert ks.add(np.sort(ks.mix(part))).all()
    assert ks.n == len(keys) and ks.contains(ks.mix(keys)).all()
    assert not ks.add(np.sort(ks.mix(keys[:100]))).any()
    others = keys + np.uint64(2**20)  # above every key
    assert not ks.contains(ks.mix(others)).any()
    assert np.array_equal(ks.unmix(ks.mix(keys)), keys)


@pytest.mark.parametrize("key_bits", [20, 62])  # 62: keys and positions do not fit one word
def test_first_of_each_keeps_the_first_position(key_bits: int) -> None:
    rng = np.random.default_rng(2)
    keys = rng.integers(0, 50, 1000).astype(np.uint64)
    uk, pos = first_of_each(keys.copy(), key_bits)
    assert uk.tolist() == sorted(set(keys.tolist()))
    assert pos.tolist() == [int(np.flatnonzero(keys == k)[0]) for k in uk.tolist()]


@pytest.mark.slow
def test_whole_graph_of_pss(models: dict[str, TickModel]) -> None:
    """The numbers today's engine gives without a budget (docs/check.md: 224 s, 15 GB there)."""
    r = explore_packed(models["pss"].ab)
    assert (r.n_states, r.n_transitions, r.truncated, r.depth) == (18_342_555, 126_208_772, False, 83)
    assert r.rounds == 1 and r.cycles["near_edge_step"]
    assert _replayed(r, r.n_states - 1) == r.state(r.n_states - 1) or not _exact_path(r, r.n_states - 1)


def test_distinct_mixes_keep_the_first_position() -> None:
    rng = np.random.default_rng(3)
    ks = KeySet(30)
    keys = rng.integers(0, 400, 3000).astype(np.uint64) << np.uint64(20)
    uh, pos = ks.distinct(keys)
    assert np.all(uh[1:] > uh[:-1])
    assert sorted(ks.unmix(uh).tolist()) == sorted(set(keys.tolist()))
    assert np.array_equal(keys[pos], ks.unmix(uh))
    assert all(int(np.flatnonzero(keys == k)[0]) == p for k, p in zip(ks.unmix(uh).tolist(), pos.tolist(), strict=True))
