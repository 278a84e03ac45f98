"""adtrack_plus (adtrack.plus): our night additions, on real and synthetic sequences."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from test_redetect import _iou, occluded_sequence

import adtrack
from adtrack.config import PlusConfig, TrackerConfig
from adtrack.eval.darken import LOWLIGHT_PRESETS, darken_frame
from adtrack.eval.datasets import load_otb_sequence, read_frame
from adtrack.eval.metrics import score_sequence
from adtrack.plus import ADTrackPlus, frame_log_average, judge_dark, noise_sigma

from conftest import shared_path


def _real(name: str, frames: int | None = None) -> tuple[list[np.ndarray], np.ndarray]:
    """Frames and 0-based ground truth of a shared sequence (``DATASET/SEQ``)."""
    sequence = load_otb_sequence(shared_path("sequences", *name.split("/")))
    count = frames or len(sequence.frames)
    return [read_frame(p) for p in sequence.frames[:count]], sequence.ground_truth[:count]


def _track(tracker: adtrack.ADTrack, frames: list[np.ndarray], first_box) -> np.ndarray:
    boxes = [tracker.init(frames[0], first_box).box]
    boxes += [tracker.update(frame).box for frame in frames[1:]]
    return np.array(boxes)


def test_only_adtrack_plus_builds_the_plus_tracker():
    for name, config in adtrack.PRESETS.items():
        tracker = adtrack.create(name)
        assert isinstance(tracker, ADTrackPlus) == (name == "adtrack_plus"), name
        assert (config.plus is not None) == (name == "adtrack_plus"), name
    with pytest.raises(ValueError, match=r"TrackerConfig\.plus"):
        ADTrackPlus(TrackerConfig())


def test_bad_plus_settings_are_rejected():
    with pytest.raises(ValueError, match=r"PlusConfig\.illumination"):
        PlusConfig(illumination="daily")
    with pytest.raises(ValueError, match=r"PlusConfig\.bright_margin"):
        PlusConfig(bright_margin=0.5)
    with pytest.raises(TypeError, match=r"TrackerConfig\.plus"):
        TrackerConfig(plus="frame")
    with pytest.raises(ValueError, match="enhance must be 'always'"):
        adtrack.create("adtrack_plus", enhance="auto")
    with pytest.raises(ValueError, match="scale_model_min_area"):
        TrackerConfig(scale_model_min_area=1000.0)


def test_judge_dark_has_hysteresis():
    # threshold 0.1, bright again above 0.15
    assert judge_dark(0.09, was_dark=False, threshold=0.1, bright_margin=1.5)
    assert not judge_dark(0.16, was_dark=True, threshold=0.1, bright_margin=1.5)
    assert judge_dark(0.12, was_dark=True, threshold=0.1, bright_margin=1.5)
    assert not judge_dark(0.12, was_dark=False, threshold=0.1, bright_margin=1.5)


@pytest.mark.parametrize("level", [0, 30, 200])
def test_frame_log_average_of_a_uniform_frame(level):
    # exp(mean(log(0.001 + L))) of a constant L = level / 255 is 0.001 + L.
    frame = np.full((721, 1283, 3), level, dtype=np.uint8)
    assert frame_log_average(frame) == pytest.approx(0.001 + level / 255, rel=1e-9)


def test_per_frame_illumination_switches_when_the_frames_darken():
    # Biker (a day sequence) with its last 10 of 25 frames at a tenth of the light:
    # the judge calls them dark from the first dark frame on; the "sequence" variant
    # keeps the first frame's verdict, and the faithful tracker enhances throughout.
    frames, truth = _real("other/Biker", 25)
    darkened = frames[:15] + [(f.astype(np.float32) * 0.1).astype(np.uint8) for f in frames[15:]]
    assert frame_log_average(frames[0]) > 0.148 * 1.5 > 0.148 > frame_log_average(darkened[-1])
    plus = adtrack.create("adtrack_plus")
    _track(plus, darkened, truth[0])
    assert plus.dark_history == [False] * 15 + [True] * 10
    once = adtrack.create("adtrack_plus", plus=PlusConfig(illumination="sequence"))
    _track(once, darkened, truth[0])
    assert once.dark_history == [False] * 25
    faithful = adtrack.create("adtrack")
    _track(faithful, darkened, truth[0])
    assert faithful.is_dark  # "always" enhanced, bright first frame or not


def test_redetection_does_not_fire_on_a_recorded_sequence_where_adtrack_keeps_the_lock():
    # truck2: adtrack holds it (DP 1.0); the paper-threshold re-detection of adtrack_rd
    # declares a loss at frame 55 and drifts, adtrack_plus's hysteresis does not.
    frames, truth = _real("UAV123_10fps/truck2")
    cn = str(shared_path("cn", "CNnorm.npy"))
    plus = adtrack.create("adtrack_plus", cn_table=cn)
    ours = score_sequence(_track(plus, frames, truth[0]), truth)
    assert plus.loss_frames == []
    assert ours.dp == 1.0
    rd = adtrack.create("adtrack_rd", cn_table=cn)
    theirs = score_sequence(_track(rd, frames, truth[0]), truth)
    assert theirs.dp < 0.6


def test_adtrack_plus_reacquires_after_an_occlusion():
    # The square of test_redetect hides for 20 frames (the loss needs a count of 12
    # doubtful frames) and reappears 84 px away, beyond the search window: the faithful
    # tracker stays off it, adtrack_plus declares the loss while it is hidden and finds
    # it again.
    frames, truth = occluded_sequence(hidden=20)
    plus = adtrack.create("adtrack_plus")
    boxes = _track(plus, frames, truth[0])
    plain = _track(adtrack.create("adtrack"), frames, truth[0])
    assert plus.loss_frames and all(truth[i] is None for i in plus.loss_frames)
    last = range(len(frames) - 4, len(frames))
    assert all(_iou(plain[i], truth[i]) == 0.0 for i in last)
    assert all(_iou(boxes[i], truth[i]) > 0.5 for i in last)


def _shrinking_square(frames: int, first: float, last: float) -> tuple[list, np.ndarray]:
    """A textured square at the centre of a 160x120 dim frame, side ``first`` -> ``last`` px.

    The side shrinks geometrically (known scale change per frame); boxes are exact.
    """
    rng = np.random.default_rng(3)
    background = cv2.GaussianBlur(rng.integers(10, 60, (120, 160, 3)).astype(np.float32), (0, 0), 2)
    texture = cv2.GaussianBlur(rng.integers(0, 255, (64, 64, 3)).astype(np.float32), (0, 0), 1.5)
    texture = 100 + 1.4 * (texture - texture.mean())
    images, boxes = [], []
    for i in range(frames):
        side = max(round(first * (last / first) ** (i / (frames - 1))), 2)
        image = background + rng.normal(0, 2, background.shape)
        top, left = 60 - side // 2, 80 - side // 2
        image[top : top + side, left : left + side] = cv2.resize(
            texture, (side, side), interpolation=cv2.INTER_AREA
        )
        images.append(np.clip(image, 0, 255).astype(np.uint8))
        boxes.append((left, top, side, side))
    return images, np.array(boxes, dtype=float)


def test_adtrack_plus_scale_follows_a_shrinking_small_target():
    frames, truth = _shrinking_square(60, 16.0, 6.0)
    boxes = _track(adtrack.create("adtrack_plus"), frames, truth[0])
    sides = boxes[:, 2]
    # The box shrinks with the square (16 -> 6 px), never growing by more than a pixel
    # from one tenth of the sequence to the next.  DSST's scale lags a target shrinking
    # by 1.7 % a frame (its model learns at 2.3 % a frame): measured 9 px at the end, as
    # for adtrack; a scale that does not follow stays at 16.
    assert sides[-1] <= 10.0
    assert np.all(np.diff(sides[::6]) <= 1.0)


def test_plus_config_reaches_the_scale_model():
    tracker = adtrack.create("adtrack_plus")
    frames, truth = _shrinking_square(2, 10.0, 10.0)
    tracker.init(frames[0], truth[0])
    rows, cols = tracker._space.model_hw
    assert rows * cols >= 256 * 0.9  # a 10 x 10 target is upsampled to ~16 x 16 for the scale model
    faithful = adtrack.create("adtrack")
    faithful.init(frames[0], truth[0])
    assert faithful._space.model_hw == (10, 10)


@pytest.mark.parametrize("sigma", [2.0, 5.0])
def test_noise_sigma_of_white_noise(sigma):
    # Immerkaer's estimate of Gaussian white noise on a flat image is its sigma.
    rng = np.random.default_rng(0)
    image = np.clip(np.round(120 + rng.normal(0, sigma, (300, 300))), 0, 255).astype(np.uint8)
    assert noise_sigma(image) == pytest.approx(sigma, rel=0.05)
    assert noise_sigma(np.full((300, 300, 3), 77, np.uint8)) == 0.0


def test_only_noisy_dark_frames_are_blurred():
    # The recorded night sequence S1301 is dark but clean (JPEG, estimated noise under
    # 1 gray level): it is not blurred.  Its low-light version (--darken night:0 model)
    # is dark and noisy: it is.
    frames, truth = _real("UAVDT/S1301", 1)
    night = darken_frame(frames[0], LOWLIGHT_PRESETS["night"], seed=0, frame_index=0,
                         sequence="S1301")
    tracker = adtrack.create("adtrack_plus")
    for frame, blurred in ((frames[0], False), (night, True)):
        tracker.init(frame, truth[0])
        assert tracker.dark_history == [True]
        assert noise_sigma(frame) > 2.0 if blurred else noise_sigma(frame) < 1.0
        image = tracker._image(frame)
        assert (not np.array_equal(image, frame)) == blurred


def test_the_blur_follows_the_noise_the_features_see():
    # A dark gray frame with white noise of 4 gray levels.  A 20 x 20 px box has a 100 px
    # search window, upsampled to the 160 px template: the features see the frame's
    # noise (4 > 2) and the frame is blurred.  A 160 x 160 px box has an 800 px window,
    # area-averaged 5 times down: they see 4 / 5 = 0.8 < 2, no blur.
    rng = np.random.default_rng(1)
    frame = np.clip(np.round(20 + rng.normal(0, 4, (480, 640))), 0, 255).astype(np.uint8)
    assert noise_sigma(frame) == pytest.approx(4.0, rel=0.1)
    for side, blurred in ((20, True), (160, False)):
        tracker = adtrack.create("adtrack_plus")
        tracker.init(frame, (240, 160, side, side))
        assert tracker.dark_history == [True]
        assert tracker._scale == pytest.approx(side * 5 / 160)
        assert (not np.array_equal(tracker._image(frame), frame)) == blurred


def test_the_blur_decision_has_hysteresis_where_the_window_is_averaged():
    # A 64 px box: scale 2, the features see half the frame's noise.  The first frame is
    # blurred above 2 gray levels as seen; later ones change verdict only below 2 / 1.5 =
    # 1.33 or above 2 x 1.5 = 3, in between as the frame before: frame noise 8, 3.6, 2.0,
    # 3.6, 5.0, 6.4 (seen 4, 1.8, 1.0, 1.8, 2.5, 3.2) -> blurred, blurred, not, not, not,
    # blurred.  A 20 px box (scale 0.625, not averaged): no hysteresis, each frame by its
    # own noise: 4, 1.8, 1.0, 1.8, 2.5, 3.2 -> blurred, not, not, not, blurred, blurred.
    rng = np.random.default_rng(2)

    def dark(noise: float) -> np.ndarray:
        image = np.round(20 + rng.normal(0, noise, (240, 320)))
        return np.clip(image, 0, 255).astype(np.uint8)

    levels = (4.0, 1.8, 1.0, 1.8, 2.5, 3.2)
    for side, factor, blurred in ((64, 2.0, [True, True, False, False, False, True]),
                                  (20, 1.0, [True, False, False, False, True, True])):
        frames = [dark(factor * level) for level in levels]
        tracker = adtrack.create("adtrack_plus")
        tracker.init(frames[0], (160 - side / 2, 120 - side / 2, side, side))
        for frame in frames[1:]:
            tracker._image(frame)
        assert tracker.noisy_history == blurred, side
