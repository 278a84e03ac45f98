"""The closed pursuit loop built from plain sim configurations: oracle servoing, tracker in the
loop, configuration and errors.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from envs.loop import LoopConfig, PursuitLoop
from envs.loss import TrackStatus
from envs.servo import ServoConfig
from sim.camera import CameraConfig, GimbalConfig
from sim.lights import AmbientLight
from sim.nightcam import NightCameraConfig
from sim.session import SessionConfig
from sim.targets import TargetSpec, WaypointMotion
from sim.world import DroneStart, LayoutConfig, WorldConfig

W, H = 160, 120
DISTANCE, HEIGHT = 15.0, 10.0


def straight_car_config(speed_mps: float = 8.0, pitch_rad: float | None = None) -> LoopConfig:
    """A car driving north in a straight line on an open street grid, the drone behind it."""
    motion = WaypointMotion(((37.0, -60.0, 0.0), (37.0, 140.0, 0.0)), (speed_mps, speed_mps))
    world = WorldConfig(
        target=TargetSpec("car", motion, name="straight car"),
        layout=LayoutConfig(kind="urban", blocks=(1, 1), trees=0, bridge=False, lamps=None),
        ambient=AmbientLight(5.0), drone_start=DroneStart(DISTANCE, HEIGHT))
    pitch = -math.atan2(HEIGHT, DISTANCE) if pitch_rad is None else pitch_rad
    camera = CameraConfig(width=W, height=H, gimbal=GimbalConfig(initial_pitch_rad=pitch))
    return LoopConfig(world=world, session=SessionConfig(
        camera=camera, night=NightCameraConfig.preset("dusk"), camera_hz=25.0))


def box_centre_offset(box) -> float:
    x, y, w, h = box
    return math.hypot(x + w / 2 - W / 2, y + h / 2 - H / 2)


def test_oracle_keeps_a_straight_driving_car_centred():
    with PursuitLoop(straight_car_config(), tracker=None, controller="oracle") as loop:
        first = loop.reset(seed=0)
        assert first.index == 0 and first.time_s == 0.0 and first.track is None
        offsets, speeds = [], []
        for _ in range(round(4.0 * 25)):
            step = loop.step()
            assert not step.crashed
            if step.time_s >= 3.0 - 1e-9:
                offsets.append(box_centre_offset(step.truth.visible_box))
                speeds.append(step.setpoint.vx_forward)
        distance = step.truth.distance_m
    assert len(offsets) == 26
    assert max(offsets) < 0.1 * W
    # the controller follows: it commands roughly the car's speed forward
    assert 5.0 < np.mean(speeds) < 14.0
    assert distance < 2.0 * math.hypot(DISTANCE, HEIGHT)  # hovering it would be ~50 m away


def test_tracker_in_the_loop_follows_and_reports_stages():
    with PursuitLoop(straight_car_config(), tracker="adtrack", controller="ibvs") as loop:
        first = loop.reset(seed=0)
        assert first.iou == pytest.approx(1.0)  # initialised on the ground-truth box
        assert first.track.confidence == 1.0 and first.status == TrackStatus.TRACKING
        steps = [loop.step() for _ in range(50)]
    last = steps[-1]
    assert last.index == 50 and last.time_s == pytest.approx(2.0)
    assert all(s.status == TrackStatus.TRACKING for s in steps)
    assert np.mean([s.iou for s in steps]) > 0.4
    assert last.servo_mode == "track"
    assert last.setpoint.vx_forward > 2.0  # chasing the car that drives away
    assert set(last.stage_ms) == {"physics", "render", "night", "truth", "tracker",
                                  "controller"}
    assert last.stage_ms["tracker"] > 0.0 and last.stage_ms["render"] > 0.0
    assert last.image.shape == (H, W, 3) and last.image.dtype == np.uint8


def test_external_setpoints_without_a_controller():
    from sim.control import VelocitySetpoint

    with PursuitLoop(straight_car_config(), tracker=None, controller=None) as loop:
        loop.reset(seed=0)
        climb = VelocitySetpoint(vz_down=-2.0)
        for _ in range(50):
            step = loop.step(climb, gimbal_rates=(0.1, 0.0))
        assert step.setpoint == climb and step.servo_mode is None
        assert step.drone.position[2] > HEIGHT + 2.0  # climbed for 2 s at up to 2 m/s
        start_pitch = -math.atan2(HEIGHT, DISTANCE)
        assert step.gimbal_pitch_rad == pytest.approx(start_pitch + 0.1 * 2.0, abs=1e-6)


def test_errors():
    cfg = straight_car_config()
    with pytest.raises(ValueError, match="'ibvs' servoes on the tracked box"):
        PursuitLoop(cfg, tracker=None, controller="ibvs")
    with pytest.raises(ValueError, match="unknown tracker 'kcf'"):
        PursuitLoop(cfg, tracker="kcf")
    with pytest.raises(ValueError, match="controller must be one of"):
        PursuitLoop(cfg, controller="pid")
    with pytest.raises(ValueError, match=r"LoopConfig\.seed"):
        replace(cfg, seed=-1)
    with PursuitLoop(straight_car_config(pitch_rad=0.5), tracker=None, controller=None) as sky:
        with pytest.raises(ValueError, match="not visible in the first frame"):
            sky.reset(seed=0)
        with pytest.raises(RuntimeError, match="before reset"):
            sky.step()


def test_config_from_scenario_and_resolution():
    from scenarios.schema import load_scenario

    scenario = load_scenario("urban_night_car")
    cfg = LoopConfig.from_scenario(scenario)
    assert cfg.seed == scenario.seed and cfg.duration_s == scenario.duration_s
    assert cfg.servo == ServoConfig.from_mapping(dict(scenario.controller))
    assert cfg.frames == scenario.frames
    assert cfg.frame_period_s == pytest.approx(1.0 / scenario.camera.fps)
    small = cfg.with_resolution(96, 72)
    assert (small.session.camera.width, small.session.camera.height) == (96, 72)
    assert small.session.camera.hfov_rad == cfg.session.camera.hfov_rad
