"""The command desk's defences (docs/mqtt.md, "Who may command the fleet"): duplicate JSON
keys, ids JSON carries exactly, and the rate limit (a token bucket on an injected clock).
No broker, no sockets: a fake mission with MissionRunner's state rules and events."""

from __future__ import annotations

import json

import pytest

from gcs.mqtt.commands import (
    COMMAND_BURST,
    COMMAND_RATE_PER_S,
    MAX_ID_CHARS,
    MAX_INT_ID,
    Command,
    CommandDesk,
    CommandName,
    Handled,
    Rejected,
    ResultCode,
    TokenBucket,
    parse_command,
)
from gcs.station.runner import StationState


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


class Mission:
    """MissionRunner's operator hooks and state rules; `events` as the runner emits them."""

    def __init__(self, state: StationState = StationState.LINKING) -> None:
        self.state = state
        self.events: list[str] = []

    def command_start(self) -> str | None:
        return "already started"

    def command_pause(self) -> str | None:
        if self.state is not StationState.LINKING:
            return f"only a linking mission can pause (state {self.state.value})"
        self.state = StationState.PAUSED
        self.events.append("mission_paused")
        return None

    def command_resume(self) -> str | None:
        if self.state is not StationState.PAUSED:
            return f"not paused (state {self.state.value})"
        self.state = StationState.LINKING
        self.events.append("mission_resumed")
        return None

    def command_abort(self, reason: str = "") -> str | None:
        if self.state is StationState.HOLDING:
            return "nothing to abort (state holding)"
        self.state = StationState.HOLDING
        self.events.append(f"mission_aborted: {reason}")
        return None

    def command_land(self) -> str | None:
        return "cannot land now"


def _cmd(cid: object, name: str) -> bytes:
    return f'{{"id": {cid}, "command": "{name}"}}'.encode()


# --- duplicate keys ---------------------------------------------------------------------------


def test_duplicate_keys_are_rejected_by_name() -> None:
    r = parse_command(b'{"id": "d1", "command": "resume", "command": "abort"}')
    assert r == Rejected("d1", ResultCode.MALFORMED,
                         "duplicate key 'command': each field at most once", None)
    # an id given twice is no id; the command is still named
    r = parse_command(b'{"id": "a", "id": "b", "command": "pause"}')
    assert r == Rejected(None, ResultCode.MALFORMED,
                         "duplicate key 'id': each field at most once", "pause")
    # at any depth, and every key seen twice is named once
    r = parse_command(b'{"id": "n", "command": "abort", "reason": "x", "reason": "y",'
                      b' "id": "m"}')
    assert isinstance(r, Rejected) and r.id is None
    assert r.error == "duplicate keys 'reason', 'id': each field at most once"
    r = parse_command(b'[{"k": 1, "k": 2}]')
    assert isinstance(r, Rejected) and "duplicate key 'k'" in r.error


def test_a_duplicate_key_changes_nothing() -> None:
    m = Mission(StationState.LINKING)
    h = CommandDesk(m).handle(b'{"id": "d1", "command": "pause", "command": "abort"}')
    assert h.result == {"id": "d1", "command": None, "ok": False, "code": "malformed",
                        "error": "duplicate key 'command': each field at most once",
                        "state": "linking"}
    assert m.events == [] and m.state is StationState.LINKING


# --- ids JSON carries exactly -----------------------------------------------------------------


@pytest.mark.parametrize("cid", [MAX_INT_ID, -MAX_INT_ID, 0, "x" * MAX_ID_CHARS, "é" * 64])
def test_ids_within_bounds_are_ids(cid: int | str) -> None:
    assert parse_command(json.dumps({"id": cid, "command": "pause"}).encode()) == Command(
        cid, CommandName.PAUSE)


@pytest.mark.parametrize("raw", [
    str(MAX_INT_ID + 1), str(-MAX_INT_ID - 1), "1" + "0" * 400, "true", "false", "1.0",
    "1e3", "NaN", "Infinity", '"' + "x" * (MAX_ID_CHARS + 1) + '"', '""', "null", "[1]",
])
def test_ids_out_of_bounds_are_rejected(raw: str) -> None:
    r = parse_command(_cmd(raw, "pause"))
    assert isinstance(r, Rejected) and r.id is None and r.code is ResultCode.MALFORMED
    assert r.error.endswith("a string of 1-64 characters or an integer within "
                            "+-9007199254740991 (2**53 - 1)"), r.error


def test_out_of_range_id_gets_a_malformed_result_and_changes_nothing() -> None:
    m = Mission()
    h = CommandDesk(m).handle(_cmd(2**53, "pause"))
    assert h.result == {"id": None, "command": None, "ok": False, "code": "malformed",
                        "error": "id invalid (9007199254740992): a string of 1-64 characters"
                                 " or an integer within +-9007199254740991 (2**53 - 1)",
                        "state": "linking"}
    assert m.events == []


# --- the token bucket -------------------------------------------------------------------------


def test_bucket_burst_then_rate() -> None:
    b = TokenBucket(burst=10, rate_per_s=5.0)
    assert all(b.take(0.0) for _ in range(10))
    assert not b.take(0.0) and b.burst_drops == 1
    assert not b.take(0.1) and b.burst_drops == 2  # half a token
    assert b.take(0.2)  # one token per 0.2 s, exactly
    assert not b.take(0.2)
    assert b.take(0.4) and not b.take(0.5)
    assert b.burst_drops == 4  # the burst of drops goes on: the bucket was never full again
    assert sum(b.take(0.5 + i * 0.01) for i in range(100)) == 5  # 1 s at 100/s: 5 taken
    b.take(100.0)  # quiet long enough to fill up: a new burst of drops starts from 0
    assert b.burst_drops == 0 and b.tokens == pytest.approx(9.0)


def test_bucket_never_exceeds_its_burst_and_a_clock_going_back_adds_nothing() -> None:
    b = TokenBucket(burst=3, rate_per_s=1.0)
    b.take(0.0)
    assert b.tokens == 2.0
    b.take(-50.0)  # back in time: no refill
    assert b.tokens == 1.0
    assert b.take(1.0) and b.tokens == pytest.approx(1.0)  # 1 s after the latest time seen
    b.take(1000.0)
    assert b.tokens == pytest.approx(2.0)  # full (3) minus the one just taken
    with pytest.raises(ValueError, match="burst"):
        TokenBucket(burst=0)
    with pytest.raises(ValueError, match="positive rate"):
        TokenBucket(rate_per_s=0.0)


def test_the_limits_are_the_documented_ones() -> None:
    assert (COMMAND_BURST, COMMAND_RATE_PER_S) == (10, 5.0)


# --- the desk under a flood -------------------------------------------------------------------


def _flood(desk: CommandDesk, clock: FakeClock, n: int, per_s: float,
           first: int = 0) -> list[Handled]:
    """n commands, alternately pause and resume, at per_s per (fake) second."""
    out = []
    for i in range(first, first + n):
        out.append(desk.handle(_cmd(f'"f{i}"', "pause" if i % 2 == 0 else "resume")))
        clock.now += 1.0 / per_s
    return out


def test_a_flood_of_2000_commands_costs_a_bounded_number_of_events_lines_and_results() -> None:
    m, clock = Mission(), FakeClock()
    desk = CommandDesk(m, clock=clock)
    start = clock.now
    handled = _flood(desk, clock, 2000, per_s=1000.0)  # 2 s of flood
    span_s = clock.now - start
    results = [h.result for h in handled if h.result is not None]
    lines = [h.line for h in handled if h.line is not None]
    warnings = [h.warning for h in handled if h.warning is not None]
    applied = [r for r in results if r["code"] != "rate_limited"]
    limited = [r for r in results if r["code"] == "rate_limited"]
    # within the limit: the burst, then 5 per second (10 + 5 x 1.999 s)
    assert len(applied) == len(lines) == 19 <= COMMAND_BURST + COMMAND_RATE_PER_S * span_s
    # an event per pause or resume the mission took (the others were refused: a resume
    # when not paused); 2,000 of them made 2,006 events before the limit
    assert len(m.events) <= 19
    assert len(limited) == 2  # at most one a second
    assert len(warnings) == 1  # one burst of drops
    assert desk.received == 2000 and desk.rate_limited == 2000 - 19
    assert limited[0] == {
        "id": "f10", "command": "pause", "ok": False, "code": "rate_limited",
        "error": "over the rate limit (10 at once, then 5 per second): not applied; others "
                 "dropped within 1 s get no result", "state": "linking"}
    assert warnings[0] == ("mqtt: commands over the rate limit (10 at once, then 5 per second)"
                           " are dropped, from pause (id 'f10') on; 0 dropped before "
                           "(summary: commands_rate_limited)")
    # the lines say what the results say, one each
    assert lines[0] == "mqtt: command pause (id 'f0') accepted"


def test_abort_gets_through_a_flood_and_a_dropped_id_may_be_sent_again() -> None:
    m, clock = Mission(), FakeClock()
    desk = CommandDesk(m, clock=clock)
    dropped = [h for h in _flood(desk, clock, 50, per_s=1000.0) if h.line is None]
    assert dropped
    again = desk.handle(_cmd('"f11"', "resume"))  # dropped above, never answered
    assert again.result is None  # still over the limit
    abort = desk.handle(b'{"id": "stop", "command": "abort", "reason": "flood"}')
    assert abort.result is not None and abort.result["ok"] is True
    assert m.events[-1] == "mission_aborted: abort from the operator (MQTT command 'stop': " \
        "flood)"
    clock.now += 2.0  # the sender pauses: the bucket fills up again
    retry = desk.handle(_cmd('"f11"', "resume")).result
    assert retry is not None and retry["code"] == "refused"  # applied now (holding: refused)
    assert "duplicate" not in retry


def test_a_second_burst_of_drops_gets_its_own_warning_with_the_count_so_far() -> None:
    m, clock = Mission(), FakeClock()
    desk = CommandDesk(m, clock=clock)
    first = _flood(desk, clock, 30, per_s=1000.0)
    clock.now += 10.0
    second = _flood(desk, clock, 30, per_s=1000.0, first=30)
    warnings = [h.warning for h in first + second if h.warning]
    assert len(warnings) == 2
    assert "from pause (id 'f40') on; 20 dropped before" in warnings[1]


def test_a_steady_sender_within_the_rate_is_never_limited() -> None:
    m, clock = Mission(), FakeClock()
    desk = CommandDesk(m, clock=clock)
    handled = _flood(desk, clock, 300, per_s=COMMAND_RATE_PER_S)  # a minute at 5 a second
    assert all(h.line is not None for h in handled) and desk.rate_limited == 0
    assert len(m.events) == 300


def test_junk_counts_against_the_limit_too() -> None:
    m, clock = Mission(), FakeClock()
    desk = CommandDesk(m, clock=clock)
    junk = [desk.handle(b"{not json") for _ in range(COMMAND_BURST + 5)]
    assert sum(h.line is not None for h in junk) == COMMAND_BURST
    assert desk.rate_limited == 5
    limited = [h.result for h in junk if h.result and h.result["code"] == "rate_limited"]
    assert len(limited) == 1 and limited[0]["id"] is None
