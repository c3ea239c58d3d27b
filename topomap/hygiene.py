"""Map hygiene: which free cells of a map are *places* (DESIGN §9b).

Raw SLAM maps hold free cells that no robot can be in: isolated specks of free pixels in
unknown or occupied space, and fans of laser rays that leaked through windows and gaps into
unknown space. Left in, each speck becomes a graph node and a connected home falls apart
into a hundred components. This stage decides, before anything else looks at the map,
which free cells are places; the rest of the pipeline treats every other free cell as
unknown.

**Where it runs: between ``grid`` and ``raycast``.** Deciding on the map alone is simplest:
the decision needs only the cell states, and once it is made every later stage is
unchanged. Specks and leaks are never cast, classified, relaxed or turned into regions (a
build gets faster, not slower, on maps with big leaks), beams stop at a leaked window as
they would at the closed window the training buildings have, and the number of graph
components equals the number of place components by construction (regions never leave a
place component, and correction only relabels inside one). Running after ``regions``
instead would mean cleaning up regions that leaks had already distorted.

Definitions (``r`` = ``robot_radius_m``, all distances between cell centres):

* A **centre** is a free cell where the robot's disc fits: every occupied, unknown or
  off-map cell is at least ``r + resolution / 2`` away (the disc does not overlap any
  non-free cell, exactly for neighbours along the axes). An opening of clear width ``w``
  has a centre when ``w >= 2 r`` (an odd number of cells wide) or ``w >= 2 r +
  resolution`` (even), so 0.6-0.8 m doors stay passable with r = 0.2 m at 0.025-0.1 m.
* A **reachable component** is an 8-connected component of centres (the robot can drive
  between its cells). Its **footprint** is the set of free cells within ``r`` of one of
  its centres, the space the robot's body sweeps. It counts when its footprint covers at
  least ``min_area_m2`` (default 1 m²): a robot cannot be "in" a smaller place.
* The **places** of a counted component: its footprint; every free cell within ``2 r`` of
  its centres (corners, and cells beside walls, chairs and pillars that the disc cannot
  centre on but a room's floor includes); and every *pocket* touching them, a connected
  piece of the remaining free cells that touches no unknown and no off-map cell (a closet
  behind a narrow opening, the floor between chairs: walled in, so really part of the
  building). The places grow out of the centres through free cells only (breadth first,
  8-connected), so a speck behind a thin wall is never taken, and where two components'
  places meet, the cells of the later one that touch the earlier one are left out, so the
  components stay apart (the robot cannot pass between them).
* An **enclosed space**, a whole free component that touches no unknown and no off-map
  cell, is a place when it covers at least the disc's area (pi r²), even where the disc
  does not fit: no laser sees into a closed space, so it is no SLAM artefact but a
  closed room, closet or shaft of a plan; smaller ones are the free pixels that SLAM noise
  leaves inside thick walls (on the 13 shared SLAM maps none is larger than 0.1 m²).
* Everything else that is free is **not a place**: specks, thin ray fans, and the parts of
  leaks that are bordered by unknown space beyond ``2 r`` from where the robot can be.

``robot_radius_m = 0`` makes every free cell a centre; with ``min_area_m2 = 0`` as well
every free cell is a place (the stage is off).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from topomap._cells import DC8, DR8, neighbour8, union_roots
from topomap._jit import njit, run_chunks
from topomap.errors import ConfigError, MapError
from topomap.grid import FREE, UNKNOWN, Grid

__all__ = ["Places", "find_places", "place_grid", "sq_distance", "disc_fits", "label8", "grow_labels"]

_OFF_MAP = 3  # a state value beyond the map's edge (Grid states are 0, 1, 2)


def _dilate8(mask: np.ndarray) -> np.ndarray:
    """Cells of ``mask`` and their 8-neighbours (3 x 3 binary dilation)."""
    out = mask.copy()
    rows = mask.copy()
    rows[1:] |= mask[:-1]
    rows[:-1] |= mask[1:]
    out |= rows
    out[:, 1:] |= rows[:, :-1]
    out[:, :-1] |= rows[:, 1:]
    return out


@dataclass(frozen=True, eq=False)
class Places:
    """Which free cells are places.

    Attributes
    ----------
    mask : (H, W) ndarray of bool
        The place cells (a subset of the free cells).
    component : (H, W) ndarray of int32
        Reachable component of each place cell, 1..n in raster order of first cells; 0
        elsewhere. Different components are never 8-adjacent.
    n_components : int
        Number of counted reachable components (footprint >= ``min_area_m2``).
    excluded : (H, W) ndarray of bool
        Free cells that are not places.
    """

    mask: np.ndarray
    component: np.ndarray
    n_components: int
    excluded: np.ndarray

    @property
    def n_excluded(self) -> int:
        """Number of free cells that are not places."""
        return int(np.count_nonzero(self.excluded))


@njit(cache=True)
def _grow(owner, allowed, queue):  # pragma: no cover - compiled
    """Breadth-first growth of the labels in ``owner`` (> 0) into ``allowed`` cells with
    owner 0, 8-connected; a cell takes the label of the first wave that reaches it (sources
    are queued in raster order, each dequeued cell gives its label to its 8 neighbours in the
    order of ``DR8``/``DC8``). ``owner`` is updated in place; ``queue`` is int64 scratch of
    ``owner.size`` (allocated by the caller).

    A queued cell is one word, ``row << 32 | column`` (no division to find its row), and the
    cells off the map's border rows and columns skip the bounds tests of their neighbours: on
    the 2050 x 2314 benchmark map ~2.2x faster than flat indices with every neighbour tested
    (the doors' area spaces: 20-24 against 50-51 ms a call), the same queue order. One loop
    for both kinds of cell, not two: the same speed, ~0.05 CPU-s less to compile."""
    H, W = owner.shape
    low = np.int64(0xFFFFFFFF)
    tail = np.int64(0)
    for r in range(H):
        for c in range(W):
            if owner[r, c] > 0:
                # A source none of whose neighbours is an allowed cell without owner gives
                # nothing when it is dequeued (such cells only get fewer): not queued, the other
                # entries keep their order. Most sources are inside their component (the doors'
                # area spaces: all disc centres).
                inner = 0 < r < H - 1 and 0 < c < W - 1
                for k in range(8):
                    rr = r + DR8[k]
                    cc = c + DC8[k]
                    if (inner or (0 <= rr < H and 0 <= cc < W)) and owner[rr, cc] == 0 and allowed[rr, cc]:
                        queue[tail] = (np.int64(r) << 32) | c
                        tail += 1
                        break
    head = np.int64(0)
    while head < tail:
        x = queue[head]
        head += 1
        r = x >> 32
        c = x & low
        o = owner[r, c]
        inner = 0 < r < H - 1 and 0 < c < W - 1  # all 8 neighbours on the map
        for k in range(8):
            rr = r + DR8[k]
            cc = c + DC8[k]
            if (inner or (0 <= rr < H and 0 <= cc < W)) and owner[rr, cc] == 0 and allowed[rr, cc]:
                owner[rr, cc] = o
                queue[tail] = (rr << 32) | cc
                tail += 1


def grow_labels(owner, allowed) -> np.ndarray:
    """Labels ``owner`` ((H, W) int, > 0 on the sources) grown breadth first, 8-connected, into
    the ``allowed`` cells with owner 0: each cell takes the label of the first wave reaching it
    (sources in raster order). Returns a new ``(H, W) int32`` array; the inputs are not modified."""
    out = np.ascontiguousarray(owner, dtype=np.int32).copy()
    _grow(out, np.ascontiguousarray(allowed, dtype=np.bool_), np.empty(max(1, out.size), np.int64))
    return out


_INF = 1 << 40


_SQ_CHUNK = 256  # columns per block of the vertical pass: it walks rows in memory order


@njit(cache=True, nogil=True)
def _sq_distance_cols(feature, out, j_lo, j_hi):  # pragma: no cover - compiled
    """Exact squared Euclidean distance (in cells², between cell centres) from every cell to
    the nearest ``feature`` cell, written to ``out`` (int64; a large value when there is
    none). Felzenszwalb and Huttenlocher's two passes: distances along each column, then the
    lower envelope of parabolas along each row; linear in the cells. This is the first pass,
    over the blocks ``j_lo .. j_hi - 1`` of ``_SQ_CHUNK`` columns; :func:`_sq_distance_rows` the
    second. Serial, without the GIL: :func:`sq_distance` hands chunks to threads."""
    H, W = feature.shape
    big = _INF
    chunk = _SQ_CHUNK
    for j in range(j_lo, j_hi):  # vertical distance to the nearest feature, blocks of columns
        a = j * chunk
        b = min(W, a + chunk)
        for c in range(a, b):
            out[0, c] = 0 if feature[0, c] else big
        for r in range(1, H):
            for c in range(a, b):
                if feature[r, c]:
                    out[r, c] = 0
                else:
                    d = out[r - 1, c]
                    out[r, c] = d + 1 if d < big else big
        for r in range(H - 2, -1, -1):
            for c in range(a, b):
                d = out[r + 1, c] + 1
                if d < out[r, c]:
                    out[r, c] = d


@njit(cache=True, nogil=True)
def _sq_distance_rows(out, r_lo, r_hi, f, v, z):  # pragma: no cover - compiled
    """Second pass of :func:`_sq_distance_cols` over rows ``r_lo .. r_hi - 1``, in place.
    ``f, v`` (int64, W) and ``z`` (float64, W + 1): scratch of the chunk (every row
    overwrites what it reads)."""
    H, W = out.shape
    big = _INF
    for r in range(r_lo, r_hi):
        for c in range(W):
            g = out[r, c]
            f[c] = g * g if g < big else big
        k = -1
        for q in range(W):
            if f[q] >= big:
                continue
            if k < 0:
                k = 0
                v[0] = q
                z[0] = -np.inf
                z[1] = np.inf
                continue
            while True:
                p = v[k]
                s = ((f[q] + q * q) - (f[p] + p * p)) / (2.0 * (q - p))
                if s <= z[k]:
                    k -= 1
                    if k < 0:
                        break
                else:
                    break
            k += 1
            v[k] = q
            z[k] = s if k > 0 else -np.inf
            z[k + 1] = np.inf
        if k < 0:
            for c in range(W):
                out[r, c] = big
            continue
        j = 0
        for q in range(W):
            while z[j + 1] < q:
                j += 1
            p = v[j]
            out[r, q] = (q - p) * (q - p) + f[p]


def disc_fits(blocked, radius_cells: float) -> np.ndarray:
    """``(H, W) bool``: the cells where a disc of ``radius_cells`` (cells) centred on the cell
    overlaps no ``blocked`` cell: every blocked cell is at least ``radius_cells + 1/2`` away
    (Euclidean, between cell centres; exact for neighbours along the axes). The *centres* of
    the module docstring."""
    return sq_distance(blocked) >= (float(radius_cells) + 0.5) ** 2


def sq_distance(feature) -> np.ndarray:
    """``(H, W) int64``: squared distance (cells²) from each cell centre to the nearest
    ``feature`` cell centre; ``2**40`` or more where there is no feature cell at all."""
    feat = np.ascontiguousarray(feature, dtype=np.bool_)
    out = np.empty(feat.shape, dtype=np.int64)
    if feat.size:
        H, W = feat.shape
        run_chunks(lambda lo, hi: _sq_distance_cols(feat, out, lo, hi), (W + _SQ_CHUNK - 1) // _SQ_CHUNK, 1)
        run_chunks(lambda lo, hi: _sq_distance_rows(out, lo, hi, np.empty(W, np.int64), np.empty(W, np.int64),
                                                    np.empty(W + 1, np.float64)), H, 64)
    return out


@njit(cache=True)
def _label8(mask, ids, row_ptr, lo, hi, parent):  # pragma: no cover - compiled
    """8-connected components of ``mask`` into ``ids`` ((H, W) int32 zeros): ids 1..n in
    raster order of first cells (the numbering of ``scipy.ndimage.label``); returns n.

    Over runs of mask cells along the rows, not cells: each run is united with the runs of the
    row above that 8-touch it (columns ``[lo', hi')`` and ``[lo, hi)`` with ``lo' <= hi`` and
    ``lo <= hi'``), in a union-find forest whose roots are the smallest run index of their set
    (:func:`topomap._cells.union_roots`, as :func:`topomap.regions._label_runs_into` does).
    Runs are numbered in raster order, so a component's root is the run holding its first
    cell, and numbering the roots in order is the raster order of first cells. ``row_ptr`` ((H + 1,) int64) and ``lo``, ``hi``,
    ``parent`` (int64, at least the mask's number of runs): scratch of the caller (on the
    2050 x 2314 benchmark map 7-9 ms a call, against 50-90 ms for a breadth-first flood fill)."""
    H, W = mask.shape
    n = 0
    for r in range(H):
        row_ptr[r] = n
        c = 0
        while c < W:
            if not mask[r, c]:
                c += 1
                continue
            a = c
            while c < W and mask[r, c]:
                c += 1
            lo[n] = a
            hi[n] = c
            parent[n] = n
            n += 1
        if r == 0:
            continue
        p = row_ptr[r - 1]
        p_end = row_ptr[r]
        for i in range(p_end, n):
            while p < p_end and hi[p] < lo[i]:
                p += 1  # ends left of run i's left neighbour: no later run reaches it either
            q = p
            while q < p_end and lo[q] <= hi[i]:
                union_roots(parent, i, q)
                q += 1
    row_ptr[H] = n
    # Labels, stored as -id in parent: a run's parent is an earlier run (or itself, a root),
    # already given its component's -id when the loop reaches it.
    k = 0
    for i in range(n):
        j = parent[i]
        if j == i:
            k += 1
            parent[i] = -k
        else:
            parent[i] = parent[j]
    for r in range(H):
        for i in range(row_ptr[r], row_ptr[r + 1]):
            v = np.int32(-parent[i])
            for c in range(lo[i], hi[i]):
                ids[r, c] = v
    return k


def label8(mask) -> tuple[np.ndarray, int]:
    """8-connected components of a bool mask: ``(ids (H, W) int32, n)``, numbered 1..n in
    raster order of their first cells like ``scipy.ndimage.label`` with a 3 x 3 structure."""
    m = np.ascontiguousarray(mask, dtype=np.bool_)
    ids = np.zeros(m.shape, dtype=np.int32)
    if m.ndim != 2 or m.size == 0:
        return ids, 0
    # runs: a mask cell at the start of a row or after a cell off the mask
    n_runs = max(1, int(np.count_nonzero(m[:, 0])) + int(np.count_nonzero(m[:, 1:] > m[:, :-1])))
    n = _label8(m, ids, np.empty(m.shape[0] + 1, np.int64), np.empty(n_runs, np.int64),
                np.empty(n_runs, np.int64), np.empty(n_runs, np.int64))
    return ids, int(n)


@njit(cache=True)
def _union_cells(comp, k, free, r0, r1, c0, c1, rr2, pr, pc):  # pragma: no cover - compiled
    """Free cells of the box within sqrt(rr2) of a cell of component ``k`` (brute force: the
    component is small). ``pr, pc``: int64 scratch of at least the box's cells."""
    n = 0
    for r in range(r0, r1):
        for c in range(c0, c1):
            if comp[r, c] == k:
                pr[n] = r
                pc[n] = c
                n += 1
    count = 0
    for r in range(r0, r1):
        for c in range(c0, c1):
            if not free[r, c]:
                continue
            for i in range(n):
                dr = pr[i] - r
                dc = pc[i] - c
                if dr * dr + dc * dc <= rr2:  # not ** 2: numba compiles its power function per type
                    count += 1
                    break
    return count


@njit(cache=True)
def _renumber(owner, new, out):  # pragma: no cover - compiled
    """Labels 1..n renumbered 1..m in raster order of their first cells into ``out`` ((H, W)
    int32 zeros); returns m, the labels that occur. ``new``: (n + 1,) int32 zeros."""
    H, W = owner.shape
    m = 0
    for r in range(H):
        for c in range(W):
            o = owner[r, c]
            if o > 0:
                if new[o] == 0:
                    m += 1
                    new[o] = m
                out[r, c] = new[o]
    return m


@njit(cache=True)
def _seam(owner, out):  # pragma: no cover - compiled
    """``out`` (a copy of ``owner``) without the cells that are 8-adjacent to a cell of a
    smaller positive label: afterwards no two different labels touch."""
    H, W = owner.shape
    for r in range(H):
        for c in range(W):
            o = owner[r, c]
            if o <= 0:
                continue
            drop = False
            for k in range(8):
                rr, cc, inside = neighbour8(r, c, k, H, W)
                if inside and 0 < owner[rr, cc] < o:
                    drop = True
            if drop:
                out[r, c] = 0
    return out


@njit(cache=True)
def _boxes(ids, box):  # pragma: no cover - compiled
    """Bounding box ``[r0, r1, c0, c1)`` of each id 1..n into the rows of ``box`` ((n + 1, 4)
    int64, each row (H, 0, W, 0) on entry)."""
    H, W = ids.shape
    for r in range(H):
        for c in range(W):
            k = ids[r, c]
            if k > 0:
                box[k, 0] = min(box[k, 0], r)
                box[k, 1] = max(box[k, 1], r + 1)
                box[k, 2] = min(box[k, 2], c)
                box[k, 3] = max(box[k, 3], c + 1)


def _footprint_cells(comp, n, free, footprint, r_cells, min_cells) -> np.ndarray:
    """``(n + 1,) float64``: cells in each component's footprint (free cells within
    ``r_cells`` of one of its centres), exact for every component below ``min_cells``.
    Footprints of different components may overlap (where the disc almost passes between
    them); each counts all of its own cells."""
    # Share the footprint out first (each cell to the first component reaching it): exact
    # for a component whose footprint overlaps no other one, never more than exact, so a
    # component that reaches the threshold this way needs no more work.
    owner = comp.astype(np.int32)
    _grow(owner, footprint, np.empty(owner.size, np.int64))
    cells = np.bincount(owner[footprint], minlength=n + 1).astype(np.float64)
    small = np.flatnonzero(cells < min_cells)
    small = small[small > 0]
    if small.size:
        H, W = comp.shape
        box = np.empty((n + 1, 4), dtype=np.int64)
        box[:] = (H, 0, W, 0)
        _boxes(comp, box)
        R = int(math.ceil(r_cells)) + 1
        for k in small.tolist():
            r0, r1 = max(0, box[k, 0] - R), min(H, box[k, 1] + R)
            c0, c1 = max(0, box[k, 2] - R), min(W, box[k, 3] + R)
            area = (r1 - r0) * (c1 - c0)
            cells[k] = _union_cells(comp, k, free, r0, r1, c0, c1, r_cells * r_cells + 1e-9,
                                    np.empty(area, np.int64), np.empty(area, np.int64))
    return cells


def _check(resolution, robot_radius_m, min_area_m2) -> None:
    if not (isinstance(resolution, (int, float)) and math.isfinite(resolution) and resolution > 0):
        raise MapError(f"resolution must be > 0 metres per cell, found {resolution!r}")
    if not math.isfinite(robot_radius_m) or robot_radius_m < 0:
        raise ConfigError(f"map.robot_radius_m must be >= 0, found {robot_radius_m!r}")
    if not math.isfinite(min_area_m2) or min_area_m2 < 0:
        raise ConfigError(f"map.min_place_area_m2 must be >= 0, found {min_area_m2!r}")


def find_places(state, *, resolution: float, robot_radius_m: float = 0.2, min_area_m2: float = 1.0) -> Places:
    """The free cells that are places for a robot of radius ``robot_radius_m``.

    Parameters
    ----------
    state : (H, W) array_like of uint8
        Cell states ``FREE`` (0), ``OCCUPIED`` (1), ``UNKNOWN`` (2), as :class:`Grid.state`.
    resolution : float
        Metres per cell.
    robot_radius_m : float
        Radius of the robot's disc (m), >= 0.
    min_area_m2 : float
        A reachable component counts when its footprint covers at least this much (m²).

    Returns
    -------
    Places
        See the module docstring for the definitions.

    Notes
    -----
    Two exact Euclidean distance transforms (:func:`sq_distance`), connected-component
    labellings (:func:`label8`) and breadth-first growth, all on the bounding box
    of the free cells: linear in the cells of that box.
    """
    st = np.asarray(state)
    if st.ndim != 2:
        raise MapError(f"state must be a 2-D array of cell states, found shape {st.shape}")
    res = float(resolution)
    r = float(robot_radius_m)
    _check(res, r, float(min_area_m2))
    H, W = st.shape
    free_all = st == FREE
    mask = np.zeros((H, W), dtype=bool)
    component = np.zeros((H, W), dtype=np.int32)
    if not free_all.any():
        return Places(mask, component, 0, free_all & ~mask)

    # Work on the free cells' bounding box and the ring of cells around it, with off-map
    # cells beyond the map's edge: they are not free (the disc never leaves the map) and
    # count as unknown.
    rows = np.flatnonzero(free_all.any(axis=1))
    cols = np.flatnonzero(free_all.any(axis=0))
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    pad = 1
    box = np.pad(st, pad, constant_values=_OFF_MAP)[r0:r1 + 2 * pad, c0:c1 + 2 * pad]
    free = box == FREE
    open_side = (box == UNKNOWN) | (box == _OFF_MAP)

    r_cells = r / res
    centre = disc_fits(~free, r_cells)
    comp, n = label8(centre)
    to_centre = sq_distance(centre)
    footprint = free & (to_centre <= r_cells**2 + 1e-9)
    reach = free & (to_centre <= (2.0 * r_cells) ** 2 + 1e-9)

    # Pockets: pieces of the other free cells that touch no unknown / off-map cell.
    rest = free & ~reach
    pieces, n_pieces = label8(rest)
    near_open = _dilate8(open_side)
    if n_pieces:
        good = np.ones(n_pieces + 1, dtype=bool)  # (repeated ids in a fancy assignment: fine, no np.unique)
        good[pieces[near_open & rest]] = False
        good[0] = False
        allowed = reach | good[pieces]
    else:
        allowed = reach

    min_cells = (float(min_area_m2) - 1e-9) / (res * res)
    keep = _footprint_cells(comp, n, free, footprint, r_cells, min_cells) >= min_cells
    keep[0] = False

    owner = np.where(keep, np.arange(n + 1), 0).astype(np.int32)[comp]  # one gather of the ids kept
    _grow(owner, allowed, np.empty(owner.size, np.int64))
    seamed = owner.copy()
    _seam(owner, seamed)
    if np.array_equal(seamed, owner):
        n_owner = n  # every owner's cells are connected (grown from connected centres)
    else:
        # What the seam cut off from its component's centres is no place; the rest of an
        # owner may be in several pieces now, each its own component.
        pieces, n_owner = label8(seamed > 0)
        has_centre = np.zeros(n_owner + 1, dtype=bool)
        has_centre[pieces[centre & (seamed > 0)]] = True
        has_centre[0] = False
        owner = np.where(has_centre[pieces], pieces, 0).astype(np.int32)
    # Enclosed spaces: whole free components that touch no unknown and no off-map cell and
    # cover at least the disc's area are places too, whether or not the disc fits.
    others = free & (owner == 0)
    spaces, n_spaces = label8(others)
    if n_spaces:
        shut = np.ones(n_spaces + 1, dtype=bool)
        shut[spaces[(near_open | _dilate8(owner > 0)) & others]] = False  # open, or part of a place
        # Only the few cells of ``others`` have a space: counted and painted there alone.
        at = spaces[others]
        shut &= np.bincount(at, minlength=n_spaces + 1) >= math.pi * r_cells * r_cells
        shut[0] = False
        owner[others] = np.where(shut[at], at + n_owner, owner[others])  # (owner: this function's own array)
        n_owner += n_spaces
    # Number the components 1..n in raster order of their first cells.
    ids = np.zeros(owner.shape, dtype=np.int32)
    n_ids = _renumber(owner, np.zeros(n_owner + 1, dtype=np.int32), ids)
    component[r0:r1, c0:c1] = ids[pad:-pad, pad:-pad]
    mask = component > 0
    return Places(mask, component, int(n_ids), free_all & ~mask)


def place_grid(grid: Grid, places: Places) -> Grid:
    """``grid`` with every free cell that is no place made unknown (a new Grid, same meta):
    the map the later stages see."""
    if places.mask.shape != grid.shape:
        raise MapError(f"{grid.meta.source}: places {places.mask.shape} do not match the map {grid.shape}")
    if not places.excluded.any():
        return grid
    state = np.where(places.excluded, np.uint8(UNKNOWN), grid.state).astype(np.uint8)
    return Grid(state, grid.meta)


@njit(cache=True)  # serial: once per build (see topomap/_jit.py)
def _extent(ids, count, sum_r, sum_c, far):  # pragma: no cover - compiled
    """``far[i]``: the largest squared distance (cells²) of a cell of component i of ``ids``
    (> 0) from the component's centroid (0 from the start); ``count``, ``sum_r``, ``sum_c``:
    zeroed scratch of the same length (one pass for the centroids, one for the distances,
    instead of numpy's gathered copies and ``np.maximum.at`` over every blocking cell)."""
    H, W = ids.shape
    for r in range(H):
        for c in range(W):
            i = ids[r, c]
            if i > 0:
                count[i] += 1.0
                sum_r[i] += np.float64(r)
                sum_c[i] += np.float64(c)
    for i in range(1, count.shape[0]):
        if count[i] > 0:
            sum_r[i] /= count[i]
            sum_c[i] /= count[i]
    for r in range(H):
        for c in range(W):
            i = ids[r, c]
            if i > 0:
                dr = np.float64(r) - sum_r[i]
                dc = np.float64(c) - sum_c[i]
                far[i] = max(far[i], dr * dr + dc * dc)


def free_standing(blocking, *, resolution: float, max_diameter_m: float) -> np.ndarray:
    """Blocking cells of small free-standing objects: ``(H, W) bool``.

    An object is an 8-connected component of ``blocking`` that touches no edge of the map and
    fits in a disc of diameter ``max_diameter_m`` about its centroid (every cell centre within
    half of it; the test turns with the map). Walls are joined to each other and to the
    outside of a building, so a component this small that stands alone is furniture, a
    pillar or clutter inside a space (``max_diameter_m`` 0: none).
    """
    blk = np.ascontiguousarray(blocking, dtype=np.bool_)
    out = np.zeros(blk.shape, dtype=np.bool_)
    if max_diameter_m <= 0 or not blk.any():
        return out
    ids, n = label8(blk)
    if n == 0:
        return out
    far = np.zeros(n + 1)
    _extent(ids, np.zeros(n + 1), np.zeros(n + 1), np.zeros(n + 1), far)
    half = 0.5 * float(max_diameter_m) / float(resolution)
    small = far <= half * half
    edge = np.unique(np.concatenate([ids[0], ids[-1], ids[:, 0], ids[:, -1]]))
    small[edge] = False
    small[0] = False
    return small[ids]


@njit(cache=True)
def _voronoi_line(ri, ci, d, fixed, n, f, g):  # pragma: no cover - compiled
    """One line of :func:`_feature_transform`: along the rows of column ``fixed`` (``d`` 0) or
    the columns of row ``fixed`` (``d`` 1), each of the ``n`` cells takes the nearest of the
    line's current features (``ri >= 0``). ``f`` ((n, 2) int64) and ``g`` ((n,) int64):
    scratch."""
    o = 1 - d
    for ii in range(n):
        if d == 0:
            f[ii, 0] = ri[ii, fixed]
            f[ii, 1] = ci[ii, fixed]
        else:
            f[ii, 0] = ri[fixed, ii]
            f[ii, 1] = ci[fixed, ii]
    l = -1
    for ii in range(n):
        if f[ii, 0] < 0:
            continue
        fd = f[ii, d]
        t = f[ii, o] - fixed
        wr = t * t
        while l >= 1:
            i1 = g[l]
            i2 = g[l - 1]
            f1 = f[i1, d]
            a = f1 - f[i2, d]
            b = fd - f1
            c = a + b
            tu = f[i2, o] - fixed
            tv = f[i1, o] - fixed
            if c * (tv * tv) - b * (tu * tu) - a * wr - a * b * c <= 0:
                break
            l -= 1
        l += 1
        g[l] = ii
    last = l
    if last < 0:
        return
    l = 0
    for ii in range(n):
        t0 = f[g[l], d] - ii
        t1 = f[g[l], o] - fixed
        d1 = t0 * t0 + t1 * t1
        while l < last:
            s0 = f[g[l + 1], d] - ii
            s1 = f[g[l + 1], o] - fixed
            d2 = s0 * s0 + s1 * s1
            if d1 <= d2:
                break
            d1 = d2
            l += 1
        k = g[l]
        if d == 0:
            ri[ii, fixed] = f[k, 0]
            ci[ii, fixed] = f[k, 1]
        else:
            ri[fixed, ii] = f[k, 0]
            ci[fixed, ii] = f[k, 1]


@njit(cache=True, nogil=True)  # nogil: pipeline.segments_of_nodes runs beside the graph
def _feature_transform(feature, ri, ci, f, g):  # pragma: no cover - compiled
    """Row and column (``ri, ci``, (H, W) int32; ``ci`` zeros on entry) of a nearest
    ``feature`` cell of every cell. Maurer, Qi and Raghavan's linear-time transform, step for
    step as ``scipy.ndimage.distance_transform_edt(~feature, return_indices=True)`` runs it
    (columns first, then rows; ties to the feature first in the line), so that it picks the
    same cell among equally near ones. ``f`` ((max(H, W), 2) int64), ``g`` ((max(H, W),)
    int64): scratch. Every quantity is an integer (exact, unlike scipy's doubles, which are
    exact for these magnitudes too)."""
    H, W = feature.shape
    for c in range(W):
        for r in range(H):
            if feature[r, c]:
                ri[r, c] = r
                ci[r, c] = c
            else:
                ri[r, c] = -1
        _voronoi_line(ri, ci, np.int64(0), c, H, f, g)  # int64, not a literal: one compile for both
    for r in range(H):
        _voronoi_line(ri, ci, np.int64(1), r, W, f, g)


def nearest_cells(feature) -> tuple[np.ndarray, np.ndarray]:
    """``(rows, cols)``, (H, W) int32: a nearest ``feature`` cell (Euclidean, cell centres) of
    every cell, the one ``scipy.ndimage.distance_transform_edt(~feature, return_indices=True)``
    returns (ties alike); -1 rows everywhere when there is no feature cell. Without importing
    ``scipy.ndimage`` (~0.3 s of the command that needs it)."""
    feat = np.ascontiguousarray(feature, dtype=np.bool_)
    H, W = feat.shape
    ri = np.empty((H, W), np.int32)
    ci = np.zeros((H, W), np.int32)
    if feat.size:
        n = max(H, W)
        _feature_transform(feat, ri, ci, np.empty((n, 2), np.int64), np.empty(n, np.int64))
    return ri, ci
