"""The station's verdict under faults, as scripted tests on the virtual clock (linktest):
link-sim's autopilots and the real station in one event loop over real UDP on loopback, each
fault injected at a chosen simulated moment. Deterministic: a loaded machine changes how long
these take, not what happens (they were subprocess tests with wall-clock faults, moved here
from test_gcs_reliability.py; the tests of the CLIs themselves stay there)."""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any

import pytest

import linktest
from gcs.mission.events import EventKind
from linktest import Fault, Mission, Outcome, SimFleet

pytestmark = pytest.mark.integration

Script = Callable[[SimFleet, Mission], Coroutine[Any, Any, None]]


def fly(tmp_path: Path, script: Script, *, fleet_kw: dict[str, Any] | None = None,
        **mission_kw: Any) -> tuple[Outcome, SimFleet]:
    """Fly 4 vehicles with `script` run once phase 1 has started, to the mission's end."""
    async def main() -> tuple[Outcome, SimFleet]:
        async with SimFleet(count=4, seed=1, **(fleet_kw or {})) as fleet, \
                Mission(fleet, out_dir=tmp_path / "run", **mission_kw) as mission:
            await mission.until("phase_started", phase=1)
            await script(fleet, mission)
            return await mission.run_to_end(timeout_sim_s=900), fleet

    return linktest.run(main())


def kinds(outcome: Outcome) -> list[EventKind]:
    return [e.kind for e in outcome.events]


def assert_fully_linked(outcome: Outcome, count: int) -> None:
    assert outcome.verdict == "linked", outcome.reasons
    assert outcome.linked and outcome.lost_vehicles == []
    assert outcome.summary["final_ensemble"] == list(range(1, count + 1))
    assert outcome.summary["end_unconfirmed"] == []
    assert outcome.events[-1].kind is EventKind.VERDICT
    assert outcome.collisions == 0 and outcome.true_collisions == 0


async def nothing(_fleet: SimFleet, _mission: Mission) -> None:
    return None


def test_thirty_percent_loss_on_every_link_links(tmp_path: Path) -> None:
    outcome, fleet = fly(tmp_path, nothing, fleet_kw={"loss_pct": 30.0})
    assert_fully_linked(outcome, 4)
    lost, _ = fleet.server.fault_totals()
    sent = fleet.server.stats.datagrams_sent
    assert lost > 0.25 * sent  # the loss really happened (30 % of each direction)


def test_a_lost_vehicle_that_comes_back_rejoins_and_the_fleet_links(tmp_path: Path) -> None:
    """Vehicle 4 silent for 10 s: lost. Heard again, still airborne: re-engaged, it rejoins
    at the next phase and latches (one world: real latches, no virtual links)."""
    async def script(fleet: SimFleet, _mission: Mission) -> None:
        await asyncio.sleep(2.0)
        fleet.vehicle(4).inject(Fault.LINK_DOWN)
        await asyncio.sleep(10.0)
        fleet.vehicle(4).clear(Fault.LINK_DOWN)

    outcome, _ = fly(tmp_path, script)
    assert_fully_linked(outcome, 4)
    events = kinds(outcome)
    assert events.index(EventKind.VEHICLE_LOST) < events.index(EventKind.VEHICLE_REJOINED)
    assert EventKind.VEHICLE_BACK not in events  # it came back healthy: no "not rejoined"
    assert outcome.summary["latches"]["virtual"] == 0


def test_with_no_rejoin_a_returning_vehicle_stays_out(tmp_path: Path) -> None:
    async def script(fleet: SimFleet, _mission: Mission) -> None:
        await asyncio.sleep(2.0)
        fleet.vehicle(4).inject(Fault.LINK_DOWN)
        await asyncio.sleep(10.0)
        fleet.vehicle(4).clear(Fault.LINK_DOWN)

    outcome, _ = fly(tmp_path, script, rejoin=False)
    assert outcome.verdict == "partial" and outcome.summary["final_ensemble"] == [1, 2, 3]
    back = [e for e in outcome.events if e.kind is EventKind.VEHICLE_BACK]
    assert back and "--no-rejoin" in getattr(back[0], "note", "")


async def offboard_loss_everywhere(fleet: SimFleet, _mission: Mission) -> None:
    """Every vehicle deaf and mute for 1.5 s (above PX4's COM_OF_LOSS_T, 1 s; below the
    station's lost timeout, 3 s): every offboard-loss failsafe trips, nobody is lost."""
    await asyncio.sleep(2.0)
    fleet.inject(Fault.LINK_DOWN)
    await asyncio.sleep(1.5)
    for vehicle in fleet.vehicles:
        vehicle.clear(Fault.LINK_DOWN)


def test_every_offboard_loss_failsafe_is_reengaged_and_the_fleet_links(tmp_path: Path) -> None:
    outcome, _ = fly(tmp_path, offboard_loss_everywhere)
    assert_fully_linked(outcome, 4)
    failsafed = {f.vehicle for f in outcome.failsafes}
    recovered = {getattr(e, "vehicle", None) for e in outcome.events
                 if e.kind is EventKind.FAILSAFE_RECOVERED}
    assert failsafed == {1, 2, 3, 4} and failsafed <= recovered
    assert EventKind.VEHICLE_LOST not in kinds(outcome)


@pytest.mark.parametrize("policy", ["drop", "abort"])
def test_the_failsafe_policy_decides_and_the_verdict_says_so(tmp_path: Path, policy: str) -> None:
    outcome, _ = fly(tmp_path, offboard_loss_everywhere, on_failsafe=policy)
    assert not outcome.linked and outcome.verdict == "failed"
    assert outcome.failsafes and {f.action for f in outcome.failsafes} == {policy}
    assert EventKind.FAILSAFE_RECOVERED not in kinds(outcome)
    reasons = " ".join(outcome.reasons)
    if policy == "abort":
        assert "--on-failsafe abort" in reasons and "left offboard control" in reasons
    else:
        assert outcome.left_mission
        assert all("failsafe: left offboard control" in why
                   for why in outcome.left_mission.values())


def test_a_gps_loss_is_one_failsafe_and_the_vehicle_leaves_after_offboard_is_refused(
        tmp_path: Path) -> None:
    """PX4 without GNSS: after EKF2_NOAID_TOUT its position failsafe descends (LAND) and it
    refuses OFFBOARD (no position for velocity setpoints): the station tries 3 times, then
    the vehicle leaves. Once, not a failsafe storm (341 events before the fix)."""
    async def script(fleet: SimFleet, _mission: Mission) -> None:
        await asyncio.sleep(5.0)
        fleet.vehicle(2).inject(Fault.GPS_LOSS)

    outcome, _ = fly(tmp_path, script)
    assert outcome.verdict == "partial" and outcome.lost_vehicles == [2]
    assert [(f.vehicle, f.mode) for f in outcome.failsafes] == [(2, "LAND")]
    assert "not re-engaged after 3 tries" in outcome.left_mission[2]
    assert [c["result"] for c in outcome.commands_refused
            if c["command"] == "DO_SET_MODE"] == ["DENIED"] * 3


def test_a_vehicle_short_of_a_motor_falls_and_leaves_and_its_mate_pairs_again(
        tmp_path: Path) -> None:
    async def script(fleet: SimFleet, _mission: Mission) -> None:
        await asyncio.sleep(5.0)
        fleet.vehicle(3).inject(Fault.MOTOR_FAILURE, 1)

    outcome, fleet = fly(tmp_path, script)
    assert outcome.verdict == "partial" and outcome.lost_vehicles == [3]
    assert outcome.left_mission[3].startswith("fell: at ")
    assert fleet.vehicle(3).position_ned_m[2] > -0.5  # on the ground (NED down ~ 0)
    assert outcome.summary["final_ensemble"] == [1, 2, 4]
    assert outcome.phases[-1].duration_s is not None
    assert outcome.total_time_s < 150  # its mate did not wait out the phase timeout (300 s)


def test_a_steady_wind_over_the_fleet_drifts_it_and_it_still_links(tmp_path: Path) -> None:
    """1.5 m/s from the west on every vehicle from phase 1 on: each drifts downwind (the paper's
    P velocity loop leaves D w / (Kv + D), ~0.1 m/s), all alike, so the pairs link as in calm
    air and the fleet ends east of where the calm run ends."""
    async def gust(fleet: SimFleet, _mission: Mission) -> None:
        fleet.inject(Fault.WIND, 1.5, from_deg=270.0)

    calm, calm_fleet = fly(tmp_path / "calm", nothing)
    windy, windy_fleet = fly(tmp_path / "windy", gust)
    assert_fully_linked(windy, 4)
    assert len(windy.phases) == len(calm.phases)
    assert "injected wind 1.5" in "\n".join(windy_fleet.lines)

    def mean_east_m(fleet: SimFleet) -> float:
        return sum(float(v.position_ned_m[1]) for v in fleet.vehicles) / len(fleet.vehicles)

    assert mean_east_m(windy_fleet) > mean_east_m(calm_fleet) + 2.0
