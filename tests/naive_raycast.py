"""Slow, obviously correct reference for :mod:`topomap.raycast` (plain numpy, no numba).

Definition used: cell (r, c) is the closed square [c, c+1] x [r, r+1] (cells, rows
downwards); cells outside the map block. The range of a ray is the smallest t >= 0 at
which the ray point lies in a blocking closed square (so exact grid corners block),
times the resolution, capped at max_range. Every blocking square is intersected with
the ray analytically (slab method: the ray is inside the square for t in
[max(tx_in, ty_in), min(tx_out, ty_out)], where t*_in / t*_out are where it crosses the
square's vertical and horizontal grid lines); the map border is the exit from the map
rectangle. No traversal, no skipping, nothing shared with the kernel except the beam
directions, which are written out here again.
"""

from __future__ import annotations

import numpy as np


def naive_directions(n_beams):
    """(dx, dy) of beam k at 2πk/n, dy up; axis beams exact, diagonals exactly √½ each."""
    k = np.arange(n_beams)
    a = 2.0 * np.pi * k / n_beams
    dx, dy = np.cos(a), np.sin(a)
    for i in range(n_beams):
        if (4 * i) % n_beams == 0:
            dx[i], dy[i] = round(dx[i]), round(dy[i])
        elif (8 * i) % n_beams == 0:
            dx[i] = np.copysign(np.sqrt(0.5), dx[i])
            dy[i] = np.copysign(np.sqrt(0.5), dy[i])
    return dx, dy


def _slab(delta, a):
    """Parameter interval where the ray (moving +a per unit t, a >= 0, along an axis
    flipped so it points to +) is inside the slab of cells at offset ``delta`` (array)
    from the start cell, whose centre is the ray origin. Returns (lo, hi) arrays."""
    delta = np.asarray(delta, dtype=np.float64)
    if a == 0.0:
        inside = delta == 0
        return np.where(inside, -np.inf, np.inf), np.where(inside, np.inf, -np.inf)
    # grid lines of the slab are at delta - 0.5 and delta + 0.5 from the origin
    return (delta - 0.5) / a, (delta + 0.5) / a


def naive_scan(blocking, row, col, *, resolution, n_beams=360, max_range=30.0):
    """Ranges (metres) of one scan from the centre of cell (row, col); (n_beams,)."""
    blocking = np.asarray(blocking, dtype=bool)
    h, w = blocking.shape
    assert not blocking[row, col]
    br, bc = np.nonzero(blocking)
    dx, dy = naive_directions(n_beams)
    out = np.empty(n_beams)
    for k in range(n_beams):
        sx = 1.0 if dx[k] >= 0 else -1.0
        sr = -1.0 if dy[k] >= 0 else 1.0          # row direction of the ray (up = -row)
        ax, ar = abs(dx[k]), abs(dy[k])
        # offsets flipped so the ray moves towards + on both axes
        x_lo, x_hi = _slab((bc - col) * sx, ax)
        r_lo, r_hi = _slab((br - row) * sr, ar)
        t_in = np.maximum(x_lo, r_lo)
        t_out = np.minimum(x_hi, r_hi)
        hit = (t_in <= t_out) & (t_out >= 0)
        best = np.min(t_in[hit]) if np.any(hit) else np.inf
        # map border: exit of the rectangle [0, w] x [0, h] = entry into the outside
        cols_ahead = (w - col) if sx > 0 else (col + 1)      # offset of the first outside column
        rows_ahead = (h - row) if sr > 0 else (row + 1)
        if ax > 0:
            best = min(best, (cols_ahead - 0.5) / ax)
        if ar > 0:
            best = min(best, (rows_ahead - 0.5) / ar)
        out[k] = min(best * resolution, max_range)
    return out


def naive_scans(blocking, rows, cols, *, resolution, n_beams=360, max_range=30.0):
    """(N, n_beams) ranges in metres, one :func:`naive_scan` per cell."""
    return np.array([naive_scan(blocking, int(r), int(c), resolution=resolution,
                                n_beams=n_beams, max_range=max_range)
                     for r, c in zip(rows, cols)]).reshape(len(rows), n_beams)
