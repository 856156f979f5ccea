"""The shipped policy in the simulator: loads, parks a fixed attempt, deterministic, faults."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

from policy.faults import FAULT_NAMES, fault_config  # noqa: E402
from policy.sim_policy import DEFAULT_CHECKPOINT, make_policy  # noqa: E402
from sim.batch import BatchWorld  # noqa: E402
from sim.judge import Outcome  # noqa: E402
from sim.protocol import protocol  # noqa: E402
from sim.runner import run_batch  # noqa: E402
from sim.world import load_lot  # noqa: E402

# slot 2-7, pose 2 (yaw +90), round 0: parked by the shipped checkpoint at seed 0, alone or in
# the 384-lane protocol batch
FIXED = ("2-5", 2)  # parked by the shipped weights in 4 of 4 protocol rounds


def _world(slot: str, pose: int, rounds: int = 1) -> BatchWorld:
    lot = load_lot().with_obstacles(lamp_posts=True, curbs=True)
    att = [a for a in protocol(lot, rounds) if a.slot_id == slot and a.pose == pose]
    return BatchWorld.build(lot, att)


def test_the_checkpoint_ships_within_20_mb() -> None:
    assert DEFAULT_CHECKPOINT.is_file()
    assert DEFAULT_CHECKPOINT.stat().st_size < 20e6


def test_shipped_policy_drives_deterministically_and_rounds_differ() -> None:
    world = _world(*FIXED, rounds=2)
    a = run_batch(world, make_policy(seed=0), record_decisions=True)
    b = run_batch(world, make_policy(seed=0), record_decisions=True)
    np.testing.assert_array_equal(a.judge.outcome, b.judge.outcome)
    np.testing.assert_array_equal(a.final, b.final)
    # it drives: the car leaves its start pose
    assert np.hypot(a.final["x"] - world.start[:, 0], a.final["y"] - world.start[:, 1]).min() > 1.0
    # the two rounds draw different target noise: their trajectories differ
    assert not np.array_equal(a.final[0], a.final[1])


def test_shipped_policy_parks_a_fixed_attempt() -> None:
    world = _world(*FIXED)
    res = run_batch(world, make_policy(seed=0))
    assert int(res.judge.outcome[0]) == Outcome.TARGET_SUCCESS
    assert res.judge.pos_err_m[0] < 1.0


def test_commands_come_from_the_token_grid() -> None:
    world = _world(*FIXED)
    res = run_batch(world, make_policy(seed=0), record_decisions=True)
    nom = np.concatenate([d["nominal"] for d in res.decisions])
    # detokenized values are multiples of 0.01; throttle and brake never both set
    for k in ("throttle", "brake", "steer"):
        np.testing.assert_allclose(nom[k] * 100, np.round(nom[k] * 100), atol=1e-6)
    assert not ((nom["throttle"] > 0) & (nom["brake"] > 0)).any()


def test_fault_names_parse_and_unknown_is_an_error() -> None:
    cfg = fault_config("target_drift+mask_loss_edge")
    assert cfg.target_drift and cfg.mask_loss_edge and not cfg.phantom_target
    assert set(FAULT_NAMES) == {"target_drift", "mask_loss_edge", "phantom_target", "bev_noise"}
    with pytest.raises(ValueError, match="unknown perception fault"):
        fault_config("sun_glare")


def test_phantom_target_replaces_the_tracked_point_near_the_edge() -> None:
    """With p_phantom = 1 the point is the phantom slot beyond x-1, in the ego frame; away from
    the edge nothing changes."""
    from dataclasses import replace
    from types import SimpleNamespace

    from policy.sim_policy import TransformerPolicy, load_model

    cfg = replace(fault_config("phantom_target"), p_phantom=1.0)
    pol = TransformerPolicy(load_model(), faults=cfg, seed=0)
    world = SimpleNamespace(n=2, target_xy=np.array([[290.9, -235.73], [290.9, -235.73]]),
                            attempts=[SimpleNamespace(round=0, task=0, pose=k, target_index=16) for k in range(2)])
    pol.reset(world, np.arange(2))
    pol.first[:] = False
    # lane 0 near the low-y edge facing -y (yaw -90), lane 1 far from it
    obs = SimpleNamespace(world=world, x=np.array([285.6, 285.6]), y=np.array([-231.0, -200.0]),
                          yaw=np.array([-90.0, -90.0]))
    rngs = [np.random.default_rng(k) for k in range(2)]
    pt = pol._point_faults(obs, np.arange(2), np.array([[1.0, 2.0], [1.0, 2.0]]), rngs)
    # phantom at world (290.9, -235.73 - 3.3); ego at (285.6, -231) facing -y: 8.03 m ahead and
    # 5.3 m to the right (CARLA's left-handed frame: +x is to the right when facing -y)
    np.testing.assert_allclose(pt[0], [8.03, 5.3], atol=1e-6)
    np.testing.assert_allclose(pt[1], [1.0, 2.0])


@pytest.mark.slow
def test_dagger_iteration_adds_the_policys_own_states(tmp_path) -> None:
    """One DAgger round on 16 fresh training-split attempts: new shard with expert labels on the
    policy's states, fine-tuned checkpoint that loads."""
    import json

    from policy.dagger import DaggerConfig, dagger
    from policy.data import DataConfig, generate
    from policy.sim_policy import load_model

    data = tmp_path / "data"
    generate(data, DataConfig(train_rounds=1, val_rounds=1, samples_per_slot=1, shard_episodes=16), progress=False)
    res = dagger(DaggerConfig(data=str(data), checkpoint=str(DEFAULT_CHECKPOINT), out=str(tmp_path / "dg"),
                              attempts_per_slot=1, epochs=1, max_steps_per_epoch=5), progress=False)
    h = res["history"][0]
    assert h["new_samples"] > 100
    man = json.loads((tmp_path / "dg" / "data" / "manifest.json").read_text())
    assert any(s["file"].startswith("train-dagger") for s in man["shards"])
    load_model(res["final"])
    # continuing in the same folder, collect-only: one more shard numbered on, driven by the given
    # weights, no fine-tune
    more = dagger(DaggerConfig(data=str(tmp_path / "dg" / "data"), checkpoint=str(DEFAULT_CHECKPOINT),
                               out=str(tmp_path / "dg"), attempts_per_slot=1, collect_only=True), progress=False)
    assert [h["iteration"] for h in more["history"]] == [0, 1]
    assert more["final"] == str(DEFAULT_CHECKPOINT) and more["history"][1]["val"] is None
    assert not (tmp_path / "dg" / "iter01").exists()
    man2 = json.loads((tmp_path / "dg" / "data" / "manifest.json").read_text())
    new = [s for s in man2["shards"] if s not in man["shards"]]
    assert [s["file"] for s in new] == ["train-dagger01.npz"]
    assert man2["samples"]["train"] == man["samples"]["train"] + more["history"][1]["new_samples"]


def test_target_modes_feed_different_points_and_unknown_is_an_error() -> None:
    """ground_truth feeds the true point every decision; oracle_segmentation tracks the true label
    with the reference's arithmetic (within a pixel and a decision's lag of the truth); tracked
    uses the model's own mask."""
    from policy.sim_policy import TARGET_MODES, TransformerPolicy, load_model
    from sim.judge import JudgeConfig
    from sim.runner import SimConfig

    assert TARGET_MODES == ("tracked", "ground_truth", "oracle_segmentation")
    model = load_model()
    with pytest.raises(ValueError, match="target must be one of"):
        TransformerPolicy(model, target="psychic")
    world = _world(*FIXED)
    sim = SimConfig(judge=JudgeConfig(timeout_frames=300))
    errs = {}
    for mode in TARGET_MODES:
        pol = TransformerPolicy(model, seed=0, target=mode, threads=None)
        seen: list[float] = []
        act = pol.act

        def spy(obs, lanes, act=act, pol=pol, seen=seen):
            gt = obs.target_point[np.asarray(lanes, dtype=np.int64)][:, :2]
            seen.extend(np.hypot(*(pol.hint(obs, lanes) - gt).T).tolist())
            return act(obs, lanes)

        pol.act = spy  # type: ignore[method-assign]
        run_batch(world, pol, None, sim)
        errs[mode] = np.array(seen)
    assert errs["ground_truth"].max() == 0.0
    # lag (<= 0.2 m at these speeds) + two truncations (< 0.45 m each way) of a 5.5 x 3.1 m mask
    assert 0.0 < errs["oracle_segmentation"].max() < 1.3
    assert errs["tracked"].max() > 0.0


def test_dagger_tracked_hint_stores_the_policys_point_within_reach() -> None:
    """hint="tracked": a sample's target input is the point the policy fed the model where that
    lies within hint_max_m of the truth, the truth farther off; the label is the expert's."""
    from types import SimpleNamespace

    from policy.dagger import _Labelled
    from sim.vehicle import new_commands

    class Fixed:
        def __init__(self, pts: np.ndarray) -> None:
            self.pts = pts

        def hint(self, obs, lanes):
            return self.pts[np.asarray(lanes)]

        def act(self, obs, lanes):
            return new_commands(len(lanes))

    class Expert:
        def act(self, obs, lanes):
            c = new_commands(len(lanes))
            c["steer"] = 0.3
            return c

    truth = np.array([[5.0, 1.0, 90.0], [5.0, 1.0, 90.0], [-2.0, 4.0, 0.0]])
    fed = np.array([[5.6, 0.5], [9.0, 1.0], [-2.0, 4.0]])  # 0.78 m, 4 m and 0 m off
    obs = SimpleNamespace(target_point=truth, x=np.zeros(3), y=np.zeros(3), yaw=np.zeros(3),
                          ego_motion=np.zeros((3, 3), np.float32))
    lanes = np.arange(3)
    for mode, want in (("tracked", [[5.6, 0.5], [5.0, 1.0], [-2.0, 4.0]]), ("ground_truth", truth[:, :2])):
        drv = _Labelled(Fixed(fed), Expert(), mode, 1.5)
        drv.act(obs, lanes)
        row = drv.rows[0]
        np.testing.assert_allclose(row["target_point"][:, :2], want)
        np.testing.assert_allclose(row["target_point"][:, 2], truth[:, 2])
        np.testing.assert_allclose(row["label"]["steer"], 0.3)


def test_dagger_mixture_drives_with_the_expert_with_probability_beta() -> None:
    """beta: each decision of each lane is the expert's command with probability beta (Ross et
    al.'s mixture); the stored label is the expert's whatever drove."""
    from types import SimpleNamespace

    from policy.dagger import _Labelled
    from sim.vehicle import new_commands

    class Policy:
        def hint(self, obs, lanes):
            return np.zeros((len(lanes), 2))

        def act(self, obs, lanes):
            c = new_commands(len(lanes))
            c["throttle"] = 0.2
            return c

    class Expert:
        def act(self, obs, lanes):
            c = new_commands(len(lanes))
            c["brake"] = 0.4
            return c

    n = 4000
    obs = SimpleNamespace(target_point=np.zeros((n, 3)), x=np.zeros(n), y=np.zeros(n), yaw=np.zeros(n),
                          ego_motion=np.zeros((n, 3), np.float32))
    for beta in (0.0, 0.3, 1.0):
        drv = _Labelled(Policy(), Expert(), "ground_truth", 1.5, beta=beta, seed=1)
        cmd = drv.act(obs, np.arange(n))
        share = float(np.mean(cmd["brake"] == 0.4))
        assert abs(share - beta) < 0.03, (beta, share)
        np.testing.assert_array_equal(cmd["throttle"] == 0.2, cmd["brake"] == 0.0)
        np.testing.assert_allclose(drv.rows[0]["label"]["brake"], 0.4)


def test_dagger_success_labels_keep_the_driven_tokens_of_parked_lanes_only() -> None:
    """success_labels="policy": a parked lane's samples carry the tokens that drove it (exactly
    as decoded, even where tokenize(detokenize(t)) != t; the expert's at a mixture decision),
    the other lanes' the expert's, and every sample's 4 frames come from one lane in order."""
    from types import SimpleNamespace

    from policy.dagger import _Labelled, _samples
    from policy.tokenizer import detokenize, token_sequence, tokenize
    from sim.vehicle import new_commands

    decoded = np.array([7, 113, 200])  # brake token 7: tokenize(detokenize) gives 6, not 7
    sig = detokenize(decoded)
    assert tokenize(sig["throttle"], sig["brake"], sig["steer"], 1.0)[0] != decoded[0]

    class Policy:
        last_tokens = np.zeros((0, 3), np.int64)

        def hint(self, obs, lanes):
            return np.zeros((len(lanes), 2))

        def act(self, obs, lanes):
            self.last_tokens = np.tile(decoded, (len(lanes), 1))
            c = new_commands(len(lanes))
            for k in ("throttle", "brake", "steer", "reverse"):
                c[k] = sig[k]
            return c

    class Expert:
        def act(self, obs, lanes):
            c = new_commands(len(lanes))
            c["throttle"], c["steer"] = 0.3, -0.5
            return c

    n, ticks = 3, 6
    obs = SimpleNamespace(target_point=np.zeros((n, 3)), x=np.zeros(n), y=np.zeros(n), yaw=np.zeros(n),
                          ego_motion=np.zeros((n, 3), np.float32))
    expert_tok = tokenize(0.3, 0.0, -0.5, 0.0)
    for beta in (0.0, 1.0):
        drv = _Labelled(Policy(), Expert(), "ground_truth", 1.5, beta=beta, seed=3)
        for t in range(ticks):
            obs.x = np.full(n, float(t))
            drv.act(obs, np.arange(n))
        s = _samples(drv.rows, frozenset({1}))
        assert s["tokens"].shape == (n * (ticks - 3), 4, 3)
        np.testing.assert_array_equal(s["x"][s["lane"] == 1], np.arange(ticks - 3, dtype=float))
        own = s["tokens"][s["lane"] == 1]
        np.testing.assert_array_equal(own, np.broadcast_to(decoded if beta == 0.0 else expert_tok, own.shape))
        others = s["tokens"][s["lane"] != 1]
        np.testing.assert_array_equal(others, np.broadcast_to(expert_tok, others.shape))
        np.testing.assert_allclose(s["future"][s["lane"] != 1][..., 0], 0.3)
        seq = token_sequence(s["tokens"])
        np.testing.assert_array_equal(seq[:, 1:13].reshape(-1, 4, 3), s["tokens"])
        # without own lanes every label is the expert's (the default, Ross et al.)
        np.testing.assert_array_equal(_samples(drv.rows)["tokens"],
                                      np.broadcast_to(expert_tok, s["tokens"].shape))


def test_dagger_blocked_attempts_are_exactly_the_blocked_swings_of_the_round() -> None:
    """attempts="blocked" keeps, in order, the attempts whose plain staging swing is blocked
    (sim.layout_features), and only those; "all" keeps every attempt; other names are refused."""
    from policy.dagger import DaggerConfig, _chosen, dagger
    from sim.layout_features import attempt_features
    from sim.record import training_attempts

    lot = load_lot().with_obstacles(lamp_posts=True, curbs=True)
    attempts = training_attempts(lot, 1, 2, 9000 + 100 * 12)
    feats = attempt_features(lot, attempts)
    blocked = _chosen(lot, attempts, "blocked")
    assert 0 < len(blocked) < len(attempts)  # this round has both kinds
    assert blocked == [a for a, f in zip(attempts, feats, strict=True) if f.staging_blocked]
    assert _chosen(lot, attempts, "all") == attempts
    with pytest.raises(ValueError, match="attempts must be one of all, blocked, reverse-open"):
        dagger(DaggerConfig(attempts="some"), progress=False)


def test_dagger_reverse_open_attempts_face_away_and_have_an_open_swing() -> None:
    """attempts="reverse-open" keeps, in order, exactly the attempts started past the slot (facing
    -90 deg) whose staging swing is open: disjoint from "blocked", and with the forward open ones and
    the blocked ones it makes up the round."""
    from policy.dagger import _chosen
    from sim.layout_features import attempt_features
    from sim.record import training_attempts

    lot = load_lot().with_obstacles(lamp_posts=True, curbs=True)
    attempts = training_attempts(lot, 1, 2, 9000 + 100 * 12)
    feats = attempt_features(lot, attempts)
    rev = _chosen(lot, attempts, "reverse-open")
    assert rev and all(a.yaw0_deg == -90.0 for a in rev)
    assert rev == [a for a, f in zip(attempts, feats, strict=True) if a.yaw0_deg < 0 and not f.staging_blocked]
    blocked = _chosen(lot, attempts, "blocked")
    assert not set(map(id, rev)) & set(map(id, blocked))
    forward_open = [a for a, f in zip(attempts, feats, strict=True) if a.yaw0_deg > 0 and not f.staging_blocked]
    assert forward_open  # the round has forward open poses, which "reverse-open" leaves out
    assert len(rev) + len(blocked) + len(forward_open) == len(attempts)


def test_dagger_round_without_attempts_writes_no_shard_and_numbers_on(tmp_path, monkeypatch) -> None:
    """A round left with no attempt (attempts="blocked" where every staging swing is open) is
    recorded with 0 attempts and 0 samples, writes no shard and leaves the manifest as it was."""
    import json

    import policy.dagger as dg

    data = tmp_path / "data"
    data.mkdir()
    manifest = {"shards": [], "samples": {"train": 0, "val": 0}}
    (data / "manifest.json").write_text(json.dumps(manifest))
    seeds: list[int] = []

    def no_attempts(lot, attempts, which):  # records the round's layout seed through the attempts
        seeds.append(attempts[0].seed)
        return []

    monkeypatch.setattr(dg, "_chosen", no_attempts)
    cfg = dg.DaggerConfig(data=str(data), checkpoint=str(DEFAULT_CHECKPOINT), out=str(tmp_path / "dg"),
                          rounds=2, attempts_per_slot=1, collect_only=True, attempts="blocked")
    res = dg.dagger(cfg, progress=False)
    assert [(h["iteration"], h["attempts"], h["new_samples"]) for h in res["history"]] == [(0, 0, 0), (1, 0, 0)]
    assert res["final"] == str(DEFAULT_CHECKPOINT)
    assert sorted(p.name for p in (tmp_path / "dg" / "data").iterdir()) == ["manifest.json"]
    assert json.loads((tmp_path / "dg" / "data" / "manifest.json").read_text()) == manifest
    assert seeds[1] != seeds[0]  # each round its own layouts


def test_dagger_continued_run_numbers_on_past_rounds_that_wrote_no_shard(tmp_path, monkeypatch) -> None:
    """Continuing a folder whose history holds a round without a shard: the next round is numbered
    after every recorded round (no shard name, layout seed or policy seed is reused)."""
    import json

    import policy.dagger as dg

    out = tmp_path / "dg"
    data = out / "data"
    data.mkdir(parents=True)
    (data / "train-dagger00.npz").write_bytes(b"round 0's shard")
    manifest = {"shards": [{"split": "train", "file": "train-dagger00.npz", "samples": 10}],
                "samples": {"train": 10, "val": 0}}
    (data / "manifest.json").write_text(json.dumps(manifest))
    old = [{"iteration": 0, "attempts": 5, "new_samples": 10}, {"iteration": 1, "attempts": 0, "new_samples": 0}]
    (out / "dagger.json").write_text(json.dumps({"history": old}))
    seeds: list[int] = []

    def no_attempts(lot, attempts, which):
        seeds.append(attempts[0].seed)
        return []

    monkeypatch.setattr(dg, "_chosen", no_attempts)
    cfg = dg.DaggerConfig(data=str(data), checkpoint=str(DEFAULT_CHECKPOINT), out=str(out), rounds=1,
                          attempts_per_slot=1, collect_only=True, layout_seed=5000)
    res = dg.dagger(cfg, progress=False)
    assert [h["iteration"] for h in res["history"]] == [0, 1, 2]
    assert (data / "train-dagger00.npz").read_bytes() == b"round 0's shard"
    probe: list[int] = []
    from sim.record import training_attempts
    from sim.world import load_lot

    lot = load_lot().with_obstacles(lamp_posts=True, curbs=True)
    probe.append(training_attempts(lot, 1, 1, 5000 + 100 * 2)[0].seed)
    assert seeds == probe
