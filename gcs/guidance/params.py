"""Guidance gains of the paper (Table 1) as a frozen, self-validating dataclass, and the range
of every number in it (`RANGES`): written once here, they bind the Python API, `link-gcs`'s
options (gcs/cli_options.py builds its argparse types from them) and scenario files
(linktest/scenario.py) alike.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass

from linkwire.argtypes import out_of_span, span_text

#: What may declare a pair linked (GuidanceParams.link_on).
LINK_ON = ("distance", "latch")
#: The optional extensions: None turns them off (and is not range-checked).
OPTIONAL = ("speed_limit_m_s", "approach_floor_m_s", "position_sigma_m", "sweep_m_s")
#: The extensions as_dict leaves out at these values (their defaults).
_QUIET_DEFAULTS: dict[str, object] = {"approach_floor_m_s": None, "position_sigma_m": None,
                                      "proximity_sigmas": 2.0, "link_on": "distance",
                                      "sweep_m_s": None}




def pair_sigma(sigma_a_m: float, sigma_b_m: float) -> float:
    """The sigma of a pair of independently estimated vehicles, each with its own 1-sigma
    error per axis: sqrt((a^2 + b^2) / 2), so that sqrt(2) x it is the std of their relative
    position per axis, exactly (docs/estimators.md, "The link rule")."""
    return math.sqrt((sigma_a_m * sigma_a_m + sigma_b_m * sigma_b_m) / 2.0)


@dataclass(frozen=True)
class ParamRange:
    """The values one guidance number takes: finite, from lo (excluded if lo_open) to hi."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False

    def __str__(self) -> str:
        return span_text(self.lo, self.hi, self.unit, self.lo_open)

    def refusal(self, value: object) -> str | None:
        """Why `value` is outside the range (the words after "must"), or None."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"be a number, got {value!r}"
        rule = out_of_span(value, self.lo, self.hi, self.lo_open)
        if rule is None:
            return None
        return f"{rule}, got {value:g} (allowed: {self})"


#: The weights' range (eq. 11-13): a weight of 0 turns its term off.
WEIGHT_RANGE = ParamRange(0.0, 1e6)
#: Every number of GuidanceParams and its range (docs/ground-station.md, "Bad input";
#: docs/scenario-files.md, [guidance]). An optional extension's None (off) is not checked.
RANGES: Mapping[str, ParamRange] = {
    "Wa": WEIGHT_RANGE,
    "Wr": WEIGHT_RANGE,
    "Wf": WEIGHT_RANGE,
    "K": ParamRange(0.0, 100.0, lo_open=True),
    "delta": ParamRange(0.001, 10.0, "m"),
    "speed_limit_m_s": ParamRange(0.1, 50.0, "m/s"),
    "approach_floor_m_s": ParamRange(0.01, 5.0, "m/s"),
    "position_sigma_m": ParamRange(0.001, 100.0, "m"),
    "proximity_sigmas": ParamRange(0.1, 10.0),
    "sweep_m_s": ParamRange(0.05, 5.0, "m/s"),
}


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
        for name, allowed in RANGES.items():
            value = getattr(self, name)
            if value is None and name in OPTIONAL:  # an extension left off
                continue
            refusal = allowed.refusal(value)
            if refusal is not None:
                raise ValueError(f"guidance parameter {name} must {refusal}")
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

    def relative_error_m(self, pair_sigma_m: float) -> float:
        """proximity_sigmas x sqrt(2) x the pair's reported sigma: how far apart two estimates
        may be while the truth is within (`pair_sigma`)."""
        return self.proximity_sigmas * math.sqrt(2.0) * pair_sigma_m

    def distance_confirms(self, pair_sigma_m: float) -> bool:
        """Whether an estimated distance within delta can confirm a link: the pair's relative
        error (`relative_error_m`) is within delta (RTK-grade accuracy, or none reported)."""
        return self.relative_error_m(pair_sigma_m) <= self.delta

    def standoff_m(self, pair_sigma_m: float) -> float:
        """The separation a pair without a latch links and flies at when a distance cannot
        confirm its link: max(link_distance_m, relative_error_m), never closer."""
        return max(self.link_distance_m, self.relative_error_m(pair_sigma_m))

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
