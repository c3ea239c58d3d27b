"""Geometric door detection: narrow openings between two spaces that the classifier missed.

A *door line* is a straight run of free cells, in one of a few directions, whose two ends
stop at blocking cells ``w`` apart with ``min_width_m <= w <= max_width_m`` (the clear
width of a real door), and which opens on both sides: walking perpendicular to the line, on
each side, within ``max_depth_m`` (the thickness of a wall with its door frame), the free run
in the line's direction becomes at least ``open_margin_m`` wider than the door; and beyond
both ends the blocking goes on along the line for at least ``min_jamb_m`` (the ends are a
wall's jambs, not two chairs of a furnished room). That is the shape of a gap in a wall: two
jambs roughly opposite each other, space beyond. A corridor is
not a door line lengthwise (its cross-section stays narrow along its axis) and not beside a
side door (only one side opens). The free cells of the accepted lines, thickened to a band
of ``band_m`` across the wall, are the door cells; a band is kept only when it touches at
least two distinct spaces of at least ``min_side_area_m2`` each (an alcove is not cut off).
With ``robot_radius_m`` the spaces are where the robot's disc can go, so a gap narrower than
the robot (between a wall's end and a round object beside it, say) does not make the two
sides of a door one space, at any angle of the map.

Lines run in a fixed set of directions (``n_directions`` 2 or 4, digital lines) or, by
default (0), in each cell's own direction along the nearest wall, so that a door in a wall
at any angle is found (see the section "any direction" below).

The kernels take only arrays and scalars; :func:`detect_doors` validates and converts.
Cost: O(cells · directions · (max_width + open_margin) / resolution). This is topomap's
addition to the paper (whose doorways come from the classifier only).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from topomap._cells import neighbour8
from topomap._jit import njit, prange, run_chunks
from topomap.errors import ConfigError, MapError

# Unit steps (d_row, d_col) of the line directions; row 0 is the top of the map, so 45°
# (counter-clockwise from +x) is one row up and one column right.
_DIRECTIONS = {
    2: np.array([[0, 1], [1, 0]], dtype=np.int64),
    4: np.array([[0, 1], [-1, 1], [1, 0], [1, 1]], dtype=np.int64),
}


@njit(cache=True)
def _run(blocking, r, c, dr, dc, cap):
    """Number of free cells from (r, c) (excluded) along (dr, dc) before a blocking cell or
    the map border, at most ``cap``."""
    h, w = blocking.shape
    n = 0
    rr, cc = np.int64(r) + dr, np.int64(c) + dc
    while n < cap and 0 <= rr < h and 0 <= cc < w and not blocking[rr, cc]:
        n += 1
        rr += dr
        cc += dc
    return n


@njit(cache=True)
def _jamb(blocking, r, c, dr, dc, need):
    """True when the ``need`` cells from (r, c) (included) along (dr, dc) are all blocking
    (off the map counts as blocking): the wall goes on beyond the opening."""
    h, w = blocking.shape
    rr, cc = np.int64(r), np.int64(c)
    for _ in range(need):
        if 0 <= rr < h and 0 <= cc < w and not blocking[rr, cc]:
            return False
        rr += dr
        cc += dc
    return True


@njit(cache=True)
def _widths(blocking, steps, cap):
    """Free run through each free cell along each direction, in steps (the cell itself
    counts 1), capped at ``cap``; 0 on blocking cells. Shape (n_dirs, H, W) int32.

    O(cells) per direction: a forward pass counts the free cells of the run up to each
    cell, a backward pass carries the run's total back to its start.
    """
    h, w = blocking.shape
    nd = steps.shape[0]
    out = np.zeros((nd, h, w), dtype=np.int32)
    for k in range(nd):
        dr, dc = steps[k, 0], steps[k, 1]
        o = out[k]
        # forward: o = free cells of the run ending here; rows in the order that visits
        # (r - dr, c - dc) before (r, c)
        for i in range(h):
            r = i if dr >= 0 else h - 1 - i
            for j in range(w):
                c = j if dc >= 0 else w - 1 - j
                if blocking[r, c]:
                    continue
                pr, pc = r - dr, c - dc
                prev = o[pr, pc] if 0 <= pr < h and 0 <= pc < w else 0
                o[r, c] = prev + 1
        # backward: the run's end holds its length; hand it down the run
        for i in range(h):
            r = h - 1 - i if dr >= 0 else i
            for j in range(w):
                c = w - 1 - j if dc >= 0 else j
                if blocking[r, c]:
                    continue
                nr, nc = r + dr, c + dc
                if 0 <= nr < h and 0 <= nc < w and not blocking[nr, nc]:
                    o[r, c] = o[nr, nc]
        for r in range(h):
            for c in range(w):
                if o[r, c] > cap:
                    o[r, c] = cap
    return out


@njit(cache=True)
def _opens(blocking, widths, k, r, c, pr, pc, depth, need):
    """True when walking from (r, c) along (pr, pc), within ``depth`` steps and on free
    cells only, some cell's run in direction ``k`` is at least ``need`` steps."""
    h, w = blocking.shape
    rr, cc = np.int64(r), np.int64(c)  # prange indices may be unsigned: uint64 + int64 is float
    for _ in range(depth):
        rr += pr
        cc += pc
        if not (0 <= rr < h and 0 <= cc < w) or blocking[rr, cc]:
            return False
        if widths[k, rr, cc] >= need:
            return True
    return False


@njit(cache=True, parallel=True)
def _door_lines(blocking, widths, steps, step_len, w_min, w_max, margin, depth, jamb, band):
    """Cells on door lines, thickened by ``band`` steps on each side across the line.

    ``step_len[k]`` is the length of one step of direction k in cells (1 or √2);
    ``w_min``, ``w_max``, ``margin``, ``jamb`` in cells; ``depth`` and ``band`` in steps. A free
    cell is on a door line of direction k when its run ``widths[k]`` times ``step_len[k]``
    lies in [w_min, w_max], the blocking goes on for ``jamb`` cells beyond both ends of
    the run (walls, not a chair), and, on both sides along the perpendicular direction, the run
    grows by at least ``margin`` within ``depth`` steps (:func:`_opens`).
    """
    h, w = blocking.shape
    nd = steps.shape[0]
    line = np.zeros((h, w), dtype=np.bool_)
    line_dir = np.full((h, w), -1, dtype=np.int8)
    for r in prange(h):
        for c in range(w):
            if blocking[r, c]:
                continue
            for k in range(nd):
                n = widths[k, r, c]
                width = n * step_len[k]
                if width < w_min or width > w_max:
                    continue
                need = int(np.ceil((width + margin) / step_len[k]))
                dr, dc = steps[k, 0], steps[k, 1]
                pr, pc = dc, -dr  # perpendicular step
                if jamb > 0:
                    nj = int(np.ceil(jamb / step_len[k]))
                    a = _run(blocking, r, c, dr, dc, n)
                    b = _run(blocking, r, c, -dr, -dc, n)
                    if not (_jamb(blocking, r + (a + 1) * dr, c + (a + 1) * dc, dr, dc, nj) and
                            _jamb(blocking, r - (b + 1) * dr, c - (b + 1) * dc, -dr, -dc, nj)):
                        continue
                if _opens(blocking, widths, k, r, c, pr, pc, depth, need) and \
                        _opens(blocking, widths, k, r, c, -pr, -pc, depth, need):
                    line[r, c] = True
                    line_dir[r, c] = k
                    break
    if band == 0:
        return line
    out = line.copy()
    # Thicken across the line: free cells within ``band`` perpendicular steps of a line
    # cell (along its own direction's perpendicular, over free cells) join the band. Several
    # threads may set the same cell True; the result does not depend on the order.
    for r in prange(h):
        for c in range(w):
            k = line_dir[r, c]
            if k < 0:
                continue
            pr, pc = steps[k, 1], -steps[k, 0]
            for sgn in (1, -1):
                rr, cc = np.int64(r), np.int64(c)
                for _ in range(band):
                    rr += sgn * pr
                    cc += sgn * pc
                    if not (0 <= rr < h and 0 <= cc < w) or blocking[rr, cc]:
                        break
                    out[rr, cc] = True
    return out


# --------------------------------------------------------------------------- any direction
#
# With ``n_directions = 0`` every free cell tries lines of its own. In a door opening the
# nearest blocking cell (exact Euclidean feature transform) lies on a jamb, so the line
# through the cell towards it, and the line along the wall at that jamb cell (principal
# axis of the blocking cells around it, ``WALL_WINDOW_M``), run along the wall at whatever
# angle the wall has; the first catches openings whose jamb ends face each other, the
# second the cells beside the middle of an opening, where the nearest cell is a jamb's
# corner. The runs along a line are measured with exact ray traversal instead of digital
# steps. Everything else (width, jambs, opening on both sides, band) is the test of the
# fixed directions in the line's own direction; the jamb test allows one cell of slack
# across the line, as a wall drawn at an angle zigzags about it. An accepted line paints its
# whole chord from jamb to jamb (exact traversal), not only the cells that passed: near a
# slanted jamb's tip the cells' own lines point elsewhere, and the gap they left would keep the
# two spaces one, so that the area test dropped the door. Only cells within half
# the widest door (plus a cell) of a wall are tried. Cost: O(cells) for the transforms and
# the wall axes, then a few rays of at most ``max_width_m + open_margin_m`` per candidate.

_BIG = np.int64(1) << 40
#: Half-size (m) of the box whose blocking cells give the wall's direction at a jamb: small
#: enough to leave out the opposite jamb of the narrowest door (0.6 m).
WALL_WINDOW_M = 0.3


@njit(cache=True, inner=True)
def _edt_1d(f, n, v, z, best_d, best_q):  # pragma: no cover - compiled
    """Lower envelope of parabolas (Felzenszwalb & Huttenlocher 2012) of ``f[0..n)``:
    ``best_d[q] = min_p (q - p)^2 + f[p]`` and its first minimiser ``best_q[q]``."""
    k = 0
    v[0] = 0
    z[0] = -1e300
    z[1] = 1e300
    for q in range(1, n):
        if f[q] >= _BIG:
            continue
        if f[v[0]] >= _BIG:
            v[0] = q
            continue
        while True:
            p = v[k]
            s = ((f[q] + q * q) - (f[p] + p * p)) / (2.0 * q - 2.0 * p)
            if s <= z[k]:
                if k == 0:
                    v[0] = q
                    break
                k -= 1
            else:
                k += 1
                v[k] = q
                z[k] = s
                z[k + 1] = 1e300
                break
    if f[v[0]] >= _BIG:
        for q in range(n):
            best_d[q] = _BIG
            best_q[q] = -1
        return
    k = 0
    for q in range(n):
        while z[k + 1] < q:
            k += 1
        p = v[k]
        best_d[q] = (q - p) * (q - p) + f[p]
        best_q[q] = p


def _nearest_blocking(blocking):
    """Row and column of a nearest blocking cell (Euclidean, cell centres) for every cell;
    -1 when the map has no blocking cell. Blocking cells are their own nearest."""
    h, w = blocking.shape
    near_r = np.full((h, w), -1, dtype=np.int32)
    near_c = np.full((h, w), -1, dtype=np.int32)
    _nearest_blocking_into(blocking, np.empty((h, w), np.int64), np.empty((h, w), np.int64), near_r, near_c,
                           np.empty((5, w + 1), np.int64), np.empty(w + 1, np.float64))
    return near_r, near_c


@njit(cache=True, nogil=True)  # serial, once per map (topomap/_jit.py); nogil: runs beside the stages
def _nearest_blocking_into(blocking, col_d, col_r, near_r, near_c, iwork, z):  # pragma: no cover - compiled
    """:func:`_nearest_blocking` into ``near_r, near_c`` ((H, W) int32, -1 on entry).
    ``col_d`` (squared vertical distance) and ``col_r`` (row of that blocking cell), (H, W)
    int64, ``iwork`` ((5, W + 1) int64) and ``z`` ((W + 1,) float64): scratch, allocated by
    the caller (an ``np.empty`` in a kernel is one more function for numba to compile)."""
    h, w = blocking.shape
    f = iwork[0]
    v = iwork[1]
    bd = iwork[2]
    bq = iwork[3]
    for c in range(w):
        last = -1
        for r in range(h):
            if blocking[r, c]:
                last = r
            col_r[r, c] = last
        nxt = -1
        for r in range(h - 1, -1, -1):
            if blocking[r, c]:
                nxt = r
            a = col_r[r, c]
            if a < 0 or (nxt >= 0 and nxt - r < r - a):
                a = nxt
            col_r[r, c] = a
            col_d[r, c] = _BIG if a < 0 else (r - a) * (r - a)
    for r in range(h):
        for c in range(w):
            f[c] = col_d[r, c]
        _edt_1d(f, w, v, z, bd, bq)
        for c in range(w):
            q = bq[c]
            if q >= 0:
                near_r[r, c] = col_r[r, q]
                near_c[r, c] = q


@njit(cache=True, inner=True)
def _ray(blocking, y, x, dy, dx, cap, out=None):  # pragma: no cover - compiled
    """Exact traversal from the point (y, x) (row, col coordinates, cell (r, c) spans
    [r, r + 1) x [c, c + 1)) along the unit vector (dy, dx): the distance to where the ray
    first enters a blocking cell or leaves the map, at most ``cap``, and that cell (off the
    map: a cell outside). With ``out`` (bool, the map's shape), every cell the ray passes
    through before that is set True. Ties at a cell corner step along the rows first."""
    h, w = blocking.shape
    r = np.int64(np.floor(y))
    c = np.int64(np.floor(x))
    sr = 1 if dy > 0 else -1
    sc = 1 if dx > 0 else -1
    inf = 1e300
    # Next row / column boundary; crossing times are computed from them afresh each step
    # (not accumulated), so the tests' reference gets bit-identical times.
    br = r + 1 if dy > 0 else r
    bc = c + 1 if dx > 0 else c
    while True:
        t_r = (br - y) / dy if dy != 0 else inf
        t_c = (bc - x) / dx if dx != 0 else inf
        if t_r <= t_c:
            t = t_r
            r += sr
            br += sr
        else:
            t = t_c
            c += sc
            bc += sc
        if t >= cap:
            return cap, r, c
        if not (0 <= r < h and 0 <= c < w) or blocking[r, c]:
            return t, r, c
        if out is not None:
            out[r, c] = True


@njit(cache=True, inner=True)
def _blocked_run(blocking, y, x, dy, dx, need):  # pragma: no cover - compiled
    """True when the wall goes on beyond an opening: from the point (y, x) where the ray
    along (dy, dx) enters a blocking cell, at every whole cell step up to ``need`` along
    the ray, the cell there or one of the two cells one step to either side across the
    ray blocks (off the map blocks). The sideways cell of slack lets a wall drawn at any
    angle, whose cells zigzag about the line, count as going on."""
    h, w = blocking.shape
    n = int(np.ceil(need))
    for i in range(n):
        t = i + 0.5
        hit = False
        for side in (0.0, 1.0, -1.0):
            yy = y + t * dy + side * dx
            xx = x + t * dx - side * dy
            rr = np.int64(np.floor(yy))
            cc = np.int64(np.floor(xx))
            if not (0 <= rr < h and 0 <= cc < w) or blocking[rr, cc]:
                hit = True
                break
        if not hit:
            return False
    return True


@njit(cache=True, inner=True)
def _chord(blocking, y, x, dy, dx, cap):  # pragma: no cover - compiled
    """Free length through the point (y, x) along ±(dy, dx), each way capped at ``cap``."""
    a, _r, _c = _ray(blocking, y, x, dy, dx, cap)
    b, _r, _c = _ray(blocking, y, x, -dy, -dx, cap)
    return a + b


@njit(cache=True, nogil=True)  # serial, once per map (topomap/_jit.py); nogil: runs beside the stages
def _wall_axes(blocking, half, ay, ax):  # pragma: no cover - compiled
    """Unit vector (row, col) along the wall at every blocking cell that has a free
    8-neighbour, into ``ay, ax`` ((H, W) float64 zeros, allocated by the caller): the
    principal axis of the blocking cells in the (2 half + 1)² box around it (0, 0 elsewhere,
    and where the box is round: no axis)."""
    h, w = blocking.shape
    for r in range(h):
        for c in range(w):
            if not blocking[r, c]:
                continue
            edge = False
            for k in range(8):
                rr, cc, inside = neighbour8(r, c, k, h, w)
                if inside and not blocking[rr, cc]:
                    edge = True
            if not edge:
                continue
            n = 0.0
            sy = 0.0
            sx = 0.0
            syy = 0.0
            sxx = 0.0
            sxy = 0.0
            for rr in range(max(0, r - half), min(h, r + half + 1)):
                for cc in range(max(0, c - half), min(w, c + half + 1)):
                    if blocking[rr, cc]:
                        y = float(rr - r)
                        x = float(cc - c)
                        n += 1.0
                        sy += y
                        sx += x
                        syy += y * y
                        sxx += x * x
                        sxy += x * y
            cyy = syy - sy * sy / n
            cxx = sxx - sx * sx / n
            cxy = sxy - sx * sy / n
            if cxy == 0.0 and cxx == cyy:
                continue
            th = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)
            ay[r, c] = np.sin(th)
            ax[r, c] = np.cos(th)


@njit(cache=True, inner=True)
def _line_test(blocking, y0, x0, vy, vx, w_min, w_max, margin, depth, jamb, cap):  # pragma: no cover
    """The door-line test of the cell centred at (y0, x0) along the unit vector (vy, vx)."""
    h, w = blocking.shape
    eps = 1e-9
    a, _r1, _c1 = _ray(blocking, y0, x0, vy, vx, cap)
    b, _r2, _c2 = _ray(blocking, y0, x0, -vy, -vx, cap)
    width = a + b
    if width < w_min or width > w_max:
        return False
    if jamb > 0:
        if not (_blocked_run(blocking, y0 + (a + eps) * vy, x0 + (a + eps) * vx, vy, vx, jamb) and
                _blocked_run(blocking, y0 - (b + eps) * vy, x0 - (b + eps) * vx, -vy, -vx, jamb)):
            return False
    need = width + margin
    py, px = vx, -vy  # across the line
    for sgn in (1.0, -1.0):
        found = False
        for i in range(1, depth + 1):
            rr = np.int64(np.floor(y0 + sgn * i * py))
            cc = np.int64(np.floor(x0 + sgn * i * px))
            if not (0 <= rr < h and 0 <= cc < w) or blocking[rr, cc]:
                break
            if _chord(blocking, rr + 0.5, cc + 0.5, vy, vx, cap) >= need:
                found = True
                break
        if not found:
            return False
    return True


@njit(cache=True, nogil=True)
def _door_lines_any(blocking, near_r, near_c, wall_y, wall_x, w_min, w_max, margin, depth, jamb,
                    line, uy, ux, r_lo, r_hi):  # pragma: no cover - compiled
    """Door-line cells of rows ``r_lo .. r_hi - 1`` into ``line`` (and the unit vector across
    the accepted line into ``uy, ux``), each tried along two lines of its own (see the section
    comment): towards its nearest blocking cell, then along the wall at that cell
    (``wall_y, wall_x``). All lengths in cells: ``w_min``, ``w_max``, ``margin``, ``jamb``;
    ``depth`` is a number of one-cell steps across the line. Serial, without the GIL:
    :func:`door_lines` hands chunks of rows to threads, then :func:`_door_band`."""
    h, w = blocking.shape
    cap = w_max + margin + 1.0
    for r in range(r_lo, r_hi):
        for c in range(w):
            if blocking[r, c] or near_r[r, c] < 0:
                continue
            qr, qc = near_r[r, c], near_c[r, c]
            vy = float(qr - r)
            vx = float(qc - c)
            n = np.sqrt(vy * vy + vx * vx)
            # In an opening the nearest wall cell is a jamb, at most half the width away.
            if n > 0.5 * w_max + 1.0:
                continue
            vy /= n
            vx /= n
            y0, x0 = r + 0.5, c + 0.5
            for k in range(2):
                if k == 1:
                    ty, tx = wall_y[qr, qc], wall_x[qr, qc]
                    if (ty == 0.0 and tx == 0.0) or abs(ty * vy + tx * vx) > 0.9999:
                        break
                    vy, vx = ty, tx
                if _line_test(blocking, y0, x0, vy, vx, w_min, w_max, margin, depth, jamb, cap):
                    line[r, c] = True
                    uy[r, c] = vx
                    ux[r, c] = -vy
                    break


@njit(cache=True, nogil=True)
def _door_band(blocking, line, uy, ux, band, cap, out, r_lo, r_hi):  # pragma: no cover - compiled
    """The door lines of rows ``r_lo .. r_hi - 1`` into ``out`` (a copy of ``line``): each
    line's whole chord from jamb to jamb (at most ``cap`` each way), thickened by ``band``
    one-cell steps on both sides across the line; threads may set the same cell True, the
    result does not depend on the order."""
    h, w = blocking.shape
    for r in range(r_lo, r_hi):
        for c in range(w):
            if not line[r, c]:
                continue
            # The whole chord from jamb to jamb belongs to the door, also the cells near a
            # jamb's tip whose own lines point elsewhere: otherwise a slanted opening keeps a
            # gap beside a jamb through which the two spaces stay one.
            for sgn in (1.0, -1.0):
                _ray(blocking, r + 0.5, c + 0.5, -sgn * ux[r, c], sgn * uy[r, c], cap, out)
            for sgn in (1.0, -1.0):
                for i in range(1, band + 1):
                    rr = np.int64(np.floor(r + 0.5 + sgn * i * uy[r, c]))
                    cc = np.int64(np.floor(c + 0.5 + sgn * i * ux[r, c]))
                    if not (0 <= rr < h and 0 <= cc < w) or blocking[rr, cc]:
                        break
                    out[rr, cc] = True


def wall_axes(blocking, *, resolution) -> tuple[np.ndarray, np.ndarray]:
    """Direction along the wall (unit row, col components, ``(H, W) float64``) at every
    blocking cell next to a free cell, from the blocking cells within ``WALL_WINDOW_M``."""
    blk = _check_blocking(blocking)
    half = max(1, int(round(WALL_WINDOW_M / float(resolution))))
    ay = np.zeros(blk.shape, dtype=np.float64)
    ax = np.zeros(blk.shape, dtype=np.float64)
    _wall_axes(blk, half, ay, ax)
    return ay, ax


def nearest_blocking(blocking) -> tuple[np.ndarray, np.ndarray]:
    """Row and column ``(H, W) int32`` of a nearest blocking cell of every cell (Euclidean
    distance between cell centres; -1 when nothing blocks). Blocking cells are their own."""
    blk = _check_blocking(blocking)
    if not blk.size:
        return np.zeros(blk.shape, np.int32), np.zeros(blk.shape, np.int32)
    return _nearest_blocking(blk)


def door_lines(blocking, *, resolution, min_width_m=0.6, max_width_m=1.4, max_depth_m=0.5,
               open_margin_m=0.5, min_jamb_m=0.5, band_m=0.15, n_directions=0) -> np.ndarray:
    """Cells of door lines (no area test): the geometric part of :func:`detect_doors`.

    Parameters and Raises as :func:`detect_doors` (without ``labels`` and the area test).

    Returns
    -------
    (H, W) ndarray of bool
        True on free cells of an accepted door line or its band.
    """
    blk = _check_blocking(blocking)
    _check_settings(resolution, min_width_m, max_width_m, max_depth_m, open_margin_m, min_jamb_m,
                    band_m, 0.0, n_directions)
    res = float(resolution)
    w_min, w_max, margin = min_width_m / res, max_width_m / res, open_margin_m / res
    depth = max(1, int(round(max_depth_m / res)))
    band = max(0, int(round(band_m / res)))
    if not blk.size or blk.all():
        return np.zeros(blk.shape, dtype=bool)
    if int(n_directions) == 0:
        near_r, near_c = _nearest_blocking(blk)
        wy, wx = wall_axes(blk, resolution=res)
        h, w = blk.shape
        line = np.zeros((h, w), dtype=np.bool_)
        uy = np.zeros((h, w), dtype=np.float64)
        ux = np.zeros((h, w), dtype=np.float64)
        jamb = float(min_jamb_m / res)
        run_chunks(lambda lo, hi: _door_lines_any(blk, near_r, near_c, wy, wx, float(w_min), float(w_max),
                                                  float(margin), depth, jamb, line, uy, ux, lo, hi), h, 32)
        out = line.copy()
        cap = float(w_max + margin + 1.0)
        run_chunks(lambda lo, hi: _door_band(blk, line, uy, ux, band, cap, out, lo, hi), h, 32)
        return out
    steps = _DIRECTIONS[int(n_directions)]
    step_len = np.sqrt((steps ** 2).sum(axis=1)).astype(np.float64)
    cap = int(np.ceil((w_max + margin) / step_len.min())) + 1
    widths = _widths(blk, steps, cap)
    return _door_lines(blk, widths, steps, step_len, w_min, w_max, margin, depth, min_jamb_m / res, band)


class DoorGeometry(NamedTuple):
    """What :func:`detect_doors` and :func:`one_sided_doorways` need from the blocking cells
    alone (:func:`door_geometry`), so that a build computes it once, and may compute it while
    it classifies the map."""

    #: ``(H, W) bool``: :func:`door_lines`.
    lines: np.ndarray
    #: ``(H, W) bool``: where the robot's disc fits (the area test's disc centres), or None
    #: for ``robot_radius_m`` 0.
    fits: np.ndarray | None


def door_geometry(blocking, *, resolution, min_width_m=0.6, max_width_m=1.4, max_depth_m=0.5,
                  open_margin_m=0.5, min_jamb_m=0.5, band_m=0.15, n_directions=0,
                  robot_radius_m=0.0) -> DoorGeometry:
    """The door lines and the disc centres of ``blocking``: the part of :func:`detect_doors`
    that does not depend on the labels. Parameters and Raises as there."""
    blk = _check_blocking(blocking)
    _check_radius(robot_radius_m)
    lines = door_lines(blk, resolution=resolution, min_width_m=min_width_m, max_width_m=max_width_m,
                       max_depth_m=max_depth_m, open_margin_m=open_margin_m, min_jamb_m=min_jamb_m,
                       band_m=band_m, n_directions=n_directions)
    return DoorGeometry(lines, _disc_centres(blk, robot_radius_m, resolution))


def _check_geometry(geometry, shape) -> DoorGeometry:
    if geometry.lines.shape != shape or (geometry.fits is not None and geometry.fits.shape != shape):
        raise MapError(f"door geometry {geometry.lines.shape} and blocking {shape} must have the same shape")
    return geometry


def detect_doors(blocking, labels=None, *, resolution, door_label=None, min_width_m=0.6,
                 max_width_m=1.4, max_depth_m=0.5, open_margin_m=0.5, min_jamb_m=0.5, band_m=0.15,
                 min_side_area_m2=4.0, n_directions=0, robot_radius_m=0.0,
                 geometry: DoorGeometry | None = None) -> np.ndarray:
    """Door cells between two spaces, found from the map's geometry alone.

    Parameters
    ----------
    blocking : (H, W) array_like of bool
        Occupied or unknown cells (walls); off the map counts as blocking. Not modified.
    labels : (H, W) array_like of int, optional
        Current class labels (-1 off free cells). Cells labelled ``door_label`` do not
        belong to any space in the area test (they are doors already).
    resolution : float
        Cell size in metres.
    door_label : int, optional
        Class index of the doorway class in ``labels``.
    min_width_m, max_width_m : float
        Clear width of a door opening (m): the free run between the two jambs.
    max_depth_m : float
        Walking across the line, each side must open within this distance (m): the wall's
        thickness with its door frame (at least one cell on coarse maps).
    open_margin_m : float
        "Opens" means the free run along the line grows by at least this much (m).
    min_jamb_m : float
        Beyond each end of the line, the blocking must go on along the line for at least
        this long (m): the opening is in a wall, not between two chairs (0: no test).
    band_m : float
        Accepted lines are thickened by this much (m) on both sides across the line, so
        that a door in a thin wall makes a doorway region of useful area.
    min_side_area_m2 : float
        A band is kept only when it touches at least two distinct spaces (8-connected free
        cells that are neither door cells nor labelled doorway) of at least this area (m²).
    n_directions : {0, 2, 4}
        Line directions: 0 (default) lets every cell try lines of its own, towards its
        nearest blocking cell and along the wall there, so doors are found in walls at
        any angle; 2 tries 0° and 90° only, 4 also 45° and 135° (digital lines).
    robot_radius_m : float
        The spaces of the area test are where a disc of this radius (m) can go: their
        *centres* are the cells every blocking cell is at least ``robot_radius_m +
        resolution / 2`` from (Euclidean, between cell centres; the definition of
        :mod:`topomap.hygiene`), 8-connected and off door cells, and every other free cell
        belongs to the space whose centres reach it first (breadth first through free
        cells). A gap narrower than the disc, say between a wall's end and a round object
        beside it, therefore does not join the two sides of a door, at any angle. 0: the
        spaces are the 8-connected free cells.
    geometry : DoorGeometry, optional
        :func:`door_geometry` of ``blocking`` with the same settings, computed beforehand;
        None: computed here.

    Returns
    -------
    (H, W) ndarray of bool
        True on the door cells to paint as doorway (free cells only).

    Raises
    ------
    MapError
        ``blocking`` is not 2-D, or ``labels`` has another shape.
    ConfigError
        A setting is out of range.
    """
    from topomap.regions import label_mask

    blk = _check_blocking(blocking)
    _check_settings(resolution, min_width_m, max_width_m, max_depth_m, open_margin_m, min_jamb_m,
                    band_m, min_side_area_m2, n_directions)
    _check_radius(robot_radius_m)
    if labels is not None:
        lab = np.asarray(labels)
        if lab.shape != blk.shape:
            raise MapError(f"labels {lab.shape} and blocking {blk.shape} must have the same shape")
    if geometry is None:
        geometry = door_geometry(blk, resolution=resolution, min_width_m=min_width_m, max_width_m=max_width_m,
                                 max_depth_m=max_depth_m, open_margin_m=open_margin_m, min_jamb_m=min_jamb_m,
                                 band_m=band_m, n_directions=n_directions, robot_radius_m=robot_radius_m)
        door = geometry.lines
    else:
        door = _check_geometry(geometry, blk.shape).lines.copy()  # (the caller's stays as it was)
    if not door.any():
        return door
    old_door = np.zeros_like(door)
    if labels is not None and door_label is not None:
        old_door = lab == int(door_label)
    min_cells = float(min_side_area_m2) / float(resolution) ** 2
    # Where the disc fits does not depend on the bands (they are free): once.
    fits = geometry.fits
    # Dropping a band merges the spaces it separated, which can change the verdict on
    # others: repeat until no band is dropped.
    for _ in range(100):
        space = _area_spaces(~blk & ~door & ~old_door, fits)
        big = np.bincount(space.ravel()) >= min_cells
        big[0] = False
        bands, nb = label_mask(door)
        keep = np.zeros(nb + 1, dtype=np.bool_)
        _bands_to_keep(bands, space, big, np.zeros(nb + 1, dtype=np.int64), keep)
        if keep[1:].all():
            break
        door = keep[bands] & door
        if not door.any():
            break
    return door


def _check_radius(robot_radius_m) -> None:
    if not (np.isfinite(robot_radius_m) and robot_radius_m >= 0):
        raise ConfigError(f"map.robot_radius_m must be a number >= 0, found {robot_radius_m}")


def _disc_centres(blk, robot_radius_m, resolution):
    """``(H, W) bool``: where the centre of the robot's disc of ``robot_radius_m`` fits among
    the ``blk`` cells (:func:`topomap.hygiene.disc_fits`), or None for 0 (no disc: the area
    test's spaces are the 8-connected cells)."""
    if robot_radius_m == 0:
        return None
    from topomap.hygiene import disc_fits

    return disc_fits(blk, float(robot_radius_m) / float(resolution))


def _area_spaces(open_, fits) -> np.ndarray:
    """The spaces of the area test (see ``robot_radius_m`` in :func:`detect_doors`): ids of the
    ``open_`` cells (0 elsewhere). With ``fits`` (:func:`_disc_centres`) the 8-connected
    components of the disc centres among them, grown breadth first through ``open_`` (0 on
    cells no centre reaches); without, the 8-connected components of ``open_``."""
    from topomap.hygiene import grow_labels, label8
    from topomap.regions import label_mask

    if fits is None:
        return label_mask(open_)[0]

    ids, _n = label8(fits & open_)
    return grow_labels(ids, open_)


@njit(cache=True)
def _bands_to_keep(bands, space, big, first, keep):
    """Bands (ids 1..nb) that 8-touch at least two distinct big spaces: ``keep`` ((nb + 1,)
    bool zeros; ``first``, (nb + 1,) int64 zeros: a big space touched, 0 = none yet; both
    allocated by the caller)."""
    h, w = bands.shape
    for r in range(h):
        for c in range(w):
            b = bands[r, c]
            if b == 0 or keep[b]:
                continue
            for k in range(8):
                rr, cc, inside = neighbour8(r, c, k, h, w)
                if inside:
                    s = space[rr, cc]
                    if s > 0 and big[s]:
                        if first[b] == 0:
                            first[b] = s
                        elif first[b] != s:
                            keep[b] = True
    keep[0] = True


def _check_blocking(blocking) -> np.ndarray:
    blk = np.asarray(blocking)
    if blk.ndim != 2:
        raise MapError(f"blocking must be a 2-D grid, found shape {blk.shape}")
    return np.ascontiguousarray(blk, dtype=bool)


def _check_settings(resolution, min_width_m, max_width_m, max_depth_m, open_margin_m, min_jamb_m,
                    band_m, min_side_area_m2, n_directions) -> None:
    if not (np.isfinite(resolution) and resolution > 0):
        raise ConfigError(f"resolution must be a positive number of metres, found {resolution}")
    for key, val in (("min_width_m", min_width_m), ("max_width_m", max_width_m),
                     ("max_depth_m", max_depth_m), ("open_margin_m", open_margin_m),
                     ("min_jamb_m", min_jamb_m),
                     ("band_m", band_m), ("min_side_area_m2", min_side_area_m2)):
        if not (np.isfinite(val) and val >= 0):
            raise ConfigError(f"doors.{key} must be a number >= 0, found {val}")
    if max_width_m < min_width_m:
        raise ConfigError(f"doors.max_width_m ({max_width_m}) must be >= doors.min_width_m ({min_width_m})")
    if n_directions not in (0, *_DIRECTIONS):
        raise ConfigError(f"doors.n_directions must be one of {[0, *sorted(_DIRECTIONS)]}, found {n_directions}")


def one_sided_doorways(blocking, labels, *, door_label: int, resolution: float,
                       robot_radius_m: float = 0.0, geometry: DoorGeometry | None = None) -> np.ndarray:
    """``(H, W) bool``: the cells of the doorway regions (8-connected ``door_label`` cells of
    ``labels``) that join nothing: every free cell beside them that is no doorway belongs to
    one and the same space, so the robot gets from one side to the other without them, and
    has one and the same class. A door is a passage between two spaces; such a region is a
    patch of the classifier's doorway votes in a gap beside furniture (between a cabinet's end
    and a wall) that cuts one room in two pieces, with its floor joined around the cabinet
    (through a corridor-labelled strip, say). A doorway between pieces of two classes stays:
    where the classifier's doorway patch leaves part of a real door's opening to the room and
    the corridor on either side, the robot gets round it too.

    The spaces are those of :func:`detect_doors`' area test on the free cells that are no
    doorway: with ``robot_radius_m`` > 0 where the robot's disc goes (a crack narrower than it
    joins nothing), otherwise the 8-connected cells. Free cells that no disc centre reaches are
    each their own space, so a doorway into a closet the disc does not fit in stays.

    Parameters
    ----------
    blocking : (H, W) array_like of bool
        Occupied or unknown cells.
    labels : (H, W) array_like of int
        Class labels, -1 off free cells.
    door_label : int
        The doorway class.
    resolution : float
        Cell size in metres.
    robot_radius_m : float
        The robot's radius (m); 0: 8-connected spaces.
    geometry : DoorGeometry, optional
        :func:`door_geometry` of ``blocking`` with this ``robot_radius_m`` (only its disc
        centres are used), computed beforehand; None: computed here.
    """
    from topomap.regions import label_mask

    blk = _check_blocking(blocking)
    lab = np.asarray(labels)
    if lab.shape != blk.shape:
        raise MapError(f"labels {lab.shape} and blocking {blk.shape} must have the same shape")
    if not (np.isfinite(resolution) and resolution > 0):
        raise ConfigError(f"resolution must be a positive number of metres, found {resolution}")
    _check_radius(robot_radius_m)
    is_door = lab == int(door_label)
    if not is_door.any():
        return is_door
    open_ = ~blk & (lab >= 0) & ~is_door
    if geometry is None:
        fits = _disc_centres(blk, robot_radius_m, resolution)
    else:
        fits = _check_geometry(geometry, blk.shape).fits
    space = _area_spaces(open_, fits)
    # Free cells no centre reaches: a space of their own per 8-connected piece.
    rest, n_rest = label_mask(open_ & (space == 0))
    if n_rest:
        space = np.where(rest > 0, rest + int(space.max()), space).astype(np.int32)
    doors, nd = label_mask(is_door)
    first = np.zeros(nd + 1, dtype=np.int64)
    two = np.zeros(nd + 1, dtype=np.bool_)
    _bands_to_keep(doors, space, np.ones(int(space.max()) + 1, dtype=np.bool_), first, two)
    one = ~two & (first > 0)
    # ... and the free cells beside it that are no doorway have one class
    cls = lab.astype(np.int32)  # label + 1 on open_ cells, 0 elsewhere: 45 -> 6 ms on a 2050 x 2314 map
    cls += 1
    cls *= open_
    two_cls = np.zeros(nd + 1, dtype=np.bool_)
    _bands_to_keep(doors, cls, np.ones(int(cls.max()) + 1, dtype=np.bool_), np.zeros(nd + 1, np.int64), two_cls)
    return (one & ~two_cls)[doors]
