"""The tracker on hostile input (issue 16, defects 2 and 3): featureless frames and boxes
that would make its cost unbounded.

See ``docs/bad_input.md`` (Tracker) and ``TrackerConfig`` (Limits).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import adtrack
from adtrack.tracker import limit_box, search_contrast
from envs.loss import LossConfig, LossDetector, TrackStatus

PRESETS = sorted(adtrack.PRESETS)
SHAPE = (240, 320)
BOX = (140.0, 100.0, 40.0, 30.0)


def textured(seed: int = 0, shape=SHAPE) -> np.ndarray:
    """A frame of smooth random texture (plenty of contrast everywhere)."""
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, size=(shape[0] // 8, shape[1] // 8, 3), dtype=np.uint8)
    return np.ascontiguousarray(np.repeat(np.repeat(small, 8, axis=0), 8, axis=1))


def inside(box: np.ndarray, shape=SHAPE) -> bool:
    """Whether the box overlaps or touches the image and its size is at most the image's."""
    x, y, w, h = box
    return (-w / 2 <= x + w / 2 <= shape[1] - 1 + w / 2
            and -h / 2 <= y + h / 2 <= shape[0] - 1 + h / 2
            and 0 < w <= shape[1] and 0 < h <= shape[0])


# ----------------------------------------------------------- defect 2: no signal


@pytest.mark.parametrize("value", [0, 255])
@pytest.mark.parametrize("name", PRESETS)
def test_a_featureless_frame_holds_the_box_with_confidence_zero(name, value):
    frame = textured()
    tracker = adtrack.create(name)
    start = tracker.init(frame, BOX).box
    blank = np.full_like(frame, value)
    for _ in range(20):
        result = tracker.update(blank)
        np.testing.assert_array_equal(result.box, start)
        assert result.confidence == 0.0


@pytest.mark.parametrize("name", PRESETS)
def test_a_featureless_frame_is_not_learnt(name):
    """After blank frames the tracker answers a real frame exactly as if they had not been."""
    frames = [textured(0), textured(0)]
    reference = adtrack.create(name)
    reference.init(frames[0], BOX)
    expected = reference.update(frames[1])

    tracker = adtrack.create(name)
    tracker.init(frames[0], BOX)
    for value in (0, 255, 0):
        tracker.update(np.full_like(frames[0], value))
    result = tracker.update(frames[1])
    np.testing.assert_array_equal(result.box, expected.box)
    assert result.confidence == expected.confidence
    np.testing.assert_array_equal(result.response, expected.response)


def test_a_featureless_frame_reads_as_lost():
    tracker = adtrack.create("adtrack")
    tracker.init(textured(), BOX)
    detector = LossDetector(LossConfig(), frame_period_s=0.1)
    statuses = [detector.update(tracker.update(np.zeros((*SHAPE, 3), np.uint8)).confidence)
                for _ in range(5)]
    assert statuses[-1] is TrackStatus.LOST


@pytest.mark.parametrize("name", PRESETS)
def test_alternating_black_and_normal_frames_stay_in_the_image(name):
    frame = textured()
    tracker = adtrack.create(name)
    tracker.init(frame, BOX)
    black = np.zeros_like(frame)
    for i in range(30):
        result = tracker.update(black if i % 2 else frame)
        assert inside(result.box), (i, result.box)
        if i % 2:
            assert result.confidence == 0.0


def test_no_signal_in_the_search_window_only():
    """A frame with texture elsewhere but none around the target is also held, confidence 0."""
    frame = textured()
    tracker = adtrack.create("adtrack")
    start = tracker.init(frame, BOX).box
    hole = frame.copy()
    hole[:, 40:280] = 17  # the search window (5 x the box, ~173 px) is inside
    result = tracker.update(hole)
    np.testing.assert_array_equal(result.box, start)
    assert result.confidence == 0.0


@pytest.mark.parametrize("name", ["adtrack", "adtrack_rd"])
def test_the_box_centre_never_leaves_the_image(name):
    """On unrelated noise frames the peak jumps anywhere; the box is kept touching the image."""
    rng = np.random.default_rng(1)
    tracker = adtrack.create(name)
    tracker.init(textured(), (0.0, 0.0, 40.0, 30.0))
    for _ in range(25):
        result = tracker.update(rng.integers(0, 256, size=(*SHAPE, 3), dtype=np.uint8))
        assert inside(result.box), result.box


def test_the_contrast_check_can_be_disabled_and_is_validated():
    with pytest.raises(ValueError, match="min_search_contrast"):
        adtrack.create("adtrack", min_search_contrast=-1.0)
    tracker = adtrack.create("adtrack", min_search_contrast=0.0)
    tracker.init(textured(), BOX)
    assert tracker.update(np.zeros((*SHAPE, 3), np.uint8)).confidence != 0.0


def test_search_contrast_reads_a_bounded_grid():
    image = np.zeros((50, 60), np.uint8)
    image[10, 10] = 255
    assert search_contrast(image, np.array([25.0, 30.0]), np.array([10, 10])) == 0.0
    huge = np.array([10**6, 10**6])
    assert search_contrast(textured()[:, :, 0], np.array([120.0, 160.0]), huge) > 10


# ------------------------------------------------------------ defect 3: box limits


@pytest.mark.parametrize("side", [0.1, 0.01, 0.999])
def test_a_box_under_one_pixel_is_refused_naming_the_limit(side):
    tracker = adtrack.create("adtrack")
    with pytest.raises(ValueError, match=rf"min_box_side = 1 px, got w={side:g}, h={side:g}"):
        tracker.init(textured(), (100.0, 100.0, side, side))


def test_a_one_pixel_box_keeps_the_search_window_at_the_template_size():
    tracker = adtrack.create("adtrack")
    tracker.init(textured(), (100.0, 100.0, 1.0, 1.5))
    assert tracker._geo.patch_hw[0] <= tracker.config.template_size
    tracker.update(textured())


def leaving_target(cx: float, cy: float, side: float, rng, shape=(120, 160)) -> np.ndarray:
    """A noisy dark frame with a yellow (2 side) x (1.4 side) target centred at (cx, cy) px."""
    frame = rng.normal(30.0, 8.0, (*shape, 3)).clip(0, 255)
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]]
    frame[(abs(cols - cx) < side) & (abs(rows - cy) < 0.7 * side)] = (200, 180, 60)
    return frame.astype(np.uint8)


@pytest.mark.parametrize("name", PRESETS)
def test_a_shrinking_target_that_leaves_the_image_keeps_the_box_touching_it(name):
    """The clamp holds after the scale update: a box that shrinks at the border would
    otherwise end beyond it (adtrack: x = -8.5 with w = 8 on frame 25, before the fix).
    """
    rng = np.random.default_rng(0)
    cx, cy, side = 40.0, 60.0, 8.0
    tracker = adtrack.create(name)
    tracker.init(leaving_target(cx, cy, side, rng),
                 (cx - side, cy - 0.7 * side, 2 * side, 1.4 * side))
    for _ in range(40):
        cx, side = cx - 2.0, max(2.0, 0.97 * side)  # out of the image at about frame 25
        box = tracker.update(leaving_target(cx, cy, side, rng)).box
        assert inside(box, shape=(120, 160)), box


def test_a_box_larger_than_the_image_is_cut_to_the_image():
    np.testing.assert_array_equal(
        limit_box(np.array([100.0, 100.0, 5000.0, 5000.0]), SHAPE, 1.0), [100, 100, 220, 140]
    )
    np.testing.assert_array_equal(
        limit_box(np.array([-2000.0, -10.0, 5000.0, 60.0]), SHAPE, 1.0), [0, -10, 320, 60]
    )
    ordinary = np.array([290.0, -5.0, 40.0, 30.0])  # partly outside, centre inside: kept
    np.testing.assert_array_equal(limit_box(ordinary, SHAPE, 1.0), ordinary)
    with pytest.raises(ValueError, match="min_box_side"):
        limit_box(np.array([-4999.5, 0.0, 5000.0, 50.0]), SHAPE, 1.0)


@pytest.mark.parametrize("box", [
    (100.0, 100.0, 5000.0, 5000.0), (-2000.0, -2000.0, 5000.0, 5000.0),
    (0.0, 0.0, 320.0, 240.0), (100.0, 100.0, 1.0, 1.0),
])
def test_per_frame_time_is_bounded_whatever_the_box(box):
    frame = textured()
    tracker = adtrack.create("adtrack")
    tracker.init(frame, box)  # warm-up of compiled kernels is not what is measured
    start = time.perf_counter()
    tracker = adtrack.create("adtrack")
    result = tracker.init(frame, box)
    assert inside(result.box)
    for seed in (0, 1, 0):
        result = tracker.update(textured(seed))
        assert inside(result.box), result.box
    assert time.perf_counter() - start < 5.0
