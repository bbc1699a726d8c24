"""Flying to a commanded place: MAV_CMD_DO_REPOSITION (MAVSDK's goto_location) and ArduPilot's
"fly here" (a MISSION_ITEM_INT with current = 2, MAVProxy's `guided LAT LON ALT`).

PX4 (`px4_reposition`, navigator_main.cpp): param2 must be exactly
MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, else UNSUPPORTED; the vehicle switches to Hold and, armed
and in the air, flies there at param1 m/s (NaN, <= 0: MPC_XY_CRUISE) and holds: latitude and
longitude (NaN: keep the current target), param7 altitude AMSL (NaN: keep the altitude), param4
yaw in radians (NaN: keep the heading); all NaN: stop where it can. On the ground the target is
not taken (PX4's Loiter idles there). ArduCopter (`guided_goto`): GUIDED only, or param2 with
the change-mode flag; the position must be valid (no NaN); the altitude frame is the
COMMAND_INT's (GLOBAL: AMSL, GLOBAL_RELATIVE_ALT: above home; a COMMAND_LONG counts as
relative, as ArduPilot converts it); speed and yaw are not used.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.command_types import Command, Result
from vehicle_sim.autopilot.mission_items import GLOBAL_FRAMES, RELATIVE_FRAMES
from vehicle_sim.autopilot.setpoint import Setpoint
from vehicle_sim.codec import OutMsg

if TYPE_CHECKING:
    from vehicle_sim.autopilot.personality import Mode, Vehicle

CHANGE_MODE = mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE


def valid_lat_lon(lat: float, lon: float) -> bool:
    return math.isfinite(lat) and math.isfinite(lon) and abs(lat) <= 90 and abs(lon) <= 180


def px4_reposition(ap: Vehicle, cmd: Command, hold: Mode) -> Result:
    """PX4's DO_REPOSITION: switch to Hold (`hold`) and fly to the target."""
    speed, flags, _, yaw, lat, lon, alt = cmd.params
    if not math.isfinite(flags) or int(flags) != CHANGE_MODE:
        return Result.UNSUPPORTED
    result = ap.request_mode(hold)
    if result is not Result.ACCEPTED:
        return Result.TEMPORARILY_REJECTED
    if not ap.armed or ap.landed:
        return Result.ACCEPTED  # the target is only taken in flight, as PX4's navigator
    c, s = ap.controller, ap.state
    here = s.pos_ned_m
    if valid_lat_lon(lat, lon):
        n, e, d = ap.world.ned_of(lat, lon, alt if math.isfinite(alt) else 0.0)
        if not math.isfinite(alt):
            d = here[2]
        target = (n, e)
    elif math.isfinite(alt) or math.isfinite(yaw):
        target = c.hold_ne_m or (here[0], here[1])
        d = ap.world.ned_of(*ap.world.geodetic(ap.row)[:2], alt)[2] if math.isfinite(
            alt) else here[2]
    else:  # all NaN: stop
        c.capture(s)
        return Result.ACCEPTED
    cruise = speed if math.isfinite(speed) and speed > 0 else ap.limits.cruise_m_s
    c.fly_to(target, d, cruise)
    if math.isfinite(yaw):
        c.yaw_sp_rad = yaw
    return Result.ACCEPTED


def guided_goto(ap: Vehicle, guided: Mode, where: tuple[float, float, float], frame: int,
                *, change_mode: bool) -> bool:
    """ArduCopter's fly-here: GUIDED (switched to when `change_mode`), a position target
    (latitude, longitude, altitude in `frame`)."""
    lat, lon, alt = where
    if ap.mode != guided and not change_mode:
        return False
    if not valid_lat_lon(lat, lon) or not math.isfinite(alt) or frame not in GLOBAL_FRAMES:
        return False
    amsl = alt + (ap.home_geodetic[2] if frame in RELATIVE_FRAMES else 0.0)
    n, e, d = ap.world.ned_of(lat, lon, amsl)
    if ap.mode != guided and ap.request_mode(guided) is not Result.ACCEPTED:
        return False
    b = ap.boot
    ap.setpoint = Setpoint(ap.t_s, pos_ne_m=(n - b[0], e - b[1]), pos_d_m=d - b[2])
    ap.last_setpoint_s = ap.t_s
    return True


def guided_reposition(ap: Vehicle, cmd: Command, guided: Mode) -> Result:
    """ArduCopter's DO_REPOSITION (COMMAND_INT, or COMMAND_LONG as relative altitude)."""
    flags = cmd.params[1]
    change = math.isfinite(flags) and int(flags) & CHANGE_MODE == CHANGE_MODE
    frame = cmd.frame if cmd.is_int else mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
    if ap.mode != guided and not change:
        return Result.DENIED
    ok = guided_goto(ap, guided, cmd.params[4:7], frame, change_mode=change)
    return Result.ACCEPTED if ok else Result.DENIED


def guided_item(ap: Vehicle, msg: Any, channel: int, guided: Mode) -> bool:
    """MISSION_ITEM_INT current = 2 (fly here, GUIDED only): answered with a MISSION_ACK."""
    if msg.current != 2 or msg.target_system != ap.sysid:
        return False
    where = (msg.x * 1e-7, msg.y * 1e-7, float(msg.z))
    ok = guided_goto(ap, guided, where, msg.frame, change_mode=False)
    result = mavlink.MAV_MISSION_ACCEPTED if ok else mavlink.MAV_MISSION_ERROR
    ap.send(channel, OutMsg(mavlink.MAVLink_mission_ack_message, msg.get_srcSystem(),
                            msg.get_srcComponent(), result, msg.mission_type))
    return True
