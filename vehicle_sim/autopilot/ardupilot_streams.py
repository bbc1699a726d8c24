"""ArduCopter's telemetry streams: the SRn_* stream-rate groups of each channel.

ArduPilot (GCS_MAVLink's GCS_MAVLINK_Parameters.cpp and ArduCopter's streams) sends nothing
but HEARTBEAT on a channel until a ground station asks: every SRn_* rate defaults to 0 on
Copter. A channel's rates (Hz) are its SRn_* parameters, n the channel (SR0_ the GCS link,
SR1_ the API link, as SERIAL0 and SERIAL1 on SITL), one per group of messages:

| parameter | MAV_DATA_STREAM | messages link-sim has |
|---|---|---|
| SRn_RAW_SENS | RAW_SENSORS (1) | (RAW_IMU, SCALED_PRESSURE...: none simulated) |
| SRn_EXT_STAT | EXTENDED_STATUS (2) | SYS_STATUS, GPS_RAW_INT, MISSION_CURRENT |
| SRn_RC_CHAN | RC_CHANNELS (3) | (SERVO_OUTPUT_RAW, RC_CHANNELS: none) |
| SRn_RAW_CTRL | RAW_CONTROLLER (4) | (none) |
| SRn_POSITION | POSITION (6) | GLOBAL_POSITION_INT, LOCAL_POSITION_NED |
| SRn_EXTRA1 | EXTRA1 (10) | ATTITUDE |
| SRn_EXTRA2 | EXTRA2 (11) | VFR_HUD |
| SRn_EXTRA3 | EXTRA3 (12) | SYSTEM_TIME, BATTERY_STATUS |
| SRn_PARAMS | (13) | (none) |
| SRn_ADSB | (14) | (none) |

REQUEST_DATA_STREAM sets a group's rate (its SRn_ parameter too; MAV_DATA_STREAM_ALL: every
group but PARAMS; start_stop 0: rate 0), as ArduPilot's handle_request_data_stream does;
MAV_CMD_SET_MESSAGE_INTERVAL sets one message (EXTENDED_SYS_STATE and HOME_POSITION are in no
group: ask for them). A PARAM_SET of SRn_* applies at once (ArduPilot at its next boot; link-sim
has none). Rates above 50 Hz are held at 50 Hz (the autopilot's control rate).
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.params import INT16, ParamSpec

if TYPE_CHECKING:
    from vehicle_sim.autopilot.personality import Vehicle

M = mavlink
#: Each group: its parameter suffix, its MAV_DATA_STREAM id, the messages link-sim sends in it.
GROUPS: tuple[tuple[str, int, tuple[int, ...]], ...] = (
    ("RAW_SENS", M.MAV_DATA_STREAM_RAW_SENSORS, ()),
    ("EXT_STAT", M.MAV_DATA_STREAM_EXTENDED_STATUS,
     (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT, M.MAVLINK_MSG_ID_MISSION_CURRENT)),
    ("RC_CHAN", M.MAV_DATA_STREAM_RC_CHANNELS, ()),
    ("RAW_CTRL", M.MAV_DATA_STREAM_RAW_CONTROLLER, ()),
    ("POSITION", M.MAV_DATA_STREAM_POSITION,
     (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)),
    ("EXTRA1", M.MAV_DATA_STREAM_EXTRA1, (M.MAVLINK_MSG_ID_ATTITUDE,)),
    ("EXTRA2", M.MAV_DATA_STREAM_EXTRA2, (M.MAVLINK_MSG_ID_VFR_HUD,)),
    ("EXTRA3", M.MAV_DATA_STREAM_EXTRA3,
     (M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_BATTERY_STATUS)),
    ("PARAMS", 13, ()),
    ("ADSB", 14, ()),
)
BY_STREAM_ID = {stream_id: suffix for suffix, stream_id, _msgs in GROUPS}
MESSAGES = {suffix: msgs for suffix, _stream_id, msgs in GROUPS}
MAX_RATE_HZ = 50.0
_NAME = re.compile(r"^SR(\d)_([A-Z0-9_]+)$")


def param_specs(channel_count: int) -> list[ParamSpec]:
    """SR0_* ... SR(n-1)_*: the stream rates of each channel, 0 Hz by default (Copter's)."""
    return [
        ParamSpec(f"SR{n}_{suffix}", INT16, 0, 0, 50, f"Channel {n}: {suffix} stream rate (Hz)")
        for n in range(channel_count)
        for suffix, _stream_id, _msgs in GROUPS
    ]


def apply(ap: Vehicle, channel: int, suffix: str) -> None:
    """Give a group's messages on a channel the rate of its SRn_ parameter (0: off)."""
    name = f"SR{channel}_{suffix}"
    if ap.params.spec(name) is None:
        return
    rate = min(ap.params.get(name), MAX_RATE_HZ)
    streams = ap.channel_streams(channel)
    for mid in MESSAGES[suffix]:
        streams.set_interval(mid, 1.0 / rate if rate > 0 else -1.0, ap.t_s)


def request_data_stream(ap: Vehicle, channel: int, stream_id: int, rate_hz: float,
                        start: bool) -> None:
    """REQUEST_DATA_STREAM: the group's SRn_ rate (every group but PARAMS for ALL)."""
    rate = max(0.0, min(rate_hz, MAX_RATE_HZ)) if start else 0.0
    if stream_id == M.MAV_DATA_STREAM_ALL:
        suffixes = [s for s, _i, _m in GROUPS if s != "PARAMS"]
    elif stream_id in BY_STREAM_ID:
        suffixes = [BY_STREAM_ID[stream_id]]
    else:
        return
    for suffix in suffixes:
        name = f"SR{channel}_{suffix}"
        if ap.params.spec(name) is not None and ap.params.set(name, round(rate)) is None:
            apply(ap, channel, suffix)


def param_changed(ap: Vehicle, name: str) -> None:
    """A PARAM_SET of an SRn_* rate applies to channel n at once."""
    m = _NAME.match(name)
    if m is not None and m.group(2) in MESSAGES:
        apply(ap, int(m.group(1)), m.group(2))
