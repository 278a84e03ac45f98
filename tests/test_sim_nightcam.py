"""Physics of the night camera: photometry, lighting laws, sensor noise statistics.

These tests use synthetic geometry (a camera above a flat ground) and need no PyBullet.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from sim.camera import CameraPose, Intrinsics, look_rotation
from sim.lights import AmbientLight, DirectionalLight, PointLight, SpotLight
from sim.nightcam import (
    Environment,
    LightingConfig,
    NightCamera,
    NightCameraConfig,
    electron_rate,
    environment_preset,
    exposure_flow,
    illuminance,
    motion_blur,
    splat_emitters,
)
from sim.render import surface_geometry
from sim.sensor import (
    Exposure,
    FixedPattern,
    NoiseSource,
    Sensor,
    SensorConfig,
    auto_exposure,
    counter_uniforms,
    expose,
    meter,
    poisson_small,
    sensor_preset,
    tone_lut,
)

DARK = Environment(ambient=AmbientLight(0.0), sky_luminance_cd_m2=0.0)
EXACT = LightingConfig(cull_lux=0.0, cull_fraction=0.0)
INTR = Intrinsics(160, 120, math.radians(70.0))


def ground_scene(pose: CameraPose, intrinsics: Intrinsics = INTR):
    """Depth (H, W), sky mask and world points (H, W, 3) of the plane z = 0 seen from ``pose``."""
    gx, gy = intrinsics.rays
    rays_cam = np.stack([gx, gy, np.ones_like(gx)], axis=-1).astype(np.float64)
    rays_world = rays_cam @ pose.rotation.T
    with np.errstate(divide="ignore"):
        t = -pose.position[2] / rays_world[..., 2]
    sky = ~(t > 0) | (t > 1e4)
    depth = np.where(sky, 1e4, t).astype(np.float32)
    points = pose.position + rays_world * np.where(sky, 0.0, t)[..., None]
    return depth, sky, points


def nadir_pose(height: float) -> CameraPose:
    return CameraPose(look_rotation(0.0, -math.pi / 2), np.array([0.0, 0.0, height]))


def oblique_pose() -> CameraPose:
    return CameraPose(look_rotation(0.4, math.radians(-40.0)), np.array([-3.0, -2.0, 12.0]))


def test_normals_of_a_tilted_ground_match_the_plane():
    pose = oblique_pose()
    depth, sky, _ = ground_scene(pose)
    geo = surface_geometry(depth, INTR, sky)
    up_cam = pose.rotation.T @ np.array([0.0, 0.0, 1.0])
    normals = geo.normal[:, ~sky].T
    assert np.max(np.abs(normals - up_cam)) < 1e-3


def test_point_light_follows_the_inverse_square_cosine_law():
    pose = oblique_pose()
    depth, sky, points = ground_scene(pose)
    geo = surface_geometry(depth, INTR, sky)
    lamp = PointLight((2.0, 3.0, 6.0), 1500.0)
    lux = illuminance(geo, pose, INTR, [lamp], DARK, EXACT)
    d = np.asarray(lamp.position) - points
    r = np.linalg.norm(d, axis=-1)
    expected = lamp.intensity_cd * d[..., 2] / r**3  # cos(theta) = h / r on the ground
    valid = ~sky
    np.testing.assert_allclose(lux[1][valid], expected[valid], rtol=2e-3)
    # White light: every channel gets the same illuminance.
    np.testing.assert_allclose(lux[0], lux[2], rtol=1e-6)


def test_lamp_pool_falls_off_with_distance_squared():
    pose = nadir_pose(30.0)
    depth, sky, points = ground_scene(pose)
    geo = surface_geometry(depth, INTR, sky)
    centre = (INTR.height // 2, INTR.width // 2)
    foot = points[centre]
    values = []
    for height in (2.0, 4.0, 8.0):
        lamp = PointLight((foot[0], foot[1], height), 1000.0)
        lux = illuminance(geo, pose, INTR, [lamp], DARK, EXACT)
        values.append(lux[1][centre])
    # Doubling the distance quarters the illuminance under the lamp.
    assert values[0] / values[1] == pytest.approx(4.0, rel=1e-3)
    assert values[1] / values[2] == pytest.approx(4.0, rel=1e-3)
    assert values[0] == pytest.approx(1000.0 / 4.0, rel=1e-3)


def test_spot_light_cone_limits():
    pose = nadir_pose(30.0)
    depth, sky, points = ground_scene(pose)
    geo = surface_geometry(depth, INTR, sky)
    inner, outer = math.radians(20.0), math.radians(30.0)
    spot = SpotLight((0.0, 0.0, 5.0), (0.0, 0.0, -1.0), 2000.0, inner, outer)
    lux = illuminance(geo, pose, INTR, [spot], DARK, EXACT)[1]
    d = np.asarray(spot.position) - points
    r = np.linalg.norm(d, axis=-1)
    off_axis = np.arccos(d[..., 2] / r)
    point_law = spot.intensity_cd * d[..., 2] / r**3
    inside = off_axis < inner - 1e-3
    outside = off_axis > outer + 1e-3
    assert inside.sum() > 50 and outside.sum() > 50
    np.testing.assert_allclose(lux[inside], point_law[inside], rtol=2e-3)
    assert np.all(lux[outside] == 0.0)
    between = ~inside & ~outside
    assert np.all(lux[between] <= point_law[between] * (1 + 1e-3))


def test_tile_culling_only_drops_light_below_threshold():
    pose = oblique_pose()
    depth, sky, _ = ground_scene(pose)
    geo = surface_geometry(depth, INTR, sky)
    lamps = [SpotLight((x, y, 6.0), (0.1, 0.0, -1.0), 3000.0, 0.6, 1.0)
             for x in range(-40, 41, 20) for y in range(-40, 41, 20)]
    lamps += [PointLight((5.0, 5.0, 1.0), 2.0), PointLight((-8.0, 3.0, 1.0), 8.0)]
    env = Environment(ambient=AmbientLight(0.05), sky_luminance_cd_m2=0.0)
    exact = illuminance(geo, pose, INTR, lamps, env, EXACT).mean(axis=0)
    for cull_lux, fraction in ((0.01, 0.0), (0.0, 0.02), (1e-4, 0.01)):
        config = LightingConfig(cull_lux=cull_lux, cull_fraction=fraction)
        culled = illuminance(geo, pose, INTR, lamps, env, config).mean(axis=0)
        assert np.all(culled <= exact * (1 + 1e-5) + 1e-6)
        bound = len(lamps) * (cull_lux + fraction * exact)
        assert np.all(exact - culled <= bound + 1e-6)
    # Spot cones are culled exactly: with vanishing thresholds the result is identical.
    tiny = illuminance(geo, pose, INTR, lamps, env, LightingConfig(cull_lux=1e-12,
                                                                   cull_fraction=0.0))
    np.testing.assert_allclose(tiny.mean(axis=0), exact, rtol=1e-5, atol=1e-9)


def test_noise_floor_culling_stays_below_the_stated_electron_bound():
    sensor = sensor_preset("urban_night")
    cam = NightCamera(NightCameraConfig(sensor=sensor), INTR, seed=3)
    # Hand computation: 0.05 * sqrt(1.5^2 + 0.3^2) e- = E * k / pi * t_max * max PRNU gain,
    # k = pi T / (4 N^2) p^2 K QE e-/s per cd/m^2.
    k = math.pi * 0.9 / (4 * 1.6**2) * (2.9e-6) ** 2 * 4.09e15 * 0.6
    gain = float(cam.sensor.pattern.prnu_gain.max())
    expected = 0.05 * math.hypot(1.5, 0.3) / (k / math.pi * (1 / 30) * gain)
    assert cam.noise_floor_lux() == pytest.approx(expected, rel=1e-9)
    pose = oblique_pose()
    depth, sky, _ = ground_scene(pose)
    geo = surface_geometry(depth, INTR, sky)
    lamps = [PointLight((5.0, 5.0, 1.0), 0.05), PointLight((-8.0, 3.0, 1.0), 0.2),
             SpotLight((0.0, 0.0, 6.0), (0.0, 0.0, -1.0), 3000.0, 0.6, 1.0)]
    env = Environment(ambient=AmbientLight(0.0), sky_luminance_cd_m2=0.0)
    exact = illuminance(geo, pose, INTR, lamps, env, EXACT).mean(axis=0)
    floor = cam.noise_floor_lux()
    culled = illuminance(geo, pose, INTR, lamps, env, EXACT, cull_floor_lux=floor).mean(axis=0)
    dropped = exact - culled
    assert dropped.max() > 0.0  # the dim lights are culled somewhere
    assert np.all(dropped >= -1e-6 * exact)
    assert np.all(dropped <= len(lamps) * floor + 1e-6)
    with pytest.raises(ValueError, match="cull_floor_lux"):
        illuminance(geo, pose, INTR, lamps, env, EXACT, cull_floor_lux=-1.0)
    with pytest.raises(ValueError, match="cull_noise_fraction"):
        LightingConfig(cull_noise_fraction=1.0)


def test_ambient_hemisphere_and_directional_light():
    pose = CameraPose(look_rotation(0.0, 0.0), np.array([0.0, 0.0, 1.0]))
    # A wall facing the camera at 10 m: its normal is horizontal.
    depth = np.full((INTR.height, INTR.width), 10.0, np.float32)
    sky = np.zeros(depth.shape, bool)
    geo = surface_geometry(depth, INTR, sky)
    env = Environment(ambient=AmbientLight(2.0), sky_luminance_cd_m2=0.0,
                      celestial=(DirectionalLight((1.0, 0.0, 0.0), 100.0),))
    lux = illuminance(geo, pose, INTR, [], env)
    # Wall normal = -x (towards the camera): half the sky, and the sun travelling +x hits it.
    np.testing.assert_allclose(lux, 1.0 + 100.0, rtol=1e-4)
    ground_pose = nadir_pose(10.0)
    depth, sky, _ = ground_scene(ground_pose)
    geo = surface_geometry(depth, INTR, sky)
    lux = illuminance(geo, ground_pose, INTR, [], env)
    np.testing.assert_allclose(lux[:, ~sky], 2.0, rtol=1e-4)  # horizontal: full sky, no sun


def test_coloured_light_keeps_its_total_and_ratio():
    pose = nadir_pose(10.0)
    depth, sky, _ = ground_scene(pose)
    geo = surface_geometry(depth, INTR, sky)
    sodium = PointLight((0.0, 0.0, 5.0), 1000.0, (0.6, 0.3, 0.1))
    lux = illuminance(geo, pose, INTR, [sodium], DARK)
    white = illuminance(geo, pose, INTR, [replace(sodium, colour=(1, 1, 1))], DARK)
    np.testing.assert_allclose(lux.mean(axis=0), white[1], rtol=1e-5)
    np.testing.assert_allclose(lux[0] / lux[2], 6.0, rtol=1e-5)


def test_surface_luminance_to_electrons():
    sensor = SensorConfig(vignetting_exponent=0.0)
    lux = np.full((3, INTR.height, INTR.width), 10.0, np.float32)
    albedo = np.full_like(lux, 0.25)
    sky = np.zeros((INTR.height, INTR.width), bool)
    rate = electron_rate(albedo, lux, sky, DARK, INTR, sensor)
    luminance = 0.25 * 10.0 / math.pi  # Lambertian, cd/m^2
    image_lux = math.pi * luminance * sensor.lens_transmission / (4 * sensor.f_number**2)
    expected = image_lux * sensor.pixel_pitch_m**2 * sensor.photons_per_lumen * sensor.qe
    np.testing.assert_allclose(rate, expected, rtol=1e-5)


def test_vignetting_is_cos4_of_the_off_axis_angle():
    sensor = SensorConfig(vignetting_exponent=4.0)
    ones = np.ones((3, INTR.height, INTR.width), np.float32)
    sky = np.zeros(ones.shape[1:], bool)
    rate = electron_rate(ones, ones, sky, DARK, INTR, sensor)
    flat = electron_rate(ones, ones, sky, DARK, INTR, replace(sensor, vignetting_exponent=0.0))
    corner_angle = math.atan(math.hypot(INTR.width / 2 - 0.5, INTR.height / 2 - 0.5) / INTR.fx)
    assert rate[0, 0, 0] / flat[0, 0, 0] == pytest.approx(math.cos(corner_angle) ** 4, rel=1e-4)


def test_visible_light_source_deposits_the_flux_through_the_aperture():
    pose = nadir_pose(20.0)
    depth = ground_scene(pose)[0]
    sensor = SensorConfig()
    lamp = PointLight((1.0, 0.5, 10.0), 500.0)
    rate = np.zeros((3, INTR.height, INTR.width), np.float32)
    assert splat_emitters(rate, depth, pose, INTR, [lamp], sensor) == 1
    distance = np.linalg.norm(np.asarray(lamp.position) - pose.position)
    focal = INTR.fx * sensor.pixel_pitch_m
    aperture = math.pi * (focal / (2 * sensor.f_number)) ** 2
    flux = lamp.intensity_cd * aperture / distance**2
    expected = flux * sensor.lens_transmission * sensor.photons_per_lumen * sensor.qe
    np.testing.assert_allclose(rate.sum(axis=(1, 2)), expected, rtol=1e-4)
    # Behind the ground (below z = 0) it is hidden.
    hidden = np.zeros_like(rate)
    assert splat_emitters(hidden, depth, pose, INTR, [lamp.moved((1.0, 0.5, -2.0))], sensor) == 0
    assert not hidden.any()


def test_halving_the_light_halves_the_mean_linear_signal():
    pose = oblique_pose()
    depth, sky, _ = ground_scene(pose)
    geo = surface_geometry(depth, INTR, sky)
    albedo = np.full((3, INTR.height, INTR.width), 0.3, np.float32)
    env = Environment(ambient=AmbientLight(0.5), sky_luminance_cd_m2=0.0)
    config = sensor_preset("urban_night", auto_exposure=False, exposure_s=0.02, gain=4.0)
    means = []
    for factor in (1.0, 0.5):
        lamp = PointLight((0.0, 5.0, 6.0), 800.0 * factor)
        scaled = Environment(ambient=AmbientLight(0.5 * factor), sky_luminance_cd_m2=0.0)
        lux = illuminance(geo, pose, INTR, [lamp], scaled if factor < 1 else env)
        rate = electron_rate(albedo, lux, sky, env, INTR, config)
        sensor = Sensor(config, (INTR.height, INTR.width), seed=3)
        dark = Sensor(config, (INTR.height, INTR.width), seed=3)
        signal = sensor.read_out(rate)[0].astype(np.float64)
        offset = dark.read_out(np.zeros_like(rate))[0].astype(np.float64)
        means.append((signal.mean() - offset.mean(), float(rate.mean())))
    assert means[1][1] / means[0][1] == pytest.approx(0.5, rel=1e-6)
    assert means[1][0] / means[0][0] == pytest.approx(0.5, rel=0.01)


@pytest.mark.parametrize("mean", [0.3, 2.5, 2.51, 7.99])
def test_exact_poisson_sampler_matches_the_pmf(mean):
    rng = np.random.default_rng(7)
    n = 200_000
    k = poisson_small(np.full(n, mean, np.float32), rng.random(n, dtype=np.float32),
                      rng.random(n, dtype=np.float32), 8.0)
    top = int(mean + 6 * math.sqrt(mean) + 2)
    observed = np.bincount(np.minimum(k.astype(int), top), minlength=top + 1)
    probs = stats.poisson.pmf(np.arange(top + 1), mean)
    probs[-1] = stats.poisson.sf(top - 1, mean)
    keep = probs * n > 5
    expected = probs[keep] * n
    chi2 = np.sum((observed[keep] - expected) ** 2 / expected)
    assert stats.chi2.sf(chi2, keep.sum() - 1) > 1e-3


def test_poisson_sampler_edge_means():
    rng = np.random.default_rng(8)
    n = 100_000
    zero = poisson_small(np.zeros(n, np.float32), rng.random(n, dtype=np.float32),
                         rng.random(n, dtype=np.float32), 8.0)
    assert not zero.any()
    # Means just above a grid point exercise the superposed remainder Poisson(rho).
    mean = np.full(n, 1.0 + 0.99 / 32, np.float32)
    k = poisson_small(mean, rng.random(n, dtype=np.float32), rng.random(n, dtype=np.float32),
                      8.0)
    assert k.mean() == pytest.approx(mean[0], abs=4 * math.sqrt(mean[0] / n))
    assert k.var() == pytest.approx(mean[0], rel=0.03)


@pytest.mark.parametrize("signal_e", [0.5, 3.0, 20.0, 400.0, 3000.0])
def test_noise_variance_follows_the_shot_noise_law(signal_e):
    shape = (120, 160)
    config = SensorConfig(prnu=0.0, dsnu=0.0, dark_current_e_per_s=0.0, read_noise_e=1.2,
                          row_noise_e=0.4, auto_exposure=False, exposure_s=0.01, gain=2.0)
    pattern = FixedPattern.generate(shape, config, seed=1)
    noise = NoiseSource(seed=11, bank_size=config.noise_bank_size)
    rate = np.full((3, *shape), signal_e / config.exposure_s, np.float32)
    raw = expose(rate, Exposure(config.exposure_s, config.gain), config, pattern, noise)
    dn = raw.astype(np.float64)
    g = config.dn_per_electron(config.gain)
    predicted = g**2 * (signal_e + config.read_noise_e**2 + config.row_noise_e**2) + 1.0 / 12.0
    # Standard error of the mean: pixel noise plus the row offsets shared along each row.
    se = math.sqrt(predicted / dn.size + (g * config.row_noise_e) ** 2 / shape[0])
    assert dn.mean() == pytest.approx(config.black_level_dn + g * signal_e, abs=4 * se)
    assert dn.var() == pytest.approx(predicted, rel=0.03)


def test_full_well_saturates_and_adc_clips():
    shape = (20, 30)
    config = SensorConfig(auto_exposure=False, exposure_s=0.01, gain=1.0, prnu=0.0, dsnu=0.0)
    pattern = FixedPattern.generate(shape, config, seed=1)
    rate = np.full((3, *shape), 10 * config.full_well_e / config.exposure_s, np.float32)
    raw = expose(rate, Exposure(0.01, 1.0), config, pattern, NoiseSource(1, 0))
    top = config.black_level_dn + config.dn_per_electron(1.0) * config.full_well_e
    assert raw.max() <= config.adc_max_dn
    assert abs(raw.astype(float).mean() - top) < 3 * config.dn_per_electron(1.0) * 2


def test_auto_exposure_reaches_target_and_respects_limits():
    config = SensorConfig(ae_speed=1.0)
    rate_level = 2e5  # e-/s
    exp = auto_exposure(rate_level, Exposure(config.exposure_s, config.gain), config)
    fraction = rate_level * exp.exposure_s * exp.gain / config.full_well_e
    assert fraction == pytest.approx(config.ae_target, rel=1e-9)
    assert exp.gain == config.gain_min  # time is filled first
    dark = auto_exposure(1.0, exp, config)
    assert dark.exposure_s == config.exposure_max_s and dark.gain == config.gain_max
    bright = auto_exposure(1e12, exp, config)
    assert bright.exposure_s == config.exposure_min_s and bright.gain == config.gain_min
    slow = auto_exposure(rate_level * 4, exp, replace(config, ae_speed=0.5))
    assert slow.exposure_s * slow.gain == pytest.approx(exp.exposure_s * exp.gain / 2, rel=1e-9)


def test_meter_uses_rec709_luminance():
    rate = np.zeros((3, 4, 4), np.float32)
    rate[1] = 10.0
    assert meter(rate) == pytest.approx(7.152, rel=1e-5)


def test_tone_curve_is_the_gamma_encoding():
    config = SensorConfig(gamma=2.2, black_level_dn=64.0, adc_bits=12)
    lut = tone_lut(config)
    span = config.adc_max_dn - config.black_level_dn
    assert lut[1, 64] == 0 and lut[1, config.adc_max_dn] == 255
    dn = int(64 + 0.18 * span)
    assert lut[1, dn] == round(255 * ((dn - 64) / span) ** (1 / 2.2))


def test_fixed_pattern_belongs_to_the_sensor_seed():
    config = SensorConfig(prnu=0.02, dsnu=0.5)
    a = FixedPattern.generate((30, 40), config, seed=5)
    b = FixedPattern.generate((30, 40), config, seed=5)
    c = FixedPattern.generate((30, 40), config, seed=6)
    np.testing.assert_array_equal(a.prnu_gain, b.prnu_gain)
    assert not np.array_equal(a.prnu_gain, c.prnu_gain)
    assert a.prnu_gain.std() == pytest.approx(0.02, rel=0.1)
    assert a.dark_rate.mean() == pytest.approx(config.dark_current_e_per_s, rel=0.05)


def test_capture_is_deterministic_given_the_seed():
    pose = oblique_pose()
    depth, sky, _ = ground_scene(pose)
    geo = surface_geometry(depth, INTR, sky)
    albedo = np.full((3, INTR.height, INTR.width), 0.2, np.float32)
    lamps = [SpotLight((0.0, 6.0, 7.0), (0, 0, -1), 5000.0, 0.8, 1.1)]
    frames = []
    for seed in (4, 4, 5):
        cam = NightCamera(NightCameraConfig.preset("urban_night"), INTR, seed=seed)
        frames.append([cam.capture(albedo, geo, depth, pose, lamps).image for _ in range(3)])
    for a, b in zip(frames[0], frames[1], strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(frames[0][0], frames[2][0])
    assert not np.array_equal(frames[0][0], frames[0][1])  # temporal noise changes


def test_presets_order_the_scene_brightness():
    pose = oblique_pose()
    depth, sky, _ = ground_scene(pose)
    geo = surface_geometry(depth, INTR, sky)
    levels = {}
    for name in ("day", "dusk", "urban_night", "moonless_rural"):
        env = environment_preset(name)
        levels[name] = float(illuminance(geo, pose, INTR, [], env)[1][~sky].mean())
    assert levels["day"] > levels["dusk"] > levels["urban_night"] > levels["moonless_rural"] > 0


def test_camera_rotation_flow_and_blur_conserve_light():
    pose = nadir_pose(20.0)
    depth, sky, _ = ground_scene(pose)
    geo = surface_geometry(depth, INTR, sky)
    yaw_rate, exposure = 2.0, 0.02
    flow = exposure_flow(geo, INTR, exposure, np.zeros(3), np.array([0.0, yaw_rate, 0.0]))
    centre = (INTR.height // 2, INTR.width // 2)
    assert flow[0][centre] == pytest.approx(-INTR.fx * yaw_rate * exposure, rel=1e-3)
    assert abs(flow[1][centre]) < 1e-3
    rate = np.zeros((3, INTR.height, INTR.width), np.float32)
    rate[:, 60, 80] = 1000.0
    blurred, samples = motion_blur(rate, flow, max_samples=16)
    assert samples >= 4
    np.testing.assert_allclose(blurred.sum(axis=(1, 2)), 1000.0, rtol=0.05)
    assert (blurred[0, 60] > 0).sum() >= 4  # spread along the row


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"exposure_s": -0.01}, "exposure_s"), ({"qe": 1.5}, "qe"),
     ({"full_well_e": 0}, "full_well_e"), ({"read_noise_e": -1}, "read_noise_e"),
     ({"adc_bits": 20}, "adc_bits"),
     ({"gain": 0.5}, "gain"), ({"exposure_max_s": 1e-9}, "exposure_max_s")],
)
def test_sensor_config_rejects_bad_values(kwargs, field):
    with pytest.raises(ValueError, match=field):
        SensorConfig(**kwargs)


def test_bad_lights_and_presets_are_named():
    with pytest.raises(TypeError, match=r"^PointLight\.position must be a list of 3 numbers, "
                                        r"got null"):
        PointLight(None, 100.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="intensity_cd"):
        PointLight((0, 0, 1), -5.0)
    with pytest.raises(ValueError, match="outer_angle_rad"):
        SpotLight((0, 0, 1), (0, 0, -1), 10.0, 0.2, 4.0)
    with pytest.raises(ValueError, match="direction"):
        SpotLight((0, 0, 1), (0, 0, 0), 10.0, 0.2, 0.4)
    with pytest.raises(ValueError, match="unknown sensor preset 'noon'"):
        sensor_preset("noon")
    with pytest.raises(ValueError, match=r"unknown environment preset 'noon'"):
        environment_preset("noon")


def test_counter_uniforms_are_uniform_independent_and_keyed():
    u_a, u_b = counter_uniforms(12345, 200_000)
    for u in (u_a, u_b):
        assert u.min() >= 0.0 and u.max() < 1.0
        assert stats.kstest(u, "uniform").pvalue > 1e-3
    assert abs(np.corrcoef(u_a, u_b)[0, 1]) < 4 / math.sqrt(u_a.size)
    assert abs(np.corrcoef(u_a[:-1], u_a[1:])[0, 1]) < 4 / math.sqrt(u_a.size)
    again, _ = counter_uniforms(12345, 1000)
    other, _ = counter_uniforms(12346, 1000)
    np.testing.assert_array_equal(again, u_a[:1000])
    assert not np.array_equal(other, again)


def test_shot_and_read_noise_from_one_bank_pair_are_independent():
    # Var[DN] = g^2 (mu + read^2) needs the two normals of a pixel uncorrelated; with a
    # large read noise a correlation rho would add 2 rho sqrt(mu) read to the variance.
    shape = (200, 300)
    config = SensorConfig(prnu=0.0, dsnu=0.0, dark_current_e_per_s=0.0, read_noise_e=20.0,
                          row_noise_e=0.0, auto_exposure=False, exposure_s=0.01, gain=4.0)
    pattern = FixedPattern.generate(shape, config, seed=1)
    rate = np.full((3, *shape), 400.0 / config.exposure_s, np.float32)
    raw = expose(rate, Exposure(config.exposure_s, config.gain), config, pattern,
                 NoiseSource(seed=5, bank_size=config.noise_bank_size))
    g = config.dn_per_electron(config.gain)
    electrons = (raw.astype(np.float64) - config.black_level_dn) / g
    assert electrons.var() == pytest.approx(400.0 + 20.0**2, rel=0.02)


@pytest.mark.parametrize(("du", "dv"), [(4.0, 0.0), (3.0, 0.0), (0.0, -4.0), (3.0, 3.0)])
@pytest.mark.parametrize("col", [30, 63, 64])
def test_motion_blur_spreads_a_moving_dot_evenly_along_its_path(du, dv, col):
    # A dot of energy E under constant image velocity: pixel q samples the rate at
    # q + s f (N = ceil(L) + 1 taps, s in [-1/2, 1/2]); a tap at distance (ax, ay)
    # from the dot picks up E (1 - ax)(1 - ay), so the energy is conserved and
    # spread over the path as the sum of tents at the taps.
    h, w, row, energy = 40, 140, 20, 1000.0
    rate = np.zeros((3, h, w), np.float32)
    rate[:, row, col] = [energy, 2 * energy, 3 * energy]
    flow = np.zeros((2, h, w), np.float32)
    flow[0], flow[1] = du, dv
    blurred, samples = motion_blur(rate, flow, max_samples=16)
    assert samples == math.ceil(math.hypot(du, dv)) + 1
    np.testing.assert_allclose(blurred.sum(axis=(1, 2)), [energy, 2 * energy, 3 * energy],
                               rtol=1e-5)
    offsets = np.linspace(-0.5, 0.5, samples)
    rows, cols = np.mgrid[0:h, 0:w]
    expected = np.zeros((h, w))
    for s in offsets:
        ax = np.abs(cols + s * du - col)
        ay = np.abs(rows + s * dv - row)
        expected += np.maximum(0.0, 1.0 - ax) * np.maximum(0.0, 1.0 - ay)
    expected *= energy / samples
    np.testing.assert_allclose(blurred[0], expected, atol=1e-3)
    # Along an axis-aligned path at integer steps every pixel of the path gets E / N.
    if dv == 0.0 and float(du).is_integer():
        half = int(du) // 2
        np.testing.assert_allclose(blurred[0, row, col - half:col + half + 1], energy / samples,
                                   rtol=1e-6)


def test_motion_blur_matches_bilinear_sampling_in_a_broken_flow():
    # Gradients, a flow step inside a segment (the sky / object edge case), paths
    # leaving the image (clamped: border replicated) and a width that is no multiple
    # of the segment; reference: clamped bilinear samples in float64.
    rng = np.random.default_rng(3)
    h, w = 23, 150
    rate = rng.random((3, h, w), dtype=np.float32) * 100.0
    rows, cols = np.mgrid[0:h, 0:w].astype(np.float64)
    flow = np.stack([3.0 * np.sin(cols / 17.0) + rows / 9.0, 2.5 * np.cos(rows / 5.0)])
    flow[:, :, 40:52] = [[[-7.5]], [[4.25]]]
    flow[:, 5:8, 100:] = 0.0
    blurred, samples = motion_blur(rate, flow.astype(np.float32), max_samples=7)
    assert samples == 7
    expected = np.zeros((3, h, w))
    for s in np.linspace(-0.5, 0.5, samples):
        x = np.clip(cols + s * flow[0], 0, w - 1)
        y = np.clip(rows + s * flow[1], 0, h - 1)
        ix = np.minimum(x.astype(int), w - 2)
        iy = np.minimum(y.astype(int), h - 2)
        fx, fy = x - ix, y - iy
        top = rate[:, iy, ix] * (1 - fx) + rate[:, iy, ix + 1] * fx
        bottom = rate[:, iy + 1, ix] * (1 - fx) + rate[:, iy + 1, ix + 1] * fx
        expected += top * (1 - fy) + bottom * fy
    np.testing.assert_allclose(blurred, expected / samples, rtol=0, atol=1e-3)
