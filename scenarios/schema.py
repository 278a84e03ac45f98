"""Scenario files: a YAML schema with defaults, validated into frozen dataclasses.

A scenario file (``scenarios/<name>.yaml`` for the built-in ones) is a YAML
mapping read with ``yaml.safe_load``. Every key has a default except
``description``; the sections mirror the simulator's configuration classes and
:meth:`Scenario.world_config`, :meth:`Scenario.camera_config` and
:meth:`Scenario.night_camera_config` build those classes. The full list of keys
with types, defaults, allowed values and units is ``docs/scenarios.md``
(generated from this module by :func:`schema_reference`).

Units: metres, seconds, m/s, lux, candela, pixels; angles in the files are in
**degrees** (keys ending ``_deg``) and converted to radians for the simulator.

Errors: any unknown key, wrong type or out-of-range value raises
:class:`ScenarioError` (a ``ValueError``) whose message names the file, the key
path (``targets[0].motion.cruise_speed_mps``) and the allowed values; the
offending value is shown as a bounded excerpt (:data:`MAX_EXCERPT_CHARS`).

Bounds: a scenario is a small document, and the loader refuses, with a
:class:`ScenarioError` naming the file, before doing any work proportional to a
hostile input: a file larger than :data:`MAX_FILE_BYTES` (checked before
parsing), a document nested deeper than :data:`MAX_DEPTH` levels, one whose
values, with every YAML alias expanded, count more than :data:`MAX_NODES` (an
"alias bomb": a few hundred bytes that expand to billions of values), a value
that contains itself (a recursive alias), a mapping with the same key twice (both
lines named) and a file that is not UTF-8. The YAML is read with a
``yaml.SafeLoader`` subclass: tags such as ``!!python/object`` run no code, they
are errors.
"""

from __future__ import annotations

import dataclasses
import json
import math
import reprlib
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar

import yaml

import adtrack
from adtrack.config import TrackerConfig
from adtrack.interface import check_spec
from envs.loop import LoopConfig
from envs.mavlink import BridgeConfig
from envs.servo import ServoConfig
from scenarios import DEFAULT_SCENARIO
from sim.camera import CameraConfig, GimbalConfig
from sim.isp import ISP_PRESETS, IspConfig, isp_preset
from sim.lights import WHITE, SpotLight
from sim.nightcam import (
    ENVIRONMENT_PRESETS,
    Environment,
    LightingConfig,
    NightCameraConfig,
    environment_preset,
)
from sim.presets import PRESET_NAMES, TARGETS, world_config
from sim.sensor import SENSOR_PRESETS, SensorConfig, sensor_preset
from sim.session import SessionConfig
from sim.targets import TARGET_KINDS, EvasiveFlight, RoadMotion, TargetSpec, WaypointMotion
from sim.world import FLICKER_MODES, DroneStart, EmissiveConfig, LampConfig, WorldConfig

#: Package holding the built-in scenario files.
_PACKAGE = "scenarios"
#: Largest scenario file read, bytes (refused before parsing). The built-in files are
#: under 5 KiB; PyYAML's pure-Python parser reads about 100 KiB/s, so this bounds the
#: parse to a few seconds.
MAX_FILE_BYTES = 256 * 1024
#: Deepest nesting of mappings and lists, counting the document as level 1 (the
#: schema's deepest key, ``targets[i].motion.waypoints[j][k]``, is at level 6).
MAX_DEPTH = 32
#: Most values (mappings, lists and scalars) in a document with every alias expanded.
MAX_NODES = 100_000
#: Longest excerpt of an offending value in an error message, characters.
MAX_EXCERPT_CHARS = 120


class ScenarioError(ValueError):
    """A scenario file that does not match the schema.

    Attributes
    ----------
    source : str
        The file (or ``"<mapping>"`` for an in-memory mapping).
    path : str
        Key path of the offending value, e.g. ``targets[0].motion.cruise_speed_mps``
        (empty for the whole document).
    problem : str
        What is wrong.
    allowed : str
        The allowed values or keys.
    """

    def __init__(self, source: str, path: str, problem: str, allowed: str) -> None:
        self.source = source
        self.path = path
        self.problem = problem
        self.allowed = allowed
        where = f"{source}: {path}" if path else source
        super().__init__(f"{where}: {problem}; allowed: {allowed}")


# ----------------------------------------------------------------------------- field metadata


def _meta_of(doc: str, *, unit: str = "", low: float | None = None, high: float | None = None,
             low_open: bool = False, high_open: bool = False,
             choices: tuple[str, ...] | None = None, min_items: int = 0) -> dict[str, Any]:
    """Field metadata: documentation and the allowed range or choices.

    ``low``/``high`` bound every number in the value (scalars and vector elements);
    ``choices`` lists the allowed strings; ``min_items`` is the least list length.
    """
    return {"doc": doc, "unit": unit, "low": low, "high": high, "low_open": low_open,
            "high_open": high_open, "choices": choices, "min_items": min_items}


def _key(default: Any, doc: str, **limits: Any) -> Any:
    """A schema field with a hashable default (scalar, tuple or None); see :func:`_meta_of`."""
    return field(default=default, metadata=_meta_of(doc, **limits))


def _required(doc: str, **limits: Any) -> Any:
    """A schema field without a default."""
    return field(metadata=_meta_of(doc, **limits))


def _no_overrides() -> Mapping[str, Any]:
    return MappingProxyType({})


_REQUIRED = dataclasses.MISSING
#: ``world.layout`` keys that override ``sim.world.EmissiveConfig`` fields.
_EMISSIVE_KEYS = ("window_lit_fraction", "sign_fraction", "strip_fraction")


# ----------------------------------------------------------------------------- sections


@dataclass(frozen=True)
class LayoutSection:
    """Overrides of the world preset's static scenery (``null`` keeps the preset's)."""

    layout_seed: int | None = _key(None, "Seed of the scenery (buildings, trees, bridge "
                                         "position).", low=0)
    bridge: bool | None = _key(None, "Put a bridge across a road.")
    trees: int | None = _key(None, "Number of trees.", low=0, high=2000)
    blocks: tuple[int, int] | None = _key(None, "Urban layouts: blocks east-west and "
                                                "north-south.", low=1, high=12)
    window_lit_fraction: float | None = _key(None, "Probability that a window is lit "
                                                   "(seeded by layout_seed).", low=0.0,
                                             high=1.0)
    sign_fraction: float | None = _key(None, "Probability that a road-facing building face "
                                             "has an illuminated shop sign (urban).",
                                       low=0.0, high=1.0)
    strip_fraction: float | None = _key(None, "Probability that a road-facing building face "
                                              "has an LED strip on its roof line (urban).",
                                        low=0.0, high=1.0)


@dataclass(frozen=True)
class WindSection:
    """Overrides of the world preset's wind (``null`` keeps the preset's)."""

    mean_mps: tuple[float, float, float] | None = _key(
        None, "Mean wind (east, north, up).", unit="m/s", low=-30.0, high=30.0)
    gust_sigma_mps: tuple[float, float, float] | None = _key(
        None, "Gust standard deviation per axis.", unit="m/s", low=0.0, high=15.0)


@dataclass(frozen=True)
class WorldSection:
    """Which world preset (``sim.presets``) and what to change in it."""

    preset: str = _key("urban_night", "World preset: layout, lamps, target, distractors, wind.",
                       choices=PRESET_NAMES)
    distractors: bool = _key(True, "Keep the preset's distractor cars and pedestrians.")
    physics_hz: int = _key(240, "Physics rate.", unit="Hz", low=100, high=2000)
    layout: LayoutSection = field(default_factory=LayoutSection,
                                 metadata=_meta_of("Scenery overrides."))
    wind: WindSection = field(default_factory=WindSection, metadata=_meta_of("Wind overrides."))


@dataclass(frozen=True)
class LampsSection:
    """Overrides of the street lamps, ``sim.world.LampConfig`` (``null`` keeps the preset's)."""

    on: bool | None = _key(None, "Lamps lit.")
    intensity_cd: float | None = _key(None, "Peak downward intensity of a luminaire.",
                                      unit="cd", low=0.0, high=1e5)
    spacing_m: float | None = _key(None, "Distance between lamps along a road.", unit="m",
                                   low=5.0, high=500.0)
    colour: tuple[float, float, float] | None = _key(
        None, "Colour weights (linear RGB, normalised to sum 1).", low=0.0, high=1.0)
    flicker: str | None = _key(None, "Flicker of the selected lamps: none, mains (ripple at "
                                     "twice mains_hz) or failing (seeded random lit/dim "
                                     "switching plus the ripple while lit).",
                               choices=FLICKER_MODES)
    mains_hz: int | None = _key(None, "Supply frequency, 50 or 60.", unit="Hz", low=50,
                                high=60)
    modulation_depth: float | None = _key(None, "Ripple depth (I_max - I_min) / (I_max + "
                                                "I_min).", low=0.0, high=1.0)
    mean_on_s: float | None = _key(None, "Failing lamps: mean lit duration.", unit="s",
                                   low=0.0, high=3600.0, low_open=True)
    mean_off_s: float | None = _key(None, "Failing lamps: mean dim duration.", unit="s",
                                    low=0.0, high=3600.0, low_open=True)
    dim_level: float | None = _key(None, "Failing lamps: relative intensity when dim (0: "
                                         "dark).", low=0.0, high=1.0, high_open=True)
    flicker_fraction: float | None = _key(None, "Fraction of the lamps that flicker (chosen "
                                                "with the layout seed).", low=0.0, high=1.0)
    flicker_lamps: tuple[int, ...] | None = _key(None, "Indices of the flickering lamps "
                                                       "instead of a fraction.", low=0)


@dataclass(frozen=True)
class SpotlightSection:
    """A spotlight carried by the chasing drone, fixed to its body (it yaws with the drone)."""

    intensity_cd: float = _key(20000.0, "On-axis intensity.", unit="cd", low=0.0, high=1e6,
                               low_open=True)
    pitch_deg: float = _key(-35.0, "Elevation of the beam axis in the body frame (negative "
                                   "down).", unit="deg", low=-90.0, high=0.0)
    inner_angle_deg: float = _key(12.0, "Half-angle of the full-intensity core.", unit="deg",
                                  low=0.0, high=89.0)
    outer_angle_deg: float = _key(25.0, "Half-angle of the cut-off (>= inner).", unit="deg",
                                  low=0.0, high=89.0, low_open=True)
    colour: tuple[float, float, float] = _key(WHITE, "Colour weights (linear RGB).",
                                              low=0.0, high=1.0)
    offset_m: tuple[float, float, float] = _key((0.15, 0.0, -0.1), "Lamp position in the "
                                                "drone body frame (forward, left, up).",
                                                unit="m", low=-1.0, high=1.0)


@dataclass(frozen=True)
class LightingSection:
    """Sky, lamps, glare and the drone's spotlight."""

    preset: str | None = _key(None, "Sky preset (ambient, sky luminance, sun/moon); null: "
                                    "the one named like world.preset.",
                              choices=tuple(ENVIRONMENT_PRESETS))
    ambient_lux: float | None = _key(None, "Ambient illuminance on the ground (null: the "
                                           "sky preset's).", unit="lx", low=0.0, high=2e5)
    sky_luminance_cd_m2: float | None = _key(None, "Luminance of the visible sky (null: the "
                                                   "sky preset's).", unit="cd/m^2", low=0.0,
                                             high=1e5)
    glare_fraction: float = _key(LightingConfig.glare_fraction,
                                 "Fraction of a visible light source's flux spread as a halo "
                                 "(veiling glare of headlights and lamps).", low=0.0, high=1.0,
                                 high_open=True)
    glare_sigma_px: float | None = _key(LightingConfig.glare_sigma_px,
                                        "Standard deviation of the glare halo; null: from "
                                        "glare_sigma_deg and the lens.", unit="px", low=0.0,
                                        high=50.0, low_open=True)
    glare_sigma_deg: float = _key(LightingConfig.glare_sigma_deg,
                                  "Standard deviation of the glare halo as a field angle "
                                  "(the lens's veiling-glare spread; fx * radians(this) px).",
                                  unit="deg", low=0.0, high=10.0, low_open=True)
    lamps: LampsSection = field(default_factory=LampsSection,
                               metadata=_meta_of("Street-lamp overrides."))
    spotlight: SpotlightSection | None = field(
        default=None, metadata=_meta_of("Drone spotlight (null: none)."))


@dataclass(frozen=True)
class GimbalSection:
    """The stabilised pan/tilt gimbal of the camera."""

    initial_pitch_deg: float | None = _key(
        None, "Camera elevation at the start (negative down); null: aimed at the target's "
              "reference point from a relative drone start (-atan(height_m / distance_m)), "
              "-30 from an absolute one.", unit="deg", low=-90.0, high=30.0)
    max_rate_deg_s: float = _key(120.0, "Slew-rate limit of both axes.", unit="deg/s",
                                 low=0.0, high=720.0, low_open=True)
    stabilised: bool = _key(True, "Camera ignores the drone's roll and pitch.")


@dataclass(frozen=True)
class CameraSection:
    """The drone camera (``adtrack run --resolution WxH`` overrides the size)."""

    width: int = _key(320, "Image width.", unit="px", low=16, high=4096)
    height: int = _key(240, "Image height.", unit="px", low=16, high=4096)
    hfov_deg: float = _key(70.0, "Horizontal field of view.", unit="deg", low=1.0, high=170.0)
    fps: float = _key(25.0, "Camera frame rate.", unit="Hz", low=1.0, high=240.0)
    renderer: str = _key("auto", "Renderer: OpenGL over EGL (gl), TinyRenderer (tiny), "
                                 "PyBullet's EGL plugin (egl), or auto (gl wherever an EGL "
                                 "context starts, else tiny, or egl at 640x480 and above).",
                         choices=("auto", "gl", "tiny", "egl"))
    gimbal: GimbalSection = field(default_factory=GimbalSection, metadata=_meta_of("Gimbal."))


@dataclass(frozen=True)
class SensorSection:
    """Sensor preset plus any ``sim.sensor.SensorConfig`` field as an override key."""

    EXTRA: ClassVar[type] = SensorConfig

    preset: str | None = _key(None, "Sensor preset (null: the one named like the sky preset).",
                              choices=tuple(SENSOR_PRESETS))
    overrides: Mapping[str, Any] = field(default_factory=_no_overrides, metadata=_meta_of(
        "Any SensorConfig field, e.g. gain_max: 32 (written next to preset, not under "
        "'overrides')."))


@dataclass(frozen=True)
class IspSection:
    """Camera ISP preset (``sim.isp``) plus any ``sim.isp.IspConfig`` field as an override key."""

    EXTRA: ClassVar[type] = IspConfig

    preset: str | None = _key(None, "ISP preset (null: the one named like the sensor preset).",
                              choices=tuple(ISP_PRESETS))
    overrides: Mapping[str, Any] = field(default_factory=_no_overrides, metadata=_meta_of(
        "Any IspConfig field, e.g. jpeg_quality: 60 or denoise: none (written next to "
        "preset, not under 'overrides')."))


@dataclass(frozen=True)
class DroneSection:
    """Where the chasing drone starts (relative to the target unless ``position`` is set)."""

    distance_m: float = _key(15.0, "Horizontal distance behind the target.", unit="m",
                             low=0.0, high=500.0)
    height_m: float = _key(12.0, "Height above the target's reference point.", unit="m",
                           low=0.0, high=300.0, low_open=True)
    position: tuple[float, float, float] | None = _key(
        None, "Absolute start (east, north, up) instead.", unit="m", low=-2000.0, high=2000.0)
    yaw_deg: float = _key(0.0, "Heading for an absolute start, clockwise from north.",
                          unit="deg", low=-360.0, high=360.0)


@dataclass(frozen=True)
class RoadMotionSection:
    """Drive on the road graph (or walk on the pavement)."""

    TAG: ClassVar[str] = "road"

    cruise_speed_mps: float = _key(RoadMotion.cruise_speed_mps, "Speed on straight road.",
                                   unit="m/s", low=0.0, high=60.0, low_open=True)
    lane: str = _key(RoadMotion.lane, "Driving lane or pavement.", choices=("drive", "pavement"))
    lateral_accel_mps2: float = _key(RoadMotion.lateral_accel_mps2, "Turn comfort limit.",
                                     unit="m/s^2", low=0.0, high=20.0, low_open=True)
    accel_mps2: float = _key(RoadMotion.accel_mps2, "Speed-ramp limit.", unit="m/s^2", low=0.0,
                             high=20.0, low_open=True)
    start_edge: int | None = _key(None, "Road (edge index) to start on; null: random.", low=0)
    start_fraction: float | None = _key(None, "Where along that road to start; null: random "
                                              "in [0.2, 0.8].", low=0.0, high=1.0)
    evade_radius_m: float = _key(RoadMotion.evade_radius_m, "Chaser distance below which it "
                                 "evades (0: never).", unit="m", low=0.0, high=500.0)
    evade_speed_mps: float = _key(RoadMotion.evade_speed_mps, "Cruise speed while evading "
                                  "(>= cruise_speed_mps).", unit="m/s", low=0.0, high=60.0,
                                  low_open=True)

    def build(self) -> RoadMotion:
        """The simulator's motion spec."""
        return RoadMotion(**_values(self))


@dataclass(frozen=True)
class WaypointMotionSection:
    """Follow a polyline of reference points with a speed at each."""

    TAG: ClassVar[str] = "waypoints"

    waypoints: tuple[tuple[float, float, float], ...] = _required(
        "Reference points (east, north, up); at least 2.", unit="m", low=-2000.0, high=2000.0,
        min_items=2)
    speeds_mps: tuple[float, ...] = _required("Speed at each waypoint.", unit="m/s", low=0.0,
                                              high=60.0, low_open=True, min_items=2)
    loop: bool = _key(False, "Go round again after the last waypoint.")

    def build(self) -> WaypointMotion:
        """The simulator's motion spec."""
        return WaypointMotion(**_values(self))


@dataclass(frozen=True)
class EvasiveFlightSection:
    """Free 3-D flight for a drone target, evading the chaser."""

    TAG: ClassVar[str] = "evasive_flight"

    start: tuple[float, float, float] | None = _key(
        None, "Start position (east, north, up); null: random free point.", unit="m",
        low=-2000.0, high=2000.0)
    cruise_speed_mps: float = _key(EvasiveFlight.cruise_speed_mps, "Wandering speed.",
                                   unit="m/s", low=0.0, high=40.0, low_open=True)
    evade_speed_mps: float = _key(EvasiveFlight.evade_speed_mps, "Evading speed.", unit="m/s",
                                  low=0.0, high=40.0, low_open=True)
    evade_radius_m: float = _key(EvasiveFlight.evade_radius_m, "Chaser distance below which "
                                 "it evades (0: never).", unit="m", low=0.0, high=500.0)
    max_accel_mps2: float = _key(EvasiveFlight.max_accel_mps2, "Acceleration limit.",
                                 unit="m/s^2", low=0.0, high=30.0, low_open=True)
    altitude_m: tuple[float, float] = _key(EvasiveFlight.altitude_m, "Lowest and highest "
                                           "altitude.", unit="m", low=0.0, high=500.0)
    jink_angle_deg: float = _key(math.degrees(EvasiveFlight.jink_angle_rad), "Heading offset "
                                 "of the jinks while evading.", unit="deg", low=0.0, high=180.0)
    jink_interval_s: float = _key(EvasiveFlight.jink_interval_s, "Mean time between jinks.",
                                  unit="s", low=0.0, high=60.0, low_open=True)
    wander_rate: float = _key(EvasiveFlight.wander_rate, "Heading random-walk intensity.",
                              unit="rad/sqrt(s)", low=0.0, high=10.0)
    area_half_m: float = _key(EvasiveFlight.area_half_m, "Stay within |x|, |y| <= this.",
                              unit="m", low=0.0, high=2000.0, low_open=True)

    def build(self) -> EvasiveFlight:
        """The simulator's motion spec."""
        values = _values(self)
        values["jink_angle_rad"] = math.radians(values.pop("jink_angle_deg"))
        return EvasiveFlight(**values)


MotionSection = RoadMotionSection | WaypointMotionSection | EvasiveFlightSection


@dataclass(frozen=True)
class TargetSection:
    """A target (``targets[0]``) or an extra distractor (``targets[1:]``)."""

    kind: str = _key("car", "What it is.", choices=TARGET_KINDS)
    name: str = _key("", "Name in metadata and errors (empty: the kind).")
    colour: tuple[float, float, float] | None = _key(
        None, "Main albedo (linear RGB); null: the standard target's.", low=0.0, high=1.0)
    lights_on: bool | None = _key(None, "Headlights / navigation lights; null: as in the "
                                        "world preset.")
    motion: MotionSection | None = field(default=None, metadata=_meta_of(
        "Motion model, selected by its 'type' key; null: the standard motion of the kind."))


@dataclass(frozen=True)
class TrackerSection:
    """Tracker spec plus, for a preset, any ``adtrack.config.TrackerConfig`` field as a key.

    A tracker that is not a preset takes its factory's keyword arguments in ``options``.
    """

    EXTRA: ClassVar[type] = TrackerConfig

    preset: str = _key("adtrack", "Tracker spec: a preset, a built-in adapter (cv2_mil, dlib, "
                                  "static), module:factory or an installed plugin's name "
                                  "(docs/trackers.md); adtrack run --tracker overrides it.")
    options: Mapping[str, Any] = field(default_factory=_no_overrides, metadata=_meta_of(
        "Keyword arguments of a non-preset tracker's factory (module:factory or plugin)."))
    overrides: Mapping[str, Any] = field(default_factory=_no_overrides, metadata=_meta_of(
        "Any TrackerConfig field, e.g. learning_rate: 0.02 (written next to preset; presets "
        "only)."))


@dataclass(frozen=True)
class SuccessSection:
    """Pass/fail criteria of a run (reported in metrics.json under ``success``)."""

    min_lock_fraction: float = _key(0.5, "Least fraction of frames with IoU >= 0.3.", low=0.0,
                                    high=1.0)
    min_mean_iou: float = _key(0.0, "Least mean IoU over the frames.", low=0.0, high=1.0)
    max_first_loss_s: float | None = _key(None, "Latest allowed first loss of the target "
                                                "(null: no limit).", unit="s", low=0.0)


#: Outcomes a regression expectation can describe.
OUTCOMES = ("holds", "fails")


@dataclass(frozen=True)
class OcclusionSection:
    """What a tracker must do when the target is hidden (a loss with hidden frames)."""

    min_hidden_s: float = _key(0.5, "A ground-truth loss is an occlusion when the target has "
                                    "no visible pixel for at least this long in it; the run "
                                    "must have at least one.", unit="s", low=0.0,
                               low_open=True)
    flagged: bool = _key(True, "Status uncertain or lost on at least one frame of every "
                               "occlusion.")
    max_recovery_s: float | None = _key(None, "Lock (IoU >= 0.3) regained within this long "
                                              "after the target is visible again, in every "
                                              "occlusion (null: not checked).", unit="s",
                                        low=0.0)


@dataclass(frozen=True)
class ExpectationSection:
    """Expected outcome of one tracker in the regression runs (null bounds are not checked)."""

    tracker: str = _required("Tracker spec the expectation is about (a preset, an adapter, "
                             "module:factory or a plugin; docs/trackers.md).")
    outcome: str = _key("holds", "holds: the tracker keeps the target (bounds min_lock_fraction, "
                                 "max_longest_loss_s, occlusion); fails: a weaker tracker is "
                                 "expected to lose it (bounds max_lock_fraction, "
                                 "min_longest_loss_s).", choices=OUTCOMES)
    min_lock_fraction: float | None = _key(None, "Least fraction of frames with IoU >= 0.3.",
                                           low=0.0, high=1.0)
    max_longest_loss_s: float | None = _key(None, "Longest allowed ground-truth loss (IoU < 0.1 "
                                                  "for >= 0.5 s).", unit="s", low=0.0)
    occlusion: OcclusionSection | None = field(default=None, metadata=_meta_of(
        "Occlusion checks (null: none)."))
    max_lock_fraction: float | None = _key(None, "Most fraction of frames with IoU >= 0.3.",
                                           low=0.0, high=1.0)
    min_longest_loss_s: float | None = _key(None, "Least duration of the longest ground-truth "
                                                  "loss.", unit="s", low=0.0)

    #: Bounds each outcome may use.
    BOUNDS: ClassVar[dict[str, tuple[str, ...]]] = {
        "holds": ("min_lock_fraction", "max_longest_loss_s", "occlusion"),
        "fails": ("max_lock_fraction", "min_longest_loss_s"),
    }


@dataclass(frozen=True)
class RegressionSection:
    """Runs of the regression suite (pytest -m regression, see docs/regression.md)."""

    resolution: tuple[int, int] = _key((160, 120), "Camera (width, height) of the suite's runs.",
                                       unit="px", low=16, high=4096)
    duration_s: float = _key(10.0, "Simulated duration of the suite's runs.", unit="s", low=0.0,
                             high=3600.0, low_open=True)
    seeds: tuple[int, ...] = _key((0,), "Episode seeds; every expectation is run with each.",
                                  low=0, min_items=1)
    expect: tuple[ExpectationSection, ...] = _key((), "One expected outcome per tracker (closed "
                                                      "loop, IBVS controller); empty: the "
                                                      "scenario is not in the suite.")


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    Build with :func:`load_scenario` (from a file or a built-in name) or
    :func:`scenario_from_mapping`. To change values with validation, edit
    :meth:`to_dict` and pass it to :func:`scenario_from_mapping` (what ``adtrack run``
    does with its options). ``name`` and ``source`` are not keys of the file: the
    name is the file's stem, the source its path.
    """

    description: str = _required("One-line description (shown by adtrack scenarios).")
    seed: int = _key(0, "Episode seed (target routes, wind, sensor noise); adtrack run "
                        "--seed overrides it.", low=0)
    duration_s: float = _key(30.0, "Simulated duration of a run.", unit="s", low=0.0,
                             high=3600.0, low_open=True)
    world: WorldSection = field(default_factory=WorldSection, metadata=_meta_of("World."))
    lighting: LightingSection = field(default_factory=LightingSection,
                                     metadata=_meta_of("Lighting."))
    camera: CameraSection = field(default_factory=CameraSection, metadata=_meta_of("Camera."))
    sensor: SensorSection = field(default_factory=SensorSection, metadata=_meta_of("Sensor."))
    isp: IspSection = field(default_factory=IspSection,
                            metadata=_meta_of("Image processing after the sensor."))
    drone: DroneSection = field(default_factory=DroneSection,
                               metadata=_meta_of("Chasing drone start."))
    targets: tuple[TargetSection, ...] = _key((), "targets[0] replaces the preset's target; "
                                                  "the rest are extra distractors; empty: the "
                                                  "preset's target.")
    tracker: TrackerSection = field(default_factory=TrackerSection, metadata=_meta_of("Tracker."))
    controller: Mapping[str, Any] = field(default_factory=_no_overrides, metadata=_meta_of(
        "Visual-servo settings passed to envs.servo.ServoConfig.from_mapping (see "
        "docs/envs.md)."))
    success: SuccessSection = field(default_factory=SuccessSection,
                                   metadata=_meta_of("Success criteria."))
    regression: RegressionSection = field(default_factory=RegressionSection,
                                         metadata=_meta_of("Regression-suite runs and "
                                                           "expected outcomes."))
    mavlink: Mapping[str, Any] = field(default_factory=_no_overrides, metadata=_meta_of(
        "MAVLink bridge settings passed to envs.mavlink.BridgeConfig.from_mapping (see "
        "docs/mavlink.md); empty or url null: no bridge (adtrack run --mavlink URL sets url)."))
    name: str = field(default="", metadata={"internal": True})
    source: str = field(default="<mapping>", metadata={"internal": True})

    # -- simulator configurations

    @property
    def lighting_preset(self) -> str:
        """The sky preset: ``lighting.preset`` or, when null, the world preset's name."""
        return self.lighting.preset or self.world.preset

    @property
    def sensor_preset(self) -> str:
        """The sensor preset: ``sensor.preset`` or, when null, :attr:`lighting_preset`."""
        return self.sensor.preset or self.lighting_preset

    @property
    def initial_pitch_rad(self) -> float:
        """Gimbal elevation at the start, radians (see ``camera.gimbal.initial_pitch_deg``)."""
        pitch = self.camera.gimbal.initial_pitch_deg
        if pitch is not None:
            return math.radians(pitch)
        if self.drone.position is not None:
            return math.radians(-30.0)
        return -math.atan2(self.drone.height_m, self.drone.distance_m)

    @property
    def frames(self) -> int:
        """Camera frames in a run: ``round(duration_s * camera.fps)``, at least 1."""
        return max(1, round(self.duration_s * self.camera.fps))

    def environment(self) -> Environment:
        """The sky (:class:`sim.nightcam.Environment`) with the lighting overrides."""
        env = environment_preset(self.lighting_preset)
        light = self.lighting
        if light.ambient_lux is not None:
            env = replace(env, ambient=replace(env.ambient, illuminance_lux=light.ambient_lux))
        if light.sky_luminance_cd_m2 is not None:
            env = replace(env, sky_luminance_cd_m2=light.sky_luminance_cd_m2)
        return env

    def world_config(self) -> WorldConfig:
        """The :class:`sim.world.WorldConfig` of this scenario.

        Ambient light and sun/moon come from :meth:`environment` so that the world
        and the night camera agree.
        """
        with self._sim_errors(""):
            base = world_config(self.world.preset)
            env = self.environment()
            layout = base.layout
            overrides = {k: v for k, v in _values(self.world.layout).items() if v is not None}
            glow = {k: overrides.pop(k) for k in _EMISSIVE_KEYS if k in overrides}
            with self._sim_errors("lighting.lamps"):
                lamps = self._lamps(layout.lamps)
            if glow:
                overrides["emissive"] = replace(layout.emissive or EmissiveConfig(), **glow)
            layout = replace(layout, lamps=lamps, **overrides)
            wind = replace(base.wind, **{k: v for k, v in _values(self.world.wind).items()
                                         if v is not None})
            target, extra = self._targets(base)
            distractors = (base.distractors if self.world.distractors else ()) + extra
            drone = self.drone
            start = DroneStart(drone.distance_m, drone.height_m, drone.position,
                               math.radians(drone.yaw_deg))
            return replace(
                base, target=target, distractors=distractors, layout=layout,
                ambient=env.ambient, sun=env.celestial[0] if env.celestial else None,
                physics_hz=self.world.physics_hz, wind=wind, drone_start=start,
                drone_spotlight=self._spotlight(),
            )

    def camera_config(self) -> CameraConfig:
        """The :class:`sim.camera.CameraConfig` (size, field of view, gimbal, renderer)."""
        cam = self.camera
        with self._sim_errors("camera"):
            rate = math.radians(cam.gimbal.max_rate_deg_s)
            gimbal = GimbalConfig(max_pitch_rate_rad_s=rate, max_yaw_rate_rad_s=rate,
                                  initial_pitch_rad=self.initial_pitch_rad,
                                  stabilised=cam.gimbal.stabilised)
            return CameraConfig(width=cam.width, height=cam.height,
                                hfov_rad=math.radians(cam.hfov_deg), gimbal=gimbal,
                                renderer=cam.renderer)  # type: ignore[arg-type]

    def sensor_config(self) -> SensorConfig:
        """The :class:`sim.sensor.SensorConfig`: the preset with the override keys."""
        return self._with_overrides("sensor", lambda **kw: sensor_preset(self.sensor_preset, **kw),
                                    self.sensor.overrides)

    def isp_config(self) -> IspConfig:
        """The :class:`sim.isp.IspConfig`: the preset (default: the sensor's) with overrides."""
        name = self.isp.preset or self.sensor_preset
        return self._with_overrides("isp", lambda **kw: isp_preset(name, **kw),
                                    self.isp.overrides)

    def night_camera_config(self) -> NightCameraConfig:
        """The :class:`sim.nightcam.NightCameraConfig` (sensor, sky, glare, ISP)."""
        with self._sim_errors("lighting"):
            lighting = LightingConfig(glare_fraction=self.lighting.glare_fraction,
                                      glare_sigma_px=self.lighting.glare_sigma_px,
                                      glare_sigma_deg=self.lighting.glare_sigma_deg)
        return NightCameraConfig(sensor=self.sensor_config(), environment=self.environment(),
                                 lighting=lighting, isp=self.isp_config())

    def tracker_config(self) -> TrackerConfig | None:
        """The tracker preset's :class:`adtrack.config.TrackerConfig` with the override keys.

        None when the tracker is not a preset.
        """
        if self.tracker.preset not in adtrack.PRESETS:
            return None
        preset = adtrack.PRESETS[self.tracker.preset]
        return self._with_overrides("tracker", lambda **kw: replace(preset, **kw),
                                    self.tracker.overrides)

    def loop_config(self) -> LoopConfig:
        """The :class:`envs.loop.LoopConfig` of this scenario: what the closed loop runs."""
        return LoopConfig(
            world=self.world_config(),
            session=SessionConfig(camera=self.camera_config(),
                                  night=self.night_camera_config(),
                                  camera_hz=float(self.camera.fps)),
            servo=ServoConfig.from_mapping(dict(self.controller)),
            tracker_overrides=tuple({**self.tracker.overrides, **self.tracker.options}.items()),
            seed=self.seed,
            duration_s=float(self.duration_s),
        )

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a plain mapping that :func:`scenario_from_mapping` reads back."""
        return _dump(self)

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        """Pickle as the document (read-only mappings can't be pickled; validated on load)."""
        return _unpickle, (self.to_dict(), self.name, self.source)

    # -- helpers

    def _with_overrides(self, path: str, build: Any, overrides: Mapping[str, Any]) -> Any:
        """``build(**overrides)``, with rejected overrides reported at ``path``.

        When exactly one key is rejected on its own, at ``path.<key>``.
        """
        try:
            return build(**overrides)
        except (ValueError, TypeError):
            alone = [k for k, v in overrides.items() if not _accepts(build, k, v)]
            where = f"{path}.{alone[0]}" if len(alone) == 1 else path
            with self._sim_errors(where):
                raise

    def _lamps(self, lamps: LampConfig | None) -> LampConfig | None:
        overrides = {k: v for k, v in _values(self.lighting.lamps).items() if v is not None}
        if lamps is None:
            return LampConfig(**overrides) if overrides else None
        return replace(lamps, **overrides)

    def _targets(self, base: WorldConfig) -> tuple[TargetSpec, tuple[TargetSpec, ...]]:
        if not self.targets:
            return base.target, ()
        specs = []
        for i, section in enumerate(self.targets):
            with self._sim_errors(f"targets[{i}]"):
                standard = TARGETS[section.kind]
                lights = section.lights_on
                if lights is None:
                    lights = base.target.lights_on
                specs.append(TargetSpec(
                    kind=section.kind,
                    motion=standard.motion if section.motion is None else section.motion.build(),
                    colour=standard.colour if section.colour is None else section.colour,
                    lights_on=lights,
                    name=section.name or (standard.name if i == 0 else f"distractor {i}"),
                ))
        return specs[0], tuple(specs[1:])

    def _spotlight(self) -> SpotLight | None:
        spot = self.lighting.spotlight
        if spot is None:
            return None
        with self._sim_errors("lighting.spotlight"):
            pitch = math.radians(spot.pitch_deg)
            return SpotLight(spot.offset_m, (math.cos(pitch), 0.0, math.sin(pitch)),
                             spot.intensity_cd, math.radians(spot.inner_angle_deg),
                             math.radians(spot.outer_angle_deg), spot.colour, "drone spotlight")

    def _sim_errors(self, path: str) -> _Rewrap:
        return _Rewrap(self.source, path)


def _accepts(build: Any, key: str, value: object) -> bool:
    try:
        build(**{key: value})
    except (ValueError, TypeError):
        return False
    return True


class _Rewrap:
    """Context manager turning a simulator ValueError/TypeError into a ScenarioError."""

    def __init__(self, source: str, path: str,
                 allowed: str = "what the message before states") -> None:
        self.source, self.path, self.allowed = source, path, allowed

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind: type | None, exc: BaseException | None, tb: object) -> None:
        if isinstance(exc, (ValueError, TypeError)) and not isinstance(exc, ScenarioError):
            raise ScenarioError(self.source, self.path, f"rejected: {_clip(str(exc))}",
                                self.allowed) from exc


# ----------------------------------------------------------------------------- validation


def _values(section: object) -> dict[str, Any]:
    """Field values of a schema dataclass (no recursion)."""
    return {f.name: getattr(section, f.name) for f in fields(section)}  # type: ignore[arg-type]


def _strip_none(hint: Any) -> tuple[Any, bool]:
    """``X | None`` -> ``(X, True)``; other hints -> ``(hint, False)``."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
        rest = tuple(a for a in args if a is not type(None))
        return (rest[0] if len(rest) == 1 else typing.Union[rest]), True  # noqa: UP007
    return hint, False


def _range_text(meta: Mapping[str, Any]) -> str:
    low, high = meta.get("low"), meta.get("high")
    if low is None and high is None:
        return ""
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    return f"{'(' if meta.get('low_open') or low is None else '['}{lo}, {hi}" \
           f"{')' if meta.get('high_open') or high is None else ']'}"


def describe_type(hint: Any, meta: Mapping[str, Any]) -> str:
    """Human-readable allowed values of a field (used in errors and in the docs)."""
    inner, optional = _strip_none(hint)
    text = _describe(inner, meta)
    return f"{text} or null" if optional else text


def _describe(hint: Any, meta: Mapping[str, Any]) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    span = _range_text(meta)
    if hint is bool:
        return "true or false"
    if hint is int:
        return f"an integer in {span}" if span else "an integer"
    if hint is float:
        return f"a number in {span}" if span else "a number"
    if hint is str:
        choices = meta.get("choices")
        return "one of " + ", ".join(repr(c) for c in choices) if choices else "a string"
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            least = meta.get("min_items") or 0
            count = f"a list of at least {least}" if least else "a list"
            return f"{count} of ({_describe(args[0], meta)})"
        return f"a list of {len(args)} numbers" + (f" each in {span}" if span else "")
    if origin in (typing.Union, types.UnionType):
        return "a mapping with 'type': " + ", ".join(repr(a.TAG) for a in args)
    if hint is Mapping or origin is Mapping:
        return "a mapping"
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        extra = getattr(hint, "EXTRA", None)
        more = f" or any {extra.__name__} field" if extra is not None else ""
        return "a mapping with keys " + ", ".join(_keys(hint)) + more
    return str(hint)


def _keys(cls: type) -> list[str]:
    return [f.name for f in fields(cls) if not f.metadata.get("internal")
            and f.name != "overrides"]


class _Reader:
    """Checks a YAML document against the schema dataclasses, naming file and key path."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, problem: str, allowed: str) -> typing.NoReturn:
        raise ScenarioError(self.source, path, problem, allowed)

    def section(self, cls: type, data: object, path: str) -> Any:
        if not isinstance(data, Mapping):
            self.fail(path, f"expected a mapping, got {_show(data)}", _describe(cls, {}))
        hints = typing.get_type_hints(cls)
        known = _keys(cls)
        extra_cls = getattr(cls, "EXTRA", None)
        extra_names = [f.name for f in fields(extra_cls)] if extra_cls else []
        values: dict[str, Any] = {}
        overrides: dict[str, Any] = {}
        for key, value in data.items():
            sub = f"{path}.{_key_text(key)}" if path else _key_text(key)
            if key in known:
                values[key] = self.value(hints[key], _meta(cls, key), value, sub)
            elif key in extra_names:
                overrides[key] = _freeze(value)
            else:
                allowed = [*known, f"any {extra_cls.__name__} field ({', '.join(extra_names)})"
                           ] if extra_cls else known
                self.fail(sub, f"unknown key {_excerpt(key)}", ", ".join(allowed))
        for f in fields(cls):
            if f.default is _REQUIRED and f.default_factory is _REQUIRED and \
                    not f.metadata.get("internal") and f.name not in values:
                sub = f"{path}.{f.name}" if path else f.name
                self.fail(sub, "missing required key", describe_type(hints[f.name], f.metadata))
        if extra_cls:
            values["overrides"] = MappingProxyType(overrides)
        return cls(**values)

    def value(self, hint: Any, meta: Mapping[str, Any], data: object, path: str) -> Any:
        inner, optional = _strip_none(hint)
        if data is None:
            if optional:
                return None
            self.fail(path, "got null", describe_type(hint, meta))
        allowed = describe_type(hint, meta)
        origin, args = typing.get_origin(inner), typing.get_args(inner)
        if isinstance(inner, type) and dataclasses.is_dataclass(inner):
            return self.section(inner, data, path)
        if origin in (typing.Union, types.UnionType):
            return self.tagged(args, data, path)
        if inner is Mapping or origin is Mapping:
            if not isinstance(data, Mapping):
                self.fail(path, f"expected a mapping, got {_show(data)}", allowed)
            return _freeze(data)
        if origin is tuple:
            return self.sequence(args, meta, data, path, allowed)
        return self.scalar(inner, meta, data, path, allowed)

    def tagged(self, options: tuple[Any, ...], data: object, path: str) -> Any:
        tags = {cls.TAG: cls for cls in options}
        allowed = ", ".join(repr(t) for t in tags)
        if not isinstance(data, Mapping):
            self.fail(path, f"expected a mapping, got {_show(data)}", f"a mapping with 'type': "
                      f"{allowed}")
        if "type" not in data:
            self.fail(f"{path}.type", "missing required key", allowed)
        tag = data["type"]
        if not isinstance(tag, str) or tag not in tags:
            self.fail(f"{path}.type", f"got {_show(tag)}", allowed)
        return self.section(tags[tag], {k: v for k, v in data.items() if k != "type"}, path)

    def sequence(self, args: tuple[Any, ...], meta: Mapping[str, Any], data: object,
                 path: str, allowed: str) -> tuple[Any, ...]:
        if not isinstance(data, (list, tuple)):
            self.fail(path, f"expected a list, got {_show(data)}", allowed)
        if len(args) == 2 and args[1] is Ellipsis:
            least = meta.get("min_items") or 0
            if len(data) < least:
                self.fail(path, f"got {len(data)} items", allowed)
            return tuple(self.value(args[0], meta, item, f"{path}[{i}]")
                         for i, item in enumerate(data))
        if len(data) != len(args):
            self.fail(path, f"got {len(data)} items", allowed)
        return tuple(self.value(a, meta, item, f"{path}[{i}]")
                     for i, (a, item) in enumerate(zip(args, data, strict=True)))

    def scalar(self, hint: Any, meta: Mapping[str, Any], data: object, path: str,
               allowed: str) -> Any:
        if hint is bool:
            if not isinstance(data, bool):
                self.fail(path, f"got {_show(data)}", allowed)
            return data
        if hint is str:
            if not isinstance(data, str):
                self.fail(path, f"got {_show(data)}", allowed)
            choices = meta.get("choices")
            if choices and data not in choices:
                self.fail(path, f"got {_excerpt(data)}", allowed)
            return data
        if hint is int:
            if isinstance(data, bool) or not isinstance(data, int):
                self.fail(path, f"got {_show(data)}", allowed)
            number: float = data
        elif hint is float:
            if isinstance(data, bool) or not isinstance(data, (int, float)):
                self.fail(path, f"got {_show(data)}", allowed)
            try:
                number = float(data)
            except OverflowError:  # an integer beyond the float range
                self.fail(path, f"got {_excerpt(data)}", allowed)
        else:
            raise TypeError(f"unsupported schema type {hint!r} at {path}")
        low, high = meta.get("low"), meta.get("high")
        bad = not math.isfinite(number)
        if low is not None:
            bad |= number <= low if meta.get("low_open") else number < low
        if high is not None:
            bad |= number >= high if meta.get("high_open") else number > high
        if bad:
            self.fail(path, f"got {_excerpt(data)}", allowed)
        return number


def _meta(cls: type, name: str) -> Mapping[str, Any]:
    return next(f.metadata for f in fields(cls) if f.name == name)


def _show(value: object) -> str:
    kind = "null" if value is None else type(value).__name__
    return f"{_excerpt(value)} ({kind})"


class _ExcerptRepr(reprlib.Repr):
    """``reprlib`` with small limits: never builds the repr of a whole large value."""

    def __init__(self) -> None:
        super().__init__()
        self.maxlevel, self.maxlist, self.maxtuple, self.maxdict = 3, 6, 6, 4
        self.maxset = self.maxfrozenset = 6
        self.maxstring, self.maxlong, self.maxother = 60, 40, 60

    def repr_mappingproxy(self, value: Mapping[Any, Any], level: int) -> str:
        return self.repr_dict(dict(value), level)

    def repr_int(self, value: int, level: int) -> str:
        try:
            return super().repr_int(value, level)
        except ValueError:  # more digits than int -> str converts
            return f"<an integer of {value.bit_length()} bits>"


_EXCERPT = _ExcerptRepr()


def _excerpt(value: object) -> str:
    """A bounded repr of ``value`` (at most :data:`MAX_EXCERPT_CHARS` characters)."""
    text = _EXCERPT.repr(value)
    if len(text) > MAX_EXCERPT_CHARS:
        text = text[:MAX_EXCERPT_CHARS - 3] + "..."
    return text


def _key_text(key: object) -> str:
    """A mapping key as written in a key path (an excerpt when long or not a string)."""
    if isinstance(key, str) and len(key) <= 60:
        return key
    return _excerpt(key)


def _clip(text: str) -> str:
    """``text`` cut to a few excerpts' length (a simulator message quoting a big value)."""
    limit = 4 * MAX_EXCERPT_CHARS
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _freeze(value: object) -> Any:
    """YAML lists -> tuples, mappings -> read-only mappings (recursively)."""
    if isinstance(value, Mapping):
        return MappingProxyType({k: _freeze(v) for k, v in value.items()})
    if isinstance(value, list):
        return tuple(_freeze(v) for v in value)
    return value


def _dump(value: object) -> Any:
    """Schema objects -> plain YAML-ready data (inverse of the reader)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out: dict[str, Any] = {}
        tag = getattr(value, "TAG", None)
        if tag is not None:
            out["type"] = tag
        for f in fields(value):
            if f.metadata.get("internal"):
                continue
            item = getattr(value, f.name)
            if f.name == "overrides" and getattr(value, "EXTRA", None) is not None:
                out.update(_dump(item))
            else:
                out[f.name] = _dump(item)
        return out
    if isinstance(value, Mapping):
        return {k: _dump(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [_dump(v) for v in value]
    return value


# ----------------------------------------------------------------------------- loading


def scenario_from_mapping(data: object, *, name: str = "", source: str = "<mapping>") -> Scenario:
    """Validate a mapping (a parsed YAML document) into a :class:`Scenario`.

    Parameters
    ----------
    data : mapping
        The document.
    name : str
        Scenario name (the file stem for files).
    source : str
        Where the document came from, for error messages.

    Raises
    ------
    ScenarioError
        For unknown keys, wrong types, out-of-range or inconsistent values, and for a
        document past the loader's bounds (:data:`MAX_DEPTH`, :data:`MAX_NODES`, a
        value containing itself).
    """
    problem = _bounds_problem(data)
    if problem is not None:
        raise ScenarioError(source, "", f"refused: {problem}", _BOUNDS_ALLOWED)
    scenario = replace(_Reader(source).section(Scenario, data, ""), name=name, source=source)
    scenario.world_config()
    scenario.camera_config()
    scenario.night_camera_config()
    _check_tracker(scenario)
    scenario.tracker_config()
    _check_controller(scenario)
    _check_mavlink(scenario)
    _check_regression(scenario)
    return scenario


_BOUNDS_ALLOWED = (f"a scenario document of at most {MAX_FILE_BYTES // 1024} KiB, "
                   f"{MAX_DEPTH} levels of nesting and {MAX_NODES:,} values with every "
                   f"alias expanded (docs/bad_input.md)")


def _children(value: object) -> list[Any] | None:
    """The contained values of a mapping (its keys and values) or list; None for a scalar."""
    if isinstance(value, Mapping):
        return [*value.keys(), *value.values()]
    if isinstance(value, (list, tuple, set, frozenset)):
        return list(value)
    return None


def _bounds_problem(data: object) -> str | None:
    """Why ``data`` is past the bounds (:data:`MAX_DEPTH`, :data:`MAX_NODES`, a cycle), or None.

    YAML aliases make shared (or self-containing) Python objects; this counts the
    document as if every alias were expanded, in time proportional to the distinct
    objects, without expanding anything and without recursion.
    """
    sizes: dict[int, tuple[int, int]] = {}  # id -> (expanded values, depth)
    open_ids: set[int] = set()  # containers whose values are being measured
    stack: list[tuple[object, list[Any] | None, bool]] = [(data, _children(data), False)]
    while stack:
        value, children, measured = stack.pop()
        if children is None:
            continue
        key = id(value)
        if measured:
            open_ids.discard(key)
            count, depth = 1, 0
            for child in children:
                c, d = sizes.get(id(child), (1, 0)) if _children(child) is not None else (1, 0)
                count, depth = count + c, max(depth, d)
            depth += 1
            sizes[key] = (count, depth)
            if depth > MAX_DEPTH:
                return f"nested deeper than {MAX_DEPTH} levels (with aliases expanded)"
            if count > MAX_NODES:
                return f"more than {MAX_NODES:,} values with every alias expanded (an " \
                       f"alias bomb?)"
            continue
        if key in sizes:
            continue
        if key in open_ids:
            return "a value that contains itself (a recursive alias)"
        open_ids.add(key)
        stack.append((value, children, True))
        if len(open_ids) > MAX_DEPTH:
            return f"nested deeper than {MAX_DEPTH} levels"
        stack.extend((child, grand, False) for child in children
                     if (grand := _children(child)) is not None and id(child) not in sizes)
    return None


def _check_regression(scenario: Scenario) -> None:
    """One expectation per tracker, each with at least one bound, all of its outcome."""
    seen: set[str] = set()
    fail = _Reader(scenario.source).fail
    for i, expectation in enumerate(scenario.regression.expect):
        path = f"regression.expect[{i}]"
        if expectation.tracker in seen:
            fail(f"{path}.tracker", f"a second expectation for {expectation.tracker!r}",
                 "one expectation per tracker")
        seen.add(expectation.tracker)
        try:
            check_spec(expectation.tracker)
        except ValueError as exc:
            fail(f"{path}.tracker", f"got {_excerpt(expectation.tracker)}", str(exc))
        allowed = ExpectationSection.BOUNDS[expectation.outcome]
        given = [name for bounds in ExpectationSection.BOUNDS.values() for name in bounds
                 if getattr(expectation, name) is not None]
        if not given:
            fail(path, "no bound given", f"for outcome {expectation.outcome!r}: "
                 f"{', '.join(allowed)}")
        for name in given:
            if name not in allowed:
                fail(f"{path}.{name}", f"not a bound of outcome {expectation.outcome!r}",
                     ", ".join(allowed))


def _unpickle(data: dict[str, Any], name: str, source: str) -> Scenario:
    return scenario_from_mapping(data, name=name, source=source)


def _check_tracker(scenario: Scenario) -> None:
    """``tracker.preset`` is a tracker spec; override keys go with presets, ``options`` not."""
    section = scenario.tracker
    try:
        check_spec(section.preset)
    except ValueError as exc:
        raise ScenarioError(scenario.source, "tracker.preset", f"got {_excerpt(section.preset)}",
                            str(exc)) from None
    is_preset = section.preset in adtrack.PRESETS
    if not is_preset and section.overrides:
        raise ScenarioError(scenario.source, f"tracker.{next(iter(section.overrides))}",
                            f"a TrackerConfig override for {section.preset!r}, not a preset",
                            "override keys with a preset only; tracker.options for the "
                            "keyword arguments of another tracker's factory")
    if is_preset and section.options:
        raise ScenarioError(scenario.source, "tracker.options",
                            f"options for the preset {section.preset!r}",
                            "TrackerConfig fields written next to preset")


def _check_controller(scenario: Scenario) -> None:
    """Validate ``controller`` with ``envs.servo.ServoConfig.from_mapping``."""
    known = ", ".join(f.name for f in fields(ServoConfig))
    with _Rewrap(scenario.source, "controller", f"keys {known} (see docs/envs.md)"):
        ServoConfig.from_mapping(dict(scenario.controller))


def _check_mavlink(scenario: Scenario) -> None:
    """Validate ``mavlink`` with ``envs.mavlink.BridgeConfig.from_mapping``."""
    known = ", ".join(f.name for f in fields(BridgeConfig))
    with _Rewrap(scenario.source, "mavlink", f"keys {known} (see docs/mavlink.md)"):
        BridgeConfig.from_mapping(dict(scenario.mavlink))


def builtin_dir() -> Path:
    """Directory of the built-in scenario files."""
    return Path(str(resources.files(_PACKAGE)))


def scenario_names() -> list[str]:
    """Names of the built-in scenarios, sorted (the default one first)."""
    names = sorted(p.stem for p in builtin_dir().glob("*.yaml"))
    if DEFAULT_SCENARIO in names:
        names.remove(DEFAULT_SCENARIO)
        names.insert(0, DEFAULT_SCENARIO)
    return names


def load_scenario(name_or_path: str | Path = DEFAULT_SCENARIO) -> Scenario:
    """Load a built-in scenario by name, or a scenario file by path.

    Parameters
    ----------
    name_or_path : str or Path
        A built-in name (``scenarios/<name>.yaml``; see :func:`list_scenarios`) or
        the path of a ``.yaml``/``.yml`` file.

    Raises
    ------
    ScenarioError
        For an invalid document (file, key path and allowed values in the message),
        and for a file past the loader's bounds (see the module docstring), a duplicate
        key or a file that is not UTF-8.
    FileNotFoundError
        For an unknown name or a missing file (the message lists the built-in names).
    """
    text = str(name_or_path)
    path = Path(text)
    if path.suffix not in (".yaml", ".yml"):
        if text not in scenario_names():
            raise FileNotFoundError(f"unknown scenario {text!r}; built-in scenarios: "
                                    f"{', '.join(scenario_names())} (or give a .yaml path)")
        path = builtin_dir() / f"{text}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"scenario file {str(path)!r} not found")
    return scenario_from_mapping(_read_yaml(path), name=path.stem, source=str(path))


class _Refused(yaml.YAMLError):
    """A document the bounded loader will not read: ``problem`` and the ``allowed`` text."""

    def __init__(self, problem: str, allowed: str) -> None:
        super().__init__(problem)
        self.problem, self.allowed = problem, allowed


_MERGE_TAG = "tag:yaml.org,2002:merge"


class _BoundedLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses nesting past :data:`MAX_DEPTH` and duplicate keys.

    The composer is recursive (one Python frame per level), so a deep ``[[[...``
    would end in a RecursionError; the depth is counted as it composes. Aliases are
    measured afterwards on the data (:func:`_bounds_problem`).
    """

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                line = self.peek_event().start_mark.line + 1
                raise _Refused(f"refused: nested deeper than {MAX_DEPTH} levels (line {line})",
                               _BOUNDS_ALLOWED)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            first: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == _MERGE_TAG or not isinstance(key_node, yaml.ScalarNode):
                    continue  # merged keys may be overridden; complex keys fail later
                key = self.construct_object(key_node)
                line = key_node.start_mark.line + 1
                if key in first:
                    raise _Refused(f"duplicate key {_excerpt(key)} on line {line} (first on "
                                   f"line {first[key]})", "each key once in a mapping")
                first[key] = line
        return super().construct_mapping(node, deep=deep)


def _read_yaml(path: Path) -> Any:
    """The YAML document of ``path``, read within the bounds (see the module docstring)."""
    source = str(path)
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ScenarioError(source, "", f"refused: the file has {size:,} bytes, more than "
                            f"{MAX_FILE_BYTES:,}", _BOUNDS_ALLOWED)
    with path.open("rb") as stream:
        raw = stream.read(MAX_FILE_BYTES + 1)
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(source, "", f"refused: the file has more than "
                            f"{MAX_FILE_BYTES:,} bytes", _BOUNDS_ALLOWED)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise ScenarioError(source, "", f"not UTF-8 text: byte 0x{raw[exc.start]:02x} at "
                            f"offset {exc.start} (line {line})",
                            "a UTF-8 YAML file") from None
    loader = _BoundedLoader(text)
    loader.name = source  # YAML error marks name the file
    try:
        return loader.get_single_data()
    except _Refused as exc:
        raise ScenarioError(source, "", exc.problem, exc.allowed) from None
    except yaml.YAMLError as exc:
        raise ScenarioError(source, "", f"not valid YAML: {_clip(str(exc))}",
                            "a YAML mapping") from exc
    except (ValueError, TypeError, OverflowError) as exc:  # a scalar the constructor rejects
        raise ScenarioError(source, "", f"not valid YAML: {_clip(str(exc))}",
                            "a YAML mapping") from exc
    finally:
        loader.dispose()


def list_scenarios() -> list[tuple[str, str]]:
    """``(name, description)`` of every built-in scenario, default first."""
    return [(name, load_scenario(name).description) for name in scenario_names()]


# ----------------------------------------------------------------------------- documentation


def schema_reference() -> str:
    """Markdown tables of every key: path, type / allowed values, default, unit, meaning."""
    lines: list[str] = []
    sections: list[tuple[str, type]] = [("", Scenario)]
    seen: set[type] = set()
    while sections:
        prefix, cls = sections.pop(0)
        if cls in seen:
            continue
        seen.add(cls)
        title = prefix or "top level"
        tag = getattr(cls, "TAG", None)
        lines += [f"### `{title}`" + (f" (type: `{tag}`)" if tag else ""), "",
                  (cls.__doc__ or "").strip().splitlines()[0], "",
                  "| key | allowed values | default | unit | meaning |",
                  "|---|---|---|---|---|"]
        hints = typing.get_type_hints(cls)
        for f in fields(cls):
            if f.metadata.get("internal") or f.name == "overrides":
                continue
            hint = hints[f.name]
            key = f"{prefix}.{f.name}" if prefix else f.name
            inner, _ = _strip_none(hint)
            args = typing.get_args(inner)
            if isinstance(inner, type) and dataclasses.is_dataclass(inner):
                sections.append((key, inner))
            elif typing.get_origin(inner) in (typing.Union, types.UnionType):
                sections.extend((key, a) for a in args)
            elif (typing.get_origin(inner) is tuple and args and isinstance(args[0], type)
                  and dataclasses.is_dataclass(args[0])):
                sections.append((f"{key}[i]", args[0]))
            lines.append(f"| `{f.name}` | {describe_type(hint, f.metadata)} | "
                         f"{_default_text(f)} | {f.metadata.get('unit') or ''} | "
                         f"{f.metadata['doc'].replace('|', chr(92) + '|')} |")
        extra = getattr(cls, "EXTRA", None)
        if extra is not None:
            lines.append(f"| *any `{extra.__name__}` field* | as that class validates | "
                         f"the preset's | | {_meta(cls, 'overrides')['doc']} |")
        lines.append("")
    return "\n".join(lines)


def _default_text(f: dataclasses.Field) -> str:
    if f.default is not _REQUIRED:
        value = f.default
    elif callable(f.default_factory):
        value = f.default_factory()
    else:
        return "required"
    if dataclasses.is_dataclass(value):
        return "(section)"
    return f"`{_short(_dump(value))}`"


def _short(value: object) -> str:
    """JSON text with floats to 6 significant digits."""
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return "[" + ", ".join(_short(v) for v in value) + "]"
    return json.dumps(value)
