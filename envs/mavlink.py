"""MAVLink output of the pursuit's velocity setpoints, for a real or SITL autopilot.

Every camera frame's :class:`sim.control.VelocitySetpoint` is sent as
``SET_POSITION_TARGET_LOCAL_NED`` with ``coordinate_frame = MAV_FRAME_BODY_NED`` (8) and
``type_mask = 1479`` (:data:`sim.control.MAVLINK_TYPE_MASK`: position, acceleration and yaw
ignored; velocity and yaw rate used). The setpoint's axes are already those of the message:
``vx`` forward, ``vy`` right, ``vz`` down (m/s) in the body-yaw frame, ``yaw_rate`` in rad/s,
positive clockwise seen from above. A ``HEARTBEAT`` (``MAV_TYPE_ONBOARD_CONTROLLER``) goes out
at 1 Hz of simulated time so the autopilot sees a live companion.

The message ids are below 256, so pymavlink's default MAVLink 1 framing works; set
``MAVLINK20=1`` in the environment before the first pymavlink import for MAVLink 2.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink import mavutil

from envs._fields import from_mapping
from sim import validation as check
from sim.control import MAVLINK_TYPE_MASK, VelocitySetpoint

#: Connection-string schemes accepted (pymavlink's network endpoints).
SCHEMES = ("udpout:", "udpin:", "udp:", "tcp:", "tcpin:")

#: Seconds of simulated time between heartbeats.
HEARTBEAT_PERIOD_S = 1.0


@dataclass(frozen=True)
class BridgeConfig:
    """Settings of the MAVLink bridge (a scenario's ``mavlink`` mapping).

    Attributes
    ----------
    url : str or None
        pymavlink connection string (one of :data:`SCHEMES`), e.g.
        ``"udpout:127.0.0.1:14550"``; None: no bridge.
    system_id : int
        Our MAVLink system id, 1..255 (default 1: the vehicle's own system).
    component_id : int
        Our component id, 1..255 (default 191, ``MAV_COMP_ID_ONBOARD_COMPUTER``).
    """

    url: str | None = None
    system_id: int = 1
    component_id: int = 191

    def __post_init__(self) -> None:
        if self.url is not None and (not isinstance(self.url, str)
                                     or not self.url.startswith(SCHEMES)):
            raise ValueError(f"BridgeConfig.url must start with one of {SCHEMES}, "
                             f"got {self.url!r}")
        for name in ("system_id", "component_id"):
            value = check.integer("BridgeConfig", name, getattr(self, name), low=1)
            if value > 255:
                raise ValueError(f"BridgeConfig.{name} must be in 1..255, got {value}")

    @classmethod
    def from_mapping(cls, values: dict[str, object]) -> BridgeConfig:
        """Build from a scenario's ``mavlink`` mapping (unknown keys raise, naming them)."""
        return from_mapping(cls, values)


class MavlinkSetpointSender:
    """Send velocity setpoints and heartbeats to a MAVLink endpoint.

    Parameters
    ----------
    url : str
        pymavlink connection string, e.g. ``"udpout:127.0.0.1:14550"``.
    target_system, target_component : int
        Addressed autopilot (1, 1 for a single vehicle).
    source_system, source_component : int
        Our own ids (defaults: 255, 191 = ``MAV_COMP_ID_ONBOARD_COMPUTER``).

    Raises
    ------
    ValueError
        If ``url`` is not a network connection string of :data:`SCHEMES`.
    """

    def __init__(
        self,
        url: str,
        target_system: int = 1,
        target_component: int = 1,
        source_system: int = 255,
        source_component: int = 191,
    ) -> None:
        if not isinstance(url, str) or not url.startswith(SCHEMES):
            raise ValueError(f"MAVLink url must start with one of {SCHEMES}, got {url!r}")
        self.url = url
        self.target = (int(target_system), int(target_component))
        self._connection = mavutil.mavlink_connection(
            url, source_system=source_system, source_component=source_component
        )
        self._next_heartbeat_s = 0.0
        self.sent = 0

    def send(self, setpoint: VelocitySetpoint, time_s: float) -> None:
        """Send ``setpoint`` stamped with ``time_s`` (seconds since the run started)."""
        if time_s >= self._next_heartbeat_s:
            self._connection.mav.heartbeat_send(
                mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavutil.mavlink.MAV_STATE_ACTIVE,
            )
            self._next_heartbeat_s = time_s + HEARTBEAT_PERIOD_S
        self._connection.mav.set_position_target_local_ned_send(
            round(time_s * 1000.0) & 0xFFFFFFFF,
            *self.target,
            mavutil.mavlink.MAV_FRAME_BODY_NED,
            MAVLINK_TYPE_MASK,
            0.0, 0.0, 0.0,
            setpoint.vx_forward, setpoint.vy_right, setpoint.vz_down,
            0.0, 0.0, 0.0,
            0.0, setpoint.yaw_rate,
        )
        self.sent += 1

    def close(self) -> None:
        """Close the connection."""
        self._connection.close()

    def __enter__(self) -> MavlinkSetpointSender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
