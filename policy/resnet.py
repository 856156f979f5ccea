"""A torchvision-``resnet18``-compatible BEV encoder, written by hand (torchvision is not a dependency).

Reference: ``e2e_parking_reference.md`` section 7.3 (``bev_encoder``: torchvision
``resnet18(pretrained=False, zero_init_residual=True)`` with ``conv1`` replaced by a 65 -> 64 channel
7x7 conv; ``layer4`` is kept in the state dict but never called) and section 7.4 step 7 (bilinear resize
to 256 x 256, conv1, BN, ReLU, maxpool, layer1..layer3).

Submodule names (``conv1``, ``bn1``, ``layerN.M.conv1/bn1/conv2/bn2/downsample.0/downsample.1``) are
torchvision's, so the original checkpoint's ``bev_encoder.*`` keys load into :class:`ResNetBevEncoder`.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["BasicBlock", "ResNetBevEncoder"]

RESNET18_BLOCKS_PER_LAYER = 2


class BasicBlock(nn.Module):
    """torchvision's ``BasicBlock`` (expansion 1): two 3x3 convs with BN and a residual connection."""

    def __init__(self, in_channels: int, out_channels: int, stride: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, out_channels, 3, stride=stride, padding=1, bias=False)
        self.bn1 = nn.BatchNorm2d(out_channels)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(out_channels, out_channels, 3, stride=1, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(out_channels)
        self.downsample: nn.Sequential | None = None
        if stride != 1 or in_channels != out_channels:
            self.downsample = nn.Sequential(
                nn.Conv2d(in_channels, out_channels, 1, stride=stride, bias=False),
                nn.BatchNorm2d(out_channels),
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


def _make_layer(in_channels: int, out_channels: int, stride: int) -> nn.Sequential:
    """One resnet18 stage: two BasicBlocks, the first one strided (torchvision ``_make_layer``)."""
    blocks = [BasicBlock(in_channels, out_channels, stride)]
    blocks += [BasicBlock(out_channels, out_channels) for _ in range(RESNET18_BLOCKS_PER_LAYER - 1)]
    return nn.Sequential(*blocks)


class ResNetBevEncoder(nn.Module):
    """The E2E Parking ``bev_encoder`` (reference 7.3, forward 7.4 step 7).

    Args:
        in_channels: input channels of ``conv1`` (65 = 64 BEV feature channels + the target channel).
        widths: output channels of ``conv1``/layer1, layer2, layer3 and (if present) layer4.
        include_layer4: build ``layer4`` (present in the original state dict, never called).
        resize_to: side of the bilinear resize applied first (``align_corners=False``); ``None`` skips it.

    ``forward`` returns the layer3 map, shape ``(B, widths[2], S/16, S/16)`` with ``S`` the (resized)
    input side; the caller flattens it into tokens.
    """

    def __init__(
        self,
        in_channels: int = 65,
        widths: tuple[int, ...] = (64, 128, 256, 512),
        include_layer4: bool = True,
        resize_to: int | None = 256,
    ) -> None:
        super().__init__()
        needed = 4 if include_layer4 else 3
        if len(widths) < needed:
            raise ValueError(f"widths needs {needed} entries (include_layer4={include_layer4}), got {widths}")
        self.resize_to = resize_to
        self.conv1 = nn.Conv2d(in_channels, widths[0], kernel_size=7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(widths[0])
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(kernel_size=3, stride=2, padding=1)
        self.layer1 = _make_layer(widths[0], widths[0], stride=1)
        self.layer2 = _make_layer(widths[0], widths[1], stride=2)
        self.layer3 = _make_layer(widths[1], widths[2], stride=2)
        self.layer4: nn.Sequential | None = _make_layer(widths[2], widths[3], stride=2) if include_layer4 else None
        self._init_like_torchvision()

    def _init_like_torchvision(self) -> None:
        """torchvision's resnet init: Kaiming-normal (fan_out) convs, BN (1, 0), ``bn2.weight`` zeroed.

        ``conv1`` keeps PyTorch's default Conv2d init, because the original replaces torchvision's conv1
        with a freshly constructed Conv2d after the trunk is built (reference 7.3).
        """
        for name, module in self.named_modules():
            if isinstance(module, nn.Conv2d) and name != "conv1":
                nn.init.kaiming_normal_(module.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(module, nn.BatchNorm2d):
                nn.init.ones_(module.weight)
                nn.init.zeros_(module.bias)
        for module in self.modules():
            if isinstance(module, BasicBlock):
                nn.init.zeros_(module.bn2.weight)  # zero_init_residual=True

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.resize_to is not None:
            x = F.interpolate(x, size=(self.resize_to, self.resize_to), mode="bilinear", align_corners=False)
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer1(x)
        x = self.layer2(x)
        return self.layer3(x)  # layer4 is never called (reference 7.4 step 7)
