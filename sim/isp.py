"""Image signal processor (ISP): what a drone camera does to the frame after the sensor.

A consumer drone camera never delivers the read-out itself: its ISP denoises,
applies a tone curve, sharpens and JPEG/H.264-compresses the image before anyone
sees it. At night this is what makes real footage dark, clean and blocky instead
of grainy. :class:`Isp` applies, in this order, to the sensor's display-encoded
(H, W, 3) uint8 RGB frame (:func:`sim.sensor.tone_lut`):

1. **Spatial denoise** (``denoise``): ``"gaussian"`` (``cv2.GaussianBlur``,
   ``denoise_sigma_px``) or ``"bilateral"`` (``cv2.bilateralFilter``: Gaussian
   spatial weights of ``denoise_sigma_px`` times Gaussian range weights of
   ``denoise_sigma_levels`` 8-bit levels, so edges stronger than the noise
   survive: the usual edge-preserving denoise of camera pipelines). On a flat
   patch of white noise either filter divides the standard deviation by
   ``sum(w) / sqrt(sum(w**2))`` of its spatial weights ``w`` (the bilateral once its
   range sigma is large against the noise).
2. **Temporal denoise** (``temporal_strength`` ``a``, 0: off): a recursive
   filter ``y_t = a y_{t-1} + (1 - a) x_t`` on every pixel whose change
   ``|x_t - y_{t-1}|`` (largest over the channels) is at most
   ``temporal_threshold_levels``; moving pixels take ``x_t`` unchanged (the motion
   detection of video denoisers, which avoids ghost trails). On static white
   noise the steady-state variance falls by ``(1 - a) / (1 + a)``. Deterministic:
   no random numbers, the state restarts with :meth:`Isp.reset`.
3. **Tone curve** (``tone_black``, ``tone_gamma``): ``f(x) = clip((x - b) / (1 - b),
   0, 1) ** g`` on ``x = value / 255``: monotone non-decreasing with the fixed points
   ``f(x) = 0`` for ``x <= b`` and ``f(1) = 1``. The black clamp ``b`` hides the
   residual noise floor of the shadows (cameras set their black point above the
   noise so dark sky and roads read as black); ``g > 1`` deepens the shadows and
   mid-tones while keeping highlights (the night "contrast" curve).
4. **Sharpening** (``sharpen_amount`` ``k``, ``sharpen_sigma_px`` ``s``): unsharp
   mask ``y = x + k (x - G_s * x)``: flat regions are unchanged, edges gain
   ``k`` times their high-pass (restores the acutance denoising took away).
5. **JPEG** (``jpeg_quality``, None: off): ``cv2.imencode`` / ``cv2.imdecode`` at
   that quality (1..100; baseline JPEG with 4:2:0 chroma subsampling): the 8x8
   block quantisation that removes the remaining fine grain and adds blocking.

The default :class:`IspConfig` is the identity (every step off), so a camera
without an ISP delivers the sensor's frame unchanged; :data:`ISP_PRESETS` holds the
calibrated night cameras (``docs/night_camera.md``). OpenCV runs every filter on
one thread when the caller set ``cv2.setNumThreads(1)``; about 2-3 ms per
320x240 frame on one core (``benchmarks/bench_camera.py``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import cv2
import numpy as np

from adtrack.errors import InvalidValue
from adtrack.fields import check_fields, spec

#: Spatial denoise filters.
DENOISE_KINDS = ("none", "gaussian", "bilateral")


@dataclass(frozen=True)
class IspConfig:
    """Parameters of the ISP steps (see the module docstring for each step's law)."""

    denoise: str = spec("none", "Spatial denoise filter.", choices=DENOISE_KINDS)
    denoise_sigma_px: float = spec(1.0, "Standard deviation of the spatial weights.", unit="px",
                                   low=0.3, high=5.0)
    denoise_sigma_levels: float = spec(20.0, "Bilateral range standard deviation.",
                                       unit="8-bit levels", low=1e-3, high=255.0)
    temporal_strength: float = spec(0.0, "Weight a of the previous output in the recursive "
                                         "filter (0: off).", low=0.0, high=0.95)
    temporal_threshold_levels: float = spec(12.0, "Largest change still treated as static.",
                                            unit="8-bit levels", low=0.0, high=255.0)
    tone_black: float = spec(0.0, "Input level mapped to black, fraction of full scale.",
                             low=0.0, high=0.5, high_open=True)
    tone_gamma: float = spec(1.0, "Exponent of the tone curve.", low=0.3, high=4.0)
    sharpen_amount: float = spec(0.0, "Unsharp-mask gain k (0: off).", low=0.0, high=4.0)
    sharpen_sigma_px: float = spec(1.0, "Standard deviation of the unsharp mask's blur.",
                                   unit="px", low=0.3, high=5.0)
    jpeg_quality: int | None = spec(None, "JPEG quality (null: no compression).", low=1,
                                    high=100)

    def __post_init__(self) -> None:
        check_fields(self)

    @property
    def identity(self) -> bool:
        """Whether every step is off (the frame passes unchanged)."""
        return (self.denoise == "none" and self.temporal_strength == 0.0
                and self.tone_black == 0.0 and self.tone_gamma == 1.0
                and self.sharpen_amount == 0.0 and self.jpeg_quality is None)

    def to_dict(self) -> dict[str, object]:
        """Every parameter, JSON-ready."""
        return asdict(self)


#: ISP presets named like the sensor presets: a consumer drone camera's processing
#: (calibrated against real night UAV frames, ``docs/night_camera.md``).
ISP_PRESETS: dict[str, IspConfig] = {
    "day": IspConfig(denoise="bilateral", denoise_sigma_px=0.8, denoise_sigma_levels=10.0,
                     sharpen_amount=0.5, jpeg_quality=90),
    "dusk": IspConfig(denoise="bilateral", denoise_sigma_px=1.0, denoise_sigma_levels=20.0,
                      sharpen_amount=0.4, jpeg_quality=85),
    "urban_night": IspConfig(denoise="bilateral", denoise_sigma_px=1.0,
                             denoise_sigma_levels=6.0, tone_black=0.015, tone_gamma=1.15,
                             sharpen_amount=0.3, jpeg_quality=90),
    "moonless_rural": IspConfig(denoise="bilateral", denoise_sigma_px=2.0,
                                denoise_sigma_levels=50.0, sharpen_amount=0.3,
                                jpeg_quality=80),
}


def isp_preset(name: str, **overrides: object) -> IspConfig:
    """Return the named :data:`ISP_PRESETS` entry with fields replaced by ``overrides``.

    Raises
    ------
    ValueError
        For an unknown preset or field name.
    """
    if name not in ISP_PRESETS:
        raise InvalidValue(f"unknown ISP preset {name!r}; known: {sorted(ISP_PRESETS)}")
    unknown = sorted(set(overrides) - {f.name for f in fields(IspConfig)})
    if unknown:
        raise InvalidValue(f"unknown IspConfig field(s) {unknown}")
    return replace(ISP_PRESETS[name], **overrides)  # type: ignore[arg-type]


def tone_curve_lut(black: float, gamma: float) -> np.ndarray:
    """The tone curve ``f`` as a (256,) uint8 table: ``round(255 f(v / 255))``."""
    x = np.arange(256, dtype=np.float64) / 255.0
    y = np.clip((x - black) / (1.0 - black), 0.0, 1.0) ** gamma
    return np.round(y * 255.0).astype(np.uint8)


def spatial_weights(sigma_px: float, kind: str) -> np.ndarray:
    """The 2-D spatial weights (unnormalised) ``kind`` uses at ``sigma_px``.

    ``"gaussian"``: the outer product of ``cv2.getGaussianKernel`` at the size
    ``cv2.GaussianBlur`` picks for 8-bit images (``round(6 sigma + 1)``, made odd);
    ``"bilateral"``: ``exp(-r^2 / (2 sigma^2))`` on the disc of radius
    ``round(1.5 sigma)`` (``cv2.bilateralFilter`` with ``d <= 0``).
    """
    if kind == "gaussian":
        size = round(sigma_px * 3.0 * 2.0 + 1.0) | 1  # OpenCV: 8-bit images, 3 sigma
        k = cv2.getGaussianKernel(size, sigma_px, cv2.CV_64F)[:, 0]
        return np.outer(k, k)
    if kind == "bilateral":
        radius = max(round(sigma_px * 1.5), 1)
        r = np.arange(-radius, radius + 1, dtype=np.float64)
        r2 = r[:, None] ** 2 + r[None, :] ** 2
        return np.where(r2 <= radius * radius, np.exp(-r2 / (2.0 * sigma_px**2)), 0.0)
    raise InvalidValue(f"spatial_weights: kind must be 'gaussian' or 'bilateral', got {kind!r}")


def noise_reduction(sigma_px: float, kind: str) -> float:
    """Factor by which ``kind`` divides the std of white noise on a flat patch.

    ``sum(w) / sqrt(sum(w^2))`` over :func:`spatial_weights` (a weighted mean of
    independent samples).
    """
    w = spatial_weights(sigma_px, kind)
    return float(w.sum() / math.sqrt(float((w * w).sum())))


class Isp:
    """A running ISP: the configured steps plus the temporal filter's state.

    Parameters
    ----------
    config : IspConfig
    """

    def __init__(self, config: IspConfig) -> None:
        self.config = config
        self._tone = tone_curve_lut(config.tone_black, config.tone_gamma)
        self._params = config.to_dict()
        self.reset()

    def reset(self) -> None:
        """Forget the temporal filter's previous frame."""
        self._previous: np.ndarray | None = None

    def process(self, image: np.ndarray) -> tuple[np.ndarray, dict[str, object]]:
        """Run the steps on one frame.

        Parameters
        ----------
        image : (H, W, 3) uint8
            Display-encoded RGB from the sensor.

        Returns
        -------
        image : (H, W, 3) uint8
            The processed frame (``image`` itself when the ISP is the identity).
        metadata : dict
            ``{"isp": {every IspConfig field, "temporal_static_fraction": fraction
            of pixels the temporal filter blended (0 without it)}}``.
        """
        cfg = self.config
        static = 0.0
        if cfg.identity:
            return image, {"isp": {**self._params, "temporal_static_fraction": static}}
        out = image
        if cfg.denoise == "gaussian":
            out = cv2.GaussianBlur(out, (0, 0), cfg.denoise_sigma_px,
                                   borderType=cv2.BORDER_REFLECT_101)
        elif cfg.denoise == "bilateral":
            out = cv2.bilateralFilter(out, 0, cfg.denoise_sigma_levels, cfg.denoise_sigma_px,
                                      borderType=cv2.BORDER_REFLECT_101)
        if cfg.temporal_strength > 0.0:
            current = out.astype(np.float32)
            previous = self._previous
            if previous is None or previous.shape != current.shape:
                blended = current
            else:
                diff = cv2.subtract(previous, current)
                change = cv2.absdiff(previous, current).reshape(-1, 3)
                largest = np.maximum(np.maximum(change[:, 0], change[:, 1]), change[:, 2])
                still = largest.reshape(current.shape[:2]) <= cfg.temporal_threshold_levels
                static = float(still.mean())
                weight = still.astype(np.float32) * np.float32(cfg.temporal_strength)
                blended = current + diff * cv2.merge([weight, weight, weight])
            self._previous = blended
            out = np.clip(blended + 0.5, 0.0, 255.0).astype(np.uint8)
        if cfg.tone_black != 0.0 or cfg.tone_gamma != 1.0:
            out = cv2.LUT(out, self._tone)
        if cfg.sharpen_amount > 0.0:
            blur = cv2.GaussianBlur(out, (0, 0), cfg.sharpen_sigma_px,
                                    borderType=cv2.BORDER_REFLECT_101)
            out = cv2.addWeighted(out, 1.0 + cfg.sharpen_amount, blur, -cfg.sharpen_amount, 0.0)
        if cfg.jpeg_quality is not None:
            ok, data = cv2.imencode(".jpg", out[:, :, ::-1],
                                    [cv2.IMWRITE_JPEG_QUALITY, int(cfg.jpeg_quality)])
            if not ok:
                raise RuntimeError("cv2.imencode failed to write the JPEG")
            decoded = cv2.imdecode(data, cv2.IMREAD_COLOR)
            if decoded is None:
                raise RuntimeError("cv2.imdecode failed to read the JPEG back")
            out = decoded[:, :, ::-1]
        return np.ascontiguousarray(out), {"isp": {**self._params,
                                                   "temporal_static_fraction": static}}
