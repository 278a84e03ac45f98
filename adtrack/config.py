"""Tracker configuration: one validated dataclass for the whole ADTrack/BACF family.

Every field defaults to the official ICRA 2021 code's value.  Where the paper
and the code disagree (SPEC section 8) the field is named after the topic and
its docstring gives both values, so a paper-faithful variant is one override
away, e.g. ``adtrack.create("adtrack", mask_sigmas=3.0, learning_rate=0.02)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from types import MappingProxyType
from typing import Any, Literal

from adtrack.errors import InvalidType, InvalidValue

EnhanceMode = Literal["always", "never", "auto"]
AdmmSchedule = Literal["official", "alternate"]
ScaleModelSample = Literal["shift", "resample"]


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
    estimated noise (:func:`adtrack.plus.noise_sigma`) is above ``dark_denoise_above``
    (2 gray levels).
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
    """

    illumination: Literal["frame", "sequence"] = "frame"
    bright_margin: float = 1.5
    bright_enhance: bool = True
    dark_denoise_sigma: float = 0.0
    dark_denoise_above: float = 2.0
    rollback_frames: int = 10
    loss_evidence: Literal["count", "run"] = "count"
    doubtful_confidence: float = 0.5

    def __post_init__(self) -> None:
        if self.illumination not in ("frame", "sequence"):
            raise InvalidValue(
                f"PlusConfig.illumination must be 'frame' or 'sequence', got {self.illumination!r}"
            )
        for name, low in (("bright_margin", 1.0), ("dark_denoise_sigma", 0.0),
                          ("dark_denoise_above", 0.0), ("doubtful_confidence", 0.0)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= low):
                raise InvalidValue(f"PlusConfig.{name} must be >= {low:g}, got {value!r}")
        if self.loss_evidence not in ("count", "run"):
            raise InvalidValue(
                f"PlusConfig.loss_evidence must be 'count' or 'run', got {self.loss_evidence!r}"
            )
        if (not isinstance(self.rollback_frames, int) or isinstance(self.rollback_frames, bool)
                or self.rollback_frames < 0):
            raise InvalidValue(
                f"PlusConfig.rollback_frames must be an int >= 0, got {self.rollback_frames!r}"
            )
        if not isinstance(self.bright_enhance, bool):
            raise InvalidType(
                f"PlusConfig.bright_enhance must be a bool, got {self.bright_enhance!r}"
            )


@dataclass(frozen=True)
class TrackerConfig:
    """Parameters of :class:`adtrack.tracker.ADTrack` (units: pixels, cells of ``cell_size`` px).

    Geometry
        ``search_area_scale`` (5): search window side / target side.
        ``template_size`` (160 px): side of the square resampled search window.
        ``cell_size`` (4 px): feature cell; the feature map is 40 x 40 cells.
        ``output_sigma_factor`` (0.051): label sigma per cell of filter support.
    Features
        ``use_gray``, ``use_hog``, ``use_cn`` (all True): grayscale, fHOG (31), colour names (10).
        ``cn_table``: path of a 32768 x 10 colour-names table (``.npy``/``.mat``); ``None`` uses
        ``$ADTRACK_CN_TABLE`` or the project's own table.
    Pretreatment
        ``enhance`` ("always"): use the enhanced image for features; "never" (BACF) or "auto"
        (journal all-day mode: enhance iff the first frame's log-average luminance is below
        ``dark_threshold`` = 0.148).
        ``enhancer_delta`` (code 0.001; paper "a small value"): added before the logarithm
        of the log-average luminance.
        ``mask_sigmas`` (code 1.0; paper 3.0): band of the target-aware mask.
        ``mask_centre_fraction`` ((0.45, 0.55)): statistics window of the mask (ICRA code).
        ``mask_target_ratio`` (None): journal code: the statistics window is instead a
        centred box of ``ratio`` x the target size (0.75 dark, 0.76 bright).
        ``bright_overrides`` (None): with ``enhance="auto"``, field values that replace
        these ones when the first frame is bright (the journal's second parameter set).
    Filters (ADMM, SPEC section 4)
        ``target_filter`` (True): train the target-focused filter on masked features.
        ``response_weight`` (psi = 0.02): weight of the target-focused response.
        ``coupling`` (code ``eta`` = 200; paper mu = 200): mutual constraint; 0 = unconstrained.
        ``admm_iterations`` (3 each), ``admm_lambda`` (0.01), ``admm_penalty`` (1, x10 per
        iteration up to 1e4), ``admm_schedule`` ("official": the code's order, see
        :mod:`adtrack.admm`; "alternate": the paper's alternation with separate penalties).
        ``learning_rate`` (code 0.024; paper 0.02).
    Detection
        ``motion_prior`` (True, code only): search at previous position + previous displacement.
        ``newton_iterations`` (5): sub-cell peak refinement.
    Scale (DSST, SPEC section 6)
        ``num_scales`` (33), ``scale_step`` (1.03), ``scale_sigma_factor`` (0.5),
        ``scale_lambda`` (1e-4), ``scale_learning_rate`` (code 0.023; paper 0.02),
        ``scale_model_max_area`` (512 px).
        ``scale_model_min_area`` (0 px, not in the ADTrack code): a target of a smaller area
        is upsampled to this area (aspect kept) for the scale model, so a target a few
        pixels wide still spans several fHOG cells; 0 keeps the code's model size.
        ``scale_model_sample`` ("shift", code only): the scale model learns from the detection
        sample shifted to the chosen scale, new edge columns cut from the raw frame (see
        :func:`adtrack.scale.shift_scale_sample`); "resample" extracts a fresh sample at the
        new position and scale, as DSST does.
    Re-detection (opt-in, not in the ADTrack code; :mod:`adtrack.redetect`)
        ``redetect`` (False): after a loss, search the image with the frozen filters.
        ``redetect_below`` (0.7): a frame whose peak-to-sidelobe ratio (PSR) is below this
        fraction of the reference PSR (mean over the reliable frames, exponential with a
        time constant of ``redetect_memory`` = 20 frames once that many) learns nothing.
        ``redetect_after`` (3 frames): that many such frames in a row declare a loss.
        ``redetect_accept`` (0.8): fraction of the reference PSR (frozen at the loss) a
        searched window needs; ``>= redetect_below``.
        ``redetect_confirm`` (2 frames): frames in a row it needs it to be re-acquired.
        ``redetect_max_windows`` (8): windows searched per frame (>= 2; each ~4 ms with the
        default geometry, plus one to refine the best).
    Ours (not in the paper or its code; ``adtrack_plus``, ``docs/adtrack_plus.md``)
        ``plus`` (None): a :class:`PlusConfig` makes :func:`adtrack.create` build an
        :class:`adtrack.plus.ADTrackPlus`; None (every faithful preset) the plain tracker.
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

    search_area_scale: float = 5.0
    template_size: int = 160
    cell_size: int = 4
    output_sigma_factor: float = 0.051

    use_gray: bool = True
    use_hog: bool = True
    use_cn: bool = True
    hog_orientations: int = 9
    cn_table: str | None = None

    enhance: EnhanceMode = "always"
    dark_threshold: float = 0.148
    enhancer_delta: float = 0.001
    mask_sigmas: float = 1.0
    mask_centre_fraction: tuple[float, float] = (0.45, 0.55)
    mask_target_ratio: float | None = None
    bright_overrides: Mapping[str, Any] | None = None

    target_filter: bool = True
    response_weight: float = 0.02
    coupling: float = 200.0
    admm_iterations: int = 3
    admm_iterations_target: int = 3
    admm_lambda: float = 0.01
    admm_lambda_target: float = 0.01
    admm_penalty: float = 1.0
    admm_penalty_growth: float = 10.0
    admm_penalty_max: float = 10000.0
    admm_schedule: AdmmSchedule = "official"
    learning_rate: float = 0.024

    motion_prior: bool = True
    newton_iterations: int = 5

    num_scales: int = 33
    scale_step: float = 1.03
    scale_sigma_factor: float = 0.5
    scale_lambda: float = 1e-4
    scale_learning_rate: float = 0.023
    scale_model_max_area: float = 512.0
    scale_model_min_area: float = 0.0
    scale_model_sample: ScaleModelSample = "shift"

    redetect: bool = False
    redetect_below: float = 0.7
    redetect_after: int = 3
    redetect_accept: float = 0.8
    redetect_memory: int = 20
    redetect_confirm: int = 2
    redetect_max_windows: int = 8

    min_box_side: float = 1.0
    min_search_contrast: float = 1.0

    plus: PlusConfig | None = None

    def __post_init__(self) -> None:
        positive = (
            "search_area_scale", "template_size", "cell_size", "output_sigma_factor",
            "hog_orientations", "admm_penalty", "admm_penalty_max", "scale_step", "enhancer_delta",
            "scale_sigma_factor", "scale_model_max_area", "num_scales", "redetect_after",
            "min_box_side",
            "redetect_confirm", "redetect_max_windows", "redetect_memory",
        )
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InvalidValue(f"TrackerConfig.{name} must be a positive number, got {value!r}")
        non_negative = (
            "mask_sigmas", "response_weight", "coupling", "admm_lambda", "admm_lambda_target",
            "scale_lambda", "admm_iterations", "admm_iterations_target", "newton_iterations",
            "redetect_below", "redetect_accept", "min_search_contrast", "scale_model_min_area",
        )
        for name in non_negative:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise InvalidValue(f"TrackerConfig.{name} must be >= 0, got {value!r}")
        for name in ("learning_rate", "scale_learning_rate", "dark_threshold"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 <= value <= 1):
                raise InvalidValue(f"TrackerConfig.{name} must be in [0, 1], got {value!r}")
        for name in ("template_size", "cell_size", "num_scales", "admm_iterations",
                     "admm_iterations_target", "newton_iterations", "hog_orientations",
                     "redetect_after", "redetect_confirm", "redetect_max_windows",
                     "redetect_memory"):
            if not isinstance(getattr(self, name), int) or isinstance(getattr(self, name), bool):
                raise InvalidType(f"TrackerConfig.{name} must be an int, "
                                  f"got {getattr(self, name)!r}")
        if self.template_size % self.cell_size:
            raise InvalidValue(
                f"TrackerConfig.template_size ({self.template_size}) must be a multiple of "
                f"cell_size ({self.cell_size})"
            )
        if self.admm_penalty_growth < 1:
            raise InvalidValue(
                f"TrackerConfig.admm_penalty_growth must be >= 1, got {self.admm_penalty_growth!r}"
            )
        if self.enhance not in ("always", "never", "auto"):
            raise InvalidValue(
                f"TrackerConfig.enhance must be 'always', 'never' or 'auto', got {self.enhance!r}"
            )
        if self.admm_schedule not in ("official", "alternate"):
            raise InvalidValue(
                "TrackerConfig.admm_schedule must be 'official' or 'alternate', "
                f"got {self.admm_schedule!r}"
            )
        if self.scale_model_sample not in ("shift", "resample"):
            raise InvalidValue(
                "TrackerConfig.scale_model_sample must be 'shift' or 'resample', "
                f"got {self.scale_model_sample!r}"
            )
        if not isinstance(self.redetect, bool):
            raise InvalidType(f"TrackerConfig.redetect must be a bool, got {self.redetect!r}")
        if self.redetect_accept < self.redetect_below:
            raise InvalidValue(
                f"TrackerConfig.redetect_accept ({self.redetect_accept!r}) must be >= "
                f"redetect_below ({self.redetect_below!r})"
            )
        if self.redetect_max_windows < 2:
            raise InvalidValue(
                "TrackerConfig.redetect_max_windows must be >= 2, "
                f"got {self.redetect_max_windows!r}"
            )
        lo, hi = self.mask_centre_fraction
        if not 0 <= lo < hi <= 1:
            raise InvalidValue(
                f"TrackerConfig.mask_centre_fraction must satisfy 0 <= lo < hi <= 1, got {(lo, hi)}"
            )
        if self.mask_target_ratio is not None and not self.mask_target_ratio > 0:
            raise InvalidValue(
                f"TrackerConfig.mask_target_ratio must be positive or None, "
                f"got {self.mask_target_ratio!r}"
            )
        if self.bright_overrides is not None:
            unknown = sorted(set(self.bright_overrides) - set(self.field_names()))
            if unknown or "bright_overrides" in self.bright_overrides:
                raise InvalidValue(
                    f"TrackerConfig.bright_overrides has unknown or invalid fields: "
                    f"{unknown or ['bright_overrides']}"
                )
            # Validate the bright configuration now rather than at the first bright frame.
            replace(self, bright_overrides=None, **self.bright_overrides)
            frozen = MappingProxyType(dict(self.bright_overrides))
            object.__setattr__(self, "bright_overrides", frozen)
        if self.plus is not None and not isinstance(self.plus, PlusConfig):
            raise InvalidType(f"TrackerConfig.plus must be a PlusConfig or None, got {self.plus!r}")
        if self.scale_model_min_area > self.scale_model_max_area:
            raise InvalidValue(
                f"TrackerConfig.scale_model_min_area ({self.scale_model_min_area!r}) must be <= "
                f"scale_model_max_area ({self.scale_model_max_area!r})"
            )
        if not (self.use_gray or self.use_hog or self.use_cn):
            raise InvalidValue("TrackerConfig: one of use_gray, use_hog, use_cn must be True")

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of all configuration fields (for override validation and CLIs)."""
        return tuple(f.name for f in fields(cls))
