"""Tracker registry: detected OpenCV trackers, ADTrack presets, specs, the adapter."""

from __future__ import annotations

import importlib

import cv2
import numpy as np
import pytest
from test_eval_fixtures import moving_square

from adtrack.eval import trackers as tr
from adtrack.eval.metrics import center_error


def _adtrack_presets():
    try:
        module = importlib.import_module("adtrack")
        return list(module.PRESETS)
    except (ImportError, AttributeError):
        return None


def test_opencv_trackers_are_the_constructible_ones():
    names = tr.opencv_trackers()
    for kind in tr.OPENCV_KINDS:
        make = tr._opencv_constructor(kind)
        try:
            constructible = make is not None and make() is not None
        except cv2.error:
            constructible = False
        assert (f"cv2_{kind.lower()}" in names) == constructible


#: Detected trackers that do follow the synthetic square (legacy MOSSE and TLD lose it).
FOLLOWERS = {"cv2_csrt", "cv2_kcf", "cv2_mil"}


@pytest.mark.parametrize("name", sorted(tr.opencv_trackers()))
def test_opencv_tracker_runs_through_the_adapter(name):
    frames, gt = moving_square(15, size=(96, 128))
    tracker = tr.create_tracker(name)
    tracker.init(frames[0], tuple(gt[0]))
    results = [tracker.update(f) for f in frames[1:]]
    boxes = [r.box for r in results]
    assert all(len(b) == 4 and all(isinstance(v, float) for v in b) for b in boxes)
    assert all(r.confidence in (0.0, 1.0) for r in results)
    if name not in FOLLOWERS:
        return
    err = center_error(np.asarray(boxes), gt[1:])
    not_moving = center_error(np.repeat(gt[:1], len(boxes), axis=0), gt[1:])
    # the square moves 28 px right and 14 px down; a tracker follows it, far better
    # than standing still
    assert err.mean() < 0.5 * not_moving.mean()
    assert err[-1] < 16.0


def test_static_tracker_and_registry_contents():
    names = tr.available_trackers()
    assert "static" in names
    assert set(tr.opencv_trackers()) <= set(names)
    t = tr.create_tracker("static")
    t.init(np.zeros((4, 4, 3), np.uint8), (1, 2, 3, 4))
    assert t.update(np.zeros((4, 4, 3), np.uint8)).box == (1.0, 2.0, 3.0, 4.0)


def test_adtrack_presets_are_registered_when_available():
    presets = _adtrack_presets()
    if presets is None:
        pytest.skip("the adtrack package does not provide PRESETS yet")
    names = list(tr.available_trackers())
    assert names[: len(presets)] == presets


def test_module_spec_and_unknown_names():
    factory = tr.resolve_tracker("adtrack.eval.trackers:StaticTracker")
    assert isinstance(factory(), tr.StaticTracker)
    with pytest.raises(ValueError, match=r"unknown tracker 'nope'; available: .*static"):
        tr.resolve_tracker("nope")
    with pytest.raises(ValueError, match="cannot load tracker factory"):
        tr.resolve_tracker("adtrack.eval.trackers:Missing")
    with pytest.raises(ValueError, match="not callable"):
        tr.resolve_tracker("adtrack.eval.trackers:OPENCV_KINDS")


def test_adapter_refuses_missing_kinds():
    with pytest.raises(ValueError, match="has no NoSuch tracker"):
        tr.OpenCVTracker("NoSuch")


def _track_small_box(kind: str, width: int, height: int, queue) -> None:
    """Child process: track a width x height px blob moving 1 px right per frame (64 x 48)."""
    frames, boxes = [], []
    for i in range(12):
        frame = np.full((48, 64, 3), 20, np.uint8)
        frame[20:20 + height, 10 + i:10 + width + i] = 230
        frames.append(frame)
        boxes.append((10.0 + i, 20.0, float(width), float(height)))
    tracker = tr.OpenCVTracker(kind)
    tracker.init(frames[0], boxes[0])
    queue.put([tracker.update(f).box for f in frames[1:]])


@pytest.mark.parametrize("kind", sorted(tr.MIN_INIT_SIDE))
def test_small_boxes_start_instead_of_hanging(kind: str) -> None:
    # OpenCV 5.1's MIL and Boosting never return from init on a 5 x 2 box: the adapter
    # starts them on the box grown to MIN_INIT_SIDE and reports the box's own size.
    import multiprocessing

    if f"cv2_{kind.lower()}" not in tr.opencv_trackers():
        pytest.skip(f"this cv2 build has no {kind} tracker")
    # a box under the least side: 5 x 2 for MIL and Boosting, 1 x 1 for the others
    width, height = (5, 2) if tr.MIN_INIT_SIDE[kind] > 5 else (1, 1)
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    child = context.Process(target=_track_small_box, args=(kind, width, height, queue))
    child.start()
    child.join(120)
    if child.is_alive():
        child.kill()
        pytest.fail(f"{kind}: init or update did not return within 120 s")
    assert child.exitcode == 0
    boxes = queue.get(timeout=5)
    assert all(b[2:] == (width, height) for b in boxes)
    if kind == "MIL":  # it follows the blob: 11 px right over the frames
        assert abs(boxes[-1][0] - 21.0) < 3.0 and abs(boxes[-1][1] - 20.0) < 3.0


def test_grown_rectangle_stays_inside_the_image() -> None:
    assert tr._grown_rect((10, 20, 5, 2), 8, 64, 48) == (9, 17, 8, 8)
    assert tr._grown_rect((0, 0, 2, 2), 8, 64, 48) == (0, 0, 8, 8)
    assert tr._grown_rect((62, 46, 2, 2), 8, 64, 48) == (56, 40, 8, 8)
    assert tr._grown_rect((10, 20, 12, 2), 8, 64, 48) == (10, 17, 12, 8)
