"""Property tests (issue 8): loaders give a result or one of our errors, never anything else.

Targets: the map loader (arbitrary bytes, mutated valid images, arbitrary YAML documents and
text), the map-YAML validation, the model loader (arbitrary JSON, random mutations of a valid
model), the legend (arbitrary YAML), the settings, pose CSVs and CARMEN logs. Whatever they
are given, they return a value or raise a :class:`topomap.errors.TopomapError`; a value they
return is usable (a model that loads classifies, a legend that loads classifies its colours).

Sizes: the hypothesis profile ``topomap-ci`` (200 examples per target, the default) keeps
``make test`` quick; ``TOPOMAP_HYPOTHESIS_PROFILE=topomap-bench`` (``benchmarks/properties.py``)
runs 10,000 per target.
"""

from __future__ import annotations

import copy
import io
import json
import math
import os
import string
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from PIL import Image

from topomap.config import Config, merge
from topomap.errors import TopomapError
from topomap.grid import FREE, MODES, OCCUPIED, UNKNOWN, Grid, MapMeta, load_map, read_map_yaml, save_map
from topomap.legend import Legend, load_legend, parse_legend
from topomap.model import Model, load_model, model_from_dict

from tests.test_robustness import labelled, room_state, tiny  # noqa: F401  (tiny: the session model)

_COMMON = dict(deadline=None, database=None, print_blob=True,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                      HealthCheck.function_scoped_fixture])
settings.register_profile("topomap-ci", max_examples=200, **_COMMON)
settings.register_profile("topomap-bench", max_examples=int(os.environ.get("TOPOMAP_HYPOTHESIS_EXAMPLES", "10000")),
                           **_COMMON)
PROFILE = settings.get_profile(os.environ.get("TOPOMAP_HYPOTHESIS_PROFILE", "topomap-ci"))

MAX_CELLS = 1_000_000  # keeps a mutated header from asking for gigabytes


@pytest.fixture(scope="module")
def folder():
    """One scratch folder for the module (hypothesis reruns a test body many times)."""
    with tempfile.TemporaryDirectory(prefix="topomap-props-") as d:
        d = Path(d)
        save_map(room_state(), d / "room.pgm", resolution=0.1, origin=(-1.0, 2.0, 0.0))
        yield d


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


# --------------------------------------------------------------------------- strategies
_scalars = (st.none() | st.booleans() | st.integers(-10**20, 10**20)
            | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=12))
_json_scalars = (st.none() | st.booleans() | st.integers(-10**20, 10**20)
                 | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=12))


def _nested(leaves, keys=st.text(max_size=8)):
    return st.recursive(leaves, lambda inner: st.lists(inner, max_size=5)
                        | st.dictionaries(keys, inner, max_size=5), max_leaves=20)


json_values = _nested(_json_scalars)
yaml_values = _nested(_scalars, keys=st.text(max_size=8) | st.integers(-5, 5) | st.booleans() | st.none())


def _image_bytes() -> dict[str, bytes]:
    """Valid small maps in several encodings: the seeds the mutations start from."""
    grey = np.choose(room_state()[:12, :16], [254, 0, 205]).astype(np.uint8)
    out = {}
    for name, im in {"L": Image.fromarray(grey), "RGBA": Image.fromarray(grey).convert("RGBA"),
                     "P": Image.fromarray(grey).convert("P"), "LA": Image.fromarray(grey).convert("LA"),
                     "1": Image.fromarray(grey).convert("1")}.items():
        buf = io.BytesIO()
        im.save(buf, format="PNG")
        out[f"png_{name}"] = buf.getvalue()
    buf = io.BytesIO()
    Image.fromarray(grey).save(buf, format="BMP")
    out["bmp"] = buf.getvalue()
    h, w = grey.shape
    out["pgm_p5"] = f"P5\n{w} {h}\n255\n".encode() + grey.tobytes()
    out["pgm_p2"] = (f"P2\n# a comment\n{w} {h}\n255\n".encode()
                     + "\n".join(" ".join(map(str, r)) for r in grey).encode() + b"\n")
    return out


SEED_IMAGES = _image_bytes()


@st.composite
def mutated_bytes(draw, seeds: dict[str, bytes]):
    """A valid file with a few bytes changed, inserted or removed, or cut short."""
    name = draw(st.sampled_from(sorted(seeds)))
    data = bytearray(seeds[name])
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["set", "insert", "delete", "truncate", "header"]))
        if not data:
            break
        i = draw(st.integers(0, len(data) - 1))
        if op == "set":
            data[i] = draw(st.integers(0, 255))
        elif op == "header":  # the first 40 bytes hold sizes, modes, maxvals
            data[min(i, 39) % len(data)] = draw(st.integers(0, 255))
        elif op == "insert":
            data[i:i] = draw(st.binary(min_size=1, max_size=8))
        elif op == "delete":
            del data[i:i + draw(st.integers(1, 8))]
        else:
            del data[i:]
    return name, bytes(data)


def _check_grid(g: Grid) -> None:
    assert g.state.dtype == np.uint8 and g.state.ndim == 2
    assert set(np.unique(g.state).tolist()) <= {FREE, OCCUPIED, UNKNOWN}
    assert g.n_free > 0 and g.state.size <= MAX_CELLS
    assert math.isfinite(g.resolution) and g.resolution > 0


def _load_or_our_error(fn, *args, **kwargs):
    """``fn(...)``, or None when it raised one of our errors (one non-empty line).

    No warning either: for a CLI user a warning is more stderr lines.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for quiet in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
            warnings.filterwarnings("ignore", category=quiet)
        try:
            out = fn(*args, **kwargs)
        except TopomapError as exc:
            msg = str(exc)
            assert msg and "\n" not in msg
            event(f"{fn.__name__}: {type(exc).__name__}")
            out = None
        else:
            event(f"{fn.__name__}: loaded")
    assert not caught, [f"{w.category.__name__}: {w.message}" for w in caught]
    return out


# --------------------------------------------------------------------------- map images
@PROFILE
@given(suffix=st.sampled_from([".pgm", ".png", ".bmp", ".tif"]), data=st.binary(max_size=2048))
def test_map_loader_arbitrary_bytes(folder, suffix, data):
    p = _write(folder / f"blob{suffix}", data)
    g = _load_or_our_error(load_map, p, max_cells=MAX_CELLS)
    if g is not None:
        _check_grid(g)


@PROFILE
@given(case=mutated_bytes(SEED_IMAGES))
def test_map_loader_mutated_images(folder, case):
    name, data = case
    suffix = ".pgm" if name.startswith("pgm") else "." + name.split("_")[0]
    p = _write(folder / f"mutant{suffix}", data)
    g = _load_or_our_error(load_map, p, max_cells=MAX_CELLS)
    if g is not None:
        _check_grid(g)


# --------------------------------------------------------------------------- map YAMLs
_VALID = {"image": "room.pgm", "resolution": 0.1, "origin": [-1.0, 2.0, 0.0], "negate": 0,
          "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary"}
_KEYS = sorted(_VALID) + ["free_tresh", "extra"]

map_values = st.one_of(
    yaml_values,
    st.floats(-2, 2), st.integers(-3, 3),
    st.sampled_from(["room.pgm", "missing.pgm", "", ".", "../", "room.yaml", *MODES, "TRINARY"]),
    st.lists(st.floats(-1e3, 1e3) | st.integers() | st.text(max_size=3), max_size=4),
)


@st.composite
def map_documents(draw):
    """Near-valid map YAML documents: each key kept, dropped or given another value."""
    doc = {}
    for key in _KEYS:
        choice = draw(st.sampled_from(["keep", "keep", "drop", "change"]))
        if key in _VALID and choice == "keep":
            doc[key] = _VALID[key]
        elif choice == "change":
            doc[key] = draw(map_values)
    return doc


def _check_meta(m: MapMeta) -> None:
    assert math.isfinite(m.resolution) and m.resolution > 0
    assert len(m.origin) == 3 and all(math.isfinite(v) for v in m.origin)
    assert 0.0 <= m.free_thresh <= m.occupied_thresh <= 1.0
    assert m.mode in MODES and isinstance(m.negate, bool)
    assert m.image.is_file()


@PROFILE
@given(doc=map_documents() | yaml_values)
def test_map_yaml_validation_of_documents(folder, doc):
    try:
        text = yaml.safe_dump(doc)
    except yaml.YAMLError:
        assume(False)
    p = _write(folder / "doc.yaml", text.encode())
    meta = _load_or_our_error(read_map_yaml, p)
    if meta is not None:
        _check_meta(meta)
        g = _load_or_our_error(load_map, p, max_cells=MAX_CELLS)
        if g is not None:
            _check_grid(g)


@PROFILE
@given(text=st.text(alphabet=string.printable + "äß€\x00\t", max_size=300)
       | st.binary(max_size=300).map(lambda b: b.decode("latin-1")))
def test_map_yaml_arbitrary_text(folder, text):
    p = _write(folder / "text.yaml", text.encode("utf-8", errors="surrogatepass"))
    meta = _load_or_our_error(read_map_yaml, p)
    if meta is not None:
        _check_meta(meta)


@PROFILE
@given(data=st.binary(max_size=200))
def test_map_yaml_arbitrary_bytes_through_load_map(folder, data):
    p = _write(folder / "bytes.yaml", data)
    g = _load_or_our_error(load_map, p, max_cells=MAX_CELLS)
    if g is not None:
        _check_grid(g)


# --------------------------------------------------------------------------- models
@pytest.fixture(scope="module")
def valid_model(tiny):  # noqa: F811
    return tiny.doc


def _model_usable(m: Model) -> None:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(6, len(m.features.names))).astype(np.float32) * 3
    z = m.histogram(X)
    assert z.shape == (6, len(m.classes))
    assert np.all(np.isfinite(z)) and np.allclose(z.sum(axis=1), 1.0)
    assert m.zbar.shape == m.move.shape == m.stay.shape == (len(m.classes),) * 2
    # What build (relaxation) and track (the HMM) do with the loaded numbers must work too.
    from topomap.hmm import forward_filter
    from topomap.relaxation import compatibilities

    R = compatibilities(m.p_label, m.p_cond)
    assert np.all(np.isfinite(R)) and np.all(np.abs(R) <= 1 + 1e-9)
    belief = forward_filter(z, np.array([False, True, True, False, True, True]), zbar=m.zbar, move=m.move,
                            stay=m.stay)
    assert np.all(np.isfinite(belief)) and np.allclose(belief.sum(axis=1), 1.0)
    again = model_from_dict(json.loads(m.to_bytes()), where="round trip")
    assert again.classes == m.classes


@PROFILE
@given(doc=json_values
       | st.fixed_dictionaries({"format": st.just("topomap-model"), "schema_version": st.just(1)},
                               optional={k: json_values for k in ("classes", "settings", "decision_list",
                                                                  "label_statistics", "hmm", "provenance")}))
def test_model_loader_arbitrary_json(doc):
    m = _load_or_our_error(model_from_dict, doc, where="doc.json")
    if m is not None:
        _model_usable(m)


def _paths(doc, prefix=()):
    """Every place in the document except inside provenance (free-form by design)."""
    yield prefix
    if prefix[:1] == ("provenance",):
        return
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, prefix + (i,))


def _get(doc, path):
    for k in path:
        doc = doc[k]
    return doc


_near = st.one_of(
    json_values,
    st.sampled_from([0, -1, 1, 2, 3, 45, 46, 1e308, -1e308, 1e-320, "inf", "-inf", "nan", "NaN", [], {}, None,
                     True, "wall", "room", [0.5, 0.5], [[1.0]]]),
    st.floats(allow_nan=False, allow_infinity=False),
)


@st.composite
def model_mutation(draw, doc):
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(doc) if p]
        path = draw(st.sampled_from(paths))
        parent, key = _get(doc, path[:-1]), path[-1]
        op = draw(st.sampled_from(["replace", "replace", "delete", "shorten", "grow", "negate", "wrap"]))
        value = parent[key]
        if op == "replace":
            parent[key] = copy.deepcopy(draw(_near))  # sampled constants must stay pristine
        elif op == "delete":
            del parent[key]
        elif op == "shorten" and isinstance(value, list) and value:
            del value[draw(st.integers(0, len(value) - 1))]
        elif op == "grow" and isinstance(value, list) and value:
            value.append(copy.deepcopy(value[draw(st.integers(0, len(value) - 1))]))
        elif op == "negate" and isinstance(value, (int, float)) and not isinstance(value, bool):
            parent[key] = -value
        elif op == "wrap":
            parent[key] = [value]
    return doc


def test_model_mutation_strategy_starts_from_a_valid_model(valid_model):
    m = model_from_dict(copy.deepcopy(valid_model), where="tiny")
    _model_usable(m)


@PROFILE
@given(data=st.data())
def test_model_loader_mutated_model(valid_model, data):
    doc = data.draw(model_mutation(valid_model))
    m = _load_or_our_error(model_from_dict, doc, where="mutant.json")
    if m is not None:
        _model_usable(m)


@PROFILE
@given(data=st.data())
def test_model_loader_mutated_model_file(valid_model, folder, data):
    """The same through load_model and the bytes of the file (truncation, stray bytes)."""
    text = json.dumps(valid_model).encode()
    name, blob = data.draw(mutated_bytes({"model": text}))
    p = _write(folder / "model.json", blob)
    m = _load_or_our_error(load_model, p)
    if m is not None:
        _model_usable(m)


# --------------------------------------------------------------------------- legends
legend_values = st.one_of(
    st.integers(-5, 300), st.from_regex(r"\A#[0-9a-fA-F]{6}\Z"), st.sampled_from(["#zzzzzz", "#fff", "red", ""]),
    st.lists(st.integers(-5, 300) | st.from_regex(r"\A#[0-9a-fA-F]{6}\Z") | _scalars, max_size=4),
    yaml_values,
)
_colour = st.integers(0, 255) | st.from_regex(r"\A#[0-9a-fA-F]{6}\Z")
_near_legends = st.fixed_dictionaries(
    {"room": _colour | st.lists(_colour, min_size=1, max_size=3),
     "corridor": _colour | st.lists(_colour, min_size=1, max_size=3)},
    optional={"doorway": _colour | st.lists(_colour, max_size=3) | legend_values, "wall": _colour | legend_values})
legend_docs = st.one_of(
    _near_legends,
    st.dictionaries(st.sampled_from(["room", "corridor", "doorway", "wall", "hall", ""]) | st.text(max_size=6)
                    | st.integers(0, 3) | st.none(), legend_values, max_size=6),
    yaml_values,
)


def _legend_usable(leg: Legend) -> None:
    assert len(leg.classes) >= 2 and "wall" not in leg.classes
    colours = [c for cols in leg.colours for c in cols] + list(leg.wall)
    rgb = np.array(colours * 3, dtype=np.uint8).reshape(1, -1, 3)
    labels = leg.classify(rgb, where="picture")
    assert labels.shape == rgb.shape[:2]
    assert labels.min() >= -1 and labels.max() < len(leg.classes)
    assert len(leg.paint) == len(leg.classes)


@PROFILE
@given(doc=legend_docs)
def test_legend_arbitrary_documents(doc):
    leg = _load_or_our_error(parse_legend, doc, where="legend.yaml")
    if leg is not None:
        _legend_usable(leg)
        odd = np.array([[[1, 2, 3]]], dtype=np.uint8)
        _load_or_our_error(leg.classify, odd, where="picture")


@PROFILE
@given(text=st.text(max_size=200) | legend_docs.map(lambda d: yaml.safe_dump(d)))
def test_legend_arbitrary_yaml_text(folder, text):
    p = _write(folder / "legend.yaml", text.encode("utf-8", errors="surrogatepass"))
    leg = _load_or_our_error(load_legend, p)
    if leg is not None:
        _legend_usable(leg)


# --------------------------------------------------------------------------- settings, poses, logs
config_docs = st.one_of(
    yaml_values,
    st.dictionaries(st.sampled_from(["map", "scan", "features", "boosting", "training", "relaxation",
                                     "regions", "hmm", "bogus"]),
                    st.none() | st.dictionaries(st.sampled_from(
                        ["max_cells", "n_beams", "max_range_m", "n_rounds", "order", "weak", "seed",
                         "clip_thresholds_m", "iterations", "hmm_step_min_m", "validation_fraction", "nope"]),
                        map_values, max_size=4), max_size=4),
)


@PROFILE
@given(doc=config_docs)
def test_settings_arbitrary_documents(doc):
    cfg = _load_or_our_error(merge, Config(), doc, where="cfg.yaml")
    if cfg is not None:
        assert isinstance(cfg, Config)
        json.dumps(cfg.to_dict())


# The room's free cells span x in [-0.8, 3.2], y in [2.2, 5.2]: mostly inside, sometimes not.
_junk = st.sampled_from(["nan", "inf", "1e308", "-4", "9", "x", ""])
_x = st.floats(-0.75, 3.15).map(lambda v: f"{v:.3f}")
_y = st.floats(2.25, 5.15).map(lambda v: f"{v:.3f}")
_pose_rows = st.lists(st.one_of(*[st.tuples(_x, _y)] * 12, st.tuples(_x | _junk, _y | _junk), st.tuples(_x, _y, _x))
                      .map(",".join), min_size=1, max_size=5)
_near_csv = st.tuples(st.sampled_from(["x,y\n", "", "# poses\n", "X,Y\n", "x,y,theta\n"]), _pose_rows).map(
    lambda t: t[0] + "\n".join(t[1]) + "\n")


@PROFILE
@given(text=_near_csv | st.text(alphabet="0123456789.,-+eEnaifxytheta# \n\t\"", max_size=200) | st.text(max_size=100))
def test_pose_csv_arbitrary_text(folder, text):
    from topomap.hmm import read_poses_csv

    g = load_map(folder / "room.yaml")
    p = _write(folder / "poses.csv", text.encode("utf-8", errors="surrogatepass"))
    out = _load_or_our_error(read_poses_csv, p, free=g.free, to_cell=g.world_to_cell)
    if out is not None:
        xy, theta = out
        assert xy.ndim == 2 and xy.shape[1] == 2 and np.all(np.isfinite(xy))
        rows, cols = g.world_to_cell(xy[:, 0], xy[:, 1])
        assert np.all(g.free[rows, cols])


carmen_lines = st.lists(
    st.tuples(st.sampled_from(["FLASER", "ROBOTLASER1", "ODOM", "#", ""]),
              st.lists(st.sampled_from(["0", "1", "3", "-1", "0.5", "1e9", "nan", "inf", "x", "180", "3.14"]),
                       max_size=30)).map(lambda t: " ".join([t[0], *t[1]])),
    max_size=6,
).map("\n".join)


@st.composite
def _flaser(draw):
    n = draw(st.integers(1, 12))
    ranges = draw(st.lists(st.sampled_from(["0", "0.5", "2.5", "81", "nan", "-1"]), min_size=n, max_size=n))
    count = draw(st.sampled_from([str(n), str(n), str(n + 1), "0"]))
    pose = draw(st.lists(st.sampled_from(["0", "1.5", "-3.1", "nan", "x"]), min_size=6, max_size=7))
    return " ".join(["FLASER", count, *ranges, *pose, "12.5", "host", "0.1"])


@PROFILE
@given(text=st.lists(_flaser(), min_size=1, max_size=4).map("\n".join) | carmen_lines | st.text(max_size=200))
def test_carmen_arbitrary_logs(folder, text):
    from topomap.logs import parse_carmen, resample_scan

    p = _write(folder / "log.clf", text.encode("utf-8", errors="surrogatepass"))
    readings = _load_or_our_error(parse_carmen, p)
    if readings is not None:
        assert readings
        for r in readings:
            ranges, covered = resample_scan(r, 16)
            assert ranges.shape == (16,) and 0.0 <= covered <= 1.0
