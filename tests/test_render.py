import io

import numpy as np
import pytest
from PIL import Image

from topomap.errors import LabelError, OutputError
from topomap.graph import build_graph
from topomap.regions import find_regions
from topomap.render import (DEFAULT_PALETTE, overlay_scale, png_bytes, render_labels,
                            render_overlay, render_segments)

CLASSES = ["room", "corridor", "doorway"]
COLOURS = [(200, 60, 60), (60, 60, 200), (60, 200, 60)]
RES = 0.1


def read_png(data: bytes) -> np.ndarray:
    return np.array(Image.open(io.BytesIO(data)))


def toy():
    """Room – door – corridor with walls around and an unknown patch."""
    H, W = 16, 30
    state = np.ones((H, W), np.uint8)
    lab = np.full((H, W), -1)
    lab[1:15, 1:14] = 0
    lab[6:10, 14] = 2
    lab[1:15, 15:29] = 1
    state[lab >= 0] = 0
    state[12:15, 25:29] = 2
    lab[12:15, 25:29] = -1
    return state, lab


def world_fns(shape):
    H = shape[0]

    def to_world(r, c):
        return (np.asarray(c, float) + 0.5) * RES, (H - 1 - np.asarray(r, float) + 0.5) * RES

    def to_cell(x, y):
        return H - 1 + 0.5 - np.asarray(y) / RES, np.asarray(x) / RES - 0.5

    return to_world, to_cell


def graph_of(lab, **kw):
    reg = find_regions(lab)
    tw, tc = world_fns(lab.shape)
    G = build_graph(reg, lab, classes=CLASSES, confidence=np.ones(lab.shape),
                    resolution=RES, to_world=tw, **kw)
    return reg, G, tc


def test_render_labels_rgb_pixels_equal_colours():
    rng = np.random.default_rng(0)
    lab = rng.integers(-1, 3, size=(9, 13))
    img = render_labels(lab, colours=COLOURS)
    assert img.mode == "RGB" and img.size == (13, 9)
    px = np.array(img)
    for k, col in enumerate(COLOURS):
        assert np.all(px[lab == k] == col)
    assert np.all(px[lab == -1] == 0)
    assert np.array_equal(read_png(png_bytes(img)), px)


def test_render_labels_grey_legend_gives_L():
    lab = np.array([[0, 1], [2, -1]])
    img = render_labels(lab, colours=[50, (100, 100, 100), 255])
    assert img.mode == "L"
    assert np.array(img).tolist() == [[50, 100], [255, 0]]


def test_render_labels_errors():
    with pytest.raises(LabelError, match="legend colours"):
        render_labels(np.array([[3]]), colours=COLOURS)
    with pytest.raises(LabelError, match="colour 1"):
        render_labels(np.array([[0]]), colours=[(0, 0, 0), (1, 2, 300)])


def test_segments_16_bit_round_trip():
    rng = np.random.default_rng(1)
    ids = rng.integers(0, 65536, size=(7, 11)).astype(np.int32)
    ids[0, 0], ids[0, 1] = 65535, 40000  # above the int16 range
    img = render_segments(ids)
    assert img.mode == "I;16"
    back = Image.open(io.BytesIO(png_bytes(img)))
    assert back.size == (11, 7)
    assert np.array_equal(np.array(back).astype(np.int64), ids)


def test_segments_from_regions_and_too_many():
    _, lab = toy()
    reg = find_regions(lab)
    back = read_png(png_bytes(render_segments(reg.ids)))
    assert np.array_equal(back.astype(np.int32), reg.ids)
    with pytest.raises(OutputError, match="65535"):
        render_segments(np.array([[65536]]))


def blend(grey, colour, alpha=0.45):
    return tuple(int(np.rint((1 - alpha) * grey + alpha * c)) for c in colour)


def test_overlay_size_and_tints():
    state, lab = toy()
    reg, G, tc = graph_of(lab)
    img = render_overlay(state, lab, reg, G, colours=COLOURS, to_cell=tc, classes=CLASSES)
    s = overlay_scale(lab.shape)
    assert s > 1 and img.size == (lab.shape[1] * s, lab.shape[0] * s)
    assert img.mode == "RGB"
    px = np.array(img).reshape(-1, 3)
    present = {tuple(p) for p in np.unique(px, axis=0)}
    for col in COLOURS:
        assert blend(245, col) in present
    assert (40, 40, 40) in present and (170, 170, 170) in present  # walls, unknown
    # a region-border pixel line between room and door is drawn
    assert (60, 60, 60) in present
    # a room cell far from nodes and edges keeps the plain tint
    r, c = 13, 2  # (the legend box sits top-left)
    assert tuple(np.array(img)[r * s + s // 2, c * s + s // 2]) == blend(245, COLOURS[0])


def test_overlay_grey_legend_uses_palette_and_draws_door_edges():
    state, lab = toy()
    reg, G, tc = graph_of(lab, doors_as_edges=True)
    assert G.number_of_edges() == 1
    img = render_overlay(state, lab, reg, G, colours=[200, 120, 60], to_cell=tc,
                         legend=False, target_px=0)
    assert img.size == lab.shape[::-1]
    present = {tuple(p) for p in np.unique(np.array(img).reshape(-1, 3), axis=0)}
    assert blend(245, DEFAULT_PALETTE[0]) in present
    assert DEFAULT_PALETTE[2] in present  # door marker filled with the doorway tint


def test_overlay_marks_every_door_of_an_edge():
    state, lab = toy()
    lab[6:10, 14] = -1
    state[6:10, 14] = 1
    lab[2:4, 14] = 2          # two doorways join the same room and corridor
    lab[11:14, 14] = 2
    state[lab >= 0] = 0
    reg, G, tc = graph_of(lab, doors_as_edges=True)
    assert G.number_of_edges() == 1
    (_, _, e), = G.edges(data=True)
    assert len(e["doors_xy"]) == 2
    img = np.array(render_overlay(state, lab, reg, G, colours=[200, 120, 60], to_cell=tc,
                                  legend=False, target_px=600))
    s = img.shape[0] // lab.shape[0]
    for x, y in e["doors_xy"]:
        r, c = tc(x, y)
        assert tuple(img[int((r + 0.5) * s), int((c + 0.5) * s)]) == DEFAULT_PALETTE[2]


def test_overlay_png_is_deterministic():
    state, lab = toy()
    outs = []
    for _ in range(2):
        reg, G, tc = graph_of(lab.copy())
        outs.append(png_bytes(render_overlay(state, lab, reg, G, colours=COLOURS,
                                             to_cell=tc, classes=CLASSES)))
    assert outs[0] == outs[1]


def test_overlay_does_not_mutate_and_checks_shapes():
    state, lab = toy()
    reg, G, tc = graph_of(lab)
    before = (state.copy(), lab.copy(), reg.ids.copy())
    render_overlay(state, lab, reg, G, colours=COLOURS, to_cell=tc)
    assert np.array_equal(state, before[0]) and np.array_equal(lab, before[1])
    assert np.array_equal(reg.ids, before[2])
    with pytest.raises(LabelError, match="same shape"):
        render_overlay(state[:-1], lab, reg, G, colours=COLOURS, to_cell=tc)


def _naive_overlay_base(state, lab, ids, tints, alpha, s):
    # Cell by cell, pixel by pixel: grey by state, blended tint on free cells, then a dark
    # pixel wherever the upscaled id changes between two regions (row above / column left).
    H, W = lab.shape
    grey = {0: 245.0, 1: 40.0}
    img = np.zeros((H * s, W * s, 3), np.uint8)
    for r in range(H):
        for c in range(W):
            g = grey.get(int(state[r, c]), 170.0)
            rgb = np.full(3, g)
            if lab[r, c] >= 0:
                rgb = (1 - alpha) * rgb + alpha * tints[lab[r, c]].astype(np.float64)
            img[r * s:(r + 1) * s, c * s:(c + 1) * s] = np.rint(rgb).astype(np.uint8)
    up = np.repeat(np.repeat(ids, s, axis=0), s, axis=1)
    for i in range(H * s):
        for j in range(W * s):
            a = up[i, j]
            if a > 0 and ((i > 0 and 0 < up[i - 1, j] != a) or (j > 0 and 0 < up[i, j - 1] != a)):
                img[i, j] = (60, 60, 60)
    return img


@pytest.mark.parametrize("s", [1, 2, 3])
def test_overlay_base_equals_the_pixel_by_pixel_reference(s):
    from topomap.render import _overlay_base

    rng = np.random.default_rng(s)
    H, W = 11, 14
    state = rng.integers(0, 3, (H, W)).astype(np.uint8)
    lab = np.where(state == 0, rng.integers(0, 3, (H, W)), -1)
    ids = np.where(lab >= 0, rng.integers(1, 5, (H, W)), 0)
    tints = rng.integers(0, 256, (3, 3)).astype(np.uint8)
    got = _overlay_base(state, lab, ids, tints, 0.45, s)
    assert got.dtype == np.uint8 and got.shape == (H * s, W * s, 3)
    assert np.array_equal(got, _naive_overlay_base(state, lab, ids, tints, 0.45, s))
