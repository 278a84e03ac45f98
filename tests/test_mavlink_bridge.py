"""The MAVLink bridge as a camera, with signing, and under network faults (pymavlink peers).

The peer is a UDP socket on 127.0.0.1 with pymavlink's own MAVLink 2 dialect module as
encoder/decoder (and its own signing code); the bridge is driven frame by frame over a
real :class:`envs.loop.PursuitLoop` at 160x120.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from envs import mavlink_config, mavlink_messages, mavlink_safe_stop
from envs.loop import PursuitLoop
from envs.loss import TrackStatus
from envs.mavlink import BridgeConfig, MavlinkBridge
from envs.mavlink_signing import key_from_file, key_from_passphrase, signing_timestamp
from scenarios.schema import load_scenario

WIDTH, HEIGHT = 160, 120
KEY = key_from_passphrase("night pursuit")
PEER = (255, 190)  # a ground station's ids


@pytest.fixture(scope="module")
def loop():
    with PursuitLoop(load_scenario("urban_night_car"), resolution=(WIDTH, HEIGHT)) as pursuit:
        yield pursuit


@pytest.fixture
def fresh(loop):
    loop.reset(seed=0)
    return loop


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Peer:
    """A pymavlink endpoint on a UDP socket (optionally signing with ``key``)."""

    def __init__(self, key: bytes | None = None, strict: bool = False,
                 ids: tuple[int, int] = PEER) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink2.MAVLink(None, srcSystem=ids[0], srcComponent=ids[1])
        self.mav.robust_parsing = True
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 1
            self.mav.signing.timestamp = signing_timestamp()
        self.strict = strict

    def send(self, message, port: int) -> None:
        self.sock.sendto(message.pack(self.mav), ("127.0.0.1", port))

    def command(self, port: int, command: int, *params: float, target=(1, 100)) -> None:
        values = [*params, *[0.0] * (7 - len(params))]
        self.send(self.mav.command_long_encode(*target, command, 0, *values), port)

    def receive(self, wait_s: float = 0.3) -> list:
        self.sock.settimeout(wait_s)
        out = []
        try:
            while True:
                out.extend(self.mav.parse_buffer(self.sock.recv(65536)) or ())
                self.sock.settimeout(0.05)
        except TimeoutError:
            return out

    def close(self) -> None:
        self.sock.close()


def of_type(messages, kind):
    return [m for m in messages if m.get_type() == kind]


def acks(messages):
    return [(m.command, m.result, m.result_param2) for m in of_type(messages, "COMMAND_ACK")]


@pytest.fixture
def camera(fresh):
    """(loop, bridge as camera component 100 on udpin, peer) after one frame."""
    port = free_port()
    bridge = MavlinkBridge(BridgeConfig(url=f"udpin:127.0.0.1:{port}", component_id=100))
    peer = Peer()
    bridge.on_frame(fresh, fresh.step())
    yield fresh, bridge, peer, port
    bridge.close()
    peer.close()


def ask(bridge, peer, port, command, *params, target=(1, 100)):
    peer.command(port, command, *params, target=target)
    bridge.serve(timeout_s=0.5)
    return peer.receive()


# --------------------------------------------------------------------------- camera protocol


def test_camera_information_answers_request_message_and_legacy_request(camera):
    _, bridge, peer, port = camera
    for command, params in ((mavlink2.MAV_CMD_REQUEST_MESSAGE, (259,)),
                            (mavlink2.MAV_CMD_REQUEST_CAMERA_INFORMATION, (1,))):
        replies = ask(bridge, peer, port, command, *params)
        assert acks(replies) == [(command, mavlink2.MAV_RESULT_ACCEPTED, 0)]
        ack = of_type(replies, "COMMAND_ACK")[0]
        assert (ack.target_system, ack.target_component) == PEER
        (info,) = of_type(replies, "CAMERA_INFORMATION")
        assert (info.get_srcSystem(), info.get_srcComponent()) == (1, 100)
        assert info.flags & mavlink2.CAMERA_CAP_FLAGS_HAS_TRACKING_RECTANGLE
        assert info.flags & mavlink2.CAMERA_CAP_FLAGS_HAS_TRACKING_POINT
        assert (info.resolution_h, info.resolution_v) == (WIDTH, HEIGHT)
        # 70 deg horizontal field of view on 3 um pixels: f = (W / 2) / tan(35 deg) px.
        fx = WIDTH / 2 / math.tan(math.radians(35.0))
        assert info.focal_length == pytest.approx(fx * 0.003, rel=1e-5)
        assert info.sensor_size_h == pytest.approx(WIDTH * 0.003, rel=1e-5)
        assert bytes(info.vendor_name).rstrip(b"\0") == b"adtrack"


def test_discovery_requests_are_answered_or_unsupported(camera):
    _, bridge, peer, port = camera
    request = mavlink2.MAV_CMD_REQUEST_MESSAGE
    for msg_id, kind in ((260, "CAMERA_SETTINGS"), (261, "STORAGE_INFORMATION"),
                         (262, "CAMERA_CAPTURE_STATUS"), (275, "CAMERA_TRACKING_IMAGE_STATUS")):
        replies = ask(bridge, peer, port, request, msg_id)
        assert acks(replies) == [(request, mavlink2.MAV_RESULT_ACCEPTED, 0)]
        assert len(of_type(replies, kind)) == 1, kind
    storage = of_type(ask(bridge, peer, port, mavlink2.MAV_CMD_REQUEST_STORAGE_INFORMATION, 0, 1),
                      "STORAGE_INFORMATION")[0]
    assert storage.status == mavlink2.STORAGE_STATUS_NOT_SUPPORTED and storage.storage_count == 0
    replies = ask(bridge, peer, port, request, 269)  # VIDEO_STREAM_INFORMATION: no stream
    assert acks(replies) == [(request, mavlink2.MAV_RESULT_UNSUPPORTED, 1)]
    replies = ask(bridge, peer, port, mavlink2.MAV_CMD_DO_SET_MODE, 1)
    assert acks(replies) == [(mavlink2.MAV_CMD_DO_SET_MODE, mavlink2.MAV_RESULT_UNSUPPORTED, 0)]
    peer.send(peer.mav.ping_encode(123456, 7, 0, 0), port)  # a ping request
    bridge.serve(timeout_s=0.5)
    (pong,) = of_type(peer.receive(), "PING")
    assert (pong.time_usec, pong.seq, pong.target_system, pong.target_component) == \
        (123456, 7, *PEER)
    # Addressed to another component (the autopilot): not ours, no answer, counted.
    assert acks(ask(bridge, peer, port, request, 259, target=(1, 1))) == []
    summary = bridge.summary()
    assert summary["ignored_commands"] == 1
    assert summary["commands"]["MAV_CMD_REQUEST_MESSAGE"] == {"MAV_RESULT_ACCEPTED": 4,
                                                              "MAV_RESULT_UNSUPPORTED": 1}


def test_camera_component_heartbeat_type(camera):
    loop, bridge, peer, port = camera
    ask(bridge, peer, port, mavlink2.MAV_CMD_REQUEST_MESSAGE, 259)  # the peer is now known
    bridge._next_heartbeat_s = 0.0  # the first frame's heartbeat went nowhere: no peer yet
    bridge.on_frame(loop, loop.step())
    (heartbeat,) = of_type(peer.receive(), "HEARTBEAT")
    assert heartbeat.type == mavlink2.MAV_TYPE_CAMERA
    assert (heartbeat.get_srcSystem(), heartbeat.get_srcComponent()) == (1, 100)
    assert bridge.summary()["dropped"]["no_peer"] >= 3


def status_after_frame(loop, bridge, peer):
    bridge.on_frame(loop, loop.step())
    return of_type(peer.receive(), "CAMERA_TRACKING_IMAGE_STATUS")[-1]


def test_track_rectangle_restarts_the_tracker_on_that_region(camera):
    loop, bridge, peer, port = camera
    old_tracker = loop.tracker
    region = (0.1, 0.2, 0.4, 0.6)  # a patch of background, far from the car
    replies = ask(bridge, peer, port, mavlink2.MAV_CMD_CAMERA_TRACK_RECTANGLE, *region)
    assert acks(replies) == [(mavlink2.MAV_CMD_CAMERA_TRACK_RECTANGLE,
                              mavlink2.MAV_RESULT_ACCEPTED, 0)]
    assert loop.tracker is not old_tracker and loop.tracking
    w, h = 0.3 * WIDTH, 0.4 * HEIGHT
    assert loop.servo.reference_size == pytest.approx(math.sqrt(w * h) / WIDTH)
    status = status_after_frame(loop, bridge, peer)
    assert status.tracking_mode == mavlink2.CAMERA_TRACKING_MODE_RECTANGLE
    # One frame later the tracker reports (about) the commanded region, not the car.
    got = (status.rec_top_x, status.rec_top_y, status.rec_bottom_x, status.rec_bottom_y)
    assert got == pytest.approx(region, abs=0.05)


def test_track_point_tracks_the_square_around_the_point(camera):
    loop, bridge, peer, port = camera
    replies = ask(bridge, peer, port, mavlink2.MAV_CMD_CAMERA_TRACK_POINT, 0.25, 0.5, 0.1)
    assert acks(replies)[0][1] == mavlink2.MAV_RESULT_ACCEPTED
    side = 0.2 * WIDTH  # radius 0.1 of the width each side
    assert loop.servo.reference_size == pytest.approx(side / WIDTH)
    status = status_after_frame(loop, bridge, peer)
    assert status.tracking_mode == mavlink2.CAMERA_TRACKING_MODE_POINT
    assert (status.point_x, status.point_y) == pytest.approx((0.25, 0.5), abs=0.05)


@pytest.mark.parametrize(("command", "params", "param"), [
    (mavlink2.MAV_CMD_CAMERA_TRACK_RECTANGLE, (math.nan, 0.2, 0.4, 0.6), 1),
    (mavlink2.MAV_CMD_CAMERA_TRACK_RECTANGLE, (0.1, 0.2, 1.4, 0.6), 3),  # outside the image
    (mavlink2.MAV_CMD_CAMERA_TRACK_RECTANGLE, (0.5, 0.5, 0.4, 0.6), 3),  # corners swapped
    (mavlink2.MAV_CMD_CAMERA_TRACK_RECTANGLE, (0.5, 0.5, 0.5, 0.6), 3),  # zero width
    (mavlink2.MAV_CMD_CAMERA_TRACK_RECTANGLE, (0.1, 0.2, 0.4, 0.21), 4),  # 1.2 px high
    (mavlink2.MAV_CMD_CAMERA_TRACK_POINT, (0.5, -0.1, 0.1), 2),
    (mavlink2.MAV_CMD_CAMERA_TRACK_POINT, (0.5, 0.5, 0.0), 3),  # zero radius
])
def test_bad_regions_are_denied_with_the_parameter_and_a_reason(camera, command, params, param):
    loop, bridge, peer, port = camera
    tracker = loop.tracker
    replies = ask(bridge, peer, port, command, *params)
    assert acks(replies) == [(command, mavlink2.MAV_RESULT_DENIED, param)]
    (text,) = of_type(replies, "STATUSTEXT")
    assert text.severity == mavlink2.MAV_SEVERITY_WARNING and text.text.startswith(f"param{param} ")
    assert loop.tracker is tracker and loop.tracking  # the track goes on untouched


def test_stop_tracking_then_track_again(camera):
    loop, bridge, peer, port = camera
    replies = ask(bridge, peer, port, mavlink2.MAV_CMD_CAMERA_STOP_TRACKING)
    assert acks(replies) == [(mavlink2.MAV_CMD_CAMERA_STOP_TRACKING,
                              mavlink2.MAV_RESULT_ACCEPTED, 0)]
    assert not loop.tracking
    status = status_after_frame(loop, bridge, peer)
    step = loop.last
    assert step.track is None and step.status == TrackStatus.LOST
    assert step.servo_mode == "hold" and math.isnan(step.iou)
    assert status.tracking_status == mavlink2.CAMERA_TRACKING_STATUS_FLAGS_IDLE
    assert status.tracking_mode == mavlink2.CAMERA_TRACKING_MODE_NONE
    assert all(math.isnan(getattr(status, f)) for f in ("point_x", "point_y", "radius",
                                                         "rec_top_x", "rec_bottom_y"))
    replies = ask(bridge, peer, port, mavlink2.MAV_CMD_CAMERA_TRACK_RECTANGLE, 0.4, 0.3, 0.6, 0.6)
    assert acks(replies)[0][1] == mavlink2.MAV_RESULT_ACCEPTED
    status = status_after_frame(loop, bridge, peer)
    assert status.tracking_status == mavlink2.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
    assert loop.last.track is not None and loop.last.status == TrackStatus.TRACKING


def test_lost_status_sends_nan_and_no_geo(camera):
    loop, bridge, peer, port = camera
    ask(bridge, peer, port, mavlink2.MAV_CMD_REQUEST_MESSAGE, 275)  # register the peer
    step = loop.step()
    bridge.on_frame(loop, dataclasses.replace(step, status=TrackStatus.LOST))
    messages = peer.receive()
    (status,) = of_type(messages, "CAMERA_TRACKING_IMAGE_STATUS")
    assert status.tracking_status == (mavlink2.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
                                      | mavlink2.CAMERA_TRACKING_STATUS_FLAGS_COASTING)
    assert all(math.isnan(v) for v in (status.point_x, status.point_y, status.rec_top_x,
                                        status.rec_top_y, status.rec_bottom_x,
                                        status.rec_bottom_y))
    assert of_type(messages, "CAMERA_TRACKING_GEO_STATUS") == []
    bridge.on_frame(loop, loop.step())  # tracked again: a geo estimate
    assert len(of_type(peer.receive(), "CAMERA_TRACKING_GEO_STATUS")) == 1


def test_geo_status_matches_the_true_target_position(fresh):
    """The ray through the track box centre lands within 2.5 m of the car's true centre."""
    peer = Peer()
    bridge = MavlinkBridge(BridgeConfig(url=f"udpout:127.0.0.1:{peer.port}"))
    origin = bridge.origin
    radius = 6378100.0  # pymavlink's sphere
    errors = []
    try:
        for _ in range(8):
            step = fresh.step()
            bridge.on_frame(fresh, step)
            (geo,) = of_type(peer.receive(0.3), "CAMERA_TRACKING_GEO_STATUS")
            truth = fresh.world.targets[0].position
            north = math.radians(geo.lat / 1e7 - origin.lat_deg) * radius
            east = math.radians(geo.lon / 1e7 - origin.lon_deg) * radius * math.cos(
                math.radians(origin.lat_deg))
            errors.append(math.hypot(east - truth[0], north - truth[1]))
            assert geo.alt == pytest.approx(origin.alt_m + 0.74, abs=1e-3)  # car centre height
            camera = fresh.session.camera.pose_in(fresh.world).position
            assert geo.dist == pytest.approx(float(np.linalg.norm(truth - camera)), abs=2.5)
            assert geo.h_acc > 0 and geo.v_acc == pytest.approx(0.74)
    finally:
        bridge.close()
        peer.close()
    assert max(errors) < 2.5, errors


# --------------------------------------------------------------------------- signing


def test_passphrase_and_key_file(tmp_path):
    # FIPS 180-2 SHA-256 test vector of "abc".
    assert key_from_passphrase("abc") == bytes.fromhex(
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad")
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    hexed = tmp_path / "hex.key"
    hexed.write_text(KEY.hex() + "\n")
    assert key_from_file(raw) == key_from_file(hexed) == KEY
    short = tmp_path / "short.key"
    short.write_bytes(b"0123")
    with pytest.raises(ValueError, match=r"short\.key"):
        key_from_file(short)
    with pytest.raises(ValueError, match=r"missing\.key"):
        BridgeConfig(url="udpout:127.0.0.1:14550", signing_key_file=str(tmp_path / "missing.key"))


def test_strict_receiver_accepts_everything_the_signing_bridge_sends(fresh):
    strict = Peer(key=KEY)  # pymavlink with a key and no allow_unsigned_callback: strict
    stranger = Peer(key=hashlib.sha256(b"other").digest())
    bridge = MavlinkBridge(BridgeConfig(url=f"udpout:127.0.0.1:{strict.port}",
                                        signing_passphrase="night pursuit"))
    copy = MavlinkBridge(BridgeConfig(url=f"udpout:127.0.0.1:{stranger.port}",
                                      signing_passphrase="night pursuit"))
    try:
        for _ in range(3):
            step = fresh.step()
            bridge.on_frame(fresh, step)
            copy.on_frame(fresh, step)
        got = strict.receive()
        rejected = stranger.receive()
    finally:
        bridge.close()
        copy.close()
        strict.close()
        stranger.close()
    sent = sum(n["count"] for n in bridge.summary()["sent"].values())
    assert len(got) == sent >= 10
    assert all(m.get_type() != "BAD_DATA" and m.get_signed() for m in got)
    assert strict.mav.signing.goodsig_count == sent
    # The same frames under another key are all refused: the check is real.
    assert len(rejected) == sent and all(m.get_type() == "BAD_DATA" for m in rejected)


def test_strict_bridge_rejects_unsigned_and_wrongly_signed_commands(camera):
    loop, _, _, _ = camera
    port = free_port()
    bridge = MavlinkBridge(BridgeConfig(url=f"udpin:127.0.0.1:{port}", component_id=100,
                                        signing_key_file=None, signing_passphrase="night pursuit"))
    unsigned, wrong, right = Peer(), Peer(key=hashlib.sha256(b"guess").digest()), Peer(key=KEY)
    try:
        bridge.on_frame(loop, loop.step())
        request = (mavlink2.MAV_CMD_REQUEST_MESSAGE, 259)
        assert acks(ask(bridge, unsigned, port, *request)) == []
        assert acks(ask(bridge, wrong, port, *request)) == []
        assert acks(ask(bridge, unsigned, port, mavlink2.MAV_CMD_CAMERA_STOP_TRACKING)) == []
        assert loop.tracking  # the unsigned stop did nothing
        # A forged frame on the genuine peer's stream with a far-future timestamp ...
        forger = Peer(key=hashlib.sha256(b"guess").digest())
        forger.mav.signing.link_id = right.mav.signing.link_id
        forger.mav.signing.timestamp = signing_timestamp() + 10**12
        assert acks(ask(bridge, forger, port, *request)) == []
        # ... does not lock the genuine peer out: its signed request is answered, signed.
        replies = ask(bridge, right, port, *request)
        assert acks(replies) == [(request[0], mavlink2.MAV_RESULT_ACCEPTED, 0)]
        assert all(m.get_signed() for m in replies) and right.mav.signing.badsig_count == 0
        summary = bridge.summary()
    finally:
        for peer in (unsigned, wrong, right, forger):
            peer.close()
        bridge.close()
    assert summary["rejected_unsigned"] == 2 and summary["rejected_bad_signature"] == 2
    assert summary["rejected"] == {"COMMAND_LONG": 4}
    assert summary["commands"] == {"MAV_CMD_REQUEST_MESSAGE": {"MAV_RESULT_ACCEPTED": 1}}


# --------------------------------------------------------------------------- robustness


def test_closed_port_is_counted_and_survived(fresh):
    port = free_port()  # nobody listens: the kernel answers ICMP port unreachable
    with MavlinkBridge(BridgeConfig(url=f"udpout:127.0.0.1:{port}")) as bridge:
        for _ in range(3):
            bridge.on_frame(fresh, fresh.step())
            time.sleep(0.01)
        summary = bridge.finish()
    assert summary["send_errors"].get("ECONNREFUSED", 0) >= 1
    assert summary["sent"]["SET_POSITION_TARGET_LOCAL_NED"]["count"] == 3


def test_garbage_and_unknown_messages_are_counted_and_survived(camera):
    _, bridge, peer, port = camera
    peer.sock.sendto(b"\x00\x01garbage\xfe\x03\x00", ("127.0.0.1", port))
    # A well-formed MAVLink 2 header for message id 60001, which no dialect defines.
    unknown = bytes([0xFD, 2, 0, 0, 7, 255, 190, 0x61, 0xEA, 0x00, 1, 2, 0x12, 0x34])
    peer.sock.sendto(unknown, ("127.0.0.1", port))
    peer.sock.sendto(bytes([0xFD, 200, 0, 0]), ("127.0.0.1", port))  # truncated frame
    bridge.serve(timeout_s=0.3)
    replies = ask(bridge, peer, port, mavlink2.MAV_CMD_REQUEST_MESSAGE, 259)
    assert acks(replies) == [(mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAV_RESULT_ACCEPTED, 0)]
    summary = bridge.summary()
    assert summary["malformed"] >= 1
    assert summary["received"]["UNKNOWN_60001"]["count"] == 1
    assert summary["received"]["COMMAND_LONG"]["count"] == 1


def test_tcp_without_server_drops_and_tcpin_serves_a_client(fresh):
    absent = free_port()
    with MavlinkBridge(BridgeConfig(url=f"tcp:127.0.0.1:{absent}")) as bridge:
        bridge.on_frame(fresh, fresh.step())
        summary = bridge.summary()
    assert summary["dropped"]["no_peer"] >= 3
    port = free_port()
    with MavlinkBridge(BridgeConfig(url=f"tcpin:127.0.0.1:{port}")) as bridge, \
            socket.create_connection(("127.0.0.1", port), timeout=2.0) as client:
        bridge.serve(timeout_s=0.5)  # accept
        bridge.on_frame(fresh, fresh.step())
        parser = mavlink2.MAVLink(None)
        client.settimeout(2.0)
        messages = parser.parse_buffer(client.recv(65536)) or []
    assert "HEARTBEAT" in {m.get_type() for m in messages}


def test_realtime_paces_frames_to_wall_time(fresh):
    peer = Peer()
    with MavlinkBridge(BridgeConfig(url=f"udpout:127.0.0.1:{peer.port}", realtime=True)) as b:
        steps = [fresh.step() for _ in range(4)]
        start = time.monotonic()
        for step in steps[:3]:  # already simulated: the bridge must wait for each one's time
            b.on_frame(fresh, step)
        elapsed = time.monotonic() - start
        assert b.late_frames == 0
        time.sleep(0.2)  # the simulation stalls for five frame periods: the next one is late
        b.on_frame(fresh, steps[3])
        assert b.summary()["late_frames"] == 1
    peer.close()
    assert elapsed >= steps[2].time_s - steps[0].time_s - 1e-3


# --------------------------------------------------------------------------- loop commands


def test_retarget_and_stop_validate(fresh):
    for box in ((1.0, 2.0, 0.0, 5.0), (np.nan, 2.0, 5.0, 5.0), (500.0, 10.0, 20.0, 20.0),
                (1.0, 2.0, 3.0)):
        with pytest.raises(ValueError, match="retarget box"):
            fresh.retarget(box)
    assert fresh.tracking
    fresh.stop_tracking()
    assert not fresh.tracking
    fresh.reset(seed=0)
    assert fresh.tracking  # a new episode tracks again


def test_public_names_are_importable_from_envs_mavlink():
    """The split modules' names stay reachable as ``envs.mavlink.NAME``, the same objects."""
    import envs.mavlink as bridge

    homes = {"BridgeConfig": mavlink_config, "COPTER_MODES": mavlink_config,
             "CAMERA_COMPONENTS": mavlink_config, "TRACKING_FLAGS": mavlink_messages,
             "CAMERA_FLAGS": mavlink_messages, "MODE_RETRY_S": mavlink_safe_stop}
    for name, home in homes.items():
        assert name in bridge.__all__
        assert getattr(bridge, name) is getattr(home, name), name
    assert issubclass(bridge.MavlinkBridge, mavlink_safe_stop.SafeStop)
    # ArduCopter Mode::Number (mode.h) and MAV_COMP_ID_CAMERA..CAMERA6 = 100..105.
    assert bridge.COPTER_MODES["BRAKE"] == 17 and bridge.COPTER_MODES["LOITER"] == 5
    assert list(bridge.CAMERA_COMPONENTS) == [100, 101, 102, 103, 104, 105]


def test_importing_the_config_module_alone_switches_mavutil_to_mavlink2():
    """``envs.mavlink_config`` (imported without ``envs.mavlink``) makes mavutil speak v2."""
    code = ("import os; os.environ.pop('MAVLINK20', None)\n"
            "from pymavlink import mavutil\n"
            "before = mavutil.mavlink.WIRE_PROTOCOL_VERSION\n"
            "import envs.mavlink_config\n"
            "print(before, mavutil.mavlink.WIRE_PROTOCOL_VERSION, os.environ['MAVLINK20'])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=Path(__file__).resolve().parents[1])
    assert out.stdout.split() == ["1.0", "2.0", "1"]
