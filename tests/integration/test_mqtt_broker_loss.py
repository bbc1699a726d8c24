"""The broker is not the mission: killed mid-mission, the mission still links and the station
reconnects once it is back on the same port (the retained status is online again); absent at
start, the mission flies and the station connects when the broker comes up."""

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


def _demo(out: Path, url: str, count: int = 4) -> list[str]:
    return [*LINK_DEMO, "--count", str(count), "--speed", "10", "--out", str(out),
            "--no-figures", "--mqtt", url]


def _status_online_again(broker: Mosquitto, prefix: str, timeout_s: float = 20.0) -> None:
    """A new subscriber (after the restart) gets a retained status saying online."""
    probe = Watcher(broker.port, prefix)
    try:
        probe.wait(lambda: any(m.json()["online"] for m in probe.on("status")), timeout_s,
                   "the station's status, online, after the broker's restart")
    finally:
        probe.close()
    assert retained_status(broker.port, prefix)["online"] is True  # and it is retained


def test_broker_killed_mid_mission_mission_links_and_station_reconnects(
        broker: Mosquitto, tmp_path: Path) -> None:
    prefix = "link/loss-test"
    out = tmp_path / "run"
    watcher = Watcher(broker.port, prefix)
    try:
        with StationProcess(_demo(out, f"{broker.url}/{prefix}")) as demo:
            watcher.wait_json("events", lambda e: e["event"] == "phase_started", 60, "phase 1")
            broker.stop()  # SIGKILL: the station sees the connection drop, no goodbye
            demo.wait_line("lost the broker", 20)
            broker.start()  # same port, empty (no persistence): nothing retained any more
            demo.wait_line("reconnected", 20)
            _status_online_again(broker, prefix)
            assert demo.finish() == 0, demo.transcript()
            assert not any("Traceback" in line for line in demo.err)
    finally:
        watcher.close()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["linked"] is True
    mqtt = summary["mqtt"]
    assert mqtt["reconnects"] >= 1 and mqtt["connections"] == mqtt["reconnects"] + 1
    assert mqtt["events_dropped"] == 0
    # events wait through the outage: everything recorded was published (QoS 1: at least once)
    recorded = (out / "events.jsonl").read_text().splitlines()
    assert mqtt["events_published"] >= len(recorded)
    assert retained_status(broker.port, prefix)["online"] is False  # stopped cleanly at the end


def test_broker_absent_at_start_mission_flies_and_station_connects_later(
        tmp_path: Path) -> None:
    broker = Mosquitto(tmp_path)  # configured on a port, not running yet
    prefix = "link/late-test"
    out = tmp_path / "run"
    try:
        with StationProcess(_demo(out, f"{broker.url}/{prefix}", count=2)) as demo:
            warning = demo.wait_line("cannot connect", 30)
            assert "the mission goes on" in warning
            demo.wait_line("phase 1/", 60)  # flying without a broker
            broker.start()
            _status_online_again(broker, prefix)
            assert demo.finish() == 0, demo.transcript()
            assert not any("Traceback" in line for line in demo.err)
            # the failures were reported once, not once per attempt
            assert sum("cannot connect" in line for line in demo.err) == 1
    finally:
        broker.stop()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["linked"] is True
    assert summary["mqtt"]["connections"] == 1 and summary["mqtt"]["failed_attempts"] >= 1
