"""Laser features: kernel vs plain-numpy reference, known shapes, invariance, spec."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.naive_features import naive_features, naive_minima
from topomap.errors import ConfigError, ModelError
from topomap.features import AXIS_RATIO_CAP, FEATURE_SET, FeatureSpec, compute_features

SPEC = FeatureSpec()
NAMES = SPEC.names
COL = {n: j for j, n in enumerate(NAMES)}


def f64(ranges, spec=SPEC, **kw):
    return compute_features(np.atleast_2d(ranges), spec=spec, dtype=np.float64, **kw)


def room_scans(rng, n, m=360, *, max_range=30.0):
    """Scans from random points in random boxes, some with pillars, noise and quantisation."""
    theta = 2 * np.pi * np.arange(m) / m
    c, s = np.cos(theta), np.sin(theta)
    out = np.empty((n, m))
    for k in range(n):
        w, h = rng.uniform(0.8, 45, size=2)
        px, py = rng.uniform(0.05, 0.95) * w, rng.uniform(0.05, 0.95) * h
        with np.errstate(divide="ignore"):
            tx = np.where(c > 0, (w - px) / c, np.where(c < 0, -px / c, np.inf))
            ty = np.where(s > 0, (h - py) / s, np.where(s < 0, -py / s, np.inf))
        r = np.minimum(tx, ty)
        if rng.random() < 0.5:  # a round pillar
            ox, oy, rad = rng.uniform(-4, 4), rng.uniform(-4, 4), rng.uniform(0.1, 0.6)
            b = ox * c + oy * s
            disc = b * b - (ox * ox + oy * oy - rad * rad)
            hit = (disc > 0) & (b - np.sqrt(np.maximum(disc, 0)) > 0)
            r = np.where(hit, np.minimum(r, b - np.sqrt(np.maximum(disc, 0))), r)
        if rng.random() < 0.5:
            r = r + rng.normal(0, 0.02, m)
        if rng.random() < 0.5:  # grid-like quantisation: plateaus and tied minima
            r = np.round(r / 0.05) * 0.05
        out[k] = np.clip(r, 0.0, max_range)
    return out


def random_scans(rng, n, m=360, *, max_range=30.0):
    """Wild scans: uniform, spiky, with runs of max-range beams and of equal values."""
    out = rng.uniform(0.0, max_range, (n, m))
    for k in range(n):
        kind = k % 4
        if kind == 1:
            out[k] = rng.choice([0.5, 1.0, 1.5, 30.0], m)  # many ties
        elif kind == 2:
            out[k] = np.cumsum(rng.normal(0, 0.3, m)) % 20 + 0.1
        start, length = rng.integers(m), rng.integers(0, m // 3)
        out[k, (start + np.arange(length)) % m] = max_range * rng.uniform(1.0, 3.0)  # beyond max range
    return out


@pytest.fixture(scope="module")
def scans():
    rng = np.random.default_rng(1234)
    return np.vstack([room_scans(rng, 120), random_scans(rng, 80)])


def naive_matrix(rows, spec=SPEC):
    kw = dict(max_range=spec.max_range_m, clip=spec.clip_thresholds_m, gaps=spec.gap_thresholds_m,
              taus=spec.relative_gap_taus)
    table = [naive_features(r, **kw) for r in rows]
    return np.array([[row[n] for n in spec.names] for row in table])


def scale_of(values):
    """Per-column magnitude for absolute tolerances (Hu invariants can be ~0)."""
    return np.maximum(np.abs(values).max(axis=0), 1e-300)


def assert_columns(got, want, names, *, rtol, atol_rel, what=""):
    """Column by column: |got − want| ≤ rtol·|want| + atol_rel·max|want column|."""
    atol = atol_rel * scale_of(want)
    for j, name in enumerate(names):
        np.testing.assert_allclose(got[:, j], want[:, j], rtol=rtol, atol=atol[j], err_msg=f"{what}{name}")


# ------------------------------------------------------------------ names and shape


def test_names_unique_and_match_columns(scans):
    assert len(set(NAMES)) == len(NAMES) == SPEC.n_features
    assert compute_features(scans[:3], spec=SPEC).shape == (3, len(NAMES))
    for n in ("gaps_0.5m", "delta_clip_2m_mean", "rel_gaps_0.75", "hu_7", "kurtosis", "minima_angle_deg"):
        assert n in NAMES
    other = FeatureSpec(clip_thresholds_m=(3.0,), gap_thresholds_m=(), relative_gap_taus=(0.9, 0.25))
    assert other.n_features == len(NAMES) - 6 - 4
    assert compute_features(scans[:2], spec=other).shape == (2, other.n_features)


def test_float32_default_and_float64_agree(scans):
    a = compute_features(scans, spec=SPEC)
    b = f64(scans)
    assert a.dtype == np.float32 and b.dtype == np.float64
    np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-30)


# ------------------------------------------------------------------ against the reference


def test_every_feature_matches_naive(scans):
    assert_columns(f64(scans), naive_matrix(scans), NAMES, rtol=1e-8, atol_rel=1e-10)


def test_other_parameters_match_naive(scans):
    spec = FeatureSpec(n_beams=360, max_range_m=12.0, clip_thresholds_m=(0.7, 3.0),
                       gap_thresholds_m=(0.1,), relative_gap_taus=(0.9, 0.3, 1.0))
    assert_columns(f64(scans[::7], spec=spec), naive_matrix(scans[::7], spec), spec.names, rtol=1e-8, atol_rel=1e-10)


def test_other_beam_count_matches_naive():
    rng = np.random.default_rng(5)
    spec = FeatureSpec(n_beams=37)
    rows = np.vstack([room_scans(rng, 10, m=37), random_scans(rng, 10, m=37)])
    assert_columns(f64(rows, spec=spec), naive_matrix(rows, spec), spec.names, rtol=1e-8, atol_rel=1e-10)


def test_moments_against_skimage_raster():
    """Area, eccentricity and Hu invariants of a rasterised polygon (an outside oracle)."""
    skd = pytest.importorskip("skimage.draw")
    skm = pytest.importorskip("skimage.measure")
    rng = np.random.default_rng(7)
    d = np.clip(room_scans(rng, 1)[0], 0, 8)
    d[40:70] *= 0.4  # break symmetry a bit more
    theta = 2 * np.pi * np.arange(360) / 360
    px, py = d * np.cos(theta), d * np.sin(theta)
    res = 0.02
    rows = (py - py.min()) / res + 5
    cols = (px - px.min()) / res + 5
    img = np.zeros((int(rows.max()) + 10, int(cols.max()) + 10))
    rr, cc = skd.polygon(rows, cols, img.shape)
    img[rr, cc] = 1
    mu = skm.moments_central(img, order=3)
    hu = skm.moments_hu(skm.moments_normalized(mu, order=3))
    f = dict(zip(NAMES, f64(d)[0]))
    assert f["area"] == pytest.approx(mu[0, 0] * res**2, rel=5e-3)
    ecc = math.sqrt((mu[2, 0] - mu[0, 2]) ** 2 + 4 * mu[1, 1] ** 2) / (mu[2, 0] + mu[0, 2])
    assert f["eccentricity"] == pytest.approx(ecc, abs=5e-3)
    assert f["hu_1"] == pytest.approx(hu[0], rel=5e-3)
    assert f["hu_2"] == pytest.approx(hu[1], rel=5e-2, abs=1e-4 * hu[0] ** 2)
    for k in range(2, 7):
        assert f[f"hu_{k + 1}"] == pytest.approx(abs(hu[k]) if k == 6 else hu[k], rel=0.1, abs=1e-3 * hu[0] ** (2 + k // 3))


# ------------------------------------------------------------------ known answers


def test_circle():
    r = 3.0
    f = dict(zip(NAMES, f64(np.full(360, r))[0]))
    assert f["area"] == pytest.approx(math.pi * r * r, rel=1e-4)
    assert f["perimeter"] == pytest.approx(2 * math.pi * r, rel=1e-4)
    assert f["circularity"] == pytest.approx(4 * math.pi, rel=1e-4)
    assert f["isoperimetric_quotient"] == pytest.approx(1.0, rel=1e-4)
    assert f["eccentricity"] == pytest.approx(0.0, abs=1e-9)
    assert f["axis_ratio"] == pytest.approx(1.0, abs=1e-9)
    assert f["major_axis"] == pytest.approx(2 * r, rel=1e-4)
    assert f["hu_1"] == pytest.approx(1 / (2 * math.pi), rel=1e-4)
    assert all(abs(f[f"hu_{k}"]) < 1e-12 for k in range(2, 8))
    assert f["compactness"] == pytest.approx(2 / (r * r), rel=1e-4)  # πr² / (πr⁴/2)
    assert f["centroid_dist_mean"] == pytest.approx(r, abs=1e-9)
    assert f["centroid_dist_std"] == pytest.approx(0.0, abs=1e-9)
    assert f["rho_mean"] == 1.0 and f["rho_std"] == 0.0 and f["kurtosis"] == 0.0
    assert f["minima_distance"] == 0.0 and f["minima_angle_deg"] == 0.0
    assert f["gaps_0.25m"] == 0 and f["rel_gaps_0.75"] == 0


def test_square_room_from_centre():
    side = 4.0
    theta = 2 * np.pi * np.arange(360) / 360
    d = (side / 2) / np.maximum(np.abs(np.cos(theta)), np.abs(np.sin(theta)))
    f = dict(zip(NAMES, f64(d)[0]))
    assert f["area"] == pytest.approx(side * side, rel=1e-12)  # corners are beams 45, 135, …
    assert f["perimeter"] == pytest.approx(4 * side, rel=1e-12)
    assert f["eccentricity"] == pytest.approx(0.0, abs=1e-9)
    assert f["major_axis"] == pytest.approx(4 * side / math.sqrt(12), rel=1e-9)
    assert f["hu_1"] == pytest.approx(1 / 6, rel=1e-9)
    # The four wall mid-points are the minima at depth side/2, 90° apart.
    assert f["minima_angle_deg"] == pytest.approx(90.0)
    assert f["minima_distance"] == pytest.approx(side / math.sqrt(2), rel=1e-12)


def test_long_corridor():
    theta = 2 * np.pi * np.arange(360) / 360
    with np.errstate(divide="ignore"):
        d = np.minimum(1.0 / np.abs(np.sin(theta)), 30.0)  # 2 m wide, robot in the middle
    f = dict(zip(NAMES, f64(d)[0]))
    assert f["eccentricity"] > 0.95
    assert f["axis_ratio"] > 8
    assert f["minima_angle_deg"] == pytest.approx(180.0)
    assert f["minima_distance"] == pytest.approx(2.0)


def test_minima_rules():
    d = np.full(360, 5.0)
    d[10], d[100], d[200] = 1.0, 2.0, 1.5
    f = dict(zip(NAMES, f64(d)[0]))
    assert f["minima_angle_deg"] == pytest.approx(170.0)
    want = math.sqrt(1 + 2.25 - 3 * math.cos(math.radians(170)))
    assert f["minima_distance"] == pytest.approx(want, rel=1e-12)
    # Three minima tied at the deepest length: the closest pair (300° → 10°, 70° apart).
    d = np.full(360, 5.0)
    d[[10, 100, 300]] = 1.0
    f = dict(zip(NAMES, f64(d)[0]))
    assert f["minima_angle_deg"] == pytest.approx(70.0)
    assert f["minima_distance"] == pytest.approx(2 * math.sin(math.radians(35)), rel=1e-12)
    # A plateau minimum sits at its middle; unique deepest, second tied: the closer one.
    d = np.full(360, 5.0)
    d[10:12] = 1.0  # at 10.5°
    d[[60, 300]] = 2.0  # 49.5° and 70.5° from it
    f = dict(zip(NAMES, f64(d)[0]))
    assert f["minima_angle_deg"] == pytest.approx(49.5)
    # Only one minimum, or none.
    d = np.full(360, 5.0)
    d[3] = 1.0
    assert tuple(f64(d)[0, [COL["minima_distance"], COL["minima_angle_deg"]]]) == (0.0, 0.0)
    assert naive_minima(d) == (0.0, 0.0)


# ------------------------------------------------------------------ invariance


def test_rotation_and_mirror_invariance(scans):
    rng = np.random.default_rng(99)
    base = f64(scans)
    shifts = rng.integers(1, 360, len(scans))
    rotated = np.array([np.roll(s, k) for s, k in zip(scans, shifts)])
    mirrored = np.roll(scans[:, ::-1], 1, axis=1)  # beam k → beam −k, beam 0 stays
    assert np.array_equal(mirrored[:, 0], scans[:, 0])
    for other, what in ((f64(rotated), "rotation"), (f64(mirrored), "mirror")):
        assert_columns(other, base, NAMES, rtol=1e-9, atol_rel=1e-12, what=f"{what}: ")


# ------------------------------------------------------------------ degenerate scans


def test_degenerate_scans_are_finite():
    m = 360
    single = np.zeros(m)
    single[17] = 4.0
    pair = np.zeros(m)
    pair[17:19] = 4.0
    alternating = np.tile([0.0, 3.0], m // 2)
    tiny = np.full(m, 1e-300)
    rows = np.vstack([np.zeros(m), np.full(m, 30.0), np.full(m, 1e9), single, pair, alternating, tiny,
                      np.full(m, np.inf), np.r_[np.full(m - 1, 30.0), 1e-200]])
    for dtype in (np.float64, np.float32):
        f = compute_features(rows, spec=SPEC, dtype=dtype)
        assert np.isfinite(f).all(), [NAMES[j] for j in np.flatnonzero(~np.isfinite(f).all(axis=0))]
    f = f64(rows)
    want = naive_matrix(rows)
    tight = [j for j, n in enumerate(NAMES) if n not in ("hu_5", "hu_6", "hu_7")]
    assert_columns(f[:, tight], want[:, tight], [NAMES[j] for j in tight], rtol=1e-8, atol_rel=1e-10)
    # Hu 5–7 of the thin isosceles triangle are 0 up to round-off of terms of size hu_1⁶.
    for name in ("hu_5", "hu_6", "hu_7"):
        atol = 1e-12 * want[:, COL["hu_1"]] ** 6 + 1e-30
        assert np.all(np.abs(f[:, COL[name]] - want[:, COL[name]]) <= atol + 1e-8 * np.abs(want[:, COL[name]])), name
    zero = dict(zip(NAMES, f[0]))
    assert zero["rho_mean"] == 1.0 and zero["d_norm_mean"] == 1.0 and zero["axis_ratio"] == 1.0
    assert zero["area"] == 0.0 and zero["circularity"] == 0.0 and zero["hu_1"] == 0.0
    assert np.array_equal(f[1], f[2]) and np.array_equal(f[1], f[7])  # beyond max range = max range
    one = dict(zip(NAMES, f[3]))
    assert one["perimeter"] == pytest.approx(8.0) and one["area"] == 0.0
    assert one["centroid_dist_mean"] == pytest.approx(4.0 / m)  # measured from the robot


# ------------------------------------------------------------------ streaming and errors


def test_blocks_and_chunks_give_identical_rows(scans):
    whole = compute_features(scans, spec=SPEC)
    parts = np.vstack([compute_features(scans[:77], spec=SPEC), compute_features(scans[77:], spec=SPEC)])
    assert np.array_equal(whole, parts)
    assert np.array_equal(whole, compute_features(scans, spec=SPEC, n_chunks=1))
    assert compute_features(np.empty((0, 360)), spec=SPEC).shape == (0, len(NAMES))


def test_input_not_modified(scans):
    a = scans[:5].copy()
    a[0, :10] = 99.0
    b = a.copy()
    compute_features(a, spec=SPEC)
    assert np.array_equal(a, b)


def test_bad_ranges_raise(scans):
    with pytest.raises(ModelError, match="180 beams.*n_beams=360"):
        compute_features(np.ones((2, 180)), spec=SPEC)
    bad = scans[:4].copy()
    bad[2, 5] = np.nan
    with pytest.raises(ValueError, match="scan 2 has 1 NaN or negative"):
        compute_features(bad, spec=SPEC)
    bad[2, 5] = -1.0
    with pytest.raises(ValueError, match="scan 2"):
        compute_features(bad, spec=SPEC)
    with pytest.raises(ValueError, match="2-D"):
        compute_features(np.ones(360), spec=SPEC)


# ------------------------------------------------------------------ the spec


def test_spec_round_trip():
    spec = FeatureSpec(n_beams=180, max_range_m=20, clip_thresholds_m=[0.5, 3], relative_gap_taus=(0.6,))
    d = spec.to_dict()
    assert d["feature_set"] == FEATURE_SET and d["names"] == list(spec.names)
    import json

    back = FeatureSpec.from_dict(json.loads(json.dumps(d)))
    assert back == spec and back.names == spec.names
    assert isinstance(back.max_range_m, float) and back.clip_thresholds_m == (0.5, 3.0)
    back.check_compatible(spec)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"n_beams": 180}, "n_beams is 360 in the model but 180 in the current settings"),
        ({"max_range_m": 20.0}, "max_range_m is 30.0 in the model but 20.0"),
        ({"gap_thresholds_m": (0.5,)}, r"gap_thresholds_m is \[0.25, 0.5, 1.0, 2.0\] in the model but \[0.5\]"),
        ({"relative_gap_taus": (0.75, 0.5)}, "relative_gap_taus"),
    ],
)
def test_spec_mismatch(change, message):
    other = FeatureSpec(**change)
    with pytest.raises(ModelError, match=message):
        SPEC.check_compatible(other)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.pop("n_beams"), "missing: n_beams"),
        (lambda d: d.update(feature_set="other-v9"), "feature set 'other-v9'"),
        (lambda d: d.update(colour=3), "unknown setting.*colour"),
        (lambda d: d.update(n_beams="360"), "n_beams must be an integer"),
        (lambda d: d.update(max_range_m=-1), "max_range_m must be a positive"),
        (lambda d: d.update(gap_thresholds_m=0.5), "gap_thresholds_m must be a list"),
        (lambda d: d.update(clip_thresholds_m=[1, "x"]), "clip_thresholds_m must be a number"),
        (lambda d: d.update(relative_gap_taus=[1.5]), r"relative_gap_taus must lie in \(0, 1\]"),
        (lambda d: d.update(names=d["names"][:-1]), "names do not match"),
    ],
)
def test_spec_from_bad_dict(edit, message):
    d = SPEC.to_dict()
    edit(d)
    with pytest.raises(ModelError, match=message):
        FeatureSpec.from_dict(d, where="office.model.json")
    with pytest.raises(ModelError, match="office.model.json"):
        FeatureSpec.from_dict(d, where="office.model.json")


def test_spec_constructor_errors():
    with pytest.raises(ConfigError, match="n_beams must be an integer >= 8"):
        FeatureSpec(n_beams=4)
    with pytest.raises(ConfigError, match="repeated"):
        FeatureSpec(gap_thresholds_m=(0.5, 0.5))
    with pytest.raises(ConfigError, match="max_range_m must be a positive finite"):
        FeatureSpec(max_range_m=float("inf"))
    assert AXIS_RATIO_CAP > 1


def test_spec_from_config():
    from types import SimpleNamespace

    from topomap.features import spec_from_config

    cfg = SimpleNamespace(scan=SimpleNamespace(n_beams=180, max_range_m=12.5),
                          features=SimpleNamespace(clip_thresholds_m=[3.0], gap_thresholds_m=(0.2, 0.4),
                                                   relative_gap_taus=[0.6]))
    spec = spec_from_config(cfg)
    assert spec == FeatureSpec(n_beams=180, max_range_m=12.5, clip_thresholds_m=(3.0,),
                               gap_thresholds_m=(0.2, 0.4), relative_gap_taus=(0.6,))
    config = pytest.importorskip("topomap.config")
    assert spec_from_config(config.Config()) == FeatureSpec()
