"""SET_POSITION_TARGET_LOCAL_NED, read the way PX4 and ArduCopter read it.

PX4 (offboard) takes each axis group on its own: horizontal position, velocity or
acceleration (x and y together), the same for z, position + velocity as position with a
feed-forward; MAV_FRAME_LOCAL_NED and MAV_FRAME_BODY_NED (velocity and acceleration rotated by
the heading); the FORCE bit is rejected. ArduCopter (GUIDED) is all-or-nothing per group: any
ignored position axis drops the whole position, likewise velocity and acceleration, so a
"velocity xy + position z" mask leaves nothing and the vehicle stops. ArduCopter also accepts
the offset frames (LOCAL_OFFSET_NED, BODY_OFFSET_NED; BODY_NED positions are offsets too).

Absurd values are never passed on: NaN means "not set"; velocities and accelerations are
clamped to +-SETPOINT_LIMIT; a position further than POSITION_LIMIT_M is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.modes import AutopilotKind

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

PX4_FRAMES = frozenset({mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_NED})
ARDUPILOT_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_LOCAL_NED,
        mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
        mavlink.MAV_FRAME_BODY_NED,
        mavlink.MAV_FRAME_BODY_OFFSET_NED,
    }
)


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

    @property
    def has_velocity_or_accel(self) -> bool:
        return any(
            v is not None
            for v in (self.vel_ne_m_s, self.vel_d_m_s, self.acc_ne_m_s2, self.acc_d_m_s2)
        )


class SetpointError(ValueError):
    """A setpoint the autopilot refuses (the message is the reason)."""


def _finite(v: float) -> bool:
    return math.isfinite(v)


def _clamp(v: float, limit: float, sp: Setpoint) -> float:
    if v > limit:
        sp.clamped = True
        return limit
    if v < -limit:
        sp.clamped = True
        return -limit
    return v


def parse_local_ned(
    personality: AutopilotKind,
    *,
    t_s: float,
    frame: int,
    type_mask: int,
    pos: tuple[float, float, float],
    vel: tuple[float, float, float],
    acc: tuple[float, float, float],
    yaw: float,
    yaw_rate: float,
    yaw_now_rad: float,
    pos_now_local_m: tuple[float, float, float],
) -> Setpoint:
    """Decode one SET_POSITION_TARGET_LOCAL_NED; raises SetpointError when refused."""
    if personality is AutopilotKind.PX4:
        return _parse_px4(t_s, frame, type_mask, pos, vel, acc, (yaw, yaw_rate, yaw_now_rad))
    return _parse_ardupilot(
        t_s, frame, type_mask, pos, vel, acc, (yaw, yaw_rate, yaw_now_rad), pos_now_local_m
    )


def _rotate(x: float, y: float, yaw: float) -> tuple[float, float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return c * x - s * y, s * x + c * y


def _yaw_fields(sp: Setpoint, type_mask: int, yaw: float, yaw_rate: float) -> None:
    if not type_mask & IGNORE_YAW and _finite(yaw):
        sp.yaw_rad = math.remainder(yaw, 2.0 * math.pi)
    if not type_mask & IGNORE_YAW_RATE and not math.isnan(yaw_rate):
        sp.yaw_rate_rad_s = _clamp(yaw_rate, YAW_RATE_LIMIT_RAD_S, sp)


def _check_position(p: float) -> float:
    if not abs(p) <= POSITION_LIMIT_M:
        raise SetpointError(f"position {p:g} m is beyond {POSITION_LIMIT_M:g} m")
    return p


def _parse_px4(  # noqa: PLR0917 - the message's fields, in its order
    t_s: float,
    frame: int,
    mask: int,
    pos: tuple[float, float, float],
    vel: tuple[float, float, float],
    acc: tuple[float, float, float],
    yaw3: tuple[float, float, float],
) -> Setpoint:
    yaw, yaw_rate, yaw_now = yaw3
    if frame not in PX4_FRAMES:
        raise SetpointError(f"coordinate frame {frame} unsupported")
    if mask & FORCE_SET:
        raise SetpointError("force setpoints unsupported")
    sp = Setpoint(t_s)
    lim = SETPOINT_LIMIT

    def used(bit: int, value: float) -> bool:
        return not mask & bit and not math.isnan(value)

    px, py = used(IGNORE_PX, pos[0]), used(IGNORE_PY, pos[1])
    vx, vy = used(IGNORE_VX, vel[0]), used(IGNORE_VY, vel[1])
    ax, ay = used(IGNORE_AX, acc[0]), used(IGNORE_AY, acc[1])
    if px != py or vx != vy or ax != ay:
        raise SetpointError("x and y must be set together")
    body = frame == mavlink.MAV_FRAME_BODY_NED
    if px:
        if body:
            raise SetpointError("position in MAV_FRAME_BODY_NED unsupported")
        sp.pos_ne_m = (_check_position(pos[0]), _check_position(pos[1]))
    if vx:
        v = (_clamp(vel[0], lim, sp), _clamp(vel[1], lim, sp))
        sp.vel_ne_m_s = _rotate(v[0], v[1], yaw_now) if body else v
    if ax and not px and not vx:
        a = (_clamp(acc[0], lim, sp), _clamp(acc[1], lim, sp))
        sp.acc_ne_m_s2 = _rotate(a[0], a[1], yaw_now) if body else a
    if used(IGNORE_PZ, pos[2]):
        if body:
            raise SetpointError("position in MAV_FRAME_BODY_NED unsupported")
        sp.pos_d_m = _check_position(pos[2])
    if used(IGNORE_VZ, vel[2]):
        sp.vel_d_m_s = _clamp(vel[2], lim, sp)
    if used(IGNORE_AZ, acc[2]) and sp.pos_d_m is None and sp.vel_d_m_s is None:
        sp.acc_d_m_s2 = _clamp(acc[2], lim, sp)
    if (
        sp.pos_ne_m is None
        and sp.vel_ne_m_s is None
        and sp.acc_ne_m_s2 is None
        and sp.pos_d_m is None
        and sp.vel_d_m_s is None
        and sp.acc_d_m_s2 is None
    ):
        raise SetpointError("no axis is controlled")
    _yaw_fields(sp, mask, yaw, yaw_rate)
    return sp


def _parse_ardupilot(  # noqa: PLR0917 - the message's fields, in its order
    t_s: float,
    frame: int,
    mask: int,
    pos: tuple[float, float, float],
    vel: tuple[float, float, float],
    acc: tuple[float, float, float],
    yaw3: tuple[float, float, float],
    pos_now: tuple[float, float, float],
) -> Setpoint:
    yaw, yaw_rate, yaw_now = yaw3
    if frame not in ARDUPILOT_FRAMES:
        raise SetpointError(f"coordinate frame {frame} unsupported")
    sp = Setpoint(t_s)
    lim = SETPOINT_LIMIT
    pos_ignore = bool(mask & (IGNORE_PX | IGNORE_PY | IGNORE_PZ))
    vel_ignore = bool(mask & (IGNORE_VX | IGNORE_VY | IGNORE_VZ))
    acc_ignore = bool(mask & (IGNORE_AX | IGNORE_AY | IGNORE_AZ)) or bool(mask & FORCE_SET)
    body = frame in (mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED)
    offset = frame != mavlink.MAV_FRAME_LOCAL_NED
    if not pos_ignore:
        if not all(_finite(p) for p in pos):
            raise SetpointError("position must be finite")
        x, y, z = pos
        if body:
            x, y = _rotate(x, y, yaw_now)
        if offset:
            x, y, z = x + pos_now[0], y + pos_now[1], z + pos_now[2]
        sp.pos_ne_m = (_check_position(x), _check_position(y))
        sp.pos_d_m = _check_position(z)
    if not vel_ignore:
        if any(math.isnan(v) for v in vel):
            raise SetpointError("velocity must not be NaN")
        v3 = [_clamp(v, lim, sp) for v in vel]
        vn, ve = _rotate(v3[0], v3[1], yaw_now) if body else (v3[0], v3[1])
        sp.vel_ne_m_s = (vn, ve)
        sp.vel_d_m_s = v3[2]
    if not acc_ignore and pos_ignore:
        if any(math.isnan(a) for a in acc):
            raise SetpointError("acceleration must not be NaN")
        a3 = [_clamp(a, lim, sp) for a in acc]
        an, ae = _rotate(a3[0], a3[1], yaw_now) if body else (a3[0], a3[1])
        sp.acc_ne_m_s2 = (an, ae)
        sp.acc_d_m_s2 = a3[2]
    if sp.pos_ne_m is None and sp.vel_ne_m_s is None and sp.acc_ne_m_s2 is None:
        raise SetpointError("type_mask leaves no complete position, velocity or acceleration")
    _yaw_fields(sp, mask, yaw, yaw_rate)
    return sp
