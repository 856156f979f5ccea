"""policy.ensemble.EnsemblePredictor: greedy decoding of the members' mean token distribution."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from policy.config import CONFIGS  # noqa: E402
from policy.ensemble import EnsemblePredictor  # noqa: E402
from policy.inference import FastPredictor  # noqa: E402
from policy.model import ParkingModel  # noqa: E402
from policy.tokenizer import BOS, FRAME_TOKENS  # noqa: E402
from tests.policy.inputs import raster_batch  # noqa: E402


def _model(seed: int) -> ParkingModel:
    torch.manual_seed(seed)
    m = ParkingModel(CONFIGS["bev_small"])
    m.init_weights()
    return m.eval()


def test_one_member_is_its_fast_predictor() -> None:
    m, data = _model(1), raster_batch(12, 0)
    seq, seg = EnsemblePredictor([m]).predict(data)
    ref_seq, ref_seg = FastPredictor(m).predict(data)
    assert torch.equal(seq, ref_seq)
    assert torch.equal(seg.argmax(dim=1), ref_seg.argmax(dim=1))
    # log of the mean of one softmax: log-probabilities, which sum to one per pixel
    torch.testing.assert_close(seg.exp().sum(dim=1), torch.ones(12, 64, 64), atol=1e-5, rtol=0)


def test_tokens_are_the_argmax_of_the_members_mean_probability() -> None:
    """Checked against the training modules' own decoder, run on the ensemble's sequence."""
    members, data = [_model(1), _model(2), _model(3)], raster_batch(16, 4)
    seq, seg = EnsemblePredictor(members).predict(data)
    assert seq.shape == (16, 1 + FRAME_TOKENS) and bool((seq[:, 0] == BOS).all())
    fuses = [m.encode(data)[0] for m in members]
    with torch.no_grad():
        for k in range(FRAME_TOKENS):
            prob = torch.stack([m.control_predict(f, seq[:, :k + 1])[:, -1].softmax(-1)
                                for m, f in zip(members, fuses, strict=True)]).mean(0)
            assert torch.equal(prob.argmax(-1), seq[:, k + 1])
        mean_seg = torch.stack([m.segmentation_head(f).softmax(1) for m, f in zip(members, fuses, strict=True)]).mean(0)
    assert torch.equal(seg.argmax(dim=1), mean_seg.argmax(dim=1))
    # the members disagree somewhere, so the test can tell an ensemble from its first member
    first = FastPredictor(members[0]).predict(data)[0]
    others = [FastPredictor(m).predict(data)[0] for m in members[1:]]
    assert any(not torch.equal(first, o) for o in others)


def test_members_must_share_a_configuration() -> None:
    other = ParkingModel(dataclasses.replace(CONFIGS["bev_small"], heads=2))
    with pytest.raises(ValueError, match="share one model configuration"):
        EnsemblePredictor([_model(1), other.eval()])
    with pytest.raises(ValueError, match="at least one member"):
        EnsemblePredictor([])


def test_make_policy_reads_an_ensemble_argument(tmp_path) -> None:
    from safetensors.torch import save_file

    from policy.sim_policy import DEFAULT_CHECKPOINT, ensemble_members, make_policy

    assert ensemble_members(None) == [None]
    assert ensemble_members("shipped+out/b.safetensors") == [None, Path("out/b.safetensors")]
    plus = tmp_path / "a+b.safetensors"  # an existing file whose name holds the separator is one file
    save_file({"x": torch.zeros(1)}, str(plus))
    assert ensemble_members(str(plus)) == [plus]
    pol = make_policy(checkpoint=f"shipped+{DEFAULT_CHECKPOINT}")
    assert isinstance(pol.predictor, EnsemblePredictor) and len(pol.predictor.members) == 2
    assert isinstance(make_policy().predictor, FastPredictor)
