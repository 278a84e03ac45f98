"""The tracker interface of the whole testbed, and tracker *specs*: naming any tracker.

Protocol
--------
A tracker is any object with

``init(frame, box) -> result``
    Start on ``frame`` (``(H, W, 3)`` uint8 RGB, or ``(H, W)`` uint8 grey) with
    ``box`` = ``(x, y, w, h)``, 0-based float pixels, top-left corner.
``update(frame) -> result``
    Track into the next frame.

where ``result`` has ``.box`` (``(x, y, w, h)``, 0-based float pixels) and
``.confidence`` (float; higher is surer). :class:`adtrack.tracker.ADTrack` returns
:class:`adtrack.tracker.TrackResult`; adapters return :class:`BoxResult`. Optional:
``retarget(frame, box)`` restarts the tracker on another region (without it the loop
builds a fresh tracker from the spec and calls ``init``), ``confidence_level``
(see :func:`confidence_level`), and ``camera_motion(homography)`` (below).

Camera motion
-------------
A tracker with a ``camera_motion(homography)`` method is told, before each
``update``, how the camera rotated since the previous frame: ``homography`` is the
(3, 3) float64 image-to-image map of that rotation, ``H = K R K^-1``
(:mod:`adtrack.camera_motion`), from the previous frame to the one ``update`` is about
to get, in the boxes' coordinates (``(u, v, 1)``, 0-based continuous pixels, ``u`` the
column), scaled to ``H[2, 2] = 1``. It holds the intrinsics, so the tracker needs
nothing else. It maps far scene points exactly and near ones up to the camera's
translation, so a static point moves by it; a target the camera follows moves by it
plus its own image motion. The closed loop (:class:`envs.loop.PursuitLoop`) computes it
from the drone's attitude and the gimbal angles (what an IMU and the gimbal encoders
give) and calls the method only on trackers that have it; the OPE runner (recorded
sequences) never calls it. Trackers without it (plugins, OpenCV, dlib, the faithful
presets) are unaffected; ``adtrack_plus`` uses it with ``PlusConfig.camera_motion``
(:meth:`adtrack.plus.ADTrackPlus.camera_motion`). An implementation should check the
matrix with :func:`adtrack.camera_motion.check_homography` (3x3, finite, invertible).

Specs
-----
A tracker spec is a string, resolved by :func:`resolve_tracker`, in this order:

1. a preset of :data:`adtrack.PRESETS` (``adtrack``, ``bacf``, ...);
2. a built-in adapter of :mod:`adtrack.eval.trackers` (``cv2_mil``, ``cv2_csrt``
   when the OpenCV build has it, ``dlib``, ``static``);
3. ``module:factory`` (a colon): ``module`` is imported (the current directory is
   searched after ``sys.path``, as ``python -m`` does, so ``examples.my_tracker:make``
   works from the checkout) and ``factory(**overrides)`` must return a tracker;
4. a name in the entry-point group ``adtrack.trackers`` (installed plugins declare
   ``[project.entry-points."adtrack.trackers"] name = "package.module:factory"``).

Specs are plain strings so that they pickle: sweeps send them to worker processes,
which resolve them there. File paths are not specs (make the folder importable).

Confidence level
----------------
Loss detection (:mod:`envs.loss`) compares confidences with thresholds in units
of the tracker's confidence while it tracks well. A tracker declares that level as
a ``confidence_level`` attribute (ADTrack and the OpenCV adapters: 1.0); a
tracker that declares none is calibrated from its own first frames after each
init (see :class:`envs.loss.LossDetector`).
"""

from __future__ import annotations

import importlib
import math
import os
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import metadata
from typing import Any, Protocol, runtime_checkable

import numpy as np

from adtrack.errors import InvalidValue

#: ``(x, y, w, h)``, 0-based float pixels, top-left corner.
Box = tuple[float, float, float, float]
#: Entry-point group of installed tracker plugins.
ENTRY_POINT_GROUP = "adtrack.trackers"


class TrackOutput(Protocol):
    """What ``init`` and ``update`` return: at least a box and a confidence."""

    @property
    def box(self) -> Any:
        """``(x, y, w, h)``, 0-based float pixels (a sequence or a (4,) array)."""

    @property
    def confidence(self) -> float:
        """How sure the tracker is (higher is surer; its scale is the tracker's own)."""


@runtime_checkable
class Tracker(Protocol):
    """The interface the OPE runner and the closed loop drive (see the module docstring)."""

    def init(self, frame: np.ndarray, box: Box) -> Any:
        """Start tracking ``box`` (0-based ``(x, y, w, h)``) in the first frame."""

    def update(self, frame: np.ndarray) -> Any:
        """Track into the next frame; the result has ``.box`` and ``.confidence``."""


TrackerFactory = Callable[..., Tracker]


@dataclass(frozen=True)
class BoxResult:
    """A tracking result: the box and how sure the tracker is.

    Attributes
    ----------
    box : tuple of float
        ``(x, y, w, h)``, 0-based pixels.
    score : float
        Tracker-specific response (NaN when it has none).
    confidence : float
        The tracker's confidence; each adapter documents its scale.
    """

    box: Box
    score: float = math.nan
    confidence: float = math.nan


def confidence_level(tracker: object) -> float | None:
    """The confidence ``tracker`` reports while tracking well, or None if it declares none.

    Read from its ``confidence_level`` attribute, which must be a finite number > 0.

    Raises
    ------
    ValueError
        For a declared level that is not a finite positive number.
    """
    level = getattr(tracker, "confidence_level", None)
    if level is None:
        return None
    if isinstance(level, bool) or not isinstance(level, (int, float, np.number)) or \
            not (math.isfinite(level) and level > 0):
        raise InvalidValue(f"{type(tracker).__name__}.confidence_level must be a finite number "
                         f"> 0 or None, got {level!r}")
    return float(level)


def _presets() -> Mapping[str, Any]:
    from adtrack.presets import PRESETS

    return PRESETS


def _builtins() -> dict[str, TrackerFactory]:
    from adtrack.eval.trackers import builtin_trackers

    return builtin_trackers()


def plugin_names() -> list[str]:
    """Names in the ``adtrack.trackers`` entry-point group (installed plugins), sorted."""
    return sorted({ep.name for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)})


def spec_names() -> list[str]:
    """Every named tracker: presets, built-in adapters, then installed plugins."""
    names = [*_presets(), *_builtins()]
    return names + [n for n in plugin_names() if n not in names]


def _import_module(name: str) -> Any:
    """Import ``name``, searching the current directory after ``sys.path``."""
    cwd = os.getcwd()
    if cwd not in sys.path and "" not in sys.path:
        sys.path.append(cwd)
    return importlib.import_module(name)


def _load(spec: str, target: str) -> TrackerFactory:
    module_name, _, attr = target.partition(":")
    if not module_name or not attr:
        raise InvalidValue(f"tracker spec {spec!r}: a factory spec is module:factory, "
                         f"e.g. examples.my_tracker:make")
    try:
        factory = _import_module(module_name)
        for part in attr.split("."):
            factory = getattr(factory, part)
    except (ImportError, AttributeError) as exc:
        raise InvalidValue(f"cannot load tracker factory {spec!r}: {exc}") from None
    if not callable(factory):
        raise InvalidValue(f"tracker factory {spec!r} is not callable")
    return factory


def check_spec(spec: object) -> str:
    """Validate a spec's form without importing anything; return it.

    A preset, a built-in adapter, a ``module:factory`` string or an installed plugin
    name passes (a ``module:factory`` is imported only by :func:`resolve_tracker`).

    Raises
    ------
    ValueError
        For a non-string, an empty or malformed spec, or an unknown name (the message
        lists the known names).
    """
    if not isinstance(spec, str) or not spec.strip() or spec != spec.strip():
        raise InvalidValue(f"a tracker spec must be a non-empty string without surrounding "
                         f"spaces, got {spec!r}")
    if ":" in spec:
        module_name, _, attr = spec.partition(":")
        if not all(p.isidentifier() for p in (*module_name.split("."), *attr.split("."))):
            raise InvalidValue(f"tracker spec {spec!r}: a factory spec is module:factory with "
                             f"dotted Python names, e.g. examples.my_tracker:make")
        return spec
    if spec in _presets() or spec in _builtins() or spec in plugin_names():
        return spec
    raise InvalidValue(_unknown(spec))


def _unknown(spec: str) -> str:
    from adtrack.eval.trackers import available_trackers

    return (f"unknown tracker {spec!r}; available: {', '.join(available_trackers())} "
            f"(other cv2_<kind> with opencv-contrib-python-headless, dlib with dlib); "
            f"or give package.module:factory (docs/trackers.md)")


def resolve_tracker(spec: str) -> TrackerFactory:
    """The factory of a tracker spec (see the module docstring for the order).

    The factory takes keyword overrides: a preset's are :class:`adtrack.TrackerConfig`
    fields (:func:`adtrack.create`), a plugin's are its factory's keyword arguments.

    Raises
    ------
    ValueError
        Naming the spec: unknown name (the message lists the available ones), a
        module or factory that cannot be imported, not callable, or a broken plugin.
    """
    check_spec(spec)
    if spec in _presets():
        from adtrack import create

        return lambda **overrides: create(spec, **overrides)
    builtins = _builtins()
    if spec in builtins:
        return builtins[spec]
    if ":" in spec:
        return _load(spec, spec)
    matches = [ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP) if ep.name == spec]
    try:
        factory = matches[0].load()
    except Exception as exc:  # a broken plugin distribution: report it by name
        raise InvalidValue(f"cannot load tracker plugin {spec!r} ({matches[0].value}): "
                         f"{type(exc).__name__}: {exc}") from None
    if not callable(factory):
        raise InvalidValue(f"tracker plugin {spec!r} ({matches[0].value}) is not callable")
    return factory


def create_tracker(spec: str, **overrides: Any) -> Tracker:
    """Build a tracker from a spec, with keyword overrides (see :func:`resolve_tracker`).

    Raises
    ------
    ValueError
        For a bad spec, overrides the factory does not take, or a factory that returns
        something without ``init`` and ``update``.
    """
    factory = resolve_tracker(spec)
    try:
        tracker = factory(**overrides)
    except TypeError as exc:
        raise InvalidValue(f"tracker {spec!r} rejected its options "
                         f"{sorted(overrides)}: {exc}") from None
    if not isinstance(tracker, Tracker):
        raise InvalidValue(f"tracker factory {spec!r} returned {type(tracker).__name__}, which "
                         f"has no init(frame, box) and update(frame)")
    return tracker


__all__ = ["ENTRY_POINT_GROUP", "Box", "BoxResult", "TrackOutput", "Tracker", "TrackerFactory",
           "check_spec", "confidence_level", "create_tracker", "plugin_names", "resolve_tracker",
           "spec_names"]
