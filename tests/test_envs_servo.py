"""The IBVS controller: signs and magnitudes of the law, limits, lost-track hold and search."""

from __future__ import annotations

import math

import numpy as np
import pytest

from envs.loss import TrackStatus
from envs.servo import ServoConfig, ServoInput, VisualServo
from sim.camera import Intrinsics

INTR = Intrinsics(320, 240, math.radians(70.0))
DT = 0.04
#: Rate limits out of the way, so one update shows the raw law.
FAST = dict(max_accel_mps2=1e6, max_yaw_accel=1e6)


def centred(w: float = 32.0, h: float = 24.0, du: float = 0.0, dv: float = 0.0) -> np.ndarray:
    return np.array([160.0 + du - w / 2, 120.0 + dv - h / 2, w, h])


def measure(box, status=TrackStatus.TRACKING, pitch=-0.6, pan=0.0, height=12.0) -> ServoInput:
    return ServoInput(box, status, pitch, pan, height)


def servo(**overrides) -> VisualServo:
    s = VisualServo(ServoConfig(**{**FAST, **overrides}), INTR, DT)
    s.reset(centred())
    return s


def test_centred_target_at_reference_gives_zero_command():
    cmd = servo().update(measure(centred()))
    sp = cmd.setpoint
    assert (sp.vx_forward, sp.vy_right, sp.vz_down, sp.yaw_rate) == (0.0, 0.0, 0.0, 0.0)
    assert cmd.gimbal_pitch_rate == 0.0 and cmd.gimbal_yaw_rate == 0.0
    assert cmd.mode == "track"


def test_bearing_to_yaw_rate():
    s = servo(yaw_gain=2.0, yaw_integral_gain=0.5)
    cmd = s.update(measure(centred(du=40.0)))
    bearing = math.atan(40.0 / INTR.fx)
    # P term plus one integration step; target right -> NED yaw rate positive (turn right)
    assert cmd.setpoint.yaw_rate == pytest.approx(2.0 * bearing + 0.5 * bearing * DT)
    left = servo().update(measure(centred(du=-40.0)))
    assert left.setpoint.yaw_rate == pytest.approx(-cmd.setpoint.yaw_rate)
    # a panned gimbal adds its angle to the bearing and is driven back to the heading
    panned = servo(yaw_integral_gain=0.0, pan_gain=2.0).update(measure(centred(), pan=0.1))
    assert panned.setpoint.yaw_rate == pytest.approx(0.2)
    assert panned.gimbal_yaw_rate == pytest.approx(-0.2)


def test_elevation_to_gimbal_pitch_and_climb():
    s = servo(pitch_gain=3.0, climb_gain=4.0, desired_pitch_rad=-0.6)
    cmd = s.update(measure(centred(dv=30.0), pitch=-0.6))
    e_v = math.atan(30.0 / INTR.fy)
    assert cmd.gimbal_pitch_rate == pytest.approx(-3.0 * e_v)  # target low: tilt down
    # seen at -0.6 - e_v, steeper than wanted: too high, descend (vz_down > 0)
    assert cmd.setpoint.vz_down == pytest.approx(min(4.0 * e_v, 3.0))


def test_size_to_forward_speed_with_integral():
    s = servo(range_gain=8.0, range_integral_gain=3.0)
    far = s.update(measure(centred(16.0, 12.0)))  # half the reference size
    assert far.setpoint.vx_forward == pytest.approx(8.0 * math.log(2) + 3.0 * math.log(2) * DT)
    near = servo(range_gain=8.0, range_integral_gain=0.0).update(measure(centred(64.0, 48.0)))
    assert near.setpoint.vx_forward == pytest.approx(-4.0)  # -8 ln 2 saturates at -backward
    fixed = VisualServo(ServoConfig(desired_size=0.2, range_gain=8.0, range_integral_gain=0.0,
                                    **FAST), INTR, DT)
    fixed.reset(None)
    cmd = fixed.update(measure(centred(32.0, 32.0)))  # size 0.1 of 0.2 wanted
    assert cmd.setpoint.vx_forward == pytest.approx(8.0 * math.log(2.0))


def test_integrators_do_not_run_on_uncertain_frames():
    s = servo(yaw_gain=0.0, yaw_integral_gain=1.0)
    box = centred(du=40.0)
    for _ in range(3):
        cmd = s.update(measure(box, TrackStatus.UNCERTAIN))
    assert cmd.setpoint.yaw_rate == 0.0
    cmd = s.update(measure(box))
    assert cmd.setpoint.yaw_rate == pytest.approx(math.atan(40.0 / INTR.fx) * DT)


def test_saturation_and_rate_limits():
    s = VisualServo(ServoConfig(max_accel_mps2=5.0, max_yaw_accel=4.0, max_forward_mps=15.0),
                    INTR, DT)
    s.reset(centred())
    box = centred(4.0, 3.0, du=150.0)
    speeds, rates = [], []
    for _ in range(200):
        cmd = s.update(measure(box))
        speeds.append(cmd.setpoint.vx_forward)
        rates.append(cmd.setpoint.yaw_rate)
    assert np.max(np.diff(speeds)) == pytest.approx(5.0 * DT)
    assert np.max(np.diff(rates)) == pytest.approx(4.0 * DT)
    assert speeds[-1] == pytest.approx(15.0) and rates[-1] == pytest.approx(1.5)


def test_altitude_band_overrides_the_law():
    low = servo().update(measure(centred(dv=60.0), height=2.0))  # law says descend
    assert low.setpoint.vz_down == pytest.approx(-1.0)  # climbs at gain * (3 - 2)
    high = servo().update(measure(centred(dv=-60.0), height=81.0))  # law says climb
    assert high.setpoint.vz_down == pytest.approx(1.0)


def test_lost_hold_then_search_then_resume():
    # hold_decay_s None: the hold keeps the last command (before issue 17's decay).
    s = servo(hold_s=0.2, search_yaw_rate=0.6, search_pitch_rad=(-1.2, -0.3),
              search_period_s=1.0, max_accel_mps2=5.0, max_yaw_accel=4.0, hold_decay_s=None)
    for _ in range(30):
        tracked = s.update(measure(centred(16.0, 12.0, du=-20.0)))
    assert tracked.setpoint.vx_forward > 1.0 and tracked.setpoint.yaw_rate < 0.0
    lost = [s.update(measure(None, TrackStatus.LOST)) for _ in range(40)]
    hold = [c for c in lost if c.mode == "hold"]
    assert len(hold) == 5  # 0.2 s at 25 Hz
    for c in hold:
        assert c.setpoint.vx_forward == tracked.setpoint.vx_forward
        assert c.setpoint.yaw_rate == tracked.setpoint.yaw_rate
        assert c.setpoint.vz_down == 0.0 and c.gimbal_pitch_rate == 0.0
    search = lost[5:]
    assert all(c.mode == "search" for c in search)
    # towards the side last seen (left), slowing to a hover at the rate limit
    assert search[-1].setpoint.yaw_rate == pytest.approx(-0.6)
    assert search[-1].setpoint.vx_forward == 0.0
    assert search[0].setpoint.vx_forward == pytest.approx(tracked.setpoint.vx_forward - 5 * DT)
    resumed = s.update(measure(centred()))
    assert resumed.mode == "track"


def pursue(s: VisualServo, frames: int = 40):
    """Track a small target left of the centre: the servo speeds up and turns left."""
    for _ in range(frames):
        tracked = s.update(measure(centred(16.0, 12.0, du=-20.0)))
    return tracked.setpoint


def test_hold_decays_to_hover_on_the_analytic_ramp():
    s = servo(hold_s=3.0, hold_decay_s=2.0, max_accel_mps2=5.0, max_yaw_accel=4.0)
    v0 = pursue(s)
    assert v0.vx_forward == pytest.approx(8.0) and v0.yaw_rate < -0.1  # 4 m/s^2 decay < 5
    lost = [s.update(measure(None, TrackStatus.LOST)) for _ in range(100)]
    assert [c.mode for c in lost] == ["hold"] * 75 + ["search"] * 25  # 3 s at 25 Hz
    for k, c in enumerate(lost[:75], start=1):
        scale = max(0.0, 1.0 - k * DT / 2.0)
        assert c.setpoint.vx_forward == pytest.approx(scale * v0.vx_forward, abs=1e-12)
        assert c.setpoint.yaw_rate == pytest.approx(scale * v0.yaw_rate, abs=1e-12)
        assert c.setpoint.vz_down == 0.0 and c.gimbal_pitch_rate == 0.0
    assert lost[49].setpoint.vx_forward == pytest.approx(0.0, abs=1e-12)  # hover at 2.0 s
    assert lost[75].setpoint.vx_forward == 0.0  # the search starts from the hover
    assert s.update(measure(centred())).mode == "track"


def test_hold_decays_a_turn_on_the_spot():
    s = servo(hold_s=3.0, hold_decay_s=1.0, max_yaw_accel=4.0)
    for _ in range(20):  # at the reference size, left of the centre: turn, no speed
        tracked = s.update(measure(centred(du=-20.0))).setpoint
    assert tracked.vx_forward == 0.0 and tracked.yaw_rate < -0.1
    hold = [s.update(measure(None, TrackStatus.LOST)).setpoint for _ in range(30)]
    for k, sp in enumerate(hold, start=1):
        assert sp.vx_forward == 0.0
        assert sp.yaw_rate == pytest.approx(max(0.0, 1.0 - k * DT) * tracked.yaw_rate)


def test_hold_decay_faster_than_the_accel_limit_follows_the_limit_on_the_same_arc():
    s = servo(hold_s=4.0, hold_decay_s=0.5, max_accel_mps2=5.0, max_yaw_accel=4.0)
    v0 = pursue(s, 200)  # at the 15 m/s limit: 30 m/s^2 asked, 5 m/s^2 allowed
    assert v0.vx_forward == pytest.approx(15.0)
    hold = [s.update(measure(None, TrackStatus.LOST)).setpoint for _ in range(80)]
    for k, sp in enumerate(hold, start=1):
        assert sp.vx_forward == pytest.approx(max(0.0, 15.0 - 5.0 * k * DT), abs=1e-9)
        # the curvature r / v stays: the drone slows along the predicted path
        assert sp.yaw_rate == pytest.approx(v0.yaw_rate * sp.vx_forward / 15.0, abs=1e-9)
    assert hold[74].vx_forward == pytest.approx(0.0, abs=1e-9)  # 15 / 5 = 3 s


def test_default_hold_hovers_as_soon_as_the_accel_limit_allows():
    assert ServoConfig().hold_decay_s == 2.0 and ServoConfig().hold_s == 1.0
    for v0, hover_s, end_of_hold in ((15.0, 3.0, 10.0), (10.0, 2.0, 5.0), (6.0, 1.6, 3.0)):
        s = VisualServo(ServoConfig(max_forward_mps=v0), INTR, DT)
        s.reset(centred())
        assert pursue(s, 200).vx_forward == pytest.approx(v0)
        speeds = [s.update(measure(None, TrackStatus.LOST)).setpoint.vx_forward
                  for _ in range(100)]
        assert speeds[24] == pytest.approx(end_of_hold)  # end of the 1 s hold
        hover = round(hover_s / DT) - 1
        assert speeds[hover] == pytest.approx(0.0, abs=1e-9) and speeds[hover - 1] > 0.0
        assert max(speeds[hover:]) == pytest.approx(0.0, abs=1e-9)


def test_vehicle_speed_and_accel_limits_bound_the_setpoint():
    s = servo(vehicle_max_speed_mps=8.0, vehicle_max_accel_mps2=2.5, max_accel_mps2=5.0)
    speeds = []
    for _ in range(200):
        speeds.append(s.update(measure(centred(4.0, 3.0))).setpoint.vx_forward)
    assert max(speeds) == pytest.approx(8.0)
    assert np.max(np.diff([0.0, *speeds])) == pytest.approx(2.5 * DT)
    back = servo(vehicle_max_speed_mps=2.0).update(measure(centred(64.0, 48.0)))
    assert back.setpoint.vx_forward == pytest.approx(-2.0)  # below max_backward_mps 4


def test_lean_limit_bounds_speed_accel_and_turn():
    lean = math.radians(30.0)
    cfg = ServoConfig(vehicle_max_lean_rad=lean)
    g_tan = 9.80665 * math.tan(lean)
    assert cfg.lean_accel_mps2 == pytest.approx(g_tan)
    # ArduCopter SITL's default copter levels off at 10.06 m/s at 30 degrees (issue 17).
    assert cfg.forward_limit_mps == pytest.approx(math.sqrt(g_tan / 0.056))
    assert cfg.forward_limit_mps == pytest.approx(10.06, abs=0.05)
    assert cfg.accel_limit_mps2 == 5.0  # g tan 30 = 5.66 > max_accel_mps2
    low = ServoConfig(vehicle_max_lean_rad=math.radians(20.0))
    assert low.accel_limit_mps2 == pytest.approx(9.80665 * math.tan(math.radians(20.0)))
    assert ServoConfig(vehicle_max_lean_rad=math.radians(45.0)).forward_limit_mps == \
        pytest.approx(math.sqrt(9.80665 / 0.056))  # 13.2 m/s
    assert ServoConfig(vehicle_max_lean_rad=math.radians(60.0)).forward_limit_mps == 15.0
    s = servo(vehicle_max_lean_rad=lean, yaw_integral_gain=0.0)
    for _ in range(200):  # far and far right: full speed and a hard turn
        cmd = s.update(measure(centred(4.0, 3.0, du=150.0)))
    sp = cmd.setpoint
    assert sp.vx_forward == pytest.approx(cfg.forward_limit_mps)
    assert sp.yaw_rate == pytest.approx(g_tan / sp.vx_forward)  # coordinated turn < 1.5
    assert abs(sp.vx_forward * sp.yaw_rate) <= g_tan + 1e-9
    free = servo()  # no vehicle limits: the servo's own
    assert (free.config.forward_limit_mps, free.config.accel_limit_mps2) == (15.0, 1e6)


def test_search_sweeps_gimbal_pitch_between_limits():
    s = servo(hold_s=0.0, search_pitch_rad=(-1.0, -0.2), search_period_s=1.0, pitch_gain=1.0 / DT,
              max_gimbal_rate=100.0)
    pitch, seen = -0.6, []  # gain * dt = 1: the gimbal reaches the wanted pitch each frame
    for _ in range(50):
        cmd = s.update(measure(None, TrackStatus.LOST, pitch=pitch))
        pitch += cmd.gimbal_pitch_rate * DT
        seen.append(pitch)
    assert min(seen) == pytest.approx(-1.0, abs=0.05)
    assert max(seen) == pytest.approx(-0.2, abs=0.05)


def test_input_and_config_validation():
    with pytest.raises(ValueError, match="status 'lost'"):
        ServoInput(None, TrackStatus.TRACKING, -0.5, 0.0, 10.0)
    with pytest.raises(ValueError, match=r"ServoInput\.box"):
        ServoInput([0, 0, 0, 5], TrackStatus.TRACKING, -0.5, 0.0, 10.0)
    with pytest.raises(ValueError, match=r"ServoConfig\.max_height_m"):
        ServoConfig(min_height_m=10.0, max_height_m=5.0)
    with pytest.raises(ValueError, match=r"ServoConfig\.search_pitch_rad"):
        ServoConfig(search_pitch_rad=(-0.2, -0.5))
    with pytest.raises(ValueError, match=r"ServoConfig\.yaw_gain"):
        ServoConfig.from_mapping({"yaw_gain": -1})
    with pytest.raises(ValueError, match=r"unknown ServoConfig key\(s\) \['yaw'\]; allowed keys"):
        ServoConfig.from_mapping({"yaw": 1.0})
    with pytest.raises(TypeError, match="mapping"):
        ServoConfig.from_mapping([("yaw_gain", 1.0)])
    for values, name in (({"hold_decay_s": 0}, "hold_decay_s"),
                         ({"vehicle_max_speed_mps": -1}, "vehicle_max_speed_mps"),
                         ({"vehicle_max_accel_mps2": 0}, "vehicle_max_accel_mps2"),
                         ({"vehicle_max_lean_rad": 1.6}, "vehicle_max_lean_rad"),
                         ({"vehicle_max_lean_rad": 0}, "vehicle_max_lean_rad"),
                         ({"vehicle_drag_per_m": 0}, "vehicle_drag_per_m")):
        with pytest.raises(ValueError, match=rf"ServoConfig\.{name}"):
            ServoConfig.from_mapping(values)
    assert ServoConfig.from_mapping({"hold_decay_s": None}).hold_decay_s is None
    cfg = ServoConfig.from_mapping({"search_pitch_rad": [-1.0, -0.1], "hold_s": 2})
    assert cfg.search_pitch_rad == (-1.0, -0.1) and cfg.hold_s == 2.0
    bare = VisualServo(ServoConfig(), INTR, DT)
    with pytest.raises(RuntimeError, match="reference size"):
        bare.update(measure(centred()))


def test_line_of_sight_rate_feed_forward():
    omega, n = 0.2, 60  # the target's azimuth turns at 0.2 rad/s
    alpha = DT / (0.3 + DT)
    s = servo(yaw_gain=0.0, yaw_integral_gain=0.0, pitch_gain=0.0, los_rate_gain=1.0,
              los_rate_tau_s=0.3)
    for k in range(n):
        u = INTR.cx + INTR.fx * math.tan(omega * k * DT)
        cmd = s.update(measure(centred(du=u - INTR.cx)))
    # first-order low-pass of the exact rate, started on the second frame
    assert cmd.setpoint.yaw_rate == pytest.approx(omega * (1 - (1 - alpha) ** (n - 1)))
    assert cmd.gimbal_pitch_rate == pytest.approx(0.0, abs=1e-12)
    # the drone turning at omega while the target stays put in the world: no feed-forward
    turning = servo(yaw_gain=0.0, yaw_integral_gain=0.0, los_rate_gain=1.0)
    for k in range(n):
        u = INTR.cx - INTR.fx * math.tan(omega * k * DT)
        m = ServoInput(centred(du=u - INTR.cx), TrackStatus.TRACKING, -0.6, 0.0, 12.0,
                       heading_rad=omega * k * DT)
        cmd = turning.update(m)
    assert cmd.setpoint.yaw_rate == pytest.approx(0.0, abs=1e-9)
    # a lost frame restarts the estimate: the next tracked frame has no history
    s.update(measure(None, TrackStatus.LOST))
    cmd = s.update(measure(centred(du=40.0)))
    assert cmd.setpoint.yaw_rate == pytest.approx(0.0, abs=1e-12)
