"""The MAVLink output of a run, decoded by real peers: MAVSDK as the autopilot, MAVProxy.

Each test flies a short run of the default scenario at 160x120 with ``--mavlink`` aimed
at a peer on a free port of 127.0.0.1 and compares what the peer decoded (with its own
decoder) with the run's frame records and the MAVLink spec's numbers.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from pymavlink import mavextra

from scenarios.runner import RunOptions, run

from mavlink_peers import MavproxyRouter, RecordKeeper, free_udp_port, mavsdk_autopilot, read_tlog

#: First byte of a MAVLink 2 frame.
MAVLINK2_MAGIC = 0xFD
#: MAV_FRAME_BODY_NED (common.xml).
MAV_FRAME_BODY_NED = 8
#: SET_POSITION_TARGET_LOCAL_NED type_mask ignoring position (1, 2, 4), acceleration
#: (64, 128, 256) and yaw (1024): velocity and yaw rate used.
VELOCITY_YAW_RATE_MASK = 1 + 2 + 4 + 64 + 128 + 256 + 1024
#: MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, MAV_STATE_ACTIVE (common.xml).
MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, MAV_STATE_ACTIVE = 18, 8, 4
#: CAMERA_TRACKING_STATUS_FLAGS ACTIVE, COASTING; CAMERA_TRACKING_MODE_RECTANGLE;
#: CAMERA_TRACKING_TARGET_DATA_IN_STATUS (common.xml).
STATUS_ACTIVE, STATUS_COASTING = 1, 8
TRACKING_MODE_RECTANGLE = 2
TARGET_DATA_IN_STATUS = 4
#: Zero-velocity setpoints of the bridge's safe stop at the end of a run (its default).
STOPS = 5
#: The bridge's default home: latitude, longitude (degrees), altitude (m AMSL) of the
#: world origin (ArduPilot SITL's home).
HOME = (-35.363261, 149.165230, 584.0)


def fly(tmp_path, url: str, duration_s: float = 1.0,
        realtime: bool = False) -> tuple[list, dict]:
    """A short 160x120 run streaming to ``url``; its frame records and metrics."""
    keeper = RecordKeeper()
    result = run(RunOptions(scenario="urban_night_car", duration_s=duration_s,
                            resolution=(160, 120), video=False, progress=False,
                            out=tmp_path / "run", mavlink=url, realtime=realtime,
                            # exact message counts: no watchdog stop if a first-use
                            # compile (numba) pauses a frame for over a second
                            mavlink_options={"stall_timeout_s": None}),
                 observers=[keeper])
    return keeper.records, result.metrics


def f32(value: float) -> float:
    """``value`` as the float32 a MAVLink float field carries."""
    return float(np.float32(value))


def normalised(box, width: int = 160, height: int = 120) -> list[float]:
    """``(left, top, right, bottom)`` of a 0-based pixel box as image fractions in [0, 1]."""
    x, y, w, h = box
    return [float(np.clip(v, 0.0, 1.0))
            for v in (x / width, y / height, (x + w) / width, (y + h) / height)]


def east_north(lat_deg: float, lon_deg: float) -> tuple[float, float]:
    """East and north metres of a position from :data:`HOME`: pymavlink's ``gps_offset``
    inverted by its slopes at home (exact to millimetres within a few hundred metres).
    """
    lat_per_m = mavextra.gps_offset(HOME[0], HOME[1], 0.0, 1.0)[0] - HOME[0]
    lon_per_m = mavextra.gps_offset(HOME[0], HOME[1], 1.0, 0.0)[1] - HOME[1]
    return (lon_deg - HOME[1]) / lon_per_m, (lat_deg - HOME[0]) / lat_per_m


def test_mavsdk_autopilot_decodes_setpoints_heartbeats_and_tracking_status(tmp_path):
    """MAVSDK (system 1, component 1, as an autopilot) decodes the run with libmav."""
    port = free_udp_port()
    with mavsdk_autopilot(port) as autopilot:
        # Real time: MAVSDK's 1 Hz heartbeat reaches the bridge while it serves the link.
        records, metrics = fly(tmp_path, f"udpout:127.0.0.1:{port}", duration_s=2.0,
                               realtime=True)
        setpoints = autopilot.wait_messages("SET_POSITION_TARGET_LOCAL_NED",
                                            len(records) + STOPS)
        statuses = autopilot.wait_messages("CAMERA_TRACKING_IMAGE_STATUS", len(records))
        heartbeats = autopilot.wait_messages("HEARTBEAT", 2)
        geo = autopilot.messages("CAMERA_TRACKING_GEO_STATUS")
        everything = autopilot.messages()
    assert len(records) == metrics["frames"] == 50
    # Every frame's setpoint, then the safe stop: zero velocity and yaw rate, BODY_NED.
    setpoints, stops = setpoints[:len(records)], setpoints[len(records):]
    assert len(setpoints) == len(statuses) == len(records) and len(stops) == STOPS
    for stop in stops:
        assert (stop.fields["coordinate_frame"], stop.fields["type_mask"]) == (8, 1479)
        assert [stop.fields[k] for k in ("vx", "vy", "vz", "yaw_rate")] == [0.0] * 4
    assert metrics["mavlink"]["safe_stop"]["reason"] == "finish"
    assert {(m.system_id, m.component_id) for m in setpoints + statuses + heartbeats + geo} \
        == {(1, 191)}, "the vehicle's system id and MAV_COMP_ID_ONBOARD_COMPUTER"

    # Setpoints, in frame order: velocity and yaw rate of every frame, BODY_NED.
    for message, record in zip(setpoints, records, strict=True):
        fields = message.fields
        assert fields["time_boot_ms"] == round(1000 * record.time_s)
        assert fields["coordinate_frame"] == MAV_FRAME_BODY_NED
        assert fields["type_mask"] == VELOCITY_YAW_RATE_MASK == 1479
        assert (fields["target_system"], fields["target_component"]) == (1, 1)
        assert [fields[k] for k in ("vx", "vy", "vz", "yaw_rate")] == \
            [f32(v) for v in record.setpoint]
        # Ignored fields are sent as zero, never left to the receiver's guess.
        assert [fields[k] for k in ("x", "y", "z", "afx", "afy", "afz", "yaw")] == [0.0] * 7
    assert any(abs(r.setpoint[3]) > 1e-3 for r in records), "a run that never turns tests less"

    # One heartbeat per simulated second from the first frame.
    span_s = records[-1].time_s - records[0].time_s
    assert len(heartbeats) == 1 + int(span_s + 1e-9) == 2
    for heartbeat in heartbeats:
        assert heartbeat.fields["type"] == MAV_TYPE_ONBOARD_CONTROLLER
        assert heartbeat.fields["autopilot"] == MAV_AUTOPILOT_INVALID
        assert heartbeat.fields["system_status"] == MAV_STATE_ACTIVE
        assert heartbeat.fields["mavlink_version"] == 3

    # Tracking status of every frame: the track box as image fractions, NaN when lost.
    for message, record in zip(statuses, records, strict=True):
        fields = message.fields
        assert fields["tracking_mode"] == TRACKING_MODE_RECTANGLE
        assert fields["target_data"] == TARGET_DATA_IN_STATUS
        rectangle = [message.value(k) for k in ("rec_top_x", "rec_top_y", "rec_bottom_x",
                                                "rec_bottom_y")]
        if record.status == "lost":
            assert fields["tracking_status"] == STATUS_ACTIVE | STATUS_COASTING
            assert np.isnan(rectangle).all() and fields["point_x"] is None
            continue
        assert fields["tracking_status"] == STATUS_ACTIVE
        assert rectangle == pytest.approx(normalised(record.track_box), abs=1e-6)
        left, top, right, bottom = rectangle
        assert (message.value("point_x"), message.value("point_y")) == \
            pytest.approx((0.5 * (left + right), 0.5 * (top + bottom)), abs=1e-6)
        assert message.value("radius") == \
            pytest.approx(0.5 * max(record.track_box[2:]) / 160, abs=1e-6)
    assert sum(r.status != "lost" for r in records) > 40, "the car is tracked in this run"

    # Geo status, after its frame's setpoint: a ground point near home whose distance from
    # the drone (the frame record's position) is the reported range.
    frame, located = -1, 0
    for message in everything:
        if message.name == "SET_POSITION_TARGET_LOCAL_NED":
            frame += 1
        elif message.name == "CAMERA_TRACKING_GEO_STATUS":
            fields, record = message.fields, records[frame]
            assert record.status != "lost"
            point = np.array([*east_north(fields["lat"] * 1e-7, fields["lon"] * 1e-7),
                              fields["alt"] - HOME[2]])  # ENU metres
            assert 0.0 < point[2] < 1.5, "a ground target's centre height"
            offset = point - np.asarray(record.position)  # the camera is on the drone
            assert fields["dist"] == pytest.approx(np.linalg.norm(offset), abs=0.3)
            # A height error dz shifts the ground point by dz x (horizontal run / drop).
            assert fields["h_acc"] == pytest.approx(
                fields["v_acc"] * np.hypot(*offset[:2]) / -offset[2], rel=0.1)
            located += 1
    assert located == len(geo) > 40
    # And the bridge heard the autopilot (MAVSDK's own heartbeats, system 1 component 1).
    assert {"system": 1, "component": 1} in [
        {k: peer[k] for k in ("system", "component")} for peer in metrics["mavlink"]["peers"]]


def drain(connection, timeout_s: float = 2.0) -> list:
    """Every message a pymavlink connection receives until ``timeout_s`` of silence."""
    messages = []
    while (message := connection.recv_match(blocking=True, timeout=timeout_s)) is not None:
        if message.get_type() != "BAD_DATA":
            messages.append(message)
    return messages


def test_mavproxy_routes_the_run_to_a_listener_and_logs_it(tmp_path):
    """Bridge -> MAVProxy (router, .tlog) -> pymavlink listener: every frame's messages."""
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
        ours = [m for m in messages if (m.get_srcSystem(), m.get_srcComponent()) == (1, 191)]
        assert all(m.get_msgbuf()[0] == MAVLINK2_MAGIC for m in ours), f"{where}: MAVLink 2"
        kinds = Counter(m.get_type() for m in ours)
        assert kinds["SET_POSITION_TARGET_LOCAL_NED"] == len(records) + STOPS == 25 + 5, where
        assert kinds["CAMERA_TRACKING_IMAGE_STATUS"] == len(records), where
        assert kinds["HEARTBEAT"] == 1, f"{where}: one heartbeat in the first simulated second"
        setpoints = [m for m in ours if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
        assert all([m.vx, m.vy, m.vz, m.yaw_rate] == [0.0] * 4 for m in setpoints[-STOPS:])
        for message, record in zip(setpoints[:-STOPS], records, strict=True):
            assert message.time_boot_ms == round(1000 * record.time_s), where
            assert (message.coordinate_frame, message.type_mask) == (MAV_FRAME_BODY_NED, 1479)
            assert [message.vx, message.vy, message.vz, message.yaw_rate] == \
                [f32(v) for v in record.setpoint], where
        statuses = [m for m in ours if m.get_type() == "CAMERA_TRACKING_IMAGE_STATUS"]
        for message, record in zip(statuses, records, strict=True):
            if record.status != "lost":
                assert [message.rec_top_x, message.rec_top_y, message.rec_bottom_x,
                        message.rec_bottom_y] == pytest.approx(normalised(record.track_box),
                                                               abs=1e-6), where
    # The tlog is MAVProxy's record of the master link: timestamps never go backwards.
    stamps = [m._timestamp for m in logged]
    assert stamps == sorted(stamps)
