"""The bridge's MAVLink 2 dialect and the names of its message ids and enum values.

MAVLink 2 only: the bridge encodes with pymavlink's MAVLink 2 dialect module
(``pymavlink.dialects.v20.ardupilotmega``, :data:`mavlink`), so it cannot send MAVLink 1
frames; importing this module (every ``envs.mavlink*`` module that encodes does) also
sets ``MAVLINK20=1`` before pymavlink is imported, so that every other pymavlink user of
the process (``mavutil`` connections) speaks MAVLink 2, and switches
``pymavlink.mavutil`` to MAVLink 2 if it was imported earlier as MAVLink 1 (its
connections opened before then start in MAVLink 1 and switch on the first MAVLink 2
frame they receive).
"""

from __future__ import annotations

import os
import sys

os.environ["MAVLINK20"] = "1"
_mavutil = sys.modules.get("pymavlink.mavutil")
if _mavutil is not None and _mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":
    # Imported earlier without MAVLINK20: its later connections speak MAVLink 2 too.
    _mavutil.set_dialect(_mavutil.current_dialect)

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402


def message_id(frame: bytes | bytearray) -> int | None:
    """Message id in a raw MAVLink 2 (or 1) frame header, None when too short."""
    if len(frame) >= 10 and frame[0] == mavlink.PROTOCOL_MARKER_V2:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    if len(frame) >= 6 and frame[0] == mavlink.PROTOCOL_MARKER_V1:
        return frame[5]
    return None


def message_name(msg_id: int | None) -> str:
    """Name of message id ``msg_id`` (``UNKNOWN`` for None, ``UNKNOWN_<id>`` off the dialect)."""
    if msg_id is None:
        return "UNKNOWN"
    message = mavlink.mavlink_map.get(msg_id)
    return message.msgname if message is not None else f"UNKNOWN_{msg_id}"


def enum_name(enum: str, value: int) -> str:
    """Name of ``value`` in MAVLink enum ``enum`` (``<enum>_<value>`` when it has none)."""
    entry = mavlink.enums[enum].get(value)
    return entry.name if entry is not None else f"{enum}_{value}"
