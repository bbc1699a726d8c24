"""Topics and JSON payloads of the MQTT edge (docs/mqtt.md), as pure functions.

Every payload is one compact JSON object (UTF-8). Publishing properties per topic:

| topic             | direction | QoS | retained | payload                              |
|-------------------|-----------|-----|----------|--------------------------------------|
| PREFIX/status     | out       | 1   | yes      | online, state, count, reason, t_s    |
| PREFIX/snapshot   | out       | 0   | no       | seq + fleet_snapshot(runner)         |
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
from typing import TYPE_CHECKING, Any

from gcs.mission import LinkingController, MissionEvent

if TYPE_CHECKING:
    from gcs.station.runner import MissionRunner
    from gcs.station.vehicles import VehicleTrack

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


def _vehicle_snapshot(runner: MissionRunner, t: VehicleTrack) -> dict[str, Any]:
    pos = vel = None
    frame, setpoints = runner.frame, runner.setpoints
    if (frame is not None and setpoints is not None and t.local_fix is not None
            and t.vehicle_id in frame.origins):
        pos = [round(float(x), 3) for x in setpoints.common_ned(t)]
        f = t.local_fix
        vel = [round(f.vn_m_s, 3), round(f.ve_m_s, 3), round(f.vd_m_s, 3)]
    link = "lost" if t.lost else ("held" if t.vehicle_id in runner.supervisor.held else "ok")
    return {
        "id": t.vehicle_id, "sysid": t.sysid, "network": t.key.network,
        "autopilot": t.autopilot.value if t.autopilot else None,
        "pos_ned_m": pos, "vel_ned_m_s": vel, "mode": t.mode, "armed": t.armed,
        "link": link, "latch_group": t.latch_group_sysid,
    }


def _phase_snapshot(ctrl: LinkingController | None) -> dict[str, Any] | None:
    if ctrl is None or ctrl.plan.phase is None:
        return None
    p = ctrl.plan.phase
    dist = ctrl.pair_distances_m
    return {
        "index": p.index, "of": ctrl.plan.total_phases,
        "pairs": [
            {"agents": [list(p.agents[i]), list(p.agents[j])],
             "distance_m": round(dist[(i, j)], 4) if (i, j) in dist else None,
             "linked": (i, j) in ctrl.plan.linked}
            for i, j in p.pairs
        ],
    }


def fleet_snapshot(runner: MissionRunner) -> dict[str, Any]:
    """The fleet now, JSON-ready (docs/mqtt.md): vehicles, phase, pairs, distances."""
    now = runner.station.clock.now_s()
    return {"t_s": round(now, 3), "state": runner.state.value,
            "phase": _phase_snapshot(runner.controller),
            "vehicles": [_vehicle_snapshot(runner, t) for t in runner.fleet]}


def snapshot_payload(seq: int, snapshot: dict[str, Any]) -> dict[str, Any]:
    return {"seq": seq, **snapshot}


def event_payload(seq: int, event: MissionEvent) -> dict[str, Any]:
    return {"seq": seq, **event.to_json()}
