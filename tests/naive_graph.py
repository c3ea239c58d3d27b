"""Graph geometry by brute force: node points and path lengths.

- :func:`naive_border_distance_sq` — for every free cell, the squared distance to every cell of
  another region (a ring of cells beyond the map included), minimum taken directly.
- :func:`naive_interior_points` — per region, the cell with the largest of those, ties to the cell
  nearest the centroid, then raster order, by sorting all cells of the region.
"""

from __future__ import annotations

import numpy as np

__all__ = ["naive_border_distance_sq", "naive_interior_points"]


def naive_border_distance_sq(ids) -> np.ndarray:
    ids = np.asarray(ids)
    H, W = ids.shape
    pad = np.zeros((H + 2, W + 2), np.int64)
    pad[1:-1, 1:-1] = ids
    rr, cc = np.mgrid[-1:H + 1, -1:W + 1]
    out = np.zeros((H, W), np.int64)
    for r in range(H):
        for c in range(W):
            if ids[r, c] <= 0:
                continue
            other = pad != ids[r, c]
            out[r, c] = ((rr[other] - r) ** 2 + (cc[other] - c) ** 2).min()
    return out


def naive_interior_points(ids) -> dict[int, tuple[int, int]]:
    ids = np.asarray(ids)
    d2 = naive_border_distance_sq(ids)
    out = {}
    for i in np.unique(ids[ids > 0]):
        rows, cols = np.nonzero(ids == i)
        mr, mc = rows.mean(), cols.mean()
        order = sorted(range(rows.size), key=lambda k: (-d2[rows[k], cols[k]],
                                                        (rows[k] - mr) ** 2 + (cols[k] - mc) ** 2,
                                                        rows[k], cols[k]))
        k = order[0]
        out[int(i)] = (int(rows[k]), int(cols[k]))
    return out
