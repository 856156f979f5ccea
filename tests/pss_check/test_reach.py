"""Known answers for the reachability analyses of issue 4 section 3 (pss_check.reach): dead
branches, never-entered states, unbounded counters (witness replayed through the generated
Shield), states with no way back to the default state — each with the exact search forced to
stop early (``max_states``) so that the compositional over-approximation and the cones decide,
and once complete (the exact answers must agree)."""

from __future__ import annotations

from pathlib import Path

import pytest

import pss_codegen
from pss_check import run_check
from pss_spec import load

HERE = Path(__file__).parent
TINY = HERE / "specs" / "tiny.yaml"

HEAD = """pss: 1
name: {name}
version: "0.1"
description: t
tick: 0.1 s
parameters:
  v_lim: {{value: 5.0, unit: m/s, range: [0, 10], description: lim}}
  N: {{value: 3, unit: ticks, range: [0, 10], description: n}}
inputs:
  v: {{type: real, unit: m/s, range: [0, 20], description: v}}
  throttle: {{type: real, range: [0, 1], description: t}}
commands: [throttle]
states:
  z1: {{title: a, description: a}}
  z2: {{title: b, description: b}}
  z3: {{title: c, description: c}}
default_state: z1
guards:
  u1: {{expr: v >= v_lim, description: fast}}
outputs:
  y2: {{state: z2, set: {{throttle: 0}}, description: cut}}
  y3: {{state: z3, set: {{throttle: 0.5}}, description: never}}
failsafe:
  description: fs
  set: {{throttle: 0}}
"""

# k counts while the latch f is set; R3 clears both together, so k > 0 and not f never holds:
# R2's decrement branch is dead and R4 (z3) never applies. R3 itself first runs on tick N + 1.
DEAD = HEAD.format(name="dead") + """variables:
  k: {type: counter, description: k}
  f: {type: flag, description: f}
rules:
  - id: R1
    description: set the latch
    when: u1
    do: [{set: {f: true}}]
  - id: R2
    description: count while latched
    when: f
    do: [{set: {k: k + 1 tick}}]
    else:
      - if: k > 0
        then: [{set: {k: k - 1 tick}}]
        else: [{set: {k: 0}}]
  - id: R3
    description: release
    when: k > N
    do: [{set: {f: false, k: 0}}]
  - id: R4
    description: never
    when: not f and k > 0
    do: [{apply: y3}]
  - id: R5
    description: latched output
    when: f
    do: [{apply: y2}]
"""


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "spec.yaml"
    p.write_text(text)
    return p


def _by(r, code):
    return [f for f in r.findings if f.code == code]


@pytest.mark.parametrize("max_states", [3, 2_000_000])
def test_dead_branch_and_never_entered(tmp_path, max_states):
    r = run_check(load(_write(tmp_path, DEAD)), max_states=max_states)
    assert r.stats["truncated"] == (max_states == 3)
    dead = {f.data["rule"] for f in _by(r, "dead-code")}
    assert dead == {"R2/else/branch0", "R4/branch0"}
    assert {f.data["state"] for f in _by(r, "never-entered")} == {"z3"}
    assert not _by(r, "unknown")
    if max_states == 3:
        # R3 runs only on tick N + 1 = 4, deeper than the truncated search: found on a cone, replayed
        live = {f.data["rule"]: f.data["ticks"] for f in _by(r, "live-code")}
        assert live.get("R3/branch0") == 4
    (ret,) = _by(r, "no-return")
    assert ret.severity == "note" and ret.data["count"] == 0  # z1 again from every state
    (b,) = _by(r, "bounded-counters")
    assert "k <= 3" in b.message  # between ticks: R3 resets k in the tick it reaches 4
    assert r.exit_code == 0


@pytest.mark.parametrize("max_states", [3, 2_000_000])
def test_unbounded_counter_and_trap(max_states):
    spec = load(TINY)
    r = run_check(spec, max_states=max_states)
    assert r.stats["truncated"] == (max_states == 3)
    (u,) = _by(r, "unbounded-counter")
    assert u.data["counter"] == "c" and u.data["replayed"] == 200
    # the pattern replays through the generated Shield, independently of pss_check: 200 ticks -> c = 200
    sh = pss_codegen.build(spec).Shield()
    seq = list(u.data["prefix"])
    while len(seq) < 200:
        seq += u.data["pattern"]
    for inp in seq[:200]:
        sh.step(dict(inp))
    assert sh.snapshot()["c"] == 200
    assert all(p["v"] >= 5.0 for p in u.data["pattern"])  # the input pattern: v at or above v_lim
    # the latch never clears: z1 can never be reached again once it is set (R3 wins over z1)
    (ret,) = _by(r, "no-return")
    assert ret.severity == "warning"
    if max_states == 3:
        assert "reached for real" in ret.message
    else:
        assert ret.data["count"] == 8
    ent = _by(r, "entered")[0]
    assert ent.data["states"] == ["z1", "z2", "z3"]
