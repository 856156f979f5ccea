"""The hand-written torchvision-compatible resnet18 BEV encoder (reference 7.3 ``bev_encoder``, 7.4 step 7)."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

import torch.nn.functional as F  # noqa: E402

from policy.resnet import BasicBlock, ResNetBevEncoder  # noqa: E402
from tests.policy.checkpoint_keys import tsv_rows  # noqa: E402


def test_state_dict_matches_reference_bev_encoder_rows():
    ref = tsv_rows("bev_encoder.")
    mine = [(k, tuple(v.shape), str(v.dtype)) for k, v in ResNetBevEncoder().state_dict().items()]
    assert len(ref) == 120
    assert mine == ref  # same keys, shapes, dtypes and order


def test_stem_and_layer_shapes():
    enc = ResNetBevEncoder()
    assert enc.conv1.in_channels == 65 and enc.conv1.out_channels == 64
    assert enc.conv1.kernel_size == (7, 7) and enc.conv1.stride == (2, 2) and enc.conv1.padding == (3, 3)
    assert enc.conv1.bias is None
    assert enc.layer1[0].downsample is None
    assert enc.layer2[0].downsample is not None and enc.layer2[0].conv1.stride == (2, 2)
    assert enc.layer4 is not None and enc.layer4[0].conv2.out_channels == 512


def test_zero_init_residual():
    enc = ResNetBevEncoder()
    blocks = [m for m in enc.modules() if isinstance(m, BasicBlock)]
    assert len(blocks) == 8
    for block in blocks:
        assert torch.count_nonzero(block.bn2.weight) == 0
        assert torch.all(block.bn1.weight == 1)
    assert torch.all(enc.bn1.weight == 1) and torch.all(enc.bn1.bias == 0)


def test_zero_init_block_is_relu_of_identity():
    torch.manual_seed(0)
    block = ResNetBevEncoder(in_channels=4, widths=(8, 16, 32), include_layer4=False, resize_to=None).layer1[0]
    block.eval()
    x = torch.randn(2, 8, 6, 6)
    assert torch.allclose(block(x), torch.relu(x))
    with torch.no_grad():
        block.bn2.weight.fill_(1.0)
    assert not torch.allclose(block(x), torch.relu(x))


def test_forward_resizes_and_stops_at_layer3():
    torch.manual_seed(0)
    enc = ResNetBevEncoder().eval()
    called = []
    assert enc.layer4 is not None
    enc.layer4.register_forward_hook(lambda *_: called.append(True))
    x = torch.randn(1, 65, 200, 200)
    with torch.no_grad():
        out = enc(x)
        y = F.interpolate(x, size=(256, 256), mode="bilinear", align_corners=False)
        y = enc.maxpool(enc.relu(enc.bn1(enc.conv1(y))))
        expected = enc.layer3(enc.layer2(enc.layer1(y)))
    assert out.shape == (1, 256, 16, 16)
    assert torch.allclose(out, expected)
    assert not called


def test_small_configuration():
    enc = ResNetBevEncoder(in_channels=5, widths=(16, 32, 64), include_layer4=False, resize_to=None)
    keys = enc.state_dict().keys()
    assert not any(k.startswith("layer4") for k in keys)
    assert enc.state_dict()["layer3.0.conv2.weight"].shape == (64, 64, 3, 3)
    with torch.no_grad():
        out = enc.eval()(torch.randn(2, 5, 64, 64))
    assert out.shape == (2, 64, 4, 4)


def test_widths_too_short_rejected():
    with pytest.raises(ValueError, match="widths needs 4"):
        ResNetBevEncoder(widths=(16, 32, 64))
