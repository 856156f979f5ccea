"""Run the interpreter, the generated scalar shields and one generated batch shield side by side."""

from __future__ import annotations

import functools
import math
import types
from typing import Any

import numpy as np

import pss_codegen
import pss_spec
from pss_spec.model import Spec


@functools.lru_cache(maxsize=64)
def built(text: str) -> tuple[Spec, types.ModuleType]:
    spec = pss_spec.load(text)
    return spec, pss_codegen.build(spec)


def same(a: Any, b: Any) -> bool:
    """Equal values, bit for bit for floats (NaN == NaN, 0.0 != -0.0)."""
    if isinstance(a, float) or isinstance(b, float):
        a, b = float(a), float(b)
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)
    return bool(a == b) and isinstance(a, bool) == isinstance(b, bool)


def same_dict(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)


def column(values: list[Any]) -> np.ndarray:
    return np.array(values)


def run_lanes(spec: Spec, mod: types.ModuleType, traces: list[list[dict[str, Any]]],
              states: list[dict[str, Any]] | None = None, branch_free: bool = False) -> int:
    """Step every lane through its trace in all three runtimes; assert agreement; return ticks run."""
    n = len(traces)
    ticks = max(len(t) for t in traces)
    lanes = [t + [t[-1]] * (ticks - len(t)) for t in traces]
    interp = [pss_spec.Interpreter(spec) for _ in range(n)]
    scalar = [mod.Shield() for _ in range(n)]
    batch = mod.BatchShield(n)
    if states is not None:
        for i, s in enumerate(states):
            interp[i].restore(s)
            scalar[i].restore(s)
        batch.restore({v.name: np.array([s[v.name] for s in states]) for v in spec.variables})
    old = mod.batch._BRANCH_FREE_MIN
    mod.batch._BRANCH_FREE_MIN = 0 if branch_free else old
    try:
        for t in range(ticks):
            row = [lanes[i][t] for i in range(n)]
            out = batch.step({k: column([r[k] for r in row]) for k in row[0]})
            snap = batch.snapshot()
            for i in range(n):
                a = interp[i].step(row[i])
                s = scalar[i].step(row[i])
                assert same_dict(a, s), f"tick {t} lane {i}: interpreter {a} != scalar {s} on {row[i]}"
                b = {k: v[i].item() for k, v in out.items()}
                b["mode"] = mod.BatchShield.MODES[b["mode"]]
                assert same_dict(a, b), f"tick {t} lane {i}: interpreter {a} != batch {b} on {row[i]}"
                sa, ss = interp[i].snapshot(), scalar[i].snapshot()
                sb = {k: v[i].item() for k, v in snap.items()}
                assert same_dict(sa, ss) or all(same(float(sa[k]), float(ss[k])) for k in sa), (t, i, sa, ss)
                assert all(same(float(sa[k]), float(sb[k])) for k in sa), f"tick {t} lane {i}: state {sa} != {sb}"
    finally:
        mod.batch._BRANCH_FREE_MIN = old
    return ticks
