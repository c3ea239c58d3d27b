"""Label rasters, region-id rasters and overlay pictures (PIL only, no matplotlib).

All functions return :class:`PIL.Image.Image`; :func:`png_bytes` encodes one as PNG with
fixed settings and no metadata, so the same image always gives the same bytes. Image row 0
is the top of the map, as in the map image.
"""

from __future__ import annotations

import io
import math
from typing import Callable, Sequence

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from topomap.errors import LabelError, OutputError

__all__ = ["png_bytes", "render_labels", "render_segments", "render_overlay",
           "DEFAULT_PALETTE"]

# Cell states (same values as topomap.grid).
FREE, OCCUPIED, UNKNOWN = 0, 1, 2
# Grey of the map under the tint: free white-ish, occupied dark, unknown mid grey.
_STATE_GREY = {FREE: 245, OCCUPIED: 40, UNKNOWN: 170}
# Distinct tints used when the legend is grey-only (a grey tint would be invisible).
DEFAULT_PALETTE = ((66, 133, 244), (234, 67, 53), (52, 168, 83), (251, 188, 5),
                   (171, 71, 188), (0, 172, 193), (255, 112, 67), (158, 157, 36))

_PNG_COMPRESS_LEVEL = 6
# Free cells that are no place (specks, ray leaks; topomap.hygiene): lavender, untinted.
EXCLUDED_RGB = (200, 170, 225)


def png_bytes(img: Image.Image) -> bytes:
    """PNG encoding of ``img`` with fixed compression and no metadata (deterministic)."""
    buf = io.BytesIO()
    img.save(buf, format="PNG", compress_level=_PNG_COMPRESS_LEVEL, optimize=False)
    return buf.getvalue()


def _rgb_table(colours) -> np.ndarray:
    """(K, 3) uint8 from a list of RGB triples or grey values 0-255."""
    out = []
    for i, c in enumerate(colours):
        if isinstance(c, (int, np.integer)):
            c = (int(c),) * 3
        c = tuple(int(v) for v in c)
        if len(c) != 3 or any(v < 0 or v > 255 for v in c):
            raise LabelError(f"legend: colour {i} must be a grey value or 3 values 0-255, "
                             f"found {c}")
        out.append(c)
    return np.array(out, dtype=np.uint8).reshape(-1, 3)


def _check_labels(labels, n_classes: int) -> np.ndarray:
    lab = np.asarray(labels)
    if lab.ndim != 2 or (lab.size and not np.issubdtype(lab.dtype, np.integer)):
        raise LabelError(f"labels: expected a 2-D integer array, found {lab.dtype} {lab.shape}")
    if lab.size and (lab.min() < -1 or lab.max() >= n_classes):
        raise LabelError(f"labels: values must be -1..{n_classes - 1} for {n_classes} legend "
                         f"colours, found {int(lab.min())}..{int(lab.max())}")
    return lab.astype(np.int64)


def render_labels(labels, *, colours: Sequence) -> Image.Image:
    """Paint a label raster with the legend's colours.

    Parameters
    ----------
    labels : (H, W) array_like of int
        Class index per cell, -1 for cells that are not free (painted black / 0).
    colours : sequence
        Per class index an RGB triple or a grey value 0-255.

    Returns
    -------
    PIL.Image.Image
        Mode ``"L"`` if every colour is grey (r = g = b), else ``"RGB"``.
    """
    table = _rgb_table(colours)
    lab = _check_labels(labels, table.shape[0])
    lut = np.concatenate([np.zeros((1, 3), np.uint8), table])
    rgb = lut[lab + 1]
    if np.all(table == table[:, :1]):
        return Image.fromarray(np.ascontiguousarray(rgb[..., 0]), mode="L")
    return Image.fromarray(np.ascontiguousarray(rgb), mode="RGB")


def render_segments(ids) -> Image.Image:
    """16-bit grey image (mode ``"I;16"``) of region ids; 0 = not a free cell.

    Raises
    ------
    OutputError
        If there are more than 65535 regions (ids do not fit 16 bits) or ids are negative.
    """
    arr = np.asarray(ids)
    if arr.ndim != 2:
        raise OutputError(f"segments: expected a 2-D id array, found shape {arr.shape}")
    if arr.size and arr.max() > 65535:
        raise OutputError(f"segments: {int(arr.max())} regions do not fit a 16-bit PNG "
                          "(at most 65535)")
    if arr.size and arr.min() < 0:
        raise OutputError("segments: region ids must be >= 0")
    u16 = np.ascontiguousarray(arr, dtype="<u2")
    return Image.frombytes("I;16", (u16.shape[1], u16.shape[0]), u16.tobytes())


def _tints(colours) -> np.ndarray:
    table = _rgb_table(colours)
    if table.shape[0] and np.all(table == table[:, :1]):
        table = np.array([DEFAULT_PALETTE[i % len(DEFAULT_PALETTE)]
                          for i in range(table.shape[0])], np.uint8).reshape(-1, 3)
    return table


def overlay_scale(shape, *, target_px=1000, max_scale=8) -> int:
    """Integer upscale so the longer side reaches about ``target_px`` (1..max_scale)."""
    longest = max(shape) if len(shape) else 1
    return int(max(1, min(max_scale, math.ceil(target_px / max(longest, 1)))))


def _overlay_base(state, lab, ids, tints, alpha, s, excluded=None) -> np.ndarray:
    """(H s, W s, 3) uint8: the map in grey, free cells tinted by class, region borders dark.

    Every cell's colour depends only on its state and label, so it is one look-up in a small
    table (on the 2050 x 2314 benchmark map 0.35 s of float arithmetic per cell became ~0.05 s).
    A border is one dark pixel line on the cell edge where the region id changes between two
    regions: the first pixel row (column) of the lower (right) cell of the pair.
    """
    H, W = lab.shape
    n = tints.shape[0]
    grey = np.full(3, _STATE_GREY[UNKNOWN], np.float64)
    grey[FREE] = _STATE_GREY[FREE]
    grey[OCCUPIED] = _STATE_GREY[OCCUPIED]
    # table[state, 1 + label]: column 0 is "not free" (the grey), then one tint per class
    table = np.repeat(grey[:, None, None], n + 1, axis=1).repeat(3, axis=2)
    table[:, 1:] = (1 - alpha) * table[:, 1:] + alpha * tints[None, :, :].astype(np.float64)
    table = np.rint(table).astype(np.uint8)
    code = np.clip(state, 0, 2).astype(np.intp) * (n + 1) + (lab.astype(np.intp) + 1)
    img = table.reshape(-1, 3)[code]
    if excluded is not None:
        img[excluded] = EXCLUDED_RGB
    dv = (ids[1:, :] != ids[:-1, :]) & (ids[1:, :] > 0) & (ids[:-1, :] > 0)
    dh = (ids[:, 1:] != ids[:, :-1]) & (ids[:, 1:] > 0) & (ids[:, :-1] > 0)
    if s > 1:
        img = np.repeat(np.repeat(img, s, axis=0), s, axis=1)
    edge = np.zeros((H, s, W, s), bool)  # [cell row, pixel row in it, cell column, pixel column]
    edge[1:, 0, :, :] = dv[:, :, None]
    edge[:, :, 1:, 0] |= dh[:, None, :]
    img[edge.reshape(H * s, W * s)] = (60, 60, 60)
    return img


def render_overlay(state, labels, regions, G, *, colours: Sequence, to_cell: Callable,
                   classes: Sequence[str] | None = None, door_class="doorway",
                   legend=True, alpha=0.45, target_px=1000,
                   max_scale=8, excluded=None) -> Image.Image:
    """The map with coloured regions and the topological graph drawn on top.

    Parameters
    ----------
    state : (H, W) array_like of uint8
        Cell states FREE=0, OCCUPIED=1, UNKNOWN=2 (free white-ish, occupied dark, unknown
        mid grey).
    labels : (H, W) array_like of int
        Final class per cell (-1 not free); free cells are tinted with the class colour.
    regions : Regions
        Regions of ``labels``; borders between regions are drawn as thin dark lines.
    G : networkx.Graph
        From :func:`topomap.graph.build_graph`: nodes with ``x``, ``y``, ``n_cells``,
        ``class_index``, ``label``; edges with ``x``, ``y`` (contact) and, for door edges,
        ``door_x``, ``door_y`` (the widest door; the line goes through it) and ``doors_xy``
        (every door, each marked).
    colours : sequence
        Per class an RGB triple or grey value; a grey-only legend is replaced by
        :data:`DEFAULT_PALETTE` so the tints stay visible.
    to_cell : callable
        ``to_cell(x, y) -> (row, col)``, the inverse of the grid's cell→world conversion.
    classes : sequence of str, optional
        Class names; default ``G.graph["classes"]`` (set by ``build_graph``).
    door_class : str
        Nodes of this class and door edges are marked with squares.
    legend : bool
        Draw a small legend (class names and tints) in the top-left corner.
    alpha : float
        Tint opacity, 0..1.
    target_px, max_scale : int
        Small maps are upscaled by an integer factor so the longer side reaches about
        ``target_px`` pixels, at most ``max_scale`` times.
    excluded : (H, W) array_like of bool, optional
        Free cells that are no place (``BuildResult.places.excluded``), painted lavender
        (:data:`EXCLUDED_RGB`) so what the map hygiene left out stays visible.

    Returns
    -------
    PIL.Image.Image
        RGB image of size ``(W * s, H * s)`` with ``s = overlay_scale(...)``.
    """
    st = np.asarray(state)
    if classes is None:
        classes = G.graph.get("classes")
    tints = _tints(colours)
    lab = _check_labels(labels, tints.shape[0])
    ids = np.asarray(regions.ids)
    if st.shape != lab.shape or ids.shape != lab.shape:
        raise LabelError(f"overlay: state {st.shape}, labels {lab.shape} and regions "
                         f"{ids.shape} must have the same shape")
    H, W = lab.shape
    s = overlay_scale(lab.shape, target_px=target_px, max_scale=max_scale)

    exc = None
    if excluded is not None:
        exc = np.asarray(excluded, dtype=bool)
        if exc.shape != lab.shape:
            raise LabelError(f"overlay: excluded {exc.shape} and labels {lab.shape} must have the same shape")
    img = _overlay_base(st, lab, ids, tints, float(alpha), s, exc)

    out = Image.fromarray(img, mode="RGB")
    draw = ImageDraw.Draw(out)

    def px(x, y):
        r, c = to_cell(x, y)
        return ((float(c) + 0.5) * s, (float(r) + 0.5) * s)

    big = max(H, W) * s
    # Line width grows with the picture so lines stay visible once it is scaled down.
    lw = max(1, s // 2, round(big / 700))
    # Edges first: node point → contact point (or door) → node point.
    for u, v in sorted((min(e), max(e)) for e in G.edges):
        e = G.edges[u, v]
        pts = [px(G.nodes[u]["x"], G.nodes[u]["y"])]
        # A door edge is drawn through its door; other edges through the contact point.
        if "door_x" in e and "door_y" in e:
            pts.append(px(e["door_x"], e["door_y"]))
        elif "x" in e and "y" in e:
            pts.append(px(e["x"], e["y"]))
        pts.append(px(G.nodes[v]["x"], G.nodes[v]["y"]))
        draw.line(pts, fill=(20, 20, 20), width=lw + 1)
        if lw > 2:
            draw.line(pts, fill=(255, 255, 255), width=lw - 1)
    # Nodes: dots sized by area, outlined; doorways as squares.
    r_min = max(3.0, 1.5 * s)
    r_max = max(r_min, 0.04 * big)
    for v in sorted(G.nodes):
        d = G.nodes[v]
        cx, cy = px(d["x"], d["y"])
        rad = min(r_max, max(r_min, 0.25 * math.sqrt(max(d.get("n_cells", 1), 1)) * s))
        k = int(d.get("class_index", 0))
        fill = tuple(int(c) for c in tints[k % max(len(tints), 1)]) if len(tints) else (128,) * 3
        box = [cx - rad, cy - rad, cx + rad, cy + rad]
        if d.get("label") == door_class:
            half = max(r_min, 0.7 * rad)
            draw.rectangle([cx - half, cy - half, cx + half, cy + half], fill=fill,
                           outline=(0, 0, 0), width=max(1, lw))
        else:
            draw.ellipse(box, fill=fill, outline=(0, 0, 0), width=max(1, lw))
    # Door markers of door edges (doors_as_edges): small outlined squares on top.
    door_k = list(classes).index(door_class) if classes and door_class in classes else None
    door_fill = tuple(int(c) for c in tints[door_k]) if door_k is not None else (255, 255, 255)
    for u, v in sorted((min(e), max(e)) for e in G.edges):
        e = G.edges[u, v]
        for x, y in e.get("doors_xy", ()):  # every door joining the pair
            cx, cy = px(x, y)
            half = r_min
            draw.rectangle([cx - half, cy - half, cx + half, cy + half], fill=door_fill,
                           outline=(0, 0, 0), width=max(1, lw // 2))
    if legend and classes:
        _legend(draw, classes, tints, big)
    return out


def _legend(draw: ImageDraw.ImageDraw, classes, tints, big: int) -> None:
    size = max(10, round(big / 90))
    try:
        font = ImageFont.load_default(size=size)
    except (TypeError, OSError, ImportError):  # Pillow without FreeType: fixed bitmap font
        font = ImageFont.load_default()
        size = 11
    pad, box = max(3, size // 3), size
    y = pad
    rows = []
    for i, name in enumerate(classes):
        if i >= len(tints):
            break
        rows.append((str(name), tuple(int(c) for c in tints[i])))
    if not rows:
        return
    width = pad * 3 + box + max(int(draw.textlength(n, font=font)) for n, _ in rows)
    draw.rectangle([0, 0, width, pad + len(rows) * (box + pad)], fill=(255, 255, 255),
                   outline=(0, 0, 0))
    for name, col in rows:
        draw.rectangle([pad, y, pad + box, y + box], fill=col, outline=(0, 0, 0))
        draw.text((pad * 2 + box, y), name, fill=(0, 0, 0), font=font)
        y += box + pad
