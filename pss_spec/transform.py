"""Spec -> spec transformations: ablations and parameter changes, without copying YAML.

:func:`ablate` removes named rules, disables named guards (the guard reads ``false``), drops
named outputs (every ``apply`` of them is removed from the rule bodies) and named properties.
A name is an *ablation set* (:data:`ABLATION_SETS`: the paper's three component ablations), or
one element written ``rule:R7``, ``guard:u1``, ``output:y4``, ``property:speed_limit``; a bare
name is looked up as a set first, then among the rule ids, guards, outputs and properties
(a bare name that matches elements of two kinds is an error).

:func:`with_parameters` sets parameter values from text with units (``"5 km/h"``), parsed by
the spec language's own expression parser and unit checker, converted exactly into the
parameter's declared unit and checked against its declared range.

Both return a new :class:`~pss_spec.model.Spec` (the input is immutable) whose ``name``,
``description`` and ``sha256`` record the transformation; element locations still point into
the original file. Every mistake raises :class:`~pss_spec.errors.SpecError` with a location.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from fractions import Fraction

from .errors import Diagnostic, SpecError, SpecLimitError, SpecTypeError, suggest
from .expr import BOOL, Const, Convert, Expr, Neg
from .limits import MAX_INT, MAX_REAL, MAX_TICK_COUNT
from .model import Apply, If, Parameter, Spec, Stmt
from .parser import Source, parse_expr
from .resolve import Scope, resolve_expr

__all__ = ["ABLATION_SETS", "AblationSet", "ablate", "resolve_ablation", "with_parameters"]

KINDS = ("rule", "guard", "output", "property")


@dataclass(frozen=True)
class AblationSet:
    """A named group of spec elements removed together (one component of the supervisor).

    ``properties`` are the properties that state the removed component's own intention; they
    are dropped with it (absent ones are skipped: not every spec declares all of them).
    """

    description: str
    paper: str
    rules: tuple[str, ...] = ()
    guards: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    properties: tuple[str, ...] = ()


#: The paper's ablations (section "Ablation Study"), as elements of pss.yaml / pss_fixed.yaml.
ABLATION_SETS: dict[str, AblationSet] = {
    "target_alignment": AblationSet(
        "the terminal stop z4: u4's hysteresis counter and latch (R6, R6b), the stop output y4 (R7) "
        "and its hold timeout (R8)",
        "(i) w/o Target Alignment",
        rules=("R6", "R6b", "R7", "R8"), guards=("u4",), outputs=("y4",),
        properties=("stop_output", "stop_hold_bounded", "stop_latch_held", "stop_and_recovery"),
    ),
    "speed_limit": AblationSet(
        "kinematic regulation z2: the throttle cut y2 at v_limit (R1, guard u1)",
        "(ii) w/o Speed Limit",
        rules=("R1",), guards=("u1",), outputs=("y2",), properties=("speed_limit",),
    ),
    "geofencing": AblationSet(
        "boundary guarding z5 and forced recovery z6: the low-y edge counter, latch and brake "
        "(R9-R11, guard u5, output y5), the switch to recovery, its output and timeout (R12-R14, y6)",
        "(iii) w/o Geofencing",
        rules=("R9", "R10", "R11", "R12", "R13", "R14"), guards=("u5",), outputs=("y5", "y6"),
        properties=("edge_forces_reverse", "recovery_bounded", "edge_leads_to_recovery",
                    "recovery_returns_nominal", "recovery_ends", "stop_and_recovery"),
    ),
}




def _elements(spec: Spec) -> dict[str, set[str]]:
    return {
        "rule": {r.id for r in spec.rules},
        "guard": {g.name for g in spec.guards},
        "output": {o.name for o in spec.outputs},
        "property": {p.id for p in spec.properties},
    }


def resolve_ablation(spec: Spec, names: Iterable[str], *, origin: str = "<ablate>") -> dict[str, tuple[str, ...]]:
    """The elements that ``names`` denote in ``spec``: ``{kind: (name, ...)}`` for each kind
    of :data:`KINDS`, in the spec's order. Raises :class:`SpecError` for an unknown name; its
    diagnostic points at the name in the list (one name per line of the pseudo-file ``origin``)."""
    names = list(names)
    have = _elements(spec)
    chosen: dict[str, set[str]] = {k: set() for k in KINDS}
    source = "\n".join(names)
    for lineno, raw in enumerate(names, start=1):
        name = raw.strip()
        col = len(raw) - len(raw.lstrip()) + 1

        def _err(code: str, msg: str, hint: str = "", _line: int = lineno, _col: int = col) -> SpecError:
            return SpecTypeError([Diagnostic(origin, _line, _col, code, msg, hint=hint)], source)

        if name in ABLATION_SETS:
            s = ABLATION_SETS[name]
            for kind, items in (("rule", s.rules), ("guard", s.guards), ("output", s.outputs)):
                missing = [i for i in items if i not in have[kind]]
                if missing:
                    raise _err("ablate", f"ablation set '{name}' removes {kind} {', '.join(missing)}, which "
                               f"spec '{spec.name}' does not declare",
                               "the sets name elements of pss.yaml and pss_fixed.yaml; ablate this spec's own "
                               "elements by name (rule:ID, guard:NAME, output:NAME, property:ID)")
                chosen[kind].update(items)
            chosen["property"].update(p for p in s.properties if p in have["property"])
            continue
        kind, sep, elem = name.partition(":")
        if sep:
            if kind not in KINDS:
                raise _err("ablate", f"unknown element kind '{kind}' in '{name}'",
                           suggest(kind, KINDS) or f"use one of {', '.join(KINDS)}")
            if elem not in have[kind]:
                raise _err("ablate", f"spec '{spec.name}' has no {kind} '{elem}'", suggest(elem, have[kind]))
            chosen[kind].add(elem)
            continue
        kinds = [k for k in KINDS if name in have[k]]
        if not kinds:
            every = [*ABLATION_SETS, *(n for k in KINDS for n in have[k])]
            raise _err("ablate", f"unknown ablation '{name}': not a set ({', '.join(ABLATION_SETS)}), nor a "
                       f"rule, guard, output or property of spec '{spec.name}'", suggest(name, every))
        if len(kinds) > 1:
            raise _err("ablate", f"'{name}' names a {' and a '.join(kinds)}",
                       f"write one of {', '.join(f'{k}:{name}' for k in kinds)}")
        chosen[kinds[0]].add(name)
    order = {
        "rule": [r.id for r in spec.rules],
        "guard": [g.name for g in spec.guards],
        "output": [o.name for o in spec.outputs],
        "property": [p.id for p in spec.properties],
    }
    return {k: tuple(n for n in order[k] if n in chosen[k]) for k in KINDS}


def _drop_applies(body: tuple[Stmt, ...], outputs: set[str]) -> tuple[Stmt, ...]:
    out: list[Stmt] = []
    for st in body:
        if isinstance(st, Apply):
            if st.output not in outputs:
                out.append(st)
        elif isinstance(st, If):
            branches = tuple((c, _drop_applies(b, outputs)) for c, b in st.branches)
            out.append(replace(st, branches=branches, orelse=_drop_applies(st.orelse, outputs)))
        else:
            out.append(st)
    return tuple(out)


def _derived(spec: Spec, tag: str, note: str, **changes: object) -> Spec:
    digest = hashlib.sha256(f"{spec.sha256}\n{tag}".encode()).hexdigest()
    desc = f"{spec.description.rstrip()} [{note}]" if spec.description else f"[{note}]"
    return replace(spec, name=f"{spec.name}+{tag}", sha256=digest, description=desc, **changes)  # type: ignore[arg-type]


def ablate(spec: Spec, names: Iterable[str], *, origin: str = "<ablate>") -> Spec:
    """``spec`` without the named elements (see the module docstring for the names).

    Removed rules disappear from the tick; a disabled guard reads ``false`` wherever it is
    referenced; a removed output is never applied (its ``apply`` statements are dropped, the
    rest of those rules stays); removed properties are not checked. An empty ``names`` returns
    ``spec`` itself.
    """
    names = list(names)
    if not names:
        return spec
    sel = resolve_ablation(spec, names, origin=origin)
    rules_out, guards_off = set(sel["rule"]), set(sel["guard"])
    outputs_out, props_out = set(sel["output"]), set(sel["property"])
    rules = tuple(replace(r, body=_drop_applies(r.body, outputs_out)) for r in spec.rules if r.id not in rules_out)
    guards = tuple(
        replace(g, expr=Const(False, "false", line=g.expr.line, col=g.expr.col, ty=BOOL)) if g.name in guards_off else g
        for g in spec.guards
    )
    outputs = tuple(o for o in spec.outputs if o.name not in outputs_out)
    props = tuple(p for p in spec.properties if p.id not in props_out)
    removed = "; ".join(f"{k}s {', '.join(v)}" for k, v in sel.items() if v)
    tag = "ablate(" + ",".join(n.strip() for n in names) + ")"
    return _derived(spec, tag, f"ablated: {removed}", rules=rules, guards=guards, outputs=outputs, properties=props)


def _literal(e: Expr) -> tuple[Fraction | bool, Expr] | None:
    """The exact value of a (possibly negated) literal, and its typed node; None otherwise."""
    if isinstance(e, Const):
        if isinstance(e.value, bool):
            return e.value, e
        if isinstance(e.value, str):
            return None
        return (Fraction(e.text) if e.text else Fraction(e.value)), e
    if isinstance(e, Neg):
        inner = _literal(e.operand)
        if inner is None or isinstance(inner[0], bool):
            return None
        return -inner[0], e
    if isinstance(e, Convert):
        inner = _literal(e.operand)
        if inner is None or isinstance(inner[0], bool):
            return None
        return inner[0] * e.factor, e
    return None


def _short(exact: Fraction) -> str:
    text = str(exact)
    return text if len(text) <= 24 else f"~1e{len(str(abs(exact.numerator))) - len(str(exact.denominator))}"


def _text(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return v
    raise TypeError(f"a parameter value must be text, a number or a bool, not {type(v).__name__}")


def with_parameters(spec: Spec, values: Mapping[str, object], *, origin: str = "<parameters>") -> Spec:
    """``spec`` with the named parameters set to ``values`` (``{"v_limit": "5 km/h"}``).

    Each value is an expression of the spec language that is a literal, possibly negated:
    a number with a unit of the parameter's dimension (converted exactly into the declared
    unit: ``"5 km/h"``, ``"1.25 m/s"``), a bare number for a dimensionless parameter, ``0``
    for any, ``true``/``false`` for a bool. Tick counts must be whole and non-negative; every
    value must lie within the parameter's declared range. Errors are collected and raised as
    one :class:`SpecError` whose diagnostics point into the text ``NAME=VALUE`` (one line per
    parameter, in the order given) of the pseudo-file ``origin``.
    """
    items = [(str(k), _text(v)) for k, v in values.items()]
    if not items:
        return spec
    source = "\n".join(f"{k}={t}" for k, t in items)
    diags: list[Diagnostic] = []
    new: dict[str, float | int | bool] = {}
    by_name = spec.param_by_name
    for lineno, (name, text) in enumerate(items, start=1):
        col0 = len(name) + 2  # 1-based column of the value's first character

        def bad(code: str, msg: str, hint: str = "", col: int = col0, _line: int = lineno) -> None:
            diags.append(Diagnostic(origin, _line, col, code, msg, hint=hint))

        p = by_name.get(name)
        if p is None:
            bad("unknown-name", f"spec '{spec.name}' has no parameter '{name}'", suggest(name, by_name), col=1)
            continue
        lead = len(text) - len(text.lstrip())
        try:
            parsed = parse_expr(text.strip(), Source(origin, lineno, col0 + lead))
        except SpecError as exc:
            diags.extend(exc.diagnostics)
            continue
        typed = resolve_expr(parsed, Scope(origin, {}, what=f"value of '{name}'"), diags)
        if typed is None:
            continue
        lit = _literal(typed)
        if lit is None:
            bad("value", f"the value of '{name}' must be a literal (a number with its unit, or true/false)")
            continue
        value, node = lit
        ty = node.ty
        assert ty is not None
        declared = f"{p.loc.file}:{p.loc.line}"
        if p.type.base == "bool" or isinstance(value, bool):
            if p.type.base != "bool" or not isinstance(value, bool):
                bad("type", f"'{name}' is {p.type} but the value is {ty}", f"'{name}' is declared at {declared}")
                continue
            new[name] = value
            continue
        bare_zero = value == 0 and ty.unit.dimensionless
        if not bare_zero and not ty.unit.same_dimension(p.unit):
            if ty.unit.dimensionless:
                got, hint = "a bare number", f"write the number with its unit, e.g. '{text.strip()} {p.unit}'"
            else:
                got, hint = f"in {ty.unit} ({ty.unit.describe()})", f"'{name}' is declared in {p.unit} at {declared}"
            bad("unit", f"'{name}' is in {p.unit} ({p.unit.describe()}) but the value is {got}", hint)
            continue
        exact = value if bare_zero else value * ty.unit.factor_to(p.unit)
        if p.type.base == "int":
            if exact.denominator != 1:
                bad("type", f"'{name}' is a whole number of {p.unit} but the value is {float(exact):g} {p.unit}")
                continue
            if p.unit.dims[3] != 0 and exact < 0:
                bad("range", f"'{name}' is a duration in ticks and cannot be negative")
                continue
            if abs(exact) > (MAX_TICK_COUNT if p.unit.dims[3] != 0 else MAX_INT):
                what = f"{MAX_TICK_COUNT} ticks" if p.unit.dims[3] != 0 else "2^53"
                bad("limit", f"'{name}' = {_short(exact)} {p.unit} is beyond {what} (limit)")
                continue
            out: float | int = int(exact)
        else:
            if abs(exact) > MAX_REAL:
                bad("limit", f"'{name}' = {_short(exact)} {p.unit} is beyond the float64 range (limit)")
                continue
            out = float(exact)
        if p.range is not None and not (p.range[0] <= out <= p.range[1]):
            u = "" if p.unit.dimensionless else f" {p.unit}"
            bad("range", f"'{name}' = {out:g}{u} lies outside its admissible range "
                f"[{p.range[0]:g}, {p.range[1]:g}]{u}", f"the range is declared at {declared}")
            continue
        new[name] = out
    if diags:
        raise (SpecLimitError if any(d.code == "limit" for d in diags) else SpecTypeError)(diags, source)
    params: tuple[Parameter, ...] = tuple(replace(p, value=new[p.name]) if p.name in new else p
                                          for p in spec.parameters)
    shown = ", ".join(f"{k}={t.strip()}" for k, t in items)
    return _derived(spec, f"set({shown})", f"parameters set: {shown}", parameters=params)
