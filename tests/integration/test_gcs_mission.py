"""The ground station flies the whole linking mission over MAVLink against `link-sim`
subprocesses on loopback UDP (the missions a user scripts): PX4 fleets of 2 (its tlog read
and split per vehicle by `link-gcs report --split-tlog`), 5 and 16, an
ArduPilot fleet, a vehicle killed in phase 1, 10 % packet loss, a signed mission with an
unsigned intruder, the preflight error for a missing vehicle, and Ctrl-C leaving every vehicle
in HOLD.

Every station binds a port the OS chose and says which; its fleet is started after it.
"""

from __future__ import annotations

import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.guidance import select_mates
from gcs.station.profiles.ardupilot import MASK_VEL_ONLY
from gcs.station.profiles.px4 import MASK_VEL_XY_POS_Z
from linkwire.modes import PX4Mode
from tests.integration.gcs_fixtures import (
    LINK_DEMO,
    LINK_GCS,
    SPEED,
    Program,
    Station,
    fleet,
    last_heartbeats,
    px4_mode_of,
    read_events,
    read_summary,
    tlog_messages,
)
from tests.integration.sim_fixtures import LINK_SIM

pytestmark = pytest.mark.integration

STATION_SYSID = 255
FORCE_DISARM = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2: disarm even in flight


def assert_linked(out: Path, count: int, phases: int) -> dict[str, object]:
    summary = read_summary(out)
    assert summary["linked"] is True, summary.get("abort_reason")
    assert summary["vehicles"] == list(range(1, count + 1))
    assert len(summary["phases"]) == phases
    last = summary["phases"][-1]["pairs"]
    assert len(last) == 1 and sorted(last[0][0] + last[0][1]) == list(range(1, count + 1))
    assert summary["collisions"] == 0
    return summary


def test_two_px4_vehicles_link_and_the_tlog_is_readable(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with Station(2, out) as gcs, fleet(gcs, 2):
        assert gcs.finish(120) == 0, gcs.transcript()
    summary = assert_linked(out, 2, 1)
    assert summary["phases"][0]["pairs"] == [[[1], [2]]]
    # the heartbeat from before the ARM is no sign of a disarm: no take-off was repeated
    assert not [line for line in gcs.out + gcs.err if "disarmed on the ground" in line]
    assert summary["latches"] == {"physical": 1, "virtual": 0, "refused": 0, "unengaged": 0}

    # pymavlink's own mavlogdump reads the tlog of all traffic, both directions.
    tlog = out / "telemetry.tlog"
    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types",
                           "HEARTBEAT", str(tlog)], capture_output=True, text=True, timeout=60,
                          check=False)
    assert dump.returncode == 0, dump.stderr
    assert dump.stdout.count("HEARTBEAT") > 10
    messages = tlog_messages(tlog)
    setpoints = [m for m in messages if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert len(setpoints) > 100
    # Always addressed by sysid, never broadcast; PX4: velocity xy with position z.
    assert {m.target_system for m in setpoints} == {1, 2}
    assert {m.type_mask for m in setpoints} == {MASK_VEL_XY_POS_Z}
    gcs_heartbeats = [m for m in messages if m.get_type() == "HEARTBEAT"
                      and m.get_srcSystem() == STATION_SYSID]
    # 1 Hz of the fleet's time to each of the 2 vehicles (at 10x: 10 a wall second)
    span = gcs_heartbeats[-1]._timestamp - gcs_heartbeats[0]._timestamp
    assert 2 * 0.8 * span <= len(gcs_heartbeats) <= 2 * 1.3 * span + 4, (len(gcs_heartbeats), span)
    # The tlog is stamped in the station's (simulated) time, so pymavlink's tools read the
    # mission's duration from it, not the wall time a 10x fleet took.
    span_s = messages[-1]._timestamp - messages[0]._timestamp
    assert span_s >= 0.9 * float(summary["total_time_s"]), (span_s, summary["total_time_s"])
    assert span_s > 2 * float(summary["wall_time_s"]), (span_s, summary["wall_time_s"])
    stamps = [m._timestamp for m in messages]
    assert stamps == sorted(stamps)

    # `link-gcs report --split-tlog`: one tlog per vehicle, which pymavlink's tools read
    report = subprocess.run([*LINK_GCS, "report", str(out), "--split-tlog"],
                            capture_output=True, text=True, timeout=120, check=False)
    assert report.returncode == 0, report.stderr
    for sysid in (1, 2):
        part = out / f"telemetry.sysid-{sysid}.tlog"
        assert f"{part} (" in report.stdout
        own = tlog_messages(part)
        sources = {m.get_srcSystem() for m in own}
        assert sources == {sysid, STATION_SYSID}, sources
        assert {m.target_system for m in own
                if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"} == {sysid}
        assert len([m for m in own if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]) == len(
            [m for m in setpoints if m.target_system == sysid])
        assert [m._timestamp for m in own] == sorted(m._timestamp for m in own)
        # mavflighttime.py sees the flight with --groundspeed below the swarm's speed (its
        # default 3 m/s threshold is faster than the linking flies)
        flight = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavflighttime",
                                 "--groundspeed", "0.2", str(part)], capture_output=True,
                                text=True, timeout=60, check=False)
        assert flight.returncode == 0, flight.stderr
        assert "In air at" in flight.stdout, flight.stdout


def test_five_vehicles_from_a_positions_file_pair_as_algorithm_1(tmp_path: Path) -> None:
    positions = [[0.0, 0.0], [30.0, 4.0], [6.0, 1.0], [28.0, -9.0], [-15.0, 20.0]]
    out = tmp_path / "run"
    with Station(5, out) as gcs, fleet(gcs, 5, tmp=tmp_path, positions=positions):
        assert gcs.finish(180) == 0, gcs.transcript()
    summary = assert_linked(out, 5, 3)
    mates = select_mates(np.array(positions))
    expected = sorted(sorted([[i + 1], [int(m) + 1]]) for i, m in enumerate(mates) if m > i)
    assert sorted(sorted(p) for p in summary["phases"][0]["pairs"]) == expected
    assert summary["phases"][0]["unmated"] == [[int(np.flatnonzero(mates < 0)[0]) + 1]]


def test_sixteen_vehicles_link_with_the_demo_command(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    with Program([*LINK_DEMO, "--count", "16", "--seed", "1", "--speed", f"{SPEED:g}",
                  "--out", str(out)]) as demo:
        assert demo.finish(300) == 0, demo.transcript()
    summary = assert_linked(out, 16, 4)
    for phase in summary["phases"]:
        assert len(phase["pairs"]) == 16 // 2 ** phase["index"]
    # Every link is physical: latched at delta (centroids), within the 0.10 m capture distance.
    assert summary["latches"] == {"physical": 15, "virtual": 0, "refused": 0, "unengaged": 0}
    linked = [e for e in read_events(out) if e["event"] == "pair_linked"]
    assert len(linked) == 15 and max(e["distance_m"] for e in linked) <= 0.05
    assert summary["min_nonmate_separation_m"] > 1.0
    for name in ("fig1_potential_field.png", "fig2_phase_starts.png", "fig3_potentials.png",
                 "fig4_mate_distances.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert any(line.startswith("figures: ") for line in demo.out)
    assert any(line.startswith("link-sim: stopped") for line in demo.out), demo.transcript()


def test_four_ardupilot_vehicles_link_in_guided(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with Station(4, out) as gcs, fleet(gcs, 4, "--autopilot", "ardupilot"):
        assert gcs.finish(180) == 0, gcs.transcript()
    summary = assert_linked(out, 4, 2)
    assert set(summary["autopilots"].values()) == {"ardupilot"}
    setpoints = [m for m in tlog_messages(out / "telemetry.tlog")
                 if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    # ArduPilot rejects "velocity xy + position z": full velocity, vz from the altitude error.
    assert {m.type_mask for m in setpoints} == {MASK_VEL_ONLY}


def test_a_vehicle_killed_in_phase_1_leaves_the_rest_to_finish(tmp_path: Path) -> None:
    positions = [[0.0, 0.0], [12.0, 0.0], [0.0, 14.0], [14.0, 16.0]]
    out = tmp_path / "run"
    with Station(4, out) as gcs, fleet(gcs, 3, tmp=tmp_path, positions=positions):
        # Vehicle 4 (instance 3) is its own process, so it can die alone.
        lone = Program([*LINK_SIM, "vehicle", "--instance", "3", "--speed", f"{SPEED:g}",
                        "--positions", str(tmp_path / "positions.json"),
                        "--gcs-port", str(gcs.port), "--gcs-local-base-port", "0",
                        "--no-api-links"])
        with lone:
            gcs.wait_line("phase 1/", 120)
            lone.proc.kill()
            # The other three linked, but not every vehicle that started: PARTIAL, exit 3.
            assert gcs.finish(180) == 3, gcs.transcript()
    summary = read_summary(out)
    assert summary["lost_vehicles"] == [4]
    assert summary["linked"] is False
    assert summary["outcome"] == "partial", summary["reasons"]
    assert summary["final_ensemble"] == [1, 2, 3]
    assert "4: silent for" in summary["reasons"][0]
    lost = [e for e in read_events(out) if e["event"] == "vehicle_lost"]
    assert [e["vehicle"] for e in lost] == [4]
    last = summary["phases"][-1]["pairs"]
    assert sorted(last[0][0] + last[0][1]) == [1, 2, 3]
    assert any("lost" in line and "4" in line for line in gcs.out), gcs.transcript()
    assert any("PARTIAL" in line and "3 of 4 vehicles linked" in line for line in gcs.err)


def test_a_mission_under_10_percent_packet_loss_links(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with Station(4, out) as gcs, fleet(gcs, 4, "--loss", "10", "--fault-seed", "3") as sim:
        assert gcs.finish(240) == 0, gcs.transcript()
        final = sim.stop()
    assert_linked(out, 4, 2)
    lost = re.search(r"injected faults: (\d+) datagrams lost", final)
    assert lost and int(lost.group(1)) > 500, final  # the loss really happened
    assert read_summary(out)["lost_vehicles"] == []


def test_a_missing_vehicle_gives_one_clear_line(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with Station(3, out, "--preflight-timeout-s", "20") as gcs, fleet(gcs, 2):
        assert gcs.finish(60) == 1, gcs.transcript()
    assert len(gcs.err) == 1, gcs.err
    line = gcs.err[0]
    assert "heard 2 of 3 vehicles" in line and "missing sysid 3" in line, line
    assert "Traceback" not in gcs.transcript()
    summary = read_summary(out)  # the record stays, with the reason
    assert summary["linked"] is False and summary["phases"] == []
    assert "missing sysid 3" in summary["abort_reason"]


def test_ctrl_c_mid_phase_leaves_every_vehicle_in_hold(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with Station(4, out) as gcs, fleet(gcs, 4):
        gcs.wait_line("phase 1/", 120)
        gcs.signal(signal.SIGINT)
        assert gcs.finish(60) == 130, gcs.transcript()
    assert "Traceback" not in gcs.transcript()
    events = read_events(out)
    holds = [e for e in events if e["event"] == "hold"]
    assert holds and "SIGINT" in holds[-1]["reason"], holds
    # The tlog's last heartbeat of each vehicle, after the station's HOLD commands were acked.
    beats = last_heartbeats(tlog_messages(out / "telemetry.tlog"))
    modes = {sysid: px4_mode_of(beats[sysid]) for sysid in (1, 2, 3, 4)}
    assert set(modes.values()) == {PX4Mode.HOLD.value}, modes
    assert not read_summary(out)["linked"]


def test_a_bad_connect_url_is_one_line(tmp_path: Path) -> None:
    with Program([*LINK_GCS, "run", "--count", "2", "--connect", "tcp://[x",
                  "--out", str(tmp_path / "run")]) as bad:
        assert bad.finish(30) == 2
    assert len(bad.err) == 1 and "tcp://[x" in bad.err[0], bad.err


def _intruder_messages(mav: mavlink.MAVLink, sysid: int) -> list[bytes]:
    """Commands that would wreck the mission if a vehicle obeyed them."""
    return [
        mavlink.MAVLink_command_long_message(
            sysid, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, FORCE_DISARM, 0, 0, 0, 0, 0
        ).pack(mav),
        mavlink.MAVLink_command_long_message(
            sysid, 1, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav),
        mavlink.MAVLink_set_position_target_local_ned_message(
            0, sysid, 1, mavlink.MAV_FRAME_LOCAL_NED, MASK_VEL_ONLY, 0, 0, 0, 8.0, 0, 0,
            0, 0, 0, 0, 0).pack(mav),
    ]


def test_a_signed_mission_ignores_an_unsigned_intruder(tmp_path: Path) -> None:
    """The intruder finds the vehicles' GCS links (the ephemeral ports link-sim bound, read
    from /proc) but not which vehicle is on which port: it sends every vehicle's commands,
    unsigned and wrongly signed, to every one of them."""
    key = tmp_path / "key.hex"
    key.write_text("7f" * 32 + "\n")
    unsigned = mavlink.MAVLink(None, 250, 190)
    forged = mavlink.MAVLink(None, 251, 190)  # signs with the wrong key
    forged.signing.secret_key = bytes(32)
    forged.signing.sign_outgoing = True
    forged.signing.timestamp = 10**12
    out = tmp_path / "run"
    sent = 0
    with Station(4, out, "--signing-key", str(key)) as gcs, \
            fleet(gcs, 4, "--signing-key", str(key)) as sim:
        ports = sim.link_ports()  # --no-api-links: its GCS links only
        assert len(ports) == 4, ports
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as intruder:
            gcs.wait_line("phase 1/", 120)
            for _round in range(25):
                for port in ports:
                    # pacing, so that no receive buffer overflows (not physics): with 2 ms,
                    # 364 of 2,400 datagrams overflowed a loaded link-sim's 212 KB buffers
                    time.sleep(0.01)
                    for mav in (unsigned, forged):
                        for sysid in range(1, 5):
                            for datagram in _intruder_messages(mav, sysid):
                                intruder.sendto(datagram, ("127.0.0.1", port))
                                sent += 1
            assert gcs.finish(180) == 0, gcs.transcript()
        final = sim.stop()
    summary = assert_linked(out, 4, 2)
    assert summary["signed"] is True and summary["lost_vehicles"] == []
    counts = {k: int(v) for k, v in re.findall(r"\b(unsigned|signature) (\d+)", final)}
    assert counts["unsigned"] >= sent // 2 and counts["signature"] >= sent // 2, final
    assert not [e for e in read_events(out) if e["event"] in ("failsafe", "vehicle_lost")]


def test_two_networks_fly_as_one_fleet_addressed_by_network_and_sysid(tmp_path: Path) -> None:
    """Past 254 vehicles: several fleets, each its own network with sysids from 1 again."""
    out = tmp_path / "run"
    with Station(6, out, networks=2) as gcs, fleet(gcs, 3, "--seed", "1", network=0), \
            fleet(gcs, 3, "--seed", "2", network=1):
        assert gcs.finish(240) == 0, gcs.transcript()
    summary = read_summary(out)
    assert summary["linked"] is True, summary.get("abort_reason")
    assert summary["vehicles"] == [1, 2, 3, 1001, 1002, 1003]
    # ...and the files say who each id is: (network, sysid) and that network's URL
    assert summary["vehicle_identities"]["1002"] == {
        "network": 1, "sysid": 2, "connection": "udpin://127.0.0.1:0"}
    assert summary["vehicle_identities"]["3"]["network"] == 0
    assert len(summary["phases"]) == 3
    # A sysid names a vehicle on its own network only: a pair whose closest members are on
    # different networks is flown as a virtual link, no latch command is sent across.
    latches = summary["latches"]
    assert latches["refused"] == 0 and latches["unengaged"] == 0, latches
    assert latches["physical"] >= 1 and latches["virtual"] >= 1, latches
    assert latches["physical"] + latches["virtual"] == 5, latches
    assert summary["collisions"] == 0


def test_vehicles_without_the_latch_are_flown_as_virtual_links(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with Station(4, out) as gcs, fleet(gcs, 4, "--no-latch"):
        assert gcs.finish(180) == 0, gcs.transcript()
    summary = assert_linked(out, 4, 2)
    assert summary["latches"] == {"physical": 0, "virtual": 3, "refused": 0, "unengaged": 0}
    virtual = [e for e in read_events(out) if e["event"] == "virtual_link"]
    assert len(virtual) == 3 and all("UNSUPPORTED" in e["reason"] for e in virtual), virtual
