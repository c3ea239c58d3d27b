"""Slow, obviously correct map hygiene (topomap.hygiene) for the tests: brute-force distances
and plain breadth-first searches over the whole map with a frame of off-map cells."""

from __future__ import annotations

from collections import deque

import numpy as np

FREE, UNKNOWN, OFF = 0, 2, 3
NEIGHBOURS = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]


def _components(mask):
    """8-connected components by BFS, numbered 1.. in raster order of first cells."""
    H, W = mask.shape
    ids = np.zeros((H, W), dtype=np.int64)
    n = 0
    for r in range(H):
        for c in range(W):
            if mask[r, c] and ids[r, c] == 0:
                n += 1
                ids[r, c] = n
                q = deque([(r, c)])
                while q:
                    a, b = q.popleft()
                    for dr, dc in NEIGHBOURS:
                        x, y = a + dr, b + dc
                        if 0 <= x < H and 0 <= y < W and mask[x, y] and ids[x, y] == 0:
                            ids[x, y] = n
                            q.append((x, y))
    return ids, n


def _nearest_sq(targets, H, W):
    """Squared distance from every cell to the nearest target cell (brute force)."""
    pts = np.argwhere(targets)
    out = np.full((H, W), np.inf)
    for r in range(H):
        for c in range(W):
            if len(pts):
                out[r, c] = float(((pts[:, 0] - r) ** 2 + (pts[:, 1] - c) ** 2).min())
    return out


def _grow(owner, allowed):
    """First-arrival BFS: sources in raster order, neighbours in raster order."""
    H, W = owner.shape
    owner = owner.copy()
    q = deque((r, c) for r in range(H) for c in range(W) if owner[r, c] > 0)
    while q:
        a, b = q.popleft()
        for dr, dc in NEIGHBOURS:
            x, y = a + dr, b + dc
            if 0 <= x < H and 0 <= y < W and allowed[x, y] and owner[x, y] == 0:
                owner[x, y] = owner[a, b]
                q.append((x, y))
    return owner


def places_naive(state, *, resolution, robot_radius_m, min_area_m2):
    """(mask, component, n) as topomap.hygiene.find_places defines them."""
    st = np.pad(np.asarray(state), 1, constant_values=OFF)
    H, W = st.shape
    free = st == FREE
    open_side = (st == UNKNOWN) | (st == OFF)
    rc = robot_radius_m / resolution
    d_block = _nearest_sq(~free, H, W)
    centre = free & (d_block >= (rc + 0.5) ** 2)
    comp, n = _components(centre)
    d_centre = _nearest_sq(centre, H, W)
    footprint = free & (d_centre <= rc * rc + 1e-9)
    reach = free & (d_centre <= (2 * rc) ** 2 + 1e-9)
    rest = free & ~reach
    pieces, n_pieces = _components(rest)
    allowed = reach.copy()
    for k in range(1, n_pieces + 1):
        cells = np.argwhere(pieces == k)
        touches = any(open_side[x, y] for a, b in cells for dr, dc in NEIGHBOURS
                      for x, y in [(a + dr, b + dc)] if 0 <= x < H and 0 <= y < W)
        if not touches:
            allowed[pieces == k] = True
    keep = [False] + [np.count_nonzero(free & (_nearest_sq(comp == k, H, W) <= rc * rc + 1e-9)) * resolution**2
                      >= min_area_m2 - 1e-9 for k in range(1, n + 1)]
    src = np.where(np.array(keep)[comp], comp, 0)
    owner = _grow(src, allowed)
    seamed = owner.copy()
    for r in range(H):
        for c in range(W):
            o = owner[r, c]
            if o > 0 and any(0 <= r + dr < H and 0 <= c + dc < W and 0 < owner[r + dr, c + dc] < o
                             for dr, dc in NEIGHBOURS):
                seamed[r, c] = 0
    final, n_final = _components(seamed > 0)
    placed = np.zeros((H, W), dtype=bool)
    for j in range(1, n_final + 1):
        if (centre & (final == j)).any():
            placed |= final == j
    whole, n_whole = _components(free)  # enclosed spaces of at least the disc's area
    for j in range(1, n_whole + 1):
        cells = np.argwhere(whole == j)
        touches = any(open_side[x, y] for a, b in cells for dr, dc in NEIGHBOURS
                      for x, y in [(a + dr, b + dc)] if 0 <= x < H and 0 <= y < W)
        if not touches and not placed[whole == j].any() and len(cells) >= np.pi * rc * rc:
            placed |= whole == j
    component, k = _components(placed)
    component = component[1:-1, 1:-1]
    return component > 0, component, k
