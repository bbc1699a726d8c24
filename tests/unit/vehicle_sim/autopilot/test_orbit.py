"""MAV_CMD_DO_ORBIT (orbit.py), sans I/O: PX4's Orbit mode as PX4 SITL reports it (POSCTL /
ORBIT), the circle's radius, direction, speed limits, centre, altitude and yaw behaviours; the
refusals; ArduCopter has no orbit."""

from __future__ import annotations

import itertools
import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.modes import AutopilotKind, PX4Mode
from tests.unit.vehicle_sim.autopilot.test_mission import LAT, LON, make
from tests.unit.vehicle_sim.autopilot.test_reposition import (
    DEG_PER_M,
    HOME_ALT,
    command_int,
    copter_up,
    pos,
    px4_up,
)
from vehicle_sim.loopback import LoopbackGcs

M = mavlink
ACCEPTED, DENIED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED
ORBIT = M.MAV_CMD_DO_ORBIT
NAN = math.nan
NO_POSITION = 2**31 - 1


def orbit(g: LoopbackGcs, radius: float, speed: float = NAN, yaw: float = NAN, *,
          centre_north_m: float | None = None, alt: float = NAN) -> int:
    if centre_north_m is None:
        x = y = NO_POSITION
    else:
        x, y = round((LAT + centre_north_m * DEG_PER_M) * 1e7), round(LON * 1e7)
    return command_int(g, ORBIT, radius, speed, yaw, NAN, x=x, y=y, z=alt,
                       frame=M.MAV_FRAME_GLOBAL)


def circle(g: LoopbackGcs, centre: tuple[float, float], seconds: float) -> dict[str, float]:
    """Radius range, speed range and the angle swept (rad, > 0 clockwise) over `seconds`."""
    ap = g.autopilot(1)
    radii: list[float] = []
    speeds: list[float] = []
    angles: list[float] = []

    def sample() -> None:
        s = ap.state
        radii.append(math.hypot(s.pos_ned_m[0] - centre[0], s.pos_ned_m[1] - centre[1]))
        speeds.append(math.hypot(*s.vel_ned_m_s[:2]))
        angles.append(math.atan2(s.pos_ned_m[1] - centre[1], s.pos_ned_m[0] - centre[0]))

    g.run(seconds, sample)
    swept = sum(math.remainder(b - a, 2 * math.pi) for a, b in itertools.pairwise(angles))
    return {"r_min": min(radii), "r_max": max(radii), "v_min": min(speeds),
            "v_max": max(speeds), "swept": swept}


def test_orbit_is_posctl_orbit_and_circles_clockwise_at_the_commanded_speed() -> None:
    g = px4_up()
    here = pos(g)
    assert orbit(g, 8.0, 2.0) == ACCEPTED
    g.run(0.1)
    hb = g.latest[(1, "HEARTBEAT")]
    assert hb.custom_mode == (3 << 16) | (1 << 24)  # POSCTL, sub mode ORBIT, as PX4 SITL
    flags = M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
    assert hb.base_mode & flags == flags
    g.run(12.0)  # the approach to the circle, then onto it
    c = circle(g, (here[0], here[1]), 20.0)
    assert 7.7 < c["r_min"] <= c["r_max"] < 8.4
    assert 1.9 < c["v_min"] <= c["v_max"] < 2.1
    assert c["swept"] > 0.9 * 20.0 * 2.0 / 8.0  # clockwise, at v / r
    assert abs(pos(g)[2] - here[2]) < 0.2


def test_a_negative_radius_circles_counter_clockwise_about_the_given_centre() -> None:
    g = px4_up()
    assert orbit(g, -6.0, 1.5, centre_north_m=20.0, alt=HOME_ALT + 9.0) == ACCEPTED
    g.run(25.0)
    c = circle(g, (20.0, 0.0), 12.0)
    assert 5.7 < c["r_min"] <= c["r_max"] < 6.4 and c["swept"] < -2.0
    assert abs(pos(g)[2] + 9.0) < 0.2


def test_the_speed_is_limited_by_the_centripetal_acceleration() -> None:
    g = px4_up()
    here = pos(g)
    assert orbit(g, 2.0, 10.0) == ACCEPTED
    g.run(10.0)
    c = circle(g, (here[0], here[1]), 8.0)
    assert c["v_max"] < math.sqrt(2.0 * 0.8 * 1.7) + 0.1 and c["r_max"] < 2.5


def test_a_radius_outside_1_m_to_mc_orbit_rad_max_is_refused() -> None:
    g = px4_up()
    assert orbit(g, 0.5) == DENIED
    assert orbit(g, 1500.0) == DENIED
    assert "Orbit radius limit exceeded" in g.statustexts(1)
    assert g.autopilot(1).mode is PX4Mode.HOLD


def test_nan_keeps_the_orbit_s_radius_and_direction_a_new_speed_changes_it() -> None:
    g = px4_up()
    here = pos(g)
    assert orbit(g, -7.0, 1.0) == ACCEPTED
    g.run(12.0)
    assert orbit(g, NAN, 2.5) == ACCEPTED
    g.run(4.0)
    c = circle(g, (here[0], here[1]), 10.0)
    assert 6.6 < c["r_min"] <= c["r_max"] < 7.4 and c["swept"] < 0
    assert c["v_max"] > 2.3


def test_yaw_behaviours_face_the_centre_or_keep_the_heading() -> None:
    g = px4_up()
    here = pos(g)
    ap = g.autopilot(1)
    assert orbit(g, 6.0, 1.0) == ACCEPTED  # MC_ORBIT_YAW_MOD 0: front to the centre
    g.run(15.0)
    s = ap.state.pos_ned_m
    to_centre = math.atan2(here[1] - s[1], here[0] - s[0])
    assert abs(math.remainder(ap.state.att_rad[2] - to_centre, 2 * math.pi)) < 0.2
    heading = ap.state.att_rad[2]
    assert orbit(g, 6.0, 1.0, M.ORBIT_YAW_BEHAVIOUR_HOLD_INITIAL_HEADING) == ACCEPTED
    g.run(8.0)
    assert abs(math.remainder(ap.state.att_rad[2] - heading, 2 * math.pi)) < 0.1


def test_orbit_by_mode_change_leaves_by_mode_change_and_refuses_arming() -> None:
    g = px4_up()
    assert g.set_mode_px4(1, 3, 1) == ACCEPTED  # DO_SET_MODE POSCTL/ORBIT: 1 m, 1 m/s
    ap = g.autopilot(1)
    assert ap.mode is PX4Mode.ORBIT and ap.controller.orbit is not None
    assert ap.controller.orbit.radius_m == 1.0
    g.run(5.0)
    assert g.set_mode_px4(1, PX4Mode.HOLD.main, PX4Mode.HOLD.sub) == ACCEPTED
    g.run(4.0)
    assert math.hypot(*ap.state.vel_ned_m_s[:2]) < 0.2
    g = make()
    assert orbit(g, 5.0) == ACCEPTED  # the mode is taken on the ground, disarmed ...
    assert g.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == DENIED  # ... but not armed in
    assert g.autopilot(1).landed


def test_ardupilot_has_no_orbit() -> None:
    g = copter_up()
    assert orbit(g, 5.0) == M.MAV_RESULT_UNSUPPORTED
    assert make(AutopilotKind.ARDUPILOT).command(1, ORBIT, 5.0) == M.MAV_RESULT_UNSUPPORTED
