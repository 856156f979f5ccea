"""Oriented-rectangle geometry, vectorised (separating-axis test).

A rectangle is (cx, cy, yaw, hl, hw): centre [m], yaw [rad] of its long axis, half length
along that axis [m], half width across it [m]. All functions broadcast over numpy arrays.
"""

from __future__ import annotations

import numpy as np

__all__ = ["points_in_rects", "rect_corners", "rects_overlap"]


def rect_corners(cx, cy, yaw, hl, hw) -> np.ndarray:
    """Corners (..., 4, 2), counter-clockwise in the (x, y) plane: FL, RL, RR, FR."""
    c, s = np.cos(yaw), np.sin(yaw)
    lx = np.array([1.0, -1.0, -1.0, 1.0])
    ly = np.array([1.0, 1.0, -1.0, -1.0])
    hl_ = np.asarray(hl)[..., None] * lx
    hw_ = np.asarray(hw)[..., None] * ly
    c_ = np.asarray(c)[..., None]
    s_ = np.asarray(s)[..., None]
    x = np.asarray(cx)[..., None] + hl_ * c_ - hw_ * s_
    y = np.asarray(cy)[..., None] + hl_ * s_ + hw_ * c_
    return np.stack([x, y], axis=-1)


def rects_overlap(a: tuple, b: tuple) -> np.ndarray:
    """True where closed rectangles `a` and `b` intersect (touching counts as contact).

    `a` and `b` are 5-tuples of broadcastable arrays (cx, cy, yaw, hl, hw).
    """
    acx, acy, ayaw, ahl, ahw = a
    bcx, bcy, byaw, bhl, bhw = b
    ac, as_ = np.cos(ayaw), np.sin(ayaw)
    bc, bs = np.cos(byaw), np.sin(byaw)
    dx = np.subtract(bcx, acx)
    dy = np.subtract(bcy, acy)
    # |cos| and |sin| of the relative angle: the only cross terms the four axes need.
    cr = np.abs(ac * bc + as_ * bs)  # |ax_a . ax_b|
    sr = np.abs(ac * bs - as_ * bc)  # |ax_a . ay_b|
    # axes of a
    d_ax = np.abs(dx * ac + dy * as_)
    d_ay = np.abs(-dx * as_ + dy * ac)
    sep = d_ax > ahl + bhl * cr + bhw * sr
    sep |= d_ay > ahw + bhl * sr + bhw * cr
    # axes of b
    d_bx = np.abs(dx * bc + dy * bs)
    d_by = np.abs(-dx * bs + dy * bc)
    sep |= d_bx > bhl + ahl * cr + ahw * sr
    sep |= d_by > bhw + ahl * sr + ahw * cr
    return ~sep


def points_in_rects(px, py, rect: tuple) -> np.ndarray:
    """True where point (px, py) lies in the closed rectangle (cx, cy, yaw, hl, hw)."""
    cx, cy, yaw, hl, hw = rect
    c, s = np.cos(yaw), np.sin(yaw)
    dx = np.subtract(px, cx)
    dy = np.subtract(py, cy)
    return (np.abs(dx * c + dy * s) <= hl) & (np.abs(-dx * s + dy * c) <= hw)
