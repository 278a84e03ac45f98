"""A short real closed-loop run: metrics.json, frames.csv and video.mp4 agree with each other."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from envs.loop import PursuitLoop
from scenarios.records import CSV_COLUMNS
from scenarios.runner import RunOptions, configured_scenario, run
from scenarios.schema import load_scenario

FRAMES = 6
OPTIONS = RunOptions(scenario="urban_night_car", duration_s=FRAMES / 25.0,
                     resolution=(160, 120), progress=False)


def hand_iou(a: list[float], b: list[float]) -> float:
    """IoU of two (x, y, w, h) boxes, written out."""
    left, top = max(a[0], b[0]), max(a[1], b[1])
    right, bottom = min(a[0] + a[2], b[0] + b[2]), min(a[1] + a[3], b[1] + b[3])
    inter = max(0.0, right - left) * max(0.0, bottom - top)
    return inter / (a[2] * a[3] + b[2] * b[3] - inter)


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames or ()) == CSV_COLUMNS
        return list(reader)


@pytest.fixture(scope="module")
def first_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("runs") / "short"
    result = run(dataclasses.replace(OPTIONS, out=out))
    assert result.directory == out
    return out, result.metrics


def test_outputs_are_consistent(first_run: tuple[Path, dict]) -> None:
    out, metrics = first_run
    assert sorted(p.name for p in out.iterdir()) == ["frames.csv", "metrics.json",
                                                      "scenario.yaml", "video.mp4"]
    on_disk = json.loads((out / "metrics.json").read_text())
    assert on_disk["frames"] == metrics["frames"] == FRAMES
    rows = read_rows(out / "frames.csv")
    assert len(rows) == FRAMES
    # Frame k after the initialisation frame is at the first 240 Hz physics step at or
    # after k / 25 s.
    assert [int(r["frame"]) for r in rows] == list(range(1, FRAMES + 1))
    assert [float(r["time_s"]) for r in rows] == pytest.approx(
        [math.ceil(k * 240 / 25) / 240 for k in range(1, FRAMES + 1)], abs=1e-6)
    ious = []
    for r in rows:
        gt = [float(r[k]) for k in ("gt_x", "gt_y", "gt_w", "gt_h")] if r["gt_x"] else None
        track = [float(r[k]) for k in ("track_x", "track_y", "track_w", "track_h")]
        assert r["status"] in ("tracking", "uncertain", "lost")
        if gt is None:
            assert r["iou"] == ""
            ious.append(0.0)
        else:
            assert float(r["iou"]) == pytest.approx(hand_iou(track, gt), abs=1e-5)
            ious.append(float(r["iou"]))
        assert float(r["confidence"]) >= 0.0
    ious_arr = np.array(ious)
    assert on_disk["lock_fraction"] == pytest.approx(np.mean(ious_arr >= 0.3))
    assert on_disk["mean_iou"] == pytest.approx(np.mean(ious_arr), abs=1e-5)
    assert on_disk["status_counts"]["tracking"] == sum(r["status"] == "tracking" for r in rows)
    assert on_disk["run"]["resolution"] == [160, 120]
    assert on_disk["camera_fps"] > 0
    stage = on_disk["stage_ms"]
    assert set(stage) >= {"physics", "render", "night", "tracker", "controller", "loop_total",
                          "video"}
    assert stage["tracker"] == pytest.approx(np.mean([float(r["tracker_ms"]) for r in rows]),
                                             rel=1e-4)
    # The video has one frame per row, at the camera rate, scaled 4x from 160x120.
    video = cv2.VideoCapture(str(out / "video.mp4"))
    count = 0
    while video.read()[0]:
        count += 1
    assert count == FRAMES
    assert (video.get(cv2.CAP_PROP_FRAME_WIDTH), video.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (640, 480)
    assert video.get(cv2.CAP_PROP_FPS) == pytest.approx(25.0)
    fourcc = int(video.get(cv2.CAP_PROP_FOURCC)).to_bytes(4, "little").decode().lower()
    assert fourcc in ("avc1", "h264")  # H.264: what browsers play (scenarios/video.py)


def test_saved_scenario_repeats_the_run(first_run: tuple[Path, dict]) -> None:
    out, _ = first_run
    saved = load_scenario(out / "scenario.yaml")
    expected = configured_scenario(OPTIONS)
    assert saved.to_dict() == expected.to_dict()


def test_second_run_goes_next_to_the_first(first_run: tuple[Path, dict]) -> None:
    out, _ = first_run
    before = (out / "metrics.json").read_bytes()
    result = run(RunOptions(scenario="urban_night_car", tracker="bacf", controller="oracle",
                            duration_s=2 / 25.0, resolution=(160, 120), progress=False,
                            video=False, out=out))
    assert result.directory == out.with_name("short-2")
    assert (out / "metrics.json").read_bytes() == before
    assert sorted(p.name for p in result.directory.iterdir()) == [
        "frames.csv", "metrics.json", "scenario.yaml"]
    run_info = result.metrics["run"]
    assert (run_info["tracker"], run_info["controller"], run_info["video"]) == (
        "bacf", "oracle", False)
    assert "video" not in result.metrics["stage_ms"]


def test_failed_run_leaves_no_directory(first_run: tuple[Path, dict],
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    out, _ = first_run
    real_step = PursuitLoop.step
    calls = []

    def failing_step(self: PursuitLoop, *args: object, **kwargs: object) -> object:
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("simulated failure")
        return real_step(self, *args, **kwargs)

    monkeypatch.setattr(PursuitLoop, "step", failing_step)
    before = sorted(p.name for p in out.parent.iterdir())
    with pytest.raises(RuntimeError, match="simulated failure"):
        run(RunOptions(scenario="urban_night_car", duration_s=0.4, resolution=(160, 120),
                       progress=False, out=out.with_name("failing")))
    assert sorted(p.name for p in out.parent.iterdir()) == before
    assert len(calls) == 3


class FrameCounter:
    """A run observer that writes a file and reports the frames it saw."""

    name = "counter"

    def __init__(self) -> None:
        self.frames: list[int] = []

    def on_frame(self, loop: PursuitLoop, step: object, record: object) -> None:
        assert loop.last is step
        self.frames.append(record.frame)  # type: ignore[attr-defined]

    def finish(self, run_dir: Path) -> dict:
        (run_dir / "counter.txt").write_text(f"{len(self.frames)}\n")
        return {"frames": self.frames}


def test_observers_see_every_frame_and_report(tmp_path: Path) -> None:
    counter = FrameCounter()
    result = run(dataclasses.replace(OPTIONS, out=tmp_path / "observed", video=False),
                 observers=[counter])
    assert counter.frames == list(range(1, FRAMES + 1))
    assert (result.directory / "counter.txt").read_text() == f"{FRAMES}\n"
    on_disk = json.loads((result.directory / "metrics.json").read_text())
    assert on_disk["counter"] == {"frames": counter.frames}
