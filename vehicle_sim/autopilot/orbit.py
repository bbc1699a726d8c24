"""MAV_CMD_DO_ORBIT (MAVSDK's do_orbit), as PX4's Orbit flight task flies a multicopter.

PX4's commander switches to Orbit (POSCTL / ORBIT, modes.py) and the task reads the command:
param1 the radius, its sign the direction (> 0 clockwise seen from above), param2 the speed,
param3 the yaw behaviour (ORBIT_YAW_BEHAVIOUR; NaN: MC_ORBIT_YAW_MOD), x/y the centre
(NaN: where the vehicle is), z its altitude AMSL (NaN: the vehicle's). A NaN radius or speed
keeps the orbit's (1 m and 1 m/s clockwise when it starts), a command while orbiting changes
only what it sets. The radius must be within 1 m and MC_ORBIT_RAD_MAX; the speed is limited to
MPC_XY_VEL_MAX and to a centripetal acceleration of ACCELERATION_MAX (PX4's 2 m/s^2, less
when the vehicle model cannot do that). The vehicle first flies straight to the nearest point
of the circle at MPC_XY_CRUISE, then circles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.commands import Command, Result
from vehicle_sim.autopilot.reposition import valid_lat_lon

if TYPE_CHECKING:
    from vehicle_sim.autopilot.core import Autopilot
    from vehicle_sim.autopilot.personality import Mode

RADIUS_MIN_M = 1.0
#: PX4's centripetal acceleration limit of an orbit (m/s^2).
ACCELERATION_MAX = 2.0
#: The share of the velocity loop's saturation an orbit may use to turn.
TURN_SHARE = 0.8
#: How close to the circle (m) the approach ends.
ON_CIRCLE_M = 0.5
YAW_MODES = range(mavlink.ORBIT_YAW_BEHAVIOUR_RC_CONTROLLED + 1)


@dataclass
class Orbit:
    """The circle flown (world NED) and how."""

    centre_ne: tuple[float, float]
    down_m: float
    radius_m: float
    velocity_m_s: float  # > 0 clockwise
    yaw_behaviour: int
    initial_yaw_rad: float
    approaching: bool = True


def px4_orbit(ap: Autopilot, cmd: Command, orbit_mode: Mode) -> Result:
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


def default_orbit(ap: Autopilot) -> Orbit:
    """The orbit PX4's task starts with (Orbit entered by a mode change): 1 m, 1 m/s
    clockwise about where the vehicle is, MC_ORBIT_YAW_MOD."""
    s = ap.state
    return Orbit((s.pos_ned_m[0], s.pos_ned_m[1]), s.pos_ned_m[2], RADIUS_MIN_M, 1.0,
                 int(ap.params.get("MC_ORBIT_YAW_MOD")), s.att_rad[2])


def orbit_step(o: Orbit, pos: list[float], cruise_m_s: float, gain: float,
               yaw_now_rad: float) -> tuple[tuple[float, float] | None, tuple[float, float], float]:
    """One step of an orbit: (the point to fly to while approaching, else None), the velocity
    on the circle (north, east), the yaw setpoint."""
    en, ee = pos[0] - o.centre_ne[0], pos[1] - o.centre_ne[1]
    d = math.hypot(en, ee)
    if d < 1e-3:  # at the centre: leave northwards
        en, ee, d = 1e-3, 0.0, 1e-3
    un, ue = en / d, ee / d
    if o.approaching and abs(d - o.radius_m) < ON_CIRCLE_M:
        o.approaching = False
    tn, te = -ue, un  # clockwise tangent
    if o.approaching:
        target = (o.centre_ne[0] + o.radius_m * un, o.centre_ne[1] + o.radius_m * ue)
        yaw = math.atan2(target[1] - pos[1], target[0] - pos[0])
        return target, (0.0, 0.0), _yaw(o, (un, ue), (tn, te), yaw, yaw_now_rad)
    radial = max(-cruise_m_s, min(gain * (o.radius_m - d), cruise_m_s))
    v = o.velocity_m_s
    vel = (v * tn + radial * un, v * te + radial * ue)
    return None, vel, _yaw(o, (un, ue), (tn, te), None, yaw_now_rad)


def _yaw(o: Orbit, radial: tuple[float, float], tangent: tuple[float, float],
         approach: float | None, yaw_now: float) -> float:
    (un, ue), (tn, te) = radial, tangent
    b = o.yaw_behaviour
    if b == mavlink.ORBIT_YAW_BEHAVIOUR_HOLD_INITIAL_HEADING:
        return o.initial_yaw_rad
    if b in (mavlink.ORBIT_YAW_BEHAVIOUR_UNCONTROLLED, mavlink.ORBIT_YAW_BEHAVIOUR_RC_CONTROLLED):
        return yaw_now
    if approach is not None:
        return approach  # PX4 faces the circle while approaching it
    if b == mavlink.ORBIT_YAW_BEHAVIOUR_HOLD_FRONT_TANGENT_TO_CIRCLE:
        sign = 1.0 if o.velocity_m_s >= 0 else -1.0
        return math.atan2(sign * te, sign * tn)
    return math.atan2(-ue, -un)  # front to the centre (PX4's default)
