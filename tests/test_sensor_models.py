"""The two night-sensor models agree on the photon-transfer physics they share.

``adtrack.eval.darken`` (day frames -> night frames, ``--darken``) and ``sim.readout`` (the
simulated camera) stay two implementations (docs/night_camera.md, "Two sensor models").
Given the same full well, read noise, analog gain and bit depth, with the sim's extra
terms (dark current, fixed pattern, row noise, black level) switched off, each model's own
code must give, below saturation, the photon-transfer law

    E[DN] = G mu,    Var[DN] = G^2 (mu + read_e^2) + 1/12,    G = gain (2^bits - 1) / full_well

(``mu`` the mean charge in electrons, ``G`` DN per electron, 1/12 DN^2 the rounding), and
both must saturate at the same code. Tolerances are five standard errors of the sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from adtrack.eval.darken import LowLightParams, sensor_response
from sim.readout import FixedPattern, NoiseSource, expose
from sim.sensor_config import Exposure, SensorConfig

SHAPE = (100, 200)  # per colour plane: 3 x 20 000 samples per model
EXPOSURE_S = 1.0 / 30.0


@dataclass(frozen=True)
class Shared:
    """The parameters both models have."""

    full_well_e: float
    read_noise_e: float
    gain: float
    adc_bits: int

    @property
    def dn_per_electron(self) -> float:
        return self.gain * ((1 << self.adc_bits) - 1) / self.full_well_e


#: darken's presets' sensor (4000 e-, 4 e-, 10 bits) at the night preset's gain, and a
#: sim-like sensor (11 000 e-, 1.5 e-, 12 bits) at gain 4.
SENSORS = (Shared(4000.0, 4.0, 2.0, 10), Shared(11000.0, 1.5, 4.0, 12))


def darken_codes(shared: Shared, mu_e: float, seed: int) -> np.ndarray:
    """ADC codes from darken's model for a white day patch exposed to a mean charge ``mu_e``."""
    params = LowLightParams(exposure=mu_e / shared.full_well_e, gain=shared.gain,
                            full_well=shared.full_well_e, read_noise=shared.read_noise_e,
                            adc_bits=shared.adc_bits)
    out = sensor_response(np.ones((*SHAPE, 3)), params, np.random.default_rng(seed))
    return np.rint(out * ((1 << shared.adc_bits) - 1))


def sim_codes(shared: Shared, mu_e: float, seed: int, exact_below_e: float = 8.0) -> np.ndarray:
    """ADC codes from the sim's read-out for a flat patch whose mean charge is ``mu_e``."""
    config = SensorConfig(full_well_e=shared.full_well_e, read_noise_e=shared.read_noise_e,
                          row_noise_e=0.0, dark_current_e_per_s=0.0, dsnu=0.0, prnu=0.0,
                          adc_bits=shared.adc_bits, black_level_dn=0.0, gain=shared.gain,
                          auto_exposure=False, poisson_exact_below_e=exact_below_e)
    rate = np.full((3, *SHAPE), mu_e / EXPOSURE_S, np.float32)
    pattern = FixedPattern.generate(SHAPE, config, seed)
    raw = expose(rate, Exposure(EXPOSURE_S, shared.gain), config, pattern,
                 NoiseSource(seed, config.noise_bank_size))
    return raw.astype(np.float64)


@pytest.mark.parametrize("shared", SENSORS, ids=("darken-sensor", "sim-sensor"))
@pytest.mark.parametrize(("mu_e", "exact_below_e"), [(60.0, 64.0), (400.0, 8.0)],
                         ids=("sim-exact-poisson", "sim-normal-approximation"))
def test_both_models_follow_the_same_photon_transfer_law(shared: Shared, mu_e: float,
                                                          exact_below_e: float):
    g = shared.dn_per_electron
    mean = g * mu_e
    var = g * g * (mu_e + shared.read_noise_e**2) + 1.0 / 12.0
    assert mean + 6.0 * math.sqrt(var) < (1 << shared.adc_bits) - 1  # below saturation
    assert mean - 6.0 * math.sqrt(var) > 0.0  # the clip at code 0 does not bite
    samples = {"darken": darken_codes(shared, mu_e, seed=11),
               "sim": sim_codes(shared, mu_e, seed=11, exact_below_e=exact_below_e)}
    for name, codes in samples.items():
        n = codes.size
        assert abs(codes.mean() - mean) < 5.0 * math.sqrt(var / n), name
        assert abs(codes.var() - var) < 5.0 * var * math.sqrt(2.0 / n), name
    d, s = samples["darken"], samples["sim"]
    assert abs(d.mean() - s.mean()) < 5.0 * math.sqrt(2.0 * var / d.size)
    assert abs(d.var() - s.var()) < 5.0 * var * math.sqrt(4.0 / d.size)


@pytest.mark.parametrize("shared", SENSORS, ids=("darken-sensor", "sim-sensor"))
def test_both_models_saturate_at_the_top_code(shared: Shared):
    # 1.2 times the charge that the gain maps onto the top code: every sample clips there
    mu_e = 1.2 * ((1 << shared.adc_bits) - 1) / shared.dn_per_electron
    top = (1 << shared.adc_bits) - 1
    assert np.all(darken_codes(shared, mu_e, seed=3) == top)
    assert np.all(sim_codes(shared, mu_e, seed=3) == top)
