"""topomap: semantic topological maps from occupancy grids.

The method is Martínez Mozos et al., *Using AdaBoost for Place Labeling and
Topological Map Building*; ``../shared/DESIGN.md`` restates every stage.

The public API (stable; everything else is internal)::

    import topomap
    grid = topomap.load_map("office.yaml")            # map_server semantics
    model = topomap.load_model()                      # None: the shipped default model
    tm = topomap.build(grid, model=model, doors_as_edges=True, relaxation__iterations=20)
    tm.graph                                          # networkx.Graph, the files' attributes
    tm.labels, tm.raw_labels, tm.segments, tm.classes, tm.grid, tm.seconds
    tm.write("office.graphml"); tm.overlay("office.png")

Settings are keywords ``SECTION__KEY=VALUE`` (``--set SECTION.KEY=VALUE``). Errors are
:class:`TopomapError` subclasses, the same the command line turns into exit codes
(``exc.exit_code``: 1 bad data, 2 usage).

``import topomap`` stays light: numpy, numba and networkx load on first use of the API.
"""

__version__ = "0.1.0"

from topomap.errors import (  # noqa: E402  (light: no third-party imports)
    ConfigError,
    LabelError,
    MapError,
    ModelError,
    OutputError,
    SettingError,
    TopomapError,
    TrajectoryError,
    UsageError,
)

_API = ("build", "load_map", "load_model", "load_config", "load_legend", "TopoMap", "FORMATS")

__all__ = [
    "__version__",
    *_API,
    "TopomapError",
    "MapError",
    "ConfigError",
    "SettingError",
    "ModelError",
    "LabelError",
    "TrajectoryError",
    "OutputError",
    "UsageError",
]


def __getattr__(name: str):
    # The API module pulls in numpy; load it on first use so `topomap --help` stays quick.
    if name in _API:
        from topomap import api

        value = getattr(api, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'topomap' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_API))
