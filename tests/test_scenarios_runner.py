"""Runner parts that need no simulation: metrics, CSV rows, run directories, options, CLI, video."""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from envs.hud import Overlay, compose, response_inset, video_scale
from scenarios.cli import build_parser
from scenarios.metrics import LossEpisode, loss_episodes, summarise
from scenarios.records import CSV_COLUMNS, STAGES, FrameRecord, csv_row, pair_iou
from scenarios.runner import RunOptions, configured_scenario, default_run_dir, staged_directory
from scenarios.schema import ScenarioError, SuccessSection
from scenarios.video import RunVideo

NAN4 = (math.nan,) * 4


def record(frame: int, truth: tuple, track: tuple, status: str = "tracking",
           confidence: float = 1.0) -> FrameRecord:
    return FrameRecord(frame=frame, time_s=frame * 0.1, truth_box=truth, track_box=track,
                       visibility=1.0 if not math.isnan(truth[0]) else 0.0,
                       confidence=confidence, status=status, iou=pair_iou(track, truth),
                       position=(0.0, 0.0, 10.0), euler=(0.0, 0.0, 0.5),
                       velocity=(3.0, 4.0, 0.0), gimbal=(-0.5, 0.0),
                       setpoint=(1.0, 0.0, 0.0, 0.1), servo_mode="track", crashed=frame == 8,
                       stage_ms={name: float(i + 1) for i, name in enumerate(STAGES)})


def test_pair_iou_hand_computed() -> None:
    # 10x10 boxes shifted by 5 px: intersection 50, union 150.
    assert pair_iou((5, 0, 10, 10), (0, 0, 10, 10)) == pytest.approx(1 / 3)
    assert math.isnan(pair_iou((0, 0, 10, 10), NAN4))
    assert pair_iou(NAN4, (0, 0, 10, 10)) == 0.0


def test_summarise_hand_computed() -> None:
    """10 frames at 10 Hz: IoU 1, 1/3, 1/3, then 6 frames IoU 0 (one without truth), then 1."""
    box = (0.0, 0.0, 10.0, 10.0)
    shifted = (5.0, 0.0, 10.0, 10.0)
    far = (100.0, 100.0, 10.0, 10.0)
    records = [record(0, box, box), record(1, box, shifted), record(2, box, shifted)]
    records += [record(3 + k, box, far, status="uncertain" if k < 2 else "lost",
                       confidence=0.1) for k in range(5)]
    records += [record(8, NAN4, far, status="lost", confidence=0.1), record(9, box, box)]
    m = summarise(records, 0.1, SuccessSection(min_lock_fraction=0.5, max_first_loss_s=0.2),
                  loop_wall_s=0.5, stage_extra_ms={"video": 2.0})
    assert m["frames"] == 10
    assert m["duration_s"] == pytest.approx(1.0)
    # IoU >= 0.3 on frames 0, 1, 2, 9.
    assert m["lock_fraction"] == pytest.approx(0.4)
    assert m["mean_iou"] == pytest.approx((1 + 1 / 3 + 1 / 3 + 1) / 10)
    # IoU < 0.1 on frames 3..8 (0.6 s >= 0.5 s): lost from t = 0.3 s.
    assert m["first_loss_s"] == pytest.approx(0.3)
    # One loss, frames 3..8 (0.6 s): flagged on its first frame (uncertain), hidden on
    # frame 8, the target visible again and locked on frame 9.
    assert m["longest_loss_s"] == pytest.approx(0.6)
    (episode,) = m["loss_episodes"]
    assert episode == pytest.approx({
        "start_frame": 3, "start_s": 0.3, "duration_s": 0.6, "hidden_s": 0.1,
        "flagged_at_s": 0.3, "visible_at_s": 0.9, "recovered_at_s": 0.9, "flagged": True,
        "recovery_s": 0.0})
    assert m["visible_fraction"] == pytest.approx(0.9)
    # Status lost on frames 5..8, all truly lost; truly lost 3..8.
    assert m["loss_detection"]["precision"] == pytest.approx(1.0)
    assert m["loss_detection"]["recall"] == pytest.approx(4 / 6)
    assert m["status_counts"] == {"tracking": 4, "uncertain": 2, "lost": 4}
    assert m["crashed_at_s"] == pytest.approx(0.8)
    # DP over the 9 frames with truth: centre errors 0, 5, 5, 6 x 141, 0 -> 4 of 9 <= 20 px.
    assert m["dp"] == pytest.approx(4 / 9)
    assert m["camera_fps"] == pytest.approx(20.0)
    assert m["realtime_factor"] == pytest.approx(2.0)
    assert m["stage_ms"]["physics"] == 1.0 and m["stage_ms"]["controller"] == 6.0
    assert m["stage_ms"]["loop_total"] == pytest.approx(50.0)
    assert m["stage_ms"]["video"] == 2.0
    checks = m["success"]["checks"]
    assert not checks["min_lock_fraction"]["passed"]
    assert not checks["max_first_loss_s"]["passed"]
    assert checks["min_mean_iou"]["passed"]
    assert m["success"]["passed"] is False


def test_summarise_never_lost() -> None:
    box = (0.0, 0.0, 10.0, 10.0)
    m = summarise([record(k, box, box) for k in range(4)], 0.04,
                  SuccessSection(max_first_loss_s=1.0), loop_wall_s=0.1)
    assert m["first_loss_s"] is None and m["lock_fraction"] == 1.0
    assert m["longest_loss_s"] == 0.0 and m["loss_episodes"] == []
    assert m["crashed_at_s"] is None
    assert m["loss_detection"]["precision"] is None and m["loss_detection"]["recall"] is None
    assert m["success"]["passed"] is True
    with pytest.raises(ValueError, match="at least one"):
        summarise([], 0.04, SuccessSection(), 1.0)


def test_loss_episodes_hand_computed() -> None:
    """20 frames at 10 Hz (a loss needs 5 frames of IoU < 0.1).

    0-1 locked; 2-7 IoU 0 (uncertain from 4, no truth on 5-6); 8 IoU 1/3; 9-11 IoU 0
    (too short); 12 locked; 13-19 IoU 0, status tracking, to the end.
    """
    box = (0.0, 0.0, 10.0, 10.0)
    shifted = (5.0, 0.0, 10.0, 10.0)
    far = (100.0, 100.0, 10.0, 10.0)
    records = [record(0, box, box), record(1, box, box), record(2, box, far),
               record(3, box, far)]
    records += [record(4, box, far, status="uncertain"), record(5, NAN4, far, status="lost"),
                record(6, NAN4, far, status="lost"), record(7, box, far, status="lost"),
                record(8, box, shifted)]
    records += [record(k, box, far) for k in (9, 10, 11)] + [record(12, box, box)]
    records += [record(k, box, far) for k in range(13, 20)]
    first, second = loss_episodes(records, 0.1)
    assert first.start_frame == 2 and first.start_s == pytest.approx(0.2)
    assert first.duration_s == pytest.approx(0.6) and first.hidden_s == pytest.approx(0.2)
    assert first.flagged and first.flagged_at_s == pytest.approx(0.4)
    # Visible again on frame 7 (after the hidden 5-6), lock (IoU 1/3 >= 0.3) on frame 8.
    assert first.visible_at_s == pytest.approx(0.7)
    assert first.recovered_at_s == pytest.approx(0.8)
    assert first.recovery_s == pytest.approx(0.1)
    assert second.start_frame == 13 and second.duration_s == pytest.approx(0.7)
    assert second.hidden_s == 0.0 and not second.flagged and second.flagged_at_s is None
    assert second.visible_at_s == pytest.approx(1.3)
    assert second.recovered_at_s is None and second.recovery_s is None
    m = summarise(records, 0.1, SuccessSection(), loop_wall_s=1.0)
    assert m["longest_loss_s"] == pytest.approx(0.7)
    assert [e["start_frame"] for e in m["loss_episodes"]] == [2, 13]
    # Still hidden at the end: never visible again, never recovered.
    hidden_end = records[:13] + [record(k, NAN4, far, status="lost") for k in range(13, 20)]
    last = loss_episodes(hidden_end, 0.1)[-1]
    assert last == LossEpisode(start_frame=13, start_s=last.start_s, duration_s=last.duration_s,
                               hidden_s=last.hidden_s, flagged_at_s=last.start_s,
                               visible_at_s=None, recovered_at_s=None)
    assert last.hidden_s == pytest.approx(0.7) and last.recovery_s is None


def test_csv_row_round_trips(tmp_path: Path) -> None:
    row = csv_row(record(3, NAN4, (1.5, 2.0, 3.0, 4.0), status="lost", confidence=0.25))
    assert len(row) == len(CSV_COLUMNS)
    path = tmp_path / "f.csv"
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(CSV_COLUMNS)
        writer.writerow(row)
    with path.open(newline="") as fh:
        (read,) = list(csv.DictReader(fh))
    assert read["frame"] == "3" and read["status"] == "lost"
    assert read["gt_x"] == "" and read["iou"] == ""
    assert float(read["track_w"]) == 3.0 and float(read["confidence"]) == 0.25
    assert float(read["drone_z_m"]) == 10.0 and float(read["sp_yaw_rate_rad_s"]) == 0.1
    assert float(read["tracker_ms"]) == 5.0 and read["servo_mode"] == "track"
    assert read["crashed"] == "0"


# ----------------------------------------------------------------------------- run directories


def test_staged_directory_renames_into_place(tmp_path: Path) -> None:
    dest = tmp_path / "runs" / "a"
    with staged_directory(dest) as (tmp, final):
        assert tmp.parent == dest.parent and tmp.name.startswith(".a.partial-")
        (tmp / "metrics.json").write_text("{}")
        assert not dest.exists()
    assert final == [dest] and (dest / "metrics.json").read_text() == "{}"
    umask = os.umask(0)
    os.umask(umask)
    assert dest.stat().st_mode & 0o777 == 0o777 & ~umask
    assert [p.name for p in dest.parent.iterdir()] == ["a"]


def test_existing_run_is_never_overwritten(tmp_path: Path) -> None:
    dest = tmp_path / "run"
    for k in range(3):
        with staged_directory(dest) as (tmp, final):
            (tmp / "metrics.json").write_text(str(k))
    assert (dest / "metrics.json").read_text() == "0"
    assert (tmp_path / "run-2" / "metrics.json").read_text() == "1"
    assert (tmp_path / "run-3" / "metrics.json").read_text() == "2"
    assert final == [tmp_path / "run-3"]
    # An existing file with the run's name is skipped too.
    (tmp_path / "file").write_text("keep")
    with staged_directory(tmp_path / "file") as (tmp, final):
        (tmp / "x").write_text("y")
    assert (tmp_path / "file").read_text() == "keep" and final == [tmp_path / "file-2"]


def test_failed_run_leaves_nothing(tmp_path: Path) -> None:
    dest = tmp_path / "run"
    with staged_directory(dest) as (tmp, _):
        (tmp / "metrics.json").write_text("first")
    with pytest.raises(RuntimeError, match="boom"), staged_directory(dest) as (tmp, final):
        (tmp / "metrics.json").write_text("partial")
        raise RuntimeError("boom")
    assert final == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    assert (dest / "metrics.json").read_text() == "first"


# ----------------------------------------------------------------------------- options


def test_configured_scenario_applies_overrides() -> None:
    options = RunOptions(scenario="far_low_res", tracker="bacf", seed=7, resolution=(160, 120),
                         duration_s=0.4)
    scenario = configured_scenario(options)
    assert scenario.name == "far_low_res"
    assert (scenario.tracker.preset, scenario.seed) == ("bacf", 7)
    assert (scenario.camera.width, scenario.camera.height) == (160, 120)
    assert scenario.frames == 10
    assert default_run_dir(scenario, "oracle") == Path("runs/far_low_res-bacf-oracle-seed7")
    with pytest.raises(ScenarioError, match=r"camera\.width: got 8"):
        configured_scenario(RunOptions(resolution=(8, 8)))


def test_run_options_validated() -> None:
    with pytest.raises(ValueError, match="controller must be one of"):
        RunOptions(controller="pid")
    with pytest.raises(ValueError, match="unknown tracker 'kcf'"):
        RunOptions(tracker="kcf")


def test_cli_defaults_and_choices(capsys: pytest.CaptureFixture[str]) -> None:
    parser = build_parser()
    args = parser.parse_args(["run"])
    assert (args.scenario, args.tracker, args.controller, args.seed, args.out) == (
        "urban_night_car", None, "ibvs", None, None)
    assert args.video is True and args.resolution is None
    args = parser.parse_args(["run", "bridge_occlusion", "--tracker", "bacf", "--controller",
                              "oracle", "--seed", "3", "--no-video", "--resolution", "640x480"])
    assert (args.tracker, args.controller, args.seed, args.video, args.resolution) == (
        "bacf", "oracle", 3, False, (640, 480))
    for bad in (["run", "--resolution", "640"], ["run", "--resolution", "0x240"],
                ["run", "--seed", "-1"], ["run", "--controller", "pid"]):
        with pytest.raises(SystemExit):
            parser.parse_args(bad)
    err = capsys.readouterr().err
    assert "WxH" in err and "'640'" in err and "at least 1x1 pixels, got '0x240'" in err


def test_scenarios_command_lists_names(capsys: pytest.CaptureFixture[str]) -> None:
    parser = build_parser()
    args = parser.parse_args(["scenarios"])
    assert args.func(args) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("urban_night_car ") and lines[0].endswith("(default)")
    assert any(line.startswith("day_control ") for line in lines)
    assert len(lines) >= 8


def test_scenarios_command_prints_the_schema_reference(capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    from scenarios.schema import schema_reference

    args = build_parser().parse_args(["scenarios", "--schema"])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert out == schema_reference() + "\n"
    assert "| `max_yaw_rate` | a number in (0, inf) | rad/s |" in out  # a controller key


# ----------------------------------------------------------------------------- video


def overlay(status: str = "tracking") -> Overlay:
    return Overlay(time_s=1.0, frame=25, truth_box=(40.0, 30.0, 20.0, 10.0),
                   track_box=(42.0, 31.0, 20.0, 10.0), confidence=0.8, status=status,
                   iou=0.7, height_m=10.0, speed_mps=5.0, gimbal_pitch_rad=-0.5,
                   setpoint=(5.0, 0.0, 0.0, 0.1), camera_fps=30.0)


def test_compose_draws_boxes_at_scale() -> None:
    image = np.zeros((120, 160, 3), np.uint8)
    assert video_scale(160) == 4 and video_scale(320) == 2 and video_scale(1280) == 1
    frame = compose(image, overlay(), None, "title")
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    # The truth box's left edge (x = 40 px -> 160 at scale 4) is green, BGR (0, 230, 0).
    assert tuple(frame[150, 160]) == (0, 230, 0)
    # The lost colour is red.
    lost = compose(image, overlay("lost"), None, "title")
    assert tuple(lost[4 * 31 + 10, 4 * 42]) == (0, 0, 255)
    with pytest.raises(ValueError, match="uint8"):
        compose(image.astype(np.float32), overlay(), None, "title")


def test_response_inset_peak_position() -> None:
    response = np.zeros((40, 40))
    response[10, 30] = 1.0
    inset = response_inset(response, 80)
    # JET maps the maximum to dark red (BGR ~ (0, 0, 128)): at (row 20-21, col 60-61).
    b, g, r = (int(v) for v in inset[21, 61])
    assert r > 100 and g < 20 and b < 20
    assert (response_inset(None, 8) == 60).all()
    assert (response_inset(np.ones((4, 4)), 8) == 60).all()


def test_run_video_writes_readable_mp4(tmp_path: Path) -> None:
    path = tmp_path / "v.mp4"
    rng = np.random.default_rng(0)
    with RunVideo(path, 25.0, "t") as video:
        for _ in range(5):
            video.write(rng.integers(0, 255, (120, 160, 3), dtype=np.uint8), overlay(), None)
        with pytest.raises(ValueError, match="differs"):
            video.write(np.zeros((100, 320, 3), np.uint8), overlay(), None)
    reader = cv2.VideoCapture(str(path))
    frames = 0
    while reader.read()[0]:
        frames += 1
    assert frames == 5 == video.frames
    assert reader.get(cv2.CAP_PROP_FRAME_WIDTH) == 640
    assert reader.get(cv2.CAP_PROP_FPS) == pytest.approx(25.0)


def decoded(path: Path) -> tuple[int, tuple[int, int], str]:
    """Frames decoded by OpenCV, their (width, height) and the stream's FourCC."""
    reader = cv2.VideoCapture(str(path))
    frames, size = 0, None
    while True:
        ok, image = reader.read()
        if not ok:
            break
        frames += 1
        size = (image.shape[1], image.shape[0])
    code = int(reader.get(cv2.CAP_PROP_FOURCC))
    reader.release()
    return frames, size, "".join(chr((code >> 8 * i) & 0xFF) for i in range(4))


def ffmpeg_codec(path: Path) -> str:
    """The video stream's codec as imageio-ffmpeg's bundled ffmpeg names it (e.g. h264)."""
    import re
    import subprocess

    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)],
                           capture_output=True, text=True, timeout=30)
    match = re.search(r"Stream #\S+.*?: Video: (\w+)", probe.stderr)
    assert match, probe.stderr
    return match.group(1)


@pytest.mark.parametrize("size", [(160, 120), (161, 121)])
def test_run_video_is_h264_and_decodes(tmp_path: Path, size: tuple[int, int]) -> None:
    # Browsers play H.264 (not the MPEG-4 Part 2 of OpenCV's wheels): issue 16.
    from scenarios.video import h264_encoder

    if h264_encoder() is None:
        pytest.fail("imageio-ffmpeg (a dependency) has no ffmpeg here: pip install -e .")
    path = tmp_path / "v.mp4"
    rng = np.random.default_rng(0)
    width, height = size
    with RunVideo(path, 25.0, "t") as video:
        for _ in range(7):
            video.write(rng.integers(0, 255, (height, width, 3), dtype=np.uint8), overlay(),
                        None)
    assert video.codec == "h264" and video.frames == 7
    scale = video_scale(width)
    even = (width * scale + (width * scale) % 2, height * scale + (height * scale) % 2)
    frames, decoded_size, fourcc = decoded(path)
    assert (frames, decoded_size) == (7, even)
    assert fourcc.lower() in ("avc1", "h264")
    assert ffmpeg_codec(path) == "h264"


def test_run_video_falls_back_to_mp4v(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # not installed
    path = tmp_path / "v.mp4"
    with RunVideo(path, 25.0, "t") as video:
        for _ in range(3):
            video.write(np.zeros((120, 160, 3), np.uint8), overlay(), None)
    assert video.codec == "mp4v"
    frames, size, fourcc = decoded(path)
    assert (frames, size) == (3, (640, 480))
    assert fourcc.lower() in ("fmp4", "mp4v")  # FFmpeg's name of MPEG-4 Part 2


def test_docs_name_every_output_column_and_metric() -> None:
    docs = (Path(__file__).resolve().parents[1] / "docs" / "scenarios.md").read_text()
    for column in CSV_COLUMNS:
        assert column in docs, column
    box = (0.0, 0.0, 10.0, 10.0)
    metrics = summarise([record(0, box, box)], 0.04, SuccessSection(), 0.1, {"video": 1.0})
    for key in [*metrics, *metrics["stage_ms"], *metrics["loss_detection"]]:
        assert f"`{key}`" in docs, key


def test_scenario_record_drops_the_signing_passphrase(tmp_path: Path) -> None:
    from scenarios.runner import scenario_record
    from scenarios.schema import load_scenario, scenario_from_mapping

    plain = load_scenario("urban_night_car")
    assert scenario_from_mapping(yaml.safe_load(scenario_record(plain))).to_dict() \
        == plain.to_dict()
    data = plain.to_dict()
    data["mavlink"] = {"url": "udpout:127.0.0.1:14550", "signing_passphrase": "hunter2"}
    secret = scenario_from_mapping(data, name="signed")
    text = scenario_record(secret)
    assert "hunter2" not in text and "signing_passphrase removed" in text
    again = scenario_from_mapping(yaml.safe_load(text))
    assert dict(again.mavlink) == {"url": "udpout:127.0.0.1:14550"}
