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
The last setpoint must not stay in force: whenever the stream of setpoints ends the
bridge sends a *stop*, :attr:`BridgeConfig.stop_count` zero-velocity, zero-yaw-rate
``SET_POSITION_TARGET_LOCAL_NED`` spaced :attr:`BridgeConfig.stop_interval_s` wall
seconds (default 5 over 0.2 s, so that one lost datagram does not matter), then, if
:attr:`BridgeConfig.stop_mode` names one, asks for that ArduCopter flight mode
(``MAV_CMD_DO_SET_MODE``, custom mode of :data:`COPTER_MODES`) and waits up to
:attr:`BridgeConfig.stop_mode_timeout_s` for its ``COMMAND_ACK``. The stream ends

* at :meth:`MavlinkBridge.finish` (reason ``finish``), the normal end of a run;
* at :meth:`MavlinkBridge.close` / leaving the ``with`` block without ``finish``:
  on an exception (``exception``), Ctrl-C (``SIGINT``, a ``KeyboardInterrupt``),
  ``SIGTERM`` (the bridge turns it into ``SystemExit(143)`` while it is open, when
  created in the main thread, so that the run unwinds through it) or no exception
  (``close``); at interpreter exit for a bridge never closed (``exit``);
* when the loop stalls: no frame for :attr:`BridgeConfig.stall_timeout_s` wall
  seconds (a watchdog thread; reason ``stall``; the mode is not changed, the
  vehicle hovers in GUIDED and the setpoints resume with the next frame).

Nothing is sent when no setpoint ever went out. Each stop is logged and counted in
the ``safe_stop`` block of :meth:`MavlinkBridge.summary` (stop messages are not in
``sent``, which keeps counting the per-frame stream). If the process dies without
any of this (``SIGKILL``, power), the autopilot's own timeout applies (docs/mavlink.md).

MAVLink 2 only: the bridge encodes with pymavlink's MAVLink 2 dialect module
(``pymavlink.dialects.v20.ardupilotmega``), so it cannot send MAVLink 1 frames; importing
this module also sets ``MAVLINK20=1`` before pymavlink is imported, so that every other
pymavlink user of the process (``mavutil`` connections) speaks MAVLink 2, and switches
``pymavlink.mavutil`` to MAVLink 2 if it was imported earlier as MAVLink 1 (its
connections opened before then start in MAVLink 1 and switch on the first MAVLink 2
frame they receive).
"""

from __future__ import annotations

import atexit
import logging
import math
import os
import signal
import sys
import threading
import time
from collections import Counter, defaultdict
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

os.environ["MAVLINK20"] = "1"
_mavutil = sys.modules.get("pymavlink.mavutil")
if _mavutil is not None and _mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":
    # Imported earlier without MAVLINK20: its later connections speak MAVLink 2 too.
    _mavutil.set_dialect(_mavutil.current_dialect)

import numpy as np  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from envs._fields import from_mapping  # noqa: E402
from envs.loss import TrackStatus  # noqa: E402
from envs.mavlink_camera import (  # noqa: E402
    GeoOrigin,
    RegionError,
    describe_camera,
    ground_point,
    horizontal_accuracy,
    normalised_box,
    point_region,
    rectangle_region,
)
from envs.mavlink_link import Link, check_binding, parse_url  # noqa: E402
from envs.mavlink_signing import enable_signing, key_from_file, key_from_passphrase  # noqa: E402
from sim import validation as check  # noqa: E402
from sim.control import MAVLINK_TYPE_MASK  # noqa: E402
from sim.targets import GROUND_KINDS  # noqa: E402

if TYPE_CHECKING:
    from envs.loop import LoopStep, PursuitLoop

log = logging.getLogger(__name__)

#: Simulated seconds between heartbeats.
HEARTBEAT_PERIOD_S = 1.0
#: Component ids that announce themselves as ``MAV_TYPE_CAMERA`` (MAV_COMP_ID_CAMERA..6).
CAMERA_COMPONENTS = range(mavlink.MAV_COMP_ID_CAMERA, mavlink.MAV_COMP_ID_CAMERA6 + 1)
#: ``CAMERA_TRACKING_STATUS_FLAGS`` per loss status; a stopped tracker is ``IDLE``.
TRACKING_FLAGS = {
    TrackStatus.TRACKING: mavlink.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE,
    TrackStatus.UNCERTAIN: mavlink.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE,
    # LOST: the tracker still runs and may re-acquire, the box is not trusted (NaN).
    TrackStatus.LOST: mavlink.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
    | mavlink.CAMERA_TRACKING_STATUS_FLAGS_COASTING,
}
#: CAMERA_INFORMATION capability flags.
CAMERA_FLAGS = (mavlink.CAMERA_CAP_FLAGS_HAS_TRACKING_POINT
                | mavlink.CAMERA_CAP_FLAGS_HAS_TRACKING_RECTANGLE
                | mavlink.CAMERA_CAP_FLAGS_HAS_TRACKING_GEO_STATUS)
#: Legacy request commands and the message each one asks for.
LEGACY_REQUESTS = {
    mavlink.MAV_CMD_REQUEST_CAMERA_INFORMATION: mavlink.MAVLINK_MSG_ID_CAMERA_INFORMATION,
    mavlink.MAV_CMD_REQUEST_CAMERA_SETTINGS: mavlink.MAVLINK_MSG_ID_CAMERA_SETTINGS,
    mavlink.MAV_CMD_REQUEST_STORAGE_INFORMATION: mavlink.MAVLINK_MSG_ID_STORAGE_INFORMATION,
    mavlink.MAV_CMD_REQUEST_CAMERA_CAPTURE_STATUS: mavlink.MAVLINK_MSG_ID_CAMERA_CAPTURE_STATUS,
}
#: Reason pymavlink gives a frame whose signature is missing or wrong.
INVALID_SIGNATURE = "Invalid signature"
#: ArduCopter flight modes :attr:`BridgeConfig.stop_mode` may ask for, and their custom
#: mode numbers (ArduCopter ``mode.h``, ``enum class Mode::Number``; pymavlink's
#: ``mavutil.mode_mapping_acm``).
COPTER_MODES = {"LOITER": 5, "RTL": 6, "LAND": 9, "POSHOLD": 16, "BRAKE": 17, "SMART_RTL": 21}
#: Wall seconds between re-sends of the stop mode command while no ACK has come.
MODE_RETRY_S = 0.25


@dataclass(frozen=True)
class BridgeConfig:
    """Settings of the MAVLink bridge (a scenario's ``mavlink`` mapping; docs/mavlink.md).

    Attributes
    ----------
    url : str or None
        Connection string, ``udpout:HOST:PORT``, ``udpin:HOST:PORT`` (``udp:``),
        ``tcp:HOST:PORT`` or ``tcpin:HOST:PORT`` (:mod:`envs.mavlink_link`); None: no bridge.
    system_id : int
        Our system id, 1..255 (default 1: the vehicle's own system).
    component_id : int
        Our component id, 1..255 (default 191, ``MAV_COMP_ID_ONBOARD_COMPUTER``;
        100-105 announce a camera).
    target_system, target_component : int
        The autopilot the setpoints address, 1..255 (default 1, 1).
    realtime : bool
        Pace the run to wall time (module docstring).
    allow_remote : bool
        Allow ``udpin`` / ``tcpin`` on a non-loopback address.
    signing_key_file : str or None
        File with the 32-byte signing key (raw or 64 hex digits).
    signing_passphrase : str or None
        Passphrase whose sha256 is the key (MAVProxy's ``signing setup``). At most one
        of the two; either turns signing on (:mod:`envs.mavlink_signing`).
    geo_status : bool
        Send CAMERA_TRACKING_GEO_STATUS when the target position can be estimated.
    geo_height_m : float or None
        Height above the ground of the tracked point, metres; None: half the box
        height of the scenario's target class for ground targets, and no geo status
        for flying targets (their height is unknown).
    home_lat_deg, home_lon_deg, home_alt_m : float
        Geographic position of the world origin (:class:`envs.mavlink_camera.GeoOrigin`;
        default ArduPilot SITL's home).
    stop_count : int
        Zero-velocity setpoints of a stop, >= 1 (module docstring, Safe end).
    stop_interval_s : float
        Wall seconds between them, >= 0.
    stop_mode : str or None
        ArduCopter mode asked for after the final stop (a key of :data:`COPTER_MODES`,
        e.g. ``BRAKE`` or ``LOITER``); None: stay in the current mode (GUIDED hovers).
    stop_mode_timeout_s : float
        Wall seconds to wait for the mode command's ``COMMAND_ACK``, > 0.
    stall_timeout_s : float or None
        Wall seconds without a frame after which the watchdog stops the vehicle, > 0
        (below the autopilot's own setpoint timeout, about 3 s for ArduCopter);
        None: no watchdog.
    """

    url: str | None = None
    system_id: int = 1
    component_id: int = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
    target_system: int = 1
    target_component: int = 1
    realtime: bool = False
    allow_remote: bool = False
    signing_key_file: str | None = None
    signing_passphrase: str | None = None
    geo_status: bool = True
    geo_height_m: float | None = None
    home_lat_deg: float = GeoOrigin.lat_deg
    home_lon_deg: float = GeoOrigin.lon_deg
    home_alt_m: float = GeoOrigin.alt_m
    stop_count: int = 5
    stop_interval_s: float = 0.05
    stop_mode: str | None = None
    stop_mode_timeout_s: float = 1.0
    stall_timeout_s: float | None = 1.0

    def __post_init__(self) -> None:
        owner = "BridgeConfig"
        if self.url is not None:
            try:
                endpoint = parse_url(self.url)
            except ValueError as error:
                raise ValueError(f"{owner}.url: {error}") from None
        for name in ("system_id", "component_id", "target_system", "target_component"):
            value = check.integer(owner, name, getattr(self, name), low=1)
            if value > 255:
                raise ValueError(f"{owner}.{name} must be in 1..255, got {value}")
        for name in ("realtime", "allow_remote", "geo_status"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{owner}.{name} must be true or false, "
                                 f"got {getattr(self, name)!r}")
        if self.url is not None:
            check_binding(endpoint, self.allow_remote)
        for name in ("signing_key_file", "signing_passphrase"):
            if getattr(self, name) is not None and not isinstance(getattr(self, name), str):
                raise ValueError(f"{owner}.{name} must be a string, got {getattr(self, name)!r}")
        if self.signing_key_file is not None and self.signing_passphrase is not None:
            raise ValueError(f"{owner}: give signing_key_file or signing_passphrase, not both")
        self.signing_key()  # reads and checks the key file / passphrase
        if self.geo_height_m is not None:
            check.number(owner, "geo_height_m", self.geo_height_m)
        self.origin()
        if check.integer(owner, "stop_count", self.stop_count, low=1) > 50:
            raise ValueError(f"{owner}.stop_count must be in 1..50, got {self.stop_count}")
        object.__setattr__(self, "stop_interval_s", check.number(
            owner, "stop_interval_s", self.stop_interval_s, low=0.0, high=1.0))
        if self.stop_mode is not None:
            check.choice(owner, "stop_mode", self.stop_mode, tuple(COPTER_MODES))
        object.__setattr__(self, "stop_mode_timeout_s", check.positive(
            owner, "stop_mode_timeout_s", self.stop_mode_timeout_s))
        if self.stall_timeout_s is not None:
            object.__setattr__(self, "stall_timeout_s", check.positive(
                owner, "stall_timeout_s", self.stall_timeout_s))

    @classmethod
    def from_mapping(cls, values: dict[str, object]) -> BridgeConfig:
        """Build from a scenario's ``mavlink`` mapping (unknown keys raise, naming them)."""
        return from_mapping(cls, values)

    @property
    def is_camera(self) -> bool:
        """Whether the component id is a camera's (100-105): heartbeat ``MAV_TYPE_CAMERA``."""
        return self.component_id in CAMERA_COMPONENTS

    def signing_key(self) -> bytes | None:
        """The 32-byte signing key, or None when signing is off."""
        if self.signing_key_file is not None:
            return key_from_file(self.signing_key_file)
        if self.signing_passphrase is not None:
            return key_from_passphrase(self.signing_passphrase)
        return None

    def origin(self) -> GeoOrigin:
        """Geographic position of the world origin."""
        return GeoOrigin(self.home_lat_deg, self.home_lon_deg, self.home_alt_m)

    def to_dict(self) -> dict[str, Any]:
        """The settings, JSON-ready, the passphrase masked."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        if out["signing_passphrase"] is not None:
            out["signing_passphrase"] = "***"
        return out


def _counted(counter: Counter[str], span_sim_s: float, span_wall_s: float) -> dict[str, Any]:
    def rate(count: int, span: float) -> float | None:
        return round(count / span, 3) if span > 0 else None

    return {name: {"count": n, "per_sim_s": rate(n, span_sim_s),
                   "per_wall_s": rate(n, span_wall_s)} for name, n in sorted(counter.items())}


def _message_id(frame: bytes | bytearray) -> int | None:
    """Message id in a raw MAVLink 2 (or 1) frame header, None when too short."""
    if len(frame) >= 10 and frame[0] == mavlink.PROTOCOL_MARKER_V2:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    if len(frame) >= 6 and frame[0] == mavlink.PROTOCOL_MARKER_V1:
        return frame[5]
    return None


def _message_name(msg_id: int | None) -> str:
    if msg_id is None:
        return "UNKNOWN"
    message = mavlink.mavlink_map.get(msg_id)
    return message.msgname if message is not None else f"UNKNOWN_{msg_id}"


def _enum_name(enum: str, value: int) -> str:
    entry = mavlink.enums[enum].get(value)
    return entry.name if entry is not None else f"{enum}_{value}"


class MavlinkBridge:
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
            raise TypeError(f"config must be a BridgeConfig, got {type(config).__name__}")
        if config.url is None:
            raise ValueError("MavlinkBridge needs BridgeConfig.url (e.g. udpout:127.0.0.1:14550)")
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
        # Safe end (module docstring): one lock around the link and the encoder, which
        # the watchdog thread shares with the run's thread.
        self._io = threading.RLock()
        self._closed = threading.Event()
        self._watchdog: threading.Thread | None = None
        self._setpoint_wall: float | None = None  # wall time of the last frame's setpoint
        self._stalled = False
        self._final_reason: str | None = None  # why the stream ended, once it has
        self._signalled: str | None = None  # the signal that is unwinding the run
        self.stops_sent = 0
        self.stalls = 0
        self.mode_requested: str | None = None
        self.mode_ack: str | None = None
        self._previous_sigterm: Any = None
        if threading.current_thread() is threading.main_thread():
            previous = signal.getsignal(signal.SIGTERM)
            if previous is not signal.SIG_IGN:
                self._previous_sigterm = previous
                signal.signal(signal.SIGTERM, self._on_sigterm)
        atexit.register(self._at_exit)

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
                self._send(self._heartbeat())
                self._next_heartbeat_s = step.time_s + HEARTBEAT_PERIOD_S - 1e-9
            self._send(self._setpoint(step))
            self._setpoint_wall = time.monotonic()
            if self._stalled:
                self._stalled = False
                log.warning("MAVLink: frames resumed after a stall, setpoints go out again")
        self._send(self._image_status(step))
        geo = self._geo_status(loop, step)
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

        The stop is the module docstring's Safe end; returns :meth:`summary` (metrics.json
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

    # ------------------------------------------------------------------ safe end

    def safe_stop(self, reason: str) -> None:
        """End the setpoint stream: the stop messages, then the configured mode.

        Once; later calls do nothing. Nothing is sent when no setpoint went out.
        """
        if self._final_reason is not None or self._closed.is_set():
            return
        self._final_reason = reason
        if self._setpoint_wall is None:
            log.info("MAVLink safe stop (%s): no setpoint was sent, nothing to stop", reason)
            return
        sent = self._send_stops()
        if self.config.stop_mode is not None:
            self._request_mode(self.config.stop_mode)
        log.warning("MAVLink safe stop (%s): %d zero-velocity setpoints sent%s", reason, sent,
                    "" if self.mode_requested is None else
                    f", mode {self.mode_requested} requested ({self.mode_ack})")

    def _stop_setpoint(self) -> Any:
        return self.mav.set_position_target_local_ned_encode(
            self._time_ms(), self.config.target_system, self.config.target_component,
            mavlink.MAV_FRAME_BODY_NED, MAVLINK_TYPE_MASK, 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def _send_stops(self, interrupted_by_frame: bool = False) -> int:
        """Send the stop messages; the watchdog's give up when a frame came meanwhile."""
        since = self._setpoint_wall
        sent = 0
        for k in range(self.config.stop_count):
            if k:
                time.sleep(self.config.stop_interval_s)
            with self._io:
                if interrupted_by_frame and self._setpoint_wall != since:
                    break
                self.mav.send(self._stop_setpoint())
                self.stops_sent += 1
                sent += 1
        return sent

    def _request_mode(self, name: str) -> None:
        """MAV_CMD_DO_SET_MODE to ArduCopter mode ``name``; wait for its COMMAND_ACK."""
        self.mode_requested = name
        self.mode_ack = None
        deadline = time.monotonic() + self.config.stop_mode_timeout_s
        next_send = 0.0
        while self.mode_ack is None and (now := time.monotonic()) < deadline:
            if now >= next_send:
                with self._io:
                    self.mav.send(self.mav.command_long_encode(
                        self.config.target_system, self.config.target_component,
                        mavlink.MAV_CMD_DO_SET_MODE, 0, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                        COPTER_MODES[name], 0, 0, 0, 0, 0))
                next_send = now + MODE_RETRY_S
            self.serve(timeout_s=max(0.0, min(next_send, deadline) - time.monotonic()))
        if self.mode_ack is None:
            self.mode_ack = "NO_ACK"
            log.warning("MAVLink safe stop: no COMMAND_ACK for mode %s within %.1f s", name,
                        self.config.stop_mode_timeout_s)

    def _watch(self) -> None:
        """Watchdog thread: stop the vehicle when no frame came for ``stall_timeout_s``."""
        timeout = self.config.stall_timeout_s
        assert timeout is not None
        while not self._closed.wait(min(0.05, timeout / 4)):
            if self._final_reason is not None:
                return
            last = self._setpoint_wall
            if last is None or self._stalled or time.monotonic() - last < timeout:
                continue
            with self._io:
                if self._setpoint_wall != last or self._closed.is_set():
                    continue
                self._stalled = True
                self.stalls += 1
            sent = self._send_stops(interrupted_by_frame=True)
            log.warning("MAVLink safe stop (stall): no frame for %.2f s, %d zero-velocity "
                        "setpoints sent", timeout, sent)

    def _on_sigterm(self, signum: int, frame: Any) -> None:
        """SIGTERM while the bridge is open: unwind the run through :meth:`__exit__`."""
        self._signalled = "SIGTERM"
        previous = self._previous_sigterm
        if callable(previous):  # a handler installed before ours runs first
            previous(signum, frame)
        raise SystemExit(128 + signum)

    def _at_exit(self) -> None:
        self.close("exit")

    def _safe_stop_summary(self) -> dict[str, Any]:
        return {"reason": self._final_reason, "stops_sent": self.stops_sent,
                "mode_requested": self.mode_requested, "mode_ack": self.mode_ack,
                "stalls": self.stalls}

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

    def _time_ms(self) -> int:
        return 0 if self._last is None else round(self._last.time_s * 1000.0) & 0xFFFFFFFF

    def _heartbeat(self) -> Any:
        kind = mavlink.MAV_TYPE_CAMERA if self.config.is_camera else \
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER
        return self.mav.heartbeat_encode(kind, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                         mavlink.MAV_STATE_ACTIVE)

    def _setpoint(self, step: LoopStep) -> Any:
        sp = step.setpoint
        return self.mav.set_position_target_local_ned_encode(
            self._time_ms(), self.config.target_system, self.config.target_component,
            mavlink.MAV_FRAME_BODY_NED, MAVLINK_TYPE_MASK, 0.0, 0.0, 0.0,
            sp.vx_forward, sp.vy_right, sp.vz_down, 0.0, 0.0, 0.0, 0.0, sp.yaw_rate)

    def _image_status(self, step: LoopStep) -> Any:
        nan = math.nan
        if step.track is None:  # stopped (or no tracker at all)
            return self.mav.camera_tracking_image_status_encode(
                mavlink.CAMERA_TRACKING_STATUS_FLAGS_IDLE, mavlink.CAMERA_TRACKING_MODE_NONE,
                mavlink.CAMERA_TRACKING_TARGET_DATA_IN_STATUS, nan, nan, nan, nan, nan, nan, nan)
        flags = TRACKING_FLAGS[step.status]
        box = None if step.status == TrackStatus.LOST or step.track is None else step.track.box
        if box is None:
            values = (nan,) * 7
        else:
            width, height = step.image.shape[1], step.image.shape[0]
            left, top, right, bottom = normalised_box(box, width, height)
            radius = 0.5 * max(box[2], box[3]) / width
            values = (0.5 * (left + right), 0.5 * (top + bottom), radius, left, top, right,
                      bottom)
        return self.mav.camera_tracking_image_status_encode(
            flags, self.tracking_mode, mavlink.CAMERA_TRACKING_TARGET_DATA_IN_STATUS, *values)

    def _geo_height(self, loop: PursuitLoop) -> float | None:
        if not self.config.geo_status:
            return None
        if self.config.geo_height_m is not None:
            return self.config.geo_height_m
        target = loop.world.targets[0]
        return float(target.half_extents[2]) if target.kind in GROUND_KINDS else None

    def _geo_status(self, loop: PursuitLoop, step: LoopStep) -> Any | None:
        height = self._geo_height(loop)
        if height is None or step.track is None or step.status == TrackStatus.LOST:
            return None
        pose = loop.session.camera.pose_in(loop.world)
        point = ground_point(np.asarray(step.track.box), pose, loop.intrinsics, height)
        if point is None:
            return None
        lat, lon, alt = self.origin.to_geo(point)
        nan = math.nan
        flags = TRACKING_FLAGS[step.status]
        return self.mav.camera_tracking_geo_status_encode(
            flags, round(lat * 1e7), round(lon * 1e7), alt,
            horizontal_accuracy(point, pose, max(height, 0.5)), max(height, 0.5),
            nan, nan, nan, nan, float(np.linalg.norm(point - pose.position)), nan, nan)

    def _camera_information(self) -> Any:
        assert self._loop is not None
        info = describe_camera(self._loop.intrinsics, f"night camera ({self._loop.tracker_name})")
        return self.mav.camera_information_encode(
            self._time_ms(), list(info.vendor.encode().ljust(32, b"\0")[:32]),
            list(info.model.encode().ljust(32, b"\0")[:32]), 0, info.focal_length_mm,
            info.sensor_width_mm, info.sensor_height_mm, info.width, info.height, 0,
            CAMERA_FLAGS, 0, b"")

    def _reply_message(self, msg_id: int) -> Any | None:
        """The message a request asks for, or None when we do not provide it."""
        t = self._time_ms()
        if msg_id == mavlink.MAVLINK_MSG_ID_CAMERA_INFORMATION:
            return self._camera_information()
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
            return self._image_status(self._last)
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
            self.peers[source] = _enum_name("MAV_TYPE", message.type)
        elif kind == "COMMAND_ACK" and message.command == mavlink.MAV_CMD_DO_SET_MODE and \
                self.mode_requested is not None and source[0] == self.config.target_system:
            self.mode_ack = _enum_name("MAV_RESULT", message.result)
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
            name = _message_name(_message_id(message.data))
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
        self.commands[_enum_name("MAV_CMD", command)][_enum_name("MAV_RESULT", result)] += 1
        self._send(self.mav.command_ack_encode(command, result, 0, param, *source))
        if reason is not None:
            log.info("MAVLink %s: %s (%s)", _enum_name("MAV_CMD", command),
                     _enum_name("MAV_RESULT", result), reason)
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
                          f"message {_message_name(msg_id)} is not provided")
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
        ``safe_stop`` is the end of the stream (module docstring, Safe end): ``reason``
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
