"""The MQTT edge's pure parts: broker URLs, credentials, topics and payloads, operator
commands, and the outbox's drop policy (docs/mqtt.md). No broker, no sockets."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from gcs.guidance import GuidanceParams
from gcs.mavlink.urls import Endpoint, EndpointMode
from gcs.mission import EventKind, LinkingController
from gcs.mission.events import PairLinked
from gcs.mqtt.commands import (
    MAX_PAYLOAD_BYTES,
    Command,
    CommandDesk,
    CommandName,
    Rejected,
    ResultCode,
    parse_command,
)
from gcs.mqtt.config import MqttConfig, MqttConfigError, config_from_options
from gcs.mqtt.outbox import Kind, Outbox, Outgoing
from gcs.mqtt.payloads import (
    PUBLISH_QOS,
    RETAINED,
    Channel,
    Topics,
    encode,
    encode_lenient,
    event_payload,
    fleet_snapshot,
    snapshot_payload,
    status_payload,
    will_payload,
)
from gcs.mqtt.urls import DEFAULT_PREFIX, MqttUrlError, Scheme, parse_broker_url
from gcs.station.others import OtherStations
from gcs.station.runner import MissionRunner, RunConfig, StationState

# --- broker URLs ------------------------------------------------------------------------------


def test_url_defaults_port_and_prefix() -> None:
    u = parse_broker_url("mqtt://broker.example.org")
    assert (u.scheme, u.host, u.port, u.username, u.prefix, u.tls) == (
        Scheme.MQTT, "broker.example.org", 1883, None, DEFAULT_PREFIX, False)
    t = parse_broker_url("mqtts://10.0.0.2")
    assert t.port == 8883 and t.tls


def test_url_user_port_prefix_and_ipv6() -> None:
    u = parse_broker_url("mqtt://ops@127.0.0.1:18830/link/alpha/")
    assert (u.username, u.host, u.port, u.prefix) == ("ops", "127.0.0.1", 18830, "link/alpha")
    v = parse_broker_url("mqtt://[::1]:1884/x")
    assert (v.host, v.port, v.prefix) == ("::1", 1884, "x")
    assert str(v) == "mqtt://[::1]:1884/x"


@pytest.mark.parametrize(("text", "needle"), [
    ("broker:1883", "no scheme"),
    ("http://broker", "not supported"),
    ("mqtt://ops:pw@broker", "password in the URL"),
    ("mqtt://@broker", "empty user"),
    ("mqtt://", "lacks a host"),
    ("mqtt://broker:port", "not a number"),
    ("mqtt://broker:70000", "outside 1-65535"),
    ("mqtt://bad_host!", "not a host name"),
    ("mqtt://broker/link/#", "wildcards"),
    ("mqtt://broker/link/+/x", "wildcards"),
    ("mqtt://broker/link//x", "empty level"),
    ("mqtt://[::1", "IPv6"),
])
def test_bad_urls_are_one_line_errors(text: str, needle: str) -> None:
    with pytest.raises(MqttUrlError) as err:
        parse_broker_url(text)
    assert needle in str(err.value) and "\n" not in str(err.value)


# --- credentials and options ------------------------------------------------------------------


def test_credentials_from_environment_and_file(tmp_path: Path) -> None:
    env = {"LINK_MQTT_USERNAME": "envuser", "LINK_MQTT_PASSWORD": "envpw"}
    cfg = config_from_options("mqtt://127.0.0.1", env=env)
    assert (cfg.username, cfg.password) == ("envuser", "envpw")
    assert "envpw" not in repr(cfg)  # never printed by accident
    pw = tmp_path / "pw"
    pw.write_text("filepw\nignored\n")
    cfg = config_from_options("mqtt://urluser@127.0.0.1", password_file=pw, env=env)
    assert (cfg.username, cfg.password) == ("urluser", "filepw")  # URL and file win
    assert config_from_options("mqtt://127.0.0.1", env={}).password is None


def test_option_errors(tmp_path: Path) -> None:
    with pytest.raises(MqttConfigError, match="needs a user name"):
        config_from_options("mqtt://127.0.0.1", env={"LINK_MQTT_PASSWORD": "x"})
    with pytest.raises(MqttConfigError, match="cannot read"):
        config_from_options("mqtt://u@127.0.0.1", password_file=tmp_path / "nope", env={})
    empty = tmp_path / "empty"
    empty.write_text("\n")
    with pytest.raises(MqttConfigError, match="empty"):
        config_from_options("mqtt://u@127.0.0.1", password_file=empty, env={})
    with pytest.raises(MqttConfigError, match="mqtts"):
        config_from_options("mqtt://127.0.0.1", ca_file=empty, env={})
    with pytest.raises(MqttConfigError, match="CA certificate"):
        config_from_options("mqtts://127.0.0.1", ca_file=empty, env={})
    with pytest.raises(MqttConfigError, match="rate"):
        config_from_options("mqtt://127.0.0.1", rate_hz=0.0, env={})
    with pytest.raises(MqttConfigError, match="rate"):
        MqttConfig(parse_broker_url("mqtt://h"), snapshot_rate_hz=float("nan"))


# --- topics and payloads ----------------------------------------------------------------------


def test_topics_qos_and_retain() -> None:
    t = Topics("link/alpha")
    assert [t.status, t.snapshot, t.events, t.commands, t.results] == [
        "link/alpha/status", "link/alpha/snapshot", "link/alpha/events", "link/alpha/commands",
        "link/alpha/results"]
    assert PUBLISH_QOS[Channel.EVENTS] == 1 and PUBLISH_QOS[Channel.RESULTS] == 1
    assert PUBLISH_QOS[Channel.SNAPSHOT] == 0 and set(RETAINED) == {Channel.STATUS}


def test_status_and_will() -> None:
    s = status_payload(online=True, state="linking", count=4, t_s=12.34567)
    assert s == {"schema": 1, "online": True, "state": "linking", "count": 4, "reason": None,
                 "t_s": 12.346}
    w = will_payload(4)
    assert w["online"] is False and w["state"] is None and w["reason"] == "connection lost"


def test_event_and_snapshot_payloads() -> None:
    e = PairLinked(3.5, phase=1, pair=[[1], [2]], distance_m=0.049, by="distance")
    assert e.kind is EventKind.PAIR_LINKED
    assert json.loads(encode(event_payload(7, e))) == {
        "seq": 7, "t_s": 3.5, "event": "pair_linked", "phase": 1, "pair": [[1], [2]],
        "distance_m": 0.049, "by": "distance"}
    snap = {"t_s": 1.0, "state": "linking", "phase": None, "vehicles": []}
    assert snapshot_payload(2, snap) == {"seq": 2, **snap}


def test_non_finite_numbers_become_null() -> None:
    with pytest.raises(ValueError):
        encode({"x": float("nan")})
    assert json.loads(encode_lenient({"x": float("nan"), "y": [1.0, float("inf")],
                                      "z": {"w": float("-inf")}})) == {
        "x": None, "y": [1.0, None], "z": {"w": None}}


# --- commands ---------------------------------------------------------------------------------


def test_parse_valid_commands() -> None:
    assert parse_command(b'{"id": "c1", "command": "start"}') == Command("c1", CommandName.START)
    assert parse_command(b'{"id": 7, "command": "abort", "reason": "wind"}') == Command(
        7, CommandName.ABORT, "wind")


@pytest.mark.parametrize(("payload", "cid", "code"), [
    (b"{not json", None, ResultCode.MALFORMED),
    (b"\xff\xfe", None, ResultCode.MALFORMED),
    (b"[1, 2]", None, ResultCode.MALFORMED),
    (b'{"command": "start"}', None, ResultCode.MALFORMED),
    (b'{"id": true, "command": "start"}', None, ResultCode.MALFORMED),
    (b'{"id": "", "command": "start"}', None, ResultCode.MALFORMED),
    (b'{"id": {"a": 1}, "command": "start"}', None, ResultCode.MALFORMED),
    (b'{"id": "x", "command": 3}', "x", ResultCode.MALFORMED),
    (b'{"id": "x", "command": "fly"}', "x", ResultCode.UNKNOWN_COMMAND),
    (b'{"id": "x", "command": "START"}', "x", ResultCode.UNKNOWN_COMMAND),
    (b'{"id": "x", "command": "pause", "reason": "r"}', "x", ResultCode.MALFORMED),
    (b'{"id": "x", "command": "start", "force": true}', "x", ResultCode.MALFORMED),
    (b'{"id": "x", "command": "abort", "reason": 5}', "x", ResultCode.MALFORMED),
])
def test_parse_rejects(payload: bytes, cid: object, code: ResultCode) -> None:
    r = parse_command(payload)
    assert isinstance(r, Rejected) and r.id == cid and r.code is code and r.error


def test_oversized_command_is_rejected() -> None:
    r = parse_command(b'{"id": "x", "command": "start", "pad": "' + b"a" * MAX_PAYLOAD_BYTES
                      + b'"}')
    assert isinstance(r, Rejected) and "larger" in r.error


class FakeMission:
    """The operator hooks of MissionRunner, with its state rules, recording calls."""

    def __init__(self, state: StationState) -> None:
        self.state = state
        self.calls: list[str] = []

    def command_start(self) -> str | None:
        self.calls.append("start")
        if self.state is not StationState.READY:
            return f"not ready to start yet (state {self.state.value})"
        self.state = StationState.TAKING_OFF
        return None

    def command_pause(self) -> str | None:
        self.calls.append("pause")
        if self.state is not StationState.LINKING:
            return f"only a linking mission can pause (state {self.state.value})"
        self.state = StationState.PAUSED
        return None

    def command_resume(self) -> str | None:
        self.calls.append("resume")
        if self.state is not StationState.PAUSED:
            return f"not paused (state {self.state.value})"
        self.state = StationState.LINKING
        return None

    def command_abort(self, reason: str = "") -> str | None:
        self.calls.append(f"abort:{reason}")
        return None

    def command_land(self) -> str | None:
        self.calls.append("land")
        return None


def test_desk_applies_and_answers_with_the_id() -> None:
    m = FakeMission(StationState.READY)
    desk = CommandDesk(m)
    r = desk.handle(b'{"id": "go", "command": "start"}').result
    assert r == {"id": "go", "command": "start", "ok": True, "code": "ok", "error": None,
                 "state": "taking_off"}
    assert m.calls == ["start"]


def test_desk_invalid_in_state_changes_nothing() -> None:
    m = FakeMission(StationState.READY)
    desk = CommandDesk(m)
    r = desk.handle(b'{"id": 5, "command": "resume"}').result
    assert r["id"] == 5 and r["ok"] is False and r["code"] == "refused"
    assert "not paused" in r["error"] and r["state"] == "ready"
    assert m.state is StationState.READY


def test_desk_malformed_and_unknown_never_touch_the_mission() -> None:
    m = FakeMission(StationState.LINKING)
    desk = CommandDesk(m)
    assert desk.handle(b"{oops").result == {
        "id": None, "command": None, "ok": False, "code": "malformed", "state": "linking",
        "error": "not JSON: Expecting property name enclosed in double quotes: line 1 "
                 "column 2 (char 1)"}
    r = desk.handle(b'{"id": "u1", "command": "selfdestruct"}').result
    assert (r["id"], r["code"], r["ok"]) == ("u1", "unknown_command", False)
    assert m.calls == [] and m.state is StationState.LINKING


def test_desk_duplicate_id_is_answered_again_not_applied_again() -> None:
    m = FakeMission(StationState.LINKING)
    desk = CommandDesk(m)
    first = desk.handle(b'{"id": "p", "command": "pause"}').result
    again = desk.handle(b'{"id": "p", "command": "pause"}').result
    assert first["ok"] and again == {**first, "duplicate": True}
    assert m.calls == ["pause"]


def test_desk_refuses_retained_commands() -> None:
    m = FakeMission(StationState.READY)
    r = CommandDesk(m).handle(b'{"id": "old", "command": "start"}', retained=True).result
    assert r["code"] == "retained" and not r["ok"] and m.calls == []


def test_abort_reason_names_the_command() -> None:
    m = FakeMission(StationState.LINKING)
    CommandDesk(m).handle(b'{"id": "a1", "command": "abort", "reason": "gusts"}')
    assert m.calls == ["abort:abort from the operator (MQTT command 'a1': gusts)"]


# --- the outbox -------------------------------------------------------------------------------


def _msg(kind: Kind, n: int) -> Outgoing:
    return Outgoing(kind, f"t/{kind.value}", str(n).encode(), 1)


def test_snapshots_drop_oldest_first_events_never() -> None:
    box = Outbox(snapshot_len=2, reliable_len=1000)
    for n in range(500):
        box.offer_reliable(_msg(Kind.RELIABLE, n))
        box.offer_snapshot(_msg(Kind.SNAPSHOT, n))
    assert box.snapshots_dropped == 498 and box.reliable_dropped == 0
    out = []
    while (m := box.take()) is not None:
        out.append(m)
    assert [int(m.payload) for m in out if m.kind is Kind.RELIABLE] == list(range(500))
    assert [int(m.payload) for m in out if m.kind is Kind.SNAPSHOT] == [498, 499]


def test_take_order_status_then_reliable_then_snapshots() -> None:
    box = Outbox()
    box.offer_snapshot(_msg(Kind.SNAPSHOT, 1))
    box.offer_reliable(_msg(Kind.RELIABLE, 2))
    box.offer_status(_msg(Kind.STATUS, 3))
    box.offer_status(_msg(Kind.STATUS, 4))  # only the latest status is kept
    kinds = [(m.kind, int(m.payload)) for m in iter(box.take, None)]
    assert kinds == [(Kind.STATUS, 4), (Kind.RELIABLE, 2), (Kind.SNAPSHOT, 1)]


def test_give_back_after_a_failed_publish() -> None:
    box = Outbox()
    box.offer_reliable(_msg(Kind.RELIABLE, 1))
    box.offer_reliable(_msg(Kind.RELIABLE, 2))
    first = box.take()
    assert first is not None
    box.give_back(first)  # the event goes out again first, in order
    assert [int(m.payload) for m in iter(box.take, None)] == [1, 2]
    box.give_back(_msg(Kind.SNAPSHOT, 9))  # a stale snapshot is dropped, and counted
    assert box.take() is None and box.snapshots_dropped == 1
    box.offer_status(_msg(Kind.STATUS, 5))
    box.give_back(_msg(Kind.STATUS, 4))  # a newer status is not overwritten by an older one
    taken = box.take()
    assert taken is not None and taken.payload == b"5"


def test_reliable_bound_is_a_last_resort() -> None:
    box = Outbox(reliable_len=3)
    for n in range(5):
        box.offer_reliable(_msg(Kind.RELIABLE, n))
    assert box.reliable_dropped == 2
    assert [int(m.payload) for m in iter(box.take, None)] == [2, 3, 4]


def test_the_fleet_snapshot_reads_the_controllers_public_distances(tmp_path: Path) -> None:
    """payloads.fleet_snapshot of a runner in its first phase: the pairs' distances come from
    LinkingController.pair_distances_m (read-only), the vehicles without a frame have no
    position yet."""
    clock = SimpleNamespace(now_s=lambda: 2.5)
    station: Any = SimpleNamespace(clock=clock, table=SimpleNamespace(),
                                   transport=SimpleNamespace(), name=str,
                                   others=OtherStations(255, 190))
    runner = MissionRunner(RunConfig(count=2, endpoints=(Endpoint(EndpointMode.LISTEN, "h", 0),),
                                     out_dir=tmp_path), station)
    ctrl = runner.controller = LinkingController([1, 2], GuidanceParams())
    ctrl.tick(1.0, np.array([[0.0, 0.0], [3.0, 4.0]]))
    runner.state = StationState.LINKING
    assert dict(ctrl.pair_distances_m) == {(0, 1): 5.0}
    with pytest.raises(TypeError):
        ctrl.pair_distances_m[(0, 1)] = 1.0  # type: ignore[index]
    snap = fleet_snapshot(runner)
    assert snap == {"t_s": 2.5, "state": "linking", "vehicles": [],
                    "phase": {"index": 1, "of": 1, "pairs": [
                        {"agents": [[1], [2]], "distance_m": 5.0, "linked": False}]}}
