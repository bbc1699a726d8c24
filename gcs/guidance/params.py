"""Guidance gains of the paper (Table 1) as a frozen, self-validating dataclass."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

#: What may declare a pair linked (GuidanceParams.link_on).
LINK_ON = ("distance", "latch")
#: The extensions as_dict leaves out at these values (their defaults).
_QUIET_DEFAULTS: dict[str, object] = {"approach_floor_m_s": None, "position_sigma_m": None,
                                      "proximity_sigmas": 2.0, "link_on": "distance",
                                      "sweep_m_s": None}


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
    approach_floor_m_s: optional extension (off by default): an agent whose mate is farther
        than delta is commanded at least this speed, direction kept (the paper's law slows
        as K*Wa*d near the mate; the floor keeps closing). Applied before speed_limit_m_s.
    position_sigma_m: optional extension (off by default): the 1-sigma error per horizontal
        axis of each vehicle's position estimate. With it a pair is declared close at
        `link_distance_m` = max(delta, proximity_sigmas * sqrt(2) * position_sigma_m) (two
        independent estimates), not at delta: the distance the estimates can tell apart.
    proximity_sigmas: how many sigmas of the pair's relative error `link_distance_m` takes.
    link_on: what declares a pair linked (the mission controller reads it): "distance" (the
        paper: within `link_distance_m`), or "latch": within `link_distance_m` the pair's
        physical latch is armed, and the pair links when the latch reports its capture (made
        on the true distance), never on an estimated distance alone; a pair without a latch
        links by distance.
    sweep_m_s: optional extension (off by default; with link_on "latch"): a pair whose latch
        is armed and not yet engaged flies its relative position along a spiral (0.15 m
        between turns) out to `sweep_radius_m` and back, at this relative speed, so that the
        true pair passes within the latch's capture distance whatever the estimates' error.
    """

    Wa: float = 1.0
    Wr: float = 500.0
    Wf: float = 0.5
    K: float = 0.1
    delta: float = 0.05
    speed_limit_m_s: float | None = None
    approach_floor_m_s: float | None = None
    position_sigma_m: float | None = None
    proximity_sigmas: float = 2.0
    link_on: str = "distance"
    sweep_m_s: float | None = None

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
        for name in ("approach_floor_m_s", "position_sigma_m", "sweep_m_s"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value}")
        if not (math.isfinite(self.proximity_sigmas) and self.proximity_sigmas > 0):
            raise ValueError(f"proximity_sigmas must be a positive finite number, "
                             f"got {self.proximity_sigmas}")

        if self.sweep_m_s is not None and self.link_on != "latch":
            raise ValueError("sweep_m_s needs link_on 'latch' (the latch ends the sweep)")
        if self.link_on not in LINK_ON:
            raise ValueError(f"link_on must be one of {', '.join(LINK_ON)}, got {self.link_on!r}")

    @property
    def link_distance_m(self) -> float:
        """Where a pair is declared close: delta, or max(delta, proximity_sigmas * sqrt(2) *
        position_sigma_m) with position_sigma_m set."""
        if self.position_sigma_m is None:
            return self.delta
        return max(self.delta, self.proximity_sigmas * math.sqrt(2.0) * self.position_sigma_m)

    @property
    def sweep_radius_m(self) -> float:
        """How far the sweep goes: the link distance (proximity_sigmas of the pair's relative
        error) with position_sigma_m, else 1 m."""
        if self.position_sigma_m is None:
            return 1.0
        return self.link_distance_m

    def as_dict(self) -> dict[str, float | str | None]:
        """The parameters as a JSON-ready dict (used in summary.json); the extensions after
        speed_limit_m_s only when set (so a run of the paper's law records what it did)."""
        d = asdict(self)
        for name, default in _QUIET_DEFAULTS.items():
            if d[name] == default:
                del d[name]
        return d
