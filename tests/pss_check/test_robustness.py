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
every verdict over (0, 10]: the low bound found by bisection lies in (0, tol].
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pss_check import robustness
from pss_check.cli import main
from pss_spec import load

TINY_FILE = Path(__file__).resolve().parent / "specs" / "tiny.yaml"
LONG = """
  - id: long_unlatched
    kind: reachable
    expr: c > 7 ticks and not latch
"""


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


def test_tiny_v_lim_bisection(tiny2: Path) -> None:
    r = robustness.analyse(load(tiny2), ["v_lim"], progress=False, tol=0.01)
    (p,) = r.parameters
    assert p.high.value == 10.0 and p.high.tag == "range-end"
    assert 0 < p.low.value <= 0.1 and p.low.beyond == 0.0  # tolerance 0.01 * width 10
    assert p.low.tag == "approximate (bisection to tolerance 0.1 m/s)"
    assert p.low.flips == [{"property": "latch_reach", "from": "reachable", "to": "unreachable"}]


def test_cli_json_and_png(tiny2: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "out" / "rob.png"
    assert main(["robustness", str(tiny2), "--format", "json", "--quiet", "--png", str(png)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["spec"] == "tiny" and doc["max_states"] == 200_000
    by = {p["name"]: p for p in doc["parameters"]}
    assert set(by) == {"v_lim", "N"}
    n = by["N"]
    assert n["unit"] == "ticks" and n["range"] == [0, 10] and n["calibrated"] == 3
    assert n["high"] == {"value": 7, "tag": "exact (integer)", "beyond": 8,
                         "flips": [{"property": "long_unlatched", "from": "unreachable", "to": "reachable"}]}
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
