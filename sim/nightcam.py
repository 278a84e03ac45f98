"""Night camera: albedo + depth + lights -> photo-electron rate per pixel -> 8-bit frame.

PyBullet renders with a single directional light, so the camera renders the
unlit base colour (albedo), the depth buffer and the segmentation, and
:class:`NightCamera` lights the scene itself, in photometric units, in these steps:

1. Geometry (:func:`sim.render.surface_geometry`): per-pixel position in the camera optical
   frame (x right, y down, z forward, metres) from the metric depth and the
   pinhole rays, and the surface normal from one-sided finite differences of
   those positions (the side with the smaller depth step, so normals stay clean
   at occlusion edges).
2. Illuminance (:func:`sim.illumination.illuminance`), lux, per colour channel, at every
   surface point from the ambient, celestial, point and spot lights, culled per tile.
3. Radiometry (:func:`sim.illumination.electron_rate`): luminance of the Lambertian
   surfaces and the sky to a photo-electron rate with vignetting.
4. Light sources in view and emissive surfaces, with veiling glare
   (:func:`sim.glare.splat_emitters`, :func:`sim.glare.add_emission`).
5. Motion blur (:func:`sim.blur.exposure_flow`, :func:`sim.blur.motion_blur`).
6. The sensor (:mod:`sim.sensor`) turns the rate image into noisy raw DN and 8-bit RGB,
   and the ISP (:mod:`sim.isp`) processes it.

The sky presets, lighting, glare and blur live in :mod:`sim.illumination`,
:mod:`sim.glare` and :mod:`sim.blur`; their public names stay importable from here.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from adtrack.fields import check_fields, spec_factory
from sim.blur import BLUR_SEGMENT, exposure_flow, motion_blur
from sim.camera import CameraPose, Intrinsics
from sim.glare import add_emission, splat_emitters
from sim.illumination import (
    ENVIRONMENT_PRESETS,
    TILE,
    Environment,
    LightingConfig,
    electron_rate,
    environment_preset,
    illuminance,
    vignetting_map,
)
from sim.isp import Isp, IspConfig, isp_preset
from sim.lights import LocalLight
from sim.render import SurfaceGeometry
from sim.sensor import Sensor, SensorConfig, sensor_preset

#: The camera's own names and those it re-exports from the modules it was split into
#: (:mod:`sim.illumination`, :mod:`sim.glare`, :mod:`sim.blur`), which stay importable
#: from here.
__all__ = [
    "BLUR_SEGMENT", "ENVIRONMENT_PRESETS", "TILE", "CapturedFrame", "Environment",
    "ExposureMotion", "LightingConfig", "NightCamera", "NightCameraConfig", "add_emission",
    "electron_rate", "environment_preset", "exposure_flow", "illuminance", "motion_blur",
    "splat_emitters", "vignetting_map",
]


@dataclass(frozen=True)
class NightCameraConfig:
    """Everything the night camera needs besides the world: sensor, sky, numerics, ISP."""

    sensor: SensorConfig = spec_factory(lambda: sensor_preset("urban_night"),
                                        "Optics, sensor, ADC and auto-exposure.")
    environment: Environment = spec_factory(lambda: environment_preset("urban_night"),
                                            "Sky light: ambient, sky luminance, sun or moon.")
    lighting: LightingConfig = spec_factory(LightingConfig, "Numerics of the lighting model "
                                                            "and the glare.")
    isp: IspConfig = spec_factory(IspConfig, "Processing after the read-out (sim.isp); the "
                                             "default is the identity (the sensor's frame), "
                                             "preset() takes the same-named ISP preset.")

    def __post_init__(self) -> None:
        check_fields(self)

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
