"""Slow, obviously correct reference for topomap.doors: plain loops, one cell at a time."""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

DIRS = {2: [(0, 1), (1, 0)], 4: [(0, 1), (-1, 1), (1, 0), (1, 1)]}


def _blocked(b, r, c):
    h, w = b.shape
    return not (0 <= r < h and 0 <= c < w) or bool(b[r, c])


def _free_run(b, r, c, dr, dc):
    """Free cells through (r, c) along ±(dr, dc), the cell itself included."""
    n = 1
    for s in (1, -1):
        k = 1
        while not _blocked(b, r + s * k * dr, c + s * k * dc):
            n += 1
            k += 1
    return n


def _end(b, r, c, dr, dc):
    """First blocking cell from (r, c) along (dr, dc)."""
    k = 1
    while not _blocked(b, r + k * dr, c + k * dc):
        k += 1
    return r + k * dr, c + k * dc


def naive_door_lines(b, *, resolution, min_width_m=0.6, max_width_m=1.4, max_depth_m=0.5,
                     open_margin_m=0.5, min_jamb_m=0.5, band_m=0.15, n_directions=4):
    b = np.asarray(b, dtype=bool)
    h, w = b.shape
    res = resolution
    depth = max(1, int(round(max_depth_m / res)))
    band = max(0, int(round(band_m / res)))
    line = np.zeros((h, w), dtype=bool)
    line_dir = {}
    for r in range(h):
        for c in range(w):
            if b[r, c]:
                continue
            for (dr, dc) in DIRS[n_directions]:
                step = math.hypot(dr, dc)
                width = _free_run(b, r, c, dr, dc) * step  # in cells
                if not (min_width_m / res <= width <= max_width_m / res):
                    continue
                if min_jamb_m > 0:
                    nj = math.ceil(min_jamb_m / res / step)
                    ok = True
                    for s in (1, -1):
                        er, ec = _end(b, r, c, s * dr, s * dc)
                        ok &= all(_blocked(b, er + s * i * dr, ec + s * i * dc) for i in range(nj))
                    if not ok:
                        continue
                need = math.ceil((width + open_margin_m / res) / step)  # steps
                pr, pc = dc, -dr
                opens = []
                for s in (1, -1):
                    found = False
                    for i in range(1, depth + 1):
                        rr, cc = r + s * i * pr, c + s * i * pc
                        if _blocked(b, rr, cc):
                            break
                        if _free_run(b, rr, cc, dr, dc) >= need:
                            found = True
                            break
                    opens.append(found)
                if all(opens):
                    line[r, c] = True
                    line_dir[(r, c)] = (pr, pc)
                    break
    out = line.copy()
    for (r, c), (pr, pc) in line_dir.items():
        for s in (1, -1):
            for i in range(1, band + 1):
                rr, cc = r + s * i * pr, c + s * i * pc
                if _blocked(b, rr, cc):
                    break
                out[rr, cc] = True
    return out


def naive_keep_bands(b, door, old_door, *, resolution, min_side_area_m2):
    """The area test: drop bands touching fewer than two big spaces until none is dropped."""
    b = np.asarray(b, dtype=bool)
    door = door.copy()
    eight = np.ones((3, 3), dtype=bool)
    while True:
        space, n = ndimage.label(~b & ~door & ~old_door, structure=eight)
        big = {i for i in range(1, n + 1) if (space == i).sum() * resolution ** 2 >= min_side_area_m2}
        bands, nb = ndimage.label(door, structure=eight)
        dropped = False
        for j in range(1, nb + 1):
            grown = ndimage.binary_dilation(bands == j, structure=eight)
            if len(set(np.unique(space[grown])) & big) < 2:
                door[bands == j] = False
                dropped = True
        if not dropped:
            return door
