"""Bad inputs at run time: fail-safe command for bad values, a clear error for bad names."""

from __future__ import annotations

import math

import numpy as np
import pytest

import pss_codegen
import pss_spec
from tests.pss_codegen.diffrun import same_dict

SPEC = pss_spec.load(pss_spec.DEFAULT_SPEC)
MOD = pss_codegen.build(SPEC)
NOMINAL = dict(x=285.6, y=-240.0, yaw=0.0, vx=0.0, vy=-0.5, vz=0.0, x_goal=285.6, gear=1,
               throttle=0.0, brake=0.0, steer=0.1, reverse=False)
FAILSAFE = {"throttle": 0.0, "brake": 1.0, "steer": 0.0, "reverse": False, "mode": "failsafe", "failsafe": True}


def bad_values(inp: pss_spec.model.Input) -> list[object]:
    if inp.type.base == "bool":
        return [2, 0.5, -1, float("nan"), "yes", None]
    assert inp.range is not None
    lo, hi = inp.range
    vals: list[object] = [float("nan"), float("inf"), -float("inf"), math.nextafter(hi, math.inf),
                          math.nextafter(lo, -math.inf), hi + 1, lo - 1, None, "1.0x"]
    if inp.type.base == "int":
        vals.append(lo + 0.5)
    return vals


CASES = [(i.name, v) for i in SPEC.inputs for v in bad_values(i)]


def warmed() -> tuple[pss_spec.Interpreter, object, object]:
    """Shields with a non-trivial state (latched stop, edge counter running)."""
    it, sh, b = pss_spec.Interpreter(SPEC), MOD.Shield(), MOD.BatchShield(1)
    for _ in range(5):
        out = it.step(NOMINAL)
        assert same_dict(out, sh.step(NOMINAL))
        b.step({k: [v] for k, v in NOMINAL.items()})
    return it, sh, b


@pytest.mark.parametrize(("name", "value"), CASES, ids=[f"{n}={v!r}" for n, v in CASES])
def test_bad_value_gives_failsafe_and_holds_state(name: str, value: object) -> None:
    it, sh, b = warmed()
    before = sh.snapshot()
    assert before != MOD.Shield().snapshot()
    tick = dict(NOMINAL, **{name: value})
    assert same_dict(sh.step(tick), FAILSAFE)
    assert same_dict(it.step(tick), FAILSAFE)
    assert sh.snapshot() == before == it.snapshot()
    if value is not None and not isinstance(value, str):
        bsnap = b.snapshot()
        out = b.step({k: np.array([v]) for k, v in tick.items()})
        assert out["failsafe"].tolist() == [True]
        assert MOD.BatchShield.MODES[int(out["mode"][0])] == "failsafe"
        assert [out[c][0].item() for c in SPEC.commands] == [0.0, 1.0, 0.0, False]
        assert all(np.array_equal(bsnap[k], v) for k, v in b.snapshot().items())
    # the next valid tick continues from the held state, as the interpreter does
    assert same_dict(sh.step(NOMINAL), it.step(NOMINAL))


def test_batch_failsafe_is_per_lane() -> None:
    b = MOD.BatchShield(3)
    arrays = {k: np.array([v, v, v]) for k, v in NOMINAL.items()}
    arrays["vx"] = np.array([0.0, np.nan, 0.0])
    arrays["gear"] = np.array([1.0, 1.0, 1.5])
    out = b.step(arrays)
    assert out["failsafe"].tolist() == [False, True, True]
    assert [MOD.BatchShield.MODES[m] for m in out["mode"]] == ["z4", "failsafe", "failsafe"]
    assert b.snapshot()["stop_intent_step"].tolist() == [1, 0, 0]


NONFINITE = """\
pss: 1
name: div
version: "1"
tick: 0.1 s
parameters:
  c: {value: 1.0}
inputs:
  r: {type: real, range: [-1, 1]}
  u: {type: real, range: [0, 1]}
derived:
  q: {expr: c / r}
variables:
  n: {type: counter}
commands: [u]
states:
  z1: {title: one}
default_state: z1
outputs:
  y1: {state: z1, set: {}}
rules:
  - id: R0
    do: [{set: {n: n + 1 tick}}]
failsafe:
  set: {u: 0}
"""


def test_non_finite_derived_value_gives_failsafe() -> None:
    spec = pss_spec.load(NONFINITE)
    mod = pss_codegen.build(spec)
    sh, it, b = mod.Shield(), pss_spec.Interpreter(spec), mod.BatchShield(2)
    assert sh.step({"r": 0.5, "u": 0.3}) == {"u": 0.3, "mode": "z1", "failsafe": False}
    for r in (0.0, -0.0):
        assert sh.step({"r": r, "u": 0.3}) == it.step({"r": r, "u": 0.3}) == {"u": 0.0, "mode": "failsafe",
                                                                              "failsafe": True}
    assert sh.snapshot() == {"n": 1}
    out = b.step({"r": np.array([0.0, 0.25]), "u": np.array([0.3, 0.3])})
    assert out["failsafe"].tolist() == [True, False] and b.snapshot()["n"].tolist() == [0, 1]


@pytest.mark.parametrize("runtime", ["scalar", "batch"])
def test_misspelled_input_name_raises_naming_it(runtime: str) -> None:
    tick = dict(NOMINAL)
    tick["thrtle"] = tick.pop("throttle")
    sh = MOD.Shield() if runtime == "scalar" else MOD.BatchShield(1)
    if runtime == "batch":
        tick = {k: np.array([v]) for k, v in tick.items()}
    with pytest.raises(KeyError) as info:
        sh.step(tick)
    msg = str(info.value)
    assert "'thrtle'" in msg and "'throttle'" in msg and "expected exactly: x, y, yaw" in msg
    assert type(info.value).__name__ == "InputNameError"
    with pytest.raises(KeyError, match="unknown input"):
        sh.step({**{k: (np.array([v]) if runtime == "batch" else v) for k, v in NOMINAL.items()}, "extra": 1})
    with pytest.raises(KeyError, match="missing input\\(s\\) 'gear'"):
        sh.step({k: v for k, v in NOMINAL.items() if k != "gear"})


def test_error_message_matches_the_interpreter() -> None:
    tick = {k: v for k, v in NOMINAL.items() if k != "yaw"}
    with pytest.raises(KeyError) as a:
        MOD.Shield().step(tick)
    with pytest.raises(pss_spec.InputNameError) as b:
        pss_spec.Interpreter(SPEC).step(tick)
    assert str(a.value) == str(b.value)


@pytest.mark.parametrize(("name", "value"), [
    ("x", np.float64(0.5)), ("gear", np.int64(1)), ("gear", 1.0), ("gear", np.float32(2.0)),
    ("reverse", np.bool_(True)), ("reverse", 1), ("reverse", 0.0), ("reverse", np.int64(0)),
    ("x", True), ("gear", np.bool_(True)), ("throttle", np.bool_(False)), ("x", b"1"), ("reverse", "1"),
])
def test_value_types_are_coerced_as_the_interpreter_does(name: str, value: object) -> None:
    it, sh, b = warmed()
    tick = dict(NOMINAL, **{name: value})
    want = it.step(tick)
    assert same_dict(sh.step(tick), want)
    if not isinstance(value, (str, bytes)):
        out = b.step({k: np.array([v]) for k, v in tick.items()})
        got = {k: out[k][0].item() for k in out}
        got["mode"] = MOD.BatchShield.MODES[got["mode"]]
        assert same_dict(got, want)
