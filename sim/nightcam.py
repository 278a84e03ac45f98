"""Night lighting model: albedo + depth + lights -> photo-electron rate per pixel -> 8-bit frame.

PyBullet renders with a single directional light, so the camera renders the
unlit base colour (albedo), the depth buffer and the segmentation, and this module
lights the scene itself, in photometric units:

1. Geometry (:func:`sim.render.surface_geometry`): per-pixel position in the camera optical
   frame (x right, y down, z forward, metres) from the metric depth and the
   pinhole rays, and the surface normal from one-sided finite differences of
   those positions (the side with the smaller depth step, so normals stay clean
   at occlusion edges).
2. Illuminance (:func:`illuminance`), lux, per colour channel, at every surface
   point, summed over

   * :class:`~sim.lights.AmbientLight`: ``E_a (1 + n . up) / 2`` (uniform sky hemisphere);
   * :class:`~sim.lights.DirectionalLight` (sun, moon): ``E_d max(0, -n . d)``;
   * :class:`~sim.lights.PointLight`: ``I max(0, n . l) / r^2`` (inverse-square law,
     ``l`` the unit vector to the light, ``r`` its distance, floored at
     ``LightingConfig.min_distance_m``);
   * :class:`~sim.lights.SpotLight`: the point-light law times a smoothstep in the
     cosine of the off-axis angle between ``inner_angle_rad`` (1) and
     ``outer_angle_rad`` (0).

   No shadows are cast by these lights (occluders do not block them); surfaces are
   Lambertian. Channel ``c`` of a light with colour weights ``w`` gets ``3 w_c E``.
3. Radiometry (:func:`electron_rate`): a Lambertian surface of albedo ``rho`` under
   ``E`` lux has luminance ``rho E / pi`` cd/m^2; sky pixels have the
   environment's sky luminance. The sensor converts luminance to a photo-electron
   rate with :meth:`sim.sensor.SensorConfig.electrons_per_second_per_nit` times the
   ``cos^k`` vignetting map.
4. Light sources in view (:func:`splat_emitters`): a source of intensity ``I``
   (towards the camera) at distance ``d``, not hidden by nearer geometry, sends
   ``I A / d^2`` lumens into the aperture of area ``A = pi (f / 2N)^2``; that flux
   lands in the pixel under its image (bilinear), with a fraction
   ``glare_fraction`` spread as a Gaussian halo (veiling glare).
5. Motion blur (:func:`exposure_flow`, :func:`motion_blur`): the image motion of
   every pixel during the exposure from the camera's linear and angular velocity
   and the targets' velocities (first order), and a box blur along it.
6. The sensor (:mod:`sim.sensor`) turns the rate image into noisy raw DN and 8-bit RGB.

Cost notes: lights are culled per 16x16-pixel tile (a tile is skipped for a light
when it lies outside the spot cone or when the light's upper-bound illuminance on
the tile is below ``LightingConfig.cull_lux``, below ``cull_fraction`` of the light
already there, or, in :meth:`NightCamera.capture`, below the sensor's
noise-equivalent illuminance :meth:`NightCamera.noise_floor_lux`) and evaluated only
on the surviving tiles, by one compiled (numba) pass over each tile that sums the
ambient, celestial and surviving local lights pixel by pixel.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from functools import lru_cache

import cv2
import numba
import numpy as np

from sim.camera import CameraPose, Intrinsics
from sim.isp import Isp, IspConfig, isp_preset
from sim.kernels import VECTOR_KERNEL
from sim.lights import (
    WHITE,
    AmbientLight,
    DirectionalLight,
    LocalLight,
    PointLight,
    SpotLight,
    Vec3,
)
from sim.render import SurfaceGeometry
from sim.sensor import Sensor, SensorConfig, sensor_preset

TILE = 16


@dataclass(frozen=True)
class Environment:
    """Light from the sky: ambient, sky luminance and celestial sources.

    Parameters
    ----------
    ambient : AmbientLight
        Sky/moon hemisphere ambient.
    sky_luminance_cd_m2 : float
        Luminance of the visible sky (pixels with no geometry), cd/m^2, >= 0.
    sky_colour : (3,) float
        Colour weights of the sky, normalised to sum 1.
    celestial : tuple of DirectionalLight
        Sun or moon as parallel light (no shadows).
    """

    ambient: AmbientLight
    sky_luminance_cd_m2: float
    sky_colour: Vec3 = WHITE
    celestial: tuple[DirectionalLight, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.ambient, AmbientLight):
            raise TypeError(f"Environment.ambient must be an AmbientLight, got {self.ambient!r}")
        value = self.sky_luminance_cd_m2
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
            raise ValueError(f"Environment.sky_luminance_cd_m2 must be >= 0, got {value!r}")
        # Normalise the colour through the same validation as the lights.
        object.__setattr__(self, "sky_colour", AmbientLight(1.0, self.sky_colour).colour)
        for light in self.celestial:
            if not isinstance(light, DirectionalLight):
                raise TypeError(f"Environment.celestial must hold DirectionalLight, got {light!r}")
        object.__setattr__(self, "celestial", tuple(self.celestial))

    def to_dict(self) -> dict[str, object]:
        """Every parameter, JSON-ready."""
        return asdict(self)


#: Sky conditions (ambient and sun equal to the world presets of :mod:`sim.presets`).
#: Values: clear moonless sky ~0.001-0.002 lux, 2e-4 cd/m^2; light-polluted city sky
#: glow ~0.05 lux on the ground with a ~1e-2 cd/m^2 orange sky; civil dusk ~3-10 lux,
#: sky ~1-10 cd/m^2; day ~1e4 lux ambient plus 5e4-1e5 lux sun, sky ~3e3-8e3 cd/m^2.
ENVIRONMENT_PRESETS: dict[str, Environment] = {
    "day": Environment(
        ambient=AmbientLight(10_000.0, (0.30, 0.33, 0.37)),
        sky_luminance_cd_m2=5000.0,
        sky_colour=(0.27, 0.33, 0.40),
        celestial=(DirectionalLight((-0.4, -0.3, -0.87), 60_000.0, (0.35, 0.34, 0.31), "sun"),),
    ),
    "dusk": Environment(
        ambient=AmbientLight(5.0, (0.28, 0.32, 0.40)),
        sky_luminance_cd_m2=4.0,
        sky_colour=(0.33, 0.31, 0.36),
    ),
    "urban_night": Environment(
        ambient=AmbientLight(0.05, (0.28, 0.32, 0.40)),
        sky_luminance_cd_m2=0.01,
        sky_colour=(0.42, 0.34, 0.24),
    ),
    "moonless_rural": Environment(
        ambient=AmbientLight(0.002, (0.28, 0.32, 0.40)),
        sky_luminance_cd_m2=2e-4,
        sky_colour=(0.28, 0.33, 0.39),
    ),
}


def environment_preset(name: str) -> Environment:
    """Return the named :data:`ENVIRONMENT_PRESETS` entry (ValueError for unknown names)."""
    if name not in ENVIRONMENT_PRESETS:
        raise ValueError(f"unknown environment preset {name!r}; known: "
                         f"{sorted(ENVIRONMENT_PRESETS)}")
    return ENVIRONMENT_PRESETS[name]


@dataclass(frozen=True)
class LightingConfig:
    """Numerical settings of the lighting model.

    Parameters
    ----------
    cull_lux : float
        A light is skipped on a 16x16 tile where its upper-bound illuminance is
        below this, lux, >= 0.
    cull_fraction : float
        ... or below this fraction of the tile's smallest illuminance from the
        ambient, celestial and brighter local lights, in [0, 1). Lights are
        evaluated in decreasing intensity and the tile minima are refreshed each
        time the intensity has fallen tenfold, so a culled light adds less than
        ``cull_fraction`` of what is already there.
    cull_noise_fraction : float
        :class:`NightCamera` also skips a light on a tile where its upper-bound
        illuminance would add less than this fraction of the sensor's smallest
        temporal noise, ``sqrt(read_noise_e^2 + row_noise_e^2)`` electrons, to a
        white pixel (albedo 1, no vignetting, the largest PRNU gain) at the
        longest possible exposure (see :meth:`NightCamera.noise_floor_lux`), in [0, 1).
    min_distance_m : float
        Light-to-surface distances are floored at this, metres, > 0.
    glare_fraction : float
        Fraction of a visible source's flux (point sources and emissive surfaces)
        spread as a halo, in [0, 1).
    glare_sigma_deg : float
        Standard deviation of the glare halo as a field angle, degrees, > 0: the
        lens's veiling-glare spread (scatter in the elements and at the barrel), a
        property of the lens measured in angle (ISO 9358 measures veiling glare as a
        function of field angle), so its size in pixels follows the focal length:
        ``sigma_px = fx * radians(glare_sigma_deg)`` (:meth:`glare_sigma_for`). The
        default 0.5 deg is 2.0 px at 320x240 with a 70 deg lens and 4.0 px at 640x480.
        The diffraction core (Airy radius ``1.22 lambda N`` = 1.1 um at f/1.6, 555 nm)
        is well inside a 2.9 um pixel and is not modelled.
    glare_sigma_px : float or None
        A fixed halo standard deviation in pixels instead (> 0); None: from
        ``glare_sigma_deg`` and the lens.
    """

    cull_lux: float = 1e-4
    cull_fraction: float = 0.01
    cull_noise_fraction: float = 0.05
    min_distance_m: float = 0.05
    glare_fraction: float = 0.03
    glare_sigma_deg: float = 0.5
    glare_sigma_px: float | None = None

    def __post_init__(self) -> None:
        checks = (
            ("cull_lux", self.cull_lux >= 0.0),
            ("cull_fraction", 0.0 <= self.cull_fraction < 1.0),
            ("cull_noise_fraction", 0.0 <= self.cull_noise_fraction < 1.0),
            ("min_distance_m", self.min_distance_m > 0.0),
            ("glare_fraction", 0.0 <= self.glare_fraction < 1.0),
            ("glare_sigma_deg", 0.0 < self.glare_sigma_deg < 90.0),
            ("glare_sigma_px", self.glare_sigma_px is None or self.glare_sigma_px > 0.0),
        )
        for name, ok in checks:
            value = getattr(self, name)
            if not ok or (value is not None and not math.isfinite(value)):
                raise ValueError(f"LightingConfig.{name} out of range, got {value!r}")

    def glare_sigma_for(self, intrinsics: Intrinsics) -> float:
        """Standard deviation of the glare halo in pixels for this lens.

        ``glare_sigma_px`` when set, else ``fx * radians(glare_sigma_deg)``.
        """
        if self.glare_sigma_px is not None:
            return float(self.glare_sigma_px)
        return float(intrinsics.fx * math.radians(self.glare_sigma_deg))


@lru_cache(maxsize=8)
def vignetting_map(intrinsics: Intrinsics, exponent: float) -> np.ndarray:
    """Relative illumination ``cos(theta)**exponent`` per pixel, (H, W) float32."""
    gx, gy = intrinsics.rays
    cos2 = 1.0 / (1.0 + gx * gx + gy * gy)
    return (cos2 ** (0.5 * exponent)).astype(np.float32)


@dataclass(frozen=True)
class _CameraLight:
    """A local light expressed in the camera optical frame, ready for evaluation."""

    position: np.ndarray
    intensity_cd: float
    colour: Vec3
    axis: np.ndarray | None
    cos_inner: float
    cos_outer: float


def _to_camera(light: LocalLight, pose: CameraPose) -> _CameraLight:
    position = pose.world_to_camera(np.asarray(light.position))
    if isinstance(light, SpotLight):
        axis = np.asarray(light.direction) @ pose.rotation
        return _CameraLight(position, light.intensity_cd, light.colour, axis,
                            math.cos(light.inner_angle_rad), math.cos(light.outer_angle_rad))
    if isinstance(light, PointLight):
        return _CameraLight(position, light.intensity_cd, light.colour, None, -1.0, -1.0)
    raise TypeError(f"lights must be PointLight or SpotLight, got {light!r}")


def _spot_factor(cos_angle: np.ndarray, cos_inner: float, cos_outer: float) -> np.ndarray:
    """Smoothstep from 0 at ``cos_outer`` to 1 at ``cos_inner`` (a step when they coincide)."""
    if cos_inner - cos_outer < 1e-9:
        return (cos_angle >= cos_outer).astype(np.float32)
    t = cos_angle - np.float32(cos_outer)
    t *= np.float32(1.0 / (cos_inner - cos_outer))
    np.clip(t, 0.0, 1.0, out=t)
    return t * t * (np.float32(3.0) - np.float32(2.0) * t)


@numba.njit(cache=True, nogil=True)
def _tile_bounds(z: np.ndarray, sky: np.ndarray, col_slopes: np.ndarray,
                 row_slopes: np.ndarray, position: np.ndarray, intensity: np.ndarray,
                 axis: np.ndarray, outer_rad: np.ndarray, min_distance_m: float,
                 bounds: np.ndarray) -> None:  # pragma: no cover - compiled
    """Upper bounds ``bounds`` (L, ty, tx) of each light's illuminance on each tile, lux.

    A tile's surface points (sky excluded) lie in the box spanned by its depth range
    and its edge rays (``X = gx z`` and ``Y = gy z`` are bilinear in the ray slope
    and ``z``, so their extremes are at the corners; ``col_slopes`` (tx + 1,) and
    ``row_slopes`` (ty + 1,) are the slopes of the tile edges). The bound is ``I /
    r_min^2`` (``r_min`` the distance from the light to that box, floored at
    ``min_distance_m``), and 0 where a spot's cone (``outer_rad`` > 0; lights in the
    optical frame, ``axis`` unit) misses the box's bounding sphere or the tile is
    all sky.
    """
    h, w = z.shape
    ty_count, tx_count = bounds.shape[1], bounds.shape[2]
    lo = np.empty(3)
    hi = np.empty(3)
    for ty in range(ty_count):
        r0, r1 = ty * TILE, min(ty * TILE + TILE, h)
        for tx in range(tx_count):
            c0, c1 = tx * TILE, min(tx * TILE + TILE, w)
            z_lo, z_hi = np.inf, -np.inf
            for r in range(r0, r1):
                for c in range(c0, c1):
                    if not sky[r, c]:
                        z_lo = min(z_lo, np.float64(z[r, c]))
                        z_hi = max(z_hi, np.float64(z[r, c]))
            if z_lo > z_hi:
                for j in range(bounds.shape[0]):
                    bounds[j, ty, tx] = 0.0
                continue
            gx0, gx1 = col_slopes[tx], col_slopes[tx + 1]
            gy0, gy1 = row_slopes[ty], row_slopes[ty + 1]
            lo[0] = min(gx0 * z_lo, gx0 * z_hi, gx1 * z_lo, gx1 * z_hi)
            hi[0] = max(gx0 * z_lo, gx0 * z_hi, gx1 * z_lo, gx1 * z_hi)
            lo[1] = min(gy0 * z_lo, gy0 * z_hi, gy1 * z_lo, gy1 * z_hi)
            hi[1] = max(gy0 * z_lo, gy0 * z_hi, gy1 * z_lo, gy1 * z_hi)
            lo[2], hi[2] = z_lo, z_hi
            radius = 0.5 * math.sqrt((hi[0] - lo[0]) ** 2 + (hi[1] - lo[1]) ** 2
                                     + (hi[2] - lo[2]) ** 2)
            for j in range(bounds.shape[0]):
                r2 = 0.0
                for k in range(3):
                    nearest = min(max(position[j, k], lo[k]), hi[k])
                    r2 += (position[j, k] - nearest) ** 2
                r_min = max(math.sqrt(r2), min_distance_m)
                bound = intensity[j] / (r_min * r_min)
                if outer_rad[j] > 0.0:
                    v0 = 0.5 * (lo[0] + hi[0]) - position[j, 0]
                    v1 = 0.5 * (lo[1] + hi[1]) - position[j, 1]
                    v2 = 0.5 * (lo[2] + hi[2]) - position[j, 2]
                    dist = max(math.sqrt(v0 * v0 + v1 * v1 + v2 * v2), 1e-12)
                    cos_v = (axis[j, 0] * v0 + axis[j, 1] * v1 + axis[j, 2] * v2) / dist
                    angle = math.acos(min(max(cos_v, -1.0), 1.0))
                    half = math.asin(min(max(radius / dist, 0.0), 1.0))
                    if not (dist <= radius or angle - half < outer_rad[j]):
                        bound = 0.0
                bounds[j, ty, tx] = bound




@numba.njit(**VECTOR_KERNEL)
def _add_light(tile: np.ndarray, acc: np.ndarray, light: np.ndarray, min_d2: np.float32,
               n: int) -> None:  # pragma: no cover - compiled
    """Add one local light (a ``params`` row of :func:`_light_kernel`) to a tile.

    ``tile`` (7, TILE * TILE) holds the tile's ``x, y, z, nx, ny, nz, valid``
    (valid 1 on surfaces, 0 on sky and padding); ``acc`` (3, TILE * TILE) its lux
    per channel; the first ``n`` entries are used. One flat, branch-free loop over
    two arrays, so the compiler vectorises it; float32, one square root and one
    division per pixel.
    """
    lx, ly, lz, intensity = light[0], light[1], light[2], light[3]
    ax, ay, az, offset = light[5], light[6], light[7], light[8]
    w0, w1, w2 = light[9], light[10], light[11]
    zero, one = np.float32(0.0), np.float32(1.0)
    two, three = np.float32(2.0), np.float32(3.0)
    spot = light[4] > zero
    for i in range(n):
        dx = lx - tile[0, i]
        dy = ly - tile[1, i]
        dz = lz - tile[2, i]
        lam = max(tile[3, i] * dx + tile[4, i] * dy + tile[5, i] * dz, zero)
        inv = one / np.sqrt(max(dx * dx + dy * dy + dz * dz, min_d2))  # 1 / r
        e = tile[6, i] * intensity * lam * (inv * inv * inv)
        if spot:
            t = min(max(-(ax * dx + ay * dy + az * dz) * inv - offset, zero), one)
            e *= t * t * (three - two * t)
        acc[0, i] += e * w0
        acc[1, i] += e * w1
        acc[2, i] += e * w2


@numba.njit(**VECTOR_KERNEL)
def _light_kernel(position: np.ndarray, normal: np.ndarray, sky: np.ndarray,
                  sky_terms: np.ndarray, suns: np.ndarray, params: np.ndarray,
                  refresh: np.ndarray, bounds: np.ndarray, absolute: float,
                  cull_fraction: float, min_d2: float,
                  lux: np.ndarray) -> None:  # pragma: no cover - compiled
    """Fill ``lux`` (3, H, W) tile by tile with the laws of :func:`illuminance`.

    ``sky_terms`` (3, 3): the ambient's ``3 w`` (row 0), the up vector in the optical
    frame (row 1) and ``E_a / 2`` (row 2, first element); ``suns`` (S, 2, 3): per
    sun, ``-E_d d`` in the optical frame and its ``3 w``. ``params`` (L, 12), brightest
    light first: position (3), intensity (cd), spot flag, axis / (cos_inner -
    cos_outer) (3), cos_outer / (cos_inner - cos_outer), ``3 w`` (3). ``refresh`` (L,)
    marks the lights before which a tile's floor (its smallest colourless total so
    far) is measured again; ``bounds`` (L, ty, tx) are the per-tile upper bounds, lux.
    Each tile's geometry is copied into a contiguous scratch array first.
    """
    h, w = sky.shape
    zero, one = np.float32(0.0), np.float32(1.0)
    half = sky_terms[2, 0]
    d2 = np.float32(min_d2)
    tile = np.zeros((7, TILE * TILE), np.float32)
    acc = np.zeros((3, TILE * TILE), np.float32)
    third = np.float32(1.0 / 3.0)
    for ty in range(bounds.shape[1]):
        r0, r1 = ty * TILE, min(ty * TILE + TILE, h)
        for tx in range(bounds.shape[2]):
            c0, c1 = tx * TILE, min(tx * TILE + TILE, w)
            cols = c1 - c0
            n = (r1 - r0) * cols
            floor = np.inf
            for r in range(r0, r1):
                for c in range(c0, c1):
                    i = (r - r0) * cols + (c - c0)
                    for k in range(3):
                        tile[k, i] = position[k, r, c]
                        tile[3 + k, i] = normal[k, r, c]
                    tile[6, i] = zero if sky[r, c] else one
                    e_sky = tile[6, i] * (half + half * (tile[3, i] * sky_terms[1, 0]
                                                         + tile[4, i] * sky_terms[1, 1]
                                                         + tile[5, i] * sky_terms[1, 2]))
                    e_all = e_sky
                    for k in range(3):
                        acc[k, i] = e_sky * sky_terms[0, k]
                    for m in range(suns.shape[0]):
                        e_sun = tile[6, i] * max(zero, tile[3, i] * suns[m, 0, 0]
                                                 + tile[4, i] * suns[m, 0, 1]
                                                 + tile[5, i] * suns[m, 0, 2])
                        e_all += e_sun
                        for k in range(3):
                            acc[k, i] += e_sun * suns[m, 1, k]
                    if not sky[r, c]:
                        floor = min(floor, e_all)
            for j in range(params.shape[0]):
                if refresh[j] and cull_fraction > 0.0:
                    # The colourless total: every colour's 3 w sums to 3.
                    floor = np.inf
                    for i in range(n):
                        if tile[6, i] > zero:
                            floor = min(floor, (acc[0, i] + acc[1, i] + acc[2, i]) * third)
                bound = bounds[j, ty, tx]
                if bound > 0.0 and bound >= max(absolute, cull_fraction * floor):
                    _add_light(tile, acc, params[j], d2, n)
            for r in range(r0, r1):
                for c in range(c0, c1):
                    i = (r - r0) * cols + (c - c0)
                    for k in range(3):
                        lux[k, r, c] = acc[k, i]


def illuminance(
    geometry: SurfaceGeometry,
    pose: CameraPose,
    intrinsics: Intrinsics,
    lights: list[LocalLight] | tuple[LocalLight, ...],
    environment: Environment,
    config: LightingConfig = LightingConfig(),
    cull_floor_lux: float = 0.0,
) -> np.ndarray:
    """Illuminance per colour channel at every surface point.

    Parameters
    ----------
    geometry : SurfaceGeometry
        From :func:`sim.render.surface_geometry`.
    pose : CameraPose
        Camera pose (to bring world-frame lights into the optical frame).
    intrinsics : Intrinsics
        The camera (for the per-tile culling bounds).
    lights : sequence of PointLight or SpotLight
        Local sources, world frame.
    environment : Environment
        Ambient and celestial light.
    config : LightingConfig
    cull_floor_lux : float
        Extra absolute culling threshold, lux, >= 0: a light is skipped on a tile
        where its upper bound is below ``max(config.cull_lux, cull_floor_lux)`` (or
        below ``config.cull_fraction`` of the light already there).
        :class:`NightCamera` passes :meth:`NightCamera.noise_floor_lux`.

    Returns
    -------
    (3, H, W) float32
        Illuminance in lux per channel plane (a white light of ``E`` lux gives
        ``E`` in each channel).
    """
    if not (math.isfinite(cull_floor_lux) and cull_floor_lux >= 0.0):
        raise ValueError(f"cull_floor_lux must be >= 0, got {cull_floor_lux!r}")
    h, w = geometry.sky.shape
    up = pose.rotation.T @ np.array([0.0, 0.0, 1.0])
    ambient = environment.ambient
    sky_terms = np.zeros((3, 3), np.float32)
    sky_terms[0] = 3.0 * np.asarray(ambient.colour)
    sky_terms[1] = up
    sky_terms[2, 0] = 0.5 * ambient.illuminance_lux
    sun_rows = [(-sun.illuminance_lux * (pose.rotation.T @ np.asarray(sun.direction)),
                 3.0 * np.asarray(sun.colour))
                for sun in environment.celestial if sun.illuminance_lux > 0.0]
    suns = np.array(sun_rows, np.float32).reshape(-1, 2, 3)
    cam_lights = sorted((_to_camera(light, pose) for light in lights
                         if light.intensity_cd > 0.0), key=lambda light: -light.intensity_cd)
    count = len(cam_lights)
    params = np.zeros((count, 12), np.float32)
    refresh = np.zeros(count, np.bool_)
    position = np.array([light.position for light in cam_lights], np.float64).reshape(-1, 3)
    intensity = np.array([light.intensity_cd for light in cam_lights], np.float64)
    axis = np.zeros((count, 3))
    outer = np.zeros(count)
    refresh_below = cam_lights[0].intensity_cd / 10.0 if cam_lights else 0.0
    for j, light in enumerate(cam_lights):
        if light.intensity_cd < refresh_below:
            refresh[j] = True
            refresh_below = light.intensity_cd / 10.0
        params[j, 9:] = 3.0 * np.asarray(light.colour)
        if light.axis is not None:
            span = light.cos_inner - light.cos_outer
            scale = 1.0 / span if span > 1e-9 else 1e9
            params[j, 4] = 1.0
            params[j, 5:8] = np.asarray(light.axis) * scale
            params[j, 8] = light.cos_outer * scale
            axis[j] = light.axis
            outer[j] = math.acos(light.cos_outer)
    params[:, :3] = position
    params[:, 3] = intensity
    bounds = np.empty((count, -(-h // TILE), -(-w // TILE)), np.float32)
    col_edges = np.minimum(np.arange(bounds.shape[2] + 1) * TILE, w).astype(np.float64)
    row_edges = np.minimum(np.arange(bounds.shape[1] + 1) * TILE, h).astype(np.float64)
    _tile_bounds(geometry.position[2], geometry.sky,
                 (col_edges - intrinsics.cx) / intrinsics.fx,
                 (row_edges - intrinsics.cy) / intrinsics.fy, position, intensity, axis, outer,
                 float(config.min_distance_m), bounds)
    lux = np.empty((3, h, w), np.float32)
    _light_kernel(geometry.position, geometry.normal, geometry.sky, sky_terms, suns, params,
                  refresh, bounds, max(config.cull_lux, cull_floor_lux), config.cull_fraction,
                  config.min_distance_m**2, lux)
    return lux


def electron_rate(
    albedo: np.ndarray,
    lux: np.ndarray,
    sky: np.ndarray,
    environment: Environment,
    intrinsics: Intrinsics,
    sensor: SensorConfig,
) -> np.ndarray:
    """Mean photo-electron rate per pixel from albedo and illuminance.

    Parameters
    ----------
    albedo : (3, H, W) float32
        Lambertian reflectance in [0, 1], one plane per channel.
    lux : (3, H, W) float32
        Illuminance per channel, from :func:`illuminance`.
    sky : (H, W) bool
        Sky pixels: their luminance is ``environment.sky_luminance_cd_m2``.
    environment : Environment
    intrinsics : Intrinsics
    sensor : SensorConfig

    Returns
    -------
    (3, H, W) float32
        Electron rate, e-/s, including vignetting (before PRNU and dark current).
    """
    k = sensor.electrons_per_second_per_nit()
    rate = albedo * lux
    rate *= np.float32(k / math.pi)
    sky_rgb = (3.0 * k * environment.sky_luminance_cd_m2) * np.asarray(environment.sky_colour)
    np.copyto(rate, sky_rgb.astype(np.float32)[:, None, None], where=sky[None])
    if sensor.vignetting_exponent > 0.0:
        rate *= vignetting_map(intrinsics, float(sensor.vignetting_exponent))
    return rate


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
        raise ValueError(f"emission must have the shape of the rate image {rate.shape}, "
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
        cam = _to_camera(lights[index], pose)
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


@numba.njit(**VECTOR_KERNEL)
def _flow_kernel(position: np.ndarray, sky: np.ndarray, point_velocity: np.ndarray,
                 v_cam: np.ndarray, w_cam: np.ndarray, exposure_s: float, fx: float, fy: float,
                 cx: float, cy: float, flow: np.ndarray) -> None:  # pragma: no cover - compiled
    """Fill ``flow`` (2, H, W) with the law of :func:`exposure_flow`, float32 throughout.

    ``point_velocity`` is (3, H, W) or (3, 1, 1) (static scene: not read). The ray
    slopes are computed as in :attr:`sim.camera.Intrinsics.rays` and the operations
    keep numpy's order, so the result equals the array expression bit for bit.
    """
    _, h, w = position.shape
    vx, vy, vz = np.float32(v_cam[0]), np.float32(v_cam[1]), np.float32(v_cam[2])
    wx, wy, wz = np.float32(w_cam[0]), np.float32(w_cam[1]), np.float32(w_cam[2])
    moving = point_velocity.shape[1] == h
    t = np.float32(exposure_s)
    ffx, ffy = np.float32(fx), np.float32(fy)
    zero, z_min = np.float32(0.0), np.float32(1e-3)
    gxs = np.empty(w, np.float32)
    for c in range(w):
        gxs[c] = np.float32((c + 0.5 - cx) / fx)
    for r in range(h):
        gy = np.float32((r + 0.5 - cy) / fy)
        for c in range(w):
            x, y, z = position[0, r, c], position[1, r, c], position[2, r, c]
            # dP/dt = v_point - v_cam - w x P
            dx = y * wz - z * wy - vx
            dy = z * wx - x * wz - vy
            dz = x * wy - y * wx - vz
            if moving:
                dx += point_velocity[0, r, c]
                dy += point_velocity[1, r, c]
                dz += point_velocity[2, r, c]
            # du = fx (dX - X/Z dZ) / Z t, X/Z = gx the ray slope (likewise dv)
            scale = t / max(z, z_min)
            u = (dx - gxs[c] * dz) * scale * ffx
            v = (dy - gy * dz) * scale * ffy
            flow[0, r, c] = zero if sky[r, c] else u
            flow[1, r, c] = zero if sky[r, c] else v


def exposure_flow(
    geometry: SurfaceGeometry,
    intrinsics: Intrinsics,
    exposure_s: float,
    camera_velocity: np.ndarray,
    camera_angular_velocity: np.ndarray,
    point_velocity: np.ndarray | None = None,
) -> np.ndarray:
    """Image motion of every pixel during the exposure (first order in time).

    Parameters
    ----------
    geometry : SurfaceGeometry
    intrinsics : Intrinsics
    exposure_s : float
        Exposure time, seconds.
    camera_velocity : (3,) float
        Camera linear velocity in the optical frame, m/s.
    camera_angular_velocity : (3,) float
        Camera angular velocity in the optical frame, rad/s.
    point_velocity : (3, H, W) float32 or None
        Velocity of the scene point seen at each pixel, optical-frame axes, m/s
        (zero for static geometry).

    Returns
    -------
    (2, H, W) float32
        Displacement ``(du, dv)`` in pixels accumulated over the exposure:
        ``du = fx t (dX/dt - (X/Z) dZ/dt) / Z`` (likewise ``dv`` with ``fy``, ``Y``)
        with ``dP/dt = v_point - v_cam - w x P``, ``Z`` floored at 1 mm; zero on sky
        pixels. One compiled pass (numba, float32).
    """
    position = geometry.position
    h, w = position.shape[1:]
    moving = (np.zeros((3, 1, 1), np.float32) if point_velocity is None
              else np.ascontiguousarray(point_velocity, dtype=np.float32))
    flow = np.empty((2, h, w), dtype=np.float32)
    _flow_kernel(np.ascontiguousarray(position, dtype=np.float32),
                 np.ascontiguousarray(geometry.sky, dtype=np.bool_), moving,
                 np.asarray(camera_velocity, dtype=np.float64),
                 np.asarray(camera_angular_velocity, dtype=np.float64), float(exposure_s),
                 float(intrinsics.fx), float(intrinsics.fy), float(intrinsics.cx),
                 float(intrinsics.cy), flow)
    return flow


#: Pixels of a row that :func:`motion_blur` samples together (the length of its scratch rows).
BLUR_SEGMENT = 64


@numba.njit(inline="always", **VECTOR_KERNEL)
def _add_run(flat: np.ndarray, plane: int, w: int, start: int, scratch: np.ndarray, first: int,
             count: int) -> None:  # pragma: no cover - compiled
    """Add the bilinear samples of a run of segment pixels to their accumulators.

    Pixel ``first + q`` (``q < count``) samples the 2 x 2 cell whose top-left is at
    flat index ``start + q`` of each of the three planes of ``flat`` (``plane``
    values apart); ``scratch`` holds per segment pixel ``k`` its fractions
    ``fx = scratch[k]``, ``fy = scratch[S + k]`` and its accumulators
    ``scratch[(2 + ch) S + k]``, ``S`` = :data:`BLUR_SEGMENT`. Unsigned indices
    and one scratch array let the loop vectorise with contiguous loads.
    """
    one, seg = np.uint64(1), np.uint64(BLUR_SEGMENT)
    down, c1 = np.uint64(w), np.uint64(plane)
    c2 = c1 + c1
    base, at = np.uint64(start), np.uint64(first)
    for q in range(count):
        i, k = base + np.uint64(q), at + np.uint64(q)
        fx, fy = scratch[k], scratch[k + seg]
        for ch_offset, acc in ((np.uint64(0), np.uint64(2)), (c1, np.uint64(3)),
                               (c2, np.uint64(4))):
            j = i + ch_offset
            top = flat[j] + fx * (flat[j + one] - flat[j])
            bottom = flat[j + down] + fx * (flat[j + down + one] - flat[j + down])
            scratch[k + acc * seg] += top + fy * (bottom - top)


@numba.njit(**VECTOR_KERNEL)
def _blur_kernel(rate: np.ndarray, flow: np.ndarray, offsets: np.ndarray,
                 out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Average of bilinear samples of ``rate`` at ``p + s flow(p)``, ``s`` in ``offsets``.

    ``rate`` (3, H, W) C-contiguous, H, W >= 2. Coordinates are clamped to
    ``[0, W - 1] x [0, H - 1]`` (``BORDER_REPLICATE``); the cell of a sample at
    ``(x, y)`` is ``(min(floor(x), W - 2), min(floor(y), H - 2))``. Row by row, in
    segments of :data:`BLUR_SEGMENT` pixels, each sample offset first computes
    the fractions and the cell offset (cell index minus pixel index) of every
    pixel, then splits the segment into runs of equal offset, each read from
    contiguous memory (:func:`_add_run`); in a smooth flow a segment is one run or
    two.
    """
    _, h, w = rate.shape
    plane = h * w
    flat = rate.ravel()
    zero = np.float32(0.0)
    wm1, hm1 = np.float32(w - 1), np.float32(h - 1)
    xmax, ymax, iw = np.int32(w - 2), np.int32(h - 2), np.int32(w)
    inv = np.float32(1.0 / offsets.size)
    seg = BLUR_SEGMENT
    scratch = np.zeros(5 * seg, np.float32)  # fx, fy, three accumulators
    rel = np.zeros(seg, np.int32)  # cell index minus segment pixel index
    steps = np.arange(seg).astype(np.int32)
    cols = steps.astype(np.float32)
    for r in range(h):
        fr = np.float32(r)
        for c0 in range(0, w, seg):
            n = min(seg, w - c0)
            du, dv = flow[0, r, c0:c0 + n], flow[1, r, c0:c0 + n]
            fc0 = np.float32(c0)
            scratch[2 * seg:] = 0.0
            for i in range(offsets.size):
                s = offsets[i]
                for k in range(n):
                    x = min(max((fc0 + cols[k]) + s * du[k], zero), wm1)
                    y = min(max(fr + s * dv[k], zero), hm1)
                    ix, iy = min(np.int32(x), xmax), min(np.int32(y), ymax)
                    scratch[k] = x - np.float32(ix)
                    scratch[seg + k] = y - np.float32(iy)
                    rel[k] = iy * iw + ix - steps[k]
                same = True
                for k in range(n):
                    same &= rel[k] == rel[0]
                if same:
                    _add_run(flat, plane, w, rel[0], scratch, 0, n)
                    continue
                k0 = 0
                for k in range(1, n + 1):
                    if k == n or rel[k] != rel[k0]:
                        _add_run(flat, plane, w, rel[k0] + k0, scratch, k0, k - k0)
                        k0 = k
            o0, o1, o2 = out[0, r, c0:c0 + n], out[1, r, c0:c0 + n], out[2, r, c0:c0 + n]
            for k in range(n):
                o0[k] = scratch[2 * seg + k] * inv
                o1[k] = scratch[3 * seg + k] * inv
                o2[k] = scratch[4 * seg + k] * inv


@numba.njit(**VECTOR_KERNEL)
def _longest_squared(flow: np.ndarray) -> np.float32:  # pragma: no cover - compiled
    """Largest ``du^2 + dv^2`` of a (2, H, W) flow."""
    best = np.float32(0.0)
    du, dv = flow[0], flow[1]
    for r in range(du.shape[0]):
        for c in range(du.shape[1]):
            best = max(best, du[r, c] * du[r, c] + dv[r, c] * dv[r, c])
    return best


def motion_blur(rate: np.ndarray, flow: np.ndarray, max_samples: int) -> tuple[np.ndarray, int]:
    """Average ``rate`` along each pixel's exposure path.

    Parameters
    ----------
    rate : (3, H, W) float32
    flow : (2, H, W) float32
        Exposure displacement from :func:`exposure_flow`, pixels.
    max_samples : int
        Cap on the number of samples along the path (>= 2).

    Returns
    -------
    (blurred (3, H, W) float32, samples used)
        ``N = min(max(2, ceil(L) + 1), max_samples)`` bilinear samples at ``p + s f(p)``,
        ``s`` evenly spaced in ``[-1/2, 1/2]``, ``L`` the longest path (pixels), the
        image border replicated (coordinates clamped to the image). With one sample
        (``L < 1/2``) the input is returned. One compiled pass (numba).
    """
    flow = np.ascontiguousarray(flow, dtype=np.float32)
    longest = math.sqrt(float(_longest_squared(flow))) if flow.size else 0.0
    if longest < 0.5:
        return rate, 1
    samples = int(min(max(2, math.ceil(longest) + 1), max_samples))
    src = np.ascontiguousarray(rate, dtype=np.float32)
    h, w = src.shape[1:]
    if h < 2 or w < 2:  # the kernel reads 2 x 2 cells: replicate a 1-pixel image edge
        src = np.pad(src, ((0, 0), (0, int(h < 2)), (0, int(w < 2))), mode="edge")
        flow = np.pad(flow, ((0, 0), (0, int(h < 2)), (0, int(w < 2))), mode="edge")
    out = np.empty_like(src)
    _blur_kernel(src, flow, np.linspace(-0.5, 0.5, samples, dtype=np.float32), out)
    return out[:, :h, :w], samples


@dataclass(frozen=True)
class NightCameraConfig:
    """Everything the night camera needs besides the world: sensor, sky, numerics, ISP.

    Parameters
    ----------
    sensor : SensorConfig
    environment : Environment
    lighting : LightingConfig
    isp : IspConfig
        Processing after the read-out (:mod:`sim.isp`); the default is the identity
        (the sensor's frame), :meth:`preset` takes the same-named ISP preset.
    """

    sensor: SensorConfig = field(default_factory=lambda: sensor_preset("urban_night"))
    environment: Environment = field(default_factory=lambda: environment_preset("urban_night"))
    lighting: LightingConfig = field(default_factory=LightingConfig)
    isp: IspConfig = field(default_factory=IspConfig)

    @classmethod
    def preset(cls, name: str) -> NightCameraConfig:
        """Sensor, environment and ISP presets of the same name (``day``, ``dusk``, ...)."""
        return cls(sensor=sensor_preset(name), environment=environment_preset(name),
                   isp=isp_preset(name))


@dataclass(frozen=True)
class ExposureMotion:
    """Motion during the exposure, for motion blur.

    Parameters
    ----------
    camera_velocity : (3,) float
        Camera linear velocity, world frame, m/s.
    camera_angular_velocity : (3,) float
        Camera angular velocity, world frame, rad/s.
    moving : tuple of (mask, velocity)
        Pixels ``mask`` (H, W) bool of a body moving with world velocity
        ``velocity`` (3,) m/s (translation only).
    """

    camera_velocity: np.ndarray
    camera_angular_velocity: np.ndarray
    moving: tuple[tuple[np.ndarray, np.ndarray], ...] = ()


@dataclass(frozen=True)
class CapturedFrame:
    """Output of :meth:`NightCamera.capture`.

    Attributes
    ----------
    image : (H, W, 3) uint8
        The delivered RGB frame: :attr:`sensor_image` after the ISP.
    sensor_image : (H, W, 3) uint8
        The sensor's tone-mapped RGB before the ISP (the physics, for tests and
        analysis; the same array as ``image`` when the ISP is the identity).
    raw : (3, H, W) uint16
        ADC codes per channel plane, black level included.
    rate : (3, H, W) float32
        Noise-free electron rate after blur (e-/s), for analysis.
    lux : (3, H, W) float32
        Illuminance on the surfaces (before blur), lux per channel.
    metadata : dict
        Per-frame values: exposure, gain, conversion gain, blur samples, sources in
        view, ISP parameters (``isp``).
    """

    image: np.ndarray
    sensor_image: np.ndarray
    raw: np.ndarray
    rate: np.ndarray
    lux: np.ndarray
    metadata: dict[str, object]


class NightCamera:
    """Lighting + sensor for one camera: buffers and lights in, an 8-bit frame out.

    Parameters
    ----------
    config : NightCameraConfig
    intrinsics : Intrinsics
    seed : int
        Seeds the sensor's fixed pattern and temporal noise.
    frame_period_s : float or None
        Frame period, seconds: bounds the exposure (:class:`sim.sensor.Sensor`).
    """

    def __init__(self, config: NightCameraConfig, intrinsics: Intrinsics, seed: int,
                 frame_period_s: float | None = None) -> None:
        self.config = config
        self.intrinsics = intrinsics
        self.sensor = Sensor(config.sensor, (intrinsics.height, intrinsics.width), seed,
                             frame_period_s)
        self.isp = Isp(config.isp)
        self._noise_floor_lux = self._noise_equivalent_lux()

    def _noise_equivalent_lux(self) -> float:
        sensor = self.config.sensor
        sigma_e = math.hypot(sensor.read_noise_e, sensor.row_noise_e)
        longest_s = max(sensor.exposure_s, sensor.exposure_max_s)
        gain = float(self.sensor.pattern.prnu_gain.max())
        # A white surface under E lux: rate = E k / pi e-/s on axis (vignetting <= 1).
        per_lux = sensor.electrons_per_second_per_nit() / math.pi * longest_s * max(gain, 1.0)
        return self.config.lighting.cull_noise_fraction * sigma_e / per_lux

    def noise_floor_lux(self) -> float:
        """Illuminance below which a light is culled on a tile in :meth:`capture`, lux.

        ``cull_noise_fraction * sqrt(read_noise_e^2 + row_noise_e^2)`` electrons
        on a white (albedo 1) pixel with the largest PRNU gain of this sensor,
        on axis, over the longest exposure (``max(exposure_s, exposure_max_s)``),
        converted to lux: an upper bound on the signal a culled light would add
        to any pixel at any exposure the sensor can choose.
        """
        return self._noise_floor_lux

    def reset(self, seed: int) -> None:
        """Restart temporal noise, auto-exposure and the ISP's temporal filter.

        The fixed pattern stays: same sensor.
        """
        self.sensor.reset(seed)
        self.isp.reset()

    def describe(self) -> dict[str, object]:
        """Every static parameter (sensor, environment, lighting, intrinsics), JSON-ready."""
        intr = self.intrinsics
        return {
            "sensor": self.config.sensor.to_dict(),
            "environment": self.config.environment.to_dict(),
            "lighting": asdict(self.config.lighting),
            "isp": self.config.isp.to_dict(),
            "intrinsics": {"width": intr.width, "height": intr.height, "hfov_rad": intr.hfov_rad,
                           "fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy},
            "sensor_seed": self.sensor.seed,
        }

    def capture(
        self,
        albedo: np.ndarray,
        geometry: SurfaceGeometry,
        depth_m: np.ndarray,
        pose: CameraPose,
        lights: list[LocalLight] | tuple[LocalLight, ...],
        environment: Environment | None = None,
        motion: ExposureMotion | None = None,
        emission: np.ndarray | None = None,
    ) -> CapturedFrame:
        """Light the scene, expose and read out one frame.

        Parameters
        ----------
        albedo : (3, H, W) float32
            Albedo planes (see :attr:`sim.render.RenderBuffers.albedo`).
        geometry : SurfaceGeometry
            From :func:`sim.render.surface_geometry` of ``depth_m``.
        depth_m : (H, W) float32
            Metric depth (for the visibility of light sources).
        pose : CameraPose
        lights : sequence of PointLight or SpotLight (world frame)
        environment : Environment or None
            Sky light of this frame; None uses ``config.environment``.
        motion : ExposureMotion or None
            Motion during the exposure; None for a still camera and scene.
        emission : (3, H, W) float32 or None
            Luminance of emissive surfaces, cd/m^2 per channel
            (:attr:`sim.render.RenderBuffers.emission`, :func:`add_emission`); None: none.
        """
        cfg = self.config
        sensor_cfg = cfg.sensor
        env = cfg.environment if environment is None else environment
        lux = illuminance(geometry, pose, self.intrinsics, lights, env, cfg.lighting,
                          self._noise_floor_lux)
        rate = electron_rate(albedo, lux, geometry.sky, env, self.intrinsics, sensor_cfg)
        in_view = splat_emitters(rate, depth_m, pose, self.intrinsics, lights, sensor_cfg,
                                 cfg.lighting)
        if emission is not None:
            add_emission(rate, emission, self.intrinsics, sensor_cfg, cfg.lighting)
        exposure = self.sensor.next_exposure(rate)
        samples = 1
        if sensor_cfg.motion_blur and motion is not None:
            rot = pose.rotation.T
            point_velocity = None
            if motion.moving:
                point_velocity = np.zeros_like(geometry.position)
                for mask, velocity in motion.moving:
                    v_cam = rot @ np.asarray(velocity, dtype=np.float64)
                    point_velocity[:, mask] = v_cam.astype(np.float32)[:, None]
            flow = exposure_flow(geometry, self.intrinsics, exposure.exposure_s,
                                 rot @ np.asarray(motion.camera_velocity, dtype=np.float64),
                                 rot @ np.asarray(motion.camera_angular_velocity,
                                                  dtype=np.float64),
                                 point_velocity)
            rate, samples = motion_blur(rate, flow, sensor_cfg.motion_blur_max_samples)
        raw, sensor_image = self.sensor.read_out(rate)
        image, isp_metadata = self.isp.process(sensor_image)
        metadata: dict[str, object] = {
            "exposure_s": exposure.exposure_s,
            "gain": exposure.gain,
            "dn_per_electron": sensor_cfg.dn_per_electron(exposure.gain),
            "blur_samples": samples,
            "light_sources_in_view": in_view,
            "lights": len(lights),
            "mean_surface_lux": float(lux[1][~geometry.sky].mean()) if not geometry.sky.all()
            else 0.0,
            **isp_metadata,
        }
        return CapturedFrame(image=image, sensor_image=sensor_image, raw=raw, rate=rate, lux=lux,
                             metadata=metadata)
