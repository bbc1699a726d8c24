"""Flying missions (vehicle_sim/autopilot/mission_flight.py) and the geofence, sans I/O: PX4's
Mission mode and ArduCopter's AUTO through waypoints, takeoff, land, return and speed items,
the acceptance radius, pause and resume, MISSION_START, and a geofence breach's action."""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.modes import AutopilotKind, CopterMode, PX4Mode
from tests.unit.vehicle_sim.autopilot.test_mission import LAT, LON, make, upload, wp
from vehicle_sim.loopback import LoopbackGcs

M = mavlink
ACCEPTED = M.MAV_RESULT_ACCEPTED
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM
AUTO, MISSION_SUB = PX4Mode.MISSION.main, PX4Mode.MISSION.sub


def item(seq: int, command: int, *params: float, frame: int = M.MAV_FRAME_MISSION) -> Any:
    p = [*params, 0.0, 0.0, 0.0, 0.0][:4]
    return M.MAVLink_mission_item_int_message(1, 1, seq, frame, command, 0, 1, *p, 0, 0,
                                              math.nan, 0)


def fly(g: LoopbackGcs, until: Callable[[], Any], timeout_s: float, what: str) -> Any:
    for _ in range(round(timeout_s / 0.2)):
        g.run(0.2)
        value = until()
        if value:
            return value
    raise AssertionError(f"not {what} within {timeout_s} s simulated")


def reached(g: LoopbackGcs) -> list[int]:
    seqs: list[int] = []
    for m in g.of_type("MISSION_ITEM_REACHED", 1):
        if not seqs or seqs[-1] != m.seq:
            seqs.append(m.seq)
    return seqs


def north_m(g: LoopbackGcs) -> float:
    return float(g.autopilot(1).state.pos_ned_m[0])


def set_param(g: LoopbackGcs, name: bytes, value: float, integer: bool = False) -> None:
    raw = struct.unpack("<f", struct.pack("<i", int(value)))[0] if integer else value
    kind = M.MAV_PARAM_TYPE_INT32 if integer else M.MAV_PARAM_TYPE_REAL32
    g.send(1, M.MAVLink_param_set_message(1, 1, name, raw, kind))


def start_px4(g: LoopbackGcs) -> None:
    assert g.command(1, ARM, 1) == ACCEPTED
    assert g.set_mode_px4(1, AUTO, MISSION_SUB) == ACCEPTED


# --- PX4 Mission ----------------------------------------------------------------------------
def test_px4_flies_three_waypoints_from_the_ground_and_holds_after_the_last() -> None:
    g = make()
    upload(g, [wp(0, 20.0, 10.0, current=1), wp(1, 40.0, 12.0), wp(2, 60.0, 12.0)])
    start_px4(g)
    ap = g.autopilot(1)
    fly(g, lambda: ap.nav_state.phase == "takeoff" and -ap.state.pos_ned_m[2] > 5.0, 10,
        "climbing before the first waypoint")
    assert g.latest[(1, "EXTENDED_SYS_STATE")].landed_state == M.MAV_LANDED_STATE_TAKEOFF
    fly(g, lambda: ap.mission.progress.finished, 60, "through the mission")
    assert reached(g) == [0, 1, 2]
    assert abs(north_m(g) - 60.0) < 1.5 and abs(ap.state.pos_ned_m[2] + 12.0) < 0.9
    assert ap.mode is PX4Mode.MISSION and "Mission finished, loitering" in g.statustexts(1)
    g.run(3.0)
    assert abs(north_m(g) - 60.0) < 1.5  # holds there
    cur = g.latest[(1, "MISSION_CURRENT")]
    assert (cur.seq, cur.total, cur.mission_state) == (2, 3, M.MISSION_STATE_COMPLETE)


def test_px4_refuses_mission_mode_without_a_mission() -> None:
    g = make()
    assert g.command(1, ARM, 1) == ACCEPTED
    assert g.set_mode_px4(1, AUTO, MISSION_SUB) == M.MAV_RESULT_DENIED
    assert "Switching to Mission is currently not possible" in g.statustexts(1)
    assert g.command(1, M.MAV_CMD_MISSION_START) == M.MAV_RESULT_UNSUPPORTED
    assert "Mission start denied! No valid mission" in g.statustexts(1)


def test_a_waypoint_is_reached_within_nav_acc_rad_unless_param2_says_otherwise() -> None:
    g = make()
    set_param(g, b"NAV_ACC_RAD", 6.0)
    far = wp(1, 60.0, 10.0)
    far.param2 = 0.0  # the default radius
    upload(g, [wp(0, 0.0, 10.0), far, wp(2, 60.0, 10.0, kind=0)])
    start_px4(g)
    fly(g, lambda: 1 in reached(g), 60, "at waypoint 1")
    assert 53.5 < north_m(g) < 55.5  # 6 m before it (braking takes a little more)


def test_do_change_speed_sets_the_speed_of_the_next_legs() -> None:
    g = make()
    slow = item(1, M.MAV_CMD_DO_CHANGE_SPEED, 1.0, 2.0, -1.0)
    upload(g, [wp(0, 0.0, 10.0), slow, wp(2, 40.0, 10.0)])
    start_px4(g)
    ap = g.autopilot(1)
    fly(g, lambda: ap.mission.progress.current_seq == 2, 30, "past the speed item")
    speeds: list[float] = []
    g.run(12.0, lambda: speeds.append(math.hypot(*ap.state.vel_ned_m_s[:2])))
    assert 1.8 < max(speeds) < 2.2


def test_a_return_item_switches_to_return_and_lands_home() -> None:
    g = make()
    rtl = item(2, M.MAV_CMD_NAV_RETURN_TO_LAUNCH)  # MAVSDK's return after the mission
    upload(g, [wp(0, 20.0, 10.0), wp(1, 30.0, 10.0), rtl])
    start_px4(g)
    ap = g.autopilot(1)
    fly(g, lambda: ap.mode is PX4Mode.RTL, 40, "in Return")
    assert reached(g) == [0, 1, 2] and ap.mission.progress.finished
    fly(g, lambda: not ap.armed, 120, "landed and disarmed")
    assert abs(north_m(g)) < 1.0


def test_a_land_item_lands_at_its_position_and_the_vehicle_disarms() -> None:
    g = make()
    land = wp(1, 25.0, 0.0, command=M.MAV_CMD_NAV_LAND)
    upload(g, [wp(0, 10.0, 8.0), land])
    start_px4(g)
    ap = g.autopilot(1)
    fly(g, lambda: not ap.armed, 90, "landed and disarmed")
    assert abs(north_m(g) - 25.0) < 1.0 and reached(g) == [0, 1]
    assert ap.mission.progress.finished and "Mission finished, landed" in g.statustexts(1)


def test_hold_pauses_the_mission_and_mission_resumes_the_same_item() -> None:
    g = make()
    upload(g, [wp(0, 10.0, 8.0), wp(1, 60.0, 8.0), wp(2, 80.0, 8.0)])
    start_px4(g)
    ap = g.autopilot(1)
    fly(g, lambda: ap.mission.progress.current_seq == 1 and north_m(g) > 25.0, 40, "on leg 1")
    assert g.set_mode_px4(1, AUTO, PX4Mode.HOLD.sub) == ACCEPTED
    g.run(6.0)
    paused_at = north_m(g)
    g.run(2.0)
    assert abs(north_m(g) - paused_at) < 0.2
    assert g.latest[(1, "MISSION_CURRENT")].mission_state == M.MISSION_STATE_PAUSED
    assert g.set_mode_px4(1, AUTO, MISSION_SUB) == ACCEPTED
    fly(g, lambda: 1 in reached(g), 30, "at waypoint 1")
    assert g.latest[(1, "MISSION_CURRENT")].mission_state == M.MISSION_STATE_ACTIVE


def test_set_current_in_flight_jumps_to_that_item() -> None:
    g = make()
    upload(g, [wp(0, 10.0, 8.0), wp(1, 80.0, 8.0), wp(2, -20.0, 8.0)])
    start_px4(g)
    fly(g, lambda: 0 in reached(g), 30, "at waypoint 0")
    g.send(1, M.MAVLink_mission_set_current_message(1, 1, 2))
    fly(g, lambda: 2 in reached(g), 40, "at waypoint 2")
    assert 1 not in reached(g) and north_m(g) < -17.0


def test_mission_start_arms_and_starts_from_param1() -> None:
    g = make()
    upload(g, [wp(0, 40.0, 8.0), wp(1, 10.0, 8.0)])
    assert g.command(1, M.MAV_CMD_MISSION_START, 1) == ACCEPTED
    ap = g.autopilot(1)
    assert ap.armed and ap.mode is PX4Mode.MISSION
    fly(g, lambda: ap.mission.progress.finished, 40, "finished")
    assert reached(g) == [1]


def test_a_waypoint_hold_time_is_waited() -> None:
    g = make()
    held = wp(0, 5.0, 6.0, p1=4.0)  # 4 s inside the acceptance radius
    upload(g, [held, wp(1, 10.0, 6.0)])
    start_px4(g)
    ap = g.autopilot(1)
    fly(g, lambda: ap.mission_navigator.arrived_s is not None, 30, "at waypoint 0")
    arrived = g.world.time_s
    fly(g, lambda: 0 in reached(g), 10, "waypoint 0 done")
    assert 3.8 < g.world.time_s - arrived < 4.6


# --- ArduCopter AUTO ------------------------------------------------------------------------
def test_ardupilot_auto_needs_a_takeoff_item_on_the_ground() -> None:
    g = make(AutopilotKind.ARDUPILOT)
    upload(g, [wp(0), wp(1, 20.0, 10.0)])
    assert g.command(1, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.GUIDED) == ACCEPTED
    assert g.command(1, ARM, 1) == ACCEPTED
    assert g.command(1, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.AUTO) == M.MAV_RESULT_FAILED
    assert "Auto: Missing Takeoff Cmd" in g.statustexts(1)


def test_ardupilot_flies_auto_from_item_1_and_returns_in_auto() -> None:
    g = make(AutopilotKind.ARDUPILOT)
    takeoff = wp(1, 0.0, 10.0, command=M.MAV_CMD_NAV_TAKEOFF)
    upload(g, [wp(0), takeoff, wp(2, 30.0, 10.0), item(3, M.MAV_CMD_NAV_RETURN_TO_LAUNCH)])
    assert g.command(1, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.GUIDED) == ACCEPTED
    assert g.command(1, ARM, 1) == ACCEPTED
    assert g.command(1, M.MAV_CMD_MISSION_START) == ACCEPTED
    ap = g.autopilot(1)
    fly(g, lambda: not ap.armed, 150, "back home and disarmed")
    assert reached(g) == [1, 2, 3] and ap.mode is CopterMode.AUTO
    assert "Reached command #2" in g.statustexts(1) and abs(north_m(g)) < 1.0


# --- geofence -------------------------------------------------------------------------------
def fence_circle(radius_m: float, inclusion: bool = True) -> Any:
    command = (M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if inclusion
               else M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION)
    return M.MAVLink_mission_item_int_message(1, 1, 0, M.MAV_FRAME_GLOBAL_INT, command, 0, 1,
                                              radius_m, 0, 0, 0, round(LAT * 1e7),
                                              round(LON * 1e7), 0, M.MAV_MISSION_TYPE_FENCE)


@pytest.mark.parametrize(("action", "mode", "name"), [
    (2, PX4Mode.HOLD, "Hold"), (3, PX4Mode.RTL, "Return"), (5, PX4Mode.LAND, "Land")])
def test_leaving_an_inclusion_circle_triggers_gf_action(action: int, mode: PX4Mode,
                                                        name: str) -> None:
    g = make()
    set_param(g, b"GF_ACTION", action, integer=True)
    upload(g, [fence_circle(30.0)], M.MAV_MISSION_TYPE_FENCE)
    upload(g, [wp(0, 80.0, 8.0)])
    start_px4(g)
    ap = g.autopilot(1)
    fly(g, lambda: ap.mode is mode, 60, f"in {name}")
    assert f"Failsafe: geofence breached, {name} activated" in g.statustexts(1)
    assert 29.0 < north_m(g) < 33.0


def test_flying_into_an_exclusion_polygon_is_a_breach() -> None:
    g = make()
    square = [M.MAVLink_mission_item_int_message(
        1, 1, k, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, 0, 1,
        4.0, 0, 0, 0, round((LAT + dn / 111_200.0) * 1e7), round((LON + de / 75_300.0) * 1e7),
        0, M.MAV_MISSION_TYPE_FENCE)
        for k, (dn, de) in enumerate([(40, -10), (40, 10), (60, 10), (60, -10)])]
    upload(g, square, M.MAV_MISSION_TYPE_FENCE)
    upload(g, [wp(0, 80.0, 8.0)])
    start_px4(g)
    ap = g.autopilot(1)
    fly(g, lambda: ap.mode is PX4Mode.HOLD, 60, "in Hold")
    assert 39.0 < north_m(g) < 43.0
    assert g.autopilot(1).fence_breached


def test_a_fence_without_gf_action_only_warns_and_ardupilot_does_not_enforce() -> None:
    g = make()
    set_param(g, b"GF_ACTION", 1, integer=True)
    upload(g, [fence_circle(20.0)], M.MAV_MISSION_TYPE_FENCE)
    upload(g, [wp(0, 40.0, 8.0)])
    start_px4(g)
    fly(g, lambda: 0 in reached(g), 60, "at waypoint 0")
    assert "Geofence breached" in g.statustexts(1)
    g = make(AutopilotKind.ARDUPILOT)
    upload(g, [fence_circle(20.0)], M.MAV_MISSION_TYPE_FENCE)
    takeoff = wp(1, 0.0, 8.0, command=M.MAV_CMD_NAV_TAKEOFF)
    upload(g, [wp(0), takeoff, wp(2, 40.0, 8.0)])
    assert g.command(1, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.GUIDED) == ACCEPTED
    assert g.command(1, ARM, 1) == ACCEPTED
    assert g.command(1, M.MAV_CMD_MISSION_START) == ACCEPTED
    fly(g, lambda: 2 in reached(g), 60, "at waypoint 2")
    assert not any("fence" in t.lower() for t in g.statustexts(1))
