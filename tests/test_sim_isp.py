"""The camera ISP (sim.isp) step by step, and the auto-exposure bounds (sim.sensor)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sim.camera import CameraPose, Intrinsics, look_rotation
from sim.isp import ISP_PRESETS, Isp, IspConfig, isp_preset, noise_reduction, tone_curve_lut
from sim.lights import PointLight
from sim.nightcam import NightCamera, NightCameraConfig
from sim.render import surface_geometry
from sim.sensor import Exposure, Sensor, SensorConfig, auto_exposure, longest_exposure_s


def flat_noisy(sigma: float, level: float = 128.0, shape=(240, 320), seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    grey = level + sigma * rng.standard_normal(shape)
    return np.repeat(np.clip(np.round(grey), 0, 255).astype(np.uint8)[..., None], 3, axis=2)


def interior_std(image: np.ndarray) -> float:
    return float(image[10:-10, 10:-10, 0].astype(np.float64).std())


@pytest.mark.parametrize("kind, sigma_px", [("gaussian", 1.0), ("gaussian", 2.0),
                                            ("bilateral", 1.5)])
def test_denoise_divides_flat_noise_by_its_weights_factor(kind: str, sigma_px: float) -> None:
    noisy = flat_noisy(8.0)
    # A range sigma far above the noise: the bilateral filter is its spatial Gaussian.
    isp = Isp(IspConfig(denoise=kind, denoise_sigma_px=sigma_px, denoise_sigma_levels=255.0))
    out, _ = isp.process(noisy)
    expected = interior_std(noisy) / noise_reduction(sigma_px, kind)
    # 8-bit rounding of the output adds 1/12 level^2 of variance.
    assert math.sqrt(interior_std(out) ** 2 - 1.0 / 12.0) == pytest.approx(expected, rel=0.05)
    assert noise_reduction(sigma_px, kind) > 2.0


def test_bilateral_keeps_an_edge_much_stronger_than_its_range_sigma() -> None:
    step = np.zeros((64, 64, 3), np.uint8)
    step[:, 32:] = 200
    out, _ = Isp(IspConfig(denoise="bilateral", denoise_sigma_px=2.0,
                           denoise_sigma_levels=10.0)).process(step)
    np.testing.assert_array_equal(out, step)
    blurred, _ = Isp(IspConfig(denoise="gaussian", denoise_sigma_px=2.0)).process(step)
    assert 0 < blurred[0, 31, 0] < 200


def test_temporal_filter_reaches_the_recursive_variance_ratio_on_static_noise() -> None:
    a = 0.6
    isp = Isp(IspConfig(temporal_strength=a, temporal_threshold_levels=255.0))
    rng = np.random.default_rng(1)
    sigma = 10.0
    outs = []
    for _ in range(40):
        grey = np.clip(np.round(100.0 + sigma * rng.standard_normal((120, 160))), 0, 255)
        out, meta = isp.process(np.repeat(grey.astype(np.uint8)[..., None], 3, axis=2))
        outs.append(out[..., 0].astype(np.float64))
    assert meta["isp"]["temporal_static_fraction"] == 1.0
    # Steady state: Var[y] / Var[x] = (1 - a) / (1 + a) (plus output rounding).
    std = np.std(outs[-1])
    assert std == pytest.approx(sigma * math.sqrt((1 - a) / (1 + a)), rel=0.06)


def test_temporal_filter_passes_moving_pixels_and_restarts_on_reset() -> None:
    isp = Isp(IspConfig(temporal_strength=0.8, temporal_threshold_levels=12.0))
    dark = np.full((20, 20, 3), 10, np.uint8)
    bright = np.full((20, 20, 3), 200, np.uint8)
    isp.process(dark)
    out, meta = isp.process(bright)  # a change of 190 levels: motion, no ghost
    np.testing.assert_array_equal(out, bright)
    assert meta["isp"]["temporal_static_fraction"] == 0.0
    near = np.full((20, 20, 3), 210, np.uint8)
    out, _ = isp.process(near)  # 10 levels: static, 0.8 * 200 + 0.2 * 210 = 202
    assert int(out[0, 0, 0]) == 202
    isp.reset()
    out, _ = isp.process(dark)
    np.testing.assert_array_equal(out, dark)


def test_tone_curve_is_monotone_with_its_fixed_points() -> None:
    for black, gamma in ((0.0, 1.0), (0.05, 1.3), (0.1, 0.7), (0.3, 2.5)):
        lut = tone_curve_lut(black, gamma).astype(int)
        assert np.all(np.diff(lut) >= 0)
        assert lut[255] == 255
        assert np.all(lut[: math.floor(black * 255) + 1] == 0)
    np.testing.assert_array_equal(tone_curve_lut(0.0, 1.0), np.arange(256))
    # Hand-computed: x = 153 / 255 = 0.6, b = 0.1, g = 2: (0.5 / 0.9)^2 = 0.3086 -> 78.7 -> 79.
    assert tone_curve_lut(0.1, 2.0)[153] == 79


def test_sharpening_leaves_flat_regions_and_overshoots_edges_by_its_amount() -> None:
    flat = np.full((32, 32, 3), 90, np.uint8)
    out, _ = Isp(IspConfig(sharpen_amount=1.0)).process(flat)
    np.testing.assert_array_equal(out, flat)
    step = np.full((32, 64, 3), 60, np.uint8)
    step[:, 32:] = 120
    weak, _ = Isp(IspConfig(sharpen_amount=0.5, sharpen_sigma_px=1.0)).process(step)
    strong, _ = Isp(IspConfig(sharpen_amount=1.0, sharpen_sigma_px=1.0)).process(step)
    over_weak, over_strong = int(weak[16, 32, 0]) - 120, int(strong[16, 32, 0]) - 120
    assert over_weak > 0 and over_strong == pytest.approx(2 * over_weak, abs=1)
    assert int(strong[16, 31, 0]) < 60  # undershoot on the dark side


def test_jpeg_error_grows_as_the_quality_falls() -> None:
    rng = np.random.default_rng(2)
    # Grey (equal channels): the 4:2:0 chroma subsampling loses nothing, only quantisation.
    base = np.linspace(0, 255, 160)[None, :] * np.ones((120, 1))
    grey = np.clip(base + 12 * rng.standard_normal((120, 160)), 0, 255).astype(np.uint8)
    image = np.repeat(grey[..., None], 3, axis=2)
    errors = {}
    for q in (100, 80, 30):
        out, meta = Isp(IspConfig(jpeg_quality=q)).process(image)
        assert meta["isp"]["jpeg_quality"] == q
        errors[q] = float(np.sqrt(np.mean((out.astype(float) - image) ** 2)))
    assert errors[100] < 0.5 * errors[80] < 0.5 * errors[30]
    assert errors[100] < 2.0


def test_identity_isp_returns_the_frame_itself_and_presets_validate() -> None:
    image = flat_noisy(3.0, shape=(8, 8))
    out, meta = Isp(IspConfig()).process(image)
    assert out is image and meta["isp"]["denoise"] == "none"
    for name in ISP_PRESETS:
        assert isp_preset(name) == ISP_PRESETS[name]
    with pytest.raises(ValueError, match="unknown ISP preset 'noon'"):
        isp_preset("noon")
    with pytest.raises(ValueError, match=r"unknown IspConfig field\(s\) \['sharpness'\]"):
        isp_preset("dusk", sharpness=1.0)
    with pytest.raises(ValueError, match=r"IspConfig\.jpeg_quality .* got 0"):
        IspConfig(jpeg_quality=0)
    with pytest.raises(ValueError, match=r"IspConfig\.denoise must be one of"):
        IspConfig(denoise="nlmeans")
    with pytest.raises(ValueError,
                       match=r"^IspConfig\.tone_black must be a number in \[0, 0\.5\), got 0\.5$"):
        IspConfig(tone_black=0.5)


def test_isp_is_deterministic() -> None:
    frames = [flat_noisy(6.0, seed=s) for s in range(3)]
    config = ISP_PRESETS["urban_night"]
    runs = []
    for _ in range(2):
        isp = Isp(config)
        runs.append([isp.process(f)[0] for f in frames])
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)


# ----------------------------------------------------------------- auto-exposure bounds


@pytest.mark.parametrize("period", [1 / 25, 1 / 60, 1 / 120])
def test_auto_exposure_never_exceeds_the_frame_period_or_the_gain_limit(period: float) -> None:
    config = SensorConfig(exposure_max_s=1 / 15, gain_max=16.0, ae_speed=1.0)
    exposure = Exposure(1e-3, 1.0)
    for rate in (1e6, 1e3, 10.0, 1e-3, 0.0, 50.0):
        exposure = auto_exposure(rate, exposure, config, period)
        assert exposure.exposure_s <= min(period, config.exposure_max_s) * (1 + 1e-12)
        assert config.gain_min <= exposure.gain <= config.gain_max
    # A dark scene: time at the frame period, gain at its limit, the frame stays dark.
    dark = auto_exposure(1.0, exposure, config, period)
    assert dark.exposure_s == pytest.approx(period) and dark.gain == config.gain_max
    charge = 1.0 * dark.exposure_s * dark.gain
    assert charge < config.ae_target * config.full_well_e


def test_sensor_bounds_even_a_manual_exposure_by_the_frame_period() -> None:
    config = SensorConfig(exposure_s=1 / 30, exposure_max_s=1 / 30, auto_exposure=False)
    sensor = Sensor(config, (4, 4), seed=0, frame_period_s=1 / 50)
    assert sensor.exposure.exposure_s == pytest.approx(1 / 50)
    assert longest_exposure_s(config, None) == pytest.approx(1 / 30)
    with pytest.raises(ValueError, match=r"^longest_exposure_s\.frame_period_s must be a number "
                                         r"in \(0, inf\), got 0"):
        longest_exposure_s(config, 0.0)


# ----------------------------------------------------------------- in the night camera


def test_night_camera_delivers_the_isp_frame_and_keeps_the_sensor_frame() -> None:
    intr = Intrinsics(80, 60, math.radians(70.0))
    depth = np.full((60, 80), 10.0, np.float32)
    sky = np.zeros((60, 80), bool)
    geo = surface_geometry(depth, intr, sky)
    albedo = np.full((3, 60, 80), 0.3, np.float32)
    pose = CameraPose(look_rotation(0.0, -math.pi / 2), np.array([0.0, 0.0, 10.0]))
    lamps = [PointLight((0.0, 0.0, 5.0), 2000.0)]
    night = NightCameraConfig.preset("urban_night")
    plain = replace(night, isp=IspConfig())
    shot = NightCamera(night, intr, seed=2).capture(albedo, geo, depth, pose, lamps)
    raw = NightCamera(plain, intr, seed=2).capture(albedo, geo, depth, pose, lamps)
    # Same sensor, seed and scene: the same physics, then the ISP or not.
    np.testing.assert_array_equal(shot.sensor_image, raw.sensor_image)
    assert raw.image is raw.sensor_image
    expected, _ = Isp(night.isp).process(raw.sensor_image)
    np.testing.assert_array_equal(shot.image, expected)
    assert not np.array_equal(shot.image, shot.sensor_image)
    assert shot.metadata["isp"]["jpeg_quality"] == night.isp.jpeg_quality
    assert raw.metadata["isp"]["denoise"] == "none"
