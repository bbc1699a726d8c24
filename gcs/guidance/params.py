"""Guidance gains of the paper (Table 1) as a frozen, self-validating dataclass."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class GuidanceParams:
    """Weights and gains of eq. 11-15, with the paper's defaults.

    Wa: attraction to the mate (eq. 11), 1/s-scaled weight.
    Wr: repulsion from non-mates (eq. 12), m^4-scaled weight.
    Wf: flock centring (eq. 13).
    K: steepest-descent gain of eq. 14 (velocity = -K grad V).
    delta: linking distance in metres (a pair closer than this links).
    speed_limit_m_s: optional extension (off by default): the commanded horizontal speed is
        clamped to this magnitude, direction kept. The paper has no such limit.
    """

    Wa: float = 1.0
    Wr: float = 500.0
    Wf: float = 0.5
    K: float = 0.1
    delta: float = 0.05
    speed_limit_m_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("Wa", "Wr", "Wf", "K", "delta"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"guidance parameter {name} must be a finite number: {value!r}")
            if value < 0:
                raise ValueError(f"guidance parameter {name} must not be negative, got {value}")
        if self.K == 0:
            raise ValueError("guidance gain K must be positive, got 0")
        if self.delta == 0:
            raise ValueError("linking distance delta must be positive, got 0")
        limit = self.speed_limit_m_s
        if limit is not None and (not math.isfinite(limit) or limit <= 0):
            raise ValueError(f"speed_limit_m_s must be a positive finite number, got {limit}")

    def as_dict(self) -> dict[str, float | None]:
        """The parameters as a JSON-ready dict (used in summary.json)."""
        return asdict(self)
