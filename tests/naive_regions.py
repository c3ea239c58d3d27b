"""Slow, obviously correct references for topomap.regions (merge into tests/naive.py)."""

import numpy as np
from scipy import ndimage

EIGHT = np.ones((3, 3), dtype=int)


def naive_region_partition(labels):
    """Region ids from scipy.ndimage.label run per class with an 8-connected structure.

    Ids are offset per class (not raster ordered); compare partitions, not numbers.
    """
    labels = np.asarray(labels)
    out = np.zeros(labels.shape, np.int64)
    nxt = 0
    for k in np.unique(labels[labels >= 0]):
        lab, n = ndimage.label(labels == k, structure=EIGHT)
        out[lab > 0] = lab[lab > 0] + nxt
        nxt += n
    return out


def naive_connections(ids):
    """Brute force over every cell and all 8 neighbours.

    Returns dict (a, b) with a < b → (border, contacts, midpoints) where border counts the
    4-adjacent cell pairs, contacts all 8-adjacent pairs, midpoints the list of their
    midpoints (row, col).
    """
    H, W = ids.shape
    out = {}
    for r in range(H):
        for c in range(W):
            p = int(ids[r, c])
            if p == 0:
                continue
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    if (dr, dc) == (0, 0):
                        continue
                    rr, cc = r + dr, c + dc
                    if not (0 <= rr < H and 0 <= cc < W):
                        continue
                    q = int(ids[rr, cc])
                    if q == 0 or q == p or p > q:
                        continue  # count each unordered pair once, from the smaller id
                    b, n, mids = out.get((p, q), (0, 0, []))
                    out[(p, q)] = (b + (abs(dr) + abs(dc) == 1), n + 1,
                                   mids + [(r + dr / 2, c + dc / 2)])
    return out


def naive_wall_lengths(ids):
    """Per region 1..n of ``ids``: the Cauchy–Crofton length of its border with id 0 and the
    map's edge, from :func:`naive_connections` on the map padded by one ring, with every cell
    of no region (0) made one more region n + 1."""
    ids = np.asarray(ids, dtype=np.int64)
    n = int(ids.max()) if ids.size else 0
    padded = np.pad(np.where(ids == 0, n + 1, ids), 1, constant_values=n + 1)
    out = np.zeros(n)
    for (a, b), (border, contacts, _) in naive_connections(padded).items():
        if b == n + 1:
            out[a - 1] = np.pi / 8 * (border + (contacts - border) / np.sqrt(2.0))
    return out


def naive_contact_candidates(mids, tol=1e-9):
    """Midpoints nearest to the mean of ``mids`` (any of them is a valid contact point)."""
    m = np.asarray(mids, dtype=float)
    mean = m.mean(axis=0)
    d = ((m - mean) ** 2).sum(axis=1)
    return m[d <= d.min() + tol]


def naive_touching_pairs(ids, n):
    """Every 8-adjacent pair of cells of two different regions, with numpy masks.

    Forward directions (0, 1), (1, -1), (1, 0), (1, 1) in that order, each in raster order
    of the first cell: code ``min * (n + 1) + max``, midpoint row, column, 4-adjacent or not.
    """
    H, W = ids.shape
    codes, mid_r, mid_c, edge = [], [], [], []
    rows, cols = np.indices((H, W))
    for dr, dc in ((0, 1), (1, -1), (1, 0), (1, 1)):
        r1 = H - dr
        c0, c1 = max(0, -dc), W - max(0, dc)
        if r1 <= 0 or c1 <= c0:
            continue
        p = ids[:r1, c0:c1]
        q = ids[dr:r1 + dr, c0 + dc:c1 + dc]
        m = (p > 0) & (q > 0) & (p != q)
        a = np.minimum(p[m], q[m]).astype(np.int64)
        b = np.maximum(p[m], q[m]).astype(np.int64)
        codes.append(a * (n + 1) + b)
        mid_r.append(rows[:r1, c0:c1][m] + 0.5 * dr)
        mid_c.append(cols[:r1, c0:c1][m] + 0.5 * dc)
        edge.append(np.full(a.shape, abs(dr) + abs(dc) == 1))
    if not codes:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0, bool)
    return tuple(np.concatenate(x) for x in (codes, mid_r, mid_c, edge))


def naive_sorted_connections(ids, n):
    """:func:`topomap.regions._connections` as it was computed from :func:`naive_touching_pairs`
    (direction by direction): the pairs sorted by midpoint with a stable ``np.lexsort``, then
    per pair the border, contacts, mean midpoint and the touching pair nearest to it (the first
    in that order on ties). ``(pairs, border, contacts, contact)``."""
    code, mr, mc, is_edge = naive_touching_pairs(ids, n)
    if code.size == 0:
        return np.zeros((0, 2), np.int32), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2))
    order = np.lexsort((mc, mr))
    code, mr, mc, is_edge = code[order], mr[order], mc[order], is_edge[order]
    uniq, inv, counts = np.unique(code, return_inverse=True, return_counts=True)
    border = np.bincount(inv, weights=is_edge, minlength=uniq.size).astype(np.int64)
    mean_r = np.bincount(inv, weights=mr, minlength=uniq.size) / counts
    mean_c = np.bincount(inv, weights=mc, minlength=uniq.size) / counts
    d2 = (mr - mean_r[inv]) ** 2 + (mc - mean_c[inv]) ** 2
    pick = np.lexsort((d2, inv))[np.r_[0, np.cumsum(counts)[:-1]]]
    pairs = np.stack([uniq // (n + 1), uniq % (n + 1)], axis=1).astype(np.int32)
    return pairs, border, counts.astype(np.int64), np.stack([mr[pick], mc[pick]], axis=1)


def naive_raster_ids(labels):
    """Region ids 1..n numbered in raster order of first cells, from scipy.ndimage.label."""
    part = naive_region_partition(labels)
    ids = np.zeros(part.shape, np.int32)
    flat = part.ravel()
    nz = np.flatnonzero(flat)
    _, first = np.unique(flat[nz], return_index=True)
    order = np.argsort(nz[first])  # regions by their first cell
    lut = np.zeros(flat.max() + 1 if flat.size else 1, np.int32)
    lut[np.unique(flat[nz])[order]] = np.arange(1, order.size + 1)
    ids.ravel()[:] = lut[flat]
    return ids


def naive_crofton(ids, i, j=None):
    """Length (cells) of the outline of region ``i`` of the id raster ``ids`` (with ``j``: of its
    border with region ``j`` only), by the Cauchy-Crofton estimate pi/8 (n4 + nd / sqrt 2) over
    the 8-neighbour cell pairs it crosses, counted cell by cell; off the map counts as a wall."""
    H, W = ids.shape
    n4 = nd = 0
    for r in range(H):
        for c in range(W):
            if ids[r, c] != i:
                continue
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    if dr == dc == 0:
                        continue
                    rr, cc = r + dr, c + dc
                    other = ids[rr, cc] if 0 <= rr < H and 0 <= cc < W else 0
                    if other == i or (j is not None and other != j):
                        continue
                    if dr == 0 or dc == 0:
                        n4 += 1
                    else:
                        nd += 1
    return np.pi / 8 * (n4 + nd / np.sqrt(2))


def naive_correct_labels(labels, *, classes, resolution, min_room_area_m2=1.0,
                         min_door_area_m2=0.1, max_door_area_m2=None, max_enclosed_area_m2=0.0,
                         open_border_m=0.0, join_enclosed_corridors=False, corridor_open_share=0.0,
                         join_corridor_bands=False, door_class="doorway", max_passes=100):
    """Region correction recomputing the regions from the repainted raster every pass, with
    the candidate rules, visiting order and neighbour choice of correct_labels spelt out."""
    from topomap.regions import find_regions

    lab = np.array(labels, dtype=np.int64)
    door = classes.index(door_class) if door_class in classes else -1
    cell = resolution ** 2
    for _ in range(max_passes):
        reg = find_regions(lab)
        nbs = {i: [] for i in range(1, reg.n + 1)}  # (neighbour, border, contacts)
        for (a, b), bo, co in zip(reg.pairs.tolist(), reg.border.tolist(), reg.contacts.tolist()):
            nbs[a].append((b, bo, co))
            nbs[b].append((a, bo, co))

        def best(i):
            if not nbs[i]:
                return 0
            return min(nbs[i], key=lambda t: (-t[1], -t[2], -int(reg.n_cells[t[0] - 1]), t[0]))[0]

        cand = []
        for i in range(1, reg.n + 1):
            area = reg.n_cells[i - 1] * cell
            is_door = reg.label[i - 1] == door
            n_nb = len(nbs[i])
            bad = area < (min_door_area_m2 if is_door else min_room_area_m2)
            bad |= is_door and max_door_area_m2 is not None and area > max_door_area_m2
            others = [t for t in nbs[i] if reg.label[t[0] - 1] != door]
            door_border = sum(t[1] for t in nbs[i] if reg.label[t[0] - 1] == door)
            if max_enclosed_area_m2 > 0 and not is_door and len(others) == 1:
                wide = open_border_m > 0 and others[0][1] * resolution > open_border_m
                bad |= area <= max_enclosed_area_m2 and (n_nb == 1 or others[0][1] > door_border or wide)
            bad |= is_door and n_nb < 2
            if join_enclosed_corridors and classes[reg.label[i - 1]] == "corridor":
                if len(others) == 1:
                    j, bo, _ = others[0]
                    along = (corridor_open_share > 0 and best(i) == j and naive_crofton(reg.ids, i, j)
                             > corridor_open_share * naive_crofton(reg.ids, i))
                    bad |= (classes[reg.label[j - 1]] == "room" and reg.n_cells[j - 1] > reg.n_cells[i - 1]
                            and (bo > door_border or along))
            if (join_corridor_bands and classes[reg.label[i - 1]] == "corridor" and len(others) >= 2
                    and area <= max_enclosed_area_m2):
                rooms = all(classes[reg.label[j - 1]] == "room" and reg.n_cells[j - 1] > reg.n_cells[i - 1]
                            for j, _, _ in others)
                bad |= (rooms and door_border > 0 and sum(t[1] for t in others) > door_border
                        and classes[reg.label[best(i) - 1]] == "room")
            if bad and n_nb > 0:
                cand.append(i)
        if not cand:
            return lab
        cand.sort(key=lambda i: (reg.n_cells[i - 1], i))
        new = reg.label.copy()
        flipped, target = set(), set()
        for i in cand:
            nb = best(i)
            if i in target or nb in flipped:
                continue
            flipped.add(i)
            target.add(nb)
            new[i - 1] = reg.label[nb - 1]
        lab = np.where(reg.ids > 0, new[np.maximum(reg.ids, 1) - 1], -1)
    return lab
