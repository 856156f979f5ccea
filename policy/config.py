"""The two model configurations: the released ``e2e_parking`` and the trainable ``bev_small``.

``e2e_parking`` is reference 7.1/7.3 verbatim (cameras -> LSS BEV 64 x 200 x 200 -> ResNet18
to 256 x 16 x 16 -> 256 tokens of width 258 -> 4 + 4 Transformer layers). ``bev_small`` keeps
every interface and the arithmetic of the target channel, the fusion, the tokens and the
decoding, but reads the simulator's obstacle raster instead of cameras and is sized to train on
two CPU cores (docs/policy.md gives the measurements behind the choice).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

__all__ = ["CONFIGS", "LR_SCHEDULES", "ModelConfig"]


#: pss-policy train --lr-schedule (policy.train.TrainConfig.lr_schedule); here, not in policy.train,
#: so the CLI takes its choices from it without importing torch
LR_SCHEDULES = ("epoch", "step")


@dataclass(frozen=True)
class ModelConfig:
    name: str
    input: str  # "cameras" (LSS from 4 RGB cameras) or "raster" (the simulator's BEV)
    bev_channels: int  # BEV feature channels before the target channel (64 LSS / 2 raster)
    bev_size_px: int  # BEV grid side (200 at 0.1 m/px; 100 at 0.2 m/px), covering +-10 m
    bev_res_m: float  # metres per BEV pixel
    encoder_resize_px: int  # the BEV encoder first resizes to this side (reference: 256)
    encoder_widths: tuple[int, ...]  # ResNet stage widths (the third is the token width)
    encoder_layer4: bool  # the released model holds an unused layer4
    tokens_side: int  # encoder output side: tokens = side^2 (16 -> 256)
    d_model: int  # = encoder_widths[2] + 2 (two copies of the motion scalar per token)
    heads: int
    encoder_layers: int
    decoder_layers: int
    ff_dim: int
    dropout: float  # inside the Transformer layers (PyTorch default 0.1, reference 7.3)
    embed_dropout: float  # after adding pos_embed (reference 7.4: 0.05)
    motion_hidden: tuple[int, int]  # motion MLP 3 -> h0 -> h1 -> tokens
    seg_hidden: int  # segmentation head width (64)
    seg_classes: int = 3
    seg_weights: tuple[float, float, float] = (1.0, 2.0, 2.0)
    target_block_m: float = 0.8  # the 8 x 8 block at 0.1 m/px
    target_noise_px_m: float = 0.1  # the integer noise counts reference pixels of 0.1 m
    tgt_len: int = 14  # decoder positions: BOS + 12 controls + EOS
    # ego_motion = [speed km/h, IMU accel x, IMU accel y] (reference 7.4). imu=False zeroes the two
    # accelerations inside the model: the lateral one is v^2 * curvature, i.e. the steering the car
    # already has, and a cloned policy that reads it keeps its current steering instead of
    # counter-steering where the expert does (causal confusion; docs/policy.md). Same weights,
    # same state_dict; checkpoints without the field load as imu=True.
    imu: bool = True

    @property
    def tokens(self) -> int:
        return self.tokens_side * self.tokens_side

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


CONFIGS: dict[str, ModelConfig] = {
    "e2e_parking": ModelConfig(
        name="e2e_parking", input="cameras", bev_channels=64, bev_size_px=200, bev_res_m=0.1,
        encoder_resize_px=256, encoder_widths=(64, 128, 256, 512), encoder_layer4=True,
        tokens_side=16, d_model=258, heads=6, encoder_layers=4, decoder_layers=4, ff_dim=2048,
        dropout=0.1, embed_dropout=0.05, motion_hidden=(64, 128), seg_hidden=64),
    "bev_small": ModelConfig(
        name="bev_small", input="raster", bev_channels=2, bev_size_px=64, bev_res_m=0.3125,
        encoder_resize_px=128, encoder_widths=(8, 16, 62), encoder_layer4=False,
        tokens_side=8, d_model=64, heads=4, encoder_layers=2, decoder_layers=2, ff_dim=256,
        dropout=0.1, embed_dropout=0.05, motion_hidden=(32, 64), seg_hidden=8, imu=False),
}
