"""Operator commands over MQTT against a real fleet: pause, resume and abort mid-phase (every
vehicle ends in HOLD, as its own heartbeats say on its API link), and commands that are
malformed or not valid now get an error result with their id and change nothing."""

from __future__ import annotations

import json
import socket
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from gcs.station.profiles import profile_for
from linkwire.modes import AutopilotKind
from tests.integration.gcs_fixtures import Station, fleet
from tests.integration.mqtt_fixtures import (
    Mosquitto,
    Watcher,
    broker_fixture,  # noqa: F401 - the `broker` fixture
)
from tests.integration.sim_fixtures import Gcs

pytestmark = pytest.mark.integration

COUNT = 4


class HeartbeatObserver:
    """Reads one vehicle's API link all along (so nothing stale waits in the socket) and
    keeps its heartbeats with the wall time they arrived; sock is the port that link sends
    to, bound by the test before the fleet started (`SimProcess.api_socks`)."""

    def __init__(self, sock: socket.socket, sysid: int) -> None:
        self.gcs = Gcs(sock=sock)
        self.sysid = sysid
        self.heartbeats: list[tuple[float, Any]] = []
        self.running = True
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while self.running:
            self.gcs.pump()
            hb = self.gcs.latest.pop((self.sysid, "HEARTBEAT"), None)
            if hb is not None:
                self.heartbeats.append((time.monotonic(), hb))

    def first_after(self, t: float, timeout_s: float = 20.0) -> Any:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            hb = next((m for at, m in list(self.heartbeats) if at > t), None)
            if hb is not None:
                return hb
            time.sleep(0.01)  # polling a list another thread fills, not waiting for physics
        raise AssertionError(f"no heartbeat from vehicle {self.sysid}")

    def close(self) -> None:
        self.running = False
        self.thread.join(timeout=5)
        self.gcs.close()


def test_pause_resume_abort_mid_phase_leaves_every_vehicle_in_hold(broker: Mosquitto,
                                                                   tmp_path: Path) -> None:
    prefix = "link/cmd-test"
    out = tmp_path / "run"
    watcher = Watcher(broker.port, prefix)
    try:
        with Station(COUNT, out, "--mqtt", f"{broker.url}/{prefix}") as station, \
                fleet(station, COUNT, "--capture-distance", "0.05", api=True) as sim:
            # Independent observers: each vehicle's own API link (not the station's view).
            observers = [HeartbeatObserver(sim.api_socks[i], i + 1) for i in range(COUNT)]
            try:
                watcher.wait_json("events", lambda e: e["event"] == "phase_started", 60,
                                  "phase 1")
                # malformed for abort (reason must be text): refused, the phase goes on
                watcher.command({"id": "m1", "command": "abort", "reason": 42})
                r = watcher.result_for("m1")
                assert (r["ok"], r["code"], r["state"]) == (False, "malformed", "linking")
                watcher.command(b"\x00garbage")
                r = watcher.result_for(None)
                assert r["code"] == "malformed" and r["state"] == "linking"

                watcher.command({"id": "p1", "command": "pause"})
                assert watcher.result_for("p1")["ok"] is True
                watcher.wait_json("status", lambda s: s["state"] == "paused", 10, "paused")
                watcher.command({"id": "p2", "command": "pause"})  # not valid when paused
                r = watcher.result_for("p2")
                assert (r["ok"], r["code"], r["state"]) == (False, "refused", "paused")
                watcher.command({"id": "r1", "command": "resume"})
                assert watcher.result_for("r1")["ok"] is True
                watcher.wait_json("events", lambda e: e["event"] == "mission_resumed", 10)

                watcher.command({"id": "a1", "command": "abort", "reason": "test"})
                r = watcher.result_for("a1")
                assert r["ok"] is True and r["error"] is None
                rc = station.finish()
                assert rc == 1, station.transcript()  # aborted, not linked: exit 1, not 130
                # after the station has gone: each vehicle's next heartbeat says HOLD, armed
                ended, px4 = time.monotonic(), profile_for(AutopilotKind.PX4)
                for i, obs in enumerate(observers, start=1):
                    hb = obs.first_after(ended)
                    assert px4.mode_name(hb.custom_mode) == "HOLD", (i, hb)
                    assert hb.base_mode & 128  # MAV_MODE_FLAG_SAFETY_ARMED: hovering, not landed
            finally:
                for obs in observers:
                    obs.close()
    finally:
        watcher.close()

    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    kinds = [e["event"] for e in events]
    assert "mission_completed" not in kinds
    assert kinds.count("mission_paused") == 1 and kinds.count("mission_resumed") == 1
    aborted = next(e for e in events if e["event"] == "mission_aborted")
    assert "MQTT command 'a1': test" in aborted["reason"]
    # the phase was under way: the abort came before it completed
    started = [e for e in events if e["event"] == "phase_started"]
    assert started and aborted["t_s"] >= started[-1]["t_s"]
    assert not any(e["event"] == "phase_completed" and e["phase"] == started[-1]["phase"]
                   for e in events)
    hold = next(e for e in events if e["event"] == "hold")
    assert hold["failed"] == [] and "aborted" in hold["reason"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["linked"] is False and summary["mqtt"]["commands_received"] == 6
