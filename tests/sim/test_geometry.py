"""Oriented-rectangle SAT against shapely as the oracle (property test)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from sim.geometry import points_in_rects, rect_corners, rects_overlap

coord = st.floats(-6.0, 6.0, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)
half = st.floats(0.05, 3.0, allow_nan=False)
rect = st.tuples(coord, coord, angle, half, half)


def poly(r):
    return Polygon(rect_corners(*r))


@settings(max_examples=400, deadline=None)
@given(rect, rect)
def test_overlap_matches_shapely(a, b):
    pa, pb = poly(a), poly(b)
    mine = bool(rects_overlap(a, b))
    if pa.distance(pb) > 1e-7:
        assert not mine
    elif pa.intersection(pb).area > 1e-7:
        assert mine


@settings(max_examples=100, deadline=None)
@given(st.lists(rect, min_size=2, max_size=8), rect)
def test_vectorised_equals_scalar(rs, b):
    arr = tuple(np.array(v) for v in zip(*rs, strict=True))
    vec = rects_overlap(arr, b)
    assert vec.tolist() == [bool(rects_overlap(r, b)) for r in rs]


@settings(max_examples=200, deadline=None)
@given(rect, coord, coord)
def test_points_in_rect_matches_shapely(r, px, py):
    from shapely.geometry import Point

    p = poly(r)
    d = p.exterior.distance(Point(px, py))
    if d > 1e-7:
        assert bool(points_in_rects(px, py, r)) == p.contains(Point(px, py))


def test_corners_orientation():
    c = rect_corners(1.0, 2.0, 0.0, 2.0, 1.0)
    assert c.tolist() == [[3.0, 3.0], [-1.0, 3.0], [-1.0, 1.0], [3.0, 1.0]]
