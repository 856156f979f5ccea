"""pss_codegen.build: generated and imported in memory, source registered with linecache."""

from __future__ import annotations

import inspect
import linecache
import traceback
import types

import pytest

import pss_codegen
import pss_spec

NOMINAL = dict(x=250.0, y=-200.0, yaw=90.0, vx=1.0, vy=0.0, vz=0.0, x_goal=300.0, gear=1,
               throttle=0.4, brake=0.0, steer=0.1, reverse=False)


def test_build_from_path_and_spec() -> None:
    for src in (pss_spec.DEFAULT_SPEC, str(pss_spec.DEFAULT_SPEC), pss_spec.load(pss_spec.DEFAULT_SPEC)):
        mod = pss_codegen.build(src)
        assert isinstance(mod, types.ModuleType)
        assert mod.Shield().step(NOMINAL)["mode"] == "z1"
        assert mod.BatchShield(2).n == 2
        assert mod.BatchShield.MODES == mod.Shield.MODES


def test_source_is_registered_with_linecache() -> None:
    mod = pss_codegen.build(pss_spec.DEFAULT_SPEC)
    assert "def step(self" in inspect.getsource(mod.Shield)
    assert linecache.getlines(mod.__file__)
    with pytest.raises(KeyError) as info:
        mod.Shield().restore({})
    text = "".join(traceback.format_exception(info.value))
    assert 'snapshot["stop_count"]' in text, text


def test_build_uses_edited_specs() -> None:
    text = pss_spec.DEFAULT_SPEC.read_text(encoding="utf-8").replace(
        "v_limit:      {value: 7.5,", "v_limit:      {value: 2.5,")
    mod = pss_codegen.build(pss_spec.load(text))
    assert mod.Shield.PARAMETERS["v_limit"] == 2.5
    assert mod.Shield().step(dict(NOMINAL, vx=1.0))["mode"] == "z2"  # 3.6 km/h >= 2.5 km/h
    assert pss_codegen.build(pss_spec.DEFAULT_SPEC).Shield().step(dict(NOMINAL, vx=1.0))["mode"] == "z1"


def test_names_that_clash_with_python_are_renamed() -> None:
    text = pss_spec.DEFAULT_SPEC.read_text(encoding="utf-8").replace("stop_count", "step").replace(
        "T_boost", "lambda_")
    spec = pss_spec.load(text.replace("lambda_", "n"))
    mod = pss_codegen.build(spec)
    sh = mod.Shield()
    it = pss_spec.Interpreter(spec)
    stall = dict(NOMINAL, vx=0.0, throttle=0.0)
    for _ in range(30):
        assert sh.step(stall) == it.step(stall)
    assert sh.snapshot() == it.snapshot()
