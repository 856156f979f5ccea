"""pss_check tests: backends complete and agreeing, known answers, mutations, replay, CLI."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pss_check import run_check
from pss_check.cli import main
from pss_check.engine import exact
from pss_check.engine.abstract import SymTick
from pss_check.engine.solver import Z3Expr
from pss_check.engine.vec import VecEval
from pss_check.report import JSON_SCHEMA, as_json, sarif
from pss_check.show import Show
from pss_check.traces import replay_file, write_traces
from pss_spec import DEFAULT_SPEC, load
from pss_spec.expr import BOOL, NODE_TYPES, REAL, BinOp, Call, Compare, Cond, Const, Logic, Name, Neg, Not

HERE = Path(__file__).parent
TINY = HERE / "specs" / "tiny.yaml"


@pytest.fixture(scope="module")
def tiny():
    return load(TINY)


@pytest.fixture(scope="module")
def tiny_result(tiny):
    return run_check(tiny)


@pytest.mark.parametrize("backend", [Z3Expr, VecEval, SymTick, Show])
def test_every_node_type_has_a_visit_method(backend):
    missing = [n.__name__ for n in NODE_TYPES if not hasattr(backend, "visit_" + n.__name__)]
    assert not missing


# ---- z3 translation agrees with the Python (numpy) evaluation ------------------------
V = Name("v", kind="input", ty=REAL)
T = Name("throttle", kind="input", ty=REAL)


def reals(depth: int) -> st.SearchStrategy:
    leaf = st.one_of(st.just(V), st.just(T), st.integers(-4, 4).map(lambda k: Const(k / 2, ty=REAL)))
    if depth == 0:
        return leaf
    sub = reals(depth - 1)
    return st.one_of(
        leaf,
        st.builds(lambda op, a, b: BinOp(op, a, b, ty=REAL), st.sampled_from("+-*"), sub, sub),
        sub.map(lambda a: Neg(a, ty=REAL)),
        st.builds(lambda f, a, b: Call(f, (a, b), ty=REAL), st.sampled_from(["min", "max"]), sub, sub),
        sub.map(lambda a: Call("abs", (a,), ty=REAL)),
        st.builds(lambda c, a, b: Cond(c, a, b, ty=REAL), bools(0), sub, sub),
    )


def bools(depth: int) -> st.SearchStrategy:
    cmp = st.builds(lambda op, a, b: Compare(op, a, b, ty=BOOL), st.sampled_from(["<", "<=", ">", ">=", "==", "!="]),
                    reals(min(depth, 1)), reals(min(depth, 1)))
    if depth == 0:
        return cmp
    sub = bools(depth - 1)
    return st.one_of(cmp, sub.map(lambda a: Not(a, ty=BOOL)),
                     st.builds(lambda op, a, b: Logic(op, a, b, ty=BOOL), st.sampled_from(["and", "or", "implies"]),
                               sub, sub))


@settings(max_examples=150, deadline=None)
@given(e=bools(2), v=st.integers(0, 40).map(lambda k: k / 2), t=st.integers(0, 4).map(lambda k: k / 4))
def test_z3_agrees_with_python(tiny, e, v, t):
    ev = VecEval(tiny, inputs={"v": np.array([v]), "throttle": np.array([t])})
    py = bool(np.asarray(ev.visit(e)).reshape(-1)[0])
    tr = Z3Expr(tiny)
    assert (tr.valuation_check(e, {"v": v, "throttle": t}) == "sat") == py


# ---- known answers on a tiny spec ----------------------------------------------------
def test_tiny_known_answers(tiny_result):
    r = tiny_result
    # c in 0..7 (7 = "7 or more") with latch false for c <= 3, and c=0 or c>=4 with latch true
    assert r.stats["states"] == 12
    assert r.stats["classes"] == 2  # v >= v_lim or not: the property needs no more
    v = {x.prop.id: x for x in r.verdicts}
    assert v["cut"].verdict == "proved"
    assert v["latch_reach"].verdict == "reachable" and len(v["latch_reach"].trace) == 5
    assert v["back"].verdict == "refuted" and len(v["back"].trace) == 3
    codes = {f.code for f in r.findings}
    assert {"overlap", "unbounded-counter", "no-return"} <= codes
    ov = next(f for f in r.findings if f.code == "overlap")
    assert ov.data["winner"].startswith("R4") and ov.data["channel"] == "throttle"
    assert r.exit_code == 1


def _mut(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new)


def _verdicts(text: str) -> dict[str, str]:
    r = run_check(load(text, name="tiny.yaml"))
    return {v.prop.id: v.verdict for v in r.verdicts}


@pytest.mark.parametrize("old,new", [
    ("when: c > N", "when: c >= N"),                      # flip a comparison
    ("value: 3, unit: ticks", "value: 9, unit: ticks"),  # move a threshold
    ("    else: [{set: {c: 0}}]\n", ""),                  # remove a reset
])
def test_mutations_change_a_verdict(old, new):
    base = TINY.read_text()
    mutated = _mut(base, old, new)
    assert _verdicts(base) != _verdicts(mutated) or run_check(load(base, name="t")).stats != \
        run_check(load(mutated, name="t")).stats


def test_reordering_two_stages_changes_a_verdict():
    base = TINY.read_text()
    r3 = "  - id: R3\n    description: latch out\n    when: latch\n    do: [{apply: y3}]\n"
    r4 = "  - id: R4\n    description: cut\n    when: u1\n    do: [{apply: y2}]\n"
    mutated = base.replace(r3 + r4, r4 + r3)
    assert mutated != base
    assert _verdicts(mutated)["cut"] == "refuted"
    assert _verdicts(base)["cut"] == "proved"


def test_counterexamples_replay(tiny, tiny_result, tmp_path):
    files = write_traces(tiny, tiny_result.verdicts, tmp_path)
    assert any(p.suffix == ".jsonl" for p in files)
    for p in tmp_path.glob("*.jsonl"):
        for expected, got in replay_file(tiny, p):
            assert {k: got[k] for k in expected} == expected
    reg = (tmp_path / "test_back_regression.py").read_text()
    assert "@example(trace=TRACE)" in reg and "def test_back_replays" in reg


def test_saved_regressions_find_their_spec_from_anywhere(tiny, tiny_result, tmp_path):
    """Issue 8 §4: the saved pytest file locates its spec relative to itself."""
    import shutil
    import subprocess
    import sys

    spec_dir, out = tmp_path / "specs", tmp_path / "ci" / "regressions"
    spec_dir.mkdir()
    shutil.copy(TINY, spec_dir / "tiny.yaml")
    from pss_spec import load as _load

    moved = _load(spec_dir / "tiny.yaml")
    write_traces(moved, tiny_result.verdicts, out)
    reg = out / "test_back_regression.py"
    assert 'Path(__file__).resolve().parent / "../../specs/tiny.yaml"' in reg.read_text()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(reg)], check=False,
                       cwd=elsewhere,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


# ---- CLI -----------------------------------------------------------------------------
def test_cli_exit_codes(tmp_path, capsys, monkeypatch):
    assert main([str(TINY)]) == 1
    ok = tmp_path / "ok.yaml"
    ok.write_text(TINY.read_text().replace("    within: 2 ticks", "    within: 2 ticks\n    expect: refuted"))
    assert main([str(ok)]) == 0
    bad = tmp_path / "bad.yaml"
    bad.write_text(TINY.read_text().replace("when: u1\n    do: [{set", "when: u9\n    do: [{set"))
    assert main([str(bad)]) == 2
    assert "bad.yaml:" in capsys.readouterr().err
    with pytest.raises(SystemExit) as ei:
        main([str(TINY), "--format", "nope"])
    assert ei.value.code == 2
    # beyond the budget, the whole exact graph decides what the fast path left unknown ...
    assert main([str(ok), "--max-states", "2"]) == 0
    monkeypatch.setattr(exact, "_available_bytes", lambda: 0)  # ... unless it has no memory to
    assert main([str(ok), "--max-states", "2"]) == 3


def test_text_is_compiler_style(capsys):
    main([str(TINY)])
    out = capsys.readouterr().out
    assert "tiny.yaml:54:5: error[property]: property back (response) refuted" in out


def test_json_matches_schema(tiny_result):
    doc = json.loads(json.dumps(as_json(tiny_result), default=str))
    jsonschema.validate(doc, JSON_SCHEMA)
    assert doc["schema"] == "pss-check/1"


def test_sarif_required_fields(tiny_result):
    doc = sarif(tiny_result)
    assert doc["version"] == "2.1.0"
    run = doc["runs"][0]
    assert run["tool"]["driver"]["name"] == "pss-check"
    for res in run["results"]:
        assert {"ruleId", "level", "message", "locations"} <= set(res)
        region = res["locations"][0]["physicalLocation"]["region"]
        assert region["startLine"] >= 1


def test_junit_one_case_per_property(tmp_path):
    out = tmp_path / "r.xml"
    main([str(TINY), "--format", "junit", "-o", str(out)])
    root = ET.parse(out).getroot()
    assert [c.get("name") for c in root.iter("testcase")] == ["cut", "latch_reach", "back"]
    assert root.get("failures") == "1"


@pytest.mark.slow
def test_default_spec_speed_limit_refuted_and_replays():
    r = run_check(load(DEFAULT_SPEC), max_states=20_000, exact_max_states=0)
    v = {x.prop.id: x for x in r.verdicts}
    assert v["speed_limit"].verdict == "refuted" and v["speed_limit"].replayed
    assert r.exit_code == 3  # truncated, and no exact fallback: proofs unknown


# ---- default spec: full check, figures reported in docs/check.md ------------------------
def test_default_spec_full_check_decides_every_property():
    r = run_check(load(DEFAULT_SPEC), max_states=200_000)
    v = {x.prop.id: x for x in r.verdicts}
    assert r.stats["states"] == 268_384 and r.stats["transitions"] == 1_645_776
    assert v["speed_limit"].verdict == "refuted" and v["speed_limit"].replayed and len(v["speed_limit"].trace) == 8
    assert v["boost_and_brake"].verdict == "reachable" and v["boost_and_brake"].replayed
    for pid in ("edge_forces_reverse", "stop_output", "boost_bounded", "recovery_bounded", "stop_hold_bounded",
                "edge_leads_to_recovery", "recovery_ends"):
        assert v[pid].verdict == "proved", pid
    assert "compositional" in v["edge_leads_to_recovery"].tags
    assert v["recovery_returns_nominal"].verdict == "refuted" and v["recovery_returns_nominal"].replayed
    assert len(v["recovery_returns_nominal"].trace) == 35 and "cone-shortest" in v["recovery_returns_nominal"].tags
    assert v["stop_and_recovery"].verdict == "reachable" and len(v["stop_and_recovery"].trace) == 8
    assert v["stop_latch_held"].verdict == "refuted" and len(v["stop_latch_held"].trace) == 2
    trunc = next(f for f in r.findings if f.code == "truncated")
    assert "component states: [77, 122, 31, 9, 3, 26]" in trunc.details
    assert r.exit_code == 0


def test_sigma_successors_agree_with_numpy_tick():
    """The per-sigma symbolic successor equals the reference numpy tick on every explored edge."""
    from pss_check.engine.abstract import abstract
    from pss_check.engine.explore import explore, tick_step
    spec = load(DEFAULT_SPEC)
    ab = abstract(spec, [p.expr for p in spec.properties])
    g = explore(ab, [(p.id, p.expr) for p in spec.properties], max_states=3_000)
    rng = np.random.default_rng(0)
    for e in rng.choice(np.nonzero(g.dst >= 0)[0], 200, replace=False):
        res = tick_step(g, ab, int(g.src[e]), int(g.cls[e]))
        want = g.state(int(g.dst[e]))
        got = {k: res.post[k][0].item() for k in want}
        assert {k: min(got[k], g.caps.get(k, 10**9)) if k in g.caps else got[k] for k in got} == want
        assert int(res.mode[0]) == int(g.mode[e])


def test_sarif_locations_are_relative_to_the_source_root(tiny_result, monkeypatch, tmp_path):
    monkeypatch.chdir(TINY.parent.parent)
    loc = sarif(tiny_result)["runs"][0]["results"][0]["locations"][0]["physicalLocation"]["artifactLocation"]
    assert loc == {"uri": f"{TINY.parent.name}/{TINY.name}", "uriBaseId": "%SRCROOT%"}
    monkeypatch.chdir(tmp_path)  # the spec is not below the working directory: absolute file URI
    loc = sarif(tiny_result)["runs"][0]["results"][0]["locations"][0]["physicalLocation"]["artifactLocation"]
    assert loc == {"uri": TINY.resolve().as_uri()}


def test_text_ends_with_a_verdict_table_and_hides_features_unless_verbose(tiny, tiny_result):
    """Issue 8 §4: one line per property and the finding counts at the end; --verbose features."""
    from pss_check.report import text

    out = text(tiny_result).splitlines()
    i = out.index("verdicts:")
    assert out[i + 1].split() == ["property", "kind", "verdict", "expect", "ticks"]
    rows = {ln.split()[0]: ln.split()[1:] for ln in out[i + 2:i + 2 + len(tiny_result.verdicts)]}
    assert rows["back"][:2] == ["response", "refuted"] and rows["back"][-1] == "3"
    assert rows["cut"] == ["invariant", "proved", "-", "-"]
    assert out[-2].startswith("findings: ") and "1 overlap" in out[-2]
    assert not any(ln.strip().startswith("feature: ") for ln in out)
    assert any(ln.strip().startswith("feature: ") for ln in text(tiny_result, verbose=True).splitlines())


def test_one_entry_point_with_subcommands(capsys):
    """Issue 8 §4: pss-check [check] | diff | robustness | export | show."""
    from pathlib import Path

    golden = Path(__file__).with_name("golden") / "pss.dot"
    assert main(["check", str(TINY)]) == main([str(TINY)]) == 1
    capsys.readouterr()
    assert main(["export", "--to", "dot"]) == 0  # the packaged spec by default
    assert capsys.readouterr().out == golden.read_text()
    assert main(["show", str(TINY)]) == 0
    assert capsys.readouterr().out.startswith("tiny 0.1")
