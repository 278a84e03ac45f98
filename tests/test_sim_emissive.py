"""Emissive surfaces (lit windows, signs, LED strips), lamp pools and the lens-sized glare.

Checked against independent facts: the binomial law of independently lit windows,
the radiometry of a surface of known luminance through the camera (``k L cos^4``
electrons per second, the photon-transfer mean of the raw codes), the
inverse-square law of the street lamps, and the pinhole focal length.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from sim import assets, glrender
from sim.camera import CameraPose, Intrinsics
from sim.lights import AmbientLight, SpotLight
from sim.nightcam import (
    Environment,
    LightingConfig,
    NightCamera,
    NightCameraConfig,
    add_emission,
    illuminance,
    vignetting_map,
)
from sim.presets import world_config
from sim.sensor import sensor_preset
from sim.world import ROAD_Z, EmissiveConfig, LampConfig, World

needs_gl = pytest.mark.skipif(not glrender.available(), reason="no OpenGL over EGL")

DARK = Environment(AmbientLight(0.0), 0.0)


def _look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> CameraPose:
    """Camera pose at ``eye`` looking at ``target`` (optical x right, y down, z forward)."""
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    return CameraPose(rotation=np.column_stack([x, np.cross(z, x), z]), position=eye)


def test_lit_windows_follow_the_binomial_law_for_a_seed() -> None:
    """Lit bays over 20 seeds: the count lies within 4 sigma of n p; emission only in lit bays."""
    fraction, luminance = 0.3, 30.0
    lit = total = 0
    for seed in range(20):
        tex = assets.facade_textures(np.random.default_rng(seed), (0.3, 0.3, 0.3), fraction,
                                     luminance)
        again = assets.facade_textures(np.random.default_rng(seed), (0.3, 0.3, 0.3), fraction,
                                       luminance)
        np.testing.assert_array_equal(tex.emission, again.emission)  # deterministic per seed
        rows, cols = tex.lit.shape
        assert (cols, rows) == assets.FACADE_BAYS
        bay = tex.emission.shape[0] // rows
        glowing = tex.emission.reshape(rows, bay, cols, bay, 3).max(axis=(1, 3, 4)) > 0.0
        np.testing.assert_array_equal(glowing, tex.lit)
        lit += int(tex.lit.sum())
        total += tex.lit.size
    sigma = math.sqrt(total * fraction * (1.0 - fraction))
    assert abs(lit - total * fraction) < 4.0 * sigma


def test_lit_window_luminance_has_the_configured_mean() -> None:
    """The lognormal spread keeps the mean: window centres average L within 3 standard errors."""
    luminance, spread = 30.0, 0.5
    centres = []
    for seed in range(10):
        tex = assets.facade_textures(np.random.default_rng(seed), (0.3, 0.3, 0.3), 1.0,
                                     luminance, spread=spread)
        bay = tex.emission.shape[0] // tex.lit.shape[0]
        centres.append(tex.emission[bay // 2::bay, bay // 2::bay].sum(axis=-1) / 3.0)
    values = np.concatenate([c.ravel() for c in centres])
    sd = luminance * math.sqrt(math.exp(spread**2) - 1.0)  # of a lognormal with that mean
    assert abs(values.mean() - luminance) < 3.0 * sd / math.sqrt(values.size)


@needs_gl
def test_lit_window_pixel_matches_its_luminance_through_the_camera() -> None:
    """A lit window seen head-on: emission = L, rate = k L cos^4, raw mean as the PTC says."""
    luminance = 20.0
    tex = assets.facade_textures(np.random.default_rng(0), (0.3, 0.3, 0.3), 1.0, luminance,
                                 spread=0.0)
    cols, rows = assets.FACADE_BAYS
    client = p.connect(p.DIRECT)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            build = assets.AssetBuilder(client, Path(tmp))
            # One bay, 3 m x 3.2 m, in the plane y = 0 facing -y, UVs covering bay (0, 0).
            corners = np.array([[1.5, 0.0, 0.0], [-1.5, 0.0, 0.0], [-1.5, 0.0, 3.2],
                                [1.5, 0.0, 3.2]])
            uvs = np.array([[1.0 / cols, 0.0], [0.0, 0.0], [0.0, 1.0 / rows],
                            [1.0 / cols, 1.0 / rows]])
            quad = assets.quad_mesh(corners[::-1], uvs[::-1])
            texture = build.texture("facade", tex.albedo, tex.emission)
            build.static_body(quad, texture, "wall")
            registry = build.registry
        intr = Intrinsics(96, 72, math.radians(40.0))
        renderer = glrender.GLRenderer(client, intr.width, intr.height, registry)
        # The bottom bay's window spans u 0.25-0.75, v 0.15-0.70 of the bay (height 0.48-2.24 m).
        centre = np.array([0.0, 0.0, 1.36])
        pose = _look_at(centre + np.array([0.0, -4.0, 0.0]), centre, np.array([0.0, 0.0, 1.0]))
        buffers = renderer.render(pose, intr, 0.1, 100.0)
    finally:
        p.disconnect(client)
    window = (slice(30, 42), slice(42, 54))  # pixels well inside the window (about 0.5 m)
    np.testing.assert_allclose(buffers.emission[(slice(None), *window)], luminance, rtol=2e-3)
    assert buffers.emission[:, 1, 1].max() == 0.0  # the wall round the window does not glow

    sensor = replace(sensor_preset("urban_night"), auto_exposure=False, exposure_s=1e-3,
                     gain=2.0, motion_blur=False)
    camera = NightCamera(NightCameraConfig(sensor=sensor, environment=DARK), intr, seed=3)
    shot = camera.capture(buffers.albedo, buffers.geometry, buffers.depth_m, pose, [], DARK,
                          emission=buffers.emission)
    k = sensor.electrons_per_second_per_nit()
    expected = k * luminance * vignetting_map(intr, sensor.vignetting_exponent)[window]
    # Well inside a uniform window the glare halo returns what it takes.
    np.testing.assert_allclose(shot.rate[(1, *window)], expected, rtol=5e-3)
    mean_e = float((expected + sensor.dark_current_e_per_s).mean()) * sensor.exposure_s
    dn = sensor.dn_per_electron(sensor.gain)
    raw = shot.raw[(1, *window)].astype(float) - sensor.black_level_dn
    noise_dn = dn * math.sqrt(mean_e + sensor.read_noise_e**2 + sensor.row_noise_e**2)
    assert abs(raw.mean() - dn * mean_e) < 4.0 * noise_dn / math.sqrt(raw.size) + 0.5


def test_glare_halo_follows_the_lens() -> None:
    """sigma_px = fx * radians(glare_sigma_deg): twice the pixels for twice the focal length."""
    small, large = Intrinsics(320, 240, math.radians(70.0)), Intrinsics(640, 480,
                                                                        math.radians(70.0))
    config = LightingConfig()
    assert config.glare_sigma_for(small) == pytest.approx(small.fx * math.radians(0.5))
    assert config.glare_sigma_for(small) == pytest.approx(2.0, abs=0.01)
    assert config.glare_sigma_for(large) == pytest.approx(2.0 * config.glare_sigma_for(small))
    assert LightingConfig(glare_sigma_px=5.0).glare_sigma_for(large) == 5.0
    with pytest.raises(ValueError, match="glare_sigma_deg"):
        LightingConfig(glare_sigma_deg=0.0)


def test_emission_glare_conserves_flux_and_spreads_by_the_lens_sigma() -> None:
    """A 1-pixel emitter: the total is k L; the halo's second moment along x is sigma^2."""
    intr = Intrinsics(320, 240, math.radians(70.0))  # sigma 2 px
    sensor = replace(sensor_preset("urban_night"), vignetting_exponent=0.0)
    emission = np.zeros((3, 240, 320), np.float32)
    emission[:, 32, 32] = 100.0
    config = LightingConfig(glare_fraction=0.2)
    rate = np.zeros_like(emission)
    add_emission(rate, emission, intr, sensor, config)
    k = sensor.electrons_per_second_per_nit()
    assert rate.sum(axis=(1, 2)) == pytest.approx([100.0 * k] * 3, rel=1e-5)
    halo = rate[1].astype(float).copy()
    halo[32, 32] -= 0.8 * 100.0 * k
    cols = np.arange(320)[None, :]
    second = float((halo * ((cols - 32) ** 2)).sum() / halo.sum())
    assert second == pytest.approx(config.glare_sigma_for(intr) ** 2, rel=0.05)


@needs_gl
def test_world_windows_signs_and_strips_emit_with_the_layout_seed() -> None:
    """The urban world's facades and palette carry emission maps; none without EmissiveConfig."""
    config = world_config("urban_night")
    with World(config, seed=0) as world:
        maps = world.assets.emission
        glowing = {float(m.max()) for m in maps.values()}
    # Three facade styles and the palette (signs 400, strips 1500 cd/m^2 per colour weight).
    assert len(maps) == 4
    emissive = config.layout.emissive
    assert max(glowing) >= emissive.strip_luminance_cd_m2
    dark = replace(config, layout=replace(config.layout, emissive=None))
    with World(dark, seed=0) as world:
        assert world.assets.emission == {}
    with pytest.raises(ValueError, match=r"EmissiveConfig\.window_lit_fraction"):
        EmissiveConfig(window_lit_fraction=1.5)


def _spot_lux(lamp: SpotLight, point: np.ndarray) -> float:
    """Inverse-square law on a horizontal surface: I s(theta) cos(incidence) / r^2, lux."""
    ray = point - np.asarray(lamp.position)
    r = float(np.linalg.norm(ray))
    cos_axis = float(ray @ np.asarray(lamp.direction)) / r
    ci, co = math.cos(lamp.inner_angle_rad), math.cos(lamp.outer_angle_rad)
    t = min(max((cos_axis - co) / (ci - co), 0.0), 1.0)
    cos_in = max(0.0, -ray[2] / r)  # the road's normal is +z
    return lamp.intensity_cd * t * t * (3.0 - 2.0 * t) * cos_in / r**2


@needs_gl
def test_lamps_pool_light_with_dark_gaps_by_the_inverse_square_law() -> None:
    """Road lux next to a lamp and midway to the next one, rendered vs the analytic law."""
    config = world_config("urban_night")
    lamp_cfg = config.layout.lamps
    assert 25.0 <= lamp_cfg.spacing_m <= 40.0 and 8.0 <= lamp_cfg.height_m <= 10.0
    with World(replace(config, distractors=()), seed=0) as world:
        lamps = [light for light in world.lights() if light.name.startswith("lamp ")]
        first, second = world.layout.lamps[0], world.layout.lamps[1]
        along = float(np.linalg.norm(second.head[:2] - first.head[:2]))
        assert along == pytest.approx(lamp_cfg.spacing_m, abs=0.7)  # same road, staggered
        below = np.array([*first.head[:2], ROAD_Z])
        gap = np.array([*(first.head[:2] + second.head[:2]) / 2.0, ROAD_Z])
        intr = Intrinsics(160, 120, math.radians(90.0))
        centre = (below + gap) / 2.0
        # From 40 m above, slightly to the side so the lamp heads do not hide their nadir.
        pose = _look_at(centre + np.array([0.5, 0.5, 40.0]), centre, np.array([0.0, 1.0, 0.0]))
        renderer = glrender.GLRenderer(world.client, intr.width, intr.height, world.assets)
        buffers = renderer.render(pose, intr, 0.1, 200.0)
    config_lux = LightingConfig(cull_lux=0.0, cull_fraction=0.0)
    lux = illuminance(buffers.geometry, pose, intr, lamps, DARK, config_lux)
    measured = {}
    for label, point in (("below", below), ("gap", gap)):
        x, y, z = pose.world_to_camera(point)
        col, row = int(intr.fx * x / z + intr.cx), int(intr.fy * y / z + intr.cy)
        seen = pose.position + pose.rotation @ buffers.geometry.position[:, row, col]
        assert seen[2] == pytest.approx(ROAD_Z, abs=0.01)  # the pixel shows the road
        analytic = sum(_spot_lux(lamp, seen) for lamp in lamps)
        assert lux[:, row, col].mean() == pytest.approx(analytic, rel=2e-3)
        measured[label] = analytic
    # A pool of tens of lux over a gap of a few lux (EN 13201 P classes: 1-3 lux minimum).
    assert measured["below"] > 25.0
    assert measured["gap"] < 3.0
    assert measured["below"] > 10.0 * measured["gap"]
    assert LampConfig().height_m == lamp_cfg.height_m
