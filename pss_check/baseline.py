"""Baselines: pin *what* a spec's accepted findings are, so a worse defect never hides behind them.

A property's ``expect:`` accepts a verdict ("this invariant is refuted, we know"); it says
nothing about *which* counterexample was accepted. A baseline file does, the way SARIF
baselines and linters' baseline files work: one entry per finding or property, with a stable
fingerprint of the evidence —

=====================  ================================================================
finding                fingerprint fields
=====================  ================================================================
property (a defect)    id, verdict, shortest length, the rules fired on each tick of it
property (no defect)   id, verdict
overlap                the rule pair (first, second) and the channel
dead-code              the rule and the statement
dead-override          the output
never-entered          the operational state
unbounded-counter      the counter
=====================  ================================================================

Line numbers are not part of a fingerprint (editing a comment above a rule changes nothing).
A property is a *defect* when an invariant or response is refuted, or a reachability
property's verdict is not the one wanted (``expect:``, else ``reachable``) — whatever
``expect:`` says, so that an accepted refutation is still pinned to its counterexample.

Comparing a run with a baseline (:func:`compare`) sorts every entry into *accepted* (same
fingerprint), *new* (a defect the baseline does not hold: a new overlap, dead branch, or
refutation of a property that was proved), *changed* (the same defect with other evidence: a
shorter counterexample, or one of the same length on which a rule fires that fires nowhere on
the baseline's), *improved* (the same defect, only a longer shortest counterexample or one of the
same length whose fired rules are among the baseline's) and *fixed* (a defect of the baseline that is gone). New
and changed entries are errors (``pss-check`` exits 1); improved ones are warnings, fixed ones
notes. A baseline never turns an error into a pass: a refutation without ``expect:`` stays an
error. How ``expect:`` and the baseline relate: ``expect:`` decides the verdict
(an unmet expectation is an error with or without a baseline); the baseline decides whether the
evidence is the accepted one. An accepted defect without a baseline entry gets a warning.

The file is JSON, deterministic (sorted, no timestamps), written by ``--write-baseline``.
``pss-check SPEC`` uses ``SPEC``'s sibling ``<stem>.baseline.json`` when it exists
(``--baseline FILE`` names another, ``--no-baseline`` ignores it).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pss_spec.interp import Executor, Interpreter
from pss_spec.model import Apply, Assign, If, Spec, Stmt

from .check import Result
from .findings import Finding
from .props import Verdict

__all__ = ["BASELINE_FORMAT", "Comparison", "Entry", "compare", "default_path", "entries", "read", "write"]

BASELINE_FORMAT = "pss-check-baseline/1"

#: finding codes that are defects and get an entry (with the data fields that identify them)
_KEYED: dict[str, tuple[str, ...]] = {
    "overlap": ("first", "second", "channel"),
    "dead-code": ("rule",),
    "dead-override": ("output",),
    "never-entered": ("state",),
    "unbounded-counter": ("counter",),
}


@dataclass(frozen=True)
class Entry:
    """One pinned finding: ``key`` names it, ``evidence`` is what was accepted about it."""

    key: str
    defect: bool
    evidence: dict[str, Any] = field(default_factory=dict)
    message: str = ""

    @property
    def fingerprint(self) -> str:
        blob = json.dumps({"key": self.key, "defect": self.defect, "evidence": self.evidence}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def to_json(self) -> dict[str, Any]:
        return {"key": self.key, "fingerprint": self.fingerprint, "defect": self.defect,
                "evidence": self.evidence, "message": self.message}


class _RecordingExecutor(Executor):
    """Records the rule of every assignment and apply that runs (in the interpreter's
    ``fired``, each rule once, in order)."""

    it: _Recorder

    def _record(self, s: Stmt) -> None:
        rid = self.it.rule_of.get(id(s))
        if rid is not None and rid not in self.it.fired:
            self.it.fired.append(rid)

    def visit_Assign(self, s: Assign, ctx: None) -> None:
        self._record(s)
        super().visit_Assign(s, ctx)

    def visit_Apply(self, s: Apply, ctx: None) -> None:
        self._record(s)
        super().visit_Apply(s, ctx)


class _Recorder(Interpreter):
    """The reference interpreter, also recording which rules execute a statement each tick."""

    executor = _RecordingExecutor

    def __init__(self, spec: Spec) -> None:
        self.rule_of: dict[int, str] = {}
        for r in spec.rules:
            for s in _walk(r.body):
                self.rule_of[id(s)] = r.id
        self.fired: list[str] = []
        super().__init__(spec)

    def step(self, inputs: Any) -> dict[str, Any]:
        self.fired = []
        return super().step(inputs)


def _walk(body: tuple[Stmt, ...]) -> list[Stmt]:
    out: list[Stmt] = []
    for s in body:
        out.append(s)
        if isinstance(s, If):
            for _c, b in s.branches:
                out.extend(_walk(b))
            out.extend(_walk(s.orelse))
    return out


def rules_fired(spec: Spec, inputs: list[dict[str, Any]]) -> list[list[str]]:
    """The rule ids that executed a statement on each tick of ``inputs`` (from reset)."""
    rec = _Recorder(spec)
    out = []
    for inp in inputs:
        rec.step(inp)
        out.append(list(rec.fired))
    return out


def _is_defect(v: Verdict) -> bool:
    if v.prop.kind == "reachable":
        want = {"reachable": "reachable", "unreachable": "unreachable"}.get(v.prop.expect, "reachable")
        return v.verdict in ("reachable", "unreachable") and v.verdict != want
    return v.verdict == "refuted"


def entries(result: Result) -> list[Entry]:
    """The entries of a run, sorted by key."""
    spec = result.spec
    out: list[Entry] = []
    for v in result.verdicts:
        defect = _is_defect(v)
        ev: dict[str, Any] = {"verdict": v.verdict}
        if defect and v.trace:
            ev["ticks"] = len(v.trace)
            ev["rules"] = rules_fired(spec, [t.inputs for t in v.trace])
        out.append(Entry(f"property:{v.prop.id}", defect, ev, f"property {v.prop.id} ({v.prop.kind}) {v.verdict}"))
    for f in result.findings:
        fields = _KEYED.get(f.code)
        if fields is None:
            continue
        ident = "/".join(str(f.data.get(k, "")) for k in fields)
        out.append(Entry(f"{f.code}:{ident}", True, {}, f.message))
    uniq = {e.key: e for e in out}  # one entry per key (the first finding of a kind wins)
    return [uniq[k] for k in sorted(uniq)]


def write(result: Result, path: Path) -> None:
    doc = {"format": BASELINE_FORMAT, "spec": {"name": result.spec.name, "version": result.spec.version},
           "entries": [e.to_json() for e in entries(result)]}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")


class BaselineError(ValueError):
    """A baseline file that cannot be read (not JSON, another format)."""


def read(path: Path) -> dict[str, Entry]:
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BaselineError(f"{path}: not a baseline file ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != BASELINE_FORMAT or not isinstance(doc.get("entries"), list):
        raise BaselineError(f"{path}: not a {BASELINE_FORMAT} file")
    out: dict[str, Entry] = {}
    for e in doc["entries"]:
        try:
            out[str(e["key"])] = Entry(str(e["key"]), bool(e["defect"]), dict(e.get("evidence", {})),
                                       str(e.get("message", "")))
        except (KeyError, TypeError, ValueError) as exc:
            raise BaselineError(f"{path}: malformed entry {e!r} ({exc})") from None
    return out


def default_path(spec_path: Path) -> Path:
    """``pss.yaml`` -> ``pss.baseline.json`` beside it."""
    return spec_path.with_name(spec_path.stem + ".baseline.json")


@dataclass
class Comparison:
    path: str
    accepted: list[Entry] = field(default_factory=list)
    new: list[Entry] = field(default_factory=list)
    changed: list[tuple[Entry, Entry]] = field(default_factory=list)  # (baseline, now)
    fixed: list[Entry] = field(default_factory=list)
    improved: list[tuple[Entry, Entry]] = field(default_factory=list)  # same defect, milder evidence

    @property
    def regressions(self) -> int:
        return len(self.new) + len(self.changed)

    def summary(self) -> str:
        return (f"baseline {self.path}: {len(self.accepted)} accepted, {len(self.new)} new, "
                f"{len(self.changed)} changed, {len(self.improved)} improved, {len(self.fixed)} fixed")


def _what_changed(old: Entry, now: Entry) -> str:
    a, b = old.evidence, now.evidence
    if "ticks" in a and "ticks" in b:
        if b["ticks"] != a["ticks"]:
            kind = "shorter" if b["ticks"] < a["ticks"] else "longer"
            return f"{kind} counterexample: {b['ticks']} ticks instead of {a['ticks']}"
        extra = sorted(_fired(b) - _fired(a))
        if extra:
            return (f"same length ({b['ticks']} ticks), rules fired that fire nowhere on the baseline's "
                    f"counterexample: {','.join(extra)}")
        return f"same length ({b['ticks']} ticks), other rules fired: {_rules_text(b)} instead of {_rules_text(a)}"
    if "ticks" in b:
        return f"now refuted ({b['ticks']} ticks); the baseline has {a.get('verdict')}"
    return f"verdict {a.get('verdict')} -> {b.get('verdict')}"


def _fired(ev: dict[str, Any]) -> set[str]:
    """The rules that fire anywhere on a counterexample."""
    return {r for tick in ev.get("rules", []) for r in tick}


def _milder(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """The same defect, harder to trigger or less entangled: a longer shortest counterexample, or
    one of the same length on which no rule fires that fires nowhere on the baseline's.

    The rules are compared as the set fired over the whole trace, not tick by tick: two shortest
    counterexamples of the same length may reach the violation by different paths (another
    representative input, another order of the same rules), and a per-tick comparison then calls
    a fix a regression (issue 11 section 3 exposed it: with the physical ranges the reverted bad
    edit's counterexample fires R1 on tick 4 instead of tick 1).
    """
    ta, tb = a.get("ticks", 0), b.get("ticks", 0)
    if not ta or not tb:
        return False
    if tb > ta:
        return True
    return tb == ta and _fired(b) <= _fired(a)


def _rules_text(ev: dict[str, Any]) -> str:
    return " | ".join(",".join(t) or "-" for t in ev.get("rules", []))


def compare(result: Result, base: dict[str, Entry], path: str) -> Comparison:
    now = {e.key: e for e in entries(result)}
    c = Comparison(path)
    for key, e in now.items():
        old = base.get(key)
        if old is None:
            if e.defect:
                c.new.append(e)
        elif old.fingerprint == e.fingerprint:
            c.accepted.append(e)
        elif e.defect and not old.defect:
            c.new.append(e)
        elif e.defect:
            (c.improved if _milder(old.evidence, e.evidence) else c.changed).append((old, e))
        elif old.defect:
            c.fixed.append(old)
        else:
            c.accepted.append(e)  # a non-defect verdict that moved between non-defects
    for key, old in base.items():
        if key not in now and old.defect:
            c.fixed.append(old)
    return c


def expected_but_unpinned(result: Result) -> list[Entry]:
    """Defects accepted only by ``expect:`` (no baseline to pin their evidence)."""
    accepted = {f"property:{v.prop.id}" for v in result.verdicts if v.prop.expect and not v.failed_expectation}
    return [e for e in entries(result) if e.defect and e.key in accepted]


def findings(c: Comparison, loc: Any) -> list[Finding]:
    """The comparison as findings: new and changed are errors, fixed are notes."""
    out = [Finding("note", "baseline", c.summary(), loc)]
    for e in c.new:
        out.append(Finding("error", "baseline-new", f"new defect not in the baseline: {e.message}", loc,
                           [f"fingerprint {e.fingerprint}", *_evidence_lines(e)], {"key": e.key}))
    for old, e in c.changed:
        out.append(Finding("error", "baseline-changed", f"{e.key}: {_what_changed(old, e)}", loc,
                           [f"baseline fingerprint {old.fingerprint}, now {e.fingerprint}",
                            *(f"baseline: {ln}" for ln in _evidence_lines(old)),
                            *(f"now:      {ln}" for ln in _evidence_lines(e))], {"key": e.key}))
    for old, e in c.improved:
        out.append(Finding("warning", "baseline-improved", f"{e.key}: {_what_changed(old, e)} (harder to "
                           "trigger or fewer rules involved; update the baseline with --write-baseline)", loc,
                           [f"baseline fingerprint {old.fingerprint}, now {e.fingerprint}"], {"key": e.key}))
    for e in c.fixed:
        out.append(Finding("note", "baseline-fixed", f"fixed since the baseline: {e.message}", loc,
                           [f"fingerprint {e.fingerprint}"], {"key": e.key}))
    return out


def _evidence_lines(e: Entry) -> list[str]:
    if "ticks" in e.evidence:
        return [f"{e.evidence['ticks']} ticks; rules fired per tick: {_rules_text(e.evidence)}"]
    return []
