"""Graph geometry by brute force: node points and path lengths.

- :func:`naive_border_distance_sq` — for every free cell, the squared distance to every cell of
  another region (a ring of cells beyond the map included), minimum taken directly.
- :func:`naive_interior_points` — per region, the cell with the largest of those, ties to the cell
  nearest the centroid, then raster order, by sorting all cells of the region.
- :func:`naive_shortest_path` / :func:`naive_edge_length` — edge lengths: the whole
  16-neighbour cell graph built explicitly and given to scipy's Dijkstra, one search per leg.
- :func:`naive_outer_ring` — a region's outline: scikit-image's find_contours on its padded
  mask, the contour of largest area (then most points).
"""

from __future__ import annotations

import numpy as np

__all__ = ["naive_border_distance_sq", "naive_interior_points", "naive_shortest_path", "naive_edge_length",
           "naive_outer_ring"]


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


def _step_ok(mask, r, c, dr, dc):
    H, W = mask.shape
    rr, cc = r + dr, c + dc
    if not (0 <= rr < H and 0 <= cc < W and mask[rr, cc]):
        return False
    if abs(dr) + abs(dc) == 3:  # a knight step crosses two more cells
        if abs(dc) == 2:
            s = 1 if dc > 0 else -1
            return bool(mask[r, c + s] and mask[rr, c + s])
        s = 1 if dr > 0 else -1
        return bool(mask[r + s, c] and mask[r + s, cc])
    return True


def naive_shortest_path(mask, src, dst) -> float:
    """Shortest path (cells) from cell ``src`` to cell ``dst`` over the cells of ``mask`` on the
    16-neighbourhood (steps 1, √2, √5; a knight step needs the two cells its segment crosses),
    by building the whole graph and handing it to scipy's Dijkstra."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    mask = np.asarray(mask, bool)
    H, W = mask.shape
    moves = [(dr, dc) for dr in (-2, -1, 0, 1, 2) for dc in (-2, -1, 0, 1, 2)
             if (dr, dc) != (0, 0) and abs(dr) + abs(dc) <= 3 and not (abs(dr) == 2 and abs(dc) == 2)
             and not (abs(dr) == 2 and dc == 0) and not (abs(dc) == 2 and dr == 0)]
    assert len(moves) == 16
    a, b, w = [], [], []
    for r, c in zip(*np.nonzero(mask)):
        for dr, dc in moves:
            if _step_ok(mask, r, c, dr, dc):
                a.append(r * W + c)
                b.append((r + dr) * W + c + dc)
                w.append(float(np.hypot(dr, dc)))
    g = coo_matrix((w, (a, b)), shape=(H * W, H * W)).tocsr()
    d = dijkstra(g, indices=src[0] * W + src[1])
    return float(d[dst[0] * W + dst[1]])


def naive_edge_length(ids, points, G, u, v, contact_rc=None) -> float:
    """``length_m / resolution`` of edge (u, v) of ``G`` by :func:`naive_shortest_path`: through
    each door's point (the shortest door), else across the contact: from u's first cell to v's
    first cell (raster order) among the cells around the pair's contact point ``contact_rc``."""
    ids = np.asarray(ids)

    def domain(x):
        doors = {d for y in G.adj[x] for d in G.edges[x, y].get("doors", ())}
        return np.isin(ids, [x, *doors])

    e = G.edges[u, v]
    if "doors" in e:
        return min(naive_shortest_path(domain(u), points[u], points[d])
                   + naive_shortest_path(domain(v), points[v], points[d]) for d in e["doors"])
    r, c = contact_rc
    around = [(rr, cc) for rr in sorted({int(np.floor(r)), int(np.ceil(r))})
              for cc in sorted({int(np.floor(c)), int(np.ceil(c))})]
    a = next(x for x in around if ids[x] == u)
    b = next(x for x in around if ids[x] == v)
    return (naive_shortest_path(domain(u), points[u], a) + naive_shortest_path(domain(v), points[v], b)
            + float(np.hypot(a[0] - b[0], a[1] - b[1])))


def naive_outer_ring(mask):
    """Outer contour of a bbox mask (padded by one; bbox-local row, col) or None."""
    from skimage.measure import find_contours

    contours = find_contours(np.pad(np.asarray(mask).astype(np.float64), 1), 0.5, fully_connected="high")
    if not contours:
        return None

    def shoelace(c):
        return 0.5 * float(np.dot(c[:-1, 0], c[1:, 1]) - np.dot(c[1:, 0], c[:-1, 1]))

    return max(contours, key=lambda c: (abs(shoelace(c)), c.shape[0]))
