"""Occupancy grids: loading and saving maps, cell <-> world conversion.

This is the only module that knows about image rows and the y-flip. A map is an image
plus the ROS ``map_server`` YAML beside it, or the YAML itself, or an image alone (then
``map_saver``'s defaults are assumed and recorded in :attr:`MapMeta.defaults`).

Pixel semantics follow nav2's ``map_io.cpp`` (``loadMapFromFile``) exactly:

* ``shade`` is the mean of the pixel's R, G and B values divided by 255 (a grey pixel
  counts three times its grey value, so a grey+alpha pixel averages ``(3 v + a) / 4`` in
  trinary mode); in **trinary** mode an image with an alpha channel averages the alpha
  (255 = opaque) in as a fourth channel, as map_server does "to preserve existing
  behaviour".
* ``occ = 1 - shade``, or ``occ = shade`` when ``negate`` is set.
* **trinary**: ``occ > occupied_thresh`` -> occupied, ``occ < free_thresh`` -> free,
  otherwise unknown (strict inequalities on both sides).
* **scale**: a pixel whose alpha is not fully opaque -> unknown; then the same
  thresholds. map_server maps the values in between linearly to 1..99; topomap has only
  three states and makes them unknown.
* **raw**: ``v = round(255 * shade)`` (the grey value; ``negate`` is ignored, as in
  map_server). ``v`` in 0..100 is an occupancy percentage: ``p = v / 100`` goes through
  the same thresholds (in-between -> unknown); ``v > 100`` is unknown (map_server's -1).

Where topomap differs from map_server, deliberately:

* unknown YAML keys are an error naming the key (map_server ignores them; a typo such as
  ``free_tresh`` would otherwise silently fall back to nothing); so is a key given twice
  (PyYAML would silently keep the last one);
* ``negate`` may be left out (map_server requires it); it is then 0 and recorded in
  :attr:`MapMeta.defaults`; ``mode`` defaults to trinary as in map_server (not recorded);
* ``free_thresh > occupied_thresh`` is rejected; equal thresholds are allowed (the
  room-segmentation benchmark uses 0.02 / 0.02);
* 16-bit and floating-point images are rejected (map_server reads 8-bit maps).

Coordinates: image row 0 is the top of the map; ``origin = (ox, oy, yaw)`` is the pose of
the lower-left corner of the lower-left cell. The centre of cell ``(row, col)`` is at
``x = ox + (col + 0.5) res``, ``y = oy + (H - 1 - row + 0.5) res`` in the map's own
frame, rotated by ``yaw`` about ``(ox, oy)``.
"""

from __future__ import annotations

import logging
import math
import numbers
import os
import tempfile
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from topomap.errors import ConfigError, MapError

__all__ = [
    "FREE",
    "OCCUPIED",
    "UNKNOWN",
    "MODES",
    "MAP_SAVER_DEFAULTS",
    "MAX_RESOLUTION",
    "MapMeta",
    "Grid",
    "read_map_yaml",
    "load_map",
    "save_map",
    "grid_from_state",
]

logger = logging.getLogger(__name__)

FREE = 0
OCCUPIED = 1
UNKNOWN = 2

MODES = ("trinary", "scale", "raw")

#: What ROS map_saver writes; assumed for an image without a YAML.
MAP_SAVER_DEFAULTS: dict[str, Any] = {
    "resolution": 0.05,
    "origin": (0.0, 0.0, 0.0),
    "negate": False,
    "occupied_thresh": 0.65,
    "free_thresh": 0.196,
    "mode": "trinary",
}

#: Largest accepted resolution (m/cell): above it areas (res²) overflow float64 downstream.
MAX_RESOLUTION = 1e6

_YAML_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode")
_REQUIRED_KEYS = ("image", "resolution", "origin", "occupied_thresh", "free_thresh")
_YAML_SUFFIXES = (".yaml", ".yml")

# Pixel values save_map writes (those of map_saver's trinary output).
_SAVE_FREE, _SAVE_OCCUPIED, _SAVE_UNKNOWN = 254, 0, 205

# Pillow modes we decode, and how to bring them to 8-bit L / RGB / RGBA.
_MODES_8BIT = {"1", "L", "LA", "La", "P", "PA", "RGB", "RGBA", "RGBa", "RGBX", "CMYK", "YCbCr"}


# --------------------------------------------------------------------------- metadata
@dataclass(frozen=True)
class MapMeta:
    """Validated map metadata (the map_server YAML, or the assumed defaults).

    Attributes
    ----------
    image : Path
        The image file (resolved against the YAML's folder).
    resolution : float
        Metres per cell, > 0.
    origin : tuple of 3 float
        ``(x, y, yaw)``: metres, metres, radians; pose of the lower-left corner of the map.
    negate : bool
        If true, dark pixels are free.
    occupied_thresh, free_thresh : float
        Thresholds on the occupancy ``occ`` in [0, 1], ``free_thresh <= occupied_thresh``.
    mode : str
        ``"trinary"``, ``"scale"`` or ``"raw"``.
    defaults : tuple of str
        Names of the values that were assumed rather than read from a YAML.
    source : Path
        The YAML, or the image when there is none (used in messages).
    """

    image: Path
    resolution: float
    origin: tuple[float, float, float]
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str
    defaults: tuple[str, ...] = ()
    source: Path = field(default=None)  # type: ignore[assignment]

    def __post_init__(self):
        if self.source is None:
            object.__setattr__(self, "source", self.image)

    def assumed(self) -> str:
        """One line saying which values were assumed, or ``""`` when none were.

        E.g. ``"assumed resolution 0.05 m, origin [0, 0, 0], negate 0, ..."`` for the CLI.
        """
        parts = []
        for name in self.defaults:
            value = getattr(self, name)
            if name == "resolution":
                parts.append(f"resolution {value:g} m")
            elif name == "origin":
                parts.append("origin [" + ", ".join(f"{v:g}" for v in value) + "]")
            elif name == "negate":
                parts.append(f"negate {int(value)}")
            elif name == "mode":
                parts.append(f"mode {value}")
            else:
                parts.append(f"{name} {value:g}")
        return ("assumed " + ", ".join(parts)) if parts else ""


def _fail(source: Path | str, problem: str) -> MapError:
    return MapError(f"{source}: {problem}")


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _number(doc: dict, key: str, source: Path) -> float:
    value = doc[key]
    if not _is_number(value) or not math.isfinite(value):
        raise _fail(source, f"{key} must be a number, found {value!r}")
    return float(value)


def _validate_values(*, resolution, occupied_thresh, free_thresh, source) -> None:
    if resolution <= 0:
        raise _fail(source, f"resolution must be > 0 metres per cell, found {resolution:g}")
    if resolution > MAX_RESOLUTION:
        raise _fail(source, f"resolution must be at most {MAX_RESOLUTION:g} metres per cell, "
                            f"found {resolution:g}")
    for key, value in (("occupied_thresh", occupied_thresh), ("free_thresh", free_thresh)):
        if not 0.0 <= value <= 1.0:
            raise _fail(source, f"{key} must be in [0, 1], found {value:g}")
    if free_thresh > occupied_thresh:
        raise _fail(source, f"free_thresh ({free_thresh:g}) is above occupied_thresh "
                            f"({occupied_thresh:g}); the thresholds are inverted")


def _check_image_file(image: Path, source: Path | str, what: str) -> None:
    if not image.exists():
        raise _fail(source, f"{what} {image} does not exist")
    if image.is_dir():
        raise _fail(source, f"{what} {image} is a directory, not an image file")


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a mapping with the same key twice."""


def _construct_unique_mapping(loader, node, deep=False):
    seen = set()
    for key_node, _value in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            duplicate = key in seen
        except TypeError:  # unhashable; SafeLoader reports it below
            continue
        if duplicate:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping", node.start_mark, f"duplicate key {key!r}",
                key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping)


def read_map_yaml(path: str | os.PathLike, *, image: str | os.PathLike | None = None) -> MapMeta:
    """Read and validate a map_server YAML.

    Parameters
    ----------
    path : path-like
        The YAML file.
    image : path-like, optional
        The image this YAML is a sidecar of. The YAML's ``image`` key may then be left out;
        if present it must name the same file.

    Returns
    -------
    MapMeta
        ``defaults`` lists ``negate`` when it was left out (map_server requires it; we
        assume 0). A missing ``mode`` is map_server's default, trinary, and not listed.

    Raises
    ------
    MapError
        Naming the file and the problem: not YAML, not a mapping, a missing or unknown key,
        a value of the wrong type or range, an image that does not exist.
    """
    path = Path(path)
    if not path.exists():
        raise _fail(path, "does not exist")
    if path.is_dir():
        raise _fail(path, "is a directory, not a map YAML")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise _fail(path, "is not a text file (expected a map YAML)") from None
    except OSError as e:
        raise _fail(path, f"cannot be read ({e.strerror or e})") from None
    try:
        doc = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 (a SafeLoader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(e, "problem", None) or "syntax error"
        raise _fail(path, f"is not valid YAML{where}: {problem}") from None
    if doc is None:
        raise _fail(path, "is empty, expected a mapping with image, resolution, origin, "
                          "occupied_thresh, free_thresh")
    if not isinstance(doc, dict):
        raise _fail(path, f"must be a mapping of keys to values, found a {type(doc).__name__}")

    extra = [k for k in doc if k not in _YAML_KEYS]
    if extra:
        raise _fail(path, f"unknown key {extra[0]!r} (accepted: {', '.join(_YAML_KEYS)})")
    required = [k for k in _REQUIRED_KEYS if not (k == "image" and image is not None)]
    missing = [k for k in required if k not in doc]
    if missing:
        raise _fail(path, f"missing required key {missing[0]!r}"
                          + (f" (also missing: {', '.join(missing[1:])})" if len(missing) > 1 else ""))

    # image
    if "image" in doc:
        name = doc["image"]
        if not isinstance(name, str) or not name.strip():
            raise _fail(path, f"image must be a non-empty file name, found {name!r}")
        image_path = Path(name)
        if not image_path.is_absolute():
            image_path = path.parent / image_path
        _check_image_file(image_path, path, "image")
        if image is not None and not os.path.samefile(image_path, image):
            raise _fail(path, f"image names {name}, not {Path(image).name}; "
                              "load the YAML itself to use its image")
    else:
        image_path = Path(image)  # type: ignore[arg-type]
        _check_image_file(image_path, path, "image")

    resolution = _number(doc, "resolution", path)

    origin = doc["origin"]
    if not isinstance(origin, (list, tuple)):
        raise _fail(path, f"origin must have 3 numbers [x, y, yaw], found {origin!r}")
    if len(origin) != 3:
        raise _fail(path, f"origin must have 3 numbers [x, y, yaw], found {len(origin)}")
    if not all(_is_number(v) and math.isfinite(v) for v in origin):
        raise _fail(path, f"origin must have 3 numbers [x, y, yaw], found {origin!r}")
    origin_t = tuple(float(v) for v in origin)

    occupied_thresh = _number(doc, "occupied_thresh", path)
    free_thresh = _number(doc, "free_thresh", path)
    _validate_values(resolution=resolution, occupied_thresh=occupied_thresh,
                     free_thresh=free_thresh, source=path)

    defaults = []
    if "negate" in doc:
        negate = doc["negate"]
        if isinstance(negate, bool):
            pass
        elif _is_number(negate) and negate in (0, 1):
            negate = bool(negate)
        else:
            raise _fail(path, f"negate must be 0, 1, true or false, found {negate!r}")
    else:
        negate = False
        defaults.append("negate")

    if "mode" in doc:
        mode = doc["mode"]
        # map_server lower-cases the mode name.
        if not isinstance(mode, str) or mode.lower() not in MODES:
            raise _fail(path, f"mode must be one of {', '.join(MODES)}, found {mode!r}")
        mode = mode.lower()
    else:
        # map_server's documented default; not an assumption worth reporting.
        mode = "trinary"

    return MapMeta(image=image_path, resolution=resolution, origin=origin_t,  # type: ignore[arg-type]
                   negate=bool(negate), occupied_thresh=occupied_thresh, free_thresh=free_thresh,
                   mode=mode, defaults=tuple(defaults), source=path)


# --------------------------------------------------------------------------- the grid
@dataclass(frozen=True, eq=False)
class Grid:
    """An occupancy grid: cell states plus where they are in the world.

    Attributes
    ----------
    state : (H, W) ndarray of uint8
        ``FREE`` (0), ``OCCUPIED`` (1) or ``UNKNOWN`` (2); row 0 is the top of the map.
        Read-only (a private copy is taken when the input is writeable).
    meta : MapMeta
        Resolution, origin and where the map came from.
    """

    state: np.ndarray
    meta: MapMeta

    def __post_init__(self):
        state = np.asarray(self.state)
        if state.ndim != 2 or state.shape[0] < 1 or state.shape[1] < 1:
            raise MapError(f"{self.meta.source}: grid state must be a non-empty 2-D array, "
                           f"found shape {state.shape}")
        if state.dtype != np.uint8:
            raise MapError(f"{self.meta.source}: grid state must be uint8, found {state.dtype}")
        # Keep the caller's array only if nobody can write to it through us or a base.
        if state.flags.writeable or not state.flags.owndata or not state.flags.c_contiguous:
            state = np.ascontiguousarray(state).copy()
        if state.size and state.max() > UNKNOWN:
            raise MapError(f"{self.meta.source}: grid state values must be 0 (free), "
                           f"1 (occupied) or 2 (unknown), found {int(state.max())}")
        state.setflags(write=False)
        object.__setattr__(self, "state", state)

    # ---- basic facts
    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` in cells."""
        return self.state.shape  # type: ignore[return-value]

    @property
    def resolution(self) -> float:
        """Metres per cell."""
        return self.meta.resolution

    @property
    def origin(self) -> tuple[float, float, float]:
        """``(x, y, yaw)`` of the lower-left map corner: metres, metres, radians."""
        return self.meta.origin

    @cached_property
    def free(self) -> np.ndarray:
        """(H, W) ndarray of bool, read-only: the free cells."""
        out = self.state == FREE
        out.setflags(write=False)
        return out

    @cached_property
    def n_free(self) -> int:
        """Number of free cells."""
        return int(np.count_nonzero(self.free))

    @property
    def free_area_m2(self) -> float:
        """Free area in square metres."""
        return self.n_free * self.resolution**2

    def blocking(self, *, unknown_blocks: bool = True) -> np.ndarray:
        """Cells that stop a beam.

        Parameters
        ----------
        unknown_blocks : bool
            Whether unknown cells block like walls (setting ``unknown_blocks_beams``).

        Returns
        -------
        (H, W) ndarray of bool
            A new array: occupied (and unknown) cells.
        """
        if unknown_blocks:
            return self.state != FREE
        return self.state == OCCUPIED

    # ---- coordinates
    def cell_to_world(self, rows, cols):
        """Map-frame coordinates (metres) of cell centres.

        Parameters
        ----------
        rows, cols : scalar or array_like
            Cell indices; floats are allowed (``row - 0.5`` is the cell's top edge).
            Broadcast against each other.

        Returns
        -------
        x, y : float or ndarray of float64
            ``x = ox + (col + 0.5) res``, ``y = oy + (H - 1 - row + 0.5) res`` in the map's
            frame, rotated by the origin's yaw about ``(ox, oy)``. Python floats for scalar
            input.
        """
        scalar = np.ndim(rows) == 0 and np.ndim(cols) == 0
        r = np.asarray(rows, dtype=np.float64)
        c = np.asarray(cols, dtype=np.float64)
        res = self.resolution
        ox, oy, yaw = self.origin
        u = (c + 0.5) * res
        v = (self.shape[0] - 1 - r + 0.5) * res
        if yaw == 0.0:
            x, y = ox + u, oy + v
        else:
            cs, sn = math.cos(yaw), math.sin(yaw)
            x = ox + cs * u - sn * v
            y = oy + sn * u + cs * v
        if scalar:
            return float(x), float(y)
        return np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)

    def world_to_cell_float(self, x, y):
        """Fractional (row, col) of a map-frame point: integers are cell centres.

        The exact inverse of :meth:`cell_to_world` (for drawing; :meth:`world_to_cell`
        gives the containing cell).
        """
        u, v = self._map_cells(x, y)
        return (self.shape[0] - 0.5) - v, u - 0.5

    def _map_cells(self, x, y):
        """Map-frame point → (u, v) in cells from the origin along the image's x and y axes."""
        dx = np.asarray(x, dtype=np.float64) - self.origin[0]
        dy = np.asarray(y, dtype=np.float64) - self.origin[1]
        yaw = self.origin[2]
        if yaw != 0.0:
            cs, sn = math.cos(yaw), math.sin(yaw)
            dx, dy = cs * dx + sn * dy, -sn * dx + cs * dy
        return dx / self.resolution, dy / self.resolution

    def world_to_cell(self, x, y):
        """The cell containing a map-frame point.

        Parameters
        ----------
        x, y : scalar or array_like
            Metres in the map frame.

        Returns
        -------
        row, col : int or ndarray of int64
            May lie outside ``[0, H) x [0, W)`` for points off the map (see :meth:`contains`).
            Inverse of :meth:`cell_to_world` for cell centres.
        """
        scalar = np.ndim(x) == 0 and np.ndim(y) == 0
        # Points far off the map (even 1e308 or NaN) give cells far off the map, no warnings.
        with np.errstate(over="ignore", invalid="ignore"):
            u, v = self._map_cells(x, y)
            fc = np.floor(u)
            fr = np.floor(v)
        far = float(2**62)
        col = np.nan_to_num(np.clip(fc, -far, far), nan=-far).astype(np.int64)
        row = (self.shape[0] - 1) - np.nan_to_num(np.clip(fr, -far, far), nan=far).astype(np.int64)
        if scalar:
            return int(row), int(col)
        return row, col

    def contains(self, row, col):
        """Whether ``(row, col)`` is a cell of the map (bool or ndarray of bool)."""
        r = np.asarray(row)
        c = np.asarray(col)
        inside = (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])
        if inside.ndim == 0:
            return bool(inside)
        return inside

    def summary(self) -> dict:
        """What topomap read from the map, as plain Python values (for ``topomap info``)."""
        counts = np.bincount(self.state.ravel(), minlength=3)
        m = self.meta
        return {
            "source": str(m.source),
            "image": str(m.image),
            "width": int(self.shape[1]),
            "height": int(self.shape[0]),
            "resolution": float(m.resolution),
            "origin": [float(v) for v in m.origin],
            "mode": m.mode,
            "negate": bool(m.negate),
            "thresholds": {"occupied": float(m.occupied_thresh), "free": float(m.free_thresh)},
            "n_free": int(counts[FREE]),
            "n_occupied": int(counts[OCCUPIED]),
            "n_unknown": int(counts[UNKNOWN]),
            "free_area_m2": float(counts[FREE] * m.resolution**2),
            "defaults": list(m.defaults),
        }


def grid_from_state(state, *, resolution: float, origin=(0.0, 0.0, 0.0),
                    source: str | os.PathLike = "<array>") -> Grid:
    """A :class:`Grid` from an in-memory state array (tests, synthetic maps).

    Parameters
    ----------
    state : (H, W) array_like of uint8
        FREE / OCCUPIED / UNKNOWN.
    resolution : float
        Metres per cell.
    origin : (x, y, yaw)
        Metres, metres, radians.
    """
    res, org = _check_resolution_origin(resolution, origin)
    meta = MapMeta(image=Path(source), resolution=res, origin=org, negate=False,
                   occupied_thresh=MAP_SAVER_DEFAULTS["occupied_thresh"],
                   free_thresh=MAP_SAVER_DEFAULTS["free_thresh"], mode="trinary",
                   defaults=(), source=Path(source))
    return Grid(np.asarray(state, dtype=np.uint8), meta)


def _check_resolution_origin(resolution, origin) -> tuple[float, tuple[float, float, float]]:
    if (not _is_number(resolution) or not math.isfinite(resolution) or resolution <= 0
            or resolution > MAX_RESOLUTION):
        raise ConfigError(f"resolution must be a positive number of metres per cell, at most "
                          f"{MAX_RESOLUTION:g}, found {resolution!r}")
    try:
        org = tuple(float(v) for v in origin)
    except (TypeError, ValueError):
        raise ConfigError(f"origin must be 3 numbers (x, y, yaw), found {origin!r}") from None
    if len(org) != 3 or not all(math.isfinite(v) for v in org):
        raise ConfigError(f"origin must be 3 numbers (x, y, yaw), found {origin!r}")
    return float(resolution), org  # type: ignore[return-value]


# --------------------------------------------------------------------------- images
def _header_size(image: Path) -> tuple[int, int] | None:
    """``(W, H)`` from a PNG, BMP or PNM header without Pillow, or None if not one of those.

    Lets the ``max_cells`` check speak before Pillow's own decompression-bomb check.
    """
    try:
        with open(image, "rb") as f:
            head = f.read(512)
    except OSError:
        return None
    if head[:8] == b"\x89PNG\r\n\x1a\n" and len(head) >= 24 and head[12:16] == b"IHDR":
        return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    if head[:2] == b"BM" and len(head) >= 26:
        if int.from_bytes(head[14:18], "little") == 12:  # OS/2 BITMAPCOREHEADER
            return (int.from_bytes(head[18:20], "little"), int.from_bytes(head[20:22], "little"))
        w = int.from_bytes(head[18:22], "little", signed=True)
        h = int.from_bytes(head[22:26], "little", signed=True)
        return abs(w), abs(h)
    if head[:1] == b"P" and head[1:2] in b"123456":
        tokens: list[bytes] = []
        for line in head[2:].split(b"\n"):
            tokens += line.split(b"#", 1)[0].split()
            if len(tokens) >= 2:
                break
        if len(tokens) >= 2 and tokens[0].isdigit() and tokens[1].isdigit():
            return int(tokens[0]), int(tokens[1])
    return None


def _cells(n: int) -> str:
    """``n`` short (``5e+07``) when that is exact, else in full (``1496``, not ``1.5e+03``)."""
    short = f"{n:.3g}"
    return short if float(short) == n else str(n)


def _too_big(image: Path, w: int, h: int, max_cells: int) -> MapError:
    return _fail(image, f"is {w} × {h} = {_cells(w * h)} cells, above the limit of "
                        f"{_cells(max_cells)} cells (setting max_cells)")


def read_image(image: str | os.PathLike, *, max_cells: int, mode: str) -> np.ndarray:
    """An 8-bit image as an array in PIL ``mode`` ("RGB", "L"), with every check of a map
    image (size limit before decoding, bombs, 16-bit and float images, truncation).

    For images that are not maps (labelled maps, label rasters); raises MapError. Mode
    "I" (32-bit integers) also reads 16-bit images, e.g. region-id rasters.
    """
    return _open_image(Path(image), max_cells, convert=mode)


def _open_image(image: Path, max_cells: int, convert: str | None = None):
    """Open, check the header size, decode; return the channels (or, with ``convert``, the
    first frame converted to that PIL mode as an array)."""
    from PIL import Image, UnidentifiedImageError

    if not image.exists():
        raise _fail(image, "does not exist")
    if image.is_dir():
        raise _fail(image, "is a directory, not an image file")
    try:
        size = image.stat().st_size
    except OSError as e:
        raise _fail(image, f"cannot be read ({e.strerror or e})") from None
    if size == 0:
        raise _fail(image, "is empty (0 bytes), not an image")
    dims = _header_size(image)
    if dims is not None and dims[0] * dims[1] > max_cells:
        raise _too_big(image, dims[0], dims[1], max_cells)
    with warnings.catch_warnings():
        # Our own max_cells limit applies; Pillow's warning would only be noise.
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)
        try:
            im = Image.open(image)
        except Image.DecompressionBombError as e:
            # Pillow's own limit (2 x Image.MAX_IMAGE_PIXELS) also applies.
            raise _fail(image, f"image is too large to decode ({e})") from None
        except UnidentifiedImageError:
            raise _fail(image, "is not an image Pillow can read "
                               "(expected PGM, PNG or BMP)") from None
        except (OSError, SyntaxError, ValueError, EOFError) as e:
            raise _fail(image, f"cannot be read as an image ({e})") from None
        try:
            w, h = im.size
            if w * h > max_cells:
                raise _too_big(image, w, h, max_cells)
            if w < 1 or h < 1:
                raise _fail(image, f"has no pixels ({w} × {h})")
            mode = im.mode
            if mode not in _MODES_8BIT and not (convert == "I" and mode.startswith("I")):
                if mode.startswith("I"):
                    raise _fail(image, f"16-bit images are not supported (Pillow mode {mode}, "
                                       "16- or 32-bit integer); save the map as 8-bit grey")
                if mode.startswith("F"):
                    raise _fail(image, f"floating-point images are not supported (Pillow mode "
                                       f"{mode}); save the map as 8-bit grey")
                raise _fail(image, f"unsupported image mode {mode}; save the map as 8-bit "
                                   "grey, RGB or RGBA")
            try:
                im.load()
            except Image.DecompressionBombError as e:
                raise _fail(image, f"image is too large to decode ({e})") from None
            except (OSError, SyntaxError, ValueError, EOFError, MemoryError) as e:
                raise _fail(image, f"is truncated or corrupt ({e})") from None
            if convert is not None:
                return np.asarray(im.convert(convert))
            return _to_channels(im)
        finally:
            im.close()


def _to_channels(im) -> tuple[np.ndarray, np.ndarray | None]:
    """``(rgb_sum, alpha)``: R + G + B per pixel, (H, W) uint16, and the alpha band
    (H, W) uint8 (255 = opaque), or None when the image has no transparency (neither an
    alpha band nor a tRNS entry). A grey pixel counts as R = G = B = v, as in ImageMagick.
    """
    mode = im.mode
    has_alpha = mode in ("LA", "La", "PA", "RGBA", "RGBa") or "transparency" in im.info
    if has_alpha:
        rgba = np.asarray(im.convert("RGBA"))
        rgb_sum = rgba[..., :3].sum(axis=2, dtype=np.uint16)
        return rgb_sum, np.ascontiguousarray(rgba[..., 3])
    if mode in ("1", "L"):
        grey = np.asarray(im.convert("L"))
        return grey.astype(np.uint16) * 3, None
    rgb = np.asarray(im.convert("RGB"))
    return rgb.sum(axis=2, dtype=np.uint16), None


def _shade_lut(n_channels: int) -> np.ndarray:
    """shade for every possible channel sum 0..255·n, as map_server computes it."""
    s = np.arange(255 * n_channels + 1, dtype=np.float64)
    return (s / n_channels) / 255.0


def _classify(occ: np.ndarray, occupied_thresh: float, free_thresh: float) -> np.ndarray:
    out = np.full(occ.shape, UNKNOWN, dtype=np.uint8)
    out[occ < free_thresh] = FREE
    out[occ > occupied_thresh] = OCCUPIED  # occupied wins; only possible if thresholds cross
    return out


def _pixels_to_state(rgb_sum: np.ndarray, alpha: np.ndarray | None, meta: MapMeta) -> np.ndarray:
    """(H, W) uint8 cell states from the channel sums, per map_server's rules."""
    occ_t, free_t = meta.occupied_thresh, meta.free_thresh
    if meta.mode == "trinary":
        if alpha is not None:
            total = rgb_sum + alpha.astype(np.uint16)
            shade = _shade_lut(4)
        else:
            total = rgb_sum
            shade = _shade_lut(3)
        occ = shade if meta.negate else 1.0 - shade
        return _classify(occ, occ_t, free_t)[total]
    if meta.mode == "scale":
        shade = _shade_lut(3)
        occ = shade if meta.negate else 1.0 - shade
        state = _classify(occ, occ_t, free_t)[rgb_sum]
        if alpha is not None:
            state[alpha != 255] = UNKNOWN
        return state
    # raw: v = round(255 * shade) (std::round: half away from zero; shade >= 0)
    v = np.floor(_shade_lut(3) * 255.0 + 0.5)
    p = v / 100.0
    lut = _classify(p, occ_t, free_t)
    lut[v > 100] = UNKNOWN
    return lut[rgb_sum]


# --------------------------------------------------------------------------- loading
def load_map(path: str | os.PathLike, *, resolution: float | None = None,
             max_cells: int = 50_000_000) -> Grid:
    """Load a map: a map_server YAML, or an image with an optional ``<stem>.yaml`` beside it.

    Parameters
    ----------
    path : path-like
        ``*.yaml`` / ``*.yml``: the YAML; anything else: an image (PGM P2/P5, PNG in any
        8-bit mode, BMP, ...). An image without a sidecar YAML gets map_saver's defaults
        (:data:`MAP_SAVER_DEFAULTS`), listed in ``meta.defaults`` and logged as a warning.
    resolution : float, optional
        Metres per cell; overrides the YAML's (or the default) value.
    max_cells : int
        Largest accepted ``W * H``, checked on the image header before decoding (setting
        ``max_cells``). Pillow's own decompression-bomb limit, 2 × ``Image.MAX_IMAGE_PIXELS``
        (about 1.8e8 pixels), still applies above that and is reported as a MapError.

    Returns
    -------
    Grid

    Raises
    ------
    MapError
        A bad YAML, an unreadable/truncated/oversized/16-bit image, or a map without free
        cells; the message names the file.
    ConfigError
        ``resolution`` or ``max_cells`` is not a positive number.
    """
    if resolution is not None:
        if (not _is_number(resolution) or not math.isfinite(resolution) or resolution <= 0
                or resolution > MAX_RESOLUTION):
            raise ConfigError(f"resolution must be a positive number of metres per cell, at most "
                              f"{MAX_RESOLUTION:g}, found {resolution!r}")
    if isinstance(max_cells, bool) or not isinstance(max_cells, (int, np.integer)) or max_cells < 1:
        raise ConfigError(f"max_cells must be a positive integer, found {max_cells!r}")

    path = Path(path)
    if not path.exists():
        raise _fail(path, "does not exist")
    if path.is_dir():
        raise _fail(path, "is a directory, not a map (give the image or its YAML)")

    if path.suffix.lower() in _YAML_SUFFIXES:
        meta = read_map_yaml(path)
    else:
        sidecar = next((path.with_suffix(s) for s in _YAML_SUFFIXES
                        if path.with_suffix(s).is_file()), None)
        if sidecar is not None:
            meta = read_map_yaml(sidecar, image=path)
        else:
            d = MAP_SAVER_DEFAULTS
            meta = MapMeta(image=path, resolution=d["resolution"], origin=d["origin"],
                           negate=d["negate"], occupied_thresh=d["occupied_thresh"],
                           free_thresh=d["free_thresh"], mode=d["mode"],
                           defaults=tuple(d), source=path)

    if resolution is not None:
        meta = MapMeta(image=meta.image, resolution=float(resolution), origin=meta.origin,
                       negate=meta.negate, occupied_thresh=meta.occupied_thresh,
                       free_thresh=meta.free_thresh, mode=meta.mode,
                       defaults=tuple(k for k in meta.defaults if k != "resolution"),
                       source=meta.source)
    rgb_sum, alpha = _open_image(meta.image, int(max_cells))
    state = _pixels_to_state(rgb_sum, alpha, meta)
    state.setflags(write=False)  # Grid then keeps it without a copy
    grid = Grid(state, meta)
    if grid.n_free == 0:
        s = grid.summary()
        raise _fail(meta.image, f"has no free cells ({s['n_occupied']} occupied, "
                                f"{s['n_unknown']} unknown; mode {meta.mode}, negate "
                                f"{int(meta.negate)}, free_thresh {meta.free_thresh:g})")
    if meta.defaults:
        # Only for a map that loads: a broken file is one error line, not a warning and an error.
        logger.warning("%s: %s", meta.source, meta.assumed())
    return grid


# --------------------------------------------------------------------------- saving
def _atomic_write(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def save_map(grid_state_or_image, path_pgm: str | os.PathLike, *, resolution: float | None = None,
             origin=None, as_image: bool = False) -> None:
    """Write a map as PGM P5 plus a map_server YAML sidecar (``<stem>.yaml``).

    Parameters
    ----------
    grid_state_or_image : Grid or (H, W) array_like of uint8
        A :class:`Grid`, a state array (FREE / OCCUPIED / UNKNOWN, written as 254 / 0 /
        205 like map_saver), or with ``as_image=True`` grey values written as they are.
    path_pgm : path-like
        The image to write; the YAML goes beside it.
    resolution : float
        Metres per cell (default: the Grid's; required for arrays).
    origin : (x, y, yaw), optional
        Default: the Grid's, else ``(0, 0, 0)``.
    as_image : bool
        Treat an array as grey pixel values instead of cell states.

    Notes
    -----
    The YAML says ``occupied_thresh 0.65``, ``free_thresh 0.196``, ``negate 0``, trinary,
    so the file loads back to the same states. Both files are written atomically.
    """
    if isinstance(grid_state_or_image, Grid):
        g = grid_state_or_image
        resolution = g.resolution if resolution is None else resolution
        origin = g.origin if origin is None else origin
        arr = g.state
        as_image = False
    else:
        arr = np.asarray(grid_state_or_image)
    if resolution is None:
        raise ConfigError("save_map: resolution is required for an array")
    res, org = _check_resolution_origin(resolution, (0.0, 0.0, 0.0) if origin is None else origin)
    path_pgm = Path(path_pgm)
    if arr.ndim != 2 or arr.size == 0:
        raise MapError(f"{path_pgm}: map must be a non-empty 2-D array, found shape {arr.shape}")
    if as_image:
        if arr.dtype != np.uint8:
            raise MapError(f"{path_pgm}: grey image must be uint8, found {arr.dtype}")
        pixels = arr
    else:
        if not np.issubdtype(arr.dtype, np.integer) or arr.min() < 0 or arr.max() > UNKNOWN:
            raise MapError(f"{path_pgm}: cell states must be 0 (free), 1 (occupied) or "
                           "2 (unknown); pass as_image=True for grey values")
        lut = np.array([_SAVE_FREE, _SAVE_OCCUPIED, _SAVE_UNKNOWN], dtype=np.uint8)
        pixels = lut[arr]
    if not path_pgm.parent.is_dir():
        raise MapError(f"{path_pgm}: folder {path_pgm.parent} does not exist")
    h, w = pixels.shape
    header = f"P5\n{w} {h}\n255\n".encode("ascii")
    doc = {
        "image": path_pgm.name,
        "resolution": res,
        "origin": list(org),
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        "mode": "trinary",
    }
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
    _atomic_write(path_pgm, header + np.ascontiguousarray(pixels, dtype=np.uint8).tobytes())
    _atomic_write(path_pgm.with_suffix(".yaml"), text.encode("utf-8"))
