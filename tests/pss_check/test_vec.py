"""The checker's numpy evaluation of property expressions (pss_check.engine.vec.VecEval, through
pss_check.props.eval_on_tick) agrees with the reference interpreter, which defines the
property-only names (pss_spec.interp): on random walks over the input classes of the
abstraction (a few ticks on each class), every property expression and trigger, every tick."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from pss_check.engine.abstract import abstract
from pss_check.props import Tick, eval_on_tick
from pss_spec import DEFAULT_SPEC, PAPER_SPEC, Interpreter, load

TINY = Path(__file__).with_name("specs") / "tiny.yaml"


@pytest.mark.parametrize("path", [DEFAULT_SPEC, PAPER_SPEC, TINY], ids=lambda p: p.stem)
def test_property_evaluation_agrees_with_the_interpreter(path: Path) -> None:
    spec = load(path)
    exprs = [e for p in spec.properties for e in (p.expr, p.trigger) if e is not None]
    ab = abstract(spec, exprs)
    rng = random.Random(0)
    it = Interpreter(spec)
    modes = set()
    walk = [ab.classes[i].inputs for i in rng.choices(range(len(ab.classes)), k=40) for _ in range(rng.randint(1, 8))]
    for inp in walk[:200]:  # dwelling on a class for a few ticks drives the counters up
        inputs = dict(inp)
        before = it.snapshot()
        out = it.step(inputs)
        if out["failsafe"]:
            continue
        modes.add(out["mode"])
        t = Tick(inputs, before, it.snapshot(), out)
        assert [eval_on_tick(spec, e, t) for e in exprs] == [bool(it.eval(e)) for e in exprs]
    assert len(modes) >= 2
