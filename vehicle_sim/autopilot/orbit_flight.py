"""The circle PX4's Orbit flies: the `Orbit` and one step of flying it.

controller.py flies it in the Orbit navigation state; orbit.py sets it from MAV_CMD_DO_ORBIT
(or a mode change). Pure geometry in the world's NED frame, below the command handling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

#: How close to the circle (m) the approach ends.
ON_CIRCLE_M = 0.5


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
