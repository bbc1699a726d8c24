"""SET_POSITION_TARGET_LOCAL_NED (and SET_ATTITUDE_TARGET, attitude.py): the decoded setpoint
and what every reading of it shares.

How a type_mask and a frame are read is a personality's rule (PX4 in px4.py: each axis group
on its own; ArduCopter in ardupilot.py: all-or-nothing per group). Common to both: absurd
values are never passed on: NaN means "not set"; velocities and accelerations are clamped to
+-SETPOINT_LIMIT; a position further than POSITION_LIMIT_M is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink

IGNORE_PX = mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
IGNORE_PY = mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
IGNORE_PZ = mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
IGNORE_VX = mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
IGNORE_VY = mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
IGNORE_VZ = mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
IGNORE_AX = mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
IGNORE_AY = mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
IGNORE_AZ = mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
FORCE_SET = mavlink.POSITION_TARGET_TYPEMASK_FORCE_SET
IGNORE_YAW = mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
IGNORE_YAW_RATE = mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE

#: Largest velocity (m/s) or acceleration (m/s^2) component passed on; larger are clamped.
SETPOINT_LIMIT = 50.0
#: Position setpoints further than this from the origin (m) are refused.
POSITION_LIMIT_M = 100_000.0
YAW_RATE_LIMIT_RAD_S = 10.0

Vec3 = tuple[float, float, float]


class RawSetpoint(NamedTuple):
    """The fields of one SET_POSITION_TARGET_LOCAL_NED, as received."""

    frame: int
    type_mask: int
    pos: Vec3
    vel: Vec3
    acc: Vec3
    yaw: float
    yaw_rate: float


@dataclass(frozen=True)
class AttitudeTarget:
    """A decoded SET_ATTITUDE_TARGET: what the vehicle is asked to fly."""

    euler_rad: Vec3 | None  # roll, pitch, yaw (ZYX); None: the body rates are followed
    rates_rad_s: Vec3 = (0.0, 0.0, 0.0)  # body rates p, q, r (without an attitude)
    thrust: float | None = None  # collective thrust, 0..1 of the maximum; None: climb_m_s
    climb_m_s: float = 0.0  # up positive (ArduCopter's thrust read as a climb rate)


@dataclass
class Setpoint:
    """A decoded setpoint in the vehicle's local NED frame; None = not controlled."""

    t_s: float
    pos_ne_m: tuple[float, float] | None = None
    pos_d_m: float | None = None
    vel_ne_m_s: tuple[float, float] | None = None
    vel_d_m_s: float | None = None
    acc_ne_m_s2: tuple[float, float] | None = None
    acc_d_m_s2: float | None = None
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None
    clamped: bool = False
    #: A SET_ATTITUDE_TARGET (attitude.py) instead of the position/velocity fields.
    attitude: AttitudeTarget | None = None

    @property
    def has_velocity_or_accel(self) -> bool:
        return any(
            v is not None
            for v in (self.vel_ne_m_s, self.vel_d_m_s, self.acc_ne_m_s2, self.acc_d_m_s2)
        )


class SetpointError(ValueError):
    """A setpoint the autopilot refuses (the message is the reason)."""


def clamp(v: float, limit: float, sp: Setpoint) -> float:
    """v limited to +-limit (the setpoint is marked clamped when that changed it)."""
    if v > limit:
        sp.clamped = True
        return limit
    if v < -limit:
        sp.clamped = True
        return -limit
    return v


def rotate(x: float, y: float, yaw: float) -> tuple[float, float]:
    """(x, y) of the body frame in the local frame, for a vehicle heading `yaw`."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * x - s * y, s * x + c * y


def yaw_fields(sp: Setpoint, type_mask: int, yaw: float, yaw_rate: float) -> None:
    """The yaw and yaw-rate targets (read the same way by both personalities)."""
    if not type_mask & IGNORE_YAW and math.isfinite(yaw):
        sp.yaw_rad = math.remainder(yaw, 2.0 * math.pi)
    if not type_mask & IGNORE_YAW_RATE and not math.isnan(yaw_rate):
        sp.yaw_rate_rad_s = clamp(yaw_rate, YAW_RATE_LIMIT_RAD_S, sp)


def check_position(p: float) -> float:
    """p, or SetpointError when it is beyond POSITION_LIMIT_M (or NaN)."""
    if not abs(p) <= POSITION_LIMIT_M:
        raise SetpointError(f"position {p:g} m is beyond {POSITION_LIMIT_M:g} m")
    return p
