"""The HMM with distance-dependent transitions: Move by distance, evidence weights, fixed lag."""

import dataclasses
import json
import math

import numpy as np
import pytest

from tests.hmm_fixtures import random_stochastic, rooms_corridor_doorways
from tests.naive_hmm import naive_chain, naive_filter_by_paths, naive_lag_ends, naive_smooth_by_paths
from topomap.errors import ModelError
from topomap.hmm import (
    EvidenceWeights,
    MoveByDistance,
    filter_likelihoods,
    filter_steps,
    filter_trajectory,
    forward_filter,
    lag_ends,
    move_counts_by_distance,
    move_transition_counts,
    observation_likelihood,
    smooth_steps,
    stay_transitions,
    step_transitions,
)


# --------------------------------------------------------------------------- Move by distance


def test_move_counts_by_distance_are_per_band_simulations():
    lab = rooms_corridor_doorways()
    edges = [0.1, 0.3, 1.0, 2.0]
    counts = move_counts_by_distance(lab, resolution=0.05, n_classes=3, edges_m=edges, n_runs=1500, rng=4)
    assert counts.shape == (3, 3, 3) and np.all(counts.sum(axis=(1, 2)) == 1500)
    # the same draws band after band as explicit per-band counting
    rng = np.random.default_rng(4)
    for b in range(3):
        ref = move_transition_counts(lab, resolution=0.05, n_classes=3, n_runs=1500,
                                     step_min_m=edges[b], step_max_m=edges[b + 1], rng=rng)
        np.testing.assert_array_equal(counts[b], ref)
    # runs up to 0.3 m cannot cross the 0.6 m doorway from room to corridor; 1-2 m runs can
    assert counts[0, 0, 1] == counts[0, 1, 0] == 0
    assert counts[2, 0, 1] + counts[2, 1, 0] > 0
    mv = MoveByDistance.from_counts(edges, counts)
    np.testing.assert_allclose(mv.distances_m, [0.2, 0.65, 1.5])
    # longer runs leave a class more often
    assert np.all(np.diff(mv.matrices[:, 0, 0]) < 0) and np.all(np.diff(mv.matrices[:, 2, 2]) < 0)


def test_move_by_distance_interpolates_and_chains():
    rng = np.random.default_rng(0)
    mats = random_stochastic(rng, 3, 3)
    mv = MoveByDistance([0.2, 0.5, 1.0], mats)
    np.testing.assert_allclose(mv.matrix(0.0), np.eye(3))
    for d, m in zip([0.2, 0.5, 1.0], mats):
        np.testing.assert_allclose(mv.matrix(d), m)
    np.testing.assert_allclose(mv.matrix(0.1), 0.5 * np.eye(3) + 0.5 * mats[0])
    np.testing.assert_allclose(mv.matrix(0.8), 0.4 * mats[1] + 0.6 * mats[2])
    # beyond the last length: whole steps of it, then the rest, against an explicit product
    for d in (1.0, 2.0, 2.3, 3.75):
        n = int(d // 1.0)
        ref = np.eye(3)
        for _ in range(n):
            ref = ref @ mats[2]
        rest = d - n
        ref = ref @ (rest * mats[0] / 0.2 + (1 - rest / 0.2) * np.eye(3) if rest <= 0.2 else
                     ((0.5 - rest) * mats[0] + (rest - 0.2) * mats[1]) / 0.3 if rest <= 0.5 else
                     ((1.0 - rest) * mats[1] + (rest - 0.5) * mats[2]) / 0.5)
        np.testing.assert_allclose(mv.matrix(d), ref, atol=1e-12)
    ds = np.concatenate([np.linspace(0, 7, 29), [0.2, 0.5, 1.0, 1e-9]])
    for d in ds:
        m = mv.matrix(d)
        assert np.all(m >= 0) and np.allclose(m.sum(axis=1), 1.0)
    # the vectorised form is the same as one matrix at a time
    np.testing.assert_allclose(mv.matrices_at(ds), np.stack([mv.matrix(d) for d in ds]), atol=1e-14)
    with pytest.raises(ValueError, match="distance"):
        mv.matrix(-0.1)
    with pytest.raises(ValueError, match="increasing"):
        MoveByDistance([0.5, 0.2], mats[:2])
    with pytest.raises(ValueError, match="row-stochastic"):
        MoveByDistance([0.5], np.ones((1, 3, 3)))


def test_step_transitions_choose_by_step_length():
    rng = np.random.default_rng(1)
    mv = MoveByDistance([0.3, 1.0], random_stochastic(rng, 2, 2))
    stay = stay_transitions(2)
    xy = np.array([[0, 0], [0.3, 0], [0.31, 0], [0.31, 1.0], [2.81, 1.0]])
    tr = step_transitions(xy, move=mv, stay=stay, stay_below_m=0.05)
    np.testing.assert_allclose(tr[0], np.eye(2))
    np.testing.assert_allclose(tr[1], mv.matrix(0.3))
    np.testing.assert_allclose(tr[2], stay)
    np.testing.assert_allclose(tr[3], mv.matrix(1.0))
    np.testing.assert_allclose(tr[4], mv.matrix(2.5))
    fixed = random_stochastic(rng, 2)
    tr2 = step_transitions(xy, move=fixed, stay=stay)
    np.testing.assert_allclose(tr2[[1, 3, 4]], np.broadcast_to(fixed, (3, 2, 2)))


# --------------------------------------------------------------------------- filter and smoother


def test_filter_steps_matches_path_sums_and_old_filter():
    rng = np.random.default_rng(2)
    T, K = 6, 3
    lik = rng.uniform(0.05, 1.0, (T, K))
    trans = random_stochastic(rng, K, T)
    bel = filter_steps(lik, trans)
    np.testing.assert_allclose(bel.sum(axis=1), 1.0)
    ref = naive_smooth_by_paths(lik, trans, np.arange(T))
    np.testing.assert_allclose(bel, ref, rtol=1e-10)
    # the two-action filter is the special case of one matrix per action
    moved = np.array([False, True, True, False, True, False])
    move, stay = trans[1], trans[2]
    np.testing.assert_allclose(filter_likelihoods(lik, moved, move=move, stay=stay),
                               naive_filter_by_paths(lik, moved, move, stay), rtol=1e-10)


def test_filter_with_identity_observation_is_the_transition_chain():
    rng = np.random.default_rng(3)
    T, K = 12, 3
    lik = np.ones((T, K))
    lik[0] = [0.7, 0.2, 0.1]
    trans = random_stochastic(rng, K, T)
    bel = filter_steps(lik, trans)
    first = lik[0] / lik[0].sum()
    for t in range(T):
        np.testing.assert_allclose(bel[t], naive_chain(first, trans[1 : t + 1]), rtol=1e-12)
    # and smoothing with uninformative future observations changes nothing
    np.testing.assert_allclose(smooth_steps(lik, trans, np.full(T, T - 1)), bel, rtol=1e-10)


def test_fixed_lag_smoother_matches_path_sums():
    rng = np.random.default_rng(5)
    T, K = 7, 3
    lik = rng.uniform(0.05, 1.0, (T, K))
    trans = random_stochastic(rng, K, T)
    for end in (np.arange(T), np.minimum(np.arange(T) + 2, T - 1), np.full(T, T - 1),
                np.array([0, 3, 3, 3, 5, 6, 6])):
        got = smooth_steps(lik, trans, end)
        np.testing.assert_allclose(got.sum(axis=1), 1.0)
        np.testing.assert_allclose(got, naive_smooth_by_paths(lik, trans, end), rtol=1e-9)
    with pytest.raises(ValueError, match="end must be"):
        smooth_steps(lik, trans, np.zeros(T, dtype=int))


def test_lag_ends_against_loops():
    rng = np.random.default_rng(6)
    xy = np.cumsum(rng.uniform(-0.4, 0.4, (40, 2)), axis=0)
    xy[10] = xy[9]  # a standstill
    for lag in (0.0, 0.3, 1.0, 2.5, 100.0):
        np.testing.assert_array_equal(lag_ends(xy, lag), naive_lag_ends(xy, lag))
    assert lag_ends(np.zeros((0, 2)), 1.0).shape == (0,)


def test_evidence_weights_and_weighted_likelihood():
    ew = EvidenceWeights([0.1, 1.0], [0.5, 2.0])
    np.testing.assert_allclose(ew.at([0.0, 0.1, 0.55, 1.0, 5.0, np.inf]), [0.5, 0.5, 1.25, 2.0, 2.0, 2.0])
    # capped: the weight at 0.1 m is at most beta(D) * 0.1 / D with D = 1 m, i.e. 0.2, then interpolated
    np.testing.assert_allclose(ew.at([0.0, 0.1, 0.55, 1.0, 5.0, np.inf], capped=True),
                               [0.2, 0.2, 1.1, 2.0, 2.0, 2.0])
    loose = EvidenceWeights([0.1, 0.5, 1.0], [0.1, 3.0, 2.0])  # below the cap at 0.1 m, above it at 0.5 m
    np.testing.assert_allclose(loose.at([0.05, 0.1, 0.3, 0.5, 0.75, 2.0], capped=True),
                               [0.1, 0.1, 0.55, 1.0, 1.5, 2.0])
    zbar = np.array([[0.7, 0.2, 0.1], [0.1, 0.8, 0.1], [0.2, 0.2, 0.6]])
    z = np.random.default_rng(7).dirichlet(np.ones(3), size=5)
    w = np.array([0.0, 0.5, 1.0, 2.0, 3.0])
    base = observation_likelihood(z, zbar)
    np.testing.assert_allclose(observation_likelihood(z, zbar, weight=w), base ** w[:, None], rtol=1e-12)
    np.testing.assert_allclose(observation_likelihood(z, zbar, weight=0.5), base ** 0.5, rtol=1e-12)
    with pytest.raises(ValueError, match="weight"):
        observation_likelihood(z, zbar, weight=-1.0)
    with pytest.raises(ValueError, match="weight"):
        observation_likelihood(z, zbar, weight=np.ones(3))


def test_filter_trajectory_puts_the_pieces_together():
    rng = np.random.default_rng(8)
    zbar = np.array([[0.7, 0.2, 0.1], [0.1, 0.8, 0.1], [0.2, 0.2, 0.6]])
    mv = MoveByDistance([0.2, 1.0], random_stochastic(rng, 3, 2))
    ew = EvidenceWeights([0.1, 1.0], [0.3, 1.5])
    stay = stay_transitions(3)
    xy = np.cumsum(rng.uniform(0, 0.6, (9, 2)), axis=0)
    z = rng.dirichlet(np.ones(3), size=9)
    got = filter_trajectory(z, xy, zbar=zbar, move=mv, stay=stay, kl_weight=ew, lag_m=0.8)
    d = np.concatenate([[np.inf], np.hypot(*np.diff(xy, axis=0).T)])
    lik = observation_likelihood(z, zbar) ** ew.at(d)[:, None]
    trans = step_transitions(xy, move=mv, stay=stay)
    np.testing.assert_allclose(got, naive_smooth_by_paths(lik, trans, naive_lag_ends(xy, 0.8)), rtol=1e-9)
    # with the evidence per metre capped at the learned spacings
    got = filter_trajectory(z, xy, zbar=zbar, move=mv, stay=stay, kl_weight=ew, lag_m=0.8, cap_evidence=True)
    capped = np.interp(d, [0.1, 1.0], [0.15, 1.5])  # 0.3 at 0.1 m is more than 1.5 per metre
    lik = observation_likelihood(z, zbar) ** capped[:, None]
    np.testing.assert_allclose(got, naive_smooth_by_paths(lik, trans, naive_lag_ends(xy, 0.8)), rtol=1e-9)
    # a plain Move matrix, beta = 1 and no lag: the paper's filter
    move = random_stochastic(rng, 3)
    moved = np.concatenate([[False], np.hypot(*np.diff(xy, axis=0).T) >= 0.05])
    np.testing.assert_allclose(filter_trajectory(z, xy, zbar=zbar, move=move, stay=stay),
                               forward_filter(z, moved, zbar=zbar, move=move, stay=stay), rtol=1e-12)


def test_a_short_true_doorway_survives_the_lag():
    """A corridor walk at 0.1 m steps crossing a 0.5 m doorway into a room: the filter is late to
    see the doorway, the smoother with a 1 m lag is not."""
    zbar = np.array([[0.9, 0.05, 0.05], [0.05, 0.9, 0.05], [0.1, 0.1, 0.8]])
    lab = rooms_corridor_doorways()
    counts = move_counts_by_distance(lab, resolution=0.05, n_classes=3, edges_m=[0.05, 0.15, 0.3],
                                     n_runs=3000, rng=0)
    mv = MoveByDistance.from_counts([0.05, 0.15, 0.3], counts)
    truth = np.array([1] * 30 + [2] * 5 + [0] * 30)
    z = np.where(truth[:, None] == np.arange(3), 0.9, 0.05)
    xy = np.stack([np.arange(len(truth)) * 0.1, np.zeros(len(truth))], axis=1)
    filt = np.argmax(filter_trajectory(z, xy, zbar=zbar, move=mv, stay=stay_transitions(3)), axis=1)
    lagged = np.argmax(filter_trajectory(z, xy, zbar=zbar, move=mv, stay=stay_transitions(3), lag_m=1.0), axis=1)
    assert np.sum(filt == truth) < np.sum(lagged == truth) == len(truth)


# --------------------------------------------------------------------------- the model file


def test_model_round_trip_with_distance_statistics(tiny_model_path):
    from topomap.config import load_config
    from topomap.model import load_model, model_from_dict

    m = load_model(tiny_model_path)
    assert isinstance(m.move_by_distance, MoveByDistance) and isinstance(m.kl_weight, EvidenceWeights)
    assert m.move_by_distance.n_classes == len(m.classes)
    doc = json.loads(m.to_bytes())
    again = model_from_dict(doc, where="x.json")
    np.testing.assert_array_equal(again.move_by_distance.matrices, m.move_by_distance.matrices)
    np.testing.assert_array_equal(again.move_by_distance.distances_m, m.move_by_distance.distances_m)
    np.testing.assert_array_equal(again.kl_weight.weights, m.kl_weight.weights)
    assert again.to_bytes() == m.to_bytes()
    # a model written before distance-dependent transitions loads and filters as before
    for key in ("move_by_distance", "kl_weight"):
        del doc["hmm"][key]
    old = model_from_dict(doc, where="old.json")
    assert old.move_by_distance is None and old.kl_weight is None
    rng = np.random.default_rng(0)
    z = rng.dirichlet(np.ones(len(m.classes)), size=20)
    xy = np.cumsum(rng.uniform(0, 0.5, (20, 2)), axis=0)
    settings = load_config(None, ["hmm.lag_m=0"]).hmm
    moved = np.concatenate([[False], np.hypot(*np.diff(xy, axis=0).T) >= settings.stay_below_m])
    np.testing.assert_allclose(old.hmm_belief(z, xy, settings),
                               forward_filter(z, moved, zbar=m.zbar, move=m.move, stay=m.stay), rtol=1e-12)
    assert np.allclose(m.hmm_belief(z, xy, load_config(None, ()).hmm).sum(axis=1), 1.0)
    # the hmm.cap_evidence_per_metre setting (default on) reaches the filter
    d = np.concatenate([[np.inf], np.hypot(*np.diff(xy, axis=0).T)])
    for cap in (True, False):
        settings = load_config(None, [f"hmm.cap_evidence_per_metre={str(cap).lower()}"]).hmm
        want = filter_trajectory(z, xy, zbar=m.zbar, move=m.move_by_distance, stay=m.stay, kl_weight=m.kl_weight,
                                 stay_below_m=settings.stay_below_m, lag_m=settings.lag_m, cap_evidence=cap)
        np.testing.assert_array_equal(m.hmm_belief(z, xy, settings), want)
    assert load_config(None, ()).hmm.cap_evidence_per_metre is True
    flat = dataclasses.replace(m, kl_weight=EvidenceWeights([0.1, 1.0], [1.0, 1.0]))  # every step < 1 m is capped
    assert not np.allclose(flat.hmm_belief(z, xy, load_config(None, ()).hmm),
                           flat.hmm_belief(z, xy, load_config(None, ["hmm.cap_evidence_per_metre=false"]).hmm))


@pytest.mark.parametrize("edit, match", [
    (lambda h: h["move_by_distance"].update(distances_m=[]), r"move_by_distance.distances_m must be a non-empty"),
    (lambda h: h["move_by_distance"].update(distances_m=h["move_by_distance"]["distances_m"][::-1]),
     r"move_by_distance.distances_m must increase"),
    (lambda h: h["move_by_distance"]["matrices"].pop(), r"move_by_distance.matrices has shape"),
    (lambda h: h["move_by_distance"]["matrices"][0][0].__setitem__(0, 3.0), r"rows of hmm.move_by_distance.matrices"),
    (lambda h: h.update(kl_weight=[1.0]), r"hmm.kl_weight must be an object"),
    (lambda h: h["kl_weight"]["weights"].__setitem__(0, -1.0), r"kl_weight.weights must hold finite non-negative"),
])
def test_model_distance_statistics_are_validated(tiny_model_path, edit, match):
    from topomap.model import model_from_dict

    doc = json.loads(tiny_model_path.read_text())
    edit(doc["hmm"])
    with pytest.raises(ModelError, match=match):
        model_from_dict(doc, where="bad.json")


def test_hmm_settings_are_validated():
    from topomap.config import load_config
    from topomap.errors import ConfigError

    with pytest.raises(ConfigError, match="lag_m must be >= 0"):
        load_config(None, ["hmm.lag_m=-1"])
    with pytest.raises(ConfigError, match="hmm_distance_edges_m must be at least two increasing"):
        load_config(None, ["training.hmm_distance_edges_m=[0.5, 0.2]"])
    with pytest.raises(ConfigError, match="hmm_kl_weights must be >= 0"):
        load_config(None, ["training.hmm_kl_weights=[-1]"])
    assert math.isclose(load_config(None, ()).hmm.lag_m, 1.0)


def test_refit_hmm_learns_the_classifier_dependent_statistics(tiny_model_path, building_dir):
    """A weaker classifier (one weak classifier per binary classifier) gets its own z̄ and β(d);
    the Move transitions, which depend on the maps only, are kept."""
    import dataclasses

    from topomap.boosting import BinaryBoost
    from topomap.config import load_config
    from topomap.legend import load_legend
    from topomap.model import load_model
    from topomap.training import read_labelled_map, refit_hmm

    m = load_model(tiny_model_path)
    legend = load_legend(None)
    maps = [read_labelled_map(p, legend) for p in sorted(building_dir.glob("*_labels.png"))]
    config = load_config(None, ["training.hmm_walk_poses=40", "training.hmm_observations=20"])
    cut = dataclasses.replace(m.decision_list, boosts=tuple(
        BinaryBoost(b.feature[:1], b.kind[:1], b.polarity[:1], b.theta1[:1], b.theta2[:1], b.alpha[:1])
        for b in m.decision_list.boosts))
    weak = refit_hmm(m, maps, config, decision_list=cut)
    assert all(b.n_weak == 1 for b in weak.decision_list.boosts)
    assert weak.move_by_distance is m.move_by_distance
    np.testing.assert_allclose(weak.zbar.sum(axis=1), 1.0)
    assert not np.allclose(weak.zbar, m.zbar)
    assert weak.kl_weight is not None and set(weak.kl_weight.weights) <= set(config.training.hmm_kl_weights)
    z = weak.histogram(np.zeros((5, len(m.features.names)), dtype=np.float32))
    xy = np.cumsum(np.full((5, 2), 0.3), axis=0)
    assert np.allclose(weak.hmm_belief(z, xy, config.hmm).sum(axis=1), 1.0)


def test_choose_evidence_weight_keeps_every_map_within_the_limit():
    from topomap.training import choose_evidence_weight

    # candidates x maps: the best mean gain (row 0) drops one map by 3 points; row 1 keeps all
    gain = np.array([[0.10, 0.08, -0.03],
                     [0.04, 0.03, -0.005],
                     [0.00, 0.00, 0.00]])
    assert choose_evidence_weight(gain, loss_weight=3.0, max_loss=0.01) == 1
    # no limit (a loss of 100 points is allowed): the best loss-weighted mean, as before
    assert choose_evidence_weight(gain, loss_weight=3.0, max_loss=1.0) == 0
    # a share of one map in three may lose more
    assert choose_evidence_weight(gain, loss_weight=3.0, max_loss=0.01, max_losing_share=0.34) == 0
    # nobody manages: the fewest losing maps, then the best score among them
    bad = np.array([[0.2, -0.05, -0.05], [0.1, -0.02, 0.0], [0.0, -0.03, 0.01]])
    assert choose_evidence_weight(bad, loss_weight=3.0, max_loss=0.01) == 1
