"""What the exploration records per sigma, besides the state graph: one collector per concern.

The breadth-first search of :mod:`pss_check.engine.explore` evaluates the tick's term DAG once per new
*sigma* (state-predicate valuation) on every input class (:meth:`SigmaEngine.evaluate`) and hands
each chunk of new sigmas, as a :class:`SigmaChunk`, to every collector; it also tells them which
sigma each expanded state has (:meth:`Collector.states`). When the search ends, each collector
writes its result into the :class:`pss_check.engine.explore.Graph` (:meth:`Collector.finish`):

=========================  ====================================================================
collector                  Graph fields
=========================  ====================================================================
:class:`PropertyHits`      ``prop_first``: per sigma, the first class where a plain property is
                           false / true (the fail-safe class ``K`` where only it hits)
:class:`ResponseCombos`    ``combo_cls`` (per class group, a class with each (trigger, expr)
                           combination) and ``fs_combo`` (per node, the combinations of its
                           fail-safe tick)
:class:`Coverage`          ``stmt_node`` / ``stmt_cls`` (a witness per statement), ``modes_seen``
:class:`LastWriters`       ``last_writer``: (channel, statement) -> a witness where it writes last
:class:`Overlaps`          ``overlaps``: two applies writing different values to one channel
=========================  ====================================================================

A witness is a (node, class) pair: the sigma's representative (its shallowest state) and a class.
A collector only reads the chunk; the order in which the search calls them does not matter.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pss_spec.expr import Const

from .engine.sigma import SigmaEngine, apply_values, writer_witness

if TYPE_CHECKING:
    from .engine.explore import Graph

__all__ = ["Collector", "Coverage", "LastWriters", "Overlaps", "PropertyHits", "ResponseCombos", "SigmaChunk",
           "default_collectors"]


@dataclass
class SigmaChunk:
    """A chunk of new sigmas, evaluated on every input class."""
    memo: dict[int, np.ndarray]   # term id -> sigma x class
    reps: np.ndarray              # sigma -> its representative (shallowest) node
    env: dict[str, np.ndarray]    # variable -> the representatives' values
    mode: np.ndarray              # sigma x class -> mode index
    fsv: dict[str, np.ndarray]    # property id -> sigma x atom valuation, on a fail-safe tick
    inv: list[np.ndarray]         # sigma -> class -> its group (index among the sigma's groups)
    n_grp: list[int]              # sigma -> its number of class groups


class Collector:
    """One concern recorded by the search (see the module doc)."""

    def add(self, ch: SigmaChunk) -> None:
        """Record a chunk of new sigmas (in the order the search found them)."""
        raise NotImplementedError

    def states(self, nodes: np.ndarray, sig: np.ndarray) -> None:
        """The search expands ``nodes``, whose sigmas are ``sig`` (all already added)."""

    def finish(self, g: Graph) -> None:
        """Write the result into the graph."""
        raise NotImplementedError


def _stack(parts: list[np.ndarray], width: int | None = None) -> np.ndarray:
    if parts:
        return np.concatenate(parts)
    return np.zeros(0 if width is None else (0, width), dtype=np.int64)


class PropertyHits(Collector):
    """Per sigma, the first class where each plain (invariant / reachable) property is false and
    true; where no valid class hits, the fail-safe class ``K`` if its tick does."""

    def __init__(self, eng: SigmaEngine, plain: list[str]) -> None:
        self.K = eng.K
        self.term = dict(eng.props)
        self.plain = plain
        self.first: dict[str, list[np.ndarray]] = {pid + suf: [] for pid in plain for suf in ("/false", "/true")}

    def add(self, ch: SigmaChunk) -> None:
        for pid in self.plain:
            t = ch.memo[self.term[pid]]
            for suf, hit in (("/false", ~t), ("/true", t)):
                anyh = hit.any(axis=1)
                fst = np.where(anyh, np.argmax(hit, axis=1), -1)
                if pid in ch.fsv:  # no valid class: the fail-safe class K, if it hits
                    fs_hit = (~ch.fsv[pid] if suf == "/false" else ch.fsv[pid]).any(axis=1)
                    fst = np.where(~anyh & fs_hit, self.K, fst)
                self.first[pid + suf].append(fst)

    def finish(self, g: Graph) -> None:
        g.prop_first = {p: _stack(x) for p, x in self.first.items()}


class ResponseCombos(Collector):
    """Per class group, one class for each (trigger, expr) combination ``2*trigger + expr`` of
    every response (-1: none); for the responses decided with fail-safe ticks, per node the
    combinations its fail-safe tick (a self-loop) can show."""

    def __init__(self, eng: SigmaEngine, resp_ids: set[str], fs_resp: list[str]) -> None:
        self.term = dict(eng.props)
        self.resp_ids = resp_ids
        self.fs_resp = fs_resp
        self.combo: dict[str, list[np.ndarray]] = {r: [] for r in resp_ids}
        self.fs_sig: dict[str, np.ndarray] = {r: np.zeros((0, 4), dtype=bool) for r in fs_resp}  # sigma x 4
        self.fs_rows: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {r: [] for r in fs_resp}

    def add(self, ch: SigmaChunk) -> None:
        combos = {r: (2 * ch.memo[self.term[r + "/trigger"]].astype(np.int64)
                      + ch.memo[self.term[r]].astype(np.int64)) for r in self.resp_ids}
        for r in self.fs_resp:
            k4 = 2 * ch.fsv[r + "/trigger"].astype(np.int64) + ch.fsv[r].astype(np.int64)
            self.fs_sig[r] = np.concatenate([self.fs_sig[r], np.stack([(k4 == k).any(axis=1) for k in range(4)],
                                                                      axis=1)])
        for i, (inv, G) in enumerate(zip(ch.inv, ch.n_grp, strict=True)):
            for r in self.resp_ids:
                cc = np.full((G, 4), -1, dtype=np.int64)
                cb = combos[r][i]
                for k in range(4):
                    idx = np.nonzero(cb == k)[0]
                    cc[inv[idx[::-1]], k] = idx[::-1]
                self.combo[r].append(cc)

    def states(self, nodes: np.ndarray, sig: np.ndarray) -> None:
        for r in self.fs_resp:
            self.fs_rows[r].append((nodes, self.fs_sig[r][sig]))

    def finish(self, g: Graph) -> None:
        g.combo_cls = {r: _stack(x, 4) for r, x in self.combo.items()}
        for r in self.fs_resp:
            fc = np.zeros((g.n_states, 4), dtype=bool)
            for fr_, rows_ in self.fs_rows[r]:
                np.logical_or.at(fc, fr_, rows_)
            g.fs_combo[r] = fc


class Coverage(Collector):
    """A witness for every statement whose path condition holds somewhere, and the modes seen."""

    def __init__(self, eng: SigmaEngine, n_modes: int) -> None:
        self.pcs = eng.pcs
        self.node = np.full(len(eng.stmts), -1, dtype=np.int64)
        self.cls = np.full(len(eng.stmts), -1, dtype=np.int64)
        self.modes_seen = np.zeros(n_modes, dtype=bool)

    def add(self, ch: SigmaChunk) -> None:
        self.modes_seen[np.unique(ch.mode)] = True
        for sid in np.nonzero(self.node < 0)[0]:
            pc = ch.memo[self.pcs[sid]]
            anyp = pc.any(axis=1)
            if anyp.any():
                i = int(np.argmax(anyp))
                self.node[sid] = ch.reps[i]
                self.cls[sid] = int(np.argmax(pc[i]))

    def finish(self, g: Graph) -> None:
        g.stmt_node, g.stmt_cls, g.modes_seen = self.node, self.cls, self.modes_seen


class LastWriters(Collector):
    """(channel, statement) -> a witness where the statement is the channel's last writer."""

    def __init__(self, eng: SigmaEngine) -> None:
        self.eng = eng
        self.found: dict[tuple[str, int], tuple[int, int]] = {}

    def add(self, ch: SigmaChunk) -> None:
        for key, lw in writer_witness(self.eng, ch.memo).items():
            if key in self.found:
                continue
            anyl = lw.any(axis=1)
            if anyl.any():
                i = int(np.argmax(anyl))
                self.found[key] = (int(ch.reps[i]), int(np.argmax(lw[i])))

    def finish(self, g: Graph) -> None:
        g.last_writer = self.found


class Overlaps(Collector):
    """(apply a, apply b, channel) -> a witness where both run and write different values."""

    def __init__(self, eng: SigmaEngine) -> None:
        self.eng = eng
        self.found: dict[tuple[int, int, str], tuple[int, int]] = {}
        self.pairs: list[tuple[int, int, str]] = []
        for ia, a in enumerate(eng.apply_ids):
            for b in eng.apply_ids[ia + 1:]:
                for (a2, ch) in eng.apply_expr:
                    if a2 == a and (b, ch) in eng.apply_expr:
                        ea, eb = eng.apply_expr[(a, ch)], eng.apply_expr[(b, ch)]
                        if isinstance(ea, Const) and isinstance(eb, Const) and ea.value == eb.value:
                            continue  # the same constant: these two outputs can never conflict on ch
                        self.pairs.append((a, b, ch))

    def add(self, ch: SigmaChunk) -> None:
        eng = self.eng
        for a, b, c in self.pairs:
            if (a, b, c) in self.found:
                continue
            both = ch.memo[eng.pcs[a]] & ch.memo[eng.pcs[b]]
            if not both.any():
                continue
            si, ci = np.nonzero(both)
            diff = apply_values(eng, a, b, c, ch.env, si, ci)
            if diff.any():
                k2 = int(np.argmax(diff))
                self.found[(a, b, c)] = (int(ch.reps[si[k2]]), int(ci[k2]))

    def finish(self, g: Graph) -> None:
        g.overlaps = self.found


def default_collectors(eng: SigmaEngine, resp_ids: set[str], n_modes: int) -> list[Collector]:
    """The collectors every exploration runs: plain properties, responses (with their fail-safe
    ticks where the property does not assume valid inputs), coverage, last writers, overlaps."""
    plain = [pid for pid, _t in eng.props if pid not in resp_ids and not pid.endswith("/trigger")]
    fs_pids = {pid for pid, _t in eng.fs_props}
    fs_resp = sorted(r for r in resp_ids if r in fs_pids and r + "/trigger" in fs_pids)
    return [PropertyHits(eng, plain), ResponseCombos(eng, resp_ids, fs_resp), Coverage(eng, n_modes),
            LastWriters(eng), Overlaps(eng)]
