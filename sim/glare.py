"""Light that reaches the camera straight from sources and glowing surfaces, with glare.

* Light sources in view (:func:`splat_emitters`): a source of intensity ``I``
  (towards the camera) at distance ``d``, not hidden by nearer geometry, sends
  ``I A / d^2`` lumens into the aperture of area ``A = pi (f / 2N)^2``; that flux
  lands in the pixel under its image (bilinear), with a fraction
  ``glare_fraction`` spread as a Gaussian halo (veiling glare).
* Emissive surfaces (:func:`add_emission`): lit windows, signs and LED strips of known
  luminance, with the same halo.

The halo's size comes from :meth:`sim.illumination.LightingConfig.glare_sigma_for`.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np

from adtrack.errors import InvalidValue
from sim.camera import CameraPose, Intrinsics
from sim.illumination import LightingConfig, camera_light, vignetting_map
from sim.lights import LocalLight
from sim.sensor import SensorConfig


def _spot_factor(cos_angle: np.ndarray, cos_inner: float, cos_outer: float) -> np.ndarray:
    """Smoothstep from 0 at ``cos_outer`` to 1 at ``cos_inner`` (a step when they coincide).

    The spot law of :func:`sim.illumination.illuminance`, for the sources in view.
    """
    if cos_inner - cos_outer < 1e-9:
        return (cos_angle >= cos_outer).astype(np.float32)
    t = cos_angle - np.float32(cos_outer)
    t *= np.float32(1.0 / (cos_inner - cos_outer))
    np.clip(t, 0.0, 1.0, out=t)
    return t * t * (np.float32(3.0) - np.float32(2.0) * t)


@lru_cache(maxsize=16)
def _glare_profile(sigma_px: float) -> np.ndarray:
    """Normalised 1-D Gaussian of ``sigma_px`` over +-ceil(3 sigma) pixels, float32."""
    radius = max(1, math.ceil(3.0 * sigma_px))
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / sigma_px) ** 2)
    return (g / g.sum()).astype(np.float32)


@lru_cache(maxsize=16)
def _glare_kernel(sigma_px: float) -> np.ndarray:
    """The 2-D glare halo (outer product of :func:`_glare_profile`), summing to 1."""
    g = _glare_profile(sigma_px).astype(np.float64)
    return np.outer(g, g).astype(np.float32)


def add_emission(rate: np.ndarray, emission: np.ndarray, intrinsics: Intrinsics,
                 sensor: SensorConfig, config: LightingConfig = LightingConfig()) -> None:
    """Add the light of emissive surfaces (lit windows, signs, LED strips) to ``rate`` in place.

    A surface of luminance ``L`` cd/m^2 gives the same electron rate as a Lambertian
    one of that luminance, ``k L cos^k(theta)`` with ``k`` from
    :meth:`sim.sensor.SensorConfig.electrons_per_second_per_nit` (the image-plane
    illuminance ``pi L T / (4 N^2)`` times the pixel area and the photon yield).
    A fraction ``config.glare_fraction`` of it is spread by the lens's glare halo
    (the same Gaussian as for point sources, :meth:`LightingConfig.glare_sigma_for`):
    the bloom round saturated windows and signs. Flux that the halo carries beyond
    the image border is lost; the rest is conserved.

    Parameters
    ----------
    rate : (3, H, W) float32
        Electron-rate image (e-/s), modified in place.
    emission : (3, H, W) float32
        Emitted luminance per channel, cd/m^2 (:attr:`sim.render.RenderBuffers.emission`).
    intrinsics : Intrinsics
    sensor : SensorConfig
    config : LightingConfig
    """
    if emission.shape != rate.shape:
        raise InvalidValue(f"emission must have the shape of the rate image {rate.shape}, "
                         f"got {emission.shape}")
    if not emission.any():
        return
    glow = emission * np.float32(sensor.electrons_per_second_per_nit())
    if sensor.vignetting_exponent > 0.0:
        glow *= vignetting_map(intrinsics, float(sensor.vignetting_exponent))
    fraction = config.glare_fraction
    if fraction > 0.0:
        g = _glare_profile(round(config.glare_sigma_for(intrinsics), 6))
        for plane in glow:
            halo = cv2.sepFilter2D(plane, -1, g, g, borderType=cv2.BORDER_CONSTANT)
            plane *= np.float32(1.0 - fraction)
            plane += np.float32(fraction) * halo
    rate += glow


def _add_patch(image: np.ndarray, patch: np.ndarray, row: int, col: int) -> None:
    """Add ``patch`` (3, h, w) with its top-left at (row, col) to ``image`` (3, H, W), clipped."""
    h, w = image.shape[1:]
    ph, pw = patch.shape[1:]
    r0, c0 = max(row, 0), max(col, 0)
    r1, c1 = min(row + ph, h), min(col + pw, w)
    if r0 < r1 and c0 < c1:
        image[:, r0:r1, c0:c1] += patch[:, r0 - row : r1 - row, c0 - col : c1 - col]


def splat_emitters(
    rate: np.ndarray,
    depth_m: np.ndarray,
    pose: CameraPose,
    intrinsics: Intrinsics,
    lights: list[LocalLight] | tuple[LocalLight, ...],
    sensor: SensorConfig,
    config: LightingConfig = LightingConfig(),
    occlusion_margin_m: float = 0.3,
) -> int:
    """Add the light sources seen directly by the camera to ``rate`` in place.

    Parameters
    ----------
    rate : (3, H, W) float32
        Electron-rate image (e-/s), modified in place.
    depth_m : (H, W) float32
        Metric depth for the occlusion test: a source is visible when its depth is
        at most the scene depth at its pixel plus ``occlusion_margin_m`` (the lamp
        sits on the surface of its own body).
    pose, intrinsics : the camera.
    lights : sequence of PointLight or SpotLight
    sensor : SensorConfig
        Optics (aperture from the focal length ``fx * pixel_pitch`` and ``f_number``).
    config : LightingConfig
        Glare halo settings.

    Returns
    -------
    int
        Number of sources that landed in the image.
    """
    h, w = depth_m.shape
    focal_m = intrinsics.fx * sensor.pixel_pitch_m
    aperture_m2 = math.pi * (focal_m / (2.0 * sensor.f_number)) ** 2
    per_lumen = sensor.electrons_per_lumen()
    kernel = _glare_kernel(round(config.glare_sigma_for(intrinsics), 6))
    radius = kernel.shape[0] // 2
    count = 0
    # Only the sources in front of the camera and inside the image go on (one array
    # projection for all; the per-source work below is for the few that remain).
    world = np.array([light.position for light in lights], np.float64).reshape(-1, 3)
    ahead = pose.world_to_camera(world)
    depth = np.where(ahead[:, 2] > 0.0, ahead[:, 2], 1.0)
    cols = intrinsics.fx * ahead[:, 0] / depth + intrinsics.cx
    rows = intrinsics.fy * ahead[:, 1] / depth + intrinsics.cy
    inside = (ahead[:, 2] > 0.0) & (cols >= 0.0) & (cols < w) & (rows >= 0.0) & (rows < h)
    for index in np.flatnonzero(inside):
        cam = camera_light(lights[index], pose)
        x, y, z = cam.position
        if z <= 0.0:
            continue
        u = intrinsics.fx * x / z + intrinsics.cx
        v = intrinsics.fy * y / z + intrinsics.cy
        col, row = math.floor(u), math.floor(v)
        if not (0 <= col < w and 0 <= row < h) or z > depth_m[row, col] + occlusion_margin_m:
            continue
        d2 = float(x * x + y * y + z * z)
        intensity = cam.intensity_cd
        if cam.axis is not None:
            cos_a = float(-(cam.axis @ cam.position)) / math.sqrt(d2)
            intensity *= float(_spot_factor(np.array([cos_a], np.float32), cam.cos_inner,
                                            cam.cos_outer)[0])
        if intensity <= 0.0:
            continue
        flux_lm = intensity * aperture_m2 / max(d2, config.min_distance_m**2)
        electrons = (flux_lm * per_lumen * 3.0) * np.asarray(cam.colour, dtype=np.float32)
        core = (1.0 - config.glare_fraction) * electrons
        fu, fv = u - 0.5 - math.floor(u - 0.5), v - 0.5 - math.floor(v - 0.5)
        c0, r0 = math.floor(u - 0.5), math.floor(v - 0.5)
        bilinear = np.array([[(1 - fv) * (1 - fu), (1 - fv) * fu], [fv * (1 - fu), fv * fu]],
                            dtype=np.float32)
        _add_patch(rate, core[:, None, None] * bilinear[None], r0, c0)
        if config.glare_fraction > 0.0:
            halo = (config.glare_fraction * electrons)[:, None, None] * kernel[None]
            _add_patch(rate, halo, row - radius, col - radius)
        count += 1
    return count
