"""Scenario schema: built-in files load, defaults, and every error names file, key path, allowed."""

from __future__ import annotations

import dataclasses
import math
import pickle
from pathlib import Path

import numpy as np
import pytest
import yaml

from adtrack.config import PlusConfig
from scenarios.schema import (
    DEFAULT_SCENARIO,
    Scenario,
    ScenarioError,
    builtin_dir,
    list_scenarios,
    load_scenario,
    scenario_from_mapping,
    schema_reference,
)
from sim.isp import IspConfig
from sim.presets import world_config
from sim.sensor import SensorConfig, sensor_preset
from sim.targets import EvasiveFlight, RoadMotion, WaypointMotion
from sim.world import build_layout

REQUIRED = ("urban_night_car", "pedestrian_street_lamps", "bridge_occlusion",
            "evasive_drone_dusk", "far_low_res", "lamp_flicker_glare", "moonless_spotlight",
            "day_control")
DOCS = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"


def minimal(**extra: object) -> dict[str, object]:
    return {"description": "test", **extra}


def error_of(data: object, source: str = "case.yaml") -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        scenario_from_mapping(data, source=source)
    return info.value


# ----------------------------------------------------------------------------- built-ins


def test_builtins_listed_with_default_first() -> None:
    listed = list_scenarios()
    names = [name for name, _ in listed]
    assert names[0] == DEFAULT_SCENARIO == "urban_night_car"
    assert set(REQUIRED) <= set(names)
    for name, description in listed:
        assert description and "\n" not in description, name
        assert (builtin_dir() / f"{name}.yaml").is_file()


@pytest.mark.parametrize("name", REQUIRED)
def test_builtin_loads_and_builds_sim_configs(name: str) -> None:
    scenario = load_scenario(name)
    assert scenario.name == name
    assert scenario.source.endswith(f"{name}.yaml")
    world = scenario.world_config()
    camera = scenario.camera_config()
    assert (camera.width, camera.height) == (scenario.camera.width, scenario.camera.height)
    assert scenario.frames == round(scenario.duration_s * scenario.camera.fps)
    night = scenario.night_camera_config()
    # The world and the night camera see the same sky.
    assert world.ambient == night.environment.ambient
    # The file's own keys survive a dump/reload.
    again = scenario_from_mapping(scenario.to_dict(), name=name, source=scenario.source)
    assert again == scenario


def test_load_by_path_and_default(tmp_path: Path) -> None:
    assert load_scenario().name == DEFAULT_SCENARIO
    path = tmp_path / "mine.yaml"
    path.write_text("description: my own\nduration_s: 2\n")
    scenario = load_scenario(path)
    assert (scenario.name, scenario.duration_s, scenario.source) == ("mine", 2.0, str(path))


def test_unknown_name_lists_builtins() -> None:
    with pytest.raises(FileNotFoundError, match="urban_night_car"):
        load_scenario("no_such_scenario")


def test_scenario_specifics() -> None:
    day = load_scenario("day_control")
    assert day.tracker.preset == "adtrack_allday"
    assert day.world_config().sun is not None
    spot = load_scenario("moonless_spotlight").world_config().drone_spotlight
    assert spot is not None
    # Beam pitched 35 deg down in the body frame (x forward, z up).
    assert spot.direction == pytest.approx((math.cos(math.radians(35)), 0.0,
                                            -math.sin(math.radians(35))))
    glare = load_scenario("lamp_flicker_glare")
    assert glare.night_camera_config().lighting.glare_fraction == 0.25
    lamps = glare.world_config().layout.lamps
    assert lamps.intensity_cd == 6000.0
    assert (lamps.flicker, lamps.flicker_fraction) == ("failing", 0.33)
    assert len(glare.world_config().distractors) == len(world_config("urban_night").distractors) + 2
    drone = load_scenario("evasive_drone_dusk").world_config()
    assert drone.target.kind == "drone" and isinstance(drone.target.motion, EvasiveFlight)
    assert drone.distractors == ()
    walker = load_scenario("pedestrian_street_lamps").world_config().target
    assert walker.kind == "pedestrian" and walker.motion.lane == "pavement"


def test_bridge_scenario_drives_under_the_deck() -> None:
    """The waypoint path crosses the bridge deck's footprint (an independent check)."""
    world = load_scenario("bridge_occlusion").world_config()
    deck = next(b for b in build_layout(world.layout).bridge if b.name == "bridge deck")
    motion = world.target.motion
    assert isinstance(motion, WaypointMotion)
    a, b = np.asarray(motion.waypoints[0]), np.asarray(motion.waypoints[1])
    lo = np.asarray(deck.centre) - np.asarray(deck.half)
    hi = np.asarray(deck.centre) + np.asarray(deck.half)
    # The first leg is along x at a constant y inside the deck's y span, crossing its x span.
    assert a[1] == b[1] and lo[1] < a[1] < hi[1]
    assert a[0] < lo[0] and b[0] > hi[0]
    # Car roof (1.48 m) well below the deck's underside.
    assert lo[2] > 1.48 + 3.0


# ----------------------------------------------------------------------------- defaults


def test_defaults_follow_the_world_preset() -> None:
    scenario = scenario_from_mapping(minimal())
    assert (scenario.seed, scenario.duration_s, scenario.camera.fps) == (0, 30.0, 25.0)
    assert (scenario.camera.width, scenario.camera.height) == (320, 240)
    world = scenario.world_config()
    preset = world_config("urban_night")
    assert world.target == preset.target and world.distractors == preset.distractors
    assert world.layout == preset.layout and world.wind == preset.wind
    assert scenario.sensor_config() == sensor_preset("urban_night")
    assert scenario.tracker.preset == "adtrack"
    # Gimbal aimed at the target from 15 m behind, 12 m up.
    assert scenario.initial_pitch_rad == pytest.approx(-math.atan2(12.0, 15.0))


def test_overrides_reach_the_sim_configs() -> None:
    scenario = scenario_from_mapping(minimal(
        world={"preset": "moonless_rural", "distractors": False, "layout": {"trees": 5},
               "wind": {"mean_mps": [1, 2, 0]}},
        lighting={"ambient_lux": 0.5, "lamps": {"on": True, "intensity_cd": 100}},
        sensor={"gain_max": 48, "white_balance": [1, 1.1, 1.2]},
        camera={"hfov_deg": 90, "gimbal": {"initial_pitch_deg": -20}},
        drone={"position": [1, 2, 30], "yaw_deg": 90},
        targets=[{"kind": "car", "motion": {"type": "road", "cruise_speed_mps": 5,
                                             "evade_radius_m": 20}}],
        tracker={"preset": "bacf", "learning_rate": 0.02},
    ))
    world = scenario.world_config()
    assert world.distractors == () and world.layout.trees == 5
    assert world.wind.mean_mps == (1.0, 2.0, 0.0)
    assert world.ambient.illuminance_lux == 0.5
    # The rural preset has no lamps: the overrides create them.
    assert world.layout.lamps is not None and world.layout.lamps.intensity_cd == 100.0
    assert world.drone_start.position == (1.0, 2.0, 30.0)
    assert world.drone_start.yaw_ned == pytest.approx(math.pi / 2)
    assert world.target.motion == RoadMotion(cruise_speed_mps=5.0, evade_radius_m=20.0)
    sensor = scenario.sensor_config()
    assert sensor.gain_max == 48 and sensor.white_balance == (1.0, 1.1, 1.2)
    assert sensor.exposure_s == sensor_preset("moonless_rural").exposure_s
    camera = scenario.camera_config()
    assert camera.hfov_rad == pytest.approx(math.pi / 2)
    assert camera.gimbal.initial_pitch_rad == pytest.approx(math.radians(-20))
    tracker = scenario.tracker_config()
    assert tracker.learning_rate == 0.02 and tracker.enhance == "never"


def test_scenario_is_frozen() -> None:
    scenario = scenario_from_mapping(minimal())
    with pytest.raises(dataclasses.FrozenInstanceError):
        scenario.seed = 3  # type: ignore[misc]
    with pytest.raises(TypeError):
        scenario.controller["yaw_gain"] = 1.0  # type: ignore[index]


# ----------------------------------------------------------------------------- errors


@pytest.mark.parametrize(("data", "path", "allowed"), [
    # unknown keys, top level and nested: the allowed keys are listed
    (minimal(colour=1), "colour", "seed, duration_s, world"),
    (minimal(world={"presett": "day"}), "world.presett", "preset, distractors, physics_hz"),
    (minimal(targets=[{}, {"motion": {"type": "road", "speed_mps": 3}}]),
     "targets[1].motion.speed_mps", "cruise_speed_mps, lane"),
    (minimal(sensor={"gainn": 2}), "sensor.gainn", "any SensorConfig field"),
    (minimal(tracker={"lr": 2}), "tracker.lr", "learning_rate"),
    (minimal(controller={"yaw_gainz": 2}), "controller.yaw_gainz", "yaw_gain, yaw_integral_gain"),
    (minimal(mavlink={"sysid": 3}), "mavlink.sysid", "url, system_id"),
    # wrong types
    (minimal(seed="3"), "seed", "an integer in [0, inf)"),
    (minimal(seed=1.5), "seed", "an integer"),
    (minimal(duration_s=True), "duration_s", "a number in (0, 3600]"),
    (minimal(world="urban"), "world", "a mapping with keys preset"),
    (minimal(world={"distractors": "yes"}), "world.distractors", "true or false"),
    (minimal(targets={"kind": "car"}), "targets", "a list of"),
    (minimal(drone={"position": [1, 2]}), "drone.position", "a list of 3 numbers"),
    (minimal(camera={"width": None}), "camera.width", "an integer in [16, 4096]"),
    (minimal(description=None), "description", "a string"),
    # out of range / not a choice
    (minimal(duration_s=0), "duration_s", "(0, 3600]"),
    (minimal(camera={"gimbal": {"initial_pitch_deg": -95}}), "camera.gimbal.initial_pitch_deg",
     "[-90, 30]"),
    (minimal(world={"preset": "mars"}), "world.preset", "'urban_night', 'dusk'"),
    (minimal(targets=[{"colour": [0.1, 0.2, 1.5]}]), "targets[0].colour[2]", "[0, 1]"),
    (minimal(targets=[{"kind": "truck"}]), "targets[0].kind", "'car', 'pedestrian', 'drone'"),
    (minimal(targets=[{"motion": {"type": "teleport"}}]), "targets[0].motion.type",
     "'road', 'waypoints', 'evasive_flight'"),
    (minimal(targets=[{"motion": {"cruise_speed_mps": 3}}]), "targets[0].motion.type", "'road'"),
    (minimal(targets=[{"motion": {"type": "waypoints", "waypoints": [[0, 0, 0], [1, 0, 0]]}}]),
     "targets[0].motion.speeds_mps", "a list of at least 2"),
    (minimal(targets=[{"motion": {"type": "waypoints", "waypoints": [[0, 0, 0]],
                                  "speeds_mps": [1]}}]),
     "targets[0].motion.waypoints", "at least 2"),
    # keys taken from a world config report its range; the keys that bound the work of a
    # file (scenery size, lamp count, path length) keep their tighter section ranges
    (minimal(lighting={"lamps": {"dim_level": 1.0}}), "lighting.lamps.dim_level",
     "a number in [0, 1) or null"),
    (minimal(world={"wind": {"gust_sigma_mps": [1, -1, 0]}}), "world.wind.gust_sigma_mps[1]",
     "[0, inf)"),
    (minimal(world={"layout": {"trees": 5000}}), "world.layout.trees", "[0, 2000]"),
    (minimal(lighting={"lamps": {"spacing_m": 0.01}}), "lighting.lamps.spacing_m", "[5, 500]"),
    (minimal(targets=[{"motion": {"type": "waypoints", "waypoints": [[0, 0, 0], [1e9, 0, 0]],
                                  "speeds_mps": [1, 1]}}]),
     "targets[0].motion.waypoints[1][0]", "[-2000, 2000]"),
    # override keys are checked against their config field's spec
    (minimal(sensor={"gain_max": 0.5}), "sensor.gain_max", "a number in [1, inf)"),
    (minimal(sensor={"white_balance": [1, 2]}), "sensor.white_balance", "a list of 3 numbers"),
    (minimal(sensor={"adc_bits": 12.5}), "sensor.adc_bits", "an integer in [8, 16]"),
    (minimal(isp={"denoise": "nlmeans"}), "isp.denoise", "'none', 'gaussian', 'bilateral'"),
    (minimal(isp={"jpeg_quality": 0}), "isp.jpeg_quality", "an integer in [1, 100] or null"),
    (minimal(lighting={"glare_sigma_px": 60}), "lighting.glare_sigma_px", "(0, 50]"),
    (minimal(tracker={"preset": "bacf", "learning_rate": "fast"}), "tracker.learning_rate",
     "a number"),
    (minimal(controller={"max_yaw_rate": 0}), "controller.max_yaw_rate", "a number in (0, inf)"),
    (minimal(controller={"search_pitch_rad": [-1.2]}), "controller.search_pitch_rad",
     "a list of 2 numbers"),
    (minimal(mavlink={"stop_mode": "HOVER"}), "mavlink.stop_mode", "'LOITER', 'RTL'"),
    (minimal(mavlink={"system_id": 256}), "mavlink.system_id", "an integer in [1, 255]"),
    (minimal(controller="fast"), "controller", "a mapping of ServoConfig fields"),
    # limits between keys are the config's own, checked when it is built
    (minimal(controller={"min_height_m": 50, "max_height_m": 10}), "controller",
     "keys yaw_gain"),
    # values only the simulator can judge are reported at their key
    (minimal(sensor={"gain": 1000}), "sensor.gain", "what the message before states"),
    (minimal(targets=[{"kind": "drone", "motion": {"type": "road"}}]), "targets[0]",
     "what the message before states"),
    (minimal(lighting={"lamps": {"mains_hz": 55}}), "lighting.lamps", "message"),
    (minimal(lighting={"lamps": {"flicker": "strobe"}}), "lighting.lamps.flicker",
     "'none', 'mains', 'failing'"),
    (minimal(targets=[{"motion": {"type": "road", "cruise_speed_mps": 20,
                                  "evade_speed_mps": 10}}]), "targets[0]", "message"),
])
def test_error_names_file_path_and_allowed(data: dict, path: str, allowed: str) -> None:
    error = error_of(data)
    assert error.source == "case.yaml"
    assert error.path == path
    assert allowed in error.allowed
    text = str(error)
    assert text.startswith(f"case.yaml: {path}: ")
    assert f"allowed: {error.allowed}" in text


def test_missing_description() -> None:
    error = error_of({"seed": 1})
    assert (error.path, error.problem) == ("description", "missing required key")


def test_document_must_be_a_mapping() -> None:
    assert error_of(["description", "x"]).path == ""
    assert "expected a mapping" in error_of(None).problem


def test_file_errors_name_the_file(tmp_path: Path) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text(yaml.safe_dump({"description": "x", "camera": {"fps": 0}}))
    with pytest.raises(ScenarioError, match=rf"^{path}: camera\.fps: got 0; allowed: a number"):
        load_scenario(path)
    path.write_text("description: [unclosed\n")
    with pytest.raises(ScenarioError, match="not valid YAML") as info:
        load_scenario(path)
    assert info.value.source == str(path)


def test_yaml_is_safe_loaded(tmp_path: Path) -> None:
    path = tmp_path / "evil.yaml"
    path.write_text("description: !!python/object/apply:os.system ['true']\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(path)


# ----------------------------------------------------------------------------- docs


def test_docs_hold_the_generated_reference() -> None:
    reference = schema_reference()
    for key in ("`targets[i].motion` (type: `waypoints`)", "| `cruise_speed_mps` |",
                "| `glare_fraction` |", "*any `SensorConfig` field*"):
        assert key in reference
    assert reference in DOCS.read_text(encoding="utf-8"), \
        "docs/scenarios.md is out of date: paste scenarios.schema.schema_reference() into it"


def test_every_schema_key_is_documented() -> None:
    reference = schema_reference()
    for f in dataclasses.fields(Scenario):
        if not f.metadata.get("internal"):
            assert f"| `{f.name}` |" in reference


def test_reference_lists_the_override_keys_from_the_config_specs() -> None:
    reference = schema_reference()
    assert "| `gain_max` | a number in [1, inf) |  | Largest total analogue" in reference
    assert "| `tone_black` | a number in [0, 0.5) |  | Input level mapped to black" in reference
    for config in (SensorConfig, IspConfig):
        for f in dataclasses.fields(config):
            assert f"| `{f.name}` |" in reference, f.name


def test_override_values_are_kept_as_written_and_normalised_by_the_config() -> None:
    # The reader checks an override against its field's spec but keeps the value as
    # written, so a scenario's dump (and its sweep digest) is what the file says; the
    # config built from it normalises (48 -> 48.0, a list -> a tuple).
    scenario = scenario_from_mapping(minimal(sensor={"gain_max": 48,
                                                     "white_balance": [1, 1.1, 1.2]}))
    assert dict(scenario.sensor.overrides) == {"gain_max": 48, "white_balance": (1, 1.1, 1.2)}
    assert type(scenario.sensor.overrides["gain_max"]) is int
    assert scenario.to_dict()["sensor"]["gain_max"] == 48
    config = dataclasses.replace(SensorConfig(), **scenario.sensor.overrides)
    assert type(config.gain_max) is float and config.white_balance == (1.0, 1.1, 1.2)


def test_tracker_plus_takes_a_mapping_of_plus_config_fields() -> None:
    # TrackerConfig.plus holds a config: in a file it is a mapping of PlusConfig fields,
    # read like a section (each key at its path, the config's own limits at theirs)
    scenario = scenario_from_mapping(minimal(tracker={"preset": "adtrack",
                                                      "plus": {"illumination": "sequence",
                                                               "bright_margin": 2}}))
    assert scenario.tracker_config().plus == PlusConfig(illumination="sequence",
                                                        bright_margin=2.0)
    again = scenario_from_mapping(scenario.to_dict(), source="again.yaml")
    assert again.tracker_config() == scenario.tracker_config()
    for plus, path, allowed in [({"illumination": "daily"}, "tracker.plus.illumination",
                                 "one of 'frame', 'sequence'"),
                                ({"illumination_step": 0.5}, "tracker.plus.illumination_step",
                                 "0 (off) or > 1"),
                                ({"bright": 2}, "tracker.plus.bright", "bright_margin"),
                                ("on", "tracker.plus", "a mapping with keys illumination")]:
        error = error_of(minimal(tracker={"preset": "adtrack", "plus": plus}))
        assert error.path == path
        assert allowed in error.allowed


def test_scenarios_pickle_for_worker_processes() -> None:
    # Process pools (sweeps, vectorised envs) send scenarios to workers by pickling.
    for name in ("urban_night_car", "bridge_occlusion"):
        scenario = load_scenario(name)
        again = pickle.loads(pickle.dumps(scenario))
        assert again == scenario
        assert (again.name, again.source) == (scenario.name, scenario.source)
        assert again.world_config() == scenario.world_config()
