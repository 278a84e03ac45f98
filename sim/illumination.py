"""Lighting of the night camera: the sky presets and the illuminance on every surface.

PyBullet renders with a single directional light, so the camera renders the unlit base
colour (albedo), the depth buffer and the segmentation, and the night camera
(:mod:`sim.nightcam`) lights the scene itself, in photometric units. This module holds
the sky (:class:`Environment`, :data:`ENVIRONMENT_PRESETS`), the numerical settings
(:class:`LightingConfig`) and the two lighting steps:

* Illuminance (:func:`illuminance`), lux, per colour channel, at every surface
  point (positions and normals from :func:`sim.render.surface_geometry`), summed over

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
* Radiometry (:func:`electron_rate`): a Lambertian surface of albedo ``rho`` under
  ``E`` lux has luminance ``rho E / pi`` cd/m^2; sky pixels have the
  environment's sky luminance. The sensor converts luminance to a photo-electron
  rate with :meth:`sim.sensor.SensorConfig.electrons_per_second_per_nit` times the
  ``cos^k`` vignetting map (:func:`vignetting_map`).

Cost notes: lights are culled per 16x16-pixel tile (a tile is skipped for a light
when it lies outside the spot cone or when the light's upper-bound illuminance on
the tile is below ``LightingConfig.cull_lux``, below ``cull_fraction`` of the light
already there, or, in :meth:`sim.nightcam.NightCamera.capture`, below the sensor's
noise-equivalent illuminance :meth:`sim.nightcam.NightCamera.noise_floor_lux`) and
evaluated only on the surviving tiles, by one compiled (numba) pass over each tile that
sums the ambient, celestial and surviving local lights pixel by pixel.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import lru_cache

import numba
import numpy as np

from adtrack.errors import InvalidType, InvalidValue
from adtrack.fields import check_argument, check_fields, required, spec
from sim.camera import CameraPose, Intrinsics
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
from sim.sensor import SensorConfig

TILE = 16


@dataclass(frozen=True)
class Environment:
    """Light from the sky: ambient, sky luminance and celestial sources."""

    ambient: AmbientLight = required("Sky/moon hemisphere ambient.")
    sky_luminance_cd_m2: float = required("Luminance of the visible sky (pixels with no "
                                          "geometry).", unit="cd/m^2", low=0.0)
    sky_colour: Vec3 = spec(WHITE, "Colour weights of the sky (linear RGB), normalised to "
                                   "sum 1.", low=0.0)
    celestial: tuple[DirectionalLight, ...] = spec((), "Sun or moon as parallel light (no "
                                                       "shadows).")

    def __post_init__(self) -> None:
        check_fields(self)
        # Normalise the colour through the same rule as the lights' colours.
        object.__setattr__(self, "sky_colour", AmbientLight(1.0, self.sky_colour).colour)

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
        raise InvalidValue(f"unknown environment preset {name!r}; known: "
                         f"{sorted(ENVIRONMENT_PRESETS)}")
    return ENVIRONMENT_PRESETS[name]


@dataclass(frozen=True)
class LightingConfig:
    """Numerical settings of the lighting model.

    Lights are evaluated on 16x16-pixel tiles in decreasing intensity; the tile minima
    behind ``cull_fraction`` are refreshed each time the intensity has fallen tenfold,
    so a culled light adds less than ``cull_fraction`` of what is already there.
    ``cull_noise_fraction`` applies in :class:`NightCamera` (see
    :meth:`NightCamera.noise_floor_lux`): the smallest temporal noise is
    ``sqrt(read_noise_e^2 + row_noise_e^2)`` electrons on a white pixel (albedo 1, no
    vignetting, the largest PRNU gain) at the longest possible exposure.

    ``glare_sigma_deg`` is the lens's veiling-glare spread (scatter in the elements and
    at the barrel), a property of the lens measured in angle (ISO 9358 measures
    veiling glare as a function of field angle), so its size in pixels follows the
    focal length: ``sigma_px = fx * radians(glare_sigma_deg)``
    (:meth:`glare_sigma_for`). The default 0.5 deg is 2.0 px at 320x240 with a 70 deg
    lens and 4.0 px at 640x480. The diffraction core (Airy radius ``1.22 lambda N`` =
    1.1 um at f/1.6, 555 nm) is well inside a 2.9 um pixel and is not modelled.
    """

    cull_lux: float = spec(1e-4, "A light is skipped on a tile where its upper-bound "
                                 "illuminance is below this.", unit="lx", low=0.0)
    cull_fraction: float = spec(0.01, "... or below this fraction of the tile's smallest "
                                      "illuminance from the ambient, celestial and brighter "
                                      "local lights.", low=0.0, high=1.0, high_open=True)
    cull_noise_fraction: float = spec(0.05, "... or where it would add less than this "
                                            "fraction of the sensor's smallest temporal noise "
                                            "to a white pixel.", low=0.0, high=1.0,
                                      high_open=True)
    min_distance_m: float = spec(0.05, "Floor of the light-to-surface distances.", unit="m",
                                 low=0.0, low_open=True)
    glare_fraction: float = spec(0.03, "Fraction of a visible light source's flux (point "
                                       "sources and emissive surfaces) spread as a halo "
                                       "(veiling glare of headlights and lamps).", low=0.0,
                                 high=1.0, high_open=True)
    glare_sigma_deg: float = spec(0.5, "Standard deviation of the glare halo as a field angle "
                                       "(the lens's veiling-glare spread; fx * radians(this) "
                                       "px).", unit="deg", low=0.0, high=10.0, low_open=True)
    glare_sigma_px: float | None = spec(None, "Standard deviation of the glare halo; null: "
                                              "from glare_sigma_deg and the lens.", unit="px",
                                        low=0.0, high=50.0, low_open=True)

    def __post_init__(self) -> None:
        check_fields(self)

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
class CameraLight:
    """A local light in the camera optical frame (:func:`camera_light`).

    Attributes
    ----------
    position : (3,) float64
        Optical-frame position (x right, y down, z forward), metres.
    intensity_cd : float
        Luminous intensity on the axis, candela.
    colour : Vec3
        The light's colour weights (sum 1).
    axis : (3,) float64 or None
        A spot's unit beam direction in the optical frame; None for a point light.
    cos_inner, cos_outer : float
        Cosines of a spot's full-intensity and cut-off half-angles; -1 for a point light.
    """

    position: np.ndarray
    intensity_cd: float
    colour: Vec3
    axis: np.ndarray | None
    cos_inner: float
    cos_outer: float


def camera_light(light: LocalLight, pose: CameraPose) -> CameraLight:
    """``light`` (a :class:`PointLight` or :class:`SpotLight`) seen from the camera at ``pose``.

    Raises
    ------
    TypeError
        When ``light`` is neither a point nor a spot light.
    """
    position = pose.world_to_camera(np.asarray(light.position))
    if isinstance(light, SpotLight):
        axis = np.asarray(light.direction) @ pose.rotation
        return CameraLight(position, light.intensity_cd, light.colour, axis,
                            math.cos(light.inner_angle_rad), math.cos(light.outer_angle_rad))
    if isinstance(light, PointLight):
        return CameraLight(position, light.intensity_cd, light.colour, None, -1.0, -1.0)
    raise InvalidType(f"lights must be PointLight or SpotLight, got {light!r}")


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
    cull_floor_lux = check_argument(cull_floor_lux, "illuminance.cull_floor_lux", unit="lx",
                                    low=0.0)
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
    cam_lights = sorted((camera_light(light, pose) for light in lights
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
