"""Units convert exactly; the parser and the printer agree; the interpreter follows IEEE rules."""

from __future__ import annotations

import math
from fractions import Fraction

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

import pss_spec
from pss_spec.expr import NODE_TYPES, Const, Convert, walk
from pss_spec.interp import _Eval, safe_div
from pss_spec.parser import Source, parse_expr
from pss_spec.printer import _Printer, show
from pss_spec.units import UnitParseError, parse_unit
from tests.pss_spec.mini import MINI


@pytest.mark.parametrize(
    ("text", "dims", "scale"),
    [
        ("m", (1, 0, 0, 0), 1),
        ("km/h", (1, -1, 0, 0), Fraction(5, 18)),
        ("m/s^2", (1, -2, 0, 0), 1),
        ("ticks", (0, 0, 0, 1), 1),
        ("1", (0, 0, 0, 0), 1),
        ("ms", (0, 1, 0, 0), Fraction(1, 1000)),
        ("1/s", (0, -1, 0, 0), 1),
        ("deg", (0, 0, 1, 0), 1),
    ],
)
def test_parse_unit(text, dims, scale):
    u = parse_unit(text)
    assert u.dims == dims and u.scale == scale


@pytest.mark.parametrize("bad", ["furlong", "m//s", "m/", "k m"])
def test_parse_unit_rejects(bad):
    with pytest.raises(UnitParseError):
        parse_unit(bad)


def guard_spec(expr: str, extra_params: str = "") -> pss_spec.Spec:
    text = MINI.replace("  u1: {expr: speed >= v_limit}", f"  u1: {{expr: '{expr}'}}")
    if extra_params:
        text = text.replace("parameters:\n", "parameters:\n" + extra_params)
    return pss_spec.load(text)


def test_km_h_literal_against_m_s_input_is_folded_exactly():
    spec = guard_spec("vx >= 7.5 km/h")
    rhs = spec.guard_by_name["u1"].expr.rhs
    assert isinstance(rhs, Const)
    assert Fraction(rhs.text) == Fraction(75, 10) * Fraction(5, 18) == Fraction(25, 12)
    assert rhs.value == float(Fraction(25, 12))


def test_m_s_parameter_converted_into_km_h_left_operand():
    spec = guard_spec("speed >= v_ms", "  v_ms: {value: 2.5, unit: m/s}\n")
    rhs = spec.guard_by_name["u1"].expr.rhs
    assert isinstance(rhs, Convert) and rhs.factor == Fraction(18, 5)
    it = pss_spec.Interpreter(spec)
    base = {"x": 0.0, "gear": 1, "throttle": 0.5, "brake": 0.0, "reverse": False}
    assert it.step({**base, "vx": 2.5})["mode"] == "z2"
    assert it.step({**base, "vx": math.nextafter(2.5, 0)})["mode"] == "z1"


def test_derived_unit_conversion_is_the_released_3_6_factor():
    spec = pss_spec.load(pss_spec.DEFAULT_SPEC)
    speed = spec.derived_by_name["speed"].expr
    assert isinstance(speed, Convert) and speed.factor == Fraction(18, 5) and float(speed.factor) == 3.6


def test_safe_div_is_ieee():
    assert safe_div(1.0, 0.0) == math.inf
    assert safe_div(-1.0, 0.0) == -math.inf
    assert math.isnan(safe_div(0.0, 0.0))
    assert safe_div(3.0, 2.0) == 1.5


# ---- parser/printer round trip on random expressions ------------------------------------
names = st.sampled_from(["vx", "x", "speed", "v_limit", "eps", "throttle", "brake", "count", "T_hold"])
bools = st.sampled_from(["reverse", "latched", "true", "false"])
numbers = st.one_of(st.integers(0, 99).map(str), st.floats(0, 100, allow_nan=False).map(lambda f: f"{f:.3f}"))
arith = st.recursive(
    st.one_of(names, numbers),
    lambda kids: st.one_of(
        st.tuples(kids, st.sampled_from(["+", "-", "*", "/"]), kids).map(lambda t: f"({t[0]} {t[1]} {t[2]})"),
        kids.map(lambda k: f"abs({k})"),
        kids.map(lambda k: f"-{k}"),
        st.tuples(kids, kids).map(lambda t: f"max({t[0]}, {t[1]})"),
    ),
    max_leaves=8,
)
conds = st.recursive(
    st.one_of(
        bools,
        st.tuples(arith, st.sampled_from(["<", "<=", ">", ">=", "==", "!="]), arith).map(
            lambda t: f"{t[0]} {t[1]} {t[2]}"
        ),
    ),
    lambda kids: st.one_of(
        st.tuples(kids, st.sampled_from(["and", "or", "implies"]), kids).map(lambda t: f"({t[0]} {t[1]} {t[2]})"),
        kids.map(lambda k: f"not ({k})"),
        st.tuples(kids, kids, kids).map(lambda t: f"(if {t[0]} then {t[1]} else {t[2]})"),
    ),
    max_leaves=6,
)


def strip(e):
    """Structure without positions or text spellings."""
    if isinstance(e, Const):
        return ("Const", float(e.value) if not isinstance(e.value, bool) else e.value)
    fields = {k: v for k, v in vars(e).items() if k not in ("line", "col", "ty", "text", "unit")}
    return (
        type(e).__name__,
        tuple(
            (k, strip(v) if hasattr(v, "children") else tuple(strip(a) for a in v) if isinstance(v, tuple) else v)
            for k, v in sorted(fields.items())
        ),
    )


@settings(max_examples=300, deadline=None)
@given(conds)
def test_printer_output_parses_back_to_the_same_tree(text):
    src = Source("t", 1, 1)
    e = parse_expr(text, src)
    again = parse_expr(show(e), src)
    assert strip(again) == strip(e)


def test_every_backend_in_pss_spec_covers_every_node_type():
    for visitor in (_Eval, _Printer):
        for node in NODE_TYPES:
            assert hasattr(visitor, f"visit_{node.__name__}"), (visitor, node)


def test_positions_are_carried_by_every_node():
    spec = pss_spec.load(pss_spec.DEFAULT_SPEC)
    lines = pss_spec.DEFAULT_SPEC.read_text().splitlines()
    for g in spec.guards:
        for node in walk(g.expr):
            assert node.line >= 1 and node.col >= 1
            assert node.ty is not None
        # the guard's expression really is on the line it names
        first = min(walk(g.expr), key=lambda n: (n.line, n.col))
        assert lines[first.line - 1][first.col - 1 :].startswith(("(", "speed", "brake", "abs", "not", "((")), g.name


def test_spec_is_immutable():
    spec = pss_spec.load(pss_spec.DEFAULT_SPEC)
    with pytest.raises(AttributeError):
        spec.name = "x"  # type: ignore[misc]
    assert isinstance(spec.rules, tuple)


def test_default_spec_has_the_papers_16_parameters_and_theta_max():
    spec = pss_spec.load(pss_spec.DEFAULT_SPEC)
    expected = {
        "v_limit": 7.5,
        "v_stall": 2.0,
        "delta_x": 0.075,
        "Y_boundary": -239.4,
        "v_y_th": -0.01,
        "eps_f": 1e-5,
        "alpha_rev_th": 0.11,
        "alpha_boost": 0.3,
        "alpha_recover": 0.3,
        "P_stop": 0.9,
        "P_edge": 0.3,
        "T_stall": 21,
        "T_boost": 10,
        "T_stop": 21,
        "T_edge": 4,
        "T_recover": 25,
        "theta_max": 0.7,
    }
    got = {p.name: p.value for p in spec.parameters}
    assert {k: got[k] for k in expected} == expected
    units = {p.name: str(p.unit) for p in spec.parameters}
    assert units["v_limit"] == "km/h" and units["delta_x"] == "m" and units["T_stop"] == "ticks"
    assert units["v_y_th"] == "m/s"  # released; the paper's spec keeps km/h
    paper = {p.name: str(p.unit) for p in pss_spec.load(pss_spec.PAPER_SPEC).parameters}
    assert paper["v_y_th"] == "km/h"
    assert [s.name for s in spec.states] == ["z1", "z2", "z3", "z4", "z5", "z6"]
    assert [g.name for g in spec.guards] == ["u1", "u2", "u3", "u4", "u5"]
    assert {f"y{i}" for i in range(1, 7)} <= set(spec.output_by_name)


def test_yaml_of_default_spec_is_plain():
    # safe_load of the packaged spec works (no tags), for tools that read it without pss_spec
    assert yaml.safe_load(pss_spec.DEFAULT_SPEC.read_text())["name"] == "pss_released"
