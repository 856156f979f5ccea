"""No lane poisons a batch: each lane fails safe on its own, for every channel and bad value.

Issue 12: one object-dtype lane (None, a Fraction) put every lane of a batch in fail-safe where
the scalar shield fails safe in that lane only; wrong-length lanes raised numpy's broadcast
error; objects whose ``__float__`` or ``__eq__`` raise escaped ``step``. Here, on every packaged
spec, Hypothesis builds batches whose lanes mix valid values with hostile ones and checks the
batch lane for lane against one scalar shield per lane (outputs and the state after the tick).
"""

from __future__ import annotations

import fractions
import math
from decimal import Decimal
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pss_codegen
import pss_spec
from pss_spec.model import Input, Spec
from tests.pss_codegen.diffrun import same

SPECS = {name: pss_spec.load(pss_spec.DEFAULT_SPEC.parent / f"{name}.yaml")
         for name in ("pss", "pss_paper", "pss_fixed")}
BUILT = {name: pss_codegen.build(spec) for name, spec in SPECS.items()}


class RaisesOnFloat:
    def __float__(self) -> float:
        raise RuntimeError("no float")

    def __eq__(self, other: object) -> bool:
        raise RuntimeError("no eq")

    __hash__ = object.__hash__


class RaisesOnEq:
    def __eq__(self, other: object) -> bool:
        raise ZeroDivisionError("no eq")

    __hash__ = object.__hash__


HOSTILE: list[Any] = [None, math.nan, math.inf, -math.inf, "1.0", b"1", [1.0], {}, RaisesOnFloat(), RaisesOnEq(),
                      fractions.Fraction(1, 3), Decimal("0.25"), Decimal("NaN"), 10**400, True, np.float32(0.5),
                      np.int64(1), 1 + 2j, "", "nan"]


def valid_value(inp: Input) -> st.SearchStrategy[Any]:
    if inp.type.base == "bool":
        return st.booleans()
    assert inp.range is not None
    lo, hi = float(max(inp.range[0], -300)), float(min(inp.range[1], 300))
    if inp.type.base == "int":
        return st.integers(math.ceil(lo), math.floor(hi))
    return st.floats(lo, hi, allow_nan=False)


def lane_value(inp: Input) -> st.SearchStrategy[Any]:
    return st.one_of(valid_value(inp), valid_value(inp), st.sampled_from(HOSTILE))


@st.composite
def batches(draw: st.DrawFn, spec: Spec) -> list[list[dict[str, Any]]]:
    lanes = draw(st.integers(1, 6))
    ticks = draw(st.integers(1, 4))
    return [[{i.name: draw(lane_value(i)) for i in spec.inputs} for _ in range(lanes)] for _ in range(ticks)]


def column(values: list[Any]) -> Any:
    """One input column as a caller would pass it: a numeric array where all lanes hold one number
    type, else the plain list (numpy would turn ``[0.0, "1.0"]`` into strings and ``[0.0, True]``
    into floats, losing what the scalar shield sees in each lane)."""
    kinds = {type(v) for v in values}
    if len(kinds) == 1 and kinds <= {float, int, bool}:  # numpy keeps every lane's value and kind
        return np.array(values)
    return values  # mixed lanes ([0.0, True] would become [0.0, 1.0] in an array): the plain list


@pytest.mark.parametrize("name", sorted(SPECS))
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_batch_lanes_fail_safe_each_on_its_own(name: str, data: st.DataObject) -> None:
    spec, mod = SPECS[name], BUILT[name]
    seq = data.draw(batches(spec))
    n = len(seq[0])
    batch = mod.BatchShield(n)
    scal = [mod.Shield() for _ in range(n)]
    modes = mod.batch.MODES
    for tick in seq:
        out = batch.step({i.name: column([lane[i.name] for lane in tick]) for i in spec.inputs})
        for k, lane in enumerate(tick):
            want = scal[k].step(lane)
            got = {c: out[c][k].item() for c in spec.commands}
            assert all(same(got[c], want[c]) for c in spec.commands), (k, lane, got, want)
            assert bool(out["failsafe"][k]) == want["failsafe"]
            assert modes[int(out["mode"][k])] == want["mode"]
        snap = batch.snapshot()
        for k in range(n):
            assert {v: snap[v][k].item() for v in snap} == scal[k].snapshot()


def test_one_poisoned_lane_on_the_threaded_path() -> None:
    """>= 32 768 lanes take the thread split; a None in lane 7 fails safe in lane 7 only."""
    spec, mod = SPECS["pss"], BUILT["pss"]
    n = 40000
    nominal = dict(x=250.0, y=-200.0, yaw=0.0, vx=1.0, vy=0.0, vz=0.0, x_goal=300.0, gear=1,
                   throttle=0.3, brake=0.0, steer=0.1, reverse=False)
    arrays: dict[str, Any] = {k: np.full(n, v) for k, v in nominal.items()}
    x = arrays["x"].astype(object)
    x[7] = None
    arrays["x"] = x
    arrays["reverse"] = [False] * n  # a plain list is one value per lane too
    out = mod.BatchShield(n).step(arrays)
    assert out["failsafe"].sum() == 1 and out["failsafe"][7]
    ref = mod.Shield().step(nominal)
    assert out["throttle"][0] == ref["throttle"] and not out["failsafe"][0]
    assert spec.commands[0] == "throttle"


@pytest.mark.parametrize("n", [5, 40000])
@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((5, 1)), [0.0] * 4, np.zeros(40001)])
def test_wrong_shapes_are_a_clear_error_at_the_boundary(n: int, bad: Any) -> None:
    mod = BUILT["pss"]
    arrays: dict[str, Any] = {i.name: 0.0 for i in SPECS["pss"].inputs}
    arrays["gear"] = 1
    arrays["reverse"] = False
    arrays["vy"] = bad
    with pytest.raises(mod.batch.InputShapeError, match="'vy' has shape"):
        mod.BatchShield(n).step(arrays)
    assert issubclass(mod.batch.InputShapeError, ValueError)


def test_scalar_shield_survives_objects_that_raise() -> None:
    mod = BUILT["pss"]
    tick = dict(x=250.0, y=-200.0, yaw=0.0, vx=1.0, vy=0.0, vz=0.0, x_goal=300.0, gear=1,
                throttle=0.3, brake=0.0, steer=0.1, reverse=False)
    for name, bad in (("x", RaisesOnFloat()), ("reverse", RaisesOnEq()), ("reverse", RaisesOnFloat())):
        out = mod.Shield().step(dict(tick, **{name: bad}))
        assert out["failsafe"] is True and out["mode"] == "failsafe"
