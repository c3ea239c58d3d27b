"""Tests of topomap.raycast against the slab-method reference in tests/naive_raycast.py."""

import math

import numpy as np
import pytest

from tests.naive_raycast import naive_directions, naive_scans
from topomap.errors import ConfigError, TopomapError
from topomap.raycast import _beam_directions, cast_scans, iter_scan_blocks, scan_angles

ATOL = 1e-6  # metres


def _free_cells(blocking):
    return np.nonzero(~blocking)


def _compare(blocking, rows, cols, **kw):
    got = cast_scans(blocking, rows, cols, **kw)
    ref = naive_scans(blocking, rows, cols, **kw)
    assert got.shape == ref.shape == (len(rows), kw.get("n_beams", 360))
    np.testing.assert_allclose(got, ref, rtol=0, atol=ATOL)
    return got


def test_scan_angles():
    a = scan_angles(8)
    assert a.dtype == np.float64 and a.shape == (8,)
    np.testing.assert_allclose(a, np.arange(8) * np.pi / 4)
    np.testing.assert_allclose(scan_angles(360)[90], np.pi / 2)


def test_directions_match_reference_bitwise():
    # both casters must order near-tie crossings identically
    for n in (1, 2, 3, 4, 7, 8, 13, 24, 360, 361):
        dx, dy = _beam_directions(n)
        rx, ry = naive_directions(n)
        assert np.array_equal(dx, rx) and np.array_equal(dy, ry)
    dx, dy = _beam_directions(8)
    assert dx[1] == dy[1] == math.sqrt(0.5)      # exact diagonal
    assert dx[2] == 0.0 and dy[2] == 1.0          # exact axis


@pytest.mark.parametrize("seed", range(6))
def test_random_grids_match_reference(seed):
    rng = np.random.default_rng(seed)
    for _ in range(25):
        h, w = (int(v) for v in rng.integers(1, 41, size=2))
        blocking = rng.random((h, w)) < rng.uniform(0.0, 0.7)
        rows, cols = _free_cells(blocking)
        if rows.size == 0:
            continue
        pick = rng.choice(rows.size, size=min(rows.size, 4), replace=False)
        n_beams = int(rng.choice([1, 2, 3, 4, 5, 7, 8, 13, 16, 45, 90, 360]))
        _compare(blocking, rows[pick], cols[pick], resolution=float(rng.uniform(0.01, 1.0)),
                 n_beams=n_beams, max_range=float(rng.uniform(0.05, 40.0)))


def test_large_open_map_long_skips():
    # big clearances exercise the sphere-tracing skips and lut clamping
    rng = np.random.default_rng(7)
    blocking = np.zeros((150, 170), dtype=bool)
    for _ in range(12):
        r, c = rng.integers(0, 140, size=2)
        blocking[r:r + rng.integers(1, 10), c:c + rng.integers(1, 10)] = True
    blocking[70, 20:150] = True                        # a long thin wall: grazing beams
    rows, cols = _free_cells(blocking)
    pick = rng.choice(rows.size, size=12, replace=False)
    _compare(blocking, rows[pick], cols[pick], resolution=0.05, n_beams=360, max_range=30.0)
    # max_range below the map size: templates end at the cap
    _compare(blocking, rows[pick], cols[pick], resolution=0.05, n_beams=97, max_range=2.0)


@pytest.mark.parametrize("width", [9000, 28000])
def test_very_long_rays_coarser_bins_and_wide_index_field(width):
    # Rays longer than 8191 cells get coarser skip bins (bins_per_cell < 4); beyond ~27,000
    # cells the template index needs more than 16 bits of the packed word. Both stay exact.
    from topomap.raycast import _Prepared

    rng = np.random.default_rng(width)
    blocking = np.zeros((5, width), dtype=bool)
    blocking[rng.integers(0, 5, 40), rng.integers(0, width, 40)] = True
    blocking[2, [0, width - 1]] = False
    prep = _Prepared(blocking, 1e-3, 8, 1e6)
    assert prep.bins_per_cell < 4
    assert (prep.j_mask > 0xFFFF) == (width > 27000)
    rows = np.array([2, 2, 1])
    cols = np.array([0, width - 1, width // 2])
    rows, cols = rows[~blocking[rows, cols]], cols[~blocking[rows, cols]]
    _compare(blocking, rows, cols, resolution=1e-3, n_beams=8, max_range=1e6)
    # axis beams along the free middle row run the whole length of the map
    free_row = np.zeros((3, width), dtype=bool)
    got = cast_scans(free_row, np.array([1]), np.array([0]), resolution=1e-3, n_beams=4, max_range=1e6)
    np.testing.assert_allclose(got[0], [(width - 0.5) * 1e-3, 1.5e-3, 0.5e-3, 1.5e-3], rtol=0, atol=ATOL)


@pytest.mark.parametrize("seed, size, density, bins, table_max", [
    (0, 30, 0.4, 4.0, None), (1, 30, 0.4, 4.0, None), (2, 30, 0.4, 4.0, None), (3, 30, 0.4, 4.0, None),
    (4, 150, 0.0004, 4.0, None), (5, 160, 0.0002, 4.0, None),
    (6, 40, 0.05, 4.0, 30), (7, 150, 0.0004, 0.75, 500)])
def test_quadrant_clearance_equals_brute_force(monkeypatch, seed, size, density, bins, table_max):
    # the distance from each free cell's square to the nearest blocking square on its
    # (sx, sy) side, in whole bins (of 1/4 cell, or coarser), against a loop over every
    # blocking cell; the big sparse grids have clearances beyond the 254-bin cap (63.5 cells);
    # a short look-up table (table_max) sends the far cells through the float expression
    import topomap.raycast as raycast

    if table_max is not None:
        monkeypatch.setattr(raycast, "_QC_TABLE_MAX", table_max)
    rng = np.random.default_rng(seed)
    h, w = (int(v) for v in rng.integers(2 if size < 100 else size - 10, size, size=2))
    padded = np.ones((h + 2, w + 2), dtype=bool)
    padded[1:-1, 1:-1] = rng.random((h, w)) < rng.uniform(0.02, 1.0) * density
    blocked = np.argwhere(padded)
    for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        got = np.empty(padded.shape, dtype=np.uint8)
        # scratch full of junk (it is reused across quadrants): the kernel must overwrite it
        work = [rng.integers(-1000, 1000, padded.shape).astype(np.int32),
                rng.integers(-1000, 1000, (padded.shape[1], padded.shape[0], 2)).astype(np.int32)]
        raycast._quadrant_clearance(padded, sx, sy, bins, 1e-4, got, *work)
        for r, c in np.ndindex(*padded.shape):
            if padded[r, c]:
                assert got[r, c] == 255
                continue
            side = blocked[(sx * (blocked[:, 1] - c) >= 0) & (sy * (blocked[:, 0] - r) >= 0)]
            gap = np.maximum(np.abs(side - [r, c]) - 1, 0)
            d = np.sqrt((gap ** 2).sum(axis=1)).min()  # the ring guarantees one on each side
            assert got[r, c] == min(254, max(0, math.floor((d - 1e-4) * bins))), (sx, sy, r, c)
        if size > 100:
            assert (got == 254).any() == (bins == 4.0)
        if table_max is not None:
            assert (got[~padded] > raycast._clearance_table(bins, 1e-4)[-1]).any()  # cells beyond the table


def test_single_free_cell_stops_at_border():
    res = 0.1
    dx, dy = naive_directions(12)
    expect = 0.5 / np.maximum(np.abs(dx), np.abs(dy)) * res
    got = cast_scans(np.zeros((1, 1), bool), [0], [0], resolution=res, n_beams=12)
    np.testing.assert_allclose(got[0], expect, atol=1e-12)
    # the same when the only free cell is walled in
    walled = np.ones((3, 3), bool)
    walled[1, 1] = False
    got = cast_scans(walled, [1], [1], resolution=res, n_beams=12)
    np.testing.assert_allclose(got[0], expect, atol=1e-12)


def test_empty_map_border_distance():
    h, w, res = 7, 11, 0.5
    blocking = np.zeros((h, w), bool)
    r, c = 2, 3
    got = cast_scans(blocking, [r], [c], resolution=res, n_beams=4, max_range=100.0)[0]
    # +x, up, -x, down: distance from the centre to the border edges
    np.testing.assert_allclose(got, [(w - c - 0.5) * res, (r + 0.5) * res, (c + 0.5) * res,
                                     (h - r - 0.5) * res])


def test_axis_beams_in_one_cell_corridor():
    blocking = np.ones((3, 12), bool)
    blocking[1, 1:11] = False
    got = cast_scans(blocking, [1], [3], resolution=1.0, n_beams=4)[0]
    np.testing.assert_allclose(got, [7.5, 0.5, 2.5, 0.5])


def test_exact_corner_blocks_diagonal_gap():
    # start (2, 2); blocking (1, 2) above and (2, 3) to the right touch at the start
    # cell's upper-right corner: the 45° beam does not slip through
    blocking = np.zeros((5, 5), bool)
    blocking[1, 2] = blocking[2, 3] = True
    got = _compare(blocking, [2], [2], resolution=1.0, n_beams=8)
    assert got[0, 1] == pytest.approx(math.sqrt(0.5))
    # one side cell alone also stops it at the corner (closed squares touch)
    one = np.zeros((5, 5), bool)
    one[1, 2] = True
    got = _compare(one, [2], [2], resolution=1.0, n_beams=8)
    assert got[0, 1] == pytest.approx(math.sqrt(0.5))
    # as does the diagonal cell beyond the corner
    diag = np.zeros((5, 5), bool)
    diag[1, 3] = True
    got = _compare(diag, [2], [2], resolution=1.0, n_beams=8)
    assert got[0, 1] == pytest.approx(math.sqrt(0.5))
    # with the corner cells free the beam runs to the map corner: 2.5 cells diagonally
    got = _compare(np.zeros((5, 5), bool), [2], [2], resolution=1.0, n_beams=8)
    assert got[0, 1] == pytest.approx(2.5 * math.sqrt(2.0))


def test_staircase_wall_stops_diagonal_beams():
    # an 8-connected anti-diagonal wall: every 45° beam towards it stops at a corner
    n = 20
    blocking = np.zeros((n, n), bool)
    idx = np.arange(n)
    blocking[idx, n - 1 - idx] = True
    rows, cols = np.nonzero(~blocking & (np.add.outer(idx, idx) < n - 1))
    got = _compare(blocking, rows[::7], cols[::7], resolution=0.05, n_beams=8, max_range=30.0)
    # beam 7 is 315°, i.e. down-right, straight into the staircase: never past it
    d_wall = (n - 1 - rows[::7] - cols[::7]) / 2.0          # cells along the diagonal
    assert np.all(got[:, 7] <= (d_wall * math.sqrt(2.0) + 1e-9) * 0.05)


def test_max_range_cap():
    blocking = np.zeros((50, 50), bool)
    got = cast_scans(blocking, [25], [25], resolution=0.1, n_beams=36, max_range=1.0)
    np.testing.assert_array_equal(got, np.full((1, 36), 1.0))
    got = _compare(blocking, [25, 3], [25, 40], resolution=0.1, n_beams=36, max_range=2.2)
    assert got.max() == pytest.approx(2.2)


def test_noise_reproducible_and_zero_mean():
    blocking = np.zeros((60, 60), bool)
    rows, cols = np.full(200, 30), np.full(200, 30)
    kw = dict(resolution=0.05, n_beams=90, max_range=30.0)
    exact = cast_scans(blocking, rows, cols, **kw)
    a = cast_scans(blocking, rows, cols, noise_std=0.02, rng=5, **kw)
    b = cast_scans(blocking, rows, cols, noise_std=0.02, rng=np.random.default_rng(5), **kw)
    c = cast_scans(blocking, rows, cols, noise_std=0.02, rng=6, **kw)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    err = a - exact
    assert abs(err.mean()) < 0.02 * 5 / math.sqrt(err.size)
    assert err.std() == pytest.approx(0.02, rel=0.05)
    # clipping into [0, max_range]
    d = cast_scans(blocking, rows[:5], cols[:5], resolution=0.05, n_beams=90, max_range=1.0,
                   noise_std=0.5, rng=1)
    assert d.min() >= 0.0 and d.max() <= 1.0 and d.min() == 0.0 and d.max() == 1.0


def test_iter_scan_blocks_equals_cast_scans():
    rng = np.random.default_rng(3)
    blocking = rng.random((30, 25)) < 0.25
    rows, cols = _free_cells(blocking)
    kw = dict(resolution=0.05, n_beams=37, max_range=5.0)
    full = cast_scans(blocking, rows, cols, **kw)
    blocks = list(iter_scan_blocks(blocking, rows, cols, block_size=7, **kw))
    assert [s for s, _ in blocks] == list(range(0, rows.size, 7))
    assert all(b.shape[1] == 37 for _, b in blocks)
    np.testing.assert_array_equal(np.concatenate([b for _, b in blocks]), full)
    noisy = cast_scans(blocking, rows, cols, noise_std=0.01, rng=9, **kw)
    noisy_blocks = np.concatenate([b for _, b in iter_scan_blocks(
        blocking, rows, cols, block_size=11, noise_std=0.01, rng=9, **kw)])
    np.testing.assert_array_equal(noisy_blocks, noisy)


def test_iter_scan_blocks_reuse_one_buffer():
    rng = np.random.default_rng(4)
    blocking = rng.random((30, 25)) < 0.25
    rows, cols = _free_cells(blocking)
    kw = dict(resolution=0.05, n_beams=37, max_range=5.0)
    full = cast_scans(blocking, rows, cols, noise_std=0.01, rng=5, **kw)
    copies, buffers = [], set()
    for start, b in iter_scan_blocks(blocking, rows, cols, block_size=7, noise_std=0.01, rng=5, reuse=True, **kw):
        np.testing.assert_array_equal(b, full[start:start + len(b)])  # valid when handed out
        buffers.add(b.__array_interface__["data"][0])
        copies.append(b.copy())
    assert len(buffers) == 1  # one buffer for every block, the last (short) one included
    assert rows.size % 7 != 0
    np.testing.assert_array_equal(np.concatenate(copies), full)


def test_inputs_not_mutated_and_empty():
    blocking = np.zeros((4, 4), bool)
    blocking[0, 0] = True
    before = blocking.copy()
    rows = np.array([1, 2])
    cols = np.array([1, 3])
    cast_scans(blocking, rows, cols, resolution=0.1, n_beams=8)
    assert np.array_equal(blocking, before)
    assert rows.tolist() == [1, 2] and cols.tolist() == [1, 3]
    empty = cast_scans(blocking, np.array([], int), np.array([], int), resolution=0.1,
                       n_beams=8)
    assert empty.shape == (0, 8)
    assert list(iter_scan_blocks(blocking, [], [], resolution=0.1)) == []


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(rows=[0], cols=[0]), TopomapError, r"\(row 0, col 0\) is not a free cell"),
    (dict(rows=[5], cols=[0]), TopomapError, r"outside the 4 x 4 map"),
    (dict(rows=[-1], cols=[0]), TopomapError, r"outside"),
    (dict(blocking=np.zeros((4, 4), np.uint8)), ValueError, r"dtype bool"),
    (dict(blocking=np.zeros((4, 4, 1), bool)), ValueError, r"2-D"),
    (dict(rows=[1.0], cols=[1]), ValueError, r"rows must have an integer dtype"),
    (dict(rows=[[1]], cols=[1]), ValueError, r"rows must be a 1-D"),
    (dict(rows=[1, 2], cols=[1]), ValueError, r"same length"),
    (dict(resolution=0.0), ConfigError, r"resolution must be a positive"),
    (dict(resolution="x"), ConfigError, r"resolution"),
    (dict(n_beams=0), ConfigError, r"n_beams must be an integer >= 1"),
    (dict(n_beams=3.5), ConfigError, r"n_beams"),
    (dict(max_range=-1.0), ConfigError, r"max_range must be a positive"),
    (dict(max_range=np.inf), ConfigError, r"max_range"),
    (dict(noise_std=-0.1), ConfigError, r"noise_std"),
    (dict(noise_std=0.1, rng="seed"), ValueError, r"rng must be"),
])
def test_validation_errors(kwargs, exc, match):
    blocking = np.zeros((4, 4), bool)
    blocking[0, 0] = True
    args = dict(blocking=blocking, rows=[1], cols=[1], resolution=0.05)
    args.update(kwargs)
    b = args.pop("blocking")
    r = args.pop("rows")
    c = args.pop("cols")
    with pytest.raises(exc, match=match):
        cast_scans(b, r, c, **args)
    with pytest.raises(exc, match=match):
        iter_scan_blocks(b, r, c, **args)       # validates eagerly, before iterating


def test_block_size_validation():
    with pytest.raises(ConfigError, match="block_size"):
        iter_scan_blocks(np.zeros((2, 2), bool), [0], [0], resolution=0.1, block_size=0)
