"""A statistical model of the tracker in the loop, and its fit to measured runs.

The privileged (fast) mode of the env (:mod:`envs.privileged`) replaces "render the
night frame, run ADTrack on it" by "take the ground truth, corrupt it the way ADTrack
corrupts it". This module holds that corruption (:class:`TrackerErrorModel`, its
per-episode state :class:`ModelTracker`) and its fit to frames of the real loop
(:func:`fit_error_model`, run by ``benchmarks/fit_tracker_error.py``).

Model (one update per camera frame; ``s = sqrt(w h)`` the side of the target's visible
box in pixels, ``L`` the light level at the target in lux, :func:`light_level_lux`,
``V`` its visibility in [0, 1]; two covariates the controller changes: ``m`` the
target's image motion since the previous frame in target sides, ``|dc| / s`` capped at
:data:`MOTION_CAP` (:func:`image_motion`; 0 when the target was not visible in the
previous frame), and ``r`` the distance of its centre from the image centre over the
half-diagonal, in [0, 1] (:func:`centre_offset`)):

* two states, *held* and *lost* (the project's loss rule: lost is a run of IoU < 0.1
  lasting at least 0.5 s; the fit counts shorter dips as held frames);
* held -> lost with probability
  ``sigmoid(h0 + h1 ln s + h2 ln(L + L0) + h3 (1 - V) + h4 ln(m + M0) + h5 ln(r + R0))``
  per frame (``L0`` = :data:`LUX_FLOOR`, ``M0`` = :data:`MOTION_FLOOR`, ``R0`` =
  :data:`OFFSET_FLOOR`; the covariates of the frame being tracked); the target
  leaving the image or becoming invisible is a loss too; lost -> held with probability
  ``recover_prob`` per frame while the target is visible;
* held: the box centre is the visible box's centre plus ``s * e``, ``e`` a 2-D AR(1)
  process with lag-1 correlation ``centre_rho`` and stationary standard deviation
  ``sigma_c = exp(c0 + c1 ln s + c2 ln(L + L0) + c3 m)`` per axis (the innovation's
  deviation is ``sqrt(1 - rho^2) sigma_c`` of the frame); the box side is the
  visible side times ``exp(z)``, ``z`` an AR(1) process (mean ``size_mean``, standard
  deviation ``size_sigma``, correlation ``size_rho``); the aspect ratio is the visible
  box's;
* lost: at the onset, with probability ``distractor_prob`` when a distractor is
  visible, the box jumps onto the nearest distractor and follows its visible box
  (drift onto a distractor); otherwise it moves :data:`LOSS_JUMP` box sizes off the
  target and then random walks in the image by ``drift_px`` pixels per frame and axis
  (a tracker stuck on background);
* dropouts: on a held frame, with probability ``dropout_prob``, the box is the
  previous one and the confidence 0 (ADTrack's no-signal hold);
* confidence: log-normal, ``ln c ~ N(m, sd)`` with the held or the lost parameters.
  The env turns it into a loss status with the real :class:`envs.loss.LossDetector`.

``noise_scale`` multiplies every standard deviation and probability (0: the track is
the ground truth's visible box and the confidence ``exp(m_held)``, exactly).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from adtrack.errors import InvalidType, InvalidValue
from adtrack.fields import check_fields, invalid, spec
from adtrack.tracker import TrackResult
from envs.loss import ground_truth_lost

#: Lux added before taking logarithms of the light level (a moonless sky is ~0.002 lux).
LUX_FLOOR = 0.01
#: The fitted parameters shipped with the package (``benchmarks/fit_tracker_error.py``).
DEFAULT_PARAMETERS = Path(__file__).with_name("data") / "tracker_error.json"
#: E[ln chi^2_2] = ln 2 - Euler's gamma: the bias of ln(r^2) for a 2-D Gaussian error.
_LOG_CHI2_2 = math.log(2.0) - 0.5772156649015329
#: A loss moves the box this many box sizes off the target, in a random direction (a
#: loss is by definition IoU < 0.1: the track has left the target; at 1.5 sizes on both
#: axes' larger component the boxes no longer overlap).
LOSS_JUMP = 1.5
#: IoU below which a frame counts as lost (the env's rule, :class:`NightPursuitEnv`).
LOST_IOU = 0.1
#: Shortest run of IoU < :data:`LOST_IOU` that is a loss, seconds (the project's rule,
#: ``scenarios.metrics.LOSS_MIN_S``); the fit counts shorter dips as held.
LOSS_MIN_S = 0.5
#: Frame period the fit assumes by default, seconds: the 25 Hz camera of every shipped
#: scenario (a scenario file's ``camera.fps`` default; the collected rows carry no times).
FRAME_PERIOD_S = 1.0 / 25.0
#: Added to the image motion before its logarithm in the hazard, target sides per frame
#: (the segmentation box of a 160x120 frame moves in half-pixel steps: a 10 px target
#: at rest shows 0 or 0.05).
MOTION_FLOOR = 0.02
#: Added to the offset from the image centre before its logarithm, half-diagonals
#: (about a pixel at 160x120).
OFFSET_FLOOR = 0.01
#: Largest image motion the model sees, target sides per frame (:func:`image_motion`):
#: a correlation filter searches about a side or two around its last position, and a
#: jump of the truth's box (a silhouette split by an occluder) stays bounded (in the
#: fit's frames 1 % of the motions exceed 0.63, 0.1 % exceed 1.6).
MOTION_CAP = 1.0


def image_motion(previous_box: np.ndarray | None, box: np.ndarray | None) -> float:
    """The target's image motion since the previous frame, in target sides: ``|dc| / s``.

    ``dc`` is the displacement of the visible box's centre (pixels), ``s`` the side
    ``sqrt(w h)`` of ``box`` (pixels); capped at :data:`MOTION_CAP`. 0 when either
    box is None (not visible).
    """
    if previous_box is None or box is None:
        return 0.0
    dx = box[0] + 0.5 * box[2] - previous_box[0] - 0.5 * previous_box[2]
    dy = box[1] + 0.5 * box[3] - previous_box[1] - 0.5 * previous_box[3]
    return min(math.hypot(dx, dy) / math.sqrt(box[2] * box[3]), MOTION_CAP)


def centre_offset(box: np.ndarray, width: int, height: int) -> float:
    """Distance of the box's centre from the image centre over the half-diagonal, [0, 1].

    ``box`` is ``(x, y, w, h)`` in pixels, ``width`` and ``height`` the image's size.
    """
    dx = box[0] + 0.5 * box[2] - 0.5 * width
    dy = box[1] + 0.5 * box[3] - 0.5 * height
    return min(math.hypot(dx, dy) / (0.5 * math.hypot(width, height)), 1.0)


def light_level_lux(world: Any, point: np.ndarray, exposure_s: float = 0.0) -> float:
    """Illuminance at ``point`` (world frame, metres) from every light, unoccluded, lux.

    The ambient sky, the sun (facing it) and each local light facing the point
    (``I f / d^2``, ``f`` the spotlight's smoothstep cone factor, 1 for a point light);
    shadows are ignored (:meth:`sim.world.World.illuminance_lux`). A cheap light
    covariate computed without rendering, the same in the fit and in the privileged env.
    """
    return float(world.illuminance_lux(point, exposure_s))


@dataclass(frozen=True)
class TrackerErrorModel:
    """Parameters of the tracker-error model (see the module docstring for the equations).

    ``s`` is the visible target side (pixels), ``L`` the illuminance at the target (lux),
    ``L0`` :data:`LUX_FLOOR`, ``V`` the visible fraction of the target, ``m`` its image
    motion (target sides per frame) and ``r`` its offset from the image centre
    (half-diagonals). A parameter file of the earlier form (3 centre and 4 hazard
    coefficients) reads with ``c3 = h4 = h5 = 0`` (:meth:`from_json`).
    """

    centre_log_sigma: tuple[float, float, float, float] = spec(
        (-2.5, 0.0, 0.0, 0.0), "(c0, c1, c2, c3) of ln sigma_c = c0 + c1 ln s + "
                               "c2 ln(L + L0) + c3 m, sigma_c in target sides.")
    centre_rho: float = spec(0.8, "Lag-1 correlation of the centre error.", low=0.0,
                             high=0.999)
    size_mean: float = spec(0.0, "Mean of ln(track side / visible side).")
    size_sigma: float = spec(0.1, "Standard deviation of ln(track side / visible side).",
                             low=0.0)
    size_rho: float = spec(0.9, "Lag-1 correlation of the size error.", low=0.0, high=0.999)
    loss_logit: tuple[float, float, float, float, float, float] = spec(
        (-6.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        "(h0, ..., h5) of the held -> lost hazard per frame, sigmoid(h0 + h1 ln s + "
        "h2 ln(L + L0) + h3 (1 - V) + h4 ln(m + M0) + h5 ln(r + R0)).")
    recover_prob: float = spec(0.05, "Lost -> held probability per frame while the target "
                                     "is visible.", low=0.0, high=1.0)
    drift_px: float = spec(1.0, "Random walk of a lost box per frame and axis.", unit="px",
                           low=0.0)
    distractor_prob: float = spec(0.0, "Probability that a loss locks onto a visible "
                                       "distractor.", low=0.0, high=1.0)
    dropout_prob: float = spec(0.0, "Probability of a no-signal frame (box held, confidence "
                                    "0) while held.", low=0.0, high=1.0)
    confidence_held: tuple[float, float] = spec(
        (0.0, 0.3), "(mean, sd >= 0) of the natural log of the confidence while held.")
    confidence_lost: tuple[float, float] = spec(
        (-0.7, 0.5), "(mean, sd >= 0) of the natural log of the confidence while lost.")
    silhouette_fill: tuple[float, float] = spec(
        (1.0, 1.0), "(fw, fh): visible box size over projected 3-D box size (the privileged "
                    "mode shrinks the projected box by these).", low=0.0, high=1.0,
        low_open=True)
    noise_scale: float = spec(1.0, "Multiplies every standard deviation and probability (0: "
                                   "no error).", low=0.0)
    frames: int = spec(0, "Frames the parameters were fitted on (0: set by hand).", low=0)

    def __post_init__(self) -> None:
        check_fields(self)
        for name in ("confidence_held", "confidence_lost"):
            if getattr(self, name)[1] < 0:
                invalid(self, name, "(mean, sd) with sd >= 0")

    def centre_sigma(self, side_px: np.ndarray | float, lux: np.ndarray | float,
                     motion: np.ndarray | float = 0.0) -> np.ndarray:
        """Per-axis centre-error standard deviation, target sides (before ``noise_scale``)."""
        return np.exp(_centre_features(side_px, lux, motion) @ np.array(self.centre_log_sigma))

    def loss_hazard(self, side_px: np.ndarray | float, lux: np.ndarray | float,
                    visibility: np.ndarray | float, motion: np.ndarray | float = 0.0,
                    offset: np.ndarray | float = 0.0) -> np.ndarray:
        """Held -> lost probability per frame (before ``noise_scale``).

        ``motion`` in target sides per frame, ``offset`` in image half-diagonals (module
        docstring).
        """
        return _sigmoid(_hazard_features(side_px, lux, visibility, motion, offset)
                        @ np.array(self.loss_logit))

    def to_json(self) -> str:
        """The parameters as a JSON object (the format of :data:`DEFAULT_PARAMETERS`)."""
        return json.dumps(asdict(self), indent=2) + "\n"

    @classmethod
    def from_json(cls, text: str, source: str = "<string>") -> TrackerErrorModel:
        """Parse :meth:`to_json` output; unknown or missing keys are a ValueError naming them."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise InvalidValue(f"{source}: not JSON ({error})") from None
        names = {f.name for f in fields(cls)}
        if not isinstance(data, dict) or set(data) - names:
            raise InvalidValue(f"{source}: unknown keys {sorted(set(data) - names)}"
                             if isinstance(data, dict) else f"{source}: not a JSON object")
        for key, earlier, now in (("centre_log_sigma", 3, 4), ("loss_logit", 4, 6)):
            value = data.get(key)
            if isinstance(value, list) and len(value) == earlier:  # the earlier form
                data[key] = value + [0.0] * (now - earlier)
        try:
            return cls(**data)
        except (TypeError, ValueError) as error:
            raise InvalidValue(f"{source}: {error}") from None

    @classmethod
    def load(cls, path: str | Path = DEFAULT_PARAMETERS) -> TrackerErrorModel:
        """Read the parameters from a JSON file (default: the fitted ones)."""
        path = Path(path)
        return cls.from_json(path.read_text(), str(path))


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(x, -50.0, 50.0)))


def _centre_features(side_px: Any, lux: Any, motion: Any) -> np.ndarray:
    """``[1, ln s, ln(L + L0), m]`` (last axis) of the centre noise's log deviation."""
    side, light, move = np.broadcast_arrays(np.asarray(side_px, float), np.asarray(lux, float),
                                            np.asarray(motion, float))
    return np.stack([np.ones_like(side), np.log(side), np.log(light + LUX_FLOOR), move],
                    axis=-1)


def _hazard_features(side_px: Any, lux: Any, visibility: Any, motion: Any,
                     offset: Any) -> np.ndarray:
    """``[1, ln s, ln(L + L0), 1 - V, ln(m + M0), ln(r + R0)]`` (last axis): the logit's."""
    side, light, vis, move, off = np.broadcast_arrays(
        np.asarray(side_px, float), np.asarray(lux, float), np.asarray(visibility, float),
        np.asarray(motion, float), np.asarray(offset, float))
    return np.stack([np.ones_like(side), np.log(side), np.log(light + LUX_FLOOR), 1.0 - vis,
                     np.log(move + MOTION_FLOOR), np.log(off + OFFSET_FLOOR)], axis=-1)


def _centre(box: np.ndarray) -> np.ndarray:
    return box[..., :2] + 0.5 * box[..., 2:]


def _side(box: np.ndarray) -> np.ndarray:
    return np.sqrt(box[..., 2] * box[..., 3])


class ModelTracker:
    """One episode of the error model: ground truth in, a :class:`TrackResult` out.

    Parameters
    ----------
    model : TrackerErrorModel
    seed : int or numpy.random.SeedSequence
        Seeds its generator (deterministic episodes).
    image_size : (int, int)
        The image's ``(width, height)``, pixels (for the target's offset from its centre).
    """

    def __init__(self, model: TrackerErrorModel, seed: int | np.random.SeedSequence,
                 image_size: tuple[int, int]) -> None:
        if not isinstance(model, TrackerErrorModel):
            raise InvalidType(f"model must be a TrackerErrorModel, got {type(model).__name__}")
        width, height = image_size
        if not (width > 0 and height > 0):
            raise InvalidValue(f"image_size must be (width, height) > 0 pixels, got "
                               f"{image_size!r}")
        self.model = model
        self.image_size = (int(width), int(height))
        self.rng = np.random.default_rng(seed)
        self.box = np.zeros(4)
        self._previous: np.ndarray | None = None  # the visible box of the previous frame
        self.lost = False
        self.lost_frames = 0
        self._centre_err = np.zeros(2)
        self._size_err = 0.0
        self._distractor: int | None = None

    def init(self, box: np.ndarray) -> TrackResult:
        """Start on ``box`` (the truth's visible box, ``(x, y, w, h)`` pixels)."""
        self.box = np.asarray(box, dtype=np.float64).copy()
        self._previous = self.box.copy()
        self.lost = False
        self.lost_frames = 0
        self._centre_err = np.zeros(2)
        self._size_err = 0.0
        self._distractor = None
        return TrackResult(self.box.copy(), 1.0, math.nan, math.nan, 1.0)

    def update(self, visible_box: np.ndarray | None, visibility: float, lux: float,
               distractors: list[np.ndarray | None]) -> TrackResult:
        """Next track result.

        The image motion ``m`` is this frame's ``visible_box`` against the previous
        frame's (kept here), the offset ``r`` from the image centre of ``image_size``.

        Parameters
        ----------
        visible_box : (4,) float or None
            The target's visible box in this frame, pixels (None when not visible).
        visibility : float
            Unoccluded fraction of the target, [0, 1].
        lux : float
            Light level at the target (:func:`light_level_lux`).
        distractors : list of (4,) float or None
            Visible box of each distractor in this frame (None: not visible), in a
            fixed order (the world's targets after the first).
        """
        m, k, rng = self.model, self.model.noise_scale, self.rng
        motion = image_motion(self._previous, visible_box)
        self._previous = visible_box
        if self.lost:
            self.lost_frames += 1
            if visible_box is not None and rng.random() < k * m.recover_prob:
                self.lost = False
                self._centre_err[:] = 0.0
        elif visible_box is None:
            self._lose(distractors)
        else:
            side = float(_side(visible_box))
            offset = centre_offset(visible_box, *self.image_size)
            if rng.random() < k * float(m.loss_hazard(side, lux, visibility, motion, offset)):
                self._lose(distractors)
        if self.lost:
            return self._lost_result(distractors)
        assert visible_box is not None
        side = float(_side(visible_box))
        if rng.random() < k * m.dropout_prob:
            return TrackResult(self.box.copy(), 0.0, math.nan, math.nan, 0.0)
        sigma = k * float(m.centre_sigma(side, lux, motion))
        rho = m.centre_rho
        self._centre_err = rho * self._centre_err + \
            math.sqrt(1.0 - rho * rho) * sigma * rng.standard_normal(2)
        rho_s = m.size_rho
        self._size_err = m.size_mean * (k > 0) + rho_s * (self._size_err - m.size_mean * (k > 0)) \
            + math.sqrt(1.0 - rho_s * rho_s) * k * m.size_sigma * rng.standard_normal()
        centre = _centre(visible_box) + side * self._centre_err
        size = visible_box[2:] * math.exp(self._size_err)
        self.box = np.concatenate([centre - 0.5 * size, size])
        return TrackResult(self.box.copy(), math.nan, math.nan, math.nan,
                           self._confidence(m.confidence_held))

    def _lose(self, distractors: list[np.ndarray | None]) -> None:
        self.lost = True
        self.lost_frames = 0
        self._distractor = None
        seen = [(i, b) for i, b in enumerate(distractors) if b is not None]
        if seen and self.rng.random() < self.model.noise_scale * self.model.distractor_prob:
            centre = _centre(self.box)
            self._distractor = min(seen, key=lambda item: float(np.hypot(
                *(_centre(item[1]) - centre))))[0]
        else:
            angle = self.rng.uniform(0.0, 2.0 * math.pi)
            self.box[:2] += LOSS_JUMP * self.box[2:] * np.array([math.cos(angle),
                                                                 math.sin(angle)])

    def _lost_result(self, distractors: list[np.ndarray | None]) -> TrackResult:
        m = self.model
        if self._distractor is not None and self._distractor < len(distractors) and \
                distractors[self._distractor] is not None:
            self.box = np.asarray(distractors[self._distractor], dtype=np.float64).copy()
        else:
            self._distractor = None
            self.box = self.box.copy()
            self.box[:2] += m.noise_scale * m.drift_px * self.rng.standard_normal(2)
        return TrackResult(self.box.copy(), math.nan, math.nan, math.nan,
                           self._confidence(m.confidence_lost))

    def _confidence(self, params: tuple[float, float]) -> float:
        mean, sd = params
        return math.exp(mean + self.model.noise_scale * sd * self.rng.standard_normal())


# ----------------------------------------------------------------------------- fit


@dataclass(frozen=True)
class ErrorSample:
    """Per-frame measurements of the real loop (``benchmarks/fit_tracker_error.py collect``).

    All arrays have one row per frame, in time order within each episode.

    Attributes
    ----------
    episode : (n,) int
        Episode label (consecutive frames of one run share it).
    visible_box, projected_box, track_box : (n, 4) float
        Pixels, NaN when undefined.
    visibility, lux : (n,) float
        Unoccluded fraction; light level at the target (:func:`light_level_lux`).
    confidence, iou : (n,) float
        Tracker confidence; IoU of the track with the visible box (NaN: not visible).
    distractor_iou : (n,) float
        Best IoU of the track with a visible distractor (0 when none).
    distractor_visible : (n,) bool
        Whether a distractor was visible.
    motion, offset : (n,) float
        The target's image motion since the previous frame (:func:`image_motion`,
        target sides) and its offset from the image centre (:func:`centre_offset`,
        half-diagonals; NaN when not visible).
    """

    episode: np.ndarray
    visible_box: np.ndarray
    projected_box: np.ndarray
    visibility: np.ndarray
    lux: np.ndarray
    track_box: np.ndarray
    confidence: np.ndarray
    iou: np.ndarray
    distractor_iou: np.ndarray
    distractor_visible: np.ndarray
    motion: np.ndarray
    offset: np.ndarray

    @classmethod
    def concatenate(cls, samples: list[ErrorSample]) -> ErrorSample:
        """One sample of several (episode labels kept apart)."""
        offset, parts = 0, []
        for s in samples:
            parts.append(np.asarray(s.episode) + offset)
            offset += int(np.max(s.episode)) + 1 if len(s.episode) else 0
        values = {f.name: np.concatenate([getattr(s, f.name) for s in samples])
                  for f in fields(cls) if f.name != "episode"}
        return cls(episode=np.concatenate(parts), **values)


def _ar1(values: np.ndarray, episode: np.ndarray, valid: np.ndarray) -> float:
    """Lag-1 correlation of ``values`` over pairs of consecutive valid frames of an episode."""
    pair = valid[1:] & valid[:-1] & (episode[1:] == episode[:-1])
    if pair.sum() < 10:
        return 0.0
    a, b = values[:-1][pair], values[1:][pair]
    return float(min(max(np.corrcoef(a, b)[0, 1], 0.0), 0.999))


def _logistic_fit(x: np.ndarray, y: np.ndarray, ridge: float = 1.0,
                  iterations: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """Logistic regression by damped Newton steps on standardised features.

    Column 0 of ``x`` is the intercept; the others are standardised, given a Gaussian
    prior of unit variance (``ridge``; loss onsets are rare, a few dozen, and can
    separate the data), and the coefficients transformed back to the raw features.
    Returns the coefficients and their standard errors (the inverse curvature of the
    penalised log-likelihood at the optimum, transformed likewise).
    """
    mean = x[:, 1:].mean(axis=0)
    scale = x[:, 1:].std(axis=0)
    scale[scale == 0] = 1.0
    z = np.column_stack([x[:, 0], (x[:, 1:] - mean) / scale])
    beta = np.zeros(x.shape[1])
    rate = min(max(float(y.mean()), 1e-6), 1 - 1e-6)
    beta[0] = math.log(rate / (1 - rate))
    penalty = ridge * np.eye(x.shape[1])
    penalty[0, 0] = 0.0

    def loss(b: np.ndarray) -> float:  # the negative penalised log-likelihood (convex)
        u = z @ b
        return float(np.sum(np.logaddexp(0.0, u) - y * u) + 0.5 * b @ penalty @ b)

    for _ in range(iterations):
        p = _sigmoid(z @ beta)
        grad = z.T @ (y - p) - penalty @ beta
        hess = (z * (p * (1 - p))[:, None]).T @ z + penalty + 1e-9 * np.eye(x.shape[1])
        step = np.linalg.solve(hess, grad)
        # backtracking: a full Newton step can overshoot and cycle between two points
        current, length = loss(beta), 1.0
        while loss(beta + length * step) > current and length > 1e-6:
            length *= 0.5
        beta += length * step
        if np.max(np.abs(length * step)) < 1e-8:
            break
    # raw = T beta: raw_j = beta_j / scale_j, raw_0 = beta_0 - sum_j beta_j mean_j / scale_j
    transform = np.diag(np.concatenate([[1.0], 1.0 / scale]))
    transform[0, 1:] = -mean / scale
    p = _sigmoid(z @ beta)
    hess = (z * (p * (1 - p))[:, None]).T @ z + penalty + 1e-9 * np.eye(x.shape[1])
    cov = transform @ np.linalg.inv(hess) @ transform.T
    return transform @ beta, np.sqrt(np.diag(cov))


def _transitions(sample: ErrorSample, frame_period_s: float,
                 min_loss_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """held (bool), whether frame t-1 is of the same episode, and target visible.

    A frame is lost when it is in a run of IoU < :data:`LOST_IOU` (NaN: not visible)
    of at least ``min_loss_s`` seconds within its episode
    (:func:`envs.loss.ground_truth_lost`); shorter dips are held frames.
    """
    iou = np.asarray(sample.iou, float)
    same = np.zeros(len(iou), bool)
    same[1:] = sample.episode[1:] == sample.episode[:-1]
    held = np.ones(len(iou), bool)
    starts = np.flatnonzero(~same)
    for start, stop in zip(starts, np.append(starts[1:], len(iou)), strict=True):
        held[start:stop] = ~ground_truth_lost(iou[start:stop], frame_period_s, LOST_IOU,
                                              min_loss_s)
    visible = np.all(np.isfinite(sample.visible_box), axis=1) & (sample.visible_box[:, 2] > 0)
    return held, same, visible


def _hazard_frames(held: np.ndarray, same: np.ndarray, visible: np.ndarray) -> np.ndarray:
    """Indices of the frames at risk of a loss onset: held before, target visible in both.

    A frame whose target is not visible is a loss by rule (no hazard); frame ``t`` is
    an onset when it is lost.
    """
    at_risk = np.zeros(len(held), bool)
    at_risk[1:] = held[:-1] & visible[:-1] & same[1:] & visible[1:]
    return np.flatnonzero(at_risk)


def fit_error_model(sample: ErrorSample, frame_period_s: float = FRAME_PERIOD_S,
                    min_loss_s: float = LOSS_MIN_S) -> TrackerErrorModel:
    """Fit every parameter of :class:`TrackerErrorModel` to measured frames.

    The parameters of :func:`fit_with_errors`, without their standard errors.
    """
    return fit_with_errors(sample, frame_period_s, min_loss_s)[0]


def fit_with_errors(sample: ErrorSample, frame_period_s: float = FRAME_PERIOD_S,
                    min_loss_s: float = LOSS_MIN_S
                    ) -> tuple[TrackerErrorModel, dict[str, tuple[float, ...]]]:
    """Fit every parameter of :class:`TrackerErrorModel` to measured frames.

    Held and lost are the project's loss rule: lost frames are runs of IoU
    < :data:`LOST_IOU` lasting at least ``min_loss_s`` seconds (``frame_period_s``
    the camera frame period, seconds); shorter dips are held frames, their errors
    part of the centre/size noise and dropouts, not loss onsets.

    Centre noise: least squares of ``ln |e|^2`` on ``[1, ln s, ln(L + L0), m]`` over
    held frames, corrected by ``E[ln chi^2_2]``; AR(1) coefficients: lag-1
    correlations within episodes; hazard: logistic regression of held -> lost onsets
    on the covariates of the frame of the onset (:func:`_hazard_frames`); recovery,
    distractor and dropout probabilities and the confidence log-normals: their
    frequencies and moments; drift: the robust (MAD) spread of a lost box's
    frame-to-frame centre steps.

    Returns
    -------
    model : TrackerErrorModel
    errors : dict
        Standard errors of ``centre_log_sigma`` (least squares, the frames taken as
        independent: with the error's lag-1 correlation near 0.8 they understate it)
        and of ``loss_logit`` (the penalised likelihood's inverse curvature).

    Raises
    ------
    ValueError
        With too few held frames (< 50) to fit.
    """
    held, same, visible = _transitions(sample, frame_period_s, min_loss_s)
    vis, track = sample.visible_box, sample.track_box
    conf = np.asarray(sample.confidence, float)
    good = held & visible & np.all(np.isfinite(track), axis=1)
    if good.sum() < 50:
        raise InvalidValue(f"need at least 50 held frames to fit, got {int(good.sum())}")
    side = np.where(visible, _side(np.nan_to_num(vis, nan=1.0)), np.nan)
    lux = np.asarray(sample.lux, float)
    # silhouette: visible over projected size, on frames seen whole and inside the image
    proj = sample.projected_box
    whole = visible & (sample.visibility > 0.95) & np.all(np.isfinite(proj), axis=1)
    ratios = vis[whole, 2:] / proj[whole, 2:]
    fw, fh = (float(min(max(np.median(r), 0.05), 1.0)) for r in ratios.T) if whole.sum() \
        else (1.0, 1.0)
    # centre noise (frames with a real update: confidence > 0)
    update = good & (conf > 0)
    err = (_centre(track) - _centre(np.nan_to_num(vis))) / side[:, None]
    r2 = np.sum(err ** 2, axis=1)
    motion = np.minimum(sample.motion, MOTION_CAP)  # as the model sees it (any cap collected)
    x = _centre_features(side[update], lux[update], motion[update])
    y = np.log(r2[update] + 1e-12)
    beta, *_ = np.linalg.lstsq(x, y, rcond=None)
    c = 0.5 * beta
    c[0] = 0.5 * (beta[0] - _LOG_CHI2_2)
    dof = max(len(y) - x.shape[1], 1)
    c_se = 0.5 * np.sqrt(np.diag(np.linalg.pinv(x.T @ x)) *
                         float(np.sum((y - x @ beta) ** 2)) / dof)
    rho_c = 0.5 * (_ar1(err[:, 0], sample.episode, update) +
                   _ar1(err[:, 1], sample.episode, update))
    log_size = np.log(np.where(update, _side(np.nan_to_num(track, nan=1.0)), 1.0) /
                      np.where(update, side, 1.0))
    size_mean = float(np.mean(log_size[update]))
    size_sigma = float(np.std(log_size[update]))
    rho_s = _ar1(log_size, sample.episode, update)
    idx = _hazard_frames(held, same, visible)
    features = _hazard_features(side[idx], lux[idx], sample.visibility[idx], motion[idx],
                                sample.offset[idx])
    onset = (~held[idx]).astype(float)
    logit, logit_se = _logistic_fit(features, onset)
    # recovery while lost and visible
    lost_prev = np.zeros(len(held), bool)
    lost_prev[1:] = ~held[:-1] & same[1:]
    lost_prev &= visible
    recover = float(held[lost_prev].mean()) if lost_prev.any() else 0.0
    # drift of a lost box, pixels per frame (robust spread of the steps)
    lost_pair = np.zeros(len(held), bool)
    lost_pair[1:] = ~held[:-1] & ~held[1:] & same[1:]
    steps = np.diff(_centre(track), axis=0, prepend=np.nan)[lost_pair]
    steps = steps[np.all(np.isfinite(steps), axis=1)]
    drift = float(1.4826 * np.median(np.abs(steps))) if len(steps) else 0.0
    lost_with = ~held & sample.distractor_visible
    distractor = float(np.mean(sample.distractor_iou[lost_with] >= 0.3)) if lost_with.any() \
        else 0.0
    dropout = float(np.mean(conf[good] <= 0.0))
    conf_held = np.log(conf[update])
    lost_conf = ~held & np.isfinite(conf) & (conf > 0)
    conf_lost = np.log(conf[lost_conf]) if lost_conf.any() else conf_held
    model = TrackerErrorModel(
        centre_log_sigma=(float(c[0]), float(c[1]), float(c[2]), float(c[3])),
        centre_rho=rho_c, size_mean=size_mean, size_sigma=size_sigma, size_rho=rho_s,
        loss_logit=(float(logit[0]), float(logit[1]), float(logit[2]), float(logit[3]),
                    float(logit[4]), float(logit[5])),
        recover_prob=recover, drift_px=drift,
        distractor_prob=distractor, dropout_prob=dropout,
        confidence_held=(float(conf_held.mean()), float(conf_held.std())),
        confidence_lost=(float(conf_lost.mean()), float(conf_lost.std())),
        silhouette_fill=(fw, fh), frames=len(held))
    return model, {"centre_log_sigma": tuple(float(v) for v in c_se),
                   "loss_logit": tuple(float(v) for v in logit_se)}


def error_residuals(model: TrackerErrorModel, sample: ErrorSample, bins: int = 6,
                    frame_period_s: float = FRAME_PERIOD_S,
                    min_loss_s: float = LOSS_MIN_S) -> dict[str, Any]:
    """How well ``model`` describes ``sample``: standardised errors and binned rates.

    Returns
    -------
    dict
        ``centre_z`` (per-axis centre error over the model's sigma, held frames;
        ~N(0, 1) when the fit is right), ``centre_z_sd``; ``size_bins`` (side, measured
        and model per-axis sigma per quantile bin of the side); ``hazard_bins`` (the
        calibration of the hazard: for each covariate ``side_px``, ``lux``, ``motion``
        and ``offset``, per quantile bin of the frames at risk, the median ``value``,
        the ``frames``, the ``measured_onsets`` and the ``model_onsets``, the sum of the
        model's hazards); ``onsets_measured``, ``onsets_model`` (totals).
        Held and lost as in :func:`fit_error_model`.
    """
    held, same, visible = _transitions(sample, frame_period_s, min_loss_s)
    vis, track = np.nan_to_num(sample.visible_box, nan=1.0), sample.track_box
    good = held & visible & np.all(np.isfinite(track), axis=1) & (sample.confidence > 0)
    side = _side(vis)
    lux = np.asarray(sample.lux, float)
    err = (_centre(track) - _centre(vis)) / side[:, None]
    motion = np.minimum(sample.motion, MOTION_CAP)
    sigma = model.centre_sigma(side, lux, motion)
    z = (err / sigma[:, None])[good].ravel()

    def quantile_bins(values: np.ndarray, mask: np.ndarray) -> list[np.ndarray]:
        """Masks of the quantile bins of ``values[mask]`` (ties merge bins)."""
        edges = np.unique(np.quantile(values[mask], np.linspace(0, 1, bins + 1)))
        which = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, len(edges) - 2)
        return [mask & (which == b) for b in range(len(edges) - 1)]

    size_bins: dict[str, list[float]] = {"side_px": [], "measured_sigma": [], "model_sigma": []}
    for mask in quantile_bins(side, good):
        if mask.sum() < 5:
            continue
        size_bins["side_px"].append(float(np.median(side[mask])))
        size_bins["measured_sigma"].append(float(np.sqrt(np.mean(err[mask] ** 2))))
        size_bins["model_sigma"].append(float(np.sqrt(np.mean(sigma[mask] ** 2))))
    idx = _hazard_frames(held, same, visible)
    covariates = {"side_px": side[idx], "lux": lux[idx], "motion": motion[idx],
                  "offset": sample.offset[idx]}
    hazard = model.loss_hazard(covariates["side_px"], covariates["lux"],
                               sample.visibility[idx], covariates["motion"],
                               covariates["offset"])
    onset = ~held[idx]
    hazard_bins: dict[str, dict[str, list[float]]] = {}
    for name, values in covariates.items():
        rows: dict[str, list[float]] = {"value": [], "frames": [], "measured_onsets": [],
                                        "model_onsets": []}
        for chosen in quantile_bins(values, np.ones(len(idx), bool)):
            if chosen.sum() < 5:
                continue
            rows["value"].append(float(np.median(values[chosen])))
            rows["frames"].append(float(chosen.sum()))
            rows["measured_onsets"].append(float(onset[chosen].sum()))
            rows["model_onsets"].append(float(hazard[chosen].sum()))
        hazard_bins[name] = rows
    return {"centre_z": z, "centre_z_sd": float(np.std(z)),
            "centre_z_median_abs": float(np.median(np.abs(z))),
            "size_bins": size_bins, "hazard_bins": hazard_bins,
            "onsets_measured": float(onset.sum()), "onsets_model": float(hazard.sum()),
            "held_fraction": float(held.mean())}
