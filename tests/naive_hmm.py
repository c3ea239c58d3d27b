"""Slow, obviously-correct references for topomap.hmm: the filter by path sums, KL by loops."""

import itertools
import math

import numpy as np


def naive_observation_likelihood(z, zbar, eps=1e-6):
    """exp(−KL(z ‖ z̄(l))) with plain loops; both histograms clipped to ≥ eps and renormalised."""

    def clip(p):
        p = [v / sum(p) for v in p]
        p = [max(v, eps) for v in p]
        s = sum(p)
        return [v / s for v in p]

    out = np.empty((len(z), len(zbar)))
    for i, zi in enumerate(z):
        a = clip(list(zi))
        for l, zl in enumerate(zbar):
            b = clip(list(zl))
            kl = sum(a[k] * math.log(a[k] / b[k]) for k in range(len(a)))
            out[i, l] = math.exp(-max(kl, 0.0))
    return out


def naive_filter_by_paths(lik, moved, move, stay):
    """Bel(l_t) by summing the joint probability of every label path l_0 … l_t.

    P(l_0 … l_t, z_0 … z_t) = (1/K) Π_s P(z_s | l_s) Π_{s≥1} P(l_s | l_{s−1}, u_{s−1}); the
    belief is its marginal over l_t, normalised. Exponential in t: only for tiny T.
    """
    T, K = lik.shape
    out = np.zeros((T, K))
    for t in range(T):
        for path in itertools.product(range(K), repeat=t + 1):
            p = 1.0 / K
            for s, l in enumerate(path):
                if s > 0:
                    A = move if moved[s] else stay
                    p *= A[path[s - 1]][l]
                p *= lik[s][l]
            out[t, path[-1]] += p
        out[t] /= out[t].sum()
    return out


def naive_log_forward(lik, moved, move, stay):
    """The forward recursion in log space with log-sum-exp, never normalising in between."""
    T, K = lik.shape
    la = np.empty((T, K))
    la[0] = np.log(lik[0]) - math.log(K)
    for t in range(1, T):
        A = move if moved[t] else stay
        for b in range(K):
            terms = [la[t - 1, a] + math.log(A[a][b]) for a in range(K)]
            m = max(terms)
            la[t, b] = math.log(lik[t, b]) + m + math.log(sum(math.exp(x - m) for x in terms))
    m = la.max(axis=1, keepdims=True)
    p = np.exp(la - m)
    return p / p.sum(axis=1, keepdims=True)


def naive_smooth_by_paths(lik, trans, end):
    """P(l_t | z_0 … z_end[t]) by summing the joint probability of every label path l_0 … l_end[t].

    ``trans[s]`` is the transition into pose s (``trans[0]`` unused), uniform P(l_0). Exponential
    in T: only for tiny T.
    """
    T, K = lik.shape
    out = np.zeros((T, K))
    for t in range(T):
        e = end[t]
        for path in itertools.product(range(K), repeat=e + 1):
            p = 1.0 / K
            for s, l in enumerate(path):
                if s > 0:
                    p *= trans[s][path[s - 1]][l]
                p *= lik[s][l]
            out[t, path[t]] += p
        out[t] /= out[t].sum()
    return out


def naive_chain(first, mats):
    """Row vector ``first`` times each matrix in turn, with plain loops."""
    v = list(first)
    for M in mats:
        K = len(v)
        v = [sum(v[a] * M[a][b] for a in range(K)) for b in range(K)]
    return np.array(v)


def naive_lag_ends(xy, lag_m):
    """end[t] = the last pose whose path distance from pose t is at most lag_m (plain loops)."""
    T = len(xy)
    out = []
    for t in range(T):
        e, walked = t, 0.0
        for u in range(t + 1, T):
            walked += math.hypot(xy[u][0] - xy[u - 1][0], xy[u][1] - xy[u - 1][1])
            if walked > lag_m + 1e-9:
                break
            e = u
        out.append(e)
    return np.array(out)
