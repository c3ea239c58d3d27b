"""benchmarks/invariance.py's scoring: rooms as the benchmark's 8-connected pieces."""

import numpy as np

from benchmarks.invariance import room_pieces, score


def test_room_pieces_splits_an_id_into_its_8_connected_pieces():
    rooms = np.zeros((6, 9), np.int32)
    rooms[0:2, 0:3] = 1
    rooms[2, 3] = 1  # touches the first piece at a corner only: the same piece (8-connected)
    rooms[4:6, 6:9] = 1  # apart: a second piece
    rooms[0:3, 6:9] = 2
    out = room_pieces(rooms)
    assert out[0, 0] == out[2, 3] != out[5, 8]
    assert len(np.unique(out[rooms == 1])) == 2
    assert len(np.unique(out[rooms == 2])) == 1
    assert (out[rooms == 0] == 0).all() and (out[rooms > 0] > 0).all()
    assert out.max() == 3


def test_room_pieces_keeps_rooms_that_are_one_piece_and_their_score():
    rng = np.random.default_rng(3)
    rooms = np.zeros((20, 30), np.int32)
    rooms[1:9, 1:14], rooms[1:9, 16:29], rooms[11:19, 1:29] = 1, 2, 3
    segs = rooms.copy()
    segs[11:19, 15:29] = 4  # room 3 cut in two
    segs[rng.random(segs.shape) < 0.05] = 0
    assert score(segs, room_pieces(rooms), min_pixels=10) == score(segs, rooms, min_pixels=10)


def test_a_room_cut_into_pieces_under_the_filter_is_not_counted():
    # a sliver of 12 cells in two pieces of 6: as whole ids it counts (12 > 10) and no
    # connected segment can cover more than 6 of it; as pieces neither counts
    rooms = np.zeros((10, 20), np.int32)
    rooms[0:8, 0:8] = 1
    rooms[0, 10:16] = 2
    rooms[2, 10:16] = 2
    segs = np.zeros_like(rooms)
    segs[0:8, 0:8] = 1
    segs[0, 10:16] = 2
    segs[2, 10:16] = 3
    r, p, ns, ng = score(segs, rooms, min_pixels=10)
    assert (r, ng) == (50.0, 2)
    r, p, ns, ng = score(segs, room_pieces(rooms), min_pixels=10)
    assert (r, p, ng) == (100.0, 100.0, 1)
