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

The code sits in three modules, all re-exported here: the reader (field metadata,
YAML loading within the bounds, :class:`ScenarioError` and the wrapping of simulator
errors: :mod:`scenarios.schema_reader`), the sections (:mod:`scenarios.sections`), and
this one: :class:`Scenario` with its builders, loading and listing, and
:func:`schema_reference`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

import adtrack
from adtrack.config import TrackerConfig
from adtrack.fields import (
    describe_type,
    excerpt,
    field_rows,
    meta_of,
    required,
    spec,
    strip_none,
)
from adtrack.interface import check_spec
from envs.loop import LoopConfig
from envs.mavlink import BridgeConfig
from envs.servo import ServoConfig
from scenarios import DEFAULT_SCENARIO
from scenarios.schema_reader import (
    BOUNDS_ALLOWED,
    MAX_DEPTH,
    MAX_EXCERPT_CHARS,
    MAX_FILE_BYTES,
    MAX_NODES,
    REQUIRED,
    Reader,
    Rewrap,
    ScenarioError,
    bounds_problem,
    dump,
    field_meta,
    no_overrides,
    read_yaml,
    section_values,
)
from scenarios.sections import (
    OUTCOMES,
    CameraSection,
    DroneSection,
    EvasiveFlightSection,
    ExpectationSection,
    GimbalSection,
    IspSection,
    LampsSection,
    LayoutSection,
    LightingSection,
    MotionSection,
    OcclusionSection,
    RegressionSection,
    RoadMotionSection,
    SensorSection,
    SpotlightSection,
    SuccessSection,
    TargetSection,
    TrackerSection,
    WaypointMotionSection,
    WindSection,
    WorldSection,
)
from sim.camera import CameraConfig, GimbalConfig
from sim.isp import IspConfig, isp_preset
from sim.lights import SpotLight
from sim.nightcam import (
    Environment,
    LightingConfig,
    NightCameraConfig,
    environment_preset,
)
from sim.presets import TARGETS, world_config
from sim.sensor import SensorConfig, sensor_preset
from sim.session import SessionConfig
from sim.targets import TargetSpec
from sim.world import DroneStart, EmissiveConfig, LampConfig, WorldConfig

#: Package holding the built-in scenario files.
_PACKAGE = "scenarios"

#: ``world.layout`` keys that override ``sim.world.EmissiveConfig`` fields.
_EMISSIVE_KEYS = ("window_lit_fraction", "sign_fraction", "strip_fraction")


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    Build with :func:`load_scenario` (from a file or a built-in name) or
    :func:`scenario_from_mapping`. To change values with validation, edit
    :meth:`to_dict` and pass it to :func:`scenario_from_mapping` (what ``adtrack run``
    does with its options). ``name`` and ``source`` are not keys of the file: the
    name is the file's stem, the source its path.
    """

    description: str = required("One-line description (shown by adtrack scenarios).")
    seed: int = spec(0, "Episode seed (target routes, wind, sensor noise); adtrack run "
                        "--seed overrides it.", low=0)
    duration_s: float = spec(30.0, "Simulated duration of a run.", unit="s", low=0.0,
                             high=3600.0, low_open=True)
    world: WorldSection = field(default_factory=WorldSection, metadata=meta_of("World."))
    lighting: LightingSection = field(default_factory=LightingSection,
                                     metadata=meta_of("Lighting."))
    camera: CameraSection = field(default_factory=CameraSection, metadata=meta_of("Camera."))
    sensor: SensorSection = field(default_factory=SensorSection, metadata=meta_of("Sensor."))
    isp: IspSection = field(default_factory=IspSection,
                            metadata=meta_of("Image processing after the sensor."))
    drone: DroneSection = field(default_factory=DroneSection,
                               metadata=meta_of("Chasing drone start."))
    targets: tuple[TargetSection, ...] = spec((), "targets[0] replaces the preset's target; "
                                                  "the rest are extra distractors; empty: the "
                                                  "preset's target.")
    tracker: TrackerSection = field(default_factory=TrackerSection, metadata=meta_of("Tracker."))
    controller: Mapping[str, Any] = field(default_factory=no_overrides, metadata={**meta_of(
        "Visual-servo settings: any envs.servo.ServoConfig field (see docs/envs.md)."),
        "keys_of": ServoConfig})
    success: SuccessSection = field(default_factory=SuccessSection,
                                   metadata=meta_of("Success criteria."))
    regression: RegressionSection = field(default_factory=RegressionSection,
                                         metadata=meta_of("Regression-suite runs and "
                                                           "expected outcomes."))
    mavlink: Mapping[str, Any] = field(default_factory=no_overrides, metadata={**meta_of(
        "MAVLink bridge settings: any envs.mavlink.BridgeConfig field (see docs/mavlink.md); "
        "empty or url null: no bridge (adtrack run --mavlink URL sets url)."),
        "keys_of": BridgeConfig})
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
            overrides = {k: v for k, v in section_values(self.world.layout).items()
                         if v is not None}
            glow = {k: overrides.pop(k) for k in _EMISSIVE_KEYS if k in overrides}
            with self._sim_errors("lighting.lamps"):
                lamps = self._lamps(layout.lamps)
            if glow:
                overrides["emissive"] = replace(layout.emissive or EmissiveConfig(), **glow)
            layout = replace(layout, lamps=lamps, **overrides)
            wind = replace(base.wind, **{k: v for k, v in section_values(self.world.wind).items()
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
        return dump(self)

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
        overrides = {k: v for k, v in section_values(self.lighting.lamps).items() if v is not None}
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

    def _sim_errors(self, path: str) -> Rewrap:
        return Rewrap(self.source, path)


def _accepts(build: Any, key: str, value: object) -> bool:
    try:
        build(**{key: value})
    except (ValueError, TypeError):
        return False
    return True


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
    problem = bounds_problem(data)
    if problem is not None:
        raise ScenarioError(source, "", f"refused: {problem}", BOUNDS_ALLOWED)
    scenario = replace(Reader(source).section(Scenario, data, ""), name=name, source=source)
    scenario.world_config()
    scenario.camera_config()
    scenario.night_camera_config()
    _check_tracker(scenario)
    scenario.tracker_config()
    _check_controller(scenario)
    _check_mavlink(scenario)
    _check_regression(scenario)
    return scenario


def _check_regression(scenario: Scenario) -> None:
    """One expectation per tracker, each with at least one bound, all of its outcome."""
    seen: set[str] = set()
    fail = Reader(scenario.source).fail
    for i, expectation in enumerate(scenario.regression.expect):
        path = f"regression.expect[{i}]"
        if expectation.tracker in seen:
            fail(f"{path}.tracker", f"a second expectation for {expectation.tracker!r}",
                 "one expectation per tracker")
        seen.add(expectation.tracker)
        try:
            check_spec(expectation.tracker)
        except ValueError as exc:
            fail(f"{path}.tracker", f"got {excerpt(expectation.tracker)}", str(exc))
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
        raise ScenarioError(scenario.source, "tracker.preset", f"got {excerpt(section.preset)}",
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
    with Rewrap(scenario.source, "controller", f"keys {known} (see docs/envs.md)"):
        ServoConfig.from_mapping(dict(scenario.controller))


def _check_mavlink(scenario: Scenario) -> None:
    """Validate ``mavlink`` with ``envs.mavlink.BridgeConfig.from_mapping``."""
    known = ", ".join(f.name for f in fields(BridgeConfig))
    with Rewrap(scenario.source, "mavlink", f"keys {known} (see docs/mavlink.md)"):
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
    return scenario_from_mapping(read_yaml(path), name=path.stem, source=str(path))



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
            inner, _ = strip_none(hint)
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
            rows = field_rows(extra)
            allowed = "as listed below" if rows else "as that class validates"
            lines.append(f"| *any `{extra.__name__}` field* | {allowed} | "
                         f"the preset's | | {field_meta(cls, 'overrides')['doc']} |")
            if rows:
                lines += _key_table(f"Override keys of `{prefix}`", extra, "the preset's value")
        for f in fields(cls):
            keys_of = f.metadata.get("keys_of")
            if keys_of is not None:
                lines += _key_table(f"Keys of `{f.name}`", keys_of,
                                    f"the `{keys_of.__name__}` default")
        lines.append("")
    return "\n".join(lines)


def _key_table(title: str, config: type, default: str) -> list[str]:
    """Markdown lines of a table of the keys a mapping takes from ``config``'s field specs."""
    lines = ["", f"{title} (`{config.__name__}` fields; default: {default}; limits between "
                 f"keys are checked when the `{config.__name__}` is built):", "",
             "| key | allowed values | unit | meaning |", "|---|---|---|---|"]
    return lines + [f"| `{row['name']}` | {row['allowed']} | {row['unit']} | "
                    f"{row['doc'].replace('|', chr(92) + '|')} |" for row in field_rows(config)]


def _default_text(f: dataclasses.Field) -> str:
    if f.default is not REQUIRED:
        value = f.default
    elif callable(f.default_factory):
        value = f.default_factory()
    else:
        return "required"
    if dataclasses.is_dataclass(value):
        return "(section)"
    return f"`{_short(dump(value))}`"


def _short(value: object) -> str:
    """JSON text with floats to 6 significant digits."""
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return "[" + ", ".join(_short(v) for v in value) + "]"
    return json.dumps(value)


__all__ = ["MAX_DEPTH", "MAX_EXCERPT_CHARS", "MAX_FILE_BYTES", "MAX_NODES", "OUTCOMES",
           "CameraSection", "DroneSection", "EvasiveFlightSection", "ExpectationSection",
           "GimbalSection", "IspSection", "LampsSection", "LayoutSection", "LightingSection",
           "MotionSection", "OcclusionSection", "RegressionSection", "RoadMotionSection",
           "Scenario", "ScenarioError", "SensorSection", "SpotlightSection", "SuccessSection",
           "TargetSection", "TrackerSection", "WaypointMotionSection", "WindSection",
           "WorldSection", "builtin_dir", "describe_type", "list_scenarios", "load_scenario",
           "scenario_from_mapping", "scenario_names", "schema_reference"]
