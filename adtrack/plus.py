"""``adtrack_plus``: our night tracker, ADTrack with additions beyond the paper.

:class:`ADTrackPlus` is :class:`adtrack.tracker.ADTrack` (same stages, same model)
with the choices of :class:`adtrack.config.PlusConfig` on top; the rest of the
preset (re-detection thresholds, scale model size) are ordinary
:class:`~adtrack.config.TrackerConfig` fields.  What each addition changes and its
measured effect are in ``docs/adtrack_plus.md``.

Per-frame illumination (``PlusConfig.illumination = "frame"``): the faithful tracker
decides once, at :meth:`~adtrack.tracker.ADTrack.init`, whether features come from
the enhanced image (ICRA code: always; journal code: from the first frame's
log-average luminance).  Here the journal's judge, the log-average luminance of
the raw frame, is applied on every frame, with hysteresis (:func:`judge_dark`), so a sequence that
darkens (dusk, a tunnel, a lamp switched off) is enhanced from the frame it gets
dark, and one that brightens stops being enhanced.

Conventions: frames ``(H, W, 3)`` uint8 RGB or ``(H, W)`` uint8 gray; boxes
``(x, y, w, h)`` 0-based float pixels; centres ``(row, col)`` 0-based pixels.
"""

from __future__ import annotations

import numpy as np

from adtrack.config import PlusConfig, TrackerConfig
from adtrack.enhancer import log_average_luminance
from adtrack.frames import validate_frame
from adtrack.tracker import ADTrack, TrackResult

#: Points per side (at least) on which a frame's luminance is judged.
_JUDGE_POINTS = 128


def judge_dark(log_average: float, was_dark: bool, threshold: float, bright_margin: float) -> bool:
    """Whether a window is dark, given its log-average luminance (0..1) and the last verdict.

    Dark below ``threshold``; bright above ``threshold * bright_margin``; in between the
    previous verdict ``was_dark`` stands (hysteresis).
    """
    if log_average < threshold:
        return True
    if log_average > threshold * bright_margin:
        return False
    return was_dark


def frame_log_average(frame: np.ndarray) -> float:
    """Log-average luminance (0..1) of a frame read on a grid of at most ``_JUDGE_POINTS`` px.

    The journal all-day tracker's statistic (:func:`adtrack.enhancer.log_average_luminance`)
    on every ``k``-th row and column, ``k = max(1, side // _JUDGE_POINTS)``, so the cost
    stays bounded whatever the frame size.
    """
    step = [max(1, side // _JUDGE_POINTS) for side in frame.shape[:2]]
    return log_average_luminance(np.ascontiguousarray(frame[:: step[0], :: step[1]]))


class ADTrackPlus(ADTrack):
    """ADTrack with our night additions (``adtrack.create("adtrack_plus")``).

    Parameters
    ----------
    config : TrackerConfig
        Its ``plus`` field (a :class:`~adtrack.config.PlusConfig`) selects the additions.

    Raises
    ------
    ValueError
        If ``config.plus`` is None (that is the plain :class:`~adtrack.tracker.ADTrack`).
    """

    def __init__(self, config: TrackerConfig) -> None:
        if config.plus is None:
            raise ValueError("ADTrackPlus needs TrackerConfig.plus (a PlusConfig); got None")
        super().__init__(config)
        self.plus: PlusConfig = config.plus
        #: Per frame since :meth:`init`: whether it was judged dark (enhanced).
        self.dark_history: list[bool] = []
        #: Frame indices (0 = the :meth:`init` frame) at which a loss was declared and the
        #: re-detection search began (``TrackerConfig.redetect``).
        self.loss_frames: list[int] = []

    def _decide_enhancement(self, frame: np.ndarray) -> bool:
        """At :meth:`init`: the base decision, or with per-frame illumination the first judge."""
        enhanced = super()._decide_enhancement(frame)
        if self.plus.illumination == "frame":
            enhanced = self._judge(frame, was_dark=True)
        self.dark_history = [enhanced]
        self.loss_frames = []
        return enhanced

    def update(self, frame: np.ndarray) -> TrackResult:
        """Track into ``frame`` as :meth:`ADTrack.update`, after judging its illumination."""
        if self.plus.illumination == "frame" and self._initialised:
            frame = validate_frame(frame, self._frame_shape)
            self._enhanced = self._judge(frame, was_dark=self._enhanced)
        searching = self._redetector is not None and self._redetector.searching
        result = super().update(frame)
        if self._redetector is not None and self._redetector.searching and not searching:
            self.loss_frames.append(len(self.dark_history))
        self.dark_history.append(self._enhanced)
        return result

    def _judge(self, frame: np.ndarray, was_dark: bool) -> bool:
        """Dark verdict of a whole frame (:func:`frame_log_average`, with hysteresis)."""
        level = frame_log_average(frame)
        return judge_dark(level, was_dark, self.config.dark_threshold, self.plus.bright_margin)
