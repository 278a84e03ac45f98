"""An example tracker plugin: normalised cross-correlation (NCC) template matching.

Run it in the closed loop, a sweep or the OPE benchmark by its spec, from the checkout
(the current directory is searched for the module, docs/trackers.md)::

    adtrack run urban_night_car --tracker examples.my_tracker:make
    adtrack sweep urban_night_car --seeds 0-2 --trackers adtrack,examples.my_tracker:make
    adtrack bench DATASET --trackers examples.my_tracker:make

The tracker keeps a grey template of the target, searches a window ``search_scale``
times the box around the last position for the best zero-mean NCC
(``cv2.matchTemplate`` with ``TM_CCOEFF_NORMED``), moves the box there (its size
stays the initial one) and blends the template at the new position into the model
with weight ``learning_rate``. Its confidence is the NCC peak, in ``[-1, 1]``; it
declares no ``confidence_level``, so the loop's loss detector calibrates the level
from its first frames (:mod:`envs.loss`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from adtrack.interface import Box, BoxResult


class NCCTracker:
    """Template matching by zero-mean normalised cross-correlation, fixed size.

    Parameters
    ----------
    search_scale : float
        Side of the search window over the side of the box (> 1).
    learning_rate : float
        Weight of the newest patch in the template, in ``[0, 1]``.
    """

    def __init__(self, search_scale: float = 2.5, learning_rate: float = 0.1) -> None:
        if not (math.isfinite(search_scale) and search_scale > 1.0):
            raise ValueError(f"search_scale must be > 1, got {search_scale!r}")
        if not (0.0 <= learning_rate <= 1.0):
            raise ValueError(f"learning_rate must be in [0, 1], got {learning_rate!r}")
        self.search_scale = float(search_scale)
        self.learning_rate = float(learning_rate)
        self._template: np.ndarray | None = None
        self._box: Box = (0.0, 0.0, 0.0, 0.0)

    @staticmethod
    def _grey(frame: np.ndarray) -> np.ndarray:
        image = frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY)
        return image.astype(np.float32)

    @staticmethod
    def _patch(image: np.ndarray, x: float, y: float, w: int, h: int) -> np.ndarray:
        """The ``w x h`` patch at top-left ``(x, y)``, borders replicated outside the image."""
        centre = (x + w / 2.0 - 0.5, y + h / 2.0 - 0.5)
        return cv2.getRectSubPix(image, (w, h), centre)

    def init(self, frame: np.ndarray, box: Box) -> BoxResult:
        """Take the template from ``box`` (0-based ``(x, y, w, h)``, pixels) of ``frame``."""
        x, y, w, h = (float(v) for v in box)
        if not all(math.isfinite(v) for v in (x, y, w, h)) or w < 1 or h < 1:
            raise ValueError(f"box must be finite with sides >= 1 px, got {box!r}")
        self._size = (max(1, round(w)), max(1, round(h)))
        self._template = self._patch(self._grey(frame), x, y, *self._size)
        self._box = (x, y, w, h)
        return BoxResult(self._box, score=1.0, confidence=1.0)

    def update(self, frame: np.ndarray) -> BoxResult:
        """Find the template near the last box; ``confidence`` is the NCC peak."""
        if self._template is None:
            raise RuntimeError("NCCTracker.update() called before init()")
        image = self._grey(frame)
        x, y, w, h = self._box
        tw, th = self._size
        sw = max(tw + 2, round(tw * self.search_scale))
        sh = max(th + 2, round(th * self.search_scale))
        sx, sy = x + w / 2.0 - sw / 2.0, y + h / 2.0 - sh / 2.0
        window = self._patch(image, sx, sy, sw, sh)
        response = cv2.matchTemplate(window, self._template, cv2.TM_CCOEFF_NORMED)
        _, peak, _, (px, py) = cv2.minMaxLoc(response)
        if not math.isfinite(peak):  # a flat window or template: no evidence, hold
            return BoxResult(self._box, score=0.0, confidence=0.0)
        self._box = (sx + px, sy + py, w, h)
        patch = self._patch(image, sx + px, sy + py, tw, th)
        self._template = (1.0 - self.learning_rate) * self._template + self.learning_rate * patch
        return BoxResult(self._box, score=float(peak), confidence=float(peak))


def make(**options: float) -> NCCTracker:
    """The plugin's factory, ``examples.my_tracker:make``: :class:`NCCTracker` options."""
    return NCCTracker(**options)
