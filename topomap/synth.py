"""Labelled synthetic buildings: office and lab floor plans with place labels.

The shipped default model is trained on these buildings, so they imitate the real labelled
floor plans (corridors 1.5–3 m wide, offices 3×3 to 6×8 m, wide halls, rooms reached
through other rooms, doors 0.7–1.5 m, walls 0.1–0.3 m, furniture clutter and sensor noise).

A building is made by a small layout grammar, all sizes in metres:

1. **Tartan plan.** Row bands and column bands, each a *block* band (``B``) or a *corridor*
   band (``C``). A corridor band is corridor over a span of the crossing bands; every other
   tartan cell is a block of rooms (or void: outside). The building types (straight spine,
   T, cross, L, ring, comb, wide hall, lab, atrium: a big hall that is one room; school: a
   long double-loaded corridor 2.6–4.7 m wide with classrooms of 50–90 m², stairwells at its
   ends and now and then a gym behind the classrooms; gym, auditorium, canteen and open-plan
   office: one big room of up to 22 × 40 m on a corridor) are choices of bands and spans.
   One type, on request only (:data:`EXTRA_KINDS`), is not a tartan: ``polyring``, a ring
   corridor around a core, both convex
   polygons of 3–8 sides at any angle with jittered sides and (half of the time) a width
   drawn per side, one row of rooms outside it (some sides bare), a core of wedge rooms, one
   room or a courtyard, doors cut across the walls at their angle, pillars at the ring's
   corners and benches along it now and then (:func:`_polyring_building`).
2. **Blocks → rooms.** Neighbouring blocks are merged at random (always when one is too
   narrow for a room); each block is cut into rooms perpendicular to the side that faces a
   corridor; deep blocks get a second row of rooms behind the first, reached through them.
3. **Snapping.** The resolution is drawn, every coordinate becomes a cell index
   (equal metres → equal cells, so rooms still tile the plan).
   Optionally a corridor at an angle to the plan is cut through the rooms (a room it cuts
   in two keeps its larger piece), and a stretch of a corridor loses the rooms on both its
   sides: a passage between wings, walls without doors (``passage_prob``).
4. **Doors.** From the corridor outwards (breadth first), each room gets a door to the
   corridor or to a room already reached; a few extra doors join rooms. Unreachable rooms
   become void.
5. **Raster.** Space ids per cell; walls of thickness t are the cells whose
   (t+1)-window sees two spaces; doors are cut through them; doorway labels are small
   squares across each opening (the opening plus about half its width on each side, as in
   the real labelled maps); the ground-truth segmentation is the plan with a two-cell line
   across each opening.
6. **Clutter, rotation, noise.** Furniture (desks along walls, chairs, conference tables,
   pillars; a row of pillars in big rooms) inside rooms; the big halls in their own style
   (a gym empty but for benches, an auditorium's rows of chairs, a canteen's grid of tables
   ringed by chairs, an open-plan office's desk clusters), solid or as legs; optionally the whole building is
   rotated (nearest neighbour, so walls and labels stay consistent); jagged wall edges,
   speckle and small unknown gaps.

Everything that is random is drawn from one :class:`numpy.random.Generator`; the same seed
gives identical arrays and identical files.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image
from scipy import ndimage as ndi

from topomap.errors import ConfigError, OutputError

__all__ = [
    "CLASSES",
    "DEFAULT_COLOURS",
    "KINDS",
    "EXTRA_KINDS",
    "SynthBuilding",
    "generate_building",
    "write_building",
    "synth_buildings",
]

log = logging.getLogger(__name__)

#: Place classes of the synthetic labels, in class-index order.
CLASSES = ("room", "corridor", "doorway")
ROOM, CORRIDOR, DOORWAY = 0, 1, 2

#: The legend of the shipped labelled maps (class → RGB); ``wall`` paints non-free cells.
DEFAULT_COLOURS: dict[str, tuple[int, int, int]] = {
    "room": (78, 121, 167),  # #4e79a7
    "corridor": (242, 142, 43),  # #f28e2b
    "doorway": (225, 87, 89),  # #e15759
    "wall": (0, 0, 0),  # #000000
}

#: Building types :func:`generate_building` knows.
KINDS = ("spine", "ring", "T", "L", "hall", "comb", "lab", "cross", "atrium",
         "school", "gym", "auditorium", "canteen", "openplan")
#: Building types on request only (``kind=``, or ``kinds=`` of :func:`synth_buildings`), not in
#: the default rotation that the shipped model's buildings come from.
EXTRA_KINDS = ("polyring",)

#: The big room of each hall-type building and how it is furnished (:func:`_furnish_hall`):
#: size ranges (metres) across and along its corridor.
_BIG_ROOMS = {
    "gym": dict(style="empty", depth_m=(12.0, 22.0), length_m=(15.0, 40.0)),
    "auditorium": dict(style="rows", depth_m=(10.0, 20.0), length_m=(12.0, 28.0)),
    "canteen": dict(style="tables", depth_m=(8.0, 18.0), length_m=(12.0, 30.0)),
    "openplan": dict(style="desks", depth_m=(8.0, 16.0), length_m=(14.0, 35.0)),
}

# map_saver's trinary grey values.
FREE_VALUE, OCCUPIED_VALUE, UNKNOWN_VALUE = 254, 0, 205
# Cell states inside this module (the same as topomap.grid).
_FREE, _OCC, _UNK = 0, 1, 2

# Doors are between these widths (metres), whatever the settings say.
_DOOR_MIN_M, _DOOR_MAX_M = 0.7, 1.5
# A room smaller than this (m²) after cutting a corner is given up (void).
_MIN_ROOM_AREA_M2 = 3.0


@dataclass(frozen=True)
class SynthBuilding:
    """One synthetic building.

    Attributes
    ----------
    name : str
        File stem, e.g. ``synth_000``.
    resolution : float
        Metres per cell.
    occupancy : (H, W) ndarray of uint8
        The PGM values: 254 free, 0 occupied, 205 unknown (outside the building).
    labels : (H, W) ndarray of int8
        Class index per cell into :data:`CLASSES` (room 0, corridor 1, doorway 2);
        -1 exactly where the cell is not free.
    gt_segmentation : (H, W) ndarray of uint8
        Benchmark-style ground truth: 255 on the free cells of the furniture-free plan, 0
        elsewhere and on a two-cell line across every door opening, so each 8-connected
        free component is one room or corridor.
    """

    name: str
    resolution: float
    occupancy: np.ndarray
    labels: np.ndarray
    gt_segmentation: np.ndarray


# --------------------------------------------------------------------------- plan (metres)


@dataclass
class _Tartan:
    """Bands of a tartan plan; see the module docstring, step 1."""

    rows: list  # [("B" | "C", size_m)]
    cols: list
    row_spans: dict  # index of a "C" row band -> (j0, j1) column-band span, inclusive
    col_spans: dict  # index of a "C" column band -> (i0, i1) row-band span, inclusive
    void: set  # {(i, j)} tartan cells that are outside
    room_width_m: tuple  # (lo, hi) room width along the corridor
    room_depth_m: tuple  # (lo, hi) depth of one row of rooms
    deep_m: float  # blocks deeper than this get a second row of rooms
    room_void_prob: float = 0.0  # rooms dropped at random (isolated rooms along a hall)
    extra_door_prob: float = 0.07
    single: frozenset = frozenset()  # {(i, j)} block cells that stay one room each (halls labelled room)
    halls: dict = field(default_factory=dict)  # {(i, j)} of single cells -> furniture style of that hall
    hall_rects: list = field(default_factory=list)  # filled by _plan_spaces: (rect, style) of each hall


def _u(rng, lohi):
    return float(rng.uniform(lohi[0], lohi[1]))


def _block_depth(rng, p):
    # A quarter of the blocks are deep enough for a second row of rooms behind the first.
    if rng.random() < 0.25:
        return float(rng.uniform(p["deep_m"] + 0.5, p["deep_m"] + 5.0))
    return _u(rng, p["room_depth_m"])


def _flanked(rng, core, prob, width_m):
    """``[core]`` with, each with probability ``prob``, a block band of ``width_m`` (drawn)
    before and after it; returns the bands and the index of ``core``."""
    bands = [core]
    at = 0
    if rng.random() < prob:
        bands.insert(0, ("B", float(rng.uniform(*width_m))))
        at = 1
    if rng.random() < prob:
        bands.append(("B", float(rng.uniform(*width_m))))
    return bands, at


def _sample_tartan(rng, kind, s):
    """Bands and spans of one building of type ``kind``; ``s`` holds the size settings."""
    office = dict(room_width_m=s["room_width_m"], room_depth_m=s["room_depth_m"], deep_m=8.0)
    C = lambda: _u(rng, s["corridor_width_m"])  # noqa: E731
    D = lambda p=office: _block_depth(rng, p)  # noqa: E731

    if kind in ("spine", "lab"):
        if kind == "lab":
            p = dict(room_width_m=(5.0, 14.0), room_depth_m=(6.0, 12.0), deep_m=12.0)
        else:
            p = office
        rows = [("B", D(p)), ("C", C()), ("B", D(p))]
        if rng.random() < 0.15:  # one-sided corridor
            rows = rows[1:] if rng.random() < 0.5 else rows[:2]
        cols, main = _flanked(rng, ("B", float(rng.uniform(16.0, 46.0))), 0.5, (3.0, 6.0))
        ci = [i for i, b in enumerate(rows) if b[0] == "C"][0]
        row_spans = {ci: (main, main)}
        col_spans = {}
        if kind == "lab" and rng.random() < 0.5:  # a side arm to more labs
            cols = [("B", float(rng.uniform(8.0, 20.0))), ("C", C()), ("B", float(rng.uniform(8.0, 22.0)))]
            row_spans = {ci: (0, 2)}
            col_spans = {1: (ci, len(rows) - 1) if rng.random() < 0.5 else (0, ci)}
        return _Tartan(rows, cols, row_spans, col_spans, set(), extra_door_prob=0.25 if kind == "lab" else 0.07,
                       **p)

    # T, cross and L: wings of rooms on both sides of every corridor; the corners between
    # wings are outside (most of the time), so no room is far from a corridor.
    O = lambda: _u(rng, s["room_depth_m"])  # noqa: E731
    wing = lambda: float(rng.uniform(5.0, 18.0))  # noqa: E731
    arm = lambda: float(rng.uniform(6.0, 20.0))  # noqa: E731
    if kind in ("T", "cross"):
        rows = [("B", D()), ("C", C()), ("B", D())]
        cols = [("B", arm()), ("B", O()), ("C", C()), ("B", O()), ("B", arm())]
        ends = ("up", "down") if kind == "cross" else (("up",) if rng.random() < 0.5 else ("down",))
        if "up" in ends:
            rows.insert(0, ("B", wing()))
        if "down" in ends:
            rows.append(("B", wing()))
        ci = 2 if "up" in ends else 1
        i0 = 0 if "up" in ends else ci
        i1 = len(rows) - 1 if "down" in ends else ci
        void = set()
        if rng.random() < 0.85:
            for i in ({0} if "up" in ends else set()) | ({len(rows) - 1} if "down" in ends else set()):
                void |= {(i, 0), (i, 4)}
        return _Tartan(rows, cols, {ci: (0, 4)}, {2: (i0, i1)}, void, **office)

    if kind == "L":
        # Vertical wing (column band 1) meets the horizontal wing (row band 2) at a corner.
        rows = [("B", wing()), ("B", O()), ("C", C()), ("B", D())]
        cols = [("B", O()), ("C", C()), ("B", O()), ("B", arm())]
        void = {(0, 3)} if rng.random() < 0.85 else set()
        if rng.random() < 0.5:
            void.add((3, 0))
        return _Tartan(rows, cols, {2: (1, 3)}, {1: (0, 2)}, void, **office)

    if kind == "ring":
        # Offices of one row around the ring (the inner block may hold two rows).
        rows = [("B", O()), ("C", C()), ("B", float(rng.uniform(4.0, 14.0))), ("C", C()), ("B", O())]
        cols = [("B", O()), ("C", C()), ("B", float(rng.uniform(6.0, 24.0))), ("C", C()), ("B", O())]
        void = {(2, 2)} if rng.random() < 0.3 else set()  # a courtyard
        t = _Tartan(rows, cols, {1: (1, 3), 3: (1, 3)}, {1: (1, 3), 3: (1, 3)}, void, **office)
        # Sometimes no rooms on one side: the corridor runs along the outer wall there.
        for side in ("top", "bottom", "left", "right"):
            if rng.random() < 0.15:
                _drop_outer_band(t, side)
        return t

    if kind == "comb":
        n = int(rng.integers(2, 4))
        cols = [("B", float(rng.uniform(5.0, 12.0)))]
        for _ in range(n):
            cols += [("C", C()), ("B", float(rng.uniform(5.0, 12.0)))]
        rows = [("B", float(rng.uniform(9.0, 18.0))), ("C", C()), ("B", D())]
        col_spans = {j: (0, 1) for j, b in enumerate(cols) if b[0] == "C"}
        return _Tartan(rows, cols, {1: (0, len(cols) - 1)}, col_spans, set(), **office)

    if kind == "hall":
        rows = [("B", D()), ("C", _u(rng, s["hall_width_m"])), ("B", D())]
        cols = [("B", float(rng.uniform(25.0, 55.0)))]
        col_spans = {}
        if rng.random() < 0.6:  # a narrow corridor leaving the hall
            cols = [("B", float(rng.uniform(8.0, 26.0))), ("C", C()), ("B", float(rng.uniform(6.0, 20.0)))]
            col_spans = {1: (1, 2) if rng.random() < 0.5 else (0, 1)}
            if rng.random() < 0.5:
                r = 2 if col_spans[1] == (1, 2) else 0
                rows[r] = ("B", float(rng.uniform(6.0, 14.0)))
        # A hall labelled corridor is long (like Fr101's): at least ``hall_aspect`` times as
        # long as wide; compact big halls are rooms (kind "atrium").
        total = sum(b[1] for b in cols)
        need = s["hall_aspect"] * rows[1][1]
        if total < need:
            fixed = sum(b[1] for b in cols if b[0] == "C")
            k = (need - fixed) / (total - fixed)
            cols = [(kd, size if kd == "C" else size * k) for kd, size in cols]
        return _Tartan(rows, cols, {1: (0, len(cols) - 1)}, col_spans, set(), room_void_prob=0.3, **office)

    if kind == "atrium":
        # A big hall that is one room (like lab_d's), on a corridor, with offices beside it and
        # rooms behind it reached through it.
        rows = [("B", D()), ("C", C()), ("B", _u(rng, s["atrium_depth_m"]))]
        if rng.random() < 0.6:
            rows.append(("B", _u(rng, s["room_depth_m"])))
        if rng.random() < 0.3:  # no offices across the corridor
            rows = rows[1:]
        hall_i = [i for i, b in enumerate(rows) if b[0] == "C"][0] + 1
        cols, hall_j = _flanked(rng, ("B", _u(rng, s["atrium_length_m"])), 0.7, (5.0, 16.0))
        ci = hall_i - 1
        return _Tartan(rows, cols, {ci: (0, len(cols) - 1)}, {}, set(), single=frozenset({(hall_i, hall_j)}),
                       extra_door_prob=0.2, **office)

    if kind == "school":
        return _school_tartan(rng, s, C)

    if kind in _BIG_ROOMS:
        # A gym, auditorium, canteen or open-plan office: one big room on a corridor, offices
        # across the corridor and beside it, sometimes rooms behind it.
        big = _BIG_ROOMS[kind]
        rows = [("B", D()), ("C", C()), ("B", _u(rng, big["depth_m"]))]
        if rng.random() < 0.4:
            rows.append(("B", _u(rng, s["room_depth_m"])))
        hall_i = [i for i, b in enumerate(rows) if b[0] == "C"][0] + 1
        cols, hall_j = _flanked(rng, ("B", _u(rng, big["length_m"])), 0.7, (5.0, 16.0))
        return _Tartan(rows, cols, {hall_i - 1: (0, len(cols) - 1)}, {}, set(),
                       single=frozenset({(hall_i, hall_j)}), halls={(hall_i, hall_j): big["style"]},
                       extra_door_prob=0.3, **office)

    raise ConfigError(f"synth kind: unknown building type {kind!r}, expected one of {', '.join(KINDS + EXTRA_KINDS)}")


def _school_tartan(rng, s, C):
    """A school: a long double-loaded corridor (2.6–4.7 m) of classrooms of 50–90 m², stairs
    at its ends, and now and then a gym behind the classrooms."""
    depth = lambda: float(rng.uniform(7.0, 9.5))  # noqa: E731
    width_m = float(rng.uniform(2.6, 4.7)) if rng.random() < 0.8 else C()
    rows = [("B", depth()), ("C", width_m), ("B", depth())]
    if rng.random() < 0.15:  # classrooms on one side only
        rows = rows[:2] if rng.random() < 0.5 else rows[1:]
    cols = [("B", float(rng.uniform(30.0, 56.0)))]
    main = 0
    single = set()
    halls = {}
    for end in ("first", "last"):
        if rng.random() < 0.75:  # a stairwell (3–5 m wide) at this end, on one side or both
            if end == "first":
                cols.insert(0, ("B", float(rng.uniform(3.0, 5.0))))
                main += 1
            else:
                cols.append(("B", float(rng.uniform(3.0, 5.0))))
    ci = [i for i, b in enumerate(rows) if b[0] == "C"][0]
    for j in range(len(cols)):
        if j != main:
            single |= {(i, j) for i in range(len(rows)) if i != ci}
    void = set()
    if rng.random() < 0.45 and ci > 0:  # a gym behind the classrooms on one side
        rows.insert(0, ("B", float(rng.uniform(12.0, 20.0))))
        ci += 1
        single = {(i + 1, j) for i, j in single}
        single.add((0, main))
        halls[(0, main)] = "empty"
        void |= {(0, j) for j in range(len(cols)) if j != main}
    p = dict(room_width_m=(6.0, 10.0), room_depth_m=(7.0, 9.5), deep_m=12.0)
    return _Tartan(rows, cols, {ci: (0, len(cols) - 1)}, {}, void, single=frozenset(single), halls=halls,
                   extra_door_prob=0.25, **p)


def _drop_outer_band(t, side):
    """Remove the outer block band on ``side`` of a ring (indices shift accordingly)."""
    bands, spans, other = (t.rows, t.row_spans, t.col_spans) if side in ("top", "bottom") else (
        t.cols, t.col_spans, t.row_spans)
    first = side in ("top", "left")
    idx = 0 if first else len(bands) - 1
    if bands[idx][0] != "B" or len(bands) < 4:
        return
    del bands[idx]
    if first:
        for k in list(spans):
            spans[k - 1] = spans.pop(k)
        for k, (a, b) in list(other.items()):
            other[k] = (max(a - 1, 0), b - 1)
        t.void = {(i - 1, j) if side == "top" else (i, j - 1) for i, j in t.void}
    else:
        n = len(bands)
        for k, (a, b) in list(other.items()):
            other[k] = (a, min(b, n - 1))


def _cap_extent(bands, max_extent_m):
    """Shrink the block bands (not corridors) so the bands add up to at most ``max_extent_m``."""
    total = sum(b[1] for b in bands)
    if total <= max_extent_m:
        return bands
    fixed = sum(b[1] for b in bands if b[0] == "C")
    blocks = total - fixed
    k = max((max_extent_m - fixed) / blocks, 0.0) if blocks > 0 else 1.0
    return [(kind, size if kind == "C" else max(size * k, 3.0)) for kind, size in bands]


def _tartan_cells(t):
    """Kind of every tartan cell: 'C' corridor, 'B' block, 'V' void."""
    kinds = {}
    for i, (ri, _) in enumerate(t.rows):
        for j, (cj, _) in enumerate(t.cols):
            corr = (ri == "C" and t.row_spans.get(i, (1, 0))[0] <= j <= t.row_spans.get(i, (1, 0))[1]) or (
                cj == "C" and t.col_spans.get(j, (1, 0))[0] <= i <= t.col_spans.get(j, (1, 0))[1])
            kinds[i, j] = "C" if corr else ("V" if (i, j) in t.void else "B")
    return kinds


def _contact(a, b):
    """Length (m) of the shared edge of rectangles a, b = (r0, c0, r1, c1) and on which side of a."""
    r0, c0, r1, c1 = a
    s0, d0, s1, d1 = b
    if math.isclose(r0, s1) or math.isclose(r1, s0):
        side = "top" if math.isclose(r0, s1) else "bottom"
        return side, max(0.0, min(c1, d1) - max(c0, d0))
    if math.isclose(c0, d1) or math.isclose(c1, d0):
        side = "left" if math.isclose(c0, d1) else "right"
        return side, max(0.0, min(r1, s1) - max(r0, s0))
    return None, 0.0


def _cuts(rng, lo, hi, wrange):
    """Cut [lo, hi] into pieces of width drawn from ``wrange`` (the last ones evened out)."""
    wlo, whi = wrange
    xs = [lo]
    x = lo
    while hi - x > whi:
        step = float(rng.uniform(wlo, whi))
        if hi - (x + step) < wlo:
            step = (hi - x) / 2.0
        x += step
        xs.append(x)
    xs.append(hi)
    return xs


def _subdivide(rng, rect, front, t):
    """Cut one block rectangle (metres) into room rectangles.

    ``front`` maps side → length of contact with a corridor. Rooms stand side by side along
    the side with the most corridor; a block deeper than ``t.deep_m`` gets rooms facing each
    corridor (two opposite corridors) or a second row behind the first (one corridor).
    """
    r0, c0, r1, c1 = rect
    horiz = front.get("top", 0.0) + front.get("bottom", 0.0)
    vert = front.get("left", 0.0) + front.get("right", 0.0)
    if horiz == 0.0 and vert == 0.0:
        horiz = 1.0 if (c1 - c0) >= (r1 - r0) else 0.0
        vert = 1.0 - horiz
    if vert > horiz:  # work on the transpose: rooms stacked along the rows
        tr = {"top": "left", "bottom": "right", "left": "top", "right": "bottom"}
        out = _subdivide(rng, (c0, r0, c1, r1), {tr[k]: v for k, v in front.items()}, t)
        return [(a0, b0, a1, b1) for (b0, a0, b1, a1) in out]

    depth = r1 - r0
    side = "left" if front.get("left", 0.0) >= front.get("right", 0.0) else "right"
    if vert > 0 and depth > t.deep_m and (c1 - c0) > t.deep_m:
        # Corridors on two adjacent sides (a corner block): a row of rooms along the side
        # corridor, the rest along the main one, so no room is far from a corridor.
        d = _u(rng, t.room_depth_m)
        strip, rest = ((r0, c0, r1, c0 + d), (r0, c0 + d, r1, c1)) if side == "left" else (
            (r0, c1 - d, r1, c1), (r0, c0, r1, c1 - d))
        rest_front = {k: v for k, v in front.items() if k in ("top", "bottom")}
        return _subdivide(rng, strip, {side: 1.0}, t) + _subdivide(rng, rest, rest_front, t)
    if depth > t.deep_m:
        top, bottom = front.get("top", 0.0) > 0, front.get("bottom", 0.0) > 0
        if top and bottom:
            m = r0 + depth * float(rng.uniform(0.4, 0.6))
            return _subdivide(rng, (r0, c0, m, c1), {"top": 1.0}, t) + _subdivide(rng, (m, c0, r1, c1),
                                                                                  {"bottom": 1.0}, t)
        d = min(_u(rng, t.room_depth_m), depth - t.room_depth_m[0])
        if bottom:
            m = r1 - d
            return _subdivide(rng, (m, c0, r1, c1), {"bottom": 1.0}, t) + _subdivide(rng, (r0, c0, m, c1),
                                                                                     {"bottom": 1.0}, t)
        m = r0 + d
        return _subdivide(rng, (r0, c0, m, c1), {"top": 1.0}, t) + _subdivide(rng, (m, c0, r1, c1), {"top": 1.0}, t)

    xs = _cuts(rng, c0, c1, t.room_width_m)
    rooms = [(r0, xs[k], r1, xs[k + 1]) for k in range(len(xs) - 1)]
    # Now and then two neighbours form one bigger room (meeting rooms, labs).
    merged = [rooms[0]]
    for rm in rooms[1:]:
        last = merged[-1]
        if rng.random() < 0.12 and (rm[3] - last[1]) <= 2.2 * t.room_width_m[1]:
            merged[-1] = (last[0], last[1], last[2], rm[3])
        else:
            merged.append(rm)
    return merged


def _plan_spaces(rng, t):
    """Tartan → corridor rectangles and room rectangles (metres).

    Returns ``corridor_rects`` and ``rooms`` (list of rectangles), plus the corner blocks
    (block rectangles touching two outer sides of the plan) for the corner cuts.
    """
    rb = np.concatenate([[0.0], np.cumsum([b[1] for b in t.rows])])
    cb = np.concatenate([[0.0], np.cumsum([b[1] for b in t.cols])])
    kinds = _tartan_cells(t)
    corridor = [(float(rb[i]), float(cb[j]), float(rb[i + 1]), float(cb[j + 1])) for (i, j), k in kinds.items()
                if k == "C"]
    # Blocks as band-index ranges (i0, i1, j0, j1), merged at random; narrow ones always.
    blocks = [(i, i, j, j) for (i, j), k in kinds.items() if k == "B"]
    single = t.single
    min_w = t.room_width_m[0]

    def size(b):
        return rb[b[1] + 1] - rb[b[0]], cb[b[3] + 1] - cb[b[2]]

    changed = True
    while changed:
        changed = False
        order = rng.permutation(len(blocks))
        for ia in order:
            a = blocks[ia]
            ha, wa = size(a)
            narrow = min(ha, wa) < min_w
            if (a[0], a[2]) in single:
                continue
            if not narrow and rng.random() > 0.15:
                continue
            partners = []
            for ib, b in enumerate(blocks):
                if ib == ia or (b[0], b[2]) in single:
                    continue
                if (a[0], a[1]) == (b[0], b[1]) and (a[3] + 1 == b[2] or b[3] + 1 == a[2]):
                    partners.append(ib)
                elif (a[2], a[3]) == (b[2], b[3]) and (a[1] + 1 == b[0] or b[1] + 1 == a[0]):
                    partners.append(ib)
            if not partners:
                continue
            # A narrow block joins along its long side; others join where the result stays compact.
            ib = partners[int(rng.integers(len(partners)))]
            b = blocks[ib]
            m = (min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3]))
            hm, wm = size(m)
            if not narrow and max(hm, wm) > 30.0:
                continue
            blocks = [x for k, x in enumerate(blocks) if k not in (ia, ib)] + [m]
            changed = True
            break

    rooms = []
    corners = []
    H, W = rb[-1], cb[-1]
    for b in sorted(blocks):
        rect = (float(rb[b[0]]), float(cb[b[2]]), float(rb[b[1] + 1]), float(cb[b[3] + 1]))
        front = {}
        for cr in corridor:
            side, n = _contact(rect, cr)
            if n > 0:
                front[side] = front.get(side, 0.0) + n
        rooms_b = [rect] if (b[0], b[2]) in single else _subdivide(rng, rect, front, t)
        if (b[0], b[2]) in t.halls:
            t.hall_rects.append((rect, t.halls[b[0], b[2]]))
        rooms += rooms_b
        outer = [rect[0] == 0.0, rect[2] == H, rect[1] == 0.0, rect[3] == W]
        if (outer[0] or outer[1]) and (outer[2] or outer[3]):
            corners.append((rect, (outer[0], outer[2])))
    return corridor, rooms, corners, (float(H), float(W))


def _corridor_strip(rng, sid, corridor_rects, res, bounds, length_m, angle_deg, window=3, width_factor=(0.8, 1.2),
                       longest=True, min_width_m=0.0):
    """Cut a straight corridor at an angle to its parent corridor through ``sid`` (in place).

    The strip leaves a point on the centre line of the longest corridor rectangle (or, with
    ``longest`` False, of one drawn with odds in proportion to its length) at ``angle_deg``
    (drawn) to its axis, ``width_factor`` (drawn) times as wide as that corridor but at least
    ``min_width_m``, and ``length_m`` long (drawn; shortened to stay inside ``bounds`` =
    (r0, c0, r1, c1) cells). Its cells
    become corridor (id 1); a room the strip cuts in two keeps its largest piece, the other
    pieces become outside (id 0); pieces count as joined only through a channel wider than
    ``window`` cells (the wall window), so each room keeps one free component. Returns True
    when a strip was drawn.
    """
    if longest:
        rect = max(corridor_rects, key=lambda r: max(r[2] - r[0], r[3] - r[1]))
    else:
        sizes = np.array([max(r[2] - r[0], r[3] - r[1]) for r in corridor_rects], dtype=np.float64)
        rect = corridor_rects[int(rng.choice(len(corridor_rects), p=sizes / sizes.sum()))]
    r0, c0, r1, c1 = rect
    along_cols = (c1 - c0) >= (r1 - r0)
    width = (r1 - r0) if along_cols else (c1 - c0)
    length_along = (c1 - c0) if along_cols else (r1 - r0)
    if length_along < 4 * width:
        return False
    f = float(rng.uniform(0.15, 0.85))
    if along_cols:
        p = np.array([(r0 + r1) / 2.0, c0 + f * (c1 - c0)])
    else:
        p = np.array([r0 + f * (r1 - r0), (c0 + c1) / 2.0])
    phi = math.radians(float(rng.uniform(*angle_deg)))
    s_along = 1.0 if rng.random() < 0.5 else -1.0
    s_across = 1.0 if rng.random() < 0.5 else -1.0
    a, b = s_along * math.cos(phi), s_across * math.sin(phi)
    d = np.array([b, a]) if along_cols else np.array([a, b])  # (row, col) unit direction
    hw = max(0.5 * width * float(rng.uniform(*width_factor)), 0.5 * min_width_m / res)
    length = float(rng.uniform(*length_m)) / res
    # Shorten so the strip (and its half width) stays inside the bounds.
    br0, bc0, br1, bc1 = bounds
    for k, (lo, hi) in enumerate(((br0, br1), (bc0, bc1))):
        if d[k] > 1e-9:
            length = min(length, (hi - 1 - hw - p[k]) / d[k])
        elif d[k] < -1e-9:
            length = min(length, (lo + hw - p[k]) / d[k])
    if length * res < 3.0:
        return False
    H, W = sid.shape
    rr, cc = np.mgrid[0:H, 0:W].astype(np.float64)
    rr += 0.5 - p[0]
    cc += 0.5 - p[1]
    t = rr * d[0] + cc * d[1]
    n = -rr * d[1] + cc * d[0]
    strip = (t >= 0.0) & (t <= length) & (np.abs(n) <= hw)
    cut = np.unique(sid[strip])
    sid[strip] = 1
    for k in cut:
        if k < 2:
            continue
        # Pieces as the free space will see them: joined only through channels wider than
        # the walls (``window`` cells); every cell goes with its nearest piece.
        rows, cols = np.nonzero(sid == k)
        box = (slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1))
        mask = sid[box] == k
        core = ndi.binary_erosion(mask, structure=np.ones((window + 2, window + 2), dtype=bool))
        comp, m = ndi.label(core)
        if m == 0:
            sid[box][mask] = 0
            continue
        if m > 1:
            big = int(np.argmax(np.bincount(comp.ravel())[1:])) + 1
            idx = ndi.distance_transform_edt(comp == 0, return_distances=False, return_indices=True)
            nearest = comp[idx[0], idx[1]]
            sid[box][mask & (nearest != big)] = 0
    return True


def _passage(rng, sid, spaces, alive, res, window, length_m):
    """Step 3b, in place on ``alive``: a stretch of one corridor rectangle (drawn with odds in
    proportion to its length, at least 8 m long) without rooms on either side. The rooms
    that come within ``window`` + 2 cells of the stretch's sides are given up, unless fewer
    than three rooms would stay. Returns True when a passage was made."""
    rects = [r for r in spaces[1][1] if max(r[2] - r[0], r[3] - r[1]) * res >= 8.0]
    if not rects:
        return False
    sizes = np.array([max(r[2] - r[0], r[3] - r[1]) for r in rects], dtype=np.float64)
    r0, c0, r1, c1 = rects[int(rng.choice(len(rects), p=sizes / sizes.sum()))]
    along_cols = (c1 - c0) >= (r1 - r0)
    lo, hi = (c0, c1) if along_cols else (r0, r1)
    n = min(float(rng.uniform(*length_m)) / res, 0.5 * (hi - lo))
    a = lo + float(rng.uniform(0.0, hi - lo - n))
    a, b = int(round(a)), int(round(a + n))
    g = window + 2
    H, W = sid.shape
    if along_cols:
        sl = (slice(max(r0 - g, 0), min(r1 + g, H)), slice(a, b))
    else:
        sl = (slice(a, b), slice(max(c0 - g, 0), min(c1 + g, W)))
    gone = {int(k) for k in np.unique(sid[sl]) if k >= 2 and alive[k]}
    living = [k for k in range(2, len(spaces)) if alive[k]]
    if not gone or len(living) - len(gone) < 3:
        return False
    for k in gone:
        alive[k] = False
    return True


# --------------------------------------------------------------------------- doors


def _segments(rects_a, rects_b):
    """Shared edges of two spaces (cells): (axis, line, lo, hi, a_first)."""
    out = []
    for a in rects_a:
        for b in rects_b:
            for axis in (0, 1):
                a0, a1 = (a[0], a[2]) if axis == 0 else (a[1], a[3])
                b0, b1 = (b[0], b[2]) if axis == 0 else (b[1], b[3])
                p0, p1 = (a[1], a[3]) if axis == 0 else (a[0], a[2])
                q0, q1 = (b[1], b[3]) if axis == 0 else (b[0], b[2])
                lo, hi = max(p0, q0), min(p1, q1)
                if hi <= lo:
                    continue
                if a1 == b0:
                    out.append((axis, a1, lo, hi, True))
                elif b1 == a0:
                    out.append((axis, a0, lo, hi, False))
    return out


def _door_region(axis, line, start, width, before, after, shape):
    """Slices (rows, cols) of the cells from ``before`` cells before ``line`` to ``after`` after it."""
    across = slice(max(line - before, 0), min(line + after, shape[axis]))
    along = slice(max(start, 0), min(start + width, shape[1 - axis]))
    return (across, along) if axis == 0 else (along, across)


def _try_door(rng, sid, seg, ids, width, s, margin, doors, tries=6):
    """A door on segment ``seg`` between spaces ``ids = (a, b)`` (a first), or None.

    The door must keep ``margin`` cells from the segment ends (so it never opens into a wall
    junction) and from the other ``doors`` on the same wall line, and every cell within
    s + 1 of the opening must belong to a or b.
    """
    axis, line, lo, hi, a_first = seg
    first, second = ids if a_first else ids[::-1]
    n = hi - lo - 2 * margin - width
    if n < 0:
        return None
    for _ in range(tries):
        start = lo + margin + int(rng.integers(n + 1))
        if any(d[0] == axis and d[1] == line and start < d[2] + d[3] + margin and d[2] < start + width + margin
               for d in doors):
            continue
        before = sid[_door_region(axis, line, start - 1, width + 2, s + 1, 0, sid.shape)]
        after = sid[_door_region(axis, line, start - 1, width + 2, 0, s + 1, sid.shape)]
        if before.size and after.size and (before == first).all() and (after == second).all():
            return (axis, line, start, width, first, second)
    return None


# --------------------------------------------------------------------------- furniture


def _disc(mask, r, c, radius, forbid=None):
    """Set a disc of ``radius`` cells around (r, c) in ``mask``, unless it meets ``forbid``."""
    rad = max(radius, 0.5)
    r0, r1 = int(math.floor(r - rad)), int(math.ceil(r + rad)) + 1
    c0, c1 = int(math.floor(c - rad)), int(math.ceil(c + rad)) + 1
    r0, c0 = max(r0, 0), max(c0, 0)
    r1, c1 = min(r1, mask.shape[0]), min(c1, mask.shape[1])
    if r1 <= r0 or c1 <= c0:
        return
    rr, cc = np.mgrid[r0:r1, c0:c1]
    shape = (rr - r) ** 2 + (cc - c) ** 2 <= rad * rad
    if forbid is None or not (forbid[r0:r1, c0:c1] & shape).any():
        mask[r0:r1, c0:c1] |= shape


def _box(mask, r0, c0, r1, c1, forbid=None):
    """Set the cells of a rectangle (fractional cell bounds) in ``mask``, unless it meets ``forbid``."""
    r0, c0 = max(int(round(r0)), 0), max(int(round(c0)), 0)
    r1, c1 = min(int(round(r1)), mask.shape[0]), min(int(round(c1)), mask.shape[1])
    if r1 > r0 and c1 > c0 and (forbid is None or not forbid[r0:r1, c0:c1].any()):
        mask[r0:r1, c0:c1] = True


def _furnish_room(rng, furn, rect, res, forbid):
    """Draw furniture of one room rectangle (cells, inside the walls) into ``furn``.

    An item that would touch ``forbid`` (around the doors) is left out whole: clipping it
    could leave a wall around a door.
    """
    r0, c0, r1, c1 = rect
    h, w = (r1 - r0) * res, (c1 - c0) * res
    if h < 1.5 or w < 1.5:
        return
    m = 1.0 / res
    # Desks, shelves and cabinets against the walls.
    for _ in range(int(rng.integers(0, 5))):
        length, depth = rng.uniform(0.6, 2.2) * m, rng.uniform(0.35, 0.8) * m
        side = int(rng.integers(4))
        if side in (0, 1):
            x = rng.uniform(c0, max(c0, c1 - length))
            y0 = r0 if side == 0 else r1 - depth
            _box(furn, y0, x, y0 + depth, x + length, forbid)
        else:
            y = rng.uniform(r0, max(r0, r1 - length))
            x0 = c0 if side == 2 else c1 - depth
            _box(furn, y, x0, y + length, x0 + depth, forbid)
    # A conference table ringed by chairs (the table itself drawn or not, as in the real maps).
    if min(h, w) >= 4.0 and rng.random() < 0.35:
        ins = rng.uniform(1.1, 1.6) * m
        short, long_ = rng.uniform(1.0, 2.0) * m, rng.uniform(2.0, 5.0) * m
        th = min((r1 - r0) - 2 * ins, short if h <= w else long_)
        tw = min((c1 - c0) - 2 * ins, long_ if h <= w else short)
        tr0, tc0 = (r0 + r1 - th) / 2, (c0 + c1 - tw) / 2
        tr1, tc1 = tr0 + th, tc0 + tw
        if th > 0.6 * m and tw > 0.6 * m:
            if rng.random() < 0.5:
                _box(furn, tr0, tc0, tr1, tc1, forbid)
            off, gap, rad = 0.35 * m, rng.uniform(0.45, 0.75) * m, rng.uniform(0.08, 0.18) * m
            for y in np.arange(tr0 + gap / 2, tr1, gap):
                _disc(furn, y, tc0 - off, rad, forbid)
                _disc(furn, y, tc1 + off, rad, forbid)
            for x in np.arange(tc0 + gap / 2, tc1, gap):
                _disc(furn, tr0 - off, x, rad, forbid)
                _disc(furn, tr1 + off, x, rad, forbid)
    # Pillars in corners.
    if rng.random() < 0.25:
        rad = rng.uniform(0.15, 0.35) * m
        y = r0 + rad if rng.random() < 0.5 else r1 - rad
        x = c0 + rad if rng.random() < 0.5 else c1 - rad
        _disc(furn, y, x, rad, forbid)
    # Loose chairs and bins.
    for _ in range(int(rng.integers(0, 7))):
        _disc(furn, rng.uniform(r0, r1), rng.uniform(c0, c1), rng.uniform(0.08, 0.25) * m, forbid)


def _pillar_row(rng, furn, rect, res, forbid):
    """A row of pillars (0.15–0.35 m radius, 2.5–5 m apart) along the long side of a big room."""
    r0, c0, r1, c1 = rect
    rad = rng.uniform(0.15, 0.35) / res
    step = rng.uniform(2.5, 5.0) / res
    along_cols = (c1 - c0) >= (r1 - r0)
    lo, hi = (c0, c1) if along_cols else (r0, r1)
    a0, a1 = (r0, r1) if along_cols else (c0, c1)
    # Against a wall (touching it) or free-standing a third to a half of the way across.
    f = float(rng.choice([0.0, 1.0])) if rng.random() < 0.5 else float(rng.uniform(0.3, 0.5))
    across = a0 + rad + f * (a1 - a0 - 2 * rad)
    n = max(2, int((hi - lo) / step))
    for x in np.linspace(lo + (hi - lo) / (2 * n), hi - (hi - lo) / (2 * n), n):
        if along_cols:
            _disc(furn, across, x, rad, forbid)
        else:
            _disc(furn, x, across, rad, forbid)


def _dot(mask, r, c, radius, forbid=None):
    """One leg: a single cell when ``radius`` < 1 cell, else a disc (see :func:`_disc`)."""
    if radius >= 1.0:
        _disc(mask, r, c, radius, forbid)
        return
    ri, ci = int(math.floor(r)), int(math.floor(c))
    if 0 <= ri < mask.shape[0] and 0 <= ci < mask.shape[1] and (forbid is None or not forbid[ri, ci]):
        mask[ri, ci] = True


def _chair_legs(rng, mask, r, c, res, leg, forbid):
    """Four chair legs on a square of side 0.3–0.45 m centred on (r, c) (cells)."""
    h = rng.uniform(0.3, 0.45) / res / 2.0
    for dr, dc in ((-h, -h), (-h, h), (h, -h), (h, h)):
        _dot(mask, r + dr, c + dc, leg, forbid)


def _furnish_room_legs(rng, furn, rect, res, forbid):
    """Furniture as a laser at leg height sees it, like the real ``_furnitures`` maps.

    Tables are only their legs (small blobs), ringed by chairs that are four single-cell
    legs each; desks along the walls are four legs with a chair in front; plus loose chairs
    and a pillar now and then. ``rect`` (cells) is the room inside its walls.
    """
    r0, c0, r1, c1 = rect
    h, w = (r1 - r0) * res, (c1 - c0) * res
    if h < 1.5 or w < 1.5:
        return
    m = 1.0 / res
    leg = rng.uniform(0.0, 0.05) * m  # chair-leg radius in cells (below one cell: single cells)
    tleg = rng.uniform(0.05, 0.12) * m  # table-leg radius
    # Conference tables: one, or two side by side in a long room.
    if min(h, w) >= 3.0 and rng.random() < 0.7:
        n = 2 if max(h, w) >= 9.0 and rng.random() < 0.6 else 1
        along_rows = h > w
        for k in range(n):
            if along_rows:
                pr0, pr1, pc0, pc1 = r0 + (r1 - r0) * k / n, r0 + (r1 - r0) * (k + 1) / n, c0, c1
            else:
                pr0, pr1, pc0, pc1 = r0, r1, c0 + (c1 - c0) * k / n, c0 + (c1 - c0) * (k + 1) / n
            ins = rng.uniform(0.9, 1.6) * m
            tr0, tr1, tc0, tc1 = pr0 + ins, pr1 - ins, pc0 + ins, pc1 - ins
            if tr1 - tr0 < 0.8 * m or tc1 - tc0 < 0.8 * m:
                continue
            if rng.random() < 0.8:
                step = rng.uniform(1.2, 2.2) * m
                for y in np.linspace(tr0, tr1, max(2, int(round((tr1 - tr0) / step)) + 1)):
                    _disc(furn, y, tc0, tleg, forbid)
                    _disc(furn, y, tc1, tleg, forbid)
                for x in np.linspace(tc0, tc1, max(2, int(round((tc1 - tc0) / step)) + 1))[1:-1]:
                    _disc(furn, tr0, x, tleg, forbid)
                    _disc(furn, tr1, x, tleg, forbid)
            off, gap = rng.uniform(0.35, 0.6) * m, rng.uniform(0.55, 0.9) * m
            for y in np.arange(tr0 + gap / 2, tr1, gap):
                for x in (tc0 - off, tc1 + off):
                    if rng.random() < 0.85:
                        _chair_legs(rng, furn, y, x, res, leg, forbid)
            for x in np.arange(tc0 + gap / 2, tc1, gap):
                for y in (tr0 - off, tr1 + off):
                    if rng.random() < 0.85:
                        _chair_legs(rng, furn, y, x, res, leg, forbid)
    # Desks against the walls: four legs and a chair in front.
    for _ in range(int(rng.integers(0, 5))):
        length, depth = rng.uniform(1.0, 1.8) * m, rng.uniform(0.6, 0.8) * m
        side = int(rng.integers(4))
        e = rng.uniform(0.03, 0.1) * m
        if side in (0, 1):
            x = rng.uniform(c0, max(c0, c1 - length))
            y0 = r0 + e if side == 0 else r1 - depth
            corners = [(y0, x + e), (y0, x + length - e), (y0 + depth - e, x + e), (y0 + depth - e, x + length - e)]
            chair = (y0 + depth + 0.4 * m if side == 0 else y0 - 0.4 * m, x + length / 2)
        else:
            y = rng.uniform(r0, max(r0, r1 - length))
            x0 = c0 + e if side == 2 else c1 - depth
            corners = [(y + e, x0), (y + length - e, x0), (y + e, x0 + depth - e), (y + length - e, x0 + depth - e)]
            chair = (y + length / 2, x0 + depth + 0.4 * m if side == 2 else x0 - 0.4 * m)
        for yy, xx in corners:
            _dot(furn, yy, xx, leg, forbid)
        if rng.random() < 0.7:
            _chair_legs(rng, furn, *chair, res, leg, forbid)
    # Loose chairs.
    for _ in range(int(rng.integers(0, 4))):
        _chair_legs(rng, furn, rng.uniform(r0 + 0.3 * m, r1 - 0.3 * m), rng.uniform(c0 + 0.3 * m, c1 - 0.3 * m),
                    res, leg, forbid)
    # A pillar against a wall or in a corner.
    if rng.random() < 0.3:
        rad = rng.uniform(0.15, 0.35) * m
        y = r0 + rad if rng.random() < 0.5 else r1 - rad
        x = rng.uniform(c0 + rad, c1 - rad) if rng.random() < 0.5 else (c0 + rad if rng.random() < 0.5 else c1 - rad)
        _disc(furn, y, x, rad, forbid)


def _add_furniture(rng, state, cls, *, free, sid, spaces, alive, halls, window, res, strips, furniture_prob,
                   leg_furniture_prob):
    """Step 6a, in place on ``state`` and ``cls``: furniture in the rooms (with probability
    ``furniture_prob`` for the building), pillars along the corridors, and the big halls
    (``halls``: space id → style) furnished in their own style whatever ``furniture_prob`` says."""
    H, W = state.shape
    s = window
    furn = np.zeros((H, W), dtype=bool)
    keep_clear = None

    def inner_and_forbid(k, rect, clear):
        r0, c0, r1, c1 = rect
        inner = (r0 + s // 2 + 1, c0 + s // 2 + 1, r1 - s // 2 - 1, c1 - s // 2 - 1)
        forbid = clear
        if strips:  # the room may have lost part of its rectangle to a strip
            forbid = clear.copy()
            forbid[r0:r1, c0:c1] |= sid[r0:r1, c0:c1] != k
        return inner, forbid

    if rng.random() < furniture_prob:
        furnish = _furnish_room_legs if rng.random() < leg_furniture_prob else _furnish_room
        keep_clear = ndi.distance_transform_edt(cls != DOORWAY) < 0.6 / res
        for k in range(2, len(spaces)):
            if not alive[k] or rng.random() > 0.8 or k in halls:
                continue
            for rect in spaces[k][1]:
                inner, forbid = inner_and_forbid(k, rect, keep_clear)
                furnish(rng, furn, inner, res, forbid)
                if (inner[2] - inner[0]) * (inner[3] - inner[1]) * res * res > 60.0 and rng.random() < 0.6:
                    _pillar_row(rng, furn, inner, res, forbid)
        # A few pillars along the corridor walls.
        for r0, c0, r1, c1 in spaces[1][1]:
            for _ in range(int(rng.poisson(0.5))):
                rad = rng.uniform(0.15, 0.3) / res
                y = r0 + s // 2 + 1 + rad if rng.random() < 0.5 else r1 - s // 2 - 1 - rad
                _disc(furn, y, rng.uniform(c0, c1), rad, keep_clear)
    live_halls = [k for k in sorted(halls) if alive[k]]
    if live_halls:
        legs = rng.random() < leg_furniture_prob
        # Aisles: nothing within 1.2 m of a door.
        clear = ndi.distance_transform_edt(cls != DOORWAY) < 1.2 / res
        for k in live_halls:
            for rect in spaces[k][1]:
                inner, forbid = inner_and_forbid(k, rect, clear)
                _furnish_hall(rng, furn, inner, res, forbid, halls[k], legs=legs)
    furn &= free
    state[furn] = _OCC
    cls[furn] = -1


def _furnish_hall(rng, furn, rect, res, forbid, style, *, legs):
    """Furniture of a big hall (``rect`` in cells, inside its walls), drawn into ``furn``.

    ``style``: ``"empty"`` (a gym: benches along the walls now and then), ``"rows"`` (an
    auditorium: rows of chairs in blocks between aisles, a lectern table in front),
    ``"tables"`` (a canteen: a grid of tables ringed by chairs), ``"desks"`` (an open-plan
    office: clusters of desks with a chair at each). ``legs``: tables and chairs as a laser at
    leg height sees them (legs only) rather than solid. A walkway of 1–1.6 m stays free along
    the walls.
    """
    r0, c0, r1, c1 = rect
    m = 1.0 / res
    leg = rng.uniform(0.0, 0.05) * m
    tleg = rng.uniform(0.05, 0.1) * m
    walk = rng.uniform(1.0, 1.6) * m
    R0, C0, R1, C1 = r0 + walk, c0 + walk, r1 - walk, c1 - walk
    along_cols = (c1 - c0) >= (r1 - r0)

    def table(y0, x0, y1, x1):
        if legs:
            for yy, xx in ((y0, x0), (y0, x1), (y1, x0), (y1, x1)):
                _disc(furn, yy, xx, tleg, forbid)
        else:
            _box(furn, y0, x0, y1, x1, forbid)

    def chair(y, x):
        if legs:
            _chair_legs(rng, furn, y, x, res, leg, forbid)
        else:
            h = rng.uniform(0.2, 0.25) * m
            _box(furn, y - h, x - h, y + h, x + h, forbid)

    if style == "empty":
        for _ in range(int(rng.integers(0, 4))):  # benches against the long walls
            length, depth = rng.uniform(1.5, 4.0) * m, rng.uniform(0.3, 0.45) * m
            if along_cols:
                x = rng.uniform(c0, max(c0, c1 - length))
                y0 = r0 if rng.random() < 0.5 else r1 - depth
                _box(furn, y0, x, y0 + depth, x + length, forbid)
            else:
                y = rng.uniform(r0, max(r0, r1 - length))
                x0 = c0 if rng.random() < 0.5 else c1 - depth
                _box(furn, y, x0, y + length, x0 + depth, forbid)
        return
    if R1 - R0 < 2 * m or C1 - C0 < 2 * m:
        return
    if style == "rows":
        pitch, gap = rng.uniform(0.5, 0.6) * m, rng.uniform(0.85, 1.1) * m
        block = rng.uniform(4.0, 8.0) * m
        aisle = rng.uniform(1.2, 1.6) * m
        # Rows run across the short side; the first row leaves room for a lectern.
        front = rng.uniform(2.0, 3.5) * m
        if along_cols:
            table(R0, C0 + 0.3 * (C1 - C0), R0 + 0.6 * m, C0 + 0.3 * (C1 - C0) + 1.5 * m)
            ys, xs = np.arange(R0 + front, R1, gap), np.arange(C0, C1, pitch)
            pos = lambda y, x: (y, x)  # noqa: E731
            span0 = C0
        else:
            table(R0 + 0.3 * (R1 - R0), C0, R0 + 0.3 * (R1 - R0) + 1.5 * m, C0 + 0.6 * m)
            ys, xs = np.arange(C0 + front, C1, gap), np.arange(R0, R1, pitch)
            pos = lambda y, x: (x, y)  # noqa: E731
            span0 = R0
        for y in ys:
            for x in xs:
                if (x - span0) % (block + aisle) < block and rng.random() < 0.95:
                    chair(*pos(y, x))
        return
    if style == "tables":
        tw, tl = rng.uniform(0.8, 1.2) * m, rng.uniform(1.2, 2.4) * m
        sp = rng.uniform(1.4, 2.2) * m
        py, px = (tw + sp, tl + sp) if along_cols else (tl + sp, tw + sp)
        th, tw_ = (tw, tl) if along_cols else (tl, tw)
        for y in np.arange(R0, R1 - th, py):
            for x in np.arange(C0, C1 - tw_, px):
                table(y, x, y + th, x + tw_)
                off = rng.uniform(0.3, 0.45) * m
                if along_cols:
                    for xx in np.arange(x + 0.3 * m, x + tw_, 0.6 * m):
                        chair(y - off, xx)
                        chair(y + th + off, xx)
                else:
                    for yy in np.arange(y + 0.3 * m, y + th, 0.6 * m):
                        chair(yy, x - off)
                        chair(yy, x + tw_ + off)
        return
    if style == "desks":
        dl, dd = rng.uniform(1.4, 1.8) * m, rng.uniform(0.7, 0.8) * m
        n_side = int(rng.integers(2, 4))
        sp = rng.uniform(1.8, 2.8) * m
        cw, ch = n_side * dl, 2 * dd
        for y in np.arange(R0 + 0.6 * m, R1 - ch - 0.6 * m, ch + sp):
            for x in np.arange(C0, C1 - cw, cw + sp):
                for i in range(n_side):
                    for j in range(2):
                        table(y + j * dd, x + i * dl, y + (j + 1) * dd, x + (i + 1) * dl - 0.05 * m)
                        if rng.random() < 0.85:
                            cy = y - 0.45 * m if j == 0 else y + ch + 0.45 * m
                            chair(cy, x + (i + 0.5) * dl)
        return
    raise ConfigError(f"synth hall style: unknown {style!r}")


# --------------------------------------------------------------------------- raster helpers


def _rotate(arrays, theta, fills):
    """Rotate each (H, W) array by ``theta`` radians about its centre, nearest neighbour.

    All arrays are sampled at the same source cells, so they stay consistent. The output is
    large enough to hold the whole rotated input.
    """
    H, W = arrays[0].shape
    cs, sn = math.cos(theta), math.sin(theta)
    Ht = int(math.ceil(abs(H * cs) + abs(W * sn))) + 2
    Wt = int(math.ceil(abs(H * sn) + abs(W * cs))) + 2
    rt = np.arange(Ht, dtype=np.float64)[:, None] + 0.5 - Ht / 2.0
    ct = np.arange(Wt, dtype=np.float64)[None, :] + 0.5 - Wt / 2.0
    rs = np.floor(cs * rt - sn * ct + H / 2.0).astype(np.int64)
    cs_ = np.floor(sn * rt + cs * ct + W / 2.0).astype(np.int64)
    ok = (rs >= 0) & (rs < H) & (cs_ >= 0) & (cs_ < W)
    rs, cs_ = np.where(ok, rs, 0), np.where(ok, cs_, 0)
    out = []
    for a, fill in zip(arrays, fills):
        o = a[rs, cs_]
        o[~ok] = fill
        out.append(o)
    return out


_N4 = ndi.generate_binary_structure(2, 1)
_N8 = np.ones((3, 3), dtype=bool)


def _add_noise(rng, state, cls, sid, plan_wall, space_kind, level):
    """Sensor-like noise: jagged wall edges, speckle, small unknown gaps (new arrays).

    ``plan_wall`` marks the walls of the plan (not furniture); only they get gaps.
    """
    state, cls = state.copy(), cls.copy()
    if level <= 0.0:
        return state, cls
    free = state == _FREE
    occ = state == _OCC
    near_door = ndi.binary_dilation(cls == DOORWAY, _N8, iterations=3)
    edge_occ = occ & ndi.binary_dilation(free, _N4)
    edge_free = free & ndi.binary_dilation(occ, _N4)
    p = 0.2 * level
    # Wall cells become free where all free cells around them are of the wall cell's own
    # space, so no two spaces ever touch.
    cand = edge_occ & (rng.random(state.shape) < p) & ~near_door & (sid > 0)
    key = np.where(free | cand, sid, 0)
    big = np.where(key > 0, key, np.iinfo(np.int32).max)
    ok = cand & (ndi.maximum_filter(key, size=3) == key) & (ndi.minimum_filter(big, size=3) == key)
    # Free cells beside walls become occupied.
    bite = edge_free & (rng.random(state.shape) < p)
    state[ok] = _FREE
    cls[ok] = space_kind[sid[ok]]
    state[bite] = _OCC
    # Speckle: isolated occupied cells in free space (chair legs, people, spurious returns).
    speck = free & (rng.random(state.shape) < 0.0008 * level)
    state[speck] = _OCC
    # Small gaps in the walls where the sensor saw nothing (unknown).
    walls = np.flatnonzero((state == _OCC) & ndi.binary_dilation(state == _UNK, _N4))
    n_gaps = int(rng.poisson(12 * level))
    if walls.size and n_gaps:
        gap = np.zeros(state.shape, dtype=bool)
        for idx in rng.choice(walls, size=min(n_gaps, walls.size), replace=False):
            r, c = divmod(int(idx), state.shape[1])
            _disc(gap, r, c, float(rng.uniform(0.5, 2.5)))
        state[gap & (state == _OCC) & plan_wall] = _UNK
    cls[state != _FREE] = -1
    return state, cls


# --------------------------------------------------------------------------- the building


def _walls(sid, s, s_outer):
    """Step 5's walls of the space ids ``sid``: ``(wall, inside)``, the cells whose
    ``s``-window sees two spaces or whose ``s_outer``-window sees inside and outside
    (``inside``: ``sid > 0``)."""
    wall = ndi.maximum_filter(sid, size=s, mode="nearest") != ndi.minimum_filter(sid, size=s, mode="nearest")
    inside = sid > 0
    wall |= ndi.maximum_filter(inside, size=s_outer, mode="nearest") != ndi.minimum_filter(inside, size=s_outer,
                                                                                               mode="nearest")
    return wall, inside


def _door_width_m(rng, wide_door_prob, door_width_m):
    """A door's width (m) as drawn: a wide one (1.3-1.5 m) with ``wide_door_prob``, else in
    ``door_width_m``."""
    return float(rng.uniform(1.3, 1.5)) if rng.random() < wide_door_prob else _u(rng, door_width_m)


def _pick_resolution(rng, span_m, resolution_m, min_res, max_res, max_cells):
    """The cell size of a building ``span_m`` across: ``resolution_m`` if given, else half of
    the time 0.05 m where allowed, otherwise log-uniform between the finest that keeps the map
    within ``max_cells`` across and ``max_res`` (rounded up to whole millimetres)."""
    if resolution_m is not None:
        return float(resolution_m)
    lo = max(min_res, span_m / max_cells)
    if lo <= 0.05 <= max_res and rng.random() < 0.5:
        res = 0.05
    elif lo >= max_res:
        res = lo
    else:
        res = float(np.exp(rng.uniform(math.log(lo), math.log(max_res))))
    return max(math.ceil(res * 1000.0 - 1e-6) / 1000.0, 0.001)


def generate_building(
    rng,
    *,
    name="synth",
    kind=None,
    resolution_m=None,
    min_resolution_m=0.025,
    max_resolution_m=0.1,
    max_cells=1000,
    max_extent_m=60.0,
    corridor_width_m=(1.5, 3.0),
    wide_corridor_width_m=(2.5, 4.5),
    wide_corridor_prob=0.25,
    hall_width_m=(5.0, 13.0),
    room_width_m=(3.0, 6.5),
    room_depth_m=(3.5, 8.0),
    door_width_m=(0.75, 1.2),
    wide_door_prob=0.1,
    wall_thickness_m=(0.1, 0.3),
    furniture_prob=0.7,
    leg_furniture_prob=0.6,
    noise_prob=0.6,
    rotate_prob=0.3,
    corner_cut_prob=0.3,
    hall_aspect=3.5,
    atrium_depth_m=(8.0, 16.0),
    atrium_length_m=(10.0, 22.0),
    diagonal_corridor_prob=0.0,
    diagonal_length_m=(6.0, 16.0),
    diagonal_angle_deg=(30.0, 60.0),
    corridor_stub_prob=0.0,
    stub_length_m=(3.0, 9.0),
    passage_prob=0.0,
    passage_length_m=(4.0, 12.0),
):
    """Generate one labelled synthetic building.

    Parameters
    ----------
    rng : numpy.random.Generator or int
        Source of all randomness (an int is a seed).
    name : str, keyword-only
        Name of the building (file stem).
    kind : str or None
        Building type, one of :data:`KINDS` or :data:`EXTRA_KINDS`; None draws one of :data:`KINDS`.
    resolution_m : float or None
        Metres per cell; None draws one in [min_resolution_m, max_resolution_m] (about half
        of the buildings at exactly 0.05 m when the size allows), coarse enough that the map
        fits ``max_cells``.
    max_cells : int
        Longest side of the map in cells (respected when the resolution is drawn).
    max_extent_m : float
        Longest side of the building plan in metres (room bands shrink to fit).
    corridor_width_m, hall_width_m, room_width_m, room_depth_m : (float, float)
        Ranges (metres) of corridor width, wide-hall width, office width along the corridor
        and depth of one row of offices.
    hall_aspect : float
        A wide hall labelled corridor (kind ``hall``) is at least this many times as long as
        it is wide (the blocks along it are stretched to fit).
    atrium_depth_m, atrium_length_m : (float, float)
        Ranges (metres) of the big hall of an ``atrium`` building, which is one room.
    wide_corridor_width_m : (float, float)
        Corridor widths (metres) of the ``wide_corridor_prob`` share of the buildings that
        have wide corridors (like the real maps' 3–5 m corridors).
    door_width_m : (float, float)
        Range of door openings (metres); ``wide_door_prob`` of the doors are 1.3–1.5 m.
        Openings are always kept within 0.7–1.5 m.
    wall_thickness_m : (float, float)
        Range of wall thickness (metres); at least two cells.
    furniture_prob, noise_prob, rotate_prob, corner_cut_prob : float
        Probability that the building has furniture, sensor noise, an arbitrary rotation,
        and (per outer corner) a diagonal or rounded corner.
    diagonal_corridor_prob : float
        Probability that a corridor at ``diagonal_angle_deg`` (degrees, drawn) to the plan,
        ``diagonal_length_m`` long (drawn), leaves the longest corridor through the rooms.
    diagonal_length_m, diagonal_angle_deg : (float, float)
        Ranges of the diagonal corridor's length (metres) and angle to its parent corridor.
    corridor_stub_prob : float
        Probability that one to three dead-end corridors (0.6–1 times the corridor's width,
        at least 1.2 m, ``stub_length_m`` long) leave the corridors at right angles.
    stub_length_m : (float, float)
        Range of the stubs' length (metres).
    passage_prob : float
        Probability that a stretch of ``passage_length_m`` (drawn, at most half the corridor
        rectangle's length) of one corridor has no rooms on either side: a passage between
        wings whose walls are outer walls, without doors (like the real maps' connecting
        corridors); the rooms along it are given up (at least three rooms stay).
    passage_length_m : (float, float)
        Range of the passage's length (metres).
    leg_furniture_prob : float
        Share of the furnished buildings whose furniture is drawn as a laser sees it at leg
        height (table legs, four single-cell legs per chair, as in the real ``_furnitures``
        maps) rather than as solid desks, tables and chairs.

    Returns
    -------
    SynthBuilding
    """
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    _check_range("corridor_width_m", corridor_width_m)
    _check_range("hall_width_m", hall_width_m)
    _check_range("atrium_depth_m", atrium_depth_m)
    _check_range("atrium_length_m", atrium_length_m)
    _check_range("diagonal_length_m", diagonal_length_m)
    _check_range("diagonal_angle_deg", diagonal_angle_deg)
    _check_range("stub_length_m", stub_length_m)
    _check_range("passage_length_m", passage_length_m)
    if not diagonal_angle_deg[1] < 90.0:
        raise ConfigError(f"synth diagonal_angle_deg: must stay below 90 degrees, found {diagonal_angle_deg}")
    if not hall_aspect > 0:
        raise ConfigError(f"synth hall_aspect: must be positive, found {hall_aspect}")
    _check_range("wide_corridor_width_m", wide_corridor_width_m)
    _check_range("room_width_m", room_width_m)
    _check_range("room_depth_m", room_depth_m)
    _check_range("door_width_m", door_width_m)
    _check_range("wall_thickness_m", wall_thickness_m)
    if room_width_m[1] < 2.0 * room_width_m[0]:
        raise ConfigError(f"synth room_width_m: upper bound must be at least twice the lower, found {room_width_m}")
    if resolution_m is not None and not resolution_m > 0:
        raise ConfigError(f"synth resolution_m: must be positive, found {resolution_m}")
    if not (0 < min_resolution_m <= max_resolution_m):
        raise ConfigError(f"synth min/max_resolution_m: need 0 < min <= max, found {min_resolution_m}, "
                          f"{max_resolution_m}")
    if max_cells < 50 or max_extent_m < 10.0:
        raise ConfigError(f"synth max_cells / max_extent_m: too small ({max_cells}, {max_extent_m})")
    kind = kind if kind is not None else KINDS[int(rng.integers(len(KINDS)))]
    if rng.random() < wide_corridor_prob:
        corridor_width_m = wide_corridor_width_m
    sizes = dict(corridor_width_m=corridor_width_m, hall_width_m=hall_width_m, room_width_m=room_width_m,
                 room_depth_m=room_depth_m, atrium_depth_m=atrium_depth_m, atrium_length_m=atrium_length_m,
                 hall_aspect=hall_aspect)
    if kind == "polyring":
        return _polyring_building(rng, name, res_range=(resolution_m, min_resolution_m, max_resolution_m),
                                  max_cells=max_cells, max_extent_m=max_extent_m, sizes=sizes,
                                  room_width_m=room_width_m, door_width_m=door_width_m, wide_door_prob=wide_door_prob,
                                  wall_thickness_m=wall_thickness_m, furniture_prob=furniture_prob,
                                  leg_furniture_prob=leg_furniture_prob, noise_prob=noise_prob)

    # 1-2. plan in metres
    t = _sample_tartan(rng, kind, sizes)
    t.rows = _cap_extent(t.rows, max_extent_m)
    t.cols = _cap_extent(t.cols, max_extent_m)
    corridor_m, rooms_m, corners_m, (ext_r, ext_c) = _plan_spaces(rng, t)

    # 3. resolution and snapping
    theta = float(rng.uniform(0.0, math.pi / 2)) if rng.random() < rotate_prob else 0.0
    margin_m = float(rng.uniform(0.3, 1.5))
    t_m = _u(rng, wall_thickness_m)
    cs, sn = abs(math.cos(theta)), abs(math.sin(theta))
    span_m = max(ext_r * cs + ext_c * sn, ext_r * sn + ext_c * cs) + 2 * (margin_m + 2 * t_m) + 0.5
    res = _pick_resolution(rng, span_m, resolution_m, min_resolution_m, max_resolution_m, max_cells)
    t_c = max(2, int(round(t_m / res)))
    t_ext = max(t_c, int(round(t_m * rng.uniform(1.0, 1.6) / res)))
    s = t_c + 1  # wall window: a cell is wall if its s-window sees two spaces
    off = int(math.ceil(margin_m / res)) + t_ext + 2

    def snap(rect):
        return tuple(off + int(round(v / res)) for v in rect)

    H = 2 * off + int(round(ext_r / res))
    W = 2 * off + int(round(ext_c / res))
    spaces = [None, (CORRIDOR, [snap(r) for r in corridor_m])]  # id 0 = outside, 1 = corridor
    spaces += [(ROOM, [snap(r)]) for r in rooms_m]
    sid = np.zeros((H, W), dtype=np.int32)
    for k in range(1, len(spaces)):
        for r0, c0, r1, c1 in spaces[k][1]:
            sid[r0:r1, c0:c1] = k

    # Corners cut diagonally or rounded (pentagon- and octagon-like outlines).
    for rect_m, (top, left) in corners_m:
        if rng.random() >= corner_cut_prob:
            continue
        r0, c0, r1, c1 = snap(rect_m)
        a = (r1 - r0) * float(rng.uniform(0.3, 0.85))
        b = (c1 - c0) * float(rng.uniform(0.3, 0.85))
        rr, cc = np.mgrid[r0:r1, c0:c1].astype(np.float64)
        dr = (rr - r0 + 0.5) if top else (r1 - rr - 0.5)
        dc = (cc - c0 + 0.5) if left else (c1 - cc - 0.5)
        if rng.random() < 0.6:
            cut = dr / a + dc / b < 1.0
        else:
            rad = min(a, b)
            cut = (dr < rad) & (dc < rad) & ((rad - dr) ** 2 + (rad - dc) ** 2 > rad * rad)
        sid[r0:r1, c0:c1][cut] = 0
    # A corridor at an angle to the plan, through the rooms (like lab_ipa's diagonal one).
    bounds = (off, off, H - off, W - off)
    # ``strips``: some corridor strip was cut through the rooms (diagonal corridor or stubs).
    strips = diagonal_corridor_prob > 0 and rng.random() < diagonal_corridor_prob and _corridor_strip(
        rng, sid, spaces[1][1], res, bounds, diagonal_length_m, diagonal_angle_deg, window=s)
    # Dead-end corridor stubs at right angles (like intel's), one to three.
    if corridor_stub_prob > 0 and rng.random() < corridor_stub_prob:
        for _ in range(int(rng.integers(1, 4))):
            strips |= _corridor_strip(rng, sid, spaces[1][1], res, bounds, stub_length_m, (90.0, 90.0), window=s,
                                      width_factor=(0.6, 1.0), longest=False, min_width_m=1.2)
    area = np.bincount(sid.ravel(), minlength=len(spaces)) * res * res
    alive = [k >= 1 and (k == 1 or area[k] >= _MIN_ROOM_AREA_M2) for k in range(len(spaces))]
    if passage_prob > 0 and rng.random() < passage_prob:
        _passage(rng, sid, spaces, alive, res, s, passage_length_m)
    if t.room_void_prob > 0:  # isolated rooms along a hall; at least three rooms stay
        living = [k for k in range(2, len(spaces)) if alive[k]]
        n_void = min(int(rng.binomial(len(living), t.room_void_prob)), max(len(living) - 3, 0))
        for k in rng.choice(living, size=n_void, replace=False) if n_void else ():
            alive[int(k)] = False

    # 4. doors, breadth first from the corridor
    margin = s + max(2, int(round(0.15 / res)))
    w_lo = int(math.ceil(_DOOR_MIN_M / res - 1e-9))
    w_hi = int(math.floor(_DOOR_MAX_M / res + 1e-9))

    def door_width():
        return int(np.clip(round(_door_width_m(rng, wide_door_prob, door_width_m) / res), w_lo, w_hi))

    segs = {}
    for a in range(1, len(spaces)):
        for b in range(a + 1, len(spaces)):
            if alive[a] and alive[b]:
                sg = _segments(spaces[a][1], spaces[b][1])
                if sg:
                    segs[a, b] = sg

    def add_door(a, b):
        key = (min(a, b), max(a, b))
        options = list(segs.get(key, ()))
        order = rng.permutation(len(options))
        for i in order:
            d = _try_door(rng, sid, options[i], key, door_width(), s, margin, doors)
            if d is not None:
                doors.append(d)
                return True
        return False

    doors = []
    reached = {1}
    rooms_alive = [k for k in range(2, len(spaces)) if alive[k]]
    # Rooms on the corridor: most get their door there, the rest through a neighbour.
    for k in rooms_alive:
        if (1, k) in segs and rng.random() < 0.92 and add_door(1, k):
            reached.add(k)
    while True:
        grown = False
        for k in rooms_alive:
            if k in reached:
                continue
            nbrs = [j for j in reached if (min(j, k), max(j, k)) in segs]
            rng.shuffle(nbrs)
            nbrs.sort(key=lambda j: j != 1)  # the corridor first when it is a neighbour
            for j in nbrs:
                if add_door(j, k):
                    reached.add(k)
                    grown = True
                    break
        if not grown:
            break
    for k in rooms_alive:
        if k not in reached:
            alive[k] = False
    # Extra doors: a second door to the corridor for long rooms, and doors between rooms.
    for (a, b), sg in segs.items():
        if not (a in reached and b in reached):
            continue
        if any((d[4], d[5]) in ((a, b), (b, a)) for d in doors):
            if a == 1 and max(sg_[3] - sg_[2] for sg_ in sg) * res > 6.0 and rng.random() < 0.25:
                add_door(a, b)
            continue
        if rng.random() < (t.extra_door_prob if a > 1 else 0.2):
            add_door(a, b)
    for k in range(len(spaces)):
        if not alive[k]:
            sid[sid == k] = 0

    # 5. raster: walls, openings, labels, ground truth
    wall, inside = _walls(sid, s, t_ext + 1)
    gt_line = np.zeros((H, W), dtype=bool)
    door_boxes = []
    for axis, line, start, width, first, second in doors:
        reg = _door_region(axis, line, start, width, s + 1, s + 1, sid.shape)
        wall[reg] &= ~inside[reg]
        gt_line[_door_region(axis, line, start, width, 1, 1, sid.shape)] = True
        # The doorway square: the opening, one cell wider, about as deep as it is wide.
        depth = width * float(rng.uniform(0.85, 1.15))
        beyond = max(4.0, depth - t_c)
        d1 = max(2, int(round(beyond * float(rng.uniform(0.3, 0.7)))))
        d2 = max(2, int(round(beyond)) - d1)
        band_lo = line - s + s // 2 + 1  # first wall row of this boundary (see wall above)
        band_hi = line + s // 2  # one past the last
        door_boxes.append((_door_region(axis, band_lo, start - 1, width + 2, d1, 0, sid.shape),
                           _door_region(axis, band_hi, start - 1, width + 2, 0, d2, sid.shape),
                           _door_region(axis, band_lo, start - 1, width + 2, 0, band_hi - band_lo, sid.shape),
                           (first, second)))
    free = inside & ~wall
    if strips:  # slivers the strips left behind walls: free pockets not joined to the corridor
        comp, n = ndi.label(free, structure=_N8)
        joined = np.bincount(comp[free & (sid == 1)], minlength=n + 1) > 0
        joined[0] = True
        pocket = ~joined[comp]
        wall |= pocket
        free &= ~pocket
    space_kind = np.array([-1] + [sp[0] for sp in spaces[1:]], dtype=np.int8)
    cls = np.where(free, space_kind[sid], -1).astype(np.int8)
    for *regs, (first, second) in door_boxes:
        for reg in regs:
            sel = free[reg] & ((sid[reg] == first) | (sid[reg] == second))
            cls[reg][sel] = DOORWAY
    gt = np.where(free & ~gt_line, 255, 0).astype(np.uint8)

    # 6. furniture, rotation, noise
    state = np.full((H, W), _UNK, dtype=np.uint8)
    state[wall] = _OCC
    state[free] = _FREE
    halls = {2 + i: style for i, r in enumerate(rooms_m) for rect, style in t.hall_rects if r == rect}
    _add_furniture(rng, state, cls, free=free, sid=sid, spaces=spaces, alive=alive, halls=halls, window=s,
                   res=res, strips=strips, furniture_prob=furniture_prob, leg_furniture_prob=leg_furniture_prob)

    if theta:
        state, cls, gt, sid = _rotate([state, cls, gt, sid], theta, [_UNK, -1, 0, 0])
    if rng.random() < noise_prob:
        plan_wall = (state == _OCC) & (gt == 0)
        state, cls = _add_noise(rng, state, cls, sid, plan_wall, space_kind, float(rng.uniform(0.2, 1.0)))

    return _finish(name, res, state, cls, gt, margin_m, kind, len(doors))



def _finish(name, res, state, cls, gt, margin_m, kind, n_doors):
    """The last step of every building: keep the free space reachable from the corridor,
    crop to the building plus a margin of unknown, and wrap the arrays."""
    # Only the free space reachable from the corridor is kept (furniture or noise can cut off
    # a pocket; such a pocket becomes occupied).
    comp, n = ndi.label(state == _FREE, structure=_N8)
    if n > 1:
        corr = np.bincount(comp[cls == CORRIDOR], minlength=n + 1)
        corr[0] = -1
        main = int(np.argmax(corr))
        lost = (comp > 0) & (comp != main)
        state[lost] = _OCC
        cls[lost] = -1

    # Crop to the building plus a margin of unknown.
    rows = np.flatnonzero((state != _UNK).any(axis=1))
    cols = np.flatnonzero((state != _UNK).any(axis=0))
    pad = int(math.ceil(margin_m / res)) + 1
    r0, r1 = max(rows[0] - pad, 0), min(rows[-1] + pad + 1, state.shape[0])
    c0, c1 = max(cols[0] - pad, 0), min(cols[-1] + pad + 1, state.shape[1])
    state, cls, gt = state[r0:r1, c0:c1], cls[r0:r1, c0:c1], gt[r0:r1, c0:c1]

    occupancy = np.choose(state, [FREE_VALUE, OCCUPIED_VALUE, UNKNOWN_VALUE]).astype(np.uint8)
    labels = np.where(state == _FREE, cls, -1).astype(np.int8)
    log.debug("%s: %s, %dx%d cells at %.3f m, %d doors", name, kind, *state.shape, res, n_doors)
    return SynthBuilding(name=name, resolution=res, occupancy=np.ascontiguousarray(occupancy),
                         labels=np.ascontiguousarray(labels), gt_segmentation=np.ascontiguousarray(gt))


# --------------------------------------------------------------------------- ring around a core


def _polygon_vertices(u, o):
    """Vertices of the convex polygon {x : x·u_k <= o_k for all k}, the sides' normals ``u``
    (N, 2) in angular order: vertex k joins side k and side k + 1."""
    n = len(u)
    out = np.empty((n, 2))
    for k in range(n):
        j = (k + 1) % n
        out[k] = np.linalg.solve(np.array([u[k], u[j]]), np.array([o[k], o[j]]))
    return out


def _side_span(u, o, k):
    """(lo, hi) of side k of the polygon (normals ``u``, offsets ``o``) along its tangent
    (−u_y, u_x)."""
    v = np.array([-u[k][1], u[k][0]])
    vert = _polygon_vertices(u, o)
    a, b = float(vert[k - 1] @ v), float(vert[k] @ v)
    return min(a, b), max(a, b)


def _polyring_plan(rng, s, max_extent_m):
    """A ring corridor around a core, in metres about the building's centre: a convex polygon
    of 4–8 sides (now and then 3) at any angle, its sides' directions and distances jittered
    (irregular, not regular polygons), the corridor's width drawn per side half of the time;
    one row of rooms outside it (some sides bare: the corridor runs along the outer wall
    there) and a core of wedge rooms, one big room, or a courtyard. Returns a dict of the
    sides' normals ``u`` (N, 2) and the offsets of the core's, the ring's and the outer
    polygon (``core``, ``ring``, ``outer``) and the core's style."""
    n = int(rng.choice([3, 4, 5, 6, 7, 8], p=[0.05, 0.25, 0.2, 0.2, 0.1, 0.2]))
    step = 2.0 * math.pi / n
    ang = float(rng.uniform(0.0, 2.0 * math.pi)) + step * np.arange(n)
    if rng.random() < 0.6:
        ang = ang + rng.uniform(-0.12, 0.12, n) * step
    u = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    w0 = _u(rng, s["corridor_width_m"])
    width = np.full(n, w0)
    if rng.random() < 0.5:  # irregular widths: the corridor widens and narrows side by side
        width = np.maximum(w0 * rng.uniform(0.75, 1.35, n), 1.2)
    depth = _u(rng, s["room_depth_m"]) * rng.uniform(0.85, 1.15, n)
    bare = rng.random(n) < 0.12
    if bare.sum() > n - 2:
        bare[:] = False
    depth = np.where(bare, 0.0, depth)
    core = float(rng.uniform(3.0, 11.0)) * rng.uniform(0.9, 1.1, n)
    # Shrink the core and the rooms (not the corridor) until the building fits.
    for _ in range(40):
        outer = core + width + depth + 0.01
        if 2.0 * np.abs(_polygon_vertices(u, outer)).max() <= max_extent_m:
            break
        core = np.maximum(core * 0.92, 2.0)
        depth = np.where(bare, 0.0, np.maximum(depth * 0.92, 3.0))
    style = str(rng.choice(["wedges", "one", "void"], p=[0.55, 0.2, 0.25]))
    return dict(u=u, core=core, ring=core + width, outer=core + width + depth + 0.01, bare=bare, style=style)


def _polyring_spaces(rng, plan, X, room_width_m):
    """Space ids of the cells at positions ``X`` (H, W, 2) metres: 1 corridor, 2… rooms, 0
    outside; and per room (id → (side, (lo, hi) along that side, "outer" | "core"))."""
    u = plan["u"]
    proj = X @ u.T  # (H, W, N)
    p_core = proj - plan["core"]
    p_ring = proj - plan["ring"]
    p_out = proj - plan["outer"]
    in_core = p_core.max(axis=2) < 0
    in_ring = (p_ring.max(axis=2) < 0) & ~in_core
    in_band = (p_out.max(axis=2) < 0) & ~in_core & ~in_ring
    sid = np.zeros(X.shape[:2], dtype=np.int32)
    sid[in_ring] = 1
    rooms = {}
    nxt = 2

    def fill(mask, zone, offsets, where, lo_w):
        nonlocal nxt
        for k in range(len(u)):
            if where == "outer" and plan["bare"][k]:
                continue
            sel = mask & (zone == k)
            if not sel.any():
                continue
            v = np.array([-u[k][1], u[k][0]])
            lo, hi = _side_span(u, offsets, k)
            edges = _cuts(rng, lo, hi, (lo_w, max(room_width_m[1], 2.0 * lo_w)))
            t = X[sel] @ v
            b = np.searchsorted(np.asarray(edges[1:-1]), t)  # the end rooms take the corner pieces
            ids = np.zeros(X.shape[:2], dtype=np.int32)
            ids[sel] = nxt + b
            sid[sel] = ids[sel]
            for i in range(len(edges) - 1):
                rooms[nxt + i] = (k, (edges[i], edges[i + 1]), where)
            nxt += len(edges) - 1

    fill(in_band, np.argmax(p_ring, axis=2), plan["ring"], "outer", room_width_m[0])
    if plan["style"] == "wedges":
        fill(in_core, np.argmax(p_core, axis=2), plan["core"], "core", max(room_width_m[0], 3.0))
    elif plan["style"] == "one":
        sid[in_core] = nxt
        rooms[nxt] = (None, None, "core")
        nxt += 1
    return sid, rooms


def _polyring_building(rng, name, *, res_range, max_cells, max_extent_m, sizes, room_width_m, door_width_m,
                       wide_door_prob, wall_thickness_m, furniture_prob, leg_furniture_prob, noise_prob):
    """Kind ``polyring``: a ring corridor around a core (see :func:`_polyring_plan`), walls
    at any angle, doors cut across the walls where they are, pillars at the ring's corners
    and furniture (benches, cabinets) along its walls now and then."""
    resolution_m, min_res, max_res = res_range
    plan = _polyring_plan(rng, sizes, max_extent_m)
    u = plan["u"]
    vert = _polygon_vertices(u, plan["outer"])
    margin_m = float(rng.uniform(0.3, 1.5))
    t_m = _u(rng, wall_thickness_m)
    ext = 2.0 * np.abs(vert).max()
    span_m = ext + 2 * (margin_m + 2 * t_m) + 0.5
    res = _pick_resolution(rng, span_m, resolution_m, min_res, max_res, max_cells)
    t_c = max(2, int(round(t_m / res)))
    s = t_c + 1
    off = int(math.ceil(margin_m / res)) + t_c + 2
    n_cells = int(math.ceil(ext / res)) + 2 * off
    g = (np.arange(n_cells) + 0.5) * res - n_cells * res / 2.0
    X = np.stack(np.meshgrid(g, g, indexing="ij")[::-1], axis=2)  # (x, y) = (col, row) in metres
    sid, rooms = _polyring_spaces(rng, plan, X, room_width_m)
    area = np.bincount(sid.ravel(), minlength=max(rooms, default=1) + 1) * res * res
    for k in list(rooms):
        if area[k] < _MIN_ROOM_AREA_M2:
            sid[sid == k] = 0
            del rooms[k]

    # Doors: (normal, line offset, tangent, centre along it, width m, first id, second id).
    w_lo, w_hi = _DOOR_MIN_M, _DOOR_MAX_M
    half_band = (s + 1) * res

    def door_width():
        w = _door_width_m(rng, wide_door_prob, door_width_m)
        return float(np.clip(round(w / res) * res, w_lo, w_hi))

    doors = []

    def try_door(nrm, line, tan, lo, hi, first, second):
        wd = door_width()
        keep = 0.5 * wd + (s + 2) * res + 0.15
        if hi - lo < 2 * keep:
            return False
        for _ in range(6):
            tc = float(rng.uniform(lo + keep, hi - keep))
            if any(np.allclose(d[0], nrm) and abs(d[1] - line) < 1e-6 and abs(d[3] - tc) < 0.5 * (wd + d[4]) + 0.4
                   for d in doors):
                continue
            n_ = X @ nrm - line
            t_ = X @ tan - tc
            near = (np.abs(t_) <= 0.5 * wd + 2 * res) & (np.abs(n_) <= half_band)
            if not near.any():
                continue
            if (sid[near & (n_ < -res)] == first).all() and (sid[near & (n_ > res)] == second).all():
                doors.append((nrm, line, tan, tc, wd, first, second))
                return True
        return False

    for k, (side, span, where) in rooms.items():
        if side is None:  # the core as one room: a door on one or two of its sides
            for j in rng.permutation(len(u))[: int(rng.integers(1, 3))]:
                v = np.array([-u[j][1], u[j][0]])
                lo, hi = _side_span(u, plan["core"], j)
                try_door(u[j], plan["core"][j], v, lo, hi, k, 1)
            continue
        v = np.array([-u[side][1], u[side][0]])
        offs = plan["ring"] if where == "outer" else plan["core"]
        flo, fhi = _side_span(u, offs, side)
        lo, hi = max(span[0], flo), min(span[1], fhi)
        first, second = (1, k) if where == "outer" else (k, 1)
        for _ in range(1 + int(rng.random() < 0.15)):
            try_door(u[side], offs[side], v, lo, hi, first, second)
    # Doors between neighbouring outer rooms of one side, now and then.
    by_side = {}
    for k, (side, span, where) in rooms.items():
        if where == "outer":
            by_side.setdefault(side, []).append((span, k))
    for side, lst in by_side.items():
        lst.sort()
        for (sa, a), (sb, b) in zip(lst, lst[1:]):
            if rng.random() < 0.15:
                v = np.array([-u[side][1], u[side][0]])
                base = plan["ring"][side]
                try_door(v, sa[1], u[side], base, plan["outer"][side], a, b)
    reached = {1}  # rooms joined to the corridor, directly or through other rooms
    grown = True
    while grown:
        grown = False
        for d in doors:
            if (d[5] in reached) != (d[6] in reached):
                reached |= {d[5], d[6]}
                grown = True
    for k in list(rooms):
        if k not in reached:
            sid[sid == k] = 0
            del rooms[k]
    doors = [d for d in doors if d[5] in reached and d[6] in reached]

    # Raster: walls, openings, labels, ground truth (as in generate_building's step 5).
    wall, inside = _walls(sid, s, s)
    gt_line = np.zeros(sid.shape, dtype=bool)
    boxes = []
    for nrm, line, tan, tc, wd, first, second in doors:
        n_ = X @ nrm - line
        t_ = X @ tan - tc
        opening = (np.abs(t_) <= 0.5 * wd) & (np.abs(n_) <= half_band)
        wall &= ~(opening & inside)
        gt_line |= (np.abs(t_) <= 0.5 * wd + res) & (np.abs(n_) <= res)
        depth = wd * float(rng.uniform(0.85, 1.15))
        beyond = max(4.0 * res, depth - t_c * res)
        d1 = beyond * float(rng.uniform(0.3, 0.7))
        wall_half = 0.5 * s * res
        box = (np.abs(t_) <= 0.5 * wd + res) & (n_ >= -wall_half - d1) & (n_ <= wall_half + beyond - d1)
        boxes.append((box & ((sid == first) | (sid == second))))
    free = inside & ~wall
    space_kind = np.full(int(sid.max()) + 1, ROOM, dtype=np.int8)
    space_kind[0] = -1
    space_kind[1] = CORRIDOR
    cls = np.where(free, space_kind[sid], -1).astype(np.int8)
    for box in boxes:
        cls[box & free] = DOORWAY
    gt = np.where(free & ~gt_line, 255, 0).astype(np.uint8)

    # Furniture: rooms as in the offices; the ring's pillars and benches.
    state = np.full(sid.shape, _UNK, dtype=np.uint8)
    state[wall] = _OCC
    state[free] = _FREE
    furn = np.zeros(sid.shape, dtype=bool)
    keep_clear = ndi.distance_transform_edt(cls != DOORWAY) < 0.6 / res
    if rng.random() < furniture_prob:
        furnish = _furnish_room_legs if rng.random() < leg_furniture_prob else _furnish_room
        for k in rooms:
            if rng.random() > 0.8:
                continue
            room = ndi.binary_erosion(free & (sid == k), iterations=1)
            if not room.any():
                continue
            rr, cc = np.nonzero(room)
            furnish(rng, furn, (rr.min(), cc.min(), rr.max() + 1, cc.max() + 1), res, keep_clear | ~room)
    corridor = free & (sid == 1)
    if rng.random() < 0.5:  # pillars at the ring's inner corners
        rad = float(rng.uniform(0.15, 0.3))
        for vx in _polygon_vertices(u, plan["core"]):
            p = vx * (1.0 + (rad + 0.5 * s * res) / max(np.linalg.norm(vx), 1e-9))
            r, c = (p[1] + n_cells * res / 2.0) / res - 0.5, (p[0] + n_cells * res / 2.0) / res - 0.5
            _disc(furn, r, c, rad / res, keep_clear | ~corridor)
    if rng.random() < 0.35:  # benches and cabinets along the ring's walls, leaving 1 m clear
        for _ in range(int(rng.integers(1, 6))):
            k = int(rng.integers(len(u)))
            v = np.array([-u[k][1], u[k][0]])
            lo, hi = _side_span(u, plan["core"], k)
            deep = float(rng.uniform(0.3, 0.6))
            if plan["ring"][k] - plan["core"][k] - deep < 1.2:
                continue
            tc, ln = float(rng.uniform(lo, hi)), float(rng.uniform(0.5, 2.0))
            inner = rng.random() < 0.5
            line = plan["core"][k] + 0.5 * s * res if inner else plan["ring"][k] - 0.5 * s * res
            n_ = X @ u[k] - line
            piece = (np.abs(X @ v - tc) <= 0.5 * ln) & ((n_ >= 0) & (n_ <= deep) if inner else (n_ <= 0) & (n_ >= -deep))
            piece &= corridor
            if piece.any() and not (piece & keep_clear).any():
                furn |= piece
    furn &= free
    state[furn] = _OCC
    cls[furn] = -1
    if rng.random() < noise_prob:
        plan_wall = (state == _OCC) & (gt == 0)
        state, cls = _add_noise(rng, state, cls, sid, plan_wall, space_kind, float(rng.uniform(0.2, 1.0)))
    return _finish(name, res, state, cls, gt, margin_m, "polyring", len(doors))


def _check_range(key, v):
    try:
        lo, hi = (float(x) for x in v)
    except (TypeError, ValueError):
        raise ConfigError(f"synth {key}: expected [low, high] in metres, found {v!r}") from None
    if not (0 < lo <= hi):
        raise ConfigError(f"synth {key}: expected 0 < low <= high, found {v!r}")


# --------------------------------------------------------------------------- files


def _replace_write(path, data):
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def _png_bytes(array):
    import io

    buf = io.BytesIO()
    Image.fromarray(array).save(buf, format="PNG")
    return buf.getvalue()


def write_building(b, out_dir, *, legend_colours=DEFAULT_COLOURS):
    """Write a building as map_server files plus its labels and ground truth.

    Files (byte-deterministic, each written to a temporary name and moved into place):
    ``NAME.pgm`` (binary P5), ``NAME.yaml`` (map_server, trinary), ``NAME_labels.png``
    (RGB: each class in its legend colour, non-free cells in the ``wall`` colour, black by
    default) and ``NAME_gt_segmentation.png`` (grey).

    Parameters
    ----------
    b : SynthBuilding
    out_dir : str or Path
        Existing folder (created if missing).
    legend_colours : dict of str to (int, int, int), keyword-only
        Class name → RGB; must name every class of :data:`CLASSES`.

    Returns
    -------
    list of Path
        The four files, in the order above.
    """
    out_dir = Path(out_dir)
    missing = [c for c in CLASSES if c not in legend_colours]
    if missing:
        raise ConfigError(f"synth legend: no colour for class {', '.join(missing)}")
    lut = np.zeros((len(CLASSES) + 1, 3), dtype=np.uint8)
    for i, c in enumerate(CLASSES):
        lut[i] = legend_colours[c]
    lut[-1] = legend_colours.get("wall", (0, 0, 0))
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir}: exists and is not a folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    H, W = b.occupancy.shape
    pgm = out_dir / f"{b.name}.pgm"
    yml = out_dir / f"{b.name}.yaml"
    lab = out_dir / f"{b.name}_labels.png"
    gtp = out_dir / f"{b.name}_gt_segmentation.png"
    _replace_write(pgm, b"P5\n%d %d\n255\n" % (W, H) + np.ascontiguousarray(b.occupancy, dtype=np.uint8).tobytes())
    _replace_write(yml, (
        f"image: {pgm.name}\n"
        f"resolution: {b.resolution!r}\n"
        "origin: [0.0, 0.0, 0.0]\n"
        "negate: 0\n"
        "occupied_thresh: 0.65\n"
        "free_thresh: 0.196\n"
        "mode: trinary\n").encode())
    idx = np.where(b.labels >= 0, b.labels, len(CLASSES)).astype(np.intp)
    _replace_write(lab, _png_bytes(lut[idx]))
    _replace_write(gtp, _png_bytes(np.ascontiguousarray(b.gt_segmentation, dtype=np.uint8)))
    return [pgm, yml, lab, gtp]


def _whole_building(seed: int, i: int, name: str, kw: dict, attempts: int = 10) -> SynthBuilding:
    """Building ``i`` of ``seed`` (:func:`synth_buildings`): the first draw of the streams
    ``[seed, i]``, ``[seed, i, 1]``, … that holds every class."""
    for attempt in range(attempts):
        key = [seed, i] if attempt == 0 else [seed, i, attempt]
        b = generate_building(np.random.default_rng(key), name=name, **kw)
        if np.isin(np.arange(len(CLASSES)), b.labels).all():
            return b
    raise ConfigError(f"synth {name}: none of {attempts} draws of the {kw.get('kind')} building held every "
                      f"class ({', '.join(CLASSES)}); change its parameters")


def synth_buildings(out_dir, *, count=8, seed=0, progress=None, legend_colours=DEFAULT_COLOURS, kinds=KINDS,
                    **params):
    """Generate and write ``count`` buildings ``synth_000``, ``synth_001``, …

    Building i uses its own stream ``numpy.random.default_rng([seed, i])`` and the type
    ``kinds[(seed + i) % len(kinds)]``, so any ``count`` consecutive buildings cover the
    types evenly and building i does not depend on ``count``. A draw that lacks a class
    (every room left without a door, a plan of corridor only) is drawn again from the stream
    ``[seed, i, attempt]``: ``topomap train`` needs every class in every map.

    Parameters
    ----------
    out_dir : str or Path
        Output folder (created if missing).
    count : int, keyword-only
        Number of buildings (≥ 1).
    seed : int
        Base seed (≥ 0).
    progress : callable(str) or None
        Called with one line per building written.
    legend_colours : dict
        Colours of the labels PNG, see :func:`write_building`.
    kinds : sequence of str
        The types to rotate over (default :data:`KINDS`; :data:`EXTRA_KINDS` may be added).
    **params
        Passed on to :func:`generate_building` (``kind`` fixes the type of all buildings).

    Returns
    -------
    list of SynthBuilding
    """
    if int(count) < 1:
        raise ConfigError(f"synth count: must be at least 1, found {count}")
    if int(seed) < 0:
        raise ConfigError(f"synth seed: must be >= 0, found {seed}")
    kinds = tuple(kinds)
    bad = [k for k in kinds if k not in KINDS + EXTRA_KINDS]
    if not kinds or bad:
        raise ConfigError(f"synth kinds: unknown building type(s) {', '.join(map(repr, bad)) or '(none given)'}, "
                          f"expected some of {', '.join(KINDS + EXTRA_KINDS)}")
    out = []
    for i in range(int(count)):
        name = f"synth_{i:03d}"
        kw = dict(params)
        kw.setdefault("kind", kinds[(int(seed) + i) % len(kinds)])
        b = _whole_building(int(seed), i, name, kw)
        write_building(b, out_dir, legend_colours=legend_colours)
        out.append(b)
        if progress is not None:
            progress(f"{name}: {kw['kind']}, {b.occupancy.shape[1]}x{b.occupancy.shape[0]} cells at "
                     f"{b.resolution:g} m")
    return out
