"""Bring your own tracker.

The protocol, tracker specs, adapters, confidence calibration, faulty plugins in the
closed loop, and the normalised precision of metrics.json.
"""

from __future__ import annotations

import builtins
import csv
import dataclasses
import logging
import math
import types
from importlib import metadata
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from test_eval_fixtures import moving_square

import adtrack
from adtrack import interface
from adtrack.eval import trackers as tr
from adtrack.eval.metrics import center_error
from envs.loss import LossConfig, LossDetector, TrackStatus
from scenarios.metrics import summarise
from scenarios.records import FrameRecord
from scenarios.runner import RunOptions, run
from scenarios.schema import ScenarioError, SuccessSection, scenario_from_mapping

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = "examples.my_tracker:make"


@pytest.fixture
def in_checkout(monkeypatch: pytest.MonkeyPatch) -> None:
    """Run from the checkout, where ``examples.my_tracker`` is importable."""
    monkeypatch.chdir(ROOT)


def _follows_square(spec: str, **overrides: object) -> tuple[object, list[object]]:
    """Track the synthetic moving square; return the init result and the update results."""
    frames, gt = moving_square(15, size=(96, 128))
    tracker = interface.create_tracker(spec, **overrides)
    assert isinstance(tracker, interface.Tracker)
    first = tracker.init(frames[0], tuple(float(v) for v in gt[0]))
    results = [tracker.update(f) for f in frames[1:]]
    boxes = np.array([r.box for r in results], dtype=np.float64)
    # the square moves 28 px right and 14 px down: a tracker follows it, far better than
    # standing still
    err = center_error(boxes, gt[1:])
    standing = center_error(np.repeat(gt[:1], len(boxes), axis=0), gt[1:])
    assert err.mean() < 0.5 * standing.mean() and err[-1] < 16.0, (spec, err)
    return first, results


def _conforms(result: object) -> None:
    box = tuple(result.box)
    assert len(box) == 4 and all(isinstance(float(v), float) for v in box)
    assert isinstance(result.confidence, float)


# ----------------------------------------------------------------------------- protocol


@pytest.mark.usefixtures("in_checkout")
@pytest.mark.parametrize("spec", ["adtrack", "cv2_mil", EXAMPLE])
def test_trackers_follow_the_protocol(spec: str) -> None:
    first, results = _follows_square(spec)
    for result in (first, *results):
        _conforms(result)
    assert all(math.isfinite(r.confidence) for r in results)


def test_static_baseline_follows_the_protocol() -> None:
    tracker = interface.create_tracker("static")
    first = tracker.init(np.zeros((8, 8, 3), np.uint8), (1, 2, 3, 4))
    later = tracker.update(np.zeros((8, 8, 3), np.uint8))
    assert first.box == later.box == (1.0, 2.0, 3.0, 4.0)
    assert (first.confidence, later.confidence) == (1.0, 0.0)
    assert interface.confidence_level(tracker) == 1.0


def test_declared_confidence_levels() -> None:
    assert interface.confidence_level(adtrack.create("bacf")) == 1.0
    assert interface.confidence_level(tr.OpenCVTracker("MIL")) == 1.0
    assert interface.confidence_level(object()) is None
    with pytest.raises(ValueError, match="confidence_level must be a finite number > 0"):
        interface.confidence_level(types.SimpleNamespace(confidence_level=math.nan))


def test_dlib_adapter() -> None:
    pytest.importorskip("dlib")
    first, results = _follows_square("dlib")
    assert first.box == tuple(float(v) for v in moving_square(1, size=(96, 128))[1][0])
    assert math.isnan(first.confidence)
    # dlib's update returns the PSR of its response: well above its ~7 loss level here
    assert min(r.confidence for r in results) > 7.0
    assert all(r.score == r.confidence for r in results)
    assert interface.confidence_level(interface.create_tracker("dlib")) is None


def test_dlib_missing_names_the_package(monkeypatch: pytest.MonkeyPatch) -> None:
    real = builtins.__import__

    def no_dlib(name: str, *args: object, **kwargs: object) -> object:
        if name == "dlib":
            raise ImportError("No module named 'dlib'")
        return real(name, *args, **kwargs)

    monkeypatch.setitem(__import__("sys").modules, "dlib", None)
    monkeypatch.setattr(builtins, "__import__", no_dlib)
    with pytest.raises(ImportError, match="pip install dlib"):
        interface.create_tracker("dlib")


def test_opencv_contrib_kinds_name_the_package() -> None:
    if "cv2_csrt" in tr.opencv_trackers():
        pytest.skip("this cv2 build has CSRT (opencv-contrib)")
    with pytest.raises(ValueError, match="install opencv-contrib-python-headless"):
        interface.create_tracker("cv2_csrt")


def test_opencv_model_file_trackers_are_refused_clearly() -> None:
    if "cv2_nano" in tr.opencv_trackers():
        pytest.skip("this cv2 build constructs Nano without model files")
    with pytest.raises(ValueError, match=r"needs model files|has no Nano"):
        interface.create_tracker("cv2_nano")


def test_opencv_csrt_through_the_adapter() -> None:
    if "cv2_csrt" not in tr.opencv_trackers():
        pytest.skip("CSRT needs opencv-contrib-python-headless")
    _follows_square("cv2_csrt")


# ----------------------------------------------------------------------------- specs


def test_preset_spec_takes_config_overrides() -> None:
    tracker = interface.create_tracker("bacf", learning_rate=0.02)
    assert isinstance(tracker, adtrack.ADTrack)
    assert tracker.config == dataclasses.replace(adtrack.PRESETS["bacf"], learning_rate=0.02)
    with pytest.raises(ValueError, match="unknown TrackerConfig field"):
        interface.create_tracker("bacf", no_such_field=1)


@pytest.mark.usefixtures("in_checkout")
def test_module_factory_spec_takes_keyword_options() -> None:
    tracker = interface.create_tracker(EXAMPLE, learning_rate=0.5, search_scale=3.0)
    assert (tracker.learning_rate, tracker.search_scale) == (0.5, 3.0)
    with pytest.raises(ValueError, match=r"rejected its options \['bogus'\]"):
        interface.create_tracker(EXAMPLE, bogus=1)


class _EntryPoint:
    def __init__(self, name: str, value: str, target: object) -> None:
        self.name, self.value, self._target = name, value, target

    def load(self) -> object:
        if isinstance(self._target, Exception):
            raise self._target
        return self._target


def test_entry_point_plugins(monkeypatch: pytest.MonkeyPatch) -> None:
    installed = [
        _EntryPoint("fake_static", "fake_pkg:make", tr.StaticTracker),
        _EntryPoint("broken", "broken_pkg:make", ModuleNotFoundError("No module named 'x'")),
    ]

    def entry_points(*, group: str) -> list[_EntryPoint]:
        assert group == interface.ENTRY_POINT_GROUP == "adtrack.trackers"
        return installed

    monkeypatch.setattr(metadata, "entry_points", entry_points)
    assert interface.plugin_names() == ["broken", "fake_static"]
    assert isinstance(interface.create_tracker("fake_static"), tr.StaticTracker)
    assert interface.check_spec("fake_static") == "fake_static"
    assert "fake_static" in tr.available_trackers()
    with pytest.raises(ValueError,
                       match=r"cannot load tracker plugin 'broken' \(broken_pkg:make\)"):
        interface.resolve_tracker("broken")


@pytest.mark.parametrize(("spec", "message"), [
    ("nope", r"unknown tracker 'nope'; available: adtrack, .*static"),
    ("", "non-empty string"),
    (" adtrack", "non-empty string without surrounding spaces"),
    (3, "non-empty string"),
    ("examples.my_tracker:", "module:factory with dotted Python names"),
    ("path/to/file.py:make", "module:factory with dotted Python names"),
    ("no_such_module_xyz:make", r"cannot load tracker factory 'no_such_module_xyz:make'"),
    ("adtrack.eval.trackers:Missing", "cannot load tracker factory"),
    ("adtrack.eval.trackers:OPENCV_KINDS", "is not callable"),
])
def test_bad_specs_are_value_errors_naming_the_spec(spec: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        interface.resolve_tracker(spec)  # type: ignore[arg-type]


def test_factory_returning_no_tracker() -> None:
    with pytest.raises(ValueError, match="returned Fraction, which has no init"):
        interface.create_tracker("fractions:Fraction")


def test_scenario_tracker_key_takes_specs() -> None:
    def scenario(tracker: dict) -> object:
        return scenario_from_mapping({"description": "specs", "tracker": tracker}, name="t")

    plugin = scenario({"preset": EXAMPLE, "options": {"learning_rate": 0.3}})
    assert plugin.tracker.preset == EXAMPLE and plugin.tracker_config() is None
    assert plugin.loop_config().tracker_overrides == (("learning_rate", 0.3),)
    assert scenario({"preset": "bacf", "learning_rate": 0.02}).tracker_config().learning_rate \
        == 0.02
    with pytest.raises(ScenarioError, match=r"tracker\.preset: got 'nope'"):
        scenario({"preset": "nope"})
    with pytest.raises(ScenarioError, match=r"tracker\.learning_rate: a TrackerConfig override"):
        scenario({"preset": EXAMPLE, "learning_rate": 0.02})
    with pytest.raises(ScenarioError, match=r"tracker\.options: options for the preset"):
        scenario({"preset": "bacf", "options": {"x": 1}})


def test_tracker_options_of_a_run() -> None:
    from scenarios.runner import configured_scenario

    plugin = configured_scenario(RunOptions(tracker=EXAMPLE, tracker_options={"search_scale": 3}))
    assert plugin.loop_config().tracker_overrides == (("search_scale", 3),)
    preset = configured_scenario(RunOptions(tracker="bacf",
                                            tracker_options={"learning_rate": 0.02}))
    assert preset.tracker_config() == dataclasses.replace(adtrack.PRESETS["bacf"],
                                                          learning_rate=0.02)
    with pytest.raises(ScenarioError, match=r"tracker\.no_such_field: unknown key"):
        configured_scenario(RunOptions(tracker="bacf", tracker_options={"no_such_field": 1}))


def test_command_line_specs() -> None:
    from scenarios.sweep import parse_trackers

    assert parse_trackers(f"adtrack,{EXAMPLE}") == ("adtrack", EXAMPLE)
    with pytest.raises(ValueError, match="unknown tracker 'kcf'"):
        parse_trackers("adtrack,kcf")
    assert RunOptions(tracker=EXAMPLE).tracker == EXAMPLE


# ----------------------------------------------------------------------------- calibration


def _statuses(detector: LossDetector, values: list[float]) -> list[TrackStatus]:
    return [detector.update(v) for v in values]


def test_declared_level_scales_the_thresholds() -> None:
    rng = np.random.default_rng(0)
    values = rng.uniform(0.0, 1.2, 200).tolist()
    raw = LossDetector(LossConfig(), 0.04)
    scaled = LossDetector(LossConfig(), 0.04)
    scaled.reset(level=8.0)  # a power of two: c * 8 / 8 == c exactly
    assert _statuses(raw, values) == _statuses(scaled, [8.0 * v for v in values])
    assert scaled.calibration() == {"level": 8.0, "declared": True, "frames": 0, "spread": None,
                                    "sigma": None}


def test_calibrated_level_is_the_median_of_the_first_frames() -> None:
    # 25 Hz: LOST after 0.3 s = 8 frames below 0.4 x level, recovery after 0.2 s = 5 frames
    detector = LossDetector(LossConfig(calibration_frames=5, calibrated_scale="level"), 0.04)
    detector.reset(level=None)
    first = [20.0, 24.0, math.nan, 16.0, 22.0, 18.0]  # NaN is skipped; median 20
    assert _statuses(detector, first) == [TrackStatus.TRACKING] * 2 + [TrackStatus.UNCERTAIN] + \
        [TrackStatus.TRACKING] * 3
    calibration = detector.calibration()
    assert calibration["level"] == 20.0 and calibration["frames"] == 5
    # |20-20|, |24-20|, |16-20|, |22-20|, |18-20| -> median 2, over the level 20
    assert calibration["spread"] == pytest.approx(0.1)
    # 10.9 < 0.55 * 20 = 11: uncertain; 7.9 < 0.4 * 20 = 8 for 8 frames: lost
    assert detector.update(10.9) == TrackStatus.UNCERTAIN
    assert detector.update(11.0) == TrackStatus.TRACKING
    low = _statuses(detector, [7.9] * 8)
    assert low == [TrackStatus.UNCERTAIN] * 7 + [TrackStatus.LOST]
    assert _statuses(detector, [11.0] * 5) == [TrackStatus.LOST] * 4 + [TrackStatus.TRACKING]
    detector.reset(level=None)  # a new track calibrates again
    assert detector.calibration()["level"] is None


def test_fail_is_lost_at_once() -> None:
    detector = LossDetector(LossConfig(), 0.04)
    assert detector.update(1.0) == TrackStatus.TRACKING
    assert detector.fail() == TrackStatus.LOST
    assert _statuses(detector, [1.0] * 5) == [TrackStatus.LOST] * 4 + [TrackStatus.TRACKING]


# ----------------------------------------------------------------------------- closed loop


class FaultyTracker:
    """Reports its init box, except on the updates of :attr:`FAULTS`.

    There it raises, returns a NaN box, a box off the image or a NaN confidence.
    """

    confidence_level = 1.0
    FAULTS: ClassVar[dict[int, str]] = {3: "raise", 6: "nan_box", 9: "off_image",
                                        12: "nan_confidence"}

    def init(self, frame: np.ndarray, box: tuple[float, ...]) -> interface.BoxResult:
        self.box, self.updates = tuple(float(v) for v in box), 0
        self.width = frame.shape[1]
        return interface.BoxResult(self.box, confidence=1.0)

    def update(self, frame: np.ndarray) -> interface.BoxResult:
        self.updates += 1
        fault = self.FAULTS.get(self.updates)
        if fault == "raise":
            raise RuntimeError("plugin bug")
        box, confidence = self.box, 1.0
        if fault == "nan_box":
            box = (math.nan, *self.box[1:])
        elif fault == "off_image":
            box = (self.width + 5.0, *self.box[1:])
        elif fault == "nan_confidence":
            confidence = math.nan
        return interface.BoxResult(box, confidence=confidence)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


SHORT = RunOptions(scenario="urban_night_car", duration_s=16 / 25.0, resolution=(160, 120),
                   progress=False, video=False)


def test_faulty_plugin_is_counted_and_lost_not_fatal(tmp_path: Path,
                                                     caplog: pytest.LogCaptureFixture) -> None:
    spec = f"{__name__}:FaultyTracker"
    with caplog.at_level(logging.WARNING, logger="envs.loop"):
        result = run(dataclasses.replace(SHORT, tracker=spec, out=tmp_path / "faulty"))
    m = result.metrics
    assert m["frames"] == 16 and m["run"]["tracker"] == spec
    assert m["tracker_errors"] == 4
    assert m["first_tracker_error"] == {"frame": 3, "error": "update raised RuntimeError: "
                                                             "plugin bug"}
    warnings = [r.getMessage() for r in caplog.records if r.name == "envs.loop"]
    assert len(warnings) == 1 and repr(spec) in warnings[0] and "frame 3" in warnings[0]
    rows = {int(r["frame"]): r for r in _rows(result.directory / "frames.csv")}
    for frame in FaultyTracker.FAULTS:
        assert rows[frame]["status"] == "lost", frame
        assert rows[frame]["track_x"] == "" and rows[frame]["confidence"] == ""
    # a good frame right after a failure is still lost (recovery needs 0.2 s of good frames)
    assert rows[4]["status"] == "lost" and rows[2]["status"] == "tracking"


@pytest.mark.usefixtures("in_checkout")
def test_example_plugin_in_the_loop(tmp_path: Path) -> None:
    result = run(dataclasses.replace(SHORT, tracker=EXAMPLE, out=tmp_path / "example"))
    m = result.metrics
    assert m["run"]["tracker"] == EXAMPLE and m["tracker_errors"] == 0
    assert m["first_tracker_error"] is None
    calibration = m["confidence_calibration"]
    assert calibration["declared"] is False and calibration["frames"] == 10
    assert 0.0 < calibration["level"] <= 1.0  # an NCC peak
    rows = _rows(result.directory / "frames.csv")
    # normalised precision by hand from the CSV: centre offset over the truth's size
    hits, valid = 0, 0
    for r in rows:
        gx, gy, gw, gh = (float(r[f"gt_{k}"] or "nan") for k in "xywh")
        if not (math.isfinite(gx) and gw > 0 and gh > 0):
            continue
        tx, ty, tw, th = (float(r[f"track_{k}"]) for k in "xywh")
        dx = (tx + tw / 2 - gx - gw / 2) / gw
        dy = (ty + th / 2 - gy - gh / 2) / gh
        hits += math.hypot(dx, dy) <= 0.2
        valid += 1
    assert valid > 0 and m["norm_dp"] == pytest.approx(hits / valid)


def _record(frame: int, truth: tuple[float, ...], track: tuple[float, ...]) -> FrameRecord:
    return FrameRecord(frame=frame, time_s=frame / 25.0, truth_box=truth, track_box=track,
                       visibility=1.0, confidence=1.0, status="tracking", iou=0.5,
                       position=(0.0, 0.0, 10.0), euler=(0.0, 0.0, 0.0),
                       velocity=(0.0, 0.0, 0.0), gimbal=(0.0, 0.0), setpoint=(0.0,) * 4,
                       servo_mode="track", crashed=False,
                       stage_ms=dict.fromkeys(("physics", "render", "night", "truth",
                                               "tracker", "controller"), 0.0))


def test_normalised_precision_hand_case() -> None:
    truth = (100.0, 50.0, 10.0, 20.0)  # centre (105, 60)
    records = [
        _record(1, truth, (101.0, 54.0, 10.0, 20.0)),  # offset (1, 4): |(0.1, 0.2)| = 0.224
        _record(2, truth, (101.0, 52.0, 10.0, 20.0)),  # (1, 2): |(0.1, 0.1)| = 0.141
        _record(3, truth, (100.0, 53.0, 10.0, 20.0)),  # (0, 3): 0.15
        _record(4, truth, (103.0, 50.0, 10.0, 20.0)),  # (3, 0): 0.3
    ]
    m = summarise(records, 0.04, SuccessSection(), 1.0)
    assert m["norm_dp"] == pytest.approx(2 / 4)
    assert m["dp"] == 1.0  # every centre within 20 px


@pytest.mark.usefixtures("in_checkout")
def test_sweep_resolves_plugin_specs_in_its_workers(tmp_path: Path) -> None:
    import json
    import os

    from scenarios.sweep import SweepSpec, run_sweep

    spec = SweepSpec(scenarios=("urban_night_car",), seeds=(0,), trackers=("static", EXAMPLE),
                     resolution=(96, 72), duration_s=0.4)
    summary = run_sweep(spec, tmp_path / "sweep", workers=2, progress=False)
    assert (summary.planned, summary.ran, summary.failed) == (2, 2, 0)
    records = [json.loads(p.read_text()) for p in (tmp_path / "sweep" / "results").glob("*")]
    assert {r["tracker"] for r in records} == {"static", EXAMPLE}
    assert not any(r["worker"].endswith(f":{os.getpid()}") for r in records)
    assert all(r["metrics"]["norm_dp"] is not None for r in records)
    text = (tmp_path / "sweep" / "results.md").read_text()
    assert "| DP | nDP | AUC |" in text and f"| urban_night_car | {EXAMPLE} | 1 | 0 |" in text
