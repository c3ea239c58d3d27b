"""Region-level place classes (issue 19): features, training, the model file, the pipeline step."""

from __future__ import annotations

import json

import numpy as np
import pytest

from topomap.errors import ModelError
from topomap.region_classes import (
    BUILDING_FEATURES,
    FEATURE_NAMES,
    _cell_sums,
    _chamfer,
    _region_distance,
    apply_region_classes,
    fit_region_classifier,
    mean_boost,
    region_features,
    region_targets,
    relabel_regions,
)
from topomap.regions import find_regions

from .naive_region_classes import naive_cell_sums

ROOM, CORRIDOR, DOOR = 0, 1, 2
CLASSES = ("room", "corridor", "doorway")
S2 = np.sqrt(2.0)


def _metric(dr, dc):
    """The 1 / √2 chamfer metric."""
    a, b = np.maximum(np.abs(dr), np.abs(dc)), np.minimum(np.abs(dr), np.abs(dc))
    return a + (S2 - 1.0) * b


def _naive_distance(ids):
    """Distance of each cell with id > 0 to the nearest cell of another id (0 included) or the
    ring just outside the map, brute force over all such cells."""
    H, W = ids.shape
    pad = np.zeros((H + 2, W + 2), dtype=ids.dtype)
    pad[1:-1, 1:-1] = ids
    rr, cc = np.mgrid[0:H + 2, 0:W + 2]
    out = np.zeros((H, W))
    for r in range(H):
        for c in range(W):
            i = ids[r, c]
            if i == 0:
                continue
            other = pad != i
            out[r, c] = _metric(rr[other] - (r + 1), cc[other] - (c + 1)).min()
    return out


@pytest.mark.parametrize("seed", range(8))
def test_distances_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    H, W = rng.integers(1, 14, size=2)
    mask = rng.random((H, W)) < 0.8
    ids = np.where(mask, rng.integers(1, 4, size=(H, W)), 0).astype(np.int32)
    # Regions as blobs: smooth the ids a little so that regions are bigger than one cell.
    if H > 2 and W > 2:
        ids[1:, :] = np.where(rng.random((H - 1, W)) < 0.6, ids[:-1, :], ids[1:, :])
        ids[~mask] = 0
    np.testing.assert_allclose(_chamfer(ids > 0), _naive_distance((ids > 0).astype(np.int32)), atol=1e-9)
    np.testing.assert_allclose(_region_distance(ids), _naive_distance(ids), atol=1e-9)


def _plan():
    """A corridor 2 x 30 cells (1 m wide, 15 m long at 0.5 m) with two rooms of 10 x 10 and
    6 x 6 cells below it, each behind a doorway of 2 x 2 cells; walls between."""
    lab = np.full((16, 32), -1, dtype=np.int16)
    lab[1:3, 1:31] = CORRIDOR
    lab[3:5, 5:7] = DOOR
    lab[5:15, 1:11] = ROOM
    lab[3:5, 20:22] = DOOR
    lab[5:11, 18:24] = ROOM
    return lab


@pytest.mark.parametrize("seed", range(6))
def test_cell_sums_equal_numpy_bincounts_exactly(seed):
    rng = np.random.default_rng(seed)
    H, W = rng.integers(1, 30, size=2)
    n = int(rng.integers(1, 8))
    ids = rng.integers(0, n + 1, size=(H, W)).astype(np.int32)
    if seed == 0:
        ids[:] = 0  # no region has a cell
    if seed == 1:
        ids[:] = 1  # one region, every cell
    z = rng.choice([0.0, 0.25, 0.5, 1.0], size=(H, W, 3)).astype(np.float32)  # ties and zero sums
    if seed >= 3:
        z = rng.random((H, W, 3)).astype(np.float32 if seed < 5 else np.float64)
    dfree, dreg = rng.random((H, W)) * 5, rng.random((H, W)) * 3
    cnt = np.maximum(np.bincount(ids.ravel(), minlength=n + 1)[1:].astype(np.float64), 1.0)
    got = [np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 4)), np.zeros((n, 5)), np.full(n, -1, np.int64)]
    _cell_sums(ids, z, dfree, dreg, cnt, *got)
    for mine, ref in zip(got, naive_cell_sums(ids, z, dfree, dreg, n)):
        assert mine.tobytes() == ref.tobytes()  # the same sums in the same order: bit for bit


def test_region_features_of_a_known_plan():
    lab = _plan()
    reg = find_regions(lab)
    z = np.zeros(lab.shape + (3,), dtype=np.float32)
    z[lab >= 0] = (0.2, 0.7, 0.1)
    X = region_features(reg, z, classes=CLASSES, resolution=0.5)
    assert X.shape == (reg.n, len(FEATURE_NAMES)) and X.dtype == np.float32
    # The free cells' distances computed beforehand (as a build does, beside classification).
    from topomap.region_classes import free_distance

    given = region_features(reg, z, classes=CLASSES, resolution=0.5, free_dist=free_distance(lab >= 0))
    assert given.tobytes() == X.tobytes()
    with pytest.raises(ValueError, match="free_dist"):
        region_features(reg, z, classes=CLASSES, resolution=0.5, free_dist=np.zeros((2, 2)))
    f = {name: X[:, i] for i, name in enumerate(FEATURE_NAMES)}
    corridor = int(reg.ids[1, 1]) - 1
    big = int(reg.ids[10, 5]) - 1
    small = int(reg.ids[8, 20]) - 1
    np.testing.assert_allclose(np.exp(f["log_area_m2"][[corridor, big, small]]), [15.0, 25.0, 9.0], rtol=1e-5)
    assert f["label"][corridor] == CORRIDOR and f["label"][big] == ROOM
    np.testing.assert_allclose(f["vote_corridor"][big], 0.7, rtol=1e-6)
    np.testing.assert_allclose(f["raw_share_corridor"][big], 1.0)
    # The corridor: two doors, 2 cells wide (1 m: no cell is more than 1 cell from another
    # region or a wall; to a wall, the cells above a door opening are √2 cells), long and thin.
    assert f["n_doors"][corridor] == 2 and f["n_doors"][big] == 1
    np.testing.assert_allclose(f["width_region_max_m"][corridor], 1.0)
    np.testing.assert_allclose(f["width_free_max_m"][corridor], S2, rtol=1e-6)
    np.testing.assert_allclose(f["width_free_max_m"][big], 2 * 5 * 0.5)
    assert f["elongation"][corridor] > 10 and f["elongation"][big] < 1.01
    np.testing.assert_allclose(f["major_axis_m"][big], f["minor_axis_m"][big])
    # Beyond the big room's door: only the corridor; beyond the corridor's: both rooms.
    assert f["n_beyond_doors"][big] == 1 and f["beyond_share_corridor"][big] == 1
    assert f["n_beyond_doors"][corridor] == 2 and f["beyond_share_room"][corridor] == 1
    np.testing.assert_allclose(np.exp(f["log_beyond_max_area"][corridor]), 25.0 + 0.25, rtol=1e-5)
    # Each region is its own space (the doors split them); a room's border is all doorway.
    np.testing.assert_allclose(f["space_share"][[corridor, big, small]], 1.0)
    np.testing.assert_allclose(f["border_share_doorway"][big], 1.0)


def test_region_targets_take_the_majority_non_doorway_truth():
    lab = _plan()
    reg = find_regions(lab)
    truth = lab.copy()
    truth[5:9, 1:11] = CORRIDOR  # 40 of the big room's 100 cells are corridor in truth
    truth[5:11, 18:24] = DOOR  # the small room is all doorway in truth: no target
    truth[5:15, 1:11][0, 0] = -1
    y = region_targets(reg, truth, classes=CLASSES)
    assert y[int(reg.ids[10, 5]) - 1] == ROOM
    assert y[int(reg.ids[8, 20]) - 1] == -1
    assert y[int(reg.ids[1, 1]) - 1] == CORRIDOR
    truth[5:11, 1:11] = CORRIDOR  # now 60 of 100
    assert region_targets(reg, truth, classes=CLASSES)[int(reg.ids[10, 5]) - 1] == CORRIDOR


def test_fit_and_apply_turn_a_big_corridor_region_into_a_room():
    rng = np.random.default_rng(0)
    # Separable by area: big regions are rooms whatever their votes say.
    n = 200
    X = rng.normal(size=(n, len(FEATURE_NAMES))).astype(np.float32)
    y = np.where(X[:, 0] > 0.3, ROOM, CORRIDOR)
    w = rng.integers(1, 100, size=n).astype(np.float64)
    clf = fit_region_classifier(X, y, w, classes=CLASSES, n_rounds=10)
    assert np.array_equal(clf.predict(X), y)
    assert clf.report["training_rate_cells"] == 1.0
    # On a plan: every non-door region becomes what the classifier says, doors stay.
    lab = _plan()
    reg = find_regions(lab)
    z = np.zeros(lab.shape + (3,), dtype=np.float32)
    z[lab >= 0] = (0.5, 0.4, 0.1)
    feats = region_features(reg, z, classes=CLASSES, resolution=0.5)
    pred = clf.predict(feats)
    out = apply_region_classes(reg, lab, z, clf, resolution=0.5)
    assert out.dtype == np.int16 and np.array_equal(out < 0, lab < 0)
    assert np.array_equal(out[lab == DOOR], lab[lab == DOOR])
    for i in range(reg.n):
        if reg.label[i] != DOOR:
            assert np.all(out[reg.ids == i + 1] == pred[i])
    assert lab[1, 1] == CORRIDOR  # the input is not modified


def test_fit_needs_two_classes():
    X = np.zeros((5, len(FEATURE_NAMES)), dtype=np.float32)
    with pytest.raises(ModelError, match="only one class"):
        fit_region_classifier(X, np.zeros(5, dtype=np.int64), np.ones(5), classes=CLASSES, n_rounds=5)


@pytest.fixture(scope="module")
def trained(building_dir, tiny_model_path):
    """The tiny model (conftest) with region classes learnt on the same two buildings."""
    import dataclasses

    from topomap.config import load_config
    from topomap.legend import load_legend
    from topomap.model import load_model
    from topomap.training import read_labelled_map, train_region_classes

    model = load_model(tiny_model_path)
    legend = load_legend(None)
    maps = [read_labelled_map(p, legend) for p in sorted(building_dir.glob("*_labels.png"))]
    clf = train_region_classes(maps, model, load_config(None, ["region_classes.n_rounds=20"]))
    return dataclasses.replace(model, region_classifier=clf)


def test_training_records_region_classes_and_they_round_trip(trained, tmp_path):
    from topomap.model import load_model

    clf = trained.region_classifier
    assert clf is not None and clf.targets == ("room", "corridor")
    assert clf.report["regions"] > 0 and 0 <= clf.report["training_rate_cells"] <= 1
    doc = json.loads(trained.to_bytes())
    assert doc["region_classes"]["features"] == list(FEATURE_NAMES)
    path = tmp_path / "m.json"
    path.write_bytes(trained.to_bytes())
    again = load_model(path)
    X = np.random.default_rng(1).normal(size=(50, len(FEATURE_NAMES))).astype(np.float32)
    assert np.array_equal(again.region_classifier.predict(X), clf.predict(X))
    # A model without region classes still loads (schema 1 as before): no region step.
    del doc["region_classes"]
    path.write_text(json.dumps(doc))
    assert load_model(path).region_classifier is None


@pytest.mark.parametrize("edit, match", [
    (lambda r: r.update(features=r["features"][:-1]), "features differ"),
    (lambda r: r.update(targets=["room"]), "targets"),
    (lambda r: r.update(classes=["a", "b", "c"]), "differ from the model"),
    (lambda r: r.update(boosts=[]), "one classifier per target"),
    (lambda r: r["boosts"][0].update(feature=[999] * len(r["boosts"][0]["feature"])), "feature index"),
    (lambda r: r.pop("boosts"), "malformed"),
])
def test_bad_region_classes_are_refused(trained, tmp_path, edit, match):
    from topomap.model import load_model

    doc = json.loads(trained.to_bytes())
    if not doc["region_classes"]["boosts"][0]["feature"] and "feature index" in match:
        pytest.skip("the tiny model's region classifier has no stump")
    edit(doc["region_classes"])
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ModelError, match=f"{path}.*{match}"):
        load_model(path)


def test_build_applies_region_classes_and_a_setting_turns_them_off(trained, building_dir, monkeypatch):
    from topomap.config import load_config
    from topomap.grid import load_map
    from topomap.pipeline import build

    grid = load_map(building_dir / "synth_000.yaml")
    on = build(grid, trained, load_config())
    off = build(grid, trained, load_config(None, ["region_classes.enabled=false"]))
    # The regions cover exactly the places: their distances to the walls are the free cells'
    # (which a warm build computes beside the classification, a cold one after the regions).
    assert np.array_equal(on.regions.ids > 0, on.places.mask)
    import topomap._jit

    for cold in (False, True):
        monkeypatch.setattr(topomap._jit, "compiled_any", lambda cold=cold: cold)
        again = build(grid, trained, load_config())
        assert np.array_equal(again.labels, on.labels) and np.array_equal(again.segments, on.segments)
    assert np.array_equal(off.labels, off.corrected_labels)
    assert np.array_equal(on.corrected_labels, off.labels)
    # With the step on, each non-doorway region of the corrected labels carries one class.
    reg = find_regions(off.labels)
    expect = apply_region_classes(reg, off.labels, on.z, trained.region_classifier, resolution=grid.resolution)
    assert np.array_equal(on.labels, expect)
    assert on.graph.graph["model"]["region_classes"] is True
    assert off.graph.graph["model"]["region_classes"] is False
    # The regions stay those segmentation found (region_classes.merge: false), each with its
    # new class, and the graph has one node per region.
    assert np.array_equal(on.regions.ids, reg.ids)
    for i in range(reg.n):
        assert np.all(on.labels[reg.ids == i + 1] == on.regions.label[i])
    assert on.graph.number_of_nodes() == reg.n
    # merge: true: regions of one class that now touch become one.
    merged = build(grid, trained, load_config(None, ["region_classes.merge=true"]))
    final = find_regions(on.labels)
    assert np.array_equal(merged.labels, on.labels)
    assert np.array_equal(merged.regions.ids, final.ids)
    assert merged.graph.number_of_nodes() == final.n


def test_relabel_keeps_regions_and_find_regions_merges_them():
    # Two rooms either side of a corridor strip; the step calls the corridor a room.
    lab = np.full((5, 9), ROOM, dtype=np.int16)
    lab[:, 4] = CORRIDOR
    reg = find_regions(lab)
    assert reg.n == 3
    new = np.full_like(lab, ROOM)
    kept = relabel_regions(reg, new)
    assert kept.n == 3 and np.array_equal(kept.ids, reg.ids)
    assert list(kept.label) == [ROOM, ROOM, ROOM]
    assert np.array_equal(kept.pairs, reg.pairs) and np.array_equal(kept.border, reg.border)
    assert list(reg.label) == [ROOM, CORRIDOR, ROOM]  # the input is not modified
    assert find_regions(new).n == 1


def test_region_folds_draw_maps_or_split_them_in_halves():
    from topomap.config import load_config
    from topomap.training import region_folds

    some = region_folds(10, load_config(None, ["region_classes.max_maps=4"]))
    assert len(some) == 1 and len(some[0]) == 4 and len(set(some[0].tolist())) == 4
    assert np.array_equal(some[0], np.sort(some[0])) and some[0].max() < 10
    halves = region_folds(9, load_config())
    assert [len(f) for f in halves] == [4, 5]
    assert sorted(np.concatenate(halves).tolist()) == list(range(9))
    own = region_folds(9, load_config(None, ["region_classes.cross_fit=false"]))
    assert [f.tolist() for f in own] == [list(range(9))]


def test_cross_fitted_votes_come_from_a_list_that_never_saw_the_map(building_dir, tiny_model_path, trained):
    """Each fold's regions are built with the decision list ``held_out`` gives for that fold;
    the region samples are those of region_samples with that list, not with the model's own."""
    import dataclasses

    from topomap.config import load_config
    from topomap.legend import load_legend
    from topomap.model import load_model
    from topomap.training import read_labelled_map, region_samples, train_region_classes

    model = load_model(tiny_model_path)
    legend = load_legend(None)
    maps = [read_labelled_map(p, legend) for p in sorted(building_dir.glob("*_labels.png"))]
    assert len(maps) == 2
    # Stand-in for "a list boosted without map i": the model's list with its first element
    # made to fire everywhere, so its votes clearly differ from the model's own.
    biased = dataclasses.replace(model.decision_list, offsets=(50.0,) + (0.0,) * (len(model.decision_list.boosts) - 1))
    calls = []

    def held_out(without):
        calls.append(list(without))
        return biased

    config = load_config(None, ["region_classes.n_rounds=5"])
    clf = train_region_classes(maps, model, config, held_out=held_out)
    assert sorted(calls) == [[0], [1]]
    assert clf.report["votes"] == "held_out"
    assert sorted(len(f) for f in clf.report["vote_folds"]) == [1, 1]
    voter = dataclasses.replace(model, decision_list=biased)
    assert clf.report["rate_before_cells_mean"] == pytest.approx(
        np.mean([region_samples(m, voter, config)[3] for m in maps]))
    # The model's own votes (the fixture, without held_out) gave other regions' rates.
    assert trained.region_classifier.report["votes"] == "model"
    assert trained.region_classifier.report["rate_before_cells_mean"] != clf.report["rate_before_cells_mean"]


def test_keep_margin_keeps_the_votes_unless_the_shape_is_sure():
    rng = np.random.default_rng(3)
    n = 200
    X = rng.normal(size=(n, len(FEATURE_NAMES))).astype(np.float32)
    y = np.where(X[:, 0] > 0.0, ROOM, CORRIDOR)
    w = np.ones(n)
    free = fit_region_classifier(X, y, w, classes=CLASSES, n_rounds=10)
    sure = fit_region_classifier(X, y, w, classes=CLASSES, n_rounds=10, keep_margin=1e6)
    assert sure.keep_margin == 1e6 and sure.report["keep_margin"] == 1e6
    current = np.where(y == ROOM, CORRIDOR, ROOM)  # every region's votes are wrong
    assert np.array_equal(free.predict(X, current=current), y)
    assert np.array_equal(sure.predict(X, current=current), current)
    # Without current labels, the margin has nothing to keep.
    assert np.array_equal(sure.predict(X), y)
    # The margin: a region changes exactly when the best score beats its label's by more.
    s = free.scores(X)
    gap = s.max(axis=1) - s[np.arange(n), current]
    m = float(np.median(gap))
    mid = fit_region_classifier(X, y, w, classes=CLASSES, n_rounds=10, keep_margin=m)
    assert np.array_equal(mid.predict(X, current=current), np.where(gap > m, y, current))


def test_balanced_weighting_gives_each_class_the_same_weight():
    # One feature value holds 100 room cells and 1 corridor region of one cell; per cell it is a
    # room, with the classes balanced the lone corridor weighs as much as half the rooms.
    X = np.zeros((3, len(FEATURE_NAMES)), dtype=np.float32)
    X[:, 0] = (0.0, 1.0, 1.0)
    y = np.array([ROOM, ROOM, CORRIDOR])
    w = np.array([100.0, 100.0, 1.0])
    cells = fit_region_classifier(X, y, w, classes=CLASSES, n_rounds=5)
    balanced = fit_region_classifier(X, y, w, classes=CLASSES, n_rounds=5, weighting="balanced")
    assert cells.predict(X[1:2])[0] == ROOM
    assert balanced.predict(X[1:2])[0] == CORRIDOR
    assert balanced.report["weighting"] == "balanced"
    with pytest.raises(ValueError, match="weighting"):
        fit_region_classifier(X, y, w, classes=CLASSES, n_rounds=5, weighting="nope")


def test_keep_margin_round_trips_and_a_bad_one_is_refused(trained, tmp_path):
    import dataclasses

    from topomap.model import load_model

    model = dataclasses.replace(trained, region_classifier=dataclasses.replace(trained.region_classifier,
                                                                               keep_margin=2.5))
    path = tmp_path / "m.json"
    path.write_bytes(model.to_bytes())
    assert load_model(path).region_classifier.keep_margin == 2.5
    doc = json.loads(model.to_bytes())
    doc["region_classes"]["keep_margin"] = -1
    path.write_text(json.dumps(doc))
    with pytest.raises(ModelError, match=f"{path}.*keep_margin"):
        load_model(path)


def _random_boost(rng, n, n_features):
    from topomap.boosting import BinaryBoost

    kind = rng.integers(0, 2, n)
    t1 = rng.normal(size=n)
    t2 = np.where(kind == 1, t1 + rng.random(n), np.inf)
    return BinaryBoost(rng.integers(0, n_features, n), kind, rng.choice([-1, 1], n), t1, t2, rng.normal(size=n))


def test_mean_boost_scores_the_mean_of_its_members():
    rng = np.random.default_rng(5)
    members = [_random_boost(rng, int(rng.integers(0, 12)), 6) for _ in range(7)]
    X = rng.normal(size=(300, 6)).astype(np.float32)
    want = np.mean([b.score(X) for b in members], axis=0)
    got = mean_boost(members).score(X)
    assert np.allclose(got, want, rtol=1e-12, atol=1e-12)
    assert mean_boost(members).n_weak == sum(b.n_weak for b in members)
    assert np.array_equal(mean_boost(members[:1]).score(X), members[0].score(X))
    with pytest.raises(ValueError, match="at least one"):
        mean_boost([])


def _bag_samples(seed=7, n_maps=12, per_map=15):
    """Regions of ``n_maps`` buildings: rooms are big (feature 0), except in building 0, whose
    corridors are all big and whose rooms small (a building that contradicts the others)."""
    rng = np.random.default_rng(seed)
    n = n_maps * per_map
    X = rng.normal(size=(n, len(FEATURE_NAMES))).astype(np.float32)
    groups = np.repeat(np.arange(n_maps), per_map)
    y = np.where(X[:, 0] > 0.0, ROOM, CORRIDOR)
    y[groups == 0] = np.where(X[groups == 0, 0] > 0.0, CORRIDOR, ROOM)
    w = rng.integers(1, 50, size=n).astype(np.float64)
    return X, y, w, groups


def test_bagging_is_the_mean_of_boosts_on_resampled_buildings():
    from topomap.boosting import fit_adaboost

    X, y, w, groups = _bag_samples()
    bag = fit_region_classifier(X, y, w, classes=CLASSES, n_rounds=6, groups=groups, n_bags=5, seed=3)
    assert bag.report["n_bags"] == 5 and len(bag.boosts) == 1
    # The same draws by hand: the buildings resampled with replacement, a building drawn k
    # times weighs k times, and the ensemble's score is the members' mean.
    rng = np.random.default_rng(3)
    uniq, where = np.unique(groups, return_inverse=True)
    members = []
    while len(members) < 5:
        times = np.bincount(rng.integers(0, len(uniq), len(uniq)), minlength=len(uniq))[where]
        on = times > 0
        if len(np.unique(y[on])) < 2:
            continue
        members.append(fit_adaboost(X[on], np.where(y[on] == ROOM, 1, -1), n_rounds=6,
                                    sample_weight=w[on] * times[on]))
    want = np.mean([b.score(X) for b in members], axis=0)
    assert np.allclose(bag.scores(X)[:, 0], want, rtol=1e-12, atol=1e-12)
    # Deterministic in the seed, different with another one.
    again = fit_region_classifier(X, y, w, classes=CLASSES, n_rounds=6, groups=groups, n_bags=5, seed=3)
    other = fit_region_classifier(X, y, w, classes=CLASSES, n_rounds=6, groups=groups, n_bags=5, seed=4)
    assert np.array_equal(again.scores(X), bag.scores(X))
    assert not np.array_equal(other.scores(X), bag.scores(X))
    with pytest.raises(ValueError, match="groups"):
        fit_region_classifier(X, y, w, classes=CLASSES, n_rounds=6, n_bags=5)
    with pytest.raises(ValueError, match="n_bags"):
        fit_region_classifier(X, y, w, classes=CLASSES, n_rounds=6, groups=groups, n_bags=-1)


def test_region_features_leave_out_the_building_wide_ones():
    X, y, w, groups = _bag_samples()
    cols = [FEATURE_NAMES.index(f) for f in BUILDING_FEATURES]
    # Make a building-wide feature the perfect separator: all would use it, region must not.
    X[:, cols[0]] = np.where(y == ROOM, 1.0, -1.0)
    X[:, 0] = 0.0
    full = fit_region_classifier(X, y, w, classes=CLASSES, n_rounds=5)
    region = fit_region_classifier(X, y, w, classes=CLASSES, n_rounds=5, features="region",
                                   groups=groups, n_bags=3)
    assert cols[0] in full.boosts[0].feature.tolist()
    assert not set(region.boosts[0].feature.tolist()) & set(cols)
    assert region.report["features"] == "region"
    # The stumps name columns of the full feature matrix: scoring X with the building-wide
    # columns scrambled changes nothing.
    Y = X.copy()
    Y[:, cols] = np.random.default_rng(0).normal(size=(len(X), len(cols)))
    assert np.array_equal(region.scores(Y), region.scores(X))
    with pytest.raises(ValueError, match="features"):
        fit_region_classifier(X, y, w, classes=CLASSES, n_rounds=5, features="nope")


def test_a_bagged_step_round_trips_and_older_models_still_load(trained, tmp_path):
    import dataclasses

    from topomap.model import load_model

    X, y, w, groups = _bag_samples()
    bag = fit_region_classifier(X, y, w, classes=CLASSES, n_rounds=6, groups=groups, n_bags=4,
                                features="region")
    model = dataclasses.replace(trained, region_classifier=bag)
    path = tmp_path / "m.json"
    path.write_bytes(model.to_bytes())
    again = load_model(path).region_classifier
    Z = np.random.default_rng(2).normal(size=(80, len(FEATURE_NAMES))).astype(np.float32)
    assert np.array_equal(again.scores(Z), bag.scores(Z))
    assert again.report["n_bags"] == 4
    # A model written before bagging (no n_bags / features in its report) loads unchanged.
    doc = json.loads(trained.to_bytes())
    for k in ("n_bags", "features"):
        doc["region_classes"]["report"].pop(k, None)
    path.write_text(json.dumps(doc))
    old = load_model(path).region_classifier
    assert np.array_equal(old.scores(Z), trained.region_classifier.scores(Z))


def test_bagging_settings_are_checked():
    from topomap.config import load_config
    from topomap.errors import ConfigError

    c = load_config(None, ["region_classes.n_bags=7", "region_classes.features=region"])
    assert c.region_classes.n_bags == 7 and c.region_classes.features == "region"
    with pytest.raises(ConfigError, match="n_bags"):
        load_config(None, ["region_classes.n_bags=-1"])
    with pytest.raises(ConfigError, match="features"):
        load_config(None, ["region_classes.features=some"])


def test_training_bags_by_building(building_dir, tiny_model_path):
    # train_region_classes hands fit_region_classifier each region's building: with two
    # buildings, each resample holds one or both of them, and the setting reaches the report.
    from topomap.config import load_config
    from topomap.legend import load_legend
    from topomap.model import load_model
    from topomap.training import read_labelled_map, train_region_classes

    model = load_model(tiny_model_path)
    maps = [read_labelled_map(p, load_legend(None)) for p in sorted(building_dir.glob("*_labels.png"))]
    config = load_config(None, ["region_classes.n_rounds=5", "region_classes.n_bags=3"])
    try:
        clf = train_region_classes(maps, model, config)
    except ModelError as exc:  # the tiny buildings may give one class only: nothing to bag
        pytest.skip(str(exc))
    assert clf.report["n_bags"] == 3 and clf.report["features"] == "all"
    assert 0 < clf.boosts[0].n_weak <= 3 * 5
