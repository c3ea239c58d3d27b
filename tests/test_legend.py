from pathlib import Path

import numpy as np
import pytest

from topomap.errors import LabelError
from topomap.legend import load_legend, parse_legend

ROOT = Path(__file__).resolve().parents[1]


def test_default_legend_is_configs_legend():
    a = load_legend(None)
    b = load_legend(ROOT / "configs" / "legend.yaml")
    assert a.classes == b.classes == ("room", "corridor", "doorway")
    assert a.colours == b.colours
    assert not a.is_grey


def test_ipa_legend_reads_grey_values():
    leg = load_legend(ROOT / "configs" / "legend_ipa.yaml")
    assert leg.classes == ("room", "corridor", "doorway")
    assert leg.is_grey
    img = np.array([[0, 77, 115], [179, 79, 0]], dtype=np.uint8)
    rgb = np.repeat(img[..., None], 3, axis=2)
    assert leg.classify(rgb, where="x").tolist() == [[-1, 0, 1], [2, 0, -1]]


def test_unknown_colour_names_colour_and_pixel():
    leg = parse_legend({"room": ["#4e79a7"], "corridor": [115], "wall": [0]}, where="leg.yaml")
    rgb = np.zeros((3, 4, 3), dtype=np.uint8)
    rgb[2, 1] = (1, 2, 3)
    with pytest.raises(LabelError, match=r"map.png: colour #010203 at pixel \(x=1, y=2\)"):
        leg.classify(rgb, where="map.png")
    rgb[2, 1] = (50, 50, 50)
    with pytest.raises(LabelError, match=r"colour 50 at pixel"):
        leg.classify(rgb, where="map.png")


@pytest.mark.parametrize(
    "doc, message",
    [
        ([1, 2], r"must be a mapping"),
        ({}, r"must be a mapping"),
        ({"room": [300], "corridor": [1]}, r"outside 0-255"),
        ({"room": ["#12345"], "corridor": [1]}, r"is not a grey value"),
        ({"room": [True], "corridor": [1]}, r"is not a grey value"),
        ({"room": [1], "corridor": [1]}, r"given for both room and corridor"),
        ({"room": [1]}, r"at least two classes"),
        ({"room": [], "corridor": [1]}, r"expected a list"),
        ({5: [1], "corridor": [2]}, r"class names must be strings"),
    ],
)
def test_bad_legends(doc, message):
    with pytest.raises(LabelError, match=message):
        parse_legend(doc, where="leg.yaml")


def test_legend_file_errors(tmp_path):
    p = tmp_path / "l.yaml"
    p.write_text("room: [1\n")
    with pytest.raises(LabelError, match=r"l.yaml: not valid YAML"):
        load_legend(p)
    with pytest.raises(LabelError, match=r"cannot read legend"):
        load_legend(tmp_path / "nope.yaml")
