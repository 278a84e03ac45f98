"""The ``adtrack track`` and ``adtrack demo`` commands, end to end."""

from __future__ import annotations

import json
import signal
import subprocess
import sys

import cv2
import numpy as np
import pytest

from adtrack.synthetic import night_sequence
from scenarios.cli import main


@pytest.fixture(scope="module")
def otb_sequence(tmp_path_factory):
    """A short synthetic sequence written in OTB layout (1-based boxes, one NaN line)."""
    seq = night_sequence(n_frames=12, size=(200, 150), seed=5)
    root = tmp_path_factory.mktemp("seq") / "night"
    (root / "img").mkdir(parents=True)
    for i, frame in enumerate(seq.frames):
        cv2.imwrite(str(root / "img" / f"{i + 1:04d}.png"), cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    gt = seq.ground_truth.copy()
    gt[:, :2] += 1
    lines = [",".join(f"{v:g}" for v in row) for row in gt]
    lines[5] = "NaN,NaN,NaN,NaN"
    (root / "groundtruth_rect.txt").write_text("\n".join(lines) + "\n")
    return root, seq


def last_json(capsys) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_track_sequence_writes_one_based_results_and_scores(otb_sequence, tmp_path, capsys):
    root, seq = otb_sequence
    out = tmp_path / "res" / "night.txt"
    assert main(["track", str(root), "--tracker", "bacf", "--out", str(out), "--json"]) == 0
    summary = last_json(capsys)
    assert summary["frames"] == 12 and summary["fps"] > 0
    boxes = np.loadtxt(out, delimiter=",")
    assert boxes.shape == (12, 4)
    # Frame 1 is the ground truth, shifted by the reference's floor() of odd sizes only.
    first = seq.ground_truth[0]
    np.testing.assert_allclose(boxes[0], np.r_[first[:2] + 1, first[2:]], atol=0.5)
    # DP recomputed here from the file: NaN frame 6 excluded from 11 valid frames.
    centre = boxes[:, :2] + boxes[:, 2:] / 2 - 1
    truth = seq.ground_truth[:, :2] + seq.ground_truth[:, 2:] / 2
    valid = np.ones(12, bool)
    valid[5] = False
    dp = np.mean(np.hypot(*(centre - truth)[valid].T) <= 20)
    assert summary["dp"] == pytest.approx(dp, abs=1e-4)
    assert 0 <= summary["auc"] <= 1


def test_track_video_needs_init(otb_sequence, tmp_path, capsys):
    _, seq = otb_sequence
    video = tmp_path / "night.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (200, 150))
    for frame in seq.frames:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    writer.release()
    assert main(["track", str(video)]) == 2
    assert "--init" in capsys.readouterr().err
    x, y, w, h = seq.ground_truth[0]
    assert main(["track", str(video), "--init", f"{x},{y},{w},{h}", "--json"]) == 0
    summary = last_json(capsys)
    assert summary["frames"] == 12 and "dp" not in summary


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["track", "/no/such/dir"], "no such sequence"),
        (["track", "{video}", "--init", "1,2,3"], "four comma-separated"),
        (["track", "{seq}", "--cn-table", "/no/table.npy"], "table.npy"),
    ],
)
def test_track_bad_input_names_the_problem(otb_sequence, argv, message, capsys, tmp_path):
    root, _ = otb_sequence
    video = tmp_path / "v.avi"
    video.write_bytes(b"")
    argv = [a.format(seq=root, video=video) for a in argv]
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_demo_reports_fps_dp_auc(capsys):
    assert main(["demo", "--frames", "20", "--size", "320x240", "--json"]) == 0
    summary = last_json(capsys)
    assert summary["frames"] == 20 and summary["dp"] > 0.9 and summary["auc"] > 0.5


def test_track_out_an_existing_folder_is_refused_before_tracking(otb_sequence, tmp_path, capsys,
                                                                  monkeypatch):
    root, _ = otb_sequence
    taken = tmp_path / "taken"
    taken.mkdir()
    monkeypatch.setattr("adtrack.commands.track_frames", lambda *a: pytest.fail("tracked"))
    assert main(["track", str(root), "--out", str(taken)]) == 2
    assert "is an existing folder" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [taken] and not list(taken.iterdir())  # no .part


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--size", "100000x100000"], "argument --size: each side must be 16 to 4096 pixels"),
        (["--size", "8x8"], "argument --size: each side must be 16 to 4096 pixels"),
        (["--frames", "1000000000"], "argument --frames: at most 10000 frames"),
        (["--frames", "1"], "argument --frames: expected an integer >= 2"),
    ],
)
def test_demo_bounds_are_usage_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["demo", *argv])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_demo_memory_bound_names_both_flags(capsys):
    assert main(["demo", "--frames", "10000", "--size", "4096x4096"]) == 2
    err = capsys.readouterr().err
    assert "--frames 10000 of --size 4096x4096" in err and "at most 2 GiB" in err


@pytest.mark.parametrize("command", ["track", "demo"])
def test_ctrl_c_is_one_line_and_exit_130(command, otb_sequence, monkeypatch, capsys):
    def interrupted(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr("adtrack.commands.track_frames", interrupted)
    argv = ["track", str(otb_sequence[0])] if command == "track" else ["demo", "--frames", "5"]
    assert main(argv) == 130
    captured = capsys.readouterr()
    assert captured.err == f"adtrack {command}: interrupted\n" and "Traceback" not in captured.out


#: A child that imports the commands, then gets a real SIGINT 0.5 s into a long demo.
_SIGINT_DURING_DEMO = """
import os, signal, sys, threading
signal.signal(signal.SIGINT, signal.default_int_handler)
import scenarios.cli as cli
cli.build_parser()  # the sub-command modules imported before the clock starts
timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT))
timer.daemon = True
timer.start()
sys.exit(cli.main(["demo", "--frames", "5000", "--size", "320x240"]))
"""


def test_demo_stops_on_a_real_sigint():
    # the child gets the default SIGINT disposition itself (pytest may run with it ignored)
    proc = subprocess.Popen(
        [sys.executable, "-c", _SIGINT_DURING_DEMO],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    # pybullet's C extension prints its build time on import (the CLI registers the loop's
    # commands too); everything else on stderr is ours
    ours = [line for line in err.splitlines() if not line.startswith("pybullet build time:")]
    assert proc.returncode == 130 and ours == ["adtrack demo: interrupted"]
