"""Implementation of :mod:`tests.strategies` (see its docstring for the API)."""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Any

from hypothesis import strategies as st

from pss_spec.expr import Compare, Const, Convert, Expr, Name, walk
from pss_spec.model import If, Spec, Stmt

__all__ = ["discrete_states", "input_traces", "interesting_values", "spec_texts"]

# ---- random spec texts ------------------------------------------------------------------------

_REAL_INPUTS = {  # name: (unit, low, high)
    "r0": ("", -50.0, 50.0),
    "r1": ("", -20.0, 20.0),
    "r2": ("", -10.0, 10.0),  # wide enough for every constant an output may set (0.5, 2, c0, c1)
}


@st.composite
def _num(draw: st.DrawFn, depth: int, reals: list[str]) -> str:
    """A dimensionless real expression over the given real names."""
    if depth <= 0 or draw(st.integers(0, 3)) == 0:
        return draw(st.sampled_from([*reals, "0.5", "2", "c0", "c1"]))
    kind = draw(st.integers(0, 7))
    a = draw(_num(depth - 1, reals))
    b = draw(_num(depth - 1, reals))
    if kind == 0:
        return f"({a} + {b})"
    if kind == 1:
        return f"({a} - {b})"
    if kind == 2:
        return f"({a} * {b})"
    if kind == 3:
        return f"({a} / {b})"
    if kind == 4:
        return f"{draw(st.sampled_from(['min', 'max']))}({a}, {b})"
    if kind == 5:
        return f"{draw(st.sampled_from(['abs', 'sqrt']))}({a})"
    if kind == 6:
        return f"(-{a})"
    return f"(if {draw(_cmp(reals))} then {a} else {b})"


@st.composite
def _cmp(draw: st.DrawFn, reals: list[str]) -> str:
    op = draw(st.sampled_from(["<", "<=", ">", ">=", "==", "!="]))
    lhs = draw(st.sampled_from([*reals, "abs(r0)"]))
    rhs = draw(st.sampled_from(["c0", "c1", "0", "0.25"]))
    return f"{lhs} {op} {rhs}"


@st.composite
def _cond(draw: st.DrawFn, depth: int, reals: list[str], bools: list[str]) -> str:
    """A boolean expression (comparisons, unit-converted comparisons, trig, logic)."""
    if depth <= 0 or draw(st.integers(0, 2)) == 0:
        kind = draw(st.integers(0, 6))
        if kind == 0 and bools:
            return draw(st.sampled_from(bools))
        if kind == 1:
            return f"v {draw(st.sampled_from(['<', '>=']))} v_kmh"  # m/s against km/h: a Convert node
        if kind == 2:
            return f"{draw(st.sampled_from(['sin', 'cos']))}(ang) > c2"
        if kind == 3:
            return f"k {draw(st.sampled_from(['==', '>', '<=']))} {draw(st.integers(-1, 3))}"
        if kind == 4:
            return f"{draw(_num(1, reals))} {draw(st.sampled_from(['<', '>=']))} c0"
        return draw(_cmp(reals))
    op = draw(st.sampled_from(["and", "or", "implies", "not"]))
    a = draw(_cond(depth - 1, reals, bools))
    if op == "not":
        return f"not ({a})"
    b = draw(_cond(depth - 1, reals, bools))
    return f"({a}) {op} ({b})"


@st.composite
def _stmts(draw: st.DrawFn, depth: int, ctx: dict[str, Any]) -> list[str]:
    """YAML flow items of a statement list."""
    out: list[str] = []
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.integers(0, 5 if depth > 0 else 3))
        if kind == 0:
            out.append(f"{{apply: {draw(st.sampled_from(ctx['outputs']))}}}")
        elif kind == 1:
            c = draw(st.sampled_from(ctx["counters"]))
            step = draw(st.sampled_from(["+ 1 tick", "+ 1 tick", "- 1 tick"]))
            out.append(f"{{set: {{{c}: {c} {step}}}}}")
        elif kind == 2:
            c = draw(st.sampled_from(ctx["counters"]))
            out.append(f"{{set: {{{c}: 0}}}}")
        elif kind == 3:
            f = draw(st.sampled_from(ctx["flags"]))
            v = draw(st.sampled_from(["true", "false", f"'{draw(_cond(1, ctx['reals'], ctx['bools']))}'"]))
            out.append(f"{{set: {{{f}: {v}}}}}")
        elif kind == 4:
            out.append(f"{{set: {{hold: '{draw(_num(1, ctx['reals']))}'}}}}")
        else:
            cond = draw(_rule_cond(ctx))
            then = draw(_stmts(depth - 1, ctx))
            item = f"{{if: '{cond}', then: [{', '.join(then)}]"
            if draw(st.booleans()):
                item += f", else: [{', '.join(draw(_stmts(depth - 1, ctx)))}]"
            out.append(item + "}")
    return out


@st.composite
def _rule_cond(draw: st.DrawFn, ctx: dict[str, Any]) -> str:
    kind = draw(st.integers(0, 4))
    if kind == 0:
        return draw(st.sampled_from(ctx["guards"]))
    if kind == 1:
        c = draw(st.sampled_from(ctx["counters"]))
        return f"{c} {draw(st.sampled_from(['>', '>=', '==']))} {draw(st.sampled_from(['T0', 'T1', '0']))}"
    if kind == 2:
        return draw(st.sampled_from(ctx["flags"]))
    if kind == 3:
        return f"({draw(st.sampled_from(ctx['guards']))}) and not {draw(st.sampled_from(ctx['flags']))}"
    return draw(_cond(1, ctx["reals"], ctx["bools"]))


@st.composite
def spec_texts(draw: st.DrawFn, max_rules: int = 5) -> str:
    """A random small valid spec (YAML text)."""
    c0 = draw(st.sampled_from([0.0, 0.5, -1.0, 1.5, 10.0]))
    c1 = draw(st.sampled_from([0.1, 2.0, -0.25, 5.0]))
    c2 = draw(st.sampled_from([0.0, 0.5, -0.5]))
    t0 = draw(st.integers(0, 6))
    t1 = draw(st.integers(1, 12))
    vk = draw(st.sampled_from([7.5, 3.6, 18.0, 0.0]))
    n_counters = draw(st.integers(1, 3))
    n_flags = draw(st.integers(1, 2))
    counters = [f"n{i}" for i in range(n_counters)]
    flags = [f"f{i}" for i in range(n_flags)]
    reals = ["r0", "r1", "r2", "d0"]
    bools = ["b", "d1"]
    derived0 = draw(_num(2, ["r0", "r1", "r2"]))
    derived1 = draw(_cond(1, ["r0", "r1", "r2"], ["b"]))
    guards: dict[str, str] = {}
    for gi in range(draw(st.integers(1, 3))):
        gb = [*bools, *flags, *guards]
        guards[f"u{gi + 1}"] = draw(_cond(2, [*reals, "r2"], gb))
    outputs = {
        "y1": ("z1", "{}"),
        "y2": ("z2", f"{{r2: 'min(max({draw(_num(1, ['r2', 'd0', 'hold']))}, -10), 10)', "
                     f"b: {draw(st.sampled_from(['true', 'false']))}}}"),
        "y3": ("z3", f"{{r2: {draw(st.sampled_from(['0', 'c0', 'hold', '-r2']))}, "
                     # clamped: a constant expression outside the channel's range is a spec error
                     f"r0: 'min(max({draw(_num(1, ['r0', 'r2']))}, -50), 50)'}}"),
    }
    ctx = {"outputs": list(outputs), "counters": counters, "flags": flags, "guards": list(guards),
           "reals": reals, "bools": [*bools, *flags]}
    lines = [
        "pss: 1", "name: random", 'version: "0.0.1"', "tick: 0.1 s",
        "description: a random small spec for differential tests",
        "parameters:",
        f"  c0: {{value: {c0}}}", f"  c1: {{value: {c1}}}", f"  c2: {{value: {c2}}}",
        f"  v_kmh: {{value: {vk}, unit: km/h}}",
        f"  T0: {{value: {t0}, unit: ticks}}", f"  T1: {{value: {t1}, unit: ticks}}",
        "  P_fs: {value: 1.0}",
        "inputs:",
    ]
    for name, (unit, lo, hi) in _REAL_INPUTS.items():
        u = f", unit: {unit}" if unit else ""
        lines.append(f"  {name}: {{type: real{u}, range: [{lo}, {hi}]}}")
    lines += ["  v: {type: real, unit: m/s, range: [-10, 10]}",
              "  ang: {type: real, unit: deg, range: [-360, 360]}", "  k: {type: int, range: [-2, 5]}",
              "  b: {type: bool}"]
    lines += ["derived:", f"  d0: {{expr: '{derived0}'}}", f"  d1: {{expr: '{derived1}'}}"]
    lines.append("variables:")
    lines += [f"  {c}: {{type: counter}}" for c in counters]
    lines += [f"  {f}: {{type: flag}}" for f in flags]
    lines.append("  hold: {type: value, init: 0.25}")
    lines += ["commands: [r2, b, r0]", "states:", "  z1: {title: one}", "  z2: {title: two}",
              "  z3: {title: three}", "default_state: z1", "guards:"]
    lines += [f"  {g}: {{expr: '{e}', description: guard {g}}}" for g, e in guards.items()]
    lines.append("outputs:")
    lines += [f"  {o}: {{state: {s}, set: {a}}}" for o, (s, a) in outputs.items()]
    lines.append("rules:")
    for ri in range(draw(st.integers(1, max_rules))):
        lines.append(f"  - id: R{ri}")
        if draw(st.integers(0, 3)) > 0:
            lines.append(f"    when: '{draw(_rule_cond(ctx))}'")
            lines.append(f"    do: [{', '.join(draw(_stmts(1, ctx)))}]")
            if draw(st.booleans()):
                lines.append(f"    else: [{', '.join(draw(_stmts(1, ctx)))}]")
        else:
            lines.append(f"    do: [{', '.join(draw(_stmts(1, ctx)))}]")
    lines += ["failsafe:", "  set: {r2: 0, b: false, r0: P_fs}"]
    return "\n".join(lines) + "\n"


# ---- thresholds and traces --------------------------------------------------------------------


def _const_value(e: Expr, spec: Spec) -> float | None:
    """The value of a parameter-only expression, else None."""
    from pss_spec.interp import Interpreter

    if any(isinstance(n, Name) and n.kind != "param" for n in walk(e)):
        return None
    try:
        v = Interpreter(spec).eval(e)
    except Exception:  # pragma: no cover - parameter expressions evaluate
        return None
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def _all_exprs(spec: Spec) -> list[Expr]:
    out: list[Expr] = [d.expr for d in spec.derived] + [g.expr for g in spec.guards]

    def stmts(body: tuple[Stmt, ...]) -> None:
        for s in body:
            if isinstance(s, If):
                for c, b in s.branches:
                    out.append(c)
                    stmts(b)
                stmts(s.orelse)
            elif hasattr(s, "expr"):
                out.append(s.expr)

    for r in spec.rules:
        stmts(r.body)
    return out


def interesting_values(spec: Spec, exprs: list[Expr] | None = None) -> dict[str, list[Any]]:
    """Per input: values at and next to every threshold the spec compares against.

    Thresholds are the parameter-only sides of comparisons (and every real parameter and
    literal), also divided and multiplied by every unit-conversion factor in the spec so that
    a threshold on a derived signal (speed in km/h) maps back onto its inputs (m/s).
    With ``exprs``, only the thresholds of those expressions count (one guard's values).
    """
    factors = {Fraction(1)}
    thresholds: set[float] = {0.0}
    if exprs is None:
        for p in spec.parameters:
            if isinstance(p.value, (int, float)) and not isinstance(p.value, bool):
                thresholds.add(float(p.value))
    for e in _all_exprs(spec) if exprs is None else exprs:
        for n in walk(e):
            if isinstance(n, Convert):
                factors.add(n.factor)
            if isinstance(n, Const) and isinstance(n.value, (int, float)) and not isinstance(n.value, bool):
                thresholds.add(float(n.value))
            if isinstance(n, Compare):
                for side in (n.lhs, n.rhs):
                    v = _const_value(side, spec)
                    if v is not None:
                        thresholds.add(v)
    base: set[float] = set()
    for t in thresholds:
        for f in factors:
            for v in (t, t / float(f), t * float(f)):
                base.update((v, -v))
    out: dict[str, list[Any]] = {}
    for inp in spec.inputs:
        if inp.type.base == "bool":
            out[inp.name] = [False, True]
            continue
        assert inp.range is not None
        lo, hi = inp.range
        vals: set[float] = {lo, hi}
        for v in base:
            for w in (v, math.nextafter(v, math.inf), math.nextafter(v, -math.inf), v + 1e-3, v - 1e-3):
                if lo <= w <= hi:
                    vals.add(w)
        if inp.type.base == "int":
            out[inp.name] = sorted({round(v) for v in vals if lo <= round(v) <= hi})
        else:
            out[inp.name] = sorted(vals)
    return out


def _far_values(spec: Spec) -> dict[str, list[Any]]:
    """Per numeric input, values away from the small thresholds (so rare conjunctions happen)."""
    out: dict[str, list[Any]] = {}
    for inp in spec.inputs:
        if inp.type.base == "bool" or inp.range is None:
            continue
        lo, hi = inp.range
        vals = [lo + (hi - lo) * f for f in (0.05, 0.3, 0.5, 0.7, 0.95)]
        out[inp.name] = sorted({round(v) for v in vals} if inp.type.base == "int" else set(vals))
    return out


def _max_ticks(spec: Spec) -> int:
    ts = [int(p.value) for p in spec.parameters if p.type.base == "int" and not isinstance(p.value, bool)]
    return max([*ts, 3])


def _bad_value(inp: Any) -> st.SearchStrategy[Any]:
    if inp.type.base == "bool":
        return st.sampled_from([2, 0.5, float("nan")])
    lo, hi = inp.range
    bad = [float("nan"), float("inf"), -float("inf"), hi + 1.0, lo - 1.0, math.nextafter(hi, math.inf)]
    if inp.type.base == "int":
        bad.append(lo + 0.5)
    return st.sampled_from(bad)


def _guard_inputs(spec: Spec) -> list[tuple[tuple[str, ...], tuple[Expr, ...]]]:
    """Per guard (and per rule condition), the inputs it reads, through derived signals and
    other guards (a command channel counts as the input of the same name: the nominal command),
    with the expressions read on the way (whose thresholds are that guard's interesting values)."""
    derived = {d.name: d.expr for d in spec.derived}
    guards = {g.name: g.expr for g in spec.guards}
    inputs = {i.name for i in spec.inputs}

    def reads(e: Expr, seen: frozenset[str], exprs: list[Expr]) -> set[str]:
        exprs.append(e)
        out: set[str] = set()
        for n in walk(e):
            if not isinstance(n, Name) or n.name in seen:
                continue
            if n.kind in ("input", "raw", "channel") and n.name in inputs:
                out.add(n.name)
            elif n.kind == "derived" and n.name in derived:
                out |= reads(derived[n.name], seen | {n.name}, exprs)
            elif n.kind == "guard" and n.name in guards:
                out |= reads(guards[n.name], seen | {n.name}, exprs)
        return out

    conds: list[Expr] = list(guards.values())
    stack: list[Stmt] = [st_ for r in spec.rules for st_ in r.body]
    while stack:
        s = stack.pop()
        if isinstance(s, If):
            for cond, body in s.branches:
                conds.append(cond)
                stack.extend(body)
            stack.extend(s.orelse)
    found: dict[tuple[str, ...], tuple[Expr, ...]] = {}
    for e in conds:
        exprs: list[Expr] = []
        names = tuple(sorted(reads(e, frozenset(), exprs)))
        if names and names not in found:
            found[names] = tuple(exprs)
    return sorted(found.items(), key=lambda kv: kv[0])


@st.composite
def input_traces(draw: st.DrawFn, spec: Spec, max_segments: int = 8, invalid: bool = True,
                 max_dwell: int | None = None) -> list[dict[str, Any]]:
    """A trace that moves between threshold values and dwells on each for a while.

    A trace picks up to five "active" inputs; the others keep a base value (0, or a threshold
    value). Each segment changes one to three active inputs (a random walk over
    :func:`interesting_values`, mixed with values far from the thresholds)
    and holds the vector for 1..(largest tick parameter + 3) ticks, so counters reach and
    pass their limits. With ``invalid``, a few ticks carry NaN/inf/out-of-range values.
    """
    values = interesting_values(spec)
    far = _far_values(spec)
    pick = {n: st.one_of(st.sampled_from(v), st.sampled_from(far[n])) if n in far else st.sampled_from(v)
            for n, v in values.items()}
    dwell_max = max_dwell if max_dwell is not None else _max_ticks(spec) + 3

    def quiet(inp: Any) -> Any:
        """The resting value: False, 0.0 for reals, 1 for ints (0 is often special), else ``low``."""
        if inp.type.base == "bool":
            return False
        lo, hi = inp.range
        if inp.type.base == "int":
            return 1 if lo <= 1 <= hi else int(lo)
        return 0.0 if lo <= 0 <= hi else lo

    names = [i.name for i in spec.inputs]
    # a few inputs move; the others stay at a base value (quiet, or a threshold value)
    focus = _guard_inputs(spec)
    focused = bool(focus) and draw(st.booleans())
    # the resting inputs are quiet three times in four; when one guard is in focus, half of them
    # (quiet values satisfy other guards: x == x_goal at 0 latches the stop and forces reverse)
    quiet_odds = 1 if focused else 3
    cur = {i.name: quiet(i) if draw(st.integers(0, quiet_odds)) else draw(pick[i.name]) for i in spec.inputs}
    if focused:
        # every input one guard reads moves together, on that guard's own thresholds, so
        # conjunctions (u5: y, vy and reverse at once) come true for whole dwells, not by the
        # luck of five independent picks among every threshold of the spec
        names_in_focus, exprs_in_focus = draw(st.sampled_from(focus))
        active = list(names_in_focus)
        own = interesting_values(spec, list(exprs_in_focus))
        pick = {**pick, **{n: st.sampled_from(own[n]) for n in active}}
    else:
        active = draw(st.lists(st.sampled_from(names), min_size=1, max_size=min(5, len(names)), unique=True))
    trace: list[dict[str, Any]] = []
    for _ in range(draw(st.integers(1, max_segments))):
        for name in draw(st.lists(st.sampled_from(active), min_size=1, max_size=3)):
            cur[name] = draw(pick[name])
        dwell = draw(st.one_of(st.integers(1, 3), st.integers(1, dwell_max)))
        for _ in range(dwell):
            tick = dict(cur)
            if invalid and draw(st.integers(0, 40)) == 0:
                inp = draw(st.sampled_from(spec.inputs))
                tick[inp.name] = draw(_bad_value(inp))
            trace.append(tick)
    return trace


@st.composite
def discrete_states(draw: st.DrawFn, spec: Spec) -> dict[str, Any]:
    """An arbitrary discrete state: counters 0..(largest tick parameter + 3), any flags/values."""
    top = _max_ticks(spec) + 3
    out: dict[str, Any] = {}
    for v in spec.variables:
        if v.kind == "counter":
            out[v.name] = draw(st.integers(0, top))
        elif v.kind == "flag":
            out[v.name] = draw(st.booleans())
        else:
            out[v.name] = draw(st.sampled_from([0.0, -0.7, 0.7, 0.25, 1.5]))
    return out
