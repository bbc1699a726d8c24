"""A broker that requires credentials: a wrong or missing password stops the station at start
with one line (exit 2) before anything flies; the right one, from a file or the environment,
connects (the retained status reaches an authorised subscriber, and no anonymous one)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.integration.gcs_fixtures import LINK_GCS
from tests.integration.gcs_fixtures import Program as StationProcess
from tests.integration.mqtt_fixtures import (
    BROKER_PASSWORD,
    BROKER_USER,
    Mosquitto,
    Watcher,
    auth_broker_fixture,  # noqa: F401 - `auth_broker`
)

pytestmark = pytest.mark.integration


def _station(url: str, *extra: str) -> list[str]:
    # No vehicles on this port (one the OS chose): the MQTT edge starts before discovery,
    # which is what is tested.
    return [*LINK_GCS, "run", "--count", "1", "--connect",
            "udpin://127.0.0.1:0", "--preflight-timeout-s", "2", "--quiet",
            "--no-figures", "--mqtt", url, *extra]


@pytest.mark.parametrize("env", [
    {"LINK_MQTT_USERNAME": BROKER_USER, "LINK_MQTT_PASSWORD": "wrong"},
    {},  # anonymous
])
def test_refused_credentials_stop_the_station_with_one_line(
        auth_broker: Mosquitto, tmp_path: Path, env: dict[str, str]) -> None:
    clean = {"LINK_MQTT_USERNAME": "", "LINK_MQTT_PASSWORD": "", **env}
    with StationProcess(_station(f"{auth_broker.url}/link/auth", "--out",
                                 str(tmp_path / "run")), env=clean) as station:
        assert station.finish(30) == 2, station.transcript()
    assert len(station.err) == 1, station.transcript()
    line = station.err[0]
    assert "refused the connection" in line and "not authori" in line.lower()
    assert "LINK_MQTT_PASSWORD" in line and "Traceback" not in line


def test_right_credentials_connect(auth_broker: Mosquitto, tmp_path: Path) -> None:
    prefix = "link/auth-ok"
    pw = tmp_path / "mqtt-password"
    pw.write_text(BROKER_PASSWORD + "\n")
    anonymous = Watcher(auth_broker.port, prefix)
    assert anonymous.connect_rc.is_failure  # the broker does enforce credentials
    anonymous.close()
    watcher = Watcher(auth_broker.port, prefix, username=BROKER_USER, password=BROKER_PASSWORD)
    try:
        url = f"mqtt://{BROKER_USER}@127.0.0.1:{auth_broker.port}/{prefix}"
        with StationProcess(_station(url, "--mqtt-password-file", str(pw), "--out",
                                     str(tmp_path / "run")),
                            env={"LINK_MQTT_PASSWORD": ""}) as station:
            online = watcher.wait_json("status", lambda s: s["online"], 20, "online")
            assert online["state"] == "connecting" and online["count"] == 1
            assert station.finish(60) == 1  # no vehicle answered: preflight fails, as it should
        final = watcher.wait_json("status", lambda s: not s["online"], 10, "offline")
        assert final["reason"] == "station stopped"
        assert not any("mqtt" in line for line in station.err), station.transcript()
    finally:
        watcher.close()
    # the environment works as well as the file
    env_watcher = Watcher(auth_broker.port, "link/auth-env", username=BROKER_USER,
                          password=BROKER_PASSWORD)
    try:
        with StationProcess(_station(f"{auth_broker.url}/link/auth-env", "--out",
                                     str(tmp_path / "run2")),
                            env={"LINK_MQTT_USERNAME": BROKER_USER,
                                 "LINK_MQTT_PASSWORD": BROKER_PASSWORD}) as station:
            env_watcher.wait_json("status", lambda s: s["online"], 20, "online (env)")
            assert station.finish(60) == 1
    finally:
        env_watcher.close()
