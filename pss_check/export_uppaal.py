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

from collections.abc import Callable

from pss_spec.expr import BOOL
from pss_spec.model import Spec
from pss_spec.quoting import c_comment, xml_text

from .export_promela import (
    FALSE,
    TRUE,
    CaseVisitor,
    ExportError,
    StmtWriter,
    TickModel,
    build_model,
)
from .show import show

__all__ = ["UppaalExpr", "export_uppaal"]


class UppaalExpr(CaseVisitor):
    """The UPPAAL backend of the expression AST (C-like: ``c ? a : b``)."""

    def ite(self, c: str, a: str, b: str) -> str:
        return f"({_b(c)} ? {a} : {b})"


def _b(s: str) -> str:
    return "true" if s == TRUE else ("false" if s == FALSE else s)


class UppaalStmts(StmtWriter):
    def assign(self, target: str, value: str, boolean: bool = False) -> None:
        self.out(f"{target} = {_b(value) if boolean else value};")

    def if_chain(self, branches: list[tuple[str, Callable[[], None]]], orelse: Callable[[], None]) -> None:
        if not branches:
            orelse()
            return
        (c, run), rest = branches[0], branches[1:]
        if c == TRUE:
            run()
            return
        if c == FALSE:
            self.if_chain(rest, orelse)
            return
        self.out(f"if ({c}) {{")
        self.depth += 1
        run()
        self.depth -= 1
        self.out("} else {")
        self.depth += 1
        self.if_chain(rest, orelse)
        self.depth -= 1
        self.out("}")


def _id(s: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in s)


def export_uppaal(spec: Spec, model: TickModel | None = None) -> str:
    """The UPPAAL XML model of ``spec`` (deterministic text)."""
    m = model if model is not None else build_model(spec)
    K = m.n_classes
    if K == 0:
        raise ExportError("the abstraction has no input class")
    caps = m.caps
    down = m.countdown_counters()

    def vis(prefix: str) -> UppaalExpr:
        return UppaalExpr(m, lambda n: prefix + n, lambda n: "v_" + n, lambda c: "ch_" + _id(c))

    body: list[str] = []
    for c in down:
        w = UppaalStmts(vis("s_"))
        w.depth = 1
        w.out(f"if (v_{c} == {caps[c]}) {{")
        w.depth += 1
        for v in spec.variables:
            w.assign(f"s_{v.name}", f"v_{v.name}", v.type == BOOL)
        w.assign(f"s_{c}", str(caps[c] + 1))
        w.tick()
        w.assign(f"p2_{c}", f"s_{c}")
        w.depth -= 1
        w.out("}")
        body += w.lines
    main = UppaalStmts(vis("w_"))
    main.depth = 1
    for v in spec.variables:
        main.assign(f"w_{v.name}", f"v_{v.name}", v.type == BOOL)
    main.tick()
    body += main.lines
    for c in down:
        body.append(f"  hf_{c} = (v_{c} == {caps[c]} && p2_{c} == w_{c} + 1 && w_{c} < {caps[c]});")
    pv = vis("w_")
    queries: list[tuple[str, str]] = []
    gdecl: list[str] = []
    for p in spec.properties:
        pid = _id(p.id)
        e = _b(pv.bool_of(p.expr))
        if p.kind == "invariant":
            gdecl.append(f"bool ok_{pid} = true; // invariant {p.id}")
            body.append(f"  ok_{pid} = {e};")
            queries.append((f"A[] ok_{pid}", c_comment(f"invariant {p.id}: {p.description}")))
        elif p.kind == "reachable":
            gdecl.append(f"bool hit_{pid} = false; // reachable {p.id}")
            body.append(f"  hit_{pid} = {e};")
            queries.append((f"E<> hit_{pid}", c_comment(f"reachable {p.id}: {p.description}")))
        elif p.kind == "response":
            assert p.trigger is not None
            trig = _b(pv.bool_of(p.trigger))
            n = p.within
            gdecl.append(f"int[0,{max(n, 1)}] pend_{pid} = 0; // response {p.id}: ticks left for the oldest obligation")
            gdecl.append(f"bool ok_{pid} = true;")
            body += [f"  if (pend_{pid} > 0 && {e}) {{ pend_{pid} = 0; }}",
                     f"  else if (pend_{pid} > 0) {{ ok_{pid} = ok_{pid} && pend_{pid} > 1; "
                     f"pend_{pid} = pend_{pid} > 1 ? pend_{pid} - 1 : 0; }}",
                     f"  if (pend_{pid} == 0 && {trig} && !({e})) {{ ok_{pid} = ok_{pid} && {n} > 0; "
                     f"pend_{pid} = {max(n, 1) if n > 0 else 0}; }}"]
            queries.append((f"A[] ok_{pid}", f"response {p.id}: {show(p.trigger)} => within {n} ticks {show(p.expr)}"))
    for v in spec.variables:
        if v.name in caps:
            body.append(f"  v_{v.name} = w_{v.name} > {caps[v.name]} ? {caps[v.name]} : w_{v.name};")
        elif v.type == BOOL:
            body.append(f"  v_{v.name} = w_{v.name};")
        else:
            body.append(f"  v_{v.name} = w_{v.name};")
    values = m.atom_values()
    anames = sorted(values, key=lambda s: int(s[1:]))

    D: list[str] = []
    head = f"UPPAAL model of the PSS spec '{spec.name}' {spec.version} (sha256 {spec.sha256[:16]}),"
    D.append("// " + c_comment(head))
    D.append("// generated by pss_check.export_uppaal with pss-check's input abstraction. Do not edit.")
    D.append(f"const int K = {K}; // input classes")
    D.append("// atomic predicates: their value on each class representative")
    for a in anames:
        key = next(k for k, n in m.atom_names.items() if n == a)
        vals = ", ".join("true" if x else "false" for x in values[a])
        D.append(f"const bool {a.upper()}[K] = {{{vals}}}; // {key}")
    if m.failsafe_classes:
        fs = set(m.failsafe_classes)
        D.append("const bool FSAFE[K] = {" + ", ".join("true" if k in fs else "false" for k in range(K))
                 + "}; // invalid representative: fail-safe, state held")
    D.append("// discrete state")
    for v in spec.variables:
        if v.type == BOOL:
            D.append(f"bool v_{v.name} = {'true' if v.init else 'false'}; // flag")
        elif v.kind == "value":
            dom = m.domains[v.name]
            D.append(f"int[0,{len(dom) - 1}] v_{v.name} = 0; // value: index into "
                     f"[{', '.join(repr(x) for x in dom)}]")
        elif v.name in caps:
            D.append(f"int[0,{caps[v.name]}] v_{v.name} = {min(int(v.init), caps[v.name])}; "
                     f"// counter, saturated: {caps[v.name]} means >= {caps[v.name]}")
        else:
            D.append(f"int v_{v.name} = {int(v.init)}; // counter (not saturated)")
    for c in down:
        D.append(f"bool hf_{c} = false; // {c} came down from its cap: every value up to it follows")
    D += gdecl
    D.append("")
    D.append("void tick(int[0,K-1] k) {")
    for a in anames:
        D.append(f"  bool {a} = {a.upper()}[k];")
    for c in spec.commands:
        if spec.input_by_name[c].type == BOOL:
            D.append(f"  bool ch_{_id(c)}; // working command {c}")
        else:
            desc = ", ".join("nominal" if j == 0 else (repr(x[1]) if x[0] == "k" else show(x[1]))
                             for j, x in enumerate(m.tables[c]))
            D.append(f"  int ch_{_id(c)}; // working command {c}: index into [{desc}]")
    D.append("  int mode; // " + ", ".join(f"{i}={n}" for i, n in enumerate(spec.modes)))
    for v in spec.variables:
        D.append(f"  {'bool' if v.type == BOOL else 'int'} w_{v.name};")
    if down:
        for v in spec.variables:
            D.append(f"  {'bool' if v.type == BOOL else 'int'} s_{v.name};")
        for c in down:
            D.append(f"  int p2_{c} = 0;")
    if m.failsafe_classes:
        D.append("  if (FSAFE[k]) { return; }")
    D += body
    D.append("}")
    decl = "\n".join(D) + "\n"

    X: list[str] = []
    X.append('<?xml version="1.0" encoding="utf-8"?>')
    X.append("<!DOCTYPE nta PUBLIC '-//Uppaal Team//DTD Flat System 1.1//EN' "
             "'http://www.it.uu.se/research/group/darts/uppaal/flat-1_2.dtd'>")
    X.append("<nta>")
    X.append(f"  <declaration>{xml_text(decl)}</declaration>")
    X.append("  <template>")
    X.append("    <name>Shield</name>")
    X.append('    <location id="id0" x="0" y="0">')
    X.append("      <name>tick</name>")
    X.append("    </location>")
    if down:
        X.append('    <location id="id1" x="200" y="0">')
        X.append("      <name>follow</name>")
        X.append("      <committed/>")
        X.append("    </location>")
    X.append('    <init ref="id0"/>')
    X.append("    <transition>")
    X.append('      <source ref="id0"/>')
    X.append(f'      <target ref="{"id1" if down else "id0"}"/>')
    X.append(f'      <label kind="select">k : int[0,{K - 1}]</label>')
    X.append('      <label kind="update">tick(k)</label>')
    X.append("    </transition>")
    if down:
        reset = ", ".join(f"hf_{c} = false" for c in down)
        X.append("    <transition>")
        X.append('      <source ref="id1"/>')
        X.append('      <target ref="id0"/>')
        X.append(f'      <label kind="update">{xml_text(reset)}</label>')
        X.append("    </transition>")
        for c in down:
            X.append("    <transition>")
            X.append('      <source ref="id1"/>')
            X.append('      <target ref="id0"/>')
            X.append(f'      <label kind="select">x : int[1,{caps[c]}]</label>')
            X.append(f'      <label kind="guard">{xml_text(f"hf_{c} && v_{c} < x")}</label>')
            X.append(f'      <label kind="update">v_{c} = x, {xml_text(reset)}</label>')
            X.append("    </transition>")
    X.append("  </template>")
    X.append("  <system>shield = Shield();\nsystem shield;</system>")
    X.append("  <queries>")
    X.append("    <query>")
    X.append("      <formula>A[] not deadlock</formula>")
    X.append("      <comment>the tick is total</comment>")
    X.append("    </query>")
    for f, c in queries:
        X.append("    <query>")
        X.append(f"      <formula>{xml_text(f)}</formula>")
        X.append(f"      <comment>{xml_text(c)}</comment>")
        X.append("    </query>")
    X.append("  </queries>")
    X.append("</nta>")
    return "\n".join(X) + "\n"
