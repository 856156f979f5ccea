"""Spec transformations (pss_spec.transform): ablations behave like the original spec except for
the removed behaviour, with_parameters changes exactly the named parameter, and every mistake
is a SpecError with a location. The transformed specs build (pss_codegen) and check (pss-check)."""

from __future__ import annotations

import numpy as np
import pytest

import pss_codegen
import pss_spec
from pss_check.check import run_check
from pss_check.cli import main as check_main
from pss_spec import ABLATION_SETS, SpecError, ablate, with_parameters

SPEC = pss_spec.load(pss_spec.DEFAULT_SPEC)
FIXED = pss_spec.load(pss_spec.FIXED_SPEC)
PAPER = pss_spec.load(pss_spec.PAPER_SPEC)
X_GOAL = 290.9


def _inp(**kw):
    base = {"x": 285.6, "y": -220.0, "yaw": 90.0, "vx": 0.0, "vy": 0.0, "vz": 0.0, "x_goal": X_GOAL,
            "gear": 1, "throttle": 0.4, "brake": 0.0, "steer": 0.1, "reverse": False}
    base.update(kw)
    return base


def _kmh(v):
    return v / 3.6


def _run(spec, trace):
    sh = pss_codegen.build(spec).Shield()
    return [sh.step(t) for t in trace]


def _cmd(out):
    return (out["throttle"], out["brake"], out["steer"], out["reverse"], out["mode"])


def _random_trace(rng, n, *, vmax_kmh):
    """Inputs that reach no ablated component unless asked: speeds below vmax_kmh, the car in
    the aisle (x far from x_goal) and y far from the low-y edge."""
    out = []
    for _ in range(n):
        v = rng.uniform(0, _kmh(vmax_kmh))
        out.append(_inp(
            x=285.6 + float(rng.uniform(-1.5, 1.5)),
            y=float(rng.uniform(-235.0, -190.0)), yaw=float(rng.choice([90.0, -90.0, 80.0])),
            vy=float(v if rng.random() < 0.5 else -v), gear=int(rng.choice([0, 1, 1, 1])),
            throttle=float(rng.choice([0.0, 0.0, 0.05, 0.3, 0.5])), brake=float(rng.choice([0.0, 0.0, 0.2])),
            steer=float(rng.uniform(-0.7, 0.7)), reverse=bool(rng.random() < 0.3)))
    return out


def test_speed_limit_ablated_passes_throttle_the_original_cuts():
    abl = ablate(SPEC, ["speed_limit"])
    at20 = _inp(vy=_kmh(20.0), throttle=0.4)
    orig = pss_codegen.build(SPEC).Shield().step(at20)
    cut = pss_codegen.build(abl).Shield().step(at20)
    assert orig["throttle"] == 0.0 and orig["mode"] == "z2"
    assert cut["throttle"] == 0.4 and cut["mode"] == "z1"
    # the interpreter (reference semantics) agrees on the transformed spec
    assert pss_spec.Interpreter(abl).step(at20)["throttle"] == 0.4
    assert [r.id for r in abl.rules] == [r.id for r in SPEC.rules if r.id != "R1"]
    assert "y2" not in abl.output_by_name and "speed_limit" not in {p.id for p in abl.properties}


def test_speed_limit_ablation_changes_nothing_below_the_limit():
    rng = np.random.default_rng(7)
    trace = _random_trace(rng, 400, vmax_kmh=7.4)
    a, b = _run(SPEC, trace), _run(ablate(SPEC, ["speed_limit"]), trace)
    assert [_cmd(o) for o in a] == [_cmd(o) for o in b]
    # and the same trace above the limit does differ (the test can fail)
    fast = _random_trace(np.random.default_rng(7), 400, vmax_kmh=20.0)
    assert [_cmd(o) for o in _run(SPEC, fast)] != [_cmd(o) for o in _run(ablate(SPEC, ["speed_limit"]), fast)]


def test_target_alignment_ablated_never_stops_at_the_goal():
    abl = ablate(SPEC, ["target_alignment"])
    at_goal = [_inp(x=X_GOAL + 0.01, yaw=180.0, throttle=0.2, reverse=True)] * 30
    orig = _run(SPEC, at_goal)
    got = _run(abl, at_goal)
    assert orig[0]["mode"] == "z4" and orig[0]["brake"] == SPEC.param_by_name["P_stop"].value
    assert all(o["mode"] == "z1" and o["throttle"] == 0.2 and o["brake"] == 0.0 for o in got)
    # away from the goal (and the edge) both agree tick for tick
    trace = _random_trace(np.random.default_rng(3), 300, vmax_kmh=7.0)
    assert [_cmd(o) for o in _run(SPEC, trace)] == [_cmd(o) for o in _run(abl, trace)]


def test_geofencing_ablated_never_guards_the_edge():
    abl = ablate(SPEC, ["geofencing"])
    run_off = [_inp(y=-239.6, yaw=-90.0, vy=-1.0, throttle=0.2, reverse=False)] * 40
    orig = [o["mode"] for o in _run(SPEC, run_off)]
    got = [o["mode"] for o in _run(abl, run_off)]
    assert "z5" in orig and "z6" in orig
    assert set(got) == {"z1"}
    trace = _random_trace(np.random.default_rng(5), 300, vmax_kmh=10.0)
    assert [_cmd(o) for o in _run(SPEC, trace)] == [_cmd(o) for o in _run(abl, trace)]


def test_sets_and_single_elements():
    both = ablate(SPEC, ["speed_limit", "geofencing"])
    gone = {"R1", *ABLATION_SETS["geofencing"].rules}
    assert {r.id for r in both.rules} == {r.id for r in SPEC.rules} - gone
    # a single output: R7 stays (its wait_step counter still runs), only the override goes
    no_y4 = ablate(SPEC, ["output:y4"])
    assert "R7" in {r.id for r in no_y4.rules} and "y4" not in no_y4.output_by_name
    assert pss_codegen.build(no_y4).Shield().step(_inp(x=X_GOAL))["mode"] == "z1"
    # a disabled guard reads false
    no_u1 = ablate(SPEC, ["guard:u1"])
    assert pss_codegen.build(no_u1).Shield().step(_inp(vy=_kmh(20.0)))["throttle"] == 0.4
    # the property, not the set, by its kind prefix
    only_prop = ablate(SPEC, ["property:speed_limit"])
    assert len(only_prop.rules) == len(SPEC.rules) and len(only_prop.properties) == len(SPEC.properties) - 1
    # provenance: a new name and digest, the original untouched
    assert both.name != SPEC.name and both.sha256 != SPEC.sha256 and len(SPEC.rules) == 16
    assert ablate(SPEC, []) is SPEC
    # pss_fixed has the same element names (and lacks some properties, which is fine)
    geo = set(ABLATION_SETS["geofencing"].rules)
    assert {r.id for r in ablate(FIXED, ["geofencing"]).rules} == {r.id for r in FIXED.rules} - geo


@pytest.mark.parametrize("names, line, needle", [
    (["nope"], 1, "unknown ablation 'nope'"),
    (["speed_limit", "speed_limt"], 2, "did you mean 'speed_limit'"),
    (["rule:R99"], 1, "has no rule 'R99'"),
    (["rules:R1"], 1, "unknown element kind 'rules'"),
])
def test_unknown_ablation_names_are_spec_errors(names, line, needle):
    with pytest.raises(SpecError) as ei:
        ablate(SPEC, names)
    assert ei.value.line == line and ei.value.first.file == "<ablate>"
    assert needle in str(ei.value)


def test_a_set_needs_its_elements():
    with pytest.raises(SpecError, match="does not declare"):
        ablate(PAPER, ["target_alignment"])
    assert {r.id for r in ablate(PAPER, ["rule:O4", "output:y4"]).rules} == {r.id for r in PAPER.rules} - {"O4"}


def test_with_parameters_changes_exactly_that_parameter():
    five = with_parameters(SPEC, {"v_limit": "5 km/h"})
    assert five.param_by_name["v_limit"].value == 5.0
    assert [(p.name, p.value) for p in five.parameters if p.name != "v_limit"] == \
        [(p.name, p.value) for p in SPEC.parameters if p.name != "v_limit"]
    assert five.rules == SPEC.rules and five.guards == SPEC.guards and five.outputs == SPEC.outputs
    at6 = _inp(vy=_kmh(6.0))
    assert pss_codegen.build(SPEC).Shield().step(at6)["throttle"] == 0.4
    assert pss_codegen.build(five).Shield().step(at6)["throttle"] == 0.0
    # exact conversion into the declared unit, ticks stay integers
    t = with_parameters(SPEC, {"v_limit": "1.25 m/s", "T_stop": "30 ticks", "P_stop": "0.5"})
    assert t.param_by_name["v_limit"].value == 4.5
    assert t.param_by_name["T_stop"].value == 30 and isinstance(t.param_by_name["T_stop"].value, int)
    assert t.param_by_name["P_stop"].value == 0.5 and t.name != SPEC.name
    assert with_parameters(SPEC, {}) is SPEC


@pytest.mark.parametrize("values, code, col", [
    ({"v_limit": "5 m"}, "unit", 9),
    ({"v_limit": "5"}, "unit", 9),
    ({"v_limit": "50 km/h"}, "range", 9),
    ({"T_stop": "2.5 ticks"}, "unit", 8),
    ({"T_stop": "3 s"}, "unit", 8),
    ({"v_limt": "5 km/h"}, "unknown-name", 1),
    ({"v_limit": "v_stall"}, "unknown-name", 9),
    ({"v_limit": "true"}, "type", 9),
    ({"P_stop": "2"}, "range", 8),
])
def test_with_parameters_errors_point_into_the_value(values, code, col):
    with pytest.raises(SpecError) as ei:
        with_parameters(SPEC, values, origin="--set")
    d = ei.value.first
    assert (d.file, d.line, d.col, d.code) == ("--set", 1, col, code)


def test_with_parameters_reports_every_bad_value():
    with pytest.raises(SpecError) as ei:
        with_parameters(SPEC, {"v_limit": "6 km/h", "v_stall": "3 m", "delta_x": "-1 m"})
    assert [(d.line, d.code) for d in ei.value.diagnostics] == [(2, "unit"), (3, "range")]


def test_transformed_specs_pass_pss_check():
    for spec in (ablate(SPEC, ["geofencing"]), with_parameters(ablate(SPEC, ["speed_limit"]), {"v_limit": "5 km/h"})):
        result = run_check(spec, max_states=200_000)
        assert result.exit_code == 0, [f.message for f in result.findings if f.severity == "error"]
        assert all(v.verdict in ("proved", "refuted", "reachable", "unreachable") for v in result.verdicts)


def test_pss_check_cli_ablate_and_set(capsys):
    assert check_main(["--ablate", "nope"]) == 2
    assert "--ablate:1:1: error[ablate]" in capsys.readouterr().err
    assert check_main(["--set", "v_limit=5"]) == 2
    assert "--set:1:9: error[unit]" in capsys.readouterr().err
    with pytest.raises(SystemExit) as ei:
        check_main(["--set", "v_limit"])
    assert ei.value.code == 2
    assert check_main(["--ablate", "geofencing", "--set", "v_limit=10 km/h", "--only", "reach", "overlap",
                       "--format", "json"]) == 0
    out = capsys.readouterr().out
    assert '"name": "pss_released+ablate(geofencing)+set(v_limit=10 km/h)"' in out
