"""The station's verdict under the faults real flights bring, over real UDP against
real `link-sim` subprocesses: the station or the fleet stopped and continued, a vehicle
rebooted (a process restarted), a foreign clock, a spoofer, two fleets with one set of sysids,
a flood from many sources. (Loss, a vehicle lost and back, --no-rejoin and the failsafe
policies are scripted tests on the virtual clock now: test_mission_scripted.py.) Each test
asserts the outcome and the exit status, not only the absence of a traceback.

The station binds port 0 (the OS chooses) and says which; the fleet is started after it,
sending there. Wall-clock sleeps here are the faults themselves (how long a process stays
stopped), never a wait for physics.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.integration.faults import flood_from_new_ports
from tests.integration.gcs_fixtures import (
    LINK_DEMO,
    SPEED,
    Program,
    Station,
    fleet,
    read_events,
    read_summary,
)
from tests.integration.sim_fixtures import LINK_SIM

pytestmark = pytest.mark.integration


def kinds(out: Path) -> list[str]:
    return [e["event"] for e in read_events(out)]


def assert_fully_linked(out: Path, count: int) -> dict[str, Any]:
    summary = read_summary(out)
    assert summary["outcome"] == "linked", summary["reasons"]
    assert summary["linked"] is True
    assert summary["final_ensemble"] == list(range(1, count + 1))
    assert summary["lost_vehicles"] == []
    assert summary["end_unconfirmed"] == []
    last = read_events(out)[-1]  # the verdict is the last event, as in summary.json
    assert last["event"] == "verdict" and last["outcome"] == "linked" and last["linked"] is True
    return summary


#: Vehicles 1-3 in one fleet, 4 in a process of its own (so that it can stop or die alone).
SPLIT_POSITIONS = [[0.0, 0.0], [12.0, 0.0], [0.0, 14.0], [14.0, 16.0]]


def lone_vehicle(station: Station, tmp_path: Path, *extra: str) -> list[str]:
    """The argv of vehicle 4 (instance 3) as its own `link-sim vehicle` process, beside a
    3-vehicle fleet started with positions=SPLIT_POSITIONS and tmp=tmp_path."""
    return [*LINK_SIM, "vehicle", "--instance", "3", "--speed", f"{SPEED:g}", "--positions",
            str(tmp_path / "positions.json"), "--gcs-port", str(station.port),
            "--gcs-local-base-port", "0", "--no-api-links", *extra]


def stop_for(proc: Any, wall_s: float) -> None:
    """SIGSTOP a process for wall_s seconds of wall time (the fault), then SIGCONT."""
    os.kill(proc.pid, signal.SIGSTOP)
    try:
        time.sleep(wall_s)
    finally:
        os.kill(proc.pid, signal.SIGCONT)


def udp_to(port: int, data: bytes) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(data, ("127.0.0.1", port))


def test_a_stalled_station_is_a_stall_not_every_vehicle_lost(tmp_path: Path) -> None:
    """1 s of wall time stopped at 10x: 10 s of the fleet's time without setpoints. Every
    vehicle's offboard-loss failsafe trips; the station sees its own stall, loses nobody,
    re-engages them and links."""
    out = tmp_path / "run"
    with Station(4, out) as gcs, fleet(gcs, 4):
        gcs.wait_line("phase 1/", 120)
        stop_for(gcs.proc, 1.0)
        assert gcs.finish(240) == 0, gcs.transcript()
    assert_fully_linked(out, 4)
    events = read_events(out)
    assert "station_stalled" in kinds(out)
    assert "vehicle_lost" not in kinds(out)
    failsafed = {e["vehicle"] for e in events if e["event"] == "failsafe"}
    recovered = {e["vehicle"] for e in events if e["event"] == "failsafe_recovered"}
    assert failsafed, "10 s without setpoints must trip the offboard-loss failsafe"
    assert failsafed <= recovered


def test_a_stalled_fleet_stops_the_mission_clock_and_nobody_is_lost(tmp_path: Path) -> None:
    """link-sim stopped 3 s of wall time at 10x: the station's clock follows the fleet, so it
    stands still too; nobody is lost, the mission goes on when the fleet does."""
    out = tmp_path / "run"
    with Station(4, out) as gcs, fleet(gcs, 4) as sim:
        gcs.wait_line("phase 1/", 120)
        stop_for(sim.proc, 3.0)
        assert gcs.finish(240) == 0, gcs.transcript()
    assert_fully_linked(out, 4)
    assert "fleet_silent" in kinds(out)
    heard = [e for e in read_events(out) if e["event"] == "fleet_heard"]
    assert heard and heard[0]["silent_wall_s"] >= 2.5, heard  # the 3 s it was stopped
    assert "vehicle_lost" not in kinds(out)


def test_a_rebooted_vehicle_is_seen_and_its_mate_pairs_again(tmp_path: Path) -> None:
    """Vehicle 4 is its own process: killed and started again at once (within the lost
    timeout), it comes back disarmed on the ground with its boot time reset. The station sees
    the reboot, takes it out of the mission, the other three link: PARTIAL, exit 3. (A lost
    timeout of 300 s keeps the restart within it at 10x: a new link-sim process takes 1-2 s of
    wall time to start on a quiet machine, more than 3 s on a loaded one.)"""
    out = tmp_path / "run"
    with Station(4, out, "--lost-timeout-s", "300") as gcs, \
            fleet(gcs, 3, tmp=tmp_path, positions=SPLIT_POSITIONS):
        lone_argv = lone_vehicle(gcs, tmp_path)
        with Program(lone_argv) as lone:
            gcs.wait_line("phase 1/", 120)
            lone.kill()
        with Program(lone_argv) as again:
            again.wait_line("ready", 60)
            assert gcs.finish(240) == 3, gcs.transcript()
    summary = read_summary(out)
    assert summary["outcome"] == "partial"
    assert summary["final_ensemble"] == [1, 2, 3]
    assert "rebooted" in summary["left_mission"]["4"], summary["left_mission"]
    verdict = read_events(out)[-1]
    assert verdict["event"] == "verdict" and verdict["outcome"] == "partial"
    assert verdict["reasons"] == summary["reasons"]
    assert any("PARTIAL" in line and "4: failsafe: rebooted" in line for line in gcs.err)


def test_one_foreign_datagram_cannot_move_the_clock(tmp_path: Path) -> None:
    """An ATTITUDE stamped 4e9 ms from sysid 200 (not in the fleet), bare and after a
    heartbeat of its own: the mission's time stays the fleet's."""
    out = tmp_path / "run"
    stranger = mavlink.MAVLink(None, srcSystem=200, srcComponent=1)
    attitude = mavlink.MAVLink_attitude_message(4_000_000_000, 0, 0, 0, 0, 0, 0)
    heartbeat = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, mavlink.MAV_STATE_STANDBY,
        3)
    with Station(4, out) as gcs, fleet(gcs, 4):
        gcs.wait_line("phase 1/", 120)
        udp_to(gcs.port, attitude.pack(stranger))
        udp_to(gcs.port, heartbeat.pack(stranger) + attitude.pack(stranger))
        assert gcs.finish(240) == 0, gcs.transcript()
    summary = assert_fully_linked(out, 4)
    assert summary["total_time_s"] < 300
    assert summary["missed_ticks"] < 1000
    assert max(e["t_s"] for e in read_events(out)) < 400


def _spoof(port: int, sysid: int, wall_s: float, north_offset_m: float) -> socket.socket:
    """Send sysid's HEARTBEAT and a LOCAL_POSITION_NED 50 m off from a second source for
    wall_s seconds at 20 Hz; returns the (still open) socket, to see what it was sent."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    heartbeat = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 129, 6 << 16,
        mavlink.MAV_STATE_ACTIVE, 3)
    end = time.monotonic() + wall_s
    k = 0
    while time.monotonic() < end:
        pos = mavlink.MAVLink_local_position_ned_message(k * 50, north_offset_m, 0, -10, 0, 0, 0)
        sock.sendto(heartbeat.pack(mav) + pos.pack(mav), ("127.0.0.1", port))
        k += 1
        time.sleep(0.05)
    return sock


def _received(sock: socket.socket) -> list[bytes]:
    sock.setblocking(False)
    got = []
    while True:
        try:
            got.append(sock.recv(65535))
        except BlockingIOError:
            return got


def test_a_spoofer_in_flight_is_reported_and_gets_nothing(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with Station(4, out) as gcs, fleet(gcs, 4):
        gcs.wait_line("phase 1/", 120)
        spoofer = _spoof(gcs.port, 3, 1.0, 50.0)
        assert gcs.finish(240) == 0, gcs.transcript()
    with spoofer:
        port = spoofer.getsockname()[1]
        assert _received(spoofer) == []  # no setpoint, no heartbeat: the first source is kept
    summary = assert_fully_linked(out, 4)
    dup = [e for e in read_events(out) if e["event"] == "duplicate_sysid"]
    assert [e["vehicle"] for e in dup] == [3]
    assert f"127.0.0.1:{port}" in summary["mavlink"]["duplicate_sources"]["vehicle sysid 3"]
    assert summary["mavlink"]["dropped_by_reason"]["duplicate_sysid"] > 10
    assert any("DUPLICATE SYSID" in line for line in gcs.out)


def test_two_fleets_with_the_same_sysids_fail_preflight_in_one_line(tmp_path: Path) -> None:
    """Two fleets of sysids 1 and 2 for a station that waits for 3 vehicles: whichever fleet
    the station hears first, it is still waiting for the fleet when the second source of
    sysids 1 and 2 is heard (however late that fleet starts on a loaded machine), and the
    mission fails in one line, never having armed anything."""
    out = tmp_path / "run"
    with Station(3, out) as gcs:
        argv = [*LINK_SIM, "fleet", "--count", "2", "--speed", f"{SPEED:g}", "--gcs-port",
                str(gcs.port), "--gcs-local-base-port", "0", "--no-api-links"]
        with Program(argv), Program([*argv, "--seed", "5"]):
            assert gcs.finish(120) == 1, gcs.transcript()
    errors = [line for line in gcs.err if line.strip()]
    assert len(errors) == 1, gcs.transcript()
    assert re.search(r"preflight: two sources claim vehicle sysid [12]: ", errors[0])
    assert "Traceback" not in gcs.transcript()
    summary = read_summary(out)
    assert summary["linked"] is False and summary["outcome"] == "failed"
    assert "offboard_entered" not in kinds(out)


def test_a_flood_from_many_sources_gets_nothing_and_changes_nothing(tmp_path: Path) -> None:
    """2,000 datagrams, each from a new source port: garbage, MAVLink 1 heartbeats, telemetry
    of an unknown sysid. None of those addresses hears from the station; the MAVLink 1
    frames are dropped and counted; the mission links."""
    out = tmp_path / "run"
    with Station(4, out) as gcs, fleet(gcs, 4):
        gcs.wait_line("phase 1/", 120)
        kept = flood_from_new_ports(gcs.port, seed=8)
        assert gcs.finish(240) == 0, gcs.transcript()
    try:
        assert all(_received(s) == [] for s in kept)  # not even the GCS heartbeat
    finally:
        for s in kept:
            s.close()
    summary = assert_fully_linked(out, 4)
    dropped = summary["mavlink"]["dropped_by_reason"]
    assert dropped["mavlink1"] == 667
    assert dropped["no_heartbeat_yet"] >= 666
    assert summary["mavlink"]["peers"] <= 1024


def test_a_killed_demo_leaves_no_fleet_behind(tmp_path: Path) -> None:
    """kill -9 of link-demo alone (not its process group): its link-sim fleet, started in a
    session of its own, sees its parent gone and stops (`--stop-with-parent`)."""
    with Program([*LINK_DEMO, "--count", "2", "--out", str(tmp_path / "run"),
                  "--no-figures"]) as demo:
        demo.wait_line("phase 1/", 120)
        children = Path(f"/proc/{demo.proc.pid}/task/{demo.proc.pid}/children").read_text()
        sims = [int(p) for p in children.split()]
        assert sims, "link-demo runs its fleet as a child process"
        demo.proc.kill()
        demo.proc.wait(timeout=10)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and any(Path(f"/proc/{p}").exists() and
                                                  "zombie" not in _state(p) for p in sims):
            time.sleep(0.1)
        assert all(not Path(f"/proc/{p}").exists() or "zombie" in _state(p) for p in sims)


def _state(pid: int) -> str:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return "gone"
    return next((line for line in status.splitlines() if line.startswith("State:")), "")


def test_a_fleet_gone_silent_fails_and_the_unconfirmed_hold_is_named(tmp_path: Path) -> None:
    """The fleet stopped for good (as far as the station can tell) at the start of phase 1:
    after --fleet-silence-timeout-s the mission fails; nobody can acknowledge the HOLD or
    show it in a heartbeat, and the verdict names every vehicle that did not confirm it."""
    out = tmp_path / "run"
    with Station(2, out, "--fleet-silence-timeout-s", "2") as gcs, fleet(gcs, 2) as sim:
        gcs.wait_line("phase 1/", 120)
        os.kill(sim.proc.pid, signal.SIGSTOP)
        try:
            assert gcs.finish(120) == 1, gcs.transcript()
        finally:
            os.kill(sim.proc.pid, signal.SIGCONT)
    summary = read_summary(out)
    assert summary["linked"] is False and summary["outcome"] == "failed"
    assert summary["end_unconfirmed"] == [1, 2]
    reasons = " ".join(summary["reasons"])
    assert "no vehicle heard for" in reasons and "connection to the fleet is down" in reasons
    assert "not confirmed by vehicle(s) 1, 2" in reasons
    assert "vehicle_lost" not in kinds(out)  # a silent fleet is a stall, not everyone lost
    assert any("HOLD not confirmed" in line for line in gcs.out), gcs.transcript()


def test_a_station_behind_its_telemetry_holds_instead_of_steering_on_the_past(
        tmp_path: Path) -> None:
    """The station stopped 80 ms of wall time, 15 times, at 10x: each time 0.8 s of the
    fleet's telemetry waits in its socket (under the vehicles' 1 s offboard-loss timeout, so
    none fails safe). It must read that queue for what it is (old), hold the fleet while it
    catches up, never steer on it, and link with no collision."""
    out = tmp_path / "run"
    with Station(4, out) as gcs, fleet(gcs, 4):
        gcs.wait_line("phase 1/", 120)
        for _ in range(15):
            stop_for(gcs.proc, 0.08)
            time.sleep(0.2)
        assert gcs.finish(240) == 0, gcs.transcript()
    summary = assert_fully_linked(out, 4)
    assert summary["collisions"] == 0
    late = summary["lateness"]
    assert late["late_episodes"] >= 1, late
    assert late["max_queue_wait_wall_s"] >= 0.06, late  # the kernel's timestamps saw the wait
    assert "station_late" in kinds(out)
