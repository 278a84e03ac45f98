"""An ArduCopter SITL flying the bridge's setpoints (only with ``ARDUCOPTER_BIN``).

``ARDUCOPTER_BIN`` names an ArduCopter SITL binary (``build/sitl/bin/arducopter`` of an
ArduPilot checkout; ``ARDUCOPTER_DEFAULTS`` optionally its ``copter.parm``). The copter
is armed and lifted to 10 m in GUIDED over its first serial port; then a real-time run
sends its setpoints on the second one, and the copter's velocity (LOCAL_POSITION_NED,
turned into the body-yaw frame with ATTITUDE's yaw) and yaw rate follow them.
"""

from __future__ import annotations

import math
import os
import shutil
import time

import numpy as np
import pytest

from scenarios.runner import RunOptions

from mavlink_peers import ArducopterSitl, BackgroundRun

#: Seconds the copter's response lags the setpoints (ArduCopter's velocity controller).
RESPONSE_LAG_S = 0.5
#: Simulated seconds of the run, and its frames (the scenario's camera runs at 25 Hz).
RUN_S = 10.0
FRAMES = round(RUN_S * 25)
#: Seconds of a run before the comparison starts (the copter accelerates to the setpoints).
SETTLE_S = 4.0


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


@pytest.mark.skipif(not os.environ.get("ARDUCOPTER_BIN"),
                    reason="set ARDUCOPTER_BIN to an ArduCopter SITL binary to fly the "
                           "bridge's setpoints in SITL")
def test_arducopter_sitl_follows_velocity_and_yaw_rate_setpoints(tmp_path):
    binary = sitl_binary()
    with ArducopterSitl(binary, tmp_path) as sitl:
        # GUIDED velocity control is limited by the waypoint speed and acceleration
        # (defaults 10 m/s, 2.5 m/s^2); the pursuit asks for up to ~13 m/s.
        sitl.set_param("WPNAV_SPEED", 2000.0)  # cm/s, the parameter's maximum
        sitl.set_param("WPNAV_ACCEL", 500.0)  # cm/s/s, the parameter's maximum
        sitl.take_off(10.0)
        options = RunOptions(scenario="urban_night_car", duration_s=RUN_S, resolution=(160, 120),
                             video=False, progress=False, out=tmp_path / "run",
                             mavlink=f"tcp:127.0.0.1:{sitl.bridge_port}", realtime=True)
        samples = []  # (run time s, forward, right, down m/s, yaw rate rad/s)
        attitude = None
        with BackgroundRun(options) as flight:
            flight.wait_frames(1, timeout_s=60)
            start = flight.keeper.records[0].time_s
            deadline = time.monotonic() + options.duration_s + 30.0
            while flight.frames() < FRAMES - 5 and time.monotonic() < deadline:
                message = sitl.control.recv_match(type=["ATTITUDE", "LOCAL_POSITION_NED"],
                                                  blocking=True, timeout=1.0)
                if message is None:
                    continue
                if message.get_type() == "ATTITUDE":
                    attitude = message
                elif attitude is not None:
                    now = flight.keeper.records[-1].time_s - start
                    samples.append((now, *body_velocity(message, attitude.yaw),
                                    attitude.yawspeed))
    records = flight.keeper.records
    times = np.array([r.time_s - start for r in records])
    setpoints = np.array([r.setpoint for r in records])  # forward, right, down, yaw rate
    response = np.array([s for s in samples if s[0] >= SETTLE_S])
    assert len(response) > 50, "SITL streamed ATTITUDE and LOCAL_POSITION_NED"
    # The setpoint each sample should have reached: the one sent RESPONSE_LAG_S earlier.
    wanted = np.stack([np.interp(response[:, 0] - RESPONSE_LAG_S, times, setpoints[:, k])
                       for k in range(4)], axis=1)
    error = np.abs(response[:, 1:] - wanted).mean(axis=0)
    size = np.abs(wanted).mean(axis=0)
    # Mean tracking error within a fixed floor plus a fraction of the mean commanded value.
    assert (error[:3] <= 0.5 + 0.1 * size[:3]).all(), ("velocity m/s", error, size)
    assert error[3] <= 0.05 + 0.2 * size[3], ("yaw rate rad/s", error, size)
    summary = flight.result.metrics["mavlink"]
    assert any(peer["type"] == "MAV_TYPE_QUADROTOR" for peer in summary["peers"])
