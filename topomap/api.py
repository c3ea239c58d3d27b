"""The public Python API: load a map, load a model, build the topological map.

``topomap/__init__.py`` re-exports these names; the ``topomap build`` command runs the same
functions (through :mod:`topomap.batch`), so a notebook and the command line give the same
graph and the same bytes. This module is a thin layer over :func:`topomap.pipeline.build`.

Settings are given to :func:`build` as keywords spelled ``SECTION__KEY=VALUE``, the name of
``--set SECTION.KEY=VALUE`` with the dot written as a double underscore::

    topomap.build("office.yaml", relaxation__iterations=20, doors__enabled=False)

(the one spelling; there is no ``settings={...}`` dictionary).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Union

import numpy as np

from topomap.errors import ConfigError, LabelError, SettingError, UsageError

PathLike = Union[str, "os.PathLike[str]"]

#: Graph formats (``-o``/``--format``) and the suffix each is recognised by.
GRAPH_FORMATS = {"graphml": ".graphml", "json": ".json", "geojson": ".geojson"}
#: Picture outputs (``--segments``, ``--labels``, ``--raw-labels``, ``--overlay``): PNG files.
PICTURE_FORMATS = ("segments", "labels", "raw_labels", "overlay")
#: Every format :meth:`TopoMap.write` writes.
FORMATS = (*GRAPH_FORMATS, *PICTURE_FORMATS)


def load_map(path: PathLike, *, resolution: float | None = None, max_cells: int | None = None):
    """Read a map with ROS ``map_server`` semantics (DESIGN §1).

    Parameters
    ----------
    path : path-like
        The map YAML, or an image (PGM, PNG, BMP) with an optional ``<stem>.yaml`` beside it;
        without one, map_saver's defaults are assumed (and logged as a warning).
    resolution : float, optional
        Metres per cell; overrides the YAML's (or the assumed) value.
    max_cells : int, optional
        Largest map accepted, in cells (default: the setting ``map.max_cells``).

    Returns
    -------
    topomap.grid.Grid
        ``.state (H, W) uint8`` (0 free, 1 occupied, 2 unknown; row 0 at the top),
        ``.resolution``, ``.origin``, ``.free``, ...

    Raises
    ------
    MapError
        The YAML or the image is malformed or unreadable; the message names the file.
    ConfigError
        ``resolution`` or ``max_cells`` is not a positive number.
    """
    from topomap.config import MapSettings
    from topomap.grid import load_map as _load_map

    cells = MapSettings().max_cells if max_cells is None else max_cells
    return _load_map(path, resolution=resolution, max_cells=cells)


def load_model(path: PathLike | None = None):
    """Read and validate a model file; ``None`` is the default model shipped in the package.

    Raises
    ------
    ModelError
        The file is missing, not a topomap model, or of another schema version.
    """
    from topomap.model import load_model as _load_model

    return _load_model(None if path is None else Path(path))


def load_config(path: PathLike | None = None, **settings: Any):
    """The settings: the defaults, then the YAML file ``path`` (any subset of
    ``configs/default.yaml``), then ``settings`` given as ``SECTION__KEY=VALUE`` keywords.

    Raises
    ------
    ConfigError
        The file is unreadable or has an unknown or invalid setting.
    SettingError
        A keyword is not ``SECTION__KEY`` or its value is invalid.
    """
    from topomap.config import load_config as _load_config

    config = _load_config(None if path is None else Path(path))
    return merge_settings(config, settings)


def merge_settings(config, settings: dict[str, Any]):
    """``config`` with ``{"section__key": value}`` applied (validated, SettingError if bad)."""
    from topomap.config import merge

    if not settings:
        return config
    nested: dict[str, dict[str, Any]] = {}
    for name, value in settings.items():
        section, sep, key = name.partition("__")
        if not sep or not section or not key or "__" in key:
            raise SettingError(f"build(): unknown keyword {name!r}; settings are keywords "
                               f"SECTION__KEY=VALUE, e.g. relaxation__iterations=20")
        if isinstance(value, list):
            value = tuple(value)
        nested.setdefault(section, {})[key] = value
    try:
        return merge(config, nested, where="build()")
    except ConfigError as exc:
        raise SettingError(str(exc)) from None


def load_legend(path: PathLike | None = None):
    """A legend YAML (class name → grey values / ``"#rrggbb"``); ``None`` is the shipped one."""
    from topomap.legend import load_legend as _load_legend

    return _load_legend(None if path is None else Path(path))


def infer_format(path: PathLike | str | None, format: str | None = None) -> str:
    """The output format: ``format`` if given, else from ``path``'s suffix, else graphml.

    Raises UsageError for an unknown format, or a ``.png`` path without ``format``
    (a PNG may be ``segments``, ``labels``, ``raw_labels`` or ``overlay``).
    """
    if format is not None:
        name = str(format).replace("-", "_").lower()
        if name not in FORMATS:
            raise UsageError(f"unknown format {format!r} (known: {', '.join(FORMATS)})")
        return name
    if path is not None and str(path) != "-":
        suffix = Path(path).suffix.lower()
        for name, ext in GRAPH_FORMATS.items():
            if suffix == ext:
                return name
        if suffix == ".png":
            raise UsageError(f"{path}: a .png may be {' | '.join(PICTURE_FORMATS)}; say which with format=")
    return "graphml"


@dataclass(frozen=True, eq=False)
class TopoMap:
    """The semantic topological map of one occupancy grid, as :func:`build` returns it.

    Attributes
    ----------
    graph : networkx.Graph
        Nodes are regions, edges their contacts (or doorways, with ``doors_as_edges``), with
        the same attributes as the GraphML / JSON / GeoJSON files; graph attributes record
        the map, the model and the settings.
    labels : (H, W) ndarray of int16
        The final class of every free cell (index into ``classes``), −1 elsewhere.
    raw_labels : (H, W) ndarray of int16
        The classifier's own class per free cell, before relaxation and correction.
    segments : (H, W) ndarray of int32
        The node id of every free cell, 0 elsewhere.
    classes : tuple of str
        Class names, in the order of the label indices (the model's).
    grid : topomap.grid.Grid
        The map it was built from.
    seconds : float
        Wall time of the build (map loading excluded), seconds.
    stage_seconds : dict of str to float
        Seconds per pipeline stage.
    model, config
        The model and the settings it was built with.
    result : topomap.pipeline.BuildResult
        Everything the pipeline computed (histograms, regions, confidence, ...).
    """

    graph: Any
    labels: np.ndarray
    raw_labels: np.ndarray
    segments: np.ndarray
    classes: tuple[str, ...]
    grid: Any
    seconds: float
    stage_seconds: dict[str, float] = field(default_factory=dict)
    model: Any = None
    config: Any = None
    result: Any = None

    def counts(self) -> dict[str, int]:
        """Number of regions (graph nodes) of each class, in class order."""
        out = {c: 0 for c in self.classes}
        for _, d in self.graph.nodes(data=True):
            label = d.get("label")
            out[label] = out.get(label, 0) + 1
        return out

    def encode(self, format: str, *, legend=None) -> bytes:
        """The bytes of one output: a graph format or a PNG picture (see :data:`FORMATS`).

        ``legend`` (a path or a loaded legend; default the shipped one) gives the colours of
        ``labels``, ``raw_labels`` and ``overlay``; its classes must be the model's.
        """
        from topomap import graph as graph_io
        from topomap import render

        fmt = infer_format(None, format)
        if fmt in GRAPH_FORMATS:
            writer = {"graphml": graph_io.to_graphml, "json": graph_io.to_json,
                      "geojson": graph_io.to_geojson}[fmt]
            return writer(self.graph)
        if fmt == "segments":
            return render.png_bytes(render.render_segments(self.segments))
        colours = self._legend(legend).paint
        if fmt == "labels":
            return render.png_bytes(render.render_labels(self.labels, colours=colours))
        if fmt == "raw_labels":
            return render.png_bytes(render.render_labels(self.raw_labels, colours=colours))
        img = render.render_overlay(self.grid.state, self.labels, self.result.regions, self.graph,
                                    colours=colours, to_cell=self.grid.world_to_cell_float,
                                    classes=self.classes, excluded=self.result.places.excluded)
        return render.png_bytes(img)

    def write(self, path: PathLike, format: str | None = None, *, legend=None,
              overwrite: bool = False) -> Path:
        """Write one output to ``path``, whole or not at all (a temporary file and a rename).

        ``format`` is one of :data:`FORMATS`; without it the suffix decides (``.graphml``,
        ``.json``, ``.geojson``; a ``.png`` needs ``format``). An existing file is replaced
        only with ``overwrite``. Returns the path. Raises OutputError (exists, folder missing)
        or UsageError (unknown format).
        """
        from topomap.io import atomic_write, check_writable

        fmt = infer_format(path, format)
        p = Path(path)
        check_writable(p, overwrite=overwrite)
        atomic_write(p, self.encode(fmt, legend=legend), overwrite=overwrite)
        return p

    def overlay(self, path: PathLike, *, legend=None, overwrite: bool = False) -> Path:
        """Write the overlay picture (map, regions coloured by class, the graph) as PNG."""
        return self.write(path, "overlay", legend=legend, overwrite=overwrite)

    def _legend(self, legend):
        from topomap.legend import Legend

        leg = legend if isinstance(legend, Legend) else load_legend(legend)
        check_legend(leg, self.classes)
        return leg


def check_legend(legend, classes) -> None:
    """LabelError when the legend's classes are not the model's."""
    if tuple(legend.classes) != tuple(classes):
        raise LabelError(f"{legend.source}: legend classes {list(legend.classes)} differ from "
                         f"the model's {list(classes)}")


def build(map_or_path, *, model=None, config=None, doors_as_edges: bool = False,
          progress: Callable[[str, float], None] | None = None, **settings: Any) -> TopoMap:
    """Build the semantic topological map of one occupancy grid.

    Parameters
    ----------
    map_or_path : Grid or path-like
        A grid from :func:`load_map`, or the path of a map (YAML or image) to load.
    model : Model or path-like, optional
        A model from :func:`load_model` or its file; ``None`` is the shipped default model.
    config : Config or path-like, optional
        Settings from :func:`load_config`, or a YAML file of settings (any subset of
        ``configs/default.yaml``); ``None`` is the defaults.
    doors_as_edges : bool
        Doorways joining two regions become edges between them (``--doors-as-edges``).
    progress : callable, optional
        ``progress(stage, fraction)`` is called as the build goes (``"classify"``, ...).
    **settings
        Overrides on top of ``config``, spelled ``SECTION__KEY=VALUE`` (the name of
        ``--set SECTION.KEY=VALUE``), e.g. ``relaxation__iterations=20``.

    Returns
    -------
    TopoMap

    Raises
    ------
    MapError, ModelError, ConfigError, SettingError
        The same exceptions (and exit codes) as ``topomap build``; all are
        :class:`topomap.TopomapError`.

    Examples
    --------
    >>> import topomap
    >>> tm = topomap.build("office.yaml", doors_as_edges=True)   # doctest: +SKIP
    >>> tm.graph.number_of_nodes(), tm.write("office.graphml")   # doctest: +SKIP
    """
    from topomap.config import Config
    from topomap.grid import Grid
    from topomap.model import Model

    if config is None:
        cfg = load_config(None)
    elif isinstance(config, Config):
        cfg = config
    elif isinstance(config, (str, os.PathLike)):
        cfg = load_config(config)
    else:
        raise UsageError(f"config must be a Config or the path of a settings YAML, found {type(config).__name__}")
    cfg = merge_settings(cfg, settings)

    if model is None:
        mdl, model_name = load_model(None), "default model"
    elif isinstance(model, Model):
        mdl, model_name = model, "model"
    elif isinstance(model, (str, os.PathLike)):
        mdl, model_name = load_model(model), str(model)
    else:
        raise UsageError(f"model must be a Model or the path of a model file, found {type(model).__name__}")

    if isinstance(map_or_path, Grid):
        grid = map_or_path
    elif isinstance(map_or_path, (str, os.PathLike)):
        from topomap.grid import load_map as _load_map

        grid = _load_map(map_or_path, max_cells=cfg.map.max_cells)
    else:
        raise UsageError(f"build() takes a Grid or the path of a map, found {type(map_or_path).__name__}")

    return build_loaded(grid, mdl, cfg, doors_as_edges=doors_as_edges, model_name=model_name,
                        progress=progress)


def build_loaded(grid, model, config, *, doors_as_edges: bool = False, model_name: str = "model",
                 progress: Callable[[str, float], None] | None = None, graph_class=None) -> TopoMap:
    """:func:`build` on a loaded grid, model and settings (``model_name`` names the model in
    errors); the one place both :func:`build` and ``topomap build`` run the pipeline.
    ``graph_class`` is the class of ``.graph``: ``networkx.Graph`` (None) or
    :class:`topomap.simplegraph.Graph` (the command line's, which writes the same bytes
    without importing networkx)."""
    from topomap.pipeline import build as pipeline_build

    t0 = time.perf_counter()
    result = pipeline_build(grid, model, config, doors_as_edges=bool(doors_as_edges), model_name=model_name,
                            progress=progress, graph_class=graph_class)
    seconds = time.perf_counter() - t0
    return TopoMap(graph=result.graph, labels=result.labels, raw_labels=result.raw_labels,
                   segments=result.segments, classes=tuple(model.classes), grid=grid, seconds=seconds,
                   stage_seconds=dict(result.seconds), model=model, config=config, result=result)


__all__ = ["FORMATS", "GRAPH_FORMATS", "PICTURE_FORMATS", "TopoMap", "build", "build_loaded", "check_legend",
           "infer_format", "load_config", "load_legend", "load_map", "load_model", "merge_settings"]
