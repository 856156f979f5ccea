"""Findings (diagnostics as data) and the texts they are written with: inputs, states, tick tables."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from pss_spec.model import Loc, Spec

from .engine.abstract import Abstraction
from .engine.explore import Graph
from .props import Tick, replay

__all__ = ["Finding", "class_trace", "fmt_inputs", "fmt_state", "graph_trace", "num", "spec_loc", "trace_table"]


@dataclass
class Finding:
    severity: str  # error | warning | note
    code: str
    message: str
    loc: Loc
    details: list[str] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)

    def sort_key(self) -> tuple[int, int, str]:
        return (self.loc.line, self.loc.col, self.code)


def spec_loc(spec: Spec) -> Loc:
    """The spec's first line: where findings about the whole spec point."""
    return Loc(spec.file, 1, 1)


def num(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def fmt_inputs(spec: Spec, inp: dict[str, Any]) -> str:
    parts = []
    for i in spec.inputs:
        v = inp[i.name]
        u = "" if i.type.unit.dimensionless else f" {i.type.unit}"
        parts.append(f"{i.name}={num(v)}{u}")
    return ", ".join(parts)


def fmt_state(st: dict[str, Any]) -> str:
    return ", ".join(f"{k}={num(v)}" for k, v in st.items())


def trace_table(spec: Spec, trace: list[Tick]) -> list[str]:
    """Tick-by-tick table: inputs, discrete state after the tick, outputs and mode."""
    rows = []
    for i, t in enumerate(trace):
        changed = {k: v for k, v in t.after.items() if t.before.get(k) != v}
        outs = ", ".join(f"{c}={num(t.outputs[c])}" for c in spec.commands)
        rows.append(f"  tick {i + 1}: inputs[{fmt_inputs(spec, t.inputs)}]")
        rows.append(f"          -> mode={t.outputs['mode']} out[{outs}] state changes[{fmt_state(changed)}]")
    return rows


def class_trace(ab: Abstraction, classes: list[int]) -> list[Tick]:
    """Input classes from reset, replayed through the reference interpreter."""
    return replay(ab.spec, [dict(ab.classes[c].inputs) for c in classes])


def graph_trace(g: Graph, ab: Abstraction, node: int, cls: int | None = None) -> list[Tick]:
    """The search's shortest path to ``node`` (then class ``cls``), replayed from reset."""
    steps = [*g.path(node)] + ([(node, cls)] if cls is not None else [])
    return class_trace(ab, [c for _n, c in steps])
