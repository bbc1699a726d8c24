"""Seeded network faults that wrap a vehicle's channel: packet loss, latency, duplication.

Each channel of each affected vehicle gets its own random generator, seeded from the fleet
seed, the sysid and the channel, so a run with the same seed drops the same datagrams. Faults
apply in both directions (what the vehicle sends and what it receives). Latency is simulated
time: the adapter delays a datagram by latency / speed on the wall clock.
"""

from __future__ import annotations

import random
from dataclasses import dataclass


@dataclass(frozen=True)
class FaultConfig:
    loss_pct: float = 0.0
    latency_ms: float = 0.0
    duplicate_pct: float = 0.0
    sysids: frozenset[int] | None = None  # None = every vehicle
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("loss_pct", "duplicate_pct"):
            v = getattr(self, name)
            if not 0.0 <= v <= 100.0:
                raise ValueError(f"--{name.replace('_pct', '').replace('_', '-')} must be a "
                                 f"percentage in [0, 100], got {v:g}")
        if not 0.0 <= self.latency_ms <= 60_000.0:
            raise ValueError(f"--latency-ms must be in [0, 60000], got {self.latency_ms:g}")

    @property
    def active(self) -> bool:
        return self.loss_pct > 0 or self.latency_ms > 0 or self.duplicate_pct > 0

    def applies_to(self, sysid: int) -> bool:
        return self.active and (self.sysids is None or sysid in self.sysids)


class ChannelFaults:
    """The fault decisions of one channel."""

    def __init__(self, config: FaultConfig, sysid: int, channel: int) -> None:
        self.cfg = config
        self.rng = random.Random(config.seed * 1_000_003 + sysid * 7 + channel)
        self.dropped = 0
        self.duplicated = 0

    def copies(self) -> int:
        """How many copies of the next datagram get through: 0 (lost), 1, or 2 (duplicated)."""
        if self.cfg.loss_pct > 0 and self.rng.random() * 100.0 < self.cfg.loss_pct:
            self.dropped += 1
            return 0
        if self.cfg.duplicate_pct > 0 and self.rng.random() * 100.0 < self.cfg.duplicate_pct:
            self.duplicated += 1
            return 2
        return 1

    @property
    def latency_s(self) -> float:
        return self.cfg.latency_ms / 1000.0
