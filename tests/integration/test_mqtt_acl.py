"""Who may command the fleet (docs/mqtt.md): a real mosquitto with a password file and the
ACL file of the docs (read from docs/mqtt.md, so the documented example is the one tested).

The observer account's commands, and its fake retained status, are dropped by the broker: the
station never acts on them (no result, no event, never received; the operator's start that
follows is accepted, where it would be "already started"), while the operator's commands are
accepted. And an operator's flood of 2,000 pause/resume commands mid-phase costs a bounded
number of events, results and terminal lines (the rate limit)."""

from __future__ import annotations

import json
import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gcs.mqtt.commands import COMMAND_BURST, COMMAND_RATE_PER_S, RATE_LIMITED_RESULT_INTERVAL_S
from tests.integration.gcs_fixtures import Station, fleet, read_events, read_summary
from tests.integration.mqtt_fixtures import Mosquitto, Watcher, retained_status

pytestmark = pytest.mark.integration

DOCS = Path(__file__).resolve().parents[2] / "docs" / "mqtt.md"
PREFIX = "link/alpha"  # the docs' example prefix
USERS = {"station": "st-pw-1", "ops": "ops-pw-2", "observer": "obs-pw-3"}
NO_ENV_CREDENTIALS = {"LINK_MQTT_USERNAME": "", "LINK_MQTT_PASSWORD": ""}


def documented_acl() -> str:
    """The ACL file of docs/mqtt.md: the fenced block that starts with its path."""
    blocks = re.findall(r"^```[a-z]*\n(.*?)^```", DOCS.read_text(), re.S | re.M)
    acl = [b for b in blocks if b.startswith("# /etc/mosquitto/link.acl")]
    assert len(acl) == 1, "docs/mqtt.md has no (or more than one) ACL example"
    return str(acl[0])


@pytest.fixture(name="acl_broker")
def acl_broker_fixture(tmp_path: Path) -> Iterator[Mosquitto]:
    # mosquitto queues at most 1000 QoS 1 messages for a client (max_queued_messages) and drops
    # the rest of a flood before the station sees it: let the whole flood through
    with Mosquitto(tmp_path, users=USERS, acl=documented_acl(),
                   conf_lines=("max_queued_messages 5000",)) as b:
        yield b


def _mqtt_options(broker: Mosquitto, tmp: Path) -> list[str]:
    pw = tmp / "station-password"
    pw.write_text(USERS["station"] + "\n")
    return ["--mqtt", f"mqtt://station@127.0.0.1:{broker.port}/{PREFIX}",
            "--mqtt-password-file", str(pw)]


def _as(broker: Mosquitto, user: str) -> Watcher:
    w = Watcher(broker.port, PREFIX, username=user, password=USERS[user])
    assert not w.connect_rc.is_failure, (user, w.connect_rc)
    return w


def _denials(broker: Mosquitto) -> list[str]:
    return [line for line in broker.log_text().splitlines() if "Denied" in line]


def test_the_broker_drops_the_observers_commands_and_passes_the_operators(
        acl_broker: Mosquitto, tmp_path: Path) -> None:
    out = tmp_path / "run"
    observer, operator = _as(acl_broker, "observer"), _as(acl_broker, "ops")
    try:
        with Station(2, out, *_mqtt_options(acl_broker, tmp_path), command="serve",
                     env=NO_ENV_CREDENTIALS) as station, fleet(station, 2):
            # the observer reads the fleet
            observer.wait_json("events", lambda e: e["event"] == "ready", 60, "ready")
            # its commands: acknowledged (MQTT 3.1.1), then dropped by the broker
            observer.command({"id": "obs-go", "command": "start"})
            observer.command({"id": "obs-abort", "command": "abort", "reason": "not mine"})
            fake = {"schema": 1, "online": False, "state": None, "count": 2,
                    "reason": "connection lost", "t_s": None}
            observer.client.publish(f"{PREFIX}/status", json.dumps(fake), qos=1,
                                    retain=True).wait_for_publish(5)
            # The operator's start, published after the broker took the observer's: had
            # either of those reached the station, this would be "already started".
            operator.command({"id": "op-go", "command": "start"})
            go = operator.result_for("op-go")
            assert (go["ok"], go["code"], go["error"]) == (True, "ok", None), go
            # Results go out in the order the commands came: none came before op-go's.
            observer.result_for("op-go")
            for w in (observer, operator):
                assert [r["id"] for r in w.json_on("results")] == ["op-go"]
                assert fake not in w.json_on("status")
            assert retained_status(acl_broker.port, PREFIX, username="observer",
                                   password=USERS["observer"])["online"] is True
            # subscribed to PREFIX/#, the observer gets what it may read: not the commands
            assert operator.on("commands") and not observer.on("commands")

            operator.command({"id": "op-abort", "command": "abort", "reason": "acl test"})
            assert operator.result_for("op-abort")["ok"] is True
            assert station.finish(60) == 1, station.transcript()  # aborted: exit 1
    finally:
        observer.close()
        operator.close()

    summary = read_summary(out)
    assert summary["mqtt"]["commands_received"] == 2  # op-go and op-abort, nothing else
    aborted = [e for e in read_events(out) if e["event"] == "mission_aborted"]
    assert len(aborted) == 1 and "'op-abort': acl test" in aborted[0]["reason"]
    assert not any("obs-" in line for line in station.out + station.err)
    # the broker denied exactly the observer's three publishes, and nothing of the station's
    denied = _denials(acl_broker)
    assert len(denied) == 3, denied
    assert sum(f"'{PREFIX}/commands'" in line for line in denied) == 2
    assert sum(f"'{PREFIX}/status'" in line for line in denied) == 1


def _probe(operator: Watcher, k: int) -> dict[str, Any] | None:
    """A command that changes nothing (`start` while flying is refused); its result, if any
    within a second (over the rate limit it may get none)."""
    cid = f"probe-{k}"
    operator.command({"id": cid, "command": "start"})
    try:
        return dict(operator.wait_json("results", lambda r: r.get("id") == cid, 1.0, cid))
    except AssertionError:
        return None


def test_an_operators_flood_costs_a_bounded_number_of_events_results_and_lines(
        acl_broker: Mosquitto, tmp_path: Path) -> None:
    flood = 2000
    out = tmp_path / "run"
    operator = _as(acl_broker, "ops")
    # 500 m apart: at 5 m/s each the phase lasts a minute simulated, longer than the flood
    try:
        with Station(2, out, *_mqtt_options(acl_broker, tmp_path)) as station, \
                fleet(station, 2, tmp=tmp_path, positions=[[0.0, 0.0], [0.0, 500.0]]):
            operator.wait_json("events", lambda e: e["event"] == "phase_started", 60,
                               "phase 1")
            t0 = time.monotonic()
            sent = [operator.client.publish(
                f"{PREFIX}/commands",
                json.dumps({"id": f"f{i}", "command": "pause" if i % 2 == 0 else "resume"}),
                qos=1) for i in range(flood)]
            sent[-1].wait_for_publish(60)
            # The station handles commands in order: once a probe sent after the flood is
            # answered, the whole flood was handled between t0 and now.
            probes = 0
            while _probe(operator, probes) is None:
                probes += 1
                assert probes < 30, "no probe was ever answered"
            probes += 1
            span_s = time.monotonic() - t0
            operator.command({"id": "op-abort", "command": "abort", "reason": "flood"})
            abort = operator.result_for("op-abort")  # abort and land: a bucket of their own
            assert abort["ok"] is True, abort
            assert station.finish(60) == 1, station.transcript()
    finally:
        operator.close()

    results = [r for r in operator.json_on("results") if str(r["id"]).startswith("f")]
    applied = [r for r in results if r["code"] != "rate_limited"]
    limited = [r for r in results if r["code"] == "rate_limited"]
    toggles = [e for e in read_events(out) if e["event"] in ("mission_paused",
                                                             "mission_resumed")]
    lines = [line for line in station.out if "mqtt: command" in line]
    warnings = [line for line in station.err if "over the rate limit" in line]
    mqtt = read_summary(out)["mqtt"]
    print(f"\n{flood} commands sent, {mqtt['commands_received']} received, handled within "
          f"{span_s:.2f} s: {len(applied)} applied, {len(toggles)} events, {len(lines)} command "
          f"lines (with {probes} probes and the abort), {len(limited)} rate_limited results, "
          f"{len(warnings)} warning(s), {mqtt['commands_rate_limited']} rate-limited")
    within = COMMAND_BURST + COMMAND_RATE_PER_S * span_s
    assert len(applied) <= within + 1
    assert len(toggles) <= len(applied)
    assert len(limited) <= 2 + span_s / RATE_LIMITED_RESULT_INTERVAL_S
    assert len(lines) <= len(applied) + probes + 1
    assert 1 <= len(warnings) <= 3, warnings
    # every command the station got was answered normally or counted as rate-limited
    answered = [r for r in operator.json_on("results") if r["code"] != "rate_limited"]
    assert mqtt["commands_rate_limited"] == mqtt["commands_received"] - len(answered)
    assert mqtt["commands_rate_limited"] >= mqtt["commands_received"] - within - probes - 2
    assert not _denials(acl_broker)  # the operator may command: nothing was denied
