"""Pose normalisation (topomap/align.py): the wall-direction estimate, the resampler, the carry
back, and whole builds of a hand-made plan drawn at several angles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from topomap.align import (MIN_ANGLE_DEG, boundary_cells, choose_angle, estimate_direction, rotate_grid,
                           source_map)
from topomap.config import load_config
from topomap.errors import ConfigError, SettingError
from topomap.grid import FREE, OCCUPIED, UNKNOWN, grid_from_state
from topomap.hygiene import label8

RES = 0.05


def plan_walls():
    """A 16 x 10 m building drawn in metres: outer walls, a corridor along the middle with
    three 0.9 m doors on each side, rooms 5 m wide (walls 0.1 m)."""
    t, L, H = 0.1, 16.0, 10.0
    walls = [(0, 0, L, t), (0, H - t, L, H), (0, 0, t, H), (L - t, 0, L, H)]
    xs = [0, 1.5, 2.4, 6.5, 7.4, 11.5, 12.4, L]
    for y0 in (4.5, 5.5):
        for a, b in zip(xs[0::2], xs[1::2]):
            walls.append((a, y0 - t / 2, b, y0 + t / 2))
    for x in (5.0, 10.0):
        walls += [(x - t / 2, 0, x + t / 2, 4.5), (x - t / 2, 5.5, x + t / 2, H)]
    return walls, (L, H)


def draw_plan(angle_deg: float, res: float = RES):
    """The plan turned by ``angle_deg`` counter-clockwise, drawn at its cell centres (a point
    test per cell, independent of topomap's resampler): ``(state, to_plan)`` where ``to_plan(rows,
    cols)`` gives the plan coordinates (m) of cell centres. Outside the building: unknown."""
    walls, (L, H) = plan_walls()
    th = math.radians(angle_deg)
    cs, sn = math.cos(th), math.sin(th)
    corners = np.array([[0, 0], [L, 0], [0, H], [L, H]]) - [L / 2, H / 2]
    turned = corners @ np.array([[cs, sn], [-sn, cs]])
    half = np.abs(turned).max(axis=0) + 0.5
    nx, ny = int(2 * half[0] / res), int(2 * half[1] / res)

    def to_plan(rows, cols):
        x = (np.asarray(cols) + 0.5) * res - half[0]
        y = half[1] - (np.asarray(rows) + 0.5) * res
        return cs * x + sn * y + L / 2, -sn * x + cs * y + H / 2

    rr, cc = np.mgrid[:ny, :nx]
    px, py = to_plan(rr, cc)
    state = np.full((ny, nx), UNKNOWN, np.uint8)
    state[(px >= 0) & (px <= L) & (py >= 0) & (py <= H)] = FREE
    for a, b, c, d in walls:
        state[(px >= a) & (px <= c) & (py >= b) & (py <= d)] = OCCUPIED
    return state, to_plan


def angle_error(found: float, true: float) -> float:
    return abs((found - true + 45.0) % 90.0 - 45.0)


@pytest.mark.parametrize("angle", [0, 1, 3, 7.5, 10, 17, 23, 30, 38.2, 44, 45, 52, 60, 71.3, 80, 89])
def test_estimate_finds_the_rotation_of_a_rectilinear_plan(angle):
    state, _ = draw_plan(angle)
    d = estimate_direction(state == FREE)
    assert d.clear
    assert d.peak_ratio > 5
    assert angle_error(d.angle_deg, angle) < 0.25, (angle, d)
    assert -45.0 < d.angle_deg <= 45.0


def test_estimate_also_at_other_resolutions():
    for res in (0.025, 0.1):
        state, _ = draw_plan(17.0, res)
        d = estimate_direction(state == FREE)
        assert d.clear and angle_error(d.angle_deg, 17.0) < 0.3, (res, d)


@pytest.mark.parametrize("kind", ["disc", "ring", "noise", "empty", "speck"])
def test_estimate_says_no_clear_direction_without_one(kind):
    rng = np.random.default_rng(7)
    yy, xx = np.mgrid[:400, :400]
    r2 = (yy - 200) ** 2 + (xx - 200) ** 2
    free = {
        "disc": r2 < 180 ** 2,
        "ring": (r2 < 180 ** 2) & (r2 >= 100 ** 2),
        "noise": rng.random((400, 400)) < 0.5,
        "empty": np.zeros((400, 400), bool),
        "speck": r2 < 3,
    }[kind]
    d = estimate_direction(free)
    assert not d.clear and d.angle_deg == 0.0, d
    assert choose_angle(free, "auto") == (0.0, d)


def test_a_plan_with_walls_at_every_angle_has_no_direction():
    # Spokes every 7.5 degrees: lines in 12 directions of the 90-degree period, none dominant.
    free = np.ones((500, 500), bool)
    yy, xx = np.mgrid[:500, :500] - 250.0
    for k in range(24):
        a = math.radians(k * 7.5)
        on = np.abs(-math.sin(a) * xx + math.cos(a) * yy) < 1.0
        free &= ~(on & (np.hypot(xx, yy) > 40) & (np.hypot(xx, yy) < 240))
    free &= np.hypot(xx, yy) < 245
    d = estimate_direction(free)
    assert not d.clear, d


def test_boundary_cells():
    f = np.zeros((5, 6), bool)
    f[1:4, 1:5] = True
    b = boundary_cells(f)
    assert b.sum() == 12 - 2 and not b[2, 2] and not b[2, 3] and b[1, 1]
    assert boundary_cells(np.ones((3, 3), bool)).sum() == 8  # the map's edge counts


def test_choose_angle_settings():
    state, _ = draw_plan(17.0)
    free = state == FREE
    a, est = choose_angle(free, "auto")
    assert angle_error(a, 17.0) < 0.25 and est.clear
    assert choose_angle(free, "off") == (0.0, None)
    assert choose_angle(free, 107.0) == (17.0, None)
    assert choose_angle(free, -45.0) == (45.0, None)
    small, _ = draw_plan(MIN_ANGLE_DEG * 0.6)
    assert choose_angle(small == FREE, "auto")[0] == 0.0


def closed_room(h=40, w=60):
    s = np.full((h, w), FREE, np.uint8)
    s[0, :] = s[-1, :] = s[:, 0] = s[:, -1] = OCCUPIED
    s[10, 10:50] = s[30, 10:50] = OCCUPIED  # a room of 1-cell walls inside
    s[10:31, 10] = s[10:31, 49] = OCCUPIED
    return s


def _component_at(al, ids, r, c):
    """Component id of ``ids`` (on ``al.grid``) under the centre of source cell (r, c)."""
    f = al.forward
    R = int(math.floor(f[0] * (r + 0.5) + f[1] * (c + 0.5) + f[2]))
    C = int(math.floor(f[3] * (r + 0.5) + f[4] * (c + 0.5) + f[5]))
    return ids[R, C]


@pytest.mark.parametrize("angle", [3, 10, 17, 26.565, 30, 33.7, 45, 61, 89])
def test_resampler_keeps_one_cell_walls_closed(angle):
    s = closed_room()
    g = grid_from_state(s, resolution=RES)
    al = rotate_grid(g, angle)
    ids, n = label8(al.grid.state == FREE)
    inside, outside = _component_at(al, ids, 20, 30), _component_at(al, ids, 5, 5)
    assert inside > 0 and outside > 0
    assert inside != outside, f"{angle}: the room's wall opened"
    sizes = np.bincount(ids.ravel())
    assert 0.8 * 19 * 38 < sizes[inside] <= 19 * 38  # the room's 19 x 38 cells, a little shrunk
    # and back again: still closed
    back = rotate_grid(al.grid, -angle)
    ids2, _ = label8(back.grid.state == FREE)
    rr, cc = np.nonzero(ids == inside)
    f = back.forward
    R = np.floor(f[0] * (rr + 0.5) + f[1] * (cc + 0.5) + f[2]).astype(int)
    C = np.floor(f[3] * (rr + 0.5) + f[4] * (cc + 0.5) + f[5]).astype(int)
    inner = np.bincount(ids2[R, C]).argmax()
    rr, cc = np.nonzero(ids == outside)
    R = np.floor(f[0] * (rr + 0.5) + f[1] * (cc + 0.5) + f[2]).astype(int)
    C = np.floor(f[3] * (rr + 0.5) + f[4] * (cc + 0.5) + f[5]).astype(int)
    outer = np.bincount(ids2[R, C]).argmax()
    assert inner > 0 and outer > 0 and inner != outer


@pytest.mark.parametrize("angle", [5, 17, 30, 45])
def test_resampler_closes_a_rotated_thin_wall(angle):
    # A 4-connected digital line at ``angle`` (the thinnest wall that separates 8-connected
    # free cells) splits a square; aligning by ``angle`` must not open it.
    n = 200
    s = np.full((n, n), FREE, np.uint8)
    t = math.tan(math.radians(angle))
    prev = None
    for c in range(n):
        r = int(round(n / 2 - (c - n / 2) * t))
        if 0 <= r < n:
            s[r, c] = OCCUPIED
            if prev is not None:
                s[min(prev, r):max(prev, r) + 1, c] = OCCUPIED  # 4-connected steps
            prev = r
    s[0, :] = s[-1, :] = s[:, 0] = s[:, -1] = OCCUPIED
    ids0, n0 = label8(s == FREE)
    assert n0 == 2
    al = rotate_grid(grid_from_state(s, resolution=RES), angle)
    ids, _ = label8(al.grid.state == FREE)
    above, below = _component_at(al, ids, 20, n // 2), _component_at(al, ids, n - 20, n // 2)
    assert above > 0 and below > 0 and above != below


def test_resampler_priority_and_box():
    s = np.full((30, 30), FREE, np.uint8)
    s[:, :3] = UNKNOWN
    s[12:18, 12:18] = OCCUPIED
    al = rotate_grid(grid_from_state(s, resolution=RES), 20.0)
    out = al.grid.state
    assert set(np.unique(out)) == {FREE, OCCUPIED, UNKNOWN}
    # the margin around the rotated free cells is unknown, never free
    assert (out[:2] != FREE).all() and (out[-2:] != FREE).all()
    assert (out[:, :2] != FREE).all() and (out[:, -2:] != FREE).all()
    # free area about kept (nearest samples; the diagonal closing takes a few cells)
    assert 0.9 * (s == FREE).sum() < (out == FREE).sum() < 1.02 * (s == FREE).sum()
    assert 30 < (out == OCCUPIED).sum() < 50
    # an identity turn reproduces the map inside its box
    al0 = rotate_grid(grid_from_state(s, resolution=RES), 0.0)
    rows = np.nonzero((al0.grid.state == FREE).any(axis=1))[0]
    cols = np.nonzero((al0.grid.state == FREE).any(axis=0))[0]
    np.testing.assert_array_equal(al0.grid.state[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1], s[:, 3:])


def test_source_map_covers_every_place_cell_and_stays_in_its_component():
    s = closed_room()
    g = grid_from_state(s, resolution=RES)
    al = rotate_grid(g, 23.0)
    free_new = al.grid.state == FREE
    places = s == FREE
    src = source_map(al, places, free_new)
    assert ((src > 0) == places).all()
    comp_new, _ = label8(free_new)
    comp_old, _ = label8(places)
    picked = comp_new.ravel()[src[places] - 1]
    # every original component takes its answers from one new component
    for k in (1, 2):
        assert len(np.unique(picked[comp_old[places] == k])) == 1


def test_align_setting_parsing():
    assert load_config(None, ["map.align=off"]).map.align == "off"
    assert load_config(None, ["map.align=false"]).map.align == "off"
    assert load_config(None, ["map.align=17"]).map.align == 17.0
    assert load_config(None, []).map.align == "off"  # auto did not gain on invariance.py (README)
    with pytest.raises(SettingError, match="map.align must be auto, off or an angle"):
        load_config(None, ["map.align=sideways"])
    with pytest.raises(SettingError, match="finite"):
        load_config(None, ["map.align=inf"])
    from topomap.config import Config, merge

    with pytest.raises(ConfigError, match=r"x.yaml: map.align must be"):
        merge(Config(), {"map": {"align": [1, 2]}}, where="x.yaml")


# --- whole builds with the shipped model ------------------------------------------------------


@pytest.fixture(scope="module")
def model():
    import os

    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        pytest.skip("whole-map builds take minutes each with numba off")
    from topomap.model import load_model

    return load_model(None)


def _build(state, model, *settings):
    from topomap.pipeline import build

    grid = grid_from_state(state, resolution=RES)
    return grid, build(grid, model, load_config(None, list(settings)), doors_as_edges=True)


def _overlap(seg_a, seg_b):
    """Benchmark-style recall of segmentation ``seg_b`` against ``seg_a`` (both on one grid)."""
    both = (seg_a > 0) & (seg_b > 0)
    a, b = seg_a[both], seg_b[both]
    rec = []
    for i in np.unique(a):
        rec.append(np.bincount(b[a == i]).max() / (seg_a == i).sum())
    return float(np.mean(rec))


def _check_outputs(grid, result):
    assert result.labels.shape == grid.shape == result.segments.shape == result.z.shape[:2]
    places = result.places.mask
    assert ((result.labels >= 0) == places).all()
    assert ((result.segments > 0) == places).all()
    for v, d in result.graph.nodes(data=True):
        r, c = grid.world_to_cell(d["x"], d["y"])
        assert result.segments[r, c] == v, v
        assert grid.free[r, c]


@pytest.mark.parametrize("angle", [17.0, 33.0])
def test_a_rotated_plan_gives_the_segmentation_of_the_aligned_one(model, angle):
    s0, to_plan0 = draw_plan(0.0)
    g0, r0 = _build(s0, model, "map.align=auto")
    assert r0.graph.graph["align"]["angle_deg"] == 0.0
    s1, to_plan1 = draw_plan(angle)
    g1, r1 = _build(s1, model, "map.align=auto")
    assert angle_error(r1.graph.graph["align"]["angle_deg"], angle) < 0.25
    _check_outputs(g0, r0)
    _check_outputs(g1, r1)
    # The as-given segments carried to the rotated grid by plan coordinates.
    rr, cc = np.nonzero(r1.segments > 0)
    px, py = to_plan1(rr, cc)
    H0, W0 = s0.shape
    x0, y0 = to_plan0(np.zeros(1), np.zeros(1))  # plan coordinates of cell (0, 0)
    c0 = np.clip(np.round((px - x0) / RES).astype(int), 0, W0 - 1)
    r0_ = np.clip(np.round((y0 - py) / RES).astype(int), 0, H0 - 1)
    ref = np.zeros_like(r1.segments)
    ref[rr, cc] = r0.segments[r0_, c0]
    rooms = sum(1 for _, d in r0.graph.nodes(data=True) if d["label"] != "doorway")
    assert rooms >= 7  # six rooms and the corridor
    assert _overlap(ref, r1.segments) > 0.95  # recall of the as-given rooms
    assert _overlap(r1.segments, ref) > 0.95  # and precision


def test_align_off_builds_as_given_and_auto_leaves_an_aligned_map_alone(model):
    s0, _ = draw_plan(0.0)
    _, a = _build(s0, model, "map.align=auto")
    _, b = _build(s0, model)  # the default: off
    for x, y in ((a.labels, b.labels), (a.segments, b.segments), (a.z, b.z), (a.raw_labels, b.raw_labels)):
        np.testing.assert_array_equal(x, y)
    assert a.graph.graph["align"]["angle_deg"] == 0.0 and "estimated_deg" in a.graph.graph["align"]
    assert b.graph.graph["align"] == {"setting": "off", "angle_deg": 0.0}
    na, nb = dict(a.graph.nodes(data=True)), dict(b.graph.nodes(data=True))
    assert na == nb
    # off on a rotated map: built as drawn (no resampling), on its own grid
    s1, _ = draw_plan(17.0)
    g1, c = _build(s1, model, "map.align=off")
    assert c.graph.graph["align"]["angle_deg"] == 0.0
    _check_outputs(g1, c)
    # a fixed direction resamples whatever the estimate
    g2, d = _build(s1, model, "map.align=17")
    assert d.graph.graph["align"] == {"setting": 17.0, "angle_deg": 17.0}
    _check_outputs(g2, d)


def _carry(labels_new, state):
    """carry_back of hand-made new-frame labels onto ``state`` (identity turn: the new grid is
    ``state`` inside a margin)."""
    from topomap.align import carry_back
    from topomap.regions import find_regions

    g = grid_from_state(state, resolution=RES)
    al = rotate_grid(g, 0.0)
    lab = np.asarray(labels_new, dtype=np.int16)
    assert lab.shape == al.grid.shape
    z = np.zeros(lab.shape + (3,), np.float32)
    conf = np.where(lab >= 0, 0.5, 0.0)
    return al, carry_back(al, state == FREE, z=z, raw_labels=lab, relaxed_labels=lab, labels=lab,
                          corrected_labels=lab, confidence=conf, regions=find_regions(lab))


def test_carry_back_joins_what_only_the_resampling_separated():
    s = np.full((20, 30), OCCUPIED, np.uint8)
    s[1:-1, 1:-1] = FREE
    al, _ = _carry(np.where(rotate_grid(grid_from_state(s, resolution=RES), 0.0).grid.state == FREE, 0, -1), s)
    new_free = al.grid.state == FREE
    M = int(al.forward[2])  # original cell (r, c) is new cell (r + M, c + M)
    assert al.forward == (1.0, 0.0, M, 0.0, 1.0, M)
    lab = np.where(new_free, 0, -1)
    lab[:, M + 15] = -1  # a wall the resampling drew: two rooms that never meet
    lab[M + 1:M + 4, M + 1:M + 4] = 1  # a corridor piece cut off by another drawn wall
    lab[M + 4, M + 1:M + 5] = -1
    lab[M + 1:M + 5, M + 4] = -1
    lab[M + 9:M + 12, M + 20:M + 24] = 2  # a doorway patch inside the right room: it met the room
    _, back = _carry(lab, s)
    reg = back.regions
    assert ((back.labels >= 0) == (s == FREE)).all()
    # the two rooms are one region; the cut-off corridor piece (an island) joined it; the
    # doorway patch, which met the room in the new frame, stays
    assert reg.n == 2
    assert sorted(reg.label.tolist()) == [0, 2]
    assert (back.labels[s == FREE] != 1).all()
    # without the drawn walls nothing joins: the corridor piece stays its own region
    lab2 = np.where(new_free, 0, -1)
    lab2[M + 1:M + 4, M + 1:M + 4] = 1
    _, back2 = _carry(lab2, s)
    assert back2.regions.n == 2 and sorted(back2.regions.label.tolist()) == [0, 1]
