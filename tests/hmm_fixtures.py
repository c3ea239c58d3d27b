"""Hand-made inputs shared by the HMM tests (tests/test_hmm.py, tests/test_hmm_distance.py)."""

import numpy as np


def rooms_corridor_doorways():
    """0.05 m cells: three 3 x 3 m rooms above a 1.5 m corridor, 0.8 m doors 0.6 m deep.

    Labels 0 room, 1 corridor, 2 doorway, −1 wall; each doorway goes through the 12-cell wall.
    """
    room, corridor, door = 0, 1, 2
    lab = np.full((120, 220), -1)
    lab[70:100, 5:215] = corridor
    for k in range(3):
        c0 = 10 + 70 * k
        lab[5:58, c0 : c0 + 60] = room
        lab[58:70, c0 + 22 : c0 + 38] = door
    return lab


def random_stochastic(rng, k, n=None):
    """A random row-stochastic (k, k) matrix, or n of them (n, k, k), no entry below ~0.05 / k."""
    shape = (k, k) if n is None else (n, k, k)
    a = rng.uniform(0.05, 1.0, shape)
    return a / a.sum(axis=-1, keepdims=True)
