"""The high-altitude scenarios (issue 13 item 3): flown at 40-100 m, 10-40 px targets in traffic.

The start is checked against the pinhole model computed here from the poses
(``u = fx X / Z + cx``), independently of :mod:`sim.groundtruth`, and against the
rendered box of the target's pixels.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from scenarios.schema import load_scenario
from sim import glrender
from sim.quadrotor import rotation_from_quaternion
from sim.session import Session
from sim.world import World

SCENARIOS = ("aerial_traffic_50m", "aerial_traffic_90m")


def _pinhole_box(session: Session, world: World) -> tuple[float, float]:
    """Width and height (px) of the box round the target's 8 projected box corners."""
    target = world.targets[0]
    rotation = rotation_from_quaternion(target.quaternion)
    corners = np.array([target.position + rotation @ (np.array(signs) * target.half_extents)
                        for signs in itertools.product((-1.0, 1.0), repeat=3)])
    pose = session.camera.pose_in(world)
    cam = (corners - pose.position) @ pose.rotation
    intr = session.camera.intrinsics
    u = intr.fx * cam[:, 0] / cam[:, 2] + intr.cx
    v = intr.fy * cam[:, 1] / cam[:, 2] + intr.cy
    assert (cam[:, 2] > 0).all()
    return float(u.max() - u.min()), float(v.max() - v.min())


@pytest.mark.parametrize("name", SCENARIOS)
def test_high_altitude_start_sees_a_10_to_40_px_car_among_traffic(name: str) -> None:
    scenario = load_scenario(name)
    config = scenario.loop_config()
    cars = [spec for spec in (config.world.target, *config.world.distractors)
            if spec.kind == "car"]
    assert len(cars) >= 9 and all(spec.lights_on for spec in cars)
    with World(config.world, seed=scenario.seed) as world:
        session = Session(world, config.session, seed=scenario.seed)
        frame = session.reset(scenario.seed)
        height = world.drone.state().position[2] - world.targets[0].state.position[2]
        assert 40.0 <= height <= 100.0
        width, tall = _pinhole_box(session, world)
        assert 10.0 <= width <= 40.0 and 10.0 <= tall <= 40.0
        # sim.groundtruth projects the same box; the rendered pixels fill it to ~2 px.
        np.testing.assert_allclose(frame.truth.projected_box[2:], (width, tall), atol=1e-6)
        if glrender.available():
            visible = np.asarray(frame.truth.visible_box[2:])
            np.testing.assert_allclose(visible, (width, tall), atol=3.0)
        lights = world.lights()
        heads = [light for light in lights if "headlight" in light.name]
        assert len(heads) == 2 * len(cars)
