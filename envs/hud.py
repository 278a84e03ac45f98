"""The HUD of a camera frame: ground-truth and tracked boxes, a response inset and flight data.

:func:`compose` draws one frame: the camera image scaled up by an integer factor
(nearest neighbour, so pixels stay visible) with, on top:

* the ground-truth box (green) and the tracked box (cyan while tracking, orange when
  uncertain, red when lost; see :data:`STATUS_COLOURS`),
* the tracker's response map (centre = zero displacement) as a colour-mapped inset in
  the top-right corner, with a cross at its centre,
* a HUD: title, time and frame on top; status, confidence bar, IoU, drone height and
  speed, gimbal pitch, the velocity / yaw-rate setpoint and the camera frame rate at
  the bottom.

The values come from one :class:`Overlay`, made by :func:`overlay_of` from a frame's
:class:`envs.records.FrameRecord`: the env's ``render`` and the run videos
(:mod:`scenarios.video`) draw the same HUD from the same builder.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from adtrack.errors import InvalidValue
from envs.records import FrameRecord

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
        raise InvalidValue(f"response must be a 2-D map, got shape {r.shape}")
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
        raise InvalidValue(f"image must be (H, W, 3) uint8, got {image.shape} {image.dtype}")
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


def overlay_of(record: FrameRecord, fps: float) -> Overlay:
    """The :class:`Overlay` of one frame's record, with ``fps`` camera frames per wall second."""
    return Overlay(time_s=record.time_s, frame=record.frame, truth_box=record.truth_box,
                   track_box=record.track_box, confidence=record.confidence,
                   status=record.status, iou=record.iou, height_m=record.position[2],
                   speed_mps=math.hypot(*record.velocity),
                   gimbal_pitch_rad=record.gimbal[0], setpoint=record.setpoint,
                   camera_fps=fps)
