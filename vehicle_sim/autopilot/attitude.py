"""SET_ATTITUDE_TARGET: PX4's offboard attitude (and body-rate) control, ArduCopter's GUIDED
angle control, and how either is flown through the paper's vehicle model.

How the message is read is each firmware's rule:
- PX4 (mavlink_receiver's handle_message_set_attitude_target): the quaternion unless
  ATTITUDE_IGNORE, the body rates when roll and pitch rates are both set; either one keeps
  the offboard signal alive (the message counts in any mode, it is followed in Offboard).
  Collective thrust 0..1; THROTTLE_IGNORE means zero thrust, as PX4's zeroed setpoint does
  (the thrust_body extension and its THRUST_BODY_SET bit are not in pymavlink's dialect here,
  so `thrust` is read). Attitude wins over rates when both are set.
- ArduCopter (GCS_MAVLink_Copter.cpp, mode_guided.cpp): GUIDED only; an ignored thrust, a
  quaternion that is not of unit length, or body rates set for some axes only stop the
  vehicle (guided init); thrust is a climb rate (0.5 holds, 1 climbs at WPNAV_SPEED_UP,
  0 descends at WPNAV_SPEED_DN) unless GUID_OPTIONS bit 3 makes it thrust. After
  GUID_TIMEOUT without a new one the vehicle levels and holds its altitude, still in
  angle control.

Flying it: the paper's model (vehicle_sim/dynamics) closes its attitude loop (eq. 19-20) on
the roll and pitch that eq. 2-8 derive from the acceleration its velocity loop (eq. 16)
asks for. An attitude and a thrust are an acceleration (eq. 2-3: a = g + R(phi, theta, psi)
(0, 0, -T) / m, at the vehicle's heading), so the velocity command v + a / Kv (and the climb
rate v_d + a_d / Kv_alt, no altitude hold) makes the model fly that attitude and thrust,
with a half-tick lead for the velocity the tick itself changes. Eq. 16 saturates at u_max
(LNK_U_MAX, 1.7 m/s^2), so the horizontal acceleration, and the tilt with it, is limited to
about atan(u_max / g) = 10 degrees; the vertical one to LNK_VACC_MAX. A thrust of
1 / LNK thrust-to-weight (0.5, PX4's MPC_THR_HOVER) hovers. The target also goes to the
vehicle model as an attitude reference (`Control.att_ref_rad`, `thrust_ref_n`), for a model
whose attitude loop takes one directly and so flies any tilt.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.setpoint import AttitudeTarget, Setpoint, SetpointError

if TYPE_CHECKING:
    from collections.abc import Callable

    from vehicle_sim.autopilot.params import ParamStore
    from vehicle_sim.autopilot.state import Control, VehicleState

IGNORE_ROLL_RATE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
IGNORE_PITCH_RATE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
IGNORE_YAW_RATE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
IGNORE_THROTTLE = mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
IGNORE_ATTITUDE = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
IGNORE_RATES = IGNORE_ROLL_RATE | IGNORE_PITCH_RATE | IGNORE_YAW_RATE
#: ArduPilot's Quaternion::is_unit_length tolerance.
UNIT_LENGTH_TOLERANCE = 1e-3
#: GUID_OPTIONS bit: SetAttitudeTarget interprets thrust as thrust.
GUID_THRUST_AS_THRUST = 1 << 3
#: Body rates (rad/s) beyond this are clamped; tilts integrated from rates stop here (rad).
RATE_LIMIT_RAD_S = 10.0
TILT_LIMIT_RAD = math.radians(80.0)

Vec3 = tuple[float, float, float]


def euler_of(q: tuple[float, float, float, float]) -> Vec3:
    """ZYX Euler angles (roll, pitch, yaw) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def _quaternion(msg: Any) -> tuple[float, float, float, float]:
    q = tuple(float(v) for v in msg.q)
    if len(q) != 4 or not all(math.isfinite(v) for v in q):
        raise SetpointError("attitude quaternion must be finite")
    return q[0], q[1], q[2], q[3]


def _rates(msg: Any) -> Vec3:
    r = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate)
    if not all(math.isfinite(v) for v in r):
        raise SetpointError("body rates must be finite")
    lim = RATE_LIMIT_RAD_S
    return (max(-lim, min(lim, r[0])), max(-lim, min(lim, r[1])), max(-lim, min(lim, r[2])))


def px4_attitude(msg: Any, t_s: float) -> Setpoint:
    """PX4's reading of SET_ATTITUDE_TARGET; SetpointError when it is no offboard signal."""
    mask = int(msg.type_mask)
    attitude = not mask & IGNORE_ATTITUDE
    rates = not mask & IGNORE_ROLL_RATE and not mask & IGNORE_PITCH_RATE
    if not attitude and not rates:
        raise SetpointError("neither attitude nor body rates")
    # an ignored thrust: PX4 publishes its zero-initialised thrust
    thrust = 0.0 if mask & IGNORE_THROTTLE else float(msg.thrust)
    if not math.isfinite(thrust):
        raise SetpointError("thrust must be finite")
    thrust = max(0.0, min(1.0, thrust))
    if attitude:
        q = _quaternion(msg)
        norm = math.sqrt(sum(v * v for v in q))
        if norm < 1e-6:
            raise SetpointError("attitude quaternion is zero")
        euler = euler_of((q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm))
        target = AttitudeTarget(euler, thrust=thrust)
    else:
        p, q_, r = _rates(msg)
        target = AttitudeTarget(None, (p, q_, 0.0 if mask & IGNORE_YAW_RATE else r), thrust)
    return Setpoint(t_s, attitude=target)


def copter_attitude(msg: Any, t_s: float, params: ParamStore) -> Setpoint:
    """ArduCopter's reading (GUIDED); SetpointError where it re-initialises GUIDED (stops)."""
    mask = int(msg.type_mask)
    if mask & IGNORE_THROTTLE:
        raise SetpointError("thrust ignored")
    euler: Vec3 | None = None
    if not mask & IGNORE_ATTITUDE:
        q = _quaternion(msg)
        if abs(math.sqrt(sum(v * v for v in q)) - 1.0) > UNIT_LENGTH_TOLERANCE:
            raise SetpointError("attitude quaternion is not of unit length")
        euler = euler_of(q)
    ignored = mask & IGNORE_RATES
    rates: Vec3 = (0.0, 0.0, 0.0)
    if ignored == 0:
        rates = _rates(msg)
    elif ignored != IGNORE_RATES:
        raise SetpointError("body rates set for some axes only")
    thrust_in = float(msg.thrust)
    if not math.isfinite(thrust_in):
        raise SetpointError("thrust must be finite")
    if int(params.get("GUID_OPTIONS")) & GUID_THRUST_AS_THRUST:
        return Setpoint(t_s, attitude=AttitudeTarget(euler, rates,
                                                     max(0.0, min(1.0, thrust_in))))
    t = max(0.0, min(1.0, thrust_in))
    if t > 0.5:
        climb = (t - 0.5) * 2.0 * params.get("WPNAV_SPEED_UP") / 100.0
    else:
        climb = -(0.5 - t) * 2.0 * params.get("WPNAV_SPEED_DN") / 100.0
    return Setpoint(t_s, attitude=AttitudeTarget(euler, rates, None, climb))


def level(yaw_rad: float) -> AttitudeTarget:
    """ArduCopter's GUID_TIMEOUT: level at the yaw held, no rates, no climb."""
    return AttitudeTarget((0.0, 0.0, yaw_rad))


class AttitudeFlight:
    """Flies attitude targets through the model's velocity loop; keeps the reference a
    body-rate target integrates and the altitude a climb-rate target integrates."""

    def __init__(self, model_param: Callable[[str], float]) -> None:
        self._model_param = model_param
        self.reference_rad: list[float] | None = None  # roll, pitch, yaw flown
        self.down_sp_m: float | None = None

    def reset(self) -> None:
        self.reference_rad = None
        self.down_sp_m = None

    def fly(self, c: Control, target: AttitudeTarget, s: VehicleState, dt: float,
            landed: bool) -> float:
        """Set the model's commands for one tick; the yaw to hold (returned)."""
        roll, pitch, yaw = self._reference(target, s, dt)
        mp = self._model_param
        g = mp("gravity_m_s2")
        sf, cf = math.sin(roll), math.cos(roll)
        st, ct = math.sin(pitch), math.cos(pitch)
        heading = s.att_rad[2]
        sp, cp = math.sin(heading), math.cos(heading)
        if target.thrust is not None:
            t_over_m = target.thrust * mp("max_thrust_to_weight") * g
        else:  # a climb rate: the thrust that holds the altitude at this tilt
            t_over_m = g / max(cf * ct, 0.2)
        a_n = -t_over_m * (cf * st * cp + sf * sp)
        a_e = -t_over_m * (cf * st * sp - sf * cp)
        lead = 1.0 / max(mp("kv_1_s"), 1e-6) + 0.5 * dt
        v = s.vel_ned_m_s
        c.vel_ne_m_s[0] = v[0] + a_n * lead
        c.vel_ne_m_s[1] = v[1] + a_e * lead
        if target.thrust is not None:
            a_d = g - t_over_m * cf * ct
            c.down_m = math.nan
            c.vel_d_m_s = v[2] + a_d * (1.0 / max(mp("kv_alt_1_s"), 1e-6) + 0.5 * dt)
            self.down_sp_m = None
        else:
            down = s.pos_ned_m[2] if self.down_sp_m is None else self.down_sp_m
            down -= target.climb_m_s * dt
            if landed and target.climb_m_s <= 0.0:
                down = s.pos_ned_m[2]
            self.down_sp_m = down
            c.down_m = down
            c.vel_d_m_s = -target.climb_m_s
        on_ground = landed and c.vel_d_m_s >= -0.05 and (math.isnan(c.down_m)
                                                          or c.down_m >= s.pos_ned_m[2] - 0.05)
        if on_ground:
            c.vel_ne_m_s[0] = c.vel_ne_m_s[1] = 0.0  # on the ground: no sliding
        else:  # the same target as a reference for a model that takes one (Control)
            c.att_ref_rad = (roll, pitch)
            c.thrust_ref_n = (t_over_m * mp("mass_kg") if target.thrust is not None
                              else math.nan)
        return yaw

    def _reference(self, target: AttitudeTarget, s: VehicleState, dt: float) -> Vec3:
        if target.euler_rad is not None:
            self.reference_rad = list(target.euler_rad)
            return target.euler_rad
        ref = self.reference_rad if self.reference_rad is not None else list(s.att_rad)
        p, q, r = target.rates_rad_s
        ref[0] = max(-TILT_LIMIT_RAD, min(TILT_LIMIT_RAD, ref[0] + p * dt))
        ref[1] = max(-TILT_LIMIT_RAD, min(TILT_LIMIT_RAD, ref[1] + q * dt))
        ref[2] = math.remainder(ref[2] + r * dt, 2.0 * math.pi)
        self.reference_rad = ref
        return ref[0], ref[1], ref[2]
