"""Mirror augmentation: a training sample reflected across the ego car's longitudinal axis.

The kinematic bicycle model, the judge and the lot's rules are symmetric under the reflection
y -> -y of the ego frame, so a demonstration mirrored is a demonstration of the mirrored lot: the
obstacle and marking raster and the segmentation label flip along their ego-y axis (the last one;
the ego grid's pixel centres are symmetric about y = 0, ``policy.bev_input.WorldRaster.sample``,
so the flip is exact), the target point and its integer noise change the sign of y, the lateral
acceleration of the ego motion changes sign (``bev_small`` zeroes it: imu off), and every steer
token ``s`` becomes ``200 - s`` (``detokenize`` gives ``s / 100 - 1``, so the mirrored token
decodes to the negated steer, to float rounding; acceleration and reverse tokens are unchanged).
BOS, EOS and PAD stay. The target channel is recomputed by the model from the mirrored point, as
it would be in the mirrored lot. Not in the reference recipe (``TrainConfig.mirror_p``, default 0:
off).
"""

from __future__ import annotations

import torch

from policy.tokenizer import BOS, FRAME_TOKENS, FUTURE_FRAMES

__all__ = ["STEER_MIRROR", "mirror_batch"]

STEER_MIRROR = 200  # steer token s -> STEER_MIRROR - s (steer s / 100 - 1 -> its negative)


def mirror_batch(batch: dict[str, torch.Tensor], which: torch.Tensor) -> dict[str, torch.Tensor]:
    """A copy of ``batch`` (``policy.train.batch_tensors``) with the samples where ``which`` (B,)
    bool is true mirrored; the others unchanged. Mirroring twice is the identity."""
    if not bool(which.any()):
        return batch
    out = dict(batch)
    m = which  # (B,) bool

    def flip_last(t: torch.Tensor) -> torch.Tensor:
        t = t.clone()
        t[m] = t[m].flip(-1)
        return t

    out["raster"] = flip_last(batch["raster"])
    out["label"] = flip_last(batch["label"])
    tp = batch["target_point"].clone()
    tp[m, 1] = -tp[m, 1]
    out["target_point"] = tp
    em = batch["ego_motion"].clone()  # (B, 1, 3): speed [km/h], longitudinal, lateral acceleration
    em[m, ..., 2] = -em[m, ..., 2]
    out["ego_motion"] = em
    if "target_noise" in batch:
        nz = batch["target_noise"].clone()
        nz[m, 1] = -nz[m, 1]
        out["target_noise"] = nz
    gt = batch["gt_control"].clone()  # (B, 15): BOS, (a, s, r) x 4, EOS, PAD
    steer = torch.arange(2, 1 + FRAME_TOKENS * FUTURE_FRAMES, FRAME_TOKENS)  # positions 2, 5, 8, 11
    assert bool((gt[:, 0] == BOS).all()), "gt_control must start with BOS"
    rows = m.nonzero()[:, 0]
    gt[rows[:, None], steer[None, :]] = STEER_MIRROR - gt[rows[:, None], steer[None, :]]
    out["gt_control"] = gt
    if "future" in batch:  # (B, 4, 4): throttle, brake, steer, reverse of the 4 frames
        fu = batch["future"].clone()
        fu[m, :, 2] = -fu[m, :, 2]
        out["future"] = fu
    return out
