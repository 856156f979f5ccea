"""Baselines pin the evidence of accepted findings: a worse defect never hides behind ``expect:``.

Issue 8's case: a rule ``when: speed >= 5 km/h`` setting throttle 0.2, added at the end of
pss.yaml, makes ``speed_limit`` fail in 1 tick instead of 8; ``expect: refuted`` accepted that.
With the packaged baseline (pss.baseline.json, beside the spec) it is a regression now; the
mirror — a defect removed — is reported as fixed.
"""

from __future__ import annotations

import functools
from pathlib import Path

import pytest

from pss_check import baseline, limits
from pss_check.check import Result, run_check
from pss_check.cli import main
from pss_spec import load

ROOT = Path(__file__).resolve().parents[2]
SPECS = ROOT / "pss_spec" / "specs"
CLI_MAX_STATES = limits.CLI_MAX_STATES  # pss-check --max-states default
TINY = Path(__file__).with_name("specs") / "tiny.yaml"

BAD_EDIT = ("  - id: R_fast\n    description: a bad edit\n    when: speed >= 5 km/h\n"
            "    do: [{set: {throttle: 0.2}}]\n")


def _with_rule_at_end(text: str, rule: str) -> str:
    i = text.index("\nfailsafe:")
    return text[:i].rstrip("\n") + "\n" + rule + text[i:]


@functools.lru_cache(maxsize=8)
def _run(text: str) -> Result:
    return run_check(load(text), max_states=CLI_MAX_STATES)  # what pss-check (and its baselines) use


@pytest.mark.parametrize("name", ["pss", "pss_paper", "pss_fixed"])
def test_packaged_baselines_are_current(name: str) -> None:
    """The committed baselines match the packaged specs (the staleness check of these files)."""
    res = _run((SPECS / f"{name}.yaml").read_text())
    path = baseline.default_path(SPECS / f"{name}.yaml")
    c = baseline.compare(res, baseline.read(path), str(path))
    assert (c.new, c.changed, c.fixed) == ([], [], [])
    assert len(c.accepted) == len(baseline.entries(res))


def test_a_shorter_counterexample_of_an_expected_refutation_is_a_regression() -> None:
    text = _with_rule_at_end((SPECS / "pss.yaml").read_text(), BAD_EDIT)
    res = _run(text)
    sl = next(v for v in res.verdicts if v.prop.id == "speed_limit")
    assert sl.verdict == "refuted" and len(sl.trace) == 1 and sl.prop.expect == "refuted"
    assert not sl.is_error  # expect: alone accepts it: the hole issue 8 describes
    c = baseline.compare(res, baseline.read(SPECS / "pss.baseline.json"), "pss.baseline.json")
    changed = {now.key: (old, now) for old, now in c.changed}
    old, now = changed["property:speed_limit"]
    assert (old.evidence["ticks"], now.evidence["ticks"]) == (8, 1)
    assert "R_fast" in now.evidence["rules"][0]
    msgs = [f.message for f in baseline.findings(c, None) if f.severity == "error"]
    assert "property:speed_limit: shorter counterexample: 1 ticks instead of 8" in msgs


@pytest.mark.parametrize(("old_rules", "new_rules", "milder"), [
    ([["R1"], ["R2"]], [["R2"], ["R1"]], True),     # the same rules, another order: not a regression
    ([["R1", "R2"], ["R2"]], [["R2"], []], True),   # fewer rules
    ([["R1"], ["R2"]], [["R1"], ["R3"]], False),    # R3 fires nowhere on the baseline's trace
])
def test_same_length_counterexamples_compare_the_rules_fired_over_the_trace(
        old_rules: list[list[str]], new_rules: list[list[str]], milder: bool) -> None:
    old, new = {"ticks": 2, "rules": old_rules}, {"ticks": 2, "rules": new_rules}
    assert baseline._milder(old, new) is milder
    assert baseline._milder({"ticks": 2, "rules": old_rules}, {"ticks": 1, "rules": [["R1"]]}) is False
    assert baseline._milder({"ticks": 2, "rules": old_rules}, {"ticks": 3, "rules": [["R9"]] * 3}) is True


def test_the_mirror_a_fix_is_reported_fixed_and_is_not_an_error() -> None:
    """Baseline taken on the bad edit; the edit reverted: its two new refutations are fixed, the
    speed_limit counterexample is longer again and recovery_returns_nominal's no longer involves
    R_fast (warnings, not errors)."""
    bad = _run(_with_rule_at_end((SPECS / "pss.yaml").read_text(), BAD_EDIT))
    base = {e.key: e for e in baseline.entries(bad)}
    good = _run((SPECS / "pss.yaml").read_text())
    c = baseline.compare(good, base, "bad.baseline.json")
    fixed = {e.key for e in c.fixed}
    assert {k for k in fixed if k.startswith("property:")} == {"property:edge_forces_reverse", "property:stop_output"}
    # R_fast's set: {throttle: 0.2} overlapped every throttle override (issue 8: set: is compared too)
    assert {k for k in fixed if k.startswith("overlap:")} and all("R_fast" in k for k in fixed - {
        "property:edge_forces_reverse", "property:stop_output"})
    improved = {n.key: (o.evidence["ticks"], n.evidence["ticks"]) for o, n in c.improved}
    # speed_limit: 8 ticks again; recovery_returns_nominal: same 35 ticks, its rules a subset of the
    # bad edit's (R_fast gone), though not tick by tick (R1 fires on tick 4 here, not on the bad
    # edit's trace: another shortest path), which a per-tick comparison called a regression
    assert improved == {"property:speed_limit": (1, 8), "property:recovery_returns_nominal": (35, 35)}
    assert c.regressions == 0 and not c.changed
    fs = baseline.findings(c, None)
    assert not [f for f in fs if f.severity == "error"]
    assert sum(f.code == "baseline-fixed" for f in fs) == len(fixed)


def _tiny_with_overlap() -> str:
    # R5 (throttle 0.5 when u1) and R4 (throttle 0 when u1) overlap on throttle
    return _with_rule_at_end(TINY.read_text(), "  - id: R5\n    description: bad\n    when: u1\n"
                                               "    do: [{apply: y3}]\n")


def test_the_sibling_baseline_is_found_and_does_not_hide_errors(tmp_path: Path, capsys) -> None:
    spec = tmp_path / "tiny.yaml"
    spec.write_text(TINY.read_text())
    assert main([str(spec), "--write-baseline", str(tmp_path / "tiny.baseline.json")]) == 1  # 'back' refuted
    capsys.readouterr()
    rc = main([str(spec)])  # tiny.baseline.json beside it is used by itself
    out = capsys.readouterr().out
    assert "0 new, 0 changed, 0 improved, 0 fixed" in out
    assert rc == 1  # the refutation of 'back' (no expect:) is still an error
    assert main([str(spec), "--no-baseline"]) == 1
    assert "note[baseline]" not in capsys.readouterr().out


def test_fingerprints_ignore_positions(tmp_path: Path) -> None:
    text = _tiny_with_overlap()
    res = _run(text)
    base = {e.key: e for e in baseline.entries(res)}
    moved = _run("# a comment\n# another\n" + text.replace("description: bad", "description: moved, reworded"))
    c = baseline.compare(moved, base, "x")
    assert c.regressions == 0 and not c.fixed and len(c.accepted) == len(base)


def test_a_new_overlap_against_a_baseline_exits_1(tmp_path: Path, capsys) -> None:
    spec = tmp_path / "tiny.yaml"
    spec.write_text(TINY.read_text())
    main([str(spec), "--write-baseline", str(tmp_path / "b.json")])
    spec.write_text(_tiny_with_overlap())
    capsys.readouterr()
    rc = main([str(spec), "--baseline", str(tmp_path / "b.json")])
    out = capsys.readouterr().out
    assert rc == 1 and "error[baseline-new]: new defect not in the baseline" in out


def test_written_baselines_are_deterministic(tmp_path: Path) -> None:
    res = _run(_tiny_with_overlap())
    baseline.write(res, tmp_path / "a.json")
    baseline.write(_run(_tiny_with_overlap()), tmp_path / "b.json")
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    assert "time" not in (tmp_path / "a.json").read_text()


def test_an_accepted_refutation_without_a_baseline_is_flagged(tmp_path: Path, capsys) -> None:
    prop = "\n  - id: never_cut\n    kind: invariant\n    expr: throttle > 0 or v < 1 m/s\n    expect: refuted\n"
    text = TINY.read_text().rstrip("\n") + prop
    spec = tmp_path / "t.yaml"
    spec.write_text(text)
    rc = main([str(spec)])
    out = capsys.readouterr().out
    assert "warning[unpinned]" in out and "never_cut" in out
    assert rc == 1  # tiny.yaml's own 'back' refutation, not the accepted one
    main([str(spec), "--write-baseline", str(tmp_path / "t.baseline.json")])
    capsys.readouterr()
    main([str(spec)])
    assert "warning[unpinned]" not in capsys.readouterr().out  # pinned now


def test_a_bad_baseline_file_is_a_usage_error(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "b.json"
    bad.write_text('{"format": "something else", "entries": []}')
    assert main([str(TINY), "--baseline", str(bad)]) == 2
    assert "not a pss-check-baseline/1 file" in capsys.readouterr().err
