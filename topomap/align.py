"""Pose normalisation (issue 16): build a rotated map in the frame of its own walls.

SLAM maps come rotated by whatever angle the SLAM run chose, while buildings are mostly
rectilinear, and the classifier, the door test and the region rules all work best on walls
along the grid's axes (the training buildings are drawn that way, and a wall at 17° is a
staircase of cells whose jagged faces the scans and the door lines see). So ``build``
estimates the map's dominant wall direction modulo 90°, and when it is clearly off the axes
(``map.align: auto``; ``off``, the default, since ``auto`` did not gain in
``benchmarks/invariance.py`` (README); or a fixed direction in degrees) it resamples
the map into a frame where those walls are axis-aligned, runs the pipeline there, and
carries the answer back to the original grid. Three steps, each a function here.

**1. The direction** (:func:`estimate_direction`), by projection profiles, the classic skew
estimate of scanned documents. The points are the boundary cells of the places (free cells a
robot reaches, after :mod:`topomap.hygiene`, so specks and ray leaks are gone; a boundary cell
is a place with a non-place 4-neighbour), at most :data:`MAX_BOUNDARY_CELLS` of them (an even
subsample). For a frame turned by a, the points are projected on its two axes and binned; the
frame's score is the sum of the squared bin counts, large when many points share lines of the
frame, as the faces of walls along it do. A frame and the one turned by 90° score alike, so the
search runs over [-45°, 45°): every 2° with 8-cell bins (a 20 m wall 1° off still falls into
one or two bins), then ±2° about the best every 0.25° with 2-cell bins, then ±0.3° every 0.025°
with 1-cell bins, and the vertex of the parabola through the best score and its neighbours.
Hand-made rectilinear plans drawn at 0-89° come out within 0.01° (0.16° at 0°: the parabola
over the exact peak), in 3-40 ms (12 ms on a 1568 x 1056 SLAM map). A map has a **clear
direction** when the best frame scores at least :data:`MIN_PEAK_RATIO` (1.5) times the median
frame of the first pass (both with 1-cell bins): frames that walls do not follow score as
randomly placed points do, so a map whose walls follow one frame stands out however noisy its
walls, while a round building, pure noise, or walls at every angle score alike in every frame
(measured 1.06-1.22 for noise, a disc and a ring; 1.5-18 for the shared plans and SLAM maps).
Fewer than :data:`MIN_BOUNDARY_CELLS` boundary cells: no direction. Tried first and dropped:
a magnitude-weighted histogram of gradient orientations (a derivative of Gaussian of one cell)
folded modulo 90°, with a circular mean about its peak: local gradients of a staircase of cells
snap to the axes and the diagonals (a plan at 1° came out at 0.23°, at 15° at 7.6°; errors up to
7.4°), and a disc's boundary scored as "clear" (peak 4.4 times the mean).

**2. The resampler** (:func:`rotate_grid`). The map is turned by minus that direction about
its centre; every cell of the new frame takes the state of 3 x 3 sample points spread evenly
over it, mapped back into the source grid (the source cell holding each point), with
occupied > unknown > free: one occupied sample makes it occupied, else one unknown (or
off-map) sample makes it unknown. So walls cannot open: the samples of all cells form one
lattice of spacing 1/3 cell, and a 4-connected chain of source wall cells (the thinnest wall
that closes a room against 8-connected free cells) contains a band of half a cell on each side
of the polyline through its cell centres, wider than the lattice's diagonal sqrt(2)/3, so the
lattice points inside it are 4-connected and so are the new cells holding them (two samples
per cell and axis would not guarantee it). Walls grow by 2/3 of a cell on average and doors
narrow by as much. ``samples=1`` is the other rule tried: the source cell under each new
centre, then every 2 x 2 checkerboard of two blocking and two free cells closed by making one
free cell blocking (a band one cell wide holds an 8-connected chain of cell centres, and the
closing makes it 4-connected), which keeps walls and doors at their width; it split a room
of the hand-made test plan at 17° (tests/test_align.py) and gained nothing on the benchmark
(README). The new grid holds the whole map: its box is the one of the rotated free cells (with
``map.unknown_blocks_beams: false`` the rotated known cells, since beams then cross unknown
space) grown by a margin of :data:`MARGIN` cells of unknown; nothing a scan sees is cut.

**3. Back to the original grid** (:func:`carry_back`). Each original place cell takes the
answer of the new cell under its centre (labels, histograms z, confidence, region id); a
place cell whose new cell is not free (a wall grew over it) takes that of the nearest cell
that got one, breadth first through the place cells (8-connected, so never across a wall),
and only a place component with no such cell at all takes the Euclidean nearest. Regions are
the region ids carried back, not the labels re-split: two regions of one class that the
pipeline kept apart (``region_classes.merge: false``) stay apart. A piece of a region that
the carrying cut off from its larger part (a region one cell wide where the frames' cells
do not match one to one) joins the region around it the same breadth-first way; two regions
that touch on the original grid but never met in the new frame (a thin link that resampling
closed, so they lie in two free components there) were never weighed against each other
there and, of one class, become one, and a
region that was an island there (no neighbour at all, so the correction could not weigh it)
joins the neighbour it shares most border with here (rule 1 of the correction); then the
regions are renumbered in raster order and their connections found on the original grid, and
:mod:`topomap.graph` builds the graph there: nodes on cells of their own region, world
coordinates, outlines and door lengths of the original map, the overlay drawn on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from topomap._jit import njit
from topomap.config import parse_align
from topomap.grid import FREE, UNKNOWN, Grid

__all__ = ["Alignment", "CarriedBack", "Direction", "MIN_ANGLE_DEG", "align_summary", "boundary_cells",
           "carry_back", "choose_angle", "estimate_direction", "parse_align", "rotate_grid", "source_map"]

#: ``map.align: auto`` resamples only when the direction is more than this off the axes (°;
#: the default of ``map.align_min_deg``).
MIN_ANGLE_DEG = 2.0
#: A clear direction: the best frame's profile score at least this many times the median frame's.
MIN_PEAK_RATIO = 1.5
#: Fewer boundary cells than this: no direction.
MIN_BOUNDARY_CELLS = 100
#: At most this many boundary cells enter the estimate (an even subsample beyond it).
MAX_BOUNDARY_CELLS = 20_000
#: Cells of unknown around the rotated map's box.
MARGIN = 3

#: The search: (half-width of the angles tried (°; 45: all), their step (°), the profile's bin (cells)).
_LEVELS = ((45.0, 2.0, 8.0), (2.0, 0.25, 2.0), (0.3, 0.025, 1.0))
_SAMPLES = 3  # samples per cell and axis in the resampler (1: the centre and the diagonal closing)


@dataclass(frozen=True)
class Direction:
    """The dominant wall direction of a map, modulo 90°.

    ``angle_deg`` in (-45, 45]: walls run at this angle counter-clockwise from the map's
    +x axis (and at it + 90°); ``peak_ratio`` the histogram peak over its mean; ``clear``
    whether the map has a clear direction (see the module docstring); ``n_cells`` boundary
    cells used."""

    angle_deg: float
    peak_ratio: float
    clear: bool
    n_cells: int


def _profile_scores(x, y, angles, bin_cells: float, fine_bin: float | None = None):
    """For each angle a (°), the sum of squared counts of the points' projections on the axes
    of a frame turned by a, binned by ``bin_cells``: large when many points share lines of
    that frame. With ``fine_bin`` also the same scores for that bin."""
    out = np.empty(len(angles))
    fine = np.empty(len(angles))
    for k, a in enumerate(angles):
        t = math.radians(float(a))
        cs, sn = math.cos(t), math.sin(t)
        total = total_fine = 0.0
        for p in (x * cs + y * sn, y * cs - x * sn):
            p = p - p.min()
            h = np.bincount(np.floor(p / bin_cells).astype(np.int64))
            total += float(np.dot(h, h))
            if fine_bin is not None:
                h = np.bincount(np.floor(p / fine_bin).astype(np.int64))
                total_fine += float(np.dot(h, h))
        out[k] = total
        fine[k] = total_fine
    return (out, fine) if fine_bin is not None else out


def boundary_cells(free: np.ndarray) -> np.ndarray:
    """``(H, W) bool``: free cells with a 4-neighbour that is not free (or off the map)."""
    f = np.asarray(free, dtype=bool)
    inner = np.zeros_like(f)
    if f.shape[0] > 2 and f.shape[1] > 2:
        inner[1:-1, 1:-1] = f[:-2, 1:-1] & f[2:, 1:-1] & f[1:-1, :-2] & f[1:-1, 2:] & f[1:-1, 1:-1]
    return f & ~inner


def estimate_direction(free) -> Direction:
    """The dominant direction of the boundary of ``free`` ((H, W) bool), see the module docstring.

    Returns a :class:`Direction`; ``clear`` is false (and ``angle_deg`` 0) without a clear one.
    """
    f = np.ascontiguousarray(free, dtype=bool)
    if f.ndim != 2:
        raise ValueError(f"free must be 2-D, found shape {f.shape}")
    rr, cc = np.nonzero(boundary_cells(f))
    n = int(rr.size)
    if n < MIN_BOUNDARY_CELLS:
        return Direction(0.0, 0.0, False, n)
    if n > MAX_BOUNDARY_CELLS:
        step = -(-n // MAX_BOUNDARY_CELLS)
        rr, cc = rr[::step], cc[::step]
    x = cc + 0.5
    y = -(rr + 0.5)  # image rows grow downwards, y upwards
    centre, background, peak = 0.0, 0.0, 0.0
    finest = _LEVELS[-1][2]
    for half, step, bin_cells in _LEVELS:
        if half >= 45.0:
            angles = np.arange(-45.0, 45.0, step)
            sc, sc_fine = _profile_scores(x, y, angles, bin_cells, finest)
            # The frames a map's walls do not follow: the median over all frames, with the
            # finest bins (the peak's too).
            background = float(np.median(sc_fine))
        else:
            angles = centre + np.arange(-half, half + step / 2, step)
            sc = _profile_scores(x, y, angles, bin_cells)
        k = int(np.argmax(sc))
        peak = float(sc[k])
        centre = float(angles[k])
        if half < 45.0 and 0 < k < len(sc) - 1:  # the vertex of the parabola through 3 scores
            d = sc[k - 1] - 2.0 * sc[k] + sc[k + 1]
            if d < 0:
                centre += 0.5 * step * (sc[k - 1] - sc[k + 1]) / d
    ratio = peak / background if background > 0 else 0.0
    angle = float(np.mod(centre + 45.0, 90.0) - 45.0)
    if angle == -45.0:
        angle = 45.0
    clear = ratio >= MIN_PEAK_RATIO
    return Direction(round(angle, 4) if clear else 0.0, round(ratio, 4), bool(clear), int(rr.size))


def choose_angle(free, setting, *, min_angle_deg: float = MIN_ANGLE_DEG) -> tuple[float, Direction | None]:
    """The wall direction to align (degrees in (-45, 45]; 0: build as given) for ``map.align``
    = ``setting``, and the estimate (``None`` unless ``auto``). ``auto``: the estimate's angle
    when the direction is clear and more than ``min_angle_deg`` off the axes; a number: that
    direction (modulo 90°), whatever the map."""
    setting = parse_align(setting)
    if setting == "off":
        return 0.0, None
    if setting == "auto":
        est = estimate_direction(free)
        if est.clear and abs(est.angle_deg) > min_angle_deg:
            return float(est.angle_deg), est
        return 0.0, est
    a = float(np.mod(float(setting) + 45.0, 90.0) - 45.0)
    return (45.0 if a == -45.0 else a), None


@dataclass(frozen=True, eq=False)
class Alignment:
    """A grid turned into the frame of its walls, and how to get back.

    ``grid`` the new grid (same resolution); ``angle_deg`` the wall direction it removes (the
    map was turned by minus it); ``shape`` the original grid's shape. ``forward`` maps source
    continuous (row, col) (0 at the top-left corner, cell centres at +0.5) to the new grid's:
    ``R = a[0] r + a[1] c + a[2]``, ``C = a[3] r + a[4] c + a[5]``; ``inverse`` the other way."""

    grid: Grid
    angle_deg: float
    shape: tuple[int, int]
    forward: tuple[float, ...]
    inverse: tuple[float, ...]


@njit(cache=True, nogil=True)
def _resample(state, out, inv, k):  # pragma: no cover - compiled
    """``out[i, j]``: the state of the k x k samples of new cell (i, j) mapped into ``state``
    by the affine ``inv`` (6 floats), occupied > unknown (also off the map) > free."""
    H, W = state.shape
    Ho, Wo = out.shape
    a0, a1, a2, a3, a4, a5 = inv[0], inv[1], inv[2], inv[3], inv[4], inv[5]
    for i in range(Ho):
        for j in range(Wo):
            best = 0  # 0 free, 1 unknown, 2 occupied
            for s in range(k):
                R = i + (s + 0.5) / k
                for t in range(k):
                    C = j + (t + 0.5) / k
                    r = a0 * R + a1 * C + a2
                    c = a3 * R + a4 * C + a5
                    ri = int(math.floor(r))
                    ci = int(math.floor(c))
                    if ri < 0 or ri >= H or ci < 0 or ci >= W:
                        v = 1
                    else:
                        st = state[ri, ci]
                        v = 2 if st == 1 else (1 if st == 2 else 0)
                    if v > best:
                        best = v
                    if best == 2:
                        break
                if best == 2:
                    break
            out[i, j] = 1 if best == 2 else (2 if best == 1 else 0)


@njit(cache=True, nogil=True)
def _close_diagonals(out):  # pragma: no cover - compiled
    """Where two blocking cells meet only at a corner with free cells on the other diagonal
    (a 2 x 2 checkerboard), the free cell of the pair on the right takes the blocking state
    (occupied when either blocking cell is), so free space never passes through a wall
    diagonally. Row by row, top to bottom, each block after the ones it overlaps above and
    to its left; returns the number of cells changed."""
    H, W = out.shape
    n = 0
    for i in range(H - 1):
        for j in range(W - 1):
            a = out[i, j]
            b = out[i, j + 1]
            c = out[i + 1, j]
            d = out[i + 1, j + 1]
            if a != 0 and d != 0 and b == 0 and c == 0:
                out[i, j + 1] = 1 if (a == 1 or d == 1) else 2
                n += 1
            elif b != 0 and c != 0 and a == 0 and d == 0:
                out[i + 1, j + 1] = 1 if (b == 1 or c == 1) else 2
                n += 1
    return n


def rotate_grid(grid: Grid, angle_deg: float, *, unknown_blocks_beams: bool = True,
                samples: int | None = None) -> Alignment:
    """``grid`` turned by ``-angle_deg`` (so walls at ``angle_deg`` become axis-aligned), as an
    :class:`Alignment`; see the module docstring for the sampling rule and the box."""
    state = np.ascontiguousarray(grid.state, dtype=np.uint8)
    H, W = state.shape
    a = math.radians(-float(angle_deg))  # counter-clockwise as drawn
    cs, sn = math.cos(a), math.sin(a)
    keep = state == FREE if unknown_blocks_beams else state != UNKNOWN
    rr, cc = np.nonzero(keep)
    if rr.size == 0:
        rr, cc = np.array([0, H - 1]), np.array([0, W - 1])
    # x = c - W/2, y = H/2 - r; x' = cs x - sn y, y' = sn x + cs y; R' = -y', C' = x'.
    yr, xc = H / 2.0 - (rr + 0.5), (cc + 0.5) - W / 2.0
    Rp = -(sn * xc + cs * yr)
    Cp = cs * xc - sn * yr
    R0 = math.floor(float(Rp.min()) - 0.5) - MARGIN
    C0 = math.floor(float(Cp.min()) - 0.5) - MARGIN
    Ho = int(math.ceil(float(Rp.max()) + 0.5)) + MARGIN - R0
    Wo = int(math.ceil(float(Cp.max()) + 0.5)) + MARGIN - C0
    # forward: R = -(sn (c - W/2) + cs (H/2 - r)) - R0 = cs r - sn c + (sn W/2 - cs H/2 - R0)
    #          C = cs (c - W/2) - sn (H/2 - r) - C0 = sn r + cs c + (-cs W/2 - sn H/2 - C0)
    fwd = (cs, -sn, sn * W / 2.0 - cs * H / 2.0 - R0, sn, cs, -cs * W / 2.0 - sn * H / 2.0 - C0)
    # inverse of the rotation part [[cs, -sn], [sn, cs]] is [[cs, sn], [-sn, cs]]
    br, bc = -fwd[2], -fwd[5]
    inv = (cs, sn, cs * br + sn * bc, -sn, cs, -sn * br + cs * bc)
    out = np.empty((Ho, Wo), dtype=np.uint8)
    k = _SAMPLES if samples is None else int(samples)
    _resample(state, out, np.array(inv, dtype=np.float64), k)
    if k == 1:
        _close_diagonals(out)
    new = Grid(out, grid.meta)
    return Alignment(grid=new, angle_deg=float(angle_deg), shape=(H, W), forward=fwd, inverse=inv)


@njit(cache=True, nogil=True)
def _source_cells(rows, cols, fwd, free_new, out):  # pragma: no cover - compiled
    """``out[k]``: flat index + 1 of the new cell under the centre of original cell
    (rows[k], cols[k]) when it is free in ``free_new``, else 0."""
    Ho, Wo = free_new.shape
    for k in range(rows.shape[0]):
        r = rows[k] + 0.5
        c = cols[k] + 0.5
        R = int(math.floor(fwd[0] * r + fwd[1] * c + fwd[2]))
        C = int(math.floor(fwd[3] * r + fwd[4] * c + fwd[5]))
        if 0 <= R < Ho and 0 <= C < Wo and free_new[R, C]:
            out[k] = R * Wo + C + 1
        else:
            out[k] = 0


def _fill(owner: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``owner`` (> 0 on sources) grown breadth first through ``mask`` (8-connected); cells of
    ``mask`` it cannot reach take the Euclidean nearest source's value."""
    from topomap.hygiene import grow_labels, nearest_cells

    out = grow_labels(owner, mask)
    left = mask & (out == 0)
    if left.any() and (out > 0).any():
        ri, ci = nearest_cells(out > 0)
        out[left] = out[ri[left], ci[left]]
    return out


def source_map(alignment: Alignment, places: np.ndarray, free_new: np.ndarray) -> np.ndarray:
    """``(H, W) int32``: for every original place cell the flat index + 1 of the new cell whose
    answer it takes (0 off the places, and where no new cell is free at all)."""
    places = np.asarray(places, dtype=bool)
    rows, cols = np.nonzero(places)
    src = np.zeros(rows.size, dtype=np.int32)
    _source_cells(rows.astype(np.int64), cols.astype(np.int64), np.array(alignment.forward, dtype=np.float64),
                  np.ascontiguousarray(free_new, dtype=np.bool_), src)
    owner = np.zeros(places.shape, dtype=np.int32)
    owner[rows, cols] = src
    if not (owner > 0).any():
        return owner
    return _fill(owner, places)


@dataclass(frozen=True, eq=False)
class CarriedBack:
    """The pipeline's rasters on the original grid (see :func:`carry_back`)."""

    z: np.ndarray
    raw_labels: np.ndarray
    relaxed_labels: np.ndarray
    labels: np.ndarray
    corrected_labels: np.ndarray
    confidence: np.ndarray
    regions: object


def carry_back(alignment: Alignment, places: np.ndarray, *, z, raw_labels, relaxed_labels, labels,
               corrected_labels, confidence, regions) -> CarriedBack:
    """The answer on the new grid (rasters of its shape, its :class:`topomap.regions.Regions`)
    on the original grid's place cells ``places`` ((H, W) bool); see the module docstring."""
    from topomap.regions import Regions, _connections, _label_components

    places = np.asarray(places, dtype=bool)
    src = source_map(alignment, places, np.asarray(labels) >= 0)
    ids_new = np.ascontiguousarray(regions.ids, dtype=np.int32).ravel()
    have = src > 0
    ids = np.zeros(places.shape, dtype=np.int32)
    ids[have] = ids_new[src[have] - 1]
    comp, n, first = _label_components(ids.astype(np.int64) - 1)
    if n > len(np.unique(ids[have])):
        # Pieces of a region cut off from its largest piece join the region around them.
        size = np.bincount(comp.ravel(), minlength=n + 1)
        of = ids.ravel()[first]  # the new-grid region of each piece
        order = np.lexsort((-size[1:], of))  # by region, largest piece first
        keep = np.zeros(n + 1, dtype=bool)
        keep[1 + order[np.r_[True, of[order][1:] != of[order][:-1]]]] = True
        cut = have & ~keep[comp]
        owner = np.where(have & keep[comp], src, 0).astype(np.int32)
        from topomap.hygiene import grow_labels

        grown = grow_labels(owner, cut)
        src = np.where(cut & (grown > 0), grown, src)
        ids[have] = ids_new[src[have] - 1]
        comp, n, first = _label_components(ids.astype(np.int64) - 1)
    label_new = np.asarray(regions.label, dtype=np.int64)
    of = ids.ravel()[first]  # the new-grid region of each region here
    region_label = label_new[of - 1] if n else np.zeros(0, np.int64)
    pairs, border, contacts, contact = _connections(comp, n)
    if pairs.shape[0]:
        # Regions that touch here but never met in the new frame (a thin link that resampling
        # closed, a sliver cut in two) were never weighed against each other there: of one
        # class, they are one region.
        a, b = pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)
        m = int(regions.n) + 1
        lo, hi = np.minimum(of[a - 1], of[b - 1]), np.maximum(of[a - 1], of[b - 1])
        met = np.isin(lo * m + hi, regions.pairs[:, 0].astype(np.int64) * m + regions.pairs[:, 1])
        # (only across walls: two rooms that a doorway kept apart there did not meet either,
        # but they lie in one free component of the new frame)
        from topomap.hygiene import label8

        space_new, _ = label8(np.asarray(labels) >= 0)
        space_of = np.zeros(m, dtype=np.int64)
        on = np.asarray(regions.ids) > 0
        space_of[np.asarray(regions.ids)[on]] = space_new[on]
        apart = space_of[of[a - 1]] != space_of[of[b - 1]]
        join = ~met & apart & (region_label[a - 1] == region_label[b - 1])
        # A region that was an island in the new frame (no neighbour at all there: a passage
        # that resampling closed cut it off, so the correction could not weigh it) joins the
        # neighbour it shares most border with here, as rule 1 of the correction would.
        island = np.ones(m, dtype=bool)
        island[regions.pairs.ravel()] = False
        alone = island[of]  # per region here
        if alone.any():
            from topomap.regions import border_length

            length = border_length(border, contacts) + 1e-6 * contacts  # ties: more contacts
            ends = np.concatenate([a, b])
            others = np.concatenate([b, a])
            # a neighbour that is no island itself first (two islands side by side would only
            # join each other)
            score = np.concatenate([length, length]) + 1e9 * ~alone[others - 1]
            order = np.lexsort((-score, ends))  # by region, longest border first
            first_of = np.r_[True, ends[order][1:] != ends[order][:-1]]
            best_pair = np.zeros(n + 1, dtype=np.int64) - 1
            best_pair[ends[order][first_of]] = order[first_of] % a.size
            pick = best_pair[1:][alone]
            has = pick >= 0
            join[pick[has]] = True
            # the island takes its neighbour's class (the joined set keeps its smallest id's)
            isl = np.flatnonzero(alone)[has] + 1
            other = np.where(a[pick[has]] == isl, b[pick[has]], a[pick[has]])
            region_label = region_label.copy()
            region_label[isl - 1] = region_label[other - 1]
        if join.any():
            from topomap.regions import _joined_ids

            old_to_new, n, roots = _joined_ids(n, a, b, join)
            comp = old_to_new[comp].astype(np.int32)
            region_label = region_label[roots - 1]
            pairs, border, contacts, contact = _connections(comp, n)
    n_cells = np.bincount(comp.ravel(), minlength=n + 1)[1:].astype(np.int64)
    reg = Regions(ids=comp, label=region_label, n_cells=n_cells, pairs=pairs, border=border, contacts=contacts,
                  contact_rc=contact)
    idx = src[have] - 1

    def raster(a, fill):
        # (H', W', ...) on the new grid -> (H, W, ...) here, ``fill`` off the place cells
        a = np.asarray(a)
        out = np.full(places.shape + a.shape[2:], fill, dtype=a.dtype)
        out[have] = a.reshape(-1, *a.shape[2:])[idx]
        return out

    final = np.full(places.shape, -1, dtype=np.asarray(labels).dtype)
    final[comp > 0] = region_label[comp[comp > 0] - 1]
    return CarriedBack(
        z=raster(z, 0),
        raw_labels=raster(raw_labels, -1),
        relaxed_labels=raster(relaxed_labels, -1),
        labels=final,
        corrected_labels=raster(corrected_labels, -1),
        confidence=raster(confidence, 0.0),
        regions=reg,
    )


def align_summary(setting, angle: float, est: Direction | None) -> dict:
    """The graph attribute ``align``: the setting, the direction used, the estimate."""
    s = parse_align(setting)
    out = {"setting": s if isinstance(s, str) else float(s), "angle_deg": float(round(angle, 4))}
    if est is not None:
        out["estimated_deg"] = float(est.angle_deg)
        out["peak_ratio"] = float(est.peak_ratio)
        out["clear"] = bool(est.clear)
    return out

