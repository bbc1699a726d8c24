"""Scenario files (linktest/scenario.py, docs/scenario-files.md): every kind of bad file is
refused in one line naming the file and the key, before anything flies; good files parse to
what they say; an outcome's missed expectations are one line each.

Nothing here flies: the outcomes are built from summary.json dicts (linktest.mission's
`outcome_of`), so each expectation is checked on both sides of its limit.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from gcs.guidance import GuidanceParams
from linktest.faults import Fault
from linktest.mission import outcome_of
from linktest.scenario import load_scenario
from linktest.scenario_spec import DEFAULT_SPEED_LIMIT_M_S, Expect, ScenarioError

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"
#: The smallest good scenario: one expectation.
MINIMAL = '[expect]\nverdict = "linked"\n'


def _load(tmp_path: Path, text: str, name: str = "bad.scenario.toml") -> Any:
    path = tmp_path / name
    path.write_text(text)
    return load_scenario(path)


def _refusal(tmp_path: Path, text: str) -> str:
    with pytest.raises(ScenarioError) as info:
        _load(tmp_path, text)
    message = str(info.value)
    assert "\n" not in message, "a refusal is one line"
    assert "Traceback" not in message
    return message


# --- good files -----------------------------------------------------------------------------
def test_the_examples_parse_to_what_they_say() -> None:
    files = sorted(EXAMPLES.glob("*.scenario.toml"))
    assert [f.name for f in files] == ["four_px4_link.scenario.toml",
                                       "lost_vehicle.scenario.toml",
                                       "packet_loss.scenario.toml"]
    plain = load_scenario(EXAMPLES / "four_px4_link.scenario.toml")
    assert plain.name == "four_px4_link"
    assert (plain.fleet.count, plain.fleet.autopilot, plain.fleet.seed) == (4, "px4", 1)
    assert plain.faults == ()
    assert plain.expect.verdict == "linked" and plain.expect.phases == 2
    lost = load_scenario(EXAMPLES / "lost_vehicle.scenario.toml")
    (fault,) = lost.faults
    assert (fault.kind, fault.vehicle, fault.phase, fault.at_s) == (Fault.LINK_DOWN, 2, 1, 5.0)
    assert lost.expect.lost_vehicles == (2,) and lost.expect.verdict == "partial"
    loss = load_scenario(EXAMPLES / "packet_loss.scenario.toml")
    assert loss.fleet.loss_pct == 30.0
    (burst,) = loss.faults
    assert (burst.kind, burst.value, burst.clear_at_s) == (Fault.PACKET_LOSS, 60.0, 6.0)


def test_defaults_are_the_command_lines(tmp_path: Path) -> None:
    s = _load(tmp_path, MINIMAL, "min.scenario.toml")
    assert s.name == "min"
    assert (s.fleet.count, s.fleet.seed, s.fleet.autopilot, s.fleet.latches) == (4, 1, "px4",
                                                                                 True)
    assert (s.mission.altitude_m, s.mission.phase_timeout_s, s.mission.lost_timeout_s,
            s.mission.on_failsafe, s.mission.timeout_s) == (10.0, 300.0, 3.0, "reengage", 1200.0)
    assert s.guidance == GuidanceParams(speed_limit_m_s=DEFAULT_SPEED_LIMIT_M_S)
    assert s.expect == Expect(verdict="linked")


def test_every_key_of_every_table_is_read(tmp_path: Path) -> None:
    s = _load(tmp_path, """
description = "all of it"
[fleet]
count = 6
autopilot = "ardupilot"
seed = 7
latches = false
capture_distance_m = 0.2
estimator_noise = "px4-sih"
loss_pct = 5
latency_ms = 20.5
[mission]
altitude_m = 15
phase_timeout_s = 100
preflight_timeout_s = 30
lost_timeout_s = 2
on_failsafe = "drop"
rejoin = false
land = true
timeout_s = 500
[guidance]
Wa = 2
Wr = 400
Wf = 0.25
K = 0.2
delta = 0.1
speed_limit_m_s = "off"
approach_floor_m_s = 0.3
position_sigma_m = 0.5
proximity_sigmas = 3
link_on = "latch"
sweep_m_s = 0.4
[[fault]]
kind = "motor_failure"
vehicle = 3
phase = 2
at_s = 0
value = 4
[[fault]]
kind = "packet_loss"
vehicle = "all"
value = 20
at_s = 1.5
clear_at_s = 9
[[fault]]
kind = "reboot"
vehicle = 2
at_s = 20
[expect]
linked = false
verdict = "failed"
max_total_time_s = 400
min_separation_m = 0.5
lost_vehicles = [3, 1]
max_collisions = 0
max_true_collisions = 1
phases = 3
max_failsafes = 2
max_commands_refused = 0
""", "all.scenario.toml")
    assert s.description == "all of it"
    assert s.fleet.count == 6 and s.fleet.autopilot == "ardupilot" and not s.fleet.latches
    assert (s.fleet.capture_distance_m, s.fleet.estimator_noise, s.fleet.loss_pct,
            s.fleet.latency_ms) == (0.2, "px4-sih", 5.0, 20.5)
    assert s.mission.on_failsafe == "drop" and s.mission.land and not s.mission.rejoin
    assert (s.mission.preflight_timeout_s, s.mission.timeout_s) == (30.0, 500.0)
    assert s.guidance == GuidanceParams(Wa=2, Wr=400, Wf=0.25, K=0.2, delta=0.1,
                                        speed_limit_m_s=None, approach_floor_m_s=0.3,
                                        position_sigma_m=0.5, proximity_sigmas=3,
                                        link_on="latch", sweep_m_s=0.4)
    motor, loss, reboot = s.faults
    assert (reboot.kind, reboot.value) == (Fault.REBOOT, None)
    assert (motor.index, motor.kind, motor.vehicle, motor.phase, motor.value) == (
        1, Fault.MOTOR_FAILURE, 3, 2, 4.0)
    assert (loss.index, loss.vehicle, loss.phase, loss.clear_at_s) == (2, None, 1, 9.0)
    assert s.expect.lost_vehicles == (3, 1) and s.expect.max_true_collisions == 1


def test_positions_are_found_beside_the_file_and_set_the_count(tmp_path: Path) -> None:
    (tmp_path / "starts").mkdir()
    (tmp_path / "starts" / "three.json").write_text(json.dumps([[0, 0], [10, 0], [0, 10]]))
    s = _load(tmp_path, '[fleet]\npositions = "starts/three.json"\n' + MINIMAL, "p.scenario.toml")
    assert s.fleet.positions == (tmp_path / "starts" / "three.json").resolve()
    assert s.fleet.count == 3
    message = _refusal(tmp_path, '[fleet]\npositions = "starts/three.json"\ncount = 4\n'
                       + MINIMAL)
    assert message == ("bad.scenario.toml: fleet.count: 4 vehicles, but the positions file has "
                       "3 start positions")


# --- bad files: one line naming the file and the key ------------------------------------------
BAD = [
    # (what is wrong, the file, the start of the one line)
    ("unknown top-level key", 'colour = "red"\n' + MINIMAL,
     "bad.scenario.toml: colour: unknown key (known: description, fleet,"),
    ("unknown key in a table", "[fleet]\ncolour = 1\n" + MINIMAL,
     "bad.scenario.toml: fleet.colour: unknown key (known: count, autopilot,"),
    ("a table that is a value", "fleet = 3\n" + MINIMAL,
     "bad.scenario.toml: fleet: must be a table ([fleet]), got an integer (3)"),
    ("a boolean for a count", "[fleet]\ncount = true\n" + MINIMAL,
     "bad.scenario.toml: fleet.count: must be a whole number, got a boolean (true)"),
    ("a float for a count", "[fleet]\ncount = 2.5\n" + MINIMAL,
     "bad.scenario.toml: fleet.count: must be a whole number, got a float (2.5)"),
    ("no vehicles", "[fleet]\ncount = 0\n" + MINIMAL,
     "bad.scenario.toml: fleet.count: must be at least 1, got 0 (allowed: 1 to 254)"),
    ("more vehicles than sysids", "[fleet]\ncount = 255\n" + MINIMAL,
     "bad.scenario.toml: fleet.count: must be at most 254, got 255"),
    ("an unknown autopilot", '[fleet]\nautopilot = "betaflight"\n' + MINIMAL,
     "bad.scenario.toml: fleet.autopilot: must be one of px4, ardupilot, got 'betaflight'"),
    ("an unknown estimator noise", '[fleet]\nestimator_noise = "loud"\n' + MINIMAL,
     "bad.scenario.toml: fleet.estimator_noise: must be one of off, px4-sih, rtk, custom"),
    ("loss above 100 %", "[fleet]\nloss_pct = 101\n" + MINIMAL,
     "bad.scenario.toml: fleet.loss_pct: must be at most 100, got 101"),
    ("a negative seed", "[fleet]\nseed = -1\n" + MINIMAL,
     "bad.scenario.toml: fleet.seed: must be at least 0, got -1"),
    ("a missing positions file", '[fleet]\npositions = "none.json"\n' + MINIMAL,
     "bad.scenario.toml: fleet.positions: positions file"),
    ("a string for a number", '[mission]\naltitude_m = "high"\n' + MINIMAL,
     "bad.scenario.toml: mission.altitude_m: must be a number, got a string ('high')"),
    ("an altitude out of range", "[mission]\naltitude_m = 0.5\n" + MINIMAL,
     "bad.scenario.toml: mission.altitude_m: must be at least 1, got 0.5 (allowed: 1 to 500 m)"),
    ("a zero deadline", "[mission]\ntimeout_s = 0\n" + MINIMAL,
     "bad.scenario.toml: mission.timeout_s: must be positive, got 0"),
    ("an unknown failsafe policy", '[mission]\non_failsafe = "panic"\n' + MINIMAL,
     "bad.scenario.toml: mission.on_failsafe: must be one of reengage, drop, abort, got 'panic'"),
    ("a number for a boolean", "[mission]\nland = 1\n" + MINIMAL,
     "bad.scenario.toml: mission.land: must be true or false, got an integer (1)"),
    ("a zero gain", "[guidance]\nK = 0\n" + MINIMAL,
     "bad.scenario.toml: guidance.K: K must be positive, got 0"),
    ("an unknown guidance key", "[guidance]\nk = 0.1\n" + MINIMAL,
     "bad.scenario.toml: guidance.k: unknown key (known: Wa, Wr, Wf, K, delta,"),
    ("a word for a required gain", '[guidance]\ndelta = "off"\n' + MINIMAL,
     "bad.scenario.toml: guidance.delta: must be a number, got a string ('off')"),
    ("a word other than off", '[guidance]\nspeed_limit_m_s = "none"\n' + MINIMAL,
     "bad.scenario.toml: guidance.speed_limit_m_s: must be a number or 'off'"),
    ("gains that do not go together", "[guidance]\nsweep_m_s = 0.5\n" + MINIMAL,
     "bad.scenario.toml: guidance: sweep_m_s needs link_on 'latch'"),
    ("a fault for a vehicle that does not exist",
     '[[fault]]\nkind = "kill"\nvehicle = 1\nat_s = 1\n'
     '[[fault]]\nkind = "kill"\nvehicle = 9\nat_s = 1\n' + MINIMAL,
     "bad.scenario.toml: fault[2].vehicle: no vehicle 9 in a fleet of 4 (sysids 1-4)"),
    ("vehicle 0", '[[fault]]\nkind = "kill"\nvehicle = 0\nat_s = 1\n' + MINIMAL,
     "bad.scenario.toml: fault[1].vehicle: no vehicle 0 in a fleet of 4"),
    ("a vehicle neither a sysid nor all", '[[fault]]\nkind = "kill"\nvehicle = "two"\nat_s = 1\n'
     + MINIMAL, "bad.scenario.toml: fault[1].vehicle: must be a sysid or \"all\", got a string"),
    ("a time in the past", '[[fault]]\nkind = "kill"\nvehicle = 1\nat_s = -2\n' + MINIMAL,
     "bad.scenario.toml: fault[1].at_s: must not be negative, got -2"),
    ("a time past the run's deadline",
     '[mission]\ntimeout_s = 100\n[[fault]]\nkind = "kill"\nvehicle = 1\nat_s = 100\n' + MINIMAL,
     "bad.scenario.toml: fault[1].at_s: 100 s is past the run's deadline (mission.timeout_s "
     "100 s)"),
    ("a missing kind", "[[fault]]\nvehicle = 1\nat_s = 1\n" + MINIMAL,
     "bad.scenario.toml: fault[1].kind: missing (every [[fault]] needs kind, vehicle and at_s)"),
    ("a missing vehicle", '[[fault]]\nkind = "kill"\nat_s = 1\n' + MINIMAL,
     "bad.scenario.toml: fault[1].vehicle: missing"),
    ("an unknown kind", '[[fault]]\nkind = "fire"\nvehicle = 1\nat_s = 1\n' + MINIMAL,
     "bad.scenario.toml: fault[1].kind: must be one of link_down, packet_loss, latency,"),
    ("an unknown fault key",
     '[[fault]]\nkind = "kill"\nvehicle = 1\nat_s = 1\nduration_s = 3\n' + MINIMAL,
     "bad.scenario.toml: fault[1].duration_s: unknown key (known: at_s, phase, vehicle,"),
    ("a phase the fleet does not fly",
     '[[fault]]\nkind = "kill"\nvehicle = 1\nat_s = 1\nphase = 3\n' + MINIMAL,
     "bad.scenario.toml: fault[1].phase: a fleet of 4 flies 2 phases, got phase 3"),
    ("phase 0", '[[fault]]\nkind = "kill"\nvehicle = 1\nat_s = 1\nphase = 0\n' + MINIMAL,
     "bad.scenario.toml: fault[1].phase: must be at least 1, got 0"),
    ("a loss without its amount", '[[fault]]\nkind = "packet_loss"\nvehicle = 1\nat_s = 1\n'
     + MINIMAL, "bad.scenario.toml: fault[1].value: missing: packet_loss needs a value "
     "(0 to 100 %)"),
    ("a loss above 100 %",
     '[[fault]]\nkind = "packet_loss"\nvehicle = 1\nat_s = 1\nvalue = 150\n' + MINIMAL,
     "bad.scenario.toml: fault[1].value: must be at most 100, got 150"),
    ("a motor that does not exist",
     '[[fault]]\nkind = "motor_failure"\nvehicle = 1\nat_s = 1\nvalue = 9\n' + MINIMAL,
     "bad.scenario.toml: fault[1].value: must be at most 8, got 9"),
    ("half a motor",
     '[[fault]]\nkind = "motor_failure"\nvehicle = 1\nat_s = 1\nvalue = 1.5\n' + MINIMAL,
     "bad.scenario.toml: fault[1].value: must be a whole number, got a float (1.5)"),
    ("a value for a fault that takes none",
     '[[fault]]\nkind = "gps_loss"\nvehicle = 1\nat_s = 1\nvalue = 1\n' + MINIMAL,
     "bad.scenario.toml: fault[1].value: gps_loss takes no value"),
    ("a clear before the fault",
     '[[fault]]\nkind = "gps_loss"\nvehicle = 1\nat_s = 3\nclear_at_s = 3\n' + MINIMAL,
     "bad.scenario.toml: fault[1].clear_at_s: must be after at_s (3 s), got 3"),
    ("a reboot too long",
     '[[fault]]\nkind = "reboot"\nvehicle = 1\nat_s = 1\nvalue = 601\n' + MINIMAL,
     "bad.scenario.toml: fault[1].value: must be at most 600, got 601"),
    ("a reboot undone", '[[fault]]\nkind = "reboot"\nvehicle = 1\nat_s = 1\nclear_at_s = 5\n'
     + MINIMAL, "bad.scenario.toml: fault[1].clear_at_s: reboot cannot be undone"),
    ("a kill undone", '[[fault]]\nkind = "kill"\nvehicle = 1\nat_s = 1\nclear_at_s = 5\n'
     + MINIMAL, "bad.scenario.toml: fault[1].clear_at_s: kill cannot be undone"),
    ("faults that are not tables", 'fault = ["kill"]\n' + MINIMAL,
     "bad.scenario.toml: fault: must be an array of tables ([[fault]])"),
    ("no expectations", "[fleet]\ncount = 2\n",
     "bad.scenario.toml: expect: missing: a scenario checks at least one expectation"),
    ("empty expectations", "[expect]\n",
     "bad.scenario.toml: expect: empty: a scenario checks at least one expectation"),
    ("an unknown expectation", "[expect]\nlinked = true\nfast = true\n",
     "bad.scenario.toml: expect.fast: unknown key (known: linked, verdict,"),
    ("an unknown verdict", '[expect]\nverdict = "ok"\n',
     "bad.scenario.toml: expect.verdict: must be one of linked, partial, failed, got 'ok'"),
    ("contradicting expectations", '[expect]\nlinked = true\nverdict = "partial"\n',
     "bad.scenario.toml: expect.verdict: 'partial' contradicts expect.linked = true"),
    ("a lost vehicle that does not exist", "[expect]\nlost_vehicles = [2, 5]\n",
     "bad.scenario.toml: expect.lost_vehicles[2]: must be at most 4, got 5"),
    ("a lost vehicle twice", "[expect]\nlost_vehicles = [2, 2]\n",
     "bad.scenario.toml: expect.lost_vehicles[1]: vehicle 2 twice"),
    ("lost vehicles not a list", "[expect]\nlost_vehicles = 2\n",
     "bad.scenario.toml: expect.lost_vehicles: must be an array of sysids, got an integer (2)"),
    ("more phases than the fleet flies", "[expect]\nphases = 3\n",
     "bad.scenario.toml: expect.phases: must be at most 2, got 3"),
    ("a negative tally", "[expect]\nmax_collisions = -1\n",
     "bad.scenario.toml: expect.max_collisions: must be at least 0, got -1"),
    ("not TOML", "[fleet\ncount = 4\n", "bad.scenario.toml: not valid TOML: "),
]


@pytest.mark.parametrize(("text", "start"), [(t, s) for _w, t, s in BAD],
                         ids=[w for w, _t, _s in BAD])
def test_a_bad_file_is_refused_in_one_line_naming_the_key(tmp_path: Path, text: str,
                                                          start: str) -> None:
    assert _refusal(tmp_path, text).startswith(start)


def test_an_unreadable_or_binary_file_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"^gone\.scenario\.toml: cannot be read: "):
        load_scenario(tmp_path / "gone.scenario.toml")
    (tmp_path / "bin.scenario.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ScenarioError, match=r"^bin\.scenario\.toml: is not UTF-8 text$"):
        load_scenario(tmp_path / "bin.scenario.toml")


def test_the_file_is_named_as_the_caller_shows_it(tmp_path: Path) -> None:
    path = tmp_path / "x.scenario.toml"
    path.write_text("[fleet]\ncount = 0\n" + MINIMAL)
    with pytest.raises(ScenarioError, match=r"^suite/x\.scenario\.toml: fleet\.count: "):
        load_scenario(path, "suite/x.scenario.toml")


# --- expectations ---------------------------------------------------------------------------
def _outcome(**summary: Any) -> Any:
    base: dict[str, Any] = {"linked": True, "outcome": "linked", "reasons": [],
                            "phases": [{"index": 1, "duration_s": 20.0},
                                       {"index": 2, "duration_s": 21.0}],
                            "total_time_s": 51.0, "min_nonmate_separation_m": 3.5,
                            "collisions": 0, "lost_vehicles": []}
    return outcome_of({**base, **summary}, [], Path("run"), true_collisions=0)


def test_an_outcome_within_every_expectation_passes() -> None:
    expect = Expect(linked=True, verdict="linked", max_total_time_s=51.0, min_separation_m=3.5,
                    lost_vehicles=(), max_collisions=0, max_true_collisions=0, phases=2,
                    max_failsafes=0, max_commands_refused=0)
    assert expect.failures(_outcome()) == []


def test_each_missed_expectation_is_one_line_naming_it() -> None:
    outcome = _outcome(linked=False, outcome="partial", reasons=["3 of 4 vehicles linked"],
                       total_time_s=131.2, min_nonmate_separation_m=0.4, collisions=2,
                       lost_vehicles=[3], phases=[{"index": 1, "duration_s": 20.0}],
                       commands_refused=[{"command": "pause"}])
    expect = Expect(linked=True, verdict="linked", max_total_time_s=120.0,
                    min_separation_m=1.0, lost_vehicles=(), max_collisions=1, phases=2,
                    max_commands_refused=0)
    assert expect.failures(outcome) == [
        "expect.linked: false, expected true (3 of 4 vehicles linked)",
        "expect.verdict: 'partial', expected 'linked' (3 of 4 vehicles linked)",
        "expect.max_total_time_s: 131.2 s > 120 s",
        "expect.min_separation_m: 0.4 m < 1 m",
        "expect.lost_vehicles: [3], expected []",
        "expect.max_collisions: 2 > 1",
        "expect.max_commands_refused: 1 > 0",
        "expect.phases: 1 phases flown, expected 2",
    ]


def test_lost_vehicles_compare_as_sets_and_separation_needs_a_measure() -> None:
    assert Expect(lost_vehicles=(3, 1)).failures(_outcome(lost_vehicles=[1, 3])) == []
    assert Expect(min_separation_m=1.0).failures(_outcome(min_nonmate_separation_m=None)) == [
        "expect.min_separation_m: no separation was measured"]


def test_a_px4_only_fault_on_an_ardupilot_fleet_is_refused_before_flying(tmp_path: Path) -> None:
    text = ('[fleet]\nautopilot = "ardupilot"\n[[fault]]\nkind = "gps_loss"\nvehicle = 1\n'
            'at_s = 1.0\n' + MINIMAL)
    with pytest.raises(ScenarioError) as bad:
        _load(tmp_path, text)
    assert str(bad.value) == ("bad.scenario.toml: fault[1].kind: gps_loss: link-sim's "
                              "ArduCopter has no EKF or battery failsafe to answer it")
