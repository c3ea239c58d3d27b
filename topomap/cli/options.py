"""Options and helpers shared by the subcommands."""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

ConfigOpt = Annotated[
    Optional[Path], typer.Option("--config", help="YAML file of settings (any subset of configs/default.yaml).")
]
SetOpt = Annotated[
    Optional[list[str]],
    typer.Option("--set", help="Override one setting: SECTION.KEY=VALUE (repeatable).", metavar="KEY=VALUE"),
]
ModelOpt = Annotated[
    Optional[Path], typer.Option("--model", "-m", help="Model file (default: the shipped default model).")
]
LegendOpt = Annotated[
    Optional[Path], typer.Option("--legend", help="Legend YAML: class → grey values / colours.")
]
ResolutionOpt = Annotated[
    Optional[float],
    typer.Option("--resolution", help="Map resolution in m/cell (overrides the YAML or the default).", min=1e-9),
]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="Only errors on stderr.")]
VerboseOpt = Annotated[bool, typer.Option("--verbose", "-v", help="More detail on stderr.")]
OverwriteOpt = Annotated[bool, typer.Option("--overwrite", help="Replace existing output files.")]


class _Formatter(logging.Formatter):
    """``topomap: warning: message`` — the same shape as the CLI's own messages."""

    def format(self, record: logging.LogRecord) -> str:
        level = "" if record.levelno < logging.WARNING else record.levelname.lower() + ": "
        return f"topomap: {level}{record.getMessage()}"


class _ReporterHandler(logging.Handler):
    """Log records go out through the reporter, so they print above a progress bar."""

    def __init__(self, reporter: "Reporter"):
        super().__init__()
        self.reporter = reporter

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.reporter._emit(self.format(record))
        except Exception:  # noqa: BLE001 - logging must never break a command
            self.handleError(record)


class Reporter:
    """Messages and progress for the user, on stderr; silent with ``-q``."""

    def __init__(self, *, quiet: bool = False, verbose: bool = False):
        self.quiet = quiet
        self.verbose = verbose
        handler = _ReporterHandler(self)
        handler.setFormatter(_Formatter())
        # Other libraries (PIL, numba) speak only of warnings; -v shows topomap's own detail.
        logging.basicConfig(level=logging.ERROR if quiet else logging.WARNING, handlers=[handler],
                            force=True)
        logging.getLogger("topomap").setLevel(
            logging.ERROR if quiet else (logging.DEBUG if verbose else logging.WARNING))
        self.bar = None  # a ProgressBar: messages then print above it

    def _emit(self, text: str) -> None:
        if self.bar is not None and self.bar.enabled:
            self.bar.line(text)
        else:
            print(text, file=sys.stderr, flush=True)

    def info(self, message: str) -> None:
        if not self.quiet:
            self._emit(f"topomap: {message}")

    def progress(self, message: str) -> None:
        """A stage of a long job: shown on a terminal or with -v (unless a progress bar shows
        it), never with -q."""
        if self.quiet or (self.bar is not None and self.bar.enabled):
            return
        if self.verbose or sys.stderr.isatty():
            self._emit(f"topomap: {message}")

    def detail(self, message: str) -> None:
        if self.verbose and not self.quiet:
            self._emit(f"topomap: {message}")

    def warn(self, message: str) -> None:
        if not self.quiet:
            self._emit(f"topomap: warning: {message}")

    def error(self, message: str) -> None:
        self._emit(f"topomap: error: {message}")


def parse_point(text: str) -> tuple[float, float]:
    """``"X,Y"`` in metres → (x, y); a usage error otherwise."""
    from topomap.errors import UsageError

    parts = text.split(",")
    try:
        x, y = (float(p) for p in parts)
    except ValueError:
        raise UsageError(f"--at {text!r}: expected X,Y in metres, e.g. --at 3.5,2.0") from None
    if not all(v == v and abs(v) != float("inf") for v in (x, y)):
        raise UsageError(f"--at {text!r}: coordinates must be finite numbers")
    return x, y


def load_grid(path: Path, *, resolution: float | None, config, reporter: Reporter):
    """Load a map and tell the user which values were assumed."""
    from topomap.grid import load_map

    grid = load_map(path, resolution=resolution, max_cells=config.map.max_cells)
    return grid  # load_map logs what it assumed (a warning; -q silences it)
