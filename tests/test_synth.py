"""Synthetic labelled buildings: determinism, invariants of the labels, files on disk."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from PIL import Image
from scipy import ndimage as ndi

from topomap.errors import ConfigError
from topomap.synth import (
    CLASSES,
    DEFAULT_COLOURS,
    EXTRA_KINDS,
    KINDS,
    SynthBuilding,
    generate_building,
    synth_buildings,
    write_building,
)

# Small buildings keep the test fast: at most 20 m across, 0.1 m cells (≈ 200 × 200).
SMALL = dict(max_extent_m=20.0, resolution_m=0.1)
N8 = np.ones((3, 3), dtype=bool)
ROOM, CORRIDOR, DOORWAY = 0, 1, 2


ALL_KINDS = KINDS + EXTRA_KINDS


def _build(kind, seed, **kw):
    return generate_building(np.random.default_rng([seed, ALL_KINDS.index(kind)]), name=f"t_{kind}", kind=kind,
                             **{**SMALL, **kw})


@pytest.fixture(scope="module")
def noisy():
    """One building of each type, with furniture, rotation and noise as drawn; four more with a
    diagonal corridor and dead-end stubs."""
    strips = dict(diagonal_corridor_prob=1.0, corridor_stub_prob=1.0, rotate_prob=0.0)
    return [_build(k, 11) for k in ALL_KINDS] + [_build(k, 13, **strips) for k in ("spine", "ring", "lab", "comb")]


@pytest.fixture(scope="module")
def clean():
    """One building of each type, axis-aligned and noise-free (furniture always on)."""
    return [_build(k, 5, noise_prob=0.0, rotate_prob=0.0, furniture_prob=1.0) for k in ALL_KINDS]


def _both(noisy, clean):
    return list(noisy) + list(clean)


# --------------------------------------------------------------------------- determinism


def test_same_seed_same_arrays():
    a = generate_building(123, name="x", **SMALL)
    b = generate_building(np.random.default_rng(123), name="x", **SMALL)
    for f in ("occupancy", "labels", "gt_segmentation"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert a.resolution == b.resolution
    c = generate_building(124, name="x", **SMALL)
    assert a.occupancy.shape != c.occupancy.shape or not np.array_equal(a.occupancy, c.occupancy)


def test_same_seed_same_bytes_on_disk(tmp_path):
    d1, d2, d3 = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    synth_buildings(d1, count=2, seed=3, **SMALL)
    synth_buildings(d2, count=2, seed=3, **SMALL)
    synth_buildings(d3, count=2, seed=4, **SMALL)
    names = sorted(p.name for p in d1.iterdir())
    assert names == sorted(p.name for p in d2.iterdir())
    assert len(names) == 8 and not any(n.endswith(".tmp") for n in names)
    for n in names:
        assert (d1 / n).read_bytes() == (d2 / n).read_bytes(), n
    differ = [n for n in names if not n.endswith(".yaml") and (d1 / n).read_bytes() != (d3 / n).read_bytes()]
    assert len(differ) == 6


def test_building_i_does_not_depend_on_count(tmp_path):
    one = synth_buildings(tmp_path / "a", count=1, seed=7, **SMALL)
    three = synth_buildings(tmp_path / "b", count=3, seed=7, **SMALL)
    np.testing.assert_array_equal(one[0].labels, three[0].labels)
    assert (tmp_path / "a" / "synth_000.pgm").read_bytes() == (tmp_path / "b" / "synth_000.pgm").read_bytes()


def test_synth_buildings_varies_types_and_reports(tmp_path):
    lines = []
    out = synth_buildings(tmp_path, count=len(KINDS), seed=0, progress=lines.append, **SMALL)
    assert [b.name for b in out] == [f"synth_{i:03d}" for i in range(len(KINDS))]
    assert len(lines) == len(KINDS)
    kinds = {line.split(":")[1].split(",")[0].strip() for line in lines}
    assert kinds == set(KINDS)


# --------------------------------------------------------------------------- invariants


def test_values_and_labels_agree_with_free(noisy, clean):
    for b in _both(noisy, clean):
        assert isinstance(b, SynthBuilding)
        assert b.occupancy.dtype == np.uint8 and b.labels.dtype == np.int8 and b.gt_segmentation.dtype == np.uint8
        assert b.occupancy.shape == b.labels.shape == b.gt_segmentation.shape
        assert max(b.occupancy.shape) <= 1000
        assert set(np.unique(b.occupancy)) <= {0, 205, 254}
        assert set(np.unique(b.labels)) <= {-1, 0, 1, 2}
        assert set(np.unique(b.gt_segmentation)) <= {0, 255}
        free = b.occupancy == 254
        np.testing.assert_array_equal(b.labels >= 0, free, err_msg=b.name)
        assert (b.labels == ROOM).any() and (b.labels == CORRIDOR).any() and (b.labels == DOORWAY).any(), b.name


def test_outside_unknown_and_border_closed(noisy, clean):
    for b in _both(noisy, clean):
        occ = b.occupancy
        border = np.concatenate([occ[0], occ[-1], occ[:, 0], occ[:, -1]])
        assert (border == 205).all(), b.name
        assert (occ == 0).any()
    # Without sensor noise the outer wall is closed: no free cell touches unknown.
    for b in clean:
        near_unknown = ndi.binary_dilation(b.occupancy == 205, N8)
        assert not (near_unknown & (b.occupancy == 254)).any(), b.name


def test_free_space_is_one_component_and_every_room_survives(noisy, clean):
    for b in _both(noisy, clean):
        _, n = ndi.label(b.occupancy == 254, structure=N8)
        assert n == 1, b.name
        # No room was cut off (the generator turns unreachable pockets into walls): every
        # ground-truth room keeps most of its cells free.
        gt, m = ndi.label(b.gt_segmentation == 255, structure=N8)
        free = np.bincount(gt[b.labels >= 0], minlength=m + 1)[1:]
        size = np.bincount(gt.ravel(), minlength=m + 1)[1:]
        assert m >= 3
        assert (free / size > 0.5).all(), (b.name, (free / size).min())


def _regions(labels):
    """8-connected regions of each non-doorway class, with ids unique across classes."""
    out = np.zeros(labels.shape, dtype=np.int64)
    top = 0
    for c in (ROOM, CORRIDOR):
        lab, n = ndi.label(labels == c, structure=N8)
        out[lab > 0] = lab[lab > 0] + top
        top += n
    return out


def test_every_doorway_joins_two_regions(noisy, clean):
    for b in _both(noisy, clean):
        regions = _regions(b.labels)
        doors, n = ndi.label(b.labels == DOORWAY, structure=N8)
        assert n >= 2
        for k in range(1, n + 1):
            ring = ndi.binary_dilation(doors == k, N8) & (doors != k)
            touched = set(np.unique(regions[ring])) - {0}
            classes = set(np.unique(b.labels[ring & (regions > 0)]))
            assert len(touched) >= 2 or classes == {ROOM, CORRIDOR}, (b.name, k, touched)


def _line_extents(mask):
    """(thickness, length) in cells of a thin blob: its extents across and along its main axis."""
    rr, cc = np.nonzero(mask)
    pts = np.stack([rr, cc], axis=1).astype(np.float64)
    pts -= pts.mean(axis=0)
    _, vec = np.linalg.eigh(pts.T @ pts)
    t_minor, t_major = pts @ vec[:, 0], pts @ vec[:, 1]
    return float(np.ptp(t_minor)) + 1.0, float(np.ptp(t_major)) + 1.0


def test_doors_are_07_to_15_m_and_squares(clean):
    n_doors = 0
    for b in clean:
        # The ground truth closes each opening with a line two cells thick: the free cells
        # that the ground truth blanks out.
        line, n = ndi.label((b.labels >= 0) & (b.gt_segmentation == 0))
        assert n >= 2, b.name
        for k, sl in enumerate(ndi.find_objects(line), start=1):
            h, w = sl[0].stop - sl[0].start, sl[1].stop - sl[1].start
            if b.name == "t_polyring":  # walls at any angle: length and thickness along the line
                across, along = _line_extents(line == k)
                assert across <= 3.5, (b.name, across)
                assert 0.7 - 2.5 * b.resolution <= along * b.resolution <= 1.5 + 2.5 * b.resolution, (b.name, along)
            else:
                assert min(h, w) == 2, (b.name, h, w)
                assert 0.7 - 1e-9 <= max(h, w) * b.resolution <= 1.5 + 1e-9, (b.name, max(h, w))
            n_doors += 1
        # Each doorway square is about as deep as the opening is wide.
        doors, m = ndi.label(b.labels == DOORWAY, structure=N8)
        ratios = []
        for sl in ndi.find_objects(doors):
            h, w = sl[0].stop - sl[0].start, sl[1].stop - sl[1].start
            ratios.append(max(h, w) / min(h, w))
        assert np.median(ratios) < 1.6, (b.name, ratios)
    assert n_doors >= 20


def test_gt_components_are_single_class(noisy, clean):
    for b in _both(noisy, clean):
        gt, m = ndi.label(b.gt_segmentation == 255, structure=N8)
        assert not (gt.astype(bool) & (b.occupancy == 205)).any(), b.name
        for k in range(1, m + 1):
            lab = b.labels[(gt == k) & (b.labels >= 0) & (b.labels != DOORWAY)]
            if lab.size == 0:
                continue
            counts = np.bincount(lab, minlength=2)
            assert counts.max() / lab.size >= 0.99, (b.name, k, counts)
        # Each room region lies in one ground-truth room, and no ground-truth room holds two.
        rooms, nr = ndi.label(b.labels == ROOM, structure=N8)
        owner = {}
        for r in range(1, nr + 1):
            g = gt[rooms == r]
            g = g[g > 0]
            if g.size < 1.0 / b.resolution**2:  # a pocket behind furniture or a jagged-edge sliver
                continue
            main = np.bincount(g).argmax()
            assert (g == main).mean() > 0.95, (b.name, r)
            assert main not in owner, (b.name, r, owner[main])
            owner[main] = r


def test_realistic_sizes():
    # Full-size buildings (the default settings): metric sizes like the real floor plans.
    for i, kind in enumerate(("spine", "ring")):
        b = generate_building(np.random.default_rng([0, i]), name="x", kind=kind, noise_prob=0.0,
                              furniture_prob=0.0, rotate_prob=0.0)
        assert 0.025 <= b.resolution <= 0.1 and max(b.labels.shape) <= 1000
        dt = ndi.distance_transform_edt(b.labels >= 0) * b.resolution
        half = np.percentile(dt[b.labels == CORRIDOR], 95)  # about half the corridor width
        assert 0.6 <= half <= 1.6, (kind, half)
        frac = [(b.labels == c).sum() / (b.labels >= 0).sum() for c in range(3)]
        assert frac[ROOM] > 0.4 and 0.05 < frac[CORRIDOR] < 0.5 and 0.01 < frac[DOORWAY] < 0.1, frac


def test_atrium_hall_is_one_big_room_and_corridor_halls_are_long():
    # Full-size buildings, axis-aligned and clean.
    plain = dict(noise_prob=0.0, furniture_prob=0.0, rotate_prob=0.0)
    for seed in range(4):
        b = generate_building(np.random.default_rng([seed, 99]), kind="atrium", **plain)
        gt, m = ndi.label(b.gt_segmentation == 255, structure=N8)
        room = np.bincount(gt[b.labels == ROOM], minlength=m + 1)
        assert room.max() * b.resolution**2 > 60.0, seed  # the hall, 8-16 m x 10-22 m
        # An 11-13 m wide hall runs along the columns, at least hall_aspect (3.5) times as long.
        h = generate_building(np.random.default_rng([seed, 98]), kind="hall", hall_width_m=(11.0, 13.0), **plain)
        corr = h.labels == CORRIDOR
        width = 2.0 * ndi.distance_transform_edt(h.labels >= 0)[corr].max() * h.resolution
        length = np.ptp(np.nonzero(corr)[1]) * h.resolution
        assert length >= 3.2 * width, (seed, length, width)


def test_corridor_strip_strip():
    from topomap.synth import _corridor_strip

    # A 40 m x 4 m corridor along the columns between two 6 m deep room blocks, 0.1 m cells.
    sid = np.zeros((170, 420), dtype=np.int32)
    sid[10:70, 10:410] = 2
    sid[70:100, 10:410] = 1
    sid[100:160, 10:410] = 3
    before = sid.copy()
    for seed in range(6):
        s = before.copy()
        assert _corridor_strip(np.random.default_rng(seed), s, [(70, 10, 100, 410)], 0.1, (10, 10, 160, 410),
                                  (6.0, 16.0), (30.0, 60.0))
        new = (s == 1) & (before != 1)
        assert new.sum() * 0.01 > 3.0 * 2.4  # at least 3 m long, at least 0.8 x 3 m wide
        assert not new[:10].any() and not new[160:].any() and not new[:, :10].any() and not new[:, 410:].any()
        # The strip runs at 30-60 degrees to the corridor: its cells' principal axis.
        r, c = np.nonzero(new)
        w, v = np.linalg.eigh(np.cov(np.stack([r, c])))
        ang = np.degrees(np.arctan2(abs(v[0, 1]), abs(v[1, 1])))
        assert 25.0 <= ang <= 65.0, (seed, ang)
        # Each room keeps a single piece; nothing else changed.
        for k in (2, 3):
            _, n = ndi.label(s == k)
            assert n <= 1
        assert set(np.unique(s[before != s])) <= {0, 1}
        assert ((before != s) <= ((before == 2) | (before == 3))).all()
    # Same seed, same strip; too short a corridor gives no strip.
    a, b = before.copy(), before.copy()
    _corridor_strip(np.random.default_rng(3), a, [(70, 10, 100, 410)], 0.1, (10, 10, 160, 410), (6.0, 16.0),
                       (30.0, 60.0))
    _corridor_strip(np.random.default_rng(3), b, [(70, 10, 100, 410)], 0.1, (10, 10, 160, 410), (6.0, 16.0),
                       (30.0, 60.0))
    np.testing.assert_array_equal(a, b)
    c = before.copy()
    assert not _corridor_strip(np.random.default_rng(0), c, [(70, 10, 100, 100)], 0.1, (10, 10, 160, 410),
                                  (6.0, 16.0), (30.0, 60.0))
    np.testing.assert_array_equal(c, before)


# --------------------------------------------------------------------------- files


def test_files_map_server_yaml_pgm_and_labels(tmp_path, clean):
    b = clean[0]
    paths = write_building(b, tmp_path, legend_colours=DEFAULT_COLOURS)
    assert [p.name for p in paths] == [f"{b.name}.pgm", f"{b.name}.yaml", f"{b.name}_labels.png",
                                       f"{b.name}_gt_segmentation.png"]
    meta = yaml.safe_load(paths[1].read_text())
    assert meta == {"image": f"{b.name}.pgm", "resolution": b.resolution, "origin": [0.0, 0.0, 0.0], "negate": 0,
                    "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary"}
    raw = paths[0].read_bytes()
    H, W = b.occupancy.shape
    header = b"P5\n%d %d\n255\n" % (W, H)
    assert raw.startswith(header) and len(raw) == len(header) + H * W
    np.testing.assert_array_equal(np.array(Image.open(paths[0])), b.occupancy)
    # map_server trinary reading of the PGM gives back free / occupied / unknown.
    p = (255.0 - b.occupancy) / 255.0
    np.testing.assert_array_equal(p < meta["free_thresh"], b.occupancy == 254)
    np.testing.assert_array_equal(p > meta["occupied_thresh"], b.occupancy == 0)
    img = Image.open(paths[2])
    assert img.mode == "RGB"
    rgb = np.array(img)
    colours = {tuple(c) for c in rgb.reshape(-1, 3)}
    assert colours <= set(DEFAULT_COLOURS.values())
    for i, c in enumerate(CLASSES):
        np.testing.assert_array_equal((rgb == DEFAULT_COLOURS[c]).all(axis=2), b.labels == i)
    gt = np.array(Image.open(paths[3]))
    assert Image.open(paths[3]).mode == "L"
    np.testing.assert_array_equal(gt, b.gt_segmentation)


def test_custom_legend_and_errors(tmp_path, clean):
    b = clean[1]
    legend = {"room": (1, 2, 3), "corridor": (4, 5, 6), "doorway": (7, 8, 9), "wall": (10, 11, 12)}
    rgb = np.array(Image.open(write_building(b, tmp_path, legend_colours=legend)[2]))
    assert {tuple(c) for c in rgb.reshape(-1, 3)} == set(legend.values())
    with pytest.raises(ConfigError, match="no colour for class doorway"):
        write_building(b, tmp_path, legend_colours={"room": (1, 1, 1), "corridor": (2, 2, 2)})
    with pytest.raises(ConfigError, match="unknown building type 'castle'"):
        generate_building(0, kind="castle")
    with pytest.raises(ConfigError, match="door_width_m"):
        generate_building(0, door_width_m=(1.2, 0.8))
    with pytest.raises(ConfigError, match="hall_aspect"):
        generate_building(0, hall_aspect=0.0)
    with pytest.raises(ConfigError, match="diagonal_angle_deg"):
        generate_building(0, diagonal_angle_deg=(30.0, 95.0))
    with pytest.raises(ConfigError, match="atrium_depth_m"):
        generate_building(0, atrium_depth_m=(16.0, 8.0))
    with pytest.raises(ConfigError, match="count"):
        synth_buildings(tmp_path, count=0)


def test_schools_and_big_halls():
    # Full-size, axis-aligned, clean: schools have classrooms of 50-90 m2 along a long corridor
    # 2.6-4.7 m wide (or a drawn office corridor); the hall buildings have one big room that the
    # gym leaves empty and the others furnish (chairs, tables, desks) even without furniture_prob.
    plain = dict(noise_prob=0.0, furniture_prob=0.0, rotate_prob=0.0)
    for seed in range(3):
        b = generate_building(np.random.default_rng([seed, 97]), kind="school", **plain)
        gt, m = ndi.label(b.gt_segmentation == 255, structure=N8)
        area = np.bincount(gt[b.labels == ROOM], minlength=m + 1)[1:] * b.resolution**2
        classrooms = area[(area > 40.0) & (area < 100.0)]
        assert len(classrooms) >= 4, (seed, np.sort(area))
        corr = b.labels == CORRIDOR
        assert np.ptp(np.nonzero(corr)[1]) * b.resolution >= 25.0 or np.ptp(np.nonzero(corr)[0]) * b.resolution >= 25.0
        for kind in ("gym", "auditorium", "canteen", "openplan"):
            h = generate_building(np.random.default_rng([seed, 96]), kind=kind, **plain)
            gt, m = ndi.label(h.gt_segmentation == 255, structure=N8)
            room = np.bincount(gt[h.labels == ROOM], minlength=m + 1)
            big = int(np.argmax(room))
            assert room[big] * h.resolution**2 >= 60.0, (kind, seed)
            # Furniture: plan cells of the big room that are not free.
            lost = ((gt == big) & (h.occupancy == 0)).sum() / (gt == big).sum()
            if kind == "gym":
                assert lost < 0.05, (kind, seed, lost)
            else:
                assert lost > 0.003, (kind, seed, lost)


def test_polyring_corridor_is_a_ring_at_an_angle_with_doors_on_it():
    # Full-size, clean: the corridor is one 8-connected ring around a core (filling its holes
    # adds the core), labelled corridor, with doors on both its sides (rooms outside, and
    # inside unless the core is a courtyard); its walls are not all axis-aligned.
    from topomap.synth import _polygon_vertices, _polyring_plan

    plain = dict(noise_prob=0.0, furniture_prob=0.0)
    angled = 0
    for seed in range(4):
        b = generate_building(np.random.default_rng([seed, 95]), kind="polyring", **plain)
        corr = b.labels == CORRIDOR
        lab, n = ndi.label(corr, structure=N8)
        assert n == 1, (seed, n)
        core = ndi.binary_fill_holes(corr | (b.labels == DOORWAY)) & ~corr & (b.labels != DOORWAY)
        assert core.sum() * b.resolution**2 >= 9.0, seed
        doors, m = ndi.label(b.labels == DOORWAY, structure=N8)
        near_corr = ndi.binary_dilation(corr, N8)
        on_ring = [k for k in range(1, m + 1) if (near_corr & (doors == k)).any()]
        assert len(on_ring) >= 4, (seed, len(on_ring))
        outside = ~ndi.binary_fill_holes(corr | (b.labels == DOORWAY))
        outer_rooms = ndi.binary_dilation(doors > 0, N8) & (b.labels == ROOM) & outside
        assert outer_rooms.any(), seed
        # Wall directions: the image gradient of the free mask has many non-axis directions.
        gy, gx = np.gradient((b.occupancy == 254).astype(np.float64))
        edge = np.hypot(gx, gy) > 0
        diag = edge & (np.abs(gx) > 0.1) & (np.abs(gy) > 0.1)
        angled += diag.sum() > 0.2 * edge.sum()
    assert angled >= 2
    # The plan: N sides, the corridor between the core's and the ring's polygons on every
    # side, and the building within max_extent_m.
    for seed in range(20):
        plan = _polyring_plan(np.random.default_rng(seed), dict(corridor_width_m=(1.5, 3.0),
                                                                 room_depth_m=(3.5, 8.0)), 30.0)
        w = plan["ring"] - plan["core"]
        assert (w >= 1.2 - 1e-9).all() and (w <= 3.0 * 1.35 + 1e-9).all()
        assert 2.0 * np.abs(_polygon_vertices(plan["u"], plan["outer"])).max() <= 30.0 + 1e-6
        assert plan["bare"].sum() <= len(plan["u"]) - 2


def _bare_corridor_m(b):
    """Length (m) of the corridor of a horizontal-or-vertical spine whose cross-sections have
    unknown (outside) within 1 m beyond both walls: no rooms on either side."""
    corr = b.labels == CORRIDOR
    unk = b.occupancy == 205
    reach = max(2, int(round(1.0 / b.resolution)))
    rr, cc = np.nonzero(corr)
    along_cols = np.ptp(cc) >= np.ptp(rr)
    hits = 0
    for x in np.unique(cc if along_cols else rr):
        seg = rr[cc == x] if along_cols else cc[rr == x]
        lo, hi = seg.min(), seg.max()
        line = unk[:, x] if along_cols else unk[x, :]
        hits += bool(line[max(lo - reach, 0):lo].any() and line[hi + 1:hi + 1 + reach].any())
    return hits * b.resolution


def test_passage_is_a_corridor_stretch_without_rooms():
    # A passage: a stretch of the corridor with outside beyond both walls, at least 3 m
    # longer than in the same building without it, and no doorway on that stretch.
    plain = dict(noise_prob=0.0, furniture_prob=0.0, rotate_prob=0.0, kind="spine")
    made = 0
    for seed in range(6):
        b = generate_building(np.random.default_rng([seed, 94]), passage_prob=1.0, **plain)
        a = generate_building(np.random.default_rng([seed, 94]), passage_prob=0.0, **plain)
        made += _bare_corridor_m(b) >= _bare_corridor_m(a) + 3.0
        assert (b.labels == ROOM).sum() < (a.labels == ROOM).sum(), seed
    assert made >= 4
    with pytest.raises(ConfigError, match="passage_length_m"):
        generate_building(0, passage_length_m=(12.0, 4.0))


def test_cli_passage_prob(tmp_path):
    # --passage-prob reaches the generator: with 1 every spine of the run has a passage (its
    # labels differ from the run without), other settings alike; out of [0, 1] is a usage error.
    from topomap.cli import main

    args = ["synth", "--count", "1", "--seed", "0", "--max-extent-m", "30", "--resolution", "0.1", "-q"]
    assert main([*args, "-o", str(tmp_path / "a")]) == 0
    assert main([*args, "-o", str(tmp_path / "b"), "--passage-prob", "1"]) == 0
    assert KINDS[0] == "spine"
    a = np.asarray(Image.open(tmp_path / "a" / "synth_000_labels.png"))
    b = np.asarray(Image.open(tmp_path / "b" / "synth_000_labels.png"))
    lib = generate_building(np.random.default_rng([0, 0]), kind="spine", max_extent_m=30.0, resolution_m=0.1,
                            passage_prob=1.0)
    assert a.shape != b.shape or (a != b).any()
    assert b.shape[:2] == lib.labels.shape
    assert main([*args, "-o", str(tmp_path / "c"), "--passage-prob", "2"]) == 2


def test_kinds_rotation_and_cli_kinds(tmp_path):
    # The default rotation is KINDS (no polyring); kinds= (CLI --kinds, "all" standing for
    # KINDS) rotates over the types given, in order; unknown names are a one-line error.
    from topomap.cli import main

    lines = []
    synth_buildings(tmp_path / "a", count=2, seed=len(KINDS) - 1, progress=lines.append,
                    kinds=KINDS + EXTRA_KINDS, **SMALL)
    assert [ln.split(":")[1].split(",")[0].strip() for ln in lines] == [KINDS[-1], "polyring"]
    with pytest.raises(ConfigError, match="unknown building type.*'castle'"):
        synth_buildings(tmp_path / "b", count=1, kinds=("spine", "castle"))
    args = ["synth", "--count", "1", "--seed", str(len(KINDS)), "--max-extent-m", "20", "--resolution", "0.1", "-q"]
    assert main([*args, "-o", str(tmp_path / "c"), "--kinds", "all,polyring"]) == 0
    lib = generate_building(np.random.default_rng([len(KINDS), 0]), kind="polyring", max_extent_m=20.0,
                            resolution_m=0.1)
    got = np.asarray(Image.open(tmp_path / "c" / "synth_000.pgm"))
    np.testing.assert_array_equal(got, lib.occupancy)
    assert main([*args, "-o", str(tmp_path / "d"), "--kinds", "castle"]) == 1


def test_example_maps_regenerate_from_the_makefile_recipe(tmp_path):
    # maps/ is what `make maps` writes: its recipe's synth arguments, run again, give the
    # committed files byte for byte (a generator change that alters them must regenerate them).
    import shlex
    from pathlib import Path

    from topomap.cli import main

    root = Path(__file__).resolve().parent.parent
    (recipe,) = [line for line in (root / "Makefile").read_text().splitlines()
                 if "topomap synth -o maps " in line]
    args = shlex.split(recipe.split("topomap synth -o maps ", 1)[1])
    assert main(["synth", "-o", str(tmp_path), "-q", *args]) == 0
    committed = sorted(p.name for p in (root / "maps").iterdir())
    assert committed == sorted(p.name for p in tmp_path.iterdir())
    for name in committed:
        assert (root / "maps" / name).read_bytes() == (tmp_path / name).read_bytes(), name


def test_a_draw_without_some_class_is_drawn_again():
    # Building 50 of seed 2028 with polyrings and passages: its first draw (an atrium of
    # 13.8 x 3.6 m) left every room without a door, a plan of corridor only, which
    # `topomap train` refuses ("no cells of class room, doorway").
    from topomap.synth import CLASSES, _whole_building, generate_building

    kw = dict(kind="atrium", passage_prob=0.35)
    first = generate_building(np.random.default_rng([2028, 50]), name="synth_050", **kw)
    assert not np.isin(np.arange(len(CLASSES)), first.labels).all()
    b = _whole_building(2028, 50, "synth_050", kw)
    assert np.isin(np.arange(len(CLASSES)), b.labels).all()
    again = generate_building(np.random.default_rng([2028, 50, 1]), name="synth_050", **kw)
    assert np.array_equal(b.labels, again.labels)  # the next stream, [seed, i, 1]
    # A whole first draw is kept as it is.
    ok = _whole_building(2026, 3, "synth_003", dict(kind="lab"))
    assert np.array_equal(ok.labels, generate_building(np.random.default_rng([2026, 3]), name="synth_003",
                                                       kind="lab").labels)
    with pytest.raises(ConfigError, match="synth_050: none of 1 draws of the atrium building held every class"):
        _whole_building(2028, 50, "synth_050", kw, attempts=1)
