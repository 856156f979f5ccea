"""pss-eval end to end on a tiny protocol, its usage errors, the fault rows and the executors."""

from __future__ import annotations

import json

import pytest

from pss_eval.cli import main
from pss_eval.configs import select, standard_configs
from pss_eval.executor import LocalExecutor
from pss_eval.study import StudyPlan, run_study

FAKE = "tests.pss_eval.fake_policy:make_policy"


@pytest.mark.parametrize("args, needle", [
    (["--rounds", "0"], "--rounds must be at least 1"),
    (["--rounds", "x"], "--rounds must be a whole number"),
    (["--tasks", "17"], "--tasks must be at most 16"),
    (["--jobs", "0"], "--jobs must be at least 1"),
    (["--configs", "pss,nope"], "unknown configuration(s) 'nope'"),
    (["--policy", "nope"], "unknown policy 'nope'"),
    (["--faults", "overspeed"], "takes no perception faults"),
    (["--exec", "fast"], "invalid choice"),
])
def test_usage_errors_exit_2_in_one_line(args, needle, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["--policy", "expert", "--out", str(out), *args]) == 2  # a later --policy wins
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pss-eval: error: ") and needle in err
    assert "Traceback" not in err and not out.exists()


def test_out_must_be_a_writable_directory(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    for out in (f, f / "sub"):
        assert main(["--policy", "expert", "--out", str(out), "--rounds", "1"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "not a directory" in err
    assert f.read_text() == "x"


def test_select_groups_and_names():
    cfgs = standard_configs(["a"])
    assert [c.name for c in select(cfgs, ["ablations"])] == ["no_target_alignment", "no_speed_limit", "no_geofencing"]
    assert [c.name for c in select(cfgs, ["sweep,policy", "vlimit_7.5"])] == [
        "policy", "pss", "vlimit_5.0", "vlimit_10.0", "vlimit_12.5"]
    assert [c.name for c in select(cfgs, ["faults"])] == ["fault_a", "pss_fault_a"]
    assert len(select(cfgs, ["all"])) == 11
    with pytest.raises(ValueError):
        select(cfgs, [""])


def test_end_to_end_report(tmp_path, capsys):
    out = tmp_path / "eval"
    rc = main(["--policy", "expert", "--rounds", "1", "--tasks", "1", "--configs", "policy,pss,vlimit_5.0",
               "--jobs", "1", "--quiet", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    for f in ("report.md", "summary.json", "configs.csv", "slots_pss.csv", "rounds.csv", "mcnemar.csv",
              "interference_modes.csv", "interference_channels.csv", "first_override.csv", "sweep.csv",
              "attempts.csv", "pareto.png", "tsr_bars.png"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    doc = json.loads((out / "summary.json").read_text())
    assert list(doc["configs"]) == ["policy", "pss", "vlimit_5.0"]
    pss = doc["configs"]["pss"]
    assert pss["attempts"] == 6 and pss["rates"]["TSR"]["k"] == pss["counts"]["target_success"]
    assert set(pss["per_slot"]) == {"2-1", "Avg"}
    assert doc["configs"]["policy"]["interference"] is None
    # the 5 km/h limit cuts the expert's 5.8 km/h cruise: z2 decisions, nearly all of them overrides
    z2 = doc["configs"]["vlimit_5.0"]["interference"]["per_mode"]["z2"]
    assert z2["decisions"] > 0 and z2["override_rate_pct"] > 90.0  # the cut changes a non-zero throttle
    assert doc["configs"]["vlimit_5.0"]["avg"]["APT"] > doc["configs"]["pss"]["avg"]["APT"]
    assert [(m["a"], m["b"]) for m in doc["mcnemar"]] == [("policy", "pss"), ("policy", "vlimit_5.0"),
                                                          ("pss", "vlimit_5.0")]
    assert [s["v_limit_kmh"] for s in doc["sweep"]] == [5.0, 7.5]
    md = (out / "report.md").read_text()
    assert "| policy + PSS (pss.yaml) |" in md and "![TSR vs APT](pareto.png)" in md
    # an existing output folder is reused
    assert main(["--policy", "expert", "--rounds", "1", "--tasks", "1", "--configs", "policy", "--jobs", "1",
                 "--quiet", "--out", str(out)]) == 0


def test_fault_rows_only_for_a_factory_that_accepts_faults(tmp_path):
    cfgs = select(standard_configs(["overspeed"]), ["policy", "faults"])
    ex = LocalExecutor(1)
    try:
        res = run_study(StudyPlan(tuple(cfgs), FAKE, rounds=1, tasks=1, poses=(0, 1)), ex, progress=False)
    finally:
        ex.close()
    assert list(res.runs) == ["policy", "fault_overspeed", "pss_fault_overspeed"]
    clean = [r.time_s for r in res.runs["policy"].records]
    faulty = [r.time_s for r in res.runs["fault_overspeed"].records]
    assert clean != faulty
    z2 = res.runs["pss_fault_overspeed"].interference.summary()["per_mode"]["z2"]
    assert z2["decisions"] > 0
    # the expert takes no faults, the fake factory does
    out = tmp_path / "o"
    assert main(["--policy", FAKE, "--faults", "overspeed", "--configs", "faults", "--rounds", "1", "--tasks", "1",
                 "--jobs", "1", "--quiet", "--out", str(out)]) == 0
    assert list(json.loads((out / "summary.json").read_text())["configs"]) == ["fault_overspeed",
                                                                                "pss_fault_overspeed"]


def test_process_pool_gives_the_same_numbers():
    cfgs = tuple(select(standard_configs(), ["policy", "pss"]))
    plan = StudyPlan(cfgs, "expert", rounds=2, tasks=1, poses=(0, 3))
    runs = {}
    for jobs in (1, 2):
        ex = LocalExecutor(jobs)
        try:
            runs[jobs] = run_study(plan, ex, progress=False)
        finally:
            ex.close()
    for name in ("policy", "pss"):
        a = [(r.outcome, r.time_s, r.x, r.y, r.overrides) for r in runs[1].runs[name].records]
        b = [(r.outcome, r.time_s, r.x, r.y, r.overrides) for r in runs[2].runs[name].records]
        assert a == b and len(a) == 4


def test_default_configs_have_fault_rows_only_for_a_faults_factory(tmp_path):
    from pss_eval.cli import _configs, _parser

    def names(policy):
        return [c.name for c in _configs(_parser().parse_args(["--policy", policy, "--out", str(tmp_path)]))]

    plain = names("expert")
    assert plain[:3] == ["policy", "pss", "pss_fixed"]
    assert not any(n.startswith(("fault_", "pss_fault_")) for n in plain)
    assert names(FAKE) == [*plain, "fault_overspeed", "pss_fault_overspeed"]


def test_a_failing_policy_is_one_line_and_exit_1(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("PSS_EVAL_DEBUG", raising=False)
    rc = main(["--policy", "tests.pss_eval.fake_policy:broken_policy", "--configs", "policy", "--rounds", "1",
               "--tasks", "1", "--jobs", "1", "--quiet", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 1 and err.count("\n") == 1 and "FileNotFoundError: policy checkpoint not found" in err
