"""MAV_CMD_DO_ORBIT (MAVSDK's do_orbit), as PX4's Orbit flight task flies a multicopter.

PX4's commander switches to Orbit (POSCTL / ORBIT, modes.py) and the task reads the command:
param1 the radius, its sign the direction (> 0 clockwise seen from above), param2 the speed,
param3 the yaw behaviour (ORBIT_YAW_BEHAVIOUR; NaN: MC_ORBIT_YAW_MOD), x/y the centre
(NaN: where the vehicle is), z its altitude AMSL (NaN: the vehicle's). A NaN radius or speed
keeps the orbit's (1 m and 1 m/s clockwise when it starts), a command while orbiting changes
only what it sets. The radius must be within 1 m and MC_ORBIT_RAD_MAX; the speed is limited to
MPC_XY_VEL_MAX and to a centripetal acceleration of ACCELERATION_MAX (PX4's 2 m/s^2, less
when the vehicle model cannot do that). The vehicle first flies straight to the nearest point
of the circle at MPC_XY_CRUISE, then circles (the flight: orbit_flight.py).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.command_types import Command, Result
from vehicle_sim.autopilot.orbit_flight import Orbit
from vehicle_sim.autopilot.reposition import valid_lat_lon

if TYPE_CHECKING:
    from vehicle_sim.autopilot.personality import Mode, Vehicle

RADIUS_MIN_M = 1.0
#: PX4's centripetal acceleration limit of an orbit (m/s^2).
ACCELERATION_MAX = 2.0
#: The share of the velocity loop's saturation an orbit may use to turn.
TURN_SHARE = 0.8
YAW_MODES = range(mavlink.ORBIT_YAW_BEHAVIOUR_RC_CONTROLLED + 1)


def px4_orbit(ap: Vehicle, cmd: Command, orbit_mode: Mode) -> Result:
    """DO_ORBIT: check the radius, switch to Orbit, set the circle."""
    r, v, yaw_b, _, lat, lon, alt = cmd.params
    c, s = ap.controller, ap.state
    prev = c.orbit if ap.mode == orbit_mode else None
    radius = abs(r) if math.isfinite(r) else (prev.radius_m if prev else RADIUS_MIN_M)
    clockwise = r > 0 if math.isfinite(r) and r != 0 else (prev is None or prev.velocity_m_s > 0)
    if not RADIUS_MIN_M <= radius <= ap.params.get("MC_ORBIT_RAD_MAX"):
        ap.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Orbit radius limit exceeded")
        return Result.DENIED
    speed = abs(v) if math.isfinite(v) and v != 0 else (abs(prev.velocity_m_s) if prev else 1.0)
    turn = min(ACCELERATION_MAX, TURN_SHARE * ap.world.model_param("u_max_m_s2"))
    speed = min(speed, ap.limits.xy_m_s, math.sqrt(turn * radius))
    if math.isfinite(yaw_b) and int(yaw_b) in YAW_MODES:
        yaw_mode = int(yaw_b)
    else:  # NaN, UNCHANGED
        yaw_mode = prev.yaw_behaviour if prev else int(ap.params.get("MC_ORBIT_YAW_MOD"))
    here = s.pos_ned_m
    if valid_lat_lon(lat, lon):
        n, e, _ = ap.world.ned_of(lat, lon, 0.0)
        centre = (n, e)
    else:
        centre = prev.centre_ne if prev else (here[0], here[1])
    if math.isfinite(alt):
        now_lat, now_lon, _ = ap.world.geodetic(ap.row)
        down = ap.world.ned_of(now_lat, now_lon, alt)[2]
    else:
        down = prev.down_m if prev else here[2]
    if ap.request_mode(orbit_mode) is not Result.ACCEPTED:
        return Result.TEMPORARILY_REJECTED
    c.orbit = Orbit(centre, down, radius, speed if clockwise else -speed, yaw_mode,
                    s.att_rad[2])
    return Result.ACCEPTED


def default_orbit(ap: Vehicle) -> Orbit:
    """The orbit PX4's task starts with (Orbit entered by a mode change): 1 m, 1 m/s
    clockwise about where the vehicle is, MC_ORBIT_YAW_MOD."""
    s = ap.state
    return Orbit((s.pos_ned_m[0], s.pos_ned_m[1]), s.pos_ned_m[2], RADIUS_MIN_M, 1.0,
                 int(ap.params.get("MC_ORBIT_YAW_MOD")), s.att_rad[2])
