"""MAV_CMD_INJECT_FAILURE (MAVSDK's failure.inject), as PX4 SITL answers and implements it,
and what each injected failure does to the vehicle.

PX4: MAVLink's receiver answers DENIED while SYS_FAILURE_EN is 0 (mavlink_receiver.cpp);
otherwise the module that owns the unit answers (param1 FAILURE_UNIT, param2 FAILURE_TYPE,
param3 instance, 0 = all):
- GPS (4), SimulatorMavlink's rules: OFF stops the receiver's data, OK restores it;
- battery (100), BatterySimulator's: OFF forces the battery empty, OK restores it, instance 0
  only (another instance: UNSUPPORTED);
- motor (101), commander's FailureInjector: OFF stops motor `instance` (0: all), OK restores
  it; the stop takes effect only with CA_FAILURE_MODE >= 1, as in PX4's control allocator;
- MAVLink signal (105): OFF silences the vehicle's channels (nothing sent, nothing read but
  the INJECT_FAILURE that restores it), OK restores them. PX4 itself has no module for this
  unit (its `failure mavlink_signal` goes unanswered); link-sim does what its docs describe.
Any other unit or type: UNSUPPORTED (PX4 answers some of them in Gazebo SITL and leaves others
unanswered). ArduCopter has no MAV_CMD_INJECT_FAILURE (its faults are SIM_* parameters):
UNSUPPORTED.

The effects (docs/mavlink.md): without GPS, GPS_RAW_INT reports no fix, SYS_STATUS's GPS
health bit is cleared and arming is refused; after EKF2_NOAID_TOUT of dead reckoning the
position estimate is invalid and PX4's failsafe descends (px4_failsafe.py). An empty battery
reads 0 % in SYS_STATUS and BATTERY_STATUS (PX4's low-battery failsafe follows). A stopped
motor: a quadrotor without one of its four motors cannot balance eq. 9's torques, so the
vehicle model gets no thrust and no torque at all (it falls as an uncontrolled quadrotor
does) while the autopilot still believes itself armed and flying.

The vehicle's failures and failsafe memory are `state.Failures`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.command_types import Command, Result

if TYPE_CHECKING:
    from vehicle_sim.autopilot.personality import Vehicle

GPS = mavlink.FAILURE_UNIT_SENSOR_GPS
BATTERY = mavlink.FAILURE_UNIT_SYSTEM_BATTERY
MOTOR = mavlink.FAILURE_UNIT_SYSTEM_MOTOR
MAVLINK_SIGNAL = mavlink.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL
OK = mavlink.FAILURE_TYPE_OK
OFF = mavlink.FAILURE_TYPE_OFF
#: PX4's FailureInjector loops over esc_status' CONNECTED_ESC_MAX motors; a quadrotor has 4.
MOTOR_SLOTS = 8
MOTORS = 4


def px4_inject(ap: Vehicle, cmd: Command) -> Result:
    """MAV_CMD_INJECT_FAILURE on PX4 (the module docstring's rules)."""
    if int(ap.params.get("SYS_FAILURE_EN")) == 0:
        return Result.DENIED
    unit_f, type_f, instance_f = cmd.params[0], cmd.params[1], cmd.params[2]
    if not all(math.isfinite(v) for v in (unit_f, type_f, instance_f)):
        return Result.UNSUPPORTED
    unit, kind, instance = round(unit_f), round(type_f), round(instance_f)
    handler = UNITS.get(unit)
    if handler is None or kind not in (OK, OFF):
        return Result.UNSUPPORTED
    return handler(ap, kind == OFF, instance)


def _gps(ap: Vehicle, off: bool, instance: int) -> Result:
    f = ap.failures
    if not off:
        f.gps_off_since_s = None
    elif f.gps_off_since_s is None:
        f.gps_off_since_s = ap.t_s
    return Result.ACCEPTED


def _battery(ap: Vehicle, off: bool, instance: int) -> Result:
    if instance != 0:
        return Result.UNSUPPORTED
    ap.failures.battery_empty = off
    return Result.ACCEPTED


def _motor(ap: Vehicle, off: bool, instance: int) -> Result:
    if not 0 <= instance <= MOTOR_SLOTS:
        return Result.UNSUPPORTED
    f = ap.failures
    bits = (1 << MOTOR_SLOTS) - 1 if instance == 0 else 1 << (instance - 1)
    f.motor_stop_mask = f.motor_stop_mask | bits if off else f.motor_stop_mask & ~bits
    return Result.ACCEPTED


def _mavlink_signal(ap: Vehicle, off: bool, instance: int) -> Result:
    f = ap.failures
    if off:
        f.link_cut_pending = True
    else:
        f.link_off = f.link_cut_pending = False
    return Result.ACCEPTED


#: The failure units link-sim simulates, each with its handler (FAILURE_TYPE OK or OFF).
UNITS: Mapping[int, Callable[[Vehicle, bool, int], Result]] = {
    GPS: _gps,
    BATTERY: _battery,
    MOTOR: _motor,
    MAVLINK_SIGNAL: _mavlink_signal,
}


def restores_link(ap: Vehicle, msg: Any) -> bool:
    """The one message a silenced vehicle still reads: INJECT_FAILURE MAVLink signal OK."""
    if msg.get_type() not in ("COMMAND_LONG", "COMMAND_INT"):
        return False
    return bool(msg.command == mavlink.MAV_CMD_INJECT_FAILURE
                and round(msg.param1) == MAVLINK_SIGNAL and round(msg.param2) == OK
                and msg.target_system in (0, ap.sysid))


def motors_stopped(ap: Vehicle) -> bool:
    """Whether a stopped motor leaves the vehicle without thrust (with PX4, only when
    CA_FAILURE_MODE >= 1; a personality without that parameter always applies it)."""
    f = ap.failures
    if not f.motor_stop_mask & ((1 << MOTORS) - 1):
        return False
    return ap.params.spec("CA_FAILURE_MODE") is None or int(
        ap.params.get("CA_FAILURE_MODE")) >= 1


def battery_pct(ap: Vehicle) -> float:
    """The state of charge the vehicle reports (an injected empty battery reads 0 %)."""
    return ap.failures.reported_pct(ap.battery_pct)
