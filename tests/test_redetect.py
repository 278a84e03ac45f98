"""Opt-in re-detection (adtrack.redetect): the state machine, the tiling, and re-acquisition."""

from __future__ import annotations

import numpy as np
import pytest

import adtrack
from adtrack.config import TrackerConfig
from adtrack.redetect import Candidate, Redetector, Verdict, tile_centres

FRAME_HW = (120, 160)
TARGET = 16  # side of the square target, px
BEFORE, HIDDEN, AFTER = 25, 10, 12  # frames visible (> redetect_memory), hidden, visible again
START = np.array([60, 40])  # target centre (row, col) before the occlusion, px
MOVED = np.array([60, 124])  # ... after it: 84 px to the right


def _box(centre: np.ndarray) -> np.ndarray:
    return np.array([centre[1] - TARGET / 2, centre[0] - TARGET / 2, TARGET, TARGET], float)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    x1, y1 = max(a[0], b[0]), max(a[1], b[1])
    x2, y2 = min(a[0] + a[2], b[0] + b[2]), min(a[1] + a[3], b[1] + b[3])
    inter = max(x2 - x1, 0.0) * max(y2 - y1, 0.0)
    return inter / (a[2] * a[3] + b[2] * b[3] - inter)


def occluded_sequence(hidden: int = HIDDEN) -> tuple[list[np.ndarray], list[np.ndarray | None]]:
    """Frames and true boxes (None while hidden) of a textured square on a dim background.

    The square sits at ``START`` for ``BEFORE`` frames, is replaced by a uniform
    patch for ``hidden`` frames and reappears at ``MOVED``, 84 px away: beyond the
    tracker's search window (5 target sides = 80 px, so at most 40 px from its centre).
    """
    rng = np.random.default_rng(7)
    background = rng.integers(20, 50, size=(*FRAME_HW, 3)).astype(np.float64)
    yy, xx = np.mgrid[0:TARGET, 0:TARGET]
    checker = ((yy // 4 + xx // 4) % 2).astype(np.float64)
    target = np.stack([60 + 180 * checker, 40 + 120 * (1 - checker), 30 + 60 * checker], axis=2)
    frames, truth = [], []
    for i in range(BEFORE + hidden + AFTER):
        frame = background + rng.normal(0, 3, size=background.shape)
        centre = START if i < BEFORE + hidden else MOVED
        r0, c0 = centre - TARGET // 2
        if BEFORE <= i < BEFORE + hidden:
            frame[r0 : r0 + TARGET, c0 : c0 + TARGET] = 35.0
            truth.append(None)
        else:
            frame[r0 : r0 + TARGET, c0 : c0 + TARGET] = target
            truth.append(_box(centre))
        frames.append(np.clip(np.round(frame), 0, 255).astype(np.uint8))
    return frames, truth


def _track(tracker: adtrack.ADTrack) -> list[adtrack.TrackResult]:
    frames, truth = occluded_sequence()
    tracker.init(frames[0], truth[0])
    return [tracker.update(frame) for frame in frames[1:]]


def test_plain_tracker_does_not_reacquire_but_redetection_does():
    truth = occluded_sequence()[1][1:]
    plain = _track(adtrack.create("adtrack"))
    found = _track(adtrack.create("adtrack_rd"))
    last = range(len(truth) - 4, len(truth))
    assert all(_iou(plain[i].box, truth[i]) == 0.0 for i in last)
    assert all(_iou(found[i].box, truth[i]) > 0.5 for i in last)
    # From the third hidden frame (redetect_after = 3) the re-detecting tracker holds
    # the box where the target was last seen and says it found nothing; it is back on
    # the first frame the target shows again.
    hidden = [i for i, box in enumerate(truth) if box is None]
    assert all(_iou(found[i].box, _box(START)) == 1.0 for i in hidden[2:])
    assert all(found[i].confidence == 0.0 for i in hidden[3:])
    assert _iou(found[hidden[-1] + 1].box, truth[hidden[-1] + 1]) > 0.5


def test_redetection_that_never_triggers_changes_nothing():
    plain = _track(adtrack.create("adtrack"))
    idle = _track(adtrack.create("adtrack", redetect=True, redetect_below=0.0,
                                 redetect_accept=0.0))
    for a, b in zip(plain, idle, strict=True):
        np.testing.assert_array_equal(a.box, b.box)
        assert (a.score, a.psr, a.apce, a.confidence) == (b.score, b.psr, b.apce, b.confidence)


def test_presets_keep_redetection_off_except_adtrack_rd():
    # adtrack_plus (ours, not a faithful preset) has its own thresholds (test_adtrack_plus).
    redetecting = [name for name, cfg in adtrack.PRESETS.items() if cfg.redetect]
    assert redetecting == ["adtrack_rd", "adtrack_plus"]
    assert adtrack.PRESETS["adtrack_rd"] == TrackerConfig(redetect=True)


def test_tile_centres_cover_the_frame_at_half_window_steps():
    centres = tile_centres((120, 160), np.array([80.0, 80.0]))
    # ceil(2 * 120 / 80) = 3 rows at 20, 60, 100; ceil(2 * 160 / 80) = 4 columns at 20..140.
    rows = sorted({float(c[0]) for c in centres})
    cols = sorted({float(c[1]) for c in centres})
    assert rows == [20.0, 60.0, 100.0]
    assert cols == [20.0, 60.0, 100.0, 140.0]
    assert len(centres) == 12
    assert [float(v) for v in tile_centres((10, 10), np.array([80.0, 80.0]))[0]] == [5.0, 5.0]


def _redetector(**overrides) -> Redetector:
    settings = dict(redetect=True, redetect_below=0.7, redetect_after=3, redetect_accept=0.8,
                    redetect_confirm=2, redetect_max_windows=4, redetect_memory=1)
    cfg = TrackerConfig(**{**settings, **overrides})
    return Redetector(cfg, np.array([50.0, 60.0]), 1.5)


def test_redetector_declares_a_loss_after_consecutive_doubtful_frames():
    red = _redetector(redetect_memory=2)
    for psr in (5.0, 35.0):  # warming up: reliable whatever the PSR
        assert red.judge(psr) is Verdict.RELIABLE
        red.remember(np.array([50.0, 60.0]), 1.5, psr)
    assert red.reference_psr == 20.0
    assert red.judge(14.0) is Verdict.RELIABLE  # 14 >= 0.7 * 20
    assert red.judge(13.9) is Verdict.DOUBTFUL
    assert red.judge(14.0) is Verdict.RELIABLE  # the run is broken
    assert [red.judge(5.0) for _ in range(3)] == [Verdict.DOUBTFUL, Verdict.DOUBTFUL,
                                                   Verdict.LOST]
    assert red.searching


def test_redetector_reference_is_a_mean_then_an_exponential_mean():
    red = _redetector(redetect_memory=4)
    for psr in (10.0, 20.0, 30.0, 40.0):
        red.remember(np.zeros(2), 1.0, psr)
    assert red.reference_psr == pytest.approx(25.0)  # plain mean of the first four
    red.remember(np.zeros(2), 1.0, 5.0)
    assert red.reference_psr == pytest.approx(25.0 * 0.75 + 5.0 * 0.25)
    assert red.accept_psr == pytest.approx(0.8 * 20.0)


def test_redetector_windows_cycle_through_the_tiling():
    red = _redetector()
    red.remember(np.array([50.0, 60.0]), 1.5, 20.0)
    red.start_search((120, 160), np.array([80.0, 80.0]))  # 12 tiles
    first = red.windows()
    assert len(first) == 4
    np.testing.assert_array_equal(first[0], [50.0, 60.0])
    np.testing.assert_array_equal(first[1], [20.0, 20.0])
    red.observe(Candidate(np.array([70.0, 100.0]), 3.0), np.array([10.0, 10.0]))
    second = red.windows()  # reliable position, last candidate, then tiles 4 and 5
    np.testing.assert_array_equal(second[1], [70.0, 100.0])
    np.testing.assert_array_equal(second[2], [20.0, 140.0])
    np.testing.assert_array_equal(second[3], [60.0, 20.0])


def test_redetector_confirms_only_nearby_good_candidates_in_a_row():
    red = _redetector()
    red.remember(np.array([50.0, 60.0]), 1.5, 20.0)
    red.start_search((120, 160), np.array([80.0, 80.0]))
    size = np.array([10.0, 12.0])
    good = 16.0  # = accept_psr
    assert not red.observe(Candidate(np.array([30.0, 30.0]), good), size)
    assert not red.observe(Candidate(np.array([30.0, 50.0]), good), size)  # 20 px away
    assert not red.observe(Candidate(np.array([30.0, 55.0]), 15.9), size)  # not good
    assert not red.observe(Candidate(np.array([30.0, 55.0]), good), size)
    assert red.observe(Candidate(np.array([36.0, 50.0]), good), size)  # 7.8 px <= 12
    assert not red.searching
    np.testing.assert_array_equal(red.reliable_pos, [36.0, 50.0])


@pytest.mark.parametrize(
    ("field", "value"),
    [("redetect", 1), ("redetect_below", -0.1), ("redetect_after", 0),
     ("redetect_max_windows", 1), ("redetect_memory", 0), ("redetect_accept", 0.5)],
)
def test_invalid_redetection_settings_are_rejected(field, value):
    with pytest.raises((TypeError, ValueError), match=field):
        TrackerConfig(**{field: value})
