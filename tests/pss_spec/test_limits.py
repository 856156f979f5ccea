"""Bounded, typed loading: every invalid or too-big spec raises SpecError at its line, quickly.

Never OverflowError, ValueError, MemoryError or RecursionError, and never a hang. Each case
below is a reproducer from fuzzing or review (issue 12, section 2), written on a copy of
pss.yaml. The limits are in :mod:`pss_spec.limits`. Times use ``time.perf_counter`` with a
generous bound, as a hang guard only (the cases run in milliseconds).
"""

from __future__ import annotations

import os
import random
import re
import time
from pathlib import Path

import pytest

import pss_spec
from pss_spec import SpecError, SpecLimitError, SpecSyntaxError, SpecTypeError, limits

BASE = pss_spec.DEFAULT_SPEC.read_text()
HANG_GUARD_S = 2.0
BIG = "1" + "0" * 400  # an integer beyond float64 (and beyond 64 characters)
INT30 = "1" + "0" * 30  # an integer beyond 2^53, short enough to be read


def rep(old: str, new: str, text: str = BASE) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def line_of(text: str, marker: str) -> int:
    for i, line in enumerate(text.splitlines(), 1):
        if marker in line:
            return i
    raise AssertionError(marker)


def timed_load(text: str, name: str = "case.yaml") -> tuple[object, float]:
    t0 = time.perf_counter()
    try:
        out: object = pss_spec.load(text, name=name)
    except SpecError as exc:
        out = exc
    return out, time.perf_counter() - t0


def guard_reuse(depth: int, uses: int = 2, text: str = BASE) -> str:
    """g_k: g_{k-1} and g_{k-1} (a linear text whose inlined tree doubles per level)."""
    gs = ["  g0: {expr: speed >= v_limit}"]
    gs += [f"  g{k}: {{expr: {' and '.join([f'g{k - 1}'] * uses)}}}" for k in range(1, depth + 1)]
    text = rep("guards:\n", "guards:\n" + "\n".join(gs) + "\n", text)
    return rep("    when: u1\n", f"    when: g{depth}\n", text)


def min_nest(depth: int) -> str:
    e = "vx"
    for _ in range(depth):
        e = f"min(vx, {e})"
    return rep("    expr: speed >= v_limit\n", f"    expr: {e} >= 1 m/s\n")


U1 = "    expr: speed >= v_limit\n"
V_LIMIT = "{value: 7.5, unit: km/h, range: [0, 30]"
T_STALL = "{value: 21, unit: ticks, range: [0, 1000], description: Maximum"
FAILSAFE = "set: {throttle: 0, brake: P_failsafe, steer: 0, reverse: false}"

# (id, spec text, exception class, code, marker of the expected line, message fragment)
CASES = [
    # --- integers beyond float64: once OverflowError in float(int) -----------------------------
    ("int-value-1e400", rep(V_LIMIT, "{value: " + BIG + ", unit: km/h, range: [0, 30]"),
     SpecLimitError, "limit", "v_limit:", "longer than 64"),
    ("int-value-1e30", rep(V_LIMIT, "{value: " + INT30 + ", unit: km/h, range: [0, 30]"),
     SpecLimitError, "limit", "v_limit:", "2^53"),
    ("int-range-1e400", rep("range: [0, 30]", "range: [0, " + BIG + "]"), SpecLimitError, "limit", "v_limit:", ""),
    ("int-range-1e30", rep("range: [0, 30]", "range: [0, " + INT30 + "]"), SpecLimitError, "limit", "v_limit:", ""),
    ("int-init-1e400", rep("{type: value, init: 0,", "{type: value, init: " + BIG + ","),
     SpecLimitError, "limit", "steer_set:", ""),
    ("int-init-1e30", rep("{type: value, init: 0,", "{type: value, init: " + INT30 + ","),
     SpecLimitError, "limit", "steer_set:", "2^53"),
    ("tick-count-1e400", rep(T_STALL, "{value: " + BIG + ", unit: ticks, description: Maximum"),
     SpecLimitError, "limit", "T_stall:", ""),
    ("real-channel-1e400", rep("set: {throttle: 0}, description: Throttle cut", "set: {throttle: " + BIG + "}"),
     SpecLimitError, "limit", "  y2:", ""),
    ("real-channel-1e30", rep("set: {throttle: 0}, description: Throttle cut", "set: {throttle: " + INT30 + "}"),
     SpecLimitError, "limit", "  y2:", "2^53"),
    ("int-literal-gear", rep("    when: gear == 0\n", f"    when: gear == {INT30}\n"),
     SpecLimitError, "limit", f"gear == {INT30}", "2^53"),
    ("int-input-range-float", rep("range: [-1, 8]", "range: [-1, 1.0e+300]"),
     SpecLimitError, "limit", "  gear:", "2^53"),
    # --- reals beyond float64 (literal, or after exact unit conversion) -------------------------
    ("speed-1e400", rep(U1, "    expr: speed >= 1e400 m/s\n"), SpecLimitError, "limit", "1e400", "float64"),
    ("speed-1e308-converted", rep(U1, "    expr: speed >= 1e308 m/s\n"), SpecLimitError, "limit", "1e308", "float64"),
    ("underflow-1e-400", rep(U1, "    expr: speed >= 1e-400 km/h\n"), SpecLimitError, "limit", "1e-400", ""),
    ("yaml-float-1e400", rep("{value: 2.0, unit: km/h", "{value: 1.0e+400, unit: km/h"),
     SpecLimitError, "limit", "v_stall:", "float64"),
    # --- unit exponents: once a ValueError (4300 digits) or a hang (huge Fractions) ------------
    ("unit-exponent-5000-digits", rep("unit: km/h, range: [0, 30]", "unit: km^" + "9" * 5000 + ", range: [0, 30]"),
     SpecLimitError, "limit", "v_limit:", "exponent"),
    ("unit-km^9999999", rep("unit: km/h, range: [0, 30]", "unit: km^9999999, range: [0, 30]"),
     SpecLimitError, "limit", "v_limit:", "exponent"),
    ("literal-7km^99999999", rep(U1, "    expr: x >= 7 km^99999999\n"), SpecLimitError, "limit", "km^99999999", ""),
    ("unit-m^9", rep("unit: m, range: [0, 1]", "unit: m^9, range: [0, 1]"), SpecLimitError, "limit", "delta_x:", ""),
    ("unit-many-atoms", rep("unit: m, range: [0, 1]", "unit: m*m/m*m/m*m/m*m/m, range: [0, 1]"),
     SpecLimitError, "limit", "delta_x:", "unit names"),
    ("unit-product-exponent", rep(U1, "    expr: x*x*x*x*x*x*x*x*x > 0\n"), SpecLimitError, "limit", "x*x*x", ""),
    # --- tick periods --------------------------------------------------------------------------
    ("tick-1e99999999", rep("tick: 0.1 s", "tick: 1e99999999 s"), SpecLimitError, "limit", "tick:", "exponent"),
    ("tick-1e-99999999", rep("tick: 0.1 s", "tick: 1e-99999999 s"), SpecLimitError, "limit", "tick:", ""),
    ("tick-1e400", rep("tick: 0.1 s", "tick: 1e400 s"), SpecLimitError, "limit", "tick:", "float64"),
    ("tick-1e300", rep("tick: 0.1 s", "tick: 1e300 s"), SpecLimitError, "limit", "tick:", "3600"),
    ("tick-1e-9", rep("tick: 0.1 s", "tick: 1e-9 s"), SpecLimitError, "limit", "tick:", "1e-06"),
    ("tick-underscore-exponent", rep("tick: 0.1 s", "tick: 1e9_999_999 s"), SpecTypeError, "tick", "tick:", ""),
    # --- inlined expression size, depth and case nesting ---------------------------------------
    ("guard-reuse-24", guard_reuse(24), SpecLimitError, "limit", "  g11:", "inlined"),
    ("min-nest-24", min_nest(24), SpecLimitError, "limit", "min(vx, min(vx", "min/max/abs/if"),
    ("long-or-chain", rep(U1, "    expr: " + " or ".join(["reverse"] * 150) + "\n"),
     SpecLimitError, "limit", "reverse or reverse", "nested deeper"),
    ("guard-chain-150", rep("guards:\n", "guards:\n  h0: {expr: reverse}\n" + "".join(
        f"  h{k}: {{expr: h{k - 1} and reverse}}\n" for k in range(1, 150))),
     SpecLimitError, "limit", "  h100:", "nested"),
    # --- horizons and counter bounds in ticks (checker memory) ---------------------------------
    ("within-1000000", rep("within: 4 ticks", "within: 1000000 ticks"), SpecLimitError, "limit", "within: 1000000", ""),
    ("within-1001", rep("within: 4 ticks", "within: 1001 ticks"), SpecLimitError, "limit", "within: 1001", "1000"),
    ("T_stall-1e15", rep(T_STALL, "{value: 1000000000000000, unit: ticks, description: Maximum"),
     SpecLimitError, "limit", "T_stall:", "10000"),
    ("tick-literal-20000", rep("    when: stop_count > T_stall\n", "    when: stop_count > 20000 ticks\n"),
     SpecLimitError, "limit", "20000 ticks", "10000"),
    ("counter-init-1e6", rep('counter, description: "Stall', 'counter, init: 1000000, description: "Stall'),
     SpecLimitError, "limit", "stop_count:  ", "10000"),
    ("counter-assigned-const", rep("{set: {stop_count: 0}}", "{set: {stop_count: T_stall * 1000}}"),
     SpecLimitError, "limit", "T_stall * 1000", "21000"),
    ("counter-assigned-negative", rep("{set: {stop_count: 0}}", "{set: {stop_count: 0 - T_stall}}"),
     SpecTypeError, "range", "0 - T_stall", "negative"),
    # --- constant outputs outside their channel's range ----------------------------------------
    ("failsafe-out-of-range", rep(FAILSAFE, "set: {throttle: -5, brake: 2, steer: 9, reverse: false}"),
     SpecTypeError, "range", "throttle: -5", "[0, 1]"),
    ("output-out-of-range", rep("set: {throttle: 0}, description: Throttle cut", "set: {throttle: 1.5}"),
     SpecTypeError, "range", "  y2:", "1.5"),
    ("rule-channel-out-of-range", rep("{set: {stop_count: 0}}", "{set: {stop_count: 0, steer: -2 * theta_max}}"),
     SpecTypeError, "range", "-2 * theta_max", "-1.4"),
    # --- exact format field, strict tagged scalars -----------------------------------------------
    ("pss-true", rep("pss: 1\n", "pss: true\n"), SpecTypeError, "format", "pss: true", "format"),
    ("pss-quoted", rep("pss: 1\n", 'pss: "1"\n'), SpecTypeError, "format", "pss:", "format"),
    ("pss-float", rep("pss: 1\n", "pss: 1.0\n"), SpecTypeError, "format", "pss:", "format"),
    ("pss-hex", rep("pss: 1\n", "pss: 0x1\n"), SpecTypeError, "format", "pss:", "format"),
    ("bool-banana", rep(FAILSAFE, "set: {throttle: 0, brake: P_failsafe, steer: 0, reverse: !!bool banana}"),
     SpecSyntaxError, "yaml-tag", "banana", "banana"),
    ("null-foo", rep("description: Nominal policy reverse flag", "description: !!null foo"),
     SpecSyntaxError, "yaml-tag", "!!null foo", "null"),
    ("int-unicode-digits", rep("{value: 21, unit: ticks", "{value: !!int \u0661\u0662, unit: ticks"),
     SpecSyntaxError, "yaml-tag", "T_stall:", "integer"),
    ("float-inf-word", rep("{value: 2.0, unit: km/h", "{value: !!float inf, unit: km/h"),
     SpecSyntaxError, "yaml-tag", "v_stall:", "number"),
    ("unknown-tag", rep(FAILSAFE, "set: {throttle: 0, brake: P_failsafe, steer: 0, reverse: !foo false}"),
     SpecSyntaxError, "yaml-tag", "!foo", "not allowed"),
]


@pytest.mark.parametrize(
    ("text", "cls", "code", "marker", "fragment"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_limit_case_raises_spec_error_at_its_line_quickly(text, cls, code, marker, fragment):
    err, seconds = timed_load(text)
    assert seconds < HANG_GUARD_S, f"{seconds:.2f} s"
    assert isinstance(err, SpecError), "the spec was accepted"
    assert type(err) is cls, f"{type(err).__name__}: {err}"
    codes = {d.code for d in err.diagnostics}
    assert code in codes, str(err)
    first = next(d for d in err.diagnostics if d.code == code)
    assert first.file == "case.yaml" and first.col >= 1
    assert first.line == line_of(text, marker), str(err)
    if fragment:
        assert fragment in str(err), str(err)


def test_loading_is_linear_in_the_number_of_guards():
    """20 000 trivial guards (the reproducer: 28 s, from one ``splitlines()`` of the whole text
    per expression) load in a time linear in their number."""

    def spec(n: int) -> str:
        return rep("guards:\n", "guards:\n" + "".join(f"  q{i}: {{expr: brake > eps_f}}\n" for i in range(n)))

    def best(text: str, runs: int) -> float:
        times = []
        for _ in range(runs):
            t0 = time.perf_counter()
            pss_spec.load(text)
            times.append(time.perf_counter() - t0)
        return min(times)

    big = spec(20_000)
    assert 500_000 < len(big.encode()) < limits.MAX_FILE_BYTES
    small_s, big_s = best(spec(2_000), 3), best(big, 1)
    assert big_s < 15.0, f"{big_s:.2f} s"  # hang guard: ~2.5 s here; 26.5 s when quadratic
    assert big_s < 25 * small_s, (small_s, big_s)  # 10x the guards: ~10x the time (quadratic: ~100x)


def test_many_errors_stop_at_the_diagnostic_limit_quickly():
    guards = "".join(f"  q{i}: {{expr: brake > eps_{i}}}\n" for i in range(20_000))
    err, seconds = timed_load(rep("guards:\n", "guards:\n" + guards))
    assert seconds < 5 * HANG_GUARD_S, f"{seconds:.2f} s"
    assert isinstance(err, SpecLimitError)
    assert len(err.diagnostics) == limits.MAX_DIAGNOSTICS + 1
    assert any("stopped" in d.message for d in err.diagnostics)
    assert "did you mean 'eps_f'?" in str(err)


def test_guard_reuse_below_the_limit_is_accepted_and_runs():
    spec = pss_spec.load(guard_reuse(8))
    it = pss_spec.Interpreter(spec)
    inputs = {i.name: (False if i.type.base == "bool" else 0) for i in spec.inputs}
    t0 = time.perf_counter()
    it.step(inputs)
    assert time.perf_counter() - t0 < HANG_GUARD_S


def test_a_tick_evaluating_too_many_nodes_is_refused():
    """Each rule stays under MAX_EXPR_NODES; all together they pass MAX_TICK_NODES."""
    text = guard_reuse(9)  # g9: ~8 000 inlined nodes
    rules = "".join(f"  - id: X{i}\n    when: g9\n    do: [{{apply: y2}}]\n" for i in range(30))
    text = rep("rules:\n", "rules:\n" + rules, text)
    err, seconds = timed_load(text)
    assert seconds < HANG_GUARD_S
    assert isinstance(err, SpecLimitError)
    assert "a tick would evaluate more than" in str(err)


def test_oversized_file_is_refused_without_reading_it_whole(tmp_path):
    p = tmp_path / "big.yaml"
    with p.open("wb") as fh:
        fh.write(BASE.encode())
        fh.write(b"#" * (8 << 20))  # 8 MiB of comment
    t0 = time.perf_counter()
    with pytest.raises(SpecLimitError) as info:
        pss_spec.load(p)
    assert time.perf_counter() - t0 < HANG_GUARD_S
    assert "larger than" in str(info.value)


def test_with_parameters_bounds_values():
    spec = pss_spec.load(BASE)
    for values, fragment in (
        ({"Y_boundary": "1e308 km"}, "float64"),
        ({"T_stall": "20000 ticks"}, "10000"),
        ({"v_limit": "1e400 km/h"}, "float64"),
    ):
        with pytest.raises(SpecLimitError) as info:
            pss_spec.with_parameters(spec, values)
        assert fragment in str(info.value)


SPEC_FILES = sorted(pss_spec.SPECS_DIR.glob("*.yaml")) + sorted(
    (Path(__file__).parents[1] / "pss_check" / "specs").glob("*.yaml")
)


@pytest.mark.parametrize("path", SPEC_FILES, ids=lambda p: p.name)
def test_packaged_and_test_specs_stay_within_the_limits(path):
    spec = pss_spec.load(path)
    ticks = [p.value for p in spec.parameters if p.unit.dims[3]]
    ticks += [p.range[1] for p in spec.parameters if p.unit.dims[3] and p.range]
    assert max(ticks, default=0) <= limits.MAX_TICK_COUNT / 10
    assert max((p.within for p in spec.properties), default=0) <= limits.MAX_WITHIN_TICKS / 10
    assert limits.MIN_TICK_S <= spec.tick_s <= limits.MAX_TICK_S


def test_every_limit_is_in_the_docstring_table():
    for name in limits.__all__:
        assert f"``{name}``" in (limits.__doc__ or ""), name


# ---- derandomized fuzz slice -----------------------------------------------------------------

EXTREMES = [
    "1e400", "-1e400", BIG, "-" + BIG, INT30, "-0", "-0.0", ".nan", "nan", ".inf", "-.inf", "1e-400",
    "9007199254740993", "1e308", "1.7976931348623157e308", "0x" + "f" * 70, "0x" + "f" * 20, "1_000",
    "0b101", "1:30", "1e99999999", "1e-99999999", "0.0000000000000000000000000001", "3e-324", "017",
]
UNITS = ["km^9999", "m^9", "m*m*m*m*m*m*m*m*m", "1/s^-999", "km^8/mm^8*h^8/ms^8", "ticks^2", "s/ticks", "deg^-8"]
TAGS = ["!!bool banana", "!!int x", "!!float 1e400", "!!str 5", "!!null foo", "!!binary AAAA", "!foo bar",
        "!!python/object:os.system x", "!!int 0x" + "f" * 80, "!!float inf", "!!bool yes", "!!int 1_0"]
NUM_RE = re.compile(r"(?<![\w.])\d+(?:\.\d+)?(?![\w.])")
EXPR_RE = re.compile(r"(expr|when|if|trigger): (.+)")
FLIP_CHARS = ":{}[],!&*#'\"\n -09e.|>%@`\t\\"


def _mutate(rng: random.Random, text: str) -> str:
    kind = rng.randrange(9)
    if kind == 0:  # byte flips
        chars = list(text)
        for _ in range(rng.randint(1, 4)):
            chars[rng.randrange(len(chars))] = rng.choice(FLIP_CHARS)
        return "".join(chars)
    if kind == 1:  # numeric extremes
        ms = list(NUM_RE.finditer(text))
        if not ms:
            return text
        m = rng.choice(ms)
        return text[: m.start()] + rng.choice(EXTREMES) + text[m.end() :]
    if kind == 2:  # deep nesting of one expression
        ms = list(EXPR_RE.finditer(text))
        if not ms:
            return text
        m = rng.choice(ms)
        k = rng.choice([5, 30, 61, 101, 200])
        wrap = rng.choice([("not " * k, ""), ("(" * k, ")" * k), ("min(vx, " * k, ")" * k),
                           ("abs(" * k, ")" * k), (" or ".join(["reverse"] * k) + " or ", "")])
        return text[: m.start(2)] + wrap[0] + m.group(2) + wrap[1] + text[m.end(2) :]
    if kind == 3:  # guard reuse
        depth, uses = rng.randint(1, 30), rng.randint(1, 3)
        ok = "guards:\n" in text and "    when: u1\n" in text
        return guard_reuse(depth, uses, text) if ok else text
    if kind == 4:  # YAML anchors / aliases / merge keys
        choice = rng.randrange(4)
        if choice == 0:
            return text.replace("inputs:\n", "inputs: &in\n", 1).replace("derived:\n", "extra: *in\nderived:\n", 1)
        if choice == 1:
            text = text.replace("  v_stall:      {", "  v_stall: &v {", 1)
            return text.replace("  delta_x:      {", "  delta_x: *v\n  dx2: {", 1)
        if choice == 2:
            return text.replace("states:\n", "states: &s\n", 1) + "\nbomb: [" + ", ".join(["*s"] * 50) + "]\n"
        return text.replace("  z2: {", "  z2: {<<: {a: 1}, ", 1)
    if kind == 5:  # tags
        ms = list(re.finditer(r": ([^{}\[\],\n]+)", text))
        if not ms:
            return text
        m = rng.choice(ms)
        return text[: m.start(1)] + rng.choice(TAGS) + text[m.end(1) :]
    if kind == 6:  # units
        ms = list(re.finditer(r"unit: ([^,}\n]+)", text))
        if not ms:
            return text
        m = rng.choice(ms)
        return text[: m.start(1)] + rng.choice(UNITS) + text[m.end(1) :]
    if kind == 7:  # horizons, ticks
        return text.replace("within: 4 ticks", f"within: {rng.choice(['1000000', '-1', '1e3', '1000', BIG])} ticks", 1)
    # truncation / duplication of a slice
    a = rng.randrange(len(text))
    b = min(len(text), a + rng.randint(1, 400))
    return text[:a] + (text[a:b] * rng.randint(0, 3)) + text[b:]


def fuzz_case(seed: int) -> str:
    rng = random.Random(seed)
    text = BASE
    for _ in range(rng.randint(1, 3)):
        text = _mutate(rng, text)
    return text


def run_fuzz(n: int, seed0: int) -> dict[str, int]:
    counts: dict[str, int] = {}
    for seed in range(seed0, seed0 + n):
        text = fuzz_case(seed)
        try:
            out, seconds = timed_load(text, name="fuzz.yaml")
        except Exception as exc:  # anything but SpecError is a bug: name the seed to replay it
            raise AssertionError(f"seed {seed}: {type(exc).__name__}: {exc}") from exc
        assert seconds < HANG_GUARD_S, f"seed {seed}: {seconds:.2f} s"
        if isinstance(out, SpecError):
            assert out.diagnostics and all(d.line >= 1 and d.col >= 1 for d in out.diagnostics), seed
            kind = type(out).__name__
        else:
            assert isinstance(out, pss_spec.Spec), seed
            kind = "valid"
        counts[kind] = counts.get(kind, 0) + 1
    return counts


def test_fuzz_slice_gives_spec_error_or_a_valid_model():
    counts = run_fuzz(200, seed0=0)
    assert sum(counts.values()) == 200
    assert counts.get("SpecLimitError", 0) > 0 and counts.get("valid", 0) > 0, counts


@pytest.mark.slow
def test_fuzz_100k_gives_spec_error_or_a_valid_model():
    """100 000 cases, part of the thorough profile (about half an hour on 2 cores; the CI profile
    deselects it); PSS_LIMITS_FUZZ_CASES=N runs N instead."""
    n = int(os.environ.get("PSS_LIMITS_FUZZ_CASES", "100000"))
    counts = run_fuzz(n, seed0=1_000_000)
    assert sum(counts.values()) == n
