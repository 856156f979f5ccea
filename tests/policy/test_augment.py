"""policy.augment.mirror_batch: a sample reflected across the ego car's axis."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from policy.augment import STEER_MIRROR, mirror_batch  # noqa: E402
from policy.tokenizer import BOS, EOS, PAD, detokenize, target_sequence  # noqa: E402


def _batch(b: int, seed: int) -> dict[str, torch.Tensor]:
    rng = np.random.default_rng(seed)
    thr = rng.uniform(0, 0.5, (b, 4)) * (rng.random((b, 4)) < 0.5)
    brk = np.where(thr > 0, 0.0, rng.uniform(0, 1, (b, 4)))
    steer = rng.uniform(-1, 1, (b, 4))
    rev = (rng.random((b, 4)) < 0.3).astype(float)
    return {"raster": torch.from_numpy((rng.random((b, 2, 64, 64)) < 0.2).astype(np.float32)),
            "label": torch.from_numpy(rng.integers(0, 3, (b, 64, 64))),
            "target_point": torch.from_numpy(rng.normal(0, 4, (b, 3)).astype(np.float32)),
            "ego_motion": torch.from_numpy(rng.normal(0, 1, (b, 1, 3)).astype(np.float32)),
            "target_noise": torch.from_numpy(rng.integers(-4, 5, (b, 2))),
            "gt_control": torch.from_numpy(target_sequence(thr, brk, steer, rev)),
            "future": torch.from_numpy(np.stack([thr, brk, steer, rev], axis=-1).astype(np.float32))}


def test_mirrored_samples_are_reflected_and_the_others_untouched() -> None:
    b = _batch(6, 0)
    which = torch.tensor([True, False, True, False, False, True])
    m = mirror_batch(b, which)
    for i in range(6):
        if not which[i]:
            for k in b:
                assert torch.equal(m[k][i], b[k][i]), k
            continue
        assert torch.equal(m["raster"][i], b["raster"][i].flip(-1))
        assert torch.equal(m["label"][i], b["label"][i].flip(-1))
        assert m["target_point"][i, 0] == b["target_point"][i, 0]
        assert m["target_point"][i, 1] == -b["target_point"][i, 1]
        assert m["target_point"][i, 2] == b["target_point"][i, 2]
        assert m["ego_motion"][i, 0, 2] == -b["ego_motion"][i, 0, 2]
        assert torch.equal(m["ego_motion"][i, 0, :2], b["ego_motion"][i, 0, :2])
        assert m["target_noise"][i, 1] == -b["target_noise"][i, 1]
        # steer decodes to its negative (to float rounding); acceleration and reverse tokens, BOS/EOS/PAD kept
        frames, mframes = b["gt_control"][i, 1:13].reshape(4, 3).numpy(), m["gt_control"][i, 1:13].reshape(4, 3).numpy()
        np.testing.assert_allclose(detokenize(mframes)["steer"], -detokenize(frames)["steer"], rtol=0, atol=1e-12)
        assert np.array_equal(mframes[:, [0, 2]], frames[:, [0, 2]])
        assert m["gt_control"][i, 0] == BOS and m["gt_control"][i, 13] == EOS and m["gt_control"][i, 14] == PAD
        assert torch.equal(m["future"][i, :, 2], -b["future"][i, :, 2])
    assert not torch.equal(m["raster"], b["raster"])  # the input batch itself is not modified ...
    assert torch.equal(b["raster"], _batch(6, 0)["raster"])  # ... it is copied


def test_mirroring_twice_is_the_identity_and_none_mirrored_returns_the_batch() -> None:
    b = _batch(5, 1)
    every = torch.ones(5, dtype=torch.bool)
    twice = mirror_batch(mirror_batch(b, every), every)
    for k in b:
        assert torch.equal(twice[k], b[k]), k
    assert mirror_batch(b, torch.zeros(5, dtype=torch.bool)) is b
    assert STEER_MIRROR == 200  # token 100 (steer 0) is its own mirror
