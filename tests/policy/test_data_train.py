"""Demonstration shards (split, save rule, sample layout) and a tiny training run that learns."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

from policy import build_model  # noqa: E402
from policy.data import DataConfig, generate, lane_windows, load_split  # noqa: E402
from policy.tokenizer import BOS, EOS, PAD, tokenize  # noqa: E402
from policy.train import TrainConfig, batch_tensors, losses, train  # noqa: E402
from sim.world import load_lot  # noqa: E402


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("policy-data")
    generate(out, DataConfig(train_rounds=1, val_rounds=1, samples_per_slot=1, shard_episodes=16), progress=False)
    return out


def test_manifest_and_split(tiny_data: Path) -> None:
    m = json.loads((tiny_data / "manifest.json").read_text())
    assert m["counts"]["episodes"] == 32
    assert m["counts"]["kept"] + m["counts"]["rejected_judge"] + m["counts"]["rejected_save_rule"] == 32
    assert m["counts"]["kept"] >= 24  # the expert parks the training slots
    assert {s["split"] for s in m["shards"]} == {"train", "val"}
    assert m["samples"]["train"] == len(load_split(tiny_data, "train"))


def test_training_split_is_even_slots_only() -> None:
    from sim.record import training_attempts

    lot = load_lot()
    slots = {a.slot_id for a in training_attempts(lot, 1, 2, 1000)}
    assert slots == {f"{r}-{s}" for r in (2, 3) for s in range(2, 17, 2)}


def test_sample_layout(tiny_data: Path) -> None:
    ds = load_split(tiny_data, "train")
    assert ds.raster.shape[1:] == (2, 64, 64) and set(np.unique(ds.raster)) <= {0, 1}
    assert ds.raster[:, 1].any(axis=(1, 2)).mean() > 0.9  # slot markings are almost always in view
    assert set(np.unique(ds.label)) == {0, 1, 2}
    assert (ds.gt_control[:, 0] == BOS).all() and (ds.gt_control[:, 13] == EOS).all()
    assert (ds.gt_control[:, 14] == PAD).all()
    # the first frame's tokens are the tokenized first future command
    f = ds.future[:, 0]
    np.testing.assert_array_equal(ds.gt_control[:, 1:4], tokenize(f[:, 0], f[:, 1], f[:, 2], f[:, 3] > 0.5))
    # consecutive samples of an episode overlap by three frames
    same = ds.episode[1:] == ds.episode[:-1]
    np.testing.assert_array_equal(ds.future[1:][same][:, :3], ds.future[:-1][same][:, 1:])
    # the human command grid (reference 5.2)
    assert ds.future[..., 0].max() <= 0.5 + 1e-6 and np.abs(ds.future[..., 2]).max() <= 0.7 + 1e-6
    # the target slot is in the label, never in the input raster
    assert ds.raster[:, 0][ds.label == 2].mean() < 0.05


def test_corrupted_shard_is_refused(tiny_data: Path, tmp_path: Path) -> None:
    import shutil

    dst = tmp_path / "d"
    shutil.copytree(tiny_data, dst)
    shard = next(dst.glob("train-*.npz"))
    shard.write_bytes(shard.read_bytes()[:-10] + b"0123456789")
    with pytest.raises(ValueError, match="checksum"):
        load_split(dst, "train")


def test_loading_fills_the_shards_in_manifest_order_and_checks_their_counts(tiny_data: Path, tmp_path: Path) -> None:
    """load_split allocates once and fills shard by shard: the result is the shards' concatenation,
    array for array and dtype for dtype; a manifest whose count disagrees with a shard is refused."""
    import shutil

    dst = tmp_path / "d"
    shutil.copytree(tiny_data, dst)
    m = json.loads((dst / "manifest.json").read_text())
    first = next(sh for sh in m["shards"] if sh["split"] == "train")
    # a second training shard: the first one's samples, reversed, under another name
    with np.load(dst / first["file"]) as z:
        rev = {k: z[k][::-1].copy() for k in z.files}
    np.savez_compressed(dst / "train-extra.npz", **rev)
    m["shards"].append({"split": "train", "file": "train-extra.npz", "samples": first["samples"],
                        "sha256": hashlib.sha256((dst / "train-extra.npz").read_bytes()).hexdigest()})
    (dst / "manifest.json").write_text(json.dumps(m))
    shards = [sh for sh in m["shards"] if sh["split"] == "train"]
    ds = load_split(dst, "train")
    assert len(ds) == sum(sh["samples"] for sh in shards) == len(load_split(tiny_data, "train")) + first["samples"]
    side = ds.raster.shape[-1]
    for k in ("raster", "label", "ego_motion", "target_point", "gt_control", "future", "episode"):
        parts = []
        for sh in shards:
            with np.load(dst / sh["file"]) as z:
                parts.append(np.unpackbits(z[k], axis=-1, count=side) if k == "raster" else z[k])
        want = np.concatenate(parts)
        got = getattr(ds, k)
        assert got.dtype == want.dtype
        np.testing.assert_array_equal(got, want)
    m["shards"][-1]["samples"] += 1
    (dst / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ValueError, match="the manifest says"):
        load_split(dst, "train")


def test_a_tiny_training_run_reduces_the_loss(tiny_data: Path, tmp_path: Path) -> None:
    ds = load_split(tiny_data, "train")
    idx = np.arange(min(64, len(ds)))
    batch = batch_tensors(ds, idx, np.random.default_rng(0))
    torch.manual_seed(42)
    before_model = build_model("bev_small").eval()
    with torch.no_grad():
        before = float(losses(before_model, batch)["loss"])
    cfg = TrainConfig(data=str(tiny_data), out=str(tmp_path / "run"), epochs=1, batch=16, lr=1e-3,
                      max_steps_per_epoch=40, val_batches=2)
    summary = train(cfg, progress=False)
    from safetensors.torch import load_file

    after_model = build_model("bev_small")
    after_model.load_state_dict(load_file(str(tmp_path / "run" / "best.safetensors")))
    after_model.eval()
    with torch.no_grad():
        after = float(losses(after_model, batch)["loss"])
    assert after < 0.6 * before, (before, after)
    assert summary["step"] == 40
    assert (tmp_path / "run" / "loss_curves.png").stat().st_size > 1000
    assert (tmp_path / "run" / "last.pt").exists()
    # resume continues from the saved epoch (nothing left to do: the summary is unchanged)
    again = train(cfg, resume=True, progress=False)
    assert again["step"] == 40


def test_train_only_moves_the_named_modules_and_nothing_else(tiny_data: Path, tmp_path: Path) -> None:
    """--train-only segmentation_head: the segmentation head learns; every other tensor of the
    state dict (weights and BatchNorm statistics) is bit-identical to the initial weights."""
    from safetensors.torch import load_file, save_file

    torch.manual_seed(1)
    init = build_model("bev_small")
    init_path = tmp_path / "init.safetensors"
    save_file({k: v.contiguous() for k, v in init.state_dict().items()}, str(init_path))
    cfg = TrainConfig(data=str(tiny_data), out=str(tmp_path / "seg"), epochs=1, batch=16, lr=1e-3,
                      max_steps_per_epoch=10, val_batches=1, init=str(init_path), hint_jitter_m=1.5,
                      hint_jitter_p=1.0, train_only=("segmentation_head",))
    train(cfg, progress=False)
    before, after = load_file(str(init_path)), load_file(str(tmp_path / "seg" / "best.safetensors"))
    moved = {k for k in before if not torch.equal(before[k], after[k])}
    assert moved and all(k.startswith("segmentation_head.") for k in moved)
    assert "segmentation_head.up_conv3.weight" in moved


def test_snapshots_every_n_steps_hold_the_weights_of_that_step(tiny_data: Path, tmp_path: Path) -> None:
    """--snapshot-every 3 over 7 steps: steps 3 and 6, distinct weights, and a run stopped at step 6
    ends with exactly the step-6 snapshot's tensors (same seed, same batches)."""
    from safetensors import safe_open
    from safetensors.torch import load_file

    common = dict(data=str(tiny_data), epochs=1, batch=16, lr=1e-3, val_batches=1)
    train(TrainConfig(out=str(tmp_path / "snap"), max_steps_per_epoch=7, snapshot_every=3, **common),
          progress=False)
    snaps = sorted(p.name for p in (tmp_path / "snap" / "snapshots").iterdir())
    assert snaps == ["step000003.safetensors", "step000006.safetensors"]
    s3, s6 = (load_file(str(tmp_path / "snap" / "snapshots" / n)) for n in snaps)
    assert any(not torch.equal(s3[k], s6[k]) for k in s3)
    with safe_open(str(tmp_path / "snap" / "snapshots" / snaps[1]), "pt") as fh:
        assert fh.metadata()["step"] == "6" and json.loads(fh.metadata()["config"])["d_model"] > 0
    train(TrainConfig(out=str(tmp_path / "six"), max_steps_per_epoch=6, **common), progress=False)
    end6 = load_file(str(tmp_path / "six" / "best.safetensors"))
    assert all(torch.equal(s6[k], end6[k]) for k in end6)
    assert not (tmp_path / "six" / "snapshots").exists()


def test_warmup_ramps_the_learning_rate_then_hands_back_to_the_schedule(tiny_data: Path, tmp_path: Path) -> None:
    from policy.train import warmup_factor

    assert [warmup_factor(k, 4) for k in (1, 2, 4, 9)] == [0.25, 0.5, 1.0, 1.0]
    assert warmup_factor(1, 0) == 1.0
    cfg = TrainConfig(data=str(tiny_data), out=str(tmp_path / "wu"), epochs=2, batch=16, lr=1e-3,
                      max_steps_per_epoch=20, val_batches=1, warmup_steps=40)
    train(cfg, progress=False)
    rows = [json.loads(x) for x in (tmp_path / "wu" / "log.jsonl").read_text().splitlines()]
    lr = {r["step"]: r["lr"] for r in rows if r["kind"] == "train"}
    assert lr[10] == pytest.approx(1e-3 * 10 / 40) and lr[20] == pytest.approx(1e-3 * 20 / 40)
    # epoch 2 runs at the cosine schedule's rate for it (T_max 2: lr/2) times the warm-up factor
    assert lr[30] == pytest.approx(0.5e-3 * 30 / 40) and lr[40] == pytest.approx(0.5e-3)


def test_per_step_cosine_anneals_a_one_epoch_run_and_resume_continues_it(tiny_data: Path, tmp_path: Path) -> None:
    import math

    from policy.train import cosine_factor

    assert cosine_factor(1, 40) == 1.0 and cosine_factor(21, 40) == pytest.approx(0.5)
    assert cosine_factor(40, 40) == pytest.approx(0.5 * (1 + math.cos(math.pi * 39 / 40)))
    common = {"data": str(tiny_data), "batch": 16, "lr": 1e-3, "max_steps_per_epoch": 20, "val_batches": 1,
              "lr_schedule": "step"}
    train(TrainConfig(out=str(tmp_path / "one"), epochs=1, **common), progress=False)
    rows = [json.loads(x) for x in (tmp_path / "one" / "log.jsonl").read_text().splitlines()]
    lr = {r["step"]: r["lr"] for r in rows if r["kind"] == "train"}
    # the "epoch" schedule would hold 1e-3 for the whole single epoch
    assert lr[10] == pytest.approx(1e-3 * cosine_factor(10, 20))
    assert lr[20] == pytest.approx(1e-3 * cosine_factor(20, 20))
    assert lr[20] < 0.01e-3
    # two epochs run in one go and as one epoch + --resume: the same rates and the same weights
    train(TrainConfig(out=str(tmp_path / "two"), epochs=2, **common), progress=False)
    two = [json.loads(x) for x in (tmp_path / "two" / "log.jsonl").read_text().splitlines()]
    lr2 = {r["step"]: r["lr"] for r in two if r["kind"] == "train"}
    assert lr2[30] == pytest.approx(1e-3 * cosine_factor(30, 40))
    import policy.train as train_mod

    class Stop(Exception):
        pass

    def stop_after_checkpoint(*_: object) -> None:
        raise Stop  # the first epoch's last.pt is written just before the loss-curve PNG

    rs = tmp_path / "rs"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(train_mod, "_save_png", stop_after_checkpoint)
        with pytest.raises(Stop):
            train(TrainConfig(out=str(rs), epochs=2, **common), progress=False)
    train(TrainConfig(out=str(rs), epochs=2, **common), resume=True, progress=False)
    resumed = [json.loads(x) for x in (rs / "log.jsonl").read_text().splitlines()]
    assert {r["step"]: r["lr"] for r in resumed if r["kind"] == "train"} == pytest.approx(lr2)
    a = torch.load(tmp_path / "two" / "last.pt", weights_only=False)["model"]
    b = torch.load(rs / "last.pt", weights_only=False)["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(ValueError, match="lr_schedule"):
        train(TrainConfig(out=str(tmp_path / "bad"), epochs=1, **{**common, "lr_schedule": "linear"}), progress=False)


def test_train_only_unknown_prefix_is_an_error(tiny_data: Path, tmp_path: Path) -> None:
    cfg = TrainConfig(data=str(tiny_data), out=str(tmp_path / "x"), epochs=1, max_steps_per_epoch=1,
                      train_only=("no_such_module",))
    with pytest.raises(ValueError, match="no parameters under"):
        train(cfg, progress=False)


def test_distillation_control_loss_is_zero_against_itself_and_positive_against_another(tiny_data: Path) -> None:
    ds = load_split(tiny_data, "train")
    batch = batch_tensors(ds, np.arange(16), np.random.default_rng(0))
    torch.manual_seed(0)
    student = build_model("bev_small").eval()
    torch.manual_seed(1)
    other = build_model("bev_small").eval()
    with torch.no_grad():
        own = student(batch)["control"]
        assert float(losses(student, batch, teacher_control=own)["control"]) == pytest.approx(0.0, abs=1e-5)
        assert float(losses(student, batch, teacher_control=other(batch)["control"])["control"]) > 0.01
        # the segmentation term is the same as without a teacher
        assert float(losses(student, batch, teacher_control=own)["seg"]) == pytest.approx(
            float(losses(student, batch)["seg"]))


def test_training_with_a_teacher_runs_and_keeps_the_control_near_it(tiny_data: Path, tmp_path: Path) -> None:
    from safetensors.torch import load_file, save_file

    torch.manual_seed(2)
    init = build_model("bev_small")
    path = tmp_path / "teacher.safetensors"
    save_file({k: v.contiguous() for k, v in init.state_dict().items()}, str(path))
    first = {}
    for name, teacher in (("lwf", str(path)), ("ce", None)):
        cfg = TrainConfig(data=str(tiny_data), out=str(tmp_path / name), epochs=1, batch=16, lr=1e-3,
                          max_steps_per_epoch=10, val_batches=1, init=str(path), distill_from=teacher)
        train(cfg, progress=False)
        log = [json.loads(line) for line in (tmp_path / name / "log.jsonl").read_text().splitlines()]
        first[name] = next(r for r in log if r["kind"] == "train")["control"]
    # it starts at the teacher: the KL (only dropout and 10 steps apart) is a small fraction of the
    # expert-token CE of the same untrained weights
    assert first["lwf"] < 0.1 * first["ce"], first
    after = load_file(str(tmp_path / "lwf" / "best.safetensors"))
    assert any(not torch.equal(after[k], init.state_dict()[k]) for k in after)


def _episodes(ids: list[int]):
    from policy.data import Dataset

    n = len(ids)
    z = np.zeros
    return Dataset(raster=z((n, 2, 1, 1), np.uint8), label=z((n, 1, 1), np.uint8), ego_motion=z((n, 3), np.float32),
                   target_point=z((n, 3), np.float32), gt_control=z((n, 15), np.int64),
                   future=z((n, 4, 4), np.float32), episode=np.asarray(ids, np.int64))


def test_epoch_indices_repeat_the_dagger_shards_and_the_standing_starts() -> None:
    from policy.data import DAGGER_EPISODE_BASE
    from policy.train import _epoch_indices

    ds = _episodes([1, 1, 1, 2, 2, DAGGER_EPISODE_BASE, DAGGER_EPISODE_BASE, DAGGER_EPISODE_BASE + 1])
    base = _epoch_indices(ds, TrainConfig())
    assert base.tolist() == list(range(8))
    dag = np.bincount(_epoch_indices(ds, TrainConfig(dagger_repeat=2)), minlength=8)
    assert dag.tolist() == [1, 1, 1, 1, 1, 3, 3, 3]  # the policy's own states three times
    start = np.bincount(_epoch_indices(ds, TrainConfig(start_repeat=1, start_samples=1)), minlength=8)
    assert start.tolist() == [2, 1, 1, 2, 1, 2, 1, 2]  # each episode's first sample twice
    both = np.bincount(_epoch_indices(ds, TrainConfig(dagger_repeat=1, start_repeat=1, start_samples=1)),
                       minlength=8)
    assert both.tolist() == [2, 1, 1, 2, 1, 3, 2, 3]


def test_experts_by_name() -> None:
    from policy.data import EXPERTS, PRE_ARC_FALLBACK_DEG, make_expert
    from sim.expert import ExpertPolicy
    from sim.staged_expert import StagedExpert

    assert EXPERTS == ("staged", "perceivable", "perceivable-pre", "plan")
    pre, perc = make_expert("perceivable-pre"), make_expert("perceivable")
    assert isinstance(pre, StagedExpert) and pre.staged.fallback_pre_arc_deg == PRE_ARC_FALLBACK_DEG
    assert perc.staged.fallback_pre_arc_deg == ()  # the shipped weights' labeller is unchanged
    assert pre.cfg.go_at_cusp and pre.cfg.wrong_way_throttle
    assert type(make_expert("plan")) is ExpertPolicy
    with pytest.raises(ValueError, match="perceivable-pre"):
        make_expert("nope")


def test_lane_windows_one_sample_per_decision_with_three_after_it() -> None:
    # two ticks' records: lanes 0 and 1 decide at ticks 0-5, lane 2 only at ticks 0-2 (too short)
    recs = [{"lane": np.array([0, 1, 2]) if t < 3 else np.array([0, 1]),
             "x": np.arange(3.0) + 10 * t, "y": -np.arange(3.0) - t, "yaw": np.full(3, float(t)),
             "ego_motion": np.full((3, 3), t, np.float32), "target_point": np.full((3, 3), -t, np.float32)}
            for t in range(6)]
    by_lane: dict = {}
    for r in recs:
        for j, lane in enumerate(r["lane"]):
            by_lane.setdefault(int(lane), []).append((j, r))
    seen = []

    def labels(lane, rows):
        seen.append(lane)
        return {"future": np.arange(len(rows), dtype=np.float32)[:, None] + 100 * lane}

    out = lane_windows({k: by_lane[k] for k in (1, 2, 0)}, labels)  # sorted by lane, whatever the order
    assert seen == [0, 1]  # lane 2 has 3 < FUTURE_FRAMES decisions: no labels asked, no samples
    assert out["lane"].tolist() == [0, 0, 0, 1, 1, 1]  # 6 decisions - 3 = 3 samples per lane
    assert out["x"].tolist() == [0.0, 10.0, 20.0, 1.0, 11.0, 21.0]
    assert out["x"].dtype == np.float64 and out["ego_motion"].dtype == np.float32
    assert out["target_point"][:, 0].tolist() == [0, -1, -2, 0, -1, -2]
    assert out["future"].shape == (6, 4, 1)
    assert out["future"][4, :, 0].tolist() == [101, 102, 103, 104]  # lane 1's window from its decision 1
    assert lane_windows({2: by_lane[2]}, labels) == {}
