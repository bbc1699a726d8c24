"""The world: latches (MAV_CMD_USER_1), rigid-group motion, LATCH reports, collisions, frames."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.latch import MAV_CMD_LATCH, LatchAction
from vehicle_sim.loopback import LoopbackGcs
from vehicle_sim.world import CollisionAction, World, WorldConfig

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
VEL_YAW = 2503
OFFBOARD = 6


def make(start: list[list[float]], **cfg: object) -> tuple[LoopbackGcs, list[str]]:
    log: list[str] = []
    world = World(np.array(start), WorldConfig(channel_count=1, **cfg), log=log.append)
    return LoopbackGcs(world), log


def fly_offboard(g: LoopbackGcs, vel: dict[int, tuple[float, float, float]]) -> None:
    for sysid in vel:
        assert g.command(sysid, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        assert g.command(sysid, mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == ACCEPTED
    g.run(4.0)
    for sysid in vel:
        g.setpoint(sysid, VEL_YAW, vel=(0.0, 0.0, 0.0))
        assert g.set_mode_px4(sysid, OFFBOARD) == ACCEPTED


def stream(g: LoopbackGcs, vel: dict[int, tuple[float, float, float]]) -> None:
    for sysid, v in vel.items():
        g.setpoint(sysid, VEL_YAW, vel=v)


def latch_value(g: LoopbackGcs, sysid: int) -> int:
    return int(g.latest[(sysid, "NAMED_VALUE_INT")].value)


def test_latch_command_is_validated() -> None:
    g, _ = make([[0, 0], [0, 3]])
    # A mate of another world (a fleet split over link-sim processes): no latch reaches it.
    assert g.command(1, MAV_CMD_LATCH, 99, 1) == mavlink.MAV_RESULT_UNSUPPORTED
    assert g.command(1, MAV_CMD_LATCH, 1, 1) == DENIED  # itself
    assert g.command(1, MAV_CMD_LATCH, 2, 0.5) == DENIED  # bad param2
    assert g.command(1, MAV_CMD_LATCH, 2, 3) == DENIED
    assert g.command(1, MAV_CMD_LATCH, math.nan, 1) == DENIED
    assert g.command(1, MAV_CMD_LATCH, 2, 1) == ACCEPTED
    assert g.world.latch_armed == {0: 1}


def test_an_approach_is_no_collision_and_does_not_engage_until_armed() -> None:
    g, _ = make([[0, 0], [0, 3]])
    hold = {1: (0.0, 0.0, 0.0), 2: (0.0, 0.0, 0.0)}
    fly_offboard(g, hold)
    assert g.command(1, MAV_CMD_LATCH, 2, LatchAction.APPROACH) == ACCEPTED
    approach = {1: (0.0, 0.5, 0.0), 2: (0.0, 0.0, 0.0)}
    fleet = g.world.fleet
    g.run(9.0, each_tick=lambda: stream(g, approach))  # 3 m at 0.5 m/s: they pass each other
    gap = np.linalg.norm(fleet.pos_ned_m[1] - fleet.pos_ned_m[0])
    assert fleet.group[0] != fleet.group[1]  # no engagement on an approach ...
    assert g.world.collisions == 0  # ... and their meeting is no collision
    assert gap > 0.3
    assert g.world.latch_approach == {0: 1}
    # Armed beyond the capture distance: it waits (engagement is the other test's subject).
    assert g.command(1, MAV_CMD_LATCH, 2, LatchAction.ARM) == ACCEPTED
    assert fleet.group[0] != fleet.group[1] and g.world.latch_armed == {0: 1}
    assert g.command(1, MAV_CMD_LATCH, 2, LatchAction.RELEASE) == ACCEPTED
    assert g.world.latch_approach == {} and g.world.latch_armed == {}


def test_latch_engages_within_capture_distance_and_the_pair_moves_as_one() -> None:
    g, log = make([[0, 0], [0, 3]])
    hold = {1: (0.0, 0.0, 0.0), 2: (0.0, 0.0, 0.0)}
    fly_offboard(g, hold)
    g.run(1.0, each_tick=lambda: stream(g, hold))
    assert latch_value(g, 1) == 1 and latch_value(g, 2) == 2
    assert g.command(1, MAV_CMD_LATCH, 2, 1) == ACCEPTED
    approach = {1: (0.0, 0.5, 0.0), 2: (0.0, 0.0, 0.0)}
    fleet = g.world.fleet
    g.run(12.0, each_tick=lambda: stream(g, approach if fleet.group[0] != fleet.group[1]
                                          else hold))
    fleet = g.world.fleet
    assert fleet.group[0] == fleet.group[1]
    assert latch_value(g, 1) == 1 and latch_value(g, 2) == 1
    assert any("Latch engaged with 2" in t for t in g.statustexts(1))
    assert any(line.startswith("latch: vehicles 1 and 2") for line in log)
    assert g.world.collisions == 0  # mates are meant to meet
    rel0 = fleet.pos_ned_m[1] - fleet.pos_ned_m[0]
    assert np.linalg.norm(rel0) <= 0.10 + 0.02
    north0 = fleet.pos_ned_m[0, 0]
    # One member pushing alone drags its resisting mate (combined thrust, one body) ...
    only_one = {1: (1.0, 0.0, 0.0), 2: (0.0, 0.0, 0.0)}
    g.run(3.0, each_tick=lambda: stream(g, only_one))
    assert fleet.pos_ned_m[1, 0] - north0 > 0.2
    np.testing.assert_allclose(fleet.pos_ned_m[1] - fleet.pos_ned_m[0], rel0, atol=1e-9)
    # ... and both commanding the same velocity fly the pair at it.
    both = {1: (1.0, 0.0, 0.0), 2: (1.0, 0.0, 0.0)}
    g.run(5.0, each_tick=lambda: stream(g, both))
    assert fleet.vel_ned_m_s[0, 0] == pytest.approx(1.0, abs=0.02)
    np.testing.assert_allclose(fleet.pos_ned_m[1] - fleet.pos_ned_m[0], rel0, atol=1e-9)
    # release
    assert g.command(2, MAV_CMD_LATCH, 1, 0) == ACCEPTED
    assert fleet.group[0] != fleet.group[1]
    g.run(1.1, each_tick=lambda: stream(g, hold))
    assert latch_value(g, 2) == 2
    assert any("Latch released" in t for t in g.statustexts(2))


def test_latch_engages_at_once_when_already_close() -> None:
    g, _ = make([[0, 0], [0, 0.05], [0, 0.6]])
    assert g.command(3, MAV_CMD_LATCH, 2, 1) == ACCEPTED
    assert g.world.fleet.group[1] != g.world.fleet.group[2]
    assert g.command(1, MAV_CMD_LATCH, 2, 1) == ACCEPTED
    assert g.world.fleet.group[0] == g.world.fleet.group[1]
    assert g.world.latch_leader_sysid(1) == 1


def test_groups_merge_into_four() -> None:
    g, _ = make([[0, 0], [0, 0.05], [0.02, 0.0], [0.02, 0.05]])
    g.command(1, MAV_CMD_LATCH, 2, 1)
    g.command(3, MAV_CMD_LATCH, 4, 1)
    g.command(2, MAV_CMD_LATCH, 4, 1)
    assert len(set(g.world.fleet.group.tolist())) == 1
    g.run(1.1)
    assert {latch_value(g, s) for s in (1, 2, 3, 4)} == {1}


def test_collision_is_logged_counted_and_reported() -> None:
    g, log = make([[0, 0], [0, 3]])
    vel = {1: (0.0, 0.6, 0.0), 2: (0.0, 0.0, 0.0)}
    fly_offboard(g, vel)
    g.run(10.0, each_tick=lambda: stream(g, vel))
    assert g.world.collisions == 1  # one contact, counted once
    assert any("Collision with vehicle 2" in t for t in g.statustexts(1))
    assert any("Collision with vehicle 1" in t for t in g.statustexts(2))
    assert any(line.startswith("collision: vehicles 1 and 2") for line in log)
    assert g.autopilot(1).armed  # --on-collision log: they fly on


def test_collision_stop_cuts_both_motors() -> None:
    g, _ = make([[0, 0], [0, 3]], on_collision=CollisionAction.STOP)
    vel = {1: (0.0, 0.6, 0.0), 2: (0.0, 0.0, 0.0)}
    fly_offboard(g, vel)
    g.run(10.0, each_tick=lambda: stream(g, vel))
    assert g.world.collisions == 1
    assert not g.autopilot(1).armed and not g.autopilot(2).armed
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == DENIED


def test_local_position_is_relative_to_boot_and_global_uses_the_home() -> None:
    g, _ = make([[10, 20], [-30, 5]], home=(10.0, 20.0, 100.0))
    g.run(0.2)
    lp = g.latest[(2, "LOCAL_POSITION_NED")]
    assert (lp.x, lp.y, lp.z) == (0.0, 0.0, 0.0)
    gp = g.latest[(2, "GLOBAL_POSITION_INT")]
    lat, lon, _alt = pymap3d.ned2geodetic(-30.0, 5.0, 0.0, 10.0, 20.0, 100.0)
    assert gp.lat == round(lat * 1e7) and gp.lon == round(lon * 1e7)
    assert gp.alt == 100_000 and gp.relative_alt == 0


def test_more_than_254_sysids_is_an_error() -> None:
    with pytest.raises(ValueError, match="254"):
        World(np.zeros((5, 2)), WorldConfig(first_instance=250))


def test_first_instance_numbers_sysids() -> None:
    g, _ = make([[0, 0], [5, 5]], first_instance=10)
    assert [ap.sysid for ap in g.world.autopilots] == [11, 12]
    assert g.command(12, MAV_CMD_LATCH, 11, 1) == ACCEPTED
