"""An ArduCopter SITL flying the bridge's setpoints (only with ``ARDUCOPTER_BIN``).

``ARDUCOPTER_BIN`` names an ArduCopter SITL binary (``build/sitl/bin/arducopter`` of an
ArduPilot checkout, README "MAVLink peers"); its copter defaults are found in that
checkout or named by ``ARDUCOPTER_DEFAULTS`` (:func:`mavlink_peers.copter_defaults`).
The copter boots, is set to GUIDED, armed and lifted to 10 m over its first serial port,
its lean and speed limits raised by PARAM_SET; then a real-time run sends its setpoints
on the second one, with the servo told the same vehicle limits and the bridge's stop
mode BRAKE. Its velocity (LOCAL_POSITION_NED, turned into the body-yaw frame with
ATTITUDE's yaw) and yaw rate follow the setpoints, and after the run it stops.
"""

from __future__ import annotations

import math
import os
import shutil
import time

import numpy as np
import pytest
import yaml

from scenarios.runner import RunOptions
from scenarios.schema import load_scenario

from mavlink_peers import COPTER_BRAKE, ArducopterSitl, BackgroundRun, copter_defaults

#: Seconds the copter's response lags the setpoints (ArduCopter's velocity controller).
RESPONSE_LAG_S = 0.5
#: Simulated seconds of the run, and its frames (the scenario's camera runs at 25 Hz).
RUN_S = 10.0
FRAMES = round(RUN_S * 25)
#: Seconds of a run before the comparison starts (the copter accelerates to the setpoints).
SETTLE_S = 4.0
#: Vehicle limits set in SITL and told to the servo: lean (ANGLE_MAX 4500 cdeg; the
#: default 30 degrees levels off at 10 m/s, below the pursuit's speed), horizontal speed
#: (WPNAV_SPEED, cm/s, the parameter's maximum) and acceleration (WPNAV_ACCEL, cm/s/s).
LEAN_DEG, SPEED_MPS, ACCEL_MPS2 = 45.0, 20.0, 5.0
#: Seconds after the run within which the copter's speed falls below STOPPED_MPS.
STOP_WITHIN_S, STOPPED_MPS = 2.0, 1.0

needs_sitl = pytest.mark.skipif(
    not os.environ.get("ARDUCOPTER_BIN"),
    reason="set ARDUCOPTER_BIN to an ArduCopter SITL binary to fly the bridge's setpoints in "
           "SITL (README: MAVLink peers)")


def sitl_binary() -> str:
    """The SITL executable of ``ARDUCOPTER_BIN`` (a bad path fails the test, naming it)."""
    binary = os.environ["ARDUCOPTER_BIN"]
    path = shutil.which(binary)
    if path is None:
        pytest.fail(f"ARDUCOPTER_BIN={binary!r} is not an executable file")
    return path


def body_velocity(position_ned, yaw_rad: float) -> tuple[float, float, float]:
    """(forward, right, down) m/s of a LOCAL_POSITION_NED velocity at heading ``yaw_rad``."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    vn, ve, vd = position_ned.vx, position_ned.vy, position_ned.vz
    return c * vn + s * ve, -s * vn + c * ve, vd


def limited_scenario(path) -> str:
    """The default scenario with the servo told SITL's vehicle limits, written to ``path``."""
    data = load_scenario("urban_night_car").to_dict()
    data["controller"] = {**data["controller"], "vehicle_max_lean_rad": math.radians(LEAN_DEG),
                          "vehicle_max_speed_mps": SPEED_MPS,
                          "vehicle_max_accel_mps2": ACCEL_MPS2}
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return str(path)


@pytest.fixture(scope="module")
def sitl_flight(tmp_path_factory):
    """One SITL flight: take-off, a 10 s real-time run, 3 s after it. Returns the run's
    records and their wall times, the samples (wall time, forward, right, down m/s, yaw
    rate rad/s), the run's metrics and the modes SITL reported after the run.
    """
    binary = sitl_binary()
    defaults = copter_defaults(binary)
    if defaults is None:
        pytest.skip(f"no copter defaults for {binary}: set ARDUCOPTER_DEFAULTS to the "
                    f"ArduPilot checkout's Tools/autotest/default_params/copter.parm "
                    f"(without them SITL never arms: FRAME_CLASS 0)")
    tmp_path = tmp_path_factory.mktemp("sitl")
    with ArducopterSitl(binary, tmp_path, defaults) as sitl:
        sitl.set_param("ANGLE_MAX", LEAN_DEG * 100.0)
        sitl.set_param("WPNAV_SPEED", SPEED_MPS * 100.0)
        sitl.set_param("WPNAV_ACCEL", ACCEL_MPS2 * 100.0)
        sitl.take_off(10.0)
        options = RunOptions(scenario=limited_scenario(tmp_path / "limited.yaml"),
                             duration_s=RUN_S, resolution=(160, 120), video=False,
                             progress=False, out=tmp_path / "run",
                             mavlink=f"tcp:127.0.0.1:{sitl.bridge_port}", realtime=True,
                             mavlink_options={"stop_mode": "BRAKE"})
        samples = []
        modes = []
        attitude = None
        with BackgroundRun(options) as flight:
            flight.wait_frames(1, timeout_s=60)
            ended = None
            deadline = time.monotonic() + RUN_S + 60.0
            while time.monotonic() < deadline:
                if ended is None and not flight.running:
                    ended = time.monotonic()
                if ended is not None and time.monotonic() > ended + 3.0:
                    break
                message = sitl.poll(1.0, ["ATTITUDE", "LOCAL_POSITION_NED", "HEARTBEAT"])
                if message is None:
                    continue
                if message.get_type() == "HEARTBEAT":
                    if ended is not None and sitl.heartbeat is message:
                        modes.append(message.custom_mode)
                elif message.get_type() == "ATTITUDE":
                    attitude = message
                elif attitude is not None:
                    samples.append((time.monotonic(), *body_velocity(message, attitude.yaw),
                                    attitude.yawspeed))
    return flight.keeper.records, flight.keeper.walls, np.array(samples), \
        flight.result.metrics, modes


@needs_sitl
def test_arducopter_sitl_follows_velocity_and_yaw_rate_setpoints(sitl_flight):
    records, walls, samples, metrics, _ = sitl_flight
    assert len(records) == FRAMES
    start = walls[0]
    setpoints = np.array([r.setpoint for r in records])  # forward, right, down, yaw rate
    assert setpoints[:, 0].max() <= math.sqrt(9.80665 / 0.056) + 1e-6, "the servo's lean cap"
    during = samples[(samples[:, 0] >= start + SETTLE_S) & (samples[:, 0] <= walls[-1])]
    assert len(during) > 50, "SITL streamed ATTITUDE and LOCAL_POSITION_NED"
    # The setpoint each sample should have reached: the one sent RESPONSE_LAG_S earlier.
    wanted = np.stack([np.interp(during[:, 0] - RESPONSE_LAG_S, walls, setpoints[:, k])
                       for k in range(4)], axis=1)
    error = np.abs(during[:, 1:] - wanted).mean(axis=0)
    size = np.abs(wanted).mean(axis=0)
    # Mean tracking errors within a floor plus fractions of the commanded values; the
    # right axis also errs with the forward speed (turning at speed: yaw against course).
    bounds = np.array([0.5 + 0.1 * size[0], 0.3 + 0.1 * size[1] + 0.05 * size[0],
                       0.5 + 0.1 * size[2]])
    assert (error[:3] <= bounds).all(), ("velocity m/s", error, bounds, size)
    assert error[3] <= 0.05 + 0.2 * size[3], ("yaw rate rad/s", error, size)
    summary = metrics["mavlink"]
    assert any(peer["type"] == "MAV_TYPE_QUADROTOR" for peer in summary["peers"])


@needs_sitl
def test_arducopter_sitl_stops_after_the_run(sitl_flight):
    _, walls, samples, metrics, modes = sitl_flight
    assert metrics["mavlink"]["safe_stop"]["reason"] == "finish"
    assert metrics["mavlink"]["safe_stop"]["mode_ack"] == "MAV_RESULT_ACCEPTED"
    assert modes and modes[-1] == COPTER_BRAKE
    end = walls[-1]  # the stop follows the last frame
    speed = np.hypot(samples[:, 1], samples[:, 2])
    before = speed[samples[:, 0] <= end]
    assert before[-1] > 2.0 * STOPPED_MPS, f"the copter flew at the end ({before[-1]:.1f} m/s)"
    after = samples[:, 0] > end
    stopped = np.flatnonzero(after & (speed < STOPPED_MPS))
    assert len(stopped), f"the copter never slowed below {STOPPED_MPS} m/s"
    assert samples[stopped[0], 0] - end <= STOP_WITHIN_S, \
        f"below {STOPPED_MPS} m/s {samples[stopped[0], 0] - end:.2f} s after the run"
    later = samples[:, 0] > end + STOP_WITHIN_S
    assert speed[later].max() < STOPPED_MPS, "and it stays stopped"


# --------------------------------------------------------------------------- without SITL


def test_copter_defaults_are_found_in_the_binarys_checkout(tmp_path, monkeypatch):
    monkeypatch.delenv("ARDUCOPTER_DEFAULTS", raising=False)
    binary = tmp_path / "ardupilot" / "build" / "sitl" / "bin" / "arducopter"
    binary.parent.mkdir(parents=True)
    binary.write_text("")
    assert copter_defaults(str(binary)) is None
    parm = tmp_path / "ardupilot" / "Tools" / "autotest" / "default_params" / "copter.parm"
    parm.parent.mkdir(parents=True)
    parm.write_text("FRAME_CLASS 1\n")
    assert copter_defaults(str(binary)) == parm.resolve()
    own = tmp_path / "mine.parm"
    own.write_text("FRAME_CLASS 1\n")
    monkeypatch.setenv("ARDUCOPTER_DEFAULTS", str(own))
    assert copter_defaults(str(binary)) == own


def test_the_limited_scenario_tells_the_servo_the_vehicle_limits(tmp_path):
    from envs.servo import ServoConfig

    scenario = load_scenario(limited_scenario(tmp_path / "limited.yaml"))
    servo = ServoConfig.from_mapping(dict(scenario.controller))
    assert servo.vehicle_max_lean_rad == pytest.approx(math.radians(LEAN_DEG))
    assert servo.forward_limit_mps == pytest.approx(math.sqrt(9.80665 / 0.056))  # 13.2 m/s
    assert servo.accel_limit_mps2 == ACCEL_MPS2
