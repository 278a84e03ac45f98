"""The World: reset without rebuild, determinism, layout geometry, lights, spawn errors."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pybullet as p
import pytest

from sim.control import PursuitGains, VelocitySetpoint, pursuit_setpoint
from sim.lights import SpotLight
from sim.presets import PRESET_NAMES, world_config
from sim.targets import EvasiveFlight, RoadMotion, TargetSpec, WaypointMotion
from sim.wind import WindConfig
from sim.world import (
    JUNCTION_Z,
    PAVEMENT_M,
    DroneStart,
    LampConfig,
    LayoutConfig,
    World,
    WorldConfig,
    build_layout,
)

SMALL = LayoutConfig(blocks=(2, 2), trees=12)
PAINT = (0.5, 0.05, 0.04)
CONFIG = WorldConfig(
    target=TargetSpec("car", RoadMotion(), colour=PAINT, name="target car"),
    distractors=(
        TargetSpec("car", RoadMotion(), colour=(0.1, 0.1, 0.4), name="other car"),
        TargetSpec("drone", EvasiveFlight(start=(0.0, 35.0, 15.0)), name="uav"),
    ),
    layout=SMALL,
    wind=WindConfig(mean_mps=(2.0, 0.0, 0.0), gust_sigma_mps=(0.8, 0.8, 0.2)),
)


@pytest.fixture(scope="module")
def world():
    with World(CONFIG, seed=11) as w:
        yield w


def record(world, seconds=1.0):
    world.drone.set_velocity_setpoint(VelocitySetpoint(vx_forward=3.0, yaw_rate=0.3))
    rows = []
    for _ in range(round(seconds * world.physics_hz)):
        world.step()
        rows.append(np.concatenate([world.drone.state().position,
                                    *[t.position for t in world.targets]]))
    return np.array(rows)


def test_reset_keeps_the_client_and_bodies(world):
    bodies = p.getNumBodies(physicsClientId=world.client)
    ids = (world.drone.body_id, *[t.body_id for t in world.targets], *world.static_body_ids)
    for _ in range(20):
        world.step()
    world.reset(5)
    assert p.isConnected(world.client)
    assert p.getNumBodies(physicsClientId=world.client) == bodies
    assert (world.drone.body_id, *[t.body_id for t in world.targets],
            *world.static_body_ids) == ids
    assert world.time_s == 0.0
    params = p.getPhysicsEngineParameters(physicsClientId=world.client)
    assert params["fixedTimeStep"] == pytest.approx(1.0 / world.physics_hz)
    assert params["gravityAccelerationZ"] == pytest.approx(-9.80665)


def test_same_seed_same_trajectory_fresh_or_after_reset(world):
    world.reset(3)
    other = record(world)
    world.reset(7)
    after_reset = record(world)
    with World(CONFIG, seed=7) as fresh:
        first = record(fresh)
    assert np.array_equal(first, after_reset)
    assert not np.allclose(first, other)


def test_reset_without_seed_continues_the_episode_sequence(world):
    world.reset(21)
    world.reset()
    second = world.targets[0].position.copy()
    world.reset(21)
    first = world.targets[0].position.copy()
    world.reset()
    assert np.array_equal(world.targets[0].position, second)
    assert not np.array_equal(first, second)


def test_step_advances_time(world):
    world.reset(1)
    for _ in range(24):
        world.step()
    assert world.time_s == pytest.approx(24 / world.physics_hz)


def test_drone_starts_behind_target_facing_it(world):
    world.reset(2)
    target = world.targets[0]
    state = world.drone.state()
    offset = state.position - target.state.position
    heading = np.array([math.cos(target.yaw), math.sin(target.yaw)])
    assert offset[:2] @ heading == pytest.approx(-CONFIG.drone_start.distance_m)
    assert offset[2] == pytest.approx(CONFIG.drone_start.height_m)
    forward = state.rotation[:, 0]
    assert forward[:2] == pytest.approx(heading)


# ----------------------------------------------------------------------------- layout


def test_buildings_keep_clear_of_roads_and_pavements():
    layout = build_layout(replace(SMALL, blocks=(3, 3)))
    w = layout.graph.width_m
    for b in layout.buildings:
        c, h = np.asarray(b.centre), np.asarray(b.half)
        xs, ys = np.meshgrid(np.linspace(c[0] - h[0], c[0] + h[0], 9),
                             np.linspace(c[1] - h[1], c[1] + h[1], 9))
        footprint = np.column_stack([xs.ravel(), ys.ravel()])
        assert layout.graph.distance_to_centreline(footprint).min() >= w / 2 + PAVEMENT_M
        assert c[2] == pytest.approx(h[2])  # standing on the ground


def test_bridge_spans_a_road_with_clearance():
    layout = build_layout(SMALL)
    deck = next(b for b in layout.bridge if b.name == "bridge deck")
    c, h = np.asarray(deck.centre), np.asarray(deck.half)
    assert layout.graph.distance_to_centreline(c[:2])[0] < 1e-9  # over a road centreline
    assert min(h[:2]) >= 2.5 and max(h[:2]) > layout.graph.width_m / 2 + PAVEMENT_M
    assert c[2] - h[2] - JUNCTION_Z > 5.0  # headroom for traffic
    names = [o.name for o in layout.obstacles()]
    assert "bridge deck" in names and len(names) == len(set(names))


def test_street_lamps_are_spotlights_down_at_each_head(world):
    lamps = world.layout.lamps
    cfg = CONFIG.layout.lamps
    lamp_lights = [lt for lt in world.lights() if lt.name.startswith("lamp ")]
    assert len(lamps) > 10 and len(lamp_lights) == len(lamps)
    for lamp, light in zip(lamps, lamp_lights, strict=True):
        assert isinstance(light, SpotLight)
        assert light.position == pytest.approx(tuple(lamp.head))
        assert light.direction == pytest.approx((0.0, 0.0, -1.0))
        assert light.intensity_cd == cfg.intensity_cd
        kerb = world.layout.graph.distance_to_centreline(lamp.head[:2])[0]
        assert kerb < world.layout.graph.width_m / 2  # the luminaire overhangs the road


def test_lamps_off_and_no_lamps():
    off = replace(CONFIG, layout=replace(SMALL, lamps=LampConfig(on=False)), distractors=())
    none = replace(CONFIG, layout=replace(SMALL, lamps=None), distractors=())
    with World(off) as w_off, World(none) as w_none:
        assert len(w_off.layout.lamps) > 0 and len(w_none.layout.lamps) == 0
        for w in (w_off, w_none):
            assert {lt.name for lt in w.lights()} == {f"target car {s}" for s in (
                "headlight L", "headlight R", "tail light L", "tail light R")}


def test_drone_spotlight_follows_the_drone():
    spot = SpotLight((0.1, 0.0, -0.1), (1.0, 0.0, -1.0), 2000.0, 0.2, 0.4, name="drone spot")
    cfg = replace(CONFIG, drone_spotlight=spot, distractors=())
    with World(cfg, seed=4) as w:
        light = next(lt for lt in w.lights() if lt.name == "drone spot")
        state = w.drone.state()
        mount = state.position + state.rotation @ np.array([0.1, 0.0, -0.1])
        assert light.position == pytest.approx(tuple(mount))
        expected = state.rotation @ np.array([1.0, 0.0, -1.0]) / math.sqrt(2.0)
        assert light.direction == pytest.approx(tuple(expected))


def test_unlit_render_returns_albedo_and_target_segmentation(world):
    world.reset(6)
    target = world.targets[0]
    eye = target.position + np.array([0.0, 0.0, 9.0])
    view = p.computeViewMatrix(eye.tolist(), target.position.tolist(), [0.0, 1.0, 0.0])
    proj = p.computeProjectionMatrixFOV(30.0, 1.0, 0.1, 100.0)
    _, _, rgb, _, seg = p.getCameraImage(
        96, 96, view, proj, lightAmbientCoeff=1.0, lightDiffuseCoeff=0.0,
        lightSpecularCoeff=0.0, shadow=0, renderer=p.ER_TINY_RENDERER,
        physicsClientId=world.client)
    rgb = np.reshape(rgb, (96, 96, 4))[:, :, :3].astype(int)
    seg = np.reshape(seg, (96, 96))
    mask = np.isin(seg, world.body_ids_of_target(0))
    assert mask.sum() > 100
    colours, counts = np.unique(rgb[mask], axis=0, return_counts=True)
    assert tuple(colours[np.argmax(counts)]) == tuple(round(255 * a) for a in PAINT)  # the roof
    road = np.isin(seg, world.static_body_ids) & ~mask
    assert 0.05 * 255 < np.median(rgb[road]) < 0.35 * 255  # asphalt, pavement: dark grey


# ----------------------------------------------------------------------------- bad input


def test_target_spawned_inside_a_building_is_named():
    building = build_layout(SMALL).buildings[0]
    x, y, _ = building.centre
    cfg = replace(CONFIG, target=TargetSpec("car", WaypointMotion(
        ((x, y, 0.0), (x + 100.0, y, 0.0)), (5.0, 5.0)), name="lost car"))
    with pytest.raises(ValueError, match=f"'lost car' \\(car\\) spawned inside {building.name} at "
                                         f"position \\({x:.2f}, {y:.2f}, 0.74\\)"):
        World(cfg)


def test_waypoint_path_through_a_building_is_named():
    building = build_layout(SMALL).buildings[0]
    x, y, _ = building.centre
    path = WaypointMotion(((x - 60.0, y, 0.0), (x + 60.0, y, 0.0)), (5.0, 5.0))
    cfg = replace(CONFIG, target=TargetSpec("pedestrian", path))
    with pytest.raises(ValueError, match=f"waypoint path through {building.name}"):
        World(cfg)


def test_flight_start_inside_a_building_is_named():
    building = build_layout(SMALL).buildings[0]
    x, y, _ = building.centre
    cfg = replace(CONFIG, distractors=(TargetSpec("drone", EvasiveFlight(start=(x, y, 3.0)),
                                                  name="stuck uav"),))
    with pytest.raises(ValueError, match=f"'stuck uav' \\(drone\\) spawned inside "
                                         f"{building.name} at position \\({x:.2f}, {y:.2f}, 3.00"):
        World(cfg)


def test_drone_start_inside_a_building_is_named():
    building = build_layout(SMALL).buildings[0]
    cfg = replace(CONFIG, drone_start=DroneStart(position=(*building.centre[:2], 2.0)))
    with pytest.raises(ValueError, match=f"drone start .* inside {building.name}.*drone_start"):
        World(cfg)


def test_a_drone_start_under_the_bridge_draws_the_targets_again(monkeypatch):
    """pedestrian_street_lamps, episode seed 26: the first draw puts the pedestrian under the
    bridge deck, and the drone (6.18 m up, behind it) inside the deck.
    """
    import sim.world
    from scenarios.schema import load_scenario

    config = load_scenario("pedestrian_street_lamps").world_config()
    world = World(config)
    monkeypatch.setattr(sim.world, "DRONE_START_DRAWS", 1)
    with pytest.raises(ValueError, match=r"drone start at position .* is inside bridge deck "
                                         r"\(spans \(-3\.00, 24\.00, 5\.50\) to"):
        world.reset(26)
    world.reset(0)  # a free first draw: the same episode with one draw or many
    one_draw = world.drone.state().position.copy(), world.targets[0].state.position.copy()
    monkeypatch.undo()
    world.reset(0)
    assert np.array_equal(world.drone.state().position, one_draw[0])
    assert np.array_equal(world.targets[0].state.position, one_draw[1])
    world.reset(26)
    x, y, z = world.drone.state().position
    assert not (-3.0 < x < 3.0 and 24.0 < y < 46.0 and 5.5 - 0.2 < z < 6.5 + 0.2)
    again = World(config)
    again.reset(26)
    assert np.array_equal(again.drone.state().position, world.drone.state().position)
    world.close()
    again.close()


@pytest.mark.parametrize(
    ("factory", "field", "value"),
    [
        (lambda: LayoutConfig(kind="moon"), "LayoutConfig.kind", "'moon'"),
        (lambda: LayoutConfig(blocks=(0, 2)), "LayoutConfig.blocks", "0"),
        (lambda: LayoutConfig(block_m=20.0), "LayoutConfig.block_m", "20.0"),
        (lambda: LayoutConfig(building_height_m=(30.0, 10.0)), "building_height_m", "30.0"),
        (lambda: LampConfig(spacing_m=-3.0), "LampConfig.spacing_m", "-3.0"),
        (lambda: LampConfig(inner_angle_rad=1.3, outer_angle_rad=1.0), "inner_angle_rad", "1.3"),
        (lambda: replace(CONFIG, physics_hz=50), "WorldConfig.physics_hz", "50"),
        (lambda: DroneStart(height_m=0.0), "DroneStart.height_m", "0.0"),
        (lambda: World(CONFIG, seed=-1), "seed", "-1"),
    ],
)
def test_invalid_config_values_name_field_and_value(factory, field, value):
    with pytest.raises(ValueError, match=field) as info:
        factory()
    assert value in str(info.value)


def test_wrong_types_are_type_errors():
    with pytest.raises(TypeError, match=r"WorldConfig\.layout"):
        replace(CONFIG, layout="urban")
    with pytest.raises(TypeError, match=r"WorldConfig\.physics_hz must be an integer .*240\.5"):
        replace(CONFIG, physics_hz=240.5)
    with pytest.raises(TypeError, match="WorldConfig"):
        World("urban_night")


def test_unknown_preset_lists_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown world preset 'noon'.*urban_night.*day"):
        world_config("noon")
    with pytest.raises(ValueError, match="unknown target kind 'boat'"):
        world_config("dusk", target="boat")


def test_presets_build_with_their_lighting():
    counts = {}
    for name in PRESET_NAMES:
        with World(world_config(name), seed=0) as w:
            for _ in range(10):
                w.step()
            lamps = [lt for lt in w.lights() if lt.name.startswith("lamp ")]
            counts[name] = (len(lamps), w.ambient.illuminance_lux, w.sun is not None)
    assert counts["urban_night"][0] > 0 and counts["dusk"][0] > 0
    assert counts["moonless_rural"][0] == 0 and counts["day"][0] == 0
    lux = [counts[n][1] for n in ("moonless_rural", "urban_night", "dusk", "day")]
    assert lux == sorted(lux) and lux[0] < 0.01 and lux[-1] >= 1000.0
    assert counts["day"][2] and not counts["urban_night"][2]


def test_preset_target_kinds():
    for kind in ("pedestrian", "drone"):
        with World(world_config("urban_night", target=kind), seed=1) as w:
            assert w.targets[0].kind == kind
            for _ in range(48):
                w.step()
            assert np.linalg.norm(w.targets[0].velocity) > 0.5


def test_pursuit_setpoint_follows_the_moving_car(world):
    world.reset(8)
    gains = PursuitGains(standoff_m=15.0, height_m=12.0)
    target = world.targets[0]
    gaps, heights, bearings = [], [], []
    for k in range(round(20.0 * world.physics_hz)):
        if k % (world.physics_hz // 30) == 0:  # setpoints at a 30 Hz camera rate
            state = world.drone.state()
            world.drone.set_velocity_setpoint(pursuit_setpoint(
                state.position, state.rotation, target.state.position, target.velocity, gains))
        world.step()
        if k > 5 * world.physics_hz:
            state = world.drone.state()
            sight = target.position[:2] - state.position[:2]
            gaps.append(np.linalg.norm(sight))
            heights.append(state.position[2] - target.state.position[2])
            forward = state.rotation[:2, 0] / np.linalg.norm(state.rotation[:2, 0])  # heading
            bearings.append(math.acos(np.clip(forward @ sight / np.linalg.norm(sight), -1, 1)))
    assert np.median(gaps) == pytest.approx(15.0, abs=1.0)
    assert np.percentile(gaps, 90) < 18.0 and max(gaps) < 20.0
    assert np.all(np.abs(np.asarray(heights) - 12.0) < 0.5)  # no crash into the scenery
    assert np.median(bearings) < 0.05  # looking at the target
