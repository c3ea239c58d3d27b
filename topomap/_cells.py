"""Cell-neighbourhood and union-find helpers shared by the numba kernels of several stages."""

from __future__ import annotations

from topomap._jit import njit

#: Offsets (drow, dcol) of the 8 neighbours of a cell, row by row (the order of two nested
#: loops over -1, 0, 1 without the centre): breadth-first kernels depend on this order.
DR8 = (-1, -1, -1, 0, 0, 1, 1, 1)
DC8 = (-1, 0, 1, -1, 1, -1, 0, 1)


@njit(cache=True, inner=True)
def neighbour8(r, c, k, h, w):  # pragma: no cover - compiled
    """The ``k``-th (0..7, order of ``DR8``/``DC8``) 8-neighbour ``(rr, cc)`` of cell
    ``(r, c)`` and whether it lies on the ``h`` x ``w`` map."""
    rr = r + DR8[k]
    cc = c + DC8[k]
    return rr, cc, 0 <= rr < h and 0 <= cc < w


@njit(cache=True, inner=True)
def find_root(parent, i):  # pragma: no cover - compiled
    """Root of ``i`` in the union-find forest ``parent``; path halving keeps the trees flat
    without recursion."""
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@njit(cache=True, inner=True)
def union_roots(parent, i, j):  # pragma: no cover - compiled
    """Join the sets of ``i`` and ``j``, the larger root linked under the smaller: a set's
    root stays its smallest index (a raster scan's first cell or run)."""
    ri = find_root(parent, i)
    rj = find_root(parent, j)
    if ri != rj:
        if ri < rj:
            parent[rj] = ri
        else:
            parent[ri] = rj
