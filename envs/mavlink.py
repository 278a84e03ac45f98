"""MAVLink 2 bridge of a closed-loop run: setpoints and camera tracking out, track commands in.

:class:`MavlinkBridge` is a run observer (:class:`scenarios.runner.RunObserver`):
after every camera frame it sends, from system :attr:`BridgeConfig.system_id` and
component :attr:`BridgeConfig.component_id`,

``HEARTBEAT``
    every second, type ``MAV_TYPE_ONBOARD_CONTROLLER`` (component 191, the default) or
    ``MAV_TYPE_CAMERA`` (components 100-105), autopilot ``MAV_AUTOPILOT_INVALID``;
``SET_POSITION_TARGET_LOCAL_NED``
    every frame, to the autopilot (:attr:`BridgeConfig.target_system` /
    ``target_component``), ``coordinate_frame = MAV_FRAME_BODY_NED`` (8), ``type_mask =
    1479`` (:data:`sim.control.MAVLINK_TYPE_MASK`: velocity and yaw rate used, the rest
    ignored), ``vx, vy, vz`` = the setpoint's forward, right, down speeds (m/s, all three
    always given), ``yaw_rate`` (rad/s, positive clockwise from above);
``CAMERA_TRACKING_IMAGE_STATUS``
    every frame: the track box as image fractions (rectangle and centre point, clipped
    to 0..1, radius = half the larger side / image width), NaN when lost or stopped;
    status flags from :class:`envs.loss.TrackStatus` (see :data:`TRACKING_FLAGS`), mode
    rectangle or point (as the track was last started), ``target_data = IN_STATUS``;
``CAMERA_TRACKING_GEO_STATUS``
    when the target's position can be estimated (:mod:`envs.mavlink_camera`: the ray
    through the box centre on the plane at the target's centre height), as lat/lon
    around :attr:`BridgeConfig.home_lat_deg` / ``home_lon_deg``; unknown fields NaN.

and it answers, as a MAVLink camera, ``COMMAND_LONG`` / ``COMMAND_INT`` addressed to it
(or broadcast): ``MAV_CMD_REQUEST_MESSAGE`` for ``CAMERA_INFORMATION`` (tracking
capability flags), ``CAMERA_SETTINGS``, ``STORAGE_INFORMATION`` (no storage),
``CAMERA_CAPTURE_STATUS`` (idle) and ``CAMERA_TRACKING_IMAGE_STATUS``, the legacy
``MAV_CMD_REQUEST_CAMERA_INFORMATION`` / ``_CAMERA_SETTINGS`` / ``_STORAGE_INFORMATION``
/ ``_CAMERA_CAPTURE_STATUS``, ``MAV_CMD_CAMERA_TRACK_RECTANGLE`` and ``_TRACK_POINT``
(restart the tracker on that region of the last frame,
:meth:`envs.loop.PursuitLoop.retarget`)
and ``MAV_CMD_CAMERA_STOP_TRACKING`` (:meth:`envs.loop.PursuitLoop.stop_tracking`),
each with a ``COMMAND_ACK``: ``ACCEPTED``; ``DENIED`` for a bad region (NaN, outside
0..1, corners swapped, too small) with ``result_param2`` = the offending parameter
number and a ``STATUSTEXT`` giving the reason; ``FAILED`` when the loop has no
tracker; ``UNSUPPORTED`` for other commands and messages. A ``PING`` request is answered
(ping protocol); other messages are counted.

Time and rates
--------------
Every rate is per *simulated* second: one setpoint and one tracking status per camera
frame, a heartbeat per simulated second, ``time_boot_ms`` = simulated time since the
reset. Without pacing the run goes as fast as the simulation can, so the wall-clock
rates are those times the simulation speed. With :attr:`BridgeConfig.realtime`
(``adtrack run --realtime``) each frame waits until its simulated time has elapsed in
wall time (serving incoming messages meanwhile), so an autopilot or SITL sees real
rates (ArduPilot stops after 3 s without a setpoint, PX4 needs more than 2 Hz); frames
that finish later than one frame period behind are counted as ``late_frames``.

Robustness
----------
Nothing the network does stops the run: sends never block (:mod:`envs.mavlink_link`),
socket errors, malformed bytes, unknown messages and rejected (unsigned or badly
signed, :mod:`envs.mavlink_signing`) frames are logged once per kind with
:mod:`logging` and counted in :meth:`MavlinkBridge.summary`, the ``mavlink`` block of
``metrics.json``.

Safe end
--------
Whenever the stream of setpoints ends (``finish``, ``close``, an exception, Ctrl-C,
``SIGTERM``, interpreter exit, a stalled loop) the bridge stops the vehicle:
:mod:`envs.mavlink_safe_stop`.

Files
-----
:mod:`envs.mavlink_config` (:class:`BridgeConfig`), :mod:`envs.mavlink_messages`
(the outgoing messages), :mod:`envs.mavlink_safe_stop` (the safe end),
:mod:`envs.mavlink_camera` (image and geographic geometry, track regions),
:mod:`envs.mavlink_link` (sockets), :mod:`envs.mavlink_signing` (signing) and
:mod:`envs.mavlink_dialect` (MAVLink 2 only: importing it, as importing this module does,
sets ``MAVLINK20=1`` for every pymavlink user of the process); this module holds
:class:`MavlinkBridge`, which composes them, and keeps their public names importable
from here.
"""

from __future__ import annotations

import atexit
import logging
import math
import signal
import threading
import time
from collections import Counter, defaultdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from adtrack.errors import InvalidType, InvalidValue
from envs.mavlink_camera import RegionError, point_region, rectangle_region
from envs.mavlink_config import CAMERA_COMPONENTS, COPTER_MODES, BridgeConfig
from envs.mavlink_dialect import enum_name, mavlink, message_id, message_name
from envs.mavlink_link import Link, parse_url
from envs.mavlink_messages import (
    CAMERA_FLAGS,
    TRACKING_FLAGS,
    boot_time_ms,
    camera_information,
    geo_height,
    geo_status,
    heartbeat,
    image_status,
    velocity_setpoint,
)
from envs.mavlink_safe_stop import MODE_RETRY_S, SafeStop
from envs.mavlink_signing import enable_signing

if TYPE_CHECKING:
    from envs.loop import LoopStep, PursuitLoop

log = logging.getLogger(__name__)

__all__ = ["CAMERA_COMPONENTS", "CAMERA_FLAGS", "COPTER_MODES", "HEARTBEAT_PERIOD_S",
           "INVALID_SIGNATURE", "LEGACY_REQUESTS", "MODE_RETRY_S", "TRACKING_FLAGS",
           "BridgeConfig", "MavlinkBridge"]

#: Simulated seconds between heartbeats.
HEARTBEAT_PERIOD_S = 1.0
#: Legacy request commands and the message each one asks for.
LEGACY_REQUESTS = {
    mavlink.MAV_CMD_REQUEST_CAMERA_INFORMATION: mavlink.MAVLINK_MSG_ID_CAMERA_INFORMATION,
    mavlink.MAV_CMD_REQUEST_CAMERA_SETTINGS: mavlink.MAVLINK_MSG_ID_CAMERA_SETTINGS,
    mavlink.MAV_CMD_REQUEST_STORAGE_INFORMATION: mavlink.MAVLINK_MSG_ID_STORAGE_INFORMATION,
    mavlink.MAV_CMD_REQUEST_CAMERA_CAPTURE_STATUS: mavlink.MAVLINK_MSG_ID_CAMERA_CAPTURE_STATUS,
}
#: Reason pymavlink gives a frame whose signature is missing or wrong.
INVALID_SIGNATURE = "Invalid signature"


def _counted(counter: Counter[str], span_sim_s: float, span_wall_s: float) -> dict[str, Any]:
    def rate(count: int, span: float) -> float | None:
        return round(count / span, 3) if span > 0 else None

    return {name: {"count": n, "per_sim_s": rate(n, span_sim_s),
                   "per_wall_s": rate(n, span_wall_s)} for name, n in sorted(counter.items())}


class MavlinkBridge(SafeStop):
    """The MAVLink bridge of a run (module docstring); a :class:`scenarios.runner.RunObserver`.

    Parameters
    ----------
    config : BridgeConfig
        With a ``url``.

    Raises
    ------
    ValueError
        When ``config.url`` is None.
    OSError
        When the socket cannot be opened (e.g. a ``udpin`` port already taken).
    """

    name = "mavlink"

    def __init__(self, config: BridgeConfig) -> None:
        if not isinstance(config, BridgeConfig):
            raise InvalidType(f"config must be a BridgeConfig, got {type(config).__name__}")
        if config.url is None:
            raise InvalidValue("MavlinkBridge needs BridgeConfig.url (e.g. udpout:127.0.0.1:14550)")
        self.config = config
        self.link = Link(parse_url(config.url), config.allow_remote)
        self.mav = mavlink.MAVLink(self.link, srcSystem=config.system_id,
                                   srcComponent=config.component_id)
        self.mav.robust_parsing = True
        key = config.signing_key()
        if key is not None:
            enable_signing(self.mav, key)
        self.origin = config.origin()
        self.sent: Counter[str] = Counter()
        self.received: Counter[str] = Counter()
        self.rejected: Counter[str] = Counter()
        self.rejected_unsigned = 0
        self.rejected_bad_signature = 0
        self.malformed = 0
        self.ignored = 0
        self.late_frames = 0
        self.commands: defaultdict[str, Counter[str]] = defaultdict(Counter)
        self.peers: dict[tuple[int, int], str] = {}
        self.tracking_mode = mavlink.CAMERA_TRACKING_MODE_RECTANGLE
        self._logged: set[str] = set()
        self._loop: PursuitLoop | None = None
        self._last: LoopStep | None = None
        self._first: tuple[float, float] | None = None  # (sim time, wall time) of frame 1
        self._anchor = (0.0, 0.0)  # realtime pacing: (sim time, wall time) it counts from
        self._last_wall = 0.0
        self._frames = 0
        self._period_s = 0.0
        self._next_heartbeat_s = 0.0
        self._init_safe_stop()

    # ------------------------------------------------------------------ observer protocol

    def on_frame(self, loop: PursuitLoop, step: LoopStep, record: object = None) -> None:
        """Send this frame's messages and serve incoming ones (pacing first if realtime).

        ``record`` is the runner's row of the frame (observer protocol); the bridge
        reads everything from ``step``.
        """
        self._loop = loop
        self._last = step
        self._frames += 1
        self._period_s = loop.config.frame_period_s
        if self._first is None:
            self._first = self._anchor = (step.time_s, time.monotonic())
            if loop.config.frame_period_s > 0.1:
                log.warning("MAVLink setpoints go out once per camera frame, %.1f Hz here: "
                            "below the 10 Hz autopilots expect", 1.0 / loop.config.frame_period_s)
        if self.config.realtime:
            self._pace(step.time_s, loop.config.frame_period_s)
        with self._io:
            if step.time_s >= self._next_heartbeat_s:
                self._send(heartbeat(self.mav, self.config.is_camera))
                self._next_heartbeat_s = step.time_s + HEARTBEAT_PERIOD_S - 1e-9
            sp = step.setpoint
            self._send(velocity_setpoint(self.mav, self.config, boot_time_ms(step), sp.vx_forward,
                                         sp.vy_right, sp.vz_down, sp.yaw_rate))
            self._setpoint_wall = time.monotonic()
            if self._stalled:
                self._stalled = False
                log.warning("MAVLink: frames resumed after a stall, setpoints go out again")
        self._send(image_status(self.mav, step, self.tracking_mode))
        geo = geo_status(self.mav, loop, step, geo_height(self.config, loop), self.origin)
        if geo is not None:
            self._send(geo)
        self.serve()
        self._last_wall = time.monotonic()
        if self.config.stall_timeout_s is not None and self._watchdog is None:
            self._watchdog = threading.Thread(target=self._watch, name="mavlink-watchdog",
                                              daemon=True)
            self._watchdog.start()

    def finish(self, run_dir: Path | None = None) -> dict[str, Any]:
        """Stop the vehicle and serve what is still queued.

        The stop is :mod:`envs.mavlink_safe_stop`'s; returns :meth:`summary` (metrics.json
        ``mavlink``).
        """
        self.safe_stop("finish")
        self.serve()
        return self.summary()

    def close(self, reason: str = "close") -> None:
        """Stop the vehicle unless that was done, and release the link (idempotent).

        The stop gives ``reason``; the socket is closed and the ``SIGTERM`` handler restored.
        """
        if self._closed.is_set():
            return
        try:
            self.safe_stop(reason)
        finally:
            self._closed.set()
            atexit.unregister(self._at_exit)
            if self._previous_sigterm is not None and \
                    threading.current_thread() is threading.main_thread() and \
                    signal.getsignal(signal.SIGTERM) == self._on_sigterm:
                signal.signal(signal.SIGTERM, self._previous_sigterm)
            self._previous_sigterm = None
            if self._watchdog is not None and self._watchdog is not threading.current_thread():
                self._watchdog.join(1.0)
            with self._io:
                self.link.close()

    def __enter__(self) -> MavlinkBridge:
        return self

    def __exit__(self, kind: type[BaseException] | None, *exc: object) -> None:
        if kind is None:
            self.close()
        elif self._signalled is not None:
            self.close(self._signalled)
        elif issubclass(kind, KeyboardInterrupt):
            self.close("SIGINT")
        else:
            self.close("exception")

    # ------------------------------------------------------------------ timing

    def _pace(self, time_s: float, period_s: float) -> None:
        """Wait until ``time_s`` is due in wall time.

        A late frame restarts the clock there (no burst of frames to catch up).
        """
        due = self._anchor[1] + (time_s - self._anchor[0])
        now = time.monotonic()
        if now > due + period_s:
            self.late_frames += 1
            self._log_once("late", "MAVLink realtime: the simulation runs slower than real "
                           "time (frame at %.2f s is %.0f ms late)", time_s, 1e3 * (now - due))
            self._anchor = (time_s, now)
        while (remaining := due - time.monotonic()) > 0:
            self.serve(timeout_s=remaining)

    # ------------------------------------------------------------------ sending

    def _send(self, message: Any) -> None:
        with self._io:
            self.sent[message.get_type()] += 1
            self.mav.send(message)

    def _reply_message(self, msg_id: int) -> Any | None:
        """The message a request asks for, or None when we do not provide it."""
        t = boot_time_ms(self._last)
        if msg_id == mavlink.MAVLINK_MSG_ID_CAMERA_INFORMATION:
            assert self._loop is not None
            return camera_information(self.mav, self._loop, t)
        if msg_id == mavlink.MAVLINK_MSG_ID_CAMERA_SETTINGS:
            return self.mav.camera_settings_encode(t, mavlink.CAMERA_MODE_VIDEO, math.nan,
                                                   math.nan)
        if msg_id == mavlink.MAVLINK_MSG_ID_STORAGE_INFORMATION:
            return self.mav.storage_information_encode(
                t, 0, 0, mavlink.STORAGE_STATUS_NOT_SUPPORTED, 0.0, 0.0, 0.0, 0.0, 0.0)
        if msg_id == mavlink.MAVLINK_MSG_ID_CAMERA_CAPTURE_STATUS:
            return self.mav.camera_capture_status_encode(t, 0, 0, 0.0, 0, 0.0)
        if msg_id == mavlink.MAVLINK_MSG_ID_CAMERA_TRACKING_IMAGE_STATUS and \
                self._last is not None:
            return image_status(self.mav, self._last, self.tracking_mode)
        return None

    # ------------------------------------------------------------------ receiving

    def serve(self, timeout_s: float = 0.0) -> None:
        """Read and handle what arrived, waiting at most ``timeout_s`` for the first data."""
        with self._io:
            for chunk in self.link.read(timeout_s):
                for message in self.mav.parse_buffer(chunk) or ():
                    self._handle(message)
                if self.link.datagrams and self.mav.buf_len() > 0:
                    self._drop_partial_frame()

    def _drop_partial_frame(self) -> None:
        """Forget a frame cut short at the end of a datagram (UDP never continues one)."""
        self.malformed += 1
        self._log_once("malformed", "MAVLink: dropped malformed bytes (%s)",
                       "frame truncated at the end of a datagram")
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = mavlink.HEADER_LEN_V1 + 2

    def _log_once(self, key: str, text: str, *args: object) -> None:
        if key not in self._logged:
            self._logged.add(key)
            log.warning(text + " (further ones counted, not logged)", *args)

    def _handle(self, message: Any) -> None:
        kind = message.get_type()
        if kind == "BAD_DATA":
            self._bad_data(message)
            return
        self.received[kind] += 1
        if kind.startswith("UNKNOWN_"):
            self._log_once(kind, "MAVLink: ignored unknown message id %s", kind[8:])
            return
        source = (message.get_srcSystem(), message.get_srcComponent())
        if kind == "HEARTBEAT":
            self.peers[source] = enum_name("MAV_TYPE", message.type)
        elif kind == "COMMAND_ACK" and message.command == mavlink.MAV_CMD_DO_SET_MODE and \
                self.mode_requested is not None and source[0] == self.config.target_system:
            self.mode_ack = enum_name("MAV_RESULT", message.result)
        elif kind == "PING" and message.target_system == 0:  # a request: answer it
            self._send(self.mav.ping_encode(message.time_usec, message.seq, *source))
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            if message.target_system not in (0, self.config.system_id) or \
                    message.target_component not in (0, self.config.component_id):
                self.ignored += 1
                return
            params = (message.param1, message.param2, message.param3, message.param4)
            self._command(message.command, params, source)
        elif self.received[kind] == 1:
            log.info("MAVLink: received %s from %s/%s (counted, not acted upon)", kind, *source)

    def _bad_data(self, message: Any) -> None:
        if message.reason == INVALID_SIGNATURE:
            name = message_name(message_id(message.data))
            self.rejected[name] += 1
            signed = len(message.data) > 2 and message.data[2] & mavlink.MAVLINK_IFLAG_SIGNED
            if signed:
                self.rejected_bad_signature += 1
            else:
                self.rejected_unsigned += 1
            self._log_once("signature", "MAVLink signing: rejected %s %s",
                           "wrongly signed" if signed else "unsigned", name)
        else:
            self.malformed += 1
            self._log_once("malformed", "MAVLink: dropped malformed bytes (%s)", message.reason)

    # ------------------------------------------------------------------ commands

    def _ack(self, command: int, result: int, source: tuple[int, int], param: int = 0,
             reason: str | None = None) -> None:
        self.commands[enum_name("MAV_CMD", command)][enum_name("MAV_RESULT", result)] += 1
        self._send(self.mav.command_ack_encode(command, result, 0, param, *source))
        if reason is not None:
            log.info("MAVLink %s: %s (%s)", enum_name("MAV_CMD", command),
                     enum_name("MAV_RESULT", result), reason)
            self._send(self.mav.statustext_encode(mavlink.MAV_SEVERITY_WARNING,
                                                  reason.encode()[:50]))

    def _command(self, command: int, params: tuple[float, ...],
                 source: tuple[int, int]) -> None:
        accepted = mavlink.MAV_RESULT_ACCEPTED
        if command == mavlink.MAV_CMD_REQUEST_MESSAGE or command in LEGACY_REQUESTS:
            if command == mavlink.MAV_CMD_REQUEST_MESSAGE:
                msg_id = int(params[0]) if math.isfinite(params[0]) else -1
                wanted = True
            else:
                msg_id = LEGACY_REQUESTS[command]
                flag = params[1] if command == mavlink.MAV_CMD_REQUEST_STORAGE_INFORMATION \
                    else params[0]
                wanted = flag != 0
            reply = self._reply_message(msg_id)
            if reply is None:
                self._ack(command, mavlink.MAV_RESULT_UNSUPPORTED, source, 1,
                          f"message {message_name(msg_id)} is not provided")
                return
            self._ack(command, accepted, source)
            if wanted:
                self._send(reply)
        elif command in (mavlink.MAV_CMD_CAMERA_TRACK_RECTANGLE,
                         mavlink.MAV_CMD_CAMERA_TRACK_POINT):
            self._track(command, params, source)
        elif command == mavlink.MAV_CMD_CAMERA_STOP_TRACKING:
            if self._loop is None or self._loop.tracker_name is None:
                self._ack(command, mavlink.MAV_RESULT_FAILED, source, 0, "no tracker in this run")
                return
            self._loop.stop_tracking()
            self.tracking_mode = mavlink.CAMERA_TRACKING_MODE_NONE
            self._ack(command, accepted, source)
        else:
            self._ack(command, mavlink.MAV_RESULT_UNSUPPORTED, source)

    def _track(self, command: int, params: tuple[float, ...], source: tuple[int, int]) -> None:
        loop = self._loop
        if loop is None or loop.tracker_name is None:
            self._ack(command, mavlink.MAV_RESULT_FAILED, source, 0, "no tracker in this run")
            return
        rectangle = command == mavlink.MAV_CMD_CAMERA_TRACK_RECTANGLE
        try:
            box = (rectangle_region if rectangle else point_region)(params, loop.width,
                                                                    loop.height)
            loop.retarget(box)
        except RegionError as error:
            self._ack(command, mavlink.MAV_RESULT_DENIED, source, error.param, str(error))
            return
        except ValueError as error:  # the tracker refused the region
            self._ack(command, mavlink.MAV_RESULT_FAILED, source, 0, str(error))
            return
        self.tracking_mode = mavlink.CAMERA_TRACKING_MODE_RECTANGLE if rectangle else \
            mavlink.CAMERA_TRACKING_MODE_POINT
        log.info("MAVLink: tracker restarted on %s px", np.round(box, 1).tolist())
        self._ack(command, mavlink.MAV_RESULT_ACCEPTED, source)

    # ------------------------------------------------------------------ summary

    def summary(self) -> dict[str, Any]:
        """Message counts and rates, rejections and errors (the ``mavlink`` metrics block).

        Rates divide the counts by the time the frames covered: ``frames x frame period``
        simulated seconds (``per_sim_s``) and the wall time from the first to the last
        frame scaled by ``frames / (frames - 1)`` (``per_wall_s``). ``sent`` counts the
        messages handed to the link; those it could not deliver are in ``dropped``.
        ``safe_stop`` is the end of the stream (:mod:`envs.mavlink_safe_stop`): ``reason``
        (``finish``, ``close``, ``exception``, ``SIGINT``, ``SIGTERM``, ``exit``; None
        while running), ``stops_sent`` (zero-velocity setpoints, stalls included),
        ``mode_requested`` (:attr:`BridgeConfig.stop_mode` once asked for),
        ``mode_ack`` (the ACK's ``MAV_RESULT`` name, or ``NO_ACK``) and ``stalls``
        (watchdog stops).
        """
        span_sim = self._frames * self._period_s
        span_wall = 0.0
        if self._first is not None and self._frames > 1:
            span_wall = (self._last_wall - self._first[1]) * self._frames / (self._frames - 1)
        signing = self.mav.signing
        return {
            "config": self.config.to_dict(),
            "heartbeat_type": "MAV_TYPE_CAMERA" if self.config.is_camera
            else "MAV_TYPE_ONBOARD_CONTROLLER",
            "frames": self._frames, "span_sim_s": round(span_sim, 6),
            "span_wall_s": round(span_wall, 3),
            "sent": _counted(self.sent, span_sim, span_wall),
            "received": _counted(self.received, span_sim, span_wall),
            "rejected": dict(sorted(self.rejected.items())),
            "rejected_unsigned": self.rejected_unsigned,
            "rejected_bad_signature": self.rejected_bad_signature,
            "signing": {"enabled": signing.secret_key is not None,
                        "good_signatures": signing.goodsig_count},
            "malformed": self.malformed,
            "ignored_commands": self.ignored,
            "commands": {name: dict(results) for name, results in sorted(self.commands.items())},
            "send_errors": dict(sorted(self.link.errors.items())),
            "dropped": dict(sorted(self.link.dropped.items())),
            "late_frames": self.late_frames,
            "peers": [{"system": s, "component": c, "type": t}
                      for (s, c), t in sorted(self.peers.items())],
            "safe_stop": self._safe_stop_summary(),
        }
