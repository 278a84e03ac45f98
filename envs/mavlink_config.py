"""Settings of the MAVLink bridge: :class:`BridgeConfig`, its validation and defaults.

A scenario's ``mavlink`` mapping (docs/mavlink.md) becomes a :class:`BridgeConfig`
(:meth:`BridgeConfig.from_mapping`); :class:`envs.mavlink.MavlinkBridge` runs with it.
Also here: the component ids that announce a camera (:data:`CAMERA_COMPONENTS`) and the
ArduCopter modes a safe stop may ask for (:data:`COPTER_MODES`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from adtrack.errors import InvalidValue
from envs._fields import from_mapping
from envs.mavlink_camera import GeoOrigin
from envs.mavlink_dialect import mavlink
from envs.mavlink_link import check_binding, parse_url
from envs.mavlink_signing import key_from_file, key_from_passphrase
from sim import validation as check

#: Component ids that announce themselves as ``MAV_TYPE_CAMERA`` (MAV_COMP_ID_CAMERA..6).
CAMERA_COMPONENTS = range(mavlink.MAV_COMP_ID_CAMERA, mavlink.MAV_COMP_ID_CAMERA6 + 1)

#: ArduCopter flight modes :attr:`BridgeConfig.stop_mode` may ask for, and their custom
#: mode numbers (ArduCopter ``mode.h``, ``enum class Mode::Number``; pymavlink's
#: ``mavutil.mode_mapping_acm``).
COPTER_MODES = {"LOITER": 5, "RTL": 6, "LAND": 9, "POSHOLD": 16, "BRAKE": 17, "SMART_RTL": 21}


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
        Pace the run to wall time (:mod:`envs.mavlink`, Time and rates).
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
        Zero-velocity setpoints of a stop, >= 1 (:mod:`envs.mavlink_safe_stop`).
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
                raise InvalidValue(f"{owner}.url: {error}") from None
        for name in ("system_id", "component_id", "target_system", "target_component"):
            value = check.integer(owner, name, getattr(self, name), low=1)
            if value > 255:
                raise InvalidValue(f"{owner}.{name} must be in 1..255, got {value}")
        for name in ("realtime", "allow_remote", "geo_status"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidValue(f"{owner}.{name} must be true or false, "
                                 f"got {getattr(self, name)!r}")
        if self.url is not None:
            check_binding(endpoint, self.allow_remote)
        for name in ("signing_key_file", "signing_passphrase"):
            if getattr(self, name) is not None and not isinstance(getattr(self, name), str):
                raise InvalidValue(f"{owner}.{name} must be a string, got {getattr(self, name)!r}")
        if self.signing_key_file is not None and self.signing_passphrase is not None:
            raise InvalidValue(f"{owner}: give signing_key_file or signing_passphrase, not both")
        self.signing_key()  # reads and checks the key file / passphrase
        if self.geo_height_m is not None:
            check.number(owner, "geo_height_m", self.geo_height_m)
        self.origin()
        if check.integer(owner, "stop_count", self.stop_count, low=1) > 50:
            raise InvalidValue(f"{owner}.stop_count must be in 1..50, got {self.stop_count}")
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
