"""What a MAVLink mission is asked to do (`RunConfig`, with its `FailsafePolicy`), what it
gives back (`RunResult`), and how it fails (`StationError`): the runner's contract with
`link-gcs` and its edges."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.guidance import GuidanceParams
from gcs.mavlink.urls import Endpoint
from gcs.mission import LinkingController, MissionEvent
from gcs.mission.controller import TickSample
from gcs.station.commands import command_name, result_name
from gcs.station.policy import FailsafePolicy
from gcs.station.station import Station
from gcs.station.vehicles import VehicleTrack


class StationError(Exception):
    """The mission cannot go on; the message is one line naming the vehicle and the reason."""


def first_ten(items: Iterable[str]) -> str:
    """'a, b, ...' naming at most ten, then how many more ('' for none)."""
    names = list(items)
    more = f" and {len(names) - 10} more" if len(names) > 10 else ""
    return ", ".join(names[:10]) + more


@dataclass(frozen=True)
class RunConfig:
    count: int
    endpoints: tuple[Endpoint, ...]
    out_dir: Path
    speed: float = 1.0
    rate_hz: float = 20.0
    altitude_m: float = 10.0
    land: bool = False
    signing_key: bytes | None = None
    guidance: GuidanceParams = field(default_factory=lambda: GuidanceParams(speed_limit_m_s=5.0))
    preflight_timeout_s: float = 60.0
    takeoff_timeout_s: float = 60.0
    phase_timeout_s: float = 300.0
    lost_timeout_s: float = 3.0
    stale_s: float = 0.5
    position_rate_hz: float = 25.0
    progress_every_s: float = 5.0
    wait_for_start: bool = False  # `link-gcs serve`: fly only after a start command
    on_failsafe: FailsafePolicy = FailsafePolicy.REENGAGE
    failsafe_tries: int = 3
    rejoin: bool = True  # a lost vehicle that comes back healthy rejoins at the next phase
    fleet_silence_abort_wall_s: float = 30.0
    #: A second ground station that gets the fleet's traffic (gcs.mavlink.forward).
    forward: tuple[Endpoint, ...] = ()
    forward_commands: bool = False  # and whose messages reach the vehicles

    def __post_init__(self) -> None:
        if self.count < 1:
            raise ValueError(f"--count must be at least 1, got {self.count}")
        for name in ("speed", "rate_hz", "altitude_m", "preflight_timeout_s", "phase_timeout_s",
                     "lost_timeout_s", "stale_s", "takeoff_timeout_s",
                     "fleet_silence_abort_wall_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name.replace('_', '-')} must be a positive number, got {value}")
        if self.failsafe_tries < 1:
            raise ValueError(f"failsafe tries must be at least 1, got {self.failsafe_tries}")


@dataclass
class RunResult:
    controller: LinkingController | None
    events: list[MissionEvent]
    samples: list[TickSample]
    total_time_s: float
    meta: dict[str, Any]
    error: str | None = None
    interrupted: bool = False


def config_meta(cfg: RunConfig, fleet: Sequence[VehicleTrack]) -> dict[str, Any]:
    """summary.json's account of what the MAVLink run was asked and who flew it."""
    return {
        "backend": "mavlink",
        "connections": [str(e) for e in cfg.endpoints],
        "speed": cfg.speed,
        "rate_hz": cfg.rate_hz,
        "altitude_m": cfg.altitude_m,
        "signed": cfg.signing_key is not None,
        # Who each mission id is: (network, sysid) and the URL of that network.
        "vehicle_identities": {str(t.vehicle_id): {
            "network": t.key.network, "sysid": t.sysid,
            "connection": str(cfg.endpoints[t.key.network])} for t in fleet},
        "autopilots": {str(t.vehicle_id): t.autopilot.value if t.autopilot else None
                       for t in fleet},
        "on_failsafe": cfg.on_failsafe.value,
        # The horizontal accuracy each vehicle reported (GPS_RAW_INT), its last before the end.
        "position_accuracy": {str(t.vehicle_id): t.accuracy and t.accuracy.as_dict()
                              for t in fleet},
    }


def station_meta(station: Station) -> dict[str, Any]:
    """summary.json's `clock`, `mavlink` and `commands_refused`: the station's clock, its
    transport's counters and every command a vehicle refused."""
    stats, transport, clock = station.transport.stats, station.transport, station.clock
    return {
        "commands_refused": [{"vehicle": key.vehicle_id, "command": command_name(command),
                              "result": result_name(result)}
                             for key, command, result in station.commands.refused],
        "clock": {"follows_vehicles": clock.follows_vehicles, "jumps_refused": clock.jumps,
                  "rebased": clock.rebased},
        "mavlink": {"messages_in": stats.messages_in, "messages_out": stats.messages_out,
                    "dropped": stats.dropped, "dropped_by_reason": stats.dropped_by_reason,
                    "duplicate_sources": {station.name(k): [f"{a}:{p}" for a, p in v]
                                          for k, v in transport.conflicts.items()},
                    "peers": transport.peer_count, "peers_forgotten": transport.peers_forgotten,
                    "receive_buffer_bytes": transport.rcvbuf_bytes,
                    **({"stream_links": [
                        {"url": str(link.endpoint), "opened": link.opened, "lost": link.lost,
                         "dropped_writes": link.dropped_writes}
                        for link in transport.stream_links()]}
                       if transport.stream_links() else {}),
                    **({"forward": station.forwarder.stats.as_dict()}
                       if station.forwarder is not None else {})},
    }
