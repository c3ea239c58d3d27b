"""Geometric door detection (topomap.doors) against the naive reference and hand-made plans."""

import numpy as np
import pytest
from scipy import ndimage

from topomap.doors import WALL_WINDOW_M, detect_doors, door_lines, nearest_blocking, wall_axes
from topomap.errors import ConfigError, MapError
from tests.naive_doors import naive_door_lines, naive_door_lines_any, naive_keep_bands, naive_nearest_sq, \
    naive_wall_axes

RES = 0.05
EIGHT = np.ones((3, 3), dtype=bool)


def boxed(h, w):
    b = np.zeros((h, w), dtype=bool)
    b[0, :] = b[-1, :] = b[:, 0] = b[:, -1] = True
    return b


def cells(m):
    return int(round(m / RES))


def two_rooms(gap_m, *, wall_m=0.1, right_m=5.0):
    """A 5 m room left of a vertical wall, a room ``right_m`` wide right of it, a gap of
    ``gap_m`` in the wall centred at row 100 (10 m tall plan)."""
    c0 = cells(5.0)
    b = boxed(cells(10.0), c0 + cells(wall_m) + cells(right_m))
    t, g = cells(wall_m), cells(gap_m)
    b[:, c0:c0 + t] = True
    b[100 - g // 2:100 - g // 2 + g, c0:c0 + t] = False
    return b, c0, t, g


def spaces(b, door):
    return ndimage.label(~b & ~door, structure=EIGHT)[1]


def random_plan(rng, h, w):
    """Walls across a box with random gaps, and a few small blobs (chairs)."""
    b = boxed(h, w)
    for _ in range(rng.integers(1, 4)):
        t = int(rng.integers(1, 4))
        if rng.random() < 0.5:
            r = int(rng.integers(4, h - 4 - t))
            b[r:r + t, :] = True
            for _ in range(rng.integers(1, 3)):
                g, c = int(rng.integers(3, 17)), int(rng.integers(1, w - 1))
                b[r:r + t, c:c + g] = False
        else:
            c = int(rng.integers(4, w - 4 - t))
            b[:, c:c + t] = True
            for _ in range(rng.integers(1, 3)):
                g, r = int(rng.integers(3, 17)), int(rng.integers(1, h - 1))
                b[r:r + g, c:c + t] = False
    for _ in range(rng.integers(0, 5)):
        r, c, s = int(rng.integers(1, h - 2)), int(rng.integers(1, w - 2)), int(rng.integers(1, 3))
        b[r:r + s, c:c + s] = True
    return b


@pytest.mark.parametrize("seed", range(12))
def test_door_lines_match_naive(seed):
    rng = np.random.default_rng(seed)
    b = random_plan(rng, int(rng.integers(16, 28)), int(rng.integers(16, 28)))
    kw = dict(resolution=0.1, n_directions=int(rng.choice([2, 4])),  # 0: see below
              min_jamb_m=float(rng.choice([0.0, 0.3])), band_m=float(rng.choice([0.0, 0.1, 0.2])),
              max_depth_m=float(rng.choice([0.3, 0.5])), open_margin_m=float(rng.choice([0.3, 0.5])))
    np.testing.assert_array_equal(door_lines(b, **kw), naive_door_lines(b, **kw))


def test_random_plans_have_door_lines():
    # The comparison above is only worth something if the plans do contain door lines.
    found = 0
    for seed in range(12):
        rng = np.random.default_rng(seed)
        b = random_plan(rng, int(rng.integers(16, 28)), int(rng.integers(16, 28)))
        found += door_lines(b, resolution=0.1, min_jamb_m=0.3, max_depth_m=0.5).any()
    assert found >= 3


@pytest.mark.parametrize("seed", range(6))
def test_area_filter_matches_naive(seed):
    rng = np.random.default_rng(100 + seed)
    b = random_plan(rng, 26, 26)
    labels = np.where(b, -1, 0)
    old = (rng.random(b.shape) < 0.02) & ~b
    labels[old] = 2
    kw = dict(resolution=0.1, min_jamb_m=0.2, band_m=0.1, n_directions=4)
    area = float(rng.choice([0.5, 1.0, 2.0]))
    got = detect_doors(b, labels, door_label=2, min_side_area_m2=area, **kw)
    want = naive_keep_bands(b, naive_door_lines(b, **kw), old, resolution=0.1, min_side_area_m2=area)
    np.testing.assert_array_equal(got, want)


def test_gap_of_09m_between_two_rooms_is_a_door():
    b, c0, t, g = two_rooms(0.9)
    before = b.copy()
    door = detect_doors(b, resolution=RES)
    np.testing.assert_array_equal(b, before)  # input not modified
    assert door.dtype == bool and door.shape == b.shape
    assert not (door & b).any()
    rows, cols = np.nonzero(door)
    # Inside the gap's rows, across the wall and a band of 0.15 m on each side.
    assert rows.min() == 100 - g // 2 and rows.max() == 100 - g // 2 + g - 1
    assert cols.min() == c0 - 3 and cols.max() == c0 + t - 1 + 3
    assert spaces(b, door) == 2  # the door separates the two rooms
    assert spaces(b, np.zeros_like(door)) == 1


def test_gap_of_3m_is_not_a_door():
    b, *_ = two_rooms(3.0)
    assert not detect_doors(b, resolution=RES).any()


def test_thick_wall_deeper_than_max_depth_is_not_a_door():
    b, *_ = two_rooms(0.9, wall_m=1.2)
    assert not detect_doors(b, resolution=RES, max_depth_m=0.5).any()
    assert detect_doors(b, resolution=RES, max_depth_m=1.5).any()


def test_corridor_with_side_door_is_cut_only_at_the_door():
    # Corridor 1.2 m wide, 10 m long, along the top; a 4 m x 4 m room below it joined by a
    # 0.9 m door in a 0.1 m wall.
    b = boxed(cells(1.2) + cells(0.1) + cells(4.0) + 2, cells(10.0) + 2)
    wr = 1 + cells(1.2)
    b[wr:wr + 2, :] = True
    b[wr + 2:, cells(4.0) + 1:] = True  # the room is 4 m wide
    b[wr:wr + 2, 20:20 + cells(0.9)] = False
    door = detect_doors(b, resolution=RES)
    rows, cols = np.nonzero(door)
    assert door.any()
    assert cols.min() >= 20 and cols.max() < 20 + cells(0.9)  # only at the side door
    lab, n = ndimage.label(~b & ~door, structure=EIGHT)
    assert n == 2  # corridor in one piece, room in another
    corr = lab[1:wr, 1:-1]
    assert np.unique(corr[corr > 0]).size == 1  # every corridor cell left is in one space


def test_alcove_below_min_area_is_not_cut():
    # A 2 m x 1 m alcove (2 m²) behind a 0.9 m opening, then a 3 m x 3 m room (9 m²).
    for (along_m, depth_m), keep in (((2.0, 1.0), False), ((3.0, 3.0), True)):
        b, c0, t, g = two_rooms(0.9, right_m=depth_m)
        b[:100 - cells(along_m / 2), c0 + t:] = True
        b[100 + cells(along_m / 2):, c0 + t:] = True
        door = detect_doors(b, resolution=RES)  # min_side_area_m2 = 4
        assert door.any() == keep
        assert door_lines(b, resolution=RES).any()  # the geometry alone would cut it


def test_gap_between_two_chairs_is_not_a_door():
    # Two 0.4 m chairs 0.9 m apart in the middle of a big room: no wall beyond the ends.
    b = boxed(120, 120)
    b[58:66, 40:48] = True
    b[58:66, 48 + 18:48 + 26] = True
    assert door_lines(b, resolution=RES, min_jamb_m=0.0).any()
    assert not door_lines(b, resolution=RES).any()
    assert not detect_doors(b, resolution=RES).any()


def test_diagonal_wall_gap_is_found_with_four_directions():
    b = boxed(160, 160)
    for i in range(1, 159):
        b[i, 159 - i] = b[i, 158 - i] = True  # anti-diagonal wall, 45°
    gap = slice(75, 75 + 13)  # 13 diagonal steps ≈ 0.92 m
    for i in range(gap.start, gap.stop):
        b[i, 159 - i] = b[i, 158 - i] = False
    assert not detect_doors(b, resolution=RES, n_directions=2).any()
    door = detect_doors(b, resolution=RES, n_directions=4)
    assert door.any() and spaces(b, door) == 2


def test_degenerate_grids():
    assert not detect_doors(np.ones((5, 7), bool), resolution=RES).any()
    assert detect_doors(np.zeros((0, 0), bool), resolution=RES).shape == (0, 0)
    assert not detect_doors(np.zeros((1, 1), bool), resolution=RES).any()


@pytest.mark.parametrize("kw, match", [
    (dict(resolution=0.0), "resolution"),
    (dict(resolution=RES, min_width_m=1.5, max_width_m=1.0), "max_width_m"),
    (dict(resolution=RES, band_m=-1.0), "band_m"),
    (dict(resolution=RES, min_side_area_m2=float("nan")), "min_side_area_m2"),
    (dict(resolution=RES, n_directions=3), "n_directions"),
])
def test_bad_settings(kw, match):
    with pytest.raises(ConfigError, match=match):
        detect_doors(boxed(10, 10), **kw)


def test_bad_shapes():
    with pytest.raises(MapError, match="2-D"):
        detect_doors(np.zeros((3, 3, 3), bool), resolution=RES)
    with pytest.raises(MapError, match="same shape"):
        detect_doors(boxed(10, 10), np.zeros((9, 10), int), resolution=RES)


def test_coarse_maps_still_work():
    # at 0.6 m a cell is wider than max_depth_m: the depth becomes one cell, no error; a
    # 1.2 m (2-cell) gap between two 6 m rooms is still found
    b = np.ones((14, 25), dtype=bool)
    b[1:13, 1:24] = False
    b[1:13, 12] = True
    b[6:8, 12] = False
    door = detect_doors(b, resolution=0.6)
    assert door[6:8, 12].all()
    assert not door[1:5].any() and not door[9:].any()


def slanted_wall(angle_deg, gap_m, *, size_m=8.0, wall_m=0.15, res=RES):
    """A square box cut in two by a straight wall through its centre at ``angle_deg`` from
    the rows, ``wall_m`` thick, with a gap of ``gap_m`` centred on the box's centre."""
    n = cells(size_m) if res == RES else int(round(size_m / res))
    b = boxed(n, n)
    th = np.radians(angle_deg)
    y, x = np.mgrid[0:n, 0:n] + 0.5
    y, x = (y - n / 2) * res, (x - n / 2) * res
    along = x * np.cos(th) - y * np.sin(th)
    across = x * np.sin(th) + y * np.cos(th)
    b |= np.abs(across) <= wall_m / 2
    b[(np.abs(across) <= wall_m / 2) & (np.abs(along) < gap_m / 2)] = False
    b[0, :] = b[-1, :] = b[:, 0] = b[:, -1] = True
    return b


@pytest.mark.parametrize("seed", range(8))
def test_nearest_blocking_matches_brute_force(seed):
    rng = np.random.default_rng(300 + seed)
    b = rng.random((int(rng.integers(1, 20)), int(rng.integers(1, 20)))) < rng.choice([0.02, 0.1, 0.4])
    nr, nc = nearest_blocking(b)
    want = naive_nearest_sq(b)
    rows, cols = np.mgrid[0:b.shape[0], 0:b.shape[1]]
    if not b.any():
        assert (nr == -1).all() and (nc == -1).all()
        return
    assert b[nr, nc].all()  # a blocking cell ...
    np.testing.assert_array_equal((nr - rows) ** 2 + (nc - cols) ** 2, want)  # ... at the least distance


@pytest.mark.parametrize("seed", range(10))
def test_door_lines_any_direction_match_naive(seed):
    rng = np.random.default_rng(400 + seed)
    if seed % 2:
        b = random_plan(rng, int(rng.integers(16, 28)), int(rng.integers(16, 28)))
    else:
        b = slanted_wall(float(rng.uniform(0, 90)), float(rng.uniform(0.5, 1.5)), size_m=2.6, res=0.1)
        b |= rng.random(b.shape) < 0.01
    kw = dict(resolution=0.1, min_jamb_m=float(rng.choice([0.0, 0.3])), band_m=float(rng.choice([0.0, 0.1, 0.2])),
              max_depth_m=float(rng.choice([0.3, 0.5])), open_margin_m=float(rng.choice([0.3, 0.5])))
    nr, nc = nearest_blocking(b)
    wy, wx = wall_axes(b, resolution=0.1)
    np.testing.assert_array_equal(door_lines(b, n_directions=0, **kw), naive_door_lines_any(b, nr, nc, wy, wx, **kw))


@pytest.mark.parametrize("seed", range(4))
def test_wall_axes_are_the_principal_axes(seed):
    rng = np.random.default_rng(500 + seed)
    b = slanted_wall(float(rng.uniform(0, 180)), 0.9, size_m=2.6, res=0.1) | (rng.random((26, 26)) < 0.05)
    wy, wx = wall_axes(b, resolution=0.1)
    want = naive_wall_axes(b, int(round(WALL_WINDOW_M / 0.1)))
    have = (wy != 0) | (wx != 0)
    np.testing.assert_array_equal(have, (want != 0).any(axis=2))
    np.testing.assert_allclose(np.hypot(wy, wx)[have], 1.0)
    # same axis up to sign
    np.testing.assert_allclose(np.abs(wy * want[..., 0] + wx * want[..., 1])[have], 1.0, atol=1e-9)


def test_any_direction_plans_have_door_lines():
    found = sum(door_lines(slanted_wall(float(a), 0.9, size_m=2.6, res=0.1), resolution=0.1, n_directions=0,
                           min_jamb_m=0.3).any() for a in (0, 20, 40, 60))
    assert found >= 3


@pytest.mark.parametrize("angle", [0.0, 10.0, 17.0, 30.0, 45.0, 72.0])
def test_door_in_a_wall_at_any_angle(angle):
    b = slanted_wall(angle, 0.9)
    door = detect_doors(b, resolution=RES)  # default: any direction
    assert door.any() and spaces(b, door) == 2
    assert spaces(b, np.zeros_like(door)) == 1
    # the door cells sit in and around the gap, nowhere else
    rows, cols = np.nonzero(door)
    centre = b.shape[0] / 2
    assert np.hypot(rows + 0.5 - centre, cols + 0.5 - centre).max() * RES < 0.9


def test_fixed_directions_miss_a_door_in_a_17_degree_wall():
    b = slanted_wall(17.0, 0.9)
    assert not detect_doors(b, resolution=RES, n_directions=4).any()
    assert detect_doors(b, resolution=RES, n_directions=0).any()


def test_wide_gap_in_a_slanted_wall_is_not_a_door():
    assert not detect_doors(slanted_wall(30.0, 2.5), resolution=RES).any()


def rotated_plan(side, res, angle_deg, centre):
    """Plan coordinates ``(x, y)`` (metres: x right, y down) of the cell centres of a
    ``side`` x ``side`` m square map at ``res``, the plan rotated by ``angle_deg`` about its
    point ``centre`` (x, y), which is the map's centre."""
    n = int(round(side / res))
    yy, xx = (np.mgrid[0:n, 0:n] + 0.5) * res - side / 2
    th = np.radians(angle_deg)
    return np.cos(th) * xx - np.sin(th) * yy + centre[0], np.sin(th) * xx + np.cos(th) * yy + centre[1]


def wall_with_object(gap_m, angle_deg, *, res=RES):
    """Blocking of a plan 10 m x 6 m (metres: x right, y down) rotated by ``angle_deg`` about its
    centre: a 0.1 m wall at x = 5 m with a 0.9 m door at y 1.0-1.9 m and, further along, a
    second opening at y 3.0 m onwards in which a round object of 0.6 m diameter stands,
    ``gap_m`` from the wall's end on one side and from the wall going on on the other."""
    d = 0.6
    y0 = 3.0
    y1 = y0 + 2 * gap_m + d
    cy, cx = y0 + gap_m + d / 2, 5.05
    x, y = rotated_plan(12.0, res, angle_deg, (5.0, 3.0))  # the rotated plan fits in a 12 m square
    outside = (x < 0.05) | (x > 9.95) | (y < 0.05) | (y > 5.95)
    wall = (np.abs(x - 5.05) <= 0.05) & ~((y >= 1.0) & (y <= 1.9)) & ~((y >= y0) & (y <= y1))
    obj = (x - cx) ** 2 + (y - cy) ** 2 <= (d / 2) ** 2
    return outside | wall | obj


@pytest.mark.parametrize("angle", [0.0, 17.0, 30.0, 45.0])
def test_gap_narrower_than_the_robot_beside_an_object_keeps_the_door(angle):
    # 0.1 m gaps beside the object: the robot (r = 0.2 m) cannot pass, the two rooms are two
    # spaces and the door between them stays; as 8-connected free cells they are one space.
    b = wall_with_object(0.1, angle)
    assert door_lines(b, resolution=RES).any()
    door = detect_doors(b, resolution=RES, robot_radius_m=0.2)
    assert door.any()
    # The gaps still join the free cells (apart from single cells the rotation leaves).
    sizes = np.bincount(ndimage.label(~b & ~door, structure=EIGHT)[0].ravel())[1:]
    assert (sizes * RES ** 2 >= 1.0).sum() == 1
    assert not detect_doors(b, resolution=RES, robot_radius_m=0.0).any()


@pytest.mark.parametrize("angle", [0.0, 17.0, 30.0, 45.0])
def test_gap_the_robot_passes_beside_an_object_gives_the_eight_connected_answer(angle):
    # 0.5 m gaps (narrower than a door, wider than the robot's 0.4 m): the disc passes, so the
    # spaces are those of the 8-connected test. Straight (0°, 45°) the door is dropped (one
    # space); at 17° and 30° the slanted gaps are door lines of their own, which then cut
    # both gaps and every band stays, with either test.
    b = wall_with_object(0.5, angle)
    assert door_lines(b, resolution=RES).any()
    door = detect_doors(b, resolution=RES, robot_radius_m=0.2)
    assert np.array_equal(door, detect_doors(b, resolution=RES, robot_radius_m=0.0))
    if angle in (0.0, 45.0):
        assert not door.any()


def test_robot_radius_zero_is_the_eight_connected_test():
    # Without a disc the spaces are the 8-connected free cells: the naive area test.
    rng = np.random.default_rng(3)
    for _ in range(5):
        b, c0, t, g = two_rooms(0.9)
        b |= rng.random(b.shape) < 0.02
        lines = door_lines(b, resolution=RES)
        want = naive_keep_bands(b, lines, np.zeros_like(b), resolution=RES, min_side_area_m2=4.0)
        got = detect_doors(b, resolution=RES, robot_radius_m=0.0)
        assert np.array_equal(got, want)


def test_bad_robot_radius():
    with pytest.raises(ConfigError, match="robot_radius_m"):
        detect_doors(boxed(10, 10), resolution=RES, robot_radius_m=-0.1)


def room_with_cabinet(end_gap_m, angle_deg, *, res=RES, wall=False):
    """Blocking and labels (room 0, doorway 2, -1 blocked) of a plan 8 m x 6 m (x right, y
    down) rotated by ``angle_deg`` about its centre: a cabinet 0.3 m x (4.8 - ``end_gap_m``) m
    at x 4.0-4.3 m from y = 1.2 m, leaving a 1.2 m gap to the upper wall that the classifier
    labelled doorway and ``end_gap_m`` to the lower wall. With ``wall`` the cabinet is a wall
    from y = 1.2 m to the lower wall instead, and the gap a door between two rooms."""
    x, y = rotated_plan(11.0, res, angle_deg, (4.0, 3.0))
    outside = (x < 0.05) | (x > 7.95) | (y < 0.05) | (y > 5.95)
    bottom = 5.95 if wall else 5.95 - end_gap_m
    cabinet = (x >= 4.0) & (x <= 4.3) & (y >= 1.2) & (y <= bottom)
    b = outside | cabinet
    lab = np.where(b, -1, 0)
    lab[~b & (x >= 4.0) & (x <= 4.3) & (y < 1.2)] = 2
    return b, lab


@pytest.mark.parametrize("angle", [0.0, 17.0, 30.0, 45.0])
def test_doorway_beside_a_cabinet_the_robot_gets_round_joins_nothing(angle):
    from topomap.doors import one_sided_doorways

    b, lab = room_with_cabinet(2.0, angle)
    patch = lab == 2
    assert patch.sum() * RES ** 2 > 0.3
    for r in (0.0, 0.2):
        one = one_sided_doorways(b, lab, door_label=2, resolution=RES, robot_radius_m=r)
        assert np.array_equal(one, patch)
    # the same opening in a wall between two rooms is a door
    b, lab = room_with_cabinet(2.0, angle, wall=True)
    assert not one_sided_doorways(b, lab, door_label=2, resolution=RES, robot_radius_m=0.2).any()


@pytest.mark.parametrize("angle", [0.0, 17.0, 30.0, 45.0])
def test_doorway_beside_a_cabinet_with_a_crack_at_its_other_end_stays(angle):
    # 0.1 m between the cabinet's lower end and the wall: the robot (0.2 m) cannot get round,
    # so the doorway joins two spaces; as 8-connected cells (radius 0) the crack joins them.
    from topomap.doors import one_sided_doorways

    b, lab = room_with_cabinet(0.1, angle)
    patch = lab == 2
    assert not one_sided_doorways(b, lab, door_label=2, resolution=RES, robot_radius_m=0.2).any()
    joined = ndimage.label(~b & ~patch, structure=EIGHT)[1] == 1
    one = one_sided_doorways(b, lab, door_label=2, resolution=RES, robot_radius_m=0.0)
    assert np.array_equal(one, patch if joined else np.zeros_like(patch))
    if angle == 0.0:
        assert joined


def test_doorway_into_a_closet_the_disc_does_not_fit_stays():
    # A 0.3 m deep closet behind a doorway: no disc centre in it, its cells are a space of
    # their own, and the doorway joins two spaces.
    from topomap.doors import one_sided_doorways

    b = boxed(cells(4.0), cells(4.0))
    b[cells(2.0):cells(2.1), :] = True      # a wall across at y = 2 m
    b[cells(2.4):, :] = True                 # the closet below it is 0.3 m deep ...
    b[cells(2.1):cells(2.4), cells(3.0):] = True  # ... and 2 m wide (x 1-3 m)
    b[cells(2.1):cells(2.4), :cells(1.0)] = True
    lab = np.where(b, -1, 0)
    lab[cells(2.0):cells(2.1), cells(1.5):cells(2.3)] = 2  # the opening, labelled doorway
    b[cells(2.0):cells(2.1), cells(1.5):cells(2.3)] = False
    assert not one_sided_doorways(b, lab, door_label=2, resolution=RES, robot_radius_m=0.2).any()
    # an 8-connected test sees two spaces as well
    assert not one_sided_doorways(b, lab, door_label=2, resolution=RES, robot_radius_m=0.0).any()


def test_one_sided_doorways_errors():
    from topomap.doors import one_sided_doorways

    b, lab = room_with_cabinet(2.0, 0.0)
    with pytest.raises(MapError, match="same shape"):
        one_sided_doorways(b, lab[:-1], door_label=2, resolution=RES)
    with pytest.raises(ConfigError, match="robot_radius_m"):
        one_sided_doorways(b, lab, door_label=2, resolution=RES, robot_radius_m=-1.0)
    with pytest.raises(ConfigError, match="resolution"):
        one_sided_doorways(b, lab, door_label=2, resolution=0.0)
    assert not one_sided_doorways(b, np.where(b, -1, 0), door_label=2, resolution=RES).any()


def test_doorway_between_two_classes_the_robot_gets_round_stays():
    # The cabinet plan with the floor right of the cabinet labelled corridor: the doorway
    # patch joins a room and a corridor, a door the classifier drew short; it stays.
    from topomap.doors import one_sided_doorways

    b, lab = room_with_cabinet(2.0, 0.0)
    lab[(lab == 0) & (np.arange(lab.shape[1])[None, :] >= lab.shape[1] // 2 + cells(0.3))] = 1  # x > 4.3 m
    assert set(np.unique(lab).tolist()) == {-1, 0, 1, 2}
    assert not one_sided_doorways(b, lab, door_label=2, resolution=RES, robot_radius_m=0.2).any()


@pytest.mark.parametrize("seed", range(6))
def test_precomputed_geometry_gives_the_same_doors(seed):
    # door_geometry computed beforehand (a build computes it beside the classification) and
    # passed in: the same doors and one-sided doorways as computing it inside.
    from topomap.doors import door_geometry, one_sided_doorways

    rng = np.random.default_rng(200 + seed)
    b = random_plan(rng, 40, 44)
    lab = np.where(b, -1, rng.integers(0, 2, b.shape))
    lab[(rng.random(b.shape) < 0.05) & ~b] = 2
    kw = dict(resolution=0.1, min_jamb_m=0.2, band_m=0.1, robot_radius_m=float(rng.choice([0.0, 0.1, 0.2])))
    geometry = door_geometry(b, **kw)
    assert np.array_equal(geometry.lines, door_lines(b, resolution=0.1, min_jamb_m=0.2, band_m=0.1))
    assert (geometry.fits is None) == (kw["robot_radius_m"] == 0.0)
    lines = geometry.lines.copy()
    for area in (0.5, 2.0):
        want = detect_doors(b, lab, door_label=2, min_side_area_m2=area, **kw)
        got = detect_doors(b, lab, door_label=2, min_side_area_m2=area, geometry=geometry, **kw)
        np.testing.assert_array_equal(got, want)
    r = kw["robot_radius_m"]
    np.testing.assert_array_equal(
        one_sided_doorways(b, lab, door_label=2, resolution=0.1, robot_radius_m=r, geometry=geometry),
        one_sided_doorways(b, lab, door_label=2, resolution=0.1, robot_radius_m=r))
    np.testing.assert_array_equal(geometry.lines, lines)  # not modified
    with pytest.raises(MapError, match="door geometry"):
        detect_doors(b[:, :-1], lab[:, :-1], door_label=2, geometry=geometry, **kw)
    with pytest.raises(MapError, match="door geometry"):
        one_sided_doorways(b[:-1], lab[:-1], door_label=2, resolution=0.1, geometry=geometry)
