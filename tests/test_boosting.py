"""Tests for topomap.boosting against the brute-force references in tests/naive_boosting.py."""

import copy
import json
import math

import numpy as np
import pytest

from tests.naive_boosting import (
    naive_best_interval,
    naive_best_threshold,
    naive_cut_points,
    naive_histogram,
    naive_r,
    naive_score,
    naive_stump,
)
from topomap.boosting import (
    BinaryBoost,
    DecisionList,
    _stratified_validation,
    best_weak_classifiers,
    confidences,
    fit_adaboost,
    fit_decision_list,
    histogram_from_scores,
)
from topomap.errors import ConfigError, LabelError, ModelError


def _random_problem(rng, n, n_feat):
    """Weighted data with many ties: integer columns alternate with continuous ones."""
    x = np.empty((n, n_feat), dtype=np.float32)
    for j in range(n_feat):
        if j % 2 == 0:
            x[:, j] = rng.integers(0, rng.integers(1, 7), n)
        else:
            x[:, j] = rng.normal(size=n)
    y = rng.choice([-1, 1], n)
    d = rng.random(n)
    d /= d.sum()
    return x, y, d


@pytest.mark.parametrize("seed", range(12))
def test_stumps_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    x, y, d = _random_problem(rng, int(rng.integers(2, 40)), 4)
    res = best_weak_classifiers(x, y, d)
    for j in range(x.shape[1]):
        f = x[:, j]
        cuts = naive_cut_points(f)
        r_thr, _, _ = naive_best_threshold(f, y, d)
        r_int, _, _, _ = naive_best_interval(f, y, d)
        assert res["r"][j, 0] == pytest.approx(r_thr, abs=1e-12)
        assert res["r"][j, 1] == pytest.approx(r_int, abs=1e-12)
        # the returned parameters achieve the claimed r, and cuts sit between distinct values
        p, t1 = int(res["polarity"][j, 0]), res["theta1"][j, 0]
        assert naive_r(f, y, d, 0, p, t1, math.inf) == pytest.approx(r_thr, abs=1e-12)
        assert t1 in cuts
        p, t1, t2 = int(res["polarity"][j, 1]), res["theta1"][j, 1], res["theta2"][j, 1]
        assert naive_r(f, y, d, 1, p, t1, t2) == pytest.approx(r_int, abs=1e-12)
        assert t1 in cuts and t2 in cuts and t1 < t2
        assert not np.any(f.astype(np.float64) == t1) and not np.any(f.astype(np.float64) == t2)


def test_stump_kinds_can_be_disabled():
    rng = np.random.default_rng(3)
    x, y, d = _random_problem(rng, 30, 3)
    thr_only = best_weak_classifiers(x, y, d, weak=("threshold",))
    int_only = best_weak_classifiers(x, y, d, weak=("interval",))
    assert np.all(np.isneginf(thr_only["r"][:, 1])) and np.all(np.isfinite(thr_only["r"][:, 0]))
    assert np.all(np.isneginf(int_only["r"][:, 0])) and np.all(np.isfinite(int_only["r"][:, 1]))
    # an interval may be unbounded, so it is never worse than a threshold
    assert np.all(int_only["r"][:, 1] >= thr_only["r"][:, 0] - 1e-12)


def test_interval_separates_in_one_round():
    x = np.array([[0], [1], [1], [2], [3], [3], [4], [5], [6], [6]], dtype=np.float32)
    y = np.where((x[:, 0] >= 2) & (x[:, 0] <= 4), 1, -1)
    boost = fit_adaboost(x, y, n_rounds=20)
    assert boost.n_weak == 1  # perfectly separated: keep that stump and stop
    assert boost.kind[0] == 1 and boost.polarity[0] == 1
    assert (boost.theta1[0], boost.theta2[0]) == (1.5, 4.5)
    assert np.array_equal(np.sign(boost.score(x)), y)
    thr = fit_adaboost(x, y, n_rounds=50, weak=("threshold",))
    assert np.all(thr.kind == 0) and thr.n_weak > 1


def test_adaboost_reaches_zero_training_error_on_separable_data():
    rng = np.random.default_rng(1)
    x = rng.uniform(-1, 1, size=(300, 3)).astype(np.float32)
    keep = (np.abs(x[:, 0]) > 0.1) & (np.abs(x[:, 1]) > 0.1)
    x = x[keep]
    y = np.where((x[:, 0] > 0) & (x[:, 1] > 0), 1, -1)  # a quadrant: needs several stumps
    boost = fit_adaboost(x, y, n_rounds=100, weak=("threshold",))
    assert np.all(np.where(boost.score(x) > 0, 1, -1) == y)
    assert np.allclose(boost.score(x), naive_score(x, boost), rtol=0, atol=1e-12)


def test_weights_follow_the_paper_update():
    rng = np.random.default_rng(7)
    x, y, _ = _random_problem(rng, 40, 3)
    n_rounds = 3
    boost = fit_adaboost(x, y, n_rounds=n_rounds)
    assert boost.n_weak == n_rounds
    l, m = np.sum(y == 1), np.sum(y == -1)
    d = np.where(y == 1, 1 / (2 * l), 1 / (2 * m))
    for t in range(n_rounds):
        d = d / d.sum()
        best = max(max(naive_best_threshold(x[:, j], y, d)[0], naive_best_interval(x[:, j], y, d)[0])
                   for j in range(x.shape[1]))
        h = naive_stump(x[:, boost.feature[t]], boost.kind[t], boost.polarity[t],
                        boost.theta1[t], boost.theta2[t])
        r = float(np.sum(d * y * h))
        assert r == pytest.approx(best, abs=1e-12)  # the chosen stump maximises |r| under D_t
        assert boost.alpha[t] == pytest.approx(0.5 * math.log((1 + r) / (1 - r)), rel=1e-12)
        d = d * np.exp(-boost.alpha[t] * y * h)


def test_no_weak_classifier_beats_chance_stops_early():
    x = np.ones((10, 2), dtype=np.float32)
    y = np.array([1, -1] * 5)
    boost = fit_adaboost(x, y, n_rounds=10)
    assert boost.n_weak == 0
    assert np.array_equal(boost.score(x), np.zeros(10))


@pytest.mark.parametrize("seed", range(4))
def test_negated_labels_give_exactly_negated_score(seed):
    rng = np.random.default_rng(seed)
    x, y, _ = _random_problem(rng, 200, 6)
    a = fit_adaboost(x, y, n_rounds=25)
    b = fit_adaboost(x, -y, n_rounds=25)
    assert np.array_equal(a.feature, b.feature) and np.array_equal(a.kind, b.kind)
    assert np.array_equal(a.alpha, b.alpha)
    assert np.array_equal(a.polarity, -b.polarity)
    probe = rng.normal(size=(500, 6)).astype(np.float32) * 3
    probe[:, ::2] = np.round(probe[:, ::2])
    assert np.array_equal(a.score(probe), -b.score(probe))


def test_subset_order_by_masking_equals_resorting():
    rng = np.random.default_rng(5)
    x, y, _ = _random_problem(rng, 300, 5)
    mask = rng.random(300) < 0.6
    order = np.argsort(x, axis=0, kind="stable")
    a = fit_adaboost(x, y, n_rounds=20, order=order, sample_mask=mask)
    b = fit_adaboost(x[mask], y[mask], n_rounds=20)
    for key in ("feature", "kind", "polarity", "theta1", "theta2", "alpha"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key


def test_histogram_follows_eq_1_5_and_sums_to_one():
    rng = np.random.default_rng(2)
    scores = rng.normal(scale=3, size=(50, 3))
    z = histogram_from_scores(scores)
    assert np.allclose(z, naive_histogram(scores), rtol=0, atol=1e-14)
    assert np.allclose(z.sum(axis=1), 1.0, rtol=0, atol=1e-14)
    assert np.allclose(confidences(scores), np.exp(scores) / (np.exp(-scores) + np.exp(scores)))
    extreme = histogram_from_scores(np.array([[1e4, -1e4], [-1e4, 1e4], [-1e4, -1e4]]))
    assert np.array_equal(extreme, np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]))


def _three_class_toy(seed=0, n=240):
    rng = np.random.default_rng(seed)
    labels = rng.integers(0, 3, n)
    centres = np.array([[0.0, 0.0, 0.0], [1.2, 0.3, 0.0], [0.4, 1.5, 0.0]])
    x = (centres[labels] + rng.normal(scale=0.8, size=(n, 3))).astype(np.float32)
    x[:, 2] = np.round(x[:, 0] * 2)  # an integer-valued column with many ties
    return x, labels


def test_decision_list_histogram_columns_and_predict():
    x, labels = _three_class_toy()
    classes = ("room", "corridor", "doorway")
    model, _ = fit_decision_list(x, labels, classes, n_rounds=8)
    z_dec = histogram_from_scores(model.scores(x))  # decision order
    expected = naive_histogram(np.stack([naive_score(x, b) for b in model.boosts], axis=1))
    assert np.allclose(z_dec, expected, rtol=0, atol=1e-12)
    z = model.histogram(x)
    assert z.shape == (len(x), 3) and np.allclose(z.sum(axis=1), 1.0)
    for i, name in enumerate(classes):
        assert np.array_equal(z[:, i], z_dec[:, model.classes.index(name)])
    rev = model.histogram(x, classes=classes[::-1])
    assert np.array_equal(rev, z[:, ::-1])
    assert np.array_equal(model.predict(x), np.argmax(z, axis=1))
    with pytest.raises(ModelError, match="do not match"):
        model.histogram(x, classes=("room", "corridor", "kitchen"))


def test_exhaustive_order_is_best_of_all_orders_trained_separately():
    x, labels = _three_class_toy(seed=4)
    classes = ("a", "b", "c")
    n_rounds, frac, seed = 6, 0.3, 11
    model, report = fit_decision_list(x, labels, classes, n_rounds=n_rounds, order="exhaustive",
                                      validation_fraction=frac, seed=seed, refit=False)
    is_val = _stratified_validation(labels, 3, frac, np.random.default_rng(seed))
    # 3 one-vs-rest + 3 pairs trained; the other 3 pairs reused by negation
    assert sum(not b["reused_by_negation"] for b in report["binary"]) == 6
    assert sum(b["reused_by_negation"] for b in report["binary"]) == 3
    brute = {}
    import itertools
    for perm in itertools.permutations(range(3)):
        boosts = []
        for k in range(2):
            members = np.isin(labels, perm[k:])
            y = np.where(labels == perm[k], 1, -1)
            boosts.append(fit_adaboost(x, y, n_rounds=n_rounds, sample_mask=~is_val & members))
        dl = DecisionList(tuple(classes[c] for c in perm), tuple(boosts), classes)
        brute[tuple(classes[c] for c in perm)] = float(np.mean(dl.predict(x[is_val])
                                                              == labels[is_val]))
    tried = {tuple(o["order"]): o["validation_rate"] for o in report["orders"]}
    assert tried == brute
    assert report["validation_rate"] == max(brute.values())
    assert brute[tuple(report["chosen_order"])] == max(brute.values())
    assert model.classes == tuple(report["chosen_order"])
    assert model.canonical_classes == classes


def test_heuristic_orders_by_one_vs_rest_rate():
    x, labels = _three_class_toy(seed=2)
    classes = ("a", "b", "c")
    model, report = fit_decision_list(x, labels, classes, n_rounds=6, order="heuristic")
    ovr = {b["positive"]: b["validation_rate"] for b in report["binary"]
           if len(b["negatives"]) == 2}
    assert len(ovr) == 3
    assert list(model.classes) == sorted(classes, key=lambda c: (-ovr[c], classes.index(c)))
    assert len(report["orders"]) == 1 and report["refit"] is True
    assert all(f["n_weak"] > 0 for f in report["final"])


def test_round_trip_is_exact():
    x, labels = _three_class_toy(seed=3)
    model, _ = fit_decision_list(x, labels, ("a", "b", "c"), n_rounds=10)
    d = json.loads(json.dumps(model.to_dict(), allow_nan=False))
    again = DecisionList.from_dict(d)
    assert again.classes == model.classes and again.canonical_classes == model.canonical_classes
    probe = np.random.default_rng(0).normal(size=(300, 3)).astype(np.float32)
    assert np.array_equal(again.scores(probe), model.scores(probe))
    assert np.array_equal(again.histogram(probe), model.histogram(probe))
    # infinities survive JSON as strings
    b = BinaryBoost([0, 0], [0, 1], [1, -1], [-np.inf, 0.5], [np.inf, np.inf], [0.3, -0.2])
    bd = json.loads(json.dumps(b.to_dict(), allow_nan=False))
    assert bd["theta1"][0] == "-inf" and bd["theta2"][1] == "inf"
    b2 = BinaryBoost.from_dict(bd)
    assert np.array_equal(b2.theta1, b.theta1) and np.array_equal(b2.score(probe), b.score(probe))


def _boost_dict():
    return BinaryBoost([0, 1], [0, 1], [1, -1], [0.5, -1.0], [np.inf, 2.0], [0.4, 0.1]).to_dict()


@pytest.mark.parametrize("tamper, match", [
    (lambda d: d.pop("alpha"), "missing keys"),
    (lambda d: d.update(extra=[1]), "unknown keys"),
    (lambda d: d["feature"].append(0), "equal lengths"),
    (lambda d: d.update(kind="0,1"), "expected a list"),
    (lambda d: d["kind"].__setitem__(0, 2), "kind"),
    (lambda d: d["polarity"].__setitem__(0, 0), "polarity"),
    (lambda d: d["feature"].__setitem__(0, 1.0), "expected an integer"),
    (lambda d: d["feature"].__setitem__(0, -1), "non-negative"),
    (lambda d: d["theta1"].__setitem__(0, "big"), "theta1"),
    (lambda d: d["alpha"].__setitem__(0, None), "alpha"),
    (lambda d: d["alpha"].__setitem__(0, "inf"), "finite"),
    (lambda d: d["theta1"].__setitem__(1, 3.0), "theta1 >= theta2"),
    # bools are ints to Python, and NaN a float: neither passes the plain-number fast path
    (lambda d: d["feature"].__setitem__(0, True), "expected an integer, found bool"),
    (lambda d: d["polarity"].__setitem__(0, True), "expected an integer, found bool"),
    (lambda d: d["alpha"].__setitem__(0, False), "expected a number, found bool"),
    (lambda d: d["theta2"].__setitem__(0, float("nan")), "NaN"),
])
def test_tampered_boost_dict_fails(tamper, match):
    d = _boost_dict()
    tamper(d)
    with pytest.raises(ModelError, match=match):
        BinaryBoost.from_dict(d)


@pytest.mark.parametrize("tamper, match", [
    (lambda d: d.pop("boosts"), "missing key"),
    (lambda d: d["boosts"].pop(), "need 2 classifiers"),
    (lambda d: d.update(classes=["a", "a", "b"]), "distinct"),
    (lambda d: d.update(classes=["a", "b", 3]), "list of strings"),
    (lambda d: d.update(canonical_classes=["a", "b", "x"]), "permutation"),
    (lambda d: d["boosts"][0].pop("theta2"), "missing keys"),
    (lambda d: d.update(boosts="none"), "must be a list"),
])
def test_tampered_decision_list_dict_fails(tamper, match):
    d = {"classes": ["b", "a", "c"], "canonical_classes": ["a", "b", "c"],
         "boosts": [_boost_dict(), _boost_dict()]}
    DecisionList.from_dict(copy.deepcopy(d))  # the untampered one loads
    tamper(d)
    with pytest.raises(ModelError, match=match):
        DecisionList.from_dict(d)
    with pytest.raises(ModelError, match="mapping"):
        DecisionList.from_dict([1, 2])


def test_errors():
    x = np.zeros((4, 2), dtype=np.float32)
    with pytest.raises(ValueError, match="positive and negative"):
        fit_adaboost(x, np.ones(4), n_rounds=3)
    with pytest.raises(ValueError, match=r"\+1 and -1"):
        fit_adaboost(x, np.array([1, 0, -1, 1]), n_rounds=3)
    with pytest.raises(ConfigError, match="n_rounds"):
        fit_adaboost(x, np.array([1, -1, 1, -1]), n_rounds=0)
    with pytest.raises(ConfigError, match="weak"):
        fit_adaboost(x, np.array([1, -1, 1, -1]), weak=("stump",))
    with pytest.raises(ConfigError, match="order"):
        fit_decision_list(x, np.array([0, 1, 0, 1]), ("a", "b"), order="random")
    with pytest.raises(ConfigError, match="validation_fraction"):
        fit_decision_list(x, np.array([0, 1, 0, 1]), ("a", "b"), validation_fraction=1.0)
    with pytest.raises(LabelError, match="no samples of class"):
        fit_decision_list(x, np.array([0, 1, 0, 1]), ("a", "b", "c"))
    b = BinaryBoost([5], [0], [1], [0.0], [np.inf], [1.0])
    with pytest.raises(ModelError, match="column 5"):
        b.score(x)


def test_score_matches_naive_on_every_stump_form_and_boundary():
    rng = np.random.default_rng(9)
    t = 60
    kind = rng.integers(0, 2, t)
    polarity = rng.choice([-1, 1], t)
    theta1 = rng.integers(-3, 3, t).astype(float)  # integer thresholds: f == θ happens
    theta1[::7] = -np.inf
    theta2 = np.where(kind == 1, theta1 + rng.integers(1, 4, t), np.inf)
    theta2[3::9] = np.inf
    boost = BinaryBoost(rng.integers(0, 4, t), kind, polarity, theta1, theta2, rng.normal(size=t))
    x = rng.integers(-4, 5, size=(1000, 4)).astype(np.float32)
    assert np.allclose(boost.score(x), naive_score(x, boost), rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="NaN or infinite"):
        boost.score(np.full((2, 4), np.nan))


def test_progress_messages():
    x, labels = _three_class_toy(seed=1)
    messages = []
    fit_decision_list(x, labels, ("a", "b", "c"), n_rounds=50, order="heuristic",
                      progress=messages.append)
    assert any("boosting a vs b+c" in m for m in messages)
    assert any("round 50/50" in m for m in messages)


def test_report_is_strict_json_and_no_validation_uses_training_data():
    x, labels = _three_class_toy(seed=5, n=120)
    model, report = fit_decision_list(x, labels, ("a", "b", "c"), n_rounds=5,
                                      validation_fraction=0.0)
    json.dumps(report, allow_nan=False)
    assert report["evaluated_on"] == "training" and report["n_validation"] == 0
    assert report["refit"] is False and len(report["orders"]) == 6
    assert report["validation_rate"] == max(o["validation_rate"] for o in report["orders"])
    assert report["validation_rate"] == float(np.mean(model.predict(x) == labels))


# ---------------------------------------------------------------- class priors (issue 4)

def test_prior_offsets_are_half_log_prior_odds():
    from topomap.boosting import prior_offsets

    p = np.array([0.7, 0.25, 0.05])
    b = prior_offsets((2, 0, 1), p)
    assert np.allclose(b, [0.5 * math.log(0.05 / 0.95), 0.5 * math.log(0.7 / 0.25)])
    # With offsets b the first confidence is the posterior of a balanced-prior score F = 0.
    c = confidences(b[:1])
    assert np.isclose(c[0], 0.05)
    assert np.allclose(prior_offsets((0, 1, 2), [1, 1, 1]), [0.5 * math.log(0.5), 0.0])


def test_decision_list_offsets_shift_scores_and_round_trip():
    x, labels = _three_class_toy(seed=6)
    model, _ = fit_decision_list(x, labels, ("a", "b", "c"), n_rounds=6)
    assert model.offsets == (0.0, 0.0)
    shifted = DecisionList(model.classes, model.boosts, model.canonical_classes, (0.3, -1.2))
    assert np.allclose(shifted.scores(x), model.scores(x) + [0.3, -1.2], rtol=0, atol=1e-12)
    d = json.loads(json.dumps(shifted.to_dict(), allow_nan=False))
    again = DecisionList.from_dict(d)
    assert again.offsets == (0.3, -1.2)
    assert np.array_equal(again.histogram(x), shifted.histogram(x))
    d.pop("offsets")  # files written before offsets existed load with zero offsets
    assert DecisionList.from_dict(d).offsets == (0.0, 0.0)
    for bad in ([0.1], [0.1, "x"], [0.1, float("inf")]):
        d["offsets"] = bad
        with pytest.raises(ModelError, match="offsets"):
            DecisionList.from_dict(d)
    with pytest.raises(ValueError, match="offsets"):
        DecisionList(model.classes, model.boosts, None, (1.0,))


def test_cell_rate_order_and_prior_correction_match_brute_force():
    """order_rate='cells' + prior_correction pick the best order by the prior-weighted rate
    of the offset-corrected list, each order's classifiers trained separately."""
    import itertools

    from topomap.boosting import prior_offsets

    x, labels = _three_class_toy(seed=7)
    classes = ("a", "b", "c")
    priors = np.array([0.6, 0.3, 0.1])
    n_rounds, frac, seed = 6, 0.3, 2
    model, report = fit_decision_list(x, labels, classes, n_rounds=n_rounds, validation_fraction=frac,
                                      seed=seed, refit=False, class_priors=priors * 5,
                                      order_rate="cells", prior_correction=True)
    is_val = _stratified_validation(labels, 3, frac, np.random.default_rng(seed))
    yv = labels[is_val]
    w = (priors / (np.bincount(yv, minlength=3) / yv.size))[yv]
    brute = {}
    for perm in itertools.permutations(range(3)):
        boosts = [fit_adaboost(x, np.where(labels == perm[k], 1, -1), n_rounds=n_rounds,
                               sample_mask=~is_val & np.isin(labels, perm[k:])) for k in range(2)]
        dl = DecisionList(tuple(classes[c] for c in perm), tuple(boosts), classes,
                          tuple(prior_offsets(perm, priors)))
        brute[tuple(classes[c] for c in perm)] = float(np.sum(w * (dl.predict(x[is_val]) == yv)) / w.sum())
    tried = {tuple(o["order"]): o["validation_rate"] for o in report["orders"]}
    assert tried.keys() == brute.keys()
    assert all(math.isclose(tried[k], brute[k], rel_tol=1e-12) for k in brute)
    assert math.isclose(report["validation_rate"], max(brute.values()), rel_tol=1e-12)
    perm = tuple(classes.index(c) for c in model.classes)
    assert np.allclose(model.offsets, prior_offsets(perm, priors))
    assert report["offsets"] == list(model.offsets) and report["order_rate"] == "cells"
    json.dumps(report, allow_nan=False)


def test_prior_settings_errors():
    x, labels = _three_class_toy(seed=8, n=60)
    with pytest.raises(ConfigError, match="order_rate"):
        fit_decision_list(x, labels, ("a", "b", "c"), n_rounds=2, order_rate="balanced")
    with pytest.raises(ValueError, match="class_priors"):
        fit_decision_list(x, labels, ("a", "b", "c"), n_rounds=2, prior_correction=True)
    with pytest.raises(ValueError, match="class_priors"):
        fit_decision_list(x, labels, ("a", "b", "c"), n_rounds=2, order_rate="cells",
                          class_priors=[1.0, 0.0, 1.0])


@pytest.mark.parametrize("n", [0, 1, 127, 128, 129, 1000])
def test_score_blocks_and_sparse_columns_match_naive_exactly(n):
    # The kernel copies each block's used columns out transposed: blocks that do not fill up,
    # unused and repeated columns, and the per-sample stump order t = 1..T (same sum).
    rng = np.random.default_rng(n)
    t = 40
    kind = rng.integers(0, 2, t)
    theta1 = rng.normal(size=t)
    theta2 = np.where(kind == 1, theta1 + rng.uniform(0.1, 2.0, t), np.inf)
    boost = BinaryBoost(rng.choice([1, 6, 6, 3], t), kind, rng.choice([-1, 1], t), theta1,
                        theta2, rng.normal(size=t))
    x = rng.normal(size=(n, 8)).astype(np.float32)
    np.testing.assert_array_equal(boost.score(x), naive_score(x, boost))


def test_expit_is_bit_for_bit_scipys():
    from scipy.special import expit as scipy_expit

    from topomap.boosting import expit

    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(0, 5, 200_000), rng.uniform(-800, 800, 50_000), rng.normal(0, 1e-3, 50_000),
                        [0.0, -0.0, 1e-300, -1e-300, 709.0, -709.0, 745.0, -745.0, 1e4, -1e4, np.inf, -np.inf]])
    got = expit(x)
    assert got.dtype == np.float64
    assert np.array_equal(got, scipy_expit(x))
    assert np.array_equal(expit(x[::3]), scipy_expit(x[::3]))  # strided input (a column of scores)
    # Around the overflow of e^-x, where the kernel writes 0 itself (also with numba off).
    from topomap.boosting import _EXP_MAX

    math.exp(_EXP_MAX)  # finite
    with pytest.raises(OverflowError):
        math.exp(math.nextafter(_EXP_MAX, math.inf))
    edge = -np.array([math.nextafter(_EXP_MAX, -math.inf), _EXP_MAX, math.nextafter(_EXP_MAX, math.inf), 750.0])
    assert np.array_equal(expit(edge), scipy_expit(edge))
    assert expit(edge)[1] > 0.0 and expit(edge)[2] == 0.0
