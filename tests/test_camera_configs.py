"""The camera-side configs keep the limits they had before adtrack.fields (issue 15).

Each case is a value at (or just past) a bound the hand-written checks enforced, with
whether it was accepted (checked against the previous code); wrong kinds are type
errors, values out of range value errors. One change on purpose: LightingConfig's
glare_sigma_px <= 50 and glare_sigma_deg <= 10 were the scenario files' bounds only.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from adtrack.errors import InputError
from adtrack.fields import InvalidField, InvalidFieldType
from sim.camera import CameraConfig, GimbalConfig, Intrinsics
from sim.illumination import Environment, LightingConfig
from sim.isp import IspConfig
from sim.lights import AmbientLight, DirectionalLight, PointLight, SpotLight
from sim.sensor_config import SensorConfig
from sim.session import SessionConfig

ACCEPTED = [
    (SensorConfig, {"pixel_pitch_m": 1e-3}),
    (SensorConfig, {"prnu": 0.4999}),
    (SensorConfig, {"adc_bits": 8, "black_level_dn": 254.0}),
    (SensorConfig, {"gain_min": 2.0, "gain": 2.0, "gain_max": 2.0}),
    (SensorConfig, {"exposure_min_s": 0.01, "exposure_max_s": 0.01}),
    (SensorConfig, {"noise_bank_size": 0, "motion_blur_max_samples": 2}),
    (IspConfig, {"denoise_sigma_levels": 1e-3, "temporal_strength": 0.95}),
    (IspConfig, {"jpeg_quality": 100}),
    (LightingConfig, {"cull_lux": 0.0, "glare_sigma_px": 50.0, "glare_sigma_deg": 10.0}),
    (Intrinsics, {"width": 2, "height": 2, "hfov_rad": 3.14}),
    (CameraConfig, {"near_m": 1e-6, "far_m": 2e-6, "renderer": "egl"}),
    (GimbalConfig, {"initial_pitch_rad": 3.0, "pitch_limits_rad": (-0.1, 0.1)}),
    (SessionConfig, {"camera_hz": 1e-3}),
    (PointLight, {"position": (0.0, 0.0, -5.0), "intensity_cd": 0.0}),
    (SpotLight, {"position": (0.0, 0.0, 1.0), "direction": (0.0, 0.0, -1.0),
                 "intensity_cd": 1.0, "inner_angle_rad": 0.0, "outer_angle_rad": 3.14}),
    (SpotLight, {"position": (0.0, 0.0, 1.0), "direction": (0.0, 0.0, -1.0),
                 "intensity_cd": 1.0, "inner_angle_rad": 0.4, "outer_angle_rad": 0.4}),
    (AmbientLight, {"illuminance_lux": 0.0, "colour": (0.0, 1.0, 0.0)}),
]

REJECTED = [
    (SensorConfig, {"pixel_pitch_m": 0.0}, "pixel_pitch_m"),
    (SensorConfig, {"prnu": 0.5}, "prnu"),
    (SensorConfig, {"adc_bits": 17}, "adc_bits"),
    (SensorConfig, {"adc_bits": 8, "black_level_dn": 255.0}, "black_level_dn"),
    (SensorConfig, {"gain_min": 2.0, "gain": 1.5}, "gain"),
    (SensorConfig, {"gain_min": 2.0, "gain": 2.0, "gain_max": 1.5}, "gain_max"),
    (SensorConfig, {"exposure_min_s": 0.02, "exposure_max_s": 0.01}, "exposure_max_s"),
    (SensorConfig, {"ae_target": 1.0}, "ae_target"),
    (SensorConfig, {"white_balance": (1.0, 0.0, 1.0)}, "white_balance[1]"),
    (SensorConfig, {"poisson_exact_below_e": 1e4 + 1}, "poisson_exact_below_e"),
    (SensorConfig, {"motion_blur_max_samples": 1}, "motion_blur_max_samples"),
    (IspConfig, {"denoise_sigma_levels": 1e-4}, "denoise_sigma_levels"),
    (IspConfig, {"tone_black": 0.5}, "tone_black"),
    (IspConfig, {"jpeg_quality": 101}, "jpeg_quality"),
    (LightingConfig, {"cull_fraction": 1.0}, "cull_fraction"),
    (LightingConfig, {"min_distance_m": 0.0}, "min_distance_m"),
    (LightingConfig, {"glare_sigma_px": 0.0}, "glare_sigma_px"),
    (LightingConfig, {"glare_sigma_px": 50.5}, "glare_sigma_px"),
    (LightingConfig, {"glare_sigma_deg": 10.5}, "glare_sigma_deg"),
    (Intrinsics, {"width": 1, "height": 2, "hfov_rad": 1.0}, "width"),
    (Intrinsics, {"width": 2, "height": 2, "hfov_rad": math.pi}, "hfov_rad"),
    (CameraConfig, {"near_m": 1.0, "far_m": 1.0}, "far_m"),
    (CameraConfig, {"renderer": "opengl"}, "renderer"),
    (GimbalConfig, {"yaw_limits_rad": (0.2, 0.2)}, "yaw_limits_rad"),
    (GimbalConfig, {"mount_offset_m": (0.0, 0.0, math.inf)}, "mount_offset_m[2]"),
    (SessionConfig, {"camera_hz": 0.0}, "camera_hz"),
    (PointLight, {"position": (0.0, 0.0, 1.0), "intensity_cd": -1e-9}, "intensity_cd"),
    (PointLight, {"position": (0.0, math.nan, 1.0), "intensity_cd": 1.0}, "position[1]"),
    (PointLight, {"position": (0.0, 0.0, 1.0), "intensity_cd": 1.0,
                  "colour": (0.0, 0.0, 0.0)}, "colour"),
    (PointLight, {"position": (0.0, 0.0, 1.0), "intensity_cd": 1.0,
                  "colour": (1.0, -0.1, 1.0)}, "colour[1]"),
    (SpotLight, {"position": (0.0, 0.0, 1.0), "direction": (0.0, 0.0, 0.0),
                 "intensity_cd": 1.0, "inner_angle_rad": 0.1, "outer_angle_rad": 0.2},
     "direction"),
    (SpotLight, {"position": (0.0, 0.0, 1.0), "direction": (0.0, 0.0, -1.0),
                 "intensity_cd": 1.0, "inner_angle_rad": 0.1, "outer_angle_rad": math.pi},
     "outer_angle_rad"),
    (SpotLight, {"position": (0.0, 0.0, 1.0), "direction": (0.0, 0.0, -1.0),
                 "intensity_cd": 1.0, "inner_angle_rad": 0.0, "outer_angle_rad": 0.0},
     "outer_angle_rad"),
    (SpotLight, {"position": (0.0, 0.0, 1.0), "direction": (0.0, 0.0, -1.0),
                 "intensity_cd": 1.0, "inner_angle_rad": 0.5, "outer_angle_rad": 0.4},
     "inner_angle_rad"),
    (DirectionalLight, {"direction": (0.0, 0.0, 0.0), "illuminance_lux": 1.0}, "direction"),
    (AmbientLight, {"illuminance_lux": math.inf}, "illuminance_lux"),
]


@pytest.mark.parametrize(("config", "kwargs"), ACCEPTED)
def test_values_at_the_bounds_are_accepted(config: type, kwargs: dict) -> None:
    built = config(**kwargs)
    for name, value in kwargs.items():
        assert getattr(built, name) == value


@pytest.mark.parametrize(("config", "kwargs", "where"), REJECTED)
def test_values_past_the_bounds_are_rejected_by_name(config: type, kwargs: dict,
                                                     where: str) -> None:
    with pytest.raises(InvalidField) as caught:
        config(**kwargs)
    assert caught.value.where == f"{config.__name__}.{where}"
    assert isinstance(caught.value, ValueError) and isinstance(caught.value, InputError)


@pytest.mark.parametrize(("config", "kwargs", "where"), [
    (SensorConfig, {"qe": "0.6"}, "qe"),
    (SensorConfig, {"adc_bits": 12.0}, "adc_bits"),
    (SensorConfig, {"auto_exposure": 1}, "auto_exposure"),
    (IspConfig, {"jpeg_quality": True}, "jpeg_quality"),
    (CameraConfig, {"gimbal": {"stabilised": False}}, "gimbal"),
    (SessionConfig, {"night": None}, "night"),
    (Environment, {"ambient": 0.05, "sky_luminance_cd_m2": 1.0}, "ambient"),
    (Environment, {"ambient": AmbientLight(0.05), "sky_luminance_cd_m2": 1.0,
                   "celestial": (AmbientLight(1.0),)}, "celestial[0]"),
])
def test_wrong_kinds_are_type_errors(config: type, kwargs: dict, where: str) -> None:
    with pytest.raises(InvalidFieldType) as caught:
        config(**kwargs)
    assert caught.value.where == f"{config.__name__}.{where}"
    assert isinstance(caught.value, TypeError)


def test_values_are_normalised_and_the_sky_colour_sums_to_one() -> None:
    sensor = SensorConfig(gain_max=48, white_balance=[1, 2, 1])
    assert type(sensor.gain_max) is float and sensor.white_balance == (1.0, 2.0, 1.0)
    sky = Environment(AmbientLight(0.05), 1, sky_colour=(2.0, 1.0, 1.0))
    assert sky.sky_colour == pytest.approx((0.5, 0.25, 0.25))
    assert type(sky.sky_luminance_cd_m2) is float


def test_lights_store_unit_directions_weights_summing_to_one_and_python_floats() -> None:
    spot = SpotLight(np.array([1.0, 2.0, 3.0]), (0.0, 3.0, -4.0), 900, 0.1, 0.3,
                     (2.0, 1.0, 1.0))
    assert spot.direction == pytest.approx((0.0, 0.6, -0.8))
    assert spot.colour == pytest.approx((0.5, 0.25, 0.25))
    assert spot.position == (1.0, 2.0, 3.0)
    assert all(type(v) is float for v in (*spot.position, *spot.direction, spot.intensity_cd))
    assert spot.moved(np.array([0.0, 0.0, 9.0])).position == (0.0, 0.0, 9.0)
