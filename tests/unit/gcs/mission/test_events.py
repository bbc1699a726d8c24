# ruff: noqa: E501 - the lines are events.jsonl's, one a line
"""Typed mission events (gcs.mission.events): every kind has its dataclass, and the lines the
station and the simulator wrote before the events were typed read back into those classes and
write out again byte for byte; the terminal shows what it showed for them."""

from __future__ import annotations

import json

import pytest

from gcs.mission import EventKind, event_from_json
from gcs.mission.events import (
    EVENT_CLASSES,
    EventFormatError,
    MissionEvent,
    PairLinked,
    PhaseStarted,
)
from gcs.report.console import progress_printer

#: events.jsonl lines as recorded by MAVLink runs of the integration tests (the last few
#: written from the emitting code), and the terminal line each must print (None: no line):
#: the typed events keep that format.
OLD_LINES: list[tuple[str, str | None]] = [
    ('{"t_s": 16.806544, "event": "duplicate_sysid", "vehicle": 3, "kept": ["127.0.0.1", 44749], "other": ["127.0.0.1", 51459], "reason": "two sources claim vehicle sysid 3: 127.0.0.1:44749 (kept) and 127.0.0.1:51459 - two vehicles with one sysid, or a spoofer; give every vehicle its own sysid (and use --signing-key)"}',
     'DUPLICATE SYSID: two sources claim vehicle sysid 3: 127.0.0.1:44749 (kept) and 127.0.0.1:51459 - two vehicles with one sysid, or a spoofer; give every vehicle its own sysid (and use --signing-key)'),
    ('{"t_s": 111.060825, "event": "end_confirmed", "what": "HOLD", "confirmed": [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16], "unconfirmed": []}',
     None),
    ('{"t_s": 21.411407, "event": "failsafe", "vehicle": 1, "mode": "HOLD", "reason": "left offboard control (mode HOLD); last STATUSTEXT: Failsafe: offboard signal lost, Hold activated", "action": "reengage", "statustext": "Failsafe: offboard signal lost, Hold activated"}',
     'FAILSAFE: vehicle 1 left offboard control (mode HOLD); last STATUSTEXT: Failsafe: offboard signal lost, Hold activated: reengage'),
    ('{"t_s": 21.451239, "event": "failsafe_recovered", "vehicle": 1, "attempt": 1}',
     'vehicle 1 follows the setpoints again (try 1)'),
    ('{"t_s": 19.472725, "event": "fleet_heard", "silent_wall_s": 0.002}',
     'vehicles heard again after 0.0 s (wall) of silence'),
    ('{"t_s": 19.449668, "event": "fleet_silent", "silent_wall_s": 0.425}',
     None),
    ('{"t_s": 19.374428, "event": "hold", "reason": "mission aborted: abort from the operator (MQTT command \'op-abort\': acl test)", "failed": []}',
     "HOLD: mission aborted: abort from the operator (MQTT command 'op-abort': acl test)"),
    ('{"t_s": 110.557934, "event": "latch_engaged", "pair": [[1, 2, 3, 7, 8, 9, 12, 15], [4, 5, 6, 10, 11, 13, 14, 16]], "vehicles": [3, 14]}',
     None),
    ('{"t_s": 18.851231, "event": "mission_aborted", "reason": "abort from the operator (MQTT command \'op-abort\': acl test)"}',
     "mission aborted: abort from the operator (MQTT command 'op-abort': acl test)"),
    ('{"t_s": 110.554908, "event": "mission_completed", "phases": 4, "ensemble": [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16]}',
     None),
    ('{"t_s": 18.368062, "event": "mission_paused"}',
     None),
    ('{"t_s": 18.37073, "event": "mission_resumed", "paused_s": 0.0010435500007588416}',
     None),
    ('{"t_s": 16.416605, "event": "mission_started", "vehicles": [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16], "phases": 4}',
     None),
    ('{"t_s": 16.958846, "event": "offboard_entered"}',
     "every vehicle follows the ground station's setpoints"),
    ('{"t_s": 110.481461, "event": "pair_linked", "phase": 4, "pair": [[1, 2, 3, 7, 8, 9, 12, 15], [4, 5, 6, 10, 11, 13, 14, 16]], "distance_m": 0.04993310752228917, "by": "distance"}',
     '  linked [1, 2, 3, 7, 8, 9, 12, 15] + [4, 5, 6, 10, 11, 13, 14, 16] at 5.0 cm'),
    ('{"t_s": 110.554908, "event": "phase_completed", "phase": 4, "duration_s": 19.817683579999823}',
     'phase 4 complete in 19.8 s'),
    ('{"t_s": 16.416605, "event": "phase_started", "phase": 1, "of": 4, "agents": [[1], [2], [3], [4], [5], [6], [7], [8], [9], [10], [11], [12], [13], [14], [15], [16]], "pairs": [[[1], [12]], [[2], [15]], [[3], [8]], [[4], [6]], [[5], [16]], [[7], [9]], [[10], [14]], [[11], [13]]], "unmated": []}',
     'phase 1/4: 16 agents, 8 pair(s)'),
    ('{"t_s": 8.736826, "event": "preflight_ok", "vehicles": [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16], "reference": [47.3982023, 8.546853, 488.00100000000003]}',
     'preflight OK: 16 vehicles, GPS, home and pre-arm checks'),
    ('{"t_s": 7.723807, "event": "ready", "vehicles": [1, 2, 3, 4]}',
     None),
    ('{"t_s": 32.411059, "event": "route_changed", "vehicle": 4, "old": ["127.0.0.1", 39950], "new": ["127.0.0.1", 43308]}',
     'vehicle 4 now heard from 127.0.0.1:43308'),
    ('{"t_s": 20.4, "event": "other_ground_station", "station": "ground station sysid 255 compid 190 (heard through vehicle sysid 1; commanding vehicle sysid 1: DO_SET_MODE)", "network": 0, "sysid": 255, "compid": 190, "addresses": [], "via": [1], "commanded": [1], "commanding": true, "action": "reengage"}',
     None),
    ('{"t_s": 18.176147, "event": "station_stalled", "wall_s": 1.009, "note": "silence during the stall does not count against the vehicles"}',
     'the station stalled for 1.01 s (wall); silence during the stall does not count against the vehicles'),
    ('{"t_s": 24.5, "event": "station_late", "age_s": 0.11, "setpoint_life_s": 0.921, "wall_s": 0.103, "note": "over the 0.5 s it steers by: holding the fleet until it has caught up"}',
     'the station is late: its freshest telemetry is 0.11 s old and its last setpoint lasted 0.92 s (simulated; 0.10 s wall); over the 0.5 s it steers by: holding the fleet until it has caught up'),
    ('{"t_s": 15.219828, "event": "takeoff_complete", "altitude_m": 10.0}',
     'every vehicle at 10 m'),
    ('{"t_s": 32.485993, "event": "vehicle_back", "vehicle": 4, "note": "not rejoined: it rebooted"}',
     'vehicle 4 is back (not rejoined: it rebooted)'),
    ('{"t_s": 21.429276, "event": "vehicle_held", "vehicle": 4, "reason": "telemetry older than 0.5 s"}',
     'holding vehicle 4: telemetry older than 0.5 s'),
    ('{"t_s": 32.436309, "event": "vehicle_lost", "vehicle": 4, "reason": "failsafe: rebooted (its boot time went back); last STATUSTEXT: Armed by external command"}',
     'LOST vehicle 4: failsafe: rebooted (its boot time went back); last STATUSTEXT: Armed by external command; the mission goes on without it'),
    ('{"t_s": 66.829487, "event": "verdict", "outcome": "partial", "linked": false, "final_ensemble": [1, 2, 3], "reasons": ["3 of 4 vehicles linked; left the mission: 4: failsafe: rebooted (its boot time went back); last STATUSTEXT: Armed by external command"]}',
     None),
    ('{"t_s": 91.705811, "event": "virtual_link", "pair": [[1, 2, 3, 1003], [1001, 1002]], "reason": "vehicle sysid 3 and vehicle network 1 sysid 1 are on different networks: no physical latch, the pair flies one command"}',
     '  virtual link [1, 2, 3, 1003] + [1001, 1002] (vehicle sysid 3 and vehicle network 1 sysid 1 are on different networks: no physical latch, the pair flies one command)'),
    ('{"t_s": 12.5, "event": "collision", "vehicles": [2, 3], "radius_m": 0.3}',
     'COLLISION: vehicles [2, 3] closer than 0.3 m'),
    ('{"t_s": 40.25, "event": "latch_not_engaged", "pair": [[1, 2], [3]], "vehicles": [2, 3], "reason": "armed 15 s ago, no LATCH report puts them in one group"}',
     '  LATCH NOT ENGAGED [1, 2] + [3]: armed 15 s ago, no LATCH report puts them in one group'),
    ('{"t_s": 131.0, "event": "landed", "vehicles": [1, 2, 3, 4]}',
     'landed and disarmed: 4 vehicles'),
    ('{"t_s": 35.5, "event": "vehicle_rejoined", "vehicle": 4, "was": "silent for 3.1 s", "note": "back in the mission from the next phase"}',
     'vehicle 4 rejoins the mission at the next phase'),
    ('{"t_s": 22.75, "event": "collision_reported", "vehicles": [1, 5], "distance_m": 0.21, "reported_by": 5}',
     'COLLISION reported by vehicle 5: vehicles [1, 5] at 0.21 m'),
    ('{"t_s": 19.374428, "event": "hold", "reason": "mission failed: offboard: not following setpoints: vehicle sysid 2 in POSCTL", "failed": ["vehicle sysid 2: no answer to MAV_CMD_DO_SET_MODE after 3 tries"]}',
     'HOLD: mission failed: offboard: not following setpoints: vehicle sysid 2 in POSCTL (not acknowledged: vehicle sysid 2: no answer to MAV_CMD_DO_SET_MODE after 3 tries)'),
    ('{"t_s": 70.5, "event": "end_confirmed", "what": "HOLD", "confirmed": [1], "unconfirmed": [2, 3]}',
     'HOLD NOT confirmed by vehicle(s) [2, 3]'),
]


def test_every_kind_has_a_class_and_an_old_line() -> None:
    assert set(EVENT_CLASSES) == set(EventKind)
    assert all(cls.kind is kind for kind, cls in EVENT_CLASSES.items())
    assert {json.loads(line)["event"] for line, _ in OLD_LINES} == {k.value for k in EventKind}


@pytest.mark.parametrize(("line", "shown"), OLD_LINES)
def test_an_old_line_round_trips(line: str, shown: str | None) -> None:
    event = event_from_json(json.loads(line))
    assert isinstance(event, EVENT_CLASSES[EventKind(json.loads(line)["event"])])
    assert json.dumps(event.to_json()) == line  # what events.jsonl and MQTT carry
    printed: list[str] = []
    progress_printer(quiet=False, out=printed.append)(event)
    assert printed == ([] if shown is None else [f"[{event.t_s:7.1f} s] {shown}"])


def test_readers_use_attributes() -> None:
    event = event_from_json(json.loads(OLD_LINES[14][0]))
    assert isinstance(event, PairLinked)
    assert event.phase == 4 and event.pair[0] == [1, 2, 3, 7, 8, 9, 12, 15]
    assert event.by == "distance" and event.kind is EventKind.PAIR_LINKED
    started = PhaseStarted(1.5, phase=1, of=1, agents=[[1], [2]], pairs=[[[1], [2]]], unmated=[])
    assert started.to_json() == {"t_s": 1.5, "event": "phase_started", "phase": 1, "of": 1,
                                 "agents": [[1], [2]], "pairs": [[[1], [2]]], "unmated": []}
    # An MQTT event payload reads back too (its seq left out).
    assert event_from_json({"seq": 3, **started.to_json()}) == started


def test_a_standoff_link_names_its_separation_and_round_trips() -> None:
    line = ('{"t_s": 40.5, "event": "pair_linked", "phase": 1, "pair": [[1], [2]], '
            '"distance_m": 1.66, "by": "standoff", "separation_m": 1.67}')
    event = event_from_json(json.loads(line))
    assert isinstance(event, PairLinked) and event.separation_m == 1.67
    assert json.dumps(event.to_json()) == line
    printed: list[str] = []
    progress_printer(quiet=False, out=printed.append)(event)
    assert printed == ["[   40.5 s]   linked [1] + [2] at 166.0 cm: a standoff link (no latch), "
                       "flown 1.67 m apart"]


@pytest.mark.parametrize("data", [
    {"t_s": 1.0, "event": "no_such_kind"},
    {"event": "mission_paused"},
    {"t_s": 1.0, "event": "vehicle_lost", "vehicle": 2},  # no reason
    {"t_s": 1.0, "event": "mission_paused", "extra": 1},
    {"t_s": float("nan"), "event": "mission_paused"},
])
def test_what_is_no_event_is_refused(data: dict[str, object]) -> None:
    with pytest.raises(EventFormatError):
        event_from_json(data)  # type: ignore[arg-type]


def test_events_are_frozen() -> None:
    event: MissionEvent = event_from_json({"t_s": 1.0, "event": "mission_paused"})
    with pytest.raises(AttributeError):
        event.t_s = 2.0  # type: ignore[misc]
