"""TChecker export: golden files, a line-based checker of the declarations it emits, an
interpreter of the emitted subset (the exported transition relation is pss-check's graph), and,
where TChecker's tools are installed, ``tck-syntax`` and ``tck-reach`` against pss-check.

Regenerate the golden files after an intended change with
``PSS_UPDATE_GOLDEN=1 pytest tests/pss_check/test_export_tchecker.py``.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

import pss_check.export_tchecker as tck
from pss_check.check import run_check
from pss_check.engine.explore import explore
from pss_check.export_promela import ExportError, build_model, property_exprs
from pss_check.export_tchecker import TCheckerExpr, export_tchecker
from pss_spec import load
from pss_spec.expr import NODE_TYPES
from pss_spec.quoting import TCHECKER_KEYWORDS, tchecker_id

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = Path(__file__).with_name("golden")
TINY = Path(__file__).with_name("specs") / "tiny.yaml"
UPDATE = os.environ.get("PSS_UPDATE_GOLDEN") == "1"
SPECS = {"pss": ROOT / "pss_spec" / "specs" / "pss.yaml",
         "pss_fixed": ROOT / "pss_spec" / "specs" / "pss_fixed.yaml",
         "pss_paper": ROOT / "pss_spec" / "specs" / "pss_paper.yaml",
         "tiny": TINY}
TCK_SYNTAX = shutil.which("tck-syntax")
TCK_REACH = shutil.which("tck-reach")
NO_TCHECKER = "TChecker is not installed (tck-syntax/tck-reach from github.com/ticktac-project/tchecker on PATH)"

_ID = r"[A-Za-z_][A-Za-z0-9_.]*"
_INT = r"-?[0-9]+"


# ---- a line-based checker of the declarations the exporter emits -----------------------------
@dataclass
class Model:
    system: str = ""
    events: set[str] = field(default_factory=set)
    ints: dict[str, tuple[int, int, int]] = field(default_factory=dict)  # name -> (min, max, init)
    processes: list[str] = field(default_factory=list)
    locations: dict[str, dict[str, dict[str, str]]] = field(default_factory=dict)  # proc -> loc -> attrs
    edges: list[tuple[str, str, str, str, dict[str, str]]] = field(default_factory=list)
    syncs: list[list[tuple[str, str]]] = field(default_factory=list)


def _attrs(text: str, where: str) -> dict[str, str]:
    """``key:value:key:value`` (values hold no ``:``, ``{``, ``}``, ``#``, ``@``)."""
    assert not re.search(r"[{}#@]", text), where
    parts = text.split(":")
    assert len(parts) % 2 == 0, f"{where}: attributes are key:value pairs"
    out: dict[str, str] = {}
    for k, v in zip(parts[::2], parts[1::2], strict=True):
        k = k.strip()
        assert re.fullmatch(_ID, k) and k not in out, f"{where}: attribute key {k!r}"
        out[k] = v.strip()
    return out


def _names(code: str) -> set[str]:
    return set(re.findall(_ID, code)) - TCHECKER_KEYWORDS


def parse(text: str) -> Model:
    """Parse and check: declared before use, well-formed attributes, ints in range."""
    m = Model()
    lines = text.split("\n")
    assert lines[-1] == "", "ends with a newline"
    decls: list[tuple[int, str]] = []
    i = 0
    while i < len(lines) - 1:
        ln = lines[i]
        i += 1
        if not ln or ln.startswith("#"):
            continue
        start = i
        if "{" in ln and "}" not in ln:  # an attribute value over several lines, up to a line "}"
            while lines[i] != "}":
                assert "#" not in lines[i] and "{" not in lines[i], f"line {i + 1}"
                ln += "\n" + lines[i]
                i += 1
            ln += "}"
            i += 1
        decls.append((start, ln))
    assert decls and re.fullmatch(f"system:{_ID}", decls[0][1]), "the system declaration comes first"
    m.system = decls[0][1].split(":", 1)[1]
    for no, d in decls[1:]:
        where = f"line {no}: {d[:60]!r}"
        head, _, rest = d.partition("{")
        attrs = _attrs(rest[:-1], where) if rest else {}
        assert not rest or rest.endswith("}"), where
        f = head.split(":")
        kind = f[0]
        assert all(re.fullmatch(_ID, x) or re.fullmatch(_INT, x) or "@" in x for x in f), where
        if kind == "event":
            assert len(f) == 2 and f[1] not in m.events, where
            m.events.add(f[1])
        elif kind == "int":
            assert len(f) == 6 and f[1] == "1" and f[5] not in m.ints, where
            lo, hi, init = int(f[2]), int(f[3]), int(f[4])
            assert lo <= init <= hi, where
            m.ints[f[5]] = (lo, hi, init)
        elif kind == "process":
            assert len(f) == 2 and f[1] not in m.processes, where
            m.processes.append(f[1])
            m.locations[f[1]] = {}
        elif kind == "location":
            assert len(f) == 3 and f[1] in m.processes and f[2] not in m.locations[f[1]], where
            assert set(attrs) <= {"initial", "committed", "labels"}, where
            assert attrs.get("initial", "") == "" and attrs.get("committed", "") == "", where
            if "labels" in attrs:
                assert all(re.fullmatch(_ID, lab) for lab in attrs["labels"].split(",")), where
            m.locations[f[1]][f[2]] = attrs
        elif kind == "edge":
            assert len(f) == 5, where
            p, src, dst, ev = f[1:]
            assert p in m.processes and src in m.locations[p] and dst in m.locations[p], where
            assert ev in m.events, where
            assert set(attrs) <= {"provided", "do"}, where
            locals_ = set(re.findall(rf"\blocal ({_ID})", attrs.get("do", "")))
            for k, code in attrs.items():
                assert code, f"{where}: empty {k}"
                undeclared = _names(code) - set(m.ints) - locals_
                assert not undeclared, f"{where}: {k} uses undeclared {sorted(undeclared)}"
                assert code.count("(") == code.count(")"), where
            do = attrs.get("do", "")
            # statement ifs close with end; term ifs are (if c then a else b)
            assert len(re.findall(r"(?<!\()\bif\b", do)) == len(re.findall(r"\bend\b", do)), f"{where}: if/end"
            m.edges.append((p, src, dst, ev, attrs))
        elif kind == "sync":
            pairs = [tuple(x.split("@")) for x in f[1:]]
            assert len(pairs) >= 2, where
            for pe in pairs:
                assert len(pe) == 2 and pe[0] in m.processes and pe[1] in m.events, where
            m.syncs.append([(a, b) for a, b in pairs])
        else:
            raise AssertionError(f"{where}: unknown declaration {kind!r}")
    for p, locs in m.locations.items():
        assert sum("initial" in a for a in locs.values()) == 1, f"process {p}: one initial location"
    return m


def _check_model(text: str, path: Path) -> Model:
    spec = load(path)
    mdl = build_model(spec)
    m = parse(text)
    assert m.processes == ["input", "shield"]
    assert set(m.locations["input"]) == {"pick"}
    # one self-loop of 'input' per input class, on the synchronised event tick (or hold)
    inp = [e for e in m.edges if e[0] == "input"]
    assert len(inp) == mdl.n_classes and all(e[1] == e[2] == "pick" for e in inp)
    assert [("input", "tick"), ("shield", "tick")] in m.syncs
    for e in inp:
        assert set(e[4]) <= {"do"} and all(re.fullmatch(r"a\d+ = 1", s.strip()) for s in e[4].get("do", "a0 = 1")
                                                 .split(";"))
    # shield: the rules edge, the end of the tick, one sink location per property
    rules = [e for e in m.edges if e[0] == "shield" and e[3] == "tick"]
    assert len(rules) == 1 and rules[0][1:3] == ("tick", "done")
    assert m.locations["shield"]["done"] == {"committed": ""}
    sinks = {loc for loc, a in m.locations["shield"].items() if "labels" in a}
    assert len(sinks) == len(spec.properties)
    assert all(m.locations["shield"][s]["labels"] == s for s in sinks)
    outs = {e[1] for e in m.edges if e[0] == "shield"}
    assert outs == {"tick", "done"}  # the sinks have no way out; everything else has one
    assert {e[2] for e in m.edges if e[0] == "shield" and e[1] == "done"} >= {"tick"}
    # every state variable is an int in its range; the atoms are 0 between ticks
    for v in spec.variables:
        lo, hi, _init = m.ints[f"v_{v.name}"]
        if v.name in mdl.caps:
            assert (lo, hi) == (0, mdl.caps[v.name])
    assert all(m.ints[a] == (0, 1, 0) for a in m.ints if re.fullmatch(r"a\d+", a))
    # saturation follow-ups: one edge per counter coming down and value up to its cap
    sat = [e for e in m.edges if e[3] == "saturate"]
    assert len(sat) == sum(mdl.caps[c] for c in mdl.countdown_counters())
    return m


# ---- golden files ------------------------------------------------------------------------------
def _export_fresh(path: Path, out: Path) -> str:
    # a fresh process, as a user runs it: the text depends only on the spec
    subprocess.run([sys.executable, "-m", "pss_check.cli", "export", str(path), "--to", "tchecker", "-o", str(out)],
                   cwd=ROOT, check=True, env={**os.environ, "PYTHONHASHSEED": "0"})
    return out.read_text()


@pytest.mark.parametrize("name", list(SPECS))
def test_golden(name: str, tmp_path: Path) -> None:
    text = _export_fresh(SPECS[name], tmp_path / f"{name}.tck")
    path = GOLDEN / f"{name}.tck"
    if UPDATE:
        path.write_text(text)
    assert path.read_text() == text, f"{path} is stale: run PSS_UPDATE_GOLDEN=1 pytest {__file__}"


@pytest.mark.parametrize("name", list(SPECS))
def test_golden_files_are_well_formed(name: str) -> None:
    _check_model((GOLDEN / f"{name}.tck").read_text(), SPECS[name])


def test_in_process_export_is_the_golden_file() -> None:
    assert export_tchecker(load(TINY)) == (GOLDEN / "tiny.tck").read_text()


# ---- the expression backend --------------------------------------------------------------------
def test_visitor_covers_every_node_type() -> None:
    assert not [t.__name__ for t in NODE_TYPES if not hasattr(TCheckerExpr, "visit_" + t.__name__)]


def test_booleans_are_0_1_terms_without_or() -> None:
    vis = TCheckerExpr(build_model(load(TINY)), lambda n: "w_" + n, lambda n: "v_" + n, lambda c: "ch_" + c)
    a, b, c = "x", vis.compare("y", "<", "3"), "z"
    assert b == "(if y < 3 then 1 else 0)" and vis.cond(b) == "y < 3"
    ab = vis.bor(a, b)
    assert vis.bor(ab, c) == "(if x + (if y < 3 then 1 else 0) + z > 0 then 1 else 0)"  # flattened
    assert vis.cond(vis.bor(ab, c)) == "x + (if y < 3 then 1 else 0) + z > 0"
    assert vis.band(a, c) == "(x * z)" and vis.bnot(a) == "(1 - x)"
    assert vis.band("1", a) == a and vis.bor("0", a) == a and vis.bnot("1") == "0"
    assert vis.ite(b, "4", "5") == "(if y < 3 then 4 else 5)"
    text = export_tchecker(load(TINY))
    assert "||" not in text and "?" not in text and "!(" not in text


def test_colliding_names_are_an_export_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tck, "tchecker_id", lambda s: "same")
    with pytest.raises(ExportError, match="same TChecker identifier"):
        export_tchecker(load(TINY))


def test_hostile_names_and_text_stay_in_comments() -> None:
    doc = yaml.safe_load(TINY.read_text())
    evil = "x}\nsystem:evil{do: v_c = 7} # :@{"
    doc["name"] = doc["version"] = doc["description"] = evil
    ids = {}
    for p in doc["properties"]:
        p["description"] = evil
        ids[tchecker_id(f"{p['id']} {evil}")] = p["id"]
        p["id"] = f"{p['id']} {evil}"
    spec = load(yaml.safe_dump(doc, sort_keys=False))
    text = export_tchecker(spec)
    m = parse(text)
    assert re.fullmatch(_ID, m.system) and m.system not in TCHECKER_KEYWORDS
    assert all(re.fullmatch(_ID, i) and i not in TCHECKER_KEYWORDS for i in ids)
    # outside comments, the hostile spec's file is the clean one with other names
    def code(t: str) -> list[str]:
        return [ln for ln in t.split("\n") if not ln.startswith("#")]
    renamed = "\n".join(code(text)).replace(f"system:{m.system}", "system:tiny")
    for new, old in ids.items():
        renamed = renamed.replace(new, old)
    assert renamed.split("\n") == code(export_tchecker(load(TINY)))
    assert all(evil not in ln for ln in text.split("\n"))  # comments are one line: the newline is gone


# ---- TChecker itself, where installed ----------------------------------------------------------
@pytest.mark.skipif(TCK_SYNTAX is None, reason=NO_TCHECKER)
@pytest.mark.parametrize("name", list(SPECS))
def test_tck_syntax_accepts_the_golden_files(name: str) -> None:
    r = subprocess.run([str(TCK_SYNTAX), "-c", str(GOLDEN / f"{name}.tck")], capture_output=True, text=True,
                       timeout=120, check=False)
    assert r.returncode == 0 and "ERROR" not in r.stdout + r.stderr, r.stdout + r.stderr


def _reach(path: Path, *args: str) -> str:
    r = subprocess.run([str(TCK_REACH), "-a", "reach", *args, str(path)], capture_output=True, text=True,
                       timeout=600, check=False)
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout


def _tchecker_agrees(path: Path, tmp: Path) -> None:
    spec = load(path)
    m = build_model(spec)
    g = explore(m.ab, property_exprs(spec))
    assert not g.truncated
    f = tmp / "m.tck"
    f.write_text(export_tchecker(spec, build_model(spec, m.ab, g.caps)))
    # the configurations at 'tick', less the response monitors, are pss-check's discrete states
    _reach(f, "-C", "graph", "-o", str(tmp / "g.dot"))
    seen = set()
    for ln in (tmp / "g.dot").read_text().splitlines():
        hit = re.search(r'intval="([^"]*)".*vloc="<pick,tick>"', ln)
        if hit:
            val = dict(kv.split("=") for kv in hit.group(1).split(","))
            seen.add(tuple(val["v_" + v.name] for v in spec.variables))
    assert len(seen) == g.n_states
    # each property's location is reachable exactly where pss-check refutes it (or finds the witness)
    verdicts = {v.prop.id: v.verdict for v in run_check(spec).verdicts}
    for p in spec.properties:
        label = ("reach_" if p.kind == "reachable" else "fail_") + p.id
        out = _reach(f, "-l", label)
        reachable = re.search(r"REACHABLE (true|false)", out)
        assert reachable is not None, out
        expect = verdicts[p.id] in ("refuted", "reachable")
        assert (reachable.group(1) == "true") == expect, (p.id, verdicts[p.id], out)


@pytest.mark.skipif(TCK_REACH is None, reason=NO_TCHECKER)
def test_tck_reach_agrees_with_pss_check_on_tiny(tmp_path: Path) -> None:
    _tchecker_agrees(TINY, tmp_path)


@pytest.mark.slow
@pytest.mark.skipif(TCK_REACH is None, reason=NO_TCHECKER)
def test_tck_reach_agrees_with_pss_check_on_the_paper_spec(tmp_path: Path) -> None:
    _tchecker_agrees(SPECS["pss_paper"], tmp_path)


# ---- an interpreter of the subset of TChecker the exporter emits (CI has no TChecker) ----------
# It follows the file-format doc's semantics: a transition runs the do: of its synchronised edges
# one after the other (input first), its guards read the state before; an assignment that leaves
# an int's range makes the transition not executable; locals are unbounded.
_TOKENS = re.compile(r"\s*(?:(-?\d+)(?![A-Za-z_])|([A-Za-z_][A-Za-z0-9_.]*)|(==|!=|<=|>=|&&|[-+*/%()<>!=;]))")
_CMP = {"==": lambda a, b: a == b, "!=": lambda a, b: a != b, "<": lambda a, b: a < b,
        "<=": lambda a, b: a <= b, ">": lambda a, b: a > b, ">=": lambda a, b: a >= b}
Env = dict[str, int]
Fn = Callable[[Env], int]


class NotExecutable(Exception):
    pass


def _op(op: str, x: Fn, y: Fn) -> Fn:
    if op == "&&":
        return lambda e: int(bool(x(e)) and bool(y(e)))
    if op == "+":
        return lambda e: x(e) + y(e)
    if op == "-":
        return lambda e: x(e) - y(e)
    return lambda e: x(e) * y(e)


class _Code:
    """Compiles a provided:/do: value into closures (no eval)."""

    def __init__(self, text: str, ints: dict[str, tuple[int, int, int]]) -> None:
        self.toks: list[str] = []
        pos, text = 0, text.strip()
        while pos < len(text):
            mt = _TOKENS.match(text, pos)
            assert mt and mt.end() > pos, text[pos:pos + 40]
            self.toks.append(next(g for g in mt.groups() if g is not None))
            pos = mt.end()
        self.i = 0
        self.ints = ints

    def peek(self) -> str:
        return self.toks[self.i] if self.i < len(self.toks) else ""

    def take(self, want: str | None = None) -> str:
        t = self.peek()
        assert want is None or t == want, (want, t, self.toks[max(0, self.i - 8):self.i + 3])
        self.i += 1
        return t

    # expressions: && < relations < + - < * / % < unary - ! < primary
    def conj(self) -> Fn:
        a = self.rel()
        while self.peek() == "&&":
            self.take()
            b = self.rel()
            a = _op("&&", a, b)
        return a

    def rel(self) -> Fn:
        a = self.add()
        if self.peek() in _CMP:
            f = _CMP[self.take()]
            b = self.add()
            return lambda e: int(f(a(e), b(e)))
        return a

    def add(self) -> Fn:
        a = self.mul()
        while self.peek() in ("+", "-"):
            op, b = self.take(), self.mul()
            a = _op(op, a, b)
        return a

    def mul(self) -> Fn:
        a = self.unary()
        while self.peek() in ("*", "/", "%"):
            op, b = self.take(), self.unary()
            assert op == "*", "the exporter writes no division"
            a = _op(op, a, b)
        return a

    def unary(self) -> Fn:
        if self.peek() == "-":
            self.take()
            a = self.unary()
            return lambda e: -a(e)
        if self.peek() == "!":
            self.take()
            a = self.unary()
            return lambda e: int(not a(e))
        return self.primary()

    def primary(self) -> Fn:
        t = self.take()
        if re.fullmatch(r"-?\d+", t):
            k = int(t)
            return lambda e: k
        if t == "(":
            if self.peek() == "if":
                self.take()
                c = self.conj()
                self.take("then")
                a = self.conj()
                self.take("else")
                b = self.conj()
                self.take(")")
                return lambda e: a(e) if c(e) else b(e)
            a = self.conj()
            self.take(")")
            return a
        assert re.fullmatch(_ID, t) and t not in TCHECKER_KEYWORDS, t
        return lambda e: e[t]

    # statements
    def seq(self, stops: tuple[str, ...] = ("",)) -> Callable[[Env], None]:
        body: list[Callable[[Env], None]] = []
        while self.peek() not in stops:
            body.append(self.stmt())
            if self.peek() == ";":
                self.take()

        def run(e: Env) -> None:
            for s in body:
                s(e)
        return run

    def stmt(self) -> Callable[[Env], None]:
        t = self.take()
        if t == "nop":
            return lambda e: None
        if t == "if":
            c = self.conj()
            self.take("then")
            a = self.seq(("else", "end"))
            b = self.seq(("end",)) if self.take() == "else" else (lambda e: None)
            if self.toks[self.i - 1] != "end":
                self.take("end")
            return lambda e: a(e) if c(e) else b(e)
        if t == "local":
            name = self.take()
            assert name not in self.ints
            self.take("=")
            v = self.add()
            return lambda e: e.__setitem__(name, v(e))
        assert t in self.ints or re.fullmatch(_ID, t), t
        self.take("=")
        v = self.add()
        bounds = self.ints.get(t)

        def assign(e: Env) -> None:
            x = v(e)
            if bounds is not None and not bounds[0] <= x <= bounds[1]:
                raise NotExecutable(t)
            e[t] = x
        return assign


class Sim:
    """The transition relation of an exported file, from the 'tick' configurations."""

    def __init__(self, text: str) -> None:
        m = self.m = parse(text)

        def code(attrs: dict[str, str], key: str, stmt: bool) -> Any:
            if key not in attrs:
                return (lambda e: None) if stmt else (lambda e: 1)
            c = _Code(attrs[key], m.ints)
            out = c.seq() if stmt else c.conj()
            assert c.i == len(c.toks)
            return out
        self.inputs = [(ev, code(a, "do", True)) for p, _s, _d, ev, a in m.edges if p == "input"]
        self.rules = next(code(a, "do", True) for p, s, _d, ev, a in m.edges if p == "shield" and ev == "tick")
        self.ends = [(d, code(a, "provided", False), code(a, "do", True))
                     for p, s, d, _ev, a in m.edges if p == "shield" and s == "done"]
        self.names = list(m.ints)

    def successors(self, state: tuple[int, ...]) -> tuple[set[tuple[int, ...]], set[str]]:
        nxt: set[tuple[int, ...]] = set()
        sinks: set[str] = set()
        for ev, do in self.inputs:
            if ev == "hold":
                nxt.add(state)
                continue
            env = dict(zip(self.names, state, strict=True))
            try:
                do(env)
                self.rules(env)
            except NotExecutable:
                continue
            for dst, guard, act in self.ends:
                if not guard(env):
                    continue
                if dst != "tick":
                    sinks.add(dst)
                    continue
                e2 = dict(env)
                try:
                    act(e2)
                except NotExecutable:
                    continue
                nxt.add(tuple(e2[n] for n in self.names))
        return nxt, sinks

    def initial(self) -> tuple[int, ...]:
        return tuple(self.m.ints[n][2] for n in self.names)

    def explore(self) -> tuple[set[tuple[int, ...]], set[str]]:
        seen, todo, sinks = {self.initial()}, [self.initial()], set()
        while todo:
            nxt, hit = self.successors(todo.pop())
            sinks |= hit
            for s in nxt - seen:
                seen.add(s)
                todo.append(s)
        return seen, sinks


COUNTDOWN = TINY.read_text().replace(
    "  latch: {type: flag, description: l}\n",
    "  latch: {type: flag, description: l}\n  k: {type: counter, description: hold}\n").replace(
    "  - id: R2\n", "  - id: R1b\n    description: hold\n    when: u1\n    do: [{set: {k: k + 1 tick}}]\n"
    "    else: [{if: k > 0, then: [{set: {k: k - 1 tick}}]}]\n  - id: R2\n").replace(
    "    when: c > N\n", "    when: c > N and k > 2 ticks\n")


@pytest.mark.parametrize("src", [TINY.read_text(), COUNTDOWN], ids=["tiny", "countdown"])
def test_the_exported_model_is_pss_checks_graph(src: str) -> None:
    spec = load(src)
    m = build_model(spec)
    g = explore(m.ab, property_exprs(spec))
    assert not g.truncated
    model = build_model(spec, m.ab, g.caps)
    if src == COUNTDOWN:
        assert model.countdown_counters() == ["k"]  # the shadow runs and the saturate edges are used
    sim = Sim(export_tchecker(spec, model))
    seen, sinks = sim.explore()
    idx = [sim.names.index("v_" + v.name) for v in spec.variables]
    assert len({tuple(s[i] for i in idx) for s in seen}) == g.n_states
    verdicts = {v.prop.id: v.verdict for v in run_check(spec).verdicts}
    for p in spec.properties:
        sink = ("reach_" if p.kind == "reachable" else "fail_") + p.id
        assert (sink in sinks) == (verdicts[p.id] in ("refuted", "reachable")), (p.id, verdicts[p.id])


def _tick_config(sim: Sim, spec: Any, model: Any, state: dict[str, Any]) -> tuple[int, ...]:
    env = {n: sim.m.ints[n][2] for n in sim.names}
    for v in spec.variables:
        x = state[v.name]
        env["v_" + v.name] = model.domains[v.name].index(x) if v.kind == "value" else int(x)
    return tuple(env[n] for n in sim.names)


@pytest.mark.parametrize(("name", "budget", "sample"), [("pss_paper", None, 24), ("pss", 3000, 8)])
def test_successors_of_sampled_states_are_pss_checks(name: str, budget: int | None, sample: int) -> None:
    spec = load(SPECS[name])
    m = build_model(spec)
    g = explore(m.ab, property_exprs(spec), **({"max_states": budget} if budget else {}))
    model = build_model(spec, m.ab, g.caps)
    sim = Sim(export_tchecker(spec, model))
    idx = [sim.names.index("v_" + v.name) for v in spec.variables]
    expanded = np.unique(g.src)
    nodes = expanded[np.linspace(0, len(expanded) - 1, sample).astype(int)]
    for node in nodes:
        nxt, _ = sim.successors(_tick_config(sim, spec, model, g.state(int(node))))
        got = {tuple(s[i] for i in idx) for s in nxt}
        want = {tuple(_tick_config(sim, spec, model, g.state(int(d)))[i] for i in idx)
                for d in g.dst[g.src == node]}
        assert got == want, (name, int(node), g.state(int(node)))
