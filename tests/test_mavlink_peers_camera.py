"""MAVSDK's Camera plugin as a ground station against the bridge as a MAVLink camera.

A real-time 160x120 run announces the camera (component 100); while it flies, MAVSDK
discovers the camera from its heartbeat and CAMERA_INFORMATION, then restarts the tracker
on a rectangle away from the car, stops it and restarts it on a point, each command
ACKed. The run's frame records and the CAMERA_TRACKING_IMAGE_STATUS that MAVSDK decodes
show the tracker following each command.
"""

from __future__ import annotations

import math

import numpy as np

from adtrack.eval.metrics import iou
from scenarios.runner import RunOptions

from mavlink_peers import BackgroundRun, free_udp_port, mavsdk_ground_station, wait_for

WIDTH, HEIGHT = 160, 120
#: MAV_COMP_ID_CAMERA; MAV_TYPE_CAMERA.
CAMERA, MAV_TYPE_CAMERA = 100, 30
#: CAMERA_CAP_FLAGS HAS_TRACKING_POINT, HAS_TRACKING_RECTANGLE (common.xml).
HAS_TRACKING_POINT, HAS_TRACKING_RECTANGLE = 512, 1024
#: CAMERA_TRACKING_STATUS_FLAGS_IDLE; CAMERA_TRACKING_MODE NONE, POINT, RECTANGLE.
STATUS_IDLE = 0
MODE_NONE, MODE_POINT, MODE_RECTANGLE = 0, 1, 2


def pixels(left: float, top: float, right: float, bottom: float) -> np.ndarray:
    """``(x, y, w, h)`` pixels of a rectangle given as image fractions."""
    return np.array([left * WIDTH, top * HEIGHT, (right - left) * WIDTH,
                     (bottom - top) * HEIGHT])


def status_box(message) -> np.ndarray:
    """Pixel box of a decoded CAMERA_TRACKING_IMAGE_STATUS (NaN when it has none)."""
    return pixels(*(message.value(k) for k in ("rec_top_x", "rec_top_y", "rec_bottom_x",
                                               "rec_bottom_y")))


def recent_status(gcs, accept, what: str):
    """Wait until one of the five newest CAMERA_TRACKING_IMAGE_STATUS decoded by MAVSDK
    satisfies ``accept``; return it.
    """
    return wait_for(lambda: next((m for m in gcs.messages("CAMERA_TRACKING_IMAGE_STATUS")[-5:]
                                  if accept(m)), None), what)


def test_mavsdk_camera_discovers_the_camera_and_commands_the_tracker(tmp_path):
    from mavsdk.plugins.camera import Camera, CameraResult

    port = free_udp_port()
    options = RunOptions(scenario="urban_night_car", duration_s=5.0, resolution=(WIDTH, HEIGHT),
                         video=False, progress=False, out=tmp_path / "run",
                         mavlink=f"udpout:127.0.0.1:{port}", realtime=True,
                         mavlink_options={"component_id": CAMERA})
    with mavsdk_ground_station(port) as gcs, BackgroundRun(options) as flight:
        camera = Camera(gcs.camera_system())
        info = wait_for(lambda: next((c for c in camera.camera_list().cameras
                                      if c.component_id == CAMERA), None),
                        "MAVSDK to list camera component 100 (CAMERA_INFORMATION)")
        car = status_box(recent_status(gcs, lambda m: True, "a tracking status"))
        assert np.isfinite(car).all(), "the run starts tracking the car"

        # A rectangle in the other half of the image from the car: no overlap with it.
        left = 0.6 if car[0] + 0.5 * car[2] < 0.5 * WIDTH else 0.15
        rectangle = (left, 0.3, left + 0.25, 0.6)
        region = pixels(*rectangle)
        assert iou(car, region) == 0.0
        before_rectangle = flight.frames()
        assert camera.track_rectangle(CAMERA, *rectangle) == CameraResult.SUCCESS
        after_rectangle = flight.frames()
        on_region = recent_status(gcs, lambda m: iou(status_box(m), region) > 0.5,
                                  "a tracking status on the commanded rectangle")
        assert on_region.fields["tracking_mode"] == MODE_RECTANGLE

        flight.wait_frames(after_rectangle + 5)
        before_stop = flight.frames()
        assert camera.track_stop(CAMERA) == CameraResult.SUCCESS
        after_stop = flight.frames()
        idle = recent_status(gcs, lambda m: m.fields["tracking_status"] == STATUS_IDLE,
                             "an IDLE tracking status after track_stop")
        assert idle.fields["tracking_mode"] == MODE_NONE and idle.fields["point_x"] is None

        flight.wait_frames(after_stop + 5)
        before_point = flight.frames()
        # The square of side 2 x radius x width around the point: 32 x 32 px at the centre.
        assert camera.track_point(CAMERA, 0.5, 0.5, 0.1) == CameraResult.SUCCESS
        after_point = flight.frames()
        square = np.array([64.0, 44.0, 32.0, 32.0])
        pointed = recent_status(gcs, lambda m: m.fields["tracking_mode"] == MODE_POINT,
                                "a POINT tracking status after track_point")
        flight.wait_frames(after_point + 5)
        information = gcs.messages("CAMERA_INFORMATION")[0].fields
        heartbeats = [m for m in gcs.messages("HEARTBEAT") if m.component_id == CAMERA]

    assert heartbeats and {m.fields["type"] for m in heartbeats} == {MAV_TYPE_CAMERA}
    # What MAVSDK read in CAMERA_INFORMATION.
    assert (info.vendor_name, info.horizontal_resolution_px, info.vertical_resolution_px) \
        == ("adtrack", WIDTH, HEIGHT)
    assert info.model_name.startswith("night camera")
    flags = information["flags"]
    assert flags & HAS_TRACKING_RECTANGLE and flags & HAS_TRACKING_POINT
    assert iou(status_box(pointed), square) > 0.5

    # The frames: the tracker follows each command from the first frame made after its ACK
    # (the command is served between two frames, so at most one frame after the call).
    records = flight.keeper.records
    boxes = [np.asarray(r.track_box) for r in records]
    assert all(iou(b, region) < 0.1 for b in boxes[:before_rectangle] if np.isfinite(b).all())
    assert iou(boxes[after_rectangle + 1], region) > 0.5
    assert all(r.status == "lost" and math.isnan(r.track_box[0])
               for r in records[after_stop + 1:before_point])
    assert iou(boxes[after_point + 1], square) > 0.5
    assert all(r.status != "lost" for r in records[after_rectangle + 1:before_stop])

    summary = flight.result.metrics["mavlink"]
    commands = summary["commands"]
    for name in ("MAV_CMD_CAMERA_TRACK_RECTANGLE", "MAV_CMD_CAMERA_STOP_TRACKING",
                 "MAV_CMD_CAMERA_TRACK_POINT"):
        assert commands[name] == {"MAV_RESULT_ACCEPTED": 1}, (name, commands)
    assert commands["MAV_CMD_REQUEST_MESSAGE"]["MAV_RESULT_ACCEPTED"] >= 1
    assert summary["heartbeat_type"] == "MAV_TYPE_CAMERA"
