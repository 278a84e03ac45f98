"""Camera frames around a run's ground-truth losses, kept in bounded memory and saved as PNGs.

:class:`FrameKeeper` is a run observer (:class:`scenarios.runner.RunObserver`).
It holds the last frames of the run in a ring buffer and, when a ground-truth
loss is confirmed (IoU < 0.1 for 0.5 s, :data:`scenarios.metrics.LOSS_IOU` and
:data:`~scenarios.metrics.LOSS_MIN_S`: the definition of
:func:`scenarios.metrics.loss_episodes`), copies the frames from shortly before
its first frame to the confirmation into a *clip*. It keeps the clip of the first
loss and those of the longest others (at most ``clips`` when the run ends), so
its memory is bounded whatever the run's length. :meth:`FrameKeeper.save` writes
a few frames of each clip as PNGs with the boxes drawn as in the run video
(:func:`envs.hud.compose`: ground truth green; the track cyan, orange or
red by status).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from adtrack.errors import InvalidValue
from envs.hud import compose, overlay_of
from envs.loss import frames_for
from scenarios.metrics import LOSS_IOU, LOSS_MIN_S
from scenarios.records import FrameRecord

if TYPE_CHECKING:
    from envs.loop import LoopStep, PursuitLoop


@dataclass(frozen=True)
class KeptFrame:
    """One camera frame with what is drawn on it."""

    image: np.ndarray
    record: FrameRecord
    response: np.ndarray | None
    camera_fps: float


@dataclass
class Clip:
    """The kept frames of one loss, which starts at ``start_frame`` and lasts ``length`` frames."""

    start_frame: int
    frames: list[KeptFrame]
    length: int


class FrameKeeper:
    """Run observer keeping frames around the ground-truth losses (see the module docstring).

    Parameters
    ----------
    frame_period_s : float
        Camera frame period, seconds.
    before_s : float
        How long before a loss's first frame its clip begins, seconds.
    clips : int
        Clips kept: the first loss's and those of the longest others.
    """

    name = "frame_keeper"

    def __init__(self, frame_period_s: float, before_s: float = 0.5, clips: int = 3) -> None:
        if not frame_period_s > 0:
            raise InvalidValue(f"frame_period_s must be > 0, got {frame_period_s!r}")
        if clips < 1:
            raise InvalidValue(f"clips must be >= 1, got {clips!r}")
        self.confirm = frames_for(LOSS_MIN_S, frame_period_s)
        self.before = frames_for(before_s, frame_period_s)
        self.max_clips = clips
        self.clips: list[Clip] = []
        self._ring: deque[KeptFrame] = deque(maxlen=self.before + self.confirm)
        self._low = 0
        self._started: float | None = None
        self._count = 0

    def on_frame(self, loop: PursuitLoop, step: LoopStep, record: FrameRecord) -> None:
        """Keep the frame in the ring; copy the ring into a clip when a loss is confirmed."""
        now = time.perf_counter()
        if self._started is None:
            self._started = now
        self._count += 1
        elapsed = now - self._started
        # a plugin tracker's output need not carry a response map (adtrack.interface)
        raw = None if step.track is None else getattr(step.track, "response", None)
        response = None if raw is None else np.asarray(raw, np.float32)
        self._ring.append(KeptFrame(np.array(step.image, copy=True), record, response,
                                    self._count / elapsed if elapsed > 0 else math.nan))
        iou = record.iou if math.isfinite(record.iou) else 0.0
        if iou < LOSS_IOU:
            self._low += 1
        else:
            self._end_loss()
        if self._low == self.confirm:
            start = record.frame - self.confirm + 1
            self.clips.append(Clip(start, list(self._ring), self.confirm))
        elif self._low > self.confirm:
            self.clips[-1].length += 1

    def finish(self, run_dir: Path) -> dict[str, Any]:
        """End the last loss; the block lists the kept clips (first frame, length in frames)."""
        self._end_loss()
        return {"clips": [{"start_frame": c.start_frame, "frames": c.length}
                          for c in self.clips]}

    def _end_loss(self) -> None:
        if self._low >= self.confirm and len(self.clips) > self.max_clips:
            shortest = min(self.clips[1:], key=lambda c: c.length)
            self.clips.remove(shortest)
        self._low = 0

    def save(self, directory: Path, title: str, every: int = 3) -> list[Path]:
        """Write every ``every``-th frame of each clip (and each loss's first frame) as PNG.

        Files are ``loss<first frame>_frame<frame>_t<seconds>s.png`` in ``directory``
        (created); returns their paths in order.
        """
        directory.mkdir(parents=True, exist_ok=True)
        paths = []
        for clip in self.clips:
            for kept in clip.frames:
                offset = kept.record.frame - clip.start_frame
                if offset % every:
                    continue
                path = directory / (f"loss{clip.start_frame:05d}_frame{kept.record.frame:05d}"
                                    f"_t{kept.record.time_s:.2f}s.png")
                overlay = overlay_of(kept.record, kept.camera_fps)
                canvas = compose(kept.image, overlay, kept.response,
                                 f"{title}  loss at frame {clip.start_frame}")
                if not cv2.imwrite(str(path), canvas):
                    raise OSError(f"OpenCV could not write {path}")
                paths.append(path)
        return paths
