"""Tests of topomap.evaluate on hand-made rasters whose scores are known."""

import math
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
    assert s.mcc == pytest.approx(1.0)
    assert (s.room_iou, s.segment_iou) == pytest.approx((100.0, 100.0))
    np.testing.assert_array_equal(np.sort(s.segment_ids), [3, 7])


def test_one_segment_over_two_rooms_halves_precision():
    gt = _two_rooms()
    seg = np.zeros(gt.shape, np.int32)
    seg[10:30, 0:30] = 1
    seg[10:30, 31:61] = 1   # same id: one segment of 1200 px
    s = segmentation_scores(seg, gt)
    assert s.recall == pytest.approx(100.0)
    assert s.precision == pytest.approx(50.0)
    # MAORIS: N = 1200; the segment takes room A (tie, lower index): TP 600, FP 600, FN 0, TN 0,
    # so a zero factor and MCC 0; room B is left without a segment: 0. Mean 0.
    assert s.mcc == pytest.approx(0.0)
    # IoU: each room 600 / 1200 with the one segment; the segment's best is also 50 %
    assert s.room_best_iou.tolist() == pytest.approx([50.0, 50.0])
    assert (s.room_iou, s.segment_iou) == pytest.approx((50.0, 50.0))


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
    # MAORIS, N = 1200: segment 3 (largest overlap, 600) takes room B: MCC 1. Segment 1 (300,
    # before 2 on the tie) takes room A: TP 300, FP 0, FN 300, TN 600,
    # MCC = 300·600 / sqrt(300·600·600·900) = 1/√3. Segment 2 finds A taken: 0.
    assert s.mcc == pytest.approx((1.0 + 1.0 / math.sqrt(3.0)) / 3.0)
    # IoU: room A 300/600 with either half, room B 100 %; segments 50, 50, 100
    assert s.room_iou == pytest.approx(75.0)
    assert s.segment_best_iou.tolist() == pytest.approx([50.0, 50.0, 100.0])
    assert s.segment_iou == pytest.approx(200.0 / 3)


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
    # segment 8 has no pixel in any room: no part in MAORIS's MCC; its best IoU is 0
    assert s.mcc == pytest.approx(1.0)
    assert s.segment_iou == pytest.approx(200.0 / 3) and s.room_iou == pytest.approx(100.0)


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
    # MAORIS counts only the 1200 pixels in a room and a segment: |s1| = 880, |s2| = 320.
    # s1 takes A: TP 600, FP 280, FN 0, TN 320; s2 takes B: TP 320, FP 0, FN 280, TN 600.
    # Both: 600·320 / sqrt(880·600·600·320) = 192000 / sqrt(101376000000).
    assert s.mcc == pytest.approx(192000 / math.sqrt(101376000000))
    # IoU with whole sizes: s1–A 600/900, s1–B 280/1220, s2–B 320/600
    assert s.room_best_iou.tolist() == pytest.approx([100 * 600 / 900, 100 * 320 / 600])
    assert s.segment_best_iou.tolist() == pytest.approx([100 * 600 / 900, 100 * 320 / 600])
    assert (s.room_iou, s.segment_iou) == pytest.approx((60.0, 60.0))


def test_mcc_matching_is_one_to_one_and_a_zero_factor_scores_zero():
    # one room split 90/10 by two segments, the second room covered by the small segment too
    gt = _two_rooms()
    seg = np.zeros(gt.shape, np.int32)
    seg[10:28, 0:30] = 1     # 540 px of room A
    seg[28:30, 0:30] = 2     # 60 px of room A ...
    seg[10:30, 31:61] = 2    # ... and all 600 of room B: segment 2 = 660 px
    s = segmentation_scores(seg, gt)
    # N = 1200. Segment 2 (best overlap 600) takes B first: TP 600, FP 60, FN 0, TN 540,
    # MCC = 600·540 / sqrt(660·600·600·540). Segment 1 then takes A: TP 540, FP 0, FN 60,
    # TN 600, MCC = 540·600 / sqrt(540·600·600·660): the same.
    want = 600 * 540 / math.sqrt(660 * 600 * 600 * 540)
    assert s.mcc == pytest.approx(want)
    # one room, one segment equal to it: TN = 0, a zero factor, so 0 (sklearn's convention too)
    gt2 = np.zeros((20, 20), np.uint8)
    gt2[0:10, :] = 255       # room 1: 200 px
    gt2[10:20, :] = 200      # not a room: not counted
    seg2 = np.zeros(gt2.shape, np.int32)
    seg2[0:10, :] = 5
    assert segmentation_scores(seg2, gt2).mcc == pytest.approx(0.0)


def test_no_segments_and_errors():
    gt = _two_rooms()
    s = segmentation_scores(np.zeros(gt.shape, np.int32), gt)
    assert s.recall == 0.0 and np.isnan(s.precision) and s.n_segments == 0
    assert np.isnan(s.mcc) and s.room_iou == 0.0 and np.isnan(s.segment_iou)
    assert s.to_dict()["mcc"] is None
    with pytest.raises(LabelError, match="same size"):
        segmentation_scores(np.zeros((3, 3), int), gt)
    with pytest.raises(LabelError, match="no room"):
        segmentation_scores(np.zeros((5, 5), int), np.full((5, 5), 255, np.uint8))
