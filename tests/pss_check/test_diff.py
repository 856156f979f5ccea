"""``pss-check diff``: exact behavioural comparison of two specs (pss_check.diff).

Every distinguishing sequence is replayed here, independently of pss_check, through both
GENERATED shields (``pss_codegen.build(spec).Shield``): equal commands on every tick but the
last, different ones on the last.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

import pytest
import yaml

import pss_codegen
from pss_check import diff as diff_mod
from pss_check.cli import main
from pss_check.diff import Difference, DiffResult, diff_specs, same_model
from pss_check.traces import replay_file
from pss_spec import DEFAULT_SPEC, load
from pss_spec.model import Spec
from tests.pss_check.test_mutations import MUTANTS, TEXT

SPECS = Path(__file__).resolve().parents[2] / "pss_spec" / "specs"
TINY_FILE = Path(__file__).resolve().parent / "specs" / "tiny.yaml"
TINY = TINY_FILE.read_text()
PAPER = (SPECS / "pss_paper.yaml").read_text()
#: mutants whose shortest distinguishing sequence is long (34 ticks: about 2 million product states)
SLOW_MUTANTS = {"move_T_recover"}


def _edit(text: str, *pairs: tuple[str, str]) -> str:
    for old, new in pairs:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


def _redump(text: str) -> str:
    """The same spec re-dumped by PyYAML: comments dropped, every mapping's keys sorted."""
    return yaml.safe_dump(yaml.safe_load(text), sort_keys=True)


@functools.cache
def _diff(old_text: str, new_text: str, shortcut: bool = True, max_states: int = 3_000_000) -> DiffResult:
    return diff_specs(load(old_text), load(new_text), max_states=max_states, shortcut=shortcut)


def _packaged(a: str, b: str) -> DiffResult:
    return _diff((SPECS / a).read_text(), (SPECS / b).read_text())


def _commands(spec: Spec, out: dict[str, Any]) -> dict[str, Any]:
    return {c: out[c] for c in spec.commands}


def assert_replays(old: Spec, new: Spec, d: Difference) -> None:
    """Both generated shields from reset: equal commands before the last tick, different on it
    (and the recorded outputs are the shields' own)."""
    sa, sb = pss_codegen.build(old).Shield(), pss_codegen.build(new).Shield()
    for t, inp in enumerate(d.inputs):
        oa = sa.step({i.name: inp[i.name] for i in old.inputs})
        ob = sb.step({i.name: inp[i.name] for i in new.inputs})
        assert {k: oa[k] for k in d.old[t] if k in oa} == {k: v for k, v in d.old[t].items() if k in oa}
        assert {k: ob[k] for k in d.new[t] if k in ob} == {k: v for k, v in d.new[t].items() if k in ob}
        same = (oa[d.what] == ob[d.what] if d.what in ("mode", "failsafe")
                else _commands(old, oa) == _commands(new, ob))
        assert same == (t < d.ticks - 1), f"tick {t + 1} of {d.ticks}"
    assert d.channels and d.channels[0] in (old.commands if d.what == "commands" else (d.what,))


def _check_different(r: DiffResult, ticks: int | None = None) -> Difference:
    assert r.verdict == "different" and r.exit_code == 1
    assert r.difference is not None
    if ticks is not None:
        assert r.difference.ticks == ticks
    assert_replays(r.old, r.new, r.difference)
    if r.mode is not None:
        assert_replays(r.old, r.new, r.mode)
        assert r.mode.ticks <= r.difference.ticks or r.mode_status == ""
    return r.difference


# ---- equivalence -------------------------------------------------------------------------------
@pytest.mark.parametrize("text", [TINY, PAPER], ids=["tiny", "pss_paper"])
def test_a_spec_is_equivalent_to_itself_and_to_a_reformatted_copy(text: str) -> None:
    for other in (text, _redump(text)):
        assert load(other) is not None
        r = _diff(text, other, shortcut=False)  # the product search itself, not the same-model shortcut
        assert r.verdict == "equivalent" and r.exit_code == 0, r.reason
        assert r.stats["states"] >= 1 and r.stats["transitions"] >= 1 and r.stats["classes"] >= 1
        assert r.difference is None and r.mode is None
        assert _diff(text, other).stats.get("same_model")  # and the shortcut sees the same model


def test_pss_paper_product_is_its_reachable_state_space() -> None:
    r = _diff(PAPER, PAPER, shortcut=False)
    assert r.stats["states"] == 3558  # the 3 558 reachable states pss-check (and SPIN) find


def test_pss_yaml_reformatted_is_the_same_model_and_never_differs_in_the_search() -> None:
    assert same_model(load(DEFAULT_SPEC), load(_redump(TEXT)))
    assert _diff(TEXT, _redump(TEXT)).verdict == "equivalent"
    # near_edge_step is unbounded (and counts down), so the product is infinite: inconclusive
    r = _diff(TEXT, _redump(TEXT), shortcut=False, max_states=3000)
    assert r.verdict == "inconclusive" and r.exit_code == 3
    assert "no difference within depth" in r.reason and "not proved equivalent" in r.reason


def test_different_variables_and_an_extra_counter_are_handled_by_the_product() -> None:
    renamed = _edit(TINY, ("  c: {type: counter, description: c}", "  count: {type: counter, description: c}\n"
                           "  unused: {type: counter, description: never read}"),
                    ("  latch: {type: flag", "  hold: {type: flag"),
                    ("do: [{set: {c: c + 1 tick}}]", "do: [{set: {count: count + 1 tick, unused: unused + 1 tick}}]"),
                    ("else: [{set: {c: 0}}]", "else: [{set: {count: 0}}]"), ("when: c > N", "when: count > N"),
                    ("do: [{set: {latch: true}}]", "do: [{set: {hold: true}}]"), ("when: latch", "when: hold"),
                    ("id: R1", "id: S1"))
    r = _diff(TINY, renamed)
    assert not r.stats.get("same_model")
    assert r.verdict == "equivalent", r.reason
    assert "NEW.unused" in r.stats["saturated"]  # never read: saturated exactly, the product stays finite


def test_different_rule_orders_can_be_equivalent() -> None:
    i, j, k = PAPER.index("  - id: S6\n"), PAPER.index("  - id: S7\n"), PAPER.index("  - id: S8\n")
    swapped = PAPER[:i] + PAPER[j:k] + PAPER[i:j] + PAPER[k:]  # S6 and S7 touch exclusive latches
    r = _diff(PAPER, swapped)
    assert not r.stats.get("same_model")
    assert r.verdict == "equivalent", r.reason


def test_an_output_expression_is_compared_with_z3_not_assumed() -> None:
    # `throttle * 0` reads the input but equals 0 everywhere: z3 proves it on every class
    mul0 = _edit(TINY, ("z2, set: {throttle: 0}", "z2, set: {throttle: throttle * 0}"))
    r = _diff(TINY, mul0)
    assert r.verdict == "equivalent", r.reason
    assert r.stats["queries"] >= 1
    # min(throttle, 0.2) equals 0 at the class representative (throttle 0) but not elsewhere
    capped = _edit(TINY, ("z2, set: {throttle: 0}", "z2, set: {throttle: 'min(throttle, 0.2)'}"))
    d = _check_different(_diff(TINY, capped), ticks=1)
    assert d.channels == ["throttle"] and d.source == "z3 witness in the class"
    assert d.inputs[0]["v"] >= 5.0 and d.inputs[0]["throttle"] > 0


def test_different_parameters() -> None:
    d = _check_different(_diff(TINY, _edit(TINY, ("N: {value: 3,", "N: {value: 4,"))), ticks=5)
    assert d.channels == ["throttle"] and d.old[-1]["throttle"] == 0.5
    # the paper's spec with one more boost tick: the release tick differs
    d = _check_different(_diff(PAPER, _edit(PAPER, ("T_boost:      {value: 10,", "T_boost:      {value: 11,"))))
    assert d.ticks > 20 and d.channels[0] == "throttle"


def test_failsafe_commands_and_input_domains() -> None:
    # different fail-safe commands: one tick with an input both specs reject
    fs = _edit(TINY, ("  description: fs\n  set: {throttle: 0}", "  description: fs\n  set: {throttle: 0.1}"))
    r = _diff(TINY, fs)
    d = _check_different(r, ticks=1)
    assert d.old[0]["failsafe"] and d.new[0]["failsafe"] and d.channels == ["throttle"]
    # a wider input range: the fail-safe flag differs on one tick, the commands do not there, and
    # the search covers only the inputs valid for both: not proved equivalent
    wide = _edit(TINY, ("range: [0, 20], description: v", "range: [0, 30], description: v"))
    r = _diff(TINY, wide)
    assert r.verdict == "inconclusive" and "input domains differ" in r.reason
    assert r.failsafe is not None and r.failsafe.ticks == 1 and r.failsafe_status.startswith("differs at tick 1")
    assert_replays(r.old, r.new, r.failsafe)


# ---- the packaged specs ------------------------------------------------------------------------
def test_pss_vs_pss_fixed() -> None:
    d = _check_different(_packaged("pss.yaml", "pss_fixed.yaml"), ticks=2)
    # latched at x_goal on tick 1, then off the x axis: R6 drops the released stop latch early
    assert d.channels[0] == "throttle" and d.new[-1]["mode"] == "z4" and d.old[-1]["mode"] != "z4"


@pytest.mark.slow
def test_pss_vs_pss_paper() -> None:
    r = _packaged("pss.yaml", "pss_paper.yaml")
    d = _check_different(r, ticks=1)  # e.g. the paper enters z5 at once on u5 (the released code after 4 ticks)
    assert d.old[0][d.channels[0]] != d.new[0][d.channels[0]]
    assert r.stats["features_new"] == 7 and not any("no float representative" in n for n in r.notes)


# ---- mutants (tests/pss_check/test_mutations.py) -----------------------------------------------
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW_MUTANTS else n
                                  for n in sorted(MUTANTS)])
def test_every_mutant_is_distinguished_from_the_original(name: str) -> None:
    edit, _changed = MUTANTS[name]
    r = _diff(TEXT, edit(TEXT))
    d = _check_different(r)
    assert 1 <= d.ticks <= 40


# ---- the command line --------------------------------------------------------------------------
def test_cli_exit_0_when_equivalent(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    other = tmp_path / "paper_redumped.yaml"
    other.write_text(_redump(PAPER))
    assert main(["diff", str(SPECS / "pss_paper.yaml"), str(other)]) == 0
    assert "EQUIVALENT" in capsys.readouterr().out


def test_cli_exit_1_json_and_traces(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    old, new = SPECS / "pss.yaml", SPECS / "pss_fixed.yaml"
    assert main(["diff", str(old), str(new), "--format", "json", "--save-traces", str(tmp_path / "tr")]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["verdict"] == "different" and doc["exit_code"] == 1
    d = doc["difference"]
    assert d["ticks"] == 2 and d["tick"] == 2 and d["channel"] == "throttle" and len(d["trace"]) == 2
    assert d["trace"][-1]["old"]["throttle"] != d["trace"][-1]["new"]["throttle"]
    assert doc["mode"]["status"] in ("differs",) and doc["failsafe"]["status"]
    for side, spec in (("old", load(old)), ("new", load(new))):
        for expected, got in replay_file(spec, tmp_path / "tr" / f"diff_{side}.jsonl"):
            assert {k: got[k] for k in expected} == expected
    assert main(["diff", str(old), str(new)]) == 1
    out = capsys.readouterr().out
    assert "DIFFERENT" in out and "first difference at tick 2, channel throttle" in out and "*0.5 != 0*" in out


def test_cli_exit_3_beyond_the_state_budget(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mutant = tmp_path / "mutant.yaml"
    mutant.write_text(MUTANTS["move_T_recover"][0](TEXT))
    assert main(["diff", str(DEFAULT_SPEC), str(mutant), "--max-states", "500"]) == 3
    assert "not proved equivalent" in capsys.readouterr().out


def test_cli_exit_2_and_help(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["diff", str(DEFAULT_SPEC), str(tmp_path / "missing.yaml")]) == 2
    assert main(["diff", str(DEFAULT_SPEC), str(DEFAULT_SPEC), "--max-states", "0"]) == 2
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "pss-check diff OLD.yaml NEW.yaml" in " ".join(capsys.readouterr().out.split())


def test_a_sequence_that_does_not_replay_is_an_internal_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    real = diff_mod.replay_pair

    def same(old: Spec, new: Spec, inputs: list[dict[str, Any]]) -> Any:
        return [(a, a) for a, _b in real(old, new, inputs)]  # OLD's outputs on both sides

    monkeypatch.setattr(diff_mod, "replay_pair", same)
    monkeypatch.delenv("PSS_DEBUG", raising=False)
    new = tmp_path / "tiny_n4.yaml"
    new.write_text(_edit(TINY, ("N: {value: 3,", "N: {value: 4,")))
    assert main(["diff", str(TINY_FILE), str(new)]) == 4
    err = capsys.readouterr().err
    assert "internal error: RuntimeError: diff self-check" in err and len(err.strip().splitlines()) == 1
