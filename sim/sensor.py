"""Image-sensor model: electrons -> noisy digital numbers -> tone-mapped 8-bit RGB.

Units and chain (per pixel and colour channel ``c``)
----------------------------------------------------
1. Input: the mean photo-electron *rate* ``r_c`` in e-/s (see
   :func:`sim.nightcam.electron_rate`), which already contains optics, vignetting
   and quantum efficiency.
2. Fixed pattern (per sensor, from the camera seed): PRNU multiplies the rate by
   ``1 + prnu * N(0, 1)``; DSNU makes the per-pixel dark current lognormal with mean
   ``dark_current_e_per_s`` and relative spread ``dsnu``.
3. Mean collected charge ``mu = (r_c * prnu_map + dark_map) * t_exp`` electrons.
4. Shot noise: ``Poisson(mu)``. Exact sampling when ``mu < poisson_exact_below_e``
   (table inversion plus superposition, :func:`poisson_small`); above, the normal
   approximation ``mu + sqrt(mu) * z`` with the same mean and variance (the variance
   law stays exact).
5. Full-well clip at ``full_well_e``; then read noise ``N(0, read_noise_e^2)`` per
   pixel and row noise ``N(0, row_noise_e^2)`` shared by all pixels of a row.
6. Conversion: ``DN = e * g_dn_per_e + black_level_dn`` with ``g_dn_per_e = gain *
   (2**adc_bits - 1 - black_level_dn) / full_well_e`` (unity analog gain maps the
   full well onto the ADC range); round, clip to ``[0, 2**adc_bits - 1]``.
7. Processing: ``x = clip((DN - black) * wb_c / (2**adc_bits - 1 - black), 0, 1)``,
   display encoding ``x ** (1 / gamma)``, 8-bit. One look-up table per channel.

Hence, below saturation, ``Var[DN] = g**2 * (mu + read_noise_e**2 + row_noise_e**2)
+ 1/12`` (quantisation), the photon-transfer law the tests check.

Auto-exposure meters the noise-free mean luminance of the rate image and moves
``t_exp * gain`` towards ``ae_target * full_well_e / mean_rate`` (a fraction
``ae_speed`` per frame in log space), filling exposure time first (at most
``exposure_max_s`` and the frame period), then gain (at most ``gain_max``, the
total analogue and digital gain): a scene darker than that product allows gives a
dark frame. The ISP after the read-out is :mod:`sim.isp`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from functools import lru_cache

import numba
import numpy as np

from sim.kernels import VECTOR_KERNEL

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
        raise ValueError(f"{owner}.{name} must be in {lo}{low}, {high}{hi}, got {value!r}")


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
            raise ValueError(f"{o}.adc_bits must be an integer in [8, 16], got {self.adc_bits!r}")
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
            raise ValueError(f"{o}.white_balance must be 3 positive numbers, got {wb!r}")
        for value in wb:
            _check(o, "white_balance", value, 0.0, inf, low_open=True, high_open=True)
        object.__setattr__(self, "white_balance", tuple(float(v) for v in wb))
        _check(o, "poisson_exact_below_e", self.poisson_exact_below_e, 0.0, 1e4)
        for name, low in (("motion_blur_max_samples", 2), ("noise_bank_size", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{o}.{name} must be an integer >= {low}, got {value!r}")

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
        raise ValueError(f"unknown sensor preset {name!r}; known: {sorted(SENSOR_PRESETS)}")
    known = {f.name for f in fields(SensorConfig)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"unknown SensorConfig field(s) {unknown}")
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
        raise ValueError(f"frame_period_s must be a positive number of seconds, "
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


@dataclass(frozen=True)
class FixedPattern:
    """Per-sensor fixed-pattern maps for one image shape.

    Attributes
    ----------
    prnu_gain : (3, H, W) float32
        Multiplicative photo-response map, mean 1.
    dark_rate : (3, H, W) float32
        Per-pixel dark current, e-/s, lognormal with the configured mean.
    """

    prnu_gain: np.ndarray
    dark_rate: np.ndarray

    @classmethod
    def generate(cls, shape: tuple[int, int], config: SensorConfig, seed: int) -> FixedPattern:
        """Draw the maps for an ``(H, W)`` sensor from ``seed`` (same seed, same sensor)."""
        rng = np.random.default_rng([seed, 0xF1FED])
        full = (3, *shape)
        prnu = 1.0 + config.prnu * rng.standard_normal(full, dtype=np.float32)
        sigma = config.dsnu
        dark = config.dark_current_e_per_s * np.exp(
            sigma * rng.standard_normal(full, dtype=np.float32) - 0.5 * sigma * sigma
        )
        return cls(prnu_gain=prnu.astype(np.float32), dark_rate=dark.astype(np.float32))


class NoiseSource:
    """Seeded source of the per-frame random numbers of the sensor.

    Standard normals come from two pre-generated banks of ``bank_size`` float32
    values: a frame draws the segments ``a = A[i:i+n], b = B[j:j+n]`` at fresh random
    offsets ``i, j``; ``(a + b) / sqrt(2)`` and ``(a - b) / sqrt(2)`` are exactly
    standard normal and independent of each other. Two frames share a bank
    segment only when offsets fall within ``n`` of each other; the shared part then
    correlates them by at most 0.5, at a random raster shift. ``bank_size = 0``
    draws fresh normals every frame. The per-row offsets are always fresh; the
    uniforms of exact Poisson sampling come from a fresh 64-bit key per frame, the
    uniforms of pixel ``p`` being the SplitMix64 output of ``key + p * gamma``
    (:func:`counter_uniforms`).

    Parameters
    ----------
    seed : int
    bank_size : int
        Length of each normal bank (0: no bank).
    """

    def __init__(self, seed: int, bank_size: int) -> None:
        self._rng = np.random.default_rng([seed, 0x5E1502])
        self._banks: tuple[np.ndarray, np.ndarray] | None = None
        if bank_size:
            self._banks = (
                self._rng.standard_normal(bank_size, dtype=np.float32),
                self._rng.standard_normal(bank_size, dtype=np.float32),
            )

    def normal_pair(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Two (n,) float32 arrays ``a, b`` of independent standard normals.

        Views of the banks at fresh offsets, or two fresh draws without a bank (or
        when ``n`` exceeds it).
        """
        if self._banks is None or n > self._banks[0].size:
            return (self._rng.standard_normal(n, dtype=np.float32),
                    self._rng.standard_normal(n, dtype=np.float32))
        a, b = self._banks
        i, j = self._rng.integers(0, a.size - n + 1, size=2)
        return a[i : i + n], b[j : j + n]

    def key(self) -> np.uint64:
        """A fresh 64-bit key for :func:`counter_uniforms`."""
        return self._rng.integers(0, 1 << 64, dtype=np.uint64, endpoint=False)

    def row_normal(self, n: int) -> np.ndarray:
        """Return ``n`` standard-normal float32 values for row offsets."""
        return self._rng.standard_normal(n, dtype=np.float32)


_GAMMA = np.uint64(0x9E3779B97F4A7C15)


@numba.njit(cache=True, nogil=True, inline="always")
def _splitmix_uniforms(key, index):  # pragma: no cover - compiled
    """Two float32 uniforms on [0, 1) (24 bits each) from SplitMix64 of ``key + index gamma``."""
    z = key + np.uint64(index) * _GAMMA
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    scale = np.float32(1.0 / (1 << 24))
    u_a = np.float32(z >> np.uint64(40)) * scale
    u_b = np.float32((z >> np.uint64(16)) & np.uint64(0xFFFFFF)) * scale
    return u_a, u_b


@numba.njit(cache=True, nogil=True)
def _counter_uniforms(key, n, u_a, u_b):  # pragma: no cover - compiled
    for p in range(n):
        u_a[p], u_b[p] = _splitmix_uniforms(key, p)


def counter_uniforms(key: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The uniforms ``(u_a, u_b)`` (n,) float32 of pixels ``0..n-1`` under ``key``.

    SplitMix64 (Steele, Lea and Flood, "Fast splittable pseudorandom number
    generators", OOPSLA 2014) of the counter ``key + p * 0x9E3779B97F4A7C15``: the
    top 24 bits give ``u_a``, the next 24 ``u_b``.
    """
    u_a = np.empty(n, np.float32)
    u_b = np.empty(n, np.float32)
    _counter_uniforms(np.uint64(key), n, u_a, u_b)
    return u_a, u_b


#: Grid step of the means in the Poisson tables, electrons.
POISSON_GRID_E = 1.0 / 32.0
#: Guide-table resolution (cells of the unit interval) per grid mean.
POISSON_GUIDE_CELLS = 1024


@lru_cache(maxsize=4)
def _poisson_tables(limit_e: float) -> tuple[np.ndarray, np.ndarray]:
    """CDF table ``(M, K)`` float64 and guide table ``(M, G)`` int16 for means ``m * grid``.

    Rows cover the means ``0, grid, ..., >= limit_e``; ``K`` is large enough that the
    Poisson tail beyond it is below 1e-15 (the last CDF entry is set to 1), and
    ``guide[m, g] = min{k : F_m(k) > g / G}``, stored as ``~k = -k - 1`` when
    ``F_m(k) < (g + 1) / G``: only then can a uniform of cell ``g`` need a search
    (otherwise ``F_m(k) > u`` for every ``u < (g + 1) / G`` and ``k`` is the quantile).
    """
    rows = math.ceil(limit_e / POISSON_GRID_E) + 1
    means = np.arange(rows) * POISSON_GRID_E
    top = float(means[-1])
    size = math.ceil(top + 12.0 * math.sqrt(top) + 12.0)
    k = np.arange(size)
    log_fact = np.array([math.lgamma(v + 1.0) for v in k])
    with np.errstate(divide="ignore", invalid="ignore"):
        log_pmf = k[None, :] * np.log(means[:, None]) - means[:, None] - log_fact[None, :]
    pmf = np.exp(np.nan_to_num(log_pmf, nan=-np.inf))
    pmf[0] = 0.0
    pmf[0, 0] = 1.0
    cdf = np.cumsum(pmf, axis=1)
    cdf[:, -1] = 1.0
    levels = np.arange(POISSON_GUIDE_CELLS) / POISSON_GUIDE_CELLS
    guide = np.stack([np.searchsorted(row, levels, side="right") for row in cdf])
    upper = np.take_along_axis(cdf, guide, axis=1) < (levels + 1.0 / POISSON_GUIDE_CELLS)
    guide = guide.astype(np.int16)  # K <= 11 213 for limit_e <= 1e4
    return cdf, np.where(upper, ~guide, guide)


@numba.njit(cache=True, nogil=True, inline="always")
def _poisson_one(mean, u_a, u_b, cdf, guide):  # pragma: no cover - compiled
    """One exact Poisson(mean) sample; see :func:`poisson_small`."""
    rows, cells = guide.shape
    scaled = mean * np.float32(1.0 / POISSON_GRID_E)
    m = min(np.int64(scaled), rows - 1)
    k = np.int64(guide[m, np.int64(u_a * np.float32(cells))])
    if k < 0:  # the guide cell holds a CDF step: search from its start
        k = ~k
        while cdf[m, k] <= u_a:
            k += 1
    # X2 ~ Poisson(rho) is 0 unless u_b >= exp(-rho) >= 1 - rho (cheap screen).
    rho = (scaled - np.float32(m)) * np.float32(POISSON_GRID_E)
    if u_b + rho >= np.float32(1.0):
        r = np.float64(rho)
        u = np.float64(u_b)
        term = math.exp(-r)
        total = term
        j = 0
        while u >= total and j < 64:
            j += 1
            term *= r / j
            total += term
        k += j
    return np.float32(k)


@numba.njit(cache=True, nogil=True)
def _poisson_array(mean, u_a, u_b, cdf, guide, out):  # pragma: no cover - compiled
    for p in range(mean.size):
        out[p] = _poisson_one(mean[p], u_a[p], u_b[p], cdf, guide)


def poisson_small(mean: np.ndarray, uniform_a: np.ndarray, uniform_b: np.ndarray,
                  limit_e: float) -> np.ndarray:
    """Exact Poisson samples for small means, by table inversion and superposition.

    ``mean = m * grid + rho`` with ``0 <= rho < grid``: the sample is ``X1 + X2`` with
    ``X1 ~ Poisson(m * grid)`` read from the CDF table of the grid mean (a guide
    table gives the start, a short sequential search the exact quantile: the method
    of Chen and Asau) and ``X2 ~ Poisson(rho)`` by sequential inverse CDF.
    Independent Poisson variables add, so the sum is Poisson(mean) exactly; the only
    truncation is the table tail (< 1e-15).

    Parameters
    ----------
    mean : (n,) float32
        Means in ``[0, limit_e]``, electrons.
    uniform_a, uniform_b : (n,) float32
        Independent uniforms on [0, 1).
    limit_e : float
        Largest mean (sizes the tables, built once per value).

    Returns
    -------
    (n,) float32
    """
    cdf, guide = _poisson_tables(float(limit_e))
    mean = np.ascontiguousarray(mean, dtype=np.float32).reshape(-1)
    out = np.empty(mean.size, dtype=np.float32)
    _poisson_array(mean, np.ascontiguousarray(uniform_a, dtype=np.float32).reshape(-1),
                   np.ascontiguousarray(uniform_b, dtype=np.float32).reshape(-1), cdf, guide,
                   out)
    return out


@numba.njit(**VECTOR_KERNEL)
def _expose_kernel(rate, prnu, dark, t, bank_a, bank_b, rows, key,
                   exact_below, full_well, read_noise, dn_per_e, offset, top, cdf, guide, lut,
                   raw, image):  # pragma: no cover - compiled
    """Charge, shot/read/row noise, ADC of every pixel; tone map when ``image`` has pixels.

    The normals of pixel ``p``: ``(a + b) / sqrt(2)`` for the shot noise and
    ``(a - b) / sqrt(2)`` for the read noise, ``a, b`` its bank values (independent
    standard normals: a rotation of an isotropic Gaussian pair).

    Per image row and channel, in vectorised passes: the charge and the normal
    approximation of every pixel; the list of pixels below ``exact_below``, their
    uniforms (:func:`_splitmix_uniforms`) and their guide-table entries; the exact
    sample replaces the approximation, read straight from the guide when it holds
    the quantile and the remainder ``Poisson(rho)`` is surely 0, else from
    :func:`_poisson_one` (the same value either way); then read and row noise and
    the ADC. Same random numbers per pixel as one pixel-by-pixel pass.
    """
    planes, h, w = rate.shape
    half = np.float32(math.sqrt(0.5))
    zero, unit = np.float32(0.0), np.float32(1.0)
    tone = image.shape[0] == h
    mu = np.empty(w, np.float32)
    e = np.empty(w, np.float32)
    exact = np.empty(w, np.uint32)  # columns below exact_below, then their means
    exact_mu = np.empty(w, np.float32)
    u_a, u_b = np.empty(w, np.float32), np.empty(w, np.float32)
    quantile = np.empty(w, np.int32)  # guide entry, -1 where _poisson_one must decide
    flat_guide = guide.ravel()
    last_row = np.float32(guide.shape[0] - 1)
    cells, row_cells = np.float32(guide.shape[1]), np.uint64(guide.shape[1])
    inv_grid, grid = np.float32(1.0 / POISSON_GRID_E), np.float32(POISSON_GRID_E)
    flat_image, flat_lut = image.ravel(), lut.ravel()
    lut_size = np.uint64(lut.shape[1])
    for r in range(h):
        row_e = rows[r]
        for ch in range(planes):
            p0 = (ch * h + r) * w
            rr, pr, dr = rate[ch, r], prnu[ch, r], dark[ch, r]
            za, zb = bank_a[p0:p0 + w], bank_b[p0:p0 + w]
            count = 0
            for c in range(w):
                m = max((rr[c] * pr[c] + dr[c]) * t, zero)
                mu[c] = m
                e[c] = m + math.sqrt(m) * ((za[c] + zb[c]) * half)  # normal approximation
                count += m < exact_below
            if count:
                n = 0
                for c in range(w):
                    exact[n] = c
                    exact_mu[n] = mu[c]
                    n += mu[c] < exact_below
                first = np.uint64(p0)
                for q in range(n):
                    u_a[q], u_b[q] = _splitmix_uniforms(key, first + np.uint64(exact[q]))
                for q in range(n):
                    scaled = exact_mu[q] * inv_grid
                    m = min(np.float32(np.uint64(scaled)), last_row)
                    k = flat_guide[np.uint64(m) * row_cells + np.uint64(u_a[q] * cells)]
                    sure = u_b[q] + (scaled - m) * grid < unit
                    quantile[q] = np.int32(k) if sure else np.int32(-1)
                for q in range(n):
                    c = exact[q]
                    if quantile[q] >= 0:
                        e[c] = np.float32(quantile[q])
                    else:
                        e[c] = _poisson_one(exact_mu[q], u_a[q], u_b[q], cdf, guide)
            out = raw[ch, r]
            for c in range(w):
                v = min(e[c], full_well) + read_noise * ((za[c] - zb[c]) * half) + row_e
                out[c] = np.uint16(min(max(v * dn_per_e + offset, zero), top))
        if tone:
            pixel = np.uint64(r * w * planes)
            for ch in range(planes):
                codes = raw[ch, r]
                table = np.uint64(ch) * lut_size
                for c in range(w):
                    code = table + np.uint64(codes[c])
                    flat_image[pixel + np.uint64(planes * c + ch)] = flat_lut[code]


def _read_out(rate: np.ndarray, exposure: Exposure, config: SensorConfig,
              pattern: FixedPattern, noise: NoiseSource,
              lut: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`expose` and, with a :func:`tone_lut` table, the (H, W, 3) uint8 frame, in one pass."""
    if rate.shape != pattern.prnu_gain.shape:
        raise ValueError(f"rate shape {rate.shape} does not match the sensor "
                         f"{pattern.prnu_gain.shape}")
    _, height, width = rate.shape
    n = rate.size
    bank_a, bank_b = noise.normal_pair(n)
    key = noise.key()
    if config.row_noise_e > 0.0:
        rows = noise.row_normal(height) * np.float32(config.row_noise_e)
    else:
        rows = np.zeros(height, dtype=np.float32)
    cdf, guide = _poisson_tables(float(config.poisson_exact_below_e))
    raw = np.empty(rate.shape, dtype=np.uint16)
    image = (np.empty((height, width, 3), dtype=np.uint8) if lut is not None
             else np.empty((0, 0, 3), dtype=np.uint8))
    _expose_kernel(np.asarray(rate, dtype=np.float32), pattern.prnu_gain, pattern.dark_rate,
                   np.float32(exposure.exposure_s), bank_a, bank_b, rows, key,
                   np.float32(config.poisson_exact_below_e), np.float32(config.full_well_e),
                   np.float32(config.read_noise_e),
                   np.float32(config.dn_per_electron(exposure.gain)),
                   np.float32(config.black_level_dn + 0.5), np.float32(config.adc_max_dn + 0.5),
                   cdf, guide, np.empty((3, 1), np.uint8) if lut is None else lut, raw, image)
    return raw, (image if lut is not None else None)


def expose(
    rate: np.ndarray,
    exposure: Exposure,
    config: SensorConfig,
    pattern: FixedPattern,
    noise: NoiseSource,
) -> np.ndarray:
    """Integrate an electron-rate image and read it out through the ADC.

    Per pixel: charge ``mu = max(0, (rate * prnu + dark) * t)``; shot noise, exact
    Poisson (:func:`poisson_small`, uniforms from :func:`counter_uniforms`) below
    ``poisson_exact_below_e``, else ``mu + sqrt(mu) z``; full-well clip; read noise
    ``read_noise_e z'`` and the row offset; ``DN = e g + black``, rounded and clipped.
    One compiled pass over the pixels.

    Parameters
    ----------
    rate : (3, H, W) float32
        Mean photo-electron rate per channel plane, e-/s.
    exposure : Exposure
    config : SensorConfig
    pattern : FixedPattern
        Fixed-pattern maps of shape (3, H, W).
    noise : NoiseSource
        Draws, in order: one bank pair ``a, b`` (shot noise ``(a + b) / sqrt(2)``,
        read noise ``(a - b) / sqrt(2)``: independent), the uniform key, the row offsets.

    Returns
    -------
    (3, H, W) uint16
        Raw ADC codes in ``[0, 2**adc_bits - 1]``, black level included.
    """
    return _read_out(rate, exposure, config, pattern, noise, None)[0]


def tone_lut(config: SensorConfig) -> np.ndarray:
    """Look-up table (3, 2**adc_bits) uint8 from raw DN to display value per channel."""
    dn = np.arange(config.adc_max_dn + 1, dtype=np.float64)
    span = config.adc_max_dn - config.black_level_dn
    lin = (dn[None, :] - config.black_level_dn) / span * np.asarray(config.white_balance)[:, None]
    encoded = np.clip(lin, 0.0, 1.0) ** (1.0 / config.gamma)
    return np.round(encoded * 255.0).astype(np.uint8)


class Sensor:
    """A seeded sensor instance: fixed pattern, noise source, auto-exposure state.

    Parameters
    ----------
    config : SensorConfig
    shape : (int, int)
        Image size ``(H, W)``; images are (3, H, W) planes.
    seed : int
        Seeds the fixed pattern (the physical sensor) and the temporal noise.
    frame_period_s : float or None
        Frame period, seconds: bounds every exposure (:func:`longest_exposure_s`,
        the manual ``exposure_s`` too); None: ``exposure_max_s`` only.
    """

    def __init__(self, config: SensorConfig, shape: tuple[int, int], seed: int,
                 frame_period_s: float | None = None) -> None:
        self.config = config
        self.shape = (int(shape[0]), int(shape[1]))
        self.seed = int(seed)
        self.frame_period_s = frame_period_s
        self.longest_exposure_s = longest_exposure_s(config, frame_period_s)
        self.pattern = FixedPattern.generate(self.shape, config, self.seed)
        self._lut = tone_lut(config)
        self.reset(self.seed)

    def reset(self, seed: int) -> None:
        """Restart temporal noise from ``seed`` and auto-exposure from the configured values."""
        self.noise = NoiseSource(int(seed), self.config.noise_bank_size)
        period = self.frame_period_s
        start = self.config.exposure_s if period is None else min(self.config.exposure_s, period)
        self.exposure = Exposure(start, self.config.gain)

    def next_exposure(self, rate: np.ndarray) -> Exposure:
        """Update and return the exposure for a frame whose mean rate image is ``rate``."""
        if self.config.auto_exposure:
            self.exposure = auto_exposure(meter(rate), self.exposure, self.config,
                                          self.frame_period_s)
        return self.exposure

    def read_out(self, rate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Expose ``rate`` (3, H, W) e-/s -> ``(raw (3, H, W) uint16, rgb (H, W, 3) uint8)``."""
        raw, image = _read_out(rate, self.exposure, self.config, self.pattern, self.noise,
                               self._lut)
        return raw, image  # type: ignore[return-value]
