"""Target channel and tracking arithmetic (reference 7.4 steps 6 and 12)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from policy.target import draw_target_noise, target_channel, target_pixel, track_target  # noqa: E402


def test_noise_values_and_distribution() -> None:
    n = draw_target_noise(np.random.default_rng(0), 200_000)
    assert n.min() == -4 and n.max() == 4
    counts = np.bincount(n.ravel() + 4, minlength=9) / n.size
    # int(U*10 - 5) truncates toward zero: 0 collects (-1, 1), twice the others
    np.testing.assert_allclose(counts[4], 0.2, atol=0.005)
    np.testing.assert_allclose(np.delete(counts, 4), 0.1, atol=0.005)


def test_target_pixel_reference_grid() -> None:
    i, j = target_pixel(torch.tensor([[1.23, -4.56]]), None, 200, 0.1)
    assert (int(i), int(j)) == (int(100 + 1.23 / 0.1), int(100 - 4.56 / 0.1)) == (112, 54)
    i, j = target_pixel(torch.tensor([[1.23, -4.56]]), torch.tensor([[3, -4]]), 200, 0.1)
    assert (int(i), int(j)) == (115, 50)  # the noise counts 0.1 m pixels


def test_target_block_is_8x8_at_the_reference_resolution() -> None:
    ch = target_channel(torch.tensor([[0.0, 0.0]]), None, 200, 0.1)
    assert ch.shape == (1, 1, 200, 200)
    rows, cols = torch.nonzero(ch[0, 0], as_tuple=True)
    assert (int(rows.min()), int(rows.max()), int(cols.min()), int(cols.max())) == (96, 103, 96, 103)
    small = target_channel(torch.tensor([[0.0, 0.0]]), None, 64, 0.3125)
    assert int(small.sum()) == 4  # 0.8 m at 0.3125 m/px: 2 x 2


def test_block_clipped_at_the_grid_edge() -> None:
    ch = target_channel(torch.tensor([[9.95, 0.0]]), None, 200, 0.1)
    assert int(ch.sum()) == 8 * 5  # i = int(199.5) = 199: rows 195..199 of 195..202
    ch = target_channel(torch.tensor([[9.9, 0.0]]), None, 200, 0.1)
    assert int(ch.sum()) == 8 * 6  # 9.9 / 0.1 = 98.999...: i = 198, rows 194..199


def _logits_for(mask: np.ndarray) -> torch.Tensor:
    """Segmentation logits whose argmax is class 2 exactly on `mask` (B, H, W) in BEV orientation."""
    lg = torch.zeros((mask.shape[0], 3, *mask.shape[1:]))
    lg[:, 2][torch.from_numpy(mask)] = 5.0
    return lg


def test_tracking_worked_example_one_row_ahead() -> None:
    """A block drawn at pixel row i0 comes back one row (+0.1 m) ahead (reference 7.4 step 12)."""
    x, y = 2.0, -1.0
    ch = target_channel(torch.tensor([[x, y]]), None, 200, 0.1)[:, 0].numpy().astype(bool)
    pt, found = track_target(_logits_for(ch), np.zeros((1, 2)), 0.1)
    assert found.tolist() == [True]
    # block rows 116..123 -> flipped rows 76..83, mean 79.5 -> int 79 -> x = -(79 - 100) 0.1 = 2.1
    # columns 86..93, mean 89.5 -> int 89 -> y = (89 - 100) 0.1 = -1.1
    np.testing.assert_allclose(pt[0], [2.1, -1.1], atol=1e-9)
    i, _j = target_pixel(torch.from_numpy(pt), None, 200, 0.1)
    assert int(i) == int(100 + x / 0.1) + 1


def test_nothing_predicted_keeps_the_previous_point() -> None:
    prev = np.array([[3.0, 4.0], [5.0, 6.0]])
    mask = np.zeros((2, 64, 64), bool)
    mask[1, 10:12, 40:42] = True
    pt, found = track_target(_logits_for(mask), prev, 0.3125)
    assert found.tolist() == [False, True]
    np.testing.assert_allclose(pt[0], prev[0])
    assert not np.allclose(pt[1], prev[1])
