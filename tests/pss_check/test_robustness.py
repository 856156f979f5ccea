"""``pss-check robustness``: the sub-range of each parameter over which every verdict holds
(pss_check.robustness), on tests/pss_check/specs/tiny.yaml.

Hand computation on tiny.yaml (v_lim 5 m/s in [0, 10], N 3 ticks in [0, 10]). The rules run in
order each tick: R1 sets ``c`` to the number of consecutive ticks with ``v >= v_lim`` (else 0),
R2 then reads the *updated* ``c`` and latches when ``c > N``; R3 applies y3 (z3) while latched,
R4 applies y2 (z2, throttle 0) when ``v >= v_lim``, after R3, so it wins.

* ``cut`` (v >= v_lim implies throttle == 0): R4 is the last writer whenever v >= v_lim: proved
  for every N and every v_lim.
* ``latch_reach`` (mode == z3 reachable): N + 1 fast ticks latch, then one tick with
  v < v_lim gives z3: reachable for every N; for v_lim = 0 no input has v < v_lim (v >= 0), R4
  always wins, so z3 is unreachable -- the only v_lim in [0, 10] where a verdict changes.
* ``back`` (z2 -> z1 within 2 ticks): v held fast keeps z2: refuted for every N and v_lim.
* ``long_unlatched`` (added here: ``c > 7 ticks and not latch`` reachable): at the end of a
  tick, ``not latch`` implies ``c <= N`` (R2 latches on the tick c reaches N + 1), and c = 8
  with no latch needs 8 > N false: reachable iff N >= 8.

So on tiny.yaml N keeps every verdict over all of [0, 10] (both bounds range-end); with
long_unlatched added, over [0, 7] exactly (8 flips long_unlatched to reachable); v_lim keeps
every verdict over (0, 10] exactly (z3: v_lim enters only in ``v >= v_lim``); with
``--method bisection`` the low bound found lies in (0, tol].

Hand computation on LIN (below; v in [0, 7] m/s, v_lim 1 m/s in [0, 5], k 1 in [0, 4]): R1
applies y2 (z2) when v/3 > v_lim, R2 then y3 (z3) when v + 1 < 3 v_lim (R2 wins), R3 latches
when v k > 6.

* ``slow_reach`` (z3 reachable): some v >= 0 has v + 1 < 3 v_lim iff v_lim > 1/3.
* ``fast_reach`` (z2 reachable): v/3 > v_lim and not v + 1 < 3 v_lim, i.e. v > 3 v_lim (then
  v + 1 >= 3 v_lim holds) for some v <= 7, iff v_lim < 7/3.
* ``cut`` (z2 implies throttle 0) proved, ``gain_reach`` (latch reachable) iff 7 k > 6, k > 6/7.

So v_lim keeps every verdict over exactly (1/3, 7/3), both ends excluded. The input classes
(u1, u2, u3 = v > 6 at k = 1) change at 1/3, 2 (u1 without u3 needs 3 v_lim < v <= 6), 7/3 and
8/3 (neither u1 nor u2 needs v/3 <= v_lim <= (v + 1)/3 for some v <= 7): these are the z3
breakpoints. k multiplies an input: not linear, bisection.
"""

from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path

import pytest

from pss_check import robustness
from pss_check.breakpoints import Breakpoints, NotExact, Piece, breakpoints, linear_problems
from pss_check.cli import main
from pss_spec import DEFAULT_SPEC, load

TINY_FILE = Path(__file__).resolve().parent / "specs" / "tiny.yaml"
LONG = """
  - id: long_unlatched
    kind: reachable
    expr: c > 7 ticks and not latch
"""


LIN = """pss: 1
name: lin
version: "0.1"
description: a parameter entering linearly, with hand-computed breakpoints
tick: 0.1 s
parameters:
  v_lim: {value: 1.0, unit: m/s, range: [0, 5], description: threshold}
  k: {value: 1.0, range: [0, 4], description: gain}
inputs:
  v: {type: real, unit: m/s, range: [0, 7], description: speed}
  throttle: {type: real, range: [0, 1], description: throttle}
derived:
  third: {expr: v / 3, unit: m/s, description: a third of v}
variables:
  latch: {type: flag, description: latch}
commands: [throttle]
states:
  z1: {title: a, description: a}
  z2: {title: b, description: b}
  z3: {title: c, description: c}
default_state: z1
guards:
  u1: {expr: third > v_lim, description: fast}
  u2: {expr: v + 1 m/s < 3 * v_lim, description: slow}
  u3: {expr: v * k > 6 m/s, description: non-linear in k}
outputs:
  y2: {state: z2, set: {throttle: 0}, description: cut}
  y3: {state: z3, set: {throttle: 0.5}, description: push}
rules:
  - {id: R1, description: fast, when: u1, do: [{apply: y2}]}
  - {id: R2, description: slow, when: u2, do: [{apply: y3}]}
  - {id: R3, description: gain, when: u3, do: [{set: {latch: true}}]}
failsafe: {description: fs, set: {throttle: 0}}
properties:
  - {id: fast_reach, kind: reachable, expr: mode == z2}
  - {id: slow_reach, kind: reachable, expr: mode == z3}
  - {id: cut, kind: invariant, expr: mode == z2 implies throttle == 0}
  - {id: gain_reach, kind: reachable, expr: latch}
"""


@pytest.fixture(scope="module")
def lin(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("rob") / "lin.yaml"
    p.write_text(LIN)
    return p


@pytest.fixture(scope="module")
def tiny2(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("rob") / "tiny2.yaml"
    p.write_text(TINY_FILE.read_text().rstrip("\n") + "\n" + LONG)
    return p


def test_tiny_N_whole_range() -> None:
    r = robustness.analyse(load(TINY_FILE), ["N"], progress=False)
    (p,) = r.parameters
    assert (p.low.value, p.high.value) == (0, 10)
    assert p.low.tag == p.high.tag == "range-end"
    assert p.low.flips == p.high.flips == []
    assert r.calibrated_verdicts == {"cut": "proved", "latch_reach": "reachable", "back": "refuted"}


def test_tiny_N_exact_integer_bound(tiny2: Path) -> None:
    r = robustness.analyse(load(tiny2), ["N"], progress=False)
    (p,) = r.parameters
    assert p.integer and p.calibrated == 3
    assert (p.low.value, p.low.tag) == (0, "range-end")
    assert (p.high.value, p.high.tag, p.high.beyond) == (7, "exact (integer)", 8)
    assert p.high.flips == [{"property": "long_unlatched", "from": "unreachable", "to": "reachable"}]


def test_tiny_v_lim_exact(tiny2: Path) -> None:
    r = robustness.analyse(load(tiny2), ["v_lim"], progress=False)
    (p,) = r.parameters
    assert p.method == "z3" and p.why == "" and p.breakpoints == []
    assert p.pieces == ["[0, 0]", "(0, 10]"]
    assert (p.low.tag, p.low.exact, p.low.closed, p.low.value, p.low.beyond) == ("exact (z3)", "0/1", False, 0.0, 0.0)
    assert p.low.flips == [{"property": "latch_reach", "from": "reachable", "to": "unreachable"}]
    assert (p.high.tag, p.high.exact, p.high.closed, p.high.flips) == ("exact (z3)", "10/1", True, [])
    assert p.checks == 3  # the piece [0, 0], then the calibrated piece confirmed next to 0 and at 10


def test_tiny_v_lim_bisection(tiny2: Path) -> None:
    r = robustness.analyse(load(tiny2), ["v_lim"], progress=False, tol=0.01, method="bisection")
    (p,) = r.parameters
    assert p.method == "bisection" and p.why == "--method bisection"
    assert p.high.value == 10.0 and p.high.tag == "range-end"
    assert 0 < p.low.value <= 0.1 and p.low.beyond == 0.0  # tolerance 0.01 * width 10
    assert p.low.tag == "approximate (bisection to tolerance 0.1 m/s)"
    assert p.low.flips == [{"property": "latch_reach", "from": "reachable", "to": "unreachable"}]


def test_linear_exact_bounds(lin: Path) -> None:
    r = robustness.analyse(load(lin), ["v_lim"], progress=False)
    (p,) = r.parameters
    assert r.calibrated_verdicts == {"fast_reach": "reachable", "slow_reach": "reachable", "cut": "proved",
                                     "gain_reach": "reachable"}
    assert p.method == "z3"
    assert [Fraction(b) for b in p.breakpoints] == [Fraction(1, 3), Fraction(2), Fraction(7, 3), Fraction(8, 3)]
    lo, hi = p.low, p.high
    assert lo.tag == hi.tag == "exact (z3)"
    assert lo.exact is not None and Fraction(lo.exact) == Fraction(1, 3) and lo.closed is False
    assert hi.exact is not None and Fraction(hi.exact) == Fraction(7, 3) and hi.closed is False
    assert lo.value == 1 / 3 and hi.value == 7 / 3
    assert lo.flips == [{"property": "slow_reach", "from": "reachable", "to": "unreachable"}]
    assert hi.flips == [{"property": "fast_reach", "from": "reachable", "to": "unreachable"}]
    assert lo.beyond == 1 / 3 and hi.beyond == 7 / 3  # each end itself was checked and differs
    b = robustness.analyse(load(lin), ["v_lim"], progress=False, method="bisection").parameters[0]
    assert p.checks < b.checks
    assert 1 / 3 < b.low.value <= 1 / 3 + 0.05 and 7 / 3 - 0.05 <= b.high.value < 7 / 3


def test_linear_breakpoints_pieces(lin: Path) -> None:
    bp = breakpoints(load(lin), "v_lim")
    assert bp.points == [Fraction(1, 3), Fraction(2), Fraction(7, 3), Fraction(8, 3)]
    assert [pc.text() for pc in bp.pieces] == ["[0, 1/3]", "(1/3, 2)", "[2, 2]", "(2, 7/3)", "[7/3, 7/3]",
                                               "(7/3, 8/3]", "(8/3, 5]"]
    with pytest.raises(NotExact, match="multiplied by a value that varies"):
        breakpoints(load(lin), "k")


def test_non_linear_falls_back_to_bisection(lin: Path) -> None:
    r = robustness.analyse(load(lin), ["k"], progress=False, tol=0.01)
    (p,) = r.parameters
    assert p.method == "bisection" and "'(v * k)': the parameter is multiplied" in p.why
    assert p.low.tag == "approximate (bisection to tolerance 0.04)" and p.low.exact is None
    assert 6 / 7 < p.low.value <= 6 / 7 + 0.04 and p.low.beyond is not None and p.low.beyond <= 6 / 7
    assert p.low.flips == [{"property": "gain_reach", "from": "reachable", "to": "unreachable"}]
    assert (p.high.value, p.high.tag) == (4.0, "range-end")


def test_wrong_pieces_are_caught(lin: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The confirmation next to each end: pieces claiming v_lim never matters are contradicted by
    the checker at the range ends, and each side falls back to bisection, with a note."""
    def one_piece(spec: object, name: str, timeout_ms: int = 0) -> Breakpoints:
        return Breakpoints(name, [], [Piece(Fraction(0), True, Fraction(5), True, ())], [], 0, 0.0)

    monkeypatch.setattr(robustness, "breakpoints", one_piece)
    (p,) = robustness.analyse(load(lin), ["v_lim"], progress=False).parameters
    assert p.method == "z3"
    for b in (p.low, p.high):
        assert b.tag.startswith("approximate") and "contradicted" in b.note and b.exact is None


def test_pss_v_y_th_breakpoint_through_sqrt() -> None:
    """pss.yaml's v_y_th enters only in u5's ``vy < v_y_th``; speed is sqrt(vx^2 + vy^2 + vz^2)
    (3.6 times, km/h) and u2 needs speed < v_stall = 2 km/h = 5/9 m/s, which forces vy > -5/9:
    an input with vy < v_y_th and a stall exists iff v_y_th > -5/9 (the class is open there). So
    the only breakpoint in [-1, 0] is -5/9, found through the non-linear (sqrt) constraints by
    bisection and proved (the accumulation query), not by z3's optimiser."""
    bp = breakpoints(load(DEFAULT_SPEC), "v_y_th")
    assert bp.points == [Fraction(-5, 9)]
    assert [pc.text() for pc in bp.pieces] == ["[-1, -5/9]", "(-5/9, 0]"]
    assert bp.extremes.get("bisection", 0) >= 1


def test_linear_problems_on_pss() -> None:
    spec = load(DEFAULT_SPEC)
    for name in ("v_limit", "Y_boundary", "delta_x", "v_y_th", "eps_f", "psi_band", "P_failsafe"):
        assert linear_problems(spec, name) == [], name
    assert "chosen by 'if'" in linear_problems(spec, "theta_max")[0]
    assert "equality between the parameter and a value that varies" in linear_problems(spec, "P_edge")[0]
    assert "compared with the discrete state" in linear_problems(spec, "T_stop")[0]


def test_cli_json_exact(lin: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robustness", str(lin), "--format", "json", "--quiet"]) == 0
    doc = json.loads(capsys.readouterr().out)
    by = {p["name"]: p for p in doc["parameters"]}
    v = by["v_lim"]
    assert v["method"] == "z3" and v["breakpoints"] == ["1/3", "2/1", "7/3", "8/3"]
    assert (v["low"]["tag"], v["low"]["exact"], v["low"]["closed"]) == ("exact (z3)", "1/3", False)
    assert (v["high"]["tag"], v["high"]["exact"], v["high"]["closed"]) == ("exact (z3)", "7/3", False)
    assert by["k"]["method"] == "bisection" and by["k"]["low"]["exact"] is None
    assert by["k"]["low"]["tag"].startswith("approximate")


def test_cli_text_exact(lin: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robustness", str(lin), "--params", "v_lim", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "1/3 = 0.333333 (excluded)" in out and "7/3 = 2.33333 (excluded)" in out and "exact (z3)" in out
    assert "z3 breakpoints 1/3, 2, 7/3, 8/3" in out


def test_cli_json_and_png(tiny2: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "out" / "rob.png"
    assert main(["robustness", str(tiny2), "--format", "json", "--quiet", "--png", str(png)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["spec"] == "tiny" and doc["max_states"] == 200_000
    by = {p["name"]: p for p in doc["parameters"]}
    assert set(by) == {"v_lim", "N"}
    n = by["N"]
    assert n["unit"] == "ticks" and n["range"] == [0, 10] and n["calibrated"] == 3
    assert n["method"] == "integer"
    assert n["high"] == {"value": 7, "tag": "exact (integer)", "beyond": 8,
                         "flips": [{"property": "long_unlatched", "from": "unreachable", "to": "reachable"}],
                         "exact": None, "closed": None, "note": ""}
    assert by["v_lim"]["method"] == "z3" and by["v_lim"]["low"]["exact"] == "0/1"
    assert doc["checker_runs"] >= 1 + by["N"]["checks"] + by["v_lim"]["checks"] - 1
    assert png.stat().st_size > 1000


def test_cli_text(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robustness", str(TINY_FILE), "--params", "N", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "robust low" in out and "range-end" in out


@pytest.mark.parametrize("argv", [
    ["--params", "nope"],  # unknown parameter
    ["--max-states", "0"],
    ["--tol", "0"],
    ["--png", "chart.txt"],  # unsupported suffix
    ["--format", "xml"],
    ["--method", "exact"],
])
def test_cli_usage_errors(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    try:
        rc = main(["robustness", str(TINY_FILE), "--quiet", *argv])
    except SystemExit as exc:  # argparse errors
        rc = int(exc.code or 0)
    assert rc == 2
    err = capsys.readouterr().err
    assert "error" in err and "Traceback" not in err


def test_cli_spec_errors(tmp_path: Path) -> None:
    assert main(["robustness", str(tmp_path / "missing.yaml"), "--quiet"]) == 2
    bad = tmp_path / "bad.yaml"
    bad.write_text(TINY_FILE.read_text().replace("default_state: z1", "default_state: z9"))
    assert main(["robustness", str(bad), "--quiet"]) == 2


def test_value_text() -> None:
    spec = load(TINY_FILE)
    assert robustness.value_text(spec.param_by_name["N"], 7) == "7 ticks"
    assert robustness.value_text(spec.param_by_name["v_lim"], 0.0625) == "0.0625 m/s"
