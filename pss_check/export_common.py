"""The skeleton the three checker exporters share (Promela, UPPAAL, TChecker), backend syntax aside.

Each exporter renders the same finite tick (:class:`pss_check.export_promela.TickModel`): the
shadow runs from ``cap + 1`` of the counters that can come down from their cap, the main run, the
follow-up flag ``hf_<c>`` ("every value up to cap follows"), the property terms, the saturation
of the stored state, and declarations of the atomic predicates, the discrete state and the
working command. What differs is the text around them; what is the same is here, once:

* :func:`prepared_model` -- the model of a spec, with at least one input class;
* :func:`shadow_runs`, :func:`main_run` -- the rules of one tick, in a backend's statement writer;
* :func:`follow_condition`, :func:`store_state` -- the follow-up flag and the stored state;
* :func:`property_terms` -- each property's expression (and trigger) as a backend boolean,
  in pss-check's order (the order in which the atomic predicates are numbered);
* :func:`state_decls`, :func:`channel_legend`, :func:`atom_order`, :func:`atom_key`,
  :func:`mode_legend`, :func:`class_inputs`, :func:`provenance` -- what the declarations say.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from pss_spec.expr import BOOL
from pss_spec.model import Property, Spec, Variable

from .show import show

if TYPE_CHECKING:
    from .engine.abstract import InputClass
    from .export_promela import CaseVisitor, StmtWriter, TickModel

__all__ = [
    "ExportError",
    "PropertyTerm",
    "StateDecl",
    "atom_key",
    "atom_order",
    "c_ident",
    "channel_legend",
    "class_inputs",
    "follow_condition",
    "main_run",
    "mode_legend",
    "num",
    "prepared_model",
    "property_terms",
    "provenance",
    "same_name",
    "shadow_runs",
    "state_decls",
    "store_state",
    "writer_factory",
]


class ExportError(Exception):
    """A construct that cannot appear in the finite model after abstraction."""


#: a backend's statement writer
W = TypeVar("W", bound="StmtWriter")


def num(x: Any) -> str:
    """A constant as the checkers write it: ``true``/``false``, a float's repr, an int."""
    if isinstance(x, bool):
        return "true" if x else "false"
    return repr(x) if isinstance(x, float) else str(x)


def c_ident(s: str) -> str:
    """A C-like identifier (Promela, UPPAAL): every character that is not alphanumeric becomes ``_``."""
    return "".join(ch if ch.isalnum() else "_" for ch in s)


def prepared_model(spec: Spec, model: TickModel | None) -> TickModel:
    """``model``, else the spec's :func:`~pss_check.export_promela.build_model`; ExportError without
    an input class."""
    from .export_promela import build_model  # the model is built there (it imports this module)

    m = model if model is not None else build_model(spec)
    if m.n_classes == 0:
        raise ExportError("the abstraction has no input class")
    return m


# ---- the rules of one tick ----------------------------------------------------------------------
def same_name(s: str) -> str:
    """The identity: Promela and UPPAAL keep the spec's variable names."""
    return s


def writer_factory(m: TickModel, stmts: Callable[[CaseVisitor], W], expr: type[CaseVisitor],
                   var: Callable[[str], str], chan: Callable[[str], str]) -> Callable[[str], W]:
    """``writer(prefix)``: a backend's statement writer ``stmts`` over its expression visitor
    ``expr``, where a state variable ``x`` is ``prefix + var(x)`` (its previous value ``v_`` +
    ``var(x)``) and a working command ``c`` is ``ch_`` + ``chan(c)``."""
    def writer(prefix: str) -> W:
        return stmts(expr(m, lambda n: prefix + var(n), lambda n: "v_" + var(n), lambda c: "ch_" + chan(c)))
    return writer


def shadow_runs(m: TickModel, down: Sequence[str], writer: Callable[[str], StmtWriter], ident: Callable[[str], str],
                depth: int, opener: Callable[[str, int], str], closer: Sequence[str]) -> list[str]:
    """Per counter ``c`` of ``down``: where ``v_c`` is at its cap, the tick run again from ``cap + 1``
    on the ``s_`` copy of the state, its result in ``p2_c``. ``opener(c, cap)`` opens the guarded
    block (``c`` through ``ident``), ``closer`` ends it. ``writer(prefix)``: a backend's statement
    writer whose state variables carry ``prefix``."""
    lines: list[str] = []
    for c in down:
        x, cap = ident(c), m.caps[c]
        w = writer("s_")
        w.depth = depth
        w.out(opener(x, cap))
        w.depth += 1
        for v in m.spec.variables:
            w.assign(f"s_{ident(v.name)}", f"v_{ident(v.name)}", v.type == BOOL)
        w.assign(f"s_{x}", str(cap + 1))
        w.tick()
        w.assign(f"p2_{x}", f"s_{x}")
        w.depth -= 1
        for s in closer:
            w.out(s)
        lines += w.lines
    return lines


def main_run(m: TickModel, writer: Callable[[str], W], ident: Callable[[str], str], depth: int) -> W:
    """The tick from the stored state ``v_`` into its working copy ``w_`` (the writer, for its
    lines and its expression visitor)."""
    w = writer("w_")
    w.depth = depth
    for v in m.spec.variables:
        w.assign(f"w_{ident(v.name)}", f"v_{ident(v.name)}", v.type == BOOL)
    w.tick()
    return w


def follow_condition(x: str, cap: int) -> str:
    """``hf_<x>``'s condition: the counter was at its cap and came down differently from ``cap + 1``
    (then every value up to the cap is a successor: pss-check's saturation rule)."""
    return f"v_{x} == {cap} && p2_{x} == w_{x} + 1 && w_{x} < {cap}"


def store_state(spec: Spec, caps: dict[str, int], ident: Callable[[str], str], indent: str,
                clamp: Callable[[str, int], str]) -> list[str]:
    """``v_<x> = w_<x>`` for every state variable, a saturated counter through ``clamp(x, cap)``."""
    out: list[str] = []
    for v in spec.variables:
        x = ident(v.name)
        value = clamp(x, caps[v.name]) if v.name in caps else f"w_{x}"
        out.append(f"{indent}v_{x} = {value};")
    return out


# ---- properties ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class PropertyTerm:
    """A property with its expression (``expr``) and, for a response, its trigger as backend booleans."""

    prop: Property
    expr: str
    trigger: str = ""

    @property
    def kind(self) -> str:
        return self.prop.kind


def property_terms(spec: Spec, vis: CaseVisitor) -> list[PropertyTerm]:
    """Every property of ``spec`` in order, its expression before its trigger (the atomic
    predicates are numbered in this order); ExportError on a kind the exporters do not know."""
    out: list[PropertyTerm] = []
    for p in spec.properties:
        e = vis.bool_of(p.expr)
        if p.kind in ("invariant", "reachable"):
            out.append(PropertyTerm(p, e))
        elif p.kind == "response":
            assert p.trigger is not None
            out.append(PropertyTerm(p, e, vis.bool_of(p.trigger)))
        else:  # pragma: no cover - the loader rejects other kinds
            raise ExportError(f"{p.loc}: property kind {p.kind!r}")
    return out


# ---- what the declarations say ------------------------------------------------------------------
@dataclass(frozen=True)
class StateDecl:
    """A state variable as a bounded integer: ``kind`` is ``flag``, ``value`` (an index into
    ``domain``), ``saturated`` (``hi`` means "hi or more") or ``counter`` (not saturated: no bounds)."""

    var: Variable
    kind: str
    lo: int
    hi: int | None
    init: int
    domain: tuple[Any, ...] = ()

    def legend(self, number: Callable[[Any], str]) -> str:
        """The comment of the Promela and UPPAAL declarations."""
        if self.kind == "flag":
            return "flag"
        if self.kind == "value":
            return f"value: index into [{', '.join(number(x) for x in self.domain)}]"
        if self.kind == "saturated":
            return f"counter, saturated: {self.hi} means >= {self.hi}"
        return "counter (not saturated)"


def state_decls(m: TickModel) -> list[StateDecl]:
    """The discrete state of the model, one declaration per state variable in spec order."""
    out: list[StateDecl] = []
    for v in m.spec.variables:
        if v.type == BOOL:
            out.append(StateDecl(v, "flag", 0, 1, int(bool(v.init))))
        elif v.kind == "value":
            dom = m.domains[v.name]
            out.append(StateDecl(v, "value", 0, len(dom) - 1, 0, tuple(dom)))
        elif v.name in m.caps:
            cap = m.caps[v.name]
            out.append(StateDecl(v, "saturated", 0, cap, min(int(v.init), cap)))
        else:
            out.append(StateDecl(v, "counter", 0, None, int(v.init)))
    return out


def channel_legend(m: TickModel, channel: str, number: Callable[[Any], str]) -> str:
    """What the indices of a numeric working command stand for: ``nominal`` (the input), then the
    constants (through ``number``) and expressions the rules write to it."""
    return ", ".join("nominal" if j == 0 else (number(x[1]) if x[0] == "k" else show(x[1]))
                     for j, x in enumerate(m.tables[channel]))


def atom_order(values: dict[str, np.ndarray]) -> list[str]:
    """The atomic predicates' names ``a0, a1, ...`` in their numeric order."""
    return sorted(values, key=lambda s: int(s[1:]))


def atom_key(m: TickModel, name: str) -> str:
    """The atomic predicate behind ``name``, as pss-check shows it."""
    return next(k for k, n in m.atom_names.items() if n == name)


def mode_legend(spec: Spec) -> str:
    """``0=z1, 1=z2, ...``: the mode variable's values."""
    return ", ".join(f"{i}={n}" for i, n in enumerate(spec.modes))


def class_inputs(cl: InputClass) -> str:
    """``name=value, ...``: the representative inputs of an input class."""
    return ", ".join(f"{k}={num(v)}" for k, v in cl.inputs.items())


def provenance(spec: Spec, what: str) -> str:
    """The first header line: which spec, which version, which hash (no timestamp)."""
    return f"{what} model of the PSS spec '{spec.name}' {spec.version} (sha256 {spec.sha256[:16]}),"
