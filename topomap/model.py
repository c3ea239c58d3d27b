"""The model file: everything training learned, as versioned JSON (DESIGN §6).

Layout (schema version 1)::

    {"format": "topomap-model", "schema_version": 1,
     "classes": ["room", "corridor", "doorway"],
     "settings": {"scan": {...}, "features": {...}, "unknown_blocks_beams": true,
                  "sensor": {...}},                # sensor.Sensor.to_dict(); absent in older
                                                   # files = the 360° sensor of settings.scan
     "decision_list": {...},                       # boosting.DecisionList.to_dict()
     "label_statistics": {"labels": [..., "wall"], "p": [L], "p_cond": [[L×L]]},
     "hmm": {"zbar": [[K×K]], "move": [[K×K]], "stay": [[K×K]],
             "move_by_distance": {"distances_m": [B], "matrices": [[[B×K×K]]]},   # optional
             "kl_weight": {"distances_m": [W], "weights": [W]}},                  # optional
     "region_classes": {...},                      # optional: region_classes.RegionClassifier
     "provenance": {...}}                          # maps, counts, rates, version, seed

``region_classes`` is optional (models without it load and build as before, with no region
step), so the schema version stays 1.

Loading validates every field and raises ModelError with the file and the problem.
``hmm.move_by_distance`` and ``hmm.kl_weight`` (the distance-dependent Move transitions and the
evidence weight β(d), hmm.MoveByDistance / hmm.EvidenceWeights) are optional: a model written
without them filters with the single ``move`` matrix for every step and β = 1, as before.
Never pickle.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from topomap.errors import ModelError, TopomapError

FORMAT = "topomap-model"
SCHEMA_VERSION = 1


@dataclass(frozen=True, eq=False)
class Model:
    """A trained topomap model.

    ``classes`` are in canonical order (the legend's); ``decision_list`` holds its own
    decision order. ``p_label (L,)`` and ``p_cond (L, L)`` (``p_cond[l, l']`` =
    p(l | l')) are over classes + wall; ``zbar (K, K)`` row l = mean histogram of class l;
    ``move`` and ``stay`` are row-stochastic (K, K) transition matrices; ``move_by_distance``
    (hmm.MoveByDistance) and ``kl_weight`` (hmm.EvidenceWeights), when present, make the
    filter depend on the distance between poses (:meth:`hmm_belief`).
    """

    classes: tuple[str, ...]
    scan: dict[str, Any]
    features: Any  # topomap.features.FeatureSpec
    unknown_blocks_beams: bool
    decision_list: Any  # topomap.boosting.DecisionList
    p_label: np.ndarray
    p_cond: np.ndarray
    zbar: np.ndarray
    move: np.ndarray
    stay: np.ndarray
    provenance: dict[str, Any] = field(default_factory=dict)
    sensor: Any = None  # topomap.sensor.Sensor; None = the 360° sensor of ``scan``
    move_by_distance: Any = None  # topomap.hmm.MoveByDistance or None
    kl_weight: Any = None  # topomap.hmm.EvidenceWeights or None
    region_classifier: Any = None  # topomap.region_classes.RegionClassifier, or None

    def __post_init__(self) -> None:
        if self.sensor is None:
            from topomap.sensor import Sensor

            object.__setattr__(self, "sensor", Sensor(step_deg=360.0 / int(self.scan["n_beams"]),
                                                      max_range_m=float(self.scan["max_range_m"])))

    @property
    def labels(self) -> tuple[str, ...]:
        """Relaxation labels: the classes and wall."""
        return (*self.classes, "wall")

    def histogram(self, X: np.ndarray) -> np.ndarray:
        """Class histograms z (N, K) in canonical class order (eq. 1.5)."""
        return self.decision_list.histogram(X, classes=self.classes)

    def hmm_belief(self, z: np.ndarray, xy: np.ndarray, settings) -> np.ndarray:
        """Bel(l_t) (T, K) of histograms ``z`` at positions ``xy`` (metres) with this model's
        HMM statistics and the ``hmm:`` settings (stay_below_m, lag_m, cap_evidence_per_metre);
        hmm.filter_trajectory."""
        from topomap.hmm import filter_trajectory

        return filter_trajectory(
            z, xy, zbar=self.zbar, stay=self.stay,
            move=self.move if self.move_by_distance is None else self.move_by_distance,
            kl_weight=1.0 if self.kl_weight is None else self.kl_weight,
            stay_below_m=settings.stay_below_m, lag_m=settings.lag_m,
            cap_evidence=settings.cap_evidence_per_metre,
        )

    def to_dict(self) -> dict[str, Any]:
        hmm = {"zbar": _floats(self.zbar), "move": _floats(self.move), "stay": _floats(self.stay)}
        if self.move_by_distance is not None:
            hmm["move_by_distance"] = self.move_by_distance.to_dict()
        if self.kl_weight is not None:
            hmm["kl_weight"] = self.kl_weight.to_dict()
        return {
            "format": FORMAT,
            "schema_version": SCHEMA_VERSION,
            "classes": list(self.classes),
            "settings": {
                "scan": dict(self.scan),
                "features": self.features.to_dict(),
                "unknown_blocks_beams": bool(self.unknown_blocks_beams),
                "sensor": self.sensor.to_dict(),
            },
            "decision_list": self.decision_list.to_dict(),
            "label_statistics": {
                "labels": list(self.labels),
                "p": _floats(self.p_label),
                "p_cond": _floats(self.p_cond),
            },
            "hmm": hmm,
            **({"region_classes": self.region_classifier.to_dict()} if self.region_classifier is not None else {}),
            "provenance": self.provenance,
        }

    def to_bytes(self) -> bytes:
        return (json.dumps(self.to_dict(), indent=1, sort_keys=True, allow_nan=False) + "\n").encode()

    def check_settings(self, config, *, where: str) -> None:
        """Refuse to run with scan, sensor or feature settings (of a Config) other than the
        trained ones. ``build`` simulates the settings' sensor at every cell, so it needs a
        model of the same (by default 360°) sensor; the message names both sensors."""
        from topomap.features import spec_from_config
        from topomap.sensor import sensor_from_config


        n_beams, max_range_m = config.scan.n_beams, config.scan.max_range_m
        unknown_blocks_beams = config.map.unknown_blocks_beams
        features = spec_from_config(config)
        if int(self.scan["n_beams"]) != n_beams or float(self.scan["max_range_m"]) != max_range_m:
            raise ModelError(
                f"{where}: trained with scans of {self.scan['n_beams']} beams, max range "
                f"{self.scan['max_range_m']} m, but the settings ask for {n_beams} beams, {max_range_m} m"
            )
        self.sensor.check_serves(sensor_from_config(config), mine=f"{where}: the model",
                                 theirs="the settings")
        if bool(unknown_blocks_beams) != self.unknown_blocks_beams:
            raise ModelError(
                f"{where}: trained with map.unknown_blocks_beams={self.unknown_blocks_beams}, "
                f"the settings say {unknown_blocks_beams}"
            )
        try:
            self.features.check_compatible(features)
        except TopomapError as exc:
            raise ModelError(f"{where}: {exc}") from None


def _floats(a) -> list:
    return np.asarray(a, dtype=np.float64).tolist()


def _need(d: dict, key: str, kind, where: str, ctx: str):
    if not isinstance(d, dict):
        raise ModelError(f"{where}: {ctx or 'the model'} must be an object")
    if key not in d:
        raise ModelError(f"{where}: missing field {ctx + '.' if ctx else ''}{key}")
    value = d[key]
    if kind is not None and (not isinstance(value, kind) or isinstance(value, bool) and kind is not bool):
        raise ModelError(f"{where}: field {ctx + '.' if ctx else ''}{key} has the wrong type")
    return value


def _matrix(value, shape: tuple[int, ...], where: str, name: str, *, stochastic: bool = False,
            sum_axis: int = -1, positive: bool = False) -> np.ndarray:
    """A float64 array of ``shape`` from JSON; ``stochastic``: sums to 1 along ``sum_axis``;
    ``positive``: every entry in (0, 1] (probabilities relaxation divides by)."""
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise ModelError(f"{where}: {name} must be an array of numbers") from None
    if a.shape != shape:
        raise ModelError(f"{where}: {name} has shape {a.shape}, expected {shape}")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ModelError(f"{where}: {name} must hold finite non-negative numbers")
    if positive and not (np.all(a > 0) and np.all(a <= 1)):
        raise ModelError(f"{where}: {name} must hold probabilities in (0, 1]")
    if stochastic:
        sums = a.sum(axis=sum_axis)
        if not np.allclose(sums, 1.0, atol=1e-6):
            what = "rows" if sum_axis in (-1, a.ndim - 1) and a.ndim > 1 else "columns" if a.ndim > 1 else "entries"
            raise ModelError(f"{where}: the {what} of {name} must sum to 1")
    return a


def model_from_dict(d: Any, *, where: str) -> Model:
    """Validate a parsed model document and build the Model."""
    from topomap.boosting import DecisionList
    from topomap.features import FeatureSpec

    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ModelError(f"{where}: not a topomap model file")
    version = d.get("schema_version")
    if version != SCHEMA_VERSION:
        raise ModelError(
            f"{where}: model schema version {version!r}, this topomap reads version {SCHEMA_VERSION}; "
            f"retrain the model with this version"
        )
    classes = _need(d, "classes", list, where, "")
    if len(classes) < 2 or not all(isinstance(c, str) and c for c in classes) or len(set(classes)) != len(classes):
        raise ModelError(f"{where}: classes must be at least two distinct names")
    if "wall" in classes:
        raise ModelError(f"{where}: 'wall' cannot be a class")
    k = len(classes)
    settings = _need(d, "settings", dict, where, "")
    scan = _need(settings, "scan", dict, where, "settings")
    n_beams = _need(scan, "n_beams", int, where, "settings.scan")
    max_range = _need(scan, "max_range_m", (int, float), where, "settings.scan")
    if n_beams < 3 or not (isinstance(max_range, (int, float)) and math.isfinite(max_range) and max_range > 0):
        raise ModelError(f"{where}: settings.scan must have n_beams >= 3 and max_range_m > 0")
    ubb = _need(settings, "unknown_blocks_beams", bool, where, "settings")
    try:
        features = FeatureSpec.from_dict(_need(settings, "features", dict, where, "settings"))
        dl = DecisionList.from_dict(_need(d, "decision_list", dict, where, ""))
    except TopomapError as exc:
        raise ModelError(f"{where}: {exc}") from None
    from topomap.sensor import Sensor

    if "sensor" in settings:
        sensor = Sensor.from_dict(settings["sensor"], where=where)
    else:  # written before sensors were recorded: a 360° scanner
        try:
            sensor = Sensor(step_deg=360.0 / n_beams, max_range_m=max_range)
        except TopomapError as exc:
            raise ModelError(f"{where}: {exc}") from None
    if (sensor.n_cast != n_beams or not math.isclose(sensor.max_range_m, max_range, rel_tol=1e-9)
            or features.n_beams != sensor.n_beams or not math.isclose(features.fov_deg, sensor.fov_deg)
            or not math.isclose(features.max_range_m, max_range, rel_tol=1e-9)):
        raise ModelError(
            f"{where}: settings.features ({features.n_beams} beams over {features.fov_deg:g}°, "
            f"{features.max_range_m:g} m) disagree with settings.scan ({n_beams} beams, {max_range:g} m) or "
            f"settings.sensor ({sensor.describe()}); the file was edited or is corrupt"
        )
    if sorted(dl.classes) != sorted(classes):
        raise ModelError(f"{where}: decision_list classes {list(dl.classes)} differ from classes {classes}")
    n_features = len(features.names)
    used = [int(f) for b in dl.boosts for f in np.asarray(b.feature).tolist()]
    if any(f < 0 or f >= n_features for f in used):
        raise ModelError(f"{where}: decision_list uses a feature index outside 0..{n_features - 1}")
    stats = _need(d, "label_statistics", dict, where, "")
    labels = _need(stats, "labels", list, where, "label_statistics")
    if labels != [*classes, "wall"]:
        raise ModelError(f"{where}: label_statistics.labels must be the classes followed by wall")
    p = _matrix(stats.get("p"), (k + 1,), where, "label_statistics.p", stochastic=True, positive=True)
    # p_cond[l, l2] = p(l | l2): each column is a distribution (relaxation.statistics_from_counts).
    p_cond = _matrix(stats.get("p_cond"), (k + 1, k + 1), where, "label_statistics.p_cond",
                     stochastic=True, sum_axis=0, positive=True)
    hmm = _need(d, "hmm", dict, where, "")
    zbar = _matrix(hmm.get("zbar"), (k, k), where, "hmm.zbar", stochastic=True)
    move = _matrix(hmm.get("move"), (k, k), where, "hmm.move", stochastic=True)
    stay = _matrix(hmm.get("stay"), (k, k), where, "hmm.stay", stochastic=True)
    move_by_distance = _move_by_distance(hmm.get("move_by_distance"), k, where)
    kl_weight = _kl_weight(hmm.get("kl_weight"), where)
    provenance = d.get("provenance", {})
    if not isinstance(provenance, dict):
        raise ModelError(f"{where}: provenance must be an object")
    region_classifier = None
    if d.get("region_classes") is not None:
        from topomap.region_classes import RegionClassifier

        region_classifier = RegionClassifier.from_dict(d["region_classes"], classes=classes, where=where)
    return Model(
        classes=tuple(classes),
        scan={"n_beams": int(n_beams), "max_range_m": float(max_range)},
        features=features,
        unknown_blocks_beams=ubb,
        decision_list=dl,
        p_label=p,
        p_cond=p_cond,
        zbar=zbar,
        move=move,
        stay=stay,
        provenance=provenance,
        sensor=sensor,
        move_by_distance=move_by_distance,
        kl_weight=kl_weight,
        region_classifier=region_classifier,
    )


def _distances(d: dict, where: str, name: str) -> np.ndarray:
    dist = d.get("distances_m")
    if not isinstance(dist, list) or not dist:
        raise ModelError(f"{where}: {name}.distances_m must be a non-empty list")
    a = _matrix(dist, (len(dist),), where, f"{name}.distances_m")
    if a[0] <= 0 or np.any(np.diff(a) <= 0):
        raise ModelError(f"{where}: {name}.distances_m must increase and be > 0")
    return a


def _move_by_distance(d: Any, k: int, where: str):
    """hmm.move_by_distance (optional): distances_m (B,) and matrices (B, K, K)."""
    from topomap.hmm import MoveByDistance

    if d is None:
        return None
    name = "hmm.move_by_distance"
    if not isinstance(d, dict):
        raise ModelError(f"{where}: {name} must be an object")
    dist = _distances(d, where, name)
    mats = _matrix(d.get("matrices"), (len(dist), k, k), where, f"{name}.matrices", stochastic=True)
    return MoveByDistance(dist, mats)


def _kl_weight(d: Any, where: str):
    """hmm.kl_weight (optional): distances_m (W,) and weights (W,) >= 0."""
    from topomap.hmm import EvidenceWeights

    if d is None:
        return None
    name = "hmm.kl_weight"
    if not isinstance(d, dict):
        raise ModelError(f"{where}: {name} must be an object")
    dist = _distances(d, where, name)
    w = _matrix(d.get("weights"), (len(dist),), where, f"{name}.weights")
    return EvidenceWeights(dist, w)


#: The models shipped in the package (``topomap/data/``), by the sensor they serve: ``"360"`` the
#: default model (exact 360° scans, as ``build`` casts them in a map), ``"laser"`` a real 360°
#: laser (trained with range noise, dropouts and short returns; ``track`` on recorded scans),
#: ``"180"`` a real 180° front laser (the same realism).
SHIPPED_MODELS = {"360": "default_model.json", "laser": "default_model_laser.json", "180": "default_model_180.json"}

#: How messages name each shipped model.
SHIPPED_NAMES = {"360": "default model", "laser": "shipped real-laser 360° model", "180": "shipped 180° model"}


def load_shipped_model(name: str) -> Model:
    """One of :data:`SHIPPED_MODELS`."""
    if name == "360":
        return load_model(None)
    res = resources.files("topomap").joinpath(f"data/{SHIPPED_MODELS[name]}")
    where = SHIPPED_NAMES[name]
    try:
        text = res.read_text(encoding="utf-8")
    except (OSError, FileNotFoundError):
        raise ModelError(f"the {where} is missing from the package; run `make model-{name}`") from None
    return model_from_dict(json.loads(text), where=where)


def load_model(path: str | Path | None = None) -> Model:
    """Read and validate a model file; ``None`` loads the default model shipped with topomap."""
    if path is None:
        res = resources.files("topomap").joinpath("data/default_model.json")
        where = "default model"
        try:
            text = res.read_text(encoding="utf-8")
        except (OSError, FileNotFoundError):
            raise ModelError("the default model is missing from the package; run `make model`") from None
    else:
        path = Path(path)
        where = str(path)
        if path.is_dir():
            raise ModelError(f"{path}: is a folder, expected a model file")
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ModelError(f"{path}: model file does not exist") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ModelError(f"{path}: cannot read model ({exc.__class__.__name__})") from None
    try:
        doc = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ModelError(f"{where}: not valid JSON ({getattr(exc, 'msg', 'too deeply nested')})") from None
    return model_from_dict(doc, where=where)
