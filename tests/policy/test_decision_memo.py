"""policy.decision_memo: a memoised run equals an unmemoised one, and reuses what it has seen."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

import pss_spec  # noqa: E402
from policy.decision_memo import DecisionMemo, world_digest  # noqa: E402
from policy.faults import fault_config  # noqa: E402
from policy.sim_policy import TransformerPolicy, load_model  # noqa: E402
from sim.batch import BatchWorld  # noqa: E402
from sim.judge import JudgeConfig  # noqa: E402
from sim.protocol import protocol  # noqa: E402
from sim.runner import SimConfig, run_batch  # noqa: E402
from sim.shield import ShieldAdapter  # noqa: E402
from sim.world import load_lot  # noqa: E402

SLOTS = ("2-13",)
#: 15 s of driving (450 frames): long enough for the shield to act, short enough for CI
SIM = SimConfig(judge=JudgeConfig(timeout_frames=450))


@pytest.fixture(scope="module")
def world() -> BatchWorld:
    lot = load_lot().with_obstacles(lamp_posts=True, curbs=True)
    att = [a for a in protocol(lot, 1) if a.slot_id in SLOTS and a.pose in (1, 4)]
    return BatchWorld.build(lot, att)


@pytest.fixture(scope="module")
def model():
    return load_model()


def _run(world, model, memo, *, shield=None, faults=None):
    pol = TransformerPolicy(model, seed=0, memo=memo, faults=fault_config(faults), threads=None)
    sh = ShieldAdapter(pss_spec.load(pss_spec.DEFAULT_SPEC), world.n) if shield else None
    return run_batch(world, pol, sh, SIM, record_decisions=True)


def _same(a, b) -> None:
    np.testing.assert_array_equal(a.judge.outcome, b.judge.outcome)
    np.testing.assert_array_equal(a.final, b.final)
    assert len(a.decisions) == len(b.decisions)
    for da, db in zip(a.decisions, b.decisions, strict=True):
        np.testing.assert_array_equal(da["nominal"], db["nominal"])


def test_memoised_run_equals_plain_run_and_a_rerun_is_all_hits(world, model) -> None:
    plain = _run(world, model, None)
    memo = DecisionMemo()
    first = _run(world, model, memo)
    _same(plain, first)
    decisions = int(first.infer_count.sum())
    assert memo.misses == decisions and memo.hits == 0 and len(memo) == decisions
    again = _run(world, model, memo)
    _same(plain, again)
    assert memo.hits == decisions and memo.misses == decisions


def test_a_shielded_run_reuses_the_unshielded_prefix(world, model) -> None:
    memo = DecisionMemo()
    _run(world, model, memo)
    seen = memo.misses
    shielded = _run(world, model, memo, shield=True)
    _same(_run(world, model, None, shield=True), shielded)
    # up to the shield's first change every lane is in the unshielded run's state
    assert memo.hits > 0
    assert memo.hits + memo.misses - seen == int(shielded.infer_count.sum())


def test_raster_faults_key_on_the_faulted_raster(world, model) -> None:
    memo = DecisionMemo()
    _same(_run(world, model, None, faults="bev_noise"), _run(world, model, memo, faults="bev_noise"))
    # the noisy raster differs from tick to tick: the key holds its digest, so nothing is reused
    # from the fault-free run's entries
    clean = DecisionMemo()
    _run(world, model, clean)
    before = clean.hits
    _run(world, model, clean, faults="bev_noise")
    assert clean.hits - before < int(clean.misses)


@pytest.mark.parametrize("faults", ["mask_loss_edge", "target_drift", "phantom_target", "bev_noise"])
def test_a_memo_shared_with_the_fault_free_policy_changes_no_faulted_decision(world, model, faults) -> None:
    """pss-eval shares one memo between a checkpoint's fault variants (pss_eval.engine): the
    values are a function of the keys whatever the fault, so a faulted run reading entries the
    fault-free run wrote decides exactly as one with a memo of its own."""
    shared = DecisionMemo()
    _run(world, model, shared)
    before = shared.hits
    faulted = _run(world, model, shared, faults=faults)
    _same(_run(world, model, None, faults=faults), faulted)
    if faults == "mask_loss_edge":  # acts on the tracked value only: the whole input is shared
        assert shared.hits - before > 0


def test_the_study_engine_shares_one_memo_per_checkpoint() -> None:
    from pss_eval.engine import _shared_memo

    a = _shared_memo("transformer", None)
    assert isinstance(a, DecisionMemo) and _shared_memo("transformer", None) is a
    assert _shared_memo("transformer", "other.safetensors") is not a
    assert _shared_memo("expert", None) is True  # another factory: a memo of its own, if any


def test_keys_are_exact_bytes_and_the_memo_is_bounded(world) -> None:
    wk = [world_digest(world, i) for i in range(world.n)]
    # the lanes are two start poses of one slot in one round: one static world
    assert all(len(k) == 16 for k in wk) and len(set(wk)) == 1
    lot = load_lot().with_obstacles(lamp_posts=True, curbs=True)
    other = BatchWorld.build(lot, [a for a in protocol(lot, 1) if a.slot_id == "3-5" and a.pose == 1])
    assert world_digest(other, 0) != wk[0]
    x = np.arange(world.n, dtype=np.float64)  # one pose per lane
    k1 = DecisionMemo.keys(wk, [x])
    k2 = DecisionMemo.keys(wk, [np.nextafter(x, np.inf)])  # one ulp up
    assert all(a != b for a, b in zip(k1, k2, strict=True))
    memo = DecisionMemo(max_entries=world.n)
    tok, tr, f = np.zeros((world.n, 3), np.int64), np.zeros((world.n, 2)), np.ones(world.n, bool)
    memo.store(k1, tok, tr, f)
    assert len(memo) == world.n and memo.lookup(k1)[0] is not None
    memo.store(k2, tok, tr, f)  # over the bound: cleared first
    assert len(memo) == world.n and memo.lookup(k1)[0] is None
