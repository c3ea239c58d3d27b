"""Tests of topomap.relaxation against explicit-loop references and known properties."""

import numpy as np
import pytest

from tests.naive_relaxation import (
    naive_compatibility,
    naive_initial,
    naive_pair_counts,
    naive_relax_frozen,
    naive_relax_step,
)
from topomap.errors import LabelError
from topomap.relaxation import (
    compatibilities,
    label_pair_counts,
    label_statistics,
    relax,
    statistics_from_counts,
)


def _random_case(rng, H, W, K, p_free=0.7):
    free = rng.random((H, W)) < p_free
    z = rng.dirichlet(np.ones(K), size=(H, W))
    labels = np.where(free, rng.integers(0, K, (H, W)), -1)
    p, pc = label_statistics(labels, K) if free.any() else (None, None)
    if p is None:
        R = rng.uniform(-1, 1, (K + 1, K + 1))
    else:
        R = compatibilities(p, pc)
    return z, free, R


def _check_steps_match_naive(z, free, R, n_iter):
    """relax(n_iter steps, no tolerance) against the reference's steps; returns the result."""
    expect = naive_initial(z, free)
    for _ in range(n_iter):
        expect = naive_relax_step(expect, free, R)
    res = relax(z, free, R, n_iter=n_iter, tol=0.0)
    np.testing.assert_allclose(res.p, expect, rtol=1e-12, atol=1e-12)
    return res


@pytest.mark.parametrize("seed", range(8))
def test_one_and_three_steps_match_naive(seed):
    rng = np.random.default_rng(seed)
    H, W = rng.integers(1, 9, size=2)
    K = int(rng.integers(1, 4))
    z, free, R = _random_case(rng, H, W, K)
    if seed % 2:
        R = rng.uniform(-0.99, 0.99, R.shape)  # any R in (-1, 1), not symmetric
    ref = naive_initial(z, free)
    for n in (1, 3):
        res = relax(z, free, R, n_iter=n, tol=0.0)
        assert res.n_iter == n
        expect = ref
        for _ in range(n):
            expect = naive_relax_step(expect, free, R)
        np.testing.assert_allclose(res.p, expect, rtol=1e-12, atol=1e-12)


def test_edge_cases_all_walls_and_single_cell():
    R = np.full((3, 3), 0.3)
    z = np.full((4, 5, 2), 0.5)
    res = relax(z, np.zeros((4, 5), bool), R)
    assert res.n_iter == 0
    assert np.all(res.p[..., 2] == 1.0) and np.all(res.p[..., :2] == 0.0)
    free = np.zeros((1, 1), bool)
    free[0, 0] = True
    z1 = np.array([[[0.25, 0.75]]])
    R = np.array([[0.5, -0.2, -0.9], [0.1, 0.5, 0.3], [0.0, 0.0, 1.0]])
    res = relax(z1, free, R, n_iter=1, tol=0.0)
    np.testing.assert_allclose(res.p, naive_relax_step(naive_initial(z1, free), free, R))


def test_rows_sum_to_one_and_walls_stay_walls():
    rng = np.random.default_rng(3)
    z, free, R = _random_case(rng, 30, 40, 3)
    res = relax(z, free, R, n_iter=20, tol=0.0)
    np.testing.assert_allclose(res.p.sum(axis=2), 1.0, atol=1e-12)
    assert np.all(res.p[~free, 3] == 1.0)
    assert np.all(res.p[free, 3] == 0.0)
    assert np.all(res.p >= 0)
    z_copy = z.copy()
    relax(z, free, R, n_iter=2)
    np.testing.assert_array_equal(z, z_copy)


def test_uniform_field_stays_uniform_away_from_walls():
    # All cells free and equal: after n iterations every cell farther than n from the map
    # border (where the off-map wall acts) still has exactly the same distribution.
    rng = np.random.default_rng(5)
    K = 3
    R = rng.uniform(-0.9, 0.9, (K + 1, K + 1))
    z = np.broadcast_to(np.array([0.5, 0.3, 0.2]), (15, 17, K)).copy()
    free = np.ones((15, 17), bool)
    n = 4
    res = relax(z, free, R, n_iter=n, tol=0.0)
    interior = res.p[n:-n, n:-n].reshape(-1, K + 1)
    np.testing.assert_allclose(interior, interior[:1].repeat(len(interior), 0), atol=1e-14)
    # ...and it is the single-cell update with all neighbours equal to it.
    p0 = np.array([0.5, 0.3, 0.2, 0.0])
    p = p0
    for _ in range(n):
        u = p * (1 + R @ p)
        p = u / u.sum()
    np.testing.assert_allclose(interior[0], p, atol=1e-12)
    assert not np.allclose(res.p[0, 0], p)  # the border does feel the wall


def _room_corridor_labels():
    labels = np.full((40, 60), -1)
    labels[1:30, 1:59] = 0          # a big room
    labels[31:39, 1:59] = 1         # a corridor below a wall
    labels[30, 28:32] = 2           # a doorway through the wall
    return labels


def test_single_wrong_cell_flips_to_room():
    labels = _room_corridor_labels()
    p, pc = label_statistics(labels, 3)
    R = compatibilities(p, pc)
    free = labels >= 0
    z = np.zeros(labels.shape + (3,))
    z[labels == 0] = [0.7, 0.2, 0.1]
    z[labels == 1] = [0.2, 0.7, 0.1]
    z[labels == 2] = [0.1, 0.2, 0.7]
    z[15, 20] = [0.3, 0.6, 0.1]     # a corridor vote in the middle of the room
    assert np.argmax(z[15, 20]) == 1
    res = relax(z, free, R, n_iter=50)
    lab = np.argmax(res.p, axis=2)
    assert lab[15, 20] == 0
    # The correct labels elsewhere survive.
    assert np.all(lab[labels == 0] == 0)
    assert np.all(lab[labels == 1] == 1)


def test_early_stop_and_iteration_count():
    labels = _room_corridor_labels()
    R = compatibilities(*label_statistics(labels, 3))
    z = np.zeros(labels.shape + (3,))
    z[...] = [0.8, 0.1, 0.1]
    res = relax(z, labels >= 0, R, n_iter=500, tol=1e-3)
    assert 1 <= res.n_iter < 500 and res.max_change < 1e-3
    res1 = relax(z, labels >= 0, R, n_iter=500, tol=10.0)
    assert res1.n_iter == 1
    res0 = relax(z, labels >= 0, R, n_iter=0)
    assert res0.n_iter == 0
    np.testing.assert_allclose(res0.p[labels >= 0, :3], z[labels >= 0])


def test_compatibilities_hand_computed():
    p = np.array([0.2, 0.8])
    pc = np.array([[0.6, 0.1], [0.4, 0.9]])  # columns sum to 1
    R = compatibilities(p, pc)
    expected = np.array(
        [[(1 - 0.2 / 0.6) / 0.8, 0.1 / 0.2 - 1], [0.4 / 0.8 - 1, (1 - 0.8 / 0.9) / 0.2]]
    )
    np.testing.assert_allclose(R, expected)
    np.testing.assert_allclose(R, [[0.8333333333333334, -0.5], [-0.5, 0.5555555555555556]])
    # Equal probabilities take the "otherwise" branch and give exactly 0.
    assert compatibilities(np.array([0.3, 0.7]), np.array([[0.3, 0.3], [0.7, 0.7]]))[0, 0] == 0


def test_compatibilities_match_scalar_formula_and_range():
    rng = np.random.default_rng(1)
    labels = np.where(rng.random((20, 20)) < 0.8, rng.integers(0, 3, (20, 20)), -1)
    p, pc = label_statistics(labels, 3)
    R = compatibilities(p, pc)
    for a in range(4):
        for b in range(4):
            assert R[a, b] == pytest.approx(naive_compatibility(p[a], pc[a, b]), rel=1e-12)
    assert np.all(R >= -1) and np.all(R <= 1)


def test_compatibilities_reject_zero():
    with pytest.raises(ValueError, match="smooth"):
        compatibilities(np.array([0.0, 1.0]), np.full((2, 2), 0.5))


@pytest.mark.parametrize("seed", range(5))
def test_pair_counts_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    H, W = rng.integers(1, 12, size=2)
    K = int(rng.integers(1, 4))
    labels = np.where(rng.random((H, W)) < 0.6, rng.integers(0, K, (H, W)), -1)
    cells, pairs = label_pair_counts(labels, K, crop=False)
    c_ref, p_ref = naive_pair_counts(labels, K)
    np.testing.assert_array_equal(cells, c_ref)
    np.testing.assert_array_equal(pairs, p_ref)
    if (labels >= 0).any():
        # crop=True counts exactly the window: labelled bounding box grown by one cell.
        rows, cols = np.nonzero(labels >= 0)
        win = labels[max(rows.min() - 1, 0) : rows.max() + 2, max(cols.min() - 1, 0) : cols.max() + 2]
        c2, p2 = label_pair_counts(labels, K)
        c2_ref, p2_ref = naive_pair_counts(win, K)
        np.testing.assert_array_equal(c2, c2_ref)
        np.testing.assert_array_equal(p2, p2_ref)


def test_statistics_pooling_and_smoothing():
    a = _room_corridor_labels()
    b = np.pad(a[:, :30], 3, constant_values=-1)
    ca, pa = label_pair_counts(a, 3)
    cb, pb = label_pair_counts(b, 3)
    p, pc = statistics_from_counts(ca + cb, pa + pb, smoothing=0.5)
    assert p.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(pc.sum(axis=0), 1.0)
    assert np.all(p > 0) and np.all(pc > 0)
    # room and corridor never touch: p(corridor | room) is only the smoothing
    total_room_pairs = (pa + pb)[:, 0].sum() + 4 * 0.5
    assert pc[1, 0] == pytest.approx(0.5 / total_room_pairs)
    # label_statistics is statistics_from_counts of one map
    np.testing.assert_allclose(label_statistics(a, 3)[1], statistics_from_counts(ca, pa)[1])


def test_label_errors():
    with pytest.raises(LabelError, match="outside -1..2"):
        label_pair_counts(np.array([[0, 3]]), 3)
    with pytest.raises(LabelError, match="no labelled"):
        label_pair_counts(np.full((3, 3), -1), 2)
    with pytest.raises(ValueError, match="R must be"):
        relax(np.ones((2, 2, 2)) / 2, np.ones((2, 2), bool), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="free must be"):
        relax(np.ones((2, 2, 2)) / 2, np.ones((3, 2), bool), np.zeros((3, 3)))


@pytest.mark.parametrize("seed", range(4))
def test_rows_without_free_cells_and_ragged_spans_match_naive(seed):
    # The kernel skips the wall columns left and right of each row's free cells and rows
    # without any; an empty row in the middle of the box and ragged row ends test that.
    rng = np.random.default_rng(40 + seed)
    H, W, K = 14, 17, 3
    z, free, R = _random_case(rng, H, W, K, p_free=0.8)
    free[rng.integers(2, H - 2)] = False
    for r in range(H):
        a, b = sorted(rng.integers(0, W + 1, size=2))
        free[r, :a] = False
        free[r, b:] = False
    free[0, 3] = free[H - 1, W - 1] = True  # keep the box the whole grid
    _check_steps_match_naive(z, free, R, 3)


def test_free_runs_split_and_merge():
    from topomap.relaxation import _free_runs

    free = np.zeros((3, 20), bool)
    free[0, [1, 2, 4, 5, 15, 19]] = True  # gaps of 1, 9 and 3 wall cells
    free[2, :] = True
    ptr, lo, hi = _free_runs(free, 4)
    assert ptr.tolist() == [0, 2, 2, 3]
    assert list(zip(lo.tolist(), hi.tolist())) == [(1, 6), (15, 20), (0, 20)]
    ptr, lo, hi = _free_runs(free, 1)  # no merging: every run of free cells on its own
    assert list(zip(lo.tolist(), hi.tolist())) == [(1, 3), (4, 6), (15, 16), (19, 20), (0, 20)]


def _free_runs_reference(free, merge_gap):
    """Row by row in Python: runs [lo, hi), a run joins the one before it in its row when the
    wall gap between them is shorter than merge_gap."""
    ptr, lo, hi = [0], [], []
    for row in free:
        runs = []
        j = 0
        while j < row.size:
            if row[j]:
                a = j
                while j < row.size and row[j]:
                    j += 1
                if runs and a - runs[-1][1] < merge_gap:
                    runs[-1][1] = j
                else:
                    runs.append([a, j])
            else:
                j += 1
        lo += [a for a, _ in runs]
        hi += [b for _, b in runs]
        ptr.append(len(lo))
    return ptr, lo, hi


@pytest.mark.parametrize("seed", range(4))
def test_free_runs_match_reference(seed):
    from topomap.relaxation import _free_runs

    rng = np.random.default_rng(90 + seed)
    free = rng.random((15, 40)) < [0.2, 0.5, 0.8, 0.95][seed]
    free[3] = False  # an empty row
    free[4] = True   # a full row
    for gap in (1, 2, 4, 8, 50):
        ptr, lo, hi = _free_runs(free, gap)
        assert (ptr.tolist(), lo.tolist(), hi.tolist()) == _free_runs_reference(free, gap)
        assert ptr.dtype == lo.dtype == hi.dtype == np.int64


@pytest.mark.parametrize("seed", range(3))
def test_rows_with_many_runs_and_wall_gaps_match_naive(seed):
    # Rows broken into runs by wall gaps of every length, shorter and longer than the gap
    # below which the kernel sweeps two runs as one (it must still keep the gap's walls).
    rng = np.random.default_rng(70 + seed)
    H, W, K = 12, 60, 3
    z, free, R = _random_case(rng, H, W, K, p_free=1.0)
    for r in range(H):
        c = int(rng.integers(0, 3))
        while c < W:
            gap = int(rng.integers(1, 14))
            free[r, c:c + gap] = False
            c += gap + int(rng.integers(1, 6))
    free[0, 0] = free[H - 1, W - 1] = True
    res = _check_steps_match_naive(z, free, R, 3)
    assert np.all(res.p[~free][:, K] == 1.0)


def test_wall_neighbours_count_the_eight_neighbours():
    from scipy import ndimage

    from topomap.relaxation import _wall_neighbours

    rng = np.random.default_rng(11)
    free = rng.random((9, 13)) < 0.6
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False  # the padding ring
    out = np.full(free.shape, 99, np.uint8)
    _wall_neighbours(free, out)
    kernel = np.ones((3, 3), int)
    kernel[1, 1] = 0
    expect = ndimage.convolve((~free).astype(int), kernel, mode="constant")
    np.testing.assert_array_equal(out[1:-1, 1:-1], expect[1:-1, 1:-1])
    assert (out[0] == 99).all() and (out[:, 0] == 99).all()  # the ring is not written


@pytest.mark.parametrize("seed", range(3))
def test_freeze_matches_naive_and_barely_moves_the_result(seed):
    # a calm half (one class, decisively) where blocks freeze, and a noisy half where they do not
    rng = np.random.default_rng(seed)
    H, W, K = 12, 70, 3
    free = rng.random((H, W)) < 0.9
    free[:, :40] = True
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = True  # the box is the whole map
    z = rng.dirichlet(np.ones(K), size=(H, W))
    z[:, :40] = (0.998, 0.001, 0.001)
    R = np.full((K + 1, K + 1), -0.2)
    np.fill_diagonal(R, 0.6)
    R[K, :] = R[:, K] = 0.0
    res = relax(z, free, R, n_iter=16, tol=0.0, freeze=1e-5)
    expect = naive_relax_frozen(z, free, R, n_iter=16, freeze=1e-5)
    np.testing.assert_allclose(res.p, expect, rtol=1e-12, atol=1e-12)
    full = relax(z, free, R, n_iter=16, tol=0.0)
    diff = np.abs(res.p - full.p).max()
    assert 0 < diff < 1e-4  # blocks did freeze, and it moved nothing that matters
    assert np.array_equal(res.p[free].argmax(axis=1), full.p[free].argmax(axis=1))


@pytest.mark.parametrize("H, rows_per_chunk", [(6, None), (9, 1), (9, 2), (9, 7)])
def test_blocks_that_freeze_wake_and_freeze_again_match_naive(monkeypatch, H, rows_per_chunk):
    # A noisy map and a coarse freeze: blocks stop, a neighbour's change wakes them, they stop
    # again (a stopped block is copied only in its first update, so this case checks that a
    # block that woke up is copied again when it stops). Frozen blocks keep their values in
    # place: with chunk boundaries everywhere (rows_per_chunk), they still match the reference.
    import topomap.relaxation as relaxation

    if rows_per_chunk is not None:
        monkeypatch.setattr(relaxation, "_ROWS_PER_CHUNK", rows_per_chunk)
    rng = np.random.default_rng(19)
    W, K = 50, 3
    free = rng.random((H, W)) < 0.95
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = True  # the box is the whole map
    z = rng.dirichlet(np.ones(K) * 0.5, size=(H, W))
    R = np.full((K + 1, K + 1), -0.2)
    np.fill_diagonal(R, 0.6)
    R[K, :] = R[:, K] = 0.0
    res = relax(z, free, R, n_iter=30, tol=0.0, freeze=0.03)
    np.testing.assert_allclose(res.p, naive_relax_frozen(z, free, R, n_iter=30, freeze=0.03), rtol=1e-12, atol=1e-12)


def test_freeze_must_be_non_negative():
    z, free, R = _random_case(np.random.default_rng(0), 4, 4, 2)
    with pytest.raises(ValueError, match="freeze"):
        relax(z, free, R, freeze=-1.0)


@pytest.mark.parametrize("rows_per_chunk", [1, 2, 3, 5])
def test_in_place_update_across_chunk_boundaries_matches_naive(monkeypatch, rows_per_chunk):
    # The kernel updates the planes in place, chunk by chunk of rows on several threads; each
    # chunk's first and last rows (which the chunks next to it read) go in only after all
    # chunks are done. Chunks of 1, 2, 3 and 5 rows put every row next to a chunk boundary
    # (the default chunk is 32 rows, more than these grids have).
    import topomap.relaxation as relaxation

    monkeypatch.setattr(relaxation, "_ROWS_PER_CHUNK", rows_per_chunk)
    rng = np.random.default_rng(200 + rows_per_chunk)
    H, W, K = 11, 37, 3
    z, free, R = _random_case(rng, H, W, K, p_free=0.85)
    free[0, 0] = free[H - 1, W - 1] = True
    _check_steps_match_naive(z, free, R, 4)


def test_relaxed_field_probability_and_argmax_of_every_label():
    from topomap.relaxation import relax_field

    rng = np.random.default_rng(5)
    z, free, R = _random_case(rng, 12, 15, 3)
    free[0] = False  # a wall row: the box is smaller than the map
    field = relax_field(z, free, R, n_iter=3, tol=0.0)
    p = field.array()
    assert field.planes.shape[0] == 3  # the classes; p(wall) is not stored
    labels = rng.integers(-1, 4, size=free.shape)  # wall (3) on free cells and walls too
    expect = np.where(labels >= 0, np.take_along_axis(p, np.maximum(labels, 0)[..., None], axis=2)[..., 0], 0.0)
    np.testing.assert_array_equal(field.probability(labels), expect)
    for k in (1, 2, 3):
        np.testing.assert_array_equal(field.argmax(k), np.where(free, p[..., :k].argmax(axis=2), -1))
    with pytest.raises(ValueError, match="labels must lie in -1..3"):
        field.probability(np.full(free.shape, 4))
