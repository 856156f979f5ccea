"""The target channel and the closed-loop target tracking (reference 7.4 steps 6 and 12).

Target channel (``add_target_bev``): pixel ``i = int(c + x/res)``, ``j = int(c + y/res)`` with
``c`` the grid centre; integer noise ``int(U[0,1) * 10 - 5)`` (values -4..4, 0 twice as likely)
per coordinate, counted in reference pixels of 0.1 m; an 8 x 8 block (0.8 m) of ones at rows
``i-4..i+3`` and columns ``j-4..j+3``. At 0.2 m/px the block is 4 x 4 and a noise count n moves
the point by ``0.1 n`` metres before the truncation. Where the block leaves the grid, the part
inside is drawn (the released tensor slicing would wrap or drop it; the difference only matters
more than 10 m from the target).

Tracking (``track_target``): argmax of the predicted segmentation, flip the ego-x axis so row 0
is +10 m ahead, mean row and column of the class-2 pixels each truncated with ``int``, then
``x = -(r - c) res`` and ``y = (col - c) res``. The point replaces the ground-truth target at the
*next* decision; where nothing is predicted the previous point is kept.
"""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["draw_target_noise", "target_channel", "track_target"]


def draw_target_noise(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 2) int64: ``int(U[0,1) * 10 - 5)`` per coordinate (truncation toward zero)."""
    return np.trunc(rng.random((n, 2)) * 10.0 - 5.0).astype(np.int64)


def target_pixel(target_xy: torch.Tensor, noise: torch.Tensor | None, size_px: int, res_m: float,
                 noise_unit_m: float = 0.1) -> tuple[torch.Tensor, torch.Tensor]:
    """Integer pixel (i, j) of the target point(s) (B, 2) in metres, ego frame."""
    c = size_px // 2
    x = target_xy[:, 0].double()
    y = target_xy[:, 1].double()
    if noise is not None:
        x = x + noise[:, 0].double() * noise_unit_m
        y = y + noise[:, 1].double() * noise_unit_m
    return torch.trunc(c + x / res_m).long(), torch.trunc(c + y / res_m).long()


def target_channel(target_xy: torch.Tensor, noise: torch.Tensor | None, size_px: int, res_m: float,
                   block_m: float = 0.8, noise_unit_m: float = 0.1) -> torch.Tensor:
    """(B, 1, size, size) float channel: ones on the block around the (noisy) target pixel."""
    i, j = target_pixel(target_xy, noise, size_px, res_m, noise_unit_m)
    half = round(block_m / res_m / 2)
    idx = torch.arange(size_px, device=target_xy.device)
    rows = (idx[None, :] >= (i - half)[:, None]) & (idx[None, :] < (i + half)[:, None])
    cols = (idx[None, :] >= (j - half)[:, None]) & (idx[None, :] < (j + half)[:, None])
    return (rows[:, :, None] & cols[:, None, :]).to(torch.float32)[:, None]


def track_target(seg_logits: torch.Tensor, previous_xy: np.ndarray, res_m: float,
                 target_class: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """New tracked target points (B, 2) from segmentation logits (B, C, H, W), and (B,) found.

    Lanes without a single target pixel keep ``previous_xy``.
    """
    cls = seg_logits.argmax(dim=1).flip(dims=(1,))  # row 0 = +10 m ahead
    mask = cls == target_class
    _b, h, w = mask.shape
    count = mask.sum(dim=(1, 2))
    rows = torch.arange(h, dtype=torch.float64)[None, :, None]
    cols = torch.arange(w, dtype=torch.float64)[None, None, :]
    m = mask.double()
    safe = count.clamp(min=1).double()
    r = torch.trunc((m * rows).sum(dim=(1, 2)) / safe)
    c = torch.trunc((m * cols).sum(dim=(1, 2)) / safe)
    x = -(r - h // 2) * res_m
    y = (c - w // 2) * res_m
    found = (count > 0).numpy()
    new = np.stack([x.numpy(), y.numpy()], axis=1)
    return np.where(found[:, None], new, previous_xy), found
