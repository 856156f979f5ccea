"""Lot map and the per-seed static-vehicle shuffle against the reference table (ref. 1.4)."""

from __future__ import annotations

import pytest

from sim.protocol import eval_targets
from sim.world import load_lot, make_layout

# reference 1.4: task, seed, N, cars, rows 1..4 (slots 1..16 each)
TABLE = """
2-1 0 45 45 XX.XXX.X.XXXX.XX TX..XX.XX.XXXX.. .XXXX.X.XXXXXXXX X..XX.XXXXXX.XX.
2-3 1 29 28 ..XXXX...XXXX..X ..TX.XX..XX..X.. XX..X..XX.XX.X.. ...X.....X...XXX
2-5 2 24 24 X..XX.XXXX..X.XX ..X.TXX.......XX ...XX.......XXX. ..X....X..X....X
2-7 3 36 35 .XXX.XXXX.XX.X.X .XXXXXT...XXXX.X X...X..X..XXX..X X..X..XXXX....X.
2-9 4 36 35 X.X....XX.X....X ...XXXX.T.XXXX.X X...XX.XX.XX.X.X .XX.XXX.XXXX.X.X
2-11 5 60 59 XXXXXXXXXXXXXXXX XXXXXX.XXXTXXXXX .XXXXXXXXXXXXXX. XX.XXXXXXXXXXXXX
2-13 6 57 56 .X.XXXXXX..XXXXX .XXXXXXXXXXXTXX. XXXXXXXXXXXXXXXX .XXXXXXXXXXXXXXX
2-15 7 41 40 XX.....XXXXXX.X. XXX.XXX.X...XXTX .X..X.XXX.XXXXXX ..XX..XXXXX..XXX
3-1 8 35 35 X..XX.XX.XXX.... X.XXXXXX..XXX.X. TXXX.XXXX.X.X... .X..XXXX.XX.....
3-3 9 50 49 .XXXX.XX.XX.XXXX X.XXX.XXXXXXX.XX .XT.XX.XXXX.XXX. XXXXXXX..XXXXXXX
3-5 10 57 57 .XXX.XXXXXXXX.XX XXXXXXXXXXX.X..X XXXXTXXXXXXXXXXX XXXXXXXXXXXXXXXX
3-7 11 49 48 XXXXXX.XXXX..XXX XXXXXXXXXXXX.X.X .XXXX.T..XXXXXXX XX..XX.XX.X.X.XX
3-9 12 51 50 .XXXXXXXX.XXXXXX X.XXXX...XXXXX.X X..XXXXXT..XXXXX XXX.XXXXXXXXXX.X
3-11 13 37 37 ..XX.XXX..X.X..X X..XXXXXXXX.XXXX XX.XX..XX.T.XX.. XXX.XX.....XX..X
3-13 14 27 26 .X.X.XX.X..XXX.X .....X..X.XX..X. X...X.X.....TX.. ..X.XX.XX.XX...X
3-15 15 34 33 X...XXX.X..XX... ..X.....X.XXX.XX X.XXXXX..XX...T. XXX.XX.XX..XXXX.
"""
ROWS = [line.split() for line in TABLE.strip().splitlines()]


@pytest.fixture(scope="module")
def lot():
    return load_lot()


def test_slot_geometry(lot):
    assert lot.num_slots == 64
    assert lot.slot_xy_m[16] == (290.9, -235.73)  # 2-1
    assert lot.slot_xy_m[46] == (280.0, -191.53)  # 3-15
    assert lot.slot_ids[16] == "2-1" and lot.slot_index("3-9") == 40
    assert (lot.x_min_m, lot.x_max_m, lot.y_min_m, lot.y_max_m) == (264.0, 304.0, -241.0, -178.0)


@pytest.mark.parametrize("row", ROWS, ids=[r[0] for r in ROWS])
def test_layout_matches_reference_table(lot, row):
    task, seed, n, cars, *strings = row
    target = lot.slot_index(task)
    assert eval_targets(lot)[int(seed)] == target
    lay = make_layout(lot, int(seed), target)
    assert lay.count == int(n)
    assert len(lay.occupied) == int(cars)
    assert lay.occupancy_strings(lot) == strings
    assert target in lay.free and target not in lay.occupied
    assert sorted(lay.free + lay.occupied) == list(range(64))


def test_layout_deterministic_and_footprints_from_table(lot):
    a = make_layout(lot, 3, 22)
    b = make_layout(lot, 3, 22)
    assert a == b
    names = {f.name for f in lot.footprints}
    assert all(f.name in names for f in a.car_footprint)
    assert set(a.car_yaw_deg) <= {0, 180}


def test_obstacle_switches(lot):
    lay = make_layout(lot, 12, lot.slot_index("3-9"))
    full = lay.obstacles(lot)
    bare = lay.obstacles(lot.with_obstacles(lamp_posts=False, curbs=False))
    assert len(bare) == len(lay.occupied)
    assert len(full) == len(lay.occupied) + len(lot.lamp_xy_m) + len(lot.curb_segments_x_m)
    assert set(full.kind.tolist()) == {0, 1, 2}
