"""Slow, obviously correct references for topomap.regions (merge into tests/naive.py)."""

import numpy as np
from scipy import ndimage

EIGHT = np.ones((3, 3), dtype=int)


def naive_region_partition(labels):
    """Region ids from scipy.ndimage.label run per class with an 8-connected structure.

    Ids are offset per class (not raster ordered); compare partitions, not numbers.
    """
    labels = np.asarray(labels)
    out = np.zeros(labels.shape, np.int64)
    nxt = 0
    for k in np.unique(labels[labels >= 0]):
        lab, n = ndimage.label(labels == k, structure=EIGHT)
        out[lab > 0] = lab[lab > 0] + nxt
        nxt += n
    return out


def naive_connections(ids):
    """Brute force over every cell and all 8 neighbours.

    Returns dict (a, b) with a < b → (border, contacts, midpoints) where border counts the
    4-adjacent cell pairs, contacts all 8-adjacent pairs, midpoints the list of their
    midpoints (row, col).
    """
    H, W = ids.shape
    out = {}
    for r in range(H):
        for c in range(W):
            p = int(ids[r, c])
            if p == 0:
                continue
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    if (dr, dc) == (0, 0):
                        continue
                    rr, cc = r + dr, c + dc
                    if not (0 <= rr < H and 0 <= cc < W):
                        continue
                    q = int(ids[rr, cc])
                    if q == 0 or q == p or p > q:
                        continue  # count each unordered pair once, from the smaller id
                    b, n, mids = out.get((p, q), (0, 0, []))
                    out[(p, q)] = (b + (abs(dr) + abs(dc) == 1), n + 1,
                                   mids + [(r + dr / 2, c + dc / 2)])
    return out


def naive_contact_candidates(mids, tol=1e-9):
    """Midpoints nearest to the mean of ``mids`` (any of them is a valid contact point)."""
    m = np.asarray(mids, dtype=float)
    mean = m.mean(axis=0)
    d = ((m - mean) ** 2).sum(axis=1)
    return m[d <= d.min() + tol]
