"""The camera half of the E2E Parking model: keys, constants, cameras, LSS geometry, splat, forward, gradient.

Reference: ``e2e_parking_reference.md`` 5.3 (cameras), 7.3 (``bev_model`` keys), 7.4 steps 2-5 (forward).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("efficientnet_pytorch")

from policy.camera import (  # noqa: E402
    CAMERA_MOUNTS,
    CAMERA_NAMES,
    BevModel,
    default_extrinsics,
    default_intrinsics,
    preprocess_images,
    project_to_ego,
)
from tests.policy.checkpoint_keys import tsv_rows  # noqa: E402

F_PX = 400 / (2 * math.tan(math.radians(50)))

# reference 5.3: veh2cam rotation part and translation, 4 decimals
REF_EXTRINSICS = {
    "front": ([[0, 1, 0], [0, 0, -1], [1, 0, 0]], (0, 1.5, -1.5)),
    "left": ([[1, 0, 0], [0, 0.6428, -0.7660], [0, -0.7660, -0.6428]], (0, 1.6633, 0.3513)),
    "right": ([[-1, 0, 0], [0, -0.6428, -0.7660], [0, 0.7660, -0.6428]], (0, 1.6633, 0.3513)),
    "rear": ([[0, -1, 0], [0.5, 0, -0.8660], [-0.8660, 0, -0.5]], (0, 2.399, -1.1553)),
}




@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return BevModel().eval()


@pytest.fixture(scope="module")
def calib():
    return default_intrinsics().unsqueeze(0), default_extrinsics().unsqueeze(0)


@pytest.fixture(scope="module")
def forward_run(model, calib):
    """One batch-1 forward of all 4 cameras with random images (eval mode)."""
    intrinsics, extrinsics = calib
    images = torch.randn(1, 4, 3, 256, 256, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        return model(images, intrinsics, extrinsics)


def test_state_dict_matches_reference_bev_model_rows(model):
    ref = tsv_rows("bev_model.")
    mine = [(k, tuple(v.shape), str(v.dtype)) for k, v in model.state_dict().items()]
    assert len(ref) == 594
    assert mine == ref  # same keys, shapes, dtypes and order


def test_bev_constants(model):
    assert torch.allclose(model.bev_res, torch.tensor([0.1, 0.1, 20.0]))
    assert torch.allclose(model.bev_start_pos, torch.tensor([-9.95, -9.95, 0.0]))
    assert model.bev_dim.dtype == torch.int64 and model.bev_dim.tolist() == [200, 200, 1]
    fixed = {"bev_res", "bev_start_pos", "bev_dim", "frustum"}
    params = dict(model.named_parameters())
    assert fixed <= params.keys() and not any(params[n].requires_grad for n in fixed)
    assert sum(params[n].numel() for n in fixed) == 147_465


def test_frustum_values(model):
    fr = model.frustum
    assert fr.shape == (48, 32, 32, 3) and fr.dtype == torch.float32
    depths = fr[:, 0, 0, 2]
    assert torch.allclose(depths, 0.5 + 0.25 * torch.arange(48, dtype=torch.float32))
    assert depths[-1].item() == pytest.approx(12.25)
    u_row, v_col = fr[0, 0, :, 0], fr[0, :, 0, 1]
    assert torch.allclose(u_row, torch.linspace(0, 255, 32)) and torch.allclose(v_col, torch.linspace(0, 255, 32))
    assert torch.all(fr[..., 0] == fr[:1, :1, :, 0]) and torch.all(fr[..., 1] == fr[:1, :, :1, 1])


def test_backbone_trimmed_and_padding_quirk(model):
    bb = model.cam_encoder.backbone
    assert len(bb._blocks) == 22
    for gone in ("_conv_head", "_bn1", "_avg_pooling", "_dropout", "_fc"):
        assert not hasattr(bb, gone)
    # static "same" padding precomputed for 380 px: block 6 (5x5, stride 2) pads (2, 2, 2, 2), not (1, 2, 1, 2)
    dw = bb._blocks[6]._depthwise_conv
    assert tuple(dw.kernel_size) == (5, 5) and tuple(dw.stride) == (2, 2)
    assert tuple(dw.static_padding.padding) == (2, 2, 2, 2)
    assert bb._global_params.drop_connect_rate == pytest.approx(0.2)


def test_default_intrinsics():
    k = default_intrinsics()
    assert k.shape == (4, 3, 3) and k.dtype == torch.float32
    expected = torch.tensor([[F_PX, 0, 128.0], [0, F_PX, 128.0], [0, 0, 1.0]])
    assert torch.allclose(k, expected.expand(4, 3, 3))
    assert k[0, 0, 0].item() == pytest.approx(167.82, abs=5e-3)


@pytest.mark.parametrize("index,name", list(enumerate(CAMERA_NAMES)))
def test_default_extrinsics_match_reference_table(index, name):
    ext = default_extrinsics()
    assert ext.shape == (4, 4, 4) and ext.dtype == torch.float32
    rot, trans = REF_EXTRINSICS[name]
    assert np.allclose(ext[index, :3, :3].numpy(), rot, atol=1e-4)
    assert np.allclose(ext[index, :3, 3].numpy(), trans, atol=1e-4)
    assert np.allclose(ext[index, 3].numpy(), [0, 0, 0, 1])


def test_preprocess_images_crop_and_normalisation():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, size=(2, 4, 300, 400, 3), dtype=np.uint8)
    out = preprocess_images(rgb)
    assert out.shape == (2, 4, 3, 256, 256) and out.dtype == torch.float32
    mean, std = np.array([0.485, 0.456, 0.406]), np.array([0.229, 0.224, 0.225])
    for b, cam, row, col in [(0, 0, 0, 0), (1, 3, 255, 255), (1, 2, 100, 7)]:
        pixel = rgb[b, cam, 22 + row, 72 + col] / 255.0
        assert np.allclose(out[b, cam, :, row, col].numpy(), (pixel - mean) / std, atol=1e-5)
    with pytest.raises(ValueError, match="uint8"):
        preprocess_images(rgb.astype(np.float32))
    with pytest.raises(ValueError, match="shape"):
        preprocess_images(rgb[:, :, :256])


def test_optical_axis_point_lands_ahead_of_front_camera(model, calib):
    intrinsics, extrinsics = calib
    depths = torch.tensor([0.5, 3.0, 8.25])
    uvd = torch.stack([torch.full_like(depths, 128.0), torch.full_like(depths, 128.0), depths], dim=-1)
    ego = project_to_ego(uvd, intrinsics[:, :1], extrinsics[:, :1])[0, 0]  # front camera
    assert torch.allclose(ego[:, 0], 1.5 + depths, atol=1e-5)
    assert torch.allclose(ego[:, 1:], torch.tensor([0.0, 1.5]).expand(3, 2), atol=1e-5)
    index, keep = model.voxel_indices(ego)
    assert keep.all()
    lower = model.bev_start_pos - model.bev_res / 2 + index * model.bev_res  # voxel's lower corner
    assert torch.all(lower[:, :2] <= ego[:, :2] + 1e-4) and torch.all(ego[:, :2] < lower[:, :2] + 0.1 + 1e-4)
    assert index[:, 0].tolist() == [120, 145, 197]  # x = 2.0, 4.5, 9.75 m ahead of the origin
    assert set(index[:, 1].tolist()) <= {99, 100}  # y = 0 sits on the border of cells 99 and 100


def test_voxel_index_truncates_toward_zero(model):
    """``.long()`` as in the original: up to one cell below the lower bound still lands in cell 0."""
    pts = torch.tensor([[-10.05, 0.0, 0.0], [-10.15, 0.0, 0.0], [9.95, 0.0, 0.0], [10.05, 0.0, 0.0], [0.0, 0.0, -25.0]])
    index, keep = model.voxel_indices(pts)
    assert index[:, 0].tolist() == [0, -1, 199, 200, 100]
    assert index[:, 2].tolist() == [0, 0, 0, 0, 0]  # z = -25 m: (z + 10) / 20 = -0.75 -> 0
    assert keep.tolist() == [True, False, True, False, True]


def test_geometry_of_front_camera_frustum(model, calib):
    geom = model.geometry(*calib)
    assert geom.shape == (1, 4, 48, 32, 32, 3)
    front = geom[0, 0]
    u, v, d = model.frustum.unbind(-1)
    assert torch.allclose(front[..., 0], 1.5 + d, atol=1e-4)
    assert torch.allclose(front[..., 1], d * (u - 128) / F_PX, atol=1e-4)
    assert torch.allclose(front[..., 2], 1.5 - d * (v - 128) / F_PX, atol=1e-4)


@pytest.mark.parametrize("index,name", list(enumerate(CAMERA_NAMES)))
def test_optical_axis_of_every_camera_follows_its_mount(index, name, calib):
    intrinsics, extrinsics = calib
    x, y, z, _roll, pitch, yaw = CAMERA_MOUNTS[name]
    cp, sp = math.cos(math.radians(pitch)), math.sin(math.radians(pitch))
    forward = torch.tensor([cp * math.cos(math.radians(yaw)), cp * math.sin(math.radians(yaw)), sp])
    uvd = torch.tensor([[128.0, 128.0, 2.0], [128.0, 128.0, 6.0]])
    ego = project_to_ego(uvd, intrinsics[:, index : index + 1], extrinsics[:, index : index + 1])[0, 0]
    expected = torch.tensor([x, y, z]) + uvd[:, 2:3] * forward
    assert torch.allclose(ego, expected, atol=1e-4)


def test_splat_sums_features_per_voxel(model, calib):
    geom = model.geometry(*calib)
    gen = torch.Generator().manual_seed(2)
    feats = torch.rand(1, 4, 48, 32, 32, 3, generator=gen)
    bev = model.splat(geom, feats)
    assert bev.shape == (1, 3, 200, 200)
    index, keep = model.voxel_indices(geom)
    assert 0 < int(keep.sum()) < keep.numel()  # some frustum points leave the 20 m x 20 m grid
    assert torch.allclose(bev.sum(dim=(2, 3)), feats[keep].sum(dim=0, keepdim=True), rtol=1e-5)
    hit = torch.zeros(200, 200, dtype=torch.bool)
    hit[index[keep][:, 0], index[keep][:, 1]] = True
    assert torch.all(bev[0][:, ~hit] == 0) and torch.all(bev[0][:, hit] > 0)
    # one voxel by hand: the front camera's far optical-axis frustum point (d = 12.25, x = 13.75 m) is out
    assert not keep[0, 0, 47, 16, 16]
    i, j = index[0, 0, 10, 16, 16, :2].tolist()  # d = 3.0 on the front axis
    members = keep & (index[..., 0] == i) & (index[..., 1] == j)
    assert torch.allclose(bev[0, :, i, j], feats[members].sum(dim=0))


def test_forward_shapes_and_depth_distribution(model, calib, forward_run):
    bev, depth_prob = forward_run
    assert bev.shape == (1, 64, 200, 200) and torch.isfinite(bev).all()
    assert depth_prob.shape == (4, 48, 32, 32)
    assert torch.all(depth_prob >= 0)
    assert torch.allclose(depth_prob.sum(dim=1), torch.ones(4, 32, 32), atol=1e-5)
    index, keep = model.voxel_indices(model.geometry(*calib))
    hit = torch.zeros(200, 200, dtype=torch.bool)
    hit[index[keep][:, 0], index[keep][:, 1]] = True
    assert torch.all(bev[0][:, ~hit] == 0)  # mass only where some frustum point lands
    assert bev[0][:, hit].abs().sum() > 0


def test_gradient_flows_from_bev_into_backbone(model, calib):
    """Backward through the whole camera path; the front camera alone keeps it cheap on CPU."""
    intrinsics, extrinsics = calib
    gen = torch.Generator().manual_seed(3)
    images = torch.randn(1, 1, 3, 256, 256, generator=gen)
    model.zero_grad(set_to_none=True)
    bev, _ = model(images, intrinsics[:, :1], extrinsics[:, :1])
    (bev * torch.rand(bev.shape, generator=gen)).sum().backward()
    grads = {name: p.grad for name, p in model.named_parameters() if p.grad is not None}
    model.zero_grad(set_to_none=True)
    for name in (
        "cam_encoder.backbone._conv_stem.weight",
        "cam_encoder.backbone._blocks.9._project_conv.weight",
        "cam_encoder.backbone._blocks.21._depthwise_conv.weight",
        "cam_encoder.feature_layer_1.4.weight",
        "cam_encoder.depth_layer_2.conv.0.weight",
    ):
        assert name in grads, name
        assert torch.isfinite(grads[name]).all() and grads[name].abs().sum() > 0, name
    assert not {"frustum", "bev_res", "bev_start_pos", "bev_dim"} & grads.keys()
