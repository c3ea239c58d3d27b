"""Binary AdaBoost with threshold and interval stumps, and the decision list.

This is the classifier of the paper (Martínez Mozos et al., §1.2): Algorithm 1.1 with the two
weak-classifier kinds of Eqs. (1.1) and (1.2), chained into a decision list for K classes whose
output is the class histogram of Eqs. (1.4) and (1.5). ``../shared/DESIGN.md`` §4–§5 fixes the
details; the choices the paper leaves open are written down here.

Weak classifiers (both fitted optimally for the current weights, never by grid search):

* threshold stump, kind 0: ``h = +1 if p·f < p·θ₁ else −1`` (Eq. 1.1); ``theta2`` is unused and
  stored as ``+inf``.
* interval stump, kind 1: ``h = p if θ₁ < f < θ₂ else −p`` (Eq. 1.2).

Every feature is sorted once per training set. A cut is only ever placed between two *distinct*
consecutive feature values, at their midpoint, so equal values are never split. The threshold may
also be ``−inf`` (a constant classifier: AdaBoost's bias term). An interval may be unbounded on
either side (``θ₁ = −inf`` or ``θ₂ = +inf``), so it can degenerate into a threshold or, with both
sides unbounded, into a constant; it is never empty. When an interval is no better than the best
threshold of the same feature (within :data:`_KIND_TOL`), the threshold is kept, being simpler.

Feature values are compared in float32 — the precision they are trained in — against float64
thresholds; :meth:`BinaryBoost.score` converts its input to float32 for the same reason.

Ties: features are scanned in column order and the first best one wins; within a feature the
first best cut (in sorted order) wins. Both rules are invariant under negating the labels, so a
classifier trained on "a vs b" is exactly the negation of one trained on "b vs a" (the initial
weights ``1/(2l)``, ``1/(2m)`` are symmetric in the two classes too); the decision list uses this
and stores the reused classifier with negated ``alpha``.

Stopping: r_t is clipped to (−1 + 1e-10, 1 − 1e-10) so α_t stays finite. Boosting stops early
when the best weak classifier has r ≤ 1e-10 (nothing beats chance; that round adds nothing), or
right after a weak classifier reaches the clip (the data are perfectly separated; that stump is
kept). A classifier may therefore have fewer than ``n_rounds`` (even zero) stumps.

Serialisation: ``to_dict`` gives plain lists; ±inf thresholds become the strings ``"inf"`` and
``"-inf"`` so the dict is strict JSON (``allow_nan=False``); floats round-trip exactly.
"""

from __future__ import annotations

import itertools
import logging
import math
import sys
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np

from topomap._jit import njit, prange, run_chunks
from topomap.errors import ConfigError, LabelError, ModelError

__all__ = [
    "THRESHOLD",
    "INTERVAL",
    "WEAK_KINDS",
    "BinaryBoost",
    "DecisionList",
    "best_weak_classifiers",
    "confidences",
    "fit_adaboost",
    "fit_decision_list",
    "histogram_from_scores",
    "prior_offsets",
]

log = logging.getLogger(__name__)

THRESHOLD = 0
INTERVAL = 1
WEAK_KINDS = ("threshold", "interval")
ORDER_METHODS = ("exhaustive", "heuristic")
#: What rate picks the order: plain over the validation samples, or per cell (validation
#: samples reweighted to the class priors).
ORDER_RATES = ("samples", "cells")

#: r is clipped to (−1 + ε, 1 − ε) so that α stays finite (α ≤ ½ ln(2/ε) ≈ 11.9).
_R_CLIP_EPS = 1e-10
#: A best weak classifier with |r| at most this does not beat chance: boosting stops.
_CHANCE_TOL = 1e-10
#: An interval must beat the best threshold of its feature by more than this to be preferred.
_KIND_TOL = 1e-12
#: order="exhaustive" tries K! orders and K·2^(K−1) classifiers; beyond this use "heuristic".
_MAX_EXHAUSTIVE_CLASSES = 6


# --------------------------------------------------------------------------------------------
# kernels
# --------------------------------------------------------------------------------------------


@njit(parallel=True, cache=True)
def _masked_order(order, xt, mask, rank, out_order, out_vals):
    """Restrict a full sort order to the samples in ``mask`` (keeps sortedness, O(N·F)).

    order : (F, N) int32, order[j] sorts feature j of all N samples.
    xt : (F, N) float32 features.  mask : (N,) bool.  rank : (N,) int32 subset index of each sample.
    out_order : (F, n) int32 subset-local indices, sorted by feature.  out_vals : (F, n) float32.
    """
    n_feat, n_all = order.shape
    for j in prange(n_feat):
        k = 0
        for i in range(n_all):
            idx = order[j, i]
            if mask[idx]:
                out_order[j, k] = rank[idx]
                out_vals[j, k] = xt[j, idx]
                k += 1


@njit(parallel=True, cache=True)
def _stump_extremes(order, vals, w, out):
    """Pass 1 of stump fitting: the four extremes that give every feature's best r.

    order : (F, n) int32 sample indices sorting each feature; vals : (F, n) float32 the sorted
    values; w : (n,) float64 weighted labels D·y.  out : (F, 4) float64 receives
    [min P, max P, max (P_i − min_{k<i} P_k), max (max_{k<i} P_k − P_i)].

    P_i is the prefix sum of the sorted w up to the last sample i of a group of equal values
    (P_{−1} = 0); cuts exist only after such i, so equal values are never split. min P and
    max P run over P_{−1} and the interior cuts (i < n − 1). With S = Σ w:

    * threshold (Eq. 1.1), cut after i: r = 2P_i − S for p = +1, S − 2P_i for p = −1;
    * interval (Eq. 1.2), groups after cut k up to cut i: inside-sum I = P_i − P_k and
      r = 2I − S for p = +1, S − 2I for p = −1 — the maximum- and minimum-sum sub-arrays
      (Kadane) written with prefix sums.

    Branch-free: the only loop-carried latency is the prefix addition. The p = −1 quantities
    mirror the p = +1 ones operation by operation, so negating w gives exactly mirrored values.
    """
    n_feat, n = order.shape
    for j in prange(n_feat):
        o = order[j]
        v = vals[j]
        prefix = 0.0
        pmin = 0.0
        pmax = 0.0
        best_p = -np.inf
        best_n = -np.inf
        for i in range(n - 1):
            prefix += w[o[i]]
            cut = v[i + 1] != v[i]
            lo = prefix if cut else np.inf
            hi = prefix if cut else -np.inf
            best_p = max(best_p, hi - pmin)
            best_n = max(best_n, pmax - lo)
            pmin = min(pmin, lo)
            pmax = max(pmax, hi)
        prefix += w[o[n - 1]]
        best_p = max(best_p, prefix - pmin)
        best_n = max(best_n, pmax - prefix)
        out[j, 0] = pmin
        out[j, 1] = pmax
        out[j, 2] = best_p
        out[j, 3] = best_n


@njit(cache=True)
def _stump_params(order, vals, w, total, features, use_thr, use_int,
                  r_out, pol_out, th1_out, th2_out):
    """Pass 2: the best stumps' parameters for the listed features.

    Recomputes the prefix sums of :func:`_stump_extremes` with the same floating-point
    operations and takes the *first* position attaining each extreme (ties: first cut in
    sorted order; the interval starts right after the first position of the running
    extreme). Outputs are (len(features), 2): column 0 threshold, column 1 interval;
    r_out is r = Σ D y h ≥ 0, or −inf where the kind is disabled.
    """
    n = order.shape[1]
    for q in range(features.shape[0]):  # serial: boosting asks for one feature
        j = features[q]
        o = order[j]
        v = vals[j]
        prefix = 0.0
        pmin = 0.0
        pmin_pos = -1
        pmax = 0.0
        pmax_pos = -1
        best_p = -np.inf
        bs_p = 0
        be_p = 0
        best_n = -np.inf
        bs_n = 0
        be_n = 0
        for i in range(n):
            prefix += w[o[i]]
            if i + 1 < n and v[i + 1] == v[i]:
                continue
            c = prefix - pmin
            if c > best_p:
                best_p = c
                bs_p = pmin_pos + 1
                be_p = i
            c = pmax - prefix
            if c > best_n:
                best_n = c
                bs_n = pmax_pos + 1
                be_n = i
            if i + 1 < n:
                if prefix < pmin:
                    pmin = prefix
                    pmin_pos = i
                if prefix > pmax:
                    pmax = prefix
                    pmax_pos = i

        if use_thr:
            r_plus = 2.0 * pmax - total
            r_minus = total - 2.0 * pmin
            plus = r_plus > r_minus
            if r_plus == r_minus:
                plus = pmax_pos <= pmin_pos
            pos = pmax_pos if plus else pmin_pos
            r_out[q, 0] = r_plus if plus else r_minus
            pol_out[q, 0] = 1 if plus else -1
            if pos < 0:
                th1_out[q, 0] = -np.inf
            else:
                th1_out[q, 0] = 0.5 * (np.float64(v[pos]) + np.float64(v[pos + 1]))
            th2_out[q, 0] = np.inf
        else:
            r_out[q, 0] = -np.inf
            pol_out[q, 0] = 1
            th1_out[q, 0] = -np.inf
            th2_out[q, 0] = np.inf

        if use_int:
            r_plus = 2.0 * best_p - total
            r_minus = 2.0 * best_n + total
            plus = r_plus > r_minus
            if r_plus == r_minus:
                plus = bs_p < bs_n or (bs_p == bs_n and be_p <= be_n)
            if plus:
                r_out[q, 1] = r_plus
                pol_out[q, 1] = 1
                bs = bs_p
                be = be_p
            else:
                r_out[q, 1] = r_minus
                pol_out[q, 1] = -1
                bs = bs_n
                be = be_n
            if bs == 0:
                th1_out[q, 1] = -np.inf
            else:
                th1_out[q, 1] = 0.5 * (np.float64(v[bs - 1]) + np.float64(v[bs]))
            if be == n - 1:
                th2_out[q, 1] = np.inf
            else:
                th2_out[q, 1] = 0.5 * (np.float64(v[be]) + np.float64(v[be + 1]))
        else:
            r_out[q, 1] = -np.inf
            pol_out[q, 1] = 1
            th1_out[q, 1] = -np.inf
            th2_out[q, 1] = np.inf


def _best_r(extremes, total, use_thr, use_int):
    """(F, 2) best r per feature and kind from :func:`_stump_extremes` output (same ops)."""
    pmin, pmax, best_p, best_n = extremes.T
    r = np.full((extremes.shape[0], 2), -np.inf)
    if use_thr:
        r[:, 0] = np.maximum(2.0 * pmax - total, total - 2.0 * pmin)
    if use_int:
        r[:, 1] = np.maximum(2.0 * best_p - total, 2.0 * best_n + total)
    return r


_SCORE_BLOCK = 128  # samples per block: the block's used columns stay in L1 while all stumps run
_SCORE_CHUNK = 16  # blocks per kernel call handed to a thread (2048 samples)


def _score_slots(feature: np.ndarray, n_feat: int) -> tuple[np.ndarray, np.ndarray]:
    """``(slot, cols)`` of :func:`_score`: the features the stumps use, numbered in the order
    of their first stump (``slot``, (n_feat,) int64, -1 for unused), and the inverse (``cols``)."""
    used, first = np.unique(np.asarray(feature, dtype=np.int64), return_index=True)
    cols = np.ascontiguousarray(used[np.argsort(first, kind="stable")], dtype=np.int64)
    slot = np.full(int(n_feat), -1, dtype=np.int64)
    slot[cols] = np.arange(len(cols), dtype=np.int64)
    return slot, cols


@njit(nogil=True, cache=True)
def _score(x, feature, slot, cols, lo, hi, vote, out, xt, acc, b_lo, b_hi):
    """F(x) = Σ_t α_t h_t(x) for the rows of x (N, F) float32 in blocks ``b_lo .. b_hi - 1``
    (of ``_SCORE_BLOCK`` rows); out (N,) float64. Serial, without the GIL: the caller hands
    chunks of blocks to threads (``topomap._jit.run_chunks``).

    Every stump comes in interval form, h_t(x) = ±1 as lo_t < f < hi_t (see
    :meth:`BinaryBoost._interval_form`), vote_t = α_t·(its polarity). Samples are processed in
    blocks with the stumps in the outer loop, so the additions of different samples overlap;
    each sample still sums its votes in stump order t = 1…T. Each block's used feature
    columns are first copied out transposed, (n_used, block), so that every stump reads one
    contiguous row and its loop vectorises: ``slot[f]`` is the row of feature ``f`` in the
    transposed block (-1: unused), ``cols`` the inverse (:func:`_score_slots`); ``xt``
    ((n_used, _SCORE_BLOCK) float32) and ``acc`` ((_SCORE_BLOCK,) float64) are the chunk's
    scratch (allocated by the caller: an ``np.empty`` in a kernel is one more function for
    numba to compile).
    """
    n = x.shape[0]
    n_weak = feature.shape[0]
    n_used = cols.shape[0]
    for b in range(b_lo, b_hi):
        i0 = b * _SCORE_BLOCK
        nb = min(i0 + _SCORE_BLOCK, n) - i0
        for j in range(nb):
            for u in range(n_used):
                xt[u, j] = x[i0 + j, cols[u]]
        for j in range(nb):
            acc[j] = 0.0
        for t in range(n_weak):
            a = lo[t]
            c = hi[t]
            vt = vote[t]
            row = xt[slot[feature[t]]]
            for j in range(nb):
                f = np.float64(row[j])
                acc[j] += vt if (a < f) & (f < c) else -vt
        for j in range(nb):
            out[i0 + j] = acc[j]


@njit(cache=True)
def _apply_round(d, ys, col, kind, polarity, theta1, theta2, eps, w):
    """One weight update of Algorithm 1.1, in place on the private buffers d and w.

    d : (n,) float64 normalised weights D_t; ys : (n,) labels ±1; col : (n,) float32 the chosen
    feature.  Computes h_t (Eqs. 1.1, 1.2), r_t = Σ D_t y h_t, clips it to
    (−1 + eps, 1 − eps), α_t = ½ ln((1 + r)/(1 − r)); unless r was clipped (perfect
    separation: boosting stops) sets D_{t+1} ∝ D_t exp(−α_t y h_t), normalised, and
    w = D_{t+1}·y.  Returns (α_t, clipped).
    """
    n = d.shape[0]
    p = np.float64(polarity)
    # interval form (exact for finite f, see BinaryBoost._interval_form): branch-free loop
    if kind == 0:
        lo = -np.inf if p > 0 else theta1
        hi = theta1 if p > 0 else np.inf
        v = 1.0
    else:
        lo = theta1
        hi = theta2
        v = p
    yh = np.empty(n)
    r = 0.0
    for i in range(n):
        f = np.float64(col[i])
        h = v if (lo < f) & (f < hi) else -v
        yh[i] = ys[i] * h
        r += d[i] * yh[i]
    rc = min(max(r, -1.0 + eps), 1.0 - eps)
    alpha = 0.5 * np.log((1.0 + rc) / (1.0 - rc))
    if rc != r:
        return alpha, True
    # y·h is exactly ±1, so exp(−α y h) takes two values: bit-identical and 2 exp calls
    up = np.exp(alpha)
    down = np.exp(-alpha)
    total = 0.0
    for i in range(n):
        d[i] = d[i] * (down if yh[i] > 0.0 else up)
        total += d[i]
    for i in range(n):
        d[i] = d[i] / total
        w[i] = d[i] * ys[i]
    return alpha, False


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------


def _as_features(X, what="X"):
    X = np.asarray(X)
    if X.ndim != 2:
        raise ValueError(f"{what} must be a 2-D (N, F) feature matrix, found shape {X.shape}")
    if not (np.issubdtype(X.dtype, np.floating) or np.issubdtype(X.dtype, np.integer)):
        raise ValueError(f"{what} must be numeric, found dtype {X.dtype}")
    return np.ascontiguousarray(X, dtype=np.float32)


def _check_weak(weak):
    if isinstance(weak, str):
        weak = (weak,)
    weak = tuple(weak)
    if not weak or any(k not in WEAK_KINDS for k in weak):
        raise ConfigError(
            f"boosting.weak must be a non-empty list of {list(WEAK_KINDS)}, found {list(weak)}"
        )
    return weak


def _check_rounds(n_rounds):
    if isinstance(n_rounds, bool) or not isinstance(n_rounds, (int, np.integer)) or n_rounds < 1:
        raise ConfigError(f"boosting.n_rounds must be a positive integer, found {n_rounds!r}")
    return int(n_rounds)


def _sort_order(x32):
    """(F, N) int32: each feature's stable sort order (``np.argsort(X, axis=0)`` transposed)."""
    return np.ascontiguousarray(np.argsort(x32, axis=0, kind="stable").T.astype(np.int32))


def _rate(scores, y):
    """Fraction of samples with sign(F) = y (F > 0 counts as +1); None without samples."""
    if len(y) == 0:
        return None
    return float(np.mean(np.where(scores > 0.0, 1, -1) == y))


# --------------------------------------------------------------------------------------------
# binary AdaBoost
# --------------------------------------------------------------------------------------------


def _encode_float(v):
    v = float(v)
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return v


def _decode_floats(values, key):
    if all(type(v) is float or type(v) is int for v in values):  # plain numbers: the usual file
        arr = np.array(values, dtype=np.float64)
        if not np.isnan(arr).any():
            return arr
    out = []
    for v in values:
        if isinstance(v, str):
            if v not in ("inf", "-inf"):
                raise ModelError(f"boost.{key}: expected a number, 'inf' or '-inf', found {v!r}")
            out.append(float(v))
        elif isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ModelError(f"boost.{key}: expected a number, found {type(v).__name__} {v!r}")
        elif math.isnan(v):
            raise ModelError(f"boost.{key}: NaN is not allowed")
        else:
            out.append(float(v))
    return np.array(out, dtype=np.float64)


def _decode_ints(values, key, allowed=None):
    if all(type(v) is int for v in values) and (allowed is None or all(v in allowed for v in values)):
        return list(values)
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ModelError(f"boost.{key}: expected an integer, found {type(v).__name__} {v!r}")
        if allowed is not None and v not in allowed:
            raise ModelError(f"boost.{key}: expected one of {sorted(allowed)}, found {v}")
        out.append(v)
    return out


_BOOST_KEYS = ("feature", "kind", "polarity", "theta1", "theta2", "alpha")


@dataclass(frozen=True, eq=False)
class BinaryBoost:
    """A strong binary classifier F(x) = Σ_t α_t h_t(x) (Algorithm 1.1).

    Attributes
    ----------
    feature : (T,) ndarray of int32
        Column of the feature matrix each weak classifier looks at.
    kind : (T,) ndarray of int8
        0 threshold stump (Eq. 1.1), 1 interval stump (Eq. 1.2).
    polarity : (T,) ndarray of int8
        p ∈ {−1, +1}.
    theta1, theta2 : (T,) ndarray of float64
        Threshold θ (theta1; theta2 = +inf unused) or interval bounds θ₁ < θ₂; may be ±inf.
    alpha : (T,) ndarray of float64
        Vote weights α_t = ½ ln((1 + r_t)/(1 − r_t)); negative for a classifier reused by
        negation in a decision list.

    Arrays are made read-only. T = 0 is allowed (F ≡ 0).
    """

    feature: np.ndarray
    kind: np.ndarray
    polarity: np.ndarray
    theta1: np.ndarray
    theta2: np.ndarray
    alpha: np.ndarray

    def __post_init__(self):
        dtypes = dict(feature=np.int32, kind=np.int8, polarity=np.int8,
                      theta1=np.float64, theta2=np.float64, alpha=np.float64)
        n = None
        for name, dt in dtypes.items():
            a = np.array(getattr(self, name), dtype=dt, copy=True).reshape(-1)
            if np.asarray(getattr(self, name)).ndim != 1:
                raise ValueError(f"BinaryBoost.{name} must be 1-D")
            if n is None:
                n = a.shape[0]
            elif a.shape[0] != n:
                raise ValueError(f"BinaryBoost.{name} has {a.shape[0]} entries, expected {n}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if not (np.all(np.isin(self.kind, (THRESHOLD, INTERVAL)))
                and np.all(np.isin(self.polarity, (-1, 1))) and np.all(self.feature >= 0)):
            raise ValueError("BinaryBoost: kind must be 0/1, polarity ±1, feature >= 0")
        if np.isnan(self.theta1).any() or np.isnan(self.theta2).any():
            raise ValueError("BinaryBoost: thresholds must not be NaN")
        if not np.all(np.isfinite(self.alpha)):
            raise ValueError("BinaryBoost: alpha must be finite")

    @property
    def n_weak(self) -> int:
        """T, the number of weak classifiers."""
        return int(self.feature.shape[0])

    def negated(self) -> "BinaryBoost":
        """The classifier with score −F(x) exactly (same stumps, negated α)."""
        return BinaryBoost(self.feature, self.kind, self.polarity, self.theta1, self.theta2,
                           -self.alpha)

    def score(self, X) -> np.ndarray:
        """Strong score F(x) = Σ_t α_t h_t(x) (Algorithm 1.1, output before the sign).

        Parameters
        ----------
        X : (N, F) array_like of float
            Feature matrix; converted to float32 (the training precision).

        Returns
        -------
        (N,) ndarray of float64
        """
        x = _as_features(X)
        if self.n_weak and int(self.feature.max()) >= x.shape[1]:
            raise ModelError(
                f"classifier uses feature column {int(self.feature.max())} but the feature "
                f"matrix has only {x.shape[1]} columns"
            )
        if not np.all(np.isfinite(x)):
            raise ValueError("X contains NaN or infinite feature values")
        lo, hi, vote = self._interval_form()
        out = np.empty(x.shape[0], dtype=np.float64)
        n_blocks = (x.shape[0] + _SCORE_BLOCK - 1) // _SCORE_BLOCK
        feature = self.feature
        slot, cols = _score_slots(feature, x.shape[1])
        run_chunks(lambda b0, b1: _score(x, feature, slot, cols, lo, hi, vote, out,
                                         np.empty((len(cols), _SCORE_BLOCK), np.float32), np.empty(_SCORE_BLOCK),
                                         b0, b1), n_blocks, _SCORE_CHUNK)
        return out

    def _interval_form(self):
        """(lo, hi, vote) with h_t = +1·sign(vote) iff lo < f < hi, for finite f.

        A threshold stump with p = +1 (h = +1 iff f < θ) is the interval (−inf, θ); with
        p = −1 (h = +1 iff −f < −θ iff f > θ) it is (θ, +inf); both vote +α. An interval stump
        keeps its bounds and votes α·p. Exact for finite features (α·p is an exact product).
        """
        thr = self.kind == THRESHOLD
        pos = self.polarity > 0
        lo = np.where(thr & pos, -np.inf, self.theta1)
        hi = np.where(thr, np.where(pos, self.theta1, np.inf), self.theta2)
        vote = np.where(thr, self.alpha, self.alpha * self.polarity)
        return (np.ascontiguousarray(lo, dtype=np.float64),
                np.ascontiguousarray(hi, dtype=np.float64),
                np.ascontiguousarray(vote, dtype=np.float64))

    def to_dict(self) -> dict:
        """Plain JSON-able dict of lists; ±inf are encoded as the strings "inf" and "-inf"."""
        return {
            "feature": [int(v) for v in self.feature],
            "kind": [int(v) for v in self.kind],
            "polarity": [int(v) for v in self.polarity],
            "theta1": [_encode_float(v) for v in self.theta1],
            "theta2": [_encode_float(v) for v in self.theta2],
            "alpha": [float(v) for v in self.alpha],
        }

    @classmethod
    def from_dict(cls, d) -> "BinaryBoost":
        """Inverse of :meth:`to_dict`; validates everything and raises ModelError on problems."""
        if not isinstance(d, Mapping):
            raise ModelError(f"boost: expected a mapping, found {type(d).__name__}")
        missing = [k for k in _BOOST_KEYS if k not in d]
        if missing:
            raise ModelError(f"boost: missing keys {missing}")
        extra = sorted(set(d) - set(_BOOST_KEYS))
        if extra:
            raise ModelError(f"boost: unknown keys {extra}")
        for k in _BOOST_KEYS:
            if not isinstance(d[k], (list, tuple)):
                raise ModelError(f"boost.{k}: expected a list, found {type(d[k]).__name__}")
        lengths = {k: len(d[k]) for k in _BOOST_KEYS}
        if len(set(lengths.values())) != 1:
            raise ModelError(f"boost: lists must have equal lengths, found {lengths}")
        feature = _decode_ints(d["feature"], "feature")
        int32_max = int(np.iinfo(np.int32).max)
        if any(f < 0 or f > int32_max for f in feature):
            raise ModelError("boost.feature: column indices must be non-negative int32")
        kind = _decode_ints(d["kind"], "kind", {THRESHOLD, INTERVAL})
        polarity = _decode_ints(d["polarity"], "polarity", {-1, 1})
        theta1 = _decode_floats(d["theta1"], "theta1")
        theta2 = _decode_floats(d["theta2"], "theta2")
        alpha = _decode_floats(d["alpha"], "alpha")
        if not np.all(np.isfinite(alpha)):
            raise ModelError("boost.alpha: values must be finite")
        # Training clips r_t to 1 - eps, so |alpha| <= ½ ln(2/eps) ≈ 11.9; allow twice that.
        # Larger weights are an edited file and would overflow the scores.
        limit = math.log(2.0 / _R_CLIP_EPS)
        if np.any(np.abs(alpha) > limit):
            raise ModelError(f"boost.alpha: |alpha| must be at most {limit:.3g}, found "
                             f"{float(np.max(np.abs(alpha))):.3g}")
        kind_a = np.array(kind, dtype=np.int8)
        bad = np.flatnonzero((kind_a == INTERVAL) & ~(theta1 < theta2))
        if bad.size:
            raise ModelError(f"boost: interval stump {int(bad[0])} has theta1 >= theta2")
        try:
            return cls(np.array(feature, dtype=np.int32), kind_a,
                       np.array(polarity, dtype=np.int8), theta1, theta2, alpha)
        except ValueError as exc:
            raise ModelError(f"boost: {exc}") from None


def best_weak_classifiers(X, y, weights, *, weak=WEAK_KINDS, order=None):
    """Optimal threshold and interval stump of every feature under weights D.

    Parameters
    ----------
    X : (N, F) array_like of float
    y : (N,) array_like of {+1, −1}
    weights : (N,) array_like of float, non-negative (D; need not be normalised)
    weak : sequence of {"threshold", "interval"}
    order : (N, F) array_like of int, optional
        ``np.argsort(X, axis=0, kind="stable")`` if already computed.

    Returns
    -------
    dict with (F, 2) arrays ``r`` (Σ D y h, column 0 threshold, 1 interval, −inf if disabled),
    ``polarity`` (int8), ``theta1``, ``theta2`` (float64).
    """
    weak = _check_weak(weak)
    x = _as_features(X)
    y = np.asarray(y, dtype=np.float64)
    d = np.asarray(weights, dtype=np.float64)
    if y.shape != (x.shape[0],) or d.shape != (x.shape[0],):
        raise ValueError("y and weights must have shape (N,) matching X")
    order_t = _sort_order(x) if order is None else np.ascontiguousarray(
        np.asarray(order).T, dtype=np.int32)
    vals = np.take_along_axis(np.ascontiguousarray(x.T), order_t, axis=1)
    w = d * y
    n_feat = x.shape[1]
    r = np.empty((n_feat, 2))
    pol = np.empty((n_feat, 2), dtype=np.int8)
    th1 = np.empty((n_feat, 2))
    th2 = np.empty((n_feat, 2))
    _stump_params(order_t, vals, w, float(w.sum()), np.arange(n_feat), "threshold" in weak,
                  "interval" in weak, r, pol, th1, th2)
    return {"r": r, "polarity": pol, "theta1": th1, "theta2": th2}


def _boost(xt, order_t, mask, y, *, n_rounds, weak, progress=None, label="", sample_weight=None) -> BinaryBoost:
    """Algorithm 1.1 on the samples in ``mask``.

    xt : (F, N) float32, order_t : (F, N) int32 full sort order, mask : (N,) bool,
    y : (N,) labels, ±1 on the masked samples; ``sample_weight`` (N,) > 0: the initial
    weights (normalised), instead of half the weight on each class.
    """
    n_feat = xt.shape[0]
    mask = np.asarray(mask, dtype=np.bool_)
    n = int(mask.sum())
    rank = (np.cumsum(mask) - 1).astype(np.int32)
    sub_order = np.empty((n_feat, n), dtype=np.int32)
    sub_vals = np.empty((n_feat, n), dtype=np.float32)
    _masked_order(order_t, xt, mask, rank, sub_order, sub_vals)
    sub_x = np.ascontiguousarray(xt[:, mask])
    ys = np.asarray(y, dtype=np.float64)[mask]
    n_pos = int(np.count_nonzero(ys > 0))
    n_neg = n - n_pos
    if n_pos == 0 or n_neg == 0:
        raise ValueError(
            f"AdaBoost needs positive and negative examples, found {n_pos} and {n_neg}")

    if sample_weight is None:
        d = np.where(ys > 0, 1.0 / (2 * n_pos), 1.0 / (2 * n_neg))
    else:
        d = np.asarray(sample_weight, dtype=np.float64)[mask]
    use_thr = "threshold" in weak
    use_int = "interval" in weak
    extremes = np.empty((n_feat, 4))
    r1 = np.empty((1, 2))
    pol = np.empty((1, 2), dtype=np.int8)
    th1 = np.empty((1, 2))
    th2 = np.empty((1, 2))
    stumps = []
    d = d / d.sum()
    w = d * ys
    for t in range(n_rounds):
        total = float(w.sum())
        _stump_extremes(sub_order, sub_vals, w, extremes)
        r = _best_r(extremes, total, use_thr, use_int)
        take_int = r[:, 1] > r[:, 0] + _KIND_TOL
        r_feat = np.where(take_int, r[:, 1], r[:, 0])
        j = int(np.argmax(r_feat))
        if not r_feat[j] > _CHANCE_TOL:
            log.debug("%s: stopping after %d rounds, no weak classifier beats chance", label, t)
            break
        k = INTERVAL if take_int[j] else THRESHOLD
        _stump_params(sub_order, sub_vals, w, total, np.array([j]), use_thr, use_int,
                      r1, pol, th1, th2)
        p, a1, a2 = int(pol[0, k]), float(th1[0, k]), float(th2[0, k])
        alpha, separated = _apply_round(d, ys, sub_x[j], k, p, a1, a2, _R_CLIP_EPS, w)
        stumps.append((j, k, p, a1, a2, alpha))
        if separated:
            log.debug("%s: perfectly separated after %d rounds", label, t + 1)
            break
        if progress is not None and (t + 1) % 50 == 0:
            progress(f"{label}: round {t + 1}/{n_rounds}")
    if stumps:
        cols = list(zip(*stumps))
    else:
        cols = [[]] * 6
    return BinaryBoost(
        feature=np.array(cols[0], dtype=np.int32), kind=np.array(cols[1], dtype=np.int8),
        polarity=np.array(cols[2], dtype=np.int8), theta1=np.array(cols[3], dtype=np.float64),
        theta2=np.array(cols[4], dtype=np.float64), alpha=np.array(cols[5], dtype=np.float64),
    )


def fit_adaboost(X, y, *, n_rounds=200, weak=WEAK_KINDS, order=None, sample_mask=None, sample_weight=None,
                 progress: Callable[[str], None] | None = None) -> BinaryBoost:
    """Train a binary strong classifier by AdaBoost (paper Algorithm 1.1).

    Parameters
    ----------
    X : (N, F) array_like of float
        Feature matrix (converted to float32).
    y : (N,) array_like of {+1, −1}
        Labels; only the entries selected by ``sample_mask`` are used.
    n_rounds : int
        T, the maximum number of weak classifiers. Boosting stops earlier when no weak
        classifier beats chance, or after a weak classifier separates the data perfectly
        (r reaches the clip 1 − 1e-10; that stump is kept).
    weak : sequence of {"threshold", "interval"}
        Weak-classifier kinds, Eqs. (1.1) and (1.2).
    order : (N, F) array_like of int, optional
        ``np.argsort(X, axis=0, kind="stable")`` of the *full* X, to share one sort among
        several fits; a subset's order is derived from it by masking.
    sample_mask : (N,) array_like of bool, optional
        Train on these samples only.
    sample_weight : (N,) array_like of float > 0, optional
        Initial sample weights D_1 (normalised to sum 1); by default half the weight on each
        class, uniform within a class (Algorithm 1.1).
    progress : callable(str), optional
        Called with a short message every 50 rounds.

    Returns
    -------
    BinaryBoost
    """
    n_rounds = _check_rounds(n_rounds)
    weak = _check_weak(weak)
    x = _as_features(X)
    if not np.all(np.isfinite(x)):
        raise ValueError("X contains NaN or infinite feature values")
    n_samples = x.shape[0]
    y = np.asarray(y)
    if y.shape != (n_samples,):
        raise ValueError(f"y must have shape ({n_samples},), found {y.shape}")
    mask = np.ones(n_samples, dtype=bool) if sample_mask is None else np.asarray(sample_mask)
    if mask.shape != (n_samples,) or mask.dtype != np.bool_:
        raise ValueError(f"sample_mask must be a ({n_samples},) bool array")
    if not np.all(np.isin(y[mask], (-1, 1))):
        raise ValueError("y must contain only +1 and -1")
    if sample_weight is not None:
        sample_weight = np.asarray(sample_weight, dtype=np.float64)
        if sample_weight.shape != (n_samples,) or not np.all(np.isfinite(sample_weight)) \
                or np.any(sample_weight[mask] <= 0):
            raise ValueError(f"sample_weight must be ({n_samples},) finite and > 0")
    if order is None:
        order_t = _sort_order(x)
    else:
        order = np.asarray(order)
        if order.shape != x.shape or not np.issubdtype(order.dtype, np.integer):
            raise ValueError(f"order must be an integer array of shape {x.shape}")
        order_t = np.ascontiguousarray(order.T, dtype=np.int32)
    return _boost(np.ascontiguousarray(x.T), order_t, mask, y, n_rounds=n_rounds, weak=weak,
                  progress=progress, label="adaboost", sample_weight=sample_weight)


# --------------------------------------------------------------------------------------------
# decision list
# --------------------------------------------------------------------------------------------


# The largest v with a finite e^v (e^v of the next double up overflows). Compiled, e^v beyond it
# is inf and 1 / (1 + inf) is 0; Python's math.exp raises instead (numba switched off), so the
# kernel writes that 0 itself: the same value either way.
_EXP_MAX = math.log(sys.float_info.max)


@njit(cache=True)
def _expit(x, out):  # pragma: no cover - compiled
    for i in range(x.shape[0]):
        v = -x[i]
        out[i] = 0.0 if v > _EXP_MAX else 1.0 / (1.0 + math.exp(v))


def expit(x) -> np.ndarray:
    """1 / (1 + e^−x), float64, any shape: scipy.special.expit's formula with the same libm exp,
    bit for bit equal to it (tested), without importing scipy.special at every start (~0.12 s)."""
    x = np.asarray(x, dtype=np.float64)
    flat = np.ascontiguousarray(x).reshape(-1)
    out = np.empty_like(flat)
    _expit(flat, out)
    return out.reshape(x.shape)


def confidences(scores) -> np.ndarray:
    """C = e^F / (e^−F + e^F) = 1 / (1 + e^−2F) (Eq. 1.4), computed without overflow."""
    return expit(2.0 * np.asarray(scores, dtype=np.float64))


def histogram_from_scores(scores) -> np.ndarray:
    """Class histogram z (Eq. 1.5) from the K − 1 strong scores of a decision list.

    Parameters
    ----------
    scores : (N, K − 1) array_like of float
        F_k(x) of the list's binary classifiers, in decision order.

    Returns
    -------
    (N, K) ndarray of float64
        z[k] = C_k ∏_{j<k} (1 − C_j), with C_K = 1; rows sum to 1.
    """
    f = np.asarray(scores, dtype=np.float64)
    n, km1 = f.shape
    z = np.empty((n, km1 + 1))
    rest = np.ones(n)  # ∏_{j<k} (1 − C_j)
    for k in range(km1):
        z[:, k] = rest * expit(2.0 * f[:, k])
        rest = rest * expit(-2.0 * f[:, k])  # 1 − C_k without cancellation
    z[:, km1] = rest
    return z


@dataclass(frozen=True, eq=False)
class DecisionList:
    """K-class classifier: a list of K − 1 binary AdaBoost classifiers (paper Fig. 1.2).

    Attributes
    ----------
    classes : tuple of str
        Class names in decision order; ``boosts[k]`` says "classes[k]" against
        ``classes[k+1:]``; the last class takes what is left.
    boosts : tuple of BinaryBoost
        K − 1 classifiers.
    canonical_classes : tuple of str, optional
        The caller's class order (a permutation of ``classes``); the default column order of
        :meth:`histogram` and the index space of :meth:`predict`. Defaults to ``classes``.
    offsets : tuple of float, optional
        K − 1 constants b_k added to the strong scores, F_k(x) + b_k, in decision order
        (the prior correction of :func:`prior_offsets`); default all 0, i.e. Eq. (1.4) as is.
    """

    classes: tuple
    boosts: tuple
    canonical_classes: tuple | None = None
    offsets: tuple | None = None

    def __post_init__(self):
        classes = tuple(str(c) for c in self.classes)
        boosts = tuple(self.boosts)
        canonical = classes if self.canonical_classes is None else tuple(
            str(c) for c in self.canonical_classes)
        if len(classes) < 1 or len(set(classes)) != len(classes):
            raise ValueError(f"DecisionList.classes must be distinct names, found {classes}")
        if len(boosts) != len(classes) - 1:
            raise ValueError(f"DecisionList needs {len(classes) - 1} classifiers for "
                             f"{len(classes)} classes, found {len(boosts)}")
        if not all(isinstance(b, BinaryBoost) for b in boosts):
            raise ValueError("DecisionList.boosts must be BinaryBoost instances")
        if sorted(canonical) != sorted(classes):
            raise ValueError(f"DecisionList.canonical_classes {canonical} is not a permutation "
                             f"of classes {classes}")
        object.__setattr__(self, "classes", classes)
        object.__setattr__(self, "boosts", boosts)
        offsets = (0.0,) * len(boosts) if self.offsets is None else tuple(
            float(b) for b in self.offsets)
        if len(offsets) != len(boosts) or not all(math.isfinite(b) for b in offsets):
            raise ValueError(f"DecisionList.offsets must be {len(boosts)} finite numbers, "
                             f"found {offsets}")
        object.__setattr__(self, "canonical_classes", canonical)
        object.__setattr__(self, "offsets", offsets)

    def _columns(self, classes):
        target = self.canonical_classes if classes is None else tuple(classes)
        if len(target) != len(self.classes) or sorted(target) != sorted(self.classes):
            raise ModelError(f"model classes {list(self.classes)} do not match the requested "
                             f"classes {list(target)}")
        return [self.classes.index(c) for c in target]

    def scores(self, X) -> np.ndarray:
        """(N, K − 1) float64: F_k(x) + b_k of each binary classifier, in decision order."""
        x = _as_features(X)
        out = np.empty((x.shape[0], len(self.boosts)))
        for k, b in enumerate(self.boosts):
            out[:, k] = b.score(x) + self.offsets[k]
        return out

    def histogram(self, X, classes=None) -> np.ndarray:
        """Class histogram z of every sample (Eqs. 1.4, 1.5).

        Parameters
        ----------
        X : (N, F) array_like of float
        classes : sequence of str, optional
            Column order of the result (a permutation of the model's classes); default
            ``canonical_classes``.

        Returns
        -------
        (N, K) ndarray of float64, rows sum to 1.
        """
        return histogram_from_scores(self.scores(X))[:, self._columns(classes)]

    def predict(self, X, classes=None) -> np.ndarray:
        """(N,) int64: argmax of :meth:`histogram` — indices into ``classes`` (default canonical)."""
        return np.argmax(self.histogram(X, classes), axis=1)

    def to_dict(self) -> dict:
        """Plain JSON-able dict (see :meth:`BinaryBoost.to_dict`)."""
        return {
            "classes": list(self.classes),
            "canonical_classes": list(self.canonical_classes),
            "offsets": list(self.offsets),
            "boosts": [b.to_dict() for b in self.boosts],
        }

    @classmethod
    def from_dict(cls, d) -> "DecisionList":
        """Inverse of :meth:`to_dict`; raises ModelError on any problem."""
        if not isinstance(d, Mapping):
            raise ModelError(f"decision list: expected a mapping, found {type(d).__name__}")
        for key in ("classes", "boosts"):
            if key not in d:
                raise ModelError(f"decision list: missing key {key!r}")
        extra = sorted(set(d) - {"classes", "boosts", "canonical_classes", "offsets"})
        if extra:
            raise ModelError(f"decision list: unknown keys {extra}")
        classes = d["classes"]
        canonical = d.get("canonical_classes", classes)
        for key, v in (("classes", classes), ("canonical_classes", canonical)):
            if not isinstance(v, (list, tuple)) or not all(isinstance(c, str) for c in v):
                raise ModelError(f"decision list: {key} must be a list of strings")
        if len(classes) < 1 or len(set(classes)) != len(classes):
            raise ModelError(f"decision list: classes must be distinct names, found {classes}")
        if sorted(canonical) != sorted(classes):
            raise ModelError(f"decision list: canonical_classes {canonical} is not a "
                             f"permutation of classes {classes}")
        boosts = d["boosts"]
        if not isinstance(boosts, (list, tuple)):
            raise ModelError("decision list: boosts must be a list")
        if len(boosts) != len(classes) - 1:
            raise ModelError(f"decision list: {len(classes)} classes need {len(classes) - 1} "
                             f"classifiers, found {len(boosts)}")
        offsets = d.get("offsets", [0.0] * len(boosts))
        if not isinstance(offsets, (list, tuple)) or len(offsets) != len(boosts) or not all(
                isinstance(b, (int, float)) and not isinstance(b, bool) and math.isfinite(b)
                for b in offsets):
            raise ModelError(f"decision list: offsets must be a list of {len(boosts)} finite "
                             f"numbers")
        return cls(tuple(classes), tuple(BinaryBoost.from_dict(b) for b in boosts),
                   tuple(canonical), tuple(float(b) for b in offsets))


def _stratified_validation(labels, n_classes, fraction, rng):
    """(N,) bool: a stratified validation mask; every class keeps ≥ 1 training sample."""
    is_val = np.zeros(labels.shape[0], dtype=bool)
    for c in range(n_classes):
        idx = np.flatnonzero(labels == c)
        n_val = min(int(round(fraction * idx.size)), idx.size - 1)
        if n_val > 0:
            is_val[rng.permutation(idx)[:n_val]] = True
    return is_val


def prior_offsets(perm, priors) -> np.ndarray:
    """Prior correction b_k = ½ ln(p(c_k) / Σ_{j>k} p(c_j)) of a decision list's scores.

    Algorithm 1.1 starts from weights 1/(2l), 1/(2m): both classes of a binary classifier
    weigh the same, so F_k estimates half the log-likelihood ratio of "c_k" against "later
    classes" as if both were equally likely, whatever the sample counts were. Adding
    ½ ln of their prior odds makes C_k = 1/(1 + e^{−2(F_k + b_k)}) (Eq. 1.4) the posterior
    under the class priors p(l), so the argmax of z (Eq. 1.5) aims at the per-cell rate.

    Parameters
    ----------
    perm : sequence of int, length K
        Decision order, as indices into ``priors``.
    priors : (K,) array_like of float
        Class priors p(l), > 0 (need not sum to 1).

    Returns
    -------
    (K − 1,) ndarray of float64
    """
    p = np.asarray(priors, dtype=np.float64)[list(perm)]
    tail = np.cumsum(p[::-1])[::-1]  # tail[k] = Σ_{j≥k} p_j
    return 0.5 * np.log(p[:-1] / tail[1:])


def _check_priors(class_priors, n_classes):
    p = np.asarray(class_priors, dtype=np.float64)
    if p.shape != (n_classes,) or not np.all(np.isfinite(p)) or not np.all(p > 0):
        raise ValueError(f"class_priors must be {n_classes} positive finite numbers, found "
                         f"{class_priors!r}")
    return p / p.sum()


def fit_decision_list(X, labels, classes, *, n_rounds=200, order="exhaustive",
                      validation_fraction=0.2, seed=0, weak=WEAK_KINDS, refit=True,
                      class_priors=None, order_rate="samples", prior_correction=False,
                      progress: Callable[[str], None] | None = None):
    """Train the K-class decision list of binary AdaBoost classifiers (DESIGN §5).

    The samples are split, stratified by class, into a training and a validation part. Every
    candidate classifier "c against the set R" is trained once on the training part (cached per
    (c, R); "a vs b" is reused for "b vs a" by negation, which is exact). The order is chosen
    on the validation part by the rate of :meth:`DecisionList.predict` (argmax of z):

    * ``"exhaustive"``: all K! orders (K ≤ 6); the best rate wins, ties go to the first order
      in lexicographic order of canonical class indices.
    * ``"heuristic"``: the paper's heuristic — classes sorted by decreasing validation rate of
      their one-vs-rest classifier.

    With ``order_rate="cells"`` the validation rate is a per-cell rate: every validation
    sample of class l weighs p(l) / (share of class l among the validation samples), so the
    order is chosen for maps whose classes occur as often as ``class_priors`` says, not for
    the (e.g. class-balanced) sample mix. With ``prior_correction`` every score gets the
    offset of :func:`prior_offsets` (the orders are compared with it too) and the model keeps
    the offsets. Both need ``class_priors``.

    With ``refit`` (default) the chosen order's K − 1 classifiers are then retrained on all
    samples (training + validation); the reported validation rates belong to the classifiers
    trained on the training part. With ``validation_fraction = 0`` orders are compared on the
    training data.

    Parameters
    ----------
    X : (N, F) array_like of float
    labels : (N,) array_like of int
        Indices into ``classes``.
    classes : sequence of str
        Canonical class names (K ≥ 2).
    n_rounds : int
        T per binary classifier.
    order : {"exhaustive", "heuristic"}
    validation_fraction : float in [0, 1)
    seed : int
        Seed of the validation split.
    weak : sequence of {"threshold", "interval"}
    refit : bool
        Retrain the chosen classifiers on all samples.
    class_priors : (K,) array_like of float, optional
        p(l) in canonical class order, e.g. the labelled maps' class frequencies.
    order_rate : {"samples", "cells"}
        The validation rate that chooses the order (see above).
    prior_correction : bool
        Add :func:`prior_offsets` to the scores.
    progress : callable(str), optional

    Returns
    -------
    model : DecisionList
        ``canonical_classes`` is ``classes``.
    report : dict
        ``chosen_order``, ``validation_rate`` (of the chosen order), ``orders`` (every order
        tried with its rate), ``binary`` (every trained classifier: positive, negatives,
        training_rate, validation_rate, n_weak, reused_by_negation), ``final`` (the model's
        classifiers with their rate on all samples), ``offsets``, counts and settings.
    """
    n_rounds = _check_rounds(n_rounds)
    weak = _check_weak(weak)
    if order not in ORDER_METHODS:
        raise ConfigError(f"boosting.order must be one of {list(ORDER_METHODS)}, found {order!r}")
    if order_rate not in ORDER_RATES:
        raise ConfigError(f"boosting.order_rate must be one of {list(ORDER_RATES)}, found "
                          f"{order_rate!r}")
    if not (isinstance(validation_fraction, (int, float)) and 0.0 <= validation_fraction < 1.0):
        raise ConfigError(f"boosting.validation_fraction must be in [0, 1), found "
                          f"{validation_fraction!r}")
    classes = tuple(classes)
    n_classes = len(classes)
    if n_classes < 2 or len(set(classes)) != n_classes:
        raise LabelError(f"training needs at least two distinct classes, found {list(classes)}")
    if order == "exhaustive" and n_classes > _MAX_EXHAUSTIVE_CLASSES:
        raise ConfigError(f"boosting.order: 'exhaustive' supports at most "
                          f"{_MAX_EXHAUSTIVE_CLASSES} classes, found {n_classes}; use 'heuristic'")
    x = _as_features(X)
    if not np.all(np.isfinite(x)):
        raise ValueError("X contains NaN or infinite feature values")
    labels = np.asarray(labels)
    if labels.shape != (x.shape[0],) or not np.issubdtype(labels.dtype, np.integer):
        raise ValueError(f"labels must be an integer array of shape ({x.shape[0]},)")
    if labels.size and (labels.min() < 0 or labels.max() >= n_classes):
        raise ValueError(f"labels must be indices in [0, {n_classes})")
    counts = np.bincount(labels, minlength=n_classes)
    empty = [classes[c] for c in range(n_classes) if counts[c] == 0]
    if empty:
        raise LabelError(f"training data: no samples of class(es) {empty}")

    if class_priors is None:
        if order_rate == "cells" or prior_correction:
            raise ValueError("order_rate='cells' and prior_correction need class_priors")
        priors = None
    else:
        priors = _check_priors(class_priors, n_classes)

    say = progress if progress is not None else (lambda msg: None)
    rng = np.random.default_rng(seed)
    is_val = _stratified_validation(labels, n_classes, float(validation_fraction), rng)
    train = ~is_val
    n_val = int(is_val.sum())
    eval_mask = is_val if n_val > 0 else train
    xt = np.ascontiguousarray(x.T)
    say(f"sorting {x.shape[1]} features of {x.shape[0]} samples")
    order_t = _sort_order(x)
    x_eval = x[eval_mask]
    lab_eval = labels[eval_mask]
    x_train = x[train]
    lab_train = labels[train]
    if order_rate == "cells":
        share = np.bincount(lab_eval, minlength=n_classes) / max(lab_eval.size, 1)
        class_w = np.divide(priors, share, out=np.zeros(n_classes), where=share > 0)
        eval_w = class_w[lab_eval]
    else:
        eval_w = np.ones(lab_eval.size)

    def offsets_of(perm):
        return prior_offsets(perm, priors) if prior_correction else np.zeros(n_classes - 1)

    cache = {}     # (pos, frozenset(rest)) -> BinaryBoost trained on the training part
    eval_f = {}    # same key -> F on the evaluation samples
    binary = []

    def name_set(rest):
        return [classes[c] for c in sorted(rest)]

    def get(pos, rest):
        key = (pos, frozenset(rest))
        if key in cache:
            return key
        mirror = (next(iter(rest)), frozenset((pos,))) if len(rest) == 1 else None
        reused = mirror is not None and mirror in cache
        if reused:
            boost = cache[mirror].negated()
            eval_f[key] = -eval_f[mirror]
        else:
            say(f"boosting {classes[pos]} vs {'+'.join(name_set(rest))}")
            members = np.isin(labels, [pos, *rest])
            y = np.where(labels == pos, 1, -1)
            boost = _boost(xt, order_t, train & members, y, n_rounds=n_rounds, weak=weak,
                           progress=progress,
                           label=f"{classes[pos]} vs {'+'.join(name_set(rest))}")
            eval_f[key] = boost.score(x_eval)
        cache[key] = boost
        tr_members = np.isin(lab_train, [pos, *rest])
        ev_members = np.isin(lab_eval, [pos, *rest])
        if reused:
            mirror_entry = next(b for b in binary if b["key"] == mirror)
            train_rate = mirror_entry["training_rate"]
        else:
            train_rate = _rate(boost.score(x_train[tr_members]),
                               np.where(lab_train[tr_members] == pos, 1, -1))
        binary.append({
            "key": key,
            "positive": classes[pos],
            "negatives": name_set(rest),
            "training_rate": train_rate,
            "validation_rate": _rate(eval_f[key][ev_members],
                                     np.where(lab_eval[ev_members] == pos, 1, -1)),
            "n_weak": boost.n_weak,
            "reused_by_negation": reused,
        })
        return key

    def perm_rate(perm):
        keys = [get(perm[k], perm[k + 1:]) for k in range(n_classes - 1)]
        f = np.stack([eval_f[k] for k in keys], axis=1) + offsets_of(perm)
        pred = np.asarray(perm)[np.argmax(histogram_from_scores(f), axis=1)]
        return float(np.sum(eval_w * (pred == lab_eval)) / np.sum(eval_w))

    tried = []
    if order == "exhaustive":
        for perm in itertools.permutations(range(n_classes)):
            tried.append((perm, perm_rate(perm)))
        best_perm, best_rate = max(tried, key=lambda pr: pr[1])  # first best on ties
    else:
        everyone = set(range(n_classes))
        ovr = []
        for c in range(n_classes):
            key = get(c, everyone - {c})
            entry = next(b for b in binary if b["key"] == key)
            ovr.append(entry["validation_rate"])
        best_perm = tuple(sorted(range(n_classes), key=lambda c: (-ovr[c], c)))
        best_rate = perm_rate(best_perm)
        tried.append((best_perm, best_rate))

    keys = [get(best_perm[k], best_perm[k + 1:]) for k in range(n_classes - 1)]
    final = []
    if refit and n_val > 0:
        boosts = []
        for k in range(n_classes - 1):
            pos, rest = best_perm[k], best_perm[k + 1:]
            say(f"refitting {classes[pos]} vs {'+'.join(name_set(rest))} on all samples")
            members = np.isin(labels, [pos, *rest])
            y = np.where(labels == pos, 1, -1)
            boosts.append(_boost(xt, order_t, members, y, n_rounds=n_rounds, weak=weak,
                                 progress=progress,
                                 label=f"{classes[pos]} vs {'+'.join(name_set(rest))}"))
    else:
        boosts = [cache[k] for k in keys]
    for k, boost in enumerate(boosts):
        pos, rest = best_perm[k], best_perm[k + 1:]
        members = np.isin(labels, [pos, *rest])
        final.append({
            "positive": classes[pos], "negatives": name_set(rest), "n_weak": boost.n_weak,
            "rate_all_samples": _rate(boost.score(x[members]),
                                      np.where(labels[members] == pos, 1, -1)),
        })

    offsets = offsets_of(best_perm)
    model = DecisionList(tuple(classes[c] for c in best_perm), tuple(boosts), classes,
                         tuple(float(b) for b in offsets))
    for b in binary:
        del b["key"]
    report = {
        "order_method": order,
        "order_rate": order_rate,
        "prior_correction": bool(prior_correction),
        "class_priors": None if priors is None else [float(v) for v in priors],
        "offsets": [float(b) for b in offsets],
        "classes": list(classes),
        "chosen_order": list(model.classes),
        "validation_rate": best_rate,
        "orders": [{"order": [classes[c] for c in p], "validation_rate": r} for p, r in tried],
        "binary": binary,
        "final": final,
        "n_samples": int(x.shape[0]),
        "n_train": int(train.sum()),
        "n_validation": n_val,
        "evaluated_on": "validation" if n_val > 0 else "training",
        "refit": bool(refit and n_val > 0),
        "n_rounds": n_rounds,
        "weak": list(weak),
        "seed": int(seed) if isinstance(seed, (int, np.integer)) else seed,
    }
    return model, report
