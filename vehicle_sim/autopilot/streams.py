"""Telemetry stream scheduling per channel: which message is due when, in simulated time.

Each channel has its own interval per message id (MAV_CMD_SET_MESSAGE_INTERVAL applies to the
channel it came on, as on PX4). Streams are phase-aligned to multiples of their interval, so all
10 Hz messages of a vehicle fall due in the same tick and leave in one datagram.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from pymavlink.dialects.v20 import ardupilotmega as mavlink

#: Default stream intervals (s) of a channel, per message id (both personalities' defaults).
DEFAULT_INTERVALS_S: dict[int, float] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.1,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.1,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 0.1,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 2.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 2.0,
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_INT: 1.0,  # the LATCH report
}

#: Messages that can be streamed or requested but are off by default.
OPTIONAL_STREAMS: frozenset[int] = frozenset(
    {
        mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
        mavlink.MAVLINK_MSG_ID_VFR_HUD,
        mavlink.MAVLINK_MSG_ID_MISSION_CURRENT,  # ArduCopter's EXT_STAT (PX4: mission.py's 1 Hz)
    }
)

STREAMABLE: frozenset[int] = frozenset(DEFAULT_INTERVALS_S) | OPTIONAL_STREAMS

#: REQUEST_DATA_STREAM groups (the legacy rate request) and the messages in each.
DATA_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    mavlink.MAV_DATA_STREAM_RAW_SENSORS: (mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,),
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: (
        mavlink.MAVLINK_MSG_ID_SYS_STATUS,
        mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
        mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    ),
    mavlink.MAV_DATA_STREAM_POSITION: (
        mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    ),
    mavlink.MAV_DATA_STREAM_EXTRA1: (mavlink.MAVLINK_MSG_ID_ATTITUDE,),
    mavlink.MAV_DATA_STREAM_EXTRA2: (mavlink.MAVLINK_MSG_ID_VFR_HUD,),
    mavlink.MAV_DATA_STREAM_EXTRA3: (
        mavlink.MAVLINK_MSG_ID_BATTERY_STATUS,
        mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
    ),
}


class ChannelStreams:
    """The stream intervals and due times of one channel."""

    def __init__(self, min_interval_s: float,
                 defaults: Mapping[int, float] = DEFAULT_INTERVALS_S) -> None:
        self.min_interval_s = min_interval_s
        self.defaults = defaults
        self.interval_s: dict[int, float] = dict(defaults)
        self.next_due_s: dict[int, float] = {m: 0.0 for m in self.interval_s}
        self.earliest_s = 0.0

    def set_interval(self, msg_id: int, interval_s: float | None, t_s: float) -> None:
        """interval None = back to the default; <= 0 or inf = off."""
        if interval_s is None:
            default = self.defaults.get(msg_id)
            if default is None:
                self.interval_s.pop(msg_id, None)
                self.next_due_s.pop(msg_id, None)
                self._update_earliest()
                return
            interval_s = default
        if interval_s <= 0 or not math.isfinite(interval_s):
            self.interval_s.pop(msg_id, None)
            self.next_due_s.pop(msg_id, None)
        else:
            interval_s = max(interval_s, self.min_interval_s)
            self.interval_s[msg_id] = interval_s
            self.next_due_s[msg_id] = (math.floor(t_s / interval_s + 1e-9) + 1) * interval_s
        self._update_earliest()

    def interval_us(self, msg_id: int) -> int:
        """For MESSAGE_INTERVAL: the interval in microseconds, -1 when off."""
        iv = self.interval_s.get(msg_id)
        return -1 if iv is None else round(iv * 1e6)

    def due(self, t_s: float) -> list[int]:
        """Message ids due at t_s (and advance them)."""
        now = t_s + 1e-9
        if now < self.earliest_s:
            return []
        out: list[int] = []
        nd = self.next_due_s
        earliest = math.inf  # _update_earliest's minimum, taken on the way
        for msg_id, due in nd.items():
            next_due = due
            if now >= due:
                out.append(msg_id)
                iv = self.interval_s[msg_id]
                next_due = due + iv
                if next_due <= now:  # fell behind (e.g. a jump in time): realign
                    next_due = (math.floor(t_s / iv + 1e-9) + 1) * iv
                nd[msg_id] = next_due
            if next_due < earliest:  # noqa: PLR1730 - cheaper than min() per id
                earliest = next_due
        self.earliest_s = earliest
        return out

    def _update_earliest(self) -> None:
        self.earliest_s = min(self.next_due_s.values(), default=math.inf)
