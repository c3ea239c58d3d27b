"""Map loading with map_server semantics, cell <-> world conversion, saving."""

from __future__ import annotations

import logging
import math
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from topomap.errors import ConfigError, MapError
from topomap.grid import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    Grid,
    MapMeta,
    grid_from_state,
    load_map,
    read_map_yaml,
    save_map,
)

DATA = Path(__file__).parent / "data" / "maps"
F, O, U = FREE, OCCUPIED, UNKNOWN


# ----------------------------------------------------------------- helpers
def write_yaml(folder: Path, name: str, image: str | None, **fields) -> Path:
    """A map YAML; ``fields`` override the defaults; a value of None drops the key."""
    doc = {"image": image, "resolution": 0.05, "origin": "[0.0, 0.0, 0.0]", "negate": 0,
           "occupied_thresh": 0.65, "free_thresh": 0.196}
    doc.update(fields)
    lines = [f"{k}: {v}" for k, v in doc.items() if v is not None]
    path = folder / name
    path.write_text("\n".join(lines) + "\n")
    return path


def load_with(tmp_path: Path, image: Image.Image | bytes, suffix=".png", **fields) -> Grid:
    """Save ``image`` to tmp_path and load it through a YAML with ``fields``."""
    img = tmp_path / f"m{suffix}"
    if isinstance(image, bytes):
        img.write_bytes(image)
    else:
        image.save(img)
    return load_map(write_yaml(tmp_path, "m.yaml", img.name, **fields))


def grey(values) -> Image.Image:
    return Image.fromarray(np.array(values, dtype=np.uint8))


def png_chunk(kind: bytes, data: bytes) -> bytes:
    return (struct.pack(">I", len(data)) + kind + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))


def png_header(width: int, height: int) -> bytes:
    """A ~60-byte PNG (8-bit grey) claiming width x height, with a token of pixel data."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", ihdr)
            + png_chunk(b"IDAT", zlib.compress(b"\x00" * 16)) + png_chunk(b"IEND", b""))


# ----------------------------------------------------------------- hand-made files
def test_hand_made_p2_with_yaml():
    g = load_map(DATA / "tiny.yaml")
    expected = np.array([[O, O, O, O], [O, F, F, U], [O, O, O, O]], dtype=np.uint8)
    np.testing.assert_array_equal(g.state, expected)
    assert g.shape == (3, 4)
    assert g.resolution == 0.1 and g.origin == (1.0, 2.0, 0.0)
    assert g.meta.mode == "trinary" and g.meta.defaults == ()
    assert g.meta.image == DATA / "tiny.pgm"
    # the image path finds its sidecar too
    g2 = load_map(DATA / "tiny.pgm")
    np.testing.assert_array_equal(g2.state, expected)
    assert g2.meta.source == DATA / "tiny.yaml"


def test_p5_and_p2_agree(tmp_path):
    vals = np.array([[0, 254, 205], [255, 100, 180]], dtype=np.uint8)
    (tmp_path / "a.pgm").write_bytes(b"P5\n3 2\n255\n" + vals.tobytes())
    (tmp_path / "b.pgm").write_text("P2\n3 2\n255\n" + " ".join(map(str, vals.ravel())) + "\n")
    a = load_map(tmp_path / "a.pgm")
    b = load_map(tmp_path / "b.pgm")
    # 100: occ 0.608 -> unknown; 180: occ 0.294 -> unknown; 205: occ 0.19608 > 0.196 -> unknown
    np.testing.assert_array_equal(a.state, [[O, F, U], [F, U, U]])
    np.testing.assert_array_equal(a.state, b.state)


# ----------------------------------------------------------------- trinary
def test_trinary_default_thresholds_grey(tmp_path):
    # occ = 1 - v/255: 0 -> 1.0, 89 -> 0.651 (> 0.65), 90 -> 0.647, 205 -> 0.19608, 206 -> 0.192
    g = load_with(tmp_path, grey([[0, 89, 90, 205, 206, 255]]))
    np.testing.assert_array_equal(g.state, [[O, O, U, U, F, F]])


def test_benchmark_convention_250_free_249_occupied(tmp_path):
    g = load_with(tmp_path, grey([[250, 249, 255, 0]]), occupied_thresh=0.02, free_thresh=0.02)
    np.testing.assert_array_equal(g.state, [[F, O, F, O]])


def test_thresholds_are_strict(tmp_path):
    # v = 0 gives occ exactly 1.0: not > occupied_thresh 1.0; v = 255 gives occ exactly 0.0:
    # not < free_thresh 0.0. Both are unknown.
    with pytest.raises(MapError, match=r"has no free cells \(0 occupied, 2 unknown"):
        load_with(tmp_path, grey([[0, 255]]), occupied_thresh=1.0, free_thresh=0.0)


def test_thresholds_strict_with_free_cell(tmp_path):
    # raw mode makes exact values easy: v/100 exactly 0.5 is neither > 0.5 nor < 0.5
    g = load_with(tmp_path, grey([[49, 50, 51]]), mode="raw", occupied_thresh=0.5,
                  free_thresh=0.5)
    np.testing.assert_array_equal(g.state, [[F, U, O]])


def test_negate_swaps(tmp_path):
    g = load_with(tmp_path, grey([[0, 254, 205, 255]]), negate=1)
    # occ = shade: 0 -> 0 free, 254 -> 0.996 occupied, 205 -> 0.804 occupied, 255 -> occupied
    np.testing.assert_array_equal(g.state, [[F, O, O, O]])
    g = load_with(tmp_path, grey([[0, 254]]), negate="true")
    np.testing.assert_array_equal(g.state, [[F, O]])


def test_rgb_channels_are_averaged_not_luminance(tmp_path):
    rgb = np.array([[[255, 255, 255], [0, 0, 0], [255, 255, 0], [0, 0, 255]]], dtype=np.uint8)
    g = load_with(tmp_path, Image.fromarray(rgb))
    # (255,255,0): mean 170, occ 0.333 -> unknown (luminance 226 would have been free);
    # (0,0,255): mean 85, occ 0.667 -> occupied
    np.testing.assert_array_equal(g.state, [[F, O, U, O]])


def test_rgba_trinary_averages_alpha_in(tmp_path):
    rgba = np.array([[[255, 255, 255, 255], [255, 255, 255, 0], [0, 0, 0, 255], [0, 0, 0, 0]]],
                    dtype=np.uint8)
    g = load_with(tmp_path, Image.fromarray(rgba))
    # shade = (R+G+B+A)/4/255: transparent white 0.75 -> occ 0.25 -> unknown
    np.testing.assert_array_equal(g.state, [[F, U, O, O]])


def test_la_counts_grey_three_times(tmp_path):
    # map_server sees R = G = B = v plus alpha: shade (3v + a)/4. For v=255, a=0 that is
    # 0.75 (occ 0.25 -> free with free_thresh 0.3); averaging (v + a)/2 would give occ 0.5.
    la = np.array([[[255, 0], [255, 255], [0, 255]]], dtype=np.uint8)
    g = load_with(tmp_path, Image.fromarray(la, mode="LA"), free_thresh=0.3)
    np.testing.assert_array_equal(g.state, [[F, F, O]])


def test_palette_png(tmp_path):
    im = Image.new("P", (3, 1))
    im.putpalette([255, 255, 255, 0, 0, 0, 200, 200, 200] + [0] * (253 * 3))
    im.putdata([0, 1, 2])
    g = load_with(tmp_path, im)
    # 200: occ 0.216 -> unknown
    np.testing.assert_array_equal(g.state, [[F, O, U]])


def test_palette_png_with_transparency(tmp_path):
    im = Image.new("P", (3, 1))
    im.putpalette([255, 255, 255, 0, 0, 0, 255, 255, 255] + [0] * (253 * 3))
    im.putdata([0, 1, 2])
    im.save(tmp_path / "m.png", transparency=0)  # index 0 (white) is transparent
    g = load_map(write_yaml(tmp_path, "m.yaml", "m.png"))
    # transparent white: shade (3*255 + 0)/4/255 = 0.75 -> occ 0.25 -> unknown, as for RGBA
    np.testing.assert_array_equal(g.state, [[U, O, F]])
    g = load_map(write_yaml(tmp_path, "m.yaml", "m.png", mode="scale", free_thresh=0.3))
    np.testing.assert_array_equal(g.state, [[U, O, F]])
    g = load_map(write_yaml(tmp_path, "m.yaml", "m.png", free_thresh=0.3))
    np.testing.assert_array_equal(g.state, [[F, O, F]])  # trinary: alpha only averaged in


def test_one_bit_png_and_bmp(tmp_path):
    im = Image.fromarray(np.array([[True, False, True]]))
    assert im.mode == "1"
    g = load_with(tmp_path, im)
    np.testing.assert_array_equal(g.state, [[F, O, F]])
    g = load_with(tmp_path, grey([[254, 0, 205]]), suffix=".bmp")
    np.testing.assert_array_equal(g.state, [[F, O, U]])
    rgb = np.array([[[255, 255, 255], [255, 255, 0]]], dtype=np.uint8)
    g = load_with(tmp_path, Image.fromarray(rgb), suffix=".bmp")
    np.testing.assert_array_equal(g.state, [[F, U]])


# ----------------------------------------------------------------- scale, raw
def test_scale_mode_alpha_not_opaque_is_unknown(tmp_path):
    rgba = np.array([[[255, 255, 255, 255], [255, 255, 255, 254], [0, 0, 0, 255],
                      [0, 0, 0, 10], [150, 150, 150, 255]]], dtype=np.uint8)
    g = load_with(tmp_path, Image.fromarray(rgba), mode="scale")
    # 150: occ 0.41, between the thresholds -> map_server would give 43; we say unknown
    np.testing.assert_array_equal(g.state, [[F, U, O, U, U]])


def test_scale_mode_grey_without_alpha(tmp_path):
    g = load_with(tmp_path, grey([[255, 0, 150]]), mode="scale")
    np.testing.assert_array_equal(g.state, [[F, O, U]])
    g = load_with(tmp_path, grey([[255, 0, 150]]), mode="Scale", negate=1)  # case-insensitive
    np.testing.assert_array_equal(g.state, [[O, F, U]])


def test_raw_mode(tmp_path):
    # v is an occupancy percentage: 0 free, 50 in between, 100 occupied, > 100 unknown
    g = load_with(tmp_path, grey([[0, 19, 20, 50, 65, 66, 100, 101, 255]]), mode="raw")
    np.testing.assert_array_equal(g.state, [[F, F, U, U, U, O, O, U, U]])


def test_raw_mode_ignores_negate(tmp_path):
    a = load_with(tmp_path, grey([[0, 100, 255]]), mode="raw", negate=0)
    b = load_with(tmp_path, grey([[0, 100, 255]]), mode="raw", negate=1)
    np.testing.assert_array_equal(a.state, [[F, O, U]])
    np.testing.assert_array_equal(a.state, b.state)


# ----------------------------------------------------------------- coordinates
@pytest.fixture
def grid34():
    state = np.zeros((3, 4), dtype=np.uint8)
    return grid_from_state(state, resolution=0.5, origin=(10.0, -2.0, 0.0))


def test_y_flip_top_left_has_largest_y(grid34):
    x, y = grid34.cell_to_world(0, 0)
    assert (x, y) == (10.25, -2.0 + 2.5 * 0.5)
    x, y = grid34.cell_to_world(2, 0)  # bottom-left cell
    assert (x, y) == (10.25, -1.75)
    xs, ys = grid34.cell_to_world(np.arange(3), np.zeros(3))
    assert np.all(np.diff(ys) < 0)
    assert grid34.world_to_cell(10.25, -0.75) == (0, 0)
    # the origin itself is the lower-left corner: the point just inside is cell (H-1, 0)
    assert grid34.world_to_cell(10.0 + 1e-9, -2.0 + 1e-9) == (2, 0)
    # corners with float indices: top-left corner of the map
    assert grid34.cell_to_world(-0.5, -0.5) == (10.0, -0.5)


def test_round_trip_yaw_zero(grid34):
    rows, cols = np.meshgrid(np.arange(3), np.arange(4), indexing="ij")
    x, y = grid34.cell_to_world(rows, cols)
    r, c = grid34.world_to_cell(x, y)
    np.testing.assert_array_equal(r, rows)
    np.testing.assert_array_equal(c, cols)
    assert r.dtype == np.int64


def test_round_trip_and_rotation_yaw_nonzero():
    g = grid_from_state(np.zeros((5, 7), dtype=np.uint8), resolution=0.2,
                        origin=(1.0, 2.0, math.pi / 2))
    # yaw 90°: the map's +x (columns) points to world +y, its +y (up) to world -x
    x, y = g.cell_to_world(4, 0)  # bottom-left cell centre, local (0.1, 0.1)
    assert x == pytest.approx(1.0 - 0.1) and y == pytest.approx(2.0 + 0.1)
    x, y = g.cell_to_world(4, 6)  # local (1.3, 0.1)
    assert x == pytest.approx(0.9) and y == pytest.approx(3.3)
    rng = np.random.default_rng(0)
    for yaw in (0.3, -2.0, math.pi):
        g = grid_from_state(np.zeros((5, 7), dtype=np.uint8), resolution=0.2,
                            origin=(1.0, 2.0, yaw))
        rows = rng.integers(0, 5, 50)
        cols = rng.integers(0, 7, 50)
        r, c = g.world_to_cell(*g.cell_to_world(rows, cols))
        np.testing.assert_array_equal(r, rows)
        np.testing.assert_array_equal(c, cols)
        # distances are preserved by the rotation
        x, y = g.cell_to_world(np.array([0, 0]), np.array([0, 6]))
        assert math.hypot(x[1] - x[0], y[1] - y[0]) == pytest.approx(1.2)


def test_points_outside_and_contains(grid34):
    r, c = grid34.world_to_cell(9.9, -2.1)  # left of and below the map
    assert (r, c) == (3, -1)
    assert not grid34.contains(r, c)
    assert grid34.contains(0, 0) and grid34.contains(2, 3)
    assert not grid34.contains(0, 4) and not grid34.contains(-1, 0)
    np.testing.assert_array_equal(grid34.contains(np.array([0, 3]), np.array([0, 0])),
                                  [True, False])


# ----------------------------------------------------------------- grid properties
def test_grid_properties_and_summary():
    state = np.array([[O, F, F], [U, F, O]], dtype=np.uint8)
    before = state.copy()
    g = grid_from_state(state, resolution=0.1)
    assert g.n_free == 3 and g.free_area_m2 == pytest.approx(0.03)
    np.testing.assert_array_equal(g.free, state == F)
    np.testing.assert_array_equal(g.blocking(), state != F)
    np.testing.assert_array_equal(g.blocking(unknown_blocks=False), state == O)
    with pytest.raises(ValueError):
        g.state[0, 0] = F
    with pytest.raises(ValueError):
        g.free[0, 0] = True
    state[0, 0] = F  # the grid holds its own copy
    assert g.state[0, 0] == O
    np.testing.assert_array_equal(before, [[O, F, F], [U, F, O]])
    s = g.summary()
    assert s["width"] == 3 and s["height"] == 2
    assert (s["n_free"], s["n_occupied"], s["n_unknown"]) == (3, 2, 1)
    assert s["thresholds"] == {"occupied": 0.65, "free": 0.196}
    assert all(type(v) in (int, float, str, bool, list, dict) for v in s.values())


def test_grid_rejects_bad_state():
    with pytest.raises(MapError, match="values must be 0"):
        grid_from_state(np.array([[3]]), resolution=0.1)
    with pytest.raises(MapError, match="2-D"):
        grid_from_state(np.zeros(3), resolution=0.1)
    with pytest.raises(ConfigError, match="resolution"):
        grid_from_state(np.zeros((2, 2)), resolution=0)


# ----------------------------------------------------------------- defaults, override, sidecar
def test_image_alone_uses_map_saver_defaults(tmp_path, caplog):
    path = tmp_path / "plain.png"
    grey([[254, 0]]).save(path)
    with caplog.at_level(logging.WARNING, logger="topomap.grid"):
        g = load_map(path)
    m = g.meta
    assert (m.resolution, m.occupied_thresh, m.free_thresh) == (0.05, 0.65, 0.196)
    assert m.origin == (0.0, 0.0, 0.0) and not m.negate and m.mode == "trinary"
    assert set(m.defaults) == {"resolution", "origin", "negate", "occupied_thresh",
                               "free_thresh", "mode"}
    assert m.source == path
    assert "assumed resolution 0.05 m" in m.assumed()
    assert "assumed resolution 0.05 m" in caplog.text and "plain.png" in caplog.text


def test_resolution_override(tmp_path):
    path = tmp_path / "plain.png"
    grey([[254, 0]]).save(path)
    g = load_map(path, resolution=0.1)
    assert g.resolution == 0.1 and "resolution" not in g.meta.defaults
    assert "free_thresh" in g.meta.defaults
    g = load_map(DATA / "tiny.yaml", resolution=0.25)
    assert g.resolution == 0.25
    with pytest.raises(ConfigError, match="resolution must be a positive number"):
        load_map(path, resolution=-1.0)


def test_sidecar_without_image_key_and_mismatch(tmp_path):
    grey([[254, 0]]).save(tmp_path / "a.png")
    grey([[254, 254]]).save(tmp_path / "b.png")
    write_yaml(tmp_path, "a.yaml", None, resolution=0.2)
    g = load_map(tmp_path / "a.png")
    assert g.resolution == 0.2
    write_yaml(tmp_path, "a.yaml", "b.png")
    with pytest.raises(MapError, match=r"a\.yaml: image names b\.png, not a\.png"):
        load_map(tmp_path / "a.png")
    # loading the YAML itself follows its image key
    assert load_map(tmp_path / "a.yaml").n_free == 2


def test_no_free_cells(tmp_path):
    path = tmp_path / "wall.png"
    grey([[0, 0], [0, 205]]).save(path)
    with pytest.raises(MapError, match=r"wall\.png: has no free cells \(3 occupied, 1 unknown"):
        load_map(path)


def test_one_cell_map(tmp_path):
    path = tmp_path / "one.pgm"
    path.write_bytes(b"P5\n1 1\n255\n\xfe")
    g = load_map(path)
    assert g.shape == (1, 1) and g.n_free == 1


# ----------------------------------------------------------------- YAML errors
@pytest.fixture
def img(tmp_path):
    grey([[254, 0]]).save(tmp_path / "office.png")
    return "office.png"


@pytest.mark.parametrize("fields, message", [
    ({"resolution": None}, r"office\.yaml: missing required key 'resolution'"),
    ({"image": None}, r"office\.yaml: missing required key 'image'"),
    ({"free_thresh": None}, r"office\.yaml: missing required key 'free_thresh'"),
    ({"free_tresh": 0.2}, r"office\.yaml: unknown key 'free_tresh'"),
    ({"resolution": "fine"}, r"office\.yaml: resolution must be a number, found 'fine'"),
    ({"resolution": "true"}, r"office\.yaml: resolution must be a number, found True"),
    ({"resolution": 0}, r"office\.yaml: resolution must be > 0 metres per cell, found 0"),
    ({"resolution": -0.05}, r"office\.yaml: resolution must be > 0"),
    ({"resolution": ".nan"}, r"office\.yaml: resolution must be a number"),
    ({"origin": "[0.0, 0.0]"}, r"office\.yaml: origin must have 3 numbers \[x, y, yaw\], found 2"),
    ({"origin": "[0, a, 0]"}, r"office\.yaml: origin must have 3 numbers \[x, y, yaw\], found \["),
    ({"origin": "5"}, r"office\.yaml: origin must have 3 numbers"),
    ({"occupied_thresh": 1.5}, r"office\.yaml: occupied_thresh must be in \[0, 1\], found 1\.5"),
    ({"free_thresh": -0.1}, r"office\.yaml: free_thresh must be in \[0, 1\], found -0\.1"),
    ({"free_thresh": 0.7}, r"office\.yaml: free_thresh \(0\.7\) is above occupied_thresh \(0\.65\)"),
    ({"negate": 2}, r"office\.yaml: negate must be 0, 1, true or false, found 2"),
    ({"negate": "maybe"}, r"office\.yaml: negate must be 0, 1, true or false, found 'maybe'"),
    ({"mode": "binary"}, r"office\.yaml: mode must be one of trinary, scale, raw, found 'binary'"),
    ({"image": "missing.png"}, r"office\.yaml: image .*missing\.png does not exist"),
    ({"image": "''"}, r"office\.yaml: image must be a non-empty file name"),
    ({"image": "sub"}, r"office\.yaml: image .*sub is a directory"),
])
def test_yaml_errors(tmp_path, img, fields, message):
    (tmp_path / "sub").mkdir()
    path = write_yaml(tmp_path, "office.yaml", **({"image": img} | fields))
    with pytest.raises(MapError, match=message):
        load_map(path)


def test_yaml_not_yaml_not_mapping_empty(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("image: [unclosed\n")
    with pytest.raises(MapError, match=r"bad\.yaml: is not valid YAML at line"):
        read_map_yaml(p)
    p.write_text("- a\n- b\n")
    with pytest.raises(MapError, match=r"bad\.yaml: must be a mapping of keys to values, found a list"):
        read_map_yaml(p)
    p.write_text("")
    with pytest.raises(MapError, match=r"bad\.yaml: is empty, expected a mapping"):
        read_map_yaml(p)
    p.write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(MapError, match=r"bad\.yaml: is not a text file"):
        read_map_yaml(p)
    with pytest.raises(MapError, match=r"nothere\.yaml: does not exist"):
        load_map(tmp_path / "nothere.yaml")


def test_yaml_image_relative_to_yaml_folder_and_absolute(tmp_path, monkeypatch):
    (tmp_path / "maps").mkdir()
    grey([[254, 0]]).save(tmp_path / "maps" / "office.png")
    y = write_yaml(tmp_path / "maps", "office.yaml", "office.png")
    monkeypatch.chdir(tmp_path)  # the image is not in the working directory
    meta = read_map_yaml(Path("maps/office.yaml"))
    assert meta.image == Path("maps/office.png")
    y2 = write_yaml(tmp_path, "abs.yaml", str(tmp_path / "maps" / "office.png"))
    assert read_map_yaml(y2).image == tmp_path / "maps" / "office.png"
    assert load_map(y).n_free == 1


def test_yaml_bool_negate_and_defaults(tmp_path, img):
    meta = read_map_yaml(write_yaml(tmp_path, "o.yaml", img, negate="false", mode="raw"))
    assert meta.negate is False and meta.mode == "raw" and meta.defaults == ()
    meta = read_map_yaml(write_yaml(tmp_path, "o.yaml", img, negate=None))
    assert meta.defaults == ("negate",) and meta.negate is False
    assert meta.assumed() == "assumed negate 0"
    meta = read_map_yaml(write_yaml(tmp_path, "o.yaml", img))
    assert meta.mode == "trinary" and meta.defaults == () and meta.assumed() == ""
    # equal thresholds are fine (the benchmark convention)
    meta = read_map_yaml(write_yaml(tmp_path, "o.yaml", img, occupied_thresh=0.02,
                                    free_thresh=0.02))
    assert isinstance(meta, MapMeta) and meta.free_thresh == meta.occupied_thresh


# ----------------------------------------------------------------- bad images
def test_bad_images(tmp_path):
    zero = tmp_path / "zero.png"
    zero.write_bytes(b"")
    with pytest.raises(MapError, match=r"zero\.png: is empty \(0 bytes\)"):
        load_map(zero)

    full = tmp_path / "full.png"
    grey(np.full((40, 40), 254)).save(full)
    trunc = tmp_path / "trunc.png"
    trunc.write_bytes(full.read_bytes()[:60])
    with pytest.raises(MapError, match=r"trunc\.png: (is truncated or corrupt|cannot be read)"):
        load_map(trunc)

    text = tmp_path / "notes.png"
    text.write_text("this is not an image\n")
    with pytest.raises(MapError, match=r"notes\.png: is not an image Pillow can read"):
        load_map(text)

    folder = tmp_path / "folder.png"
    folder.mkdir()
    with pytest.raises(MapError, match=r"folder\.png: is a directory"):
        load_map(folder)

    with pytest.raises(MapError, match=r"absent\.png: does not exist"):
        load_map(tmp_path / "absent.png")


def test_16bit_and_float_images_rejected(tmp_path):
    p16 = tmp_path / "deep.png"
    Image.fromarray(np.array([[0, 65535]], dtype=np.uint16)).save(p16)
    with pytest.raises(MapError, match=r"deep\.png: 16-bit images are not supported"):
        load_map(p16)
    pgm16 = tmp_path / "deep.pgm"
    pgm16.write_bytes(b"P5\n2 1\n65535\n\x00\x00\xff\xff")
    with pytest.raises(MapError, match=r"deep\.pgm: 16-bit images are not supported"):
        load_map(pgm16)
    tif = tmp_path / "float.tif"
    Image.fromarray(np.array([[0.0, 1.0]], dtype=np.float32)).save(tif)
    with pytest.raises(MapError, match=r"float\.tif: floating-point images are not supported"):
        load_map(tif)


def test_bomb_sized_header_rejected_before_decoding(tmp_path):
    bomb = tmp_path / "bomb.png"
    bomb.write_bytes(png_header(100_000, 100_000))
    with pytest.raises(MapError, match=r"bomb\.png: is 100000 × 100000 = 1e\+10 cells, above "
                                       r"the limit of 5e\+07 cells \(setting max_cells\)"):
        load_map(bomb)
    # a header Pillow refuses by itself still becomes our error (limit raised past it)
    with pytest.raises(MapError, match=r"bomb\.png: image is too large to decode"):
        load_map(bomb, max_cells=10**11)


def test_max_cells_setting(tmp_path):
    path = tmp_path / "small.pgm"
    path.write_bytes(b"P5\n4 3\n255\n" + bytes([254]) * 12)
    with pytest.raises(MapError, match=r"small\.pgm: is 4 × 3 = 12 cells, above the limit of 11"):
        load_map(path, max_cells=11)
    assert load_map(path, max_cells=12).n_free == 12
    with pytest.raises(ConfigError, match="max_cells"):
        load_map(path, max_cells=0)


# ----------------------------------------------------------------- saving
def test_save_map_round_trip(tmp_path):
    state = np.array([[O, F, U], [F, F, O]], dtype=np.uint8)
    out = tmp_path / "saved.pgm"
    save_map(state, out, resolution=0.1, origin=(1.0, -2.0, 0.5))
    assert out.read_bytes()[:11] == b"P5\n3 2\n255\n"
    assert list(out.read_bytes()[11:]) == [0, 254, 205, 254, 254, 0]
    g = load_map(out)
    np.testing.assert_array_equal(g.state, state)
    assert g.resolution == 0.1 and g.origin == (1.0, -2.0, 0.5) and g.meta.defaults == ()
    # a Grid saves with its own resolution/origin; no temporary files are left behind
    save_map(g, tmp_path / "again.pgm")
    g2 = load_map(tmp_path / "again.yaml")
    np.testing.assert_array_equal(g2.state, state)
    assert g2.origin == g.origin
    assert sorted(p.name for p in tmp_path.iterdir()) == ["again.pgm", "again.yaml",
                                                           "saved.pgm", "saved.yaml"]


def test_save_map_as_image_and_errors(tmp_path):
    pix = np.array([[250, 249]], dtype=np.uint8)
    save_map(pix, tmp_path / "img.pgm", resolution=0.05, as_image=True)
    assert list((tmp_path / "img.pgm").read_bytes()[-2:]) == [250, 249]
    with pytest.raises(MapError, match="cell states must be 0"):
        save_map(pix, tmp_path / "x.pgm", resolution=0.05)
    with pytest.raises(ConfigError, match="resolution is required"):
        save_map(np.zeros((2, 2), np.uint8), tmp_path / "x.pgm")
    with pytest.raises(MapError, match="does not exist"):
        save_map(np.zeros((2, 2), np.uint8), tmp_path / "nope" / "x.pgm", resolution=0.1)


# ----------------------------------------------------------------- real benchmark map
OFFICE_C = Path("/work/shared/data/ipa/maps/office_c.png")


@pytest.mark.skipif(not OFFICE_C.exists(), reason="benchmark data not present")
def test_real_office_c(tmp_path):
    y = write_yaml(tmp_path, "office_c.yaml", str(OFFICE_C), resolution=0.05,
                   occupied_thresh=0.02, free_thresh=0.02)
    g = load_map(y)
    arr = np.asarray(Image.open(OFFICE_C).convert("L"))
    assert g.shape == arr.shape
    assert g.n_free == int(np.count_nonzero(arr >= 250))
    np.testing.assert_array_equal(g.free, arr >= 250)
    assert g.summary()["n_unknown"] == 0


def test_world_to_cell_float_inverts_cell_to_world():
    from topomap.grid import grid_from_state

    g = grid_from_state(np.zeros((5, 7), dtype=np.uint8), resolution=0.1, origin=(1.0, -2.0, 0.3))
    rows = np.array([0.0, 2.25, 4.0])
    cols = np.array([0.0, 3.5, 6.75])
    x, y = g.cell_to_world(rows, cols)
    r2, c2 = g.world_to_cell_float(x, y)
    np.testing.assert_allclose(r2, rows, atol=1e-12)
    np.testing.assert_allclose(c2, cols, atol=1e-12)
