"""A one-line progress bar on stderr, drawn only when stderr is a terminal (never under -q)."""

from __future__ import annotations

import shutil
import sys
import time

# Share of a single build's time each stage ends at (classify dominates; measured on the
# benchmark maps: classify ~85 %, relax ~8 %, regions/graph the rest).
_STAGE_END = {"classify": 0.85, "relax": 0.93, "graph": 1.0}


def stage_fraction(stage: str, frac: float) -> float:
    """How far one build is, 0-1, from the pipeline's ``progress(stage, fraction)``."""
    if stage == "classify":
        return _STAGE_END["classify"] * max(0.0, min(1.0, frac))
    return _STAGE_END.get(stage, 0.0)


class ProgressBar:
    """``topomap: [#######.........]  3/24 maps  12 s  office_a: classify``

    ``enabled`` is decided once: stderr is a terminal and not quiet. Lines printed through
    :meth:`line` appear above the bar, which is redrawn below them.
    """

    def __init__(self, total: int, *, quiet: bool = False, stream=None, unit: str = "maps"):
        self.stream = stream or sys.stderr
        self.total = max(1, int(total))
        self.unit = unit
        try:
            tty = self.stream.isatty()
        except (AttributeError, ValueError):
            tty = False
        self.enabled = tty and not quiet
        self.done = 0.0
        self.label = ""
        self.t0 = time.monotonic()
        self._last = 0.0
        self._shown = False

    def update(self, done: float | None = None, label: str | None = None, *, force: bool = False) -> None:
        if done is not None:
            self.done = max(0.0, min(float(done), float(self.total)))
        if label is not None:
            self.label = label
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last < 0.1:
            return
        self._last = now
        self._draw()

    def _draw(self) -> None:
        cols = shutil.get_terminal_size((80, 20)).columns
        width = 24
        filled = int(round(width * self.done / self.total))
        count = f"{int(self.done)}/{self.total} {self.unit}" if self.total > 1 else f"{100 * self.done:.0f} %"
        text = f"topomap: [{'#' * filled}{'.' * (width - filled)}] {count}  {time.monotonic() - self.t0:.0f} s"
        if self.label:
            text += f"  {self.label}"
        self.stream.write("\r\x1b[K" + text[: max(10, cols - 1)])
        self.stream.flush()
        self._shown = True

    def line(self, text: str) -> None:
        """Print ``text`` as its own line (above the bar when it is shown)."""
        if self._shown:
            self.stream.write("\r\x1b[K")
        self.stream.write(text + "\n")
        self.stream.flush()
        if self._shown:
            self._draw()

    def close(self) -> None:
        if self._shown:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
            self._shown = False
        self.enabled = False
