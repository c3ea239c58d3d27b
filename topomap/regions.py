"""Regions, their connections, and the region correction of the paper's §1.4.2.

A *region* is a maximal 8-connected set of free cells with the same class label
(paper §1.4.2, after Rosenfeld and Pfaltz). Two regions are *connected* when any
cell of one is an 8-neighbour of any cell of the other. Everything here works in
cells (rows, columns); metres appear only through ``resolution`` in
:func:`correct_labels`. :mod:`topomap.graph` turns :class:`Regions` into a graph.

Definitions fixed here (the paper leaves them open):

* **Region ids** are 1..n, numbered in raster order (row-major) of each region's first
  cell; 0 marks a cell that is not free. Region ``i`` (0-based in the arrays) has id
  ``i + 1``.
* **Border length** of a connected pair is the number of shared cell *edges*: the
  4-adjacent cell pairs (a, b) with a in one region and b in the other. Multiplied by the
  resolution it is the length in metres of the boundary drawn along cell edges (a door
  ``w`` cells wide in a straight wall has border ``w``). Regions that touch only at
  corners are connected with border 0; ``contacts`` (the number of 8-adjacent cell
  pairs) tells such pairs apart.
* **Contact point** of a pair: the mean of the midpoints of all its 8-adjacent cell pairs,
  snapped to the midpoint of the touching pair nearest to that mean (ties: the pair found
  first in raster order), so it always lies on the border.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from topomap._cells import find_root, union_roots
from topomap._jit import njit, run_chunks
from topomap.errors import ConfigError, LabelError

__all__ = ["Regions", "find_regions", "correct_labels", "label_mask", "border_length", "merge_open_regions",
           "absorb_regions"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Regions:
    """Regions of a label raster and the connections between them.

    Attributes
    ----------
    ids : (H, W) ndarray of int32
        Region id per cell, 1..n; 0 where the cell is not free (label -1).
    label : (n,) ndarray of int64
        Class index of each region; ``label[i]`` belongs to id ``i + 1``.
    n_cells : (n,) ndarray of int64
        Number of cells of each region.
    pairs : (m, 2) ndarray of int32
        Connected region ids ``(a, b)`` with ``a < b``, sorted lexicographically.
    border : (m,) ndarray of int64
        Border length of each pair in cells (shared cell edges, see module docstring).
    contacts : (m,) ndarray of int64
        Number of 8-adjacent cell pairs across each pair (>= 1).
    contact_rc : (m, 2) ndarray of float64
        Contact point (row, col) in cell coordinates; halves occur (midpoint of two cells).
    """

    ids: np.ndarray
    label: np.ndarray
    n_cells: np.ndarray
    pairs: np.ndarray
    border: np.ndarray
    contacts: np.ndarray
    contact_rc: np.ndarray

    @property
    def n(self) -> int:
        """Number of regions."""
        return int(self.label.shape[0])

    def neighbours(self, region_id: int) -> np.ndarray:
        """Sorted ids of the regions connected to ``region_id``."""
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        return np.sort(np.concatenate([b[a == region_id], a[b == region_id]]))


def _label_components(labels):
    """8-connected components of equal labels >= 0 (runs of equal labels, union-find).

    Returns ids (H, W) int32, numbered 1..n in raster order of first cells, n, and the
    flat index (r * W + c) of each id's first cell, (n,) int64.
    """
    return _components(labels)[:3]


def _components(labels):
    """:func:`_label_components` and the number of cells of each id, (n,) int64: the lengths of
    its runs added up (a few runs per row, instead of ``np.bincount`` over every cell)."""
    H, W = labels.shape
    ids = np.zeros((H, W), dtype=np.int32)
    row_ptr = np.empty(H + 1, dtype=np.int64)
    none = np.empty(0, dtype=np.int64)
    n_runs = int(_label_runs_into(labels, ids, row_ptr, none, none, none, none, True))
    m = max(1, n_runs)
    first = np.empty(m, dtype=np.int64)
    lo, hi, parent = np.empty(m, np.int64), np.empty(m, np.int64), np.empty(m, np.int64)
    n = int(_label_runs_into(labels, ids, row_ptr, lo, hi, parent, first, False))
    # parent[i] is now -(id of run i) (see _label_runs_into); integer sums in float64 are exact.
    n_cells = np.bincount(-parent[:n_runs], weights=hi[:n_runs] - lo[:n_runs], minlength=n + 1)[1:]
    return ids, n, first[:n].copy(), n_cells.astype(np.int64)


@njit(cache=True)
def _label_runs_into(labels, ids, row_ptr, lo, hi, parent, first, count_only):
    """:func:`_label_components` into ``ids`` ((H, W) int32 zeros) and ``first``; returns n.
    With ``count_only`` it only counts the runs (maximal pieces of a row with one label
    >= 0) and returns their number: the length of the scratch ``lo``, ``hi``, ``parent`` and
    of ``first`` (int64) for the second call (``row_ptr``: (H + 1,) int64).

    Each run is united with the runs of the row above that have its label and 8-touch it
    (columns ``[lo', hi')`` and ``[lo, hi)`` with ``lo' <= hi`` and ``lo <= hi'``); a later
    root is linked under the earlier one (:func:`topomap._cells.union_roots`), so a component's root is the run
    holding its first cell in raster order, and numbering the roots in run order numbers the
    components in raster order of first cells. Per run, not per cell: on the 2050 x 2314
    benchmark map a call took ~10 ms, against ~25 ms for a union-find over every cell (with
    its three (H W,) scratch arrays)."""
    H, W = labels.shape
    n = 0
    for r in range(H):
        row_ptr[r] = n
        c = 0
        while c < W:
            v = labels[r, c]
            if v < 0:
                c += 1
                continue
            a = c
            c += 1
            while c < W and labels[r, c] == v:
                c += 1
            if not count_only:
                lo[n] = a
                hi[n] = c
                parent[n] = n
            n += 1
        if count_only or r == 0:
            continue
        p = row_ptr[r - 1]
        p_end = row_ptr[r]
        for i in range(p_end, n):
            while p < p_end and hi[p] < lo[i]:
                p += 1  # ends left of run i's left neighbour: no later run reaches it either
            v = labels[r, lo[i]]
            q = p
            while q < p_end and lo[q] <= hi[i]:
                if labels[r - 1, lo[q]] == v:
                    union_roots(parent, i, q)
                q += 1
    row_ptr[H] = n
    if count_only:
        return n
    # Ids, stored as -id in parent: a run's parent is an earlier run (or itself, a root),
    # which already holds its component's -id when the loop reaches the run.
    k = 0
    for r in range(H):
        for i in range(row_ptr[r], row_ptr[r + 1]):
            j = parent[i]
            if j == i:
                first[k] = r * W + lo[i]
                k += 1
                parent[i] = -k
            else:
                parent[i] = parent[j]
            v = np.int32(-parent[i])
            for c in range(lo[i], hi[i]):
                ids[r, c] = v
    return k


def label_mask(mask) -> tuple[np.ndarray, int]:
    """8-connected components of a bool mask: ``(ids (H, W) int32, n)``, ids 1..n in raster order
    of their first cells, 0 off the mask (the numbering of ``scipy.ndimage.label`` with a 3 x 3
    structure): :func:`topomap.hygiene.label8`, whose kernel labels the mask's runs directly
    (no int64 copy of the mask as labels of one value)."""
    from topomap.hygiene import label8

    return label8(mask)


def _check_labels(labels, name="labels") -> np.ndarray:
    arr = np.asarray(labels)
    if arr.ndim != 2:
        raise LabelError(f"{name}: expected a 2-D (H, W) array, found shape {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise LabelError(f"{name}: expected integer class indices, found dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.int64)
    if arr.size and arr.min() < -1:
        raise LabelError(f"{name}: values must be class indices >= 0 or -1 (not free), "
                         f"found {int(arr.min())}")
    return arr


def _touching_pairs(ids, n):
    """Every 8-adjacent cell pair of two different regions, visited once.

    Order: raster order of the pairs' midpoints (row, then column; :func:`_touching_pairs_into`),
    the order :func:`_connections` needs. Returns code ``a (n + 1) + b`` (a < b the two ids)
    int64, midpoint row and column float64, and whether the pair shares an edge (4-adjacent),
    each of length m.
    """
    H, W = ids.shape
    row_ptr = np.zeros(H + 1, np.int64)
    none = np.empty(0, np.int64)
    empty = (none, np.empty(0), np.empty(0), np.empty(0, np.bool_))
    # Rows are independent: counted on threads, then (at the offsets of the counts) filled.
    run_chunks(lambda lo, hi: _touching_pairs_into(ids, n, row_ptr, *empty, False, lo, hi), H, _PAIR_ROWS)
    np.cumsum(row_ptr, out=row_ptr)
    m = int(row_ptr[H])
    code = np.empty(m, np.int64)
    mr = np.empty(m, np.float64)
    mc = np.empty(m, np.float64)
    edge = np.empty(m, np.bool_)
    if m:
        run_chunks(lambda lo, hi: _touching_pairs_into(ids, n, row_ptr, code, mr, mc, edge, True, lo, hi), H,
                   _PAIR_ROWS)
    return code, mr, mc, edge


#: Rows per chunk of :func:`_touching_pairs` (a chunk is a few ms on a large map).
_PAIR_ROWS = 128


@njit(cache=True, nogil=True)
def _touching_pairs_into(ids, n, row_ptr, code, mr, mc, edge, fill, lo, hi):  # pragma: no cover - compiled
    """The touching pairs of :func:`_touching_pairs` whose first cell is in rows ``lo .. hi``.

    Without ``fill`` it counts them: ``row_ptr[r + 1]`` = the pairs of row r (``row_ptr``
    (H + 1,) int64 zeros). With ``fill`` (``row_ptr`` then the running sums of those counts, the
    outputs of the total length) it writes row r's pairs from ``row_ptr[r]`` on, in raster order
    of their midpoints: first the row's 4-adjacent pairs across it (midpoint row r), then those
    down to row r + 1 (midpoint row r + 0.5), cell by cell, each cell's to the lower left, below
    and lower right (midpoint columns c - 0.5, c, c + 0.5). Only the two diagonals of one 2 x 2
    block share a midpoint, and which of them comes first changes none of :func:`_connections`'
    results. One sweep of the row pair per direction class instead of one sweep of the whole map
    per direction; the caller allocates (an ``np.empty`` in a kernel is one more function for
    numba to compile)."""
    H, W = ids.shape
    for r in range(lo, hi):
        t = row_ptr[r] if fill else 0
        for c in range(W - 1):
            p = ids[r, c]
            q = ids[r, c + 1]
            if p > 0 and q > 0 and q != p:
                if fill:
                    code[t] = np.int64(min(p, q)) * (n + 1) + np.int64(max(p, q))
                    mr[t] = r
                    mc[t] = c + 0.5
                    edge[t] = True
                t += 1
        if r + 1 < H:
            for c in range(W):
                p = ids[r, c]
                if p <= 0:
                    continue
                for dc in range(-1, 2):
                    cc = c + dc
                    if cc < 0 or cc >= W:
                        continue
                    q = ids[r + 1, cc]
                    if q <= 0 or q == p:
                        continue
                    if fill:
                        code[t] = np.int64(min(p, q)) * (n + 1) + np.int64(max(p, q))
                        mr[t] = r + 0.5
                        mc[t] = c + 0.5 * dc
                        edge[t] = dc == 0
                    t += 1
        if not fill:
            row_ptr[r + 1] = t


def _connections(ids: np.ndarray, n: int, *, contact_points: bool = True):
    """Connected pairs, border lengths, contact counts and contact points (None if not
    ``contact_points``)."""
    code, mr, mc, is_edge = _touching_pairs(np.ascontiguousarray(ids, dtype=np.int32), n)
    if code.size == 0:
        return (np.zeros((0, 2), np.int32), np.zeros(0, np.int64), np.zeros(0, np.int64),
                np.zeros((0, 2), np.float64) if contact_points else None)
    if not contact_points:
        # Border and contact counts do not depend on the order of the touching pairs.
        uniq, inv, counts = np.unique(code, return_inverse=True, return_counts=True)
        border = np.bincount(inv, weights=is_edge, minlength=uniq.size).astype(np.int64)
        pairs = np.stack([uniq // (n + 1), uniq % (n + 1)], axis=1).astype(np.int32)
        return pairs, border, counts.astype(np.int64), None
    # The touching pairs come in raster order of their midpoints: the snap tie-break is stable.
    uniq, inv, counts = np.unique(code, return_inverse=True, return_counts=True)
    border = np.bincount(inv, weights=is_edge, minlength=uniq.size).astype(np.int64)
    mean_r = np.bincount(inv, weights=mr, minlength=uniq.size) / counts
    mean_c = np.bincount(inv, weights=mc, minlength=uniq.size) / counts
    d2 = (mr - mean_r[inv]) ** 2 + (mc - mean_c[inv]) ** 2
    # Per group, the nearest touching pair; lexsort is stable so ties keep raster order.
    best = np.lexsort((d2, inv))
    first = np.r_[0, np.cumsum(counts)[:-1]]
    pick = best[first]
    contact = np.stack([mr[pick], mc[pick]], axis=1)
    pairs = np.stack([uniq // (n + 1), uniq % (n + 1)], axis=1).astype(np.int32)
    return pairs, border, counts.astype(np.int64), contact


def border_length(border, contacts) -> np.ndarray:
    """Length of region borders in cells, nearly the same at any angle of the map: the
    Cauchy–Crofton estimate from the 8-adjacent cell pairs across each border,
    ``π/8 · (n₄ + n_diag / √2)`` with ``n₄ = border`` (shared cell edges) and ``n_diag =
    contacts − border`` (diagonal pairs). A straight border of length L counts
    0.95–1.03 L at every angle, where ``border`` alone counts L (|cos θ| + |sin θ|), up to
    1.41 L at 45°.

    Parameters
    ----------
    border, contacts : (m,) array_like of int
        As in :class:`Regions`.

    Returns
    -------
    (m,) ndarray of float64
    """
    border = np.asarray(border, dtype=np.float64)
    diag = np.asarray(contacts, dtype=np.float64) - border
    return (np.pi / 8.0) * (border + diag / np.sqrt(2.0))


def _wall_lengths(ids: np.ndarray, n: int) -> np.ndarray:
    """``(n,) float64``: per region of ``ids`` the length (:func:`border_length`, cells) of its
    border with cells that are no region (walls, unknown) and with the map's edge: the
    touching pairs of :func:`_connections` between each region and everything else (the map
    padded by such cells), counted per region in one pass (:func:`_wall_contacts`)."""
    border = np.zeros(n + 1, np.int64)
    contacts = np.zeros(n + 1, np.int64)
    _wall_contacts(np.ascontiguousarray(ids, dtype=np.int32), border, contacts)
    return border_length(border, contacts)[1:]


@njit(cache=True)  # serial: once per correction (see topomap/_jit.py)
def _wall_contacts(ids, border, contacts):  # pragma: no cover - compiled
    """Per region id i of ``ids`` (> 0): ``border[i]`` += its cells' 4-neighbours that are no
    region (id 0, or off the map), ``contacts[i]`` += their 8-neighbours that are (a cell and
    such a neighbour are one touching pair of :func:`_touching_pairs` on the padded map)."""
    H, W = ids.shape
    for r in range(H):
        for c in range(W):
            i = ids[r, c]
            if i <= 0:
                continue
            for dr in range(-1, 2):
                for dc in range(-1, 2):
                    if dr == 0 and dc == 0:
                        continue
                    rr = r + dr
                    cc = c + dc
                    if 0 <= rr < H and 0 <= cc < W and ids[rr, cc] != 0:
                        continue
                    contacts[i] += 1
                    if dr == 0 or dc == 0:
                        border[i] += 1


def _outlines(reg, wall: np.ndarray) -> np.ndarray:
    """``(n,) float64``: per region its whole outline (cells): ``wall`` plus its borders with
    every other region (:func:`border_length`)."""
    if reg.pairs.shape[0] == 0:
        return np.asarray(wall, dtype=np.float64).copy()
    length = border_length(reg.border, reg.contacts)
    m = reg.n + 1
    return wall + (np.bincount(reg.pairs[:, 0], weights=length, minlength=m)
                   + np.bincount(reg.pairs[:, 1], weights=length, minlength=m))[1:]


def region_outlines(regions: Regions) -> np.ndarray:
    """``(n,) float64``: the length of each region's whole outline in cells (borders with other
    regions, walls and the map's edge), by :func:`border_length`."""
    return _outlines(regions, _wall_lengths(regions.ids, regions.n))


def merge_open_regions(regions: Regions, *, min_border: float, min_open_share: float = 2.0 / 3.0,
                       exclude_label: int = -1) -> Regions:
    """Join the strips of a space that segmentation cut into pieces: a region of which more than
    ``min_open_share`` of the outline (:func:`region_outlines`) is open border with regions of its
    own class (no wall, no doorway) joins each of those neighbours that is larger than it and
    shares more than ``min_border`` cells of border with it (:func:`border_length`; wider than a
    door). A place is mostly enclosed by walls and doors; a piece open on most sides to floor of
    its own kind (the band across a room between its two doors, which the scans took for a
    corridor) is part of that floor. Regions of class ``exclude_label`` never join. A joined
    region takes the place of its smallest id (ids stay in raster order of first cells);
    connections are recomputed.

    Returns ``regions`` itself when nothing joins.
    """
    if regions.pairs.shape[0] == 0:
        return regions
    n = regions.n
    a = regions.pairs[:, 0].astype(np.int64)
    b = regions.pairs[:, 1].astype(np.int64)
    la, lb = regions.label[a - 1], regions.label[b - 1]
    length = border_length(regions.border, regions.contacts)
    same = (la == lb) & (la != exclude_label)
    if not (same & (length > min_border)).any():
        return regions
    open_len = (np.bincount(a[same], weights=length[same], minlength=n + 1)
                + np.bincount(b[same], weights=length[same], minlength=n + 1))[1:]
    strip = open_len > min_open_share * region_outlines(regions)
    size = regions.n_cells
    join = same & (length > min_border) & (
        (strip[a - 1] & (size[b - 1] > size[a - 1])) | (strip[b - 1] & (size[a - 1] > size[b - 1])))
    if not join.any():
        return regions
    old_to_new, n2, roots = _joined_ids(n, a, b, join)
    ids = old_to_new.astype(np.int32)[regions.ids]
    label = regions.label[roots - 1].astype(np.int64)
    # The cells of each new id: those of the old ids it joins (exact integer sums).
    n_cells = np.bincount(old_to_new[1:], weights=regions.n_cells, minlength=n2 + 1)[1:].astype(np.int64)
    pairs, border, contacts, contact = _connections(ids, n2)
    return Regions(ids=ids, label=label, n_cells=n_cells, pairs=pairs, border=border,
                   contacts=contacts, contact_rc=contact)


def absorb_regions(labels, cells) -> np.ndarray:
    """``(H, W) int64``: ``labels`` with every region (8-connected cells of one label) that holds
    a cell of ``cells`` ((H, W) bool) given the label of the neighbour it shares most border
    with, as rule 1 of :func:`correct_labels` chooses it (:func:`_best_neighbour`); a region
    without neighbours keeps its label. All at once, from the regions of ``labels``."""
    lab = _check_labels(labels)  # read only: the result is new[ids] or a copy
    cells = np.asarray(cells, dtype=np.bool_)
    if cells.shape != lab.shape:
        raise LabelError(f"cells {cells.shape} and labels {lab.shape} must have the same shape")
    if lab.size == 0 or not (cells & (lab >= 0)).any():
        return lab.copy()
    ids, n, first, n_cells = _components(lab)
    pairs, border, contacts, _ = _connections(ids, n, contact_points=False)
    reg = _RegionGraph(label=lab.ravel()[first].astype(np.int64), n_cells=n_cells, pairs=pairs,
                       border=border, contacts=contacts)
    best = _best_neighbour(reg)
    hit = np.zeros(n + 1, dtype=bool)
    hit[ids[cells]] = True
    hit[0] = False
    new = np.r_[-1, reg.label]
    go = hit & (best > 0)
    new[go] = reg.label[best[go] - 1]
    return new[ids]


def find_regions(labels) -> Regions:
    """Split a label raster into regions and find their connections.

    Parameters
    ----------
    labels : (H, W) array_like of int
        Class index >= 0 per free cell, -1 for cells that are not free.

    Returns
    -------
    Regions
        Region ids (raster order of first cells), class and size per region, and per
        connected pair the border length (cells), contact count and contact point.

    Raises
    ------
    LabelError
        If ``labels`` is not a 2-D integer array with values >= -1.

    References
    ----------
    Paper §1.4.2: regions are 8-connected sets of cells with the same label.
    """
    lab = _check_labels(labels)
    if lab.size == 0:
        ids = np.zeros(lab.shape, np.int32)
        n = 0
        first = np.zeros(0, np.int64)
        n_cells = np.zeros(0, np.int64)
    else:
        ids, n, first, n_cells = _components(lab)
    # The class of each region is the label of its first cell.
    label = lab.ravel()[first].astype(np.int64)
    pairs, border, contacts, contact = _connections(ids, n)
    return Regions(ids=ids, label=label, n_cells=n_cells, pairs=pairs, border=border,
                   contacts=contacts, contact_rc=contact)


@dataclass(frozen=True)
class _RegionGraph:
    """What the correction needs of :class:`Regions` (no id raster, no contact points)."""

    label: np.ndarray
    n_cells: np.ndarray
    pairs: np.ndarray
    border: np.ndarray
    contacts: np.ndarray
    #: (n,) float64 border length with walls and the map's edge (:func:`_wall_lengths`), or None
    wall: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(self.label.shape[0])


@njit(cache=True)
def _merge_roots(parent, a, b, join):
    """Root (smallest id) of every region id 0..n, in place in ``parent`` (``arange(n + 1)`` on
    entry), after joining pairs ``(a, b)`` with ``join``."""
    n = parent.shape[0] - 1
    for t in range(a.shape[0]):
        if join[t]:
            union_roots(parent, a[t], b[t])
    for i in range(n + 1):
        parent[i] = find_root(parent, i)


def _joined_ids(n: int, a, b, join):
    """Region ids after joining the pairs ``(a, b)`` with ``join`` (:func:`_merge_roots`): a
    joined set takes its smallest id's place, so new ids stay in raster order of first cells.
    Returns ``old_to_new`` ((n + 1,) int64, 0 -> 0), the number of new ids and each new id's
    old root ((n2,) int64)."""
    root = np.arange(n + 1, dtype=np.int64)
    _merge_roots(root, a, b, join)
    is_root = root == np.arange(n + 1)
    new_id = np.cumsum(is_root) - 1  # id 0 is its own root and stays 0
    return new_id[root], int(new_id[-1]), np.flatnonzero(is_root[1:]) + 1


def _relabelled_graph(g: _RegionGraph, new_label: np.ndarray):
    """Regions and connections after giving region ``i + 1`` the label ``new_label[i]``.

    The regions of the relabelled raster are unions of the old regions (old regions are
    maximal, so cells of two of them can only join through one of their connections), so
    they follow from the region graph alone: connected old regions with equal new labels
    merge. A merged region takes the smallest old id's place in the raster order (old ids
    are in raster order of first cells); sizes, borders and contacts add up.

    Returns the new graph and ``old_to_new`` (n + 1,) int64 (0 -> 0).
    """
    n = g.n
    a = g.pairs[:, 0].astype(np.int64)
    b = g.pairs[:, 1].astype(np.int64)
    old_to_new, n2, roots = _joined_ids(n, a, b, new_label[a - 1] == new_label[b - 1])
    label = new_label[roots - 1].astype(np.int64)
    n_cells = np.bincount(old_to_new[1:], weights=g.n_cells, minlength=n2 + 1)[1:]
    a2, b2 = old_to_new[a], old_to_new[b]
    keep = a2 != b2
    lo = np.minimum(a2, b2)[keep]
    hi = np.maximum(a2, b2)[keep]
    uniq, inv = np.unique(lo * (n2 + 1) + hi, return_inverse=True)
    border = np.bincount(inv, weights=g.border[keep], minlength=uniq.size)
    contacts = np.bincount(inv, weights=g.contacts[keep], minlength=uniq.size)
    pairs = np.stack([uniq // (n2 + 1), uniq % (n2 + 1)], axis=1).astype(np.int32)
    wall = None if g.wall is None else np.bincount(old_to_new[1:], weights=g.wall, minlength=n2 + 1)[1:]
    graph = _RegionGraph(label=label, n_cells=n_cells.astype(np.int64), pairs=pairs,
                         border=border.astype(np.int64), contacts=contacts.astype(np.int64), wall=wall)
    return graph, old_to_new


def _best_neighbour(reg) -> np.ndarray:
    """For every region the id of the neighbour it shares most border with (0: none).

    Tie-breaking, in order: larger border, more 8-adjacent contacts, larger neighbour
    (more cells), smaller neighbour id.
    """
    best = np.zeros(reg.n + 1, np.int64)
    if reg.pairs.shape[0] == 0:
        return best
    a = reg.pairs[:, 0].astype(np.int64)
    b = reg.pairs[:, 1].astype(np.int64)
    src = np.concatenate([a, b])
    dst = np.concatenate([b, a])
    border = np.concatenate([reg.border, reg.border])
    contacts = np.concatenate([reg.contacts, reg.contacts])
    size = reg.n_cells[dst - 1]
    # lexsort: last key is primary. Within each source, best candidate first.
    order = np.lexsort((dst, -size, -contacts, -border, src))
    s = src[order]
    first = np.r_[True, s[1:] != s[:-1]]
    best[s[first]] = dst[order][first]
    return best


@njit(cache=True)
def _paint(ids, current, label, out):  # pragma: no cover - compiled
    # out[c] = label[current[ids[c]] - 1], -1 where current[ids[c]] == 0 (ids 0: no region):
    # the corrected label of every cell in one pass (two numpy gathers through an int64
    # temporary took ~3x longer). out: (H, W) int64, allocated by the caller.
    H, W = ids.shape
    for r in range(H):
        for c in range(W):
            v = current[ids[r, c]]
            out[r, c] = label[v - 1] if v > 0 else -1


def _sole_neighbours(reg, door: int):
    """Per region (arrays of n): its number of neighbours that are not ``door`` regions, the
    id of that neighbour where there is exactly one (0 otherwise), the border shared with it,
    and the border shared with all its ``door`` neighbours together."""
    m = reg.n + 1
    if reg.pairs.shape[0] == 0:
        z = np.zeros(reg.n, np.int64)
        return z, z.copy(), np.zeros(reg.n), np.zeros(reg.n)
    a = reg.pairs[:, 0].astype(np.int64)
    b = reg.pairs[:, 1].astype(np.int64)
    src = np.concatenate([a, b])
    dst = np.concatenate([b, a])
    border = np.concatenate([reg.border, reg.border]).astype(np.float64)
    to_door = reg.label[dst - 1] == door
    n_other = np.bincount(src[~to_door], minlength=m)[1:]
    other_border = np.bincount(src[~to_door], weights=border[~to_door], minlength=m)[1:]
    door_border = np.bincount(src[to_door], weights=border[to_door], minlength=m)[1:]
    other = np.zeros(m, np.int64)
    np.maximum.at(other, src[~to_door], dst[~to_door])
    other = np.where(n_other == 1, other[1:], 0)
    return n_other, other, other_border, door_border


def _sole_open_length(reg, door: int) -> np.ndarray:
    """Per region (n,): the length (:func:`border_length`, cells) of its border with all its
    neighbours that are not ``door`` regions (with one such neighbour: the border with it)."""
    m = reg.n + 1
    if reg.pairs.shape[0] == 0:
        return np.zeros(reg.n)
    a = reg.pairs[:, 0].astype(np.int64)
    b = reg.pairs[:, 1].astype(np.int64)
    src = np.concatenate([a, b])
    dst = np.concatenate([b, a])
    length = border_length(reg.border, reg.contacts)
    length = np.concatenate([length, length])
    other = reg.label[dst - 1] != door
    return np.bincount(src[other], weights=length[other], minlength=m)[1:]


def _enclosed_pockets(reg, door: int, area: np.ndarray, max_area: float, open_cells: float = 0.0) -> np.ndarray:
    """Rule 4 of :func:`correct_labels`: (n,) bool, non-door regions of ``area`` at most
    ``max_area`` whose only neighbour apart from doorways is one non-door region, sharing more
    border with it than with all their doorways together, or more than ``open_cells`` border
    cells (0: no such test), or having no other neighbour."""
    n_other, other, other_border, door_border = _sole_neighbours(reg, door)
    n_nb = np.bincount(reg.pairs.ravel(), minlength=reg.n + 1)[1:]
    ok = (reg.label != door) & (area <= max_area) & (other > 0)
    wide = (other_border > open_cells) if open_cells > 0 else np.zeros(reg.n, bool)
    return ok & ((other_border > door_border) | wide | (n_nb == 1))


def _enclosed_corridors(reg, door: int, room: int, corridor: int, open_share: float = 0.0,
                        best: np.ndarray | None = None) -> np.ndarray:
    """Rule 5 of :func:`correct_labels`: (n,) bool, corridor regions whose neighbours other
    than doorways are one larger room region with which they share more border than with
    all their doorways together (so that room is also their best neighbour), or (with
    ``open_share`` > 0; needs ``reg.wall`` and ``best``, :func:`_best_neighbour`) with which
    they share more than ``open_share`` of their whole outline (:func:`_outlines`) when that
    room is their best neighbour."""
    _n_other, other, other_border, door_border = _sole_neighbours(reg, door)
    ok = (reg.label == corridor) & (other > 0)
    nbi = np.where(ok, other - 1, 0)
    ok &= reg.label[nbi] == room
    ok &= reg.n_cells[nbi] > reg.n_cells
    joins = other_border > door_border
    if open_share > 0:
        along = _sole_open_length(reg, door) > open_share * _outlines(reg, reg.wall)
        joins |= along & (best[1:] == other)
    return ok & joins


def _corridor_bands(reg, door: int, room: int, corridor: int, best: np.ndarray, max_cells: float) -> np.ndarray:
    """Rule 6 of :func:`correct_labels`: (n,) bool, corridor regions of at most ``max_cells``
    cells that touch a doorway and
    have two or more neighbours other than doorways, all of them room regions larger than it,
    with which together they share more border than with all their doorways, and whose best
    neighbour is one of those rooms: a band of corridor votes across a room between two of its
    doors, which cuts the room in two."""
    m = reg.n + 1
    if reg.pairs.shape[0] == 0:
        return np.zeros(reg.n, bool)
    n_other, _other, other_border, door_border = _sole_neighbours(reg, door)
    a = reg.pairs[:, 0].astype(np.int64)
    b = reg.pairs[:, 1].astype(np.int64)
    src = np.concatenate([a, b])
    dst = np.concatenate([b, a])
    not_door = reg.label[dst - 1] != door
    larger_room = (reg.label[dst - 1] == room) & (reg.n_cells[dst - 1] > reg.n_cells[src - 1])
    n_larger_rooms = np.bincount(src[not_door & larger_room], minlength=m)[1:]
    ok = (reg.label == corridor) & (reg.n_cells <= max_cells) & (n_other >= 2) & (n_larger_rooms == n_other)
    ok &= (door_border > 0) & (other_border > door_border)
    return ok & (reg.label[np.maximum(best[1:], 1) - 1] == room)


def correct_labels(labels, *, classes, resolution, min_room_area_m2=1.0,
                   min_door_area_m2=0.1, max_door_area_m2=None, max_enclosed_area_m2=0.0,
                   open_border_m=0.0, join_enclosed_corridors=False, corridor_open_share=0.0,
                   join_corridor_bands=False, door_class="doorway", room_class="room",
                   corridor_class="corridor", max_passes=100) -> np.ndarray:
    """Region correction (paper §1.4.2), repeated until nothing changes.

    In each pass the regions are recomputed from the current labels, then:

    1. a region of any class other than ``door_class`` with area below
       ``min_room_area_m2`` takes the label of the neighbour it shares most border with;
    2. a ``door_class`` region with area below ``min_door_area_m2`` or with fewer than two
       neighbour regions does the same;
    3. (topomap's addition, off with ``None``) so does a ``door_class`` region larger than
       ``max_door_area_m2``: no door opening is that big, it is clutter between furniture;
    4. (topomap's addition, off with 0) so does a non-door region of at most
       ``max_enclosed_area_m2`` whose only neighbour apart from doorways is one non-door
       region, when that is its only neighbour or it shares more border with it than with
       all its doorways together, or more than ``open_border_m`` of border (wider than any
       door, so no door stands between them): a pocket of another class inside a room or
       corridor (the floor beside a cupboard, the nook by a door or between two doors),
       open to that space; the doorways it touches stay doors of the space it joins;
    5. (topomap's addition, off with False) so does a ``corridor_class`` region whose only
       neighbours apart from doorways are one ``room_class`` region that is larger than it,
       when it shares more border with that room than with all its doorways together: a
       corridor is a passage between places, and such a piece (the nook by a room's door,
       the aisle between a hall's chairs) only leads into that one room. It joins the room
       even when its doorways lead elsewhere: they stay doors of the room. With
       ``corridor_open_share`` > 0 it also joins when its border with the room is more than
       that share of its whole outline (walls, doorways and the room; lengths by
       :func:`border_length`, the same at any angle) and the room is the neighbour it shares
       most border with: at 1/4, a piece open to the room along its longer side (a rectangle
       a x b open along a has share a / (2 (a + b))), such as the strip in front of a room's
       doors that the scans near the doors took for corridor, however many doors it touches.
    6. (topomap's addition, off with False) so does a ``corridor_class`` region of at most
       ``max_enclosed_area_m2`` that touches a doorway and whose neighbours apart from doorways are two or more ``room_class`` regions,
       each larger than it, when it shares more border with them together than with all its
       doorways and one of them is its best neighbour (a doorless passage between two rooms
       stays): the band
       of corridor votes that the scans between two doors of one room draw across it, cutting
       the room in two (rule 5 sees two rooms there, not one). It joins the room it shares most
       border with; the next pass merges the two halves through it.

    Same-label neighbours merge because the next pass recomputes the regions. Regions
    without any neighbour keep their label.

    Determinism and termination: candidates are visited smallest first (ties: lower
    region id). The neighbour chosen is the one with the largest border, then most
    contacts, then most cells, then lowest id. Within a pass a region does not flip if
    another region has already flipped into it, and does not flip into a region that has
    itself flipped, so every flip merges the region into an unchanged neighbour and the
    number of regions strictly drops each pass. The loop therefore ends after at most
    ``n`` passes; ``max_passes`` is a safety cap (a warning is logged when it is hit).

    Parameters
    ----------
    labels : (H, W) array_like of int
        Class index per free cell, -1 where not free. Not modified.
    classes : sequence of str
        Class names; ``labels`` values index into it.
    resolution : float
        Cell size in metres.
    min_room_area_m2 : float
        Non-doorway regions smaller than this (m²) are absorbed (paper: 1 m²).
    min_door_area_m2 : float
        Doorway regions smaller than this (m²) are absorbed (paper: 0.1 m²).
    max_door_area_m2 : float or None
        Doorway regions larger than this (m²) are absorbed (None: no upper bound).
    max_enclosed_area_m2 : float
        Rule 4's bound (m²; 0: off).
    open_border_m : float
        Rule 4: a pocket open to its one neighbour along more border than this (m, border
        cell edges times the cell size) joins it whatever its doorways (0: no such test).
    join_enclosed_corridors : bool
        Rule 5.
    corridor_open_share : float
        Rule 5: the share of its outline along which a corridor piece open to its one room
        joins it whatever its doorways (0: no such test; below 1).
    join_corridor_bands : bool
        Rule 6.
    door_class : str
        Name of the doorway class; if absent from ``classes``, rule 2 never applies.
    room_class, corridor_class : str
        Names of the room and corridor classes (rule 5; it never applies when one is absent).
    max_passes : int
        Upper bound on the number of passes.

    Returns
    -------
    (H, W) ndarray of int64
        Corrected labels (a new array).

    Raises
    ------
    ConfigError
        If a threshold or the resolution is not a positive/non-negative number.
    LabelError
        If ``labels`` is malformed or has a class index outside ``classes``.
    """
    lab = _check_labels(labels)  # read only: the result is painted anew
    classes = list(classes)
    if not (np.isfinite(resolution) and resolution > 0):
        raise ConfigError(f"resolution must be a positive number of metres, found {resolution}")
    for key, val in (("min_room_area_m2", min_room_area_m2),
                     ("min_door_area_m2", min_door_area_m2),
                     ("max_door_area_m2", 0.0 if max_door_area_m2 is None else max_door_area_m2),
                     ("max_enclosed_area_m2", max_enclosed_area_m2),
                     ("open_border_m", open_border_m)):
        if not (np.isfinite(val) and val >= 0):
            raise ConfigError(f"{key} must be a number >= 0, found {val}")
    if not (np.isfinite(corridor_open_share) and 0 <= corridor_open_share < 1):
        raise ConfigError(f"corridor_open_share must be a number in [0, 1), found {corridor_open_share}")
    if int(max_passes) < 1:
        raise ConfigError(f"max_passes must be >= 1, found {max_passes}")
    if lab.size and lab.max() >= len(classes):
        raise LabelError(f"labels: class index {int(lab.max())} outside the "
                         f"{len(classes)} classes {classes}")
    door = classes.index(door_class) if door_class in classes else -1
    room = classes.index(room_class) if room_class in classes else -1
    corridor = classes.index(corridor_class) if corridor_class in classes else -1
    join_corridors = bool(join_enclosed_corridors) and room >= 0 and corridor >= 0
    join_bands = bool(join_corridor_bands) and room >= 0 and corridor >= 0
    cell_area = float(resolution) ** 2

    # Regions are found once; later passes update the region graph (_relabelled_graph),
    # which gives the same regions as recomputing them from the repainted raster.
    if lab.size == 0:
        return lab.copy()
    ids, n, first, n_cells = _components(lab)
    pairs, border, contacts, _ = _connections(ids, n, contact_points=False)
    wall = _wall_lengths(ids, n) if join_corridors and corridor_open_share > 0 else None
    reg = _RegionGraph(label=lab.ravel()[first].astype(np.int64), n_cells=n_cells,
                       pairs=pairs, border=border, contacts=contacts, wall=wall)
    # Current region (in reg) of every first-pass region.
    current = np.arange(n + 1, dtype=np.int64)

    def paint():
        out = np.empty(ids.shape, dtype=np.int64)
        _paint(ids, current, reg.label, out)
        return out

    for _ in range(int(max_passes)):
        if reg.n == 0:
            return paint()
        area = reg.n_cells * cell_area
        n_nb = np.bincount(reg.pairs.ravel(), minlength=reg.n + 1)[1:]
        is_door = reg.label == door
        small = np.where(is_door, area < min_door_area_m2, area < min_room_area_m2)
        if max_door_area_m2 is not None:
            small |= is_door & (area > max_door_area_m2)
        if max_enclosed_area_m2 > 0:
            small |= _enclosed_pockets(reg, door, area, max_enclosed_area_m2, open_border_m / float(resolution))
        bad = (small | (is_door & (n_nb < 2))) & (n_nb > 0)
        best = _best_neighbour(reg)
        if join_corridors:
            bad |= _enclosed_corridors(reg, door, room, corridor, corridor_open_share, best)
        if join_bands:
            bad |= _corridor_bands(reg, door, room, corridor, best, max_enclosed_area_m2 / cell_area)
        cand = np.flatnonzero(bad) + 1
        if cand.size == 0:
            return paint()
        cand = cand[np.lexsort((cand, reg.n_cells[cand - 1]))]
        new_label = reg.label.copy()
        flipped = np.zeros(reg.n + 1, bool)
        target = np.zeros(reg.n + 1, bool)
        for rid in cand:
            nb = best[rid]
            if target[rid] or flipped[nb]:
                continue
            flipped[rid] = True
            target[nb] = True
            new_label[rid - 1] = reg.label[nb - 1]
        reg, old_to_new = _relabelled_graph(reg, new_label)
        current = old_to_new[current]
    logger.warning("region correction stopped after max_passes=%d passes without converging",
                   max_passes)
    return paint()
