"""The sections of a scenario file: one frozen dataclass per YAML mapping.

Each field is a key, with its default, type, unit and allowed range written next to it
(:func:`adtrack.fields.spec`); :class:`scenarios.schema.Scenario` holds the
sections, and :func:`scenarios.schema.schema_reference` documents them. The few sections
that build a simulator object (the target motions) do so with ``build``. All are
re-exported by :mod:`scenarios.schema`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from adtrack.config import TrackerConfig
from adtrack.fields import like, meta_of, required, spec
from scenarios.schema_reader import no_overrides, section_values
from sim.camera import CameraConfig, GimbalConfig
from sim.isp import ISP_PRESETS, IspConfig
from sim.lights import WHITE
from sim.nightcam import (
    ENVIRONMENT_PRESETS,
    LightingConfig,
)
from sim.presets import PRESET_NAMES
from sim.sensor import SENSOR_PRESETS, SensorConfig
from sim.targets import TARGET_KINDS, EvasiveFlight, RoadMotion, WaypointMotion
from sim.wind import WindConfig
from sim.world import DroneStart, EmissiveConfig, LampConfig, LayoutConfig, WorldConfig


@dataclass(frozen=True)
class LayoutSection:
    """Overrides of the world preset's static scenery (``null`` keeps the preset's).

    ``trees`` and ``blocks`` keep upper bounds of their own, tighter than
    :class:`sim.layout.LayoutConfig`'s: they bound the work of building the scenery from a
    file.
    """

    layout_seed: int | None = like(LayoutConfig, "layout_seed", optional=True)
    bridge: bool | None = like(LayoutConfig, "bridge", optional=True)
    trees: int | None = spec(None, "Number of trees.", low=0, high=2000)
    blocks: tuple[int, int] | None = spec(None, "Urban layouts: blocks east-west and "
                                                "north-south.", low=1, high=12)
    window_lit_fraction: float | None = like(EmissiveConfig, "window_lit_fraction",
                                             optional=True)
    sign_fraction: float | None = like(EmissiveConfig, "sign_fraction", optional=True)
    strip_fraction: float | None = like(EmissiveConfig, "strip_fraction", optional=True)


@dataclass(frozen=True)
class WindSection:
    """Overrides of the world preset's wind (``null`` keeps the preset's)."""

    mean_mps: tuple[float, float, float] | None = like(WindConfig, "mean_mps", optional=True)
    gust_sigma_mps: tuple[float, float, float] | None = like(WindConfig, "gust_sigma_mps",
                                                             optional=True)


@dataclass(frozen=True)
class WorldSection:
    """Which world preset (``sim.presets``) and what to change in it."""

    preset: str = spec("urban_night", "World preset: layout, lamps, target, distractors, wind.",
                       choices=PRESET_NAMES)
    distractors: bool = spec(True, "Keep the preset's distractor cars and pedestrians.")
    physics_hz: int = like(WorldConfig, "physics_hz")
    layout: LayoutSection = field(default_factory=LayoutSection,
                                 metadata=meta_of("Scenery overrides."))
    wind: WindSection = field(default_factory=WindSection, metadata=meta_of("Wind overrides."))


@dataclass(frozen=True)
class LampsSection:
    """Overrides of the street lamps, ``sim.world.LampConfig`` (``null`` keeps the preset's).

    ``spacing_m`` keeps a range of its own, tighter than :class:`sim.lamps.LampConfig`'s:
    it bounds the number of lamps a file can ask for.
    """

    on: bool | None = like(LampConfig, "on", optional=True)
    intensity_cd: float | None = like(LampConfig, "intensity_cd", optional=True)
    spacing_m: float | None = spec(None, "Distance between lamps along a road.", unit="m",
                                   low=5.0, high=500.0)
    colour: tuple[float, float, float] | None = like(LampConfig, "colour", optional=True)
    flicker: str | None = like(LampConfig, "flicker", optional=True)
    mains_hz: int | None = like(LampConfig, "mains_hz", optional=True)
    modulation_depth: float | None = like(LampConfig, "modulation_depth", optional=True)
    mean_on_s: float | None = like(LampConfig, "mean_on_s", optional=True)
    mean_off_s: float | None = like(LampConfig, "mean_off_s", optional=True)
    dim_level: float | None = like(LampConfig, "dim_level", optional=True)
    flicker_fraction: float | None = like(LampConfig, "flicker_fraction", optional=True)
    flicker_lamps: tuple[int, ...] | None = like(LampConfig, "flicker_lamps", optional=True)


@dataclass(frozen=True)
class SpotlightSection:
    """A spotlight carried by the chasing drone, fixed to its body (it yaws with the drone)."""

    intensity_cd: float = spec(20000.0, "On-axis intensity.", unit="cd", low=0.0, high=1e6,
                               low_open=True)
    pitch_deg: float = spec(-35.0, "Elevation of the beam axis in the body frame (negative "
                                   "down).", unit="deg", low=-90.0, high=0.0)
    inner_angle_deg: float = spec(12.0, "Half-angle of the full-intensity core.", unit="deg",
                                  low=0.0, high=89.0)
    outer_angle_deg: float = spec(25.0, "Half-angle of the cut-off (>= inner).", unit="deg",
                                  low=0.0, high=89.0, low_open=True)
    colour: tuple[float, float, float] = spec(WHITE, "Colour weights (linear RGB).",
                                              low=0.0, high=1.0)
    offset_m: tuple[float, float, float] = spec((0.15, 0.0, -0.1), "Lamp position in the "
                                                "drone body frame (forward, left, up).",
                                                unit="m", low=-1.0, high=1.0)


@dataclass(frozen=True)
class LightingSection:
    """Sky, lamps, glare and the drone's spotlight."""

    preset: str | None = spec(None, "Sky preset (ambient, sky luminance, sun/moon); null: "
                                    "the one named like world.preset.",
                              choices=tuple(ENVIRONMENT_PRESETS))
    ambient_lux: float | None = spec(None, "Ambient illuminance on the ground (null: the "
                                           "sky preset's).", unit="lx", low=0.0, high=2e5)
    sky_luminance_cd_m2: float | None = spec(None, "Luminance of the visible sky (null: the "
                                                   "sky preset's).", unit="cd/m^2", low=0.0,
                                             high=1e5)
    glare_fraction: float = like(LightingConfig, "glare_fraction")
    glare_sigma_px: float | None = like(LightingConfig, "glare_sigma_px")
    glare_sigma_deg: float = like(LightingConfig, "glare_sigma_deg")
    lamps: LampsSection = field(default_factory=LampsSection,
                               metadata=meta_of("Street-lamp overrides."))
    spotlight: SpotlightSection | None = field(
        default=None, metadata=meta_of("Drone spotlight (null: none)."))


@dataclass(frozen=True)
class GimbalSection:
    """The stabilised pan/tilt gimbal of the camera."""

    initial_pitch_deg: float | None = spec(
        None, "Camera elevation at the start (negative down); null: aimed at the target's "
              "reference point from a relative drone start (-atan(height_m / distance_m)), "
              "-30 from an absolute one.", unit="deg", low=-90.0, high=30.0)
    max_rate_deg_s: float = spec(120.0, "Slew-rate limit of both axes.", unit="deg/s",
                                 low=0.0, high=720.0, low_open=True)
    stabilised: bool = like(GimbalConfig, "stabilised")


@dataclass(frozen=True)
class CameraSection:
    """The drone camera (``adtrack run --resolution WxH`` overrides the size)."""

    width: int = spec(320, "Image width.", unit="px", low=16, high=4096)
    height: int = spec(240, "Image height.", unit="px", low=16, high=4096)
    hfov_deg: float = spec(70.0, "Horizontal field of view.", unit="deg", low=1.0, high=170.0)
    fps: float = spec(25.0, "Camera frame rate.", unit="Hz", low=1.0, high=240.0)
    renderer: str = like(CameraConfig, "renderer")
    gimbal: GimbalSection = field(default_factory=GimbalSection, metadata=meta_of("Gimbal."))


@dataclass(frozen=True)
class SensorSection:
    """Sensor preset plus any ``sim.sensor.SensorConfig`` field as an override key."""

    EXTRA: ClassVar[type] = SensorConfig

    preset: str | None = spec(None, "Sensor preset (null: the one named like the sky preset).",
                              choices=tuple(SENSOR_PRESETS))
    overrides: Mapping[str, Any] = field(default_factory=no_overrides, metadata=meta_of(
        "Any SensorConfig field, e.g. gain_max: 32 (written next to preset, not under "
        "'overrides')."))


@dataclass(frozen=True)
class IspSection:
    """Camera ISP preset (``sim.isp``) plus any ``sim.isp.IspConfig`` field as an override key."""

    EXTRA: ClassVar[type] = IspConfig

    preset: str | None = spec(None, "ISP preset (null: the one named like the sensor preset).",
                              choices=tuple(ISP_PRESETS))
    overrides: Mapping[str, Any] = field(default_factory=no_overrides, metadata=meta_of(
        "Any IspConfig field, e.g. jpeg_quality: 60 or denoise: none (written next to "
        "preset, not under 'overrides')."))


@dataclass(frozen=True)
class DroneSection:
    """Where the chasing drone starts (relative to the target unless ``position`` is set)."""

    distance_m: float = like(DroneStart, "distance_m")
    height_m: float = like(DroneStart, "height_m")
    position: tuple[float, float, float] | None = like(
        DroneStart, "position", doc="Absolute start (east, north, up) instead; then yaw_deg is "
                                    "used.")
    yaw_deg: float = spec(0.0, "Heading for an absolute start, clockwise from north.",
                          unit="deg", low=-360.0, high=360.0)


@dataclass(frozen=True)
class RoadMotionSection:
    """Drive on the road graph (or walk on the pavement).

    The speeds keep an upper bound of their own, tighter than
    :class:`sim.targets.RoadMotion`'s: it bounds the road segments a step can cross.
    """

    TAG: ClassVar[str] = "road"

    cruise_speed_mps: float = spec(RoadMotion.cruise_speed_mps, "Speed on straight road.",
                                   unit="m/s", low=0.0, high=60.0, low_open=True)
    lane: str = like(RoadMotion, "lane")
    lateral_accel_mps2: float = like(RoadMotion, "lateral_accel_mps2")
    accel_mps2: float = like(RoadMotion, "accel_mps2")
    start_edge: int | None = like(RoadMotion, "start_edge", doc="Road (edge index) to start "
                                                                "on; null: random.")
    start_fraction: float | None = like(RoadMotion, "start_fraction", doc="Where along that "
                                        "road to start; null: random in [0.2, 0.8].")
    evade_radius_m: float = like(RoadMotion, "evade_radius_m")
    evade_speed_mps: float = spec(RoadMotion.evade_speed_mps, "Cruise speed while evading "
                                  "(>= cruise_speed_mps).", unit="m/s", low=0.0, high=60.0,
                                  low_open=True)

    def build(self) -> RoadMotion:
        """The simulator's motion spec."""
        return RoadMotion(**section_values(self))


@dataclass(frozen=True)
class WaypointMotionSection:
    """Follow a polyline of reference points with a speed at each.

    The points and speeds keep ranges of their own, tighter than
    :class:`sim.targets.WaypointMotion`'s: they bound the path length the world checks
    metre by metre and the laps a step can run.
    """

    TAG: ClassVar[str] = "waypoints"

    waypoints: tuple[tuple[float, float, float], ...] = required(
        "Reference points (east, north, up); at least 2.", unit="m", low=-2000.0, high=2000.0,
        min_items=2)
    speeds_mps: tuple[float, ...] = required("Speed at each waypoint.", unit="m/s", low=0.0,
                                              high=60.0, low_open=True, min_items=2)
    loop: bool = like(WaypointMotion, "loop")

    def build(self) -> WaypointMotion:
        """The simulator's motion spec."""
        return WaypointMotion(**section_values(self))


@dataclass(frozen=True)
class EvasiveFlightSection:
    """Free 3-D flight for a drone target, evading the chaser."""

    TAG: ClassVar[str] = "evasive_flight"

    start: tuple[float, float, float] | None = like(
        EvasiveFlight, "start", doc="Start position (box centre; east, north, up); null: a "
                                    "random free point in the area.")
    cruise_speed_mps: float = like(EvasiveFlight, "cruise_speed_mps")
    evade_speed_mps: float = like(EvasiveFlight, "evade_speed_mps")
    evade_radius_m: float = like(EvasiveFlight, "evade_radius_m")
    max_accel_mps2: float = like(EvasiveFlight, "max_accel_mps2")
    altitude_m: tuple[float, float] = like(EvasiveFlight, "altitude_m")
    jink_angle_deg: float = spec(math.degrees(EvasiveFlight.jink_angle_rad), "Heading offset "
                                 "of the jinks while evading.", unit="deg", low=0.0, high=180.0)
    jink_interval_s: float = like(EvasiveFlight, "jink_interval_s")
    wander_rate: float = like(EvasiveFlight, "wander_rate")
    area_half_m: float = like(EvasiveFlight, "area_half_m")

    def build(self) -> EvasiveFlight:
        """The simulator's motion spec."""
        values = section_values(self)
        values["jink_angle_rad"] = math.radians(values.pop("jink_angle_deg"))
        return EvasiveFlight(**values)


MotionSection = RoadMotionSection | WaypointMotionSection | EvasiveFlightSection


@dataclass(frozen=True)
class TargetSection:
    """A target (``targets[0]``) or an extra distractor (``targets[1:]``)."""

    kind: str = spec("car", "What it is.", choices=TARGET_KINDS)
    name: str = spec("", "Name in metadata and errors (empty: the kind).")
    colour: tuple[float, float, float] | None = spec(
        None, "Main albedo (linear RGB); null: the standard target's.", low=0.0, high=1.0)
    lights_on: bool | None = spec(None, "Headlights / navigation lights; null: as in the "
                                        "world preset.")
    motion: MotionSection | None = field(default=None, metadata=meta_of(
        "Motion model, selected by its 'type' key; null: the standard motion of the kind."))


@dataclass(frozen=True)
class TrackerSection:
    """Tracker spec plus, for a preset, any ``adtrack.config.TrackerConfig`` field as a key.

    A tracker that is not a preset takes its factory's keyword arguments in ``options``.
    """

    EXTRA: ClassVar[type] = TrackerConfig

    preset: str = spec("adtrack", "Tracker spec: a preset, a built-in adapter (cv2_mil, dlib, "
                                  "static), module:factory or an installed plugin's name "
                                  "(docs/trackers.md); adtrack run --tracker overrides it.")
    options: Mapping[str, Any] = field(default_factory=no_overrides, metadata=meta_of(
        "Keyword arguments of a non-preset tracker's factory (module:factory or plugin)."))
    overrides: Mapping[str, Any] = field(default_factory=no_overrides, metadata=meta_of(
        "Any TrackerConfig field, e.g. learning_rate: 0.02 (written next to preset; presets "
        "only)."))


@dataclass(frozen=True)
class SuccessSection:
    """Pass/fail criteria of a run (reported in metrics.json under ``success``)."""

    min_lock_fraction: float = spec(0.5, "Least fraction of frames with IoU >= 0.3.", low=0.0,
                                    high=1.0)
    min_mean_iou: float = spec(0.0, "Least mean IoU over the frames.", low=0.0, high=1.0)
    max_first_loss_s: float | None = spec(None, "Latest allowed first loss of the target "
                                                "(null: no limit).", unit="s", low=0.0)


#: Outcomes a regression expectation can describe.
OUTCOMES = ("holds", "fails")


@dataclass(frozen=True)
class OcclusionSection:
    """What a tracker must do when the target is hidden (a loss with hidden frames)."""

    min_hidden_s: float = spec(0.5, "A ground-truth loss is an occlusion when the target has "
                                    "no visible pixel for at least this long in it; the run "
                                    "must have at least one.", unit="s", low=0.0,
                               low_open=True)
    flagged: bool = spec(True, "Status uncertain or lost on at least one frame of every "
                               "occlusion.")
    max_recovery_s: float | None = spec(None, "Lock (IoU >= 0.3) regained within this long "
                                              "after the target is visible again, in every "
                                              "occlusion (null: not checked).", unit="s",
                                        low=0.0)


@dataclass(frozen=True)
class ExpectationSection:
    """Expected outcome of one tracker in the regression runs (null bounds are not checked)."""

    tracker: str = required("Tracker spec the expectation is about (a preset, an adapter, "
                             "module:factory or a plugin; docs/trackers.md).")
    outcome: str = spec("holds", "holds: the tracker keeps the target (bounds min_lock_fraction, "
                                 "max_longest_loss_s, occlusion); fails: a weaker tracker is "
                                 "expected to lose it (bounds max_lock_fraction, "
                                 "min_longest_loss_s).", choices=OUTCOMES)
    min_lock_fraction: float | None = spec(None, "Least fraction of frames with IoU >= 0.3.",
                                           low=0.0, high=1.0)
    max_longest_loss_s: float | None = spec(None, "Longest allowed ground-truth loss (IoU < 0.1 "
                                                  "for >= 0.5 s).", unit="s", low=0.0)
    occlusion: OcclusionSection | None = field(default=None, metadata=meta_of(
        "Occlusion checks (null: none)."))
    max_lock_fraction: float | None = spec(None, "Most fraction of frames with IoU >= 0.3.",
                                           low=0.0, high=1.0)
    min_longest_loss_s: float | None = spec(None, "Least duration of the longest ground-truth "
                                                  "loss.", unit="s", low=0.0)

    #: Bounds each outcome may use.
    BOUNDS: ClassVar[dict[str, tuple[str, ...]]] = {
        "holds": ("min_lock_fraction", "max_longest_loss_s", "occlusion"),
        "fails": ("max_lock_fraction", "min_longest_loss_s"),
    }


@dataclass(frozen=True)
class RegressionSection:
    """Runs of the regression suite (pytest -m regression, see docs/regression.md)."""

    resolution: tuple[int, int] = spec((160, 120), "Camera (width, height) of the suite's runs.",
                                       unit="px", low=16, high=4096)
    duration_s: float = spec(10.0, "Simulated duration of the suite's runs.", unit="s", low=0.0,
                             high=3600.0, low_open=True)
    seeds: tuple[int, ...] = spec((0,), "Episode seeds; every expectation is run with each.",
                                  low=0, min_items=1)
    expect: tuple[ExpectationSection, ...] = spec((), "One expected outcome per tracker (closed "
                                                      "loop, IBVS controller); empty: the "
                                                      "scenario is not in the suite.")
