"""Partial-FOV sensors: the Sensor object, arc features against the plain-numpy reference,
sector simulation, realism, and models that record their sensor and refuse another."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from tests.naive_features import naive_features, naive_minima_arc
from tests.test_features import random_scans, room_scans
from topomap.config import load_config
from topomap.errors import ConfigError, ModelError
from topomap.features import FeatureSpec, compute_features, spec_from_config
from topomap.sensor import Sensor, sensor_from_config

ARC = FeatureSpec(n_beams=181, fov_deg=180.0)


def f64(rows, spec):
    return compute_features(np.atleast_2d(rows), spec=spec, dtype=np.float64)


def naive_matrix(rows, spec):
    kw = dict(max_range=spec.max_range_m, clip=spec.clip_thresholds_m, gaps=spec.gap_thresholds_m,
              taus=spec.relative_gap_taus, fov_deg=spec.fov_deg)
    table = [naive_features(r, **kw) for r in rows]
    return np.array([[row[n] for n in spec.names] for row in table])


def assert_columns(got, want, names, *, rtol=1e-8, atol_rel=1e-10):
    atol = atol_rel * np.maximum(np.abs(want).max(axis=0), 1e-300)
    for j, name in enumerate(names):
        np.testing.assert_allclose(got[:, j], want[:, j], rtol=rtol, atol=atol[j], err_msg=name)


@pytest.fixture(scope="module")
def arc_scans():
    """180° sectors (181 beams) of varied 360° scans, plus wild ones."""
    rng = np.random.default_rng(77)
    full = np.vstack([room_scans(rng, 60), random_scans(rng, 40)])
    starts = rng.integers(0, 360, len(full))
    idx = (starts[:, None] + np.arange(181)) % 360
    return np.take_along_axis(full, idx, axis=1)


# ------------------------------------------------------------------ arc features vs reference


@pytest.mark.parametrize("fov,m", [(180.0, 181), (270.0, 541), (90.0, 19)])
def test_arc_features_match_naive(arc_scans, fov, m):
    rng = np.random.default_rng(int(fov))
    spec = FeatureSpec(n_beams=m, fov_deg=fov)
    if m == 181:
        rows = arc_scans
    else:
        rows = np.vstack([room_scans(rng, 15, m=m), random_scans(rng, 10, m=m)])
    assert_columns(f64(rows, spec), naive_matrix(rows, spec), spec.names)


def test_arc_features_mirror_invariant_and_no_wrap(arc_scans):
    f = f64(arc_scans, ARC)
    assert_columns(f64(arc_scans[:, ::-1], ARC), f, ARC.names, rtol=1e-9, atol_rel=1e-12)
    # Reversing is a mirror; rotating the beams of an arc is not a rotation of the scene:
    # the wrap-around pair (last, first) does not exist, so a jump there is no gap.
    d = np.full(181, 2.0)
    d[-1] = 10.0
    g = dict(zip(ARC.names, f64(d, ARC)[0]))
    d2 = d.copy()
    d2[0] = 10.0
    d2[-1] = 2.0
    h = dict(zip(ARC.names, f64(d2, ARC)[0]))
    assert g["gaps_1m"] == h["gaps_1m"] == 1.0
    const = dict(zip(ARC.names, f64(np.full(181, 3.0), ARC)[0]))
    assert const["gaps_0.25m"] == 0.0 and const["delta_mean"] == 0.0


def test_arc_polygon_is_the_seen_sector():
    """A 180° scan of a circle of radius r from its centre: a half disc closed at the robot."""
    r = 4.0
    spec = FeatureSpec(n_beams=721, fov_deg=180.0)
    f = dict(zip(spec.names, f64(np.full(721, r), spec)[0]))
    assert f["area"] == pytest.approx(0.5 * math.pi * r * r, rel=1e-4)
    assert f["perimeter"] == pytest.approx(math.pi * r + 2 * r, rel=1e-4)
    # The half disc's centroid lies 4r/(3π) from the robot; every end point is on the arc.
    c = 4 * r / (3 * math.pi)
    mean = np.mean(np.hypot(r * np.cos(np.linspace(-math.pi / 2, math.pi / 2, 721)) - c,
                            r * np.sin(np.linspace(-math.pi / 2, math.pi / 2, 721))))
    assert f["centroid_dist_mean"] == pytest.approx(mean, rel=1e-4)


def test_arc_minima_rules():
    step = math.radians(1.0)
    d = np.full(181, 5.0)
    d[0] = 0.5  # at an end: not a minimum
    d[[30, 150]] = 1.0
    f = dict(zip(ARC.names, f64(d, ARC)[0]))
    assert f["minima_angle_deg"] == pytest.approx(120.0)
    assert f["minima_distance"] == pytest.approx(2 * math.sin(math.radians(60)), rel=1e-12)
    assert naive_minima_arc(d, step)[1] == pytest.approx(120.0)
    # On a 270° arc, minima 260° apart along the arc are 100° apart geometrically.
    spec = FeatureSpec(n_beams=271, fov_deg=270.0)
    d = np.full(271, 5.0)
    d[[5, 265]] = 1.0
    f = dict(zip(spec.names, f64(d, spec)[0]))
    assert f["minima_angle_deg"] == pytest.approx(100.0)
    # A run touching the end, and a single minimum: none
    d = np.full(181, 5.0)
    d[170:] = 1.0
    d[50] = 2.0
    f = dict(zip(ARC.names, f64(d, ARC)[0]))
    assert (f["minima_distance"], f["minima_angle_deg"]) == (0.0, 0.0)


def test_arc_degenerate_scans_are_finite():
    m = 181
    rows = np.vstack([np.zeros(m), np.full(m, 30.0), np.r_[np.zeros(m - 1), 4.0], np.tile([0.0, 3.0], 91)[:m]])
    f = f64(rows, ARC)
    assert np.isfinite(f).all()
    want = naive_matrix(rows, ARC)
    tight = [j for j, n in enumerate(ARC.names) if n not in ("hu_5", "hu_6", "hu_7")]
    assert_columns(f[:, tight], want[:, tight], [ARC.names[j] for j in tight])
    # Hu 5–7 of a symmetric sector are 0 up to round-off of terms of size hu_1⁶.
    hu1 = want[:, ARC.names.index("hu_1")]
    for name in ("hu_5", "hu_6", "hu_7"):
        j = ARC.names.index(name)
        assert np.all(np.abs(f[:, j] - want[:, j]) <= 1e-12 * hu1 ** 6 + 1e-20), name


def test_360_spec_writes_no_fov_and_reads_old_dicts():
    d = FeatureSpec().to_dict()
    assert "fov_deg" not in d
    assert FeatureSpec.from_dict(d) == FeatureSpec()
    a = ARC.to_dict()
    assert a["fov_deg"] == 180.0 and FeatureSpec.from_dict(a) == ARC
    with pytest.raises(ModelError, match="fov_deg is 180.0 in the model but 360.0"):
        ARC.check_compatible(FeatureSpec(n_beams=181))
    with pytest.raises(ConfigError, match="fov_deg must be in"):
        FeatureSpec(fov_deg=400.0)


# ------------------------------------------------------------------ the sensor object


def test_sensor_geometry():
    s = Sensor(fov_deg=180.0, step_deg=1.0)
    assert s.n_beams == 181 and s.n_cast == 360 and not s.full
    assert s.angles_deg()[[0, 90, -1]].tolist() == [-90.0, 0.0, 90.0]
    cw = Sensor(fov_deg=180.0, step_deg=0.5, beam_order="cw")
    assert cw.n_beams == 361 and cw.angles_deg()[[0, -1]].tolist() == [90.0, -90.0]
    full = Sensor()
    assert full.full and full.n_beams == 360 and full.angles_deg()[1] == 1.0
    assert "180° front laser, 181 beams at 1°" in s.describe()
    assert Sensor.from_dict(s.to_dict(), where="x") == s


@pytest.mark.parametrize("kw,msg", [
    (dict(fov_deg=0.0), "fov_deg must be in"),
    (dict(step_deg=0.7), "step_deg must divide 360"),
    (dict(fov_deg=181.0, step_deg=2.0), "whole number"),
    (dict(beam_order="up"), "beam_order"),
    (dict(dropout_prob=1.5), "dropout_prob must be in"),
    (dict(range_noise_m=-0.1), "range_noise_m must be >= 0"),
    (dict(short_return_mean_m=0.0), "short_return_mean_m must be > 0"),
])
def test_sensor_bad_settings(kw, msg):
    with pytest.raises(ConfigError, match=msg):
        Sensor(**kw)


def test_sector_is_exact_slice():
    rng = np.random.default_rng(3)
    full = rng.uniform(0, 10, (20, 360))
    s = Sensor(fov_deg=180.0)
    h = rng.integers(0, 360, 20)
    out = s.sector(full, h)
    for n in range(20):
        want = [full[n, (h[n] - 90 + k) % 360] for k in range(181)]
        assert out[n].tolist() == want
    cw = Sensor(fov_deg=180.0, beam_order="cw").sector(full, h)
    assert np.array_equal(cw, out[:, ::-1])


def test_simulate_from_a_real_cast_equals_casting_those_beams():
    """A sector of a 360° cast is the scan the front laser would take (same rays)."""
    from topomap.raycast import cast_scans

    rng = np.random.default_rng(0)
    blocking = rng.random((40, 50)) < 0.15
    blocking[15:25, 20:30] = False
    rows, cols = np.nonzero(~blocking)
    rows, cols = rows[:30], cols[:30]
    full = cast_scans(blocking, rows, cols, resolution=0.05, n_beams=360, max_range=30.0)
    s = Sensor(fov_deg=90.0)
    g = np.random.default_rng(1)
    sim = s.simulate(full, g)
    h = np.random.default_rng(1).integers(0, 360, 30)
    assert np.array_equal(sim, full[np.arange(30)[:, None], (h[:, None] - 45 + np.arange(91)) % 360])


def test_degrade_statistics():
    rng = np.random.default_rng(4)
    exact = np.full((400, 181), 6.0)
    s = Sensor(fov_deg=180.0, range_noise_m=0.02)
    out = s.degrade(exact, rng)
    assert abs(np.std(out - exact) - 0.02) < 0.001 and np.array_equal(exact, np.full((400, 181), 6.0))
    drop = Sensor(fov_deg=180.0, dropout_prob=0.1).degrade(exact, rng)
    assert abs(np.mean(drop == 30.0) - 0.1) < 0.01 and set(np.unique(drop)) == {6.0, 30.0}
    short = Sensor(fov_deg=180.0, short_return_prob=0.05, short_return_mean_m=1.0).degrade(exact, rng)
    hit = short < 6.0
    assert abs(hit.mean() - 0.05) < 0.005
    # exponential of mean 1 truncated at 6: mean = 1 - 6 e^-6 / (1 - e^-6)
    want = 1 - 6 * math.exp(-6) / (1 - math.exp(-6))
    assert abs(short[hit].mean() - want) < 0.05 and short.min() >= 0.0


def test_degrade_reads_dropouts_as_track_reads_no_returns():
    # A ramp along the scan: a dropout read as ``interpolate`` is exactly its returned neighbours
    # interpolated (the ramp itself); at an end it is the nearest one; ``max_range`` as before.
    exact = np.tile(np.linspace(2.0, 11.0, 181), (300, 1))
    s = Sensor(fov_deg=180.0, dropout_prob=0.1)
    plain = s.degrade(exact, np.random.default_rng(9))
    dropped = plain == 30.0
    assert abs(dropped.mean() - 0.1) < 0.01
    interp = s.degrade(exact, np.random.default_rng(9), no_return="interpolate")
    inner = np.zeros_like(dropped)
    for n in range(len(exact)):  # a dropout with a returned beam on both sides
        ok = np.flatnonzero(~dropped[n])
        inner[n, ok[0]:ok[-1] + 1] = True
        np.testing.assert_allclose(interp[n, :ok[0]], exact[n, ok[0]])
        np.testing.assert_allclose(interp[n, ok[-1] + 1:], exact[n, ok[-1]])
    np.testing.assert_allclose(interp[inner], exact[inner])
    # the same as reading the scans with no-return = max range, as track does
    read, _ = s.read_scans(np.where(dropped, np.inf, exact), start_rad=-math.pi / 2, step_rad=math.radians(1.0),
                           no_return_m=30.0, no_return="interpolate")
    np.testing.assert_allclose(interp, read)
    with pytest.raises(ValueError, match="no_return"):
        s.degrade(exact, np.random.default_rng(9), no_return="zero")


# ------------------------------------------------------------------ settings and models


def test_sensor_from_config_and_spec():
    cfg = load_config(None, ["sensor.fov_deg=180", "scan.n_beams=720", "training.dropout_prob=0.02"])
    s = sensor_from_config(cfg)
    assert s.n_beams == 361 and s.step_deg == 0.5 and s.dropout_prob == 0.02
    spec = spec_from_config(cfg)
    assert spec.n_beams == 361 and spec.fov_deg == 180.0
    assert spec_from_config(load_config()) == FeatureSpec()
    with pytest.raises(ConfigError, match="whole number"):
        load_config(None, ["sensor.fov_deg=180.5"])


def test_model_records_sensor_and_refuses_others(tmp_path):
    from topomap.model import load_model, model_from_dict

    doc = json.loads(load_model().to_bytes())
    assert doc["settings"]["sensor"]["fov_deg"] == 360.0
    old = json.loads(json.dumps(doc))
    del old["settings"]["sensor"]  # models written before sensors were recorded
    assert model_from_dict(old, where="old").sensor.same_geometry(Sensor())
    m = model_from_dict(doc, where="m.json")
    with pytest.raises(ModelError, match=r"m.json: the model was made for a 360° scanner.*describe a 180° front laser"):
        m.check_settings(load_config(None, ["sensor.fov_deg=180"]), where="m.json")
    bad = json.loads(json.dumps(doc))
    bad["settings"]["sensor"]["fov_deg"] = 180.0
    with pytest.raises(ModelError, match="n_beams 360 does not match its settings"):
        model_from_dict(bad, where="b.json")
    bad["settings"]["sensor"]["n_beams"] = 181
    with pytest.raises(ModelError, match="disagree"):
        model_from_dict(bad, where="b.json")


@pytest.fixture(scope="module")
def tiny_180_model(building_dir, tmp_path_factory):
    """A 180° front-laser model trained quickly, with realism, on the two small buildings."""
    import os

    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        pytest.skip("training takes minutes with numba off")
    from topomap.legend import load_legend
    from topomap.training import read_labelled_map, train_model

    legend = load_legend(None)
    maps = [read_labelled_map(p, legend) for p in sorted(building_dir.glob("*_labels.png"))]
    config = load_config(None, ["training.n_samples=2000", "boosting.n_rounds=10", "training.hmm_runs=100",
                                "sensor.fov_deg=180", "training.noise_std_m=0.02", "training.dropout_prob=0.02",
                                "training.short_return_prob=0.03"])
    model, _ = train_model(maps, legend, config)
    path = tmp_path_factory.mktemp("model180") / "m180.json"
    path.write_bytes(model.to_bytes())
    return path


def test_training_a_180_model(tiny_180_model, building_dir):
    from topomap.grid import load_map
    from topomap.model import load_model
    from topomap.pipeline import build

    m = load_model(tiny_180_model)
    assert m.sensor.fov_deg == 180.0 and m.sensor.n_beams == 181 and m.sensor.dropout_prob == 0.02
    assert m.features.n_beams == 181 and m.features.fov_deg == 180.0
    assert load_model(tiny_180_model).to_bytes() == tiny_180_model.read_bytes()
    # its scans classify well above chance on the map it saw
    from topomap.legend import load_legend
    from topomap.training import read_labelled_map, map_features

    lab = read_labelled_map(sorted(building_dir.glob("*_labels.png"))[0], load_legend(None))
    rows, cols = np.nonzero(lab.free)
    sel = np.random.default_rng(0).choice(len(rows), 2000, replace=False)
    cfg = load_config(None, ["sensor.fov_deg=180"])
    X = map_features(lab.free, rows[sel], cols[sel], resolution=lab.resolution, config=cfg, spec=m.features,
                     rng=np.random.default_rng(1))
    rate = np.mean(np.argmax(m.histogram(X), axis=1) == lab.labels[rows[sel], cols[sel]])
    assert rate > 0.6
    # build simulates 360° scans at every cell: it refuses the 180° model, naming both sensors
    grid = load_map(building_dir / "synth_000.yaml")
    with pytest.raises(ModelError, match="made for a 180° front laser.*describe a 360° scanner"):
        build(grid, m, load_config(), model_name="m180.json")


# ------------------------------------------------------------------ recorded scans and track


def _scan_log(ranges, start, step, poses, max_range=80.0):
    from topomap.logs import LaserLayout, ScanLog

    ranges = np.asarray(ranges, dtype=np.float32)
    n = len(ranges)
    poses = np.asarray(poses, dtype=np.float64)
    return ScanLog(source="test", kind="FLASER", layout=LaserLayout(ranges.shape[1], start, step, max_range),
                   ranges=ranges, poses=poses, robot_poses=poses, timestamps=np.arange(n, dtype=float),
                   ids=np.arange(1, n + 1))


def test_read_scans_layouts():
    deg = math.pi / 180
    s = Sensor(fov_deg=180.0)
    log180 = np.linspace(1.0, 29.0, 180)  # FLASER 180: -90 ... +89 at 1°
    out, cov = s.read_scans(log180[None], start_rad=-90 * deg, step_rad=deg, no_return_m=80.0)
    assert cov.all() and out[0, :180].tolist() == log180.tolist() and out[0, 180] == log180[-1]
    log361 = np.linspace(1.0, 29.0, 361)  # 0.5° from -90 to +90: every other beam
    out, cov = s.read_scans(log361[None], start_rad=-90 * deg, step_rad=0.5 * deg, no_return_m=80.0)
    assert cov.all() and out[0].tolist() == log361[::2].tolist()
    # "no return" and beyond the model's range read as its max range
    weird = log180.copy()
    weird[[3, 4, 5, 6]] = [81.9, np.nan, 0.0, 45.0]
    out, _ = s.read_scans(weird[None], start_rad=-90 * deg, step_rad=deg, no_return_m=80.0)
    assert out[0, 3:7].tolist() == [30.0] * 4
    # a 180° log covers half of a 360° sensor; a 360° log all of it
    full = Sensor()
    _, cov = full.read_scans(log361[None], start_rad=-90 * deg, step_rad=0.5 * deg, no_return_m=80.0)
    assert 0.49 < cov.mean() < 0.52
    _, cov = full.read_scans(np.ones((1, 720)), start_rad=-math.pi, step_rad=0.5 * deg, no_return_m=80.0)
    assert cov.all()


def _room_grid(tmp_path):
    from topomap.grid import load_map

    img = np.zeros((60, 80), dtype=np.uint8)
    img[5:55, 5:75] = 254
    img[20:40, 30:32] = 0  # a wall piece inside
    from PIL import Image

    Image.fromarray(img).save(tmp_path / "room.pgm")
    (tmp_path / "room.yaml").write_text("image: room.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
                                        "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return load_map(tmp_path / "room.yaml")


def test_complete_from_map_gives_the_full_scan(tmp_path):
    """A front half cast in the map, completed from the same map, is the 360° cast exactly."""
    from topomap.raycast import cast_scans
    from topomap.sensor import recorded_scans

    grid = _room_grid(tmp_path)
    rows = np.array([10, 30, 45])
    cols = np.array([10, 50, 20])
    x, y = grid.cell_to_world(rows, cols)
    heads = np.radians([0.0, 37.0, 271.0])
    front = Sensor(fov_deg=180.0).cast(grid.blocking(), rows, cols, heads, resolution=grid.resolution)
    log = _scan_log(front, -math.pi / 2, math.radians(1.0), np.c_[x, y, heads])
    full = Sensor()
    done, cov = recorded_scans(log, full, grid=grid, complete=True)
    assert 0.49 < cov < 0.52
    want = cast_scans(grid.blocking(), rows, cols, resolution=grid.resolution, n_beams=360, max_range=30.0)
    for i, h in enumerate([0, 37, 271]):
        # beam k at heading + k°; the recorded half went through float32
        got, ref = done[i], np.roll(want[i], -h)
        seen = np.r_[0:91, 270:360]
        assert np.array_equal(np.delete(got, seen), np.delete(ref, seen))
        np.testing.assert_allclose(got[seen], ref[seen], rtol=1e-6)


def _write_flaser(path, ranges, poses):
    lines = []
    for r, (x, y, th) in zip(ranges, poses):
        lines.append(f"FLASER {len(r)} " + " ".join(f"{v:.4f}" for v in r)
                     + f" {x:.4f} {y:.4f} {th:.6f} {x:.4f} {y:.4f} {th:.6f} 1.0 host 1.0")
    path.write_text("\n".join(lines) + "\n")


def _front_log(tmp_path):
    """A room map and a FLASER 180 log (-90 ... +89 deg) of a 180 deg front laser at four poses:
    (grid, rows, cols, headings, the 181-beam scans, the log path)."""
    grid = _room_grid(tmp_path)
    rows, cols = np.array([10, 12, 30, 45]), np.array([10, 20, 50, 20])
    x, y = grid.cell_to_world(rows, cols)
    heads = np.radians([0.0, 90.0, 180.0, 45.0])
    scans = Sensor(fov_deg=180.0).cast(grid.blocking(), rows, cols, heads, resolution=grid.resolution)
    log = tmp_path / "run.clf"
    _write_flaser(log, scans[:, :180], list(zip(x, y, heads)))
    return grid, rows, cols, heads, scans, log


def test_track_log_sensor_choice(tmp_path, tiny_model_path, tiny_180_model):
    from topomap.cli import main

    grid, rows, cols, heads, scans, log = _front_log(tmp_path)
    x, y = grid.cell_to_world(rows, cols)
    m = str(tmp_path / "room.yaml")
    out = tmp_path / "out.csv"
    # the 360° model refuses the 180° log, naming both
    r = CliRunnerLike(main, ["track", m, str(log), "--model", str(tiny_model_path), "--no-complete-from-map",
                             "-o", str(out)])
    assert r.code == 1 and "179° laser, 180 beams at 1°" in r.err and "made for a 360° scanner" in r.err
    assert not out.exists()
    # by default the unseen half is cast in the map: the labels of the full 360° scans
    assert CliRunnerLike(main, ["track", m, str(log), "--model", str(tiny_model_path), "-o", str(out), "-q"]).code == 0
    from topomap.model import load_model
    from topomap.raycast import cast_scans

    m360 = load_model(tiny_model_path)
    full = cast_scans(grid.blocking(), rows, cols, resolution=grid.resolution, n_beams=360, max_range=30.0)
    z = m360.histogram(compute_features(full, spec=m360.features))
    got = [ln.split(",")[2] for ln in out.read_text().splitlines()[1:]]
    assert len(got) == 4 and np.mean([a == m360.classes[b] for a, b in zip(got, np.argmax(z, 1))]) >= 0.75
    # without completion and without --model: the shipped 180° model
    out4 = tmp_path / "out_shipped.csv"
    r = CliRunnerLike(main, ["track", m, str(log), "--no-complete-from-map", "-o", str(out4)])
    assert r.code == 0 and "shipped 180° front-laser model" in r.err
    # the 180° model reads it; labels are those of the sensor's own scans
    out2 = tmp_path / "out180.csv"
    assert CliRunnerLike(main, ["track", m, str(log), "--model", str(tiny_180_model), "--no-complete-from-map",
                                "-o", str(out2), "-q"]).code == 0

    mdl = load_model(tiny_180_model)
    rounded = np.round(scans, 4)
    rounded[:, 180] = rounded[:, 179]
    z = mdl.histogram(compute_features(rounded, spec=mdl.features))
    raw = [line.split(",")[2] for line in out2.read_text().splitlines()[1:]]
    assert raw == [mdl.classes[i] for i in np.argmax(z, axis=1)]
    # poses CSV with the 180° model: cast along theta
    csv = tmp_path / "poses.csv"
    csv.write_text("x,y,theta\n" + "".join(f"{a},{b},{math.degrees(t)}\n" for a, b, t in zip(x, y, heads)))
    out3 = tmp_path / "out3.csv"
    assert CliRunnerLike(main, ["track", m, str(csv), "--model", str(tiny_180_model), "-o", str(out3), "-q"]).code == 0
    z = mdl.histogram(compute_features(scans, spec=mdl.features))
    assert [ln.split(",")[2] for ln in out3.read_text().splitlines()[1:]] == [mdl.classes[i] for i in np.argmax(z, 1)]


class CliRunnerLike:
    """Run the CLI in-process; exit code and stderr."""

    def __init__(self, main, args):
        import contextlib
        import io

        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            self.code = main(args)
        self.err = err.getvalue()


def test_no_return_readings_interpolate():
    deg = math.pi / 180
    s = Sensor(fov_deg=180.0)
    r = np.linspace(1.0, 10.0, 181)
    r[[0, 50, 51, 52, 180]] = [np.inf, np.inf, 0.0, np.nan, 90.0]  # ends and a run; 90 >= the laser's 80
    out, _ = s.read_scans(r[None], start_rad=-90 * deg, step_rad=deg, no_return_m=80.0, no_return="interpolate")
    want = np.linspace(1.0, 10.0, 181)
    want[0], want[180] = want[1], want[179]  # an end takes its nearest valid beam
    np.testing.assert_allclose(out[0], want, rtol=1e-12)  # inside a run: linear between 49 and 53
    out, _ = s.read_scans(r[None], start_rad=-90 * deg, step_rad=deg, no_return_m=80.0)
    assert out[0, [0, 50, 51, 52, 180]].tolist() == [30.0] * 5
    out, _ = s.read_scans(np.full((1, 181), np.inf), start_rad=-90 * deg, step_rad=deg, no_return_m=80.0,
                          no_return="interpolate")
    assert (out == 30.0).all()


def test_track_picks_the_real_laser_model_for_recorded_scans(tmp_path):
    from topomap.cli import main
    from topomap.cli.track import _pick_model
    from topomap.cli.options import Reporter
    from topomap.logs import read_recording
    from topomap.model import load_shipped_model

    log = _front_log(tmp_path)[-1]
    rec = read_recording(log)
    quiet = Reporter(quiet=True)
    laser, name = _pick_model(None, rec, True, quiet)
    assert name == "shipped real-laser 360° model" and laser.sensor.full
    # it is the model trained with the laser's realism; scans cast in MAP get the default model
    assert laser.provenance["settings"]["training"]["short_return_prob"] > 0
    csv_model, csv_name = _pick_model(None, None, True, quiet)
    assert csv_name == "default model" and csv_model.provenance["settings"]["training"]["short_return_prob"] == 0
    # the whole command: without --model the labels are the real-laser model's
    m = str(tmp_path / "room.yaml")
    out_a, out_b = tmp_path / "a.csv", tmp_path / "b.csv"
    shipped = Path(__import__("topomap").__file__).parent / "data" / "default_model_laser.json"
    assert CliRunnerLike(main, ["track", m, str(log), "-o", str(out_a), "-q"]).code == 0
    assert CliRunnerLike(main, ["track", m, str(log), "--model", str(shipped), "-o", str(out_b), "-q"]).code == 0
    assert out_a.read_text() == out_b.read_text()
    assert load_shipped_model("laser").sensor.describe() == laser.sensor.describe()
