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

The kernels take only arrays and scalars; :func:`detect_doors` validates and converts.
Cost: O(cells · directions · (max_width + open_margin) / resolution). This is topomap's
addition to the paper (whose doorways come from the classifier only).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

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


def door_lines(blocking, *, resolution, min_width_m=0.6, max_width_m=1.4, max_depth_m=0.5,
               open_margin_m=0.5, min_jamb_m=0.5, band_m=0.15, n_directions=4) -> np.ndarray:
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
    steps = _DIRECTIONS[int(n_directions)]
    step_len = np.sqrt((steps ** 2).sum(axis=1)).astype(np.float64)
    res = float(resolution)
    w_min, w_max, margin = min_width_m / res, max_width_m / res, open_margin_m / res
    cap = int(np.ceil((w_max + margin) / step_len.min())) + 1
    depth = max(1, int(round(max_depth_m / res)))
    band = max(0, int(round(band_m / res)))
    if not blk.size or blk.all():
        return np.zeros(blk.shape, dtype=bool)
    widths = _widths(blk, steps, cap)
    return _door_lines(blk, widths, steps, step_len, w_min, w_max, margin, depth, min_jamb_m / res, band)


def detect_doors(blocking, labels=None, *, resolution, door_label=None, min_width_m=0.6,
                 max_width_m=1.4, max_depth_m=0.5, open_margin_m=0.5, min_jamb_m=0.5, band_m=0.15,
                 min_side_area_m2=4.0, n_directions=4) -> np.ndarray:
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
    n_directions : {2, 4}
        Line directions: 0° and 90°, or also 45° and 135°.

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
    if labels is not None:
        lab = np.asarray(labels)
        if lab.shape != blk.shape:
            raise MapError(f"labels {lab.shape} and blocking {blk.shape} must have the same shape")
    door = door_lines(blk, resolution=resolution, min_width_m=min_width_m, max_width_m=max_width_m,
                      max_depth_m=max_depth_m, open_margin_m=open_margin_m, min_jamb_m=min_jamb_m,
                      band_m=band_m, n_directions=n_directions)
    if not door.any():
        return door
    old_door = np.zeros_like(door)
    if labels is not None and door_label is not None:
        old_door = lab == int(door_label)
    min_cells = float(min_side_area_m2) / float(resolution) ** 2
    # Dropping a band merges the spaces it separated, which can change the verdict on
    # others: repeat until no band is dropped.
    for _ in range(100):
        space, _n = label_mask(~blk & ~door & ~old_door)
        big = np.bincount(space.ravel()) >= min_cells
        big[0] = False
        bands, nb = label_mask(door)
        keep = _bands_to_keep(bands, nb, space, big)
        if keep[1:].all():
            break
        door = keep[bands] & door
        if not door.any():
            break
    return door


@njit(cache=True)
def _bands_to_keep(bands, nb, space, big):
    """Bands (ids 1..nb) that 8-touch at least two distinct big spaces."""
    h, w = bands.shape
    first = np.zeros(nb + 1, dtype=np.int64)  # a big space touched, 0 = none yet
    keep = np.zeros(nb + 1, dtype=np.bool_)
    for r in range(h):
        for c in range(w):
            b = bands[r, c]
            if b == 0 or keep[b]:
                continue
            for dr in range(-1, 2):
                for dc in range(-1, 2):
                    rr, cc = r + dr, c + dc
                    if 0 <= rr < h and 0 <= cc < w:
                        s = space[rr, cc]
                        if s > 0 and big[s]:
                            if first[b] == 0:
                                first[b] = s
                            elif first[b] != s:
                                keep[b] = True
    keep[0] = True
    return keep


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
    if n_directions not in _DIRECTIONS:
        raise ConfigError(f"doors.n_directions must be one of {sorted(_DIRECTIONS)}, found {n_directions}")
