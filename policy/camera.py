"""The camera half of the E2E Parking model: EfficientNet-B4 encoder, depth/feature heads, Lift-Splat BEV.

Reference: ``e2e_parking_reference.md``

* 5.3 -- the four cameras (400 x 300 px, FOV 100 deg), their mounts and ``veh2cam = C @ inv(cam2veh)``;
* 7.1 -- BEV bounds, depth bins, ``final_dim``, ``bev_down_sample``;
* 7.3 -- module tree and state-dict keys of ``bev_model`` (``bev_res``, ``bev_start_pos``, ``bev_dim``,
  ``frustum`` and ``cam_encoder.{backbone, depth_layer_1, depth_layer_2, feature_layer_1, feature_layer_2}``);
* 7.4 steps 2-5 -- image preprocessing, LSS geometry, lift (depth softmax outer product), sum-pool splat.

:class:`BevModel` holds exactly the checkpoint's ``bev_model.*`` keys (prefix removed), so the original
weights load strictly. The backbone comes from ``efficientnet_pytorch`` 0.7.1 (``from_name``, never
``from_pretrained``), which reproduces the B4 static "same" paddings precomputed for 380 px inputs.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
import torch
import torch.nn.functional as F
from efficientnet_pytorch import EfficientNet
from torch import nn

__all__ = [
    "ASPP",
    "BEV_X_BOUND",
    "BEV_Y_BOUND",
    "BEV_Z_BOUND",
    "CAMERA_MOUNTS",
    "CAMERA_NAMES",
    "DEPTH_BOUND",
    "ASPPConv",
    "ASPPPooling",
    "BevModel",
    "CamEncoder",
    "DeepLabHead",
    "UpsamplingConcat",
    "bev_parameters",
    "carla_transform_matrix",
    "create_frustum",
    "default_extrinsics",
    "default_intrinsics",
    "preprocess_images",
    "project_to_ego",
    "veh2cam_matrix",
]

# --- configuration (reference 7.1) ------------------------------------------------------------------
BEV_X_BOUND: Final = (-10.0, 10.0, 0.1)  # (start, end, resolution), metres, ego x (forward)
BEV_Y_BOUND: Final = (-10.0, 10.0, 0.1)  # ego y (right)
BEV_Z_BOUND: Final = (-10.0, 10.0, 20.0)  # ego z (up): one 20 m cell
DEPTH_BOUND: Final = (0.5, 12.5, 0.25)  # arange -> 48 bins 0.5 .. 12.25
FINAL_DIM: Final = (256, 256)  # network input (h, w)
BEV_DOWN_SAMPLE: Final = 8  # image feature stride -> 32 x 32
FEATURE_CHANNELS: Final = 64  # bev_encoder_in_channel
BACKBONE: Final = "efficientnet-b4"
B4_KEPT_BLOCKS: Final = 22  # blocks 0..21 are kept, 22..31 deleted
B4_REDUCTION_3_BLOCK: Final = 9  # last block at stride 8 (56 ch)
B4_REDUCTION_4_CHANNELS: Final = 160  # block-21 output (stride 16)
B4_REDUCTION_3_CHANNELS: Final = 56
DEEPLAB_HIDDEN: Final = 64
ASPP_RATES: Final = (12, 24, 36)

# --- cameras (reference 5.3, 7.4 step 2) -------------------------------------------------------------
CAMERA_NAMES: Final = ("front", "left", "right", "rear")
# mount pose relative to the ego origin: x, y, z (m), roll, pitch, yaw (deg); CARLA axes
CAMERA_MOUNTS: Final[dict[str, tuple[float, float, float, float, float, float]]] = {
    "front": (1.5, 0.0, 1.5, 0.0, 0.0, 0.0),
    "left": (0.0, -0.8, 1.5, 0.0, -40.0, -90.0),
    "right": (0.0, 0.8, 1.5, 0.0, -40.0, 90.0),
    "rear": (-2.2, 0.0, 1.5, 0.0, -30.0, 180.0),
}
RAW_WIDTH: Final = 400
RAW_HEIGHT: Final = 300
FOV_DEG: Final = 100.0
IMAGE_CROP: Final = 256
CROP_TOP: Final = RAW_HEIGHT // 2 - IMAGE_CROP // 2  # 22
CROP_LEFT: Final = RAW_WIDTH // 2 - IMAGE_CROP // 2  # 72
IMAGENET_MEAN: Final = (0.485, 0.456, 0.406)
IMAGENET_STD: Final = (0.229, 0.224, 0.225)
# CARLA camera axes (x fwd, y right, z up) -> optical axes (x right, y down, z fwd)
CARLA_TO_OPTICAL: Final = np.array([[0, 1, 0, 0], [0, 0, -1, 0], [1, 0, 0, 0], [0, 0, 0, 1]], dtype=np.float64)


# --- geometry helpers ----------------------------------------------------------------------------------
def bev_parameters() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(bev_res, bev_start_pos, bev_dim)`` = ([0.1, 0.1, 20], [-9.95, -9.95, 0], [200, 200, 1]) (7.3).

    float32, float32, int64, computed as the original ``calculate_birds_eye_view_parameters``: start is
    bound start + res/2, dim is ``(end - start) / res`` cast to int64.
    """
    bounds = (BEV_X_BOUND, BEV_Y_BOUND, BEV_Z_BOUND)
    res = torch.tensor([b[2] for b in bounds], dtype=torch.float32)
    start = torch.tensor([b[0] + b[2] / 2.0 for b in bounds], dtype=torch.float32)
    dim = torch.tensor([(b[1] - b[0]) / b[2] for b in bounds], dtype=torch.long)
    return res, start, dim


def create_frustum() -> torch.Tensor:
    """The (48, 32, 32, 3) frustum of (u, v, d) (7.3): u, v = linspace(0, 255, 32), d = arange(0.5, 12.5, 0.25).

    Axis 1 is the image row (v), axis 2 the column (u).
    """
    h, w = FINAL_DIM
    fh, fw = h // BEV_DOWN_SAMPLE, w // BEV_DOWN_SAMPLE
    depth = torch.arange(*DEPTH_BOUND, dtype=torch.float32)
    n_depth = depth.shape[0]
    d_grid = depth.view(-1, 1, 1).expand(n_depth, fh, fw)
    u_grid = torch.linspace(0, w - 1, fw, dtype=torch.float32).view(1, 1, fw).expand(n_depth, fh, fw)
    v_grid = torch.linspace(0, h - 1, fh, dtype=torch.float32).view(1, fh, 1).expand(n_depth, fh, fw)
    return torch.stack((u_grid, v_grid, d_grid), dim=-1)


def carla_transform_matrix(x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> np.ndarray:
    """4x4 matrix of a ``carla.Transform`` (``Transform::GetMatrix``; angles in degrees, left-handed axes)."""
    cr, sr = math.cos(math.radians(roll)), math.sin(math.radians(roll))
    cp, sp = math.cos(math.radians(pitch)), math.sin(math.radians(pitch))
    cy, sy = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    return np.array(
        [
            [cp * cy, cy * sp * sr - sy * cr, -cy * sp * cr - sy * sr, x],
            [cp * sy, sy * sp * sr + cy * cr, -sy * sp * cr + cy * sr, y],
            [sp, -cp * sr, cp * cr, z],
            [0.0, 0.0, 0.0, 1.0],
        ],
        dtype=np.float64,
    )


def veh2cam_matrix(camera: str) -> np.ndarray:
    """``veh2cam = C @ inverse(cam2veh)`` of one camera (reference 5.3), float64 (4, 4)."""
    cam2veh = carla_transform_matrix(*CAMERA_MOUNTS[camera])
    rot, trans = cam2veh[:3, :3], cam2veh[:3, 3]
    inverse = np.eye(4)
    inverse[:3, :3] = rot.T
    inverse[:3, 3] = -rot.T @ trans
    return CARLA_TO_OPTICAL @ inverse


def default_intrinsics() -> torch.Tensor:
    """Post-crop pinhole intrinsics of the 4 cameras, (4, 3, 3) float32: f = 400 / (2 tan 50 deg) = 167.82,
    cx = 200 - 72 = 128, cy = 150 - 22 = 128 (reference 5.3, 7.4 step 2)."""
    f = RAW_WIDTH / (2.0 * math.tan(math.radians(FOV_DEG / 2.0)))
    k = torch.tensor(
        [[f, 0.0, RAW_WIDTH / 2.0 - CROP_LEFT], [0.0, f, RAW_HEIGHT / 2.0 - CROP_TOP], [0.0, 0.0, 1.0]],
        dtype=torch.float32,
    )
    return k.unsqueeze(0).repeat(len(CAMERA_NAMES), 1, 1)


def default_extrinsics() -> torch.Tensor:
    """veh->cam extrinsics of the 4 cameras in the order front, left, right, rear, (4, 4, 4) float32 (5.3)."""
    return torch.from_numpy(np.stack([veh2cam_matrix(name) for name in CAMERA_NAMES])).float()


def preprocess_images(rgb_uint8: np.ndarray) -> torch.Tensor:
    """(B, 4, 300, 400, 3) uint8 RGB -> (B, 4, 3, 256, 256) float32 network input (reference 7.4 step 2).

    Centre crop rows 22..277 and columns 72..327 without resizing, scale to [0, 1] (``ToTensor``), then
    ImageNet normalisation.
    """
    if rgb_uint8.dtype != np.uint8:
        raise ValueError(f"expected uint8 RGB images, got dtype {rgb_uint8.dtype}")
    expected = (len(CAMERA_NAMES), RAW_HEIGHT, RAW_WIDTH, 3)
    if rgb_uint8.ndim != 5 or rgb_uint8.shape[1:] != expected:
        raise ValueError(f"expected shape (B, 4, {RAW_HEIGHT}, {RAW_WIDTH}, 3), got {rgb_uint8.shape}")
    crop = rgb_uint8[:, :, CROP_TOP : CROP_TOP + IMAGE_CROP, CROP_LEFT : CROP_LEFT + IMAGE_CROP]
    x = torch.from_numpy(np.ascontiguousarray(crop)).permute(0, 1, 4, 2, 3).float().div(255.0)
    mean = torch.tensor(IMAGENET_MEAN, dtype=torch.float32).view(1, 1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD, dtype=torch.float32).view(1, 1, 3, 1, 1)
    return ((x - mean) / std).contiguous()


def project_to_ego(points_uvd: torch.Tensor, intrinsics: torch.Tensor, extrinsics: torch.Tensor) -> torch.Tensor:
    """Pixel-depth points to the ego frame: p = R K^-1 (u d, v d, d) + t, (R, t) = inverse(veh2cam) (7.4 step 3).

    Args:
        points_uvd: (..., 3) points (u, v, d), shared by every camera.
        intrinsics: (B, N, 3, 3) post-crop pinhole matrices.
        extrinsics: (B, N, 4, 4) veh->cam matrices.

    Returns:
        (B, N, ..., 3) ego-frame points (x forward, y right, z up), in metres.
    """
    cam2veh = torch.linalg.inv(extrinsics)
    rotation, translation = cam2veh[..., :3, :3], cam2veh[..., :3, 3]
    combine = rotation.matmul(torch.linalg.inv(intrinsics))  # (B, N, 3, 3)
    flat = points_uvd.reshape(-1, 3)
    homog = torch.cat((flat[:, :2] * flat[:, 2:3], flat[:, 2:3]), dim=1)  # (P, 3)
    ego = homog.matmul(combine.transpose(-1, -2)) + translation.unsqueeze(-2)  # (B, N, P, 3)
    return ego.reshape(*ego.shape[:2], *points_uvd.shape[:-1], 3)


# --- heads (torchvision DeepLabV3 layout, reference 7.3) ------------------------------------------------
class ASPPConv(nn.Sequential):
    """A dilated 3x3 conv, BN, ReLU branch of ASPP (torchvision ``ASPPConv``)."""

    def __init__(self, in_channels: int, out_channels: int, dilation: int) -> None:
        super().__init__(
            nn.Conv2d(in_channels, out_channels, 3, padding=dilation, dilation=dilation, bias=False),
            nn.BatchNorm2d(out_channels),
            nn.ReLU(),
        )


class ASPPPooling(nn.Sequential):
    """The image-pooling branch of ASPP: global avg-pool, 1x1 conv, BN, ReLU, bilinear upsample back."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__(
            nn.AdaptiveAvgPool2d(1),
            nn.Conv2d(in_channels, out_channels, 1, bias=False),
            nn.BatchNorm2d(out_channels),
            nn.ReLU(),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        size = x.shape[-2:]
        for module in self:
            x = module(x)
        return F.interpolate(x, size=size, mode="bilinear", align_corners=False)


class ASPP(nn.Module):
    """Atrous spatial pyramid pooling: ``convs.0`` (1x1), ``convs.1..3`` (dilated), ``convs.4`` (pooling),
    then ``project`` (1x1 conv over the concatenation, BN, ReLU, Dropout 0.5)."""

    def __init__(self, in_channels: int, atrous_rates: tuple[int, ...], out_channels: int) -> None:
        super().__init__()
        branches: list[nn.Module] = [
            nn.Sequential(nn.Conv2d(in_channels, out_channels, 1, bias=False), nn.BatchNorm2d(out_channels), nn.ReLU())
        ]
        branches += [ASPPConv(in_channels, out_channels, rate) for rate in atrous_rates]
        branches.append(ASPPPooling(in_channels, out_channels))
        self.convs = nn.ModuleList(branches)
        self.project = nn.Sequential(
            nn.Conv2d(len(branches) * out_channels, out_channels, 1, bias=False),
            nn.BatchNorm2d(out_channels),
            nn.ReLU(),
            nn.Dropout(0.5),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.project(torch.cat([branch(x) for branch in self.convs], dim=1))


class DeepLabHead(nn.Sequential):
    """DeepLab head: ASPP (rates 12, 24, 36), 3x3 conv + BN + ReLU, 1x1 conv with bias (keys .0/.1/.2/.4)."""

    def __init__(self, in_channels: int, out_channels: int, hidden_channels: int = DEEPLAB_HIDDEN) -> None:
        super().__init__(
            ASPP(in_channels, ASPP_RATES, hidden_channels),
            nn.Conv2d(hidden_channels, hidden_channels, 3, padding=1, bias=False),
            nn.BatchNorm2d(hidden_channels),
            nn.ReLU(),
            nn.Conv2d(hidden_channels, out_channels, 1),
        )


class UpsamplingConcat(nn.Module):
    """x2 bilinear upsample of the deep map, concat [skip, upsampled], two 3x3 conv + BN + ReLU (``conv.0..5``)."""

    def __init__(self, in_channels: int, out_channels: int, scale_factor: int = 2) -> None:
        super().__init__()
        self.upsample = nn.Upsample(scale_factor=scale_factor, mode="bilinear", align_corners=False)
        self.conv = nn.Sequential(
            nn.Conv2d(in_channels, out_channels, kernel_size=3, padding=1, bias=False),
            nn.BatchNorm2d(out_channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(out_channels, out_channels, kernel_size=3, padding=1, bias=False),
            nn.BatchNorm2d(out_channels),
            nn.ReLU(inplace=True),
        )

    def forward(self, x_to_upsample: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        return self.conv(torch.cat([skip, self.upsample(x_to_upsample)], dim=1))


def build_b4_backbone() -> EfficientNet:
    """EfficientNet-B4 (``efficientnet_pytorch`` ``from_name``) trimmed to stem + blocks 0..21 (reference 7.3)."""
    backbone = EfficientNet.from_name(BACKBONE)
    for idx in reversed(range(B4_KEPT_BLOCKS, len(backbone._blocks))):
        del backbone._blocks[idx]
    for name in ("_conv_head", "_bn1", "_avg_pooling", "_dropout", "_fc"):
        delattr(backbone, name)
    return backbone


class CamEncoder(nn.Module):
    """Per-image encoder (reference 7.3): B4 end points -> 64-ch feature and 48 depth logits at 32 x 32."""

    def __init__(self, depth_bins: int, feature_channels: int = FEATURE_CHANNELS) -> None:
        super().__init__()
        self.backbone = build_b4_backbone()
        concat = B4_REDUCTION_4_CHANNELS + B4_REDUCTION_3_CHANNELS  # 216
        # construction order (depth first) is the checkpoint's key order
        self.depth_layer_1 = DeepLabHead(B4_REDUCTION_4_CHANNELS, B4_REDUCTION_4_CHANNELS)
        self.depth_layer_2 = UpsamplingConcat(concat, depth_bins)
        self.feature_layer_1 = DeepLabHead(B4_REDUCTION_4_CHANNELS, B4_REDUCTION_4_CHANNELS)
        self.feature_layer_2 = UpsamplingConcat(concat, feature_channels)

    def end_points(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(reduction_3, reduction_4): block-9 output (56 ch, stride 8) and block-21 output (160 ch, stride 16).

        Drop-connect rate 0.2 is scaled by idx / 22 (blocks kept); the blocks apply it in training only.
        """
        bb: EfficientNet = self.backbone
        x = bb._swish(bb._bn0(bb._conv_stem(x)))
        reduction_3 = x
        n_blocks = len(bb._blocks)
        for idx, block in enumerate(bb._blocks):
            rate = bb._global_params.drop_connect_rate
            if rate:
                rate *= float(idx) / n_blocks
            x = block(x, drop_connect_rate=rate)
            if idx == B4_REDUCTION_3_BLOCK:
                reduction_3 = x
        return reduction_3, x

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B*N, 3, 256, 256) -> feature (B*N, 64, 32, 32), depth logits (B*N, 48, 32, 32)."""
        reduction_3, reduction_4 = self.end_points(x)
        feature = self.feature_layer_2(self.feature_layer_1(reduction_4), reduction_3)
        depth = self.depth_layer_2(self.depth_layer_1(reduction_4), reduction_3)
        return feature, depth


# --- the BEV model --------------------------------------------------------------------------------------
class BevModel(nn.Module):
    """Lift-Splat-Shoot camera-to-BEV model (reference 7.3, forward 7.4 steps 3-5).

    ``bev_res``, ``bev_start_pos``, ``bev_dim`` and ``frustum`` are non-trainable ``nn.Parameter``s, as in
    the original, so they sit in the state dict and count as parameters (147,465 non-trainable elements).
    """

    def __init__(self) -> None:
        super().__init__()
        res, start, dim = bev_parameters()
        self.bev_res = nn.Parameter(res, requires_grad=False)
        self.bev_start_pos = nn.Parameter(start, requires_grad=False)
        self.bev_dim = nn.Parameter(dim, requires_grad=False)
        self.frustum = nn.Parameter(create_frustum(), requires_grad=False)
        self.depth_bins = int(self.frustum.shape[0])
        self.cam_encoder = CamEncoder(self.depth_bins)

    def geometry(self, intrinsics: torch.Tensor, extrinsics: torch.Tensor) -> torch.Tensor:
        """Ego-frame position of every frustum point: (B, N, 48, 32, 32, 3) from (B, N, 3, 3), (B, N, 4, 4)."""
        return project_to_ego(self.frustum, intrinsics, extrinsics)

    def voxel_indices(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Voxel index (..., 3) int64 of ego points (..., 3) and the in-grid mask (...) (7.4 step 3).

        index = (p - (start - res/2)) / res cast with ``.long()``, i.e. truncated toward zero as in the
        original, so a point up to one cell below the lower bound still lands in cell 0.
        """
        index = ((points - (self.bev_start_pos - self.bev_res / 2.0)) / self.bev_res).long()
        keep = ((index >= 0) & (index < self.bev_dim)).all(dim=-1)
        return index, keep

    def encode(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Lift (7.4 step 4): (B, N, 3, H, W) -> frustum features (B, N, D, h, w, C), depth_prob (B*N, D, h, w)."""
        b, n = images.shape[:2]
        feature, depth_logits = self.cam_encoder(images.reshape(b * n, *images.shape[2:]))
        depth_prob = depth_logits.softmax(dim=1)
        lifted = depth_prob.unsqueeze(1) * feature.unsqueeze(2)  # (B*N, C, D, h, w)
        lifted = lifted.reshape(b, n, *lifted.shape[1:]).permute(0, 1, 3, 4, 5, 2)
        return lifted, depth_prob

    def splat(self, geom: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        """Sum-pool frustum features per voxel (7.4 step 5): (B, N, D, h, w, 3|C) -> BEV (B, C, X, Y).

        Axis 2 is ego x increasing from -10 m, axis 3 ego y increasing from -10 m (left). The z cells are
        summed (there is one), matching the original's single-z-cell assignment.
        """
        b, c = features.shape[0], features.shape[-1]
        nx, ny, nz = (int(v) for v in self.bev_dim.tolist())
        index, keep = self.voxel_indices(geom)
        batch = torch.arange(b, device=geom.device).view(b, *([1] * (geom.dim() - 2)))
        flat = ((batch * nx + index[..., 0]) * ny + index[..., 1]) * nz + index[..., 2]
        pooled = features.new_zeros(b * nx * ny * nz, c).index_add(0, flat[keep], features[keep])
        return pooled.view(b, nx, ny, nz, c).sum(dim=3).permute(0, 3, 1, 2).contiguous()

    def forward(
        self, image: torch.Tensor, intrinsics: torch.Tensor, extrinsics: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, 4, 3, 256, 256), (B, 4, 3, 3), (B, 4, 4, 4) -> BEV (B, 64, 200, 200), depth_prob (B*4, 48, 32, 32)."""
        geom = self.geometry(intrinsics, extrinsics)
        lifted, depth_prob = self.encode(image)
        return self.splat(geom, lifted), depth_prob
