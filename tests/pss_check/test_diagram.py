"""The operational-state diagram: its mode changes are exactly the ones the shield can make.

On pss_paper.yaml the exploration is complete, so every mode change that any input trace
produces through the interpreter must be in the table (completeness), and the drawing is written.
"""

from __future__ import annotations

import random

import pss_spec
from pss_check.check import run_check
from pss_check.diagram import RESET, draw, mode_transitions
from pss_check.engine.abstract import abstract
from pss_check.engine.explore import explore
from tests.strategies.specs import interesting_values

PAPER = pss_spec.load(pss_spec.PAPER_SPEC)


def test_every_simulated_mode_change_is_in_the_diagram(tmp_path):
    result = run_check(PAPER, ("reach",))
    assert not result.stats["truncated"]
    table = result.stats["mode_transitions"]
    allowed = {(a, b) for a, row in table.items() for b in row}
    values = interesting_values(PAPER)
    rng = random.Random(5)
    seen: set[tuple[str, str]] = set()
    for _ in range(40):
        it = pss_spec.Interpreter(PAPER)
        prev = RESET
        base = {i.name: rng.choice(values[i.name]) for i in PAPER.inputs}
        for _ in range(rng.randint(20, 120)):
            if rng.random() < 0.3:  # change one input now and then, dwell otherwise
                k = rng.choice(list(base))
                base[k] = rng.choice(values[k])
            out = it.step(base)
            if out["failsafe"]:
                continue
            seen.add((prev, out["mode"]))
            prev = out["mode"]
    assert seen <= allowed, sorted(seen - allowed)
    assert len(seen) >= 6  # the traces did exercise the diagram
    png = draw(table, {s.name: s.title for s in PAPER.states}, tmp_path / "d.png", "paper")
    svg = draw(table, {s.name: s.title for s in PAPER.states}, tmp_path / "d.svg", "paper")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in svg.read_bytes()[:500]


def test_the_table_counts_states_with_both_modes():
    ab = abstract(PAPER, [])
    g = explore(ab, [])
    table = mode_transitions(g)
    # z5 (edge brake) is followed by z6 (recovery) somewhere, and z6 by z6 while it lasts
    assert table["z5"].get("z6", 0) >= 1 and table["z6"].get("z6", 0) >= 1
    assert all(count >= 1 for row in table.values() for count in row.values())
