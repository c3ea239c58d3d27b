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


# --------------------------------------------------------------------------- any direction


def naive_nearest_sq(b):
    """Squared distance from every cell centre to the nearest blocking cell centre (brute force)."""
    b = np.asarray(b, dtype=bool)
    br, bc = np.nonzero(b)
    h, w = b.shape
    out = np.full((h, w), -1, dtype=np.int64)
    if br.size == 0:
        return out
    for r in range(h):
        for c in range(w):
            out[r, c] = int(((br - r) ** 2 + (bc - c) ** 2).min())
    return out


def _crossings(y, x, dy, dx, cap):
    """Every cell-boundary crossing of the ray from (y, x) along (dy, dx) up to ``cap``, in
    order, as (t, kind) with kind 0 = row boundary, 1 = column boundary (rows first on ties)."""
    ev = []
    for kind, p, d in ((0, y, dy), (1, x, dx)):
        if d == 0:
            continue
        k = math.floor(p) + 1 if d > 0 else math.floor(p)
        while True:
            t = (k - p) / d
            ev.append((t, kind))
            if t >= cap:
                break
            k += 1 if d > 0 else -1
    ev.sort()
    return ev


def naive_ray(b, y, x, dy, dx, cap):
    """Distance to the first blocking cell (or off the map) along the ray, at most ``cap``:
    walk the sorted boundary crossings."""
    h, w = b.shape
    r, c = math.floor(y), math.floor(x)
    for t, kind in _crossings(y, x, dy, dx, cap):
        if kind == 0:
            r += 1 if dy > 0 else -1
        else:
            c += 1 if dx > 0 else -1
        if t >= cap:
            return cap
        if not (0 <= r < h and 0 <= c < w) or b[r, c]:
            return t
    return cap


def naive_wall_axes(b, half):
    """Principal axis of the blocking cells in the box around each blocking cell with a free
    8-neighbour (numpy eigenvectors; sign free)."""
    b = np.asarray(b, dtype=bool)
    h, w = b.shape
    out = np.zeros((h, w, 2))
    for r in range(h):
        for c in range(w):
            nb = b[max(0, r - 1):r + 2, max(0, c - 1):c + 2]
            if not b[r, c] or nb.all():
                continue
            rr, cc = np.nonzero(b[max(0, r - half):r + half + 1, max(0, c - half):c + half + 1])
            pts = np.stack([rr, cc], axis=1).astype(float)
            cov = np.cov(pts.T, bias=True)
            vals, vecs = np.linalg.eigh(cov)
            if np.isclose(vals[0], vals[1]):
                continue
            out[r, c] = vecs[:, 1]
    return out


def _line_ok(b, y0, x0, vy, vx, w_min, w_max, margin, depth, jamb, cap):
    eps = 1e-9
    a = naive_ray(b, y0, x0, vy, vx, cap)
    bb = naive_ray(b, y0, x0, -vy, -vx, cap)
    width = a + bb
    if not (w_min <= width <= w_max):
        return False
    if jamb > 0:
        for s, t0 in ((1.0, a), (-1.0, bb)):
            ey, ex = y0 + s * (t0 + eps) * vy, x0 + s * (t0 + eps) * vx
            for i in range(math.ceil(jamb)):
                t = i + 0.5
                if not any(_blocked(b, math.floor(ey + t * s * vy + side * s * vx),
                                    math.floor(ex + t * s * vx - side * s * vy))
                           for side in (0.0, 1.0, -1.0)):
                    return False
    py, px = vx, -vy
    for s in (1.0, -1.0):
        found = False
        for i in range(1, depth + 1):
            rr, cc = math.floor(y0 + s * i * py), math.floor(x0 + s * i * px)
            if _blocked(b, rr, cc):
                break
            chord = naive_ray(b, rr + 0.5, cc + 0.5, vy, vx, cap) + \
                naive_ray(b, rr + 0.5, cc + 0.5, -vy, -vx, cap)
            if chord >= width + margin:
                found = True
                break
        if not found:
            return False
    return True


def naive_door_lines_any(b, near_r, near_c, wall_y, wall_x, *, resolution, min_width_m=0.6,
                         max_width_m=1.4, max_depth_m=0.5, open_margin_m=0.5, min_jamb_m=0.5,
                         band_m=0.15):
    """Door lines with each cell's own directions: towards its nearest blocking cell, then
    along the wall there."""
    b = np.asarray(b, dtype=bool)
    h, w = b.shape
    res = resolution
    w_min, w_max, margin = min_width_m / res, max_width_m / res, open_margin_m / res
    jamb = min_jamb_m / res
    depth = max(1, int(round(max_depth_m / res)))
    band = max(0, int(round(band_m / res)))
    cap = w_max + margin + 1.0
    line = np.zeros((h, w), dtype=bool)
    across = {}
    for r in range(h):
        for c in range(w):
            if b[r, c] or near_r[r, c] < 0:
                continue
            qr, qc = near_r[r, c], near_c[r, c]
            vy, vx = float(qr - r), float(qc - c)
            n = math.sqrt(vy * vy + vx * vx)
            if n > 0.5 * w_max + 1.0:
                continue
            cands = [(vy / n, vx / n)]
            ty, tx = wall_y[qr, qc], wall_x[qr, qc]
            if not (ty == 0.0 and tx == 0.0) and abs(ty * cands[0][0] + tx * cands[0][1]) <= 0.9999:
                cands.append((ty, tx))
            for dy, dx in cands:
                if _line_ok(b, r + 0.5, c + 0.5, dy, dx, w_min, w_max, margin, depth, jamb, cap):
                    line[r, c] = True
                    across[(r, c)] = (dx, -dy)
                    break
    out = line.copy()
    for (r, c), (py, px) in across.items():
        for s in (1.0, -1.0):  # the whole chord from jamb to jamb
            rr, cc = r, c
            for t, kind in _crossings(r + 0.5, c + 0.5, -s * px, s * py, cap):
                if kind == 0:
                    rr += 1 if -s * px > 0 else -1
                else:
                    cc += 1 if s * py > 0 else -1
                if t >= cap or _blocked(b, rr, cc):
                    break
                out[rr, cc] = True
        for s in (1.0, -1.0):
            for i in range(1, band + 1):
                rr, cc = math.floor(r + 0.5 + s * i * py), math.floor(c + 0.5 + s * i * px)
                if _blocked(b, rr, cc):
                    break
                out[rr, cc] = True
    return out
