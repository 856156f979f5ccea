"""Export a spec's tick to UPPAAL 4.x XML (``nta``), with pss-check's input abstraction.

The same finite model as :mod:`pss_check.export_promela`: a template ``Shield`` with the
location ``tick`` and one self-loop edge per tick that *selects* the input class
(``k : int[0,K-1]``) and calls ``tick(k)``; the atomic predicates are constant boolean tables
indexed by the class; counters are bounded ints ``int[0,cap]`` with the same saturation caps;
a real ``value`` variable is an index into its finite value set; the working command and the
mode are locals of ``tick``. Where a saturated counter can come down from its cap, the loop
goes through a committed location ``follow`` whose edges add pss-check's extra successors
("every value up to cap"). The rules are rendered by :class:`UppaalExpr`, the UPPAAL backend
of the same case expansion over the typed AST.

Properties become queries over booleans that ``tick`` sets (``A[] ok_<id>`` for invariants,
``E<> hit_<id>`` for reachability; responses get a monitor ``pend_<id>`` and ``A[] ok_<id>``).
No clocks: the tick is discrete.
"""

from __future__ import annotations

import numpy as np

from pss_spec.expr import BOOL
from pss_spec.model import Spec
from pss_spec.quoting import c_comment, xml_text

from .export_common import (
    PropertyTerm,
    atom_key,
    atom_order,
    c_ident,
    channel_legend,
    follow_condition,
    main_run,
    mode_legend,
    prepared_model,
    property_terms,
    provenance,
    same_name,
    shadow_runs,
    state_decls,
    store_state,
    writer_factory,
)
from .export_promela import FALSE, TRUE, CaseVisitor, StmtWriter, TickModel
from .show import show

__all__ = ["UppaalExpr", "export_uppaal"]


class UppaalExpr(CaseVisitor):
    """The UPPAAL backend of the expression AST (C-like: ``c ? a : b``)."""

    def ite(self, c: str, a: str, b: str) -> str:
        return f"({_b(c)} ? {a} : {b})"


def _b(s: str) -> str:
    return "true" if s == TRUE else ("false" if s == FALSE else s)


class UppaalStmts(StmtWriter):
    if_else, if_end = "} else {", "}"

    def assign(self, target: str, value: str, boolean: bool = False) -> None:
        self.out(f"{target} = {_b(value) if boolean else value};")

    def if_open(self, c: str) -> list[str]:
        return [f"if ({c}) {{"]


def export_uppaal(spec: Spec, model: TickModel | None = None) -> str:
    """The UPPAAL XML model of ``spec`` (deterministic text)."""
    m = prepared_model(spec, model)
    down = m.countdown_counters()
    writer = writer_factory(m, UppaalStmts, UppaalExpr, same_name, c_ident)

    body = shadow_runs(m, down, writer, same_name, 1, lambda x, cap: f"if (v_{x} == {cap}) {{", ("}",))
    main = main_run(m, writer, same_name, 1)
    body += main.lines
    body += [f"  hf_{c} = ({follow_condition(c, m.caps[c])});" for c in down]
    terms = property_terms(spec, main.vis)
    body += _property_updates(terms)
    body += store_state(spec, m.caps, same_name, "  ", lambda x, cap: f"w_{x} > {cap} ? {cap} : w_{x}")
    values = m.atom_values()  # the atoms are complete once the tick and the properties are rendered
    decl = "\n".join([*_globals(m, down, terms, values), "", *_tick_function(m, down, atom_order(values), body)])
    return "\n".join(_nta(m, down, decl + "\n", _queries(terms))) + "\n"


def _property_updates(terms: list[PropertyTerm]) -> list[str]:
    """What ``tick`` sets for the queries: ``ok_<id>``, ``hit_<id>``, a response's monitor ``pend_<id>``."""
    out: list[str] = []
    for t in terms:
        pid, e = c_ident(t.prop.id), _b(t.expr)
        if t.kind == "invariant":
            out.append(f"  ok_{pid} = {e};")
        elif t.kind == "reachable":
            out.append(f"  hit_{pid} = {e};")
        else:
            trig, n = _b(t.trigger), t.prop.within
            out += [f"  if (pend_{pid} > 0 && {e}) {{ pend_{pid} = 0; }}",
                    f"  else if (pend_{pid} > 0) {{ ok_{pid} = ok_{pid} && pend_{pid} > 1; "
                    f"pend_{pid} = pend_{pid} > 1 ? pend_{pid} - 1 : 0; }}",
                    f"  if (pend_{pid} == 0 && {trig} && !({e})) {{ ok_{pid} = ok_{pid} && {n} > 0; "
                    f"pend_{pid} = {max(n, 1) if n > 0 else 0}; }}"]
    return out


def _property_globals(terms: list[PropertyTerm]) -> list[str]:
    out: list[str] = []
    for t in terms:
        p, pid = t.prop, c_ident(t.prop.id)
        if t.kind == "invariant":
            out.append(f"bool ok_{pid} = true; // invariant {p.id}")
        elif t.kind == "reachable":
            out.append(f"bool hit_{pid} = false; // reachable {p.id}")
        else:
            out.append(f"int[0,{max(p.within, 1)}] pend_{pid} = 0; // response {p.id}: ticks left for the "
                       "oldest obligation")
            out.append(f"bool ok_{pid} = true;")
    return out


def _queries(terms: list[PropertyTerm]) -> list[tuple[str, str]]:
    """(formula, comment) per property: ``A[] ok_<id>`` (invariant, response), ``E<> hit_<id>``."""
    out: list[tuple[str, str]] = []
    for t in terms:
        p, pid = t.prop, c_ident(t.prop.id)
        if t.kind == "invariant":
            out.append((f"A[] ok_{pid}", c_comment(f"invariant {p.id}: {p.description}")))
        elif t.kind == "reachable":
            out.append((f"E<> hit_{pid}", c_comment(f"reachable {p.id}: {p.description}")))
        else:
            assert p.trigger is not None
            out.append((f"A[] ok_{pid}", f"response {p.id}: {show(p.trigger)} => within {p.within} ticks "
                        f"{show(p.expr)}"))
    return out


def _globals(m: TickModel, down: list[str], terms: list[PropertyTerm], values: dict[str, np.ndarray]) -> list[str]:
    """The global declarations: the atoms' tables per class, the discrete state, the follow-up
    flags and the property booleans."""
    spec = m.spec
    D = ["// " + c_comment(provenance(spec, "UPPAAL")),
         "// generated by pss_check.export_uppaal with pss-check's input abstraction. Do not edit.",
         f"const int K = {m.n_classes}; // input classes",
         "// atomic predicates: their value on each class representative"]
    for a in atom_order(values):
        vals = ", ".join("true" if x else "false" for x in values[a])
        D.append(f"const bool {a.upper()}[K] = {{{vals}}}; // {atom_key(m, a)}")
    if m.failsafe_classes:
        fs = set(m.failsafe_classes)
        D.append("const bool FSAFE[K] = {" + ", ".join("true" if k in fs else "false" for k in range(m.n_classes))
                 + "}; // invalid representative: fail-safe, state held")
    D.append("// discrete state")
    for d in state_decls(m):
        x = d.var.name
        if d.kind == "flag":
            D.append(f"bool v_{x} = {'true' if d.init else 'false'}; // {d.legend(repr)}")
        elif d.hi is None:
            D.append(f"int v_{x} = {d.init}; // {d.legend(repr)}")
        else:
            D.append(f"int[{d.lo},{d.hi}] v_{x} = {d.init}; // {d.legend(repr)}")
    D += [f"bool hf_{c} = false; // {c} came down from its cap: every value up to it follows" for c in down]
    return D + _property_globals(terms)


def _tick_function(m: TickModel, down: list[str], anames: list[str], body: list[str]) -> list[str]:
    """``void tick(int[0,K-1] k)``: the class's atoms, the locals (working command, mode, working
    and shadow state), then ``body``; nothing changes for an invalid class."""
    spec = m.spec
    D = ["void tick(int[0,K-1] k) {"]
    D += [f"  bool {a} = {a.upper()}[k];" for a in anames]
    for c in spec.commands:
        if spec.input_by_name[c].type == BOOL:
            D.append(f"  bool ch_{c_ident(c)}; // working command {c}")
        else:
            D.append(f"  int ch_{c_ident(c)}; // working command {c}: index into [{channel_legend(m, c, repr)}]")
    D.append("  int mode; // " + mode_legend(spec))
    D += [f"  {'bool' if v.type == BOOL else 'int'} w_{v.name};" for v in spec.variables]
    if down:
        D += [f"  {'bool' if v.type == BOOL else 'int'} s_{v.name};" for v in spec.variables]
        D += [f"  int p2_{c} = 0;" for c in down]
    if m.failsafe_classes:
        D.append("  if (FSAFE[k]) { return; }")
    return [*D, *body, "}"]


def _transition(source: str, target: str, *labels: tuple[str, str]) -> list[str]:
    return ["    <transition>", f'      <source ref="{source}"/>', f'      <target ref="{target}"/>',
            *(f'      <label kind="{kind}">{text}</label>' for kind, text in labels), "    </transition>"]


def _nta(m: TickModel, down: list[str], decl: str, queries: list[tuple[str, str]]) -> list[str]:
    """The XML document: the declarations, the template ``Shield`` (``tick``, and ``follow`` where a
    counter can come down from its cap), the system and the queries."""
    X = ['<?xml version="1.0" encoding="utf-8"?>',
         "<!DOCTYPE nta PUBLIC '-//Uppaal Team//DTD Flat System 1.1//EN' "
         "'http://www.it.uu.se/research/group/darts/uppaal/flat-1_2.dtd'>",
         "<nta>", f"  <declaration>{xml_text(decl)}</declaration>",
         "  <template>", "    <name>Shield</name>",
         '    <location id="id0" x="0" y="0">', "      <name>tick</name>", "    </location>"]
    if down:
        X += ['    <location id="id1" x="200" y="0">', "      <name>follow</name>", "      <committed/>",
              "    </location>"]
    X.append('    <init ref="id0"/>')
    X += _transition("id0", "id1" if down else "id0", ("select", f"k : int[0,{m.n_classes - 1}]"),
                     ("update", "tick(k)"))
    if down:
        reset = ", ".join(f"hf_{c} = false" for c in down)
        X += _transition("id1", "id0", ("update", xml_text(reset)))
        for c in down:
            X += _transition("id1", "id0", ("select", f"x : int[1,{m.caps[c]}]"),
                             ("guard", xml_text(f"hf_{c} && v_{c} < x")),
                             ("update", f"v_{c} = x, {xml_text(reset)}"))
    X += ["  </template>", "  <system>shield = Shield();\nsystem shield;</system>", "  <queries>",
          "    <query>", "      <formula>A[] not deadlock</formula>", "      <comment>the tick is total</comment>",
          "    </query>"]
    for f, c in queries:
        X += ["    <query>", f"      <formula>{xml_text(f)}</formula>", f"      <comment>{xml_text(c)}</comment>",
              "    </query>"]
    X += ["  </queries>", "</nta>"]
    return X
