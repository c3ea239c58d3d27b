"""Settings: one frozen dataclass per stage, loaded from YAML and validated once.

The defaults are ``configs/default.yaml``, shipped in the package as
``topomap/data/default.yaml`` (a link to it in the source tree) and read from there
(:func:`default_config`); the dataclasses
below hold the same values (a test checks that the three agree), so ``Config()`` is the
defaults too. A user overrides them with ``--config CFG``
(a YAML file with the same shape, any subset of keys) and ``--set section.key=value``.
Every model and every output records the settings it was made with.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from topomap.errors import ConfigError, SettingError


@dataclass(frozen=True)
class MapSettings:
    """How maps are read."""

    max_cells: int = 50_000_000  # largest map accepted, in cells (width × height)
    unknown_blocks_beams: bool = True  # unknown cells stop simulated beams like walls
    robot_radius_m: float = 0.2  # places are the free space a disc of this radius reaches (m)
    min_place_area_m2: float = 1.0  # a reachable component smaller than this is no place (m²)
    clutter_max_diameter_m: float = 0.7  # free-standing objects this small: transparent to scans (m)
    # build in the frame of the walls: off | auto (when clearly off the axes) | the walls' direction (degrees)
    align: str | float = "off"
    align_min_deg: float = 2.0  # auto: resample only when the walls run more than this off the axes (°)


@dataclass(frozen=True)
class ScanSettings:
    """Simulated laser scans (DESIGN §2)."""

    n_beams: int = 360  # beams per 360° scan
    max_range_m: float = 30.0  # beams longer than this are cut here (metres)
    block_size: int = 16384  # scans simulated at once (bounds memory)
    exact: bool = False  # cast and classify every free cell (false: a refined coarse lattice)
    lattice_spacing_m: float = 0.2  # the coarse lattice: every 2^L-th cell, 2^L cells at most this (m)
    lattice_margin: float = 0.1  # a cell is filled from lattice neighbours whose class wins by this


@dataclass(frozen=True)
class SensorSettings:
    """The laser a model serves (DESIGN §9, topomap/sensor.py); the step is 360°/scan.n_beams."""

    fov_deg: float = 360.0  # field of view (degrees); below 360 a front laser centred on the heading
    beam_order: str = "ccw"  # ccw | cw: order of the beams in a recorded scan


@dataclass(frozen=True)
class FeatureSettings:
    """Parameters of the parameterised feature families (DESIGN §3)."""

    clip_thresholds_m: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0)
    gap_thresholds_m: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0)
    relative_gap_taus: tuple[float, ...] = (0.5, 0.75)


@dataclass(frozen=True)
class BoostingSettings:
    """AdaBoost and the decision list (DESIGN §4–§5)."""

    n_rounds: int = 200  # T, weak classifiers per binary classifier
    order: str = "exhaustive"  # exhaustive | heuristic
    validation_fraction: float = 0.2  # share of samples held out to choose the order
    weak: tuple[str, ...] = ("threshold", "interval")
    order_rate: str = "cells"  # rate that picks the order: samples | cells (reweighted to p(l))
    prior_correction: bool = False  # add ½ ln(p(c_k) / p(later classes)) to each score F_k


@dataclass(frozen=True)
class TrainingSettings:
    """Samples and statistics taken from labelled maps (DESIGN §6, §9)."""

    n_samples: int = 100_000  # training samples in all, stratified over the classes
    sampling: str = "proportional"  # equal (n/K per class) | proportional (to the cell counts)
    min_class_share: float = 0.05  # proportional: every class gets at least this share of samples
    seed: int = 0
    noise_std_m: float = 0.0  # Gaussian range noise on training scans (metres)
    dropout_prob: float = 0.0  # share of training beams with no return (read as track.no_return reads them)
    short_return_prob: float = 0.0  # share of training beams stopped early by people or clutter
    short_return_mean_m: float = 1.0  # mean of their exponential distance (metres), cut at the true range
    hmm_observations: int = 50  # h: observations per class averaged into z̄(l)
    hmm_runs: int = 1000  # simulated moves per map for the Move transition matrix
    hmm_step_min_m: float = 0.2
    hmm_step_max_m: float = 0.5
    # Move by distance: simulated runs per map in each band of run lengths (edges, metres)
    hmm_distance_edges_m: tuple[float, ...] = (0.05, 0.15, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0)
    hmm_distance_runs: int = 500
    # Evidence weight β(d): random walks per map with steps in each band (edges, metres)
    hmm_walk_step_edges_m: tuple[float, ...] = (0.05, 0.2, 0.5, 1.5)
    hmm_walk_poses: int = 300  # poses of each walk
    hmm_loss_weight: float = 3.0  # choosing β, a map's loss of rate counts this many times a gain
    # β must keep every training map within hmm_max_loss_points of its raw rate (all but a share
    # hmm_max_losing_share of the maps); among those candidates the best score wins
    hmm_max_loss_points: float = 1.0
    hmm_max_losing_share: float = 0.0
    hmm_kl_weights: tuple[float, ...] = (0.2, 0.3, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0, 5.0)  # candidates for β


@dataclass(frozen=True)
class RelaxationSettings:
    """Probabilistic relaxation labelling (DESIGN §7)."""

    iterations: int = 50  # at most this many updates
    tolerance: float = 1e-4  # stop when no probability changes by more than this
    freeze: float = 1e-6  # cells whose neighbourhood changed less than this stop being updated (0: off)


@dataclass(frozen=True)
class RegionSettings:
    """Correction of small regions (DESIGN §8)."""

    min_room_area_m2: float = 1.0  # smaller room/corridor regions take a neighbour's label
    min_door_area_m2: float = 0.1  # smaller doorway regions do the same
    max_door_area_m2: float = 3.0  # larger doorway regions are clutter, not doors (0: no bound)
    max_enclosed_area_m2: float = 5.0  # smaller pockets open to one non-door neighbour join it (0: off)
    open_border_m: float = 1.4  # ... also when open to it along more than this, wider than a door (m; 0: off)
    join_enclosed_corridors: bool = True  # a corridor piece leading only into one room joins it
    corridor_open_share: float = 0.25  # ... also when open to it along more than this share of its outline
    join_corridor_bands: bool = True  # a corridor band across a room (only larger rooms beside it) joins it


@dataclass(frozen=True)
class RegionClassSettings:
    """Region-level place classes (issue 19): a region's class from its votes and its shape."""

    enabled: bool = True  # build: apply the model's region classifier (when the model has one)
    train: bool = True  # train: learn it (runs the pipeline on every training map)
    n_rounds: int = 100  # T of each region classifier
    max_maps: int = 0  # train: learn from at most this many training maps, drawn at random (0: all)
    cross_fit: bool = True  # train: those maps' cell votes from a decision list boosted without them
    weighting: str = "cells"  # train: region weights: cells | balanced (each class the same total)
    keep_margin: float = 0.0  # train: a region keeps its label unless another class scores this much more
    n_bags: int = 0  # train: each classifier the mean of this many, fit on bootstrap resamples of the buildings (0: one)
    features: str = "all"  # train: all | region (without the features that describe the whole building)
    merge: bool = False  # build: regions of one class that touch after the step become one (else each stays a node)
    merge_open_m: float = 1.4  # build, merge false: a strip open to larger regions of its class joins
    # those it shares more than this border with (m; 0: off) ...
    merge_open_share: float = 0.667  # ... when that open border is more than this share of its outline


@dataclass(frozen=True)
class DoorSettings:
    """Geometric door detection between spaces the classifier joined (topomap's addition)."""

    enabled: bool = True
    min_width_m: float = 0.6  # clear width of a door opening, between its jambs
    max_width_m: float = 1.4
    max_depth_m: float = 0.5  # each side must open within this (wall + frame thickness)
    open_margin_m: float = 0.5  # "opens": the free run along the line grows by this much
    min_jamb_m: float = 0.5  # the wall goes on at least this far beyond each end
    band_m: float = 0.15  # door lines are thickened by this much on both sides
    min_side_area_m2: float = 4.0  # a door must separate two spaces at least this large
    n_directions: int = 0  # 0: any (along the nearest wall); 2 (0°, 90°) or 4 (also 45°, 135°)
    robot_sides: bool = True  # the two spaces are where the robot's disc (map.robot_radius_m) goes
    drop_one_sided: bool = True  # a doorway region with one space and one class on all its sides is no door


@dataclass(frozen=True)
class HmmSettings:
    """Trajectory filtering (DESIGN §9)."""

    stay_below_m: float = 0.05  # a step shorter than this is the action Stay
    lag_m: float = 1.0  # a pose's label also uses the observations this far further on (m; 0: filter)
    cap_evidence_per_metre: bool = True  # a metre of path counts at most as much evidence as a metre
    # at the model's longest learned spacing (scans closer together repeat their errors)


@dataclass(frozen=True)
class TrackSettings:
    """Recorded scans for ``topomap track`` (CARMEN logs, ROS bags)."""

    max_pose_gap_s: float = 0.5  # a scan takes the pose interpolated between poses at most this far in time,
    # else the nearest one within it; farther from every pose is an error (seconds)
    map_frame: str = "map"  # ROS: the frame poses are wanted in (/tf chains from it to the laser)
    no_return: str = "interpolate"  # interpolate | max_range: a recorded beam with no return (glass,
    # black or grazing surfaces) reads as its neighbours interpolated along the scan, or as the max range


@dataclass(frozen=True)
class Config:
    """All settings."""

    map: MapSettings = field(default_factory=MapSettings)
    scan: ScanSettings = field(default_factory=ScanSettings)
    sensor: SensorSettings = field(default_factory=SensorSettings)
    features: FeatureSettings = field(default_factory=FeatureSettings)
    boosting: BoostingSettings = field(default_factory=BoostingSettings)
    training: TrainingSettings = field(default_factory=TrainingSettings)
    relaxation: RelaxationSettings = field(default_factory=RelaxationSettings)
    regions: RegionSettings = field(default_factory=RegionSettings)
    doors: DoorSettings = field(default_factory=DoorSettings)
    region_classes: RegionClassSettings = field(default_factory=RegionClassSettings)
    hmm: HmmSettings = field(default_factory=HmmSettings)
    track: TrackSettings = field(default_factory=TrackSettings)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Plain, JSON-able nested dict (tuples become lists)."""
        out: dict[str, dict[str, Any]] = {}
        for f in dataclasses.fields(self):
            section = getattr(self, f.name)
            out[f.name] = {
                k: list(v) if isinstance(v, tuple) else v
                for k, v in dataclasses.asdict(section).items()
            }
        return out


_CHOICES = {
    ("boosting", "order"): ("exhaustive", "heuristic"),
    ("boosting", "order_rate"): ("samples", "cells"),
    ("training", "sampling"): ("equal", "proportional"),
    ("sensor", "beam_order"): ("ccw", "cw"),
    ("track", "no_return"): ("interpolate", "max_range"),
    ("region_classes", "weighting"): ("cells", "balanced"),
    ("region_classes", "features"): ("all", "region"),
}
_POSITIVE = {
    ("map", "max_cells"),
    ("scan", "n_beams"),
    ("scan", "max_range_m"),
    ("scan", "block_size"),
    ("boosting", "n_rounds"),
    ("training", "n_samples"),
    ("training", "hmm_observations"),
    ("training", "hmm_runs"),
    ("training", "hmm_step_min_m"),
    ("training", "hmm_step_max_m"),
    ("training", "short_return_mean_m"),
    ("sensor", "fov_deg"),
    ("track", "max_pose_gap_s"),
    ("training", "hmm_distance_edges_m"),
    ("training", "hmm_distance_runs"),
    ("training", "hmm_walk_step_edges_m"),
    ("training", "hmm_walk_poses"),
    ("training", "hmm_loss_weight"),
    ("region_classes", "n_rounds"),
}
_NON_NEGATIVE = {
    ("map", "robot_radius_m"),
    ("map", "min_place_area_m2"),
    ("map", "clutter_max_diameter_m"),
    ("map", "align_min_deg"),
    ("training", "noise_std_m"),
    ("training", "dropout_prob"),
    ("training", "short_return_prob"),
    ("training", "seed"),
    ("scan", "lattice_spacing_m"),
    ("scan", "lattice_margin"),
    ("relaxation", "iterations"),
    ("relaxation", "tolerance"),
    ("relaxation", "freeze"),
    ("regions", "min_room_area_m2"),
    ("regions", "min_door_area_m2"),
    ("regions", "max_door_area_m2"),
    ("regions", "max_enclosed_area_m2"),
    ("regions", "open_border_m"),
    ("regions", "corridor_open_share"),
    ("hmm", "stay_below_m"),
    ("hmm", "lag_m"),
    ("training", "hmm_kl_weights"),
    ("training", "hmm_max_loss_points"),
    ("training", "hmm_max_losing_share"),
    ("region_classes", "max_maps"),
    ("region_classes", "n_bags"),
    ("region_classes", "keep_margin"),
    ("region_classes", "merge_open_m"),
    ("region_classes", "merge_open_share"),
    ("doors", "min_width_m"),
    ("doors", "max_depth_m"),
    ("doors", "open_margin_m"),
    ("doors", "min_jamb_m"),
    ("doors", "band_m"),
    ("doors", "min_side_area_m2"),
}


def _coerce(where: str, key: str, value: Any, default: Any) -> Any:
    """Convert ``value`` to the type of ``default`` or raise ConfigError."""
    name = f"{where}: {key}"
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{name} must be true or false, found {value!r}")
    if isinstance(default, int):
        if isinstance(value, float) and value.is_integer() and abs(value) < 2**63:
            value = int(value)  # 1e9 from YAML or --set is a whole number
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{name} must be an integer, found {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{name} must be a number, found {value!r}")
        value = float(value)
        if value != value or value in (float("inf"), float("-inf")):
            raise ConfigError(f"{name} must be finite, found {value!r}")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{name} must be a string, found {value!r}")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)) or not value:
            raise ConfigError(f"{name} must be a non-empty list, found {value!r}")
        item = default[0] if default else 0.0
        return tuple(_coerce(where, f"{key}[{i}]", v, item) for i, v in enumerate(value))
    raise AssertionError(f"unhandled setting type for {key}")  # pragma: no cover


def parse_align(value) -> float | str:
    """``map.align`` as a setting: ``"auto"``, ``"off"`` or a finite angle (degrees, float).
    YAML's ``off``/``false`` is ``"off"`` and ``on``/``true`` is ``"auto"``."""
    if value is True:
        return "auto"
    if value is False:
        return "off"
    if isinstance(value, str):
        v = value.strip().lower()
        if v in ("auto", "off"):
            return v
        try:
            value = float(v)
        except ValueError:
            raise ConfigError(f"map.align must be auto, off or an angle in degrees, found {value!r}") from None
    if isinstance(value, (int, float)):
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"map.align must be a finite angle in degrees, found {value!r}")
        return value
    raise ConfigError(f"map.align must be auto, off or an angle in degrees, found {value!r}")


def _align_setting(where: str, value: Any) -> str | float:
    """``map.align``: ``auto``, ``off`` (YAML's ``off``/``false`` too) or a finite angle in degrees."""
    try:
        return parse_align(value)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _check(where: str, section: str, key: str, value: Any) -> None:
    name = f"{where}: {section}.{key}"
    values = value if isinstance(value, tuple) else (value,)
    if (section, key) in _POSITIVE and any(v <= 0 for v in values):
        raise ConfigError(f"{name} must be > 0, found {value!r}")
    if (section, key) in _NON_NEGATIVE and any(v < 0 for v in values):
        raise ConfigError(f"{name} must be >= 0, found {value!r}")
    if (section, key) in _CHOICES and value not in _CHOICES[(section, key)]:
        allowed = " | ".join(_CHOICES[(section, key)])
        raise ConfigError(f"{name} must be one of {allowed}, found {value!r}")
    if (section, key) in (("training", "min_class_share"), ("training", "dropout_prob"),
                          ("training", "short_return_prob")) and not 0.0 <= value <= 1.0:
        raise ConfigError(f"{name} must be in [0, 1], found {value!r}")
    if (section, key) == ("boosting", "validation_fraction") and not 0.0 < value < 1.0:
        raise ConfigError(f"{name} must be in (0, 1), found {value!r}")
    if (section, key) == ("doors", "n_directions") and value not in (0, 2, 4):
        raise ConfigError(f"{name} must be 0 (any direction), 2 or 4, found {value!r}")
    if (section, key) == ("boosting", "weak"):
        bad = [v for v in value if v not in ("threshold", "interval")]
        if bad or len(set(value)) != len(value):
            raise ConfigError(f"{name} must list threshold and/or interval, found {list(value)}")


def merge(config: Config, data: Any, *, where: str) -> Config:
    """Return ``config`` with the nested mapping ``data`` applied (validated)."""
    if data is None:
        return config
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping of sections, found {type(data).__name__}")
    sections = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    for name, values in data.items():
        if name not in sections:
            known = ", ".join(sections)
            raise ConfigError(f"{where}: unknown section {name!r} (known: {known})")
        if values is None:
            continue
        if not isinstance(values, dict):
            raise ConfigError(f"{where}: section {name!r} must be a mapping")
        current = sections[name]
        defaults = dataclasses.asdict(current)
        changes = {}
        for key, value in values.items():
            if key not in defaults:
                known = ", ".join(defaults)
                raise ConfigError(f"{where}: unknown setting {name}.{key} (known: {known})")
            if (name, key) == ("map", "align"):
                value = _align_setting(where, value)
            else:
                value = _coerce(where, f"{name}.{key}", value, defaults[key])
                _check(where, name, key, value)
            changes[key] = value
        sections[name] = dataclasses.replace(current, **changes)
    new = Config(**sections)
    t = new.training
    if t.hmm_step_min_m > t.hmm_step_max_m:
        raise ConfigError(f"{where}: training.hmm_step_min_m must be <= training.hmm_step_max_m")
    if new.sensor.fov_deg > 360.0:
        raise ConfigError(f"{where}: sensor.fov_deg must be at most 360, found {new.sensor.fov_deg!r}")
    if new.sensor.fov_deg < 360.0:
        steps = new.sensor.fov_deg * new.scan.n_beams / 360.0
        if abs(steps - round(steps)) > 1e-6 or steps < 7:
            raise ConfigError(
                f"{where}: sensor.fov_deg {new.sensor.fov_deg:g} must be a whole number (>= 7) of beam steps "
                f"of 360/scan.n_beams = {360.0 / new.scan.n_beams:g}°"
            )
    for key in ("hmm_distance_edges_m", "hmm_walk_step_edges_m"):
        edges = getattr(t, key)
        if len(edges) < 2 or any(b <= a for a, b in zip(edges, edges[1:])):
            raise ConfigError(f"{where}: training.{key} must be at least two increasing lengths")
    if new.doors.min_width_m > new.doors.max_width_m:
        raise ConfigError(f"{where}: doors.min_width_m must be <= doors.max_width_m")
    return new


def parse_override(text: str) -> dict[str, dict[str, Any]]:
    """``"section.key=value"`` → ``{section: {key: value}}`` (value parsed as YAML)."""
    key, sep, raw = text.partition("=")
    parts = key.strip().split(".")
    if not sep or len(parts) != 2 or not all(parts):
        raise ConfigError(f"--set {text!r}: expected SECTION.KEY=VALUE, e.g. relaxation.iterations=20")
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        value = raw
    if isinstance(value, str):
        try:  # YAML 1.1 reads "1e-3" as a string; a user means a number
            value = float(value)
        except ValueError:
            pass
    return {parts[0]: {parts[1]: value}}


@functools.lru_cache(maxsize=1)
def default_config() -> Config:
    """The default settings as shipped in the package (``topomap/data/default.yaml``, a link
    to ``configs/default.yaml``) over the values of the dataclasses above (tests keep the two
    equal)."""
    from importlib import resources

    where = "default settings (topomap/data/default.yaml)"
    try:
        text = resources.files("topomap").joinpath("data/default.yaml").read_text(encoding="utf-8")
    except (OSError, FileNotFoundError):
        raise ConfigError(f"{where}: missing from the package; reinstall topomap") from None
    return merge(Config(), load_shipped_yaml(text), where=where)


def load_shipped_yaml(text: str) -> Any:
    """``yaml.safe_load`` of a file shipped in the package, with libyaml's parser when PyYAML
    has it (``yaml.CSafeLoader``: the same constructors and resolver, the parsing in C). The
    default settings are the first YAML of every command: 0.0011-0.0017 s against 0.013-0.020 s
    with the pure-Python parser. Files users give keep ``yaml.safe_load`` (its error messages
    and line numbers); tests/test_config.py checks both parsers agree on the shipped files."""
    return yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))  # noqa: S506 - a safe loader


def parse_yaml(text: str, where: str, error: type[Exception]) -> Any:
    """``yaml.safe_load(text)``; a syntax error becomes ``error("<where>: not valid YAML at line N")``."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise error(f"{where}: not valid YAML{at}") from None


def load_config(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """Defaults, then the YAML file ``path`` (if any), then each ``--set`` override."""
    config = default_config()
    if path is not None:
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{path}: cannot read config ({exc.__class__.__name__})") from None
        data = parse_yaml(text, str(path), ConfigError)
        config = merge(config, data, where=str(path))
    for text in overrides:
        try:
            config = merge(config, parse_override(text), where=f"--set {text}")
        except ConfigError as exc:  # the command line is wrong, not a file: exit 2
            raise SettingError(str(exc)) from None
    return config
