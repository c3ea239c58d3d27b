"""Slow, obviously correct references for topomap.relaxation (explicit loops)."""

import numpy as np


def naive_initial(z, free):
    """p⁽⁰⁾: z (renormalised) with p(wall) = 0 on free cells, the wall one-hot elsewhere."""
    H, W, K = z.shape
    p = np.zeros((H, W, K + 1))
    for i in range(H):
        for j in range(W):
            if free[i, j]:
                row = np.asarray(z[i, j], dtype=float)
                p[i, j, :K] = row / row.sum()
            else:
                p[i, j, K] = 1.0
    return p


def naive_relax_step(p, free, R):
    """One relaxation step (eqs. 1.7, 1.8) with loops over cells, neighbours and labels.

    Neighbours off the map are wall (the last label); non-free cells keep their p.
    """
    H, W, L = p.shape
    wall = np.zeros(L)
    wall[L - 1] = 1.0
    out = p.copy()
    for i in range(H):
        for j in range(W):
            if not free[i, j]:
                continue
            q = np.zeros(L)
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    if di == 0 and dj == 0:
                        continue
                    ii, jj = i + di, j + dj
                    pj = p[ii, jj] if (0 <= ii < H and 0 <= jj < W) else wall
                    for l in range(L):
                        for l2 in range(L):
                            q[l] += (1.0 / 8.0) * R[l, l2] * pj[l2]
            num = np.array([p[i, j, l] * (1.0 + q[l]) for l in range(L)])
            total = num.sum()
            if total > 0:
                out[i, j] = num / total
    return out


def naive_pair_counts(labels, n_classes):
    """Label counts over all cells and ordered 8-neighbour pairs (off map = wall), no crop."""
    H, W = labels.shape
    L = n_classes + 1
    wall = n_classes

    def lab(i, j):
        if 0 <= i < H and 0 <= j < W and labels[i, j] >= 0:
            return int(labels[i, j])
        return wall

    cells = np.zeros(L, dtype=np.int64)
    pairs = np.zeros((L, L), dtype=np.int64)
    for i in range(H):
        for j in range(W):
            a = lab(i, j)
            cells[a] += 1
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    if di == 0 and dj == 0:
                        continue
                    pairs[a, lab(i + di, j + dj)] += 1
    return cells, pairs


def naive_compatibility(p_l, p_l_given):
    """Eq. (1.9) for one pair of numbers."""
    if p_l < p_l_given:
        return (1.0 - p_l / p_l_given) / (1.0 - p_l)
    return p_l_given / p_l - 1.0


def naive_relax_frozen(z, free, R, *, n_iter, freeze, block_w=16):
    """``relax(..., freeze=freeze, tol=0)`` for a map whose free cells reach all four borders
    (so the kernel's blocks are columns (c + 1) // block_w of each row): a block whose 3 x 3
    neighbourhood of blocks all changed by less than ``freeze`` in the last step keeps its p."""
    H, W = free.shape
    nb = (W + 2 + block_w - 1) // block_w
    p = naive_initial(z, free)
    active = np.ones((H + 2, nb), bool)
    for _ in range(n_iter):
        new = naive_relax_step(p, free, R)
        change = np.zeros((H + 2, nb))
        for i in range(H):
            for j in range(W):
                b = (j + 1) // block_w
                if not active[i + 1, b]:
                    new[i, j] = p[i, j]
                change[i + 1, b] = max(change[i + 1, b], float(np.abs(new[i, j] - p[i, j]).max()))
        for i in range(H + 2):
            for b in range(nb):
                active[i, b] = bool((change[max(0, i - 1):i + 2, max(0, b - 1):b + 2] >= freeze).any())
        p = new
    return p
