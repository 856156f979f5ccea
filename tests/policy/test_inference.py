"""policy.inference.FastPredictor: the same function as ParkingModel.predict, rearranged."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

from torch import nn  # noqa: E402

from policy.config import CONFIGS  # noqa: E402
from policy.inference import FastPredictor, _fold, _UpStem  # noqa: E402
from policy.model import ParkingModel  # noqa: E402
from policy.sim_policy import TransformerPolicy, load_model  # noqa: E402
from sim.batch import BatchWorld  # noqa: E402
from sim.judge import JudgeConfig  # noqa: E402
from sim.protocol import protocol  # noqa: E402
from sim.runner import SimConfig, run_batch  # noqa: E402
from sim.world import load_lot  # noqa: E402
from tests.policy.inputs import raster_batch  # noqa: E402


def _randomised_model() -> ParkingModel:
    """A bev_small with random weights *and* random BatchNorm statistics (the shipped file's
    could hide a folding error behind near-identity statistics)."""
    torch.manual_seed(3)
    m = ParkingModel(CONFIGS["bev_small"])
    m.init_weights()
    for mod in m.modules():
        if isinstance(mod, nn.BatchNorm2d):
            with torch.no_grad():
                mod.running_mean.uniform_(-0.5, 0.5)
                mod.running_var.uniform_(0.5, 2.0)
                mod.weight.uniform_(0.5, 1.5)
                mod.bias.uniform_(-0.2, 0.2)
    return m.eval()


def test_folded_batchnorm_equals_conv_then_batchnorm() -> None:
    torch.manual_seed(0)
    conv, bn = nn.Conv2d(3, 5, 3, padding=1, bias=False), nn.BatchNorm2d(5)
    with torch.no_grad():
        bn.running_mean.uniform_(-1, 1)
        bn.running_var.uniform_(0.2, 3)
        bn.weight.uniform_(-2, 2)
        bn.bias.uniform_(-1, 1)
    bn.eval()
    x = torch.randn(4, 3, 9, 9)
    torch.testing.assert_close(_fold(conv, bn)(x), bn(conv(x)), atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("which", ["shipped", "randomised"])
def test_tokens_equal_and_logits_agree(which: str) -> None:
    model = load_model() if which == "shipped" else _randomised_model()
    fast = FastPredictor(model)
    for b, seed in ((1, 0), (37, 1), (128, 2)):
        data = raster_batch(b, seed)
        seq, seg = model.predict(data)
        fseq, fseg = fast.predict(data)
        assert torch.equal(seq, fseq)
        torch.testing.assert_close(fseg, seg, atol=1e-4, rtol=1e-4)
        assert (fseg.argmax(1) == seg.argmax(1)).float().mean() > 0.999


def test_cached_decoder_masks_a_decoded_pad_as_the_released_loop() -> None:
    """Greedy decoding may emit PAD; the released loop then masks that key for later tokens. A
    PAD bias that makes some lanes pick PAD midway and go on checks the incremental decoder's mask."""
    from policy.tokenizer import PAD

    model = _randomised_model()
    data = raster_batch(256, 4)
    out_layer = model.control_predict.output
    base = out_layer.bias[PAD].item()
    for extra in np.linspace(0.0, 12.0, 49):
        with torch.no_grad():
            out_layer.bias[PAD] = base + float(extra)
        seq, _ = model.predict(data)
        after_pad = (seq[:, 1:3] == PAD) & (seq[:, 2:4] != PAD)
        if int(after_pad.any(dim=1).sum()) > 0 and float((seq[:, 1:] == PAD).float().mean()) < 0.9:
            break
    else:
        pytest.fail("no PAD bias gave a PAD followed by a token")
    fseq, _ = FastPredictor(model).predict(data)
    assert torch.equal(fseq, seq)


@pytest.mark.parametrize("side", [8, 13, 64])
def test_up_stem_equals_bilinear_resize_then_the_strided_stem(side: int) -> None:
    """The 5 x 5 composition and its border strips give what the 2x resize and the 7 x 7
    stride-2 convolution give, at every output pixel (the border ones included), for any side."""
    g = torch.Generator().manual_seed(side)
    stem = nn.Conv2d(3, 8, 7, 2, 3, bias=True)
    with torch.no_grad():
        stem.weight.copy_(torch.randn(stem.weight.shape, generator=g))
        stem.bias.copy_(torch.randn(8, generator=g))  # type: ignore[union-attr]
    up = _UpStem(stem)
    for x in (torch.rand(5, 3, side, side, generator=g), (torch.rand(5, 3, side, side, generator=g) < 0.2).float()):
        want = stem(torch.nn.functional.interpolate(x, size=(2 * side, 2 * side), mode="bilinear",
                                                    align_corners=False))
        got = up(x.contiguous(memory_format=torch.channels_last))
        assert got.shape == want.shape
        torch.testing.assert_close(got, want, rtol=0, atol=1e-4)
        # not the composition alone: the border pixels differ from it
        inner = up.conv5(x)
        assert (inner[:, :, 0] - want[:, :, 0]).abs().max() > 1e-3


def test_the_model_is_left_untouched() -> None:
    model = load_model()
    before = {k: v.clone() for k, v in model.state_dict().items()}
    FastPredictor(model)
    after = model.state_dict()
    assert before.keys() == after.keys()
    assert all(torch.equal(before[k], after[k]) for k in before)


def test_camera_configuration_is_refused() -> None:
    with pytest.raises(ValueError, match="raster"):
        FastPredictor(ParkingModel(CONFIGS["e2e_parking"]))


def test_closed_loop_drive_is_identical_with_and_without_it() -> None:
    lot = load_lot().with_obstacles(lamp_posts=True, curbs=True)
    att = [a for a in protocol(lot, 1) if a.slot_id in ("2-13", "3-5") and a.pose == 2]
    world = BatchWorld.build(lot, att)
    model = load_model()
    sim = SimConfig(judge=JudgeConfig(timeout_frames=450))  # 15 s of driving each
    runs = [run_batch(world, TransformerPolicy(model, seed=0, fast=fast, threads=None), None, sim,
                      record_decisions=True) for fast in (True, False)]
    np.testing.assert_array_equal(runs[0].judge.outcome, runs[1].judge.outcome)
    np.testing.assert_array_equal(runs[0].final, runs[1].final)
    assert len(runs[0].decisions) == len(runs[1].decisions) > 20
    for a, b in zip(runs[0].decisions, runs[1].decisions, strict=True):
        np.testing.assert_array_equal(a["nominal"], b["nominal"])
