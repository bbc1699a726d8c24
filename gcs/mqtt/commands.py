"""Operator commands over MQTT: parse, validate, apply to the mission, answer (sans-I/O).

A command is a JSON object `{"id": ID, "command": NAME}` (abort may add `"reason": TEXT`);
ID is a string (1-128 characters) or an integer. Every command gets exactly one result
carrying its id (null when none could be read). A command that is malformed, unknown, or not
valid in the mission's current state gets an error result and changes nothing. A command
delivered twice with the same id (MQTT QoS 1 is at-least-once) is answered again with the
first result and not applied twice. Retained commands are refused: a command left on the
broker must not fly a mission at the next (re)connection.
"""

from __future__ import annotations

import enum
import json
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Protocol

from gcs.station.runner import StationState

MAX_PAYLOAD_BYTES = 4096
MAX_ID_CHARS = 128
MAX_REASON_CHARS = 200
REMEMBERED_IDS = 256


class CommandName(enum.Enum):
    START = "start"
    PAUSE = "pause"  # hold everyone where they are; the phase clock stops
    RESUME = "resume"
    ABORT = "abort"  # end the linking, every vehicle in HOLD
    LAND = "land"


class ResultCode(enum.Enum):
    OK = "ok"
    MALFORMED = "malformed"  # not JSON, not an object, a field of the wrong type
    UNKNOWN_COMMAND = "unknown_command"
    REFUSED = "refused"  # valid, but not in the mission's current state
    RETAINED = "retained"


class CommandTarget(Protocol):
    """What a command acts on: `gcs.station.runner.MissionRunner`'s operator hooks, each
    returning None when accepted or a one-line reason why not."""

    state: StationState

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
        return value
    if isinstance(value, str) and 1 <= len(value) <= MAX_ID_CHARS:
        return value
    return None


def parse_command(payload: bytes) -> Command | Rejected:  # noqa: PLR0911 - one per fault
    """Read one command message; never raises."""
    if len(payload) > MAX_PAYLOAD_BYTES:
        return Rejected(None, ResultCode.MALFORMED,
                        f"command larger than {MAX_PAYLOAD_BYTES} bytes")
    try:
        data = json.loads(payload.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        return Rejected(None, ResultCode.MALFORMED, f"not JSON: {exc}")
    if not isinstance(data, dict):
        return Rejected(None, ResultCode.MALFORMED,
                        f"a command is a JSON object, got {type(data).__name__}")
    cid = _read_id(data.get("id"))
    if cid is None:
        what = "missing" if "id" not in data else f"invalid ({data['id']!r:.40})"
        return Rejected(None, ResultCode.MALFORMED, f"id {what}: a string of 1-"
                        f"{MAX_ID_CHARS} characters or an integer")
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


class CommandDesk:
    """Turns command messages into results, remembering recent ids (duplicates)."""

    def __init__(self, target: CommandTarget) -> None:
        self.target = target
        self._answered: OrderedDict[str | int, dict[str, Any]] = OrderedDict()
        self.received = 0
        self.accepted = 0

    def handle(self, payload: bytes, *, retained: bool = False) -> dict[str, Any]:
        """The result of one command message (JSON-ready)."""
        self.received += 1
        parsed = parse_command(payload)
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
