"""policy: the paper's Transformer parking policy (E2E Parking, Pix2Seq-style control tokens).

* :func:`build_model` — ``"e2e_parking"`` (the released camera model; its ``state_dict`` has the
  checkpoint's 861 keys) or ``"bev_small"`` (the same fusion, decoder, tokens and target
  tracking on the simulator's BEV raster, trainable on two CPU cores);
* :func:`load_checkpoint` — the released Lightning checkpoint (``parking_model.`` prefix),
  loaded strictly into ``e2e_parking``;
* :func:`load` — a trained ``bev_small`` file (safetensors) as a batched simulator policy;
* the tokenizer (numpy only): :func:`tokenize`, :func:`detokenize`, BOS/EOS/PAD.

Needs the ``policy`` extra (torch); the tokenizer and the configurations import without it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from policy.config import CONFIGS, ModelConfig
from policy.tokenizer import BOS, EOS, PAD, TOKEN_NUMS, detokenize, target_sequence, tokenize

if TYPE_CHECKING:  # pragma: no cover
    from policy.model import ParkingModel
    from policy.sim_policy import TransformerPolicy

__all__ = ["BOS", "CONFIGS", "EOS", "PAD", "TOKEN_NUMS", "ModelConfig", "build_model", "detokenize", "load",
           "load_checkpoint", "target_sequence", "tokenize"]

CHECKPOINT_PREFIX = "parking_model."


def build_model(name: str = "bev_small") -> ParkingModel:
    """The torch module of a named configuration (randomly initialised as for training)."""
    from policy.model import ParkingModel

    if name not in CONFIGS:
        raise ValueError(f"unknown model {name!r}; known: {', '.join(CONFIGS)}")
    model = ParkingModel(CONFIGS[name])
    model.init_weights()
    return model


def load_checkpoint(path: str | Path, name: str = "e2e_parking") -> ParkingModel:
    """Load a released Lightning checkpoint (``ckpt['state_dict']`` with ``parking_model.`` keys)
    or a plain state dict into ``name``, strictly (every key, shape and dtype must match)."""
    import torch

    ck: Any = torch.load(Path(path), map_location="cpu", weights_only=True)
    state = ck.get("state_dict", ck) if isinstance(ck, dict) else ck
    state = {k[len(CHECKPOINT_PREFIX):] if k.startswith(CHECKPOINT_PREFIX) else k: v for k, v in state.items()}
    model = build_model(name)
    model.load_state_dict(state, strict=True)
    return model.eval()


def load(path: str | Path | None = None, *, faults: str | None = None, seed: int = 0) -> TransformerPolicy:
    """A trained raster policy (default: the shipped ``bev_small``) with a batched ``act``."""
    from policy.faults import fault_config
    from policy.sim_policy import TransformerPolicy, load_model

    return TransformerPolicy(load_model(path), faults=fault_config(faults), seed=seed)
