"""The public Python API (issue 18, part 1): names, build on a path and on a grid, settings
keywords, errors, and write() giving the CLI's bytes."""

from __future__ import annotations

import subprocess
import sys

import networkx as nx
import pytest

import topomap
from topomap import errors
from topomap.cli import main
from topomap.graph import to_json


def test_public_names():
    for name in ("build", "load_map", "load_model", "load_config", "load_legend", "TopoMap", "__version__",
                 "TopomapError", "MapError", "ConfigError", "SettingError", "ModelError", "LabelError",
                 "OutputError", "UsageError", "TrajectoryError"):
        assert name in topomap.__all__ and hasattr(topomap, name), name
    # The CLI's exit codes come from these very classes.
    assert topomap.MapError is errors.MapError and topomap.MapError.exit_code == 1
    assert topomap.SettingError.exit_code == 2 and issubclass(topomap.SettingError, topomap.ConfigError)
    assert issubclass(topomap.OutputError, topomap.TopomapError)
    with pytest.raises(AttributeError):
        topomap.no_such_name  # noqa: B018


def test_import_topomap_is_light():
    code = ("import sys, topomap; print(sorted(m for m in ('numpy', 'numba', 'networkx', 'scipy', 'PIL') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_version_flag(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"topomap {topomap.__version__}"


@pytest.fixture(scope="module")
def api_map(tiny_model_path, building_dir):
    path = building_dir / "synth_000.yaml"
    model = topomap.load_model(tiny_model_path)
    return path, model, topomap.build(path, model=model, doors_as_edges=True)


def test_build_on_a_path_and_on_a_loaded_grid_give_equal_graphs(api_map):
    path, model, tm = api_map
    grid = topomap.load_map(path)
    tm2 = topomap.build(grid, model=model, doors_as_edges=True)
    assert nx.utils.graphs_equal(tm.graph, tm2.graph)
    assert to_json(tm.graph) == to_json(tm2.graph)
    assert tm.graph.number_of_nodes() > 1
    # The attributes a user reads.
    assert tm.classes == model.classes
    assert tm.labels.shape == tm.raw_labels.shape == tm.segments.shape == grid.shape
    assert (tm.labels[grid.free] >= 0).all() and (tm.labels[~grid.free] == -1).all()
    assert set(tm.segments[grid.free].tolist()) == {int(n) for n in tm.graph.nodes}
    assert tm.grid.resolution == grid.resolution and tm.seconds > 0
    assert sum(tm.counts().values()) == tm.graph.number_of_nodes()


def test_write_in_every_format_equals_the_cli_bytes(api_map, tiny_model_path, tmp_path, capsys):
    path, _, tm = api_map
    cli, api = tmp_path / "cli", tmp_path / "api"
    cli.mkdir()
    api.mkdir()
    base = ["build", str(path), "--model", str(tiny_model_path), "--doors-as-edges", "-q"]
    assert main([*base, "-o", str(cli / "g.graphml"), "--segments", str(cli / "segments.png"),
                 "--labels", str(cli / "labels.png"), "--raw-labels", str(cli / "raw_labels.png"),
                 "--overlay", str(cli / "overlay.png")]) == 0
    assert main([*base, "-o", str(cli / "g.json")]) == 0
    assert main([*base, "-o", str(cli / "g.geojson")]) == 0
    for name in ("g.graphml", "g.json", "g.geojson"):
        assert tm.write(api / name) == api / name  # format from the suffix
    for fmt in ("segments", "labels", "raw_labels"):
        tm.write(api / f"{fmt}.png", fmt)
    tm.overlay(api / "overlay.png")
    names = sorted(p.name for p in cli.iterdir())
    assert names == sorted(p.name for p in api.iterdir()) and len(names) == 7
    for name in names:
        assert (cli / name).read_bytes() == (api / name).read_bytes(), name


def test_write_never_clobbers_and_needs_a_format_for_png(api_map, tmp_path):
    _, _, tm = api_map
    out = tmp_path / "g.json"
    tm.write(out)
    before = out.read_bytes()
    with pytest.raises(topomap.OutputError, match=r"g.json: exists; pass --overwrite"):
        tm.write(out, "graphml")
    assert out.read_bytes() == before
    tm.write(out, "graphml", overwrite=True)
    assert out.read_bytes().startswith(b"<graphml")
    with pytest.raises(topomap.UsageError, match=r"x.png: a .png may be segments"):
        tm.write(tmp_path / "x.png")
    with pytest.raises(topomap.UsageError, match=r"unknown format 'svg'"):
        tm.write(tmp_path / "x.svg", "svg")
    with pytest.raises(topomap.OutputError, match="does not exist"):
        tm.write(tmp_path / "missing" / "g.json")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.json"]  # nothing half-written


def test_settings_keywords_are_the_set_names(api_map, tiny_model_path, tmp_path, capsys):
    path, model, _ = api_map
    tm = topomap.build(path, model=model, relaxation__iterations=3, doors__enabled=False)
    s = tm.graph.graph["settings"]
    assert s["relaxation"]["iterations"] == 3 and s["doors"]["enabled"] is False
    assert tm.config.relaxation.iterations == 3
    out = tmp_path / "g.json"
    assert main(["build", str(path), "--model", str(tiny_model_path), "-o", str(out), "-q",
                 "--set", "relaxation.iterations=3", "--set", "doors.enabled=false"]) == 0
    assert out.read_bytes() == to_json(tm.graph)
    cfg = topomap.load_config(None, relaxation__iterations=3)
    assert topomap.build(path, model=model, config=cfg).graph.graph["settings"] == \
        topomap.build(path, model=model, relaxation__iterations=3).graph.graph["settings"]


@pytest.mark.parametrize("kw, message", [
    ({"relaxation__iterations": -1}, r"relaxation.iterations must be >= 0"),
    ({"relaxation__bogus": 1}, r"unknown setting relaxation.bogus"),
    ({"door_as_edges": True}, r"unknown keyword 'door_as_edges'; settings are keywords SECTION__KEY"),
])
def test_bad_settings_keywords(api_map, kw, message):
    path, model, _ = api_map
    with pytest.raises(topomap.SettingError, match=message) as info:
        topomap.build(path, model=model, **kw)
    assert info.value.exit_code == 2


def test_api_errors_are_the_cli_classes(tmp_path):
    with pytest.raises(topomap.MapError, match=r"nope.yaml.*does not exist"):
        topomap.load_map(tmp_path / "nope.yaml")
    with pytest.raises(topomap.MapError, match=r"nope.yaml.*does not exist"):
        topomap.build(tmp_path / "nope.yaml")
    with pytest.raises(topomap.ModelError, match=r"model file does not exist"):
        topomap.load_model(tmp_path / "nope.json")
    bad = tmp_path / "bad.yaml"
    bad.write_text("relaxation: [1, 2]\n")
    with pytest.raises(topomap.ConfigError, match=r"section 'relaxation' must be a mapping"):
        topomap.load_config(bad)
    with pytest.raises(topomap.UsageError, match=r"takes a Grid or the path of a map, found int"):
        topomap.build(3)


def test_default_settings_and_legends_come_from_package_data():
    from importlib import resources
    from pathlib import Path

    import yaml

    from topomap.config import Config

    root = Path(__file__).resolve().parents[1]
    shipped = resources.files("topomap").joinpath("data/default.yaml").read_bytes()
    assert shipped == (root / "configs" / "default.yaml").read_bytes(), \
        "topomap/data/default.yaml must be a link to configs/default.yaml"
    assert yaml.safe_load(shipped) == Config().to_dict() and topomap.load_config() == Config()
    for name in ("legend", "legend_ipa"):
        assert resources.files("topomap").joinpath(f"data/{name}.yaml").read_bytes() == \
            (root / "configs" / f"{name}.yaml").read_bytes(), name
    ipa = topomap.load_legend("ipa")
    assert ipa.is_grey and ipa.source == "ipa legend"
    assert topomap.load_legend("default").colours == topomap.load_legend(None).colours
