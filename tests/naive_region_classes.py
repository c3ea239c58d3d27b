"""Slow, obviously correct references for topomap.region_classes: per-region sums with numpy
(np.bincount, np.maximum.at over the gathered cells, in raster order)."""

import numpy as np


def naive_cell_sums(ids, z, dfree, dreg, n):
    """What ``region_classes._cell_sums`` accumulates, for regions 1..n of ``ids``:
    ``vote, raw, dist, moments, first`` (see its docstring)."""
    flat = np.asarray(ids).ravel()
    sel = flat > 0
    rid = flat[sel] - 1
    k = z.shape[-1]
    cnt = np.maximum(np.bincount(rid, minlength=n).astype(np.float64), 1.0)

    def sum_of(values):
        return np.bincount(rid, weights=values, minlength=n)[:n]

    def max_of(values):
        m = np.zeros(n)
        np.maximum.at(m, rid, values)
        return m

    zz = np.asarray(z, dtype=np.float64).reshape(-1, k)[sel]
    zsum = zz.sum(axis=1, keepdims=True)
    zz = np.where(zsum > 0, zz / np.where(zsum > 0, zsum, 1.0), 1.0 / k)
    vote = np.stack([sum_of(zz[:, c]) for c in range(k)], axis=1)
    best = np.argmax(zz, axis=1)
    raw = np.stack([sum_of((best == c).astype(np.float64)) for c in range(k)], axis=1)
    f, g = np.asarray(dfree).ravel()[sel], np.asarray(dreg).ravel()[sel]
    dist = np.stack([sum_of(f), max_of(f), sum_of(g), max_of(g)], axis=1)
    rows, cols = np.divmod(np.flatnonzero(sel), ids.shape[1])
    sr, sc = sum_of(rows.astype(np.float64)), sum_of(cols.astype(np.float64))
    dr, dc = rows - (sr / cnt)[rid], cols - (sc / cnt)[rid]
    moments = np.stack([sr, sc, sum_of(dr ** 2), sum_of(dc ** 2), sum_of(dr * dc)], axis=1)
    first = np.full(n, -1, dtype=np.int64)
    first[rid[::-1]] = np.flatnonzero(sel)[::-1]
    return vote, raw, dist, moments, first
