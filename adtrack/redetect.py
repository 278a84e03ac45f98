"""Opt-in re-detection after a loss (``TrackerConfig.redetect``): the state machine and windows.

The tracker (:class:`adtrack.tracker.ADTrack`) asks a :class:`Redetector` what to do with
each frame's peak-to-sidelobe ratio (PSR, :func:`adtrack.tracker.response_quality`)
compared with a *reference PSR*: the mean PSR of the first ``redetect_memory``
reliable frames, then their exponential mean with that time constant.  The PSR
falls slowly while the filters follow a target whose appearance changes, but
drops by a third or more within a few frames when they slide onto the
background (an occluder, a bridge deck).

* PSR >= ``redetect_below`` x reference, or one of the first ``redetect_memory``
  frames: *reliable*; the frame updates the model as usual and its position,
  scale and PSR become the last reliable ones;
* below it: *doubtful*; the position follows the detection but nothing is learnt
  (filters and scale model keep their last reliable state, as in LMCF's
  high-confidence update);
* ``redetect_after`` doubtful frames in a row: *lost*; the tracker returns to the last
  reliable position and scale and *searches*: every frame it runs the frozen filters on
  the windows of :meth:`Redetector.windows` (the last reliable position, the previous
  frame's best candidate, and a share of a tiling of the whole image), and follows the
  best window (highest PSR) once its PSR has been at least ``redetect_accept`` x the
  reference frozen at the loss for ``redetect_confirm`` frames in a row at positions
  less than one target side apart.

Positions are target centres ``(row, col)`` in 0-based pixels.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from adtrack.config import TrackerConfig


class Verdict(enum.Enum):
    """What a tracked frame's confidence means for the model (see the module docstring)."""

    RELIABLE = "reliable"
    DOUBTFUL = "doubtful"
    LOST = "lost"


@dataclass(frozen=True)
class Candidate:
    """Best detection of one searching frame: centre ``(row, col)`` px and its PSR."""

    centre: np.ndarray
    psr: float


def tile_centres(
    frame_hw: tuple[int, int], window_hw: np.ndarray
) -> list[np.ndarray]:
    """Centres ``(row, col)`` of windows of ``window_hw`` px tiling the frame at half-window steps.

    Along each axis ``n = ceil(2 * side / window)`` centres are spread evenly, so
    neighbouring windows overlap by about half their size (the detection is only
    trustworthy in the inner part of a window).  Row-major order.
    """
    axes = []
    for side, window in zip(frame_hw, window_hw, strict=True):
        n = max(1, math.ceil(2 * side / max(float(window), 1.0)))
        axes.append((np.arange(n) + 0.5) * side / n)
    return [np.floor([r, c]) for r in axes[0] for c in axes[1]]


class Redetector:
    """Per-sequence re-detection state of one tracker (see the module docstring).

    Parameters
    ----------
    config : TrackerConfig
        Supplies the ``redetect_*`` thresholds.
    pos : (2,) array
        Target centre ``(row, col)`` px of the first frame.
    scale : float
        Scale factor of the first frame.
    """

    def __init__(self, config: TrackerConfig, pos: np.ndarray, scale: float) -> None:
        self.config = config
        self.reliable_pos = np.array(pos, dtype=float)
        self.reliable_scale = scale
        self.reference_psr: float | None = None
        self._remembered = 0
        self.searching = False
        self._doubtful = 0
        self._tiles: list[np.ndarray] = []
        self._next_tile = 0
        self._candidate: Candidate | None = None
        self._confirmed = 0

    def judge(self, psr: float) -> Verdict:
        """Classify a tracked frame by its PSR; on :attr:`Verdict.LOST` searching begins.

        The first ``redetect_memory`` frames are reliable (they build the reference;
        the first frames after :meth:`init` have an unusually sharp peak).  The caller then
        provides the tiling with :meth:`start_search`, and after a reliable frame's
        model update reports its state with :meth:`remember`.
        """
        warming_up = self._remembered < self.config.redetect_memory
        if warming_up or psr >= self.config.redetect_below * (self.reference_psr or 0.0):
            self._doubtful = 0
            return Verdict.RELIABLE
        self._doubtful += 1
        if self._doubtful < self.config.redetect_after:
            return Verdict.DOUBTFUL
        self._doubtful = 0
        self.searching = True
        return Verdict.LOST

    def remember(self, pos: np.ndarray, scale: float, psr: float) -> None:
        """Keep a reliable frame's centre ``(row, col)`` px and scale, and fold in its PSR."""
        self.reliable_pos = np.array(pos, dtype=float)
        self.reliable_scale = scale
        self._remembered += 1
        rate = 1.0 / min(self._remembered, self.config.redetect_memory)
        self.reference_psr = (1 - rate) * (self.reference_psr or 0.0) + rate * psr

    @property
    def reliable_frames(self) -> int:
        """Reliable frames seen so far (each one :meth:`remember` call)."""
        return self._remembered

    @property
    def accept_psr(self) -> float:
        """PSR a searched window needs: ``redetect_accept`` x the reference (frozen while lost)."""
        return self.config.redetect_accept * (self.reference_psr or 0.0)

    def start_search(self, frame_hw: tuple[int, int], window_hw: np.ndarray) -> None:
        """Begin searching with windows of ``window_hw`` px (the frozen scale) over the frame."""
        self._tiles = tile_centres(frame_hw, window_hw)
        self._next_tile = 0
        self._candidate = None
        self._confirmed = 0

    def windows(self) -> list[np.ndarray]:
        """Centres to search in this frame: at most ``redetect_max_windows``.

        The last reliable position, then the previous frame's best candidate, then
        the next tiles in turn (the tiling is covered over successive frames when it
        has more windows than fit).
        """
        centres = self._anchors()
        room = max(self.config.redetect_max_windows - len(centres), 0)
        count = min(room, len(self._tiles))
        for k in range(count):
            centres.append(self._tiles[(self._next_tile + k) % len(self._tiles)])
        if self._tiles:
            self._next_tile = (self._next_tile + count) % len(self._tiles)
        return centres

    def _anchors(self) -> list[np.ndarray]:
        """Centres searched in every frame: the last reliable one, then the last candidate."""
        centres = [self.reliable_pos]
        if self._candidate is not None:
            centres.append(self._candidate.centre)
        return centres

    def keep_psr(self) -> float:
        """PSR a candidate after the first of a confirmation needs: :attr:`accept_psr`."""
        return self.accept_psr

    def start_psr(self, centre: np.ndarray, target_hw: np.ndarray) -> float:
        """PSR a candidate at ``centre`` (row, col px) needs to start a confirmation.

        :attr:`accept_psr` wherever it is.
        """
        return self.accept_psr

    def observe(self, best: Candidate, target_hw: np.ndarray) -> bool:
        """Record this frame's best candidate; True when it is confirmed (search ends).

        A candidate starts a confirmation when its PSR is at least :meth:`start_psr`,
        and continues it when it lies within one target side (``max(target_hw)`` px) of
        the previous frame's counted candidate with a PSR of at least :meth:`keep_psr`.
        """
        previous = self._candidate if self._confirmed else None
        near = previous is not None and bool(
            np.linalg.norm(best.centre - previous.centre) <= float(np.max(target_hw))
        )
        if near and best.psr >= self.keep_psr():
            self._confirmed += 1
        elif best.psr < self.start_psr(best.centre, target_hw):
            self._confirmed = 0
        else:
            self._confirmed = 1
        self._candidate = best
        if self._confirmed >= self.config.redetect_confirm:
            self.searching = False
            self._confirmed = 0
            self._candidate = None
            self.reliable_pos = np.array(best.centre, dtype=float)
            return True
        return False
