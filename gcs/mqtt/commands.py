"""Operator commands over MQTT: parse, validate, apply to the mission, answer (sans-I/O).

A command is a JSON object `{"id": ID, "command": NAME}` (abort may add `"reason": TEXT`);
ID is a string (1-64 characters) or an integer JSON carries exactly (|ID| <= 2**53 - 1). A
command that is malformed (a duplicate key included), unknown, or not valid in the mission's
current state gets an error result and changes nothing. A command delivered twice with the
same id (MQTT QoS 1 is at-least-once) is answered again with the first result and not
applied twice. Retained commands are refused: a command left on the broker must not fly a
mission at the next (re)connection.

Commands are rate-limited (a token bucket per class of command, on the wall clock): within
the limit every command costs one result and one terminal line; over it, a command is
dropped unapplied and counted, a client hears `rate_limited` at most once per second, and the
terminal one warning per burst of drops. Who may publish commands at all is the broker's
business (its ACL, docs/mqtt.md); the station cannot tell one authenticated client from
another.
"""

from __future__ import annotations

import enum
import json
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from gcs.station.operator import OperatorCommand, StationState

MAX_PAYLOAD_BYTES = 4096
MAX_ID_CHARS = 64
#: The largest integer id: JSON numbers are IEEE doubles in most clients (JavaScript,
#: jq, ...), which carry integers exactly up to 2**53 - 1; a larger id would come back in
#: the result as a different number.
MAX_INT_ID = 2**53 - 1
MAX_REASON_CHARS = 200
REMEMBERED_IDS = 256

#: The rate limit, per class of command (abort/land, everything else), on the wall clock:
#: a burst of COMMAND_BURST commands at once, then COMMAND_RATE_PER_S a second. An operator
#: (or a script) sends a few commands a minute; a mission has a pause/resume cycle every few
#: seconds at most. Past the limit a flood would cost an event, a result and a terminal line
#: per command (2,000 pause/resume made 2,006 events and 2,000 lines).
COMMAND_BURST = 10
COMMAND_RATE_PER_S = 5.0
#: At most one `rate_limited` result per this many wall seconds; the other commands dropped
#: meanwhile get no result at all (answering each would be the flood again, on the results).
RATE_LIMITED_RESULT_INTERVAL_S = 1.0


#: The commands: the operator's of the station's transition table (gcs.station.operator).
CommandName = OperatorCommand


#: abort and land have a bucket of their own: a flood of anything else (a script gone wrong
#: repeating pause/resume) never eats the tokens of the operator's abort.
SAFETY_COMMANDS = frozenset({CommandName.ABORT, CommandName.LAND})


class ResultCode(enum.Enum):
    OK = "ok"
    MALFORMED = "malformed"  # not JSON, duplicate keys, not an object, a field of the wrong type
    UNKNOWN_COMMAND = "unknown_command"
    REFUSED = "refused"  # valid, but not in the mission's current state
    RETAINED = "retained"
    RATE_LIMITED = "rate_limited"  # over the rate limit: dropped, not applied


class CommandTarget(Protocol):
    """What a command acts on: `gcs.station.runner.MissionRunner`'s operator hooks, each
    returning None when accepted or a one-line reason why not (the runner decides by the
    table of gcs.station.operator)."""

    @property
    def state(self) -> StationState: ...


    def command_start(self) -> str | None: ...
    def command_pause(self) -> str | None: ...
    def command_resume(self) -> str | None: ...
    def command_abort(self, reason: str = ...) -> str | None: ...
    def command_land(self) -> str | None: ...


@dataclass(frozen=True)
class Command:
    id: str | int
    name: CommandName
    reason: str | None = None

    def __post_init__(self) -> None:
        if self.reason is not None and self.name is not CommandName.ABORT:
            raise ValueError("only abort takes a reason")


@dataclass(frozen=True)
class Rejected:
    """A command that could not be read; `id` is what could be read of it, else None."""

    id: str | int | None
    code: ResultCode
    error: str
    command: str | None = None


def _read_id(value: Any) -> str | int | None:
    if isinstance(value, bool):  # JSON true/false are not ids (bool is an int in Python)
        return None
    if isinstance(value, int):
        return value if -MAX_INT_ID <= value <= MAX_INT_ID else None
    if isinstance(value, str) and 1 <= len(value) <= MAX_ID_CHARS:
        return value
    return None


class _DuplicateKeys:
    """json.loads' object_pairs_hook: builds the objects and notes every key seen twice in
    one object (Python's json keeps the last silently; another reader may keep the first)."""

    def __init__(self) -> None:
        self.keys: list[str] = []

    def __call__(self, pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        obj: dict[str, Any] = {}
        for key, value in pairs:
            if key in obj and key not in self.keys:
                self.keys.append(key)
            obj[key] = value
        return obj


def _duplicate_keys(data: Any, keys: list[str]) -> Rejected:
    """The result of a command with duplicate keys: its id and command when neither is one
    of them (an id given twice is no id)."""
    top = data if isinstance(data, dict) else {}
    cid = None if "id" in keys else _read_id(top.get("id"))
    name = top.get("command") if "command" not in keys else None
    known = name if isinstance(name, str) and name in {c.value for c in CommandName} else None
    listed = ", ".join(f"{k!r:.40}" for k in keys[:5])
    return Rejected(cid, ResultCode.MALFORMED,
                    f"duplicate key{'s' if len(keys) > 1 else ''} {listed}: each field at "
                    "most once", known)


def parse_command(payload: bytes) -> Command | Rejected:  # noqa: PLR0911 - one per fault
    """Read one command message; never raises."""
    if len(payload) > MAX_PAYLOAD_BYTES:
        return Rejected(None, ResultCode.MALFORMED,
                        f"command larger than {MAX_PAYLOAD_BYTES} bytes")
    duplicates = _DuplicateKeys()
    try:
        data = json.loads(payload.decode("utf-8"), object_pairs_hook=duplicates)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:  # JSONDecodeError too
        return Rejected(None, ResultCode.MALFORMED, f"not JSON: {exc}")
    if duplicates.keys:
        return _duplicate_keys(data, duplicates.keys)
    if not isinstance(data, dict):
        return Rejected(None, ResultCode.MALFORMED,
                        f"a command is a JSON object, got {type(data).__name__}")
    cid = _read_id(data.get("id"))
    if cid is None:
        what = "missing" if "id" not in data else f"invalid ({data['id']!r:.40})"
        return Rejected(None, ResultCode.MALFORMED, f"id {what}: a string of 1-"
                        f"{MAX_ID_CHARS} characters or an integer within "
                        f"+-{MAX_INT_ID} (2**53 - 1)")
    name_text = data.get("command")
    if not isinstance(name_text, str):
        return Rejected(cid, ResultCode.MALFORMED, "'command' missing or not a string")
    try:
        name = CommandName(name_text)
    except ValueError:
        known = ", ".join(c.value for c in CommandName)
        return Rejected(cid, ResultCode.UNKNOWN_COMMAND,
                        f"unknown command {name_text!r:.40} (known: {known})", name_text)
    allowed = {"id", "command"} | ({"reason"} if name is CommandName.ABORT else set())
    extra = sorted(set(data) - allowed)
    if extra:
        return Rejected(cid, ResultCode.MALFORMED,
                        f"unexpected field(s) for {name.value}: {', '.join(extra)}", name.value)
    reason = data.get("reason")
    if reason is not None and not (isinstance(reason, str) and len(reason) <= MAX_REASON_CHARS):
        return Rejected(cid, ResultCode.MALFORMED,
                        f"'reason' must be a string of at most {MAX_REASON_CHARS} characters",
                        name.value)
    return Command(cid, name, reason)


def apply_command(target: CommandTarget, cmd: Command) -> str | None:
    """Apply an accepted command; None when the mission took it, else why not."""
    if cmd.name is CommandName.START:
        return target.command_start()
    if cmd.name is CommandName.PAUSE:
        return target.command_pause()
    if cmd.name is CommandName.RESUME:
        return target.command_resume()
    if cmd.name is CommandName.ABORT:
        return target.command_abort(f"abort from the operator (MQTT command {cmd.id!r}"
                                    + (f": {cmd.reason})" if cmd.reason else ")"))
    return target.command_land()


def result_payload(cid: str | int | None, command: str | None, code: ResultCode,
                   error: str | None, state: StationState) -> dict[str, Any]:
    return {"id": cid, "command": command, "ok": code is ResultCode.OK, "code": code.value,
            "error": error, "state": state.value}


class TokenBucket:
    """`burst` tokens, refilled at `rate_per_s`; a command takes one. Times are the caller's
    (seconds, any origin, never going back; a clock that does is taken as standing still).

    `burst_drops` counts the refusals since the bucket was last full: the first refusal of a
    burst of drops is the one with `burst_drops == 1`, and a burst ends only when the sender
    has been slow (or quiet) long enough for the bucket to fill up again."""

    EPSILON = 1e-9  # 0.2 s at 5 per second is one token, not 0.99999...

    def __init__(self, burst: int = COMMAND_BURST,
                 rate_per_s: float = COMMAND_RATE_PER_S) -> None:
        if burst < 1 or not rate_per_s > 0:
            raise ValueError("a token bucket needs burst >= 1 and a positive rate")
        self.burst = burst
        self.rate_per_s = rate_per_s
        self.tokens = float(burst)
        self.burst_drops = 0
        self._updated_s: float | None = None

    def _refill(self, now_s: float) -> None:
        if self._updated_s is not None and now_s > self._updated_s:
            elapsed = now_s - self._updated_s
            self.tokens = min(float(self.burst), self.tokens + elapsed * self.rate_per_s)
        if self._updated_s is None or now_s > self._updated_s:
            self._updated_s = now_s
        if self.tokens >= self.burst - self.EPSILON:
            self.burst_drops = 0

    def take(self, now_s: float) -> bool:
        """One token if there is one (True), else a refusal counted in `burst_drops`."""
        self._refill(now_s)
        if self.tokens >= 1.0 - self.EPSILON:
            self.tokens = max(0.0, self.tokens - 1.0)
            return True
        self.burst_drops += 1
        return False


@dataclass(frozen=True)
class Handled:
    """What one command message costs: the result to publish on PREFIX/results (None: none,
    the command was dropped over the rate limit), the terminal line (None: none) and the
    warning (stderr), once per burst of drops."""

    result: dict[str, Any] | None
    line: str | None = None
    warning: str | None = None


def _line(result: dict[str, Any]) -> str:
    verdict = "accepted" if result["ok"] else f"{result['code']}: {result['error']}"
    return f"mqtt: command {result['command'] or '?'} (id {result['id']!r}) {verdict}"


class CommandDesk:
    """Turns command messages into results, remembering recent ids (duplicates), within the
    rate limit. `clock` is the wall clock in seconds (monotonic), injectable for tests."""

    def __init__(self, target: CommandTarget, *, clock: Callable[[], float] = time.monotonic,
                 burst: int = COMMAND_BURST, rate_per_s: float = COMMAND_RATE_PER_S) -> None:
        self.target = target
        self.clock = clock
        self._buckets = {False: TokenBucket(burst, rate_per_s),  # start, pause, resume, junk
                         True: TokenBucket(burst, rate_per_s)}  # abort, land
        self._answered: OrderedDict[str | int, dict[str, Any]] = OrderedDict()
        self._limited_result_s: float | None = None
        self.received = 0
        self.accepted = 0
        self.rate_limited = 0  # dropped over the rate limit, answered or not

    def handle(self, payload: bytes, *, retained: bool = False) -> Handled:
        """One command message: its result, line and warning (JSON-ready)."""
        self.received += 1
        now = self.clock()
        parsed = parse_command(payload)
        safety = isinstance(parsed, Command) and parsed.name in SAFETY_COMMANDS
        bucket = self._buckets[safety]
        if not bucket.take(now):
            return self._drop(parsed, bucket, now, safety)
        result = self._answer(parsed, retained)
        return Handled(result, _line(result))

    def _answer(self, parsed: Command | Rejected, retained: bool) -> dict[str, Any]:
        state = self.target.state
        if isinstance(parsed, Rejected):
            return result_payload(parsed.id, parsed.command, parsed.code, parsed.error, state)
        if retained:
            return result_payload(parsed.id, parsed.name.value, ResultCode.RETAINED,
                                  "retained commands are ignored: publish without retain",
                                  state)
        if parsed.id in self._answered:
            return {**self._answered[parsed.id], "duplicate": True}
        why = apply_command(self.target, parsed)
        code = ResultCode.OK if why is None else ResultCode.REFUSED
        self.accepted += why is None
        result = result_payload(parsed.id, parsed.name.value, code, why, self.target.state)
        self._answered[parsed.id] = result
        while len(self._answered) > REMEMBERED_IDS:
            self._answered.popitem(last=False)
        return result

    def _drop(self, parsed: Command | Rejected, bucket: TokenBucket, now: float,
              safety: bool) -> Handled:
        """Over the limit: not applied, not remembered (the same id may be sent again)."""
        self.rate_limited += 1
        cid, name = ((parsed.id, parsed.name.value) if isinstance(parsed, Command)
                     else (parsed.id, parsed.command))
        limit = (f"{bucket.burst} at once, then {bucket.rate_per_s:g} per second"
                 + (" for abort and land" if safety else ""))
        warning = None
        if bucket.burst_drops == 1:
            warning = (f"mqtt: commands over the rate limit ({limit}) are dropped, from "
                       f"{name or '?'} (id {cid!r}) on; {self.rate_limited - 1} dropped before "
                       "(summary: commands_rate_limited)")
        result = None
        if (self._limited_result_s is None
                or now - self._limited_result_s >= RATE_LIMITED_RESULT_INTERVAL_S):
            self._limited_result_s = now
            result = result_payload(
                cid, name, ResultCode.RATE_LIMITED,
                f"over the rate limit ({limit}): not applied; others dropped within "
                f"{RATE_LIMITED_RESULT_INTERVAL_S:g} s get no result", self.target.state)
        return Handled(result, None, warning)
