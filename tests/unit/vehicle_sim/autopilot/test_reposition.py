"""MAV_CMD_DO_REPOSITION (reposition.py), sans I/O: PX4's Hold-and-fly-there (speed, NaN
fields, flags, yaw, on the ground) and ArduCopter's GUIDED "fly here", by DO_REPOSITION and by
MAVProxy's MISSION_ITEM_INT with current = 2."""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.modes import AutopilotKind, CopterMode, PX4Mode
from tests.unit.vehicle_sim.autopilot.test_mission import LAT, LON, make, upload, wp
from vehicle_sim.loopback import LoopbackGcs

M = mavlink
ACCEPTED, DENIED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED
REPOSITION = M.MAV_CMD_DO_REPOSITION
NAN = math.nan
HOME_ALT = 488.0
DEG_PER_M = 1.0 / 111_200.0


def command_int(g: LoopbackGcs, command: int, *params: float, x: int = 0, y: int = 0,
                z: float = NAN, frame: int = M.MAV_FRAME_GLOBAL_INT) -> int:
    p = [*params, 0.0, 0.0, 0.0, 0.0][:4]
    start = len(g.received)
    g.send(1, M.MAVLink_command_int_message(1, 1, frame, command, 0, 0, *p, x, y, z))
    acks = [r.msg for r in g.received[start:] if r.msg.get_type() == "COMMAND_ACK"]
    return int(acks[-1].result)


def goto(g: LoopbackGcs, north_m: float, alt_m: float, *, speed: float = -1.0, flags: float = 1,
         yaw: float = NAN, frame: int = M.MAV_FRAME_GLOBAL_INT) -> int:
    """DO_REPOSITION as MAVSDK's goto_location sends it (alt AMSL in GLOBAL_INT)."""
    return command_int(g, REPOSITION, speed, flags, 0, yaw,
                       x=round((LAT + north_m * DEG_PER_M) * 1e7), y=round(LON * 1e7),
                       z=alt_m, frame=frame)


def pos(g: LoopbackGcs) -> list[float]:
    return list(g.autopilot(1).state.pos_ned_m)


def px4_up(alt: float = 5.0) -> LoopbackGcs:
    g = make()
    assert g.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert g.command(1, M.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN,
                     HOME_ALT + alt) == ACCEPTED
    g.run(alt / 1.5 + 3.0)
    return g


def copter_up(alt: float = 5.0) -> LoopbackGcs:
    g = make(AutopilotKind.ARDUPILOT)
    assert g.command(1, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.GUIDED) == ACCEPTED
    assert g.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert g.command(1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt) == ACCEPTED
    g.run(alt / 2.5 + 3.0)
    return g


def top_speed(g: LoopbackGcs, seconds: float) -> float:
    v: list[float] = []
    g.run(seconds, lambda: v.append(math.hypot(*g.autopilot(1).state.vel_ned_m_s[:2])))
    return max(v)


# --- PX4 ------------------------------------------------------------------------------------
def test_px4_goes_to_the_place_at_the_cruise_speed_and_holds_there() -> None:
    g = px4_up()
    upload(g, [wp(0, -50.0, 5.0)])
    assert g.set_mode_px4(1, PX4Mode.MISSION.main, PX4Mode.MISSION.sub) == ACCEPTED
    g.run(2.0)
    assert goto(g, 40.0, HOME_ALT + 12.0) == ACCEPTED
    ap = g.autopilot(1)
    assert ap.mode is PX4Mode.HOLD  # out of the mission
    assert 4.8 < top_speed(g, 14.0) < 5.3  # MPC_XY_CRUISE
    g.run(4.0)
    n, _, d = pos(g)
    assert abs(n - 40.0) < 0.5 and abs(d + 12.0) < 0.3


def test_px4_param1_is_the_ground_speed() -> None:
    g = px4_up()
    assert goto(g, 40.0, HOME_ALT + 5.0, speed=2.0) == ACCEPTED
    assert 1.8 < top_speed(g, 10.0) < 2.2


def test_px4_wants_exactly_the_change_mode_flag() -> None:
    g = px4_up()
    assert goto(g, 40.0, HOME_ALT + 5.0, flags=0) == M.MAV_RESULT_UNSUPPORTED
    assert goto(g, 40.0, HOME_ALT + 5.0, flags=3) == M.MAV_RESULT_UNSUPPORTED
    assert goto(g, 40.0, HOME_ALT + 5.0, flags=NAN) == M.MAV_RESULT_UNSUPPORTED


def test_px4_nan_position_changes_only_the_altitude_and_all_nan_stops() -> None:
    g = px4_up()
    ap = g.autopilot(1)
    here = pos(g)
    # COMMAND_LONG: NaN latitude/longitude = keep the position
    assert g.command(1, REPOSITION, -1, 1, 0, NAN, NAN, NAN, HOME_ALT + 9.0) == ACCEPTED
    g.run(5.0)
    n, e, d = pos(g)
    assert abs(n - here[0]) < 0.3 and abs(e - here[1]) < 0.3 and abs(d + 9.0) < 0.3
    # COMMAND_INT: INT32_MAX x/y is MAVLink's "no position"
    assert command_int(g, REPOSITION, -1, 1, 0, NAN, x=2**31 - 1, y=2**31 - 1,
                       z=HOME_ALT + 6.0) == ACCEPTED
    g.run(5.0)
    assert abs(pos(g)[2] + 6.0) < 0.3
    # all NaN while flying away: stop
    assert goto(g, 80.0, NAN) == ACCEPTED
    g.run(5.0)
    assert g.command(1, REPOSITION, -1, 1, 0, NAN, NAN, NAN, NAN) == ACCEPTED
    stopped = pos(g)[0]
    g.run(8.0)  # braking from 5 m/s at the model's 1 m/s^2 takes about 12 m
    assert pos(g)[0] - stopped < 14.0 and math.hypot(*ap.state.vel_ned_m_s[:2]) < 0.2


def test_px4_turns_to_param4_yaw() -> None:
    g = px4_up()
    assert goto(g, 10.0, HOME_ALT + 5.0, yaw=math.pi / 2) == ACCEPTED
    g.run(8.0)
    assert abs(math.remainder(g.autopilot(1).state.att_rad[2] - math.pi / 2, 2 * math.pi)) < 0.1


def test_px4_on_the_ground_takes_the_mode_not_the_place() -> None:
    g = make()
    assert goto(g, 20.0, HOME_ALT + 5.0) == ACCEPTED  # disarmed
    assert g.autopilot(1).mode is PX4Mode.HOLD
    assert g.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert goto(g, 20.0, HOME_ALT + 5.0) == ACCEPTED  # armed, landed
    g.run(3.0)
    assert abs(pos(g)[0]) < 0.05 and g.autopilot(1).landed


def test_a_nan_sent_as_an_integer_is_refused() -> None:
    g = px4_up()
    assert command_int(g, REPOSITION, -1, 1, 0, NAN, x=0x7FF80000, y=0x7FF80000) == DENIED


# --- ArduCopter -----------------------------------------------------------------------------
def test_ardupilot_flies_there_in_guided_with_the_frame_s_altitude() -> None:
    g = copter_up()
    rel = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert goto(g, 30.0, 12.0, frame=rel) == ACCEPTED
    g.run(20.0)
    n, _, d = pos(g)
    assert abs(n - 30.0) < 0.5 and abs(d + 12.0) < 0.3
    assert goto(g, 30.0, HOME_ALT + 7.0) == ACCEPTED  # GLOBAL_INT: AMSL
    g.run(6.0)
    assert abs(pos(g)[2] + 7.0) < 0.3


def test_ardupilot_outside_guided_needs_the_change_mode_flag() -> None:
    g = copter_up()
    assert g.command(1, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.LOITER) == ACCEPTED
    assert goto(g, 20.0, HOME_ALT + 5.0, flags=0) == DENIED
    assert goto(g, 20.0, HOME_ALT + 5.0) == ACCEPTED
    assert g.autopilot(1).mode is CopterMode.GUIDED
    g.run(12.0)
    assert abs(pos(g)[0] - 20.0) < 0.5


def test_ardupilot_refuses_a_reposition_without_a_position() -> None:
    g = copter_up()
    assert command_int(g, REPOSITION, -1, 1, 0, NAN, x=2**31 - 1, y=2**31 - 1,
                       z=10.0) == DENIED
    # COMMAND_LONG is converted as a relative altitude
    assert g.command(1, REPOSITION, -1, 1, 0, NAN, LAT + 10 * DEG_PER_M, LON, 8.0) == ACCEPTED
    g.run(10.0)
    assert abs(pos(g)[0] - 10.0) < 0.5 and abs(pos(g)[2] + 8.0) < 0.3


def guided_item(north_m: float, alt: float) -> Any:
    return M.MAVLink_mission_item_int_message(
        1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 2, 0, 0, 0, 0, 0,
        round((LAT + north_m * DEG_PER_M) * 1e7), round(LON * 1e7), alt, 0)


def last_mission_ack(g: LoopbackGcs, start: int) -> Any:
    return [r.msg for r in g.received[start:] if r.msg.get_type() == "MISSION_ACK"][-1]


def test_mavproxy_guided_is_a_current_2_item_in_guided_only() -> None:
    g = copter_up()
    start = len(g.received)
    g.send(1, guided_item(15.0, 9.0))
    assert last_mission_ack(g, start).type == M.MAV_MISSION_ACCEPTED
    g.run(10.0)
    assert abs(pos(g)[0] - 15.0) < 0.5 and abs(pos(g)[2] + 9.0) < 0.3
    assert g.command(1, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.LOITER) == ACCEPTED
    start = len(g.received)
    g.send(1, guided_item(30.0, 9.0))
    assert last_mission_ack(g, start).type == M.MAV_MISSION_ERROR
    assert g.autopilot(1).mode is CopterMode.LOITER


def test_px4_takes_a_current_2_item_for_a_stray_mission_item() -> None:
    g = px4_up()
    g.send(1, guided_item(15.0, 9.0))
    assert "REJ. MIS ITEM: partner id mismatch" in g.statustexts(1)  # no transfer, no partner
    g.run(3.0)
    assert abs(pos(g)[0]) < 0.3
