"""Sensor configuration, its presets and the auto-exposure servo.

:class:`SensorConfig` holds the optics, sensor, ADC, auto-exposure and processing
parameters (SI units) and the conversions derived from them (electrons per lumen and
per nit, DN per electron); :data:`SENSOR_PRESETS` tunes one low-light CMOS camera per
lighting condition.

Auto-exposure meters the noise-free mean luminance of the rate image (:func:`meter`)
and moves ``t_exp * gain`` towards ``ae_target * full_well_e / mean_rate`` (a fraction
``ae_speed`` per frame in log space, :func:`auto_exposure`), filling exposure time first
(at most ``exposure_max_s`` and the frame period, :func:`longest_exposure_s`), then gain
(at most ``gain_max``, the total analogue and digital gain): a scene darker than that
product allows gives a dark frame.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from adtrack.errors import InvalidValue

#: Rec. 709 luminance weights used for metering.
LUMA = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)


def _check(owner: str, name: str, value: object, low: float, high: float,
           low_open: bool = False, high_open: bool = False) -> None:
    """Raise ValueError naming ``owner.name`` unless ``value`` is a finite number in range."""
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    if ok:
        v = float(value)  # type: ignore[arg-type]
        ok = math.isfinite(v) and (v > low if low_open else v >= low) and (
            v < high if high_open else v <= high
        )
    if not ok:
        lo = "(" if low_open else "["
        hi = ")" if high_open else "]"
        raise InvalidValue(f"{owner}.{name} must be in {lo}{low}, {high}{hi}, got {value!r}")


@dataclass(frozen=True)
class SensorConfig:
    """Optics, sensor, ADC, auto-exposure and processing parameters (SI units).

    Parameters
    ----------
    pixel_pitch_m : float
        Pixel pitch, metres (the rendered pixel is one sensor pixel of this size).
    f_number : float
        Lens f-number ``N``.
    lens_transmission : float
        Optical transmission ``T`` in (0, 1].
    vignetting_exponent : float
        Relative illumination ``cos(theta)**k`` at off-axis angle ``theta``
        (``k = 4`` natural vignetting, 0 none).
    qe : float
        Quantum efficiency of one colour channel including its filter, (0, 1].
    photons_per_lumen : float
        Photons per second per lumen reaching one colour channel (4.09e15 for
        555 nm light: 1 lm = 1/683 W, 3.58e-19 J per photon).
    full_well_e : float
        Full-well capacity, electrons, > 0.
    read_noise_e : float
        Read-noise standard deviation, electrons rms, >= 0.
    row_noise_e : float
        Standard deviation of a per-row offset, electrons rms, >= 0.
    dark_current_e_per_s : float
        Mean dark current, e-/s per pixel, >= 0.
    dsnu : float
        Dark-signal non-uniformity: relative spread (lognormal sigma) of the
        per-pixel dark current, >= 0.
    prnu : float
        Photo-response non-uniformity: relative standard deviation of the
        per-pixel gain, in [0, 0.5).
    adc_bits : int
        ADC resolution, 8..16 bits.
    black_level_dn : float
        Black-level offset added before the ADC, DN, ``0 <= black < 2**adc_bits - 1``.
    exposure_s : float
        Exposure time (manual value, or the auto-exposure start), seconds, > 0.
    gain : float
        Analog gain (manual value, or the auto-exposure start), in ``[gain_min, gain_max]``.
    gain_min, gain_max : float
        Gain limits (the total analogue times digital gain), ``1 <= gain_min <= gain_max``.
    auto_exposure : bool
        Whether exposure and gain follow the metered scene.
    ae_target : float
        Target mean luminance as a fraction of the ADC range, (0, 1).
    ae_speed : float
        Fraction of the log-exposure error corrected per frame, (0, 1].
    exposure_min_s, exposure_max_s : float
        Exposure-time limits, seconds, ``0 < min <= max``.
    gamma : float
        Display encoding exponent: output ``x ** (1 / gamma)``, > 0.
    white_balance : (3,) float
        Digital per-channel gains applied before the tone curve, > 0.
    poisson_exact_below_e : float
        Mean charge below which shot noise is sampled exactly, electrons, >= 0.
    motion_blur : bool
        Whether camera and target motion during the exposure blur the image.
    motion_blur_max_samples : int
        Most sub-exposure samples along a motion path, >= 2.
    noise_bank_size : int
        Length of each of the two pre-generated standard-normal banks that the
        temporal noise is drawn from (0: fresh draws every frame). See
        :class:`NoiseSource`.
    """

    pixel_pitch_m: float = 2.9e-6
    f_number: float = 1.6
    lens_transmission: float = 0.9
    vignetting_exponent: float = 4.0
    qe: float = 0.6
    photons_per_lumen: float = 4.09e15
    full_well_e: float = 11000.0
    read_noise_e: float = 1.5
    row_noise_e: float = 0.3
    dark_current_e_per_s: float = 4.0
    dsnu: float = 0.4
    prnu: float = 0.01
    adc_bits: int = 12
    black_level_dn: float = 64.0
    exposure_s: float = 1.0 / 60.0
    gain: float = 1.0
    gain_min: float = 1.0
    gain_max: float = 64.0
    auto_exposure: bool = True
    ae_target: float = 0.18
    ae_speed: float = 0.5
    exposure_min_s: float = 2.0e-5
    exposure_max_s: float = 1.0 / 30.0
    gamma: float = 2.2
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)
    poisson_exact_below_e: float = 8.0
    motion_blur: bool = True
    motion_blur_max_samples: int = 8
    noise_bank_size: int = 1 << 21

    def __post_init__(self) -> None:
        o = "SensorConfig"
        inf = math.inf
        _check(o, "pixel_pitch_m", self.pixel_pitch_m, 0.0, 1e-3, low_open=True)
        _check(o, "f_number", self.f_number, 0.5, 64.0)
        _check(o, "lens_transmission", self.lens_transmission, 0.0, 1.0, low_open=True)
        _check(o, "vignetting_exponent", self.vignetting_exponent, 0.0, 8.0)
        _check(o, "qe", self.qe, 0.0, 1.0, low_open=True)
        _check(o, "photons_per_lumen", self.photons_per_lumen, 0.0, inf, low_open=True,
               high_open=True)
        _check(o, "full_well_e", self.full_well_e, 0.0, inf, low_open=True, high_open=True)
        _check(o, "read_noise_e", self.read_noise_e, 0.0, inf, high_open=True)
        _check(o, "row_noise_e", self.row_noise_e, 0.0, inf, high_open=True)
        _check(o, "dark_current_e_per_s", self.dark_current_e_per_s, 0.0, inf, high_open=True)
        _check(o, "dsnu", self.dsnu, 0.0, 3.0)
        _check(o, "prnu", self.prnu, 0.0, 0.5, high_open=True)
        if isinstance(self.adc_bits, bool) or not isinstance(self.adc_bits, int) or not (
            8 <= self.adc_bits <= 16
        ):
            raise InvalidValue(f"{o}.adc_bits must be an integer in [8, 16], got {self.adc_bits!r}")
        _check(o, "black_level_dn", self.black_level_dn, 0.0, 2.0**self.adc_bits - 1.0,
               high_open=True)
        _check(o, "exposure_s", self.exposure_s, 0.0, inf, low_open=True, high_open=True)
        _check(o, "gain_min", self.gain_min, 1.0, inf, high_open=True)
        _check(o, "gain_max", self.gain_max, self.gain_min, inf, high_open=True)
        _check(o, "gain", self.gain, self.gain_min, self.gain_max)
        _check(o, "ae_target", self.ae_target, 0.0, 1.0, low_open=True, high_open=True)
        _check(o, "ae_speed", self.ae_speed, 0.0, 1.0, low_open=True)
        _check(o, "exposure_min_s", self.exposure_min_s, 0.0, inf, low_open=True, high_open=True)
        _check(o, "exposure_max_s", self.exposure_max_s, self.exposure_min_s, inf,
               high_open=True)
        _check(o, "gamma", self.gamma, 0.0, inf, low_open=True, high_open=True)
        wb = tuple(self.white_balance)
        if len(wb) != 3:
            raise InvalidValue(f"{o}.white_balance must be 3 positive numbers, got {wb!r}")
        for value in wb:
            _check(o, "white_balance", value, 0.0, inf, low_open=True, high_open=True)
        object.__setattr__(self, "white_balance", tuple(float(v) for v in wb))
        _check(o, "poisson_exact_below_e", self.poisson_exact_below_e, 0.0, 1e4)
        for name, low in (("motion_blur_max_samples", 2), ("noise_bank_size", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise InvalidValue(f"{o}.{name} must be an integer >= {low}, got {value!r}")

    @property
    def adc_max_dn(self) -> int:
        """Largest ADC code, ``2**adc_bits - 1``."""
        return (1 << self.adc_bits) - 1

    def dn_per_electron(self, gain: float) -> float:
        """Conversion gain in DN per electron at analog ``gain``."""
        return gain * (self.adc_max_dn - self.black_level_dn) / self.full_well_e

    def electrons_per_second_per_nit(self) -> float:
        """Electron rate (e-/s) of one pixel imaging a surface of 1 cd/m^2 on axis.

        Image-plane illuminance of a scene luminance ``L`` is ``pi * L * T / (4 N^2)``
        lux; times the pixel area, photons per lumen and QE.
        """
        image_lux_per_nit = math.pi * self.lens_transmission / (4.0 * self.f_number**2)
        return image_lux_per_nit * self.pixel_pitch_m**2 * self.photons_per_lumen * self.qe

    def electrons_per_lumen(self) -> float:
        """Electron rate (e-/s) per lumen of flux entering the aperture."""
        return self.lens_transmission * self.photons_per_lumen * self.qe

    def to_dict(self) -> dict[str, object]:
        """Every parameter, JSON-ready."""
        return asdict(self)


#: Sensor presets: a low-light CMOS camera (Sony STARVIS-class, 2.9 um pixels)
#: tuned per lighting condition; the optics and sensor are the same, the
#: auto-exposure limits differ.
SENSOR_PRESETS: dict[str, SensorConfig] = {
    "day": SensorConfig(exposure_s=1e-3, gain_max=4.0, exposure_max_s=1.0 / 60.0,
                        ae_target=0.18),
    "dusk": SensorConfig(exposure_s=1.0 / 60.0, gain_max=32.0, exposure_max_s=1.0 / 30.0),
    "urban_night": SensorConfig(exposure_s=1.0 / 30.0, gain=8.0, gain_max=8.0,
                                exposure_max_s=1.0 / 30.0, ae_target=0.15),
    "moonless_rural": SensorConfig(exposure_s=1.0 / 30.0, gain=32.0, gain_max=128.0,
                                   exposure_max_s=1.0 / 30.0, ae_target=0.12),
}


def sensor_preset(name: str, **overrides: object) -> SensorConfig:
    """Return the named :data:`SENSOR_PRESETS` entry, with fields replaced by ``overrides``.

    Raises
    ------
    ValueError
        For an unknown preset name or field name.
    """
    if name not in SENSOR_PRESETS:
        raise InvalidValue(f"unknown sensor preset {name!r}; known: {sorted(SENSOR_PRESETS)}")
    known = {f.name for f in fields(SensorConfig)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise InvalidValue(f"unknown SensorConfig field(s) {unknown}")
    return replace(SENSOR_PRESETS[name], **overrides)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Exposure:
    """Exposure settings of one frame: time (s) and analog gain (dimensionless)."""

    exposure_s: float
    gain: float


def meter(rate: np.ndarray) -> float:
    """Mean luminance of a (3, H, W) electron-rate image, e-/s (Rec. 709 weights)."""
    means = rate.reshape(3, -1).mean(axis=1, dtype=np.float64)
    return float(means @ LUMA.astype(np.float64))


def longest_exposure_s(config: SensorConfig, frame_period_s: float | None) -> float:
    """Longest exposure the sensor may use: ``exposure_max_s``, at most the frame period.

    A video sensor integrates each frame within its frame period (rolling
    read-out of the next frame starts when the period ends), so ``1 / fps``
    bounds the exposure whatever ``exposure_max_s`` says; None: no frame rate given.
    """
    if frame_period_s is None:
        return config.exposure_max_s
    if not (math.isfinite(frame_period_s) and frame_period_s > 0.0):
        raise InvalidValue(f"frame_period_s must be a positive number of seconds, "
                         f"got {frame_period_s!r}")
    return max(min(config.exposure_max_s, frame_period_s), config.exposure_min_s)


def auto_exposure(mean_rate_e_per_s: float, previous: Exposure, config: SensorConfig,
                  frame_period_s: float | None = None) -> Exposure:
    """Next exposure from a metered mean luminance rate.

    Parameters
    ----------
    mean_rate_e_per_s : float
        Metered mean luminance rate of the scene, e-/s (:func:`meter`).
    previous : Exposure
        The exposure of the previous frame (the starting point of the servo).
    config : SensorConfig
    frame_period_s : float or None
        Frame period, seconds: a further bound on the exposure time
        (:func:`longest_exposure_s`); None: ``exposure_max_s`` only.

    Returns
    -------
    Exposure
        ``t * g`` moved a fraction ``ae_speed`` (in log space) towards
        ``ae_target * full_well_e / mean_rate``; time fills first (up to
        :func:`longest_exposure_s`), then gain (up to ``gain_max``); both clipped
        to their limits. A scene too dark for ``t_max * gain_max`` stays dark:
        the frame is not pulled up to the target.
    """
    t_min, t_max = config.exposure_min_s, longest_exposure_s(config, frame_period_s)
    g_min, g_max = config.gain_min, config.gain_max
    floor = 1e-12
    wanted = config.ae_target * config.full_well_e / max(mean_rate_e_per_s, floor)
    wanted = min(max(wanted, t_min * g_min), t_max * g_max)
    current = previous.exposure_s * previous.gain
    product = math.exp(math.log(current) + config.ae_speed * (math.log(wanted) - math.log(current)))
    exposure_s = min(max(product / g_min, t_min), t_max)
    gain = min(max(product / exposure_s, g_min), g_max)
    return Exposure(exposure_s=exposure_s, gain=gain)
