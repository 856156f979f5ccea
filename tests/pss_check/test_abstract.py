"""pss_check.engine.abstract: float representatives of the input classes, sin/cos handling.

Every class the abstraction reports must have a representative whose feature values,
recomputed independently with the reference interpreter's expression evaluation, equal the
class's valuation; a valuation that only the [-1, 1] sin/cos over-approximation allows must be
excluded (and listed), never reported as a class nor turned into ``unknown``.
"""

from __future__ import annotations

from typing import Any

import pytest

from pss_check.cli import main
from pss_check.engine import solver
from pss_check.engine.abstract import Abstraction, abstract, term_text
from pss_spec import DEFAULT_SPEC, PAPER_SPEC, Interpreter, load
from pss_spec.model import Spec

# sin/cos of one angle: (sin > 0.8, cos > 0.8) is empty in reality but not under [-1, 1];
# the narrow band sin in (0.2, 0.3) lies on no grid angle (nlsat has to find one); the second
# angle's argument is an expression (b - 30 deg), not the input itself.
TRIG_SPEC = """\
pss: 1
name: trig
version: "0.1"
description: trig
tick: 0.1 s
parameters:
  k: {value: 0.8, range: [0, 1], description: k}
inputs:
  a: {type: real, unit: deg, range: [-720, 720], description: a}
  b: {type: real, unit: deg, range: [-400, 400], description: b}
  v: {type: real, unit: m/s, range: [0, 10], description: v}
  throttle: {type: real, range: [0, 1], description: t}
variables:
  f1: {type: flag, description: f1}
  f2: {type: flag, description: f2}
  f3: {type: flag, description: f3}
  f4: {type: flag, description: f4}
commands: [throttle]
states:
  z1: {title: a, description: a}
default_state: z1
guards:
  g1: {expr: sin(a) > k, description: g1}
  g2: {expr: cos(a) > k, description: g2}
  g3: {expr: sin(a) > 0.2 and sin(a) < 0.3, description: g3}
  g4: {expr: v * cos(b - 30 deg) > 9.9 m/s and v * sin(b - 30 deg) > 0.5 m/s, description: g4}
outputs:
  y1: {state: z1, set: {}, description: none}
rules:
  - {id: R1, description: one, when: g1, do: [{set: {f1: true}}]}
  - {id: R2, description: two, when: g2, do: [{set: {f2: true}}]}
  - {id: R3, description: three, when: g3, do: [{set: {f3: true}}]}
  - {id: R4, description: four, when: g4, do: [{set: {f4: true}}]}
failsafe:
  description: fs
  set: {throttle: 0}
"""


def _feature_values(spec: Spec, ab: Abstraction, inputs: dict[str, Any]) -> tuple[bool, ...]:
    """The features of concrete inputs with the interpreter's scalar evaluation (math.sin,
    Python floats): independent of the numpy evaluator the abstraction checks with."""
    it = Interpreter(spec)
    it.inputs = dict(inputs)
    it.derived = {}
    for d in spec.derived:
        it.derived[d.name] = it.eval(d.expr)
    nodes = ab.sym.terms.nodes

    def go(t: int) -> bool:
        n = nodes[t]
        if n[0] == "c":
            return bool(n[1])
        if n[0] == "a":
            return bool(it.eval(ab.sym.atoms[n[1]]))
        if n[0] == "not":
            return not go(n[1])
        assert n[0] == "and", n
        return go(n[1]) and go(n[2])

    return tuple(go(f) for f in ab.features)


def _check_representatives(spec: Spec, ab: Abstraction) -> None:
    assert ab.classes
    seen = set()
    for c in ab.classes:
        assert _feature_values(spec, ab, c.inputs) == c.features, (c.index, c.inputs)
        for inp in spec.inputs:
            if inp.range is not None and inp.type.base != "bool":
                lo, hi = inp.range
                assert lo <= c.inputs[inp.name] <= hi, (inp.name, c.inputs)
        seen.add(c.features)
    assert len(seen) == len(ab.classes)  # one class per valuation


@pytest.fixture(scope="module")
def paper() -> Spec:
    return load(PAPER_SPEC)


@pytest.fixture(scope="module")
def paper_ab(paper: Spec) -> Abstraction:
    return abstract(paper)


def test_paper_every_class_has_a_float_representative(paper: Spec, paper_ab: Abstraction) -> None:
    assert paper_ab.complete
    assert paper_ab.problems == []
    _check_representatives(paper, paper_ab)


def test_paper_speed_limit_without_brake_is_realised(paper_ab: Abstraction) -> None:
    # the two classes that used to get no representative: |v_lon| >= v_limit, no policy
    # brake, not reverse, neither stall nor run-off
    idx = {t: i for i, t in enumerate(paper_ab.feature_text)}
    speed = next(i for t, i in idx.items() if t.startswith("abs(v_lon) >= "))
    brake, rev = idx["brake > 1e-05"], idx["reverse"]
    stall = next(i for t, i in idx.items() if "abs(v_lon) < " in t)
    runoff = next(i for t, i in idx.items() if "abs(v_lat) > " in t)
    hits = [c for c in paper_ab.classes if c.features[speed] and not c.features[brake] and not c.features[rev]
            and not c.features[stall] and not c.features[runoff]]
    assert hits


def test_paper_is_decided(paper: Spec) -> None:
    assert main([str(PAPER_SPEC)]) in (0, 1)


def test_representatives_are_deterministic(paper: Spec, paper_ab: Abstraction) -> None:
    again = abstract(paper)
    assert [(c.features, c.inputs) for c in again.classes] == [(c.features, c.inputs) for c in paper_ab.classes]
    assert again.excluded == paper_ab.excluded and again.repaired == paper_ab.repaired


def test_trig_spurious_classes_are_excluded_and_real_ones_realised() -> None:
    spec = load(TRIG_SPEC)
    ab = abstract(spec)
    assert ab.complete
    assert ab.problems == []
    _check_representatives(spec, ab)
    text = ab.feature_text
    g1, g2 = text.index("sin(a) > 0.8"), text.index("cos(a) > 0.8")
    g3 = text.index("(sin(a) > 0.2 and sin(a) < 0.3)")
    g4 = next(i for i, t in enumerate(text) if "cos((b - 30))" in t)
    vals = {c.features for c in ab.classes}
    # impossible on the unit circle: excluded (listed with the reason), not classes
    assert not any(f[g1] and f[g2] for f in vals)
    assert not any(f[g1] and f[g3] for f in vals)
    assert len(ab.excluded) == 3  # (g1, g2, g3) = TTF, TFT, TTT (one sin per argument)
    assert all("sin^2 + cos^2 = 1" in e for e in ab.excluded)
    # every real valuation of the a-component: g1 alone, g2 alone, neither, the narrow band
    # (about 11.5-17.5 or 162.5-168.5 deg: off the grid) with and without cos > 0.8
    a_vals = {(f[g1], f[g2], f[g3]) for f in vals}
    assert a_vals == {(True, False, False), (False, True, False), (False, False, False),
                      (False, True, True), (False, False, True)}
    # g4 needs b - 30 in about (2.9, 8.1) deg: off the grid, found through nlsat's angle
    assert {f[g4] for f in vals} == {True, False}
    assert any("angle" in how for how in ab.repaired)
    again = abstract(spec)
    assert [(c.features, c.inputs) for c in again.classes] == [(c.features, c.inputs) for c in ab.classes]


def test_excluded_valuations_are_really_empty() -> None:
    # independent of abstract(): under the tied encoding, sin > 0.8 and cos > 0.8 is unsat
    spec = load(TRIG_SPEC)
    tr = solver.Z3Expr(spec)
    g1 = tr.visit(spec.guard_by_name["g1"].expr)
    g2 = tr.visit(spec.guard_by_name["g2"].expr)
    loose, _ = solver.model_for([*tr.side, g1, g2], tr.symbols)
    tight, _ = solver.model_for([*tr.side, *solver.trig_ties(tr.trig), g1, g2], tr.symbols)
    assert (loose, tight) == (solver.SAT, solver.UNSAT)


def test_trig_fix_uses_the_float_values() -> None:
    spec = load(TRIG_SPEC)
    tr = solver.Z3Expr(spec)
    g = tr.visit(spec.guard_by_name["g1"].expr)  # sin(a) > 0.8
    (key,) = solver.trig_args(tr.trig)
    assert solver.model_for([*tr.side, *solver.trig_fix(tr.trig, key, 90.0), g], tr.symbols)[0] == solver.SAT
    r, m = solver.model_for([*tr.side, *solver.trig_fix(tr.trig, key, 45.0), g], tr.symbols)
    assert r == solver.UNSAT and m == {}


def test_default_spec_classes_unchanged() -> None:
    spec = load(DEFAULT_SPEC)
    ab = abstract(spec, [e for p in spec.properties for e in ((p.expr, p.trigger) if p.trigger is not None
                                                             else (p.expr,))])
    assert ab.problems == [] and ab.excluded == [] and ab.complete
    assert len(ab.classes) == 832
    _check_representatives(spec, ab)
    assert all(term_text(ab.sym, f) for f in ab.features)


def test_real_class_without_float_witness_is_unrealised_not_dropped() -> None:
    # x*x == 2 holds for x = sqrt(2) but for no float: the class is reported (unknown), never
    # silently dropped nor excluded
    text = TRIG_SPEC.replace("  g1: {expr: sin(a) > k, description: g1}",
                             "  g1: {expr: throttle * throttle == 0.5, description: g1}")
    spec = load(text)
    ab = abstract(spec)
    assert any("throttle * throttle" in p or "(throttle * throttle)" in p for p in ab.problems)
    assert not any("throttle" in e for e in ab.excluded)
    _check_representatives(spec, ab)
