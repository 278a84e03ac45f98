"""Run videos: camera frames with the ground-truth and tracked boxes, a response inset and a HUD.

Every frame of :class:`RunVideo` is the camera image scaled up by an integer factor
(nearest neighbour, so pixels stay visible) with, drawn on top:

* the ground-truth box (green) and the tracked box (cyan while tracking, orange when
  uncertain, red when lost; see :data:`STATUS_COLOURS`),
* the tracker's response map (40 x 40 cells, centre = zero displacement) as a
  colour-mapped inset in the top-right corner, with a cross at its centre,
* a HUD: scenario, time and frame on top; status, confidence bar, IoU, drone height
  and speed, gimbal pitch, the velocity / yaw-rate setpoint and the camera frame rate
  at the bottom.

The file is H.264 (High profile, ``yuv420p``, ``+faststart``: what browsers and
players play) encoded by the ffmpeg binary that the ``imageio-ffmpeg`` wheel
bundles (libx264), frames piped to it as raw BGR. When that encoder is missing
(``imageio-ffmpeg`` not installed, no binary for the platform, or an ffmpeg without
libx264 named by ``IMAGEIO_FFMPEG_EXE``) the file is MPEG-4 Part 2 (``mp4v``
FourCC) written by ``cv2.VideoWriter``, the only encoder ``opencv-python-headless``
wheels carry (their FFmpeg has no H.264 encoder), which many browsers do not play.
:attr:`RunVideo.codec` tells which one was written. H.264 in ``yuv420p`` needs an
even width and height: a frame of odd size gets one black column or row.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

#: BGR colours of the tracked box per status label.
STATUS_COLOURS: dict[str, tuple[int, int, int]] = {
    "tracking": (255, 220, 0),
    "uncertain": (0, 170, 255),
    "lost": (0, 0, 255),
}
#: BGR colour of the ground-truth box.
TRUTH_COLOUR = (0, 230, 0)
#: Output frames are at least this wide (small camera images are scaled up by an integer).
MIN_VIDEO_WIDTH = 640
#: Side of the response-map inset, as a fraction of the video width.
INSET_FRACTION = 0.22
#: Codecs of run videos: H.264 when its encoder is available, else MPEG-4 Part 2.
CODECS = ("h264", "mp4v")
#: FourCC of the fallback (MPEG-4 Part 2 through OpenCV).
FOURCC = "mp4v"
#: libx264 options: quick encoding (the run waits for it), visually transparent quality
#: for these HUD frames, the index at the start of the file (plays while downloading).
H264_OUTPUT_OPTIONS = ("-preset", "veryfast", "-crf", "23", "-movflags", "+faststart")
_FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class Overlay:
    """What is drawn on one frame (pixel coordinates of the camera image, 0-based).

    Attributes
    ----------
    time_s : float
        Simulated time, seconds.
    frame : int
        Frame index.
    truth_box, track_box : (4,) float
        ``(x, y, w, h)``; NaN when absent.
    confidence : float
        Tracker confidence (~1 tracking, < ~0.3 lost); NaN when there is no tracker.
    status : str
        ``"tracking"``, ``"uncertain"`` or ``"lost"``.
    iou : float
        IoU of the two boxes (NaN without ground truth).
    height_m, speed_mps : float
        Drone height above ground (m) and speed (m/s).
    gimbal_pitch_rad : float
        Camera elevation (negative down), radians.
    setpoint : (4,) float
        ``(vx_forward, vy_right, vz_down)`` m/s and ``yaw_rate`` rad/s.
    camera_fps : float
        Closed-loop camera frames per wall-clock second so far.
    """

    time_s: float
    frame: int
    truth_box: tuple[float, float, float, float]
    track_box: tuple[float, float, float, float]
    confidence: float
    status: str
    iou: float
    height_m: float
    speed_mps: float
    gimbal_pitch_rad: float
    setpoint: tuple[float, float, float, float]
    camera_fps: float


def video_scale(width: int) -> int:
    """Integer up-scaling factor that makes a ``width``-pixel image at least 640 wide."""
    return max(1, -(-MIN_VIDEO_WIDTH // int(width)))


def _draw_box(canvas: np.ndarray, box: tuple[float, ...], scale: int,
              colour: tuple[int, int, int], thickness: int) -> None:
    if not all(math.isfinite(v) for v in box):
        return
    x, y, w, h = (v * scale for v in box)
    cv2.rectangle(canvas, (round(x), round(y)), (round(x + w), round(y + h)), colour, thickness)


_OUTLINE_OFFSETS = tuple((dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if dx or dy)


def _text(canvas: np.ndarray, text: str, origin: tuple[int, int], size: float,
          colour: tuple[int, int, int] = (255, 255, 255)) -> None:
    """White text with a dark outline (readable on any background).

    The outline is the same one-pixel text drawn one pixel off in the eight
    directions: a thicker stroke would also widen OpenCV's glyph advance, so the
    outline would drift away from the text along the line.
    """
    x, y = origin
    for dx, dy in _OUTLINE_OFFSETS:
        cv2.putText(canvas, text, (x + dx, y + dy), _FONT, size, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(canvas, text, origin, _FONT, size, colour, 1, cv2.LINE_AA)


def response_inset(response: np.ndarray | None, side: int) -> np.ndarray:
    """The response map as a ``(side, side, 3)`` uint8 BGR image (JET colours, min-max scaled).

    ``response`` is 2-D (the tracker's fused response, centre = zero displacement);
    None or a constant map gives a grey inset.
    """
    if response is None:
        return np.full((side, side, 3), 60, np.uint8)
    r = np.asarray(response, dtype=np.float64)
    if r.ndim != 2:
        raise ValueError(f"response must be a 2-D map, got shape {r.shape}")
    lo, hi = np.nanmin(r), np.nanmax(r)
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return np.full((side, side, 3), 60, np.uint8)
    grey = np.round(255.0 * (np.nan_to_num(r, nan=lo) - lo) / (hi - lo)).astype(np.uint8)
    inset = cv2.applyColorMap(cv2.resize(grey, (side, side), interpolation=cv2.INTER_NEAREST),
                              cv2.COLORMAP_JET)
    c = side // 2
    cv2.line(inset, (c - 4, c), (c + 4, c), (255, 255, 255), 1)
    cv2.line(inset, (c, c - 4), (c, c + 4), (255, 255, 255), 1)
    return inset


def compose(image_rgb: np.ndarray, overlay: Overlay, response: np.ndarray | None,
            title: str) -> np.ndarray:
    """One video frame, ``(H * s, W * s, 3)`` uint8 BGR with ``s = video_scale(W)``.

    Parameters
    ----------
    image_rgb : (H, W, 3) uint8
        The camera frame.
    overlay : Overlay
        Boxes and HUD values.
    response : (h, w) float or None
        Tracker response map for the inset.
    title : str
        Top-left HUD text (scenario, tracker, controller).
    """
    image = np.asarray(image_rgb)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"image must be (H, W, 3) uint8, got {image.shape} {image.dtype}")
    scale = video_scale(image.shape[1])
    canvas = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    if scale > 1:
        canvas = cv2.resize(canvas, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    height, width = canvas.shape[:2]
    colour = STATUS_COLOURS.get(overlay.status, (200, 200, 200))
    _draw_box(canvas, overlay.truth_box, scale, TRUTH_COLOUR, 1)
    _draw_box(canvas, overlay.track_box, scale, colour, 2)

    side = max(32, round(INSET_FRACTION * width))
    inset = response_inset(response, side)
    x0, y0 = width - side - 6, 6
    canvas[y0:y0 + side, x0:x0 + side] = inset
    cv2.rectangle(canvas, (x0 - 1, y0 - 1), (x0 + side, y0 + side), (255, 255, 255), 1)

    size = 0.45 * width / MIN_VIDEO_WIDTH
    line = round(18 * width / MIN_VIDEO_WIDTH)
    _text(canvas, title, (6, line), size)
    _text(canvas, f"t {overlay.time_s:6.2f} s  frame {overlay.frame}  "
                  f"{overlay.camera_fps:5.1f} fps", (6, 2 * line), size)
    _text(canvas, "response", (x0, y0 + side + line), size)

    conf = overlay.confidence
    iou = overlay.iou
    vx, vy, vz, yaw_rate = overlay.setpoint
    rows = [
        (f"{overlay.status.upper():9s} conf {conf:4.2f}  IoU "
         f"{'  -- ' if not math.isfinite(iou) else f'{iou:4.2f}'}", colour),
        (f"alt {overlay.height_m:5.1f} m  speed {overlay.speed_mps:4.1f} m/s  "
         f"gimbal {math.degrees(overlay.gimbal_pitch_rad):6.1f} deg", (255, 255, 255)),
        (f"setpoint fwd {vx:5.1f} right {vy:5.1f} down {vz:5.1f} m/s  "
         f"yaw {math.degrees(yaw_rate):6.1f} deg/s", (255, 255, 255)),
    ]
    for i, (text, tint) in enumerate(reversed(rows)):
        _text(canvas, text, (6, height - 8 - i * line), size, tint)
    bar_w = round(0.25 * width)
    bar_y = height - 8 - len(rows) * line - line // 2
    filled = 0 if not math.isfinite(conf) else round(bar_w * min(max(conf, 0.0), 1.0))
    cv2.rectangle(canvas, (6, bar_y), (6 + bar_w, bar_y + line // 2), (255, 255, 255), 1)
    if filled:
        cv2.rectangle(canvas, (6, bar_y), (6 + filled, bar_y + line // 2), colour, -1)
    return canvas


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
        self._writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*FOURCC), fps, size)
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
            raise ValueError(f"fps must be > 0, got {fps!r}")
        if codec is not None and codec not in CODECS:
            raise ValueError(f"codec must be one of {CODECS} or None, got {codec!r}")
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
            raise ValueError(f"frame size {size[0]}x{size[1]} differs from the video's "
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
