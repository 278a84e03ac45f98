"""The MAVLink bridge in a closed-loop run, decoded by an independent pymavlink parser.

A raw UDP socket on 127.0.0.1 receives every datagram the run sends; each one is checked
for MAVLink 2 framing and decoded with pymavlink's own MAVLink 2 dialect module, then
compared with the run's frames.csv (setpoints, track boxes) and the protocol's constants.
"""

from __future__ import annotations

import csv
import math
import socket

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from envs.mavlink import BridgeConfig
from scenarios.runner import RunOptions, run

FRAMES = 6
WIDTH, HEIGHT = 160, 120


def udp_receiver() -> tuple[socket.socket, int]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    return sock, sock.getsockname()[1]


def drain(sock: socket.socket) -> list[bytes]:
    sock.settimeout(0.3)
    datagrams = []
    try:
        while True:
            datagrams.append(sock.recv(65536))
    except TimeoutError:
        return datagrams


@pytest.fixture(scope="module")
def streamed_run(tmp_path_factory):
    """A 6-frame run streaming to a raw socket: (metrics, frames.csv rows, decoded messages)."""
    sock, port = udp_receiver()
    try:
        result = run(RunOptions(scenario="urban_night_car", duration_s=FRAMES / 25.0,
                                resolution=(WIDTH, HEIGHT), video=False, progress=False,
                                out=tmp_path_factory.mktemp("run") / "run",
                                mavlink=f"udpout:127.0.0.1:{port}",
                                # exact message counts: no watchdog stop if a first-use
                                # compile (numba) pauses a frame for over a second
                                mavlink_options={"stall_timeout_s": None}))
        datagrams = drain(sock)
    finally:
        sock.close()
    parser = mavlink2.MAVLink(None)
    messages = []
    for datagram in datagrams:
        assert datagram[0] == 0xFD  # MAVLink 2 start-of-frame, never 0xFE (MAVLink 1)
        decoded = parser.parse_buffer(datagram)
        assert decoded is not None and len(decoded) == 1
        messages.append(decoded[0])
    with (result.directory / "frames.csv").open() as f:
        rows = list(csv.DictReader(f))
    return result.metrics, rows, messages


def of_type(messages, kind):
    return [m for m in messages if m.get_type() == kind]


def test_every_frame_sends_a_body_ned_velocity_setpoint(streamed_run):
    metrics, rows, messages = streamed_run
    setpoints = of_type(messages, "SET_POSITION_TARGET_LOCAL_NED")
    # One per frame, then the safe stop of finish() (5 zero-velocity setpoints).
    setpoints, stops = setpoints[:FRAMES], setpoints[FRAMES:]
    assert len(setpoints) == len(rows) == metrics["frames"] == FRAMES
    assert len(stops) == 5 and messages[-5:] == stops
    for stop in stops:
        assert (stop.coordinate_frame, stop.type_mask) == (8, 1479)
        assert (stop.vx, stop.vy, stop.vz, stop.yaw_rate) == (0.0, 0.0, 0.0, 0.0)
    assert metrics["mavlink"]["safe_stop"] == {"reason": "finish", "stops_sent": 5,
                                               "mode_requested": None, "mode_ack": None,
                                               "stalls": 0}
    for message, row in zip(setpoints, rows, strict=True):
        assert (message.get_srcSystem(), message.get_srcComponent()) == (1, 191)
        assert (message.target_system, message.target_component) == (1, 1)
        assert message.coordinate_frame == mavlink2.MAV_FRAME_BODY_NED == 8
        # 1479 = ignore x, y, z (1+2+4), ax, ay, az (64+128+256) and yaw (1024).
        assert message.type_mask == 1 + 2 + 4 + 64 + 128 + 256 + 1024
        assert message.vx == pytest.approx(float(row["sp_forward_mps"]), abs=1e-5)
        assert message.vy == pytest.approx(float(row["sp_right_mps"]), abs=1e-5)
        assert message.vz == pytest.approx(float(row["sp_down_mps"]), abs=1e-5)
        assert message.yaw_rate == pytest.approx(float(row["sp_yaw_rate_rad_s"]), abs=1e-5)
        assert abs(message.time_boot_ms - 1000 * float(row["time_s"])) <= 1


def test_heartbeat_once_per_simulated_second_as_onboard_controller(streamed_run):
    metrics, _, messages = streamed_run
    heartbeats = of_type(messages, "HEARTBEAT")
    assert len(heartbeats) == 1  # 6 frames span 0.24 s: one heartbeat, with the first frame
    assert messages[0].get_type() == "HEARTBEAT"
    assert heartbeats[0].type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
    assert heartbeats[0].autopilot == mavlink2.MAV_AUTOPILOT_INVALID
    sent = metrics["mavlink"]["sent"]
    assert sent["HEARTBEAT"]["count"] == 1
    assert sent["SET_POSITION_TARGET_LOCAL_NED"]["count"] == FRAMES
    assert sent["SET_POSITION_TARGET_LOCAL_NED"]["per_sim_s"] == pytest.approx(25.0)
    assert metrics["mavlink"]["send_errors"] == {} and metrics["run"]["mavlink"].startswith(
        "udpout:127.0.0.1:")


def test_tracking_image_status_is_the_normalised_track_box(streamed_run):
    _, rows, messages = streamed_run
    statuses = of_type(messages, "CAMERA_TRACKING_IMAGE_STATUS")
    assert len(statuses) == FRAMES
    for message, row in zip(statuses, rows, strict=True):
        assert row["status"] == "tracking"
        x, y, w, h = (float(row[f"track_{k}"]) for k in "xywh")
        assert message.tracking_status == mavlink2.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
        assert message.tracking_mode == mavlink2.CAMERA_TRACKING_MODE_RECTANGLE
        assert message.target_data == mavlink2.CAMERA_TRACKING_TARGET_DATA_IN_STATUS
        expected = (x / WIDTH, y / HEIGHT, (x + w) / WIDTH, (y + h) / HEIGHT)
        got = (message.rec_top_x, message.rec_top_y, message.rec_bottom_x, message.rec_bottom_y)
        assert got == pytest.approx(expected, abs=1e-4)
        assert (message.point_x, message.point_y) == pytest.approx(
            ((x + w / 2) / WIDTH, (y + h / 2) / HEIGHT), abs=1e-4)
        assert message.radius == pytest.approx(max(w, h) / 2 / WIDTH, abs=1e-4)


def test_geo_status_accompanies_tracked_frames(streamed_run):
    _, _, messages = streamed_run
    geo = of_type(messages, "CAMERA_TRACKING_GEO_STATUS")
    assert len(geo) == FRAMES
    for message in geo:
        # Within 200 m of ArduPilot SITL's home (the default origin), on the ground.
        assert abs(message.lat / 1e7 - -35.363261) < 0.002
        assert abs(message.lon / 1e7 - 149.165230) < 0.002
        assert 584.0 < message.alt < 586.0
        assert 5.0 < message.dist < 50.0
        assert math.isnan(message.vel_n) and math.isnan(message.hdg)


@pytest.mark.parametrize(("url", "error"), [
    ("/dev/ttyUSB0", ValueError), ("http://x", ValueError), ("", ValueError),
    ("udpout:127.0.0.1", ValueError), ("udpout:127.0.0.1:0", ValueError),
    ("tcp:host:99999", ValueError), (5, TypeError)])
def test_bad_url_is_named(url, error):
    with pytest.raises(error, match=r"BridgeConfig\.url"):
        BridgeConfig(url=url)


@pytest.mark.parametrize(("values", "error", "match"), [
    ({"system_id": 0}, ValueError, "system_id"), ({"component_id": 256}, ValueError,
                                                  "component_id"),
    ({"target_system": 1.5}, TypeError, "target_system"),
    ({"realtime": "yes"}, TypeError, "realtime"),
    ({"colour": 1}, ValueError, "unknown BridgeConfig key"),
    ({"home_lat_deg": 95.0}, ValueError, r"BridgeConfig\.home_lat_deg must be a number in "
                                         r"\[-89, 89\], got 95\.0"),
    ({"stop_mode": "HOVER"}, ValueError, "stop_mode"),
    ({"signing_passphrase": "a", "signing_key_file": "k"}, ValueError, "not both"),
])
def test_bad_settings_are_named(values, error, match):
    with pytest.raises(error, match=match):
        BridgeConfig.from_mapping({"url": "udpout:127.0.0.1:14550", **values})


@pytest.mark.parametrize("url", ["udpin:0.0.0.0:14550", "tcpin:0.0.0.0:5760", "udpin::14550"])
def test_listening_is_loopback_only_unless_allowed(url):
    with pytest.raises(ValueError, match="allow_remote"):
        BridgeConfig(url=url)
    assert BridgeConfig(url=url, allow_remote=True).allow_remote
    assert BridgeConfig(url="udpin:127.0.0.1:14550").url  # loopback needs no permission
    assert BridgeConfig(url="udpin:localhost:14550").url


def test_geo_conversion_hand_case():
    from envs.mavlink_camera import GeoOrigin

    origin = GeoOrigin(lat_deg=0.0, lon_deg=10.0, alt_m=100.0)
    # 1 km north on a 6378.1 km sphere: 1000 / 6378100 rad of latitude; 2 m up.
    lat, lon, alt = origin.to_geo(np.array([0.0, 1000.0, 2.0]))
    assert lat == pytest.approx(np.degrees(1000.0 / 6378100.0), rel=1e-6)
    assert lon == pytest.approx(10.0, abs=1e-9) and alt == pytest.approx(102.0)
    lat, lon, _ = origin.to_geo(np.array([1000.0, 0.0, 0.0]))  # east along the equator
    assert lon - 10.0 == pytest.approx(np.degrees(1000.0 / 6378100.0), rel=1e-6)


def test_command_line_options_reach_the_bridge(tmp_path, capsys):
    """`adtrack run --mavlink URL --realtime --mavlink-option component_id=100`."""
    import json

    from scenarios.cli import main

    sock, port = udp_receiver()
    try:
        code = main(["run", "urban_night_car", "--mavlink", f"udpout:127.0.0.1:{port}",
                     "--realtime", "--mavlink-option", "component_id=100", "--duration", "0.08",
                     "--resolution", "160x120", "--no-video", "--quiet",
                     "--out", str(tmp_path / "run")])
        datagrams = drain(sock)
    finally:
        sock.close()
    assert code == 0, capsys.readouterr().err
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    block = metrics["mavlink"]
    assert block["config"]["component_id"] == 100 and block["config"]["realtime"] is True
    assert block["heartbeat_type"] == "MAV_TYPE_CAMERA" and block["frames"] == 2
    parser = mavlink2.MAVLink(None)
    heartbeat = parser.parse_buffer(datagrams[0])[0]
    assert heartbeat.get_type() == "HEARTBEAT" and heartbeat.type == mavlink2.MAV_TYPE_CAMERA
    assert heartbeat.get_srcComponent() == 100


def test_command_line_errors_are_named(tmp_path, capsys):
    from scenarios.cli import main

    out = str(tmp_path / "run")
    assert main(["run", "--realtime", "--out", out, "--no-video", "--quiet"]) == 2
    assert "realtime pacing is for a MAVLink peer" in capsys.readouterr().err
    assert main(["run", "--mavlink", "udpin:0.0.0.0:14550", "--out", out, "--quiet"]) == 2
    assert "allow_remote" in capsys.readouterr().err
    assert main(["run", "--mavlink", "udpout:127.0.0.1:14550", "--mavlink-option", "sysid=3",
                 "--out", out, "--quiet"]) == 2
    assert "unknown BridgeConfig key(s) ['sysid']" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
