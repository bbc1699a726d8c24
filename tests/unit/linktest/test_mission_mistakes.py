"""A scripted test's mistakes in using linktest, refused at the moment of the mistake with one
line naming what was wrong and what to do: faults named by a string or by nothing valid, a
fleet or a mission used before its `async with`, an unknown event, a misspelled match field.

Nothing here binds a socket: the mistakes are refused before anything would.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import linktest
from gcs.mission.events import EventKind
from linktest import Fault, Mission, NotEnteredError, SimFleet
from linktest.faults import as_fault
from linktest.mission import check_match, event_kind, match_fields

ALL_FAULTS = ("link_down, packet_loss, latency, gps_loss, motor_failure, low_battery, wind, "
              "refuse_latch, reboot, kill")


@pytest.mark.parametrize("name", ["kill", "KILL", " Kill "])
def test_a_fault_by_its_name_is_that_fault(name: str) -> None:
    assert as_fault(name) is Fault.KILL
    assert as_fault("link-down") is as_fault("link_down") is Fault.LINK_DOWN
    assert as_fault(Fault.WIND) is Fault.WIND


def test_an_unknown_fault_lists_the_faults() -> None:
    with pytest.raises(ValueError) as unknown:
        as_fault("kil")
    assert str(unknown.value) == f"unknown fault 'kil': one of {ALL_FAULTS}"
    with pytest.raises(TypeError) as wrong:
        as_fault(3)
    assert str(wrong.value) == (f"a fault is a linktest.Fault or its name ({ALL_FAULTS}), "
                                "got int 3")


def test_a_fault_value_that_is_no_number_is_a_type_error() -> None:
    fleet = SimFleet(count=2)
    with pytest.raises(TypeError, match=r"^packet_loss: value is a number, got str '30'$"):
        fleet.vehicle(1).inject("packet_loss", "30")  # type: ignore[arg-type]


def test_inject_before_the_fleet_is_entered_says_it_is_not_started() -> None:
    fleet = SimFleet(count=2)
    for inject in (lambda: fleet.vehicle(2).inject("kill"),
                   lambda: fleet.inject(Fault.LINK_DOWN),
                   lambda: fleet.vehicle(1).clear(Fault.WIND)):
        with pytest.raises(NotEnteredError) as exc:
            inject()
        assert "the SimFleet is not started: enter it first (`async with SimFleet(...) as " \
               "fleet:`" in str(exc.value)
    with pytest.raises(NotEnteredError, match=r"^sysid 2: inject\('kill'\): the SimFleet"):
        fleet.vehicle(2).inject("kill")
    with pytest.raises(NotEnteredError, match=r"^sysid 1: the SimFleet is not started"):
        _ = fleet.vehicle(1).gcs_port
    assert not fleet.vehicle(2).killed and fleet.vehicle(2).faults == set()


def test_a_mission_never_entered_says_so_for_every_step(tmp_path: Path) -> None:
    mission = Mission(SimFleet(count=2), out_dir=tmp_path / "run")

    async def steps() -> list[str]:
        said: list[str] = []
        for step in (lambda: mission.until("phase_started", phase=1),
                     mission.run_to_end, mission.preflight, mission.take_off):
            with pytest.raises(NotEnteredError) as exc:
                await step()
            said.append(str(exc.value))
        for call in (mission.start, mission.pause, mission.resume, mission.land,
                     mission.abort):
            with pytest.raises(NotEnteredError) as exc:
                call()
            said.append(str(exc.value))
        return said

    said = linktest.run(steps())
    assert said[0] == ("mission.until('phase_started'): the Mission is not entered: use it as "
                       "`async with Mission(...) as mission:` (the plugin enters its mission "
                       "fixture around an async test)")
    assert [s.split(":")[0] for s in said] == [
        "mission.until('phase_started')", "mission.run_to_end()", "mission.preflight()",
        "mission.until('offboard_entered')", "mission.start()", "mission.pause()",
        "mission.resume()", "mission.land()", "mission.abort()"]
    assert not (tmp_path / "run").exists()  # nothing flew, nothing was written


def test_an_unknown_event_lists_the_events() -> None:
    with pytest.raises(ValueError) as exc:
        event_kind("phase_start")
    text = str(exc.value)
    assert text.startswith("unknown event 'phase_start' (did you mean 'phase_started'?): the "
                           "events are collision, collision_reported, ")
    assert all(k.value in text for k in EventKind) and "\n" not in text
    assert event_kind("vehicle_lost") is EventKind.VEHICLE_LOST
    with pytest.raises(TypeError, match=r"an event is its events\.jsonl name"):
        event_kind(3)


def test_a_misspelled_match_field_lists_the_events_fields() -> None:
    with pytest.raises(ValueError) as exc:
        check_match(EventKind.PHASE_STARTED, {"phaze": 1})
    assert str(exc.value) == (
        "until('phase_started'): phase_started has no field phaze (did you mean phase?): its "
        "fields are phase, of, agents, pairs, unmated (the deadline is timeout_sim_s=)")
    with pytest.raises(ValueError, match="offboard_entered has no field phase: it has no "
                                         "fields to match"):
        check_match(EventKind.OFFBOARD_ENTERED, {"phase": 1})
    with pytest.raises(ValueError, match="has no field timeout: "):
        check_match(EventKind.VEHICLE_LOST, {"vehicle": 4, "timeout": 9})
    check_match(EventKind.VEHICLE_LOST, {"vehicle": 4})  # a field it has
    assert "t_s" not in match_fields(EventKind.PAIR_LINKED)
    assert match_fields(EventKind.VEHICLE_LOST)[0] == "vehicle"
