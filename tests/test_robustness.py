"""Robustness (issue 8): every malformed input is one clear stderr line, and nothing else changes.

A corpus of malformed maps, YAMLs, models, labelled maps, legends, pose files, CARMEN logs and
settings runs through the command line (``topomap.cli.main``). Each must give exit code 1
(2 for usage), exactly one line on stderr naming the file and the problem, no traceback, no
new output file, no temporary file left behind, and an existing ``-o`` target untouched even
with ``--overwrite`` (the failure happens after the overwrite check).

The static text inputs live in ``tests/data/bad/``; binary ones (images, tampered models) are
made here, in each test's own folder. The valid model they start from is a tiny one trained
once per session on one synthetic building.
"""

from __future__ import annotations

import copy
import io
import json
import re
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
import yaml
from PIL import Image

from topomap.cli import main
from topomap.grid import FREE, OCCUPIED, UNKNOWN, load_map, save_map
from topomap.errors import MapError

BAD = Path(__file__).parent / "data" / "bad"
PRECIOUS = b"precious bytes that must survive\n"

# Default legend colours (topomap/data/legend.yaml).
ROOM, CORRIDOR, DOORWAY, WALL = (0x4E, 0x79, 0xA7), (0xF2, 0x8E, 0x2B), (0xE1, 0x57, 0x59), (0, 0, 0)


def run_cli(argv) -> tuple[int, list[str]]:
    """``main(argv)`` and the warnings it emitted: each would be extra stderr lines for a user.

    Python's default filters apply (deprecations are silent outside ``__main__``); pytest would
    otherwise swallow the warnings, and turning them into errors would change what runs.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for quiet in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
            warnings.filterwarnings("ignore", category=quiet)
        code = main([str(a) for a in argv])
    return code, [f"{w.category.__name__}: {w.message}" for w in caught]


# --------------------------------------------------------------------------- fixtures
@dataclass(frozen=True)
class Tiny:
    """A valid model trained on one synthetic building, and that building."""

    model: Path
    doc: dict
    building: Path  # folder with synth_000.pgm/.yaml, synth_000_labels.png


@pytest.fixture(scope="session")
def tiny(tmp_path_factory) -> Tiny:
    d = tmp_path_factory.mktemp("tiny")
    syn = d / "syn"
    assert main(["synth", "-o", str(syn), "--count", "1", "--seed", "1", "--max-extent-m", "15",
                 "--resolution", "0.1", "-q"]) == 0
    model = d / "tiny.json"
    assert main(["train", str(syn / "synth_000_labels.png"), "-o", str(model), "-q",
                 "--set", "training.n_samples=2000", "--set", "boosting.n_rounds=10"]) == 0
    return Tiny(model, json.loads(model.read_text()), syn)


def room_state() -> np.ndarray:
    """A 4 m × 3 m room at 0.1 m inside a 1-cell wall, unknown outside (44 × 34 cells)."""
    state = np.full((34, 44), UNKNOWN, dtype=np.uint8)
    state[1:33, 1:43] = OCCUPIED
    state[2:32, 2:42] = FREE
    return state


def room_map(d: Path, name: str = "room") -> Path:
    """The room as PGM + YAML (origin (-1, 2): x in [-0.8, 3.2], y in [2.2, 5.2] are free)."""
    save_map(room_state(), d / f"{name}.pgm", resolution=0.1, origin=(-1.0, 2.0, 0.0))
    return d / f"{name}.yaml"


def png_bytes(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(arr).save(buf, format="PNG")
    return buf.getvalue()


def labelled(classes=(ROOM, CORRIDOR, DOORWAY), extra=None) -> np.ndarray:
    """A 30 × 40 labelled picture: wall border, a room, a corridor, a doorway between."""
    img = np.zeros((30, 40, 3), dtype=np.uint8)
    img[:] = WALL
    img[1:29, 1:20] = classes[0]
    img[1:29, 22:39] = classes[1]
    if len(classes) > 2:
        img[10:14, 20:22] = classes[2]
    if extra is not None:
        img[5, 5] = extra
    return img


def map_yaml(d: Path, name: str, **changes) -> Path:
    """A map YAML beside the room image with some keys changed (None deletes a key)."""
    room_map(d)
    doc = {"image": "room.pgm", "resolution": 0.1, "origin": [-1.0, 2.0, 0.0], "negate": 0,
           "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary"}
    for k, v in changes.items():
        if v is None:
            doc.pop(k, None)
        else:
            doc[k] = v
    p = d / f"{name}.yaml"
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p


def tampered(d: Path, tiny: Tiny, name: str, edit: Callable[[dict], None]) -> Path:
    doc = copy.deepcopy(tiny.doc)
    edit(doc)
    p = d / f"{name}.json"
    p.write_text(json.dumps(doc))
    return p


def static(d: Path, name: str) -> Path:
    shutil.copy(BAD / name, d / name)
    return d / name


# --------------------------------------------------------------------------- the corpus
@dataclass(frozen=True)
class Case:
    """``make(d, tiny) -> (argv, bad)``; ``argv`` may contain ``{out}`` (the -o target)."""

    make: Callable
    fragment: str  # regex the stderr line must match
    code: int = 1
    out: str | None = None  # "new": -o target must not appear; "existing": pre-created, --overwrite
    xfail: str | None = None  # a known bug in a file this suite may not fix (strict xfail)


CASES: dict[str, Case] = {}


def case(name: str, fragment: str, *, code: int = 1, out: str | None = None, xfail: str | None = None):
    def register(fn):
        assert name not in CASES
        CASES[name] = Case(fn, fragment, code, out, xfail)
        return fn
    return register


def build_argv(bad_map: Path, tiny: Tiny, *extra) -> list:
    return ["build", bad_map, "-o", "{out}", "--model", tiny.model, *extra]


# ---- map images
def _pgm(d: Path, name: str, data: bytes) -> Path:
    p = d / name
    p.write_bytes(data)
    return p


@case("truncated_png", r"is truncated or corrupt", out="existing")
def _(d, tiny):
    data = png_bytes((np.arange(64 * 64).reshape(64, 64) % 251).astype(np.uint8))
    p = _pgm(d, "trunc.png", data[: len(data) // 2])
    return build_argv(p, tiny), p


@case("truncated_pgm", r"is truncated or corrupt")
def _(d, tiny):
    p = _pgm(d, "trunc.pgm", b"P5\n20 20\n255\n" + bytes(100))
    return ["info", p], p


@case("truncated_pgm_header", r"cannot be read as an image|not an image", out="new")
def _(d, tiny):
    p = _pgm(d, "head.pgm", b"P5\n20")
    return build_argv(p, tiny), p


@case("zero_bytes", r"is empty \(0 bytes\)")
def _(d, tiny):
    p = _pgm(d, "empty.pgm", b"")
    return ["info", p], p


@case("not_an_image", r"is not an image Pillow can read", out="new")
def _(d, tiny):
    p = _pgm(d, "notes.png", b"these are my notes, not a map\n" * 10)
    return build_argv(p, tiny), p


@case("png_16bit", r"16-bit images are not supported")
def _(d, tiny):
    p = d / "deep.png"
    Image.fromarray(np.full((8, 8), 40000, dtype=np.uint16)).save(p)
    return ["info", p], p


@case("pgm_16bit", r"16-bit images are not supported", out="existing")
def _(d, tiny):
    p = _pgm(d, "deep.pgm", b"P5\n4 4\n65535\n" + bytes(32))
    return build_argv(p, tiny), p


@case("tiff_float", r"floating-point images are not supported")
def _(d, tiny):
    p = d / "float.tif"
    Image.fromarray(np.full((6, 6), 0.5, dtype=np.float32)).save(p)
    return ["info", p], p


@case("one_by_one_occupied", r"has no free cells")
def _(d, tiny):
    save_map(np.array([[OCCUPIED]], dtype=np.uint8), d / "dot.pgm", resolution=0.05)
    return ["info", d / "dot.pgm"], d / "dot.pgm"


@case("all_occupied", r"has no free cells \(1200 occupied", out="existing")
def _(d, tiny):
    save_map(np.full((30, 40), OCCUPIED, dtype=np.uint8), d / "solid.pgm", resolution=0.05)
    return build_argv(d / "solid.yaml", tiny), d / "solid.pgm"


@case("all_unknown", r"has no free cells \(0 occupied, 1200 unknown")
def _(d, tiny):
    save_map(np.full((30, 40), UNKNOWN, dtype=np.uint8), d / "fog.pgm", resolution=0.05)
    return ["scan", d / "fog.yaml", "--at", "0.5,0.5"], d / "fog.pgm"


@case("image_without_yaml_no_free", r"has no free cells")
def _(d, tiny):
    # No sidecar: the "assumed resolution ..." warning must not add a second line.
    p = d / "black.png"
    Image.fromarray(np.zeros((5, 5), dtype=np.uint8)).save(p)
    return ["info", p], p


@case("bomb_header", r"above the limit of 5e\+07 cells \(setting max_cells\)", out="new")
def _(d, tiny):
    # A PNG whose header claims 100000 × 100000 pixels (the rest is a few bytes).
    p = _pgm(d, "bomb.png", _png_header(100_000, 100_000, colour_type=0))
    return build_argv(p, tiny), p


@case("bomb_above_pillow_limit", r"image is too large to decode|is truncated or corrupt")
def _(d, tiny):
    # Our limit raised out of the way: Pillow's own decompression-bomb limit still answers.
    p = _pgm(d, "bomb2.png", _png_header(30_000, 30_000, colour_type=0))
    return ["info", p, "--set", "map.max_cells=1000000000000"], p


@case("pgm_header_huge", r"above the limit", out="new")
def _(d, tiny):
    p = _pgm(d, "huge.pgm", b"P5\n200000 300000\n255\n" + bytes(10))
    return build_argv(p, tiny), p


@case("map_above_max_cells", r"44 × 34 = 1496 cells, above the limit of 1e\+03 cells \(setting max_cells\)",
      out="existing")
def _(d, tiny):
    p = room_map(d)
    return build_argv(p, tiny, "--set", "map.max_cells=1000"), d / "room.pgm"


# ---- map YAMLs
@case("yaml_not_yaml", r"is not valid YAML at line \d+")
def _(d, tiny):
    room_map(d)
    return ["info", static(d, "not_yaml.yaml")], d / "not_yaml.yaml"


@case("yaml_a_list", r"must be a mapping of keys to values, found a list", out="new")
def _(d, tiny):
    return build_argv(static(d, "yaml_list.yaml"), tiny), d / "yaml_list.yaml"


@case("yaml_empty", r"is empty, expected a mapping")
def _(d, tiny):
    (d / "blank.yaml").write_text("# nothing here\n")
    return ["info", d / "blank.yaml"], d / "blank.yaml"


@case("yaml_binary", r"is not a text file")
def _(d, tiny):
    (d / "bin.yaml").write_bytes(b"\xff\xfe\x00\x81garbage")
    return ["info", d / "bin.yaml"], d / "bin.yaml"


@case("yaml_missing_resolution", r"missing required key 'resolution'", out="existing")
def _(d, tiny):
    p = map_yaml(d, "nores", resolution=None)
    return build_argv(p, tiny), p


@case("yaml_missing_two", r"missing required key 'origin' \(also missing: free_thresh\)")
def _(d, tiny):
    p = map_yaml(d, "notwo", origin=None, free_thresh=None)
    return ["info", p], p


@case("yaml_extra_key", r"unknown key 'free_tresh'")
def _(d, tiny):
    p = map_yaml(d, "typo", free_tresh=0.2)
    return ["info", p], p


@case("yaml_origin_two_numbers", r"origin must have 3 numbers \[x, y, yaw\], found 2", out="new")
def _(d, tiny):
    p = map_yaml(d, "origin2", origin=[1.0, 2.0])
    return build_argv(p, tiny), p


@case("yaml_origin_text", r"origin must have 3 numbers")
def _(d, tiny):
    p = map_yaml(d, "origint", origin=[1.0, "two", 0.0])
    return ["info", p], p


@case("yaml_resolution_negative", r"resolution must be > 0 metres per cell, found -0.05")
def _(d, tiny):
    p = map_yaml(d, "resneg", resolution=-0.05)
    return ["info", p], p


@case("yaml_resolution_zero", r"resolution must be > 0 metres per cell, found 0", out="existing")
def _(d, tiny):
    p = map_yaml(d, "reszero", resolution=0)
    return build_argv(p, tiny), p


@case("yaml_resolution_text", r"resolution must be a number, found 'fine'")
def _(d, tiny):
    p = map_yaml(d, "restext", resolution="fine")
    return ["info", p], p


@case("yaml_occupied_thresh_above_1", r"occupied_thresh must be in \[0, 1\], found 1.5")
def _(d, tiny):
    p = map_yaml(d, "occ15", occupied_thresh=1.5)
    return ["info", p], p


@case("yaml_free_thresh_negative", r"free_thresh must be in \[0, 1\], found -0.1")
def _(d, tiny):
    p = map_yaml(d, "freeneg", free_thresh=-0.1)
    return ["scan", p, "--at", "1.2,3.7"], p


@case("yaml_thresholds_inverted", r"the thresholds are inverted", out="new")
def _(d, tiny):
    p = map_yaml(d, "inv", occupied_thresh=0.2, free_thresh=0.7)
    return build_argv(p, tiny), p


@case("yaml_mode_bogus", r"mode must be one of trinary, scale, raw, found 'colour'")
def _(d, tiny):
    p = map_yaml(d, "mode", mode="colour")
    return ["info", p], p


@case("yaml_negate_bogus", r"negate must be 0, 1, true or false, found 2")
def _(d, tiny):
    p = map_yaml(d, "neg", negate=2)
    return ["info", p], p


@case("yaml_image_missing", r"image .*nowhere.pgm does not exist", out="existing")
def _(d, tiny):
    p = map_yaml(d, "noimg", image="nowhere.pgm")
    return build_argv(p, tiny), p


@case("yaml_image_is_directory", r"is a directory, not an image file")
def _(d, tiny):
    (d / "adir.pgm").mkdir()
    p = map_yaml(d, "imgdir", image="adir.pgm")
    return ["info", p], p


@case("yaml_image_not_a_string", r"image must be a non-empty file name")
def _(d, tiny):
    p = map_yaml(d, "imgnum", image=42)
    return ["info", p], p


@case("yaml_duplicate_key", r"is not valid YAML at line 3, column 1: duplicate key 'resolution'")
def _(d, tiny):
    room_map(d)
    p = d / "twice.yaml"
    p.write_text("image: room.pgm\nresolution: 0.1\nresolution: 0.2\norigin: [0, 0, 0]\n"
                 "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return ["info", p], p


@case("yaml_unhashable_key", r"is not valid YAML at line 1, column 3: found unhashable key")
def _(d, tiny):
    p = d / "unhash.yaml"
    p.write_text("? [a, b]\n: 1\n")
    return ["info", p], p


@case("yaml_resolution_absurd", r"resolution must be at most 1e\+06 metres per cell, found 1e\+300", out="new")
def _(d, tiny):
    # It used to pass, then overflow (res²) in info and build: a traceback.
    p = map_yaml(d, "absurd", resolution=1e300)
    return build_argv(p, tiny), p


@case("pgm_ascii_text_pixel", r"is truncated or corrupt")
def _(d, tiny):
    p = _pgm(d, "ascii.pgm", b"P2\n3 2\n255\n1 2 3\n4 5 xx\n")
    return ["info", p], p


@case("pgm_maxval_zero", r"cannot be read as an image \(maxval")
def _(d, tiny):
    p = _pgm(d, "max0.pgm", b"P5\n2 2\n0\n\0\0\0\0")
    return ["info", p], p


@case("scan_at_huge_point", r"point \(1e\+308, 1e\+308\) is outside the map")
def _(d, tiny):
    # world_to_cell used to print numpy overflow warnings before the error.
    p = room_map(d)
    return ["scan", p, "--at", "1e308,1e308"], p


@case("map_missing", r"does not exist", out="new")
def _(d, tiny):
    return build_argv(d / "ghost.pgm", tiny), d / "ghost.pgm"


@case("map_is_directory", r"is a directory, not a map")
def _(d, tiny):
    (d / "maps.pgm").mkdir()
    return ["info", d / "maps.pgm"], d / "maps.pgm"


# ---- models
def _model_case(name, fragment, edit, *, command="build", out="new", xfail=None):
    @case(name, fragment, out=out, xfail=xfail)
    def _(d, tiny):
        m = edit(d, tiny)
        room = room_map(d)
        if command == "build":
            return ["build", room, "-o", "{out}", "--model", m], m
        poses = d / "poses.csv"
        poses.write_text("x,y\n1.0,3.0\n1.2,3.2\n")
        # track takes its sensor from the model; settings that say otherwise are refused
        extra = ["--set", "scan.n_beams=360"] if command == "track" else []
        return ["track", room, poses, "--model", m, "-o", "{out}", *extra], m


def _edit(fn):
    return lambda d, tiny: tampered(d, tiny, "model", fn)


def _truncate(d, tiny):
    p = d / "model.json"
    p.write_bytes(tiny.model.read_bytes()[:500])
    return p


def _raw(data):
    def make(d, tiny):
        p = d / "model.json"
        p.write_bytes(data)
        return p
    return make


_model_case("model_truncated", r"model.json: not valid JSON", _truncate, out="existing")
_model_case("model_empty", r"model.json: not valid JSON", _raw(b""), command="track")
_model_case("model_binary", r"model.json: cannot read model", _raw(b"\x89\xff\x00\x01"))
_model_case("model_not_a_model", r"not a topomap model file", _raw(b'{"hello": "world"}'))
_model_case("model_json_list", r"not a topomap model file", _raw(b"[1, 2, 3]"), command="track")
_model_case("model_schema_version", r"model schema version 2, this topomap reads version 1",
            _edit(lambda m: m.update(schema_version=2)), out="existing")
_model_case("model_missing_classes", r"missing field classes", _edit(lambda m: m.pop("classes")))
_model_case("model_classes_wall", r"'wall' cannot be a class",
            _edit(lambda m: m.update(classes=["room", "corridor", "wall"])), command="track")
_model_case("model_zbar_shape", r"hmm.zbar has shape \(2, 3\), expected \(3, 3\)",
            _edit(lambda m: m["hmm"].update(zbar=m["hmm"]["zbar"][:2])), command="track", out="existing")
_model_case("model_p_cond_shape", r"label_statistics.p_cond has shape \(4, 3\), expected \(4, 4\)",
            _edit(lambda m: m["label_statistics"].update(p_cond=[r[:3] for r in m["label_statistics"]["p_cond"]])))
_model_case("model_move_not_stochastic", r"the rows of hmm.move must sum to 1",
            _edit(lambda m: m["hmm"]["move"][0].__setitem__(0, 5.0)), command="track")
_model_case("model_p_nan", r"label_statistics.p must hold finite non-negative numbers",
            _edit(lambda m: m["label_statistics"]["p"].__setitem__(0, float("nan"))))
_model_case("model_feature_index", r"feature index outside 0..45",
            _edit(lambda m: m["decision_list"]["boosts"][0]["feature"].__setitem__(0, 999)), out="existing")
_model_case("model_boost_lengths", r"lists must have equal lengths",
            _edit(lambda m: m["decision_list"]["boosts"][1]["alpha"].pop()), command="track")
_model_case("model_features_disagree_with_scan",
            r"settings.features \(90 beams over 360°, 30 m\) disagree with settings.scan \(360 beams, 30 m\)",
            _edit(lambda m: m["settings"]["features"].update(n_beams=90)))


def _other_beams(m):
    m["settings"]["scan"]["n_beams"] = 90
    m["settings"]["features"]["n_beams"] = 90
    m["settings"]["sensor"].update(step_deg=4.0, n_beams=90)


_model_case("model_other_settings_track", r"model.json: trained with scans of 90 beams", _edit(_other_beams),
            command="track")
_model_case("model_other_settings_build", r"model.json: trained with scans of 90 beams", _edit(_other_beams))
_model_case("model_decision_classes", r"decision_list classes .* differ from classes",
            _edit(lambda m: m["decision_list"].update(classes=["room", "corridor", "hall"],
                                                      canonical_classes=["room", "corridor", "hall"])))


_model_case("model_alpha_absurd", r"boost.alpha: \|alpha\| must be at most 23.7, found 1e\+300",
            _edit(lambda m: m["decision_list"]["boosts"][0]["alpha"].__setitem__(0, 1e300)), command="track")


@case("model_is_directory", r"is a folder, expected a model file", out="new")
def _(d, tiny):
    (d / "models").mkdir()
    return ["build", room_map(d), "-o", "{out}", "--model", d / "models"], d / "models"


@case("model_missing", r"model file does not exist")
def _(d, tiny):
    return ["track", room_map(d), static(d, "poses_text.csv"), "--model", d / "gone.json"], d / "gone.json"


# ---- labelled maps (train)
def _train(d, labels_png, *extra):
    return ["train", labels_png, "-o", "{out}", *extra]


@case("labels_colour_not_in_legend", r"colour #123456 at pixel \(x=5, y=5\) is in no entry of the legend",
      out="existing")
def _(d, tiny):
    p = d / "odd_labels.png"
    Image.fromarray(labelled(extra=(0x12, 0x34, 0x56))).save(p)
    return _train(d, p), p


@case("labels_no_doorway", r"no cells of class doorway", out="new")
def _(d, tiny):
    p = d / "nodoor_labels.png"
    Image.fromarray(labelled(classes=(ROOM, CORRIDOR))).save(p)
    return _train(d, p), p


@case("labels_truncated", r"is truncated or corrupt", out="new")
def _(d, tiny):
    p = d / "cut_labels.png"
    data = png_bytes(labelled())
    p.write_bytes(data[: len(data) // 2])
    return _train(d, p), p


@case("labels_zero_bytes", r"is empty \(0 bytes\)")
def _(d, tiny):
    p = d / "void_labels.png"
    p.write_bytes(b"")
    return _train(d, p), p


@case("labels_16bit", r"images are not supported", out="existing")
def _(d, tiny):
    p = d / "deep_labels.png"
    Image.fromarray(np.full((8, 8), 3000, dtype=np.uint16)).save(p)
    return _train(d, p), p


@case("labels_missing", r"labelled map does not exist")
def _(d, tiny):
    return _train(d, d / "nothing_labels.png"), d / "nothing_labels.png"


@case("labels_above_max_cells", r"above the limit of 1e\+03 cells \(setting max_cells\)", out="new")
def _(d, tiny):
    p = d / "big_labels.png"
    Image.fromarray(labelled()).save(p)
    return _train(d, p, "--set", "map.max_cells=1000"), p


@case("labels_sidecar_bad", r"resolution must be > 0", out="new")
def _(d, tiny):
    # X_labels.png takes its resolution from X.yaml: a broken X.yaml is named.
    Image.fromarray(labelled()).save(d / "side_labels.png")
    map_yaml(d, "side", resolution=-1.0)
    return _train(d, d / "side_labels.png"), d / "side.yaml"


def _png_header(w: int, h: int, colour_type: int = 2) -> bytes:
    """A PNG that claims ``w × h`` pixels and holds a few bytes (a decompression bomb)."""
    import struct
    import zlib

    ihdr = struct.pack(">IIBBBBB", w, h, 8, colour_type, 0, 0, 0)
    chunk = lambda t, b: struct.pack(">I", len(b)) + t + b + struct.pack(">I", zlib.crc32(t + b))  # noqa: E731
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b"")


_BOMB_WARNING = ("Image.open warns DecompressionBombWarning (two more stderr lines) for 0.9e8-1.8e8 pixels "
                 "before the max_cells check; check the header first (grid._header_size) and open under "
                 "warnings.catch_warnings() ignoring Image.DecompressionBombWarning")


@case("labels_bomb", r"bomb_labels.png: .*above the limit", out="new")
def _(d, tiny):
    p = _pgm(d, "bomb_labels.png", _png_header(10_000, 10_000))
    return _train(d, p), p


@case("evaluate_bomb", r"bomb_pred.png: .*(above the limit|too large)")
def _(d, tiny):
    p = _pgm(d, "bomb_pred.png", _png_header(10_000, 10_000))
    return ["evaluate", "labels", p, p], p


@case("labels_bomb_header_huge", r"huge_labels.png: .*above the limit", out="new")
def _(d, tiny):
    p = _pgm(d, "huge_labels.png", _png_header(100_000, 100_000))
    return _train(d, p), p


# ---- legends
@case("legend_a_list", r"a legend must be a mapping of class name to colours", out="new")
def _(d, tiny):
    Image.fromarray(labelled()).save(d / "ok_labels.png")
    p = static(d, "legend_list.yaml")
    return _train(d, d / "ok_labels.png", "--legend", p), p


@case("legend_not_yaml", r"not valid YAML")
def _(d, tiny):
    Image.fromarray(labelled()).save(d / "ok_labels.png")
    p = static(d, "legend_not_yaml.yaml")
    return _train(d, d / "ok_labels.png", "--legend", p), p


@case("legend_grey_out_of_range", r"room: grey value 300 is outside 0-255", out="existing")
def _(d, tiny):
    p = static(d, "legend_grey_300.yaml")
    return ["build", room_map(d), "-o", "{out}", "--model", tiny.model, "--legend", p, "--labels",
            d / "labels.png"], p


@case("legend_one_class", r"a legend needs at least two classes besides wall")
def _(d, tiny):
    pred = d / "pred.png"
    Image.fromarray(labelled()).save(pred)
    p = static(d, "legend_one_class.yaml")
    return ["evaluate", "labels", pred, pred, "--legend", p], p


@case("legend_float_value", r"room: 1.5 is not a grey value 0-255 or '#rrggbb'")
def _(d, tiny):
    Image.fromarray(labelled()).save(d / "ok_labels.png")
    p = d / "float_legend.yaml"
    p.write_text("room: 1.5\ncorridor: 2\ndoorway: 3\n")
    return _train(d, d / "ok_labels.png", "--legend", p), p


@case("legend_is_folder", r"cannot read legend \(is a folder", out="existing")
def _(d, tiny):
    (d / "legends").mkdir()
    return ["build", room_map(d), "-o", "{out}", "--model", tiny.model, "--legend", d / "legends"], d / "legends"


@case("track_truth_wrong_size", r"small_labels.png: size differs from the map", out="new")
def _(d, tiny):
    truth = d / "small_labels.png"
    Image.fromarray(labelled()).save(truth)
    return ["track", room_map(d), _ok_poses(d), "--model", tiny.model, "-o", "{out}", "--truth", truth], truth


@case("track_truth_truncated", r"cut_labels.png: is truncated or corrupt")
def _(d, tiny):
    truth = d / "cut_labels.png"
    data = png_bytes(labelled())
    truth.write_bytes(data[: len(data) // 2])
    return ["track", room_map(d), _ok_poses(d), "--model", tiny.model, "--truth", truth], truth


@case("legend_missing", r"cannot read legend")
def _(d, tiny):
    Image.fromarray(labelled()).save(d / "ok_labels.png")
    return _train(d, d / "ok_labels.png", "--legend", d / "nolegend.yaml"), d / "nolegend.yaml"


# ---- pose files and CARMEN logs (track)
def _ok_poses(d):
    p = d / "ok.csv"
    p.write_text("x,y\n1.0,3.0\n1.2,3.2\n1.4,3.4\n")
    return p


@case("poses_huge_numbers", r"huge.csv:3: pose \(1e\+308, -1e\+308\) is outside the map", out="existing")
def _(d, tiny):
    p = d / "huge.csv"
    p.write_text("x,y\n1.0,3.0\n1e308,-1e308\n")
    return _track(d, tiny, p), p


def _track(d, tiny, poses, out="{out}"):
    return ["track", room_map(d), poses, "--model", tiny.model, "-o", out]


def _track_static(name: str):
    """A track case whose input is the static file ``name``."""

    def make(d, tiny):
        p = static(d, name)
        return _track(d, tiny, p), p

    return make


# (case, static input file, error fragment, what happens to the output file)
for _name, _file, _fragment, _out in [
    ("poses_text", "poses_text.csv", r"poses_text.csv:3: y 'abc' is not a number", "existing"),
    ("poses_nan", "poses_nan.csv", r"poses_nan.csv:3: x is nan, must be a finite number", "new"),
    ("poses_outside_map", "poses_outside.csv", r"poses_outside.csv:3: pose \(100, 100\) is outside the map", "new"),
    ("poses_wrong_columns", "poses_columns.csv", r"poses_columns.csv:2: expected 3 columns, found 2", None),
    ("poses_empty", "poses_empty.csv", r"poses_empty.csv: no poses in the file", "existing"),
    ("carmen_count_not_integer", "carmen_count.clf", r"carmen_count.clf:1: FLASER num_readings 'abc' is not an integer", "new"),
    ("carmen_line_short", "carmen_short.clf", r"carmen_short.clf:1: FLASER line with 5 readings needs at least 14 fields", None),
    ("carmen_range_text", "carmen_range_text.clf", r"carmen_range_text.clf:1: FLASER range: 'x' is not a number", "existing"),
    ("carmen_robotlaser_short", "carmen_robotlaser_short.clf", r"carmen_robotlaser_short.clf:2: ROBOTLASER1 line is too short", None),
    ("carmen_no_scans", "carmen_no_scans.clf", r"carmen_no_scans.clf: no laser scan in the log \(no FLASER, ROBOTLASER1 or RAWLASER1 line\)", None),
]:
    case(_name, _fragment, out=_out)(_track_static(_file))


@case("poses_in_wall", r"pose \(-0.95, 2.05\) is in an occupied or unknown cell")
def _(d, tiny):
    p = d / "wall.csv"
    p.write_text("x,y\n1.0,3.0\n-0.95,2.05\n")
    return _track(d, tiny, p), p


@case("poses_binary", r"not a text file")
def _(d, tiny):
    p = d / "poses.csv"
    p.write_bytes(b"\x00\xff\xfe\x80\x81" * 20)
    return _track(d, tiny, p), p


@case("carmen_rawlaser_no_odom", r"carmen_raw.clf: RAWLASER1 lines carry no pose and the log has no ODOM line", out="new")
def _(d, tiny):
    p = d / "carmen_raw.clf"
    p.write_text("RAWLASER1 0 -1.5708 3.1416 0.0175 81.92 0.05 0 3 1.0 1.0 1.0 0 12.5 host 0.1\n")
    return _track(d, tiny, p), p


# ---- ROS bags (track), written by rosbags' own writer
def _bag(d, name="run.bag", *, late=False, two_scans=False):
    from tests.bagwriter import Bag

    b = Bag("ros1")
    for i in range(3):
        b.pose(10.0 + i, 0.5 + 0.2 * i, 3.0, 0.0)
        b.scan(10.0 + i, np.full(181, 1.5))
        if two_scans:
            b.scan(10.0 + i, np.full(90, 1.5), topic="/scan_rear")
    if late:
        b.scan(20.0, np.full(181, 1.5))
    return b.write(d / name)


@case("bag_garbage", r"garbage.bag: not a readable ROS bag", out="existing")
def _(d, tiny):
    p = d / "garbage.bag"
    p.write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 8)
    return _track(d, tiny, p), p


@case("bag_missing_topic", r"run.bag: no topic /front_scan in the bag \(LaserScan topics: /scan\)", out="new")
def _(d, tiny):
    p = _bag(d)
    return [*_track(d, tiny, p), "--scan-topic", "/front_scan"], p


@case("bag_two_scan_topics", r"run.bag: several LaserScan topics \(/scan, /scan_rear\); choose one with --scan-topic")
def _(d, tiny):
    p = _bag(d, two_scans=True)
    return _track(d, tiny, p), p


@case("bag_pose_too_far", r"run.bag: message 4 on /scan at t = 20.000 s is 8 s from the nearest pose on /amcl_pose",
      out="existing")
def _(d, tiny):
    p = _bag(d, late=True)
    return _track(d, tiny, p), p


# ---- settings
@case("config_unknown_key", r"config_unknown_key.yaml: unknown setting map.max_cell ", out="existing")
def _(d, tiny):
    p = static(d, "config_unknown_key.yaml")
    return build_argv(room_map(d), tiny, "--config", p), p


@case("config_unknown_section", r"config_unknown_section.yaml: unknown section 'mapp'")
def _(d, tiny):
    p = static(d, "config_unknown_section.yaml")
    return ["info", room_map(d), "--config", p], p


@case("config_not_yaml", r"config_not_yaml.yaml: not valid YAML", out="new")
def _(d, tiny):
    p = static(d, "config_not_yaml.yaml")
    return _track(d, tiny, static(d, "poses_text.csv")) + ["--config", p], p


@case("config_missing", r"cannot read config", out="new")
def _(d, tiny):
    Image.fromarray(labelled()).save(d / "ok_labels.png")
    return _train(d, d / "ok_labels.png", "--config", d / "nocfg.yaml"), d / "nocfg.yaml"


@case("set_unknown_key", r"--set map.max_cels=5: unknown setting map.max_cels", code=2, out="new")
def _(d, tiny):
    return build_argv(room_map(d), tiny, "--set", "map.max_cels=5"), None


@case("set_max_cells_zero", r"map.max_cells must be > 0", code=2)
def _(d, tiny):
    return ["info", room_map(d), "--set", "map.max_cells=0"], None


# ---- evaluate
@case("evaluate_pred_truncated", r"pred.png: is truncated or corrupt")
def _(d, tiny):
    truth = d / "truth.png"
    Image.fromarray(labelled()).save(truth)
    p = d / "pred.png"
    data = png_bytes(labelled())
    p.write_bytes(data[: len(data) // 2])
    return ["evaluate", "labels", p, truth], p


@case("evaluate_segments_missing", r"does not exist")
def _(d, tiny):
    g = d / "gt.png"
    Image.fromarray(np.zeros((4, 4), dtype=np.uint8)).save(g)
    return ["evaluate", "segments", d / "segs.png", g], d / "segs.png"


# ---- usage (exit 2)
@case("usage_build_no_maps", r"Missing argument 'MAP\.\.\.'", code=2)
def _(d, tiny):
    return ["build"], None


@case("usage_two_maps_to_stdout", r"-o -: stdout takes the graph of one map only", code=2)
def _(d, tiny):
    a = room_map(d, "a")
    b = room_map(d, "b")
    return ["build", a, b, "-o", "-", "--model", tiny.model], None


@case("usage_same_stem", r"several maps are named 'room'", code=2, out=None)
def _(d, tiny):
    (d / "x").mkdir()
    (d / "y").mkdir()
    return ["build", room_map(d / "x"), room_map(d / "y"), "-o", d / "outs", "--model", tiny.model], None


@case("usage_same_output_twice", r"same.png.*(both|twice)", code=2)
def _(d, tiny):
    same = d / "same.png"
    return ["build", room_map(d), "--model", tiny.model, "-o", same, "-f", "json", "--labels", same], same


@case("usage_bad_resolution_option", r"Invalid value for '--resolution'", code=2)
def _(d, tiny):
    return ["info", room_map(d), "--resolution", "-1"], None


# --------------------------------------------------------------------------- the test
def _temp_files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob(".*.tmp"))


def test_corpus_is_large_enough():
    assert len(CASES) >= 40


@pytest.mark.parametrize("name", [
    pytest.param(n, marks=pytest.mark.xfail(reason=c.xfail, strict=True)) if c.xfail else n
    for n, c in sorted(CASES.items())
])
def test_malformed_input_is_one_clear_line(name, tiny, tmp_path, capsys):
    c = CASES[name]
    work = tmp_path / "in"
    work.mkdir()
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    argv, bad = c.make(work, tiny)
    out = out_dir / ("result.csv" if argv[0] == "track" else "result.json" if argv[0] == "train" else "result.graphml")
    if c.out == "existing":
        out.write_bytes(PRECIOUS)
        argv = [*argv, "--overwrite"]
    assert c.out is None or "{out}" in argv, "a case that checks its output must pass -o {out}"
    argv = [str(out) if a == "{out}" else str(a) for a in argv]
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))

    code, warned = run_cli(argv)

    captured = capsys.readouterr()
    err = captured.err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert not warned, f"warnings (more stderr lines): {warned}\n{err}"
    assert len(lines) == 1, f"expected one stderr line, got:\n{err}"
    line = lines[0]
    assert code == c.code, line
    assert re.search(c.fragment, line), line
    assert "error" in line
    if bad is not None:
        assert Path(bad).name in line, f"the line does not name {Path(bad).name}: {line}"
    # Nothing new on disk (no output, no temporary file), an existing output unchanged.
    after = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    assert after == before, f"files appeared or vanished: {set(after) ^ set(before)}"
    assert _temp_files(tmp_path) == []
    if c.out == "existing":
        assert out.read_bytes() == PRECIOUS
    elif c.out == "new":
        assert not out.exists()


# --------------------------------------------------------------------------- limits
def test_max_cells_limit_is_exact(tmp_path, capsys):
    """1496 cells pass with map.max_cells=1496 and fail with 1495, from the CLI and the library."""
    room = room_map(tmp_path)
    assert main(["info", str(room), "--set", "map.max_cells=1496"]) == 0
    capsys.readouterr()
    assert main(["info", str(room), "--set", "map.max_cells=1495"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.endswith("room.pgm: is 44 × 34 = 1496 cells, above the limit of 1495 cells (setting max_cells)")
    assert load_map(room, max_cells=1496).shape == (34, 44)
    with pytest.raises(MapError, match=r"above the limit of 1495 cells"):
        load_map(room, max_cells=1495)


def test_max_cells_checked_before_decoding(tmp_path):
    """A header claiming 1e10 cells is refused from the header, before Pillow allocates anything."""
    p = tmp_path / "claim.pgm"
    p.write_bytes(b"P5\n100000 100000\n255\n")  # no pixel data at all
    with pytest.raises(MapError, match=r"100000 × 100000 = 1e\+10 cells, above the limit of 5e\+07"):
        load_map(p)


# --------------------------------------------------------------------------- edge maps that are fine
def test_one_free_cell_map_builds(tiny, tmp_path, capsys):
    """A 1 × 1 free map is odd but valid: no robot fits in it, so build writes a graph with no
    node; with the map hygiene off (radius and area 0) the cell is one room."""
    save_map(np.array([[FREE]], dtype=np.uint8), tmp_path / "dot.pgm", resolution=0.1)
    out = tmp_path / "dot.json"
    assert main(["build", str(tmp_path / "dot.yaml"), "-o", str(out), "--model", str(tiny.model), "-q"]) == 0
    assert json.loads(out.read_text())["nodes"] == []
    assert main(["build", str(tmp_path / "dot.yaml"), "-o", str(out), "--model", str(tiny.model), "-q",
                 "--overwrite", "--set", "map.robot_radius_m=0", "--set", "map.min_place_area_m2=0"]) == 0
    assert len(json.loads(out.read_text())["nodes"]) == 1


# --------------------------------------------------------------------------- batches
def test_batch_one_bad_map_does_not_stop_the_others(tiny, tmp_path, capsys):
    import networkx as nx

    save_map(room_state(), tmp_path / "good1.pgm", resolution=0.1)
    state2 = room_state()
    state2[10:12, 2:42] = OCCUPIED  # a wall across: two rooms
    save_map(state2, tmp_path / "good2.pgm", resolution=0.1)
    (tmp_path / "bad.pgm").write_bytes(b"P5\n20 20\n255\n" + bytes(50))
    out = tmp_path / "out"
    pics = tmp_path / "pics"
    pics.mkdir()
    argv = ["build", tmp_path / "good1.pgm", tmp_path / "bad.pgm", tmp_path / "good2.pgm", "-o", f"{out}/",
            "--model", tiny.model, "--labels", pics]
    code, warned = run_cli(argv)
    err = capsys.readouterr().err
    assert not warned
    assert code == 1
    assert "Traceback" not in err
    errors = [ln for ln in err.splitlines() if "error" in ln]
    assert len(errors) == 1 and "bad.pgm" in errors[0] and "truncated or corrupt" in errors[0], err
    assert "2 of 3 maps built" in err
    assert sorted(p.name for p in out.iterdir()) == ["good1.graphml", "good2.graphml"]
    assert sorted(p.name for p in pics.iterdir()) == ["good1_labels.png", "good2_labels.png"]
    for name in ("good1", "good2"):
        G = nx.read_graphml(out / f"{name}.graphml")
        assert G.number_of_nodes() >= 1
