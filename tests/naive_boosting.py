"""Slow, obviously correct references for topomap.boosting (merged into tests/naive.py later)."""

import itertools
import math

import numpy as np


def naive_cut_points(f):
    """Candidate cut points of one feature: −inf, midpoints of consecutive distinct values, +inf."""
    u = np.unique(np.asarray(f, dtype=np.float32)).astype(np.float64)
    mids = [0.5 * (u[i] + u[i + 1]) for i in range(len(u) - 1)]
    return [-math.inf, *mids, math.inf]


def naive_stump(f, kind, polarity, theta1, theta2):
    """h(f) of one stump, by the paper's formulas (1.1) and (1.2), one sample at a time."""
    out = np.empty(len(f))
    for i, v in enumerate(np.asarray(f, dtype=np.float32)):
        v = float(v)
        if kind == 0:
            out[i] = 1.0 if polarity * v < polarity * theta1 else -1.0
        else:
            out[i] = polarity if theta1 < v < theta2 else -polarity
    return out


def naive_r(f, y, d, kind, polarity, theta1, theta2):
    """r = Σ D(n) y_n h(x_n), summed in a plain loop."""
    h = naive_stump(f, kind, polarity, theta1, theta2)
    return float(sum(d[i] * y[i] * h[i] for i in range(len(f))))


def naive_best_threshold(f, y, d):
    """Max r over every threshold (all cut points) and both polarities: (r, p, θ)."""
    best = (-math.inf, None, None)
    for theta in naive_cut_points(f):
        for p in (1, -1):
            r = naive_r(f, y, d, 0, p, theta, math.inf)
            if r > best[0]:
                best = (r, p, theta)
    return best


def naive_best_interval(f, y, d):
    """Max r over every interval θ₁ < θ₂ (cut points, ±inf included) and both polarities."""
    cuts = naive_cut_points(f)
    best = (-math.inf, None, None, None)
    for a, b in itertools.combinations(range(len(cuts)), 2):
        for p in (1, -1):
            r = naive_r(f, y, d, 1, p, cuts[a], cuts[b])
            if r > best[0]:
                best = (r, p, cuts[a], cuts[b])
    return best


def naive_score(x, boost):
    """F(x) = Σ α_t h_t(x) with explicit loops."""
    x = np.asarray(x, dtype=np.float32)
    out = np.zeros(x.shape[0])
    for t in range(boost.n_weak):
        out += boost.alpha[t] * naive_stump(x[:, boost.feature[t]], boost.kind[t],
                                            boost.polarity[t], boost.theta1[t], boost.theta2[t])
    return out


def naive_histogram(scores):
    """z[k] = C_k ∏_{j<k} (1 − C_j), C_k = e^F/(e^−F + e^F), C_K = 1 (Eqs. 1.4, 1.5), loops."""
    scores = np.asarray(scores, dtype=np.float64)
    n, km1 = scores.shape
    z = np.zeros((n, km1 + 1))
    for i in range(n):
        c = [math.exp(s) / (math.exp(-s) + math.exp(s)) for s in scores[i]] + [1.0]
        for k in range(km1 + 1):
            prod = 1.0
            for j in range(k):
                prod *= 1.0 - c[j]
            z[i, k] = c[k] * prod
    return z
