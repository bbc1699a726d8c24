"""What waits between the mission and the broker, and what is dropped first (sans-I/O).

The mission side only ever calls the `offer_*` methods, which never block and never wait on
the network; the MQTT client task takes messages with `take()`.

Drop policy (docs/mqtt.md):
- status: one slot holding the latest status; a newer status replaces an unsent one (the
  status is retained state, only the latest matters);
- events and command results ("reliable"): first in, first out, never dropped while fewer
  than `reliable_len` wait (a mission has a few events per vehicle and phase, so a whole
  mission fits many times over); they wait through a broker outage and go out on
  reconnection. Past that bound, the oldest is dropped and counted;
- snapshots: at most `snapshot_len` wait; a new one evicts the oldest (a stale snapshot is
  worth less than a fresh one), counted in `snapshots_dropped`.
`take()` serves status, then reliable messages, then snapshots.
"""

from __future__ import annotations

import enum
from collections import deque
from dataclasses import dataclass


class Kind(enum.Enum):
    STATUS = "status"
    RELIABLE = "reliable"  # events and command results
    SNAPSHOT = "snapshot"


@dataclass(frozen=True)
class Outgoing:
    kind: Kind
    topic: str
    payload: bytes
    qos: int
    retain: bool = False


class Outbox:
    def __init__(self, snapshot_len: int = 2, reliable_len: int = 100_000) -> None:
        if snapshot_len < 1 or reliable_len < 1:
            raise ValueError("outbox lengths must be at least 1")
        self._status: Outgoing | None = None
        self._reliable: deque[Outgoing] = deque()
        self._snapshots: deque[Outgoing] = deque()
        self.snapshot_len = snapshot_len
        self.reliable_len = reliable_len
        self.snapshots_dropped = 0
        self.reliable_dropped = 0

    def __len__(self) -> int:
        return (self._status is not None) + len(self._reliable) + len(self._snapshots)

    @property
    def reliable_waiting(self) -> int:
        """Status and reliable messages not yet handed to the broker."""
        return (self._status is not None) + len(self._reliable)

    def offer_status(self, msg: Outgoing) -> None:
        self._status = msg

    def offer_reliable(self, msg: Outgoing) -> None:
        if len(self._reliable) >= self.reliable_len:
            self._reliable.popleft()
            self.reliable_dropped += 1
        self._reliable.append(msg)

    def offer_snapshot(self, msg: Outgoing) -> None:
        if len(self._snapshots) >= self.snapshot_len:
            self._snapshots.popleft()
            self.snapshots_dropped += 1
        self._snapshots.append(msg)

    def take(self) -> Outgoing | None:
        if self._status is not None:
            msg, self._status = self._status, None
            return msg
        if self._reliable:
            return self._reliable.popleft()
        if self._snapshots:
            return self._snapshots.popleft()
        return None

    def give_back(self, msg: Outgoing) -> None:
        """A message whose publishing failed (connection lost): status and reliable messages
        go back to the front (a newer status wins); a snapshot is stale by the reconnection
        and is dropped."""
        if msg.kind is Kind.STATUS:
            if self._status is None:
                self._status = msg
        elif msg.kind is Kind.RELIABLE:
            self._reliable.appendleft(msg)
        else:
            self.snapshots_dropped += 1

    def drop_snapshots(self) -> None:
        """The broker is away: waiting snapshots would be stale when it is back."""
        self.snapshots_dropped += len(self._snapshots)
        self._snapshots.clear()
