"""Tests of topomap.evaluate on hand-made rasters whose scores are known."""

import numpy as np
import pytest

from topomap.errors import LabelError
from topomap.evaluate import label_rates, segmentation_scores


# --------------------------------------------------------------------------- label rates


def test_label_rates_hand_counted():
    truth = np.array([[0, 0, 1, -1], [1, 2, 2, -1]])
    pred = np.array([[0, 1, 1, 0], [1, -1, 2, 2]])
    s = label_rates(pred, truth, n_classes=3)
    # evaluated: 6 cells; correct: (0,0) (0,2) (1,0) (1,2) = 4; one truth cell predicted -1
    assert s.n_cells == 6 and s.n_unlabelled == 1
    assert s.rate == pytest.approx(4 / 6)
    np.testing.assert_array_equal(s.confusion, [[1, 1, 0], [0, 2, 0], [0, 0, 1]])
    np.testing.assert_allclose(s.recall, [0.5, 1.0, 0.5])
    np.testing.assert_array_equal(s.support, [2, 2, 2])
    text = s.format(["room", "corridor", "doorway"])
    assert "corridor" in text and "66.67%" in text and "(none)" in text
    lines = text.splitlines()
    assert lines[3].split()[:5] == ["doorway", "0", "0", "1", "1"]


def test_label_rates_absent_class_is_nan_and_perfect_is_one():
    truth = np.array([[0, 0, 1]])
    s = label_rates(truth.copy(), truth, n_classes=3)
    assert s.rate == 1.0
    assert np.isnan(s.recall[2]) and s.recall[0] == 1.0
    assert "-" in s.format(["a", "b", "c"]).splitlines()[3]


def test_label_rates_errors():
    with pytest.raises(LabelError, match="same size"):
        label_rates(np.zeros((2, 2), int), np.zeros((2, 3), int), n_classes=2)
    with pytest.raises(LabelError, match="outside -1..1"):
        label_rates(np.array([[2]]), np.array([[0]]), n_classes=2)
    with pytest.raises(LabelError, match="no labelled cells"):
        label_rates(np.array([[0]]), np.array([[-1]]), n_classes=2)
    with pytest.raises(LabelError, match="integer"):
        label_rates(np.array([[0.5]]), np.array([[0]]), n_classes=2)


# --------------------------------------------------------------------------- segmentation


def _two_rooms():
    """A 40 x 61 ground truth: two 20 x 30 rooms (600 px each) split by a dark line."""
    gt = np.zeros((40, 61), np.uint8)
    gt[10:30, 0:30] = 255
    gt[10:30, 31:61] = 255
    return gt


def test_perfect_segmentation_is_100_100():
    gt = _two_rooms()
    seg = np.zeros(gt.shape, np.int32)
    seg[10:30, 0:30] = 7
    seg[10:30, 31:61] = 3
    s = segmentation_scores(seg, gt)
    assert (s.recall, s.precision) == (100.0, 100.0)
    assert s.n_rooms == 2 and s.n_segments == 2
    np.testing.assert_array_equal(np.sort(s.segment_ids), [3, 7])


def test_one_segment_over_two_rooms_halves_precision():
    gt = _two_rooms()
    seg = np.zeros(gt.shape, np.int32)
    seg[10:30, 0:30] = 1
    seg[10:30, 31:61] = 1   # same id: one segment of 1200 px
    s = segmentation_scores(seg, gt)
    assert s.recall == pytest.approx(100.0)
    assert s.precision == pytest.approx(50.0)


def test_room_split_in_two_segments_halves_recall():
    gt = _two_rooms()
    seg = np.zeros(gt.shape, np.int32)
    seg[10:20, 0:30] = 1     # 300 px
    seg[20:30, 0:30] = 2     # 300 px
    seg[10:30, 31:61] = 3
    s = segmentation_scores(seg, gt)
    assert s.room_recall.tolist() == pytest.approx([50.0, 100.0])
    assert s.recall == pytest.approx(75.0)
    assert s.precision == pytest.approx(100.0)


def test_small_components_ignored_and_threshold():
    gt = _two_rooms()
    gt[0:5, 0:20] = 255      # 100 px room: not > 100, ignored
    gt[35:40, 0:20] = 250    # grey 250 is not > 250: not a room at all
    seg = np.zeros(gt.shape, np.int32)
    seg[10:30, 0:30] = 1
    seg[10:30, 31:61] = 2
    seg[0:5, 0:20] = 9       # a 100 px segment: ignored
    seg[35:40, 0:21] = 8     # 105 px segment over no room: precision 0 for it
    s = segmentation_scores(seg, gt)
    assert s.n_rooms == 2
    assert s.n_segments == 3
    assert s.recall == pytest.approx(100.0)
    assert s.precision == pytest.approx(200.0 / 3)


def test_eight_connectivity_of_rooms():
    # Two 11 x 11 blocks touching only at a corner are ONE 8-connected room (242 px).
    gt = np.zeros((30, 30), np.uint8)
    gt[0:11, 0:11] = 255
    gt[11:22, 11:22] = 255
    seg = np.zeros(gt.shape, np.int32)
    seg[0:11, 0:11] = 1
    seg[11:22, 11:22] = 2
    s = segmentation_scores(seg, gt)
    assert s.n_rooms == 1
    assert s.recall == pytest.approx(50.0)
    assert s.precision == pytest.approx(100.0)


def test_partial_overlap_numbers():
    gt = _two_rooms()
    seg = np.zeros(gt.shape, np.int32)
    seg[10:30, 0:45] = 1     # 900 px incl. the dark line column: 600 in room A, 280 in B
    seg[10:30, 45:61] = 2    # 320 px, all in room B
    s = segmentation_scores(seg, gt)
    # room A: best 600/600; room B (600 px): best max(280, 320)/600
    assert s.room_recall.tolist() == pytest.approx([100.0, 100.0 * 320 / 600])
    # segment 1: 600/900; segment 2: 320/320
    assert s.segment_precision.tolist() == pytest.approx([100.0 * 600 / 900, 100.0])


def test_no_segments_and_errors():
    gt = _two_rooms()
    s = segmentation_scores(np.zeros(gt.shape, np.int32), gt)
    assert s.recall == 0.0 and np.isnan(s.precision) and s.n_segments == 0
    with pytest.raises(LabelError, match="same size"):
        segmentation_scores(np.zeros((3, 3), int), gt)
    with pytest.raises(LabelError, match="no room"):
        segmentation_scores(np.zeros((5, 5), int), np.full((5, 5), 255, np.uint8))
