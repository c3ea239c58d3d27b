"""Pose invariance: the same building, rotated and resampled, should give the same answer.

Each benchmark building of ``../shared/data/ipa/maps/`` (plain and furnished) is rotated by
10°, 17°, 30° and 45° and resampled to 0.025 m and 0.1 m, built with the default model (or
``--model``) with doors as edges, and its segments are scored with the benchmark's recall and
precision against the ground truth carried through the same transformation. The table gives
R / P per condition, averaged over the maps, next to the map as given, and the time per map.

How the maps are transformed (one routine for every condition): every output cell is
sampled at 4 x 4 points mapped back into the source image (nearest source pixel); the cell is
free when at most a quarter of its samples fall on occupied pixels (or off the image). A
thin wall therefore stays closed at any angle (a 1-pixel wall crossing a cell diagonally
covers well over a quarter of the cells it passes through), and doors narrow by at most a
cell, as a map of the rotated building drawn at that resolution would show them. At 0.1 m a
cell is free only when all four pixels it covers are free; at 0.025 m each pixel becomes four
cells.

How the ground truth is carried: rooms are the benchmark's (8-connected free components of
``NAME_gt_segmentation.png`` with more than 100 pixels), as an image of room ids. The id
image is filled (every pixel takes the id of the nearest room pixel, so the thin lines that
close the rooms disappear) and sampled at each output cell centre, nearest neighbour, on the
free cells of the transformed *plain* map only. Rotating the ground-truth picture instead
would break its one-pixel lines. The furnished map is scored against the same rooms, as the
benchmark does. The size filter of rooms and segments (more than 100 pixels at 0.05 m) is
kept as an area: more than 0.25 m².

Rooms are then what the benchmark calls a room on its own picture: 8-connected pieces of one
room id's free cells (:func:`room_pieces`). As given every id is one piece (the benchmark's
rooms are 8-connected components), so nothing changes there; on a transformed map a room that
the transformation itself cut into pieces (Freiburg101's 0.3 m² sliver of free cells between
two walls, one to three pixels wide and drawn diagonally, falls into 3-6 pieces of at most 90
pixels at 17°-45°, which no connected segment can cover beyond the size filter) is scored
piece by piece, each with the size filter, as a room that shrank under the filter already
is. The columns ``Rw`` / ``Pw`` score the whole ids instead (the figures before session 12).

    python benchmarks/invariance.py [--maps a,b] [--conditions as_given,rot17,res0.025]
                                    [--plain-only] [--pictures DIR] [--set KEY=VALUE]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import MAPS, load  # noqa: E402

BENCH_RES = 0.05
ROTATIONS = (10, 17, 30, 45)
RESOLUTIONS = (0.025, 0.1)
SUPERSAMPLE = 4
MAX_OCCUPIED_SHARE = 0.25  # of a cell's samples; more makes it occupied
MIN_AREA_M2 = 100 * BENCH_RES ** 2  # the benchmark's 100-pixel filter, as an area


@dataclass(frozen=True)
class Condition:
    name: str
    angle_deg: float
    resolution: float


def conditions() -> list[Condition]:
    out = [Condition("as_given", 0.0, BENCH_RES)]
    out += [Condition(f"rot{a}", float(a), BENCH_RES) for a in ROTATIONS]
    out += [Condition(f"res{r}", 0.0, r) for r in RESOLUTIONS]
    return out


def building_names() -> list[str]:
    return sorted(p.name[: -len("_gt_segmentation.png")] for p in MAPS.glob("*_gt_segmentation.png"))


def _sample_points(shape, angle_deg: float, scale: float):
    """Output shape and a function (rows, cols, sub-offsets) -> source (row, col) floats.

    ``scale`` = source cell size / output cell size. Rotation is about the image centre,
    counter-clockwise as drawn; the output holds the whole rotated image.
    """
    H, W = shape
    th = math.radians(angle_deg)
    cs, sn = math.cos(th), math.sin(th)
    # Rotated extent in source pixels, then in output cells.
    Hr = abs(H * cs) + abs(W * sn)
    Wr = abs(H * sn) + abs(W * cs)
    Ho = int(math.ceil(round(Hr * scale, 6)))
    Wo = int(math.ceil(round(Wr * scale, 6)))

    def to_source(r, c):
        # r, c: output coordinates in output cells (continuous, 0 at the top-left corner).
        y = r / scale - Ho / scale / 2.0
        x = c / scale - Wo / scale / 2.0
        # inverse rotation (image y points down: a counter-clockwise turn as drawn)
        xs = cs * x - sn * y
        ys = sn * x + cs * y
        return ys + H / 2.0, xs + W / 2.0

    return (Ho, Wo), to_source


def transform_free(free: np.ndarray, angle_deg: float, scale: float) -> np.ndarray:
    """Free mask of the transformed map (see the module docstring)."""
    (Ho, Wo), to_source = _sample_points(free.shape, angle_deg, scale)
    H, W = free.shape
    occ = np.zeros((Ho, Wo), dtype=np.uint8)
    rr = np.arange(Ho, dtype=np.float64)[:, None]
    cc = np.arange(Wo, dtype=np.float64)[None, :]
    for i in range(SUPERSAMPLE):
        for j in range(SUPERSAMPLE):
            sr, sc = to_source(rr + (i + 0.5) / SUPERSAMPLE, cc + (j + 0.5) / SUPERSAMPLE)
            ri = np.floor(sr).astype(np.int64)
            ci = np.floor(sc).astype(np.int64)
            ok = (ri >= 0) & (ri < H) & (ci >= 0) & (ci < W)
            f = np.zeros((Ho, Wo), dtype=bool)
            f[ok] = free[ri[ok], ci[ok]]
            occ += ~f
    return occ <= MAX_OCCUPIED_SHARE * SUPERSAMPLE * SUPERSAMPLE


def transform_ids(ids: np.ndarray, free_out: np.ndarray, angle_deg: float, scale: float) -> np.ndarray:
    """Room ids on the transformed map's free cells: the filled id image sampled at each
    output cell centre, nearest neighbour (0 elsewhere)."""
    from scipy import ndimage

    _, (ir, ic) = ndimage.distance_transform_edt(ids == 0, return_indices=True)
    filled = ids[ir, ic]
    (Ho, Wo), to_source = _sample_points(ids.shape, angle_deg, scale)
    assert (Ho, Wo) == free_out.shape
    H, W = ids.shape
    rr = np.arange(Ho, dtype=np.float64)[:, None] + 0.5
    cc = np.arange(Wo, dtype=np.float64)[None, :] + 0.5
    sr, sc = to_source(rr, cc)
    ri = np.clip(np.floor(sr).astype(np.int64), 0, H - 1)
    ci = np.clip(np.floor(sc).astype(np.int64), 0, W - 1)
    out = filled[ri, ci]
    out[~free_out] = 0
    return out.astype(np.int32)


def gt_room_ids(gt_grey: np.ndarray, *, free_above=250, min_pixels=100) -> np.ndarray:
    """The benchmark's rooms as an id image (0: no room)."""
    from scipy import ndimage

    rooms, n = ndimage.label(gt_grey > free_above, structure=np.ones((3, 3), bool))
    size = np.bincount(rooms.ravel(), minlength=n + 1)
    keep = size > min_pixels
    keep[0] = False
    new = np.zeros(n + 1, np.int32)
    new[keep] = np.arange(1, int(keep.sum()) + 1)
    return new[rooms]


def room_pieces(rooms: np.ndarray) -> np.ndarray:
    """Each 8-connected piece of one room id's cells as a room of its own (ids 1..n, 0 elsewhere):
    the benchmark's rooms are the 8-connected free components of its picture."""
    from scipy import ndimage

    out = np.zeros(rooms.shape, np.int32)
    n = 0
    objs = ndimage.find_objects(rooms)
    for rid, sl in enumerate(objs, start=1):
        if sl is None:
            continue
        pieces, k = ndimage.label(rooms[sl] == rid, structure=np.ones((3, 3), bool))
        view = out[sl]
        on = pieces > 0
        view[on] = pieces[on] + n
        n += k
    return out


def score(segments: np.ndarray, rooms: np.ndarray, *, min_pixels: float):
    """Benchmark recall / precision (%) of ``segments`` against room ids ``rooms``, with the
    size filter ``> min_pixels`` on rooms and segments. Returns (R, P, n_segments, n_rooms)."""
    r_ids, r_inv, r_size = np.unique(rooms.ravel(), return_inverse=True, return_counts=True)
    keep_r = (r_ids != 0) & (r_size > min_pixels)
    s_ids, s_inv, s_size = np.unique(segments.ravel(), return_inverse=True, return_counts=True)
    keep_s = (s_ids != 0) & (s_size > min_pixels)
    G, S = int(keep_r.sum()), int(keep_s.sum())
    gmap = np.zeros(r_ids.size, np.int64)
    gmap[keep_r] = np.arange(1, G + 1)
    smap = np.zeros(s_ids.size, np.int64)
    smap[keep_s] = np.arange(1, S + 1)
    g = gmap[r_inv.ravel()]
    s = smap[s_inv.ravel()]
    both = (g > 0) & (s > 0)
    O = np.bincount((s[both] - 1) * G + (g[both] - 1), minlength=S * G).reshape(S, G).astype(float)
    if S == 0:
        return 0.0, float("nan"), 0, G
    rec = 100.0 * (O.max(axis=0) / r_size[keep_r]).mean()
    prec = 100.0 * (O.max(axis=1) / s_size[keep_s]).mean()
    return float(rec), float(prec), S, G


def run_one(free: np.ndarray, rooms: np.ndarray, resolution: float, model, config, *, picture=None):
    from topomap.grid import FREE, OCCUPIED, grid_from_state
    from topomap.pipeline import build

    grid = grid_from_state(np.where(free, FREE, OCCUPIED).astype(np.uint8), resolution=resolution)
    t = time.perf_counter()
    c0 = time.process_time()
    result = build(grid, model, config, doors_as_edges=True)
    wall, cpu = time.perf_counter() - t, time.process_time() - c0
    r, p, ns, ng = score(result.segments, room_pieces(rooms), min_pixels=MIN_AREA_M2 / resolution ** 2)
    rw, pw, _, _ = score(result.segments, rooms, min_pixels=MIN_AREA_M2 / resolution ** 2)
    if picture is not None:
        from topomap.render import DEFAULT_PALETTE
        from topomap.render import png_bytes, render_overlay

        img = render_overlay(grid.state, result.labels, result.regions, result.graph,
                             colours=DEFAULT_PALETTE[: len(model.classes)], to_cell=grid.world_to_cell_float,
                             classes=model.classes)
        Path(picture).write_bytes(png_bytes(img))
    return r, p, ns, ng, wall, cpu, rw, pw


def main() -> None:
    from PIL import Image

    from topomap.config import load_config
    from topomap.model import load_model

    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default=None)
    ap.add_argument("--maps", default=None, help="comma-separated building names (default: all 12)")
    ap.add_argument("--conditions", default=None, help="comma-separated, of: " +
                    ",".join(c.name for c in conditions()))
    ap.add_argument("--plain-only", action="store_true")
    ap.add_argument("--furnished-only", action="store_true")
    ap.add_argument("--pictures", default=None, help="folder for an overlay per build")
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    model = load_model(args.model)
    config = load_config(None, args.set)
    names = args.maps.split(",") if args.maps else building_names()
    conds = conditions()
    if args.conditions:
        want = args.conditions.split(",")
        conds = [c for c in conds if c.name in want]
    kinds = ["plain", "furnished"]
    if args.plain_only:
        kinds = ["plain"]
    if args.furnished_only:
        kinds = ["furnished"]
    pics = Path(args.pictures) if args.pictures else None
    if pics:
        pics.mkdir(parents=True, exist_ok=True)
    print(f"# invariance benchmark, model {args.model or 'default'}, {load()}")
    print(f"{'map':22s} {'condition':10s} {'kind':9s} {'R':>6s} {'P':>6s} {'segs':>5s} {'rooms':>5s} "
          f"{'wall s':>7s} {'cpu s':>7s} {'Rw':>6s} {'Pw':>6s}", flush=True)
    res: dict = {}
    for name in names:
        gt = np.asarray(Image.open(MAPS / f"{name}_gt_segmentation.png").convert("L"))
        rooms0 = gt_room_ids(gt)
        grey = {"plain": np.asarray(Image.open(MAPS / f"{name}.png").convert("L")),
                "furnished": np.asarray(Image.open(MAPS / f"{name}_furnitures.png").convert("L"))}
        for cond in conds:
            scale = BENCH_RES / cond.resolution
            identity = cond.angle_deg == 0 and scale == 1
            free_plain = grey["plain"] >= 250
            if identity:
                rooms = rooms0
            else:
                rooms = transform_ids(rooms0, transform_free(free_plain, cond.angle_deg, scale),
                                      cond.angle_deg, scale)
            for kind in kinds:
                free = grey[kind] >= 250
                if not identity:
                    free = transform_free(free, cond.angle_deg, scale)
                pic = pics / f"{name}_{cond.name}_{kind}.png" if pics else None
                r, p, ns, ng, wall, cpu, rw, pw = run_one(free, rooms, cond.resolution, model, config,
                                                          picture=pic)
                res[(name, cond.name, kind)] = (r, p, wall, cpu, rw, pw)
                print(f"{name:22s} {cond.name:10s} {kind:9s} {r:6.2f} {p:6.2f} {ns:5d} {ng:5d} "
                      f"{wall:7.2f} {cpu:7.2f} {rw:6.2f} {pw:6.2f}", flush=True)
    print(f"\n# mean over {len(names)} maps: R / P (difference to as given), time per map")
    for kind in kinds:
        base = None
        for cond in conds:
            rows = [res[(n, cond.name, kind)] for n in names]
            m = np.mean([[x[0], x[1], x[4], x[5]] for x in rows], axis=0)
            wall = np.median([x[2] for x in rows])
            cpu = np.median([x[3] for x in rows])
            if cond.name == "as_given":
                base = m
            diff = "" if base is None or cond.name == "as_given" else \
                f"  ({m[0] - base[0]:+5.2f} / {m[1] - base[1]:+5.2f})"
            diffw = "" if base is None or cond.name == "as_given" else \
                f"  ({m[2] - base[2]:+5.2f} / {m[3] - base[3]:+5.2f})"
            print(f"{kind:9s} {cond.name:10s} R {m[0]:6.2f}  P {m[1]:6.2f}{diff:20s}  "
                  f"median {wall:5.2f} s wall, {cpu:5.2f} s cpu;  whole ids Rw {m[2]:6.2f}  Pw {m[3]:6.2f}{diffw}",
                  flush=True)
    print(f"# {load()}")


if __name__ == "__main__":
    main()
