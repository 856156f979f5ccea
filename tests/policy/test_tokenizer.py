"""Tokenizer golden values (reference 7.2), round trip, target sequences."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from policy.tokenizer import BOS, EOS, PAD, SEQ_LEN, TOKEN_NUMS, detokenize, target_sequence, tokenize


def test_special_tokens() -> None:
    assert (TOKEN_NUMS, BOS, EOS, PAD, SEQ_LEN) == (204, 201, 202, 203, 15)


@pytest.mark.parametrize(("brake", "token"), [(0.2, 79), (0.4, 59), (0.6, 39), (0.8, 19), (1.0, 0)])
def test_brake_tokens_truncate_float32(brake: float, token: int) -> None:
    assert tokenize(0.0, brake, 0.0, False)[0] == token


@pytest.mark.parametrize(("throttle", "token"), [(0.0, 100), (0.35, 134), (0.45, 144), (0.5, 150), (1.0, 200)])
def test_throttle_tokens(throttle: float, token: int) -> None:
    assert tokenize(throttle, 0.0, 0.0, False)[0] == token


@pytest.mark.parametrize(("steer", "token"), [(0.7, 169), (-0.7, 30), (0.0, 100), (-1.0, 0), (1.0, 200)])
def test_steer_tokens(steer: float, token: int) -> None:
    assert tokenize(0.0, 0.0, steer, False)[1] == token


def test_brake_wins_and_reverse() -> None:
    assert tokenize(0.4, 0.2, 0.0, True).tolist() == [79, 100, 200]
    assert tokenize(0.0, 0.0, 0.0, False).tolist() == [100, 100, 0]


def test_detokenize_values() -> None:
    d = detokenize(np.array([[150, 169, 200], [79, 30, 0], [100, 100, 101]]))
    np.testing.assert_allclose(d["throttle"], [0.5, 0.0, 0.0])
    np.testing.assert_allclose(d["brake"], [0.0, 0.21, 0.0])
    np.testing.assert_allclose(d["steer"], [0.69, -0.70, 0.0])
    assert d["reverse"].tolist() == [True, False, True]


@given(st.floats(0, 1), st.floats(0, 1), st.floats(-1, 1), st.booleans())
def test_round_trip_within_one_token(throttle: float, brake: float, steer: float, rev: bool) -> None:
    tok = tokenize(throttle, brake, steer, rev)
    back = detokenize(tok)
    again = tokenize(back["throttle"], back["brake"], back["steer"], back["reverse"])
    assert np.all(np.abs(again - tok) <= 1)
    if np.float32(brake) != 0:  # the recorded controls are float32
        assert abs(back["brake"] - brake) <= 0.01 + 1e-9
        assert back["throttle"] == 0.0
    else:
        assert abs(back["throttle"] - throttle) <= 0.01 + 1e-9
    assert abs(back["steer"] - steer) <= 0.01 + 1e-9
    assert bool(back["reverse"]) == rev


def test_target_sequence_layout() -> None:
    fut = np.array([[0.5, 0.0, 0.7, 0.0], [0.0, 0.2, -0.7, 1.0], [0.0, 0.0, 0.0, 1.0], [0.35, 0.0, 0.0, 0.0]])
    seq = target_sequence(fut[None, :, 0], fut[None, :, 1], fut[None, :, 2], fut[None, :, 3] > 0.5)
    assert seq.shape == (1, 15)
    assert seq[0].tolist() == [BOS, 150, 169, 0, 79, 30, 200, 100, 100, 200, 134, 100, 0, EOS, PAD]
    with pytest.raises(ValueError):
        target_sequence(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)))
