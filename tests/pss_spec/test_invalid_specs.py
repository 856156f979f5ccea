"""Invalid specs: each raises SpecError naming the right line (and a code), nothing else."""

from __future__ import annotations

import pytest

import pss_spec
from pss_spec import SpecError, SpecLimitError, SpecSyntaxError, SpecTypeError
from tests.pss_spec.mini import MINI


def mutate(old: str, new: str) -> str:
    assert old in MINI, old
    return MINI.replace(old, new, 1)


def line_of(text: str, marker: str) -> int:
    for i, line in enumerate(text.splitlines(), 1):
        if marker in line:
            return i
    raise AssertionError(marker)


G = "  u1: {expr: speed >= v_limit}"
R1 = "    when: u1\n"

# (id, old, new, expected code, marker on the expected line, message fragment)
CASES = [
    (
        "yaml-unclosed-flow",
        "  T_hold: {value: 3, unit: ticks, description: hold}",
        "  T_hold: {value: 3, unit: ticks, description: hold",
        "yaml",
        "  T_hold:",  # where the '{' opens (issue 8 §5), not the line where the parser gave up
        "this '{' is not closed",
    ),
    (
        "yaml-unclosed-sequence-far",
        "commands: [throttle, brake, reverse]",
        "commands: [throttle, brake, reverse\n# a comment\n\n# more\n",
        "yaml",
        "commands:",
        "add the missing ']'",
    ),
    ("yaml-bad-indent", "  z2: {title: Limit}", "   z2: {title: Limit}\n  - bad", "yaml", "   z2:", ""),
    ("yaml-tab", "  x: {type: real", "\tx: {type: real", "yaml", "\tx:", ""),
    (
        "duplicate-key-top",
        "default_state: z1",
        "default_state: z1\ndefault_state: z2",
        "duplicate-key",
        "default_state: z2",
        "duplicate key",
    ),
    (
        "duplicate-key-param",
        "  eps: {value: 1.0e-5, description: deadband}",
        "  eps: {value: 1.0e-5, value: 2, description: deadband}",
        "duplicate-key",
        "eps:",
        "duplicate key 'value'",
    ),
    (
        "duplicate-key-input",
        "  gear: {type: int, range: [-1, 10]}",
        "  gear: {type: int, range: [-1, 10]}\n  gear: {type: int, range: [0, 1]}",
        "duplicate-key",
        "range: [0, 1]",
        "duplicate key 'gear'",
    ),
    (
        "python-tag",
        "name: mini",
        "name: !!python/object/apply:os.system ['echo pwned']",
        "yaml-tag",
        "name:",
        "not allowed",
    ),
    ("custom-tag", 'version: "0.1"', "version: !include other.yaml", "yaml-tag", "version:", "not allowed"),
    ("merge-key", "  z1: {title: Nominal}", "  z1: {<<: {title: x}, title: Nominal}", "yaml-key", "z1:", "merge"),
    ("unknown-name-guard", G, "  u1: {expr: speed >= v_limt}", "unknown-name", "v_limt", "did you mean 'v_limit'"),
    ("unknown-name-rule", R1, "    when: u7\n", "unknown-name", "when: u7", "unknown name 'u7'"),
    (
        "unknown-name-output",
        "set: {throttle: 0, brake: eps}",
        "set: {throttle: 0, brake: epsilon}",
        "unknown-name",
        "epsilon",
        "unknown name 'epsilon'",
    ),
    (
        "dunder-import",
        G,
        "  u1: {expr: \"__import__('os').system('ls')\"}",
        "syntax",
        "__import__",
        "unexpected character",
    ),
    ("attribute-access", G, "  u1: {expr: speed.real >= v_limit}", "syntax", "speed.real", "attribute access"),
    ("dunder-name", G, "  u1: {expr: __builtins__ > 0}", "unknown-name", "__builtins__", "unknown name"),
    ("lambda", G, "  u1: {expr: 'lambda: 1'}", "syntax", "lambda", ""),
    ("indexing", G, "  u1: {expr: 'speed[0] > 1'}", "syntax", "speed[0]", "indexing"),
    ("power", G, "  u1: {expr: speed ** 2 > v_limit}", "syntax", "speed **", "power"),
    ("bool-vs-number", G, "  u1: {expr: reverse > 0}", "type", "reverse > 0", "bool"),
    ("number-as-condition", G, "  u1: {expr: speed + v_limit}", "type", "speed + v_limit", "condition"),
    ("and-on-number", G, "  u1: {expr: speed and reverse}", "type", "speed and", "needs a bool"),
    ("speed-vs-length", G, "  u1: {expr: speed >= x}", "unit", "speed >= x", "speed [km/h] with length [m]"),
    ("dimensionless-vs-speed", G, "  u1: {expr: speed >= 7.5}", "unit", "speed >= 7.5", "speed"),
    ("seconds-vs-ticks", "    when: count > T_hold", "    when: count > 0.3 s", "unit", "0.3 s", "tick"),
    ("counter-plus-bare-1", "count: count + 1 tick", "count: count + 1", "unit", "count + 1}", "'1 tick'"),
    ("counter-real", "count: count + 1 tick", "count: count + 0.5 tick", "unit", "0.5 tick", "whole number"),
    (
        "negative-tick-param",
        "  T_hold: {value: 3, unit: ticks, description: hold}",
        "  T_hold: {value: -3, unit: ticks, description: hold}",
        "range",
        "T_hold",
        "negative",
    ),
    (
        "fractional-tick-param",
        "  T_hold: {value: 3, unit: ticks, description: hold}",
        "  T_hold: {value: 2.5, unit: ticks, description: hold}",
        "type",
        "T_hold",
        "whole number",
    ),
    (
        "param-out-of-range",
        "value: 7.5, unit: km/h, range: [0, 30]",
        "value: 75, unit: km/h, range: [0, 30]",
        "range",
        "v_limit",
        "outside its admissible range",
    ),
    (
        "unknown-unit",
        "unit: km/h, range: [0, 30]",
        "unit: furlong/h, range: [0, 30]",
        "unit",
        "v_limit",
        "unknown unit",
    ),
    (
        "missing-parameter",
        "  eps: {value: 1.0e-5, description: deadband}\n",
        "",
        "unknown-name",
        "brake: eps",
        "unknown name 'eps'",
    ),
    (
        "missing-parameters-section",
        "parameters:\n",
        "parameterz:\n",
        "unknown-key",
        "parameterz",
        "did you mean 'parameters'",
    ),
    (
        "missing-value",
        "  eps: {value: 1.0e-5, description: deadband}",
        "  eps: {description: deadband}",
        "missing-key",
        "eps:",
        "required key 'value'",
    ),
    ("unknown-state-output", "  y2: {state: z2,", "  y2: {state: z9,", "unknown-state", "y2:", "unknown state 'z9'"),
    (
        "unknown-default-state",
        "default_state: z1",
        "default_state: z7",
        "unknown-state",
        "default_state",
        "unknown state",
    ),
    (
        "unknown-output-apply",
        "do: [{apply: y2}",
        "do: [{apply: y3}",
        "unknown-name",
        "apply: y3",
        "unknown output 'y3'",
    ),
    ("assign-to-input", "count: count + 1 tick", "vx: 0", "unknown-name", "vx: 0", "cannot be assigned"),
    ("assign-bool-to-counter", "count: count + 1 tick", "count: true", "type", "count: true", "bool"),
    (
        "unknown-input-type",
        "  gear: {type: int, range: [-1, 10]}",
        "  gear: {type: integer, range: [-1, 10]}",
        "type",
        "gear:",
        "did you mean 'int'",
    ),
    (
        "numeric-input-without-range",
        "  x: {type: real, unit: m, range: [-1000, 1000]}",
        "  x: {type: real, unit: m}",
        "range",
        "  x:",
        "physical range",
    ),
    ("empty-range", "range: [-1000, 1000]", "range: [1000, -1000]", "range", "  x:", "empty"),
    (
        "command-not-input",
        "commands: [throttle, brake, reverse]",
        "commands: [throttle, brake, reverse, steer]",
        "unknown-name",
        "commands:",
        "must name an input",
    ),
    (
        "failsafe-missing-channel",
        "  set: {throttle: 0, brake: 1, reverse: false}",
        "  set: {throttle: 0, brake: 1}",
        "failsafe",
        "  set: {throttle: 0, brake: 1}",
        "missing: reverse",
    ),
    (
        "failsafe-uses-input",
        "  set: {throttle: 0, brake: 1, reverse: false}",
        "  set: {throttle: 0, brake: 1, reverse: reverse}",
        "failsafe",
        "reverse: reverse",
        "constant",
    ),
    ("bad-tick", "tick: 0.1 s", "tick: -0.1 s", "tick", "tick:", "positive"),
    ("tick-not-time", "tick: 0.1 s", "tick: 0.1 m", "tick", "tick:", "seconds"),
    ("format-version", "pss: 1", "pss: 99", "format", "pss: 99", "unsupported spec format"),
    ("reserved-name", "  latched: {type: flag}", "  mode: {type: flag}", "name", "  mode:", "reserved"),
    (
        "duplicate-name-across-sections",
        "  latched: {type: flag}",
        "  x: {type: flag}",
        "duplicate-name",
        "  x: {type: flag}",
        "already declared",
    ),
    (
        "unknown-variable-type",
        "  latched: {type: flag}",
        "  latched: {type: flags}",
        "type",
        "latched",
        "did you mean 'flag'",
    ),
    ("chained-comparison", G, "  u1: {expr: 0 < speed < v_limit}", "syntax", "0 < speed", "chained"),
    ("trailing-garbage", G, "  u1: {expr: speed >= v_limit v_limit}", "syntax", "u1:", "after a complete expression"),
    ("empty-expression", G, "  u1: {expr: ''}", "syntax", "u1:", "empty expression"),
    (
        "unknown-function",
        G,
        "  u1: {expr: exp(speed) >= v_limit}",
        "unknown-function",
        "exp(speed)",
        "unknown function",
    ),
    ("wrong-arity", G, "  u1: {expr: max(speed) >= v_limit}", "arity", "max(speed)", "takes 2"),
    (
        "sqrt-of-length",
        "  speed: {expr: abs(vx), unit: km/h}",
        "  speed: {expr: sqrt(x), unit: km/h}",
        "unit",
        "sqrt(x)",
        "sqrt",
    ),
    (
        "derived-unit-mismatch",
        "  speed: {expr: abs(vx), unit: km/h}",
        "  speed: {expr: abs(x), unit: km/h}",
        "unit",
        "speed:",
        "declared in km/h",
    ),
    ("rule-else-without-when", R1, "", "structure", "    else:", "'else' without 'when'"),
    (
        "unknown-statement",
        "do: [{set: {latched: true}}]",
        "do: [{assign: {latched: true}}]",
        "structure",
        "assign",
        "use 'set', 'apply' or 'if'",
    ),
    ("duplicate-rule-id", "  - id: R2", "  - id: R1", "duplicate-name", "  - id: R1\n    when: count", "used twice"),
    (
        "property-unknown-kind",
        "failsafe:",
        "properties:\n  - {id: P1, kind: invariantt, expr: 'throttle == 0'}\nfailsafe:",
        "property",
        "P1",
        "did you mean 'invariant'",
    ),
    (
        "property-unknown-state",
        "failsafe:",
        "properties:\n  - {id: P1, kind: invariant, expr: 'mode != z9'}\nfailsafe:",
        "unknown-name",
        "P1",
        "unknown name 'z9'",
    ),
    (
        "property-pre-unknown",
        "failsafe:",
        "properties:\n  - {id: P1, kind: invariant, expr: 'pre(cnt) == 0 tick'}\nfailsafe:",
        "unknown-name",
        "P1",
        "did you mean 'count'",
    ),
    (
        "response-without-within",
        "failsafe:",
        "properties:\n  - {id: P1, kind: response, trigger: mode == z2, expr: mode == z1}\nfailsafe:",
        "property",
        "P1",
        "within",
    ),
    (
        "mode-ordering",
        "failsafe:",
        "properties:\n  - {id: P1, kind: invariant, expr: mode < z2}\nfailsafe:",
        "type",
        "P1",
        "not defined on mode",
    ),
    ("top-level-list", None, "- just\n- a list\n", "structure", "- just", "must be a mapping"),
    ("empty-file", None, "", "empty", "", "empty"),
    ("not-utf8-ish-control", None, "pss: 1\nname: \x00\n", "yaml", "", ""),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_invalid_spec_raises_spec_error_at_line(case):
    _id, old, new, code, marker, fragment = case
    text = new if old is None else mutate(old, new)
    with pytest.raises(SpecError) as info:
        pss_spec.load(text, name="case.yaml")
    err = info.value
    codes = [d.code for d in err.diagnostics]
    assert code in codes, f"{codes}: {err}"
    d = next(d for d in err.diagnostics if d.code == code)
    if marker:
        assert (
            d.line == line_of(text, marker.split("\n")[0])
            if "\n" not in marker
            else text.splitlines()[d.line - 1] in marker
        ), str(err)
    assert d.file == "case.yaml"
    assert d.line >= 1 and d.col >= 1
    if fragment:
        assert fragment in str(err), str(err)
    assert str(err).startswith("case.yaml:")


def test_at_least_forty_cases():
    assert len(CASES) >= 40


def test_several_errors_are_all_reported():
    text = mutate(G, "  u1: {expr: speed >= v_limt}").replace("default_state: z1", "default_state: z8")
    text = text.replace("commands: [throttle, brake, reverse]", "commands: [throttle, brake, reverse, steer]")
    with pytest.raises(SpecTypeError) as info:
        pss_spec.load(text, name="multi.yaml")
    codes = sorted(d.code for d in info.value.diagnostics)
    assert codes == ["unknown-name", "unknown-name", "unknown-state"]
    lines = [d.line for d in info.value.diagnostics]
    assert lines == sorted(lines)


def test_error_message_shows_line_and_caret():
    text = mutate(G, "  u1: {expr: speed >= v_limt}")
    with pytest.raises(SpecError) as info:
        pss_spec.load(text, name="pss.yaml")
    rendered = str(info.value).splitlines()
    n = line_of(text, "v_limt")
    col = text.splitlines()[n - 1].index("v_limt") + 1
    assert rendered[0] == f"pss.yaml:{n}:{col}: error[unknown-name]: unknown name 'v_limt' in guard 'u1'"
    assert rendered[1].strip() == text.splitlines()[n - 1].strip()
    assert rendered[2].index("^") - 4 == col - 1
    assert "did you mean 'v_limit'?" in rendered[3]


def test_error_classes():
    with pytest.raises(SpecSyntaxError):
        pss_spec.load("a: [1, 2", name="x.yaml")
    with pytest.raises(SpecTypeError):
        pss_spec.load(mutate(G, "  u1: {expr: speed >= x}"))
    with pytest.raises(SpecLimitError):
        pss_spec.load("a: " + "[" * 200 + "]" * 200)


def test_alias_bomb_is_refused_quickly():
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 12):
        prev = f"*a{i - 1}"
        lines.append(f"a{i}: &a{i} [{', '.join([prev] * 10)}]")
    with pytest.raises(SpecLimitError) as info:
        pss_spec.load("\n".join(lines) + "\n")
    assert "alias" in str(info.value) or "nodes" in str(info.value)


def test_recursive_alias_is_refused():
    with pytest.raises(SpecError):
        pss_spec.load("a: &a [*a]\n")


def test_deep_nesting_is_refused_with_position():
    text = "parameters:\n  p: " + "{a: " * 100 + "1" + "}" * 100 + "\n"
    with pytest.raises(SpecLimitError) as info:
        pss_spec.load(text)
    assert info.value.line == 2
    assert "nested deeper" in str(info.value)


def test_deep_expression_is_refused():
    expr = "(" * 300 + "speed" + ")" * 300 + " >= v_limit"
    with pytest.raises(SpecLimitError) as info:
        pss_spec.load(mutate(G, f"  u1: {{expr: '{expr}'}}"))
    assert "nested deeper" in str(info.value)


def test_oversized_file_and_expression_are_refused():
    with pytest.raises(SpecLimitError) as info:
        pss_spec.load("a: '" + "x" * (1 << 20) + "'\n")
    assert "larger than" in str(info.value)
    long_expr = " or ".join(["speed >= v_limit"] * 400)
    with pytest.raises(SpecLimitError) as info:
        pss_spec.load(mutate(G, f"  u1: {{expr: '{long_expr}'}}"))
    assert "longer than" in str(info.value)


def test_missing_file_is_a_spec_error(tmp_path):
    with pytest.raises(SpecError) as info:
        pss_spec.load(tmp_path / "nope.yaml")
    assert "cannot read" in str(info.value)


def test_non_utf8_file_is_a_spec_error(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_bytes(b"name: \xff\xfe\n")
    with pytest.raises(SpecError) as info:
        pss_spec.load(p)
    assert "UTF-8" in str(info.value)


def test_rule_without_when_is_unconditional():
    """Issue 8 §5: a rule without ``when:`` is a documented default, not an error: its ``do:``
    runs every tick (docs/spec-language.md); ``else:`` without ``when:`` is an error (above)."""
    from pss_spec import Interpreter, load

    from .mini import MINI

    text = MINI.replace("failsafe:", "  - id: R3\n    do: [{apply: y2}]\nfailsafe:")
    spec = load(text)
    rule = next(r for r in spec.rules if r.id == "R3")
    assert len(rule.body) == 1 and type(rule.body[0]).__name__ == "Apply"
    it = Interpreter(spec)
    slow = dict(vx=0.0, x=0.0, gear=1, throttle=0.4, brake=0.0, reverse=False)
    out = it.step(slow)
    assert out["mode"] == "z2" and out["throttle"] == 0  # y2 applied although u1 does not hold
