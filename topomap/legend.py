"""Legends: which grey value or colour of a labelled map means which class.

A legend is a YAML mapping ``class name → list of grey values 0-255 and/or "#rrggbb"``.
The order of the entries is the class order; ``wall`` is special: its cells are no
sample and block beams. ``configs/legend.yaml`` (the package's ``data/legend.yaml``) is
the default; ``configs/legend_ipa.yaml`` (``data/legend_ipa.yaml``, ``--legend ipa``) reads
the shared labelled benchmark maps.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from topomap.config import load_shipped_yaml, parse_yaml
from topomap.errors import LabelError

WALL = "wall"
_HEX = re.compile(r"^#([0-9a-fA-F]{6})$")


@dataclass(frozen=True)
class Legend:
    """Class names (model order, without wall) and their colours.

    ``colours[k]`` are the RGB triples of class k; ``wall`` the RGB triples of walls.
    ``source`` names the file for messages.
    """

    classes: tuple[str, ...]
    colours: tuple[tuple[tuple[int, int, int], ...], ...]
    wall: tuple[tuple[int, int, int], ...]
    source: str

    @property
    def paint(self) -> list[tuple[int, int, int]]:
        """One colour per class (its first), for painting label rasters."""
        return [c[0] for c in self.colours]

    @property
    def is_grey(self) -> bool:
        """True when every painting colour is a grey value (paint an 8-bit grey image)."""
        return all(r == g == b for r, g, b in self.paint)

    def classify(self, rgb: np.ndarray, *, where: str) -> np.ndarray:
        """Class index per pixel of an ``(H, W, 3) uint8`` image; −1 for walls.

        Raises LabelError naming the first colour that is in no entry and one pixel
        (x = column, y = row from the top) where it is.
        """
        code = (rgb[..., 0].astype(np.int32) << 16) | (rgb[..., 1].astype(np.int32) << 8) | rgb[..., 2]
        table = {}
        for k, cols in enumerate(self.colours):
            for c in cols:
                table[(c[0] << 16) | (c[1] << 8) | c[2]] = k
        for c in self.wall:
            table[(c[0] << 16) | (c[1] << 8) | c[2]] = -1
        values, inverse = np.unique(code.ravel(), return_inverse=True)
        lut = np.empty(len(values), dtype=np.int16)
        for i, v in enumerate(values.tolist()):
            if v not in table:
                row, col = np.argwhere(code == v)[0]
                r, g, b = (v >> 16) & 255, (v >> 8) & 255, v & 255
                shown = str(r) if r == g == b else f"#{r:02x}{g:02x}{b:02x}"
                raise LabelError(
                    f"{where}: colour {shown} at pixel (x={col}, y={row}) is in no entry of the "
                    f"legend {self.source}"
                )
            lut[i] = table[v]
        return lut[inverse].reshape(code.shape)


def _parse_colour(value, *, where: str, name: str) -> tuple[int, int, int]:
    if isinstance(value, bool):
        raise LabelError(f"{where}: {name}: {value!r} is not a grey value 0-255 or '#rrggbb'")
    if isinstance(value, int):
        if not 0 <= value <= 255:
            raise LabelError(f"{where}: {name}: grey value {value} is outside 0-255")
        return (value, value, value)
    if isinstance(value, str) and _HEX.match(value):
        h = value[1:]
        return (int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16))
    raise LabelError(f"{where}: {name}: {value!r} is not a grey value 0-255 or '#rrggbb'")


def parse_legend(data, *, where: str) -> Legend:
    """Validate a legend document (already parsed YAML)."""
    if not isinstance(data, dict) or not data:
        raise LabelError(f"{where}: a legend must be a mapping of class name to colours")
    classes, colours, wall = [], [], ()
    seen: dict[tuple[int, int, int], str] = {}
    for name, values in data.items():
        if not isinstance(name, str) or not name:
            raise LabelError(f"{where}: class names must be strings, found {name!r}")
        if values is not None and not isinstance(values, (list, dict)):
            values = [values]  # one value; _parse_colour says what is wrong with it
        if not isinstance(values, list) or not values:
            raise LabelError(f"{where}: {name}: expected a list of grey values or colours")
        parsed = tuple(_parse_colour(v, where=where, name=name) for v in values)
        for c in parsed:
            if c in seen and seen[c] != name:
                raise LabelError(f"{where}: colour {c} is given for both {seen[c]} and {name}")
            seen[c] = name
        if name == WALL:
            wall = parsed
        else:
            classes.append(name)
            colours.append(parsed)
    if len(classes) < 2:
        raise LabelError(f"{where}: a legend needs at least two classes besides wall")
    if not wall:
        wall = ((0, 0, 0),)
    return Legend(tuple(classes), tuple(colours), wall, where)


#: Legends shipped in the package, by the name ``--legend`` also accepts.
BUILTIN = {"default": "data/legend.yaml", "ipa": "data/legend_ipa.yaml"}


def load_legend(path: str | Path | None = None) -> Legend:
    """Read a legend YAML; ``None`` gives the default legend shipped with the package, and
    the names ``default`` and ``ipa`` (when no such file exists) the shipped legends."""
    name = "default" if path is None else None
    if path is not None and str(path) in BUILTIN and not Path(path).exists():
        name = str(path)
    if name is not None:
        text = resources.files("topomap").joinpath(BUILTIN[name]).read_text(encoding="utf-8")
        where = f"{name} legend"
    else:
        path = Path(path)
        where = str(path)
        if path.is_dir():
            raise LabelError(f"{path}: cannot read legend (is a folder, expected a legend YAML)")
        if not path.exists():
            raise LabelError(f"{path}: cannot read legend (the file does not exist)")
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise LabelError(f"{path}: cannot read legend ({exc.__class__.__name__})") from None
    data = load_shipped_yaml(text) if name is not None else parse_yaml(text, where, LabelError)
    return parse_legend(data, where=where)
