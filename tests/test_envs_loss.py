"""Loss detection: status state machine and precision/recall scoring on hand-computed cases."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from envs.loss import (
    LossConfig,
    LossDetector,
    TrackStatus,
    frames_for,
    ground_truth_lost,
    score_loss_detection,
)

T, U, L = TrackStatus.TRACKING, TrackStatus.UNCERTAIN, TrackStatus.LOST
#: Round thresholds for hand computation.
CFG = LossConfig(uncertain_below=0.5, lost_below=0.3, lost_after_s=0.2, recover_above=0.5,
                 recover_after_s=0.2)


def test_frames_for_rounds_up_and_keeps_one_frame():
    assert frames_for(0.2, 0.04) == 5  # 0.2 / 0.04 is 5.000000000000001 in floats
    assert frames_for(0.5, 0.1) == 5
    assert frames_for(0.5, 0.3) == 2
    assert frames_for(0.0, 0.04) == 1


def test_detector_hand_computed_sequence():
    # 0.1 s frames: 0.2 s below 0.3 -> lost on the 2nd low frame; 2 frames >= 0.5 to recover.
    det = LossDetector(CFG, frame_period_s=0.1)
    conf = [1.0, 0.4, 0.2, 0.2, 0.2, 0.6, 0.6, 0.6, 0.45, 0.29]
    expected = [T, U, U, L, L, L, T, T, U, U]
    assert [det.update(c) for c in conf] == expected


def test_detector_low_run_is_reset_by_one_good_frame():
    det = LossDetector(replace(CFG, lost_after_s=0.3), frame_period_s=0.1)
    out = [det.update(c) for c in (0.1, 0.1, 0.35, 0.1, 0.1, 0.1)]
    assert out == [U, U, U, U, U, L]


def test_detector_recovery_needs_consecutive_frames():
    det = LossDetector(replace(CFG, lost_after_s=0.0, recover_after_s=0.3),
                       frame_period_s=0.1)
    out = [det.update(c) for c in (0.1, 0.9, 0.9, 0.2, 0.9, 0.9, 0.9)]
    assert out == [L, L, L, L, L, L, T]


def test_detector_nan_and_out_of_image_count_as_zero():
    det = LossDetector(CFG, frame_period_s=0.1)
    assert det.update(math.nan) == U
    assert det.update(0.9, in_image=False) == L
    det.reset()
    assert det.status == T
    assert det.update(0.9) == T


def test_status_parse_and_labels():
    assert TrackStatus.parse("lost") is L
    assert TrackStatus.parse(1) is U
    assert TrackStatus.parse(T) is T
    assert [s.label for s in TrackStatus] == ["tracking", "uncertain", "lost"]
    for bad in ("Lost", 3, True, None):
        with pytest.raises(ValueError, match="track status"):
            TrackStatus.parse(bad)


def test_ground_truth_lost_runs():
    iou = np.array([0.8, 0.05, 0.05, 0.05, 0.05, 0.05, 0.7, 0.0, 0.0, np.nan, 0.05, 0.09,
                    0.6, 0.02, 0.02])
    lost = ground_truth_lost(iou, 0.1)
    assert np.flatnonzero(lost).tolist() == [1, 2, 3, 4, 5, 7, 8, 9, 10, 11]
    # IoU exactly at the threshold is not a loss; 4 frames of 0.1 s are shorter than 0.5 s.
    assert not ground_truth_lost(np.full(8, 0.1), 0.1).any()
    assert not ground_truth_lost(np.full(4, 0.0), 0.1).any()
    assert ground_truth_lost(np.full(5, 0.0), 0.1).all()


def test_score_hand_computed():
    iou = np.array([0.8, 0.05, 0.05, 0.05, 0.05, 0.05, 0.7, 0.0, 0.0, np.nan, 0.05, 0.09,
                    0.6, 0.02, 0.02])
    statuses = [T, T, U, L, L, L, L, T, U, L, L, T, T, L, L]
    scores = score_loss_detection(statuses, iou, 0.1)
    # detected {3,4,5,6,9,10,13,14}; truly lost {1..5, 7..11}; hits {3,4,5,9,10}
    assert (scores.detected_frames, scores.lost_frames, scores.hit_frames) == (8, 10, 5)
    assert scores.precision == pytest.approx(5 / 8)
    assert scores.recall == pytest.approx(5 / 10)
    labels = [s.label for s in statuses]
    assert score_loss_detection(labels, iou, 0.1) == scores
    assert scores.to_dict()["precision"] == pytest.approx(0.625)


def test_score_undefined_ratios_are_none():
    never = score_loss_detection([T] * 6, np.full(6, 0.9), 0.1)
    assert never.precision is None and never.recall is None
    missed = score_loss_detection([T] * 6, np.zeros(6), 0.1)
    assert missed.precision is None and missed.recall == 0.0


def test_score_rejects_bad_input():
    with pytest.raises(ValueError, match="same length"):
        score_loss_detection([T, T], np.zeros(3), 0.1)
    with pytest.raises(ValueError, match="frame_period_s"):
        score_loss_detection([T], np.zeros(1), 0.0)


def test_config_validation_names_fields():
    with pytest.raises(ValueError, match=r"LossConfig\.lost_below must be at most "
                                         r"uncertain_below \(0\.55\), got 0\.7"):
        LossConfig(lost_below=0.7)
    with pytest.raises(ValueError, match=r"LossConfig\.recover_above"):
        LossConfig(recover_above=0.1)
    with pytest.raises(ValueError, match=r"LossConfig\.lost_after_s"):
        LossConfig(lost_after_s=-1.0)
    with pytest.raises(ValueError, match=r"unknown LossConfig key\(s\) \['lost_after'\]"):
        LossConfig.from_mapping({"lost_after": 0.1})
    assert LossConfig.from_mapping({"lost_after_s": 0.4}).lost_after_s == 0.4
