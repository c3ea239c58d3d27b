"""Tests of topomap.hmm: filter by hand, observation model, transitions, pose files."""

import math

import numpy as np
import pytest

from tests.hmm_fixtures import rooms_corridor_doorways
from tests.naive_hmm import naive_filter_by_paths, naive_log_forward, naive_observation_likelihood
from topomap.errors import LabelError, TrajectoryError
from topomap.hmm import (
    _segment_clear,
    actions_from_poses,
    forward_filter,
    learn_move_transitions,
    move_transition_counts,
    observation_likelihood,
    random_trajectory,
    read_poses_csv,
    stay_transitions,
    transitions_from_counts,
    write_poses_csv,
)

# --------------------------------------------------------------------------- observation


def test_observation_likelihood_properties():
    zbar = np.array([[0.7, 0.2, 0.1], [0.1, 0.8, 0.1], [0.2, 0.2, 0.6]])
    rng = np.random.default_rng(0)
    z = rng.dirichlet(np.ones(3), size=200)
    lik = observation_likelihood(z, zbar)
    assert lik.shape == (200, 3)
    assert np.all(lik > 0) and np.all(lik <= 1)
    # exactly 1 (KL = 0) for z = zbar(l), and that is the maximum over z for that class
    at_mean = observation_likelihood(zbar, zbar)
    np.testing.assert_allclose(np.diag(at_mean), 1.0)
    assert np.all(lik <= np.diag(at_mean)[None, :] + 1e-12)
    # a histogram equal to class 1's mean is most likely under class 1
    assert np.argmax(at_mean[1]) == 1
    # against the formula, computed plainly
    zt = np.array([0.5, 0.3, 0.2])
    kl = sum(zt[k] * math.log(zt[k] / zbar[2, k]) for k in range(3))
    assert observation_likelihood(zt, zbar)[2] == pytest.approx(math.exp(-kl), rel=1e-5)


def test_observation_likelihood_zero_bins_are_clipped():
    zbar = np.array([[1.0, 0.0], [0.0, 1.0]])
    lik = observation_likelihood(np.array([[0.0, 1.0]]), zbar)
    assert np.all(lik > 0)
    assert lik[0, 1] == pytest.approx(1.0) and lik[0, 0] < 1e-5


# --------------------------------------------------------------------------- filter


def test_forward_filter_by_hand_two_classes():
    zbar = np.array([[0.8, 0.2], [0.3, 0.7]])
    move = np.array([[0.9, 0.1], [0.2, 0.8]])
    stay = np.array([[0.99, 0.01], [0.01, 0.99]])
    z = np.array([[0.8, 0.2], [0.3, 0.7], [0.5, 0.5]])
    moved = np.array([True, True, False])

    def lik(zt):
        return np.array(
            [math.exp(-sum(zt[k] * math.log(zt[k] / zbar[l, k]) for k in range(2))) for l in range(2)]
        )

    # t = 0: L0 * uniform
    L0 = lik(z[0])  # = [1, exp(-KL)]
    b0 = L0 * 0.5 / (L0 * 0.5).sum()
    # t = 1: predict with Move, multiply, normalise
    pred1 = np.array([b0[0] * 0.9 + b0[1] * 0.2, b0[0] * 0.1 + b0[1] * 0.8])
    b1 = lik(z[1]) * pred1
    b1 /= b1.sum()
    # t = 2: Stay
    pred2 = np.array([b1[0] * 0.99 + b1[1] * 0.01, b1[0] * 0.01 + b1[1] * 0.99])
    b2 = lik(z[2]) * pred2
    b2 /= b2.sum()
    bel = forward_filter(z, moved, zbar=zbar, move=move, stay=stay)
    np.testing.assert_allclose(bel, [b0, b1, b2], rtol=1e-5)
    # numbers, so a wrong hand computation above would show
    kl0 = 0.8 * math.log(0.8 / 0.3) + 0.2 * math.log(0.2 / 0.7)
    assert bel[0, 0] == pytest.approx(1 / (1 + math.exp(-kl0)), rel=1e-5)
    np.testing.assert_allclose(bel.sum(axis=1), 1.0)


def test_observation_likelihood_matches_naive_loops():
    rng = np.random.default_rng(3)
    z = rng.dirichlet(np.full(3, 0.3), size=60)
    z[:5, 1] = 0.0  # zero bins, as the decision list produces for confident outputs
    z[:5] /= z[:5].sum(axis=1, keepdims=True)
    zbar = rng.dirichlet(np.ones(3), size=3)
    np.testing.assert_allclose(observation_likelihood(z, zbar), naive_observation_likelihood(z, zbar),
                               rtol=1e-10)


def test_forward_filter_matches_sum_over_label_paths():
    # Bel(l_t) of eq. (1.3) is the marginal of the joint over all label paths l_0..l_t
    rng = np.random.default_rng(11)
    for trial in range(4):
        K = 3 if trial % 2 == 0 else 2
        T = 6
        z = rng.dirichlet(np.full(K, 0.5), size=T)
        zbar = rng.dirichlet(np.full(K, 2.0), size=K)
        move = rng.dirichlet(np.ones(K), size=K) + 2 * np.eye(K)
        move /= move.sum(axis=1, keepdims=True)
        stay = stay_transitions(K, smoothing=0.05)
        moved = rng.random(T) < 0.6
        bel = forward_filter(z, moved, zbar=zbar, move=move, stay=stay)
        ref = naive_filter_by_paths(naive_observation_likelihood(z, zbar), moved, move, stay)
        np.testing.assert_allclose(bel, ref, rtol=1e-9, atol=1e-12)


def test_forward_filter_long_confident_sequence_is_stable():
    # thousands of confident, partly contradicting observations (as along a 200 m walk) and a
    # sticky Move matrix: no underflow, rows sum to 1, same as the log-space recursion
    rng = np.random.default_rng(5)
    T, K = 3000, 3
    truth = np.repeat(rng.integers(0, K, T // 50), 50)
    z = np.full((T, K), 1e-9)
    z[np.arange(T), truth] = 1.0
    flip = rng.random(T) < 0.15
    z[flip] = np.roll(z[flip], 1, axis=1)
    z /= z.sum(axis=1, keepdims=True)
    zbar = np.array([[0.94, 0.03, 0.03], [0.03, 0.93, 0.04], [0.2, 0.05, 0.75]])
    move = np.array([[0.986, 0.002, 0.012], [0.004, 0.977, 0.019], [0.26, 0.12, 0.62]])
    moved = np.ones(T, bool)
    bel = forward_filter(z, moved, zbar=zbar, move=move, stay=stay_transitions(K))
    assert np.all(np.isfinite(bel)) and np.all(bel > 0)
    np.testing.assert_allclose(bel.sum(axis=1), 1.0)
    ref = naive_log_forward(naive_observation_likelihood(z, zbar), moved, move, stay_transitions(K))
    np.testing.assert_allclose(bel, ref, rtol=1e-7, atol=1e-12)
    # and the filter does help here: isolated flips are corrected
    assert np.mean(bel.argmax(axis=1) == truth) > np.mean(z.argmax(axis=1) == truth) + 0.05


def test_forward_filter_smooths_a_single_wrong_observation():
    zbar = np.array([[0.8, 0.2], [0.2, 0.8]])
    move = np.array([[0.95, 0.05], [0.05, 0.95]])
    z = np.array([[0.8, 0.2]] * 5 + [[0.35, 0.65]] + [[0.8, 0.2]] * 3)
    bel = forward_filter(z, np.ones(len(z), bool), zbar=zbar, move=move, stay=stay_transitions(2))
    assert np.argmax(z[5]) == 1 and np.argmax(bel[5]) == 0
    assert np.all(np.argmax(bel, axis=1) == 0)


def test_actions_from_poses():
    xy = np.array([[0, 0], [0.3, 0], [0.32, 0.01], [0.32, 0.2]])
    np.testing.assert_array_equal(actions_from_poses(xy), [False, True, False, True])
    np.testing.assert_array_equal(actions_from_poses(xy, stay_below_m=0.25), [False, True, False, False])


def test_stay_transitions():
    s = stay_transitions(3, smoothing=0.03)
    np.testing.assert_allclose(s.sum(axis=1), 1.0)
    np.testing.assert_allclose(np.diag(s), 0.98)
    assert np.all(s > 0)


# --------------------------------------------------------------------------- Move matrix


def test_move_transitions_have_the_papers_structure():
    lab = rooms_corridor_doorways()
    counts = move_transition_counts(lab, resolution=0.05, n_classes=3, n_runs=6000, rng=1)
    assert counts.sum() == 6000
    # runs are at most 10 cells long and the doorway is 12 deep: room <-> corridor impossible
    assert counts[0, 1] == 0 and counts[1, 0] == 0
    assert counts[0, 2] > 0 and counts[2, 1] > 0
    T = transitions_from_counts(counts)
    np.testing.assert_allclose(T.sum(axis=1), 1.0)
    assert np.all(T > 0)
    assert T[0, 2] > T[0, 1]                                  # room -> doorway beats corridor
    assert np.all(np.diag(T) > T.max(axis=1, initial=0, where=~np.eye(3, dtype=bool)))
    assert T[2, 2] < T[0, 0]                                  # doorways are left quickly
    T2 = learn_move_transitions(lab, resolution=0.05, n_classes=3, n_runs=6000, rng=1)
    np.testing.assert_allclose(T2, T)


def test_move_transitions_errors():
    with pytest.raises(LabelError, match="no labelled cells"):
        move_transition_counts(np.full((5, 5), -1), resolution=0.05, n_classes=2, rng=0)
    tiny = np.full((5, 5), -1)
    tiny[2, 2] = 0  # one 5 cm cell: no 20 cm move fits
    with pytest.raises(LabelError, match="fit in the free space"):
        move_transition_counts(tiny, resolution=0.05, n_classes=1, n_runs=10, rng=0,
                               max_tries_per_run=5)


def test_segment_clear_against_dense_sampling():
    rng = np.random.default_rng(4)
    blocked = rng.random((12, 12)) < 0.12
    n_clear = 0
    for _ in range(3000):
        r0, c0 = rng.uniform(-0.4, 11.4, 2)
        r1, c1 = np.array([r0, c0]) + rng.uniform(-4, 4, 2)
        ok = _segment_clear(blocked, r0, c0, r1, c1)
        t = np.linspace(0, 1, 4001)
        rr = np.floor(r0 + t * (r1 - r0) + 0.5).astype(int)
        cc = np.floor(c0 + t * (c1 - c0) + 0.5).astype(int)
        inside = (rr >= 0) & (rr < 12) & (cc >= 0) & (cc < 12)
        dense_ok = bool(inside.all()) and not blocked[rr, cc].any()
        assert ok == dense_ok
        n_clear += ok
    assert 500 < n_clear < 2500  # both outcomes well represented
    # a segment through the exact corner between two diagonal walls is blocked
    b = np.zeros((2, 2), bool)
    b[0, 1] = b[1, 0] = True
    assert not _segment_clear(b, 0.0, 0.0, 1.0, 1.0)
    assert _segment_clear(np.zeros((2, 2), bool), 0.0, 0.0, 1.0, 1.0)
    assert not _segment_clear(np.zeros((2, 2), bool), 0.0, 0.0, 0.0, 1.6)  # leaves the map


# --------------------------------------------------------------------------- pose files


def _map():
    free = np.zeros((20, 30), bool)
    free[2:18, 2:28] = True
    free[10, 10] = False

    def to_cell(x, y):  # 0.1 m cells, origin at the bottom-left corner
        return 19 - int(math.floor(y / 0.1)), int(math.floor(x / 0.1))

    return free, to_cell


def test_read_poses_csv_ok(tmp_path):
    free, to_cell = _map()
    f = tmp_path / "p.csv"
    f.write_text("x,y,theta\n0.55,0.55,90\n\n# comment\n1.05,1.55,-45\n")
    xy, th = read_poses_csv(f, free=free, to_cell=to_cell)
    np.testing.assert_allclose(xy, [[0.55, 0.55], [1.05, 1.55]])
    np.testing.assert_allclose(th, [math.pi / 2, -math.pi / 4])
    f.write_text("0.55,0.55\n1.05,1.55\n")
    xy, th = read_poses_csv(f, free=free, to_cell=to_cell)
    assert th is None and xy.shape == (2, 2)


@pytest.mark.parametrize(
    "text, match",
    [
        ("x,y\n0.5,0.5\n0.5,abc\n", r"p\.csv:3: y 'abc' is not a number"),
        ("x,y\n0.5,nan\n", r"p\.csv:2: y is nan, must be a finite"),
        ("0.5,0.5\n0.5,0.5,3\n", r"p\.csv:2: expected 2 columns, found 3"),
        ("0.5\n", r"p\.csv:1: expected 2 or 3 columns"),
        ("x,y\n5.0,0.5\n", r"p\.csv:2: pose \(5, 0.5\) is outside the map"),
        ("x,y\n0.05,0.5\n", r"p\.csv:2: pose \(0.05, 0.5\) is in an occupied or unknown cell"),
        ("x,y\n1.05,0.95\n", r"p\.csv:2: pose \(1.05, 0.95\) is in an occupied"),
        ("a,b\n1,1\n", r"p\.csv:1: header must be"),
        ("x,y\n", r"p\.csv: no poses"),
    ],
)
def test_read_poses_csv_errors(tmp_path, text, match):
    free, to_cell = _map()
    f = tmp_path / "p.csv"
    f.write_text(text)
    with pytest.raises(TrajectoryError, match=match):
        read_poses_csv(f, free=free, to_cell=to_cell)


def test_write_poses_csv_round_trip(tmp_path):
    free, to_cell = _map()
    xy = np.array([[0.55, 0.55], [0.85, 0.55], [0.85, 0.95]])
    text = write_poses_csv(xy)
    assert text.splitlines()[0] == "x,y,theta"
    f = tmp_path / "t.csv"
    f.write_text(text)
    xy2, th = read_poses_csv(f, free=free, to_cell=to_cell)
    np.testing.assert_allclose(xy2, xy)
    np.testing.assert_allclose(np.rad2deg(th), [0, 90, 90])


# --------------------------------------------------------------------------- random walks


def test_random_trajectory_stays_free_with_steps_in_range():
    lab = rooms_corridor_doorways()
    free = lab >= 0
    res = 0.05

    def to_world(r, c):
        return (c + 0.5) * res, (free.shape[0] - r - 0.5) * res

    xy = random_trajectory(free, resolution=res, to_world=to_world, length_m=40.0, rng=3)
    steps = np.hypot(*np.diff(xy, axis=0).T)
    assert len(xy) >= 2 and steps.sum() >= 40.0
    assert np.all(steps >= 0.2 - 1e-9) and np.all(steps <= 0.5 + 1e-9)
    # every point of every segment (densely sampled) is in a free cell
    for a, b in zip(xy[:-1], xy[1:]):
        t = np.linspace(0, 1, 200)[:, None]
        p = a + t * (b - a)
        rows = np.floor(free.shape[0] - p[:, 1] / res).astype(int)
        cols = np.floor(p[:, 0] / res).astype(int)
        assert free[rows, cols].all()
    # reproducible with the same seed
    np.testing.assert_array_equal(
        xy, random_trajectory(free, resolution=res, to_world=to_world, length_m=40.0, rng=3)
    )


def test_random_trajectory_no_room():
    free = np.zeros((5, 5), bool)
    free[2, 2] = True
    with pytest.raises(TrajectoryError, match="could not walk"):
        random_trajectory(free, resolution=0.05, to_world=lambda r, c: (c, r), length_m=1.0,
                          rng=0, max_tries=3)
    with pytest.raises(TrajectoryError, match="no free cell"):
        random_trajectory(np.zeros((3, 3), bool), resolution=0.05, to_world=lambda r, c: (c, r),
                          length_m=1.0, rng=0)


def test_hmm_leaves_logs_unimported_until_a_moved_name_is_used():
    # Loading a model imports topomap.hmm for its HMM parts; topomap.logs (~15-20 ms) is no part
    # of a build, so the names that moved there are imported on first use only.
    import subprocess
    import sys

    code = (
        "import sys, topomap.hmm as h\n"
        "print('topomap.logs' in sys.modules)\n"
        "from topomap.hmm import LaserReading, parse_carmen, resample_scan\n"
        "import topomap.logs as logs\n"
        "print(LaserReading is logs.LaserReading, parse_carmen is logs.parse_carmen, resample_scan is logs.resample_scan)\n"
        "try:\n"
        "    h.no_such_name\n"
        "except AttributeError as exc:\n"
        "    print('AttributeError', exc)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert lines[0] == "False"
    assert lines[1] == "True True True"
    assert lines[2].startswith("AttributeError") and "no_such_name" in lines[2]
