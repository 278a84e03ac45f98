"""Run videos: each camera frame with its HUD (:mod:`envs.hud`), encoded to MP4.

Every frame of :class:`RunVideo` is :func:`envs.hud.compose` of the camera image
(boxes, response inset, flight data). The file is H.264 (High profile, ``yuv420p``,
``+faststart``: what browsers and players play) encoded by the ffmpeg binary that the
``imageio-ffmpeg`` wheel bundles (libx264), frames piped to it as raw BGR. When that
encoder is missing (``imageio-ffmpeg`` not installed, no binary for the platform, or an
ffmpeg without libx264 named by ``IMAGEIO_FFMPEG_EXE``) the file is MPEG-4 Part 2
(``mp4v`` FourCC) written by ``cv2.VideoWriter``, the only encoder
``opencv-python-headless`` wheels carry (their FFmpeg has no H.264 encoder), which many
browsers do not play. :attr:`RunVideo.codec` tells which one was written. H.264 in
``yuv420p`` needs an even width and height: a frame of odd size gets one black column
or row.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from adtrack.errors import InvalidValue
from envs.hud import Overlay, compose

#: Codecs of run videos: H.264 when its encoder is available, else MPEG-4 Part 2.
CODECS = ("h264", "mp4v")
#: FourCC of the fallback (MPEG-4 Part 2 through OpenCV).
FOURCC = "mp4v"
#: libx264 options: quick encoding (the run waits for it), visually transparent quality
#: for these HUD frames, the index at the start of the file (plays while downloading).
H264_OUTPUT_OPTIONS = ("-preset", "veryfast", "-crf", "23", "-movflags", "+faststart")


def h264_encoder() -> str | None:
    """The ffmpeg executable that encodes H.264 (``imageio-ffmpeg``'s), or None without one."""
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError:  # no binary for this platform and none configured
        return None


def _even(frame: np.ndarray) -> np.ndarray:
    """``frame`` with one black column / row appended when its width / height is odd."""
    height, width = frame.shape[:2]
    if width % 2 == 0 and height % 2 == 0:
        return frame
    return cv2.copyMakeBorder(frame, 0, height % 2, 0, width % 2, cv2.BORDER_CONSTANT,
                              value=(0, 0, 0))


class _H264Sink:
    """Raw BGR frames piped to imageio-ffmpeg's ffmpeg, encoded with libx264."""

    def __init__(self, path: Path, size: tuple[int, int], fps: float) -> None:
        import imageio_ffmpeg

        self._frames: Any = imageio_ffmpeg.write_frames(
            str(path), size, pix_fmt_in="bgr24", pix_fmt_out="yuv420p", fps=fps,
            codec="libx264", quality=None, macro_block_size=1, ffmpeg_log_level="error",
            output_params=list(H264_OUTPUT_OPTIONS))
        self._frames.send(None)  # starts ffmpeg

    def write(self, frame: np.ndarray) -> None:
        self._frames.send(np.ascontiguousarray(frame))

    def close(self) -> None:
        self._frames.close()  # waits for ffmpeg to finish the file


class _Mp4vSink:
    """OpenCV's MPEG-4 Part 2 writer."""

    def __init__(self, path: Path, size: tuple[int, int], fps: float) -> None:
        self._writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*FOURCC), fps, size)
        if not self._writer.isOpened():
            raise OSError(f"OpenCV cannot write {FOURCC} video to {path}")

    def write(self, frame: np.ndarray) -> None:
        self._writer.write(frame)

    def close(self) -> None:
        self._writer.release()


class RunVideo:
    """An MP4 file of composed frames (H.264, else ``mp4v``), opened on the first frame.

    Parameters
    ----------
    path : Path
        Output file (``.mp4``).
    fps : float
        Frame rate written into the file (the camera rate: plays in simulated real time).
    title : str
        Top-left HUD text.
    codec : {"h264", "mp4v"} or None
        Force a codec; None (default): H.264 when its encoder (:func:`h264_encoder`)
        is available and starts, else ``mp4v``.

    Attributes
    ----------
    codec : str or None
        The codec written (``"h264"`` or ``"mp4v"``), None before the first frame.
    frames : int
        Frames written.

    Raises
    ------
    OSError
        When no writer can be opened for the path (or the forced codec's cannot).
    """

    def __init__(self, path: Path, fps: float, title: str, codec: str | None = None) -> None:
        if not fps > 0:
            raise InvalidValue(f"fps must be > 0, got {fps!r}")
        if codec is not None and codec not in CODECS:
            raise InvalidValue(f"codec must be one of {CODECS} or None, got {codec!r}")
        self.path = Path(path)
        self.fps = float(fps)
        self.title = title
        self.frames = 0
        self.codec: str | None = None
        self._wanted = codec
        self._writer: _H264Sink | _Mp4vSink | None = None

    def write(self, image_rgb: np.ndarray, overlay: Overlay,
              response: np.ndarray | None) -> None:
        """Compose and append one frame."""
        frame = _even(compose(image_rgb, overlay, response, self.title))
        size = (frame.shape[1], frame.shape[0])
        if self._writer is None:
            self._open(frame, size)
        elif size != self._size:
            raise InvalidValue(f"frame size {size[0]}x{size[1]} differs from the video's "
                             f"{self._size[0]}x{self._size[1]}")
        else:
            self._writer.write(frame)
        self.frames += 1

    def _open(self, frame: np.ndarray, size: tuple[int, int]) -> None:
        """Open the writer on the first frame (and write it): H.264, else mp4v."""
        if self._wanted in (None, "h264") and (self._wanted == "h264" or h264_encoder()):
            try:
                writer: _H264Sink | _Mp4vSink = _H264Sink(self.path, size, self.fps)
                writer.write(frame)
            except (ImportError, OSError, RuntimeError) as exc:
                if self._wanted == "h264":
                    raise OSError(f"cannot write H.264 video to {self.path}: {exc}") from exc
                with contextlib.suppress(Exception):
                    writer.close()
                self.path.unlink(missing_ok=True)
            else:
                self._writer, self._size, self.codec = writer, size, "h264"
                return
        writer = _Mp4vSink(self.path, size, self.fps)
        writer.write(frame)
        self._writer, self._size, self.codec = writer, size, "mp4v"

    def close(self) -> None:
        """Finish the file (idempotent)."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()

    def __enter__(self) -> RunVideo:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
