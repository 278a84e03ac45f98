"""``adtrack_plus``: our night tracker, ADTrack with additions beyond the paper.

:class:`ADTrackPlus` is :class:`adtrack.tracker.ADTrack` (same stages, same model)
with the choices of :class:`adtrack.config.PlusConfig` on top; the rest of the
preset (re-detection thresholds, scale model size) are ordinary
:class:`~adtrack.config.TrackerConfig` fields.  What each addition changes and its
measured effect are in ``docs/adtrack_plus.md``.

Illumination judged per frame (``PlusConfig.illumination = "frame"``): the faithful
tracker decides once, at :meth:`~adtrack.tracker.ADTrack.init`, whether features come
from the enhanced image (ICRA code: always; journal code: from the first frame's
log-average luminance).  Here the journal's judge is applied to every frame, with
hysteresis (:func:`judge_dark`), and its verdict drives the pretreatment of that
frame: a dark frame is blurred (``dark_denoise_sigma``) and enhanced; a bright one is
enhanced only with ``bright_enhance``.  :attr:`ADTrackPlus.dark_history` keeps the verdicts.

Conventions: frames ``(H, W, 3)`` uint8 RGB or ``(H, W)`` uint8 gray; boxes
``(x, y, w, h)`` 0-based float pixels; centres ``(row, col)`` 0-based pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from adtrack.camera_motion import check_homography, map_centre
from adtrack.config import PlusConfig, TrackerConfig
from adtrack.enhancer import log_average_luminance
from adtrack.errors import InvalidValue
from adtrack.frames import matlab_round, validate_box, validate_frame
from adtrack.redetect import Redetector, Verdict
from adtrack.tracker import ADTrack, TrackResult, limit_box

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


def judge_noisy(seen: float, was_noisy: bool | None, above: float, margin: float) -> bool:
    """Whether a dark frame is blurred, given the noise the features see and the last verdict.

    ``seen`` and ``above`` in gray levels, ``margin >= 1``.  With no verdict to keep
    (``was_noisy`` None: the first dark frame) noisy above ``above``; otherwise the last
    verdict stands until ``seen`` rises above ``above * margin`` or falls below
    ``above / margin`` (hysteresis on both sides: a blur switched on or off mid-track
    changes the features the model learnt from).
    """
    if was_noisy is None or seen > above * margin or seen < above / margin:
        return seen > above
    return was_noisy


def illumination_changed(before: float, after: float, step: float) -> bool:
    """Whether a log-average luminance went from ``before`` to ``after`` by a factor ``step``.

    True when ``after / before >= step`` or ``<= 1 / step`` (``step > 1``; levels > 0,
    as :func:`frame_log_average` returns at least its offset 0.001).
    """
    return abs(math.log(after / before)) >= math.log(step)


def frame_log_average(frame: np.ndarray) -> float:
    """Log-average luminance (0..1) of a frame read on a grid of at most ``_JUDGE_POINTS`` px.

    The journal all-day tracker's statistic (:func:`adtrack.enhancer.log_average_luminance`)
    on every ``k``-th row and column, ``k = max(1, side // _JUDGE_POINTS)``, so the cost
    stays bounded whatever the frame size.
    """
    step = [max(1, side // _JUDGE_POINTS) for side in frame.shape[:2]]
    return log_average_luminance(frame[:: step[0], :: step[1]])  # read in place, no copy


class HysteresisRedetector(Redetector):
    """:class:`~adtrack.redetect.Redetector` whose loss needs evidence over time, not a run.

    A frame is doubtful when both its PSR is below ``redetect_below`` x the reference and
    its confidence (:attr:`confidence`, the tracker's APCE ratio, set before each
    :meth:`judge`) is below ``doubtful_confidence``.  A doubtful frame adds one to a count
    and a reliable one takes one off (never below 0); the loss is declared when the count
    reaches ``redetect_after``.  The faithful rule (``redetect_after`` doubtful frames in a
    row, PSR only) is broken by any single good frame inside an occlusion, and with a short
    run it fires on the brief dips of recorded sequences (truck2 dips for 8 frames at 10 fps).
    """

    def __init__(
        self, config: TrackerConfig, pos: np.ndarray, scale: float, plus: PlusConfig
    ) -> None:
        super().__init__(config, pos, scale)
        self.doubtful_confidence = plus.doubtful_confidence
        self.search_hysteresis = plus.search_hysteresis
        #: Confidence of the frame about to be judged (the tracker sets it).
        self.confidence = 1.0
        #: Target centre ``(row, col)`` px the tracker had when the loss was declared.
        self.tracked_at_loss: np.ndarray | None = None
        self._learn_only = False

    def restart_reference(self) -> None:
        """Forget the reference PSR and the loss count: the next frames build them anew.

        For a change of the scene's illumination (:class:`ADTrackPlus`): the PSR of the
        frames before it is no measure for those after.  The next ``redetect_memory``
        frames are reliable (warm-up), as after :meth:`~adtrack.tracker.ADTrack.init`.
        Only for a tracked frame: while searching, the acceptance keeps the reference of the
        loss.
        """
        self._remembered, self.reference_psr, self._doubtful = 0, None, 0

    def judge(self, psr: float) -> Verdict:
        """Classify a tracked frame by its PSR and :attr:`confidence` (see the class docstring)."""
        warming_up = self.reliable_frames < self.config.redetect_memory
        if (warming_up or psr >= self.config.redetect_below * (self.reference_psr or 0.0)
                or self.confidence >= self.doubtful_confidence):
            self._doubtful = max(self._doubtful - 1, 0)
            return Verdict.RELIABLE
        self._doubtful += 1
        if self._doubtful < self.config.redetect_after:
            self._learn_only = True
            return Verdict.RELIABLE
        self._doubtful = 0
        self.searching = True
        return Verdict.LOST

    def remember(self, pos: np.ndarray, scale: float, psr: float) -> None:
        """As :meth:`Redetector.remember` after a reliable frame; nothing after a doubtful one."""
        if self._learn_only:
            self._learn_only = False
            return
        super().remember(pos, scale, psr)

    def keep_psr(self) -> float:
        """PSR continuing a confirmation: ``redetect_below`` x the reference (hysteresis).

        With ``PlusConfig.search_hysteresis`` a candidate must reach ``redetect_accept``
        x the reference once, and then only the level at which a tracked frame counts as
        reliable; otherwise :attr:`accept_psr` on every frame (the base rule).
        """
        if self.search_hysteresis:
            return self.config.redetect_below * (self.reference_psr or 0.0)
        return self.accept_psr

    def start_psr(self, centre: np.ndarray, target_hw: np.ndarray) -> float:
        """PSR to start a confirmation: :meth:`keep_psr` near :attr:`tracked_at_loss`.

        With ``search_hysteresis``, a candidate within one target side (``max(target_hw)``
        px) of the centre tracked when the loss was declared needs only the reliable
        level (the target may never have left: the loss was a dip, and the rolled-back
        model sees it there); a jump anywhere else needs :attr:`accept_psr`.
        """
        if self.tracked_at_loss is not None and bool(
                np.linalg.norm(centre - self.tracked_at_loss) <= float(np.max(target_hw))):
            return self.keep_psr()
        return self.accept_psr

    def _anchors(self) -> list[np.ndarray]:
        """As :meth:`Redetector._anchors`, and the centre tracked when the loss was declared."""
        centres = super()._anchors()
        if self.tracked_at_loss is not None:
            centres.insert(1, self.tracked_at_loss)
        return centres


#: Immerkaer's noise-estimation mask (the difference of two Laplacians); its response to
#: an image of white noise of standard deviation s has standard deviation 6 s.
_NOISE_MASK = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], dtype=np.float32)

#: Side (pixels) of the central region of a frame whose noise is estimated.
_NOISE_REGION = 256


def noise_sigma(image: np.ndarray) -> float:
    """Standard deviation of the sensor noise (gray levels) of a uint8 image, estimated.

    J. Immerkaer, "Fast noise variance estimation", CVIU 64(2), 1996:
    ``sqrt(pi / 2) / 6 * mean(|I * M|)`` over the interior, ``M`` the mask
    :data:`_NOISE_MASK`, on the luminance of the central ``_NOISE_REGION`` square
    (fine texture counts as noise too, so it is read with the dark verdict only).
    """
    rows, cols = image.shape[:2]
    top, left = max((rows - _NOISE_REGION) // 2, 0), max((cols - _NOISE_REGION) // 2, 0)
    region = image[top : top + _NOISE_REGION, left : left + _NOISE_REGION]
    if region.ndim == 3:
        region = cv2.cvtColor(region, cv2.COLOR_RGB2GRAY)
    if min(region.shape) < 3:
        return 0.0
    response = cv2.filter2D(region.astype(np.float32), -1, _NOISE_MASK)[1:-1, 1:-1]
    return float(np.sqrt(np.pi / 2) / 6 * np.abs(response).mean())


@dataclass(frozen=True)
class _Snapshot:
    """A kept copy of the model: filters, model spectra and scale filter (arrays, not copied).

    The tracker replaces these arrays rather than writing into them, so references suffice.
    """

    g: np.ndarray
    g_m: np.ndarray | None
    xf: np.ndarray
    xf_m: np.ndarray | None
    scale_num: np.ndarray | None
    scale_den: np.ndarray | None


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
            raise InvalidValue("ADTrackPlus needs TrackerConfig.plus (a PlusConfig); got None")
        if config.enhance != "always" or config.bright_overrides is not None:
            raise InvalidValue(
                "ADTrackPlus decides the enhancer per frame (PlusConfig); TrackerConfig.enhance "
                f"must be 'always' and bright_overrides None, got {config.enhance!r}, "
                f"{config.bright_overrides!r}"
            )
        super().__init__(config)
        self.plus: PlusConfig = config.plus
        #: Per frame since :meth:`init`: whether it was judged dark.
        self.dark_history: list[bool] = []
        #: Frame indices (0 = the :meth:`init` frame) at which a loss was declared and the
        #: re-detection search began (``TrackerConfig.redetect``).
        self.loss_frames: list[int] = []
        #: Frame indices at which the illumination changed by ``PlusConfig.illumination_step``
        #: or more and the loss evidence restarted.
        self.illumination_steps: list[int] = []
        #: Per frame since :meth:`init`: whether it was blurred as dark and noisy (:meth:`_image`).
        self.noisy_history: list[bool] = []
        self._noisy: bool | None = None
        self._dark = False
        self._level = 0.0

    def init(self, frame: np.ndarray, box: Any) -> TrackResult:
        """Start tracking as :meth:`ADTrack.init`, the first frame judged first."""
        frame = validate_frame(frame)
        w, h = limit_box(validate_box(box, frame.shape), frame.shape,
                         self.base_config.min_box_side)[2:]
        # The first frame's resampling factor (Geometry.initial_scale), for _image.
        self._scale = math.sqrt(w * h) * self.config.search_area_scale / self.config.template_size
        self._level = frame_log_average(frame)
        self._dark = self._judge(self._level, was_dark=True)
        self.dark_history, self.loss_frames, self.illumination_steps = [self._dark], [], []
        self.noisy_history, self._noisy = [], None
        self._snapshots: list[_Snapshot] = []
        result = super().init(frame, box)
        if self._redetector is not None and self.plus.loss_evidence == "count":
            self._redetector = HysteresisRedetector(
                self.config, self._pos, self._scale, self.plus
            )
        return result

    def _confidence(self, apce: float) -> float:
        """The base confidence, also handed to a :class:`HysteresisRedetector` to judge with."""
        confidence = super()._confidence(apce)
        if isinstance(self._redetector, HysteresisRedetector):
            self._redetector.confidence = confidence
        return confidence

    def update(self, frame: np.ndarray) -> TrackResult:
        """Track into ``frame`` as :meth:`ADTrack.update`, after judging its illumination."""
        step, red = self.plus.illumination_step, self._redetector
        if self._initialised and (self.plus.illumination == "frame" or step):
            frame = validate_frame(frame, self._frame_shape)
            level, self._level = self._level, frame_log_average(frame)
            if (step and isinstance(red, HysteresisRedetector) and not red.searching
                    and illumination_changed(level, self._level, step)):
                self.illumination_steps.append(len(self.dark_history))
                red.restart_reference()
                self._snapshots = []
                self._restart_confidence()
            if self.plus.illumination == "frame":
                self._dark = self._judge(self._level, was_dark=self._dark)
                self._enhanced = self._dark or self.plus.bright_enhance
        searching = red is not None and red.searching
        reliable = red.reliable_frames if red is not None else 0
        result = super().update(frame)
        if red is not None and red.searching and not searching:
            self.loss_frames.append(len(self.dark_history))
            self._roll_back()
        elif red is not None and searching and not red.searching:
            self._restart_confidence()
        elif red is not None and red.reliable_frames > reliable:
            self._keep_snapshot(red.reliable_frames)
        self.dark_history.append(self._dark)
        return result

    def camera_motion(self, homography: Any) -> None:
        """Take the camera's rotation since the previous frame, before the next :meth:`update`.

        ``homography`` is the 3x3 image-to-image map of that rotation, previous frame ->
        the frame about to be tracked (pixels, 0-based, :mod:`adtrack.camera_motion`).
        With ``PlusConfig.camera_motion``, while tracking, the centre is mapped by it and
        rounded to whole pixels: the next detection then starts at the mapped centre plus
        the motion prior's velocity, which is thereby the target's own image motion in the
        rotation-compensated frame. The rounding keeps the centre on the whole pixels the
        detection measures from (it samples at the floor of the centre and adds a whole
        translation; a fractional centre would offset the box by its fraction: in
        ``far_low_res``, a 2-3 px car, that cost 0.07 of lock fraction over seeds 0-9).
        While searching after a declared loss nothing moves: the camera keeps turning to
        follow where the target went (the servo's hold and search), so its image position
        is a better guess than where a static point would be (``bridge_occlusion`` seed 0,
        160x120: mapping the re-detection's centres too lost the re-acquisition, lock
        0.70 -> 0.41, ``docs/adtrack_plus.md``). Without the field, or before
        :meth:`init`, the matrix is checked and ignored.

        Raises
        ------
        InvalidValue
            For a matrix that is not 3x3, finite and invertible.
        """
        matrix = check_homography(homography)
        if not (self.plus.camera_motion and self._initialised):
            return
        if self._redetector is None or not self._redetector.searching:
            mapped = matlab_round(map_centre(matrix, self._pos))
            if np.all(np.isfinite(mapped)):  # not sent to infinity (behind the camera)
                self._pos = self._inside(mapped)

    def _restart_confidence(self) -> None:
        """With ``PlusConfig.restart_confidence``: the APCE mean restarts (next confidence 1).

        Called at a re-acquisition and at an illumination step: the confidence is then
        relative to the frames since, not to a target seen elsewhere or under other light.
        """
        if self.plus.restart_confidence:
            self._apce_sum, self._apce_count = 0.0, 0

    def _keep_snapshot(self, reliable_frames: int) -> None:
        """Every ``rollback_frames`` reliable frames, keep the model (the last two copies)."""
        every = self.plus.rollback_frames
        if every and reliable_frames % every == 0:
            snapshot = _Snapshot(
                self._g, self._g_m, self._model_xf, self._model_xf_m,
                self._scale_filter.num, self._scale_filter.den,
            )
            self._snapshots = [*self._snapshots[-1:], snapshot]

    def _roll_back(self) -> None:
        """After a declared loss: the filters and scale model of the older kept copy.

        That copy is between ``rollback_frames`` and twice that many reliable frames old;
        with none that old yet, the model stays as it is.
        """
        if len(self._snapshots) < 2:
            return
        old = self._snapshots[0]
        self._g, self._g_m, self._model_xf, self._model_xf_m = old.g, old.g_m, old.xf, old.xf_m
        self._scale_filter.num, self._scale_filter.den = old.scale_num, old.scale_den
        self._snapshots = [old]

    def _decide_enhancement(self, frame: np.ndarray) -> bool:
        """At :meth:`init`: enhanced if the first frame is dark or ``bright_enhance``."""
        super()._decide_enhancement(frame)
        return self._dark or self.plus.bright_enhance

    def _image(self, frame: np.ndarray) -> np.ndarray:
        """The frame as the features see it; a dark, noisy frame blurred (``dark_denoise_*``).

        The noise the features see is the frame's (:func:`noise_sigma`) divided by the
        current scale (frame pixels per patch pixel) when that is above 1, as the search
        window is then area-averaged down to the template and its noise falls by that
        factor.  The verdict is :func:`judge_noisy`'s, with hysteresis only while the scale
        is above 1 (the seen noise then moves with the scale every frame): the first dark
        frame (at ``init`` or after a bright one) is judged by ``dark_denoise_above``
        alone, later ones keep the verdict until the noise leaves the band
        ``dark_denoise_above`` / x ``dark_denoise_margin``.  :attr:`noisy_history` keeps
        the verdicts (this is called once per frame, by ``init`` and ``update``).
        """
        image = super()._image(frame)
        sigma = self.plus.dark_denoise_sigma
        if not (self._dark and sigma > 0):
            self._noisy = None
            self.noisy_history.append(False)
            return image
        seen = noise_sigma(image) / max(self._scale, 1.0)
        margin = self.plus.dark_denoise_margin if self._scale > 1 else 1.0
        self._noisy = judge_noisy(seen, self._noisy, self.plus.dark_denoise_above, margin)
        self.noisy_history.append(self._noisy)
        return cv2.GaussianBlur(image, (0, 0), sigma) if self._noisy else image

    def _unlearnt(
        self, verdict: Verdict, score: float, psr: float, apce: float, confidence: float,
        response: np.ndarray,
    ) -> TrackResult:
        """As :meth:`ADTrack._unlearnt`; a declared loss also keeps the centre tracked so far.

        The search then looks there in every frame too (:class:`HysteresisRedetector`),
        besides the last reliable centre it goes back to.
        """
        if verdict is Verdict.LOST and isinstance(self._redetector, HysteresisRedetector):
            self._redetector.tracked_at_loss = self._pos.copy()
        return super()._unlearnt(verdict, score, psr, apce, confidence, response)

    def _judge(self, level: float, was_dark: bool) -> bool:
        """Dark verdict of a frame of log-average luminance ``level`` (with hysteresis)."""
        return judge_dark(level, was_dark, self.config.dark_threshold, self.plus.bright_margin)
