"""MQTT over TLS (`mqtts://`): the station verifies a private broker's certificate against
`--mqtt-ca` and publishes through it; without that CA the certificate is refused, said in one
line, and the mission flies on."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.integration.gcs_fixtures import LINK_DEMO
from tests.integration.gcs_fixtures import Program as StationProcess
from tests.integration.mqtt_fixtures import Mosquitto, tls_broker_fixture  # noqa: F401

pytestmark = pytest.mark.integration


def _demo(out: Path, *mqtt: str) -> list[str]:
    return [*LINK_DEMO, "--count", "2", "--speed", "10", "--no-figures", "--out", str(out),
            *mqtt]


def test_the_station_publishes_through_a_tls_broker_it_verified(
    tls_broker: Mosquitto, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    with StationProcess(_demo(out, "--mqtt", f"{tls_broker.url}/link/tls", "--mqtt-ca",
                              str(tls_broker.ca_file))) as demo:
        assert demo.finish() == 0, demo.transcript()
    mqtt = json.loads((out / "summary.json").read_text())["mqtt"]
    assert mqtt["broker"].startswith("mqtts://") and mqtt["connections"] == 1, mqtt
    assert mqtt["events_published"] > 5 and mqtt["snapshots_published"] > 5, mqtt
    assert mqtt["failed_attempts"] == 0, mqtt


def test_an_unverified_broker_certificate_is_refused_and_the_mission_flies(
    tls_broker: Mosquitto, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    with StationProcess(_demo(out, "--mqtt", f"{tls_broker.url}/link/tls")) as demo:
        assert demo.finish() == 0, demo.transcript()  # MQTT is an edge: the mission links
    mqtt = json.loads((out / "summary.json").read_text())["mqtt"]
    assert mqtt["connections"] == 0 and mqtt["failed_attempts"] >= 1, mqtt
    assert "certificate" in (mqtt["last_error"] or "").lower(), mqtt
    assert not any("Traceback" in line for line in demo.err), demo.transcript()
