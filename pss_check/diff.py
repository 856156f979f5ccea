"""``pss-check diff OLD.yaml NEW.yaml``: do two specs give the same commands on every input sequence?

``pss-check diff OLD.yaml NEW.yaml [--format text|json] [--max-states N] [--max-depth N]
[--save-traces DIR] [--timeout-ms MS]``.

Two specs are *equivalent* when, from reset, every input sequence gives the same command (every
channel) on every tick. The decision is exact, by a breadth-first search over the **product** of
the two specs' discrete states under one **joint input abstraction**
(:mod:`pss_check.diff_abstract`): the satisfiable valuations of the union of both specs'
features, so that on each class both specs' guards are constant. Per product state the tick of
each spec is evaluated on all joint classes at once (one :class:`pss_check.engine.sigma.SigmaEngine`
per spec, keyed by the pair of the two states' sigmas); the classes are grouped by their effect
on the product state, and each group is stepped once. Per (pair of sigmas, class) the two
commands are compared channel by channel: constants, flags and state values directly; an output
that reads the inputs (a channel passed through, an arithmetic expression) with z3 on the class's
region (:meth:`pss_check.diff_abstract.Joint.differ`), never assumed equal.

Counters: a counter that is only reset to constants or counted up, read only through predicates
(never as a value), is saturated at :func:`pss_check.engine.explore.saturation_caps`'s bound, doubled
until z3 proves every state predicate on it constant beyond the bound (then all larger values are
bisimilar: the product stays exact); every other counter keeps its exact value. Two specs that
load to the same model (:func:`same_model`) are equivalent without a search.

Results: ``equivalent`` (the product was explored completely: states, transitions, classes), or
the **shortest** distinguishing input sequence (BFS order), replayed concretely through both
generated shields (:func:`pss_codegen.build`) as a self-check — equal commands before the last
tick, different at the last — or, beyond ``--max-states``, "no difference within depth D".
Mode and fail-safe differences are reported separately (they do not decide the verdict).

Exit codes: 0 equivalent; 1 different; 2 bad usage or invalid spec; 3 inconclusive (state
budget exhausted, a solver ``unknown``, an unsupported construct); 4 internal error (among them a
distinguishing trace that does not replay).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pss_spec import SpecError, load
from pss_spec.clitools import OneLineParser, at_least, check_output_dir, cli_main, exit_codes_epilog
from pss_spec.expr import Compare, Const, Expr, Name, walk
from pss_spec.interp import check_inputs
from pss_spec.model import Assign, If, Spec

from . import limits
from .diff_abstract import Joint, Side, inline, joint_abstraction
from .engine import solver
from .engine.abstract import Unsupported
from .engine.explore import monotone_counters, saturation_caps
from .engine.vec import VecEval
from .show import show

__all__ = ["DiffResult", "Difference", "diff_specs", "main", "render_json", "render_text", "replay_pair",
           "same_model", "write_diff_traces"]

EXIT_EQUIVALENT, EXIT_DIFFERENT, EXIT_USAGE, EXIT_INCONCLUSIVE = 0, 1, 2, 3
#: bits of a counter that is not saturated (its exact value must stay below 2**COUNTER_BITS)
COUNTER_BITS = limits.DIFF_COUNTER_BITS
#: the largest saturation bound tried for a counter (doubling from saturation_caps' bound)
MAX_CAP = limits.DIFF_MAX_CAP
#: product rows (state x class group) stepped at once
CHUNK_ROWS = limits.DIFF_CHUNK_ROWS


class Inconclusive(Exception):
    """The comparison cannot be completed exactly (the message says why)."""


# ---- the discrete state of one side -----------------------------------------------------------
@dataclass
class _Enc:
    """Codes of one spec's discrete state: flags 0/1, counters their value (saturated ones at
    most ``cap``: the value ``cap`` stands for "cap or more"), value variables an index."""

    spec: Spec
    names: list[str]
    kinds: list[str]
    caps: dict[str, int]
    domains: dict[str, np.ndarray]
    widths: list[int]

    def init(self) -> np.ndarray:
        st = {v.name: np.array([v.init]) for v in self.spec.variables}
        return self.encode(st)

    def env(self, codes: np.ndarray) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for j, (v, k) in enumerate(zip(self.names, self.kinds, strict=True)):
            c = codes[:, j]
            out[v] = c.astype(bool) if k == "flag" else (c if k == "counter" else self.domains[v][c])
        return out

    def encode(self, post: dict[str, np.ndarray]) -> np.ndarray:
        n = len(next(iter(post.values()))) if post else 0
        out = np.empty((n, len(self.names)), dtype=np.int64)
        for j, (v, k) in enumerate(zip(self.names, self.kinds, strict=True)):
            x = np.asarray(post[v])
            if k == "flag":
                out[:, j] = x.astype(np.int64)
            elif k == "counter":
                x = x.astype(np.int64)
                if v in self.caps:
                    x = np.minimum(x, self.caps[v])
                if len(x) and (x.min() < 0 or x.max() >= 2**COUNTER_BITS):
                    raise Inconclusive(f"counter {self.spec.name}.{v} leaves 0..{2**COUNTER_BITS - 1}")
                out[:, j] = x
            else:
                dom = self.domains[v]
                idx = np.searchsorted(dom, x.astype(float))
                idx = np.minimum(idx, len(dom) - 1)
                if not np.array_equal(dom[idx], x.astype(float)):  # pragma: no cover - guarded in _enc
                    raise Unsupported(f"value variable {v} takes a value outside its constants")
                out[:, j] = idx
        return out


def _names_in(e: Expr) -> set[str]:
    return {n.name for n in walk(e) if isinstance(n, Name) and n.kind == "var"}


def _stable_beyond(spec: Spec, key: Expr, var: str, cap: int, timeout_ms: int) -> bool:
    """z3: the state predicate ``key`` has the same value for every ``var >= cap`` as at ``cap``
    (the other variables free)."""
    ctx = solver.new_context()
    t1 = solver.Z3Expr(spec, ctx=ctx)
    z1 = t1.visit(key)
    ty = spec.variable_by_name[var].type
    ge = t1.visit(Compare(">=", Name(var, kind="var", ty=ty), Const(cap, text=str(cap), ty=ty), ty=None))
    t2 = solver.Z3Expr(spec, env={n: s for n, s in t1.env.items() if n != var}, ctx=ctx)
    at = t2.free_symbol("int", f"cap:{var}")
    t2.env[var] = at
    z2 = t2.visit(key)
    xor = solver.disj([solver.conj([z1, solver.neg(z2)], ctx), solver.conj([solver.neg(z1), z2], ctx)], ctx)
    r, _m = solver.model_for([*t1.side, *t2.side, ge, solver.eq_value(at, cap), xor], {}, timeout_ms)
    return r == solver.UNSAT


def _enc(side: Side, timeout_ms: int, tag: str) -> tuple[_Enc, list[str]]:
    """The encoding of one side, with the counters that can be saturated exactly."""
    spec, sym = side.spec, side.sym
    mono = monotone_counters(spec)
    bounds = saturation_caps(spec, [])
    read: set[str] = set()  # variables read as values (not only through predicates)
    for v in spec.variables:
        for _g, leaf in sym.state[v.name]:
            if leaf[0] == "s":
                read |= _names_in(leaf[1]) - {v.name}
    for leaves in side.cmd.values():
        for _g, leaf in leaves:
            if leaf[0] == "s":
                read |= _names_in(leaf[1])
    caps: dict[str, int] = {}
    notes: list[str] = []
    for v in spec.variables:
        n = v.name
        if v.kind != "counter" or n not in mono or n not in bounds or n in read:
            continue
        keys = [k for k in side.eng.pred_keys if n in _names_in(k)]
        cap = max(1, bounds[n])
        while cap <= MAX_CAP and not all(_stable_beyond(spec, k, n, cap, timeout_ms) for k in keys):
            cap *= 2  # the syntactic bound can be too small (c / 4 > 3 changes at 13): double it
        if cap <= MAX_CAP:
            caps[n] = cap
    if caps:
        notes.append(f"{tag} counters saturated exactly: " + ", ".join(f"{n} at {c}" for n, c in caps.items())
                     + " (only counted up or reset, read only through predicates that z3 proves constant "
                     "beyond the bound: all larger values are bisimilar)")
    names, kinds, widths = [], [], []
    domains: dict[str, np.ndarray] = {}
    for v in spec.variables:
        names.append(v.name)
        if v.type.base == "bool":
            kinds.append("flag")
            widths.append(1)
        elif v.kind == "counter":
            kinds.append("counter")
            widths.append(max(1, int(caps[v.name]).bit_length()) if v.name in caps else COUNTER_BITS)
        else:
            for _g, leaf in sym.state[v.name]:
                if not (leaf[0] == "k" or (leaf[0] == "s" and isinstance(leaf[1], Name) and leaf[1].name == v.name)):
                    raise Unsupported(f"value variable {v.name} is assigned a computed value")
            dom = np.array(sorted({float(x) for x in sym.value_domain(v.name, v.init)}), dtype=float)
            kinds.append("value")
            domains[v.name] = dom
            widths.append(max(1, (len(dom) - 1).bit_length()))
    return _Enc(spec, names, kinds, caps, domains, widths), notes


class _Packer:
    """Product codes (rows x columns) <-> fixed-width keys (a numpy void per row)."""

    def __init__(self, widths: list[int]) -> None:
        self.word: list[int] = []
        self.shift: list[int] = []
        w, s = 0, 0
        for b in widths:
            if s + b > 62:
                w, s = w + 1, 0
            self.word.append(w)
            self.shift.append(s)
            s += b
        self.n_words = w + 1

    def keys(self, codes: np.ndarray) -> np.ndarray:
        out = np.zeros((len(codes), self.n_words), dtype=np.int64)
        for j, (w, s) in enumerate(zip(self.word, self.shift, strict=True)):
            out[:, w] |= codes[:, j] << s
        return np.ascontiguousarray(out).view(np.dtype((np.void, 8 * self.n_words))).ravel()


# ---- results ----------------------------------------------------------------------------------
@dataclass
class Difference:
    """A shortest input sequence from reset on which the two specs differ at its last tick."""

    what: str                        # "commands" | "mode" | "failsafe"
    inputs: list[dict[str, Any]]     # per tick, the joint inputs (each shield reads its own)
    old: list[dict[str, Any]]        # per tick, OLD's outputs (generated Shield)
    new: list[dict[str, Any]]
    channels: list[str]              # what differs at the last tick, first differing first
    source: str = ""                 # how the last tick's input was found

    @property
    def ticks(self) -> int:
        return len(self.inputs)


@dataclass
class DiffResult:
    old: Spec
    new: Spec
    verdict: str                     # equivalent | different | inconclusive
    difference: Difference | None = None
    mode: Difference | None = None
    mode_status: str = ""            # differs | same | "no difference within depth D"
    failsafe: Difference | None = None
    failsafe_status: str = ""
    reason: str = ""                 # why inconclusive
    depth: int = 0                   # ticks covered by the search (every sequence this long)
    stats: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def exit_code(self) -> int:
        return {"equivalent": EXIT_EQUIVALENT, "different": EXIT_DIFFERENT}.get(self.verdict, EXIT_INCONCLUSIVE)


def _outputs(o: dict[str, Any], channels: list[str]) -> dict[str, Any]:
    return {c: o.get(c) for c in [*channels, "mode", "failsafe"]}


def replay_pair(old: Spec, new: Spec, inputs: list[dict[str, Any]]) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    """Run ``inputs`` (joint inputs per tick) from reset through both generated shields."""
    import pss_codegen

    sa, sb = pss_codegen.build(old).Shield(), pss_codegen.build(new).Shield()
    out = []
    for inp in inputs:
        oa = sa.step({i.name: inp[i.name] for i in old.inputs})
        ob = sb.step({i.name: inp[i.name] for i in new.inputs})
        out.append((dict(oa), dict(ob)))
    return out


def _channels(old: Spec, new: Spec) -> list[str]:
    return [*old.commands, *(c for c in new.commands if c not in old.commands)]


def _differing(oa: dict[str, Any], ob: dict[str, Any], keys: list[str]) -> list[str]:
    return [k for k in keys if (k in oa) != (k in ob) or oa.get(k) != ob.get(k)]


def _confirm(old: Spec, new: Spec, what: str, inputs: list[dict[str, Any]], source: str) -> Difference:
    """Replay a distinguishing sequence through both generated shields; it must give equal
    outputs (``what``: the command channels, or the mode / fail-safe flag) on every tick but the
    last and different ones on the last, else this is an internal error."""
    chans = _channels(old, new)
    keys = chans if what == "commands" else [what]
    rows = replay_pair(old, new, inputs)
    for t, (oa, ob) in enumerate(rows[:-1]):
        if _differing(oa, ob, keys):
            raise RuntimeError(f"diff self-check: the {what} already differ at tick {t + 1} of the "
                               f"{len(rows)}-tick distinguishing sequence (expected only at the last)")
    got = _differing(*rows[-1], keys)
    if not got:
        raise RuntimeError(f"diff self-check: the {len(rows)}-tick distinguishing sequence gives equal "
                           f"{what} on both generated shields at its last tick")
    return Difference(what, inputs, [_outputs(a, chans) for a, _b in rows], [_outputs(b, chans) for _a, b in rows],
                      got, source)


# ---- the product search -----------------------------------------------------------------------
@dataclass
class _PairSigmas:
    """Per pair of sigmas (ids in discovery order): the verdicts and the class groups."""

    index: dict[bytes, int] = field(default_factory=dict)
    cmd_cls: list[int] = field(default_factory=list)     # first class whose commands differ, or -1
    cmd_wit: list[dict[str, Any] | None] = field(default_factory=list)
    mode_cls: list[int] = field(default_factory=list)    # first class whose modes differ, or -1
    unknown: list[bool] = field(default_factory=list)    # some class undecided (solver)
    g_start: list[int] = field(default_factory=list)
    g_count: list[int] = field(default_factory=list)
    g_cls: list[np.ndarray] = field(default_factory=list)
    g_codes: list[np.ndarray] = field(default_factory=list)  # group x (leaf codes OLD ++ NEW)
    n_groups: int = 0
    cat_cls: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    cat_codes: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int64))


class _Product:
    def __init__(self, joint: Joint, timeout_ms: int) -> None:
        self.joint = joint
        self.sides = (joint.old, joint.new)
        self.encs: list[_Enc] = []
        self.notes: list[str] = []
        for s, tag in zip(self.sides, ("OLD", "NEW"), strict=True):
            e, notes = _enc(s, timeout_ms, tag)
            self.encs.append(e)
            self.notes += notes
        self.na = len(self.encs[0].names)
        self.packer = _Packer(self.encs[0].widths + self.encs[1].widths)
        self.K = len(joint.classes)
        self.ps = _PairSigmas()
        self.found = False  # a difference was found (at the current, hence last, depth)
        self.channels = [c for c in joint.old.spec.commands if c in joint.new.spec.commands]
        # per side: the state-valued output leaves (part of the pair key), the input-valued ones inlined
        self.s_exprs: list[list[Expr]] = []
        self.s_index: list[dict[str, int]] = []
        self.i_expr: list[dict[tuple[str, int], Expr]] = []
        self.i_text: list[dict[tuple[str, int], str]] = []
        for s in self.sides:
            ex: list[Expr] = []
            ix: dict[str, int] = {}
            ie: dict[tuple[str, int], Expr] = {}
            for c in self.channels:
                for li, (_g, leaf) in enumerate(s.cmd[c]):
                    if leaf[0] == "s":
                        key = repr(leaf[1])
                        if key not in ix:
                            ix[key] = len(ex)
                            ex.append(leaf[1])
                    elif leaf[0] == "i":
                        ie[(c, li)] = inline(s.spec, leaf[1])
            self.s_exprs.append(ex)
            self.s_index.append(ix)
            self.i_expr.append(ie)
            self.i_text.append({k: show(e) for k, e in ie.items()})
        modes = list(dict.fromkeys([*joint.old.spec.modes, *joint.new.spec.modes]))
        self.mode_map = [np.array([modes.index(m) for m in s.spec.modes], dtype=np.int64) for s in self.sides]

    # ---- per frontier rows: the pair key -------------------------------------------------------
    def pair_keys(self, codes: np.ndarray) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
        n = len(codes)
        parts: list[np.ndarray] = []
        bits_l: list[np.ndarray] = []
        svals_l: list[np.ndarray] = []
        for si, (s, enc) in enumerate(zip(self.sides, self.encs, strict=True)):
            cols = codes[:, :self.na] if si == 0 else codes[:, self.na:]
            env = enc.env(cols)
            bits = s.eng.sigma_bits(env, n)
            ev = VecEval(s.spec, state=dict(env))
            sv = np.zeros((n, len(self.s_exprs[si])), dtype=float)
            for j, e in enumerate(self.s_exprs[si]):
                sv[:, j] = np.broadcast_to(np.asarray(ev.visit(e), dtype=float), (n,))
            bits_l.append(bits)
            svals_l.append(sv)
            parts.append(np.packbits(bits, axis=1) if bits.shape[1] else np.zeros((n, 0), np.uint8))
            parts.append(sv.view(np.uint8).reshape(n, -1))
        raw = np.ascontiguousarray(np.concatenate(parts, axis=1))
        if raw.shape[1] == 0:
            raw = np.zeros((n, 1), np.uint8)
        return raw.view(np.dtype((np.void, raw.shape[1]))).ravel(), bits_l, svals_l

    # ---- per new pair of sigmas: the comparison and the groups --------------------------------
    def add_pair_sigmas(self, bits: list[np.ndarray], svals: list[np.ndarray]) -> None:
        K = self.K
        chunk = max(1, 120_000 // max(K, 1))
        for c0 in range(0, len(bits[0]), chunk):
            b = [x[c0:c0 + chunk] for x in bits]
            sv = [x[c0:c0 + chunk] for x in svals]
            ns = len(b[0])
            memos = [s.eng.evaluate(bb) for s, bb in zip(self.sides, b, strict=True)]
            lcs = [s.eng.leaf_codes(m, ns) for s, m in zip(self.sides, memos, strict=True)]
            modes = [mm[s.eng.mode_of(m, ns)] for s, m, mm in zip(self.sides, memos, self.mode_map, strict=True)]
            diff, unknown, wits = self.compare(memos, sv, ns)
            mode_diff = modes[0] != modes[1]
            codes = np.concatenate(lcs, axis=2)  # ns x K x (vars OLD ++ NEW)
            for i in range(ns):
                row = np.ascontiguousarray(codes[i])
                vv = row.view(np.dtype((np.void, row.shape[1] * 8))).ravel()
                _u, first = np.unique(vv, return_index=True)
                first = np.sort(first)
                ps = self.ps
                ps.g_start.append(ps.n_groups)
                ps.g_count.append(len(first))
                ps.g_cls.append(first.astype(np.int64))
                ps.g_codes.append(row[first])
                ps.n_groups += len(first)
                d = np.nonzero(diff[i])[0]
                k = int(d[0]) if len(d) else -1
                ps.cmd_cls.append(k)
                ps.cmd_wit.append(wits.get((i, k)) if k >= 0 else None)
                m = np.nonzero(mode_diff[i])[0]
                ps.mode_cls.append(int(m[0]) if len(m) else -1)
                ps.unknown.append(bool(unknown[i].any()))
        self.ps.cat_cls = np.concatenate(self.ps.g_cls)
        self.ps.cat_codes = np.concatenate(self.ps.g_codes)

    def compare(self, memos: list[dict[int, np.ndarray]], svals: list[np.ndarray], ns: int
                ) -> tuple[np.ndarray, np.ndarray, dict[tuple[int, int], dict[str, Any]]]:
        """(ns x K) the commands differ for some input of the class / it is undecided; witnesses
        (joint inputs) where the difference is not at the class's representative.

        First every channel at the classes' representatives (vectorised); then, only if nothing
        differs there (a difference ends the search at this depth), the outputs that read the
        inputs, with z3 on each class's region (:meth:`Joint.differ`)."""
        K = self.K
        diff = np.zeros((ns, K), dtype=bool)
        unknown = np.zeros((ns, K), dtype=bool)
        wits: dict[tuple[int, int], dict[str, Any]] = {}
        pending: list[tuple[str, int, int, np.ndarray]] = []
        for c in self.channels:
            sels = []
            for s, memo in zip(self.sides, memos, strict=True):
                sel = np.zeros((ns, K), dtype=np.int64)
                for li, (g, _leaf) in enumerate(s.cmd[c]):
                    sel = np.where(memo[g], li, sel)
                sels.append(sel)
            for la in np.unique(sels[0]).tolist():
                for lb in np.unique(sels[1][sels[0] == la]).tolist():
                    mask = (sels[0] == la) & (sels[1] == lb)
                    va = self._value(0, c, la, memos[0], svals[0])
                    vb = self._value(1, c, lb, memos[1], svals[1])
                    d = mask & np.asarray(va != vb)
                    diff |= d
                    kinds = (self._kind(0, c, la), self._kind(1, c, lb))
                    if kinds == ("i", "i") and self.i_text[0][(c, la)] == self.i_text[1][(c, lb)]:
                        continue  # the same expression of the inputs (a channel passed through by both)
                    if "i" in kinds:
                        pending.append((c, la, lb, mask & ~d))
        # a difference ends the search at this depth: the other pairs of sigmas of this depth need no
        # decision (they are never looked at again)
        if diff.any() or self.found:
            self.found |= bool(diff.any())
            return diff, unknown, wits
        for c, la, lb, m in pending:
            rows, cls = np.nonzero(m)
            sides: list[list[Expr]] = []
            for si, li in ((0, la), (1, lb)):
                if self._kind(si, c, li) == "i":
                    sides.append([self.i_expr[si][(c, li)]] * len(rows))
                    continue
                v = self._value(si, c, li, memos[si], svals[si])
                arr = np.broadcast_to(np.asarray(v), m.shape)[rows, cls]
                sides.append([Const(x, text=repr(x)) for x in arr.tolist()])
            seen: dict[tuple[int, str, str], tuple[str, dict[str, Any] | None]] = {}
            for r, k, ea, eb in zip(rows.tolist(), cls.tolist(), sides[0], sides[1], strict=True):
                key = (k, repr(ea), repr(eb))
                res = seen.get(key)
                if res is None:
                    try:
                        res = seen[key] = self.joint.differ(k, ea, eb)
                    except TypeError:  # a flag compared with a number (the channel types differ)
                        res = seen[key] = ("unknown", None)
                if res[0] == "diff":
                    diff[r, k] = self.found = True
                    if res[1] is not None and res[1] != self.joint.classes[k].inputs:
                        wits[(r, k)] = res[1]
                    return diff, unknown, wits
                if res[0] == "unknown":
                    unknown[r, k] = True
        return diff, unknown, wits

    def _kind(self, si: int, c: str, li: int) -> str:
        return str(self.sides[si].cmd[c][li][1][0])

    def _value(self, si: int, c: str, li: int, memo: dict[int, np.ndarray], sv: np.ndarray) -> Any:
        """A leaf's value, broadcastable to (ns x K); an input-valued leaf at the representatives."""
        leaf = self.sides[si].cmd[c][li][1]
        if leaf[0] == "k":
            return leaf[1]
        if leaf[0] == "b":
            return memo[int(leaf[1])]
        if leaf[0] == "i":
            return self.joint.rep_values(self.i_expr[si][(c, li)])[None, :]
        return sv[:, self.s_index[si][repr(leaf[1])]][:, None]


def _static_difference(old: Spec, new: Spec, joint: Joint, res: DiffResult) -> tuple[Difference | None, bool]:
    """Differences that need no search: a channel only one spec has, different fail-safe
    commands (a tick with an invalid input), different input domains (a tick with an input only
    one spec accepts; its fail-safe difference goes to ``res.failsafe``). Returns (a one-tick
    command difference, whether the input domains differ); notes go to ``res.notes``."""
    base = dict(joint.classes[0].inputs) if joint.classes else {i.name: 0.0 for i in joint.spec.inputs}
    only = [c for c in _channels(old, new) if c not in old.commands or c not in new.commands]
    if only:
        res.notes.append(f"channel(s) {', '.join(only)} exist in one spec only")
        return _confirm(old, new, "commands", [base], "a channel present in one spec only"), False
    fs = []
    for s in (old, new):
        ev = VecEval(s)
        fs.append({a.target: np.asarray(ev.visit(a.expr)).item() for a in s.failsafe.assigns})
    bad = _invalid_input(old, new, base, [i for i in old.inputs if i.name in new.input_by_name])
    if fs[0] != fs[1] and bad is not None:
        res.notes.append("the fail-safe commands differ (a tick with an input both specs reject shows it)")
        return _confirm(old, new, "commands", [bad], "an invalid input: both shields fail safe"), False
    if not joint.notes:
        return None, False
    res.notes += joint.notes
    cand = _one_sided_input(old, new, base)
    if cand is not None:
        rows = replay_pair(old, new, [cand])
        if _differing(*rows[0], _channels(old, new)):
            return _confirm(old, new, "commands", [cand], "an input valid for one spec only"), True
        res.failsafe = _confirm(old, new, "failsafe", [cand], "an input valid for one spec only")
    return None, True


def _invalid_input(old: Spec, new: Spec, base: dict[str, Any], shared: list[Any]) -> dict[str, Any] | None:
    """Joint inputs that both specs reject (so both ticks fail safe)."""
    for i in shared:
        for v in ([i.range[1] + 1] if i.range is not None and i.type.base != "bool" else []) + [math.nan, 2]:
            cand = {**base, i.name: v}
            if all(check_inputs(s, {j.name: cand[j.name] for j in s.inputs}) is None for s in (old, new)):
                return cand
    return None


def _one_sided_input(old: Spec, new: Spec, base: dict[str, Any]) -> dict[str, Any] | None:
    """Joint inputs valid for exactly one of the two specs, or None."""
    names = list(dict.fromkeys([*(i.name for i in old.inputs), *(i.name for i in new.inputs)]))
    for n in names:
        vals: list[Any] = []
        for s in (old, new):
            i = s.input_by_name.get(n)
            if i is not None and i.range is not None:
                lo, hi = i.range
                vals += [lo, hi, lo - 1, hi + 1, lo + 0.5]
        vals += [math.nan, 0.5, True]
        for v in vals:
            cand = {**base, n: v}
            ok = [check_inputs(s, {j.name: cand[j.name] for j in s.inputs}) is not None for s in (old, new)]
            if ok[0] != ok[1]:
                return cand
    return None


#: fields that do not change what a spec does (source positions, prose, literal spellings)
_COSMETIC = frozenset({"line", "col", "loc", "description", "note", "paper", "title", "text"})
#: declarations whose order does not matter (looked up by name)
_NAMED = frozenset({"parameters", "inputs", "derived", "variables", "guards", "outputs", "states", "commands"})


def _body(stmts: tuple[Any, ...]) -> tuple[Any, ...]:
    """Statements, with each run of assignments that do not read one another's targets in a
    fixed order (``set: {a: 0, b: 1}`` and ``set: {b: 1, a: 0}`` are the same statement)."""
    out: list[Any] = []
    run: list[Assign] = []

    def flush() -> None:
        targets = {a.target for a in run}
        reads = {n.name for a in run for n in walk(a.expr) if isinstance(n, Name) and n.kind in ("var", "channel")}
        if len(targets) == len(run) and not targets & reads:
            run.sort(key=lambda a: (a.target_kind, a.target))
        out.extend(_canon(a) for a in run)
        run.clear()

    for st in stmts:
        if isinstance(st, Assign):
            run.append(st)
            continue
        flush()
        out.append(_canon(st))
    flush()
    return tuple(out)


def _canon(x: Any) -> Any:
    """A canonical form of a loaded model: equal forms behave the same on every input."""
    if isinstance(x, If):
        return ("If", tuple((_canon(c), _body(b)) for c, b in x.branches), _body(x.orelse))
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        items = []
        for f in dataclasses.fields(x):
            if f.name in _COSMETIC:
                continue
            v = getattr(x, f.name)
            c = _body(v) if f.name in ("body", "assigns") else _canon(v)
            items.append((f.name, tuple(sorted(c, key=repr)) if f.name in _NAMED else c))
        return (type(x).__name__, tuple(items))
    if isinstance(x, tuple):
        return tuple(_canon(v) for v in x)
    if isinstance(x, float):
        return ("float", repr(x))
    return x


def same_model(old: Spec, new: Spec) -> bool:
    """The two specs load to the same model, up to source positions, comments, prose, the order
    of named declarations and of independent assignments (then they are trivially equivalent)."""
    def strip(s: Spec) -> Spec:
        return dataclasses.replace(s, name="", version="", file="", sha256="", description="", properties=())
    return bool(_canon(strip(old)) == _canon(strip(new)))


def diff_specs(old: Spec, new: Spec, max_states: int = limits.DIFF_MAX_STATES,
               timeout_ms: int = solver.timeout_ms_default, verbose: bool = False, shortcut: bool = True,
               max_depth: int = limits.DIFF_MAX_DEPTH) -> DiffResult:
    """Compare two specs (see the module docstring). ``shortcut``: two specs with the same model
    (:func:`same_model`) are equivalent without a search. The search stops (inconclusive)
    beyond ``max_states`` product states or ``max_depth`` ticks."""
    t0 = time.perf_counter()
    if shortcut and same_model(old, new):
        return DiffResult(old, new, "equivalent", mode_status="the same on every tick",
                          failsafe_status="the same on every tick", reason="the same model",
                          stats={"same_model": True, "seconds": round(time.perf_counter() - t0, 3)})
    try:
        joint = joint_abstraction(old, new, timeout_ms)
    except Unsupported as exc:
        return DiffResult(old, new, "inconclusive", reason=f"exact abstraction not possible: {exc}",
                          stats={"seconds": time.perf_counter() - t0})
    t_abs = time.perf_counter() - t0
    jab = joint.ab
    stats: dict[str, Any] = {"classes": len(joint.classes), "features": len(jab.features),
                             "features_old": len(joint.old.feats), "features_new": len(joint.new.feats),
                             "abstraction_seconds": round(t_abs, 3)}
    res = DiffResult(old, new, "inconclusive", stats=stats)
    static, domains_differ = _static_difference(old, new, joint, res)
    incomplete: list[str] = []
    if not jab.complete or jab.problems:
        incomplete.append("the joint input-class enumeration is incomplete (solver unknown)")
        res.notes += list(jab.problems)
    if domains_differ:
        incomplete.append("the input domains differ: the search covers the inputs valid for both specs")
    if static is not None:
        res.verdict, res.difference, res.depth = "different", static, 1
        res.mode_status = "not searched (a one-tick difference needs no search)"
        res.failsafe_status = _failsafe_status(res, domains_differ)
        stats["seconds"] = round(time.perf_counter() - t0, 3)
        return res
    try:
        prod = _Product(joint, timeout_ms)
    except Unsupported as exc:
        res.reason = f"exact abstraction not possible: {exc}"
        return res
    res.notes += prod.notes
    try:
        _search(prod, res, max_states, max_depth, incomplete, verbose)
    except Inconclusive as exc:
        res.verdict, res.reason = "inconclusive", str(exc)
    stats["queries"] = joint.queries
    stats["seconds"] = round(time.perf_counter() - t0, 3)
    if res.failsafe_status == "":
        res.failsafe_status = _failsafe_status(res, domains_differ)
    return res


def _failsafe_status(r: DiffResult, domains_differ: bool) -> str:
    for d in (r.failsafe, r.difference):
        if d is not None and d.old[-1].get("failsafe") != d.new[-1].get("failsafe"):
            return f"differs at tick {d.ticks} (OLD {d.old[-1]['failsafe']}, NEW {d.new[-1]['failsafe']})"
    if domains_differ:
        return "may differ: the input domains differ"
    return ("the same on every tick: both shields fail safe exactly on the inputs outside the common input "
            "domain")


class _Search:
    """The breadth-first search over the product: the frontier (codes and node ids), the visited
    set as sorted runs of packed keys (merged like a log-structured tree), and per node its parent
    and the class taken (the shortest distinguishing sequence is read back from them)."""

    def __init__(self, prod: _Product) -> None:
        self.prod = prod
        init = np.concatenate([prod.encs[0].init(), prod.encs[1].init()], axis=1)
        self.frontier_codes = init
        self.frontier_ids = np.zeros(1, dtype=np.int64)
        self.runs: list[tuple[np.ndarray, np.ndarray]] = [(prod.packer.keys(init), np.zeros(1, dtype=np.int64))]
        self.parents: list[np.ndarray] = [np.full(1, -1, dtype=np.int64)]
        self.pcls: list[np.ndarray] = [np.full(1, -1, dtype=np.int64)]
        self.n_nodes, self.n_edges, self.depth = 1, 0, 0
        self.unknown_seen = False
        self.t0 = time.perf_counter()

    # ---- the visited set and the witness ------------------------------------------------------
    def lookup(self, cand: np.ndarray) -> np.ndarray:
        """The node id of each packed key, -1 where it was not visited."""
        ids = np.full(len(cand), -1, dtype=np.int64)
        for rk, rid in self.runs:
            pos = np.minimum(np.searchsorted(rk, cand), len(rk) - 1)
            hit = rk[pos] == cand
            ids[hit] = rid[pos[hit]]
        return ids

    def path(self, node: int) -> list[int]:
        """The classes from reset to ``node``."""
        par = np.concatenate(self.parents)
        cl = np.concatenate(self.pcls)
        out: list[int] = []
        while par[node] >= 0:
            out.append(int(cl[node]))
            node = int(par[node])
        return out[::-1]

    def inputs_of(self, node: int, k: int, wit: dict[str, Any] | None) -> list[dict[str, Any]]:
        """The input sequence to ``node``, then class ``k`` (its z3 witness, else its representative)."""
        classes = self.prod.joint.classes
        seq = [dict(classes[c].inputs) for c in self.path(node)]
        return [*seq, dict(wit) if wit is not None else dict(classes[k].inputs)]

    # ---- one level ----------------------------------------------------------------------------
    def frontier_sigmas(self) -> np.ndarray:
        """The id of the pair of sigmas of every frontier state; new pairs are evaluated
        (:meth:`_Product.add_pair_sigmas`) in the order of their ids."""
        prod, ps = self.prod, self.prod.ps
        sids = np.empty(len(self.frontier_codes), dtype=np.int64)
        for c0 in range(0, len(self.frontier_codes), CHUNK_ROWS):
            keys, bits, svals = prod.pair_keys(self.frontier_codes[c0:c0 + CHUNK_ROWS])
            u, first, inv = np.unique(keys, return_index=True, return_inverse=True)
            ids_u = np.empty(len(u), dtype=np.int64)
            new_at: list[int] = []
            for j, kb in enumerate(u.tolist()):
                sid = ps.index.get(kb)
                if sid is None:  # ids in order: add_pair_sigmas appends in the same order
                    sid = ps.index[kb] = len(ps.index)
                    new_at.append(j)
                ids_u[j] = sid
            if new_at:
                na = first[np.array(new_at)]
                prod.add_pair_sigmas([b[na] for b in bits], [s[na] for s in svals])
            sids[c0:c0 + CHUNK_ROWS] = ids_u[inv.reshape(-1)]
        return sids

    def decides(self, res: DiffResult, sids: np.ndarray, max_states: int, max_depth: int,
                incomplete: list[str]) -> bool:
        """Record the first mode difference; stop at the first command difference of this level
        (``res`` different, its sequence replayed) or at the budget (``res`` inconclusive)."""
        ps, depth = self.prod.ps, self.depth
        cmd_cls = np.asarray(ps.cmd_cls, dtype=np.int64)[sids]
        self.unknown_seen |= bool(np.asarray(ps.unknown, dtype=bool)[sids].any())
        hit = np.nonzero(cmd_cls >= 0)[0]
        if res.mode is None:
            mc = np.asarray(ps.mode_cls, dtype=np.int64)[sids]
            mh = np.nonzero(mc >= 0)[0]
            if len(mh):
                node, k = int(self.frontier_ids[mh[0]]), int(mc[mh[0]])
                res.mode = _confirm(res.old, res.new, "mode", self.inputs_of(node, k, None), "class representative")
        if len(hit):
            r = int(hit[0])
            node, k = int(self.frontier_ids[r]), int(cmd_cls[r])
            wit = ps.cmd_wit[int(sids[r])]
            res.difference = _confirm(res.old, res.new, "commands", self.inputs_of(node, k, wit),
                                      "z3 witness in the class" if wit is not None else "class representative")
            res.verdict, res.depth = "different", depth + 1
            if self.unknown_seen or incomplete:
                res.notes.append("some comparisons were undecided (solver unknown or classes without a float "
                                 "representative): a shorter distinguishing sequence may exist")
            return True
        if self.n_nodes > max_states or depth + 1 >= max_depth:
            res.verdict, res.depth = "inconclusive", depth + 1
            res.reason = (f"no difference within depth {depth + 1} ({self.n_nodes} states); not proved equivalent "
                          + (f"(--max-states {max_states})" if self.n_nodes > max_states
                             else f"(--max-depth {max_depth})"))
            return True
        return False

    def successors(self, sids: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """One successor per frontier state and class group, in chunks of about CHUNK_ROWS (state,
        group) rows: per chunk the new ones (key, codes, parent id, class), first occurrence first."""
        prod, ps = self.prod, self.prod.ps
        level: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        gs_all = np.asarray(ps.g_start, dtype=np.int64)[sids]
        gc_all = np.asarray(ps.g_count, dtype=np.int64)[sids]
        cum = np.cumsum(gc_all)
        lo = 0
        while lo < len(gc_all):
            base = int(cum[lo - 1]) if lo else 0
            hi = max(int(np.searchsorted(cum, base + CHUNK_ROWS, side="right")), lo + 1)
            gs, gc = gs_all[lo:hi], gc_all[lo:hi]
            src_local = np.repeat(np.arange(lo, hi), gc)
            off = np.arange(len(src_local)) - np.repeat(np.cumsum(gc) - gc, gc)
            grp = np.repeat(gs, gc) + off
            rows = self.frontier_codes[src_local]
            lcodes = ps.cat_codes[grp]
            posts = []
            for si, (s, enc) in enumerate(zip(prod.sides, prod.encs, strict=True)):
                cols = rows[:, :prod.na] if si == 0 else rows[:, prod.na:]
                lc = lcodes[:, :prod.na] if si == 0 else lcodes[:, prod.na:]
                posts.append(enc.encode(s.eng.successors(enc.env(cols), lc)))
            post = np.concatenate(posts, axis=1)
            keys = prod.packer.keys(post)
            self.n_edges += len(keys)
            uk, fi = np.unique(keys, return_index=True)
            new = self.lookup(uk) < 0
            level.append((uk[new], post[fi[new]], self.frontier_ids[src_local[fi[new]]], ps.cat_cls[grp[fi[new]]]))
            lo = hi
        return level

    def advance(self, level: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]) -> bool:
        """The new states of ``level`` become the frontier and a run of the visited set; False
        where there is none (the product is explored)."""
        lk = np.concatenate([x[0] for x in level]) if level else np.zeros(0, dtype=self.runs[0][0].dtype)
        if not len(lk):
            return False
        nk, ni = np.unique(lk, return_index=True)
        ids = np.arange(self.n_nodes, self.n_nodes + len(nk), dtype=np.int64)
        self.n_nodes += len(nk)
        self.depth += 1
        self.parents.append(np.concatenate([x[2] for x in level])[ni])
        self.pcls.append(np.concatenate([x[3] for x in level])[ni])
        self.frontier_codes = np.concatenate([x[1] for x in level])[ni]
        self.frontier_ids = ids
        self.runs.append((nk, ids))
        while len(self.runs) >= 2 and len(self.runs[-2][0]) <= 2 * len(self.runs[-1][0]):
            (ka, ia), (kb, ib) = self.runs[-2], self.runs[-1]
            kk = np.concatenate([ka, kb])
            ii = np.concatenate([ia, ib])
            o = np.argsort(kk, kind="stable")
            self.runs[-2:] = [(kk[o], ii[o])]
        return True

    def stats(self) -> dict[str, Any]:
        prod = self.prod
        return {"states": self.n_nodes, "transitions": self.n_edges, "sigma_pairs": len(prod.ps.cmd_cls),
                "groups": prod.ps.n_groups, "levels": self.depth,
                "search_seconds": round(time.perf_counter() - self.t0, 3),
                "saturated": {f"{t}.{v}": c for t, e in zip(("OLD", "NEW"), prod.encs, strict=True)
                              for v, c in e.caps.items()}}


def _search(prod: _Product, res: DiffResult, max_states: int, max_depth: int, incomplete: list[str],
            verbose: bool) -> None:
    """Level by level until a difference, the budget, or an empty frontier; then the verdict."""
    s = _Search(prod)
    while True:
        sids = s.frontier_sigmas()
        if s.decides(res, sids, max_states, max_depth, incomplete) or not s.advance(s.successors(sids)):
            break
        if verbose:
            print(f"depth {s.depth}: +{len(s.frontier_ids)} states, {s.n_nodes} total, {s.n_edges} transitions, "
                  f"{len(prod.ps.cmd_cls)} sigma pairs, {time.perf_counter() - s.t0:.1f} s", file=sys.stderr,
                  flush=True)
    res.stats.update(s.stats())
    _conclude(res, s.depth, s.unknown_seen, incomplete)


def _conclude(res: DiffResult, depth: int, unknown_seen: bool, incomplete: list[str]) -> None:
    """The verdict where the search ended without a difference or a budget: the frontier is
    empty, the whole product is explored (every state within ``depth`` ticks of reset)."""
    if res.verdict == "different" or res.reason:
        if res.mode is None:
            res.mode_status = f"no difference within depth {res.depth}"
        return
    res.depth = depth
    if unknown_seen:
        incomplete.append("some output comparison was undecided (solver unknown)")
    if incomplete:
        res.verdict, res.reason = "inconclusive", "; ".join(incomplete)
    else:
        res.verdict = "equivalent"
    if res.mode is None:
        res.mode_status = ("the same on every tick" if not incomplete else
                           "no difference in the explored product")


# ---- rendering --------------------------------------------------------------------------------
def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    if v is None:
        return "-"
    return str(v)


def _spec_line(s: Spec) -> str:
    return f"{s.file} ({s.name} {s.version})"


def _table(d: Difference) -> list[str]:
    chans = [c for c in d.old[0] if c not in ("mode", "failsafe")]
    cols = [*chans, "mode", "failsafe"]
    first = d.channels[0]
    head = ["tick", *[f"{c} (old / new)" if c == cols[0] else c for c in cols]]
    rows: list[list[str]] = []
    for t in range(d.ticks):
        a, b = d.old[t], d.new[t]
        row = [str(t + 1)]
        for c in cols:
            mark = "*" if (t == d.ticks - 1 and c == first) else ""
            sep = " / " if a.get(c) == b.get(c) else " != "
            row.append(f"{mark}{_fmt(a.get(c))}{sep}{_fmt(b.get(c))}{mark}")
        rows.append(row)
    widths = [max(len(r[j]) for r in [head, *rows]) for j in range(len(head))]
    out = ["  " + "  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)).rstrip()]
    for r in rows:
        out.append("  " + "  ".join(x.ljust(w) for x, w in zip(r, widths, strict=True)).rstrip())
    out.append(f"  (*: the first differing {'channel' if d.what == 'commands' else 'output'}; "
               f"'!=': every value that differs)")
    out.append("  inputs per tick:")
    for t, inp in enumerate(d.inputs):
        out.append(f"    {t + 1}: " + ", ".join(f"{k}={_fmt(v)}" for k, v in inp.items()))
    return out


def render_text(r: DiffResult) -> str:
    st = r.stats
    lines = [f"pss-check diff: OLD {_spec_line(r.old)}", f"                NEW {_spec_line(r.new)}"]
    if "classes" in st:
        lines.append(f"joint input abstraction: {st['classes']} input classes ({st['features']} features; "
                     f"{st['features_old']} of OLD, {st['features_new']} of NEW)")
    if r.verdict == "equivalent" and st.get("same_model"):
        lines.append("EQUIVALENT: both specs load to the same model (up to source positions, comments, prose and "
                     "the order of declarations), so no search is needed")
    elif r.verdict == "equivalent":
        lines.append(f"EQUIVALENT: the same commands on every tick of every input sequence "
                     f"(product explored completely: {st.get('states')} states, {st.get('transitions')} "
                     f"transitions, {st.get('classes')} input classes; every state within {r.depth} ticks of reset)")
    elif r.verdict == "different" and r.difference is not None:
        d = r.difference
        lines.append(f"DIFFERENT: shortest distinguishing input sequence: {d.ticks} tick{'s' * (d.ticks != 1)}; "
                     f"first difference at tick {d.ticks}, channel {d.channels[0]} "
                     f"(OLD {_fmt(d.old[-1].get(d.channels[0]))}, NEW {_fmt(d.new[-1].get(d.channels[0]))})"
                     + (f"; also {', '.join(d.channels[1:])}" if len(d.channels) > 1 else ""))
        lines += _table(d)
        before = "" if d.ticks == 1 else (" on tick 1," if d.ticks == 2 else f" on ticks 1-{d.ticks - 1},")
        lines.append(f"  replayed through both generated shields: {'equal commands' + before if before else ''}"
                     f"{' ' if before else ''}different on tick {d.ticks}")
    else:
        lines.append(f"INCONCLUSIVE: {r.reason}")
    if r.mode is not None:
        m = r.mode
        lines.append(f"mode: differs first at tick {m.ticks} (OLD {m.old[-1]['mode']}, NEW {m.new[-1]['mode']}; "
                     f"shortest such sequence, replayed)")
    else:
        lines.append(f"mode: {r.mode_status}")
    lines.append(f"failsafe: {r.failsafe_status}")
    if r.failsafe is not None:
        lines += _table(r.failsafe)
    for n in r.notes:
        lines.append(f"note: {n}")
    if "states" in st:
        lines.append(f"explored: {st['states']} product states, {st['transitions']} transitions, "
                     f"{st['sigma_pairs']} sigma pairs, {st.get('queries', 0)} z3 output queries; "
                     f"{st.get('seconds', 0):.2f} s")
    return "\n".join(lines) + "\n"


def _diff_doc(d: Difference | None) -> dict[str, Any] | None:
    if d is None:
        return None
    return {"what": d.what, "ticks": d.ticks, "tick": d.ticks, "channel": d.channels[0], "channels": d.channels,
            "source": d.source,
            "trace": [{"tick": t + 1, "inputs": d.inputs[t], "old": d.old[t], "new": d.new[t]} for t in range(d.ticks)]}


def render_json(r: DiffResult) -> str:
    doc = {
        "schema": "pss-check-diff/1",
        "old": {"file": r.old.file, "name": r.old.name, "version": r.old.version, "sha256": r.old.sha256},
        "new": {"file": r.new.file, "name": r.new.name, "version": r.new.version, "sha256": r.new.sha256},
        "verdict": r.verdict,
        "exit_code": r.exit_code,
        "reason": r.reason,
        "depth": r.depth,
        "stats": r.stats,
        "difference": _diff_doc(r.difference),
        "mode": {"status": "differs" if r.mode is not None else r.mode_status, "difference": _diff_doc(r.mode)},
        "failsafe": {"status": r.failsafe_status, "difference": _diff_doc(r.failsafe)},
        "notes": r.notes,
    }
    return json.dumps(doc, indent=2, default=_json_default) + "\n"


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def write_diff_traces(r: DiffResult, out_dir: Path) -> list[Path]:
    """The distinguishing sequences as pss-check traces: per spec, one JSON object per tick
    ``{"tick", "inputs", "expected"}`` (its own inputs and outputs), replayable with
    :func:`pss_check.traces.replay_file`: ``diff_old.jsonl``, ``diff_new.jsonl`` (commands),
    ``diff_mode_*.jsonl`` (mode) and ``diff_failsafe_*.jsonl`` (the fail-safe flag)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for tag, d in (("diff", r.difference), ("diff_mode", r.mode), ("diff_failsafe", r.failsafe)):
        if d is None:
            continue
        for side, spec, outs in (("old", r.old, d.old), ("new", r.new, d.new)):
            p = out_dir / f"{tag}_{side}.jsonl"
            with p.open("w") as fh:
                for t in range(d.ticks):
                    inp = {i.name: d.inputs[t][i.name] for i in spec.inputs}
                    exp = {k: v for k, v in outs[t].items() if k in spec.commands or k in ("mode", "failsafe")}
                    fh.write(json.dumps({"tick": t + 1, "inputs": inp, "expected": exp,
                                         "differs": t == d.ticks - 1}, default=_json_default) + "\n")
            written.append(p)
    return written


# ---- command line -----------------------------------------------------------------------------
@cli_main("pss-check diff")
def main(argv: list[str] | None = None) -> int:
    ap = OneLineParser(prog="pss-check diff",
                       description="Decide whether two PSS specs give the same commands on every input sequence "
                       "(exact product search; exit 0: equivalent), else print the shortest distinguishing "
                       "input sequence.",
                       epilog=exit_codes_epilog("1 the specs differ (a distinguishing sequence is printed)",
                                                "3 inconclusive (state budget, solver unknown, unsupported "
                                                "construct)"))
    ap.add_argument("old", help="the first (OLD) spec")
    ap.add_argument("new", help="the second (NEW) spec")
    ap.add_argument("--format", choices=("text", "json"), default="text")
    ap.add_argument("--max-states", type=int, default=limits.DIFF_MAX_STATES,
                    help=f"product states explored at most (default {limits.DIFF_MAX_STATES}, about 1.4 GB); "
                    "beyond: inconclusive")
    ap.add_argument("--max-depth", type=int, default=limits.DIFF_MAX_DEPTH,
                    help=f"ticks searched at most (default {limits.DIFF_MAX_DEPTH}); beyond: inconclusive")
    ap.add_argument("--save-traces", type=Path, metavar="DIR",
                    help="write the distinguishing sequences as pss-check traces (JSON lines)")
    ap.add_argument("--timeout-ms", type=int, default=solver.timeout_ms_default, help="z3 timeout per query")
    ap.add_argument("--verbose", action="store_true", help="print the search's progress on stderr")
    args = ap.parse_args(argv)
    at_least("--max-states", args.max_states, 1)
    at_least("--timeout-ms", args.timeout_ms, 1)
    at_least("--max-depth", args.max_depth, 1)
    if args.save_traces:
        check_output_dir(args.save_traces, "--save-traces")
    specs = []
    for p in (args.old, args.new):
        try:
            specs.append(load(Path(p)))
        except SpecError as exc:
            print(str(exc), file=sys.stderr)
            return EXIT_USAGE
        except OSError as exc:
            print(f"pss-check diff: error: {exc}", file=sys.stderr)
            return EXIT_USAGE
    r = diff_specs(specs[0], specs[1], args.max_states, args.timeout_ms, verbose=args.verbose,
                   max_depth=args.max_depth)
    sys.stdout.write(render_json(r) if args.format == "json" else render_text(r))
    if args.save_traces:
        write_diff_traces(r, args.save_traces)
    return r.exit_code


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
