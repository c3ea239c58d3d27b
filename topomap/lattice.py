"""Classification on a coarse lattice, refined where the class changes (issue 17, DESIGN §2).

DESIGN. Casting 360 beams and computing the features at every free cell was ~85 % of a build.
The scans of neighbouring cells are almost the same, and so are their class histograms z:
the class changes only along a few lines (doorways, room/corridor borders). So z is computed
exactly (the full cast + features + classifier of :func:`topomap.pipeline.classify_cells`) on
the cells of a coarse lattice, every ``2^L``-th row and column (``2^L`` cells the largest
power of two within ``scan.lattice_spacing_m``, 0.2 m: L = 2 at 0.05 m), and it is refined
level by level, stride ``s = 2^(L-1) … 1``. A cell new at stride ``s`` has two (same column or
same row) or four (diagonal) neighbours on the stride-``2s`` lattice, ``s`` cells away. The
cell takes their mean z *without* a scan when

* at least ``min_neighbours`` of them are usable: a free cell with every cell of the box
  between the two free (no wall, no unknown between them, so they see the same space), and
  every candidate that is not usable is not free either (a wall beside a cell does not stop
  the fill, a free cell behind a wall does: the space may change there);
* all usable neighbours have the same most likely class, each by a margin (largest minus
  second largest z) of at least ``margin``.

Every other new cell is computed exactly, and the next level reads it like a lattice cell.
Means of histograms with a common argmax keep that argmax (z_a ≥ z_b holds for each of them,
so for their mean), so a filled cell never takes a class its neighbours did not show.

Measured (the exact z of the shared benchmark maps, refined with the rule above): with L = 2 and
margin 0.1, 10.4 % of the free cells of Freiburg79_scan and 23.0 % of lab_ipa_furnitures are
computed exactly; the most likely class of 99.6 % / 97.4 % of the cells equals the exact one
(L = 1: 28.5 % / 40.1 % computed, 99.7 % / 98.6 % equal; L = 3: 6.0 % / 17.3 %, 99.5 % / 96.4 %).
What is left of the difference after the relaxation and the regions: benchmarks/segmentation.py
against ``--set scan.exact=true`` (figures in the README). On office_c (510,018 free cells) classification took
1.8 s instead of 7.2 s (in one process, load ~11 on 2 cores).

Chosen over the other ideas of issue 17, which were not built: sharing work between
neighbouring cells' scans and early-exit beams would cut only the cast (~36 ns a beam on
office_c under load, already a sphere-traced template walk; the features need every beam's
exact length), and fusing the cast with the features only the ranges' round trip through memory
(the features took 37 % of the cast's time there); the lattice skips both for most cells. The exact path (every cell cast) is
``scan.exact: true``.

The result depends only on the map, the model and the settings (not on block sizes or the
number of threads): each level decides from the finished coarser levels only.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from topomap._jit import njit, run_chunks

__all__ = ["refine_lattice", "lattice_levels", "EXACT", "FILLED"]

#: ``state`` values: computed exactly by the classifier / filled from the coarser lattice.
EXACT = 1
FILLED = 2


def lattice_levels(spacing_m: float, resolution: float) -> int:
    """L of the coarsest lattice: the largest with ``2^L`` cells at most ``spacing_m`` (>= 0)."""
    if not spacing_m > 0 or not resolution > 0:
        return 0
    return max(0, int(math.floor(math.log2(spacing_m / resolution) + 1e-9)))


@njit(cache=True, inner=True)
def _box_free(free, r0, c0, r1, c1):  # pragma: no cover - compiled
    """True when every cell of the box spanned by (r0, c0) and (r1, c1) is free."""
    ra, rb = (r0, r1) if r0 <= r1 else (r1, r0)
    ca, cb = (c0, c1) if c0 <= c1 else (c1, c0)
    for r in range(ra, rb + 1):
        for c in range(ca, cb + 1):
            if not free[r, c]:
                return False
    return True


@njit(cache=True, inner=True)
def _margin_class(z, r, c, k):  # pragma: no cover - compiled
    """(most likely class, margin over the second) of z[r, c, :k]; first class on ties."""
    best = 0
    m1 = z[r, c, 0]
    m2 = -1.0
    for j in range(1, k):
        v = z[r, c, j]
        if v > m1:
            m2 = m1
            m1 = v
            best = j
        elif v > m2:
            m2 = v
    return best, m1 - m2


@njit(cache=True, nogil=True)
def _fill_level(z, state, free, s, margin, min_neighbours, todo, nbr_r, nbr_c, votes, lo, hi):  # pragma: no cover - compiled
    """Decide the cells new at stride ``s`` on lattice rows ``lo..hi`` (row ``r`` is map row
    ``r * s``): fill z from the stride-2s lattice (state FILLED) or mark them ``todo`` (to be
    computed exactly). Reads only stride-2s cells and writes only its own rows, so chunks of
    rows run on threads (:func:`topomap._jit.run_chunks`) with the same result as one pass.
    ``nbr_r, nbr_c``: (4,) int64, ``votes``: (2, W) int64 scratch of the chunk."""
    H, W, K = z.shape
    for r in range(lo, hi):
        rr = r * s
        # rr and cc are multiples of s (a power of two): on the stride-2s lattice when the
        # bit s is clear (a mask, not two integer modulos per cell)
        odd_r = (rr & s) != 0
        # The votes of the stride-2s cells this row reads (rows rr -+ s, or rr itself), once
        # per row: votes[0 / 1, b] = the most likely class of the cell of the row above / below
        # (or rr), -1 below the margin; each is read by up to three new cells of the row.
        for vi in range(2 if odd_r else 1):
            a = rr + (2 * vi - 1) * s if odd_r else rr
            if a < H:
                for b in range(0, W, 2 * s):
                    if free[a, b]:
                        k, mg = _margin_class(z, a, b, K)
                        votes[vi, b] = -1 if mg < margin else k
        for cc in range(0, W, s):
            odd_c = (cc & s) != 0
            if not free[rr, cc] or not (odd_r or odd_c):
                continue
            n = 0
            if odd_r and odd_c:  # diagonal: four neighbours
                for dr in (-s, s):
                    for dc in (-s, s):
                        nbr_r[n] = rr + dr
                        nbr_c[n] = cc + dc
                        n += 1
            elif odd_r:  # same column
                nbr_r[0] = rr - s
                nbr_c[0] = cc
                nbr_r[1] = rr + s
                nbr_c[1] = cc
                n = 2
            else:  # same row
                nbr_r[0] = rr
                nbr_c[0] = cc - s
                nbr_r[1] = rr
                nbr_c[1] = cc + s
                n = 2
            ok = True
            used = 0
            cls = -1
            for i in range(n):
                a = nbr_r[i]
                b = nbr_c[i]
                if a < 0 or a >= H or b < 0 or b >= W or not free[a, b]:
                    continue  # a wall (or the border) there: no vote
                if not _box_free(free, rr, cc, a, b):
                    ok = False  # free, but behind a wall: the space may change
                    break
                k = votes[1 if a > rr else 0, b]
                if k < 0 or (cls >= 0 and k != cls):
                    ok = False
                    break
                cls = k
                used += 1
            if ok and used >= min_neighbours:
                for j in range(K):
                    acc = 0.0
                    for i in range(n):
                        a = nbr_r[i]
                        b = nbr_c[i]
                        if 0 <= a < H and 0 <= b < W and free[a, b]:
                            acc += z[a, b, j]
                    z[rr, cc, j] = acc / used
                state[rr, cc] = 2
            else:
                todo[rr, cc] = True


def refine_lattice(
    free: np.ndarray,
    exact: Callable[[np.ndarray, np.ndarray], np.ndarray],
    n_classes: int,
    *,
    levels: int = 2,
    margin: float = 0.1,
    min_neighbours: int = 1,
    progress: Callable[[float], None] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Class histograms z of every free cell from exact ones on a refined coarse lattice.

    Parameters
    ----------
    free : (H, W) bool
        The cells to classify.
    exact : callable
        ``exact(rows, cols) -> (n, K)`` the exact histograms of those cells (cast, features,
        classifier).
    n_classes : int
        K.
    levels : int
        L: the coarsest lattice has stride ``2^L``; 0 computes every cell exactly.
    margin, min_neighbours
        The fill rule (module docstring).

    Returns
    -------
    z : (H, W, K) float32
        0 off free cells.
    state : (H, W) uint8
        0 off free cells, :data:`EXACT` where computed exactly, :data:`FILLED` where filled.
    """
    free = np.ascontiguousarray(free, dtype=np.bool_)
    H, W = free.shape
    z = np.zeros((H, W, n_classes), dtype=np.float32)
    state = np.zeros((H, W), dtype=np.uint8)
    n_free = max(int(free.sum()), 1)

    def compute(mask, stride):
        # mask's cells on the stride's lattice in row-major order (as np.nonzero of the whole
        # mask gives them when it is False elsewhere), read from those rows and columns alone
        rows, cols = np.nonzero(mask[::stride, ::stride])
        if stride > 1:
            rows *= stride
            cols *= stride
        if len(rows):
            z[rows, cols] = exact(rows, cols)
            state[rows, cols] = EXACT
        if progress is not None:
            progress(min(1.0, np.count_nonzero(state) / n_free))

    levels = int(levels)
    if levels <= 0:
        compute(free, 1)
        return z, state
    compute(free, 2 ** levels)
    for level in range(levels - 1, -1, -1):
        s = 2 ** level
        todo = np.zeros((H, W), dtype=np.bool_)
        run_chunks(lambda lo, hi: _fill_level(z, state, free, s, float(margin), int(min_neighbours), todo,
                                              np.empty(4, np.int64), np.empty(4, np.int64),
                                              np.empty((2, W), np.int64), lo, hi),
                   (H + s - 1) // s, 64)
        compute(todo, s)  # _fill_level marks only cells of the stride-s lattice
    return z, state
