"""Settings of the MAVLink bridge: :class:`BridgeConfig`, its validation and defaults.

A scenario's ``mavlink`` mapping (docs/mavlink.md) becomes a :class:`BridgeConfig`
(:meth:`BridgeConfig.from_mapping`); :class:`envs.mavlink.MavlinkBridge` runs with it.
Also here: the component ids that announce a camera (:data:`CAMERA_COMPONENTS`) and the
ArduCopter modes a safe stop may ask for (:data:`COPTER_MODES`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from adtrack.fields import InvalidField, check_fields, from_mapping, invalid, like, spec
from envs.mavlink_camera import GeoOrigin
from envs.mavlink_dialect import mavlink
from envs.mavlink_link import check_binding, parse_url
from envs.mavlink_signing import key_from_file, key_from_passphrase

#: Component ids that announce themselves as ``MAV_TYPE_CAMERA`` (MAV_COMP_ID_CAMERA..6).
CAMERA_COMPONENTS = range(mavlink.MAV_COMP_ID_CAMERA, mavlink.MAV_COMP_ID_CAMERA6 + 1)

#: ArduCopter flight modes :attr:`BridgeConfig.stop_mode` may ask for, and their custom
#: mode numbers (ArduCopter ``mode.h``, ``enum class Mode::Number``; pymavlink's
#: ``mavutil.mode_mapping_acm``).
COPTER_MODES = {"LOITER": 5, "RTL": 6, "LAND": 9, "POSHOLD": 16, "BRAKE": 17, "SMART_RTL": 21}


@dataclass(frozen=True)
class BridgeConfig:
    """Settings of the MAVLink bridge (a scenario's ``mavlink`` mapping; docs/mavlink.md).

    Each field's meaning, unit and range are in its spec (``field_rows(BridgeConfig)``).
    Signing (:mod:`envs.mavlink_signing`) is on with either ``signing_key_file`` or
    ``signing_passphrase``, never both. ``geo_height_m`` None: half the box height of the
    scenario's target class for ground targets, and no geo status for flying targets
    (their height is unknown). ``stall_timeout_s`` stays below the autopilot's own
    setpoint timeout (about 3 s for ArduCopter).
    """

    url: str | None = spec(None, "Connection string: udpout:HOST:PORT, udpin:HOST:PORT (udp:), "
                                 "tcp:HOST:PORT or tcpin:HOST:PORT (envs.mavlink_link); null: "
                                 "no bridge.")
    system_id: int = spec(1, "Our system id (1: the vehicle's own system).", low=1, high=255)
    component_id: int = spec(mavlink.MAV_COMP_ID_ONBOARD_COMPUTER, "Our component id (191: "
                             "MAV_COMP_ID_ONBOARD_COMPUTER; 100-105 announce a camera).",
                             low=1, high=255)
    target_system: int = spec(1, "System id of the autopilot the setpoints address.", low=1,
                              high=255)
    target_component: int = spec(1, "Component id of the autopilot the setpoints address.",
                                 low=1, high=255)
    realtime: bool = spec(False, "Pace the run to wall time (envs.mavlink, Time and rates).")
    allow_remote: bool = spec(False, "Allow udpin / tcpin on a non-loopback address.")
    signing_key_file: str | None = spec(None, "File with the 32-byte signing key (raw or 64 "
                                              "hex digits).")
    signing_passphrase: str | None = spec(None, "Passphrase whose sha256 is the signing key "
                                                "(MAVProxy's signing setup).")
    geo_status: bool = spec(True, "Send CAMERA_TRACKING_GEO_STATUS when the target position "
                                  "can be estimated.")
    geo_height_m: float | None = spec(None, "Height above the ground of the tracked point.",
                                      unit="m")
    home_lat_deg: float = like(GeoOrigin, "lat_deg", doc="Latitude of the world origin "
                                                         "(WGS84; default ArduPilot SITL's "
                                                         "home).")
    home_lon_deg: float = like(GeoOrigin, "lon_deg", doc="Longitude of the world origin "
                                                         "(WGS84).")
    home_alt_m: float = like(GeoOrigin, "alt_m")
    stop_count: int = spec(5, "Zero-velocity setpoints of a stop (envs.mavlink_safe_stop).",
                           low=1, high=50)
    stop_interval_s: float = spec(0.05, "Wall time between them.", unit="s", low=0.0,
                                  high=1.0)
    stop_mode: str | None = spec(None, "ArduCopter mode asked for after the final stop (e.g. "
                                       "BRAKE or LOITER); null: stay in the current mode "
                                       "(GUIDED hovers).", choices=tuple(COPTER_MODES))
    stop_mode_timeout_s: float = spec(1.0, "Wall time to wait for the mode command's "
                                           "COMMAND_ACK.", unit="s", low=0.0, low_open=True)
    stall_timeout_s: float | None = spec(1.0, "Wall time without a frame after which the "
                                              "watchdog stops the vehicle; null: no "
                                              "watchdog.", unit="s", low=0.0, low_open=True)

    def __post_init__(self) -> None:
        check_fields(self)
        if self.url is not None:
            try:
                endpoint = parse_url(self.url)
            except ValueError as error:  # its message quotes the url
                raise InvalidField("BridgeConfig.url", str(error),
                                   "a connection string (envs.mavlink_link)") from None
            check_binding(endpoint, self.allow_remote)
        if self.signing_key_file is not None and self.signing_passphrase is not None:
            invalid(self, "signing_passphrase", "null when signing_key_file is given (not both)")
        self.signing_key()  # reads and checks the key file / passphrase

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
