"""COMMAND_LONG and COMMAND_INT: one handler per MAV_CMD, each answering a MAV_RESULT.

Every command is acknowledged (UNSUPPORTED when it has no handler); the messages a command
asks for go out after its COMMAND_ACK, as PX4 sends them. What a command means to the
autopilot's firmware (which mode NAV_LAND selects, what NAV_TAKEOFF's param7 is, what a
refusal answers) is the personality's.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.latch import MAV_CMD_LATCH, LatchAction
from vehicle_sim.autopilot import telemetry
from vehicle_sim.autopilot.command_types import Command, Result
from vehicle_sim.autopilot.streams import STREAMABLE
from vehicle_sim.codec import OutMsg

if TYPE_CHECKING:
    from vehicle_sim.autopilot.personality import Vehicle

#: MAV_CMD_COMPONENT_ARM_DISARM param2 that forces arming/disarming (MAVLink convention).
FORCE_ARM_MAGIC = 21196


Handler = Callable[["Vehicle", Command], Result]


def run(ap: Vehicle, handlers: Mapping[int, Handler], cmd: Command) -> None:
    """Run a command, acknowledge it to its requester (on its channel and on every other
    channel that heard the requester, as PX4 does), then send what it asked for."""
    handler = handlers.get(cmd.command)
    result = Result.UNSUPPORTED if handler is None else handler(ap, cmd)
    ack = OutMsg(mavlink.MAVLink_command_ack_message, cmd.command, int(result), 0, 0,
                 cmd.src_system, cmd.src_component)
    for channel in ap.channels_that_heard(cmd.src_system, cmd.src_component, cmd.channel):
        ap.send(channel, ack)
    if ap.requested:
        requested, ap.requested = ap.requested, []
        for channel, msg in requested:
            ap.send(channel, msg)


# --- arming, modes, termination -----------------------------------------------------------
def _arm_disarm(ap: Vehicle, cmd: Command) -> Result:
    p1, p2 = cmd.params[0], cmd.params[1]
    force = p2 == FORCE_ARM_MAGIC
    if p1 == 1.0:
        return ap.arm(force)
    if p1 == 0.0:
        return ap.disarm(force)
    return Result.DENIED


def _takeoff(ap: Vehicle, cmd: Command) -> Result:
    return ap.personality.takeoff(ap, cmd)


def _land(ap: Vehicle, cmd: Command) -> Result:
    return ap.request_mode(ap.personality.land_mode)


def _rtl(ap: Vehicle, cmd: Command) -> Result:
    return ap.request_mode(ap.personality.rtl_mode)


def _set_mode(ap: Vehicle, cmd: Command) -> Result:
    base, main, sub = cmd.params[0], cmd.params[1], cmd.params[2]
    if not all(math.isfinite(v) for v in (base, main, sub)):
        return Result.DENIED
    if not int(base) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return Result.UNSUPPORTED
    mode = ap.personality.mode_from_command(int(main), int(sub))
    if mode is None:
        return ap.personality.refused
    return ap.request_mode(mode)


def _flight_termination(ap: Vehicle, cmd: Command) -> Result:
    if cmd.params[0] > 0.5:
        ap.terminate("Flight termination by external command")
    return Result.ACCEPTED


def _latch(ap: Vehicle, cmd: Command) -> Result:
    mate, action = cmd.params[0], cmd.params[1]
    if not (math.isfinite(mate) and math.isfinite(action)) or action not in set(LatchAction):
        return Result.DENIED
    if mate != int(mate) or not 1 <= mate <= 254:
        return Result.DENIED
    if ap.failures.latch_refused:
        return Result.DENIED
    if not ap.world.has_vehicle(int(mate)):
        # A fleet split over several link-sim processes: each is a world of its own, and no
        # latch reaches across (the station then flies the pair as a virtual link).
        ap.statustext(mavlink.MAV_SEVERITY_WARNING, f"Latch: vehicle {int(mate)} is not in "
                      "this link-sim process: no latch to it")
        return Result.UNSUPPORTED
    ok, text = ap.world.latch_command(ap.row, int(mate), LatchAction(int(action)))
    if text:
        ap.statustext(mavlink.MAV_SEVERITY_INFO if ok else mavlink.MAV_SEVERITY_WARNING, text)
    return Result.ACCEPTED if ok else Result.DENIED


# --- missions -----------------------------------------------------------------------------
def _set_mission_current(ap: Vehicle, cmd: Command) -> Result:
    """MAV_CMD_DO_SET_MISSION_CURRENT: param1 the item (-1: keep it), param2 = 1 resets the
    mission (not finished any more)."""
    seq, reset = cmd.params[0], cmd.params[1]
    if not math.isfinite(seq) or seq != int(seq):
        return Result.DENIED
    if int(seq) == -1:
        if reset == 1:
            ap.mission.finish(False)
        return Result.ACCEPTED
    return Result.ACCEPTED if ap.mission.set_current_checked(int(seq)) else Result.DENIED


def _mission_start(ap: Vehicle, cmd: Command) -> Result:
    return ap.personality.mission_start(ap, cmd)


# --- flying to a place ----------------------------------------------------------------------
def _reposition(ap: Vehicle, cmd: Command) -> Result:
    return ap.personality.reposition(ap, cmd)


def _orbit(ap: Vehicle, cmd: Command) -> Result:
    return ap.personality.orbit(ap, cmd)


def _inject_failure(ap: Vehicle, cmd: Command) -> Result:
    return ap.personality.inject_failure(ap, cmd)


# --- message intervals and requests -------------------------------------------------------
def _set_message_interval(ap: Vehicle, cmd: Command) -> Result:
    msg_id, interval_us = cmd.params[0], cmd.params[1]
    if not (math.isfinite(msg_id) and math.isfinite(interval_us)):
        return Result.DENIED
    mid = int(msg_id)
    if mid not in STREAMABLE:
        return Result.UNSUPPORTED
    if interval_us == 0:
        interval: float | None = None
    elif interval_us < 0:
        interval = -1.0
    else:
        interval = interval_us * 1e-6
    ap.channel_streams(cmd.channel).set_interval(mid, interval, ap.t_s)
    return Result.ACCEPTED


def _get_message_interval(ap: Vehicle, cmd: Command) -> Result:
    msg_id = cmd.params[0]
    if not math.isfinite(msg_id):
        return Result.DENIED
    mid = int(msg_id)
    if mid not in STREAMABLE:
        return Result.UNSUPPORTED
    ap.send(cmd.channel, OutMsg(mavlink.MAVLink_message_interval_message, mid,
                                ap.channel_streams(cmd.channel).interval_us(mid)))
    return Result.ACCEPTED


def _request_message(ap: Vehicle, cmd: Command) -> Result:
    msg_id = cmd.params[0]
    if not math.isfinite(msg_id):
        return Result.DENIED
    mid = int(msg_id)
    if mid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        ap.requested.append((cmd.channel, telemetry.autopilot_version(ap)))
        return Result.ACCEPTED
    if mid in STREAMABLE:
        ap.requested.append((cmd.channel, telemetry.build(ap, mid)))
        return Result.ACCEPTED
    return Result.UNSUPPORTED


def _get_home_position(ap: Vehicle, cmd: Command) -> Result:
    ap.requested.append((cmd.channel, telemetry.build(ap, mavlink.MAVLINK_MSG_ID_HOME_POSITION)))
    return Result.ACCEPTED


def _request_capabilities(ap: Vehicle, cmd: Command) -> Result:
    ap.requested.append((cmd.channel, telemetry.autopilot_version(ap)))
    return Result.ACCEPTED


#: The commands every personality answers. Without the latch (`--no-latch`) MAV_CMD_LATCH is
#: left out, so it answers UNSUPPORTED as a stock autopilot does.
HANDLERS: Mapping[int, Handler] = {
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: _arm_disarm,
    mavlink.MAV_CMD_NAV_TAKEOFF: _takeoff,
    mavlink.MAV_CMD_NAV_LAND: _land,
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: _rtl,
    mavlink.MAV_CMD_DO_SET_MODE: _set_mode,
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
    mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: _get_message_interval,
    mavlink.MAV_CMD_REQUEST_MESSAGE: _request_message,
    mavlink.MAV_CMD_GET_HOME_POSITION: _get_home_position,
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _request_capabilities,
    mavlink.MAV_CMD_DO_FLIGHTTERMINATION: _flight_termination,
    mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: _set_mission_current,
    mavlink.MAV_CMD_MISSION_START: _mission_start,
    mavlink.MAV_CMD_DO_REPOSITION: _reposition,
    mavlink.MAV_CMD_DO_ORBIT: _orbit,
    mavlink.MAV_CMD_INJECT_FAILURE: _inject_failure,
    MAV_CMD_LATCH: _latch,
}


def handlers(latch: bool) -> dict[int, Handler]:
    """The command table of a vehicle with or without the latch."""
    table = dict(HANDLERS)
    if not latch:
        del table[MAV_CMD_LATCH]
    return table
