"""Labelled maps → samples → a model (DESIGN §6, §9).

A labelled map is an image whose free space is painted per class (the legend decides)
and whose walls are the legend's ``wall`` colour. Every sample's scan is simulated in its
own labelled map: cells of any class are free, everything else blocks beams. Besides the
decision list, training records what relaxation needs (label statistics over 8-neighbour
pairs) and what the HMM needs (z̄(l) and the Move transitions).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from topomap import __version__
from topomap.config import Config
from topomap.errors import ConfigError, LabelError, MapError
from topomap.legend import Legend

DEFAULT_RESOLUTION = 0.05


@dataclass(frozen=True, eq=False)
class LabelledMap:
    """``labels (H, W) int16``: class index per free cell, −1 for walls/outside."""

    name: str
    path: Path
    labels: np.ndarray
    resolution: float
    resolution_source: str

    @property
    def free(self) -> np.ndarray:
        return self.labels >= 0


def _sidecar_resolution(path: Path) -> tuple[float | None, str]:
    """Resolution from ``<stem>.yaml`` or, for ``X_labels.png``, ``X.yaml``."""
    from topomap.grid import read_map_yaml

    stems = [path.stem]
    if path.stem.endswith("_labels"):
        stems.append(path.stem[: -len("_labels")])
    for stem in stems:
        candidate = path.with_name(stem + ".yaml")
        if candidate.is_file():
            return read_map_yaml(candidate).resolution, str(candidate)
    return None, ""


def read_labelled_map(path: str | Path, legend: Legend, *, resolution: float | None = None,
                      max_cells: int = 50_000_000) -> LabelledMap:
    """Read a labelled image with ``legend``; every class must appear at least once."""
    from topomap.grid import read_image

    path = Path(path)
    if path.is_dir():
        raise LabelError(f"{path}: is a folder, expected a labelled image")
    if not path.exists():
        raise LabelError(f"{path}: labelled map does not exist")
    try:
        rgb = read_image(path, max_cells=max_cells, mode="RGB")
    except MapError as exc:
        raise LabelError(str(exc)) from None
    labels = legend.classify(rgb, where=str(path))
    counts = np.bincount(labels[labels >= 0].ravel(), minlength=len(legend.classes))
    missing = [c for c, n in zip(legend.classes, counts) if n == 0]
    if missing:
        raise LabelError(f"{path}: no cells of class {', '.join(missing)} (legend {legend.source})")
    source = "--resolution"
    if resolution is None:
        try:
            resolution, source = _sidecar_resolution(path)
        except MapError as exc:
            raise LabelError(str(exc)) from None
        if resolution is None:
            resolution, source = DEFAULT_RESOLUTION, "default"
    return LabelledMap(path.stem, path, labels.astype(np.int16), float(resolution), source)


def class_cell_counts(maps: list[LabelledMap], n_classes: int) -> np.ndarray:
    """(K,) int64: labelled free cells of each class, summed over the maps."""
    out = np.zeros(n_classes, dtype=np.int64)
    for m in maps:
        out += np.bincount(m.labels[m.labels >= 0].ravel(), minlength=n_classes)[:n_classes]
    return out


def class_quotas(cell_counts, n_samples: int, *, sampling: str = "proportional",
                 min_class_share: float = 0.2) -> np.ndarray:
    """(K,) int64: how many training samples to draw of each class.

    ``"equal"``: ``n_samples // K`` each (the original stratification). ``"proportional"``:
    shares s_l proportional to the cell counts, but at least ``min_class_share`` each (water
    filling: classes under the floor get the floor, the rest of the budget is split in
    proportion among the others, repeated until no share is under the floor); a floor with
    K · floor ≥ 1 gives equal shares. Never more than a class has cells.
    """
    counts = np.asarray(cell_counts, dtype=np.float64)
    k = counts.size
    if sampling == "equal":
        quota = np.full(k, max(1, n_samples // k))
    elif sampling == "proportional":
        if not 0.0 <= min_class_share <= 1.0:
            raise ConfigError(f"training.min_class_share must be in [0, 1], found {min_class_share!r}")
        if k * min_class_share >= 1.0:
            share = np.full(k, 1.0 / k)
        else:
            floored = np.zeros(k, dtype=bool)
            while True:
                free = counts * ~floored
                share = np.where(floored, min_class_share,
                                 (1.0 - min_class_share * floored.sum()) * free / max(free.sum(), 1.0))
                low = ~floored & (share < min_class_share)
                if not low.any():
                    break
                floored |= low
        quota = np.maximum(1, np.round(share * n_samples)).astype(np.int64)
    else:
        raise ConfigError(f"training.sampling must be equal or proportional, found {sampling!r}")
    return np.minimum(quota, counts.astype(np.int64))


def stratified_samples(maps: list[LabelledMap], n_classes: int, n_samples: int,
                       rng: np.random.Generator, *, sampling: str = "equal",
                       min_class_share: float = 0.0) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Pick ``class_quotas(...)`` cells of each class over all maps, uniformly within a class.

    The default (``sampling="equal"``) takes about ``n_samples / n_classes`` of each class.
    Returns per map ``(rows, cols, classes)``, sorted by cell index so that scans of one
    map are simulated in memory order.
    """
    quotas = class_quotas(class_cell_counts(maps, n_classes), n_samples, sampling=sampling,
                          min_class_share=min_class_share)
    flat = [np.flatnonzero(m.labels.ravel() >= 0) for m in maps]
    chosen = [[] for _ in maps]
    for k in range(n_classes):
        pools = [idx[m.labels.ravel()[idx] == k] for m, idx in zip(maps, flat)]
        sizes = np.array([len(p) for p in pools])
        total = int(sizes.sum())
        take = min(int(quotas[k]), total)
        pick = np.sort(rng.choice(total, size=take, replace=False))
        offsets = np.concatenate([[0], np.cumsum(sizes)])
        for i, pool in enumerate(pools):
            sel = pick[(pick >= offsets[i]) & (pick < offsets[i + 1])] - offsets[i]
            chosen[i].append(pool[sel])
    out = []
    for m, parts in zip(maps, chosen):
        idx = np.sort(np.concatenate(parts)) if parts else np.empty(0, dtype=np.int64)
        rows, cols = np.divmod(idx, m.labels.shape[1])
        out.append((rows, cols, m.labels.ravel()[idx].astype(np.int64)))
    return out


def map_features(free: np.ndarray, rows: np.ndarray, cols: np.ndarray, *, resolution: float, config: Config,
                 spec, rng: np.random.Generator | None = None) -> np.ndarray:
    """Features (N, F) float32 of the scans the configured sensor would take at the given
    free cells (DESIGN §9): a partial sensor at a random heading per cell, with the training
    realism (range noise, dropouts, short returns; :class:`topomap.sensor.Sensor`).

    A 360° sensor with range noise only takes the path of the original 360° training
    (noise drawn by the ray caster), so such models are reproduced bit for bit."""
    from topomap.features import compute_features
    from topomap.pipeline import iter_feature_blocks
    from topomap.raycast import iter_scan_blocks
    from topomap.sensor import sensor_from_config

    sensor = sensor_from_config(config)
    X = np.empty((len(rows), len(spec.names)), dtype=np.float32)
    if sensor.full and sensor.dropout_prob == 0 and sensor.short_return_prob == 0:
        for start, block in iter_feature_blocks(~free, rows, cols, resolution=resolution, config=config, spec=spec,
                                                noise_std=config.training.noise_std_m, rng=rng):
            X[start:start + len(block)] = block
        return X
    gen = rng if rng is not None else np.random.default_rng(config.training.seed)
    for start, ranges in iter_scan_blocks(~free, rows, cols, resolution=resolution, n_beams=sensor.n_cast,
                                          max_range=sensor.max_range_m, block_size=config.scan.block_size,
                                          reuse=True):
        scans = sensor.simulate(ranges, gen, no_return=config.track.no_return)
        X[start:start + len(scans)] = compute_features(scans, spec=spec)
    return X


def train_model(maps: list[LabelledMap], legend: Legend, config: Config, *,
                progress: Callable[[str], None] | None = None, detail: Callable[[str], None] | None = None):
    """Train a Model on labelled maps. Returns ``(model, report)``.

    ``progress`` receives a line per stage, ``detail`` the boosting rounds.
    """
    from topomap.boosting import fit_decision_list
    from topomap.features import spec_from_config
    from topomap.hmm import move_transition_counts, stay_transitions, transitions_from_counts
    from topomap.model import Model
    from topomap.relaxation import label_pair_counts, statistics_from_counts
    from topomap.sensor import sensor_from_config

    say = progress or (lambda _m: None)
    t0 = time.perf_counter()
    classes = legend.classes
    k = len(classes)
    tc = config.training
    rng = np.random.default_rng(tc.seed)
    spec = spec_from_config(config)
    picks = stratified_samples(maps, k, tc.n_samples, rng, sampling=tc.sampling,
                               min_class_share=tc.min_class_share)
    # p(l): the labelled maps' class frequencies, for the order's per-cell rate and the prior
    # correction of the scores (boosting.order_rate, boosting.prior_correction).
    cell_totals = class_cell_counts(maps, k)
    class_priors = cell_totals / cell_totals.sum()
    Xs, ys = [], []
    for m, (rows, cols, cls) in zip(maps, picks):
        say(f"{m.path}: simulating {len(rows)} scans at {m.resolution:g} m/cell ({m.resolution_source})")
        Xs.append(map_features(m.free, rows, cols, resolution=m.resolution, config=config, spec=spec, rng=rng))
        ys.append(cls)
    X = np.concatenate(Xs)
    y = np.concatenate(ys)
    counts = np.bincount(y, minlength=k)
    say(f"{len(y)} samples ({', '.join(f'{c} {n}' for c, n in zip(classes, counts))}); "
        f"boosting T={config.boosting.n_rounds}, order {config.boosting.order}")
    t1 = time.perf_counter()

    def boost(X, y):
        return fit_decision_list(
            X, y, classes, n_rounds=config.boosting.n_rounds, order=config.boosting.order,
            validation_fraction=config.boosting.validation_fraction, seed=tc.seed,
            weak=tuple(config.boosting.weak), class_priors=class_priors,
            order_rate=config.boosting.order_rate, prior_correction=config.boosting.prior_correction,
            progress=detail,
        )

    dl, report = boost(X, y)
    t2 = time.perf_counter()
    # z̄(l): the mean histogram of h training observations of class l (DESIGN §9).
    z = dl.histogram(X, classes=classes)
    zbar = np.empty((k, k))
    for c in range(k):
        idx = np.flatnonzero(y == c)
        sel = rng.choice(idx, size=min(tc.hmm_observations, len(idx)), replace=False)
        zbar[c] = z[sel].mean(axis=0)
    zbar /= zbar.sum(axis=1, keepdims=True)
    # Relaxation statistics and the Move transitions, pooled over the maps.
    cell_counts = np.zeros(k + 1)
    pair_counts = np.zeros((k + 1, k + 1))
    move_counts = np.zeros((k, k))
    for m in maps:
        cc, pc = label_pair_counts(m.labels, k)
        cell_counts += cc
        pair_counts += pc
        move_counts += move_transition_counts(
            m.labels, resolution=m.resolution, n_classes=k, n_runs=tc.hmm_runs,
            step_min_m=tc.hmm_step_min_m, step_max_m=tc.hmm_step_max_m, rng=rng,
        )
    p_label, p_cond = statistics_from_counts(cell_counts, pair_counts)
    move = transitions_from_counts(move_counts)
    stay = stay_transitions(k)
    say(f"HMM: Move transitions by distance and evidence weights from walks in {len(maps)} maps")
    move_by_distance = learn_move_by_distance(maps, k, config, rng)
    kl_weight, hmm_report = learn_evidence_weights(maps, dl, classes, spec, zbar, move_by_distance or move,
                                                   stay, config, rng)
    t3 = time.perf_counter()
    train_rate = float(np.mean(np.argmax(z, axis=1) == y))
    provenance = {
        "topomap_version": __version__,
        "maps": [{"name": m.path.name, "resolution_m": m.resolution,
                  "cells": {c: int(n) for c, n in zip(classes, np.bincount(m.labels[m.labels >= 0], minlength=k))}}
                 for m in maps],
        "legend": legend.source,
        "samples": {c: int(n) for c, n in zip(classes, counts)},
        "class_priors": {c: float(p) for c, p in zip(classes, class_priors)},
        "seed": tc.seed,
        "settings": config.to_dict(),
        "boosting_report": report,
        "hmm_walks": hmm_report,
        "training_rate": train_rate,
    }
    seconds = {"scans_and_features": round(t1 - t0, 2), "boosting": round(t2 - t1, 2),
               "statistics": round(t3 - t2, 2)}
    model = Model(
        classes=classes,
        scan={"n_beams": config.scan.n_beams, "max_range_m": config.scan.max_range_m},
        sensor=sensor_from_config(config),
        features=spec,
        unknown_blocks_beams=config.map.unknown_blocks_beams,
        decision_list=dl,
        p_label=p_label,
        p_cond=p_cond,
        zbar=zbar,
        move=move,
        stay=stay,
        provenance=provenance,
        move_by_distance=move_by_distance,
        kl_weight=kl_weight,
    )
    if config.region_classes.train and model.sensor.full:
        # (A partial-sensor model serves ``track`` only: ``build`` casts full scans, so there are
        # no pipeline regions to learn from.)
        t4 = time.perf_counter()
        def held_out(without):
            # A decision list boosted on the samples of every map but ``without`` (indices).
            keep = [i for i in range(len(maps)) if i not in set(without)]
            return boost(np.concatenate([Xs[i] for i in keep]), np.concatenate([ys[i] for i in keep]))[0]

        clf = train_region_classes(maps, model, config, held_out=held_out, progress=say)
        seconds["region_classes"] = round(time.perf_counter() - t4, 2)
        provenance["region_classes"] = clf.report
        model = dataclasses.replace(model, region_classifier=clf, provenance=provenance)
    return model, {**provenance, "seconds": seconds}


def learn_move_by_distance(maps: list[LabelledMap], n_classes: int, config: Config, rng: np.random.Generator):
    """hmm.MoveByDistance from straight runs in every band of ``training.hmm_distance_edges_m``,
    ``training.hmm_distance_runs`` per map and band, pooled over the maps. A map too small for
    a band's runs adds nothing to it; a band no map could hold is left out (None if all are)."""
    from topomap.hmm import MoveByDistance, move_transition_counts, transitions_from_counts

    tc = config.training
    edges = np.asarray(tc.hmm_distance_edges_m, dtype=np.float64)
    counts = np.zeros((len(edges) - 1, n_classes, n_classes))
    for m in maps:
        for b, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
            try:
                counts[b] += move_transition_counts(m.labels, resolution=m.resolution, n_classes=n_classes,
                                                    n_runs=tc.hmm_distance_runs, step_min_m=lo, step_max_m=hi,
                                                    rng=rng, max_tries_per_run=20)
            except LabelError:
                continue  # runs of this length do not fit in the map
    keep = counts.sum(axis=(1, 2)) > 0
    if not keep.any():
        return None
    mids = 0.5 * (edges[:-1] + edges[1:])
    return MoveByDistance(mids[keep], np.stack([transitions_from_counts(c) for c in counts[keep]]))


def _walk_cells(m: LabelledMap, *, length_m: float, step_min_m: float, step_max_m: float, rng):
    """A random walk in a labelled map: positions (T, 2) in metres and the cells (rows, cols)."""
    from topomap.hmm import random_trajectory

    res = m.resolution
    H = m.labels.shape[0]
    xy = random_trajectory(m.free, resolution=res, to_world=lambda r, c: (c * res, (H - 1 - r) * res),
                           length_m=length_m, step_min_m=step_min_m, step_max_m=step_max_m, rng=rng)
    rows = np.rint(H - 1 - xy[:, 1] / res).astype(np.int64)
    cols = np.rint(xy[:, 0] / res).astype(np.int64)
    return xy, rows, cols


def trajectory_scans(free: np.ndarray, rows: np.ndarray, cols: np.ndarray, xy: np.ndarray, *, resolution: float,
                     sensor, rng: np.random.Generator | None = None, no_return: str = "max_range") -> np.ndarray:
    """Scans (T, sensor.n_beams) that ``sensor`` takes along a trajectory through free cells.

    A partial sensor faces the direction of travel (towards the next pose; the last pose keeps
    the previous heading), as a front laser on a robot that drives forwards; with ``rng`` the
    sensor's realism (noise, dropouts read as ``no_return`` says, short returns) is applied,
    without it the scans are exact.
    """
    from topomap.raycast import cast_scans

    ranges = cast_scans(~free, rows, cols, resolution=resolution, n_beams=sensor.n_cast, max_range=sensor.max_range_m)
    if not sensor.full:
        heading = np.zeros(len(xy))
        if len(xy) > 1:
            d = np.diff(xy, axis=0)
            heading[:-1] = np.arctan2(d[:, 1], d[:, 0])
            heading[-1] = heading[-2]
        beam = np.rint(np.degrees(heading) / sensor.step_deg).astype(np.int64) % sensor.n_cast
        ranges = sensor.sector(ranges, beam)
    if rng is not None and sensor.realistic:
        ranges = sensor.degrade(ranges, rng, no_return=no_return)
    return ranges


def learn_evidence_weights(maps: list[LabelledMap], dl, classes, spec, zbar, move, stay, config: Config,
                           rng: np.random.Generator):
    """hmm.EvidenceWeights: β per band of step lengths, learned on simulated walks.

    For each band of ``training.hmm_walk_step_edges_m``, one random walk of about
    ``training.hmm_walk_poses`` poses per map with steps uniform in the band; scans simulated at
    the poses by the configured sensor facing the direction of travel, with its realism
    (:func:`trajectory_scans`), classified by ``dl``; β is the candidate of
    ``training.hmm_kl_weights`` chosen by :func:`choose_evidence_weight` from the per-map changes
    of the rate by the HMM (the ``hmm:`` settings' stay_below_m and lag_m): filtering must not
    make any map worse by more than ``training.hmm_max_loss_points``, and must raise the mean.
    Placed at the band's mean step. Returns ``(EvidenceWeights or None, report)``; the report
    holds the rates per band and candidate.
    """
    from topomap.errors import TrajectoryError
    from topomap.features import compute_features
    from topomap.hmm import EvidenceWeights, filter_trajectory
    from topomap.sensor import sensor_from_config

    tc = config.training
    sensor = sensor_from_config(config)
    edges = np.asarray(tc.hmm_walk_step_edges_m, dtype=np.float64)
    candidates = tuple(float(b) for b in tc.hmm_kl_weights)
    dists, weights, report = [], [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        walks = []
        length_m = tc.hmm_walk_poses * 0.5 * (lo + hi)
        for m in maps:
            try:
                xy, rows, cols = _walk_cells(m, length_m=length_m, step_min_m=lo, step_max_m=hi, rng=rng)
            except (TrajectoryError, ValueError):
                continue  # no room for such a walk
            scans = trajectory_scans(m.free, rows, cols, xy, resolution=m.resolution, sensor=sensor, rng=rng,
                                     no_return=config.track.no_return)
            walks.append((xy, dl.histogram(compute_features(scans, spec=spec), classes=classes), m.labels[rows, cols]))
        if not walks:
            continue
        raw = np.array([np.mean(np.argmax(z, axis=1) == t) for _xy, z, t in walks])
        rates = np.array([[np.mean(np.argmax(filter_trajectory(
            z, xy, zbar=zbar, move=move, stay=stay, stay_below_m=config.hmm.stay_below_m, kl_weight=beta,
            lag_m=config.hmm.lag_m), axis=1) == t) for xy, z, t in walks] for beta in candidates])
        gain = rates - raw[None, :]
        best = choose_evidence_weight(gain, loss_weight=tc.hmm_loss_weight, max_loss=tc.hmm_max_loss_points / 100.0,
                                      max_losing_share=tc.hmm_max_losing_share)
        dists.append(0.5 * (lo + hi))
        weights.append(candidates[best])
        report.append({"step_m": [float(lo), float(hi)], "walks": len(walks),
                       "poses": int(sum(len(t) for _xy, _z, t in walks)), "raw_rate": float(raw.mean()),
                       "hmm_rates": {f"{b:g}": float(r) for b, r in zip(candidates, rates.mean(axis=1))},
                       "worst_map_gain": {f"{b:g}": float(g) for b, g in zip(candidates, gain.min(axis=1))},
                       "maps_losing": {f"{b:g}": int(n) for b, n in
                                       zip(candidates, np.sum(gain < -tc.hmm_max_loss_points / 100.0 - 1e-12, axis=1))},
                       "kl_weight": candidates[best]})
    return (EvidenceWeights(dists, weights) if dists else None), report


def choose_evidence_weight(gain: np.ndarray, *, loss_weight: float, max_loss: float,
                           max_losing_share: float = 0.0) -> int:
    """Index of the β candidate to keep, from the per-map changes of the rate by the HMM.

    ``gain[c, m]`` is the change (a fraction) of map m's per-pose rate with candidate c. A
    candidate is admissible when at most ``max_losing_share`` of the maps lose more than
    ``max_loss``; if none is, the candidates with the fewest such maps are. Among the
    admissible ones the best score wins: the mean over the maps of the gain, a loss counting
    ``loss_weight`` times (the first candidate on ties).
    """
    gain = np.asarray(gain, dtype=np.float64)
    losing = np.sum(gain < -max_loss - 1e-12, axis=1)
    ok = losing <= max_losing_share * gain.shape[1]
    if not ok.any():
        ok = losing == losing.min()
    score = np.where(gain >= 0, gain, loss_weight * gain).mean(axis=1)
    return int(np.argmax(np.where(ok, score, -np.inf)))


def refit_hmm(model, maps: list[LabelledMap], config: Config, *, decision_list=None, seed: int | None = None):
    """The model with its classifier-dependent HMM statistics learned again on ``maps``.

    z̄(l) (``training.hmm_observations`` scans per class, simulated in the maps) and the
    evidence weights β(d) depend on the classifier; the Move transitions do not and are kept.
    ``decision_list`` replaces the model's classifier first (e.g. one with fewer weak
    classifiers, benchmarks/hmm.py's Figure 1.11). Returns a new Model.
    """
    import dataclasses

    dl = model.decision_list if decision_list is None else decision_list
    k = len(model.classes)
    rng = np.random.default_rng(config.training.seed if seed is None else seed)
    picks = stratified_samples(maps, k, config.training.hmm_observations * k, rng, sampling="equal")
    zs, ys = [], []
    for m, (rows, cols, cls) in zip(maps, picks):
        if len(rows):
            X = map_features(m.free, rows, cols, resolution=m.resolution, config=config, spec=model.features, rng=rng)
            zs.append(dl.histogram(X, classes=model.classes))
            ys.append(cls)
    z, y = np.concatenate(zs), np.concatenate(ys)
    zbar = np.stack([z[y == c].mean(axis=0) for c in range(k)])
    zbar /= zbar.sum(axis=1, keepdims=True)
    move = model.move if model.move_by_distance is None else model.move_by_distance
    kl_weight, _report = learn_evidence_weights(maps, dl, model.classes, model.features, zbar, move, model.stay,
                                                config, rng)
    return dataclasses.replace(model, decision_list=dl, zbar=zbar, kl_weight=kl_weight)
def region_samples(m: LabelledMap, model, config: Config):
    """One labelled map through the whole pipeline with ``model`` (no region step): region
    features ``X (n, F)``, targets ``y (n,)`` (majority true non-doorway class, −1 for none)
    and weights (cells) of its non-doorway regions, and the rates before the region step.

    The map's free space is its labelled cells (everything else a wall), as in training."""
    from topomap.grid import FREE, OCCUPIED, grid_from_state
    from topomap.pipeline import build
    from topomap.region_classes import DOOR_CLASS, region_features, region_targets

    state = np.where(m.free, FREE, OCCUPIED).astype(np.uint8)
    grid = grid_from_state(state, resolution=m.resolution, source=str(m.path))
    off = dataclasses.replace(config, region_classes=dataclasses.replace(config.region_classes, enabled=False))
    r = build(grid, model, off)
    X = region_features(r.regions, r.z, classes=model.classes, resolution=m.resolution)
    y = region_targets(r.regions, m.labels, classes=model.classes)
    door = model.classes.index(DOOR_CLASS) if DOOR_CLASS in model.classes else -1
    keep = (np.asarray(r.regions.label) != door) & (y >= 0)
    rate = float(np.mean(r.labels[m.free] == m.labels[m.free]))
    return X[keep], y[keep], r.regions.n_cells[keep].astype(np.float64), rate


def region_folds(n_maps: int, config: Config) -> list[np.ndarray]:
    """The training maps whose regions teach the region classes, as lists of map indices
    whose cell votes come from one decision list (:func:`train_region_classes`).

    With ``region_classes.max_maps`` below the number of maps, the maps drawn (with
    ``training.seed``) are one fold: their votes come from a decision list boosted on the
    other maps. Otherwise (all maps) two random halves, each voted on by the other's list.
    Without ``region_classes.cross_fit``, one fold of the maps drawn (votes of the model itself)."""
    rc = config.region_classes
    rng = np.random.default_rng([config.training.seed, 19])
    if 0 < rc.max_maps < n_maps:
        return [np.sort(rng.choice(n_maps, rc.max_maps, replace=False))]
    if not rc.cross_fit or n_maps < 2:
        return [np.arange(n_maps)]
    perm = rng.permutation(n_maps)
    return [np.sort(perm[: n_maps // 2]), np.sort(perm[n_maps // 2:])]


def train_region_classes(maps: list[LabelledMap], model, config: Config, *, held_out=None,
                         progress: Callable[[str], None] | None = None):
    """Learn the region classes (issue 19) from the pipeline's own regions on ``maps``.

    Every map is built (relaxation, correction, geometric doors), so the training regions
    carry the errors the step must fix; each non-doorway region is one sample, its target the
    majority true class of its cells, its weight its cell count. With
    ``region_classes.cross_fit`` and ``held_out`` (a function: map indices -> a decision list
    boosted without those maps), a map's cell votes come from a classifier that never saw it,
    as noisy as on a new building: votes of the model that was trained on the same map are
    too clean, and the step would learn to trust them (:func:`region_folds`).
    """
    import dataclasses as dc

    from topomap.region_classes import fit_region_classifier

    say = progress or (lambda _m: None)
    rc = config.region_classes
    folds = region_folds(len(maps), config)
    n_used = sum(len(f) for f in folds)
    if n_used < len(maps):
        say(f"region classes: learning from {n_used} of the training maps (region_classes.max_maps)")
    Xs, ys, ws, gs, rates = [], [], [], [], []
    held = bool(rc.cross_fit and held_out is not None)
    for fold in folds:
        voter = model
        if held and len(fold) < len(maps):
            say(f"region classes: cell votes from a decision list boosted without these {len(fold)} maps")
            voter = dc.replace(model, decision_list=held_out(fold.tolist()))
        for i in fold.tolist():
            m = maps[i]
            X, y, w, rate = region_samples(m, voter, config)
            say(f"{m.path}: {len(y)} regions for the region classes (per-cell rate before them {100 * rate:.1f} %)")
            Xs.append(X)
            ys.append(y)
            ws.append(w)
            gs.append(np.full(len(y), i, dtype=np.int64))
            rates.append(rate)
    X, y, w, g = np.concatenate(Xs), np.concatenate(ys), np.concatenate(ws), np.concatenate(gs)
    clf = fit_region_classifier(X, y, w, classes=model.classes, n_rounds=rc.n_rounds, weighting=rc.weighting,
                                keep_margin=rc.keep_margin, groups=g, n_bags=rc.n_bags, features=rc.features,
                                seed=[config.training.seed, 19, 1])
    report = dict(clf.report, rate_before_cells_mean=float(np.mean(rates)),
                  vote_folds=[[maps[i].path.name for i in f.tolist()] for f in folds],
                  votes="held_out" if held and all(len(f) < len(maps) for f in folds) else "model")
    say(f"region classes: {report['regions']} regions, training rate {100 * report['training_rate_cells']:.1f} % "
        f"of their cells (before: {100 * report['rate_before_cells_mean']:.1f} % of all cells, mean over maps)")
    return dataclasses.replace(clf, report=report)
