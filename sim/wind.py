"""Wind: a constant mean plus seeded gusts from a first-order (Dryden-like) process.

The gust on each world axis is a stationary Gauss-Markov process, the first-order
shaping filter of the Dryden model with its correlation time taken at a reference
airspeed (MIL-F-8785C uses ``tau = L / V``; here ``V`` is fixed so that the wind
depends only on the seed and the time, not on how the drone flies):

    g[k+1] = a * g[k] + sigma * sqrt(1 - a**2) * n[k],   a = exp(-dt / tau),
    tau = length_scale_m / reference_speed_mps,          n[k] ~ N(0, 1)

so ``g`` has standard deviation ``sigma`` and autocorrelation ``exp(-|lag| / tau)``.
The wind is uniform in space. Axes are the world frame (x east, y north, z up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from adtrack.fields import check_argument, check_fields, spec


@dataclass(frozen=True)
class WindConfig:
    """Wind parameters (world frame: x east, y north, z up)."""

    mean_mps: tuple[float, float, float] = spec((0.0, 0.0, 0.0), "Constant wind velocity (the "
                                                "velocity of the air; east, north, up).",
                                                unit="m/s")
    gust_sigma_mps: tuple[float, float, float] = spec(
        (0.0, 0.0, 0.0), "Standard deviation of the gust on each axis (0 disables that axis).",
        unit="m/s", low=0.0)
    length_scale_m: float = spec(60.0, "Turbulence length scale L (Dryden low altitude: "
                                 "~50-300 m).", unit="m", low=0.0, low_open=True)
    reference_speed_mps: float = spec(10.0, "Airspeed V that sets the correlation time L / V.",
                                      unit="m/s", low=0.0, low_open=True)

    def __post_init__(self) -> None:
        check_fields(self)

    @property
    def correlation_time_s(self) -> float:
        """Gust correlation time ``L / V`` in seconds."""
        return self.length_scale_m / self.reference_speed_mps


class WindModel:
    """Seeded wind velocity, advanced once per physics step.

    Parameters
    ----------
    config : WindConfig
        Mean and gust parameters.
    dt : float
        Physics time step, seconds, > 0.
    rng : numpy.random.Generator
        Source of the gust noise; :meth:`reset` replaces it.
    """

    def __init__(self, config: WindConfig, dt: float, rng: np.random.Generator) -> None:
        self.config = config
        self.dt = check_argument(dt, "WindModel.dt", unit="s", low=0.0, low_open=True)
        self._mean = np.asarray(config.mean_mps, dtype=float)
        self._sigma = np.asarray(config.gust_sigma_mps, dtype=float)
        self._a = math.exp(-self.dt / config.correlation_time_s)
        self._drive = self._sigma * math.sqrt(1.0 - self._a**2)
        self.reset(rng)

    def reset(self, rng: np.random.Generator) -> None:
        """Restart the gust process from its stationary distribution using ``rng``."""
        self._rng = rng
        self._gust = self._sigma * rng.standard_normal(3)

    @property
    def velocity(self) -> np.ndarray:
        """Current wind velocity (air velocity), (3,) float64, m/s, world frame."""
        return self._mean + self._gust

    def step(self) -> np.ndarray:
        """Advance the gusts by one ``dt`` and return the new wind velocity (3,) m/s."""
        self._gust = self._a * self._gust + self._drive * self._rng.standard_normal(3)
        return self.velocity

    def steps(self, count: int) -> np.ndarray:
        """Advance ``count`` steps at once; the wind of each, (count, 3) m/s.

        The same values, bit for bit, as ``count`` calls of :meth:`step` (one draw of
        ``(count, 3)`` normals is the stream of ``count`` draws of 3; the recursion is
        the same float arithmetic), at a fraction of the cost.
        """
        out = np.empty((count, 3))
        gust = self._gust.copy()
        _gusts(self._rng, count, self._a, self._drive, self._mean, gust, out)
        self._gust = gust
        return out


@numba.njit(cache=True, nogil=True)
def _gusts(rng: np.random.Generator, count: int, a: float, drive: np.ndarray,
           mean: np.ndarray, gust: np.ndarray, out: np.ndarray) -> None:
    """:meth:`WindModel.steps`, compiled: ``gust`` advanced in place, the winds into ``out``.

    One draw of ``(count, 3)`` normals (numba's Generator is NumPy's: the same stream),
    then per step and axis ``g = a g + drive n`` and ``wind = mean + g``.
    """
    noise = rng.standard_normal((count, 3))
    for k in range(count):
        for i in range(3):
            gust[i] = a * gust[i] + drive[i] * noise[k, i]
            out[k, i] = mean[i] + gust[i]
