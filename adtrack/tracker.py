"""The ADTrack tracker: sequences the stages and holds the per-sequence state.

Each stage is a module of pure functions on arrays; this class only runs them
in the reference code's order (SPEC sections 1-6) and keeps the model:

1. detection: sample at the motion-prior centre, pretreat (enhancer + mask),
   features, fused response of the two filters, Newton peak;
2. scale: DSST search around the new position;
3. model update: the detection sample shifted to the new position is blended
   into the model spectra, the dual filters are retrained with ADMM, and the
   scale model is updated.

With ``TrackerConfig.redetect`` (off in the faithful presets) a frame with a poor
peak-to-sidelobe ratio skips step 3, and after a loss the frozen filters search
the image for the target (:mod:`adtrack.redetect`).

Conventions: frames are ``(H, W, 3)`` uint8 RGB or ``(H, W)`` uint8 gray;
boxes are ``(x, y, w, h)`` 0-based float pixels; internal positions are the
target centre ``(row, col)`` in 0-based pixels.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from adtrack.admm import DualFilterTrainer, blend_spectra
from adtrack.config import TrackerConfig
from adtrack.detection import (
    fused_response_spectrum,
    newton_peak,
    response_map,
    response_quality,
)
from adtrack.enhancer import enhance, log_average_luminance
from adtrack.errors import InvalidValue
from adtrack.features import FeatureExtractor, is_colour_frame, windowed_spectra
from adtrack.frames import (
    centred_indices,
    matlab_round,
    sample_patch,
    validate_box,
    validate_frame,
)
from adtrack.geometry import Geometry, make_geometry
from adtrack.mask import mask_to_cells, target_aware_mask
from adtrack.redetect import Candidate, Redetector, Verdict
from adtrack.scale import ScaleFilter, make_scale_space, sample_scales, shift_scale_sample

#: Stages reported by :attr:`ADTrack.stage_seconds` (wall-clock seconds, summed over frames).
STAGES = ("pretreatment", "features", "training", "detection", "scale")


@dataclass(frozen=True)
class TrackResult:
    """What the tracker reports for one frame.

    Attributes
    ----------
    box : (4,) float64 ndarray
        ``(x, y, w, h)``, 0-based pixels, top-left corner.
    score : float
        Peak of the fused response (after Newton refinement).
    psr : float
        Peak-to-sidelobe ratio of the response, ``(peak - mean) / std`` over the
        grid outside an 11 x 11-cell window around the peak.
    apce : float
        Average peak-to-correlation energy, ``(max - min)^2 / mean((R - min)^2)``.
    confidence : float
        ``apce`` divided by the mean APCE of all earlier frames of the sequence
        (the LMCF criterion, Wang et al. CVPR 2017): about 1 while tracking well,
        falling towards 0 when the response loses its single sharp peak.  A value
        below about 0.3-0.4 for several frames indicates a likely loss.  1.0 on the
        first frame.  With ``TrackerConfig.redetect``, 0 on a searching frame whose
        best window was not good enough (:mod:`adtrack.redetect`).
    response : (rows, cols) float32 ndarray or None
        The fused response map, shifted so zero displacement is at the centre.
    """

    box: np.ndarray
    score: float
    psr: float
    apce: float
    confidence: float
    response: np.ndarray | None = None


#: Grid points per side on which :func:`search_contrast` samples a window.
_CONTRAST_POINTS = 64


def limit_box(box: np.ndarray, frame_shape: tuple[int, ...], min_side: float) -> np.ndarray:
    """The first ``(x, y, w, h)`` box within the tracker's limits (``TrackerConfig``, Limits).

    Along an axis where the box is longer than the image, or its centre is outside
    the image, the box is cut to its part inside the image (``[0, W]``, ``[0, H]``);
    any other box is returned unchanged.

    Raises
    ------
    ValueError
        If the width or height (after that cut) is below ``min_side`` pixels.
    """
    x, y, w, h = (float(v) for v in box)
    height, width = frame_shape[:2]
    if w > width or not 0 <= x + w / 2 <= width - 1:
        x, w = max(x, 0.0), min(x + w, float(width)) - max(x, 0.0)
    if h > height or not 0 <= y + h / 2 <= height - 1:
        y, h = max(y, 0.0), min(y + h, float(height)) - max(y, 0.0)
    if w < min_side or h < min_side:
        raise InvalidValue(
            f"box width and height (inside the {width}x{height} image) must be at least "
            f"TrackerConfig.min_box_side = {min_side:g} px, got w={w:g}, h={h:g}"
        )
    return np.array([x, y, w, h])


def search_contrast(image: np.ndarray, centre: np.ndarray, size_hw: np.ndarray) -> float:
    """Standard deviation (gray levels) of the raw pixels of a window, all channels.

    The ``size_hw`` window around ``centre`` (``(row, col)`` px, replicated borders
    as the samples are cut) is read on a regular grid of at most
    ``_CONTRAST_POINTS`` x ``_CONTRAST_POINTS`` points, so the cost does not depend
    on the window size.
    """
    picks = []
    for c, n, limit in zip(centre, size_hw, image.shape[:2], strict=True):
        idx = centred_indices(float(c), max(int(n), 1), limit)
        picks.append(idx[np.linspace(0, idx.size - 1, min(idx.size, _CONTRAST_POINTS)).astype(int)])
    window = image.take(picks[0], axis=0).take(picks[1], axis=1).ravel().astype(np.int64)
    # Exact integer sums (no float64 temporaries): n^2 var = n sum(x^2) - sum(x)^2.
    n, total, squares = window.size, int(window.sum()), int(window @ window)
    return float(np.sqrt((n * squares - total * total) / (n * n)))


@dataclass(frozen=True)
class _Detection:
    """One window's detection: the sample spectra and where and how well the response peaks."""

    z: np.ndarray
    z_m: np.ndarray | None
    centre: np.ndarray
    translation: np.ndarray
    score: float
    psr: float
    apce: float
    response: np.ndarray

    @property
    def peak_centre(self) -> np.ndarray:
        """The target centre the peak points to, ``(row, col)`` px."""
        return self.centre + self.translation


class ADTrack:
    """ADTrack (ICRA 2021) and its ablation variants down to BACF.

    Parameters
    ----------
    config : TrackerConfig, optional
        Parameters; the default reproduces the official code.  Use
        :func:`adtrack.create` to build one from a preset name.

    Examples
    --------
    >>> tracker = adtrack.create("adtrack")          # doctest: +SKIP
    >>> tracker.init(first_frame, (x, y, w, h))      # doctest: +SKIP
    >>> result = tracker.update(next_frame)          # doctest: +SKIP
    >>> result.box, result.confidence                # doctest: +SKIP
    """

    #: Confidence while tracking well (:attr:`TrackResult.confidence` is normalised to ~1;
    #: the loss detector's thresholds are fractions of it, :mod:`adtrack.interface`).
    confidence_level = 1.0

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.base_config = config or TrackerConfig()
        self.config = self.base_config
        self.stage_seconds: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        self._features = FeatureExtractor(
            cell_size=self.config.cell_size,
            use_gray=self.config.use_gray,
            use_hog=self.config.use_hog,
            use_cn=self.config.use_cn,
            hog_orientations=self.config.hog_orientations,
            cn_table=self.config.cn_table,
        )
        self._initialised = False

    # ----------------------------------------------------------------- public

    @property
    def is_dark(self) -> bool:
        """Whether the sequence is pretreated with the enhancer (decided at :meth:`init`)."""
        return self._enhanced

    def init(self, frame: np.ndarray, box: Any) -> TrackResult:
        """Start tracking ``box`` (``(x, y, w, h)``, 0-based pixels) in ``frame``.

        Raises
        ------
        TypeError, ValueError
            For a frame that is not ``(H, W, 3)``/``(H, W)`` uint8 or is empty, and
            for a box that is non-finite, non-positive or entirely outside the image;
            ``ValueError`` for a side below ``TrackerConfig.min_box_side``.  A box larger
            than the image is cut to the image (see :func:`limit_box`).
        """
        frame = validate_frame(frame)
        x, y, w, h = limit_box(
            validate_box(box, frame.shape), frame.shape, self.base_config.min_box_side
        )
        self._frame_shape = frame.shape
        self._colour = is_colour_frame(frame)
        image = self._image(frame)
        self._enhanced = self._decide_enhancement(frame)
        cfg = self.config

        self._pos = np.floor([y + np.floor(h / 2), x + np.floor(w / 2)])
        self._velocity = np.zeros(2)
        target_hw = np.maximum(np.floor([h, w]), 1.0)
        self._geo: Geometry = make_geometry(target_hw, np.array([h, w]), cfg)
        self._scale = self._geo.initial_scale
        self._space = make_scale_space(
            target_hw, self._geo.base_target_hw, self._geo.patch_hw, frame.shape[:2], cfg
        )
        self._trainer = DualFilterTrainer(
            self._geo.grid_hw, self._geo.support_hw, self._geo.label_f, cfg
        )
        self._scale_filter = ScaleFilter(self._space, cfg)

        xf, xf_m = self._sample(image, self._pos)
        self._model_xf, self._model_xf_m = xf, xf_m
        self._train()
        xs = self._scale_sample(image)
        self._scale_filter.update(xs)
        self._apce_sum, self._apce_count = 0.0, 0
        self._redetector = Redetector(cfg, self._pos, self._scale) if cfg.redetect else None
        self._initialised = True
        return TrackResult(box=self._box(), score=1.0, psr=0.0, apce=0.0, confidence=1.0)

    def update(self, frame: np.ndarray) -> TrackResult:
        """Track the target into ``frame`` and update the model; return this frame's result.

        Raises
        ------
        RuntimeError
            If called before :meth:`init`.
        TypeError, ValueError
            For an invalid frame or one whose shape differs from the first frame's.
        """
        if not self._initialised:
            raise RuntimeError("ADTrack.update() called before init()")
        frame = validate_frame(frame, self._frame_shape)
        image = self._image(frame)
        if self._redetector is not None and self._redetector.searching:
            if not self._has_signal(image, self._pos, np.asarray(image.shape[:2])):
                return self._no_signal()
            return self._search(image)
        geo, cfg = self._geo, self.config

        previous = self._pos
        centre = previous + self._velocity if cfg.motion_prior else previous
        window_hw = matlab_round(np.asarray(geo.patch_hw) * self._scale)
        if not self._has_signal(image, centre, window_hw):
            return self._no_signal()
        found = self._detect(image, centre)
        if not np.isfinite(found.response).all():
            return self._no_signal()
        z, z_m = found.z, found.z_m
        psr, apce, response = found.psr, found.apce, found.response
        translation = found.translation
        translation = self._place(centre + translation, centre, translation, previous)
        confidence = self._confidence(apce)
        if self._redetector is not None:
            verdict = self._redetector.judge(psr)
            if verdict is not Verdict.RELIABLE:
                return self._unlearnt(verdict, found.score, psr, apce, confidence, response)

        start = time.perf_counter()
        xs = self._scale_sample(image)
        best = self._scale_filter.best_scale(xs)
        scale = self._scale * self._space.factors[best]
        self._scale = float(np.clip(scale, self._space.min_factor, self._space.max_factor))
        self._tick("scale", start)
        # again with the new size: a smaller box at the clamp may no longer touch the image
        translation = self._place(self._pos, centre, translation, previous)
        result_box = self._box()

        start = time.perf_counter()
        shift = 2 * np.pi * translation / (self._scale * np.asarray(geo.patch_hw))
        phase = np.exp(1j * shift[0] * geo.row_freqs)[:, None] * np.exp(
            1j * shift[1] * geo.col_freqs[: z.shape[2]]
        )[None, :]
        phase = phase.astype(np.complex64)
        self._model_xf = blend_spectra(self._model_xf, z, phase, cfg.learning_rate)
        if z_m is not None:
            assert self._model_xf_m is not None  # made with the masked spectrum in init()
            self._model_xf_m = blend_spectra(self._model_xf_m, z_m, phase, cfg.learning_rate)
        self._tick("training", start)
        self._train()

        start = time.perf_counter()
        if cfg.scale_model_sample == "shift":
            xs = shift_scale_sample(
                image, self._pos, geo.base_target_hw, self._scale, self._space, xs, best,
                cfg.cell_size,
            )
        else:
            xs = self._scale_sample(image)
        self._scale_filter.update(xs)
        self._tick("scale", start)

        self._apce_sum += apce
        self._apce_count += 1
        if self._redetector is not None:
            self._redetector.remember(self._pos, self._scale, psr)
        return TrackResult(
            box=result_box,
            score=found.score,
            psr=psr,
            apce=apce,
            confidence=confidence,
            response=np.fft.fftshift(response),
        )

    # ------------------------------------------------------------ no signal

    def _has_signal(self, image: np.ndarray, centre: np.ndarray, size_hw: np.ndarray) -> bool:
        """Whether the window has contrast (``TrackerConfig.min_search_contrast``)."""
        threshold = self.config.min_search_contrast
        return threshold <= 0 or search_contrast(image, centre, size_hw) >= threshold

    def _no_signal(self) -> TrackResult:
        """Result of a frame with no signal: the held box, confidence 0, nothing learnt.

        Position and scale stay, the motion prior restarts from rest, and neither the
        model, the scale filter, the APCE mean nor the re-detection state changes.
        """
        self._velocity = np.zeros(2)
        return TrackResult(box=self._box(), score=0.0, psr=0.0, apce=0.0, confidence=0.0)

    def _place(self, pos: np.ndarray, centre: np.ndarray, translation: np.ndarray,
               previous: np.ndarray) -> np.ndarray:
        """Move to ``pos`` (row, col px) clamped by :meth:`_inside`; return the translation.

        The velocity is taken since ``previous``; the translation is from the search
        ``centre`` (``translation`` itself when nothing was clamped).
        """
        self._pos = self._inside(pos)
        self._velocity = self._pos - previous
        return translation if np.array_equal(self._pos, pos) else self._pos - centre

    def _inside(self, pos: np.ndarray) -> np.ndarray:
        """``pos`` (row, col px) clamped to the image grown by half the target size.

        The box so always overlaps (or touches) the image (``TrackerConfig``, Limits).
        The faithful code has no clamp; on the recorded sequences it changes only
        ``bacf`` on truck2, whose box ran off to x = 36649 px on a 1280 px frame.
        """
        height, width = self._frame_shape[:2]
        half = self._target_hw() / 2
        return np.clip(pos, -half, np.array([height - 1.0, width - 1.0]) + half)

    # ----------------------------------------------------------- re-detection

    def _unlearnt(
        self, verdict: Verdict, score: float, psr: float, apce: float, confidence: float,
        response: np.ndarray,
    ) -> TrackResult:
        """Result of a doubtful or lost frame: no model or scale update.

        Its APCE still enters the running mean (as on every tracked frame; only
        searching frames leave it out).  A lost frame puts the tracker back at the
        last reliable position and scale and starts the search (:mod:`adtrack.redetect`).
        """
        self._apce_sum += apce
        self._apce_count += 1
        if verdict is Verdict.LOST:
            redetector = self._redetector
            assert redetector is not None  # only the redetector's verdicts say LOST
            self._pos = redetector.reliable_pos.copy()
            self._scale = redetector.reliable_scale
            self._velocity = np.zeros(2)
            window_hw = matlab_round(np.asarray(self._geo.patch_hw) * self._scale)
            redetector.start_search(self._frame_shape[:2], window_hw)
        return TrackResult(
            box=self._box(), score=score, psr=psr, apce=apce, confidence=confidence,
            response=np.fft.fftshift(response),
        )

    def _search(self, image: np.ndarray) -> TrackResult:
        """One searching frame: detect with the frozen model in every window of the redetector.

        The window with the highest PSR is detected once more from a window centred
        on its peak (a target off a window's centre is damped by the cosine window).
        That candidate is reported when it passes the redetector's ``accept_psr``,
        with its APCE over the running mean APCE frozen at the loss as confidence;
        otherwise the held last reliable box with confidence 0 (no target found).
        Once the candidate is confirmed, tracking resumes from it on the next frame.
        """
        redetector = self._redetector
        assert redetector is not None  # searching frames exist only with a redetector
        best = max((self._detect(image, c) for c in redetector.windows()),
                   key=lambda found: found.psr)
        found = self._detect(image, best.peak_centre)
        candidate = Candidate(found.peak_centre, found.psr)
        if redetector.observe(candidate, self._target_hw()):
            self._pos = self._inside(candidate.centre)
            self._velocity = np.zeros(2)
        accepted = candidate.psr >= redetector.accept_psr
        return TrackResult(
            box=self._box(self._inside(candidate.centre) if accepted else self._pos),
            score=found.score,
            psr=found.psr, apce=found.apce,
            confidence=self._confidence(found.apce) if accepted else 0.0,
            response=np.fft.fftshift(found.response),
        )

    def _detect(self, image: np.ndarray, centre: np.ndarray) -> _Detection:
        """Detect the target in the window centred at ``centre`` (row, col px) with the filters."""
        geo, cfg = self._geo, self.config
        z, z_m = self._sample(image, centre)
        start = time.perf_counter()
        spectrum = fused_response_spectrum(self._g, z, self._g_m, z_m, cfg.response_weight)
        response = response_map(spectrum, geo.grid_hw)
        peak = newton_peak(response, geo.row_freqs, geo.col_freqs, cfg.newton_iterations)
        translation = matlab_round(np.array([peak.row, peak.col]) * cfg.cell_size * self._scale)
        psr, apce = response_quality(response)
        self._tick("detection", start)
        return _Detection(z, z_m, centre, translation, peak.value, psr, apce, response)

    # ---------------------------------------------------------------- stages

    def _decide_enhancement(self, frame: np.ndarray) -> bool:
        """Decide once per sequence whether features come from the enhanced image.

        In ``"auto"`` mode (journal all-day tracker) the first frame's
        log-average luminance decides; a bright sequence also switches to the
        configuration's ``bright_overrides``.
        """
        mode = self.base_config.enhance
        if mode == "always":
            self.config = self.base_config
            return True
        if mode == "never":
            self.config = self.base_config
            return False
        luminance = log_average_luminance(frame, self.base_config.enhancer_delta)
        dark = luminance < self.base_config.dark_threshold
        overrides = dict(self.base_config.bright_overrides or {})
        self.config = (
            self.base_config if dark else dataclasses.replace(self.base_config, **overrides)
        )
        return dark

    def _image(self, frame: np.ndarray) -> np.ndarray:
        """The frame as the features see it: colour, or one gray channel."""
        if self._colour or frame.ndim == 2:
            return frame
        return np.ascontiguousarray(frame[:, :, 0])

    def _sample(
        self, image: np.ndarray, centre: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Windowed feature spectra ``(C, rows, cols//2+1)`` of the patch around ``centre``.

        Returns the context spectrum and, when the target-focused filter is on,
        the masked one.
        """
        geo, cfg = self._geo, self.config
        start = time.perf_counter()
        crop_hw = matlab_round(np.asarray(geo.patch_hw) * self._scale)
        patch = sample_patch(image, centre, crop_hw, geo.patch_hw)
        mask = None
        if self._enhanced or cfg.target_filter:
            pre = enhance(patch, cfg.enhancer_delta)
            features_from = pre.image if self._enhanced else patch
            if cfg.target_filter:
                target = matlab_round(self._target_hw() / self._scale)
                mask = target_aware_mask(
                    pre.delta, target, cfg.mask_sigmas, cfg.mask_centre_fraction,
                    cfg.mask_target_ratio,
                )
                mask = mask_to_cells(mask, geo.grid_hw)
        else:
            features_from = patch
        self._tick("pretreatment", start)

        start = time.perf_counter()
        xf, xf_m = windowed_spectra(self._features(features_from), geo.cos_window, mask)
        self._tick("features", start)
        return xf, xf_m

    def _train(self) -> None:
        start = time.perf_counter()
        self._g, self._g_m = self._trainer.train(self._model_xf, self._model_xf_m)
        self._tick("training", start)

    def _scale_sample(self, image: np.ndarray) -> np.ndarray:
        return sample_scales(
            image, self._pos, self._geo.base_target_hw, self._scale, self._space,
            self._enhanced, self.config.cell_size, self.config.enhancer_delta,
        )

    def _confidence(self, apce: float) -> float:
        """``apce`` over the running mean APCE of the tracked frames (1.0 before any; 0 if NaN)."""
        confidence = apce / (self._apce_sum / self._apce_count) if self._apce_count else 1.0
        return float(confidence) if np.isfinite(confidence) else 0.0

    def _target_hw(self) -> np.ndarray:
        return matlab_round(self._geo.base_target_hw * self._scale)

    def _box(self, centre: np.ndarray | None = None) -> np.ndarray:
        """``(x, y, w, h)`` px of the current target size at ``centre`` (default: the position)."""
        row, col = self._pos if centre is None else centre
        th, tw = self._target_hw()
        return np.array([col - tw / 2, row - th / 2, tw, th])

    def _tick(self, stage: str, start: float) -> None:
        self.stage_seconds[stage] += time.perf_counter() - start
