"""MAVLink 2 signing end to end through a real peer: MAVProxy checking signatures.

MAVProxy holds the key as ``signing key PASSPHRASE`` (the sha256 of the passphrase, as
the bridge's ``signing_passphrase``) with ``allow_unsigned`` off, so it drops every
frame from the bridge that does not verify. A strict pymavlink receiver behind it (the
key, no unsigned callback) accepts what it forwards; its .tlog keeps the signatures.
"""

from __future__ import annotations

import hashlib
import time

import pytest
from pymavlink import mavutil

from scenarios.runner import RunOptions, run

from mavlink_peers import (
    BackgroundRun,
    MavproxyRouter,
    free_udp_port,
    mavsdk_ground_station,
    read_tlog,
    wait_for,
)

PASSPHRASE = "adtrack-peer-test"  # MAVProxy takes one word
KEY = hashlib.sha256(PASSPHRASE.encode()).digest()
#: MAVLink 2 incompat flag of a signed frame.
IFLAG_SIGNED = 0x01
BRIDGE = (1, 191)
#: MAVSDK's ids as a ground station (system 245, MAV_COMP_ID_MISSIONPLANNER).
MAVSDK_GCS = (245, 190)


def strict_mavproxy(master: int, out: int, tlog, passphrase: str) -> MavproxyRouter:
    """MAVProxy between the bridge (``master``) and ``out`` holding the key of ``passphrase``:
    it drops master frames that do not verify and forwards ``out``'s frames unchanged.
    """
    return MavproxyRouter(master, [out], tlog, [
        "set allow_unsigned 0",  # drop master frames that do not verify
        "set mavfwd_signing 0",  # forward the listener's frames as they are (no re-signing)
        f"signing key {passphrase}"], ready="Setup signing key")


def strict_listener(port: int):
    """A pymavlink endpoint on ``port`` accepting only frames signed with :data:`KEY`."""
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245,
                                          source_component=190)
    assert listener.WIRE_PROTOCOL_VERSION == "2.0"
    listener.setup_signing(KEY, sign_outgoing=True)
    return listener


def from_bridge(messages) -> list:
    return [m for m in messages if (m.get_srcSystem(), m.get_srcComponent()) == BRIDGE]


@pytest.mark.parametrize(("router_passphrase", "expected"),
                         [(PASSPHRASE, 25 + 5), ("another-passphrase", 0)])
def test_signed_run_passes_a_strict_mavproxy_only_with_the_same_key(tmp_path,
                                                                    router_passphrase,
                                                                    expected):
    master, out = free_udp_port(), free_udp_port()
    listener = strict_listener(out)
    try:
        with strict_mavproxy(master, out, tmp_path / "router.tlog", router_passphrase) \
                as router:
            result = run(RunOptions(scenario="urban_night_car", duration_s=1.0,
                                    resolution=(160, 120), video=False, progress=False,
                                    out=tmp_path / "run", mavlink=f"udpout:127.0.0.1:{master}",
                                    # exact counts: no watchdog stop on a compile pause
                                    mavlink_options={"signing_passphrase": PASSPHRASE,
                                                     "stall_timeout_s": None}))
            heard = []
            while (m := listener.recv_match(blocking=True, timeout=2.0)) is not None:
                heard.append(m)
    finally:
        listener.close()
    sent = result.metrics["mavlink"]["sent"]
    assert sent["SET_POSITION_TARGET_LOCAL_NED"]["count"] == 25
    assert result.metrics["mavlink"]["signing"]["enabled"] is True
    for messages, where in ((from_bridge(heard), "listener"),
                            (from_bridge(read_tlog(router.tlog, KEY)), "tlog")):
        # the 25 frames' setpoints, then the 5 zero-velocity stops of the safe end
        setpoints = [m for m in messages if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
        assert len(setpoints) == expected, where
        assert all(m.get_signed() and m._link_id == 0 for m in messages), where
        assert all(m.get_msgbuf()[2] & IFLAG_SIGNED for m in messages), where
    # Frames that do not verify reach neither the listener (not even as bad data) nor the log.
    assert [m for m in heard if m.get_type() == "BAD_DATA"] == []
    assert len(from_bridge(read_tlog(router.tlog))) == \
        len(from_bridge(read_tlog(router.tlog, KEY)))


def test_strict_bridge_acts_on_signed_commands_only(tmp_path):
    """Through MAVProxy: an unsigned track command is rejected (no ACK, counted), a signed
    stop command is ACKed with a signed COMMAND_ACK and stops the tracker.
    """
    master, out = free_udp_port(), free_udp_port()
    listener = strict_listener(out)
    options = RunOptions(scenario="urban_night_car", duration_s=4.0, resolution=(160, 120),
                         video=False, progress=False, out=tmp_path / "run",
                         mavlink=f"udpout:127.0.0.1:{master}", realtime=True,
                         mavlink_options={"signing_passphrase": PASSPHRASE})
    mav = mavutil.mavlink
    try:
        with strict_mavproxy(master, out, tmp_path / "router.tlog", PASSPHRASE), \
                BackgroundRun(options) as flight:
            wait_for(lambda: listener.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2),
                     "the bridge's heartbeat through MAVProxy")
            listener.mav.signing.sign_outgoing = False
            listener.mav.command_long_send(*BRIDGE, mav.MAV_CMD_CAMERA_TRACK_POINT, 0,
                                           0.5, 0.5, 0.1, 0, 0, 0, 0)
            unsigned_sent_at = flight.frames()
            flight.wait_frames(unsigned_sent_at + 10)
            listener.mav.signing.sign_outgoing = True
            before_stop = flight.frames()
            listener.mav.command_long_send(*BRIDGE, mav.MAV_CMD_CAMERA_STOP_TRACKING, 0,
                                           0, 0, 0, 0, 0, 0, 0)
            deadline = time.monotonic() + 5.0
            acks = []
            while time.monotonic() < deadline and not acks:
                ack = listener.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
                if ack is not None:
                    acks.append(ack)
            after_stop = flight.frames()
            flight.wait_frames(after_stop + 5)
    finally:
        listener.close()
    assert [(a.command, a.result) for a in acks] == \
        [(mav.MAV_CMD_CAMERA_STOP_TRACKING, mav.MAV_RESULT_ACCEPTED)]
    assert acks[0].get_signed() and (acks[0].target_system, acks[0].target_component) == \
        (245, 190)
    records = flight.keeper.records
    assert all(r.status != "lost" for r in records[:before_stop]), \
        "the unsigned track command changed nothing"
    assert all(r.status == "lost" for r in records[after_stop + 1:])
    summary = flight.result.metrics["mavlink"]
    assert summary["commands"] == {"MAV_CMD_CAMERA_STOP_TRACKING": {"MAV_RESULT_ACCEPTED": 1}}
    assert summary["rejected_unsigned"] >= 1 and summary["rejected"]["COMMAND_LONG"] >= 1
    assert summary["received"]["COMMAND_LONG"]["count"] == 1
    assert summary["signing"]["good_signatures"] >= 2  # MAVProxy's heartbeats and our stop


def test_mavsdk_commands_a_signed_camera_through_a_signing_mavproxy(tmp_path):
    """MAVSDK does not sign; MAVProxy holding the key signs what it forwards to the bridge
    (its default ``mavfwd_signing``), so MAVSDK's Camera plugin finds and commands the
    strict bridge, while the bridge's signed frames verify at MAVProxy.

    MAVProxy re-packs the frames it signs with its own ids, so it takes MAVSDK's ground
    station ids (245, 190) for the bridge's ACKs to reach MAVSDK.
    """
    from mavsdk.plugins.camera import Camera, CameraResult

    master, out = free_udp_port(), free_udp_port()
    options = RunOptions(scenario="urban_night_car", duration_s=4.0, resolution=(160, 120),
                         video=False, progress=False, out=tmp_path / "run",
                         mavlink=f"udpout:127.0.0.1:{master}", realtime=True,
                         mavlink_options={"signing_passphrase": PASSPHRASE, "component_id": 100})
    router = MavproxyRouter(master, [out], tmp_path / "router.tlog",
                            ["set allow_unsigned 0", f"signing key {PASSPHRASE}"],
                            ready="Setup signing key", source=MAVSDK_GCS)
    with mavsdk_ground_station(out) as gcs, router, BackgroundRun(options) as flight:
        camera = Camera(gcs.camera_system())
        wait_for(lambda: camera.camera_list().cameras, "MAVSDK to list the signed camera")
        assert camera.track_stop(100) == CameraResult.SUCCESS
        flight.wait_frames(flight.frames() + 3)
    summary = flight.result.metrics["mavlink"]
    assert summary["commands"]["MAV_CMD_CAMERA_STOP_TRACKING"] == {"MAV_RESULT_ACCEPTED": 1}
    assert summary["commands"]["MAV_CMD_REQUEST_MESSAGE"]["MAV_RESULT_ACCEPTED"] >= 1
    assert summary["rejected_unsigned"] == summary["rejected_bad_signature"] == 0
    assert summary["signing"]["good_signatures"] == sum(
        entry["count"] for entry in summary["received"].values())
