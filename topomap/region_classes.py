"""Region-level place classes: each region's class from its cells' votes and its shape (issue 19).

The classifier decides per cell from one scan, and in a big open room (a gym, a canteen, a
conference hall) that scan looks like a corridor's. A region has what a single scan lacks:
its area, its shape (elongation, width along its medial axis, width against length), its
doors and what lies beyond them. After relaxation, correction and geometric doors, this
step describes every non-doorway region by :data:`FEATURE_NAMES` and lets a boosted
classifier (:mod:`topomap.boosting`, one AdaBoost per non-doorway class against the others)
give it one class; the per-cell labels follow (doorway regions keep theirs). It reads only
the regions, the labels and the classifier's per-cell histograms z, never the map.

Training (:func:`training_samples`): the same pipeline runs on each labelled training map
with the freshly trained cell model, and every predicted non-doorway region becomes one
sample whose target is the majority true label of its cells (doorway truth left out), so the
learned step sees exactly the errors it has to fix. Samples weigh their cell count: the
score that matters is per cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from topomap._jit import njit
from topomap.errors import ModelError

__all__ = ["RegionClassifier", "FEATURE_NAMES", "BUILDING_FEATURES", "region_features", "mean_boost", "region_targets", "fit_region_classifier",
           "apply_region_classes", "relabel_regions"]

#: Name of the class whose regions keep their label (doors are decided per cell and by geometry).
DOOR_CLASS = "doorway"

_SQRT2 = float(np.sqrt(2.0))


def feature_names(classes) -> tuple[str, ...]:
    """Names of the region features for ``classes`` (the model's class order)."""
    cls = [str(c) for c in classes]
    return (
        "log_area_m2",
        "log_area_vs_median",
        "area_rank",
        "label",
        *(f"vote_{c}" for c in cls),
        *(f"raw_share_{c}" for c in cls),
        "width_free_max_m",
        "width_free_mean_m",
        "width_region_max_m",
        "width_region_mean_m",
        "length_over_width",
        "major_axis_m",
        "minor_axis_m",
        "elongation",
        "fill_of_ellipse",
        "n_neighbours",
        "n_doors",
        "doors_per_10m",
        *(f"border_share_{c}" for c in cls),
        "border_per_sqrt_area",
        "n_beyond_doors",
        *(f"beyond_share_{c}" for c in cls),
        "log_beyond_max_area",
        "log_space_area",
        "space_share",
    )


#: Feature names for the three shipped classes (room, corridor, doorway).
FEATURE_NAMES = feature_names(("room", "corridor", "doorway"))

#: Features that describe the building rather than the region (left out with
#: ``region_classes.features: region``): the median and rank of the region's area among the
#: building's, and the area of its 8-connected space of non-doorway cells, which is the whole
#: building when no door splits it. Such constants let a few hundred training regions be told
#: apart by building: the step learns which buildings' corridors were rooms.
BUILDING_FEATURES = ("log_area_vs_median", "area_rank", "log_space_area", "space_share")


def _chamfer(mask):
    """Distance (cells, 1/√2 chamfer) from each cell of ``mask`` to the nearest cell outside
    it (the map border counts as outside); 0 off the mask: :func:`_region_distance` of the
    mask as ids (1 on it, 0 off it)."""
    return _region_distance(np.asarray(mask).astype(np.int32))


def free_distance(free) -> np.ndarray:
    """``(H, W) float64``: the chamfer distance (cells) of every free cell to the nearest cell
    that is not free (the map's border counts as not free), 0 off ``free`` ((H, W) bool): the
    ``width_free`` distances of :func:`region_features`, whose regions cover exactly the free
    cells. It depends on the map alone, so a build computes it beside the classification
    (:mod:`topomap.pipeline`) and passes it in."""
    return _chamfer(free)


@njit(cache=True, nogil=True)  # nogil: runs beside the classification (free_distance)
def _region_distance(ids):  # pragma: no cover - compiled
    """Chamfer distance (cells) from each cell to the nearest cell of another region or not
    free (the map border counts as outside); 0 where the id is 0."""
    H, W = ids.shape
    big = 1e18
    s2 = 1.4142135623730951
    d = np.empty((H, W), np.float64)
    for r in range(H):
        for c in range(W):
            i = ids[r, c]
            if i == 0:
                d[r, c] = 0.0
                continue
            v = big
            if r == 0 or c == 0 or c == W - 1:
                v = 1.0
            if r > 0:
                v = min(v, (d[r - 1, c] if ids[r - 1, c] == i else 0.0) + 1.0)
                if c > 0:
                    v = min(v, (d[r - 1, c - 1] if ids[r - 1, c - 1] == i else 0.0) + s2)
                if c + 1 < W:
                    v = min(v, (d[r - 1, c + 1] if ids[r - 1, c + 1] == i else 0.0) + s2)
            if c > 0:
                v = min(v, (d[r, c - 1] if ids[r, c - 1] == i else 0.0) + 1.0)
            d[r, c] = v
    for r in range(H - 1, -1, -1):
        for c in range(W - 1, -1, -1):
            i = ids[r, c]
            if i == 0:
                continue
            v = d[r, c]
            if r == H - 1 or c == W - 1:
                v = min(v, 1.0)
            if r + 1 < H:
                v = min(v, (d[r + 1, c] if ids[r + 1, c] == i else 0.0) + 1.0)
                if c > 0:
                    v = min(v, (d[r + 1, c - 1] if ids[r + 1, c - 1] == i else 0.0) + s2)
                if c + 1 < W:
                    v = min(v, (d[r + 1, c + 1] if ids[r + 1, c + 1] == i else 0.0) + s2)
            if c + 1 < W:
                v = min(v, (d[r, c + 1] if ids[r, c + 1] == i else 0.0) + 1.0)
            d[r, c] = v
    return d


@njit(cache=True, nogil=True)
def _cell_sums(ids, z, dfree, dreg, cnt, vote, raw, dist, moments, first):  # pragma: no cover - compiled
    """Per-region sums over the cells of ``ids (H, W) int32`` (region i + 1 → row i), in raster
    order (``np.bincount``'s): ``vote[i]`` the cells' z normalised to sum 1 (1 / K each where z
    sums to 0), ``raw[i, c]`` the cells whose normalised z is largest at c (the first on ties),
    ``dist[i]`` the sum and max (from 0) of ``dfree``, then of ``dreg``; ``moments[i]`` the sums
    of rows and columns, then, about the region's mean cell (sums / ``cnt``), the sums of
    squared row and column offsets and of their products; ``first[i]`` the flat index of the
    region's first cell (−1 unchanged for a region without cells). Outputs zeroed by the caller."""
    H, W = ids.shape
    K = z.shape[2]
    for r in range(H):
        for c in range(W):
            i = ids[r, c] - 1
            if i < 0:
                continue
            if first[i] < 0:
                first[i] = r * W + c
            tot = 0.0
            for j in range(K):
                tot += np.float64(z[r, c, j])
            best = 0
            best_v = 0.0
            for j in range(K):
                v = np.float64(z[r, c, j]) / tot if tot > 0 else 1.0 / K
                vote[i, j] += v
                if j == 0 or v > best_v:
                    best = j
                    best_v = v
            raw[i, best] += 1.0
            dist[i, 0] += dfree[r, c]
            dist[i, 1] = max(dist[i, 1], dfree[r, c])
            dist[i, 2] += dreg[r, c]
            dist[i, 3] = max(dist[i, 3], dreg[r, c])
            moments[i, 0] += np.float64(r)
            moments[i, 1] += np.float64(c)
    for r in range(H):
        for c in range(W):
            i = ids[r, c] - 1
            if i < 0:
                continue
            dr = np.float64(r) - moments[i, 0] / cnt[i]
            dc = np.float64(c) - moments[i, 1] / cnt[i]
            moments[i, 2] += dr * dr
            moments[i, 3] += dc * dc
            moments[i, 4] += dr * dc


def region_features(regions, z: np.ndarray, *, classes, resolution: float,
                    free_dist: np.ndarray | None = None) -> np.ndarray:
    """Features of every region, ``(n, F) float32`` in the order of :func:`feature_names`.

    Parameters
    ----------
    regions : topomap.regions.Regions
        The final regions (``ids (H, W)``, ``label``, ``n_cells``, ``pairs``, ``border``).
    z : (H, W, K) ndarray of float
        The classifier's class histograms per cell (eq. 1.5); 0 off free cells.
    classes : sequence of str
        The K class names (``regions.label`` indexes them).
    resolution : float
        Metres per cell.
    free_dist : (H, W) ndarray of float64, optional
        :func:`free_distance` of the regions' cells (``regions.ids > 0``), computed beforehand;
        None: computed here.

    Notes
    -----
    Widths are twice a distance to the nearest blocked cell (``width_free``: walls and
    furniture) or to the nearest cell outside the region (``width_region``), max and mean
    over the region's cells, in metres (an 8-neighbour chamfer). The axes are those of the
    ellipse with the cells' second moments (4 √λ). ``length_over_width`` is
    area / (4 · mean region distance)², about length / width for a long strip. Doors are
    neighbouring doorway regions; "beyond" are the other regions touching those doors.
    The space of a region is its 8-connected component of non-doorway cells.
    """
    from topomap.regions import label_mask

    classes = [str(c) for c in classes]
    k = len(classes)
    ids = np.ascontiguousarray(regions.ids, dtype=np.int32)
    n = regions.n
    names = feature_names(classes)
    out = np.zeros((n, len(names)), dtype=np.float64)
    if n == 0:
        return out.astype(np.float32)
    res = float(resolution)
    door = classes.index(DOOR_CLASS) if DOOR_CLASS in classes else -1
    label = np.asarray(regions.label, dtype=np.int64)
    n_cells = np.asarray(regions.n_cells, dtype=np.float64)
    area = n_cells * res * res
    cnt = np.maximum(n_cells, 1.0)

    def mean_of(sums):
        return sums / cnt

    col = iter(range(len(names)))
    nondoor = label != door
    med = float(np.median(area[nondoor])) if nondoor.any() else float(np.median(area))
    out[:, next(col)] = np.log(area)
    out[:, next(col)] = np.log(area / max(med, 1e-9))
    order = np.argsort(np.argsort(np.where(nondoor, area, -1.0), kind="stable"), kind="stable")
    out[:, next(col)] = order / max(n - 1, 1)
    out[:, next(col)] = label
    # One pass over the raster for every per-cell sum and maximum (np.bincount / np.maximum.at
    # on gathered float64 copies took 0.7 s on the 2050 x 2314 benchmark map).
    z = np.asarray(z)
    z = np.ascontiguousarray(z, dtype=z.dtype if z.dtype in (np.float32, np.float64) else np.float64)
    if free_dist is None:
        dfree = free_distance(ids > 0)
    else:
        dfree = np.ascontiguousarray(free_dist, dtype=np.float64)
        if dfree.shape != ids.shape:
            raise ValueError(f"free_dist {dfree.shape} and the regions {ids.shape} must have the same shape")
    from topomap._jit import beside_when_warm

    # The regions' own distances (one serial nogil pass over the map) on a thread of their own
    # while this one labels the spaces (on a cold numba cache, where it compiles: here).
    dreg_job = beside_when_warm(lambda: _region_distance(ids))
    # The space of a region: its 8-connected component of non-doorway cells (columns at the end).
    is_door = label == door
    space, n_space = label_mask(np.r_[False, ~is_door][ids])
    dreg = dreg_job.result()
    vote, raw = np.zeros((n, k)), np.zeros((n, k))
    dist = np.zeros((n, 4))  # sum and max of dfree, sum and max of dreg
    moments = np.zeros((n, 5))  # sum of rows, of cols; central sums rr, cc, rc
    first = np.full(n, -1, dtype=np.int64)  # flat index of each region's first cell
    _cell_sums(ids, z, dfree, dreg, cnt, vote, raw, dist, moments, first)
    for c in range(k):
        out[:, next(col)] = mean_of(vote[:, c])
    for c in range(k):
        out[:, next(col)] = mean_of(raw[:, c])
    out[:, next(col)] = 2 * dist[:, 1] * res
    out[:, next(col)] = 2 * mean_of(dist[:, 0]) * res
    out[:, next(col)] = 2 * dist[:, 3] * res
    mean_dreg = mean_of(dist[:, 2])
    out[:, next(col)] = 2 * mean_dreg * res
    out[:, next(col)] = area / np.maximum(4 * mean_dreg * res, res) ** 2
    vr = mean_of(moments[:, 2]) + 1.0 / 12
    vc = mean_of(moments[:, 3]) + 1.0 / 12
    cv = mean_of(moments[:, 4])
    tr, det = vr + vc, vr * vc - cv * cv
    disc = np.sqrt(np.maximum(tr * tr / 4 - det, 0.0))
    l1, l2 = tr / 2 + disc, np.maximum(tr / 2 - disc, 1e-12)
    out[:, next(col)] = 4 * np.sqrt(l1) * res
    out[:, next(col)] = 4 * np.sqrt(l2) * res
    out[:, next(col)] = np.sqrt(l1 / l2)
    out[:, next(col)] = n_cells / (4 * np.pi * np.sqrt(l1 * l2))  # 1 for a filled ellipse
    # Neighbours, doors, borders.
    pairs = np.asarray(regions.pairs, dtype=np.int64).reshape(-1, 2) - 1
    border = np.asarray(regions.border, dtype=np.float64)
    a, b = (pairs[:, 0], pairs[:, 1]) if len(pairs) else (np.zeros(0, np.int64), np.zeros(0, np.int64))
    both_a = np.concatenate([a, b])
    both_b = np.concatenate([b, a])
    both_w = np.concatenate([border, border])
    out[:, next(col)] = np.bincount(both_a, minlength=n)[:n]
    n_doors = np.bincount(both_a, weights=is_door[both_b].astype(np.float64), minlength=n)[:n]
    out[:, next(col)] = n_doors
    out[:, next(col)] = n_doors / np.maximum(np.sqrt(area) * 4 / 10.0, 1e-9)
    total_border = np.bincount(both_a, weights=both_w, minlength=n)[:n]
    for c in range(k):
        w = np.bincount(both_a, weights=both_w * (label[both_b] == c), minlength=n)[:n]
        out[:, next(col)] = w / np.maximum(total_border, 1.0)
    out[:, next(col)] = total_border * res / np.sqrt(area)
    # Beyond the doors: regions (other than r) touching a door region that touches r.
    beyond = [set() for _ in range(n)]
    nbrs = [[] for _ in range(n)]
    for i, j in zip(both_a.tolist(), both_b.tolist()):
        nbrs[i].append(j)
    for d in np.flatnonzero(is_door).tolist():
        around = nbrs[d]
        for i in around:
            if is_door[i]:
                continue
            for j in around:
                if j != i and not is_door[j]:
                    beyond[i].add(j)
    n_beyond = np.array([len(s) for s in beyond], dtype=np.float64)
    out[:, next(col)] = n_beyond
    shares = np.zeros((n, k))
    max_area = np.zeros(n)
    for i, s in enumerate(beyond):
        if s:
            js = np.fromiter(s, dtype=np.int64)
            shares[i] = np.bincount(label[js], minlength=k)[:k] / len(js)
            max_area[i] = area[js].max()
    for c in range(k):
        out[:, next(col)] = shares[:, c]
    out[:, next(col)] = np.log(max_area + res * res)
    # The space: joined non-doorway cells. Its cells are those of the non-doorway regions in it
    # (each lies in one space), added up per space (exact integer sums).
    first_space = np.where(first >= 0, space.ravel()[np.maximum(first, 0)], 0)  # any cell gives its space
    space_cells = np.bincount(first_space[~is_door], weights=n_cells[~is_door], minlength=n_space + 1)
    space_cells[0] = 0.0
    sa = space_cells[first_space] * res * res
    sa = np.where(first_space > 0, sa, area)
    out[:, next(col)] = np.log(sa)
    out[:, next(col)] = area / sa
    assert next(col, None) is None
    return out.astype(np.float32)


def region_targets(regions, truth: np.ndarray, *, classes) -> np.ndarray:
    """``(n,) int64``: the majority true class of each region's cells, among the non-doorway
    classes (doorway truth and unlabelled cells left out); −1 for a region with none."""
    classes = [str(c) for c in classes]
    k = len(classes)
    door = classes.index(DOOR_CLASS) if DOOR_CLASS in classes else -1
    ids = regions.ids.ravel()
    t = np.asarray(truth).ravel().astype(np.int64)
    ok = (ids > 0) & (t >= 0) & (t != door)
    counts = np.bincount((ids[ok] - 1) * k + t[ok], minlength=regions.n * k).reshape(regions.n, k)
    out = np.argmax(counts, axis=1).astype(np.int64)
    out[counts.sum(axis=1) == 0] = -1
    return out


@dataclass(frozen=True, eq=False)
class RegionClassifier:
    """One boosted classifier per non-doorway class (score of that class against the others);
    a region takes the class with the highest score. With two classes the second score is
    the first one negated (exact)."""

    classes: tuple[str, ...]  # the model's classes (features are built for these)
    targets: tuple[str, ...]  # the non-doorway classes a region can take
    feature_names: tuple[str, ...]
    boosts: tuple  # BinaryBoost per target (one when there are two targets)
    report: dict
    keep_margin: float = 0.0  # a region keeps its label unless another class scores this much higher

    def predict(self, X: np.ndarray, current: np.ndarray | None = None) -> np.ndarray:
        """``(n,) int64`` class indices (into ``classes``) for region features ``X (n, F)``.

        With ``current`` (the regions' labels before the step, class indices), a region keeps
        its label unless the best class's score beats that label's by more than
        :attr:`keep_margin` (the prior that the cells' votes are right)."""
        scores = self.scores(X)
        pick = np.argmax(scores, axis=1)
        idx = np.array([self.classes.index(c) for c in self.targets], dtype=np.int64)
        out = idx[pick]
        if current is not None and len(out):
            current = np.asarray(current, dtype=np.int64)
            pos = {int(c): j for j, c in enumerate(idx)}
            cur = np.array([pos.get(int(c), -1) for c in current], dtype=np.int64)
            ok = cur >= 0
            gap = np.where(ok, scores[np.arange(len(out)), pick] - scores[np.arange(len(out)), np.maximum(cur, 0)], np.inf)
            out = np.where(gap > self.keep_margin, out, current)
        return out

    def scores(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, dtype=np.float32)
        if X.shape[0] == 0:
            return np.zeros((0, len(self.targets)))
        s = np.stack([b.score(X) for b in self.boosts], axis=1)
        if len(self.targets) == 2 and len(self.boosts) == 1:
            s = np.concatenate([s, -s], axis=1)
        return s

    def to_dict(self) -> dict:
        return {
            "classes": list(self.classes),
            "targets": list(self.targets),
            "features": list(self.feature_names),
            "boosts": [b.to_dict() for b in self.boosts],
            "keep_margin": self.keep_margin,
            "report": self.report,
        }

    @classmethod
    def from_dict(cls, d, *, classes, where: str) -> "RegionClassifier":
        from topomap.boosting import BinaryBoost

        if not isinstance(d, dict):
            raise ModelError(f"{where}: region_classes must be an object")
        try:
            mine = tuple(str(c) for c in d["classes"])
            targets = tuple(str(c) for c in d["targets"])
            names = tuple(str(c) for c in d["features"])
            boosts = tuple(BinaryBoost.from_dict(b) for b in d["boosts"])
            keep_margin = float(d.get("keep_margin", 0.0))
        except ModelError as exc:
            raise ModelError(f"{where}: region_classes: {exc}") from None
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelError(f"{where}: region_classes is malformed ({exc.__class__.__name__}: {exc})") from None
        if mine != tuple(classes):
            raise ModelError(f"{where}: region_classes.classes {list(mine)} differ from the model's {list(classes)}")
        if len(targets) < 2 or any(t not in classes or t == DOOR_CLASS for t in targets):
            raise ModelError(f"{where}: region_classes.targets must be two or more non-doorway classes")
        if names != feature_names(classes):
            raise ModelError(f"{where}: region_classes.features differ from this version's region features")
        if len(boosts) != (1 if len(targets) == 2 else len(targets)):
            raise ModelError(f"{where}: region_classes needs one classifier per target class")
        for b in boosts:
            if b.n_weak and int(b.feature.max()) >= len(names):
                raise ModelError(f"{where}: region_classes uses a feature index outside 0..{len(names) - 1}")
        if not (keep_margin >= 0.0 and np.isfinite(keep_margin)):
            raise ModelError(f"{where}: region_classes.keep_margin must be a finite number >= 0")
        report = d.get("report", {})
        return cls(mine, targets, names, boosts, report if isinstance(report, dict) else {}, keep_margin)


def mean_boost(boosts) -> "BinaryBoost":
    """The one strong classifier whose score is the mean of ``boosts``' scores, exactly:
    all their weak classifiers, each vote weight divided by their number (F = Σ α h is linear
    in α), so an ensemble is stored and applied as a single boost."""
    from topomap.boosting import BinaryBoost

    boosts = list(boosts)
    if not boosts:
        raise ValueError("mean_boost needs at least one boost")
    cat = {name: np.concatenate([getattr(b, name) for b in boosts])
           for name in ("feature", "kind", "polarity", "theta1", "theta2", "alpha")}
    cat["alpha"] = cat["alpha"] / len(boosts)
    return BinaryBoost(**cat)


def _fit_one(X, yt, w_fit, cols, *, n_rounds, progress):
    """AdaBoost on the columns ``cols`` of ``X``; its stumps name columns of the full ``X``."""
    import dataclasses

    from topomap.boosting import fit_adaboost

    b = fit_adaboost(X[:, cols], yt, n_rounds=n_rounds, sample_weight=w_fit, progress=progress)
    return dataclasses.replace(b, feature=np.asarray(cols, dtype=np.int32)[b.feature])


def _balance(w, y, present):
    w = w.copy()
    for t in present:
        on = y == t
        if on.any():
            w[on] /= w[on].sum()
    return w


def fit_region_classifier(X: np.ndarray, y: np.ndarray, weight: np.ndarray, *, classes, n_rounds: int,
                          weighting: str = "cells", keep_margin: float = 0.0, groups=None, n_bags: int = 0,
                          features: str = "all", seed=0, progress=None) -> RegionClassifier:
    """Boost region classifiers on samples ``X (n, F)`` with targets ``y`` (class indices,
    non-doorway) and weights ``weight`` (cells per region). ``weighting="balanced"`` gives
    each target class the same total weight (cells within a class).

    ``n_bags`` > 0: each class's classifier is the mean of ``n_bags`` boosts (bagging), each fit
    on a bootstrap resample of the training buildings (``groups``: one building index per
    sample; a building drawn twice weighs twice), so no single building's regions decide a
    stump. ``features="region"`` leaves out :data:`BUILDING_FEATURES`. ``seed`` draws the
    resamples.
    """

    classes = tuple(str(c) for c in classes)
    targets = tuple(c for c in classes if c != DOOR_CLASS)
    t_idx = [classes.index(c) for c in targets]
    y = np.asarray(y, dtype=np.int64)
    keep = np.isin(y, t_idx)
    X, y, weight = np.asarray(X, dtype=np.float32)[keep], y[keep], np.asarray(weight, dtype=np.float64)[keep]
    present = [t for t in t_idx if (y == t).any()]
    if len(present) < 2:
        raise ModelError("region classes: the training regions hold only one class; "
                         "turn region_classes.train off or add maps with rooms and corridors")
    if weighting not in ("cells", "balanced"):
        raise ValueError(f"weighting must be cells or balanced, found {weighting!r}")
    names = feature_names(classes)
    if features == "all":
        cols = np.arange(len(names))
    elif features == "region":
        cols = np.array([i for i, f in enumerate(names) if f not in BUILDING_FEATURES])
    else:
        raise ValueError(f"features must be all or region, found {features!r}")
    n_bags = int(n_bags)
    if n_bags < 0:
        raise ValueError(f"n_bags must be >= 0, found {n_bags}")
    if n_bags:
        if groups is None:
            raise ValueError("bagging (n_bags > 0) needs the samples' buildings (groups)")
        groups = np.asarray(groups)[keep]
        if groups.shape != y.shape:
            raise ValueError(f"groups must have one entry per sample ({len(keep)}), found {len(np.asarray(groups))}")
    fit_for = t_idx[:1] if len(targets) == 2 else t_idx
    plain = _balance(weight, y, present) if weighting == "balanced" else weight
    if n_bags:
        rng = np.random.default_rng(seed)
        uniq, where = np.unique(groups, return_inverse=True)
        draws = []
        for _ in range(100 * n_bags):
            times = np.bincount(rng.integers(0, len(uniq), len(uniq)), minlength=len(uniq))[where]
            if len(np.unique(y[times > 0])) == len(present):  # a resample without some class teaches nothing
                draws.append(times.astype(np.float64))
            if len(draws) == n_bags:
                break
        else:
            raise ModelError(f"region classes: {len(draws)} of {100 * n_bags} resamples of the {len(uniq)} "
                             f"buildings held every class; turn region_classes.n_bags off")
    boosts = []
    for t in fit_for:
        yt = np.where(y == t, 1, -1)
        if not n_bags:
            boosts.append(_fit_one(X, yt, plain, cols, n_rounds=n_rounds, progress=progress))
            continue
        members = []
        for times in draws:
            on = times > 0
            w_bag = weight[on] * times[on]
            if weighting == "balanced":
                w_bag = _balance(w_bag, y[on], present)
            members.append(_fit_one(X[on], yt[on], w_bag, cols, n_rounds=n_rounds, progress=progress))
        boosts.append(mean_boost(members))
    clf = RegionClassifier(classes, targets, names, tuple(boosts), {}, float(keep_margin))
    label_col = feature_names(classes).index("label")
    pred = clf.predict(X, current=X[:, label_col].astype(np.int64))
    w_ok = float(weight[pred == y].sum() / max(weight.sum(), 1e-12))
    report = {
        "regions": int(len(y)),
        "regions_per_class": {c: int((y == i).sum()) for c, i in zip(targets, t_idx)},
        "cells_per_class": {c: int(weight[y == i].sum()) for c, i in zip(targets, t_idx)},
        "training_rate_cells": w_ok,
        "training_rate_regions": float(np.mean(pred == y)),
        "n_rounds": int(n_rounds),
        "weighting": weighting,
        "keep_margin": float(keep_margin),
        "n_bags": n_bags,
        "features": features,
    }
    return RegionClassifier(classes, targets, names, tuple(boosts), report, float(keep_margin))


def apply_region_classes(regions, labels: np.ndarray, z: np.ndarray, classifier: RegionClassifier, *,
                         resolution: float, free_dist: np.ndarray | None = None) -> np.ndarray:
    """New ``(H, W) int16`` labels: every non-doorway region painted with its region class.

    Doorway regions and cells off the free space keep their labels. ``labels`` is not modified.
    ``free_dist``: see :func:`region_features`.
    """
    classes = classifier.classes
    door = classes.index(DOOR_CLASS) if DOOR_CLASS in classes else -1
    X = region_features(regions, z, classes=classes, resolution=resolution, free_dist=free_dist)
    new = np.asarray(regions.label, dtype=np.int64).copy()
    change = new != door
    if change.any():
        new[change] = classifier.predict(X[change], current=new[change])
    lut = np.concatenate([[-1], new]).astype(np.int16)
    out = lut[regions.ids]
    return np.where(regions.ids > 0, out, np.asarray(labels)).astype(np.int16)


def relabel_regions(regions, labels: np.ndarray):
    """``regions`` with each region's class read from ``labels`` (uniform on every region, as
    :func:`apply_region_classes` paints them); ids, sizes and connections unchanged."""
    import dataclasses

    ids = np.asarray(regions.ids)
    on = ids > 0
    label = np.asarray(regions.label, dtype=np.int64).copy()
    label[ids[on] - 1] = np.asarray(labels)[on]
    return dataclasses.replace(regions, label=label)
