"""Evaluation: per-cell classification rates and room-segmentation recall/precision (DESIGN §11).

* :func:`label_rates` — classification rate and confusion matrix of a label raster against a
  labelled ground truth, as in the paper's experiments (before/after relaxation/correction).
* :func:`segmentation_scores` — the metric of the public room-segmentation benchmark
  (Bormann et al., ICRA 2016) as described in ``../shared/data/ipa/README.md``, beside the
  field's other two: MAORIS's per-room Matthews correlation coefficient (Mielle et al., ICRA
  2018) and the per-room best-match IoU that ROSE² reports (Luperto et al., 2022), both ways.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from topomap.errors import LabelError

__all__ = ["LabelScore", "SegScore", "label_rates", "segmentation_scores"]

_EIGHT = np.ones((3, 3), dtype=bool)


# --------------------------------------------------------------------------- labels


@dataclass(frozen=True)
class LabelScore:
    """Per-cell classification result.

    Attributes
    ----------
    rate : float
        Fraction (0..1) of evaluated cells (truth ≥ 0) whose prediction equals the truth; a
        truth cell predicted −1 (not labelled) counts as wrong.
    n_cells : int
        Number of evaluated cells.
    n_unlabelled : int
        Evaluated cells predicted −1 (not in the confusion matrix).
    confusion : (K, K) ndarray of int64
        ``confusion[t, p]`` = cells of true class t predicted as p.
    recall : (K,) ndarray of float64
        Per true class: correct / cells of that class (NaN for a class absent from truth).
    support : (K,) ndarray of int64
        Evaluated cells per true class (row sums of the confusion matrix plus the cells of
        that class predicted −1).
    """

    rate: float
    n_cells: int
    n_unlabelled: int
    confusion: np.ndarray
    recall: np.ndarray
    support: np.ndarray

    def to_dict(self, classes) -> dict:
        """Plain JSON-able form: rate, counts, confusion matrix, recall per class."""
        return {
            "rate": float(self.rate),
            "n_cells": int(self.n_cells),
            "n_unlabelled": int(self.n_unlabelled),
            "classes": [str(c) for c in classes],
            "confusion": self.confusion.astype(int).tolist(),
            "recall": {str(c): (None if np.isnan(r) else float(r)) for c, r in zip(classes, self.recall)},
        }

    def format(self, classes) -> str:
        """A plain-text table: confusion matrix (rows = truth), recall per class, rate."""
        classes = [str(c) for c in classes]
        K = self.confusion.shape[0]
        if len(classes) != K:
            raise ValueError(f"{len(classes)} class names for a {K}-class score")
        names = classes + ["(none)"]
        width = max(8, *(len(n) for n in names)) + 1
        head = "truth \\ pred".ljust(width + 2) + "".join(n.rjust(width) for n in names)
        lines = [head + "recall".rjust(9)]
        none_col = self.support - self.confusion.sum(axis=1)
        for t, name in enumerate(classes):
            cells = "".join(str(int(v)).rjust(width) for v in self.confusion[t])
            rec = "-" if np.isnan(self.recall[t]) else f"{100 * self.recall[t]:.1f}%"
            lines.append(
                name.ljust(width + 2) + cells + str(int(none_col[t])).rjust(width) + rec.rjust(9)
            )
        lines.append(f"classification rate: {100 * self.rate:.2f}% of {self.n_cells} cells")
        return "\n".join(lines)


def label_rates(pred, truth, *, n_classes):
    """Classification rate and confusion matrix of predicted labels against the truth.

    Parameters
    ----------
    pred : (H, W) array_like of int
        Predicted class index per cell, −1 where there is no prediction.
    truth : (H, W) array_like of int
        True class index per cell, −1 where there is no sample (walls, outside).
    n_classes : int, keyword-only
        K; both rasters must hold values in −1..K−1.

    Returns
    -------
    LabelScore
    """
    pred = np.asarray(pred)
    truth = np.asarray(truth)
    if pred.shape != truth.shape or pred.ndim != 2:
        raise LabelError(
            f"predicted labels {pred.shape} and truth {truth.shape} must be 2-D of the same size"
        )
    K = int(n_classes)
    if K < 1:
        raise ValueError(f"n_classes must be >= 1, got {K}")
    for name, arr in (("predicted labels", pred), ("truth", truth)):
        if not np.issubdtype(arr.dtype, np.integer):
            raise LabelError(f"{name} must be integer class indices, got {arr.dtype}")
        if arr.size and (arr.min() < -1 or arr.max() >= K):
            raise LabelError(
                f"{name} hold values outside -1..{K - 1} (found {arr.min()}..{arr.max()})"
            )
    mask = truth >= 0
    n = int(mask.sum())
    if n == 0:
        raise LabelError("truth has no labelled cells to evaluate")
    t = truth[mask].astype(np.int64)
    p = pred[mask].astype(np.int64)
    have = p >= 0
    confusion = np.bincount(t[have] * K + p[have], minlength=K * K).reshape(K, K)
    per_class = np.bincount(t, minlength=K)
    with np.errstate(invalid="ignore", divide="ignore"):
        recall = np.diag(confusion) / per_class
    recall = np.where(per_class > 0, recall, np.nan)
    rate = float(np.trace(confusion)) / n
    return LabelScore(
        rate=rate,
        n_cells=n,
        n_unlabelled=int((~have).sum()),
        confusion=confusion.astype(np.int64),
        recall=recall.astype(np.float64),
        support=per_class.astype(np.int64),
    )


# --------------------------------------------------------------------------- segmentation


@dataclass(frozen=True)
class SegScore:
    """Room-segmentation scores of the public benchmark, in percent.

    Attributes
    ----------
    recall : float
        Mean over ground-truth rooms g of max_s O[s][g] / |g|, in %.
    precision : float
        Mean over segments s of max_g O[s][g] / |s|, in % (NaN when there is no segment).
    room_recall : (n_rooms,) ndarray of float64
        Per room, in %.
    segment_precision : (n_segments,) ndarray of float64
        Per segment, in %.
    segment_ids : (n_segments,) ndarray
        The segment-image values of the scored segments, in the order of
        ``segment_precision``.
    n_rooms, n_segments : int
    mcc : float
        Matthews correlation coefficient per room as MAORIS defines it (Mielle, Magnusson and
        Lilienthal, ICRA 2018; see :func:`segmentation_scores`), -1..1, averaged.
    room_iou, segment_iou : float
        Mean best-match intersection over union, in %: over rooms (each room with the segment it
        overlaps most in IoU) and over segments (each with its best room), as ROSE² reports it.
    room_best_iou : (n_rooms,) ndarray of float64
        Per room, in %.
    segment_best_iou : (n_segments,) ndarray of float64
        Per segment, in %.
    """

    recall: float
    precision: float
    room_recall: np.ndarray
    segment_precision: np.ndarray
    segment_ids: np.ndarray
    n_rooms: int
    n_segments: int
    mcc: float = float("nan")
    room_iou: float = float("nan")
    segment_iou: float = float("nan")
    room_best_iou: np.ndarray = None
    segment_best_iou: np.ndarray = None

    def to_dict(self) -> dict:
        """Plain JSON-able form (percentages; MCC -1..1)."""
        nan = lambda v: None if v != v else float(v)  # noqa: E731
        return {"recall": nan(self.recall), "precision": nan(self.precision),
                "mcc": nan(self.mcc), "room_iou": nan(self.room_iou),
                "segment_iou": nan(self.segment_iou),
                "n_rooms": int(self.n_rooms), "n_segments": int(self.n_segments)}

    def format(self) -> str:
        """One line: recall / precision, MCC, best-match IoU both ways, and the counts."""
        return (
            f"recall {self.recall:.1f}%  precision {self.precision:.1f}%  MCC {self.mcc:.3f}  "
            f"IoU rooms {self.room_iou:.1f}% segments {self.segment_iou:.1f}%  "
            f"({self.n_rooms} rooms, {self.n_segments} segments)"
        )


def _maoris_mcc(overlap: np.ndarray) -> float:
    """Mean per-room Matthews correlation coefficient of MAORIS from the overlap matrix.

    ``overlap[s, g]`` = pixels in segment s and room g. Only pixels in both a segment and a room
    count (N = ``overlap.sum()``; sizes are taken within them). Segments, in descending order of
    their largest overlap, each take the room they overlap most that no segment has taken yet
    (ties: the lower index): a one-to-one match. A matched pair scores
    MCC = (TP·TN − FP·FN) / sqrt((TP+FP)(TP+FN)(TN+FP)(TN+FN)) with TP = O[s, g],
    FP = |s| − TP, FN = |g| − TP, TN = N − TP − FP − FN (0 when a factor is 0); every segment and
    room left without a partner scores 0; the result is the mean over pairs and leftovers. Rooms
    or segments with no pixel in N take no part, as in MAORIS's evaluation.

    MAORIS's published evaluation code computes TN as N − (FP − |g|) and, when every room a
    segment touches is taken, matches it anyway to its last one; both are slips against the
    paper's definition (one-to-one, the standard confusion counts), which is what is computed here.
    """
    seg_n = overlap.sum(axis=1)
    room_n = overlap.sum(axis=0)
    live_s = np.nonzero(seg_n > 0)[0]
    live_g = np.nonzero(room_n > 0)[0]
    if live_s.size == 0 or live_g.size == 0:
        return float("nan")
    N = float(overlap.sum())
    best = overlap.max(axis=1)
    # descending largest overlap; stable, so ties keep the lower segment index
    order = live_s[np.argsort(-best[live_s], kind="stable")]
    taken = np.zeros(overlap.shape[1], bool)
    scores = []
    matched_s = 0
    for s_ in order:
        cand = np.nonzero((overlap[s_] > 0) & ~taken)[0]
        if cand.size == 0:
            continue
        g = int(cand[np.argmax(overlap[s_, cand])])  # first maximum: the lower room index
        taken[g] = True
        matched_s += 1
        tp = float(overlap[s_, g])
        fp = float(seg_n[s_]) - tp
        fn = float(room_n[g]) - tp
        tn = N - tp - fp - fn
        den = (tp + fp) * (tp + fn) * (tn + fp) * (tn + fn)
        scores.append((tp * tn - fp * fn) / np.sqrt(den) if den > 0 else 0.0)
    n_left = (live_s.size - matched_s) + (live_g.size - int(taken[live_g].sum()))
    return float(np.sum(scores) / (len(scores) + n_left))


def segmentation_scores(segments, gt_grey, *, free_above=250, min_pixels=100):
    """Recall and precision of a room segmentation against the benchmark ground truth.

    Parameters
    ----------
    segments : (H, W) array_like of int
        Segment id per pixel, 0 = no segment. Every other value is one segment (its pixels
        need not be connected). Segments with ``min_pixels`` pixels or fewer are ignored.
    gt_grey : (H, W) array_like of uint8
        The ``NAME_gt_segmentation.png`` image as grey values. Its rooms are the
        8-connected components of pixels with grey > ``free_above``; rooms with
        ``min_pixels`` pixels or fewer are ignored.
    free_above : int, keyword-only
        Grey threshold of the ground truth (the benchmark's 250).
    min_pixels : int, keyword-only
        Size filter for rooms and segments: keep those with more than this many pixels
        (the benchmark's 100).

    Returns
    -------
    SegScore
        With O[s][g] the number of pixels in segment s and room g:
        recall = mean_g max_s O[s][g] / |g|, precision = mean_s max_g O[s][g] / |s|, both %;
        best-match IoU = mean_g max_s O[s][g] / |s ∪ g| (rooms) and mean_s max_g of the same
        (segments), both % (ROSE²'s per-room IoU, reported both ways); MAORIS's per-room Matthews
        correlation coefficient (see ``_maoris_mcc``), -1..1.

    Raises
    ------
    LabelError
        Shapes differ, or the ground truth has no room.
    """
    seg = np.asarray(segments)
    gt = np.asarray(gt_grey)
    if seg.ndim != 2 or gt.ndim != 2 or seg.shape != gt.shape:
        raise LabelError(
            f"segment image {seg.shape} and ground truth {gt.shape} must be 2-D of the same size"
        )
    if not np.issubdtype(seg.dtype, np.integer):
        raise LabelError(f"segment image must hold integer ids, got {seg.dtype}")

    rooms, n_all_rooms = ndimage.label(gt > free_above, structure=_EIGHT)
    room_sizes = np.bincount(rooms.ravel(), minlength=n_all_rooms + 1)
    keep_room = room_sizes > min_pixels
    keep_room[0] = False
    if not keep_room.any():
        raise LabelError(
            f"ground truth has no room larger than {min_pixels} pixels (grey > {free_above})"
        )
    # Renumber kept rooms 1..G, everything else 0.
    room_map = np.zeros(n_all_rooms + 1, dtype=np.int64)
    room_map[keep_room] = np.arange(1, int(keep_room.sum()) + 1)
    g_idx = room_map[rooms]
    G = int(keep_room.sum())
    g_size = room_sizes[keep_room].astype(np.float64)

    ids, inverse, seg_sizes = np.unique(seg.ravel(), return_inverse=True, return_counts=True)
    keep_seg = (ids != 0) & (seg_sizes > min_pixels)
    seg_map = np.zeros(ids.size, dtype=np.int64)
    S = int(keep_seg.sum())
    seg_map[keep_seg] = np.arange(1, S + 1)
    s_idx = seg_map[inverse.reshape(-1)]
    s_size = seg_sizes[keep_seg].astype(np.float64)

    both = (s_idx > 0) & (g_idx.ravel() > 0)
    codes = (s_idx[both] - 1) * G + (g_idx.ravel()[both] - 1)
    overlap = np.bincount(codes, minlength=S * G).reshape(S, G).astype(np.float64)

    if S:
        room_recall = 100.0 * overlap.max(axis=0) / g_size
        seg_precision = 100.0 * overlap.max(axis=1) / s_size
        precision = float(seg_precision.mean())
        iou = overlap / (s_size[:, None] + g_size[None, :] - overlap)
        room_iou = 100.0 * iou.max(axis=0)
        seg_iou = 100.0 * iou.max(axis=1)
    else:
        room_recall = np.zeros(G)
        seg_precision = np.zeros(0)
        precision = float("nan")
        room_iou = np.zeros(G)
        seg_iou = np.zeros(0)
    return SegScore(
        recall=float(room_recall.mean()),
        precision=precision,
        room_recall=room_recall,
        segment_precision=seg_precision,
        segment_ids=ids[keep_seg],
        n_rooms=G,
        n_segments=S,
        mcc=_maoris_mcc(overlap) if S else float("nan"),
        room_iou=float(room_iou.mean()),
        segment_iou=float(seg_iou.mean()) if S else float("nan"),
        room_best_iou=room_iou,
        segment_best_iou=seg_iou,
    )
