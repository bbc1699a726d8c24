"""A second ground station never silently takes over, nor is taken over silently: a second
`link-gcs run` on the fleet's API links (where MAVSDK and QGC connect) while the first flies
it, with real processes on loopback UDP. link-sim forwards a ground station's HEARTBEAT between
a vehicle's links, as PX4 SITL's MAVLink instances do (MAV_HB_FORW_EN = 1, both started with
-f), so each station hears the other through the vehicles."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.integration.gcs_fixtures import (
    LINK_GCS,
    SPEED,
    Program,
    Station,
    fleet,
    read_events,
    read_summary,
)

pytestmark = pytest.mark.integration


def test_a_second_station_refuses_a_fleet_the_first_flies_and_the_first_flies_on(
        tmp_path: Path) -> None:
    first_out, second_out = tmp_path / "first", tmp_path / "second"
    with Station(4, first_out) as first, fleet(first, 4, api=True) as sim:
        first.wait_line("phase 1/", 120)
        api_ports = [int(s.getsockname()[1]) for s in sim.api_socks]
        for sock in sim.api_socks:  # the second station takes the API links' ports
            sock.close()
        second = Program([*LINK_GCS, "run", "--count", "4",
                          *(arg for port in api_ports
                            for arg in ("--connect", f"udpin://127.0.0.1:{port}")),
                          "--speed", f"{SPEED:g}", "--out", str(second_out), "--no-figures"])
        with second:
            assert second.finish(120) == 1, second.transcript()
        assert first.finish(240) == 0, first.transcript()
    refusal = [line for line in second.err if "not taking them over" in line]
    assert len(refusal) == 1, second.transcript()
    assert "vehicle sysid 1 armed and airborne and in OFFBOARD" in refusal[0], refusal
    assert "another ground station flies them: ground station" in refusal[0], refusal
    assert "sysid 255 compid 190 (heard through vehicle" in refusal[0], refusal
    assert not any("Traceback" in line for line in second.err + first.err)
    # The first flew on. (It hears the second only if one of the second's heartbeats, sent
    # in the moment before it refused, came through: reported then, never acted on.)
    seen = [e for e in read_events(first_out) if e["event"] == "other_ground_station"]
    assert all(not e["commanding"] and e["action"] == "reported" for e in seen), seen
    # Nothing the second station did took a vehicle: a failsafe may only be link-sim's own
    # offboard-loss one, when the first station ran late on a loaded machine (it re-engages
    # them), never one naming another station.
    failsafes = [e for e in read_events(first_out) if e["event"] == "failsafe"]
    assert all(e["statustext"] and "offboard signal lost" in e["statustext"]
               and "ground station" not in e["reason"] for e in failsafes), failsafes


class Intruder:
    """Another ground station on vehicle 1's API link (sysid 254, as a second QGC would be):
    its GCS heartbeat at 10 Hz of wall time, and DO_SET_MODE when told."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.mav = mavlink.MAVLink(None, 254, 190)
        sock.settimeout(10.0)
        _data, self.vehicle = sock.recvfrom(65535)  # the API link's address: vehicle 1
        self.running = True
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        heartbeat = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3)
        while self.running:
            self.sock.sendto(heartbeat.pack(self.mav), self.vehicle)
            time.sleep(0.1)  # its own pace of 10 Hz (not physics)

    def switch_to_hold(self) -> None:
        """What its operator's "Hold" button sends (PX4's Position needs RC: refused)."""
        cmd = mavlink.MAVLink_command_long_message(
            1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER, 0, 0, 0, 0)
        self.sock.sendto(cmd.pack(self.mav), self.vehicle)

    def close(self) -> None:
        self.running = False
        self.thread.join(timeout=5)


#: PX4's Hold: main mode AUTO (4), sub mode LOITER (3).
PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER = 4, 3


def test_a_station_that_takes_a_vehicle_twice_gets_it_and_is_named(tmp_path: Path) -> None:
    """A second ground station switches vehicle 1 to Hold mid-mission: the station takes
    it back once (naming the other station), and when it is taken again leaves it to that
    station rather than fight over it; the three others link: PARTIAL, exit 3."""
    out = tmp_path / "run"
    with Station(4, out) as gcs, fleet(gcs, 4, api=True) as sim:
        gcs.wait_line("phase 1/", 120)
        intruder = Intruder(sim.api_socks[0])
        try:
            gcs.wait_line("ground station sysid 254", 60)  # heard through vehicle 1
            intruder.switch_to_hold()
            gcs.wait_line("vehicle 1 follows the setpoints again", 60)
            intruder.switch_to_hold()
            status = gcs.finish(240)
        finally:
            intruder.close()
    assert status == 3, gcs.transcript()
    summary = read_summary(out)
    left = summary["left_mission"]["1"]
    assert "another ground station sysid 254 compid 190" in left, left
    assert "not fighting over it" in left, left
    assert summary["final_ensemble"] == [2, 3, 4] and summary["collisions"] == 0
    events = read_events(out)
    failsafes = [e for e in events if e["event"] == "failsafe" and e["vehicle"] == 1]
    assert [e["action"] for e in failsafes] == ["reengage", "drop"], failsafes
    assert any(e["event"] == "other_ground_station" and e["sysid"] == 254 for e in events)
    assert not any("Traceback" in line for line in gcs.err)
