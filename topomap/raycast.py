"""Simulated 360° laser scans on an occupancy grid (DESIGN.md §2).

At the centre of a free cell, beam ``k`` of ``n_beams`` leaves at angle
``2πk / n_beams`` counter-clockwise from +x (x = increasing column, y = up =
decreasing row). Its range is the **exact** Euclidean distance from the cell centre
to the first point of the ray that lies in a blocking cell, capped at ``max_range``.
Cells outside the map count as blocking, so a ray that leaves the map stops at the
border edge.

Geometry and tie rule
---------------------
Cell ``(r, c)`` is the *closed* unit square ``[c, c + 1] × [r, r + 1]`` (in cells),
and a ray is stopped by the first blocking closed square it touches. Consequences:

* **Exact grid corners block.** A ray through a grid corner touches all cells that
  meet at that corner; if any of the cells beyond the corner (the two side
  neighbours or the diagonal one) is blocking, the range is the distance to the
  corner. A ray never slips through two blocking cells that touch only at a corner,
  so an 8-connected staircase wall stops 45° beams as it stops every other beam.
  From a cell centre this happens only for the diagonal beams (angles that are odd
  multiples of 45°, i.e. ``8k % n_beams == 0`` and ``4k % n_beams != 0``): the
  tangent of any other rational multiple of π is irrational, so no other beam hits
  a lattice corner exactly.
* **Beams along the axes** (``4k % n_beams == 0``) run through the middle of a row
  or column of cells, never along a grid line (cell centres lie on half-integers),
  so they need no tie rule; their direction is set to exactly (±1, 0) / (0, ±1).
  Diagonal beams get exactly equal components (√½), so that the x and y crossing
  distances tie exactly in floating point rather than by the accident of
  ``cos(π/4) != sin(π/4)`` in float64.
* The crossing distances are computed as ``(i + 0.5) / |dx|`` and
  ``(j + 0.5) / |dy|`` (cells); the reference caster in ``tests/naive_raycast.py``
  uses the same expressions, so both order near-ties identically.

Algorithm
---------
Every ray starts at a cell centre, so for beam ``k`` the sequence of cells it enters
(offsets ``(dr, dc)`` from the start cell) and their entry distances are the same for
every start cell. These *templates* are computed once per call (a grid traversal up to
``max_range`` or the map diagonal); walking a ray is then a table look-up
``blocking[start + offset_j]``. The walk is accelerated by sphere tracing: the
*square clearance* of a free cell is the distance between its closed square and the
nearest blocking square (computed exactly, see :func:`_quadrant_clearance`), so when the
ray leaves cell j at ``t_{j+1}`` it is free until ``t_{j+1} + clearance`` (the stretch
inside the cell is a point of its square, so the clearance holds from the exit on), and
every template entry before that is skipped through a per-beam table from distance (in
bins of 1/4 cell, rounded down; coarser for rays longer than 8191 cells) to template
index (about a quarter fewer steps than skipping from the entry). The first jump from the
start centre uses the start square's clearance on the beam's grid + ½. Skips are
conservative (they may stop early, never late), so the last cells before a wall are
visited one by one and the result stays exact. The map is padded with a ring of
blocking cells, which is exactly the border rule and makes the border test free.
A ray only moves away from the squares behind it, so each beam walks on the clearance
grid of its quadrant of travel (distances to the blocking squares on that side only:
about a fifth fewer steps); the four diagonal beams keep the isotropic grid, because
at the exact corners they pass they also touch the side cells behind.
A ray's whole state is one 64-bit word (cell offset, template index, distance bin, with
the sign bit marking the end of the template), so a step is two loads: the clearance
under the ray and the next word (the following entry, or the skip target).
The kernel walks one beam over a chunk of start cells (its tables stay in cache) and
four start cells in lockstep, so that their chains of dependent loads overlap. The
start cells are reordered into 16 × 16 tiles (results go back to the caller's order),
so that neighbouring rays of a chunk read the same cache lines of the clearance grid.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from topomap._jit import njit, run_chunks
from topomap.errors import ConfigError, TopomapError

__all__ = ["scan_angles", "cast_scans", "iter_scan_blocks", "prepare_caster"]

#: Look-up bins per cell of ray length for the distance → template index table (at most).
_BINS_PER_CELL = 4
#: Safety margin (cells) subtracted from every clearance: covers float rounding in the
#: clearance (a square root of an integer) before rounding down to bins.
_CLEARANCE_EPS = 1e-4
#: Start cells per parallel task of the kernel.
_CHUNK = 1024
#: Tile (rows x columns) in which the kernel orders start cells.
_TILE_H = 16
_TILE_W = 16
#: Low bits of a ray's state word that hold the flat cell offset (see _cast_rays).
_OFFSET_BITS = 32
#: Clearance value of a blocking cell (uint8 clearance grid).
_BLOCKED = 255
#: Columns per parallel task of the clearance envelope pass.
_QC_BLOCK = 64
#: Largest squared distance (cells²) in the clearance look-up table (4,291 at 4 bins a cell).
_QC_TABLE_MAX = 1 << 16
_HALF_SQRT2 = math.sqrt(0.5)


def scan_angles(n_beams: int) -> np.ndarray:
    """Beam angles of a simulated scan.

    Parameters
    ----------
    n_beams : int
        Number of beams, >= 1.

    Returns
    -------
    angles : (n_beams,) ndarray of float64
        ``2πk / n_beams`` radians, counter-clockwise from +x (x = column direction,
        y = up = decreasing row).
    """
    n_beams = _check_n_beams(n_beams)
    return 2.0 * np.pi * np.arange(n_beams, dtype=np.float64) / n_beams


def _diagonal_beams(n_beams: int) -> np.ndarray:
    """(n_beams,) bool: the beams at odd multiples of 45°, which pass exact grid corners."""
    k = np.arange(n_beams)
    return ((8 * k) % n_beams == 0) & ((4 * k) % n_beams != 0)


def _beam_directions(n_beams: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (dx, dy) of the beams, dy pointing up (= decreasing row).

    Axis beams are exactly (±1, 0) / (0, ±1); diagonal beams have |dx| == |dy| == √½
    exactly, so their corner crossings tie exactly (see the module docstring).
    """
    k = np.arange(n_beams)
    angles = 2.0 * np.pi * k / n_beams
    dx = np.cos(angles)
    dy = np.sin(angles)
    axis = (4 * k) % n_beams == 0
    diag = _diagonal_beams(n_beams)
    dx[axis] = np.round(dx[axis])
    dy[axis] = np.round(dy[axis])
    dx[diag] = np.copysign(_HALF_SQRT2, dx[diag])
    dy[diag] = np.copysign(_HALF_SQRT2, dy[diag])
    return dx, dy


@njit(cache=True)
def _trace_templates(adx, ady, sx, sy, t_cap, max_len, off_r, off_c, entry_t, lengths):
    """Cells entered by each beam from the centre of cell (0, 0), in order.

    For beam k, entry j is the cell ``(off_r[k, j], off_c[k, j])`` (row, column offset)
    first touched at ``entry_t[k, j]`` cells from the start centre. At an exact grid
    corner the two side cells and the diagonal cell are all entered at the corner
    distance (tie rule: corners block). Entries stop at the first one beyond
    ``t_cap``; ``lengths[k]`` is the number written, the rest is left as is.
    """
    n_beams = adx.shape[0]
    inf = np.inf
    for k in range(n_beams):
        ax = adx[k]
        ay = ady[k]
        stc = sx[k]
        str_ = sy[k]
        r = 0
        c = 0
        i = 0
        j = 0
        n = 0
        while n < max_len - 3:
            tx = (i + 0.5) / ax if ax > 0.0 else inf
            ty = (j + 0.5) / ay if ay > 0.0 else inf
            if tx < ty:
                c += stc
                i += 1
                off_r[k, n] = r
                off_c[k, n] = c
                entry_t[k, n] = tx
                n += 1
                t = tx
            elif ty < tx:
                r += str_
                j += 1
                off_r[k, n] = r
                off_c[k, n] = c
                entry_t[k, n] = ty
                n += 1
                t = ty
            else:
                # exact corner: both side neighbours and the diagonal cell
                off_r[k, n] = r
                off_c[k, n] = c + stc
                entry_t[k, n] = tx
                off_r[k, n + 1] = r + str_
                off_c[k, n + 1] = c
                entry_t[k, n + 1] = tx
                r += str_
                c += stc
                i += 1
                j += 1
                off_r[k, n + 2] = r
                off_c[k, n + 2] = c
                entry_t[k, n + 2] = tx
                n += 3
                t = tx
            if t > t_cap:
                break
        lengths[k] = n


@njit(cache=True, nogil=True)
def _cast_rays(clearances, beam_grid, starts, start_bin, step_word, jump_word, entry_t, j_shift, j_mask,
               bin_shift, b_last, resolution, max_range, out, dest, chunk, c_lo, c_hi):
    """Exact ranges of all beams from a block of start cells (sphere-traced template walk).

    A ray's state is one int64 *word* naming a template entry j of its beam: bits 0-31 the
    flat index offset of the cell (signed), bits ``j_shift …`` the index j, the top bits
    (from ``bin_shift``) ``floor(t_exit · bins_per_cell)``, ``t_exit`` the distance where the
    ray leaves cell j (the entry distance of entry j + 1); the sentinel entry (at or
    beyond the cap) has all bin bits set, so its word is negative. One step is one load of
    the clearance under the ray and one load of the next word: the entry after j, or, when
    the clearance is at least one bin, the first entry at or beyond ``bin + clearance``
    (beyond entry j, since ``t_exit >= t_j``).

    Parameters
    ----------
    clearances : (G, Hp * Wp) uint8
        Padded clearance grids, flattened: 255 for blocking cells, otherwise the number of
        whole bins (capped at 254) every point of the cell's closed square is away from every
        blocking square that a ray of the grid's beams can still reach (see
        :func:`_quadrant_clearance`).
    beam_grid : (n_beams,) int64
        The clearance grid each beam walks on.
    starts : (N,) int64
        Flat indices of the start cells in the padded grid.
    start_bin : (G, N) int64
        Whole bins of free distance from each start cell centre towards the blocking squares
        of each clearance grid: the start square's clearance + ``floor(bins_per_cell / 2)``.
    step_word : (n_beams, L) int64
        ``step_word[k, j]`` = the word of entry j + 1 of beam k.
    jump_word : (n_beams, B) int64
        ``jump_word[k, b]`` = the word of the first entry with ``entry_t >= b / bins_per_cell``
        (at most the sentinel).
    entry_t : (n_beams, L) float64
        Entry distance (cells) of template entry j; the sentinel holds the cap.
    j_shift, j_mask, bin_shift, b_last : int
        Word layout, and the last valid bin (``B - 1``).
    out : (M, n_beams) float64
        Ranges in metres, ``min(t · resolution, max_range)``; start cell i goes to
        row ``dest[i]``.
    dest : (N,) int64
        Output row of each start cell.
    chunk : int
        Start cells per task.
    c_lo, c_hi : int
        The tasks ``c_lo .. c_hi - 1`` to run (start cells ``c_lo * chunk ..``): the caller hands
        tasks to threads (``topomap._jit.run_chunks``; the kernel releases the GIL).
    """
    n = starts.shape[0]
    n_beams = jump_word.shape[0]
    low = np.int64(0xFFFFFFFF)
    for ci in range(c_lo, c_hi):
        begin = ci * chunk
        stop = min(n, begin + chunk)
        for k in range(n_beams):
            # one beam over the chunk: its tables stay in cache
            step_k = step_word[k]
            jump_k = jump_word[k]
            entry_k = entry_t[k]
            clearance = clearances[beam_grid[k]]
            start_k = start_bin[beam_grid[k]]
            # Four start cells walk in lockstep: their dependency chains (load clearance ->
            # load word) overlap instead of waiting on each other.
            for i in range(begin, stop, 4):
                i0 = i
                i1 = i + 1 if i + 1 < stop else i
                i2 = i + 2 if i + 2 < stop else i
                i3 = i + 3 if i + 3 < stop else i
                s0 = starts[i0]
                s1 = starts[i1]
                s2 = starts[i2]
                s3 = starts[i3]
                x0 = jump_k[start_k[i0]]
                x1 = jump_k[start_k[i1]]
                x2 = jump_k[start_k[i2]]
                x3 = jump_k[start_k[i3]]
                d0 = False
                d1 = False
                d2 = False
                d3 = False
                while True:
                    if not d0:
                        v = clearance[s0 + np.int32(x0 & low)]
                        if v == 255 or x0 < 0:
                            d0 = True
                        else:
                            far = jump_k[min((x0 >> bin_shift) + v, b_last)]
                            near = step_k[(x0 >> j_shift) & j_mask]
                            x0 = far if v > 0 else near
                    if not d1:
                        v = clearance[s1 + np.int32(x1 & low)]
                        if v == 255 or x1 < 0:
                            d1 = True
                        else:
                            far = jump_k[min((x1 >> bin_shift) + v, b_last)]
                            near = step_k[(x1 >> j_shift) & j_mask]
                            x1 = far if v > 0 else near
                    if not d2:
                        v = clearance[s2 + np.int32(x2 & low)]
                        if v == 255 or x2 < 0:
                            d2 = True
                        else:
                            far = jump_k[min((x2 >> bin_shift) + v, b_last)]
                            near = step_k[(x2 >> j_shift) & j_mask]
                            x2 = far if v > 0 else near
                    if not d3:
                        v = clearance[s3 + np.int32(x3 & low)]
                        if v == 255 or x3 < 0:
                            d3 = True
                        else:
                            far = jump_k[min((x3 >> bin_shift) + v, b_last)]
                            near = step_k[(x3 >> j_shift) & j_mask]
                            x3 = far if v > 0 else near
                    if d0 and d1 and d2 and d3:
                        break
                t = entry_k[(x0 >> j_shift) & j_mask] * resolution
                out[dest[i0], k] = t if t < max_range else max_range
                t = entry_k[(x1 >> j_shift) & j_mask] * resolution
                out[dest[i1], k] = t if t < max_range else max_range
                t = entry_k[(x2 >> j_shift) & j_mask] * resolution
                out[dest[i2], k] = t if t < max_range else max_range
                t = entry_k[(x3 >> j_shift) & j_mask] * resolution
                out[dest[i3], k] = t if t < max_range else max_range


@njit(cache=True, nogil=True)
def _row_gaps(padded, sx, nxt, r_lo, r_hi):  # pragma: no cover - compiled
    """First pass of :func:`_qc_columns`, rows ``r_lo .. r_hi - 1``: ``nxt[r, c]`` the gap
    (whole cells) from (r, c) to the nearest blocking cell on the ``sx`` side of its row."""
    hp, wp = padded.shape
    far = wp + 1
    for r in range(r_lo, r_hi):
        d = far
        for i in range(wp):
            c = wp - 1 - i if sx > 0 else i
            if padded[r, c]:
                d = 0
            elif d < far:
                d += 1
            nxt[r, c] = d


def _quadrant_clearance(padded, sx, sy, bins_per_cell, eps, out, nxt, deques, row_gaps=True):
    """Square clearance towards one quadrant (see :func:`_qc_columns`): both passes, each in
    chunks on threads (the kernels release the GIL). ``row_gaps=False``: ``nxt`` already holds
    the first pass of this ``sx`` (the quadrant before had the same ``sx``)."""
    hp, wp = padded.shape
    table = _clearance_table(bins_per_cell, eps)
    if row_gaps:
        run_chunks(lambda lo, hi: _row_gaps(padded, sx, nxt, lo, hi), hp, 64)
    run_chunks(lambda lo, hi: _qc_columns(padded, sx, sy, bins_per_cell, eps, out, nxt, deques, table,
                                          np.empty(_QC_BLOCK, np.int64), np.empty(_QC_BLOCK, np.int64), lo, hi),
               (wp + _QC_BLOCK - 1) // _QC_BLOCK, 1)


def _clearance_table(bins_per_cell, eps):
    """``table[d2]``: the clearance in whole bins of a squared distance ``d2`` (cells²), for
    ``d2 = 0 … min(ceil(cap²), _QC_TABLE_MAX)`` (``cap``: 254 bins + 2 cells, see
    :func:`_qc_columns`), by the kernel's own float expression: a look-up instead of a square
    root and a floor per cell."""
    cap = (_BLOCKED - 1) / bins_per_cell + 2.0
    d2 = np.arange(min(math.ceil(cap * cap), _QC_TABLE_MAX) + 1, dtype=np.float64)
    v = np.floor((np.sqrt(d2) - eps) * bins_per_cell)
    return np.clip(v, 0, _BLOCKED - 1).astype(np.uint8)


@njit(cache=True, nogil=True)
def _qc_columns(padded, sx, sy, bins_per_cell, eps, out, nxt, deques, table, bot, top, b_lo, b_hi):
    """Square clearance towards one quadrant, in whole bins (uint8, 255 = blocking).

    ``nxt`` ((Hp, Wp) int32) and ``deques`` ((Wp, Hp, 2) int32): scratch, overwritten (the caller
    reuses them across the four quadrants: allocating 3 x 19 MB per grid cost ~20 ms on a
    2050 x 2314 map). ``table``: :func:`_clearance_table`.

    For the free cell (r, c): the distance between its closed square and the nearest
    blocking square (r', c') with ``sx (c' − c) >= 0`` and ``sy (r' − r) >= 0``, i.e. the
    blocking cells a ray can still touch after it entered the cell while heading
    ``sx`` in columns and ``sy`` in rows: every later point of such a ray lies strictly on
    that side of the entry point (which is on the cell's boundary), so the squares behind
    it are out of reach. Rounded down to bins after subtracting ``eps`` and capped at 254,
    like the isotropic clearance.

    Exact, in O(cells): one pass per row gives the gap ``g(r', c)`` (whole cells) to the
    nearest blocking column on the ``sx`` side; then for each column the squared distance
    ``min(g(r)², min_{k >= 1} (k − 1)² + g(r + sy k)²)`` is a lower envelope of unit
    parabolas whose centres all lie ahead of the query, which moves away from them: a
    parabola once beaten by a nearer one stays beaten, so a deque (pruned at both ends,
    integer arithmetic throughout) answers every row of the column in amortised O(1). The
    squared distance is an integer, so its bins are a look-up in ``table`` (the float
    expression beyond the table's end).

    ``nxt`` holds that first pass (:func:`_row_gaps` with the same ``sx``); this is the second,
    over the blocks ``b_lo .. b_hi - 1`` of ``_QC_BLOCK`` columns (the caller hands blocks to
    threads; the kernel releases the GIL).
    """
    hp, wp = padded.shape
    far = wp + 1
    cap = (_BLOCKED - 1) / bins_per_cell + 2.0
    cap2 = cap * cap
    icap2 = np.int64(math.ceil(cap2))
    n_table = table.shape[0]
    # Columns in blocks, rows outer: every access of the grids runs along a row. Column c's
    # deque is deques[c, bot[c] .. top[c]] (centre, value): its ends' entries side by side
    # (~10 % less time than slots a grid row apart, 2050 x 2314 map).
    for bi in range(b_lo, b_hi):
        c0 = bi * _QC_BLOCK
        c1 = min(wp, c0 + _QC_BLOCK)
        for q in range(c1 - c0):  # bot, top: the caller's scratch of _QC_BLOCK slots
            bot[q] = 0
            top[q] = -1
        for i in range(hp):
            r = hp - 1 - i if sy > 0 else i
            s = sy * r
            u = s + 1           # rows k >= 1 ahead cost (k - 1)² + f: parabolas at u
            for c in range(c0, c1):
                q = c - c0
                b0 = bot[q]
                t0 = top[q]
                dq = deques[c]
                if padded[r, c]:
                    # its parabola (gap 0, nearest centre) beats every other one for all the
                    # rows behind: the deque restarts with it alone (the same envelope as
                    # pushing it; ~30 % less time on a 2050 x 2314 map, mostly unknown cells)
                    out[r, c] = _BLOCKED
                    dq[0, 0] = s
                    dq[0, 1] = 0
                    bot[q] = 0
                    top[q] = 0
                    continue
                g = nxt[r, c]
                gx = g - 1 if g > 0 else 0
                while t0 > b0:
                    a0 = dq[b0, 0] - u
                    a1 = dq[b0 + 1, 0] - u
                    if a1 * a1 + dq[b0 + 1, 1] <= a0 * a0 + dq[b0, 1]:
                        b0 += 1
                    else:
                        break
                best = icap2    # the cap: every squared distance from ceil(cap²) on gives 254
                if t0 >= b0:
                    a0 = np.int64(dq[b0, 0] - u)
                    best = min(best, a0 * a0 + dq[b0, 1])
                if g < far:
                    best = min(best, np.int64(gx) * gx)
                if best < n_table:
                    out[r, c] = table[best]
                else:
                    v = math.floor((math.sqrt(min(cap2, float(best))) - eps) * bins_per_cell)
                    out[r, c] = min(max(v, 0), _BLOCKED - 1)
                # this row joins the envelope for the rows behind it (a gap beyond the cap
                # never matters)
                f = np.int64(gx) * gx
                if g < far and f < icap2:
                    while t0 > b0:
                        # drop the top b if the new parabola overtakes it no later than b
                        # overtakes the one below it, p: x(b, new) >= x(p, b), crossings
                        # x(far, near) = (far² − near² + f_far − f_near) / (2 (far − near))
                        pb = np.int64(dq[t0 - 1, 0])
                        fb = np.int64(dq[t0 - 1, 1])
                        b = np.int64(dq[t0, 0])
                        vb = np.int64(dq[t0, 1])
                        if (b * b - s * s + vb - f) * (pb - b) >= (pb * pb - b * b + fb - vb) * (b - s):
                            t0 -= 1
                        else:
                            break
                    t0 += 1
                    dq[t0, 0] = s
                    dq[t0, 1] = f
                bot[q] = b0
                top[q] = t0


class _Prepared:
    """Everything computed once per call: padded clearance grid, templates, word tables."""

    def __init__(self, blocking, resolution, n_beams, max_range):
        h, w = blocking.shape
        hp, wp = h + 2, w + 2
        self.wp = wp
        diag = math.hypot(hp, wp) + 2.0
        t_cap = min(max_range / resolution, diag)
        dx, dy = _beam_directions(n_beams)
        adx = np.abs(dx)
        ady = np.abs(dy)
        sx = np.where(dx < 0, -1, 1).astype(np.int64)
        sy = np.where(dy > 0, -1, 1).astype(np.int64)  # up = decreasing row
        # crossings up to t: <= t·|dx| + t·|dy| + 2, a corner adds one more entry
        max_len = int(math.ceil(t_cap * (float(np.max(adx + ady)) + 1.0))) + 8
        # Word layout (see _cast_rays): the offset, then j, then the bin; the bin
        # field's top bit is the word's sign bit, set only in the sentinel.
        j_bits = max(16, (max_len + 1).bit_length())
        bin_bits = 64 - _OFFSET_BITS - j_bits
        self.j_shift = _OFFSET_BITS
        self.bin_shift = _OFFSET_BITS + j_bits
        bins_per_cell = min(float(_BINS_PER_CELL), (2 ** (bin_bits - 1) - 3) / t_cap)
        S = bins_per_cell

        padded = np.ones((hp, wp), dtype=bool)
        padded[1:-1, 1:-1] = blocking      # the ring of blocking cells is the map border
        # One clearance grid per quadrant of travel (a ray ignores what lies behind it), and
        # the isotropic one, the nearest over all four sides, for the diagonal beams: they
        # pass exact grid corners, where the tie rule makes them touch side cells behind.
        quads = ((1, 1), (1, -1), (-1, 1), (-1, -1))
        grids = np.empty((len(quads) + 1, hp, wp), dtype=np.uint8)
        work = (np.empty((hp, wp), np.int32), np.empty((wp, hp, 2), np.int32))
        for g, (qx, qy) in enumerate(quads):  # the quadrants of one sx share the row pass
            _quadrant_clearance(padded, qx, qy, S, _CLEARANCE_EPS, grids[g], *work,
                                row_gaps=g == 0 or quads[g - 1][0] != qx)
        del work
        np.minimum.reduce(grids[:len(quads)], out=grids[len(quads)])
        self.clearances = grids.reshape(len(quads) + 1, hp * wp)
        self.beam_grid = np.where(_diagonal_beams(n_beams), len(quads),
                                  [quads.index((int(a), int(b))) for a, b in zip(sx, sy)]).astype(np.int64)
        # From the centre itself the free distance is at least the square clearance + ½ (on
        # its way to a square the ray first crosses the start square's boundary, ½ away):
        # floor((d + ½) S) >= floor(d S) + floor(S / 2) whole bins, per grid (cast()).
        self.start_extra = int(S // 2)

        off_r = np.zeros((n_beams, max_len + 1), dtype=np.int64)
        off_c = np.zeros((n_beams, max_len + 1), dtype=np.int64)
        entry_t = np.full((n_beams, max_len + 1), t_cap, dtype=np.float64)
        lengths = np.zeros(n_beams, dtype=np.int64)
        _trace_templates(adx, ady, sx, sy, t_cap, max_len, off_r, off_c, entry_t, lengths)
        if not np.all(entry_t[np.arange(n_beams), lengths - 1] > t_cap):  # pragma: no cover
            raise AssertionError("raycast: template buffer too short")
        # entries beyond the cap (a suffix of each row) become sentinels: t = cap and
        # offset 0, the start cell itself, which is free
        beyond = entry_t > t_cap
        entry_t[beyond] = t_cap
        off_r[beyond] = 0
        off_c[beyond] = 0
        last = np.array([np.searchsorted(entry_t[k], t_cap, side="left")
                         for k in range(n_beams)], dtype=np.int64)
        n_len = max_len + 1
        j = np.broadcast_to(np.arange(n_len, dtype=np.int64), (n_beams, n_len))
        # The word's bin is that of the cell's *exit* (the next entry's distance): the whole
        # stretch of the ray inside the closed square is a point of the square, so the
        # clearance holds from the exit on.
        exit_t = np.empty_like(entry_t)
        exit_t[:, :-1] = entry_t[:, 1:]
        exit_t[:, -1] = t_cap
        bins = np.floor(exit_t * S).astype(np.int64)
        bins[j >= last[:, None]] = 2 ** bin_bits - 1          # the sentinel: negative word
        offsets = (off_r * wp + off_c) & 0xFFFFFFFF
        words = (offsets | (j << self.j_shift) | (bins << self.bin_shift)).astype(np.uint64).view(np.int64)
        step = np.empty_like(words)
        step[:, :-1] = words[:, 1:]
        step[:, -1] = words[:, -1]
        n_bins = int(t_cap * S) + 2
        bounds = np.arange(n_bins, dtype=np.float64) / S
        first = np.empty((n_beams, n_bins), dtype=np.int64)
        for k in range(n_beams):
            first[k] = np.minimum(np.searchsorted(entry_t[k], bounds, side="left"), last[k])
        self.step_word = step
        self.jump_word = np.ascontiguousarray(np.take_along_axis(words, first, axis=1))
        self.entry_t = entry_t
        self.j_mask = 2 ** j_bits - 1
        self.bins_per_cell = S
        self.n_bins = n_bins
        self.resolution = float(resolution)
        self.max_range = float(max_range)

    def cast(self, rows, cols, out):
        rows = rows.astype(np.int64)
        cols = cols.astype(np.int64)
        # walk the cells in small 2-D tiles: neighbouring rays share cache lines
        dest = np.lexsort((cols, rows, cols // _TILE_W, rows // _TILE_H))
        rows = rows[dest]
        cols = cols[dest]
        starts = (rows + 1) * self.wp + (cols + 1)
        start_bin = self.clearances[:, starts].astype(np.int64) + self.start_extra
        np.clip(start_bin, 0, self.n_bins - 1, out=start_bin)
        # Chunks go to threads one at a time, not in two fixed halves: on a shared machine a
        # thread slowed by a neighbour then takes fewer of them (each writes its own rows, so
        # the result does not depend on the schedule).
        args = (self.clearances, self.beam_grid, starts, start_bin, self.step_word, self.jump_word, self.entry_t,
                self.j_shift, self.j_mask, self.bin_shift, self.n_bins - 1, self.resolution, self.max_range, out,
                dest, _CHUNK)
        run_chunks(lambda lo, hi: _cast_rays(*args, lo, hi), (starts.shape[0] + _CHUNK - 1) // _CHUNK, 1)


def _check_n_beams(n_beams) -> int:
    if isinstance(n_beams, (bool, np.bool_)) or not isinstance(n_beams, (int, np.integer)):
        raise ConfigError(f"raycast: n_beams must be an integer >= 1, got {n_beams!r}")
    if n_beams < 1:
        raise ConfigError(f"raycast: n_beams must be an integer >= 1, got {n_beams}")
    return int(n_beams)


def _check_positive(name: str, value, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"raycast: {name} must be a positive number of {unit}, "
                          f"got {value!r}") from None
    if not (math.isfinite(v) and v > 0.0):
        raise ConfigError(f"raycast: {name} must be a positive finite number of {unit}, "
                          f"got {value!r}")
    return v


def _validate(blocking, rows, cols, resolution, n_beams, max_range, noise_std):
    blocking = np.asarray(blocking)
    if blocking.ndim != 2:
        raise ValueError(f"raycast: blocking must be a 2-D (H, W) bool array, "
                         f"got shape {blocking.shape}")
    if blocking.dtype != np.bool_:
        raise ValueError(f"raycast: blocking must have dtype bool, got {blocking.dtype}")
    rows = np.asarray(rows)
    cols = np.asarray(cols)
    for name, a in (("rows", rows), ("cols", cols)):
        if a.ndim != 1:
            raise ValueError(f"raycast: {name} must be a 1-D integer array, got shape {a.shape}")
        if a.size and not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"raycast: {name} must have an integer dtype, got {a.dtype}")
    if rows.shape != cols.shape:
        raise ValueError(f"raycast: rows and cols must have the same length, "
                         f"got {rows.shape[0]} and {cols.shape[0]}")
    rows = rows.astype(np.int64)
    cols = cols.astype(np.int64)
    h, w = blocking.shape
    outside = (rows < 0) | (rows >= h) | (cols < 0) | (cols >= w)
    if np.any(outside):
        i = int(np.argmax(outside))
        raise TopomapError(f"raycast: scan position (row {rows[i]}, col {cols[i]}) is outside "
                           f"the {h} x {w} map")
    if rows.size:
        bad = blocking[rows, cols]
        if np.any(bad):
            i = int(np.argmax(bad))
            raise TopomapError(f"raycast: scan position (row {rows[i]}, col {cols[i]}) is not a "
                               f"free cell ({int(bad.sum())} of {rows.size} positions are "
                               f"occupied or unknown)")
    resolution = _check_positive("resolution", resolution, "metres per cell")
    n_beams = _check_n_beams(n_beams)
    max_range = _check_positive("max_range", max_range, "metres")
    try:
        noise_std = float(noise_std)
    except (TypeError, ValueError):
        raise ConfigError(f"raycast: noise_std must be a number of metres >= 0, "
                          f"got {noise_std!r}") from None
    if not (math.isfinite(noise_std) and noise_std >= 0.0):
        raise ConfigError(f"raycast: noise_std must be a finite number of metres >= 0, "
                          f"got {noise_std!r}")
    return blocking, rows, cols, resolution, n_beams, max_range, noise_std


def _make_rng(rng) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return np.random.default_rng(rng)
    raise ValueError(f"raycast: rng must be a numpy Generator, an int seed or None, "
                     f"got {type(rng).__name__}")


def _add_noise(ranges, noise_std, max_range, gen):
    ranges += gen.normal(0.0, noise_std, size=ranges.shape)
    np.clip(ranges, 0.0, max_range, out=ranges)


def prepare_caster(blocking, *, resolution, n_beams=360, max_range=30.0):
    """The per-map tables of the caster (clearance grids, templates), for several calls of
    :func:`iter_scan_blocks` on the same map (``caster=``): they cost ~0.1-0.3 s per call on a
    benchmark map. Arguments as :func:`iter_scan_blocks`."""
    blocking, _, _, resolution, n_beams, max_range, _ = _validate(
        blocking, np.zeros(0, np.int64), np.zeros(0, np.int64), resolution, n_beams, max_range, 0.0)
    prep = _Prepared(blocking, resolution, n_beams, max_range)
    prep.key = (blocking.shape, resolution, n_beams, max_range)
    return prep


def iter_scan_blocks(blocking, rows, cols, *, resolution, n_beams=360, max_range=30.0,
                     block_size=16384, noise_std=0.0, rng=None, reuse=False, caster=None
                     ) -> Iterator[tuple[int, np.ndarray]]:
    """Simulated scans from many cells, one block of cells at a time.

    Memory stays bounded by ``block_size × n_beams`` ranges plus the per-call tables
    (templates, clearance grids), which are computed once, before the first block.

    Parameters
    ----------
    blocking : (H, W) ndarray of bool
        True where a cell stops beams (occupied or unknown). Not modified.
    rows, cols : (N,) ndarray of int
        Start cells; each must be inside the map and not blocking.
    resolution : float
        Metres per cell.
    n_beams : int, optional
        Beams per scan, beam k at ``2πk / n_beams`` counter-clockwise from +x.
    max_range : float, optional
        Range cap in metres.
    block_size : int, optional
        Cells per block.
    noise_std : float, optional
        Standard deviation (metres) of Gaussian range noise; ranges are then clipped
        to ``[0, max_range]``. 0 gives exact ranges.
    rng : numpy.random.Generator or int or None, optional
        Source of the noise (a seed gives reproducible noise). Drawn block after block,
        so the concatenated blocks equal :func:`cast_scans` with the same seed.
    reuse : bool, optional
        Write every block into the same buffer (a block is then valid only until the next
        one is asked for). Saves the operating system mapping and zeroing a fresh
        ``block_size × n_beams`` array per block (~47 MB at the defaults; ~1 s of system
        time over a 2050 × 2314 map).
    caster : optional
        :func:`prepare_caster` of the same ``blocking`` and settings (not checked cell by
        cell: the caller keeps them together), so that its tables are not computed again.

    Yields
    ------
    start : int
        Index into ``rows``/``cols`` of the block's first cell.
    ranges : (n, n_beams) ndarray of float64
        Ranges in metres of cells ``start … start + n − 1`` (a new array per block, unless
        ``reuse``).

    Raises
    ------
    TopomapError
        A start cell is outside the map or blocking.
    ConfigError
        A setting (resolution, n_beams, max_range, noise_std) is out of range.
    ValueError
        Arrays of the wrong shape or dtype.
    """
    blocking, rows, cols, resolution, n_beams, max_range, noise_std = _validate(
        blocking, rows, cols, resolution, n_beams, max_range, noise_std)
    if isinstance(block_size, bool) or not isinstance(block_size, (int, np.integer)) \
            or block_size < 1:
        raise ConfigError(f"raycast: block_size must be an integer >= 1, got {block_size!r}")
    gen = _make_rng(rng) if noise_std > 0.0 else None
    if caster is not None and caster.key != (blocking.shape, resolution, n_beams, max_range):
        raise ValueError("raycast: caster was prepared for another map or other scan settings")
    return _iter_blocks(blocking, rows, cols, resolution, n_beams, max_range, int(block_size),
                        noise_std, gen, bool(reuse), caster)


def _iter_blocks(blocking, rows, cols, resolution, n_beams, max_range, block_size, noise_std,
                 gen, reuse, caster=None):
    # A generator body: validation above runs eagerly, the work here lazily.
    n = rows.shape[0]
    if n == 0:
        return
    prep = caster if caster is not None else _Prepared(blocking, resolution, n_beams, max_range)
    buffer = np.empty((min(block_size, n), n_beams), dtype=np.float64) if reuse else None
    for start in range(0, n, block_size):
        stop = min(start + block_size, n)
        if buffer is None:
            out = np.empty((stop - start, n_beams), dtype=np.float64)
        else:
            out = buffer[:stop - start]
        prep.cast(rows[start:stop], cols[start:stop], out)
        if gen is not None:
            _add_noise(out, noise_std, max_range, gen)
        yield start, out


def cast_scans(blocking, rows, cols, *, resolution, n_beams=360, max_range=30.0,
               noise_std=0.0, rng=None) -> np.ndarray:
    """Simulated 360° scans from the centres of the given free cells (DESIGN.md §2).

    Parameters
    ----------
    blocking : (H, W) ndarray of bool
        True where a cell stops beams (occupied or unknown). Not modified.
    rows, cols : (N,) ndarray of int
        Start cells (row 0 = top of the map); each must be inside the map and free.
    resolution : float
        Metres per cell.
    n_beams : int, optional
        Beams per scan; beam k at ``2πk / n_beams`` counter-clockwise from +x
        (x = increasing column, y = up = decreasing row), see :func:`scan_angles`.
    max_range : float, optional
        Range cap in metres.
    noise_std : float, optional
        Standard deviation (metres) of Gaussian range noise, clipped to
        ``[0, max_range]``; 0 (default) gives exact ranges.
    rng : numpy.random.Generator or int or None, optional
        Source of the noise; an int seed gives reproducible noise.

    Returns
    -------
    ranges : (N, n_beams) ndarray of float64
        Metres from the cell centre to where each ray first touches a blocking cell
        (closed squares: exact grid corners block) or the map border, at most
        ``max_range``.

    Raises
    ------
    TopomapError
        A start cell is outside the map or blocking.
    ConfigError
        A setting is out of range.
    ValueError
        Arrays of the wrong shape or dtype.

    Notes
    -----
    For many cells (a whole map) use :func:`iter_scan_blocks`, which never holds all
    scans at once.
    """
    blocking, rows, cols, resolution, n_beams, max_range, noise_std = _validate(
        blocking, rows, cols, resolution, n_beams, max_range, noise_std)
    gen = _make_rng(rng) if noise_std > 0.0 else None
    n = rows.shape[0]
    out = np.empty((n, n_beams), dtype=np.float64)
    if n == 0:
        return out
    prep = _Prepared(blocking, resolution, n_beams, max_range)
    block = 16384
    for start in range(0, n, block):
        stop = min(start + block, n)
        prep.cast(rows[start:stop], cols[start:stop], out[start:stop])
    if gen is not None:
        # normal() draws concatenate, so any block size gives iter_scan_blocks' numbers
        for start in range(0, n, block):
            stop = min(start + block, n)
            _add_noise(out[start:stop], noise_std, max_range, gen)
    return out
