"""An ensemble of raster ``ParkingModel`` members that decodes one shared token sequence.

``EnsemblePredictor(models).predict(data)`` is ``FastPredictor.predict`` for several members with
the same configuration: every member encodes the same input, and at each of the three decoded
positions the token is the argmax of the members' *mean probability* (each member's softmax,
averaged), fed back to every member; the segmentation returned is the log of the members' mean
class probabilities, so the target tracking's argmax reads the averaged mask. With one member it
is that member's ``FastPredictor`` (same tokens; the segmentation a log-softmax of its logits,
which has the same argmax).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from policy.inference import FastPredictor, greedy_decode
from policy.model import ParkingModel
from policy.tokenizer import FRAME_TOKENS

__all__ = ["EnsemblePredictor"]


class EnsemblePredictor(nn.Module):
    """Greedy decoding of the members' mean token distribution (eval mode, raster members)."""

    def __init__(self, models: Sequence[ParkingModel]) -> None:
        super().__init__()
        if not models:
            raise ValueError("an ensemble needs at least one member")
        cfg = models[0].cfg
        for m in models[1:]:
            if m.cfg != cfg:
                raise ValueError("ensemble members must share one model configuration")
        self.cfg = cfg
        self.members: list[FastPredictor] = [FastPredictor(m) for m in models]
        self.member_modules = nn.ModuleList(self.members)  # registered, for .eval() and .parameters()

    @torch.no_grad()
    def predict(self, data: dict[str, torch.Tensor], steps: int = FRAME_TOKENS
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Tokens (B, 1 + steps) = [BOS, a, s, r] and segmentation log-probabilities (B, C, H, W)."""
        fuses = [m.encode(data) for m in self.members]
        seq = greedy_decode([m.decoder.steps(f, steps) for m, f in zip(self.members, fuses, strict=True)],
                            fuses[0].shape[0], steps)
        seg = torch.stack([m.segmentation(f).softmax(dim=1) for m, f in zip(self.members, fuses, strict=True)])
        return seq, seg.mean(dim=0).clamp_min(1e-30).log()
