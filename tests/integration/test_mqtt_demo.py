"""A whole `link-demo --mqtt` mission through a private mosquitto: a subscriber sees the fleet
snapshots, every mission event (the same as events.jsonl, in order) and the retained status,
online while the station flies and offline after it has stopped."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.integration.gcs_fixtures import LINK_DEMO
from tests.integration.gcs_fixtures import Program as StationProcess
from tests.integration.mqtt_fixtures import (
    Mosquitto,
    Watcher,
    broker_fixture,  # noqa: F401 - the `broker` fixture
    retained_status,
)

pytestmark = pytest.mark.integration

VEHICLE_FIELDS = {"id", "sysid", "network", "autopilot", "pos_ned_m", "vel_ned_m_s", "mode",
                  "armed", "link", "latch_group"}


def test_demo_publishes_snapshots_every_event_and_the_status(broker: Mosquitto,
                                                             tmp_path: Path) -> None:
    prefix = "link/demo-test"
    out = tmp_path / "run"
    watcher = Watcher(broker.port, prefix)
    argv = [*LINK_DEMO, "--count", "4", "--speed", "10", "--out", str(out), "--no-figures",
            "--mqtt", f"{broker.url}/{prefix}"]
    try:
        with StationProcess(argv) as demo:
            watcher.wait_json("snapshot", lambda s: s["phase"] is not None, 60,
                              "a snapshot of a linking phase")
            late = retained_status(broker.port, prefix)  # a subscriber who came late
            assert late["online"] is True and late["state"] == "linking" and late["count"] == 4
            assert demo.finish() == 0, demo.transcript()
        watcher.wait_json("status", lambda s: s["online"] is False, 10, "the offline status")
    finally:
        watcher.close()

    summary = json.loads((out / "summary.json").read_text())
    assert summary["linked"] is True

    # every event, in order, with the same content as events.jsonl, numbered without a gap
    recorded = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    published = watcher.json_on("events")
    assert [e.pop("seq") for e in published] == list(range(1, len(recorded) + 1))
    assert published == recorded
    kinds = [e["event"] for e in published]
    for needed in ("preflight_ok", "takeoff_complete", "offboard_entered", "phase_started",
                   "pair_linked", "phase_completed", "mission_completed", "hold"):
        assert needed in kinds

    # snapshots: one message a tick, the whole fleet in each, the phase and its pairs
    snaps = watcher.json_on("snapshot")
    assert len(snaps) >= 10
    seqs = [s["seq"] for s in snaps]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    assert {s["state"] for s in snaps} >= {"linking", "holding"}  # preflight may be too brief
    for s in snaps:
        if s["state"] == "connecting":  # vehicles not discovered yet
            assert s["vehicles"] == []
            continue
        assert len(s["vehicles"]) == 4 and {v["id"] for v in s["vehicles"]} == {1, 2, 3, 4}
        assert all(set(v) == VEHICLE_FIELDS for v in s["vehicles"])
    flying = [s for s in snaps if s["phase"] is not None]
    assert flying and all(p["distance_m"] is not None for p in flying[-1]["phase"]["pairs"])
    assert any(all(v["mode"] == "OFFBOARD" and v["armed"] for v in s["vehicles"])
               for s in flying)
    assert all(v["mode"] == "HOLD" for v in snaps[-1]["vehicles"])  # the last word: HOLD

    # the status: retained, online while flying, offline (not the will) once stopped
    statuses = watcher.json_on("status")
    assert statuses[0]["online"] is True
    assert [s["state"] for s in statuses if s["online"]][-1] == "holding"
    final = retained_status(broker.port, prefix)
    assert final == {**final, "online": False, "state": "holding", "reason": "station stopped"}

    mqtt = summary["mqtt"]
    assert mqtt["events_published"] == len(recorded) and mqtt["events_dropped"] == 0
    assert mqtt["connections"] == 1 and mqtt["reconnects"] == 0
    assert mqtt["snapshots_published"] == len(snaps)
