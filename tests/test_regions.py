import numpy as np
import pytest

from topomap.errors import ConfigError, LabelError
from topomap.regions import correct_labels, find_regions
from tests.naive_regions import (naive_connections, naive_contact_candidates,
                                 naive_correct_labels, naive_region_partition, naive_wall_lengths)

CLASSES = ["room", "corridor", "doorway"]
ROOM, CORR, DOOR = 0, 1, 2
RES = 0.1  # 1 cell = 0.01 m²


def random_labels(rng, shape, k=3, p_free=0.7):
    lab = rng.integers(0, k, size=shape)
    lab[rng.random(shape) > p_free] = -1
    return lab


def same_partition(a, b):
    """True if integer rasters a and b group the cells identically (0 ↔ 0)."""
    if not np.array_equal(a == 0, b == 0):
        return False
    pa, pb = a[a > 0], b[b > 0]
    pairs = np.unique(np.stack([pa, pb], axis=1), axis=0)
    return (len(np.unique(pairs[:, 0])) == len(pairs)
            and len(np.unique(pairs[:, 1])) == len(pairs))


# ------------------------------------------------------------------ find_regions

@pytest.mark.parametrize("seed", range(12))
def test_regions_match_scipy_label(seed):
    rng = np.random.default_rng(seed)
    shape = tuple(rng.integers(1, 25, size=2))
    lab = random_labels(rng, shape, k=int(rng.integers(1, 4)), p_free=rng.uniform(0.3, 1))
    reg = find_regions(lab)
    assert reg.ids.dtype == np.int32
    assert same_partition(reg.ids, naive_region_partition(lab))
    assert reg.n == len(np.unique(reg.ids[reg.ids > 0]))
    for i in range(reg.n):
        cells = reg.ids == i + 1
        assert reg.n_cells[i] == cells.sum()
        assert np.all(lab[cells] == reg.label[i])


def test_region_ids_follow_raster_order():
    rng = np.random.default_rng(5)
    reg = find_regions(random_labels(rng, (30, 30)))
    flat = reg.ids.ravel()
    firsts = [np.flatnonzero(flat == i)[0] for i in range(1, reg.n + 1)]
    assert firsts == sorted(firsts)


@pytest.mark.parametrize("seed", range(10))
def test_connections_match_brute_force(seed):
    rng = np.random.default_rng(100 + seed)
    shape = tuple(rng.integers(1, 14, size=2))
    reg = find_regions(random_labels(rng, shape, p_free=rng.uniform(0.4, 1)))
    ref = naive_connections(reg.ids)
    got = {tuple(p): j for j, p in enumerate(reg.pairs.tolist())}
    assert set(got) == set(ref)
    assert reg.pairs.tolist() == sorted(reg.pairs.tolist())
    for key, j in got.items():
        border, contacts, mids = ref[key]
        assert reg.border[j] == border
        assert reg.contacts[j] == contacts
        cand = naive_contact_candidates(mids)
        assert np.any(np.all(np.isclose(cand, reg.contact_rc[j]), axis=1))


def test_diagonal_only_contact_has_zero_border():
    lab = np.array([[0, -1], [-1, 1]])
    reg = find_regions(lab)
    assert reg.pairs.tolist() == [[1, 2]]
    assert reg.border.tolist() == [0] and reg.contacts.tolist() == [1]
    assert reg.contact_rc.tolist() == [[0.5, 0.5]]


def test_straight_border_and_contact_point():
    lab = np.full((5, 6), ROOM)
    lab[:, 3:] = CORR
    reg = find_regions(lab)
    assert reg.border.tolist() == [5]           # five shared cell edges
    assert reg.contacts.tolist() == [5 + 2 * 4]  # plus the diagonals
    assert reg.contact_rc.tolist() == [[2.0, 2.5]]


def test_edge_cases():
    assert find_regions(np.full((3, 4), -1)).n == 0
    one = find_regions(np.array([[2]]))
    assert one.n == 1 and one.label.tolist() == [2] and one.pairs.shape == (0, 2)
    assert find_regions(np.zeros((0, 5), int)).n == 0


def test_find_regions_does_not_mutate_and_rejects_bad_input():
    lab = np.array([[0, 1], [1, 0]])
    before = lab.copy()
    find_regions(lab)
    assert np.array_equal(lab, before)
    with pytest.raises(LabelError, match="2-D"):
        find_regions(np.zeros(4, int))
    with pytest.raises(LabelError, match="integer"):
        find_regions(np.zeros((2, 2)))
    with pytest.raises(LabelError, match=">= 0 or -1"):
        find_regions(np.array([[-2, 0]]))


# ------------------------------------------------------------------ correct_labels

def correct(lab, **kw):
    return correct_labels(lab, classes=CLASSES, resolution=RES, **kw)


def test_tiny_room_island_in_corridor_flips():
    lab = np.full((10, 20), CORR)
    lab[4:6, 8:10] = ROOM  # 0.04 m² < 1 m²
    out = correct(lab)
    assert np.all(out == CORR)


def test_doorway_with_one_neighbour_becomes_that_neighbour():
    lab = np.full((20, 20), ROOM)
    lab[5:9, 5:9] = DOOR  # 0.16 m² > 0.1 m², but only one neighbour
    assert np.all(correct(lab) == ROOM)


def test_small_doorway_between_two_rooms_flips_and_rooms_merge():
    lab = np.full((12, 25), -1)
    lab[:, 0:12] = ROOM
    lab[:, 13:25] = ROOM
    lab[5:8, 12] = DOOR  # 3 cells = 0.03 m² < 0.1 m²
    out = correct(lab)
    assert np.all(out[lab >= 0] == ROOM) and np.all(out[lab < 0] == -1)
    assert find_regions(out).n == 1


def test_big_doorway_between_room_and_corridor_stays():
    lab = np.full((12, 25), -1)
    lab[:, 0:12] = ROOM
    lab[:, 13:25] = CORR
    lab[4:8, 12] = DOOR
    lab[4:8, 11] = DOOR  # 8 cells = 0.08 m²: too small at 0.1 ...
    out = correct(lab, min_door_area_m2=0.05)  # ... but kept with a 0.05 m² threshold
    assert np.array_equal(out, lab)
    assert not np.array_equal(correct(lab), lab)  # and flipped with the paper's 0.1 m²


def test_doorway_larger_than_max_door_area_flips():
    lab = np.full((12, 25), -1)
    lab[:, 0:12] = ROOM
    lab[:, 13:25] = CORR
    lab[2:10, 10:15] = DOOR  # 40 cells = 0.4 m², joins room and corridor
    assert np.array_equal(correct(lab, max_door_area_m2=0.5), lab)  # below the bound: a door
    out = correct(lab, max_door_area_m2=0.3)  # above it: clutter, takes its main neighbour's label
    assert not np.any(out == DOOR)
    assert np.array_equal(out[lab != DOOR], lab[lab != DOOR])
    with pytest.raises(ConfigError, match="max_door_area_m2"):
        correct(lab, max_door_area_m2=-1.0)


def test_enclosed_pocket_joins_its_only_neighbour():
    lab = np.full((30, 30), ROOM)
    lab[10:20, 10:20] = CORR  # 1 m² of corridor inside a room, no door of its own
    assert np.array_equal(correct(lab), lab)  # off by default
    assert np.all(correct(lab, max_enclosed_area_m2=1.5) == ROOM)
    assert np.array_equal(correct(lab, max_enclosed_area_m2=0.5), lab)  # larger than the bound
    # A doorway on one side that leads into the same room: the pocket is open to the room
    # along its other three sides (30 cell edges against 10), so it joins; then the doorway
    # leads from the room to itself and joins too (rule 2).
    lab[10:20, 9] = DOOR
    assert np.array_equal(correct(lab, min_door_area_m2=0.05), lab)
    assert np.all(correct(lab, max_enclosed_area_m2=1.5, min_door_area_m2=0.05) == ROOM)
    # A small room walled off from the corridor around it except for its doorway and a gap of
    # one cell: more doorway border than corridor border, so it is a room of its own.
    lab = np.full((30, 30), CORR)
    lab[9:21, 9:21] = -1
    lab[10:20, 10:20] = ROOM
    lab[10:20, 9] = DOOR
    lab[9, 15] = ROOM
    out = correct(lab, max_enclosed_area_m2=1.5, min_door_area_m2=0.05)
    assert np.array_equal(out, lab)


def test_pocket_between_two_doors_joins_when_open_wider_than_a_door():
    # A room (rows 0-29) with a 2 m x 1 m corridor nook (rows 30-39, cols 10-29) below it,
    # between two doorways (cols 5-9 and 30-34, rows 30-44) that lead to a corridor and a
    # room beyond a wall (rows 45-49). The nook shares 20 cell edges (2 m) with the room
    # and as many with its two doorways.
    lab = np.full((50, 45), -1)
    lab[0:30, 0:45] = ROOM
    lab[30:40, 10:30] = CORR
    lab[30:45, 5:10] = DOOR
    lab[30:45, 30:35] = DOOR
    lab[45:50, 0:20] = CORR
    lab[45:50, 25:45] = ROOM
    kw = dict(max_enclosed_area_m2=5.0, min_door_area_m2=0.05)
    assert np.array_equal(correct(lab, **kw), lab)  # not more room border than doorway border
    out = correct(lab, open_border_m=1.4, **kw)  # open along 2 m > 1.4 m: part of the room
    assert np.all(out[30:40, 10:30] == ROOM)
    assert np.array_equal(out[lab != CORR], lab[lab != CORR])
    assert np.all(out[45:50, 0:20] == CORR)
    assert np.array_equal(correct(lab, open_border_m=2.5, **kw), lab)  # 2 m is not above 2.5 m


def test_corridor_piece_by_a_rooms_door_joins_the_room():
    # A room (left) and a corridor (right) with a doorway between them; a 2 m² corridor
    # piece inside the room just behind the doorway: it only leads into the room.
    lab = np.full((40, 61), -1)
    lab[:, 0:40] = ROOM
    lab[:, 41:61] = CORR
    lab[15:25, 40] = DOOR          # the doorway in the wall (column 40)
    lab[12:28, 28:40] = CORR       # the piece inside the room: 16 x 12 cells
    out = correct(lab, join_enclosed_corridors=True, min_door_area_m2=0.05)
    assert np.all(out[:, 0:40] == ROOM)            # the piece joined the room ...
    assert np.all(out[15:25, 40] == DOOR)          # ... the door stays ...
    assert np.all(out[:, 41:61] == CORR)           # ... and the real corridor too
    assert np.array_equal(correct(lab, min_door_area_m2=0.05), lab)  # rule off: unchanged


def test_corridor_band_across_a_room_between_its_doors_joins_the_room():
    # A room (rows 0-29) with two doors in its top wall, off a corridor above; the scans between
    # the doors called a 3-cell band across the whole room corridor, cutting it in two halves.
    lab = np.full((40, 60), -1)
    lab[0:8, :] = CORR                 # the corridor
    lab[10:40, 0:60] = ROOM            # the room below the wall (row 8-9)
    lab[8:10, 10:14] = DOOR            # two doors through the wall
    lab[8:10, 46:50] = DOOR
    lab[10:40, 28:31] = CORR           # the band, from the top wall to the bottom
    lab[10:13, 11:47] = CORR           # ... reaching both doors along the wall
    kw = dict(join_enclosed_corridors=True, min_door_area_m2=0.01, min_room_area_m2=0.1,
              max_enclosed_area_m2=5.0)
    before = correct(lab, **kw)
    assert np.all(before[10:40, 28:31] == CORR)      # rule 5 sees two rooms: the band stays
    out = correct(lab, join_corridor_bands=True, **kw)
    assert np.all(out[10:40, :] == ROOM)             # one room again ...
    assert np.all(out[8:10, 10:14] == DOOR) and np.all(out[0:8] == CORR)  # ... doors and corridor kept
    # A band larger than max_enclosed_area_m2 (here 1.9 m²) is a corridor of its own: it stays.
    assert np.array_equal(correct(lab, join_corridor_bands=True, **dict(kw, max_enclosed_area_m2=1.5)), before)
    # A doorless passage between two rooms stays (it touches no doorway).
    lab = np.full((20, 60), ROOM)
    lab[:, 25:35] = CORR
    assert np.array_equal(correct(lab, join_corridor_bands=True, join_enclosed_corridors=True), lab)
    # So does a corridor open to the two rooms when it is larger than max_enclosed_area_m2.
    lab = np.full((40, 60), -1)
    lab[0:8, :] = CORR
    lab[10:40, :] = ROOM
    lab[8:10, 10:14] = DOOR
    lab[8:10, 28:31] = CORR            # the band runs through the wall into the corridor
    lab[10:40, 28:31] = CORR
    kw = dict(join_enclosed_corridors=True, join_corridor_bands=True, min_door_area_m2=0.01,
              max_enclosed_area_m2=5.0)
    assert np.all(correct(lab, **kw)[10:40, 28:31] == CORR)


def test_corridor_that_is_a_passage_stays():
    # A corridor between two rooms (open to both, no doorways) is a passage: stays.
    lab = np.full((20, 60), ROOM)
    lab[:, 25:35] = CORR
    assert np.array_equal(correct(lab, join_enclosed_corridors=True), lab)
    # A corridor with one room at its end but more doorway border than room border stays.
    lab = np.full((30, 60), -1)
    lab[:, 0:30] = ROOM
    lab[10:14, 30:60] = CORR       # 4 cells wide, touches the room along 4 cells
    for c in (35, 42, 49, 56):
        lab[14, c:c + 3] = DOOR    # four doors of 3 cells below it, into little rooms
        lab[15:20, c - 1:c + 4] = ROOM
    out = correct(lab, join_enclosed_corridors=True, min_door_area_m2=0.01, min_room_area_m2=0.1)
    assert np.all(out[10:14, 30:60] == CORR)
    # ... and a corridor piece larger than the room it opens on stays too
    lab = np.full((20, 60), CORR)
    lab[:, 0:10] = ROOM
    assert np.array_equal(correct(lab, join_enclosed_corridors=True), lab)


def test_corridor_strip_open_along_a_room_joins_it_whatever_its_doors():
    # A room (rows 0-29) with a corridor strip along its lower side (rows 30-39, 4 m x 1 m),
    # open to the room along 3 m (a wall closes cols 0-9 of row 29), and three doorways
    # (rows 40-44; 12, 14 and 12 cells wide) in the wall below, into a room beyond: 38 cell
    # edges of doorway border against 30 of room border.
    lab = np.full((60, 40), -1)
    lab[0:29, :] = ROOM
    lab[29, 10:] = ROOM
    lab[30:40, :] = CORR
    lab[40:45, :] = DOOR
    lab[40:45, 12] = lab[40:45, 27] = -1
    lab[45:60, :] = ROOM
    kw = dict(join_enclosed_corridors=True, min_door_area_m2=0.01)
    assert np.array_equal(correct(lab, **kw), lab)  # rule 5 by border alone: it stays
    out = correct(lab, corridor_open_share=0.25, **kw)  # open along its longer side: it joins
    assert np.all(out[30:40] == ROOM)
    assert np.array_equal(out[40:], lab[40:])  # the doorways stay doorways, the room beyond too
    # its outline is about 100 cells (40 + 40 + 10 + 10), 30 of them open to the room: a share
    # of 0.35 leaves it alone
    assert np.array_equal(correct(lab, corridor_open_share=0.35, **kw), lab)
    # a strip larger than the room it opens on stays (a corridor, not a piece of the room)
    big = lab.copy()
    big[0:29, :] = -1
    big[20:29, :] = ROOM
    assert np.array_equal(correct(big, corridor_open_share=0.25, **kw), big)


def test_corridor_with_a_doorless_opening_into_a_room_stays():
    # A corridor (rows 30-39, 6 m) along the lower side of a room that is walled off from it
    # except for an opening of 1 m (a missing door), with doorways below into other rooms:
    # open along 1 m of an outline of ~14 m, far less than a quarter; it stays a corridor.
    lab = np.full((60, 60), -1)
    lab[0:29, :] = ROOM
    lab[29, 20:30] = ROOM          # the opening in the wall (row 29)
    lab[30:40, :] = CORR
    for c in (2, 22, 42):
        lab[40:45, c:c + 14] = DOOR
        lab[45:60, c - 2:c + 16] = ROOM
    out = correct(lab, join_enclosed_corridors=True, corridor_open_share=0.25, min_door_area_m2=0.01)
    assert np.all(out[30:40] == CORR)


def test_small_region_takes_label_of_longest_border():
    lab = np.full((10, 10), -1)
    lab[:, :5] = CORR
    lab[:, 7:] = ROOM
    lab[2:7, 5:7] = DOOR
    lab[0:2, 5] = ROOM  # small room: 2 edges with the corridor, 1 with the door
    out = correct(lab, min_room_area_m2=0.05, min_door_area_m2=0.0)
    assert np.all(out[0:2, 5] == CORR)
    out[0:2, 5] = ROOM
    assert np.array_equal(out, lab)  # nothing else changed


def test_region_without_neighbours_keeps_label():
    lab = np.full((6, 6), -1)
    lab[2:4, 2:4] = ROOM
    assert np.array_equal(correct(lab), lab)
    lab[2:4, 2:4] = DOOR
    assert np.array_equal(correct(lab), lab)


def test_two_tiny_neighbours_do_not_oscillate():
    lab = np.array([[ROOM, CORR]])
    out = correct(lab, max_passes=5)
    assert len(np.unique(out)) == 1


@pytest.mark.parametrize("seed", range(6))
def test_fixed_point_reached_on_noise(seed):
    rng = np.random.default_rng(seed)
    lab = random_labels(rng, (30, 40), p_free=0.9)
    before = lab.copy()
    out = correct(lab)
    assert np.array_equal(lab, before)
    assert np.array_equal(out == -1, lab == -1)
    assert np.array_equal(correct(out), out)
    # No region left that a rule would flip.
    reg = find_regions(out)
    n_nb = np.bincount(reg.pairs.ravel(), minlength=reg.n + 1)[1:]
    area = reg.n_cells * RES ** 2
    door = reg.label == DOOR
    bad = np.where(door, (area < 0.1) | (n_nb < 2), area < 1.0) & (n_nb > 0)
    assert not bad.any()


def test_correction_is_deterministic():
    rng = np.random.default_rng(42)
    lab = random_labels(rng, (25, 25), p_free=0.85)
    assert np.array_equal(correct(lab), correct(lab.copy()))


def test_no_door_class_treats_everything_as_rooms():
    lab = np.full((10, 10), 0)
    lab[4, 4] = 1
    out = correct_labels(lab, classes=["room", "corridor"], resolution=RES)
    assert np.all(out == 0)


def test_correct_labels_errors():
    lab = np.zeros((3, 3), int)
    with pytest.raises(ConfigError, match="min_room_area_m2"):
        correct(lab, min_room_area_m2=-1)
    with pytest.raises(ConfigError, match="min_door_area_m2"):
        correct(lab, min_door_area_m2=float("nan"))
    with pytest.raises(ConfigError, match="resolution"):
        correct_labels(lab, classes=CLASSES, resolution=0)
    with pytest.raises(ConfigError, match="max_passes"):
        correct(lab, max_passes=0)
    with pytest.raises(LabelError, match="class index 3"):
        correct(np.full((2, 2), 3))


@pytest.mark.parametrize("seed", range(12))
def test_ids_and_touching_pairs_match_numpy_reference(seed):
    from tests.naive_regions import naive_raster_ids, naive_touching_pairs
    from topomap.regions import _touching_pairs

    rng = np.random.default_rng(300 + seed)
    shape = tuple(int(v) for v in rng.integers(1, 40, size=2))
    k = int(rng.integers(1, 4))
    lab = random_labels(rng, shape, k=k, p_free=rng.uniform(0.3, 1))
    reg = find_regions(lab)
    np.testing.assert_array_equal(reg.ids, naive_raster_ids(lab))
    for i in range(reg.n):  # the class of a region is the label of (any of) its cells
        assert reg.label[i] == lab[reg.ids == i + 1][0]
    got = _touching_pairs(reg.ids, reg.n)
    ref = naive_touching_pairs(reg.ids, reg.n)
    # The same pairs, in raster order of their midpoints (row, then column).
    code, mr, mc, _ = got
    assert np.all((np.diff(mr) > 0) | ((np.diff(mr) == 0) & (np.diff(mc) >= 0)))
    key = lambda x: np.lexsort((x[0], x[2], x[1]))  # noqa: E731 - midpoint, then code
    for g, r in zip(got, ref):
        np.testing.assert_array_equal(g[key(got)], r[key(ref)])


@pytest.mark.parametrize("seed", range(16))
def test_connections_equal_the_direction_by_direction_reference(seed):
    # Sorted by midpoint, the pairs' order is the stable lexsort of the pairs taken direction by
    # direction except between the two diagonals of a 2 x 2 block (one midpoint); every result
    # of _connections, the contact points' snap included, must be exactly the same.
    from tests.naive_regions import naive_sorted_connections
    from topomap.regions import _connections

    rng = np.random.default_rng(700 + seed)
    shape = tuple(int(v) for v in rng.integers(1, 30, size=2))
    lab = random_labels(rng, shape, k=int(rng.integers(2, 5)), p_free=rng.uniform(0.5, 1))
    if seed % 4 == 0:  # checkerboards of two labels: diagonal pairs at every block's midpoint
        rr, cc = np.indices(shape)
        lab = np.where(rng.random(shape) < 0.8, (rr + cc) % 2, lab)
    reg = find_regions(lab)
    got = _connections(reg.ids, reg.n)
    ref = naive_sorted_connections(reg.ids, reg.n)
    for g, r in zip(got, ref):
        assert g.dtype == r.dtype and g.shape == r.shape
        assert g.tobytes() == r.tobytes()
    pairs, border, contacts, _ = _connections(reg.ids, reg.n, contact_points=False)
    for g, r in zip((pairs, border, contacts), ref):
        assert g.tobytes() == r.tobytes()


def test_label_components_snake_and_checkerboard():
    # A snake joins only through its far ends; a checkerboard joins only diagonally.
    from tests.naive_regions import naive_raster_ids

    snake = np.full((7, 9), -1)
    snake[0, :] = snake[2, :] = snake[4, :] = snake[6, :] = 0
    snake[1, -1] = snake[3, 0] = snake[5, -1] = 0
    board = (np.indices((6, 7)).sum(axis=0) % 2).astype(np.int64)
    for lab in (snake, board, np.zeros((1, 1), np.int64), np.full((3, 3), -1)):
        np.testing.assert_array_equal(find_regions(lab).ids, naive_raster_ids(lab))
    assert find_regions(snake).n == 1
    assert find_regions(board).n == 2


@pytest.mark.parametrize("seed", range(6))
def test_correction_matches_recomputing_regions_every_pass(seed):
    # correct_labels finds the regions once and merges them on the region graph; the
    # reference repaints the raster and recomputes the regions after every pass.
    rng = np.random.default_rng(300 + seed)
    for case in range(12):
        H, W = (int(v) for v in rng.integers(2, 28, size=2))
        lab = random_labels(rng, (H, W), p_free=float(rng.uniform(0.4, 1.0)))
        if case % 2:  # blocky rasters: larger regions, several passes
            lab = np.repeat(np.repeat(lab, 2, axis=0), 2, axis=1)[:H, :W]
        kw = dict(min_room_area_m2=float(rng.uniform(0, 0.3)),
                  min_door_area_m2=float(rng.uniform(0, 0.05)),
                  max_door_area_m2=(None, 0.08)[case % 3 == 0],
                  max_enclosed_area_m2=(0.0, 0.2)[case % 4 == 1],
                  open_border_m=(0.0, 0.5)[case % 3 == 1],
                  join_enclosed_corridors=bool(case % 5 < 3),
                  corridor_open_share=(0.0, 0.25, 0.1)[case % 3],
                  join_corridor_bands=bool(case % 7 < 4),
                  max_passes=(100, 1, 2)[case % 3])
        expect = naive_correct_labels(lab, classes=CLASSES, resolution=RES, **kw)
        out = correct(lab, **kw)
        assert out.dtype == np.int64
        np.testing.assert_array_equal(out, expect)


@pytest.mark.parametrize("seed", range(10))
def test_label_components_runs_equal_scipy_per_label(seed):
    # The run-based union-find: ids in raster order of first cells (scipy.ndimage.label per
    # label, renumbered), their count, and each id's first cell; blocky rasters make runs of
    # equal labels that touch runs of other labels end to end.
    from tests.naive_regions import naive_raster_ids
    from topomap.regions import _label_components

    rng = np.random.default_rng(900 + seed)
    H, W = (int(v) for v in rng.integers(1, 40, size=2))
    lab = rng.integers(-1, 3, size=(H, W)).astype(np.int64)
    if seed % 2:
        lab = np.repeat(np.repeat(lab, 3, axis=0), 2, axis=1)[:H, :W].copy()
    if seed == 4:
        lab[:] = -1  # no runs at all
    ids, n, first = _label_components(lab)
    want = naive_raster_ids(lab)
    assert ids.dtype == np.int32
    np.testing.assert_array_equal(ids, want)
    assert n == int(want.max()) if want.size else n == 0
    flat = want.ravel()
    want_first = np.array([int(np.flatnonzero(flat == k)[0]) for k in range(1, n + 1)], np.int64)
    np.testing.assert_array_equal(first, want_first)
    # ... and the cells of each id, from its runs
    from topomap.regions import _components

    ids2, n2, first2, n_cells = _components(lab)
    assert n2 == n and np.array_equal(ids2, ids) and np.array_equal(first2, first)
    assert n_cells.dtype == np.int64
    np.testing.assert_array_equal(n_cells, [int((flat == k).sum()) for k in range(1, n + 1)])


@pytest.mark.parametrize("seed", range(8))
def test_label_mask_equals_scipy_label_with_eight_connectivity(seed):
    from scipy import ndimage

    from topomap.regions import label_mask

    rng = np.random.default_rng(seed)
    mask = rng.random(tuple(rng.integers(1, 30, size=2))) < rng.uniform(0.2, 0.8)
    ids, n = label_mask(mask)
    want, n_want = ndimage.label(mask, structure=np.ones((3, 3), bool))
    assert ids.dtype == np.int32 and n == n_want
    assert np.array_equal(ids, want)  # same numbering: raster order of first cells


# ------------------------------------------------------------------ lengths and open strips

@pytest.mark.parametrize("angle", [0.0, 10.0, 17.0, 22.5, 30.0, 45.0, 60.0, 80.0])
def test_border_length_is_nearly_the_same_at_any_angle(angle):
    from topomap.regions import border_length

    # A disc of radius 150 cells cut by a straight line through its centre: the border is a
    # chord of 300 cells. Shared cell edges count it 300 (|cos| + |sin|), up to 1.41 x at 45°;
    # the Crofton estimate stays within a few per cent of the true length.
    H = 400
    yy, xx = np.mgrid[0:H, 0:H] - H / 2
    t = np.radians(angle)
    side = (yy * np.cos(t) - xx * np.sin(t)) > 0.3
    lab = np.where(yy ** 2 + xx ** 2 < 150 ** 2, side.astype(np.int64), -1)
    reg = find_regions(lab)
    assert reg.n == 2 and reg.pairs.shape == (1, 2)
    length = border_length(reg.border, reg.contacts)[0]
    assert 0.93 * 300 < length < 1.04 * 300
    raw = (abs(np.cos(t)) + abs(np.sin(t))) * 300
    assert abs(reg.border[0] - raw) < 0.02 * raw  # the count it replaces does depend on the angle


def test_region_outlines_match_counting_cell_by_cell():
    from tests.naive_regions import naive_crofton
    from topomap.regions import region_outlines

    rng = np.random.default_rng(7)
    for _ in range(6):
        lab = random_labels(rng, tuple(int(v) for v in rng.integers(3, 20, size=2)))
        reg = find_regions(lab)
        want = [naive_crofton(reg.ids, i) for i in range(1, reg.n + 1)]
        np.testing.assert_allclose(region_outlines(reg), want)


def _three_bands(middle_rows=(15, 25), width=60, height=40, middle=CORR):
    """A room of ``height`` x ``width`` cells cut across by a band of ``middle`` rows."""
    lab = np.full((height, width), ROOM)
    lab[middle_rows[0]:middle_rows[1]] = middle
    return lab


def _relabelled(lab, new):
    from topomap.region_classes import relabel_regions

    return relabel_regions(find_regions(lab), new)


def test_strip_across_a_room_joins_the_room_parts_of_its_class():
    from topomap.regions import merge_open_regions

    # The band across a room between its two doors that the scans called corridor and the
    # region step room: open along both long sides, 120 of its ~140 cells of outline.
    lab = _three_bands()
    reg = _relabelled(lab, np.full(lab.shape, ROOM))
    assert reg.n == 3
    out = merge_open_regions(reg, min_border=14.0, exclude_label=DOOR)
    whole = find_regions(np.full(lab.shape, ROOM))
    assert out.n == 1
    for name in ("ids", "label", "n_cells", "pairs", "border", "contacts", "contact_rc"):
        np.testing.assert_array_equal(getattr(out, name), getattr(whole, name))
    # off, another class, doorways, or borders no longer than min_border: nothing joins
    assert merge_open_regions(reg, min_border=61 * 0.95, exclude_label=DOOR) is reg
    assert merge_open_regions(_relabelled(lab, np.where(lab == CORR, DOOR, ROOM)), min_border=14.0,
                              exclude_label=DOOR).n == 3
    reg2 = _relabelled(lab, np.where(lab == CORR, CORR, ROOM))
    assert merge_open_regions(reg2, min_border=14.0, exclude_label=DOOR) is reg2


def test_pieces_that_are_places_do_not_join():
    from topomap.regions import merge_open_regions

    # A strip larger than the two parts it lies between is no strip of theirs.
    lab = _three_bands(middle_rows=(5, 35))
    reg = _relabelled(lab, np.full(lab.shape, ROOM))
    assert merge_open_regions(reg, min_border=14.0) is reg
    # A nook between two rooms, walled on two sides, open to each along one side (half of its
    # outline open: below two thirds): the piece in front of two offices' doors stays.
    lab = np.full((30, 40), -1)
    lab[0:30, 0:15] = ROOM       # left room
    lab[0:30, 25:40] = ROOM      # right room
    lab[10:20, 15:25] = CORR     # nook between them: open left and right, walls above, below
    reg = _relabelled(lab, np.where(lab >= 0, ROOM, -1))
    assert reg.n == 3
    assert merge_open_regions(reg, min_border=5.0) is reg
    # open on three sides (a wall above only; the floor below joins the two rooms into one
    # region): three quarters of its outline, it joins that region
    lab[20:30, 15:25] = ROOM
    reg = _relabelled(lab, np.where(lab >= 0, ROOM, -1))
    assert merge_open_regions(reg, min_border=5.0).n == 1


@pytest.mark.parametrize("seed", range(6))
def test_wall_lengths_match_brute_force_pairs(seed):
    from topomap.regions import _wall_lengths

    rng = np.random.default_rng(seed)
    H, W = (int(v) for v in rng.integers(1, 25, size=2))
    n = int(rng.integers(1, 6))
    ids = np.where(rng.random((H, W)) < 0.7, rng.integers(1, n + 1, size=(H, W)), 0)
    if seed == 0:
        ids[:] = 1  # one region, only the map's edge around it
    n = int(ids.max())
    got = _wall_lengths(ids, n)
    ref = naive_wall_lengths(ids)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=0)
    assert got.shape == (n,)


def test_absorb_regions_gives_each_marked_region_its_main_neighbours_label():
    from topomap.regions import absorb_regions

    lab = np.full((10, 12), -1)
    lab[:, 0:5] = ROOM
    lab[:, 7:12] = CORR
    lab[2:9, 5:7] = DOOR       # 7 x 2 doorway: 7 edges with the room, 7 with the corridor ...
    lab[0:2, 5:7] = ROOM       # ... and 2 more with this room piece, part of the room
    mark = np.zeros(lab.shape, bool)
    mark[4, 5] = True
    out = absorb_regions(lab, mark)
    assert out.dtype == np.int64
    assert np.all(out[2:9, 5:7] == ROOM)
    assert np.array_equal(out[lab != DOOR], lab[lab != DOOR])
    assert np.array_equal(absorb_regions(lab, np.zeros(lab.shape, bool)), lab)
    lone = np.full((4, 4), -1)
    lone[1:3, 1:3] = DOOR
    assert np.array_equal(absorb_regions(lone, lone >= 0), lone)  # no neighbour: kept
    with pytest.raises(LabelError, match="same shape"):
        absorb_regions(lab, mark[:-1])


@pytest.mark.parametrize("seed", range(4))
def test_absorb_regions_matches_one_pass_of_the_reference_choice(seed):
    # Every marked region takes the label of its best neighbour (most border, then contacts,
    # then size, then lowest id: naive_correct_labels' choice), all from the regions of the input.
    from topomap.regions import absorb_regions

    rng = np.random.default_rng(900 + seed)
    for _ in range(10):
        lab = random_labels(rng, tuple(int(v) for v in rng.integers(2, 20, size=2)))
        mark = rng.random(lab.shape) < 0.1
        reg = find_regions(lab)
        nbs = {i: [] for i in range(1, reg.n + 1)}
        for (a, b), bo, co in zip(reg.pairs.tolist(), reg.border.tolist(), reg.contacts.tolist()):
            nbs[a].append((b, bo, co))
            nbs[b].append((a, bo, co))
        want = lab.copy()
        for i in set(reg.ids[mark & (lab >= 0)].tolist()):
            if nbs[i]:
                j = min(nbs[i], key=lambda t: (-t[1], -t[2], -int(reg.n_cells[t[0] - 1]), t[0]))[0]
                want[reg.ids == i] = reg.label[j - 1]
        np.testing.assert_array_equal(absorb_regions(lab, mark), want)


@pytest.mark.parametrize("shape", [(0, 3), (6, 7)])
def test_correction_and_absorb_return_new_arrays_and_leave_the_input(shape):
    from topomap.regions import absorb_regions

    rng = np.random.default_rng(5)
    lab = random_labels(rng, shape).astype(np.int64)  # the dtype the functions work in: no conversion
    before = lab.copy()
    nothing = np.zeros(shape, bool)
    for out in (correct_labels(lab, classes=["room", "corridor", "doorway"], resolution=0.5),
                absorb_regions(lab, nothing), absorb_regions(lab, lab >= 0)):
        assert not np.shares_memory(out, lab)
        out[...] = 7
        np.testing.assert_array_equal(lab, before)
