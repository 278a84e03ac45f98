"""Sensor read-out: fixed pattern, noise and ADC, from electron rate to raw DN and 8-bit RGB.

Per pixel and colour channel ``c``, with the mean photo-electron rate ``r_c`` in e-/s
as input:

1. Fixed pattern (per sensor, from the camera seed, :class:`FixedPattern`): PRNU
   multiplies the rate by ``1 + prnu * N(0, 1)``; DSNU makes the per-pixel dark current
   lognormal with mean ``dark_current_e_per_s`` and relative spread ``dsnu``.
2. Mean collected charge ``mu = (r_c * prnu_map + dark_map) * t_exp`` electrons.
3. Shot noise: ``Poisson(mu)``. Exact sampling when ``mu < poisson_exact_below_e``
   (table inversion plus superposition, :func:`poisson_small`, uniforms from the
   counter-based generator :func:`counter_uniforms`); above, the normal approximation
   ``mu + sqrt(mu) * z`` with the same mean and variance (the variance law stays exact).
4. Full-well clip at ``full_well_e``; then read noise ``N(0, read_noise_e^2)`` per
   pixel and row noise ``N(0, row_noise_e^2)`` shared by all pixels of a row (normals
   from :class:`NoiseSource`).
5. Conversion: ``DN = e * g_dn_per_e + black_level_dn`` with ``g_dn_per_e = gain *
   (2**adc_bits - 1 - black_level_dn) / full_well_e`` (unity analog gain maps the
   full well onto the ADC range); round, clip to ``[0, 2**adc_bits - 1]`` (:func:`expose`).
6. Processing: ``x = clip((DN - black) * wb_c / (2**adc_bits - 1 - black), 0, 1)``,
   display encoding ``x ** (1 / gamma)``, 8-bit. One look-up table per channel
   (:func:`tone_lut`).

Hence, below saturation, ``Var[DN] = g**2 * (mu + read_noise_e**2 + row_noise_e**2)
+ 1/12`` (quantisation), the photon-transfer law the tests check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numba
import numpy as np

from adtrack.errors import InvalidValue
from sim.kernels import VECTOR_KERNEL
from sim.sensor_config import Exposure, SensorConfig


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
              lut: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`expose` and, with a :func:`tone_lut` table, the (H, W, 3) uint8 frame, in one pass.

    Without a table the frame is an empty (0, 0, 3) array.
    """
    if rate.shape != pattern.prnu_gain.shape:
        raise InvalidValue(f"rate shape {rate.shape} does not match the sensor "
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
    return raw, image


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


def expose_frame(rate: np.ndarray, exposure: Exposure, config: SensorConfig,
                 pattern: FixedPattern, noise: NoiseSource,
                 lut: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`expose` and the display frame through ``lut``, in the same compiled pass.

    Parameters are those of :func:`expose`, plus ``lut``, the (3, 2**adc_bits) uint8
    table of :func:`tone_lut`. Returns the raw (3, H, W) uint16 codes and the (H, W, 3)
    uint8 RGB frame; the raw codes (and the noise drawn) are those :func:`expose` gives.
    """
    return _read_out(rate, exposure, config, pattern, noise, lut)


def tone_lut(config: SensorConfig) -> np.ndarray:
    """Look-up table (3, 2**adc_bits) uint8 from raw DN to display value per channel."""
    dn = np.arange(config.adc_max_dn + 1, dtype=np.float64)
    span = config.adc_max_dn - config.black_level_dn
    lin = (dn[None, :] - config.black_level_dn) / span * np.asarray(config.white_balance)[:, None]
    encoded = np.clip(lin, 0.0, 1.0) ** (1.0 / config.gamma)
    return np.round(encoded * 255.0).astype(np.uint8)
