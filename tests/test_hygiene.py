"""Map hygiene (topomap.hygiene): which free cells are places, against a brute-force reference
(tests/naive_hygiene.py) and on hand-made maps with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from tests.naive_hygiene import places_naive
from topomap.errors import ConfigError, MapError
from topomap.grid import FREE, OCCUPIED, UNKNOWN
from topomap.hygiene import find_places, sq_distance

EIGHT = np.ones((3, 3), bool)


def walled(h, w, fill=UNKNOWN):
    """An ``h`` x ``w`` cell map of ``fill`` (unknown: like a SLAM map's surroundings)."""
    return np.full((h, w), fill, dtype=np.uint8)


def room(state, r0, c0, r1, c1):
    """A free rectangle [r0, r1) x [c0, c1) with a one-cell occupied wall around it."""
    state[r0 - 1:r1 + 1, c0 - 1:c1 + 1] = OCCUPIED
    state[r0:r1, c0:c1] = FREE


def _label8_cases():
    rng = np.random.default_rng(7)
    cases = [np.zeros((0, 0), bool), np.zeros((3, 0), bool), np.zeros((1, 1), bool), np.ones((1, 1), bool),
             np.ones((5, 7), bool), np.zeros((4, 4), bool), np.eye(6, dtype=bool), np.eye(6, dtype=bool)[::-1],
             (np.indices((9, 11)).sum(axis=0) % 2 == 0),  # checkerboard: one diagonal component
             np.ones((1, 13), bool), np.ones((13, 1), bool), rng.random((1, 40)) < 0.5, rng.random((40, 1)) < 0.5]
    # a U: two arms that join only in the last row (a later root merges into an earlier one)
    u = np.zeros((6, 7), bool)
    u[:, 0] = u[:, 6] = u[5] = True
    cases.append(u)
    # a staircase joined at corners, and runs that touch two runs of the row above
    w = np.zeros((6, 9), bool)
    w[0, [0, 3, 6]] = True
    w[1, 1:6] = True
    w[2, 7] = True
    w[3, 6] = True
    cases.append(w)
    for shape in ((17, 23), (40, 31), (64, 64)):
        for p in (0.1, 0.3, 0.45, 0.6, 0.9):
            cases.append(rng.random(shape) < p)
    return cases


@pytest.mark.parametrize("seed", range(18))
def test_grow_labels_equals_naive_first_arrival_bfs(seed):
    """hygiene.grow_labels gives every allowed cell the label of the first breadth-first wave
    that reaches it, as the naive queue of tests/naive_hygiene.py (sources in raster order,
    neighbours in raster order): also at the map's border rows and columns, on one-row and
    one-column maps, and where waves of several labels meet."""
    from tests.naive_hygiene import _grow as naive_grow
    from topomap.hygiene import grow_labels

    rng = np.random.default_rng(40 + seed)
    H, W = ((1, 30), (30, 1), (2, 2))[seed] if seed < 3 else tuple(int(v) for v in rng.integers(3, 35, size=2))
    allowed = rng.random((H, W)) < rng.uniform(0.4, 0.95)
    owner = np.zeros((H, W), np.int32)
    src = rng.random((H, W)) < rng.uniform(0.01, 0.2)
    if seed >= 12:  # dense sources, most with no cell left to give (those are not queued)
        src = rng.random((H, W)) < rng.uniform(0.5, 0.95)
    owner[src] = rng.integers(1, 6, size=int(src.sum()))
    before = owner.copy()
    out = grow_labels(owner, allowed)
    np.testing.assert_array_equal(out, naive_grow(owner, allowed))
    np.testing.assert_array_equal(owner, before)  # the input is not modified
    assert out.dtype == np.int32


@pytest.mark.parametrize("mask", _label8_cases())
def test_label8_equals_scipy_label(mask):
    """hygiene.label8 (runs and union-find) numbers the 8-connected components exactly as
    scipy.ndimage.label with a 3 x 3 structure: the same ids in raster order of first cells."""
    from topomap.hygiene import label8

    ids, n = label8(mask)
    if mask.size == 0:
        want, want_n = np.zeros(mask.shape, np.int32), 0
    else:
        want, want_n = ndimage.label(mask, structure=EIGHT)
    assert ids.dtype == np.int32 and ids.shape == mask.shape
    assert n == want_n
    np.testing.assert_array_equal(ids, want)


@pytest.mark.parametrize("seed", range(20))
def test_sq_distance_equals_scipy_edt(seed):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(1, 40, 2)
    feature = rng.random((h, w)) < rng.random() * 0.2
    d = sq_distance(feature)
    if feature.any():
        np.testing.assert_array_equal(d, np.rint(ndimage.distance_transform_edt(~feature) ** 2).astype(np.int64))
    else:
        assert (d >= 2**40).all()


def random_slam_map(rng):
    """Rooms and walls in unknown space, occupied clutter, free specks and thin free rays."""
    h, w = rng.integers(12, 36, 2)
    st = walled(h, w, UNKNOWN)
    for _ in range(rng.integers(1, 4)):
        r0, c0 = rng.integers(1, max(2, h - 6)), rng.integers(1, max(2, w - 6))
        r1, c1 = min(h - 1, r0 + rng.integers(3, 20)), min(w - 1, c0 + rng.integers(3, 20))
        room(st, r0, c0, r1, c1)
    for _ in range(rng.integers(0, 6)):  # gaps in walls, clutter
        r, c = rng.integers(0, h), rng.integers(0, w)
        st[r:r + rng.integers(1, 4), c:c + rng.integers(1, 4)] = rng.choice([FREE, OCCUPIED, UNKNOWN])
    for _ in range(rng.integers(0, 4)):  # rays
        r, c = rng.integers(0, h), rng.integers(0, w)
        dr, dc = rng.integers(-1, 2, 2)
        for k in range(rng.integers(3, 15)):
            if 0 <= r + k * dr < h and 0 <= c + k * dc < w:
                st[r + k * dr, c + k * dc] = FREE
    specks = rng.random((h, w)) < 0.02
    st[specks] = FREE
    return st


@pytest.mark.parametrize("seed", range(30))
def test_find_places_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    st = random_slam_map(rng)
    res = float(rng.choice([0.05, 0.1]))
    r = float(rng.choice([0.0, 0.05, 0.1, 0.15, 0.2]))
    area = float(rng.choice([0.0, 0.1, 0.5, 1.0]))
    got = find_places(st, resolution=res, robot_radius_m=r, min_area_m2=area)
    mask, comp, n = places_naive(st, resolution=res, robot_radius_m=r, min_area_m2=area)
    np.testing.assert_array_equal(got.mask, mask)
    np.testing.assert_array_equal(got.component, comp)
    assert got.n_components == n
    np.testing.assert_array_equal(got.excluded, (st == FREE) & ~mask)


def test_components_never_touch():
    rng = np.random.default_rng(7)
    for _ in range(30):
        st = random_slam_map(rng)
        p = find_places(st, resolution=0.05, robot_radius_m=0.1, min_area_m2=0.05)
        lab = p.component
        for dr, dc in ((0, 1), (1, -1), (1, 0), (1, 1)):
            a = lab[max(0, -dr):lab.shape[0] - max(0, dr), max(0, -dc):lab.shape[1] - max(0, dc)]
            b = lab[max(0, dr):, max(0, dc):][:a.shape[0], :a.shape[1]]
            assert not ((a > 0) & (b > 0) & (a != b)).any()
        # every component is connected
        for k in range(1, p.n_components + 1):
            assert ndimage.label(lab == k, structure=EIGHT)[1] == 1


def test_specks_are_no_places_and_the_room_is_whole():
    st = walled(80, 80)
    room(st, 10, 10, 70, 70)  # 3 m x 3 m at 0.05 m
    st[72:80:3, 2:78:5] = FREE  # isolated free pixels in unknown space
    st[3, 3:6] = FREE
    st[40, 40] = OCCUPIED  # a noise speck inside the room
    p = find_places(st, resolution=0.05, robot_radius_m=0.2, min_area_m2=1.0)
    assert p.n_components == 1
    inside = np.zeros_like(p.mask)
    inside[10:70, 10:70] = True
    np.testing.assert_array_equal(p.mask, inside & (st == FREE))  # corners and the speck's sides too
    assert p.excluded[72:80:3, 2:78:5].all() and p.excluded[3, 3:6].all()


def test_a_leak_fan_is_no_place_beyond_the_window():
    res = 0.05
    st = walled(200, 120)
    room(st, 20, 20, 100, 100)  # 4 m x 4 m, wall row 100
    st[100, 56:62] = FREE  # a 0.3 m window: the robot cannot pass
    for k, slope in enumerate(np.linspace(-1.2, 1.2, 9)):  # rays fanning out below it
        for t in range(1, 90):
            r, c = 100 + t, int(round(59 + slope * t))
            if 0 <= c < 120 and r < 200:
                st[r, c] = FREE
        st[min(199, 100 + 90), int(np.clip(round(59 + slope * 90), 0, 119))] = OCCUPIED  # ray end
    st[101:104, 56:62] = FREE  # the fan is solid just behind the window
    p = find_places(st, resolution=res, robot_radius_m=0.2, min_area_m2=1.0)
    assert p.n_components == 1
    assert p.mask[20:100, 20:100].all()  # the whole room
    rows = np.nonzero(p.mask)[0]
    assert rows.max() <= 100 + int(round(0.4 / res))  # nothing beyond 2 r past the wall
    assert p.excluded[110:, :].sum() == (st[110:, :] == FREE).sum() > 0


@pytest.mark.parametrize("res", [0.025, 0.05, 0.1])
@pytest.mark.parametrize("door_m, passable", [(0.7, True), (0.6, True), (0.3, False)])
def test_doors_wide_enough_for_the_robot_stay_passable(res, door_m, passable):
    n = int(round(6.0 / res))
    st = walled(n, n)
    half = n // 2
    room(st, 2, 2, n - 2, n - 2)
    wall = int(round(0.1 / res))  # 0.1 m wall across the middle
    st[half:half + wall, 2:n - 2] = OCCUPIED
    w = int(round(door_m / res))
    st[half:half + wall, n // 3:n // 3 + w] = FREE
    p = find_places(st, resolution=res, robot_radius_m=0.2, min_area_m2=1.0)
    assert p.n_components == (1 if passable else 2)
    # both rooms are places either way
    assert p.mask[4:half - 2, 4:n - 4].all() and p.mask[half + wall + 2:n - 4, 4:n - 4].all()


def test_a_space_under_one_square_metre_is_no_place_unless_it_is_enclosed():
    st = walled(60, 60)
    room(st, 5, 5, 21, 21)  # 0.8 m x 0.8 m: footprint < 1 m²
    st[4, 8:18] = UNKNOWN  # open to unknown space on one side, as SLAM maps' spaces are
    room(st, 30, 30, 55, 55)  # 1.25 m x 1.25 m
    p = find_places(st, resolution=0.05, robot_radius_m=0.2, min_area_m2=1.0)
    assert p.n_components == 1
    assert not p.mask[5:21, 5:21].any() and p.mask[30:55, 30:55].all()
    assert find_places(st, resolution=0.05, robot_radius_m=0.2, min_area_m2=0.3).n_components == 2
    # walled in all round: a closet of a plan is a place; a few free pixels inside a wall are not
    st[4, 8:18] = OCCUPIED
    st[56:59, 1:5] = OCCUPIED
    st[57, 2:4] = FREE
    p = find_places(st, resolution=0.05, robot_radius_m=0.2, min_area_m2=1.0)
    assert p.n_components == 2 and p.mask[5:21, 5:21].all() and not p.mask[57, 2:4].any()


def test_a_walled_in_pocket_is_part_of_the_room_a_pocket_open_to_unknown_is_not():
    st = walled(80, 120)
    room(st, 10, 10, 70, 70)
    # a shelf recess 0.35 m deep behind a 0.25 m opening, walled in: the disc fits in
    # neither, but it is part of the room
    st[9:71, 70] = OCCUPIED
    st[30:35, 70] = FREE
    st[20:50, 71:78] = FREE
    st[19, 70:79] = OCCUPIED
    st[50, 70:79] = OCCUPIED
    st[19:51, 78] = OCCUPIED
    p = find_places(st, resolution=0.05, robot_radius_m=0.2, min_area_m2=1.0)
    assert p.n_components == 1 and p.mask[20:50, 71:78].all()
    st[45, 78] = UNKNOWN  # its wall has a hole into unknown space: a leak
    p = find_places(st, resolution=0.05, robot_radius_m=0.2, min_area_m2=1.0)
    assert p.n_components == 1 and p.mask[10:70, 10:70].all()
    assert not p.mask[40:50, 74:78].any()  # beyond 2 r of the room's centres


def test_radius_and_area_zero_keep_every_free_cell():
    rng = np.random.default_rng(3)
    st = random_slam_map(rng)
    p = find_places(st, resolution=0.05, robot_radius_m=0.0, min_area_m2=0.0)
    np.testing.assert_array_equal(p.mask, st == FREE)
    assert p.n_components == ndimage.label(st == FREE, structure=EIGHT)[1]


def test_no_free_cell_and_bad_arguments():
    p = find_places(walled(5, 5, OCCUPIED), resolution=0.05)
    assert p.n_components == 0 and not p.mask.any()
    with pytest.raises(ConfigError, match=r"map.robot_radius_m must be >= 0, found -0.1"):
        find_places(walled(5, 5), resolution=0.05, robot_radius_m=-0.1)
    with pytest.raises(MapError, match=r"2-D"):
        find_places(np.zeros(5, np.uint8), resolution=0.05)


def test_setting_is_validated():
    from topomap.config import load_config

    assert load_config().map.robot_radius_m == 0.2
    with pytest.raises(ConfigError, match=r"map.robot_radius_m must be >= 0"):
        load_config(None, ["map.robot_radius_m=-1"])


def raw_slam_like(state, rng):
    """A clean building (unknown around it) made to look like a raw SLAM map: free specks in
    the unknown space around it and a 0.3 m window in its outer wall with a fan of rays."""
    st = state.copy()
    H, W = st.shape
    outside = np.zeros_like(st, dtype=bool)
    for r in range(H):  # unknown cells left of the first wall cell of each row
        walls = np.flatnonzero(st[r] == OCCUPIED)
        if walls.size:
            outside[r, :walls[0]] = st[r, :walls[0]] == UNKNOWN
    specks = outside & (rng.random(st.shape) < 0.05)
    st[specks] = FREE
    # the window: the row whose wall is farthest from the map's left edge (room to fan out)
    rows = [r for r in range(H) if (st[r] == OCCUPIED).any()]
    r_mid = rows[len(rows) // 2]
    c_wall = int(np.flatnonzero(st[r_mid] == OCCUPIED)[0])
    inside = c_wall + 1 + int(np.flatnonzero(st[r_mid, c_wall + 1:] != OCCUPIED)[0])
    st[r_mid - 1:r_mid + 2, c_wall:inside] = FREE
    for slope in np.linspace(-1.0, 1.0, 7):
        for t in range(1, c_wall):
            r = int(round(r_mid + slope * t))
            if 0 <= r < H and st[r, c_wall - t] == UNKNOWN:
                st[r, c_wall - t] = FREE
    return st, specks


@pytest.mark.parametrize("doors_as_edges", [True, False])
def test_cli_on_a_raw_slam_like_map_gives_places_only_and_a_connected_graph(
        tiny_model_path, building_dir, tmp_path, capsys, doors_as_edges):
    import json

    import networkx as nx

    from topomap.cli import main
    from topomap.grid import load_map, save_map

    grid = load_map(building_dir / "synth_000.yaml")
    free_comps, n = ndimage.label(grid.free, structure=EIGHT)
    assert n == 1  # the clean building's free space is connected
    st, specks = raw_slam_like(grid.state, np.random.default_rng(0))
    assert ndimage.label(st == FREE, structure=EIGHT)[1] > 50  # specks: many free components
    save_map(st, tmp_path / "raw.pgm", resolution=grid.resolution)
    out = tmp_path / "g.json"
    argv = ["build", str(tmp_path / "raw.yaml"), "--model", str(tiny_model_path), "-o", str(out), "-q",
            "--segments", str(tmp_path / "s.png"), "--overlay", str(tmp_path / "o.png")]
    assert main(argv + (["--doors-as-edges"] if doors_as_edges else [])) == 0, capsys.readouterr().err
    G = nx.node_link_graph(json.loads(out.read_text()), edges="edges")
    small = [(v, d["label"], d["area_m2"]) for v, d in G.nodes(data=True)
             if d["label"] != "doorway" and d["area_m2"] < 1.0]
    assert small == []
    assert nx.is_connected(G)
    area = sum(d["area_m2"] for _, d in G.nodes(data=True))
    assert area <= grid.free_area_m2 + 1.0  # no speck, no leak: at most the window's cells more
    from PIL import Image

    seg = np.asarray(Image.open(tmp_path / "s.png"))
    assert not seg[specks].any()  # specks are in no segment


# ------------------------------------------------------------------ free-standing objects


def free_standing_naive(blocking, resolution, max_diameter_m):
    """Each 8-connected blocking component, one at a time: off every map edge and every cell
    centre within max_diameter_m / 2 of the component's centroid."""
    ids, n = ndimage.label(blocking, structure=EIGHT)
    out = np.zeros(blocking.shape, bool)
    if max_diameter_m <= 0:
        return out
    for k in range(1, n + 1):
        rr, cc = np.nonzero(ids == k)
        h, w = blocking.shape
        if rr.min() == 0 or cc.min() == 0 or rr.max() == h - 1 or cc.max() == w - 1:
            continue
        far = np.sqrt((rr - rr.mean()) ** 2 + (cc - cc.mean()) ** 2).max() * resolution
        if far <= max_diameter_m / 2 + 1e-9:
            out[rr, cc] = True
    return out


@pytest.mark.parametrize("seed", range(10))
def test_free_standing_equals_component_by_component_reference(seed):
    from topomap.hygiene import free_standing

    rng = np.random.default_rng(900 + seed)
    h, w = rng.integers(1, 40, 2)
    blk = rng.random((h, w)) < rng.uniform(0.02, 0.5)
    res, d = float(rng.choice([0.025, 0.05, 0.1])), float(rng.uniform(0.0, 0.8))
    np.testing.assert_array_equal(free_standing(blk, resolution=res, max_diameter_m=d),
                                  free_standing_naive(blk, res, d))


def test_free_standing_keeps_walls_and_large_objects():
    from topomap.hygiene import free_standing

    blk = np.zeros((60, 60), bool)
    blk[0, :] = blk[-1, :] = blk[:, 0] = blk[:, -1] = True  # the outer wall, on the map's edge
    blk[30, 1:20] = True  # an inner wall joined to it
    blk[10:13, 40:43] = True  # a 0.15 m chair (0.05 m cells)
    blk[40:56, 40:44] = True  # a 0.8 m x 0.2 m desk
    blk[20, 50] = True  # a speck
    got = free_standing(blk, resolution=0.05, max_diameter_m=0.7)
    assert got[10:13, 40:43].all() and got[20, 50]
    assert got.sum() == 10  # not the desk, not the walls
    assert not free_standing(blk, resolution=0.05, max_diameter_m=0.0).any()
    assert free_standing(blk, resolution=0.05, max_diameter_m=0.9)[40:56, 40:44].all()


def test_nearest_cells_is_scipys_feature_transform_ties_and_all():
    """hygiene.nearest_cells picks the very cell scipy.ndimage.distance_transform_edt's
    indices pick (the reference: node segments of --doors-as-edges used it), also among
    equally near ones: random masks of every density and regular lattices full of ties."""
    from scipy import ndimage

    from topomap.hygiene import nearest_cells

    rng = np.random.default_rng(5)
    masks = []
    for _ in range(400):
        h, w = (int(v) for v in rng.integers(1, 24, 2))
        masks.append(rng.random((h, w)) < rng.choice([0.02, 0.1, 0.3, 0.6, 0.95]))
    for k in range(2, 7):
        for h, w in ((30, 41), (64, 17), (5, 90)):
            m = np.zeros((h, w), bool)
            m[::k, ::k] = True
            masks.append(m)
            m = np.zeros((h, w), bool)
            m[::k, :] = True
            m[:, ::k + 1] = True
            masks.append(m)
            m = np.zeros((h, w), bool)
            m[h // 2, w // 2] = m[0, 0] = m[-1, -1] = True
            masks.append(m)
    checked = 0
    for m in masks:
        if not m.any():
            continue
        _, (want_r, want_c) = ndimage.distance_transform_edt(~m, return_indices=True)
        got_r, got_c = nearest_cells(m)
        np.testing.assert_array_equal(got_r, want_r)
        np.testing.assert_array_equal(got_c, want_c)
        checked += 1
    assert checked > 400
    rows, cols = nearest_cells(np.zeros((3, 4), bool))
    assert (rows == -1).all()
