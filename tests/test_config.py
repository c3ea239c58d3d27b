from pathlib import Path

import pytest
import yaml

from topomap.config import Config, load_config, parse_override
from topomap.errors import ConfigError, SettingError

ROOT = Path(__file__).resolve().parents[1]


def test_configs_default_yaml_equals_the_code_defaults():
    data = yaml.safe_load((ROOT / "configs" / "default.yaml").read_text())
    assert data == Config().to_dict()


def test_shipped_yaml_reads_the_same_with_either_parser():
    from topomap.config import default_config, load_shipped_yaml

    for name in ("default.yaml", "legend.yaml", "legend_ipa.yaml"):
        text = (ROOT / "configs" / name).read_text()
        assert load_shipped_yaml(text) == yaml.safe_load(text), name
    assert default_config() == Config()


def test_file_then_overrides(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("scan:\n  n_beams: 180\nrelaxation:\n  iterations: 7\n")
    c = load_config(cfg, ["relaxation.iterations=3", "boosting.order=heuristic"])
    assert c.scan.n_beams == 180
    assert c.relaxation.iterations == 3
    assert c.boosting.order == "heuristic"
    assert c.scan.max_range_m == 30.0


def test_int_given_for_float_becomes_float():
    c = load_config(None, ["scan.max_range_m=10"])
    assert c.scan.max_range_m == 10.0 and isinstance(c.scan.max_range_m, float)


def test_list_setting():
    c = load_config(None, ["features.gap_thresholds_m=[0.5, 1]"])
    assert c.features.gap_thresholds_m == (0.5, 1.0)


@pytest.mark.parametrize(
    "override, message",
    [
        ("scan.n_beams=0", r"scan.n_beams must be > 0"),
        ("scan.n_beams=3.5", r"scan.n_beams must be an integer"),
        ("scan.bogus=1", r"unknown setting scan.bogus"),
        ("nosection.x=1", r"unknown section 'nosection'"),
        ("boosting.order=random", r"boosting.order must be one of exhaustive \| heuristic"),
        ("boosting.validation_fraction=1.5", r"must be in \(0, 1\)"),
        ("boosting.weak=[stump]", r"must list threshold and/or interval"),
        ("map.unknown_blocks_beams=maybe", r"must be true or false"),
        ("relaxation.tolerance=-1", r"must be >= 0"),
        ("scan.max_range_m=.inf", r"must be finite"),
        ("justakey", r"expected SECTION.KEY=VALUE"),
        ("training.hmm_step_min_m=0.9", r"hmm_step_min_m must be <= training.hmm_step_max_m"),
    ],
)
def test_bad_overrides(override, message):
    with pytest.raises(SettingError, match=message) as info:
        load_config(None, [override])
    assert isinstance(info.value, ConfigError)
    assert info.value.exit_code == 2  # a wrong command line is a usage error (DESIGN §13)


def test_bad_files(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("scan: [1, 2\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: not valid YAML"):
        load_config(bad)
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match=r"expected a mapping of sections"):
        load_config(bad)
    with pytest.raises(ConfigError, match=r"missing.yaml: cannot read config"):
        load_config(tmp_path / "missing.yaml")
    bad.write_text("scan:\n  n_beams: 0\n")
    with pytest.raises(ConfigError, match=r"bad.yaml.*scan.n_beams must be > 0") as info:
        load_config(bad, ["scan.max_range_m=10"])
    assert not isinstance(info.value, SettingError) and info.value.exit_code == 1  # a bad file is bad data


def test_parse_override_value_is_yaml():
    assert parse_override("a.b=true") == {"a": {"b": True}}
    assert parse_override("a.b=1e-3") == {"a": {"b": 1e-3}}


def test_whole_float_is_an_integer_setting():
    assert load_config(None, ["map.max_cells=1e9"]).map.max_cells == 1_000_000_000
    with pytest.raises(ConfigError, match=r"map.max_cells must be an integer, found 1.5"):
        load_config(None, ["map.max_cells=1.5"])
