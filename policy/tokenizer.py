"""Pix2Seq-style control tokens, exactly as the released code (reference 7.2).

``token_nums`` = 204: control tokens 0..200, BOS 201, EOS 202, PAD 203. One frame is three
tokens (acceleration, steer, reverse); a training target is 15 tokens,
``[BOS, a1, s1, r1, ..., a4, s4, r4, EOS, PAD]`` for the 4 future frames.

The released data are float32 values read back from CARLA, and ``int()`` truncates them:
brake 0.2 gives token 79, not 80. :func:`tokenize` reproduces that by truncating the
float32-rounded value computed in float64, which is what Python does with a numpy float32
scalar multiplied by a Python int. numpy only; no torch needed.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "BOS",
    "EOS",
    "FRAME_TOKENS",
    "FUTURE_FRAMES",
    "PAD",
    "SEQ_LEN",
    "TOKEN_NUMS",
    "detokenize",
    "target_sequence",
    "token_sequence",
    "tokenize",
]

TOKEN_NUMS = 204
_V = TOKEN_NUMS - 4  # 200 control values
_H = _V // 2  # 100
BOS, EOS, PAD = _V + 1, _V + 2, _V + 3  # 201, 202, 203
FRAME_TOKENS = 3
FUTURE_FRAMES = 4
SEQ_LEN = 1 + FRAME_TOKENS * FUTURE_FRAMES + 2  # 15


def _trunc(x: np.ndarray) -> np.ndarray:
    """``int()`` of each element: truncation toward zero."""
    return np.trunc(x).astype(np.int64)


def tokenize(throttle, brake, steer, reverse) -> np.ndarray:
    """(..., 3) int64 tokens [acceleration, steer, reverse] of commands (any broadcastable shape).

    Brake takes precedence when both are non-zero: ``int(100 (1 - brake))`` if brake != 0,
    else ``int(100 (1 + throttle))``; steer ``int(100 (steer + 1))``; reverse ``int(200 r)``.
    Inputs are rounded to float32 first, as the recorded CARLA controls are.
    """
    t = np.asarray(throttle, dtype=np.float32).astype(np.float64)
    b = np.asarray(brake, dtype=np.float32).astype(np.float64)
    s = np.asarray(steer, dtype=np.float32).astype(np.float64)
    r = np.asarray(reverse, dtype=np.float32).astype(np.float64)
    acc = np.where(b != 0.0, _trunc(_H * (1.0 - b)), _trunc(_H * (1.0 + t)))
    return np.stack(np.broadcast_arrays(acc, _trunc(_H * (s + 1.0)), _trunc(_V * r)), axis=-1)


def detokenize(tokens) -> dict[str, np.ndarray]:
    """Tokens (..., 3) -> throttle, brake, steer, reverse (no clipping, as released)."""
    tok = np.asarray(tokens, dtype=np.float64)
    a, s, r = tok[..., 0], tok[..., 1], tok[..., 2]
    throttle = np.where(a > _H, a / _H - 1.0, 0.0)
    brake = np.where(a > _H, 0.0, 1.0 - a / _H)
    return {"throttle": throttle, "brake": brake, "steer": s / _H - 1.0, "reverse": r > _H}


def target_sequence(throttle, brake, steer, reverse) -> np.ndarray:
    """(N, 15) training targets from (N, 4) future commands: BOS, 12 controls, EOS, PAD."""
    tok = tokenize(throttle, brake, steer, reverse)  # (N, 4, 3)
    if tok.ndim != 3 or tok.shape[1] != FUTURE_FRAMES:
        raise ValueError(f"expected (N, {FUTURE_FRAMES}) commands, got {tok.shape[:-1]}")
    return token_sequence(tok)


def token_sequence(tokens) -> np.ndarray:
    """(N, 15) training targets from (N, 4, 3) control tokens (e.g. the ones a policy decoded:
    ``tokenize(detokenize(t))`` is not always ``t``, so tokens are kept as tokens)."""
    tok = np.asarray(tokens, dtype=np.int64)
    if tok.ndim != 3 or tok.shape[1:] != (FUTURE_FRAMES, FRAME_TOKENS):
        raise ValueError(f"expected (N, {FUTURE_FRAMES}, {FRAME_TOKENS}) tokens, got {tok.shape}")
    n = tok.shape[0]
    out = np.empty((n, SEQ_LEN), dtype=np.int64)
    out[:, 0] = BOS
    out[:, 1:13] = tok.reshape(n, FRAME_TOKENS * FUTURE_FRAMES)
    out[:, 13] = EOS
    out[:, 14] = PAD
    return out
