"""Regions → topological graph (paper §1.4.2), and its writers.

:func:`build_graph` makes a :class:`networkx.Graph` with a node per region and an edge per
connection; every attribute is a plain Python ``int``/``float``/``str``/``bool`` or a list
of them, in metres and square metres, in the map frame. Coordinates are rounded to
``COORD_DECIMALS`` (0.1 mm) and other floats to ``VALUE_DECIMALS`` so that outputs are
short and byte-identical across runs.

Writers return bytes (the caller writes files atomically):

* :func:`to_graphml` — GraphML; lists and dicts become JSON strings.
* :func:`to_json` — networkx node-link data (``edges="edges"``), sorted keys.
* :func:`to_geojson` — a FeatureCollection in the shape of the Nav2 route-graph GeoJSON
  (``nav2_route`` ``GeoJsonGraphFileLoader``): nodes are ``Point`` features with
  ``properties`` ``id``, ``frame``, ``metadata``; edges are ``MultiLineString`` features
  with ``id``, ``startid``, ``endid``, ``cost`` (the edge's ``length_m``), ``overridable``
  (false, so that the route server plans on that path length rather than on the straight line
  between the nodes that its DistanceScorer would put in its place) and ``metadata``. Nav2 edges
  are directed, so each undirected connection is written twice (u→v and v→u), same cost. Ids are unique across nodes and
  edges: nodes keep their region id (1..n), edges are numbered from ``max(node id) + 1``.
  The region outline goes into ``metadata.region`` as ``x_values``/``y_values`` (the
  loader accepts arrays of scalars only, not arrays of pairs).
"""

from __future__ import annotations

import io
import json
from typing import Callable

import numpy as np

from topomap._jit import njit, run_chunks
from topomap.errors import LabelError, OutputError
from topomap.regions import Regions
from topomap.simplegraph import Graph as SimpleGraph

__all__ = ["build_graph", "interior_points", "to_graphml", "to_json", "to_geojson", "read_graphml"]

COORD_DECIMALS = 4  # metres: 0.1 mm
VALUE_DECIMALS = 6  # areas (m²), lengths (m), confidences


def _rc(v: float) -> float:
    return round(float(v), COORD_DECIMALS) + 0.0  # + 0.0 turns -0.0 into 0.0


def _rv(v: float) -> float:
    return round(float(v), VALUE_DECIMALS) + 0.0


def _rc_array(a) -> np.ndarray:
    """:func:`_rc` of every element of ``a`` (float64), exactly: ``rint(a 10^d) / 10^d``.

    Python's ``round(x, d)`` is the double nearest to ``D / 10^d``, D the exact value of
    ``x 10^d`` rounded half to even; numpy's division of the integer ``rint(fl(x 10^d))`` by
    ``10^d`` is the double nearest to that quotient too (IEEE division), so the two agree
    whenever ``fl(x 10^d)`` rounds to D, i.e. unless ``x 10^d`` lies within its rounding error
    (an ulp, < 1e-6 for |x| < 1e9 m) of a half-integer. Those few elements, and any beyond
    2^52 or not finite, go through ``round`` itself."""
    a = np.asarray(a, dtype=np.float64)
    scale = 10.0 ** COORD_DECIMALS
    s = a * scale
    out = np.rint(s) / scale + 0.0
    with np.errstate(invalid="ignore"):
        unsure = ~(np.abs(np.abs(s - np.trunc(s)) - 0.5) > 1e-6) | ~(np.abs(s) < 2.0**52)
    if unsure.any():
        flat = out.reshape(-1)
        for i in np.flatnonzero(unsure.reshape(-1)).tolist():
            flat[i] = _rc(a.reshape(-1)[i])
    return out


def _world(to_world, rows, cols):
    x, y = to_world(np.asarray(rows, dtype=np.float64), np.asarray(cols, dtype=np.float64))
    return np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)


def _region_sums(ids, conf, n):
    """Per region id 1..n: sums of row, column and confidence (raster order, as
    ``np.bincount`` adds them) and the bounding box ``r0, r1, c0, c1`` (stop exclusive)."""
    H, W = ids.shape
    sums = np.zeros((3, n + 1))
    box = np.empty((n + 1, 4), np.int64)
    box[:] = (H, -1, W, -1)
    _region_sums_into(ids, conf, sums[0], sums[1], sums[2], box)
    return sums[0, 1:], sums[1, 1:], sums[2, 1:], box[1:]


@njit(cache=True)
def _region_sums_into(ids, conf, sr, sc, sf, box):
    """:func:`_region_sums` into ``sr, sc, sf`` ((n + 1,) zeros) and ``box`` (rows (H, -1, W,
    -1)), allocated by the caller (an ``np.empty`` in a kernel is one more function for numba
    to compile)."""
    H, W = ids.shape
    for r in range(H):
        for c in range(W):
            i = ids[r, c]
            if i <= 0:
                continue
            sr[i] += r
            sc[i] += c
            sf[i] += conf[r, c]
            box[i, 0] = min(box[i, 0], r)
            box[i, 1] = max(box[i, 1], r + 1)
            box[i, 2] = min(box[i, 2], c)
            box[i, 3] = max(box[i, 3], c + 1)


@njit(cache=True)
def _dp_split(coords, starts, ends, cos_a, sin_a, seg_dist, tolerance, out):
    """One Douglas–Peucker round over many chain segments at once.

    For segment ``s`` (points ``starts[s] .. ends[s]`` of ``coords``), the index of the
    interior point farthest from it (first one on ties), or -1 if none is farther than
    ``tolerance``. Distances exactly as ``skimage.measure.approximate_polygon`` takes them
    (perpendicular where the point projects inside the segment, else to the nearer end),
    with the line's angle terms computed by numpy beforehand. ``out``: (segments,) int64, -1
    on entry, allocated by the caller.
    """
    for s in range(starts.shape[0]):
        a = starts[s]
        b = ends[s]
        r0 = coords[a, 0]
        c0 = coords[a, 1]
        r1 = coords[b, 0]
        c1 = coords[b, 1]
        dr = r1 - r0
        dc = c1 - c0
        best = -1.0
        at = -1
        for i in range(a + 1, b):
            pr = coords[i, 0]
            pc = coords[i, 1]
            dr0 = pr - r0
            dc0 = pc - c0
            dr1 = pr - r1
            dc1 = pc - c1
            if dr0 * dr + dc0 * dc > 0.0 and (-dr1) * dr - dc1 * dc > 0.0:
                v = abs(pr * cos_a[s] + pc * sin_a[s] - seg_dist[s])
            else:
                v = min(np.sqrt(dc0 * dc0 + dr0 * dr0), np.sqrt(dc1 * dc1 + dr1 * dr1))
            if v > best:
                best = v
                at = i
        if best > tolerance:
            out[s] = at


def _border_distance_sq(ids):
    """``(H, W) int64``: :func:`_border_distance_sq_into` of ``ids`` ((H, W) int32)."""
    H, W = ids.shape
    out = np.zeros((H, W), np.int64)
    _border_distance_sq_into(ids, np.empty((H, W), np.int64), np.empty(64, np.int64), np.empty(W + 2, np.int64),
                             np.empty(W + 2, np.int64), np.empty(W + 3, np.float64), out)
    return out


@njit(cache=True, nogil=True)  # serial: once per map (see topomap/_jit.py); nogil: beside the outlines
def _border_distance_sq_into(ids, g, dn, f, v, z, out):  # pragma: no cover - compiled
    """Squared Euclidean distance (cells²) from each free cell's centre to the nearest centre of
    a cell of another region (id 0 included; cells beyond the map count as another region),
    i.e. the exact distance transform of every region within itself, all regions at once.

    Separable (Felzenszwalb–Huttenlocher), which works for all regions in one pass because the
    constraint "nearest cell not in my region" splits along rows and columns: down a column, the
    nearest cell outside the region is just past the end of the cell's run of equal ids; along a
    row, only columns inside the cell's own row run can beat the two cells just past that run
    (whose vertical distance is 0). So each row run gets its own 1-D lower envelope.

    Into ``out`` ((H, W) int64 zeros); ``g`` ((H, W) int64), ``dn`` (64,), ``f, v`` (W + 2,)
    int64 and ``z`` (W + 3,) float64 are scratch, allocated by the caller (an ``np.empty`` in a
    kernel is one more function for numba to compile).
    """
    H, W = ids.shape
    big = np.int64(H * H + W * W + 1)
    # Squared vertical distance to the end of each cell's column run, in row-major sweeps
    # (up, then down) over blocks of columns: the rows stay contiguous in memory.
    nb = (W + 63) // 64
    for b in range(nb):
        c0 = b * 64
        c1 = min(W, c0 + 64)
        for r in range(H):
            for c in range(c0, c1):
                g[r, c] = g[r - 1, c] + 1 if r > 0 and ids[r, c] == ids[r - 1, c] else 1
        for c in range(c1 - c0):  # dn: run length downwards from row r (incl. r)
            dn[c] = 1
        for r in range(H - 1, -1, -1):
            for c in range(c0, c1):
                if r < H - 1 and ids[r, c] == ids[r + 1, c]:
                    dn[c - c0] += 1
                else:
                    dn[c - c0] = 1
                d = min(g[r, c], dn[c - c0])
                g[r, c] = d * d
    for r in range(H):  # f, v, z: every run writes what it reads
        c = 0
        while c < W:
            i = ids[r, c]
            e = c
            while e < W and ids[r, e] == i:
                e += 1
            if i > 0:
                # Parabolas at q = c-1 .. e (f = 0 at both ends: the cells just outside the run).
                n = e - c + 2
                for t in range(n):
                    q = c - 1 + t
                    f[t] = 0 if (t == 0 or t == n - 1) else g[r, q]
                k = 0
                v[0] = 0
                z[0] = -1e300
                z[1] = 1e300
                for t in range(1, n):
                    while True:
                        s = ((f[t] + t * t) - (f[v[k]] + v[k] * v[k])) / (2.0 * (t - v[k]))
                        if s <= z[k]:
                            k -= 1
                        else:
                            break
                    k += 1
                    v[k] = t
                    z[k] = s
                    z[k + 1] = 1e300
                k = 0
                for t in range(1, n - 1):
                    while z[k + 1] < t:
                        k += 1
                    d = t - v[k]
                    val = d * d + f[v[k]]
                    out[r, c - 1 + t] = val if val < big else big
            c = e


@njit(cache=True, nogil=True)
def _interior_points(ids, dist_sq, mean_r, mean_c, best, best_c, rc):  # pragma: no cover - compiled
    """Per region id 1..n the cell (row, col) farthest from the region's border (largest
    ``dist_sq``) into ``rc`` ((n + 1, 2) int64, -1 on entry); ties go to the cell nearest the
    centroid (``mean_r``, ``mean_c``), then to the first in raster order. ``best`` ((n + 1,)
    int64, -1) and ``best_c`` ((n + 1,) float64, inf): scratch, allocated by the caller."""
    H, W = ids.shape
    for r in range(H):
        for c in range(W):
            i = ids[r, c]
            if i <= 0:
                continue
            d = dist_sq[r, c]
            if d < best[i]:
                continue
            dr = r - mean_r[i - 1]
            dc = c - mean_c[i - 1]
            e = dr * dr + dc * dc
            if d > best[i] or e < best_c[i]:
                best[i] = d
                best_c[i] = e
                rc[i, 0] = r
                rc[i, 1] = c


def interior_points(ids, mean_r, mean_c) -> np.ndarray:
    """``(n, 2) int64``: for every region id 1..n the (row, col) of its cell farthest from the
    region's border (the largest Euclidean distance from the cell's centre to the centre of a cell
    outside the region; beyond the map counts as outside). Ties: the cell nearest the region's
    centroid (``mean_r``, ``mean_c`` in cells), then the first in raster order. A region's point is
    always one of its own cells, also where its centroid is not (an L-shaped corridor)."""
    ids = np.ascontiguousarray(ids, dtype=np.int32)
    n = int(np.asarray(mean_r).shape[0])
    if n == 0:
        return np.zeros((0, 2), np.int64)
    d2 = _border_distance_sq(ids)
    rc = np.full((n + 1, 2), -1, np.int64)
    _interior_points(ids, d2, np.ascontiguousarray(mean_r, dtype=np.float64),
                     np.ascontiguousarray(mean_c, dtype=np.float64), np.full(n + 1, -1, np.int64),
                     np.full(n + 1, np.inf), rc)
    return rc[1:]


# 16-neighbourhood of the path search: (drow, dcol, length in cells). Knight moves cut the
# 8-neighbourhood's worst overestimate of a straight distance from 8.2 % to 2.8 %.
_S2, _S5 = float(np.sqrt(2.0)), float(np.sqrt(5.0))
_MOVES = np.array([(0, 1, 1.0), (1, 0, 1.0), (0, -1, 1.0), (-1, 0, 1.0),
                   (1, 1, _S2), (1, -1, _S2), (-1, 1, _S2), (-1, -1, _S2),
                   (1, 2, _S5), (2, 1, _S5), (-1, 2, _S5), (-2, 1, _S5),
                   (1, -2, _S5), (2, -1, _S5), (-1, -2, _S5), (-2, -1, _S5)])


_NB = 8  # circular buckets of width 1 cell: keys in reach span at most 1 + √5 < 4 buckets


@njit(cache=True, inner=True)
def _search_one(ids, is_extra, src, box, allow_ptr, allow_ids, tgt_ptr, tgt, moves, t, out, iwork, fwork, ok, done,
                mark, dist):  # pragma: no cover
    """Task ``t`` of :func:`_path_lengths`: writes its targets' lengths into ``out``.

    Scratch, allocated by the caller once for all tasks (an ``np.empty`` in a kernel is one
    more function for numba to compile): ``iwork`` ((3 n_moves + _NB + 2048,) int64),
    ``fwork`` ((n_moves,) float64), and ``ok, done`` (bool), ``mark`` (int32), ``dist``
    (float64), each of at least the largest padded box's cells."""
    n_moves = moves.shape[0]
    r0, r1, c0, c1 = box[t, 0], box[t, 1], box[t, 2], box[t, 3]
    h = r1 - r0
    w = c1 - c0
    # The box padded by 2 cells of "not allowed", flattened: no bounds checks per step.
    W2 = w + 4
    size = (h + 4) * W2
    off = iwork[:n_moves]
    mid1 = iwork[n_moves:2 * n_moves]
    mid2 = iwork[2 * n_moves:3 * n_moves]
    cost = fwork
    for i in range(size):
        ok[i] = False
        done[i] = False
        mark[i] = 0
        dist[i] = np.inf
    for m in range(n_moves):
        cost[m] = moves[m, 2]
        mid1[m] = 0
        mid2[m] = 0
        dr = int(moves[m, 0])
        dc = int(moves[m, 1])
        off[m] = dr * W2 + dc
        if abs(dr) + abs(dc) == 3:  # knight step: the two cells its segment crosses
            if abs(dc) == 2:
                s_ = 1 if dc > 0 else -1
                mid1[m] = s_
                mid2[m] = dr * W2 + s_
            else:
                s_ = 1 if dr > 0 else -1
                mid1[m] = s_ * W2
                mid2[m] = s_ * W2 + dc
    own = allow_ids[allow_ptr[t]]
    for r in range(h):
        for c in range(w):
            i = ids[r0 + r, c0 + c]
            if i == own:
                ok[(r + 2) * W2 + c + 2] = True
            elif i > 0 and is_extra[i]:
                for k in range(allow_ptr[t] + 1, allow_ptr[t + 1]):
                    if allow_ids[k] == i:
                        ok[(r + 2) * W2 + c + 2] = True
                        break
    left = 0
    for k in range(tgt_ptr[t], tgt_ptr[t + 1]):
        tr = tgt[k, 0] - r0
        tc = tgt[k, 1] - c0
        if 0 <= tr < h and 0 <= tc < w and ok[(tr + 2) * W2 + tc + 2]:
            mark[(tr + 2) * W2 + tc + 2] += 1
            left += 1
    s0 = (src[t, 0] - r0 + 2) * W2 + src[t, 1] - c0 + 2
    # Dijkstra with a bucket queue of width 1 (the shortest step): two cells in one bucket
    # cannot improve each other, so each bucket is settled in any order, in O(1) per push.
    head = iwork[3 * n_moves:3 * n_moves + _NB]
    for b in range(_NB):
        head[b] = -1
    nxt = iwork[3 * n_moves + _NB:3 * n_moves + _NB + 1024]  # grown below when full
    val = iwork[3 * n_moves + _NB + 1024:3 * n_moves + _NB + 2048]
    free_p = -1  # head of the list of slots given back by pops
    n = 0
    queued = 0
    cur = 0
    if left > 0 and ok[s0]:
        dist[s0] = 0.0
        val[0] = s0
        nxt[0] = -1
        head[0] = 0
        n = 1
        queued = 1
    while queued > 0 and left > 0:
        b = cur % _NB
        if head[b] < 0:
            cur += 1
            continue
        p = head[b]
        head[b] = nxt[p]
        nxt[p] = free_p  # the slot goes back to the pool
        free_p = p
        queued -= 1
        v = val[p]
        if done[v]:  # a stale entry: the cell was settled from an earlier bucket
            continue
        done[v] = True
        left -= mark[v]
        d = dist[v]
        for m in range(n_moves):
            x = v + off[m]
            if not ok[x] or done[x] or not ok[v + mid1[m]] or not ok[v + mid2[m]]:
                continue
            nd = d + cost[m]
            if nd < dist[x]:
                dist[x] = nd
                # push x on bucket int(nd): a slot from the free list, else a new one
                q = free_p
                if q >= 0:
                    free_p = nxt[q]
                else:
                    if n == val.shape[0]:
                        nn = np.empty(2 * n, np.int64)
                        nv = np.empty(2 * n, np.int64)
                        for i in range(n):  # not nn[:n] = nxt: a slice assignment compiles
                            nn[i] = nxt[i]      # numba's shape-mismatch message (~10 s cold)
                            nv[i] = val[i]
                        nxt = nn
                        val = nv
                    q = n
                    n += 1
                bb = int(nd) % _NB
                val[q] = x
                nxt[q] = head[bb]
                head[bb] = q
                queued += 1
    for k in range(tgt_ptr[t], tgt_ptr[t + 1]):
        tr = tgt[k, 0] - r0
        tc = tgt[k, 1] - c0
        if 0 <= tr < h and 0 <= tc < w:
            out[k] = dist[(tr + 2) * W2 + tc + 2]


@njit(cache=True, nogil=True)
def _path_lengths_into(ids, is_extra, src, box, allow_ptr, allow_ids, tgt_ptr, tgt, moves, out, iwork, fwork, ok,
                       done, mark, dist, lo, hi):  # pragma: no cover
    """Shortest path lengths (cells) from each task's source cell to its target cells, for
    tasks ``lo .. hi``.

    Task t searches the cells of the regions ``allow_ids[allow_ptr[t]:allow_ptr[t+1]]`` (the
    first is its own region; ids marked in ``is_extra`` are only looked up in that list) within
    its box ``box[t] = r0, r1, c0, c1``, on the 16-neighbourhood ``moves``: a step to a 4- or
    8-neighbour needs both end cells allowed, a knight step also the two cells its segment
    crosses. Dijkstra (bucket queue), stopping once every target is settled; unreachable
    targets get inf. Into ``out`` ((targets,) float64, inf on entry; a task writes only its
    own targets, so chunks of tasks run on threads); the rest is :func:`_search_one`'s
    scratch (:func:`_path_lengths` allocates it per chunk).
    """
    for t in range(lo, hi):
        _search_one(ids, is_extra, src, box, allow_ptr, allow_ids, tgt_ptr, tgt, moves, t, out, iwork, fwork, ok, done,
                    mark, dist)


def _path_lengths(ids, is_extra, src, box, allow_ptr, allow_ids, tgt_ptr, tgt, moves) -> np.ndarray:
    """``(targets,) float64``: :func:`_path_lengths_into` over chunks of tasks on threads
    (:func:`topomap._jit.run_chunks`; on the 2050 x 2314 benchmark map the searches took
    0.5 s on one thread), each chunk with its own scratch."""
    out = np.full(tgt.shape[0], np.inf)
    n_tasks = src.shape[0]
    if n_tasks == 0:
        return out
    cells = (box[:, 1] - box[:, 0] + 4) * (box[:, 3] - box[:, 2] + 4)
    n_moves = moves.shape[0]

    def chunk(lo: int, hi: int) -> None:
        size = int(cells[lo:hi].max())
        _path_lengths_into(ids, is_extra, src, box, allow_ptr, allow_ids, tgt_ptr, tgt, moves, out,
                           np.empty(3 * n_moves + _NB + 2048, np.int64), np.empty(n_moves), np.empty(size, np.bool_),
                           np.empty(size, np.bool_), np.empty(size, np.int32), np.empty(size), lo, hi)

    run_chunks(chunk, n_tasks, max(1, -(-n_tasks // 32)))
    return out


def _edge_lengths(G: nx.Graph, regions: Regions, inner: np.ndarray, box: np.ndarray,
                  resolution: float) -> None:
    """Set ``length_m`` on every edge of ``G`` (and ``doors_length_m`` on door edges).

    The length of edge (u, v) is that of the shortest path from u's point (its ``x, y`` cell) to
    v's point that passes through the door's point (a door edge; the shortest over its doors) or
    between the two cells that meet at the contact point (other edges), each half within its own
    region and the doors it reaches, on the 16-neighbourhood of cells (see :func:`_path_lengths`).
    """
    ids = np.ascontiguousarray(regions.ids, dtype=np.int32)
    n = regions.n
    pair_index = {(int(a), int(b)): j for j, (a, b) in enumerate(regions.pairs.tolist())}
    is_extra = np.zeros(n + 1, np.bool_)
    nodes = sorted(v for v in G.nodes if G.degree[v] > 0)
    src, boxes, allow_ptr, allow_ids, tgt_ptr, tgt = [], [], [0], [], [0], []
    slot = {}  # (node, edge key, k) -> index in tgt
    for u in nodes:
        doors = sorted({int(d) for v in G.adj[u] for d in G.edges[u, v].get("doors", ())})
        for d in doors:
            is_extra[d] = True
        own = [u] + doors
        b = box[[x - 1 for x in own]]
        boxes.append((b[:, 0].min(), b[:, 1].max(), b[:, 2].min(), b[:, 3].max()))
        src.append(inner[u - 1])
        allow_ids += own
        allow_ptr.append(len(allow_ids))
        for v in sorted(G.adj[u]):
            e = G.edges[u, v]
            if "doors" in e:
                for k, d in enumerate(e["doors"]):
                    slot[(u, v, k)] = len(tgt)
                    tgt.append(inner[d - 1])
            else:
                a, _, _ = _contact_cells(ids, regions.contact_rc[pair_index[(min(u, v), max(u, v))]], u, v)
                slot[(u, v, 0)] = len(tgt)
                tgt.append(a)
        tgt_ptr.append(len(tgt))
    if not nodes:
        return
    dist = _path_lengths(ids, is_extra, np.array(src, np.int64).reshape(-1, 2),
                         np.array(boxes, np.int64).reshape(-1, 4), np.array(allow_ptr, np.int64),
                         np.array(allow_ids, np.int64), np.array(tgt_ptr, np.int64),
                         np.array(tgt, np.int64).reshape(-1, 2), _MOVES)
    res = float(resolution)
    for u, v in G.edges:
        e = G.edges[u, v]
        if "doors" in e:
            each = [float(dist[slot[(u, v, k)]] + dist[slot[(v, u, k)]]) * res
                    for k in range(len(e["doors"]))]
            e["doors_length_m"] = [_rv(x) for x in each]
            e["length_m"] = _rv(min(each))
        else:
            _, _, step = _contact_cells(ids, regions.contact_rc[pair_index[(min(u, v), max(u, v))]], u, v)
            e["length_m"] = _rv((float(dist[slot[(u, v, 0)]] + dist[slot[(v, u, 0)]]) + step) * res)


def _contact_cells(ids, rc, u, v):
    """The cells a (of region u) and b (of v) that meet at contact point ``rc`` (row, col; halves
    between cells), and the distance between their centres (1 or √2 cells)."""
    rows = sorted({int(np.floor(rc[0])), int(np.ceil(rc[0]))})
    cols = sorted({int(np.floor(rc[1])), int(np.ceil(rc[1]))})
    cells = [(r, c) for r in rows for c in cols]
    a = next(x for x in cells if ids[x] == u)
    b = next(x for x in cells if ids[x] == v)
    return a, b, float(np.hypot(a[0] - b[0], a[1] - b[1]))


def _approximate_polygons(rings: list, tolerance: float) -> list:
    """``skimage.measure.approximate_polygon(ring, tolerance)`` of every ring, same points.

    Douglas–Peucker splits every chain segment independently of the others, so the segments
    of all rings are split together, one round per recursion level, instead of one Python
    step per segment. The line angles use numpy's own ``arctan2``/``sin``/``cos`` (they
    differ from libm's in the last bit now and then), the distances the same float
    operations in the same order as scikit-image.
    """
    if tolerance <= 0 or not rings:
        return list(rings)
    sizes = np.array([r.shape[0] for r in rings], np.int64)
    offs = np.concatenate([[0], np.cumsum(sizes)])
    coords = np.ascontiguousarray(np.concatenate(rings), dtype=np.float64)
    chain = np.zeros(coords.shape[0], bool)
    chain[offs[:-1]] = True
    chain[offs[1:] - 1] = True
    starts = offs[:-1].copy()
    ends = offs[1:] - 1
    long = ends - starts > 1  # a segment with no interior point never splits
    starts, ends = starts[long], ends[long]
    while starts.size:
        r0, c0 = coords[starts, 0], coords[starts, 1]
        angle = -np.arctan2(coords[ends, 0] - r0, coords[ends, 1] - c0)
        sin_a, cos_a = np.sin(angle), np.cos(angle)
        seg_dist = c0 * sin_a + r0 * cos_a
        at = np.full(starts.shape[0], -1, np.int64)
        _dp_split(coords, starts, ends, cos_a, sin_a, seg_dist, float(tolerance), at)
        hit = at >= 0
        at = at[hit]
        chain[at] = True
        starts, ends = np.concatenate([starts[hit], at]), np.concatenate([at, ends[hit]])
        long = ends - starts > 1
        starts, ends = starts[long], ends[long]
    return [coords[a:b][chain[a:b]] for a, b in zip(offs[:-1], offs[1:])]


# (from, to) edge midpoints of the marching-squares segments of each square case (bit 1 upper
# left, 2 upper right, 4 lower left, 8 lower right set; 0 top, 1 bottom, 2 left, 3 right),
# the low-valued cells on the left, the saddles 6 and 9 with the set cells joined (8-connected):
# scikit-image's find_contours(fully_connected="high") of a 0/1 image at level 0.5.
_SQUARE_SEGMENTS = np.array([
    [-1, -1, -1, -1], [0, 2, -1, -1], [3, 0, -1, -1], [3, 2, -1, -1], [2, 1, -1, -1], [0, 1, -1, -1],
    [2, 0, 3, 1], [3, 1, -1, -1], [1, 3, -1, -1], [0, 3, 1, 2], [1, 0, -1, -1], [1, 2, -1, -1],
    [2, 3, -1, -1], [0, 3, -1, -1], [2, 0, -1, -1], [-1, -1, -1, -1]], dtype=np.int64)


#: Where a square's edge 0 top, 1 bottom, 2 left, 3 right has its midpoint, on the doubled grid
#: relative to the square's top left corner (row, col).
_EDGE_ROW = np.array([0, 2, 1, 1], dtype=np.int64)
_EDGE_COL = np.array([1, 1, 0, 2], dtype=np.int64)


@njit(cache=True)  # serial: once per region (see topomap/_jit.py)
def _outer_ring_into(ids, rid, r0, r1, c0, c1, cases, count_only, slot_key, slot_id, pt, nxt, first, last,
                     alive, out):  # pragma: no cover - compiled
    """The outer contour of region ``rid``'s cells in the box ``r0:r1, c0:c1`` of ``ids``, as
    :func:`_outer_ring` takes it from ``find_contours``: the marching squares of the box padded
    by one cell of zeros, segments in raster order of their squares, joined as scikit-image's
    ``_assemble_contours`` joins them (a segment extends the contour ending at its first point
    or starting at its last, or joins two, the one created first keeping its number), and of
    the closed contours the first with the largest |area| and then the most points.

    Points are edge midpoints on the doubled grid: ``R = 2 row``, ``C = 2 col`` of the padded
    box, key ``R (2 wp + 1) + C``. A point is an open end only until the squares on its two
    sides are done, i.e. within the doubled rows ``2 sr .. 2 sr + 2`` of square row ``sr``, so
    the two maps point -> contour (starts: slots ``0 ..``, ends: slots ``4 W2 ..``) keep four
    doubled rows (``R & 3``), each slot with its key. With ``count_only`` returns the number of
    segments (for the caller to size ``pt``, ``nxt`` (2 segments), ``first``, ``last``,
    ``alive`` (segments) and ``out`` ((segments + 1, 2) float64, padded row, col)); else the
    points written to ``out``, or -1 if two open ends met in one slot (never for closed
    contours). ``slot_key``, ``slot_id``: (8 W2,) int64 scratch, ``slot_id`` all -1."""
    hp = r1 - r0 + 2
    wp = c1 - c0 + 2
    W2 = 2 * wp + 1
    ends = 4 * W2
    n_seg = 0
    n_node = 0
    n_cont = 0
    for sr in range(hp - 1):
        for sc in range(wp - 1):
            case = 0
            for q in range(4):
                pr = sr + q // 2
                pc = sc + q % 2
                if 1 <= pr <= hp - 2 and 1 <= pc <= wp - 2 and ids[r0 + pr - 1, c0 + pc - 1] == rid:
                    case += 1 << q
            for s in range(0, 4, 2):
                a = cases[case, s]
                if a < 0:
                    break
                n_seg += 1
                if count_only:
                    continue
                b = cases[case, s + 1]
                # 0 top, 1 bottom, 2 left, 3 right
                fr = 2 * sr + _EDGE_ROW[a]  # tables, not nested conditionals: fewer blocks to compile
                fc = 2 * sc + _EDGE_COL[a]
                tr = 2 * sr + _EDGE_ROW[b]
                tc = 2 * sc + _EDGE_COL[b]
                f_key = fr * W2 + fc
                t_key = tr * W2 + tc
                # tail: the contour starting at to; head: the contour ending at from (popped)
                k = (tr & 3) * W2 + tc
                tail = -1
                if slot_id[k] >= 0 and slot_key[k] == t_key:
                    tail = slot_id[k]
                    slot_id[k] = -1
                k = ends + (fr & 3) * W2 + fc
                head = -1
                if slot_id[k] >= 0 and slot_key[k] == f_key:
                    head = slot_id[k]
                    slot_id[k] = -1
                if tail >= 0 and head >= 0:
                    if tail == head:  # closes the contour
                        pt[n_node] = t_key
                        nxt[n_node] = -1
                        nxt[last[head]] = n_node
                        last[head] = n_node
                        n_node += 1
                        continue
                    keep = head if tail > head else tail
                    gone = tail if tail > head else head
                    nxt[last[head]] = first[tail]  # head's points, then tail's
                    first[keep] = first[head]
                    last[keep] = last[tail]
                    alive[gone] = False
                    p = pt[first[keep]]
                    k = ((p // W2) & 3) * W2 + p % W2
                    if slot_id[k] >= 0 and slot_key[k] != p:
                        return -1
                    slot_key[k] = p
                    slot_id[k] = keep
                    p = pt[last[keep]]
                    k = ends + ((p // W2) & 3) * W2 + p % W2
                    if slot_id[k] >= 0 and slot_key[k] != p:
                        return -1
                    slot_key[k] = p
                    slot_id[k] = keep
                elif tail < 0 and head < 0:  # a new contour
                    pt[n_node] = f_key
                    nxt[n_node] = n_node + 1
                    pt[n_node + 1] = t_key
                    nxt[n_node + 1] = -1
                    first[n_cont] = n_node
                    last[n_cont] = n_node + 1
                    alive[n_cont] = True
                    n_node += 2
                    k = (fr & 3) * W2 + fc
                    if slot_id[k] >= 0:
                        return -1
                    slot_key[k] = f_key
                    slot_id[k] = n_cont
                    k = ends + (tr & 3) * W2 + tc
                    if slot_id[k] >= 0:
                        return -1
                    slot_key[k] = t_key
                    slot_id[k] = n_cont
                    n_cont += 1
                elif head < 0:  # from goes before the start of tail
                    pt[n_node] = f_key
                    nxt[n_node] = first[tail]
                    first[tail] = n_node
                    n_node += 1
                    k = (fr & 3) * W2 + fc
                    if slot_id[k] >= 0:
                        return -1
                    slot_key[k] = f_key
                    slot_id[k] = tail
                else:  # to goes after the end of head
                    pt[n_node] = t_key
                    nxt[n_node] = -1
                    nxt[last[head]] = n_node
                    last[head] = n_node
                    n_node += 1
                    k = ends + (tr & 3) * W2 + tc
                    if slot_id[k] >= 0:
                        return -1
                    slot_key[k] = t_key
                    slot_id[k] = head
    if count_only:
        return n_seg
    # The first contour with the largest |area| (shoelace, exact in integers), then most points.
    best = -1
    best_area = np.int64(-1)
    best_len = 0
    for ci in range(n_cont):
        if not alive[ci]:
            continue
        area = np.int64(0)
        m = 0
        j = first[ci]
        while j >= 0:
            k = nxt[j]
            if k >= 0:
                p, q = pt[j], pt[k]
                area += (p // W2) * (q % W2) - (q // W2) * (p % W2)
            m += 1
            j = k
        area = abs(area)
        if area > best_area or (area == best_area and m > best_len):
            best, best_area, best_len = ci, area, m
    if best < 0:
        return 0
    m = 0
    j = first[best]
    while j >= 0:
        out[m, 0] = (pt[j] // W2) * 0.5
        out[m, 1] = (pt[j] % W2) * 0.5
        m += 1
        j = nxt[j]
    return m


def _outer_ring(ids: np.ndarray, rid: int, r0: int, r1: int, c0: int, c1: int):
    """Outer boundary of region ``rid``'s cells in the box ``r0:r1, c0:c1`` of ``ids`` (``(n, 2)
    float64`` row, col, bbox-local and padded by one), or None: the contour of
    ``find_contours(pad(mask, 1), 0.5, fully_connected="high")`` (level 0.5 between cell
    centres; 'high' keeps diagonal-only cells joined, 8-connected) with the largest area, the
    outer ring enclosing every hole (:func:`_outer_ring_into`; tests/test_graph.py holds it to
    scikit-image's)."""
    w2 = 2 * (c1 - c0 + 2) + 1
    slot_key = np.zeros(8 * w2, np.int64)
    slot_id = np.full(8 * w2, -1, np.int64)
    none = np.zeros(0, np.int64)
    args = (ids, np.int32(rid), int(r0), int(r1), int(c0), int(c1), _SQUARE_SEGMENTS)
    n_seg = _outer_ring_into(*args, True, slot_key, slot_id, none, none, none, none, np.zeros(0, np.bool_),
                             np.zeros((0, 2)))
    if n_seg == 0:
        return None
    out = np.empty((n_seg + 1, 2))
    m = _outer_ring_into(*args, False, slot_key, slot_id, np.empty(2 * n_seg, np.int64), np.empty(2 * n_seg, np.int64),
                         np.empty(n_seg, np.int64), np.empty(n_seg, np.int64), np.zeros(n_seg, np.bool_), out)
    if m < 0:  # pragma: no cover - two open ends in one slot: impossible for closed contours
        raise AssertionError("graph: outer ring assembly failed")
    return out[:m].copy() if m else None


def _ring_world(ring, r0: int, c0: int, to_world) -> list:
    """A bbox-local ring as a closed counter-clockwise ring of [x, y] in the map frame."""
    if ring is None:
        return []
    x, y = _world(to_world, ring[:, 0] + r0 - 1, ring[:, 1] + c0 - 1)
    pts = np.stack([x, y], axis=1)
    signed = 0.5 * float(np.dot(pts[:-1, 0], pts[1:, 1]) - np.dot(pts[1:, 0], pts[:-1, 1]))
    if signed < 0:
        pts = pts[::-1]
    # _rc of every coordinate at once (_rc_array: the same values; round() one by one took
    # ~35 ms of a build of the 2050 x 2314 benchmark map)
    return _rc_array(pts).tolist()


def build_graph(regions: Regions, labels, *, classes, confidence, resolution,
                to_world: Callable, doors_as_edges=False, door_class="doorway",
                graph_attrs=None, outline_tolerance_m=0.025, graph_class=None) -> nx.Graph:
    """Topological graph: a node per region, an edge per connection.

    Parameters
    ----------
    regions : Regions
        From :func:`topomap.regions.find_regions` on ``labels``.
    labels : (H, W) array_like of int
        The labels the regions were found in (checked against ``regions.ids``).
    classes : sequence of str
        Class names indexed by the labels.
    confidence : (H, W) array_like of float
        Probability of the final label per cell; averaged per region.
    resolution : float
        Cell size in metres.
    to_world : callable
        ``to_world(rows, cols) -> (x, y)`` in metres (map frame); accepts float rows/cols
        (cell centres at integers, corners at ±0.5).
    doors_as_edges : bool
        Replace each ``door_class`` node with two or more non-door neighbours by edges
        between those neighbours (all pairs) carrying the door's attributes.
    door_class : str
        Name of the doorway class.
    graph_attrs : dict, optional
        Graph attributes (map metadata, model id, version, settings); numpy values are
        converted to plain Python.
    outline_tolerance_m : float
        Douglas–Peucker tolerance (m) for simplifying region outlines; 0 keeps them whole.
    graph_class : type, optional
        The graph's class: ``networkx.Graph`` (None), or :class:`topomap.simplegraph.Graph`,
        which has the same content without importing networkx (the command line's).

    Returns
    -------
    networkx.Graph
        Nodes keyed by region id (1..n) with ``label`` (str), ``class_index``,
        ``area_m2``, ``n_cells``, ``x``, ``y`` (the centre of the region's cell farthest from its
        border, see :func:`interior_points`: always inside the region), ``centroid_x``,
        ``centroid_y`` (mean of the cell centres; may lie outside a non-convex region), ``min_x``, ``min_y``,
        ``max_x``, ``max_y`` (bounding box of the cells), ``mean_confidence`` and
        ``outline`` (closed CCW ring, list of [x, y]). Edges carry ``border_m`` (shared
        cell-edge length, m) and ``x``, ``y`` (contact point). Door edges also carry
        ``door`` (id of the widest door), ``door_width_m`` (the narrower of the door's two
        borders, i.e. the passage width), ``door_x``, ``door_y`` (the door node's ``x``, ``y``: a
        cell of the door) and ``doors`` (all door
        ids joining the pair, with ``doors_xy`` [[x, y], ...] and ``doors_width_m`` of each, in the
        same order); ``border_m`` is 0 when the pair only meets through doors. Every edge has
        ``length_m``, the path from node point to node point through the door (door edges: the
        shortest over its doors, each in ``doors_length_m``) or across the contact, see
        :func:`_edge_lengths`.
        Graph attributes: ``classes``, ``resolution_m``, ``doors_as_edges``, then
        ``graph_attrs``.

    Raises
    ------
    LabelError
        If shapes disagree or a class index is outside ``classes``.

    Notes
    -----
    With yaw ≠ 0 the bounding box is that of the rotated cell-index box, a little larger
    than the tightest one.
    """
    ids = regions.ids
    lab = np.asarray(labels)
    conf = np.asarray(confidence, dtype=np.float64)
    classes = [str(c) for c in classes]
    if lab.shape != ids.shape or conf.shape != ids.shape:
        raise LabelError(f"labels {lab.shape}, confidence {conf.shape} and regions "
                         f"{ids.shape} must have the same shape")
    if not np.array_equal(lab >= 0, ids > 0):
        raise LabelError("labels: free cells do not match the regions' cells")
    if regions.n and (regions.label.min() < 0 or regions.label.max() >= len(classes)):
        raise LabelError(f"labels: class index outside the {len(classes)} classes {classes}")
    res = float(resolution)
    n = regions.n
    cnt = regions.n_cells.astype(np.float64)
    sum_r, sum_c, sum_conf, box = _region_sums(np.ascontiguousarray(ids, dtype=np.int32),
                                               np.ascontiguousarray(conf), n)
    mean_r = sum_r / np.maximum(cnt, 1)
    mean_c = sum_c / np.maximum(cnt, 1)
    mean_conf = sum_conf / np.maximum(cnt, 1)
    cx, cy = _world(to_world, mean_r, mean_c)
    # The node's position: the region's cell farthest from its border (inside the region even
    # where the centroid is not, e.g. an L-shaped corridor). Its two passes over the map (nogil
    # kernels) run on a thread of their own while this one traces the outlines (on a cold numba
    # cache, where they compile, one after the other).
    from topomap._jit import beside_when_warm

    inner_job = beside_when_warm(lambda: interior_points(ids, mean_r, mean_c), n > 0)
    tol = float(outline_tolerance_m) / res
    # Outlines on each region's bbox slice; all simplified in one batch.
    ids32 = np.ascontiguousarray(ids, dtype=np.int32)
    rings = [_outer_ring(ids32, i + 1, r0, r1, c0, c1) for i, (r0, r1, c0, c1) in enumerate(box.tolist())]
    found = [i for i, ring in enumerate(rings) if ring is not None]
    for i, ring in zip(found, _approximate_polygons([rings[i] for i in found], tol)):
        rings[i] = ring
    inner = inner_job.result()
    px_, py_ = _world(to_world, inner[:, 0], inner[:, 1])

    if graph_class is None:
        import networkx as nx

        graph_class = nx.Graph
    G = graph_class()
    G.graph.update({"classes": classes, "resolution_m": res,
                    "doors_as_edges": bool(doors_as_edges)})
    if graph_attrs:
        G.graph.update({str(k): _plain(v) for k, v in graph_attrs.items()})
    for i, (r0, r1, c0, c1) in enumerate(box.tolist()):
        rid = i + 1
        br = np.array([r0, r0, r1, r1], np.float64) - 0.5
        bc = np.array([c0, c1, c0, c1], np.float64) - 0.5
        bx, by = _world(to_world, br, bc)
        k = int(regions.label[i])
        G.add_node(rid, **{
            "label": classes[k],
            "class_index": k,
            "area_m2": _rv(regions.n_cells[i] * res * res),
            "n_cells": int(regions.n_cells[i]),
            "x": _rc(px_[i]), "y": _rc(py_[i]),
            "centroid_x": _rc(cx[i]), "centroid_y": _rc(cy[i]),
            "min_x": _rc(bx.min()), "min_y": _rc(by.min()),
            "max_x": _rc(bx.max()), "max_y": _rc(by.max()),
            "mean_confidence": _rv(mean_conf[i]),
            "outline": _ring_world(rings[i], r0, c0, to_world),
        })
    if regions.pairs.shape[0]:
        px, py = _world(to_world, regions.contact_rc[:, 0], regions.contact_rc[:, 1])
        for j, (a, b) in enumerate(regions.pairs.tolist()):
            G.add_edge(int(a), int(b), border_m=_rv(regions.border[j] * res),
                       x=_rc(px[j]), y=_rc(py[j]))
    if doors_as_edges and door_class in classes:
        _doors_to_edges(G, door_class)
    _edge_lengths(G, regions, inner, box, res)
    return G


def _doors_to_edges(G: nx.Graph, door_class: str) -> None:
    doors = sorted(v for v, d in G.nodes(data=True) if d["label"] == door_class)
    for d in doors:
        others = sorted(v for v in G.adj[d] if G.nodes[v]["label"] != door_class)
        if len(others) < 2:
            continue
        dd = G.nodes[d]
        for i, u in enumerate(others):
            for v in others[i + 1:]:
                width = _rv(min(G.edges[d, u]["border_m"], G.edges[d, v]["border_m"]))
                door = {"door": int(d), "door_width_m": width,
                        "door_x": dd["x"], "door_y": dd["y"]}
                if not G.has_edge(u, v):  # the pair meets only through doors
                    G.add_edge(u, v, border_m=0.0, x=dd["x"], y=dd["y"])
                e = G.edges[u, v]
                # every door of the pair, in door-id order (doors are visited by id)
                e["doors"] = e.get("doors", []) + [int(d)]
                e["doors_xy"] = e.get("doors_xy", []) + [[dd["x"], dd["y"]]]
                e["doors_width_m"] = e.get("doors_width_m", []) + [width]
                # Keep the widest door's attributes (doors visited by id: ties keep the lower).
                if "door" not in e or width > e["door_width_m"]:
                    e.update(door)
        G.remove_node(d)


# --------------------------------------------------------------------------- writers

def _plain(v):
    """Convert numpy scalars/arrays and tuples into plain JSON-able Python values."""
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    if isinstance(v, str) or v is None:
        return v
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_plain(x) for x in (v.tolist() if isinstance(v, np.ndarray) else v)]
    return str(v)


def _dumps(obj, **kw) -> str:
    try:
        return json.dumps(obj, sort_keys=True, ensure_ascii=False, allow_nan=False, **kw)
    except ValueError as exc:
        raise OutputError(f"graph: cannot write a non-finite number as JSON ({exc})") from None


def _canonical(G: nx.Graph, scalar_only: bool) -> SimpleGraph:
    """Copy with sorted nodes, edges and keys; plain values (JSON strings if scalar_only).
    ``G`` is a ``networkx.Graph`` or a :class:`topomap.simplegraph.Graph`; the copy is the
    latter, so that the writers do not need networkx."""

    def conv(attrs):
        out = {}
        for k in sorted(attrs, key=str):
            v = _plain(attrs[k])
            if scalar_only:
                if v is None:
                    continue
                if isinstance(v, (list, dict)):
                    v = _dumps(v, separators=(",", ":"))
            out[str(k)] = v
        return out

    H = SimpleGraph()
    H.graph.update(conv(G.graph))
    for v in sorted(G.nodes):
        H.add_node(v, **conv(G.nodes[v]))
    for u, v in sorted((min(a, b), max(a, b)) for a, b in G.edges):
        H.add_edge(u, v, **conv(G.edges[u, v]))
    return H


def to_graphml(G: nx.Graph) -> bytes:
    """GraphML bytes; scalar attributes only, lists/dicts as JSON strings (sorted keys)."""
    H = _canonical(G, scalar_only=True)
    text = "\n".join(_graphml_lines(H))
    return (text + "\n").encode("utf-8")


#: GraphML's attr.type of each Python type, as networkx's writer names them.
_GRAPHML_TYPES = {bool: "boolean", int: "long", float: "double", str: "string"}
_GRAPHML_NS = {
    "xmlns": "http://graphml.graphdrawing.org/xmlns",
    "xmlns:xsi": "http://www.w3.org/2001/XMLSchema-instance",
    "xsi:schemaLocation": "http://graphml.graphdrawing.org/xmlns http://graphml.graphdrawing.org/xmlns/1.0/graphml.xsd",
}


def _graphml_lines(H: SimpleGraph) -> list[str]:
    """The lines of ``networkx.generate_graphml(H, encoding="utf-8", prettyprint=True)`` for
    the undirected graph ``H`` with plain ``bool``/``int``/``float``/``str`` attributes,
    written the way networkx 3's ``GraphMLWriter`` writes them (the same ElementTree calls in
    the same order: keys numbered ``d0, d1, ...`` as first met, each inserted before the
    others; graph, node and edge attributes as ``data`` elements in that order; networkx's
    indentation), so that writing a graph needs no networkx; tests/test_graph.py compares the
    two on random graphs and built maps."""
    from xml.etree.ElementTree import Element, tostring

    root = Element("graphml", dict(_GRAPHML_NS))
    keys: dict[tuple[str, str, str], str] = {}
    pending: list[tuple[Element, list]] = []

    def key(name: str, attr_type: str, scope: str, default) -> str:
        k = (name, attr_type, scope)
        if k not in keys:
            keys[k] = f"d{len(keys)}"
            el = Element("key", **{"id": keys[k], "for": scope, "attr.name": name, "attr.type": attr_type})
            if default is not None:
                d = Element("default")
                d.text = str(default)
                el.append(d)
            root.insert(0, el)
        return keys[k]

    def attributes(scope: str, el: Element, data: dict, default: dict) -> None:
        if data:
            pending.append((el, [(k, v, scope, default.get(k)) for k, v in data.items()]))

    attrs = dict(H.graph)
    graph_id = attrs.pop("id", None)
    graph_el = Element("graph", edgedefault="undirected") if graph_id is None else \
        Element("graph", edgedefault="undirected", id=graph_id)
    attributes("graph", graph_el, {k: v for k, v in attrs.items() if k not in ("node_default", "edge_default")}, {})
    node_default = attrs.get("node_default", {})
    for n, data in H.nodes(data=True):
        el = Element("node", id=str(n))
        attributes("node", el, data, node_default)
        graph_el.append(el)
    edge_default = attrs.get("edge_default", {})
    for u, v, data in H.edges(data=True):
        el = Element("edge", source=str(u), target=str(v))
        attributes("edge", el, data, edge_default)
        graph_el.append(el)
    for el, data in pending:
        for k, v, scope, default in data:
            attr_type = _GRAPHML_TYPES.get(type(v))
            if attr_type is None:
                raise OutputError(f"graph: GraphML cannot hold a {type(v).__name__} ({scope} attribute {k!r})")
            d = Element("data", key=key(str(k), attr_type, scope, default))
            d.text = str(v)
            el.append(d)
    root.append(graph_el)
    _indent(root)
    return tostring(root).decode("utf-8").splitlines()


def _indent(elem, level: int = 0) -> None:
    """networkx's GraphMLWriter.indent: two spaces a level, in place."""
    i = "\n" + level * "  "
    if len(elem):
        if not elem.text or not elem.text.strip():
            elem.text = i + "  "
        if not elem.tail or not elem.tail.strip():
            elem.tail = i
        for child in elem:
            _indent(child, level + 1)
        if not child.tail or not child.tail.strip():
            child.tail = i
    elif level and (not elem.tail or not elem.tail.strip()):
        elem.tail = i


def _node_link_data(H: SimpleGraph) -> dict:
    """``networkx.node_link_data(H, edges="edges")`` of the undirected graph ``H``."""
    return {
        "directed": False,
        "multigraph": False,
        "graph": H.graph,
        "nodes": [{**H.nodes[n], "id": n} for n in H],
        "edges": [{**d, "source": u, "target": v} for u, v, d in H.edges(data=True)],
    }


def to_json(G: nx.Graph) -> bytes:
    """networkx node-link JSON (``edges="edges"``), graph attributes included, sorted keys."""
    H = _canonical(G, scalar_only=False)
    data = _node_link_data(H)
    data["nodes"].sort(key=lambda d: d["id"])
    for e in data["edges"]:
        if e["source"] > e["target"]:
            e["source"], e["target"] = e["target"], e["source"]
    data["edges"].sort(key=lambda d: (d["source"], d["target"]))
    return (_dumps(data, indent=1) + "\n").encode("utf-8")


def _nav2_meta(attrs: dict, skip=()) -> dict:
    """Metadata the Nav2 loader accepts: scalars, arrays of scalars, nested objects."""
    out = {}
    for k in sorted(attrs, key=str):
        if k in skip:
            continue
        v = _plain(attrs[k])
        if v is None:
            continue
        if isinstance(v, dict):
            v = _nav2_meta(v)
        elif isinstance(v, list) and any(isinstance(x, (list, dict)) or x is None for x in v):
            v = _dumps(v, separators=(",", ":"))
        out[str(k)] = v
    return out


def to_geojson(G: nx.Graph, *, frame="map") -> bytes:
    """Nav2 route-graph style GeoJSON FeatureCollection (see module docstring).

    Parameters
    ----------
    G : networkx.Graph
        From :func:`build_graph`; integer node ids >= 0 (Nav2 ids are unsigned).
    frame : str
        Frame id written on every node (``properties.frame``).
    """
    H = _canonical(G, scalar_only=False)
    nodes = sorted(H.nodes)
    if any(not isinstance(v, int) or v < 0 for v in nodes):
        raise OutputError("graph: GeoJSON (Nav2) node ids must be integers >= 0")
    features = []
    for v in nodes:
        d = H.nodes[v]
        meta = _nav2_meta(d, skip=("outline",))
        ring = d.get("outline") or []
        meta["region"] = {"x_values": [_rc(p[0]) for p in ring],
                          "y_values": [_rc(p[1]) for p in ring]}
        features.append({
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [_rc(d["x"]), _rc(d["y"])]},
            "properties": {"id": v, "frame": str(frame), "metadata": meta},
        })
    next_id = (max(nodes) + 1) if nodes else 0
    for u, v in sorted(H.edges):
        e = H.edges[u, v]
        meta = _nav2_meta(e)
        for s, t in ((u, v), (v, u)):
            pts = [[_rc(H.nodes[s]["x"]), _rc(H.nodes[s]["y"])]]
            # Through the door for door edges, else through the contact point.
            if "door_x" in e and "door_y" in e:
                pts.append([_rc(e["door_x"]), _rc(e["door_y"])])
            elif "x" in e and "y" in e:
                pts.append([_rc(e["x"]), _rc(e["y"])])
            pts.append([_rc(H.nodes[t]["x"]), _rc(H.nodes[t]["y"])])
            props = {"id": next_id, "startid": s, "endid": t, "metadata": meta}
            if "length_m" in e:
                # The route server plans on this cost as given: with overridable true (its
                # default) its DistanceScorer would replace it by the straight node-to-node line.
                props["cost"] = _rv(e["length_m"])
                props["overridable"] = False
            features.append({
                "type": "Feature",
                "geometry": {"type": "MultiLineString", "coordinates": [pts]},
                "properties": props,
            })
            next_id += 1
    fc = {"type": "FeatureCollection", "name": "graph",
          "metadata": _nav2_meta(H.graph), "features": features}
    return (_dumps(fc, indent=1) + "\n").encode("utf-8")


def read_graphml(data: bytes) -> nx.Graph:
    """Read :func:`to_graphml` output back (integer node ids; JSON strings stay strings)."""
    import networkx as nx

    G = nx.read_graphml(io.BytesIO(data), node_type=int)
    # networkx's reader adds these bookkeeping entries; to_graphml never writes them.
    for key in ("node_default", "edge_default"):
        if G.graph.get(key) == {}:
            del G.graph[key]
    return G
