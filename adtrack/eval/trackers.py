"""Trackers the benchmark and the closed loop can run, by name: the peers and their adapters.

Every tracker follows the protocol of :mod:`adtrack.interface`: ``tracker.init(frame, box)``
then ``result = tracker.update(frame)`` per later frame, where ``frame`` is ``(H, W, 3)``
uint8 RGB, ``box`` and ``result.box`` are ``(x, y, w, h)`` 0-based float pixels and
``result.confidence`` says how sure the tracker is.

Names (tracker specs, resolved by :func:`adtrack.interface.resolve_tracker`) are:

- the ADTrack family (``adtrack``, ``adtrack_ew``, ``bacf``, ... — every key of
  ``adtrack.PRESETS``), built with ``adtrack.create(name)``;
- the OpenCV trackers that the installed ``cv2`` build can actually construct, named
  ``cv2_<kind>`` (``cv2_csrt``, ``cv2_kcf``, ``cv2_mil``, ...); trackers needing model
  files (DaSiamRPN, Nano, Vit, GOTURN) are listed only if they construct without them;
- ``dlib``: dlib's correlation tracker (:class:`DlibTracker`; needs ``pip install dlib``
  or ``dlib-bin``, never a dependency of this project);
- ``static``: a baseline that repeats the initial box (the score of not tracking);
- ``package.module:factory``: any importable callable returning a tracker, and the
  names of installed plugins (entry-point group ``adtrack.trackers``).
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from adtrack.errors import InvalidValue
from adtrack.interface import (
    Box,
    BoxResult,
    Tracker,
    TrackerFactory,
    create_tracker,
    plugin_names,
    resolve_tracker,
)

#: pip package with OpenCV's contrib trackers (install it in place of opencv-python-headless).
OPENCV_CONTRIB = "opencv-contrib-python-headless"
#: Kinds only the contrib build has.
CONTRIB_KINDS = frozenset({"CSRT", "KCF", "MOSSE", "Boosting", "MedianFlow", "TLD"})
#: Least width and height (pixels) each OpenCV tracker is started with. Measured with
#: OpenCV 5.1 (main and contrib builds): MIL's and Boosting's ``init`` never returns on a
#: box under about 8 px a side (5 x 2, 4 x 4; 8 x 8 returns), TLD's never returns on a
#: 1 x 1 box, and CSRT and MOSSE raise on one. A smaller box is grown about its centre to
#: this size (kept inside the image) for OpenCV, and reported at its own size about the
#: tracked centre (:class:`OpenCVTracker`).
MIN_INIT_SIDE: dict[str, int] = {"MIL": 8, "Boosting": 8, "TLD": 2, "CSRT": 2, "MOSSE": 2}
#: OpenCV tracker kinds probed, in the order they are listed.
OPENCV_KINDS: tuple[str, ...] = (
    "CSRT", "KCF", "MIL", "MOSSE", "Boosting", "MedianFlow", "TLD", "GOTURN",
    "DaSiamRPN", "Nano", "Vit",
)  # fmt: skip


def _opencv_constructor(kind: str) -> Callable[[], Any] | None:
    """Find ``kind``'s constructor in the main or legacy namespace, whichever exists."""
    for namespace in (cv2, getattr(cv2, "legacy", None)):
        if namespace is None:
            continue
        make = getattr(namespace, f"Tracker{kind}_create", None)
        if make is None:
            cls = getattr(namespace, f"Tracker{kind}", None)
            make = getattr(cls, "create", None)
        if make is not None:
            return make
    return None


def _grown_rect(rect: tuple[int, int, int, int], least: int, width: int,
                height: int) -> tuple[int, int, int, int]:
    """``rect`` grown about its centre to at least ``least`` px a side, inside the image."""
    x, y, w, h = rect
    new_w, new_h = min(max(w, least), width), min(max(h, least), height)
    new_x = min(max(x - (new_w - w) // 2, 0), width - new_w)
    new_y = min(max(y - (new_h - h) // 2, 0), height - new_h)
    return new_x, new_y, new_w, new_h


class OpenCVTracker:
    """Adapter giving an OpenCV tracker the toolkit's interface.

    OpenCV works on BGR images and integer rectangles: frames are converted from RGB,
    the initial box is rounded to whole pixels (width and height at least 1), and the
    returned rectangle is reported as floats. When OpenCV reports a failure the last box
    is kept (OPE needs a box in every frame) and ``confidence`` is 0.

    Small boxes: some OpenCV trackers hang or raise when started on a box of a few
    pixels (:data:`MIN_INIT_SIDE`). Those start on the box grown about its centre to
    that size, kept inside the image, and every reported box has the initial box's own
    width and height and moves as OpenCV's rectangle moves.

    Confidence: OpenCV's trackers say only ok / not ok, so ``confidence`` is 1.0 when
    ``update`` succeeded (and on ``init``) and 0.0 when it failed; the declared
    :attr:`confidence_level` is 1.0, so the loop's loss detector reads a run of
    failures as a loss (:mod:`envs.loss`).

    Parameters
    ----------
    kind : str
        One of :data:`OPENCV_KINDS`, e.g. ``"CSRT"``.

    Raises
    ------
    ValueError
        If the installed cv2 has no such tracker (naming the pip package that has it)
        or cannot construct it without model files.
    """

    #: Confidence while tracking (``update`` succeeded).
    confidence_level = 1.0

    def __init__(self, kind: str):
        make = _opencv_constructor(kind)
        if make is None:
            hint = f"; install {OPENCV_CONTRIB} in place of opencv-python-headless" \
                if kind in CONTRIB_KINDS else ""
            raise InvalidValue(f"this OpenCV build ({cv2.__version__}) has no {kind} "
                             f"tracker{hint}")
        try:
            tracker = make()
        except cv2.error as exc:
            raise InvalidValue(f"OpenCV's {kind} tracker cannot be constructed (it needs model "
                             f"files this project does not download): "
                             f"{str(exc).strip().splitlines()[-1]}") from None
        self.kind = kind
        self._tracker = tracker
        self._box: Box = (0.0, 0.0, 0.0, 0.0)
        self._grown = False
        self._offset = (0.0, 0.0)  # initial box centre minus the grown rectangle's centre

    @staticmethod
    def _bgr(frame: np.ndarray) -> np.ndarray:
        if frame.ndim == 2:
            return cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
        return cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)

    def init(self, frame: np.ndarray, box: Box) -> BoxResult:
        """Initialise on ``frame`` (RGB or grey uint8) with 0-based ``(x, y, w, h)``."""
        x, y, w, h = (float(v) for v in box)
        rect = (round(x), round(y), max(1, round(w)), max(1, round(h)))
        least = MIN_INIT_SIDE.get(self.kind, 1)
        self._grown = rect[2] < least or rect[3] < least
        if self._grown:
            rect = _grown_rect(rect, least, frame.shape[1], frame.shape[0])
            self._offset = (x + w / 2 - (rect[0] + rect[2] / 2),
                            y + h / 2 - (rect[1] + rect[3] / 2))
        self._tracker.init(self._bgr(frame), rect)
        self._box = (x, y, w, h)
        return BoxResult(self._box, score=1.0, confidence=1.0)

    def update(self, frame: np.ndarray) -> BoxResult:
        """Track into ``frame``; see the class notes on failures."""
        ok, rect = self._tracker.update(self._bgr(frame))
        if ok:
            rx, ry, rw, rh = (float(v) for v in rect)
            if self._grown:  # the initial box's own size, where its centre moved to
                w, h = self._box[2], self._box[3]
                cx, cy = rx + rw / 2 + self._offset[0], ry + rh / 2 + self._offset[1]
                self._box = (cx - w / 2, cy - h / 2, w, h)
            else:
                self._box = (rx, ry, rw, rh)
        return BoxResult(self._box, score=float(ok), confidence=1.0 if ok else 0.0)


class DlibTracker:
    """Adapter for dlib's correlation tracker (``dlib.correlation_tracker``, DSST-like).

    dlib takes the frame as RGB or grey uint8 and boxes as floating-point rectangles
    (``dlib.drectangle``, inclusive right/bottom edges): ``(x, y, w, h)`` maps to
    ``drectangle(x, y, x + w - 1, y + h - 1)`` and back, so boxes round-trip exactly.

    Confidence: dlib's ``update`` returns the peak-to-sidelobe ratio (PSR) of its
    correlation response, reported as ``confidence`` and ``score`` (larger is surer):
    the peak minus the mean of the 64 x 64 response outside an 8 x 8 square round the
    peak, over their standard deviation. A response without the target still has a
    PSR of about 4 (the largest of some thousands of noise values; measured on frames
    of pure noise: median 4.4), so a PSR does not fall towards 0 on a loss. Its level
    while tracking depends on the scene (7-10 in the loop at 160x120), so the adapter
    declares no ``confidence_level`` and the loop calibrates it from the first frames
    after ``init``, with thresholds in robust standard deviations below it
    (:mod:`envs.loss`).
    ``init`` reports ``confidence`` NaN (no PSR before the first update).

    Raises
    ------
    ImportError
        When dlib is not installed (naming the pip packages that provide it).
    """

    def __init__(self) -> None:
        try:
            dlib = importlib.import_module("dlib")
        except ImportError:
            raise ImportError("the 'dlib' tracker needs dlib: pip install dlib (or the "
                              "prebuilt dlib-bin); it is not a dependency of this project") \
                from None
        self._dlib = dlib
        self._tracker = dlib.correlation_tracker()

    def init(self, frame: np.ndarray, box: Box) -> BoxResult:
        """Start on ``frame`` (RGB or grey uint8) with 0-based ``(x, y, w, h)``, pixels."""
        x, y, w, h = (float(v) for v in box)
        self._tracker.start_track(np.ascontiguousarray(frame),
                                  self._dlib.drectangle(x, y, x + w - 1.0, y + h - 1.0))
        return BoxResult((x, y, w, h))

    def update(self, frame: np.ndarray) -> BoxResult:
        """Track into ``frame``; ``confidence`` is dlib's PSR."""
        psr = float(self._tracker.update(np.ascontiguousarray(frame)))
        rect = self._tracker.get_position()
        box = (float(rect.left()), float(rect.top()), float(rect.right() - rect.left() + 1.0),
               float(rect.bottom() - rect.top() + 1.0))
        return BoxResult(box, score=psr, confidence=psr)


class StaticTracker:
    """Baseline that reports the initial box in every frame.

    It never claims to track: ``confidence`` is 0 after ``init`` against a declared
    :attr:`confidence_level` of 1, so in the loop its status is ``lost``.
    """

    #: Confidence level a tracking frame would have (it reports none).
    confidence_level = 1.0

    def __init__(self) -> None:
        self._box: Box = (0.0, 0.0, 0.0, 0.0)

    def init(self, frame: np.ndarray, box: Box) -> BoxResult:
        """Remember ``box``."""
        self._box = tuple(float(v) for v in box)  # type: ignore[assignment]
        return BoxResult(self._box, score=0.0, confidence=1.0)

    def update(self, frame: np.ndarray) -> BoxResult:
        """Return the initial box."""
        return BoxResult(self._box, score=0.0, confidence=0.0)


def _constructs(kind: str) -> bool:
    make = _opencv_constructor(kind)
    if make is None:
        return False
    try:
        make()
    except cv2.error:
        return False
    return True


@functools.cache
def opencv_trackers() -> dict[str, TrackerFactory]:
    """The OpenCV trackers this cv2 build can construct, as ``cv2_<kind>`` factories."""
    return {
        f"cv2_{kind.lower()}": functools.partial(OpenCVTracker, kind)
        for kind in OPENCV_KINDS
        if _constructs(kind)
    }


def _adtrack_presets() -> tuple[dict[str, TrackerFactory], str | None]:
    try:
        adtrack = importlib.import_module("adtrack")
        presets = adtrack.PRESETS
        create = adtrack.create
    except (ImportError, AttributeError) as exc:
        return {}, f"{type(exc).__name__}: {exc}"
    return {name: functools.partial(create, name) for name in presets}, None


def builtin_trackers() -> dict[str, TrackerFactory]:
    """The adapters' names, mapped to their factories.

    ``cv2_<kind>`` for every kind of :data:`OPENCV_KINDS`, ``dlib`` and ``static``.

    ``cv2_<kind>`` for every kind of :data:`OPENCV_KINDS`, ``dlib`` and ``static``.

    The factory of a kind this cv2 build lacks, or of ``dlib`` when dlib is missing,
    raises a clear error naming what to install (:class:`OpenCVTracker`,
    :class:`DlibTracker`).
    """
    opencv = {f"cv2_{kind.lower()}": functools.partial(OpenCVTracker, kind)
              for kind in OPENCV_KINDS}
    return {**opencv, "dlib": DlibTracker, "static": StaticTracker}


def _dlib_installed() -> bool:
    return importlib.util.find_spec("dlib") is not None


def available_trackers() -> dict[str, TrackerFactory]:
    """Every tracker name the benchmark can run now, mapped to its factory.

    ADTrack presets come first (when the ``adtrack`` package provides them), then the
    OpenCV trackers this build constructs, ``dlib`` when it is installed, ``static``,
    and the installed plugins (entry-point group ``adtrack.trackers``).
    """
    presets, _ = _adtrack_presets()
    dlib = {"dlib": DlibTracker} if _dlib_installed() else {}
    plugins = {name: functools.partial(create_tracker, name) for name in plugin_names()
               if name not in presets}
    return {**presets, **opencv_trackers(), **dlib, "static": StaticTracker, **plugins}


__all__ = ["OPENCV_KINDS", "Box", "BoxResult", "DlibTracker", "OpenCVTracker",
           "StaticTracker", "Tracker", "TrackerFactory", "available_trackers",
           "builtin_trackers", "create_tracker", "opencv_trackers", "resolve_tracker"]
