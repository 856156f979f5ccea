"""policy.select and `pss-policy select`: paired closed-loop comparison of checkpoints."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

pytest.importorskip("torch")
pytest.importorskip("safetensors")

from policy.cli import _seed_list, main
from policy.select import SelectConfig, select
from policy.sim_policy import DEFAULT_CHECKPOINT, make_policy
from pss_spec.clitools import UsageError
from sim.evaluate import EvalConfig, evaluate
from sim.judge import OUTCOMES
from sim.layout_features import attempt_features
from sim.protocol import protocol
from sim.world import load_lot

SEED = 3  # layout set; task 0 is 2-1 with layout seed 3


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def picked(tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("select")
    cfg = SelectConfig(checkpoints=(str(DEFAULT_CHECKPOINT), str(DEFAULT_CHECKPOINT)), seeds=(SEED,), tasks=1,
                       attempts_per_slot=2, threads=1)
    return out, select(cfg, out, progress=False)


def test_outcomes_are_those_of_the_evaluation_it_wraps(picked) -> None:
    out, summaries = picked
    run = evaluate(lambda: make_policy(seed=SEED), EvalConfig(rounds=1, random_seed=SEED, tasks=1,
                                                              attempts_per_slot=2, progress=False))
    want = [OUTCOMES[r.outcome] for r in run.records]
    rows = _rows(out / "attempts.csv")
    assert [r["outcome"] for r in rows] == want + want  # the same weights twice
    k = sum(o == "TSR" for o in want)
    assert summaries[0]["TSR"] == pytest.approx(100.0 * k / 2)
    lot = load_lot()
    feats = attempt_features(lot, protocol(lot, 1, SEED, 1, 2))
    assert [r["staging_blocked"] for r in rows[:2]] == [str(f.staging_blocked) for f in feats]
    per_seed = _rows(out / "select.csv")
    assert len(per_seed) == 2 and per_seed[0]["seed"] == str(SEED) and per_seed[0]["attempts"] == "2"


def test_a_checkpoint_against_itself_has_no_discordant_attempt(picked) -> None:
    out, summaries = picked
    vs = summaries[1]["vs_baseline"]
    assert vs["only_this"] == vs["only_baseline"] == 0 and vs["mcnemar_p"] == 1.0
    assert vs["seeds_better"] == vs["seeds_worse"] == 0 and vs["TSR_diff_mean"] == 0.0
    assert "vs_baseline" not in summaries[0]
    doc = json.loads((out / "select.json").read_text(encoding="utf-8"))
    assert doc["summaries"][0]["TSR_seed_std"] is None  # one layout set: no spread (NaN -> null)
    assert doc["config"]["seeds"] == [SEED]
    assert (out / "select.png").stat().st_size > 5000


def test_seed_lists_and_the_reported_seed_refused() -> None:
    assert _seed_list("1-5") == (1, 2, 3, 4, 5)
    assert _seed_list("6,1-2,2") == (6, 1, 2)
    for bad in ("0-3", "5-1", "a", "1-"):
        with pytest.raises(UsageError):
            _seed_list(bad)
    with pytest.raises(ValueError, match="seed 0"):
        select(SelectConfig(checkpoints=("x",), seeds=(0,)), Path("unused"), progress=False)


def test_cli_refuses_a_checkpoint_that_does_not_load(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a checkpoint")
    assert main(["select", "--checkpoints", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "does not load" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
