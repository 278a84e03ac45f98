"""Tracker configuration: one validated dataclass for the whole ADTrack/BACF family.

Every field defaults to the official ICRA 2021 code's value.  Where the paper
and the code disagree (SPEC section 8) the field is named after the topic and
its docstring gives both values, so a paper-faithful variant is one override
away, e.g. ``adtrack.create("adtrack", mask_sigmas=3.0, learning_rate=0.02)``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from types import MappingProxyType
from typing import Any

from adtrack.fields import check_fields, invalid, meta_of, spec


@dataclass(frozen=True)
class PlusConfig:
    """Our additions beyond the paper, read by :class:`adtrack.plus.ADTrackPlus` only.

    A frame is *dark* when the log-average luminance of the raw frame (the journal's
    judge, :func:`adtrack.plus.frame_log_average`) is below ``TrackerConfig.dark_threshold``
    (0.148), and bright again above ``dark_threshold * bright_margin`` (hysteresis).

    ``illumination`` ("frame"): judged on every frame; "sequence": once, on the first.
    ``bright_margin`` (1.5, ``>= 1``): see above.
    ``bright_enhance`` (True): bright frames are enhanced too (the ICRA code's "always");
    False enhances dark frames only (the journal's rule, applied per frame).
    ``dark_denoise_sigma`` (0 px): standard deviation of a Gaussian blur of a dark frame
    before any feature is computed (frame pixels; 0: none), applied when the frame's
    estimated noise as the features see it (:meth:`adtrack.plus.ADTrackPlus._image`: the
    frame's, :func:`adtrack.plus.noise_sigma`, over the scale when the window is
    area-averaged down to the template) is above ``dark_denoise_above`` (2 gray levels);
    where the window is area-averaged (scale > 1) with hysteresis on both sides
    (:func:`adtrack.plus.judge_noisy`): after the first dark frame the verdict changes only
    when the noise rises above ``dark_denoise_above * dark_denoise_margin`` (1.5: 3) or
    falls below ``dark_denoise_above / dark_denoise_margin`` (1.33).
    ``loss_evidence`` ("count"): with ``TrackerConfig.redetect``, doubtful frames add to and
    reliable frames take from a count that declares the loss at ``redetect_after``
    (:class:`adtrack.plus.HysteresisRedetector`); "run": the faithful rule,
    ``redetect_after`` doubtful frames in a row.
    ``doubtful_confidence`` (0.5): with "count", a frame is doubtful only when its
    confidence (APCE over its running mean) is also below this.
    ``rollback_frames`` (10 frames; 0: off): with ``TrackerConfig.redetect``, a declared
    loss also puts the filters and the scale model back to a copy taken at least this
    many reliable frames before it (copies are kept every ``rollback_frames`` reliable
    frames), so the search runs with a model learnt before the occluder came into view.
    ``illumination_step`` (1.5; 0: off): with "count", when the frame's log-average luminance
    changes by this factor or more from one tracked frame to the next (a lamp switching),
    the reference PSR and the loss count restart (a warm-up of ``redetect_memory`` frames,
    :meth:`adtrack.plus.HysteresisRedetector.restart_reference`) and the kept copies of
    ``rollback_frames`` are dropped: PSR under the old light says nothing about the new.
    ``search_hysteresis`` (True): while searching, a candidate must reach
    ``redetect_accept`` x the reference once, and the ``redetect_confirm`` frames that
    confirm it only ``redetect_below`` x; False: ``redetect_accept`` on every frame.
    ``restart_confidence`` (True): the running APCE mean of the confidence restarts at a
    re-acquisition and at an illumination step (as at ``init``: the next frame reads 1), so
    the confidence compares the target with itself since then, not with how it looked
    before the loss or under the old light (the loop's loss detector reads it).
    ``camera_motion`` (False): use the camera's rotation since the previous frame when the
    caller gives it (:meth:`adtrack.plus.ADTrackPlus.camera_motion`, the closed loop's IMU
    and gimbal): the search centre is the previous centre mapped by that homography plus
    the target's own image velocity measured in the rotation-compensated frame (while
    tracking; a search after a loss is left as it is). Recorded sequences give no
    rotation, so this changes nothing there.
    """

    illumination: str = spec("frame", "When a frame is judged dark: every frame, or once on "
                                      "the first (sequence).", choices=("frame", "sequence"))
    bright_margin: float = spec(1.5, "Bright again above dark_threshold x this (hysteresis).",
                                low=1.0)
    bright_enhance: bool = spec(True, "Enhance bright frames too (False: dark frames only).")
    dark_denoise_sigma: float = spec(0.0, "Gaussian blur of a noisy dark frame before the "
                                          "features (0: none).", unit="px", low=0.0)
    dark_denoise_above: float = spec(2.0, "Estimated noise (as the features see it) above "
                                          "which a dark frame is blurred.", unit="gray levels",
                                     low=0.0)
    dark_denoise_margin: float = spec(1.5, "Verdict kept until the noise leaves "
                                           "dark_denoise_above / x this (hysteresis).",
                                      low=1.0)
    rollback_frames: int = spec(10, "Age of the model copy a declared loss goes back to "
                                    "(0: off).", unit="frames", low=0)
    loss_evidence: str = spec("count", "Loss rule: count (doubtful add, reliable take) or run "
                                       "(doubtful frames in a row).", choices=("count", "run"))
    doubtful_confidence: float = spec(0.5, "With count: a frame is doubtful only below this "
                                           "confidence.", low=0.0)
    illumination_step: float = spec(1.5, "Luminance change factor between frames that "
                                         "restarts the reference (0: off; else > 1).",
                                    low=0.0)
    search_hysteresis: bool = spec(True, "Confirm a re-acquisition at redetect_below x the "
                                         "reference (False: redetect_accept).")
    restart_confidence: bool = spec(True, "Restart the confidence's running APCE mean at a "
                                          "re-acquisition and an illumination step.")
    camera_motion: bool = spec(False, "Move the search centre by the camera's rotation "
                                      "since the previous frame, when given.")

    def __post_init__(self) -> None:
        check_fields(self)
        if 0 < self.illumination_step <= 1:
            invalid(self, "illumination_step", "0 (off) or > 1")


@dataclass(frozen=True)
class TrackerConfig:
    """Parameters of :class:`adtrack.tracker.ADTrack` (units: pixels, cells of ``cell_size`` px).

    Each field's meaning, range and default are in its spec (``field_rows(TrackerConfig)``,
    the ``tracker`` keys of ``docs/scenarios.md``); what the specs do not say follows.

    Paper and code (SPEC section 8)
        The defaults are the ICRA code's. Where the paper differs: ``mask_sigmas`` 3.0
        (code 1.0), ``coupling`` mu = 200 (the code's ``eta``), ``learning_rate`` 0.02
        (code 0.024), ``scale_learning_rate`` 0.02 (code 0.023); ``enhancer_delta`` is
        "a small value" in the paper. ``motion_prior`` and ``scale_model_sample="shift"``
        are in the code only (:func:`adtrack.scale.shift_scale_sample`).
        ``admm_schedule="official"`` is the code's order (:mod:`adtrack.admm`), with the
        penalty ``admm_penalty`` x ``admm_penalty_growth`` per iteration up to
        ``admm_penalty_max``. The feature map is ``template_size / cell_size`` = 40 x 40
        cells.
    Journal all-day mode
        ``enhance="auto"`` enhances iff the first frame's log-average luminance is below
        ``dark_threshold``. ``mask_target_ratio`` is the journal code's statistics window
        (0.75 dark, 0.76 bright) instead of ``mask_centre_fraction`` (ICRA code);
        ``bright_overrides`` is its second parameter set, used when the first frame is
        bright.
    Re-detection (opt-in, not in the ADTrack code; :mod:`adtrack.redetect`)
        The reference PSR is the mean over the reliable frames, exponential with a time
        constant of ``redetect_memory`` frames once that many; it is frozen at a loss.
        Each searched window costs ~4 ms with the default geometry, plus one to refine
        the best.
    Ours (not in the paper or its code; ``adtrack_plus``, ``docs/adtrack_plus.md``)
        A :class:`PlusConfig` in ``plus`` makes :func:`adtrack.create` build an
        :class:`adtrack.plus.ADTrackPlus`; None (every faithful preset) the plain tracker.
        ``scale_model_min_area`` is ours too: a target of a smaller area is upsampled to
        it (aspect kept) for the scale model, so a target a few pixels wide still spans
        several fHOG cells.
    Limits (not in the ADTrack code, which has none; on the recorded sequences only the
    centre clamp below is ever reached, on one run; ``docs/bad_input.md``)
        ``min_box_side`` (1 px): :meth:`~adtrack.tracker.ADTrack.init` raises ``ValueError``
        for a first box narrower or shorter than this.  The reference code floors the box
        to whole pixels (a side under 1 px is a zero-size target there) while it sizes the
        search area from the exact box, so below 1 px the 160 x 160 search window (and the
        40 x 40 cell grid) would grow as ``1 / side`` (a 0.1 px box: 1600 x 1600, ~5 s
        per frame; 0.01 px: 16000 x 16000).  From 1 px up the window is at most
        ``template_size``.
        Box size: a first box wider or taller than the image, or centred outside it, is cut
        to its part inside the image (:func:`adtrack.tracker.limit_box`), so the frame-pixel
        crops (``search_area_scale`` x the box, and the scale samples) stay within a
        bounded multiple of the image area: per-frame time is bounded by the frame size
        whatever the box.  The search window in patch pixels is ``template_size`` (160),
        as the official code sets ``image_sample_size = 160^2``.  While tracking, the
        scale factor stays within the scale space's limits (the target at most the image
        size, the window at least 5 patch pixels, as in the code) and the target centre is
        clamped to the image grown by half the target size (``-h/2 <= row <= H - 1 + h/2``,
        likewise columns), so the box always overlaps or touches the image (on the
        recorded sequences this changes only ``bacf`` on truck2, which ran off to
        x = 36649 px).
        ``min_search_contrast`` (1.0 gray levels): a frame whose search window has a pixel
        standard deviation (raw frame, all channels, sampled on a grid of at most 64 x 64
        points) below this, or whose response is not finite, has no signal: the box stays
        where it was (size and position), nothing is learnt (filters, scale model,
        APCE mean, re-detection state) and the confidence is 0, which
        :mod:`envs.loss` reads as lost.  Real frames have JPEG and sensor noise far
        above it (the lowest over the ground-truth windows of the 9 recorded sequences is
        11.8, wakeboard10); 0 disables the check.
    """

    search_area_scale: float = spec(5.0, "Search window side over target side.", low=0.0,
                                    low_open=True)
    template_size: int = spec(160, "Side of the square resampled search window.", unit="px",
                              low=1)
    cell_size: int = spec(4, "Side of a feature cell.", unit="px", low=1)
    output_sigma_factor: float = spec(0.051, "Label sigma per cell of filter support.",
                                      low=0.0, low_open=True)

    use_gray: bool = spec(True, "Grayscale feature channel.")
    use_hog: bool = spec(True, "fHOG feature channels (31).")
    use_cn: bool = spec(True, "Colour-names feature channels (10).")
    hog_orientations: int = spec(9, "Contrast-insensitive fHOG orientation bins.", low=1)
    cn_table: str | None = spec(None, "Path of a 32768 x 10 colour-names table (.npy/.mat); "
                                      "null: $ADTRACK_CN_TABLE or the project's own table.")

    enhance: str = spec("always", "Use the enhanced image for features: always, never (BACF) "
                                  "or auto (iff the first frame is dark).",
                        choices=("always", "never", "auto"))
    dark_threshold: float = spec(0.148, "Log-average luminance below which a frame is dark.",
                                 low=0.0, high=1.0)
    enhancer_delta: float = spec(0.001, "Added before the logarithm of the log-average "
                                        "luminance.", low=0.0, low_open=True)
    mask_sigmas: float = spec(1.0, "Band of the target-aware mask, in standard deviations.",
                              low=0.0)
    mask_centre_fraction: tuple[float, float] = spec(
        (0.45, 0.55), "Statistics window of the mask, as fractions of the patch (lo < hi).",
        low=0.0, high=1.0)
    mask_target_ratio: float | None = spec(None, "Journal code: statistics window as a "
                                                 "centred box of this x the target size.",
                                           low=0.0, low_open=True)
    bright_overrides: Mapping[str, Any] | None = spec(
        None, "With enhance auto: field values that replace these when the first frame is "
              "bright.")

    target_filter: bool = spec(True, "Train the target-focused filter on masked features.")
    response_weight: float = spec(0.02, "Weight psi of the target-focused response.", low=0.0)
    coupling: float = spec(200.0, "Mutual constraint between the two filters (0: none).",
                           low=0.0)
    admm_iterations: int = spec(3, "ADMM iterations of the context filter.", low=0)
    admm_iterations_target: int = spec(3, "ADMM iterations of the target filter.", low=0)
    admm_lambda: float = spec(0.01, "Regularisation of the context filter.", low=0.0)
    admm_lambda_target: float = spec(0.01, "Regularisation of the target filter.", low=0.0)
    admm_penalty: float = spec(1.0, "Initial ADMM penalty.", low=0.0, low_open=True)
    admm_penalty_growth: float = spec(10.0, "Factor of the penalty per iteration.", low=1.0)
    admm_penalty_max: float = spec(10000.0, "Largest ADMM penalty.", low=0.0, low_open=True)
    admm_schedule: str = spec("official", "ADMM order: official (the code's) or alternate "
                                          "(the paper's, separate penalties).",
                              choices=("official", "alternate"))
    learning_rate: float = spec(0.024, "Filter learning rate.", low=0.0, high=1.0)

    motion_prior: bool = spec(True, "Search at the previous position plus the previous "
                                    "displacement.")
    newton_iterations: int = spec(5, "Sub-cell peak refinement iterations.", low=0)

    num_scales: int = spec(33, "Scales of the DSST scale filter.", low=1)
    scale_step: float = spec(1.03, "Ratio between neighbouring scales.", low=0.0,
                             low_open=True)
    scale_sigma_factor: float = spec(0.5, "Scale label sigma, in scales.", low=0.0,
                                     low_open=True)
    scale_lambda: float = spec(1e-4, "Regularisation of the scale filter.", low=0.0)
    scale_learning_rate: float = spec(0.023, "Scale filter learning rate.", low=0.0, high=1.0)
    scale_model_max_area: float = spec(512.0, "Largest area of the scale model sample.",
                                       unit="px^2", low=0.0, low_open=True)
    scale_model_min_area: float = spec(0.0, "Smaller targets are upsampled to this area for "
                                            "the scale model (0: the code's size).",
                                       unit="px^2", low=0.0)
    scale_model_sample: str = spec("shift", "Scale model sample: shift (the detection sample "
                                            "shifted, code) or resample (DSST).",
                                   choices=("shift", "resample"))

    redetect: bool = spec(False, "After a loss, search the image with the frozen filters.")
    redetect_below: float = spec(0.7, "Fraction of the reference PSR below which a frame "
                                      "learns nothing.", low=0.0)
    redetect_after: int = spec(3, "Such frames in a row that declare a loss.", unit="frames",
                               low=1)
    redetect_accept: float = spec(0.8, "Fraction of the reference PSR a searched window "
                                       "needs (>= redetect_below).", low=0.0)
    redetect_memory: int = spec(20, "Time constant of the reference PSR.", unit="frames",
                                low=1)
    redetect_confirm: int = spec(2, "Frames in a row a window needs to be re-acquired.",
                                 unit="frames", low=1)
    redetect_max_windows: int = spec(8, "Windows searched per frame.", low=2)

    min_box_side: float = spec(1.0, "Least side of a first box.", unit="px", low=0.0,
                               low_open=True)
    min_search_contrast: float = spec(1.0, "Least pixel standard deviation of a search "
                                           "window with signal (0: no check).",
                                      unit="gray levels", low=0.0)

    plus: PlusConfig | None = field(default=None, metadata=meta_of(
        "Our additions (ADTrackPlus); null: the plain tracker. In a scenario, a mapping of "
        "PlusConfig fields replaces the preset's whole PlusConfig."))

    def __post_init__(self) -> None:
        if isinstance(self.cn_table, os.PathLike):  # a path object is stored as its string
            object.__setattr__(self, "cn_table", os.fspath(self.cn_table))
        check_fields(self)
        if self.template_size % self.cell_size:
            invalid(self, "template_size", f"a multiple of cell_size ({self.cell_size})")
        if self.redetect_accept < self.redetect_below:
            invalid(self, "redetect_accept", f"at least redetect_below ({self.redetect_below:g})")
        lo, hi = self.mask_centre_fraction
        if not lo < hi:
            invalid(self, "mask_centre_fraction", "(lo, hi) with lo < hi")
        if self.bright_overrides is not None:
            unknown = sorted(set(self.bright_overrides) - set(self.field_names()))
            if unknown or "bright_overrides" in self.bright_overrides:
                invalid(self, "bright_overrides", f"a mapping of other TrackerConfig fields "
                                                  f"(not {unknown or ['bright_overrides']})")
            # Validate the bright configuration now rather than at the first bright frame.
            replace(self, bright_overrides=None, **self.bright_overrides)
            frozen = MappingProxyType(dict(self.bright_overrides))
            object.__setattr__(self, "bright_overrides", frozen)
        if self.scale_model_min_area > self.scale_model_max_area:
            invalid(self, "scale_model_min_area",
                    f"at most scale_model_max_area ({self.scale_model_max_area:g})")
        if not (self.use_gray or self.use_hog or self.use_cn):
            invalid(self, "use_cn", "True when use_gray and use_hog are False (one feature "
                                    "at least)")

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of all configuration fields (for override validation and CLIs)."""
        return tuple(f.name for f in fields(cls))
