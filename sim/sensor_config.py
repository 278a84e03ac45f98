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
from adtrack.fields import check_argument, check_fields, invalid, spec

#: Rec. 709 luminance weights used for metering.
LUMA = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)


@dataclass(frozen=True)
class SensorConfig:
    """Optics, sensor, ADC, auto-exposure and processing parameters (SI units).

    Every field carries its documentation, unit and range (:func:`adtrack.fields.spec`).
    Between fields: ``black_level_dn < 2**adc_bits - 1``,
    ``gain_min <= gain <= gain_max`` and ``exposure_min_s <= exposure_max_s``.
    """

    pixel_pitch_m: float = spec(2.9e-6, "Pixel pitch (the rendered pixel is one sensor pixel "
                                        "of this size).", unit="m", low=0.0, high=1e-3,
                                low_open=True)
    f_number: float = spec(1.6, "Lens f-number N.", low=0.5, high=64.0)
    lens_transmission: float = spec(0.9, "Optical transmission T of the lens.", low=0.0,
                                    high=1.0, low_open=True)
    vignetting_exponent: float = spec(4.0, "Exponent k of the relative illumination "
                                           "cos(theta)**k at off-axis angle theta (4: natural "
                                           "vignetting, 0: none).", low=0.0, high=8.0)
    qe: float = spec(0.6, "Quantum efficiency of one colour channel including its filter.",
                     low=0.0, high=1.0, low_open=True)
    photons_per_lumen: float = spec(4.09e15, "Photons per second per lumen reaching one colour "
                                             "channel (4.09e15 for 555 nm light: 1 lm = 1/683 "
                                             "W, 3.58e-19 J per photon).", unit="1/(s lm)",
                                    low=0.0, low_open=True)
    full_well_e: float = spec(11000.0, "Full-well capacity.", unit="e-", low=0.0, low_open=True)
    read_noise_e: float = spec(1.5, "Read-noise standard deviation.", unit="e- rms", low=0.0)
    row_noise_e: float = spec(0.3, "Standard deviation of a per-row offset.", unit="e- rms",
                              low=0.0)
    dark_current_e_per_s: float = spec(4.0, "Mean dark current per pixel.", unit="e-/s",
                                       low=0.0)
    dsnu: float = spec(0.4, "Dark-signal non-uniformity: relative spread (lognormal sigma) of "
                            "the per-pixel dark current.", low=0.0, high=3.0)
    prnu: float = spec(0.01, "Photo-response non-uniformity: relative standard deviation of "
                             "the per-pixel gain.", low=0.0, high=0.5, high_open=True)
    adc_bits: int = spec(12, "ADC resolution.", unit="bit", low=8, high=16)
    black_level_dn: float = spec(64.0, "Black-level offset added before the ADC (below "
                                       "2**adc_bits - 1).", unit="DN", low=0.0)
    exposure_s: float = spec(1.0 / 60.0, "Exposure time (manual value, or the auto-exposure "
                                         "start).", unit="s", low=0.0, low_open=True)
    gain: float = spec(1.0, "Analog gain (manual value, or the auto-exposure start), in "
                            "[gain_min, gain_max].", low=1.0)
    gain_min: float = spec(1.0, "Least total analogue times digital gain.", low=1.0)
    gain_max: float = spec(64.0, "Largest total analogue times digital gain (>= gain_min).",
                           low=1.0)
    auto_exposure: bool = spec(True, "Whether exposure and gain follow the metered scene.")
    ae_target: float = spec(0.18, "Target mean luminance as a fraction of the ADC range.",
                            low=0.0, high=1.0, low_open=True, high_open=True)
    ae_speed: float = spec(0.5, "Fraction of the log-exposure error corrected per frame.",
                           low=0.0, high=1.0, low_open=True)
    exposure_min_s: float = spec(2.0e-5, "Shortest exposure time.", unit="s", low=0.0,
                                 low_open=True)
    exposure_max_s: float = spec(1.0 / 30.0, "Longest exposure time (>= exposure_min_s).",
                                 unit="s", low=0.0, low_open=True)
    gamma: float = spec(2.2, "Display encoding exponent: output x ** (1 / gamma).", low=0.0,
                        low_open=True)
    white_balance: tuple[float, float, float] = spec(
        (1.0, 1.0, 1.0), "Digital per-channel gains applied before the tone curve.", low=0.0,
        low_open=True)
    poisson_exact_below_e: float = spec(8.0, "Mean charge below which shot noise is sampled "
                                             "exactly.", unit="e-", low=0.0, high=1e4)
    motion_blur: bool = spec(True, "Whether camera and target motion during the exposure blur "
                                   "the image.")
    motion_blur_max_samples: int = spec(8, "Most sub-exposure samples along a motion path.",
                                        low=2)
    noise_bank_size: int = spec(1 << 21, "Length of each of the two pre-generated "
                                         "standard-normal banks the temporal noise is drawn "
                                         "from (0: fresh draws every frame; see NoiseSource).",
                                low=0)

    def __post_init__(self) -> None:
        check_fields(self)
        if self.black_level_dn >= self.adc_max_dn:
            invalid(self, "black_level_dn", f"below 2**adc_bits - 1 ({self.adc_max_dn})")
        if self.gain_max < self.gain_min:
            invalid(self, "gain_max", f"at least gain_min ({self.gain_min:g})")
        if not self.gain_min <= self.gain <= self.gain_max:
            invalid(self, "gain", f"in [gain_min, gain_max] ([{self.gain_min:g}, "
                                  f"{self.gain_max:g}])")
        if self.exposure_max_s < self.exposure_min_s:
            invalid(self, "exposure_max_s", f"at least exposure_min_s ({self.exposure_min_s:g})")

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
    frame_period_s = check_argument(frame_period_s, "longest_exposure_s.frame_period_s",
                                    unit="s", low=0.0, low_open=True)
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
