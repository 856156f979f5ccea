"""A short expert evaluation parks rear-in; the CLI writes its files."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from sim.cli import main
from sim.evaluate import EvalConfig, evaluate
from sim.expert import ExpertPolicy
from sim.judge import Outcome

# the expert plans with rsplan (to be declared in pyproject); skip loudly until it is
RSPLAN = pytest.importorskip("rsplan", reason="rsplan not installed: pip install rsplan")


def test_expert_parks_on_a_few_attempts():
    run = evaluate(ExpertPolicy, EvalConfig(rounds=1, tasks=16, poses=(0, 5), progress=False))
    assert len(run.records) == 32
    outcomes = [r.outcome for r in run.records]
    assert outcomes.count(Outcome.TARGET_SUCCESS) == 32
    for r in run.records:
        assert abs(abs(r.yaw) - (180.0 if r.slot.startswith("2") else 0.0)) < 10.0
        assert r.pos_err_m < 0.5 and r.time_s < 30.0
        assert r.overrides == 0  # no shield


def test_rounds_replay_identically():
    run = evaluate(ExpertPolicy, EvalConfig(rounds=2, tasks=2, poses=(1,), progress=False))
    a, b = run.records[:2], run.records[2:]
    assert [(r.x, r.y, r.time_s) for r in a] == [(r.x, r.y, r.time_s) for r in b]


def test_cli_eval_writes_outputs(tmp_path, capsys):
    rc = main(["eval", "--policy", "expert", "--shield", "none", "--rounds", "1", "--tasks", "2",
               "--out", str(tmp_path), "--quiet"])
    assert rc == 0
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["Avg"]["TSR"] == 100.0 and doc["Avg"]["CR"] == 0.0
    assert set(doc) >= {"2-1", "2-3", "Avg"}
    with (tmp_path / "attempts.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 12 and rows[0]["slot"] == "2-1"
    assert (tmp_path / "eva_epoch_0_result.csv").exists()
    assert "attempts" in capsys.readouterr().out


def test_cli_unknown_policy_is_a_usage_error(tmp_path, capsys):
    assert main(["eval", "--policy", "nope", "--out", str(tmp_path), "--quiet"]) == 2
    assert "unknown policy" in capsys.readouterr().err


def test_module_factory_policy(tmp_path):
    rc = main(["eval", "--policy", "sim.expert:ExpertPolicy", "--rounds", "1", "--tasks", "1",
               "--out", str(tmp_path), "--quiet"])
    assert rc == 0


def test_collision_is_detected_against_parked_cars():
    from sim.batch import BatchWorld
    from sim.protocol import protocol
    from sim.runner import run_batch
    from sim.vehicle import new_commands
    from sim.world import load_lot

    class Swerve:
        def reset(self, world, lanes):
            pass

        def act(self, obs, lanes):
            c = new_commands(len(lanes))
            c["throttle"], c["steer"] = 0.3, 0.6
            return c

    lot = load_lot()
    world = BatchWorld.build(lot, protocol(lot, rounds=1, tasks=4))
    res = run_batch(world, Swerve())
    assert np.mean(res.judge.outcome == Outcome.COLLISION) > 0.8


@pytest.mark.slow
def test_full_protocol_expert():
    run = evaluate(ExpertPolicy, EvalConfig(rounds=4, progress=False))
    oc = np.array([r.outcome for r in run.records])
    assert np.mean(oc == Outcome.TARGET_SUCCESS) >= 0.99
    assert not np.any(oc == Outcome.COLLISION)


def test_record_demonstrations(tmp_path):
    from sim.record import record_demonstrations, training_attempts
    from sim.world import load_lot

    att = training_attempts(load_lot(), rounds=1, samples=1, seed=0)
    assert [a.slot_id for a in att][:2] == ["2-2", "2-4"] and len(att) == 16
    path = record_demonstrations(tmp_path / "d.npz", rounds=1, samples=1, progress=False)
    d = np.load(path)
    assert d["episode_success"].mean() >= 0.9
    assert d["throttle"].shape == d["steer"].shape and d["step"].min() == 30
    assert d["reverse"].any() and (~d["reverse"]).any()
