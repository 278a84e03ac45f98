"""Sub-commands ``adtrack track`` and ``adtrack demo``: run one tracker on one sequence.

``track`` reads an OTB-layout folder (``img/`` + ``groundtruth_rect.txt``) or a
video file with ``--init x,y,w,h``; ``demo`` synthesises a night sequence
(:mod:`adtrack.synthetic`) so it needs no files.  Frames are decoded before
tracking starts, so the reported FPS is tracking time only.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import numpy as np

import adtrack
from adtrack.arguments import image_size_within, integer_at_least, integer_between
from adtrack.errors import InvalidValue
from adtrack.eval.datasets import load_otb_sequence, read_frame
from adtrack.eval.metrics import score_sequence, valid_mask
from adtrack.files import atomic_write
from adtrack.interface import Tracker, check_spec, create_tracker

#: Bounds of ``demo``: each side of ``--size`` (as a scenario camera's width and height),
#: ``--frames``, and the memory of the frames it holds (``frames * W * H * 3`` bytes).
DEMO_SIDE_PX = (16, 4096)
DEMO_MAX_FRAMES = 10_000
DEMO_MAX_BYTES = 2 * 1024**3


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``track`` and ``demo`` parsers."""
    track = subparsers.add_parser(
        "track",
        help="track one sequence (OTB folder or video) and report FPS, DP, AUC",
        description="Track an OTB-layout sequence (SEQ_DIR/img/* + groundtruth_rect.txt, "
        "1-based boxes, NaN lines allowed) or a video file (with --init).",
    )
    track.add_argument("source", metavar="SEQ_DIR|VIDEO", help="sequence folder or video file")
    track.add_argument(
        "--init", metavar="x,y,w,h",
        help="initial box for a video, 0-based pixels (top-left corner, width, height)",
    )
    _common_options(track)
    track.add_argument("--out", metavar="FILE", help="write the boxes in OTB format (1-based)")
    track.set_defaults(func=run_track)

    demo = subparsers.add_parser(
        "demo",
        help="track a synthetic night sequence (no files needed) and report FPS, DP, AUC",
    )
    demo.add_argument(
        "--frames", type=integer_between(2, DEMO_MAX_FRAMES, "frames"), default=150,
        help=f"number of frames, 2 to {DEMO_MAX_FRAMES} (default 150)",
    )
    demo.add_argument("--seed", type=integer_at_least(0), default=0,
                      help="scene and noise seed (default 0)")
    demo.add_argument(
        "--size", type=image_size_within(*DEMO_SIDE_PX), default=(640, 360), metavar="WxH",
        help=f"frame size, each side {DEMO_SIDE_PX[0]} to {DEMO_SIDE_PX[1]} (default 640x360)",
    )
    _common_options(demo)
    demo.set_defaults(func=run_demo)


def _tracker_spec(text: str) -> str:
    try:
        return check_spec(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _common_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--tracker", default="adtrack", type=_tracker_spec, metavar="SPEC",
        help=f"tracker spec: a preset ({', '.join(adtrack.PRESETS)}), an adapter (cv2_mil, "
        "dlib, static), module:factory or an installed plugin (docs/trackers.md; default "
        "adtrack)",
    )
    parser.add_argument(
        "--cn-table", metavar="PATH",
        help="standard 32768x10 colour-names table (.npy or .mat); default $ADTRACK_CN_TABLE "
        "or the project's own table",
    )
    parser.add_argument(
        "--json", action="store_true", help="print a JSON summary as the last stdout line"
    )


def parse_box(text: str) -> np.ndarray:
    """Parse ``"x,y,w,h"`` into a float array, with a message naming the text when malformed."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 4:
        raise InvalidValue(f"--init must be four comma-separated numbers x,y,w,h; got {text!r}")
    return np.array(values)


def read_video(path: Path) -> list[np.ndarray]:
    """Decode every frame of a video file as RGB uint8."""
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise InvalidValue(f"cannot open video {path}")
    frames = []
    while True:
        ok, bgr = capture.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    capture.release()
    if not frames:
        raise InvalidValue(f"video {path} has no decodable frames")
    return frames


def track_frames(
    tracker: Tracker, frames: list[np.ndarray] | np.ndarray, init_box: np.ndarray
) -> tuple[np.ndarray, float]:
    """Track preloaded frames from ``init_box``; return boxes ``(N, 4)`` 0-based and FPS."""
    boxes = np.empty((len(frames), 4))
    x, y, w, h = (float(v) for v in init_box)
    start = time.perf_counter()
    boxes[0] = tracker.init(frames[0], (x, y, w, h)).box
    for i in range(1, len(frames)):
        boxes[i] = tracker.update(frames[i]).box
    elapsed = time.perf_counter() - start
    return boxes, len(frames) / elapsed if elapsed > 0 else float("inf")


def write_otb_boxes(path: Path, boxes: np.ndarray) -> None:
    """Write 0-based boxes as an OTB result file (1-based, comma separated), atomically."""
    one_based = boxes.copy()
    one_based[:, :2] += 1
    atomic_write(Path(path), "".join(",".join(f"{v:.4f}" for v in row) + "\n"
                                     for row in one_based))


def check_out_file(path: Path) -> None:
    """Refuse a ``--out`` that cannot become a file (an existing folder), before any work."""
    if path.is_dir():
        raise InvalidValue(f"--out {path} is an existing folder; give the path of a file, "
                         f"e.g. {path / 'boxes.txt'}")
    if path.parent.exists() and not path.parent.is_dir():
        raise InvalidValue(f"--out {path}: {path.parent} is not a folder")


def _report(name: str, frames: int, fps: float, gt: np.ndarray | None, boxes: np.ndarray,
            as_json: bool, extra: dict | None = None) -> None:
    summary: dict = {"tracker": name, "frames": frames, "fps": round(fps, 2)}
    if gt is not None and valid_mask(gt).any():
        scores = score_sequence(boxes, gt)
        summary.update(dp=round(scores.dp, 4), auc=round(scores.auc, 4))
    summary.update(extra or {})
    line = ", ".join(f"{k} {v}" for k, v in summary.items())
    print(line)
    if as_json:
        print(json.dumps(summary))


def _create(args: argparse.Namespace) -> Tracker:
    if args.cn_table and args.tracker not in adtrack.PRESETS:
        raise InvalidValue(f"--cn-table is a setting of the ADTrack presets, not of "
                         f"{args.tracker!r}")
    overrides = {"cn_table": args.cn_table} if args.cn_table else {}
    return create_tracker(args.tracker, **overrides)


def run_track(args: argparse.Namespace) -> int:
    """``adtrack track``: one sequence, one tracker."""
    source = Path(args.source)
    if args.out:
        check_out_file(Path(args.out))
    tracker = _create(args)
    gt = None
    if source.is_dir():
        sequence = load_otb_sequence(source)
        gt = sequence.ground_truth
        frames = [read_frame(p) for p in sequence.frames]
        init = parse_box(args.init) if args.init else gt[0]
        if not np.all(np.isfinite(init)):
            raise InvalidValue(
                f"{sequence.annotation_path}: the first frame's box is NaN; pass --init x,y,w,h"
            )
    elif source.is_file():
        if not args.init:
            raise InvalidValue(f"{source} is a video file: pass --init x,y,w,h (0-based pixels)")
        init = parse_box(args.init)
        frames = read_video(source)
    else:
        raise FileNotFoundError(f"no such sequence folder or video: {source}")
    boxes, fps = track_frames(tracker, frames, init)
    if args.out:
        write_otb_boxes(Path(args.out), boxes)
    _report(args.tracker, len(frames), fps, gt, boxes, args.json)
    return 0


def run_demo(args: argparse.Namespace) -> int:
    """``adtrack demo``: a synthetic night sequence, tracked and scored."""
    from adtrack.synthetic import night_sequence

    width, height = args.size
    needed = args.frames * width * height * 3
    if needed > DEMO_MAX_BYTES:
        raise InvalidValue(
            f"--frames {args.frames} of --size {width}x{height} would hold "
            f"{needed / 1024**3:.1f} GiB of frames in memory; at most "
            f"{DEMO_MAX_BYTES // 1024**3} GiB: use fewer frames or a smaller size"
        )
    sequence = night_sequence(args.frames, (width, height), args.seed)
    tracker = _create(args)
    boxes, fps = track_frames(tracker, sequence.frames, sequence.ground_truth[0])
    _report(args.tracker, len(boxes), fps, sequence.ground_truth, boxes, args.json,
            {"seed": args.seed, "size": f"{width}x{height}"})
    return 0
