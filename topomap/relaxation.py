"""Probabilistic relaxation labelling on the 8-connected grid (paper §1.4.1, eqs. 1.7–1.10).

Labels are the model's K classes plus ``wall`` (index K, so L = K + 1 labels). Every cell of
the grid is a node; its eight neighbours (eq. 1.10) are equally weighted, c_ij = 1/8, and
neighbours off the map count as wall. Occupied and unknown cells are walls with certainty and
stay so. The compatibilities r(l, l′) come from Yamamoto's formula (eq. 1.9) applied to the
label statistics p(l) and p(l | l′) of the training maps.

Because c_ij and r do not depend on the cell, the support q_i(l) of eq. (1.8) is the
8-neighbour mean of p times Rᵀ; one sweep of a small numba kernel per iteration computes it
for every free cell inside the bounding box of the free cells, row by row over the runs of
free cells of each row (everything else is wall and never changes). :func:`relax_field`
keeps the result in that layout (label planes over the box of the free cells), from which
the pipeline reads the labels and their probabilities without an (H, W, L) copy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from topomap._jit import njit, run_chunks
from topomap.errors import LabelError

__all__ = [
    "RelaxationResult",
    "RelaxedField",
    "label_pair_counts",
    "statistics_from_counts",
    "label_statistics",
    "compatibilities",
    "relax",
    "relax_field",
]

# Rows per work item of _relax_step (small batches balance the load; each is one kernel call).
_ROWS_PER_CHUNK = 32
# Runs of free cells closer than this many wall cells are swept as one.
_MERGE_GAP = 8
# Columns per block of the local convergence test (relax_field's freeze).
_BLOCK_W = 16

# The eight neighbours of eq. (1.10) as (row, column) offsets.
_OFFSETS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


# --------------------------------------------------------------------------- statistics


def label_pair_counts(labels, n_classes, *, crop=True):
    """Count labels over cells and over ordered 8-neighbour pairs of one training map.

    Parameters
    ----------
    labels : (H, W) ndarray of int
        Class index per cell, ``-1`` for cells that are not free (they count as ``wall``,
        index ``n_classes``).
    n_classes : int
        K, the number of place classes; the label set has L = K + 1 entries.
    crop : bool, keyword-only
        Count only the cells inside the bounding box of the labelled cells grown by one cell,
        so the statistics do not depend on how much empty outside the image has around the
        building. Neighbours outside the counted window are wall either way.

    Returns
    -------
    cell_counts : (L,) ndarray of int64
        Number of cells with each label.
    pair_counts : (L, L) ndarray of int64
        ``pair_counts[l, l2]`` = number of (cell i, neighbour j) pairs, j one of the eight
        neighbours of i (off the map = wall), with label l at i and l2 at j.

    Notes
    -----
    Counts of several maps can be added before :func:`statistics_from_counts`.
    """
    labels = np.asarray(labels)
    if labels.ndim != 2 or labels.size == 0:
        raise ValueError(f"labels must be a non-empty 2-D array, got shape {labels.shape}")
    if not np.issubdtype(labels.dtype, np.integer):
        raise ValueError(f"labels must be integers, got {labels.dtype}")
    n_classes = int(n_classes)
    if n_classes < 1:
        raise ValueError(f"n_classes must be >= 1, got {n_classes}")
    if labels.size and (labels.min() < -1 or labels.max() >= n_classes):
        raise LabelError(
            f"label raster has values outside -1..{n_classes - 1} "
            f"(found {labels.min()}..{labels.max()})"
        )
    n_labels = n_classes + 1
    wall = n_classes
    lab = np.where(labels < 0, wall, labels).astype(np.int64)
    if crop:
        rows, cols = np.nonzero(labels >= 0)
        if rows.size == 0:
            raise LabelError("label raster has no labelled (free) cells")
        r0 = max(rows.min() - 1, 0)
        r1 = min(rows.max() + 2, lab.shape[0])
        c0 = max(cols.min() - 1, 0)
        c1 = min(cols.max() + 2, lab.shape[1])
        lab = lab[r0:r1, c0:c1]
    h, w = lab.shape
    padded = np.pad(lab, 1, constant_values=wall)
    cell_counts = np.bincount(lab.ravel(), minlength=n_labels).astype(np.int64)
    centre = lab.ravel() * n_labels
    pair_counts = np.zeros(n_labels * n_labels, dtype=np.int64)
    for dr, dc in _OFFSETS:
        nb = padded[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w].ravel()
        pair_counts += np.bincount(centre + nb, minlength=n_labels * n_labels)
    return cell_counts, pair_counts.reshape(n_labels, n_labels)


def statistics_from_counts(cell_counts, pair_counts, *, smoothing=1.0):
    """Turn (pooled) label counts into p(l) and p(l | l′).

    Parameters
    ----------
    cell_counts : (L,) array_like
        Cells per label (summed over training maps).
    pair_counts : (L, L) array_like
        Ordered neighbour pairs, ``[l, l2]`` = label l at the cell, l2 at the neighbour.
    smoothing : float, keyword-only
        Pseudo-count added to every entry so that no probability is exactly zero
        (a zero would make r exactly −1 and freeze labels forever). Must be > 0.

    Returns
    -------
    p : (L,) ndarray of float64
        Label frequencies, sums to 1.
    p_cond : (L, L) ndarray of float64
        ``p_cond[l, l2]`` = P(label l at a cell | its neighbour has label l2); every column sums
        to 1.
    """
    cell = np.asarray(cell_counts, dtype=np.float64)
    pair = np.asarray(pair_counts, dtype=np.float64)
    if cell.ndim != 1 or pair.shape != (cell.size, cell.size):
        raise ValueError(
            f"cell_counts (L,) and pair_counts (L, L) do not fit: {cell.shape}, {pair.shape}"
        )
    if not (smoothing > 0):
        raise ValueError(f"smoothing must be > 0, got {smoothing}")
    if (cell < 0).any() or (pair < 0).any():
        raise ValueError("counts must be non-negative")
    cell = cell + smoothing
    pair = pair + smoothing
    p = cell / cell.sum()
    p_cond = pair / pair.sum(axis=0, keepdims=True)
    return p, p_cond


def label_statistics(labels, n_classes, *, smoothing=1.0, crop=True):
    """p(l) and p(l | l′) of one training label raster (see :func:`label_pair_counts`).

    Returns
    -------
    p : (L,) ndarray of float64
    p_cond : (L, L) ndarray of float64
        ``p_cond[l, l2]`` = P(label l at a cell | a given 8-neighbour has label l2).
    """
    cells, pairs = label_pair_counts(labels, n_classes, crop=crop)
    return statistics_from_counts(cells, pairs, smoothing=smoothing)


def compatibilities(p, p_cond):
    """Compatibility coefficients of Yamamoto, eq. (1.9).

    r(l, l′) = (1 − p(l)/p(l | l′)) / (1 − p(l))   if p(l) < p(l | l′),
    r(l, l′) = p(l | l′)/p(l) − 1                     otherwise.

    Parameters
    ----------
    p : (L,) array_like
        Label frequencies, all > 0.
    p_cond : (L, L) array_like
        ``p_cond[l, l2]`` = p(l | l2), all > 0.

    Returns
    -------
    R : (L, L) ndarray of float64
        ``R[l, l2]`` = r(l, l2), in [−1, 1].
    """
    p = np.asarray(p, dtype=np.float64)
    pc = np.asarray(p_cond, dtype=np.float64)
    if p.ndim != 1 or pc.shape != (p.size, p.size):
        raise ValueError(f"p (L,) and p_cond (L, L) do not fit: {p.shape}, {pc.shape}")
    if not (np.all(p > 0) and np.all(pc > 0) and np.all(p <= 1) and np.all(pc <= 1)):
        raise ValueError("p and p_cond must lie in (0, 1]; smooth the counts")
    pl = p[:, None]
    above = pl < pc
    with np.errstate(divide="ignore", invalid="ignore"):
        r_above = (1.0 - pl / pc) / (1.0 - pl)
    r_below = pc / pl - 1.0
    return np.where(above, r_above, r_below)


# --------------------------------------------------------------------------- relaxation


@dataclass(frozen=True)
class RelaxationResult:
    """Output of :func:`relax`.

    Attributes
    ----------
    p : (H, W, L) ndarray of float64
        Label probabilities per cell after relaxation; the last label is wall.
    n_iter : int
        Iterations actually done (≤ the requested number; fewer when it converged).
    max_change : float
        Largest absolute change of any probability in the last iteration done (0 if none).
    """

    p: np.ndarray
    n_iter: int
    max_change: float


@dataclass(frozen=True)
class RelaxedField:
    """Output of :func:`relax_field`: the probabilities in the kernel's layout.

    Attributes
    ----------
    planes : (K, h + 2, w + 2) ndarray of float64
        ``planes[l, 1 + r - r0, 1 + c - c0]`` = p(l) of class l < K at map cell (r, c) inside
        the bounding box of the free cells (r0 ≤ r < r0 + h, c0 ≤ c < c0 + w), with a one-cell
        ring of wall around it (0 there and on every other wall). The wall label K has no
        plane: p(wall) is 0 on free cells (the update keeps it so) and 1 on all others. Every
        cell outside the box is wall with certainty.
    free : (h + 2, w + 2) ndarray of bool
        The free cells in the same padded layout.
    r0, c0 : int
        Map cell of the box's first row and column.
    shape : (int, int)
        The map's (H, W).
    n_iter : int
        Iterations done.
    max_change : float
        Largest absolute change of any probability in the last iteration done (0 if none).
    """

    planes: np.ndarray
    free: np.ndarray
    r0: int
    c0: int
    shape: tuple[int, int]
    n_iter: int
    max_change: float

    def argmax(self, k: int) -> np.ndarray:
        """``(H, W) int16``: on free cells the index of the largest of the first ``k`` ≤ K labels
        (the first one on ties, like ``np.argmax``), −1 elsewhere."""
        # numpy, not a kernel: once per map, not worth a compile on the first run. A running
        # maximum over the planes, not np.argmax over axis 0 (0.03 instead of 0.08 s on the
        # 2050 x 2314 benchmark map); ">" keeps the first of equal values.
        out = np.full(self.shape, -1, dtype=np.int16)
        h2, w2 = self.free.shape
        if h2 > 2 and w2 > 2:
            planes = self.planes[:, 1:-1, 1:-1]
            best = planes[0].copy()
            inner = np.zeros(best.shape, dtype=np.int16)
            for label in range(1, int(k)):
                inner[planes[label] > best] = label
                np.maximum(best, planes[label], out=best)
            sub = out[self.r0:self.r0 + h2 - 2, self.c0:self.c0 + w2 - 2]
            np.copyto(sub, inner, where=self.free[1:-1, 1:-1])
        return out

    def probability(self, labels: np.ndarray) -> np.ndarray:
        """``(H, W) float64``: p(labels[r, c]) of each cell, 0 where the label is −1."""
        labels = np.ascontiguousarray(labels)
        if labels.shape != self.shape:
            raise ValueError(f"labels must be {self.shape}, got {labels.shape}")
        K, h2, w2 = self.planes.shape
        if labels.size and (labels.min() < -1 or labels.max() > K):
            raise ValueError(f"labels must lie in -1..{K}")
        # numpy, not a kernel (see argmax). Off the box every cell is a wall: p = the one-hot.
        out = np.where(labels == K, 1.0, 0.0)
        if h2 > 2 and w2 > 2:
            sub = labels[self.r0:self.r0 + h2 - 2, self.c0:self.c0 + w2 - 2]
            # label by label, not np.take_along_axis (a gather: 0.07 s on the benchmark map)
            vals = out[self.r0:self.r0 + h2 - 2, self.c0:self.c0 + w2 - 2]  # a view: 0 or p(wall)
            for label in range(K):
                np.copyto(vals, self.planes[label, 1:-1, 1:-1], where=sub == label)
            if (sub == K).any():  # p(wall): 1 off the free cells, 0 on them
                vals[(sub == K) & self.free[1:-1, 1:-1]] = 0.0
        return out

    def to_result(self) -> RelaxationResult:
        """The same numbers as :func:`relax` returns them."""
        return RelaxationResult(self.array(), self.n_iter, self.max_change)

    def array(self) -> np.ndarray:
        """``(H, W, L) float64``: p of every cell (walls and cells off the box: the wall one-hot)."""
        h2, w2 = self.free.shape
        out = np.empty((*self.shape, self.planes.shape[0] + 1), dtype=np.float64)
        _unpad_planes(self.planes, self.free, out, self.r0, self.r0 + h2 - 2, self.c0, self.c0 + w2 - 2)
        return out


@njit(cache=True, nogil=True, fastmath=True, error_model="numpy")
def _relax_step(p, free, n_wall, R, change, active, piece_ptr, piece_lo, piece_hi, block_w, i_lo, i_hi, rows, s,
                new, tot, acc):  # pragma: no cover - compiled
    # One synchronous update (eqs. 1.7, 1.8) of padded rows i_lo .. i_hi - 1, in place.
    # p: (K, h+2, w+2) planes of the K class labels, 0 on walls; free, n_wall: (h+2, w+2).
    # Planar layout so that every inner loop runs along a row and vectorises (measured
    # ~3x faster than a cell-by-cell loop over interleaved (h, w, L) data).
    # Row i is swept only over its pieces r = piece_ptr[i] .. piece_ptr[i+1] - 1, padded
    # columns piece_lo[r] <= j < piece_hi[r]: the runs of free cells (merged across short wall
    # gaps) cut at the column blocks of block_w cells; all other cells are walls, which never
    # change. Pieces of blocks that are not active[i, block] keep their values (nothing to
    # copy: there is one copy of p); consecutive active pieces of a run are swept as one.
    # change[i, block] becomes the largest change of the block's cells (0 if not active).
    # In place, yet every cell is updated from the previous update's values (Jacobi): a row's
    # new values wait in rows (3, K, w+2), the chunk's buffer, until the next row is done (it
    # needs the old ones); the chunk's first and last rows, which the chunks next to it read,
    # stay in rows[0] and rows[1 + (i_hi - i_lo - 2) % 2] for _commit_rows after every chunk
    # is done. Half the memory of two plane stacks (no wall plane either): on the 2050 x 2314
    # benchmark map 110 instead of 295 MB, whose first touch cost 0.05-0.6 s on this machine.
    # The wall plane: 1 on walls, 0 on free cells, where p(wall) (1 + q(wall)) stays 0; so its
    # neighbour sum is the cell's count of wall neighbours, n_wall (the same value the sum of
    # eight 0.0s and 1.0s gives, added in the same place).
    # relax_field hands chunks of rows to threads (topomap._jit.run_chunks; the kernel releases
    # the GIL). Scratch s (K + 1, max_run), new (K, max_run), tot and acc (max_run) is the
    # chunk's, allocated by the caller (an np.empty in a kernel is one more function for numba
    # to compile).
    # fastmath: all values are finite probabilities; it lets the sums vectorise (~20 % faster;
    # results move by ~1e-14). error_model="numpy": no zero test before each division (which
    # kept the division loop scalar); every divisor is > 0.
    K, h2, w2 = p.shape
    for i in range(i_lo, i_hi):
        out = rows[0] if i == i_lo else rows[1 + (i - i_lo - 1) % 2]
        for bb in range(change.shape[1]):
            change[i, bb] = 0.0
        r = piece_ptr[i]
        r_end = piece_ptr[i + 1]
        while r < r_end:
            if not active[i, piece_lo[r] // block_w]:
                r += 1
                continue
            # one sweep over the span of consecutive active pieces of one run
            r2 = r + 1
            while r2 < r_end and piece_lo[r2] == piece_hi[r2 - 1] and active[i, piece_lo[r2] // block_w]:
                r2 += 1
            j0 = piece_lo[r] - 1
            n = piece_hi[r2 - 1] - piece_lo[r]
            # s[k, j]: sum of label k over the 8 neighbours of cell (i, j0 + j + 1).
            for k in range(K):
                a = p[k, i - 1, j0:]
                b = p[k, i, j0:]
                c = p[k, i + 1, j0:]
                for j in range(n):
                    s[k, j] = (a[j] + a[j + 1] + a[j + 2] + b[j] + b[j + 2]
                               + c[j] + c[j + 1] + c[j + 2])
            nw = n_wall[i, j0 + 1:]
            for j in range(n):
                s[K, j] = np.float64(nw[j])
                tot[j] = 0.0
            # new[k] = p(k) (1 + q(k)), q(k) = (1/8) sum_k2 R[k, k2] s[k2]   (eqs. 1.7, 1.8)
            for k in range(K):
                for j in range(n):
                    acc[j] = 1.0
                for k2 in range(K + 1):
                    rk = 0.125 * R[k, k2]
                    for j in range(n):
                        acc[j] += rk * s[k2, j]
                b = p[k, i, j0:]
                for j in range(n):
                    v = b[j + 1] * acc[j]
                    new[k, j] = v
                    tot[j] += v
            # Walls keep their one-hot; a free cell whose every label is contradicted by
            # all neighbours (only possible with r = -1 exactly) keeps its old distribution:
            # its new values become the old ones over a total of 1 (x / 1.0 == x), so that the
            # division below has no branch.
            f = free[i, j0:]
            for j in range(n):
                if not f[j + 1] or tot[j] <= 0.0:
                    tot[j] = 1.0
                    for k in range(K):
                        new[k, j] = p[k, i, j0 + j + 1]
            # acc[j]: the cell's largest change over the labels
            for j in range(n):
                acc[j] = 0.0
            for k in range(K):
                b = p[k, i, j0:]
                d = out[k, j0:]
                for j in range(n):
                    v = new[k, j] / tot[j]
                    d[j + 1] = v
                    acc[j] = max(acc[j], abs(v - b[j + 1]))
            # change of each block: the largest over its pieces (a block can hold the end of
            # one run and the start of the next)
            for rr in range(r, r2):
                o = piece_lo[rr] - piece_lo[r]
                bk = piece_lo[rr] // block_w
                m = change[i, bk]
                for j in range(o, o + piece_hi[rr] - piece_lo[rr]):
                    m = max(m, acc[j])
                change[i, bk] = m
            r = r2
        if i - 1 > i_lo:  # row i - 1 is no longer read: its new values go in
            _put_row(p, rows[1 + (i - i_lo) % 2], i - 1, active, piece_ptr, piece_lo, piece_hi, block_w)


@njit(cache=True, nogil=True, inner=True)
def _put_row(p, buf, i, active, piece_ptr, piece_lo, piece_hi, block_w):  # pragma: no cover - compiled
    # p[:, i] = buf over the active pieces of row i (the cells _relax_step updated).
    for r in range(piece_ptr[i], piece_ptr[i + 1]):
        if active[i, piece_lo[r] // block_w]:
            for k in range(p.shape[0]):
                d = p[k, i]
                b = buf[k]
                for j in range(piece_lo[r], piece_hi[r]):
                    d[j] = b[j]


@njit(cache=True, nogil=True)
def _commit_rows(p, rows, n_rows, chunk, active, piece_ptr, piece_lo, piece_hi, block_w):  # pragma: no cover - compiled
    # After all chunks of one update: the first and the last row of every chunk of ``chunk``
    # padded rows (1 + c * chunk .. 1 + min(n_rows, (c + 1) * chunk) - 1) from rows[c] (see
    # _relax_step).
    for c in range(rows.shape[0]):
        lo = 1 + c * chunk
        hi = 1 + min(n_rows, (c + 1) * chunk)
        _put_row(p, rows[c, 0], lo, active, piece_ptr, piece_lo, piece_hi, block_w)
        if hi - 1 > lo:
            _put_row(p, rows[c, 1 + (hi - lo - 2) % 2], hi - 1, active, piece_ptr, piece_lo, piece_hi, block_w)


def _pieces(run_ptr, run_lo, run_hi, block_w):
    """The runs cut at multiples of ``block_w`` columns: (piece_ptr (h2 + 1,), lo, hi)."""
    b0 = run_lo // block_w
    cnt = (run_hi - 1) // block_w - b0 + 1
    total = int(cnt.sum())
    run = np.repeat(np.arange(len(run_lo)), cnt)
    first = np.cumsum(cnt) - cnt
    blk = b0[run] + (np.arange(total) - first[run])
    lo = np.maximum(run_lo[run], blk * block_w)
    hi = np.minimum(run_hi[run], (blk + 1) * block_w)
    cs = np.zeros(len(cnt) + 1, dtype=np.int64)
    np.cumsum(cnt, out=cs[1:])
    return cs[run_ptr], lo.astype(np.int64), hi.astype(np.int64)


def _grow_active(change, eps, out):
    """out[i, b] = some block of the 3 x 3 around (i, b) changed by at least ``eps``."""
    a = change >= eps
    out[...] = a
    out[1:] |= a[:-1]
    out[:-1] |= a[1:]
    rows = out.copy()
    out[:, 1:] |= rows[:, :-1]
    out[:, :-1] |= rows[:, 1:]


@njit(cache=True)  # serial: once per map (see topomap/_jit.py)
def _wall_neighbours(free, out):  # pragma: no cover - compiled
    # out[i, j]: how many of the 8 neighbours of padded cell (i, j) are not free (interior
    # cells only; the padding ring is wall and never swept).
    h2, w2 = free.shape
    for i in range(1, h2 - 1):
        for j in range(1, w2 - 1):
            c = 0
            for di in range(-1, 2):
                for dj in range(-1, 2):
                    if (di != 0 or dj != 0) and not free[i + di, j + dj]:
                        c += 1
            out[i, j] = c


def _free_runs(free_pad, merge_gap):
    """Runs of free cells per row of a padded free mask, as CSR arrays.

    Runs separated by fewer than ``merge_gap`` wall cells are merged (the kernel treats the
    walls inside a run as walls; merging only saves per-run overhead). Returns run_ptr
    (h2 + 1,) int64 and run_lo, run_hi (n_runs,) int64: padded columns [lo, hi) of each
    run, rows in order.
    """
    h2, w2 = free_pad.shape
    counts = np.zeros(h2, dtype=np.int64)
    _row_runs(free_pad, int(merge_gap), counts, counts, counts, False)
    run_ptr = np.zeros(h2 + 1, dtype=np.int64)
    np.cumsum(counts, out=run_ptr[1:])
    lo = np.empty(int(run_ptr[-1]), dtype=np.int64)
    hi = np.empty_like(lo)
    _row_runs(free_pad, int(merge_gap), run_ptr, lo, hi, True)
    return run_ptr, lo, hi


@njit(cache=True)  # serial: once per map (see topomap/_jit.py)
def _row_runs(free, merge_gap, ptr, lo, hi, fill):  # pragma: no cover - compiled
    # fill False: ptr[i] = number of merged runs of row i. fill True: ptr is the CSR row
    # pointer (h2 + 1) and the runs of row i go to lo/hi[ptr[i] ...].
    h2, w2 = free.shape
    for i in range(h2):
        n = 0
        at = ptr[i] if fill else 0
        j = 0
        last_hi = 0  # end of the row's previous run (read only once there is one)
        while j < w2:
            if not free[i, j]:
                j += 1
                continue
            a = j
            while j < w2 and free[i, j]:
                j += 1
            if n > 0 and a - last_hi < merge_gap:
                if fill:
                    hi[at + n - 1] = j  # joins the run before it across a short wall gap
            else:
                if fill:
                    lo[at + n] = a
                    hi[at + n] = j
                n += 1
            last_hi = j
        if not fill:
            ptr[i] = n


@njit(cache=True)  # serial: once per map (see topomap/_jit.py)
def _unpad_planes(src, free, out, r0, r1, c0, c1):  # pragma: no cover - compiled
    # out (H, W, K + 1): inside rows r0..r1, columns c0..c1 the padded class planes src
    # (K, r1 - r0 + 2, c1 - c0 + 2) cell by cell and p(wall) = not free, outside the wall
    # one-hot. One pass that writes every value once (a transposing numpy copy after a zero
    # fill took 3x longer).
    H, W, L = out.shape
    for r in range(H):
        inside = r0 <= r < r1
        for c in range(W):
            if inside and c0 <= c < c1:
                for k in range(L - 1):
                    out[r, c, k] = src[k, r - r0 + 1, c - c0 + 1]
                out[r, c, L - 1] = 0.0 if free[r - r0 + 1, c - c0 + 1] else 1.0
            else:
                for k in range(L - 1):
                    out[r, c, k] = 0.0
                out[r, c, L - 1] = 1.0


def relax(z, free, R, *, n_iter=50, tol=1e-4, freeze=0.0):
    """Probabilistic relaxation labelling of a class-probability field (eqs. 1.7, 1.8, 1.10).

    Parameters
    ----------
    z : (H, W, K) array_like of float
        Classifier histograms per cell; only free cells are read (rows are renormalised to
        sum to 1). p⁽⁰⁾ of a free cell is its z with p(wall) = 0.
    free : (H, W) array_like of bool
        Free cells. Every other cell, and every neighbour off the map, is wall with
        probability 1 and stays so.
    R : (K + 1, K + 1) array_like of float
        Compatibilities ``R[l, l2]`` = r(l, l2) from :func:`compatibilities`, wall last.
    n_iter : int, keyword-only
        Maximum number of iterations (the paper uses 50).
    tol : float, keyword-only
        Stop early once the largest absolute change of any probability in one iteration is
        below ``tol``.
    freeze : float, keyword-only
        Local convergence: a block of cells (one row, 16 columns) is no longer updated while
        no probability in it and in the eight blocks around it changed by ``freeze`` or more
        in the last iteration (it resumes when a neighbour changes again). 0 (the default)
        updates every free cell in every iteration.

    Returns
    -------
    RelaxationResult
        ``p`` (H, W, K + 1) float64, ``n_iter`` done, ``max_change`` of the last one.
        :func:`relax_field` gives the same numbers without the (H, W, K + 1) copy.

    Notes
    -----
    Update (eq. 1.7): p_i(l) ← p_i(l)(1 + q_i(l)) / Σ_l′ p_i(l′)(1 + q_i(l′)) with
    q_i(l) = (1/8) Σ_j Σ_l′ r(l, l′) p_j(l′) over the 8 neighbours j (eq. 1.8, c_ij = 1/8).
    All cells are updated from the previous iteration's values (synchronous, Jacobi style).
    A label with p = 0 stays 0 (the update is multiplicative). Computation is in float64
    (float32 was not faster), only on the bounding box of the free cells; about 25 ms per
    iteration for 2050 x 2314 cells (1.9 M free), L = 4, on 2 cores.

    References
    ----------
    Martínez Mozos et al., eqs. (1.7)–(1.10).
    """
    return relax_field(z, free, R, n_iter=n_iter, tol=tol, freeze=freeze).to_result()


def relax_field(z, free, R, *, n_iter=50, tol=1e-4, freeze=0.0) -> RelaxedField:
    """:func:`relax`, with the result left in the kernel's layout (see :class:`RelaxedField`).

    Parameters and errors are those of :func:`relax`.
    """
    z = np.asarray(z)
    free = np.asarray(free)
    R = np.ascontiguousarray(R, dtype=np.float64)
    if z.ndim != 3:
        raise ValueError(f"z must be (H, W, K), got shape {z.shape}")
    H, W, K = z.shape
    if free.shape != (H, W):
        raise ValueError(f"free must be {(H, W)} like z, got {free.shape}")
    if free.dtype != np.bool_:
        raise ValueError(f"free must be bool, got {free.dtype}")
    L = K + 1
    if R.shape != (L, L):
        raise ValueError(f"R must be {(L, L)} for {K} classes + wall, got {R.shape}")
    if not np.all(np.isfinite(R)):
        raise ValueError("R must be finite")
    n_iter = int(n_iter)
    if n_iter < 0:
        raise ValueError(f"n_iter must be >= 0, got {n_iter}")
    if not (tol >= 0):
        raise ValueError(f"tol must be >= 0, got {tol}")
    if not (freeze >= 0):
        raise ValueError(f"freeze must be >= 0, got {freeze}")

    rows = np.flatnonzero(free.any(axis=1))
    if rows.size == 0:  # all wall
        return RelaxedField(np.zeros((K, 2, 2)), np.zeros((2, 2), np.bool_), 0, 0, (H, W), 0, 0.0)
    cols = np.flatnonzero(free.any(axis=0))
    r0, r1 = int(rows[0]), int(rows[-1]) + 1
    c0, c1 = int(cols[0]), int(cols[-1]) + 1
    h, w = r1 - r0, c1 - c0
    if not (z.dtype == np.float32 or z.dtype == np.float64):
        z = z.astype(np.float64)
    free = np.ascontiguousarray(free)
    # p(0) of the K classes; zeros from the OS: the pages that hold walls only are never
    # written (walls never change), and the kernels write the free cells only
    planes = np.zeros((K, h + 2, w + 2), dtype=np.float64)
    free_pad = np.empty((h + 2, w + 2), dtype=np.bool_)
    status = np.zeros(h + 2, dtype=np.int64)
    run_chunks(lambda lo, hi: _initial_planes(z, free, r0, c0, planes, free_pad, status, lo, hi), h + 2, 64)
    if (status == 1).any():
        raise ValueError("z of free cells must be finite and non-negative")
    if (status == 2).any():
        raise ValueError("z of a free cell sums to 0")
    run_ptr, run_lo, run_hi = _free_runs(free_pad, _MERGE_GAP)
    piece_ptr, piece_lo, piece_hi = _pieces(run_ptr, run_lo, run_hi, _BLOCK_W)
    max_run = int((run_hi - run_lo).max())  # a sweep covers at most one run
    n_wall = np.zeros((h + 2, w + 2), dtype=np.uint8)
    _wall_neighbours(free_pad, n_wall)
    n_blocks = (w + 2 + _BLOCK_W - 1) // _BLOCK_W
    block_change = np.zeros((h + 2, n_blocks), dtype=np.float64)
    active = np.ones((h + 2, n_blocks), dtype=np.bool_)
    chunk = _ROWS_PER_CHUNK
    # every chunk's buffer of new rows (see _relax_step); its first and last rows wait there
    # until all chunks are done
    new_rows = np.empty(((h + chunk - 1) // chunk, 3, K, w + 2), dtype=np.float64)

    def step(lo, hi):
        _relax_step(planes, free_pad, n_wall, R, block_change, active, piece_ptr, piece_lo, piece_hi, _BLOCK_W,
                    1 + lo, 1 + hi, new_rows[lo // chunk], np.empty((L, max_run)), np.empty((K, max_run)),
                    np.empty(max_run), np.empty(max_run))

    done = 0
    change = 0.0
    for _ in range(n_iter):
        run_chunks(step, h, chunk)  # chunks of rows handed out one by one to the threads
        _commit_rows(planes, new_rows, h, chunk, active, piece_ptr, piece_lo, piece_hi, _BLOCK_W)
        done += 1
        change = float(block_change.max())
        if change < tol:
            break
        if freeze > 0:
            _grow_active(block_change, freeze, active)
    return RelaxedField(planes, free_pad, r0, c0, (H, W), done, change)


@njit(cache=True, nogil=True)
def _initial_planes(z, free, r0, c0, planes, free_pad, status, i_lo, i_hi):  # pragma: no cover - compiled
    # p(0) of the K classes on the free cells of padded rows i_lo .. i_hi - 1 (planes holds
    # zeros): z renormalised; free_pad: the free cells; status[i] = 1 if a free cell of padded
    # row i has a negative or non-finite z, 2 if its z sums to 0. One parallel pass (numpy's
    # gather, zero fill and copy took ~1 s on a 2050 x 2314 map): relax_field hands chunks of
    # rows to threads (the kernel releases the GIL).
    K, h2, w2 = planes.shape
    for i in range(i_lo, i_hi):
        for j in range(w2):
            free_pad[i, j] = False
        if i == 0 or i == h2 - 1:
            continue
        r = r0 + i - 1
        for j in range(1, w2 - 1):
            c = c0 + j - 1
            if not free[r, c]:
                continue
            free_pad[i, j] = True
            tot = 0.0
            for k in range(K):
                v = np.float64(z[r, c, k])
                if not (v >= 0.0 and v < np.inf):
                    status[i] = 1
                tot += v
            if not (tot > 0.0):
                if status[i] == 0:
                    status[i] = 2
                continue
            for k in range(K):
                planes[k, i, j] = np.float64(z[r, c, k]) / tot
