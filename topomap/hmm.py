"""Place labels along a trajectory: the HMM of paper §1.3 and the trajectory inputs it needs.

* Observation model P(z | l) = exp(−KL(z ‖ z̄(l))) (eq. 1.6), z̄(l) the mean classifier
  histogram of class l.
  A weight β (``kl_weight``) sharpens or flattens it, exp(−β·KL); β = 1 is the paper's.
* Transition models for the two actions Move and Stay. Move depends on the distance d travelled
  between two observations (:class:`MoveByDistance`): one matrix per band of run lengths,
  learned from simulated straight runs of those lengths in labelled maps (the paper learns one
  matrix from 20–50 cm runs), interpolated in d and chained for longer steps. Stay (a step
  shorter than ``stay_below_m``: standing or turning in place) is the smoothed identity.
* The forward filter of eq. (1.3) with a uniform Bel(l₀), one transition matrix per step.
* Inputs: pose CSV files (``x,y[,theta]``, metres and degrees, map frame) and random
  trajectories through free space. Recorded scans (CARMEN logs, ROS bags) are read by
  :mod:`topomap.logs` and :mod:`topomap.bags`.

Coordinates: ``free``/``labels`` rasters have row 0 at the top of the map. Inside this module
continuous positions are in cell units, (row, col) with integers at cell centres, so cell
(i, j) covers [i − ½, i + ½) × [j − ½, j + ½). A heading θ is counter-clockwise from +x (the
column direction), so a step of length d moves by (−d sin θ, d cos θ) in (row, col).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from topomap._jit import njit
from topomap.errors import LabelError, TrajectoryError

#: Names that moved to :mod:`topomap.logs`, still importable from here. Imported on first use
#: (PEP 562), not with this module: loading a model imports this module for its HMM parts, and
#: ``topomap.logs`` (~15-20 ms) is no part of a build.
_MOVED_TO_LOGS = ("LaserReading", "parse_carmen", "resample_scan")


def __getattr__(name: str):
    if name in _MOVED_TO_LOGS:
        from topomap import logs

        return getattr(logs, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "observation_likelihood",
    "move_transition_counts",
    "move_counts_by_distance",
    "transitions_from_counts",
    "learn_move_transitions",
    "MoveByDistance",
    "stay_transitions",
    "step_transitions",
    "forward_filter",
    "filter_likelihoods",
    "filter_steps",
    "EvidenceWeights",
    "lag_ends",
    "smooth_steps",
    "filter_trajectory",
    "actions_from_poses",
    "read_poses_csv",
    "write_poses_csv",
    "random_trajectory",
]

# Histogram entries below this are clipped before the logarithm: KL then stays below
# log(1 / _KL_EPS) ≈ 13.8, so no likelihood underflows to exactly zero.
_KL_EPS = 1e-6


# --------------------------------------------------------------------------- observation


def observation_likelihood(z, zbar, *, eps=_KL_EPS, weight=1.0):
    """P(z | l) = exp(−β·KL(z ‖ z̄(l))) for every observation and class (eq. 1.6; β = 1 there).

    Parameters
    ----------
    z : (N, K) or (K,) array_like of float
        Classifier histograms (rows are renormalised to sum to 1).
    zbar : (K_l, K) array_like of float
        Mean histogram z̄(l) of each class l (rows renormalised).
    eps : float, keyword-only
        Both distributions are clipped to at least ``eps`` (then renormalised) before the
        logarithm, so a zero bin of z̄ does not give an infinite divergence.
    weight : float or (N,) array_like, keyword-only
        β ≥ 0 (one for all or one per observation), how much one observation counts (a temperature 1/β): β < 1 trusts a single
        classification less, as when consecutive scans are nearly the same and their errors
        come together.

    Returns
    -------
    (N, K_l) ndarray of float64 (or (K_l,) for a single z)
        Likelihoods in (0, 1]; exactly 1 where z = z̄(l).
    """
    z = np.asarray(z, dtype=np.float64)
    zbar = np.asarray(zbar, dtype=np.float64)
    single = z.ndim == 1
    z2 = np.atleast_2d(z)
    if z2.ndim != 2 or zbar.ndim != 2 or zbar.shape[1] != z2.shape[1]:
        raise ValueError(f"z (N, K) and zbar (K_l, K) do not fit: {z.shape}, {zbar.shape}")
    for name, a in (("z", z2), ("zbar", zbar)):
        if not np.all(np.isfinite(a)) or (a < 0).any() or (a.sum(axis=1) <= 0).any():
            raise ValueError(f"{name} rows must be non-negative, finite and not all zero")
    zc = _clip_normalise(z2, eps)
    zb = _clip_normalise(zbar, eps)
    # KL(z || zb) = sum_k z_k log z_k - sum_k z_k log zb_k
    neg_entropy = np.sum(zc * np.log(zc), axis=1, keepdims=True)
    cross = zc @ np.log(zb).T
    kl = np.maximum(neg_entropy - cross, 0.0)
    w = np.asarray(weight, dtype=np.float64)
    if not (np.all(w >= 0) and np.all(np.isfinite(w))) or w.ndim > 1 or w.ndim == 1 and w.shape != (len(z2),):
        raise ValueError(f"weight must be a number >= 0 or one per observation, got {weight}")
    out = np.exp(-(w[:, None] if w.ndim == 1 else w) * kl)
    return out[0] if single else out


def _clip_normalise(a, eps):
    a = a / a.sum(axis=1, keepdims=True)
    a = np.maximum(a, eps)
    return a / a.sum(axis=1, keepdims=True)


# --------------------------------------------------------------------------- transitions


def _segment_clear(blocked, r0, c0, r1, c1):
    """True when the straight segment between two points crosses no blocked cell.

    Exact grid traversal (Amanatides & Woo) in cell-centre coordinates; off the map counts
    as blocked. Passing exactly through a cell corner also tests the two cells that share
    that corner (conservative: a segment may not squeeze between two diagonal walls).
    """
    H, W = blocked.shape
    # shift to cell-edge coordinates: cell (i, j) covers [i, i+1) x [j, j+1)
    y0, x0, y1, x1 = r0 + 0.5, c0 + 0.5, r1 + 0.5, c1 + 0.5

    def bad(i, j):
        return i < 0 or j < 0 or i >= H or j >= W or blocked[i, j]

    i, j = math.floor(y0), math.floor(x0)
    ie, je = math.floor(y1), math.floor(x1)
    if bad(i, j):
        return False
    dy, dx = y1 - y0, x1 - x0
    si = 1 if dy > 0 else -1
    sj = 1 if dx > 0 else -1
    t_dy = abs(1.0 / dy) if dy != 0 else math.inf
    t_dx = abs(1.0 / dx) if dx != 0 else math.inf
    t_my = ((i + 1 - y0) if dy > 0 else (y0 - i)) * t_dy if dy != 0 else math.inf
    t_mx = ((j + 1 - x0) if dx > 0 else (x0 - j)) * t_dx if dx != 0 else math.inf
    for _ in range(abs(ie - i) + abs(je - j) + 2):
        if i == ie and j == je:
            return True
        if abs(t_my - t_mx) < 1e-12:
            if min(t_my, t_mx) > 1.0:
                return True
            if bad(i + si, j) or bad(i, j + sj):
                return False
            i += si
            j += sj
            t_my += t_dy
            t_mx += t_dx
        elif t_my < t_mx:
            if t_my > 1.0:
                return True
            i += si
            t_my += t_dy
        else:
            if t_mx > 1.0:
                return True
            j += sj
            t_mx += t_dx
        if bad(i, j):
            return False
    return True


def _check_steps(step_min_m, step_max_m, resolution):
    if not (resolution > 0):
        raise ValueError(f"resolution must be > 0 m, got {resolution}")
    if not (0 < step_min_m <= step_max_m):
        raise ValueError(
            f"step lengths must satisfy 0 < step_min_m <= step_max_m, got {step_min_m}, {step_max_m}"
        )


def move_transition_counts(
    labels, *, resolution, n_classes, n_runs=1000, step_min_m=0.2, step_max_m=0.5, rng,
    max_tries_per_run=100,
):
    """Count label before → after of simulated short runs in a labelled map (paper §1.3).

    Each run starts at a uniformly random point of a uniformly random labelled cell, picks a
    uniform heading and a distance uniform in [step_min_m, step_max_m], and goes straight.
    A run whose segment touches a non-labelled cell (wall, unknown, off the map) is drawn
    again from scratch.

    Parameters
    ----------
    labels : (H, W) array_like of int
        Class per cell, −1 = not free.
    resolution : float, keyword-only
        Metres per cell.
    n_classes : int, keyword-only
    n_runs : int, keyword-only
        Number of accepted runs.
    step_min_m, step_max_m : float, keyword-only
        Run length range in metres.
    rng : numpy.random.Generator or int, keyword-only
    max_tries_per_run : int, keyword-only
        Give up (LabelError) after ``n_runs * max_tries_per_run`` rejected draws.

    Returns
    -------
    (K, K) ndarray of int64
        ``counts[a, b]`` = runs from class a ending in class b. Add the counts of several maps
        and normalise with :func:`transitions_from_counts`.
    """
    labels = np.asarray(labels)
    _check_steps(step_min_m, step_max_m, resolution)
    K = int(n_classes)
    if labels.ndim != 2 or not np.issubdtype(labels.dtype, np.integer):
        raise ValueError(f"labels must be a 2-D integer array, got {labels.shape} {labels.dtype}")
    if labels.size and (labels.min() < -1 or labels.max() >= K):
        raise LabelError(f"label raster has values outside -1..{K - 1}")
    rng = np.random.default_rng(rng)
    blocked = labels < 0
    cells = np.argwhere(~blocked)
    if len(cells) == 0:
        raise LabelError("label raster has no labelled cells to simulate moves in")
    counts = np.zeros((K, K), dtype=np.int64)
    accepted = 0
    tries = 0
    budget = int(n_runs) * int(max_tries_per_run)
    batch = 256
    while accepted < n_runs:
        idx = rng.integers(0, len(cells), batch)
        start = cells[idx] + rng.uniform(-0.5, 0.5, (batch, 2))
        theta = rng.uniform(0.0, 2 * math.pi, batch)
        dist = rng.uniform(step_min_m, step_max_m, batch) / resolution
        end = start + np.stack([-dist * np.sin(theta), dist * np.cos(theta)], axis=1)
        for b in range(batch):
            if accepted >= n_runs:
                break
            tries += 1
            if tries > budget:
                raise LabelError(
                    f"only {accepted} of {n_runs} simulated moves of {step_min_m}-{step_max_m} m "
                    "fit in the free space of the labelled map"
                )
            (r0, c0), (r1, c1) = start[b], end[b]
            if not _segment_clear(blocked, r0, c0, r1, c1):
                continue
            a = labels[cells[idx[b], 0], cells[idx[b], 1]]
            e = labels[int(math.floor(r1 + 0.5)), int(math.floor(c1 + 0.5))]
            counts[a, e] += 1
            accepted += 1
    return counts


def transitions_from_counts(counts, *, smoothing=1.0):
    """Row-stochastic transition matrix from before → after counts.

    Parameters
    ----------
    counts : (K, K) array_like
        Pooled counts, ``[a, b]`` = from class a to class b.
    smoothing : float, keyword-only
        Pseudo-count added to every entry so none is exactly zero (> 0). A class that never
        started a run gets a uniform row.

    Returns
    -------
    (K, K) ndarray of float64
        ``T[a, b]`` = P(l_t = b | l_{t−1} = a, Move); rows sum to 1.
    """
    c = np.asarray(counts, dtype=np.float64)
    if c.ndim != 2 or c.shape[0] != c.shape[1] or (c < 0).any():
        raise ValueError(f"counts must be a non-negative (K, K) array, got {c.shape}")
    if not (smoothing > 0):
        raise ValueError(f"smoothing must be > 0, got {smoothing}")
    c = c + smoothing
    return c / c.sum(axis=1, keepdims=True)


def learn_move_transitions(
    labels, *, resolution, n_classes, n_runs=1000, step_min_m=0.2, step_max_m=0.5, rng,
    smoothing=1.0,
):
    """P(l_t | l_{t−1}, Move) of one labelled map: :func:`move_transition_counts` normalised.

    Returns
    -------
    (K, K) ndarray of float64, rows sum to 1, no zero entry.
    """
    counts = move_transition_counts(
        labels, resolution=resolution, n_classes=n_classes, n_runs=n_runs,
        step_min_m=step_min_m, step_max_m=step_max_m, rng=rng,
    )
    return transitions_from_counts(counts, smoothing=smoothing)


def move_counts_by_distance(labels, *, resolution, n_classes, edges_m, n_runs=1000, rng):
    """:func:`move_transition_counts` for each band of run lengths.

    Parameters
    ----------
    labels : (H, W) array_like of int
        Class per cell, −1 = not free.
    resolution : float, keyword-only
        Metres per cell.
    n_classes : int, keyword-only
    edges_m : (B + 1,) sequence of float, keyword-only
        Increasing band edges in metres; band b holds runs of a length uniform in
        [edges_m[b], edges_m[b + 1]].
    n_runs : int, keyword-only
        Accepted runs per band.
    rng : numpy.random.Generator or int, keyword-only

    Returns
    -------
    (B, K, K) ndarray of int64
        ``counts[b, a, e]`` = runs of band b from class a ending in class e.
    """
    edges = _check_edges(edges_m)
    rng = np.random.default_rng(rng)
    return np.stack([
        move_transition_counts(labels, resolution=resolution, n_classes=n_classes, n_runs=n_runs,
                               step_min_m=lo, step_max_m=hi, rng=rng)
        for lo, hi in zip(edges[:-1], edges[1:])
    ])


def _check_edges(edges_m):
    edges = np.asarray(edges_m, dtype=np.float64)
    if edges.ndim != 1 or edges.size < 2 or not np.all(np.isfinite(edges)) or edges[0] <= 0 \
            or np.any(np.diff(edges) <= 0):
        raise ValueError(f"run-length band edges must be >= 2 increasing numbers > 0 m, got {edges_m}")
    return edges


@dataclass(frozen=True, eq=False)
class MoveByDistance:
    """P(l_t | l_{t−1}, Move of d metres) for any distance d.

    Attributes
    ----------
    distances_m : (B,) ndarray of float64
        Strictly increasing run lengths (> 0 m) at which a matrix was learned: the mean
        length of each band of simulated runs.
    matrices : (B, K, K) ndarray of float64
        Row-stochastic; ``matrices[b, a, e]`` = P(e | a, Move of distances_m[b]).

    :meth:`matrix` interpolates linearly in d between the learned lengths, from the identity
    at d = 0 up to the first one; beyond the last length L it chains whole steps of L and the
    rest, M(L)ⁿ · M(d − nL), as a robot that moved further than any simulated run would have
    made several of them. Every result is row-stochastic.
    """

    distances_m: np.ndarray
    matrices: np.ndarray

    def __post_init__(self):
        d = np.array(self.distances_m, dtype=np.float64).reshape(-1)
        m = np.array(self.matrices, dtype=np.float64)
        if d.size < 1 or not np.all(np.isfinite(d)) or d[0] <= 0 or np.any(np.diff(d) <= 0):
            raise ValueError(f"distances_m must be increasing numbers > 0, got {self.distances_m}")
        if m.ndim != 3 or m.shape[0] != d.size or m.shape[1] != m.shape[2]:
            raise ValueError(f"matrices must be ({d.size}, K, K), got {m.shape}")
        if not np.all(np.isfinite(m)) or (m < 0).any() or not np.allclose(m.sum(axis=2), 1.0, atol=1e-6):
            raise ValueError("matrices must be row-stochastic")
        d.setflags(write=False)
        m.setflags(write=False)
        object.__setattr__(self, "distances_m", d)
        object.__setattr__(self, "matrices", m)

    @classmethod
    def from_counts(cls, edges_m, counts, *, smoothing=1.0):
        """From :func:`move_counts_by_distance` counts (pooled over maps): each band normalised
        with :func:`transitions_from_counts`, placed at the band's mean length."""
        edges = _check_edges(edges_m)
        counts = np.asarray(counts)
        if counts.ndim != 3 or counts.shape[0] != edges.size - 1:
            raise ValueError(f"counts must be ({edges.size - 1}, K, K), got {counts.shape}")
        mats = np.stack([transitions_from_counts(c, smoothing=smoothing) for c in counts])
        return cls(0.5 * (edges[:-1] + edges[1:]), mats)

    @property
    def n_classes(self) -> int:
        return int(self.matrices.shape[1])

    def matrix(self, distance_m):
        """(K, K) P(l_t | l_{t−1}, Move of ``distance_m`` metres); see the class docstring."""
        d = float(distance_m)
        if not (d >= 0 and math.isfinite(d)):
            raise ValueError(f"distance must be a finite number >= 0 m, got {distance_m}")
        D, M = self.distances_m, self.matrices
        if d > D[-1]:
            n = int(d // D[-1])
            return np.linalg.matrix_power(M[-1], n) @ self.matrix(d - n * D[-1])
        if d <= D[0]:
            w = d / D[0]
            return (1.0 - w) * np.eye(self.n_classes) + w * M[0]
        b = int(np.searchsorted(D, d))  # D[b - 1] < d <= D[b]
        w = (d - D[b - 1]) / (D[b] - D[b - 1])
        return (1.0 - w) * M[b - 1] + w * M[b]

    def matrices_at(self, distances_m):
        """(N, K, K): :meth:`matrix` of each distance, vectorised up to the last learned length."""
        d = np.asarray(distances_m, dtype=np.float64).reshape(-1)
        if not (np.all(d >= 0) and np.all(np.isfinite(d))):
            raise ValueError("distances must be finite numbers >= 0 m")
        D, M = self.distances_m, self.matrices
        # knots: the identity at 0, then the learned lengths
        knots = np.concatenate([[0.0], D])
        mats = np.concatenate([np.eye(self.n_classes)[None], M])
        dc = np.minimum(d, D[-1])
        b = np.clip(np.searchsorted(knots, dc, side="left"), 1, len(knots) - 1)  # knots[b-1] < dc <= knots[b]
        w = ((dc - knots[b - 1]) / (knots[b] - knots[b - 1]))[:, None, None]
        out = (1.0 - w) * mats[b - 1] + w * mats[b]
        for i in np.flatnonzero(d > D[-1]):
            out[i] = self.matrix(d[i])
        return out

    def to_dict(self) -> dict:
        return {"distances_m": self.distances_m.tolist(), "matrices": self.matrices.tolist()}


def stay_transitions(n_classes, *, smoothing=0.01):
    """P(l_t | l_{t−1}, Stay): the identity, lightly smoothed.

    ``T = (1 − smoothing) I + smoothing / K``; rows sum to 1.
    """
    K = int(n_classes)
    if K < 1:
        raise ValueError(f"n_classes must be >= 1, got {K}")
    if not (0 <= smoothing <= 1):
        raise ValueError(f"smoothing must be in [0, 1], got {smoothing}")
    return (1.0 - smoothing) * np.eye(K) + smoothing / K


# --------------------------------------------------------------------------- filter


def forward_filter(z_seq, moved, *, zbar, move, stay):
    """Belief over place classes along a trajectory (eq. 1.3), uniform Bel(l₀).

    Bel(l_t) = α P(z_t | l_t) Σ_{l_{t−1}} P(l_t | l_{t−1}, u_{t−1}) Bel(l_{t−1}).

    Parameters
    ----------
    z_seq : (T, K) array_like of float
        Classifier histograms along the trajectory.
    moved : (T,) array_like of bool
        ``moved[t]`` is the action u_{t−1} between pose t−1 and t: True = Move, False = Stay.
        ``moved[0]`` is ignored (the first belief is α P(z_0 | l) · uniform).
    zbar : (K, K) array_like
        Mean histogram per class for :func:`observation_likelihood`.
    move, stay : (K, K) array_like
        Row-stochastic transition matrices, ``[a, b]`` = P(b | a, action).

    Returns
    -------
    (T, K) ndarray of float64
        Bel(l_t); rows sum to 1.
    """
    z_seq = np.asarray(z_seq, dtype=np.float64)
    if z_seq.ndim != 2:
        raise ValueError(f"z_seq must be (T, K), got {z_seq.shape}")
    T, _ = z_seq.shape
    lik = observation_likelihood(z_seq, zbar) if T else np.zeros((0, np.shape(zbar)[0]))
    return filter_likelihoods(lik, moved, move=move, stay=stay)


def filter_likelihoods(lik, moved, *, move, stay):
    """The recursion of :func:`forward_filter` for given observation likelihoods.

    Parameters
    ----------
    lik : (T, K) array_like of float
        P(z_t | l) per pose and class (any positive scale).
    moved, move, stay
        As in :func:`forward_filter`.

    Returns
    -------
    (T, K) ndarray of float64
        Bel(l_t); rows sum to 1.
    """
    lik = np.asarray(lik, dtype=np.float64)
    moved = np.asarray(moved, dtype=bool)
    move = np.asarray(move, dtype=np.float64)
    stay = np.asarray(stay, dtype=np.float64)
    T, K = lik.shape
    if moved.shape != (T,):
        raise ValueError(f"moved must be ({T},), got {moved.shape}")
    for name, m in (("move", move), ("stay", stay)):
        if m.shape != (K, K):
            raise ValueError(f"{name} must be ({K}, {K}), got {m.shape}")
    trans = np.empty((T, K, K))
    trans[:] = stay
    trans[moved] = move
    return filter_steps(lik, trans)


def step_transitions(xy, *, move, stay, stay_below_m=0.05):
    """The transition matrix of every step of a trajectory.

    Parameters
    ----------
    xy : (T, 2) array_like of float
        Positions in metres.
    move : MoveByDistance or (K, K) array_like
        The Move model; a plain matrix (models before distance-dependent transitions) serves
        every step length alike.
    stay : (K, K) array_like
        The Stay matrix, for steps shorter than ``stay_below_m`` (standing, turning in place).
    stay_below_m : float, keyword-only

    Returns
    -------
    (T, K, K) ndarray of float64
        ``trans[t]`` = P(l_t | l_{t−1}, u_{t−1}); ``trans[0]`` is the identity (unused).
    """
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"xy must be (T, 2), got {xy.shape}")
    stay = np.asarray(stay, dtype=np.float64)
    K = stay.shape[0]
    T = len(xy)
    trans = np.empty((T, K, K))
    if T:
        trans[0] = np.eye(K)
    d = np.hypot(*(np.diff(xy, axis=0).T)) if T > 1 else np.zeros(0)
    fixed = None if isinstance(move, MoveByDistance) else np.asarray(move, dtype=np.float64)
    if fixed is not None and fixed.shape != (K, K) or fixed is None and move.n_classes != K:
        raise ValueError(f"move and stay must both be for {K} classes")
    if T > 1:
        if fixed is not None:
            trans[1:] = fixed
        else:
            trans[1:] = move.matrices_at(d)
        trans[1:][d < stay_below_m] = stay
    return trans


def filter_steps(lik, trans):
    """The forward recursion (eq. 1.3) with one transition matrix per step, uniform Bel(l₀).

    Parameters
    ----------
    lik : (T, K) array_like of float
        P(z_t | l) per pose and class (any positive scale).
    trans : (T, K, K) array_like of float
        ``trans[t]`` = P(l_t | l_{t−1}, u_{t−1}), row-stochastic; ``trans[0]`` is ignored.

    Returns
    -------
    (T, K) ndarray of float64
        Bel(l_t); rows sum to 1.
    """
    lik = np.asarray(lik, dtype=np.float64)
    trans = np.asarray(trans, dtype=np.float64)
    if lik.ndim != 2:
        raise ValueError(f"lik must be (T, K), got {lik.shape}")
    T, K = lik.shape
    if trans.shape != (T, K, K):
        raise ValueError(f"trans must be ({T}, {K}, {K}), got {trans.shape}")
    bel = np.empty((T, K))
    prior = np.full(K, 1.0 / K)
    for t in range(T):
        if t > 0:
            prior = bel[t - 1] @ trans[t]
        b = lik[t] * prior
        s = b.sum()
        # Only reachable with a degenerate transition matrix; keep the prediction.
        bel[t] = b / s if s > 0 else prior / prior.sum()
    return bel



@dataclass(frozen=True, eq=False)
class EvidenceWeights:
    """β(d): how much an observation counts, by the distance d from the previous pose.

    Scans a few centimetres apart are nearly the same and so are their classification errors;
    the filter would count one piece of evidence many times. β(d) (learned on simulated walks
    with those spacings in the training maps) is interpolated linearly between the learned
    spacings and constant beyond them.

    ``at(d, capped=True)`` first bounds the evidence per metre of path at each learned spacing
    dᵢ by that of the longest one D: βᵢ ≤ β(D)·dᵢ/D. The classifier's errors come in runs metres
    long (a hall called the wrong class from end to end), so scans closer together repeat their
    error rather than add evidence. The per-band choice of β cannot see this: its training walks
    (300 poses) give per-map rates too noisy for the one-point rule at short steps (with every
    candidate 2–13 of the 96 training buildings lost more than a point, and the β it chose for
    0.05–0.2 m steps was 0.7 or 2 on two draws of the walks), while at the longest spacing the
    rule is informative. Below the shortest learned spacing β stays constant (as uncapped):
    scaling it down further with d (β(d) ≤ β(D)·d/D for every d) cost the 360° scans cast at the
    Freiburg 079 log's poses (0.1 m apart) 1.25 points, most of them doorway poses, against
    0.87 this way (benchmarks/hmm.py log; uncapped −0.06).

    Attributes
    ----------
    distances_m : (B,) ndarray of float64
        Strictly increasing step lengths (> 0 m).
    weights : (B,) ndarray of float64
        β ≥ 0 at each of them.
    """

    distances_m: np.ndarray
    weights: np.ndarray

    def __post_init__(self):
        d = np.array(self.distances_m, dtype=np.float64).reshape(-1)
        w = np.array(self.weights, dtype=np.float64).reshape(-1)
        if d.size < 1 or not np.all(np.isfinite(d)) or d[0] <= 0 or np.any(np.diff(d) <= 0):
            raise ValueError(f"distances_m must be increasing numbers > 0, got {self.distances_m}")
        if w.shape != d.shape or not np.all(np.isfinite(w)) or (w < 0).any():
            raise ValueError(f"weights must be {d.size} finite numbers >= 0, got {self.weights}")
        d.setflags(write=False)
        w.setflags(write=False)
        object.__setattr__(self, "distances_m", d)
        object.__setattr__(self, "weights", w)

    def at(self, distance_m, *, capped: bool = False):
        """β at the given step length(s) in metres (array in, array out); ``capped``: the
        weight learned at each spacing dᵢ is at most β(D)·dᵢ/D, D the longest learned spacing,
        before the interpolation."""
        w = self.weights
        if capped:
            w = np.minimum(w, w[-1] / self.distances_m[-1] * self.distances_m)
        return np.interp(np.asarray(distance_m, dtype=np.float64), self.distances_m, w)

    def to_dict(self) -> dict:
        return {"distances_m": self.distances_m.tolist(), "weights": self.weights.tolist()}


def lag_ends(xy, lag_m):
    """For each pose t, the last pose at most ``lag_m`` metres further along the path.

    Returns
    -------
    (T,) ndarray of int64
        ``end[t] >= t``; the path length is the sum of the step lengths.
    """
    xy = np.asarray(xy, dtype=np.float64)
    if not (lag_m >= 0 and math.isfinite(lag_m)):
        raise ValueError(f"lag must be a finite number >= 0 m, got {lag_m}")
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*(np.diff(xy, axis=0).T)))]) if len(xy) else np.zeros(0)
    return np.maximum(np.searchsorted(s, s + lag_m + 1e-9, side="right") - 1, np.arange(len(s)))


@njit(cache=True)
def _fixed_lag(alpha, lik, trans, end, out):  # pragma: no cover - compiled
    T, K = alpha.shape
    b = np.empty(K)
    tmp = np.empty(K)
    for t in range(T):
        for k in range(K):
            b[k] = 1.0
        for u in range(end[t], t, -1):
            # b <- trans[u] @ (lik[u] * b), normalised (a backward message)
            for k in range(K):
                tmp[k] = lik[u, k] * b[k]
            tot = 0.0
            for a in range(K):
                v = 0.0
                for k in range(K):
                    v += trans[u, a, k] * tmp[k]
                b[a] = v
                tot += v
            if tot > 0:
                for a in range(K):
                    b[a] /= tot
        tot = 0.0
        for k in range(K):
            out[t, k] = alpha[t, k] * b[k]
            tot += out[t, k]
        if tot > 0:
            for k in range(K):
                out[t, k] /= tot
        else:
            for k in range(K):
                out[t, k] = alpha[t, k]


def smooth_steps(lik, trans, end):
    """Fixed-lag smoothing: P(l_t | z_0 … z_end[t]) for every pose t (forward-backward).

    Parameters
    ----------
    lik, trans
        As in :func:`filter_steps`.
    end : (T,) array_like of int
        ``t <= end[t] < T``: the last observation the belief at t may use; ``end[t] = t`` is
        the filter itself (see :func:`lag_ends`).

    Returns
    -------
    (T, K) ndarray of float64
        Rows sum to 1.
    """
    alpha = filter_steps(lik, trans)
    T = alpha.shape[0]
    end = np.ascontiguousarray(end, dtype=np.int64)
    if end.shape != (T,) or (T and ((end < np.arange(T)).any() or (end >= T).any())):
        raise ValueError(f"end must be ({T},) with t <= end[t] < {T}")
    if T == 0 or np.all(end == np.arange(T)):
        return alpha
    out = np.empty_like(alpha)
    _fixed_lag(alpha, np.ascontiguousarray(lik, dtype=np.float64),
               np.ascontiguousarray(trans, dtype=np.float64), end, out)
    return out


def filter_trajectory(z_seq, xy, *, zbar, move, stay, stay_below_m=0.05, kl_weight=1.0, lag_m=0.0,
                      cap_evidence=False):
    """Bel(l_t) along a trajectory of poses: observation model, per-step transitions, filter.

    Parameters
    ----------
    z_seq : (T, K) array_like of float
        Classifier histograms at the poses.
    xy : (T, 2) array_like of float
        The poses' positions in metres (the step lengths choose the transitions).
    zbar : (K, K) array_like
        Mean histogram per class.
    move : MoveByDistance or (K, K) array_like
    stay : (K, K) array_like
    stay_below_m : float, keyword-only
        See :func:`step_transitions`.
    kl_weight : float or EvidenceWeights, keyword-only
        β of :func:`observation_likelihood`, one for all poses or by the step length (the
        first pose counts as a step of infinite length: its evidence is new).
    cap_evidence : bool, keyword-only
        With :class:`EvidenceWeights`: bound the evidence per metre (``EvidenceWeights.at``
        with ``capped``; the ``hmm.cap_evidence_per_metre`` setting).
    lag_m : float, keyword-only
        0: the paper's filter, Bel(l_t) from z_0 … z_t. > 0: the label of a pose also uses
        the observations up to ``lag_m`` metres further along the path (fixed-lag
        smoothing): a pose is labelled once the robot has driven that far past it, and a
        class change is not recognised late.

    Returns
    -------
    (T, K) ndarray of float64
    """
    z_seq = np.asarray(z_seq, dtype=np.float64)
    xy = np.asarray(xy, dtype=np.float64)
    if z_seq.ndim != 2 or xy.ndim != 2 or len(z_seq) != len(xy):
        raise ValueError(f"z_seq must be (T, K) with T = len(xy), got {z_seq.shape} and {xy.shape}")
    T = len(z_seq)
    K = np.shape(zbar)[0]
    if isinstance(kl_weight, EvidenceWeights):
        d = np.concatenate([[np.inf], np.hypot(*(np.diff(xy, axis=0).T))]) if T else np.zeros(0)
        weight = kl_weight.at(d, capped=cap_evidence)
    else:
        weight = kl_weight
    lik = observation_likelihood(z_seq, zbar, weight=weight) if T else np.zeros((0, K))
    trans = step_transitions(xy, move=move, stay=stay, stay_below_m=stay_below_m)
    return smooth_steps(lik, trans, lag_ends(xy, lag_m))

def actions_from_poses(xy, *, stay_below_m=0.05):
    """Move/Stay per step from consecutive positions.

    Parameters
    ----------
    xy : (T, 2) array_like of float
        Positions in metres.
    stay_below_m : float, keyword-only
        A step shorter than this is Stay (rotations in place are Stay).

    Returns
    -------
    (T,) ndarray of bool
        ``moved[t]`` = |xy[t] − xy[t−1]| ≥ stay_below_m; ``moved[0]`` = False.
    """
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"xy must be (T, 2), got {xy.shape}")
    moved = np.zeros(len(xy), dtype=bool)
    if len(xy) > 1:
        moved[1:] = np.hypot(*(np.diff(xy, axis=0).T)) >= stay_below_m
    return moved


def _is_float(t):
    try:
        float(t)
        return True
    except ValueError:
        return False


# --------------------------------------------------------------------------- pose files


def read_poses_csv(path, *, free, to_cell):
    """Read a trajectory CSV ``x,y[,theta]`` (metres, degrees, map frame).

    A first line whose first field is not a number is a header; blank lines and lines
    starting with ``#`` are skipped. All data lines must have the column count of the first
    one (2 or 3).

    Parameters
    ----------
    path : str or Path
    free : (H, W) ndarray of bool
        Free cells of the map.
    to_cell : callable
        ``to_cell(x, y) -> (row, col)`` integer cell indices of a point in metres (may be out
        of range for points off the map).

    Returns
    -------
    xy : (T, 2) ndarray of float64
        Metres.
    theta : (T,) ndarray of float64 or None
        Radians (converted from the file's degrees), None without a theta column.

    Raises
    ------
    TrajectoryError
        ``path:line: …`` for text in a number field, NaN/inf, a wrong column count, a pose off
        the map or in a non-free cell, or a file without poses.
    """
    path = Path(path)
    free = np.asarray(free, dtype=bool)
    H, W = free.shape
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as e:
        raise TrajectoryError(f"{path}: cannot read the pose file ({e.strerror})") from None
    except UnicodeDecodeError:
        raise TrajectoryError(f"{path}: not a text file (UTF-8)") from None
    names = ("x", "y", "theta")
    rows = []
    n_cols = None
    first = True
    for line_no, fields in _csv_lines(text):
        where = f"{path}:{line_no}"
        fields = [f.strip() for f in fields]
        if first:
            first = False
            if fields and not _is_float(fields[0]):
                header = [f.lower() for f in fields]
                if header[:2] != ["x", "y"] or len(header) > 3 or (
                    len(header) == 3 and header[2] not in ("theta", "theta_deg", "yaw", "yaw_deg")
                ):
                    raise TrajectoryError(
                        f"{where}: header must be 'x,y' or 'x,y,theta', found '{','.join(fields)}'"
                    )
                n_cols = len(header)
                continue
        if n_cols is None:
            if len(fields) not in (2, 3):
                raise TrajectoryError(
                    f"{where}: expected 2 or 3 columns (x,y[,theta]), found {len(fields)}"
                )
            n_cols = len(fields)
        if len(fields) != n_cols:
            raise TrajectoryError(f"{where}: expected {n_cols} columns, found {len(fields)}")
        vals = []
        for name, f in zip(names, fields):
            try:
                v = float(f)
            except ValueError:
                raise TrajectoryError(f"{where}: {name} '{f}' is not a number") from None
            if not math.isfinite(v):
                raise TrajectoryError(f"{where}: {name} is {f}, must be a finite number")
            vals.append(v)
        x, y = vals[0], vals[1]
        r, c = to_cell(x, y)
        r, c = int(r), int(c)
        if not (0 <= r < H and 0 <= c < W):
            raise TrajectoryError(f"{where}: pose ({x:g}, {y:g}) is outside the map")
        if not free[r, c]:
            raise TrajectoryError(
                f"{where}: pose ({x:g}, {y:g}) is in an occupied or unknown cell"
            )
        rows.append(vals)
    if not rows:
        raise TrajectoryError(f"{path}: no poses in the file")
    data = np.array(rows, dtype=np.float64)
    theta = np.deg2rad(data[:, 2]) if n_cols == 3 else None
    return data[:, :2].copy(), theta


def _csv_lines(text):
    for line_no, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        yield line_no, next(csv.reader([line]))


def write_poses_csv(xy, theta=None):
    """CSV text ``x,y,theta`` (metres, degrees) of a trajectory.

    Parameters
    ----------
    xy : (T, 2) array_like of float
        Metres.
    theta : (T,) array_like of float or None
        Radians. None: the direction of travel to the next pose (the last pose keeps the
        previous heading; 0 for a single pose).

    Returns
    -------
    str
        Header line then one line per pose, 4 decimals for metres, 2 for degrees.
    """
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"xy must be (T, 2), got {xy.shape}")
    if theta is None:
        theta = np.zeros(len(xy))
        if len(xy) > 1:
            d = np.diff(xy, axis=0)
            theta[:-1] = np.arctan2(d[:, 1], d[:, 0])
            theta[-1] = theta[-2]
    theta = np.asarray(theta, dtype=np.float64)
    if theta.shape != (len(xy),):
        raise ValueError(f"theta must be ({len(xy)},), got {theta.shape}")
    deg = (np.rad2deg(theta) + 180.0) % 360.0 - 180.0
    buf = io.StringIO()
    buf.write("x,y,theta\n")
    for (x, y), t in zip(xy, deg):
        buf.write(f"{x:.4f},{y:.4f},{t:.2f}\n")
    return buf.getvalue()


# --------------------------------------------------------------------------- random walks


def random_trajectory(
    free, *, resolution, to_world, length_m, step_min_m=0.2, step_max_m=0.5, rng,
    turn_sd_deg=15.0, max_tries=100,
):
    """A random walk through free space, as a robot trajectory for ``topomap trajectory``.

    Starts at the centre of a uniformly random free cell with a uniform heading. Each step
    has a length uniform in [step_min_m, step_max_m] and keeps the heading up to a normal
    turn of ``turn_sd_deg``; a step whose straight segment would touch a non-free cell is
    redrawn with a uniformly random heading (up to ``max_tries`` times). Stops once the
    walked length reaches ``length_m``.

    Parameters
    ----------
    free : (H, W) array_like of bool
    resolution : float, keyword-only
        Metres per cell.
    to_world : callable, keyword-only
        ``to_world(row, col) -> (x, y)`` metres, for fractional (row, col) with integers at
        cell centres (an affine map).
    length_m : float, keyword-only
        Path length to walk, metres.
    step_min_m, step_max_m : float, keyword-only
    rng : numpy.random.Generator or int, keyword-only
    turn_sd_deg : float, keyword-only
        Standard deviation of the heading change of an unblocked step, degrees.
    max_tries : int, keyword-only
        Draws per step before restarting from another random cell (a pocket where no step
        fits); after ``max_tries`` restarts, TrajectoryError.

    Returns
    -------
    (T, 2) ndarray of float64
        Poses in metres, T ≥ 2 (the start and at least one step).
    """
    free = np.asarray(free, dtype=bool)
    _check_steps(step_min_m, step_max_m, resolution)
    if not (length_m > 0):
        raise ValueError(f"length_m must be > 0, got {length_m}")
    rng = np.random.default_rng(rng)
    cells = np.argwhere(free)
    if len(cells) == 0:
        raise TrajectoryError("the map has no free cell to walk in")
    blocked = ~free
    turn_sd = math.radians(turn_sd_deg)

    def start():
        r, c = cells[rng.integers(len(cells))]
        return float(r), float(c), rng.uniform(0, 2 * math.pi)

    for _restart in range(max_tries):
        r, c, heading = start()
        path = [(r, c)]
        walked = 0.0
        stuck = False
        while walked < length_m:
            for attempt in range(max_tries):
                th = heading + rng.normal(0.0, turn_sd) if attempt == 0 else rng.uniform(0, 2 * math.pi)
                d = rng.uniform(step_min_m, step_max_m)
                dc = d / resolution
                r1, c1 = r - dc * math.sin(th), c + dc * math.cos(th)
                if _segment_clear(blocked, r, c, r1, c1):
                    r, c, heading = r1, c1, th
                    path.append((r, c))
                    walked += d
                    break
            else:
                stuck = True
                break
        if not stuck:
            return np.array([to_world(pr, pc) for pr, pc in path], dtype=np.float64)
        # Walked into a pocket where no step fits: start again somewhere else.
    raise TrajectoryError(
        f"could not walk {length_m} m with {step_min_m}-{step_max_m} m steps through the free "
        "space (too little room)"
    )
