"""The MAVLink output of a run, decoded by real peers: MAVSDK as the autopilot, MAVProxy.

Each test flies a short run of the default scenario at 160x120 with ``--mavlink`` aimed
at a peer on a free port of 127.0.0.1 and compares what the peer decoded (with its own
decoder) with the run's frame records and the MAVLink spec's numbers.
"""

from __future__ import annotations

import numpy as np

from scenarios.runner import RunOptions, run

from mavlink_peers import FrameKeeper, MavproxyRouter, free_udp_port, mavsdk_autopilot, read_tlog

#: MAV_FRAME_BODY_NED (common.xml).
MAV_FRAME_BODY_NED = 8
#: SET_POSITION_TARGET_LOCAL_NED type_mask ignoring position (1, 2, 4), acceleration
#: (64, 128, 256) and yaw (1024): velocity and yaw rate used.
VELOCITY_YAW_RATE_MASK = 1 + 2 + 4 + 64 + 128 + 256 + 1024
#: MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID (common.xml).
MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID = 18, 8


def fly(tmp_path, url: str, duration_s: float = 1.0) -> tuple[list, dict]:
    """A short 160x120 run streaming to ``url``; its frame records and metrics."""
    keeper = FrameKeeper()
    result = run(RunOptions(scenario="urban_night_car", duration_s=duration_s,
                            resolution=(160, 120), video=False, progress=False,
                            out=tmp_path / "run", mavlink=url), observers=[keeper])
    return keeper.records, result.metrics


def f32(value: float) -> float:
    """``value`` as the float32 a MAVLink float field carries."""
    return float(np.float32(value))


def test_mavsdk_autopilot_decodes_every_setpoint_and_the_heartbeat(tmp_path):
    port = free_udp_port()
    with mavsdk_autopilot(port) as autopilot:
        records, metrics = fly(tmp_path, f"udpout:127.0.0.1:{port}")
        setpoints = autopilot.wait_messages("SET_POSITION_TARGET_LOCAL_NED", len(records))
        heartbeats = autopilot.wait_messages("HEARTBEAT", 1)
    assert len(records) == metrics["frames"] == 25
    assert len(setpoints) == len(records)
    by_time = {m.fields["time_boot_ms"]: m for m in setpoints}
    for record in records:
        message = by_time[round(1000 * record.time_s)]
        fields = message.fields
        assert fields["coordinate_frame"] == MAV_FRAME_BODY_NED
        assert fields["type_mask"] == VELOCITY_YAW_RATE_MASK == 1479
        assert (fields["target_system"], fields["target_component"]) == (1, 1)
        vx, vy, vz, yaw_rate = record.setpoint
        assert (fields["vx"], fields["vy"], fields["vz"]) == (f32(vx), f32(vy), f32(vz))
        assert fields["yaw_rate"] == f32(yaw_rate)
        # Ignored fields are sent as zero, never left to the receiver's guess.
        assert [fields[k] for k in ("x", "y", "z", "afx", "afy", "afz", "yaw")] == [0.0] * 7
    assert any(abs(r.setpoint[3]) > 1e-3 for r in records), "a run that never turns tests less"
    for heartbeat in heartbeats:
        assert heartbeat.fields["type"] == MAV_TYPE_ONBOARD_CONTROLLER
        assert heartbeat.fields["autopilot"] == MAV_AUTOPILOT_INVALID
        assert heartbeat.fields["mavlink_version"] == 3


def drain(connection, timeout_s: float = 2.0) -> list:
    """Every message a pymavlink connection receives until ``timeout_s`` of silence."""
    messages = []
    while (message := connection.recv_match(blocking=True, timeout=timeout_s)) is not None:
        if message.get_type() != "BAD_DATA":
            messages.append(message)
    return messages


def test_mavproxy_routes_the_run_to_a_listener_and_logs_it(tmp_path):
    from pymavlink import mavutil

    master, out = free_udp_port(), free_udp_port()
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{out}")
    try:
        with MavproxyRouter(master, [out], tmp_path / "router.tlog") as router:
            records, _ = fly(tmp_path, f"udpout:127.0.0.1:{master}")
            heard = drain(listener)
    finally:
        listener.close()
    logged = read_tlog(router.tlog)
    for messages, where in ((heard, "listener"), (logged, "tlog")):
        setpoints = [m for m in messages if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
        assert len(setpoints) == len(records), where
        for message, record in zip(setpoints, records, strict=True):
            assert message.time_boot_ms == round(1000 * record.time_s), where
            assert (message.coordinate_frame, message.type_mask) == (MAV_FRAME_BODY_NED, 1479)
            assert [message.vx, message.vy, message.vz, message.yaw_rate] == \
                [f32(v) for v in record.setpoint], where
        assert any(m.get_type() == "HEARTBEAT" and m.type == MAV_TYPE_ONBOARD_CONTROLLER
                   for m in messages), where
