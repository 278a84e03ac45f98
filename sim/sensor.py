"""Image-sensor model: electrons -> noisy digital numbers -> tone-mapped 8-bit RGB.

The input is the mean photo-electron *rate* per pixel and colour channel in e-/s
(see :func:`sim.illumination.electron_rate`), which already contains optics,
vignetting and quantum efficiency. :class:`Sensor` is one seeded sensor: its fixed
pattern, its temporal noise and its auto-exposure state. The parts live in
:mod:`sim.sensor_config` (:class:`SensorConfig`, the presets, auto-exposure) and
:mod:`sim.readout` (fixed pattern, noise, the compiled read-out and the tone curve,
with the chain of units); their public names stay importable from here. The ISP after
the read-out is :mod:`sim.isp`.
"""

from __future__ import annotations

import numpy as np

from sim.readout import (
    POISSON_GRID_E,
    POISSON_GUIDE_CELLS,
    FixedPattern,
    NoiseSource,
    counter_uniforms,
    expose,
    expose_frame,
    poisson_small,
    tone_lut,
)
from sim.sensor_config import (
    LUMA,
    SENSOR_PRESETS,
    Exposure,
    SensorConfig,
    auto_exposure,
    longest_exposure_s,
    meter,
    sensor_preset,
)

#: The sensor's own name and those it re-exports from the modules it was split into
#: (:mod:`sim.sensor_config`, :mod:`sim.readout`), which stay importable from here.
__all__ = [
    "LUMA", "POISSON_GRID_E", "POISSON_GUIDE_CELLS", "SENSOR_PRESETS", "Exposure",
    "FixedPattern", "NoiseSource", "Sensor", "SensorConfig", "auto_exposure",
    "counter_uniforms", "expose", "expose_frame", "longest_exposure_s", "meter", "poisson_small",
    "sensor_preset", "tone_lut",
]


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
        return expose_frame(rate, self.exposure, self.config, self.pattern, self.noise, self._lut)
