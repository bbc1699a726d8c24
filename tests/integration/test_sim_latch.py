"""Latches and collisions over real UDP: MAV_CMD_USER_1 arms a latch, it engages within the
capture distance, LATCH reports and STATUSTEXTs follow, the pair moves as one rigid body;
an unlatched pair that meets is a collision (STATUSTEXT, log line, exit-summary counter)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.integration.sim_fixtures import Gcs, px4_airborne, sim_and_gcs

pytestmark = pytest.mark.integration
LATCH = mavlink.MAV_CMD_USER_1
OFFBOARD = 6
VEL = 3555  # velocity xy + position z: one common altitude, as the linking mission flies
ALT = (0.0, 0.0, -2.5)


def latch_of(g: Gcs, sysid: int) -> int | None:
    m = g.latest.get((sysid, "NAMED_VALUE_INT"))
    return None if m is None or m.name != "LATCH" else int(m.value)


def offboard(g: Gcs, sysids: list[int]) -> None:
    for s in sysids:
        # A longer offboard-loss timeout, so the set-up of one vehicle cannot fail the other.
        g.send(s, mavlink.MAVLink_param_set_message(s, 1, b"COM_OF_LOSS_T", 20.0,
                                                    mavlink.MAV_PARAM_TYPE_REAL32))
        px4_airborne(g, s)
    for s in sysids:
        g.setpoint(s, VEL, pos=ALT)
        assert g.set_mode_px4(s, OFFBOARD) == 0


def test_latch_engages_and_the_pair_flies_as_one(tmp_path: Path) -> None:
    start = [[0.0, 0.0], [0.0, 2.0]]
    with sim_and_gcs("--speed", "10", count=2, tmp=tmp_path, positions=start) as (sim, g):
        offboard(g, [1, 2])
        g.wait(lambda: latch_of(g, 1) == 1 and latch_of(g, 2) == 2, 10, "own LATCH")
        # No vehicle 77 in this process: no latch reaches it (a fleet split over processes).
        assert g.command(1, LATCH, 77, 1) == mavlink.MAV_RESULT_UNSUPPORTED
        assert g.command(1, LATCH, 2, 1) == mavlink.MAV_RESULT_ACCEPTED
        vel = {1: (0.0, 0.5, 0.0), 2: (0.0, 0.0, 0.0)}
        g.fly_until([1, 2], lambda s: g.setpoint(s, VEL, pos=ALT, vel=vel[s]),
                    lambda: latch_of(g, 1) == 1 and latch_of(g, 2) == 1, 40, "latched")
        assert any(s == 1 and "Latch engaged with 2" in t for s, t in g.statustexts)
        # Both fly north: the pair keeps its shape (from each vehicle's own local frame).
        both = (1.0, 0.0, 0.0)

        def offset() -> tuple[float, float]:
            a, b = g.local(1), g.local(2)
            return (b.x + start[1][0]) - (a.x + start[0][0]), (b.y + start[1][1]) - (
                a.y + start[0][1])

        north0 = g.local(2).x
        g.fly_until([1, 2], lambda s: g.setpoint(s, VEL, pos=ALT, vel=both),
                    lambda: g.local(2).x - north0 > 3.0, 40, "3 m north")
        d = offset()
        assert math.hypot(*d) <= 0.12
        g.fly_until([1, 2], lambda s: g.setpoint(s, VEL, pos=ALT, vel=both),
                    lambda: g.local(2).x - north0 > 5.0, 40, "5 m north")
        d2 = offset()
        assert abs(d2[0] - d[0]) < 0.02 and abs(d2[1] - d[1]) < 0.02  # frozen (cm telemetry)
        assert g.command(2, LATCH, 1, 0) == mavlink.MAV_RESULT_ACCEPTED
        g.fly_until([1, 2], lambda s: g.setpoint(s, VEL, pos=ALT), lambda: latch_of(g, 2) == 2, 20,
                    "released")
        line = sim.stop()
        assert "0 collisions" in line  # mates meeting is no collision
        assert any("latch: vehicles 1 and 2" in e for e in sim.stderr_lines)


def test_unlatched_vehicles_that_meet_collide(tmp_path: Path) -> None:
    start = [[0.0, 0.0], [0.0, 2.0]]
    with sim_and_gcs("--speed", "10", count=2, tmp=tmp_path, positions=start) as (sim, g):
        offboard(g, [1, 2])
        vel = {1: (0.0, 0.5, 0.0), 2: (0.0, 0.0, 0.0)}
        g.fly_until([1, 2], lambda s: g.setpoint(s, VEL, pos=ALT, vel=vel[s]),
                    lambda: any("Collision with vehicle 2" in t for _s, t in g.statustexts),
                    40, "collision STATUSTEXT")
        line = sim.stop()
        assert "1 collisions" in line
        assert any("collision: vehicles 1 and 2" in e for e in sim.stderr_lines)
