"""Export a spec's tick to TChecker's text format, with pss-check's input abstraction.

For ``tck-syntax`` and ``tck-reach``. The same finite model as :mod:`pss_check.export_uppaal` (and
:mod:`pss_check.export_promela`), as two finite-state processes without clocks (the tick is
discrete), synchronised on ``tick``:

* ``input`` picks the input class: one ``tick`` self-loop per class, setting the boolean ints of
  the atomic predicates that hold on the class's representative (the constant tables of the
  UPPAAL model; TChecker has no constant arrays). A class whose representative is invalid
  (fail-safe, state held) synchronises on ``hold`` instead, with a self-loop of ``shield`` that
  changes nothing;
* ``shield`` runs the rules: ``tick -> done`` (event ``tick``) is one ``do:`` statement with the
  shadow runs of the counters that come down from their cap, the rules, the property flags and
  the saturation, and it resets the atomic predicates to 0. TChecker applies the ``do:`` of
  synchronised edges one after the other in the order the processes are declared, ``input``
  first, so class choice and tick are one transition: the configurations at ``tick`` are the
  discrete states (plus one monitor counter per response property) and nothing is stored
  between the choice and the tick (the state-count test checks this against pss-check);
* ``done -> tick`` (``done`` committed): ``settle`` (no follow-up) and, for a saturated counter
  that came down from its cap, one ``saturate`` edge per value up to the cap ("every value up to
  cap follows": pss-check's rule); both reset the follow-up and property flags;
* ``done -> fail_<id>`` (``violate``) where an invariant or a response is violated in this tick,
  ``done -> reach_<id>`` (``witness``) where a reachable property holds: sink locations labelled
  with their own name, for ``tck-reach -a reach -l fail_<id>`` (REACHABLE false: the property
  holds; REACHABLE true for ``reach_<id>``: a witness exists).

Counters are bounded ints with the same saturation caps, a real ``value`` variable an index
into its finite value set, the working command and the mode are ``local`` variables of the
rules edge. TChecker's expressions have ``&&`` but no ``||`` and no negation of a conjunction,
so every boolean of the rules is an int term of value 0 or 1 (:class:`TCheckerExpr`: ``a * b``,
a sum ``> 0``, ``1 - a``, ``(if a < b then 1 else 0)``). Every name goes through
:func:`pss_spec.quoting.tchecker_id`, every comment through ``tchecker_comment`` and every
attribute value through ``tchecker_attr``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pss_spec.expr import BOOL
from pss_spec.model import Spec
from pss_spec.quoting import tchecker_attr, tchecker_comment, tchecker_id

from .export_common import (
    ExportError,
    PropertyTerm,
    atom_key,
    atom_order,
    channel_legend,
    class_inputs,
    follow_condition,
    main_run,
    mode_legend,
    num,
    prepared_model,
    property_terms,
    provenance,
    shadow_runs,
    state_decls,
    store_state,
    writer_factory,
)
from .export_promela import FALSE, TRUE, CaseVisitor, StmtWriter, TickModel
from .show import show

__all__ = ["TCheckerExpr", "export_tchecker"]

PROCESS = "shield"
INPUT = "input"
#: the locations of ``shield`` (fail_<id> and reach_<id> follow)
LOCATIONS = ("tick", "done")
EVENTS = ("tick", "hold", "settle", "saturate", "violate", "witness")
#: the range of a counter without a saturation cap (UPPAAL's default int)
INT_MIN, INT_MAX = -32768, 32767


class TCheckerExpr(CaseVisitor):
    """The TChecker backend of the expression AST: booleans are int terms valued 0 or 1.

    ``cond(x)`` gives the formula to put after ``if`` or in ``provided:`` for such a term (a
    comparison or a disjunction unwrapped, any other term as it is: non-zero is true)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._or_parts: dict[str, list[str]] = {}  # a disjunction term -> its 0/1 summands
        self._formula: dict[str, str] = {}  # a 0/1 term -> the same condition as a formula

    def ite(self, c: str, a: str, b: str) -> str:
        return f"(if {self.cond(c)} then {a} else {b})"

    def cond(self, x: str) -> str:
        return self._formula.get(x, x)

    def band(self, a: str, b: str) -> str:
        if a == FALSE or b == FALSE:
            return FALSE
        if a == TRUE:
            return b
        if b == TRUE:
            return a
        return f"({a} * {b})"

    def bor(self, a: str, b: str) -> str:
        if a == TRUE or b == TRUE:
            return TRUE
        if a == FALSE:
            return b
        if b == FALSE:
            return a
        parts = self._or_parts.get(a, [a]) + self._or_parts.get(b, [b])
        s = " + ".join(parts)
        out = f"(if {s} > 0 then 1 else 0)"
        self._or_parts[out] = parts
        self._formula[out] = f"{s} > 0"
        return out

    def bnot(self, a: str) -> str:
        if a == TRUE:
            return FALSE
        if a == FALSE:
            return TRUE
        return f"(1 - {a})"

    def compare(self, a: str, op: str, b: str) -> str:
        f = f"{a} {op} {b}"
        out = f"(if {f} then 1 else 0)"
        self._formula[out] = f
        return out


class TCheckerStmts(StmtWriter):
    """Statements of the rules edge: ``;``-terminated, ``if C then ... else ... end``."""

    vis: TCheckerExpr
    if_else, if_end, if_empty = "else", "end;", "nop;"

    def assign(self, target: str, value: str, boolean: bool = False) -> None:
        self.out(f"{target} = {value};")

    def if_open(self, c: str) -> list[str]:
        return [f"if {self.vis.cond(c)} then"]


@dataclass
class _Properties:
    """The property part of the rules edge and what it declares."""

    body: list[str] = field(default_factory=list)
    flags: list[tuple[str, str, int, str]] = field(default_factory=list)  # (name, kind, value between ticks, note)
    monitors: list[tuple[str, int, str]] = field(default_factory=list)  # (name, upper bound, note)
    checks: list[tuple[str, str, str]] = field(default_factory=list)  # (sink location, event, flag guard)


def _properties(terms: list[PropertyTerm], vis: TCheckerExpr) -> _Properties:
    """Per property a 0/1 flag (``ok_<id>``: still holds, ``hit_<id>``: holds in this tick), a
    monitor ``pend_<id>`` per response, and the guard of its edge to ``fail_<id>``/``reach_<id>``."""
    out = _Properties()
    for t in terms:
        p, e, i = t.prop, t.expr, tchecker_id(t.prop.id)
        if t.kind == "invariant":
            out.flags.append((f"ok_{i}", "ok", 1, f"invariant {p.id}: {p.description}"))
            out.body.append(f"  ok_{i} = {e};")
            out.checks.append((f"fail_{i}", "violate", f"ok_{i} == 0"))
        elif t.kind == "reachable":
            out.flags.append((f"hit_{i}", "hit", 0, f"reachable {p.id}: {p.description}"))
            out.body.append(f"  hit_{i} = {e};")
            out.checks.append((f"reach_{i}", "witness", f"hit_{i} == 1"))
        else:
            assert p.trigger is not None
            n = p.within
            out.monitors.append((f"pend_{i}", max(n, 1), f"response {p.id}: ticks left for the oldest obligation"))
            out.flags.append((f"ok_{i}", "ok", 1, f"response {p.id}: {show(p.trigger)} => within {n} ticks "
                                                  f"{show(p.expr)}"))
            out.body += _response_monitor(i, n, vis.cond(e), vis.cond(t.trigger), e)
            out.checks.append((f"fail_{i}", "violate", f"ok_{i} == 0"))
    return out


def _response_monitor(i: str, n: int, ec: str, tc: str, e: str) -> list[str]:
    """The monitor of the oldest pending obligation: discharged where ``ec`` holds, else counted
    down (``ok_<i> = 0`` at its end); a new obligation where ``tc`` holds and ``e`` does not."""
    return [f"  if pend_{i} > 0 && {ec} then",
            f"    pend_{i} = 0;",
            "  else",
            f"    if pend_{i} > 0 then",
            f"      if pend_{i} <= 1 then ok_{i} = 0; end;",
            f"      pend_{i} = (if pend_{i} > 1 then pend_{i} - 1 else 0);",
            "    end;",
            "  end;",
            f"  if pend_{i} == 0 && {tc} && {e} == 0 then",
            f"    {f'pend_{i} = {n};' if n > 0 else f'ok_{i} = 0;'}",
            "  end;"]


def _comment(text: str) -> str:
    return "# " + tchecker_comment(text)


def export_tchecker(spec: Spec, model: TickModel | None = None) -> str:
    """The TChecker model of ``spec`` (deterministic text; see the module docstring)."""
    m = prepared_model(spec, model)
    down = m.countdown_counters()
    vid = {v.name: tchecker_id(v.name) for v in spec.variables}
    cid = {c: tchecker_id(c) for c in spec.commands}
    ident = vid.__getitem__
    writer = writer_factory(m, TCheckerStmts, TCheckerExpr, ident, cid.__getitem__)

    # the rules edge first: it completes the atomic predicates and the channel tables
    body = shadow_runs(m, down, writer, ident, 1, lambda x, cap: f"if v_{x} == {cap} then", ("end;",))
    main = main_run(m, writer, ident, 1)
    body += main.lines
    body += [f"  hf_{vid[c]} = (if {follow_condition(vid[c], m.caps[c])} then 1 else 0);" for c in down]
    props = _properties(property_terms(spec, main.vis), main.vis)
    body += props.body
    body += store_state(spec, m.caps, ident, "  ", lambda x, cap: f"(if w_{x} > {cap} then {cap} else w_{x})")
    values = m.atom_values()
    anames = atom_order(values)
    body += [f"  {a} = 0;" for a in anames]
    local = _rules_locals(m, down, vid, cid)
    _check_names(anames + [f"v_{vid[v.name]}" for v in spec.variables] + [f"hf_{vid[c]}" for c in down]
                 + [f[0] for f in props.flags] + [mon[0] for mon in props.monitors] + local, props)
    rules = "\n".join([*(f"  local {n} = 0;" for n in local), *body])
    reset = "; ".join([f"hf_{vid[c]} = 0" for c in down] + [f"{f[0]} = {f[2]}" for f in props.flags])
    return "\n".join([*_header(m, anames), *_declarations(m, down, vid, cid, anames, props),
                      *_input_process(m, anames, values), *_shield_process(m, down, vid, props, rules, reset)]) + "\n"


def _rules_locals(m: TickModel, down: list[str], vid: dict[str, str], cid: dict[str, str]) -> list[str]:
    """The locals of the rules edge: working command, mode, working state, shadow state."""
    spec = m.spec
    local = [f"ch_{cid[c]}" for c in spec.commands] + ["mode"] + [f"w_{vid[v.name]}" for v in spec.variables]
    if down:
        local += [f"s_{vid[v.name]}" for v in spec.variables] + [f"p2_{vid[c]}" for c in down]
    return local


def _check_names(names: list[str], props: _Properties) -> None:
    """ExportError where two spec names, or two property ids, map to the same TChecker identifier."""
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ExportError(f"two spec names map to the same TChecker identifier: {', '.join(dup)}")
    sinks = [s for s, _e, _g in props.checks]
    if len(set(sinks)) != len(sinks) or set(sinks) & set(LOCATIONS):
        raise ExportError("two property ids map to the same TChecker location name")


def _header(m: TickModel, anames: list[str]) -> list[str]:
    spec = m.spec
    L = [_comment(provenance(spec, "TChecker")),
         "# generated by pss_check.export_tchecker with pss-check's input abstraction. Do not edit.",
         f"# {m.n_classes} input classes over {len(anames)} atomic predicates; {len(spec.variables)} state variables.",
         "# Check: tck-syntax -c FILE; tck-reach -a reach -l LABEL FILE (REACHABLE false for fail_<id>: the",
         "# property holds; REACHABLE true for reach_<id>: a witness exists). Configurations at location",
         "# 'tick' = reachable discrete states (with one monitor per response property).",
         "", f"system:{tchecker_id(spec.name)}", "",
         "# events: tick = class choice + rules (synchronised); hold = an invalid class; settle and",
         "# saturate end a tick; violate and witness lead to the property locations"]
    L += [f"event:{ev}" for ev in EVENTS if ev != "hold" or m.failsafe_classes]
    return L


def _declarations(m: TickModel, down: list[str], vid: dict[str, str], cid: dict[str, str], anames: list[str],
                  props: _Properties) -> list[str]:
    """The global variables (atoms, discrete state, monitors, follow-up and property flags), and a
    legend of the rules edge's locals."""
    spec = m.spec
    L = ["", "# atomic predicates: 1 where they hold on the chosen class's representative, 0 between ticks"]
    for a in anames:
        L += [_comment(f"{a}: {atom_key(m, a)}"), f"int:1:0:1:0:{a}"]
    L += ["", "# discrete state"]
    for d in state_decls(m):
        x, name = vid[d.var.name], d.var.name
        what = {"flag": f"flag {name}",
                "value": f"value {name}, an index into [{', '.join(num(v) for v in d.domain)}]",
                "saturated": f"counter {name}, saturated: {d.hi} means >= {d.hi}",
                "counter": f"counter {name} (not saturated)"}[d.kind]
        lo, hi = (INT_MIN, INT_MAX) if d.hi is None else (d.lo, d.hi)
        L += [_comment(f"v_{x}: {what}"), f"int:1:{lo}:{hi}:{d.init}:v_{x}"]
    for name, hi, note in props.monitors:
        L += [_comment(f"{name}: {note}"), f"int:1:0:{hi}:0:{name}"]
    L += ["", "# set by the rules, read at 'done', reset on the way back to 'tick'"]
    for c in down:
        L += [_comment(f"hf_{vid[c]}: {c} came down from its cap: every value up to it follows"),
              f"int:1:0:1:0:hf_{vid[c]}"]
    for name, _kind, init, note in props.flags:
        L += [_comment(f"{name}: {note}"), f"int:1:0:1:{init}:{name}"]
    L += ["", "# locals of the rules edge:"]
    for c in spec.commands:
        if spec.input_by_name[c].type == BOOL:
            L.append(_comment(f"  ch_{cid[c]}: working command {c}"))
        else:
            L.append(_comment(f"  ch_{cid[c]}: working command {c}, an index into [{channel_legend(m, c, num)}]"))
    L.append(_comment("  mode: " + mode_legend(spec)))
    L += ["#   w_<x>: the state being computed; s_<x>, p2_<x>: the shadow run from cap + 1", ""]
    return L


def _input_process(m: TickModel, anames: list[str], values: dict[str, np.ndarray]) -> list[str]:
    """``input``: one self-loop per class, setting the atoms that hold on its representative
    (``hold`` for an invalid one)."""
    fs = set(m.failsafe_classes)
    L = [f"process:{INPUT}", f"location:{INPUT}:pick{{initial:}}", "# input classes (representative inputs)"]
    for cl in m.ab.classes:
        j = cl.index
        L.append(_comment(f"class {j}: " + class_inputs(cl) + (" (invalid: fail-safe, state held)" if j in fs else "")))
        if j in fs:
            L.append(f"edge:{INPUT}:pick:pick:hold")
            continue
        ones = "; ".join(f"{a} = 1" for a in anames if values[a][j])
        L.append(f"edge:{INPUT}:pick:pick:tick" + (f"{{do:{tchecker_attr(ones)}}}" if ones else ""))
    L.append("")
    return L


def _shield_process(m: TickModel, down: list[str], vid: dict[str, str], props: _Properties, rules: str,
                    reset: str) -> list[str]:
    """``shield``: the rules edge ``tick -> done``, the end of the tick (settle, saturate) and the
    edges to the property locations."""
    sinks = [s for s, _e, _g in props.checks]
    L = [f"process:{PROCESS}", f"location:{PROCESS}:tick{{initial:}}", f"location:{PROCESS}:done{{committed:}}"]
    L += [f"location:{PROCESS}:{sink}{{labels:{tchecker_attr(sink)}}}" for sink in sinks]
    L += ["", f"sync:{INPUT}@tick:{PROCESS}@tick"]
    if m.failsafe_classes:
        L += [f"sync:{INPUT}@hold:{PROCESS}@hold", f"edge:{PROCESS}:tick:tick:hold"]
    L += ["", "# the rules of one tick", f"edge:{PROCESS}:tick:done:tick{{do:\n{tchecker_attr(rules)}\n}}", "",
          "# end of the tick: no follow-up, or a saturated counter that came down takes any value up to its cap",
          f"edge:{PROCESS}:done:tick:settle" + (f"{{do:{tchecker_attr(reset)}}}" if reset else "")]
    for c in down:
        x = vid[c]
        for val in range(1, m.caps[c] + 1):
            act = "; ".join([f"v_{x} = {val}", *([reset] if reset else [])])
            L.append(f"edge:{PROCESS}:done:tick:saturate{{provided:{tchecker_attr(f'hf_{x} == 1 && v_{x} < {val}')}"
                     f" : do:{tchecker_attr(act)}}}")
    if props.checks:
        L += ["", "# properties: a violation (fail_<id>) or a witness (reach_<id>) in this tick"]
        for (sink, ev, guard), p in zip(props.checks, m.spec.properties, strict=True):
            L += [_comment(f"{p.kind} {p.id}: {p.description}"),
                  f"edge:{PROCESS}:done:{sink}:{ev}{{provided:{tchecker_attr(guard)}}}"]
    return L
