"""Reference for topomap.lattice: the coarse-lattice fill rule written as plain loops."""

from __future__ import annotations

import numpy as np


def _usable_box(free, r0, c0, r1, c1):
    return bool(free[min(r0, r1):max(r0, r1) + 1, min(c0, c1):max(c0, c1) + 1].all())


def naive_refine(free, exact, n_classes, *, levels, margin, min_neighbours=1):
    """(z, state) as topomap.lattice.refine_lattice computes them, one cell at a time."""
    H, W = free.shape
    z = np.zeros((H, W, n_classes), dtype=np.float32)
    state = np.zeros((H, W), dtype=np.uint8)

    def compute(cells):
        if cells:
            rows = np.array([r for r, _ in cells])
            cols = np.array([c for _, c in cells])
            z[rows, cols] = exact(rows, cols)
            state[rows, cols] = 1

    S = 2 ** levels
    compute([(r, c) for r in range(0, H, S) for c in range(0, W, S) if free[r, c]])
    for level in range(levels - 1, -1, -1):
        s = 2 ** level
        todo = []
        for r in range(0, H, s):
            for c in range(0, W, s):
                if not free[r, c] or (r % (2 * s) == 0 and c % (2 * s) == 0):
                    continue
                if r % (2 * s) and c % (2 * s):
                    cand = [(r + a, c + b) for a in (-s, s) for b in (-s, s)]
                elif r % (2 * s):
                    cand = [(r - s, c), (r + s, c)]
                else:
                    cand = [(r, c - s), (r, c + s)]
                votes = [(a, b) for a, b in cand if 0 <= a < H and 0 <= b < W and free[a, b]]
                ok = len(votes) >= min_neighbours
                classes = set()
                for a, b in votes:
                    v = [float(x) for x in z[a, b]]
                    top = max(range(n_classes), key=lambda j: (v[j], -j))
                    second = max((v[j] for j in range(n_classes) if j != top), default=-1.0)
                    classes.add(top)
                    ok = ok and _usable_box(free, r, c, a, b) and v[top] - second >= margin
                if ok and len(classes) == 1:
                    z[r, c] = [sum(float(z[a, b, j]) for a, b in votes) / len(votes) for j in range(n_classes)]
                    state[r, c] = 2
                else:
                    todo.append((r, c))
        compute(todo)
    return z, state
