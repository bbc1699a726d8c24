"""What an autopilot does with each message it receives, by message type.

Commands go to commands.py, the mission protocol's messages to mission.py;
SET_POSITION_TARGET_LOCAL_NED, SET_ATTITUDE_TARGET and SET_MODE are read by the
personality's rules; parameters,
stream rates, TIMESYNC and PING are answered the same way by every personality. Messages
addressed to another system (or component) are ignored, as are types without a handler here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.command_types import Command
from vehicle_sim.autopilot.setpoint import RawSetpoint, Setpoint, SetpointError
from vehicle_sim.channels import ALL_CHANNELS
from vehicle_sim.codec import OutMsg

if TYPE_CHECKING:
    from vehicle_sim.autopilot.personality import Vehicle

#: COMMAND_INT x/y: INT32_MAX = not set; a float NaN's bit pattern sent as an int: refused.
INT32_MAX = 0x7FFFFFFF
NAN_AS_INT = 0x7FF80000


def _for_me(ap: Vehicle, target_system: int, target_component: int) -> bool:
    return target_system in (0, ap.sysid) and target_component in (
        0,
        mavlink.MAV_COMP_ID_AUTOPILOT1,
    )


def _heartbeat(ap: Vehicle, msg: Any, channel: int) -> None:
    """A ground station's presence (PX4's data-link-loss failsafe watches it)."""
    if msg.type == mavlink.MAV_TYPE_GCS:
        ap.failures.gcs_heartbeat_s = ap.t_s


# --- commands and modes -------------------------------------------------------------------
def _command_long(ap: Vehicle, msg: Any, channel: int) -> None:
    if not _for_me(ap, msg.target_system, msg.target_component):
        return
    params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
              msg.param7)
    ap.run_command(
        Command(msg.command, params, msg.get_srcSystem(), msg.get_srcComponent(), channel)
    )


def _command_int(ap: Vehicle, msg: Any, channel: int) -> None:
    if not _for_me(ap, msg.target_system, msg.target_component):
        return
    if msg.x == msg.y == NAN_AS_INT:  # NaN sent as an integer: refused, as PX4 does
        ap.send(channel, OutMsg(mavlink.MAVLink_command_ack_message, msg.command,
                                mavlink.MAV_RESULT_DENIED, 0, 0, msg.get_srcSystem(),
                                msg.get_srcComponent()))
        return
    unset = msg.x == msg.y == INT32_MAX  # MAVLink's "no position"
    lat = math.nan if unset else msg.x * 1e-7
    lon = math.nan if unset else msg.y * 1e-7
    params = (msg.param1, msg.param2, msg.param3, msg.param4, lat, lon, msg.z)
    ap.run_command(
        Command(msg.command, params, msg.get_srcSystem(), msg.get_srcComponent(), channel,
                is_int=True, frame=msg.frame)
    )


def _set_mode(ap: Vehicle, msg: Any, channel: int) -> None:
    if msg.target_system != ap.sysid:
        return
    if not msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return
    mode = ap.personality.mode_from_custom(msg.custom_mode)
    if mode is not None:
        ap.request_mode(mode)


# --- setpoints ----------------------------------------------------------------------------
def _follow(ap: Vehicle, msg: Any, parse: Callable[[], Setpoint]) -> None:
    """A setpoint for this vehicle, if its personality takes one now: read it (`parse`) and
    follow it, or count and answer the refusal. Either kind feeds the same offboard signal,
    and the last one of either kind is followed."""
    if not _for_me(ap, msg.target_system, msg.target_component):
        return
    if not ap.personality.accepts_setpoints(ap):
        return
    try:
        sp = parse()
    except SetpointError:
        ap.setpoint_rejects += 1
        ap.personality.setpoint_refused(ap)
        return
    ap.last_setpoint_s = ap.t_s
    ap.setpoint = sp


def _set_position_target_local_ned(ap: Vehicle, msg: Any, channel: int) -> None:
    def parse() -> Setpoint:
        s, b = ap.state, ap.boot
        local = (s.pos_ned_m[0] - b[0], s.pos_ned_m[1] - b[1], s.pos_ned_m[2] - b[2])
        raw = RawSetpoint(msg.coordinate_frame, msg.type_mask, (msg.x, msg.y, msg.z),
                          (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz), msg.yaw,
                          msg.yaw_rate)
        return ap.personality.parse_setpoint(raw, t_s=ap.t_s, yaw_now_rad=s.att_rad[2],
                                             pos_now_local_m=local)

    _follow(ap, msg, parse)


def _set_attitude_target(ap: Vehicle, msg: Any, channel: int) -> None:
    """An attitude (or body-rate) and thrust target, read by the personality (attitude.py)."""
    _follow(ap, msg, lambda: ap.personality.parse_attitude(ap, msg))


# --- parameters ---------------------------------------------------------------------------
def _param_request_list(ap: Vehicle, msg: Any, channel: int) -> None:
    if not _for_me(ap, msg.target_system, msg.target_component):
        return
    for i in range(len(ap.params)):
        ap.send(channel, ap.params.value_message(i))


def _param_request_read(ap: Vehicle, msg: Any, channel: int) -> None:
    if not _for_me(ap, msg.target_system, msg.target_component):
        return
    index = msg.param_index
    if index < 0:
        name = _param_name(msg.param_id)
        if ap.params.spec(name) is None:
            return
        index = ap.params.index(name)
    if not 0 <= index < len(ap.params):
        return
    ap.send(channel, ap.params.value_message(index))


def _param_set(ap: Vehicle, msg: Any, channel: int) -> None:
    if not _for_me(ap, msg.target_system, msg.target_component):
        return
    name = _param_name(msg.param_id)
    spec = ap.params.spec(name)
    if spec is None:
        return
    value = ap.params.decode_value(spec, msg.param_value, msg.param_type)
    error = ap.params.set(name, value)
    index = ap.params.index(name)
    if error is not None:
        ap.statustext(mavlink.MAV_SEVERITY_WARNING, f"Param set refused: {error}")
        ap.send(channel, ap.params.value_message(index))
        return
    ap.send(ALL_CHANNELS, ap.params.value_message(index))
    ap.personality.param_changed(ap, name)


def _param_name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


# --- streams, time sync, ping -------------------------------------------------------------
def _request_data_stream(ap: Vehicle, msg: Any, channel: int) -> None:
    if msg.target_system not in (0, ap.sysid):
        return
    ap.personality.request_data_stream(ap, channel, int(msg.req_stream_id),
                                       float(msg.req_message_rate), bool(msg.start_stop))


def _timesync(ap: Vehicle, msg: Any, channel: int) -> None:
    if msg.tc1 != 0:
        return
    ap.send(channel, OutMsg(mavlink.MAVLink_timesync_message, int(ap.t_s * 1e9), msg.ts1))


def _ping(ap: Vehicle, msg: Any, channel: int) -> None:
    if msg.target_system != 0:
        return
    ap.send(channel, OutMsg(mavlink.MAVLink_ping_message, msg.time_usec, msg.seq,
                            msg.get_srcSystem(), msg.get_srcComponent()))


# --- the mission protocol (mission.py) ----------------------------------------------------
def _mission(ap: Vehicle, msg: Any, channel: int) -> None:
    ap.mission.handle(msg, channel, ap.t_s)


def _mission_item_int(ap: Vehicle, msg: Any, channel: int) -> None:
    if msg.current == 2 and ap.personality.guided_item(ap, msg, channel):
        return  # ArduPilot's "fly here" (MAVProxy's `guided`), outside the protocol
    ap.mission.handle(msg, channel, ap.t_s)


Handler = Callable[["Vehicle", Any, int], None]

#: The handler of each message type (pymavlink's get_type()).
HANDLERS: Mapping[str, Handler] = {
    "HEARTBEAT": _heartbeat,
    "COMMAND_LONG": _command_long,
    "COMMAND_INT": _command_int,
    "SET_POSITION_TARGET_LOCAL_NED": _set_position_target_local_ned,
    "SET_ATTITUDE_TARGET": _set_attitude_target,
    "SET_MODE": _set_mode,
    "PARAM_REQUEST_LIST": _param_request_list,
    "PARAM_REQUEST_READ": _param_request_read,
    "PARAM_SET": _param_set,
    "REQUEST_DATA_STREAM": _request_data_stream,
    "TIMESYNC": _timesync,
    "PING": _ping,
    "MISSION_COUNT": _mission,
    "MISSION_ITEM_INT": _mission_item_int,
    "MISSION_ITEM": _mission,
    "MISSION_REQUEST_LIST": _mission,
    "MISSION_REQUEST_INT": _mission,
    "MISSION_REQUEST": _mission,
    "MISSION_ACK": _mission,
    "MISSION_CLEAR_ALL": _mission,
    "MISSION_SET_CURRENT": _mission,
}
