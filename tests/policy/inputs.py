"""Random ``bev_small`` model inputs shared by the inference tests."""

from __future__ import annotations

import torch


def raster_batch(b: int, seed: int) -> dict[str, torch.Tensor]:
    """A batch of ``b`` random raster-model inputs (obstacle raster, target point, ego motion,
    target noise), reproducible from ``seed``."""
    g = torch.Generator().manual_seed(seed)
    return {"raster": (torch.rand(b, 2, 64, 64, generator=g) < 0.2).float(),
            "target_point": torch.randn(b, 3, generator=g) * 4,
            "ego_motion": torch.randn(b, 1, 3, generator=g) * torch.tensor([5.0, 1.0, 1.0]),
            "target_noise": torch.randint(-4, 5, (b, 2), generator=g)}
