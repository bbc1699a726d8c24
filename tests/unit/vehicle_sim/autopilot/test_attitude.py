"""SET_ATTITUDE_TARGET, sans I/O: PX4's offboard attitude and body-rate control and ArduCopter's
GUIDED angle control, flown through the paper's vehicle model (vehicle_sim/autopilot/
attitude.py), on simulated time only."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.modes import AutopilotKind, CopterMode, PX4Mode
from vehicle_sim.autopilot.attitude import euler_of
from vehicle_sim.loopback import LoopbackGcs
from vehicle_sim.world import World, WorldConfig

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
OFFBOARD = mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD
RATES_IGNORED = 7  # MAVSDK's set_attitude: the quaternion and thrust only
ATTITUDE_IGNORED = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
THROTTLE_IGNORED = mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
HOVER = 0.5  # 1 / the model's thrust-to-weight ratio (2)


def make(kind: AutopilotKind = AutopilotKind.PX4) -> LoopbackGcs:
    cfg = WorldConfig(personality=kind, channel_count=1)
    return LoopbackGcs(World(np.array([[0.0, 0.0]]), cfg, log=lambda _t: None))


def quaternion(roll_deg: float, pitch_deg: float, yaw_deg: float) -> list[float]:
    r, p, y = (math.radians(v) / 2.0 for v in (roll_deg, pitch_deg, yaw_deg))
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y),
                              math.sin(y))
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


def attitude(g: LoopbackGcs, *, roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0,
             thrust: float = HOVER, mask: int = RATES_IGNORED,
             rates: tuple[float, float, float] = (0.0, 0.0, 0.0),
             q: list[float] | None = None) -> None:
    g.send(1, mavlink.MAVLink_set_attitude_target_message(
        int(g.world.time_s * 1000), 1, 1, mask, q or quaternion(roll, pitch, yaw), *rates,
        thrust))


def fly(g: LoopbackGcs, seconds: float, **target: float) -> None:
    """Stream one attitude target at 50 Hz (every tick) for `seconds` of simulated time."""
    g.run(seconds, each_tick=lambda: attitude(g, **target))


def roll_pitch_deg(g: LoopbackGcs) -> tuple[float, float]:
    a = g.latest[(1, "ATTITUDE")]
    return math.degrees(a.roll), math.degrees(a.pitch)


def up_m(g: LoopbackGcs) -> float:
    return float(-g.latest[(1, "LOCAL_POSITION_NED")].z)


def px4_airborne(g: LoopbackGcs) -> None:
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert g.command(1, mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == ACCEPTED
    g.run(5.0)
    assert g.autopilot(1).mode is PX4Mode.HOLD


def test_the_quaternion_is_read_as_zyx_euler_angles() -> None:
    roll, pitch, yaw = euler_of(tuple(quaternion(10.0, -20.0, 135.0)))  # type: ignore[arg-type]
    assert math.degrees(roll) == pytest.approx(10.0)
    assert math.degrees(pitch) == pytest.approx(-20.0)
    assert math.degrees(yaw) == pytest.approx(135.0)


# --- PX4 offboard ---------------------------------------------------------------------------
def test_px4_offboard_needs_an_attitude_stream_and_arms_in_it_on_the_ground() -> None:
    g = make()
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert g.set_mode_px4(1, OFFBOARD) == DENIED  # no setpoint yet
    attitude(g, thrust=0.0)  # MAVSDK's offboard_attitude example: level, no thrust
    assert g.set_mode_px4(1, OFFBOARD) == ACCEPTED
    fly(g, 1.0, thrust=0.0)
    assert g.autopilot(1).mode is PX4Mode.OFFBOARD and g.autopilot(1).landed
    fly(g, 2.0, roll=5.0, thrust=0.6)  # then it takes off, tilted
    assert up_m(g) > 0.5
    assert not g.autopilot(1).landed


def test_px4_follows_roll_and_pitch_and_the_thrust_climbs_or_holds() -> None:
    g = make()
    px4_airborne(g)
    attitude(g)
    assert g.set_mode_px4(1, OFFBOARD) == ACCEPTED
    z0 = up_m(g)
    fly(g, 2.0)  # level at hover thrust: no climb, no sink
    assert up_m(g) == pytest.approx(z0, abs=0.15)
    fly(g, 1.5, roll=6.0)
    roll, pitch = roll_pitch_deg(g)
    assert roll == pytest.approx(6.0, abs=0.6) and abs(pitch) < 0.6
    assert g.latest[(1, "LOCAL_POSITION_NED")].vy > 0.5  # rolled right: east, at yaw 0
    fly(g, 1.5, pitch=-6.0)
    roll, pitch = roll_pitch_deg(g)
    assert pitch == pytest.approx(-6.0, abs=0.6) and abs(roll) < 0.6
    assert g.latest[(1, "LOCAL_POSITION_NED")].vx > 0.3  # nose down: north
    z1 = up_m(g)
    fly(g, 2.0, thrust=0.6)  # above hover: climbs, faster and faster
    assert up_m(g) > z1 + 1.5
    assert g.latest[(1, "LOCAL_POSITION_NED")].vz < -1.5
    assert g.autopilot(1).mode is PX4Mode.OFFBOARD


def test_px4_yaw_of_the_quaternion_is_held() -> None:
    g = make()
    px4_airborne(g)
    attitude(g, yaw=90.0)
    assert g.set_mode_px4(1, OFFBOARD) == ACCEPTED
    fly(g, 4.0, yaw=90.0)
    assert math.degrees(g.latest[(1, "ATTITUDE")].yaw) == pytest.approx(90.0, abs=2.0)


def test_a_large_tilt_is_held_at_the_velocity_loop_limit_and_offered_as_a_reference() -> None:
    """Through eq. 16, which saturates at u_max: about atan(1.7 / 9.81) = 9.8 degrees. The
    whole target goes to the model as an attitude reference too (Control.att_ref_rad, with
    the thrust in N); a model whose attitude loop takes it flies the 30 degrees."""
    g = make()
    px4_airborne(g)
    attitude(g)
    assert g.set_mode_px4(1, OFFBOARD) == ACCEPTED
    fly(g, 2.0, roll=30.0, thrust=0.6)
    c = g.autopilot(1).control
    assert c.att_ref_rad is not None
    assert math.degrees(c.att_ref_rad[0]) == pytest.approx(30.0)
    assert c.thrust_ref_n == pytest.approx(0.6 * 2.0 * 1.3 * 9.81)
    roll, _pitch = roll_pitch_deg(g)
    limit = math.degrees(math.atan(1.7 / 9.81))
    assert 0.8 * limit < roll < 1.1 * limit or roll == pytest.approx(30.0, abs=1.5)
    attitude(g, thrust=0.5)
    g.set_mode_px4(1, 4, 3)  # Hold: no reference any more
    g.run(0.1)
    assert g.autopilot(1).control.att_ref_rad is None


def test_px4_body_rates_without_an_attitude_turn_the_vehicle() -> None:
    g = make()
    px4_airborne(g)
    attitude(g, mask=ATTITUDE_IGNORED)
    assert g.set_mode_px4(1, OFFBOARD) == ACCEPTED
    fly(g, 0.5, mask=ATTITUDE_IGNORED, rates=(0.1, 0.0, 0.0))  # 0.1 rad/s for 0.5 s
    fly(g, 0.5, mask=ATTITUDE_IGNORED)  # then no rate: it stays tilted
    roll, _pitch = roll_pitch_deg(g)
    assert roll == pytest.approx(math.degrees(0.05), abs=0.8)
    fly(g, 1.0, mask=ATTITUDE_IGNORED, rates=(0.0, 0.0, 0.5))  # yaw rate, 0.5 rad
    fly(g, 4.0, mask=ATTITUDE_IGNORED)  # (the model's yaw PD overshoots, then settles)
    assert math.degrees(g.latest[(1, "ATTITUDE")].yaw) == pytest.approx(28.6, abs=2.0)


def test_px4_ignored_thrust_is_zero_thrust() -> None:
    g = make()
    px4_airborne(g)
    attitude(g)
    assert g.set_mode_px4(1, OFFBOARD) == ACCEPTED
    fly(g, 0.6, mask=RATES_IGNORED | THROTTLE_IGNORED)
    assert g.latest[(1, "LOCAL_POSITION_NED")].vz > 1.0  # falling


def test_px4_a_target_with_neither_attitude_nor_rates_is_no_offboard_signal() -> None:
    g = make()
    px4_airborne(g)
    attitude(g, mask=ATTITUDE_IGNORED | RATES_IGNORED)
    assert g.set_mode_px4(1, OFFBOARD) == DENIED
    assert g.autopilot(1).setpoint_rejects == 1


def test_px4_attitude_stream_loss_falls_back_per_com_obl_rc_act() -> None:
    g = make()
    px4_airborne(g)
    attitude(g)
    assert g.set_mode_px4(1, OFFBOARD) == ACCEPTED
    fly(g, 1.0, roll=4.0)
    g.run(0.9)  # COM_OF_LOSS_T = 1 s
    assert g.autopilot(1).mode is PX4Mode.OFFBOARD
    g.run(0.3)
    assert g.autopilot(1).mode is PX4Mode.HOLD
    assert any("offboard signal lost" in t for t in g.statustexts(1))
    g.run(3.0)  # Hold brakes and holds: level again
    assert abs(roll_pitch_deg(g)[0]) < 0.5


def test_autopilot_version_says_set_attitude_target() -> None:
    g = make()
    g.command(1, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    caps = g.latest[(1, "AUTOPILOT_VERSION")].capabilities
    assert caps & mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET


# --- ArduCopter GUIDED ----------------------------------------------------------------------
def copter_guided_airborne(g: LoopbackGcs, alt: float = 5.0) -> None:
    mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert g.command(1, mavlink.MAV_CMD_DO_SET_MODE, mode, int(CopterMode.GUIDED)) == ACCEPTED
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert g.command(1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt) == ACCEPTED
    g.run(alt / 2.5 + 3.0)


def test_copter_angle_control_thrust_is_a_climb_rate() -> None:
    g = make(AutopilotKind.ARDUPILOT)
    copter_guided_airborne(g)
    z0 = up_m(g)
    fly(g, 2.0, roll=6.0)  # 0.5: hold the altitude, tilted
    assert roll_pitch_deg(g)[0] == pytest.approx(6.0, abs=0.6)
    assert up_m(g) == pytest.approx(z0, abs=0.2)
    fly(g, 3.5, thrust=1.0)  # climb at WPNAV_SPEED_UP (2.5 m/s), once settled
    assert g.latest[(1, "LOCAL_POSITION_NED")].vz == pytest.approx(-2.5, abs=0.1)
    fly(g, 3.5, thrust=0.25)  # halfway down: half WPNAV_SPEED_DN (0.75 m/s)
    assert g.latest[(1, "LOCAL_POSITION_NED")].vz == pytest.approx(0.75, abs=0.15)
    assert g.autopilot(1).mode is CopterMode.GUIDED


def test_copter_guid_options_bit_3_reads_thrust_as_thrust() -> None:
    g = make(AutopilotKind.ARDUPILOT)
    g.send(1, mavlink.MAVLink_param_set_message(1, 1, b"GUID_OPTIONS", 8.0,
                                                mavlink.MAV_PARAM_TYPE_INT32))
    copter_guided_airborne(g)
    z0 = up_m(g)
    fly(g, 2.0, thrust=0.6)
    assert up_m(g) > z0 + 1.5  # accelerating up, not a 0.5 m/s climb


def test_copter_angle_control_times_out_to_level_and_holds_altitude() -> None:
    g = make(AutopilotKind.ARDUPILOT)
    copter_guided_airborne(g)
    fly(g, 1.5, roll=6.0, thrust=0.7)
    g.run(2.5)  # GUID_TIMEOUT = 3 s: still the last target
    assert roll_pitch_deg(g)[0] > 4.0
    g.run(2.0)
    assert abs(roll_pitch_deg(g)[0]) < 0.5
    z = up_m(g)
    g.run(2.0)
    assert up_m(g) == pytest.approx(z, abs=0.1)
    assert g.autopilot(1).mode is CopterMode.GUIDED


@pytest.mark.parametrize("kwargs", [
    {"mask": RATES_IGNORED | THROTTLE_IGNORED},  # the thrust is not defined
    {"q": [0.9, 0.0, 0.0, 0.0]},  # not of unit length
    {"mask": 0b110},  # the roll rate only
])
def test_copter_ill_defined_targets_stop_the_vehicle(kwargs: dict[str, object]) -> None:
    g = make(AutopilotKind.ARDUPILOT)
    copter_guided_airborne(g)
    fly(g, 1.0, roll=6.0)
    attitude(g, **kwargs)  # type: ignore[arg-type]
    assert g.autopilot(1).setpoint is None  # GUIDED re-initialised: stopping where it can
    g.run(3.0)
    assert abs(roll_pitch_deg(g)[0]) < 0.5


def test_copter_reads_attitude_targets_in_guided_only() -> None:
    g = make(AutopilotKind.ARDUPILOT)
    copter_guided_airborne(g)
    mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert g.command(1, mavlink.MAV_CMD_DO_SET_MODE, mode, int(CopterMode.LOITER)) == ACCEPTED
    fly(g, 1.0, roll=6.0)
    assert g.autopilot(1).setpoint is None
    assert abs(roll_pitch_deg(g)[0]) < 0.5


def test_param_set_of_guid_options_is_an_int() -> None:
    g = make(AutopilotKind.ARDUPILOT)
    g.send(1, mavlink.MAVLink_param_request_read_message(1, 1, b"GUID_OPTIONS", -1))
    pv = g.latest[(1, "PARAM_VALUE")]
    assert pv.param_type == mavlink.MAV_PARAM_TYPE_INT32 and pv.param_value == 0.0
