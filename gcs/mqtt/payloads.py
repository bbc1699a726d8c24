"""Topics and JSON payloads of the MQTT edge (docs/mqtt.md), as pure functions.

Every payload is one compact JSON object (UTF-8). Publishing properties per topic:

| topic             | direction | QoS | retained | payload                              |
|-------------------|-----------|-----|----------|--------------------------------------|
| PREFIX/status     | out       | 1   | yes      | online, state, count, reason, t_s    |
| PREFIX/snapshot   | out       | 0   | no       | seq + MissionRunner.snapshot()       |
| PREFIX/events     | out       | 1   | no       | seq + MissionEvent.to_json()         |
| PREFIX/commands   | in        | 1   |          | id, command[, reason] (commands.py)  |
| PREFIX/results    | out       | 1   | no       | id, command, ok, code, error, state  |

The last will is the status with `online: false` and reason "connection lost".
"""

from __future__ import annotations

import enum
import json
import math
from dataclasses import dataclass
from typing import Any

from gcs.mission import MissionEvent

SCHEMA_VERSION = 1


class Channel(enum.Enum):
    """The station's topics, relative to the prefix."""

    STATUS = "status"
    SNAPSHOT = "snapshot"
    EVENTS = "events"
    COMMANDS = "commands"
    RESULTS = "results"


@dataclass(frozen=True)
class Topics:
    prefix: str

    def __getitem__(self, channel: Channel) -> str:
        return f"{self.prefix}/{channel.value}"

    @property
    def status(self) -> str:
        return self[Channel.STATUS]

    @property
    def snapshot(self) -> str:
        return self[Channel.SNAPSHOT]

    @property
    def events(self) -> str:
        return self[Channel.EVENTS]

    @property
    def commands(self) -> str:
        return self[Channel.COMMANDS]

    @property
    def results(self) -> str:
        return self[Channel.RESULTS]


#: (QoS, retained) of what the station publishes.
PUBLISH_QOS = {Channel.STATUS: 1, Channel.SNAPSHOT: 0, Channel.EVENTS: 1, Channel.RESULTS: 1}
RETAINED = {Channel.STATUS}


def _default(value: Any) -> Any:
    """numpy scalars and arrays, tuples in sets...: whatever has a plain Python form."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, set | frozenset):
        return sorted(value)
    return str(value)


def encode(payload: dict[str, Any]) -> bytes:
    return json.dumps(payload, separators=(",", ":"), default=_default,
                      allow_nan=False).encode()


def _finite_or_none(value: Any) -> Any:
    """JSON has no NaN or infinity: such numbers become null (nested lists included)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    return value


def encode_lenient(payload: dict[str, Any]) -> bytes:
    """encode(), with NaN and infinities as null (event details are the mission's own)."""
    try:
        return encode(payload)
    except ValueError:
        return encode(_finite_or_none(json.loads(json.dumps(payload, default=_default))))


def status_payload(*, online: bool, state: str | None, count: int, reason: str | None = None,
                   t_s: float | None = None) -> dict[str, Any]:
    """The retained status: whether the station is online, and where its mission stands."""
    return {"schema": SCHEMA_VERSION, "online": online, "state": state, "count": count,
            "reason": reason, "t_s": None if t_s is None else round(t_s, 3)}


def will_payload(count: int) -> dict[str, Any]:
    """What the broker publishes (retained) if the station vanishes without saying so."""
    return status_payload(online=False, state=None, count=count, reason="connection lost")


def snapshot_payload(seq: int, snapshot: dict[str, Any]) -> dict[str, Any]:
    return {"seq": seq, **snapshot}


def event_payload(seq: int, event: MissionEvent) -> dict[str, Any]:
    return {"seq": seq, **event.to_json()}
