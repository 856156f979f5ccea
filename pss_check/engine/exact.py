"""The exact graph as a source of evidence: the whole graph decides what the budgeted fast path left unknown.

:func:`pss_check.check.run_check` explores within ``max_states`` (:mod:`pss_check.engine.explore`) and
falls back on the compositional over-approximation (:mod:`pss_check.compose`) beyond it. Where
both leave a verdict unknown, :class:`ExactGraph` explores the **whole** graph with the packed
engine (:func:`pss_check.engine.explore_packed`), within :data:`pss_check.limits.EXACT_MAX_STATES`
states and a memory guard (:func:`state_budget`), and decides on it:

* invariants and reachable properties, modes entered, statements run: one scan of every state
  for the first hits (:mod:`pss_check.engine.scan`); none on the whole graph is a proof, the
  first is a shortest counterexample or witness;
* bounded responses: the graph x the response monitor (:mod:`pss_check.engine.monitor`);
* counters: bounded where the whole graph never saturates them (or saturates one without a
  cycle of increments at its cap).

Every counterexample and witness is replayed from reset through the reference interpreter
(:mod:`pss_spec.interp`) before it is reported; one that does not replay (possible only through
a saturated counter) decides nothing. Proofs need the saturation to be sound on the whole graph
(:mod:`pss_check.engine.omega`). The exploration is lazy: it runs once, on the first question,
and never when the fast path decided everything (the report is then unchanged).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from pss_spec.model import Property, Spec

from .. import limits
from ..props import Tick, Verdict, eval_on_tick, may_hold_on_tick, replay, response_violated
from . import PackedResult, explore_packed
from .abstract import Abstraction, class_inputs
from .explore import monotone_counters
from .monitor import response_product
from .omega import omega_unsound
from .scan import FailsafeQuery, Query, ScanResult, scan
from .sigma import SigmaEngine, failsafe_ids

__all__ = ["SOURCE", "ExactGraph", "state_budget"]

#: how reports name this source
SOURCE = "exact graph (packed engine)"


def _available_bytes() -> int | None:
    """Memory this process may still allocate: MemAvailable, and the address-space limit's headroom."""
    out: list[int] = []
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    out.append(int(line.split()[1]) * 1024)
    except OSError:
        pass
    try:
        import resource
        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft != resource.RLIM_INFINITY:
            with open("/proc/self/status") as f:
                vm = next(int(ln.split()[1]) * 1024 for ln in f if ln.startswith("VmSize:"))
            out.append(max(0, soft - vm))
    except (ImportError, OSError, StopIteration, ValueError):
        pass
    return min(out) if out else None


def state_budget(max_states: int = limits.EXACT_MAX_STATES, max_bytes: int = limits.EXACT_MAX_BYTES) -> int:
    """States the exact graph may hold: ``max_states``, and no more than ``max_bytes`` nor
    :data:`pss_check.limits.EXACT_MEMORY_FRACTION` of the memory available now allow at
    :data:`pss_check.limits.EXACT_BYTES_PER_STATE` bytes per state."""
    usable = max_bytes
    avail = _available_bytes()
    if avail is not None:
        usable = min(usable, int(avail * limits.EXACT_MEMORY_FRACTION))
    return max(0, min(max_states, usable // limits.EXACT_BYTES_PER_STATE))


@dataclass
class ExactGraph:
    """The lazily explored whole graph of ``ab`` and the answers on it (see the module doc)."""

    ab: Abstraction
    max_states: int = limits.EXACT_MAX_STATES
    max_bytes: int = limits.EXACT_MAX_BYTES
    candidates: int = limits.RESPONSE_CANDIDATES
    res: PackedResult | None = None
    hits: ScanResult | None = None
    unsound: list[str] = field(default_factory=list)
    reason: str = ""                          # why the graph decides nothing ("" once explored)
    seconds: float = 0.0
    decided: list[str] = field(default_factory=list)   # what it decided, for the report
    _tried: bool = False

    @property
    def ran(self) -> bool:
        return self._tried

    def graph(self) -> PackedResult | None:
        """The whole graph (explored on the first call), or None (``reason`` says why)."""
        if not self._tried:
            self._tried = True
            t = time.perf_counter()
            self._explore()
            self.seconds += time.perf_counter() - t
        return self.res

    def _explore(self) -> None:
        budget = state_budget(self.max_states, self.max_bytes)
        if budget < 1:
            self.reason = "not enough memory available for the exact graph"
            return
        try:
            res = explore_packed(self.ab, max_states=budget)
        except OverflowError as exc:
            self.reason = f"the packed engine cannot explore this spec ({exc})"
            return
        except MemoryError:
            self.reason = f"out of memory while exploring the whole graph (budget {budget} states)"
            return
        if res.truncated:
            self.reason = (f"the whole graph has more than {budget} states (the exact budget: "
                           f"{self.max_states} states, {self.max_bytes // 2**20} MiB)")
            return
        spec = self.ab.spec
        plain = [(p.id, p.expr) for p in spec.properties if p.kind != "response"]
        eng = SigmaEngine(self.ab, plain, set(), failsafe_ids(spec, plain))
        self.hits = scan(res, eng, _queries(eng, spec), self.candidates, _failsafe_queries(eng, spec))
        self.unsound = omega_unsound(res, eng)
        self.res = res

    # ---- what the graph tells --------------------------------------------------------------
    def first(self, query: str) -> list[list[int]]:
        """Class sequences from reset whose last tick is one of the first hits of a query
        (shortest first; [] when the whole graph has none)."""
        assert self.res is not None and self.hits is not None
        return [[c for _n, c in self.res.path(n)] + [cls] for n, cls in self.hits.hits[query]]

    def replay(self, classes: list[int]) -> list[Tick]:
        return replay(self.ab.spec, [class_inputs(self.ab, c) for c in classes])

    def summary(self) -> str:
        r = self.res
        if r is None:
            return f"{SOURCE}: {self.reason}"
        return (f"{SOURCE}: the whole graph, {r.n_states} states, {r.n_transitions} transitions, depth {r.depth}, "
                f"caps {dict(r.caps)}; {self.seconds:.1f} s")

    def saturated(self, trace: list[Tick] | None = None) -> list[str]:
        """Tags of the non-monotone counters at their cap: anywhere in the graph (``trace``
        None), or on a replayed trace (a value at or above the cap)."""
        r = self.res
        assert r is not None
        mono = monotone_counters(self.ab.spec)
        out = []
        for v, cap in r.caps.items():
            if v in mono:
                continue
            if trace is None:
                hit = bool((r.layout.raw_field(r.keys, r.layout.names.index(v)) == np.uint64(cap)).any())
            else:
                hit = any(t.after[v] >= cap or t.before[v] >= cap for t in trace)
            if hit:
                out.append(f"saturated:{v}>={cap}")
        return out


def _queries(eng: SigmaEngine, spec: Spec) -> dict[str, Query]:
    """The scan's queries: every invariant's violation, reachable property, mode and statement."""
    terms = dict(eng.props)
    q: dict[str, Query] = {}
    for p in spec.properties:
        if p.kind == "invariant":
            q[p.id] = _negated(terms[p.id])
        elif p.kind == "reachable":
            q[p.id] = _term(terms[p.id])
    for i in range(len(spec.modes)):
        q[f"mode/{i}"] = _mode(eng, i)
    for sid, pc in enumerate(eng.pcs):
        q[f"stmt/{sid}"] = _term(pc)
    return q


def _failsafe_queries(eng: SigmaEngine, spec: Spec) -> dict[str, FailsafeQuery]:
    """The fail-safe tick's part of each property query (properties without ``assume: valid_inputs``)."""
    fs = {pid for pid, _t in eng.fs_props}
    q: dict[str, FailsafeQuery] = {}
    for p in spec.properties:
        if p.id in fs and p.kind in ("invariant", "reachable"):
            q[p.id] = _fs_query(p.id, p.kind == "invariant")
    return q


def _fs_query(pid: str, negated: bool) -> FailsafeQuery:
    return lambda fsv: np.asarray((~fsv[pid] if negated else fsv[pid]).any(axis=1))


def _term(t: int) -> Query:
    return lambda memo: np.asarray(memo[t])


def _negated(t: int) -> Query:
    return lambda memo: ~np.asarray(memo[t])


def _mode(eng: SigmaEngine, m: int) -> Query:
    return lambda memo: eng.mode_of(memo, len(memo[0])) == m


def decide_property(ex: ExactGraph, p: Property) -> Verdict | None:
    """The verdict of ``p`` on the whole graph, or None when the graph does not decide it."""
    if ex.graph() is None:
        return None
    if p.kind == "response":
        return _response(ex, p)
    found = ex.first(p.id)
    r = ex.res
    assert r is not None
    if not found:
        if ex.unsound:
            return None
        what = "proved" if p.kind == "invariant" else "unreachable"
        return Verdict(p, what, detail=f"{SOURCE}: exhaustive over the whole graph, {r.n_states} states and "
                       f"{r.n_transitions} transitions", tags=["exact", *ex.saturated()])
    for classes in found:
        trace = ex.replay(classes)
        last = trace[-1]
        if (may_hold_on_tick(ex.ab.spec, p.expr, last) if p.kind == "reachable"
                else not eval_on_tick(ex.ab.spec, p.expr, last)):
            what = "refuted" if p.kind == "invariant" else "reachable"
            how = "counterexample" if p.kind == "invariant" else "witness"
            return Verdict(p, what, trace, f"shortest {how}: {len(trace)} ticks ({SOURCE}, whole graph of "
                           f"{r.n_states} states)", ["exact", *ex.saturated(trace)], replayed=True)
    return None


def _response(ex: ExactGraph, p: Property) -> Verdict | None:
    r = ex.res
    assert r is not None and p.trigger is not None and p.within is not None
    budget = state_budget(ex.max_states, ex.max_bytes)
    t = time.perf_counter()
    mon = response_product(ex.ab, r.caps, p.trigger, p.expr, p.within, budget, ex.candidates)
    ex.seconds += time.perf_counter() - t
    if mon.verdict == "truncated":
        return None
    if mon.verdict == "holds":
        if ex.unsound or not p.assumes_valid_inputs:
            # the monitor product has no fail-safe ticks: a proof holds for valid inputs only
            # (its refutations are real either way: runs of valid inputs are runs)
            return None
        return Verdict(p, "proved", detail=f"{SOURCE}: exhaustive over the whole graph x the response monitor "
                       f"(within {p.within} ticks), {mon.n_states} product states",
                       tags=["exact", *ex.saturated()])
    for classes in mon.traces:
        trace = ex.replay(classes)
        if response_violated(ex.ab.spec, p, trace):
            return Verdict(p, "refuted", trace, f"shortest counterexample: {len(trace)} ticks ({SOURCE}, the "
                           f"whole graph x the response monitor, {mon.n_states} product states)",
                           ["exact", *ex.saturated(trace)], replayed=True)
    return None


def decide_mode(ex: ExactGraph, m: int) -> tuple[str, list[int]] | None:
    """("entered", classes from reset whose last tick reports mode m, replayed) or ("never", [])."""
    if ex.graph() is None:
        return None
    found = ex.first(f"mode/{m}")
    if not found:
        return None if ex.unsound else ("never", [])
    for classes in found:
        if ex.replay(classes)[-1].outputs["mode"] == ex.ab.spec.modes[m]:
            return "entered", classes
    return None


def decide_stmt(ex: ExactGraph, sid: int) -> tuple[str, list[int]] | None:
    """("live", classes from reset whose last tick runs statement sid, replayed) or ("dead", [])."""
    from ..reach import run_classes
    if ex.graph() is None:
        return None
    found = ex.first(f"stmt/{sid}")
    if not found:
        return None if ex.unsound else ("dead", [])
    for classes in found:
        res = run_classes(ex.ab, classes)
        if res is not None and bool(res.ran[0, sid]):
            return "live", classes
    return None


def decide_counter(ex: ExactGraph, v: str) -> tuple[int, str] | None:
    """(an upper bound, why) when the whole graph shows counter v bounded, else None."""
    r = ex.graph()
    if r is None or ex.unsound:
        return None
    j = r.layout.names.index(v)
    top = int(r.layout.raw_field(r.keys, j).max()) if r.n_states else 0
    cap = r.caps.get(v)
    if cap is None or top < cap:
        return top, ""
    if v not in monotone_counters(ex.ab.spec) and v in r.cycles and not r.cycles[v]:
        return cap, f"reaches the cap {cap}, no cycle of ticks increments it there ({SOURCE})"
    return None
